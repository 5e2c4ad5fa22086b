//! On-policy rollout storage and Generalized Advantage Estimation (Schulman et al. 2016).
//!
//! Storage is time-major: entry `t * n_envs + e` is step `t` of environment `e`.

use glidepath_actor::env::{Env, VecEnv, VecStep};
use glidepath_proto::v1::TransitionBatch;
use glidepath_proto::wire::Rejection;
use rand::Rng;

use crate::error::{ConfigError, TrainError};
use crate::networks::ActionHead;
use crate::policy_network::{PolicyNetwork, StateParts};
use crate::nn::{matrix, values};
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
    /// Where the policy masks its actions: the environment's mask each action was drawn
    /// under, one row of the head's `n` flags per step (the update recomputes log π under
    /// it); empty otherwise.
    pub action_masks: Vec<bool>,
    pub log_probs: Vec<f32>,
    /// Per environment: collected by a policy older than the one the update starts from
    /// (an actor that ran ahead of the learner over a long link), so `log_probs` are not
    /// the update's own ([`crate::ppo`] decouples the two). Empty: none was.
    pub stale: Vec<bool>,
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

    /// The rollout as an on-policy batch for the transport, tagged with the version of
    /// the policy that acted. `normalized`: the policy normalised the observations, so the
    /// raw ones travel too (the learner's normaliser statistics grow from them).
    pub fn to_batch(&self, policy_version: u64, normalized: bool) -> TransitionBatch {
        TransitionBatch {
            policy_version,
            obs_dim: self.obs_dim as u32,
            act_dim: self.act_dim as u32,
            len: self.len() as u32,
            obs: self.obs.clone(),
            actions: self.actions.clone(),
            rewards: self.rewards.clone(),
            next_obs: self.next_obs.clone(),
            terminated: self.terminated.clone(),
            truncated: self.dones.iter().zip(&self.terminated).map(|(d, t)| *d && !*t).collect(),
            // A rollout is trained on whole, unfinished episodes included (they bootstrap
            // from `last_values`), so nothing in it is lost if the actor stops.
            open_episode_transitions: 0,
            n_envs: self.n_envs as u32,
            log_probs: self.log_probs.clone(),
            values: self.values.clone(),
            bootstrap: self.bootstrap.clone(),
            episode_starts: self.episode_starts.iter().map(|s| *s > 0.5).collect(),
            last_values: self.last_values.clone(),
            recurrent_state: Vec::new(),
            raw_obs: if normalized { self.env_obs.clone() } else { Vec::new() },
            action_masks: self.action_masks.clone(),
            discounts: Vec::new(),
        }
    }

    /// A rollout from a batch the replay service handed out. The frame's shapes were
    /// validated when it arrived; what this learner relies on beyond them — its spaces,
    /// whether its policy `head` masks actions, and its rollout length — is checked here.
    pub fn from_batch(b: TransitionBatch, obs_dim: usize, head: &ActionHead, n_steps: usize) -> Result<Self, Rejection> {
        let invalid = |field, problem: String| Err(Rejection::Invalid { field, problem });
        let (len, n_envs, act_dim) = (b.len as usize, b.n_envs as usize, head.action_dim());
        if b.obs_dim as usize != obs_dim || b.act_dim as usize != act_dim {
            return invalid("obs_dim/act_dim", format!("are {}×{}, this learner trains {obs_dim}×{act_dim}", b.obs_dim, b.act_dim));
        }
        if n_envs == 0 || len != n_envs * n_steps || b.log_probs.len() != len || b.last_values.len() != n_envs {
            return invalid("len", format!("is {len} over {n_envs} environments, this learner trains rollouts of {n_steps} steps per environment"));
        }
        let mask_width = head.mask_width();
        if b.action_masks.len() != len * mask_width {
            let expected = if mask_width == 0 { "none: this learner's policy does not mask actions".to_string() } else { format!("{} ({mask_width} per step)", len * mask_width) };
            return invalid("action_masks", format!("has {} flags, this learner expects {expected}", b.action_masks.len()));
        }
        let dones = b.terminated.iter().zip(&b.truncated).map(|(a, c)| *a || *c).collect();
        Ok(Self {
            n_envs,
            obs_dim,
            act_dim,
            env_obs: if b.raw_obs.is_empty() { b.obs.clone() } else { b.raw_obs },
            obs: b.obs,
            actions: b.actions,
            action_masks: b.action_masks,
            log_probs: b.log_probs,
            stale: Vec::new(),
            values: b.values,
            next_obs: b.next_obs,
            rewards: b.rewards,
            bootstrap: b.bootstrap,
            episode_starts: b.episode_starts.iter().map(|s| if *s { 1.0 } else { 0.0 }).collect(),
            dones,
            terminated: b.terminated,
            last_values: b.last_values,
            episode_returns: Vec::new(),
            episode_lengths: Vec::new(),
        })
    }

    /// Several rollouts of the same length as one, environments side by side (the
    /// environments of several actors feeding one update). `None` for no rollouts or
    /// rollouts of different lengths or action-mask widths.
    pub fn concat(parts: Vec<Rollout>) -> Option<Rollout> {
        let first = parts.first()?;
        let (steps, obs_dim, act_dim) = (first.n_steps(), first.obs_dim, first.act_dim);
        let mask_width = |p: &Rollout| p.action_masks.len() / p.len().max(1);
        if parts.iter().any(|p| p.n_steps() != steps || p.obs_dim != obs_dim || p.act_dim != act_dim || mask_width(p) != mask_width(first)) {
            return None;
        }
        let k = mask_width(first);
        let mut out = Rollout { n_envs: parts.iter().map(|p| p.n_envs).sum(), obs_dim, act_dim, ..Rollout::default() };
        // Time-major: step t of every part's environments, then step t + 1.
        for t in 0..steps {
            for p in &parts {
                let (a, b) = (t * p.n_envs, (t + 1) * p.n_envs);
                out.obs.extend(&p.obs[a * obs_dim..b * obs_dim]);
                out.env_obs.extend(&p.env_obs[a * obs_dim..b * obs_dim]);
                out.next_obs.extend(&p.next_obs[a * obs_dim..b * obs_dim]);
                out.actions.extend(&p.actions[a * act_dim..b * act_dim]);
                out.action_masks.extend(&p.action_masks[a * k..b * k]);
                out.log_probs.extend(&p.log_probs[a..b]);
                out.values.extend(&p.values[a..b]);
                out.rewards.extend(&p.rewards[a..b]);
                out.bootstrap.extend(&p.bootstrap[a..b]);
                out.episode_starts.extend(&p.episode_starts[a..b]);
                out.dones.extend(&p.dones[a..b]);
                out.terminated.extend(&p.terminated[a..b]);
            }
        }
        if parts.iter().any(|p| p.stale.contains(&true)) {
            out.stale = parts.iter().flat_map(|p| if p.stale.is_empty() { vec![false; p.n_envs] } else { p.stale.clone() }).collect();
        }
        for p in parts {
            out.last_values.extend(p.last_values);
            out.episode_returns.extend(p.episode_returns);
            out.episode_lengths.extend(p.episode_lengths);
        }
        Some(out)
    }

    /// The action masks of the steps `rows`, where `head` masks (what the update
    /// recomputes log π under); an error if the rollout does not carry them.
    pub fn masks_of(&self, rows: impl Iterator<Item = usize>, head: &ActionHead) -> Result<Option<Vec<bool>>, TrainError> {
        let w = head.mask_width();
        if w == 0 {
            return Ok(None);
        }
        if self.action_masks.len() != self.len() * w {
            // The policy masks its actions; the rollout must carry the masks they were drawn under.
            return Err(TrainError::Rollout { what: "action masks", found: self.action_masks.len(), expected: self.len() * w });
        }
        Ok(Some(rows.flat_map(|i| self.action_masks[i * w..(i + 1) * w].iter().copied()).collect()))
    }

    /// Advantages and returns (advantage + value) by GAE(λ).
    pub fn advantages(&self, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
        self.advantages_from(&self.values, gamma, lambda)
    }

    /// [`Self::advantages`] from other values of the rollout's steps (a newer critic's).
    pub fn advantages_from(&self, values: &[f32], gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
        let rewards: Vec<f32> = self.rewards.iter().zip(&self.bootstrap).map(|(r, b)| r + b).collect();
        gae(&rewards, values, &self.dones, &self.last_values, self.n_envs, gamma, lambda)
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

/// How a collector normalises the observations the policy acts on.
pub enum ObsNorm<'a> {
    Off,
    /// Statistics updated with every raw observation before it is normalised (in-process
    /// training: SB3's `VecNormalize` in training mode).
    Training(&'a mut ObsNormalizer),
    /// The fixed statistics of a published policy (actor processes: the learner grows the
    /// statistics from the raw observations it receives and publishes them with the policy).
    Frozen(&'a ObsNormalizer),
}

impl<'a> ObsNorm<'a> {
    /// Training-mode normalisation where the algorithm normalises at all.
    pub fn training(norm: &'a mut Option<ObsNormalizer>) -> Self {
        norm.as_mut().map_or(ObsNorm::Off, ObsNorm::Training)
    }

    pub fn frozen(norm: Option<&'a ObsNormalizer>) -> Self {
        norm.map_or(ObsNorm::Off, ObsNorm::Frozen)
    }

    pub fn is_off(&self) -> bool {
        matches!(self, ObsNorm::Off)
    }

    /// The observations the policy acts on while collecting.
    pub fn observe(&mut self, obs: &[f32]) -> Vec<f32> {
        let mut obs = obs.to_vec();
        if let ObsNorm::Training(norm) = self {
            norm.stats.update(&obs);
        }
        self.apply(&mut obs);
        obs
    }

    /// Normalise without touching the statistics (final observations, bootstraps).
    pub fn apply(&self, obs: &mut [f32]) {
        match self {
            ObsNorm::Off => {}
            ObsNorm::Training(norm) => norm.normalize(obs),
            ObsNorm::Frozen(norm) => norm.normalize(obs),
        }
    }
}

/// PPO's actor side: `n_steps` steps of every environment with the policy's network,
/// carrying episodes and the network's state across rollouts. The same loop runs in one
/// process ([`Ppo::collect`]) and in actor processes ([`OnPolicyActor`](crate::acting::OnPolicyActor)).
///
/// [`Ppo::collect`]: crate::ppo::Ppo::collect
pub struct RolloutCollector<N: PolicyNetwork> {
    pub n_steps: usize,
    pub gamma: f32,
    /// Reward scaling lives with the environments (SB3's `VecNormalize` wraps them).
    reward_scaler: Option<RewardScaler>,
    cursor: Option<(EpisodeCursor, N::State)>,
}

impl<N: PolicyNetwork> RolloutCollector<N> {
    pub fn new(n_steps: usize, gamma: f32, reward_scaler: Option<RewardScaler>) -> Self {
        Self { n_steps, gamma, reward_scaler, cursor: None }
    }

    /// Collect one rollout from `env` (reset with `seed` on the first call) acting with
    /// `model` and its action `head`. `on_step` sees every vectorised step before it is
    /// recorded (actors read episode outcomes from the infos).
    #[allow(clippy::too_many_arguments)]
    pub fn collect<E: Env>(
        &mut self,
        env: &mut VecEnv<E>,
        seed: u64,
        model: &N,
        head: &ActionHead,
        mut norm: ObsNorm,
        rng: &mut impl Rng,
        mut on_step: impl FnMut(&VecStep<E::Info>),
    ) -> Result<PolicyRollout, TrainError> {
        let (n, obs_dim) = (env.num_envs(), env.obs_dim());
        let device = model.device();
        let log_std: Vec<f32> = model.log_std().map(values).unwrap_or_default();
        let (mut cursor, mut state) = match self.cursor.take() {
            Some(c) => c,
            None => (EpisodeCursor::new(env.reset(Some(seed))?, n), model.initial_state(n)),
        };
        let mut r = Rollout { n_envs: n, obs_dim, act_dim: head.action_dim(), ..Rollout::default() };
        let mut states: StateParts = vec![Vec::new(); N::STATE_PARTS];
        for _ in 0..self.n_steps {
            let obs = norm.observe(&cursor.obs);
            for (dst, src) in states.iter_mut().zip(N::state_parts(&state)) {
                dst.extend(src);
            }
            let (out, value, next_state) = model.step(matrix(&obs, n, obs_dim, &device), state, &cursor.episode_starts);
            let (out, value) = (values(out), values(value));
            let masks = action_masks(env, head)?;
            let step = env.step(&sample_actions(&mut r, head, &out, &log_std, masks.as_deref(), rng))?;
            on_step(&step);
            let rewards = training_rewards(&mut self.reward_scaler, &step);
            // Time-limit cuts bootstrap from V(final observation), under the state the
            // episode reached.
            let mut bootstrap = vec![0.0; n];
            if let Some((mut last, cut)) = truncated_final_obs(&step, obs_dim) {
                norm.apply(&mut last);
                let v = values(model.step(matrix(&last, n, obs_dim, &device), next_state.clone(), &vec![0.0; n]).1);
                for e in (0..n).filter(|e| cut[*e]) {
                    bootstrap[e] = self.gamma * v[e];
                }
            }
            cursor.advance(&mut r, step, PolicyStep { obs, values: value, rewards, bootstrap });
            state = next_state;
        }
        let mut last = cursor.obs.clone();
        norm.apply(&mut last);
        r.last_values = values(model.step(matrix(&last, n, obs_dim, &device), state.clone(), &cursor.episode_starts).1);
        self.cursor = Some((cursor, state));
        Ok(PolicyRollout { rollout: r, states })
    }
}

/// A rollout and the network state each step was taken from: per state part, one row
/// per entry, time-major like the rollout (nothing for a network without memory).
pub struct PolicyRollout {
    pub rollout: Rollout,
    pub states: StateParts,
}

impl PolicyRollout {
    /// The states the rollout started from: each part's `n_envs` rows in turn (what an
    /// actor sends with its rollout; empty without memory).
    pub fn initial_states(&self) -> Vec<f32> {
        let rows = |part: &Vec<f32>| self.rollout.n_envs * part.len() / self.rollout.len().max(1);
        self.states.iter().flat_map(|k| k[..rows(k)].iter().copied()).collect()
    }

    /// Rebuild the per-step states of `rollout` from the states it started from, by
    /// stepping `model` over its observations — exactly the states the actor had when the
    /// model is the one that collected it (synchronous PPO), since the network is
    /// deterministic given observations and episode starts.
    pub fn replay<N: PolicyNetwork>(rollout: Rollout, initial_states: &[f32], model: &N, state_width: usize) -> Result<Self, TrainError> {
        let (n, obs_dim) = (rollout.n_envs, rollout.obs_dim);
        let expected = N::STATE_PARTS * n * state_width;
        if initial_states.len() != expected {
            return Err(TrainError::Rollout { what: "initial network state", found: initial_states.len(), expected });
        }
        if N::STATE_PARTS == 0 {
            return Ok(Self { rollout, states: Vec::new() });
        }
        let parts: StateParts = initial_states.chunks(n * state_width).map(<[f32]>::to_vec).collect();
        let mut state = model.state_from_parts(&parts, n);
        let device = model.device();
        let mut states: StateParts = vec![Vec::new(); N::STATE_PARTS];
        for t in 0..rollout.n_steps() {
            for (dst, src) in states.iter_mut().zip(N::state_parts(&state)) {
                dst.extend(src);
            }
            let obs = &rollout.obs[t * n * obs_dim..(t + 1) * n * obs_dim];
            state = model.step(matrix(obs, n, obs_dim, &device), state, &rollout.episode_starts[t * n..(t + 1) * n]).2;
        }
        Ok(Self { rollout, states })
    }
}

/// The step's rewards as the learner optimises them (scaled if a scaler is set).
pub fn training_rewards<I>(scaler: &mut Option<RewardScaler>, step: &VecStep<I>) -> Vec<f32> {
    let mut rewards: Vec<f32> = step.rewards.iter().map(|r| *r as f32).collect();
    if let Some(scaler) = scaler {
        scaler.scale(&mut rewards, &dones(step));
    }
    rewards
}

/// The environments' action masks for their current observations where `head` masks
/// (`None` where it does not); an environment that gives none, or a row that allows
/// nothing, is refused.
pub fn action_masks<E: Env>(env: &VecEnv<E>, head: &ActionHead) -> Result<Option<Vec<bool>>, TrainError> {
    if !head.masked() {
        return Ok(None);
    }
    let bad = |reason: String| TrainError::Config(ConfigError::new("mask_actions", reason));
    let masks = env.action_masks().ok_or_else(|| bad("the policy masks its actions, but the environment gives no action masks".into()))?;
    let n = head.outputs();
    if masks.len() != env.num_envs() * n {
        return Err(bad(format!("the environments gave {} mask flags, not {n} for each of {}", masks.len(), env.num_envs())));
    }
    if let Some(e) = masks.chunks_exact(n).position(|row| !row.contains(&true)) {
        return Err(bad(format!("environment {e}'s action mask allows no action")));
    }
    Ok(Some(masks))
}

/// Sample an action for each environment from the policy outputs `out` (one row of
/// `head.outputs()` each) under its row of `masks` (if any), store them, their
/// log-probabilities and masks in `rollout`, and return the actions clipped for the
/// environments.
pub fn sample_actions(rollout: &mut Rollout, head: &ActionHead, out: &[f32], log_std: &[f32], masks: Option<&[bool]>, rng: &mut impl Rng) -> Vec<f32> {
    let k = head.outputs();
    let mut env_actions = Vec::with_capacity(rollout.n_envs * head.action_dim());
    for (e, row) in out.chunks_exact(k).enumerate() {
        let allowed = masks.map(|m| &m[e * k..(e + 1) * k]);
        let s = head.sample(row, log_std, allowed, false, rng);
        rollout.actions.extend(&s.action);
        rollout.log_probs.push(s.log_prob);
        rollout.action_masks.extend(allowed.unwrap_or_default());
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

/// An environment that masks its actions, for the masking tests of the on-policy
/// algorithms: Discrete(4), episodes of 8 steps; even steps allow {0, 1}, odd steps
/// {2, 3}; the observation is the step's parity, the reward 1 for the higher allowed
/// action.
#[cfg(test)]
pub(crate) mod masked_env {
    use glidepath_actor::env::{Env, EnvError, Space, Step};

    pub struct AlternatingMask {
        t: usize,
        obs_space: Space,
        act_space: Space,
    }

    impl AlternatingMask {
        pub fn new() -> Self {
            Self { t: 0, obs_space: Space::uniform_box(1, 0.0, 1.0), act_space: Space::Discrete { n: 4 } }
        }

        pub fn allowed(t: usize) -> [bool; 4] {
            if t % 2 == 0 { [true, true, false, false] } else { [false, false, true, true] }
        }
    }

    impl Env for AlternatingMask {
        type Options = ();
        type Info = ();
        fn observation_space(&self) -> &Space {
            &self.obs_space
        }
        fn action_space(&self) -> &Space {
            &self.act_space
        }
        fn reset(&mut self, _: Option<u64>, _: Option<&()>) -> Result<Vec<f32>, EnvError> {
            self.t = 0;
            Ok(vec![0.0])
        }
        fn step(&mut self, action: &[f32]) -> Result<Step<()>, EnvError> {
            let a = action[0] as usize;
            if !Self::allowed(self.t)[a] {
                return Err(EnvError::InvalidAction { action: action.to_vec(), space: "Discrete(4)".into(), reason: format!("masked at step {}", self.t) });
            }
            let reward = if a % 2 == 1 { 1.0 } else { 0.0 };
            self.t += 1;
            Ok(Step { obs: vec![(self.t % 2) as f32], reward, terminated: false, truncated: self.t == 8, info: () })
        }
        fn action_mask(&self) -> Option<Vec<bool>> {
            Some(Self::allowed(self.t).to_vec())
        }
    }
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

    fn rollout(n_envs: usize, steps: usize, tag: f32) -> Rollout {
        let len = n_envs * steps;
        Rollout {
            n_envs,
            obs_dim: 2,
            act_dim: 1,
            obs: (0..len * 2).map(|i| tag + i as f32).collect(),
            env_obs: (0..len * 2).map(|i| tag - i as f32).collect(),
            next_obs: (0..len * 2).map(|i| tag + 0.5 * i as f32).collect(),
            actions: (0..len).map(|i| (i % 2) as f32).collect(),
            log_probs: vec![-0.69; len],
            values: (0..len).map(|i| tag + i as f32).collect(),
            rewards: vec![1.0; len],
            bootstrap: vec![0.0; len],
            episode_starts: (0..len).map(|i| if i < n_envs { 1.0 } else { 0.0 }).collect(),
            dones: (0..len).map(|i| i == len - 1).collect(),
            terminated: vec![false; len],
            last_values: vec![tag; n_envs],
            ..Rollout::default()
        }
    }

    #[test]
    fn a_rollout_survives_the_wire() {
        let r = rollout(2, 3, 100.0);
        let head = ActionHead::Categorical { n: 2, masked: false };
        let back = Rollout::from_batch(r.to_batch(7, true), 2, &head, 3).expect("valid");
        assert_eq!(back, r);
        // Unnormalised policies send no raw copy: the observations are the raw ones.
        let plain = Rollout::from_batch(r.to_batch(7, false), 2, &head, 3).expect("valid");
        assert_eq!(plain.env_obs, r.obs);
        assert!(r.to_batch(7, true).truncated[5], "a cut (done, not terminated) travels as truncated");
        let wrong = Rollout::from_batch(r.to_batch(7, false), 2, &head, 4).expect_err("other length");
        assert_eq!(wrong.reason(), "invalid");
        // A masking policy's rollouts carry one mask row per step, and only its do.
        let masked_head = ActionHead::Categorical { n: 2, masked: true };
        let masked = Rollout { action_masks: [true, false].repeat(6), ..r.clone() };
        assert_eq!(Rollout::from_batch(masked.to_batch(7, false), 2, &masked_head, 3).expect("valid").action_masks, masked.action_masks);
        for (rollout, head) in [(&r, &masked_head), (&masked, &head)] {
            let e = Rollout::from_batch(rollout.to_batch(7, false), 2, head, 3).expect_err("masks must match the head");
            assert!(matches!(e, Rejection::Invalid { field: "action_masks", .. }), "{e:?}");
        }
    }

    #[test]
    fn concatenated_rollouts_keep_each_environment_s_steps_together() {
        let (a, b) = (rollout(2, 3, 0.0), rollout(1, 3, 1000.0));
        let c = Rollout::concat(vec![a.clone(), b.clone()]).expect("same length");
        assert_eq!((c.n_envs, c.len()), (3, 9));
        // Environment 2 of the whole is environment 0 of `b`: its steps sit at 2, 5, 8.
        for t in 0..3 {
            assert_eq!(c.values[t * 3 + 2], b.values[t]);
            assert_eq!(c.values[t * 3 + 1], a.values[t * 2 + 1]);
        }
        assert_eq!(c.last_values, vec![0.0, 0.0, 1000.0]);
        // GAE over the whole equals GAE over each part.
        let (adv, _) = c.advantages(0.9, 0.8);
        let (adv_b, _) = b.advantages(0.9, 0.8);
        for t in 0..3 {
            assert!((adv[t * 3 + 2] - adv_b[t]).abs() < 1e-6);
        }
        // Which environments an older policy collected stays with them; none, none.
        assert!(c.stale.is_empty());
        let stale_b = Rollout { stale: vec![true], ..b };
        assert_eq!(Rollout::concat(vec![a.clone(), stale_b]).expect("same length").stale, vec![false, false, true]);
        assert!(Rollout::concat(vec![a, rollout(1, 4, 0.0)]).is_none());
    }

    #[test]
    fn explained_variance_bounds() {
        assert!((explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[2.0, 2.0, 2.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
    }
}
