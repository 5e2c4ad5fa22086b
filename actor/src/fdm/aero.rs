//! Aerodynamic forces and moments of an [`Aircraft`] from its coefficient data.

use nalgebra::Vector3;

use super::aircraft::Aircraft;
use super::rigid_body::Loads;

/// Control-surface deflections, radians (sign conventions of the aircraft file).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Controls {
    pub elevator: f64,
    pub aileron: f64,
    pub rudder: f64,
}

impl Controls {
    /// Clamp every surface to the aircraft's limits.
    pub fn clamped(self, ac: &Aircraft) -> Self {
        let l = &ac.limits;
        Self {
            elevator: self.elevator.clamp(l.elevator.0, l.elevator.1),
            aileron: self.aileron.clamp(l.aileron.0, l.aileron.1),
            rudder: self.rudder.clamp(l.rudder.0, l.rudder.1),
        }
    }
}

/// Air data of the flow around the aircraft.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AirData {
    pub airspeed_mps: f64,
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub qbar_pa: f64,
}

impl AirData {
    /// From the velocity of the aircraft relative to the air mass, body axes.
    pub fn from_air_velocity(v_air: &Vector3<f64>, density: f64) -> Self {
        let vt = v_air.norm();
        if vt < 1e-6 {
            return Self::default();
        }
        Self {
            airspeed_mps: vt,
            alpha_rad: v_air.z.atan2(v_air.x),
            beta_rad: (v_air.y / vt).clamp(-1.0, 1.0).asin(),
            qbar_pa: 0.5 * density * vt * vt,
        }
    }
}

/// Loads at the centre of gravity for air data `ad`, body rates `omega`, the rate of
/// change of the angle of attack `alpha_dot` (rad/s) and controls `c`.
pub fn aero_loads(ac: &Aircraft, ad: &AirData, omega: &Vector3<f64>, alpha_dot: f64, c: &Controls) -> Loads {
    if ad.airspeed_mps < 1.0 {
        return Loads::default();
    }
    let a = &ac.aero;
    let (alpha, beta) = (ad.alpha_rad, ad.beta_rad);
    let (p, q, r) = (omega.x, omega.y, omega.z);
    let b2v = ac.wingspan_m / (2.0 * ad.airspeed_mps);
    let c2v = ac.chord_m / (2.0 * ad.airspeed_mps);

    let cd = a.cd0 + ac.windmill_cd + a.cd_alpha.eval(alpha) + a.cd_elevator * c.elevator.abs() + a.cd_beta * beta.abs();
    let cy = a.cy_beta.eval(beta) + a.cy_rudder * c.rudder + b2v * (a.cy_p.eval(alpha) * p + a.cy_r.eval(alpha) * r);
    let cl = a.cl_alpha.eval(alpha) + a.cl_elevator * c.elevator + c2v * (a.cl_q * q + a.cl_alpha_dot * alpha_dot);
    let croll = a.croll_beta.eval(beta)
        + b2v * (a.croll_p * p + a.croll_r.eval(alpha) * r)
        + a.croll_aileron * c.aileron
        + a.croll_rudder * c.rudder;
    let cm = a.cm0 + a.cm_alpha * alpha + c2v * (a.cm_q * q + a.cm_alpha_dot * alpha_dot) + a.cm_elevator * c.elevator;
    let cn = a.cn_beta.eval(beta) + b2v * (a.cn_p * p + a.cn_r * r) + a.cn_aileron * c.aileron + a.cn_rudder * c.rudder;

    let qs = ad.qbar_pa * ac.wing_area_m2;
    let (drag, side, lift) = (qs * cd, qs * cy, qs * cl);
    // Wind axes → body axes.
    let (ca, sa, cb, sb) = (alpha.cos(), alpha.sin(), beta.cos(), beta.sin());
    let force = Vector3::new(
        -drag * ca * cb - side * ca * sb + lift * sa,
        -drag * sb + side * cb,
        -drag * sa * cb - side * sa * sb - lift * ca,
    );
    let moment_arp = Vector3::new(qs * ac.wingspan_m * croll, qs * ac.chord_m * cm, qs * ac.wingspan_m * cn);
    // Coefficients are about the aerodynamic reference point; move the moment to the CG.
    Loads { force, moment: moment_arp + ac.arp_from_cg_m.cross(&force) }
}
