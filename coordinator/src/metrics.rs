//! The job's scalars over time, written as a CSV (one row per report) and as TensorBoard
//! event files (`tensorboard --logdir RUN_DIR/tensorboard`).
//!
//! TensorBoard's format: a file of TFRecords (u64 length, masked CRC-32C of the length,
//! the bytes, masked CRC-32C of the bytes), each an `Event` protobuf; the first carries
//! the file version, the others one `Summary` of simple scalar values. The messages below
//! are the fields of tensorflow/core/util/event.proto and summary.proto that scalars use.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use prost::Message;

#[derive(Debug, thiserror::Error)]
#[error("metrics file {path}")]
pub struct MetricsError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

#[derive(Clone, PartialEq, prost::Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(string, optional, tag = "3")]
    file_version: Option<String>,
    #[prost(message, optional, tag = "5")]
    summary: Option<Summary>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<SummaryValue>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct SummaryValue {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(float, optional, tag = "2")]
    simple_value: Option<f32>,
}

/// TFRecord's CRC: CRC-32C rotated and offset, so a CRC of data holding CRCs stays strong.
fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn record(out: &mut impl Write, data: &[u8]) -> std::io::Result<()> {
    let len = (data.len() as u64).to_le_bytes();
    out.write_all(&len)?;
    out.write_all(&masked_crc(&len).to_le_bytes())?;
    out.write_all(data)?;
    out.write_all(&masked_crc(data).to_le_bytes())
}

/// Writes the same named scalars to `metrics.csv` and to a TensorBoard event file.
pub struct MetricsWriter {
    names: Vec<&'static str>,
    csv: BufWriter<File>,
    events: BufWriter<File>,
    dir: PathBuf,
}

fn now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

impl MetricsWriter {
    /// Open `metrics.csv` in `dir` (appending to a CSV already there, as a resumed job
    /// does) and a TensorBoard event file.
    pub fn create(dir: &Path, names: &[&'static str]) -> Result<Self, MetricsError> {
        Self::create_named(dir, "metrics", names)
    }

    /// As [`Self::create`], writing `STEM.csv`; the event file's name ends in `.STEM`, so
    /// that two writers of one process never open the same file.
    pub fn create_named(dir: &Path, stem: &str, names: &[&'static str]) -> Result<Self, MetricsError> {
        let err = |path: &Path| {
            let path = path.to_path_buf();
            move |source| MetricsError { path, source }
        };
        let csv_path = dir.join(format!("{stem}.csv"));
        let fresh = !csv_path.exists();
        let mut csv = BufWriter::new(File::options().create(true).append(true).open(&csv_path).map_err(err(&csv_path))?);
        if fresh {
            writeln!(csv, "wall_time_s,env_step,{}", names.join(",")).map_err(err(&csv_path))?;
        }
        let tb = dir.join("tensorboard");
        std::fs::create_dir_all(&tb).map_err(err(&tb))?;
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_owned()).unwrap_or_else(|_| "localhost".into());
        let events_path = tb.join(format!("events.out.tfevents.{}.{host}.{}.{stem}", now_s() as u64, std::process::id()));
        let mut events = BufWriter::new(File::create(&events_path).map_err(err(&events_path))?);
        let header = Event { wall_time: now_s(), step: 0, file_version: Some("brain.Event:2".into()), summary: None };
        record(&mut events, &header.encode_to_vec()).map_err(err(&events_path))?;
        Ok(Self { names: names.to_vec(), csv, events, dir: dir.to_path_buf() })
    }

    /// One row: `values` in the order of the names given at creation.
    pub fn write(&mut self, env_step: u64, values: &[f64]) -> Result<(), MetricsError> {
        let err = |source| MetricsError { path: self.dir.clone(), source };
        let wall = now_s();
        let row: Vec<String> = values.iter().map(|v| v.to_string()).collect();
        writeln!(self.csv, "{wall:.3},{env_step},{}", row.join(",")).map_err(err)?;
        let value = self.names.iter().zip(values).map(|(n, &v)| SummaryValue { tag: (*n).to_owned(), simple_value: Some(v as f32) }).collect();
        let event = Event { wall_time: wall, step: env_step as i64, file_version: None, summary: Some(Summary { value }) };
        record(&mut self.events, &event.encode_to_vec()).map_err(err)?;
        self.csv.flush().map_err(err)?;
        self.events.flush().map_err(err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Read the TFRecords back, checking both CRCs of each.
    fn read_records(bytes: &[u8]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        let mut at = 0;
        while at < bytes.len() {
            let len_bytes = &bytes[at..at + 8];
            let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
            assert_eq!(u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4")), masked_crc(len_bytes));
            let data = &bytes[at + 12..at + 12 + len];
            assert_eq!(u32::from_le_bytes(bytes[at + 12 + len..at + 16 + len].try_into().expect("4")), masked_crc(data));
            out.push(data.to_vec());
            at += 16 + len;
        }
        out
    }

    #[test]
    fn crc_matches_the_crc32c_check_value() {
        // CRC-32C("123456789") = 0xE3069283 (RFC 3720's check value).
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
    }

    #[test]
    fn csv_and_event_file_carry_the_same_scalars() {
        let dir = std::env::temp_dir().join(format!("glidepath-metrics-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let mut w = MetricsWriter::create(&dir, &["mean_return", "at_target_rate"]).expect("writer");
        // A second writer of the same process beside it keeps to its own files.
        let mut evaluations = MetricsWriter::create_named(&dir, "evaluations", &["eval/mean_reward"]).expect("writer");
        w.write(1000, &[-850.5, 0.25]).expect("row");
        evaluations.write(1500, &[3.5]).expect("row");
        w.write(2000, &[-700.0, 0.5]).expect("row");
        drop((w, evaluations));
        let eval_csv = std::fs::read_to_string(dir.join("evaluations.csv")).expect("csv");
        assert!(eval_csv.starts_with("wall_time_s,env_step,eval/mean_reward\n") && eval_csv.trim_end().ends_with(",1500,3.5"), "{eval_csv}");
        let csv = std::fs::read_to_string(dir.join("metrics.csv")).expect("csv");
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "wall_time_s,env_step,mean_return,at_target_rate");
        assert!(lines[2].ends_with(",2000,-700,0.5"), "{}", lines[2]);
        let files: Vec<PathBuf> = std::fs::read_dir(dir.join("tensorboard")).expect("tb").map(|e| e.expect("entry").path()).collect();
        assert_eq!(files.len(), 2, "{files:?}");
        let tb = files.iter().find(|p| p.to_string_lossy().ends_with(".metrics")).expect("the metrics' event file").clone();
        let records = read_records(&std::fs::read(tb).expect("events"));
        assert_eq!(records.len(), 3);
        assert_eq!(Event::decode(records[0].as_slice()).expect("header").file_version.as_deref(), Some("brain.Event:2"));
        let e = Event::decode(records[2].as_slice()).expect("event");
        assert_eq!(e.step, 2000);
        let v = e.summary.expect("summary").value;
        assert_eq!((v[0].tag.as_str(), v[0].simple_value), ("mean_return", Some(-700.0)));
        assert_eq!((v[1].tag.as_str(), v[1].simple_value), ("at_target_rate", Some(0.5)));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
