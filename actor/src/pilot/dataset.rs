//! An imported PILOT data set: the approaches to one or more runways, their split by
//! flight and the settings that produced them, saved as one JSON file.
//!
//! Several runways may be pooled (paper 000's state is runway-relative, and one day of
//! ADS-B holds about 20 approaches per runway end): each runway's flights are split on
//! their own, so every runway keeps held-out flights to be evaluated on; pooled, a runway
//! with too few flights to split gives them all to the training set, and alone it is
//! refused.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::adsb::{read_state_vectors, AdsbError, ReadReport};
use super::approach::{cut_approaches, k_fold_split, split_by_flight, Approach, FlightSplit, ImportConfig, ImportError, ImportReport};
use super::runway::{find_runway, load_runways, Runway, RunwayError};

/// Version of the data set file; a file of another version is refused.
pub const DATASET_VERSION: u32 = 2;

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
    #[error("{flights} approaches to {runway} cannot be split into {needed}: at least {minimum} flights are needed (import more days, or pool it with another runway, whose held-out flights are then the ones evaluated)")]
    TooSmallToSplit { runway: String, flights: usize, needed: String, minimum: usize },
}

/// Train / validation / test shares of the flights (the rest is the test set), or with
/// `folds` ≥ 2, fold `fold` of a k-fold partition as the test set (cross-validation:
/// every flight is held out in exactly one fold) and `validation`'s share of all flights
/// from the rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitConfig {
    pub train: f64,
    pub validation: f64,
    pub seed: u64,
    #[serde(default)]
    pub folds: usize,
    #[serde(default)]
    pub fold: usize,
}

impl Default for SplitConfig {
    fn default() -> Self {
        Self { train: 0.7, validation: 0.15, seed: 0, folds: 0, fold: 0 }
    }
}

impl SplitConfig {
    /// The fewest flights a runway's split needs: one test and one training flight, and
    /// one per fold.
    pub fn minimum_flights(&self) -> usize {
        if self.folds >= 2 { self.folds.max(3) } else { 3 }
    }

    fn describe(&self) -> String {
        if self.folds >= 2 { format!("{} folds", self.folds) } else { "train / validation / test".into() }
    }

    /// The flights of `approaches` (one runway's) split as configured.
    pub fn split(&self, approaches: &[Approach]) -> Result<FlightSplit, ImportError> {
        if self.folds >= 2 {
            k_fold_split(approaches, self.folds, self.fold, self.validation, self.seed)
        } else {
            split_by_flight(approaches, self.train, self.validation, self.seed)
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PilotDataset {
    pub version: u32,
    /// The runways the approaches were cut to (each approach names its own).
    pub runways: Vec<Runway>,
    pub import: ImportConfig,
    pub split_config: SplitConfig,
    pub split: FlightSplit,
    pub approaches: Vec<Approach>,
}

impl PilotDataset {
    /// Read an ADS-B file, cut the approaches to each of `runways` (names in
    /// `runways_file`) and split them by flight, runway by runway. The reports come per
    /// runway, in the order given.
    pub fn import(
        adsb: &Path,
        runways_file: &Path,
        runways: &[String],
        import: ImportConfig,
        split_config: SplitConfig,
    ) -> Result<(Self, ReadReport, Vec<ImportReport>), DatasetError> {
        if runways.is_empty() {
            return Err(DatasetError::File { path: runways_file.display().to_string(), reason: "no runway named".into() });
        }
        let known = load_runways(runways_file)?;
        let chosen = runways.iter().map(|name| find_runway(&known, name).cloned()).collect::<Result<Vec<_>, _>>()?;
        let (vectors, read) = read_state_vectors(adsb)?;
        let (mut approaches, mut reports) = (Vec::new(), Vec::new());
        let mut split = FlightSplit { train: Vec::new(), validation: Vec::new(), test: Vec::new() };
        for runway in &chosen {
            let (cut, report) = cut_approaches(&vectors, runway, &import)?;
            let minimum = split_config.minimum_flights();
            if cut.len() < minimum {
                // Pooled, a runway with few flights still teaches; alone, nothing would
                // be left to evaluate on.
                if chosen.len() == 1 {
                    return Err(DatasetError::TooSmallToSplit { runway: runway.name.clone(), flights: cut.len(), needed: split_config.describe(), minimum });
                }
                split.train.extend(cut.iter().map(|a| a.flight.clone()));
            } else {
                let s = split_config.split(&cut)?;
                split.train.extend(s.train);
                split.validation.extend(s.validation);
                split.test.extend(s.test);
            }
            approaches.extend(cut);
            reports.push(report);
        }
        if split.test.is_empty() {
            let largest = chosen.iter().map(|r| (approaches.iter().filter(|a| a.runway == r.name).count(), &r.name)).max();
            let (flights, runway) = largest.map_or((0, String::new()), |(n, r)| (n, r.clone()));
            return Err(DatasetError::TooSmallToSplit { runway, flights, needed: split_config.describe(), minimum: split_config.minimum_flights() });
        }
        Ok((Self { version: DATASET_VERSION, runways: chosen, import, split_config, split, approaches }, read, reports))
    }

    /// The course of the runway an approach was cut to.
    pub fn course_of(&self, approach: &Approach) -> Result<f64, DatasetError> {
        self.runways.iter().find(|r| r.name == approach.runway).map(|r| r.course_deg).ok_or_else(|| DatasetError::File {
            path: approach.flight.clone(),
            reason: format!("approach to runway {} which the data set does not define", approach.runway),
        })
    }

    /// The approaches of one set with their runway's course, as `EmpiricalMdp::build`
    /// takes them.
    pub fn with_courses<'a>(&'a self, names: &'a [String]) -> Result<Vec<(&'a Approach, f64)>, DatasetError> {
        self.set(names).map(|a| Ok((a, self.course_of(a)?))).collect()
    }

    /// The approaches of one set to one runway.
    pub fn set_on<'a>(&'a self, names: &'a [String], runway: &'a str) -> impl Iterator<Item = &'a Approach> + 'a {
        self.set(names).filter(move |a| a.runway == runway)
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
        let bytes = std::fs::read(path).map_err(|e| DatasetError::File { path: path.display().to_string(), reason: e.to_string() })?;
        Self::from_json(&bytes, path)
    }

    /// A data set from the bytes of its file; `path` names it in errors.
    pub fn from_json(bytes: &[u8], path: &Path) -> Result<Self, DatasetError> {
        let p = path.display().to_string();
        let d: Self = serde_json::from_slice(bytes).map_err(|e| DatasetError::File { path: p.clone(), reason: format!("not a PILOT data set: {e}") })?;
        if d.version != DATASET_VERSION {
            return Err(DatasetError::File { path: p, reason: format!("data set version {} (this build reads {DATASET_VERSION})", d.version) });
        }
        Ok(d)
    }
}
