//! Paper 002: land a multirotor on a ship's deck (its UEAIRSIM environment, §4.2, on
//! Glidepath's own world: [`crate::fdm::multirotor`] and [`crate::fdm::sea`]).
//!
//! - Actions (§4.2.1): Discrete(9) as Table 1 — each a step of ±0.25 m/s on the
//!   commanded vx (forward), vy (right), vz (up), a step of ±1 °/s on the yaw rate, or
//!   hover (no change) — the command clipped to ±5 m/s and ±5 °/s; or the continuous
//!   variant, a ∈ [−1, 1]⁴ scaled by 5 (m/s, m/s, m/s, °/s). The paper gives no yaw-rate
//!   step; 1 °/s reaches the continuous variant's bound in five steps as Δv does in twenty.
//! - Observations: [`ShipDeckObservation`].
//! - Reset (§4.2.3, §4.3): the ship at a random heading; the UAV 5–20 m above the deck,
//!   up to 160 m from the pad at a random bearing, a random yaw, moving at 1 m/s in a
//!   random direction.
//! - Reward (§4.2.5, every weight 1, M the current MaxSteps): −1/M a step; −d/(d_max·M)
//!   with d the distance to the pad's centre; +1/M while the marker is in view; an
//!   obstacle penalty −(1/M)·min(1, 1 m / d_front) while something is within the
//!   frontal sensor's range; +10 for a landing on the pad with the marker in view and a
//!   descent below 0.5 m/s relative to the deck; −10 for every failure: a collision with
//!   the superstructure or the hull's side, the ocean, a touchdown off the pad, too fast
//!   or with the marker out of view, leaving the bounds, climbing above the ceiling,
//!   running out of steps (that last one reported as truncation).

pub mod camera;
pub mod guidance;
pub mod scene;

use std::collections::BTreeMap;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::glide::Interval;
use super::space::Space;
use super::tunable::{check_setting_names, Tunable};
use super::{Env, EnvError, Step};
use crate::fdm::multirotor::{Multirotor, MultirotorParams, MultirotorState, VelocityCommand};
use crate::fdm::sea::{significant_height, Ship, ShipParams, ShipPose, Waves};
use crate::fdm::wind::{TurbulenceConfig, WindConfig};

/// The command's bounds (§4.2.1): ±5 m/s, ±5 °/s.
pub const MAX_SPEED_MPS: f64 = 5.0;
pub const MAX_YAW_RATE_DEG_S: f64 = 5.0;
/// Table 1's velocity step.
pub const DELTA_V_MPS: f64 = 0.25;
pub const DELTA_YAW_RATE_DEG_S: f64 = 1.0;
/// Standard gravity, m/s² (the observation's scale for the deck's acceleration).
pub const G_MPS2: f64 = 9.80665;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShipDeckActions {
    /// Table 1's nine velocity-delta primitives.
    #[default]
    Discrete,
    /// (vx, vy, vz, yaw rate) = 5·a, a ∈ [−1, 1]⁴.
    Continuous,
}

/// What the policy sees.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShipDeckObservation {
    /// §4.2.2's features without the image (and so without the detector): velocities
    /// (forward, right, up) / 5 m/s, height above the deck / ceiling, distance to the
    /// pad / d_max, the collision flag, the frontal obstacle's distance / sensor range,
    /// and whether the marker is in the camera's view. A scalar distance gives no
    /// direction: this is the paper's observation minus what its image carried.
    Paper,
    /// `paper`'s eight, then what the paper's detector gave the policy of the pad, in
    /// the heading frame: the pad's position relative to the UAV (forward, right, up) /
    /// 50 m, its velocity relative to the UAV / 5 m/s, the held command / its bounds
    /// (the actions are steps on it), the sine and cosine of the ship's heading relative
    /// to the UAV's, the pad's vertical acceleration / g (what a deck's motion reference
    /// unit reports; with the relative velocity it gives the heave's phase, so a
    /// memoryless policy can time its touchdown), and the pad's height and vertical
    /// speed relative to the UAV again at touchdown scale, / 5 m and / 1 m/s clamped to
    /// ±1 (at / 50 m and / 5 m/s the last metres and the 0.5-m/s landing limit span a
    /// few hundredths of the input).
    #[default]
    Relative,
    /// The camera's picture — `camera.pixels`² grey levels in [0, 1], row-major, top row
    /// first, drawn by the renderer (`renderer`) — then `relative`'s values: what the
    /// paper's MultiInputPolicy took, the image and the vector.
    Image,
}

impl ShipDeckObservation {
    pub fn names(self) -> Vec<&'static str> {
        let paper = ["v_forward", "v_right", "v_up", "height", "distance", "collision", "front_distance", "marker_visible"];
        let mut names = paper.to_vec();
        if self != Self::Paper {
            names.extend(["pad_forward", "pad_right", "pad_up", "pad_v_forward", "pad_v_right", "pad_v_up", "cmd_forward", "cmd_right", "cmd_up", "cmd_yaw_rate", "ship_heading_sin", "ship_heading_cos", "pad_a_up", "pad_up_near", "pad_v_up_near"]);
        }
        names
    }
}

/// Builds the picture the `image` observation carries (Gymnasium's `render_mode`: an env
/// built without one draws nothing and cannot give images).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShipDeckRenderer {
    /// The software rasteriser of [`camera`].
    Raster,
}

/// The camera the marker is seen with: forward-looking as the paper's FPV camera,
/// pitched down so the deck below stays in view on the descent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Below the horizon, deg.
    pub pitch_down_deg: f64,
    /// The square image's field of view, deg (AirSim's default camera: 90°).
    pub fov_deg: f64,
    /// The image's side, px.
    pub pixels: u32,
    /// The marker counts as detected when its side spans at least this many pixels.
    pub min_marker_px: f64,
    /// The camera above the landing gear's contact point (the UAV's reference), m.
    pub height_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self { pitch_down_deg: 50.0, fov_deg: 90.0, pixels: 64, min_marker_px: 2.0, height_m: 0.15 }
    }
}

/// The settings a curriculum or an evaluation changes by name ([`ShipDeckEnv::SETTINGS`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShipDeckSettings {
    /// MaxSteps (§4.2.5): the episode's step limit and the reward's M.
    pub max_steps: u32,
    /// The ship's speed, m/s (0: a deck that does not move forward).
    pub vessel_speed_mps: f64,
    /// WMO sea state codes drawn from per episode (0: calm: no heave, pitch or roll).
    pub sea_state_min: u32,
    pub sea_state_max: u32,
    /// Steady wind, m/s, from a random direction.
    pub wind_speed_mps: f64,
    /// Dryden gusts by the wind at 20 ft, m/s (0: none).
    pub turbulence_w20_mps: f64,
    /// Horizontal distance of the UAV from the pad at the start, m.
    pub spawn_distance_m: Interval,
    /// Height above the deck at the start, m.
    pub spawn_height_m: Interval,
    /// The highest descent rate relative to the deck a landing may have, m/s (§4.2.5:
    /// 0.5). A setting so that training can ask for a margin the evaluation does not.
    pub max_touchdown_descent_mps: f64,
}

impl Default for ShipDeckSettings {
    fn default() -> Self {
        Self {
            max_steps: 4500,
            vessel_speed_mps: 0.0,
            sea_state_min: 0,
            sea_state_max: 0,
            wind_speed_mps: 0.0,
            turbulence_w20_mps: 0.0,
            spawn_distance_m: Interval::new(0.0, 160.0),
            spawn_height_m: Interval::new(5.0, 20.0),
            max_touchdown_descent_mps: 0.5,
        }
    }
}

fn setting(field: &str, reason: impl Into<String>) -> EnvError {
    EnvError::InvalidSetting { field: field.to_string(), reason: reason.into() }
}

impl ShipDeckSettings {
    pub fn validate(&self, ship: &ShipParams) -> Result<(), EnvError> {
        if self.max_steps == 0 {
            return Err(setting("max_steps", "must be at least 1"));
        }
        if !(self.vessel_speed_mps.is_finite() && (0.0..=ship.max_speed_mps).contains(&self.vessel_speed_mps)) {
            return Err(setting("vessel_speed_mps", format!("{} m/s is beyond the vessel's limits 0–{} m/s", self.vessel_speed_mps, ship.max_speed_mps)));
        }
        for (field, s) in [("sea_state_min", self.sea_state_min), ("sea_state_max", self.sea_state_max)] {
            significant_height(s, 0.5).map_err(|e| setting(field, e.reason))?;
        }
        if self.sea_state_min > self.sea_state_max {
            return Err(setting("sea_state_min", format!("{} is above sea_state_max {}", self.sea_state_min, self.sea_state_max)));
        }
        for (field, v) in [("wind_speed_mps", self.wind_speed_mps), ("turbulence_w20_mps", self.turbulence_w20_mps)] {
            if !(v.is_finite() && (0.0..=20.0).contains(&v)) {
                return Err(setting(field, format!("must be within 0–20 m/s (the quad flies at 5), got {v}")));
            }
        }
        if !(self.max_touchdown_descent_mps.is_finite() && self.max_touchdown_descent_mps > 0.0) {
            return Err(setting("max_touchdown_descent_mps", format!("must be a positive number, got {}", self.max_touchdown_descent_mps)));
        }
        self.spawn_distance_m.validate("spawn_distance_m")?;
        self.spawn_height_m.validate("spawn_height_m")?;
        if self.spawn_distance_m.min < 0.0 {
            return Err(setting("spawn_distance_m", "must be ≥ 0"));
        }
        if self.spawn_height_m.min < 1.0 {
            return Err(setting("spawn_height_m", "must start at least 1 m above the deck"));
        }
        Ok(())
    }

    /// These settings with `named` (name → value) applied, validated.
    pub fn with_named(&self, named: &BTreeMap<String, f64>, ship: &ShipParams) -> Result<Self, EnvError> {
        check_setting_names(named.keys(), ShipDeckEnv::SETTINGS)?;
        let mut s = self.clone();
        let count = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64 {
                Ok(v as u32)
            } else {
                Err(setting(name, format!("must be a whole number ≥ 0, got {v}")))
            }
        };
        for (name, &v) in named {
            match name.as_str() {
                "max_steps" => s.max_steps = count(name, v)?,
                "vessel_speed_mps" => s.vessel_speed_mps = v,
                "sea_state_min" => s.sea_state_min = count(name, v)?,
                "sea_state_max" => s.sea_state_max = count(name, v)?,
                "wind_speed_mps" => s.wind_speed_mps = v,
                "turbulence_w20_mps" => s.turbulence_w20_mps = v,
                "spawn_distance_max_m" => s.spawn_distance_m = Interval::new(s.spawn_distance_m.min, v),
                "max_touchdown_descent_mps" => s.max_touchdown_descent_mps = v,
                _ => s.spawn_height_m = Interval::new(s.spawn_height_m.min, v),
            }
        }
        s.validate(ship)?;
        Ok(s)
    }
}

/// `[env.task]` of a `ship_deck` job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShipDeckConfig {
    pub actions: ShipDeckActions,
    pub observation: ShipDeckObservation,
    /// One decision per this many seconds; the paper does not give its step's length.
    /// 0.1 s: Table 1's 0.25 m/s steps reach 5 m/s in 2 s, and 700 steps are 70 s, room
    /// for a 160-m approach at 5 m/s and a descent.
    pub decision_interval_s: f64,
    pub physics_hz: f64,
    /// The largest distance from the pad before the episode ends, m (d_max of the
    /// distance term).
    pub max_distance_m: f64,
    /// The ceiling above the sea, m.
    pub max_height_m: f64,
    /// The frontal obstacle sensor's range, m.
    pub front_sensor_range_m: f64,
    pub success_reward: f64,
    pub failure_penalty: f64,
    /// Potential-based shaping (Ng, Harada & Russell 1999) of the distance to the pad's
    /// centre, added to §4.2.5's reward: per_m·(d − d′) each step (γ = 1, so it sums to
    /// per_m·(d₀ − d_end) and leaves the best policy where it was). 0: the paper's reward
    /// alone, whose distance term (at most 1/M a step) and ±10 at the end leave a
    /// 160-m approach unrewarded until it lands.
    pub shaping_per_m: f64,
    /// Wave components in a sea's realisation.
    pub wave_components: usize,
    pub camera: CameraConfig,
    /// The renderer for the `image` observation; none by default (the other observations
    /// never draw).
    pub renderer: Option<ShipDeckRenderer>,
    pub multirotor: MultirotorParams,
    pub ship: ShipParams,
    /// The first episodes' settings.
    pub settings: ShipDeckSettings,
}

impl Default for ShipDeckConfig {
    fn default() -> Self {
        Self {
            actions: ShipDeckActions::Discrete,
            observation: ShipDeckObservation::Relative,
            decision_interval_s: 0.1,
            physics_hz: 50.0,
            max_distance_m: 200.0,
            max_height_m: 40.0,
            front_sensor_range_m: 20.0,
            success_reward: 10.0,
            failure_penalty: 10.0,
            shaping_per_m: 0.0,
            wave_components: 24,
            camera: CameraConfig::default(),
            renderer: None,
            multirotor: MultirotorParams::default(),
            ship: ShipParams::default(),
            settings: ShipDeckSettings::default(),
        }
    }
}

impl ShipDeckConfig {
    /// The values of the camera's picture at the start of each observation (0 without
    /// the `image` observation).
    pub fn image_len(&self) -> usize {
        if self.observation == ShipDeckObservation::Image { (self.camera.pixels as usize).pow(2) } else { 0 }
    }

    pub fn validate(&self) -> Result<(), EnvError> {
        for (field, v) in [
            ("decision_interval_s", self.decision_interval_s),
            ("physics_hz", self.physics_hz),
            ("max_distance_m", self.max_distance_m),
            ("max_height_m", self.max_height_m),
            ("front_sensor_range_m", self.front_sensor_range_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(setting(field, format!("must be a positive number, got {v}")));
            }
        }
        for (field, v) in [("success_reward", self.success_reward), ("failure_penalty", self.failure_penalty), ("shaping_per_m", self.shaping_per_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(setting(field, format!("must be a number ≥ 0, got {v}")));
            }
        }
        if self.decision_interval_s * self.physics_hz < 1.0 - 1e-9 {
            return Err(setting("physics_hz", "gives less than one physics step per decision"));
        }
        if self.wave_components == 0 || self.wave_components > 256 {
            return Err(setting("wave_components", format!("must be within 1–256, got {}", self.wave_components)));
        }
        if self.observation == ShipDeckObservation::Image && self.renderer.is_none() {
            return Err(setting("observation", "`image` asks for camera pictures, and this env is built without a renderer: set `renderer = \"raster\"`"));
        }
        let c = &self.camera;
        if !(c.fov_deg > 0.0 && c.fov_deg < 170.0 && (0.0..=90.0).contains(&c.pitch_down_deg) && c.pixels >= 8 && c.min_marker_px > 0.0 && (0.0..1.0).contains(&c.height_m)) {
            return Err(setting("camera", format!("fov_deg in (0, 170), pitch_down_deg in [0, 90], pixels ≥ 8, min_marker_px > 0, height_m in [0, 1); got {c:?}")));
        }
        self.multirotor.validate().map_err(|e| setting(&format!("multirotor.{}", e.field), e.reason))?;
        self.ship.validate().map_err(|e| setting(&format!("ship.{}", e.field), e.reason))?;
        if self.settings.spawn_distance_m.max > self.max_distance_m {
            return Err(setting("settings.spawn_distance_m", format!("reaches beyond max_distance_m ({} m)", self.max_distance_m)));
        }
        self.settings.validate(&self.ship)
    }
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShipDeckOutcome {
    Landed,
    /// On the deck, outside the pad.
    OffPad,
    /// On the pad faster than the descent limit.
    HardLanding,
    /// On the pad, the marker not in view.
    MarkerNotVisible,
    Superstructure,
    Hull,
    Ocean,
    OutOfBounds,
    Ceiling,
    TimeLimit,
}

impl ShipDeckOutcome {
    pub const ALL: [ShipDeckOutcome; 10] = [Self::Landed, Self::OffPad, Self::HardLanding, Self::MarkerNotVisible, Self::Superstructure, Self::Hull, Self::Ocean, Self::OutOfBounds, Self::Ceiling, Self::TimeLimit];

    pub fn name(self) -> &'static str {
        match self {
            Self::Landed => "landed",
            Self::OffPad => "off_pad",
            Self::HardLanding => "hard_landing",
            Self::MarkerNotVisible => "marker_not_visible",
            Self::Superstructure => "superstructure",
            Self::Hull => "hull",
            Self::Ocean => "ocean",
            Self::OutOfBounds => "out_of_bounds",
            Self::Ceiling => "ceiling",
            Self::TimeLimit => "time_limit",
        }
    }
}

/// Where and how the UAV met the deck.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Touchdown {
    /// From the pad's centre, along the deck, m.
    pub position_error_m: f64,
    /// The descent rate relative to the deck (positive: closing), m/s.
    pub relative_descent_mps: f64,
    pub marker_visible: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ShipDeckInfo {
    pub time_s: f64,
    pub uav: MultirotorState,
    pub ship: ShipPose,
    /// The pad's centre, NED.
    pub pad_ned: Vector3<f64>,
    pub distance_m: f64,
    pub marker_visible: bool,
    pub command: VelocityCommand,
    pub outcome: Option<ShipDeckOutcome>,
    pub touchdown: Option<Touchdown>,
}

/// The environment.
pub struct ShipDeckEnv {
    config: ShipDeckConfig,
    settings: ShipDeckSettings,
    obs_space: Space,
    act_space: Space,
    rng: ChaCha8Rng,
    episode: Option<Episode>,
}

struct Episode {
    uav: Multirotor,
    ship: Ship,
    time_s: f64,
    steps: u32,
    command: VelocityCommand,
    max_steps: u32,
    /// The settings' landing limit when the episode began, m/s.
    max_touchdown_descent_mps: f64,
    /// The distance to the pad after the last step (the shaping's d).
    distance_m: f64,
}

/// Geometry of one instant, what observation, reward and ending need.
struct Sensed {
    pose: ShipPose,
    pad: Vector3<f64>,
    distance: f64,
    marker_visible: bool,
    front_distance: Option<f64>,
}

impl ShipDeckEnv {
    pub const SETTINGS: &'static [&'static str] = &["max_steps", "vessel_speed_mps", "sea_state_min", "sea_state_max", "wind_speed_mps", "turbulence_w20_mps", "spawn_distance_max_m", "spawn_height_max_m", "max_touchdown_descent_mps"];

    pub fn new(config: ShipDeckConfig) -> Result<Self, EnvError> {
        config.validate()?;
        let features = config.observation.names().len();
        let pixels = config.image_len();
        let (mut low, mut high) = (vec![0.0; pixels], vec![1.0; pixels]);
        low.resize(pixels + features, f32::NEG_INFINITY);
        high.resize(pixels + features, f32::INFINITY);
        let act_space = match config.actions {
            ShipDeckActions::Discrete => Space::Discrete { n: 9 },
            ShipDeckActions::Continuous => Space::uniform_box(4, -1.0, 1.0),
        };
        Ok(Self { settings: config.settings.clone(), obs_space: Space::Box { low, high }, act_space, config, rng: ChaCha8Rng::seed_from_u64(0), episode: None })
    }

    pub fn config(&self) -> &ShipDeckConfig {
        &self.config
    }

    pub fn settings(&self) -> &ShipDeckSettings {
        &self.settings
    }

    pub fn set_settings(&mut self, settings: ShipDeckSettings) -> Result<(), EnvError> {
        settings.validate(&self.config.ship)?;
        if settings.spawn_distance_m.max > self.config.max_distance_m {
            return Err(setting("spawn_distance_max_m", format!("reaches beyond max_distance_m ({} m)", self.config.max_distance_m)));
        }
        self.settings = settings;
        Ok(())
    }

    /// The running episode's vehicle, ship and time (for the guidance baseline and
    /// recordings).
    pub fn world(&self) -> Option<(&Multirotor, &Ship, f64)> {
        self.episode.as_ref().map(|e| (&e.uav, &e.ship, e.time_s))
    }

    /// The pad's centre in the ship's frame (on the deck).
    fn pad_ship(&self) -> Vector3<f64> {
        Vector3::new(self.config.ship.pad_x_m, 0.0, -self.config.ship.freeboard_m)
    }

    fn sense(&self, e: &Episode) -> Sensed {
        let pose = e.ship.pose(e.time_s);
        let pad = pose.to_world(self.pad_ship());
        let s = e.uav.state();
        let distance = (pad - s.position_ned).norm();
        Sensed { marker_visible: self.marker_visible(&pose, s), front_distance: self.front_distance(&pose, s), pose, pad, distance }
    }

    /// Whether the marker is detected: a part of it (a point of a 5 × 5 grid over it)
    /// inside the camera's frustum, and its side spanning `min_marker_px` at its centre's
    /// range (occlusion by the superstructure is not modelled: the pad lies aft of it).
    fn marker_visible(&self, pose: &ShipPose, s: &MultirotorState) -> bool {
        let c = &self.config.camera;
        let half = self.config.ship.marker_side_m / 2.0;
        let centre = self.pad_ship();
        let focal_px = c.pixels as f64 / 2.0 / (c.fov_deg.to_radians() / 2.0).tan();
        let camera = s.position_ned - Vector3::new(0.0, 0.0, c.height_m);
        let range = (pose.to_world(centre) - camera).norm();
        if self.config.ship.marker_side_m * focal_px / range.max(1e-6) < c.min_marker_px {
            return false;
        }
        let limit = (c.fov_deg.to_radians() / 2.0).tan();
        let (pitch_s, pitch_c) = c.pitch_down_deg.to_radians().sin_cos();
        let (yaw_s, yaw_c) = s.yaw_rad.sin_cos();
        let grid = |i: u32| -half + f64::from(i) * half / 2.0;
        (0..25).map(|i| (grid(i / 5), grid(i % 5))).any(|(dx, dy)| {
            let d = pose.to_world(centre + Vector3::new(dx, dy, 0.0)) - camera;
            // Into the heading frame, then the camera pitched down: x along the view.
            let (f, r, down) = (yaw_c * d.x + yaw_s * d.y, -yaw_s * d.x + yaw_c * d.y, d.z);
            let x = pitch_c * f + pitch_s * down;
            let z = -pitch_s * f + pitch_c * down;
            x > 1e-6 && (r / x).abs() <= limit && (z / x).abs() <= limit
        })
    }

    /// The superstructure's and hull's boxes in the ship's frame (min, max corners).
    fn obstacles(&self) -> [(Vector3<f64>, Vector3<f64>); 2] {
        let p = &self.config.ship;
        let deck = -p.freeboard_m;
        let half_w = p.beam_m / 2.0 - 0.5;
        [
            (Vector3::new(p.superstructure_aft_m, -half_w, deck - p.superstructure_height_m), Vector3::new(p.superstructure_fore_m, half_w, deck)),
            (Vector3::new(-p.length_m / 2.0, -p.beam_m / 2.0, deck), Vector3::new(p.length_m / 2.0, p.beam_m / 2.0, p.draft_m)),
        ]
    }

    /// The frontal sensor: the nearest obstacle along the UAV's heading, level, within
    /// range (slab test against each box in the ship's frame).
    fn front_distance(&self, pose: &ShipPose, s: &MultirotorState) -> Option<f64> {
        let range = self.config.front_sensor_range_m;
        let origin = pose.to_ship(s.position_ned);
        let dir_world = Vector3::new(s.yaw_rad.cos(), s.yaw_rad.sin(), 0.0);
        let dir = pose.rotation().inverse() * dir_world;
        self.obstacles()
            .iter()
            .filter_map(|(lo, hi)| {
                let (mut t0, mut t1) = (0.0f64, range);
                for i in 0..3 {
                    if dir[i].abs() < 1e-12 {
                        if origin[i] < lo[i] || origin[i] > hi[i] {
                            return None;
                        }
                    } else {
                        let (a, b) = ((lo[i] - origin[i]) / dir[i], (hi[i] - origin[i]) / dir[i]);
                        t0 = t0.max(a.min(b));
                        t1 = t1.min(a.max(b));
                    }
                }
                (t0 <= t1).then_some(t0)
            })
            .min_by(f64::total_cmp)
    }

    fn observe(&self, e: &Episode, sensed: &Sensed, collision: bool) -> Vec<f32> {
        let s = e.uav.state();
        let (ys, yc) = s.yaw_rad.sin_cos();
        let heading = |v: Vector3<f64>| (yc * v.x + ys * v.y, -ys * v.x + yc * v.y, -v.z);
        let (vf, vr, vu) = heading(s.velocity_ned);
        let deck_height = -(s.position_ned.z - sensed.pad.z);
        let mut obs = vec![
            vf / MAX_SPEED_MPS,
            vr / MAX_SPEED_MPS,
            vu / MAX_SPEED_MPS,
            (deck_height / self.config.max_height_m).clamp(-1.0, 1.0),
            (sensed.distance / self.config.max_distance_m).clamp(0.0, 1.0),
            f64::from(u8::from(collision)),
            sensed.front_distance.map_or(1.0, |d| d / self.config.front_sensor_range_m),
            f64::from(u8::from(sensed.marker_visible)),
        ];
        if self.config.observation != ShipDeckObservation::Paper {
            let (pf, pr, pu) = heading(sensed.pad - s.position_ned);
            let (rf, rr, ru) = heading(sensed.pose.point_velocity(self.pad_ship()) - s.velocity_ned);
            let rel = sensed.pose.heading_rad - s.yaw_rad;
            obs.extend([pf / 50.0, pr / 50.0, pu / 50.0, rf / MAX_SPEED_MPS, rr / MAX_SPEED_MPS, ru / MAX_SPEED_MPS]);
            obs.extend([e.command.forward_mps / MAX_SPEED_MPS, e.command.right_mps / MAX_SPEED_MPS, e.command.up_mps / MAX_SPEED_MPS, e.command.yaw_rate_rad_s.to_degrees() / MAX_YAW_RATE_DEG_S, rel.sin(), rel.cos(), self.pad_accel_up(e) / G_MPS2]);
            obs.extend([(pu / 5.0).clamp(-1.0, 1.0), ru.clamp(-1.0, 1.0)]);
        }
        let features = obs.into_iter().map(|v| v as f32);
        if self.config.observation != ShipDeckObservation::Image {
            return features.collect();
        }
        let mut image = self.camera_image(&sensed.pose, s);
        image.extend(features);
        image
    }

    /// The pad's vertical acceleration now, up, m/s²: a central difference of its
    /// vertical velocity (the deck's quickest motion has a period of seconds, so the
    /// error at ±0.05 s is below 0.1 %).
    fn pad_accel_up(&self, e: &Episode) -> f64 {
        let h = 0.05;
        let v_up = |t: f64| -e.ship.pose(t).point_velocity(self.pad_ship()).z;
        (v_up(e.time_s + h) - v_up(e.time_s - h)) / (2.0 * h)
    }

    /// The camera's picture of the ship at `pose` from the UAV in state `s`.
    pub fn camera_image(&self, pose: &ShipPose, s: &MultirotorState) -> Vec<f32> {
        let c = &self.config.camera;
        let n = c.pixels as usize;
        let view = camera::View { position_ned: s.position_ned - Vector3::new(0.0, 0.0, c.height_m), yaw_rad: s.yaw_rad, pitch_down_rad: c.pitch_down_deg.to_radians(), fov_rad: c.fov_deg.to_radians(), pixels: n };
        let (mut image, mut depth) = (vec![0.0; n * n], vec![0.0; n * n]);
        camera::render(&view, pose, &self.config.ship, &mut image, &mut depth);
        image
    }

    /// The command after `action` (Table 1, or the continuous scaling).
    fn command_after(&self, held: VelocityCommand, action: &[f32]) -> Result<VelocityCommand, EnvError> {
        let bad = |reason: String| EnvError::InvalidAction { action: action.to_vec(), space: self.act_space.to_string(), reason };
        let clip_v = |v: f64| v.clamp(-MAX_SPEED_MPS, MAX_SPEED_MPS);
        let r_max = MAX_YAW_RATE_DEG_S.to_radians();
        match self.config.actions {
            ShipDeckActions::Discrete => {
                if let Some(reason) = self.act_space.violation(action) {
                    return Err(bad(reason));
                }
                let mut c = held;
                let dr = DELTA_YAW_RATE_DEG_S.to_radians();
                match action[0] as u32 {
                    0 => c.forward_mps = clip_v(c.forward_mps + DELTA_V_MPS),
                    1 => c.right_mps = clip_v(c.right_mps + DELTA_V_MPS),
                    2 => c.up_mps = clip_v(c.up_mps + DELTA_V_MPS),
                    3 => c.forward_mps = clip_v(c.forward_mps - DELTA_V_MPS),
                    4 => c.right_mps = clip_v(c.right_mps - DELTA_V_MPS),
                    5 => c.up_mps = clip_v(c.up_mps - DELTA_V_MPS),
                    6 => c.yaw_rate_rad_s = (c.yaw_rate_rad_s + dr).clamp(-r_max, r_max),
                    7 => c.yaw_rate_rad_s = (c.yaw_rate_rad_s - dr).clamp(-r_max, r_max),
                    _ => {}
                }
                Ok(c)
            }
            ShipDeckActions::Continuous => {
                if action.len() != 4 || action.iter().any(|a| !a.is_finite()) {
                    return Err(bad("expected four finite values".into()));
                }
                // Clipped to the box, as Gymnasium clips a Box action.
                let a = |i: usize| (action[i] as f64).clamp(-1.0, 1.0);
                Ok(VelocityCommand { forward_mps: MAX_SPEED_MPS * a(0), right_mps: MAX_SPEED_MPS * a(1), up_mps: MAX_SPEED_MPS * a(2), yaw_rate_rad_s: r_max * a(3) })
            }
        }
    }

    /// What the UAV met during the last physics step, if anything that ends the episode.
    fn contact(&self, e: &Episode, pose: &ShipPose, was_above_deck: bool) -> Option<(ShipDeckOutcome, Option<Touchdown>)> {
        let p = &self.config.ship;
        let s = e.uav.state();
        let local = pose.to_ship(s.position_ned);
        let [(slo, shi), _] = self.obstacles();
        let margin = 0.2; // the quad's half-span, roughly (arm 0.2275 m)
        if (0..3).all(|i| local[i] > slo[i] - margin && local[i] < shi[i] + margin) {
            return Some((ShipDeckOutcome::Superstructure, None));
        }
        let over_hull = local.x.abs() <= p.length_m / 2.0 && local.y.abs() <= p.beam_m / 2.0;
        if over_hull && local.z >= -p.freeboard_m {
            if !was_above_deck {
                return Some((ShipDeckOutcome::Hull, None));
            }
            let pad = self.pad_ship();
            let error = ((local.x - pad.x).powi(2) + (local.y - pad.y).powi(2)).sqrt();
            let relative = pose.rotation().inverse() * (s.velocity_ned - pose.point_velocity(local));
            let touchdown = Touchdown { position_error_m: error, relative_descent_mps: relative.z, marker_visible: self.marker_visible(pose, s) };
            let outcome = if error > p.pad_radius_m {
                ShipDeckOutcome::OffPad
            } else if touchdown.relative_descent_mps >= e.max_touchdown_descent_mps {
                ShipDeckOutcome::HardLanding
            } else if !touchdown.marker_visible {
                ShipDeckOutcome::MarkerNotVisible
            } else {
                ShipDeckOutcome::Landed
            };
            return Some((outcome, Some(touchdown)));
        }
        if !over_hull && -s.position_ned.z <= e.ship.sea_surface(s.position_ned.x, s.position_ned.y, e.time_s) {
            return Some((ShipDeckOutcome::Ocean, None));
        }
        let pad = pose.to_world(self.pad_ship());
        if (s.position_ned - pad).xy().norm() > self.config.max_distance_m {
            return Some((ShipDeckOutcome::OutOfBounds, None));
        }
        if -s.position_ned.z > self.config.max_height_m {
            return Some((ShipDeckOutcome::Ceiling, None));
        }
        None
    }

    fn above_deck(&self, e: &Episode, pose: &ShipPose) -> bool {
        pose.to_ship(e.uav.state().position_ned).z < -self.config.ship.freeboard_m
    }
}

/// A chosen start (`reset`'s options) in place of a random one: the UAV's place relative
/// to the pad in the ship's frame and its yaw from the ship's heading; the sea, wind and
/// the initial velocity's direction still come from the seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShipDeckStart {
    pub forward_m: f64,
    pub starboard_m: f64,
    /// Above the deck, m.
    pub height_m: f64,
    #[serde(default)]
    pub yaw_from_ship_deg: f64,
    #[serde(default)]
    pub speed_mps: f64,
}

impl ShipDeckStart {
    fn validate(&self) -> Result<(), EnvError> {
        if ![self.forward_m, self.starboard_m, self.height_m, self.yaw_from_ship_deg, self.speed_mps].iter().all(|v| v.is_finite()) {
            return Err(setting("start", format!("every value must be finite: {self:?}")));
        }
        if self.height_m <= 0.0 || !(0.0..=MAX_SPEED_MPS).contains(&self.speed_mps) {
            return Err(setting("start", format!("height_m must be above the deck and speed_mps within 0–5: {self:?}")));
        }
        Ok(())
    }
}

impl Env for ShipDeckEnv {
    type Options = ShipDeckStart;
    type Info = ShipDeckInfo;

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }

    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, options: Option<&ShipDeckStart>) -> Result<Vec<f32>, EnvError> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let st = self.settings.clone();
        let pad_local = self.pad_ship();
        let rng = &mut self.rng;
        let tau = std::f64::consts::TAU;
        let heading = rng.random::<f64>() * tau;
        let sea_state = rng.random_range(st.sea_state_min..=st.sea_state_max);
        let hs = significant_height(sea_state, rng.random()).map_err(|e| setting("sea_state_max", e.reason))?;
        let waves = Waves::pierson_moskowitz(hs, rng.random::<f64>() * tau, self.config.wave_components, rng);
        let ship = Ship::new(self.config.ship.clone(), st.vessel_speed_mps, heading, (0.0, 0.0), waves).map_err(|e| setting("vessel_speed_mps", e.reason))?;
        let pose = ship.pose(0.0);
        let pad = pose.to_world(pad_local);
        let (position, yaw) = match options {
            Some(start) => {
                start.validate()?;
                let local = pad_local + Vector3::new(start.forward_m, start.starboard_m, -start.height_m);
                (pose.to_world(local), crate::fdm::wrap_pi(heading + start.yaw_from_ship_deg.to_radians()))
            }
            None => {
                let bearing = rng.random::<f64>() * tau;
                let distance = st.spawn_distance_m.sample(rng);
                let mut height = st.spawn_height_m.sample(rng);
                let at = pad + Vector3::new(distance * bearing.cos(), distance * bearing.sin(), 0.0);
                // A start over the ship clears its superstructure by 2 m.
                let local = pose.to_ship(at);
                let p = &self.config.ship;
                if local.x.abs() <= p.length_m / 2.0 + 1.0 && local.y.abs() <= p.beam_m / 2.0 + 1.0 {
                    height = height.max(p.superstructure_height_m + 2.0);
                }
                (at - Vector3::new(0.0, 0.0, height), rng.random::<f64>() * tau - std::f64::consts::PI)
            }
        };
        let direction = rng.random::<f64>() * tau;
        let speed = options.map_or(1.0, |o| o.speed_mps);
        let velocity = Vector3::new(speed * direction.cos(), speed * direction.sin(), 0.0);
        let wind_from = rng.random::<f64>() * 360.0;
        let turbulence = (st.turbulence_w20_mps > 0.0).then(|| TurbulenceConfig { w20_mps: st.turbulence_w20_mps, seed: rng.random() });
        let wind = WindConfig { speed_mps: st.wind_speed_mps, from_deg: wind_from, turbulence };
        let uav = Multirotor::new(self.config.multirotor.clone(), MultirotorState::flying(position, velocity, yaw), &wind, self.config.physics_hz).map_err(|e| setting(&format!("multirotor.{}", e.field), e.reason))?;
        let (ys, yc) = yaw.sin_cos();
        let command = VelocityCommand { forward_mps: yc * velocity.x + ys * velocity.y, right_mps: -ys * velocity.x + yc * velocity.y, up_mps: 0.0, yaw_rate_rad_s: 0.0 };
        let mut episode = Episode { uav, ship, time_s: 0.0, steps: 0, command, max_steps: st.max_steps, max_touchdown_descent_mps: st.max_touchdown_descent_mps, distance_m: 0.0 };
        let sensed = self.sense(&episode);
        episode.distance_m = sensed.distance;
        let obs = self.observe(&episode, &sensed, false);
        self.episode = Some(episode);
        Ok(obs)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step<ShipDeckInfo>, EnvError> {
        let held = self.episode.as_ref().ok_or(EnvError::NeedsReset)?.command;
        let command = self.command_after(held, action)?;
        let mut e = self.episode.take().ok_or(EnvError::NeedsReset)?;
        let distance_before = e.distance_m;
        e.command = command;
        let substeps = (self.config.decision_interval_s * self.config.physics_hz).round().max(1.0) as usize;
        let dt = 1.0 / self.config.physics_hz;
        let mut ending = None;
        // One ship pose per substep: the one after it judges the contact and is the
        // next substep's "before".
        let mut above = self.above_deck(&e, &e.ship.pose(e.time_s));
        for _ in 0..substeps {
            e.uav.advance(&command, dt);
            e.time_s += dt;
            let pose = e.ship.pose(e.time_s);
            if let Some(c) = self.contact(&e, &pose, above) {
                ending = Some(c);
                break;
            }
            above = self.above_deck(&e, &pose);
        }
        let s = e.uav.state();
        if !(s.position_ned.iter().chain(s.velocity_ned.iter()).all(|v| v.is_finite())) {
            return Err(EnvError::NonFinite(format!("UAV state at t = {:.2} s", e.time_s)));
        }
        e.steps += 1;
        if ending.is_none() && e.steps >= e.max_steps {
            ending = Some((ShipDeckOutcome::TimeLimit, None));
        }
        let sensed = self.sense(&e);
        e.distance_m = sensed.distance;
        let m = f64::from(e.max_steps);
        let mut reward = -1.0 / m - sensed.distance / (self.config.max_distance_m * m) + self.config.shaping_per_m * (distance_before - sensed.distance);
        if sensed.marker_visible {
            reward += 1.0 / m;
        }
        if let Some(d) = sensed.front_distance {
            reward -= (1.0 / d.max(1e-3)).min(1.0) / m;
        }
        let outcome = ending.map(|(o, _)| o);
        match outcome {
            Some(ShipDeckOutcome::Landed) => reward += self.config.success_reward,
            Some(_) => reward -= self.config.failure_penalty,
            None => {}
        }
        let collision = matches!(outcome, Some(ShipDeckOutcome::Superstructure | ShipDeckOutcome::Hull | ShipDeckOutcome::Ocean));
        let obs = self.observe(&e, &sensed, collision);
        let info = ShipDeckInfo {
            time_s: e.time_s,
            uav: e.uav.state().clone(),
            ship: sensed.pose,
            pad_ned: sensed.pad,
            distance_m: sensed.distance,
            marker_visible: sensed.marker_visible,
            command,
            outcome,
            touchdown: ending.and_then(|(_, t)| t),
        };
        let truncated = outcome == Some(ShipDeckOutcome::TimeLimit);
        let terminated = outcome.is_some() && !truncated;
        if outcome.is_none() {
            self.episode = Some(e);
        }
        Ok(Step { obs, reward, terminated, truncated, info })
    }
}

impl Tunable for ShipDeckEnv {
    const SETTINGS: &'static [&'static str] = ShipDeckEnv::SETTINGS;

    fn apply_settings(&mut self, settings: &BTreeMap<String, f64>) -> Result<(), EnvError> {
        let s = self.settings.with_named(settings, &self.config.ship)?;
        self.set_settings(s)
    }

    fn outcome(info: &ShipDeckInfo) -> Option<(&'static str, bool)> {
        info.outcome.map(|o| (o.name(), o == ShipDeckOutcome::Landed))
    }
}

#[cfg(test)]
mod tests;
