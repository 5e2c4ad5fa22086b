//! Recurrent PPO: PPO with an LSTM policy, as sb3-contrib's `RecurrentPPO` does it —
//! [`Ppo`] over a [`RecurrentActorCritic`], with sb3-contrib's configuration.
//!
//! - The LSTM state is carried across steps and cleared at episode starts.
//! - Updates replay the rollout as sequences: each environment's steps are cut at episode
//!   starts and every `bptt_len` steps (truncated back-propagation through time); every
//!   sequence starts from the LSTM state recorded when it was collected.
//! - Sequences are padded to the longest in their minibatch; padded steps are masked out
//!   of every loss term and statistic.
//!
//! The collector, the update and behaviour cloning are PPO's own ([`crate::ppo`],
//! [`crate::cloning`]), through [`PolicyNetwork`](crate::policy_network::PolicyNetwork).

use glidepath_actor::env::Space;
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, TrainError, check};
use crate::networks::{ActionHead, RecurrentActorCritic, RecurrentActorCriticConfig};
use crate::nn::Activation;
use crate::ppo::{Ppo, PpoConfig, PpoSetup, box_obs_dim};
use crate::schedule::Schedule;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecurrentPpoConfig {
    /// The PPO hyper-parameters; `pi`, `vf` and `activation` shape the MLPs after the LSTM.
    pub ppo: PpoConfig,
    pub lstm_hidden_size: usize,
    /// Longest sequence gradients flow through; 0 keeps whole in-rollout episode segments.
    pub bptt_len: usize,
}

impl Default for RecurrentPpoConfig {
    /// sb3-contrib's `RecurrentPPO` defaults (PPO's, with a 256-unit LSTM).
    fn default() -> Self {
        Self { ppo: PpoConfig { n_steps: 128, ..PpoConfig::default() }, lstm_hidden_size: 256, bptt_len: 0 }
    }
}

impl RecurrentPpoConfig {
    /// Paper 000, Table 3 (R-PPO column), with its "MlpLstm" network: two 128-unit layers
    /// and a 256-unit LSTM.
    pub fn paper_000() -> Self {
        Self {
            ppo: PpoConfig {
                learning_rate: 3e-4,
                n_steps: 2048,
                batch_size: 64,
                n_epochs: 10,
                gamma: 0.99,
                gae_lambda: 0.95,
                target_kl: Some(0.03),
                ent_coef: 0.01,
                max_grad_norm: 0.5,
                pi: vec![128, 128],
                vf: vec![128, 128],
                ..PpoConfig::default()
            },
            lstm_hidden_size: 256,
            bptt_len: 0,
        }
    }

    /// rl-baselines3-zoo's `CartPoleNoVel-v1` `ppo_lstm` hyper-parameters
    /// (hyperparams/ppo_lstm.yml): 500 at 100 k steps in the zoo's published agent.
    /// The zoo's `normalize: true` wraps the env in `VecNormalize`, which scales rewards
    /// as well as observations (with the algorithm's γ).
    pub fn cartpole_no_velocity() -> Self {
        Self {
            ppo: PpoConfig {
                n_envs: 8,
                n_steps: 32,
                batch_size: 256,
                gae_lambda: 0.8,
                gamma: 0.98,
                n_epochs: 20,
                ent_coef: 0.0,
                learning_rate: 1e-3,
                lr_schedule: Schedule::Linear,
                clip_range: 0.2,
                clip_range_schedule: Schedule::Linear,
                normalize_obs: true,
                normalize_reward: true,
                ortho_init: false,
                activation: Activation::Relu,
                pi: vec![64],
                vf: vec![64],
                ..PpoConfig::default()
            },
            lstm_hidden_size: 64,
            bptt_len: 0,
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.ppo.validate().map_err(|e| ConfigError::new(format!("ppo.{}", e.key), e.reason))?;
        check::at_least_one("lstm_hidden_size", self.lstm_hidden_size)
    }
}

/// PPO with an LSTM actor-critic.
pub type RecurrentPpo = Ppo<RecurrentActorCritic>;

impl PpoSetup for RecurrentPpoConfig {
    type Network = RecurrentActorCritic;
    fn into_parts(self, obs_space: &Space, act_space: &Space) -> Result<(PpoConfig, usize, RecurrentActorCriticConfig), TrainError> {
        self.validate()?;
        if self.ppo.trust_region.is_some() {
            return Err(ConfigError::new("ppo.trust_region", "TRPO takes feed-forward policies only (sb3-contrib has no recurrent TRPO)").into());
        }
        if self.ppo.image.is_some() {
            return Err(ConfigError::new("ppo.image", "recurrent PPO reads vectors only; a picture needs `ppo`'s multi-input policy").into());
        }
        let head = ActionHead::for_space(act_space, "recurrent PPO")?.masking(self.ppo.mask_actions).map_err(|e| ConfigError::new(format!("ppo.{}", e.key), e.reason))?;
        let p = self.ppo;
        let net = RecurrentActorCriticConfig {
            obs_dim: box_obs_dim(obs_space, "recurrent PPO")?,
            head,
            lstm_hidden: self.lstm_hidden_size,
            pi: p.pi.clone(),
            vf: p.vf.clone(),
            activation: p.activation,
            ortho_init: p.ortho_init,
            log_std_init: p.log_std_init,
        };
        Ok((p, self.bptt_len, net))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Module;
    use crate::cloning::{ExpertEpisodes, Piece, cloning_loss};
    use crate::error::TrainError;
    use crate::nn::{matrix, scalar, values, vector};
    use crate::policy_network::{PolicyNetwork, Sequence};
    use crate::rollout::PolicyRollout;
    use glidepath_actor::env::{Env, VecEnv};

    #[test]
    fn replayed_states_are_the_collected_ones() {
        use glidepath_actor::env::CartPole;
        // A short rollout with episode ends inside it, taken after a first one so that it
        // starts from a non-zero LSTM state, as an actor's later rollouts do.
        let config = RecurrentPpoConfig { ppo: PpoConfig { n_envs: 3, n_steps: 40, batch_size: 60, ..RecurrentPpoConfig::cartpole_no_velocity().ppo }, ..RecurrentPpoConfig::cartpole_no_velocity() };
        let mut algo = RecurrentPpo::new(config, CartPole::velocity_masked().observation_space(), CartPole::velocity_masked().action_space(), 3).unwrap();
        let mut env = VecEnv::new((0..3).map(|_| CartPole::velocity_masked()).collect()).unwrap();
        algo.collect(&mut env, 5).unwrap();
        let data = algo.collect(&mut env, 5).unwrap();
        assert!(data.rollout.episode_starts[3..].contains(&1.0), "an episode starts inside the rollout");
        let initial = data.initial_states();
        assert!(initial.iter().any(|v| *v != 0.0));
        let replayed = PolicyRollout::replay(data.rollout.clone(), &initial, &algo.model.valid(), algo.net.lstm_hidden).unwrap();
        for k in 0..4 {
            let err = replayed.states[k].iter().zip(&data.states[k]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(replayed.states[k].len() == data.states[k].len() && err < 1e-5, "state {k}: max difference {err}");
        }
        let refused = PolicyRollout::replay(data.rollout.clone(), &initial[1..], &algo.model.valid(), algo.net.lstm_hidden);
        assert!(matches!(refused, Err(TrainError::Rollout { what: "initial network state", .. })), "a wrong state count is refused");
    }

    #[test]
    fn behaviour_cloning_remembers_a_cue_seen_only_at_an_episodes_start() {
        // The experts' action is the sign of a cue shown at the first step only: after it
        // a clone without memory can only guess (half the steps wrong). Whole episodes,
        // and episodes cut every 3 steps: there the last piece's steps know the cue only
        // through the state carried into the piece (ln 2 on 5 of 8 steps without it).
        for bptt_len in [0, 3] {
            remembers_a_cue(bptt_len, false);
        }
        // Pieces trained from a cleared state as well: those past the cue cannot know it
        // (ln 2 on 5 of 13 steps: a loss ≈ 0.27), yet from the episode's start it is still
        // remembered.
        remembers_a_cue(3, true);
    }

    fn remembers_a_cue(bptt_len: usize, from_cleared_states: bool) {
        let (obs_space, act_space) = (Space::Box { low: vec![-1.0; 2], high: vec![1.0; 2] }, Space::Discrete { n: 2 });
        let config = RecurrentPpoConfig {
            ppo: PpoConfig { batch_size: 96, learning_rate: 3e-3, normalize_obs: false, pi: vec![16], vf: vec![16], ..PpoConfig::default() },
            lstm_hidden_size: 16,
            bptt_len,
        };
        let mut bc = RecurrentPpo::new(config, &obs_space, &act_space, 7).unwrap();
        let len = 8;
        let (mut obs, mut actions, mut dones) = (vec![], vec![], vec![]);
        for e in 0..32 {
            let cue = if e % 2 == 0 { 1.0 } else { -1.0 };
            for t in 0..len {
                obs.extend([if t == 0 { cue } else { 0.0 }, t as f32 / len as f32]);
                actions.push(if cue > 0.0 { 1.0 } else { 0.0 });
                dones.push(t + 1 == len);
            }
        }
        let loss = bc.pretrain_behaviour_cloning(&obs, &actions, &dones, 30, from_cleared_states).unwrap();
        if from_cleared_states {
            assert!(loss > 0.2, "bptt_len {bptt_len}: pieces from a cleared state are trained too: loss {loss}");
        } else {
            assert!(loss < 0.1, "bptt_len {bptt_len}: the cue is remembered: loss {loss} (ln 2 = 0.69 without memory)");
        }
        // The policy acting step by step from a cleared state takes the cue's action at the
        // last step, where only memory can tell.
        let model = bc.model.valid();
        let dev = model.device();
        let two = |e: usize| obs[e * len * 2..(e + 1) * len * 2].to_vec();
        let x: Vec<f32> = (0..len).flat_map(|t| [two(0), two(1)].into_iter().flat_map(move |o| o[t * 2..t * 2 + 2].to_vec())).collect();
        let starts: Vec<f32> = (0..len).flat_map(|t| [if t == 0 { 1.0 } else { 0.0 }; 2]).collect();
        let (out, _) = model.sequence(matrix(&x, len * 2, 2, &dev), len, model.initial_state(2), vector(&starts, &dev));
        let logits = values(out);
        let last = &logits[(len - 1) * 2 * 2..];
        assert!(last[1] > last[0] && last[2] > last[3], "bptt_len {bptt_len}: cue +1 takes action 1, cue −1 action 0: {last:?}");
        // Bad input is named, not a panic.
        assert!(bc.pretrain_behaviour_cloning(&obs[1..], &actions, &dones, 1, false).is_err());
    }

    #[test]
    fn a_masked_lstm_policy_updates_under_the_masks_it_acted_with() {
        use crate::rollout::masked_env::AlternatingMask;
        let probe = AlternatingMask::new();
        let (obs, act) = (probe.observation_space().clone(), probe.action_space().clone());
        let ppo = PpoConfig { n_envs: 2, n_steps: 32, batch_size: 16, n_epochs: 1, learning_rate: 1e-9, mask_actions: true, ..PpoConfig::default() };
        let mut algo = RecurrentPpo::new(RecurrentPpoConfig { ppo, lstm_hidden_size: 8, bptt_len: 5 }, &obs, &act, 3).unwrap();
        let mut env = VecEnv::new(vec![AlternatingMask::new(), AlternatingMask::new()]).unwrap();
        let data = algo.collect(&mut env, 1).expect("only allowed actions are taken");
        assert_eq!(data.rollout.action_masks.len(), data.rollout.len() * 4);
        // Sequences of 5 in episodes of 8 pad the minibatches: padded steps must not shift
        // the masks of the live ones.
        let stats = algo.update(&data).unwrap();
        assert!(stats.approx_kl.abs() < 1e-4 && stats.clip_fraction == 0.0, "kl {} clip {}", stats.approx_kl, stats.clip_fraction);
        assert!((stats.entropy - std::f32::consts::LN_2).abs() < 0.05, "entropy {}", stats.entropy);
        assert!(algo.policy().unwrap().masks_actions());
    }

    #[test]
    fn a_kept_cloning_loss_holds_the_experts_action_that_ppo_alone_unlearns() {
        use glidepath_actor::env::CartPole;
        // The experts always push left: their episodes fall within a dozen steps, so PPO on
        // CartPole's reward moves the clone away from them. With the cloning loss kept
        // beside PPO's, the policy still pushes left on the experts' states.
        let (obs, act) = (CartPole::velocity_masked().observation_space().clone(), CartPole::velocity_masked().action_space().clone());
        let (demos, _) = crate::demonstrations::record(&mut CartPole::velocity_masked(), 20, 11, |_, _| vec![0.0]).unwrap();
        let config = RecurrentPpoConfig { lstm_hidden_size: 16, bptt_len: 8, ..RecurrentPpoConfig::cartpole_no_velocity() };
        let expert_nll = |algo: &RecurrentPpo| {
            let experts = ExpertEpisodes::new(&demos.obs, &demos.actions, &demos.dones, 2, 1).unwrap();
            let mut o = demos.obs.clone();
            if let Some(norm) = &algo.obs_norm {
                norm.normalize(&mut o);
            }
            let pieces: Vec<Piece> = experts.pieces(1).into_iter().map(|p| Piece { cleared: true, ..p }).collect();
            scalar(cloning_loss(&algo.model, &algo.net, &o, &experts, &pieces, None).0)
        };
        let train = |coef: Option<f32>| {
            let mut algo = RecurrentPpo::new(config.clone(), &obs, &act, 4).unwrap();
            algo.total_timesteps = 100_000;
            algo.pretrain_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, 80, true).unwrap();
            assert!(expert_nll(&algo) < 0.2, "the clone pushes left: −log π = {}", expert_nll(&algo));
            if let Some(coef) = coef {
                algo.keep_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, coef).unwrap();
            }
            let mut env = VecEnv::new((0..8).map(|_| CartPole::velocity_masked()).collect()).unwrap();
            let mut bc_loss = 0.0;
            for _ in 0..15 {
                let data = algo.collect(&mut env, 2).unwrap();
                bc_loss = algo.update(&data).unwrap().behaviour_cloning_loss;
            }
            (expert_nll(&algo), bc_loss)
        };
        let (alone, none) = train(None);
        let (kept, weighted) = train(Some(1.0));
        assert!(alone > 0.3, "PPO alone moves off the experts' action: −log π = {alone}");
        assert!(kept < 0.15, "the kept loss holds it: −log π = {kept} (PPO alone: {alone})");
        assert!(none == 0.0 && weighted > 0.0, "the weighted cloning loss is reported: {none}, {weighted}");
        let mut algo = RecurrentPpo::new(config, &obs, &act, 4).unwrap();
        for bad in [0.0, -1.0, f32::NAN] {
            let e = algo.keep_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, bad).unwrap_err().to_string();
            assert!(e.contains("keep_coef"), "{e}");
        }
        assert!(algo.keep_behaviour_cloning(&demos.obs[1..], &demos.actions, &demos.dones, 1.0).is_err());
    }

    #[test]
    fn a_restored_policy_acts_as_the_stored_one() {
        use glidepath_actor::env::CartPole;
        let (obs, act) = (CartPole::velocity_masked().observation_space().clone(), CartPole::velocity_masked().action_space().clone());
        let mut trained = RecurrentPpo::new(RecurrentPpoConfig::cartpole_no_velocity(), &obs, &act, 1).unwrap();
        let mut env = VecEnv::new((0..8).map(|_| CartPole::velocity_masked()).collect()).unwrap();
        let data = trained.collect(&mut env, 0).unwrap();
        trained.update(&data).unwrap();
        let stored = trained.policy().unwrap();
        let mut fresh = RecurrentPpo::new(RecurrentPpoConfig::cartpole_no_velocity(), &obs, &act, 2).unwrap();
        fresh.restore_policy(&stored).unwrap();
        assert_eq!(fresh.timesteps, trained.timesteps);
        assert_eq!(fresh.policy().unwrap().tensors(), stored.tensors());
        let other = RecurrentPpoConfig { lstm_hidden_size: 8, ..RecurrentPpoConfig::cartpole_no_velocity() };
        assert!(RecurrentPpo::new(other, &obs, &act, 2).unwrap().restore_policy(&stored).is_err(), "another network is refused");
    }

    #[test]
    fn a_restored_learner_with_its_optimizer_state_takes_the_original_next_update() {
        use glidepath_actor::env::CartPole;
        let (obs, act) = (CartPole::velocity_masked().observation_space().clone(), CartPole::velocity_masked().action_space().clone());
        let config = RecurrentPpoConfig { lstm_hidden_size: 8, ppo: PpoConfig { n_envs: 2, n_steps: 16, batch_size: 16, n_epochs: 2, ..RecurrentPpoConfig::cartpole_no_velocity().ppo }, ..RecurrentPpoConfig::cartpole_no_velocity() };
        let mut original = RecurrentPpo::new(config.clone(), &obs, &act, 1).unwrap();
        // The preset's learning rate decays to 0 over the budget, as the service sets it.
        original.total_timesteps = 10_000;
        let mut env = VecEnv::new((0..2).map(|_| CartPole::velocity_masked()).collect()).unwrap();
        for _ in 0..2 {
            let data = original.collect(&mut env, 3).unwrap();
            original.update(&data).unwrap();
        }
        // Collected before the save: acting draws from the random stream too.
        let next = original.collect(&mut env, 3).unwrap();
        let dir = std::env::temp_dir().join(format!("glidepath-rppo-optim-{}", std::process::id()));
        let published = original.policy().unwrap();
        original.save_optimizer_state(&dir, 7).unwrap();
        let mut restored = RecurrentPpo::new(config.clone(), &obs, &act, 2).unwrap();
        restored.restore_policy(&published).unwrap();
        assert_eq!(restored.load_optimizer_state(&dir, 8).unwrap(), Err(7), "another version's moments are not taken");
        let mut afresh = RecurrentPpo::new(config, &obs, &act, 2).unwrap();
        afresh.restore_policy(&published).unwrap();
        restored.load_optimizer_state(&dir, 7).unwrap().expect("version 7's state");
        assert_eq!(restored.updates, original.updates);
        for learner in [&mut original, &mut restored, &mut afresh] {
            learner.total_timesteps = 10_000;
            learner.update(&next).unwrap();
        }
        let hash = |p: &RecurrentPpo| p.policy().unwrap().meta.weights_sha256;
        assert_eq!(hash(&restored), hash(&original), "the restored learner's update differs");
        assert_ne!(hash(&afresh), hash(&original), "Adam afresh took the same step: the test shows nothing");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn sequences_cut_at_episode_starts_and_bptt_length() {
        // Two environments, five steps; env 0 starts an episode at t = 2, env 1 never.
        let starts = [1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let s = RecurrentActorCritic::sequences(&starts, 2, 0);
        assert_eq!(s, vec![Sequence { env: 0, start: 0, len: 2 }, Sequence { env: 0, start: 2, len: 3 }, Sequence { env: 1, start: 0, len: 5 }]);
        let s = RecurrentActorCritic::sequences(&starts, 2, 2);
        assert_eq!(s.iter().filter(|q| q.env == 1).map(|q| q.len).collect::<Vec<_>>(), vec![2, 2, 1]);
        assert_eq!(s.iter().map(|q| q.len).sum::<usize>(), 10, "every step is in exactly one sequence");
    }
}
