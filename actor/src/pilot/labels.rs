//! Expert action labels of paper 000 §5.4: the nine primitives
//! {climb, level, descend} × {left, straight, right} (Eq. 3), read from the altitude and
//! track change over each 1 Hz step with the thresholds ε_H = max(0.25 · H_bin, 2 ft)
//! (Eq. 4) and ε_ψ = 2°.
//!
//! The height change over a step is the mean of its two fixes' reported vertical rates
//! times the step, not the difference of the altitudes: ADS-B altitudes come in 25 ft
//! steps, more than an airliner sinks in a second on a 3° path (≈ 12 ft), so altitude
//! differences read 0 or −25 ft at random on a steady descent (37 % of the LFPG steps
//! were labelled "level" that way). The vertical rate comes in 64 fpm steps (≈ 1 ft/s).

use serde::{Deserialize, Serialize};

use super::features::index::{PSI_ERR, VZ};
use super::features::{wrap_180, STATE_DIM};

pub const N_ACTIONS: usize = 9;
/// ε_ψ of §5.4, deg per step.
pub const TURN_THRESHOLD_DEG: f64 = 2.0;
/// The floor of ε_H (Eq. 4), ft per step.
pub const MIN_VERTICAL_THRESHOLD_FT: f64 = 2.0;

/// The data's step, s (1 Hz).
const STEP_S: f64 = 1.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Vertical {
    Climb,
    Level,
    Descend,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Lateral {
    Left,
    Straight,
    Right,
}

/// One of the nine primitives; its index is 3 · vertical + lateral.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ApproachAction {
    pub vertical: Vertical,
    pub lateral: Lateral,
}

impl ApproachAction {
    pub fn index(self) -> usize {
        3 * self.vertical as usize + self.lateral as usize
    }

    pub fn from_index(i: usize) -> Option<Self> {
        const V: [Vertical; 3] = [Vertical::Climb, Vertical::Level, Vertical::Descend];
        const L: [Lateral; 3] = [Lateral::Left, Lateral::Straight, Lateral::Right];
        (i < N_ACTIONS).then(|| Self { vertical: V[i / 3], lateral: L[i % 3] })
    }

    pub fn name(self) -> String {
        format!("{:?}-{:?}", self.vertical, self.lateral).to_lowercase()
    }
}

/// ε_H of Eq. 4 for an altitude bin width, ft.
pub fn vertical_threshold_ft(h_bin_ft: f64) -> f64 {
    (0.25 * h_bin_ft).max(MIN_VERTICAL_THRESHOLD_FT)
}

/// The action that took state `s` to `next`: the height change (from the vertical
/// rates) against ε_H, the track change (heading error difference, wrapped) against ε_ψ.
pub fn label(s: &[f64; STATE_DIM], next: &[f64; STATE_DIM], h_bin_ft: f64) -> ApproachAction {
    let eps_h = vertical_threshold_ft(h_bin_ft);
    let dh = 0.5 * (s[VZ] + next[VZ]) / 60.0 * STEP_S;
    let vertical = if dh > eps_h {
        Vertical::Climb
    } else if dh < -eps_h {
        Vertical::Descend
    } else {
        Vertical::Level
    };
    let dpsi = wrap_180(next[PSI_ERR] - s[PSI_ERR]);
    let lateral = if dpsi > TURN_THRESHOLD_DEG {
        Lateral::Right
    } else if dpsi < -TURN_THRESHOLD_DEG {
        Lateral::Left
    } else {
        Lateral::Straight
    };
    ApproachAction { vertical, lateral }
}

/// Labels of consecutive states: one per step, `states.len() − 1` in all.
pub fn label_approach(states: &[[f64; STATE_DIM]], h_bin_ft: f64) -> Vec<ApproachAction> {
    states.windows(2).map(|w| label(&w[0], &w[1], h_bin_ft)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(vz_fpm: f64, psi_err: f64) -> [f64; STATE_DIM] {
        let mut s = [0.0; STATE_DIM];
        s[VZ] = vz_fpm;
        s[PSI_ERR] = psi_err;
        s
    }

    #[test]
    fn thresholds_follow_eq_4() {
        assert_eq!(vertical_threshold_ft(5.0), 2.0);
        assert_eq!(vertical_threshold_ft(20.0), 5.0);
        // A 3° descent at 140 kt sinks 742 ft/min, 12.4 ft per second: "descend" with 20 ft
        // bins.
        assert_eq!(label(&state(-742.0, 0.0), &state(-742.0, 0.5), 20.0), ApproachAction { vertical: Vertical::Descend, lateral: Lateral::Straight });
        // Within ε_H (5 ft per second = 300 fpm) and ε_ψ both ways: level, straight.
        assert_eq!(label(&state(290.0, 0.0), &state(298.0, -1.9), 20.0).index(), 4);
        assert_eq!(label(&state(-290.0, 0.0), &state(-298.0, 1.9), 20.0).index(), 4);
        assert_eq!(label(&state(300.0, 0.0), &state(320.0, 2.1), 20.0), ApproachAction { vertical: Vertical::Climb, lateral: Lateral::Right });
        // The mean of the two rates decides: a level-off in mid-step.
        assert_eq!(label(&state(-742.0, 0.0), &state(0.0, 0.0), 20.0).vertical, Vertical::Descend);
        assert_eq!(label(&state(-500.0, 0.0), &state(0.0, 0.0), 20.0).vertical, Vertical::Level);
        // Across ±180° the turn is the short way round.
        assert_eq!(label(&state(0.0, 179.0), &state(0.0, -178.0), 20.0).lateral, Lateral::Right);
        assert_eq!(label(&state(0.0, -179.0), &state(0.0, 178.0), 20.0).lateral, Lateral::Left);
    }

    #[test]
    fn indices_round_trip_over_all_nine() {
        for i in 0..N_ACTIONS {
            assert_eq!(ApproachAction::from_index(i).unwrap().index(), i);
        }
        assert_eq!(ApproachAction::from_index(9), None);
        assert_eq!(ApproachAction::from_index(8).unwrap().name(), "descend-right");
        assert_eq!(label_approach(&[state(0.0, 0.0), state(-1200.0, -5.0), state(-1200.0, -5.0)], 5.0).iter().map(|a| a.index()).collect::<Vec<_>>(), vec![6, 7]);
    }
}
