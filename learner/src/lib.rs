//! Glidepath learner: every learning algorithm of the papers, written so that the same
//! code runs in one process (tests, debugging) and behind the service's transport.
//!
//! - [`nn`]: networks on burn's `flex` backend, action distributions, gradient clipping.
//! - [`networks`]: the actor-critic, recurrent actor-critic, deterministic actor and critics.
//! - [`normalize`]: running observation normalisation and reward scaling.
//! - [`rollout`]: on-policy rollouts and GAE.
//! - [`ppo`]: PPO.
//! - [`adversarial`]: GAIL and AIRL with a PPO generator.
//! - [`recurrent_ppo`]: PPO with an LSTM policy.
//! - [`td3`]: TD3 and DDPG.
//! - [`verify`]: the multi-seed verification against published results.
//! - [`demonstrations`]: expert transitions and their MCAP files.
//! - [`eval`]: deterministic evaluation and rank correlation.
//! - [`plots`]: learning curves and heat maps for reports.
//! - [`checkpoint`]: the checkpoint format and [`Policy`], the inference API of actors.

pub mod adversarial;
pub mod checkpoint;
pub mod demonstrations;
pub mod error;
pub mod eval;
pub mod networks;
pub mod nn;
pub mod normalize;
pub mod plots;
pub mod ppo;
pub mod recurrent_ppo;
pub mod rollout;
pub mod schedule;
pub mod td3;
pub mod verify;

pub use checkpoint::{Policy, PolicyState};
pub use error::{ConfigError, TrainError};

/// Fix the number of threads burn's CPU backend computes with (its rayon pool). Call once,
/// before any network is built; actors sharing cores should pass 1.
pub fn set_threads(threads: usize) -> Result<(), rayon::ThreadPoolBuildError> {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build_global()
}
