//! The actor side of the off-policy learners (TD3, DDPG): step a [`VecEnv`] with the
//! latest published [`Policy`] plus the algorithm's [`Explorer`].
//!
//! Pacing: an actor left alone outruns a TD3 learner by orders of magnitude (Pendulum
//! steps take microseconds, gradient steps milliseconds), which would cut the replay
//! ratio — and sample efficiency — far below the configuration's. With
//! `steps_per_version` set, an actor takes at most that many steps with one policy
//! version after its warm-up; [`ServiceActor::may_act`] then says to wait for the next
//! publication (the caller flushes the partial batch first, so the learner can reach it).
//! This is the rate limiting of Reverb's sample-to-insert ratio, carried by the policy
//! stream that actors watch anyway.
//!
//! Transitions are the ones [`Td3::learn`](crate::td3::Td3::learn) stores in-process:
//! actions in the normalised box, `next_obs` the real last observation where an episode
//! ended, `terminated` only for terminal states (time-limit cuts bootstrap).

use std::collections::BTreeMap;

use glidepath_actor::env::{EnvError, Tunable, VecEnv};
use glidepath_proto::v1::{EpisodeSummary, TransitionBatch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{ActorOutput, ServiceActor, apply_settings};
use crate::checkpoint::Policy;
use crate::error::TrainError;
use crate::td3::{Explorer, Td3Config};

pub struct OffPolicyActor<E: Tunable> {
    env: VecEnv<E>,
    obs: Vec<f32>,
    policy: Policy,
    explorer: Explorer,
    rng: ChaCha8Rng,
    batch_len: usize,
    pending: TransitionBatch,
    returns: Vec<f64>,
    lengths: Vec<u32>,
    /// Per environment: transitions in the pending batch since its last episode ended.
    open: Vec<u32>,
    steps_per_version: Option<u64>,
    steps_with_version: u64,
    /// The curriculum phase whose settings the environments run, stamped on episodes.
    phase: u32,
    /// Environment steps taken (summed over environments).
    pub steps: u64,
}

impl<E: Tunable> OffPolicyActor<E> {
    /// `batch_len` transitions per batch (rounded up to whole steps of all environments).
    pub fn new(mut env: VecEnv<E>, policy: Policy, config: &Td3Config, seed: u64, batch_len: usize) -> Result<Self, TrainError> {
        let space_check = env.envs().first().map(|e| policy.check_spaces(e.observation_space(), e.action_space()));
        if let Some(Err(e)) = space_check {
            return Err(TrainError::Checkpoint(e));
        }
        let n = env.num_envs();
        let obs = env.reset(Some(seed))?;
        let explorer = Explorer::new(config, n, env.act_dim());
        Ok(Self {
            obs,
            policy,
            explorer,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_ac70),
            batch_len: batch_len.max(1).div_ceil(n) * n,
            pending: TransitionBatch::default(),
            returns: vec![0.0; n],
            lengths: vec![0; n],
            open: vec![0; n],
            steps_per_version: None,
            steps_with_version: 0,
            phase: 0,
            steps: 0,
            env,
        })
    }

    /// The curriculum phase the environments run.
    pub fn curriculum_phase(&self) -> u32 {
        self.phase
    }

    /// Transitions of episodes still running (lost if the actor stops now).
    pub fn open_transitions(&self) -> u64 {
        self.lengths.iter().map(|&l| u64::from(l)).sum()
    }

    /// Take at most `steps` steps (summed over environments) per policy version after
    /// the warm-up; `None` runs free.
    pub fn pace(mut self, steps_per_version: Option<u64>) -> Self {
        self.steps_per_version = steps_per_version;
        self
    }

    fn take_pending(&mut self) -> Option<TransitionBatch> {
        if self.pending.len == 0 {
            return None;
        }
        self.pending.open_episode_transitions = self.open.iter().sum();
        self.open.fill(0);
        Some(std::mem::take(&mut self.pending))
    }

    /// Step every environment once.
    fn step(&mut self) -> Result<ActorOutput, TrainError> {
        let (o, d, n) = (self.env.obs_dim(), self.env.act_dim(), self.env.num_envs());
        if !self.explorer.in_warm_up() {
            self.steps_with_version += n as u64;
        }
        let Self { explorer, rng, policy, obs, .. } = self;
        let mut failure = None;
        let actions = explorer.actions(rng, || {
            policy.normalized_actions(obs).unwrap_or_else(|e| {
                failure = Some(e);
                vec![0.0; n * d]
            })
        });
        if let Some(e) = failure {
            return Err(TrainError::Checkpoint(e));
        }
        let env_actions: Vec<f32> = actions.chunks(d).flat_map(|a| self.policy.to_env_action(a)).collect();
        let step = self.env.step(&env_actions)?;
        let version = self.policy_version();
        let mut out = ActorOutput::default();
        let b = &mut self.pending;
        if b.len == 0 {
            *b = TransitionBatch { policy_version: version, obs_dim: o as u32, act_dim: d as u32, ..TransitionBatch::default() };
        }
        for e in 0..n {
            let done = step.terminated[e] || step.truncated[e];
            b.obs.extend(&self.obs[e * o..(e + 1) * o]);
            b.actions.extend(&actions[e * d..(e + 1) * d]);
            b.rewards.push(step.rewards[e] as f32);
            b.next_obs.extend(step.final_obs[e].as_deref().unwrap_or(&step.obs[e * o..(e + 1) * o]));
            b.terminated.push(step.terminated[e]);
            b.truncated.push(step.truncated[e]);
            b.len += 1;
            self.returns[e] += step.rewards[e];
            self.lengths[e] += 1;
            self.open[e] = if done { 0 } else { self.open[e] + 1 };
            if done {
                let (outcome, success) = E::outcome(&step.infos[e]).unwrap_or(("", false));
                out.episodes.push(EpisodeSummary {
                    policy_version: version,
                    episode_return: std::mem::take(&mut self.returns[e]),
                    length: std::mem::take(&mut self.lengths[e]),
                    outcome: outcome.to_owned(),
                    success,
                    curriculum_phase: self.phase,
                });
                self.explorer.episode_ended(e);
            }
        }
        self.obs = step.obs;
        self.steps += n as u64;
        if self.pending.len as usize >= self.batch_len {
            out.batch = self.take_pending();
        }
        Ok(out)
    }
}

impl<E: Tunable> ServiceActor for OffPolicyActor<E> {
    fn policy_version(&self) -> u64 {
        self.policy.meta.policy_version
    }

    fn set_pace(&mut self, steps_per_version: Option<u64>) {
        self.steps_per_version = steps_per_version;
    }

    fn may_act(&self) -> bool {
        self.explorer.in_warm_up() || self.steps_per_version.is_none_or(|budget| self.steps_with_version < budget)
    }

    fn set_policy(&mut self, policy: Policy) -> Result<Option<TransitionBatch>, TrainError> {
        if let Some(e) = self.env.envs().first() {
            policy.check_spaces(e.observation_space(), e.action_space()).map_err(TrainError::Checkpoint)?;
        }
        let cut = self.take_pending();
        self.policy = policy;
        self.steps_with_version = 0;
        Ok(cut)
    }

    fn apply_curriculum(&mut self, phase: u32, settings: &BTreeMap<String, f64>) -> Result<(), EnvError> {
        apply_settings(&mut self.env, settings)?;
        self.phase = phase;
        Ok(())
    }

    fn act(&mut self) -> Result<ActorOutput, TrainError> {
        self.step()
    }

    fn flush(&mut self) -> Option<TransitionBatch> {
        self.take_pending()
    }

    fn steps(&self) -> u64 {
        self.steps
    }
}
