//! The actor side of the service's learners, as actor processes run it: step a
//! [`VecEnv`](glidepath_actor::env::VecEnv) with the latest published
//! [`Policy`] and cut what it produced into [`TransitionBatch`]es tagged with the policy
//! version that chose their actions. Nothing here knows the transport; the caller sends
//! the batches.
//!
//! - [`OffPolicyActor`] (TD3, DDPG): transitions plus the algorithm's exploration noise,
//!   batch by batch.
//! - [`OnPolicyActor`] (PPO): whole rollouts, through the same collection loop
//!   [`Ppo::collect`](crate::ppo::Ppo::collect) runs in one process.

mod off_policy;
mod on_policy;

use std::collections::BTreeMap;

use glidepath_actor::env::{EnvError, Tunable, VecEnv};
use glidepath_proto::v1::{EpisodeSummary, TransitionBatch};

pub use off_policy::OffPolicyActor;
pub use on_policy::OnPolicyActor;

use crate::checkpoint::Policy;
use crate::error::TrainError;

/// What one [`ServiceActor::act`] produced.
#[derive(Debug, Default)]
pub struct ActorOutput {
    /// A full batch, when this call completed one.
    pub batch: Option<TransitionBatch>,
    /// Episodes that ended.
    pub episodes: Vec<EpisodeSummary>,
}

/// What an actor process drives, whichever algorithm's actor it is.
pub trait ServiceActor {
    /// The version of the policy acting now.
    fn policy_version(&self) -> u64;
    /// Whether the actor may act now, or should wait for a newer policy (paced to the
    /// learner).
    fn may_act(&self) -> bool;
    /// Act with `policy` from now on; a partial batch in progress is cut and returned, so
    /// every batch carries exactly one policy version.
    fn set_policy(&mut self, policy: Policy) -> Result<Option<TransitionBatch>, TrainError>;
    /// Run curriculum `phase` with `settings` from each environment's next episode on.
    fn apply_curriculum(&mut self, phase: u32, settings: &BTreeMap<String, f64>) -> Result<(), EnvError>;
    /// One step of every environment (off-policy) or one whole rollout (on-policy).
    fn act(&mut self) -> Result<ActorOutput, TrainError>;
    /// The partial batch in progress, if any (before the actor stops).
    fn flush(&mut self) -> Option<TransitionBatch>;
    /// Environment steps taken (summed over environments).
    fn steps(&self) -> u64;
    /// Take at most `steps_per_version` steps per policy version from now on (`None`:
    /// free), as the coordinator divides the job's pace among the actors alive.
    fn set_pace(&mut self, steps_per_version: Option<u64>);
}

/// Curriculum settings into every environment, from each one's next episode on (episodes
/// already running finish under the old settings, as the paper's phases do).
fn apply_settings<E: Tunable>(env: &mut VecEnv<E>, settings: &BTreeMap<String, f64>) -> Result<(), EnvError> {
    env.envs_mut().iter_mut().try_for_each(|e| e.apply_settings(settings))
}
