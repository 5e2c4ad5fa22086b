//! The policy and value networks of the algorithms, each with a serialisable config from
//! which a checkpoint rebuilds it.

use burn::module::{Module, Param};
use glidepath_actor::env::Space;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, TrainError};
use crate::nn::{Activation, Categorical, ImageEncoder, ImageInput, DiagGaussian, Device, Init, int_vector, matrix, LstmCell, LstmState, Mlp, MlpConfig, Tensor, vector};

/// What the actor network outputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionHead {
    /// Logits of a categorical distribution over `n` actions.
    Categorical {
        n: usize,
        /// Over the actions the environment allows at each step ([`Env::action_mask`],
        /// sb3-contrib's MaskablePPO): the others have probability 0 when acting and in
        /// the update, so whoever acts with the policy must pass the masks.
        ///
        /// [`Env::action_mask`]: glidepath_actor::env::Env::action_mask
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        masked: bool,
    },
    /// The mean of a diagonal Gaussian with a learned, state-independent log-std; samples
    /// are clipped to the box before they reach the environment (SB3's PPO).
    Gaussian { low: Vec<f32>, high: Vec<f32> },
}

impl ActionHead {
    pub fn for_space(space: &Space, algorithm: &'static str) -> Result<Self, TrainError> {
        match space {
            Space::Discrete { n } => Ok(ActionHead::Categorical { n: *n as usize, masked: false }),
            Space::Box { low, high } if low.iter().chain(high).all(|v| v.is_finite()) => {
                Ok(ActionHead::Gaussian { low: low.clone(), high: high.clone() })
            }
            other => Err(TrainError::UnsupportedSpace { which: "action", space: other.to_string(), algorithm }),
        }
    }

    /// This head over the actions the environment allows if `mask_actions`; only a
    /// categorical head has actions to mask.
    pub fn masking(self, mask_actions: bool) -> Result<Self, ConfigError> {
        match self {
            ActionHead::Categorical { n, .. } => Ok(ActionHead::Categorical { n, masked: mask_actions }),
            ActionHead::Gaussian { low, .. } if mask_actions => {
                Err(ConfigError::new("mask_actions", format!("only discrete actions can be masked; this environment's are a {}-dimensional box", low.len())))
            }
            gaussian => Ok(gaussian),
        }
    }

    /// Whether acting needs the environment's action masks.
    pub fn masked(&self) -> bool {
        matches!(self, ActionHead::Categorical { masked: true, .. })
    }

    /// Mask flags per step in this head's rollouts: `n` if it masks, else 0.
    pub fn mask_width(&self) -> usize {
        if self.masked() { self.outputs() } else { 0 }
    }

    /// Width of the actor's output layer.
    pub fn outputs(&self) -> usize {
        match self {
            ActionHead::Categorical { n, .. } => *n,
            ActionHead::Gaussian { low, .. } => low.len(),
        }
    }

    /// Draw (or, if `deterministic`, pick the mode of) one action from one row of actor
    /// output; `log_std` is the Gaussian head's (empty for categorical), `allowed` the
    /// row's action mask (a categorical head's; `None`: every action).
    pub fn sample(&self, out: &[f32], log_std: &[f32], allowed: Option<&[bool]>, deterministic: bool, rng: &mut impl Rng) -> SampledAction {
        match self {
            ActionHead::Categorical { .. } => {
                let masked;
                let out = match allowed {
                    Some(allowed) => {
                        masked = Categorical::mask_row(out, allowed);
                        &masked
                    }
                    None => out,
                };
                let i = if deterministic { Categorical::mode(out) } else { Categorical::sample(out, rng) };
                SampledAction { action: vec![i as f32], env_action: vec![i as f32], log_prob: Categorical::log_prob_of(out, i) }
            }
            ActionHead::Gaussian { low, high } => {
                let action = if deterministic { out.to_vec() } else { DiagGaussian::sample(out, log_std, rng) };
                let log_prob = DiagGaussian::log_prob_of(out, log_std, &action);
                let env_action = action.iter().zip(low.iter().zip(high)).map(|(a, (l, h))| a.clamp(*l, *h)).collect();
                SampledAction { action, env_action, log_prob }
            }
        }
    }

    /// Differentiable log π(a|s) and entropy per row of actor output, for actions as
    /// stored in rollouts (`log_std` is the Gaussian head's parameter), under the rows'
    /// action masks where `allowed` gives them (row-major, a categorical head's).
    pub fn log_prob_entropy(&self, out: Tensor<2>, log_std: Option<Tensor<1>>, actions: &[f32], allowed: Option<&[bool]>) -> (Tensor<1>, Tensor<1>) {
        let device = out.device();
        match self {
            ActionHead::Categorical { n, .. } => {
                let out = match allowed {
                    Some(allowed) => {
                        let rows = out.dims()[0];
                        out + Categorical::mask_bias(allowed, rows, *n, &device)
                    }
                    None => out,
                };
                let d = Categorical::from_logits(out);
                let a: Vec<i64> = actions.iter().map(|a| *a as i64).collect();
                (d.log_prob(int_vector(&a, &device)), d.entropy())
            }
            ActionHead::Gaussian { low, .. } => {
                let rows = actions.len() / low.len();
                let d = DiagGaussian::with_shared_log_std(out, log_std.expect("Gaussian heads have a log-std"));
                (d.log_prob(matrix(actions, rows, low.len(), &device)), d.entropy())
            }
        }
    }

    /// KL(old ‖ new) per row between two outputs of this head (TRPO's trust region);
    /// `old_*` are constants of the step, `new_*` the outputs being moved.
    pub fn kl(&self, old_out: Tensor<2>, old_log_std: Option<Tensor<1>>, out: Tensor<2>, log_std: Option<Tensor<1>>) -> Tensor<1> {
        match self {
            ActionHead::Categorical { .. } => Categorical::from_logits(old_out).kl(&Categorical::from_logits(out)),
            ActionHead::Gaussian { .. } => {
                let std = |l: Option<Tensor<1>>| l.expect("Gaussian heads have a log-std");
                DiagGaussian::with_shared_log_std(old_out, std(old_log_std)).kl(&DiagGaussian::with_shared_log_std(out, std(log_std)))
            }
        }
    }

    /// Values per action as the environment takes it.
    pub fn action_dim(&self) -> usize {
        match self {
            ActionHead::Categorical { .. } => 1,
            ActionHead::Gaussian { low, .. } => low.len(),
        }
    }
}

/// One action drawn by a stochastic policy.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledAction {
    /// As drawn: what the log-probability refers to and what training stores.
    pub action: Vec<f32>,
    /// Clipped to the action space: what the environment receives.
    pub env_action: Vec<f32>,
    pub log_prob: f32,
}

/// Separate actor and critic MLPs (SB3's `MlpPolicy` with `net_arch=dict(pi=…, vf=…)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorCriticConfig {
    pub obs_dim: usize,
    pub head: ActionHead,
    pub pi: Vec<usize>,
    pub vf: Vec<usize>,
    pub activation: Activation,
    /// Orthogonal init (√2 hidden, 0.01 policy head, 1 value head) as SB3 and CleanRL do.
    pub ortho_init: bool,
    pub log_std_init: f32,
    /// Observations that begin with a picture: a CNN reads it, and the actor and critic
    /// take its features with the rest of the observation (SB3's `MultiInputPolicy`,
    /// its extractor shared by both as SB3's default `share_features_extractor`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageInput>,
}

#[derive(Module, Debug)]
pub struct ActorCritic {
    /// Present for observations that begin with a picture.
    pub encoder: Option<ImageEncoder>,
    pub actor: Mlp,
    pub critic: Mlp,
    /// Present for Gaussian heads.
    pub log_std: Option<Param<Tensor<1>>>,
}

fn inits(ortho: bool, head_gain: f32) -> (Init, Init) {
    if ortho {
        (Init::Orthogonal { gain: std::f32::consts::SQRT_2 }, Init::Orthogonal { gain: head_gain })
    } else {
        (Init::TorchDefault, Init::TorchDefault)
    }
}

impl ActorCriticConfig {
    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> ActorCritic {
        let (hidden, pi_head) = inits(self.ortho_init, 0.01);
        let (_, vf_head) = inits(self.ortho_init, 1.0);
        let encoder = self.image.as_ref().map(|image| image.init(device, rng));
        let input = self.image.as_ref().map_or(self.obs_dim, |image| image.output(self.obs_dim));
        let actor = MlpConfig::new(input, &self.pi, self.head.outputs(), self.activation).with_init(hidden, pi_head).init(device, rng);
        let critic = MlpConfig::new(input, &self.vf, 1, self.activation).with_init(hidden, vf_head).init(device, rng);
        let log_std = match &self.head {
            ActionHead::Gaussian { low, .. } => Some(Param::from_tensor(vector(&vec![self.log_std_init; low.len()], device))),
            ActionHead::Categorical { .. } => None,
        };
        ActorCritic { encoder, actor, critic, log_std }
    }
}

impl ActorCritic {
    /// What the MLPs take: the observation, or the CNN's features and the vector.
    fn features(&self, obs: Tensor<2>) -> Tensor<2> {
        match &self.encoder {
            Some(encoder) => encoder.forward(obs),
            None => obs,
        }
    }

    /// Actor output (logits or mean) `[batch, outputs]` and value `[batch]`.
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let [b, _] = obs.dims();
        let x = self.features(obs);
        (self.actor.forward(x.clone()), self.critic.forward(x).reshape([b]))
    }

    /// The actor's output alone.
    pub fn actor_forward(&self, obs: Tensor<2>) -> Tensor<2> {
        self.actor.forward(self.features(obs))
    }

    pub fn device(&self) -> Device {
        self.actor.layers[0].weight.device()
    }
}

/// The "MlpLstm" policy of paper 000 (sb3-contrib's `MlpLstmPolicy` with
/// `net_arch=[128, 128]`, `lstm_hidden_size=256`): an LSTM over the observation whose
/// output feeds separate actor and critic MLPs; the critic has its own LSTM
/// (sb3-contrib's default `shared_lstm=False, enable_critic_lstm=True`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecurrentActorCriticConfig {
    pub obs_dim: usize,
    pub head: ActionHead,
    pub lstm_hidden: usize,
    pub pi: Vec<usize>,
    pub vf: Vec<usize>,
    pub activation: Activation,
    pub ortho_init: bool,
    pub log_std_init: f32,
}

#[derive(Module, Debug)]
pub struct RecurrentActorCritic {
    pub actor_lstm: LstmCell,
    pub critic_lstm: LstmCell,
    pub actor: Mlp,
    pub critic: Mlp,
    pub log_std: Option<Param<Tensor<1>>>,
}

/// The recurrent state of a batch of environments: one LSTM state for the actor, one for
/// the critic.
#[derive(Clone, Debug)]
pub struct RecurrentState {
    pub actor: LstmState,
    pub critic: LstmState,
}

impl RecurrentActorCriticConfig {
    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> RecurrentActorCritic {
        let (hidden, pi_head) = inits(self.ortho_init, 0.01);
        let (_, vf_head) = inits(self.ortho_init, 1.0);
        let h = self.lstm_hidden;
        RecurrentActorCritic {
            actor_lstm: LstmCell::init(self.obs_dim, h, device, rng),
            critic_lstm: LstmCell::init(self.obs_dim, h, device, rng),
            actor: MlpConfig::new(h, &self.pi, self.head.outputs(), self.activation).with_init(hidden, pi_head).init(device, rng),
            critic: MlpConfig::new(h, &self.vf, 1, self.activation).with_init(hidden, vf_head).init(device, rng),
            log_std: match &self.head {
                ActionHead::Gaussian { low, .. } => Some(Param::from_tensor(vector(&vec![self.log_std_init; low.len()], device))),
                ActionHead::Categorical { .. } => None,
            },
        }
    }
}

impl RecurrentActorCritic {
    pub fn initial_state(&self, batch: usize) -> RecurrentState {
        let (h, dev) = (self.actor_lstm.hidden_size, self.device());
        RecurrentState { actor: LstmState::zeros(batch, h, &dev), critic: LstmState::zeros(batch, h, &dev) }
    }

    /// One time step for a batch: actor output, value, and the next state. `episode_start`
    /// (`[batch]`, 1.0 at the first step of an episode) clears the state first.
    pub fn step(&self, obs: Tensor<2>, state: RecurrentState, episode_start: Tensor<1>) -> (Tensor<2>, Tensor<1>, RecurrentState) {
        let [b, _] = obs.dims();
        let actor = self.actor_lstm.step(obs.clone(), state.actor, episode_start.clone());
        let critic = self.critic_lstm.step(obs, state.critic, episode_start);
        let out = self.actor.forward(actor.hidden.clone());
        let value = self.critic.forward(critic.hidden.clone()).reshape([b]);
        (out, value, RecurrentState { actor, critic })
    }

    /// A whole batch of sequences, time-major: `obs` is `[T·S, obs_dim]` (row t·S + s is
    /// step t of sequence s), `episode_start` `[T·S]`. Returns actor outputs and values for
    /// every row — the same function as stepping [`step`](Self::step).
    pub fn sequence(&self, obs: Tensor<2>, steps: usize, state: RecurrentState, episode_start: Tensor<1>) -> (Tensor<2>, Tensor<1>) {
        let [rows, _] = obs.dims();
        let actor = unroll(&self.actor_lstm, obs.clone(), steps, state.actor, &episode_start);
        let critic = unroll(&self.critic_lstm, obs, steps, state.critic, &episode_start);
        (self.actor.forward(actor), self.critic.forward(critic).reshape([rows]))
    }

    /// [`sequence`](Self::sequence)'s actor outputs alone (behaviour cloning has no use
    /// for the critic).
    pub fn actor_sequence(&self, obs: Tensor<2>, steps: usize, state: LstmState, episode_start: Tensor<1>) -> Tensor<2> {
        self.actor.forward(unroll(&self.actor_lstm, obs, steps, state, &episode_start))
    }

    pub fn device(&self) -> Device {
        self.actor.layers[0].weight.device()
    }
}

/// `lstm` over a batch of time-major sequences: the hidden state after every row. Inputs
/// are projected in one matrix product; only the recurrence runs step by step.
fn unroll(lstm: &LstmCell, obs: Tensor<2>, steps: usize, mut state: LstmState, episode_start: &Tensor<1>) -> Tensor<2> {
    let [rows, _] = obs.dims();
    let s = rows / steps;
    let x = lstm.input.forward(obs);
    let g = x.dims()[1];
    let mut hidden = Vec::with_capacity(steps);
    for t in 0..steps {
        let rows = t * s..(t + 1) * s;
        state = lstm.step_projected(x.clone().slice([rows.clone(), 0..g]), state, episode_start.clone().slice([rows]));
        hidden.push(state.hidden.clone());
    }
    Tensor::cat(hidden, 0)
}

/// TD3/DDPG's deterministic actor: an MLP with tanh output scaled to the action box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeterministicActorConfig {
    pub obs_dim: usize,
    pub low: Vec<f32>,
    pub high: Vec<f32>,
    pub hidden: Vec<usize>,
    pub activation: Activation,
}

#[derive(Module, Debug)]
pub struct DeterministicActor {
    pub net: Mlp,
}

impl DeterministicActorConfig {
    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> DeterministicActor {
        DeterministicActor { net: MlpConfig::new(self.obs_dim, &self.hidden, self.low.len(), self.activation).init(device, rng) }
    }
}

impl DeterministicActor {
    /// Actions in the normalised box [−1, 1]^d; the caller rescales to the environment's.
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        crate::nn::mlp::tanh(self.net.forward(obs))
    }

    pub fn device(&self) -> Device {
        self.net.layers[0].weight.device()
    }
}

/// Q(s, a) networks: one, or two for TD3's clipped double-Q.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriticConfig {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub hidden: Vec<usize>,
    pub activation: Activation,
    pub twin: bool,
}

#[derive(Module, Debug)]
pub struct Critic {
    pub q: Vec<Mlp>,
}

impl CriticConfig {
    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> Critic {
        let n = if self.twin { 2 } else { 1 };
        Critic { q: (0..n).map(|_| MlpConfig::new(self.obs_dim + self.act_dim, &self.hidden, 1, self.activation).init(device, rng)).collect() }
    }
}

impl Critic {
    /// Each Q network's estimate, `[batch]`, for normalised actions.
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> Vec<Tensor<1>> {
        let [b, _] = obs.dims();
        let x = Tensor::cat(vec![obs, action], 1);
        self.q.iter().map(|q| q.forward(x.clone()).reshape([b])).collect()
    }

    /// The first Q network's estimate only (what the actor is trained against).
    pub fn q1(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<1> {
        let [b, _] = obs.dims();
        self.q[0].forward(Tensor::cat(vec![obs, action], 1)).reshape([b])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{infer_device, matrix, values};
    use rand::SeedableRng;

    #[test]
    fn sequence_equals_stepping_with_resets() {
        let dev = infer_device();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let cfg = RecurrentActorCriticConfig {
            obs_dim: 3,
            head: ActionHead::Categorical { n: 2, masked: false },
            lstm_hidden: 8,
            pi: vec![16],
            vf: vec![16],
            activation: Activation::Tanh,
            ortho_init: true,
            log_std_init: 0.0,
        };
        let net = cfg.init(&dev, &mut rng);
        let (t, s) = (4, 2);
        let obs: Vec<f32> = (0..t * s * 3).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.2).collect();
        // Sequence 1 starts a new episode at step 2.
        let starts = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let (out, value) = net.sequence(matrix(&obs, t * s, 3, &dev), t, net.initial_state(s), vector(&starts, &dev));
        let (out, value) = (values(out), values(value));
        let mut state = net.initial_state(s);
        for k in 0..t {
            let (o, v, next) = net.step(matrix(&obs[k * s * 3..(k + 1) * s * 3], s, 3, &dev), state, vector(&starts[k * s..(k + 1) * s], &dev));
            for (a, b) in values(o).iter().zip(&out[k * s * 2..(k + 1) * s * 2]) {
                assert!((a - b).abs() < 1e-5);
            }
            for (a, b) in values(v).iter().zip(&value[k * s..(k + 1) * s]) {
                assert!((a - b).abs() < 1e-5);
            }
            state = next;
        }
    }
}
