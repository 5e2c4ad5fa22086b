//! The training service in one process: an actor thread steps Pendulum with the
//! published policy plus exploration and streams transition frames over a real transport;
//! the trainer ingests them into the replay service, trains TD3 at the replay ratio and
//! publishes policies that the actor switches to. The same checks run over zenoh and
//! iceoryx2, with the replay service in the trainer's process and behind its gRPC
//! service (as the replay process runs it).

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use glidepath_actor::env::{Env, Pendulum, VecEnv};
use glidepath_learner::acting::OffPolicyActor;
use glidepath_learner::td3::{Td3, Td3Config};
use glidepath_learner::trainer::{Td3Trainer, td3_replay_service};
use glidepath_learner::Policy;
use glidepath_proto::transport::iceoryx2::Iceoryx2Config;
use glidepath_proto::transport::zenoh::ZenohConfig;
use glidepath_proto::transport::TransportConfig;
use glidepath_proto::v1::frame::Body;
use glidepath_proto::wire::{self, Limits};
use glidepath_replay::{LocalReplay, Ledger, RemoteReplay, ReplayAccess, ReplayServer};

fn job(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!("svc-{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

fn zenoh() -> TransportConfig {
    let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port");
    TransportConfig::Zenoh(ZenohConfig { endpoint: format!("tcp/127.0.0.1:{port}"), ..ZenohConfig::default() })
}

fn iceoryx2() -> TransportConfig {
    TransportConfig::Iceoryx2(Iceoryx2Config::default())
}

/// Small networks and an early start so the job trains within a test's time.
fn config() -> Td3Config {
    Td3Config { learning_starts: 300, buffer_size: 20_000, actor_hidden: vec![64, 64], critic_hidden: vec![64, 64], ..Td3Config::pendulum() }
}

struct ActorReport {
    steps: u64,
    versions_used: Vec<u64>,
    episodes: usize,
}

fn run_actor(t: TransportConfig, job: String, initial: Policy, policies: mpsc::Receiver<Policy>, steps: u64) -> ActorReport {
    let mut sender = t.sender(&job).expect("sender");
    let env = VecEnv::new(vec![Pendulum::new(), Pendulum::new()]).expect("envs");
    // The trainer publishes every 100 gradient steps at one gradient step per transition.
    let mut actor = OffPolicyActor::new(env, initial, &config(), 7, 64).expect("actor").pace(Some(100));
    let mut seq = 0;
    let mut send = |body: Body| {
        sender.send(&wire::encode("test/0/0", seq, body)).expect("send");
        seq += 1;
    };
    let mut report = ActorReport { steps: 0, versions_used: vec![actor.policy_version()], episodes: 0 };
    while actor.steps < steps {
        if !actor.may_step() {
            // Out of steps for this version: hand over what is pending, wait for the next.
            if let Some(b) = actor.flush() {
                send(Body::Transitions(b));
            }
            match policies.recv_timeout(Duration::from_secs(60)) {
                Ok(p) => {
                    actor.set_policy(p).expect("same spaces");
                    report.versions_used.push(actor.policy_version());
                }
                Err(e) => panic!("no new policy while paced: {e}"),
            }
            continue;
        }
        // Switch to the newest policy as soon as one is published.
        if let Some(p) = policies.try_iter().last() {
            if let Some(cut) = actor.set_policy(p).expect("same spaces") {
                send(Body::Transitions(cut));
            }
            report.versions_used.push(actor.policy_version());
        }
        let out = actor.step().expect("step");
        if let Some(b) = out.batch {
            send(Body::Transitions(b));
        }
        report.episodes += out.episodes.len();
        for e in out.episodes {
            send(Body::Episode(e));
        }
    }
    if let Some(b) = actor.flush() {
        send(Body::Transitions(b));
    }
    report.steps = actor.steps;
    report
}

/// Where the replay service runs, and how the test reads its ledger at the end.
trait ReplayUnderTest: ReplayAccess + Sized {
    fn open(t: &TransportConfig, job: &str, td3: &Td3) -> (Self, Box<dyn Fn(&Self) -> Ledger>);
    /// Whether episode summaries come back through the replay (only in-process).
    const EPISODES: bool;
}

impl ReplayUnderTest for LocalReplay {
    const EPISODES: bool = true;
    fn open(t: &TransportConfig, job: &str, td3: &Td3) -> (Self, Box<dyn Fn(&Self) -> Ledger>) {
        let service = td3_replay_service(&td3.config, td3.actor_net.obs_dim, td3.actor_net.low.len(), Limits::default()).expect("replay");
        (LocalReplay::new(service, t.receiver(job).expect("receiver")), Box::new(|r: &Self| r.service().ledger().clone()))
    }
}

impl ReplayUnderTest for RemoteReplay {
    const EPISODES: bool = false;
    fn open(t: &TransportConfig, job: &str, td3: &Td3) -> (Self, Box<dyn Fn(&Self) -> Ledger>) {
        let server = ReplayServer::new(td3_replay_service(&td3.config, td3.actor_net.obs_dim, td3.actor_net.low.len(), Limits::default()).expect("replay"));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        server.pump(t.receiver(job).expect("receiver"), stop, |r| panic!("frame refused: {r:?}"));
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("port");
        let addr = listener.local_addr().expect("addr");
        let grpc = server.grpc();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Runtime::new().expect("runtime");
            rt.block_on(async move {
                listener.set_nonblocking(true).expect("nonblocking");
                let incoming = tokio_stream::wrappers::TcpListenerStream::new(tokio::net::TcpListener::from_std(listener).expect("listener"));
                tonic::transport::Server::builder().add_service(grpc).serve_with_incoming(incoming).await.expect("replay server");
            });
        });
        let remote = RemoteReplay::connect(&format!("http://{addr}"), Duration::from_secs(10)).expect("connect");
        (remote, Box::new(move |_: &Self| ledger_of(&server)))
    }
}

fn ledger_of(server: &ReplayServer) -> Ledger {
    let s = server.state();
    let a = s.accounting.expect("accounting");
    let rejected: u64 = s.rejected_frames.values().sum();
    assert_eq!(rejected, 0, "frames refused: {:?}", s.rejected_frames);
    Ledger {
        received: s.received,
        consumed: a.consumed,
        buffered: a.buffered,
        dropped_stale: a.dropped_stale,
        dropped_overflow: a.dropped_overflow,
        dropped_malformed: a.dropped_malformed,
        missing_frames: s.missing_frames,
        ..Ledger::default()
    }
}

fn td3_job_trains_and_actors_follow_new_policies<R: ReplayUnderTest>(t: TransportConfig) {
    let job = job(t.name());
    let probe = Pendulum::new();
    let td3 = Td3::new(config(), probe.observation_space(), probe.action_space(), 0).expect("td3");
    let (replay, ledger_of) = R::open(&t, &job, &td3);
    let mut trainer = Td3Trainer::new(td3, replay, 100, 0).expect("trainer");
    let initial = trainer.current_policy().expect("policy");
    let (tx, rx) = mpsc::channel();
    let actor = {
        let (t, job) = (t.clone(), job.clone());
        std::thread::spawn(move || run_actor(t, job, initial, rx, 2_000))
    };
    let mut episodes = 0;
    let deadline = Instant::now() + Duration::from_secs(240);
    while !actor.is_finished() && Instant::now() < deadline {
        let tick = trainer.run_for(Duration::from_millis(50)).expect("trainer");
        assert!(tick.rejected.is_empty(), "{}: frames refused: {:?}", t.name(), tick.rejected);
        episodes += tick.episodes.len();
        for p in tick.published {
            let _ = tx.send(p);
        }
    }
    let report = actor.join().expect("actor thread");
    // Whatever is still in flight arrives.
    let drain = Instant::now();
    while ledger_of(&trainer.replay).received < report.steps && drain.elapsed() < Duration::from_secs(10) {
        episodes += trainer.run_for(Duration::from_millis(50)).expect("trainer").episodes.len();
    }
    let ledger = ledger_of(&trainer.replay);
    assert_eq!(ledger.received, report.steps, "{}: every transition the actor produced arrived", t.name());
    assert!(ledger.balanced(), "{}: {ledger:?}", t.name());
    assert_eq!(ledger.missing_frames, 0);
    if R::EPISODES {
        assert_eq!(episodes, report.episodes, "{}: every episode summary arrived", t.name());
    }
    let stats = trainer.stats();
    // Paced actors keep the replay ratio near the configuration's one step per transition.
    assert!(stats.replay_ratio > 0.9 && stats.replay_ratio <= 1.0 + 1e-9, "{}: replay ratio {stats:?}", t.name());
    // The actor acted with several published versions, in increasing order.
    let v = &report.versions_used;
    assert!(v.len() >= 3 && v.windows(2).all(|w| w[0] < w[1]), "{}: policy versions used {v:?}", t.name());
    assert!(*v.last().expect("versions") >= stats.policy_version.saturating_sub(5), "{}: actor lagged: {v:?} vs {stats:?}", t.name());
}

#[test]
fn td3_job_over_zenoh() {
    td3_job_trains_and_actors_follow_new_policies::<LocalReplay>(zenoh());
}

#[test]
fn td3_job_over_iceoryx2() {
    td3_job_trains_and_actors_follow_new_policies::<LocalReplay>(iceoryx2());
}

#[test]
fn td3_job_over_zenoh_with_replay_behind_grpc() {
    td3_job_trains_and_actors_follow_new_policies::<RemoteReplay>(zenoh());
}

#[test]
fn td3_job_over_iceoryx2_with_replay_behind_grpc() {
    td3_job_trains_and_actors_follow_new_policies::<RemoteReplay>(iceoryx2());
}
