//! `coordinator eval` of a paper-002 run (`ship_deck`): fly the trained policy
//! (deterministic) and the guidance baseline ([`DeckGuidance`]) on the same starts — the
//! run's final curriculum phase with its `[evaluation] settings` (the moving deck), at
//! each sea state of those settings in turn — and report landings, the other endings, and
//! the touchdowns' position error and relative descent rate; every episode is a row of
//! `touchdowns.csv`, and the first `--record` of each at sea state 4 play in
//! `landings.mcap` (Foxglove's 3D panel: deck, marker, the UAV's track).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use glidepath_actor::env::ship_deck::guidance::DeckGuidance;
use glidepath_actor::env::ship_deck::scene::SceneWriter;
use glidepath_actor::env::ship_deck::{ShipDeckActions, ShipDeckConfig, ShipDeckEnv, ShipDeckOutcome, ShipDeckSettings};
use glidepath_actor::env::{Env, EnvError};
use glidepath_learner::Policy;
use glidepath_learner::checkpoint::CheckpointError;
use rand::SeedableRng;

use crate::config::{EnvSpec, RunConfig, RunConfigError};
use crate::glide_eval::{EVAL_SEED, EvalArgs, GlideEvalError, locate};

#[derive(Debug, thiserror::Error)]
pub enum ShipDeckEvalError {
    #[error("--episodes ({0}) must be at least 1")]
    Episodes(usize),
    #[error(transparent)]
    Locate(#[from] GlideEvalError),
    #[error(transparent)]
    Config(#[from] RunConfigError),
    #[error("this run's environment is {0}, not paper 002's ship_deck")]
    NotShipDeck(&'static str),
    #[error("loading {path}")]
    Load { path: PathBuf, source: CheckpointError },
    #[error("the policy does not fit the environment")]
    Spaces(#[source] CheckpointError),
    #[error("the ship-deck environment")]
    Env(#[from] EnvError),
    #[error("the policy failed to act")]
    Act(#[source] CheckpointError),
    #[error("writing {path}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("writing the scene: {0}")]
    Scene(String),
}

/// One flown episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landing {
    pub seed: u64,
    pub outcome: ShipDeckOutcome,
    pub steps: u32,
    /// Where it met the deck, if it did: from the pad's centre (m) and the descent rate
    /// relative to the deck (m/s).
    pub position_error_m: Option<f64>,
    pub relative_descent_mps: Option<f64>,
}

/// Where flown episodes are drawn: the scene, the label, and how many episodes.
pub struct Recording<'a> {
    pub scene: &'a mut SceneWriter<std::io::BufWriter<std::fs::File>>,
    pub label: &'a str,
    pub episodes: usize,
}

/// Fly `episodes` episodes from the starts `seed + k` with `act` (observation, first step
/// of the episode, the environment) → action, the first ones drawn in `recording`.
pub fn fly(env: &mut ShipDeckEnv, episodes: usize, seed: u64, mut recording: Option<Recording>, act: &mut dyn FnMut(&[f32], bool, &ShipDeckEnv) -> Result<Vec<f32>, ShipDeckEvalError>) -> Result<Vec<Landing>, ShipDeckEvalError> {
    let mut out = Vec::with_capacity(episodes);
    for k in 0..episodes {
        let seed = seed + k as u64;
        let mut obs = env.reset(Some(seed), None)?;
        let (mut first, mut steps) = (true, 0);
        let mut drawn = recording.as_mut().filter(|r| k < r.episodes);
        if let Some(r) = drawn.as_mut() {
            r.scene.next_episode();
        }
        loop {
            let action = act(&obs, first, env)?;
            first = false;
            let s = env.step(&action)?;
            steps += 1;
            if let Some(r) = drawn.as_mut() {
                r.scene.step(env, &s.info, &format!("{} seed {seed}", r.label)).map_err(|e| ShipDeckEvalError::Scene(e.to_string()))?;
            }
            if let Some(outcome) = s.info.outcome {
                out.push(Landing { seed, outcome, steps, position_error_m: s.info.touchdown.map(|t| t.position_error_m), relative_descent_mps: s.info.touchdown.map(|t| t.relative_descent_mps) });
                break;
            }
            obs = s.obs;
        }
    }
    Ok(out)
}

/// The run's task, and the settings its evaluation flies: the curriculum's final phase
/// and `[evaluation] settings` over the task's own.
pub fn evaluation_task(config: &RunConfig) -> Result<(ShipDeckConfig, ShipDeckSettings), ShipDeckEvalError> {
    let EnvSpec::ShipDeck { task } = &config.env else { return Err(ShipDeckEvalError::NotShipDeck(config.env.name())) };
    let mut settings = task.settings.clone();
    for phase in config.curriculum()?.map(|c| c.phases).unwrap_or_default() {
        settings = settings.with_named(&phase.settings, &task.ship)?;
    }
    if let Some(e) = &config.evaluation {
        settings = settings.with_named(&e.settings, &task.ship)?;
    }
    Ok((task.clone(), settings))
}

pub struct SeaStateResult {
    pub sea_state: u32,
    pub policy: Vec<Landing>,
    pub baseline: Vec<Landing>,
}

pub struct ShipDeckEvaluation {
    pub checkpoint: PathBuf,
    pub policy_version: u64,
    pub training_step: u64,
    pub settings: ShipDeckSettings,
    pub by_sea_state: Vec<SeaStateResult>,
    pub written: Vec<PathBuf>,
}

pub fn eval(args: &EvalArgs) -> Result<ShipDeckEvaluation, ShipDeckEvalError> {
    if args.episodes == 0 {
        return Err(ShipDeckEvalError::Episodes(args.episodes));
    }
    let (checkpoint, config) = locate(&args.checkpoint, args.config.as_deref())?;
    let (task, settings) = evaluation_task(&config)?;
    let policy = Policy::load(&checkpoint).map_err(|source| ShipDeckEvalError::Load { path: checkpoint.clone(), source })?;
    let mut env = ShipDeckEnv::new(task.clone())?;
    policy.check_spaces(env.observation_space(), env.action_space()).map_err(ShipDeckEvalError::Spaces)?;
    // The baseline flies its own command: the continuous variant, the same starts (a reset
    // draws the same numbers whatever the action space).
    let mut baseline_env = ShipDeckEnv::new(ShipDeckConfig { actions: ShipDeckActions::Continuous, ..task })?;
    let guidance = DeckGuidance::default();
    std::fs::create_dir_all(&args.out).map_err(|source| ShipDeckEvalError::Io { path: args.out.clone(), source })?;
    let scene_path = args.out.join("landings.mcap");
    let file = std::fs::File::create(&scene_path).map_err(|source| ShipDeckEvalError::Io { path: scene_path.clone(), source })?;
    let mut scene = SceneWriter::new(std::io::BufWriter::new(file)).map_err(|e| ShipDeckEvalError::Scene(e.to_string()))?;
    // The aim's sea state (or the first) is the one drawn.
    let drawn_state = if (settings.sea_state_min..=settings.sea_state_max).contains(&4) { 4 } else { settings.sea_state_min };
    let mut by_sea_state = Vec::new();
    for sea_state in settings.sea_state_min..=settings.sea_state_max {
        let only = BTreeMap::from([("sea_state_min".to_string(), f64::from(sea_state)), ("sea_state_max".to_string(), f64::from(sea_state))]);
        let s = settings.with_named(&only, &env.config().ship)?;
        env.set_settings(s.clone())?;
        baseline_env.set_settings(s)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut state = policy.initial_state();
        let record = if sea_state == drawn_state { args.record } else { 0 };
        let flown = fly(&mut env, args.episodes, EVAL_SEED, Some(Recording { scene: &mut scene, label: "policy", episodes: record }), &mut |obs, first, _| policy.act(obs, &mut state, first, true, &mut rng).map_err(ShipDeckEvalError::Act))?;
        let baseline = fly(&mut baseline_env, args.episodes, EVAL_SEED, Some(Recording { scene: &mut scene, label: "baseline", episodes: record }), &mut |_, _, e| Ok(guidance.action(e, &Default::default()).unwrap_or_else(|| vec![0.0; 4])))?;
        by_sea_state.push(SeaStateResult { sea_state, policy: flown, baseline });
    }
    scene.finish().map_err(|e| ShipDeckEvalError::Scene(e.to_string()))?;
    let path = args.out.join("touchdowns.csv");
    write_csv(&path, &by_sea_state).map_err(|source| ShipDeckEvalError::Io { path: path.clone(), source })?;
    Ok(ShipDeckEvaluation { checkpoint, policy_version: policy.meta.policy_version, training_step: policy.meta.training_step, settings, by_sea_state, written: vec![path, scene_path] })
}

fn write_csv(path: &std::path::Path, results: &[SeaStateResult]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "controller,sea_state,seed,outcome,steps,position_error_m,relative_descent_mps")?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.4}"));
    for r in results {
        for (name, landings) in [("policy", &r.policy), ("baseline", &r.baseline)] {
            for l in landings.iter() {
                writeln!(f, "{name},{},{},{},{},{},{}", r.sea_state, l.seed, l.outcome.name(), l.steps, opt(l.position_error_m), opt(l.relative_descent_mps))?;
            }
        }
    }
    f.flush()
}

/// The share of landings, %.
pub fn landed_pct(l: &[Landing]) -> f64 {
    100.0 * l.iter().filter(|x| x.outcome == ShipDeckOutcome::Landed).count() as f64 / l.len().max(1) as f64
}

/// The median and 95th percentile of the landings' values.
fn spread(l: &[Landing], f: impl Fn(&Landing) -> Option<f64>) -> String {
    let mut v: Vec<f64> = l.iter().filter(|x| x.outcome == ShipDeckOutcome::Landed).filter_map(f).collect();
    if v.is_empty() {
        return "–".into();
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    format!("{:.2} / {:.2}", at(0.5), at(0.95))
}

fn endings(l: &[Landing]) -> String {
    let parts: Vec<String> = ShipDeckOutcome::ALL
        .iter()
        .filter(|o| **o != ShipDeckOutcome::Landed)
        .filter_map(|o| {
            let n = l.iter().filter(|x| x.outcome == *o).count();
            (n > 0).then(|| format!("{} {n}", o.name()))
        })
        .collect();
    if parts.is_empty() { "–".into() } else { parts.join(", ") }
}

impl ShipDeckEvaluation {
    /// Issue 31's aim, at sea state 4: at least 95 % of the policy's episodes landed, a
    /// landing's descent limit §4.2.5's 0.5 m/s or stricter.
    pub fn meets_aim(&self) -> Option<bool> {
        self.by_sea_state.iter().find(|r| r.sea_state == 4).map(|r| landed_pct(&r.policy) >= 95.0 && self.settings.max_touchdown_descent_mps <= 0.5)
    }

    pub fn table(&self) -> String {
        let s = &self.settings;
        let mut out = format!(
            "Evaluation of {} (policy version {}, {} training steps): the ship at {} m/s, wind {} m/s, gusts W20 {} m/s, MaxSteps {}, landings below {} m/s relative to the deck; {} episodes per sea state and controller, the same starts (seeds from {EVAL_SEED}); the policy deterministic, the baseline the guidance law\n\n| sea state | controller | landed (%) | touchdown error, m (median / p95) | relative descent, m/s (median / p95) | mean steps | other endings |\n|---|---|---|---|---|---|---|\n",
            self.checkpoint.display(),
            self.policy_version,
            self.training_step,
            s.vessel_speed_mps,
            s.wind_speed_mps,
            s.turbulence_w20_mps,
            s.max_steps,
            s.max_touchdown_descent_mps,
            self.by_sea_state.first().map_or(0, |r| r.policy.len()),
        );
        for r in &self.by_sea_state {
            for (name, l) in [("policy", &r.policy), ("baseline", &r.baseline)] {
                let steps = l.iter().map(|x| f64::from(x.steps)).sum::<f64>() / l.len().max(1) as f64;
                out += &format!("| {} | {name} | {:.1} | {} | {} | {steps:.0} | {} |\n", r.sea_state, landed_pct(l), spread(l, |x| x.position_error_m), spread(l, |x| x.relative_descent_mps), endings(l));
            }
        }
        if let Some(met) = self.meets_aim() {
            out += &format!("\nThe aim, ≥ 95 % landed at sea state 4 with a descent below 0.5 m/s relative to the deck: {}\n", if met { "met" } else { "not met" });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_flown_here_lands_and_the_table_reports_it() {
        let task = ShipDeckConfig { actions: ShipDeckActions::Continuous, settings: ShipDeckSettings { max_steps: 1000, ..Default::default() }, ..Default::default() };
        let mut env = ShipDeckEnv::new(task).unwrap();
        let g = DeckGuidance::default();
        let landings = fly(&mut env, 3, 5, None, &mut |_, _, e| Ok(g.action(e, &Default::default()).unwrap())).unwrap();
        assert_eq!(landed_pct(&landings), 100.0);
        assert!(landings.iter().all(|l| l.position_error_m.unwrap() < 0.5 && l.relative_descent_mps.unwrap() < 0.5));
        let e = ShipDeckEvaluation { checkpoint: "x".into(), policy_version: 1, training_step: 2, settings: ShipDeckSettings::default(), by_sea_state: vec![SeaStateResult { sea_state: 4, policy: landings.clone(), baseline: landings }], written: vec![] };
        assert_eq!(e.meets_aim(), Some(true));
        let t = e.table();
        assert!(t.contains("| 4 | policy | 100.0 |") && t.contains(": met") && t.contains("landings below 0.5 m/s"), "{t}");
        // Landings judged by a looser limit than §4.2.5's do not meet the aim.
        let loose = ShipDeckEvaluation { settings: ShipDeckSettings { max_touchdown_descent_mps: 0.6, ..Default::default() }, ..e };
        assert_eq!(loose.meets_aim(), Some(false));
    }
}
