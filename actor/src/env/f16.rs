//! Paper 003 §4.1: the F-16 heading-and-altitude task. From 30,000 ft at u = 750 ft/s
//! (v = w = 0, wings level, pitch 0, a random heading: Table 1) the agent must reach
//! heading ψc = 0° and altitude hc = 27,000 ft within tT = 30 s, wings level and fuselage
//! horizontal, through the primary controls (Eq. 20: aileron, elevator, rudder, throttle),
//! which the F-16's flight-control system filters. One decision every 0.2 s (Table 2),
//! 150 per episode (Table 4).
//!
//! The reward (Eq. 41) sums a penalty function of each error of Table 3 — altitude, roll
//! rate, pitch rate, roll, pitch and heading — the hyperbolic one of Eq. (40) (the paper's
//! choice) or the logarithmic barrier of Eq. (39); an episode ending with the altitude more
//! than 2,000 ft off gets −1,000 (§4.1). Table 3 gives no units: Glidepath reads the
//! errors in the units the paper states its conditions in, feet for altitude and radians
//! (per second) for angles and rates.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::space::Space;
use super::{Env, EnvError, Step};
use crate::fdm::f16::{Engine, F16Simulation, FlightControlSystem, PilotCommands, F16};
use crate::fdm::rigid_body::RigidBodyState;
use crate::fdm::units::{FT_TO_M, M_TO_FT};
use crate::fdm::{wrap_pi, SimConfig, WindConfig};

/// A penalty function of one error (§3.11). Neither is ever positive.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Penalty {
    /// Eq. (40): λ(x − x_min) − √(λ²(x − x_min)² + τ²) + λ(x_max − x) − √(λ²(x_max − x)² + τ²);
    /// nearly flat inside [x_min, x_max], slope ∓λ·2 outside.
    Hyperbolic { min: f64, max: f64, lambda: f64, tau: f64 },
    /// Eq. (39): max(r_min, C·log[(x − x_min)(x_max − x) / ¼(x_max − x_min)²]) inside
    /// [x_min, x_max], 0 at its centre; r_min outside.
    Logarithmic { min: f64, max: f64, r_min: f64, c: f64 },
}

impl Penalty {
    pub fn eval(&self, x: f64) -> f64 {
        match *self {
            Penalty::Hyperbolic { min, max, lambda, tau } => {
                let (a, b) = (lambda * (x - min), lambda * (max - x));
                a - (a * a + tau * tau).sqrt() + b - (b * b + tau * tau).sqrt()
            }
            Penalty::Logarithmic { min, max, r_min, c } => {
                if x <= min || x >= max {
                    return r_min;
                }
                let inside = (x - min) * (max - x) / (0.25 * (max - min).powi(2));
                (c * inside.ln()).max(r_min)
            }
        }
    }

    fn validate(&self, field: &str) -> Result<(), EnvError> {
        let (min, max, shape) = match *self {
            Penalty::Hyperbolic { min, max, lambda, tau } => (min, max, [lambda, tau]),
            Penalty::Logarithmic { min, max, r_min, c } => {
                if !(r_min.is_finite() && r_min < 0.0) {
                    return Err(EnvError::InvalidSetting { field: format!("{field}.r_min"), reason: format!("must be a negative number, got {r_min}") });
                }
                (min, max, [c, 0.0])
            }
        };
        if !(min.is_finite() && max.is_finite() && min < max) {
            return Err(EnvError::InvalidSetting { field: field.into(), reason: format!("needs min < max, got [{min}, {max}]") });
        }
        if shape.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(EnvError::InvalidSetting { field: field.into(), reason: "shape parameters must be non-negative numbers".into() });
        }
        Ok(())
    }
}

/// Which penalty family the reward uses, with Table 3's bounds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardForm {
    /// Eq. (40) with Table 3's λ and τ: the paper's trained agent.
    #[default]
    Hyperbolic,
    /// Eq. (39) over the same bounds, r_min −5 and C 1 (Fig. 10, left): the variant the
    /// paper tried first.
    Logarithmic,
}

/// The six errors of Table 3, in that order.
pub const ERRORS: [&str; 6] = ["altitude", "roll_rate", "pitch_rate", "roll", "pitch", "heading"];

/// Table 3: (x_min, x_max, λ) per error; τ = 0 for all.
const TABLE_3: [(f64, f64, f64); 6] = [(-5.0, 5.0, 1.0 / 398.0), (-0.1, 0.1, 125.0 / 78.0), (-0.1, 0.1, 125.0 / 78.0), (-0.02, 0.02, 125.0 / 78.0), (-0.02, 0.02, 125.0 / 78.0), (-0.02, 0.02, 125.0 / 78.0)];

impl RewardForm {
    pub fn penalties(self) -> [Penalty; 6] {
        TABLE_3.map(|(min, max, lambda)| match self {
            RewardForm::Hyperbolic => Penalty::Hyperbolic { min, max, lambda, tau: 0.0 },
            RewardForm::Logarithmic => Penalty::Logarithmic { min, max, r_min: -5.0, c: 1.0 },
        })
    }
}

/// The task, Tables 1–4 by default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadingAltitudeConfig {
    pub initial_altitude_ft: f64,
    pub initial_u_fps: f64,
    pub target_altitude_ft: f64,
    pub target_heading_deg: f64,
    /// Seconds between decisions (Table 2).
    pub sample_time_s: f64,
    /// Decisions per episode (Table 4): 150 × 0.2 s = tT = 30 s.
    pub max_steps: usize,
    pub physics_hz: f64,
    pub reward: RewardForm,
    /// Added at tT when the altitude error exceeds `miss_altitude_ft` (§4.1).
    pub miss_penalty: f64,
    pub miss_altitude_ft: f64,
}

impl Default for HeadingAltitudeConfig {
    fn default() -> Self {
        Self {
            initial_altitude_ft: 30_000.0,
            initial_u_fps: 750.0,
            target_altitude_ft: 27_000.0,
            target_heading_deg: 0.0,
            sample_time_s: 0.2,
            max_steps: 150,
            physics_hz: 120.0,
            reward: RewardForm::Hyperbolic,
            miss_penalty: -1000.0,
            miss_altitude_ft: 2000.0,
        }
    }
}

impl HeadingAltitudeConfig {
    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |field: &str, reason: String| Err(EnvError::InvalidSetting { field: field.into(), reason });
        for (field, v) in [("initial_altitude_ft", self.initial_altitude_ft), ("initial_u_fps", self.initial_u_fps), ("target_altitude_ft", self.target_altitude_ft), ("sample_time_s", self.sample_time_s), ("physics_hz", self.physics_hz), ("miss_altitude_ft", self.miss_altitude_ft)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be a positive number, got {v}"));
            }
        }
        if self.initial_altitude_ft > 60_000.0 || self.target_altitude_ft > 60_000.0 {
            return bad("initial_altitude_ft", "the atmosphere and engine tables end at 60,000 ft".into());
        }
        if !self.target_heading_deg.is_finite() || !self.miss_penalty.is_finite() {
            return bad("target_heading_deg", "target heading and miss penalty must be finite".into());
        }
        if self.max_steps == 0 {
            return bad("max_steps", "must be at least 1".into());
        }
        let per_decision = self.sample_time_s * self.physics_hz;
        if (per_decision - per_decision.round()).abs() > 1e-9 || per_decision.round() < 1.0 {
            return bad("sample_time_s", format!("must be a whole number of physics steps ({per_decision} at {} Hz)", self.physics_hz));
        }
        Ok(())
    }
}

/// What an F-16 step reports beside the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct F16Info {
    pub altitude_ft: f64,
    pub heading_error_rad: f64,
    /// Each error's penalty this step, in [`ERRORS`]' order.
    pub penalties: [f64; 6],
    /// At tT: whether the altitude ended within `miss_altitude_ft` of the target (§4.1's
    /// line between an attained and an unattained control target).
    pub within_altitude: Option<bool>,
}

pub struct HeadingAltitudeEnv {
    config: HeadingAltitudeConfig,
    aircraft: Arc<F16>,
    penalties: [Penalty; 6],
    obs_space: Space,
    act_space: Space,
    rng: ChaCha8Rng,
    sim: Option<F16Simulation>,
    commands: PilotCommands,
    steps: usize,
}

/// Observation (Eq. 43): errors Δh (ft), Δφ, Δθ, Δψ (rad), Δp, Δq (rad/s); α, β (rad);
/// the normalised commands δ̃T, δ̃a, δ̃e, δ̃r and the trailing-edge flap δ̃f.
pub const OBS_DIM: usize = 13;

impl HeadingAltitudeEnv {
    pub fn new(config: HeadingAltitudeConfig) -> Result<Self, EnvError> {
        config.validate()?;
        let penalties = config.reward.penalties();
        for (p, name) in penalties.iter().zip(ERRORS) {
            p.validate(&format!("reward.{name}"))?;
        }
        Ok(Self {
            aircraft: Arc::new(F16::shipped()),
            penalties,
            obs_space: Space::uniform_box(OBS_DIM, f32::NEG_INFINITY, f32::INFINITY),
            // Eq. (20) order: aileron, elevator, rudder, throttle; throttle's [−1, 1] maps
            // onto the throttle command's [0, 1] (0.5: military power).
            act_space: Space::uniform_box(4, -1.0, 1.0),
            rng: ChaCha8Rng::seed_from_u64(0),
            sim: None,
            commands: PilotCommands::default(),
            steps: 0,
            config,
        })
    }

    pub fn config(&self) -> &HeadingAltitudeConfig {
        &self.config
    }

    pub fn simulation(&self) -> Option<&F16Simulation> {
        self.sim.as_ref()
    }

    /// Table 1's initial state on heading `heading_rad`: not a trim — the paper starts
    /// from u = 750 ft/s with no incidence, and the agent's first seconds recover it.
    fn start(&self, heading_rad: f64) -> F16Simulation {
        let c = &self.config;
        let config = SimConfig { rate_hz: c.physics_hz, ..SimConfig::default() };
        let altitude = c.initial_altitude_ft * FT_TO_M;
        let state = RigidBodyState {
            pos_ned: Vector3::new(0.0, 0.0, -altitude),
            vel_body: Vector3::new(c.initial_u_fps * FT_TO_M, 0.0, 0.0),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, heading_rad),
            omega_body: Vector3::zeros(),
        };
        let air = config.atmosphere.at(altitude);
        let mach = c.initial_u_fps * FT_TO_M / air.speed_of_sound_mps;
        // A running engine at idle, as JSBSim's `set-running` leaves one at throttle 0.
        let engine = Engine::settled(&self.aircraft.engine, 0.0, mach, config.atmosphere.density_altitude_m(altitude));
        F16Simulation::new(self.aircraft.clone(), config, WindConfig::calm(), state, FlightControlSystem::new(), engine, PilotCommands::default())
    }

    fn errors(&self, sim: &F16Simulation) -> [f64; 6] {
        let s = sim.f16_state();
        let f = &s.flight;
        [
            self.config.target_altitude_ft - f.height_m * M_TO_FT,
            -f.omega_body.x,
            -f.omega_body.y,
            -f.roll_rad,
            -f.pitch_rad,
            wrap_pi(self.config.target_heading_deg.to_radians() - f.heading_rad),
        ]
    }

    fn observe(&self, sim: &F16Simulation) -> Vec<f32> {
        let s = sim.f16_state();
        let e = self.errors(sim);
        let c = &self.commands;
        [e[0], e[3], e[4], e[5], e[1], e[2], s.flight.air.alpha_rad, s.flight.air.beta_rad, c.throttle, c.aileron, c.elevator, c.rudder, s.surfaces.trailing_edge_flap]
            .iter()
            .map(|&v| v as f32)
            .collect()
    }
}

impl Env for HeadingAltitudeEnv {
    type Options = ();
    type Info = F16Info;

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, _options: Option<&()>) -> Result<Vec<f32>, EnvError> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let heading = self.rng.random_range(0.0..std::f64::consts::TAU);
        let sim = self.start(heading);
        self.commands = PilotCommands::default();
        self.steps = 0;
        let obs = self.observe(&sim);
        self.sim = Some(sim);
        Ok(obs)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step<F16Info>, EnvError> {
        if let Some(reason) = self.act_space.violation(action) {
            return Err(EnvError::InvalidAction { action: action.to_vec(), space: self.act_space.to_string(), reason });
        }
        let Some(mut sim) = self.sim.take() else { return Err(EnvError::NeedsReset) };
        let a = |i: usize| action[i] as f64;
        self.commands = PilotCommands { aileron: a(0), elevator: a(1), rudder: a(2), throttle: 0.5 * (a(3) + 1.0), ..PilotCommands::default() };
        sim.set_commands(self.commands);
        let physics = (self.config.sample_time_s * self.config.physics_hz).round() as usize;
        for _ in 0..physics {
            sim.step();
        }
        self.steps += 1;
        let errors = self.errors(&sim);
        let penalties: [f64; 6] = std::array::from_fn(|i| self.penalties[i].eval(errors[i]));
        let mut reward: f64 = penalties.iter().sum();
        let terminated = self.steps >= self.config.max_steps;
        if terminated && errors[0].abs() > self.config.miss_altitude_ft {
            reward += self.config.miss_penalty;
        }
        let obs = self.observe(&sim);
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(EnvError::NonFinite(format!("observation {i}")));
        }
        let within_altitude = terminated.then(|| errors[0].abs() <= self.config.miss_altitude_ft);
        let info = F16Info { altitude_ft: sim.flight_state().height_m * M_TO_FT, heading_error_rad: errors[5], penalties, within_altitude };
        if !terminated {
            self.sim = Some(sim);
        }
        Ok(Step { obs, reward, terminated, truncated: false, info })
    }
}

/// The classical baseline of issue 29: PID outer loops through the same FCS, from the
/// agent's own observation. Heading error → bank command → aileron (the FCS commands
/// roll rate); altitude error → pitch command → elevator (the FCS commands pitch rate and
/// load factor), with the pull a banked turn needs; rudder left to the yaw damper; the
/// throttle held. Gains are Glidepath's, chosen on the FCS's measured responses (stick
/// −0.05 held: +0.31 g; aileron 0.3: 53°/s of roll, BENCHMARKS "F-16").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingAltitudePid {
    /// Bank commanded per radian of heading error, and its limit (rad).
    pub bank_per_heading: f64,
    pub max_bank_rad: f64,
    /// Aileron per radian of bank error, and per rad/s of roll rate.
    pub aileron_per_bank: f64,
    pub aileron_per_roll_rate: f64,
    /// Pitch commanded per foot of altitude error, and its limit (rad).
    pub pitch_per_foot: f64,
    pub max_pitch_rad: f64,
    /// Stick per radian of pitch error and per rad/s of pitch rate (negative: aft).
    pub stick_per_pitch: f64,
    pub stick_per_pitch_rate: f64,
    /// Stick per g of the extra load factor a level turn needs (1/cos φ − 1).
    pub stick_per_turn_g: f64,
    /// Throttle command held, [0, 1].
    pub throttle: f64,
}

impl Default for HeadingAltitudePid {
    fn default() -> Self {
        Self {
            bank_per_heading: 2.0,
            max_bank_rad: 75f64.to_radians(),
            aileron_per_bank: 0.5,
            aileron_per_roll_rate: 0.05,
            pitch_per_foot: 0.004f64.to_radians(),
            max_pitch_rad: 12f64.to_radians(),
            stick_per_pitch: 2.0,
            stick_per_pitch_rate: 0.5,
            stick_per_turn_g: 0.15,
            throttle: 0.25,
        }
    }
}

impl HeadingAltitudePid {
    /// The action for observation `obs` ([`OBS_DIM`] values, Eq. 43's order).
    pub fn act(&self, obs: &[f32]) -> [f32; 4] {
        let o = |i: usize| obs[i] as f64;
        let (dh, roll, pitch, dpsi, p, q) = (o(0), -o(1), -o(2), o(3), -o(4), -o(5));
        let bank = (self.bank_per_heading * dpsi).clamp(-self.max_bank_rad, self.max_bank_rad);
        let aileron = self.aileron_per_bank * (bank - roll) - self.aileron_per_roll_rate * p;
        let pitch_cmd = (self.pitch_per_foot * dh).clamp(-self.max_pitch_rad, self.max_pitch_rad);
        let turn_g = 1.0 / roll.cos().abs().max(0.2) - 1.0;
        let stick = -self.stick_per_pitch * (pitch_cmd - pitch) + self.stick_per_pitch_rate * q - self.stick_per_turn_g * turn_g;
        [aileron.clamp(-1.0, 1.0) as f32, stick.clamp(-1.0, 1.0) as f32, 0.0, (2.0 * self.throttle - 1.0) as f32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_penalties_are_flat_inside_their_bounds_and_never_positive() {
        // τ = 0 (Table 3): exactly 0 inside, −2λ per unit outside.
        let h = Penalty::Hyperbolic { min: -5.0, max: 5.0, lambda: 1.0 / 398.0, tau: 0.0 };
        assert_eq!(h.eval(3.0), 0.0);
        assert!((h.eval(3005.0) + 2.0 * 3000.0 / 398.0).abs() < 1e-9);
        // Fig. 10 (right): τ = 0.5 rounds the corners and stays below 0.
        let rounded = Penalty::Hyperbolic { min: -2.0, max: 2.0, lambda: 1.0, tau: 0.5 };
        assert!(rounded.eval(0.0) < 0.0 && rounded.eval(0.0) > -0.3 && (rounded.eval(10.0) + 16.0).abs() < 0.3);
        // Fig. 10 (left): 0 at the centre, r_min at and beyond the bounds.
        let l = Penalty::Logarithmic { min: -2.0, max: 2.0, r_min: -5.0, c: 1.0 };
        assert_eq!(l.eval(0.0), 0.0);
        assert_eq!(l.eval(2.0), -5.0);
        assert!(l.eval(1.0) < 0.0 && l.eval(1.0) > -5.0);
        for x in [-100.0, -1.5, 0.3, 7.0] {
            assert!(h.eval(x) <= 0.0 && l.eval(x) <= 0.0);
        }
    }

    #[test]
    fn episodes_start_from_table_1_and_last_150_decisions() {
        let mut env = HeadingAltitudeEnv::new(HeadingAltitudeConfig::default()).unwrap();
        let obs = env.reset(Some(7), None).unwrap();
        assert_eq!(obs.len(), OBS_DIM);
        assert!((obs[0] + 3000.0).abs() < 1e-3, "Δh = hc − h: 3,000 ft above the target is −3,000: {}", obs[0]);
        let again = env.reset(Some(7), None).unwrap();
        assert_eq!(obs, again, "the same seed, the same start");
        let other = env.reset(Some(8), None).unwrap();
        assert_ne!(obs[3], other[3], "the heading is drawn per episode");
        let mut last = None;
        for k in 0..150 {
            let step = env.step(&[0.0, 0.0, 0.0, 0.0]).unwrap();
            assert!(step.reward <= 0.0);
            assert_eq!(step.terminated, k == 149);
            last = Some(step);
        }
        let last = last.unwrap();
        assert!(last.info.penalties.iter().all(|p| *p <= 0.0));
        assert_eq!(env.step(&[0.0; 4]).unwrap_err(), EnvError::NeedsReset);
    }

    #[test]
    fn an_episode_that_ends_far_from_the_target_altitude_pays_the_miss_penalty() {
        let run = |target: f64| {
            let mut env = HeadingAltitudeEnv::new(HeadingAltitudeConfig { target_altitude_ft: target, max_steps: 20, ..HeadingAltitudeConfig::default() }).unwrap();
            env.reset(Some(0), None).unwrap();
            let mut step = env.step(&[0.0; 4]).unwrap();
            while !step.terminated {
                step = env.step(&[0.0; 4]).unwrap();
            }
            (step.reward, step.info.penalties.iter().sum::<f64>())
        };
        let (far, far_penalties) = run(20_000.0);
        assert!((far - far_penalties + 1000.0).abs() < 1e-9, "10,000 ft off: −1000 on top");
        let (near, near_penalties) = run(30_000.0);
        assert!((near - near_penalties).abs() < 1e-12, "within 2,000 ft of the target: no miss penalty");
    }

    /// The baseline flies the task: from every one of 20 Table 1 starts it ends the 30 s
    /// within 2,000 ft of the target altitude (no miss penalty) and nearer the target
    /// heading than it began.
    #[test]
    fn the_pid_baseline_brings_the_f16_to_the_target_altitude_and_towards_the_heading() {
        let mut env = HeadingAltitudeEnv::new(HeadingAltitudeConfig::default()).unwrap();
        let pid = HeadingAltitudePid::default();
        let mut summary = Vec::new();
        for seed in 0..20 {
            let mut obs = env.reset(Some(seed), None).unwrap();
            let start_heading = obs[3].abs();
            let mut ret = 0.0;
            let last = loop {
                let step = env.step(&pid.act(&obs)).unwrap();
                ret += step.reward;
                obs = step.obs.clone();
                if step.terminated {
                    break step;
                }
            };
            summary.push((seed, obs[0], last.info.heading_error_rad.to_degrees(), ret));
            assert!(obs[0].abs() < 2000.0, "seed {seed}: {} ft off at tT", obs[0]);
            assert!((last.info.heading_error_rad.abs() as f32) < start_heading.max(0.05), "seed {seed}: heading error {} from {start_heading}", last.info.heading_error_rad);
        }
        eprintln!("seed, altitude error at tT (ft), heading error at tT (deg), return: {summary:.1?}");
    }

    #[test]
    fn bad_actions_and_settings_are_refused_naming_them() {
        let mut env = HeadingAltitudeEnv::new(HeadingAltitudeConfig::default()).unwrap();
        env.reset(Some(0), None).unwrap();
        let e = env.step(&[0.0, 2.0, 0.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("value 1 = 2"), "{e}");
        assert!(env.step(&[0.0; 3]).unwrap_err().to_string().contains("expected 4 values"));
        let bad = HeadingAltitudeConfig { sample_time_s: 0.013, ..HeadingAltitudeConfig::default() };
        assert!(HeadingAltitudeEnv::new(bad).err().unwrap().to_string().contains("sample_time_s"));
        let bad = HeadingAltitudeConfig { max_steps: 0, ..HeadingAltitudeConfig::default() };
        assert!(HeadingAltitudeEnv::new(bad).err().unwrap().to_string().contains("max_steps"));
    }
}
