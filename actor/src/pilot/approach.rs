//! Cutting recorded flights into clean 1 Hz approaches to one runway.
//!
//! Rules, in order (each counted per flight in the [`ImportReport`]):
//! 1. Flights: one aircraft's state vectors, split where the callsign changes or the
//!    recording pauses longer than `new_flight_gap_s`.
//! 2. Samples removed: on the ground; duplicated timestamp; stale position (the same
//!    latitude/longitude as the previous fix while moving faster than 30 kt — ADS-B
//!    receivers repeat the last position after they lose it); position jump (farther from
//!    the previous kept fix than `max_groundspeed_kt` flies in the time between them plus
//!    one second of timestamp rounding); altitude jump (implied rate above
//!    `max_vertical_rate_fpm`).
//! 3. The final fix: the last airborne fix at most `final_max_nm` from the touchdown
//!    point along the centreline, within `final_max_xte_nm` of it, tracking within
//!    `final_max_course_error_deg` of the runway course and below `final_max_height_ft`.
//!    A flight without one did not land on this runway and is dropped.
//! 4. The approach: the fixes before the final one, back to where the aircraft last came
//!    within `max_distance_nm` of the touchdown point, or to where it last began closing
//!    on it (an earlier fix more than 1 NM nearer than a later one is an overflight or a
//!    downwind leg). Dropped as incomplete when it starts less than `min_start_nm` out or
//!    has a gap longer than `max_gap_s` — except a gap on final, where it ends instead.
//! 5. Resampled at 1 Hz by linear interpolation (track unwrapped); a field missing for
//!    longer than `max_gap_s` drops the approach.
//! 6. Heights above the runway: barometric altitude + the day's pressure correction −
//!    runway elevation (see [`AltitudeCorrection`]).

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::adsb::StateVector;
use super::features::wrap_180;
use super::runway::{Runway, NM_TO_M};

#[derive(Debug, Error, PartialEq)]
pub enum ImportError {
    #[error("{0}")]
    Config(String),
    #[error("cannot correct barometric altitudes: {0}")]
    Altitude(String),
    #[error("no usable approach to {runway} among {flights} flights: {summary}")]
    NoApproach { runway: String, flights: usize, summary: String },
}

/// How barometric (1013.25 hPa) altitudes become altitudes above mean sea level.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "method", deny_unknown_fields)]
pub enum AltitudeCorrection {
    /// From the aircraft on the ground: the median barometric altitude of on-ground
    /// readings within `radius_nm` of the touchdown point is taken to be the runway
    /// elevation (the README's "from the touchdown reading", over every aircraft of the
    /// file, since ADS-B coverage usually ends before touchdown). Assumes the ground
    /// readings and the runway differ little in elevation (LFPG: 295–364 ft).
    Ground { radius_nm: f64 },
    /// From the day's QNH, through the ICAO standard atmosphere: the correction is minus
    /// the pressure altitude of QNH, 145 366.45 · ((QNH / 1013.25)^0.190 284 − 1) ft.
    Qnh { hpa: f64 },
    /// A given correction, ft.
    Offset { ft: f64 },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImportConfig {
    pub max_distance_nm: f64,
    pub min_start_nm: f64,
    pub final_max_nm: f64,
    pub final_max_xte_nm: f64,
    pub final_max_course_error_deg: f64,
    pub final_max_height_ft: f64,
    pub max_gap_s: f64,
    pub new_flight_gap_s: f64,
    pub max_groundspeed_kt: f64,
    pub max_vertical_rate_fpm: f64,
    pub altitude: AltitudeCorrection,
}

impl Default for ImportConfig {
    fn default() -> Self {
        Self {
            // Paper 000 §7: profiles from 15 NM to the threshold.
            max_distance_nm: 15.0,
            min_start_nm: 12.0,
            final_max_nm: 2.0,
            // Half the smallest parallel-runway spacing at LFPG (26L/26R, ≈ 380 m), so an
            // approach to the neighbour is not taken for this one.
            final_max_xte_nm: 0.08,
            final_max_course_error_deg: 15.0,
            final_max_height_ft: 1500.0,
            max_gap_s: 10.0,
            new_flight_gap_s: 900.0,
            // Faster than any airliner below 10 000 ft flies (250 KIAS limit + wind).
            max_groundspeed_kt: 600.0,
            max_vertical_rate_fpm: 10_000.0,
            altitude: AltitudeCorrection::Ground { radius_nm: 3.0 },
        }
    }
}

impl ImportConfig {
    pub fn validate(&self) -> Result<(), ImportError> {
        let positive = [
            ("max_distance_nm", self.max_distance_nm), ("final_max_nm", self.final_max_nm),
            ("final_max_xte_nm", self.final_max_xte_nm), ("final_max_course_error_deg", self.final_max_course_error_deg),
            ("final_max_height_ft", self.final_max_height_ft), ("max_gap_s", self.max_gap_s),
            ("new_flight_gap_s", self.new_flight_gap_s), ("max_groundspeed_kt", self.max_groundspeed_kt),
            ("max_vertical_rate_fpm", self.max_vertical_rate_fpm),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ImportError::Config(format!("import.{k} must be a positive number, got {v}")));
            }
        }
        if !(self.min_start_nm >= 0.0 && self.min_start_nm <= self.max_distance_nm) {
            return Err(ImportError::Config(format!(
                "import.min_start_nm must be in [0, max_distance_nm = {}], got {}", self.max_distance_nm, self.min_start_nm
            )));
        }
        match self.altitude {
            AltitudeCorrection::Ground { radius_nm } if !(radius_nm > 0.0 && radius_nm.is_finite()) => {
                Err(ImportError::Config(format!("import.altitude.radius_nm must be positive, got {radius_nm}")))
            }
            AltitudeCorrection::Qnh { hpa } if !(900.0..=1100.0).contains(&hpa) => {
                Err(ImportError::Config(format!("import.altitude.hpa must be a QNH in [900, 1100] hPa, got {hpa}")))
            }
            AltitudeCorrection::Offset { ft } if !ft.is_finite() || ft.abs() > 3000.0 => {
                Err(ImportError::Config(format!("import.altitude.ft must be within ±3000 ft, got {ft}")))
            }
            _ => Ok(()),
        }
    }
}

/// One second of an approach.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApproachFix {
    /// Unix time, s.
    pub time_s: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Distance still to fly along the centreline to the touchdown point, NM.
    pub along_nm: f64,
    /// Right of the extended centreline, NM.
    pub cross_nm: f64,
    /// Above the runway's touchdown point, ft.
    pub height_ft: f64,
    /// Groundspeed, kt (the data carry no airspeed).
    pub groundspeed_kt: f64,
    /// Track over the ground, deg true in [0, 360).
    pub track_deg: f64,
    /// Barometric vertical rate, ft/min.
    pub vertical_rate_fpm: f64,
}

/// A recorded approach, resampled at 1 Hz.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Approach {
    /// `icao24-callsign-unix start`, unique within a data set.
    pub flight: String,
    pub callsign: Option<String>,
    pub runway: String,
    pub fixes: Vec<ApproachFix>,
}

/// Why samples were removed from a flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleRule {
    OnGround,
    Duplicate,
    StalePosition,
    PositionJump,
    AltitudeJump,
}

impl fmt::Display for SampleRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SampleRule::OnGround => "on ground",
            SampleRule::Duplicate => "duplicated timestamp",
            SampleRule::StalePosition => "stale position",
            SampleRule::PositionJump => "position jump",
            SampleRule::AltitudeJump => "altitude jump",
        })
    }
}

/// Why a flight gave no approach.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    NotOnFinal,
    StartsTooClose { start_nm: f64 },
    Gap { seconds: f64, at_nm: f64 },
    FieldMissing { field: String, seconds: f64 },
    TooShort,
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DropReason::NotOnFinal => write!(f, "never on final to the runway"),
            DropReason::StartsTooClose { start_nm } => write!(f, "incomplete: starts only {start_nm:.1} NM out"),
            DropReason::Gap { seconds, at_nm } => write!(f, "incomplete: {seconds:.0} s gap at {at_nm:.1} NM"),
            DropReason::FieldMissing { field, seconds } => write!(f, "no {field} for {seconds:.0} s"),
            DropReason::TooShort => write!(f, "fewer than 2 fixes"),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightReport {
    pub flight: String,
    pub callsign: Option<String>,
    pub samples: usize,
    pub removed: BTreeMap<SampleRule, usize>,
    /// `Ok(fixes)` of the kept approach, or why it was dropped.
    pub outcome: Result<usize, DropReason>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImportReport {
    pub runway: String,
    /// Added to barometric altitudes, ft, and how it was found.
    pub altitude_correction_ft: f64,
    pub altitude_method: String,
    pub flights: Vec<FlightReport>,
}

impl ImportReport {
    pub fn kept(&self) -> usize {
        self.flights.iter().filter(|f| f.outcome.is_ok()).count()
    }

    /// Flights dropped, counted by the first word of their reason.
    pub fn dropped_by_reason(&self) -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for f in &self.flights {
            if let Err(r) = &f.outcome {
                let key = match r {
                    DropReason::NotOnFinal => "not on final",
                    DropReason::StartsTooClose { .. } => "starts too close",
                    DropReason::Gap { .. } => "gap",
                    DropReason::FieldMissing { .. } => "field missing",
                    DropReason::TooShort => "too short",
                };
                *m.entry(key.to_string()).or_default() += 1;
            }
        }
        m
    }
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "runway {}: {} of {} flights kept", self.runway, self.kept(), self.flights.len())?;
        writeln!(f, "altitude correction {:+.0} ft ({})", self.altitude_correction_ft, self.altitude_method)?;
        for (why, n) in self.dropped_by_reason() {
            writeln!(f, "  dropped, {why}: {n}")?;
        }
        for fl in &self.flights {
            let removed: Vec<String> = fl.removed.iter().map(|(r, n)| format!("{n} {r}")).collect();
            let outcome = match &fl.outcome {
                Ok(n) => format!("kept, {n} fixes"),
                Err(r) => format!("dropped: {r}"),
            };
            let removed = if removed.is_empty() { String::new() } else { format!("; removed {}", removed.join(", ")) };
            writeln!(f, "  {:<28} {:>5} samples{removed}; {outcome}", fl.flight, fl.samples)?;
        }
        Ok(())
    }
}

/// Pressure altitude of a QNH in the ICAO standard atmosphere, ft.
fn pressure_altitude_ft(hpa: f64) -> f64 {
    145_366.45 * (1.0 - (hpa / 1013.25).powf(0.190_284))
}

/// The correction to add to barometric altitudes, ft, and a description of how.
pub fn altitude_correction(vectors: &[StateVector], runway: &Runway, how: AltitudeCorrection) -> Result<(f64, String), ImportError> {
    match how {
        AltitudeCorrection::Offset { ft } => Ok((ft, "given offset".into())),
        AltitudeCorrection::Qnh { hpa } => Ok((-pressure_altitude_ft(hpa), format!("QNH {hpa} hPa, ISA"))),
        AltitudeCorrection::Ground { radius_nm } => {
            let frame = runway.frame();
            let mut ground: Vec<f64> = vectors
                .iter()
                .filter(|v| v.on_ground && frame.position(v.lat_deg, v.lon_deg).distance_nm() <= radius_nm)
                .map(|v| v.baro_alt_ft)
                .collect();
            const MIN_READINGS: usize = 10;
            if ground.len() < MIN_READINGS {
                return Err(ImportError::Altitude(format!(
                    "{} on-ground readings within {radius_nm} NM of {} (need {MIN_READINGS}); give the day's QNH or an offset instead",
                    ground.len(), runway.name
                )));
            }
            ground.sort_by(f64::total_cmp);
            let median = ground[ground.len() / 2];
            Ok((runway.elevation_ft - median, format!("median of {} on-ground readings = {median:.0} ft baro", ground.len())))
        }
    }
}

/// Cut the approaches to `runway` out of state vectors sorted by aircraft and time (as
/// [`super::adsb::read_state_vectors`] returns them).
pub fn cut_approaches(vectors: &[StateVector], runway: &Runway, config: &ImportConfig) -> Result<(Vec<Approach>, ImportReport), ImportError> {
    config.validate()?;
    runway.validate().map_err(|e| ImportError::Config(e.to_string()))?;
    let (correction, method) = altitude_correction(vectors, runway, config.altitude)?;
    let mut approaches = Vec::new();
    let mut flights = Vec::new();
    for flight in split_flights(vectors, config.new_flight_gap_s) {
        let first = &flight[0];
        let id = format!("{}-{}-{}", first.icao24, first.callsign.as_deref().unwrap_or("none"), first.time_s as i64);
        let (clean, removed) = clean(flight, config);
        let outcome = approach_of(&clean, runway, config, correction).map(|fixes| {
            let n = fixes.len();
            approaches.push(Approach { flight: id.clone(), callsign: first.callsign.clone(), runway: runway.name.clone(), fixes });
            n
        });
        flights.push(FlightReport { flight: id, callsign: first.callsign.clone(), samples: flight.len(), removed, outcome });
    }
    let report = ImportReport { runway: runway.name.clone(), altitude_correction_ft: correction, altitude_method: method, flights };
    if approaches.is_empty() {
        let summary = report.dropped_by_reason().iter().map(|(k, n)| format!("{n} {k}")).collect::<Vec<_>>().join(", ");
        return Err(ImportError::NoApproach { runway: runway.name.clone(), flights: report.flights.len(), summary });
    }
    Ok((approaches, report))
}

fn split_flights(vectors: &[StateVector], gap_s: f64) -> Vec<&[StateVector]> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=vectors.len() {
        let boundary = i == vectors.len() || {
            let (a, b) = (&vectors[i - 1], &vectors[i]);
            let callsign_changed = a.callsign.is_some() && b.callsign.is_some() && a.callsign != b.callsign;
            a.icao24 != b.icao24 || b.time_s - a.time_s > gap_s || callsign_changed
        };
        if boundary {
            out.push(&vectors[start..i]);
            start = i;
        }
    }
    out
}

fn clean<'a>(flight: &'a [StateVector], config: &ImportConfig) -> (Vec<&'a StateVector>, BTreeMap<SampleRule, usize>) {
    let mut removed = BTreeMap::new();
    let mut kept: Vec<&StateVector> = Vec::new();
    for v in flight {
        let rule = if v.on_ground {
            Some(SampleRule::OnGround)
        } else if let Some(p) = kept.last() {
            let dt = v.time_s - p.time_s;
            let moved_m = horizontal_m(p, v);
            if dt <= 0.0 {
                Some(SampleRule::Duplicate)
            } else if moved_m == 0.0 && p.groundspeed_kt.is_some_and(|gs| gs > 30.0) {
                Some(SampleRule::StalePosition)
            } else if moved_m > config.max_groundspeed_kt * NM_TO_M / 3600.0 * (dt + TIMESTAMP_JITTER_S) {
                Some(SampleRule::PositionJump)
            } else if (v.baro_alt_ft - p.baro_alt_ft).abs() / dt * 60.0 > config.max_vertical_rate_fpm {
                Some(SampleRule::AltitudeJump)
            } else {
                None
            }
        } else {
            None
        };
        match rule {
            Some(r) => *removed.entry(r).or_default() += 1,
            None => kept.push(v),
        }
    }
    (kept, removed)
}

/// How much nearer an earlier fix may be than the farthest later one and still be part of
/// the same approach (a base turn swings the distance by less), NM.
const REOPEN_NM: f64 = 1.0;

/// Timestamps are whole seconds and positions are not taken at them: a 430 kt aircraft
/// appears to fly 600–750 kt between some consecutive rows of the LFPG file.
const TIMESTAMP_JITTER_S: f64 = 1.0;

fn horizontal_m(a: &StateVector, b: &StateVector) -> f64 {
    let lat = ((a.lat_deg + b.lat_deg) / 2.0).to_radians();
    let dn = (b.lat_deg - a.lat_deg).to_radians() * 6_371_000.0;
    let de = (b.lon_deg - a.lon_deg).to_radians() * 6_371_000.0 * lat.cos();
    dn.hypot(de)
}

fn approach_of(fixes: &[&StateVector], runway: &Runway, c: &ImportConfig, correction_ft: f64) -> Result<Vec<ApproachFix>, DropReason> {
    let frame = runway.frame();
    let pos: Vec<_> = fixes.iter().map(|v| frame.position(v.lat_deg, v.lon_deg)).collect();
    let height = |v: &StateVector| v.baro_alt_ft + correction_ft - runway.elevation_ft;
    let on_final = |i: usize| {
        let (v, p) = (fixes[i], pos[i]);
        (0.0..=c.final_max_nm).contains(&p.along_nm)
            && p.cross_nm.abs() <= c.final_max_xte_nm
            && v.track_deg.is_none_or(|t| wrap_180(t - runway.course_deg).abs() <= c.final_max_course_error_deg)
            && height(v) <= c.final_max_height_ft
    };
    let end = (0..fixes.len()).rev().find(|&i| on_final(i)).ok_or(DropReason::NotOnFinal)?;
    // Back from the final fix while the aircraft was closing on the touchdown point: an
    // earlier fix more than `REOPEN_NM` nearer than the farthest one since belongs to an
    // overflight or a downwind leg, not to this approach.
    let mut start = end;
    let mut farthest = pos[end].distance_nm();
    while start > 0 {
        let d = pos[start - 1].distance_nm();
        if d > c.max_distance_nm || d < farthest - REOPEN_NM {
            break;
        }
        farthest = farthest.max(d);
        start -= 1;
    }
    let start_nm = pos[start].distance_nm();
    // An approach the recording caught only in part (it began inside the profile range).
    if start_nm < c.min_start_nm {
        return Err(DropReason::StartsTooClose { start_nm });
    }
    // Coverage often ends in the last mile: a gap there ends the approach at the fix
    // before it if that fix is already on final; elsewhere it drops the approach.
    let mut end = end;
    if let Some(i) = (start + 1..=end).find(|&i| fixes[i].time_s - fixes[i - 1].time_s > c.max_gap_s) {
        if !on_final(i - 1) {
            return Err(DropReason::Gap { seconds: fixes[i].time_s - fixes[i - 1].time_s, at_nm: pos[i].distance_nm() });
        }
        end = i - 1;
    }
    let seg = &fixes[start..=end];
    if seg.len() < 2 {
        return Err(DropReason::TooShort);
    }
    // Unwrapped track so that interpolation across north does not swing through south.
    let mut track = Vec::with_capacity(seg.len());
    let mut last: Option<f64> = None;
    for v in seg {
        track.push(v.track_deg.map(|t| {
            let u = match last {
                Some(prev) => prev + wrap_180(t - prev),
                None => t,
            };
            last = Some(u);
            u
        }));
    }
    let times: Vec<f64> = seg.iter().map(|v| v.time_s).collect();
    let series = |get: &dyn Fn(usize) -> Option<f64>, name: &str| -> Result<Vec<(f64, f64)>, DropReason> {
        let pts: Vec<(f64, f64)> = (0..seg.len()).filter_map(|i| get(i).map(|y| (times[i], y))).collect();
        let mut edges = vec![times[0]];
        edges.extend(pts.iter().map(|p| p.0));
        edges.push(times[seg.len() - 1]);
        let widest = edges.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        if pts.is_empty() || widest > c.max_gap_s {
            return Err(DropReason::FieldMissing { field: name.into(), seconds: if pts.is_empty() { times[seg.len() - 1] - times[0] } else { widest } });
        }
        Ok(pts)
    };
    let gs = series(&|i| seg[i].groundspeed_kt, "groundspeed")?;
    let trk = series(&|i| track[i], "track")?;
    let vr = series(&|i| seg[i].vertical_rate_fpm, "vertical_rate")?;
    let lat = series(&|i| Some(seg[i].lat_deg), "latitude")?;
    let lon = series(&|i| Some(seg[i].lon_deg), "longitude")?;
    let h = series(&|i| Some(height(seg[i])), "altitude")?;
    let (t0, t1) = (times[0].ceil() as i64, times[seg.len() - 1].floor() as i64);
    let out: Vec<ApproachFix> = (t0..=t1)
        .map(|t| {
            let t = t as f64;
            let (la, lo) = (interpolate(&lat, t), interpolate(&lon, t));
            let p = frame.position(la, lo);
            ApproachFix {
                time_s: t,
                lat_deg: la,
                lon_deg: lo,
                along_nm: p.along_nm,
                cross_nm: p.cross_nm,
                height_ft: interpolate(&h, t),
                groundspeed_kt: interpolate(&gs, t),
                track_deg: interpolate(&trk, t).rem_euclid(360.0),
                vertical_rate_fpm: interpolate(&vr, t),
            }
        })
        .collect();
    if out.len() < 2 { Err(DropReason::TooShort) } else { Ok(out) }
}

/// Linear interpolation in points sorted by x; constant beyond the ends.
fn interpolate(pts: &[(f64, f64)], x: f64) -> f64 {
    let i = pts.partition_point(|p| p.0 < x);
    if i == 0 {
        return pts[0].1;
    }
    if i == pts.len() {
        return pts[pts.len() - 1].1;
    }
    let ((x0, y0), (x1, y1)) = (pts[i - 1], pts[i]);
    if x1 == x0 { y1 } else { y0 + (y1 - y0) * (x - x0) / (x1 - x0) }
}

/// Train / validation / test sets, by flight: a seeded shuffle of the flight names,
/// then the first `train` share, the next `validation` share, the rest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightSplit {
    pub train: Vec<String>,
    pub validation: Vec<String>,
    pub test: Vec<String>,
}

pub fn split_by_flight(approaches: &[Approach], train: f64, validation: f64, seed: u64) -> Result<FlightSplit, ImportError> {
    if !(train > 0.0 && validation >= 0.0 && train + validation < 1.0) {
        return Err(ImportError::Config(format!("split shares must satisfy train > 0, validation ≥ 0, train + validation < 1; got {train}, {validation}")));
    }
    let mut names = shuffled_flights(approaches, seed);
    if names.len() < 3 {
        return Err(ImportError::Config(format!("{} flights cannot be split three ways", names.len())));
    }
    let n = names.len();
    let n_test = ((n as f64 * (1.0 - train - validation)).round() as usize).max(1);
    let n_val = ((n as f64 * validation).round() as usize).min(n - n_test - 1);
    let test = names.split_off(n - n_test);
    let validation = names.split_off(n - n_test - n_val);
    Ok(FlightSplit { train: names, validation, test })
}

/// The flight names, sorted, then shuffled by `seed`: the order every split cuts.
fn shuffled_flights(approaches: &[Approach], seed: u64) -> Vec<String> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut names: Vec<String> = approaches.iter().map(|a| a.flight.clone()).collect();
    names.sort();
    names.dedup();
    names.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    names
}

/// Fold `fold` of `folds` as the test set: the shuffled flights dealt round-robin into
/// the folds (sizes differ by one at most), so over the folds every flight is held out
/// exactly once; of the rest, the last `validation` share of all flights (rounded) is the
/// validation set, and at least one flight is left to train on.
pub fn k_fold_split(approaches: &[Approach], folds: usize, fold: usize, validation: f64, seed: u64) -> Result<FlightSplit, ImportError> {
    if folds < 2 || fold >= folds {
        return Err(ImportError::Config(format!("fold {fold} of {folds}: folds must be at least 2 and the fold below them")));
    }
    if !(0.0..1.0).contains(&validation) {
        return Err(ImportError::Config(format!("the validation share must be in [0, 1), got {validation}")));
    }
    let names = shuffled_flights(approaches, seed);
    if names.len() < folds.max(3) {
        return Err(ImportError::Config(format!("{} flights cannot be split into {folds} folds", names.len())));
    }
    let (mut test, mut rest) = (Vec::new(), Vec::new());
    for (i, name) in names.into_iter().enumerate() {
        if i % folds == fold { test.push(name) } else { rest.push(name) }
    }
    let n_val = ((validation * (rest.len() + test.len()) as f64).round() as usize).min(rest.len() - 1);
    let validation = rest.split_off(rest.len() - n_val);
    Ok(FlightSplit { train: rest, validation, test })
}
