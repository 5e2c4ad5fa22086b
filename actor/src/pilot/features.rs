//! The 9-D approach state of paper 000 (Eq. 1, Table 2):
//! s = [D, XTE, H, V, V_z, G/S, ψ_err, ψ̇, h_e].
//!
//! Definitions where the paper leaves a choice:
//! - D is the horizontal straight-line distance to the touchdown point, NM (it stays
//!   meaningful on a base leg, where the along-track distance does not).
//! - V is the groundspeed: ADS-B carries no airspeed, and no wind estimate is made.
//! - V_z is the barometric vertical rate ADS-B reports, ft/min.
//! - G/S is the flight-path gradient, ft of descent per NM flown: −V_z / (V / 60). A 3°
//!   path is ≈ 318 ft/NM.
//! - ψ_err is the track minus the runway course, wrapped to (−180, 180] deg.
//! - ψ̇ is the track rate, deg/s, by central differences of the 1 Hz track.
//! - h_e = H + V² / 2g, ft.

use super::approach::{Approach, ApproachFix};

pub const STATE_DIM: usize = 9;
pub const STATE_NAMES: [&str; STATE_DIM] = ["D", "XTE", "H", "V", "V_z", "G/S", "psi_err", "psi_dot", "h_e"];
pub const STATE_UNITS: [&str; STATE_DIM] = ["NM", "NM", "ft", "kt", "fpm", "ft/NM", "deg", "deg/s", "ft"];

/// Each feature's position in the state, in [`STATE_NAMES`] order.
pub mod index {
    pub const D: usize = 0;
    pub const XTE: usize = 1;
    pub const H: usize = 2;
    pub const V: usize = 3;
    pub const VZ: usize = 4;
    pub const GS: usize = 5;
    pub const PSI_ERR: usize = 6;
    pub const PSI_DOT: usize = 7;
    pub const HE: usize = 8;
}

const KT_TO_FPS: f64 = 1.687_81;
/// Standard gravity, ft/s².
const G_FPS2: f64 = 32.174;
/// Below this groundspeed the gradient is not defined (never reached by an airliner on
/// approach; guards the division).
const MIN_GS_KT: f64 = 30.0;

/// An angle difference wrapped to (−180, 180] deg.
pub(super) fn wrap_180(deg: f64) -> f64 {
    let w = (deg + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 { 180.0 } else { w }
}

/// The 9-D state of every fix of an approach to a runway of course `course_deg`.
pub fn approach_states(approach: &Approach, course_deg: f64) -> Vec<[f64; STATE_DIM]> {
    let f = &approach.fixes;
    (0..f.len())
        .map(|i| {
            let (prev, next) = (&f[i.saturating_sub(1)], &f[(i + 1).min(f.len() - 1)]);
            let dt = next.time_s - prev.time_s;
            let turn_rate = if dt > 0.0 { wrap_180(next.track_deg - prev.track_deg) / dt } else { 0.0 };
            state_of(&f[i], course_deg, turn_rate)
        })
        .collect()
}

pub fn state_of(x: &ApproachFix, course_deg: f64, turn_rate_dps: f64) -> [f64; STATE_DIM] {
    let d = x.along_nm.hypot(x.cross_nm);
    let (gradient, energy_height) = derived(x.height_ft, x.groundspeed_kt, x.vertical_rate_fpm);
    [d, x.cross_nm, x.height_ft, x.groundspeed_kt, x.vertical_rate_fpm, gradient, wrap_180(x.track_deg - course_deg), turn_rate_dps, energy_height]
}

/// G/S (ft/NM) and h_e (ft) from height (ft), groundspeed (kt) and vertical rate (fpm).
pub fn derived(height_ft: f64, groundspeed_kt: f64, vertical_rate_fpm: f64) -> (f64, f64) {
    let v_fps = groundspeed_kt * KT_TO_FPS;
    (-vertical_rate_fpm / (groundspeed_kt.max(MIN_GS_KT) / 60.0), height_ft + v_fps * v_fps / (2.0 * G_FPS2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_of_a_three_degree_approach() {
        let fix = |t: f64, track: f64| ApproachFix {
            time_s: t, lat_deg: 0.0, lon_deg: 0.0, along_nm: 5.0 - t * 140.0 / 3600.0, cross_nm: 0.01,
            height_ft: 1590.0, groundspeed_kt: 140.0, track_deg: track, vertical_rate_fpm: -742.0,
        };
        let a = Approach { flight: "f".into(), callsign: None, runway: "R".into(), fixes: vec![fix(0.0, 264.0), fix(1.0, 265.0), fix(2.0, 266.5)] };
        let s = approach_states(&a, 265.0);
        // 140 kt at −742 ft/min: 318 ft/NM, a 3° path.
        assert!((s[1][5] - 318.0).abs() < 0.1, "{:?}", s[1]);
        assert!((s[1][6]).abs() < 1e-9 && (s[0][6] + 1.0).abs() < 1e-9);
        assert!((s[1][7] - 1.25).abs() < 1e-9, "central difference: {}", s[1][7]);
        // h_e: 140 kt = 236.3 ft/s, V²/2g = 867.7 ft.
        assert!((s[1][8] - 1590.0 - 867.7).abs() < 0.5, "{}", s[1][8]);
        // Across north the track error and rate wrap.
        let b = Approach { fixes: vec![fix(0.0, 359.0), fix(1.0, 1.0)], ..a };
        let s = approach_states(&b, 5.0);
        assert!((s[0][7] - 2.0).abs() < 1e-9 && (s[1][6] + 4.0).abs() < 1e-9);
    }
}
