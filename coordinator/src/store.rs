//! The checkpoints of one run, on disk: `ROOT/v0000000042/` holds version 42 as a
//! checkpoint directory (`weights.safetensors` + `metadata.toml`, see
//! `glidepath_learner::checkpoint`).
//!
//! - Versions only grow: publishing a version at or below the latest is refused, so a
//!   restarted learner can never reuse one.
//! - A version is written into a hidden temporary directory and renamed into place, so
//!   a crash mid-write leaves the previous checkpoints intact and no half version.
//! - The last `keep_last` versions and the best by evaluation score are kept; older ones
//!   are deleted after each publication.
//! - Reads go through `Policy::load`, which checks the weights hash and every shape.
//! - A version held for evaluation ([`CheckpointStore::hold_latest`]) is not pruned until
//!   its score is recorded or it is released, so the score always finds it.
//! - Scores live in `ROOT/scores.toml` (written atomically), so the best version is
//!   still known after a resume.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use glidepath_learner::Policy;
use glidepath_learner::checkpoint::{CheckpointError, content_hash};
use glidepath_proto::v1::CheckpointInfo;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("checkpoint store {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("checkpoint version {version}")]
    Checkpoint { version: u64, source: CheckpointError },
    #[error("policy version {got} is not above the latest stored version {latest}: versions are never reused")]
    VersionNotIncreasing { latest: u64, got: u64 },
    #[error("no checkpoint version {0} is stored")]
    NotFound(u64),
    #[error("keep_last must be at least 1")]
    KeepLast,
    #[error("checkpoint scores {path}: {reason}")]
    Scores { path: PathBuf, reason: String },
    #[error("checkpoint store entry {path} is not a directory of the store's own (a symbolic link, or a file): refused")]
    Foreign { path: PathBuf },
}

pub struct CheckpointStore {
    root: PathBuf,
    keep_last: usize,
    /// Stored versions and their evaluation scores, where evaluated.
    entries: BTreeMap<u64, Option<f64>>,
    /// Versions being evaluated: kept until scored or released.
    held: BTreeSet<u64>,
    /// The latest version's bundle and its info, kept for fast serving.
    latest: Option<(CheckpointInfo, Vec<u8>)>,
}

fn version_dir(root: &Path, version: u64) -> PathBuf {
    root.join(format!("v{version:010}"))
}

const SCORES: &str = "scores.toml";

/// `scores.toml`: version (as a string key, TOML's keys are strings) → score.
fn read_scores(root: &Path) -> Result<BTreeMap<u64, f64>, StoreError> {
    let path = root.join(SCORES);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(source) => return Err(StoreError::Io { path, source }),
    };
    let table: BTreeMap<String, f64> = toml::from_str(&text).map_err(|e| StoreError::Scores { path: path.clone(), reason: e.to_string() })?;
    table.into_iter().map(|(k, v)| k.parse::<u64>().map(|k| (k, v)).map_err(|_| StoreError::Scores { path: path.clone(), reason: format!("`{k}` is not a version") })).collect()
}

impl CheckpointStore {
    /// Open (creating if needed) the store at `root` to write to it; versions already
    /// there are kept, as when a run is resumed. Leftover temporary directories of an
    /// interrupted write are removed: only the job that owns the run directory (its lock
    /// held) opens its store this way.
    pub fn open(root: &Path, keep_last: usize) -> Result<Self, StoreError> {
        if keep_last == 0 {
            return Err(StoreError::KeepLast);
        }
        std::fs::create_dir_all(root).map_err(|source| StoreError::Io { path: root.to_path_buf(), source })?;
        Self::scan(root, keep_last, true)
    }

    /// Open a store to read it — a running job's, say, for `coordinator eval`: nothing
    /// is created or removed, and a version pruned while it is being listed is skipped.
    pub fn open_read_only(root: &Path) -> Result<Self, StoreError> {
        Self::scan(root, usize::MAX, false)
    }

    fn scan(root: &Path, keep_last: usize, writer: bool) -> Result<Self, StoreError> {
        let io = |source| StoreError::Io { path: root.to_path_buf(), source };
        let mut store = Self { root: root.to_path_buf(), keep_last, entries: BTreeMap::new(), held: BTreeSet::new(), latest: None };
        for item in std::fs::read_dir(root).map_err(io)? {
            let item = item.map_err(io)?;
            let name = item.file_name().to_string_lossy().into_owned();
            if name.starts_with(".tmp-") {
                if writer {
                    std::fs::remove_dir_all(item.path()).map_err(io)?;
                }
                continue;
            }
            // Only the names the store writes count as versions ("v" and ten digits): "v1",
            // "v+1" or "v0000000001.bak" are someone else's, and never read.
            let Some(version) = name.strip_prefix('v').filter(|d| d.len() == 10 && d.bytes().all(|b| b.is_ascii_digit())).and_then(|d| d.parse::<u64>().ok()) else { continue };
            // A version that leads out of the store (a link) is refused, not followed.
            if !item.file_type().map_err(io)?.is_dir() {
                return Err(StoreError::Foreign { path: item.path() });
            }
            match Policy::load(&item.path()) {
                Ok(_) => {}
                // Pruned by the job that writes the store since it was listed.
                Err(CheckpointError::Io { source, .. }) if !writer && source.kind() == std::io::ErrorKind::NotFound => continue,
                Err(source) => return Err(StoreError::Checkpoint { version, source }),
            }
            store.entries.insert(version, None);
        }
        for (version, score) in read_scores(root)? {
            if let Some(entry) = store.entries.get_mut(&version) {
                *entry = Some(score);
            }
        }
        while let Some(&v) = store.entries.keys().next_back() {
            match store.read_bundle(v) {
                Ok(bundle) => {
                    store.latest = Some(bundle);
                    break;
                }
                Err(StoreError::Checkpoint { source: CheckpointError::Io { source, .. }, .. }) if !writer && source.kind() == std::io::ErrorKind::NotFound => {
                    store.entries.remove(&v);
                }
                Err(e) => return Err(e),
            }
        }
        Ok(store)
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn latest(&self) -> Option<&CheckpointInfo> {
        self.latest.as_ref().map(|(info, _)| info)
    }

    pub fn versions(&self) -> Vec<u64> {
        self.entries.keys().copied().collect()
    }

    /// Store `policy` as its `meta.policy_version`.
    pub fn publish(&mut self, policy: &Policy) -> Result<CheckpointInfo, StoreError> {
        let version = policy.meta.policy_version;
        if let Some(&latest) = self.entries.keys().next_back() {
            if version <= latest {
                return Err(StoreError::VersionNotIncreasing { latest, got: version });
            }
        }
        let tmp = self.root.join(format!(".tmp-v{version:010}"));
        let dir = version_dir(&self.root, version);
        let checkpoint = |source| StoreError::Checkpoint { version, source };
        // A failed write (a full disk, a read-only directory) leaves the stored versions
        // as they were and no temporary behind.
        if let Err(e) = policy.save(&tmp) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(checkpoint(e));
        }
        std::fs::rename(&tmp, &dir).map_err(|source| StoreError::Io { path: dir.clone(), source })?;
        glidepath_learner::checkpoint::sync_dir(&self.root).map_err(|source| StoreError::Io { path: self.root.clone(), source })?;
        let bundle = policy.to_bundle().map_err(checkpoint)?;
        let info = info_of(policy, &bundle);
        self.entries.insert(version, None);
        self.latest = Some((info.clone(), bundle));
        self.prune()?;
        Ok(info)
    }

    /// Record an evaluation score (higher is better) for a stored version, releasing it
    /// if it was held.
    pub fn record_score(&mut self, version: u64, score: f64) -> Result<(), StoreError> {
        *self.entries.get_mut(&version).ok_or(StoreError::NotFound(version))? = Some(score);
        self.held.remove(&version);
        self.write_scores()?;
        self.prune()
    }

    /// Keep the latest version (its directory, for an evaluation to load) until its score
    /// is recorded or [`Self::release`] lets it go; its version and directory.
    pub fn hold_latest(&mut self) -> Option<(u64, PathBuf)> {
        let version = *self.entries.keys().next_back()?;
        self.held.insert(version);
        Some((version, version_dir(&self.root, version)))
    }

    /// Let a held version be pruned again (its evaluation failed).
    pub fn release(&mut self, version: u64) -> Result<(), StoreError> {
        self.held.remove(&version);
        self.prune()
    }

    fn write_scores(&self) -> Result<(), StoreError> {
        let table: BTreeMap<String, f64> = self.entries.iter().filter_map(|(v, s)| s.map(|s| (v.to_string(), s))).collect();
        let path = self.root.join(SCORES);
        let text = toml::to_string(&table).map_err(|e| StoreError::Scores { path: path.clone(), reason: e.to_string() })?;
        let tmp = self.root.join(".scores.toml.tmp");
        std::fs::write(&tmp, text).map_err(|source| StoreError::Io { path: tmp.clone(), source })?;
        std::fs::rename(&tmp, &path).map_err(|source| StoreError::Io { path, source })
    }

    /// The stored version with the highest evaluation score.
    pub fn best(&self) -> Option<u64> {
        self.entries.iter().filter_map(|(v, score)| score.map(|s| (*v, s))).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(v, _)| v)
    }

    /// A version as a verified bundle, with its info.
    pub fn bundle(&self, version: u64) -> Result<(CheckpointInfo, Vec<u8>), StoreError> {
        match &self.latest {
            Some((info, bytes)) if info.version == version => Ok((info.clone(), bytes.clone())),
            _ => self.read_bundle(version),
        }
    }

    /// Load a stored version as a policy (hash and shapes checked).
    pub fn load(&self, version: u64) -> Result<Policy, StoreError> {
        if !self.entries.contains_key(&version) {
            return Err(StoreError::NotFound(version));
        }
        Policy::load(&version_dir(&self.root, version)).map_err(|source| StoreError::Checkpoint { version, source })
    }

    fn read_bundle(&self, version: u64) -> Result<(CheckpointInfo, Vec<u8>), StoreError> {
        let policy = self.load(version)?;
        let bundle = policy.to_bundle().map_err(|source| StoreError::Checkpoint { version, source })?;
        Ok((info_of(&policy, &bundle), bundle))
    }

    fn prune(&mut self) -> Result<(), StoreError> {
        let best = self.best();
        let recent: Vec<u64> = self.entries.keys().rev().take(self.keep_last).copied().collect();
        let doomed: Vec<u64> = self.entries.keys().copied().filter(|v| !recent.contains(v) && Some(*v) != best && !self.held.contains(v)).collect();
        let pruned = !doomed.is_empty();
        for v in doomed {
            let dir = version_dir(&self.root, v);
            std::fs::remove_dir_all(&dir).map_err(|source| StoreError::Io { path: dir, source })?;
            self.entries.remove(&v);
        }
        if pruned { self.write_scores() } else { Ok(()) }
    }
}

fn info_of(policy: &Policy, bundle: &[u8]) -> CheckpointInfo {
    CheckpointInfo { version: policy.meta.policy_version, sha256: content_hash(bundle), size_bytes: bundle.len() as u64, train_step: policy.meta.training_step }
}
