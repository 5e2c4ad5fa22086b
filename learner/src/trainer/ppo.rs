//! The learner side of a PPO job: rollouts from the replay service's on-policy queue,
//! the environments of several actors side by side ([`Rollout::concat`]), one update —
//! [`Ppo::update`], the code the in-process [`Ppo::learn`] runs — once they cover the
//! configuration's `n_envs` environments, and a new policy after every update.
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
//! [`AdversarialTrainer`](crate::adversarial::AdversarialTrainer) runs too.

use std::time::{Duration, Instant};

use glidepath_proto::wire::Limits;
use glidepath_replay::{ReplayAccess, ReplayService, Storage};

use super::{TrainerError, TrainerStats, TrainerTick};
use crate::adversarial::{Discriminator, DiscriminatorStats};
use crate::checkpoint::Policy;
use crate::error::TrainError;
use crate::ppo::Ppo;
use crate::rollout::Rollout;

/// How long pending rollouts wait for more before an update starts without them.
pub const ROLLOUT_PATIENCE: Duration = Duration::from_secs(2);

/// The replay service a PPO job needs: a queue of whole rollouts, at most `max_queued`,
/// of policies at most `max_policy_lag` versions old.
pub fn ppo_replay_service(max_policy_lag: u64, max_queued: usize, obs_dim: usize, act_dim: usize, limits: Limits) -> Result<ReplayService, TrainError> {
    ReplayService::new(&Storage::OnPolicy { max_policy_lag, max_queued }, obs_dim, act_dim, limits).map_err(TrainError::Replay)
}

pub struct PpoTrainer<R: ReplayAccess> {
    pub ppo: Ppo,
    /// GAIL / AIRL: the discriminator whose reward replaces the environment's.
    pub discriminator: Option<Discriminator>,
    /// What the discriminator's latest round did.
    pub last_round: Option<DiscriminatorStats>,
    pub replay: R,
    version: u64,
    pending: Vec<Rollout>,
    last_arrival: Instant,
    /// Transitions the updates trained on.
    trained: u64,
}

impl<R: ReplayAccess> PpoTrainer<R> {
    /// `first_version` is the version of the policy the actors start with; the linear
    /// schedules run over `total_timesteps` environment steps (the job's budget).
    pub fn new(mut ppo: Ppo, replay: R, first_version: u64, total_timesteps: u64) -> Self {
        ppo.total_timesteps = total_timesteps;
        Self { ppo, discriminator: None, last_round: None, replay, version: first_version, pending: Vec::new(), last_arrival: Instant::now(), trained: 0 }
    }

    /// Train on the discriminator's reward instead of the environment's (GAIL / AIRL).
    pub fn with_discriminator(mut self, discriminator: Discriminator) -> Self {
        self.discriminator = Some(discriminator);
        self
    }

    /// The policy to hand to actors now, tagged with the current version.
    pub fn current_policy(&self) -> Result<Policy, TrainError> {
        let mut p = self.ppo.policy()?;
        p.meta.policy_version = self.version;
        Ok(p)
    }

    pub fn stats(&self) -> TrainerStats {
        let transitions = self.replay.progress().received;
        TrainerStats { transitions, gradient_steps: self.ppo.updates, policy_version: self.version, replay_ratio: self.trained as f64 / transitions.max(1) as f64 }
    }

    fn pending_envs(&self) -> usize {
        self.pending.iter().map(|r| r.n_envs).sum()
    }

    /// Receive rollouts and update for about `budget` of wall time.
    pub fn run_for(&mut self, budget: Duration) -> Result<TrainerTick, TrainerError> {
        let start = Instant::now();
        let mut tick = TrainerTick::default();
        let c = &self.ppo.config;
        let (obs_dim, act_dim, n_steps, n_envs) = (self.ppo.net.obs_dim, self.ppo.net.head.action_dim(), c.n_steps, c.n_envs);
        while start.elapsed() < budget {
            let pumped = self.replay.pump(Duration::from_millis(if self.pending.is_empty() { 20 } else { 2 }))?;
            tick.episodes.extend(pumped.episodes);
            tick.rejected.extend(pumped.rejected);
            while self.pending_envs() < n_envs {
                let Some(batch) = self.replay.next_rollout(self.version)? else { break };
                match Rollout::from_batch(batch, obs_dim, act_dim, n_steps) {
                    Ok(r) => {
                        self.pending.push(r);
                        self.last_arrival = Instant::now();
                    }
                    Err(rejection) => tick.rejected.push(rejection),
                }
            }
            let due = self.pending_envs() >= n_envs || (!self.pending.is_empty() && self.last_arrival.elapsed() >= ROLLOUT_PATIENCE);
            if due {
                self.update()?;
                tick.published.push(self.current_policy()?);
            }
        }
        Ok(tick)
    }

    fn update(&mut self) -> Result<(), TrainError> {
        // Every pending rollout passed `from_batch` with this learner's `n_steps`, so they
        // always concatenate.
        let Some(mut rollout) = Rollout::concat(std::mem::take(&mut self.pending)) else { return Ok(()) };
        if let Some(norm) = &mut self.ppo.obs_norm {
            norm.stats.update(&rollout.env_obs);
        }
        self.ppo.timesteps += rollout.len() as u64;
        if let Some(d) = &mut self.discriminator {
            self.last_round = Some(d.round(&self.ppo, &mut rollout)?);
        }
        self.ppo.update(&rollout)?;
        self.trained += rollout.len() as u64;
        self.version += 1;
        Ok(())
    }
}
