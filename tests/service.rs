//! The training service in one process (`glidepath_coordinator::threaded_job`): a run
//! configuration's replay service, learner and actors, assembled as their processes
//! assemble them, on threads; the actors stream frames over a real transport, the
//! learner trains and publishes policies that the actors switch to. TD3 (Pendulum, at the
//! replay ratio, one- and three-step returns), PPO and GAIL / AIRL (CartPole, synchronous
//! rollouts; the discriminator's expert demonstrations held by the replay service) and
//! recurrent PPO run over zenoh and iceoryx2, with the replay service in the learner's
//! loop and behind its gRPC service (as the replay process runs it).

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use glidepath_actor::env::CartPole;
use glidepath_coordinator::config::RunConfig;
use glidepath_coordinator::threaded_job::{self, Finished, ReplayPlacement, ThreadedJobOptions};
use glidepath_learner::demonstrations;
use glidepath_learner::eval::evaluate_policy;
use glidepath_learner::learned_reward::LearnedReward;
use glidepath_learner::trainer::StateFiles;
use glidepath_proto::v1::ReplayState;

/// A name of its own for each job: iceoryx2's services are named by it.
fn job(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!("svc-{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

fn run_dir(job: &str) -> PathBuf {
    std::env::temp_dir().join(job)
}

#[derive(Clone, Copy, Debug)]
enum Transport {
    Zenoh,
    Iceoryx2,
}

impl Transport {
    fn table(self) -> String {
        match self {
            Transport::Zenoh => {
                let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port");
                format!("[transport]\nkind = \"zenoh\"\nendpoint = \"tcp/127.0.0.1:{port}\"\n")
            }
            Transport::Iceoryx2 => "[transport]\nkind = \"iceoryx2\"\n".to_owned(),
        }
    }
}

/// A job that ran, and what its replay service held at the end.
struct Ran {
    config: RunConfig,
    finished: Finished,
    state: ReplayState,
    dir: PathBuf,
    /// Names the job in assertions.
    what: String,
}

/// Run `text` (a run configuration with `{job}` and `{transport}` to fill in) as a job in
/// one process: every transition the actors stepped arrived and is accounted for, and
/// no frame was refused.
fn run(text: &str, tag: &str, t: Transport, replay: ReplayPlacement) -> Ran {
    let job = job(tag);
    let what = format!("{tag} over {t:?}, replay {replay:?}");
    let text = text.replace("{job}", &job).replace("{transport}", &t.table());
    let config = RunConfig::parse(&text, "the test's").unwrap_or_else(|e| panic!("{what}: {e}"));
    let dir = run_dir(&job);
    let mut log = Vec::new();
    let options = ThreadedJobOptions { replay, patience: Duration::from_secs(240) };
    let mut finished = threaded_job::run(&config, &dir, options, &mut |line| log.push(line)).unwrap_or_else(|e| panic!("{what}: {e:#?}\n{log:#?}"));
    assert!(!log.iter().any(|line| line.contains("refused")), "{what}: frames refused: {log:?}");
    let state = finished.learner.replay().state().expect("the replay answers");
    let produced: u64 = finished.actors.iter().map(|a| a.steps).sum();
    for a in &finished.actors {
        assert_eq!(a.sent, a.steps, "{what}: {} sent everything it stepped", a.actor_id);
    }
    assert!(produced >= config.job.total_steps, "{what}: the actors stepped {produced} of the job's {}", config.job.total_steps);
    let accounting = state.accounting.expect("accounting");
    assert_eq!(state.received, produced, "{what}: every transition the actors produced arrived: {state:?}");
    let accounted = accounting.consumed + accounting.buffered + accounting.dropped_stale + accounting.dropped_overflow + accounting.dropped_malformed;
    assert_eq!(accounted, state.received, "{what}: every transition is accounted for: {state:?}");
    assert!(state.rejected_frames.is_empty() && state.missing_frames == 0, "{what}: {state:?}");
    Ran { config, finished, state, dir, what }
}

/// Small networks and an early start so the job trains within a test's time; the learner
/// publishes every 100 gradient steps at one gradient step per transition.
const TD3_JOB: &str = r#"
[job]
name = "{job}"
seed = 0
total_steps = 2000

{transport}
[actors]
count = 1
envs_per_actor = 2
batch_len = 64

[env]
kind = "pendulum"

[algorithm]
kind = "td3"
preset = "pendulum"
publish_every = 100

[algorithm.set]
learning_starts = 300
buffer_size = 20000
actor_hidden = [64, 64]
critic_hidden = [64, 64]
n_step = {n_step}
"#;

/// `n_step` > 1: the actor folds n-step returns, which the replay stores with their γ^k.
fn td3_job_trains_and_actors_follow_new_policies(t: Transport, replay: ReplayPlacement, n_step: usize) {
    let text = TD3_JOB.replace("{n_step}", &n_step.to_string());
    let Ran { config, mut finished, dir, what, .. } = run(&text, "td3", t, replay);
    let [actor] = finished.actors.as_slice() else { panic!("{what}: one actor") };
    assert!(actor.returns.len() >= 5, "{what}: the beats carried the episodes: {:?}", actor.returns);
    let stats = finished.learner.stats();
    // Paced actors keep the replay ratio near the configuration's one step per transition.
    assert!(stats.replay_ratio > 0.9 && stats.replay_ratio <= 1.0 + 1e-9, "{what}: replay ratio {stats:?}");
    // The actor acted with several published versions, in increasing order.
    let v = &actor.versions_used;
    assert!(v.len() >= 3 && v.windows(2).all(|w| w[0] < w[1]), "{what}: policy versions used {v:?}");
    assert!(*v.last().expect("versions") >= stats.policy_version.saturating_sub(5), "{what}: actor lagged: {v:?} vs {stats:?}");
    let batch = finished.learner.replay().sample(256, 1.0, 3).expect("sample");
    let full = config.algorithm.td3().expect("TD3").gamma.powi(n_step as i32);
    let at_full = batch.discounts.iter().filter(|d| (**d - full).abs() < 1e-6).count();
    assert!(at_full > 200, "{what}: {at_full} of 256 sampled transitions discounted by γ^{n_step}: {:?}", &batch.discounts[..8]);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn td3_job_over_zenoh() {
    td3_job_trains_and_actors_follow_new_policies(Transport::Zenoh, ReplayPlacement::WithLearner, 1);
}

#[test]
fn td3_job_over_iceoryx2() {
    td3_job_trains_and_actors_follow_new_policies(Transport::Iceoryx2, ReplayPlacement::WithLearner, 1);
}

#[test]
fn td3_n_step_job_over_zenoh_with_replay_behind_grpc() {
    td3_job_trains_and_actors_follow_new_policies(Transport::Zenoh, ReplayPlacement::BehindGrpc, 3);
}

#[test]
fn td3_job_over_iceoryx2_with_replay_behind_grpc() {
    td3_job_trains_and_actors_follow_new_policies(Transport::Iceoryx2, ReplayPlacement::BehindGrpc, 1);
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
    Imitation(&'static str),
    /// Recurrent PPO on CartPole with the velocities masked (rl-zoo's CartPoleNoVel).
    Recurrent,
}

/// Two CartPole actors of 4 environments each feed synchronous PPO (rl-zoo's CartPole
/// hyper-parameters, 8 environments per update): every update trains on one rollout of
/// each actor, taken with the policy being updated. `{algorithm}` and `{env}` are filled in.
const ON_POLICY_JOB: &str = r#"
[job]
name = "{job}"
seed = 0
total_steps = {total_steps}

{transport}
[actors]
count = 2
envs_per_actor = 4

[env]
kind = "{env}"

{algorithm}
"#;

/// With an adversary, the replay service holds expert demonstrations, the learner fetches
/// them through its replay and trains on the discriminator's reward; the actors still
/// report the true returns. The recurrent job sees no velocities and must remember them
/// in its LSTM: broken state carrying, resets or sequence replay would leave it at the
/// memoryless level (under 100, tests/learning.rs; near 41 in the verification table).
fn ppo_job_learns_and_actors_follow_new_policies(t: Transport, replay: ReplayPlacement, kind: OnPolicyJob) {
    // Enough steps for at least ten heartbeats (every half second) on a quiet machine: at
    // 32,768 the feed-forward CartPole job over zenoh can finish in 3.5 s, its actors
    // reporting 8–9 versions; the discriminator's reward also needs them. The recurrent
    // job's updates are slower: 32,768 last long enough.
    let total_steps: u64 = if matches!(kind, OnPolicyJob::Recurrent) { 32_768 } else { 65_536 };
    let (expert, returns) = demonstrations::record(&mut CartPole::new(), 10, 500, |o, _| cartpole_expert(o)).expect("demonstrations");
    assert!(returns.iter().all(|r| *r >= 475.0), "the expert balances: {returns:?}");
    let demos = std::env::temp_dir().join(job("expert")).with_extension("mcap");
    let (algorithm, env) = match kind {
        OnPolicyJob::Ppo => ("[algorithm]\nkind = \"ppo\"\npreset = \"cartpole\"\n".to_owned(), "cartpole"),
        OnPolicyJob::Imitation(adversary) => {
            expert.save(&demos).expect("demonstrations saved");
            let imitation = format!("[algorithm.imitation]\nadversary = \"{adversary}\"\npreset = \"cartpole\"\ndemonstrations = \"{}\"\n", demos.display());
            (format!("[algorithm]\nkind = \"ppo\"\npreset = \"cartpole\"\n\n{imitation}"), "cartpole")
        }
        OnPolicyJob::Recurrent => ("[algorithm]\nkind = \"recurrent_ppo\"\npreset = \"cartpole_no_velocity\"\n".to_owned(), "cartpole_no_velocity"),
    };
    let text = ON_POLICY_JOB.replace("{total_steps}", &total_steps.to_string()).replace("{env}", env).replace("{algorithm}", &algorithm);
    let tag = match kind {
        OnPolicyJob::Ppo => "ppo",
        OnPolicyJob::Imitation(adversary) => adversary,
        OnPolicyJob::Recurrent => "rppo",
    };
    let Ran { finished, state, dir, what, .. } = run(&text, tag, t, replay);
    let produced = state.received;
    let accounting = state.accounting.expect("accounting");
    assert_eq!(accounting.dropped_malformed + accounting.dropped_overflow, 0, "{what}: {state:?}");
    // Paced actors (one rollout per version) waste little: a rollout goes stale only when
    // an update started without it (ROLLOUT_PATIENCE, e.g. on a loaded machine).
    assert!((accounting.dropped_stale + accounting.buffered) * 10 <= produced, "{what}: {state:?}");
    let stats = finished.learner.stats();
    assert!(stats.gradient_steps >= 60, "{what}: {stats:?}");
    if matches!(kind, OnPolicyJob::Imitation(_)) {
        // The discriminator's reward network as the job saved it at the stop: what a later
        // stage's `[algorithm.learned_reward]` reads.
        let reward = LearnedReward::load(&StateFiles::in_run_dir(&dir).reward).expect("the job saved its learned reward");
        assert_eq!(reward.rounds, stats.gradient_steps, "{what}: one discriminator round per update");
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
        let (on_expert, on_random) = (mean(reward.recovered_reward(&expert.obs, &expert.actions)), mean(reward.recovered_reward(&random.obs, &random.actions)));
        eprintln!("{what}: discriminator's g on expert transitions {on_expert:.3}, on random play {on_random:.3}");
        assert!(on_expert > on_random, "{what}: g on expert transitions {on_expert} is not above random play's {on_random}");
    }
    for a in &finished.actors {
        let v = &a.versions_used;
        // One rollout per version, beats every half second: a new version in most beats.
        assert!(v.len() >= 10 && v.windows(2).all(|w| w[0] < w[1]), "{what}: policy versions used {v:?}");
        let last: Vec<f64> = a.returns.iter().rev().take(20).copied().collect();
        eprintln!("{what}: {} updates, an actor's last 20 episodes average {:.1}", stats.gradient_steps, last.iter().sum::<f64>() / last.len() as f64);
    }
    // What the job learned, judged as a user would: the final policy, deterministic, on
    // 20 fresh episodes (random play lasts about 22 steps, the expert 500). The actors'
    // sampled episodes vary more: AIRL's last 20 at 48 k steps averaged 57–455 over seven
    // runs, since which actor's rollout comes first in an update depends on timing.
    // Measured (2026-12-21, five runs of this file, before it ran on threaded_job): the
    // final policy's return was 500 in 19 of 25 jobs; the others PPO 393, 478 and 498,
    // GAIL 402 and 140, AIRL 153.
    let mut env = if matches!(kind, OnPolicyJob::Recurrent) { CartPole::velocity_masked() } else { CartPole::new() };
    let eval = evaluate_policy(&mut env, &finished.learner.current_policy().expect("policy"), 20, 50_000).expect("evaluation");
    eprintln!("{what}: the final policy's deterministic return {:.1} ± {:.1}", eval.mean, eval.std);
    let bar = if matches!(kind, OnPolicyJob::Imitation(_)) { 100.0 } else { 150.0 };
    assert!(eval.mean > bar, "{what}: the final policy's deterministic returns {:?}", eval.returns);
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_file(demos);
}

#[test]
fn ppo_job_over_zenoh() {
    ppo_job_learns_and_actors_follow_new_policies(Transport::Zenoh, ReplayPlacement::WithLearner, OnPolicyJob::Ppo);
}

#[test]
fn ppo_job_over_iceoryx2_with_replay_behind_grpc() {
    ppo_job_learns_and_actors_follow_new_policies(Transport::Iceoryx2, ReplayPlacement::BehindGrpc, OnPolicyJob::Ppo);
}

#[test]
fn gail_job_over_zenoh() {
    ppo_job_learns_and_actors_follow_new_policies(Transport::Zenoh, ReplayPlacement::WithLearner, OnPolicyJob::Imitation("gail"));
}

#[test]
fn airl_job_over_iceoryx2_with_replay_behind_grpc() {
    ppo_job_learns_and_actors_follow_new_policies(Transport::Iceoryx2, ReplayPlacement::BehindGrpc, OnPolicyJob::Imitation("airl"));
}

#[test]
fn recurrent_ppo_job_over_iceoryx2_with_replay_behind_grpc() {
    ppo_job_learns_and_actors_follow_new_policies(Transport::Iceoryx2, ReplayPlacement::BehindGrpc, OnPolicyJob::Recurrent);
}
