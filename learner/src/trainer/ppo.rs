//! The learner side of a PPO or recurrent-PPO job: rollouts from the replay service's
//! on-policy queue, the environments of several actors side by side ([`Rollout::concat`]),
//! one update — [`Ppo::update`], the code the in-process `learn` loop runs — once they
//! cover the configuration's `n_envs` environments, and a new policy after every update.
//! A recurrent rollout's per-step LSTM states are rebuilt from the states it started
//! from ([`PolicyRollout::replay`]).
//!
//! A synchronous job would stall if fewer environments than an update needs are acting
//! (an actor restarting, or fewer actors joined than planned): an update also starts
//! when rollouts are pending and no other has arrived for [`ROLLOUT_PATIENCE`].
//!
//! Observation statistics grow here, from the raw observations the actors send with each
//! rollout, and travel to the actors in the next policy.
//!
//! GAIL / AIRL jobs add a [`Discriminator`]: each assembled rollout trains it and gets
//! its learned reward before the update — [`Discriminator::round`], which the in-process
//! [`AdversarialTrainer`](crate::adversarial::AdversarialTrainer) runs too. A later stage
//! trains on that reward frozen ([`FrozenReward`]), PPO or recurrent PPO.

use std::time::{Duration, Instant};

use glidepath_actor::env::{Tunable, VecEnv};
use glidepath_proto::transport::in_process;
use glidepath_proto::wire::{Limits, Rejection};
use glidepath_replay::{AccessError, LocalReplay, ReplayAccess, ReplayService, Storage};

use super::{Learner, SavePoint, StateFiles, TrainerError, TrainerStats, TrainerTick};
use crate::adversarial::{Discriminator, DiscriminatorStats};
use crate::checkpoint::Policy;
use crate::acting::OnPolicyActor;
use crate::error::{ConfigError, TrainError};
use crate::learned_reward::FrozenReward;
use crate::networks::{ActionHead, ActorCritic, RecurrentActorCritic};
use crate::policy_network::PolicyNetwork;
use crate::ppo::{Ppo, PpoConfig, PpoStats};
use crate::recurrent_ppo::RecurrentPpo;
use crate::rollout::{PolicyRollout, Rollout};
use crate::serial;

/// How long pending rollouts wait for more before an update starts without them.
pub const ROLLOUT_PATIENCE: Duration = Duration::from_secs(2);

/// The replay service a PPO job needs: a queue of whole rollouts, at most `max_queued`,
/// of policies at most `max_policy_lag` versions old.
pub fn ppo_replay_service(max_policy_lag: u64, max_queued: usize, obs_dim: usize, act_dim: usize, limits: Limits) -> Result<ReplayService, TrainError> {
    ReplayService::new(&Storage::OnPolicy { max_policy_lag, max_queued }, obs_dim, act_dim, limits).map_err(TrainError::Replay)
}

/// What the trainer updates.
pub enum OnPolicy {
    Ppo(Ppo),
    Recurrent(RecurrentPpo),
}

/// `$body` with `$p` bound to whichever PPO `$on_policy` holds (the same generic code
/// for both networks).
macro_rules! with_ppo {
    ($on_policy:expr, $p:ident => $body:expr) => {
        match $on_policy {
            OnPolicy::Ppo($p) => $body,
            OnPolicy::Recurrent($p) => $body,
        }
    };
}

impl OnPolicy {
    fn config(&self) -> &PpoConfig {
        with_ppo!(self, p => &p.config)
    }

    fn obs_dim_and_head(&self) -> (usize, ActionHead) {
        with_ppo!(self, p => (obs_dim(p), policy_head(p)))
    }

    /// How many state values a rollout of `n_envs` environments starts from.
    fn state_values(&self, n_envs: usize) -> usize {
        with_ppo!(self, p => state_values(p, n_envs))
    }

    /// Continue from a stored policy of this configuration; returns the step count it
    /// carries.
    pub fn restore_policy(&mut self, policy: &Policy) -> Result<u64, crate::checkpoint::CheckpointError> {
        with_ppo!(self, p => p.restore_policy(policy))?;
        Ok(self.timesteps())
    }

    /// Environment steps trained from, those before a restart included.
    pub fn timesteps(&self) -> u64 {
        with_ppo!(self, p => p.timesteps)
    }

    /// Behaviour cloning of expert episodes before training ([`Ppo::pretrain_behaviour_cloning`]).
    pub fn pretrain_behaviour_cloning(&mut self, obs: &[f32], actions: &[f32], dones: &[bool], epochs: usize, from_cleared_states: bool) -> Result<f32, TrainError> {
        with_ppo!(self, p => p.pretrain_behaviour_cloning(obs, actions, dones, epochs, from_cleared_states))
    }

    /// Keep a cloning loss of weight `coef` in every update ([`Ppo::keep_behaviour_cloning`]).
    pub fn keep_behaviour_cloning(&mut self, obs: &[f32], actions: &[f32], dones: &[bool], coef: f32) -> Result<(), TrainError> {
        with_ppo!(self, p => p.keep_behaviour_cloning(obs, actions, dones, coef))
    }

    pub fn updates(&self) -> u64 {
        with_ppo!(self, p => p.updates)
    }

    fn set_total_timesteps(&mut self, total: u64) {
        with_ppo!(self, p => p.total_timesteps = total)
    }

    fn policy(&self) -> Result<Policy, crate::checkpoint::CheckpointError> {
        with_ppo!(self, p => p.policy())
    }

    /// Save the optimiser state beside the policy just published as `policy_version`.
    pub fn save_optimizer_state(&self, dir: &std::path::Path, policy_version: u64) -> Result<(), TrainError> {
        with_ppo!(self, p => p.save_optimizer_state(dir, policy_version))
    }

    /// After `restore_policy` of `policy_version`, its saved optimiser state; `Ok(Err(v))`
    /// when the state in `dir` is version `v`'s.
    pub fn load_optimizer_state(&mut self, dir: &std::path::Path, policy_version: u64) -> Result<Result<(), u64>, TrainError> {
        with_ppo!(self, p => p.load_optimizer_state(dir, policy_version))
    }
}

/// The networks a [`PpoTrainer`] runs: how a PPO of each sits in [`OnPolicy`].
pub trait OnPolicyNetwork: PolicyNetwork {
    fn wrap(ppo: Ppo<Self>) -> OnPolicy;
    fn get(on_policy: &OnPolicy) -> Option<&Ppo<Self>>;
    fn take(on_policy: OnPolicy) -> Option<Ppo<Self>>;
}

impl OnPolicyNetwork for ActorCritic {
    fn wrap(ppo: Ppo) -> OnPolicy {
        OnPolicy::Ppo(ppo)
    }
    fn get(on_policy: &OnPolicy) -> Option<&Ppo> {
        match on_policy {
            OnPolicy::Ppo(p) => Some(p),
            OnPolicy::Recurrent(_) => None,
        }
    }
    fn take(on_policy: OnPolicy) -> Option<Ppo> {
        match on_policy {
            OnPolicy::Ppo(p) => Some(p),
            OnPolicy::Recurrent(_) => None,
        }
    }
}

impl OnPolicyNetwork for RecurrentActorCritic {
    fn wrap(ppo: RecurrentPpo) -> OnPolicy {
        OnPolicy::Recurrent(ppo)
    }
    fn get(on_policy: &OnPolicy) -> Option<&RecurrentPpo> {
        match on_policy {
            OnPolicy::Recurrent(p) => Some(p),
            OnPolicy::Ppo(_) => None,
        }
    }
    fn take(on_policy: OnPolicy) -> Option<RecurrentPpo> {
        match on_policy {
            OnPolicy::Recurrent(p) => Some(p),
            OnPolicy::Ppo(_) => None,
        }
    }
}

/// An on-policy job in this process: an [`OnPolicyActor`] on `env`, the replay service
/// and a trainer of `algorithm` (with `discriminator`: GAIL / AIRL) in lockstep through
/// the serial runner — synchronous PPO, every rollout from the policy being updated —
/// until `total_timesteps` environment steps have been trained from (a restored
/// policy's included). `on_update` sees the trainer after each update, with that
/// update's figures.
pub fn learn_serially<E: Tunable>(
    algorithm: OnPolicy,
    discriminator: Option<Discriminator>,
    env: VecEnv<E>,
    total_timesteps: u64,
    seed: u64,
    mut on_update: impl FnMut(&PpoTrainer<LocalReplay>, &PpoStats, Option<&DiscriminatorStats>),
) -> Result<PpoTrainer<LocalReplay>, TrainError> {
    let config = algorithm.config().clone();
    if env.num_envs() != config.n_envs {
        return Err(ConfigError::new("n_envs", format!("is {} but the vectorised environment has {}", config.n_envs, env.num_envs())).into());
    }
    let (obs_dim, head) = algorithm.obs_dim_and_head();
    let (mut sender, receiver) = in_process::channel();
    // Room for one rollout ahead: the actor sends one, the learner takes it at once.
    let service = ppo_replay_service(0, 2, obs_dim, head.action_dim(), Limits::default())?;
    let remaining = total_timesteps.saturating_sub(algorithm.timesteps());
    let mut trainer = PpoTrainer::new(algorithm, LocalReplay::new(service, Box::new(receiver)), 0, total_timesteps);
    trainer.discriminator = discriminator;
    let mut actor = OnPolicyActor::new(env, trainer.current_policy()?, &config, seed, 0)?;
    let mut seen = trainer.algorithm.updates();
    serial::run(&mut actor, &mut trainer, &mut sender, remaining, |t, _| {
        if let Some((stats, round)) = t.latest_update().filter(|_| t.algorithm.updates() != seen) {
            seen = t.algorithm.updates();
            on_update(t, stats, round.as_ref());
        }
    })?;
    Ok(trainer)
}

fn obs_dim<N: PolicyNetwork>(p: &Ppo<N>) -> usize {
    N::obs_dim(&p.net)
}

fn policy_head<N: PolicyNetwork>(p: &Ppo<N>) -> ActionHead {
    N::head(&p.net).clone()
}

fn state_values<N: PolicyNetwork>(p: &Ppo<N>, n_envs: usize) -> usize {
    N::STATE_PARTS * n_envs * N::state_width(&p.net)
}

/// Take in a rollout the actors collected: its raw observations into the statistics, its
/// steps into the count.
fn absorb<N: PolicyNetwork>(p: &mut Ppo<N>, rollout: &Rollout) {
    if let Some(norm) = &mut p.obs_norm {
        norm.stats.update(&rollout.env_obs);
    }
    p.timesteps += rollout.len() as u64;
}

/// The update on `rollout`, whose parts started from `states` (each actor's state parts
/// in turn). The model has not changed since the actors collected with it (synchronous
/// PPO), so the states rebuilt from those are the ones they acted from.
fn update_on<N: PolicyNetwork>(p: &mut Ppo<N>, rollout: Rollout, states: &[Vec<f32>]) -> Result<PpoStats, TrainError> {
    let parts = N::STATE_PARTS;
    // Side by side as `Rollout::concat` puts the environments: each state part, every
    // actor's rows of it in turn.
    let initial: Vec<f32> = (0..parts)
        .flat_map(|k| {
            states.iter().flat_map(move |s| {
                let m = s.len() / parts;
                s[k * m..(k + 1) * m].iter().copied()
            })
        })
        .collect();
    let data = PolicyRollout::replay(rollout, &initial, &p.model.valid(), N::state_width(&p.net))?;
    p.update(&data)
}

pub struct PpoTrainer<R: ReplayAccess> {
    pub algorithm: OnPolicy,
    /// GAIL / AIRL (feed-forward PPO only): the discriminator whose reward replaces the
    /// environment's.
    pub discriminator: Option<Discriminator>,
    /// What the latest update did: its figures and its discriminator round's.
    latest: Option<(PpoStats, Option<DiscriminatorStats>)>,
    /// Whether an update came since the diagnostics were last taken.
    fresh: bool,
    /// A learned reward, frozen, in place of the environment's.
    pub frozen_reward: Option<FrozenReward>,
    pub replay: R,
    version: u64,
    /// Rollouts waiting for an update, with the LSTM states they started from (recurrent).
    pending: Vec<(Rollout, Vec<f32>)>,
    last_arrival: Instant,
    /// Transitions the updates trained on.
    trained: u64,
    /// The replay process rollouts come from (0: not yet known).
    incarnation: u64,
}

impl<R: ReplayAccess> PpoTrainer<R> {
    /// `first_version` is the version of the policy the actors start with; the linear
    /// schedules run over `total_timesteps` environment steps (the job's budget).
    pub fn new(mut algorithm: OnPolicy, replay: R, first_version: u64, total_timesteps: u64) -> Self {
        algorithm.set_total_timesteps(total_timesteps);
        Self { algorithm, discriminator: None, latest: None, fresh: false, frozen_reward: None, replay, version: first_version, pending: Vec::new(), last_arrival: Instant::now(), trained: 0, incarnation: 0 }
    }

    /// Train on the discriminator's reward instead of the environment's (GAIL / AIRL).
    pub fn with_discriminator(mut self, discriminator: Discriminator) -> Self {
        self.discriminator = Some(discriminator);
        self
    }

    /// Train on a learned reward, frozen, instead of the environment's.
    pub fn with_frozen_reward(mut self, reward: FrozenReward) -> Self {
        self.frozen_reward = Some(reward);
        self
    }

    /// What the latest update did: its figures and, in GAIL / AIRL jobs, its
    /// discriminator round's.
    pub fn latest_update(&self) -> Option<&(PpoStats, Option<DiscriminatorStats>)> {
        self.latest.as_ref()
    }

    /// The policy to hand to actors now, tagged with the current version.
    pub fn current_policy(&self) -> Result<Policy, TrainError> {
        let mut p = self.algorithm.policy()?;
        p.meta.policy_version = self.version;
        Ok(p)
    }

    pub fn stats(&self) -> TrainerStats {
        let transitions = self.replay.progress().received;
        TrainerStats { transitions, gradient_steps: self.algorithm.updates(), policy_version: self.version, env_steps: self.algorithm.timesteps(), replay_ratio: self.trained as f64 / transitions.max(1) as f64 }
    }

    fn pending_envs(&self) -> usize {
        self.pending.iter().map(|(r, _)| r.n_envs).sum()
    }

    /// One round: receive rollouts (waiting up to `wait`, at most 2 ms while some are
    /// pending), and update once the rollouts of `n_envs` environments are in.
    pub fn round(&mut self, wait: Duration) -> Result<TrainerTick, TrainerError> {
        let mut tick = TrainerTick::default();
        let ((obs_dim, head), c) = (self.algorithm.obs_dim_and_head(), self.algorithm.config());
        let (n_steps, n_envs) = (c.n_steps, c.n_envs);
        let pumped = self.replay.pump(if self.pending.is_empty() { wait } else { wait.min(Duration::from_millis(2)) })?;
        tick.episodes.extend(pumped.episodes);
        tick.rejected.extend(pumped.rejected);
        // A restarted replay lost the rollouts it held. With none pending here, the
        // actors (each collecting a set number of rollouts per version) would wait
        // for a version no update will make: publish the policy again instead.
        let incarnation = pumped.progress.incarnation;
        let restarted = self.incarnation != 0 && incarnation != self.incarnation;
        self.incarnation = incarnation;
        if restarted && self.pending.is_empty() {
            self.version += 1;
            tick.published.push(self.current_policy()?);
        }
        while self.pending_envs() < n_envs {
            let next = match self.replay.next_rollout(self.version) {
                Ok(next) => next,
                // A restarted replay: its queue starts empty; the actors refill it.
                Err(AccessError::Reconnected { .. }) => None,
                Err(e) => return Err(e.into()),
            };
            let Some(mut batch) = next else { break };
            let states = std::mem::take(&mut batch.recurrent_state);
            let stale = batch.policy_version < self.version;
            match Rollout::from_batch(batch, obs_dim, &head, n_steps) {
                Ok(r) if states.len() != self.algorithm.state_values(r.n_envs) => tick.rejected.push(Rejection::Invalid {
                    field: "recurrent_state",
                    problem: format!("has {} values; this learner needs {} for {} environments", states.len(), self.algorithm.state_values(r.n_envs), r.n_envs),
                }),
                Ok(mut r) => {
                    if stale {
                        r.stale = vec![true; r.n_envs];
                    }
                    self.pending.push((r, states));
                    self.last_arrival = Instant::now();
                }
                Err(rejection) => tick.rejected.push(rejection),
            }
        }
        let due = self.pending_envs() >= n_envs || (!self.pending.is_empty() && self.last_arrival.elapsed() >= ROLLOUT_PATIENCE);
        if due {
            self.update()?;
            tick.updates += 1;
            tick.published.push(self.current_policy()?);
        }
        Ok(tick)
    }

    fn update(&mut self) -> Result<(), TrainError> {
        let mut pending = std::mem::take(&mut self.pending);
        // The order the actors' rollouts arrived in is the transport's, not the job's:
        // ordered by their observations instead, an update (its minibatches, the
        // normaliser's statistics) is the same whichever actor was first, so a seed
        // repeats itself.
        pending.sort_by(|(a, _), (b, _)| a.env_obs.iter().zip(&b.env_obs).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal));
        let (parts, states): (Vec<Rollout>, Vec<Vec<f32>>) = pending.into_iter().unzip();
        // Every pending rollout passed `from_batch` with this learner's `n_steps`, so they
        // always concatenate.
        let Some(mut rollout) = Rollout::concat(parts) else { return Ok(()) };
        let len = rollout.len() as u64;
        if let Some(reward) = &self.frozen_reward {
            rollout.rewards = reward.rewards(&rollout);
        }
        self.fresh = true;
        self.latest = Some(match &mut self.algorithm {
            OnPolicy::Ppo(ppo) => {
                absorb(ppo, &rollout);
                let round = match &mut self.discriminator {
                    Some(d) => Some(d.round(ppo, &mut rollout)?),
                    None => None,
                };
                (update_on(ppo, rollout, &states)?, round)
            }
            OnPolicy::Recurrent(rppo) => {
                absorb(rppo, &rollout);
                (update_on(rppo, rollout, &states)?, None)
            }
        });
        self.trained += len;
        self.version += 1;
        Ok(())
    }
}

/// Stable-Baselines3's PPO names (its `entropy_loss` is −entropy), then the cloning loss
/// kept beside PPO's (0 without one), the gradient norm before clipping and the epochs run
/// before the target-KL stop, the discount and the entropy coefficient.
const PPO_DIAGNOSTICS: &[&str] = &[
    "train/approx_kl", "train/clip_fraction", "train/entropy_loss", "train/explained_variance", "train/policy_gradient_loss",
    "train/value_loss", "train/learning_rate", "train/n_updates", "train/behaviour_cloning_loss", "train/grad_norm", "train/epochs",
    "train/gamma", "train/ent_coef",
];

/// The same, then the discriminator's round under `imitation`'s names: its loss and its
/// accuracy on expert and on generated transitions, and the mean learned reward.
const ADVERSARIAL_DIAGNOSTICS: &[&str] = &[
    "train/approx_kl", "train/clip_fraction", "train/entropy_loss", "train/explained_variance", "train/policy_gradient_loss",
    "train/value_loss", "train/learning_rate", "train/n_updates", "train/behaviour_cloning_loss", "train/grad_norm", "train/epochs",
    "train/gamma", "train/ent_coef", "disc/disc_loss", "disc/disc_acc_expert", "disc/disc_acc_gen", "disc/mean_learned_reward",
];

impl<R: ReplayAccess> Learner for PpoTrainer<R> {
    fn round(&mut self, wait: Duration) -> Result<TrainerTick, TrainerError> {
        PpoTrainer::round(self, wait)
    }

    fn current_policy(&self) -> Result<Policy, TrainError> {
        PpoTrainer::current_policy(self)
    }

    fn stats(&self) -> TrainerStats {
        PpoTrainer::stats(self)
    }

    fn diagnostic_names(&self) -> &'static [&'static str] {
        if self.discriminator.is_some() { ADVERSARIAL_DIAGNOSTICS } else { PPO_DIAGNOSTICS }
    }

    fn take_diagnostics(&mut self) -> Option<Vec<f64>> {
        if !std::mem::take(&mut self.fresh) {
            return None;
        }
        let (s, round) = self.latest.clone()?;
        let mut v = vec![
            f64::from(s.approx_kl), f64::from(s.clip_fraction), -f64::from(s.entropy), s.explained_variance, f64::from(s.policy_loss),
            f64::from(s.value_loss), s.learning_rate, s.update as f64, f64::from(s.behaviour_cloning_loss), f64::from(s.grad_norm), s.epochs as f64,
            f64::from(s.gamma), f64::from(s.ent_coef),
        ];
        if self.discriminator.is_some() {
            let d = round.unwrap_or_default();
            v.extend([f64::from(d.disc_loss), f64::from(d.expert_accuracy), f64::from(d.generator_accuracy), f64::from(d.mean_learned_reward)]);
        }
        Some(v)
    }

    /// The optimiser state beside each published version (a restarted learner continues
    /// from a stored policy with the moments that go with it); a discriminator's reward
    /// network, then its optimiser state, periodically and at the stop.
    fn save_state(&self, files: &StateFiles, at: SavePoint) -> Result<(), TrainError> {
        match at {
            SavePoint::Published(version) => self.algorithm.save_optimizer_state(&files.learner_state, version),
            SavePoint::Periodic | SavePoint::Stop => match &self.discriminator {
                Some(d) => {
                    d.model.save(&files.reward)?;
                    d.save_optimizer_state(&files.discriminator_state)
                }
                None => Ok(()),
            },
        }
    }

    /// An actor collects at most `1 + max_policy_lag` rollouts ahead of the learner, then
    /// waits for the next policy.
    fn actors_wait_for_policies(&self) -> bool {
        true
    }

    fn replay(&mut self) -> &mut dyn ReplayAccess {
        &mut self.replay
    }
}

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{CartPole, Env, VecEnv};
    use glidepath_proto::transport::{FrameSender, in_process};
    use glidepath_proto::wire::{FrameStream, Limits};
    use glidepath_replay::LocalReplay;

    use super::*;
    use crate::ppo::{Ppo, PpoConfig};

    /// Two actors' rollouts give the same update whichever arrives first.
    #[test]
    fn an_update_does_not_depend_on_the_order_rollouts_arrive_in() {
        let probe = CartPole::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        let one = PpoConfig { n_envs: 1, n_steps: 16, batch_size: 8, n_epochs: 2, normalize_obs: true, ..PpoConfig::default() };
        // Each actor's rollout from its own collector and environment, as in a job.
        let rollouts: Vec<_> = [1, 2]
            .iter()
            .map(|&seed| {
                let mut collector = Ppo::new(one.clone(), obs, act, 0).expect("ppo");
                collector.collect(&mut VecEnv::new(vec![CartPole::new()]).expect("env"), seed).expect("collect").rollout.to_batch(0, false)
            })
            .collect();
        let trained_hash = |order: [usize; 2]| {
            let (mut tx, rx) = in_process::channel();
            let replay = LocalReplay::new(ppo_replay_service(0, 16, 4, 1, Limits::default()).expect("replay"), Box::new(rx));
            let ppo = Ppo::new(PpoConfig { n_envs: 2, ..one.clone() }, obs, act, 7).expect("ppo");
            let mut trainer = PpoTrainer::new(OnPolicy::Ppo(ppo), replay, 0, 10_000);
            for (k, i) in order.into_iter().enumerate() {
                tx.send(&FrameStream::new(&format!("a/1/{k}")).transitions(rollouts[i].clone())).expect("send");
            }
            let tick = trainer.round(Duration::from_millis(50)).expect("round");
            assert_eq!((tick.updates, tick.rejected.len()), (1, 0));
            trainer.current_policy().expect("policy").meta.weights_sha256
        };
        assert_eq!(trained_hash([0, 1]), trained_hash([1, 0]));
    }

    /// A rollout of a version older than the learner's is trained on as stale (decoupled
    /// PPO), one of its version as the learner's own.
    #[test]
    fn a_rollout_of_an_older_version_is_trained_on_as_stale() {
        let probe = CartPole::new();
        let (obs, act) = (probe.observation_space(), probe.action_space());
        let config = PpoConfig { n_envs: 1, n_steps: 32, batch_size: 8, n_epochs: 2, ..PpoConfig::default() };
        // Collected by another network than the learner's, so behaviour ≠ proximal.
        let mut collector = Ppo::new(config.clone(), obs, act, 0).expect("ppo");
        let collected = collector.collect(&mut VecEnv::new(vec![CartPole::new()]).expect("env"), 1).expect("collect").rollout;
        let trained_hash = |tag: u64| {
            let (mut tx, rx) = in_process::channel();
            let replay = LocalReplay::new(ppo_replay_service(1, 16, 4, 1, Limits::default()).expect("replay"), Box::new(rx));
            let mut trainer = PpoTrainer::new(OnPolicy::Ppo(Ppo::new(config.clone(), obs, act, 7).expect("ppo")), replay, 1, 10_000);
            tx.send(&FrameStream::new("a/1/0").transitions(collected.to_batch(tag, false))).expect("send");
            assert_eq!(trainer.round(Duration::from_millis(50)).expect("round").updates, 1);
            trainer.current_policy().expect("policy").meta.weights_sha256
        };
        let direct_hash = |stale: bool| {
            let mut ppo = Ppo::new(config.clone(), obs, act, 7).expect("ppo");
            let mut rollout = Rollout::from_batch(collected.to_batch(0, false), 4, &ActionHead::for_space(act, "PPO").expect("head"), 32).expect("valid");
            rollout.stale = if stale { vec![true] } else { Vec::new() };
            ppo.update(&PolicyRollout { rollout, states: Vec::new() }).expect("update");
            ppo.policy().expect("policy").meta.weights_sha256
        };
        assert_ne!(direct_hash(true), direct_hash(false), "stale or not, the same update: the test shows nothing");
        assert_eq!(trained_hash(0), direct_hash(true), "a version-0 rollout at version 1");
        assert_eq!(trained_hash(1), direct_hash(false), "a version-1 rollout at version 1");
    }
}
