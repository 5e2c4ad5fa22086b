//! Adversarial imitation: GAIL (Ho & Ermon 2016) and AIRL (Fu, Luo & Levine 2018), with
//! a PPO generator, as papers 000 and 001 use them.
//!
//! One round:
//! 1. the generator collects a rollout (its environment's reward is discarded);
//! 2. the discriminator takes `disc_updates_per_round` Adam steps on equal-sized batches of
//!    expert and generated transitions, with binary cross-entropy (expert = 1);
//! 3. the rollout's rewards are replaced by the learned reward, and PPO updates on it.
//!
//! Discriminators, with d the logit that a transition is the expert's:
//! - GAIL: d = D_ω(s, a). Paper 001 writes D for the probability of the *policy's* data,
//!   maximises E_π[log D] + E_exp[log(1 − D)] and rewards −log D; with our D = 1 − D_001,
//!   that reward is −log(1 − σ(d)) = softplus(d).
//! - AIRL: f(s, a, s') = g(s, a) + γ·(1 − terminal)·h(s') − h(s), D = e^f / (e^f + π(a|s)),
//!   so d = f − log π(a|s), and the generator's reward is log D − log(1 − D) = f − log π
//!   (or −log(1 − D) where episodes end early: [`AirlReward`]).
//!   With a state-only g, g recovers the reward up to a constant (Fu et al. §5).
//!
//! Inputs are normalised by running statistics of expert and generated observations
//! (paper 000 §6). The environment's reward is never read: the rollout's rewards are
//! overwritten before the update, and the tests train on an environment whose reward is 0.

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::softplus;
use glidepath_actor::env::{Space, Tunable, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::demonstrations::Demonstrations;
use crate::error::{ConfigError, TrainError, check};
use crate::networks::{ActionHead, ActorCritic};
use crate::learned_reward::{LearnedReward, Transitions};
use crate::nn::{Activation, scalar, train_device, values};
use crate::ppo::{Ppo, PpoConfig, PpoStats};
use crate::rollout::Rollout;
use crate::schedule::Schedule;
use crate::trainer::{OnPolicy, OnPolicyNetwork, learn_serially};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type", deny_unknown_fields)]
pub enum Adversary {
    Gail,
    /// `state_only`: g(s) instead of g(s, a), the disentangled reward of Fu et al.
    Airl { state_only: bool },
}

/// How AIRL's discriminator becomes the generator's reward.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AirlReward {
    /// log D − log(1 − D) = f − log π (Fu et al.): zero-mean at equilibrium, which leaves
    /// no incentive to stay alive where episodes can end early.
    LogitRatio,
    /// −log(1 − D) = softplus(f − log π): always positive, so surviving is rewarded — the
    /// choice for tasks with early termination such as CartPole.
    SurvivalBonus,
    /// f(s, a, s') alone, without the policy's −log π: with actions clipped to a box,
    /// −log π rewards widening the Gaussian without changing what the environment receives.
    Shaped,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdversarialConfig {
    pub adversary: Adversary,
    pub airl_reward: AirlReward,
    /// Hidden widths of g (and of h for AIRL).
    pub hidden: Vec<usize>,
    pub activation: Activation,
    pub disc_lr: f64,
    /// Expert transitions per discriminator step (and as many generated ones).
    pub disc_batch_size: usize,
    pub disc_updates_per_round: usize,
    pub normalize_inputs: bool,
    pub generator: PpoConfig,
    /// Epochs of behaviour cloning on the demonstrations before the first round (0: none,
    /// the papers'). Glidepath's option for demonstrations dominated by one action: on
    /// LFPG (91.5 % descend-straight) every AIRL generator from scratch took that action in
    /// every state, never the experts' level flight.
    pub generator_bc_epochs: usize,
}

impl Default for AdversarialConfig {
    fn default() -> Self {
        Self::paper_000_airl()
    }
}

impl AdversarialConfig {
    /// Paper 000 §6 and Table 3 (AIRL column): 256-128-64 Leaky-ReLU discriminator over
    /// normalised inputs, 2 discriminator updates per round, PPO generator with lr 3e-4,
    /// n_steps 2048, batch 64, 5 epochs, γ 0.995, λ 0.97, target KL 0.02, entropy 0.01,
    /// gradient norm 0.5.
    pub fn paper_000_airl() -> Self {
        Self {
            adversary: Adversary::Airl { state_only: false },
            airl_reward: AirlReward::LogitRatio,
            hidden: vec![256, 128, 64],
            activation: Activation::LeakyRelu,
            disc_lr: 3e-4,
            disc_batch_size: 64,
            disc_updates_per_round: 2,
            normalize_inputs: true,
            generator_bc_epochs: 0,
            generator: PpoConfig {
                learning_rate: 3e-4,
                n_steps: 2048,
                batch_size: 64,
                n_epochs: 5,
                gamma: 0.995,
                gae_lambda: 0.97,
                target_kl: Some(0.02),
                ent_coef: 0.01,
                max_grad_norm: 0.5,
                ..PpoConfig::default()
            },
        }
    }

    /// Paper 001 Table 2: [100, 100] discriminator, 30 discriminator iterations with
    /// minibatch 2048 and lr 3e-4; 2048 steps per iteration, γ 0.99, GAE 0.98, [64, 64]
    /// tanh policy. (The paper's generator is TRPO; ours is PPO with its clip defaults.)
    pub fn paper_001(adversary: Adversary) -> Self {
        Self {
            adversary,
            airl_reward: AirlReward::LogitRatio,
            hidden: vec![100, 100],
            activation: Activation::Tanh,
            disc_lr: 3e-4,
            disc_batch_size: 2048,
            disc_updates_per_round: 30,
            normalize_inputs: true,
            generator_bc_epochs: 0,
            generator: PpoConfig { n_steps: 2048, batch_size: 64, n_epochs: 10, gamma: 0.99, gae_lambda: 0.98, max_grad_norm: 0.5, ..PpoConfig::default() },
        }
    }

    /// CartPole-v1: rl-zoo's PPO settings for the generator, a small discriminator taking
    /// one step per 256-transition round; AIRL's reward with a survival bonus, since
    /// CartPole's episodes end early.
    pub fn cartpole(adversary: Adversary) -> Self {
        Self {
            adversary,
            airl_reward: AirlReward::SurvivalBonus,
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            disc_lr: 3e-4,
            disc_batch_size: 256,
            disc_updates_per_round: 1,
            normalize_inputs: true,
            generator_bc_epochs: 0,
            generator: PpoConfig::cartpole(),
        }
    }

    /// Pendulum-v1: rl-zoo's PPO Pendulum settings (without gSDE) for the generator.
    /// AIRL's generator takes f alone: with f − log π it widened its (clipped) Gaussian
    /// and learned to spin the pendulum (return ≈ −1600 on all 3 seeds, measured).
    pub fn pendulum(adversary: Adversary) -> Self {
        Self {
            adversary,
            airl_reward: AirlReward::Shaped,
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            disc_lr: 3e-4,
            disc_batch_size: 512,
            disc_updates_per_round: 4,
            normalize_inputs: true,
            generator_bc_epochs: 0,
            generator: PpoConfig {
                n_envs: 4,
                n_steps: 1024,
                gae_lambda: 0.95,
                gamma: 0.9,
                n_epochs: 10,
                ent_coef: 0.0,
                learning_rate: 1e-3,
                clip_range: 0.2,
                batch_size: 64,
                lr_schedule: Schedule::Constant,
                ..PpoConfig::default()
            },
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.generator.validate().map_err(|e| ConfigError::new(format!("generator.{}", e.key), e.reason))?;
        check::widths("hidden", &self.hidden)?;
        check::positive("disc_lr", self.disc_lr)?;
        check::at_least_one("disc_batch_size", self.disc_batch_size)?;
        check::at_least_one("disc_updates_per_round", self.disc_updates_per_round)?;
        Ok(())
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AdversarialStats {
    pub round: u64,
    pub disc_loss: f32,
    /// Fraction of expert transitions the discriminator calls expert.
    pub expert_accuracy: f32,
    /// Fraction of generated transitions it calls generated.
    pub generator_accuracy: f32,
    pub mean_learned_reward: f32,
    pub generator: PpoStats,
}

/// The discriminator of GAIL / AIRL and the expert data it trains on: the part of
/// adversarial imitation that sits beside a PPO generator, in [`AdversarialTrainer`]'s
/// in-process loop and in the service's PPO learner alike.
pub struct Discriminator {
    /// The reward network being trained, with its input statistics.
    pub model: LearnedReward,
    optimizer: ModuleOptimizer,
    expert: Demonstrations,
    rng: ChaCha8Rng,
}

/// What one discriminator round did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct DiscriminatorStats {
    pub disc_loss: f32,
    /// Fraction of expert transitions the discriminator calls expert.
    pub expert_accuracy: f32,
    /// Fraction of generated transitions it calls generated.
    pub generator_accuracy: f32,
    pub mean_learned_reward: f32,
}

impl Discriminator {
    pub fn new(config: AdversarialConfig, obs_space: &Space, act_space: &Space, expert: Demonstrations, seed: u64) -> Result<Self, TrainError> {
        config.validate()?;
        let head = ActionHead::for_space(act_space, "adversarial imitation")?;
        let obs_dim = obs_space.flat_dim();
        if expert.obs_dim != obs_dim || expert.act_dim != head.action_dim() {
            return Err(ConfigError::new(
                "demonstrations",
                format!("have observation/action sizes {}/{}, the environment {}/{}", expert.obs_dim, expert.act_dim, obs_dim, head.action_dim()),
            )
            .into());
        }
        if config.generator.mask_actions && matches!(config.adversary, Adversary::Airl { .. }) && expert.mask_dim != head.outputs() {
            // AIRL's discriminator divides by π(a|s) of the expert steps too: under masks,
            // the masks the environment had at the experts' states.
            return Err(ConfigError::new(
                "generator.mask_actions",
                format!("AIRL with masked actions needs the action mask at every expert state; the demonstrations carry masks of {} actions, the policy has {}", expert.mask_dim, head.outputs()),
            )
            .into());
        }
        if expert.len() < config.disc_batch_size {
            return Err(ConfigError::new("disc_batch_size", format!("{} is larger than the {} expert transitions", config.disc_batch_size, expert.len())).into());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_d15c);
        let model = LearnedReward::new(config, obs_dim, head, &train_device(), &mut rng);
        Ok(Self { optimizer: AdamConfig::new().init(), model, expert, rng })
    }

    /// Continue from a saved reward (a restarted learner): its network, input statistics
    /// and round count. Adam's moments and the random stream follow from
    /// [`Self::load_optimizer_state`], else start afresh. Its settings must be this job's.
    pub fn restore(&mut self, saved: LearnedReward) -> Result<(), TrainError> {
        if saved.config != self.model.config || saved.head != self.model.head || saved.obs_dim() != self.model.obs_dim() {
            return Err(ConfigError::new("discriminator", "the saved learned reward was trained with other settings or spaces than this job's").into());
        }
        let tensors = crate::nn::params::export(&saved.net);
        self.model.net = crate::nn::params::import(self.model.net.clone(), &tensors).map_err(|e| ConfigError::new("discriminator", e.to_string()))?;
        self.model.input_norm = saved.input_norm;
        self.model.rounds = saved.rounds;
        Ok(())
    }

    /// Save Adam's moments and the random stream for the network as it is now, tagged with
    /// the round count: call it after saving the reward file they go with.
    pub fn save_optimizer_state(&self, dir: &std::path::Path) -> Result<(), TrainError> {
        crate::training_state::save_adam_state(dir, &self.model.net, &self.optimizer, &self.rng, self.model.rounds, self.model.rounds)
    }

    /// After [`Self::restore`]: take up the Adam state saved for the restored round count.
    /// `Ok(Err(r))`, changing nothing, when the state in `dir` is round `r`'s (a learner
    /// that died between saving the reward file and its moments).
    pub fn load_optimizer_state(&mut self, dir: &std::path::Path) -> Result<Result<(), u64>, TrainError> {
        Ok(crate::training_state::load_adam_state(dir, self.model.net.clone(), &AdamConfig::new(), self.model.rounds)?.map(|s| {
            (self.model.net, self.optimizer, self.rng) = (s.model, s.optimizer, s.rng);
        }))
    }

    pub fn rounds(&self) -> u64 {
        self.model.rounds
    }

    /// AIRL's g (see [`LearnedReward::recovered_reward`]).
    pub fn recovered_reward(&self, obs: &[f32], actions: &[f32]) -> Vec<f32> {
        self.model.recovered_reward(obs, actions)
    }

    /// One round on a generator rollout: train on it and the expert data, then write the
    /// learned reward over the rollout's rewards (the environment's are gone after this).
    pub fn round(&mut self, generator: &Ppo, rollout: &mut Rollout) -> Result<DiscriminatorStats, TrainError> {
        let (disc_loss, expert_accuracy, generator_accuracy) = self.train(generator, rollout)?;
        rollout.rewards = self.model.rewards(rollout, true);
        rollout.episode_returns.clear();
        self.model.rounds += 1;
        let mean_learned_reward = rollout.rewards.iter().sum::<f32>() / rollout.len().max(1) as f32;
        Ok(DiscriminatorStats { disc_loss, expert_accuracy, generator_accuracy, mean_learned_reward })
    }

    /// Discriminator steps on expert data and the rollout; returns loss and accuracies.
    fn train(&mut self, generator: &Ppo, r: &Rollout) -> Result<(f32, f32, f32), TrainError> {
        let (d, a) = (self.model.obs_dim(), self.model.head.action_dim());
        if self.model.config.normalize_inputs {
            self.model.input_norm.stats.update(&r.env_obs);
            self.model.input_norm.stats.update(&self.expert.obs);
        }
        let device = train_device();
        let b = self.model.config.disc_batch_size;
        let (mut loss_sum, mut acc_e, mut acc_g) = (0.0, 0.0, 0.0);
        for _ in 0..self.model.config.disc_updates_per_round {
            let pick = |n: usize, rng: &mut ChaCha8Rng| -> Vec<usize> { (0..b).map(|_| rng.random_range(0..n)).collect() };
            let ei = pick(self.expert.len(), &mut self.rng);
            let gi = pick(r.len(), &mut self.rng);
            let rows = |src: &[f32], w: usize, idx: &[usize]| -> Vec<f32> { idx.iter().flat_map(|i| src[i * w..(i + 1) * w].iter().copied()).collect() };
            let e_obs = rows(&self.expert.obs, d, &ei);
            let e_act = rows(&self.expert.actions, a, &ei);
            let e_masks: Vec<bool> = if generator.config.mask_actions { ei.iter().flat_map(|i| self.expert.mask(*i).unwrap_or_default().iter().copied()).collect() } else { Vec::new() };
            let e_next = rows(&self.expert.next_obs, d, &ei);
            let g_obs = rows(&r.env_obs, d, &gi);
            let g_act = rows(&r.actions, a, &gi);
            let g_next = rows(&r.next_obs, d, &gi);
            let airl = matches!(self.model.config.adversary, Adversary::Airl { .. });
            let expert = Transitions {
                obs: &e_obs,
                actions: &e_act,
                next_obs: &e_next,
                terminated: ei.iter().map(|i| if self.expert.terminated[*i] { 1.0 } else { 0.0 }).collect(),
                log_pi: if airl { generator.log_probs(&e_obs, &e_act, (!e_masks.is_empty()).then_some(e_masks.as_slice())) } else { vec![] },
            };
            let generated = Transitions {
                obs: &g_obs,
                actions: &g_act,
                next_obs: &g_next,
                terminated: gi.iter().map(|i| if r.terminated[*i] { 1.0 } else { 0.0 }).collect(),
                log_pi: gi.iter().map(|i| r.log_probs[*i]).collect(),
            };
            let (le, _) = self.model.logits(&self.model.net, &expert, &device);
            let (lg, _) = self.model.logits(&self.model.net, &generated, &device);
            // BCE with logits, expert = 1: −log σ(d_E) − log(1 − σ(d_G)) = softplus(−d_E) + softplus(d_G).
            let loss = softplus(le.clone().neg(), 1.0).mean() + softplus(lg.clone(), 1.0).mean();
            let v = scalar(loss.clone().detach());
            if !v.is_finite() {
                return Err(TrainError::NonFinite { what: "discriminator loss", value: v, update: self.model.rounds + 1 });
            }
            let grads = GradientsParams::from_grads(loss.backward(), &self.model.net);
            self.model.net = self.optimizer.step(self.model.config.disc_lr, self.model.net.clone(), grads);
            loss_sum += v;
            acc_e += values(le.detach()).iter().filter(|x| **x > 0.0).count() as f32 / b as f32;
            acc_g += values(lg.detach()).iter().filter(|x| **x < 0.0).count() as f32 / b as f32;
        }
        let k = self.model.config.disc_updates_per_round as f32;
        Ok((loss_sum / k, acc_e / k, acc_g / k))
    }

}

/// GAIL / AIRL in one process: a PPO generator on a vectorised environment and the
/// [`Discriminator`] beside it.
pub struct AdversarialTrainer {
    pub generator: Ppo,
    pub discriminator: Discriminator,
}

impl AdversarialTrainer {
    pub fn new(config: AdversarialConfig, obs_space: &Space, act_space: &Space, expert: Demonstrations, seed: u64) -> Result<Self, TrainError> {
        let generator = Ppo::new(config.generator.clone(), obs_space, act_space, seed)?;
        Ok(Self { discriminator: Discriminator::new(config, obs_space, act_space, expert, seed)?, generator })
    }

    /// Train in this process until `total_timesteps` environment steps: the generator's
    /// actor, the replay service and the PPO trainer with this discriminator in lockstep
    /// ([`learn_serially`]), the loop an imitation job runs across processes. Each round
    /// collects a rollout, trains the discriminator on it and relabels its rewards
    /// ([`Discriminator::round`]), then updates the generator; `on_round` sees the
    /// generator after it.
    pub fn learn<E: Tunable>(self, env: VecEnv<E>, total_timesteps: u64, seed: u64, mut on_round: impl FnMut(&Ppo, &AdversarialStats)) -> Result<Self, TrainError> {
        const KEPT: &str = "the trainer keeps the generator and the discriminator it was given";
        let trainer = learn_serially(OnPolicy::Ppo(self.generator), Some(self.discriminator), env, total_timesteps, seed, |t, generator, round| {
            let d = round.copied().unwrap_or_default();
            let stats = AdversarialStats {
                round: t.discriminator.as_ref().map_or(0, Discriminator::rounds),
                disc_loss: d.disc_loss,
                expert_accuracy: d.expert_accuracy,
                generator_accuracy: d.generator_accuracy,
                mean_learned_reward: d.mean_learned_reward,
                generator: generator.clone(),
            };
            on_round(ActorCritic::get(&t.algorithm).expect(KEPT), &stats);
        })?;
        Ok(Self { generator: ActorCritic::take(trainer.algorithm).expect(KEPT), discriminator: trainer.discriminator.expect(KEPT) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glidepath_actor::env::{CartPole, Env};

    /// A masked AIRL generator needs the mask of every expert state, and the experts'
    /// log π is taken under it: an action the only one its mask allows has log π = 0.
    #[test]
    fn masked_airl_needs_the_experts_masks_and_takes_their_log_pi_under_them() {
        let mut env = CartPole::new();
        let (obs, act) = (env.observation_space().clone(), env.action_space().clone());
        let (demos, _) = crate::demonstrations::record(&mut env, 2, 0, |_, _| vec![0.0]).expect("demonstrations");
        let mut config = AdversarialConfig { hidden: vec![8], disc_batch_size: 8, ..AdversarialConfig::cartpole(Adversary::Airl { state_only: false }) };
        config.generator.mask_actions = true;
        let e = Discriminator::new(config.clone(), &obs, &act, demos.clone(), 1).err().expect("no masks").to_string();
        assert!(e.contains("generator.mask_actions") && e.contains("masks of 0 actions"), "{e}");
        let mut masked = Demonstrations::with_masks(4, 2);
        for i in 0..demos.len() {
            masked.push_masked(&demos.obs[i * 4..(i + 1) * 4], &demos.actions[i..i + 1], &demos.next_obs[i * 4..(i + 1) * 4], demos.dones[i], demos.terminated[i], &[true, false]);
        }
        Discriminator::new(config.clone(), &obs, &act, masked.clone(), 1).expect("masked demonstrations");
        let generator = Ppo::new(config.generator.clone(), &obs, &act, 1).expect("generator");
        let unmasked = generator.log_probs(&masked.obs, &masked.actions, None);
        let under_masks = generator.log_probs(&masked.obs, &masked.actions, Some(&masked.masks));
        assert!(unmasked.iter().all(|l| *l < -1e-3), "two actions, neither certain: {unmasked:?}");
        assert!(under_masks.iter().all(|l| l.abs() < 1e-6), "{under_masks:?}");
    }

    #[test]
    fn a_restored_discriminator_continues_from_the_saved_reward_and_refuses_other_settings() {
        let mut env = CartPole::new();
        let (obs, act) = (env.observation_space().clone(), env.action_space().clone());
        let (demos, _) = crate::demonstrations::record(&mut env, 2, 0, |_, _| vec![0.0]).expect("demonstrations");
        let config = AdversarialConfig { hidden: vec![8], disc_batch_size: 8, ..AdversarialConfig::cartpole(Adversary::Airl { state_only: false }) };
        let mut saved = Discriminator::new(config.clone(), &obs, &act, demos.clone(), 1).expect("discriminator");
        saved.model.input_norm.stats.update(&demos.obs);
        saved.model.rounds = 5;
        let dir = std::env::temp_dir().join(format!("glidepath-disc-restore-{}", std::process::id()));
        let path = dir.join("reward.safetensors");
        saved.model.save(&path).expect("save");
        let (probe_obs, probe_act) = (&demos.obs[..4 * 3], &demos.actions[..3]);
        // Another seed, other weights: until restored it rates transitions differently.
        let mut restarted = Discriminator::new(config.clone(), &obs, &act, demos.clone(), 2).expect("discriminator");
        assert_ne!(restarted.recovered_reward(probe_obs, probe_act), saved.recovered_reward(probe_obs, probe_act));
        restarted.restore(LearnedReward::load(&path).expect("load")).expect("same settings");
        assert_eq!((restarted.rounds(), &restarted.model.input_norm), (5, &saved.model.input_norm));
        for (a, b) in restarted.recovered_reward(probe_obs, probe_act).iter().zip(saved.recovered_reward(probe_obs, probe_act)) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        let mut other = Discriminator::new(AdversarialConfig { hidden: vec![16], ..config }, &obs, &act, demos, 1).expect("discriminator");
        assert!(other.restore(LearnedReward::load(&path).expect("load")).is_err(), "a reward of other settings is refused");
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn a_restored_discriminator_with_its_optimizer_state_takes_the_original_next_round() {
        let mut env = CartPole::new();
        let (obs, act) = (env.observation_space().clone(), env.action_space().clone());
        let (demos, _) = crate::demonstrations::record(&mut env, 2, 0, |_, _| vec![0.0]).expect("demonstrations");
        let config = AdversarialConfig { hidden: vec![8], disc_batch_size: 8, ..AdversarialConfig::cartpole(Adversary::Gail) };
        let mut generator = Ppo::new(PpoConfig { n_envs: 2, n_steps: 16, batch_size: 16, ..PpoConfig::default() }, &obs, &act, 1).expect("ppo");
        let mut envs = VecEnv::new(vec![CartPole::new(), CartPole::new()]).expect("envs");
        let mut original = Discriminator::new(config.clone(), &obs, &act, demos.clone(), 1).expect("discriminator");
        for _ in 0..2 {
            let mut data = generator.collect(&mut envs, 3).expect("collect");
            original.round(&generator, &mut data.rollout).expect("round");
        }
        let dir = std::env::temp_dir().join(format!("glidepath-disc-optim-{}", std::process::id()));
        original.model.save(&dir.join("reward.safetensors")).expect("save reward");
        original.save_optimizer_state(&dir.join("discriminator-state")).expect("save state");
        let restarted = || {
            let mut d = Discriminator::new(config.clone(), &obs, &act, demos.clone(), 2).expect("discriminator");
            d.restore(LearnedReward::load(&dir.join("reward.safetensors")).expect("load")).expect("same settings");
            d
        };
        let (mut restored, mut afresh) = (restarted(), restarted());
        restored.load_optimizer_state(&dir.join("discriminator-state")).expect("readable").expect("round 2's state");
        let mut behind = restarted();
        behind.model.rounds = 1;
        assert_eq!(behind.load_optimizer_state(&dir.join("discriminator-state")).expect("readable"), Err(2), "another round's moments are not taken");
        let next = generator.collect(&mut envs, 3).expect("collect").rollout;
        let rated: Vec<Vec<f32>> = [&mut original, &mut restored, &mut afresh]
            .into_iter()
            .map(|d| {
                d.round(&generator, &mut next.clone()).expect("round");
                d.recovered_reward(&demos.obs[..4 * 5], &demos.actions[..5])
            })
            .collect();
        assert_eq!(rated[1], rated[0], "the restored discriminator's round differs");
        assert_ne!(rated[2], rated[0], "Adam afresh took the same step: the test shows nothing");
        std::fs::remove_dir_all(&dir).expect("clean up");
    }
}
