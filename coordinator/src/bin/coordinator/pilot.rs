//! `coordinator pilot import`: ADS-B file + runway → a PILOT data set and its report.

use std::path::PathBuf;

use anyhow::{Context, Result};
use glidepath_actor::pilot::approach::{AltitudeCorrection, ImportConfig};
use glidepath_actor::pilot::dataset::{PilotDataset, SplitConfig};
use glidepath_actor::pilot::features::{approach_states, STATE_DIM, STATE_NAMES, STATE_UNITS};
use glidepath_actor::pilot::labels::{label_approach, ApproachAction, N_ACTIONS};
use glidepath_learner::demonstrations::Demonstrations;
use glidepath_actor::env::{Env, Tunable};
use glidepath_actor::pilot::env::{ApproachEnv, ApproachSettings};
use glidepath_actor::pilot::mdp::{EmpiricalMdp, MdpConfig};
use rand::{Rng, SeedableRng};

pub struct ImportArgs {
    pub adsb: PathBuf,
    pub runways: PathBuf,
    pub runway: Vec<String>,
    pub out: PathBuf,
    pub qnh_hpa: Option<f64>,
    pub altitude_offset_ft: Option<f64>,
    pub seed: u64,
}

pub fn import(a: ImportArgs) -> Result<()> {
    let altitude = match (a.qnh_hpa, a.altitude_offset_ft) {
        (Some(_), Some(_)) => anyhow::bail!("give --qnh-hpa or --altitude-offset-ft, not both"),
        (Some(hpa), None) => AltitudeCorrection::Qnh { hpa },
        (None, Some(ft)) => AltitudeCorrection::Offset { ft },
        (None, None) => ImportConfig::default().altitude,
    };
    let config = ImportConfig { altitude, ..ImportConfig::default() };
    let split = SplitConfig { seed: a.seed, ..SplitConfig::default() };
    let (dataset, read, reports) = PilotDataset::import(&a.adsb, &a.runways, &a.runway, config, split)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let file = a.out.join("dataset.json");
    dataset.save(&file)?;
    let mut text = format!("{}: {read}\n", a.adsb.display());
    for (runway, report) in dataset.runways.iter().zip(&reports) {
        let count = |set: &[String]| dataset.set_on(set, &runway.name).count();
        let (train, validation, test) = (count(&dataset.split.train), count(&dataset.split.validation), count(&dataset.split.test));
        text += &format!("{report}split: {train} train, {validation} validation, {test} test flights\n");
    }
    let mdp_file = a.out.join("mdp.json");
    let (mdp, _) = EmpiricalMdp::load_or_build(&file, &MdpConfig::default(), &mdp_file)?;
    let demos = expert_demonstrations(&dataset, &mdp)?;
    let demos_file = a.out.join("demonstrations.mcap");
    demos.save(&demos_file)?;
    let text = text + &format!("expert demonstrations: {} transitions of {} training approaches, each to the success distance\n", demos.len(), demos.episodes());
    let text = text + &grid_summary(mdp)?;
    let report_file = a.out.join("import-report.txt");
    std::fs::write(&report_file, &text).with_context(|| format!("cannot write {}", report_file.display()))?;
    print!("{text}");
    println!("wrote {}, {}, {} and {}", file.display(), mdp_file.display(), demos_file.display(), report_file.display());
    Ok(())
}

/// The training approaches as AIRL's expert demonstrations: the 9-D states, the labelled
/// action index, and an end where the MDP's episodes end — the first step that reaches
/// the success distance (an expert state beyond it is one no generator can visit).
fn expert_demonstrations(d: &PilotDataset, mdp: &EmpiricalMdp) -> Result<Demonstrations> {
    let mut demos = Demonstrations::new(STATE_DIM, 1);
    let f32s = |s: &[f64; STATE_DIM]| s.map(|v| v as f32);
    for (approach, course) in d.with_courses(&d.split.train)? {
        let states = approach_states(approach, course);
        let labels = label_approach(&states, mdp.grid.width[2]);
        for (t, action) in labels.iter().enumerate() {
            if states[t][0] <= mdp.success_nm {
                break;
            }
            let end = states[t + 1][0] <= mdp.success_nm || t + 2 == states.len();
            demos.push(&f32s(&states[t]), &[action.index() as f32], &f32s(&states[t + 1]), end, end);
            if end {
                break;
            }
        }
    }
    Ok(demos)
}

/// The empirical MDP of the training flights: its grid, the expert action labels, its
/// size, and how play fares in it.
fn grid_summary(mdp: EmpiricalMdp) -> Result<String> {
    let grid = &mdp.grid;
    let states = mdp.steps.len() + mdp.starts.len();
    let mut out = format!("grid of the {states} training states (bounds at the 0.5 / 99.5 % quantiles):\n");
    for i in 0..9 {
        out += &format!(
            "  {:<8} [{:>9.2}, {:>9.2}] {:<6} Freedman–Diaconis {:>8.3}, width {:>7.3}, {} bins\n",
            STATE_NAMES[i], grid.lower[i], grid.upper[i], STATE_UNITS[i], grid.freedman_diaconis[i], grid.width[i], grid.bins[i]
        );
    }
    let mut counts = [0usize; N_ACTIONS];
    for s in &mdp.steps {
        counts[usize::from(s.action)] += 1;
    }
    let total = mdp.steps.len();
    out += &format!("expert action labels ({total} steps):");
    for (i, n) in counts.iter().enumerate() {
        if let Some(a) = ApproachAction::from_index(i) {
            out += &format!(" {} {:.1} %,", a.name(), 100.0 * *n as f64 / total.max(1) as f64);
        }
    }
    out.pop();
    out.push('\n');
    out += &format!(
        "empirical MDP: {} observed transitions in {} (cell, action) pairs, {} start states, {} distance bands of safety envelopes, success within {:.2} NM\n",
        mdp.steps.len(), mdp.observed_pairs(), mdp.starts.len(), mdp.envelopes.len(), mdp.success_nm
    );
    out += &random_play(mdp)?;
    Ok(out)
}

/// How episodes end in the MDP (§6.2's first phase and the full 15 NM range) under
/// random actions, and under the action of the nearest expert state (a 1-nearest-neighbour
/// copy of the experts): the first measures how much of the action space the data cover,
/// the second whether the MDP carries an expert-like policy through whole approaches.
fn random_play(mdp: EmpiricalMdp) -> Result<String> {
    const EPISODES: u64 = 200;
    let mdp = std::sync::Arc::new(mdp);
    let nearest_expert = |s: &[f32]| -> usize {
        let s: [f64; STATE_DIM] = std::array::from_fn(|d| f64::from(s[d]));
        mdp.steps.iter().min_by(|a, b| mdp.distance2(&a.state, &s).total_cmp(&mdp.distance2(&b.state, &s))).map_or(0, |t| usize::from(t.action))
    };
    let mut out = String::new();
    for (name, ratio, copy) in [
        ("random actions, starts ≤ 5 NM", 1.0, false),
        ("random actions, starts ≤ 15 NM", 0.0, false),
        ("nearest expert's action, starts ≤ 5 NM", 1.0, true),
        ("nearest expert's action, starts ≤ 15 NM", 0.0, true),
    ] {
        let mut env = ApproachEnv::new(mdp.clone(), ApproachSettings { near_start_ratio: ratio, ..ApproachSettings::default() }, 1200)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut ends = std::collections::BTreeMap::<&str, usize>::new();
        let mut steps = 0usize;
        for episode in 0..EPISODES {
            let mut obs = env.reset(Some(episode), None)?;
            loop {
                let action = if copy { nearest_expert(&obs) } else { rng.random_range(0..N_ACTIONS) };
                let s = env.step(&[action as f32])?;
                steps += 1;
                if let Some((end, _)) = ApproachEnv::outcome(&s.info) {
                    *ends.entry(end).or_default() += 1;
                    break;
                }
                obs = s.obs;
            }
        }
        let shares: Vec<String> = ends.iter().map(|(k, n)| format!("{k} {:.1} %", 100.0 * *n as f64 / EPISODES as f64)).collect();
        out += &format!("{name}, {EPISODES} episodes: {:.1} steps per episode; {}\n", steps as f64 / EPISODES as f64, shares.join(", "));
    }
    Ok(out)
}
