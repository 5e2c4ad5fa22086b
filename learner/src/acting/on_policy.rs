//! The actor side of PPO: whole rollouts of `n_steps` steps of every environment,
//! collected by [`RolloutCollector`] — the loop [`Ppo::collect`](crate::ppo::Ppo::collect)
//! runs in one process — with the latest published policy.
//!
//! Pacing (Sample Factory's bounded policy lag, seen from the actor): the replay service
//! drops rollouts more than `max_policy_lag` versions older than the learner's policy, so
//! an actor collects at most `1 + max_policy_lag` rollouts with one policy version and
//! then waits for the next; with lag 0 this is synchronous PPO, where every rollout an
//! update trains on comes from the policy being updated.
//!
//! Observation normalisation: an actor normalises with the fixed statistics of the policy
//! it acts with and sends the raw observations along; the learner grows the statistics
//! from them and publishes them with its next policy.

use std::collections::BTreeMap;

use glidepath_actor::env::{EnvError, Tunable, VecEnv};
use glidepath_proto::v1::{EpisodeSummary, TransitionBatch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{ActorOutput, ServiceActor, apply_settings};
use crate::checkpoint::{CheckpointError, Policy};
use crate::error::TrainError;
use crate::normalize::RewardScaler;
use crate::ppo::PpoConfig;
use crate::rollout::{ObsNorm, RolloutCollector};

pub struct OnPolicyActor<E: Tunable> {
    env: VecEnv<E>,
    policy: Policy,
    collector: RolloutCollector,
    rng: ChaCha8Rng,
    seed: u64,
    rollouts_per_version: u64,
    rollouts_with_version: u64,
    phase: u32,
    steps: u64,
}

/// Refuse a policy that is not an actor-critic over the environment's spaces.
fn check(policy: &Policy, env: &VecEnv<impl Tunable>) -> Result<(), TrainError> {
    if let Some(e) = env.envs().first() {
        policy.check_spaces(e.observation_space(), e.action_space())?;
    }
    if policy.actor_critic().is_none() {
        return Err(CheckpointError::SpaceMismatch { which: "network", expected: "an actor-critic (PPO)".into(), found: policy.meta.algorithm.clone() }.into());
    }
    Ok(())
}

impl<E: Tunable> OnPolicyActor<E> {
    /// Rollouts of `config.n_steps` steps of each of `env`'s environments, discounted
    /// (for time-limit bootstraps and reward scaling) as `config` says.
    pub fn new(env: VecEnv<E>, policy: Policy, config: &PpoConfig, seed: u64, max_policy_lag: u64) -> Result<Self, TrainError> {
        check(&policy, &env)?;
        let scaler = config.normalize_reward.then(|| RewardScaler::new(env.num_envs(), config.gamma as f64));
        Ok(Self {
            collector: RolloutCollector::new(config.n_steps, config.gamma, scaler),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x0b_9011c7),
            seed,
            rollouts_per_version: 1 + max_policy_lag,
            rollouts_with_version: 0,
            phase: 0,
            steps: 0,
            policy,
            env,
        })
    }

    pub fn curriculum_phase(&self) -> u32 {
        self.phase
    }
}

impl<E: Tunable> ServiceActor for OnPolicyActor<E> {
    fn policy_version(&self) -> u64 {
        self.policy.meta.policy_version
    }

    fn may_act(&self) -> bool {
        self.rollouts_with_version < self.rollouts_per_version
    }

    fn set_policy(&mut self, policy: Policy) -> Result<Option<TransitionBatch>, TrainError> {
        check(&policy, &self.env)?;
        self.policy = policy;
        self.rollouts_with_version = 0;
        // Rollouts are sent whole: nothing is pending between them.
        Ok(None)
    }

    fn apply_curriculum(&mut self, phase: u32, settings: &BTreeMap<String, f64>) -> Result<(), EnvError> {
        apply_settings(&mut self.env, settings)?;
        self.phase = phase;
        Ok(())
    }

    fn act(&mut self) -> Result<ActorOutput, TrainError> {
        let Some((model, net)) = self.policy.actor_critic() else {
            unreachable!("set_policy and new accept actor-critic policies only")
        };
        let norm = ObsNorm::frozen(self.policy.meta.obs_normalizer.as_ref());
        let normalized = !norm.is_off();
        let mut outcomes = Vec::new();
        let rollout = self.collector.collect(&mut self.env, self.seed, model, &net.head, norm, &mut self.rng, |step| {
            for (e, info) in step.infos.iter().enumerate() {
                if step.terminated[e] || step.truncated[e] {
                    outcomes.push(E::outcome(info).unwrap_or(("", false)));
                }
            }
        })?;
        let version = self.policy_version();
        // The collector records episodes in the order they end, as `on_step` saw them.
        let episodes = rollout
            .episode_returns
            .iter()
            .zip(&rollout.episode_lengths)
            .zip(outcomes)
            .map(|((r, l), (outcome, success))| EpisodeSummary {
                policy_version: version,
                episode_return: *r,
                length: *l,
                outcome: outcome.to_owned(),
                success,
                curriculum_phase: self.phase,
            })
            .collect();
        self.steps += rollout.len() as u64;
        self.rollouts_with_version += 1;
        Ok(ActorOutput { batch: Some(rollout.to_batch(version, normalized)), episodes })
    }

    fn flush(&mut self) -> Option<TransitionBatch> {
        None
    }

    fn steps(&self) -> u64 {
        self.steps
    }
}
