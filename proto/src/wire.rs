//! Encoding and validation of transport frames. Everything a frame carries is checked
//! here, once, before any service looks at it: a frame that fails is refused with a
//! [`Rejection`] naming what is wrong, and counted by its [`Rejection::reason`].

use prost::Message;

use crate::v1::{Frame, TransitionBatch, frame::Body};

/// The frame layout this build reads and writes (2: frames carry `transitions_before`,
/// which the replay's accounting relies on; 3: off-policy batches may carry n-step
/// `discounts`, which an older replay would ignore and mis-discount).
pub const SCHEMA_VERSION: u32 = 3;

/// Limits a receiver enforces before and after decoding.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Longest encoded frame accepted, in bytes.
    pub max_frame_bytes: usize,
    /// Most transitions in one batch.
    pub max_batch_len: usize,
    /// Largest observation or action dimension.
    pub max_dim: usize,
}

impl Default for Limits {
    /// 64 MiB frames, 65 536 transitions, 32 768 dimensions: far above what the papers'
    /// vector tasks send (9–21-D observations, rollouts of 2 048 × a few envs), and room for
    /// a camera picture with its vector (64 × 64 + 21 for paper 002's; up to 128 × 128).
    fn default() -> Self {
        Self { max_frame_bytes: 64 << 20, max_batch_len: 1 << 16, max_dim: 1 << 15 }
    }
}

/// Why a frame was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("frame of {size} bytes exceeds the limit of {limit}")]
    Oversized { size: usize, limit: usize },
    #[error("frame does not decode as protobuf: {0}")]
    Undecodable(String),
    #[error("frame has schema version {found}, this build reads {SCHEMA_VERSION}")]
    WrongSchema { found: u32 },
    #[error("frame has no body")]
    Empty,
    #[error("field `{field}` {problem}")]
    Invalid { field: &'static str, problem: String },
    #[error("field `{field}` holds a non-finite value at index {index}")]
    NonFinite { field: &'static str, index: usize },
    #[error("field `{field}` holds {value} at index {index}, outside {allowed}")]
    OutOfRange { field: &'static str, index: usize, value: f32, allowed: String },
}

impl Rejection {
    /// A short, stable name for counters and rate-limited logs.
    pub fn reason(&self) -> &'static str {
        match self {
            Rejection::Oversized { .. } => "oversized",
            Rejection::Undecodable(_) => "undecodable",
            Rejection::WrongSchema { .. } => "wrong_schema",
            Rejection::Empty => "empty",
            Rejection::Invalid { .. } => "invalid",
            Rejection::NonFinite { .. } => "non_finite",
            Rejection::OutOfRange { .. } => "out_of_range",
        }
    }
}

/// Rate-limited logging of refused frames: the first of each cause is logged at once,
/// later ones at most once per `every` per cause, as one line with the count since. A
/// flood of bad frames must not flood the log or cost the receiver its time; the
/// ledger counts every one regardless.
#[derive(Debug)]
pub struct RefusalLog {
    every: std::time::Duration,
    causes: std::collections::BTreeMap<&'static str, (std::time::Instant, u64)>,
}

impl RefusalLog {
    pub fn new(every: std::time::Duration) -> Self {
        Self { every, causes: std::collections::BTreeMap::new() }
    }

    /// Note a refusal at `now`; returns the line to log, if one is due.
    pub fn note(&mut self, what: &str, rejection: &Rejection, now: std::time::Instant) -> Option<String> {
        let reason = rejection.reason();
        let Some((last, unlogged)) = self.causes.get_mut(reason) else {
            self.causes.insert(reason, (now, 0));
            return Some(format!("refused {what} ({reason}): {rejection}"));
        };
        *unlogged += 1;
        if now.duration_since(*last) < self.every {
            return None;
        }
        let line = format!("refused {} more of {what} ({reason}) in the last {:.0} s; the latest: {rejection}", *unlogged, now.duration_since(*last).as_secs_f64());
        (*last, *unlogged) = (now, 0);
        Some(line)
    }
}

/// Encode a frame with this build's schema version: the actor's `seq`-th frame, whose
/// transitions follow `transitions_before` earlier ones in its stream.
pub fn encode(actor_id: &str, seq: u64, transitions_before: u64, body: Body) -> Vec<u8> {
    Frame { schema_version: SCHEMA_VERSION, actor_id: actor_id.to_owned(), seq, transitions_before, body: Some(body) }.encode_to_vec()
}

/// One sender's frames, numbered as [`decode`]'s receiver expects: `seq` counts frames
/// from 0 and `transitions_before` the transitions of every earlier frame, delivered or
/// not, so the receiver can tell duplicates, gaps and losses apart.
#[derive(Clone, Debug)]
pub struct FrameStream {
    actor_id: String,
    seq: u64,
    sent: u64,
}

impl FrameStream {
    pub fn new(actor_id: &str) -> Self {
        Self { actor_id: actor_id.to_owned(), seq: 0, sent: 0 }
    }

    pub fn actor_id(&self) -> &str {
        &self.actor_id
    }

    /// Transitions in every frame so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// The next frame, carrying `batch`.
    pub fn transitions(&mut self, batch: TransitionBatch) -> Vec<u8> {
        let n = u64::from(batch.len);
        let frame = encode(&self.actor_id, self.seq, self.sent, Body::Transitions(batch));
        self.seq += 1;
        self.sent += n;
        frame
    }
}

/// Decode and validate a frame.
pub fn decode(bytes: &[u8], limits: &Limits) -> Result<Frame, Rejection> {
    if bytes.len() > limits.max_frame_bytes {
        return Err(Rejection::Oversized { size: bytes.len(), limit: limits.max_frame_bytes });
    }
    let frame = Frame::decode(bytes).map_err(|e| Rejection::Undecodable(e.to_string()))?;
    if frame.schema_version != SCHEMA_VERSION {
        return Err(Rejection::WrongSchema { found: frame.schema_version });
    }
    if frame.actor_id.is_empty() {
        return Err(invalid("actor_id", "is empty"));
    }
    match &frame.body {
        None => return Err(Rejection::Empty),
        Some(Body::Transitions(batch)) => validate_batch(batch, limits)?,
        Some(Body::Episode(e)) => {
            if !e.episode_return.is_finite() {
                return Err(Rejection::NonFinite { field: "episode.episode_return", index: 0 });
            }
        }
    }
    Ok(frame)
}

fn invalid(field: &'static str, problem: impl Into<String>) -> Rejection {
    Rejection::Invalid { field, problem: problem.into() }
}

fn expect_len<T>(field: &'static str, values: &[T], expected: usize) -> Result<(), Rejection> {
    if values.len() == expected { Ok(()) } else { Err(invalid(field, format!("has {} values, expected {expected}", values.len()))) }
}

fn finite(field: &'static str, values: &[f32]) -> Result<(), Rejection> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Rejection::NonFinite { field, index }),
        None => Ok(()),
    }
}

/// Shapes agree with `len`, `obs_dim`, `act_dim` (and `n_envs` for on-policy fields), and
/// every float is finite.
fn validate_batch(b: &TransitionBatch, limits: &Limits) -> Result<(), Rejection> {
    let (len, obs_dim, act_dim) = (b.len as usize, b.obs_dim as usize, b.act_dim as usize);
    if len == 0 || len > limits.max_batch_len {
        return Err(invalid("len", format!("is {len}, expected 1 ..= {}", limits.max_batch_len)));
    }
    for (field, dim) in [("obs_dim", obs_dim), ("act_dim", act_dim)] {
        if dim == 0 || dim > limits.max_dim {
            return Err(invalid(field, format!("is {dim}, expected 1 ..= {}", limits.max_dim)));
        }
    }
    expect_len("obs", &b.obs, len * obs_dim)?;
    expect_len("next_obs", &b.next_obs, len * obs_dim)?;
    expect_len("actions", &b.actions, len * act_dim)?;
    expect_len("rewards", &b.rewards, len)?;
    expect_len("terminated", &b.terminated, len)?;
    expect_len("truncated", &b.truncated, len)?;
    if b.open_episode_transitions as usize > len {
        return Err(invalid("open_episode_transitions", format!("is {} but the batch has {len}", b.open_episode_transitions)));
    }
    for (field, values) in [("obs", &b.obs), ("next_obs", &b.next_obs), ("actions", &b.actions), ("rewards", &b.rewards)] {
        finite(field, values)?;
    }
    if !b.discounts.is_empty() {
        expect_len("discounts", &b.discounts, len)?;
        if let Some(index) = b.discounts.iter().position(|d| !(*d > 0.0 && *d <= 1.0)) {
            return Err(invalid("discounts", format!("value {index} is {}, expected a discount in (0, 1]", b.discounts[index])));
        }
    }
    if !b.raw_obs.is_empty() {
        expect_len("raw_obs", &b.raw_obs, len * obs_dim)?;
        finite("raw_obs", &b.raw_obs)?;
    }
    if !b.action_masks.is_empty() {
        let n = b.action_masks.len() / len.max(1);
        if len == 0 || n == 0 || b.action_masks.len() != len * n || n > limits.max_dim {
            return Err(invalid("action_masks", format!("has {} flags, not one row of 1 ..= {} per each of the {len} steps", b.action_masks.len(), limits.max_dim)));
        }
        if let Some(row) = b.action_masks.chunks_exact(n).position(|row| !row.contains(&true)) {
            return Err(invalid("action_masks", format!("row {row} allows no action")));
        }
    }
    if b.n_envs == 0 {
        let on_policy = !(b.log_probs.is_empty()
            && b.values.is_empty()
            && b.bootstrap.is_empty()
            && b.episode_starts.is_empty()
            && b.last_values.is_empty()
            && b.recurrent_state.is_empty()
            && b.raw_obs.is_empty()
            && b.action_masks.is_empty());
        return if on_policy { Err(invalid("n_envs", "is 0 but on-policy fields are set")) } else { Ok(()) };
    }
    if !b.discounts.is_empty() {
        return Err(invalid("discounts", "are set on an on-policy batch (n-step returns are off-policy only)"));
    }
    let n_envs = b.n_envs as usize;
    if len % n_envs != 0 {
        return Err(invalid("n_envs", format!("is {n_envs}, which does not divide len {len}")));
    }
    expect_len("log_probs", &b.log_probs, len)?;
    expect_len("values", &b.values, len)?;
    expect_len("bootstrap", &b.bootstrap, len)?;
    expect_len("episode_starts", &b.episode_starts, len)?;
    expect_len("last_values", &b.last_values, n_envs)?;
    if b.recurrent_state.len() % (4 * n_envs) != 0 {
        return Err(invalid("recurrent_state", format!("has {} values, not 4 states × {n_envs} environments × a hidden size", b.recurrent_state.len())));
    }
    for (field, values) in
        [("log_probs", &b.log_probs), ("values", &b.values), ("bootstrap", &b.bootstrap), ("last_values", &b.last_values), ("recurrent_state", &b.recurrent_state)]
    {
        finite(field, values)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_are_logged_once_per_cause_then_summarised_at_most_once_a_minute() {
        let mut log = RefusalLog::new(std::time::Duration::from_secs(60));
        let t0 = std::time::Instant::now();
        let at = |s: u64| t0 + std::time::Duration::from_secs(s);
        let nan = Rejection::NonFinite { field: "obs", index: 3 };
        let lines: Vec<String> = (0..1000).filter_map(|i| log.note("a frame", &nan, at(i / 100))).collect();
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(lines[0].contains("non_finite") && lines[0].contains("`obs`"), "{}", lines[0]);
        // Another cause is logged at once, whatever the first one's rate.
        assert!(log.note("a frame", &Rejection::Empty, at(10)).is_some());
        let summary = log.note("a frame", &nan, at(61)).expect("a summary after a minute");
        assert!(summary.starts_with("refused 1000 more of a frame (non_finite) in the last 61 s"), "{summary}");
        assert_eq!(log.note("a frame", &nan, at(62)), None);
    }
    use crate::v1::EpisodeSummary;

    fn batch(len: usize) -> TransitionBatch {
        TransitionBatch {
            policy_version: 3,
            obs_dim: 2,
            act_dim: 1,
            len: len as u32,
            obs: vec![0.5; len * 2],
            actions: vec![0.1; len],
            rewards: vec![1.0; len],
            next_obs: vec![0.25; len * 2],
            terminated: vec![false; len],
            truncated: vec![false; len],
            ..TransitionBatch::default()
        }
    }

    fn encode_batch(b: TransitionBatch) -> Vec<u8> {
        encode("host/1/0", 0, 0, Body::Transitions(b))
    }

    #[test]
    fn a_stream_numbers_its_frames_and_counts_the_transitions_before_each() {
        let mut stream = FrameStream::new("host/1/0");
        let frames: Vec<Frame> = [3, 1, 2].iter().map(|&n| decode(&stream.transitions(batch(n)), &Limits::default()).expect("valid")).collect();
        let numbers: Vec<(u64, u64)> = frames.iter().map(|f| (f.seq, f.transitions_before)).collect();
        assert_eq!(numbers, [(0, 0), (1, 3), (2, 4)]);
        assert_eq!(stream.sent(), 6);
    }

    #[test]
    fn a_valid_batch_round_trips() {
        let frame = decode(&encode_batch(batch(4)), &Limits::default()).expect("valid");
        assert_eq!(frame.actor_id, "host/1/0");
        assert_eq!(frame.body, Some(Body::Transitions(batch(4))));
    }

    #[test]
    fn shape_mismatches_name_the_field() {
        let mut b = batch(4);
        b.next_obs.pop();
        let err = decode(&encode_batch(b), &Limits::default()).unwrap_err();
        assert_eq!(err, Rejection::Invalid { field: "next_obs", problem: "has 7 values, expected 8".into() });
    }

    #[test]
    fn n_step_discounts_match_len_and_lie_in_the_unit_interval() {
        let mut b = batch(4);
        b.discounts = vec![0.99, 0.98, 0.97, 1.0];
        assert!(decode(&encode_batch(b.clone()), &Limits::default()).is_ok());
        b.discounts[2] = 0.0;
        assert_eq!(decode(&encode_batch(b.clone()), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "discounts", problem: "value 2 is 0, expected a discount in (0, 1]".into() });
        b.discounts.pop();
        assert_eq!(decode(&encode_batch(b), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "discounts", problem: "has 3 values, expected 4".into() });
    }

    #[test]
    fn non_finite_values_are_refused_with_their_position() {
        let mut b = batch(4);
        b.rewards[2] = f32::NAN;
        assert_eq!(decode(&encode_batch(b), &Limits::default()).unwrap_err(), Rejection::NonFinite { field: "rewards", index: 2 });
        let mut b = batch(4);
        b.obs[5] = f32::INFINITY;
        assert_eq!(decode(&encode_batch(b), &Limits::default()).unwrap_err(), Rejection::NonFinite { field: "obs", index: 5 });
    }

    #[test]
    fn other_schema_versions_oversized_and_garbage_frames_are_refused() {
        let mut frame = Frame::decode(encode_batch(batch(1)).as_slice()).expect("decodes");
        // Version 1 frames lack `transitions_before`, version 2 the n-step discounts; a
        // later version may change more.
        for other in [1, 2, SCHEMA_VERSION + 1] {
            frame.schema_version = other;
            assert_eq!(decode(&frame.encode_to_vec(), &Limits::default()).unwrap_err(), Rejection::WrongSchema { found: other });
        }
        let small = Limits { max_frame_bytes: 16, ..Limits::default() };
        assert_eq!(decode(&encode_batch(batch(4)), &small).unwrap_err().reason(), "oversized");
        assert_eq!(decode(&[0xff, 0xff, 0xff], &Limits::default()).unwrap_err().reason(), "undecodable");
        let empty = Frame { schema_version: SCHEMA_VERSION, actor_id: "a".into(), seq: 0, transitions_before: 0, body: None };
        assert_eq!(decode(&empty.encode_to_vec(), &Limits::default()).unwrap_err(), Rejection::Empty);
    }

    #[test]
    fn on_policy_fields_must_match_n_envs() {
        let mut b = batch(4);
        b.n_envs = 2;
        b.log_probs = vec![0.0; 4];
        b.values = vec![0.0; 4];
        b.bootstrap = vec![0.0; 4];
        b.episode_starts = vec![false; 4];
        b.last_values = vec![0.0; 2];
        assert!(decode(&encode_batch(b.clone()), &Limits::default()).is_ok());
        let mut discounted = b.clone();
        discounted.discounts = vec![0.99; 4];
        assert!(matches!(decode(&encode_batch(discounted), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "discounts", .. }));
        let mut raw = b.clone();
        raw.raw_obs = vec![0.0; 4 * 2];
        assert!(decode(&encode_batch(raw.clone()), &Limits::default()).is_ok());
        raw.raw_obs.pop();
        assert!(matches!(decode(&encode_batch(raw.clone()), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "raw_obs", .. }));
        raw.raw_obs.push(f32::NAN);
        assert_eq!(decode(&encode_batch(raw), &Limits::default()).unwrap_err(), Rejection::NonFinite { field: "raw_obs", index: 7 });
        // Masked policies send one row of flags per step, each allowing something.
        let mut masked = b.clone();
        masked.action_masks = [true, false, false].repeat(4);
        assert!(decode(&encode_batch(masked.clone()), &Limits::default()).is_ok());
        masked.action_masks.pop();
        assert!(matches!(decode(&encode_batch(masked.clone()), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "action_masks", .. }));
        masked.action_masks = [true, false, false].repeat(3).into_iter().chain([false; 3]).collect();
        let e = decode(&encode_batch(masked), &Limits::default()).unwrap_err();
        assert!(matches!(&e, Rejection::Invalid { field: "action_masks", problem } if problem.contains("row 3")), "{e:?}");
        // Recurrent rollouts carry 4 LSTM states per environment (hidden size 3 here).
        let mut recurrent = b.clone();
        recurrent.recurrent_state = vec![0.0; 4 * 2 * 3];
        assert!(decode(&encode_batch(recurrent.clone()), &Limits::default()).is_ok());
        recurrent.recurrent_state.pop();
        assert!(matches!(decode(&encode_batch(recurrent), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "recurrent_state", .. }));
        b.n_envs = 3;
        assert_eq!(decode(&encode_batch(b.clone()), &Limits::default()).unwrap_err().reason(), "invalid");
        b.n_envs = 0;
        assert_eq!(decode(&encode_batch(b), &Limits::default()).unwrap_err(), Rejection::Invalid { field: "n_envs", problem: "is 0 but on-policy fields are set".into() });
    }

    #[test]
    fn episode_summaries_need_a_finite_return() {
        let e = EpisodeSummary { episode_return: f64::NAN, ..EpisodeSummary::default() };
        assert_eq!(decode(&encode("a", 1, 0, Body::Episode(e)), &Limits::default()).unwrap_err().reason(), "non_finite");
    }
}

#[cfg(test)]
mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        // PROPTEST_CASES sets a longer run (README: "Fuzzing").
        #![proptest_config(ProptestConfig { cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(4000), ..ProptestConfig::default() })]

        /// Arbitrary bytes never panic the decoder; whatever it accepts is valid.
        #[test]
        fn arbitrary_bytes_are_decoded_or_refused(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            if let Ok(frame) = decode(&bytes, &Limits::default()) {
                prop_assert_eq!(frame.schema_version, SCHEMA_VERSION);
            }
        }

        /// Valid frames with bytes flipped or cut are decoded or refused, never a panic.
        #[test]
        fn corrupted_frames_are_decoded_or_refused(len in 1usize..32, flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8), cut in any::<usize>()) {
            let b = TransitionBatch {
                obs_dim: 3, act_dim: 2, len: len as u32,
                obs: vec![0.5; len * 3], next_obs: vec![0.5; len * 3], actions: vec![0.0; len * 2],
                rewards: vec![1.0; len], terminated: vec![false; len], truncated: vec![false; len],
                ..TransitionBatch::default()
            };
            let mut bytes = encode("fuzz", 7, 0, Body::Transitions(b));
            for (at, x) in flips {
                let i = at % bytes.len();
                bytes[i] ^= x;
            }
            bytes.truncate(cut % (bytes.len() + 1));
            let _ = decode(&bytes, &Limits::default());
        }
    }
}
