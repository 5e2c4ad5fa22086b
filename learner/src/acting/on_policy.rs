//! The actor side of PPO and recurrent PPO: whole rollouts of `n_steps` steps of every
//! environment, collected by [`RolloutCollector`] — the loop
//! [`Ppo::collect`](crate::ppo::Ppo::collect) runs in one process — with the latest
//! published policy. A recurrent rollout carries the LSTM states it started from.
//!
//! Pacing (Sample Factory's bounded policy lag, seen from the actor): the replay service
//! drops rollouts more than `max_policy_lag` versions older than the learner's policy, so
//! an actor keeps at most `1 + max_policy_lag` rollouts ahead of the learner — sent and
//! not yet trained on, counting one trained per version the learner publishes (an update
//! takes one rollout of every actor) — and then waits for the next version; with lag 0
//! this is synchronous PPO, where every rollout an update trains on comes from the policy
//! being updated. With lag 1 an actor collects its next rollout while the new version
//! travels, and in the steady state sends one rollout per version, a version behind —
//! not two per version, half of which would arrive too old.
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
use crate::networks::{ActorCritic, RecurrentActorCritic};
use crate::ppo::PpoConfig;
use crate::rollout::{ObsNorm, RolloutCollector};
use crate::schedule::{StepSchedule, value_at_step};

/// The collection loop for the policy's network, chosen by the first policy.
enum Collector {
    FeedForward(RolloutCollector<ActorCritic>),
    Recurrent(RolloutCollector<RecurrentActorCritic>),
}

pub struct OnPolicyActor<E: Tunable> {
    env: VecEnv<E>,
    policy: Policy,
    collector: Collector,
    rng: ChaCha8Rng,
    seed: u64,
    /// Rollouts an actor may have ahead of the learner: `1 + max_policy_lag`.
    rollouts_ahead_allowed: u64,
    /// Rollouts sent and not yet trained on (by the versions published since).
    rollouts_ahead: u64,
    phase: u32,
    steps: u64,
    /// The discount's schedule, for the time-limit bootstraps of the policy's step.
    gamma: (f32, StepSchedule),
}

/// Refuse a policy over other spaces, or not of the network kind the actor collects
/// with (an actor-critic for PPO, a recurrent one for recurrent PPO).
fn check(policy: &Policy, env: &VecEnv<impl Tunable>, recurrent: bool) -> Result<(), TrainError> {
    if let Some(e) = env.envs().first() {
        policy.check_spaces(e.observation_space(), e.action_space())?;
    }
    let fits = if recurrent { policy.recurrent_actor_critic().is_some() } else { policy.actor_critic().is_some() };
    if !fits {
        let expected = if recurrent { "a recurrent actor-critic (recurrent PPO)" } else { "an actor-critic (PPO)" };
        return Err(CheckpointError::SpaceMismatch { which: "network", expected: expected.into(), found: policy.meta.algorithm.clone() }.into());
    }
    Ok(())
}

impl<E: Tunable> OnPolicyActor<E> {
    /// Rollouts of `config.n_steps` steps of each of `env`'s environments, discounted
    /// (for time-limit bootstraps and reward scaling) as `config` says; recurrent if
    /// `policy` is.
    pub fn new(env: VecEnv<E>, policy: Policy, config: &PpoConfig, seed: u64, max_policy_lag: u64) -> Result<Self, TrainError> {
        let recurrent = policy.recurrent_actor_critic().is_some();
        check(&policy, &env, recurrent)?;
        let scaler = config.normalize_reward.then(|| RewardScaler::new(env.num_envs(), config.gamma as f64));
        let collector = if recurrent {
            Collector::Recurrent(RolloutCollector::new(config.n_steps, config.gamma, scaler))
        } else {
            Collector::FeedForward(RolloutCollector::new(config.n_steps, config.gamma, scaler))
        };
        Ok(Self {
            collector,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x0b_9011c7),
            seed,
            rollouts_ahead_allowed: 1 + max_policy_lag,
            rollouts_ahead: 0,
            phase: 0,
            steps: 0,
            gamma: (config.gamma, config.gamma_schedule.clone()),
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

    /// On-policy actors are paced by their rollouts (at most `1 + max_policy_lag` ahead of
    /// the learner), not by a step budget: nothing to change.
    fn set_pace(&mut self, _steps_per_version: Option<u64>) {}

    fn may_act(&self) -> bool {
        self.rollouts_ahead < self.rollouts_ahead_allowed
    }

    fn set_policy(&mut self, policy: Policy) -> Result<Option<TransitionBatch>, TrainError> {
        check(&policy, &self.env, matches!(self.collector, Collector::Recurrent(_)))?;
        // Each version published since the last one trained on one rollout of ours.
        let published = policy.meta.policy_version.saturating_sub(self.policy.meta.policy_version);
        self.rollouts_ahead = self.rollouts_ahead.saturating_sub(published);
        self.policy = policy;
        // Rollouts are sent whole: nothing is pending between them.
        Ok(None)
    }

    fn apply_curriculum(&mut self, phase: u32, settings: &BTreeMap<String, f64>) -> Result<(), EnvError> {
        apply_settings(&mut self.env, settings)?;
        self.phase = phase;
        Ok(())
    }

    fn act(&mut self) -> Result<ActorOutput, TrainError> {
        let norm = ObsNorm::frozen(self.policy.meta.obs_normalizer.as_ref());
        let normalized = !norm.is_off();
        let mut outcomes = Vec::new();
        let on_step = |step: &glidepath_actor::env::VecStep<E::Info>| {
            for (e, info) in step.infos.iter().enumerate() {
                if step.terminated[e] || step.truncated[e] {
                    outcomes.push(E::outcome(info).unwrap_or(("", false)));
                }
            }
        };
        // γ where the learner stood when it published this policy; the learner's own
        // (a rollout later) discounts the advantages.
        let gamma = value_at_step(&self.gamma.1, f64::from(self.gamma.0), self.policy.meta.training_step) as f32;
        const CHECKED: &str = "new and set_policy accept only policies of the collector's network kind";
        let data = match &mut self.collector {
            Collector::FeedForward(c) => {
                c.gamma = gamma;
                let Some((model, net)) = self.policy.actor_critic() else { unreachable!("{CHECKED}") };
                c.collect(&mut self.env, self.seed, model, &net.head, norm, &mut self.rng, on_step)?
            }
            Collector::Recurrent(c) => {
                c.gamma = gamma;
                let Some((model, net)) = self.policy.recurrent_actor_critic() else { unreachable!("{CHECKED}") };
                c.collect(&mut self.env, self.seed, model, &net.head, norm, &mut self.rng, on_step)?
            }
        };
        let initial_states = data.initial_states();
        let rollout = data.rollout;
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
        self.rollouts_ahead += 1;
        let mut batch = rollout.to_batch(version, normalized);
        batch.recurrent_state = initial_states;
        Ok(ActorOutput { batch: Some(batch), episodes })
    }

    fn flush(&mut self) -> Option<TransitionBatch> {
        None
    }

    fn steps(&self) -> u64 {
        self.steps
    }
}

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{CartPole, Env, VecEnv};

    use super::*;
    use crate::ppo::Ppo;

    #[test]
    fn an_actor_keeps_at_most_one_plus_the_lag_rollouts_ahead_of_the_learner() {
        let probe = CartPole::new();
        let config = PpoConfig { n_envs: 2, n_steps: 8, batch_size: 16, ..PpoConfig::default() };
        let ppo = Ppo::new(config.clone(), probe.observation_space(), probe.action_space(), 0).expect("ppo");
        let version = |v: u64| {
            let mut p = ppo.policy().expect("policy");
            p.meta.policy_version = v;
            p
        };
        for lag in [0, 1] {
            let env = VecEnv::new(vec![CartPole::new(), CartPole::new()]).expect("envs");
            let mut actor = OnPolicyActor::new(env, version(3), &config, 1, lag).expect("actor");
            for _ in 0..=lag {
                assert!(actor.may_act(), "lag {lag}: a rollout ahead is allowed");
                assert!(actor.act().expect("collects").batch.is_some_and(|b| b.policy_version == 3));
            }
            assert!(!actor.may_act(), "lag {lag}: {} rollouts ahead, it waits", lag + 1);
            // The learner trained on one of them and published: one more, and no more.
            actor.set_policy(version(4)).expect("policy");
            assert!(actor.may_act());
            actor.act().expect("collects");
            assert!(!actor.may_act(), "lag {lag}: one rollout per version in the steady state, not {}", lag + 1);
            // Versions it never saw (it was slow to fetch) trained on its older rollouts.
            actor.set_policy(version(7)).expect("policy");
            for _ in 0..=lag {
                assert!(actor.may_act());
                actor.act().expect("collects");
            }
            assert!(!actor.may_act(), "lag {lag}: never more than {} ahead", lag + 1);
        }
    }
}
