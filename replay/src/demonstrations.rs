//! Expert demonstrations: plain transitions (observation, action, next observation,
//! episode end), saved to and loaded from MCAP so that recorded flights plug in. The
//! replay service keeps a job's demonstrations and serves them to its learner
//! (GAIL / AIRL); the learner's `demonstrations::record` makes them from a policy.
//!
//! File layout: one JSON message per transition on `/demonstration/transition` (schema
//! `glidepath.Transition`), log time = index in nanoseconds, and a metadata record
//! `glidepath.demonstrations` with the observation and action sizes. Loading checks
//! every message against those sizes and refuses non-finite values, so a file from
//! outside cannot put a malformed transition into training.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::{Deserialize, Serialize};
use serde_json::json;

pub const TRANSITION_TOPIC: &str = "/demonstration/transition";
const METADATA_NAME: &str = "glidepath.demonstrations";
/// Largest decompressed chunk accepted; sizes are checked before the reader sees the file.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Longest record accepted inside a chunk (a transition is a few hundred bytes).
const MAX_RECORD_BYTES: usize = 16 << 20;
const MCAP_MAGIC_LEN: usize = 8;
const OP_CHUNK: u8 = 0x06;

#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error("cannot read or write {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("the file has no `{METADATA_NAME}` metadata record (observation and action sizes)")]
    NoMetadata,
    #[error("metadata field `{field}` is missing or not a positive integer")]
    BadMetadata { field: &'static str },
    #[error("transition {index}: {reason}")]
    BadTransition { index: usize, reason: String },
    #[error("the file holds no transitions on {TRANSITION_TOPIC}")]
    Empty,
    #[error("record at byte {offset} declares {length} bytes but only {available} follow: the file is truncated or corrupted")]
    RecordOverrun { offset: usize, length: u64, available: usize },
    #[error("chunk at byte {offset} declares {size} decompressed bytes, more than the {MAX_CHUNK_BYTES}-byte limit")]
    ChunkTooLarge { offset: usize, size: u64 },
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TransitionMessage {
    obs: Vec<f32>,
    action: Vec<f32>,
    next_obs: Vec<f32>,
    done: bool,
    terminated: bool,
}

/// Demonstrations, row-major: transition `i` is `obs[i*obs_dim..]`, `actions[i*act_dim..]`…
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstrations {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// The episode ended after this transition (terminal state or time limit).
    pub dones: Vec<bool>,
    /// The episode ended in a terminal state (no value beyond it).
    pub terminated: Vec<bool>,
}

impl Demonstrations {
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self { obs_dim, act_dim, obs: vec![], actions: vec![], next_obs: vec![], dones: vec![], terminated: vec![] }
    }

    pub fn len(&self) -> usize {
        self.dones.len()
    }

    pub fn is_empty(&self) -> bool {
        self.dones.is_empty()
    }

    pub fn episodes(&self) -> usize {
        self.dones.iter().filter(|d| **d).count()
    }

    pub fn push(&mut self, obs: &[f32], action: &[f32], next_obs: &[f32], done: bool, terminated: bool) {
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(action);
        self.next_obs.extend_from_slice(next_obs);
        self.dones.push(done);
        self.terminated.push(terminated);
    }

    /// Encode as an MCAP file in memory.
    pub fn to_mcap(&self) -> Result<Vec<u8>, DemoError> {
        let mut out = Cursor::new(Vec::new());
        {
            let mut w = mcap::Writer::new(&mut out)?;
            let vec_schema = json!({"type": "array", "items": {"type": "number"}});
            let schema = json!({
                "title": "glidepath.Transition", "type": "object",
                "properties": {"obs": vec_schema, "action": vec_schema, "next_obs": vec_schema,
                               "done": {"type": "boolean"}, "terminated": {"type": "boolean"}}
            })
            .to_string();
            let s = w.add_schema("glidepath.Transition", "jsonschema", schema.as_bytes())?;
            let channel = w.add_channel(s, TRANSITION_TOPIC, "json", &BTreeMap::new())?;
            w.write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.into(),
                metadata: BTreeMap::from([("obs_dim".to_string(), self.obs_dim.to_string()), ("act_dim".to_string(), self.act_dim.to_string())]),
            })?;
            let (o, a) = (self.obs_dim, self.act_dim);
            for i in 0..self.len() {
                let msg = TransitionMessage {
                    obs: self.obs[i * o..(i + 1) * o].to_vec(),
                    action: self.actions[i * a..(i + 1) * a].to_vec(),
                    next_obs: self.next_obs[i * o..(i + 1) * o].to_vec(),
                    done: self.dones[i],
                    terminated: self.terminated[i],
                };
                let data = serde_json::to_vec(&msg).expect("plain numbers always encode");
                let header = mcap::records::MessageHeader { channel_id: channel, sequence: i as u32, log_time: i as u64, publish_time: i as u64 };
                w.write_to_known_channel(&header, &data)?;
            }
            w.finish()?;
        }
        Ok(out.into_inner())
    }

    /// Decode an MCAP file, checking every transition.
    ///
    /// Reads with mcap's sans-io reader and a record-length limit: its `MessageStream`
    /// sets none inside chunks, so a corrupted record length would make it allocate
    /// without bound and abort (found by the fuzz test below).
    pub fn from_mcap(bytes: &[u8]) -> Result<Self, DemoError> {
        check_record_sizes(bytes)?;
        let options = LinearReaderOptions::default().with_record_length_limit(bytes.len().max(MAX_RECORD_BYTES));
        let mut reader = LinearReader::new_with_options(options);
        let mut rest = bytes;
        let (mut dims, mut channel, mut messages) = (None, None, Vec::new());
        while let Some(event) = reader.next_event() {
            match event? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = need.min(rest.len());
                    reader.insert(n).copy_from_slice(&rest[..n]);
                    reader.notify_read(n);
                    rest = &rest[n..];
                }
                LinearReadEvent::Record { data, opcode } => match mcap::parse_record(opcode, data)? {
                    Record::Channel(c) if c.topic == TRANSITION_TOPIC => channel = Some(c.id),
                    Record::Message { header, data } => messages.push((header.channel_id, data.into_owned())),
                    Record::Metadata(meta) if meta.name == METADATA_NAME => {
                        let field = |name: &'static str| {
                            meta.metadata.get(name).and_then(|v| v.parse::<usize>().ok()).filter(|v| *v > 0).ok_or(DemoError::BadMetadata { field: name })
                        };
                        dims = Some((field("obs_dim")?, field("act_dim")?));
                    }
                    _ => {}
                },
            }
        }
        let (obs_dim, act_dim) = dims.ok_or(DemoError::NoMetadata)?;
        let mut demos = Self::new(obs_dim, act_dim);
        for (index, (_, data)) in messages.iter().filter(|(c, _)| Some(*c) == channel).enumerate() {
            let bad = |reason: String| DemoError::BadTransition { index, reason };
            let m: TransitionMessage = serde_json::from_slice(data).map_err(|e| bad(e.to_string()))?;
            for (name, v, n) in [("obs", &m.obs, obs_dim), ("next_obs", &m.next_obs, obs_dim), ("action", &m.action, act_dim)] {
                if v.len() != n {
                    return Err(bad(format!("`{name}` has {} values, the file declares {n}", v.len())));
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(bad(format!("`{name}` holds a non-finite value")));
                }
            }
            if m.terminated && !m.done {
                return Err(bad("`terminated` is set but `done` is not".into()));
            }
            demos.push(&m.obs, &m.action, &m.next_obs, m.done, m.terminated);
        }
        if demos.is_empty() {
            return Err(DemoError::Empty);
        }
        Ok(demos)
    }

    pub fn save(&self, path: &Path) -> Result<(), DemoError> {
        let bytes = self.to_mcap()?;
        std::fs::write(path, bytes).map_err(|source| DemoError::Io { path: path.display().to_string(), source })
    }

    pub fn load(path: &Path) -> Result<Self, DemoError> {
        let bytes = std::fs::read(path).map_err(|source| DemoError::Io { path: path.display().to_string(), source })?;
        Self::from_mcap(&bytes)
    }
}

/// Walk the top-level records (opcode u8, length u64 LE, body) between the leading and
/// trailing magic, refusing any whose length runs past the file or whose chunk declares
/// more than [`MAX_CHUNK_BYTES`] decompressed. Malformed magic is left to the mcap reader.
fn check_record_sizes(bytes: &[u8]) -> Result<(), DemoError> {
    let end = bytes.len().saturating_sub(MCAP_MAGIC_LEN);
    let mut at = MCAP_MAGIC_LEN;
    while at + 9 <= end {
        let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        let body = at + 9;
        let available = end - body;
        if length > available as u64 {
            return Err(DemoError::RecordOverrun { offset: at, length, available });
        }
        // A chunk body starts with start time, end time, then the decompressed size.
        if bytes[at] == OP_CHUNK && length >= 24 {
            let size = u64::from_le_bytes(bytes[body + 16..body + 24].try_into().expect("8 bytes"));
            if size > MAX_CHUNK_BYTES {
                return Err(DemoError::ChunkTooLarge { offset: at, size });
            }
        }
        at = body + length as usize;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> Demonstrations {
        let mut d = Demonstrations::new(2, 1);
        d.push(&[0.0, 1.0], &[1.0], &[0.5, 1.5], false, false);
        d.push(&[0.5, 1.5], &[0.0], &[0.7, 1.2], true, true);
        d
    }

    #[test]
    fn oversized_chunk_is_refused_before_decoding() {
        let mut bytes = sample().to_mcap().unwrap();
        // Find the chunk record and declare an absurd decompressed size.
        let mut at = MCAP_MAGIC_LEN;
        loop {
            let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            if bytes[at] == OP_CHUNK {
                bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&u64::MAX.to_le_bytes());
                break;
            }
            at += 9 + length;
        }
        assert!(matches!(Demonstrations::from_mcap(&bytes), Err(DemoError::ChunkTooLarge { size: u64::MAX, .. })));
    }

    #[test]
    fn mcap_round_trip() {
        let d = sample();
        assert_eq!(Demonstrations::from_mcap(&d.to_mcap().unwrap()).unwrap(), d);
        assert_eq!(d.episodes(), 1);
    }

    proptest! {
        // Arbitrary corruption of a valid file is an error or a valid decode, never a panic.
        #[test]
        fn corrupted_files_never_panic(flips in proptest::collection::vec((0usize..4096, any::<u8>()), 1..8), cut in 0usize..4096) {
            let mut bytes = sample().to_mcap().unwrap();
            for (at, v) in flips {
                let i = at % bytes.len();
                bytes[i] = v;
            }
            bytes.truncate(cut.max(1).min(bytes.len()));
            if let Ok(d) = Demonstrations::from_mcap(&bytes) {
                prop_assert!(d.obs.iter().chain(&d.actions).chain(&d.next_obs).all(|v| v.is_finite()));
                prop_assert_eq!(d.obs.len(), d.len() * d.obs_dim);
            }
        }

        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = Demonstrations::from_mcap(&bytes);
        }
    }
}
