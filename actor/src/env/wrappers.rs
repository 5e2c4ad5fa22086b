//! Environment wrappers.

use std::collections::BTreeMap;

use super::{Env, EnvError, Space, Step, Tunable};

/// Hides the task's reward (always 0): imitation learners train on this, so that reaching
/// the expert's return proves they never read the true reward.
pub struct WithoutReward<E>(pub E);

impl<E: Env> Env for WithoutReward<E> {
    type Options = E::Options;
    type Info = E::Info;

    fn observation_space(&self) -> &Space {
        self.0.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.0.action_space()
    }
    fn reset(&mut self, seed: Option<u64>, options: Option<&E::Options>) -> Result<Vec<f32>, EnvError> {
        self.0.reset(seed, options)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step<E::Info>, EnvError> {
        let mut s = self.0.step(action)?;
        s.reward = 0.0;
        Ok(s)
    }
    fn action_mask(&self) -> Option<Vec<bool>> {
        self.0.action_mask()
    }
}

/// The wrapped task's settings and outcomes: hiding the reward changes neither.
impl<E: Tunable> Tunable for WithoutReward<E> {
    const SETTINGS: &'static [&'static str] = E::SETTINGS;
    fn apply_settings(&mut self, settings: &BTreeMap<String, f64>) -> Result<(), EnvError> {
        self.0.apply_settings(settings)
    }
    fn outcome(info: &E::Info) -> Option<(&'static str, bool)> {
        E::outcome(info)
    }
}
