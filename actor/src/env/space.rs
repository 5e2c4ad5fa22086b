//! Observation and action spaces.

use std::fmt;

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Space {
    /// A box of `low.len()` dimensions; bounds may be infinite.
    Box { low: Vec<f32>, high: Vec<f32> },
    /// The integers `0..n`, carried as one `f32`.
    Discrete { n: u32 },
}

impl Space {
    pub fn uniform_box(dim: usize, low: f32, high: f32) -> Self {
        Space::Box { low: vec![low; dim], high: vec![high; dim] }
    }

    /// Number of `f32` values in one element.
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box { low, .. } => low.len(),
            Space::Discrete { .. } => 1,
        }
    }

    /// Why `x` is not an element of this space, or `None` if it is.
    pub fn violation(&self, x: &[f32]) -> Option<String> {
        if x.len() != self.flat_dim() {
            return Some(format!("expected {} values, got {}", self.flat_dim(), x.len()));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Some(format!("value {i} is not finite"));
        }
        match self {
            Space::Box { low, high } => x
                .iter()
                .enumerate()
                .find(|(i, v)| **v < low[*i] || **v > high[*i])
                .map(|(i, v)| format!("value {i} = {v} is outside [{}, {}]", low[i], high[i])),
            Space::Discrete { n } => {
                let v = x[0];
                (v.fract() != 0.0 || v < 0.0 || v >= *n as f32).then(|| format!("{v} is not an integer in 0..{n}"))
            }
        }
    }

    pub fn contains(&self, x: &[f32]) -> bool {
        self.violation(x).is_none()
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Box { low, high } => {
                let same = low.windows(2).all(|w| w[0] == w[1]) && high.windows(2).all(|w| w[0] == w[1]);
                if same && !low.is_empty() {
                    write!(f, "Box({}, {}, ({},))", low[0], high[0], low.len())
                } else {
                    write!(f, "Box(low={low:?}, high={high:?})")
                }
            }
            Space::Discrete { n } => write!(f, "Discrete({n})"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn membership() {
        let b = Space::uniform_box(2, -1.0, 1.0);
        assert!(b.contains(&[0.5, -1.0]));
        assert!(b.violation(&[1.5, 0.0]).unwrap().contains("outside"));
        assert!(b.violation(&[f32::NAN, 0.0]).unwrap().contains("not finite"));
        assert!(b.violation(&[0.0]).unwrap().contains("expected 2"));
        let d = Space::Discrete { n: 9 };
        assert!(d.contains(&[8.0]));
        assert!(!d.contains(&[9.0]) && !d.contains(&[1.5]) && !d.contains(&[-1.0]));
        assert_eq!(b.to_string(), "Box(-1, 1, (2,))");
    }
}
