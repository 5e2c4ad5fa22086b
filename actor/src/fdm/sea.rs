//! The sea and a ship on it (paper 002's vessel): long-crested irregular waves of a sea
//! state, and the ship's heave, pitch and roll in them while it steams at a speed and
//! heading.
//!
//! - Sea states are the WMO sea state code's significant wave heights (Rawson & Tupper,
//!   *Basic Ship Theory* / *Introduction to Naval Architecture*, Table 5.4: 3 slight
//!   0.5–1.25 m, 4 moderate 1.25–2.5 m, 5 rough 2.5–4 m); a scenario's height is the
//!   band's middle unless it names one inside the band.
//! - The spectrum is ITTC's one-parameter Pierson–Moskowitz form (ITTC 1978),
//!   S(ω) = A/ω⁵ · exp(−B/ω⁴), A = 8.1·10⁻³ g², B = 3.11/H_s², realised as a sum of
//!   sinusoids of equal frequency steps with random phases (the standard random-phase
//!   realisation: amplitude √(2 S(ω) Δω) each).
//! - The ship answers each wave through a transfer function of its own: the Froude–Krylov
//!   force and moments of the wave's undisturbed pressure on a box hull's bottom (length
//!   L, beam B, draft T; pressure decaying as e^(−kT)), divided by the box's hydrostatic
//!   restoring (Journée & Massie, *Offshore Hydromechanics*, TU Delft 2001, §6 — the
//!   long-wave limit of strip theory), times a damped second-order amplification at the
//!   encounter frequency with the mode's natural frequency (heave and pitch from the
//!   box's added-mass estimate, roll from its metacentric height). In long waves the
//!   ship then follows the surface: heave → 1, pitch and roll → the wave slope.
//!   It is a model derived from geometry, not a fitted RAO of a real hull; its numbers
//!   are the box's, given in [`ShipParams`].

use nalgebra::{Rotation3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

const G: f64 = 9.80665;

/// The WMO sea state code's significant-wave-height bands (m), codes 0–6, the range this
/// model is offered for (above 6 a small craft's deck is no landing site).
pub const SEA_STATE_BANDS_M: [(f64, f64); 7] = [(0.0, 0.0), (0.0, 0.1), (0.1, 0.5), (0.5, 1.25), (1.25, 2.5), (2.5, 4.0), (4.0, 6.0)];

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("`{field}`: {reason}")]
pub struct SeaError {
    pub field: &'static str,
    pub reason: String,
}

/// A sea state code and where in its band the significant height lies.
pub fn significant_height(sea_state: u32, fraction: f64) -> Result<f64, SeaError> {
    let Some(&(lo, hi)) = SEA_STATE_BANDS_M.get(sea_state as usize) else {
        return Err(SeaError { field: "sea_state", reason: format!("{sea_state} is outside the model's range 0–{} (WMO sea state code)", SEA_STATE_BANDS_M.len() - 1) });
    };
    Ok(lo + fraction.clamp(0.0, 1.0) * (hi - lo))
}

/// One long-crested wave component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaveComponent {
    pub amplitude_m: f64,
    pub omega_rad_s: f64,
    /// Wave number, 1/m (deep water: ω²/g).
    pub k: f64,
    pub phase_rad: f64,
}

/// Long-crested irregular waves travelling towards `direction_rad` (clockwise from north).
#[derive(Clone, Debug, PartialEq)]
pub struct Waves {
    pub significant_height_m: f64,
    pub direction_rad: f64,
    pub components: Vec<WaveComponent>,
}

impl Waves {
    /// Components from 0.3 to 4 times the peak frequency in `n` equal steps (the spectrum
    /// holds 99.5 % of its energy there), random phases from `rng`.
    pub fn pierson_moskowitz(significant_height_m: f64, direction_rad: f64, n: usize, rng: &mut impl Rng) -> Self {
        let peak = (4.0 * 3.11 / (5.0 * significant_height_m.max(1e-3).powi(2))).powf(0.25);
        let (w0, w1) = (0.3 * peak, 4.0 * peak);
        let dw = (w1 - w0) / n as f64;
        let components = if significant_height_m > 0.0 {
            (0..n)
                .map(|i| {
                    let w = w0 + (i as f64 + 0.5) * dw;
                    WaveComponent { amplitude_m: (2.0 * pm_spectrum(significant_height_m, w) * dw).sqrt(), omega_rad_s: w, k: w * w / G, phase_rad: rng.random::<f64>() * std::f64::consts::TAU }
                })
                .collect()
        } else {
            vec![]
        };
        Self { significant_height_m, direction_rad, components }
    }

    /// The surface's elevation (m, up) at a point (north, east) and time.
    pub fn elevation(&self, north_m: f64, east_m: f64, t: f64) -> f64 {
        let (s, c) = self.direction_rad.sin_cos();
        let x = north_m * c + east_m * s;
        self.components.iter().map(|w| w.amplitude_m * (w.omega_rad_s * t - w.k * x + w.phase_rad).cos()).sum()
    }
}

/// ITTC's one-parameter Pierson–Moskowitz spectrum, m²·s.
pub fn pm_spectrum(hs: f64, omega: f64) -> f64 {
    let a = 8.1e-3 * G * G;
    let b = 3.11 / (hs * hs);
    a / omega.powi(5) * (-b / omega.powi(4)).exp()
}

/// The ship: a box hull for the wave loads, and the deck, pad and superstructure the UAV
/// meets. Glidepath's numbers for a 40-m patrol-vessel-sized craft (the paper does not
/// describe its vessel beyond a deck with a marker).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShipParams {
    pub length_m: f64,
    pub beam_m: f64,
    pub draft_m: f64,
    /// Deck height above the waterline, m.
    pub freeboard_m: f64,
    /// Transverse metacentric height, m (sets the roll period).
    pub gm_m: f64,
    /// Roll radius of gyration as a share of the beam (≈ 0.4 for small ships).
    pub roll_gyradius_beam: f64,
    /// Added mass in heave and pitch as a share of the displaced mass (≈ 1 for a box of
    /// this beam-to-draft ratio).
    pub added_mass_ratio: f64,
    /// Damping ratios of heave, pitch and roll.
    pub heave_damping: f64,
    pub pitch_damping: f64,
    pub roll_damping: f64,
    /// The landing pad: its centre ahead of midships (negative: aft), m, and its radius.
    pub pad_x_m: f64,
    pub pad_radius_m: f64,
    /// The marker (a square on the pad's centre), side, m.
    pub marker_side_m: f64,
    /// The superstructure: a box from `superstructure_aft_m` to `superstructure_fore_m`
    /// ahead of midships, the beam's width less 1 m, this high above the deck.
    pub superstructure_aft_m: f64,
    pub superstructure_fore_m: f64,
    pub superstructure_height_m: f64,
    /// The largest speed the ship makes, m/s.
    pub max_speed_mps: f64,
}

impl Default for ShipParams {
    fn default() -> Self {
        Self {
            length_m: 40.0,
            beam_m: 8.0,
            draft_m: 2.5,
            freeboard_m: 2.0,
            gm_m: 1.0,
            roll_gyradius_beam: 0.4,
            added_mass_ratio: 1.0,
            heave_damping: 0.3,
            pitch_damping: 0.3,
            roll_damping: 0.1,
            pad_x_m: -14.0,
            pad_radius_m: 2.5,
            marker_side_m: 1.5,
            superstructure_aft_m: -4.0,
            superstructure_fore_m: 10.0,
            superstructure_height_m: 6.0,
            max_speed_mps: 10.0,
        }
    }
}

impl ShipParams {
    pub fn validate(&self) -> Result<(), SeaError> {
        let bad = |field: &'static str, reason: String| Err(SeaError { field, reason });
        for (field, v) in [
            ("length_m", self.length_m),
            ("beam_m", self.beam_m),
            ("draft_m", self.draft_m),
            ("freeboard_m", self.freeboard_m),
            ("gm_m", self.gm_m),
            ("roll_gyradius_beam", self.roll_gyradius_beam),
            ("heave_damping", self.heave_damping),
            ("pitch_damping", self.pitch_damping),
            ("roll_damping", self.roll_damping),
            ("pad_radius_m", self.pad_radius_m),
            ("marker_side_m", self.marker_side_m),
            ("superstructure_height_m", self.superstructure_height_m),
            ("max_speed_mps", self.max_speed_mps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be a positive number, got {v}"));
            }
        }
        if !(self.added_mass_ratio.is_finite() && self.added_mass_ratio >= 0.0) {
            return bad("added_mass_ratio", format!("must be ≥ 0, got {}", self.added_mass_ratio));
        }
        let half = self.length_m / 2.0;
        if self.pad_x_m.abs() + self.pad_radius_m > half || self.pad_radius_m > self.beam_m / 2.0 {
            return bad("pad_x_m", format!("the pad (radius {} m at {} m) is not on the {} × {} m deck", self.pad_radius_m, self.pad_x_m, self.length_m, self.beam_m));
        }
        if self.marker_side_m > 2.0 * self.pad_radius_m {
            return bad("marker_side_m", "the marker is larger than the pad".into());
        }
        if !(self.superstructure_aft_m < self.superstructure_fore_m && self.superstructure_fore_m <= half && self.superstructure_aft_m >= -half) {
            return bad("superstructure_aft_m", "the superstructure must lie on the deck, aft end before fore end".into());
        }
        if self.superstructure_aft_m < self.pad_x_m + self.pad_radius_m {
            return bad("superstructure_aft_m", "the superstructure overlaps the pad".into());
        }
        Ok(())
    }

    /// Natural frequencies of heave, pitch and roll, rad/s.
    pub fn natural_frequencies(&self) -> [f64; 3] {
        // Heave and pitch of a box: (m + a)·ẍ + ρgA·x = 0 ⇒ ω² = g / (T·(1 + a/m)); pitch
        // has the same ratio (I55 and C55 both scale with L²/12 of the heave terms).
        let heave = (G / (self.draft_m * (1.0 + self.added_mass_ratio))).sqrt();
        // Roll: T_φ = 2π k / √(g GM) with k the roll radius of gyration.
        let k = self.roll_gyradius_beam * self.beam_m;
        let roll = (G * self.gm_m).sqrt() / k;
        [heave, heave, roll]
    }
}

/// ∫ e^{i c x} dx over [−h, h] and ∫ x e^{i c x} dx over [−h, h] (the second is i times
/// the returned value).
fn moments(c: f64, h: f64) -> (f64, f64) {
    if (c * h).abs() < 1e-6 {
        return (2.0 * h, 2.0 * c * h.powi(3) / 3.0);
    }
    let a = c * h;
    (2.0 * a.sin() / c, 2.0 * (a.sin() / (c * c) - h * a.cos() / c))
}

/// The ship's response to one wave component: complex amplitudes (magnitude, phase)
/// of heave (m, up), pitch and roll (rad) per metre of wave amplitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComponentResponse {
    pub encounter_rad_s: f64,
    pub heave: (f64, f64),
    pub pitch: (f64, f64),
    pub roll: (f64, f64),
}

/// The ship's motion on the waves.
#[derive(Clone, Debug)]
pub struct Ship {
    pub params: ShipParams,
    pub speed_mps: f64,
    pub heading_rad: f64,
    /// Where midships is at t = 0 (north, east), m.
    pub origin_ne: (f64, f64),
    waves: Waves,
    responses: Vec<ComponentResponse>,
}

/// Where the ship is and how it lies at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShipPose {
    /// Midships at the waterline, NED, m (z: −heave).
    pub position_ned: Vector3<f64>,
    pub velocity_ned: Vector3<f64>,
    pub heading_rad: f64,
    pub pitch_rad: f64,
    pub roll_rad: f64,
    /// Rates of pitch and roll, rad/s.
    pub pitch_rate: f64,
    pub roll_rate: f64,
}

impl ShipPose {
    /// From the ship's frame (x forward, y starboard, z down; origin midships at the
    /// waterline) to NED.
    pub fn rotation(&self) -> Rotation3<f64> {
        Rotation3::from_euler_angles(self.roll_rad, self.pitch_rad, self.heading_rad)
    }

    pub fn to_world(&self, ship_point: Vector3<f64>) -> Vector3<f64> {
        self.position_ned + self.rotation() * ship_point
    }

    pub fn to_ship(&self, world: Vector3<f64>) -> Vector3<f64> {
        self.rotation().inverse() * (world - self.position_ned)
    }

    /// The velocity of a point fixed in the ship, NED.
    pub fn point_velocity(&self, ship_point: Vector3<f64>) -> Vector3<f64> {
        // Small-angle rates: body rates ≈ (roll rate, pitch rate, 0) (the ship holds its
        // heading).
        let omega_body = Vector3::new(self.roll_rate, self.pitch_rate, 0.0);
        self.velocity_ned + self.rotation() * omega_body.cross(&ship_point)
    }
}

impl Ship {
    pub fn new(params: ShipParams, speed_mps: f64, heading_rad: f64, origin_ne: (f64, f64), waves: Waves) -> Result<Self, SeaError> {
        params.validate()?;
        if !(speed_mps.is_finite() && (0.0..=params.max_speed_mps).contains(&speed_mps)) {
            return Err(SeaError { field: "speed_mps", reason: format!("{speed_mps} m/s is outside the vessel's 0–{} m/s", params.max_speed_mps) });
        }
        let responses = waves.components.iter().map(|w| Self::response(&params, speed_mps, heading_rad, waves.direction_rad, w)).collect();
        Ok(Self { params, speed_mps, heading_rad, origin_ne, waves, responses })
    }

    pub fn waves(&self) -> &Waves {
        &self.waves
    }

    pub fn responses(&self) -> &[ComponentResponse] {
        &self.responses
    }

    /// The transfer functions for one component (see the module's notes).
    pub fn response(p: &ShipParams, speed: f64, heading: f64, wave_dir: f64, w: &WaveComponent) -> ComponentResponse {
        // β: the wave's direction relative to the ship's heading (0: following seas).
        let beta = wave_dir - heading;
        let (kx, ky) = (w.k * beta.cos(), w.k * beta.sin());
        // Signed: in following seas faster than the ship's speed along them it is
        // negative (the ship overtakes the waves).
        let raw = w.omega_rad_s - w.k * speed * beta.cos();
        let encounter = if raw < 0.0 { raw.min(-1e-3) } else { raw.max(1e-3) };
        let sign = encounter.signum();
        let decay = (-w.k * p.draft_m).exp();
        let (ix0, ix1) = moments(kx, p.length_m / 2.0);
        let (iy0, iy1) = (moments(ky, p.beam_m / 2.0).0, moments(ky, p.beam_m / 2.0).1);
        let area = p.length_m * p.beam_m;
        // Quasi-static responses: force / (ρ g A_wp), moments / (ρ g I_wp).
        let heave = decay * ix0 * iy0 / area;
        let pitch = decay * ix1 * iy0 / (p.beam_m * p.length_m.powi(3) / 12.0);
        let roll = decay * ix0 * iy1 / (p.length_m * p.beam_m.powi(3) / 12.0);
        let [wh, wp, wr] = p.natural_frequencies();
        let amplify = |wn: f64, zeta: f64| {
            let r = encounter.abs() / wn;
            let re = 1.0 - r * r;
            let im = 2.0 * zeta * r;
            // The lag is a lag in |ω_e|·t; cos(ω_e t + φ) runs backwards when ω_e < 0.
            (1.0 / (re * re + im * im).sqrt(), -sign * im.atan2(re))
        };
        let (ah, ph) = amplify(wh, p.heave_damping);
        let (ap, pp) = amplify(wp, p.pitch_damping);
        let (ar, pr) = amplify(wr, p.roll_damping);
        // A wave crest (cos = 1) at midships lifts the ship. The surface along the hull
        // is ζ·cos(ω_e t + φ − k(x cos β + y sin β)); its moments ∫x e^{−ikx} = −i·I1 are
        // 90° out of phase with the heave: pitch (bow up positive) = q·sin(arg), roll
        // (starboard down positive; a rise to starboard rolls to port) = −r·sin(arg).
        ComponentResponse {
            encounter_rad_s: encounter,
            heave: (heave.abs() * ah, ph + if heave < 0.0 { std::f64::consts::PI } else { 0.0 }),
            pitch: (pitch.abs() * ap, pp + if pitch < 0.0 { std::f64::consts::FRAC_PI_2 } else { -std::f64::consts::FRAC_PI_2 }),
            roll: (roll.abs() * ar, pr + if roll < 0.0 { -std::f64::consts::FRAC_PI_2 } else { std::f64::consts::FRAC_PI_2 }),
        }
    }

    /// Where the ship is and how it lies at `t` s.
    pub fn pose(&self, t: f64) -> ShipPose {
        let (s, c) = self.heading_rad.sin_cos();
        let along = self.speed_mps * t;
        let (mut heave, mut pitch, mut roll, mut heave_rate, mut pitch_rate, mut roll_rate) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (w, r) in self.waves.components.iter().zip(&self.responses) {
            let arg = r.encounter_rad_s * t + w.phase_rad;
            let term = |(mag, ph): (f64, f64)| (w.amplitude_m * mag * (arg + ph).cos(), -w.amplitude_m * mag * r.encounter_rad_s * (arg + ph).sin());
            let (h, hd) = term(r.heave);
            let (p, pd) = term(r.pitch);
            let (q, qd) = term(r.roll);
            heave += h;
            heave_rate += hd;
            pitch += p;
            pitch_rate += pd;
            roll += q;
            roll_rate += qd;
        }
        ShipPose {
            position_ned: Vector3::new(self.origin_ne.0 + along * c, self.origin_ne.1 + along * s, -heave),
            velocity_ned: Vector3::new(self.speed_mps * c, self.speed_mps * s, -heave_rate),
            heading_rad: self.heading_rad,
            pitch_rad: pitch,
            roll_rad: roll,
            pitch_rate,
            roll_rate,
        }
    }

    /// The waves' elevation at a point (m, up), in the frame the waves are drawn in: the
    /// ship's encounter phases hold at midships, so the surface is sampled along the
    /// wave's direction from the ship's position at `t`.
    pub fn sea_surface(&self, north_m: f64, east_m: f64, t: f64) -> f64 {
        // Midships' horizontal place (the pose's, without the motions it does not need).
        let (hs, hc) = self.heading_rad.sin_cos();
        let (x0, y0) = (self.origin_ne.0 + self.speed_mps * t * hc, self.origin_ne.1 + self.speed_mps * t * hs);
        let (s, c) = self.waves.direction_rad.sin_cos();
        let dx = (north_m - x0) * c + (east_m - y0) * s;
        self.waves.components.iter().zip(&self.responses).map(|(w, r)| w.amplitude_m * (r.encounter_rad_s * t + w.phase_rad - w.k * dx).cos()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rng() -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(11)
    }

    #[test]
    fn sea_state_bands_and_their_refusal() {
        assert_eq!(significant_height(4, 0.5).unwrap(), 1.875);
        assert_eq!(significant_height(3, 0.0).unwrap(), 0.5);
        assert_eq!(significant_height(9, 0.5).unwrap_err().field, "sea_state");
    }

    #[test]
    fn the_realisation_carries_the_spectrum_s_energy() {
        // m0 = ∫S dω = H_s²/16 for the one-parameter spectrum.
        for hs in [0.9, 1.875, 3.25] {
            let w = Waves::pierson_moskowitz(hs, 0.0, 64, &mut rng());
            let m0: f64 = w.components.iter().map(|c| c.amplitude_m * c.amplitude_m / 2.0).sum();
            assert!((4.0 * m0.sqrt() - hs).abs() / hs < 0.01, "H_s {hs}: 4√m0 = {}", 4.0 * m0.sqrt());
            // The time series' variance over a long record matches.
            let n = 20_000;
            let var: f64 = (0..n).map(|i| w.elevation(0.0, 0.0, i as f64 * 0.37).powi(2)).sum::<f64>() / n as f64;
            assert!((var / m0 - 1.0).abs() < 0.1, "variance {var} against m0 {m0}");
        }
        // The peak period: ω_p = (4B/5)^¼.
        let hs: f64 = 1.875;
        let wp = (4.0 * 3.11 / (5.0 * hs * hs)).powf(0.25);
        assert!(pm_spectrum(hs, wp) > pm_spectrum(hs, wp * 0.9) && pm_spectrum(hs, wp) > pm_spectrum(hs, wp * 1.1));
    }

    #[test]
    fn in_long_waves_the_ship_follows_the_surface() {
        let p = ShipParams::default();
        let long = |omega: f64| WaveComponent { amplitude_m: 1.0, omega_rad_s: omega, k: omega * omega / G, phase_rad: 0.0 };
        let w = long(0.15);
        // Head seas: heave → 1, pitch → the slope k·ζ, no roll.
        let r = Ship::response(&p, 0.0, 0.0, std::f64::consts::PI, &w);
        assert!((r.heave.0 - 1.0).abs() < 0.03, "{r:?}");
        assert!((r.pitch.0 / w.k - 1.0).abs() < 0.05 && r.roll.0 < 1e-9, "{r:?}");
        // Beam seas: roll → the slope.
        let r = Ship::response(&p, 0.0, 0.0, std::f64::consts::FRAC_PI_2, &w);
        assert!((r.roll.0 / w.k - 1.0).abs() < 0.05 && r.pitch.0 < 1e-9, "{r:?}");
        // In time: pitch is the slope along the hull (bow up where the sea rises ahead),
        // roll minus the slope across it (a rise to starboard rolls the ship to port).
        for beta in [std::f64::consts::PI, 2.5, 1.2] {
            let waves = Waves { significant_height_m: 0.0, direction_rad: beta, components: vec![w] };
            let ship = Ship::new(p.clone(), 0.0, 0.0, (0.0, 0.0), waves).unwrap();
            for t in [0.0, 3.0, 7.5, 20.0] {
                let pose = ship.pose(t);
                let d = 0.01;
                let along = (ship.sea_surface(d, 0.0, t) - ship.sea_surface(-d, 0.0, t)) / (2.0 * d);
                let across = (ship.sea_surface(0.0, d, t) - ship.sea_surface(0.0, -d, t)) / (2.0 * d);
                assert!((pose.pitch_rad - along).abs() < 0.1 * w.k, "β {beta} t {t}: pitch {} slope {along}", pose.pitch_rad);
                assert!((pose.roll_rad + across).abs() < 0.1 * w.k, "β {beta} t {t}: roll {} slope {across}", pose.roll_rad);
                assert!((-pose.position_ned.z - ship.sea_surface(0.0, 0.0, t)).abs() < 0.1, "heave follows the surface");
            }
        }
        // Short waves average out over the hull.
        let r = Ship::response(&p, 0.0, 0.0, std::f64::consts::PI, &long(2.5));
        assert!(r.heave.0 < 0.05 && r.pitch.0 < 0.01, "{r:?}");
    }

    #[test]
    fn deck_motion_at_sea_state_4_is_that_of_a_small_ship() {
        let hs = significant_height(4, 0.5).unwrap();
        let waves = Waves::pierson_moskowitz(hs, 135f64.to_radians(), 48, &mut rng());
        let ship = Ship::new(ShipParams::default(), 5.0, 0.0, (0.0, 0.0), waves).unwrap();
        let (mut h2, mut p2, mut r2, n) = (0.0, 0.0, 0.0, 6000);
        for i in 0..n {
            let pose = ship.pose(i as f64 * 0.2);
            h2 += pose.position_ned.z.powi(2);
            p2 += pose.pitch_rad.powi(2);
            r2 += pose.roll_rad.powi(2);
        }
        let sig = |s: f64| 2.0 * (s / n as f64).sqrt();
        let (heave, pitch, roll) = (sig(h2), sig(p2).to_degrees(), sig(r2).to_degrees());
        // Significant amplitudes (2σ): heave under the waves' own H_s/2, pitch and roll a
        // few degrees (a 40-m hull in 1.9-m seas quartering from the bow).
        assert!(heave > 0.2 && heave < hs / 2.0 * 1.2, "heave {heave} m");
        assert!(pitch > 0.3 && pitch < 6.0, "pitch {pitch}°");
        assert!(roll > 0.5 && roll < 15.0, "roll {roll}°");
        // The ship moves at its speed, and the pose's rates are the derivatives.
        let (a, b) = (ship.pose(10.0), ship.pose(10.001));
        assert!((b.position_ned.x - a.position_ned.x - 0.005).abs() < 1e-6);
        assert!(((b.pitch_rad - a.pitch_rad) / 0.001 - a.pitch_rate).abs() < 1e-3);
        assert!(((b.position_ned.z - a.position_ned.z) / 0.001 - a.velocity_ned.z).abs() < 1e-3);
    }

    #[test]
    fn bad_ship_settings_are_named() {
        let calm = || Waves::pierson_moskowitz(0.0, 0.0, 8, &mut rng());
        let err = Ship::new(ShipParams::default(), 12.0, 0.0, (0.0, 0.0), calm()).unwrap_err();
        assert_eq!(err.field, "speed_mps");
        assert!(err.reason.contains("0–10"), "{err}");
        let p = ShipParams { pad_x_m: -19.0, ..Default::default() };
        assert_eq!(p.validate().unwrap_err().field, "pad_x_m");
        let p = ShipParams { superstructure_aft_m: -13.0, ..Default::default() };
        assert_eq!(p.validate().unwrap_err().field, "superstructure_aft_m");
    }
}
