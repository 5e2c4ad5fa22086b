//! The F100-PW-229 turbofan as JSBSim's turbine model flies it: idle and military thrust
//! from tables over Mach and density altitude, the high-pressure spool N2 lagging the
//! throttle (faster near full speed and in dense air, three times faster spooling down),
//! thrust growing with the square of N2's progress from idle, and a throttle position above
//! military power blending in the afterburner.

use serde::Deserialize;

use crate::fdm::aircraft::AircraftError;
use crate::fdm::coefficients::{bilinear, validate_grid};
use crate::fdm::units::{FT_TO_M, LBF_TO_N};

fn invalid(field: &str, reason: impl Into<String>) -> AircraftError {
    AircraftError::Invalid { field: field.to_string(), reason: reason.into() }
}

/// A thrust table: fractions over (Mach, density altitude).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ThrustTable {
    pub mach: Vec<f64>,
    pub density_altitude_ft: Vec<f64>,
    pub data: Vec<Vec<f64>>,
}

impl ThrustTable {
    fn eval(&self, mach: f64, density_altitude_m: f64) -> f64 {
        bilinear(&self.mach, &self.density_altitude_ft, &self.data, mach, density_altitude_m / FT_TO_M)
    }
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EngineData {
    pub mil_thrust_lbf: f64,
    pub max_thrust_lbf: f64,
    pub bypass_ratio: f64,
    pub idle_n2: f64,
    pub max_n2: f64,
    pub thruster_in: [f64; 3],
    pub idle: ThrustTable,
    pub mil: ThrustTable,
    pub augmented: ThrustTable,
}

impl EngineData {
    pub(crate) fn validate(&self) -> Result<(), AircraftError> {
        for (name, v) in [("mil_thrust_lbf", self.mil_thrust_lbf), ("max_thrust_lbf", self.max_thrust_lbf), ("max_n2", self.max_n2)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(&format!("engine.{name}"), format!("must be a positive number, got {v}")));
            }
        }
        if !(self.bypass_ratio.is_finite() && self.bypass_ratio >= 0.0) {
            return Err(invalid("engine.bypass_ratio", format!("must be a non-negative number, got {}", self.bypass_ratio)));
        }
        if !(self.idle_n2.is_finite() && self.idle_n2 >= 0.0 && self.idle_n2 < self.max_n2) {
            return Err(invalid("engine.idle_n2", format!("must lie in [0, max_n2 = {}), got {}", self.max_n2, self.idle_n2)));
        }
        for (name, t) in [("idle", &self.idle), ("mil", &self.mil), ("augmented", &self.augmented)] {
            validate_grid(&format!("engine.{name}"), &t.mach, &t.density_altitude_ft, &t.data)?;
        }
        Ok(())
    }

    /// Spool rate at full speed, % N2 per second: 90 / (bypass ratio + 3), JSBSim's choice.
    fn spool_rate(&self) -> f64 {
        90.0 / (self.bypass_ratio + 3.0)
    }

    /// Steady thrust (N) at throttle position `throttle` (0 idle, 1 military, 2 full
    /// afterburner) with N2 settled where that throttle puts it.
    pub fn steady_thrust(&self, throttle: f64, mach: f64, density_altitude_m: f64) -> f64 {
        let (dry, augment) = split(throttle);
        self.thrust(dry, augment, mach, density_altitude_m)
    }

    /// Thrust at N2 progress `n2_norm` (0 idle, 1 full) and afterburner share `augment`.
    fn thrust(&self, n2_norm: f64, augment: f64, mach: f64, density_altitude_m: f64) -> f64 {
        let idle = self.mil_thrust_lbf * self.idle.eval(mach, density_altitude_m);
        // JSBSim scales the military table by (military − idle), not by military alone.
        let mil = (self.mil_thrust_lbf - idle) * self.mil.eval(mach, density_altitude_m);
        let mut thrust = idle + mil * n2_norm * n2_norm;
        if augment > 0.0 {
            let full = self.max_thrust_lbf * self.augmented.eval(mach, density_altitude_m);
            thrust += (full - thrust) * augment;
        }
        thrust * LBF_TO_N
    }
}

/// Throttle position → (dry throttle in [0, 1], afterburner share in [0, 1]).
fn split(throttle: f64) -> (f64, f64) {
    let t = throttle.clamp(0.0, 2.0);
    (t.min(1.0), (t - 1.0).max(0.0))
}

/// A running engine's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Engine {
    /// High-pressure spool speed, % of maximum.
    pub n2: f64,
    /// Thrust of the last step, N.
    pub thrust_n: f64,
}

impl Engine {
    /// Settled at throttle position `throttle`, as JSBSim leaves an engine after trim.
    pub fn settled(data: &EngineData, throttle: f64, mach: f64, density_altitude_m: f64) -> Self {
        let (dry, _) = split(throttle);
        Self { n2: data.idle_n2 + dry * (data.max_n2 - data.idle_n2), thrust_n: data.steady_thrust(throttle, mach, density_altitude_m) }
    }

    /// Advance `dt` seconds at throttle position `throttle`; `density_ratio` is ρ/ρ₀.
    pub fn step(&mut self, data: &EngineData, throttle: f64, mach: f64, density_altitude_m: f64, density_ratio: f64, dt: f64) -> f64 {
        let (dry, augment) = split(throttle);
        let range = data.max_n2 - data.idle_n2;
        let n2_norm = (self.n2 - data.idle_n2) / range;
        // A spool near idle and thin air both accelerate slower.
        let n = (n2_norm + 0.1).min(1.0);
        let up = data.spool_rate() / (1.0 + 3.0 * (1.0 - n).powi(3) + (1.0 - density_ratio));
        let target = data.idle_n2 + dry * range;
        self.n2 = if self.n2 < target { (self.n2 + up * dt).min(target) } else { (self.n2 - 3.0 * up * dt).max(target) };
        let n2_norm = (self.n2 - data.idle_n2) / range;
        self.thrust_n = data.thrust(n2_norm, augment, mach, density_altitude_m);
        self.thrust_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fdm::f16::F16;

    const FT30K: f64 = 30_000.0 * FT_TO_M;

    /// JSBSim 1.3.3 trimmed its f16 at 30,000 ft, Mach 0.7539, throttle position 0.4934
    /// (`actor/benches/jsbsim_f16.py trim`) with 2,451 lbf of thrust at N2 76.2 %.
    #[test]
    fn steady_thrust_matches_jsbsims_trim() {
        let e = F16::shipped().engine;
        let thrust_lbf = e.steady_thrust(0.493_46, 0.753_88, FT30K) / LBF_TO_N;
        assert!((thrust_lbf - 2451.3).abs() / 2451.3 < 0.01, "{thrust_lbf}");
        let settled = Engine::settled(&e, 0.493_46, 0.753_88, FT30K);
        assert!((settled.n2 - 76.19).abs() < 0.05, "{}", settled.n2);
    }

    #[test]
    fn the_spool_lags_the_throttle_and_the_afterburner_adds_thrust() {
        let e = F16::shipped().engine;
        let mut engine = Engine::settled(&e, 0.0, 0.75, FT30K);
        let idle = engine.thrust_n;
        let dt = 1.0 / 120.0;
        let after_half_second = (0..60).map(|_| engine.step(&e, 1.0, 0.75, FT30K, 0.374, dt)).last().unwrap();
        let military = e.steady_thrust(1.0, 0.75, FT30K);
        assert!(after_half_second > idle && after_half_second < 0.5 * military, "spooling takes seconds: {after_half_second} of {military}");
        for _ in 0..120 * 20 {
            engine.step(&e, 1.0, 0.75, FT30K, 0.374, dt);
        }
        assert!((engine.thrust_n - military).abs() < 1e-6 * military);
        let full = e.steady_thrust(2.0, 0.75, FT30K);
        assert!(full > 1.5 * military, "afterburner {full} vs military {military}");
    }
}
