//! The actor's loop, whatever the algorithm ([`drive`]): act with the newest policy,
//! send each batch to the replay service ([`Outbox`]), beat to the coordinator every
//! half second (steps, episodes, whether it waits for a policy) and follow what the
//! replies say — curriculum settings, the job's pace, stop — then a last beat with the
//! final counts. The actor process (`actor`) links it to the coordinator over gRPC; a
//! test may link it to a `CoordinatorService` in the same process. [`BuildActor`] makes
//! the job's actor from its run configuration, for the actor process and the serial job.

use std::collections::BTreeMap;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use glidepath_actor::env::{EnvError, Tunable, VecEnv};
use glidepath_learner::acting::{OffPolicyActor, OnPolicyActor, ServiceActor};
use glidepath_learner::{Policy, TrainError};
use glidepath_proto::transport::{FrameSender, TransportError};
use glidepath_proto::v1::{CurriculumSettings, EpisodeSummary, Heartbeat, HeartbeatReply, TransitionBatch};
use glidepath_proto::wire::FrameStream;

use crate::config::{AlgorithmSpec, RunConfig, RunConfigError, WithEnvs};

/// How often an actor beats.
pub const HEARTBEAT_EVERY: Duration = Duration::from_millis(500);
/// The job is considered gone when the coordinator cannot be reached for this long.
pub const COORDINATOR_PATIENCE: Duration = Duration::from_secs(30);

#[derive(Debug, thiserror::Error)]
pub enum ActingError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Config(#[from] RunConfigError),
    #[error("the environments")]
    Env(#[from] EnvError),
    #[error("applying curriculum phase {phase} ({name})")]
    Curriculum { phase: u32, name: String, source: EnvError },
    #[error("sending to the replay service")]
    Send(#[source] TransportError),
    #[error("the coordinator has not answered for {:?}: {status}", COORDINATOR_PATIENCE)]
    CoordinatorGone { status: tonic::Status },
    #[error("final heartbeat")]
    LastBeat(#[source] tonic::Status),
}

/// The job's actor over the environments it is given, acting with `first`: the
/// algorithm's, configured as the run configuration says.
pub struct BuildActor<'a> {
    pub config: &'a RunConfig,
    pub first: Policy,
    /// [`actor_seed`] of the actor's index.
    pub seed: u64,
}

impl WithEnvs for BuildActor<'_> {
    type Output = Result<Box<dyn ServiceActor>, ActingError>;

    fn with<E: Tunable + 'static>(self, envs: Vec<E>) -> Self::Output {
        let BuildActor { config, first, seed } = self;
        let env = VecEnv::new(envs)?;
        Ok(match &config.algorithm {
            AlgorithmSpec::Td3 { .. } => {
                let paced = config.steps_per_version()?;
                Box::new(OffPolicyActor::new(env, first, &config.algorithm.td3()?, seed, config.actors.batch_len)?.pace(paced))
            }
            AlgorithmSpec::Ppo { max_policy_lag, .. } => Box::new(OnPolicyActor::new(env, first, &config.ppo()?, seed, *max_policy_lag)?),
            AlgorithmSpec::RecurrentPpo { .. } => Box::new(OnPolicyActor::new(env, first, &config.on_policy_ppo()?, seed, 0)?),
        })
    }
}

/// The seed of the job's actor `index` (the coordinator numbers them as they register).
pub fn actor_seed(config: &RunConfig, index: u32) -> u64 {
    config.job.seed.wrapping_mul(1_000_003).wrapping_add(u64::from(index))
}

/// Where heartbeats go.
pub trait ActorLink {
    fn beat(&mut self, beat: Heartbeat) -> Result<HeartbeatReply, tonic::Status>;
}

/// Frames to the replay service, numbered in order, and the transitions put in them.
pub struct Outbox {
    sender: Box<dyn FrameSender>,
    stream: FrameStream,
    /// Whether the last send found no replay receiving.
    replay_away: bool,
}

impl Outbox {
    pub fn new(sender: Box<dyn FrameSender>, actor_id: &str) -> Self {
        Self { sender, stream: FrameStream::new(actor_id), replay_away: false }
    }

    /// Transitions sent so far.
    pub fn sent(&self) -> u64 {
        self.stream.sent()
    }

    pub fn send(&mut self, batch: Option<TransitionBatch>) -> Result<(), ActingError> {
        let Some(b) = batch else { return Ok(()) };
        let frame = self.stream.transitions(b);
        match self.sender.send(&frame) {
            Ok(()) => {
                if std::mem::take(&mut self.replay_away) {
                    eprintln!("actor {}: the replay service receives again", self.stream.actor_id());
                }
                Ok(())
            }
            // A replay that is down (the coordinator restarts it) loses these; the next
            // frame it receives tells it how many, and the actor steps on meanwhile.
            Err(e @ TransportError::NoReceiver { .. }) => {
                if !std::mem::replace(&mut self.replay_away, true) {
                    eprintln!("actor {}: {e}; stepping on, frames are dropped (and counted) until it returns", self.stream.actor_id());
                }
                Ok(())
            }
            Err(e) => Err(ActingError::Send(e)),
        }
    }
}

/// What the actor had done when the coordinator said stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stopped {
    pub steps: u64,
    pub policy_version: u64,
}

/// Act, send, beat and follow new policies from `policies` until the coordinator says
/// stop; then send what is pending and a last beat. `curriculum`: the settings the
/// registration handed out, applied before the first step.
pub fn drive(
    actor: &mut dyn ServiceActor,
    policies: &mpsc::Receiver<Policy>,
    out: &mut Outbox,
    link: &mut dyn ActorLink,
    actor_id: &str,
    mut curriculum: Option<CurriculumSettings>,
) -> Result<Stopped, ActingError> {
    if let Some(c) = &curriculum {
        apply(actor, c)?;
    }
    let mut episodes: Vec<EpisodeSummary> = Vec::new();
    let mut last_beat = Instant::now() - HEARTBEAT_EVERY;
    let mut last_contact = Instant::now();
    loop {
        if last_beat.elapsed() >= HEARTBEAT_EVERY {
            last_beat = Instant::now();
            let beat = Heartbeat {
                actor_id: actor_id.to_owned(),
                policy_version: actor.policy_version(),
                transitions_produced: actor.steps(),
                transitions_sent: out.sent(),
                episodes: std::mem::take(&mut episodes),
                waiting_for_policy: !actor.may_act(),
                last: false,
            };
            match link.beat(beat.clone()) {
                Ok(reply) => {
                    last_contact = Instant::now();
                    // Settings change with the phase, and within an annealed one.
                    if reply.curriculum.is_some() && reply.curriculum != curriculum {
                        curriculum = reply.curriculum;
                        if let Some(c) = &curriculum {
                            apply(actor, c)?;
                        }
                    }
                    // The job's pace shared among the actors alive now: joining actors do
                    // not raise the transitions per gradient step.
                    if reply.steps_per_version > 0 {
                        actor.set_pace(Some(reply.steps_per_version));
                    }
                    if reply.stop {
                        return finish(actor, out, link, actor_id, std::mem::take(&mut episodes));
                    }
                }
                Err(status) => {
                    // Keep the episodes for the next beat.
                    episodes = beat.episodes;
                    if last_contact.elapsed() > COORDINATOR_PATIENCE {
                        return Err(ActingError::CoordinatorGone { status });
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
fn finish(actor: &mut dyn ServiceActor, out: &mut Outbox, link: &mut dyn ActorLink, actor_id: &str, episodes: Vec<EpisodeSummary>) -> Result<Stopped, ActingError> {
    out.send(actor.flush())?;
    let beat = Heartbeat { actor_id: actor_id.to_owned(), policy_version: actor.policy_version(), transitions_produced: actor.steps(), transitions_sent: out.sent(), episodes, waiting_for_policy: false, last: true };
    link.beat(beat).map_err(ActingError::LastBeat)?;
    Ok(Stopped { steps: actor.steps(), policy_version: actor.policy_version() })
}

fn apply(actor: &mut dyn ServiceActor, c: &CurriculumSettings) -> Result<(), ActingError> {
    let settings: BTreeMap<String, f64> = c.settings.iter().map(|(k, v)| (k.clone(), *v)).collect();
    actor.apply_curriculum(c.phase, &settings).map_err(|source| ActingError::Curriculum { phase: c.phase, name: c.phase_name.clone(), source })
}

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{Env, Pendulum, VecEnv};
    use glidepath_learner::acting::OffPolicyActor;
    use glidepath_learner::td3::{Td3, Td3Config};
    use glidepath_proto::transport::TransportConfig;
    use glidepath_proto::transport::iceoryx2::Iceoryx2Config;
    use glidepath_proto::v1::RegisterActor;
    use glidepath_proto::v1::coordinator_server::Coordinator;
    use tonic::Request;

    use super::*;
    use crate::job::{CoordinatorService, JobProgress, JobState};

    /// Heartbeats straight into a coordinator service in this process; the job finishes
    /// on the `stop_at`-th beat.
    struct InProcess {
        service: CoordinatorService,
        runtime: tokio::runtime::Runtime,
        beats: usize,
        stop_at: usize,
    }

    impl ActorLink for InProcess {
        fn beat(&mut self, beat: Heartbeat) -> Result<HeartbeatReply, tonic::Status> {
            self.beats += 1;
            if self.beats == self.stop_at {
                self.service.lock().finish("test over");
            }
            self.runtime.block_on(self.service.beat(Request::new(beat))).map(tonic::Response::into_inner)
        }
    }

    #[test]
    fn the_actor_beats_until_the_coordinator_says_stop_then_reports_its_final_counts() {
        let probe = Pendulum::new();
        let config = Td3Config { actor_hidden: vec![8], critic_hidden: vec![8], learning_starts: 10, ..Td3Config::pendulum() };
        let policy = Td3::new(config.clone(), probe.observation_space(), probe.action_space(), 0).expect("td3").policy().expect("policy");
        let env = VecEnv::new(vec![Pendulum::new(), Pendulum::new()]).expect("envs");
        let mut actor = OffPolicyActor::new(env, policy, &config, 1, 16).expect("actor");
        let service = CoordinatorService::new(JobState::new("acting-test", String::new(), None, JobProgress::default(), 100));
        let runtime = tokio::runtime::Builder::new_current_thread().build().expect("runtime");
        runtime.block_on(service.register(Request::new(RegisterActor { actor_id: "a".into(), ..Default::default() }))).expect("register");
        let mut link = InProcess { service: service.clone(), runtime, beats: 0, stop_at: 3 };
        // No replay listens: frames are dropped (and would be counted as undelivered).
        let key = format!("acting-test-{}", std::process::id());
        let sender = TransportConfig::Iceoryx2(Iceoryx2Config::default()).sender(&key).expect("sender");
        let mut out = Outbox::new(sender, "a");
        let (_keep, policies) = mpsc::channel();
        let stopped = drive(&mut actor, &policies, &mut out, &mut link, "a", None).expect("drive");
        // Three beats a half second apart, then the last one with the final counts.
        assert_eq!(link.beats, 4);
        assert!(stopped.steps > 0 && stopped.steps % 2 == 0, "{stopped:?}");
        assert_eq!(out.sent(), stopped.steps, "everything stepped was sent, the partial batch too");
        let s = link.service.lock().snapshot();
        assert_eq!(s.env_steps, stopped.steps, "the coordinator counts what the last beat said");
        assert!(s.actors.iter().all(|a| !a.alive), "the actor left the job: {:?}", s.actors);
    }
}
