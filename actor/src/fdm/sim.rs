//! A flying aircraft: rigid body + aerodynamics + atmosphere + wind, stepped at a fixed rate.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};

use super::aero::{aero_loads, AirData, Controls};
use super::aircraft::Aircraft;
use super::atmosphere::{self, Atmosphere};
use super::geo::{Geodetic, NedOrigin};
use super::rigid_body::{rk4_step, Loads, MassProperties, RigidBodyState};
use super::units::G0;
use super::wind::{DrydenTurbulence, WindConfig};

/// Default physics rate, Hz.
pub const DEFAULT_RATE_HZ: f64 = 120.0;

/// Everything fixed for a simulation run.
#[derive(Clone, Debug)]
pub struct SimConfig {
    pub rate_hz: f64,
    pub atmosphere: Atmosphere,
    /// NED origin; its altitude is the ground (target) elevation.
    pub origin: Geodetic,
    /// Aerodynamics on (normal flight) or off (ballistic body, for conservation checks).
    pub aerodynamics: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            rate_hz: DEFAULT_RATE_HZ,
            atmosphere: Atmosphere::default(),
            origin: Geodetic { lat_deg: 0.0, lon_deg: 0.0, alt_m: 0.0 },
            aerodynamics: true,
        }
    }
}

/// Observable flight state after a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightState {
    pub time_s: f64,
    pub pos_ned: Vector3<f64>,
    pub geodetic: Geodetic,
    /// Height above the NED origin (the ground), m.
    pub height_m: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    /// True heading in [0, 2π).
    pub heading_rad: f64,
    pub omega_body: Vector3<f64>,
    pub air: AirData,
    pub cas_mps: f64,
    pub vel_ned: Vector3<f64>,
    pub ground_speed_mps: f64,
    /// Ground track in [0, 2π).
    pub track_rad: f64,
    /// Rate of climb, m/s (negative when descending).
    pub climb_rate_mps: f64,
    /// Total wind at the aircraft (steady + turbulence), NED, m/s.
    pub wind_ned: Vector3<f64>,
}

pub struct Simulation {
    aircraft: Arc<Aircraft>,
    config: SimConfig,
    origin: NedOrigin,
    mass: MassProperties,
    wind: WindConfig,
    steady_wind_ned: Vector3<f64>,
    turbulence: Option<DrydenTurbulence>,
    gust_body: Vector3<f64>,
    /// α̇ of the last step, rad/s: the lift and moment it adds depend on the acceleration
    /// they cause, so (as JSBSim does) the step before's stands in for this step's.
    alpha_dot: f64,
    state: RigidBodyState,
    controls: Controls,
    time_s: f64,
}

fn wrap_2pi(a: f64) -> f64 {
    a.rem_euclid(std::f64::consts::TAU)
}

impl Simulation {
    pub fn new(aircraft: Arc<Aircraft>, config: SimConfig, wind: WindConfig, state: RigidBodyState) -> Self {
        let mass = MassProperties { mass_kg: aircraft.mass_kg, inertia: aircraft.inertia, inertia_inv: aircraft.inertia_inv };
        let turbulence = wind.turbulence.as_ref().map(DrydenTurbulence::new);
        Self {
            origin: NedOrigin::new(config.origin),
            steady_wind_ned: wind.steady_ned(),
            aircraft,
            config,
            mass,
            wind,
            turbulence,
            gust_body: Vector3::zeros(),
            alpha_dot: 0.0,
            state,
            controls: Controls::default(),
            time_s: 0.0,
        }
    }

    pub fn aircraft(&self) -> &Arc<Aircraft> {
        &self.aircraft
    }
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }
    pub fn wind(&self) -> &WindConfig {
        &self.wind
    }
    pub fn dt(&self) -> f64 {
        1.0 / self.config.rate_hz
    }
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Set control deflections; they are clamped to the aircraft's limits.
    pub fn set_controls(&mut self, c: Controls) {
        self.controls = c.clamped(&self.aircraft);
    }

    /// Advance one physics step.
    pub fn step(&mut self) {
        let dt = self.dt();
        let height = -self.state.pos_ned.z;
        // Air properties and wind are held over one step: they change by parts per million
        // within 1/120 s, and evaluating them once instead of four times halves the cost.
        let air = self.config.atmosphere.at(self.config.origin.alt_m + height);
        if let Some(turb) = self.turbulence.as_mut() {
            let v_air = self.state.vel_body - self.state.attitude.inverse_transform_vector(&self.steady_wind_ned);
            self.gust_body = turb.step(dt, v_air.norm(), height.max(0.0));
        }
        let (ac, wind, gust, controls, aero_on, alpha_dot) =
            (&*self.aircraft, self.steady_wind_ned, self.gust_body, self.controls, self.config.aerodynamics, self.alpha_dot);
        let steady_air = |s: &RigidBodyState| s.vel_body - s.attitude.inverse_transform_vector(&wind);
        let air_before = steady_air(&self.state);
        self.state = rk4_step(&self.state, &self.mass, G0, dt, |s| {
            if !aero_on {
                return Loads::default();
            }
            let v_air = s.vel_body - s.attitude.inverse_transform_vector(&wind) - gust;
            aero_loads(ac, &AirData::from_air_velocity(&v_air, air.density_kg_m3), &s.omega_body, alpha_dot, &controls)
        });
        // α̇ = (u·ẇ − w·u̇)/(u² + w²), as JSBSim's FGAuxiliary forms it, with the
        // accelerations relative to the steady air mass (so that a steady wind only moves
        // the flight) and the gusts' own rate left out, as JSBSim leaves it out.
        let accel = (steady_air(&self.state) - air_before) / dt;
        let v = self.air_velocity_body();
        let uw = v.x * v.x + v.z * v.z;
        self.alpha_dot = if uw > 1.0 { (v.x * accel.z - v.z * accel.x) / uw } else { 0.0 };
        self.time_s += dt;
    }

    /// Air-relative velocity in body axes.
    fn air_velocity_body(&self) -> Vector3<f64> {
        self.state.vel_body - self.state.attitude.inverse_transform_vector(&self.steady_wind_ned) - self.gust_body
    }

    pub fn flight_state(&self) -> FlightState {
        let wind_ned = self.steady_wind_ned + self.state.attitude * self.gust_body;
        describe(&self.state, self.time_s, &self.origin, self.config.origin.alt_m, &self.config.atmosphere, &self.air_velocity_body(), wind_ned)
    }
}

/// The observable flight state of body state `s` flying with air-relative body velocity
/// `v_air_body` in total wind `wind_ned`, over the NED origin `origin` at `origin_alt_m`.
pub(crate) fn describe(
    s: &RigidBodyState,
    time_s: f64,
    origin: &NedOrigin,
    origin_alt_m: f64,
    atmosphere: &Atmosphere,
    v_air_body: &Vector3<f64>,
    wind_ned: Vector3<f64>,
) -> FlightState {
    let (roll, pitch, yaw) = s.attitude.euler_angles();
    let height = -s.pos_ned.z;
    let air_state = atmosphere.at(origin_alt_m + height);
    let air = AirData::from_air_velocity(v_air_body, air_state.density_kg_m3);
    let vel_ned = s.vel_ned();
    let gs = vel_ned.x.hypot(vel_ned.y);
    FlightState {
        time_s,
        pos_ned: s.pos_ned,
        geodetic: origin.to_geodetic(s.pos_ned.x, s.pos_ned.y, s.pos_ned.z),
        height_m: height,
        roll_rad: roll,
        pitch_rad: pitch,
        heading_rad: wrap_2pi(yaw),
        omega_body: s.omega_body,
        air,
        cas_mps: atmosphere::tas_to_cas(air.airspeed_mps, &air_state),
        vel_ned,
        ground_speed_mps: gs,
        track_rad: if gs > 1e-6 { wrap_2pi(vel_ned.y.atan2(vel_ned.x)) } else { wrap_2pi(yaw) },
        climb_rate_mps: -vel_ned.z,
        wind_ned,
    }
}

/// A body state flying with air-relative body velocity `v_air_body` at the given attitude,
/// in a steady wind: the ground velocity is the air velocity plus the wind.
pub fn state_in_wind(
    pos_ned: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
    v_air_body: Vector3<f64>,
    omega_body: Vector3<f64>,
    wind: &WindConfig,
) -> RigidBodyState {
    let vel_body = v_air_body + attitude.inverse_transform_vector(&wind.steady_ned());
    RigidBodyState { pos_ned, vel_body, attitude, omega_body }
}
