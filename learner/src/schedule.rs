//! Hyper-parameter schedules over training progress.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    Constant,
    /// From the initial value down to zero at the end of training (rl-zoo's `lin_<value>`).
    Linear,
    /// From the initial value down to this one at the end of training (paper 002's
    /// learning rate, 3·10⁻⁴ → 10⁻⁶).
    LinearTo(f64),
}

impl Schedule {
    /// The value at `progress_remaining` ∈ [0, 1] (1 at the start, 0 at the end: SB3's convention).
    pub fn value(self, initial: f64, progress_remaining: f64) -> f64 {
        match self {
            Schedule::Constant => initial,
            Schedule::Linear => initial * progress_remaining.clamp(0.0, 1.0),
            Schedule::LinearTo(last) => last + (initial - last) * progress_remaining.clamp(0.0, 1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_run_from_the_initial_value_to_their_end() {
        assert_eq!(Schedule::Constant.value(3e-4, 0.0), 3e-4);
        assert_eq!(Schedule::Linear.value(3e-4, 0.5), 1.5e-4);
        let s = Schedule::LinearTo(1e-6);
        assert_eq!(s.value(3e-4, 1.0), 3e-4);
        assert!((s.value(3e-4, 0.0) - 1e-6).abs() < 1e-18 && (s.value(3e-4, -1.0) - 1e-6).abs() < 1e-18);
        let parsed: std::collections::BTreeMap<String, Schedule> = toml::from_str("lr = { linear_to = 1e-6 }\nclip = \"linear\"").unwrap();
        assert_eq!(parsed["lr"], s);
        assert_eq!(parsed["clip"], Schedule::Linear);
    }
}
