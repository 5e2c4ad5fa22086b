//! A vectorised runner: many environments of one kind stepped as a batch, with automatic
//! reset (Stable-Baselines3's convention: the observation returned for a finished
//! environment is the first of its next episode; the last one is kept in `final_obs`).

use super::{Env, EnvError};

/// The results of one batched step, flattened row-major (`num_envs × obs_dim`).
#[derive(Clone, Debug, PartialEq)]
pub struct VecStep<I> {
    pub obs: Vec<f32>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub infos: Vec<I>,
    /// For environments whose episode ended at this step: their last observation.
    pub final_obs: Vec<Option<Vec<f32>>>,
}

pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    obs_dim: usize,
    act_dim: usize,
}

impl<E: Env> VecEnv<E> {
    /// `envs` must be non-empty and share their spaces.
    pub fn new(envs: Vec<E>) -> Result<Self, EnvError> {
        let first = envs.first().ok_or_else(|| EnvError::InvalidSetting {
            field: "num_envs".into(),
            reason: "a vectorised runner needs at least one environment".into(),
        })?;
        let (obs_space, act_space) = (first.observation_space().clone(), first.action_space().clone());
        if envs.iter().any(|e| *e.observation_space() != obs_space || *e.action_space() != act_space) {
            return Err(EnvError::InvalidSetting { field: "envs".into(), reason: "environments have different spaces".into() });
        }
        Ok(Self { obs_dim: obs_space.flat_dim(), act_dim: act_space.flat_dim(), envs })
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    pub fn envs(&self) -> &[E] {
        &self.envs
    }
    pub fn envs_mut(&mut self) -> &mut [E] {
        &mut self.envs
    }

    /// Reset every environment; environment `i` gets seed `seed + i`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        let mut obs = Vec::with_capacity(self.envs.len() * self.obs_dim);
        for (i, env) in self.envs.iter_mut().enumerate() {
            obs.extend(env.reset(seed.map(|s| s.wrapping_add(i as u64)), None)?);
        }
        Ok(obs)
    }

    /// Every environment's [`Env::action_mask`] for its current observation, rows side by
    /// side (after [`Self::step`], the first observation of an episode that just began);
    /// `None` if the environments do not mask.
    pub fn action_masks(&self) -> Option<Vec<bool>> {
        let mut out = Vec::new();
        for env in &self.envs {
            out.extend(env.action_mask()?);
        }
        Some(out)
    }

    /// Step every environment with its row of `actions` (`num_envs × act_dim`).
    pub fn step(&mut self, actions: &[f32]) -> Result<VecStep<E::Info>, EnvError> {
        let n = self.envs.len();
        if actions.len() != n * self.act_dim {
            return Err(EnvError::InvalidAction {
                action: actions.to_vec(),
                space: format!("{n} × {}", self.act_dim),
                reason: format!("expected {} values for {n} environments, got {}", n * self.act_dim, actions.len()),
            });
        }
        let mut out = VecStep {
            obs: Vec::with_capacity(n * self.obs_dim),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
            final_obs: Vec::with_capacity(n),
        };
        for (env, action) in self.envs.iter_mut().zip(actions.chunks_exact(self.act_dim)) {
            let step = env.step(action)?;
            if step.terminated || step.truncated {
                out.obs.extend(env.reset(None, None)?);
                out.final_obs.push(Some(step.obs));
            } else {
                out.obs.extend(step.obs);
                out.final_obs.push(None);
            }
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
            out.infos.push(step.info);
        }
        Ok(out)
    }
}
