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
