//! PPO with its actors on other hosts behind long links: the latency that broke paper
//! 002's lock-step set-up (§4.3: 60 ms between simulator and learner).
//!
//! `cargo bench -p glidepath-coordinator --bench latency` (root: it makes network
//! namespaces) — for each one-way delay (0, 60, 200 ms; jitter a sixth of it, Gaussian,
//! by `coordinator relay` in each actor's namespace, as this kernel has no `tc netem`)
//! runs the same job with two remote actors and prints steps/s, the share of rollouts
//! the learner took a version behind, what was lost, and the learning result:
//! - `cartpole`: rl-zoo's CartPole PPO, 40,960 steps, seeds 0–2: the best evaluation
//!   return (mean of 5 episodes);
//! - `ship-deck`: deploy/ship-deck-ppo.toml for `GLIDEPATH_LATENCY_STEPS` steps (default
//!   300,000), seed 0: its 8,192-step rollouts and 1,280-minibatch updates make the
//!   learner the bottleneck, which the links should not change.
//!
//! `GLIDEPATH_LATENCY_JOBS` (default `cartpole,ship-deck`) and `GLIDEPATH_LATENCY_MS`
//! (default `0,60,200`) choose; `GLIDEPATH_LATENCY_DIR` keeps the runs there (for
//! `coordinator eval --checkpoint DIR/ship-deck-0-60/run`), a temporary folder
//! otherwise. Both jobs use `max_policy_lag = 1`: an actor collects its next rollout
//! with the version it has while the new one travels.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use glidepath_proto::v1::JobStatus;
use prost::Message;

#[path = "../tests/common/netns.rs"]
#[allow(dead_code)]
mod netns;
use netns::{Hosts, delayed_link, in_ns, wait};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port")
}

/// One job's configuration for a coordinator at `host`.
fn job_config(job: &str, seed: u64, host: &str, grpc: u16, zenoh: u16, steps: u64) -> String {
    let service = format!(
        "[grpc]\ncoordinator = \"{host}:{grpc}\"\nreplay = \"127.0.0.1:{replay}\"\ntoken_file = \"token\"\n\n[transport]\nkind = \"zenoh\"\nendpoint = \"tcp/{host}:{zenoh}\"\n\n[actors]\ncount = 0\nenvs_per_actor = 4\n",
        replay = free_port()
    );
    match job {
        "cartpole" => format!(
            "[job]\nname = \"latency-cartpole\"\nseed = {seed}\ntotal_steps = 40960\n\n{service}\n[env]\nkind = \"cartpole\"\n\n[algorithm]\nkind = \"ppo\"\npreset = \"cartpole\"\nmax_policy_lag = 1\n\n[algorithm.set]\nn_envs = 8\n\n[evaluation]\nevery_steps = 8192\nepisodes = 5\n"
        ),
        _ => {
            let shipped = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/ship-deck-ppo.toml")).expect("deploy/ship-deck-ppo.toml");
            let mut t: toml::Table = shipped.parse().expect("the shipped job parses");
            let svc: toml::Table = service.parse().expect("service table");
            for key in ["grpc", "transport", "actors"] {
                t.insert(key.into(), svc[key].clone());
            }
            let j = t.get_mut("job").and_then(|v| v.as_table_mut()).expect("[job]");
            j.insert("name".into(), "latency-ship-deck".into());
            j.insert("seed".into(), toml::Value::Integer(seed as i64));
            j.insert("total_steps".into(), toml::Value::Integer(steps as i64));
            let a = t.get_mut("algorithm").and_then(|v| v.as_table_mut()).expect("[algorithm]");
            a.insert("max_policy_lag".into(), toml::Value::Integer(1));
            a.get_mut("set").and_then(|v| v.as_table_mut()).expect("[algorithm.set]").insert("n_envs".into(), toml::Value::Integer(8));
            toml::to_string(&t).expect("serialises")
        }
    }
}

struct Outcome {
    wall_s: f64,
    status: JobStatus,
    best_eval: f64,
}

fn run(job: &str, seed: u64, delay_ms: u32, steps: u64, dir: &Path) -> Result<Outcome, String> {
    let hosts = Hosts::create(2).ok_or("cannot create network namespaces (needs root and iproute2)")?;
    let host = hosts.coordinator_ip();
    let (grpc, zenoh) = (free_port(), free_port());
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("token"), "latency-bench-token\n").map_err(|e| e.to_string())?;
    let cfg = dir.join("run.in.toml");
    std::fs::write(&cfg, job_config(job, seed, &host, grpc, zenoh, steps)).map_err(|e| e.to_string())?;
    let run = dir.join("run");
    let started = Instant::now();
    let up_log = std::fs::File::create(dir.join("up.log")).map_err(|e| e.to_string())?;
    let mut up = in_ns(&hosts.coordinator, env!("CARGO_BIN_EXE_coordinator")).args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&run).stdout(Stdio::null()).stderr(up_log).spawn().map_err(|e| e.to_string())?;
    let mut relays: Vec<Child> = Vec::new();
    let mut actors: Vec<Child> = Vec::new();
    for (i, ns) in hosts.actors.iter().enumerate() {
        let (url, endpoint) = if delay_ms == 0 {
            (format!("http://{host}:{grpc}"), format!("tcp/{host}:{zenoh}"))
        } else {
            let (g, z) = (free_port(), free_port());
            relays.push(delayed_link(ns, g, &format!("{host}:{grpc}"), delay_ms, 2 * i as u32)?);
            relays.push(delayed_link(ns, z, &format!("{host}:{zenoh}"), delay_ms, 2 * i as u32 + 1)?);
            (format!("http://127.0.0.1:{g}"), format!("tcp/127.0.0.1:{z}"))
        };
        let log = std::fs::File::create(dir.join(format!("actor-{i}.log"))).map_err(|e| e.to_string())?;
        let actor = in_ns(ns, env!("CARGO_BIN_EXE_actor")).args(["--coordinator", &url, "--zenoh-endpoint", &endpoint]).arg("--token-file").arg(dir.join("token")).stdout(Stdio::null()).stderr(log).spawn().map_err(|e| e.to_string())?;
        actors.push(actor);
    }
    let finished = wait(&mut up, Duration::from_secs(3600));
    let wall_s = started.elapsed().as_secs_f64();
    for a in &mut actors {
        wait(a, Duration::from_secs(30));
    }
    for r in &mut relays {
        let _ = r.kill();
        let _ = r.wait();
    }
    if !finished.is_some_and(|s| s.success()) {
        return Err(format!("coordinator up: {finished:?}: {}", std::fs::read_to_string(dir.join("up.log")).unwrap_or_default().lines().last().unwrap_or("")));
    }
    let status = JobStatus::decode(std::fs::read(run.join("status.pb")).map_err(|e| e.to_string())?.as_slice()).map_err(|e| e.to_string())?;
    let csv = std::fs::read_to_string(run.join("evaluations.csv")).unwrap_or_default();
    // CartPole: the mean return; the ship deck: the success rate (the column after length).
    let column = if job == "cartpole" { 3 } else { 6 };
    let best_eval = csv.lines().skip(1).filter_map(|l| l.split(',').nth(column)?.parse::<f64>().ok()).fold(f64::NAN, f64::max);
    Ok(Outcome { wall_s, status, best_eval })
}

fn main() {
    let list = |var: &str, default: &str| std::env::var(var).unwrap_or_else(|_| default.into()).split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect::<Vec<_>>();
    let jobs = list("GLIDEPATH_LATENCY_JOBS", "cartpole,ship-deck");
    let delays: Vec<u32> = list("GLIDEPATH_LATENCY_MS", "0,60,200").iter().map(|d| d.parse().expect("delays in ms")).collect();
    let steps: u64 = std::env::var("GLIDEPATH_LATENCY_STEPS").ok().and_then(|v| v.parse().ok()).unwrap_or(300_000);
    let kept = std::env::var_os("GLIDEPATH_LATENCY_DIR").map(PathBuf::from);
    let root = kept.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("glidepath-latency-bench-{}", std::process::id())));
    println!("| job | seed | one-way delay | wall s | steps | steps/s | rollouts a version behind | lost or refused | best evaluation |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for job in &jobs {
        let seeds: &[u64] = if job == "cartpole" { &[0, 1, 2] } else { &[0] };
        for &seed in seeds {
            for &delay in &delays {
                let dir: PathBuf = root.join(format!("{job}-{seed}-{delay}"));
                match run(job, seed, delay, steps, &dir) {
                    Ok(o) => {
                        let a = o.status.accounting.unwrap_or_default();
                        let behind = 100.0 * a.consumed_behind as f64 / a.consumed.max(1) as f64;
                        println!(
                            "| {job} | {seed} | {delay} ms ± {} | {:.1} | {} | {:.0} | {behind:.1} % | {} of {} | {:.3} |",
                            delay / 6,
                            o.wall_s,
                            o.status.env_steps,
                            o.status.env_steps as f64 / o.wall_s,
                            a.dropped() + (a.produced - a.accounted().min(a.produced)),
                            a.produced,
                            o.best_eval
                        );
                    }
                    Err(e) => println!("| {job} | {seed} | {delay} ms | failed: {e} |||||"),
                }
            }
        }
    }
    if kept.is_none() {
        let _ = std::fs::remove_dir_all(&root);
    }
}
