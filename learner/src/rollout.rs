//! On-policy rollout storage and Generalized Advantage Estimation (Schulman et al. 2016).
//!
//! Storage is time-major: entry `t * n_envs + e` is step `t` of environment `e`.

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

    /// Advantages and returns (advantage + value) by GAE(λ).
    pub fn advantages(&self, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
        let rewards: Vec<f32> = self.rewards.iter().zip(&self.bootstrap).map(|(r, b)| r + b).collect();
        gae(&rewards, &self.values, &self.dones, &self.last_values, self.n_envs, gamma, lambda)
    }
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
