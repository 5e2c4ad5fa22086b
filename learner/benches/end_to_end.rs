//! End-to-end training throughput against Stable-Baselines3, sb3-contrib and imitation,
//! same tasks, hyper-parameters and budgets, one run each in the same process tree.
//!
//! `cargo bench -p glidepath-learner --bench end_to_end` — needs a Python with
//! stable-baselines3, sb3-contrib and imitation; set `GLIDEPATH_SB3_PYTHON` to it (default
//! `python3`). Glidepath runs with `GLIDEPATH_THREADS` compute threads (default 1); the
//! references run with torch at 1 thread and at its default. Prints a Markdown table of
//! steps/s (training wall time, evaluations excluded), final deterministic return, training
//! seconds until a 10-episode deterministic evaluation first met the threshold (both sides
//! evaluate at the same intervals), and the ratio of Glidepath's steps/s to each reference's.

use std::process::Command;

use glidepath_actor::env::CartPole;
use glidepath_learner::adversarial::{AdversarialConfig, Adversary};
use glidepath_learner::demonstrations;
use glidepath_learner::td3::Td3Config;
use glidepath_learner::verify::{SeedRun, run_imitation, run_ppo, run_recurrent_ppo, run_td3};
use rand::SeedableRng;

struct Reference {
    threads: usize,
    steps_per_s: f64,
    final_return: f64,
    threshold_s: Option<f64>,
}

fn reference(algo: &str, steps: u64, threads: usize) -> Result<Reference, String> {
    let python = std::env::var("GLIDEPATH_SB3_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/sb3_reference.py");
    let out = Command::new(&python)
        .args([script, "--algo", algo, "--steps", &steps.to_string(), "--threads", &threads.to_string()])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("{python} {script} failed: {}", err.lines().last().unwrap_or("")));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(text.lines().last().unwrap_or("")).map_err(|e| format!("bad reference output: {e}"))?;
    let num = |k: &str| v[k].as_f64().ok_or_else(|| format!("reference output lacks {k}"));
    Ok(Reference { threads: num("threads")? as usize, steps_per_s: num("steps_per_s")?, final_return: num("final_return")?, threshold_s: v["threshold_s"].as_f64() })
}

fn seconds(s: Option<f64>) -> String {
    s.map_or("not reached".into(), |s| format!("{s:.1}"))
}

fn row(task: &str, ours: &SeedRun, algo: &str, steps: u64, thread_settings: &[usize]) {
    for &t in thread_settings {
        match reference(algo, steps, t) {
            Ok(r) => println!(
                "| {task} | {steps} | {:.0} | {:.1} | {} | {} ({} thr) | {:.0} | {:.1} | {} | {:.1}× |",
                ours.steps_per_s,
                ours.final_return,
                seconds(ours.threshold_s),
                algo,
                r.threads,
                r.steps_per_s,
                r.final_return,
                seconds(r.threshold_s),
                ours.steps_per_s / r.steps_per_s
            ),
            Err(e) => println!("| {task} | {steps} | {:.0} | {:.1} | {} | {algo}: {e} | | | | |", ours.steps_per_s, ours.final_return, seconds(ours.threshold_s)),
        }
    }
}

fn main() {
    let threads: usize = std::env::var("GLIDEPATH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    glidepath_learner::set_threads(threads).expect("thread pool");
    println!("Glidepath with {threads} compute thread(s); seed 0; references: torch threads as listed (0 = default).\n");
    println!("| task | steps | Glidepath steps/s | Glidepath return | Glidepath s to threshold | reference | ref steps/s | ref return | ref s to threshold | steps/s ratio |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (ppo, expert) = run_ppo(0, false, 100_000, 475.0).expect("PPO training");
    row("PPO CartPole-v1", &ppo, "ppo", 100_000, &[1, 0]);
    let (td3, _) = run_td3(0, Td3Config::pendulum(), 20_000, -200.0).expect("TD3 training");
    row("TD3 Pendulum-v1", &td3, "td3", 20_000, &[1, 0]);
    let rppo = run_recurrent_ppo(0, 100_000, 450.0).expect("recurrent PPO training");
    row("Recurrent PPO CartPole-v1 no velocity", &rppo, "rppo", 100_000, &[0]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut state = expert.initial_state();
    let (demos, _) = demonstrations::record(&mut CartPole::new(), 10, 500, |o, _| expert.act(o, &mut state, false, true, &mut rng).expect("expert")).expect("demos");
    let (airl, _) = run_imitation(0, AdversarialConfig::cartpole(Adversary::Airl { state_only: false }), &demos, CartPole::new, 200_000, 450.0).expect("AIRL training");
    row("AIRL CartPole-v1", &airl, "airl", 200_000, &[0]);
}
