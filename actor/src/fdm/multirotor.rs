//! A multirotor flown by velocity commands, as AirSim's `moveByVelocity` flies one (paper
//! 002): the vehicle's own velocity loop follows a commanded (vx, vy, vz, yaw rate) with
//! a PI law whose acceleration is bounded by the thrust it has and the tilt it may take,
//! the thrust reaching that acceleration through the attitude loop's lag; drag acts on
//! the velocity relative to the air, and the loop cancels it through a disturbance
//! estimate (as flight stacks do from their accelerometers), so a steady wind is
//! rejected and gusts push the vehicle off its command for the estimate's lag.
//!
//! Positions and velocities are NED (x north, y east, z down), m and m/s; the commands
//! are in the heading frame (x forward, y right) with vz positive **up**, as Table 1's
//! "+Δvz ascend" reads.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::wind::{DrydenTurbulence, WindConfig};

const G: f64 = 9.80665;
/// ISA sea-level density, kg/m³ (AirSim's `Params::air_density` is 1.225 as well).
const RHO: f64 = 1.225;

/// The airframe and its velocity loop.
///
/// The airframe is AirSim's default multirotor, `setupFrameGenericQuad` in
/// AirLib/include/vehicles/multirotor/MultiRotorParams.hpp: an F450-class quad of 1.0 kg,
/// four rotors of 0.2286 m (DJI Phantom 2 propellers, C_T = 0.109919 from UIUC's
/// propeller data, max 6396.667 rpm — RotorParams.hpp), a 0.18 × 0.11 × 0.04 m body box,
/// and `linear_drag_coefficient` = 1.3 / 4 = 0.325. AirSim's drag on each face is
/// −C_d·A·ρ·|v|·v (no ½), summed over the body box and the rotors (the discs facing up,
/// 1 cm high cylinders facing sideways); the areas below are those faces. The loop's
/// gains, time constant and tilt limit are Glidepath's (AirSim's simple_flight PID
/// gains are tuned for its own cascade): a first-order closed loop of 0.4 s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MultirotorParams {
    pub mass_kg: f64,
    /// Thrust of one rotor at its maximum speed, N: C_T·ρ·n²·D⁴ with n = 6396.667/60 rev/s.
    pub rotor_max_thrust_n: f64,
    pub rotor_count: u32,
    /// AirSim's `linear_drag_coefficient`.
    pub drag_coefficient: f64,
    /// Faces seen by a horizontal airflow, m²: the body's side (0.11 × 0.04) and four rotor
    /// cylinders (0.2286 × 0.01).
    pub side_area_m2: f64,
    /// Faces seen by a vertical airflow, m²: the body's top (0.18 × 0.11) and four rotor
    /// discs (π · 0.1143²).
    pub top_area_m2: f64,
    /// Largest tilt the velocity loop commands, deg.
    pub max_tilt_deg: f64,
    /// The velocity loop's gain, 1/s (its closed-loop time constant is the inverse).
    pub velocity_kp: f64,
    /// The disturbance estimate's lag, s.
    pub disturbance_lag_s: f64,
    /// The attitude and thrust response's lag, s.
    pub thrust_lag_s: f64,
    /// The yaw rate's lag to its command, s, and its limit, deg/s.
    pub yaw_lag_s: f64,
    pub max_yaw_rate_deg_s: f64,
}

impl Default for MultirotorParams {
    fn default() -> Self {
        let n = 6396.667 / 60.0;
        Self {
            mass_kg: 1.0,
            rotor_max_thrust_n: 0.109919 * RHO * n * n * 0.2286f64.powi(4),
            rotor_count: 4,
            drag_coefficient: 1.3 / 4.0,
            side_area_m2: 0.11 * 0.04 + 4.0 * 0.2286 * 0.01,
            top_area_m2: 0.18 * 0.11 + 4.0 * std::f64::consts::PI * 0.1143 * 0.1143,
            max_tilt_deg: 35.0,
            velocity_kp: 2.5,
            disturbance_lag_s: 0.5,
            thrust_lag_s: 0.1,
            yaw_lag_s: 0.2,
            max_yaw_rate_deg_s: 90.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("multirotor `{field}`: {reason}")]
pub struct MultirotorError {
    pub field: &'static str,
    pub reason: String,
}

impl MultirotorParams {
    pub fn validate(&self) -> Result<(), MultirotorError> {
        for (field, v) in [
            ("mass_kg", self.mass_kg),
            ("rotor_max_thrust_n", self.rotor_max_thrust_n),
            ("velocity_kp", self.velocity_kp),
            ("disturbance_lag_s", self.disturbance_lag_s),
            ("thrust_lag_s", self.thrust_lag_s),
            ("yaw_lag_s", self.yaw_lag_s),
            ("max_yaw_rate_deg_s", self.max_yaw_rate_deg_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(MultirotorError { field, reason: format!("must be a positive number, got {v}") });
            }
        }
        for (field, v) in [("drag_coefficient", self.drag_coefficient), ("side_area_m2", self.side_area_m2), ("top_area_m2", self.top_area_m2)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(MultirotorError { field, reason: format!("must be a number ≥ 0, got {v}") });
            }
        }
        if !(self.max_tilt_deg > 0.0 && self.max_tilt_deg < 80.0) {
            return Err(MultirotorError { field: "max_tilt_deg", reason: format!("must be in (0, 80)°, got {}", self.max_tilt_deg) });
        }
        if self.max_thrust_accel() <= G {
            return Err(MultirotorError { field: "rotor_max_thrust_n", reason: format!("the rotors ({:.2} N together) cannot lift {} kg", self.rotor_count as f64 * self.rotor_max_thrust_n, self.mass_kg) });
        }
        Ok(())
    }

    /// The largest thrust acceleration, m/s².
    pub fn max_thrust_accel(&self) -> f64 {
        self.rotor_count as f64 * self.rotor_max_thrust_n / self.mass_kg
    }

    /// Drag acceleration for the velocity relative to the air, m/s² (NED).
    pub fn drag_accel(&self, v_air: Vector3<f64>) -> Vector3<f64> {
        let k = self.drag_coefficient * RHO / self.mass_kg;
        Vector3::new(-k * self.side_area_m2 * v_air.x.abs() * v_air.x, -k * self.side_area_m2 * v_air.y.abs() * v_air.y, -k * self.top_area_m2 * v_air.z.abs() * v_air.z)
    }
}

/// What the vehicle is told: velocities in the heading frame, m/s (vz up), and a yaw rate,
/// rad/s (clockwise seen from above).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityCommand {
    pub forward_mps: f64,
    pub right_mps: f64,
    pub up_mps: f64,
    pub yaw_rate_rad_s: f64,
}

/// The vehicle's state.
#[derive(Clone, Debug, PartialEq)]
pub struct MultirotorState {
    pub position_ned: Vector3<f64>,
    pub velocity_ned: Vector3<f64>,
    /// Heading, rad, clockwise from north.
    pub yaw_rad: f64,
    pub yaw_rate_rad_s: f64,
    /// The thrust's acceleration less gravity's, NED (what the attitude loop has reached).
    accel_ned: Vector3<f64>,
    /// The loop's estimate of the drag's acceleration.
    disturbance: Vector3<f64>,
}

impl MultirotorState {
    pub fn at_rest(position_ned: Vector3<f64>, yaw_rad: f64) -> Self {
        Self { position_ned, velocity_ned: Vector3::zeros(), yaw_rad, yaw_rate_rad_s: 0.0, accel_ned: Vector3::zeros(), disturbance: Vector3::zeros() }
    }

    /// Flying at `velocity_ned`, the loop settled on it (as after a hold of that command).
    pub fn flying(position_ned: Vector3<f64>, velocity_ned: Vector3<f64>, yaw_rad: f64) -> Self {
        Self { velocity_ned, ..Self::at_rest(position_ned, yaw_rad) }
    }

    pub fn height_m(&self) -> f64 {
        -self.position_ned.z
    }
}

/// The velocity-commanded vehicle in a wind, stepped at a fixed rate.
#[derive(Clone, Debug)]
pub struct Multirotor {
    params: MultirotorParams,
    state: MultirotorState,
    steady_wind_ned: Vector3<f64>,
    turbulence: Option<DrydenTurbulence>,
    gust_ned: Vector3<f64>,
    dt: f64,
}

impl Multirotor {
    pub fn new(params: MultirotorParams, state: MultirotorState, wind: &WindConfig, physics_hz: f64) -> Result<Self, MultirotorError> {
        params.validate()?;
        if !(physics_hz.is_finite() && physics_hz >= 10.0) {
            return Err(MultirotorError { field: "physics_hz", reason: format!("must be at least 10 Hz, got {physics_hz}") });
        }
        Ok(Self { params, state, steady_wind_ned: wind.steady_ned(), turbulence: wind.turbulence.as_ref().map(DrydenTurbulence::new), gust_ned: Vector3::zeros(), dt: 1.0 / physics_hz })
    }

    pub fn state(&self) -> &MultirotorState {
        &self.state
    }

    pub fn params(&self) -> &MultirotorParams {
        &self.params
    }

    /// The air's velocity at the vehicle, NED (steady wind and the current gust).
    pub fn wind_ned(&self) -> Vector3<f64> {
        self.steady_wind_ned + self.gust_ned
    }

    /// The command's velocity in NED.
    pub fn command_ned(&self, c: &VelocityCommand) -> Vector3<f64> {
        let (s, co) = self.state.yaw_rad.sin_cos();
        Vector3::new(co * c.forward_mps - s * c.right_mps, s * c.forward_mps + co * c.right_mps, -c.up_mps)
    }

    /// Advance `duration_s` holding `command` (whole physics steps; at least one).
    pub fn advance(&mut self, command: &VelocityCommand, duration_s: f64) {
        let n = (duration_s / self.dt).round().max(1.0) as usize;
        for _ in 0..n {
            self.physics_step(command);
        }
    }

    fn physics_step(&mut self, c: &VelocityCommand) {
        let p = &self.params;
        let dt = self.dt;
        let target = self.command_ned(c);
        let error = target - self.state.velocity_ned;
        // The loop's demand, the estimated drag cancelled, bounded by what the airframe
        // can give: horizontally by the tilt, vertically by the rotors' range (up to the
        // thrust left after the horizontal part; down to 0.7 g, the margin of thrust a
        // flight stack keeps for attitude authority).
        let mut demand = p.velocity_kp * error - self.state.disturbance;
        let horizontal_max = G * p.max_tilt_deg.to_radians().tan();
        let h = demand.xy().norm();
        if h > horizontal_max {
            demand.x *= horizontal_max / h;
            demand.y *= horizontal_max / h;
        }
        let up_max = (p.max_thrust_accel().powi(2) - horizontal_max.powi(2).min(h * h)).max(G * G).sqrt() - G;
        demand.z = demand.z.clamp(-up_max, 0.7 * G);
        let a = dt / p.thrust_lag_s;
        self.state.accel_ned += (demand - self.state.accel_ned) * a.min(1.0);

        if let Some(t) = self.turbulence.as_mut() {
            let airspeed = (self.state.velocity_ned - self.steady_wind_ned).norm();
            let g = t.step(dt, airspeed.max(1.0), self.state.height_m().max(1.0));
            // Dryden's body axes taken as the heading frame (a hovering multirotor's axes
            // are level to within its tilt).
            let (s, co) = self.state.yaw_rad.sin_cos();
            self.gust_ned = Vector3::new(co * g.x - s * g.y, s * g.x + co * g.y, g.z);
        }
        let drag = p.drag_accel(self.state.velocity_ned - self.wind_ned());
        self.state.disturbance += (drag - self.state.disturbance) * (dt / p.disturbance_lag_s).min(1.0);
        let accel = self.state.accel_ned + drag;
        self.state.position_ned += self.state.velocity_ned * dt + 0.5 * accel * dt * dt;
        self.state.velocity_ned += accel * dt;

        let r_max = p.max_yaw_rate_deg_s.to_radians();
        let r_cmd = c.yaw_rate_rad_s.clamp(-r_max, r_max);
        self.state.yaw_rate_rad_s += (r_cmd - self.state.yaw_rate_rad_s) * (dt / p.yaw_lag_s).min(1.0);
        self.state.yaw_rad = super::wrap_pi(self.state.yaw_rad + self.state.yaw_rate_rad_s * dt);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fdm::wind::TurbulenceConfig;

    fn vehicle(wind: &WindConfig) -> Multirotor {
        Multirotor::new(MultirotorParams::default(), MultirotorState::at_rest(Vector3::new(0.0, 0.0, -10.0), 0.0), wind, 100.0).unwrap()
    }

    #[test]
    fn airsim_generic_quad_numbers() {
        let p = MultirotorParams::default();
        // RotorParams.hpp's max_thrust for the Phantom 2 propeller: 4.179446268 N.
        assert!((p.rotor_max_thrust_n - 4.1794).abs() < 1e-3, "{}", p.rotor_max_thrust_n);
        assert!((p.max_thrust_accel() / G - 1.705).abs() < 0.01);
        p.validate().unwrap();
    }

    #[test]
    fn follows_a_velocity_command_with_a_first_order_like_response() {
        let mut m = vehicle(&WindConfig::calm());
        let c = VelocityCommand { forward_mps: 3.0, ..Default::default() };
        m.advance(&c, 0.4);
        let early = m.state().velocity_ned.x;
        m.advance(&c, 4.6);
        let v = m.state().velocity_ned;
        assert!(early > 1.0 && early < 2.7, "v after 0.4 s: {early}");
        assert!((v.x - 3.0).abs() < 0.02 && v.y.abs() < 1e-9 && v.z.abs() < 1e-6, "{v:?}");
        // Ascending: vz up is −z.
        m.advance(&VelocityCommand { up_mps: 2.0, ..Default::default() }, 5.0);
        assert!((m.state().velocity_ned.z + 2.0).abs() < 0.02 && m.state().velocity_ned.x.abs() < 0.05);
    }

    #[test]
    fn commands_are_in_the_heading_frame_and_yaw_follows_its_rate() {
        let mut m = Multirotor::new(MultirotorParams::default(), MultirotorState::at_rest(Vector3::zeros(), std::f64::consts::FRAC_PI_2), &WindConfig::calm(), 100.0).unwrap();
        m.advance(&VelocityCommand { forward_mps: 2.0, ..Default::default() }, 6.0);
        let v = m.state().velocity_ned;
        assert!(v.x.abs() < 1e-6 && (v.y - 2.0).abs() < 0.02, "facing east, forward is east: {v:?}");
        let mut m = vehicle(&WindConfig::calm());
        m.advance(&VelocityCommand { yaw_rate_rad_s: 5f64.to_radians(), ..Default::default() }, 10.0);
        let yaw = m.state().yaw_rad.to_degrees();
        assert!((yaw - 49.0).abs() < 0.5, "10 s at 5°/s less the lag: {yaw}");
    }

    #[test]
    fn the_tilt_limit_bounds_the_acceleration() {
        let mut m = vehicle(&WindConfig::calm());
        m.advance(&VelocityCommand { forward_mps: 50.0, ..Default::default() }, 1.0);
        let bound = G * 35f64.to_radians().tan();
        assert!(m.state().velocity_ned.x <= bound * 1.0 + 1e-9 && m.state().velocity_ned.x > 0.6 * bound);
    }

    #[test]
    fn a_steady_wind_is_rejected_and_gusts_are_not() {
        let wind = WindConfig::steady(8.0, 0.0);
        let mut m = vehicle(&wind);
        m.advance(&VelocityCommand::default(), 30.0);
        let v = m.state().velocity_ned;
        assert!(v.norm() < 0.02, "the disturbance estimate holds the hover against 8 m/s: {v:?}");
        // AirSim's drag at 10 m/s sideways: C_d·ρ·A·v²/m.
        let d = MultirotorParams::default().drag_accel(Vector3::new(10.0, 0.0, 0.0));
        assert!((d.x + 0.325 * 1.225 * 0.013544 * 100.0).abs() < 1e-9);
        let mut gusty = vehicle(&WindConfig { turbulence: Some(TurbulenceConfig { w20_mps: 15.0, seed: 3 }), ..WindConfig::calm() });
        let mut moved: f64 = 0.0;
        for _ in 0..200 {
            gusty.advance(&VelocityCommand::default(), 0.1);
            moved = moved.max(gusty.state().velocity_ned.xy().norm());
        }
        // AirSim's drag areas are small: moderate gusts move the 1-kg quad by millimetres
        // per second.
        assert!(moved > 1e-3, "gusts push the vehicle: {moved}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = MultirotorParams { mass_kg: 3.0, ..Default::default() };
        assert_eq!(p.validate().unwrap_err().field, "rotor_max_thrust_n");
        let p = MultirotorParams { max_tilt_deg: 90.0, ..Default::default() };
        assert_eq!(p.validate().unwrap_err().field, "max_tilt_deg");
        let err = Multirotor::new(MultirotorParams::default(), MultirotorState::at_rest(Vector3::zeros(), 0.0), &WindConfig::calm(), 1.0).unwrap_err();
        assert_eq!(err.field, "physics_hz");
    }
}
