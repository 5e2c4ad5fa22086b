//! Aircraft as data: mass, geometry, control limits and aerodynamic coefficients loaded
//! from a TOML file (see `actor/data/c172p.toml`), validated, and converted to SI.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

use super::units::{FT_TO_M, IN_TO_M, LBF_TO_N, G0, SLUG_FT2_TO_KG_M2};

/// The Cessna 172P data file shipped with Glidepath.
pub const C172P_TOML: &str = include_str!("../../data/c172p.toml");

#[derive(Debug, thiserror::Error)]
pub enum AircraftError {
    #[error("cannot read aircraft file {path}")]
    Io { path: String, source: std::io::Error },
    #[error("aircraft file is not valid TOML for an aircraft: {0}")]
    Parse(#[from] toml::de::Error),
    #[error("aircraft field `{field}` is invalid: {reason}")]
    Invalid { field: String, reason: String },
}

fn invalid(field: &str, reason: impl Into<String>) -> AircraftError {
    AircraftError::Invalid { field: field.to_string(), reason: reason.into() }
}

/// A 1-D lookup table, linearly interpolated and held constant past its ends.
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct Table1 {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

impl Table1 {
    pub(crate) fn validate(&self, field: &str) -> Result<(), AircraftError> {
        if self.x.len() < 2 || self.x.len() != self.y.len() {
            return Err(invalid(field, format!("needs x and y of equal length ≥ 2, got {} and {}", self.x.len(), self.y.len())));
        }
        if self.x.iter().chain(&self.y).any(|v| !v.is_finite()) {
            return Err(invalid(field, "contains a non-finite number"));
        }
        if self.x.windows(2).any(|w| w[1] <= w[0]) {
            return Err(invalid(field, "x must be strictly increasing"));
        }
        Ok(())
    }

    pub fn eval(&self, x: f64) -> f64 {
        let xs = &self.x;
        let n = xs.len();
        if x <= xs[0] {
            return self.y[0];
        }
        if x >= xs[n - 1] {
            return self.y[n - 1];
        }
        // Tables have a few dozen rows at most: a binary search beats anything cleverer.
        let i = xs.partition_point(|&v| v <= x) - 1;
        let t = (x - xs[i]) / (xs[i + 1] - xs[i]);
        self.y[i] + t * (self.y[i + 1] - self.y[i])
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MassFile {
    weight_lbf: f64,
    ixx_slug_ft2: f64,
    iyy_slug_ft2: f64,
    izz_slug_ft2: f64,
    ixz_slug_ft2: f64,
    cg_in: [f64; 3],
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GeometryFile {
    wing_area_ft2: f64,
    wingspan_ft: f64,
    chord_ft: f64,
    aero_reference_point_in: [f64; 3],
}

/// An aircraft file's text, or an error naming the file.
pub(crate) fn read_aircraft_file(path: &Path) -> Result<String, AircraftError> {
    std::fs::read_to_string(path).map_err(|source| AircraftError::Io { path: path.display().to_string(), source })
}

/// Mass properties in SI: mass, body-axis inertia tensor and its inverse.
pub(crate) struct SiMass {
    pub mass_kg: f64,
    pub inertia: Matrix3<f64>,
    pub inertia_inv: Matrix3<f64>,
}

pub(crate) fn positive(field: &str, v: f64) -> Result<f64, AircraftError> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(invalid(field, format!("must be a positive number, got {v}"))) }
}

pub(crate) fn finite(field: &str, v: f64) -> Result<f64, AircraftError> {
    if v.is_finite() { Ok(v) } else { Err(invalid(field, format!("must be finite, got {v}"))) }
}

impl MassFile {
    pub(crate) fn si(&self) -> Result<SiMass, AircraftError> {
        let weight = positive("mass.weight_lbf", self.weight_lbf)?;
        let ixx = positive("mass.ixx_slug_ft2", self.ixx_slug_ft2)? * SLUG_FT2_TO_KG_M2;
        let iyy = positive("mass.iyy_slug_ft2", self.iyy_slug_ft2)? * SLUG_FT2_TO_KG_M2;
        let izz = positive("mass.izz_slug_ft2", self.izz_slug_ft2)? * SLUG_FT2_TO_KG_M2;
        let ixz = finite("mass.ixz_slug_ft2", self.ixz_slug_ft2)? * SLUG_FT2_TO_KG_M2;
        // Body axes: x forward, y right, z down. Products of inertia enter with a minus sign.
        let inertia = Matrix3::new(ixx, 0.0, -ixz, 0.0, iyy, 0.0, -ixz, 0.0, izz);
        let inertia_inv = inertia
            .try_inverse()
            .filter(|_| ixx * izz > ixz * ixz)
            .ok_or_else(|| invalid("mass.ixz_slug_ft2", "inertia tensor is not positive definite"))?;
        for v in self.cg_in {
            finite("mass.cg_in", v)?;
        }
        Ok(SiMass { mass_kg: weight * LBF_TO_N / G0, inertia, inertia_inv })
    }

    /// A point given in the structural frame (x aft, y right, z up; inches) relative to the
    /// centre of gravity, in body axes (x forward, y right, z down; metres).
    pub(crate) fn from_cg_m(&self, field: &str, point_in: [f64; 3]) -> Result<Vector3<f64>, AircraftError> {
        for v in point_in {
            finite(field, v)?;
        }
        let d = Vector3::from(point_in) - Vector3::from(self.cg_in);
        Ok(Vector3::new(-d.x, d.y, -d.z) * IN_TO_M)
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlsFile {
    elevator_deg: [f64; 2],
    aileron_deg: [f64; 2],
    rudder_deg: [f64; 2],
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PropellerFile {
    windmill_cd: f64,
}

/// Aerodynamic coefficients (dimensionless; angles and rates in radians).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroCoefficients {
    pub cd0: f64,
    pub cd_elevator: f64,
    pub cd_beta: f64,
    pub cy_rudder: f64,
    pub cl_elevator: f64,
    pub cl_q: f64,
    /// Lift per rad/s of α̇ (times c/2V).
    pub cl_alpha_dot: f64,
    pub croll_p: f64,
    pub croll_aileron: f64,
    pub croll_rudder: f64,
    pub cm0: f64,
    pub cm_alpha: f64,
    pub cm_q: f64,
    /// Pitching moment per rad/s of α̇ (times c/2V).
    pub cm_alpha_dot: f64,
    pub cm_elevator: f64,
    pub cn_p: f64,
    pub cn_r: f64,
    pub cn_aileron: f64,
    pub cn_rudder: f64,
    pub cl_alpha: Table1,
    pub cd_alpha: Table1,
    pub cy_beta: Table1,
    pub cy_p: Table1,
    pub cy_r: Table1,
    pub croll_beta: Table1,
    pub croll_r: Table1,
    pub cn_beta: Table1,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AircraftFile {
    name: String,
    mass: MassFile,
    geometry: GeometryFile,
    controls: ControlsFile,
    propeller: PropellerFile,
    aero: AeroCoefficients,
}

/// Control-surface deflection limits, radians: (min, max).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlLimits {
    pub elevator: (f64, f64),
    pub aileron: (f64, f64),
    pub rudder: (f64, f64),
}

/// An aircraft in SI units, ready for the equations of motion.
#[derive(Clone, Debug)]
pub struct Aircraft {
    pub name: String,
    pub mass_kg: f64,
    pub inertia: Matrix3<f64>,
    pub inertia_inv: Matrix3<f64>,
    pub wing_area_m2: f64,
    pub wingspan_m: f64,
    pub chord_m: f64,
    /// Aerodynamic reference point relative to the centre of gravity, body axes, m.
    pub arp_from_cg_m: Vector3<f64>,
    pub limits: ControlLimits,
    pub windmill_cd: f64,
    pub aero: AeroCoefficients,
}

impl Aircraft {
    /// The shipped Cessna 172P.
    pub fn c172p() -> Self {
        // The shipped file is part of the binary and covered by tests; failing here is a
        // build defect, not bad user input.
        Self::from_toml_str(C172P_TOML).expect("shipped c172p.toml is valid")
    }

    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, AircraftError> {
        Self::from_toml_str(&read_aircraft_file(path.as_ref())?)
    }

    pub fn from_toml_str(text: &str) -> Result<Self, AircraftError> {
        let f: AircraftFile = toml::from_str(text)?;
        let range = |field: &str, r: [f64; 2]| {
            if r.iter().all(|v| v.is_finite()) && r[0] < 0.0 && r[1] > 0.0 {
                Ok((r[0].to_radians(), r[1].to_radians()))
            } else {
                Err(invalid(field, format!("must be [negative, positive] degrees, got {r:?}")))
            }
        };
        let SiMass { mass_kg, inertia, inertia_inv } = f.mass.si()?;
        let arp_from_cg_m = f.mass.from_cg_m("geometry.aero_reference_point_in", f.geometry.aero_reference_point_in)?;
        let a = &f.aero;
        let scalars = [
            ("cd0", a.cd0), ("cd_elevator", a.cd_elevator), ("cd_beta", a.cd_beta), ("cy_rudder", a.cy_rudder),
            ("cl_elevator", a.cl_elevator), ("cl_q", a.cl_q), ("cl_alpha_dot", a.cl_alpha_dot), ("croll_p", a.croll_p), ("croll_aileron", a.croll_aileron),
            ("croll_rudder", a.croll_rudder), ("cm0", a.cm0), ("cm_alpha", a.cm_alpha), ("cm_q", a.cm_q), ("cm_alpha_dot", a.cm_alpha_dot),
            ("cm_elevator", a.cm_elevator), ("cn_p", a.cn_p), ("cn_r", a.cn_r), ("cn_aileron", a.cn_aileron),
            ("cn_rudder", a.cn_rudder),
        ];
        for (name, v) in scalars {
            finite(&format!("aero.{name}"), v)?;
        }
        if a.cd0 < 0.0 {
            return Err(invalid("aero.cd0", "drag at zero lift cannot be negative"));
        }
        let tables = [
            ("cl_alpha", &a.cl_alpha), ("cd_alpha", &a.cd_alpha), ("cy_beta", &a.cy_beta), ("cy_p", &a.cy_p),
            ("cy_r", &a.cy_r), ("croll_beta", &a.croll_beta), ("croll_r", &a.croll_r), ("cn_beta", &a.cn_beta),
        ];
        for (name, t) in tables {
            t.validate(&format!("aero.{name}"))?;
        }
        let windmill_cd = finite("propeller.windmill_cd", f.propeller.windmill_cd)?;
        if windmill_cd < 0.0 {
            return Err(invalid("propeller.windmill_cd", "a propeller that is off cannot push"));
        }
        if f.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty"));
        }
        Ok(Self {
            name: f.name,
            mass_kg,
            inertia,
            inertia_inv,
            wing_area_m2: positive("geometry.wing_area_ft2", f.geometry.wing_area_ft2)? * FT_TO_M * FT_TO_M,
            wingspan_m: positive("geometry.wingspan_ft", f.geometry.wingspan_ft)? * FT_TO_M,
            chord_m: positive("geometry.chord_ft", f.geometry.chord_ft)? * FT_TO_M,
            arp_from_cg_m,
            limits: ControlLimits {
                elevator: range("controls.elevator_deg", f.controls.elevator_deg)?,
                aileron: range("controls.aileron_deg", f.controls.aileron_deg)?,
                rudder: range("controls.rudder_deg", f.controls.rudder_deg)?,
            },
            windmill_cd,
            aero: f.aero,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_c172p_loads_in_si() {
        let ac = Aircraft::c172p();
        assert!((ac.mass_kg - 1880.0 * 0.453_592_37).abs() < 0.01);
        assert!((ac.wing_area_m2 - 16.165).abs() < 0.01);
        // Loaded with the pilot and full tanks, as JSBSim's c172p flies.
        assert!((ac.inertia[(0, 0)] - 1524.5 * 1.355_817_96).abs() < 0.01);
        assert!((ac.inertia[(0, 2)] + 16.7 * 1.355_817_96).abs() < 0.01);
        // ARP (43.2, 0, 59.4) is 1.083 in aft of, 1.34 in right of and 21.661 in above the CG.
        assert!((ac.arp_from_cg_m.x + 1.083 * 0.0254).abs() < 1e-9);
        assert!((ac.arp_from_cg_m.y - 1.340 * 0.0254).abs() < 1e-9);
        assert!((ac.arp_from_cg_m.z + 21.661 * 0.0254).abs() < 1e-9);
        assert!((ac.aero.cl_alpha.eval(0.0) - 0.25).abs() < 1e-12);
        assert!((ac.aero.cl_alpha.eval(0.095) - 0.78).abs() < 1e-9);
        assert_eq!(ac.aero.cl_alpha.eval(10.0), 1.15, "held past the table end");
    }

    #[test]
    fn malformed_files_name_the_bad_field() {
        let bad_weight = C172P_TOML.replace("weight_lbf = 1880.0", "weight_lbf = -5.0");
        let e = Aircraft::from_toml_str(&bad_weight).unwrap_err().to_string();
        assert!(e.contains("mass.weight_lbf") && e.contains("positive"), "{e}");

        let bad_table = C172P_TOML.replace("x = [0.0, 0.094]\ny = [-0.075, -0.145]", "x = [0.094, 0.0]\ny = [-0.075, -0.145]");
        let e = Aircraft::from_toml_str(&bad_table).unwrap_err().to_string();
        assert!(e.contains("aero.cy_p") && e.contains("increasing"), "{e}");

        let short = C172P_TOML.replace("x = [-0.349, 0.0, 0.349]\ny = [0.137, 0.0, -0.137]", "x = [-0.349, 0.0, 0.349]\ny = [0.137]");
        let e = Aircraft::from_toml_str(&short).unwrap_err().to_string();
        assert!(e.contains("aero.cy_beta"), "{e}");

        let missing = C172P_TOML.replace("cm_q = -12.4", "");
        let e = Aircraft::from_toml_str(&missing).unwrap_err().to_string();
        assert!(e.contains("cm_q"), "{e}");

        let e = Aircraft::from_toml_str("name = [").unwrap_err();
        assert!(matches!(e, AircraftError::Parse(_)));

        let limits = C172P_TOML.replace("rudder_deg = [-16.0, 16.0]", "rudder_deg = [5.0, 16.0]");
        let e = Aircraft::from_toml_str(&limits).unwrap_err().to_string();
        assert!(e.contains("controls.rudder_deg"), "{e}");

        let e = Aircraft::from_file("/nonexistent/ac.toml").unwrap_err().to_string();
        assert!(e.contains("/nonexistent/ac.toml"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 512, ..Default::default() })]

        /// Any corruption of the shipped file is either refused with an error or loads
        /// into a physically valid aircraft; it never panics.
        #[test]
        fn corrupted_files_never_panic(pos in 0usize..C172P_TOML.len(), len in 0usize..40, junk in "[ -~\\n]{0,12}") {
            let mut text = C172P_TOML.as_bytes().to_vec();
            let end = (pos + len).min(text.len());
            text.splice(pos..end, junk.bytes());
            if let Ok(s) = String::from_utf8(text) {
                if let Ok(ac) = Aircraft::from_toml_str(&s) {
                    proptest::prop_assert!(ac.mass_kg > 0.0 && ac.wing_area_m2 > 0.0);
                    proptest::prop_assert!(ac.inertia_inv.iter().all(|v| v.is_finite()));
                }
            }
        }

        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
            let _ = Aircraft::from_toml_str(&text);
        }
    }
}
