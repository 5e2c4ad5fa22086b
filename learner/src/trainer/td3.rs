//! The learner side of a TD3/DDPG job: gradient steps run at the configuration's replay
//! ratio on minibatches the replay service samples;
//! every `publish_every` gradient steps a new [`Policy`] is published with the next
//! policy version. In-process training ([`Td3::learn`]) is this trainer too, driven by
//! the serial runner.
//!
//! Replay ratio: SB3's TD3 takes `gradient_steps` steps every `train_freq` steps of
//! `n_envs` environments. Here the trainer takes at most
//! `gradient_steps / (train_freq · n_envs)` gradient steps per transition received after
//! `learning_starts` (the same count, spread evenly), and waits for transitions when it
//! is ahead. Actors are not slowed
//! when the learner falls behind: the ratio reached is reported ([`TrainerStats`]).

use std::time::{Duration, Instant};

use glidepath_proto::wire::Limits;
use glidepath_replay::{AccessError, ReplayAccess, ReplayProgress, ReplayService, Storage};
use rand::Rng;

use super::{Learner, SavePoint, StateFiles, TrainerError, TrainerStats, TrainerTick};
use crate::checkpoint::Policy;
use crate::error::{ConfigError, TrainError};
use crate::td3::{Td3, Td3Config, Td3Step};

pub struct Td3Trainer<R: ReplayAccess> {
    pub td3: Td3,
    pub replay: R,
    publish_every: u64,
    version: u64,
    target_ratio: f64,
    /// Gradient steps the learner had taken before this trainer (a restored state): the
    /// replay ratio counts from here, against the transitions this replay has received.
    start_gradient_steps: u64,
    start_timesteps: u64,
    /// The replay process the counts above refer to (0: not yet known).
    incarnation: u64,
    /// Whether that replay is a restarted one: see [`Self::follow_replay_restart`].
    after_restart: bool,
    /// While a restored learner, or one whose replay restarted, cannot train yet: the
    /// transitions the replay had received, and when, at the last publication.
    refill: Option<(u64, Instant)>,
    /// The gradient steps since the diagnostics were last taken.
    since_taken: StepMeans,
    /// The actor loss last reported (NaN before the first actor step).
    last_actor_loss: f64,
}

/// Sums over gradient steps, for their means.
#[derive(Clone, Copy, Debug, Default)]
struct StepMeans {
    steps: u32,
    critic_loss: f64,
    mean_q: f64,
    actor_steps: u32,
    actor_loss: f64,
}

impl StepMeans {
    fn add(&mut self, s: &Td3Step) {
        self.steps += 1;
        self.critic_loss += f64::from(s.critic_loss);
        self.mean_q += f64::from(s.mean_q);
        if let Some(a) = s.actor_loss {
            self.actor_steps += 1;
            self.actor_loss += f64::from(a);
        }
    }
}

/// Stable-Baselines3's TD3 names, and the critic's mean Q estimate on the minibatches.
const DIAGNOSTICS: &[&str] = &["train/critic_loss", "train/actor_loss", "train/mean_q", "train/n_updates", "train/learning_rate", "train/replay_ratio"];

/// The replay service a TD3 job needs (the same for the in-process and the replay-process
/// set-up): off-policy storage sized and discounted as the configuration says.
pub fn td3_replay_service(c: &Td3Config, obs_dim: usize, act_dim: usize, limits: Limits) -> Result<ReplayService, TrainError> {
    let storage = Storage::OffPolicy { capacity: c.buffer_size, priority: c.prioritized_replay, gamma: c.gamma };
    ReplayService::new(&storage, obs_dim, act_dim, limits).map_err(TrainError::Replay)
}

impl<R: ReplayAccess> Td3Trainer<R> {
    /// `first_version` is the version of the policy the actors start with; published
    /// versions count up from it, so a restarted learner never reuses one.
    pub fn new(td3: Td3, replay: R, publish_every: u64, first_version: u64) -> Result<Self, TrainError> {
        let c = &td3.config;
        if publish_every == 0 {
            return Err(ConfigError::new("publish_every", "must be at least 1").into());
        }
        let target_ratio = c.gradient_steps as f64 / (c.train_freq * c.n_envs) as f64;
        let (start_gradient_steps, start_timesteps) = (td3.gradient_steps, td3.timesteps);
        let incarnation = replay.progress().incarnation;
        // A restored learner may face paced actors (its replay restarted shortly before it
        // did, say): it too publishes while it cannot train (`follow_replay_restart`).
        let refill = (td3.gradient_steps > 0).then(|| (0, Instant::now()));
        Ok(Self { td3, replay, publish_every, version: first_version, target_ratio, start_gradient_steps, start_timesteps, incarnation, after_restart: false, refill, since_taken: StepMeans::default(), last_actor_loss: f64::NAN })
    }

    pub fn stats(&self) -> TrainerStats {
        let transitions = self.replay.progress().received;
        let after_start = transitions.saturating_sub(self.td3.config.learning_starts as u64).max(1);
        TrainerStats {
            transitions,
            gradient_steps: self.td3.gradient_steps,
            policy_version: self.version,
            env_steps: self.td3.timesteps,
            replay_ratio: (self.td3.gradient_steps - self.start_gradient_steps) as f64 / after_start as f64,
        }
    }

    /// The policy to hand to actors now, tagged with the current version.
    pub fn current_policy(&self) -> Result<Policy, TrainError> {
        let mut p = self.td3.policy()?;
        p.meta.policy_version = self.version;
        Ok(p)
    }

    /// Transitions the replay must have received before training starts.
    fn warm_up(&self) -> u64 {
        if self.after_restart { 0 } else { self.td3.config.learning_starts as u64 }
    }

    fn gradient_steps_allowed(&self) -> u64 {
        let c = &self.td3.config;
        let ReplayProgress { received, stored, .. } = self.replay.progress();
        let warm_up = self.warm_up();
        if received < warm_up || stored < c.batch_size {
            return 0;
        }
        let due = ((received - warm_up) as f64 * self.target_ratio).floor() as u64;
        due.saturating_sub(self.td3.gradient_steps - self.start_gradient_steps)
    }

    /// A restarted replay process holds nothing and counts from zero; the learner — its
    /// networks, optimiser state and step counters — goes on unchanged. The replay ratio
    /// counts from here against the new replay's transitions, with no second warm-up:
    /// the actors, past theirs, are paced to published versions, so waiting for
    /// `learning_starts` fresh transitions would wait for ever. For the same reason,
    /// until the new ring holds a minibatch (and training, so publishing, can resume) the
    /// policy is published again under a new version — at once, then whenever the actors
    /// have sent what one version allows them, or a second has passed — each time giving
    /// every actor a fresh budget. A restored learner does the same while its warm-up
    /// holds it. Returns the policy to publish, if any.
    fn follow_replay_restart(&mut self) -> Result<Option<Policy>, TrainError> {
        let ReplayProgress { received, stored, incarnation } = self.replay.progress();
        if incarnation != self.incarnation {
            let first_seen = self.incarnation == 0;
            self.incarnation = incarnation;
            if !first_seen {
                self.after_restart = true;
                self.start_gradient_steps = self.td3.gradient_steps;
                self.start_timesteps = self.td3.timesteps;
                self.refill = Some((received, Instant::now()));
                return self.publish_again().map(Some);
            }
        }
        let Some((then, when)) = self.refill else { return Ok(None) };
        if stored >= self.td3.config.batch_size && received >= self.warm_up() {
            self.refill = None;
            return Ok(None);
        }
        let per_version = (self.publish_every as f64 / self.target_ratio).ceil() as u64;
        if received >= then + per_version || when.elapsed() >= Duration::from_secs(1) {
            self.refill = Some((received, Instant::now()));
            return self.publish_again().map(Some);
        }
        Ok(None)
    }

    /// The current networks under the next version.
    fn publish_again(&mut self) -> Result<Policy, TrainError> {
        self.version += 1;
        self.current_policy()
    }

    /// One round: receive (waiting up to `wait` only when no training is due), then at
    /// most a short burst of the gradient steps due, so frames keep being drained between
    /// bursts.
    pub fn round(&mut self, wait: Duration) -> Result<TrainerTick, TrainerError> {
        let mut tick = TrainerTick::default();
        let wait = if self.gradient_steps_allowed() > 0 { Duration::ZERO } else { wait };
        let pumped = self.replay.pump(wait)?;
        tick.episodes.extend(pumped.episodes);
        tick.rejected.extend(pumped.rejected);
        tick.published.extend(self.follow_replay_restart()?);
        self.td3.timesteps = self.start_timesteps + self.replay.progress().received;
        let mut publish = false;
        for _ in 0..self.gradient_steps_allowed().min(8) {
            let seed = self.td3.rng().random();
            let batch = match self.replay.sample(self.td3.config.batch_size, self.td3.beta(), seed) {
                Ok(b) => b,
                // The replay restarted: re-read its (new) counts before sampling again.
                Err(AccessError::Reconnected { .. }) => break,
                Err(e) => return Err(e.into()),
            };
            let (step, td) = self.td3.train_on(&batch)?;
            self.since_taken.add(&step);
            tick.updates += 1;
            // Uniform replay has no priorities to update: one call per gradient step
            // (an RPC to a replay process), not two.
            let reattached = match self.td3.config.prioritized_replay.is_some().then(|| self.replay.update_priorities(&batch.indices, &td)) {
                None | Some(Ok(())) => false,
                Some(Err(AccessError::Reconnected { .. })) => true,
                Some(Err(e)) => return Err(e.into()),
            };
            publish |= self.td3.gradient_steps % self.publish_every == 0;
            // A restarted replay holds too little to sample yet: back to pumping.
            if reattached {
                break;
            }
        }
        // One publication per burst at most: a burst is shorter than `publish_every` in
        // the service, and in the serial runner (which publishes every step) only the
        // newest policy acts.
        if publish {
            self.version += 1;
            tick.published.push(self.current_policy()?);
        }
        Ok(tick)
    }
}

impl<R: ReplayAccess> Learner for Td3Trainer<R> {
    fn round(&mut self, wait: Duration) -> Result<TrainerTick, TrainerError> {
        Td3Trainer::round(self, wait)
    }

    fn current_policy(&self) -> Result<Policy, TrainError> {
        Td3Trainer::current_policy(self)
    }

    fn stats(&self) -> TrainerStats {
        Td3Trainer::stats(self)
    }

    fn diagnostic_names(&self) -> &'static [&'static str] {
        DIAGNOSTICS
    }

    fn take_diagnostics(&mut self) -> Option<Vec<f64>> {
        let m = std::mem::take(&mut self.since_taken);
        if m.steps == 0 {
            return None;
        }
        let n = f64::from(m.steps);
        // No actor step among them (fewer steps than policy_delay): the last actor loss.
        if m.actor_steps > 0 {
            self.last_actor_loss = m.actor_loss / f64::from(m.actor_steps);
        }
        let c = &self.td3.config;
        Some(vec![m.critic_loss / n, self.last_actor_loss, m.mean_q / n, self.td3.gradient_steps as f64, c.actor_lr, self.stats().replay_ratio])
    }

    /// The whole training state (networks, targets, Adam moments, counters, random
    /// stream) periodically and at the stop; publications carry no state of their own.
    fn save_state(&self, files: &StateFiles, at: SavePoint) -> Result<(), TrainError> {
        match at {
            SavePoint::Published(_) => Ok(()),
            SavePoint::Periodic | SavePoint::Stop => self.td3.save_training_state(&files.learner_state),
        }
    }

    fn replay(&mut self) -> &mut dyn ReplayAccess {
        &mut self.replay
    }
}
