//! What a restarted learner continues from, on disk, beyond the policies the checkpoint
//! store keeps: the pieces every algorithm's saved state shares — a directory replaced
//! atomically, the random stream's exact position — and Adam's state for PPO, recurrent
//! PPO and the GAIL / AIRL discriminator: the moments, the update counter and the random
//! stream, tagged with the weights they go with. TD3/DDPG's fuller state (target networks,
//! two optimisers) is `td3::state`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::TrainError;
use crate::nn::params::{export, import_with_ids, param_ids};

pub(crate) fn failed(path: &Path, reason: impl ToString) -> TrainError {
    TrainError::State { path: path.to_path_buf(), reason: reason.to_string() }
}

/// A ChaCha8 stream's seed (hex), stream and word position: the exact point of the random
/// stream, so a restored learner draws what the saved one would have drawn next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RngPosition {
    pub(crate) seed: String,
    pub(crate) stream: u64,
    pub(crate) word_pos: String,
}

/// A saved random-stream position that cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub(crate) enum RngPositionError {
    #[error("the seed is not 32 hex bytes")]
    Seed,
    #[error("word_pos: {0}")]
    WordPos(std::num::ParseIntError),
}

impl RngPosition {
    pub(crate) fn of(rng: &ChaCha8Rng) -> Self {
        Self { seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(), stream: rng.get_stream(), word_pos: rng.get_word_pos().to_string() }
    }

    pub(crate) fn restore(&self) -> Result<ChaCha8Rng, RngPositionError> {
        let bytes: Vec<u8> = (0..self.seed.len() / 2).filter_map(|i| u8::from_str_radix(self.seed.get(2 * i..2 * i + 2)?, 16).ok()).collect();
        let seed: [u8; 32] = bytes.try_into().map_err(|_| RngPositionError::Seed)?;
        let word_pos: u128 = self.word_pos.parse().map_err(RngPositionError::WordPos)?;
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

/// Write a state directory: `write` fills a sibling temporary directory with `files`,
/// which are synced before it replaces `dir` (the old one kept until the new one is in
/// place, [`saved_dir`] finding it after a crash between the two renames).
pub(crate) fn replace_dir(dir: &Path, files: &[&str], write: impl FnOnce(&Path) -> Result<(), TrainError>) -> Result<(), TrainError> {
    let tmp = dir.with_extension("saving");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| failed(&tmp, e))?;
    write(&tmp)?;
    // Every file on disk before the swap: a crash after it must not find short files.
    for file in files {
        let path = tmp.join(file);
        std::fs::File::open(&path).and_then(|f| f.sync_all()).map_err(|e| failed(&path, e))?;
    }
    crate::checkpoint::sync_dir(&tmp).map_err(|e| failed(&tmp, e))?;
    let old = dir.with_extension("old");
    let _ = std::fs::remove_dir_all(&old);
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(|e| failed(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| failed(dir, e))?;
    let parent = dir.parent().unwrap_or(Path::new("."));
    crate::checkpoint::sync_dir(parent).map_err(|e| failed(parent, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Where a state saved with `marker` in it is: `dir`, or the previous one if a save was
/// interrupted between its two renames.
pub(crate) fn saved_dir(dir: &Path, marker: &str) -> Option<PathBuf> {
    [dir.to_path_buf(), dir.with_extension("old")].into_iter().find(|d| d.join(marker).exists())
}

const ADAM_FORMAT: u32 = 1;
const ADAM: &str = "adam.bpk";
const COUNTERS: &str = "optimizer.toml";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct AdamCounters {
    format: u32,
    /// The weights these moments go with: a published policy's version, or a
    /// discriminator's round count.
    #[serde(alias = "policy_version")]
    version: u64,
    updates: u64,
    rng: RngPosition,
    /// The ids Adam's record is keyed by, per parameter path.
    param_ids: BTreeMap<String, u64>,
}

/// A network's Adam state as [`save_adam_state`] wrote it: what PPO, recurrent PPO and the
/// GAIL / AIRL discriminator continue from.
pub(crate) struct AdamState<M> {
    /// The model, its parameters given the ids the saved moments are keyed by.
    pub model: M,
    pub optimizer: ModuleOptimizer,
    pub rng: ChaCha8Rng,
    pub updates: u64,
}

/// Save `model`'s Adam moments, its update count and random stream, for the weights
/// `version` names (the policy version `model` was just published as, or the
/// discriminator round count its reward file was just saved with).
pub(crate) fn save_adam_state<M: Module>(dir: &Path, model: &M, optimizer: &ModuleOptimizer, rng: &ChaCha8Rng, updates: u64, version: u64) -> Result<(), TrainError> {
    replace_dir(dir, &[ADAM, COUNTERS], |tmp| {
        optimizer.save(tmp.join(ADAM)).map_err(|e| failed(&tmp.join(ADAM), e))?;
        let counters = AdamCounters { format: ADAM_FORMAT, version, updates, rng: RngPosition::of(rng), param_ids: param_ids(model) };
        let text = toml::to_string(&counters).map_err(|e| failed(&tmp.join(COUNTERS), e))?;
        std::fs::write(tmp.join(COUNTERS), text).map_err(|e| failed(&tmp.join(COUNTERS), e))
    })
}

/// The Adam state saved in `dir` for `version`, applied to `model` (which holds that
/// version's weights). `Ok(Err(v))` when the state there belongs to `v` instead — a
/// learner that died between saving the weights and saving their moments: those do not
/// fit these weights.
pub(crate) fn load_adam_state<M: Module>(dir: &Path, model: M, adam: &AdamConfig, version: u64) -> Result<Result<AdamState<M>, u64>, TrainError> {
    let Some(dir) = saved_dir(dir, COUNTERS) else { return Err(failed(dir, "no saved optimizer state")) };
    let path = dir.join(COUNTERS);
    let text = std::fs::read_to_string(&path).map_err(|e| failed(&path, e))?;
    let c: AdamCounters = toml::from_str(&text).map_err(|e| failed(&path, e))?;
    if c.format != ADAM_FORMAT {
        return Err(failed(&path, format!("format {} (this build reads {ADAM_FORMAT})", c.format)));
    }
    if c.version != version {
        return Ok(Err(c.version));
    }
    let model = import_with_ids(model.clone(), &export(&model), &c.param_ids).map_err(|e| failed(&path, e))?;
    let optimizer = adam.init().load(dir.join(ADAM)).map_err(|e| failed(&dir.join(ADAM), e))?;
    let rng = c.rng.restore().map_err(|e| failed(&path, format!("rng: {e}")))?;
    Ok(Ok(AdamState { model, optimizer, rng, updates: c.updates }))
}

/// The version of the weights whose Adam state `dir` holds, if it holds one that reads.
pub fn adam_state_version(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(saved_dir(dir, COUNTERS)?.join(COUNTERS)).ok()?;
    toml::from_str::<AdamCounters>(&text).ok().map(|c| c.version)
}
