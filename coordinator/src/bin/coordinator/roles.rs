//! The learner and replay processes `coordinator up` starts (`coordinator learner`,
//! `coordinator replay`). Both read the job's run configuration from the run directory.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glidepath_actor::env::{Env, GlideEnv, Pendulum, Space};
use glidepath_coordinator::checkpoints::CheckpointClient;
use glidepath_coordinator::config::{EnvSpec, RunConfig};
use glidepath_learner::td3::Td3;
use glidepath_learner::trainer::{Td3Trainer, td3_replay_service};
use glidepath_proto::v1::LearnerReport;
use glidepath_proto::v1::coordinator_client::CoordinatorClient;
use glidepath_proto::wire::Limits;
use glidepath_replay::{RemoteReplay, ReplayServer};

pub fn run_config(run_dir: &Path) -> Result<RunConfig> {
    Ok(RunConfig::load(&run_dir.join("run.toml"))?)
}

/// The job's observation and action spaces, from one environment of its kind.
pub fn spaces(env: &EnvSpec) -> Result<(Space, Space)> {
    Ok(match env {
        EnvSpec::Glide { glide } => {
            let e = GlideEnv::new(glide.clone())?;
            (e.observation_space().clone(), e.action_space().clone())
        }
        EnvSpec::Pendulum => {
            let e = Pendulum::new();
            (e.observation_space().clone(), e.action_space().clone())
        }
    })
}

/// Serve the replay service until SIGTERM (or the coordinator's death, by the
/// parent-death signal).
pub fn replay(run_dir: &Path) -> Result<()> {
    let config = run_config(run_dir)?;
    let td3 = config.algorithm.td3()?;
    let (obs, act) = spaces(&config.env)?;
    let server = ReplayServer::new(td3_replay_service(&td3, obs.flat_dim(), act.flat_dim(), Limits::default())?);
    let receiver = config.transport.receiver(&config.job.name).context("opening the transport")?;
    let stop = Arc::new(AtomicBool::new(false));
    let mut logged = std::collections::BTreeSet::new();
    let pump = server.pump(receiver, stop.clone(), move |r| {
        // Once per cause: a flood of bad frames must not flood the log; the ledger counts all.
        if logged.insert(r.reason()) {
            eprintln!("replay: refused a frame ({}): {r}", r.reason());
        }
    });
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let addr: std::net::SocketAddr = config.grpc.replay.parse()?;
    eprintln!("replay: serving on {addr}, receiving over {}", config.transport.name());
    runtime.block_on(async {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        tonic::transport::Server::builder()
            .add_service(server.grpc())
            .serve_with_shutdown(addr, async move {
                term.recv().await;
            })
            .await
            .with_context(|| format!("serving the replay service on {addr}"))
    })?;
    stop.store(true, Ordering::Relaxed);
    pump.join().map_err(|_| anyhow::anyhow!("the replay pump panicked"))??;
    eprintln!("replay: stopped; {:?}", server.state());
    Ok(())
}

/// How often the learner saves its training state (and at its stop).
const STATE_EVERY: Duration = Duration::from_secs(60);

/// Train from the replay service, publishing policies to the coordinator, until the
/// coordinator says stop. Its training state is saved to `RUN_DIR/learner-state/`.
pub fn learner(run_dir: &Path, coordinator: &str, threads: usize) -> Result<()> {
    glidepath_learner::set_threads(threads)?;
    let config = run_config(run_dir)?;
    let td3_config = config.algorithm.td3()?;
    let glidepath_coordinator::config::AlgorithmSpec::Td3 { publish_every, .. } = &config.algorithm;
    let (obs, act) = spaces(&config.env)?;
    let mut td3 = Td3::new(td3_config, &obs, &act, config.job.seed)?;
    // A restarted or resumed learner continues from its saved state.
    let state_dir = run_dir.join("learner-state");
    if let Some(saved) = Td3::saved_state(&state_dir) {
        td3.load_training_state(&saved).with_context(|| format!("restoring the learner from {}", saved.display()))?;
        eprintln!("learner: restored from {} ({} gradient steps)", saved.display(), td3.gradient_steps);
    }
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let mut checkpoints = runtime.block_on(CheckpointClient::connect(coordinator))?;
    let mut coord = runtime.block_on(CoordinatorClient::connect(coordinator.to_owned())).with_context(|| format!("connecting to the coordinator at {coordinator}"))?;
    // Versions continue above whatever the run already stored (a resumed or restarted
    // learner never reuses one).
    let latest = runtime.block_on(checkpoints.latest())?.map_or(0, |i| i.version);
    let replay_url = format!("http://{}", config.grpc.replay);
    let replay = RemoteReplay::connect(&replay_url, Duration::from_secs(60))?;
    let mut trainer = Td3Trainer::new(td3, replay, *publish_every, latest + 1)?;
    runtime.block_on(checkpoints.publish(&trainer.current_policy()?)).context("publishing the first policy")?;
    eprintln!("learner: published version {}; training", latest + 1);
    let mut last_report = Instant::now();
    let mut last_save = Instant::now();
    loop {
        let tick = trainer.run_for(Duration::from_millis(200))?;
        // Only the newest matters to actors; versions may skip numbers but never repeat.
        if let Some(p) = tick.published.last() {
            runtime.block_on(checkpoints.publish(p)).with_context(|| format!("publishing version {}", p.meta.policy_version))?;
        }
        if last_save.elapsed() >= STATE_EVERY {
            last_save = Instant::now();
            trainer.td3.save_training_state(&state_dir)?;
        }
        if last_report.elapsed() >= Duration::from_secs(1) {
            last_report = Instant::now();
            let s = trainer.stats();
            let report = LearnerReport { gradient_steps: s.gradient_steps, policy_version: s.policy_version, transitions_seen: s.transitions, replay_ratio: s.replay_ratio };
            if runtime.block_on(coord.report_learner(report))?.into_inner().stop {
                trainer.td3.save_training_state(&state_dir)?;
                eprintln!("learner: stopping after {} gradient steps (version {})", s.gradient_steps, s.policy_version);
                return Ok(());
            }
        }
    }
}
