//! Classical, non-learning baseline guidance for the glide task: a Dubins path (Dubins
//! 1957, via the `dubins_paths` crate) to a point on the extended centreline, sized so the
//! aircraft's glide ends at the target, planned in the air-mass frame with the "moving
//! target" wind correction of Klein et al. (cited in paper 004 §3): in the air mass the
//! target drifts by −wind·t, so the path aims at where the target will be, air-relative,
//! when the glide ends.
//!
//! Replanned at every decision, it commands the heading the path reaches a short lookahead
//! ahead of the aircraft, which the inner-loop autopilot then flies.

use dubins_paths::f64::{DubinsPath, PosRot};

use crate::env::GlideEnv;
use crate::fdm::units::G0;

#[derive(Clone, Debug, PartialEq)]
pub struct DubinsGuidance {
    /// Turn radius = V²/(g·tan(bank_fraction·bank_limit)): margin for the autopilot's lag.
    pub bank_fraction: f64,
    /// Shortest final straight leg, m.
    pub min_final_m: f64,
    /// Lookahead along the path for the heading command, s.
    pub lookahead_s: f64,
    /// Height (m) the plan keeps in hand at the target: arriving a little high is inside the
    /// 100 m target sphere, arriving low is a ground contact short of it.
    pub arrival_height_m: f64,
    /// Fraction of the still-air glide ratio the plan counts on: turns and autopilot
    /// transients cost height that the wings-level trim does not know about.
    pub glide_efficiency: f64,
}

impl Default for DubinsGuidance {
    fn default() -> Self {
        Self { bank_fraction: 0.75, min_final_m: 300.0, lookahead_s: 2.0, arrival_height_m: 30.0, glide_efficiency: 0.9 }
    }
}

/// What the guidance needs to know, in the runway frame (x along the landing direction,
/// y right, target at the origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuidanceInput {
    pub x_m: f64,
    pub y_m: f64,
    pub height_m: f64,
    /// Runway-frame heading, rad.
    pub heading_rad: f64,
    pub tas_mps: f64,
    /// Still-air glide ratio.
    pub glide_ratio: f64,
    pub wind_x_mps: f64,
    pub wind_y_mps: f64,
    pub bank_limit_rad: f64,
}

impl GuidanceInput {
    pub fn from_env(env: &GlideEnv) -> Self {
        let g = env.geometry();
        let fs = env.flight_state();
        let psi_r = env.config().runway_heading_deg.to_radians();
        let (s, c) = psi_r.sin_cos();
        let w = env.wind().steady_ned();
        Self {
            x_m: g.x_m,
            y_m: g.y_m,
            height_m: g.h_m,
            heading_rad: g.heading_rad,
            tas_mps: fs.air.airspeed_mps,
            glide_ratio: env.trim().glide_ratio(),
            wind_x_mps: w.x * c + w.y * s,
            wind_y_mps: -w.x * s + w.y * c,
            bank_limit_rad: env.config().autopilot.bank_limit_deg.to_radians(),
        }
    }
}

/// Runway frame (x, y, heading clockwise from x) → the crate's math frame (CCW from x').
fn to_math(x: f64, y: f64, heading: f64) -> PosRot {
    PosRot::from_floats(y, x, std::f64::consts::FRAC_PI_2 - heading)
}

/// One decision's plan geometry: what both the heading command and the approach mismatch
/// are computed from, so that the learned task's shaping and the baseline agree.
struct Plan {
    speed_mps: f64,
    radius_m: f64,
    /// Air distance the glide has left before the arrival height.
    air_distance_m: f64,
    /// The target's position in the air-mass frame when the glide ends.
    target: (f64, f64),
    start: PosRot,
}

impl Plan {
    fn path_to_final(&self, final_m: f64) -> Option<DubinsPath> {
        DubinsPath::shortest_from(self.start, to_math(self.target.0 - final_m, self.target.1, 0.0), self.radius_m).ok()
    }
    /// Length of the Dubins path onto the centreline `final_m` before the target, plus
    /// that final leg.
    fn total(&self, final_m: f64) -> f64 {
        self.path_to_final(final_m).map_or(f64::INFINITY, |p| p.length() + final_m)
    }
}

impl DubinsGuidance {
    fn plan(&self, inp: &GuidanceInput) -> Plan {
        let v = inp.tas_mps.max(10.0);
        let radius_m = v * v / (G0 * (self.bank_fraction * inp.bank_limit_rad).tan());
        // Air distance left before the ground; the glide lasts that long whatever the path.
        let air_distance_m = (inp.height_m - self.arrival_height_m).max(0.0) * inp.glide_ratio * self.glide_efficiency;
        let t_end = air_distance_m / v;
        // Air-mass frame: the target has moved by −wind·t_end when the glide ends.
        let target = (-inp.wind_x_mps * t_end, -inp.wind_y_mps * t_end);
        Plan { speed_mps: v, radius_m, air_distance_m, target, start: to_math(inp.x_m, inp.y_m, inp.heading_rad) }
    }

    /// How far, in metres of air path, the aircraft is from an energy-matched approach
    /// lined up with the runway: |L − A|, where L is the shortest path that joins the
    /// extended centreline `min_final_m` out on the runway heading and flies that final to
    /// the target (a Dubins path at this guidance's turn radius, in the air-mass frame with
    /// the moving target), and A the air distance the glide has left. Zero on the paths
    /// this baseline flies; positive when the aircraft is too low to get there lined up
    /// (L > A) or holds height it must still lose (A > L). Once on the final leg — past its
    /// start, within the target radius of the centreline and within 30° of the runway
    /// heading — L is the straight distance left, since a Dubins path back to the leg's
    /// start would need a loop the approach does not fly.
    pub fn approach_mismatch_m(&self, inp: &GuidanceInput, target_radius_m: f64) -> f64 {
        let plan = self.plan(inp);
        let (dx, dy) = (plan.target.0 - inp.x_m, plan.target.1 - inp.y_m);
        let heading_error = crate::fdm::wrap_pi(inp.heading_rad);
        let on_final = dx >= 0.0 && dx < self.min_final_m && dy.abs() < target_radius_m && heading_error.abs() < 30f64.to_radians();
        let length = if on_final { dx.hypot(dy) } else { plan.total(self.min_final_m) };
        // An unreachable pose (the crate's numerical failure) counts as a full orbit away.
        let length = if length.is_finite() { length } else { 2.0 * std::f64::consts::TAU * plan.radius_m };
        (length - plan.air_distance_m).abs()
    }

    /// The runway-frame heading to command now.
    pub fn heading_command(&self, inp: &GuidanceInput) -> f64 {
        let plan = self.plan(inp);
        let (v, air_distance, (tx, ty)) = (plan.speed_mps, plan.air_distance_m, plan.target);
        // Out of reach even with the shortest final: stretch nothing, fly straight at where
        // the target will be (the best chance of reaching it at all).
        if plan.total(self.min_final_m) > air_distance {
            return (ty - inp.y_m).atan2(tx - inp.x_m).rem_euclid(std::f64::consts::TAU);
        }
        // Choose the final-leg length whose total path uses exactly the air distance left:
        // extending the final burns surplus height.
        let (mut lo, mut hi) = (self.min_final_m, air_distance.max(self.min_final_m));
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if plan.total(mid) < air_distance { lo = mid } else { hi = mid }
        }
        match plan.path_to_final(lo) {
            Some(path) if path.length() > v * self.lookahead_s => {
                let q = path.sample(v * self.lookahead_s);
                (std::f64::consts::FRAC_PI_2 - q.rot()).rem_euclid(std::f64::consts::TAU)
            }
            // On the final leg: fly the runway heading.
            _ => 0.0,
        }
    }

    /// The action for `env` now, in its own action space.
    pub fn act(&self, env: &GlideEnv) -> Vec<f32> {
        let heading = self.heading_command(&GuidanceInput::from_env(env));
        env.action_for_heading(heading)
    }
}
