//! The learner and replay processes `coordinator up` starts (`coordinator learner`,
//! `coordinator replay`). Both read the job's run configuration from the run directory.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use glidepath_actor::env::{CartPole, Env, GlideEnv, Pendulum, Space};
use glidepath_coordinator::auth::{Credentials, Tls};
use glidepath_coordinator::checkpoints::CheckpointClient;
use glidepath_actor::pilot::env::ApproachEnv;
use glidepath_coordinator::config::{AlgorithmSpec, EnvSpec, RunConfig};
use glidepath_learner::Policy;
use glidepath_learner::adversarial::Discriminator;
use glidepath_learner::learned_reward::{FrozenReward, LearnedReward};
use glidepath_learner::ppo::Ppo;
use glidepath_learner::recurrent_ppo::RecurrentPpo;
use glidepath_learner::td3::Td3;
use glidepath_learner::training_state::adam_state_version;
use glidepath_learner::trainer::{OnPolicy, PpoTrainer, Td3Trainer, TrainerStats, ppo_replay_service, td3_replay_service};
use glidepath_proto::v1::LearnerReport;
use glidepath_proto::v1::coordinator_client::CoordinatorClient;
use glidepath_proto::wire::{Limits, RefusalLog};
use tonic::service::interceptor::InterceptedService;
use glidepath_replay::{ActionCheck, Demonstrations, RemoteReplay, ReplayAccess, ReplayServer};

/// Refusals of one cause are logged at most this often (the first at once).
const REFUSAL_LOG_EVERY: Duration = Duration::from_secs(60);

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
        EnvSpec::CartPole => {
            let e = CartPole::new();
            (e.observation_space().clone(), e.action_space().clone())
        }
        EnvSpec::CartPoleNoVelocity => {
            let e = CartPole::velocity_masked();
            (e.observation_space().clone(), e.action_space().clone())
        }
        EnvSpec::Approach { .. } => ApproachEnv::spaces(),
    })
}

/// How the job's own processes verify the coordinator, where it serves TLS.
pub fn client_tls(config: &RunConfig) -> Result<Option<tonic::transport::ClientTlsConfig>> {
    config.grpc.tls.as_ref().map(|t| Tls::client(&t.ca_file, &t.server_name).context("grpc.tls")).transpose()
}

/// Serve the replay service until SIGTERM (or the coordinator's death, by the
/// parent-death signal).
pub fn replay(run_dir: &Path) -> Result<()> {
    let config = run_config(run_dir)?;
    let (obs, act_space) = spaces(&config.env)?;
    let (obs, act) = (obs.flat_dim(), act_space.flat_dim());
    // What this job's actors send: TD3/DDPG the normalised box, PPO a discrete index or
    // an unclipped Gaussian sample.
    let check = match (&config.algorithm, &act_space) {
        (AlgorithmSpec::Td3 { .. }, _) => ActionCheck::UnitBox,
        (_, Space::Discrete { n }) => ActionCheck::Discrete(*n),
        (_, Space::Box { .. }) => ActionCheck::Finite,
    };
    let service = match &config.algorithm {
        AlgorithmSpec::Td3 { .. } => td3_replay_service(&config.algorithm.td3()?, obs, act, Limits::default())?,
        AlgorithmSpec::Ppo { max_policy_lag, max_queued, .. } => ppo_replay_service(*max_policy_lag, *max_queued, obs, act, Limits::default())?,
        // Synchronous: rollouts of an older policy than the learner's are stale.
        AlgorithmSpec::RecurrentPpo { max_queued, .. } => ppo_replay_service(0, *max_queued, obs, act, Limits::default())?,
    }
    .with_action_check(check);
    let service = match config.imitation()? {
        Some((_, path)) => {
            let demos = Demonstrations::load(path).with_context(|| format!("loading the expert demonstrations {}", path.display()))?;
            eprintln!("replay: {} expert transitions ({} episodes) from {}", demos.len(), demos.episodes(), path.display());
            service.with_demonstrations(demos)?
        }
        None => service,
    };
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

/// Train from the replay service, publishing policies to the coordinator, until the
/// coordinator says stop.
pub fn learner(run_dir: &Path, coordinator: &str, threads: usize) -> Result<()> {
    glidepath_learner::set_threads(threads)?;
    // SIGTERM (a stop past its grace, or the coordinator's death by the parent-death
    // signal) saves what a restarted learner continues from, then exits.
    let terminated = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGTERM, terminated.clone()).context("installing the SIGTERM handler")?;
    let config = run_config(run_dir)?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let credentials = Credentials::from_env(config.grpc.token_file.as_deref()).context("the learner's tokens")?.with_tls(client_tls(&config)?);
    let mut checkpoints = runtime.block_on(CheckpointClient::connect(coordinator, credentials.clone()))?;
    let channel = runtime.block_on(credentials.endpoint(coordinator)?.connect()).with_context(|| format!("connecting to the coordinator at {coordinator}"))?;
    let coord = CoordinatorClient::with_interceptor(channel, credentials);
    // Versions continue above whatever the run already stored (a resumed or restarted
    // learner never reuses one).
    let latest = runtime.block_on(checkpoints.latest())?;
    let replay_url = format!("http://{}", config.grpc.replay);
    let replay = RemoteReplay::connect(&replay_url, Duration::from_secs(60))?.interrupted_by(terminated.clone());
    let mut link = Link { runtime, checkpoints, coord, last_report: Instant::now(), terminated };
    match &config.algorithm {
        AlgorithmSpec::Td3 { publish_every, .. } => td3_learner(&config, run_dir, *publish_every, latest.map_or(0, |i| i.version), replay, &mut link),
        AlgorithmSpec::Ppo { .. } | AlgorithmSpec::RecurrentPpo { .. } => {
            let restart_from = match latest {
                Some(info) => {
                    // The version the saved optimiser state goes with, where it is still
                    // stored: one before the newest if the learner died between publishing
                    // and saving. Else the newest, with Adam afresh.
                    let saved = adam_state_version(&run_dir.join("learner-state")).filter(|v| *v < info.version);
                    let from_saved = saved.and_then(|v| link.runtime.block_on(link.checkpoints.fetch(v)).ok());
                    let policy = match from_saved {
                        Some(p) => p,
                        None => link.runtime.block_on(link.checkpoints.fetch(info.version)).with_context(|| format!("fetching version {} to continue from", info.version))?,
                    };
                    Some((policy, info.version + 1))
                }
                None => None,
            };
            ppo_learner(&config, run_dir, restart_from, replay, &mut link)
        }
    }
}

/// The learner's gRPC links to the coordinator.
struct Link {
    runtime: tokio::runtime::Runtime,
    checkpoints: CheckpointClient,
    coord: CoordinatorClient<InterceptedService<tonic::transport::Channel, Credentials>>,
    last_report: Instant,
    terminated: Arc<AtomicBool>,
}

impl Link {
    fn publish(&mut self, policy: &Policy) -> Result<()> {
        self.runtime.block_on(self.checkpoints.publish(policy)).with_context(|| format!("publishing version {}", policy.meta.policy_version))?;
        Ok(())
    }

    fn terminated(&self) -> bool {
        self.terminated.load(Ordering::Relaxed)
    }

    /// Report progress about once a second; true when the coordinator says stop.
    fn report(&mut self, s: TrainerStats) -> Result<bool> {
        if self.last_report.elapsed() < Duration::from_secs(1) {
            return Ok(false);
        }
        self.last_report = Instant::now();
        let report = LearnerReport { gradient_steps: s.gradient_steps, policy_version: s.policy_version, transitions_seen: s.transitions, replay_ratio: s.replay_ratio };
        Ok(self.runtime.block_on(self.coord.report_learner(report))?.into_inner().stop)
    }
}

/// TD3/DDPG; the training state is saved to `RUN_DIR/learner-state/` and restored from it.
fn td3_learner(config: &RunConfig, run_dir: &Path, publish_every: u64, latest: u64, replay: RemoteReplay, link: &mut Link) -> Result<()> {
    let (obs, act) = spaces(&config.env)?;
    let mut td3 = Td3::new(config.algorithm.td3()?, &obs, &act, config.job.seed)?;
    let state_dir = run_dir.join("learner-state");
    if let Some(saved) = Td3::saved_state(&state_dir) {
        td3.load_training_state(&saved).with_context(|| format!("restoring the learner from {}", saved.display()))?;
        eprintln!("learner: restored from {} ({} gradient steps)", saved.display(), td3.gradient_steps);
    }
    let mut trainer = Td3Trainer::new(td3, replay, publish_every, latest + 1)?;
    link.publish(&trainer.current_policy()?).context("publishing the first policy")?;
    eprintln!("learner: published version {}; training", latest + 1);
    let state_every = Duration::from_secs_f64(config.checkpoints.learner_state_every_s);
    let mut last_save = Instant::now();
    loop {
        // One tick: train, publish, save now and then, report. Its result is looked at
        // after the termination flag: the SIGTERM of the coordinator's death comes as its
        // sockets (and the replay's) close, failing whatever the tick was doing.
        let outcome = (|| -> Result<bool> {
            let tick = trainer.run_for(Duration::from_millis(200))?;
            // Only the newest matters to actors; versions may skip numbers but never repeat.
            if let Some(p) = tick.published.last() {
                link.publish(p)?;
            }
            if last_save.elapsed() >= state_every {
                last_save = Instant::now();
                trainer.td3.save_training_state(&state_dir)?;
            }
            link.report(trainer.stats())
        })();
        if link.terminated() {
            trainer.td3.save_training_state(&state_dir)?;
            eprintln!("learner: terminated after {} gradient steps; training state saved", trainer.td3.gradient_steps);
            return Ok(());
        }
        if outcome? {
            trainer.td3.save_training_state(&state_dir)?;
            let s = trainer.stats();
            eprintln!("learner: stopping after {} gradient steps (version {})", s.gradient_steps, s.policy_version);
            return Ok(());
        }
    }
}

/// Where a GAIL / AIRL job's learner keeps its discriminator's reward network: what a
/// later stage's `[algorithm.learned_reward]` names, and what a restarted learner
/// continues from.
pub fn reward_file(run_dir: &Path) -> std::path::PathBuf {
    run_dir.join("reward.safetensors")
}

/// Where a GAIL / AIRL learner keeps its discriminator's Adam moments and random stream,
/// saved after each reward file they go with.
fn discriminator_state_dir(run_dir: &Path) -> std::path::PathBuf {
    run_dir.join("discriminator-state")
}

/// Save the discriminator's reward file, then the optimiser state that goes with it.
fn save_discriminator(d: &Discriminator, run_dir: &Path) -> Result<()> {
    d.model.save(&reward_file(run_dir)).context("saving the learned reward")?;
    d.save_optimizer_state(&discriminator_state_dir(run_dir)).context("saving the discriminator's optimizer state")
}

/// A job's `[algorithm.learned_reward]`, loaded and checked against its environment.
pub fn frozen_reward(config: &RunConfig) -> Result<Option<FrozenReward>> {
    let Some(spec) = config.learned_reward() else { return Ok(None) };
    let what = || format!("algorithm.learned_reward.file: {}", spec.file.display());
    let mut reward = LearnedReward::load(&spec.file).with_context(what)?;
    if let Some(form) = spec.form {
        reward.config.airl_reward = form;
    }
    let (obs, act) = spaces(&config.env)?;
    let head = glidepath_learner::networks::ActionHead::for_space(&act, "learned reward")?;
    if reward.obs_dim() != obs.flat_dim() || reward.head != head {
        bail!("{}: learned for {} observations and actions {:?}, the {} environment has {} and {:?}", what(), reward.obs_dim(), reward.head, config.env.name(), obs.flat_dim(), head);
    }
    Ok(Some(FrozenReward { reward, policy_entropy: spec.policy_entropy }))
}

/// PPO and recurrent PPO. A restarted or resumed learner continues from the newest stored
/// policy — its actor-critic, observation statistics and step count — with the Adam
/// moments, update count and random stream saved beside it (`RUN_DIR/learner-state/`),
/// and a GAIL / AIRL one from its saved reward network with the Adam moments and random
/// stream saved after it (`RUN_DIR/discriminator-state/`).
/// `restart_from`: the stored policy to continue from and the first version to publish
/// (above every stored one).
fn ppo_learner(config: &RunConfig, run_dir: &Path, restart_from: Option<(Policy, u64)>, mut replay: RemoteReplay, link: &mut Link) -> Result<()> {
    let (obs, act) = spaces(&config.env)?;
    let mut algorithm = match &config.algorithm {
        AlgorithmSpec::RecurrentPpo { .. } => OnPolicy::Recurrent(RecurrentPpo::new(config.recurrent_ppo()?, &obs, &act, config.job.seed)?),
        _ => OnPolicy::Ppo(Ppo::new(config.ppo()?, &obs, &act, config.job.seed)?),
    };
    // Adam's moments, the update count and the random stream, saved after every
    // publication beside the version they go with.
    let state_dir = run_dir.join("learner-state");
    let first = match &restart_from {
        Some((p, first)) => {
            let version = p.meta.policy_version;
            let steps = algorithm.restore_policy(p).with_context(|| format!("continuing from version {version}"))?;
            let optimizer = if adam_state_version(&state_dir).is_none() {
                "no saved optimizer state: Adam starts afresh".to_owned()
            } else {
                match algorithm.load_optimizer_state(&state_dir, version) {
                    Ok(Ok(())) => format!("Adam's moments, {} updates and the random stream restored", algorithm.updates()),
                    Ok(Err(other)) => format!("the saved optimizer state is version {other}'s: Adam starts afresh"),
                    // The policy is sound; losing the moments costs only a few updates.
                    Err(e) => format!("the saved optimizer state cannot be used ({e}): Adam starts afresh"),
                }
            };
            eprintln!("learner: continuing from version {version} ({steps} steps); {optimizer}");
            *first
        }
        None => 1,
    };
    let discriminator = match config.imitation()? {
        Some((adversarial, _)) => {
            let demos = replay.demonstrations()?.context("the replay service holds no expert demonstrations for this GAIL/AIRL job")?;
            eprintln!("learner: {} discriminator on {} expert transitions", config.algorithm.name(), demos.len());
            // A restarted learner continues from its policy: cloning again would undo it.
            let epochs = adversarial.generator_bc_epochs;
            if epochs > 0 && restart_from.is_none() {
                let loss = algorithm.pretrain_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, epochs, false)?;
                eprintln!("learner: generator pretrained by behaviour cloning, {epochs} epochs on {} expert transitions; last epoch's loss {loss:.4}", demos.len());
            }
            let mut d = Discriminator::new(adversarial, &obs, &act, demos, config.job.seed)?;
            let saved = reward_file(run_dir);
            if restart_from.is_some() && saved.exists() {
                d.restore(LearnedReward::load(&saved).with_context(|| format!("restoring the discriminator from {}", saved.display()))?)?;
                let optimizer = match d.load_optimizer_state(&discriminator_state_dir(run_dir)) {
                    Ok(Ok(())) => "Adam's moments and the random stream restored".to_owned(),
                    Ok(Err(other)) => format!("the saved optimizer state is round {other}'s: Adam starts afresh"),
                    Err(e) => format!("the saved optimizer state cannot be used ({e}): Adam starts afresh"),
                };
                eprintln!("learner: discriminator continues from {} ({} rounds); {optimizer}", saved.display(), d.rounds());
            }
            Some(d)
        }
        None => None,
    };
    if let Some(bc) = config.behaviour_cloning() {
        let demos = Demonstrations::load(&bc.demonstrations).with_context(|| format!("algorithm.behaviour_cloning.demonstrations: {}", bc.demonstrations.display()))?;
        // A restarted learner continues from its policy: cloning again would undo it.
        if restart_from.is_none() {
            let loss = algorithm.pretrain_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, bc.epochs, bc.from_cleared_states)?;
            eprintln!("learner: policy pretrained by behaviour cloning, {} epochs on {} expert transitions; last epoch's loss {loss:.4}", bc.epochs, demos.len());
        }
        // The kept loss is part of every update, a restarted learner's too.
        if bc.keep_coef > 0.0 {
            algorithm.keep_behaviour_cloning(&demos.obs, &demos.actions, &demos.dones, bc.keep_coef)?;
            eprintln!("learner: cloning loss kept beside PPO's in every update, weight {}", bc.keep_coef);
        }
    }
    let mut trainer = PpoTrainer::new(algorithm, replay, first, config.job.total_steps);
    if let Some(d) = discriminator {
        trainer = trainer.with_discriminator(d);
    }
    if let Some(r) = frozen_reward(config)? {
        let entropy = if r.policy_entropy { "with the policy's −log π" } else { "without −log π" };
        eprintln!("learner: training on the frozen learned reward of {} ({} discriminator rounds, {:?}, {entropy})", config.learned_reward().map_or(String::new(), |s| s.file.display().to_string()), r.reward.rounds, r.reward.config.airl_reward);
        trainer = trainer.with_frozen_reward(r);
    }
    let reward_every = Duration::from_secs_f64(config.checkpoints.learner_state_every_s);
    let mut last_reward_save = Instant::now();
    link.publish(&trainer.current_policy()?).context("publishing the first policy")?;
    trainer.algorithm.save_optimizer_state(&state_dir, first)?;
    eprintln!("learner: published version {first}; training");
    let mut refusals = RefusalLog::new(REFUSAL_LOG_EVERY);
    loop {
        // As in `td3_learner`: the termination flag first, then the tick's result.
        let outcome = (|| -> Result<bool> {
            let tick = trainer.run_for(Duration::from_millis(200))?;
            for line in tick.rejected.iter().filter_map(|r| refusals.note("a rollout", r, Instant::now())) {
                eprintln!("learner: {line}");
            }
            if let Some(p) = tick.published.last() {
                link.publish(p)?;
                trainer.algorithm.save_optimizer_state(&state_dir, p.meta.policy_version)?;
            }
            let s = trainer.stats();
            if let (Some(d), Some(_)) = (&trainer.last_round, tick.published.last()) {
                if s.gradient_steps % 10 == 0 {
                    eprintln!(
                        "learner: update {}: discriminator loss {:.3}, accuracy expert {:.2} / generated {:.2}, mean learned reward {:.3}",
                        s.gradient_steps, d.disc_loss, d.expert_accuracy, d.generator_accuracy, d.mean_learned_reward
                    );
                }
            }
            let stop = link.report(s)?;
            if let Some(d) = trainer.discriminator.as_ref().filter(|_| stop || last_reward_save.elapsed() >= reward_every) {
                last_reward_save = Instant::now();
                save_discriminator(d, run_dir)?;
            }
            Ok(stop)
        })();
        if link.terminated() {
            if let Some(d) = &trainer.discriminator {
                save_discriminator(d, run_dir)?;
            }
            eprintln!("learner: terminated after {} updates", trainer.stats().gradient_steps);
            return Ok(());
        }
        if outcome? {
            let s = trainer.stats();
            eprintln!("learner: stopping after {} updates (version {})", s.gradient_steps, s.policy_version);
            return Ok(());
        }
    }
}
