//! Weight initialisation drawn from the caller's random stream.

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// How a linear layer's weights are drawn; biases start at zero except for `TorchDefault`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// (Semi-)orthogonal weights scaled by `gain` (Saxe et al. 2013), zero bias: what
    /// Stable-Baselines3 and CleanRL use for PPO (gain √2 hidden, 0.01 policy head, 1 value head).
    Orthogonal { gain: f32 },
    /// PyTorch's `nn.Linear` default: weights and bias uniform in ±1/√fan_in, which the TD3
    /// and DDPG reference implementations keep.
    TorchDefault,
}

/// Weights as a row-major `[fan_in, fan_out]` matrix (burn's layout) and the bias.
pub fn linear_weights(fan_in: usize, fan_out: usize, init: Init, rng: &mut impl Rng) -> (Vec<f32>, Vec<f32>) {
    match init {
        Init::Orthogonal { gain } => (orthogonal(fan_in, fan_out, gain, rng), vec![0.0; fan_out]),
        Init::TorchDefault => {
            let bound = 1.0 / (fan_in as f32).sqrt();
            let w = (0..fan_in * fan_out).map(|_| rng.random_range(-bound..=bound)).collect();
            let b = (0..fan_out).map(|_| rng.random_range(-bound..=bound)).collect();
            (w, b)
        }
    }
}

/// A `rows × cols` row-major matrix with orthonormal rows or columns (whichever are fewer),
/// times `gain`: the Q factor of a Gaussian matrix with the signs of R's diagonal folded in,
/// so that the result is uniformly distributed over orthogonal matrices.
pub fn orthogonal(rows: usize, cols: usize, gain: f32, rng: &mut impl Rng) -> Vec<f32> {
    let (tall, short) = (rows.max(cols), rows.min(cols));
    let g = DMatrix::<f64>::from_fn(tall, short, |_, _| StandardNormal.sample(rng));
    let qr = g.qr();
    let (mut q, r) = (qr.q(), qr.r());
    for j in 0..short {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let m = if rows >= cols { q } else { q.transpose() };
    let mut out = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        for j in 0..cols {
            out.push((m[(i, j)] as f32) * gain);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn orthogonal_columns_are_orthonormal() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for (rows, cols) in [(6, 4), (4, 6), (5, 5)] {
            let w = orthogonal(rows, cols, 2.0, &mut rng);
            let m = DMatrix::from_row_slice(rows, cols, &w.iter().map(|v| *v as f64 / 2.0).collect::<Vec<_>>());
            let gram = if rows >= cols { m.transpose() * &m } else { &m * m.transpose() };
            let eye = DMatrix::<f64>::identity(gram.nrows(), gram.ncols());
            assert!((gram - eye).abs().max() < 1e-5, "{rows}x{cols}");
        }
    }
}
