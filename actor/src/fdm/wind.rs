//! Wind: a steady wind vector plus optional Dryden turbulence (MIL-F-8785C, §3.7.2).
//!
//! The steady part is given in the meteorological convention (the direction the wind blows
//! FROM, clockwise from true north). Turbulence has its own seeded random stream, so a run
//! with turbulence is reproducible and independent of every other random draw.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::units::{FT_TO_M, M_TO_FT};

/// Wind as an input to a simulation.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WindConfig {
    /// Steady wind speed, m/s.
    pub speed_mps: f64,
    /// Direction the steady wind blows from, degrees clockwise from north.
    pub from_deg: f64,
    /// Optional Dryden turbulence.
    pub turbulence: Option<TurbulenceConfig>,
}

impl WindConfig {
    pub fn calm() -> Self {
        Self::default()
    }

    pub fn steady(speed_mps: f64, from_deg: f64) -> Self {
        Self { speed_mps, from_deg, turbulence: None }
    }

    /// The steady wind as a velocity in NED, m/s (the air mass moves this way).
    pub fn steady_ned(&self) -> Vector3<f64> {
        let to = self.from_deg.to_radians() + std::f64::consts::PI;
        Vector3::new(self.speed_mps * to.cos(), self.speed_mps * to.sin(), 0.0)
    }
}

/// Dryden turbulence intensity, by the wind speed at 20 ft (MIL-F-8785C Fig. 10 / §3.7.2.3:
/// light 15 kt, moderate 30 kt, severe 45 kt).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TurbulenceConfig {
    pub w20_mps: f64,
    pub seed: u64,
}

/// Scale lengths (m) and intensities (m/s) of the three linear gust components.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrydenScales {
    pub length_m: [f64; 3],
    pub sigma_mps: [f64; 3],
}

/// MIL-F-8785C scales at a height above ground. Low altitude (< 1000 ft) uses the spec's
/// formulas; from 2000 ft up, L = 1750 ft and σ equal on all axes (taken here as the
/// low-altitude value at 1000 ft, σ = 0.1·W20); between 1000 and 2000 ft the spec
/// interpolates linearly, as done here.
pub fn dryden_scales(height_m: f64, w20_mps: f64) -> DrydenScales {
    let low = |h_ft: f64| {
        let h = h_ft.max(10.0);
        let lu = h / (0.177 + 0.000_823 * h).powf(1.2);
        let sw = 0.1 * w20_mps;
        let su = sw / (0.177 + 0.000_823 * h).powf(0.4);
        DrydenScales { length_m: [lu * FT_TO_M, lu * FT_TO_M, h * FT_TO_M], sigma_mps: [su, su, sw] }
    };
    let high = DrydenScales { length_m: [1750.0 * FT_TO_M; 3], sigma_mps: [0.1 * w20_mps; 3] };
    let h_ft = height_m * M_TO_FT;
    if h_ft <= 1000.0 {
        low(h_ft)
    } else if h_ft >= 2000.0 {
        high
    } else {
        let a = low(1000.0);
        let f = (h_ft - 1000.0) / 1000.0;
        let mix = |x: [f64; 3], y: [f64; 3]| std::array::from_fn(|i| x[i] + f * (y[i] - x[i]));
        DrydenScales { length_m: mix(a.length_m, high.length_m), sigma_mps: mix(a.sigma_mps, high.sigma_mps) }
    }
}

/// Dryden gust generator: shaping filters driven by white noise, stepped at the
/// simulation rate. u has the first-order form-filter σ·√(2L/πV)/(1+(L/V)s); v and w the
/// second-order σ·√(L/πV)(1+√3(L/V)s)/(1+(L/V)s)², realised as two first-order stages.
#[derive(Clone, Debug)]
pub struct DrydenTurbulence {
    w20_mps: f64,
    rng: ChaCha8Rng,
    u: f64,
    v: [f64; 2],
    w: [f64; 2],
}

impl DrydenTurbulence {
    pub fn new(cfg: &TurbulenceConfig) -> Self {
        Self { w20_mps: cfg.w20_mps, rng: ChaCha8Rng::seed_from_u64(cfg.seed), u: 0.0, v: [0.0; 2], w: [0.0; 2] }
    }

    /// Advance by `dt` at airspeed `airspeed_mps` and height above ground `height_m`;
    /// returns the gust velocity in body axes (m/s).
    pub fn step(&mut self, dt: f64, airspeed_mps: f64, height_m: f64) -> Vector3<f64> {
        let s = dryden_scales(height_m, self.w20_mps);
        let v_air = airspeed_mps.max(1.0);
        let mut noise = || -> f64 { StandardNormal.sample(&mut self.rng) };
        // u: exact discretisation of the first-order Gauss–Markov process with variance σ².
        let a = (-v_air * dt / s.length_m[0]).exp();
        self.u = a * self.u + s.sigma_mps[0] * (1.0 - a * a).sqrt() * noise();
        let (n1, n2) = (noise(), noise());
        let v = Self::second_order(&mut self.v, dt, v_air, s.length_m[1], s.sigma_mps[1], n1);
        let w = Self::second_order(&mut self.w, dt, v_air, s.length_m[2], s.sigma_mps[2], n2);
        Vector3::new(self.u, v, w)
    }

    /// One step of the second-order Dryden filter, realised as two first-order lags:
    /// x1' = (−x1 + η)/τ, x2' = (−x2 + x1)/τ, y = x2 + √3·τ·x2', τ = L/V. For white noise
    /// η of two-sided PSD S0, Var(y) = S0/(2π)·∫|H(jω)|²dω = S0/τ, so S0 = σ²τ gives
    /// Var(y) = σ²; sampled at dt, η then has variance S0/dt.
    fn second_order(x: &mut [f64; 2], dt: f64, v: f64, l: f64, sigma: f64, noise: f64) -> f64 {
        let tau = l / v;
        let eta = noise * (sigma * sigma * tau / dt).sqrt();
        let x1_dot = (-x[0] + eta) / tau;
        x[0] += x1_dot * dt;
        let x2_dot = (-x[1] + x[0]) / tau;
        x[1] += x2_dot * dt;
        x[1] + 3f64.sqrt() * tau * x2_dot
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_wind_blows_away_from_its_origin() {
        let w = WindConfig::steady(10.0, 270.0).steady_ned(); // from the west → towards east
        assert!(w.x.abs() < 1e-9 && (w.y - 10.0).abs() < 1e-9 && w.z == 0.0);
        let w = WindConfig::steady(5.0, 0.0).steady_ned(); // from the north → towards south
        assert!((w.x + 5.0).abs() < 1e-9 && w.y.abs() < 1e-9);
    }

    #[test]
    fn low_altitude_scales_follow_the_spec() {
        // MIL-F-8785C: at h = 1000 ft, L_u = L_v = 1000/(0.177+0.823)^1.2 = 1000 ft = L_w,
        // and σ_u = σ_v = σ_w = 0.1·W20.
        let s = dryden_scales(1000.0 * FT_TO_M, 15.0);
        for i in 0..3 {
            assert!((s.length_m[i] - 1000.0 * FT_TO_M).abs() < 1e-6);
            assert!((s.sigma_mps[i] - 1.5).abs() < 1e-9);
        }
        let s = dryden_scales(100.0 * FT_TO_M, 15.0);
        assert!((s.length_m[2] - 100.0 * FT_TO_M).abs() < 1e-9);
        assert!(s.sigma_mps[0] > s.sigma_mps[2], "horizontal gusts stronger near the ground");
    }

    #[test]
    fn gust_variance_matches_the_intensity_and_stream_is_seeded() {
        let cfg = TurbulenceConfig { w20_mps: 20.0, seed: 7 };
        let height = 3000.0 * FT_TO_M; // σ = 2 m/s on every axis, L = 1750 ft
        let (n, dt, v) = (1_000_000, 0.01, 200.0);
        let mut turb = DrydenTurbulence::new(&cfg);
        let mut sum2 = [0.0; 3];
        for _ in 0..n {
            let g = turb.step(dt, v, height);
            for i in 0..3 {
                sum2[i] += g[i] * g[i];
            }
        }
        for (i, s) in sum2.iter().enumerate() {
            let var = s / n as f64;
            assert!((var - 4.0).abs() / 4.0 < 0.12, "axis {i}: variance {var}, want 4");
        }
        let mut a = DrydenTurbulence::new(&cfg);
        let mut b = DrydenTurbulence::new(&cfg);
        for _ in 0..100 {
            assert_eq!(a.step(dt, 50.0, height), b.step(dt, 50.0, height));
        }
    }
}
