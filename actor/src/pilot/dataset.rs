//! An imported PILOT data set: the approaches to one runway, their split by flight and
//! the settings that produced them, saved as one JSON file.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::adsb::{read_state_vectors, AdsbError, ReadReport};
use super::approach::{cut_approaches, split_by_flight, Approach, FlightSplit, ImportConfig, ImportError, ImportReport};
use super::runway::{find_runway, load_runways, Runway, RunwayError};

/// Version of the data set file; a file of another version is refused.
pub const DATASET_VERSION: u32 = 1;

#[derive(Debug, Error)]
pub enum DatasetError {
    #[error(transparent)]
    Adsb(#[from] AdsbError),
    #[error(transparent)]
    Runway(#[from] RunwayError),
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
}

/// Train / validation / test shares of the flights (the rest is the test set).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitConfig {
    pub train: f64,
    pub validation: f64,
    pub seed: u64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        Self { train: 0.7, validation: 0.15, seed: 0 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PilotDataset {
    pub version: u32,
    pub runway: Runway,
    pub import: ImportConfig,
    pub split_config: SplitConfig,
    pub split: FlightSplit,
    pub approaches: Vec<Approach>,
}

impl PilotDataset {
    /// Read an ADS-B file, cut the approaches to `runway` (a name in `runways_file`) and
    /// split them by flight.
    pub fn import(
        adsb: &Path,
        runways_file: &Path,
        runway: &str,
        import: ImportConfig,
        split_config: SplitConfig,
    ) -> Result<(Self, ReadReport, ImportReport), DatasetError> {
        let runways = load_runways(runways_file)?;
        let runway = find_runway(&runways, runway)?.clone();
        let (vectors, read) = read_state_vectors(adsb)?;
        let (approaches, report) = cut_approaches(&vectors, &runway, &import)?;
        let split = split_by_flight(&approaches, split_config.train, split_config.validation, split_config.seed)?;
        Ok((Self { version: DATASET_VERSION, runway, import, split_config, split, approaches }, read, report))
    }

    /// The approaches of one set.
    pub fn set<'a>(&'a self, names: &'a [String]) -> impl Iterator<Item = &'a Approach> + 'a {
        self.approaches.iter().filter(move |a| names.contains(&a.flight))
    }

    pub fn save(&self, path: &Path) -> Result<(), DatasetError> {
        let p = path.display().to_string();
        let json = serde_json::to_vec(self).map_err(|e| DatasetError::File { path: p.clone(), reason: e.to_string() })?;
        // Write beside, then rename: a failed write leaves the previous file intact.
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, json).and_then(|()| std::fs::rename(&tmp, path)).map_err(|e| DatasetError::File { path: p, reason: e.to_string() })
    }

    pub fn load(path: &Path) -> Result<Self, DatasetError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| DatasetError::File { path: p.clone(), reason: e.to_string() })?;
        let d: Self = serde_json::from_slice(&bytes).map_err(|e| DatasetError::File { path: p.clone(), reason: format!("not a PILOT data set: {e}") })?;
        if d.version != DATASET_VERSION {
            return Err(DatasetError::File { path: p, reason: format!("data set version {} (this build reads {DATASET_VERSION})", d.version) });
        }
        Ok(d)
    }
}
