//! The environment demo: N episodes of the baseline guidance, paper 004's metrics table,
//! and an optional MCAP recording.

use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use crate::env::{Env, EnvError, EpisodeMetrics, Outcome, GlideConfig, GlideEnv, GlideInfo, GlideSettings, GlideVariant, Interval};
use crate::guidance::DubinsGuidance;
use crate::record::{EpisodeRecorder, RecordError};

#[derive(Clone, Debug)]
pub struct DemoArgs {
    pub variant: GlideVariant,
    pub episodes: usize,
    pub wind_fpm: f64,
    pub spawn_radius_km: f64,
    pub turbulence_kt: f64,
    pub seed: u64,
    pub physics_hz: f64,
    pub mcap: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("cannot create {path}")]
    Io { path: String, source: std::io::Error },
    #[error("episodes must be at least 1")]
    NoEpisodes,
    #[error("the controller failed: {0}")]
    Controller(String),
}

/// Mean and sample standard deviation (NaN for no values).
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = if xs.len() > 1 { xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

/// The metrics table of paper 004 Tables 5–8 over a set of episodes.
#[derive(Clone, Debug)]
pub struct MetricsTable {
    pub title: String,
    pub episodes: Vec<EpisodeMetrics>,
}

impl MetricsTable {
    pub fn at_target_rate(&self) -> f64 {
        self.episodes.iter().filter(|m| m.at_target).count() as f64 / self.episodes.len() as f64
    }
    pub fn on_track_rate(&self) -> f64 {
        self.episodes.iter().filter(|m| m.on_track).count() as f64 / self.episodes.len() as f64
    }
    pub fn distance_on_track_km(&self) -> (f64, f64) {
        mean_std(&self.episodes.iter().filter(|m| m.on_track).map(|m| m.distance_km).collect::<Vec<_>>())
    }
    pub fn heading_error_deg(&self) -> (f64, f64) {
        mean_std(&self.episodes.iter().map(|m| m.heading_error_deg).collect::<Vec<_>>())
    }
    /// How the episodes ended.
    pub fn ends(&self) -> Ends {
        let count = |p: &dyn Fn(&EpisodeMetrics) -> bool| self.episodes.iter().filter(|m| p(m)).count();
        Ends {
            lined_up: count(&|m| m.lined_up),
            at_target_not_lined_up: count(&|m| m.at_target && !m.lined_up),
            ground_contact: count(&|m| m.outcome == Outcome::GroundContact),
            ground_contact_turned_away: count(&|m| m.outcome == Outcome::GroundContact && m.heading_error_deg > 90.0),
            time_limit: count(&|m| m.outcome == Outcome::TimeLimit),
        }
    }
    pub fn reward(&self) -> (f64, f64) {
        mean_std(&self.episodes.iter().map(|m| m.episode_return).collect::<Vec<_>>())
    }
}

impl fmt::Display for MetricsTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (d, ds) = self.distance_on_track_km();
        let (h, hs) = self.heading_error_deg();
        let (r, rs) = self.reward();
        writeln!(f, "{} ({} episodes)", self.title, self.episodes.len())?;
        writeln!(f, "  At-target                          {:6.1} %", 100.0 * self.at_target_rate())?;
        writeln!(f, "  On-track (includes at-target)      {:6.1} %", 100.0 * self.on_track_rate())?;
        writeln!(f, "  Distance to target (when on-track) {d:6.3} km ± {ds:.3} km")?;
        writeln!(f, "  Heading error                      {h:6.2}° ± {hs:.2}°")?;
        let e = self.ends();
        writeln!(
            f,
            "  Ends: lined up {}, at target not lined up {}, ground contact {} ({} turned away from the runway heading by over 90°), time limit {}",
            e.lined_up, e.at_target_not_lined_up, e.ground_contact, e.ground_contact_turned_away, e.time_limit
        )?;
        writeln!(f, "  Reward                             {r:8.2} ± {rs:.2}")
    }
}

/// How a set of episodes ended; the first, second, third and fifth counts add up to
/// the episodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ends {
    pub lined_up: usize,
    pub at_target_not_lined_up: usize,
    pub ground_contact: usize,
    /// Ground contacts heading more than 90° off the runway heading: most often a loop
    /// back after passing over the target too high.
    pub ground_contact_turned_away: usize,
    pub time_limit: usize,
}

/// One flown episode: its metrics, where it started, and its track.
#[derive(Clone, Debug)]
pub struct Flight {
    pub metrics: EpisodeMetrics,
    /// Horizontal distance from the start to the target, km.
    pub start_distance_km: f64,
    /// Position after every step in the runway frame (x along the runway heading, y to
    /// its right, height above the target), metres.
    pub track: Vec<[f32; 3]>,
}

/// Fly `episodes` episodes in `env` (episode `k` reset with seed `seed + k`), choosing
/// actions with `controller(env, observation)`; each is recorded to `recorder` if given.
pub fn evaluate<W: std::io::Write + std::io::Seek>(
    env: &mut GlideEnv,
    episodes: usize,
    seed: u64,
    mut recorder: Option<&mut EpisodeRecorder<W>>,
    mut controller: impl FnMut(&GlideEnv, &[f32]) -> Result<Vec<f32>, String>,
) -> Result<Vec<Flight>, FlightError> {
    let mut out = Vec::with_capacity(episodes);
    let point = |env: &GlideEnv| {
        let g = env.geometry();
        [g.x_m as f32, g.y_m as f32, g.h_m as f32]
    };
    for k in 0..episodes {
        let mut obs = env.reset(Some(seed.wrapping_add(k as u64)), None)?;
        let g = env.geometry();
        let start_distance_km = g.x_m.hypot(g.y_m) / 1000.0;
        let mut track = vec![point(env)];
        if let Some(r) = recorder.as_deref_mut() {
            r.record_start(env, seed.wrapping_add(k as u64))?;
            r.record_step(env, &[], 0.0, &GlideInfo { area: g.area, ..Default::default() })?;
        }
        loop {
            let action = controller(env, &obs).map_err(FlightError::Controller)?;
            let step = env.step(&action)?;
            track.push(point(env));
            if let Some(r) = recorder.as_deref_mut() {
                r.record_step(env, &action, step.reward, &step.info)?;
            }
            if let Some(m) = step.info.metrics {
                if let Some(r) = recorder.as_deref_mut() {
                    r.record_episode(&m)?;
                }
                out.push(Flight { metrics: m, start_distance_km, track });
                break;
            }
            obs = step.obs;
        }
    }
    Ok(out)
}

pub fn run_demo(args: &DemoArgs) -> Result<MetricsTable, FlightError> {
    if args.episodes == 0 {
        return Err(FlightError::NoEpisodes);
    }
    let settings = GlideSettings {
        spawn_radius_km: args.spawn_radius_km,
        wind_speed_fpm: Interval::new(0.0, args.wind_fpm),
        turbulence_w20_kt: args.turbulence_kt,
        ..GlideSettings::default()
    };
    let config = GlideConfig { variant: args.variant, physics_hz: args.physics_hz, settings, ..GlideConfig::default() };
    let mut env = GlideEnv::new(config)?;
    let guidance = DubinsGuidance::default();
    let episodes = match &args.mcap {
        Some(path) => {
            let file = File::create(path).map_err(|source| FlightError::Io { path: path.display().to_string(), source })?;
            let mut rec = EpisodeRecorder::new(BufWriter::new(file))?;
            let eps = evaluate(&mut env, args.episodes, args.seed, Some(&mut rec), |e, _| Ok(guidance.act(e)))?;
            rec.finish()?;
            eps
        }
        None => evaluate::<std::io::Cursor<Vec<u8>>>(&mut env, args.episodes, args.seed, None, |e, _| Ok(guidance.act(e)))?,
    };
    let episodes = episodes.into_iter().map(|f| f.metrics).collect();
    let title = format!(
        "Baseline Dubins guidance, {:?} env, wind 0–{} ft/min, spawn radius {} km, seed {}",
        args.variant, args.wind_fpm, args.spawn_radius_km, args.seed
    );
    Ok(MetricsTable { title, episodes })
}
