//! Hyper-parameter schedules over training progress.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    Constant,
    /// From the initial value down to zero at the end of training (rl-zoo's `lin_<value>`).
    Linear,
}

impl Schedule {
    /// The value at `progress_remaining` ∈ [0, 1] (1 at the start, 0 at the end: SB3's convention).
    pub fn value(self, initial: f64, progress_remaining: f64) -> f64 {
        match self {
            Schedule::Constant => initial,
            Schedule::Linear => initial * progress_remaining.clamp(0.0, 1.0),
        }
    }
}
