//! Reading ADS-B state vectors in the OpenSky / `traffic` CSV convention.
//!
//! Columns (by header name, any order, extra columns ignored): `timestamp` (ISO 8601 with
//! an offset, e.g. `2021-10-07 12:12:53+00:00`, or Unix seconds), `icao24`, `callsign`,
//! `latitude`, `longitude` (deg), `altitude` (ft, barometric), `groundspeed` (kt), `track`
//! (deg true), `vertical_rate` (ft/min), `onground` (True/False). `callsign`,
//! `groundspeed`, `track`, `vertical_rate` and `onground` may be missing from a row;
//! `timestamp`, `icao24`, `latitude`, `longitude` and `altitude` may not. Gzip files are
//! recognised by their magic bytes.

use std::collections::BTreeMap;
use std::fmt;
use std::io::{BufReader, Read};
use std::path::Path;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum AdsbError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a CSV file: {reason}")]
    NotCsv { path: String, reason: String },
    #[error("{path}: the header lacks column `{column}` (found: {found})")]
    MissingColumn { path: String, column: &'static str, found: String },
    #[error("{path}: no usable row among {rows}: {report}")]
    NoUsableRows { path: String, rows: usize, report: String },
}

/// One ADS-B state vector, as recorded.
#[derive(Clone, Debug, PartialEq)]
pub struct StateVector {
    /// Unix time, s.
    pub time_s: f64,
    pub icao24: String,
    pub callsign: Option<String>,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Barometric (pressure) altitude, ft.
    pub baro_alt_ft: f64,
    pub groundspeed_kt: Option<f64>,
    pub track_deg: Option<f64>,
    pub vertical_rate_fpm: Option<f64>,
    pub on_ground: bool,
}

/// Why a row was not read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum RowRejection {
    /// A required field is empty.
    Missing(&'static str),
    /// A field is not a number (or not finite).
    NotNumeric(&'static str),
    /// A field is a number outside its physical range.
    OutOfRange(&'static str),
    BadTimestamp,
    /// The CSV layer could not read the record (wrong field count, bad UTF-8).
    Malformed,
}

impl fmt::Display for RowRejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RowRejection::Missing(c) => write!(f, "missing {c}"),
            RowRejection::NotNumeric(c) => write!(f, "{c} not a finite number"),
            RowRejection::OutOfRange(c) => write!(f, "{c} out of range"),
            RowRejection::BadTimestamp => write!(f, "unreadable timestamp"),
            RowRejection::Malformed => write!(f, "malformed CSV record"),
        }
    }
}

/// What a read kept and refused, row by row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadReport {
    pub rows: usize,
    pub kept: usize,
    pub rejected: BTreeMap<RowRejection, usize>,
    /// Rows whose time precedes the aircraft's previous row in the file; they are kept and
    /// put in order (files in this convention are not sorted per aircraft).
    pub out_of_order: usize,
    /// The first rejected rows (1-based line number, reason), for the user to look at.
    pub examples: Vec<(usize, RowRejection)>,
}

impl fmt::Display for ReadReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} rows, {} kept", self.rows, self.kept)?;
        for (why, n) in &self.rejected {
            write!(f, ", {n} {why}")?;
        }
        if self.out_of_order > 0 {
            write!(f, ", {} out of time order (re-sorted)", self.out_of_order)?;
        }
        if !self.examples.is_empty() {
            let ex: Vec<String> = self.examples.iter().map(|(line, why)| format!("line {line}: {why}")).collect();
            write!(f, " (e.g. {})", ex.join("; "))?;
        }
        Ok(())
    }
}

const EXAMPLES: usize = 5;

struct Columns {
    timestamp: usize,
    icao24: usize,
    latitude: usize,
    longitude: usize,
    altitude: usize,
    callsign: Option<usize>,
    groundspeed: Option<usize>,
    track: Option<usize>,
    vertical_rate: Option<usize>,
    onground: Option<usize>,
}

/// Read a CSV (optionally gzip-compressed) file of state vectors. Rows that cannot be
/// used are counted by reason; a file with none usable is an error that carries the
/// report.
pub fn read_state_vectors(path: &Path) -> Result<(Vec<StateVector>, ReadReport), AdsbError> {
    let p = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| AdsbError::Io { path: p.clone(), source })?;
    let mut reader = BufReader::new(file);
    let mut magic = [0u8; 2];
    let n = read_prefix(&mut reader, &mut magic).map_err(|source| AdsbError::Io { path: p.clone(), source })?;
    let prefix = std::io::Cursor::new(magic[..n].to_vec());
    let chained = prefix.chain(reader);
    if n == 2 && magic == [0x1f, 0x8b] {
        parse(flate2::read::MultiGzDecoder::new(chained), &p)
    } else {
        parse(chained, &p)
    }
}

fn read_prefix(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// Parse state vectors from any reader of CSV text (see [`read_state_vectors`]).
pub fn parse(input: impl Read, path: &str) -> Result<(Vec<StateVector>, ReadReport), AdsbError> {
    let mut csv = csv::ReaderBuilder::new().flexible(true).from_reader(input);
    let headers = csv.headers().map_err(|e| AdsbError::NotCsv { path: path.into(), reason: e.to_string() })?.clone();
    let find = |name: &str| headers.iter().position(|h| h.trim() == name);
    let need = |name: &'static str| {
        find(name).ok_or_else(|| AdsbError::MissingColumn {
            path: path.into(),
            column: name,
            found: headers.iter().collect::<Vec<_>>().join(", "),
        })
    };
    let cols = Columns {
        timestamp: need("timestamp")?,
        icao24: need("icao24")?,
        latitude: need("latitude")?,
        longitude: need("longitude")?,
        altitude: need("altitude")?,
        callsign: find("callsign"),
        groundspeed: find("groundspeed"),
        track: find("track"),
        vertical_rate: find("vertical_rate"),
        onground: find("onground"),
    };
    let mut report = ReadReport::default();
    let mut out = Vec::new();
    let mut last_time: BTreeMap<String, f64> = BTreeMap::new();
    for (i, record) in csv.records().enumerate() {
        report.rows += 1;
        let line = i + 2;
        let parsed = match record {
            Ok(r) => parse_row(&r, &cols),
            Err(_) => Err(RowRejection::Malformed),
        };
        match parsed {
            Ok(sv) => {
                let previous = last_time.insert(sv.icao24.clone(), sv.time_s);
                if previous.is_some_and(|t| sv.time_s < t) {
                    report.out_of_order += 1;
                }
                out.push(sv);
            }
            Err(why) => {
                *report.rejected.entry(why).or_default() += 1;
                if report.examples.len() < EXAMPLES {
                    report.examples.push((line, why));
                }
            }
        }
    }
    report.kept = out.len();
    if out.is_empty() {
        return Err(AdsbError::NoUsableRows { path: path.into(), rows: report.rows, report: report.to_string() });
    }
    out.sort_by(|a, b| a.icao24.cmp(&b.icao24).then(a.time_s.total_cmp(&b.time_s)));
    Ok((out, report))
}

fn parse_row(r: &csv::StringRecord, c: &Columns) -> Result<StateVector, RowRejection> {
    let field = |i: usize| r.get(i).map(str::trim).filter(|s| !s.is_empty());
    let number = |i: usize, name: &'static str| -> Result<f64, RowRejection> {
        let s = field(i).ok_or(RowRejection::Missing(name))?;
        s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or(RowRejection::NotNumeric(name))
    };
    let optional = |i: Option<usize>, name: &'static str| -> Result<Option<f64>, RowRejection> {
        match i.and_then(field) {
            None => Ok(None),
            Some(s) => s.parse::<f64>().ok().filter(|v| v.is_finite()).map(Some).ok_or(RowRejection::NotNumeric(name)),
        }
    };
    let time_s = parse_timestamp(field(c.timestamp).ok_or(RowRejection::Missing("timestamp"))?)?;
    let icao24 = field(c.icao24).ok_or(RowRejection::Missing("icao24"))?.to_ascii_lowercase();
    let lat_deg = number(c.latitude, "latitude")?;
    let lon_deg = number(c.longitude, "longitude")?;
    if lat_deg.abs() > 90.0 {
        return Err(RowRejection::OutOfRange("latitude"));
    }
    if lon_deg.abs() > 180.0 {
        return Err(RowRejection::OutOfRange("longitude"));
    }
    let baro_alt_ft = number(c.altitude, "altitude")?;
    let groundspeed_kt = optional(c.groundspeed, "groundspeed")?;
    if groundspeed_kt.is_some_and(|v| v < 0.0) {
        return Err(RowRejection::OutOfRange("groundspeed"));
    }
    let track_deg = optional(c.track, "track")?;
    let vertical_rate_fpm = optional(c.vertical_rate, "vertical_rate")?;
    let on_ground = match c.onground.and_then(field) {
        None => false,
        Some(s) if s.eq_ignore_ascii_case("true") || s == "1" => true,
        Some(s) if s.eq_ignore_ascii_case("false") || s == "0" => false,
        Some(_) => return Err(RowRejection::NotNumeric("onground")),
    };
    let callsign = c.callsign.and_then(field).map(str::to_string);
    Ok(StateVector { time_s, icao24, callsign, lat_deg, lon_deg, baro_alt_ft, groundspeed_kt, track_deg, vertical_rate_fpm, on_ground })
}

/// Unix seconds, or ISO 8601 / RFC 3339 with an offset (a space may replace the `T`).
fn parse_timestamp(s: &str) -> Result<f64, RowRejection> {
    if let Ok(v) = s.parse::<f64>() {
        return if v.is_finite() { Ok(v) } else { Err(RowRejection::BadTimestamp) };
    }
    let iso = s.replacen(' ', "T", 1);
    chrono::DateTime::parse_from_rfc3339(&iso)
        .map(|t| t.timestamp() as f64 + f64::from(t.timestamp_subsec_nanos()) * 1e-9)
        .map_err(|_| RowRejection::BadTimestamp)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "timestamp,icao24,callsign,latitude,longitude,altitude,groundspeed,track,vertical_rate,onground,squawk\n";

    #[test]
    fn reads_the_traffic_convention_and_counts_bad_rows_by_reason() {
        let text = format!(
            "{HEADER}\
             2021-10-07 12:00:01+00:00,ABC123,AFR1,49.0,2.5,3000.0,150.0,265.0,-700.0,False,1000\n\
             2021-10-07 12:00:00+00:00,abc123,AFR1,49.0,2.49,3025.0,,,,False,\n\
             2021-10-07 12:00:02+00:00,abc123,AFR1,,2.5,3000.0,150.0,265.0,-700.0,False,\n\
             2021-10-07 12:00:03+00:00,abc123,AFR1,49.0,2.5,high,150.0,265.0,-700.0,False,\n\
             yesterday,abc123,AFR1,49.0,2.5,3000.0,150.0,265.0,-700.0,False,\n\
             1633608004,abc123,AFR1,91.0,2.5,3000.0,150.0,265.0,-700.0,False,\n\
             1633608005,abc123,AFR1,49.0,2.5,3000.0,150.0,265.0,-700.0,True,\n"
        );
        let (rows, report) = parse(text.as_bytes(), "t.csv").unwrap();
        assert_eq!((report.rows, report.kept, report.out_of_order), (7, 3, 1), "{report}");
        assert_eq!(report.rejected[&RowRejection::Missing("latitude")], 1);
        assert_eq!(report.rejected[&RowRejection::NotNumeric("altitude")], 1);
        assert_eq!(report.rejected[&RowRejection::BadTimestamp], 1);
        assert_eq!(report.rejected[&RowRejection::OutOfRange("latitude")], 1);
        assert_eq!(report.examples[0], (4, RowRejection::Missing("latitude")));
        // Sorted in time per aircraft, icao24 lower-cased, optional fields optional.
        assert_eq!(rows[0].time_s, 1633608000.0);
        assert!(rows.iter().all(|r| r.icao24 == "abc123"));
        assert_eq!(rows[0].groundspeed_kt, None);
        assert_eq!(rows[1].track_deg, Some(265.0));
        assert!(rows[2].on_ground && rows[2].time_s == 1633608005.0);
        assert!(report.to_string().contains("1 missing latitude"), "{report}");
    }

    #[test]
    fn a_missing_column_or_no_usable_row_is_a_clear_error() {
        let e = parse("timestamp,icao24,latitude,longitude\n1,a,1,2\n".as_bytes(), "x.csv").unwrap_err();
        assert!(e.to_string().contains("lacks column `altitude`"), "{e}");
        let e = parse(format!("{HEADER},,,,,,,,,,\n").as_bytes(), "y.csv").unwrap_err();
        assert!(e.to_string().contains("no usable row among 1") && e.to_string().contains("missing timestamp"), "{e}");
    }

    #[test]
    fn gzip_files_are_read_by_their_magic_bytes() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("glidepath-adsb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = format!("{HEADER}1633608000,abc123,AFR1,49.0,2.5,3000.0,150.0,265.0,-700.0,False,\n");
        let gz = dir.join("a.csv.gz");
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(&gz).unwrap(), flate2::Compression::fast());
        enc.write_all(text.as_bytes()).unwrap();
        enc.finish().unwrap();
        let plain = dir.join("a.csv");
        std::fs::write(&plain, &text).unwrap();
        assert_eq!(read_state_vectors(&gz).unwrap().0, read_state_vectors(&plain).unwrap().0);
        assert!(read_state_vectors(&dir.join("none.csv")).unwrap_err().to_string().contains("none.csv"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    proptest::proptest! {
        /// Arbitrary bytes never panic the reader: they are read or refused with an error.
        #[test]
        fn arbitrary_input_never_panics(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..512)) {
            let mut text = HEADER.as_bytes().to_vec();
            text.extend(bytes);
            let _ = parse(text.as_slice(), "fuzz.csv");
        }
    }
}
