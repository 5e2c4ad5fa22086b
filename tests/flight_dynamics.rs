//! Validation of the flight-dynamics core against physics and published C172P figures.

use std::sync::Arc;

use glidepath_actor::fdm::units::{FT_TO_M, G0, KT_TO_MPS};
use glidepath_actor::fdm::{
    sim::state_in_wind, trim_glide, wrap_pi, Aircraft, Atmosphere, Autopilot, AutopilotConfig, FlightState,
    GlideTrim, SimConfig, Simulation, WindConfig,
};
use nalgebra::{UnitQuaternion, Vector3};

const ALT: f64 = 3000.0 * FT_TO_M;

fn glide_sim(wind: WindConfig, heading: f64, config: SimConfig) -> (Simulation, Autopilot, GlideTrim) {
    let ac = Arc::new(Aircraft::c172p());
    let ap_cfg = AutopilotConfig::default();
    let trim = trim_glide(&ac, &config.atmosphere, ALT, ap_cfg.target_ias_mps()).expect("trim");
    let att = UnitQuaternion::from_euler_angles(0.0, trim.pitch_rad(), heading);
    let state = state_in_wind(Vector3::new(0.0, 0.0, -ALT), att, trim.air_velocity_body(), Vector3::zeros(), &wind);
    let mut sim = Simulation::new(ac, config, wind, state);
    sim.set_controls(glidepath_actor::fdm::Controls { elevator: trim.elevator_rad, ..Default::default() });
    (sim, Autopilot::new(ap_cfg, &trim), trim)
}

/// Fly with the autopilot for `seconds`, returning every flight state.
fn fly(sim: &mut Simulation, ap: &mut Autopilot, heading_cmd: impl Fn(&FlightState) -> f64, seconds: f64) -> Vec<FlightState> {
    let n = (seconds / sim.dt()).round() as usize;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let fs = sim.flight_state();
        let c = ap.update(&fs, heading_cmd(&fs), sim.dt());
        sim.set_controls(c);
        sim.step();
        out.push(sim.flight_state());
    }
    out
}

/// Published reference: Cessna 172P POH, §3 Emergency Procedures (best glide 65 KIAS,
/// flaps up) and the §5 "Maximum Glide" chart (≈ 1.5 NM per 1000 ft of height, i.e.
/// 9.1:1, propeller windmilling, zero wind) — the "about 9:1" the foundation issue names. Sink rate follows: 65 KIAS ≈ 110 ft/s TAS at
/// 3000 ft / 9.1 ≈ 12 ft/s ≈ 720 ft/min. Tolerance ±12 % on the ratio and ±15 % on the sink
/// rate: the JSBSim coefficients reproduce the POH within that, not better.
#[test]
fn engine_off_glide_at_65_kias_matches_the_poh() {
    let ac = Aircraft::c172p();
    let trim = trim_glide(&ac, &Atmosphere::default(), ALT, 65.0 * KT_TO_MPS).unwrap();
    let ratio = trim.glide_ratio();
    let sink_fpm = trim.sink_rate_mps() / FT_TO_M * 60.0;
    assert!((ratio - 9.1).abs() / 9.1 < 0.12, "trim glide ratio {ratio:.2}");
    assert!((sink_fpm - 720.0).abs() / 720.0 < 0.15, "trim sink rate {sink_fpm:.0} ft/min");
    // This model, loaded as JSBSim's c172p flies (pilot and 200 lb of fuel), measured
    // 2026-12-21: 9.25:1 and 740 ft/min. A change to the data or the trim that moves them
    // by more than 1 % is a change to the aircraft.
    assert!((ratio - 9.25).abs() / 9.25 < 0.01 && (sink_fpm - 740.0).abs() / 740.0 < 0.01, "loaded glide {ratio:.3}:1, {sink_fpm:.1} ft/min");

    // The simulator, flown by the autopilot, settles on the same glide.
    let (mut sim, mut ap, _) = glide_sim(WindConfig::calm(), 0.0, SimConfig::default());
    let track = fly(&mut sim, &mut ap, |_| 0.0, 90.0);
    let (a, b) = (&track[track.len() / 3], track.last().unwrap());
    let dist = (b.pos_ned - a.pos_ned).xy().norm();
    let lost = a.height_m - b.height_m;
    let flown_ratio = dist / lost;
    let ias_kt = b.cas_mps / KT_TO_MPS;
    eprintln!("C172P engine-off at 65 KIAS, 3000 ft: trim glide ratio {ratio:.2}, sink {sink_fpm:.0} ft/min, alpha {:.2}°, flown ratio {flown_ratio:.2}", trim.alpha_rad.to_degrees());
    assert!((ias_kt - 65.0).abs() < 1.0, "autopilot holds 65 KIAS, flies {ias_kt:.1}");
    assert!((flown_ratio - ratio).abs() / ratio < 0.02, "flown {flown_ratio:.2} vs trim {ratio:.2}");
    assert!(b.roll_rad.abs() < 0.01 && wrap_pi(b.heading_rad).abs() < 0.01);
}

#[test]
fn aerodynamics_off_conserves_energy_and_quaternion_norm() {
    let config = SimConfig { aerodynamics: false, ..Default::default() };
    let (sim, _, _) = glide_sim(WindConfig::calm(), 1.0, config);
    // Give it a tumble so the attitude integration is exercised too.
    let mut s = *sim.state();
    s.omega_body = Vector3::new(0.4, -0.2, 0.3);
    let sim_ac = sim.aircraft().clone();
    let mut sim = Simulation::new(sim_ac, SimConfig { aerodynamics: false, ..Default::default() }, WindConfig::calm(), s);
    let ac = sim.aircraft().clone();
    let energy = |sim: &Simulation| {
        let st = sim.state();
        0.5 * ac.mass_kg * st.vel_body.norm_squared() + ac.mass_kg * G0 * (-st.pos_ned.z)
            + 0.5 * st.omega_body.dot(&(ac.inertia * st.omega_body))
    };
    let e0 = energy(&sim);
    for _ in 0..120 * 20 {
        sim.step();
        assert!((sim.state().attitude.quaternion().norm() - 1.0).abs() < 1e-12);
    }
    let e1 = energy(&sim);
    assert!((e1 - e0).abs() / e0 < 1e-9, "energy drift {:.3e}", (e1 - e0) / e0);
}

/// A coordinated steady turn at bank φ and true airspeed V turns at g·tanφ/V; the
/// autopilot's bank limit is a setting (default 20°).
#[test]
fn steady_turn_rate_is_g_tan_phi_over_v() {
    for bank_limit_deg in [20.0, 30.0] {
        let (mut sim, _, trim) = glide_sim(WindConfig::calm(), 0.0, SimConfig::default());
        let cfg = AutopilotConfig { bank_limit_deg, ..AutopilotConfig::default() };
        let mut ap = Autopilot::new(cfg, &trim);
        // Command a heading that stays 90° ahead: the autopilot banks to its limit.
        let track = fly(&mut sim, &mut ap, |fs| fs.heading_rad + 1.5708, 60.0);
        let last = &track[track.len() - 1];
        let prev = &track[track.len() - 121];
        let rate = wrap_pi(last.heading_rad - prev.heading_rad) / 1.0;
        let phi = last.roll_rad;
        let expected = G0 * phi.tan() / last.air.airspeed_mps * last.pitch_rad.cos();
        assert!((phi.to_degrees() - bank_limit_deg).abs() < 1.0, "bank {:.2}° for limit {bank_limit_deg}°", phi.to_degrees());
        assert!((rate - expected).abs() / expected < 0.03, "turn rate {rate:.4} vs g·tanφ/V {expected:.4}");
        // Loaded (pilot on the left seat: the CG 1.34 in left of the centreline, Ixz
        // 16.7 slug·ft²) the 30° turn holds β = 0.0201 rad (1.15°), measured 2026-12-21.
        assert!(last.air.beta_rad.abs() < 0.025, "turn at limit {bank_limit_deg}° is coordinated: β = {:.4}", last.air.beta_rad);
        assert!((last.cas_mps / KT_TO_MPS - 65.0).abs() < 1.5, "airspeed held in the turn");
    }
}

/// The same air-relative flight in a steady wind drifts by exactly wind × time.
#[test]
fn steady_wind_moves_the_ground_track_by_the_wind() {
    let heading_cmd = |fs: &FlightState| if fs.time_s < 20.0 { 0.3 } else { 2.0 };
    let (mut calm, mut ap_calm, _) = glide_sim(WindConfig::calm(), 0.3, SimConfig::default());
    let wind = WindConfig::steady(12.0, 250.0);
    let (mut windy, mut ap_windy, _) = glide_sim(wind.clone(), 0.3, SimConfig::default());
    let a = fly(&mut calm, &mut ap_calm, heading_cmd, 60.0);
    let b = fly(&mut windy, &mut ap_windy, heading_cmd, 60.0);
    let w = wind.steady_ned();
    for (sa, sb) in a.iter().zip(&b).step_by(600) {
        let drift = sb.pos_ned - sa.pos_ned;
        assert!((drift - w * sa.time_s).norm() < 1e-6, "t={:.1}: drift {drift:?}", sa.time_s);
        assert!((sb.cas_mps - sa.cas_mps).abs() < 1e-9);
    }
    let last = b.last().unwrap();
    assert!((last.ground_speed_mps - a.last().unwrap().ground_speed_mps).abs() > 1.0, "wind changes ground speed");
}

/// The α̇ terms (JSBSim c172p CLadot 1.7, Cmadot −7.27) act in transients only: an elevator
/// step from the trimmed glide pitches the aircraft with its short-period mode more damped
/// than with them zeroed (Cmadot adds to Cmq's damping), and the trim is unchanged.
#[test]
fn alpha_rate_terms_damp_the_short_period_and_leave_the_trim_alone() {
    let response = |aircraft: Aircraft| {
        let ac = Arc::new(aircraft);
        let config = SimConfig::default();
        let trim = trim_glide(&ac, &config.atmosphere, ALT, AutopilotConfig::default().target_ias_mps()).expect("trim");
        let att = UnitQuaternion::from_euler_angles(0.0, trim.pitch_rad(), 0.0);
        let state = state_in_wind(Vector3::new(0.0, 0.0, -ALT), att, trim.air_velocity_body(), Vector3::zeros(), &WindConfig::calm());
        let mut sim = Simulation::new(ac, config, WindConfig::calm(), state);
        // Two degrees of up elevator (negative: trailing edge up), held for 3 s.
        sim.set_controls(glidepath_actor::fdm::Controls { elevator: trim.elevator_rad - 2f64.to_radians(), ..Default::default() });
        let q: Vec<f64> = (0..360).map(|_| {
            sim.step();
            sim.flight_state().omega_body.y
        }).collect();
        (trim, q)
    };
    let mut without = Aircraft::c172p();
    without.aero.cl_alpha_dot = 0.0;
    without.aero.cm_alpha_dot = 0.0;
    let ((trim_with, q_with), (trim_without, q_without)) = (response(Aircraft::c172p()), response(without));
    assert!((trim_with.pitch_rad() - trim_without.pitch_rad()).abs() < 1e-12 && (trim_with.elevator_rad - trim_without.elevator_rad).abs() < 1e-12);
    let peak = |q: &[f64]| q.iter().copied().fold(0.0, f64::max);
    // The overshoot: how far the pitch rate falls back from its first peak within 3 s.
    let overshoot = |q: &[f64]| {
        let at = q.iter().position(|&v| v == peak(q)).expect("a peak");
        peak(q) - q[at..].iter().copied().fold(f64::INFINITY, f64::min)
    };
    assert!(peak(&q_with) > 0.01, "up elevator pitches up: {:.4} rad/s", peak(&q_with));
    assert!(peak(&q_with) < peak(&q_without) && overshoot(&q_with) < overshoot(&q_without), "peak {:.4} vs {:.4} rad/s, overshoot {:.4} vs {:.4}", peak(&q_with), peak(&q_without), overshoot(&q_with), overshoot(&q_without));
}
