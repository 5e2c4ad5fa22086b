//! The learner side of the service's jobs: frames from the actors go into the replay
//! service — in this process ([`LocalReplay`](glidepath_replay::LocalReplay)) or in the
//! replay process ([`RemoteReplay`](glidepath_replay::RemoteReplay)), the loop is the same —
//! and new policies come out, each with the next policy version.
//!
//! - [`Learner`]: what every trainer offers the loop that drives it (Acme's learner
//!   interface): train for a while, the current policy, progress, diagnostics, saved state.
//! - [`Td3Trainer`]: TD3/DDPG gradient steps on sampled minibatches.
//! - [`PpoTrainer`]: PPO and recurrent-PPO updates on rollouts from the on-policy queue.

mod ppo;
mod td3;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use glidepath_proto::v1::EpisodeSummary;
use glidepath_proto::wire::Rejection;
use glidepath_replay::{AccessError, ReplayAccess};

pub use ppo::{OnPolicy, OnPolicyNetwork, PpoTrainer, learn_serially, ppo_replay_service};
pub use td3::{Td3Trainer, td3_replay_service};

use crate::checkpoint::Policy;
use crate::error::TrainError;

#[derive(Debug, thiserror::Error)]
pub enum TrainerError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error("replay service")]
    Replay(#[from] AccessError),
}

/// What the trainer has done so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrainerStats {
    pub transitions: u64,
    pub gradient_steps: u64,
    pub policy_version: u64,
    /// Environment steps the learner has trained from, those before a restart included
    /// (the x axis of its diagnostics).
    pub env_steps: u64,
    /// TD3: gradient steps per transition received after `learning_starts`. PPO: the
    /// share of the transitions received that updates trained on (stale and overflowed
    /// rollouts lower it).
    pub replay_ratio: f64,
}

/// What one `run_for` of a trainer produced.
#[derive(Default)]
pub struct TrainerTick {
    /// Newly published policies, oldest first.
    pub published: Vec<Policy>,
    pub episodes: Vec<EpisodeSummary>,
    /// Frames refused, with why (the replay ledger counts them too).
    pub rejected: Vec<Rejection>,
    /// Gradient steps (TD3) or updates (PPO) taken.
    pub updates: u64,
}

impl TrainerTick {
    fn absorb(&mut self, later: TrainerTick) {
        self.published.extend(later.published);
        self.episodes.extend(later.episodes);
        self.rejected.extend(later.rejected);
        self.updates += later.updates;
    }
}

/// How long a round waits for frames when it has nothing to train on.
const ROUND_WAIT: Duration = Duration::from_millis(20);

/// When a learner saves what a restarted one continues from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SavePoint {
    /// Just after this version was published (the PPO optimiser state goes with it).
    Published(u64),
    /// Every `checkpoints.learner_state_every_s` of training.
    Periodic,
    /// The job stops, or the process was told to terminate.
    Stop,
}

/// Where a learner keeps that state in its run directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StateFiles {
    /// TD3's networks, optimisers and counters; PPO's Adam moments and random stream.
    pub learner_state: PathBuf,
    /// A GAIL / AIRL discriminator's reward network: what a later stage's
    /// `[algorithm.learned_reward]` names.
    pub reward: PathBuf,
    /// That discriminator's Adam moments and random stream, saved after the reward file.
    pub discriminator_state: PathBuf,
}

impl StateFiles {
    pub fn in_run_dir(run_dir: &Path) -> Self {
        Self { learner_state: run_dir.join("learner-state"), reward: run_dir.join("reward.safetensors"), discriminator_state: run_dir.join("discriminator-state") }
    }
}

/// A learner as the service drives it: the same loop runs every algorithm, whether its
/// replay is in this process or in the replay process.
pub trait Learner {
    /// One round: let in what the replay received (waiting up to `wait` when there is
    /// nothing to train on), then a short burst of the updates that are due. The serial
    /// runner calls it with no wait until it trains nothing.
    fn round(&mut self, wait: Duration) -> Result<TrainerTick, TrainerError>;

    /// Receive from the replay and train for about `budget` of wall time. A learner whose
    /// actors wait for each policy ([`Self::actors_wait_for_policies`]) ends the tick
    /// with the round that published one, so they get it at once; the others publish at
    /// most once a tick (the newest), which keeps versions from outrunning the store's
    /// scoring of them.
    fn run_for(&mut self, budget: Duration) -> Result<TrainerTick, TrainerError> {
        let start = Instant::now();
        let mut tick = TrainerTick::default();
        let end_at_publication = self.actors_wait_for_policies();
        while start.elapsed() < budget && !(end_at_publication && !tick.published.is_empty()) {
            tick.absorb(self.round(ROUND_WAIT)?);
        }
        Ok(tick)
    }

    /// Whether the actors stop until the next policy arrives (synchronous on-policy
    /// rollouts) rather than act on with the one they hold (off-policy).
    fn actors_wait_for_policies(&self) -> bool {
        false
    }

    /// The policy to hand to actors now, tagged with the current version.
    fn current_policy(&self) -> Result<Policy, TrainError>;

    fn stats(&self) -> TrainerStats;

    /// The names of [`Self::take_diagnostics`]' values, fixed for the learner's life:
    /// Stable-Baselines3's where it logs the same figure (`train/approx_kl`, ...).
    fn diagnostic_names(&self) -> &'static [&'static str];

    /// What the updates since the last call measured, in the order of
    /// [`Self::diagnostic_names`]; `None` when no update ran since.
    fn take_diagnostics(&mut self) -> Option<Vec<f64>>;

    /// Save what a restarted learner continues from, as `at` calls for.
    fn save_state(&self, files: &StateFiles, at: SavePoint) -> Result<(), TrainError>;

    /// The replay service it trains from (SB3's `model.replay_buffer`): to inspect what
    /// the job sent and kept.
    fn replay(&mut self) -> &mut dyn ReplayAccess;
}

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{CartPole, Env};
    use glidepath_proto::transport::in_process;
    use glidepath_proto::wire::Limits;
    use glidepath_replay::LocalReplay;

    use super::*;
    use crate::ppo::{Ppo, PpoConfig};

    /// Publishes a policy on its third round, and counts its rounds.
    struct PublishesOnThirdRound {
        policy: Policy,
        rounds: u64,
        actors_wait: bool,
        replay: LocalReplay,
    }

    impl Learner for PublishesOnThirdRound {
        fn round(&mut self, _: Duration) -> Result<TrainerTick, TrainerError> {
            self.rounds += 1;
            let mut tick = TrainerTick::default();
            if self.rounds == 3 {
                tick.published.push(self.current_policy()?);
            }
            Ok(tick)
        }
        fn current_policy(&self) -> Result<Policy, TrainError> {
            Ok(Policy::from_bundle(&self.policy.to_bundle()?)?)
        }
        fn stats(&self) -> TrainerStats {
            TrainerStats::default()
        }
        fn diagnostic_names(&self) -> &'static [&'static str] {
            &[]
        }
        fn take_diagnostics(&mut self) -> Option<Vec<f64>> {
            None
        }
        fn save_state(&self, _: &StateFiles, _: SavePoint) -> Result<(), TrainError> {
            Ok(())
        }
        fn actors_wait_for_policies(&self) -> bool {
            self.actors_wait
        }
        fn replay(&mut self) -> &mut dyn ReplayAccess {
            &mut self.replay
        }
    }

    /// A replay nothing is sent to.
    fn idle_replay() -> LocalReplay {
        let service = ppo_replay_service(0, 1, 4, 1, Limits::default()).expect("replay service");
        LocalReplay::new(service, Box::new(in_process::channel().1))
    }

    /// Where the actors wait for each policy, a tick ends with the round that published
    /// it, not at the end of the budget; otherwise it runs its budget.
    #[test]
    fn a_tick_ends_at_a_publication_only_where_actors_wait_for_it() {
        let probe = CartPole::new();
        let ppo = Ppo::new(PpoConfig::default(), probe.observation_space(), probe.action_space(), 0).expect("ppo");
        let mut waiting = PublishesOnThirdRound { policy: ppo.policy().expect("policy"), rounds: 0, actors_wait: true, replay: idle_replay() };
        let tick = waiting.run_for(Duration::from_secs(3600)).expect("tick");
        assert_eq!((tick.published.len(), waiting.rounds), (1, 3));
        let mut acting_on = PublishesOnThirdRound { policy: ppo.policy().expect("policy"), rounds: 0, actors_wait: false, replay: idle_replay() };
        let tick = acting_on.run_for(Duration::from_millis(200)).expect("tick");
        assert!(tick.published.len() == 1 && acting_on.rounds > 3, "{} rounds", acting_on.rounds);
    }
}
