//! `coordinator eval`: fly a trained glide policy and the classical Dubins baseline on
//! the same episodes (seeds × episodes each, the same start seeds), paper 004's metrics
//! table (Tables 5–8) as mean ± std over seeds beside how the arrivals were flown, MCAP
//! recordings and PNG plots.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use glidepath_actor::demo::{FlightError, Flight, evaluate, mean_std};
use glidepath_actor::env::{Env, EnvError, GlideEnv, Tunable};
use glidepath_actor::guidance::DubinsGuidance;
use glidepath_actor::record::{EpisodeRecorder, RecordError};
use glidepath_learner::Policy;
use glidepath_learner::checkpoint::CheckpointError;
use glidepath_learner::plots::{PlotError, curves};
use rand::SeedableRng;

use crate::config::{RunConfigError, EnvSpec, RunConfig};
use crate::store::{CheckpointStore, StoreError};

#[derive(Clone, Debug)]
pub struct EvalArgs {
    pub checkpoint: PathBuf,
    pub config: Option<PathBuf>,
    pub episodes: usize,
    pub seeds: usize,
    pub out: PathBuf,
    /// Episodes per controller written to MCAP and drawn in the trajectory plots.
    pub record: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum GlideEvalError {
    #[error("--episodes ({episodes}) must be at least --seeds ({seeds}) and --seeds at least 1")]
    Counts { episodes: usize, seeds: usize },
    #[error("{0} is neither a checkpoint directory (metadata.toml) nor a run directory (checkpoints/)")]
    NotACheckpoint(PathBuf),
    #[error("{0} holds no checkpoint")]
    NoCheckpoint(PathBuf),
    #[error("give --config: no run directory around {0}")]
    NoConfig(PathBuf),
    #[error("coordinator eval flies glide policies; this run's environment is {0}")]
    NotGlide(&'static str),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Config(#[from] RunConfigError),
    #[error("loading {path}")]
    Load { path: PathBuf, source: CheckpointError },
    #[error("the policy does not fit the environment")]
    Spaces(#[source] CheckpointError),
    #[error("the environment")]
    Env(#[from] EnvError),
    #[error("flying the episodes")]
    Fly(#[from] FlightError),
    #[error("recording")]
    Record(#[from] RecordError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("cannot create {path}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// Evaluation seeds start far from any training seed.
pub const EVAL_SEED: u64 = 1_000_000;

/// A checkpoint directory, or a run directory (its best-scored checkpoint, else its
/// latest), and the run configuration beside it (or `config`).
pub fn locate(checkpoint: &Path, config: Option<&Path>) -> Result<(PathBuf, RunConfig), GlideEvalError> {
    let (dir, run_dir) = if checkpoint.join("metadata.toml").exists() {
        (checkpoint.to_path_buf(), checkpoint.parent().and_then(Path::parent).map(Path::to_path_buf))
    } else if checkpoint.join("checkpoints").is_dir() {
        // The best-scored version, else the latest (opening the store checks every hash);
        // read only, since the job may still be writing it.
        let root = checkpoint.join("checkpoints");
        let store = CheckpointStore::open_read_only(&root)?;
        let version = store.best().or_else(|| store.latest().map(|i| i.version)).ok_or_else(|| GlideEvalError::NoCheckpoint(checkpoint.to_path_buf()))?;
        (root.join(format!("v{version:010}")), Some(checkpoint.to_path_buf()))
    } else {
        return Err(GlideEvalError::NotACheckpoint(checkpoint.to_path_buf()));
    };
    let config_path = match (config, &run_dir) {
        (Some(c), _) => c.to_path_buf(),
        (None, Some(r)) => r.join("run.toml"),
        (None, None) => return Err(GlideEvalError::NoConfig(checkpoint.to_path_buf())),
    };
    Ok((dir, RunConfig::load(&config_path)?))
}

/// The table's rows: paper 004's metrics (Tables 5–8), then how the arrivals at the
/// target were flown (a landing is judged there: lined up, on the centreline, sink, speed,
/// height in hand).
pub const ROWS: [&str; 11] = [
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
pub fn rates(flights: &[Flight]) -> [f64; ROWS.len()] {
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

/// What an evaluation flew: per seed, the agent's and the baseline's episodes.
pub struct Evaluation {
    pub checkpoint: PathBuf,
    pub policy_version: u64,
    pub training_step: u64,
    pub agent: Vec<Vec<Flight>>,
    pub baseline: Vec<Vec<Flight>>,
}

/// Fly the policy and the baseline; the first `record` episodes of the first seed go to
/// `out/agent.mcap` and `out/baseline.mcap`, and the plots to `out/`.
pub fn eval(args: &EvalArgs) -> Result<Evaluation, GlideEvalError> {
    if args.seeds == 0 || args.episodes < args.seeds {
        return Err(GlideEvalError::Counts { episodes: args.episodes, seeds: args.seeds });
    }
    let (checkpoint, config) = locate(&args.checkpoint, args.config.as_deref())?;
    let EnvSpec::Glide { glide } = &config.env else { return Err(GlideEvalError::NotGlide(config.env.name())) };
    let policy = Policy::load(&checkpoint).map_err(|source| GlideEvalError::Load { path: checkpoint.clone(), source })?;
    let mut env = GlideEnv::new(glide.clone())?;
    // Evaluate at the curriculum's final (hardest) settings, as the paper does.
    if let Some(c) = config.curriculum()? {
        if let Some(last) = c.phases.last() {
            env.apply_settings(&last.settings)?;
        }
    }
    policy.check_spaces(env.observation_space(), env.action_space()).map_err(GlideEvalError::Spaces)?;
    std::fs::create_dir_all(&args.out).map_err(|source| GlideEvalError::Io { path: args.out.clone(), source })?;
    let per_seed = args.episodes / args.seeds;
    let guidance = DubinsGuidance::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (mut agent, mut baseline): (Vec<Vec<Flight>>, Vec<Vec<Flight>>) = (Vec::new(), Vec::new());
    for s in 0..args.seeds {
        let seed = EVAL_SEED + (s * per_seed) as u64;
        let record = |name: &str| -> Result<Option<EpisodeRecorder<BufWriter<File>>>, GlideEvalError> {
            if s > 0 || args.record == 0 {
                return Ok(None);
            }
            let path = args.out.join(format!("{name}.mcap"));
            let file = File::create(&path).map_err(|source| GlideEvalError::Io { path: path.clone(), source })?;
            Ok(Some(EpisodeRecorder::new(BufWriter::new(file))?))
        };
        // The first `record` episodes of seed 0 are recorded; the rest are flown unrecorded.
        let n_rec = if s == 0 { args.record.min(per_seed) } else { 0 };
        let mut fly = |name: &str, act: &mut dyn FnMut(&GlideEnv, &[f32]) -> Result<Vec<f32>, String>| -> Result<Vec<Flight>, GlideEvalError> {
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
    plots(&args.out, &agent, &baseline, args.record)?;
    Ok(Evaluation { checkpoint, policy_version: policy.meta.policy_version, training_step: policy.meta.training_step, agent, baseline })
}

impl Evaluation {
    /// The metrics table, Markdown: a row per [`ROWS`], each cell mean ± std over seeds.
    pub fn table(&self) -> String {
        let (seeds, per_seed) = (self.agent.len(), self.agent.first().map_or(0, Vec::len));
        let mut out = format!("Evaluation of {} (policy version {}, {} training steps)\n", self.checkpoint.display(), self.policy_version, self.training_step);
        out += &format!("{seeds} seeds × {per_seed} episodes each, mean ± std over seeds (paper 004 Tables 5–8)\n\n");
        out += "| metric | agent | Dubins baseline |\n|---|---|---|\n";
        let per_seed_rates = |runs: &[Vec<Flight>]| runs.iter().map(|r| rates(r)).collect::<Vec<_>>();
        let (a, b) = (per_seed_rates(&self.agent), per_seed_rates(&self.baseline));
        for (i, name) in ROWS.iter().enumerate() {
            out += &format!("| {name} | {} | {} |\n", cell(&a, i), cell(&b, i));
        }
        out
    }
}

/// Row `i` over seeds. A seed without an on-track episode (or an arrival) has no value in
/// those rows: it is left out of that row's mean, and a row no seed has reads "—".
fn cell(runs: &[[f64; ROWS.len()]], i: usize) -> String {
    let values: Vec<f64> = runs.iter().map(|r| r[i]).filter(|v| v.is_finite()).collect();
    if values.is_empty() {
        return "—".to_string();
    }
    let (m, sd) = mean_std(&values);
    if values.len() < runs.len() { format!("{m:.2} ± {sd:.2} ({} of {} seeds)", values.len(), runs.len()) } else { format!("{m:.2} ± {sd:.2}") }
}

fn plots(out: &Path, agent: &[Vec<Flight>], baseline: &[Vec<Flight>], samples: usize) -> Result<(), PlotError> {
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

#[cfg(test)]
mod tests {
    use glidepath_actor::env::{EpisodeMetrics, Outcome};

    use super::*;

    fn flight(outcome: Outcome, lined_up: bool, heading_error_deg: f64, height_ft: f64) -> Flight {
        let at_target = outcome == Outcome::AtTarget;
        let metrics = EpisodeMetrics {
            outcome,
            at_target,
            lined_up,
            success: lined_up,
            on_track: at_target,
            distance_km: if at_target { 0.1 } else { 0.5 },
            heading_error_deg,
            cross_track_m: -12.0,
            sink_rate_fpm: 700.0,
            airspeed_kt: 65.0,
            height_ft,
            episode_return: if at_target { 10.0 } else { -3.0 },
            time_s: 200.0,
        };
        Flight { metrics, start_distance_km: 2.0, track: Vec::new() }
    }

    #[test]
    fn rows_count_every_episode_and_judge_arrivals_at_the_target_only() {
        let flights = [flight(Outcome::AtTarget, true, 4.0, 200.0), flight(Outcome::AtTarget, false, 20.0, 100.0), flight(Outcome::GroundContact, false, 170.0, 0.0), flight(Outcome::TimeLimit, false, 30.0, 500.0)];
        let r = rates(&flights);
        assert_eq!(r[0], 50.0, "at-target");
        assert_eq!(r[1], 25.0, "lined up");
        assert_eq!(r[2], 50.0, "on-track");
        assert_eq!(r[4], (4.0 + 20.0 + 170.0 + 30.0) / 4.0, "heading error over all episodes");
        assert_eq!(r[5], 12.0, "heading error of the arrivals");
        assert_eq!(r[6], 12.0, "cross-track magnitude");
        assert_eq!(r[9], 150.0, "height left at the target");
        // No arrival: the arrival rows have no value, and the table says so.
        let none = rates(&[flight(Outcome::GroundContact, false, 90.0, 0.0)]);
        assert!(none[5].is_nan() && none[9].is_nan());
        assert_eq!(cell(&[none, none], 5), "—");
        assert_eq!(cell(&[r, none], 5), "12.00 ± 0.00 (1 of 2 seeds)");
    }

    #[test]
    fn what_is_not_a_checkpoint_is_named() {
        let dir = std::env::temp_dir().join(format!("glidepath-glide-eval-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        assert!(matches!(locate(&dir, None), Err(GlideEvalError::NotACheckpoint(p)) if p == dir));
        let args = EvalArgs { checkpoint: dir.clone(), config: None, episodes: 2, seeds: 3, out: dir.join("out"), record: 0 };
        let e = eval(&args).err().expect("refused");
        assert_eq!(e.to_string(), "--episodes (2) must be at least --seeds (3) and --seeds at least 1");
        assert!(!dir.join("out").exists(), "a refused evaluation writes nothing");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
