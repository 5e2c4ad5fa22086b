//! The classical baseline of the ship-deck task: pursuit of the pad's predicted position,
//! then a descent synchronised with the deck's heave.
//!
//! - Approach: the horizontal command is the pad's velocity plus a gain on the distance to
//!   where the pad will be when the UAV gets there (time to go = distance / top speed),
//!   bounded by 5 m/s; the UAV yaws to face the pad, so the forward camera finds the
//!   marker. It keeps 2 m above the superstructure until within 4 m of the pad (the
//!   pad's edge is 7.5 m aft of the superstructure).
//! - Over the pad: it holds `hover_height_m` above the deck (matching the deck's vertical
//!   velocity, so it rides the heave) until the horizontal error is inside
//!   `capture_radius_m`, then sinks at `descent_mps` relative to the deck — below the
//!   landing limit however the deck heaves, because the deck's own vertical velocity is
//!   fed forward, taken `lead_s` ahead (the vehicle's velocity loop lags its command by
//!   about that much).
//!
//! It reads the true state (it is the baseline, not a policy); it flies the continuous
//! variant's command through the same vehicle, and `action` maps the command to either
//! action space.

use nalgebra::Vector3;

use super::{ShipDeckActions, ShipDeckEnv, DELTA_V_MPS, DELTA_YAW_RATE_DEG_S, MAX_SPEED_MPS, MAX_YAW_RATE_DEG_S};
use crate::fdm::multirotor::VelocityCommand;
use crate::fdm::wrap_pi;

#[derive(Clone, Debug, PartialEq)]
pub struct DeckGuidance {
    /// 1/s on the distance to the predicted pad.
    pub approach_gain: f64,
    pub hover_height_m: f64,
    pub capture_radius_m: f64,
    /// Sink rate relative to the deck on the final descent, m/s.
    pub descent_mps: f64,
    /// 1/s on the yaw error.
    pub yaw_gain: f64,
    /// How far ahead the deck's vertical velocity is fed forward, s.
    pub lead_s: f64,
}

impl Default for DeckGuidance {
    fn default() -> Self {
        Self { approach_gain: 0.6, hover_height_m: 3.0, capture_radius_m: 0.5, descent_mps: 0.2, yaw_gain: 1.0, lead_s: 0.4 }
    }
}

impl DeckGuidance {
    /// The command for the running episode's state; `None` before `reset`.
    pub fn command(&self, env: &ShipDeckEnv) -> Option<VelocityCommand> {
        let (uav, ship, t) = env.world()?;
        let s = uav.state();
        let p = &env.config().ship;
        let pose = ship.pose(t);
        let pad_local = env.pad_ship();
        let pad = pose.to_world(pad_local);
        let pad_v = pose.point_velocity(pad_local);
        let to_pad = pad - s.position_ned;
        let distance_h = to_pad.xy().norm();
        let t_go = distance_h / MAX_SPEED_MPS;
        let predicted = to_pad + pad_v * t_go;
        let mut v = pad_v + self.approach_gain * Vector3::new(predicted.x, predicted.y, 0.0);
        let h = v.xy().norm();
        if h > MAX_SPEED_MPS {
            v.x *= MAX_SPEED_MPS / h;
            v.y *= MAX_SPEED_MPS / h;
        }
        let height_above_deck = to_pad.z;
        let deck_up = -ship.pose(t + self.lead_s).point_velocity(pad_local).z;
        let up = if distance_h > 4.0 {
            // Clear the superstructure (and its heave) on the way in.
            let target = p.superstructure_height_m + 2.0;
            (0.8 * (target - height_above_deck)).clamp(-2.0, 2.0)
        } else if distance_h > self.capture_radius_m && height_above_deck > 0.5 {
            deck_up + (0.8 * (self.hover_height_m - height_above_deck)).clamp(-1.0, 1.0)
        } else {
            deck_up - self.descent_mps
        };
        let yaw_error = if distance_h > 3.0 { wrap_pi(to_pad.y.atan2(to_pad.x) - s.yaw_rad) } else { 0.0 };
        let r_max = MAX_YAW_RATE_DEG_S.to_radians();
        let (ys, yc) = s.yaw_rad.sin_cos();
        Some(VelocityCommand {
            forward_mps: yc * v.x + ys * v.y,
            right_mps: -ys * v.x + yc * v.y,
            up_mps: up.clamp(-MAX_SPEED_MPS, MAX_SPEED_MPS),
            yaw_rate_rad_s: (self.yaw_gain * yaw_error).clamp(-r_max, r_max),
        })
    }

    /// The action that flies the command: the continuous variant's scaled command, or the
    /// Table 1 step that most reduces the gap between the held and the wanted command.
    pub fn action(&self, env: &ShipDeckEnv, held: &VelocityCommand) -> Option<Vec<f32>> {
        let c = self.command(env)?;
        Some(match env.config().actions {
            ShipDeckActions::Continuous => {
                vec![(c.forward_mps / MAX_SPEED_MPS) as f32, (c.right_mps / MAX_SPEED_MPS) as f32, (c.up_mps / MAX_SPEED_MPS) as f32, (c.yaw_rate_rad_s.to_degrees() / MAX_YAW_RATE_DEG_S) as f32]
            }
            ShipDeckActions::Discrete => {
                let gaps = [
                    (c.forward_mps - held.forward_mps) / DELTA_V_MPS,
                    (c.right_mps - held.right_mps) / DELTA_V_MPS,
                    (c.up_mps - held.up_mps) / DELTA_V_MPS,
                    (c.yaw_rate_rad_s - held.yaw_rate_rad_s).to_degrees() / DELTA_YAW_RATE_DEG_S,
                ];
                let (axis, gap) = gaps.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).map(|(i, g)| (i, *g)).unwrap_or((0, 0.0));
                let index = if gap.abs() < 0.5 {
                    8
                } else {
                    match (axis, gap > 0.0) {
                        (0, true) => 0,
                        (1, true) => 1,
                        (2, true) => 2,
                        (0, false) => 3,
                        (1, false) => 4,
                        (2, false) => 5,
                        (_, true) => 6,
                        (_, false) => 7,
                    }
                };
                vec![index as f32]
            }
        })
    }
}
