//! Deterministic evaluation of a policy on fresh episodes: the undiscounted returns, the
//! lengths and, for tasks with an outcome, the successes. One loop serves the
//! verification runs ([`evaluate`], any controller) and the checkpoints a job scores
//! ([`evaluate_policy`], a stored policy with its action masks and memory).

use glidepath_actor::env::{Env, EnvError, Tunable};
use rand::SeedableRng;
use serde::Serialize;

use crate::checkpoint::{CheckpointError, Policy};

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    pub returns: Vec<f64>,
    pub lengths: Vec<u64>,
    /// Whether each episode succeeded; `None` where the task has no outcome.
    pub successes: Option<Vec<bool>>,
    pub mean: f64,
    pub std: f64,
}

impl Evaluation {
    pub fn mean_length(&self) -> f64 {
        self.lengths.iter().sum::<u64>() as f64 / self.lengths.len().max(1) as f64
    }

    /// The share of successful episodes; `None` where the task has no outcome.
    pub fn success_rate(&self) -> Option<f64> {
        self.successes.as_ref().map(|s| s.iter().filter(|&&ok| ok).count() as f64 / s.len().max(1) as f64)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("evaluation episode: {0}")]
    Env(#[from] EnvError),
    #[error("evaluated policy: {0}")]
    Policy(#[from] CheckpointError),
}

/// Run `episodes` episodes, episode `i` reset with seed `seed + i`, choosing actions with
/// `act(observation, first_step_of_episode)`; returns the undiscounted returns.
pub fn evaluate<E: Env>(env: &mut E, episodes: usize, seed: u64, mut act: impl FnMut(&[f32], bool) -> Vec<f32>) -> Result<Evaluation, EnvError> {
    run(env, episodes, seed, |_, obs, first| Ok(act(obs, first)), |_| None)
}

/// A stored policy's evaluation, acting deterministically (the mode of its distribution)
/// under the environment's action masks where it was trained with them, its memory reset
/// at every episode's start; success is the task's outcome ([`Tunable::outcome`]).
pub fn evaluate_policy<E: Tunable>(env: &mut E, policy: &Policy, episodes: usize, seed: u64) -> Result<Evaluation, EvalError> {
    policy.check_spaces(env.observation_space(), env.action_space())?;
    // Deterministic actions draw nothing; the generator only fills the signature.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut state = policy.initial_state();
    let masked = policy.masks_actions();
    run(
        env,
        episodes,
        seed,
        |env: &E, obs, first| {
            let mask = if masked { env.action_mask() } else { None };
            Ok(policy.act_masked(obs, mask.as_deref(), &mut state, first, true, &mut rng)?)
        },
        |info| E::outcome(info).map(|(_, success)| success),
    )
}

fn run<E: Env, X: From<EnvError>>(
    env: &mut E,
    episodes: usize,
    seed: u64,
    mut act: impl FnMut(&E, &[f32], bool) -> Result<Vec<f32>, X>,
    outcome: impl Fn(&E::Info) -> Option<bool>,
) -> Result<Evaluation, X> {
    let (mut returns, mut lengths, mut successes) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes), Vec::with_capacity(episodes));
    for i in 0..episodes {
        let mut obs = env.reset(Some(seed + i as u64), None)?;
        let (mut total, mut length, mut first) = (0.0, 0u64, true);
        loop {
            let action = act(env, &obs, first)?;
            let step = env.step(&action)?;
            first = false;
            total += step.reward;
            length += 1;
            if step.terminated || step.truncated {
                successes.push(outcome(&step.info));
                break;
            }
            obs = step.obs;
        }
        returns.push(total);
        lengths.push(length);
    }
    let mean = returns.iter().sum::<f64>() / episodes.max(1) as f64;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / episodes.max(1) as f64).sqrt();
    // A task has an outcome when its episodes report one.
    let successes = successes.iter().all(Option::is_some).then(|| successes.into_iter().flatten().collect()).filter(|s: &Vec<bool>| !s.is_empty());
    Ok(Evaluation { returns, lengths, successes, mean, std })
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
