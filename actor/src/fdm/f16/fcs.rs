//! The F-16's fly-by-wire flight-control system as JSBSim's f16 models it (paper 003 §2,
//! Fig. 5): stick, pedals and throttle in, surface positions out. Pitch commands a blend of
//! pitch rate and load factor with an alpha limiter, roll commands roll rate, the pedals
//! command yaw rate and lateral load; the flaps are scheduled on speed and alpha.
//!
//! It runs once per physics step on the state at the start of the step and the pilot's
//! accelerations of the step before, as JSBSim's FCS does. Every gain is a number of
//! `f16.toml`'s `[fcs]` (names there point at the JSBSim component).

use serde::Deserialize;

use crate::fdm::aircraft::{AircraftError, Table1};
use crate::fdm::units::MPS_TO_KT;

fn invalid(field: &str, reason: impl Into<String>) -> AircraftError {
    AircraftError::Invalid { field: field.to_string(), reason: reason.into() }
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FcsData {
    pub pitch_command_limits: [f64; 2],
    pub pitch_alpha_schedule: Table1,
    pub alpha_limiter_gain: f64,
    pub pitch_rate_gain: f64,
    pub load_factor_gain: f64,
    pub pitch_pid: [f64; 3],
    pub elevator_rate: f64,
    pub elevator_max_rad: f64,
    pub roll_rate_gain: f64,
    pub roll_pid: [f64; 3],
    pub aileron_max_rad: f64,
    pub aileron_rate: f64,
    pub aileron_mach_schedule: Table1,
    pub flaperon_gain: f64,
    pub yaw_rate_schedule: Table1,
    pub lateral_load_gain: f64,
    pub yaw_pid: [f64; 3],
    pub rudder_rate: f64,
    pub rudder_max_rad: f64,
    /// Below 250 kt CAS; above Mach 0.9.
    pub trailing_edge_flap_rad: [f64; 2],
    pub trailing_edge_flap_norm_gain: f64,
    pub trailing_edge_flap_rate: f64,
    /// Gear up and alpha above 15°; alpha above 5°; above Mach 0.9.
    pub leading_edge_flap_rad: [f64; 3],
    pub speedbrake_rate_deg: f64,
    pub throttle_gain: f64,
}

impl FcsData {
    pub(crate) fn validate(&self) -> Result<(), AircraftError> {
        let positive = [
            ("elevator_rate", self.elevator_rate),
            ("elevator_max_rad", self.elevator_max_rad),
            ("aileron_max_rad", self.aileron_max_rad),
            ("aileron_rate", self.aileron_rate),
            ("rudder_rate", self.rudder_rate),
            ("rudder_max_rad", self.rudder_max_rad),
            ("trailing_edge_flap_rate", self.trailing_edge_flap_rate),
            ("speedbrake_rate_deg", self.speedbrake_rate_deg),
            ("throttle_gain", self.throttle_gain),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(&format!("fcs.{name}"), format!("must be a positive number, got {v}")));
            }
        }
        let finite = [
            self.alpha_limiter_gain,
            self.pitch_rate_gain,
            self.load_factor_gain,
            self.roll_rate_gain,
            self.flaperon_gain,
            self.lateral_load_gain,
            self.trailing_edge_flap_norm_gain,
        ]
        .into_iter()
        .chain(self.pitch_pid)
        .chain(self.roll_pid)
        .chain(self.yaw_pid)
        .chain(self.trailing_edge_flap_rad)
        .chain(self.leading_edge_flap_rad);
        if finite.into_iter().any(|v| !v.is_finite()) {
            return Err(invalid("fcs", "every gain must be finite"));
        }
        let [lo, hi] = self.pitch_command_limits;
        if !(lo.is_finite() && hi.is_finite() && lo < 0.0 && hi > 0.0) {
            return Err(invalid("fcs.pitch_command_limits", format!("must be [negative, positive], got {:?}", self.pitch_command_limits)));
        }
        self.pitch_alpha_schedule.validate("fcs.pitch_alpha_schedule")?;
        self.aileron_mach_schedule.validate("fcs.aileron_mach_schedule")?;
        self.yaw_rate_schedule.validate("fcs.yaw_rate_schedule")
    }
}

/// What the pilot (or the agent) commands, JSBSim's normalised units: stick and pedals in
/// [−1, 1] (elevator −1 is full aft stick, nose up), throttle in [0, 1] (0.5 is military
/// power, above it the afterburner), speedbrake 0 or 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PilotCommands {
    pub elevator: f64,
    pub aileron: f64,
    pub rudder: f64,
    pub throttle: f64,
    pub pitch_trim: f64,
    pub yaw_trim: f64,
    pub speedbrake: f64,
}

impl PilotCommands {
    /// Every command clamped to its range.
    pub fn clamped(self) -> Self {
        Self {
            elevator: self.elevator.clamp(-1.0, 1.0),
            aileron: self.aileron.clamp(-1.0, 1.0),
            rudder: self.rudder.clamp(-1.0, 1.0),
            throttle: self.throttle.clamp(0.0, 1.0),
            pitch_trim: self.pitch_trim.clamp(-1.0, 1.0),
            yaw_trim: self.yaw_trim.clamp(-1.0, 1.0),
            speedbrake: self.speedbrake.clamp(0.0, 1.0),
        }
    }
}

/// What the FCS reads of the flight.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensors {
    pub alpha_rad: f64,
    /// Body rates relative to the air, rad/s.
    pub p: f64,
    pub q: f64,
    pub r: f64,
    pub mach: f64,
    pub cas_mps: f64,
    pub ground_speed_mps: f64,
    pub pitch_rad: f64,
    pub roll_rad: f64,
    /// Specific force at the pilot's eye, body axes, in g (−1 on z in level flight).
    pub pilot_load_g: nalgebra::Vector3<f64>,
}

/// Surface positions (rad) and throttle position the FCS commands.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Surfaces {
    pub elevator: f64,
    pub aileron: f64,
    pub rudder: f64,
    pub leading_edge_flap: f64,
    pub flaperon: f64,
    pub speedbrake: f64,
    /// 0 idle, 1 military power, 2 full afterburner.
    pub throttle: f64,
    /// Trailing-edge flap actuator, normalised (1: 20° down).
    pub trailing_edge_flap: f64,
}

/// JSBSim's PID with its anti-wind-up trigger: the integrator only integrates while the
/// trigger reads 0 (the f16's triggers read 1 above a few knots, so in flight it is P + D).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Pid {
    integral: f64,
    previous: Option<f64>,
}

impl Pid {
    fn run(&mut self, [kp, ki, kd]: [f64; 3], input: f64, integrate: bool, dt: f64) -> f64 {
        if integrate {
            self.integral += ki * dt * input;
        }
        // The first step has no previous input: no derivative kick from a cold start.
        let derivative = self.previous.map_or(0.0, |prev| kd * (input - prev) / dt);
        self.previous = Some(input);
        kp * input + self.integral + derivative
    }
}

fn rate_limited(from: f64, to: f64, max_step: f64) -> f64 {
    from + (to - from).clamp(-max_step, max_step)
}

/// [J]'s flap actuator: from 0 to 1 at its rate, from −1 to 0 at once.
fn flap_actuator(position: f64, target: f64, max_step: f64) -> f64 {
    if target >= 0.0 {
        rate_limited(position.max(0.0), target, max_step)
    } else if position > max_step {
        position - max_step
    } else {
        target
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct FlightControlSystem {
    pitch_pid: Pid,
    roll_pid: Pid,
    yaw_pid: Pid,
    elevator_norm: f64,
    aileron_norm: f64,
    rudder_norm: f64,
    trailing_edge_flap_norm: f64,
    speedbrake_deg: f64,
}

impl FlightControlSystem {
    /// At rest: every surface centred, flaps up.
    pub fn new() -> Self {
        Self {
            pitch_pid: Pid::default(),
            roll_pid: Pid::default(),
            yaw_pid: Pid::default(),
            elevator_norm: 0.0,
            aileron_norm: 0.0,
            rudder_norm: 0.0,
            trailing_edge_flap_norm: 0.0,
            speedbrake_deg: 0.0,
        }
    }

    /// The FCS of a trimmed aircraft: actuators already where the trim put them, so the
    /// first step does not slew them.
    pub fn trimmed(data: &FcsData, elevator_rad: f64) -> Self {
        Self { elevator_norm: elevator_rad / data.elevator_max_rad, ..Self::new() }
    }

    /// One FCS frame of `dt` seconds.
    pub fn step(&mut self, d: &FcsData, cmd: &PilotCommands, s: &Sensors, dt: f64) -> Surfaces {
        let cas_kt = s.cas_mps * MPS_TO_KT;
        // --- Pitch ------------------------------------------------------------------
        let [lo, hi] = d.pitch_command_limits;
        let stick = (cmd.elevator + cmd.pitch_trim).clamp(lo, hi);
        // Stick authority fades to nothing as alpha nears ±30°.
        let scheduled = stick * d.pitch_alpha_schedule.eval(s.alpha_rad);
        // [J]'s "correction" for gravity subtracts cos θ cos φ from a load that already
        // reads −1 g level, so level flight carries a −2 g offset: kept, as [J] flies it.
        let corrected_load = s.pilot_load_g.z - s.pitch_rad.cos() * s.roll_rad.cos();
        let pitch_error = scheduled + d.pitch_rate_gain * s.q - d.load_factor_gain * corrected_load;
        let pitch_pid = self.pitch_pid.run(d.pitch_pid, pitch_error, cas_kt < 5.0, dt).clamp(-1.0, 1.0);
        let pitch_demand = (scheduled + d.alpha_limiter_gain * s.alpha_rad + pitch_pid).clamp(-1.0, 1.0);
        self.elevator_norm = rate_limited(self.elevator_norm, pitch_demand, d.elevator_rate * dt);

        // --- Roll -------------------------------------------------------------------
        let roll_error = cmd.aileron - d.roll_rate_gain * s.p;
        let roll_pid = self.roll_pid.run(d.roll_pid, roll_error, cas_kt < 20.0, dt);
        let roll_demand = (roll_pid + cmd.aileron).clamp(-1.0, 1.0);
        // [J]'s aerodynamics read the aileron before its actuator's rate limit and Mach
        // compensation (fcs/aileron-pos-rad); the flaperons get the limited, compensated one.
        let aileron = roll_demand * d.aileron_max_rad;
        self.aileron_norm = rate_limited(self.aileron_norm, roll_demand, d.aileron_rate * dt);
        let compensated = self.aileron_norm * d.aileron_mach_schedule.eval(s.mach);

        // --- Flaps ------------------------------------------------------------------
        let [tef_slow, tef_fast] = d.trailing_edge_flap_rad;
        let tef_target = d.trailing_edge_flap_norm_gain * if cas_kt < 250.0 { tef_slow } else if s.mach > 0.9 { tef_fast } else { 0.0 };
        self.trailing_edge_flap_norm = flap_actuator(self.trailing_edge_flap_norm, tef_target, d.trailing_edge_flap_rate * dt);
        let left = (-self.trailing_edge_flap_norm - compensated).clamp(-1.0, 1.0);
        let right = (self.trailing_edge_flap_norm - compensated).clamp(-1.0, 1.0);
        let flaperon = d.flaperon_gain * (left + right);
        let [lef_high_alpha, lef_alpha, lef_fast] = d.leading_edge_flap_rad;
        // The gear is always up here, so [J]'s on-the-ground case never applies.
        let leading_edge_flap = if s.alpha_rad > 0.2618 {
            lef_high_alpha
        } else if s.alpha_rad > 0.0873 {
            lef_alpha
        } else if s.mach > 0.9 {
            lef_fast
        } else {
            0.0
        };

        // --- Yaw --------------------------------------------------------------------
        let yaw_rate_gain = d.yaw_rate_schedule.eval(s.ground_speed_mps / crate::fdm::units::FT_TO_M);
        let yaw_error = cmd.rudder + yaw_rate_gain * s.r + d.lateral_load_gain * s.pilot_load_g.y;
        let yaw_pid = self.yaw_pid.run(d.yaw_pid, yaw_error, cas_kt < 10.0, dt).clamp(-1.0, 1.0);
        let yaw_demand = (cmd.rudder + cmd.yaw_trim + yaw_pid).clamp(-1.0, 1.0);
        self.rudder_norm = rate_limited(self.rudder_norm, yaw_demand, d.rudder_rate * dt);

        // --- Speedbrake and throttle -------------------------------------------------
        let speedbrake_target = if cmd.speedbrake >= 1.0 { 60.0 } else { 0.0 };
        self.speedbrake_deg = rate_limited(self.speedbrake_deg, speedbrake_target, d.speedbrake_rate_deg * dt);

        Surfaces {
            elevator: self.elevator_norm * d.elevator_max_rad,
            aileron,
            rudder: self.rudder_norm * d.rudder_max_rad,
            leading_edge_flap,
            flaperon,
            speedbrake: self.speedbrake_deg.to_radians(),
            throttle: d.throttle_gain * cmd.throttle,
            trailing_edge_flap: self.trailing_edge_flap_norm,
        }
    }
}

impl Default for FlightControlSystem {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fdm::f16::F16;
    use nalgebra::Vector3;

    fn level(alpha: f64) -> Sensors {
        Sensors {
            alpha_rad: alpha,
            mach: 0.754,
            cas_mps: 146.6,
            ground_speed_mps: 228.6,
            pitch_rad: alpha,
            pilot_load_g: Vector3::new(0.0, 0.0, -alpha.cos()),
            ..Default::default()
        }
    }

    /// JSBSim 1.3.3's f16 trimmed at 30,000 ft and 750 ft/s (`actor/benches/jsbsim_f16.py
    /// trim`): pitch trim −0.08006, alpha 2.690°, elevator −0.8554°. The same FCS fed the
    /// same state holds the same elevator.
    #[test]
    fn the_pitch_channel_reproduces_jsbsims_trimmed_elevator() {
        let d = F16::shipped().fcs;
        let alpha = 2.690_f64.to_radians();
        let mut fcs = FlightControlSystem::trimmed(&d, -0.8554_f64.to_radians());
        let cmd = PilotCommands { pitch_trim: -0.080_06, throttle: 0.2467, ..Default::default() };
        let s = fcs.step(&d, &cmd, &level(alpha), 1.0 / 120.0);
        assert!((s.elevator.to_degrees() + 0.8554).abs() < 0.02, "elevator {:.4}°", s.elevator.to_degrees());
        assert!((s.throttle - 0.4934).abs() < 1e-3);
        assert_eq!((s.leading_edge_flap, s.flaperon, s.speedbrake), (0.0, 0.0, 0.0));
    }

    #[test]
    fn actuators_are_rate_limited_and_the_stick_saturates_at_the_g_limits() {
        let d = F16::shipped().fcs;
        let mut fcs = FlightControlSystem::new();
        let pull = PilotCommands { elevator: -1.0, ..Default::default() };
        let dt = 1.0 / 120.0;
        let first = fcs.step(&d, &pull, &level(0.05), dt);
        // 0.3 s for full travel: one 1/120 s frame moves 1/36 of the normalised range.
        assert!((first.elevator / d.elevator_max_rad + d.elevator_rate * dt).abs() < 1e-12, "{}", first.elevator);
        assert!((d.elevator_rate - 2.0 / 0.3).abs() < 1e-9);
        let mut last = first;
        for _ in 0..120 {
            last = fcs.step(&d, &pull, &level(0.05), dt);
        }
        assert!((last.elevator + d.elevator_max_rad).abs() < 1e-12, "full aft stick ends at full up elevator");
        // Push: the command limiter holds it to +0.44 (4 g of 9).
        let push = PilotCommands { elevator: 1.0, ..Default::default() };
        let mut fcs = FlightControlSystem::new();
        let mut s = first;
        for _ in 0..240 {
            s = fcs.step(&d, &push, &level(0.0), dt);
        }
        let expected = 0.44 + 0.3 * (0.44 + 0.02 * 2.0);
        assert!((s.elevator / d.elevator_max_rad - expected).abs() < 1e-9, "{}", s.elevator / d.elevator_max_rad);
    }

    #[test]
    fn roll_rate_and_yaw_rate_feedback_oppose_the_motion() {
        let d = F16::shipped().fcs;
        let dt = 1.0 / 120.0;
        let mut fcs = FlightControlSystem::new();
        let rolling = Sensors { p: 1.0, ..level(0.05) };
        let s = fcs.step(&d, &PilotCommands::default(), &rolling, dt);
        assert!(s.aileron < 0.0, "a right roll is opposed by left aileron: {}", s.aileron);
        let mut fcs = FlightControlSystem::new();
        let yawing = Sensors { r: 0.05, ..level(0.05) };
        let mut s = fcs.step(&d, &PilotCommands::default(), &yawing, dt);
        for _ in 0..60 {
            s = fcs.step(&d, &PilotCommands::default(), &yawing, dt);
        }
        // [J]'s rudder sign convention: positive rudder-pos yaws left (the yaw damper adds
        // gain × r with a positive sign).
        assert!(s.rudder > 0.0, "{}", s.rudder);
    }

    #[test]
    fn flaps_follow_the_schedules() {
        let d = F16::shipped().fcs;
        let dt = 1.0 / 120.0;
        let mut fcs = FlightControlSystem::new();
        let s = fcs.step(&d, &PilotCommands::default(), &level(0.1), dt);
        assert_eq!(s.leading_edge_flap, 0.262, "alpha above 5° drops the leading-edge flaps");
        let s = fcs.step(&d, &PilotCommands::default(), &level(0.3), dt);
        assert_eq!(s.leading_edge_flap, 0.436);
        let slow = Sensors { cas_mps: 100.0, ..level(0.0) };
        let mut s = fcs.step(&d, &PilotCommands::default(), &slow, dt);
        for _ in 0..120 * 4 {
            s = fcs.step(&d, &PilotCommands::default(), &slow, dt);
        }
        // Flaps fully down below 250 kt: the left flaperon clips at −1, the right reads +1.
        assert!(s.flaperon.abs() < 1e-12, "symmetric flaps add no flaperon difference: {}", s.flaperon);
        assert!((s.trailing_edge_flap - 0.349 * 2.864_789).abs() < 1e-12, "{}", s.trailing_edge_flap);
    }
}
