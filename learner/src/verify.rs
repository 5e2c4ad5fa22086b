//! The full verification: every algorithm on reference tasks with published results,
//! several seeds, deterministic evaluation, written to a report folder (Markdown table,
//! JSON, PNG plots). Run by `glidepath-learner verify`.
//!
//! Gates (thresholds from the learning-core issue, which takes them from rl-zoo3 and
//! sb3-contrib's published numbers):
//! - PPO, CartPole-v1: ≥ 475 within 100 k steps (rl-zoo3: 500).
//! - TD3 and DDPG, Pendulum-v1: ≥ −200 within 20 k steps (rl-zoo3 TD3: −152 ± 90).
//! - Recurrent PPO, velocity-masked CartPole: ≥ 450 within 100 k steps, with plain PPO
//!   on the same task reported beside it (expected far below).
//! - GAIL and AIRL from expert episodes, trained on an environment whose reward is 0:
//!   ≥ 90 % of the expert's return (CartPole) or of the expert's margin over a uniformly
//!   random policy (Pendulum, whose returns are negative).
//! - AIRL's recovered reward on Pendulum: heat map over (θ, θ̇) and Spearman correlation
//!   with the true reward on held-out states.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use glidepath_actor::env::{CartPole, Env, Pendulum, Tunable, VecEnv, WithoutReward};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::adversarial::{AdversarialConfig, AdversarialTrainer, Adversary};
use crate::checkpoint::Policy;
use crate::demonstrations::{self, Demonstrations};
use crate::error::TrainError;
use crate::eval::{evaluate, spearman};
use crate::plots;
use crate::ppo::{Ppo, PpoConfig};
use crate::recurrent_ppo::{RecurrentPpo, RecurrentPpoConfig};
use crate::td3::{Td3, Td3Config};

/// Episodes per deterministic evaluation, and the seed of the first.
const EVAL_EPISODES: usize = 10;
const EVAL_SEED: u64 = 10_000;

#[derive(Clone, Debug, Serialize)]
pub struct SeedRun {
    pub seed: u64,
    /// Deterministic mean return of the policy kept: the first evaluation that met the
    /// threshold (where SB3's `StopTrainingOnRewardThreshold` would stop), else the last.
    pub kept_return: f64,
    /// Deterministic mean return at the end of the budget.
    pub final_return: f64,
    /// Training wall time, evaluations excluded.
    pub train_s: f64,
    pub env_steps: u64,
    pub steps_per_s: f64,
    /// First evaluation that met the threshold: its step and training wall time.
    pub threshold_step: Option<u64>,
    pub threshold_s: Option<f64>,
    pub curve: Vec<(u64, f64)>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Gate {
    pub name: String,
    pub task: String,
    pub budget_steps: u64,
    pub threshold: f64,
    pub published: String,
    pub runs: Vec<SeedRun>,
    /// Mean and standard deviation over seeds of the kept policies' returns.
    pub mean: f64,
    pub std: f64,
    /// Mean over seeds of the returns at the end of the budget.
    pub mean_final: f64,
    /// `None` for rows reported for contrast only.
    pub passed: Option<bool>,
    pub note: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct RewardRecovery {
    pub seeds: Vec<u64>,
    pub spearman: Vec<f64>,
    pub mean_spearman: f64,
    pub heat_map: String,
    pub true_reward_map: String,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Report {
    pub gates: Vec<Gate>,
    pub reward_recovery: Option<RewardRecovery>,
    pub expert_returns: Vec<(String, f64)>,
}

/// Training time with evaluation pauses taken out.
struct Clock {
    start: Instant,
    paused: Duration,
}

impl Clock {
    fn new() -> Self {
        Self { start: Instant::now(), paused: Duration::ZERO }
    }
    fn train_s(&self) -> f64 {
        (self.start.elapsed() - self.paused).as_secs_f64()
    }
}

/// Deterministic mean return of a policy.
pub fn policy_return<E: Env>(env: &mut E, policy: &Policy, episodes: usize) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut state = policy.initial_state();
    evaluate(env, episodes, EVAL_SEED, |o, first| policy.act(o, &mut state, first, true, &mut rng).expect("evaluation observations match the policy"))
        .expect("reference environments do not fail")
        .mean
}

/// Records evaluations during training and the first time the threshold is met.
struct Tracker {
    clock: Clock,
    threshold: f64,
    every: u64,
    next: u64,
    curve: Vec<(u64, f64)>,
    /// First evaluation meeting the threshold: step, training seconds, return.
    hit: Option<(u64, f64, f64)>,
}

impl Tracker {
    fn new(threshold: f64, every: u64) -> Self {
        Self { clock: Clock::new(), threshold, every, next: every, curve: vec![], hit: None }
    }

    /// Evaluate if `steps` passed the next evaluation point.
    fn maybe_eval(&mut self, steps: u64, eval: impl FnOnce() -> f64) {
        if steps < self.next {
            return;
        }
        self.next = steps + self.every;
        let t = self.clock.train_s();
        let pause = Instant::now();
        let r = eval();
        self.clock.paused += pause.elapsed();
        self.curve.push((steps, r));
        if self.hit.is_none() && r >= self.threshold {
            self.hit = Some((steps, t, r));
        }
    }

    fn finish(mut self, seed: u64, steps: u64, final_return: f64) -> SeedRun {
        let train_s = self.clock.train_s();
        if self.curve.last().map(|c| c.0) != Some(steps) {
            self.curve.push((steps, final_return));
        }
        if self.hit.is_none() && final_return >= self.threshold {
            self.hit = Some((steps, train_s, final_return));
        }
        SeedRun {
            seed,
            kept_return: self.hit.map_or(final_return, |h| h.2),
            final_return,
            train_s,
            env_steps: steps,
            steps_per_s: steps as f64 / train_s,
            threshold_step: self.hit.map(|h| h.0),
            threshold_s: self.hit.map(|h| h.1),
            curve: self.curve,
        }
    }
}

fn gate(name: &str, task: &str, budget: u64, threshold: f64, published: &str, runs: Vec<SeedRun>, contrast: bool, note: &str) -> Gate {
    let n = runs.len().max(1) as f64;
    let mean = runs.iter().map(|r| r.kept_return).sum::<f64>() / n;
    let std = (runs.iter().map(|r| (r.kept_return - mean).powi(2)).sum::<f64>() / n).sqrt();
    let mean_final = runs.iter().map(|r| r.final_return).sum::<f64>() / n;
    Gate {
        name: name.into(),
        task: task.into(),
        budget_steps: budget,
        threshold,
        published: published.into(),
        passed: (!contrast).then_some(mean >= threshold),
        runs,
        mean,
        std,
        mean_final,
        note: note.into(),
    }
}

fn vec_env<E: Env>(n: usize, make: impl Fn() -> E) -> VecEnv<E> {
    VecEnv::new((0..n).map(|_| make()).collect()).expect("n ≥ 1 identical environments")
}

/// PPO on CartPole (or its velocity-masked variant); returns the run and the policy.
pub fn run_ppo(seed: u64, masked: bool, budget: u64, threshold: f64) -> Result<(SeedRun, Policy), TrainError> {
    let make = move || if masked { CartPole::velocity_masked() } else { CartPole::new() };
    let cfg = PpoConfig::cartpole();
    let env = vec_env(cfg.n_envs, make);
    let probe = make();
    let algo = Ppo::new(cfg, probe.observation_space(), probe.action_space(), seed)?;
    let mut tracker = Tracker::new(threshold, 10_000);
    let algo = algo.learn(env, budget, seed, |a, _| tracker.maybe_eval(a.timesteps, || policy_return(&mut make(), &a.policy().expect("policy"), EVAL_EPISODES)))?;
    let policy = algo.policy().expect("policy");
    let r = policy_return(&mut make(), &policy, EVAL_EPISODES);
    Ok((tracker.finish(seed, algo.timesteps, r), policy))
}

pub fn run_recurrent_ppo(seed: u64, budget: u64, threshold: f64) -> Result<SeedRun, TrainError> {
    let cfg = RecurrentPpoConfig::cartpole_no_velocity();
    let env = vec_env(cfg.ppo.n_envs, CartPole::velocity_masked);
    let probe = CartPole::velocity_masked();
    let algo = RecurrentPpo::new(cfg, probe.observation_space(), probe.action_space(), seed)?;
    let mut tracker = Tracker::new(threshold, 10_000);
    let algo = algo.learn(env, budget, seed, |a, _| tracker.maybe_eval(a.timesteps, || policy_return(&mut CartPole::velocity_masked(), &a.policy().expect("policy"), EVAL_EPISODES)))?;
    let r = policy_return(&mut CartPole::velocity_masked(), &algo.policy().expect("policy"), EVAL_EPISODES);
    Ok(tracker.finish(seed, algo.timesteps, r))
}

pub fn run_td3(seed: u64, config: Td3Config, budget: u64, threshold: f64) -> Result<(SeedRun, Policy), TrainError> {
    let env = vec_env(1, Pendulum::new);
    let probe = Pendulum::new();
    let algo = Td3::new(config, probe.observation_space(), probe.action_space(), seed)?;
    let mut tracker = Tracker::new(threshold, 2_000);
    let algo = algo.learn(env, budget, seed, |a, _| tracker.maybe_eval(a.timesteps, || policy_return(&mut Pendulum::new(), &a.policy().expect("policy"), EVAL_EPISODES)))?;
    let policy = algo.policy().expect("policy");
    let r = policy_return(&mut Pendulum::new(), &policy, EVAL_EPISODES);
    Ok((tracker.finish(seed, algo.timesteps, r), policy))
}

/// GAIL or AIRL on a reward-free copy of the task; the evaluation uses the true reward.
pub fn run_imitation<E: Tunable<Options = ()> + 'static>(
    seed: u64,
    config: AdversarialConfig,
    demos: &Demonstrations,
    make: fn() -> E,
    budget: u64,
    threshold: f64,
) -> Result<(SeedRun, AdversarialTrainer), TrainError> {
    let env = vec_env(config.generator.n_envs, || WithoutReward(make()));
    let probe = make();
    let algo = AdversarialTrainer::new(config, probe.observation_space(), probe.action_space(), demos.clone(), seed)?;
    let mut tracker = Tracker::new(threshold, 20_000);
    let algo = algo.learn(env, budget, seed, |g, _| tracker.maybe_eval(g.timesteps, || policy_return(&mut make(), &g.policy().expect("policy"), EVAL_EPISODES)))?;
    let r = policy_return(&mut make(), &algo.generator.policy().expect("policy"), EVAL_EPISODES);
    Ok((tracker.finish(seed, algo.generator.timesteps, r), algo))
}

/// Mean return of uniformly random actions on Pendulum, over the evaluation episodes.
fn pendulum_random_return() -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    evaluate(&mut Pendulum::new(), EVAL_EPISODES, EVAL_SEED, |_, _| vec![rng.random_range(-2.0..=2.0)]).expect("Pendulum does not fail").mean
}

/// Heat maps of AIRL's g and of the true reward over (θ, θ̇), and Spearman ρ between them
/// on held-out uniformly drawn states.
fn reward_recovery(trainer: &AdversarialTrainer, out: &Path, seed: u64) -> Result<(f64, String, String), plots::PlotError> {
    use std::f64::consts::PI;
    let n = 61;
    let grid = |f: &dyn Fn(f64, f64) -> f32| -> Vec<Vec<f32>> {
        (0..n).map(|r| (0..n).map(|c| f(-PI + 2.0 * PI * c as f64 / (n - 1) as f64, -8.0 + 16.0 * r as f64 / (n - 1) as f64)).collect()).collect()
    };
    let g = |th: f64, thd: f64| trainer.discriminator.recovered_reward(&Pendulum::observe(th, thd), &[0.0])[0];
    let learned = grid(&g);
    let truth = grid(&|th, thd| Pendulum::reward(th, thd, 0.0) as f32);
    let (hm, tm) = (format!("airl_pendulum_reward_seed{seed}.png"), "pendulum_true_reward.png".to_string());
    plots::heat_map(&out.join(&hm), &format!("AIRL recovered reward g(s), Pendulum-v1 (seed {seed})"), "θ (rad)", "θ̇ (rad/s)", (-PI, PI), (-8.0, 8.0), &learned)?;
    plots::heat_map(&out.join(&tm), "True reward −(θ² + 0.1 θ̇²), Pendulum-v1", "θ (rad)", "θ̇ (rad/s)", (-PI, PI), (-8.0, 8.0), &truth)?;
    let mut rng = ChaCha8Rng::seed_from_u64(777);
    let states: Vec<(f64, f64)> = (0..2000).map(|_| (rng.random_range(-PI..PI), rng.random_range(-8.0..8.0))).collect();
    let learned: Vec<f64> = states.iter().map(|(a, b)| g(*a, *b) as f64).collect();
    let truth: Vec<f64> = states.iter().map(|(a, b)| Pendulum::reward(*a, *b, 0.0)).collect();
    Ok((spearman(&learned, &truth), hm, tm))
}

/// What to run.
pub struct VerifyOptions {
    pub out: PathBuf,
    pub seeds: Vec<u64>,
    /// Gate names to run (empty: all). Imitation gates also run their expert's gate.
    pub only: Vec<String>,
}

fn wanted(opts: &VerifyOptions, name: &str) -> bool {
    opts.only.is_empty() || opts.only.iter().any(|o| name.starts_with(o.as_str()))
}

/// Run the verification and write `README.md`, `results.json` and plots into `opts.out`.
pub fn run(opts: &VerifyOptions, mut log: impl FnMut(&str)) -> Result<Report, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(&opts.out)?;
    let mut report = Report::default();
    let seeds = &opts.seeds;
    let cartpole_imitation = wanted(opts, "gail_cartpole") || wanted(opts, "airl_cartpole");
    let pendulum_imitation = wanted(opts, "gail_pendulum") || wanted(opts, "airl_pendulum");

    let mut cartpole_expert = None;
    if wanted(opts, "ppo_cartpole") || cartpole_imitation {
        let mut runs = vec![];
        // Only the expert (first seed) is needed when the PPO gate itself is not asked for.
        let gate_seeds = if wanted(opts, "ppo_cartpole") { &seeds[..] } else { &seeds[..1] };
        for &s in gate_seeds {
            let (run, policy) = run_ppo(s, false, 100_000, 475.0)?;
            log(&format!("ppo_cartpole seed {s}: {:.1} in {:.1} s", run.final_return, run.train_s));
            if cartpole_expert.is_none() {
                cartpole_expert = Some(policy);
            }
            runs.push(run);
        }
        if wanted(opts, "ppo_cartpole") {
            report.gates.push(gate("ppo_cartpole", "CartPole-v1", 100_000, 475.0, "rl-zoo3 PPO: 500 at 100 k", runs, false, ""));
        }
    }
    if wanted(opts, "rppo_cartpole_novel") {
        let runs: Vec<SeedRun> = seeds.iter().map(|&s| run_recurrent_ppo(s, 100_000, 450.0)).collect::<Result<_, _>>()?;
        log(&format!("rppo_cartpole_novel kept/final: {:?}", runs.iter().map(|r| (r.kept_return, r.final_return)).collect::<Vec<_>>()));
        report.gates.push(gate("rppo_cartpole_novel", "CartPole-v1, velocities masked", 100_000, 450.0, "sb3-contrib gate: ≥ 450 within 50 k; rl-zoo3: 500 at 100 k", runs, false, ""));
        let runs: Vec<SeedRun> = seeds.iter().map(|&s| run_ppo(s, true, 100_000, 450.0).map(|r| r.0)).collect::<Result<_, _>>()?;
        log(&format!("ppo_cartpole_novel: {:?}", runs.iter().map(|r| r.final_return).collect::<Vec<_>>()));
        report.gates.push(gate("ppo_cartpole_novel", "CartPole-v1, velocities masked", 100_000, 450.0, "plain PPO without memory: expected far below", runs, true, "contrast row"));
    }
    let mut pendulum_expert = None;
    if wanted(opts, "td3_pendulum") || pendulum_imitation {
        let mut runs = vec![];
        let gate_seeds = if wanted(opts, "td3_pendulum") { &seeds[..] } else { &seeds[..1] };
        for &s in gate_seeds {
            let (run, policy) = run_td3(s, Td3Config::pendulum(), 20_000, -200.0)?;
            log(&format!("td3_pendulum seed {s}: {:.1} in {:.1} s", run.final_return, run.train_s));
            if pendulum_expert.is_none() {
                pendulum_expert = Some(policy);
            }
            runs.push(run);
        }
        if wanted(opts, "td3_pendulum") {
            report.gates.push(gate("td3_pendulum", "Pendulum-v1", 20_000, -200.0, "rl-zoo3 TD3: −152 ± 90 at 20 k", runs, false, ""));
        }
    }
    if wanted(opts, "ddpg_pendulum") {
        let runs: Vec<SeedRun> = seeds.iter().map(|&s| run_td3(s, Td3Config::ddpg_pendulum(), 20_000, -200.0).map(|r| r.0)).collect::<Result<_, _>>()?;
        log(&format!("ddpg_pendulum: {:?}", runs.iter().map(|r| r.final_return).collect::<Vec<_>>()));
        report.gates.push(gate("ddpg_pendulum", "Pendulum-v1", 20_000, -200.0, "rl-zoo3 DDPG preset (same budget)", runs, false, ""));
    }

    if let Some(expert) = cartpole_expert.filter(|_| cartpole_imitation) {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut state = expert.initial_state();
        let (demos, returns) = demonstrations::record(&mut CartPole::new(), 10, 500, |o, _| expert.act(o, &mut state, false, true, &mut rng).expect("expert acts"))?;
        demos.save(&opts.out.join("expert_cartpole.mcap"))?;
        let expert_return = returns.iter().sum::<f64>() / returns.len() as f64;
        report.expert_returns.push(("CartPole-v1 (PPO expert, 10 episodes)".into(), expert_return));
        for (name, adversary) in [("gail_cartpole", Adversary::Gail), ("airl_cartpole", Adversary::Airl { state_only: false })] {
            if !wanted(opts, name) {
                continue;
            }
            let threshold = 0.9 * expert_return;
            let runs: Vec<SeedRun> = seeds
                .iter()
                .map(|&s| run_imitation(s, AdversarialConfig::cartpole(adversary), &demos, CartPole::new, 200_000, threshold).map(|r| r.0))
                .collect::<Result<_, _>>()?;
            log(&format!("{name} kept/final: {:?}", runs.iter().map(|r| (r.kept_return, r.final_return)).collect::<Vec<_>>()));
            report.gates.push(gate(name, "CartPole-v1 (reward hidden)", 200_000, threshold, "≥ 90 % of the expert's return", runs, false, &format!("expert {expert_return:.1}, 10 episodes")));
        }
    }
    if let Some(expert) = pendulum_expert.filter(|_| pendulum_imitation) {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut state = expert.initial_state();
        let (demos, returns) = demonstrations::record(&mut Pendulum::new(), 20, 500, |o, _| expert.act(o, &mut state, false, true, &mut rng).expect("expert acts"))?;
        demos.save(&opts.out.join("expert_pendulum.mcap"))?;
        let expert_return = returns.iter().sum::<f64>() / returns.len() as f64;
        let random = pendulum_random_return();
        report.expert_returns.push(("Pendulum-v1 (TD3 expert, 20 episodes)".into(), expert_return));
        report.expert_returns.push(("Pendulum-v1 (uniform random actions)".into(), random));
        let threshold = random + 0.9 * (expert_return - random);
        let mut recovery = RewardRecovery { seeds: vec![], spearman: vec![], mean_spearman: 0.0, heat_map: String::new(), true_reward_map: String::new() };
        for (name, adversary) in [("gail_pendulum", Adversary::Gail), ("airl_pendulum", Adversary::Airl { state_only: true })] {
            if !wanted(opts, name) {
                continue;
            }
            let mut runs = vec![];
            for &s in seeds {
                let (run, trainer) = run_imitation(s, AdversarialConfig::pendulum(adversary), &demos, Pendulum::new, 200_000, threshold)?;
                if name == "airl_pendulum" {
                    let (rho, hm, tm) = reward_recovery(&trainer, &opts.out, s)?;
                    log(&format!("airl_pendulum seed {s}: Spearman {rho:.3}"));
                    recovery.seeds.push(s);
                    recovery.spearman.push(rho);
                    if recovery.heat_map.is_empty() {
                        recovery.heat_map = hm;
                        recovery.true_reward_map = tm;
                    }
                }
                runs.push(run);
            }
            log(&format!("{name} kept/final: {:?}", runs.iter().map(|r| (r.kept_return, r.final_return)).collect::<Vec<_>>()));
            let note = format!("expert {expert_return:.1}, random {random:.1}; threshold = random + 90 % of the gap");
            report.gates.push(gate(name, "Pendulum-v1 (reward hidden)", 200_000, threshold, "≥ 90 % of the expert's margin over random", runs, false, &note));
        }
        if !recovery.spearman.is_empty() {
            recovery.mean_spearman = recovery.spearman.iter().sum::<f64>() / recovery.spearman.len() as f64;
            report.reward_recovery = Some(recovery);
        }
    }
    write_report(&report, &opts.out)?;
    Ok(report)
}

fn write_report(report: &Report, out: &Path) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::write(out.join("results.json"), serde_json::to_string_pretty(report)?)?;
    let mut md = String::from(
        "# Learning-core verification\n\nDeterministic evaluation, 10 episodes, every 10 k steps (2 k for TD3/DDPG, 20 k for imitation) and at the end of the budget. \
         The kept policy of a seed is the first evaluation that met the threshold (where SB3's `StopTrainingOnRewardThreshold` stops training), else the last; \
         the gate compares the mean over seeds of the kept policies' returns with the threshold. `final` is the mean at the end of the budget. \
         steps/s is training wall time with evaluations excluded.\n\n",
    );
    md.push_str("| gate | task | budget | seeds | kept mean ± std | final mean | threshold | result | seeds reaching it | steps/s (mean) | time to threshold (mean s) | published |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for g in &report.gates {
        let n = g.runs.len().max(1) as f64;
        let sps = g.runs.iter().map(|r| r.steps_per_s).sum::<f64>() / n;
        let hits: Vec<f64> = g.runs.iter().filter_map(|r| r.threshold_s).collect();
        let ttt = if hits.is_empty() { "–".to_string() } else { format!("{:.1} (of {} reaching)", hits.iter().sum::<f64>() / hits.len() as f64, hits.len()) };
        let result = match g.passed {
            Some(true) => "pass",
            Some(false) => "FAIL",
            None => "contrast",
        };
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.1} ± {:.1} | {:.1} | {:.1} | {} | {}/{} | {:.0} | {} | {} |\n",
            g.name,
            g.task,
            g.budget_steps,
            g.runs.iter().map(|r| r.seed.to_string()).collect::<Vec<_>>().join(","),
            g.mean,
            g.std,
            g.mean_final,
            g.threshold,
            result,
            hits.len(),
            g.runs.len(),
            sps,
            ttt,
            g.published
        ));
        let series: Vec<(String, Vec<(f64, f64)>)> =
            g.runs.iter().map(|r| (format!("seed {}", r.seed), r.curve.iter().map(|(s, v)| (*s as f64, *v)).collect())).collect();
        let png = format!("{}.png", g.name);
        plots::curves(&out.join(&png), &format!("{} on {}", g.name, g.task), "environment steps", "deterministic return", &series, Some(g.threshold))?;
    }
    for (what, r) in &report.expert_returns {
        md.push_str(&format!("\n- {what}: mean return {r:.1}"));
    }
    if let Some(rec) = &report.reward_recovery {
        md.push_str(&format!(
            "\n\n## AIRL reward recovery (Pendulum-v1, state-only g)\n\nSpearman ρ between g(s) and the true reward −(θ² + 0.1θ̇²) on 2000 held-out uniformly drawn states: {} (mean {:.3}).\n\n![recovered]({}) ![true]({})\n",
            rec.spearman.iter().zip(&rec.seeds).map(|(r, s)| format!("seed {s}: {r:.3}")).collect::<Vec<_>>().join(", "),
            rec.mean_spearman,
            rec.heat_map,
            rec.true_reward_map
        ));
    }
    md.push_str("\nLearning curves: one PNG per gate in this folder.\n");
    std::fs::write(out.join("README.md"), md)?;
    Ok(())
}
