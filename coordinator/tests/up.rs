//! `coordinator up` as a user runs it: separate replay, learner and actor processes on
//! this host, over each transport. A short TD3 Pendulum job with a two-phase curriculum
//! must end at its step budget with every transition accounted for, the policy version
//! advanced in the actors, the curriculum stepped (and stamped on checkpoints), metrics
//! written, and no process of the job left running.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use glidepath_coordinator::store::CheckpointStore;
use glidepath_proto::v1::JobStatus;
use prost::Message;

mod common;
use common::free_port;

fn run_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("glidepath-up-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A small Pendulum job: 2 actors × 2 environments, small networks, early start.
fn config(dir: &Path, transport: &str, total_steps: u64) -> PathBuf {
    config_with(
        dir,
        transport,
        total_steps,
        r#"
[actors]
count = 2
envs_per_actor = 2
batch_len = 64

[env]
kind = "pendulum"

[algorithm]
kind = "td3"
preset = "pendulum"
publish_every = 50

[algorithm.set]
learning_starts = 400
buffer_size = 20000
actor_hidden = [64, 64]
critic_hidden = [64, 64]

[curriculum]
window = 4

[[curriculum.phases]]
name = "first"
settings = {}
advance = { mean_return_above = -100000.0 }

[[curriculum.phases]]
name = "second"
settings = {}
"#,
    )
}

/// A PPO CartPole job: 2 actors × 4 environments, rl-zoo's CartPole hyper-parameters
/// (8 environments per update), synchronous.
fn ppo_config(dir: &Path, transport: &str, total_steps: u64) -> PathBuf {
    config_with(
        dir,
        transport,
        total_steps,
        r#"
[actors]
count = 2
envs_per_actor = 4

[env]
kind = "cartpole"

[algorithm]
kind = "ppo"
preset = "cartpole"
"#,
    )
}

/// Ten episodes of a CartPole expert, saved at `path`: the linear rule of tests/service.rs,
/// push right when 0.05x + 0.1ẋ + θ + 0.5θ̇ > 0.
fn cartpole_expert(path: &Path) {
    let (demos, _) = glidepath_learner::demonstrations::record(&mut glidepath_actor::env::CartPole::new(), 10, 500, |o, _| vec![if 0.05 * o[0] + 0.1 * o[1] + o[2] + 0.5 * o[3] > 0.0 { 1.0 } else { 0.0 }]).expect("record");
    std::fs::create_dir_all(path.parent().expect("parent")).expect("tmp");
    demos.save(path).expect("save");
}

/// The job's name, ports and transport, then `body` (actors, env, algorithm, curriculum).
fn config_with(dir: &Path, transport: &str, total_steps: u64, body: &str) -> PathBuf {
    let transport = match transport {
        "zenoh" => format!("kind = \"zenoh\"\nendpoint = \"tcp/127.0.0.1:{}\"", free_port()),
        _ => "kind = \"iceoryx2\"".to_owned(),
    };
    let text = format!(
        r#"
[job]
name = "up-test-{pid}-{port}"
seed = 1
total_steps = {total_steps}

[grpc]
coordinator = "127.0.0.1:{coord}"
replay = "127.0.0.1:{replay}"

[transport]
{transport}
{body}"#,
        pid = std::process::id(),
        port = free_port(),
        coord = free_port(),
        replay = free_port(),
    );
    std::fs::create_dir_all(dir.parent().expect("parent")).expect("tmp");
    let path = dir.with_extension("toml");
    std::fs::write(&path, text).expect("config");
    path
}

/// A `coordinator up` the test started: killed if the test fails before it ends (its
/// children follow it by the parent-death signal), so a failed test leaves no job running.
struct RunningJob(std::process::Child);

impl Drop for RunningJob {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl std::ops::Deref for RunningJob {
    type Target = std::process::Child;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for RunningJob {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

fn coordinator() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coordinator"))
}

fn show(out: &Output) -> String {
    format!("stdout:\n{}\nstderr:\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// Processes whose command line names the job's run directory (replay, learner) or its
/// coordinator's address (learner, actors); none may outlive `coordinator up`.
fn processes_of(dir: &Path, url: &str) -> Vec<String> {
    let mut found = Vec::new();
    let dir = dir.display().to_string();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(cmd) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if cmd.contains(&dir) || cmd.contains(url) {
            found.push(format!("{}: {cmd}", entry.file_name().to_string_lossy()));
        }
    }
    found
}

fn coordinator_url(config: &Path) -> String {
    let text = std::fs::read_to_string(config).expect("config");
    let line = text.lines().find(|l| l.starts_with("coordinator = ")).expect("grpc line");
    line.trim_start_matches("coordinator = ").trim_matches('"').to_owned()
}

fn status_of(dir: &Path) -> JobStatus {
    JobStatus::decode(std::fs::read(dir.join("status.pb")).expect("status.pb").as_slice()).expect("status")
}

/// The learner's diagnostics (`train.csv`): its column names after wall time and step,
/// and its rows.
fn train_csv(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let csv = std::fs::read_to_string(dir.join("train.csv")).expect("train.csv");
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().expect("a header").split(',').map(str::to_owned).collect();
    assert_eq!(header[..2], ["wall_time_s", "env_step"], "{csv}");
    let rows = lines.map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect()).collect();
    (header[2..].to_vec(), rows)
}

/// The column `name` of the learner's diagnostics.
fn train_column(dir: &Path, name: &str) -> Vec<f64> {
    let (names, rows) = train_csv(dir);
    let i = names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no {name} among {names:?}"));
    rows.iter().map(|r| r[2 + i]).collect()
}

fn job_runs_to_its_budget(transport: &str) {
    let dir = run_dir(transport);
    let cfg = config(&dir, transport, 3000);
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("coordinator up");
    assert!(out.status.success(), "{transport}: coordinator up failed\n{}", show(&out));
    let s = status_of(&dir);
    assert!(s.finished && s.finish_reason.contains("step budget"), "{transport}: {s:?}");
    assert!(s.env_steps >= 3000, "{transport}: {s:?}");
    let a = s.accounting.expect("accounting");
    // Every transition produced is consumed, buffered or dropped with a reason.
    let accounted = a.accounted();
    assert_eq!(a.produced, s.env_steps, "{transport}: {a:?}");
    assert_eq!(accounted, a.produced, "{transport}: unaccounted transitions: {a:?}");
    assert_eq!(a.dropped_malformed + a.dropped_actor_died + a.dropped_replay_restart + a.dropped_undelivered, 0, "{transport}: {a:?}");
    // The learner trained and published; the curriculum advanced once.
    assert!(s.learner_updates > 500 && s.policy_version >= 5, "{transport}: {s:?}");
    assert_eq!(s.curriculum.as_ref().map(|c| c.phase), Some(1), "{transport}: {s:?}");
    assert_eq!(s.curriculum_history_steps.len(), 2, "{transport}: {s:?}");
    // Checkpoints: the latest carries the curriculum in its metadata.
    let store = CheckpointStore::open(&dir.join("checkpoints"), 5).expect("store");
    let latest = store.latest().expect("a checkpoint").version;
    let policy = store.load(latest).expect("loads");
    assert_eq!(policy.meta.curriculum.as_ref().map(|c| c.phase), Some(1), "{transport}");
    // Versions are scored from the episodes acted with them; the best is kept on disk
    // beside the last five, and known again after reopening.
    let best = store.best().expect("a scored version");
    assert!(store.versions().contains(&best) && store.load(best).is_ok(), "{transport}: best {best} kept");
    // Actors acted with versions the learner published (they report theirs in heartbeats
    // and log the last): the actors' logs show they stopped cleanly.
    for i in 0..2 {
        let log = std::fs::read_to_string(dir.join("logs").join(format!("actor-{i}.log"))).expect("actor log");
        assert!(log.contains("stopped after"), "{transport}: actor {i} log:\n{log}");
    }
    // Metrics: CSV rows and a TensorBoard event file.
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).expect("metrics.csv");
    assert!(csv.lines().count() >= 2 && csv.starts_with("wall_time_s,env_step,steps_per_second"), "{csv}");
    // The job's and the learner's event files.
    assert!(std::fs::read_dir(dir.join("tensorboard")).expect("tensorboard").count() == 2);
    // The learner's diagnostics under SB3's names: the critic's loss and Q estimate, the
    // actor's loss once it has been stepped, the gradient steps counting up to the last.
    let (names, _) = train_csv(&dir);
    assert_eq!(names, ["train/critic_loss", "train/actor_loss", "train/mean_q", "train/n_updates", "train/learning_rate", "train/replay_ratio"], "{transport}");
    let updates = train_column(&dir, "train/n_updates");
    assert!(updates.len() >= 2 && updates.windows(2).all(|w| w[0] < w[1]) && *updates.last().expect("a row") <= s.learner_updates as f64, "{transport}: {updates:?}");
    assert!(train_column(&dir, "train/critic_loss").iter().all(|v| v.is_finite() && *v >= 0.0), "{transport}");
    assert!(train_column(&dir, "train/actor_loss").last().is_some_and(|v| v.is_finite()), "{transport}");
    // Nothing of the job is left running.
    let url = coordinator_url(&cfg);
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "{transport}: processes left running: {left:?}");
    // The finished job's directory is not started over by accident.
    let again = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("second up");
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--resume"), "{}", show(&again));
    // `coordinator status` reads the stopped job's last status.
    let st = coordinator().args(["status", "--coordinator", &format!("http://{url}"), "--run-dir"]).arg(&dir).output().expect("status");
    let text = String::from_utf8_lossy(&st.stdout);
    assert!(st.status.success() && text.contains("finished (step budget reached)") && text.contains(&format!("produced {}", a.produced)), "{}", show(&st));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two jobs of one name side by side on one host (two seeds of a preset): each replay
/// hears only its own job's actors, so each job's ledger balances on its own.
#[test]
fn two_jobs_of_one_name_on_one_host_never_see_each_others_frames() {
    let dirs = [run_dir("twin-a"), run_dir("twin-b")];
    let cfgs: Vec<PathBuf> = dirs.iter().map(|d| config(d, "iceoryx2", 3000)).collect();
    let name = |text: &str| text.lines().find(|l| l.starts_with("name = ")).expect("name line").to_owned();
    let first = std::fs::read_to_string(&cfgs[0]).expect("cfg");
    let second = std::fs::read_to_string(&cfgs[1]).expect("cfg");
    std::fs::write(&cfgs[1], second.replace(&name(&second), &name(&first))).expect("cfg");
    let jobs: Vec<_> = cfgs
        .iter()
        .zip(&dirs)
        .map(|(cfg, dir)| RunningJob(coordinator().args(["up", "--config"]).arg(cfg).arg("--run-dir").arg(dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().expect("up")))
        .collect();
    for (mut job, dir) in jobs.into_iter().zip(&dirs) {
        assert!(job.wait().expect("up exits").success(), "{}", dir.display());
        let s = status_of(dir);
        let a = s.accounting.expect("accounting");
        assert_eq!((a.produced, a.accounted()), (s.env_steps, s.env_steps), "{}: another job's frames reached this replay: {a:?}", dir.display());
    }
    let instances: Vec<String> = dirs.iter().map(|d| std::fs::read_to_string(d.join("run.toml")).expect("run.toml").lines().find(|l| l.starts_with("instance = ")).expect("an instance").to_owned()).collect();
    assert_ne!(instances[0], instances[1]);
    for dir in &dirs {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn up_over_iceoryx2_runs_to_its_budget_with_every_transition_accounted() {
    job_runs_to_its_budget("iceoryx2");
}

#[test]
fn up_over_zenoh_runs_to_its_budget_with_every_transition_accounted() {
    job_runs_to_its_budget("zenoh");
}

/// PPO through the service: synchronous rollouts from two actor processes, the policy
/// version advancing in the actors, every transition accounted for. `recurrent`: recurrent
/// PPO on CartPole without velocities (LSTM states travel with each rollout).
fn ppo_job_runs_to_its_budget(transport: &str, recurrent: bool) {
    let dir = run_dir(&format!("ppo-{transport}-{recurrent}"));
    let cfg = ppo_config(&dir, transport, 8192);
    // Scored on evaluation episodes of their own (SB3's EvalCallback).
    let text = std::fs::read_to_string(&cfg).expect("cfg") + "\n[evaluation]\nevery_steps = 2048\nepisodes = 3\n";
    std::fs::write(&cfg, text).expect("write");
    if recurrent {
        let text = std::fs::read_to_string(&cfg).expect("cfg").replace("kind = \"cartpole\"", "kind = \"cartpole_no_velocity\"").replace(
            "kind = \"ppo\"\npreset = \"cartpole\"",
            "kind = \"recurrent_ppo\"\npreset = \"cartpole_no_velocity\"",
        );
        std::fs::write(&cfg, text).expect("write");
    }
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("coordinator up");
    assert!(out.status.success(), "{transport}: coordinator up failed\n{}", show(&out));
    let s = status_of(&dir);
    assert!(s.finished && s.finish_reason.contains("step budget") && s.env_steps >= 8192, "{transport}: {s:?}");
    let a = s.accounting.expect("accounting");
    let accounted = a.accounted();
    assert_eq!((a.produced, accounted), (s.env_steps, s.env_steps), "{transport}: {a:?}");
    assert_eq!(a.dropped_malformed + a.dropped_actor_died + a.dropped_overflow + a.dropped_replay_restart + a.dropped_undelivered, 0, "{transport}: {a:?}");
    // 8192 steps are 32 updates of 256; the first rollouts wait for both actors to start.
    assert!(s.learner_updates >= 20 && s.policy_version >= 20, "{transport}: {s:?}");
    // Each actor ended on a version the learner published late in the job.
    for i in 0..2 {
        let log = std::fs::read_to_string(dir.join("logs").join(format!("actor-{i}.log"))).expect("actor log");
        let version: u64 = log
            .lines()
            .find_map(|l| l.split("with policy version ").nth(1))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("{transport}: actor {i} did not stop cleanly:\n{log}"));
        assert!(version + 5 >= s.policy_version, "{transport}: actor {i} ended on version {version}, the learner's is {}", s.policy_version);
    }
    let store = CheckpointStore::open(&dir.join("checkpoints"), 5).expect("store");
    let latest = store.load(store.latest().expect("a checkpoint").version).expect("loads");
    assert_eq!(latest.meta.algorithm, if recurrent { "recurrent_ppo" } else { "ppo" });
    // The learner's diagnostics, a row for each report that followed an update (at most
    // one a second, so a job of a few seconds has a few): SB3's PPO figures,
    // entropy_loss being −entropy (positive for two actions in play).
    let updates = train_column(&dir, "train/n_updates");
    assert!(updates.len() >= 2 && updates.windows(2).all(|w| w[0] < w[1]), "{transport}: {updates:?}");
    for name in ["train/approx_kl", "train/clip_fraction", "train/explained_variance", "train/policy_gradient_loss", "train/value_loss", "train/learning_rate", "train/gamma", "train/ent_coef"] {
        assert!(train_column(&dir, name).iter().all(|v| v.is_finite()), "{transport}: {name}");
    }
    assert!(train_column(&dir, "train/entropy_loss").iter().all(|v| *v < 0.0), "{transport}");
    assert!(train_column(&dir, "train/clip_fraction").iter().all(|v| (0.0..=1.0).contains(v)), "{transport}");
    // The evaluation curve: a row per evaluation (version, mean return, std, length,
    // success), at least two in 8192 steps; the best stored version is the evaluated
    // version with the highest mean return, kept however many versions came after it.
    let csv = std::fs::read_to_string(dir.join("evaluations.csv")).expect("evaluations.csv");
    let rows: Vec<Vec<f64>> = csv.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect()).collect();
    assert!(csv.starts_with("wall_time_s,env_step,eval/policy_version,eval/mean_reward,") && rows.len() >= 2, "{transport}: {csv}");
    assert!(rows.iter().all(|r| r[3] >= 8.0 && r[3] == r[5] && r[6].is_nan()), "{transport}: CartPole's return is its length, and it has no outcome: {csv}");
    let best = rows.iter().max_by(|a, b| a[3].total_cmp(&b[3])).expect("a row");
    let best_version = store.best().expect("a best version");
    assert_eq!(rows.iter().find(|r| r[2] == best_version as f64).map(|r| r[3]), Some(best[3]), "{transport}: best is v{best_version}: {csv}");
    assert!(store.load(best_version).is_ok());
    let left = processes_of(&dir, &coordinator_url(&cfg));
    assert!(left.is_empty(), "{transport}: processes left running: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ppo_up_over_iceoryx2_runs_to_its_budget() {
    ppo_job_runs_to_its_budget("iceoryx2", false);
}

#[test]
fn recurrent_ppo_up_over_zenoh_runs_to_its_budget() {
    ppo_job_runs_to_its_budget("zenoh", true);
}

#[test]
fn ppo_up_over_zenoh_runs_to_its_budget() {
    ppo_job_runs_to_its_budget("zenoh", false);
}

/// GAIL through the processes: the replay process loads the demonstrations named in the
/// run configuration and serves them to the learner, which trains on the discriminator's
/// reward. Demonstrations that do not fit the environment are refused before anything
/// starts.
#[test]
fn gail_up_loads_demonstrations_in_the_replay_and_trains_on_them() {
    use glidepath_actor::env::Pendulum;
    use glidepath_learner::demonstrations;
    let dir = run_dir("gail");
    std::fs::create_dir_all(dir.parent().expect("parent")).expect("tmp");
    let expert = dir.with_extension("expert.mcap");
    cartpole_expert(&expert);
    let imitation = format!("\n[algorithm.imitation]\nadversary = \"gail\"\npreset = \"cartpole\"\ndemonstrations = \"{}\"\n", expert.display());
    let cfg = ppo_config(&dir, "iceoryx2", 8192);
    let text = std::fs::read_to_string(&cfg).expect("cfg") + &imitation;

    let wrong = dir.with_extension("pendulum.mcap");
    let (pendulum, _) = demonstrations::record(&mut Pendulum::new(), 1, 0, |_, _| vec![0.0]).expect("record");
    pendulum.save(&wrong).expect("save");
    std::fs::write(&cfg, text.replace(&expert.display().to_string(), &wrong.display().to_string())).expect("write");
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("up");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("algorithm.imitation.demonstrations") && err.contains("3/1"), "{}", show(&out));
    assert!(!dir.exists(), "a run directory was created for refused demonstrations");

    std::fs::write(&cfg, text).expect("write");
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("coordinator up");
    assert!(out.status.success(), "coordinator up failed\n{}", show(&out));
    let s = status_of(&dir);
    assert!(s.finished && s.env_steps >= 8192 && s.learner_updates >= 20, "{s:?}");
    let log = |name: &str| std::fs::read_to_string(dir.join("logs").join(name)).expect("log");
    assert!(log("replay.log").contains("5000 expert transitions (10 episodes)"), "{}", log("replay.log"));
    assert!(log("learner.log").contains("gail discriminator on 5000 expert transitions"), "{}", log("learner.log"));
    // The discriminator's round beside PPO's figures, under `imitation`'s names.
    let (names, rows) = train_csv(&dir);
    assert!(names.ends_with(&["disc/disc_loss", "disc/disc_acc_expert", "disc/disc_acc_gen", "disc/mean_learned_reward"].map(String::from)) && rows.len() >= 2, "{names:?}");
    assert!(train_column(&dir, "disc/disc_loss").iter().all(|v| v.is_finite() && *v > 0.0));
    for name in ["disc/disc_acc_expert", "disc/disc_acc_gen"] {
        assert!(train_column(&dir, name).iter().all(|v| (0.0..=1.0).contains(v)), "{name}");
    }
    let left = processes_of(&dir, &coordinator_url(&cfg));
    assert!(left.is_empty(), "processes left running: {left:?}");
    for f in [&dir, &expert, &wrong] {
        let _ = std::fs::remove_dir_all(f).or_else(|_| std::fs::remove_file(f));
    }
}

#[test]
fn ctrl_c_stops_everything_a_busy_run_dir_is_refused_and_resume_continues() {
    let dir = run_dir("interrupt");
    let cfg = config(&dir, "iceoryx2", 6000);
    let mut up = RunningJob(coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().expect("up"));
    // Wait until the job trains (a status file with learner updates).
    let deadline = Instant::now() + Duration::from_secs(120);
    while Instant::now() < deadline && !(dir.join("status.pb").exists() && status_of(&dir).learner_updates > 0) {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(status_of(&dir).learner_updates > 0, "the job never trained");
    let busy = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("second up");
    assert!(!busy.status.success() && String::from_utf8_lossy(&busy.stderr).contains("in use"), "{}", show(&busy));
    // SAFETY: SIGINT to the coordinator we started, as a terminal's Ctrl-C would send.
    unsafe {
        libc::kill(up.id() as i32, libc::SIGINT);
    }
    let status = up.wait().expect("up exits");
    assert!(status.success(), "coordinator up after Ctrl-C: {status}");
    let s = status_of(&dir);
    assert!(s.finish_reason.contains("interrupted"), "{s:?}");
    let a = s.accounting.expect("accounting");
    let accounted = a.accounted();
    assert_eq!(accounted, a.produced, "{a:?}");
    let left = processes_of(&dir, &coordinator_url(&cfg));
    assert!(left.is_empty(), "processes left running: {left:?}");
    assert!(s.env_steps < 6000, "interrupted before the budget: {s:?}");
    // --resume continues the job from its run directory to the budget: counters and the
    // curriculum carry on, policy versions keep increasing.
    let resumed = coordinator().args(["up", "--resume"]).arg(&dir).output().expect("resume");
    assert!(resumed.status.success(), "{}", show(&resumed));
    let r = status_of(&dir);
    assert!(r.finish_reason.contains("step budget") && r.env_steps >= 6000, "{r:?}");
    assert!(r.policy_version > s.policy_version, "versions continue: {} after {}", r.policy_version, s.policy_version);
    // The learner continued from its saved state (networks, Adam, counters), not afresh.
    let log = std::fs::read_to_string(dir.join("logs").join("learner.log")).expect("learner log");
    assert!(log.contains("learner: restored from"), "{log}");
    assert!(r.learner_updates > s.learner_updates, "gradient steps continue: {} after {}", r.learner_updates, s.learner_updates);
    assert!(r.curriculum.as_ref().map_or(0, |c| c.phase) >= s.curriculum.as_ref().map_or(0, |c| c.phase), "{r:?}");
    assert!(r.curriculum_history_steps.starts_with(&s.curriculum_history_steps), "history kept: {:?} then {:?}", s.curriculum_history_steps, r.curriculum_history_steps);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C while an actor hangs (SIGSTOP) waits for it up to the stop's grace (20 s); a
/// second Ctrl-C stops everything at once, the hung actor included, and the status says
/// the job was interrupted.
#[test]
fn a_second_ctrl_c_stops_a_job_with_a_hung_actor_at_once() {
    let dir = run_dir("interrupt-twice");
    let cfg = config(&dir, "iceoryx2", 10_000_000);
    let url = coordinator_url(&cfg);
    let mut up = RunningJob(coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().expect("up"));
    let minute = Duration::from_secs(60);
    wait_for(&url, "the job to train", minute, |s| s.learner_updates > 0 && s.actors_alive == 2);
    signal(actor_pids(&dir, &url)[0], libc::SIGSTOP);
    signal(up.id() as i32, libc::SIGINT);
    // The orderly stop now waits for the hung actor's last heartbeat.
    std::thread::sleep(Duration::from_secs(2));
    assert!(matches!(up.0.try_wait(), Ok(None)), "the stop did not wait for the hung actor");
    let second = Instant::now();
    signal(up.id() as i32, libc::SIGINT);
    let status = up.wait().expect("up exits");
    let took = second.elapsed();
    let mut err = String::new();
    use std::io::Read;
    up.stderr.take().expect("stderr").read_to_string(&mut err).expect("stderr");
    assert!(status.success(), "coordinator up: {status}\n{err}");
    // SIGTERM and SIGKILL after 2 s for the hung actor, the learner's state save: well
    // under the 20 s the first Ctrl-C would have waited.
    assert!(took < Duration::from_secs(12), "the second Ctrl-C took {took:?} to stop the job\n{err}");
    assert!(err.contains("second Ctrl-C"), "{err}");
    assert!(status_of(&dir).finish_reason.contains("interrupted"), "{:?}", status_of(&dir));
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "processes left running: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_config_keys_are_refused_before_anything_starts() {
    let dir = run_dir("badkey");
    let cfg = config(&dir, "iceoryx2", 1000);
    let text = std::fs::read_to_string(&cfg).expect("cfg").replace("[actors]", "[actors]\nthreads = 4");
    std::fs::write(&cfg, text).expect("write");
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("up");
    assert!(!out.status.success(), "{}", show(&out));
    assert!(String::from_utf8_lossy(&out.stderr).contains("threads"), "{}", show(&out));
    assert!(!dir.exists(), "a run directory was created for a refused configuration");
}

/// A curriculum phase an actor could not apply (issue 26's case: a negative spawn radius
/// in a copy of deploy/glide-ppo.toml) is refused before anything starts, naming the
/// phase and the setting, where actors used to fail on it and restart for ever.
#[test]
fn an_invalid_curriculum_phase_is_refused_before_anything_starts() {
    let dir = run_dir("badphase");
    std::fs::create_dir_all(dir.parent().expect("parent")).expect("tmp");
    let cfg = dir.with_extension("toml");
    let text = include_str!("../../deploy/glide-ppo.toml").replace("settings = { spawn_radius_km = 1.0 }", "settings = { spawn_radius_km = -0.5 }");
    std::fs::write(&cfg, text).expect("write");
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("up");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("curriculum.phases[1]") && err.contains("spawn 1 km") && err.contains("spawn_radius_km"), "{}", show(&out));
    assert!(!dir.exists(), "a run directory was created for a refused configuration");
}

#[test]
fn glide_job_with_the_paper_curriculum_then_eval_beside_the_baseline() {
    let dir = run_dir("glide");
    let cfg = dir.with_extension("toml");
    std::fs::create_dir_all(dir.parent().expect("parent")).expect("tmp");
    let text = format!(
        r#"
[job]
name = "glide-test-{pid}"
total_steps = 3000

[grpc]
coordinator = "127.0.0.1:{coord}"
replay = "127.0.0.1:{replay}"

[actors]
count = 2
envs_per_actor = 2
batch_len = 64

[env]
kind = "glide"

[algorithm]
kind = "td3"
preset = "paper_004"
publish_every = 100

[algorithm.set]
learning_starts = 500
actor_hidden = [32, 32]
critic_hidden = [32, 32]

[curriculum]
preset = "paper_004"
"#,
        pid = std::process::id(),
        coord = free_port(),
        replay = free_port()
    );
    std::fs::write(&cfg, text).expect("config");
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("up");
    assert!(out.status.success(), "{}", show(&out));
    let s = status_of(&dir);
    assert_eq!(s.curriculum.as_ref().map(|c| c.settings.get("spawn_radius_km").copied()), Some(Some(0.5)), "{s:?}");
    let report = dir.join("eval");
    let ev = coordinator().args(["eval", "--checkpoint"]).arg(&dir).args(["--episodes", "6", "--seeds", "3", "--record", "1", "--out"]).arg(&report).output().expect("eval");
    let text = String::from_utf8_lossy(&ev.stdout);
    assert!(ev.status.success(), "{}", show(&ev));
    let at_target = text.lines().find(|l| l.starts_with("| At-target")).expect("at-target row");
    // The baseline's column: "| At-target (%) | agent | baseline |".
    let baseline: f64 = at_target.split('|').nth(3).and_then(|c| c.split('±').next()).and_then(|v| v.trim().parse().ok()).expect("baseline number");
    assert!(baseline >= 50.0, "the Dubins baseline reaches the target at full difficulty: {text}");
    for f in ["agent.mcap", "baseline.mcap", "top_view.png", "altitude.png", "success_vs_distance.png"] {
        assert!(std::fs::metadata(report.join(f)).is_ok_and(|m| m.len() > 1000), "{f} missing or empty");
    }
    // The recorded agent episode re-simulates bit for bit; other files are named errors.
    let replayed = coordinator().arg("replay").arg(report.join("agent.mcap")).args(["--episode", "0"]).output().expect("replay");
    assert!(replayed.status.success() && String::from_utf8_lossy(&replayed.stdout).contains("identical bit for bit"), "{}", show(&replayed));
    let missing = coordinator().arg("replay").arg(report.join("agent.mcap")).args(["--episode", "5"]).output().expect("replay");
    assert!(!missing.status.success() && String::from_utf8_lossy(&missing.stderr).contains("no episode 5"), "{}", show(&missing));
    let not_mcap = coordinator().arg("replay").arg(&cfg).output().expect("replay");
    assert!(!not_mcap.status.success() && String::from_utf8_lossy(&not_mcap.stderr).contains("not an MCAP file"), "{}", show(&not_mcap));
    let _ = std::fs::remove_dir_all(&dir);
}

/// PILOT through the processes: `pilot import` on the shipped LFPG day, then an AIRL job
/// whose actors fly the kinematic model over the empirical MDP (saved beside the data set by `up` before anything
/// starts) and whose learner trains the discriminator on the imported demonstrations. A
/// data set that cannot be read is refused before a run directory exists.
#[test]
fn pilot_run_imports_trains_airl_then_rppo_on_the_frozen_reward_and_evaluates() {
    let data = run_dir("pilot");
    let grpc = format!("127.0.0.1:{}", free_port());
    // Two rollouts of each stage's preset (2 actors × 4 environments × 2048 steps each): at
    // least one update, the budget may stop the second. Run from outside the repository:
    // the shipped ADS-B day and ILS table are found without --adsb / --runways. OUT is
    // given relative to the working directory, as a user types it.
    let elsewhere = std::env::temp_dir();
    let relative = data.strip_prefix(&elsewhere).expect("the run directory lies in the temporary directory");
    let out = coordinator()
        .current_dir(&elsewhere)
        .args(["pilot", "run", "--runway", "26L", "--airl-steps", "32768", "--rppo-steps", "32768", "--rollouts", "10", "--grpc", &grpc, "--replay-grpc", &format!("127.0.0.1:{}", free_port()), "--out"])
        .arg(relative)
        .output()
        .expect("pilot run");
    assert!(out.status.success(), "pilot run failed\n{}", show(&out));
    assert!(data.join("mdp.json").exists() && data.join("demonstrations.mcap").exists());
    let log = |stage: &str, name: &str| std::fs::read_to_string(data.join(stage).join("logs").join(name)).expect("log");
    for stage in ["airl", "rppo"] {
        let s = status_of(&data.join(stage));
        assert!(s.finished && s.env_steps >= 32_768 && s.learner_updates >= 1 && s.episodes > 20, "{stage}: {s:?}");
        let a = s.accounting.expect("accounting");
        assert_eq!(a.produced, a.accounted(), "{stage}: {a:?}");
    }
    assert!(log("airl", "learner.log").contains("airl discriminator on"), "{}", log("airl", "learner.log"));
    // The AIRL stage saved its reward network; the R-PPO stage trained on it, frozen.
    let reward = glidepath_learner::learned_reward::LearnedReward::load(&data.join("airl").join("reward.safetensors")).expect("the AIRL stage's reward");
    assert!(reward.rounds >= 1 && reward.obs_dim() == 9, "{} rounds", reward.rounds);
    let rppo = log("rppo", "learner.log");
    assert!(rppo.contains("frozen learned reward") && rppo.contains("reward.safetensors"), "{rppo}");
    assert!(!rppo.contains("discriminator on"), "the R-PPO stage trains no discriminator: {rppo}");
    assert!(!rppo.contains("behaviour cloning"), "the R-PPO preset learns from the frozen reward alone: {rppo}");
    // The AIRL stage's generator flew the kinematic model, as its preset says.
    let airl_config = std::fs::read_to_string(data.join("airl.toml")).expect("the AIRL stage's configuration");
    assert!(airl_config.contains("dynamics = \"kinematic\""), "{airl_config}");
    let report = std::fs::read_to_string(data.join("pilot-report.md")).expect("report");
    assert!(report.contains("R-PPO policy") && report.contains("behaviour cloning") && report.contains("10 rollouts per controller"), "{report}");
    assert!(data.join("eval-LFPG_26L").join("altitude.png").exists() && data.join("eval-LFPG_26L").join("vertical.png").exists());
    // How the policy's actions and the learned reward compare with the experts' labels,
    // and every band as numbers.
    assert!(report.contains("| expert label on the held-out flights | steps | policy takes it |") && report.contains("| mean g(s, the label) |") && report.contains("| recorded held-out flights (") && report.contains("| recorded training flights (") && report.contains("| start (held-out flight) | R-PPO policy | behaviour cloning (nearest expert) |") && report.contains("| out-of-distribution ends: the agent's distance (NM)"), "{report}");
    // The floor beside them: the experts' most frequent action everywhere and a random
    // allowed one, from the recorded and from perturbed starts; the lateral profile; and
    // whether g ranks the experts' action first, against a frequency-matched ranker.
    assert!(
        report.contains("| constant descend-straight |") && report.contains("| uniform random among the allowed actions |")
            && report.contains("| perturbed start (") && report.contains("| 400 ft low |") && report.contains("| 0.3 NM cross-track + |")
            && report.contains("| cross-track (NM) | R-PPO policy |") && report.contains("| frequency-matched ranker |"),
        "{report}"
    );
    assert!(data.join("eval-LFPG_26L").join("cross-track.png").exists());
    // The kinematic check outside the empirical MDP, with the classical law beside the
    // controllers, and the reward's ranking against what the nearest experts did.
    assert!(
        report.contains("Kinematic check outside the empirical MDP") && report.contains("| glide-path and centreline law (classical) |")
            && report.contains("| recorded | held-out flights |") && report.contains("nearest-flights ranker |"),
        "{report}"
    );
    let bands = std::fs::read_to_string(data.join("eval-LFPG_26L").join("profiles.csv")).expect("profiles.csv");
    assert!(bands.starts_with("variable,distance_nm,who,mean,p10,p90,n\n") && bands.contains("H,14.75,experts,") && bands.contains("V_z,5,experts,"), "{bands}");
    let left = processes_of(&data, &grpc);
    assert!(left.is_empty(), "processes left running: {left:?}");

    // A finished pipeline's directory is not run over; bad inputs are named before a job starts.
    let out = coordinator().current_dir(&elsewhere).args(["pilot", "run", "--runway", "26L", "--out"]).arg(&data).output().expect("again");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("already holds"), "{}", show(&out));
    let stage = std::fs::read_to_string(data.join("rppo.toml")).expect("stage config");
    let broken = data.join("broken.toml");
    for (from, to, key) in [
        (data.join("airl").join("reward.safetensors"), PathBuf::from("/nonexistent/reward.safetensors"), "algorithm.learned_reward.file"),
        (data.join("dataset.json"), PathBuf::from("/nonexistent/dataset.json"), "env.dataset"),
    ] {
        std::fs::write(&broken, stage.replace(&from.display().to_string(), &to.display().to_string())).expect("write");
        let dir = data.join("broken-run");
        let out = coordinator().args(["up", "--config"]).arg(&broken).arg("--run-dir").arg(&dir).output().expect("up");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(key) && err.contains(&to.display().to_string()), "{}", show(&out));
        assert!(!dir.exists(), "a run directory was created for {key}");
    }
    // A curriculum phase whose starts lie inside the success distance (1.10 NM on 26L):
    // valid on its own, refused against the data before the job starts.
    let phase = "\n[curriculum]\n[[curriculum.phases]]\nname = \"inside\"\nsettings = { near_start_ratio = 1.0, near_start_nm = 0.5 }\n";
    std::fs::write(&broken, format!("{stage}{phase}")).expect("write");
    let dir = data.join("broken-run");
    let out = coordinator().args(["up", "--config"]).arg(&broken).arg("--run-dir").arg(&dir).output().expect("up");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("curriculum.phases[0] (\"inside\")") && err.contains("no expert state"), "{}", show(&out));
    assert!(!dir.exists(), "a run directory was created for a curriculum no start satisfies");
    let out = coordinator().args(["pilot", "eval", "--checkpoint"]).arg(data.join("rppo")).args(["--runway", "27R", "--out"]).arg(data.join("e")).output().expect("eval");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("LFPG 26L"), "{}", show(&out));
    let _ = std::fs::remove_dir_all(&data);
}

/// The job's live status over gRPC (`None` while the coordinator does not answer).
fn live_status(url: &str) -> Option<JobStatus> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    runtime.block_on(async {
        let mut client = glidepath_proto::v1::coordinator_client::CoordinatorClient::connect(format!("http://{url}")).await.ok()?;
        client.status(glidepath_proto::v1::StatusRequest {}).await.ok().map(tonic::Response::into_inner)
    })
}

/// Poll the live status until `done` holds; panics with the last status after `timeout`.
fn wait_for(url: &str, what: &str, timeout: Duration, done: impl Fn(&JobStatus) -> bool) -> JobStatus {
    let deadline = Instant::now() + timeout;
    let mut last = None;
    while Instant::now() < deadline {
        if let Some(s) = live_status(url) {
            if done(&s) {
                return s;
            }
            last = Some(s);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("waited {timeout:?} for {what}; last status: {last:?}");
}

/// Pids of the job's processes whose command line contains `needle`.
fn pids_of(dir: &Path, url: &str, needle: &str) -> Vec<i32> {
    processes_of(dir, url).iter().filter(|p| p.contains(needle)).filter_map(|p| p.split(':').next()?.parse().ok()).collect()
}

/// Pids of the job's actor processes.
fn actor_pids(dir: &Path, url: &str) -> Vec<i32> {
    let pids = pids_of(dir, url, "actor --coordinator");
    assert!(!pids.is_empty(), "no actor process: {:?}", processes_of(dir, url));
    pids
}

fn signal(pid: i32, signal: i32) {
    // SAFETY: kill(2) on a process of the job this test started.
    unsafe {
        libc::kill(pid, signal);
    }
}

/// Issue 6's faults, injected into one running TD3 job: an actor SIGKILLed mid-episode
/// three times, an actor stopped (SIGSTOP) for longer than two heartbeats, then the
/// learner SIGKILLed. The job must restart what died, report the stalled actor as
/// lagging while the others go on, continue the learner from its saved state with
/// versions above every one published before, and still account for every transition.
#[test]
fn killed_actors_a_stalled_actor_and_a_killed_learner_are_survived_with_every_transition_accounted() {
    let dir = run_dir("faults");
    let cfg = config(&dir, "iceoryx2", 14_000);
    let text = std::fs::read_to_string(&cfg).expect("cfg") + "\n[checkpoints]\nlearner_state_every_s = 0.5\n";
    std::fs::write(&cfg, text).expect("cfg");
    let url = coordinator_url(&cfg);
    let mut up = RunningJob(coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().expect("up"));
    let minute = Duration::from_secs(60);
    wait_for(&url, "the learner to train", minute, |s| s.learner_updates > 0 && s.actors_alive == 2);
    for kill in 1..=3u32 {
        let pid = actor_pids(&dir, &url)[0];
        signal(pid, libc::SIGKILL);
        wait_for(&url, "the killed actor to be restarted", minute, |s| s.restarts.is_some_and(|r| r.actors == kill) && s.actors_alive == 2);
    }
    // A stalled actor: the other goes on stepping, and status names the silent one.
    let stalled = actor_pids(&dir, &url)[0];
    let before = wait_for(&url, "a status", minute, |_| true);
    signal(stalled, libc::SIGSTOP);
    let during = wait_for(&url, "the stalled actor to be reported", minute, |s| s.actors.iter().any(|a| a.alive && a.silent_s > 2.0));
    let text = glidepath_coordinator::job::render_status(&during);
    signal(stalled, libc::SIGCONT);
    assert!(text.contains("lagging actors") && text.contains("silent"), "{text}");
    assert!(during.env_steps > before.env_steps, "the job stood still while one actor was stopped: {} then {}", before.env_steps, during.env_steps);
    // The learner, killed once its training state is on disk.
    wait_for(&url, "the learner's saved state", minute, |_| dir.join("learner-state").exists());
    let learner = pids_of(&dir, &url, "coordinator learner");
    assert_eq!(learner.len(), 1, "{:?}", processes_of(&dir, &url));
    let killed_at = wait_for(&url, "a status", minute, |_| true).policy_version;
    signal(learner[0], libc::SIGKILL);
    wait_for(&url, "the learner to be restarted and publish", minute, |s| s.restarts.is_some_and(|r| r.learner == 1) && s.policy_version > killed_at);
    let status = up.wait().expect("up exits");
    let mut err = String::new();
    use std::io::Read;
    up.stderr.take().expect("stderr").read_to_string(&mut err).expect("stderr");
    assert!(status.success(), "coordinator up: {status}\n{err}");
    let s = status_of(&dir);
    assert!(s.finish_reason.contains("step budget"), "{s:?}");
    assert_eq!(s.restarts, Some(glidepath_proto::v1::Restarts { actors: 3, learner: 1, replay: 0 }), "{s:?}");
    let a = s.accounting.expect("accounting");
    let accounted = a.accounted();
    assert_eq!(a.produced, s.env_steps, "{a:?}");
    assert_eq!(accounted, a.produced, "unaccounted or double-counted transitions: {a:?}");
    assert_eq!(a.dropped_malformed, 0, "{a:?}");
    // The restarted learner continued from its saved state, above every earlier version.
    let log = std::fs::read_to_string(dir.join("logs").join("learner.log")).expect("learner log");
    assert!(log.contains("learner: restored from"), "{log}");
    let published: Vec<u64> = log.lines().filter_map(|l| l.strip_prefix("learner: published version ")?.split(';').next()?.parse().ok()).collect();
    assert!(published.len() == 2 && published[1] > killed_at, "first versions of the two learners {published:?}, killed at v{killed_at}");
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "processes left running: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A GAIL learner SIGKILLed mid-job comes back from the newest stored policy with the
/// generator's Adam moments, update count and random stream saved beside it, and from the
/// newest reward file with the discriminator's moments and random stream saved after it,
/// publishing above the killed one's versions.
#[test]
fn a_killed_gail_learner_continues_with_its_optimizer_states() {
    let dir = run_dir("gail-learner-kill");
    let expert = dir.with_extension("expert.mcap");
    cartpole_expert(&expert);
    let cfg = ppo_config(&dir, "iceoryx2", 8192);
    let text = std::fs::read_to_string(&cfg).expect("cfg")
        + &format!("\n[algorithm.imitation]\nadversary = \"gail\"\npreset = \"cartpole\"\ndemonstrations = \"{}\"\n\n[checkpoints]\nlearner_state_every_s = 0.5\n", expert.display());
    std::fs::write(&cfg, text).expect("write");
    let url = coordinator_url(&cfg);
    let mut up = RunningJob(coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().expect("up"));
    let minute = Duration::from_secs(60);
    let before = wait_for(&url, "a few updates", minute, |s| s.policy_version >= 5);
    let saved = dir.join("discriminator-state").join("optimizer.toml");
    let deadline = Instant::now() + minute;
    while !saved.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(saved.exists(), "the discriminator's optimizer state was never saved");
    let learner = pids_of(&dir, &url, "coordinator learner");
    assert_eq!(learner.len(), 1, "{:?}", processes_of(&dir, &url));
    signal(learner[0], libc::SIGKILL);
    wait_for(&url, "the learner to be restarted and publish", minute, |s| s.restarts.is_some_and(|r| r.learner == 1) && s.policy_version > before.policy_version + 1);
    assert!(up.wait().expect("up exits").success());
    let s = status_of(&dir);
    assert!(s.finish_reason.contains("step budget"), "{s:?}");
    let a = s.accounting.expect("accounting");
    assert_eq!(a.accounted(), a.produced, "{a:?}");
    let log = std::fs::read_to_string(dir.join("logs").join("learner.log")).expect("learner log");
    let restarted = log.lines().find(|l| l.starts_with("learner: continuing from version")).unwrap_or_else(|| panic!("no restart in\n{log}"));
    assert!(restarted.contains("Adam's moments") && restarted.contains("restored"), "{restarted}");
    let discriminator = log.lines().find(|l| l.starts_with("learner: discriminator continues from")).unwrap_or_else(|| panic!("no discriminator restore in\n{log}"));
    assert!(discriminator.contains("Adam's moments and the random stream restored"), "{discriminator}");
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "processes left running: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&expert);
}

/// The replay SIGKILLed mid-job: the coordinator restarts it empty; the actors
/// re-attach over the transport and the learner over gRPC without anyone's help, the
/// learner goes on with its state (no learner restart), and what the dead replay held or
/// was sent while it was down is counted as lost with the restart — nothing unaccounted.
fn a_killed_replay_is_restarted_and_actors_and_learner_reattach(transport: &str) {
    let dir = run_dir(&format!("replay-kill-{transport}"));
    let cfg = config(&dir, transport, 9000);
    let url = coordinator_url(&cfg);
    let mut up = RunningJob(coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped()).spawn().expect("up"));
    let minute = Duration::from_secs(60);
    let before = wait_for(&url, "the learner to train", minute, |s| s.learner_updates > 200 && s.actors_alive == 2);
    let replay = pids_of(&dir, &url, "coordinator replay");
    assert_eq!(replay.len(), 1, "{transport}: {:?}", processes_of(&dir, &url));
    signal(replay[0], libc::SIGKILL);
    wait_for(&url, "the replay to be restarted", minute, |s| s.restarts.is_some_and(|r| r.replay == 1));
    let after = wait_for(&url, "training to go on from the new replay", minute, |s| s.learner_updates > before.learner_updates + 200 && s.policy_version > before.policy_version + 2);
    assert_ne!(pids_of(&dir, &url, "coordinator replay"), replay, "{transport}");
    let status = up.wait().expect("up exits");
    let mut err = String::new();
    use std::io::Read;
    up.stderr.take().expect("stderr").read_to_string(&mut err).expect("stderr");
    assert!(status.success(), "{transport}: coordinator up: {status}\n{err}");
    let s = status_of(&dir);
    assert!(s.finish_reason.contains("step budget") && s.env_steps > after.env_steps, "{transport}: {s:?}");
    assert_eq!(s.restarts, Some(glidepath_proto::v1::Restarts { actors: 0, learner: 0, replay: 1 }), "{transport}: {s:?}");
    let a = s.accounting.expect("accounting");
    assert_eq!(a.produced, s.env_steps, "{transport}: {a:?}");
    assert_eq!(a.accounted(), a.produced, "{transport}: unaccounted or double-counted transitions: {a:?}");
    // The dead replay's ring (at least `learning_starts` transitions) went with it.
    assert!(a.dropped_replay_restart >= 400, "{transport}: {a:?}");
    assert_eq!(a.dropped_actor_died + a.dropped_malformed, 0, "{transport}: {a:?}");
    for log in ["learner", "replay", "actor-0", "actor-1"] {
        let text = std::fs::read_to_string(dir.join("logs").join(format!("{log}.log"))).expect("log");
        assert!(!text.contains("panicked"), "{transport}: {log}.log: {text}");
    }
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "{transport}: processes left running: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_replay_over_iceoryx2_is_restarted_and_reattached() {
    a_killed_replay_is_restarted_and_actors_and_learner_reattach("iceoryx2");
}

#[test]
fn a_killed_replay_over_zenoh_is_restarted_and_reattached() {
    a_killed_replay_is_restarted_and_actors_and_learner_reattach("zenoh");
}

/// The coordinator SIGKILLed: its children follow it (parent-death signal) instead of
/// lingering, the run directory is free again, and `--resume` continues the job from
/// disk with versions above every stored one.
#[test]
fn a_killed_coordinator_leaves_no_process_behind_and_resume_continues_the_job() {
    let dir = run_dir("coordinator-kill");
    let cfg = config(&dir, "iceoryx2", 6000);
    let url = coordinator_url(&cfg);
    let mut up = RunningJob(coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().expect("up"));
    let minute = Duration::from_secs(60);
    // Killed once a policy is stored and the job's progress has been saved.
    wait_for(&url, "the job to train", minute, |s| s.policy_version >= 2 && s.actors_alive == 2 && dir.join("job.json").exists());
    std::thread::sleep(Duration::from_secs(6));
    // Read beside the live job, which prunes old versions meanwhile.
    let before = CheckpointStore::open_read_only(&dir.join("checkpoints")).expect("store").latest().expect("a stored version").version;
    signal(up.id() as i32, libc::SIGKILL);
    up.wait().expect("reaped");
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline && !processes_of(&dir, &url).is_empty() {
        std::thread::sleep(Duration::from_millis(100));
    }
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "children outlived the killed coordinator: {left:?}");
    let resumed = coordinator().args(["up", "--resume"]).arg(&dir).output().expect("resume");
    assert!(resumed.status.success(), "{}", show(&resumed));
    let s = status_of(&dir);
    assert!(s.finish_reason.contains("step budget") && s.env_steps >= 6000, "{s:?}");
    let a = s.accounting.expect("accounting");
    let accounted = a.accounted();
    assert_eq!(accounted, a.produced, "{a:?}");
    let log = std::fs::read_to_string(dir.join("logs").join("learner.log")).expect("learner log");
    let published: Vec<u64> = log.lines().filter_map(|l| l.strip_prefix("learner: published version ")?.split(';').next()?.parse().ok()).collect();
    assert!(published.len() == 2 && published[1] > before, "first versions of the two learners {published:?}, v{before} stored before the kill");
    assert!(log.contains("learner: restored from"), "{log}");
    let left = processes_of(&dir, &url);
    assert!(left.is_empty(), "processes left running: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Paper 002's MultiInputPolicy through the service: ship-deck actors draw the camera's
/// picture (32 × 32 here, to keep the test short) into every observation, the frames
/// carry it to the replay, the learner's CNN trains on it, and the actors act with the
/// checkpoints it publishes (the CNN's weights travel with them).
#[test]
fn a_ship_deck_job_trains_the_multi_input_policy_on_camera_pictures() {
    let dir = run_dir("ship-deck-image");
    let cfg = config_with(
        &dir,
        "iceoryx2",
        2048,
        r#"
[actors]
count = 1
envs_per_actor = 2

[env]
kind = "ship_deck"
task = { observation = "image", renderer = "raster", decision_interval_s = 0.2, camera = { pixels = 32 } }

[algorithm]
kind = "ppo"

[algorithm.set]
n_steps = 128
batch_size = 64
n_epochs = 2
image = { channels = 1, height = 32, width = 32, features = 64, conv = [{ filters = 8, kernel = 8, stride = 4 }, { filters = 16, kernel = 3, stride = 2 }] }
"#,
    );
    let out = coordinator().args(["up", "--config"]).arg(&cfg).arg("--run-dir").arg(&dir).output().expect("coordinator up");
    assert!(out.status.success(), "coordinator up failed\n{}", show(&out));
    let s = status_of(&dir);
    let a = s.accounting.expect("accounting");
    assert!(s.finished && s.env_steps >= 2048 && a.accounted() == a.produced && a.dropped() == 0, "{s:?}");
    assert!(s.policy_version >= 6, "the learner published its updates: {s:?}");
    let store = CheckpointStore::open(&dir.join("checkpoints"), 5).expect("store");
    let latest = store.load(store.latest().expect("a checkpoint").version).expect("loads");
    assert_eq!(latest.meta.observation_space.flat_dim(), 32 * 32 + 23, "the picture, then `relative`'s 23 values");
    let json = serde_json::to_string(&latest.meta.network).expect("network");
    assert!(json.contains("\"image\"") && json.contains("\"features\":64"), "the checkpoint's network reads the picture: {json}");
    let log = std::fs::read_to_string(dir.join("logs").join("actor-0.log")).expect("actor log");
    let version: u64 = log.lines().find_map(|l| l.split("with policy version ").nth(1)).and_then(|v| v.trim().parse().ok()).unwrap_or_else(|| panic!("actor did not stop cleanly:\n{log}"));
    assert!(version + 3 >= s.policy_version, "the actor acted with the CNN policies it was sent: v{version} of {}", s.policy_version);
    let _ = std::fs::remove_dir_all(&dir);
}
