//! The engines-off glide guidance environments of paper 004 (Wöhrle et al., "Emergency
//! Pilot"): `Default`, `Wind` and `TwoActions`.
//!
//! The agent picks a heading every 0.2 s; the inner-loop autopilot flies it at the C172P
//! best-glide speed. Geometry lives in the *runway frame*: x along the landing direction,
//! y to its right, z up, origin at the target. Training keeps the runway heading at 0°;
//! deploying at another heading only rotates this frame (§5.5 step 4), so a trained policy
//! sees the same observations.
//!
//! Choices where the paper is ambiguous (each marked `Paper ambiguity` below):
//! - Area 1 is the half-plane before the target along the landing direction (x ≤ 0), from
//!   which a correct approach arrives; Area 2 is beyond it.
//! - The track error of §5.12.2 is |e_cross| + |e_vertical| (a signed sum could cancel).
//! - r_to_track = −(exp(min(e, 2 km)) − 1)/(e² − 1): the paper's −exp(e) "scaled to
//!   [0, 1]" read as a magnitude in [0, 1].
//! - r_heading (Eq. 12) = 0.5 − 2|e_ψ|/π while on-track (on-track implies |e_ψ| < 90°), so
//!   it spans [−0.5, 0.5] and the worst on-track step still earns 0.5, as §5.12.3 states.
//! - The target is drawn uniformly over the disc of the spawn radius.
//! - TwoActions keeps the 13 Default observations and appends sin/cos of heading and
//!   heading error: 17 values, the count §5.10 gives.
//! - The aircraft starts trimmed at the best-glide speed (the inner loop holds 65 KIAS),
//!   not at the 120 kt of the public code, whose engine was never really off.

use std::f64::consts::{PI, TAU};
use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Env, EnvError, Space, Step};
use crate::guidance::{DubinsGuidance, GuidanceInput};
use crate::fdm::sim::state_in_wind;
use crate::fdm::units::{FPM_TO_MPS, FT_TO_M, KT_TO_MPS, M_TO_FT};
use crate::fdm::{
    trim_glide, wrap_pi, Aircraft, Atmosphere, Autopilot, AutopilotConfig, Controls, FlightState, Geodetic,
    GlideTrim, SimConfig, Simulation, TurbulenceConfig, WindConfig,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum GlideVariant {
    /// 13 observations, one heading action (paper 004 Table 1).
    Default,
    /// Default + wind north/east and drift angle (Table 2).
    Wind,
    /// Heading as (sin, cos) in the observations and as two actions through atan2 (§5.4).
    TwoActions,
}

/// Observations `observe_plan` appends.
pub const PLAN_OBSERVATIONS: usize = 3;

impl GlideVariant {
    pub fn obs_dim(self) -> usize {
        match self {
            GlideVariant::Default => 13,
            GlideVariant::Wind => 16,
            GlideVariant::TwoActions => 17,
        }
    }
    pub fn act_dim(self) -> usize {
        if self == GlideVariant::TwoActions { 2 } else { 1 }
    }
}

/// A closed interval `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub min: f64,
    pub max: f64,
}

impl Interval {
    pub const fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }
    pub(crate) fn validate(&self, field: &str) -> Result<(), EnvError> {
        let bad = |reason: String| Err(EnvError::InvalidSetting { field: field.into(), reason });
        if !self.min.is_finite() || !self.max.is_finite() {
            return bad(format!("bounds must be finite, got [{}, {}]", self.min, self.max));
        }
        if self.min > self.max {
            return bad(format!("min {} is greater than max {}", self.min, self.max));
        }
        Ok(())
    }
    pub(crate) fn sample(&self, rng: &mut impl Rng) -> f64 {
        if self.max > self.min { rng.random_range(self.min..=self.max) } else { self.min }
    }
}

/// Curriculum parameters: runtime settings a coordinator may change between episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlideSettings {
    /// Radius of the disc around the start in which the target is placed, km (Table 3).
    pub spawn_radius_km: f64,
    /// Steady wind speed, ft/min (the paper's unit, Table 4).
    pub wind_speed_fpm: Interval,
    /// Directions the wind blows from, degrees: one interval is picked uniformly, then a
    /// direction uniformly inside it. Paper 004: from the east or the west only.
    pub wind_from_deg: Vec<Interval>,
    /// Initial height above the target, ft (§6: 2500–3500 ft).
    pub initial_altitude_ft: Interval,
    /// Dryden turbulence intensity as the wind speed at 20 ft, knots; 0 turns it off.
    pub turbulence_w20_kt: f64,
}

impl Default for GlideSettings {
    /// Phase 0 of paper 004 Tables 3–4.
    fn default() -> Self {
        Self {
            spawn_radius_km: 0.5,
            wind_speed_fpm: Interval::new(0.0, 0.0),
            wind_from_deg: vec![Interval::new(90.0, 90.0), Interval::new(270.0, 270.0)],
            initial_altitude_ft: Interval::new(2500.0, 3500.0),
            turbulence_w20_kt: 0.0,
        }
    }
}

impl GlideSettings {
    /// Paper 004 Tables 3 (spawn radius) and 4 (wind speed range) for curriculum phase 0–4.
    pub fn paper_phase(phase: usize) -> Self {
        const RADIUS_KM: [f64; 5] = [0.5, 1.0, 1.5, 2.0, 2.0];
        const WIND_FPM: [f64; 5] = [0.0, 600.0, 1200.0, 2100.0, 3000.0];
        let p = phase.min(4);
        Self { spawn_radius_km: RADIUS_KM[p], wind_speed_fpm: Interval::new(0.0, WIND_FPM[p]), ..Self::default() }
    }

    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |field: &str, reason: String| Err(EnvError::InvalidSetting { field: field.into(), reason });
        if !(self.spawn_radius_km.is_finite() && self.spawn_radius_km >= 0.0) {
            return bad("spawn_radius_km", format!("must be a non-negative distance, got {}", self.spawn_radius_km));
        }
        self.wind_speed_fpm.validate("wind_speed_fpm")?;
        if self.wind_speed_fpm.min < 0.0 {
            return bad("wind_speed_fpm", format!("a speed cannot be negative, got min {}", self.wind_speed_fpm.min));
        }
        if self.wind_from_deg.is_empty() {
            return bad("wind_from_deg", "needs at least one direction interval".into());
        }
        for d in &self.wind_from_deg {
            d.validate("wind_from_deg")?;
        }
        self.initial_altitude_ft.validate("initial_altitude_ft")?;
        if self.initial_altitude_ft.min <= 0.0 {
            return bad("initial_altitude_ft", format!("must start above the target, got min {}", self.initial_altitude_ft.min));
        }
        if !(self.turbulence_w20_kt.is_finite() && self.turbulence_w20_kt >= 0.0) {
            return bad("turbulence_w20_kt", format!("must be a non-negative speed, got {}", self.turbulence_w20_kt));
        }
        Ok(())
    }
}

/// What an episode's steps are scored with.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum GlideReward {
    /// Paper 004 §5.12: the sparse terminal rewards (Eq. 6–8) plus the dense track,
    /// on-track, Area 2 and heading terms (Eq. 15).
    Paper,
    /// The paper's sparse terminal rewards plus potential-based shaping
    /// F = γ·Φ(s') − Φ(s) with Φ = −`per_km` · d_3D (Ng, Harada and Russell 1999, the
    /// remedy paper 004 §8 proposes). Such shaping cannot change which policy is
    /// optimal, so the return cannot be raised without closing on the target — the
    /// paper's dense terms pay for flying the approach line away from it. Φ keeps its
    /// value at terminal states, so with γ = 1 an episode's shaping sums to
    /// `per_km` · (d_0 − d_T): it only strengthens the paper's own −6 · d_T for ending away
    /// from the target, and no policy earns more than by reaching it.
    Potential {
        /// The shaping's discount. Use 1: below 1 every step pays (1 − γ) · `per_km` · d
        /// for merely staying away (Φ < 0), and a PPO job learned to prolong episodes
        /// instead of ending them at the target (return +340, 0 % at-target; BENCHMARKS.md).
        gamma: f64,
        /// Shaping weight per km of 3-D distance to the target.
        per_km: f64,
    },
    /// A landing lined up with the runway (Glidepath's, for issue "the glide that lands").
    /// Φ(s) = −`per_km` · the Dubins baseline's approach mismatch in km
    /// ([`crate::guidance::DubinsGuidance::approach_mismatch_m`]: how far the aircraft's
    /// energy and pose are from a glide that ends at the target lined up). Each step
    /// earns Φ(s') − Φ(s), the potential-based shaping of Ng, Harada and Russell (1999) at
    /// γ = 1 with Φ(terminal) = 0, which leaves the optimal policy of the episodic task
    /// unchanged; the terminal reward is then
    /// - at the target from before the threshold: 2 + 8·a_ψ·a_y + Φ(s_T), where
    ///   a_ψ = max(0, 1 − |e_ψ|/`heading_scale_deg`) values the runway heading and
    ///   a_y = max(0, 1 − |y|/target radius) the centreline (the paper's heading bonus is
    ///   1 of 10), and Φ(s_T) charges what an arrival still lacks of a lined-up glide —
    ///   crosswise into the target sphere, the Dubins path back onto the final is a loop;
    /// - from beyond the threshold −10, elsewhere −6·d as in the paper, each + Φ(s_T).
    /// The two add up to Φ(s') − Φ(s) every step with Φ kept at the last state, which is
    /// how it is computed. γ = 1 because below it a negative Φ paid for staying away
    /// (BENCHMARKS.md, "Glide PPO with potential-based shaping").
    Landing {
        /// Shaping weight per km of approach mismatch.
        per_km: f64,
        /// Heading error at which an arrival's heading score reaches 0, degrees.
        heading_scale_deg: f64,
    },
}

impl GlideReward {
    fn validate(&self) -> Result<(), EnvError> {
        let bad = |field: &str, reason: String| Err(EnvError::InvalidSetting { field: field.into(), reason });
        if let GlideReward::Potential { gamma, .. } = *self {
            if !(gamma > 0.0 && gamma <= 1.0) {
                return bad("reward.gamma", format!("must be a discount in (0, 1], got {gamma}"));
            }
        }
        if let GlideReward::Potential { per_km, .. } | GlideReward::Landing { per_km, .. } = *self {
            if !(per_km.is_finite() && per_km > 0.0) {
                return bad("reward.per_km", format!("must be a positive weight, got {per_km}"));
            }
        }
        if let GlideReward::Landing { heading_scale_deg, .. } = *self {
            if !(heading_scale_deg > 0.0 && heading_scale_deg <= 180.0) {
                return bad("reward.heading_scale_deg", format!("must be an angle in (0, 180], got {heading_scale_deg}"));
            }
        }
        Ok(())
    }
}

/// What counts as a successful episode for the training service's success rates
/// (curriculum advances, checkpoint scores, the job's success target).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GlideSuccess {
    /// Reaching the target sphere (paper 004's at-target rate).
    #[default]
    AtTarget,
    /// Reaching it from before the threshold within `heading_tolerance_deg` of the runway
    /// heading: a landing a pilot would call lined up.
    LinedUp,
}

/// How the one-value heading action maps to a heading (Default and Wind variants).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingAction {
    /// Paper 004: heading = (a + 1)·π, so the runway heading sits at both ends of the
    /// action range (a = ±1) and a correction either side of it jumps across the range.
    #[default]
    Paper,
    /// heading = runway heading + a·π: the runway heading at a = 0, corrections either
    /// side of it small actions, and the jump moved to the reciprocal heading, which a
    /// landing never needs to hold.
    AboutRunway,
}

/// Fixed environment configuration (rebuild the env to change it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GlideConfig {
    pub variant: GlideVariant,
    /// Physics rate, Hz (paper 004's code: 60; Glidepath's default 120).
    pub physics_hz: f64,
    /// Agent decision rate, Hz (paper 004's code: 5).
    pub agent_hz: f64,
    /// Episode time limit, s (paper 004's code: 300).
    pub max_episode_s: f64,
    /// Approach slope of the vertical track, degrees (§5.5 step 5: 4°).
    pub approach_slope_deg: f64,
    /// At-target distance, km (§5.11: θ_target = 0.1 km).
    pub target_radius_km: f64,
    /// On-track threshold on the mean track error, km (§5.12.2: θ_on_track = 0.1).
    pub on_track_km: f64,
    /// Heading tolerance of the target bonus, degrees (§5.12.1: x_max = 10°).
    pub heading_tolerance_deg: f64,
    /// Runway (landing) heading, degrees true: 0 in training, any value when deployed.
    pub runway_heading_deg: f64,
    /// Paper 004's reward (the default), its potential-shaped variant, or the landing one.
    pub reward: GlideReward,
    /// How the Default and Wind variants' action maps to a heading.
    pub heading_action: HeadingAction,
    /// What the training service counts as a success.
    pub success: GlideSuccess,
    /// Append the classical plan to the observations: the Dubins baseline's heading
    /// command (runway frame, as sin and cos) and its approach mismatch (km). The policy
    /// then learns what to do with the plan — follow it, or do better — rather than
    /// planning a wind-corrected path from raw geometry (Johannink et al. 2019's residual
    /// idea, here as an input).
    pub observe_plan: bool,
    /// Geodetic position and elevation of the target.
    pub target: Geodetic,
    pub autopilot: AutopilotConfig,
    pub settings: GlideSettings,
}

impl Default for GlideConfig {
    fn default() -> Self {
        Self {
            variant: GlideVariant::Default,
            physics_hz: 120.0,
            agent_hz: 5.0,
            max_episode_s: 300.0,
            approach_slope_deg: 4.0,
            target_radius_km: 0.1,
            on_track_km: 0.1,
            heading_tolerance_deg: 10.0,
            runway_heading_deg: 0.0,
            reward: GlideReward::Paper,
            heading_action: HeadingAction::Paper,
            success: GlideSuccess::AtTarget,
            observe_plan: false,
            target: Geodetic { lat_deg: 0.0, lon_deg: 0.0, alt_m: 0.0 },
            autopilot: AutopilotConfig::default(),
            settings: GlideSettings::default(),
        }
    }
}

impl GlideConfig {
    pub fn physics_steps_per_action(&self) -> usize {
        (self.physics_hz / self.agent_hz).round() as usize
    }

    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |field: &str, reason: String| Err(EnvError::InvalidSetting { field: field.into(), reason });
        let positive = [
            ("physics_hz", self.physics_hz), ("agent_hz", self.agent_hz), ("max_episode_s", self.max_episode_s),
            ("target_radius_km", self.target_radius_km), ("on_track_km", self.on_track_km),
            ("heading_tolerance_deg", self.heading_tolerance_deg),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be a positive number, got {v}"));
            }
        }
        if self.agent_hz > self.physics_hz {
            return bad("agent_hz", format!("{} Hz exceeds the physics rate {} Hz", self.agent_hz, self.physics_hz));
        }
        if !(self.approach_slope_deg > 0.0 && self.approach_slope_deg < 45.0) {
            return bad("approach_slope_deg", format!("must be in (0, 45), got {}", self.approach_slope_deg));
        }
        if !self.runway_heading_deg.is_finite() {
            return bad("runway_heading_deg", "must be finite".into());
        }
        self.autopilot.validate().map_err(|e| EnvError::InvalidSetting { field: format!("autopilot.{}", e.field), reason: e.reason })?;
        self.reward.validate()?;
        self.settings.validate()
    }
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    AtTarget,
    GroundContact,
    TimeLimit,
}

/// Per-episode metrics (paper 004 Tables 5–8), reported in the last step's info.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub outcome: Outcome,
    pub at_target: bool,
    /// At the target from before the threshold within the heading tolerance (§5.12.1's
    /// x_max, 10°) of the runway heading.
    pub lined_up: bool,
    /// Whether the episode counts as a success under the config's `success`.
    pub success: bool,
    /// On-track at the end, at-target included (as the paper counts it).
    pub on_track: bool,
    pub distance_km: f64,
    pub heading_error_deg: f64,
    /// Right of the extended centreline at the end, m (signed).
    pub cross_track_m: f64,
    /// Sink rate at the end, ft/min (positive down).
    pub sink_rate_fpm: f64,
    /// Indicated airspeed at the end, kt.
    pub airspeed_kt: f64,
    /// Height above the target left at the end, ft.
    pub height_ft: f64,
    pub episode_return: f64,
    pub time_s: f64,
}

/// Step info of the glide environments.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct GlideInfo {
    /// 1 or 2 (§5.3).
    pub area: u8,
    pub on_track: bool,
    /// Heading commanded by this step's action, runway frame, rad in [0, 2π).
    pub heading_cmd_rad: f64,
    /// Present at the last step of an episode.
    pub metrics: Option<EpisodeMetrics>,
}

/// Geometry of the aircraft relative to the target in the runway frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunwayGeometry {
    /// Along the landing direction, m (negative before the target).
    pub x_m: f64,
    /// Right of the centreline, m.
    pub y_m: f64,
    /// Height above the target, m.
    pub h_m: f64,
    /// True heading minus runway heading, (−π, π].
    pub heading_error_rad: f64,
    /// Heading in the runway frame, [0, 2π).
    pub heading_rad: f64,
    pub area: u8,
    pub cross_track_km: f64,
    pub vertical_track_km: f64,
    pub distance_km: f64,
}

impl RunwayGeometry {
    /// The track error of §5.12.2 (Eq. 9), km.
    pub fn track_error_km(&self) -> f64 {
        if self.area == 1 { self.cross_track_km.abs() + self.vertical_track_km.abs() } else { self.cross_track_km.abs() }
    }
}

/// Reward memory of the previous agent step.
#[derive(Clone, Copy, Debug)]
struct Previous {
    track_error_km: f64,
    distance_km: f64,
    /// Φ of the landing reward's shaping (0 under the other rewards).
    potential: f64,
}

/// Area (§5.3) and the cross and vertical track errors (m) of a runway-frame position.
/// Eq. 1: in Area 1 the line is the extended centreline (along x), in Area 2 the
/// perpendicular through the target (along y). Eq. 2: perpendicular distance to the
/// approach-slope line rising back from the target at `slope`, zero in Area 2 (§5.12.2).
pub fn track_errors(x: f64, y: f64, h: f64, slope: f64) -> (u8, f64, f64) {
    if x <= 0.0 { (1, y, h * slope.cos() + x * slope.sin()) } else { (2, x, 0.0) }
}

pub struct GlideEnv {
    config: GlideConfig,
    aircraft: Arc<Aircraft>,
    obs_space: Space,
    act_space: Space,
    rng: ChaCha8Rng,
    sim: Simulation,
    autopilot: Autopilot,
    trim: GlideTrim,
    previous: Previous,
    episode_return: f64,
    heading_cmd_rad: f64,
    /// The episode has ended (or never begun): step() needs a reset().
    done: bool,
}

fn ned_to_runway(n: f64, e: f64, runway_heading: f64) -> (f64, f64) {
    let (s, c) = runway_heading.sin_cos();
    (n * c + e * s, -n * s + e * c)
}

impl GlideEnv {
    pub fn new(config: GlideConfig) -> Result<Self, EnvError> {
        Self::with_aircraft(config, Arc::new(Aircraft::c172p()))
    }

    pub fn with_aircraft(config: GlideConfig, aircraft: Arc<Aircraft>) -> Result<Self, EnvError> {
        config.validate()?;
        let trim = Self::trim_for(&config, &aircraft, config.settings.initial_altitude_ft.min * FT_TO_M)?;
        let obs_dim = config.variant.obs_dim() + if config.observe_plan { PLAN_OBSERVATIONS } else { 0 };
        let obs_space = Space::uniform_box(obs_dim, f32::NEG_INFINITY, f32::INFINITY);
        let act_space = Space::uniform_box(config.variant.act_dim(), -1.0, 1.0);
        let sim = Simulation::new(
            aircraft.clone(),
            Self::sim_config(&config),
            WindConfig::calm(),
            state_in_wind(Vector3::zeros(), UnitQuaternion::identity(), trim.air_velocity_body(), Vector3::zeros(), &WindConfig::calm()),
        );
        Ok(Self {
            autopilot: Autopilot::new(config.autopilot.clone(), &trim),
            config,
            aircraft,
            obs_space,
            act_space,
            rng: ChaCha8Rng::seed_from_u64(0),
            sim,
            trim,
            previous: Previous { track_error_km: 0.0, distance_km: 0.0, potential: 0.0 },
            episode_return: 0.0,
            heading_cmd_rad: 0.0,
            done: true,
        })
    }

    fn sim_config(config: &GlideConfig) -> SimConfig {
        SimConfig { rate_hz: config.physics_hz, atmosphere: Atmosphere::default(), origin: config.target, aerodynamics: true }
    }

    fn trim_for(config: &GlideConfig, ac: &Aircraft, height_m: f64) -> Result<GlideTrim, EnvError> {
        trim_glide(ac, &Atmosphere::default(), config.target.alt_m + height_m, config.autopilot.target_ias_mps())
            .map_err(|e| EnvError::InvalidSetting { field: "autopilot.target_ias_kt".into(), reason: e.to_string() })
    }

    pub fn config(&self) -> &GlideConfig {
        &self.config
    }
    pub fn settings(&self) -> &GlideSettings {
        &self.config.settings
    }

    /// Change the curriculum settings; they apply from the next reset.
    pub fn set_settings(&mut self, settings: GlideSettings) -> Result<(), EnvError> {
        settings.validate()?;
        self.config.settings = settings;
        Ok(())
    }

    pub fn flight_state(&self) -> FlightState {
        self.sim.flight_state()
    }
    /// The rigid-body state the simulation integrates (what re-simulation compares).
    pub fn body_state(&self) -> &crate::fdm::RigidBodyState {
        self.sim.state()
    }
    /// The still-air glide trim the episode started in.
    pub fn trim(&self) -> &GlideTrim {
        &self.trim
    }
    /// The steady wind of this episode.
    pub fn wind(&self) -> &WindConfig {
        self.sim.wind()
    }
    fn runway_heading(&self) -> f64 {
        self.config.runway_heading_deg.to_radians()
    }

    /// The action that commands heading `heading_rad` (runway frame).
    pub fn action_for_heading(&self, heading_rad: f64) -> Vec<f32> {
        match (self.config.variant, self.config.heading_action) {
            (GlideVariant::TwoActions, _) => vec![heading_rad.cos() as f32, heading_rad.sin() as f32],
            (_, HeadingAction::Paper) => vec![(heading_rad.rem_euclid(TAU) / PI - 1.0).clamp(-1.0, 1.0) as f32],
            (_, HeadingAction::AboutRunway) => vec![(wrap_pi(heading_rad) / PI).clamp(-1.0, 1.0) as f32],
        }
    }

    fn heading_from_action(&self, a: &[f32]) -> f64 {
        match (self.config.variant, self.config.heading_action) {
            // atan2(0, 0) = 0: a zero vector commands the runway heading.
            (GlideVariant::TwoActions, _) => (a[1] as f64).atan2(a[0] as f64).rem_euclid(TAU),
            (_, HeadingAction::Paper) => (a[0] as f64 + 1.0) * PI,
            (_, HeadingAction::AboutRunway) => (a[0] as f64 * PI).rem_euclid(TAU),
        }
    }

    /// Φ of the landing reward at the current state; 0 under the other rewards.
    fn potential(&self) -> f64 {
        match self.config.reward {
            GlideReward::Landing { per_km, .. } => {
                let mismatch_m = DubinsGuidance::default().approach_mismatch_m(&GuidanceInput::from_env(self), self.config.target_radius_km * 1000.0);
                -per_km * mismatch_m / 1000.0
            }
            _ => 0.0,
        }
    }

    pub fn geometry(&self) -> RunwayGeometry {
        let fs = self.sim.flight_state();
        let psi_r = self.runway_heading();
        let (x, y) = ned_to_runway(fs.pos_ned.x, fs.pos_ned.y, psi_r);
        let h = fs.height_m;
        let (area, cross, vertical) = track_errors(x, y, h, self.config.approach_slope_deg.to_radians());
        RunwayGeometry {
            x_m: x,
            y_m: y,
            h_m: h,
            heading_error_rad: wrap_pi(fs.heading_rad - psi_r),
            heading_rad: (fs.heading_rad - psi_r).rem_euclid(TAU),
            area,
            cross_track_km: cross / 1000.0,
            vertical_track_km: vertical / 1000.0,
            distance_km: (x * x + y * y + h * h).sqrt() / 1000.0,
        }
    }

    fn observe(&self, g: &RunwayGeometry) -> Result<Vec<f32>, EnvError> {
        let fs = self.sim.flight_state();
        let (phi, theta) = (fs.roll_rad, fs.pitch_rad);
        let w = fs.omega_body;
        let turn_rate = (w.y * phi.sin() + w.z * phi.cos()) / theta.cos();
        let mut obs = vec![
            g.cross_track_km,
            g.vertical_track_km,
            g.area as f64,
            -g.x_m / 1000.0,
            -g.y_m / 1000.0,
            -g.h_m / 1000.0,
            g.distance_km,
            g.h_m * M_TO_FT,
            -fs.climb_rate_mps * M_TO_FT,
            turn_rate,
            fs.air.airspeed_mps * M_TO_FT,
            g.heading_rad,
            g.heading_error_rad,
        ];
        match self.config.variant {
            GlideVariant::Default => {}
            GlideVariant::Wind => {
                // Wind in the runway frame so that the policy is heading-invariant (§5.5).
                let (wx, wy) = ned_to_runway(fs.wind_ned.x, fs.wind_ned.y, self.runway_heading());
                obs.extend([wx * M_TO_FT, wy * M_TO_FT, wrap_pi(fs.track_rad - fs.heading_rad)]);
            }
            GlideVariant::TwoActions => {
                obs.extend([g.heading_rad.sin(), g.heading_rad.cos(), g.heading_error_rad.sin(), g.heading_error_rad.cos()]);
            }
        }
        if self.config.observe_plan {
            let (guidance, input) = (DubinsGuidance::default(), GuidanceInput::from_env(self));
            let command = guidance.heading_command(&input);
            obs.extend([command.sin(), command.cos(), guidance.approach_mismatch_m(&input, self.config.target_radius_km * 1000.0) / 1000.0]);
        }
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(EnvError::NonFinite(format!("observation {i} = {}", obs[i])));
        }
        Ok(obs.into_iter().map(|v| v as f32).collect())
    }

    fn on_track(&self, g: &RunwayGeometry) -> bool {
        let mean_track_error = (self.previous.track_error_km + g.track_error_km()) / 2.0;
        mean_track_error < self.config.on_track_km
            && g.distance_km < self.previous.distance_km
            && g.heading_error_rad.abs() < PI / 2.0
    }

    /// Dense reward of §5.12.2–5.12.3 (Eq. 15).
    fn dense_reward(&self, g: &RunwayGeometry, on_track: bool) -> f64 {
        const E_MAX_KM: f64 = 2.0;
        let e = g.track_error_km();
        let r_to_track = -(e.min(E_MAX_KM).exp() - 1.0) / (E_MAX_KM.exp() - 1.0);
        let r_on_track = if on_track { 1.0 } else { -(e - self.previous.track_error_km) };
        let r_area2 = if g.area == 2 { -2.0 } else { 0.0 };
        let r_heading = if on_track { 0.5 - 2.0 * g.heading_error_rad.abs() / PI } else { 0.0 };
        r_to_track + r_on_track + r_area2 + r_heading
    }

    /// Sparse reward of §5.12.1 (Eq. 6–8), or the landing reward's terminal values.
    fn sparse_reward(&self, g: &RunwayGeometry, outcome: Outcome) -> f64 {
        match outcome {
            Outcome::AtTarget if g.area == 1 => {
                if let GlideReward::Landing { heading_scale_deg, .. } = self.config.reward {
                    let a_heading = (1.0 - g.heading_error_rad.abs().to_degrees() / heading_scale_deg).max(0.0);
                    let a_centreline = (1.0 - g.y_m.abs() / (self.config.target_radius_km * 1000.0)).max(0.0);
                    return 2.0 + 8.0 * a_heading * a_centreline;
                }
                let scaled = (g.heading_error_rad.abs().to_degrees() / self.config.heading_tolerance_deg).clamp(0.0, 1.0);
                9.0 + (1.0 - scaled)
            }
            Outcome::AtTarget => -10.0,
            Outcome::GroundContact | Outcome::TimeLimit => -6.0 * g.distance_km,
        }
    }
}

impl Env for GlideEnv {
    type Options = GlideSettings;
    type Info = GlideInfo;

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, options: Option<&GlideSettings>) -> Result<Vec<f32>, EnvError> {
        if let Some(s) = options {
            self.set_settings(s.clone())?;
        }
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let s = self.config.settings.clone();
        let height_m = s.initial_altitude_ft.sample(&mut self.rng) * FT_TO_M;
        let heading = self.rng.random_range(0.0..TAU);
        // Uniform over the disc: radius ∝ √u.
        let r = s.spawn_radius_km * 1000.0 * self.rng.random::<f64>().sqrt();
        let bearing = self.rng.random_range(0.0..TAU);
        let dir = s.wind_from_deg[self.rng.random_range(0..s.wind_from_deg.len())];
        let wind_from = dir.sample(&mut self.rng);
        let wind_speed = s.wind_speed_fpm.sample(&mut self.rng) * FPM_TO_MPS;
        let turbulence_seed: u64 = self.rng.random();
        let turbulence = (s.turbulence_w20_kt > 0.0)
            .then(|| TurbulenceConfig { w20_mps: s.turbulence_w20_kt * KT_TO_MPS, seed: turbulence_seed });
        let wind = WindConfig { speed_mps: wind_speed, from_deg: wind_from, turbulence };

        // Target at the NED origin; the aircraft starts at −(target offset), `r` away.
        let psi_r = self.runway_heading();
        let pos = Vector3::new(-r * (bearing + psi_r).cos(), -r * (bearing + psi_r).sin(), -height_m);
        self.trim = Self::trim_for(&self.config, &self.aircraft, height_m)?;
        let att = UnitQuaternion::from_euler_angles(0.0, self.trim.pitch_rad(), heading + psi_r);
        let state = state_in_wind(pos, att, self.trim.air_velocity_body(), Vector3::zeros(), &wind);
        self.sim = Simulation::new(self.aircraft.clone(), Self::sim_config(&self.config), wind, state);
        self.sim.set_controls(Controls { elevator: self.trim.elevator_rad, ..Default::default() });
        self.autopilot = Autopilot::new(self.config.autopilot.clone(), &self.trim);
        self.heading_cmd_rad = heading;
        self.episode_return = 0.0;
        let g = self.geometry();
        self.previous = Previous { track_error_km: g.track_error_km(), distance_km: g.distance_km, potential: self.potential() };
        self.done = false;
        self.observe(&g)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step<GlideInfo>, EnvError> {
        if self.done {
            return Err(EnvError::NeedsReset);
        }
        if let Some(reason) = self.act_space.violation(action) {
            return Err(EnvError::InvalidAction { action: action.to_vec(), space: self.act_space.to_string(), reason });
        }
        self.heading_cmd_rad = self.heading_from_action(action);
        let heading_true = self.heading_cmd_rad + self.runway_heading();
        let dt = self.sim.dt();
        let target_r_m = self.config.target_radius_km * 1000.0;
        let mut outcome = None;
        for _ in 0..self.config.physics_steps_per_action() {
            let fs = self.sim.flight_state();
            let c = self.autopilot.update(&fs, heading_true, dt);
            self.sim.set_controls(c);
            self.sim.step();
            // Terminal checks at the physics rate: 5 Hz would let the aircraft pass 7 m
            // below the ground or skip through the 100 m target sphere's edge.
            let p = self.sim.state().pos_ned;
            if p.norm() < target_r_m {
                outcome = Some(Outcome::AtTarget);
                break;
            }
            if p.z >= 0.0 {
                outcome = Some(Outcome::GroundContact);
                break;
            }
        }
        if outcome.is_none() && self.sim.time_s() >= self.config.max_episode_s - 1e-9 {
            outcome = Some(Outcome::TimeLimit);
        }
        let g = self.geometry();
        // A non-finite state cannot be stepped further: end the episode with the error.
        let obs = self.observe(&g).inspect_err(|_| self.done = true)?;
        let on_track = self.on_track(&g);
        let potential = self.potential();
        let mut reward = match self.config.reward {
            GlideReward::Paper => self.dense_reward(&g, on_track),
            GlideReward::Potential { gamma, per_km } => per_km * (self.previous.distance_km - gamma * g.distance_km),
            // Φ kept at the last state: the shaping with Φ(terminal) = 0 plus the terminal
            // reward's Φ(s_T) (see `GlideReward::Landing`).
            GlideReward::Landing { .. } => potential - self.previous.potential,
        };
        if let Some(o) = outcome {
            reward += self.sparse_reward(&g, o);
        }
        self.previous = Previous { track_error_km: g.track_error_km(), distance_km: g.distance_km, potential };
        self.episode_return += reward;
        let metrics = outcome.map(|o| {
            self.done = true;
            let at_target = o == Outcome::AtTarget;
            let lined_up = at_target && g.area == 1 && g.heading_error_rad.abs().to_degrees() <= self.config.heading_tolerance_deg;
            EpisodeMetrics {
                outcome: o,
                at_target,
                lined_up,
                success: match self.config.success {
                    GlideSuccess::AtTarget => at_target,
                    GlideSuccess::LinedUp => lined_up,
                },
                on_track: o == Outcome::AtTarget || on_track,
                distance_km: g.distance_km,
                heading_error_deg: g.heading_error_rad.abs().to_degrees(),
                cross_track_m: g.y_m,
                sink_rate_fpm: -self.sim.flight_state().climb_rate_mps / FPM_TO_MPS,
                airspeed_kt: self.sim.flight_state().cas_mps / KT_TO_MPS,
                height_ft: g.h_m * M_TO_FT,
                episode_return: self.episode_return,
                time_s: self.sim.time_s(),
            }
        });
        Ok(Step {
            obs,
            reward,
            terminated: matches!(outcome, Some(Outcome::AtTarget | Outcome::GroundContact)),
            truncated: outcome == Some(Outcome::TimeLimit),
            info: GlideInfo { area: g.area, on_track, heading_cmd_rad: self.heading_cmd_rad, metrics },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn track_errors_follow_eq_1_and_2() {
        let slope = 4f64.to_radians();
        // On the 4° slope 2 km out, 50 m right of the centreline.
        let (area, cross, vertical) = track_errors(-2000.0, 50.0, 2000.0 * slope.tan(), slope);
        assert_eq!(area, 1);
        assert!((cross - 50.0).abs() < 1e-12 && vertical.abs() < 1e-9);
        // 100 m above that point: perpendicular distance 100·cos 4°.
        let (_, _, vertical) = track_errors(-2000.0, 0.0, 2000.0 * slope.tan() + 100.0, slope);
        assert!((vertical - 100.0 * slope.cos()).abs() < 1e-9);
        // Beyond the target: distance to the perpendicular line, no vertical error.
        assert_eq!(track_errors(300.0, -40.0, 500.0, slope), (2, 300.0, 0.0));
    }

    #[test]
    fn runway_frame_rotates_with_the_runway() {
        let (x, y) = ned_to_runway(0.0, 100.0, 90f64.to_radians());
        assert!((x - 100.0).abs() < 1e-9 && y.abs() < 1e-9, "east is 'along' for runway 090");
    }
}
