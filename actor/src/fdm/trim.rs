//! Trim: the steady, wings-level, engine-off glide at a given airspeed.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::aero::{aero_loads, AirData, Controls};
use super::aircraft::Aircraft;
use super::atmosphere::{cas_to_tas, Atmosphere};
use super::units::G0;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlideTrim {
    pub alpha_rad: f64,
    pub elevator_rad: f64,
    /// Flight-path angle relative to the air mass (negative: descending).
    pub gamma_rad: f64,
    pub tas_mps: f64,
}

impl GlideTrim {
    pub fn pitch_rad(&self) -> f64 {
        self.gamma_rad + self.alpha_rad
    }
    /// Still-air glide ratio, horizontal distance per height lost.
    pub fn glide_ratio(&self) -> f64 {
        -1.0 / self.gamma_rad.tan()
    }
    /// Still-air sink rate, m/s (positive down).
    pub fn sink_rate_mps(&self) -> f64 {
        -self.tas_mps * self.gamma_rad.sin()
    }
    /// Air-relative body velocity.
    pub fn air_velocity_body(&self) -> Vector3<f64> {
        Vector3::new(self.tas_mps * self.alpha_rad.cos(), 0.0, self.tas_mps * self.alpha_rad.sin())
    }
}

#[derive(Debug, thiserror::Error)]
#[error("no steady glide at {cas_mps:.1} m/s CAS and {altitude_m:.0} m: {reason}")]
pub struct TrimError {
    pub cas_mps: f64,
    pub altitude_m: f64,
    pub reason: &'static str,
}

/// Solve for (α, δe, γ) such that the body accelerations and pitch acceleration vanish in a
/// wings-level glide at calibrated airspeed `cas_mps`. Newton's method with a
/// finite-difference Jacobian on the real force model, so the trim matches what the
/// simulator flies.
pub fn trim_glide(ac: &Aircraft, atm: &Atmosphere, altitude_m: f64, cas_mps: f64) -> Result<GlideTrim, TrimError> {
    let err = |reason| TrimError { cas_mps, altitude_m, reason };
    if !(cas_mps.is_finite() && cas_mps > 5.0) {
        return Err(err("airspeed must be a finite number above 5 m/s"));
    }
    let air = atm.at(altitude_m);
    let tas = cas_to_tas(cas_mps, &air);
    let residual = |x: &Vector3<f64>| -> Vector3<f64> {
        let (alpha, de, gamma) = (x[0], x[1], x[2]);
        let v_air = Vector3::new(tas * alpha.cos(), 0.0, tas * alpha.sin());
        let ad = AirData::from_air_velocity(&v_air, air.density_kg_m3);
        let loads = aero_loads(ac, &ad, &Vector3::zeros(), 0.0, &Controls { elevator: de, ..Default::default() });
        let att = UnitQuaternion::from_euler_angles(0.0, gamma + alpha, 0.0);
        let g_body = att.inverse_transform_vector(&Vector3::new(0.0, 0.0, G0));
        let acc = loads.force / ac.mass_kg + g_body;
        let qdot = (ac.inertia_inv * loads.moment).y;
        Vector3::new(acc.x, acc.z, qdot)
    };
    let newton = Newton3 { tolerance: 1e-10, iterations: 100, fd_step: 1e-6, min_step: 1e-4 };
    let x = newton.solve(Vector3::new(0.08, 0.0, -0.1), residual).map_err(err)?;
    let trim = GlideTrim { alpha_rad: x[0], elevator_rad: x[1], gamma_rad: x[2], tas_mps: tas };
    let (lo, hi) = ac.limits.elevator;
    if !(lo..=hi).contains(&trim.elevator_rad) {
        return Err(err("trim elevator is beyond its travel"));
    }
    Ok(trim)
}

/// Damped Newton's method on a residual of three unknowns, the Jacobian by forward
/// differences on the real force model, so a trim matches what the simulator flies.
pub(crate) struct Newton3 {
    /// Converged when the residual's norm falls below this.
    pub tolerance: f64,
    pub iterations: usize,
    /// Forward-difference step of the Jacobian.
    pub fd_step: f64,
    /// Smallest fraction of a Newton step tried before taking it anyway.
    pub min_step: f64,
}

impl Newton3 {
    pub(crate) fn solve(&self, mut x: Vector3<f64>, residual: impl Fn(&Vector3<f64>) -> Vector3<f64>) -> Result<Vector3<f64>, &'static str> {
        for _ in 0..self.iterations {
            let r = residual(&x);
            if r.norm() < self.tolerance {
                return Ok(x);
            }
            let mut jac = Matrix3::zeros();
            for j in 0..3 {
                let mut xp = x;
                xp[j] += self.fd_step;
                jac.set_column(j, &((residual(&xp) - r) / self.fd_step));
            }
            let dx = jac.lu().solve(&(-r)).ok_or("singular trim Jacobian")?;
            // The coefficient tables are piecewise linear, so a full Newton step can hop
            // back and forth over a breakpoint: halve the step until the residual shrinks.
            let mut step = 1.0;
            while step > self.min_step && residual(&(x + dx * step)).norm() >= r.norm() {
                step *= 0.5;
            }
            x += dx * step;
            if !x.iter().all(|v| v.is_finite()) {
                break;
            }
        }
        Err("Newton iteration did not converge")
    }
}
