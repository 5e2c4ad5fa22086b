//! `coordinator soak`: a whole job (`coordinator up`, the real product, as a child) on
//! two cores for a set time, with faults injected — an actor SIGKILLed every
//! `--kill-actor-every-s`, the learner SIGKILLed once half-way, with `--kill-replay` the
//! replay SIGKILLed once at three quarters — sampling the resident
//! memory of every process of the job, the throughput and the transition accounting.
//!
//! Verdict (issue 6): `glidepath_coordinator::soak`'s limits on memory, throughput and
//! accounting, and here: no process panicked and the job stopped cleanly. Writes
//! RUN_DIR/soak.csv (one row per sample and process) and RUN_DIR/soak-report.md.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use glidepath_coordinator::auth::Credentials;
use glidepath_coordinator::config::RunConfig;
use glidepath_coordinator::soak::{Sample, Windows, failures, memory_by_window, throughput_by_window, throughput_changes};
use glidepath_proto::v1::coordinator_client::CoordinatorClient;
use glidepath_proto::v1::{JobStatus, StatusRequest};
use prost::Message;
use rand::{Rng, SeedableRng};

pub struct SoakArgs {
    pub config: Option<PathBuf>,
    pub run_dir: PathBuf,
    pub duration_s: f64,
    pub warmup_s: f64,
    pub sample_every_s: f64,
    pub windows: usize,
    pub kill_actor_every_s: f64,
    pub kill_learner: bool,
    pub kill_replay: bool,
    pub cpus: Vec<usize>,
}


/// The processes of the job: `up` and every descendant, by role.
fn job_processes(up: u32) -> Vec<(i32, String)> {
    let mut parent: BTreeMap<i32, i32> = BTreeMap::new();
    let mut cmdline: BTreeMap<i32, String> = BTreeMap::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        // The command name may hold spaces and parentheses: fields follow the last ')'.
        let Some(ppid) = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse().ok()) else { continue };
        parent.insert(pid, ppid);
        cmdline.insert(pid, std::fs::read(entry.path().join("cmdline")).map(|c| String::from_utf8_lossy(&c).replace('\0', " ")).unwrap_or_default());
    }
    let descends = |mut pid: i32| {
        while let Some(&p) = parent.get(&pid) {
            if pid == up as i32 {
                return true;
            }
            pid = p;
        }
        pid == up as i32
    };
    parent
        .keys()
        .filter(|&&pid| descends(pid))
        .map(|&pid| {
            let cmd = &cmdline[&pid];
            let role = if pid == up as i32 {
                "coordinator"
            } else if cmd.contains(" learner ") {
                "learner"
            } else if cmd.contains(" replay-service ") {
                "replay"
            } else if cmd.contains("actor") {
                "actor"
            } else {
                "other"
            };
            (pid, role.to_owned())
        })
        .collect()
}

fn rss_kib(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn live_status(runtime: &tokio::runtime::Runtime, url: &str, credentials: &Credentials) -> Option<JobStatus> {
    runtime.block_on(async {
        let channel = credentials.endpoint(url).ok()?.connect().await.ok()?;
        let mut client = CoordinatorClient::with_interceptor(channel, credentials.clone());
        tokio::time::timeout(Duration::from_secs(2), client.status(StatusRequest {})).await.ok()?.ok().map(tonic::Response::into_inner)
    })
}

/// Bind this process (and so `up` and every child it starts) to `cpus`.
fn pin_to(cpus: &[usize]) -> Result<()> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET and sched_setaffinity only
    // read and write that local value.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error()).with_context(|| format!("binding to cores {cpus:?}"));
        }
    }
    Ok(())
}

fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) on a process of the job this command started.
    unsafe {
        libc::kill(pid, sig);
    }
}

pub fn soak(a: SoakArgs) -> Result<bool> {
    if !(a.duration_s > 0.0 && a.warmup_s >= 0.0 && a.warmup_s < a.duration_s && a.sample_every_s > 0.0 && a.windows >= 2 && a.kill_actor_every_s > 0.0) {
        bail!("need --duration-s > --warmup-s ≥ 0, --sample-every-s > 0, --windows ≥ 2, --kill-actor-every-s > 0");
    }
    if a.run_dir.join("job.json").exists() {
        bail!("{} already holds a job: a soak starts a fresh one", a.run_dir.display());
    }
    let config = match &a.config {
        Some(p) => RunConfig::load(p)?,
        None => RunConfig::glide_default()?,
    };
    let url = config.coordinator_url();
    let credentials = Credentials::from_env(config.grpc.token_file.as_deref())?.with_tls(crate::roles::client_tls(&config)?);
    pin_to(&a.cpus)?;
    std::fs::create_dir_all(&a.run_dir).with_context(|| format!("creating {}", a.run_dir.display()))?;
    let me = std::env::current_exe()?;
    let mut command = Command::new(&me);
    command.arg("up").arg("--run-dir").arg(&a.run_dir);
    if let Some(p) = &a.config {
        command.arg("--config").arg(p);
    }
    let log = std::fs::File::create(a.run_dir.join("soak-up.log"))?;
    let mut up: Child = command.stdin(Stdio::null()).stdout(log.try_clone()?).stderr(log).spawn().context("starting coordinator up")?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.job.seed);
    let started = Instant::now();
    let (mut samples, mut throughput): (Vec<Sample>, Vec<(f64, u64)>) = (Vec::new(), Vec::new());
    let (mut next_sample, mut next_kill) = (0.0, a.kill_actor_every_s);
    let (mut learner_killed, mut replay_killed) = (!a.kill_learner, !a.kill_replay);
    let mut faults = Vec::new();
    println!("soak: {} for {:.0} s on cores {:?} in {}", config.job.name, a.duration_s, a.cpus, a.run_dir.display());
    loop {
        std::thread::sleep(Duration::from_millis(200));
        let t = started.elapsed().as_secs_f64();
        if let Some(status) = up.try_wait()? {
            bail!("coordinator up ended on its own after {t:.0} s ({status}); see {}", a.run_dir.join("soak-up.log").display());
        }
        if t >= a.duration_s {
            break;
        }
        let procs = job_processes(up.id());
        if t >= next_sample {
            next_sample += a.sample_every_s;
            for (pid, role) in &procs {
                if let Some(rss) = rss_kib(*pid) {
                    samples.push(Sample { t, role: role.clone(), pid: *pid, rss_kib: rss });
                }
            }
            if let Some(s) = live_status(&runtime, &url, &credentials) {
                throughput.push((t, s.env_steps));
            }
        }
        if t >= next_kill {
            next_kill += a.kill_actor_every_s;
            let actors: Vec<i32> = procs.iter().filter(|p| p.1 == "actor").map(|p| p.0).collect();
            if !actors.is_empty() {
                let pid = actors[rng.random_range(0..actors.len())];
                signal(pid, libc::SIGKILL);
                faults.push(format!("{t:.0} s: SIGKILL actor {pid}"));
            }
        }
        if !learner_killed && t >= a.duration_s / 2.0 {
            if let Some((pid, _)) = procs.iter().find(|p| p.1 == "learner") {
                signal(*pid, libc::SIGKILL);
                faults.push(format!("{t:.0} s: SIGKILL learner {pid}"));
                learner_killed = true;
            }
        }
        if !replay_killed && t >= 0.75 * a.duration_s {
            if let Some((pid, _)) = procs.iter().find(|p| p.1 == "replay") {
                signal(*pid, libc::SIGKILL);
                faults.push(format!("{t:.0} s: SIGKILL replay {pid}"));
                replay_killed = true;
            }
        }
    }
    signal(up.id() as i32, libc::SIGINT);
    let deadline = Instant::now() + Duration::from_secs(90);
    let exit = loop {
        if let Some(s) = up.try_wait()? {
            break Some(s);
        }
        if Instant::now() > deadline {
            let _ = up.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    std::thread::sleep(Duration::from_secs(1));
    let dir = a.run_dir.display();
    let lingering = processes_naming(&[&format!("up --run-dir {dir}"), &format!("learner --run-dir {dir}"), &format!("replay --run-dir {dir}"), &format!("--coordinator {url}")]);
    let status = JobStatus::decode(std::fs::read(a.run_dir.join("status.pb")).context("the job's last status.pb")?.as_slice())?;
    report(&a, &config, &samples, &throughput, &faults, exit, lingering, &status)
}

/// Judge the soak and write its files; true when it passed.
#[allow(clippy::too_many_arguments)]
fn report(a: &SoakArgs, config: &RunConfig, samples: &[Sample], throughput: &[(f64, u64)], faults: &[String], exit: Option<std::process::ExitStatus>, lingering: usize, status: &JobStatus) -> Result<bool> {
    let mut csv = String::from("t_s,role,pid,rss_kib\n");
    for s in samples {
        let _ = writeln!(csv, "{:.1},{},{},{}", s.t, s.role, s.pid, s.rss_kib);
    }
    std::fs::write(a.run_dir.join("soak.csv"), csv)?;
    let windows = Windows { warmup_s: a.warmup_s, duration_s: a.duration_s, count: a.windows };
    let span = windows.span_s();
    let mut text = format!(
        "# Soak of {} ({:.0} s on cores {:?}, warm-up {:.0} s, {} windows of {:.0} s)\n\nCommand: `coordinator soak --duration-s {} --warmup-s {} --windows {} --kill-actor-every-s {}{}{} {}--run-dir {}`\n\n",
        config.job.name, a.duration_s, a.cpus, a.warmup_s, a.windows, span, a.duration_s, a.warmup_s, a.windows, a.kill_actor_every_s,
        if a.kill_learner { "" } else { " --no-learner-kill" },
        if a.kill_replay { " --kill-replay" } else { "" },
        a.config.as_ref().map_or(String::new(), |c| format!("--config {} ", c.display())), a.run_dir.display()
    );
    text += "## Resident memory (MiB) by window\n\n| role |";
    for w in 0..a.windows {
        let _ = write!(text, " w{w} |");
    }
    text += " growth first → last |\n|---|";
    text += &"---|".repeat(a.windows + 1);
    text += "\n";
    let memory = memory_by_window(samples, &windows);
    for m in &memory {
        let _ = write!(text, "| {} |", m.role);
        for mean in &m.mean_mib {
            let _ = write!(text, " {} |", mean.map_or("—".into(), |m| format!("{m:.1}")));
        }
        let _ = writeln!(text, " {} |", m.growth.map_or("—".into(), |g| format!("{:+.1} %", 100.0 * g)));
    }
    text += "\n## Throughput (environment steps/s) by window\n\n| window | steps/s | change from the previous |\n|---|---|---|\n";
    let rates = throughput_by_window(throughput, &windows);
    for (w, (rate, change)) in rates.iter().zip(throughput_changes(&rates)).enumerate() {
        let _ = writeln!(text, "| w{w} | {} | {} |", rate.map_or("—".into(), |r| format!("{r:.0}")), change.map_or("—".into(), |c| format!("{:+.1} %", 100.0 * c)));
    }
    let mut failures = failures(&memory, &rates, &status.accounting.unwrap_or_default());
    let acc = status.accounting.unwrap_or_default();
    let r = status.restarts.unwrap_or_default();
    let _ = write!(
        text,
        "\n## Faults injected\n\n{}\n\nRestarts seen by the coordinator: actors {}, learner {}, replay {}.\n\n## Final accounting\n\nproduced {}, consumed {}, buffered {}, dropped: stale {}, overflow {}, actor died {}, malformed {}, replay restart {}, undelivered {}; unaccounted {}.\n\n",
        faults.iter().map(|f| format!("- {f}")).collect::<Vec<_>>().join("\n"), r.actors, r.learner, r.replay, acc.produced, acc.consumed, acc.buffered, acc.dropped_stale, acc.dropped_overflow, acc.dropped_actor_died, acc.dropped_malformed, acc.dropped_replay_restart, acc.dropped_undelivered, acc.in_flight()
    );
    let panics = panicked_logs(&a.run_dir.join("logs"))?;
    if !panics.is_empty() {
        failures.push(format!("a process panicked: {}", panics.join(", ")));
    }
    if !exit.is_some_and(|s| s.success()) {
        failures.push(format!("coordinator up did not stop cleanly after Ctrl-C ({exit:?})"));
    }
    if lingering > 0 {
        failures.push(format!("{lingering} processes of the job outlived it"));
    }
    let passed = failures.is_empty();
    text += &if passed { "**Verdict: passed.**\n".to_owned() } else { format!("**Verdict: FAILED** — {}.\n", failures.join("; ")) };
    std::fs::write(a.run_dir.join("soak-report.md"), &text)?;
    print!("{text}");
    Ok(passed)
}

/// Processes other than this one whose command line contains any of `needles`: after
/// `up` is gone its children would be re-parented, so they are found by what they run.
fn processes_naming(needles: &[&str]) -> usize {
    let me = std::process::id().to_string();
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy() != me.as_str())
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .filter(|c| {
            let cmd = String::from_utf8_lossy(c).replace('\0', " ");
            needles.iter().any(|n| cmd.contains(n))
        })
        .count()
}

/// Log files of the job that show a panic.
fn panicked_logs(logs: &Path) -> Result<Vec<String>> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(logs).with_context(|| format!("reading {}", logs.display()))?.flatten() {
        if std::fs::read_to_string(entry.path()).is_ok_and(|t| t.contains("panicked at")) {
            found.push(entry.file_name().to_string_lossy().into_owned());
        }
    }
    Ok(found)
}
