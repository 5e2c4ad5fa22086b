//! The learner side of the service's jobs: frames from the actors go into the replay
//! service — in this process ([`LocalReplay`](glidepath_replay::LocalReplay)) or in the
//! replay process ([`RemoteReplay`](glidepath_replay::RemoteReplay)), the loop is the same —
//! and new policies come out, each with the next policy version.
//!
//! - [`Td3Trainer`]: TD3/DDPG gradient steps on sampled minibatches.
//! - [`PpoTrainer`]: PPO and recurrent-PPO updates on rollouts from the on-policy queue.

mod ppo;
mod td3;

use glidepath_proto::v1::EpisodeSummary;
use glidepath_proto::wire::Rejection;
use glidepath_replay::AccessError;

pub use ppo::{OnPolicy, PpoTrainer, ppo_replay_service};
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
}

