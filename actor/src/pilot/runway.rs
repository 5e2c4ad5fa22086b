//! Runway definitions and the runway frame approaches are measured in.
//!
//! A runway is its touchdown reference point, elevation, true course and glide-path
//! angle. It is given in a TOML runway file, on the command line, or derived from an ILS
//! localizer / glide-slope pair in the X-Plane nav.dat CSV layout (`kind,lat,lon,elev_ft,
//! freq,range_nm,bearing_field,ident,airport,runway`): the localizer antenna lies on the
//! extended centreline beyond the far end, and the glide-slope antenna, which stands
//! beside the runway, marks the touchdown zone — so the reference point is the
//! glide-slope antenna projected onto the localizer's centreline.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::fdm::geo::NedOrigin;
use crate::fdm::units::FT_TO_M;
use crate::fdm::Geodetic;

pub const NM_TO_M: f64 = 1852.0;

#[derive(Debug, Error)]
pub enum RunwayError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {reason}")]
    Parse { path: String, reason: String },
    #[error("runway `{name}`: {field} {reason}")]
    Invalid { name: String, field: &'static str, reason: String },
    #[error("unknown runway `{name}`; known: {known}")]
    Unknown { name: String, known: String },
}

/// A runway end to approach.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Runway {
    /// E.g. `LFPG 26L`.
    pub name: String,
    /// Touchdown reference point on the centreline, deg.
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Elevation of the reference point, ft above mean sea level.
    pub elevation_ft: f64,
    /// Landing direction, deg true.
    pub course_deg: f64,
    /// Glide-path angle, deg.
    pub glide_path_deg: f64,
}

impl Runway {
    pub fn validate(&self) -> Result<(), RunwayError> {
        let bad = |field, reason: String| Err(RunwayError::Invalid { name: self.name.clone(), field, reason });
        if self.name.trim().is_empty() {
            return bad("name", "is empty".into());
        }
        if !(self.lat_deg.is_finite() && self.lat_deg.abs() <= 90.0) {
            return bad("lat_deg", format!("must be in [-90, 90], got {}", self.lat_deg));
        }
        if !(self.lon_deg.is_finite() && self.lon_deg.abs() <= 180.0) {
            return bad("lon_deg", format!("must be in [-180, 180], got {}", self.lon_deg));
        }
        if !(self.elevation_ft.is_finite() && self.elevation_ft > -1500.0 && self.elevation_ft < 15_000.0) {
            return bad("elevation_ft", format!("must be an airport elevation (-1500 to 15000 ft), got {}", self.elevation_ft));
        }
        if !(self.course_deg.is_finite() && (0.0..=360.0).contains(&self.course_deg)) {
            return bad("course_deg", format!("must be in [0, 360], got {}", self.course_deg));
        }
        if !(self.glide_path_deg > 1.0 && self.glide_path_deg < 10.0) {
            return bad("glide_path_deg", format!("must be in (1, 10), got {}", self.glide_path_deg));
        }
        Ok(())
    }

    /// The runway frame around this runway's reference point.
    pub fn frame(&self) -> RunwayFrame {
        RunwayFrame {
            origin: NedOrigin::new(Geodetic { lat_deg: self.lat_deg, lon_deg: self.lon_deg, alt_m: self.elevation_ft * FT_TO_M }),
            course_rad: self.course_deg.to_radians(),
        }
    }
}

/// Horizontal position relative to a runway's reference point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunwayPosition {
    /// Distance still to fly along the landing direction, NM: positive on the approach
    /// side, negative past the reference point.
    pub along_nm: f64,
    /// Right of the extended centreline (looking along the landing direction), NM.
    pub cross_nm: f64,
}

impl RunwayPosition {
    /// Straight-line horizontal distance to the reference point, NM.
    pub fn distance_nm(&self) -> f64 {
        self.along_nm.hypot(self.cross_nm)
    }
}

#[derive(Clone, Copy, Debug)]
pub struct RunwayFrame {
    origin: NedOrigin,
    course_rad: f64,
}

impl RunwayFrame {
    pub fn position(&self, lat_deg: f64, lon_deg: f64) -> RunwayPosition {
        let [n, e, _] = self.origin.to_ned(Geodetic { lat_deg, lon_deg, alt_m: 0.0 });
        let (s, c) = self.course_rad.sin_cos();
        // Along the landing direction, then to its right; "still to fly" is the negative.
        let along = n * c + e * s;
        let cross = -n * s + e * c;
        RunwayPosition { along_nm: -along / NM_TO_M, cross_nm: cross / NM_TO_M }
    }

    /// The geodetic point at a runway-frame position (for plots and replays).
    pub fn geodetic(&self, p: RunwayPosition) -> (f64, f64) {
        let (s, c) = self.course_rad.sin_cos();
        let (along, cross) = (-p.along_nm * NM_TO_M, p.cross_nm * NM_TO_M);
        let g = self.origin.to_geodetic(along * c - cross * s, along * s + cross * c, 0.0);
        (g.lat_deg, g.lon_deg)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RunwayFile {
    runway: Vec<Runway>,
}

/// Runways from a TOML file of `[[runway]]` tables, or from an ILS CSV in the nav.dat
/// layout (by extension `.csv`).
pub fn load_runways(path: &Path) -> Result<Vec<Runway>, RunwayError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RunwayError::Io { path: p.clone(), source })?;
    let runways = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
        runways_from_ils_csv(&text).map_err(|reason| RunwayError::Parse { path: p.clone(), reason })?
    } else {
        toml::from_str::<RunwayFile>(&text).map_err(|e| RunwayError::Parse { path: p.clone(), reason: e.to_string() })?.runway
    };
    if runways.is_empty() {
        return Err(RunwayError::Parse { path: p, reason: "defines no runway".into() });
    }
    for r in &runways {
        r.validate()?;
    }
    Ok(runways)
}

/// Pick a runway by name: exact (`LFPG 26L`) or by its runway designator alone (`26L`)
/// when that is unambiguous.
pub fn find_runway<'a>(runways: &'a [Runway], name: &str) -> Result<&'a Runway, RunwayError> {
    let wanted = name.trim();
    let exact = runways.iter().find(|r| r.name.eq_ignore_ascii_case(wanted));
    let by_designator: Vec<&Runway> =
        runways.iter().filter(|r| r.name.rsplit(' ').next().is_some_and(|d| d.eq_ignore_ascii_case(wanted))).collect();
    exact.or(if by_designator.len() == 1 { Some(by_designator[0]) } else { None }).ok_or_else(|| RunwayError::Unknown {
        name: name.into(),
        known: runways.iter().map(|r| r.name.as_str()).collect::<Vec<_>>().join(", "),
    })
}

struct IlsRow {
    lat: f64,
    lon: f64,
    elev_ft: f64,
    bearing_field: f64,
}

fn runways_from_ils_csv(text: &str) -> Result<Vec<Runway>, String> {
    let mut csv = csv::Reader::from_reader(text.as_bytes());
    let headers = csv.headers().map_err(|e| e.to_string())?.clone();
    let col = |name: &str| headers.iter().position(|h| h.trim() == name).ok_or(format!("the header lacks column `{name}`"));
    let (kind, lat, lon, elev, bearing, airport, runway) =
        (col("kind")?, col("lat")?, col("lon")?, col("elev_ft")?, col("bearing_field")?, col("airport")?, col("runway")?);
    let mut loc = std::collections::BTreeMap::new();
    let mut gs = std::collections::BTreeMap::new();
    for (i, rec) in csv.records().enumerate() {
        let rec = rec.map_err(|e| format!("line {}: {e}", i + 2))?;
        let get = |c: usize| rec.get(c).map(str::trim).unwrap_or("");
        let num = |c: usize, name: &str| {
            get(c).parse::<f64>().ok().filter(|v| v.is_finite()).ok_or(format!("line {}: {name} `{}` is not a number", i + 2, get(c)))
        };
        let row = IlsRow { lat: num(lat, "lat")?, lon: num(lon, "lon")?, elev_ft: num(elev, "elev_ft")?, bearing_field: num(bearing, "bearing_field")? };
        let key = format!("{} {}", get(airport), get(runway));
        match get(kind) {
            "LOC" => loc.insert(key, row),
            "GS" => gs.insert(key, row),
            _ => None,
        };
    }
    let mut out = Vec::new();
    for (name, l) in &loc {
        let Some(g) = gs.get(name) else { continue };
        // GS rows encode the angle in hundredths of a degree × 1000 + the course
        // (300085.4 = 3.00° on 085.4°).
        let glide_path_deg = (g.bearing_field / 1000.0).floor() / 100.0;
        let course_deg = l.bearing_field;
        // Project the glide-slope antenna onto the localizer's centreline.
        let loc_frame = RunwayFrame {
            origin: NedOrigin::new(Geodetic { lat_deg: l.lat, lon_deg: l.lon, alt_m: 0.0 }),
            course_rad: course_deg.to_radians(),
        };
        let at_gs = loc_frame.position(g.lat, g.lon);
        let (lat_deg, lon_deg) = loc_frame.geodetic(RunwayPosition { along_nm: at_gs.along_nm, cross_nm: 0.0 });
        out.push(Runway { name: name.clone(), lat_deg, lon_deg, elevation_ft: g.elev_ft, course_deg, glide_path_deg });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ILS: &str = "kind,lat,lon,elev_ft,freq,range_nm,bearing_field,ident,airport,runway\n\
        LOC,48.992067,2.549861,392.0,10835,18,265.347,DSU,LFPG,26L\n\
        GS,48.993439,2.598303,298.0,10835,10,300265.400,DSU,LFPG,26L\n\
        LOC,48.995481,2.613769,392.0,10855,18,85.382,DSE,LFPG,08R\n";

    #[test]
    fn ils_pairs_give_runways_on_the_localizer_centreline() {
        let rws = runways_from_ils_csv(ILS).unwrap();
        assert_eq!(rws.len(), 1, "08R has no glide slope in this file");
        let r = &rws[0];
        assert_eq!((r.name.as_str(), r.elevation_ft, r.course_deg, r.glide_path_deg), ("LFPG 26L", 298.0, 265.347, 3.0));
        let f = r.frame();
        // The localizer is on the centreline, past the far end (negative distance to go).
        let l = f.position(48.992067, 2.549861);
        assert!(l.cross_nm.abs() < 1e-3 && l.along_nm < -1.5, "{l:?}");
        // The glide-slope antenna stands beside the runway (≈ 130 m).
        let g = f.position(48.993439, 2.598303);
        assert!(g.along_nm.abs() < 1e-3 && (g.cross_nm.abs() * NM_TO_M - 135.0).abs() < 20.0, "{g:?}");
    }

    #[test]
    fn frame_round_trips_and_measures_the_approach_side_as_positive() {
        let r = Runway { name: "T 09".into(), lat_deg: 49.0, lon_deg: 2.5, elevation_ft: 300.0, course_deg: 90.0, glide_path_deg: 3.0 };
        let f = r.frame();
        // West of a runway landing east is on the approach.
        let p = f.position(49.0, 2.45);
        assert!(p.along_nm > 1.9 && p.cross_nm.abs() < 1e-6, "{p:?}");
        // North of it is left of the centreline.
        assert!(f.position(49.01, 2.5).cross_nm < 0.0);
        let (lat, lon) = f.geodetic(RunwayPosition { along_nm: 3.0, cross_nm: -0.4 });
        let back = f.position(lat, lon);
        assert!((back.along_nm - 3.0).abs() < 1e-9 && (back.cross_nm + 0.4).abs() < 1e-9);
    }

    #[test]
    fn unknown_or_invalid_runways_are_named() {
        let rws = runways_from_ils_csv(ILS).unwrap();
        assert_eq!(find_runway(&rws, "26l").unwrap().name, "LFPG 26L");
        let e = find_runway(&rws, "27R").unwrap_err().to_string();
        assert!(e.contains("unknown runway `27R`") && e.contains("LFPG 26L"), "{e}");
        let bad = Runway { glide_path_deg: 30.0, ..rws[0].clone() };
        assert!(bad.validate().unwrap_err().to_string().contains("glide_path_deg"));
    }
}
