//! A TD3/DDPG learner's training state on disk, so that a restarted or resumed learner
//! continues where it stopped: actor, critics and their target networks, both Adam
//! states, the step counters and the random stream. Not the replay contents (the replay
//! service owns those; see `--resume` in README.md).
//!
//! `DIR/networks.safetensors` (the four networks, by parameter path), `DIR/actor_adam.bpk`
//! and `DIR/critic_adam.bpk` (burn's optimizer records), `DIR/state.toml` (counters, RNG
//! position, and the parameter ids the optimizer records are keyed by). A save writes a
//! sibling temporary directory and renames it into place, so a crash mid-save leaves the
//! previous state whole (`training_state::replace_dir`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::optim::AdamConfig;
use serde::{Deserialize, Serialize};

use super::Td3;
use crate::checkpoint::{decode_weights, encode_tensors};
use crate::error::TrainError;
use crate::nn::params::{NamedTensor, export, import, import_with_ids, param_ids};
use crate::training_state::{RngPosition, failed, replace_dir, saved_dir};

const FORMAT: u32 = 1;
const NETWORKS: &str = "networks.safetensors";
const ACTOR_ADAM: &str = "actor_adam.bpk";
const CRITIC_ADAM: &str = "critic_adam.bpk";
const STATE: &str = "state.toml";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Counters {
    format: u32,
    timesteps: u64,
    gradient_steps: u64,
    /// ChaCha8 seed (hex), stream and word position: the exact point of the random stream.
    rng_seed: String,
    rng_stream: u64,
    rng_word_pos: String,
    actor_ids: BTreeMap<String, u64>,
    critic_ids: BTreeMap<String, u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    obs_normalizer: Option<crate::normalize::ObsNormalizer>,
}

fn prefixed(prefix: &str, tensors: BTreeMap<String, NamedTensor>, into: &mut BTreeMap<String, NamedTensor>) {
    into.extend(tensors.into_iter().map(|(k, v)| (format!("{prefix}/{k}"), v)));
}

fn part(all: &BTreeMap<String, NamedTensor>, prefix: &str) -> BTreeMap<String, NamedTensor> {
    let p = format!("{prefix}/");
    all.iter().filter_map(|(k, v)| k.strip_prefix(&p).map(|k| (k.to_owned(), v.clone()))).collect()
}

impl Td3 {
    /// Write the training state to `dir` (replacing a previous one atomically).
    pub fn save_training_state(&self, dir: &Path) -> Result<(), TrainError> {
        replace_dir(dir, &[NETWORKS, ACTOR_ADAM, CRITIC_ADAM, STATE], |tmp| {
            let mut tensors = BTreeMap::new();
            prefixed("actor", export(&self.actor), &mut tensors);
            prefixed("critic", export(&self.critic), &mut tensors);
            prefixed("actor_target", export(&self.actor_target), &mut tensors);
            prefixed("critic_target", export(&self.critic_target), &mut tensors);
            let bytes = encode_tensors(&tensors, None)?;
            std::fs::write(tmp.join(NETWORKS), bytes).map_err(|e| failed(&tmp.join(NETWORKS), e))?;
            self.actor_optim.save(tmp.join(ACTOR_ADAM)).map_err(|e| failed(&tmp.join(ACTOR_ADAM), e))?;
            self.critic_optim.save(tmp.join(CRITIC_ADAM)).map_err(|e| failed(&tmp.join(CRITIC_ADAM), e))?;
            // TD3's state file spells the position's fields out (format 1 predates RngPosition).
            let rng = RngPosition::of(&self.rng);
            let counters = Counters {
                format: FORMAT,
                timesteps: self.timesteps,
                gradient_steps: self.gradient_steps,
                rng_seed: rng.seed,
                rng_stream: rng.stream,
                rng_word_pos: rng.word_pos,
                actor_ids: param_ids(&self.actor),
                critic_ids: param_ids(&self.critic),
                obs_normalizer: self.obs_norm.clone(),
            };
            let text = toml::to_string(&counters).map_err(|e| failed(&tmp.join(STATE), e))?;
            std::fs::write(tmp.join(STATE), text).map_err(|e| failed(&tmp.join(STATE), e))
        })
    }

    /// Where a saved state is: `dir`, or the previous one if a save was interrupted
    /// between its two renames.
    pub fn saved_state(dir: &Path) -> Option<PathBuf> {
        saved_dir(dir, STATE)
    }

    /// Continue from the state in `dir`, written by [`Td3::save_training_state`] for a
    /// learner of the same configuration. Nothing changes if any part fails to load.
    pub fn load_training_state(&mut self, dir: &Path) -> Result<(), TrainError> {
        let state_path = dir.join(STATE);
        let text = std::fs::read_to_string(&state_path).map_err(|e| failed(&state_path, e))?;
        let c: Counters = toml::from_str(&text).map_err(|e| failed(&state_path, e))?;
        if c.format != FORMAT {
            return Err(failed(&state_path, format!("format {} (this build reads {FORMAT})", c.format)));
        }
        let bytes = std::fs::read(dir.join(NETWORKS)).map_err(|e| failed(&dir.join(NETWORKS), e))?;
        let tensors = decode_weights(&bytes).map_err(|e| failed(&dir.join(NETWORKS), e))?;
        let net = |e| failed(&dir.join(NETWORKS), e);
        let actor = import_with_ids(self.actor.clone(), &part(&tensors, "actor"), &c.actor_ids).map_err(net)?;
        let critic = import_with_ids(self.critic.clone(), &part(&tensors, "critic"), &c.critic_ids).map_err(net)?;
        let actor_target = import(self.actor_target.clone(), &part(&tensors, "actor_target")).map_err(net)?;
        let critic_target = import(self.critic_target.clone(), &part(&tensors, "critic_target")).map_err(net)?;
        let adam = || AdamConfig::new().with_epsilon(self.config.adam_eps).init();
        let actor_optim = adam().load(dir.join(ACTOR_ADAM)).map_err(|e| failed(&dir.join(ACTOR_ADAM), e))?;
        let critic_optim = adam().load(dir.join(CRITIC_ADAM)).map_err(|e| failed(&dir.join(CRITIC_ADAM), e))?;
        if self.obs_norm.is_some() != c.obs_normalizer.is_some() {
            return Err(failed(&state_path, "saved with a different normalize_obs setting"));
        }
        let rng = RngPosition { seed: c.rng_seed.clone(), stream: c.rng_stream, word_pos: c.rng_word_pos.clone() }.restore().map_err(|e| failed(&state_path, format!("rng: {e}")))?;
        (self.actor, self.critic, self.actor_target, self.critic_target) = (actor, critic, actor_target, critic_target);
        (self.actor_optim, self.critic_optim, self.rng) = (actor_optim, critic_optim, rng);
        (self.timesteps, self.gradient_steps) = (c.timesteps, c.gradient_steps);
        if self.obs_norm.is_some() {
            self.obs_norm = c.obs_normalizer;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{Env, Pendulum};
    use glidepath_replay::Batch;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::td3::Td3Config;

    fn batch(seed: u64) -> Batch {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 32;
        let mut f = |k: usize, lo: f32, hi: f32| (0..k).map(|_| rng.random_range(lo..hi)).collect::<Vec<f32>>();
        Batch {
            indices: (0..n).collect(),
            obs: f(n * 3, -1.0, 1.0),
            actions: f(n, -1.0, 1.0),
            rewards: f(n, -5.0, 0.0),
            next_obs: f(n * 3, -1.0, 1.0),
            terminated: vec![0.0; n],
            discounts: vec![0.98; n],
            weights: vec![1.0; n],
        }
    }

    #[test]
    fn a_restored_learner_takes_the_same_next_steps_as_the_original() {
        let p = Pendulum::new();
        let config = Td3Config { actor_hidden: vec![16, 16], critic_hidden: vec![16, 16], batch_size: 32, normalize_obs: true, ..Td3Config::pendulum() };
        let mut original = Td3::new(config.clone(), p.observation_space(), p.action_space(), 3).expect("td3");
        for s in 0..6 {
            original.train_on(&batch(s)).expect("step");
        }
        let dir = std::env::temp_dir().join(format!("glidepath-td3-state-{}", std::process::id()));
        original.save_training_state(&dir).expect("save");
        // A learner started from another seed continues exactly as the original.
        let mut restored = Td3::new(config, p.observation_space(), p.action_space(), 99).expect("td3");
        restored.load_training_state(&Td3::saved_state(&dir).expect("saved")).expect("load");
        assert_eq!(restored.gradient_steps, original.gradient_steps);
        for s in 10..14 {
            let (_, td_a) = original.train_on(&batch(s)).expect("original");
            let (_, td_b) = restored.train_on(&batch(s)).expect("restored");
            assert_eq!(td_a, td_b, "step {s}: TD errors differ (weights or Adam moments not restored)");
        }
        assert_eq!(original.policy_actions(&[0.1, 0.2, 0.3]), restored.policy_actions(&[0.1, 0.2, 0.3]));
        let r1: u64 = original.rng.random();
        let r2: u64 = restored.rng.random();
        assert_eq!(r1, r2, "random stream position restored");
        // A corrupted state is refused and changes nothing.
        std::fs::write(dir.join(NETWORKS), b"not safetensors").expect("corrupt");
        let before = restored.policy_actions(&[0.1, 0.2, 0.3]);
        assert!(restored.load_training_state(&dir).is_err());
        assert_eq!(restored.policy_actions(&[0.1, 0.2, 0.3]), before);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
