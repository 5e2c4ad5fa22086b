//! `actor --coordinator http://HOST:PORT`: an actor process of a running job. It
//! registers with the coordinator (which hands it the job's run configuration and its
//! index), steps its environments with the latest published policy plus exploration,
//! streams transition batches to the replay service over the job's transport, reports
//! steps and episodes in heartbeats, applies the curriculum settings the replies carry,
//! and switches policy as soon as the checkpoint service announces a new version.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use glidepath_actor::env::Tunable;
use glidepath_coordinator::acting::{self, ActorLink, BuildActor, COORDINATOR_PATIENCE, Outbox};
use glidepath_coordinator::checkpoints::CheckpointClient;
use glidepath_coordinator::config::{RunConfig, WithEnvs};
use glidepath_learner::Policy;
use glidepath_learner::acting::ServiceActor;
use glidepath_coordinator::auth::{ClientArgs, Credentials};
use glidepath_proto::v1::coordinator_client::CoordinatorClient;
use tonic::service::interceptor::InterceptedService;
use glidepath_proto::v1::{CurriculumSettings, Heartbeat, HeartbeatReply, RegisterActor};
use glidepath_proto::transport::TransportConfig;
use tonic::transport::Channel;

#[derive(Parser)]
#[command(about = "A Glidepath actor process: joins the job the coordinator runs")]
struct Args {
    /// The coordinator's gRPC address.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    coordinator: String,
    /// Compute threads for policy inference.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    #[command(flatten)]
    client: ClientArgs,
    /// This host's zenoh configuration file (TLS certificates, access control), in place
    /// of the one the job's configuration names on the coordinator's host.
    #[arg(long)]
    zenoh_config: Option<std::path::PathBuf>,
    /// The replay's zenoh endpoint as this host reaches it (through a relay, a tunnel or
    /// a NAT), e.g. `tcp/127.0.0.1:7447`, in place of the job's `[transport] endpoint`.
    #[arg(long)]
    zenoh_endpoint: Option<String>,
}


fn main() -> Result<()> {
    let args = Args::parse();
    glidepath_learner::set_threads(args.threads).context("setting compute threads")?;
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().context("starting the async runtime")?;
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_owned()).unwrap_or_else(|_| "localhost".into());
    let actor_id = format!("{host}/{}/0", std::process::id());
    let credentials = args.client.credentials(&args.coordinator)?;
    let channel = runtime.block_on(connect(&args.coordinator, &credentials))?;
    let mut coordinator = CoordinatorClient::with_interceptor(channel, credentials.clone());
    let registration = runtime
        .block_on(coordinator.register(RegisterActor { actor_id: actor_id.clone(), host: host.clone(), pid: std::process::id(), n_envs: 0, env_kind: String::new() }))
        .context("registering with the coordinator")?
        .into_inner();
    let mut config = RunConfig::parse(&registration.run_config, "the coordinator's run configuration")?;
    if let Some(file) = &args.zenoh_config {
        let TransportConfig::Zenoh(z) = &mut config.transport else { bail!("--zenoh-config: job {} sends over {}, not zenoh", registration.job_id, config.transport.name()) };
        z.config_file = Some(file.clone());
    }
    if let Some(endpoint) = &args.zenoh_endpoint {
        let TransportConfig::Zenoh(z) = &mut config.transport else { bail!("--zenoh-endpoint: job {} sends over {}, not zenoh", registration.job_id, config.transport.name()) };
        z.endpoint.clone_from(endpoint);
    }
    let seed = acting::actor_seed(&config, registration.actor_index);
    eprintln!("actor {actor_id}: job {} actor #{} ({} × {})", registration.job_id, registration.actor_index, config.actors.envs_per_actor, config.env.name());
    let session = Session { runtime, coordinator, checkpoints_url: args.coordinator.clone(), credentials, actor_id, config: config.clone(), seed, curriculum: registration.curriculum };
    // The session runs whatever environments the job's configuration builds.
    config.env.with_envs(config.actors.envs_per_actor, session)?
}

async fn connect(url: &str, credentials: &Credentials) -> Result<Channel> {
    let endpoint = credentials.endpoint(url).with_context(|| format!("`{url}` is not a URL"))?;
    let deadline = Instant::now() + COORDINATOR_PATIENCE;
    loop {
        match endpoint.connect().await {
            Ok(c) => return Ok(c),
            Err(e) if Instant::now() >= deadline => return Err(e).with_context(|| format!("cannot reach the coordinator at {url}")),
            Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
        }
    }
}

struct Session {
    runtime: tokio::runtime::Runtime,
    coordinator: CoordinatorClient<InterceptedService<Channel, Credentials>>,
    checkpoints_url: String,
    credentials: Credentials,
    actor_id: String,
    config: RunConfig,
    seed: u64,
    curriculum: Option<CurriculumSettings>,
}

/// Watch for new versions and fetch each; a policy that fails its checks is reported and
/// skipped (the actor keeps the one it has). Ends when the actor stops listening.
async fn follow_policies(url: String, credentials: Credentials, mut after: u64, tx: mpsc::Sender<Policy>) {
    loop {
        let result: Result<bool> = async {
            let mut client = CheckpointClient::connect(&url, credentials.clone()).await?;
            let mut stream = client.watch(after).await?;
            while let Some(info) = stream.message().await? {
                match client.fetch(info.version).await {
                    Ok(p) => {
                        after = info.version;
                        if tx.send(p).is_err() {
                            return Ok(true);
                        }
                    }
                    Err(e) => eprintln!("policy version {} refused, keeping the current one: {e}", info.version),
                }
            }
            Ok(false)
        }
        .await;
        match result {
            Ok(true) => return,
            Ok(false) => {}
            Err(e) => eprintln!("checkpoint watch interrupted ({e:#}); retrying"),
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

impl WithEnvs for Session {
    type Output = Result<()>;

    /// The algorithm's actor over `envs`, acting with the first published policy.
    fn with<E: Tunable + 'static>(self, envs: Vec<E>) -> Result<()> {
        // The first policy: whatever the learner has published (it publishes one at start).
        let first = self.runtime.block_on(async {
            let mut client = CheckpointClient::connect(&self.checkpoints_url, self.credentials.clone()).await?;
            let deadline = Instant::now() + Duration::from_secs(300);
            loop {
                if let Some(info) = client.latest().await? {
                    return client.fetch(info.version).await.map_err(anyhow::Error::from);
                }
                if Instant::now() > deadline {
                    bail!("no policy was published within 5 minutes");
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        })?;
        let (tx, policies) = mpsc::channel();
        self.runtime.spawn(follow_policies(self.checkpoints_url.clone(), self.credentials.clone(), first.meta.policy_version, tx));
        let actor = BuildActor { config: &self.config, first, seed: self.seed }.with(envs)?;
        self.drive(actor, policies)
    }
}

impl Session {
    /// The library's actor loop, heartbeats over gRPC.
    fn drive(mut self, mut actor: Box<dyn ServiceActor>, policies: mpsc::Receiver<Policy>) -> Result<()> {
        let sender = self.config.transport.sender(&self.config.job.transport_key()).context("opening the transport")?;
        let mut out = Outbox::new(sender, &self.actor_id);
        let curriculum = self.curriculum.take();
        let mut link = GrpcBeats { runtime: &self.runtime, coordinator: &mut self.coordinator };
        let stopped = acting::drive(actor.as_mut(), &policies, &mut out, &mut link, &self.actor_id, curriculum)?;
        eprintln!("actor {}: stopped after {} steps with policy version {}", self.actor_id, stopped.steps, stopped.policy_version);
        Ok(())
    }
}

/// Heartbeats to the coordinator over gRPC.
struct GrpcBeats<'a> {
    runtime: &'a tokio::runtime::Runtime,
    coordinator: &'a mut CoordinatorClient<InterceptedService<Channel, Credentials>>,
}

impl ActorLink for GrpcBeats<'_> {
    fn beat(&mut self, beat: Heartbeat) -> Result<HeartbeatReply, tonic::Status> {
        self.runtime.block_on(self.coordinator.beat(beat)).map(tonic::Response::into_inner)
    }
}
