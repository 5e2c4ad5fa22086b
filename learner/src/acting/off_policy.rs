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
//! Transitions: actions in the normalised box, `next_obs` the real last observation where
//! an episode ended, `terminated` only for terminal states (time-limit cuts bootstrap).
//! With `n_step` > 1 the actor folds each environment's steps into n-step transitions
//! before sending them (Ape-X's actors do the same), so the replay stores and the learner
//! trains on exactly what [`Td3::learn`](crate::td3::Td3::learn), which runs this actor,
//! trains on in one process.

use std::collections::BTreeMap;

use glidepath_actor::env::{EnvError, Tunable, VecEnv};
use glidepath_proto::v1::{EpisodeSummary, TransitionBatch};
use glidepath_replay::{NStep, Transition};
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
    /// Per environment: the window of steps an n-step transition is folded from.
    nstep: Vec<NStep>,
    /// Whether batches carry each transition's discount (n-step) or leave it to γ.
    n_step_discounts: bool,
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
            nstep: (0..n).map(|_| NStep::new(config.n_step, config.gamma)).collect(),
            n_step_discounts: config.n_step > 1,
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

    fn append(&mut self, t: &Transition, truncated: bool) {
        let b = &mut self.pending;
        b.obs.extend(&t.obs);
        b.actions.extend(&t.action);
        b.rewards.push(t.reward);
        b.next_obs.extend(&t.next_obs);
        b.terminated.push(t.terminated);
        b.truncated.push(truncated);
        if self.n_step_discounts {
            b.discounts.push(t.discount);
        }
        b.len += 1;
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
        if self.pending.len == 0 {
            self.pending = TransitionBatch { policy_version: version, obs_dim: o as u32, act_dim: d as u32, ..TransitionBatch::default() };
        }
        for e in 0..n {
            let done = step.terminated[e] || step.truncated[e];
            let one_step = Transition {
                obs: self.obs[e * o..(e + 1) * o].to_vec(),
                action: actions[e * d..(e + 1) * d].to_vec(),
                reward: step.rewards[e] as f32,
                next_obs: step.final_obs[e].clone().unwrap_or_else(|| step.obs[e * o..(e + 1) * o].to_vec()),
                terminated: step.terminated[e],
                discount: 0.0,
            };
            let ready = self.nstep[e].push(one_step, done);
            let emitted = ready.len() as u32;
            for t in ready {
                self.append(&t, done && !step.terminated[e]);
            }
            self.returns[e] += step.rewards[e];
            self.lengths[e] += 1;
            self.open[e] = if done { 0 } else { self.open[e] + emitted };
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

    /// The partial batch, with every environment's n-step window folded into shorter
    /// transitions (each a valid k-step target, bootstrapping from its last state), so
    /// nothing stepped is held back when the actor pauses or stops.
    fn flush(&mut self) -> Option<TransitionBatch> {
        let held: Vec<Transition> = self.nstep.iter_mut().flat_map(NStep::drain).collect();
        if !held.is_empty() && self.pending.len == 0 {
            let (o, d) = (self.env.obs_dim() as u32, self.env.act_dim() as u32);
            self.pending = TransitionBatch { policy_version: self.policy_version(), obs_dim: o, act_dim: d, ..TransitionBatch::default() };
        }
        for t in &held {
            self.append(t, false);
        }
        self.take_pending()
    }

    fn steps(&self) -> u64 {
        self.steps
    }
}

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{Env, Pendulum};
    use glidepath_proto::wire::{self, FrameStream, Limits};
    use glidepath_proto::v1::frame::Body;

    use super::*;
    use crate::td3::Td3;

    /// Three-step returns folded by the actor: each transition's reward is the discounted
    /// sum of its three steps and its discount γ³, and a flush sends the window's
    /// shorter tails, so every step taken reaches the replay exactly once.
    #[test]
    fn n_step_transitions_are_folded_before_they_are_sent() {
        let p = Pendulum::new();
        let config = Td3Config { n_step: 3, gamma: 0.9, learning_starts: 0, actor_hidden: vec![8], critic_hidden: vec![8], ..Td3Config::pendulum() };
        let td3 = Td3::new(config.clone(), p.observation_space(), p.action_space(), 0).expect("td3");
        let actor_with = |config: &Td3Config| OffPolicyActor::new(VecEnv::new(vec![Pendulum::new()]).expect("env"), td3.policy().expect("policy"), config, 5, 1000).expect("actor");
        let mut reference = actor_with(&Td3Config { n_step: 1, ..config.clone() });
        let mut actor = actor_with(&config);
        for _ in 0..5 {
            assert!(actor.act().expect("acts").batch.is_none());
            reference.act().expect("acts");
        }
        let (folded, steps) = (actor.flush().expect("a batch"), reference.flush().expect("a batch"));
        assert_eq!(folded.len, 5, "every step once");
        assert_eq!(folded.discounts, [0.9f32.powi(3), 0.9f32.powi(3), 0.9f32.powi(3), 0.9f32.powi(2), 0.9]);
        assert!(steps.discounts.is_empty(), "one-step batches leave the discount to the replay");
        let r = &steps.rewards;
        let expected = r[0] + 0.9 * r[1] + 0.81 * r[2];
        assert!((folded.rewards[0] - expected).abs() < 1e-4, "{} vs {expected}", folded.rewards[0]);
        assert_eq!(&folded.next_obs[..3], &steps.next_obs[6..9], "bootstraps from the third step's state");
        assert_eq!(&folded.next_obs[12..15], &steps.next_obs[12..15], "the tails end at the last state");
        // The batch travels as the service sends it.
        let frame = wire::decode(&FrameStream::new("a/1/0").transitions(folded.clone()), &Limits::default()).expect("valid");
        assert_eq!(frame.body, Some(Body::Transitions(folded)));
    }
}
