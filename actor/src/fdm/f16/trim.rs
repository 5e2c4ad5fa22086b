//! Trim: steady, wings-level, level flight at a given altitude and true airspeed, solved
//! for angle of attack, elevator and throttle as JSBSim's full trim does; then the stick
//! trim that makes the flight-control system hold that elevator.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};

use super::engine::Engine;
use super::fcs::{FlightControlSystem, PilotCommands, Surfaces};
use super::sim::{loads, F16Simulation};
use super::F16;
use crate::fdm::atmosphere::Atmosphere;
use crate::fdm::rigid_body::RigidBodyState;
use crate::fdm::sim::{state_in_wind, SimConfig};
use crate::fdm::trim::Newton3;
use crate::fdm::units::G0;
use crate::fdm::wind::WindConfig;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct F16Trim {
    pub altitude_m: f64,
    pub tas_mps: f64,
    pub alpha_rad: f64,
    pub elevator_rad: f64,
    /// Throttle position (0 idle, 1 military, 2 full afterburner).
    pub throttle_position: f64,
    pub thrust_n: f64,
    /// The commands that hold the trim: throttle command and pitch trim (stick centred).
    pub commands: PilotCommands,
}

#[derive(Debug, thiserror::Error)]
#[error("no level trim for the F-16 at {tas_mps:.1} m/s TAS and {altitude_m:.0} m: {reason}")]
pub struct F16TrimError {
    pub tas_mps: f64,
    pub altitude_m: f64,
    pub reason: &'static str,
}

fn trim_surfaces(ac: &F16, alpha: f64, elevator: f64, throttle: f64) -> Surfaces {
    let [high_alpha, alpha_flap, _] = ac.fcs.leading_edge_flap_rad;
    // The leading-edge flap schedule (Mach above 0.9 aside, which level trim here does not
    // reach without afterburner): the FCS will schedule the same at this alpha.
    let leading_edge_flap = if alpha > 0.2618 { high_alpha } else if alpha > 0.0873 { alpha_flap } else { 0.0 };
    Surfaces { elevator, leading_edge_flap, throttle, ..Surfaces::default() }
}

/// Solve for (α, δe, throttle position) such that the body accelerations and the pitch
/// acceleration vanish in level flight at `altitude_m` and `tas_mps` ([`Newton3`] on the
/// simulator's own loads).
pub fn trim_level(ac: &F16, atm: &Atmosphere, altitude_m: f64, tas_mps: f64) -> Result<F16Trim, F16TrimError> {
    let err = |reason| F16TrimError { tas_mps, altitude_m, reason };
    if !(tas_mps.is_finite() && tas_mps > 30.0) {
        return Err(err("airspeed must be a finite number above 30 m/s"));
    }
    if !altitude_m.is_finite() {
        return Err(err("altitude must be finite"));
    }
    let air = atm.at(altitude_m);
    let mach = tas_mps / air.speed_of_sound_mps;
    let density_altitude = atm.density_altitude_m(altitude_m);
    let residual = |x: &Vector3<f64>| -> Vector3<f64> {
        let (alpha, elevator, throttle) = (x[0], x[1], x[2]);
        let v_air = Vector3::new(tas_mps * alpha.cos(), 0.0, tas_mps * alpha.sin());
        let thrust = ac.engine.steady_thrust(throttle, mach, density_altitude);
        let l = loads(ac, &v_air, &Vector3::zeros(), &air, altitude_m, &trim_surfaces(ac, alpha, elevator, throttle), thrust);
        // Level: pitch attitude equals alpha.
        let g_body = Vector3::new(-G0 * alpha.sin(), 0.0, G0 * alpha.cos());
        let acc = l.force / ac.mass_kg + g_body;
        Vector3::new(acc.x, acc.z, (ac.inertia_inv * l.moment).y)
    };
    let newton = Newton3 { tolerance: 1e-9, iterations: 200, fd_step: 1e-7, min_step: 1e-5 };
    let x = newton.solve(Vector3::new(0.05, 0.0, 0.5), residual).map_err(err)?;
    let (alpha, elevator, throttle) = (x[0], x[1], x[2]);
    if elevator.abs() > ac.fcs.elevator_max_rad {
        return Err(err("trim elevator is beyond its travel"));
    }
    if !(0.0..=2.0).contains(&throttle) {
        return Err(err("trim needs more thrust than full afterburner (or less than idle)"));
    }
    let pitch_trim = pitch_trim_for(ac, alpha, elevator).ok_or_else(|| err("the FCS cannot hold the trim elevator with the stick"))?;
    let commands = PilotCommands { throttle: throttle / ac.fcs.throttle_gain, pitch_trim, ..PilotCommands::default() };
    Ok(F16Trim {
        altitude_m,
        tas_mps,
        alpha_rad: alpha,
        elevator_rad: elevator,
        throttle_position: throttle,
        thrust_n: ac.engine.steady_thrust(throttle, mach, density_altitude),
        commands,
    })
}

/// The pitch-trim command under which the FCS, in steady level flight at `alpha` (no pitch
/// rate, the pilot feeling −cos θ g), holds `elevator`. The pitch PID acts as P in flight
/// ([`super::fcs`]), so the channel is linear in the stick: invert it.
fn pitch_trim_for(ac: &F16, alpha: f64, elevator: f64) -> Option<f64> {
    let d = &ac.fcs;
    let kp = d.pitch_pid[0];
    // Level flight: corrected load = −cos θ − cos θ (see the FCS), θ = α.
    let load_term = -d.load_factor_gain * (-2.0 * alpha.cos());
    let scheduled = (elevator / d.elevator_max_rad - d.alpha_limiter_gain * alpha - kp * load_term) / (1.0 + kp);
    let stick = scheduled / d.pitch_alpha_schedule.eval(alpha);
    let [lo, hi] = d.pitch_command_limits;
    (stick.is_finite() && (lo..=hi).contains(&stick)).then_some(stick)
}

impl F16Trim {
    /// Pitch attitude, rad (level flight: equal to alpha).
    pub fn pitch_rad(&self) -> f64 {
        self.alpha_rad
    }

    /// The rigid-body state of this trim flying on `heading_rad` at its altitude.
    pub fn state(&self, config: &SimConfig, wind: &WindConfig, heading_rad: f64) -> RigidBodyState {
        let attitude = UnitQuaternion::from_euler_angles(0.0, self.alpha_rad, heading_rad);
        let v_air = Vector3::new(self.tas_mps * self.alpha_rad.cos(), 0.0, self.tas_mps * self.alpha_rad.sin());
        let pos = Vector3::new(0.0, 0.0, -(self.altitude_m - config.origin.alt_m));
        state_in_wind(pos, attitude, v_air, Vector3::zeros(), wind)
    }

    /// A simulation starting in this trim, engine settled and actuators in place.
    pub fn simulation(&self, ac: Arc<F16>, config: SimConfig, wind: WindConfig, heading_rad: f64) -> F16Simulation {
        let air = config.atmosphere.at(self.altitude_m);
        let mach = self.tas_mps / air.speed_of_sound_mps;
        let engine = Engine::settled(&ac.engine, self.throttle_position, mach, config.atmosphere.density_altitude_m(self.altitude_m));
        let fcs = FlightControlSystem::trimmed(&ac.fcs, self.elevator_rad);
        let state = self.state(&config, &wind, heading_rad);
        F16Simulation::new(ac, config, wind, state, fcs, engine, self.commands)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fdm::units::FT_TO_M;

    #[test]
    fn the_trim_holds_in_the_simulator() {
        let ac = Arc::new(F16::shipped());
        let trim = trim_level(&ac, &Atmosphere::default(), 30_000.0 * FT_TO_M, 750.0 * FT_TO_M).unwrap();
        let mut sim = trim.simulation(ac, SimConfig::default(), WindConfig::calm(), 0.0);
        for _ in 0..120 * 10 {
            sim.step();
        }
        let f = sim.f16_state();
        assert!((f.flight.height_m - 30_000.0 * FT_TO_M).abs() < 3.0, "height {:.2} m", f.flight.height_m);
        assert!((f.flight.air.alpha_rad - trim.alpha_rad).abs() < 2e-4, "alpha drifted to {:.4}°", f.flight.air.alpha_rad.to_degrees());
        assert!((f.surfaces.elevator - trim.elevator_rad).abs() < 2e-4, "the FCS holds the trim elevator");
        assert!((f.load_factor() - trim.alpha_rad.cos()).abs() < 1e-3);
    }

    #[test]
    fn impossible_trims_are_refused_with_the_reason() {
        let ac = F16::shipped();
        let e = trim_level(&ac, &Atmosphere::default(), 9000.0, 10.0).unwrap_err().to_string();
        assert!(e.contains("above 30 m/s"), "{e}");
        let e = trim_level(&ac, &Atmosphere::default(), 15_000.0, 700.0).unwrap_err().to_string();
        assert!(e.contains("F-16"), "{e}");
    }
}
