//! Learning-core checks that run in the README test command: checkpoints, bad input,
//! NaN handling, and one-seed versions of the published-result gates (the full
//! multi-seed verification is `glidepath-learner verify`).

use std::path::PathBuf;

use glidepath_actor::env::{CartPole, Env, EnvError, Pendulum, Space, Step, Tunable, VecEnv};
use glidepath_learner::adversarial::{AdversarialConfig, Adversary};
use glidepath_learner::checkpoint::{CheckpointError, METADATA_FILE, WEIGHTS_FILE};
use glidepath_learner::demonstrations;
use glidepath_learner::error::parse_toml;
use glidepath_learner::eval::evaluate;
use glidepath_learner::ppo::{Ppo, PpoConfig};
use glidepath_learner::td3::{Td3, Td3Config};
use glidepath_learner::verify::{policy_return, run_imitation, run_ppo};
use glidepath_learner::{Policy, TrainError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("glidepath-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn cartpole_ppo(seed: u64) -> (Ppo, VecEnv<CartPole>) {
    let cfg = PpoConfig::cartpole();
    let env = VecEnv::new((0..cfg.n_envs).map(|_| CartPole::new()).collect()).unwrap();
    let probe = CartPole::new();
    (Ppo::new(cfg, probe.observation_space(), probe.action_space(), seed).unwrap(), env)
}

#[test]
fn ppo_solves_cartpole_within_100k_steps() {
    // rl-zoo3 reports 500 at 100 k steps for these hyper-parameters; the gate is 475.
    let (ppo, env) = cartpole_ppo(0);
    let ppo = ppo.learn(env, 100_000, 0, |_, _| {}).unwrap();
    let policy = ppo.policy().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut state = policy.initial_state();
    let eval = evaluate(&mut CartPole::new(), 10, 10_000, |o, _| policy.act(o, &mut state, false, true, &mut rng).unwrap()).unwrap();
    assert!(eval.mean >= 475.0, "PPO CartPole-v1 deterministic return {:.1} < 475", eval.mean);
}

/// TRPO with rl-zoo3's tuned CartPole-v1 settings for 100 k steps from `seed`: the
/// deterministic return over 10 episodes.
fn trpo_cartpole_return(seed: u64) -> f64 {
    let cfg = PpoConfig::trpo_cartpole();
    let env = VecEnv::new((0..cfg.n_envs).map(|_| CartPole::new()).collect()).unwrap();
    let probe = CartPole::new();
    let trpo = Ppo::new(cfg, probe.observation_space(), probe.action_space(), seed).unwrap();
    let mut kept = 0;
    let trpo = trpo
        .learn(env, 100_000, seed, |_, stats| {
            assert!(stats.approx_kl <= 0.01 + 1e-6, "a kept step exceeds the KL limit: {}", stats.approx_kl);
            kept += usize::from(stats.trust_region_step >= 0.0);
        })
        .unwrap();
    let policy = trpo.policy().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut state = policy.initial_state();
    let eval = evaluate(&mut CartPole::new(), 10, 10_000, |o, _| policy.act(o, &mut state, false, true, &mut rng).unwrap()).unwrap();
    println!("TRPO CartPole-v1 seed {seed}: deterministic return {:.1} after {} steps; {kept} of {} updates kept a step", eval.mean, trpo.timesteps, trpo.updates);
    assert!(kept > 0);
    eval.mean
}

#[test]
fn trpo_solves_cartpole_within_100k_steps() {
    // rl-zoo3's TRPO benchmark: 500 ± 0 at 100 k steps with these hyper-parameters; the
    // same gate as PPO's, 475, on two seeds of three: one seed's run follows the CPU's
    // arithmetic (seed 0 returned 500 on one machine, 417.2 on another, the same code).
    let returns: Vec<f64> = (0..3).map(trpo_cartpole_return).collect();
    assert!(returns.iter().filter(|&&r| r >= 475.0).count() >= 2, "TRPO CartPole-v1 deterministic returns {returns:?}: fewer than two of three seeds reach 475");
}

#[test]
fn td3_solves_pendulum_within_20k_steps() {
    // rl-zoo3: −152 ± 90 at 20 k steps; the gate is −200. rl-zoo's [400, 300]
    // networks run the multi-seed gate in `glidepath-learner verify`; this one-seed check
    // of the algorithm uses [64, 64], about 25× fewer operations per gradient step
    // (seed 0: −120.8, 2026-12-22).
    let probe = Pendulum::new();
    let config = Td3Config { actor_hidden: vec![64, 64], critic_hidden: vec![64, 64], ..Td3Config::pendulum() };
    let td3 = Td3::new(config, probe.observation_space(), probe.action_space(), 0).unwrap();
    let env = VecEnv::new(vec![Pendulum::new()]).unwrap();
    let td3 = td3.learn(env, 20_000, 0, |_, _| {}).unwrap();
    let policy = td3.policy().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut state = policy.initial_state();
    let eval = evaluate(&mut Pendulum::new(), 10, 10_000, |o, _| policy.act(o, &mut state, false, true, &mut rng).unwrap()).unwrap();
    assert!(eval.mean >= -200.0, "TD3 Pendulum-v1 deterministic return {:.1} < −200", eval.mean);
}

#[test]
fn a_memoryless_policy_cannot_balance_velocity_masked_cartpole() {
    // Without velocities a memoryless policy cannot balance the pole for long: the
    // contrast for recurrent PPO, whose LSTM must recover them. The recurrent job of
    // tests/service.rs is held to a deterministic return of 150 on this task (its
    // actors, replay and learner are the ones `RecurrentPpo::learn` runs in lockstep);
    // the published gate (≥ 450 within 100 k, 3 seeds) runs in `glidepath-learner verify`.
    let (memoryless, _) = run_ppo(0, true, 30_000, 450.0).unwrap();
    println!("memoryless final {:.1}", memoryless.final_return);
    assert!(memoryless.final_return < 100.0, "plain PPO on masked CartPole: {:.1}", memoryless.final_return);
}

#[test]
fn gail_imitates_the_cartpole_expert_without_its_reward() {
    // The expert is a linear rule on (x, ẋ, θ, θ̇) that balances for the whole 500 steps
    // (the multi-seed gate in `verify` imitates a trained PPO expert instead).
    let expert = |o: &[f32]| vec![if 0.05 * o[0] + 0.1 * o[1] + o[2] + 0.5 * o[3] > 0.0 { 1.0 } else { 0.0 }];
    let (demos, returns) = demonstrations::record(&mut CartPole::new(), 10, 500, |o, _| expert(o)).unwrap();
    let expert_return = returns.iter().sum::<f64>() / 10.0;
    assert_eq!(expert_return, 500.0, "the rule balances the pole");
    // The generator's environment reports reward 0 (WithoutReward); only evaluation sees the task's.
    // As in `verify`, the policy kept is the first evaluation meeting the threshold (SB3's
    // stop-on-threshold), else the last. Half the gate's 200 k steps: seed 0 kept 497.8,
    // met at its first evaluation (20 k steps), and ended at 500 (2026-12-22).
    let (run, trainer) = run_imitation(0, AdversarialConfig::cartpole(Adversary::Gail), &demos, CartPole::new, 100_000, 0.9 * expert_return).unwrap();
    assert!(run.kept_return >= 0.9 * expert_return, "GAIL {:.1} < 90 % of the expert's {expert_return:.1}", run.kept_return);
    assert_eq!(run.final_return, policy_return(&mut CartPole::new(), &trainer.generator.policy().unwrap(), 10));
}

#[test]
fn checkpoint_bundles_round_trip_and_refuse_corruption() {
    let td3 = Td3::new(Td3Config { actor_hidden: vec![32], critic_hidden: vec![32], ..Td3Config::pendulum() }, Pendulum::new().observation_space(), Pendulum::new().action_space(), 5).unwrap();
    let policy = td3.policy().unwrap();
    let bundle = policy.to_bundle().unwrap();
    let back = Policy::from_bundle(&bundle).unwrap();
    assert_eq!(back.meta, policy.meta);
    let obs: Vec<f32> = (0..30).map(|i| (i as f32 * 0.37).sin()).collect();
    assert_eq!(back.normalized_actions(&obs).unwrap(), policy.normalized_actions(&obs).unwrap());
    // The bundle is what a directory checkpoint holds, so the two forms agree, byte for
    // byte every time (its SHA-256 identifies the checkpoint).
    let dir = scratch("bundle");
    back.save(&dir).unwrap();
    for _ in 0..8 {
        assert_eq!(Policy::load(&dir).unwrap().to_bundle().unwrap(), bundle);
    }
    std::fs::remove_dir_all(&dir).unwrap();
    // A flipped bit in the last weight: refused by the weights hash.
    let mut bad = bundle.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0x01;
    assert!(matches!(Policy::from_bundle(&bad), Err(CheckpointError::HashMismatch { .. })));
    // Truncated, or not a bundle at all: refused with a reason.
    assert!(Policy::from_bundle(&bundle[..bundle.len() / 2]).is_err());
    assert!(Policy::from_bundle(b"not a checkpoint").is_err());
}

#[test]
fn checkpoint_round_trip_and_refusals() {
    let (mut ppo, mut env) = cartpole_ppo(3);
    ppo.total_timesteps = 10_000;
    let rollout = ppo.collect(&mut env, 3).unwrap();
    ppo.update(&rollout).unwrap();
    let policy = ppo.policy().unwrap();
    let dir = scratch("ckpt");
    policy.save(&dir).unwrap();
    let loaded = Policy::load(&dir).unwrap();
    assert_eq!(loaded.meta, Policy::load(&dir).unwrap().meta);
    assert_eq!(loaded.meta.algorithm, "ppo");
    assert_eq!(loaded.meta.training_step, 256);
    // Same actions as the in-memory policy on the same observations and random stream.
    let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
    let (mut s1, mut s2) = (policy.initial_state(), loaded.initial_state());
    for i in 0..50 {
        let obs = [0.01 * i as f32, -0.02, 0.03, 0.1 * (i as f32).sin()];
        assert_eq!(policy.act(&obs, &mut s1, false, false, &mut r1).unwrap(), loaded.act(&obs, &mut s2, false, false, &mut r2).unwrap());
    }
    let probe = CartPole::new();
    loaded.check_spaces(probe.observation_space(), probe.action_space()).unwrap();
    assert!(matches!(
        loaded.check_spaces(&Space::uniform_box(3, -1.0, 1.0), probe.action_space()),
        Err(CheckpointError::SpaceMismatch { which: "observation", .. })
    ));
    assert!(loaded.act(&[0.0; 3], &mut s2, false, true, &mut r2).is_err(), "wrong observation size is refused");
    assert!(loaded.act(&[f32::NAN, 0.0, 0.0, 0.0], &mut s2, false, true, &mut r2).is_err(), "NaN observation is refused");

    // A flipped byte in the weights: the hash catches it.
    let weights = std::fs::read(dir.join(WEIGHTS_FILE)).unwrap();
    let mut bad = weights.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0x40;
    std::fs::write(dir.join(WEIGHTS_FILE), &bad).unwrap();
    assert!(matches!(Policy::load(&dir), Err(CheckpointError::HashMismatch { .. })));
    std::fs::write(dir.join(WEIGHTS_FILE), &weights).unwrap();

    // Metadata describing another network shape: the offending tensor is named.
    let meta = std::fs::read_to_string(dir.join(METADATA_FILE)).unwrap();
    std::fs::write(dir.join(METADATA_FILE), meta.replacen("pi = [64, 64]", "pi = [32, 64]", 1)).unwrap();
    let err = Policy::load(&dir).err().expect("a wrong-shape checkpoint is refused");
    let msg = format!("{err}: {}", std::error::Error::source(&err).map(|s| s.to_string()).unwrap_or_default());
    assert!(msg.contains("actor.layers.0"), "{msg}");

    // Truncated metadata.
    std::fs::write(dir.join(METADATA_FILE), &meta[..meta.len() / 2]).unwrap();
    assert!(matches!(Policy::load(&dir), Err(CheckpointError::Metadata { .. })));
    std::fs::write(dir.join(METADATA_FILE), &meta).unwrap();
    Policy::load(&dir).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_configs_name_the_key() {
    let err = parse_toml::<PpoConfig>("learning_rat = 0.1").unwrap_err();
    assert_eq!(err.key, "learning_rat");
    let cfg: PpoConfig = parse_toml("learning_rate = -0.1").unwrap();
    assert_eq!(cfg.validate().unwrap_err().key, "learning_rate");
    let cfg: PpoConfig = parse_toml("n_envs = 2\nn_steps = 16\nbatch_size = 64").unwrap();
    assert_eq!(cfg.validate().unwrap_err().key, "batch_size");
    let cfg: Td3Config = parse_toml("gamma = 1.5").unwrap();
    assert_eq!(cfg.validate().unwrap_err().key, "gamma");
    let cfg: Td3Config = parse_toml("buffer_size = 100\nbatch_size = 256").unwrap();
    assert_eq!(cfg.validate().unwrap_err().key, "batch_size");
    let cfg: Td3Config = parse_toml("[exploration]\ntype = \"ornstein_uhlenbeck\"\ntheta = 0.15\nsigma = -1.0\nscale = 0.1").unwrap();
    assert_eq!(cfg.validate().unwrap_err().key, "exploration.sigma");
    let probe = Pendulum::new();
    assert!(Ppo::new(PpoConfig { gamma: 0.0, ..PpoConfig::default() }, probe.observation_space(), probe.action_space(), 0).is_err());
}

/// CartPole whose reward turns NaN after `after` steps: a broken simulator.
struct PoisonedCartPole {
    inner: CartPole,
    steps: u32,
    after: u32,
}

impl Env for PoisonedCartPole {
    type Options = ();
    type Info = ();
    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>, options: Option<&()>) -> Result<Vec<f32>, EnvError> {
        self.inner.reset(seed, options)
    }
    fn step(&mut self, action: &[f32]) -> Result<Step<()>, EnvError> {
        self.steps += 1;
        let mut s = self.inner.step(action)?;
        if self.steps > self.after {
            s.reward = f64::NAN;
        }
        Ok(s)
    }
}

impl Tunable for PoisonedCartPole {
    const SETTINGS: &'static [&'static str] = &[];
    fn apply_settings(&mut self, settings: &std::collections::BTreeMap<String, f64>) -> Result<(), EnvError> {
        self.inner.apply_settings(settings)
    }
    fn outcome(_: &()) -> Option<(&'static str, bool)> {
        None
    }
}

#[test]
fn nan_stops_training_and_keeps_the_last_good_policy() {
    let cfg = PpoConfig::cartpole();
    let env = VecEnv::new((0..cfg.n_envs).map(|_| PoisonedCartPole { inner: CartPole::new(), steps: 0, after: 64 }).collect()).unwrap();
    let probe = CartPole::new();
    let ppo = Ppo::new(cfg, probe.observation_space(), probe.action_space(), 0).unwrap();
    let dir = scratch("nan");
    let mut saved = 0;
    let Err(err) = ppo.learn(env, 10_000, 0, |p, _| {
        p.policy().unwrap().save(&dir).unwrap();
        saved += 1;
    }) else {
        panic!("training went on past NaN rewards")
    };
    // The replay service refuses the rollout that carries them, naming the field, as it
    // would an actor process's.
    assert!(matches!(err, TrainError::Refused(_)), "{err}");
    assert!(err.to_string().contains("`rewards` holds a non-finite value"), "{err}");
    assert!(saved >= 1, "updates before the poisoned rollout succeed");
    let good = Policy::load(&dir).unwrap();
    assert_eq!(good.meta.policy_version, saved);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let a = good.act(&[0.0; 4], &mut good.initial_state(), false, true, &mut rng).unwrap();
    assert!(a[0] == 0.0 || a[0] == 1.0);
    std::fs::remove_dir_all(&dir).unwrap();
}
