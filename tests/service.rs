//! The training service in one process: actor threads run the actor process's loop
//! (`acting::drive`, heartbeats answered by a step budget) and stream frames over a real
//! transport; the trainer, run by the learner process's loop (`learning::drive`), ingests
//! them into the replay service, trains, and publishes policies that the actors switch to.
//! TD3 (Pendulum, at the replay ratio, one- and three-step returns), PPO and GAIL / AIRL (CartPole, synchronous
//! rollouts; the discriminator's expert demonstrations held by the replay service) run
//! over zenoh and iceoryx2, with the replay service in the trainer's process and behind
//! its gRPC service (as the replay process runs it).

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use glidepath_actor::env::{CartPole, Env, Pendulum, VecEnv};
use glidepath_learner::adversarial::{AdversarialConfig, Adversary, Discriminator};
use glidepath_learner::eval::evaluate_policy;
use glidepath_learner::acting::{OffPolicyActor, OnPolicyActor, ServiceActor};
use glidepath_learner::ppo::{Ppo, PpoConfig};
use glidepath_learner::recurrent_ppo::{RecurrentPpo, RecurrentPpoConfig};
use glidepath_learner::td3::{Td3, Td3Config};
use glidepath_learner::trainer::{Learner, OnPolicy, PpoTrainer, StateFiles, Td3Trainer, TrainerStats, ppo_replay_service, td3_replay_service};
use glidepath_learner::{Policy, demonstrations};
use glidepath_proto::transport::iceoryx2::Iceoryx2Config;
use glidepath_proto::transport::zenoh::ZenohConfig;
use glidepath_proto::transport::TransportConfig;
use glidepath_coordinator::acting::{self, ActorLink, Outbox};
use glidepath_coordinator::learning::{self, DriveOptions, LearnerLink, LearningError, Stopped};
use glidepath_proto::v1::{Heartbeat, HeartbeatReply};
use glidepath_proto::wire::Limits;
use glidepath_replay::{LocalReplay, Ledger, RemoteReplay, ReplayAccess, ReplayServer, ReplayService};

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
    /// The policy versions its heartbeats reported, each once, in order.
    versions_used: Vec<u64>,
    /// Episode returns in the order the episodes ended.
    returns: Vec<f64>,
}

/// Heartbeats answered as the coordinator answers one actor of a job with a step budget:
/// stop once it has produced `steps`. Records what the beats carry.
struct Budget {
    steps: u64,
    versions: Vec<u64>,
    returns: Vec<f64>,
}

impl ActorLink for Budget {
    fn beat(&mut self, beat: Heartbeat) -> Result<HeartbeatReply, tonic::Status> {
        if self.versions.last() != Some(&beat.policy_version) {
            self.versions.push(beat.policy_version);
        }
        self.returns.extend(beat.episodes.iter().map(|e| e.episode_return));
        Ok(HeartbeatReply { stop: beat.transitions_produced >= self.steps, ..HeartbeatReply::default() })
    }
}

/// Run `actor` with the actor process's own loop (`acting::drive`), sending as
/// `actor_id`, until it has taken at least `steps` steps.
fn run_actor(t: TransportConfig, job: String, actor_id: &str, mut actor: Box<dyn ServiceActor>, policies: mpsc::Receiver<Policy>, steps: u64) -> ActorReport {
    let mut out = Outbox::new(t.sender(&job).expect("sender"), actor_id);
    let mut link = Budget { steps, versions: Vec::new(), returns: Vec::new() };
    let stopped = acting::drive(actor.as_mut(), &policies, &mut out, &mut link, actor_id, None).expect("the actor's loop");
    assert_eq!(out.sent(), stopped.steps, "everything stepped was sent");
    ActorReport { steps: stopped.steps, versions_used: link.versions, returns: link.returns }
}

/// What the learner process's loop talks to, for a job whose actors are threads: every
/// policy it publishes goes to every actor, through the bundle the checkpoint service
/// serves (the version they started with excepted), and the "coordinator" says stop once
/// every actor thread has finished, or after 240 s.
struct ToActorThreads<'a, A> {
    actors: &'a [std::thread::JoinHandle<A>],
    to_actors: &'a [mpsc::Sender<Policy>],
    sent: u64,
    deadline: Instant,
}

impl<A> LearnerLink for ToActorThreads<'_, A> {
    fn publish(&mut self, policy: &Policy) -> Result<(), LearningError> {
        if policy.meta.policy_version == self.sent {
            return Ok(());
        }
        self.sent = policy.meta.policy_version;
        let bundle = policy.to_bundle().expect("bundle");
        for tx in self.to_actors {
            let _ = tx.send(Policy::from_bundle(&bundle).expect("bundle loads"));
        }
        Ok(())
    }
    fn report(&mut self, _: &TrainerStats) -> Result<bool, LearningError> {
        Ok(self.actors.iter().all(|a| a.is_finished()) || Instant::now() >= self.deadline)
    }
    fn terminated(&self) -> bool {
        false
    }
}

/// Run `learner` with the learner process's own loop (`learning::drive`) until every
/// actor thread has finished; the actors started with version `first`. No frame may be
/// refused.
fn train_until_done<A>(learner: &mut dyn Learner, first: u64, actors: &[std::thread::JoinHandle<A>], to_actors: &[mpsc::Sender<Policy>], what: &str) {
    let dir = std::env::temp_dir().join(job("learner-state"));
    let files = StateFiles::in_run_dir(&dir);
    let mut link = ToActorThreads { actors, to_actors, sent: first, deadline: Instant::now() + Duration::from_secs(240) };
    let options = DriveOptions { files: &files, state_every: Duration::from_secs(3600), diagnostics: None, diagnostics_every: Duration::from_secs(1) };
    let mut log = Vec::new();
    let stopped = learning::drive(learner, &mut link, options, &mut |line| log.push(line)).unwrap_or_else(|e| panic!("{what}: the learner's loop: {e}"));
    assert_eq!(stopped, Stopped::ByCoordinator, "{what}");
    assert!(!log.iter().any(|line| line.contains("refused")), "{what}: frames refused: {log:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Where the replay service runs, and how the test reads its ledger at the end.
trait ReplayUnderTest: ReplayAccess + Sized {
    fn open(t: &TransportConfig, job: &str, service: ReplayService) -> (Self, Box<dyn Fn(&Self) -> Ledger>);
}

impl ReplayUnderTest for LocalReplay {
    fn open(t: &TransportConfig, job: &str, service: ReplayService) -> (Self, Box<dyn Fn(&Self) -> Ledger>) {
        (LocalReplay::new(service, t.receiver(job).expect("receiver")), Box::new(|r: &Self| r.service().ledger().clone()))
    }
}

impl ReplayUnderTest for RemoteReplay {
    fn open(t: &TransportConfig, job: &str, service: ReplayService) -> (Self, Box<dyn Fn(&Self) -> Ledger>) {
        let server = ReplayServer::new(service);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        server.pump(t.receiver(job).expect("receiver"), stop, |r| panic!("frame refused: {r:?}"));
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("port");
        let addr = listener.local_addr().expect("addr");
        let grpc = server.grpc();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Runtime::new().expect("runtime");
            rt.block_on(async move {
                listener.set_nonblocking(true).expect("nonblocking");
                // As the replay process serves: without TCP_NODELAY each small response waits
                // out the peer's delayed acknowledgement (about 40 ms per gradient step).
                let incoming = tonic::transport::server::TcpIncoming::from(tokio::net::TcpListener::from_std(listener).expect("listener")).with_nodelay(Some(true));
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

/// `n_step` > 1: the actor folds n-step returns, which the replay stores with their γ^k.
fn td3_job_trains_and_actors_follow_new_policies<R: ReplayUnderTest>(t: TransportConfig, n_step: usize) {
    let job = job(t.name());
    let probe = Pendulum::new();
    let config = Td3Config { n_step, ..config() };
    let td3 = Td3::new(config.clone(), probe.observation_space(), probe.action_space(), 0).expect("td3");
    let service = td3_replay_service(&td3.config, td3.actor_net.obs_dim, td3.actor_net.low.len(), Limits::default()).expect("replay");
    let (replay, ledger_of) = R::open(&t, &job, service);
    let mut trainer = Td3Trainer::new(td3, replay, 100, 0).expect("trainer");
    let env = VecEnv::new(vec![Pendulum::new(), Pendulum::new()]).expect("envs");
    // The trainer publishes every 100 gradient steps at one gradient step per transition.
    let actor = OffPolicyActor::new(env, trainer.current_policy().expect("policy"), &config, 7, 64).expect("actor").pace(Some(100));
    let (tx, rx) = mpsc::channel();
    let actor = {
        let (t, job) = (t.clone(), job.clone());
        std::thread::spawn(move || run_actor(t, job, "test/0/0", Box::new(actor), rx, 2_000))
    };
    let actors = [actor];
    train_until_done(&mut trainer, 0, &actors, &[tx], t.name());
    let [actor] = actors;
    let report = actor.join().expect("actor thread");
    // Whatever is still in flight arrives.
    let drain = Instant::now();
    while ledger_of(&trainer.replay).received < report.steps && drain.elapsed() < Duration::from_secs(10) {
        trainer.run_for(Duration::from_millis(50)).expect("trainer");
    }
    let ledger = ledger_of(&trainer.replay);
    assert_eq!(ledger.received, report.steps, "{}: every transition the actor produced arrived", t.name());
    assert!(ledger.balanced(), "{}: {ledger:?}", t.name());
    assert_eq!(ledger.missing_frames, 0);
    assert!(report.returns.len() >= 5, "{}: the beats carried the episodes: {:?}", t.name(), report.returns);
    let stats = trainer.stats();
    // Paced actors keep the replay ratio near the configuration's one step per transition.
    assert!(stats.replay_ratio > 0.9 && stats.replay_ratio <= 1.0 + 1e-9, "{}: replay ratio {stats:?}", t.name());
    // The actor acted with several published versions, in increasing order.
    let v = &report.versions_used;
    assert!(v.len() >= 3 && v.windows(2).all(|w| w[0] < w[1]), "{}: policy versions used {v:?}", t.name());
    assert!(*v.last().expect("versions") >= stats.policy_version.saturating_sub(5), "{}: actor lagged: {v:?} vs {stats:?}", t.name());
    let batch = trainer.replay.sample(256, 1.0, 3).expect("sample");
    let full = config.gamma.powi(n_step as i32);
    let at_full = batch.discounts.iter().filter(|d| (**d - full).abs() < 1e-6).count();
    assert!(at_full > 200, "{}: {at_full} of 256 sampled transitions discounted by γ^{n_step}: {:?}", t.name(), &batch.discounts[..8]);
}

#[test]
fn td3_job_over_zenoh() {
    td3_job_trains_and_actors_follow_new_policies::<LocalReplay>(zenoh(), 1);
}

#[test]
fn td3_job_over_iceoryx2() {
    td3_job_trains_and_actors_follow_new_policies::<LocalReplay>(iceoryx2(), 1);
}

#[test]
fn td3_n_step_job_over_zenoh_with_replay_behind_grpc() {
    td3_job_trains_and_actors_follow_new_policies::<RemoteReplay>(zenoh(), 3);
}

#[test]
fn td3_job_over_iceoryx2_with_replay_behind_grpc() {
    td3_job_trains_and_actors_follow_new_policies::<RemoteReplay>(iceoryx2(), 1);
}

/// A CartPole expert for imitation jobs: a linear rule on (x, ẋ, θ, θ̇) that balances for
/// the whole 500 steps (checked where it is used).
fn cartpole_expert(obs: &[f32]) -> Vec<f32> {
    let push_right = 0.05 * obs[0] + 0.1 * obs[1] + obs[2] + 0.5 * obs[3] > 0.0;
    vec![if push_right { 1.0 } else { 0.0 }]
}

/// What an on-policy service job trains.
#[derive(Clone, Copy, Debug)]
enum OnPolicyJob {
    Ppo,
    /// GAIL / AIRL from the linear expert's demonstrations.
    Imitation(Adversary),
    /// Recurrent PPO on CartPole with the velocities masked (rl-zoo's CartPoleNoVel).
    Recurrent,
}

/// Two CartPole actors of 4 environments each feed synchronous PPO (rl-zoo's CartPole
/// hyper-parameters, 8 environments per update): every update trains on one rollout of
/// each actor, taken with the policy being updated. With an adversary, the replay service
/// holds expert demonstrations, the trainer fetches them through its `ReplayAccess` and
/// trains on the discriminator's reward; the actors still report the true returns. The
/// recurrent job sees no velocities and must remember them in its LSTM (memoryless PPO
/// stays near 41 there, BENCHMARKS.md).
fn ppo_job_learns_and_actors_follow_new_policies<R: ReplayUnderTest>(t: TransportConfig, kind: OnPolicyJob) {
    let adversary = match kind {
        OnPolicyJob::Imitation(a) => Some(a),
        _ => None,
    };
    // The discriminator's reward moves under the generator: imitation gets more steps.
    let steps_per_actor: u64 = if adversary.is_some() { 32_768 } else { 16_384 };
    let job = job(t.name());
    let make_env = if matches!(kind, OnPolicyJob::Recurrent) { CartPole::velocity_masked } else { CartPole::new };
    let probe = make_env();
    let (algorithm, config) = match kind {
        OnPolicyJob::Recurrent => {
            let rcfg = RecurrentPpoConfig::cartpole_no_velocity();
            let config = rcfg.ppo.clone();
            (OnPolicy::Recurrent(RecurrentPpo::new(rcfg, probe.observation_space(), probe.action_space(), 0).expect("recurrent ppo")), config)
        }
        _ => {
            let config = PpoConfig::cartpole();
            (OnPolicy::Ppo(Ppo::new(config.clone(), probe.observation_space(), probe.action_space(), 0).expect("ppo")), config)
        }
    };
    let mut service = ppo_replay_service(0, 16, probe.observation_space().flat_dim(), 1, Limits::default()).expect("replay");
    let (expert, returns) = demonstrations::record(&mut CartPole::new(), 10, 500, |o, _| cartpole_expert(o)).expect("demonstrations");
    assert!(returns.iter().all(|r| *r >= 475.0), "the expert balances: {returns:?}");
    if adversary.is_some() {
        service = service.with_demonstrations(expert.clone()).expect("demonstrations fit CartPole");
    }
    let (mut replay, ledger_of) = R::open(&t, &job, service);
    let discriminator = adversary.map(|a| {
        let demos = replay.demonstrations().expect("replay answers").expect("the replay holds the demonstrations");
        assert_eq!(demos.len(), 5_000, "all 10 expert episodes arrive");
        let settings = AdversarialConfig { generator: config.clone(), ..AdversarialConfig::cartpole(a) };
        Discriminator::new(settings, probe.observation_space(), probe.action_space(), demos, 0).expect("discriminator")
    });
    let mut trainer = PpoTrainer::new(algorithm, replay, 1, 2 * steps_per_actor);
    if let Some(d) = discriminator {
        trainer = trainer.with_discriminator(d);
    }
    let mut actors = Vec::new();
    let mut to_actors = Vec::new();
    for i in 0..2u64 {
        let env = VecEnv::new((0..4).map(|_| make_env()).collect()).expect("envs");
        let actor = OnPolicyActor::new(env, trainer.current_policy().expect("policy"), &config, 100 + i, 0).expect("actor");
        let (tx, rx) = mpsc::channel();
        to_actors.push(tx);
        let (t, job) = (t.clone(), job.clone());
        actors.push(std::thread::spawn(move || run_actor(t, job, &format!("test/0/{i}"), Box::new(actor), rx, steps_per_actor)));
    }
    let what = format!("{kind:?} over {}", t.name());
    train_until_done(&mut trainer, 1, &actors, &to_actors, &what);
    let reports: Vec<ActorReport> = actors.into_iter().map(|a| a.join().expect("actor thread")).collect();
    let produced: u64 = reports.iter().map(|r| r.steps).sum();
    let drain = Instant::now();
    while ledger_of(&trainer.replay).received < produced && drain.elapsed() < Duration::from_secs(10) {
        trainer.run_for(Duration::from_millis(50)).expect("trainer");
    }
    let ledger = ledger_of(&trainer.replay);
    assert_eq!(ledger.received, produced, "{what}: every transition arrived");
    assert!(ledger.balanced(), "{what}: {ledger:?}");
    assert_eq!(ledger.dropped_malformed + ledger.dropped_overflow, 0, "{what}: {ledger:?}");
    // Paced actors (one rollout per version) waste little: a rollout goes stale only when
    // an update started without it (ROLLOUT_PATIENCE, e.g. on a loaded machine).
    assert!((ledger.dropped_stale + ledger.buffered) * 10 <= produced, "{what}: {ledger:?}");
    let stats = trainer.stats();
    assert!(stats.gradient_steps >= 60, "{what}: {stats:?}");
    if let Some(d) = &trainer.discriminator {
        assert_eq!(d.rounds(), stats.gradient_steps, "{what}: one discriminator round per update");
        // The reward the generator trained on tells the expert's behaviour from random
        // play (CartPole's survival bonus alone would teach balancing, so the returns
        // below do not show that the discriminator learned).
        let mut coin = 0u32;
        let (random, _) = demonstrations::record(&mut CartPole::new(), 50, 900, |_, _| {
            coin = coin.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            vec![((coin >> 16) & 1) as f32]
        })
        .expect("random play");
        let mean = |v: Vec<f32>| v.iter().sum::<f32>() / v.len() as f32;
        let (on_expert, on_random) = (mean(d.recovered_reward(&expert.obs, &expert.actions)), mean(d.recovered_reward(&random.obs, &random.actions)));
        eprintln!("{what}: discriminator's g on expert transitions {on_expert:.3}, on random play {on_random:.3}");
        assert!(on_expert > on_random, "{what}: g on expert transitions {on_expert} is not above random play's {on_random}");
    }
    for r in &reports {
        let v = &r.versions_used;
        // One rollout per version, beats every half second: a new version in most beats.
        assert!(v.len() >= 10 && v.windows(2).all(|w| w[0] < w[1]), "{what}: policy versions used {v:?}");
        let last: Vec<f64> = r.returns.iter().rev().take(20).copied().collect();
        eprintln!("{what}: {} updates, an actor's last 20 episodes average {:.1}", stats.gradient_steps, last.iter().sum::<f64>() / last.len() as f64);
    }
    // What the job learned, judged as a user would: the final policy, deterministic, on
    // 20 fresh episodes (random play lasts about 22 steps, the expert 500). The actors'
    // sampled episodes vary more: AIRL's last 20 at 48 k steps averaged 57–455 over seven
    // runs, since which actor's rollout comes first in an update depends on timing.
    // Measured here (2026-12-21, five runs of this file): the final policy's return was
    // 500 in 19 of 25 jobs; the others PPO 393, 478 and 498, GAIL 402 and 140, AIRL 153.
    let eval = evaluate_policy(&mut make_env(), &trainer.current_policy().expect("policy"), 20, 50_000).expect("evaluation");
    eprintln!("{what}: the final policy's deterministic return {:.1} ± {:.1}", eval.mean, eval.std);
    let bar = if adversary.is_some() { 100.0 } else { 150.0 };
    assert!(eval.mean > bar, "{what}: the final policy's deterministic returns {:?}", eval.returns);
}

#[test]
fn ppo_job_over_zenoh() {
    ppo_job_learns_and_actors_follow_new_policies::<LocalReplay>(zenoh(), OnPolicyJob::Ppo);
}

#[test]
fn ppo_job_over_iceoryx2_with_replay_behind_grpc() {
    ppo_job_learns_and_actors_follow_new_policies::<RemoteReplay>(iceoryx2(), OnPolicyJob::Ppo);
}

#[test]
fn gail_job_over_zenoh() {
    ppo_job_learns_and_actors_follow_new_policies::<LocalReplay>(zenoh(), OnPolicyJob::Imitation(Adversary::Gail));
}

#[test]
fn airl_job_over_iceoryx2_with_replay_behind_grpc() {
    ppo_job_learns_and_actors_follow_new_policies::<RemoteReplay>(iceoryx2(), OnPolicyJob::Imitation(Adversary::Airl { state_only: false }));
}

#[test]
fn recurrent_ppo_job_over_iceoryx2_with_replay_behind_grpc() {
    ppo_job_learns_and_actors_follow_new_policies::<RemoteReplay>(iceoryx2(), OnPolicyJob::Recurrent);
}
