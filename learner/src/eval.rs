//! Deterministic evaluation of a policy on fresh episodes.

use glidepath_actor::env::{Env, EnvError};
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    pub returns: Vec<f64>,
    pub mean: f64,
    pub std: f64,
}

/// Run `episodes` episodes, episode `i` reset with seed `seed + i`, choosing actions with
/// `act(observation, first_step_of_episode)`; returns the undiscounted returns.
pub fn evaluate<E: Env>(env: &mut E, episodes: usize, seed: u64, mut act: impl FnMut(&[f32], bool) -> Vec<f32>) -> Result<Evaluation, EnvError> {
    let mut returns = Vec::with_capacity(episodes);
    for i in 0..episodes {
        let mut obs = env.reset(Some(seed + i as u64), None)?;
        let (mut total, mut first) = (0.0, true);
        loop {
            let step = env.step(&act(&obs, first))?;
            first = false;
            total += step.reward;
            if step.terminated || step.truncated {
                break;
            }
            obs = step.obs;
        }
        returns.push(total);
    }
    let mean = returns.iter().sum::<f64>() / episodes.max(1) as f64;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / episodes.max(1) as f64).sqrt();
    Ok(Evaluation { returns, mean, std })
}

/// Spearman's rank correlation (ties get their average rank).
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    fn ranks(x: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|i, j| x[*i].total_cmp(&x[*j]));
        let mut r = vec![0.0; x.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
                j += 1;
            }
            for k in i..=j {
                r[idx[k]] = (i + j) as f64 / 2.0 + 1.0;
            }
            i = j + 1;
        }
        r
    }
    let (ra, rb) = (ranks(a), ranks(b));
    let n = a.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let (va, vb): (f64, f64) = (ra.iter().map(|x| (x - ma).powi(2)).sum(), rb.iter().map(|y| (y - mb).powi(2)).sum());
    cov / (va * vb).sqrt()
}

#[cfg(test)]
mod tests {
    use super::spearman;

    #[test]
    fn spearman_known_values() {
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // Monotone but non-linear is still 1; one swap of five gives 1 − 6·2/(5·24) = 0.9.
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1.0, 8.0, 27.0, 64.0, 125.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0, 5.0], &[2.0, 1.0, 3.0, 4.0, 5.0]) - 0.9).abs() < 1e-12);
    }
}
