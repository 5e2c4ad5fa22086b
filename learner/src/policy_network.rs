//! What PPO asks of its actor-critic, so that one collector, one update and one
//! behaviour cloning serve the feed-forward and the LSTM policy. The feed-forward network
//! is the stateless case of the recurrent one: its state has no parts, every step is a
//! training sequence of its own, and episode starts change nothing.

use burn::module::Module;
use rand::Rng;

use crate::checkpoint::{CheckpointError, CheckpointMeta, NetworkSpec, Policy};
use crate::networks::{ActionHead, ActorCritic, ActorCriticConfig, RecurrentActorCritic, RecurrentActorCriticConfig, RecurrentState};
use crate::nn::{Device, LstmState, Tensor, matrix, values, vector};

/// A state as rows: each part (the LSTM's hidden and cell, of the actor then of the
/// critic) as `[batch × width]` values, row-major.
pub type StateParts = Vec<Vec<f32>>;

/// One training sequence: environment `env`, steps `start .. start + len` of a rollout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sequence {
    pub env: usize,
    pub start: usize,
    pub len: usize,
}

/// An actor-critic PPO trains.
pub trait PolicyNetwork: Module + Clone + Send + 'static {
    /// The network's configuration, as checkpoints record it.
    type Spec: Clone + std::fmt::Debug + PartialEq;
    /// What a batch of environments carries from one step to the next.
    type State: Clone;
    /// The algorithm its checkpoints name.
    const ALGORITHM: &'static str;
    /// How many [`StateParts`] a state has (0 without memory).
    const STATE_PARTS: usize;

    fn init(spec: &Self::Spec, device: &Device, rng: &mut impl Rng) -> Self;
    fn network_spec(spec: &Self::Spec) -> NetworkSpec;
    fn head(spec: &Self::Spec) -> &ActionHead;
    fn obs_dim(spec: &Self::Spec) -> usize;
    /// Values per row of each state part.
    fn state_width(spec: &Self::Spec) -> usize;
    /// This network (without its autodiff graph) as the policy `meta` describes.
    fn into_policy(self, meta: CheckpointMeta) -> Result<Policy, CheckpointError>;

    fn device(&self) -> Device;
    fn log_std(&self) -> Option<Tensor<1>>;
    /// The state of `batch` environments before their first step.
    fn initial_state(&self, batch: usize) -> Self::State;
    /// One step of a batch: actor outputs, values, next state. `episode_start` (1.0 at an
    /// episode's first step) clears the state first.
    fn step(&self, obs: Tensor<2>, state: Self::State, episode_start: &[f32]) -> (Tensor<2>, Tensor<1>, Self::State);
    fn state_parts(state: &Self::State) -> StateParts;
    fn state_from_parts(&self, parts: &[Vec<f32>], batch: usize) -> Self::State;
    /// A batch of time-major sequences (`obs` row t·S + s is step t of sequence s), each
    /// from its row of `state`: actor outputs and values of every row.
    fn sequence(&self, obs: Tensor<2>, steps: usize, state: Self::State, episode_start: &[f32]) -> (Tensor<2>, Tensor<1>);
    /// The actor's outputs alone over time-major sequences, from the actor's state parts
    /// (`None`: cleared) — what behaviour cloning trains.
    fn actor_sequence(&self, obs: Tensor<2>, steps: usize, actor_state: Option<&[Vec<f32>]>, episode_start: &[f32]) -> Tensor<2>;
    /// The actor's state parts at steps 0, `every`, 2·`every`, … of each episode
    /// (first row, length) of `obs` (rows of `obs_dim`), stepped from a cleared state
    /// without gradients.
    fn actor_states_along(&self, obs: &[f32], obs_dim: usize, episodes: &[(usize, usize)], every: usize) -> Vec<Vec<StateParts>>;
    /// A rollout's training sequences (`episode_starts` time-major over `n_envs`).
    fn sequences(episode_starts: &[f32], n_envs: usize, bptt_len: usize) -> Vec<Sequence>;
    /// How many steps a piece of a demonstrated episode has for behaviour cloning.
    fn cloning_cut(bptt_len: usize) -> usize;
}

impl PolicyNetwork for ActorCritic {
    type Spec = ActorCriticConfig;
    type State = ();
    const ALGORITHM: &'static str = "ppo";
    const STATE_PARTS: usize = 0;

    fn init(spec: &ActorCriticConfig, device: &Device, rng: &mut impl Rng) -> Self {
        spec.init(device, rng)
    }
    fn network_spec(spec: &ActorCriticConfig) -> NetworkSpec {
        NetworkSpec::ActorCritic(spec.clone())
    }
    fn head(spec: &ActorCriticConfig) -> &ActionHead {
        &spec.head
    }
    fn obs_dim(spec: &ActorCriticConfig) -> usize {
        spec.obs_dim
    }
    fn state_width(_: &ActorCriticConfig) -> usize {
        0
    }
    fn into_policy(self, meta: CheckpointMeta) -> Result<Policy, CheckpointError> {
        Policy::from_module(meta, self)
    }
    fn device(&self) -> Device {
        ActorCritic::device(self)
    }
    fn log_std(&self) -> Option<Tensor<1>> {
        self.log_std.as_ref().map(|p| p.val())
    }
    fn initial_state(&self, _: usize) {}
    fn step(&self, obs: Tensor<2>, _: (), _: &[f32]) -> (Tensor<2>, Tensor<1>, ()) {
        let (out, value) = self.forward(obs);
        (out, value, ())
    }
    fn state_parts(_: &()) -> StateParts {
        Vec::new()
    }
    fn state_from_parts(&self, _: &[Vec<f32>], _: usize) {}
    fn sequence(&self, obs: Tensor<2>, _: usize, _: (), _: &[f32]) -> (Tensor<2>, Tensor<1>) {
        self.forward(obs)
    }
    fn actor_sequence(&self, obs: Tensor<2>, _: usize, _: Option<&[Vec<f32>]>, _: &[f32]) -> Tensor<2> {
        self.actor_forward(obs)
    }
    fn actor_states_along(&self, _: &[f32], _: usize, episodes: &[(usize, usize)], every: usize) -> Vec<Vec<StateParts>> {
        episodes.iter().map(|&(_, len)| vec![Vec::new(); len.div_ceil(every)]).collect()
    }
    /// Every step alone, in the rollout's (time-major) order.
    fn sequences(episode_starts: &[f32], n_envs: usize, _: usize) -> Vec<Sequence> {
        (0..episode_starts.len()).map(|i| Sequence { env: i % n_envs, start: i / n_envs, len: 1 }).collect()
    }
    fn cloning_cut(_: usize) -> usize {
        1
    }
}

impl PolicyNetwork for RecurrentActorCritic {
    type Spec = RecurrentActorCriticConfig;
    type State = RecurrentState;
    const ALGORITHM: &'static str = "recurrent_ppo";
    /// Actor hidden, actor cell, critic hidden, critic cell.
    const STATE_PARTS: usize = 4;

    fn init(spec: &RecurrentActorCriticConfig, device: &Device, rng: &mut impl Rng) -> Self {
        spec.init(device, rng)
    }
    fn network_spec(spec: &RecurrentActorCriticConfig) -> NetworkSpec {
        NetworkSpec::RecurrentActorCritic(spec.clone())
    }
    fn head(spec: &RecurrentActorCriticConfig) -> &ActionHead {
        &spec.head
    }
    fn obs_dim(spec: &RecurrentActorCriticConfig) -> usize {
        spec.obs_dim
    }
    fn state_width(spec: &RecurrentActorCriticConfig) -> usize {
        spec.lstm_hidden
    }
    fn into_policy(self, meta: CheckpointMeta) -> Result<Policy, CheckpointError> {
        Policy::from_module(meta, self)
    }
    fn device(&self) -> Device {
        RecurrentActorCritic::device(self)
    }
    fn log_std(&self) -> Option<Tensor<1>> {
        self.log_std.as_ref().map(|p| p.val())
    }
    fn initial_state(&self, batch: usize) -> RecurrentState {
        RecurrentActorCritic::initial_state(self, batch)
    }
    fn step(&self, obs: Tensor<2>, state: RecurrentState, episode_start: &[f32]) -> (Tensor<2>, Tensor<1>, RecurrentState) {
        let starts = vector(episode_start, &self.device());
        RecurrentActorCritic::step(self, obs, state, starts)
    }
    fn state_parts(state: &RecurrentState) -> StateParts {
        [&state.actor.hidden, &state.actor.cell, &state.critic.hidden, &state.critic.cell].into_iter().map(|t| values(t.clone())).collect()
    }
    fn state_from_parts(&self, parts: &[Vec<f32>], batch: usize) -> RecurrentState {
        let (h, device) = (self.actor_lstm.hidden_size, self.device());
        let part = |k: usize| matrix(&parts[k], batch, h, &device);
        RecurrentState { actor: LstmState { hidden: part(0), cell: part(1) }, critic: LstmState { hidden: part(2), cell: part(3) } }
    }
    fn sequence(&self, obs: Tensor<2>, steps: usize, state: RecurrentState, episode_start: &[f32]) -> (Tensor<2>, Tensor<1>) {
        let starts = vector(episode_start, &self.device());
        RecurrentActorCritic::sequence(self, obs, steps, state, starts)
    }
    fn actor_sequence(&self, obs: Tensor<2>, steps: usize, actor_state: Option<&[Vec<f32>]>, episode_start: &[f32]) -> Tensor<2> {
        let (h, device) = (self.actor_lstm.hidden_size, self.device());
        let batch = episode_start.len() / steps.max(1);
        let state = match actor_state {
            Some(parts) => LstmState { hidden: matrix(&parts[0], batch, h, &device), cell: matrix(&parts[1], batch, h, &device) },
            None => LstmState::zeros(batch, h, &device),
        };
        RecurrentActorCritic::actor_sequence(self, obs, steps, state, vector(episode_start, &device))
    }
    fn actor_states_along(&self, obs: &[f32], d: usize, episodes: &[(usize, usize)], every: usize) -> Vec<Vec<StateParts>> {
        let (h, device) = (self.actor_lstm.hidden_size, self.device());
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
                    out[e].push(vec![hidden[e * h..(e + 1) * h].to_vec(), cell[e * h..(e + 1) * h].to_vec()]);
                }
            }
            if t == last_start {
                break;
            }
            let x: Vec<f32> = episodes.iter().flat_map(|&(first, len)| obs[(first + t.min(len - 1)) * d..(first + t.min(len - 1) + 1) * d].iter().copied()).collect();
            state = self.actor_lstm.step(matrix(&x, b, d, &device), state, no_starts.clone());
        }
        out
    }
    /// Each environment's steps cut at episode starts and every `bptt_len` steps
    /// (truncated back-propagation through time; 0: at episode starts only).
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
    fn cloning_cut(bptt_len: usize) -> usize {
        bptt_len
    }
}

/// Minibatches of whole sequences (or episodes), each holding about `batch_size` steps:
/// a sequence is never split, so its state runs through it. Sequences of one step make
/// plain chunks of `batch_size`.
pub fn minibatches<T: Copy>(items: &[T], steps: impl Fn(&T) -> usize, batch_size: usize) -> Vec<Vec<T>> {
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
