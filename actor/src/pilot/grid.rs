//! The uniform state grid of paper 000 §5.2: robust bounds from quantiles, one bin width
//! per dimension by the Freedman–Diaconis rule (Eq. 2), h = 2 · IQR / n^(1/3), clamped to
//! a physical [minimum, maximum] resolution.
//!
//! Minimum resolutions are Table 2's final widths (the paper's data gave them; finer is
//! below what the quantity means). Maximum resolutions are Glidepath's choice, four times
//! Table 2's: a coarser altitude bin would make ε_H = 0.25 · H_bin (Eq. 4) larger than an
//! airliner's sink per second on a 3° path (≈ 12 ft), so every approach step would be
//! labelled "level".

use serde::{Deserialize, Serialize};

use super::features::{STATE_DIM, STATE_NAMES};

/// Table 2's bin widths: D (NM), XTE (NM), H (ft), V (kt), V_z (fpm), G/S (ft/NM),
/// ψ_err (deg), ψ̇ (deg/s), h_e (ft).
pub const TABLE_2_WIDTHS: [f64; STATE_DIM] = [0.05, 0.015, 5.0, 2.0, 50.0, 10.0, 1.0, 0.1, 70.0];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridConfig {
    /// Bounds are the `quantile` and 1 − `quantile` quantiles of each dimension.
    pub quantile: f64,
    pub min_width: [f64; STATE_DIM],
    pub max_width: [f64; STATE_DIM],
}

impl Default for GridConfig {
    fn default() -> Self {
        Self { quantile: 0.005, min_width: TABLE_2_WIDTHS, max_width: TABLE_2_WIDTHS.map(|w| 4.0 * w) }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error("grid.{0}")]
    Config(String),
    #[error("{0} states cannot make a grid (need at least 4)")]
    TooFewStates(usize),
}

/// A cell: one bin index per dimension.
pub type Cell = [u16; STATE_DIM];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateGrid {
    pub lower: [f64; STATE_DIM],
    pub upper: [f64; STATE_DIM],
    pub width: [f64; STATE_DIM],
    pub bins: [u16; STATE_DIM],
    /// The unclamped Freedman–Diaconis widths, for the report.
    pub freedman_diaconis: [f64; STATE_DIM],
}

/// The q-quantile of sorted values, by linear interpolation between order statistics.
pub(super) fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    if i + 1 < sorted.len() { sorted[i] + f * (sorted[i + 1] - sorted[i]) } else { sorted[i] }
}

impl StateGrid {
    pub fn fit(states: &[[f64; STATE_DIM]], config: &GridConfig) -> Result<Self, GridError> {
        if !(config.quantile >= 0.0 && config.quantile < 0.25) {
            return Err(GridError::Config(format!("quantile must be in [0, 0.25), got {}", config.quantile)));
        }
        for d in 0..STATE_DIM {
            let (lo, hi) = (config.min_width[d], config.max_width[d]);
            if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
                return Err(GridError::Config(format!("width of {}: need 0 < min ≤ max, got [{lo}, {hi}]", STATE_NAMES[d])));
            }
        }
        if states.len() < 4 {
            return Err(GridError::TooFewStates(states.len()));
        }
        let n = states.len() as f64;
        let (mut lower, mut upper, mut width, mut fd, mut bins) = ([0.0; STATE_DIM], [0.0; STATE_DIM], [0.0; STATE_DIM], [0.0; STATE_DIM], [0u16; STATE_DIM]);
        for d in 0..STATE_DIM {
            let mut v: Vec<f64> = states.iter().map(|s| s[d]).collect();
            v.sort_by(f64::total_cmp);
            lower[d] = quantile(&v, config.quantile);
            upper[d] = quantile(&v, 1.0 - config.quantile);
            fd[d] = 2.0 * (quantile(&v, 0.75) - quantile(&v, 0.25)) / n.cbrt();
            width[d] = fd[d].clamp(config.min_width[d], config.max_width[d]);
            let count = ((upper[d] - lower[d]) / width[d]).ceil().max(1.0);
            bins[d] = count.min(f64::from(u16::MAX)) as u16;
        }
        Ok(Self { lower, upper, width, bins, freedman_diaconis: fd })
    }

    /// The cell of a state; values beyond the robust bounds fall in the edge bins.
    pub fn cell(&self, s: &[f64; STATE_DIM]) -> Cell {
        let mut c = [0u16; STATE_DIM];
        for d in 0..STATE_DIM {
            let i = ((s[d] - self.lower[d]) / self.width[d]).floor();
            c[d] = i.clamp(0.0, f64::from(self.bins[d] - 1)) as u16;
        }
        c
    }

    /// The centre of a cell.
    pub fn centre(&self, c: &Cell) -> [f64; STATE_DIM] {
        let mut s = [0.0; STATE_DIM];
        for d in 0..STATE_DIM {
            s[d] = self.lower[d] + (f64::from(c[d]) + 0.5) * self.width[d];
        }
        s
    }

    /// Whether a state lies inside the robust bounds in every dimension.
    pub fn contains(&self, s: &[f64; STATE_DIM]) -> bool {
        (0..STATE_DIM).all(|d| s[d] >= self.lower[d] && s[d] <= self.upper[d])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn states(n: usize) -> Vec<[f64; STATE_DIM]> {
        // Dimension 2 (H) uniform on [0, 3000] ft, the rest constant but for an outlier.
        let mut v: Vec<[f64; STATE_DIM]> = (0..n)
            .map(|i| {
                let mut s = [1.0; STATE_DIM];
                s[2] = 3000.0 * i as f64 / (n - 1) as f64;
                s[3] = 140.0 + (i % 10) as f64;
                s
            })
            .collect();
        v[0][3] = 1000.0;
        v
    }

    #[test]
    fn widths_follow_freedman_diaconis_within_the_physical_limits() {
        let s = states(1000);
        let g = StateGrid::fit(&s, &GridConfig::default()).unwrap();
        // H: IQR 1500 ft, n^(1/3) = 10 → 300 ft, clamped to 4 × 5 = 20 ft.
        assert!((g.freedman_diaconis[2] - 300.0).abs() < 1.0, "{:?}", g.freedman_diaconis);
        assert_eq!(g.width[2], 20.0);
        // V: IQR ≈ 5 kt → ≈ 1 kt, raised to Table 2's 2 kt; the 1000 kt outlier is clipped
        // out of the bounds by the 0.5 % quantile.
        assert_eq!(g.width[3], 2.0);
        assert!(g.upper[3] < 150.0, "{}", g.upper[3]);
        // A constant dimension has zero IQR: the minimum width, one bin.
        assert_eq!((g.width[0], g.bins[0]), (0.05, 1));
        assert_eq!(g.bins[2], ((g.upper[2] - g.lower[2]) / 20.0).ceil() as u16);
    }

    #[test]
    fn cells_clamp_to_the_edges_and_centres_fall_back_inside() {
        let g = StateGrid::fit(&states(1000), &GridConfig::default()).unwrap();
        let mut s = [1.0; STATE_DIM];
        s[2] = 1010.0;
        s[3] = 145.0;
        let c = g.cell(&s);
        assert_eq!(g.cell(&g.centre(&c)), c);
        assert!((g.centre(&c)[2] - 1010.0).abs() <= 10.0);
        s[2] = -500.0;
        assert_eq!(g.cell(&s)[2], 0);
        assert!(!g.contains(&s));
        s[2] = 1e9;
        assert_eq!(g.cell(&s)[2], g.bins[2] - 1);
    }

    #[test]
    fn bad_settings_and_too_little_data_are_refused() {
        let bad = GridConfig { quantile: 0.6, ..GridConfig::default() };
        assert!(StateGrid::fit(&states(10), &bad).unwrap_err().to_string().contains("quantile"));
        let mut bad = GridConfig::default();
        bad.max_width[2] = 1.0;
        assert!(StateGrid::fit(&states(10), &bad).unwrap_err().to_string().contains("width of H"));
        assert_eq!(StateGrid::fit(&states(10)[..3], &GridConfig::default()).unwrap_err(), GridError::TooFewStates(3));
    }
}
