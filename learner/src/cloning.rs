//! Behaviour cloning of expert episodes, for every on-policy stage that clones: before
//! training ([`Ppo::pretrain_behaviour_cloning`]) and as a loss kept beside PPO's in
//! every update ([`Ppo::keep_behaviour_cloning`], DAPG's augmented policy gradient).
//! Both train −log π(a_expert | s) over pieces of the demonstrated episodes: a network
//! with memory carries its state through each piece, one without clones step by step.

use burn::optim::{AdamConfig, GradientsParams};
use rand::seq::SliceRandom;

use crate::error::{ConfigError, TrainError};
use crate::nn::{Tensor, clip_grad_norm, matrix, scalar, train_device, vector};
use crate::policy_network::{PolicyNetwork, minibatches};
use crate::ppo::Ppo;

/// A piece of a demonstrated episode: its `index`-th, `len` steps from step `offset`,
/// from the carried state or (`cleared`) from a cleared one.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Piece {
    pub episode: usize,
    pub index: usize,
    pub offset: usize,
    pub len: usize,
    pub cleared: bool,
}

/// Expert episodes: observations as recorded, actions, and each episode as (first row,
/// length).
pub(crate) struct ExpertEpisodes {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub episodes: Vec<(usize, usize)>,
}

impl ExpertEpisodes {
    pub fn new(obs: &[f32], actions: &[f32], dones: &[bool], d: usize, a: usize) -> Result<Self, TrainError> {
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

    /// Every episode cut every `cut` steps (0: whole), from the carried state, in the
    /// order of the rows.
    pub fn pieces(&self, cut: usize) -> Vec<Piece> {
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

/// A cloning loss kept beside PPO's in every update.
pub(crate) struct KeptCloning {
    pub experts: ExpertEpisodes,
    /// Every piece of every episode, from a cleared state.
    pub pieces: Vec<Piece>,
    pub coef: f32,
}

impl KeptCloning {
    /// This update's cloning loss, weighted, over as many expert steps as the minibatch
    /// holds (`steps`): pieces drawn at random, each from a cleared state. `obs` are the
    /// experts' observations normalised as the policy sees them.
    pub fn loss<N: PolicyNetwork>(&self, model: &N, spec: &N::Spec, obs: &[f32], steps: usize, rng: &mut impl rand::Rng) -> Tensor<1> {
        let mut pieces = Vec::new();
        let mut filled = 0;
        while filled < steps {
            let piece = self.pieces[rng.random_range(0..self.pieces.len())];
            filled += piece.len;
            pieces.push(piece);
        }
        cloning_loss(model, spec, obs, &self.experts, &pieces, None).0.mul_scalar(self.coef)
    }
}

/// The masked mean of −log π(a|s) over `batch`'s expert steps (observations `o`,
/// normalised as the policy sees them), each piece from its row of the actor's state
/// parts (`None`: cleared); and the number of live steps.
pub(crate) fn cloning_loss<N: PolicyNetwork>(model: &N, spec: &N::Spec, o: &[f32], experts: &ExpertEpisodes, batch: &[Piece], state: Option<&[Vec<f32>]>) -> (Tensor<1>, f32) {
    let (head, d) = (N::head(spec), N::obs_dim(spec));
    let a = head.action_dim();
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
    let out = model.actor_sequence(matrix(&x, max_len * batch.len(), d, &device), max_len, state, &starts);
    // The experts' states carry no action masks: cloned under none, the policy learns to
    // put the experts' action first among all, which keeps it first among any allowed
    // subset.
    let (log_prob, _) = head.log_prob_entropy(out, model.log_std(), &acts, None);
    let live: f32 = mask.iter().sum();
    ((log_prob * vector(&mask, &device)).sum().neg() / live, live)
}

impl<N: PolicyNetwork> Ppo<N> {
    /// Behaviour cloning before training: `epochs` passes of Adam on −log π(a|s) of the
    /// experts' actions over raw observations and actions, `dones` ending the episodes.
    /// The observation statistics take in the experts' states first, as the policy will
    /// see them; the Adam is its own, so PPO's moments start as they would without it.
    ///
    /// A network with memory carries it through each episode from a cleared state, as
    /// the policy acts. Episodes are cut every `bptt_len` steps, as the update cuts
    /// rollouts (0: whole episodes); each piece starts from the state the current policy
    /// reaches there, so what is remembered across a cut is carried though its gradient
    /// is truncated. `from_cleared_states` trains every piece a second time from a
    /// cleared state, for environments that start episodes anywhere along the
    /// demonstrations (PILOT's starts are any expert state) — the clone must then act
    /// from there without memory too; a network without memory has no state to clear.
    /// Returns the last epoch's mean loss per expert step.
    pub fn pretrain_behaviour_cloning(&mut self, obs: &[f32], actions: &[f32], dones: &[bool], epochs: usize, from_cleared_states: bool) -> Result<f32, TrainError> {
        let experts = ExpertEpisodes::new(obs, actions, dones, N::obs_dim(&self.net), N::head(&self.net).action_dim())?;
        let mut o = obs.to_vec();
        if let Some(norm) = &mut self.obs_norm {
            norm.stats.update(obs);
            norm.normalize(&mut o);
        }
        let cut = N::cloning_cut(self.bptt_len);
        let mut pieces = experts.pieces(cut);
        if from_cleared_states && N::STATE_PARTS > 0 {
            let again: Vec<Piece> = pieces.iter().filter(|p| p.offset > 0).map(|p| Piece { cleared: true, ..*p }).collect();
            pieces.extend(again);
        }
        let c = self.config.clone();
        let mut adam = AdamConfig::new().with_epsilon(c.adam_eps).init();
        let mut last = f32::NAN;
        for _ in 0..epochs {
            let carried = self.model.valid().actor_states_along(&o, N::obs_dim(&self.net), &experts.episodes, if cut == 0 { usize::MAX } else { cut });
            pieces.shuffle(&mut self.rng);
            let batches = minibatches(&pieces, |piece| piece.len, c.batch_size);
            let (mut sum, mut n) = (0.0, 0);
            for batch in &batches {
                let mut state: Vec<Vec<f32>> = Vec::new();
                for piece in batch {
                    for (k, part) in carried[piece.episode][piece.index].iter().enumerate() {
                        if state.len() <= k {
                            state.push(Vec::new());
                        }
                        state[k].extend_from_slice(part);
                    }
                }
                let state = (!state.is_empty()).then_some(state.as_slice());
                let (loss, live) = cloning_loss(&self.model, &self.net, &o, &experts, batch, state);
                let value = scalar(loss.clone().detach());
                if !value.is_finite() {
                    return Err(TrainError::NonFinite { what: "behaviour-cloning loss", value, update: 0 });
                }
                let grads = GradientsParams::from_grads(loss.backward(), &self.model);
                let (grads, _) = clip_grad_norm(&self.model, grads, c.max_grad_norm);
                self.model = adam.step(c.learning_rate, self.model.clone(), grads);
                sum += value * live;
                n += live as usize;
            }
            last = sum / n as f32;
        }
        Ok(last)
    }

    /// Keep a cloning loss on the experts' episodes in every update from now on, weighted
    /// `coef` beside PPO's: each minibatch adds −log π(a|s) over as many expert steps as
    /// it holds, in pieces of `bptt_len` steps from a cleared state (the states that
    /// start episodes anywhere along the demonstrations). DAPG's augmented policy gradient
    /// (Rajeswaran et al. 2018) with a constant weight: RL alone drifts off what the clone
    /// does at starts off the data.
    pub fn keep_behaviour_cloning(&mut self, obs: &[f32], actions: &[f32], dones: &[bool], coef: f32) -> Result<(), TrainError> {
        if !(coef.is_finite() && coef > 0.0) {
            return Err(ConfigError::new("behaviour_cloning.keep_coef", format!("is {coef}; it must be a positive number")).into());
        }
        let experts = ExpertEpisodes::new(obs, actions, dones, N::obs_dim(&self.net), N::head(&self.net).action_dim())?;
        let pieces = experts.pieces(N::cloning_cut(self.bptt_len)).into_iter().map(|p| Piece { cleared: true, ..p }).collect();
        self.kept_cloning = Some(KeptCloning { experts, pieces, coef });
        Ok(())
    }
}
