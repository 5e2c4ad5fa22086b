//! The empirical MDP of paper 000 §6.1, built from the training approaches alone.
//!
//! - States are the 9-D continuous states of the data; their grid cell ([`StateGrid`]) is
//!   the discrete state. The transition kernel P(s' | s, a) is the set of observed
//!   transitions from a cell under an action label, sampled with equal weight each (so
//!   with the observed frequencies); stepping returns the *observed* next state, as the
//!   paper does ("next state samples are drawn directly from observed transitions"). A
//!   successor drawn from anywhere in the cell may lie up to a cell behind the current
//!   state; on average the chain leaves a cell at the experts' pace.
//!   μ(s, a → s') — the mean continuous next state per (cell, action, next cell) — is kept
//!   for the report and the reward wrapper.
//! - A (cell, action) pair never observed borrows the transitions of the nearest cell
//!   observed with that action, if one lies within `fallback_radius` (distance in shares
//!   of each dimension's robust range); otherwise the episode ends as out of distribution. Both are
//!   counted ([`MdpCounters`]).
//! - Safety envelopes per 1 NM distance band, from the data's quantiles widened by
//!   `envelope_margin`: groundspeed (airspeed stand-in), sink rate, |XTE| and |ψ_err|. A
//!   next state outside is a violation, named by its cause.
//! - Success: the last fix of an approach is reached (the data end within `final_max_nm`
//!   of touchdown) with |ψ_err| within the heading tolerance the curriculum sets.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::approach::Approach;
use super::features::{approach_states, STATE_DIM};
use super::grid::{quantile, Cell, GridConfig, GridError, StateGrid};
use super::labels::{label_approach, N_ACTIONS};

const D: usize = 0;
const XTE: usize = 1;
const V: usize = 3;
const VZ: usize = 4;
const PSI_ERR: usize = 6;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdpConfig {
    pub grid: GridConfig,
    /// Width of the distance bands of the safety envelopes, NM.
    pub envelope_band_nm: f64,
    /// Envelope bounds are these quantiles of the band's data (and 1 − it).
    pub envelope_quantile: f64,
    /// Each bound is moved out by this share of the band's range.
    pub envelope_margin: f64,
    /// How far the nearest observed cell may be, as a share of the robust range (the
    /// Euclidean norm over the dimensions of each one's distance / range).
    pub fallback_radius: f64,
}

impl Default for MdpConfig {
    fn default() -> Self {
        Self { grid: GridConfig::default(), envelope_band_nm: 1.0, envelope_quantile: 0.005, envelope_margin: 0.1, fallback_radius: 0.1 }
    }
}

/// One observed step of an expert.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservedStep {
    pub state: [f64; STATE_DIM],
    pub action: u8,
    pub next: [f64; STATE_DIM],
    /// `next` is the last fix of its approach.
    pub last: bool,
}

/// Bounds of one distance band.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub speed_kt: (f64, f64),
    /// Most negative vertical speed allowed, ft/min.
    pub min_vertical_speed_fpm: f64,
    pub max_abs_xte_nm: f64,
    pub max_abs_heading_error_deg: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Violation {
    Airspeed,
    SinkRate,
    Alignment,
}

/// How a step ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum StepOutcome {
    Continue,
    Success,
    /// The approach ended (its last fix) outside the heading tolerance.
    Misaligned,
    Violation(Violation),
    OutOfDistribution,
}

#[derive(Debug, Default)]
pub struct MdpCounters {
    pub steps: AtomicU64,
    pub fallbacks: AtomicU64,
    pub out_of_distribution: AtomicU64,
}

#[derive(Debug, Serialize, Deserialize)]
pub struct EmpiricalMdp {
    pub config: MdpConfig,
    pub grid: StateGrid,
    pub steps: Vec<ObservedStep>,
    /// (cell, action) → indices into `steps`; a sorted list (JSON has no tuple keys).
    kernel: Vec<((Cell, u8), Vec<u32>)>,
    /// Start states: the first state of every training approach.
    pub starts: Vec<[f64; STATE_DIM]>,
    pub envelopes: Vec<Envelope>,
    /// μ(s, a → s'): mean next state per (cell, action, next cell), with its count.
    pub conditional_means: Vec<((Cell, u8, Cell), [f64; STATE_DIM], u32)>,
    #[serde(skip)]
    pub counters: MdpCounters,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MdpError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("mdp: {0}")]
    Config(String),
    #[error("mdp: no training approach has two fixes")]
    NoData,
}

impl EmpiricalMdp {
    /// Build from training approaches to a runway of course `course_deg` (several
    /// runways may be pooled: the states are runway-relative).
    pub fn build<'a>(approaches: impl IntoIterator<Item = (&'a Approach, f64)>, config: MdpConfig) -> Result<Self, MdpError> {
        if !(config.envelope_band_nm > 0.0 && (0.0..0.25).contains(&config.envelope_quantile) && config.envelope_margin >= 0.0 && config.fallback_radius >= 0.0) {
            return Err(MdpError::Config(format!(
                "need envelope_band_nm > 0, envelope_quantile in [0, 0.25), envelope_margin ≥ 0, fallback_radius ≥ 0; got {config:?}"
            )));
        }
        let trajectories: Vec<Vec<[f64; STATE_DIM]>> =
            approaches.into_iter().map(|(a, course)| approach_states(a, course)).filter(|s| s.len() >= 2).collect();
        if trajectories.is_empty() {
            return Err(MdpError::NoData);
        }
        let all: Vec<[f64; STATE_DIM]> = trajectories.iter().flatten().copied().collect();
        let grid = StateGrid::fit(&all, &config.grid)?;
        let mut steps = Vec::new();
        for states in &trajectories {
            let labels = label_approach(states, grid.width[2]);
            for (t, a) in labels.iter().enumerate() {
                steps.push(ObservedStep { state: states[t], action: a.index() as u8, next: states[t + 1], last: t + 2 == states.len() });
            }
        }
        let mut kernel: BTreeMap<(Cell, u8), Vec<u32>> = BTreeMap::new();
        let mut means: BTreeMap<(Cell, u8, Cell), ([f64; STATE_DIM], u32)> = BTreeMap::new();
        for (i, s) in steps.iter().enumerate() {
            let c = grid.cell(&s.state);
            kernel.entry((c, s.action)).or_default().push(i as u32);
            let m = means.entry((c, s.action, grid.cell(&s.next))).or_insert(([0.0; STATE_DIM], 0));
            for d in 0..STATE_DIM {
                m.0[d] += s.next[d];
            }
            m.1 += 1;
        }
        let conditional_means = means.into_iter().map(|(k, (sum, n))| (k, sum.map(|v| v / f64::from(n)), n)).collect();
        let envelopes = Self::envelopes(&all, &config);
        Ok(Self {
            starts: trajectories.iter().map(|s| s[0]).collect(),
            config,
            grid,
            steps,
            kernel: kernel.into_iter().collect(),
            envelopes,
            conditional_means,
            counters: MdpCounters::default(),
        })
    }

    fn envelopes(all: &[[f64; STATE_DIM]], c: &MdpConfig) -> Vec<Envelope> {
        let top = all.iter().map(|s| s[D]).fold(0.0, f64::max);
        let n_bands = ((top / c.envelope_band_nm).floor() as usize) + 1;
        let mut out: Vec<Option<Envelope>> = vec![None; n_bands];
        for (b, slot) in out.iter_mut().enumerate() {
            let band: Vec<&[f64; STATE_DIM]> = all.iter().filter(|s| (s[D] / c.envelope_band_nm).floor() as usize == b).collect();
            if band.is_empty() {
                continue;
            }
            let sorted = |d: usize, abs: bool| {
                let mut v: Vec<f64> = band.iter().map(|s| if abs { s[d].abs() } else { s[d] }).collect();
                v.sort_by(f64::total_cmp);
                v
            };
            let q = c.envelope_quantile;
            let (v, vz, x, p) = (sorted(V, false), sorted(VZ, false), sorted(XTE, true), sorted(PSI_ERR, true));
            let widen = |lo: f64, hi: f64| (lo - c.envelope_margin * (hi - lo), hi + c.envelope_margin * (hi - lo));
            let speed = widen(quantile(&v, q), quantile(&v, 1.0 - q));
            let sink = widen(quantile(&vz, q), quantile(&vz, 1.0 - q)).0;
            let xte = quantile(&x, 1.0 - q) * (1.0 + c.envelope_margin);
            let psi = quantile(&p, 1.0 - q) * (1.0 + c.envelope_margin);
            *slot = Some(Envelope { speed_kt: speed, min_vertical_speed_fpm: sink, max_abs_xte_nm: xte, max_abs_heading_error_deg: psi });
        }
        // Bands without data take the nearest band's envelope.
        let filled: Vec<(usize, Envelope)> = out.iter().enumerate().filter_map(|(i, e)| e.map(|e| (i, e))).collect();
        (0..n_bands).map(|i| out[i].unwrap_or_else(|| filled.iter().min_by_key(|(j, _)| j.abs_diff(i)).map(|(_, e)| *e).expect("one band has data"))).collect()
    }

    pub fn envelope_at(&self, distance_nm: f64) -> &Envelope {
        let b = ((distance_nm.max(0.0) / self.config.envelope_band_nm).floor() as usize).min(self.envelopes.len() - 1);
        &self.envelopes[b]
    }

    fn transitions(&self, cell: &Cell, action: u8) -> Option<&[u32]> {
        self.kernel.binary_search_by(|(k, _)| k.cmp(&(*cell, action))).ok().map(|i| self.kernel[i].1.as_slice())
    }

    /// The nearest cell observed with `action`, within the fallback radius. Distances are
    /// in shares of each dimension's robust range (bins alone would make the 392 XTE bins
    /// of 26L weigh as much as the 22 groundspeed bins).
    fn nearest(&self, cell: &Cell, action: u8) -> Option<&[u32]> {
        let r2 = self.config.fallback_radius * self.config.fallback_radius;
        let scale: [f64; STATE_DIM] =
            std::array::from_fn(|d| self.grid.width[d] / (self.grid.upper[d] - self.grid.lower[d]).max(self.grid.width[d]));
        self.kernel
            .iter()
            .filter(|((_, a), _)| *a == action)
            .map(|((c, _), ids)| ((0..STATE_DIM).map(|d| ((f64::from(c[d]) - f64::from(cell[d])) * scale[d]).powi(2)).sum::<f64>(), ids))
            .filter(|(d2, _)| *d2 <= r2)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, ids)| ids.as_slice())
    }

    /// The (cell, action) pairs observed.
    pub fn observed_pairs(&self) -> usize {
        self.kernel.len()
    }

    /// A start state drawn from the data.
    pub fn sample_start(&self, rng: &mut impl Rng) -> [f64; STATE_DIM] {
        self.starts[rng.random_range(0..self.starts.len())]
    }

    /// Take `action` (0–8) in `state`: the next state and how the step ended.
    pub fn step(&self, state: &[f64; STATE_DIM], action: usize, heading_tolerance_deg: f64, rng: &mut impl Rng) -> ([f64; STATE_DIM], StepOutcome) {
        self.counters.steps.fetch_add(1, Ordering::Relaxed);
        let a = action.min(N_ACTIONS - 1) as u8;
        let cell = self.grid.cell(state);
        let ids = match self.transitions(&cell, a) {
            Some(ids) => ids,
            None => match self.nearest(&cell, a) {
                Some(ids) => {
                    self.counters.fallbacks.fetch_add(1, Ordering::Relaxed);
                    ids
                }
                None => {
                    self.counters.out_of_distribution.fetch_add(1, Ordering::Relaxed);
                    return (*state, StepOutcome::OutOfDistribution);
                }
            },
        };
        let step = &self.steps[ids[rng.random_range(0..ids.len())] as usize];
        let next = step.next;
        let env = self.envelope_at(next[D]);
        let outcome = if next[V] < env.speed_kt.0 || next[V] > env.speed_kt.1 {
            StepOutcome::Violation(Violation::Airspeed)
        } else if next[VZ] < env.min_vertical_speed_fpm {
            StepOutcome::Violation(Violation::SinkRate)
        } else if next[XTE].abs() > env.max_abs_xte_nm || next[PSI_ERR].abs() > env.max_abs_heading_error_deg {
            StepOutcome::Violation(Violation::Alignment)
        } else if step.last {
            if next[PSI_ERR].abs() <= heading_tolerance_deg { StepOutcome::Success } else { StepOutcome::Misaligned }
        } else {
            StepOutcome::Continue
        };
        (next, outcome)
    }
}

/// Small synthetic data sets for the tests of this module and of the environment.
#[cfg(test)]
pub(crate) mod testdata {
    use super::*;
    use crate::pilot::approach::ApproachFix;

    /// A straight-in approach from `from` NM at 140 kt on the 3° path, `dh` ft above it.
    pub fn approach(name: &str, from: f64, dh: f64) -> Approach {
        let n = (from / (140.0 / 3600.0)) as usize - 20;
        let fixes = (0..n)
            .map(|k| {
                let d = from - 140.0 * k as f64 / 3600.0;
                ApproachFix {
                    time_s: k as f64, lat_deg: 0.0, lon_deg: 0.0, along_nm: d, cross_nm: 0.0,
                    height_ft: d * 318.4 + dh, groundspeed_kt: 140.0, track_deg: 90.0, vertical_rate_fpm: -742.0,
                }
            })
            .collect();
        Approach { flight: name.into(), callsign: None, runway: "T".into(), fixes }
    }

    /// Three straight-in experts (10, 9 and 8 NM out), runway course 090.
    pub fn mdp() -> EmpiricalMdp {
        let aps = [approach("a", 10.0, 0.0), approach("b", 9.0, 30.0), approach("c", 8.0, -30.0)];
        EmpiricalMdp::build(aps.iter().map(|a| (a, 90.0)), MdpConfig::default()).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::testdata::{approach, mdp};
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn stepping_follows_observed_transitions_to_a_successful_end() {
        let m = mdp();
        assert_eq!(m.starts.len(), 3);
        assert!(m.observed_pairs() > 100);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut s = m.sample_start(&mut rng);
        // The experts only descend straight: following their action reaches the end.
        let descend_straight = 7;
        let mut outcome = StepOutcome::Continue;
        for _ in 0..2000 {
            let (next, o) = m.step(&s, descend_straight, 10.0, &mut rng);
            // Any observed successor in the cell may be drawn, so the distance can step
            // back, but by less than a cell.
            assert!(next[D] < s[D] + m.grid.width[D], "distance grew by more than a cell");
            assert!(m.steps.iter().any(|t| t.next == next), "every next state is an observed one");
            s = next;
            outcome = o;
            if o != StepOutcome::Continue {
                break;
            }
        }
        assert_eq!(outcome, StepOutcome::Success);
        assert!(s[D] < 1.0, "ended at the data's last fix: {}", s[D]);
        assert_eq!(m.counters.out_of_distribution.load(Ordering::Relaxed), 0);
    }

    #[test]
    fn an_action_never_observed_nearby_ends_out_of_distribution_and_is_counted() {
        let m = mdp();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let s = m.sample_start(&mut rng);
        let climb_left = 0;
        let (next, o) = m.step(&s, climb_left, 10.0, &mut rng);
        assert_eq!((next, o), (s, StepOutcome::OutOfDistribution));
        assert_eq!(m.counters.out_of_distribution.load(Ordering::Relaxed), 1);
        // A state between the observed ones borrows its nearest observed cell.
        let mut between = s;
        between[2] += 11.0;
        let (_, o) = m.step(&between, 7, 10.0, &mut rng);
        assert_ne!(o, StepOutcome::OutOfDistribution);
    }

    #[test]
    fn envelopes_come_from_the_data_and_bad_settings_are_refused() {
        let m = mdp();
        let e = m.envelope_at(5.0);
        assert!(e.speed_kt.0 <= 140.0 && e.speed_kt.1 >= 140.0);
        assert!(e.min_vertical_speed_fpm <= -742.0);
        let bad = MdpConfig { envelope_band_nm: 0.0, ..MdpConfig::default() };
        let aps = [approach("a", 10.0, 0.0)];
        assert!(matches!(EmpiricalMdp::build(aps.iter().map(|a| (a, 90.0)), bad), Err(MdpError::Config(_))));
        assert_eq!(EmpiricalMdp::build(std::iter::empty(), MdpConfig::default()).unwrap_err(), MdpError::NoData);
    }
}
