//! `coordinator eval --checkpoint … --episodes 300`: fly a trained glide policy and the
//! classical Dubins baseline on the same episodes (seeds × episodes each, same start
//! seeds), print paper 004's metrics table (Tables 5–8) as mean ± std over seeds, and
//! write MCAP recordings and PNG plots.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use glidepath_actor::demo::{Flight, evaluate, mean_std};
use glidepath_actor::env::{GlideEnv, Tunable};
use glidepath_actor::guidance::DubinsGuidance;
use glidepath_actor::record::EpisodeRecorder;
use glidepath_coordinator::config::{EnvSpec, RunConfig};
use glidepath_coordinator::store::CheckpointStore;
use glidepath_learner::Policy;
use glidepath_learner::plots::curves;
use rand::SeedableRng;

pub struct EvalArgs {
    pub checkpoint: PathBuf,
    pub config: Option<PathBuf>,
    pub episodes: usize,
    pub seeds: usize,
    pub out: PathBuf,
    /// Episodes per controller written to MCAP and drawn in the trajectory plots.
    pub record: usize,
}

/// Evaluation seeds start far from any training seed.
const EVAL_SEED: u64 = 1_000_000;

/// A checkpoint directory, or a run directory (its best-scored checkpoint, else its
/// latest), and the run configuration beside it.
pub fn locate(checkpoint: &Path, config: Option<&Path>) -> Result<(PathBuf, RunConfig)> {
    let (dir, run_dir) = if checkpoint.join("metadata.toml").exists() {
        (checkpoint.to_path_buf(), checkpoint.parent().and_then(Path::parent).map(Path::to_path_buf))
    } else if checkpoint.join("checkpoints").is_dir() {
        // The best-scored version, else the latest (opening the store checks every hash);
        // read only, since the job may still be writing it.
        let root = checkpoint.join("checkpoints");
        let store = CheckpointStore::open_read_only(&root)?;
        let version = store.best().or_else(|| store.latest().map(|i| i.version)).with_context(|| format!("{} holds no checkpoint", checkpoint.display()))?;
        (root.join(format!("v{version:010}")), Some(checkpoint.to_path_buf()))
    } else {
        bail!("{} is neither a checkpoint directory (metadata.toml) nor a run directory (checkpoints/)", checkpoint.display());
    };
    let config_path = match (config, &run_dir) {
        (Some(c), _) => c.to_path_buf(),
        (None, Some(r)) => r.join("run.toml"),
        (None, None) => bail!("give --config: no run directory around {}", checkpoint.display()),
    };
    Ok((dir, RunConfig::load(&config_path)?))
}

/// The table's rows: paper 004's metrics (Tables 5–8), then how the arrivals at the
/// target were flown (a landing is judged there: lined up, on the centreline, sink, speed,
/// height in hand).
const ROWS: [&str; 11] = [
    "At-target (%)",
    "Lined up: at-target within the heading tolerance (%)",
    "On-track, incl. at-target (%)",
    "Distance to target when on-track (km)",
    "Heading error, all episodes (°)",
    "Heading error at the target (°)",
    "Cross-track error at the target (m)",
    "Sink rate at the target (ft/min)",
    "Airspeed at the target (KIAS)",
    "Height left at the target (ft)",
    "Reward",
];

/// One seed's row values; a mean over no episodes (no arrival) is NaN.
fn rates(flights: &[Flight]) -> [f64; ROWS.len()] {
    let n = flights.len().max(1) as f64;
    let on_track: Vec<f64> = flights.iter().filter(|f| f.metrics.on_track).map(|f| f.metrics.distance_km).collect();
    let arrived: Vec<_> = flights.iter().filter(|f| f.metrics.at_target).map(|f| f.metrics).collect();
    let at_target = |value: &dyn Fn(&glidepath_actor::env::EpisodeMetrics) -> f64| mean_std(&arrived.iter().map(value).collect::<Vec<_>>()).0;
    [
        100.0 * arrived.len() as f64 / n,
        100.0 * arrived.iter().filter(|m| m.lined_up).count() as f64 / n,
        100.0 * on_track.len() as f64 / n,
        mean_std(&on_track).0,
        flights.iter().map(|f| f.metrics.heading_error_deg).sum::<f64>() / n,
        at_target(&|m| m.heading_error_deg),
        at_target(&|m| m.cross_track_m.abs()),
        at_target(&|m| m.sink_rate_fpm),
        at_target(&|m| m.airspeed_kt),
        at_target(&|m| m.height_ft),
        flights.iter().map(|f| f.metrics.episode_return).sum::<f64>() / n,
    ]
}

pub fn eval(args: EvalArgs) -> Result<()> {
    if args.seeds == 0 || args.episodes < args.seeds {
        bail!("--episodes ({}) must be at least --seeds ({}) and --seeds at least 1", args.episodes, args.seeds);
    }
    let (checkpoint, config) = locate(&args.checkpoint, args.config.as_deref())?;
    let EnvSpec::Glide { glide } = &config.env else { bail!("coordinator eval flies glide policies; this run's environment is {}", config.env.name()) };
    let policy = Policy::load(&checkpoint).with_context(|| format!("loading {}", checkpoint.display()))?;
    let mut env = GlideEnv::new(glide.clone())?;
    // Evaluate at the curriculum's final (hardest) settings, as the paper does.
    if let Some(c) = config.curriculum()? {
        if let Some(last) = c.phases.last() {
            env.apply_settings(&last.settings)?;
        }
    }
    policy.check_spaces(glidepath_actor::env::Env::observation_space(&env), glidepath_actor::env::Env::action_space(&env))?;
    std::fs::create_dir_all(&args.out)?;
    let per_seed = args.episodes / args.seeds;
    let guidance = DubinsGuidance::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (mut agent, mut baseline): (Vec<Vec<Flight>>, Vec<Vec<Flight>>) = (Vec::new(), Vec::new());
    for s in 0..args.seeds {
        let seed = EVAL_SEED + (s * per_seed) as u64;
        let record = |name: &str| -> Result<Option<EpisodeRecorder<BufWriter<File>>>> {
            if s > 0 || args.record == 0 {
                return Ok(None);
            }
            let path = args.out.join(format!("{name}.mcap"));
            Ok(Some(EpisodeRecorder::new(BufWriter::new(File::create(&path).with_context(|| format!("creating {}", path.display()))?))?))
        };
        // The first `record` episodes of seed 0 are recorded; the rest are flown unrecorded.
        let n_rec = if s == 0 { args.record.min(per_seed) } else { 0 };
        let mut fly = |name: &str, act: &mut dyn FnMut(&GlideEnv, &[f32]) -> Result<Vec<f32>, String>| -> Result<Vec<Flight>> {
            let mut rec = record(name)?;
            let mut flights = evaluate(&mut env, n_rec, seed, rec.as_mut(), &mut *act)?;
            if let Some(r) = rec {
                r.finish()?;
            }
            flights.extend(evaluate::<std::io::Cursor<Vec<u8>>>(&mut env, per_seed - n_rec, seed + n_rec as u64, None, &mut *act)?);
            Ok(flights)
        };
        let mut state = policy.initial_state();
        agent.push(fly("agent", &mut |_, obs| policy.act(obs, &mut state, false, true, &mut rng).map_err(|e| e.to_string()))?);
        baseline.push(fly("baseline", &mut |e, _| Ok(guidance.act(e)))?);
    }
    print_table(&args, &checkpoint, &policy, &agent, &baseline);
    plots(&args.out, &agent, &baseline, args.record)?;
    println!("\nwrote {}: agent.mcap, baseline.mcap, top_view.png, altitude.png, success_vs_distance.png", args.out.display());
    Ok(())
}

fn print_table(args: &EvalArgs, checkpoint: &Path, policy: &Policy, agent: &[Vec<Flight>], baseline: &[Vec<Flight>]) {
    let per_seed = args.episodes / args.seeds;
    println!("Evaluation of {} (policy version {}, {} training steps)", checkpoint.display(), policy.meta.policy_version, policy.meta.training_step);
    println!("{} seeds × {per_seed} episodes each, mean ± std over seeds (paper 004 Tables 5–8)\n", args.seeds);
    println!("| metric | agent | Dubins baseline |");
    println!("|---|---|---|");
    let per_seed_rates = |runs: &[Vec<Flight>]| runs.iter().map(|r| rates(r)).collect::<Vec<_>>();
    let (a, b) = (per_seed_rates(agent), per_seed_rates(baseline));
    // A seed without an on-track episode (or an arrival) has no value in those rows: it is
    // left out of that row's mean, and a row no seed has reads "—".
    let cell = |runs: &[[f64; ROWS.len()]], i: usize| {
        let values: Vec<f64> = runs.iter().map(|r| r[i]).filter(|v| v.is_finite()).collect();
        if values.is_empty() {
            return "—".to_string();
        }
        let (m, sd) = mean_std(&values);
        if values.len() < runs.len() { format!("{m:.2} ± {sd:.2} ({} of {} seeds)", values.len(), runs.len()) } else { format!("{m:.2} ± {sd:.2}") }
    };
    for (i, name) in ROWS.iter().enumerate() {
        println!("| {name} | {} | {} |", cell(&a, i), cell(&b, i));
    }
}

fn plots(out: &Path, agent: &[Vec<Flight>], baseline: &[Vec<Flight>], samples: usize) -> Result<()> {
    let sample = |runs: &[Vec<Flight>], name: &str, f: &dyn Fn(&[f32; 3]) -> (f64, f64)| -> Vec<(String, Vec<(f64, f64)>)> {
        runs.first().map_or(&[][..], |r| &r[..samples.min(r.len())]).iter().enumerate().map(|(i, fl)| (format!("{name} {i}"), fl.track.iter().map(f).collect())).collect()
    };
    // Top view: east-ish (y, right of the runway) against along-runway x, km.
    let top = |p: &[f32; 3]| (f64::from(p[1]) / 1000.0, f64::from(p[0]) / 1000.0);
    let mut series = sample(agent, "agent", &top);
    series.extend(sample(baseline, "baseline", &top));
    curves(&out.join("top_view.png"), "Top view (runway frame, target at 0,0)", "cross-runway y (km)", "along-runway x (km)", &series, None)?;
    let profile = |p: &[f32; 3]| (f64::from(p[0]).hypot(f64::from(p[1])) / 1000.0, f64::from(p[2]) * 3.28084);
    let mut series = sample(agent, "agent", &profile);
    series.extend(sample(baseline, "baseline", &profile));
    curves(&out.join("altitude.png"), "Altitude profile", "horizontal distance to target (km)", "height above target (ft)", &series, None)?;
    // Success against start distance, in 0.25 km bins.
    let by_distance = |runs: &[Vec<Flight>]| -> Vec<(f64, f64)> {
        let flights: Vec<&Flight> = runs.iter().flatten().collect();
        let top = flights.iter().map(|f| f.start_distance_km).fold(0.0, f64::max);
        let bins = ((top / 0.25).ceil() as usize).max(1);
        (0..bins)
            .filter_map(|b| {
                let inside: Vec<&&Flight> = flights.iter().filter(|f| ((f.start_distance_km / 0.25) as usize).min(bins - 1) == b).collect();
                (!inside.is_empty()).then(|| ((b as f64 + 0.5) * 0.25, 100.0 * inside.iter().filter(|f| f.metrics.at_target).count() as f64 / inside.len() as f64))
            })
            .collect()
    };
    curves(&out.join("success_vs_distance.png"), "At-target rate by start distance", "start distance to target (km)", "at-target (%)", &[("agent".into(), by_distance(agent)), ("Dubins baseline".into(), by_distance(baseline))], None)?;
    Ok(())
}
