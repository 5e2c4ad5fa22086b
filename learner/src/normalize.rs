//! Running mean/variance normalisation of observations and scaling of rewards, as
//! Stable-Baselines3's `VecNormalize` does, with state that is saved in checkpoints.

use serde::{Deserialize, Serialize};

/// Running mean and variance of vectors, merged batch by batch (Chan et al.'s parallel
/// algorithm), starting from a tiny pseudo-count so the first batch is not divided by zero.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
}

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4 }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merge a batch of row-major samples (`rows × dim`).
    pub fn update(&mut self, batch: &[f32]) {
        let dim = self.dim();
        let n = (batch.len() / dim) as f64;
        if n == 0.0 {
            return;
        }
        let mut mean = vec![0.0; dim];
        for row in batch.chunks_exact(dim) {
            for (m, x) in mean.iter_mut().zip(row) {
                *m += *x as f64 / n;
            }
        }
        let mut var = vec![0.0; dim];
        for row in batch.chunks_exact(dim) {
            for ((v, x), m) in var.iter_mut().zip(row).zip(&mean) {
                *v += (*x as f64 - m).powi(2) / n;
            }
        }
        let total = self.count + n;
        for i in 0..dim {
            let delta = mean[i] - self.mean[i];
            let m2 = self.var[i] * self.count + var[i] * n + delta * delta * self.count * n / total;
            self.mean[i] += delta * n / total;
            self.var[i] = m2 / total;
        }
        self.count = total;
    }
}

/// Observation normalisation: `clip((x − μ) / √(σ² + ε), ±clip)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    pub stats: RunningMeanStd,
    pub clip: f32,
    pub epsilon: f64,
}

impl ObsNormalizer {
    /// SB3's defaults: clip 10, ε 1e-8.
    pub fn new(dim: usize) -> Self {
        Self { stats: RunningMeanStd::new(dim), clip: 10.0, epsilon: 1e-8 }
    }

    /// Normalise row-major observations in place.
    pub fn normalize(&self, obs: &mut [f32]) {
        let dim = self.stats.dim();
        for row in obs.chunks_exact_mut(dim) {
            for (i, x) in row.iter_mut().enumerate() {
                let z = (*x as f64 - self.stats.mean[i]) / (self.stats.var[i] + self.epsilon).sqrt();
                *x = (z as f32).clamp(-self.clip, self.clip);
            }
        }
    }
}

/// Reward scaling by the running standard deviation of the discounted return (SB3's
/// `norm_reward`); the mean is not subtracted so the reward's sign is kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardScaler {
    pub stats: RunningMeanStd,
    pub gamma: f64,
    pub clip: f32,
    /// Discounted return so far of each parallel environment.
    returns: Vec<f64>,
}

impl RewardScaler {
    pub fn new(num_envs: usize, gamma: f64) -> Self {
        Self { stats: RunningMeanStd::new(1), gamma, clip: 10.0, returns: vec![0.0; num_envs] }
    }

    /// Scale one batched step's rewards in place; `dones` restart the running returns.
    pub fn scale(&mut self, rewards: &mut [f32], dones: &[bool]) {
        for (ret, r) in self.returns.iter_mut().zip(rewards.iter()) {
            *ret = *ret * self.gamma + *r as f64;
        }
        let batch: Vec<f32> = self.returns.iter().map(|r| *r as f32).collect();
        self.stats.update(&batch);
        let std = (self.stats.var[0] + 1e-8).sqrt();
        for r in rewards.iter_mut() {
            *r = ((*r as f64 / std) as f32).clamp(-self.clip, self.clip);
        }
        for (ret, done) in self.returns.iter_mut().zip(dones) {
            if *done {
                *ret = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_stats_match_batch_stats() {
        let data: Vec<f32> = (0..300).map(|i| ((i * 37) % 101) as f32 * 0.1 - 3.0).collect();
        let mut rms = RunningMeanStd::new(3);
        for chunk in data.chunks(30) {
            rms.update(chunk);
        }
        for d in 0..3 {
            let col: Vec<f64> = data.iter().skip(d).step_by(3).map(|v| *v as f64).collect();
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            let var = col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / col.len() as f64;
            assert!((rms.mean[d] - mean).abs() < 1e-5 && (rms.var[d] - var).abs() < 1e-4);
        }
        let mut norm = ObsNormalizer::new(3);
        norm.stats = rms;
        let mut x = data[..3].to_vec();
        norm.normalize(&mut x);
        assert!(x.iter().all(|v| v.abs() < 3.0));
    }
}
