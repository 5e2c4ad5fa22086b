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

/// A value set at environment steps, linear between them and held after the last
/// (RLlib's piecewise schedules); before the first point it runs from `initial` at step
/// 0. Empty: `initial` throughout. E.g. `[[2_000_000, 0.99], [3_000_000, 0.999]]` holds
/// 0.99 to 2 M steps and raises it to 0.999 by 3 M.
pub type StepSchedule = Vec<(u64, f64)>;

/// The value of `points` (a [`StepSchedule`]) at environment step `step`.
pub fn value_at_step(points: &[(u64, f64)], initial: f64, step: u64) -> f64 {
    let mut before = (0u64, initial);
    for &(at, value) in points {
        if step < at {
            let span = (at - before.0) as f64;
            let f = if span > 0.0 { (step - before.0) as f64 / span } else { 1.0 };
            return before.1 + f * (value - before.1);
        }
        before = (at, value);
    }
    before.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_schedule_starts_at_the_initial_value_and_holds_its_last_point() {
        let points = [(2_000_000, 0.99), (3_000_000, 0.999)];
        assert_eq!(value_at_step(&points, 0.99, 0), 0.99);
        assert_eq!(value_at_step(&points, 0.99, 1_999_999), 0.99);
        assert!((value_at_step(&points, 0.99, 2_500_000) - 0.9945).abs() < 1e-12);
        assert_eq!(value_at_step(&points, 0.99, 3_000_000), 0.999);
        assert_eq!(value_at_step(&points, 0.99, u64::MAX), 0.999);
        assert!((value_at_step(&[(100, 1.0)], 0.5, 50) - 0.75).abs() < 1e-12);
        assert_eq!(value_at_step(&[], 0.9, 7), 0.9);
        let parsed: std::collections::BTreeMap<String, StepSchedule> = toml::from_str("gamma = [[2_000_000, 0.99], [3_000_000, 0.999]]").unwrap();
        assert_eq!(parsed["gamma"], points);
    }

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
