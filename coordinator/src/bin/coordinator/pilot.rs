//! `coordinator pilot import`: ADS-B file + runway → a PILOT data set and its report.

use std::path::PathBuf;

use anyhow::{Context, Result};
use glidepath_actor::pilot::approach::{AltitudeCorrection, ImportConfig};
use glidepath_actor::pilot::dataset::{PilotDataset, SplitConfig};
use glidepath_actor::pilot::features::{STATE_NAMES, STATE_UNITS};
use glidepath_actor::pilot::labels::{ApproachAction, N_ACTIONS};
use glidepath_actor::env::{Env, Tunable};
use glidepath_actor::pilot::env::{ApproachEnv, ApproachSettings};
use glidepath_actor::pilot::mdp::{EmpiricalMdp, MdpConfig};
use rand::{Rng, SeedableRng};

pub struct ImportArgs {
    pub adsb: PathBuf,
    pub runways: PathBuf,
    pub runway: String,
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
    let (dataset, read, report) = PilotDataset::import(&a.adsb, &a.runways, &a.runway, config, split)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let file = a.out.join("dataset.json");
    dataset.save(&file)?;
    let text = format!(
        "{}: {read}\n{report}split: {} train, {} validation, {} test flights\n",
        a.adsb.display(), dataset.split.train.len(), dataset.split.validation.len(), dataset.split.test.len()
    );
    let text = text + &grid_summary(&dataset)?;
    let report_file = a.out.join("import-report.txt");
    std::fs::write(&report_file, &text).with_context(|| format!("cannot write {}", report_file.display()))?;
    print!("{text}");
    println!("wrote {} and {}", file.display(), report_file.display());
    Ok(())
}

/// The empirical MDP of the training flights: its grid, the expert action labels, its
/// size, and how random play fares in it.
fn grid_summary(d: &PilotDataset) -> Result<String> {
    let mdp = EmpiricalMdp::build(d.set(&d.split.train).map(|a| (a, d.runway.course_deg)), MdpConfig::default())?;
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
        "empirical MDP: {} observed transitions in {} (cell, action) pairs, {} start states, {} distance bands of safety envelopes\n",
        mdp.steps.len(), mdp.observed_pairs(), mdp.starts.len(), mdp.envelopes.len()
    );
    out += &random_play(mdp, &counts)?;
    Ok(out)
}

/// How episodes of random actions end in the MDP (§6.2's first phase and the full 15 NM
/// range), drawing from all nine actions and from those the experts use in ≥ 1 % of their
/// steps: a measure of how often the kernel has no answer.
fn random_play(mdp: EmpiricalMdp, counts: &[usize; N_ACTIONS]) -> Result<String> {
    const EPISODES: u64 = 200;
    let common: Vec<usize> = (0..N_ACTIONS).filter(|&a| counts[a] * 100 >= mdp.steps.len()).collect();
    let all: Vec<usize> = (0..N_ACTIONS).collect();
    let mdp = std::sync::Arc::new(mdp);
    let mut out = String::new();
    for (name, ratio, actions) in [("all 9 actions, starts ≤ 5 NM", 1.0, &all), ("all 9 actions, starts ≤ 15 NM", 0.0, &all), ("the experts' common actions, starts ≤ 15 NM", 0.0, &common)] {
        let mut env = ApproachEnv::new(mdp.clone(), ApproachSettings { near_start_ratio: ratio, ..ApproachSettings::default() }, 1200)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut ends = std::collections::BTreeMap::<&str, usize>::new();
        let mut steps = 0usize;
        for episode in 0..EPISODES {
            env.reset(Some(episode), None)?;
            loop {
                let s = env.step(&[actions[rng.random_range(0..actions.len())] as f32])?;
                steps += 1;
                if let Some((end, _)) = ApproachEnv::outcome(&s.info) {
                    *ends.entry(end).or_default() += 1;
                    break;
                }
            }
        }
        let shares: Vec<String> = ends.iter().map(|(k, n)| format!("{k} {:.1} %", 100.0 * *n as f64 / EPISODES as f64)).collect();
        out += &format!("random actions, {EPISODES} episodes, {name}: {:.1} steps per episode; {}\n", steps as f64 / EPISODES as f64, shares.join(", "));
    }
    Ok(out)
}
