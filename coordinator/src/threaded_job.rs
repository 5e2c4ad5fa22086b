//! A run configuration's job in one process, its processes' parts on threads: each of
//! the job's actors on a thread of its own, built as the actor process builds it
//! ([`BuildActor`]) and run by its loop ([`acting::drive`]), sending over the job's
//! transport; the job's replay service ([`replaying::service`]) with the learner or behind
//! its gRPC service on loopback, as the replay process serves it; the learner, as the
//! learner process assembles it ([`learning::build_learner`]), on the calling thread in
//! that process's loop ([`learning::drive`]). What the coordinator does for them is done
//! here: every new policy goes to every actor through the bundle the checkpoint service
//! serves, each actor stops at its share of `job.total_steps`, and the learner stops once
//! all they sent has arrived. The service tests run on it; [`crate::serial_job`] runs the
//! same parts in one thread's lockstep. A curriculum, which the coordinator steps, is
//! refused.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use glidepath_learner::Policy;
use glidepath_learner::checkpoint::CheckpointError;
use glidepath_learner::trainer::{Learner, StateFiles, TrainerStats};
use glidepath_proto::transport::{FrameReceiver, FrameSender, TransportError};
use glidepath_proto::v1::{Heartbeat, HeartbeatReply};
use glidepath_replay::{AccessError, LocalReplay, RemoteReplay, ReplayServer, ReplayService};

use crate::acting::{self, ActingError, ActorLink, BuildActor, Outbox};
use crate::config::{EnvBuildError, RunConfig};
use crate::learning::{self, DriveOptions, LearnerLink, LearningError, Stopped};
use crate::replaying::{self, ReplayingError};

#[derive(Debug, thiserror::Error)]
pub enum ThreadedJobError {
    #[error("the job has a curriculum, which the coordinator steps: run it with `coordinator up`")]
    Curriculum,
    #[error("the replay service")]
    Replay(#[from] ReplayingError),
    #[error("the job's transport")]
    Transport(#[from] TransportError),
    #[error("starting the job's threads or its loopback listener")]
    Io(#[source] std::io::Error),
    #[error("reaching the replay service")]
    ReplayAccess(#[from] AccessError),
    #[error("the learner")]
    Learner(#[from] LearningError),
    #[error("actor {actor_id}: its environments")]
    Envs { actor_id: String, source: EnvBuildError },
    #[error("actor {actor_id}")]
    Actor { actor_id: String, source: ActingError },
    #[error("actor {actor_id}: its thread panicked")]
    ActorPanicked { actor_id: String },
    #[error("handing the first policy to the actors")]
    Policy(#[from] CheckpointError),
    #[error("the job had not finished after {patience:?}: its actors were stopped with {stepped} of its {total_steps} steps taken")]
    OutOfTime { patience: Duration, stepped: u64, total_steps: u64 },
}

/// Where the job's replay service runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReplayPlacement {
    /// In the learner's loop ([`LocalReplay`]).
    WithLearner,
    /// On threads of its own behind its gRPC service, which the learner calls
    /// ([`RemoteReplay`]): the replay process's arrangement.
    BehindGrpc,
}

#[derive(Clone, Copy, Debug)]
pub struct ThreadedJobOptions {
    pub replay: ReplayPlacement,
    /// The actors are stopped, and the job fails, once it has run this long.
    pub patience: Duration,
}

/// What one actor did, as its heartbeats told the coordinator.
#[derive(Clone, Debug, Default)]
pub struct ActorRun {
    pub actor_id: String,
    pub steps: u64,
    /// Transitions put in frames to the replay service.
    pub sent: u64,
    /// The policy versions its heartbeats reported, each once, in order.
    pub versions_used: Vec<u64>,
    /// Episode returns in the order the episodes ended.
    pub returns: Vec<f64>,
}

/// A finished job: its learner (whose [`Learner::replay`] still answers) and its actors.
pub struct Finished {
    pub learner: Box<dyn Learner>,
    pub actors: Vec<ActorRun>,
    /// The replay service's threads where it is behind gRPC; stopped when this drops,
    /// after the learner's client.
    _served: Option<ServedReplay>,
}

/// How long the learner waits, once every actor has stopped, for what they sent.
const DRAIN_PATIENCE: Duration = Duration::from_secs(10);

/// Train `config`'s job to its `job.total_steps`, the learner's state files in `run_dir`;
/// `log` gets the learner's lines.
pub fn run(config: &RunConfig, run_dir: &Path, options: ThreadedJobOptions, log: &mut dyn FnMut(String)) -> Result<Finished, ThreadedJobError> {
    if config.curriculum.is_some() {
        return Err(ThreadedJobError::Curriculum);
    }
    let key = config.job.transport_key();
    let (service, _) = replaying::service(config)?;
    let files = StateFiles::in_run_dir(run_dir);
    let receiver = config.transport.receiver(&key)?;
    let (mut learner, served) = match options.replay {
        ReplayPlacement::WithLearner => (learning::build_fresh_learner(config, &files, LocalReplay::new(service, receiver), log)?, None),
        ReplayPlacement::BehindGrpc => {
            let served = ServedReplay::start(service, receiver)?;
            let replay = RemoteReplay::connect(&served.url, Duration::from_secs(10))?;
            (learning::build_fresh_learner(config, &files, replay, log)?, Some(served))
        }
    };

    let first = learner.current_policy().map_err(LearningError::from)?;
    let deadline = Instant::now() + options.patience;
    let processes = config.actors.processes().max(1);
    let share = config.job.total_steps.div_ceil(processes as u64);
    let produced = Arc::new(AtomicU64::new(0));
    let mut actors = Vec::with_capacity(processes);
    let mut to_actors = Vec::with_capacity(processes);
    for index in 0..processes {
        let actor_id = format!("local/{}/{index}", std::process::id());
        let sender = config.transport.sender(&key)?;
        let (tx, policies) = mpsc::channel();
        to_actors.push(tx);
        let first = Policy::from_bundle(&first.to_bundle()?)?;
        let (config, produced) = (config.clone(), produced.clone());
        let thread = std::thread::Builder::new().name(actor_id.clone()).spawn({
            let actor_id = actor_id.clone();
            move || {
                let run = run_actor(&config, index as u32, first, sender, &policies, actor_id, share, deadline);
                if let Ok(r) = &run {
                    produced.fetch_add(r.steps, Ordering::Relaxed);
                }
                run
            }
        });
        actors.push((actor_id, thread.map_err(ThreadedJobError::Io)?));
    }

    let mut link = ToActorThreads { actors: &actors, to_actors, produced: &produced, sent: first.meta.policy_version, deadline, drain_until: None };
    // State is saved at the stop only: the job is not restarted.
    let drive_options = DriveOptions { files: &files, state_every: Duration::MAX, diagnostics: None, diagnostics_every: Duration::MAX };
    let stopped = learning::drive(learner.as_mut(), &mut link, drive_options, log);
    let out_of_time = Instant::now() >= deadline;
    let mut runs = Vec::with_capacity(actors.len());
    for (actor_id, thread) in actors {
        runs.push(thread.join().map_err(|_| ThreadedJobError::ActorPanicked { actor_id })??);
    }
    // The link never reports a termination, so the loop stopped at the link's word.
    let _: Stopped = stopped?;
    if out_of_time {
        return Err(ThreadedJobError::OutOfTime { patience: options.patience, stepped: runs.iter().map(|r| r.steps).sum(), total_steps: config.job.total_steps });
    }
    Ok(Finished { learner, actors: runs, _served: served })
}

/// Build actor `index` on its own thread (an actor need not be `Send`), then run the
/// actor process's loop until it has stepped `steps`.
#[allow(clippy::too_many_arguments)]
fn run_actor(config: &RunConfig, index: u32, first: Policy, sender: Box<dyn FrameSender>, policies: &mpsc::Receiver<Policy>, actor_id: String, steps: u64, deadline: Instant) -> Result<ActorRun, ThreadedJobError> {
    let build = BuildActor { config, first, seed: acting::actor_seed(config, index) };
    let mut actor = match config.env.with_envs(config.actors.envs_per_actor, build) {
        Ok(Ok(actor)) => actor,
        Ok(Err(source)) => return Err(ThreadedJobError::Actor { actor_id, source }),
        Err(source) => return Err(ThreadedJobError::Envs { actor_id, source }),
    };
    let mut out = Outbox::new(sender, &actor_id);
    let mut link = StepBudget { steps, deadline, versions: Vec::new(), returns: Vec::new() };
    let stopped = acting::drive(actor.as_mut(), policies, &mut out, &mut link, &actor_id, None).map_err(|source| ThreadedJobError::Actor { actor_id: actor_id.clone(), source })?;
    Ok(ActorRun { steps: stopped.steps, sent: out.sent(), versions_used: link.versions, returns: link.returns, actor_id })
}

/// Heartbeats answered as the coordinator answers an actor of a job with a step budget:
/// stop once it has produced its share (or the job is out of time). Records what the
/// beats carry.
struct StepBudget {
    steps: u64,
    deadline: Instant,
    versions: Vec<u64>,
    returns: Vec<f64>,
}

impl ActorLink for StepBudget {
    fn beat(&mut self, beat: Heartbeat) -> Result<HeartbeatReply, tonic::Status> {
        if self.versions.last() != Some(&beat.policy_version) {
            self.versions.push(beat.policy_version);
        }
        self.returns.extend(beat.episodes.iter().map(|e| e.episode_return));
        let stop = beat.transitions_produced >= self.steps || Instant::now() >= self.deadline;
        Ok(HeartbeatReply { stop, ..HeartbeatReply::default() })
    }
}

/// What the learner's loop talks to: every policy it publishes goes to every actor thread
/// (the version they started with excepted), through the bundle the checkpoint service
/// serves; the job stops once every actor has stopped and the replay has received all
/// they stepped (or [`DRAIN_PATIENCE`] later), or at the deadline.
struct ToActorThreads<'a> {
    actors: &'a [(String, JoinHandle<Result<ActorRun, ThreadedJobError>>)],
    to_actors: Vec<mpsc::Sender<Policy>>,
    produced: &'a AtomicU64,
    sent: u64,
    deadline: Instant,
    drain_until: Option<Instant>,
}

impl LearnerLink for ToActorThreads<'_> {
    fn publish(&mut self, policy: &Policy) -> Result<(), LearningError> {
        if policy.meta.policy_version == self.sent {
            return Ok(());
        }
        self.sent = policy.meta.policy_version;
        let bundle = policy.to_bundle().map_err(glidepath_learner::TrainError::Checkpoint)?;
        for tx in &self.to_actors {
            let copy = Policy::from_bundle(&bundle).map_err(glidepath_learner::TrainError::Checkpoint)?;
            // An actor that has stopped no longer listens.
            let _ = tx.send(copy);
        }
        Ok(())
    }

    fn report(&mut self, stats: &TrainerStats) -> Result<bool, LearningError> {
        let now = Instant::now();
        if now >= self.deadline {
            return Ok(true);
        }
        if !self.actors.iter().all(|(_, t)| t.is_finished()) {
            return Ok(false);
        }
        let drain_until = *self.drain_until.get_or_insert(now + DRAIN_PATIENCE);
        Ok(stats.transitions >= self.produced.load(Ordering::Relaxed) || now >= drain_until)
    }

    fn terminated(&self) -> bool {
        false
    }
}

/// The replay service behind its gRPC service on a loopback port, fed by the transport
/// on a thread of its own: the replay process's arrangement.
struct ServedReplay {
    url: String,
    stop: Arc<AtomicBool>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    pump: Option<JoinHandle<Result<(), TransportError>>>,
    serving: Option<JoinHandle<Result<(), Box<dyn std::error::Error + Send + Sync>>>>,
}

impl ServedReplay {
    fn start(service: ReplayService, receiver: Box<dyn FrameReceiver>) -> Result<Self, ThreadedJobError> {
        let server = ReplayServer::new(service);
        let stop = Arc::new(AtomicBool::new(false));
        // Refused frames are counted in the ledger, which the learner's replay shows.
        let pump = server.pump(receiver, stop.clone(), |_| {});
        let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(ThreadedJobError::Io)?;
        listener.set_nonblocking(true).map_err(ThreadedJobError::Io)?;
        let url = format!("http://{}", listener.local_addr().map_err(ThreadedJobError::Io)?);
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(ThreadedJobError::Io)?;
        let (shutdown, stopped) = tokio::sync::oneshot::channel::<()>();
        let serving = std::thread::Builder::new()
            .name("replay-grpc".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(listener)?;
                    replaying::serve(&server, listener, async {
                        let _ = stopped.await;
                    })
                    .await?;
                    Ok(())
                })
            })
            .map_err(ThreadedJobError::Io)?;
        Ok(Self { url, stop, shutdown: Some(shutdown), pump: Some(pump), serving: Some(serving) })
    }
}

impl Drop for ServedReplay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(s) = self.shutdown.take() {
            let _ = s.send(());
        }
        // Dropped with the finished job: the learner's calls are over, and a failure of
        // the service would have failed them first.
        if let Some(t) = self.serving.take() {
            let _ = t.join();
        }
        if let Some(t) = self.pump.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A CartPole PPO job of 2 actors over iceoryx2 (the default transport), named for
    /// this test run so that no other job's frames reach it.
    fn cartpole(tag: &str, extra: &str) -> RunConfig {
        let text = format!(
            "[job]\nname = \"threaded-{tag}-{}\"\nseed = 0\ntotal_steps = 32768\n\n[actors]\ncount = 2\nenvs_per_actor = 4\n\n[env]\nkind = \"cartpole\"\n\n[algorithm]\nkind = \"ppo\"\npreset = \"cartpole\"\n{extra}",
            std::process::id()
        );
        RunConfig::parse(&text, "the test's").expect("config")
    }

    fn options(patience: Duration) -> ThreadedJobOptions {
        ThreadedJobOptions { replay: ReplayPlacement::WithLearner, patience }
    }

    #[test]
    fn a_job_with_a_curriculum_is_refused_not_trained_without_it() {
        let config = cartpole("curriculum", "\n[curriculum]\nwindow = 4\n\n[[curriculum.phases]]\nname = \"only\"\nsettings = {}\n");
        let e = run(&config, &std::env::temp_dir().join("glidepath-threaded-curriculum"), options(Duration::from_secs(60)), &mut |_| {}).err().expect("refused");
        assert!(matches!(e, ThreadedJobError::Curriculum) && e.to_string().contains("coordinator up"), "{e}");
    }

    /// A job out of time stops its actors and the learner and says how far it got,
    /// rather than hanging or passing for finished.
    #[test]
    fn a_job_out_of_time_stops_and_says_so() {
        let dir = std::env::temp_dir().join(format!("glidepath-threaded-late-{}", std::process::id()));
        let e = run(&cartpole("late", ""), &dir, options(Duration::from_millis(200)), &mut |_| {}).err().expect("out of time");
        match e {
            ThreadedJobError::OutOfTime { stepped, total_steps, .. } => assert!(stepped < total_steps, "{stepped} of {total_steps}"),
            other => panic!("{other}"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
