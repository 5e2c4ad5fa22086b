//! `actor --coordinator http://HOST:PORT`: an actor process of a running job. It
//! registers with the coordinator (which hands it the job's run configuration and its
//! index), steps its environments with the latest published policy plus exploration,
//! streams transition batches to the replay service over the job's transport, reports
//! steps and episodes in heartbeats, applies the curriculum settings the replies carry,
//! and switches policy as soon as the checkpoint service announces a new version.

use std::collections::BTreeMap;
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use glidepath_actor::env::{CartPole, GlideEnv, Pendulum, Tunable, VecEnv};
use glidepath_actor::pilot::env::ApproachEnv;
use glidepath_actor::pilot::mdp::EmpiricalMdp;
use glidepath_coordinator::checkpoints::CheckpointClient;
use glidepath_coordinator::config::{AlgorithmSpec, EnvSpec, RunConfig};
use glidepath_learner::Policy;
use glidepath_learner::acting::{OffPolicyActor, OnPolicyActor, ServiceActor};
use glidepath_coordinator::auth::{ClientArgs, Credentials};
use glidepath_proto::v1::coordinator_client::CoordinatorClient;
use tonic::service::interceptor::InterceptedService;
use glidepath_proto::v1::frame::Body;
use glidepath_proto::v1::{CurriculumSettings, EpisodeSummary, Heartbeat, RegisterActor};
use glidepath_proto::transport::{TransportConfig, TransportError};
use glidepath_proto::wire;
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
}

const HEARTBEAT_EVERY: Duration = Duration::from_millis(500);
/// The job is considered gone when the coordinator cannot be reached for this long.
const COORDINATOR_PATIENCE: Duration = Duration::from_secs(30);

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
    let seed = config.job.seed.wrapping_mul(1_000_003).wrapping_add(u64::from(registration.actor_index));
    eprintln!("actor {actor_id}: job {} actor #{} ({} × {})", registration.job_id, registration.actor_index, config.actors.envs_per_actor, config.env.name());
    let session = Session { runtime, coordinator, checkpoints_url: args.coordinator.clone(), credentials, actor_id, config: config.clone(), seed, curriculum: registration.curriculum };
    match &config.env {
        EnvSpec::Glide { glide } => {
            let envs = (0..config.actors.envs_per_actor).map(|_| GlideEnv::new(glide.clone())).collect::<Result<Vec<_>, _>>()?;
            session.run(envs)
        }
        EnvSpec::Pendulum => session.run((0..config.actors.envs_per_actor).map(|_| Pendulum::new()).collect()),
        EnvSpec::CartPole => session.run((0..config.actors.envs_per_actor).map(|_| CartPole::new()).collect()),
        EnvSpec::CartPoleNoVelocity => session.run((0..config.actors.envs_per_actor).map(|_| CartPole::velocity_masked()).collect()),
        EnvSpec::Approach { dataset, mdp, settings, max_steps } => {
            // `coordinator up` saved the MDP before starting actors; an actor on another
            // host with a copy of the data set builds the same one.
            let (mdp, _) = EmpiricalMdp::load_or_build(dataset, mdp, &EnvSpec::mdp_file(dataset))
                .with_context(|| format!("env.dataset: the PILOT data set {}", dataset.display()))?;
            let mdp = Arc::new(mdp);
            let envs = (0..config.actors.envs_per_actor).map(|_| ApproachEnv::new(mdp.clone(), settings.clone(), *max_steps)).collect::<Result<Vec<_>, _>>()?;
            session.run(envs)
        }
    }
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

/// Frames to the replay service, numbered in order, and the transitions put in them.
struct Outbox {
    sender: Box<dyn glidepath_proto::transport::FrameSender>,
    actor_id: String,
    seq: u64,
    /// Transitions in every frame so far, delivered or not (the next frame's
    /// `transitions_before`).
    sent: u64,
    /// Whether the last send found no replay receiving.
    replay_away: bool,
}

impl Outbox {
    fn send(&mut self, batch: Option<glidepath_proto::v1::TransitionBatch>) -> Result<()> {
        let Some(b) = batch else { return Ok(()) };
        let n = u64::from(b.len);
        let frame = wire::encode(&self.actor_id, self.seq, self.sent, Body::Transitions(b));
        self.seq += 1;
        self.sent += n;
        match self.sender.send(&frame) {
            Ok(()) => {
                if std::mem::take(&mut self.replay_away) {
                    eprintln!("actor {}: the replay service receives again", self.actor_id);
                }
                Ok(())
            }
            // A replay that is down (the coordinator restarts it) loses these; the next
            // frame it receives tells it how many, and the actor steps on meanwhile.
            Err(e @ TransportError::NoReceiver { .. }) => {
                if !std::mem::replace(&mut self.replay_away, true) {
                    eprintln!("actor {}: {e}; stepping on, frames are dropped (and counted) until it returns", self.actor_id);
                }
                Ok(())
            }
            Err(e) => Err(e).context("sending to the replay service"),
        }
    }
}

impl Session {
    /// The algorithm's actor over `envs`, acting with the first published policy.
    fn run<E: Tunable + 'static>(self, envs: Vec<E>) -> Result<()> {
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
        let env = VecEnv::new(envs)?;
        let actor: Box<dyn ServiceActor> = match &self.config.algorithm {
            AlgorithmSpec::Td3 { .. } => {
                let paced = self.config.steps_per_version()?;
                Box::new(OffPolicyActor::new(env, first, &self.config.algorithm.td3()?, self.seed, self.config.actors.batch_len)?.pace(paced))
            }
            AlgorithmSpec::Ppo { max_policy_lag, .. } => Box::new(OnPolicyActor::new(env, first, &self.config.ppo()?, self.seed, *max_policy_lag)?),
            AlgorithmSpec::RecurrentPpo { .. } => Box::new(OnPolicyActor::new(env, first, &self.config.on_policy_ppo()?, self.seed, 0)?),
        };
        self.drive(actor, policies)
    }

    /// Act, send, beat and follow new policies until the coordinator says stop.
    fn drive(mut self, mut actor: Box<dyn ServiceActor>, policies: mpsc::Receiver<Policy>) -> Result<()> {
        let mut curriculum = self.curriculum.take();
        if let Some(c) = &curriculum {
            apply(actor.as_mut(), c)?;
        }
        let sender = self.config.transport.sender(&self.config.job.transport_key()).context("opening the transport")?;
        let mut out = Outbox { sender, actor_id: self.actor_id.clone(), seq: 0, sent: 0, replay_away: false };
        let mut episodes: Vec<EpisodeSummary> = Vec::new();
        let mut last_beat = Instant::now() - HEARTBEAT_EVERY;
        let mut last_contact = Instant::now();
        loop {
            if last_beat.elapsed() >= HEARTBEAT_EVERY {
                last_beat = Instant::now();
                let beat = Heartbeat {
                    actor_id: self.actor_id.clone(),
                    policy_version: actor.policy_version(),
                    transitions_produced: actor.steps(),
                    transitions_sent: out.sent,
                    episodes: std::mem::take(&mut episodes),
                    waiting_for_policy: !actor.may_act(),
                    last: false,
                };
                match self.runtime.block_on(self.coordinator.beat(beat.clone())) {
                    Ok(reply) => {
                        last_contact = Instant::now();
                        let reply = reply.into_inner();
                        // Settings change with the phase, and within an annealed one.
                        if reply.curriculum.is_some() && reply.curriculum != curriculum {
                            curriculum = reply.curriculum;
                            if let Some(c) = &curriculum {
                                apply(actor.as_mut(), c)?;
                            }
                        }
                        // The job's pace shared among the actors alive now: joining
                        // actors do not raise the transitions per gradient step.
                        if reply.steps_per_version > 0 {
                            actor.set_pace(Some(reply.steps_per_version));
                        }
                        if reply.stop {
                            return self.finish(actor, out, std::mem::take(&mut episodes));
                        }
                    }
                    Err(status) => {
                        // Keep the episodes for the next beat.
                        episodes = beat.episodes;
                        if last_contact.elapsed() > COORDINATOR_PATIENCE {
                            bail!("the coordinator has not answered for {COORDINATOR_PATIENCE:?}: {status}");
                        }
                    }
                }
            }
            if !actor.may_act() {
                // Paced: hand over what is pending and wait for the next version.
                out.send(actor.flush())?;
                if let Ok(p) = policies.recv_timeout(Duration::from_millis(100)) {
                    let newest = policies.try_iter().last().unwrap_or(p);
                    out.send(actor.set_policy(newest)?)?;
                }
                continue;
            }
            if let Some(p) = policies.try_iter().last() {
                out.send(actor.set_policy(p)?)?;
            }
            let step = actor.act()?;
            out.send(step.batch)?;
            episodes.extend(step.episodes);
        }
    }

    /// Stop: send the partial batch, tell the coordinator the final counts.
    fn finish(mut self, mut actor: Box<dyn ServiceActor>, mut out: Outbox, episodes: Vec<EpisodeSummary>) -> Result<()> {
        out.send(actor.flush())?;
        let beat = Heartbeat { actor_id: self.actor_id.clone(), policy_version: actor.policy_version(), transitions_produced: actor.steps(), transitions_sent: out.sent, episodes, waiting_for_policy: false, last: true };
        self.runtime.block_on(self.coordinator.beat(beat)).context("final heartbeat")?;
        eprintln!("actor {}: stopped after {} steps with policy version {}", self.actor_id, actor.steps(), actor.policy_version());
        Ok(())
    }
}

fn apply(actor: &mut dyn ServiceActor, c: &CurriculumSettings) -> Result<()> {
    let settings: BTreeMap<String, f64> = c.settings.iter().map(|(k, v)| (k.clone(), *v)).collect();
    actor.apply_curriculum(c.phase, &settings).with_context(|| format!("applying curriculum phase {} ({})", c.phase, c.phase_name))
}
