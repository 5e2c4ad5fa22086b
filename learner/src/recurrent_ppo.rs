//! Recurrent PPO: PPO with an LSTM policy, as sb3-contrib's `RecurrentPPO` does it.
//!
//! - The LSTM state is carried across steps and cleared at episode starts.
//! - Updates replay the rollout as sequences: each environment's steps are cut at episode
//!   starts and every `bptt_len` steps (truncated back-propagation through time); every
//!   sequence starts from the LSTM state recorded when it was collected.
//! - Sequences are padded to the longest in their minibatch; padded steps are masked out
//!   of every loss term and statistic.
//!
//! Everything else (clipped surrogate, GAE, value clipping, entropy, target KL, gradient
//! clipping, schedules) is PPO's, from [`crate::ppo`].

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use glidepath_actor::env::{Env, Space, VecEnv, VecStep};
use rand::{Rng, SeedableRng};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{CheckpointError, NetworkSpec, Policy};
use crate::error::{ConfigError, TrainError, check};
use crate::networks::{ActionHead, RecurrentActorCriticConfig, RecurrentActorCritic, RecurrentState};
use crate::nn::{Activation, LstmState, Tensor, clip_grad_norm, matrix, scalar, train_device, values, vector};
use crate::normalize::{ObsNormalizer, RewardScaler};
use crate::ppo::{Accumulator, KlStop, Minibatch, PpoConfig, PpoStats, optimize_minibatch};
use crate::rollout::{action_masks, EpisodeCursor, PolicyStep, Rollout, explained_variance, ObsNorm, sample_actions, training_rewards, truncated_final_obs};
use crate::schedule::Schedule;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecurrentPpoConfig {
    /// The PPO hyper-parameters; `pi`, `vf` and `activation` shape the MLPs after the LSTM.
    pub ppo: PpoConfig,
    pub lstm_hidden_size: usize,
    /// Longest sequence gradients flow through; 0 keeps whole in-rollout episode segments.
    pub bptt_len: usize,
}

impl Default for RecurrentPpoConfig {
    /// sb3-contrib's `RecurrentPPO` defaults (PPO's, with a 256-unit LSTM).
    fn default() -> Self {
        Self { ppo: PpoConfig { n_steps: 128, ..PpoConfig::default() }, lstm_hidden_size: 256, bptt_len: 0 }
    }
}

impl RecurrentPpoConfig {
    /// Paper 000, Table 3 (R-PPO column), with its "MlpLstm" network: two 128-unit layers
    /// and a 256-unit LSTM.
    pub fn paper_000() -> Self {
        Self {
            ppo: PpoConfig {
                learning_rate: 3e-4,
                n_steps: 2048,
                batch_size: 64,
                n_epochs: 10,
                gamma: 0.99,
                gae_lambda: 0.95,
                target_kl: Some(0.03),
                ent_coef: 0.01,
                max_grad_norm: 0.5,
                pi: vec![128, 128],
                vf: vec![128, 128],
                ..PpoConfig::default()
            },
            lstm_hidden_size: 256,
            bptt_len: 0,
        }
    }

    /// rl-baselines3-zoo's `CartPoleNoVel-v1` `ppo_lstm` hyper-parameters
    /// (hyperparams/ppo_lstm.yml): 500 at 100 k steps in the zoo's published agent.
    /// The zoo's `normalize: true` wraps the env in `VecNormalize`, which scales rewards
    /// as well as observations (with the algorithm's γ).
    pub fn cartpole_no_velocity() -> Self {
        Self {
            ppo: PpoConfig {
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
                normalize_obs: true,
                normalize_reward: true,
                ortho_init: false,
                activation: Activation::Relu,
                pi: vec![64],
                vf: vec![64],
                ..PpoConfig::default()
            },
            lstm_hidden_size: 64,
            bptt_len: 0,
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.ppo.validate().map_err(|e| ConfigError::new(format!("ppo.{}", e.key), e.reason))?;
        check::at_least_one("lstm_hidden_size", self.lstm_hidden_size)
    }
}

/// A rollout plus the LSTM states each step was taken from.
pub struct RecurrentRollout {
    pub rollout: Rollout,
    /// Per entry (time-major, like the rollout): actor h, actor c, critic h, critic c.
    states: [Vec<f32>; 4],
}

impl RecurrentRollout {
    /// The LSTM states the rollout started from: actor h, actor c, critic h, critic c,
    /// each `n_envs` rows of the hidden size (what an actor sends with its rollout).
    pub fn initial_states(&self) -> Vec<f32> {
        let rows = self.rollout.n_envs * self.states[0].len() / self.rollout.len().max(1);
        self.states.iter().flat_map(|k| k[..rows].iter().copied()).collect()
    }

    /// Rebuild the per-step states of `rollout` from the states it started from, by
    /// stepping `model` over its observations — exactly the states the actor had when the
    /// model is the one that collected it (synchronous PPO), since the LSTM is
    /// deterministic given observations and episode starts.
    pub fn replay(rollout: Rollout, initial_states: &[f32], model: &RecurrentActorCritic) -> Result<Self, TrainError> {
        let (n, obs_dim, h) = (rollout.n_envs, rollout.obs_dim, model.actor_lstm.hidden_size);
        // Four states (actor and critic, hidden and cell) of every environment.
        if initial_states.len() != 4 * n * h {
            return Err(TrainError::Rollout { what: "initial LSTM state", found: initial_states.len(), expected: 4 * n * h });
        }
        let device = model.device();
        let part = |k: usize| matrix(&initial_states[k * n * h..(k + 1) * n * h], n, h, &device);
        let mut state = RecurrentState { actor: LstmState { hidden: part(0), cell: part(1) }, critic: LstmState { hidden: part(2), cell: part(3) } };
        let mut states: [Vec<f32>; 4] = Default::default();
        for t in 0..rollout.n_steps() {
            let (ah, ac) = state_rows(&state.actor);
            let (ch, cc) = state_rows(&state.critic);
            for (dst, src) in states.iter_mut().zip([ah, ac, ch, cc]) {
                dst.extend(src);
            }
            let obs = &rollout.obs[t * n * obs_dim..(t + 1) * n * obs_dim];
            let starts = &rollout.episode_starts[t * n..(t + 1) * n];
            state = model.step(matrix(obs, n, obs_dim, &device), state, vector(starts, &device)).2;
        }
        Ok(Self { rollout, states })
    }
}

/// PPO's collection loop with an LSTM policy: [`RolloutCollector`](crate::rollout::RolloutCollector)'s
/// job, carrying the LSTM state across steps and rollouts. [`RecurrentPpo::collect`]
/// runs it in one process, the service's on-policy actors in theirs.
pub struct RecurrentRolloutCollector {
    pub n_steps: usize,
    pub gamma: f32,
    /// Reward scaling lives with the environments (SB3's `VecNormalize` wraps them).
    reward_scaler: Option<RewardScaler>,
    cursor: Option<Cursor>,
}

impl RecurrentRolloutCollector {
    pub fn new(n_steps: usize, gamma: f32, reward_scaler: Option<RewardScaler>) -> Self {
        Self { n_steps, gamma, reward_scaler, cursor: None }
    }

    /// Run `policy` for `n_steps` in every environment of `env` (reset with `seed` on the
    /// first call), carrying the LSTM state. `on_step` sees every vectorised step before
    /// it is recorded.
    #[allow(clippy::too_many_arguments)]
    pub fn collect<E: Env>(
        &mut self,
        env: &mut VecEnv<E>,
        seed: u64,
        policy: &RecurrentActorCritic,
        head: &ActionHead,
        mut norm: ObsNorm,
        rng: &mut impl Rng,
        mut on_step: impl FnMut(&VecStep<E::Info>),
    ) -> Result<RecurrentRollout, TrainError> {
        let (n, obs_dim) = (env.num_envs(), env.obs_dim());
        let device = policy.device();
        let log_std: Vec<f32> = policy.log_std.as_ref().map(|p| values(p.val())).unwrap_or_default();
        let mut cursor = match self.cursor.take() {
            Some(c) => c,
            None => Cursor { episodes: EpisodeCursor::new(env.reset(Some(seed))?, n), state: policy.initial_state(n) },
        };
        let mut r = Rollout { n_envs: n, obs_dim, act_dim: head.action_dim(), ..Rollout::default() };
        let mut states: [Vec<f32>; 4] = Default::default();
        for _ in 0..self.n_steps {
            let obs = norm.observe(&cursor.episodes.obs);
            let (ah, ac) = state_rows(&cursor.state.actor);
            let (ch, cc) = state_rows(&cursor.state.critic);
            for (dst, src) in states.iter_mut().zip([ah, ac, ch, cc]) {
                dst.extend(src);
            }
            let starts = vector(&cursor.episodes.episode_starts, &device);
            let (out, value, next_state) = policy.step(matrix(&obs, n, obs_dim, &device), cursor.state.clone(), starts);
            let (out, value) = (values(out), values(value));
            let masks = action_masks(env, head)?;
            let step = env.step(&sample_actions(&mut r, head, &out, &log_std, masks.as_deref(), rng))?;
            on_step(&step);
            let rewards = training_rewards(&mut self.reward_scaler, &step);
            // Time-limit cuts bootstrap from V(final observation) under the state the
            // episode reached.
            let mut bootstrap = vec![0.0; n];
            if let Some((mut last, cut)) = truncated_final_obs(&step, obs_dim) {
                norm.apply(&mut last);
                let (_, v, _) = policy.step(matrix(&last, n, obs_dim, &device), next_state.clone(), vector(&vec![0.0; n], &device));
                let v = values(v);
                for e in (0..n).filter(|e| cut[*e]) {
                    bootstrap[e] = self.gamma * v[e];
                }
            }
            cursor.episodes.advance(&mut r, step, PolicyStep { obs, values: value, rewards, bootstrap });
            cursor.state = next_state;
        }
        let mut last = cursor.episodes.obs.clone();
        norm.apply(&mut last);
        let starts = vector(&cursor.episodes.episode_starts, &device);
        r.last_values = values(policy.step(matrix(&last, n, obs_dim, &device), cursor.state.clone(), starts).1);
        self.cursor = Some(cursor);
        Ok(RecurrentRollout { rollout: r, states })
    }
}

/// One training sequence: environment `env`, steps `start .. start + len` of the rollout.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sequence {
    env: usize,
    start: usize,
    len: usize,
}

/// Cut each environment's steps at episode starts and every `bptt_len` steps.
fn sequences(episode_starts: &[f32], n_envs: usize, bptt_len: usize) -> Vec<Sequence> {
    let steps = episode_starts.len() / n_envs;
    let mut out = Vec::new();
    for env in 0..n_envs {
        let mut start = 0;
        for t in 1..=steps {
            let cut = t == steps || episode_starts[t * n_envs + env] == 1.0 || (bptt_len > 0 && t - start == bptt_len);
            if cut {
                out.push(Sequence { env, start, len: t - start });
                start = t;
            }
        }
    }
    out
}

/// Minibatches of whole sequences (or episodes), each holding about `batch_size` steps:
/// a sequence is never split, so its LSTM state runs through it.
fn minibatches<T: Copy>(items: &[T], steps: impl Fn(&T) -> usize, batch_size: usize) -> Vec<Vec<T>> {
    let mut batches: Vec<Vec<T>> = vec![Vec::new()];
    let mut filled = 0;
    for item in items {
        if filled >= batch_size {
            batches.push(Vec::new());
            filled = 0;
        }
        batches.last_mut().expect("non-empty").push(*item);
        filled += steps(item);
    }
    batches
}

/// A piece of a demonstrated episode for behaviour cloning: its `index`-th, `len` steps
/// from step `offset`, from the carried state or (`cleared`) from a cleared one.
#[derive(Clone, Copy, Debug)]
struct Piece {
    episode: usize,
    index: usize,
    offset: usize,
    len: usize,
    cleared: bool,
}

/// Expert episodes for behaviour cloning: observations as recorded, actions, and each
/// episode as (first row, length).
struct ExpertEpisodes {
    obs: Vec<f32>,
    actions: Vec<f32>,
    episodes: Vec<(usize, usize)>,
}

impl ExpertEpisodes {
    fn new(obs: &[f32], actions: &[f32], dones: &[bool], d: usize, a: usize) -> Result<Self, TrainError> {
        let rows = obs.len() / d;
        if rows == 0 || obs.len() != rows * d || actions.len() != rows * a || dones.len() != rows {
            return Err(ConfigError::new("demonstrations", format!("{} observation, {} action and {} done values do not make transitions of {d} and {a}", obs.len(), actions.len(), dones.len())).into());
        }
        // A last episode without its `done` counts too.
        let mut episodes = Vec::new();
        let mut start = 0;
        for (i, done) in dones.iter().enumerate() {
            if *done || i + 1 == rows {
                episodes.push((start, i + 1 - start));
                start = i + 1;
            }
        }
        Ok(Self { obs: obs.to_vec(), actions: actions.to_vec(), episodes })
    }

    /// Every episode cut every `cut` steps (0: whole), from the carried state.
    fn pieces(&self, cut: usize) -> Vec<Piece> {
        self.episodes
            .iter()
            .enumerate()
            .flat_map(|(episode, &(_, len))| {
                let every = if cut == 0 { len } else { cut };
                (0..len.div_ceil(every)).map(move |k| Piece { episode, index: k, offset: k * every, len: every.min(len - k * every), cleared: false })
            })
            .collect()
    }
}

/// A cloning loss kept beside PPO's in every update ([`RecurrentPpo::keep_behaviour_cloning`]).
struct KeptCloning {
    experts: ExpertEpisodes,
    /// Every piece of every episode, from a cleared state.
    pieces: Vec<Piece>,
    coef: f32,
}

struct Cursor {
    episodes: EpisodeCursor,
    state: RecurrentState,
}

pub struct RecurrentPpo {
    pub config: RecurrentPpoConfig,
    observation_space: Space,
    action_space: Space,
    pub net: RecurrentActorCriticConfig,
    pub model: RecurrentActorCritic,
    optimizer: ModuleOptimizer,
    pub obs_norm: Option<ObsNormalizer>,
    collector: RecurrentRolloutCollector,
    kept_cloning: Option<KeptCloning>,
    rng: ChaCha8Rng,
    pub timesteps: u64,
    pub updates: u64,
    pub total_timesteps: u64,
}

fn state_rows(s: &LstmState) -> (Vec<f32>, Vec<f32>) {
    (values(s.hidden.clone()), values(s.cell.clone()))
}

impl RecurrentPpo {
    pub fn new(config: RecurrentPpoConfig, obs_space: &Space, act_space: &Space, seed: u64) -> Result<Self, TrainError> {
        config.validate()?;
        let head = ActionHead::for_space(act_space, "recurrent PPO")?.masking(config.ppo.mask_actions).map_err(|e| ConfigError::new(format!("ppo.{}", e.key), e.reason))?;
        let obs_dim = match obs_space {
            Space::Box { low, .. } => low.len(),
            other => return Err(TrainError::UnsupportedSpace { which: "observation", space: other.to_string(), algorithm: "recurrent PPO" }),
        };
        let p = &config.ppo;
        let net = RecurrentActorCriticConfig {
            obs_dim,
            head,
            lstm_hidden: config.lstm_hidden_size,
            pi: p.pi.clone(),
            vf: p.vf.clone(),
            activation: p.activation,
            ortho_init: p.ortho_init,
            log_std_init: p.log_std_init,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let model = net.init(&train_device(), &mut rng);
        Ok(Self {
            optimizer: AdamConfig::new().with_epsilon(p.adam_eps).init(),
            obs_norm: p.normalize_obs.then(|| ObsNormalizer::new(obs_dim)),
            collector: RecurrentRolloutCollector::new(p.n_steps, p.gamma, p.normalize_reward.then(|| RewardScaler::new(p.n_envs, p.gamma as f64))),
            observation_space: obs_space.clone(),
            action_space: act_space.clone(),
            config,
            net,
            model,
            kept_cloning: None,
            rng,
            timesteps: 0,
            updates: 0,
            total_timesteps: 1,
        })
    }

    /// Run the policy for `n_steps` in every environment, carrying the LSTM state.
    pub fn collect<E: Env>(&mut self, env: &mut VecEnv<E>, seed: u64) -> Result<RecurrentRollout, TrainError> {
        let n = self.config.ppo.n_envs;
        if env.num_envs() != n {
            return Err(ConfigError::new("ppo.n_envs", format!("is {n} but the vectorised environment has {}", env.num_envs())).into());
        }
        let policy = self.model.valid();
        let data = self.collector.collect(env, seed, &policy, &self.net.head, ObsNorm::training(&mut self.obs_norm), &mut self.rng, |_| {})?;
        self.timesteps += (n * self.config.ppo.n_steps) as u64;
        Ok(data)
    }

    /// One recurrent-PPO update.
    pub fn update(&mut self, data: &RecurrentRollout) -> Result<PpoStats, TrainError> {
        let p = self.config.ppo.clone();
        let r = &data.rollout;
        let (advantages, returns) = r.advantages(p.gamma, p.gae_lambda);
        let progress = 1.0 - self.timesteps as f64 / self.total_timesteps.max(1) as f64;
        let lr = p.lr_schedule.value(p.learning_rate, progress);
        let clip = p.clip_range_schedule.value(p.clip_range as f64, progress) as f32;
        let (n, obs_dim, act_dim, h) = (r.n_envs, r.obs_dim, r.act_dim, self.net.lstm_hidden);
        let device = train_device();
        let mut seqs = sequences(&r.episode_starts, n, self.config.bptt_len);
        let mut stats = PpoStats { update: self.updates + 1, learning_rate: lr, ..PpoStats::default() };
        let mut acc = Accumulator::default();
        // The experts' observations under this update's normalisation, as the policy sees them.
        let expert_obs = self.kept_cloning.as_ref().map(|k| {
            let mut o = k.experts.obs.clone();
            if let Some(norm) = &self.obs_norm {
                norm.normalize(&mut o);
            }
            o
        });
        'epochs: for epoch in 0..p.n_epochs {
            seqs.shuffle(&mut self.rng);
            let batches = minibatches(&seqs, |s| s.len, p.batch_size);
            for batch in &batches {
                let behaviour_cloning = match (&self.kept_cloning, &expert_obs) {
                    (Some(k), Some(o)) => {
                        let steps: usize = batch.iter().map(|s| s.len).sum();
                        let mut pieces = Vec::new();
                        let mut filled = 0;
                        while filled < steps {
                            let piece = k.pieces[self.rng.random_range(0..k.pieces.len())];
                            filled += piece.len;
                            pieces.push(piece);
                        }
                        let (loss, _) = self.cloning_loss(o, &k.experts, &pieces, LstmState::zeros(pieces.len(), h, &device));
                        Some(loss.mul_scalar(k.coef))
                    }
                    _ => None,
                };
                let s_count = batch.len();
                let max_len = batch.iter().map(|s| s.len).max().unwrap_or(0);
                let entry = |s: &Sequence, t: usize| (s.start + t) * n + s.env;
                // Initial states of every sequence, as collected.
                let init = |k: usize| -> Tensor<2> {
                    let rows: Vec<f32> = batch.iter().flat_map(|s| data.states[k][entry(s, 0) * h..(entry(s, 0) + 1) * h].iter().copied()).collect();
                    matrix(&rows, s_count, h, &device)
                };
                let state = RecurrentState {
                    actor: LstmState { hidden: init(0), cell: init(1) },
                    critic: LstmState { hidden: init(2), cell: init(3) },
                };
                // Time-major flattened inputs and targets; padded steps carry mask 0.
                let (mut obs, mut starts) = (Vec::with_capacity(max_len * s_count * obs_dim), Vec::with_capacity(max_len * s_count));
                let (mut mask, mut acts, mut old_lp, mut adv, mut ret, mut old_v) = (vec![], vec![], vec![], vec![], vec![], vec![]);
                for t in 0..max_len {
                    for s in batch {
                        let live = t < s.len;
                        let i = entry(s, t.min(s.len - 1));
                        obs.extend_from_slice(&r.obs[i * obs_dim..(i + 1) * obs_dim]);
                        // Only a sequence's first step can be an episode start (sequences are
                        // cut there); the stored state already precedes it.
                        starts.push(if t == 0 { r.episode_starts[i] } else { 0.0 });
                        mask.push(if live { 1.0 } else { 0.0 });
                        acts.extend_from_slice(&r.actions[i * act_dim..(i + 1) * act_dim]);
                        old_lp.push(r.log_probs[i]);
                        adv.push(advantages[i]);
                        ret.push(returns[i]);
                        old_v.push(r.values[i]);
                    }
                }
                let (out, value) = self.model.sequence(matrix(&obs, max_len * s_count, obs_dim, &device), max_len, state, vector(&starts, &device));
                let log_std = self.model.log_std.as_ref().map(|p| p.val());
                // Padded steps repeat a sequence's last step, its mask too.
                let rows = (0..max_len).flat_map(|t| batch.iter().map(move |s| entry(s, t.min(s.len - 1))));
                let masks = r.masks_of(rows, &self.net.head)?;
                let (log_prob, entropy) = self.net.head.log_prob_entropy(out, log_std, &acts, masks.as_deref());
                let mb = Minibatch { log_prob, entropy, value, old_log_prob: old_lp, old_value: old_v, returns: ret, advantages: adv, mask: Some(mask), behaviour_cloning };
                if optimize_minibatch(&mut self.model, &mut self.optimizer, mb, &p, clip, lr, &mut acc, stats.update)? == KlStop::Stop {
                    stats.epochs = epoch;
                    break 'epochs;
                }
            }
            stats.epochs = epoch + 1;
        }
        acc.write(&mut stats);
        stats.explained_variance = explained_variance(&r.values, &returns);
        stats.timesteps = self.timesteps;
        stats.episode_return = r.mean_episode_return();
        self.updates += 1;
        Ok(stats)
    }

    /// Behaviour cloning before training: `epochs` passes of Adam on −log π(a|s) of the
    /// experts' actions, the LSTM carried through each demonstrated episode (`dones` end
    /// them) from a cleared state, as the policy acts. Episodes are cut every `bptt_len`
    /// steps, as the update cuts rollouts (0: whole episodes); each piece starts from the
    /// state the current policy reaches there, so what is remembered across a cut is
    /// carried though its gradient is truncated. `from_cleared_states` trains every piece
    /// a second time from a cleared state, for environments that start episodes anywhere
    /// along the demonstrations (PILOT's starts are any expert state) — the clone must then
    /// act from there without memory too. Returns the last epoch's mean loss.
    pub fn pretrain_behaviour_cloning(&mut self, obs: &[f32], actions: &[f32], dones: &[bool], epochs: usize, from_cleared_states: bool) -> Result<f32, TrainError> {
        let h = self.net.lstm_hidden;
        let experts = ExpertEpisodes::new(obs, actions, dones, self.net.obs_dim, self.net.head.action_dim())?;
        let mut o = obs.to_vec();
        if let Some(norm) = &mut self.obs_norm {
            norm.stats.update(obs);
            norm.normalize(&mut o);
        }
        let cut = self.config.bptt_len;
        let mut pieces = experts.pieces(cut);
        if from_cleared_states {
            let again: Vec<Piece> = pieces.iter().filter(|p| p.offset > 0).map(|p| Piece { cleared: true, ..*p }).collect();
            pieces.extend(again);
        }
        let device = train_device();
        let p = self.config.ppo.clone();
        let mut adam = AdamConfig::new().with_epsilon(p.adam_eps).init();
        let mut last = f32::NAN;
        for _ in 0..epochs {
            let carried = self.carried_actor_states(&o, &experts.episodes, if cut == 0 { usize::MAX } else { cut });
            pieces.shuffle(&mut self.rng);
            let batches = minibatches(&pieces, |piece| piece.len, p.batch_size);
            let (mut sum, mut n) = (0.0, 0);
            for batch in &batches {
                let (hidden, cell): (Vec<f32>, Vec<f32>) = batch.iter().fold((Vec::new(), Vec::new()), |(mut hs, mut cs), piece| {
                    let (ph, pc) = &carried[piece.episode][piece.index];
                    hs.extend_from_slice(ph);
                    cs.extend_from_slice(pc);
                    (hs, cs)
                });
                let state = LstmState { hidden: matrix(&hidden, batch.len(), h, &device), cell: matrix(&cell, batch.len(), h, &device) };
                let (loss, live) = self.cloning_loss(&o, &experts, batch, state);
                let value = scalar(loss.clone().detach());
                if !value.is_finite() {
                    return Err(TrainError::NonFinite { what: "behaviour-cloning loss", value, update: 0 });
                }
                let grads = GradientsParams::from_grads(loss.backward(), &self.model);
                let (grads, _) = clip_grad_norm(&self.model, grads, p.max_grad_norm);
                self.model = adam.step(p.learning_rate, self.model.clone(), grads);
                sum += value * live;
                n += live as usize;
            }
            last = sum / n as f32;
        }
        Ok(last)
    }

    /// Keep a cloning loss on the experts' episodes in every update from now on, weighted
    /// `coef` beside PPO's: each minibatch adds −log π(a|s) over as many expert steps as
    /// it holds, in pieces of `bptt_len` steps from a cleared LSTM state (the states that
    /// start episodes anywhere along the demonstrations). DAPG's augmented policy gradient
    /// (Rajeswaran et al. 2018) with a constant weight: RL alone drifts off what the clone
    /// does at starts off the data.
    pub fn keep_behaviour_cloning(&mut self, obs: &[f32], actions: &[f32], dones: &[bool], coef: f32) -> Result<(), TrainError> {
        if !(coef.is_finite() && coef > 0.0) {
            return Err(ConfigError::new("behaviour_cloning.keep_coef", format!("is {coef}; it must be a positive number")).into());
        }
        let experts = ExpertEpisodes::new(obs, actions, dones, self.net.obs_dim, self.net.head.action_dim())?;
        let pieces = experts.pieces(self.config.bptt_len).into_iter().map(|p| Piece { cleared: true, ..p }).collect();
        self.kept_cloning = Some(KeptCloning { experts, pieces, coef });
        Ok(())
    }

    /// The masked mean of −log π(a|s) over `batch`'s expert steps (observations `o`,
    /// normalised as the policy sees them), each piece from its row of `state`; and the
    /// number of live steps.
    fn cloning_loss(&self, o: &[f32], experts: &ExpertEpisodes, batch: &[Piece], state: LstmState) -> (Tensor<1>, f32) {
        let (d, a) = (self.net.obs_dim, self.net.head.action_dim());
        let device = train_device();
        let max_len = batch.iter().map(|piece| piece.len).max().unwrap_or(0);
        // Time-major; steps past a piece's end repeat its last and are masked out.
        let (mut x, mut acts, mut mask, mut starts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for t in 0..max_len {
            for piece in batch {
                let i = experts.episodes[piece.episode].0 + piece.offset + t.min(piece.len - 1);
                x.extend_from_slice(&o[i * d..(i + 1) * d]);
                acts.extend_from_slice(&experts.actions[i * a..(i + 1) * a]);
                mask.push(if t < piece.len { 1.0 } else { 0.0 });
                // An episode start clears the carried state before its first step.
                starts.push(if t == 0 && (piece.offset == 0 || piece.cleared) { 1.0 } else { 0.0 });
            }
        }
        let out = self.model.actor_sequence(matrix(&x, max_len * batch.len(), d, &device), max_len, state, vector(&starts, &device));
        let log_std = self.model.log_std.as_ref().map(|p| p.val());
        // Unmasked, as in `Ppo::pretrain_behaviour_cloning`: the experts' states carry no masks.
        let (log_prob, _) = self.net.head.log_prob_entropy(out, log_std, &acts, None);
        let live: f32 = mask.iter().sum();
        ((log_prob * vector(&mask, &device)).sum().neg() / live, live)
    }

    /// The actor's LSTM (hidden, cell) rows at steps 0, `every`, 2·`every`, … of each
    /// episode, the current policy run through them from a cleared state without
    /// gradients.
    fn carried_actor_states(&self, obs: &[f32], episodes: &[(usize, usize)], every: usize) -> Vec<Vec<(Vec<f32>, Vec<f32>)>> {
        let (d, h) = (self.net.obs_dim, self.net.lstm_hidden);
        let policy = self.model.valid();
        let device = policy.device();
        let b = episodes.len();
        let longest = episodes.iter().map(|e| e.1).max().unwrap_or(0);
        // No step is needed past the last piece's start.
        let last_start = longest.saturating_sub(1) / every * every;
        let mut state = LstmState::zeros(b, h, &device);
        let mut out = vec![Vec::new(); b];
        let no_starts = vector(&vec![0.0; b], &device);
        for t in 0..=last_start {
            if t % every == 0 {
                let (hidden, cell) = (values(state.hidden.clone()), values(state.cell.clone()));
                for (e, _) in episodes.iter().enumerate().filter(|(_, ep)| t < ep.1) {
                    out[e].push((hidden[e * h..(e + 1) * h].to_vec(), cell[e * h..(e + 1) * h].to_vec()));
                }
            }
            if t == last_start {
                break;
            }
            let x: Vec<f32> = episodes.iter().flat_map(|&(first, len)| obs[(first + t.min(len - 1)) * d..(first + t.min(len - 1) + 1) * d].iter().copied()).collect();
            state = policy.actor_lstm.step(matrix(&x, b, d, &device), state, no_starts.clone());
        }
        out
    }

    pub fn learn<E: Env>(&mut self, env: &mut VecEnv<E>, total_timesteps: u64, seed: u64, mut on_update: impl FnMut(&Self, &PpoStats)) -> Result<(), TrainError> {
        self.total_timesteps = total_timesteps;
        while self.timesteps < total_timesteps {
            let data = self.collect(env, seed)?;
            let stats = self.update(&data)?;
            on_update(self, &stats);
        }
        Ok(())
    }

    /// Continue from a stored policy of this configuration, as [`Ppo::restore_policy`](crate::ppo::Ppo::restore_policy)
    /// does: network, observation statistics and step count; Adam starts afresh.
    pub fn restore_policy(&mut self, policy: &Policy) -> Result<(), CheckpointError> {
        let spec = NetworkSpec::RecurrentActorCritic(self.net.clone());
        self.model = policy.weights_for(&self.observation_space, &self.action_space, &spec, self.model.clone())?;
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
        Ok(crate::training_state::load_adam_state(dir, self.model.clone(), &AdamConfig::new().with_epsilon(self.config.ppo.adam_eps), policy_version)?.map(|s| {
            (self.model, self.optimizer, self.rng, self.updates) = (s.model, s.optimizer, s.rng, s.updates);
        }))
    }

    pub fn policy(&self) -> Result<Policy, CheckpointError> {
        let spec = NetworkSpec::RecurrentActorCritic(self.net.clone());
        let meta = Policy::meta("recurrent_ppo", &self.observation_space, &self.action_space, spec, self.obs_norm.clone(), self.timesteps, self.updates);
        Policy::from_module(meta, self.model.valid())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replayed_states_are_the_collected_ones() {
        use glidepath_actor::env::CartPole;
        // A short rollout with episode ends inside it, taken after a first one so that it
        // starts from a non-zero LSTM state, as an actor's later rollouts do.
        let config = RecurrentPpoConfig { ppo: PpoConfig { n_envs: 3, n_steps: 40, batch_size: 60, ..RecurrentPpoConfig::cartpole_no_velocity().ppo }, ..RecurrentPpoConfig::cartpole_no_velocity() };
        let mut algo = RecurrentPpo::new(config, CartPole::velocity_masked().observation_space(), CartPole::velocity_masked().action_space(), 3).unwrap();
        let mut env = VecEnv::new((0..3).map(|_| CartPole::velocity_masked()).collect()).unwrap();
        algo.collect(&mut env, 5).unwrap();
        let data = algo.collect(&mut env, 5).unwrap();
        assert!(data.rollout.episode_starts[3..].contains(&1.0), "an episode starts inside the rollout");
        let initial = data.initial_states();
        assert!(initial.iter().any(|v| *v != 0.0));
        let replayed = RecurrentRollout::replay(data.rollout.clone(), &initial, &algo.model.valid()).unwrap();
        for k in 0..4 {
            let err = replayed.states[k].iter().zip(&data.states[k]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(replayed.states[k].len() == data.states[k].len() && err < 1e-5, "state {k}: max difference {err}");
        }
        let refused = RecurrentRollout::replay(data.rollout.clone(), &initial[1..], &algo.model.valid());
        assert!(matches!(refused, Err(TrainError::Rollout { what: "initial LSTM state", .. })), "a wrong state count is refused");
    }

    #[test]
    fn behaviour_cloning_remembers_a_cue_seen_only_at_an_episodes_start() {
        // The experts' action is the sign of a cue shown at the first step only: after it
        // a clone without memory can only guess (half the steps wrong). Whole episodes,
        // and episodes cut every 3 steps: there the last piece's steps know the cue only
        // through the state carried into the piece (ln 2 on 5 of 8 steps without it).
        for bptt_len in [0, 3] {
            remembers_a_cue(bptt_len, false);
        }
        // Pieces trained from a cleared state as well: those past the cue cannot know it
        // (ln 2 on 5 of 13 steps: a loss ≈ 0.27), yet from the episode's start it is still
        // remembered.
        remembers_a_cue(3, true);
    }

    fn remembers_a_cue(bptt_len: usize, from_cleared_states: bool) {
        let (obs_space, act_space) = (Space::Box { low: vec![-1.0; 2], high: vec![1.0; 2] }, Space::Discrete { n: 2 });
        let config = RecurrentPpoConfig {
            ppo: PpoConfig { batch_size: 96, learning_rate: 3e-3, normalize_obs: false, pi: vec![16], vf: vec![16], ..PpoConfig::default() },
            lstm_hidden_size: 16,
            bptt_len,
        };
        let mut bc = RecurrentPpo::new(config, &obs_space, &act_space, 7).unwrap();
        let len = 8;
        let (mut obs, mut actions, mut dones) = (vec![], vec![], vec![]);
        for e in 0..32 {
            let cue = if e % 2 == 0 { 1.0 } else { -1.0 };
            for t in 0..len {
                obs.extend([if t == 0 { cue } else { 0.0 }, t as f32 / len as f32]);
                actions.push(if cue > 0.0 { 1.0 } else { 0.0 });
                dones.push(t + 1 == len);
            }
        }
        let loss = bc.pretrain_behaviour_cloning(&obs, &actions, &dones, 30, from_cleared_states).unwrap();
        if from_cleared_states {
            assert!(loss > 0.2, "bptt_len {bptt_len}: pieces from a cleared state are trained too: loss {loss}");
        } else {
            assert!(loss < 0.1, "bptt_len {bptt_len}: the cue is remembered: loss {loss} (ln 2 = 0.69 without memory)");
        }
        // The policy acting step by step from a cleared state takes the cue's action at the
        // last step, where only memory can tell.
        let model = bc.model.valid();
        let dev = model.device();
        let two = |e: usize| obs[e * len * 2..(e + 1) * len * 2].to_vec();
        let x: Vec<f32> = (0..len).flat_map(|t| [two(0), two(1)].into_iter().flat_map(move |o| o[t * 2..t * 2 + 2].to_vec())).collect();
        let starts: Vec<f32> = (0..len).flat_map(|t| [if t == 0 { 1.0 } else { 0.0 }; 2]).collect();
        let (out, _) = model.sequence(matrix(&x, len * 2, 2, &dev), len, model.initial_state(2), vector(&starts, &dev));
        let logits = values(out);
        let last = &logits[(len - 1) * 2 * 2..];
        assert!(last[1] > last[0] && last[2] > last[3], "bptt_len {bptt_len}: cue +1 takes action 1, cue −1 action 0: {last:?}");
        // Bad input is named, not a panic.
        assert!(bc.pretrain_behaviour_cloning(&obs[1..], &actions, &dones, 1, false).is_err());
    }

    #[test]
    fn a_masked_lstm_policy_updates_under_the_masks_it_acted_with() {
        use crate::rollout::masked_env::AlternatingMask;
        let probe = AlternatingMask::new();
        let (obs, act) = (probe.observation_space().clone(), probe.action_space().clone());
        let ppo = PpoConfig { n_envs: 2, n_steps: 32, batch_size: 16, n_epochs: 1, learning_rate: 1e-9, mask_actions: true, ..PpoConfig::default() };
        let mut algo = RecurrentPpo::new(RecurrentPpoConfig { ppo, lstm_hidden_size: 8, bptt_len: 5 }, &obs, &act, 3).unwrap();
        let mut env = VecEnv::new(vec![AlternatingMask::new(), AlternatingMask::new()]).unwrap();
        let data = algo.collect(&mut env, 1).expect("only allowed actions are taken");
        assert_eq!(data.rollout.action_masks.len(), data.rollout.len() * 4);
        // Sequences of 5 in episodes of 8 pad the minibatches: padded steps must not shift
        // the masks of the live ones.
        let stats = algo.update(&data).unwrap();
        assert!(stats.approx_kl.abs() < 1e-4 && stats.clip_fraction == 0.0, "kl {} clip {}", stats.approx_kl, stats.clip_fraction);
        assert!((stats.entropy - std::f32::consts::LN_2).abs() < 0.05, "entropy {}", stats.entropy);
        assert!(algo.policy().unwrap().masks_actions());
    }

    #[test]
    fn a_kept_cloning_loss_holds_the_experts_action_that_ppo_alone_unlearns() {
        use glidepath_actor::env::CartPole;
        // The experts always push left: their episodes fall within a dozen steps, so PPO on
        // CartPole's reward moves the clone away from them. With the cloning loss kept
        // beside PPO's, the policy still pushes left on the experts' states.
        let (obs, act) = (CartPole::velocity_masked().observation_space().clone(), CartPole::velocity_masked().action_space().clone());
        let (demos, _) = crate::demonstrations::record(&mut CartPole::velocity_masked(), 20, 11, |_, _| vec![0.0]).unwrap();
        let config = RecurrentPpoConfig { lstm_hidden_size: 16, bptt_len: 8, ..RecurrentPpoConfig::cartpole_no_velocity() };
        let expert_nll = |algo: &RecurrentPpo| {
            let experts = ExpertEpisodes::new(&demos.obs, &demos.actions, &demos.dones, 2, 1).unwrap();
            let mut o = demos.obs.clone();
            if let Some(norm) = &algo.obs_norm {
                norm.normalize(&mut o);
            }
            let pieces: Vec<Piece> = experts.pieces(1).into_iter().map(|p| Piece { cleared: true, ..p }).collect();
            scalar(algo.cloning_loss(&o, &experts, &pieces, LstmState::zeros(pieces.len(), 16, &train_device())).0)
        };
        let train = |coef: Option<f32>| {
            let mut algo = RecurrentPpo::new(config.clone(), &obs, &act, 4).unwrap();
            algo.total_timesteps = 100_000;
            algo.pretrain_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, 80, true).unwrap();
            assert!(expert_nll(&algo) < 0.2, "the clone pushes left: −log π = {}", expert_nll(&algo));
            if let Some(coef) = coef {
                algo.keep_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, coef).unwrap();
            }
            let mut env = VecEnv::new((0..8).map(|_| CartPole::velocity_masked()).collect()).unwrap();
            let mut bc_loss = 0.0;
            for _ in 0..15 {
                let data = algo.collect(&mut env, 2).unwrap();
                bc_loss = algo.update(&data).unwrap().behaviour_cloning_loss;
            }
            (expert_nll(&algo), bc_loss)
        };
        let (alone, none) = train(None);
        let (kept, weighted) = train(Some(1.0));
        assert!(alone > 0.3, "PPO alone moves off the experts' action: −log π = {alone}");
        assert!(kept < 0.15, "the kept loss holds it: −log π = {kept} (PPO alone: {alone})");
        assert!(none == 0.0 && weighted > 0.0, "the weighted cloning loss is reported: {none}, {weighted}");
        let mut algo = RecurrentPpo::new(config, &obs, &act, 4).unwrap();
        for bad in [0.0, -1.0, f32::NAN] {
            let e = algo.keep_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, bad).unwrap_err().to_string();
            assert!(e.contains("keep_coef"), "{e}");
        }
        assert!(algo.keep_behaviour_cloning(&demos.obs[1..], &demos.actions, &demos.dones, 1.0).is_err());
    }

    #[test]
    fn a_restored_policy_acts_as_the_stored_one() {
        use glidepath_actor::env::CartPole;
        let (obs, act) = (CartPole::velocity_masked().observation_space().clone(), CartPole::velocity_masked().action_space().clone());
        let mut trained = RecurrentPpo::new(RecurrentPpoConfig::cartpole_no_velocity(), &obs, &act, 1).unwrap();
        let mut env = VecEnv::new((0..8).map(|_| CartPole::velocity_masked()).collect()).unwrap();
        let data = trained.collect(&mut env, 0).unwrap();
        trained.update(&data).unwrap();
        let stored = trained.policy().unwrap();
        let mut fresh = RecurrentPpo::new(RecurrentPpoConfig::cartpole_no_velocity(), &obs, &act, 2).unwrap();
        fresh.restore_policy(&stored).unwrap();
        assert_eq!(fresh.timesteps, trained.timesteps);
        assert_eq!(fresh.policy().unwrap().tensors(), stored.tensors());
        let other = RecurrentPpoConfig { lstm_hidden_size: 8, ..RecurrentPpoConfig::cartpole_no_velocity() };
        assert!(RecurrentPpo::new(other, &obs, &act, 2).unwrap().restore_policy(&stored).is_err(), "another network is refused");
    }

    #[test]
    fn a_restored_learner_with_its_optimizer_state_takes_the_original_next_update() {
        use glidepath_actor::env::CartPole;
        let (obs, act) = (CartPole::velocity_masked().observation_space().clone(), CartPole::velocity_masked().action_space().clone());
        let config = RecurrentPpoConfig { lstm_hidden_size: 8, ppo: PpoConfig { n_envs: 2, n_steps: 16, batch_size: 16, n_epochs: 2, ..RecurrentPpoConfig::cartpole_no_velocity().ppo }, ..RecurrentPpoConfig::cartpole_no_velocity() };
        let mut original = RecurrentPpo::new(config.clone(), &obs, &act, 1).unwrap();
        // The preset's learning rate decays to 0 over the budget, as the service sets it.
        original.total_timesteps = 10_000;
        let mut env = VecEnv::new((0..2).map(|_| CartPole::velocity_masked()).collect()).unwrap();
        for _ in 0..2 {
            let data = original.collect(&mut env, 3).unwrap();
            original.update(&data).unwrap();
        }
        // Collected before the save: acting draws from the random stream too.
        let next = original.collect(&mut env, 3).unwrap();
        let dir = std::env::temp_dir().join(format!("glidepath-rppo-optim-{}", std::process::id()));
        let published = original.policy().unwrap();
        original.save_optimizer_state(&dir, 7).unwrap();
        let mut restored = RecurrentPpo::new(config.clone(), &obs, &act, 2).unwrap();
        restored.restore_policy(&published).unwrap();
        assert_eq!(restored.load_optimizer_state(&dir, 8).unwrap(), Err(7), "another version's moments are not taken");
        let mut afresh = RecurrentPpo::new(config, &obs, &act, 2).unwrap();
        afresh.restore_policy(&published).unwrap();
        restored.load_optimizer_state(&dir, 7).unwrap().expect("version 7's state");
        assert_eq!(restored.updates, original.updates);
        for learner in [&mut original, &mut restored, &mut afresh] {
            learner.total_timesteps = 10_000;
            learner.update(&next).unwrap();
        }
        let hash = |p: &RecurrentPpo| p.policy().unwrap().meta.weights_sha256;
        assert_eq!(hash(&restored), hash(&original), "the restored learner's update differs");
        assert_ne!(hash(&afresh), hash(&original), "Adam afresh took the same step: the test shows nothing");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn sequences_cut_at_episode_starts_and_bptt_length() {
        // Two environments, five steps; env 0 starts an episode at t = 2, env 1 never.
        let starts = [1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let s = sequences(&starts, 2, 0);
        assert_eq!(s, vec![Sequence { env: 0, start: 0, len: 2 }, Sequence { env: 0, start: 2, len: 3 }, Sequence { env: 1, start: 0, len: 5 }]);
        let s = sequences(&starts, 2, 2);
        assert_eq!(s.iter().filter(|q| q.env == 1).map(|q| q.len).collect::<Vec<_>>(), vec![2, 2, 1]);
        assert_eq!(s.iter().map(|q| q.len).sum::<usize>(), 10, "every step is in exactly one sequence");
    }
}
