//! The replay service: takes the frames actors send, validates them once, stores their
//! transitions for the learner, and accounts for every transition it was given.
//!
//! - On-policy (PPO): a queue of whole rollout batches. A batch produced by a policy more
//!   than `max_policy_lag` versions older than the learner's is dropped as stale (Sample
//!   Factory's bounded policy lag); a full queue drops its oldest batch as overflow.
//! - Off-policy (TD3/DDPG): every transition goes into a [`ReplayBuffer`] (uniform or
//!   prioritized) that the learner samples; a transition leaves it when the ring overwrites
//!   it, having been available for sampling all that time ("retired").
//!
//! The same type runs inside one process (tests, `--in-process` jobs) and behind the
//! transport in the replay process.

use std::collections::{BTreeMap, HashMap, VecDeque};

use glidepath_proto::v1::{Accounting, ReplayState, TransitionBatch, frame::Body};
use glidepath_proto::wire::{self, Limits, Rejection};
use prost::Message;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::buffer::{Batch, Priority, ReplayBuffer, ReplayError, TransitionRef};
use crate::demonstrations::Demonstrations;

/// How the service stores what it receives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Storage {
    OnPolicy {
        /// Batches older than this many policy versions are dropped (0: only batches of the
        /// current policy are used, as synchronous PPO requires).
        max_policy_lag: u64,
        /// Batches queued at most; the oldest is dropped beyond it.
        max_queued: usize,
    },
    OffPolicy {
        capacity: usize,
        /// Proportional prioritized replay; uniform when absent.
        priority: Option<Priority>,
        /// Discount γ of one step (TD targets use `reward + γ·(1 − terminated)·Q(next)`).
        gamma: f32,
    },
}

/// What a frame turned into.
#[derive(Debug, Clone, PartialEq)]
pub enum Ingested {
    Transitions(usize),
    Episode(glidepath_proto::v1::EpisodeSummary),
    Rejected(Rejection),
}

/// Per-actor bookkeeping: which frame comes next from it, how many transitions came,
/// and where in its stream they lie.
#[derive(Debug, Default, Clone)]
struct Sender {
    next_seq: u64,
    transitions: u64,
    /// `transitions_before` of the first frame received from it: what it sent before this
    /// replay heard from it (a replay started or restarted late).
    first_position: u64,
    /// Where its stream continues after the frames received so far.
    next_position: u64,
    /// Transitions of its frames skipped after the first one received.
    skipped: u64,
}

/// Where transitions went; `received = consumed + retired + buffered + dropped`.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Ledger {
    /// Transitions in frames that arrived (valid or not, where their count could be read).
    pub received: u64,
    /// Handed to the learner (on-policy batches).
    pub consumed: u64,
    /// Of `consumed`: collected by a policy older than the learner's newest (on-policy,
    /// within `max_policy_lag`).
    pub consumed_behind: u64,
    /// Overwritten in the replay ring after being available for sampling (off-policy).
    pub retired: u64,
    /// Waiting: queued batches, or transitions in the replay ring.
    pub buffered: u64,
    pub dropped_stale: u64,
    pub dropped_overflow: u64,
    pub dropped_malformed: u64,
    /// Frames refused, by [`Rejection::reason`].
    pub rejected_frames: BTreeMap<&'static str, u64>,
    /// Frames that were never seen: gaps in an actor's sequence numbers.
    pub missing_frames: u64,
}

impl Ledger {
    /// Whether every received transition is accounted for.
    pub fn balanced(&self) -> bool {
        self.received == self.consumed + self.retired + self.buffered + self.dropped_stale + self.dropped_overflow + self.dropped_malformed
    }

    /// The wire form for `coordinator status`. What only the coordinator knows —
    /// `produced`, transitions lost with actors or replay restarts, frames that never
    /// arrived — it fills in.
    pub fn to_proto(&self) -> Accounting {
        Accounting {
            consumed: self.consumed + self.retired,
            consumed_behind: self.consumed_behind,
            buffered: self.buffered,
            dropped_stale: self.dropped_stale,
            dropped_overflow: self.dropped_overflow,
            dropped_malformed: self.dropped_malformed,
            ..Accounting::default()
        }
    }
}

/// The actions a job's actors may send; a batch with any other is refused whole.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionCheck {
    /// Continuous actions in the normalised box [−1, 1] (TD3/DDPG actors send these).
    UnitBox,
    /// Indices 0 … n − 1 of a discrete action space.
    Discrete(u32),
    /// Any finite value (PPO's Gaussian samples, clipped to the box only when stepping).
    Finite,
}

impl ActionCheck {
    fn first_violation(&self, actions: &[f32]) -> Option<(usize, f32, String)> {
        let bad = |ok: &dyn Fn(f32) -> bool| actions.iter().position(|a| !ok(*a)).map(|i| (i, actions[i]));
        let (found, allowed) = match self {
            ActionCheck::UnitBox => (bad(&|a| (-1.0..=1.0).contains(&a)), "[-1, 1] (the normalised action box)".to_owned()),
            ActionCheck::Discrete(n) => (bad(&|a| a >= 0.0 && a < *n as f32 && a.fract() == 0.0), format!("the action indices 0 ..= {}", n.saturating_sub(1))),
            ActionCheck::Finite => (None, String::new()),
        };
        found.map(|(i, v)| (i, v, allowed))
    }
}

enum Store {
    OnPolicy { max_policy_lag: u64, max_queued: usize, queue: VecDeque<TransitionBatch> },
    OffPolicy { buffer: ReplayBuffer, gamma: f32 },
}

pub struct ReplayService {
    store: Store,
    obs_dim: usize,
    act_dim: usize,
    limits: Limits,
    senders: HashMap<String, Sender>,
    ledger: Ledger,
    /// The learner's newest policy version.
    policy_version: u64,
    /// Expert transitions for a GAIL / AIRL learner.
    demonstrations: Option<Demonstrations>,
    actions: ActionCheck,
}

impl ReplayService {
    pub fn new(storage: &Storage, obs_dim: usize, act_dim: usize, limits: Limits) -> Result<Self, ReplayError> {
        let store = match storage {
            Storage::OnPolicy { max_policy_lag, max_queued } => {
                if *max_queued == 0 {
                    return Err(ReplayError::Config { key: "max_queued", reason: "must be at least 1".into() });
                }
                Store::OnPolicy { max_policy_lag: *max_policy_lag, max_queued: *max_queued, queue: VecDeque::new() }
            }
            Storage::OffPolicy { capacity, priority, gamma } => {
                if !(*gamma > 0.0 && *gamma <= 1.0) {
                    return Err(ReplayError::Config { key: "gamma", reason: format!("must be in (0, 1], got {gamma}") });
                }
                let buffer = match priority {
                    Some(p) => ReplayBuffer::prioritized(*capacity, obs_dim, act_dim, *p)?,
                    None => ReplayBuffer::uniform(*capacity, obs_dim, act_dim)?,
                };
                Store::OffPolicy { buffer, gamma: *gamma }
            }
        };
        Ok(Self { store, obs_dim, act_dim, limits, senders: HashMap::new(), ledger: Ledger::default(), policy_version: 0, demonstrations: None, actions: ActionCheck::Finite })
    }

    /// Refuse batches whose actions the job's actors cannot have sent (default: any
    /// finite value passes).
    pub fn with_action_check(mut self, check: ActionCheck) -> Self {
        self.actions = check;
        self
    }

    /// Keep the job's expert demonstrations, which must have this service's observation
    /// and action sizes.
    pub fn with_demonstrations(mut self, demonstrations: Demonstrations) -> Result<Self, ReplayError> {
        let (o, a) = (demonstrations.obs_dim, demonstrations.act_dim);
        if (o, a) != (self.obs_dim, self.act_dim) {
            return Err(ReplayError::Config {
                key: "demonstrations",
                reason: format!("have observation/action sizes {o}/{a}, the job's environment {}/{}", self.obs_dim, self.act_dim),
            });
        }
        self.demonstrations = Some(demonstrations);
        Ok(self)
    }

    pub fn demonstrations(&self) -> Option<&Demonstrations> {
        self.demonstrations.as_ref()
    }

    pub fn ledger(&self) -> &Ledger {
        &self.ledger
    }

    /// Transitions received from each actor (by its id), refused ones included: what the
    /// coordinator counts an actor that died as having delivered.
    pub fn received_by_actor(&self) -> BTreeMap<String, u64> {
        self.senders.iter().map(|(id, s)| (id.clone(), s.transitions)).collect()
    }

    /// Per actor: where in its stream the first frame received began.
    pub fn first_position_by_actor(&self) -> BTreeMap<String, u64> {
        self.senders.iter().map(|(id, s)| (id.clone(), s.first_position)).collect()
    }

    /// Per actor: transitions of its frames that never arrived, after the first that did.
    pub fn skipped_by_actor(&self) -> BTreeMap<String, u64> {
        self.senders.iter().map(|(id, s)| (id.clone(), s.skipped)).collect()
    }

    pub fn policy_version(&self) -> u64 {
        self.policy_version
    }

    /// Where the service stands, in the State call's wire form; `incarnation`: the
    /// replay process's (0 in the learner's own process).
    pub fn state(&self, incarnation: u64) -> ReplayState {
        let ledger = &self.ledger;
        ReplayState {
            received: ledger.received,
            stored: self.len() as u64,
            accounting: Some(ledger.to_proto()),
            missing_frames: ledger.missing_frames,
            rejected_frames: ledger.rejected_frames.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect(),
            received_by_actor: self.received_by_actor().into_iter().collect(),
            incarnation,
            first_position_by_actor: self.first_position_by_actor().into_iter().collect(),
            skipped_by_actor: self.skipped_by_actor().into_iter().collect(),
        }
    }

    /// Take one frame from the transport. Never panics on any input; refused frames are
    /// counted and change nothing stored.
    pub fn ingest(&mut self, bytes: &[u8]) -> Ingested {
        let frame = match wire::decode(bytes, &self.limits) {
            Ok(f) => f,
            Err(rejection) => return self.reject(rejection, malformed_len(bytes, &self.limits)),
        };
        let len = match &frame.body {
            Some(Body::Transitions(b)) => u64::from(b.len),
            _ => 0,
        };
        // The first frame heard from an actor starts its stream here: a replay that starts
        // after the actor (a restart) does not count the frames before as missing.
        let sender = self.senders.entry(frame.actor_id.clone()).or_insert_with(|| Sender {
            next_seq: frame.seq,
            first_position: frame.transitions_before,
            next_position: frame.transitions_before,
            ..Sender::default()
        });
        if frame.seq < sender.next_seq {
            // A repeat (e.g. an actor re-sending after a reconnect) is not counted twice.
            return self.reject(Rejection::Invalid { field: "seq", problem: format!("{} was already received from {}", frame.seq, frame.actor_id) }, len);
        }
        self.ledger.missing_frames += frame.seq - sender.next_seq;
        sender.next_seq = frame.seq + 1;
        sender.skipped += frame.transitions_before.saturating_sub(sender.next_position);
        sender.next_position = sender.next_position.max(frame.transitions_before) + len;
        sender.transitions += len;
        match frame.body {
            Some(Body::Transitions(batch)) => self.store_batch(batch),
            Some(Body::Episode(e)) => Ingested::Episode(e),
            None => self.reject(Rejection::Empty, 0),
        }
    }

    fn reject(&mut self, rejection: Rejection, transitions: u64) -> Ingested {
        self.ledger.received += transitions;
        self.ledger.dropped_malformed += transitions;
        *self.ledger.rejected_frames.entry(rejection.reason()).or_default() += 1;
        Ingested::Rejected(rejection)
    }

    fn store_batch(&mut self, batch: TransitionBatch) -> Ingested {
        let len = batch.len as usize;
        if batch.obs_dim as usize != self.obs_dim || batch.act_dim as usize != self.act_dim {
            let problem = format!("is {}×{}, this job stores {}×{} (obs × action)", batch.obs_dim, batch.act_dim, self.obs_dim, self.act_dim);
            return self.reject(Rejection::Invalid { field: "obs_dim/act_dim", problem }, len as u64);
        }
        if matches!(self.store, Store::OnPolicy { .. }) && batch.n_envs == 0 {
            return self.reject(Rejection::Invalid { field: "n_envs", problem: "is 0: on-policy jobs need rollout batches".into() }, len as u64);
        }
        if let Some((index, value, allowed)) = self.actions.first_violation(&batch.actions) {
            return self.reject(Rejection::OutOfRange { field: "actions", index, value, allowed }, len as u64);
        }
        self.ledger.received += len as u64;
        match &mut self.store {
            Store::OnPolicy { max_queued, queue, .. } => {
                queue.push_back(batch);
                self.ledger.buffered += len as u64;
                while queue.len() > *max_queued {
                    if let Some(old) = queue.pop_front() {
                        self.ledger.buffered -= old.len as u64;
                        self.ledger.dropped_overflow += old.len as u64;
                    }
                }
            }
            Store::OffPolicy { buffer, gamma } => {
                let (o, a) = (self.obs_dim, self.act_dim);
                for i in 0..len {
                    let t = TransitionRef {
                        obs: &batch.obs[i * o..(i + 1) * o],
                        action: &batch.actions[i * a..(i + 1) * a],
                        reward: batch.rewards[i],
                        next_obs: &batch.next_obs[i * o..(i + 1) * o],
                        terminated: batch.terminated[i],
                        // An n-step transition's own γ^k; one-step batches leave it to γ.
                        discount: batch.discounts.get(i).copied().unwrap_or(*gamma),
                    };
                    let full = buffer.len() == buffer.capacity();
                    // Shapes and finiteness were checked by wire::decode; a failure here
                    // would be a bug, but it is still counted rather than trusted.
                    if buffer.push_ref(t).is_err() {
                        self.ledger.dropped_malformed += 1;
                        continue;
                    }
                    if full {
                        self.ledger.retired += 1;
                    } else {
                        self.ledger.buffered += 1;
                    }
                }
            }
        }
        Ingested::Transitions(len)
    }

    /// The learner published `version`: on-policy batches older than the allowed lag are
    /// dropped from now on.
    pub fn set_policy_version(&mut self, version: u64) {
        self.policy_version = self.policy_version.max(version);
    }

    /// The oldest queued rollout batch whose policy is recent enough (on-policy storage);
    /// stale ones met on the way are dropped and counted.
    pub fn next_rollout(&mut self) -> Option<TransitionBatch> {
        let Store::OnPolicy { max_policy_lag, queue, .. } = &mut self.store else { return None };
        while let Some(batch) = queue.pop_front() {
            self.ledger.buffered -= batch.len as u64;
            if batch.policy_version + *max_policy_lag < self.policy_version {
                self.ledger.dropped_stale += batch.len as u64;
                continue;
            }
            self.ledger.consumed += batch.len as u64;
            if batch.policy_version < self.policy_version {
                self.ledger.consumed_behind += batch.len as u64;
            }
            return Some(batch);
        }
        None
    }

    /// Transitions available to sample (off-policy) or queued (on-policy).
    pub fn len(&self) -> usize {
        match &self.store {
            Store::OnPolicy { queue, .. } => queue.iter().map(|b| b.len as usize).sum(),
            Store::OffPolicy { buffer, .. } => buffer.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A training minibatch (off-policy storage).
    pub fn sample(&self, batch: usize, beta: f64, rng: &mut impl Rng) -> Result<Batch, ReplayError> {
        match &self.store {
            Store::OffPolicy { buffer, .. } => buffer.sample(batch, beta, rng),
            Store::OnPolicy { .. } => Err(ReplayError::Config { key: "storage", reason: "on-policy storage serves rollouts, not samples".into() }),
        }
    }

    pub fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) -> Result<(), ReplayError> {
        match &mut self.store {
            Store::OffPolicy { buffer, .. } => buffer.update_priorities(indices, td_errors),
            Store::OnPolicy { .. } => Ok(()),
        }
    }

    /// The off-policy buffer itself, for learners that sample it in-process.
    pub fn buffer(&self) -> Option<&ReplayBuffer> {
        match &self.store {
            Store::OffPolicy { buffer, .. } => Some(buffer),
            Store::OnPolicy { .. } => None,
        }
    }
}

/// How many transitions a refused frame held, where that can still be read (it decodes
/// but failed validation); 0 for frames that do not decode at all.
fn malformed_len(bytes: &[u8], limits: &Limits) -> u64 {
    if bytes.len() > limits.max_frame_bytes {
        return 0;
    }
    match glidepath_proto::v1::Frame::decode(bytes) {
        Ok(glidepath_proto::v1::Frame { body: Some(Body::Transitions(b)), .. }) => u64::from(b.len).min(limits.max_batch_len as u64),
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glidepath_proto::v1::EpisodeSummary;
    use rand::SeedableRng;

    fn batch(len: usize, policy_version: u64, n_envs: u32) -> TransitionBatch {
        let on = n_envs > 0;
        TransitionBatch {
            policy_version,
            obs_dim: 2,
            act_dim: 1,
            len: len as u32,
            obs: (0..len * 2).map(|i| i as f32).collect(),
            actions: vec![0.5; len],
            rewards: vec![1.0; len],
            next_obs: (0..len * 2).map(|i| i as f32 + 2.0).collect(),
            terminated: vec![false; len],
            truncated: vec![false; len],
            n_envs,
            log_probs: if on { vec![-0.7; len] } else { vec![] },
            values: if on { vec![0.0; len] } else { vec![] },
            bootstrap: if on { vec![0.0; len] } else { vec![] },
            episode_starts: if on { vec![false; len] } else { vec![] },
            last_values: if on { vec![0.0; n_envs as usize] } else { vec![] },
            ..TransitionBatch::default()
        }
    }

    fn frame(actor: &str, seq: u64, b: TransitionBatch) -> Vec<u8> {
        wire::encode(actor, seq, 0, Body::Transitions(b))
    }

    fn on_policy(lag: u64, queued: usize) -> ReplayService {
        ReplayService::new(&Storage::OnPolicy { max_policy_lag: lag, max_queued: queued }, 2, 1, Limits::default()).expect("valid")
    }

    fn off_policy(capacity: usize) -> ReplayService {
        ReplayService::new(&Storage::OffPolicy { capacity, priority: None, gamma: 0.99 }, 2, 1, Limits::default()).expect("valid")
    }

    #[test]
    fn stale_batches_are_dropped_and_counted() {
        let mut s = on_policy(1, 16);
        for (seq, version) in [(0, 0), (1, 1), (2, 2)] {
            assert_eq!(s.ingest(&frame("a", seq, batch(8, version, 2))), Ingested::Transitions(8));
        }
        s.set_policy_version(2);
        // Version 0 is two behind: dropped; version 1 is within the lag.
        assert_eq!(s.next_rollout().map(|b| b.policy_version), Some(1));
        assert_eq!(s.ledger().dropped_stale, 8);
        assert_eq!(s.next_rollout().map(|b| b.policy_version), Some(2));
        assert_eq!(s.next_rollout(), None);
        assert_eq!(s.ledger().consumed, 16);
        assert_eq!(s.ledger().consumed_behind, 8, "version 1's batch was collected a version behind the learner's");
        assert_eq!(s.ledger().to_proto().consumed_behind, 8);
        assert!(s.ledger().balanced(), "{:?}", s.ledger());
    }

    #[test]
    fn a_full_queue_drops_its_oldest_batch() {
        let mut s = on_policy(0, 2);
        for seq in 0..3 {
            s.ingest(&frame("a", seq, batch(4, 0, 1)));
        }
        assert_eq!(s.ledger().dropped_overflow, 4);
        assert_eq!(s.ledger().buffered, 8);
        assert!(s.ledger().balanced());
    }

    #[test]
    fn off_policy_transitions_are_sampled_and_retired_when_overwritten() {
        let mut s = off_policy(10);
        s.ingest(&frame("a", 0, batch(6, 0, 0)));
        s.ingest(&frame("b", 0, batch(6, 0, 0)));
        assert_eq!(s.len(), 10);
        assert_eq!((s.ledger().buffered, s.ledger().retired), (10, 2));
        assert!(s.ledger().balanced());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let b = s.sample(4, 1.0, &mut rng).expect("sample");
        assert_eq!(b.obs.len(), 8);
        assert!(b.discounts.iter().all(|d| (*d - 0.99).abs() < 1e-7));
    }

    #[test]
    fn n_step_transitions_keep_the_discount_their_actor_sent() {
        let mut s = off_policy(10);
        let mut b = batch(4, 0, 0);
        b.discounts = vec![0.99f32.powi(3); 4];
        s.ingest(&frame("a", 0, b));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let sampled = s.sample(4, 1.0, &mut rng).expect("sample");
        assert!(sampled.discounts.iter().all(|d| (*d - 0.99f32.powi(3)).abs() < 1e-7), "{:?}", sampled.discounts);
    }

    #[test]
    fn malformed_duplicate_and_mismatched_frames_are_counted_not_stored() {
        let mut s = off_policy(100);
        let mut bad = batch(5, 0, 0);
        bad.rewards[1] = f32::NAN;
        assert!(matches!(s.ingest(&frame("a", 0, bad)), Ingested::Rejected(Rejection::NonFinite { field: "rewards", index: 1 })));
        assert!(matches!(s.ingest(&[1, 2, 3]), Ingested::Rejected(_)));
        assert_eq!(s.ingest(&frame("a", 1, batch(3, 0, 0))), Ingested::Transitions(3));
        assert!(matches!(s.ingest(&frame("a", 1, batch(3, 0, 0))), Ingested::Rejected(Rejection::Invalid { field: "seq", .. })));
        let mut wide = batch(2, 0, 0);
        wide.obs_dim = 1;
        wide.obs.truncate(2);
        wide.next_obs.truncate(2);
        assert!(matches!(s.ingest(&frame("a", 2, wide)), Ingested::Rejected(Rejection::Invalid { field: "obs_dim/act_dim", .. })));
        assert_eq!(s.len(), 3);
        let l = s.ledger();
        assert_eq!(l.dropped_malformed, 5 + 3 + 2);
        assert_eq!(l.rejected_frames.values().sum::<u64>(), 4);
        assert!(l.balanced(), "{l:?}");
    }

    #[test]
    fn actions_outside_what_the_actors_send_are_refused_by_reason() {
        let mut s = off_policy(100).with_action_check(ActionCheck::UnitBox);
        let mut wild = batch(4, 0, 0);
        wild.actions[2] = 1.5;
        let refused = s.ingest(&frame("a", 0, wild));
        assert!(matches!(&refused, Ingested::Rejected(r @ Rejection::OutOfRange { field: "actions", index: 2, .. }) if r.reason() == "out_of_range"), "{refused:?}");
        assert_eq!(s.ingest(&frame("a", 1, batch(4, 0, 0))), Ingested::Transitions(4), "0.5 is inside the box");
        let mut d = on_policy(0, 4).with_action_check(ActionCheck::Discrete(9));
        for (seq, bad) in [(0, 9.0), (1, 2.5), (2, -1.0)] {
            let mut b = batch(4, 0, 2);
            b.actions[0] = bad;
            assert!(matches!(d.ingest(&frame("a", seq, b)), Ingested::Rejected(Rejection::OutOfRange { .. })), "{bad}");
        }
        let mut ok = batch(4, 0, 2);
        ok.actions = vec![0.0, 8.0, 3.0, 3.0];
        assert_eq!(d.ingest(&frame("a", 3, ok)), Ingested::Transitions(4));
        for (svc, refused) in [(&s, 4), (&d, 12)] {
            assert_eq!(svc.ledger().dropped_malformed, refused);
            assert_eq!(svc.ledger().rejected_frames.get("out_of_range"), Some(&(refused / 4)));
            assert!(svc.ledger().balanced());
        }
    }

    #[test]
    fn gaps_in_sequence_numbers_are_reported() {
        let mut s = off_policy(100);
        s.ingest(&frame("a", 0, batch(1, 0, 0)));
        s.ingest(&frame("a", 3, batch(1, 0, 0)));
        assert_eq!(s.ledger().missing_frames, 2);
    }

    #[test]
    fn a_replay_that_starts_late_places_each_actors_frames_in_its_stream() {
        let mut s = off_policy(100);
        let at = |seq, before| wire::encode("a", seq, before, Body::Transitions(batch(8, 0, 0)));
        // The actor sent 5 frames (40 transitions) before this replay existed.
        s.ingest(&at(5, 40));
        s.ingest(&at(6, 48));
        // Frame 7 (56 … 63) never arrives.
        s.ingest(&at(8, 64));
        assert_eq!(s.ledger().missing_frames, 1, "frames before the first one heard are not missing");
        assert_eq!(s.first_position_by_actor()["a"], 40);
        assert_eq!(s.skipped_by_actor()["a"], 8);
        assert_eq!(s.received_by_actor()["a"], 24);
    }

    #[test]
    fn episode_summaries_pass_through() {
        let mut s = on_policy(0, 4);
        let e = EpisodeSummary { episode_return: 12.5, length: 30, ..EpisodeSummary::default() };
        assert_eq!(s.ingest(&wire::encode("a", 0, 0, Body::Episode(e.clone()))), Ingested::Episode(e));
    }
}
