//! `coordinator`: runs Glidepath jobs.
//!
//! - `coordinator up [--config run.toml]`: start a whole job on this workstation.
//! - `coordinator status`: where a job stands (live over gRPC, or from its run directory).
//! - `coordinator eval --checkpoint …`: paper 004's metrics of a glide policy beside the
//!   classical baseline, with MCAP recordings and plots.
//! - `coordinator pilot import`: recorded ADS-B approaches to a runway → a PILOT data set.
//! - `coordinator learner` / `coordinator replay-service`: the processes `up` starts
//!   (hidden from `--help`).

mod eval;
mod interrupt;
mod pilot;
mod roles;
mod soak;
mod up;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use glidepath_coordinator::auth::{ClientArgs, Credentials};
use glidepath_coordinator::checkpoints::error_chain;
use glidepath_coordinator::job::render_status;
use glidepath_proto::v1::coordinator_client::CoordinatorClient;
use glidepath_proto::v1::{JobStatus, StatusRequest};
use prost::Message;

#[derive(Parser)]
#[command(about = "Glidepath coordinator: start, watch and serve training jobs")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start a job: replay, learner and actors as supervised processes. Without
    /// --config: the embedded glide job (coordinator/default-run.toml: PPO learns to
    /// glide the engine-off C172P onto the runway threshold, lined up).
    Up {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Where the job keeps its state (default runs/<job name>).
        #[arg(long)]
        run_dir: Option<PathBuf>,
        /// Continue the job in this run directory.
        #[arg(long, value_name = "RUN_DIR")]
        resume: Option<PathBuf>,
        /// Compute threads of the learner.
        #[arg(long, default_value_t = 1)]
        learner_threads: usize,
    },
    /// Where a job stands: asks the running coordinator, or reads the run directory's
    /// last status when it is not running.
    Status {
        #[arg(long, default_value = "http://127.0.0.1:50051")]
        coordinator: String,
        #[arg(long)]
        run_dir: Option<PathBuf>,
        #[command(flatten)]
        client: ClientArgs,
    },
    /// Run a whole job on two cores for a set time with faults injected (an actor
    /// SIGKILLed every --kill-actor-every-s, the learner once half-way, with
    /// --kill-replay the replay once at three quarters), sampling every
    /// process's RSS, the throughput and the accounting; fails on RSS growth over 10 %,
    /// a throughput drop over 20 % between windows, unaccounted transitions or a panic.
    /// Writes RUN_DIR/soak-report.md and soak.csv.
    Soak {
        /// The job (default: the embedded glide job, as `up` runs it).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long, default_value_t = 1800.0)]
        duration_s: f64,
        /// Not judged: memory and throughput settle (buffers fill, the learner starts).
        #[arg(long, default_value_t = 300.0)]
        warmup_s: f64,
        #[arg(long, default_value_t = 5.0)]
        sample_every_s: f64,
        /// Equal windows after the warm-up that RSS and throughput are compared over.
        #[arg(long, default_value_t = 5)]
        windows: usize,
        #[arg(long, default_value_t = 120.0)]
        kill_actor_every_s: f64,
        /// Leave the learner alone.
        #[arg(long)]
        no_learner_kill: bool,
        /// Also SIGKILL the replay once, at three quarters of the run.
        #[arg(long)]
        kill_replay: bool,
        /// The cores the job is bound to.
        #[arg(long, value_delimiter = ',', default_values_t = [0usize, 1])]
        cpus: Vec<usize>,
    },
    /// Relay TCP connections from --listen to --to, holding every byte for --delay-ms
    /// with a Gaussian --jitter-ms, in order: the latency `tc netem delay` adds, for
    /// kernels without netem. Runs until Ctrl-C or SIGTERM.
    Relay {
        #[arg(long)]
        listen: std::net::SocketAddr,
        #[arg(long)]
        to: std::net::SocketAddr,
        #[arg(long, default_value_t = 60.0)]
        delay_ms: f64,
        #[arg(long, default_value_t = 10.0)]
        jitter_ms: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Fly a glide policy and the Dubins baseline on the same episodes (paper 004's
    /// metrics table, mean ± std over seeds), an F-16 policy and the PID baseline on
    /// paper 003's scenarios (MCAP recordings and PNG plots), a transport-pitch policy
    /// and the pilot model that made its demonstrations (paper 001: check returns, time
    /// histories, learning curves, AIRL's reward map), or a ship-deck policy and the
    /// guidance baseline on the held-out moving-deck starts (paper 002: landings per sea
    /// state, touchdown errors and descent rates, MCAP recordings).
    Eval {
        /// A checkpoint directory, or a run directory (its best-scored checkpoint, else
        /// its latest).
        #[arg(long)]
        checkpoint: PathBuf,
        /// The run configuration (default: run.toml of the checkpoint's run).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 300)]
        episodes: usize,
        #[arg(long, default_value_t = 3)]
        seeds: usize,
        #[arg(long, default_value = "eval-report")]
        out: PathBuf,
        /// Episodes per controller recorded to MCAP and drawn in the trajectory plots
        /// (F-16: per scenario; --seeds is ignored, the starts are the same for both).
        #[arg(long, default_value_t = 8)]
        record: usize,
        /// Paper 001: other seeds' run directories, drawn with this run's in the learning
        /// curve (mean, min and max over the runs).
        #[arg(long, value_delimiter = ',')]
        compare: Vec<PathBuf>,
    },
    /// PILOT (paper 000): import recorded ADS-B approaches, run the whole pipeline,
    /// evaluate a policy on held-out flights.
    Pilot {
        #[command(subcommand)]
        command: PilotCommand,
    },
    /// Expert demonstrations for imitation jobs.
    Demos {
        #[command(subcommand)]
        command: DemosCommand,
    },
    /// The learner process (started by `up`).
    #[command(hide = true)]
    Learner {
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long)]
        coordinator: String,
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// The replay-buffer process (started by `up`).
    #[command(hide = true)]
    ReplayService {
        #[arg(long)]
        run_dir: PathBuf,
    },
    /// Re-simulate episode K of a glide recording (`coordinator eval`'s agent.mcap and
    /// baseline.mcap, the demo's --mcap) from its configuration, seed and actions, and
    /// check that every step's state equals the recording bit for bit.
    Replay {
        file: PathBuf,
        #[arg(long, default_value_t = 0)]
        episode: u32,
    },
}

#[derive(Subcommand)]
enum DemosCommand {
    /// Paper 001: fly the human pilot model (McRuer form: 0.25 s delay, 0.1 s
    /// neuromuscular lag, perception noise) on a `transport_pitch` job's task and write
    /// the demonstrations its `[algorithm.imitation]` reads (or --out); prints each
    /// episode's check return.
    Record {
        #[command(flatten)]
        demos: DemosArgs,
    },
    /// Paper 001: fly a `transport_pitch` job's task yourself in this terminal (↑/k nose
    /// down, ↓/j nose up, space back to trim, q stop) at Ts = 0.05 s, and write the
    /// demonstrations its `[algorithm.imitation]` reads (or --out). A flight stopped
    /// early, or whose input is lost, is kept as NAME.partial.mcap, marked partial.
    Fly {
        #[command(flatten)]
        demos: DemosArgs,
        /// Elevator command per key press, degrees.
        #[arg(long, default_value_t = 0.25)]
        step_deg: f64,
    },
}

/// The job, the episodes and where the demonstrations go, for both recorders.
#[derive(clap::Args)]
struct DemosArgs {
    #[arg(long)]
    config: PathBuf,
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    #[arg(long, default_value_t = 10_000)]
    seed: u64,
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace an existing file.
    #[arg(long)]
    overwrite: bool,
}

impl DemosArgs {
    fn record_args(self) -> glidepath_coordinator::pitch_demos::RecordArgs {
        glidepath_coordinator::pitch_demos::RecordArgs { config: self.config, episodes: self.episodes, seed: self.seed, out: self.out, overwrite: self.overwrite, pilot: Default::default() }
    }
}

/// Each episode's check return, by its seed.
fn print_returns(returns: &[f64], seed: u64) {
    for (i, ret) in returns.iter().enumerate() {
        println!("episode {i} (seed {}): check return {ret:.4}", seed + i as u64);
    }
}

#[derive(Subcommand)]
enum PilotCommand {
    /// Cut the approaches to one or more runways out of an ADS-B file (OpenSky /
    /// `traffic` CSV, gzip allowed), clean and resample them, split them by flight, and
    /// write OUT/dataset.json and OUT/import-report.txt (what was kept and dropped, and
    /// why, the grid, the empirical MDP and how random play fares in it).
    Import(glidepath_coordinator::pilot::ImportArgs),
    /// The whole PILOT pipeline for one or more runways, each stage a `coordinator up`
    /// job: import (OUT/dataset.json, the MDP, the expert demonstrations), AIRL
    /// (deploy/pilot-airl.toml, in OUT/airl), recurrent PPO on the frozen learned reward
    /// (deploy/pilot-rppo.toml, in OUT/rppo), then `pilot eval` of the R-PPO policy on
    /// each evaluated runway (OUT/eval-RUNWAY) and OUT/pilot-report.md.
    Run {
        /// The import, as for `pilot import`.
        #[command(flatten)]
        import: glidepath_coordinator::pilot::ImportArgs,
        /// The runways evaluated (default: every pooled runway with held-out flights).
        #[arg(long, value_delimiter = ',')]
        evaluate: Vec<String>,
        /// Environment steps of the AIRL stage (default: the preset's).
        #[arg(long)]
        airl_steps: Option<u64>,
        /// Environment steps of the recurrent-PPO stage (default: the preset's).
        #[arg(long)]
        rppo_steps: Option<u64>,
        #[arg(long, default_value_t = 500)]
        rollouts: usize,
        /// Compute threads of each stage's learner.
        #[arg(long, default_value_t = 1)]
        learner_threads: usize,
        /// Where each stage's coordinator serves gRPC (`coordinator status --coordinator
        /// http://ADDR` watches it).
        #[arg(long, default_value = "127.0.0.1:50051")]
        grpc: String,
        /// Where each stage's replay service serves the learner.
        #[arg(long, default_value = "127.0.0.1:50052")]
        replay_grpc: String,
        /// Cross-validate: run the pipeline for every fold of `--folds K` (into
        /// OUT/fold-I) and write OUT/pilot-cv.md, every fold's figures and the pooled ones.
        #[arg(long, requires = "folds", conflicts_with = "fold")]
        all_folds: bool,
    },
    /// Paper 000 §7 on one runway's held-out flights: rollouts of a trained PILOT policy,
    /// of the behaviour-cloning baseline and of two trivial controllers (most frequent
    /// action; random allowed action), from the recorded and from perturbed starts; their
    /// altitude, speed, vertical-speed, glide-slope and cross-track profiles against the
    /// recorded approaches' P10–P90 bands, how the rollouts ended, and how the learned
    /// reward ranks the experts' actions. Writes OUT/pilot-eval.md and one PNG per
    /// variable.
    Eval {
        /// A checkpoint directory, or a run directory (its best-scored checkpoint, else
        /// its latest).
        #[arg(long)]
        checkpoint: PathBuf,
        /// The run configuration (default: run.toml of the checkpoint's run).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        runway: String,
        #[arg(long, default_value_t = 500)]
        rollouts: usize,
        #[arg(long, default_value = "pilot-eval")]
        out: PathBuf,
        /// Sample the policy's actions (default: the most likely one).
        #[arg(long)]
        stochastic: bool,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Up { config, run_dir, resume, learner_threads } => up::up(up::UpArgs { config, run_dir, resume, learner_threads }).map(|_| ()),
        Command::Soak { config, run_dir, duration_s, warmup_s, sample_every_s, windows, kill_actor_every_s, no_learner_kill, kill_replay, cpus } => {
            let passed = soak::soak(soak::SoakArgs { config, run_dir: run_dir.clone(), duration_s, warmup_s, sample_every_s, windows, kill_actor_every_s, kill_learner: !no_learner_kill, kill_replay, cpus })?;
            if !passed {
                anyhow::bail!("the soak failed: {}", run_dir.join("soak-report.md").display());
            }
            Ok(())
        }
        Command::Relay { listen, to, delay_ms, jitter_ms, seed } => {
            interrupt::listen();
            let relay = glidepath_coordinator::delay_relay::DelayRelay::spawn(glidepath_coordinator::delay_relay::RelayConfig { listen, forward: to, delay_ms, jitter_ms, seed })?;
            eprintln!("relaying {} → {to}, {delay_ms} ms ± {jitter_ms} ms each way", relay.local_addr());
            while !interrupt::interrupted() {
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            eprintln!("relayed {} bytes", relay.relayed_bytes());
            Ok(())
        }
        Command::Status { coordinator, run_dir, client } => status(&coordinator, run_dir, client.credentials(&coordinator)?),
        Command::Eval { checkpoint, config, episodes, seeds, out, record, compare } => eval::eval(glidepath_coordinator::glide_eval::EvalArgs { checkpoint, config, episodes, seeds, out, record }, &compare),
        Command::Pilot { command: PilotCommand::Import(args) } => Ok(pilot::print_written(&glidepath_coordinator::pilot::import(&args)?)),
        Command::Pilot { command: PilotCommand::Run { import, evaluate, airl_steps, rppo_steps, rollouts, learner_threads, grpc, replay_grpc, all_folds } } => {
            pilot::run(pilot::RunArgs { import, evaluate, airl_steps, rppo_steps, rollouts, learner_threads, grpc, replay_grpc, all_folds })
        }
        Command::Pilot { command: PilotCommand::Eval { checkpoint, config, runway, rollouts, out, stochastic } } => {
            // Alone, Ctrl-C ends the process: nothing to ask between rollouts.
            let args = glidepath_coordinator::pilot::EvalArgs { checkpoint, config, runway, rollouts, out, stochastic };
            Ok(pilot::print_written(&glidepath_coordinator::pilot::eval(&args, &|| false)?.written))
        }
        Command::Demos { command: DemosCommand::Record { demos } } => {
            let args = demos.record_args();
            let r = glidepath_coordinator::pitch_demos::record_pilot_model(&args)?;
            print_returns(&r.returns, args.seed);
            let mean = r.returns.iter().sum::<f64>() / r.returns.len() as f64;
            println!("{} transitions of {} episodes written to {}; mean check return {mean:.4}", r.transitions, r.returns.len(), r.path.display());
            Ok(())
        }
        Command::Demos { command: DemosCommand::Fly { demos, step_deg } } => {
            use std::io::Write;
            let args = demos.record_args();
            let r = {
                let mut keyboard = glidepath_coordinator::manual_flight::Keyboard::open().context("the terminal's keyboard (raw mode)")?;
                let mut stdout = std::io::stdout();
                glidepath_coordinator::pitch_demos::record_manual(&args, step_deg, &mut keyboard, &mut |line| {
                    let _ = write!(stdout, "{line}");
                    let _ = stdout.flush();
                })?
            };
            println!();
            print_returns(&r.recorded.returns, args.seed);
            println!("{} transitions written to {} ({:?})", r.recorded.transitions, r.recorded.path.display(), r.end);
            Ok(())
        }
        Command::Learner { run_dir, coordinator, threads } => roles::learner(&run_dir, &coordinator, threads),
        Command::ReplayService { run_dir } => roles::replay(&run_dir),
        Command::Replay { file, episode } => replay(&file, episode),
    }
}

fn replay(file: &Path, episode: u32) -> Result<()> {
    use glidepath_actor::resimulation::{read_episode, resimulate, Resimulation};
    let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
    let recorded = read_episode(&bytes, episode).with_context(|| format!("{}", file.display()))?;
    match resimulate(&recorded).with_context(|| format!("re-simulating episode {episode} of {}", file.display()))? {
        Resimulation::Identical { steps } => {
            println!("episode {episode} of {} (seed {}): {steps} steps re-simulated, every state identical bit for bit", file.display(), recorded.start.seed);
            Ok(())
        }
        Resimulation::Differs { step, field, recorded, simulated } => {
            bail!("episode {episode} of {} differs first at step {step} (0 is the reset): {field} recorded {recorded:e}, simulated {simulated:e}", file.display())
        }
        Resimulation::Length { recorded, simulated } => {
            bail!("episode {episode} of {}: the recording has {recorded} steps, the re-simulation ended after {simulated}", file.display())
        }
    }
}

fn status(coordinator: &str, run_dir: Option<PathBuf>, credentials: Credentials) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let endpoint = credentials.endpoint(coordinator).with_context(|| format!("--coordinator {coordinator}"))?;
    // Why no live status came, for the message when there is no file to fall back on
    // (a refused certificate reads differently from a stopped job).
    let (live, unreachable) = runtime.block_on(async {
        let channel = match endpoint.connect().await {
            Ok(c) => c,
            Err(e) => return (None, error_chain(&e)),
        };
        match CoordinatorClient::with_interceptor(channel, credentials).status(StatusRequest {}).await {
            Ok(r) => (Some(Ok(r.into_inner())), String::new()),
            // A coordinator that answers but refuses is not a stopped job.
            Err(s) if s.code() == tonic::Code::Unauthenticated => (Some(Err(anyhow::anyhow!("{coordinator}: {}", s.message()))), String::new()),
            Err(s) => (None, s.message().to_owned()),
        }
    });
    let live = live.transpose()?;
    let status = match (live, run_dir) {
        (Some(s), _) => s,
        (None, Some(dir)) => {
            let path = dir.join("status.pb");
            let bytes = std::fs::read(&path).with_context(|| format!("no coordinator answers at {coordinator} ({unreachable}), and {} cannot be read", path.display()))?;
            JobStatus::decode(bytes.as_slice()).with_context(|| format!("{} is not a job status", path.display()))?
        }
        (None, None) => anyhow::bail!("no coordinator answers at {coordinator} ({unreachable}); give --run-dir to read a stopped job's last status"),
    };
    println!("{}", render_status(&status));
    Ok(())
}
