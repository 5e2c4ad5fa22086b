//! Glidepath's F-16 against JSBSim 1.3.3's f16, which it is built from (issue 29 §1): the
//! trim at 30,000 ft and 750 ft/s and the responses to an elevator pulse, an elevator step,
//! an aileron doublet and the phugoid, each flown with the same stick inputs as
//! `actor/benches/jsbsim_f16.py`. The JSBSim figures below are that script's output,
//! measured 2026-12-23; the aim is trim within 0.2° and peaks within 10 %.
//!
//! `cargo test --release -p glidepath-tests --test f16_fidelity -- --nocapture` prints the
//! comparison table BENCHMARKS.md carries.

use std::sync::Arc;

use glidepath_actor::fdm::f16::{trim_level, F16Simulation, F16Trim, PilotCommands, F16};
use glidepath_actor::fdm::units::{FT_TO_M, LBF_TO_N};
use glidepath_actor::fdm::{Atmosphere, SimConfig, WindConfig};

/// `python actor/benches/jsbsim_f16.py` with jsbsim 1.3.3.
mod jsbsim {
    pub const TRIM_ALPHA_DEG: f64 = 2.6900;
    pub const TRIM_ELEVATOR_DEG: f64 = -0.8554;
    pub const TRIM_THROTTLE_CMD: f64 = 0.24673;
    pub const TRIM_PITCH_TRIM_CMD: f64 = -0.08006;
    pub const TRIM_THRUST_LBF: f64 = 2455.1;
    pub const PULSE_PEAK_Q_DEG_S: f64 = 5.6601;
    pub const PULSE_PEAK_NZ: f64 = 1.4879;
    pub const STEP_PEAK_Q_DEG_S: f64 = 1.4494;
    pub const STEP_PEAK_NZ: f64 = 1.3110;
    pub const DOUBLET_PEAK_P_DEG_S: f64 = 53.464;
    pub const DOUBLET_PEAK_BANK_DEG: f64 = 48.061;
    pub const PHUGOID_PERIOD_S: f64 = 112.61;
    pub const PHUGOID_DAMPING: f64 = 0.0880;
}

fn trim() -> (Arc<F16>, F16Trim) {
    let ac = Arc::new(F16::shipped());
    let trim = trim_level(&ac, &Atmosphere::default(), 30_000.0 * FT_TO_M, 750.0 * FT_TO_M).expect("trim");
    (ac, trim)
}

struct Trace {
    t: Vec<f64>,
    q_deg_s: Vec<f64>,
    p_deg_s: Vec<f64>,
    nz: Vec<f64>,
    bank_deg: Vec<f64>,
    tas_fps: Vec<f64>,
}

/// Fly `seconds` from the trim with `stick(t, bank_deg) -> (elevator, aileron)`.
fn fly(seconds: f64, stick: impl Fn(f64, f64) -> (f64, f64)) -> Trace {
    let (ac, trim) = trim();
    let mut sim: F16Simulation = trim.simulation(ac, SimConfig::default(), WindConfig::calm(), 0.0);
    let n = (seconds / sim.dt()).round() as usize;
    let mut tr = Trace { t: vec![], q_deg_s: vec![], p_deg_s: vec![], nz: vec![], bank_deg: vec![], tas_fps: vec![] };
    for _ in 0..n {
        let now = sim.f16_state();
        let (elevator, aileron) = stick(sim.time_s(), now.flight.roll_rad.to_degrees());
        sim.set_commands(PilotCommands { elevator, aileron, ..trim.commands });
        sim.step();
        let s = sim.f16_state();
        tr.t.push(sim.time_s());
        tr.q_deg_s.push(s.flight.omega_body.y.to_degrees());
        tr.p_deg_s.push(s.flight.omega_body.x.to_degrees());
        tr.nz.push(s.load_factor());
        tr.bank_deg.push(s.flight.roll_rad.to_degrees());
        tr.tas_fps.push(s.flight.air.airspeed_mps / FT_TO_M);
    }
    tr
}

fn peak_abs(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, |m: f64, x| if x.abs() > m.abs() { x } else { m })
}

fn peak(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::MIN, f64::max)
}

/// Period and damping ratio of the speed oscillation after 20 s (as the script measures).
fn phugoid(tr: &Trace) -> (f64, f64) {
    let half = tr.tas_fps.len() / 2;
    let mean = tr.tas_fps[tr.tas_fps.len() - half..].iter().sum::<f64>() / half as f64;
    let crossings: Vec<f64> =
        (1..tr.t.len()).filter(|&i| tr.t[i] > 20.0 && tr.tas_fps[i - 1] - mean < 0.0 && tr.tas_fps[i] - mean >= 0.0).map(|i| tr.t[i]).collect();
    assert!(crossings.len() >= 3, "no phugoid oscillation: {crossings:?}");
    let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    let peaks: Vec<f64> = crossings
        .windows(2)
        .map(|w| tr.t.iter().zip(&tr.tas_fps).filter(|(t, _)| **t >= w[0] && **t < w[1]).map(|(_, v)| (v - mean).abs()).fold(0.0, f64::max))
        .collect();
    let decrement = (peaks[0] / peaks[peaks.len() - 1]).ln() / (peaks.len() - 1) as f64;
    (period, decrement / (4.0 * std::f64::consts::PI.powi(2) + decrement * decrement).sqrt())
}

fn row(figure: &str, ours: f64, theirs: f64) -> f64 {
    let rel = (ours - theirs) / theirs;
    eprintln!("| {figure} | {ours:.4} | {theirs:.4} | {:+.1} % |", rel * 100.0);
    rel
}

#[test]
fn trim_at_30000_ft_and_750_fps_matches_jsbsim() {
    let (ac, t) = trim();
    let alpha = t.alpha_rad.to_degrees();
    eprintln!("| figure | Glidepath | JSBSim 1.3.3 | difference |\n|---|---|---|---|");
    eprintln!("| trim alpha (deg) | {alpha:.4} | {:.4} | {:+.3}° |", jsbsim::TRIM_ALPHA_DEG, alpha - jsbsim::TRIM_ALPHA_DEG);
    let elevator = t.elevator_rad.to_degrees();
    eprintln!("| trim elevator (deg) | {elevator:.4} | {:.4} | {:+.3}° |", jsbsim::TRIM_ELEVATOR_DEG, elevator - jsbsim::TRIM_ELEVATOR_DEG);
    let throttle = row("trim throttle command", t.commands.throttle, jsbsim::TRIM_THROTTLE_CMD);
    let pitch_trim = row("trim pitch-trim command", t.commands.pitch_trim, jsbsim::TRIM_PITCH_TRIM_CMD);
    let thrust = row("trim thrust (lbf)", t.thrust_n / LBF_TO_N, jsbsim::TRIM_THRUST_LBF);
    assert!((alpha - jsbsim::TRIM_ALPHA_DEG).abs() < 0.2, "trim alpha {alpha:.3}°");
    assert!((elevator - jsbsim::TRIM_ELEVATOR_DEG).abs() < 0.2, "trim elevator {elevator:.3}°");
    assert!(throttle.abs() < 0.1 && thrust.abs() < 0.1 && pitch_trim.abs() < 0.1);
    assert_eq!(ac.name, "General Dynamics F-16A Block 32 (JSBSim f16)");
}

#[test]
fn elevator_pulse_and_step_peaks_match_jsbsim_within_10_percent() {
    let pulse = fly(10.0, |t, _| (if (1.0..1.5).contains(&t) { -0.2 } else { 0.0 }, 0.0));
    let step = fly(10.0, |t, _| (if t >= 1.0 { -0.05 } else { 0.0 }, 0.0));
    let figures = [
        row("elevator pulse: peak pitch rate (deg/s)", peak_abs(&pulse.q_deg_s), jsbsim::PULSE_PEAK_Q_DEG_S),
        row("elevator pulse: peak load factor (g)", peak(&pulse.nz), jsbsim::PULSE_PEAK_NZ),
        row("elevator step: peak pitch rate (deg/s)", peak_abs(&step.q_deg_s), jsbsim::STEP_PEAK_Q_DEG_S),
        row("elevator step: peak load factor (g)", peak(&step.nz), jsbsim::STEP_PEAK_NZ),
    ];
    assert!(figures.iter().all(|r| r.abs() < 0.10), "{figures:?}");
}

#[test]
fn aileron_doublet_peaks_match_jsbsim_within_10_percent() {
    let doublet = fly(10.0, |t, _| (0.0, if (1.0..2.0).contains(&t) { 0.3 } else if (2.0..3.0).contains(&t) { -0.3 } else { 0.0 }));
    let figures = [
        row("aileron doublet: peak roll rate (deg/s)", peak_abs(&doublet.p_deg_s), jsbsim::DOUBLET_PEAK_P_DEG_S),
        row("aileron doublet: peak bank (deg)", peak_abs(&doublet.bank_deg), jsbsim::DOUBLET_PEAK_BANK_DEG),
    ];
    assert!(figures.iter().all(|r| r.abs() < 0.10), "{figures:?}");
}

#[test]
fn phugoid_period_matches_jsbsim_within_10_percent() {
    let tr = fly(400.0, |t, bank| (if (1.0..2.0).contains(&t) { -0.1 } else { 0.0 }, -0.02 * bank));
    let (period, damping) = phugoid(&tr);
    let rel = row("phugoid period (s)", period, jsbsim::PHUGOID_PERIOD_S);
    eprintln!("| phugoid damping ratio | {damping:.4} | {:.4} | {:+.4} |", jsbsim::PHUGOID_DAMPING, damping - jsbsim::PHUGOID_DAMPING);
    assert!(rel.abs() < 0.10, "phugoid period {period:.1} s");
    assert!(damping > 0.0, "the phugoid is damped in both");
}
