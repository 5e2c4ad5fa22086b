//! Gymnasium's classic-control tasks, with Gymnasium's exact dynamics, reset
//! distributions, rewards and termination rules, used to check the learning algorithms
//! against published results before they are trusted on flight tasks.
//!
//! Constants are Gymnasium 1.x's (`gymnasium/envs/classic_control/cartpole.py`,
//! `pendulum.py`); time limits are the registered `max_episode_steps` (500 and 200).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Env, EnvError, Space, Step};

/// Info of the classic tasks: nothing beyond the step itself.
pub type NoInfo = ();

/// CartPole-v1: push a cart left or right to keep a pole upright.
pub struct CartPole {
    state: [f64; 4],
    steps: u32,
    /// `false` before the first reset and after an episode ends.
    running: bool,
    /// Hide the velocities (x_dot, theta_dot) from the observation: the partially
    /// observed variant that needs memory (sb3-contrib's `CartPoleNoVel`).
    mask_velocity: bool,
    rng: ChaCha8Rng,
    obs_space: Space,
    act_space: Space,
}

impl CartPole {
    const GRAVITY: f64 = 9.8;
    const MASS_CART: f64 = 1.0;
    const MASS_POLE: f64 = 0.1;
    /// Half the pole's length.
    const LENGTH: f64 = 0.5;
    const FORCE_MAG: f64 = 10.0;
    const TAU: f64 = 0.02;
    const THETA_LIMIT: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
    const X_LIMIT: f64 = 2.4;
    pub const MAX_STEPS: u32 = 500;

    /// CartPole-v1.
    pub fn new() -> Self {
        Self::build(false)
    }

    /// CartPole-v1 observing only cart position and pole angle.
    pub fn velocity_masked() -> Self {
        Self::build(true)
    }

    fn build(mask_velocity: bool) -> Self {
        let high = [Self::X_LIMIT as f32 * 2.0, f32::MAX, Self::THETA_LIMIT as f32 * 2.0, f32::MAX];
        let high: Vec<f32> = if mask_velocity { vec![high[0], high[2]] } else { high.to_vec() };
        Self {
            state: [0.0; 4],
            steps: 0,
            running: false,
            mask_velocity,
            rng: ChaCha8Rng::seed_from_u64(0),
            obs_space: Space::Box { low: high.iter().map(|h| -h).collect(), high },
            act_space: Space::Discrete { n: 2 },
        }
    }

    fn observation(&self) -> Vec<f32> {
        let s = self.state.map(|v| v as f32);
        if self.mask_velocity { vec![s[0], s[2]] } else { s.to_vec() }
    }
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for CartPole {
    type Options = ();
    type Info = NoInfo;

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, _options: Option<&()>) -> Result<Vec<f32>, EnvError> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        for v in &mut self.state {
            *v = self.rng.random_range(-0.05..0.05);
        }
        self.steps = 0;
        self.running = true;
        Ok(self.observation())
    }

    fn step(&mut self, action: &[f32]) -> Result<Step<NoInfo>, EnvError> {
        if !self.running {
            return Err(EnvError::NeedsReset);
        }
        if let Some(reason) = self.act_space.violation(action) {
            return Err(EnvError::InvalidAction { action: action.to_vec(), space: self.act_space.to_string(), reason });
        }
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action[0] == 1.0 { Self::FORCE_MAG } else { -Self::FORCE_MAG };
        let (sin, cos) = theta.sin_cos();
        let total_mass = Self::MASS_CART + Self::MASS_POLE;
        let pole_mass_length = Self::MASS_POLE * Self::LENGTH;
        // Florian (2007), "Correct equations for the dynamics of the cart-pole system", as
        // Gymnasium implements them (frictionless), integrated with explicit Euler.
        let temp = (force + pole_mass_length * theta_dot * theta_dot * sin) / total_mass;
        let theta_acc = (Self::GRAVITY * sin - cos * temp)
            / (Self::LENGTH * (4.0 / 3.0 - Self::MASS_POLE * cos * cos / total_mass));
        let x_acc = temp - pole_mass_length * theta_acc * cos / total_mass;
        self.state = [
            x + Self::TAU * x_dot,
            x_dot + Self::TAU * x_acc,
            theta + Self::TAU * theta_dot,
            theta_dot + Self::TAU * theta_acc,
        ];
        self.steps += 1;
        let terminated = self.state[0].abs() > Self::X_LIMIT || self.state[2].abs() > Self::THETA_LIMIT;
        let truncated = !terminated && self.steps >= Self::MAX_STEPS;
        self.running = !(terminated || truncated);
        // Gymnasium rewards 1 for every step, the terminating one included.
        Ok(Step { obs: self.observation(), reward: 1.0, terminated, truncated, info: () })
    }
}

/// Pendulum-v1: swing a torque-limited pendulum up and hold it.
pub struct Pendulum {
    theta: f64,
    theta_dot: f64,
    steps: u32,
    running: bool,
    rng: ChaCha8Rng,
    obs_space: Space,
    act_space: Space,
}

impl Pendulum {
    const MAX_SPEED: f64 = 8.0;
    const MAX_TORQUE: f32 = 2.0;
    const DT: f64 = 0.05;
    const G: f64 = 10.0;
    const M: f64 = 1.0;
    const L: f64 = 1.0;
    pub const MAX_STEPS: u32 = 200;

    pub fn new() -> Self {
        Self {
            theta: 0.0,
            theta_dot: 0.0,
            steps: 0,
            running: false,
            rng: ChaCha8Rng::seed_from_u64(0),
            obs_space: Space::Box { low: vec![-1.0, -1.0, -8.0], high: vec![1.0, 1.0, 8.0] },
            act_space: Space::uniform_box(1, -Self::MAX_TORQUE, Self::MAX_TORQUE),
        }
    }

    /// The (angle, angular velocity) state, angle 0 upright.
    pub fn state(&self) -> (f64, f64) {
        (self.theta, self.theta_dot)
    }

    /// The reward Gymnasium gives for torque `u` in state (θ, θ̇).
    pub fn reward(theta: f64, theta_dot: f64, u: f64) -> f64 {
        let th = angle_normalize(theta);
        -(th * th + 0.1 * theta_dot * theta_dot + 0.001 * u * u)
    }

    /// The observation (cos θ, sin θ, θ̇) of a state.
    pub fn observe(theta: f64, theta_dot: f64) -> Vec<f32> {
        vec![theta.cos() as f32, theta.sin() as f32, theta_dot as f32]
    }
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

fn angle_normalize(x: f64) -> f64 {
    use std::f64::consts::PI;
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Env for Pendulum {
    type Options = ();
    type Info = NoInfo;

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset(&mut self, seed: Option<u64>, _options: Option<&()>) -> Result<Vec<f32>, EnvError> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.theta = self.rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        self.theta_dot = self.rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.running = true;
        Ok(Self::observe(self.theta, self.theta_dot))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step<NoInfo>, EnvError> {
        if !self.running {
            return Err(EnvError::NeedsReset);
        }
        if action.len() != 1 || !action[0].is_finite() {
            return Err(EnvError::InvalidAction {
                action: action.to_vec(),
                space: self.act_space.to_string(),
                reason: "expected one finite torque".into(),
            });
        }
        // Gymnasium clips the torque rather than refusing it.
        let u = action[0].clamp(-Self::MAX_TORQUE, Self::MAX_TORQUE) as f64;
        let reward = Self::reward(self.theta, self.theta_dot, u);
        let theta_dot = self.theta_dot
            + (3.0 * Self::G / (2.0 * Self::L) * self.theta.sin() + 3.0 / (Self::M * Self::L * Self::L) * u) * Self::DT;
        self.theta_dot = theta_dot.clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
        self.theta += self.theta_dot * Self::DT;
        self.steps += 1;
        let truncated = self.steps >= Self::MAX_STEPS;
        self.running = !truncated;
        Ok(Step { obs: Self::observe(self.theta, self.theta_dot), reward, terminated: false, truncated, info: () })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cartpole_falls_when_pushed_one_way_and_truncates_at_500() {
        let mut env = CartPole::new();
        env.reset(Some(0), None).unwrap();
        let mut n = 0;
        loop {
            n += 1;
            let s = env.step(&[1.0]).unwrap();
            if s.terminated {
                break;
            }
            assert!(n < 100, "always pushing right must topple the pole");
        }
        assert!((8..=12).contains(&n), "Gymnasium's CartPole falls in about 9-10 steps, got {n}");
        assert_eq!(env.step(&[0.0]), Err(EnvError::NeedsReset));
        assert!(env.step(&[2.0]).is_err());
    }

    #[test]
    fn pendulum_reward_and_clip() {
        assert_eq!(Pendulum::reward(0.0, 0.0, 0.0), 0.0);
        let worst = Pendulum::reward(std::f64::consts::PI, 8.0, 2.0);
        assert!((worst + (std::f64::consts::PI.powi(2) + 6.4 + 0.004)).abs() < 1e-9);
        let mut env = Pendulum::new();
        env.reset(Some(1), None).unwrap();
        let mut steps = 0;
        while !env.step(&[100.0]).unwrap().truncated {
            steps += 1;
            assert!(env.state().1.abs() <= 8.0);
        }
        assert_eq!(steps + 1, Pendulum::MAX_STEPS);
    }

    #[test]
    fn masked_cartpole_hides_velocities() {
        let mut full = CartPole::new();
        let mut masked = CartPole::velocity_masked();
        let a = full.reset(Some(3), None).unwrap();
        let b = masked.reset(Some(3), None).unwrap();
        assert_eq!(b, vec![a[0], a[2]]);
        assert_eq!(masked.observation_space().flat_dim(), 2);
    }
}
