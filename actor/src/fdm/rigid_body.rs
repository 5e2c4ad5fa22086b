//! Rigid-body 6-DoF state and its fixed-step RK4 integration.
//!
//! Body axes x forward, y right, z down; attitude is the unit quaternion rotating body
//! vectors into the local NED frame; the earth is flat and does not rotate (adequate for
//! minutes of low-speed flight over a few kilometres).

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBodyState {
    /// Position of the centre of gravity in NED, m.
    pub pos_ned: Vector3<f64>,
    /// Velocity relative to the ground, body axes (u, v, w), m/s.
    pub vel_body: Vector3<f64>,
    /// Body → NED rotation.
    pub attitude: UnitQuaternion<f64>,
    /// Angular rate relative to NED, body axes (p, q, r), rad/s.
    pub omega_body: Vector3<f64>,
}

impl RigidBodyState {
    pub fn vel_ned(&self) -> Vector3<f64> {
        self.attitude * self.vel_body
    }
}

/// Forces and moments acting at the centre of gravity, body axes (N, N·m).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Loads {
    pub force: Vector3<f64>,
    pub moment: Vector3<f64>,
}

/// Mass properties the equations of motion need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    pub mass_kg: f64,
    pub inertia: Matrix3<f64>,
    pub inertia_inv: Matrix3<f64>,
}

/// Time derivative of a [`RigidBodyState`]; the attitude derivative is a raw quaternion.
#[derive(Clone, Copy, Debug)]
struct StateDot {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    att: Quaternion<f64>,
    omega: Vector3<f64>,
}

/// Intermediate RK4 state: the quaternion is left unnormalised between stages.
#[derive(Clone, Copy, Debug)]
struct Stage {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    att: Quaternion<f64>,
    omega: Vector3<f64>,
}

impl Stage {
    fn from_state(s: &RigidBodyState) -> Self {
        Self { pos: s.pos_ned, vel: s.vel_body, att: *s.attitude.quaternion(), omega: s.omega_body }
    }

    fn advanced(&self, d: &StateDot, h: f64) -> Self {
        Self { pos: self.pos + d.pos * h, vel: self.vel + d.vel * h, att: self.att + d.att * h, omega: self.omega + d.omega * h }
    }

    fn state(&self) -> RigidBodyState {
        RigidBodyState {
            pos_ned: self.pos,
            vel_body: self.vel,
            attitude: UnitQuaternion::new_normalize(self.att),
            omega_body: self.omega,
        }
    }
}

/// Newton–Euler equations: `loads` gives the non-gravitational loads at a state; gravity
/// (uniform, `g` down) is added here.
fn derivative(
    stage: &Stage,
    mp: &MassProperties,
    g: f64,
    loads: &mut impl FnMut(&RigidBodyState) -> Loads,
) -> StateDot {
    let s = stage.state();
    let l = loads(&s);
    let gravity_body = s.attitude.inverse_transform_vector(&Vector3::new(0.0, 0.0, g));
    let w = s.omega_body;
    let iw = mp.inertia * w;
    StateDot {
        pos: s.attitude * s.vel_body,
        vel: l.force / mp.mass_kg + gravity_body - w.cross(&s.vel_body),
        att: *s.attitude.quaternion() * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5,
        omega: mp.inertia_inv * (l.moment - w.cross(&iw)),
    }
}

/// One classical fourth-order Runge–Kutta step of length `dt`; the attitude quaternion is
/// renormalised at the end of the step.
pub fn rk4_step(
    state: &RigidBodyState,
    mp: &MassProperties,
    g: f64,
    dt: f64,
    mut loads: impl FnMut(&RigidBodyState) -> Loads,
) -> RigidBodyState {
    let y0 = Stage::from_state(state);
    let k1 = derivative(&y0, mp, g, &mut loads);
    let k2 = derivative(&y0.advanced(&k1, dt / 2.0), mp, g, &mut loads);
    let k3 = derivative(&y0.advanced(&k2, dt / 2.0), mp, g, &mut loads);
    let k4 = derivative(&y0.advanced(&k3, dt), mp, g, &mut loads);
    let sum = |a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>, d: Vector3<f64>| (a + (b + c) * 2.0 + d) * (dt / 6.0);
    let att = y0.att + (k1.att + (k2.att + k3.att) * 2.0 + k4.att) * (dt / 6.0);
    Stage {
        pos: y0.pos + sum(k1.pos, k2.pos, k3.pos, k4.pos),
        vel: y0.vel + sum(k1.vel, k2.vel, k3.vel, k4.vel),
        att,
        omega: y0.omega + sum(k1.omega, k2.omega, k3.omega, k4.omega),
    }
    .state()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body() -> MassProperties {
        let inertia = Matrix3::from_diagonal(&Vector3::new(1285.0, 1825.0, 2667.0));
        MassProperties { mass_kg: 850.0, inertia, inertia_inv: inertia.try_inverse().unwrap() }
    }

    #[test]
    fn free_fall_is_exact_for_a_quadratic() {
        let s0 = RigidBodyState {
            pos_ned: Vector3::zeros(),
            vel_body: Vector3::new(30.0, 0.0, 0.0),
            attitude: UnitQuaternion::identity(),
            omega_body: Vector3::zeros(),
        };
        let mut s = s0;
        for _ in 0..1200 {
            s = rk4_step(&s, &body(), 9.80665, 1.0 / 120.0, |_| Loads::default());
        }
        // RK4 integrates a constant acceleration exactly: z = g t²/2, x = u t.
        assert!((s.pos_ned.z - 0.5 * 9.80665 * 100.0).abs() < 1e-8, "{}", s.pos_ned.z);
        assert!((s.pos_ned.x - 300.0).abs() < 1e-8);
    }

    #[test]
    fn torque_free_tumbling_keeps_unit_quaternion_and_rotational_energy() {
        let mp = body();
        let mut s = RigidBodyState {
            pos_ned: Vector3::zeros(),
            vel_body: Vector3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
            omega_body: Vector3::new(0.7, 0.05, -0.4),
        };
        let energy = |s: &RigidBodyState| 0.5 * s.omega_body.dot(&(mp.inertia * s.omega_body));
        let momentum = |s: &RigidBodyState| s.attitude * (mp.inertia * s.omega_body);
        let (e0, h0) = (energy(&s), momentum(&s));
        for _ in 0..12_000 {
            s = rk4_step(&s, &mp, 0.0, 1.0 / 120.0, |_| Loads::default());
            assert!((s.attitude.quaternion().norm() - 1.0).abs() < 1e-12);
        }
        assert!((energy(&s) - e0).abs() / e0 < 1e-6, "rotational energy drifted");
        assert!((momentum(&s) - h0).norm() / h0.norm() < 1e-6, "angular momentum drifted");
    }
}
