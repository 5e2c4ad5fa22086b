//! The transition transport: one interface, [`FrameSender`] / [`FrameReceiver`], with two
//! implementations between processes, chosen by [`TransportConfig`]:
//!
//! - [`zenoh`](self::zenoh): TCP between hosts (peer mode, the receiver listens and senders
//!   connect; or everyone a client of a `zenohd` router). Lossless: publishers use
//!   `CongestionControl::Block`, so a slow receiver slows senders instead of losing data.
//! - [`iceoryx2`](self::iceoryx2): zero-copy shared memory between processes of one host,
//!   with one event notification per frame so the receiver sleeps instead of polling.
//!
//! and [`in_process`](self::in_process) between threads, for the serial runner.
//!
//! Frames are opaque bytes here ([`crate::wire`] encodes and validates them). Many senders
//! feed one receiver (the replay service); order is kept per sender.

pub mod iceoryx2;
pub mod in_process;
pub mod zenoh;

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Which transport a job uses; every process of the job gets the same value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TransportConfig {
    Zenoh(self::zenoh::ZenohConfig),
    Iceoryx2(self::iceoryx2::Iceoryx2Config),
}

impl TransportConfig {
    /// A sender of frames for `job`.
    pub fn sender(&self, job: &str) -> Result<Box<dyn FrameSender>, TransportError> {
        Ok(match self {
            TransportConfig::Zenoh(c) => Box::new(self::zenoh::ZenohSender::open(c, job)?),
            TransportConfig::Iceoryx2(c) => Box::new(self::iceoryx2::Iceoryx2Sender::open(c, job)?),
        })
    }

    /// The receiver of all frames of `job` (one per job: the replay service).
    pub fn receiver(&self, job: &str) -> Result<Box<dyn FrameReceiver>, TransportError> {
        Ok(match self {
            TransportConfig::Zenoh(c) => Box::new(self::zenoh::ZenohReceiver::open(c, job)?),
            TransportConfig::Iceoryx2(c) => Box::new(self::iceoryx2::Iceoryx2Receiver::open(c, job)?),
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            TransportConfig::Zenoh(_) => "zenoh",
            TransportConfig::Iceoryx2(_) => "iceoryx2",
        }
    }
}

/// Sends frames to the job's receiver, in order.
pub trait FrameSender: Send {
    /// Send one frame; blocks while the receiver is backed up or not yet there (bounded:
    /// see each implementation) rather than dropping it silently.
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError>;
}

/// Receives the frames of every sender of the job.
pub trait FrameReceiver: Send {
    /// Wait up to `timeout` for frames; hand each one that arrived to `on_frame`, and
    /// return how many there were (0 on timeout).
    fn receive(&mut self, timeout: Duration, on_frame: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError>;
}

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("{transport}: {what}: {detail}")]
    Setup { transport: &'static str, what: &'static str, detail: String },
    #[error("{transport}: sending a frame of {bytes} bytes failed: {detail}")]
    Send { transport: &'static str, bytes: usize, detail: String },
    #[error("{transport}: receiving failed: {detail}")]
    Receive { transport: &'static str, detail: String },
    #[error("{transport}: no receiver for the job's frames after waiting {waited_ms} ms (is the replay service running?)")]
    NoReceiver { transport: &'static str, waited_ms: u64 },
    #[error("{transport}: frame of {bytes} bytes exceeds the transport's limit of {limit}")]
    TooLarge { transport: &'static str, bytes: usize, limit: usize },
    #[error("{transport}: invalid job name {job:?}: {detail}")]
    JobName { transport: &'static str, job: String, detail: String },
}

/// Job names become key expressions and shared-memory service names: keep them to
/// characters both accept.
pub(crate) fn check_job_name(transport: &'static str, job: &str) -> Result<(), TransportError> {
    let ok = !job.is_empty() && job.len() <= 64 && job.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(TransportError::JobName { transport, job: job.into(), detail: "use 1-64 characters of A-Z a-z 0-9 - _".into() })
    }
}
