//! Checkpoints and the inference API actors use.
//!
//! A checkpoint is a directory with two files:
//! - `weights.safetensors`: every network parameter as an f32 tensor named by its module
//!   path (`actor.layers.0.weight`);
//! - `metadata.toml`: algorithm, spaces, network shapes, observation normaliser, training
//!   step, policy version, and the SHA-256 of the weights file, which ties the two
//!   together so that a torn or tampered write is refused at load.
//!
//! TOML rather than JSON because spaces may have infinite bounds, which JSON cannot hold.
//!
//! Over the network a checkpoint travels as one byte string, its *bundle*
//! ([`Policy::to_bundle`]): the weights file with the metadata TOML embedded in the
//! safetensors header under `glidepath.metadata`. The receiver checks the bundle's
//! SHA-256 against what the server announced, then the weights hash inside.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use burn::module::Module;
use glidepath_actor::env::Space;
use rand::{Rng, SeedableRng};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::networks::{
    ActionHead, ActorCritic, ActorCriticConfig, DeterministicActor, DeterministicActorConfig, RecurrentActorCritic, RecurrentActorCriticConfig,
    RecurrentState,
};
use crate::nn::params::{WeightsError, NamedTensor, export, import};
use crate::nn::{infer_device, matrix, values, vector};
use crate::normalize::ObsNormalizer;

pub const WEIGHTS_FILE: &str = "weights.safetensors";
pub const METADATA_FILE: &str = "metadata.toml";
/// Bumped when the layout changes incompatibly.
pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read or write {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a valid checkpoint metadata file: {reason}")]
    Metadata { path: PathBuf, reason: String },
    #[error("{path} is not a valid safetensors file: {reason}")]
    Weights { path: PathBuf, reason: String },
    #[error("the weights file's SHA-256 is {found}, the metadata expects {expected}: the checkpoint is corrupted or was written partially")]
    HashMismatch { expected: String, found: String },
    #[error("checkpoint format {found} is not supported (this build reads format {FORMAT_VERSION})")]
    Format { found: u32 },
    #[error("the checkpoint does not fit the network its metadata describes")]
    Shape(#[from] WeightsError),
    #[error("the checkpoint's network cannot be built: {reason}")]
    Network { reason: String },
    #[error("the checkpoint's {which} space is {found}, the caller expects {expected}")]
    SpaceMismatch { which: &'static str, expected: String, found: String },
    #[error("the policy was trained with action masks: it needs the environment's mask of {n} flags allowing at least one action, got {found}")]
    ActionMask { n: usize, found: String },
}

/// The network a checkpoint holds, with the shapes needed to rebuild it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "config")]
pub enum NetworkSpec {
    ActorCritic(ActorCriticConfig),
    RecurrentActorCritic(RecurrentActorCriticConfig),
    DeterministicActor(DeterministicActorConfig),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    pub format: u32,
    pub algorithm: String,
    pub observation_space: Space,
    pub action_space: Space,
    pub network: NetworkSpec,
    pub obs_normalizer: Option<ObsNormalizer>,
    pub training_step: u64,
    pub policy_version: u64,
    /// Lower-case hex SHA-256 of `weights.safetensors`.
    pub weights_sha256: String,
    /// The job's curriculum when the checkpoint was stored (set by the coordinator).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curriculum: Option<CurriculumMark>,
}

/// Where a job's curriculum stood: the current phase, and the environment step at which
/// each phase so far began.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurriculumMark {
    pub phase: u32,
    pub phase_name: String,
    pub phase_started_at_step: Vec<u64>,
}

/// The inference network, on the inference device.
pub(crate) enum Net {
    ActorCritic(ActorCritic),
    Recurrent(RecurrentActorCritic),
    Deterministic(DeterministicActor),
}

/// The networks a [`Policy`] acts with.
pub(crate) trait InferenceNet: Module {
    fn into_net(self) -> Net;
}

impl InferenceNet for ActorCritic {
    fn into_net(self) -> Net {
        Net::ActorCritic(self)
    }
}

impl InferenceNet for RecurrentActorCritic {
    fn into_net(self) -> Net {
        Net::Recurrent(self)
    }
}

impl InferenceNet for DeterministicActor {
    fn into_net(self) -> Net {
        Net::Deterministic(self)
    }
}

/// What a policy carries between steps of one environment: the LSTM state for recurrent
/// policies, nothing otherwise.
#[derive(Clone, Debug, Default)]
pub struct PolicyState(Option<RecurrentState>);

/// A trained policy ready to act: `Policy::load(dir)?.act(obs, &mut state, …)`.
pub struct Policy {
    pub meta: CheckpointMeta,
    net: Net,
    log_std: Vec<f32>,
}

impl Policy {
    /// Wrap networks an algorithm trained (moved to the inference device).
    fn from_parts(meta: CheckpointMeta, tensors: &BTreeMap<String, NamedTensor>) -> Result<Self, CheckpointError> {
        let dev = infer_device();
        // Weights are imported into a freshly built network, so a checkpoint is only ever
        // read into a network of exactly the shape its metadata declares.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        if let NetworkSpec::ActorCritic(ActorCriticConfig { image: Some(image), obs_dim, .. }) = &meta.network {
            if let Some(reason) = image.problem(*obs_dim) {
                return Err(CheckpointError::Network { reason: format!("image: {reason}") });
            }
        }
        let net = match &meta.network {
            NetworkSpec::ActorCritic(c) => Net::ActorCritic(import(c.init(&dev, &mut rng), tensors)?),
            NetworkSpec::RecurrentActorCritic(c) => Net::Recurrent(import(c.init(&dev, &mut rng), tensors)?),
            NetworkSpec::DeterministicActor(c) => Net::Deterministic(import(c.init(&dev, &mut rng), tensors)?),
        };
        let log_std = tensors.get("log_std").map(|t| t.values.clone()).unwrap_or_default();
        Ok(Self { meta, net, log_std })
    }

    /// Wrap the network an algorithm trains (its inference copy, `valid()`);
    /// `meta.weights_sha256` is filled in. The module is taken as it is rather than
    /// rebuilt from its weights: the serial runner publishes a policy every gradient step.
    pub(crate) fn from_module<M: InferenceNet>(mut meta: CheckpointMeta, module: M) -> Result<Self, CheckpointError> {
        let tensors = export(&module);
        meta.weights_sha256 = sha256_hex(&encode_weights(&tensors)?);
        let log_std = tensors.get("log_std").map(|t| t.values.clone()).unwrap_or_default();
        Ok(Self { meta, net: module.into_net(), log_std })
    }

    /// Metadata for a freshly trained policy (the hash is filled in when it is built).
    pub(crate) fn meta(algorithm: &str, observation_space: &Space, action_space: &Space, network: NetworkSpec, obs_normalizer: Option<ObsNormalizer>, training_step: u64, policy_version: u64) -> CheckpointMeta {
        CheckpointMeta {
            format: FORMAT_VERSION,
            algorithm: algorithm.to_string(),
            observation_space: observation_space.clone(),
            action_space: action_space.clone(),
            network,
            obs_normalizer,
            training_step,
            policy_version,
            weights_sha256: String::new(),
            curriculum: None,
        }
    }

    pub(crate) fn tensors(&self) -> BTreeMap<String, NamedTensor> {
        match &self.net {
            Net::ActorCritic(m) => export(m),
            Net::Recurrent(m) => export(m),
            Net::Deterministic(m) => export(m),
        }
    }

    /// Write the checkpoint into `dir` (created if missing). Each file is written to a
    /// temporary name and renamed, so a reader never sees half a file; the hash in the
    /// metadata catches a weights file from another save.
    pub fn save(&self, dir: &Path) -> Result<(), CheckpointError> {
        std::fs::create_dir_all(dir).map_err(|source| CheckpointError::Io { path: dir.to_path_buf(), source })?;
        let bytes = encode_weights(&self.tensors())?;
        let mut meta = self.meta.clone();
        meta.weights_sha256 = sha256_hex(&bytes);
        let text = toml::to_string(&meta).map_err(|e| CheckpointError::Metadata { path: dir.join(METADATA_FILE), reason: e.to_string() })?;
        write_atomic(&dir.join(WEIGHTS_FILE), &bytes)?;
        write_atomic(&dir.join(METADATA_FILE), text.as_bytes())
    }

    /// The checkpoint as one byte string (see the module documentation).
    pub fn to_bundle(&self) -> Result<Vec<u8>, CheckpointError> {
        write_bundle(&self.tensors(), |weights_sha256| {
            let meta = CheckpointMeta { weights_sha256, ..self.meta.clone() };
            toml::to_string(&meta).map_err(|e| CheckpointError::Metadata { path: PathBuf::from(BUNDLE_METADATA_KEY), reason: e.to_string() })
        })
    }

    /// Read a bundle, verifying format, the weights hash and every tensor's shape.
    pub fn from_bundle(bytes: &[u8]) -> Result<Self, CheckpointError> {
        let where_ = || PathBuf::from(BUNDLE_METADATA_KEY);
        let (text, tensors) = read_bundle(bytes, &where_())?;
        let meta: CheckpointMeta = toml::from_str(&text).map_err(|e| CheckpointError::Metadata { path: where_(), reason: e.to_string() })?;
        if meta.format != FORMAT_VERSION {
            return Err(CheckpointError::Format { found: meta.format });
        }
        let found = weights_hash(&tensors)?;
        if found != meta.weights_sha256 {
            return Err(CheckpointError::HashMismatch { expected: meta.weights_sha256.clone(), found });
        }
        Self::from_parts(meta, &tensors)
    }

    /// Read a checkpoint, verifying format, hash and every tensor's shape.
    pub fn load(dir: &Path) -> Result<Self, CheckpointError> {
        let meta_path = dir.join(METADATA_FILE);
        let text = std::fs::read_to_string(&meta_path).map_err(|source| CheckpointError::Io { path: meta_path.clone(), source })?;
        let meta: CheckpointMeta = toml::from_str(&text).map_err(|e| CheckpointError::Metadata { path: meta_path.clone(), reason: e.to_string() })?;
        if meta.format != FORMAT_VERSION {
            return Err(CheckpointError::Format { found: meta.format });
        }
        let weights_path = dir.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&weights_path).map_err(|source| CheckpointError::Io { path: weights_path.clone(), source })?;
        let found = sha256_hex(&bytes);
        if found != meta.weights_sha256 {
            return Err(CheckpointError::HashMismatch { expected: meta.weights_sha256.clone(), found });
        }
        let tensors = decode_weights(&bytes).map_err(|reason| CheckpointError::Weights { path: weights_path, reason })?;
        Self::from_parts(meta, &tensors)
    }

    /// Refuse a policy whose spaces differ from the environment's.
    pub fn check_spaces(&self, observation: &Space, action: &Space) -> Result<(), CheckpointError> {
        for (which, expected, found) in [("observation", observation, &self.meta.observation_space), ("action", action, &self.meta.action_space)] {
            if expected != found {
                return Err(CheckpointError::SpaceMismatch { which, expected: expected.to_string(), found: found.to_string() });
            }
        }
        Ok(())
    }

    /// The actor-critic network of a PPO policy, for collectors that need its values as
    /// well as its actions; `None` for other networks.
    pub(crate) fn actor_critic(&self) -> Option<(&ActorCritic, &ActorCriticConfig)> {
        match (&self.net, &self.meta.network) {
            (Net::ActorCritic(m), NetworkSpec::ActorCritic(c)) => Some((m, c)),
            _ => None,
        }
    }

    /// This policy's weights loaded into `model` — a learner's network `spec` over these
    /// spaces — for a learner continuing from it; another network or spaces are refused.
    pub(crate) fn weights_for<M: Module>(&self, observation: &Space, action: &Space, spec: &NetworkSpec, model: M) -> Result<M, CheckpointError> {
        self.check_spaces(observation, action)?;
        if self.meta.network != *spec {
            return Err(CheckpointError::SpaceMismatch { which: "network", expected: format!("{spec:?}"), found: format!("{:?}", self.meta.network) });
        }
        Ok(import(model, &self.tensors())?)
    }

    /// The network of a recurrent-PPO policy; `None` for other networks.
    pub(crate) fn recurrent_actor_critic(&self) -> Option<(&RecurrentActorCritic, &RecurrentActorCriticConfig)> {
        match (&self.net, &self.meta.network) {
            (Net::Recurrent(m), NetworkSpec::RecurrentActorCritic(c)) => Some((m, c)),
            _ => None,
        }
    }

    /// A fresh per-environment state (zero LSTM state for recurrent policies).
    pub fn initial_state(&self) -> PolicyState {
        match &self.net {
            Net::Recurrent(m) => PolicyState(Some(m.initial_state(1))),
            _ => PolicyState(None),
        }
    }

    /// The deterministic actor's actions in its normalised box [−1, 1]^d for `n` raw
    /// observations (row-major): what TD3/DDPG actors explore around and store. Refused
    /// for other networks and for observations of the wrong size or with non-finite values.
    pub fn normalized_actions(&self, obs: &[f32]) -> Result<Vec<f32>, CheckpointError> {
        let dim = self.meta.observation_space.flat_dim();
        if dim == 0 || obs.len() % dim != 0 || obs.iter().any(|v| !v.is_finite()) {
            return Err(CheckpointError::SpaceMismatch {
                which: "observation",
                expected: format!("rows of {}", self.meta.observation_space),
                found: format!("{} values{}", obs.len(), if obs.iter().any(|v| !v.is_finite()) { " with non-finite entries" } else { "" }),
            });
        }
        let Net::Deterministic(m) = &self.net else {
            return Err(CheckpointError::SpaceMismatch { which: "network", expected: "a deterministic actor (TD3/DDPG)".into(), found: self.meta.algorithm.clone() });
        };
        let mut o = obs.to_vec();
        if let Some(norm) = &self.meta.obs_normalizer {
            norm.normalize(&mut o);
        }
        Ok(values(m.forward(matrix(&o, obs.len() / dim, dim, &infer_device()))))
    }

    /// Map a deterministic actor's normalised action to the environment's box (identity
    /// for other networks, whose actions are already the environment's).
    pub fn to_env_action(&self, a: &[f32]) -> Vec<f32> {
        match &self.meta.network {
            NetworkSpec::DeterministicActor(c) => a.iter().zip(c.low.iter().zip(&c.high)).map(|(a, (l, h))| l + (a.clamp(-1.0, 1.0) + 1.0) * 0.5 * (h - l)).collect(),
            _ => a.to_vec(),
        }
    }

    /// The action for one raw observation. `episode_start` clears a recurrent state;
    /// `deterministic` takes the distribution's mode (evaluation) instead of sampling.
    /// The observation must be finite and of the checkpoint's observation size. A policy
    /// trained with action masks refuses to act without one ([`Self::act_masked`]).
    pub fn act(&self, obs: &[f32], state: &mut PolicyState, episode_start: bool, deterministic: bool, rng: &mut impl Rng) -> Result<Vec<f32>, CheckpointError> {
        self.act_masked(obs, None, state, episode_start, deterministic, rng)
    }

    /// Whether the policy was trained with action masks and needs the environment's
    /// ([`Self::act_masked`]).
    pub fn masks_actions(&self) -> bool {
        self.head().is_some_and(|h| h.masked())
    }

    fn head(&self) -> Option<&ActionHead> {
        match &self.meta.network {
            NetworkSpec::ActorCritic(c) => Some(&c.head),
            NetworkSpec::RecurrentActorCritic(c) => Some(&c.head),
            NetworkSpec::DeterministicActor(_) => None,
        }
    }

    /// [`Self::act`] with the environment's action mask for this observation
    /// ([`Env::action_mask`](glidepath_actor::env::Env::action_mask)): a policy trained
    /// with masks acts over the allowed actions only; one trained without ignores it, as
    /// it was trained.
    pub fn act_masked(&self, obs: &[f32], mask: Option<&[bool]>, state: &mut PolicyState, episode_start: bool, deterministic: bool, rng: &mut impl Rng) -> Result<Vec<f32>, CheckpointError> {
        let allowed = match (self.head(), mask) {
            (Some(head), Some(mask)) if head.masked() => {
                if mask.len() != head.outputs() || !mask.contains(&true) {
                    return Err(CheckpointError::ActionMask { n: head.outputs(), found: format!("{mask:?}") });
                }
                Some(mask)
            }
            (Some(head), None) if head.masked() => return Err(CheckpointError::ActionMask { n: head.outputs(), found: "none".into() }),
            _ => None,
        };
        let dim = self.meta.observation_space.flat_dim();
        if obs.len() != dim || obs.iter().any(|v| !v.is_finite()) {
            return Err(CheckpointError::SpaceMismatch {
                which: "observation",
                expected: self.meta.observation_space.to_string(),
                found: format!("{} values{}", obs.len(), if obs.iter().any(|v| !v.is_finite()) { " with non-finite entries" } else { "" }),
            });
        }
        let mut o = obs.to_vec();
        if let Some(norm) = &self.meta.obs_normalizer {
            norm.normalize(&mut o);
        }
        let dev = infer_device();
        let x = matrix(&o, 1, dim, &dev);
        Ok(match (&self.net, &self.meta.network) {
            (Net::ActorCritic(m), NetworkSpec::ActorCritic(c)) => c.head.sample(&values(m.actor_forward(x)), &self.log_std, allowed, deterministic, rng).env_action,
            (Net::Recurrent(m), NetworkSpec::RecurrentActorCritic(c)) => {
                let s = state.0.take().unwrap_or_else(|| m.initial_state(1));
                let start = vector(&[if episode_start { 1.0 } else { 0.0 }], &dev);
                let (out, _, next) = m.step(x, s, start);
                state.0 = Some(next);
                c.head.sample(&values(out), &self.log_std, allowed, deterministic, rng).env_action
            }
            (Net::Deterministic(m), NetworkSpec::DeterministicActor(_)) => self.to_env_action(&values(m.forward(x))),
            _ => unreachable!("the network is built from the metadata's spec"),
        })
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

const BUNDLE_METADATA_KEY: &str = "glidepath.metadata";

/// SHA-256 of `bytes` as lower-case hex: the content hash of weights files and bundles.
pub fn content_hash(bytes: &[u8]) -> String {
    sha256_hex(bytes)
}

fn encode_weights(tensors: &BTreeMap<String, NamedTensor>) -> Result<Vec<u8>, CheckpointError> {
    encode_tensors(tensors, None)
}

/// SHA-256 of the weights file these tensors make: what metadata ties itself to.
pub(crate) fn weights_hash(tensors: &BTreeMap<String, NamedTensor>) -> Result<String, CheckpointError> {
    Ok(sha256_hex(&encode_weights(tensors)?))
}

/// Tensors with a metadata text in the safetensors header (bundles, learned-reward files);
/// `metadata` gets the weights' hash to record.
pub(crate) fn write_bundle(
    tensors: &BTreeMap<String, NamedTensor>,
    metadata: impl FnOnce(String) -> Result<String, CheckpointError>,
) -> Result<Vec<u8>, CheckpointError> {
    let text = metadata(weights_hash(tensors)?)?;
    encode_tensors(tensors, Some(text))
}

/// The metadata text and the tensors of what `write_bundle` wrote; `path` names it in errors.
pub(crate) fn read_bundle(bytes: &[u8], path: &Path) -> Result<(String, BTreeMap<String, NamedTensor>), CheckpointError> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| CheckpointError::Weights { path: path.to_path_buf(), reason: e.to_string() })?;
    let text = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(BUNDLE_METADATA_KEY))
        .cloned()
        .ok_or_else(|| CheckpointError::Metadata { path: path.to_path_buf(), reason: "the file carries no metadata".into() })?;
    let tensors = decode_weights(bytes).map_err(|reason| CheckpointError::Weights { path: path.to_path_buf(), reason })?;
    Ok((text, tensors))
}

pub(crate) fn encode_tensors(tensors: &BTreeMap<String, NamedTensor>, metadata: Option<String>) -> Result<Vec<u8>, CheckpointError> {
    let raw: Vec<(String, Vec<usize>, Vec<u8>)> =
        tensors.iter().map(|(name, t)| (name.clone(), t.shape.clone(), t.values.iter().flat_map(|v| v.to_le_bytes()).collect())).collect();
    let views = raw
        .iter()
        .map(|(name, shape, data)| TensorView::new(Dtype::F32, shape.clone(), data).map(|v| (name.clone(), v)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| CheckpointError::Weights { path: PathBuf::from(WEIGHTS_FILE), reason: e.to_string() })?;
    // One header entry only: safetensors writes its metadata map in HashMap order, and
    // content hashes need the same bytes for the same checkpoint every time.
    let info = match metadata {
        Some(m) => HashMap::from([(BUNDLE_METADATA_KEY.to_string(), m)]),
        None => HashMap::from([("format".to_string(), "glidepath".to_string())]),
    };
    safetensors::serialize(views, Some(info)).map_err(|e| CheckpointError::Weights { path: PathBuf::from(WEIGHTS_FILE), reason: e.to_string() })
}

/// Parse a safetensors file of f32 tensors; any other dtype or a malformed file is refused.
pub fn decode_weights(bytes: &[u8]) -> Result<BTreeMap<String, NamedTensor>, String> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    let mut out = BTreeMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(format!("tensor `{name}` has dtype {:?}; checkpoints hold f32", view.dtype()));
        }
        let values: Vec<f32> = view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(format!("tensor `{name}` holds a non-finite value at element {i}"));
        }
        out.insert(name, NamedTensor { shape: view.shape().to_vec(), values });
    }
    Ok(out)
}

pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let tmp = path.with_extension("tmp");
    let io = |source| CheckpointError::Io { path: path.to_path_buf(), source };
    // On disk before the rename makes it visible (a crash then leaves the old file or the
    // whole new one, never a short one); a failed write (a full disk) leaves no partial
    // temporary behind.
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        std::io::Write::write_all(&mut f, bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    sync_dir(path.parent().unwrap_or(Path::new("."))).map_err(io)
}

/// Make a directory's entries (a rename into it) durable.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

#[cfg(test)]
mod fuzz {
    use glidepath_actor::env::{Env, Pendulum};
    use proptest::prelude::*;

    use super::*;
    use crate::td3::{Td3, Td3Config};

    /// A small but complete bundle: the decoder sees every part of the format.
    fn bundle() -> &'static [u8] {
        static BUNDLE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        BUNDLE.get_or_init(|| {
            let p = Pendulum::new();
            let td3 = Td3::new(Td3Config { actor_hidden: vec![4], critic_hidden: vec![4], ..Td3Config::pendulum() }, p.observation_space(), p.action_space(), 0).expect("td3");
            td3.policy().expect("policy").to_bundle().expect("bundle")
        })
    }

    proptest! {
        // PROPTEST_CASES sets a longer run (README: "Fuzzing").
        #![proptest_config(ProptestConfig { cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(2000), ..ProptestConfig::default() })]

        /// Bundles arrive from the network: arbitrary bytes are refused, never a panic.
        #[test]
        fn arbitrary_bytes_are_refused(bytes in proptest::collection::vec(any::<u8>(), 0..1024)) {
            prop_assert!(Policy::from_bundle(&bytes).is_err());
        }

        /// A bundle with bytes flipped or cut loads only if the flips missed everything
        /// the checks cover; it never panics.
        #[test]
        fn corrupted_bundles_never_panic(flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6), cut in any::<usize>()) {
            let mut bytes = bundle().to_vec();
            for (at, x) in flips {
                let i = at % bytes.len();
                bytes[i] ^= x | 1;
            }
            bytes.truncate(cut % (bytes.len() + 1));
            let _ = Policy::from_bundle(&bytes);
        }
    }
}
