//! Inner-loop autopilot for the engine-off glide (paper 004 §5.2, but flying the real
//! best-glide speed instead of holding 0° pitch): airspeed hold through pitch, heading hold
//! through bank with a bank limit, and a yaw damper that coordinates turns.

use serde::{Deserialize, Serialize};

use super::aero::Controls;
use super::sim::FlightState;
use super::trim::GlideTrim;
use super::units::{G0, KT_TO_MPS};

/// Gains and set points. Defaults tuned on the C172P model (see the autopilot tests).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// Indicated (= calibrated, no position error modelled) airspeed to hold, knots.
    /// 65 KIAS is the C172P best-glide speed (POH §3, Emergency Procedures).
    pub target_ias_kt: f64,
    /// Bank limit, degrees.
    pub bank_limit_deg: f64,
    /// Pitch command per m/s of airspeed excess, rad/(m/s).
    pub speed_kp: f64,
    /// Integral of the airspeed error, rad/(m·s⁻¹·s).
    pub speed_ki: f64,
    /// Pitch command limits around the trim pitch, degrees.
    pub pitch_authority_deg: f64,
    /// Elevator per rad of pitch error.
    pub pitch_kp: f64,
    /// Elevator per rad/s of pitch rate.
    pub pitch_kd: f64,
    /// Bank command per rad of heading error.
    pub heading_kp: f64,
    /// Aileron per rad of bank error.
    pub bank_kp: f64,
    /// Aileron per rad/s of roll rate.
    pub bank_kd: f64,
    /// Rudder per rad/s of yaw rate beyond the coordinated-turn rate.
    pub yaw_damper: f64,
    /// Rudder per rad of sideslip.
    pub sideslip_k: f64,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            target_ias_kt: 65.0,
            bank_limit_deg: 20.0,
            speed_kp: 0.02,
            speed_ki: 0.004,
            pitch_authority_deg: 15.0,
            pitch_kp: 2.0,
            pitch_kd: 0.6,
            heading_kp: 1.2,
            bank_kp: 1.0,
            bank_kd: 0.15,
            yaw_damper: 0.5,
            sideslip_k: 1.0,
        }
    }
}

/// An autopilot setting that cannot be flown, naming it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("autopilot.{field} {reason}")]
pub struct InvalidAutopilot {
    pub field: &'static str,
    pub reason: String,
}

impl AutopilotConfig {
    pub fn target_ias_mps(&self) -> f64 {
        self.target_ias_kt * KT_TO_MPS
    }

    /// Every gain finite and non-negative, limits positive.
    pub fn validate(&self) -> Result<(), InvalidAutopilot> {
        let fields = [
            ("target_ias_kt", self.target_ias_kt), ("bank_limit_deg", self.bank_limit_deg),
            ("speed_kp", self.speed_kp), ("speed_ki", self.speed_ki), ("pitch_authority_deg", self.pitch_authority_deg),
            ("pitch_kp", self.pitch_kp), ("pitch_kd", self.pitch_kd), ("heading_kp", self.heading_kp),
            ("bank_kp", self.bank_kp), ("bank_kd", self.bank_kd), ("yaw_damper", self.yaw_damper),
            ("sideslip_k", self.sideslip_k),
        ];
        for (name, v) in fields {
            if !v.is_finite() || v < 0.0 {
                return Err(InvalidAutopilot { field: name, reason: format!("must be a finite non-negative number, got {v}") });
            }
        }
        if !(self.bank_limit_deg > 0.0 && self.bank_limit_deg < 80.0) {
            return Err(InvalidAutopilot { field: "bank_limit_deg", reason: format!("must be in (0, 80), got {}", self.bank_limit_deg) });
        }
        if self.target_ias_kt <= 10.0 {
            return Err(InvalidAutopilot { field: "target_ias_kt", reason: format!("must exceed 10 kt, got {}", self.target_ias_kt) });
        }
        Ok(())
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI { w - std::f64::consts::TAU } else { w }
}

#[derive(Clone, Debug)]
pub struct Autopilot {
    cfg: AutopilotConfig,
    pitch_trim: f64,
    elevator_trim: f64,
    speed_integral: f64,
}

impl Autopilot {
    /// An autopilot that starts from `trim` (the glide it is engaged in).
    pub fn new(cfg: AutopilotConfig, trim: &GlideTrim) -> Self {
        Self { cfg, pitch_trim: trim.pitch_rad(), elevator_trim: trim.elevator_rad, speed_integral: 0.0 }
    }

    pub fn config(&self) -> &AutopilotConfig {
        &self.cfg
    }

    /// Surface commands to fly `heading_cmd_rad` (true) at the target airspeed.
    pub fn update(&mut self, fs: &FlightState, heading_cmd_rad: f64, dt: f64) -> Controls {
        let c = &self.cfg;
        // Airspeed by pitch: too fast → nose up. The integral is clamped (anti-windup) to
        // the pitch authority.
        let speed_err = fs.cas_mps - c.target_ias_mps();
        let authority = c.pitch_authority_deg.to_radians();
        if c.speed_ki > 0.0 {
            self.speed_integral = (self.speed_integral + speed_err * dt).clamp(-authority / c.speed_ki, authority / c.speed_ki);
        }
        let pitch_cmd = self.pitch_trim
            + (c.speed_kp * speed_err + c.speed_ki * self.speed_integral).clamp(-authority, authority);
        // Negative elevator (trailing edge up) pitches the nose up.
        let elevator = self.elevator_trim + c.pitch_kp * (fs.pitch_rad - pitch_cmd) + c.pitch_kd * fs.omega_body.y;

        let bank_limit = c.bank_limit_deg.to_radians();
        let heading_err = wrap_pi(heading_cmd_rad - fs.heading_rad);
        let bank_cmd = (c.heading_kp * heading_err).clamp(-bank_limit, bank_limit);
        let aileron = c.bank_kp * (bank_cmd - fs.roll_rad) - c.bank_kd * fs.omega_body.x;

        // A coordinated turn yaws at r = g·sinφ·cosθ/V; damp only the excess.
        let v = fs.air.airspeed_mps.max(1.0);
        let r_turn = G0 * fs.roll_rad.sin() * fs.pitch_rad.cos() / v;
        let rudder = c.yaw_damper * (fs.omega_body.z - r_turn) - c.sideslip_k * fs.air.beta_rad;
        Controls { elevator, aileron, rudder }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_pi_stays_in_range() {
        use std::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(PI) - PI).abs() < 1e-12);
        assert!(wrap_pi(0.1) == 0.1);
    }

    #[test]
    fn invalid_gains_are_named() {
        let cfg = AutopilotConfig { pitch_kp: f64::NAN, ..Default::default() };
        assert_eq!(cfg.validate().unwrap_err().field, "pitch_kp");
        let cfg = AutopilotConfig { bank_limit_deg: 0.0, ..Default::default() };
        let e = cfg.validate().unwrap_err();
        assert_eq!(e.to_string(), "autopilot.bank_limit_deg must be in (0, 80), got 0");
    }
}
