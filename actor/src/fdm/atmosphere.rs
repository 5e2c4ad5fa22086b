//! ISA 1976 (U.S. Standard Atmosphere 1976, NOAA-S/T 76-1562) up to 20 km geopotential
//! altitude, and airspeed conversions.

use super::units::G0;

/// Sea-level temperature, K (US Std Atm 1976, Table 1).
pub const T0: f64 = 288.15;
/// Sea-level pressure, Pa.
pub const P0: f64 = 101_325.0;
/// Sea-level density, kg/m³.
pub const RHO0: f64 = 1.225;
/// Specific gas constant of dry air, J/(kg·K) (R* / M0 = 8314.32 / 28.9644).
pub const R_AIR: f64 = 287.052_87;
/// Ratio of specific heats of air.
pub const GAMMA: f64 = 1.4;
/// Troposphere lapse rate, K/m.
const LAPSE: f64 = -0.0065;
/// Tropopause geopotential altitude, m.
const H_TROPOPAUSE: f64 = 11_000.0;
/// Upper end of the model, m (top of the isothermal layer).
pub const H_MAX: f64 = 20_000.0;
/// Earth radius used for geometric → geopotential altitude (US Std Atm 1976), m.
const R_EARTH: f64 = 6_356_766.0;

/// Air properties at one altitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AirState {
    pub temperature_k: f64,
    pub pressure_pa: f64,
    pub density_kg_m3: f64,
    pub speed_of_sound_mps: f64,
}

/// ISA atmosphere, optionally offset in temperature (ISA+ΔT days keep the pressure profile).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Atmosphere {
    pub delta_t_k: f64,
}

impl Atmosphere {
    /// Properties at a geometric altitude above mean sea level, clamped to [-1 km, 20 km].
    pub fn at(&self, altitude_m: f64) -> AirState {
        let z = altitude_m.clamp(-1000.0, H_MAX);
        let h = R_EARTH * z / (R_EARTH + z);
        let (t_std, p) = if h <= H_TROPOPAUSE {
            let t = T0 + LAPSE * h;
            (t, P0 * (t / T0).powf(-G0 / (LAPSE * R_AIR)))
        } else {
            let t11 = T0 + LAPSE * H_TROPOPAUSE;
            let p11 = P0 * (t11 / T0).powf(-G0 / (LAPSE * R_AIR));
            (t11, p11 * (-G0 * (h - H_TROPOPAUSE) / (R_AIR * t11)).exp())
        };
        let t = t_std + self.delta_t_k;
        AirState {
            temperature_k: t,
            pressure_pa: p,
            density_kg_m3: p / (R_AIR * t),
            speed_of_sound_mps: (GAMMA * R_AIR * t).sqrt(),
        }
    }
}

impl Atmosphere {
    /// The altitude at which the standard (ΔT = 0) atmosphere has the density this one has at
    /// `altitude_m`, m:
    /// what engine thrust tables are read by. On a standard day it is the altitude itself.
    pub fn density_altitude_m(&self, altitude_m: f64) -> f64 {
        if self.delta_t_k == 0.0 {
            return altitude_m.clamp(-1000.0, H_MAX);
        }
        let density = self.at(altitude_m).density_kg_m3;
        let standard = Atmosphere::default();
        // Density falls monotonically with altitude: bisect to well under a metre.
        let (mut lo, mut hi) = (-1000.0, H_MAX);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if standard.at(mid).density_kg_m3 > density { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    }
}

/// Sea-level speed of sound, m/s.
pub fn a0() -> f64 {
    (GAMMA * R_AIR * T0).sqrt()
}

/// Calibrated airspeed from true airspeed (subsonic compressible flow, St Venant).
pub fn tas_to_cas(tas_mps: f64, air: &AirState) -> f64 {
    let mach = tas_mps / air.speed_of_sound_mps;
    let qc = air.pressure_pa * ((1.0 + 0.2 * mach * mach).powf(3.5) - 1.0);
    a0() * (5.0 * ((qc / P0 + 1.0).powf(2.0 / 7.0) - 1.0)).sqrt()
}

/// True airspeed from calibrated airspeed (inverse of [`tas_to_cas`]).
pub fn cas_to_tas(cas_mps: f64, air: &AirState) -> f64 {
    let a0 = a0();
    let qc = P0 * ((1.0 + 0.2 * (cas_mps / a0).powi(2)).powf(3.5) - 1.0);
    let mach = (5.0 * ((qc / air.pressure_pa + 1.0).powf(2.0 / 7.0) - 1.0)).sqrt();
    mach * air.speed_of_sound_mps
}

/// Equivalent airspeed from true airspeed.
pub fn tas_to_eas(tas_mps: f64, air: &AirState) -> f64 {
    tas_mps * (air.density_kg_m3 / RHO0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference values: U.S. Standard Atmosphere 1976, Table I (geometric altitude).
    #[test]
    fn matches_standard_atmosphere_table() {
        let atm = Atmosphere::default();
        let cases = [
            (0.0, 288.150, 101_325.0, 1.2250),
            (1000.0, 281.651, 89_876.0, 1.1117),
            (5000.0, 255.676, 54_048.0, 0.73643),
            (11_000.0, 216.774, 22_700.0, 0.36480),
            (15_000.0, 216.650, 12_111.0, 0.19476),
        ];
        for (z, t, p, rho) in cases {
            let s = atm.at(z);
            assert!((s.temperature_k - t).abs() < 0.01, "T at {z}: {}", s.temperature_k);
            assert!((s.pressure_pa - p).abs() / p < 2e-4, "p at {z}: {}", s.pressure_pa);
            assert!((s.density_kg_m3 - rho).abs() / rho < 2e-4, "rho at {z}: {}", s.density_kg_m3);
        }
        assert!((atm.at(0.0).speed_of_sound_mps - 340.294).abs() < 0.01);
    }

    #[test]
    fn density_altitude_is_the_altitude_on_a_standard_day_and_higher_on_a_hot_one() {
        assert_eq!(Atmosphere::default().density_altitude_m(9144.0), 9144.0);
        let hot = Atmosphere { delta_t_k: 15.0 };
        let da = hot.density_altitude_m(3000.0);
        assert!((Atmosphere::default().at(da).density_kg_m3 - hot.at(3000.0).density_kg_m3).abs() < 1e-6);
        assert!(da > 3400.0 && da < 3700.0, "ISA+15 at 3 km flies like about 3.5 km: {da}");
    }

    #[test]
    fn cas_equals_tas_at_sea_level_and_round_trips() {
        let atm = Atmosphere::default();
        let sl = atm.at(0.0);
        assert!((tas_to_cas(33.44, &sl) - 33.44).abs() < 1e-9);
        let air = atm.at(3000.0);
        for tas in [20.0, 60.0, 150.0, 250.0] {
            let cas = tas_to_cas(tas, &air);
            assert!(cas < tas, "CAS below TAS at altitude");
            assert!((cas_to_tas(cas, &air) - tas).abs() < 1e-9);
        }
        // Low speed: CAS ≈ EAS; the compressibility correction at M 0.18, 3 km is about 0.13 %.
        let eas = tas_to_eas(60.0, &air);
        assert!(((tas_to_cas(60.0, &air) - eas) / eas - 0.0013).abs() < 3e-4);
    }
}
