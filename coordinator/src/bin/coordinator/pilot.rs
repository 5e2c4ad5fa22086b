//! `coordinator pilot import`: ADS-B file + runway → a PILOT data set and its report.

use std::path::PathBuf;

use anyhow::{Context, Result};
use glidepath_actor::pilot::approach::{AltitudeCorrection, ImportConfig};
use glidepath_actor::pilot::dataset::{PilotDataset, SplitConfig};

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
    let report_file = a.out.join("import-report.txt");
    std::fs::write(&report_file, &text).with_context(|| format!("cannot write {}", report_file.display()))?;
    print!("{text}");
    println!("wrote {} and {}", file.display(), report_file.display());
    Ok(())
}
