//! Paper 000 §7's comparison of agent and expert: trajectories re-parameterised by
//! distance to the threshold (a grid from 15 NM to 0), per variable the mean and the
//! P10–P90 band at every grid distance, and the share of the grid where the agent's mean
//! lies inside the experts' band.

use super::features::index::{D, GS, H, V, VZ, XTE};
use super::features::STATE_DIM;
use super::grid::quantile;

/// The variables compared, by state index: H (ft), V (kt), V_z (fpm), G/S (ft/NM) and the
/// lateral profile of Fig. 5e–f, XTE (NM).
pub const COMPARED: [(usize, &str); 5] =
    [(H, "altitude (ft)"), (V, "groundspeed (kt)"), (VZ, "vertical speed (fpm)"), (GS, "glide slope (ft/NM)"), (XTE, "cross-track (NM)")];

/// Distances from `from_nm` down to 0 in steps of `step_nm`.
pub fn distance_grid(from_nm: f64, step_nm: f64) -> Vec<f64> {
    let n = (from_nm / step_nm).round() as usize;
    (0..=n).map(|i| from_nm - i as f64 * step_nm).collect()
}

/// A trajectory's value of state dimension `dim` at each grid distance: linear
/// interpolation between the two states whose distances bracket it, the first such pair
/// (a trajectory that never comes that close, or starts closer, has none there).
pub fn resample(states: &[[f64; STATE_DIM]], dim: usize, grid: &[f64]) -> Vec<Option<f64>> {
    grid.iter()
        .map(|&g| {
            states.windows(2).find_map(|w| {
                let (a, b) = (&w[0], &w[1]);
                let (hi, lo) = if a[D] >= b[D] { (a, b) } else { (b, a) };
                (hi[D] >= g && g >= lo[D]).then(|| {
                    let span = hi[D] - lo[D];
                    let f = if span > 0.0 { (hi[D] - g) / span } else { 0.0 };
                    hi[dim] + f * (lo[dim] - hi[dim])
                })
            })
        })
        .collect()
}

/// Mean, P10 and P90 of the values at one grid distance, and how many there were.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    pub mean: f64,
    pub p10: f64,
    pub p90: f64,
    pub n: usize,
}

/// The band at every grid distance over a set of resampled trajectories (`None` where
/// fewer than `min_n` trajectories reach it).
pub fn bands(resampled: &[Vec<Option<f64>>], min_n: usize) -> Vec<Option<Band>> {
    let len = resampled.first().map_or(0, Vec::len);
    (0..len)
        .map(|i| {
            let mut v: Vec<f64> = resampled.iter().filter_map(|r| r[i]).collect();
            if v.len() < min_n.max(1) {
                return None;
            }
            v.sort_by(f64::total_cmp);
            Some(Band { mean: v.iter().sum::<f64>() / v.len() as f64, p10: quantile(&v, 0.1), p90: quantile(&v, 0.9), n: v.len() })
        })
        .collect()
}

/// Of the grid distances where both have a band: the share where the agent's mean lies
/// within the experts' P10–P90, the mean absolute difference of the means, and how many
/// distances were compared.
pub fn coverage(agent: &[Option<Band>], expert: &[Option<Band>]) -> (f64, f64, usize) {
    let pairs: Vec<(&Band, &Band)> = agent.iter().zip(expert).filter_map(|(a, e)| Some((a.as_ref()?, e.as_ref()?))).collect();
    if pairs.is_empty() {
        return (0.0, f64::NAN, 0);
    }
    let inside = pairs.iter().filter(|(a, e)| a.mean >= e.p10 && a.mean <= e.p90).count();
    let mad = pairs.iter().map(|(a, e)| (a.mean - e.mean).abs()).sum::<f64>() / pairs.len() as f64;
    (inside as f64 / pairs.len() as f64, mad, pairs.len())
}

/// The two-sample Kolmogorov–Smirnov statistic: the largest gap between the empirical
/// distribution functions (`None` when either sample is empty).
pub fn ks_statistic(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (mut i, mut j, mut gap) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        gap = gap.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
    }
    Some(gap)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn descent(from: f64, dh: f64) -> Vec<[f64; STATE_DIM]> {
        (0..=((from / 0.04) as usize))
            .map(|k| {
                let mut s = [0.0; STATE_DIM];
                s[D] = from - 0.04 * k as f64;
                s[2] = 318.4 * s[D] + dh;
                s
            })
            .collect()
    }

    #[test]
    fn trajectories_resample_by_distance_and_bands_cover_the_experts() {
        let grid = distance_grid(10.0, 0.5);
        assert_eq!((grid.len(), grid[0], grid[20]), (21, 10.0, 0.0));
        let r = resample(&descent(8.0, 0.0), 2, &grid);
        assert_eq!(r[0], None, "the trajectory starts at 8 NM");
        assert!((r[4].unwrap() - 318.4 * 8.0).abs() < 1e-6);
        assert!((r[10].unwrap() - 318.4 * 5.0).abs() < 1e-6, "{:?}", r[10]);
        let experts: Vec<_> = (0..11).map(|i| resample(&descent(9.0, -50.0 + 10.0 * i as f64), 2, &grid)).collect();
        let e = bands(&experts, 3);
        let b = e[10].unwrap();
        assert!((b.mean - 318.4 * 5.0).abs() < 1e-6 && (b.p10 - (b.mean - 40.0)).abs() < 1e-6 && (b.p90 - (b.mean + 40.0)).abs() < 1e-6, "{b:?}");
        assert_eq!(e[0], None, "no expert reaches 10 NM");
        // On the experts' mean: inside everywhere; 45 ft high: outside the ±40 ft band.
        let on = bands(&[resample(&descent(9.0, 0.0), 2, &grid)], 1);
        let (inside, mad, n) = coverage(&on, &e);
        assert_eq!((inside, n), (1.0, 19), "compared from 9 NM, where the experts begin, to 0");
        assert!(mad < 1e-6);
        let high = bands(&[resample(&descent(9.0, 45.0), 2, &grid)], 1);
        assert_eq!(coverage(&high, &e).0, 0.0);
    }

    #[test]
    fn ks_statistic_is_the_largest_gap_between_distribution_functions() {
        assert_eq!(ks_statistic(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), Some(0.0));
        assert_eq!(ks_statistic(&[1.0, 2.0], &[3.0, 4.0]), Some(1.0));
        assert_eq!(ks_statistic(&[1.0, 2.0, 3.0, 4.0], &[2.5]), Some(0.5));
        assert_eq!(ks_statistic(&[], &[1.0]), None);
    }
}
