//! The learner and replay processes `coordinator up` starts (`coordinator learner`,
//! `coordinator replay`). Both read the job's run configuration from the run directory;
//! the learner's assembly and loop are the library's (`glidepath_coordinator::learning`),
//! and so is the replay service's (`glidepath_coordinator::replaying`).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glidepath_coordinator::auth::Tls;
use glidepath_coordinator::config::RunConfig;
use glidepath_coordinator::replaying;
use glidepath_proto::wire::RefusalLog;
use glidepath_replay::ReplayServer;

/// Refusals of one cause are logged at most this often (the first at once).
const REFUSAL_LOG_EVERY: Duration = Duration::from_secs(60);

pub fn run_config(run_dir: &Path) -> Result<RunConfig> {
    Ok(RunConfig::load(&run_dir.join("run.toml"))?)
}

/// How the job's own processes verify the coordinator, where it serves TLS.
pub fn client_tls(config: &RunConfig) -> Result<Option<tonic::transport::ClientTlsConfig>> {
    config.grpc.tls.as_ref().map(|t| Tls::client(&t.ca_file, &t.server_name).context("grpc.tls")).transpose()
}

/// Serve the replay service until SIGTERM (or the coordinator's death, by the
/// parent-death signal).
pub fn replay(run_dir: &Path) -> Result<()> {
    let config = run_config(run_dir)?;
    let (service, demonstrations) = replaying::service(&config)?;
    if let (Some((transitions, episodes)), Some((_, path))) = (demonstrations, config.imitation()?) {
        eprintln!("replay: {transitions} expert transitions ({episodes} episodes) from {}", path.display());
    }
    let server = ReplayServer::new(service);
    let receiver = config.transport.receiver(&config.job.transport_key()).context("opening the transport")?;
    let stop = Arc::new(AtomicBool::new(false));
    let mut refusals = RefusalLog::new(REFUSAL_LOG_EVERY);
    let pump = server.pump(receiver, stop.clone(), move |r| {
        if let Some(line) = refusals.note("a frame", r, Instant::now()) {
            eprintln!("replay: {line}");
        }
    });
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let addr: std::net::SocketAddr = config.grpc.replay.parse()?;
    eprintln!("replay: serving on {addr}, receiving over {} (incarnation {:016x})", config.transport.name(), server.incarnation());
    runtime.block_on(async {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| format!("binding {addr} for the replay service"))?;
        replaying::serve(&server, listener, async move {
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

/// Train from the replay service, publishing policies to the coordinator, until the
/// coordinator says stop (`glidepath_coordinator::learning`).
pub fn learner(run_dir: &Path, coordinator: &str, threads: usize) -> Result<()> {
    glidepath_coordinator::learning::learner_process(run_dir, coordinator, threads)?;
    Ok(())
}
