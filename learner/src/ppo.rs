//! Proximal Policy Optimization (Schulman et al. 2017, arXiv:1707.06347) with the
//! details of Stable-Baselines3's implementation, whose published results are the check:
//! clipped surrogate, GAE(λ), optional value clipping, entropy bonus, per-minibatch
//! advantage normalisation, minibatch epochs, target-KL early stop, global-norm gradient
//! clipping, linear schedules; categorical and Gaussian actions. A rollout an older
//! policy collected (an actor ahead of the learner over a long link) takes decoupled PPO's
//! objective (Hilton et al. 2021): clipped on the policy the update starts from, weighted
//! by its ratio to the behaviour policy, its advantages from the learner's critic rather
//! than the actor's; a fresh one takes SB3's to the bit.
//!
//! The actor side ([`Ppo::collect`], one rollout) and the learner side ([`Ppo::update`])
//! are separate steps so that the service can run them in different processes;
//! [`Ppo::learn`] runs them as the service does, through the serial runner.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use glidepath_actor::env::{Env, Space, Tunable, VecEnv};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{CheckpointError, Policy};
use crate::cloning::KeptCloning;
use crate::error::{ConfigError, TrainError, check};
use crate::networks::{ActionHead, ActorCritic, ActorCriticConfig};
use crate::nn::{Activation, Categorical, DiagGaussian, ImageInput, Tensor, clip_grad_norm, matrix, scalar, train_device, values, vector};
use crate::normalize::{ObsNormalizer, RewardScaler};
use crate::policy_network::{PolicyNetwork, Sequence, StateParts, minibatches};
use crate::rollout::{ObsNorm, PolicyRollout, RolloutCollector, explained_variance};
use crate::schedule::{Schedule, StepSchedule, value_at_step};
use crate::trainer::{OnPolicyNetwork, learn_serially};
use crate::trpo::{PolicyBatch, TrustRegion, policy_step};

/// Hyper-parameters; `Default` is SB3's `PPO` defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    pub n_envs: usize,
    /// Steps per environment per rollout.
    pub n_steps: usize,
    /// Minibatch size.
    pub batch_size: usize,
    pub n_epochs: usize,
    pub gamma: f32,
    /// γ at environment steps ([`StepSchedule`]), from `gamma` at step 0: a task whose
    /// early phases need a short horizon to learn at all and whose later ones must not
    /// trade success for speed (the ship-deck job). Empty: `gamma` throughout.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub gamma_schedule: StepSchedule,
    pub gae_lambda: f32,
    pub clip_range: f32,
    pub clip_range_schedule: Schedule,
    /// Clip the value update around the old value by this much (SB3's `clip_range_vf`).
    pub clip_range_vf: Option<f32>,
    pub ent_coef: f32,
    /// The entropy bonus at environment steps ([`StepSchedule`]), from `ent_coef` at step
    /// 0 (RLlib's `entropy_coeff_schedule`): exploration while a policy learns, less noise
    /// once it has. Empty: `ent_coef` throughout.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ent_coef_schedule: StepSchedule,
    pub vf_coef: f32,
    pub max_grad_norm: f32,
    /// Stop the epoch loop when the approximate KL exceeds 1.5 × this (SB3's rule).
    pub target_kl: Option<f32>,
    pub learning_rate: f64,
    pub lr_schedule: Schedule,
    pub normalize_advantage: bool,
    pub normalize_obs: bool,
    pub normalize_reward: bool,
    pub pi: Vec<usize>,
    pub vf: Vec<usize>,
    pub activation: Activation,
    pub ortho_init: bool,
    pub log_std_init: f32,
    /// SB3 sets Adam's ε to 1e-5 for PPO.
    pub adam_eps: f32,
    /// Act and update over the actions the environment allows at each step only
    /// (sb3-contrib's MaskablePPO): discrete actions, from an environment that gives
    /// action masks ([`Env::action_mask`](glidepath_actor::env::Env::action_mask)).
    pub mask_actions: bool,
    /// Move the policy by TRPO's trust-region step instead of the clipped surrogate
    /// ([`crate::trpo`]); the value function then takes `n_epochs` passes of its own, and
    /// `clip_range`, `ent_coef`, `vf_coef` and `target_kl` are not used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trust_region: Option<TrustRegion>,
    /// Observations that begin with a picture, read by this CNN (paper 002's
    /// MultiInputPolicy); e.g. `image = { channels = 1, height = 64, width = 64, features
    /// = 128, conv = [{ filters = 8, kernel = 8, stride = 4 }, …] }`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageInput>,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            n_envs: 1,
            n_steps: 2048,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gamma_schedule: StepSchedule::new(),
            gae_lambda: 0.95,
            clip_range: 0.2,
            clip_range_schedule: Schedule::Constant,
            clip_range_vf: None,
            ent_coef: 0.0,
            ent_coef_schedule: StepSchedule::new(),
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            learning_rate: 3e-4,
            lr_schedule: Schedule::Constant,
            normalize_advantage: true,
            normalize_obs: false,
            normalize_reward: false,
            pi: vec![64, 64],
            vf: vec![64, 64],
            activation: Activation::Tanh,
            ortho_init: true,
            log_std_init: 0.0,
            adam_eps: 1e-5,
            mask_actions: false,
            trust_region: None,
            image: None,
        }
    }
}

impl PpoConfig {
    /// γ at environment step `step` (`gamma`, or `gamma_schedule`'s value there).
    pub fn gamma_at(&self, step: u64) -> f32 {
        value_at_step(&self.gamma_schedule, f64::from(self.gamma), step) as f32
    }

    /// The entropy coefficient at environment step `step` (`ent_coef`, or
    /// `ent_coef_schedule`'s value there).
    pub fn ent_coef_at(&self, step: u64) -> f32 {
        value_at_step(&self.ent_coef_schedule, f64::from(self.ent_coef), step) as f32
    }

    /// rl-baselines3-zoo's tuned `CartPole-v1` hyper-parameters (hyperparams/ppo.yml),
    /// which reach 500 in 100 k steps.
    pub fn cartpole() -> Self {
        Self {
            n_envs: 8,
            n_steps: 32,
            batch_size: 256,
            gae_lambda: 0.8,
            gamma: 0.98,
            n_epochs: 20,
            ent_coef: 0.0,
            learning_rate: 1e-3,
            lr_schedule: Schedule::Linear,
            clip_range: 0.2,
            clip_range_schedule: Schedule::Linear,
            ..Self::default()
        }
    }

    /// TRPO with rl-baselines3-zoo's tuned `CartPole-v1` hyper-parameters
    /// (hyperparams/trpo.yml: 2 environments × 512 steps, minibatch 512, γ 0.99, λ 0.98,
    /// value learning rate 1e-3 for 20 passes, damping 1e-3; sb3-contrib's defaults
    /// otherwise), which reach 500 ± 0 in 100 k steps (rl-zoo3's benchmark).
    pub fn trpo_cartpole() -> Self {
        Self {
            n_envs: 2,
            n_steps: 512,
            batch_size: 512,
            gamma: 0.99,
            gae_lambda: 0.98,
            learning_rate: 1e-3,
            n_epochs: 20,
            trust_region: Some(TrustRegion { cg_damping: 1e-3, ..TrustRegion::default() }),
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        check::at_least_one("n_envs", self.n_envs)?;
        check::at_least_one("n_steps", self.n_steps)?;
        check::at_least_one("batch_size", self.batch_size)?;
        check::at_least_one("n_epochs", self.n_epochs)?;
        if self.batch_size > self.n_envs * self.n_steps {
            return Err(ConfigError::new(
                "batch_size",
                format!("{} is larger than the rollout (n_envs × n_steps = {})", self.batch_size, self.n_envs * self.n_steps),
            ));
        }
        check::discount("gamma", self.gamma as f64)?;
        check::step_schedule("gamma_schedule", &self.gamma_schedule, check::discount)?;
        if !self.gamma_schedule.is_empty() && self.normalize_reward {
            return Err(ConfigError::new("gamma_schedule", "does not combine with normalize_reward (its running return is over one γ)"));
        }
        check::unit("gae_lambda", self.gae_lambda as f64)?;
        check::positive("clip_range", self.clip_range as f64)?;
        if let Some(v) = self.clip_range_vf {
            check::positive("clip_range_vf", v as f64)?;
        }
        check::non_negative("ent_coef", self.ent_coef as f64)?;
        check::step_schedule("ent_coef_schedule", &self.ent_coef_schedule, check::non_negative)?;
        check::non_negative("vf_coef", self.vf_coef as f64)?;
        check::positive("max_grad_norm", self.max_grad_norm as f64)?;
        if let Some(v) = self.target_kl {
            check::positive("target_kl", v as f64)?;
        }
        check::positive("learning_rate", self.learning_rate)?;
        for (key, schedule) in [("lr_schedule", self.lr_schedule), ("clip_range_schedule", self.clip_range_schedule)] {
            if let Schedule::LinearTo(last) = schedule {
                check::non_negative(key, last)?;
            }
        }
        check::widths("pi", &self.pi)?;
        check::widths("vf", &self.vf)?;
        check::positive("adam_eps", self.adam_eps as f64)?;
        if !self.log_std_init.is_finite() {
            return Err(ConfigError::new("log_std_init", "must be finite"));
        }
        if let Some(tr) = &self.trust_region {
            tr.validate()?;
            if self.mask_actions {
                return Err(ConfigError::new("trust_region", "does not take masked actions (mask_actions = true)"));
            }
        }
        Ok(())
    }
}

/// PPO's clipped surrogate loss per sample, −min(ρ·A, clip(ρ, 1 − ε, 1 + ε)·A) with
/// ρ = exp(log π − log π_old): the pessimistic bound, so moving the ratio beyond the clip
/// range in the direction the advantage favours earns nothing (zero gradient).
pub fn clipped_surrogate(log_prob: Tensor<1>, old_log_prob: Tensor<1>, advantages: Tensor<1>, clip: f32) -> Tensor<1> {
    let ratio = (log_prob - old_log_prob).exp();
    let unclipped = advantages.clone().mul(ratio.clone()).neg();
    let clipped = advantages.mul(ratio.clamp(1.0 - clip, 1.0 + clip)).neg();
    unclipped.max_pair(clipped)
}

/// The largest weight a stale sample takes: the authors' default for clipping extreme
/// importance ratios (`imp_samp_max = 100` in openai/ppo-ewma, Hilton et al. 2021's code).
pub const MAX_STALE_WEIGHT: f32 = 100.0;

/// Decoupled PPO's loss per sample (Hilton, Cobbe & Schulman 2021, arXiv:2110.00641
/// §3): [`clipped_surrogate`] about the proximal policy (the one the update starts from),
/// weighted by w = π_prox / π_behaviour for a rollout an older policy collected. Clipped
/// on the behaviour policy instead, a rollout one version old starts every update up to
/// a clip range away already, so each version may move twice as far. w is capped at
/// [`MAX_STALE_WEIGHT`] only against overflow: truncated at 1 (V-trace's ρ̄) the ship-deck
/// job behind 60 ms landed 2 % at best in 2.3 M steps, where uncapped it had reached the
/// moving deck by 1 M (BENCHMARKS.md). Where proximal and
/// behaviour are one, w is exactly 1 and this is [`clipped_surrogate`] to the bit.
pub fn decoupled_surrogate(log_prob: Tensor<1>, proximal_log_prob: Tensor<1>, behaviour_log_prob: Tensor<1>, advantages: Tensor<1>, clip: f32) -> Tensor<1> {
    let weight = (proximal_log_prob.clone() - behaviour_log_prob).exp().clamp_max(MAX_STALE_WEIGHT);
    clipped_surrogate(log_prob, proximal_log_prob, advantages, clip).mul(weight)
}

/// One minibatch of PPO: the new policy's log-probabilities, entropies and values
/// (`[rows]`, differentiable) and the rollout's targets. `mask` weights rows (0 for the
/// padding of minibatches of sequences). `behaviour_cloning` is a weighted cloning loss on expert steps, added to PPO's.
/// `old_log_prob` is the behaviour policy's, `proximal_log_prob` the policy's the update
/// started from: the same numbers unless the rollout is stale.
struct Minibatch {
    pub log_prob: Tensor<1>,
    pub entropy: Tensor<1>,
    pub value: Tensor<1>,
    pub old_log_prob: Vec<f32>,
    pub proximal_log_prob: Vec<f32>,
    pub old_value: Vec<f32>,
    pub returns: Vec<f32>,
    pub advantages: Vec<f32>,
    pub mask: Vec<f32>,
    pub behaviour_cloning: Option<Tensor<1>>,
}

/// Rows of whole sequences (time-major, padded) and their targets, as one forward pass
/// of the network takes them.
struct SequenceBatch<S> {
    obs: Vec<f32>,
    rows: usize,
    max_len: usize,
    state: S,
    starts: Vec<f32>,
    mask: Vec<f32>,
    actions: Vec<f32>,
    action_masks: Option<Vec<bool>>,
    old_log_prob: Vec<f32>,
    proximal_log_prob: Vec<f32>,
    old_value: Vec<f32>,
    returns: Vec<f32>,
    advantages: Vec<f32>,
}

/// The network an update starts from, on every step of its rollout.
struct UpdateStart {
    log_probs: Vec<f32>,
    values: Vec<f32>,
}

/// What the losses take per step of a rollout, indexed as the rollout's steps.
struct StepTargets<'a> {
    proximal_log_probs: &'a [f32],
    /// V(s) the advantages were taken from (and the value clip's anchor).
    values: &'a [f32],
    advantages: &'a [f32],
    returns: &'a [f32],
}

#[derive(PartialEq)]
enum KlStop {
    Continue,
    Stop,
}

/// Sums of the per-minibatch statistics of one update.
#[derive(Default)]
struct Accumulator {
    policy: f32,
    value: f32,
    entropy: f32,
    kl: f32,
    clip_fraction: f32,
    behaviour_cloning: f32,
    grad_norm: f32,
    count: usize,
}

impl Accumulator {
    pub fn write(&self, stats: &mut PpoStats) {
        let k = self.count.max(1) as f32;
        stats.policy_loss = self.policy / k;
        stats.value_loss = self.value / k;
        stats.entropy = self.entropy / k;
        stats.approx_kl = self.kl / k;
        stats.clip_fraction = self.clip_fraction / k;
        stats.behaviour_cloning_loss = self.behaviour_cloning / k;
        stats.grad_norm = self.grad_norm;
    }
}

/// One update's values of the scheduled coefficients.
#[derive(Clone, Copy)]
struct Scheduled {
    clip: f32,
    lr: f64,
    ent_coef: f32,
}

/// The PPO objective on one minibatch and one optimiser step: advantage normalisation,
/// clipped surrogate, optional value clipping, entropy bonus, target-KL check (before the
/// step, as SB3), NaN refusal, global-norm clipping.
fn optimize_minibatch<M: Module>(
    model: &mut M,
    optimizer: &mut ModuleOptimizer,
    mut mb: Minibatch,
    c: &PpoConfig,
    Scheduled { clip, lr, ent_coef }: Scheduled,
    acc: &mut Accumulator,
    update: u64,
) -> Result<KlStop, TrainError> {
    let device = mb.log_prob.device();
    let mask = std::mem::take(&mut mb.mask);
    let total: f32 = mask.iter().sum();
    // Normalising a single sample would zero it; SB3 skips that case too.
    if c.normalize_advantage && total > 1.0 {
        let mean = mb.advantages.iter().zip(&mask).map(|(a, m)| a * m).sum::<f32>() / total;
        let var = mb.advantages.iter().zip(&mask).map(|(a, m)| m * (a - mean).powi(2)).sum::<f32>() / (total - 1.0);
        mb.advantages.iter_mut().for_each(|a| *a = (*a - mean) / (var.sqrt() + 1e-8));
    }
    let m = vector(&mask, &device);
    let masked_mean = |x: Tensor<1>| x.mul(m.clone()).sum().div_scalar(total.max(1.0));
    let proximal = vector(&mb.proximal_log_prob, &device);
    let log_ratio = mb.log_prob.clone() - proximal.clone();
    let policy_loss = masked_mean(decoupled_surrogate(mb.log_prob, proximal, vector(&mb.old_log_prob, &device), vector(&mb.advantages, &device), clip));
    let value_pred = match c.clip_range_vf {
        Some(cv) => {
            let old = vector(&mb.old_value, &device);
            old.clone() + (mb.value - old).clamp(-cv, cv)
        }
        None => mb.value,
    };
    let value_loss = masked_mean((vector(&mb.returns, &device) - value_pred).square());
    let entropy = masked_mean(mb.entropy);
    let mut loss = policy_loss.clone() + value_loss.clone().mul_scalar(c.vf_coef) - entropy.clone().mul_scalar(ent_coef);
    if let Some(bc) = mb.behaviour_cloning.clone() {
        loss = loss + bc;
    }

    // Approximate KL (Schulman's k3 estimator) from the proximal policy and clip fraction, before the step.
    let log_ratio = log_ratio.detach();
    let ratio = log_ratio.clone().exp();
    let approx_kl = scalar(masked_mean(ratio.clone() - 1.0 - log_ratio));
    let clip_fraction = scalar(masked_mean(ratio.sub_scalar(1.0).abs().greater_elem(clip).float()));
    if let Some(target) = c.target_kl
        && approx_kl > 1.5 * target
    {
        return Ok(KlStop::Stop);
    }
    let loss_value = scalar(loss.clone().detach());
    if !loss_value.is_finite() {
        return Err(TrainError::NonFinite { what: "PPO loss", value: loss_value, update });
    }
    let grads = GradientsParams::from_grads(loss.backward(), &*model);
    let (grads, norm) = clip_grad_norm(&*model, grads, c.max_grad_norm);
    if !norm.is_finite() {
        return Err(TrainError::NonFinite { what: "PPO gradient norm", value: norm, update });
    }
    *model = optimizer.step(lr, model.clone(), grads);
    acc.policy += scalar(policy_loss.detach());
    acc.value += scalar(value_loss.detach());
    acc.entropy += scalar(entropy.detach());
    acc.kl += approx_kl;
    acc.clip_fraction += clip_fraction;
    acc.behaviour_cloning += mb.behaviour_cloning.map_or(0.0, |bc| scalar(bc.detach()));
    acc.grad_norm = norm;
    acc.count += 1;
    Ok(KlStop::Continue)
}

/// What one update did, for logging.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PpoStats {
    pub update: u64,
    pub timesteps: u64,
    pub policy_loss: f32,
    pub value_loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clip_fraction: f32,
    /// The weighted cloning loss kept beside PPO's (0 without one).
    pub behaviour_cloning_loss: f32,
    pub grad_norm: f32,
    pub explained_variance: f64,
    pub learning_rate: f64,
    /// The discount the update's advantages took (`gamma_schedule`'s value).
    pub gamma: f32,
    /// The entropy coefficient of the update's loss (`ent_coef_schedule`'s value).
    pub ent_coef: f32,
    /// Epochs run before the target-KL stop (or all of them).
    pub epochs: usize,
    /// TRPO: the line-search step whose policy was kept (0 the full step), −1 none.
    pub trust_region_step: f32,
    /// Mean undiscounted return of the episodes that ended in the rollout, if any.
    pub episode_return: Option<f64>,
}

/// PPO over an actor-critic `N`: the feed-forward [`ActorCritic`] (this type's default)
/// or the LSTM [`RecurrentActorCritic`](crate::networks::RecurrentActorCritic)
/// ([`RecurrentPpo`](crate::recurrent_ppo::RecurrentPpo)). One collector, one update and
/// one behaviour cloning ([`crate::cloning`]) serve both.
pub struct Ppo<N: PolicyNetwork = ActorCritic> {
    pub config: PpoConfig,
    /// Longest sequence gradients flow through a network with memory (0: whole
    /// in-rollout episode segments); a network without memory trains step by step.
    pub bptt_len: usize,
    observation_space: Space,
    action_space: Space,
    pub net: N::Spec,
    pub model: N,
    optimizer: ModuleOptimizer,
    pub obs_norm: Option<ObsNormalizer>,
    collector: RolloutCollector<N>,
    pub(crate) kept_cloning: Option<KeptCloning>,
    pub(crate) rng: ChaCha8Rng,
    pub timesteps: u64,
    pub updates: u64,
    /// Total steps training is scheduled for (drives the linear schedules).
    pub total_timesteps: u64,
}

impl<N: OnPolicyNetwork> Ppo<N> {
    /// Collect and update in this process until `total_timesteps` environment steps (a
    /// restored policy's included): the service's actor, replay service and trainer in
    /// lockstep ([`learn_serially`]), so in-process and distributed PPO are one loop.
    /// `env` must have `n_envs` environments; it is reset with `seed`. `on_update` sees
    /// the learner after each update.
    pub fn learn<E: Tunable>(self, env: VecEnv<E>, total_timesteps: u64, seed: u64, mut on_update: impl FnMut(&Self, &PpoStats)) -> Result<Self, TrainError> {
        const KEPT: &str = "the trainer keeps the network it was given";
        let trainer = learn_serially(N::wrap(self), None, env, total_timesteps, seed, |t, stats, _| on_update(N::get(&t.algorithm).expect(KEPT), stats))?;
        Ok(N::take(trainer.algorithm).expect(KEPT))
    }
}

/// The length of a Box observation space; `algorithm` names who refuses another.
pub(crate) fn box_obs_dim(obs_space: &Space, algorithm: &'static str) -> Result<usize, TrainError> {
    match obs_space {
        Space::Box { low, .. } => Ok(low.len()),
        other => Err(TrainError::UnsupportedSpace { which: "observation", space: other.to_string(), algorithm }),
    }
}

/// A configuration PPO is built from: the hyper-parameters and the network they shape
/// ([`PpoConfig`] for the feed-forward actor-critic,
/// [`RecurrentPpoConfig`](crate::recurrent_ppo::RecurrentPpoConfig) for the LSTM one).
pub trait PpoSetup {
    type Network: PolicyNetwork;
    /// Validate, and split into PPO's hyper-parameters, the truncated-BPTT length and the
    /// network's configuration for these spaces.
    fn into_parts(self, obs_space: &Space, act_space: &Space) -> Result<(PpoConfig, usize, <Self::Network as PolicyNetwork>::Spec), TrainError>;
}

impl PpoSetup for PpoConfig {
    type Network = ActorCritic;
    fn into_parts(self, obs_space: &Space, act_space: &Space) -> Result<(PpoConfig, usize, ActorCriticConfig), TrainError> {
        self.validate()?;
        let head = ActionHead::for_space(act_space, "PPO")?.masking(self.mask_actions)?;
        let obs_dim = box_obs_dim(obs_space, "PPO")?;
        if let Some(problem) = self.image.as_ref().and_then(|image| image.problem(obs_dim)) {
            return Err(ConfigError::new("image", problem).into());
        }
        let net = ActorCriticConfig {
            obs_dim,
            head,
            pi: self.pi.clone(),
            vf: self.vf.clone(),
            activation: self.activation,
            ortho_init: self.ortho_init,
            log_std_init: self.log_std_init,
            image: self.image.clone(),
        };
        Ok((self, 0, net))
    }
}

impl Ppo<ActorCritic> {
    /// log π(a|s) under the current policy for raw observations and actions as stored in
    /// rollouts (what AIRL's discriminator needs for expert transitions); with `masks`
    /// (row-major, one flag per discrete action) under the masked distribution a masked
    /// policy acts from.
    pub fn log_probs(&self, obs: &[f32], actions: &[f32], masks: Option<&[bool]>) -> Vec<f32> {
        let policy = self.model.valid();
        let (d, a) = (self.net.obs_dim, self.net.head.action_dim());
        let rows = obs.len() / d;
        let mut o = obs.to_vec();
        if let Some(norm) = &self.obs_norm {
            norm.normalize(&mut o);
        }
        let out = values(policy.actor_forward(matrix(&o, rows, d, &policy.device())));
        let k = self.net.head.outputs();
        let log_std: Vec<f32> = policy.log_std.as_ref().map(|p| values(p.val())).unwrap_or_default();
        (0..rows)
            .map(|i| match &self.net.head {
                ActionHead::Categorical { .. } => {
                    let logits = &out[i * k..(i + 1) * k];
                    match masks {
                        Some(m) => Categorical::log_prob_of(&Categorical::mask_row(logits, &m[i * k..(i + 1) * k]), actions[i] as usize),
                        None => Categorical::log_prob_of(logits, actions[i] as usize),
                    }
                }
                ActionHead::Gaussian { .. } => DiagGaussian::log_prob_of(&out[i * k..(i + 1) * k], &log_std, &actions[i * a..(i + 1) * a]),
            })
            .collect()
    }
}

impl<N: PolicyNetwork> Ppo<N> {
    /// PPO for these spaces, its network initialised from `seed`.
    pub fn new(setup: impl PpoSetup<Network = N>, obs_space: &Space, act_space: &Space, seed: u64) -> Result<Self, TrainError> {
        let (config, bptt_len, net) = setup.into_parts(obs_space, act_space)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let model = N::init(&net, &train_device(), &mut rng);
        Ok(Self {
            optimizer: AdamConfig::new().with_epsilon(config.adam_eps).init(),
            obs_norm: config.normalize_obs.then(|| ObsNormalizer::new(N::obs_dim(&net))),
            collector: RolloutCollector::new(config.n_steps, config.gamma, config.normalize_reward.then(|| RewardScaler::new(config.n_envs, config.gamma as f64))),
            observation_space: obs_space.clone(),
            action_space: act_space.clone(),
            config,
            bptt_len,
            net,
            model,
            kept_cloning: None,
            rng,
            timesteps: 0,
            updates: 0,
            total_timesteps: 1,
        })
    }

    fn progress_remaining(&self) -> f64 {
        1.0 - self.timesteps as f64 / self.total_timesteps.max(1) as f64
    }

    /// Run the current policy for `n_steps` in every environment (the actor's job),
    /// carrying episodes and the network's state across calls. `env` must have `n_envs`
    /// environments; it is reset with `seed` on the first call.
    pub fn collect<E: Env>(&mut self, env: &mut VecEnv<E>, seed: u64) -> Result<PolicyRollout, TrainError> {
        let n = self.config.n_envs;
        if env.num_envs() != n {
            return Err(ConfigError::new("n_envs", format!("is {n} but the vectorised environment has {}", env.num_envs())).into());
        }
        let policy = self.model.valid();
        self.collector.gamma = self.config.gamma_at(self.timesteps);
        let data = self.collector.collect(env, seed, &policy, N::head(&self.net), ObsNorm::training(&mut self.obs_norm), &mut self.rng, |_| {})?;
        self.timesteps += (n * self.config.n_steps) as u64;
        Ok(data)
    }

    /// One PPO update from a rollout (the learner's job). The rollout is cut into
    /// training sequences ([`PolicyNetwork::sequences`]: single steps without memory;
    /// episode segments of at most `bptt_len` with it), each replayed from the state it
    /// was collected from; minibatches of whole sequences are padded to the longest, the
    /// padding masked out of every loss term and statistic.
    pub fn update(&mut self, data: &PolicyRollout) -> Result<PpoStats, TrainError> {
        let c = self.config.clone();
        if let Some(tr) = &c.trust_region {
            return self.trust_region_update(data, tr);
        }
        let r = &data.rollout;
        let gamma = c.gamma_at(self.timesteps);
        let mut seqs = N::sequences(&r.episode_starts, r.n_envs, self.bptt_len);
        let start = self.update_start(data, &seqs)?;
        let (advantages, returns) = r.advantages_from(&start.values, gamma, c.gae_lambda);
        let targets = StepTargets { proximal_log_probs: &start.log_probs, values: &start.values, advantages: &advantages, returns: &returns };
        let progress = self.progress_remaining();
        let lr = c.lr_schedule.value(c.learning_rate, progress);
        let clip = c.clip_range_schedule.value(c.clip_range as f64, progress) as f32;
        let ent_coef = c.ent_coef_at(self.timesteps);
        let obs_dim = r.obs_dim;
        let head = N::head(&self.net).clone();
        let device = train_device();
        let mut stats = PpoStats { update: self.updates + 1, learning_rate: lr, gamma, ent_coef, ..PpoStats::default() };
        let mut acc = Accumulator::default();
        // The experts' observations under this update's normalisation, as the policy sees them.
        let expert_obs = self.kept_cloning.as_ref().map(|k| {
            let mut o = k.experts.obs.clone();
            if let Some(norm) = &self.obs_norm {
                norm.normalize(&mut o);
            }
            o
        });
        'epochs: for epoch in 0..c.n_epochs {
            seqs.shuffle(&mut self.rng);
            let batches = minibatches(&seqs, |s| s.len, c.batch_size);
            for batch in &batches {
                let behaviour_cloning = match (&self.kept_cloning, &expert_obs) {
                    (Some(k), Some(o)) => Some(k.loss(&self.model, &self.net, o, batch.iter().map(|s| s.len).sum(), &mut self.rng)),
                    _ => None,
                };
                let b = self.batch(data, batch, Some(&targets))?;
                let (out, value) = self.model.sequence(matrix(&b.obs, b.rows, obs_dim, &device), b.max_len, b.state, &b.starts);
                let (log_prob, entropy) = head.log_prob_entropy(out, self.model.log_std(), &b.actions, b.action_masks.as_deref());
                let mb = Minibatch {
                    log_prob,
                    entropy,
                    value,
                    old_log_prob: b.old_log_prob,
                    proximal_log_prob: b.proximal_log_prob,
                    old_value: b.old_value,
                    returns: b.returns,
                    advantages: b.advantages,
                    mask: b.mask,
                    behaviour_cloning,
                };
                if optimize_minibatch(&mut self.model, &mut self.optimizer, mb, &c, Scheduled { clip, lr, ent_coef }, &mut acc, stats.update)? == KlStop::Stop {
                    stats.epochs = epoch;
                    break 'epochs;
                }
            }
            stats.epochs = epoch + 1;
        }
        acc.write(&mut stats);
        stats.explained_variance = explained_variance(&start.values, &returns);
        stats.timesteps = self.timesteps;
        stats.episode_return = r.mean_episode_return();
        self.updates += 1;
        Ok(stats)
    }

    /// log π(a|s) and V(s) of every step under the network this update starts from
    /// (decoupled PPO's proximal policy, and the critic whose advantages the update
    /// follows): the rollout's own numbers where the actor acted with that network, the
    /// network's where the rollout is stale. A stale rollout's values are the actor's
    /// critic's, a version old — an update behind the returns the learner's critic has
    /// since fitted — so its advantages are taken from the learner's critic, as IMPALA's
    /// and APPO's learners take theirs. The values at the rollout's end and at time-limit
    /// cuts (`last_values`, `bootstrap`) stay the actor's: for a recurrent network the
    /// state after the last step is not in the rollout.
    fn update_start(&self, data: &PolicyRollout, seqs: &[Sequence]) -> Result<UpdateStart, TrainError> {
        let r = &data.rollout;
        let mut start = UpdateStart { log_probs: r.log_probs.clone(), values: r.values.clone() };
        let stale: Vec<Sequence> = seqs.iter().filter(|s| r.stale.get(s.env).copied().unwrap_or(false)).copied().collect();
        if stale.is_empty() {
            return Ok(start);
        }
        let (head, device) = (N::head(&self.net), train_device());
        // No gradient is taken here, so a pass may be as large as memory allows.
        for batch in &minibatches(&stale, |s| s.len, 4096) {
            let b = self.batch(data, batch, None)?;
            let (out, value) = self.model.sequence(matrix(&b.obs, b.rows, r.obs_dim, &device), b.max_len, b.state, &b.starts);
            let (log_prob, _) = head.log_prob_entropy(out, self.model.log_std(), &b.actions, b.action_masks.as_deref());
            let (log_prob, value) = (values(log_prob.detach()), values(value.detach()));
            // Rows are time-major over the batch's sequences (see `batch`).
            for (j, s) in batch.iter().enumerate() {
                for t in 0..s.len {
                    let i = (s.start + t) * r.n_envs + s.env;
                    start.log_probs[i] = log_prob[t * batch.len() + j];
                    start.values[i] = value[t * batch.len() + j];
                }
            }
        }
        Ok(start)
    }

    /// A batch of whole sequences as the network trains on it: time-major rows, padded to
    /// the longest sequence (padding masked 0), each sequence from the state it was
    /// collected from.
    /// `targets`: the per-step numbers the losses need; without them the batch is the
    /// network's input alone.
    fn batch(&self, data: &PolicyRollout, batch: &[Sequence], targets: Option<&StepTargets>) -> Result<SequenceBatch<N::State>, TrainError> {
        let r = &data.rollout;
        let (n, obs_dim, act_dim, width) = (r.n_envs, r.obs_dim, r.act_dim, N::state_width(&self.net));
        let s_count = batch.len();
        let max_len = batch.iter().map(|s| s.len).max().unwrap_or(0);
        let entry = |s: &Sequence, t: usize| (s.start + t) * n + s.env;
        let parts: StateParts = data
            .states
            .iter()
            .map(|part| batch.iter().flat_map(|s| part[entry(s, 0) * width..(entry(s, 0) + 1) * width].iter().copied()).collect())
            .collect();
        let state = self.model.state_from_parts(&parts, s_count);
        let rows = max_len * s_count;
        let mut b = SequenceBatch {
            obs: Vec::with_capacity(rows * obs_dim),
            rows,
            max_len,
            state,
            starts: Vec::with_capacity(rows),
            mask: Vec::with_capacity(rows),
            actions: Vec::with_capacity(rows * act_dim),
            action_masks: None,
            old_log_prob: Vec::with_capacity(rows),
            proximal_log_prob: Vec::with_capacity(rows),
            old_value: Vec::with_capacity(rows),
            returns: Vec::with_capacity(rows),
            advantages: Vec::with_capacity(rows),
        };
        for t in 0..max_len {
            for s in batch {
                let i = entry(s, t.min(s.len - 1));
                b.obs.extend_from_slice(&r.obs[i * obs_dim..(i + 1) * obs_dim]);
                // Only a sequence's first step can be an episode start (sequences are cut
                // there); the stored state already precedes it.
                b.starts.push(if t == 0 { r.episode_starts[i] } else { 0.0 });
                b.mask.push(if t < s.len { 1.0 } else { 0.0 });
                b.actions.extend_from_slice(&r.actions[i * act_dim..(i + 1) * act_dim]);
                if let Some(tg) = targets {
                    b.old_log_prob.push(r.log_probs[i]);
                    b.proximal_log_prob.push(tg.proximal_log_probs[i]);
                    b.advantages.push(tg.advantages[i]);
                    b.returns.push(tg.returns[i]);
                    b.old_value.push(tg.values[i]);
                }
            }
        }
        // Padded steps repeat a sequence's last step, its action mask too.
        let rows = (0..max_len).flat_map(|t| batch.iter().map(move |s| entry(s, t.min(s.len - 1))));
        b.action_masks = r.masks_of(rows, N::head(&self.net))?;
        Ok(b)
    }

    /// TRPO's update ([`crate::trpo`]): one trust-region policy step on the whole rollout,
    /// then `n_epochs` Adam passes over minibatches on the value loss alone.
    fn trust_region_update(&mut self, data: &PolicyRollout, tr: &TrustRegion) -> Result<PpoStats, TrainError> {
        let c = self.config.clone();
        let r = &data.rollout;
        let gamma = c.gamma_at(self.timesteps);
        let (advantages, returns) = r.advantages(gamma, c.gae_lambda);
        let lr = c.lr_schedule.value(c.learning_rate, self.progress_remaining());
        let head = N::head(&self.net).clone();
        let device = train_device();
        let mut stats = PpoStats { update: self.updates + 1, learning_rate: lr, gamma, ..PpoStats::default() };
        let mut seqs = N::sequences(&r.episode_starts, r.n_envs, self.bptt_len);
        let targets = StepTargets { proximal_log_probs: &r.log_probs, values: &r.values, advantages: &advantages, returns: &returns };
        let mut all = self.batch(data, &seqs, Some(&targets))?;
        let total: f32 = all.mask.iter().sum();
        if c.normalize_advantage && total > 1.0 {
            let mean = all.advantages.iter().zip(&all.mask).map(|(a, m)| a * m).sum::<f32>() / total;
            let var = all.advantages.iter().zip(&all.mask).map(|(a, m)| m * (a - mean).powi(2)).sum::<f32>() / (total - 1.0);
            all.advantages.iter_mut().for_each(|a| *a = (*a - mean) / (var.sqrt() + 1e-8));
        }
        let obs = matrix(&all.obs, all.rows, r.obs_dim, &device);
        let batch = PolicyBatch { head: &head, actions: &all.actions, action_masks: all.action_masks.as_deref(), old_log_prob: &all.old_log_prob, advantages: &all.advantages, mask: &all.mask };
        let (max_len, state, starts) = (all.max_len, all.state.clone(), all.starts.clone());
        let (model, step) = policy_step(self.model.clone(), tr, &batch, |m: &N| (m.sequence(obs.clone(), max_len, state.clone(), &starts).0, m.log_std()), stats.update)?;
        self.model = model;
        stats.approx_kl = step.kl;
        stats.policy_loss = -step.surrogate_gain;
        stats.trust_region_step = step.accepted_after.map_or(-1.0, |k| k as f32);
        let (mut value_sum, mut count) = (0.0, 0);
        for _ in 0..c.n_epochs {
            seqs.shuffle(&mut self.rng);
            for mb in minibatches(&seqs, |s| s.len, c.batch_size) {
                let b = self.batch(data, &mb, Some(&targets))?;
                let (_, value) = self.model.sequence(matrix(&b.obs, b.rows, r.obs_dim, &device), b.max_len, b.state, &b.starts);
                let m = vector(&b.mask, &device);
                let loss = (vector(&b.returns, &device) - value).square().mul(m).sum().div_scalar(b.mask.iter().sum::<f32>().max(1.0));
                let loss_value = scalar(loss.clone().detach());
                if !loss_value.is_finite() {
                    return Err(TrainError::NonFinite { what: "TRPO value loss", value: loss_value, update: stats.update });
                }
                let grads = GradientsParams::from_grads(loss.backward(), &self.model);
                let (grads, norm) = clip_grad_norm(&self.model, grads, c.max_grad_norm);
                self.model = self.optimizer.step(lr, self.model.clone(), grads);
                stats.grad_norm = norm;
                value_sum += loss_value;
                count += 1;
            }
        }
        stats.value_loss = value_sum / count.max(1) as f32;
        stats.epochs = c.n_epochs;
        stats.explained_variance = explained_variance(&r.values, &returns);
        stats.timesteps = self.timesteps;
        stats.episode_return = r.mean_episode_return();
        self.updates += 1;
        Ok(stats)
    }

    /// Continue from a published policy of this configuration: its network, its
    /// observation statistics and its step count (the optimiser's moments start afresh).
    pub fn restore_policy(&mut self, policy: &Policy) -> Result<(), CheckpointError> {
        self.model = policy.weights_for(&self.observation_space, &self.action_space, &N::network_spec(&self.net), self.model.clone())?;
        if self.obs_norm.is_some() {
            self.obs_norm = policy.meta.obs_normalizer.clone();
        }
        self.timesteps = policy.meta.training_step;
        Ok(())
    }

    /// Save Adam's moments, the update count and the random stream beside the policy
    /// just published as `policy_version` (`training_state`).
    pub fn save_optimizer_state(&self, dir: &std::path::Path, policy_version: u64) -> Result<(), TrainError> {
        crate::training_state::save_adam_state(dir, &self.model, &self.optimizer, &self.rng, self.updates, policy_version)
    }

    /// After [`Self::restore_policy`] of `policy_version`: take up the optimiser state
    /// saved with it. `Ok(Err(v))`, changing nothing, when the state in `dir` belongs to
    /// version `v`.
    pub fn load_optimizer_state(&mut self, dir: &std::path::Path, policy_version: u64) -> Result<Result<(), u64>, TrainError> {
        Ok(crate::training_state::load_adam_state(dir, self.model.clone(), &AdamConfig::new().with_epsilon(self.config.adam_eps), policy_version)?.map(|s| {
            (self.model, self.optimizer, self.rng, self.updates) = (s.model, s.optimizer, s.rng, s.updates);
        }))
    }

    /// The current policy, as an actor would load it from a checkpoint.
    pub fn policy(&self) -> Result<Policy, CheckpointError> {
        let meta = Policy::meta(N::ALGORITHM, &self.observation_space, &self.action_space, N::network_spec(&self.net), self.obs_norm.clone(), self.timesteps, self.updates);
        self.model.valid().into_policy(meta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::values;
    use crate::rollout::Rollout;
    use rand::Rng;

    #[test]
    fn a_restored_learner_holds_the_published_policy() {
        use glidepath_actor::env::{CartPole, Env, VecEnv};
        let probe = CartPole::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        let config = PpoConfig { n_envs: 2, n_steps: 16, batch_size: 32, n_epochs: 2, normalize_obs: true, ..PpoConfig::default() };
        let mut trained = Ppo::new(config.clone(), obs, act, 1).expect("ppo");
        let mut env = VecEnv::new(vec![CartPole::new(), CartPole::new()]).expect("envs");
        let rollout = trained.collect(&mut env, 3).expect("collect");
        trained.update(&rollout).expect("update");
        let published = trained.policy().expect("policy");
        let mut restored = Ppo::new(config.clone(), obs, act, 2).expect("ppo");
        assert_ne!(restored.policy().expect("policy").meta.weights_sha256, published.meta.weights_sha256);
        restored.restore_policy(&published).expect("restores");
        let again = restored.policy().expect("policy");
        assert_eq!(again.meta.weights_sha256, published.meta.weights_sha256);
        assert_eq!((again.meta.obs_normalizer, restored.timesteps), (published.meta.obs_normalizer.clone(), 32));
        // Another architecture is refused, naming the network.
        let mut wider = Ppo::new(PpoConfig { pi: vec![8], ..config }, obs, act, 2).expect("ppo");
        assert!(matches!(wider.restore_policy(&published), Err(CheckpointError::SpaceMismatch { which: "network", .. })));
    }

    #[test]
    fn the_discount_follows_its_schedule_over_the_steps_trained() {
        use glidepath_actor::env::{CartPole, Env, VecEnv};
        let probe = CartPole::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        let plain = PpoConfig { n_envs: 2, n_steps: 16, batch_size: 32, n_epochs: 1, ..PpoConfig::default() };
        let scheduled = PpoConfig { gamma_schedule: vec![(32, 0.5)], ..plain.clone() };
        assert_eq!((scheduled.gamma_at(0), scheduled.gamma_at(16), scheduled.gamma_at(32)), (0.99, 0.745, 0.5));
        let mut stats = Vec::new();
        for config in [plain, scheduled] {
            let mut ppo = Ppo::new(config, obs, act, 1).expect("ppo");
            let mut env = VecEnv::new(vec![CartPole::new(), CartPole::new()]).expect("envs");
            let rollout = ppo.collect(&mut env, 3).expect("collect");
            stats.push(ppo.update(&rollout).expect("update"));
        }
        // The same rollout and weights: only the discount of the 32-step update differs.
        assert_eq!((stats[0].gamma, stats[1].gamma), (0.99, 0.5));
        assert_ne!(stats[0].value_loss, stats[1].value_loss);
        let bad = |gamma_schedule: Vec<(u64, f64)>, normalize_reward: bool| PpoConfig { gamma_schedule, normalize_reward, ..PpoConfig::default() }.validate().expect_err("refused");
        for e in [bad(vec![(0, 0.99)], false), bad(vec![(10, 0.99), (10, 0.999)], false), bad(vec![(10, 1.5)], false), bad(vec![(10, 0.999)], true)] {
            assert_eq!(e.key, "gamma_schedule", "{e}");
        }
    }

    #[test]
    fn the_entropy_bonus_follows_its_schedule_over_the_steps_trained() {
        use glidepath_actor::env::{Env, Pendulum, VecEnv};
        // A Gaussian policy: its entropy's gradient (on log σ) is never zero, as a nearly
        // uniform categorical's is at initialisation.
        let probe = Pendulum::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        let plain = PpoConfig { n_envs: 2, n_steps: 16, batch_size: 32, n_epochs: 2, ent_coef: 0.01, ..PpoConfig::default() };
        let scheduled = PpoConfig { ent_coef_schedule: vec![(16, 0.01), (48, 0.5)], ..plain.clone() };
        assert_eq!((scheduled.ent_coef_at(0), scheduled.ent_coef_at(16), scheduled.ent_coef_at(32), scheduled.ent_coef_at(99)), (0.01, 0.01, 0.255, 0.5));
        let mut stats = Vec::new();
        for config in [plain, scheduled] {
            let mut ppo = Ppo::new(config, obs, act, 1).expect("ppo");
            let mut env = VecEnv::new(vec![Pendulum::new(), Pendulum::new()]).expect("envs");
            let rollout = ppo.collect(&mut env, 3).expect("collect");
            stats.push(ppo.update(&rollout).expect("update"));
        }
        // The same rollout and weights: only the 32-step update's entropy bonus differs,
        // and with it the second epoch's policy.
        assert_eq!((stats[0].ent_coef, stats[1].ent_coef), (0.01, 0.255));
        assert_ne!(stats[0].entropy, stats[1].entropy);
        let bad = |ent_coef_schedule: Vec<(u64, f64)>| PpoConfig { ent_coef_schedule, ..PpoConfig::default() }.validate().expect_err("refused");
        for e in [bad(vec![(0, 0.01)]), bad(vec![(10, 0.01), (5, 0.0)]), bad(vec![(10, -0.01)]), bad(vec![(10, f64::NAN)])] {
            assert_eq!(e.key, "ent_coef_schedule", "{e}");
        }
    }

    /// One decision per episode: a 16 × 16 picture with a bright 4 × 4 square on its left
    /// or right half, and a vector of noise; reward 1 for naming the side. Only the
    /// picture carries the answer.
    struct WhichSide {
        obs: Vec<f32>,
        right: bool,
        rng: ChaCha8Rng,
        obs_space: glidepath_actor::env::Space,
        act_space: glidepath_actor::env::Space,
    }

    impl WhichSide {
        fn new(seed: u64) -> Self {
            let space = glidepath_actor::env::Space::uniform_box(16 * 16 + 2, -1.0, 1.0);
            Self { obs: Vec::new(), right: false, rng: ChaCha8Rng::seed_from_u64(seed), obs_space: space, act_space: glidepath_actor::env::Space::Discrete { n: 2 } }
        }

        fn draw(&mut self) -> Vec<f32> {
            self.right = self.rng.random();
            let (col, row) = (self.rng.random_range(0..5) + if self.right { 9 } else { 1 }, self.rng.random_range(0..12));
            let mut obs = vec![0.1; 16 * 16];
            for r in row..row + 4 {
                for c in col..col + 4 {
                    obs[r * 16 + c] = 1.0;
                }
            }
            obs.extend([self.rng.random_range(-1.0..1.0), self.rng.random_range(-1.0..1.0)]);
            self.obs.clone_from(&obs);
            obs
        }
    }

    impl glidepath_actor::env::Env for WhichSide {
        type Options = ();
        type Info = ();
        fn observation_space(&self) -> &glidepath_actor::env::Space {
            &self.obs_space
        }
        fn action_space(&self) -> &glidepath_actor::env::Space {
            &self.act_space
        }
        fn reset(&mut self, seed: Option<u64>, _: Option<&()>) -> Result<Vec<f32>, glidepath_actor::env::EnvError> {
            if let Some(seed) = seed {
                self.rng = ChaCha8Rng::seed_from_u64(seed);
            }
            Ok(self.draw())
        }
        fn step(&mut self, action: &[f32]) -> Result<glidepath_actor::env::Step<()>, glidepath_actor::env::EnvError> {
            let reward = if (action[0] == 1.0) == self.right { 1.0 } else { 0.0 };
            Ok(glidepath_actor::env::Step { obs: self.draw(), reward, terminated: true, truncated: false, info: () })
        }
    }

    #[test]
    fn the_multi_input_policy_learns_from_the_picture() {
        use glidepath_actor::env::{Env, VecEnv};
        let probe = WhichSide::new(0);
        let (obs, act) = (probe.observation_space().clone(), probe.action_space().clone());
        let image = ImageInput { channels: 1, height: 16, width: 16, conv: vec![crate::nn::ConvLayer { filters: 4, kernel: 4, stride: 2 }, crate::nn::ConvLayer { filters: 8, kernel: 3, stride: 2 }], features: 32 };
        let config = PpoConfig { n_envs: 4, n_steps: 64, batch_size: 64, n_epochs: 4, learning_rate: 1e-3, ent_coef: 0.0, image: Some(image), ..PpoConfig::default() };
        // A picture larger than the observation is refused by name.
        let too_big = PpoConfig { image: Some(ImageInput { height: 17, ..config.image.clone().unwrap() }), ..config.clone() };
        assert!(Ppo::new(too_big, &obs, &act, 0).err().is_some_and(|e| e.to_string().contains("image")));
        let mut ppo = Ppo::new(config, &obs, &act, 3).expect("ppo");
        assert!(ppo.policy().expect("policy").meta.weights_sha256.len() == 64);
        let mut env = VecEnv::new((0..4).map(WhichSide::new).collect()).expect("envs");
        let mut rewards = Vec::new();
        for round in 0..40 {
            let data = ppo.collect(&mut env, round).expect("collect");
            rewards.push(data.rollout.rewards.iter().sum::<f32>() / data.rollout.rewards.len() as f32);
            ppo.update(&data).expect("update");
        }
        let last: f32 = rewards[35..].iter().sum::<f32>() / 5.0;
        assert!(rewards[0] < 0.7 && last > 0.9, "right answers per rollout: {rewards:?}");
        // The checkpointed policy acts the same: deterministic answers from a reloaded copy.
        let policy = ppo.policy().expect("policy");
        let dir = std::env::temp_dir().join(format!("glidepath-multi-input-{}", std::process::id()));
        policy.save(&dir).expect("saves");
        let reloaded = Policy::load(&dir).expect("reloads");
        // A metadata file whose picture does not fit its observation is refused, not built.
        let meta = dir.join(crate::checkpoint::METADATA_FILE);
        let text = std::fs::read_to_string(&meta).expect("metadata");
        assert!(text.contains("height = 16"), "{text}");
        std::fs::write(&meta, text.replace("height = 16", "height = 99")).expect("write");
        let err = Policy::load(&dir).err().expect("refused").to_string();
        assert!(err.contains("image") && err.contains("values"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
        let mut probe = WhichSide::new(99);
        let mut correct = 0;
        for _ in 0..200 {
            let o = probe.draw();
            let a = reloaded.act(&o, &mut reloaded.initial_state(), true, true, &mut ChaCha8Rng::seed_from_u64(0)).expect("acts");
            correct += usize::from((a[0] == 1.0) == probe.right);
        }
        assert!(correct > 180, "{correct} of 200 from the reloaded checkpoint");
    }

    #[test]
    fn a_masked_policy_acts_and_updates_over_the_allowed_actions_only() {
        use crate::rollout::masked_env::AlternatingMask;
        use glidepath_actor::env::{Env, VecEnv};
        let probe = AlternatingMask::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        // A learning rate too small to move the policy: every minibatch's ratio to the
        // collecting policy is then 1 if the update recomputes log π under the same masks.
        let config = PpoConfig { n_envs: 2, n_steps: 32, batch_size: 16, n_epochs: 1, learning_rate: 1e-9, mask_actions: true, ..PpoConfig::default() };
        let mut ppo = Ppo::new(config.clone(), obs, act, 5).expect("ppo");
        let mut env = VecEnv::new(vec![AlternatingMask::new(), AlternatingMask::new()]).expect("envs");
        // The environment refuses a masked action, so collecting at all shows none is drawn.
        let data = ppo.collect(&mut env, 1).expect("only allowed actions are taken");
        let rollout = &data.rollout;
        assert_eq!(rollout.action_masks.len(), rollout.len() * 4);
        for (i, a) in rollout.actions.iter().enumerate() {
            assert!(rollout.action_masks[i * 4 + *a as usize], "step {i} took masked action {a}");
        }
        let stats = ppo.update(&data).expect("update");
        assert!(stats.approx_kl.abs() < 1e-4 && stats.clip_fraction == 0.0, "kl {} clip {}", stats.approx_kl, stats.clip_fraction);
        // Two allowed actions of a uniform-ish policy: the entropy is about ln 2, not ln 4.
        assert!((stats.entropy - std::f32::consts::LN_2).abs() < 0.05, "entropy {}", stats.entropy);
        // Without the masks the update would see another distribution than the actors'.
        let unmasked = PolicyRollout { rollout: crate::rollout::Rollout { action_masks: Vec::new(), ..rollout.clone() }, states: Vec::new() };
        assert!(matches!(ppo.update(&unmasked), Err(TrainError::Rollout { what: "action masks", .. })));
        // The published policy needs the masks and obeys them.
        let policy = ppo.policy().expect("policy");
        assert!(policy.masks_actions());
        // Which the checkpoint records (actors and evaluations read it from there).
        assert!(Policy::from_bundle(&policy.to_bundle().expect("bundle")).expect("loads").masks_actions());
        assert!(!Ppo::new(PpoConfig { mask_actions: false, ..config.clone() }, obs, act, 5).unwrap().policy().unwrap().masks_actions());
        let (mut state, mut rng) = (Default::default(), ChaCha8Rng::seed_from_u64(0));
        assert!(matches!(policy.act(&[0.0], &mut state, true, true, &mut rng), Err(CheckpointError::ActionMask { n: 4, .. })));
        for seed in 0..20 {
            let a = policy.act_masked(&[1.0], Some(&[false, false, true, false]), &mut state, true, false, &mut ChaCha8Rng::seed_from_u64(seed)).expect("acts");
            assert_eq!(a, vec![2.0]);
        }
        assert!(policy.act_masked(&[1.0], Some(&[false; 4]), &mut state, true, true, &mut rng).is_err(), "a mask allowing nothing is refused");
        // Continuous actions have nothing to mask.
        let glide = glidepath_actor::env::Space::uniform_box(2, -1.0, 1.0);
        let Err(e) = Ppo::new(config, obs, &glide, 0) else { panic!("a masked Gaussian head was built") };
        assert!(e.to_string().contains("mask_actions"), "{e}");
    }

    /// Behaviour cloning makes a minority action the policy's choice where the experts
    /// take it: CartPole states labelled by the sign of the pole's angle, one in five
    /// "right", with observations scaled far apart to need the normaliser.
    #[test]
    fn behaviour_cloning_learns_the_experts_rare_action_where_they_take_it() {
        use glidepath_actor::env::{CartPole, Env};
        let probe = CartPole::new();
        let (obs_space, act_space) = (probe.observation_space(), probe.action_space());
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (mut obs, mut actions) = (Vec::new(), Vec::new());
        // Independent states: each its own episode.
        let dones = vec![true; 1000];
        for _ in 0..1000 {
            let angle: f32 = rand::Rng::random_range(&mut rng, -0.2..0.05);
            obs.extend([rand::Rng::random_range(&mut rng, -1.0..1.0) * 100.0, 0.0, angle, 0.0]);
            actions.push(if angle > 0.0 { 1.0 } else { 0.0 });
        }
        let config = PpoConfig { batch_size: 64, normalize_obs: true, ..PpoConfig::default() };
        // The share of each label's states where the policy's most likely action is it.
        let agreement = |ppo: &Ppo| {
            let policy = ppo.policy().expect("policy");
            let mut state = policy.initial_state();
            let (mut n, mut hit) = ([0usize; 2], [0usize; 2]);
            for (o, a) in obs.chunks(4).zip(&actions) {
                let label = *a as usize;
                n[label] += 1;
                hit[label] += usize::from(policy.act(o, &mut state, true, true, &mut ChaCha8Rng::seed_from_u64(0)).expect("act")[0] == *a);
            }
            [hit[0] as f64 / n[0] as f64, hit[1] as f64 / n[1] as f64]
        };
        let mut cloned = Ppo::new(config.clone(), obs_space, act_space, 1).expect("ppo");
        let loss = cloned.pretrain_behaviour_cloning(&obs, &actions, &dones, 20, false).expect("cloning");
        assert!(loss < 0.2, "last epoch's loss {loss}");
        let [common, rare] = agreement(&cloned);
        assert!(common > 0.9 && rare > 0.9, "each action where the experts take it: left {common}, right {rare}");
        assert_eq!(cloned.updates, 0, "no PPO update was counted");
        let bad = cloned.pretrain_behaviour_cloning(&obs, &actions[1..], &dones, 1, false).unwrap_err().to_string();
        assert!(bad.contains("demonstrations"), "{bad}");
    }

    /// A learner restarted from the published policy and the optimiser state saved with
    /// it takes the very update the original takes next; without that state (Adam's
    /// moments and the shuffling stream afresh) it does not.
    #[test]
    fn a_restored_learner_with_its_optimizer_state_takes_the_original_next_update() {
        use glidepath_actor::env::{CartPole, Env, VecEnv};
        let probe = CartPole::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        let config = PpoConfig { n_envs: 2, n_steps: 16, batch_size: 16, n_epochs: 2, ..PpoConfig::default() };
        let mut original = Ppo::new(config.clone(), obs, act, 1).expect("ppo");
        let mut env = VecEnv::new(vec![CartPole::new(), CartPole::new()]).expect("envs");
        for _ in 0..2 {
            let rollout = original.collect(&mut env, 3).expect("collect");
            original.update(&rollout).expect("update");
        }
        // Collected before the save: acting draws from the random stream too.
        let next = original.collect(&mut env, 3).expect("collect");
        let dir = std::env::temp_dir().join(format!("glidepath-ppo-optim-{}", std::process::id()));
        let published = original.policy().expect("policy");
        original.save_optimizer_state(&dir, 7).expect("save");
        let mut restored = Ppo::new(config.clone(), obs, act, 2).expect("ppo");
        restored.restore_policy(&published).expect("restore");
        assert_eq!(restored.load_optimizer_state(&dir, 8).expect("readable"), Err(7), "another version's moments are not taken");
        let mut afresh = Ppo::new(config, obs, act, 2).expect("ppo");
        afresh.restore_policy(&published).expect("restore");
        restored.load_optimizer_state(&dir, 7).expect("readable").expect("version 7's state");
        assert_eq!(restored.updates, original.updates);
        for learner in [&mut original, &mut restored, &mut afresh] {
            learner.update(&next).expect("update");
        }
        let hash = |p: &Ppo| p.policy().expect("policy").meta.weights_sha256;
        assert_eq!(hash(&restored), hash(&original), "the restored learner's update differs");
        assert_ne!(hash(&afresh), hash(&original), "Adam afresh took the same step: the test shows nothing");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A CartPole learner of two environments after one update of `config`, and the
    /// rollout it updated on (the next update's rollout a version old).
    fn cartpole_learner_after_one_update(config: &PpoConfig) -> (Ppo, PolicyRollout) {
        use glidepath_actor::env::{CartPole, Env, VecEnv};
        let probe = CartPole::new();
        let mut ppo = Ppo::new(config.clone(), probe.observation_space(), probe.action_space(), 1).expect("ppo");
        let mut env = VecEnv::new(vec![CartPole::new(), CartPole::new()]).expect("envs");
        let old = ppo.collect(&mut env, 3).expect("collect");
        ppo.update(&old).expect("update");
        (ppo, old)
    }

    /// A rollout an older policy collected is clipped on the policy the update starts
    /// from (decoupled PPO): its first minibatch starts inside the clip range, where
    /// clipped on the behaviour policy it starts outside it.
    #[test]
    fn a_stale_rollout_is_clipped_on_the_policy_the_update_starts_from() {
        // One minibatch, one epoch: the update's figures are those before its only step.
        let config = PpoConfig { n_envs: 2, n_steps: 64, batch_size: 128, n_epochs: 1, learning_rate: 0.05, ..PpoConfig::default() };
        let (mut coupled, old) = cartpole_learner_after_one_update(&config);
        let (mut decoupled, _) = cartpole_learner_after_one_update(&config);
        let stale = PolicyRollout { rollout: Rollout { stale: vec![true; 2], ..old.rollout.clone() }, states: old.states.clone() };
        let seqs = ActorCritic::sequences(&old.rollout.episode_starts, 2, 0);
        let fresh_start = decoupled.update_start(&old, &seqs).expect("fresh");
        assert_eq!((fresh_start.log_probs, fresh_start.values), (old.rollout.log_probs.clone(), old.rollout.values.clone()), "a fresh rollout's are the behaviour's own");
        let proximal = decoupled.update_start(&stale, &seqs).expect("stale").log_probs;
        let current = decoupled.log_probs(&old.rollout.obs, &old.rollout.actions, None);
        assert!(proximal.iter().zip(&current).all(|(p, c)| (p - c).abs() < 1e-5), "the proximal policy is the learner's own");
        let moved = proximal.iter().zip(&old.rollout.log_probs).map(|(p, b)| (p - b).abs()).fold(0.0, f32::max);
        assert!(moved > 0.1, "the first update barely moved the policy ({moved}): the test shows nothing");
        let on_behaviour = coupled.update(&old).expect("update");
        let on_proximal = decoupled.update(&stale).expect("update");
        assert!(on_behaviour.clip_fraction > 0.05 && on_behaviour.approx_kl > 1e-3, "{on_behaviour:?}");
        assert!(on_proximal.clip_fraction == 0.0 && on_proximal.approx_kl < 1e-6, "{on_proximal:?}");
    }

    /// A stale rollout's advantages come from the learner's critic: the values the actor
    /// stored with it do not change the update (they do for a fresh rollout).
    #[test]
    fn a_stale_rollouts_advantages_come_from_the_learners_critic() {
        let config = PpoConfig { n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 2, learning_rate: 0.01, ..PpoConfig::default() };
        let (learner, old) = cartpole_learner_after_one_update(&config);
        let seqs = ActorCritic::sequences(&old.rollout.episode_starts, 2, 0);
        let stale = PolicyRollout { rollout: Rollout { stale: vec![true; 2], ..old.rollout.clone() }, states: old.states.clone() };
        let start = learner.update_start(&stale, &seqs).expect("stale");
        let policy = learner.model.valid();
        let (_, critic) = policy.forward(matrix(&old.rollout.obs, old.rollout.len(), old.rollout.obs_dim, &policy.device()));
        let critic = values(critic);
        assert!(start.values.iter().zip(&critic).all(|(a, b)| (a - b).abs() < 1e-5), "the values are the learner's critic's");
        let moved = start.values.iter().zip(&old.rollout.values).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(moved > 1e-3, "the first update barely moved the critic ({moved}): the test shows nothing");
        let garbled = |r: &PolicyRollout| PolicyRollout { rollout: Rollout { values: r.rollout.values.iter().map(|v| v + 5.0).collect(), ..r.rollout.clone() }, states: r.states.clone() };
        let weights_after = |data: &PolicyRollout| {
            let (mut ppo, _) = cartpole_learner_after_one_update(&config);
            ppo.update(data).expect("update");
            ppo.policy().expect("policy").meta.weights_sha256
        };
        assert_eq!(weights_after(&stale), weights_after(&garbled(&stale)), "a stale rollout's stored values changed the update");
        assert_ne!(weights_after(&old), weights_after(&garbled(&old)), "a fresh rollout's stored values did not change the update: the test shows nothing");
    }

    #[test]
    fn clipped_loss_and_its_gradient() {
        let dev = train_device();
        // Ratios e^0.1 ≈ 1.105 (inside ε = 0.2), e^0.5 ≈ 1.65 (above), e^−0.5 ≈ 0.61 (below).
        let old = [0.0f32, 0.0, 0.0, 0.0];
        let new = [0.1f32, 0.5, 0.5, -0.5];
        let adv = [1.0f32, 1.0, -1.0, -1.0];
        let lp = vector(&new, &dev).require_grad();
        let loss = clipped_surrogate(lp.clone(), vector(&old, &dev), vector(&adv, &dev), 0.2).mean();
        let r: Vec<f32> = new.iter().map(|x| x.exp()).collect();
        // Per sample: inside → −A·ρ; ρ above 1+ε with A > 0 → −A·(1+ε) (clipped, flat);
        // ρ above with A < 0 → −A·ρ (unclipped is the pessimistic one); ρ below 1−ε with
        // A < 0 → −A·(1−ε) (clipped, flat).
        let expected = (-r[0] - 1.2 + r[2] + 0.8) / 4.0;
        assert!((values(loss.clone())[0] - expected).abs() < 1e-6);
        let grads = loss.backward();
        let g = values(lp.grad(&grads).expect("log-prob has a gradient"));
        // d/dlogp of −A·ρ/4 is −A·ρ/4; the clipped samples get none.
        let want = [-r[0] / 4.0, 0.0, r[2] / 4.0, 0.0];
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{g:?} vs {want:?}");
        }
    }

    #[test]
    fn the_decoupled_loss_weights_by_the_proximal_policy_over_the_behaviour_one() {
        let dev = train_device();
        // The same ratios to the proximal policy as above; the behaviour policy had the
        // first two actions e^0.3 times likelier than the proximal one, the third e^0.3
        // times less likely, the last e^6 (past the cap) less likely.
        let (proximal, behaviour) = ([0.0f32; 4], [0.3f32, 0.3, -0.3, -6.0]);
        let new = [0.1f32, 0.5, 0.5, -0.5];
        let adv = [1.0f32, 1.0, -1.0, -1.0];
        let loss = values(decoupled_surrogate(vector(&new, &dev), vector(&proximal, &dev), vector(&behaviour, &dev), vector(&adv, &dev), 0.2));
        let coupled = values(clipped_surrogate(vector(&new, &dev), vector(&proximal, &dev), vector(&adv, &dev), 0.2));
        // π_prox / π_behaviour = e^−0.3, e^−0.3, e^0.3 and e^6 ≈ 403 capped.
        let w = [(-0.3f32).exp(), (-0.3f32).exp(), 0.3f32.exp(), MAX_STALE_WEIGHT];
        for i in 0..4 {
            assert!((loss[i] - w[i] * coupled[i]).abs() < 1e-4 * w[i], "{loss:?} vs {coupled:?} weighted {w:?}");
        }
        let same = values(decoupled_surrogate(vector(&new, &dev), vector(&behaviour, &dev), vector(&behaviour, &dev), vector(&adv, &dev), 0.2));
        assert_eq!(same, values(clipped_surrogate(vector(&new, &dev), vector(&behaviour, &dev), vector(&adv, &dev), 0.2)), "proximal = behaviour is PPO's loss to the bit");
    }
}
