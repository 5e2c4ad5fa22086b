//! On-policy rollout storage and Generalized Advantage Estimation (Schulman et al. 2016).
//!
//! Storage is time-major: entry `t * n_envs + e` is step `t` of environment `e`.

use glidepath_actor::env::VecStep;
use rand::Rng;

use crate::networks::ActionHead;
use crate::normalize::{ObsNormalizer, RewardScaler};

/// `n_steps` steps of `n_envs` environments, as collected by an actor.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rollout {
    pub n_envs: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Observations the actions were chosen from (normalised if the policy normalises).
    pub obs: Vec<f32>,
    /// Actions as sampled (before clipping to the action box).
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    /// The environment's observations (before normalisation) and the observation each
    /// step led to (the episode's last one where it ended), for discriminators.
    pub env_obs: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// Rewards the learner optimises: the environment's, or a learned reward written over them.
    pub rewards: Vec<f32>,
    /// γ·V(final observation) where a time limit cut the episode, else 0: added to the
    /// reward so the cut is not mistaken for a terminal state (SB3's treatment of truncation).
    pub bootstrap: Vec<f32>,
    /// 1.0 where the step is the first of an episode.
    pub episode_starts: Vec<f32>,
    /// The step ended its episode (terminated or truncated).
    pub dones: Vec<bool>,
    /// The step reached a terminal state (not a time-limit cut).
    pub terminated: Vec<bool>,
    /// V of the observation after the last step, per environment.
    pub last_values: Vec<f32>,
    /// Undiscounted returns and lengths of the episodes that ended in this rollout.
    pub episode_returns: Vec<f64>,
    pub episode_lengths: Vec<u32>,
}

impl Rollout {
    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn n_steps(&self) -> usize {
        self.len() / self.n_envs.max(1)
    }

    /// Mean undiscounted return of the episodes that ended in this rollout, if any.
    pub fn mean_episode_return(&self) -> Option<f64> {
        (!self.episode_returns.is_empty()).then(|| self.episode_returns.iter().sum::<f64>() / self.episode_returns.len() as f64)
    }

    /// Advantages and returns (advantage + value) by GAE(λ).
    pub fn advantages(&self, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
        let rewards: Vec<f32> = self.rewards.iter().zip(&self.bootstrap).map(|(r, b)| r + b).collect();
        gae(&rewards, &self.values, &self.dones, &self.last_values, self.n_envs, gamma, lambda)
    }
}

/// Where each environment of an on-policy collector stands between steps and rollouts:
/// its current observation, whether that observation starts an episode, and the running
/// return and length of its episode.
#[derive(Clone, Debug)]
pub struct EpisodeCursor {
    pub obs: Vec<f32>,
    pub episode_starts: Vec<f32>,
    returns: Vec<f64>,
    lengths: Vec<u32>,
}

/// The per-step quantities only the policy knows, for [`EpisodeCursor::advance`].
pub struct PolicyStep {
    /// Observations as the policy saw them (normalised if it normalises).
    pub obs: Vec<f32>,
    pub values: Vec<f32>,
    /// Rewards as the learner optimises them (after any scaling).
    pub rewards: Vec<f32>,
    pub bootstrap: Vec<f32>,
}

impl EpisodeCursor {
    /// Every environment at the start of an episode, observing `obs`.
    pub fn new(obs: Vec<f32>, n_envs: usize) -> Self {
        Self { obs, episode_starts: vec![1.0; n_envs], returns: vec![0.0; n_envs], lengths: vec![0; n_envs] }
    }

    /// Record one vectorised step in `rollout` (episode returns from the environment's own
    /// rewards), then move to the step's observations.
    pub fn advance<I>(&mut self, rollout: &mut Rollout, step: VecStep<I>, policy: PolicyStep) {
        let obs_dim = rollout.obs_dim;
        let dones = dones(&step);
        for (e, done) in dones.iter().enumerate() {
            self.returns[e] += step.rewards[e];
            self.lengths[e] += 1;
            if *done {
                rollout.episode_returns.push(std::mem::take(&mut self.returns[e]));
                rollout.episode_lengths.push(std::mem::take(&mut self.lengths[e]));
            }
        }
        rollout.env_obs.extend(&self.obs);
        for (e, final_obs) in step.final_obs.iter().enumerate() {
            rollout.next_obs.extend(final_obs.as_deref().unwrap_or(&step.obs[e * obs_dim..(e + 1) * obs_dim]));
        }
        rollout.obs.extend(policy.obs);
        rollout.values.extend(policy.values);
        rollout.rewards.extend(policy.rewards);
        rollout.bootstrap.extend(policy.bootstrap);
        rollout.episode_starts.extend(&self.episode_starts);
        rollout.dones.extend(&dones);
        rollout.terminated.extend(&step.terminated);
        self.episode_starts = dones.iter().map(|d| if *d { 1.0 } else { 0.0 }).collect();
        self.obs = step.obs;
    }
}

/// The observations the policy acts on while collecting: the normaliser's statistics are
/// updated with the raw observations first (SB3's `VecNormalize` in training mode).
pub fn observe_for_training(norm: &mut Option<ObsNormalizer>, obs: &[f32]) -> Vec<f32> {
    let mut obs = obs.to_vec();
    if let Some(norm) = norm {
        norm.stats.update(&obs);
        norm.normalize(&mut obs);
    }
    obs
}

/// The step's rewards as the learner optimises them (scaled if a scaler is set).
pub fn training_rewards<I>(scaler: &mut Option<RewardScaler>, step: &VecStep<I>) -> Vec<f32> {
    let mut rewards: Vec<f32> = step.rewards.iter().map(|r| *r as f32).collect();
    if let Some(scaler) = scaler {
        scaler.scale(&mut rewards, &dones(step));
    }
    rewards
}

/// Sample an action for each environment from the policy outputs `out` (one row of
/// `head.outputs()` each), store them and their log-probabilities in `rollout`, and return
/// the actions clipped for the environments.
pub fn sample_actions(rollout: &mut Rollout, head: &ActionHead, out: &[f32], log_std: &[f32], rng: &mut impl Rng) -> Vec<f32> {
    let mut env_actions = Vec::with_capacity(rollout.n_envs * head.action_dim());
    for row in out.chunks_exact(head.outputs()) {
        let s = head.sample(row, log_std, false, rng);
        rollout.actions.extend(&s.action);
        rollout.log_probs.push(s.log_prob);
        env_actions.extend(s.env_action);
    }
    env_actions
}

/// Which environments ended their episode at this step (terminated or truncated).
pub fn dones<I>(step: &VecStep<I>) -> Vec<bool> {
    step.terminated.iter().zip(&step.truncated).map(|(a, b)| *a || *b).collect()
}

/// For a step where some episode was cut by a time limit (not a terminal state): the
/// observations with each cut episode's final observation in its row, and which rows
/// those are. Their value bootstraps the cut (SB3's treatment of truncation).
pub fn truncated_final_obs<I>(step: &VecStep<I>, obs_dim: usize) -> Option<(Vec<f32>, Vec<bool>)> {
    let cut: Vec<bool> = step.truncated.iter().zip(&step.terminated).map(|(tr, te)| *tr && !*te).collect();
    if !cut.contains(&true) {
        return None;
    }
    let mut obs = step.obs.clone();
    for (e, final_obs) in step.final_obs.iter().enumerate() {
        if let (true, Some(f)) = (cut[e], final_obs) {
            obs[e * obs_dim..(e + 1) * obs_dim].copy_from_slice(f);
        }
    }
    Some((obs, cut))
}

/// GAE over time-major arrays: δ_t = r_t + γ·V_{t+1}·(1 − done_t) − V_t and
/// A_t = δ_t + γλ·(1 − done_t)·A_{t+1}.
pub fn gae(rewards: &[f32], values: &[f32], dones: &[bool], last_values: &[f32], n_envs: usize, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    let mut adv = vec![0.0; n];
    let steps = n / n_envs;
    for e in 0..n_envs {
        let mut next_adv = 0.0;
        let mut next_value = last_values[e];
        for t in (0..steps).rev() {
            let i = t * n_envs + e;
            let live = if dones[i] { 0.0 } else { 1.0 };
            let delta = rewards[i] + gamma * next_value * live - values[i];
            next_adv = delta + gamma * lambda * live * next_adv;
            adv[i] = next_adv;
            next_value = values[i];
        }
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// Fraction of the return's variance the value function explains (1 is perfect, ≤ 0 is
/// no better than a constant), as SB3 logs it.
pub fn explained_variance(pred: &[f32], target: &[f32]) -> f64 {
    let var = |x: &dyn Fn(usize) -> f64| {
        let n = pred.len() as f64;
        let mean = (0..pred.len()).map(x).sum::<f64>() / n;
        (0..pred.len()).map(|i| (x(i) - mean).powi(2)).sum::<f64>() / n
    };
    let vt = var(&|i| target[i] as f64);
    if vt == 0.0 { f64::NAN } else { 1.0 - var(&|i| (target[i] - pred[i]) as f64) / vt }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_a_hand_computed_example() {
        // One environment, three steps, the episode ends after step 1 (index 1).
        // γ = 0.9, λ = 0.5, V = [1, 2, 3], last V = 4, r = [1, 1, 1].
        // t=2: δ = 1 + 0.9·4 − 3 = 1.6;            A2 = 1.6
        // t=1: done → δ = 1 − 2 = −1;               A1 = −1
        // t=0: δ = 1 + 0.9·2 − 1 = 1.8;             A0 = 1.8 + 0.45·(−1) = 1.35
        let (adv, ret) = gae(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0], &[false, true, false], &[4.0], 1, 0.9, 0.5);
        for (a, e) in adv.iter().zip([1.35, -1.0, 1.6]) {
            assert!((a - e).abs() < 1e-6, "{adv:?}");
        }
        assert!((ret[0] - 2.35).abs() < 1e-6 && (ret[2] - 4.6).abs() < 1e-6);
    }

    #[test]
    fn gae_keeps_environments_apart() {
        // Two interleaved environments equal to the single-environment case run twice.
        let (adv, _) = gae(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0], &[1.0, 1.0, 2.0, 2.0, 3.0, 3.0], &[false, false, true, true, false, false], &[4.0, 4.0], 2, 0.9, 0.5);
        assert!((adv[0] - 1.35).abs() < 1e-6 && (adv[1] - 1.35).abs() < 1e-6 && (adv[5] - 1.6).abs() < 1e-6);
    }

    #[test]
    fn explained_variance_bounds() {
        assert!((explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[2.0, 2.0, 2.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
    }
}
