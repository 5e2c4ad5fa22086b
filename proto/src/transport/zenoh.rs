//! Frames over eclipse zenoh (TCP, or TLS with a zenoh configuration file). Defaults are
//! safe on a shared network: multicast scouting off, and only the endpoints given are
//! listened on or connected to. TLS certificates, mutual authentication and access
//! control come from a zenoh configuration file (`config_file`; deploy/zenoh/).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::sample::Sample;

use super::{FrameReceiver, FrameSender, TransportError, check_job_name};

const NAME: &str = "zenoh";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Peer mode: where the receiver listens and senders connect. Router mode: the
    /// `zenohd` every process connects to. A zenoh locator, e.g. `tcp/127.0.0.1:7447`.
    pub endpoint: String,
    /// Connect everyone as clients of a `zenohd` router at `endpoint` (several hosts).
    pub router: bool,
    /// Frames the receiver queues before zenoh pushes back on senders.
    pub receive_queue: usize,
    /// How long a send waits for a receiver to exist before it fails: zenoh drops
    /// publications nobody subscribes to.
    pub send_timeout_ms: u64,
    /// A zenoh configuration file (JSON5) each session starts from: TLS certificates
    /// (`transport/link/tls`), access control (`access_control`), user/password
    /// authentication. `endpoint`, `router` and the scouting setting above override its
    /// mode, endpoints and scouting. Each host has its own (its own certificate); an
    /// actor on another host names its file with `actor --zenoh-config`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub config_file: Option<PathBuf>,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self { endpoint: "tcp/127.0.0.1:7447".into(), router: false, receive_queue: 256, send_timeout_ms: 5000, config_file: None }
    }
}

fn key(job: &str) -> String {
    format!("glidepath/{job}/frames")
}

fn setup(what: &'static str) -> impl FnOnce(zenoh::Error) -> TransportError {
    move |e| TransportError::Setup { transport: NAME, what, detail: e.to_string() }
}

fn session(c: &ZenohConfig, listen: bool) -> Result<zenoh::Session, TransportError> {
    let mut config = match &c.config_file {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| TransportError::Setup { transport: NAME, what: "reading the zenoh configuration file", detail: format!("{}: {e}", path.display()) })?,
        None => zenoh::Config::default(),
    };
    let endpoints = serde_json::to_string(&[&c.endpoint]).map_err(|e| TransportError::Setup { transport: NAME, what: "endpoint", detail: e.to_string() })?;
    let settings: [(&str, String); 4] = if c.router {
        [("mode", "\"client\"".into()), ("connect/endpoints", endpoints), ("listen/endpoints", "[]".into()), ("scouting/multicast/enabled", "false".into())]
    } else if listen {
        [("mode", "\"peer\"".into()), ("listen/endpoints", endpoints), ("connect/endpoints", "[]".into()), ("scouting/multicast/enabled", "false".into())]
    } else {
        [("mode", "\"peer\"".into()), ("connect/endpoints", endpoints), ("listen/endpoints", "[]".into()), ("scouting/multicast/enabled", "false".into())]
    };
    for (k, v) in settings {
        config.insert_json5(k, &v).map_err(setup("configuration"))?;
    }
    zenoh::open(config).wait().map_err(setup("opening a session"))
}

pub struct ZenohSender {
    publisher: Publisher<'static>,
    /// Whether some subscriber matches, kept current by a background matching listener.
    matched: Arc<AtomicBool>,
    send_timeout: Duration,
    // Declared after the publisher so it is dropped last.
    _session: zenoh::Session,
}

impl ZenohSender {
    pub fn open(c: &ZenohConfig, job: &str) -> Result<Self, TransportError> {
        check_job_name(NAME, job)?;
        let session = session(c, false)?;
        let publisher = session
            .declare_publisher(key(job))
            .congestion_control(CongestionControl::Block)
            .reliability(Reliability::Reliable)
            .wait()
            .map_err(setup("declaring the publisher"))?;
        let matched = Arc::new(AtomicBool::new(false));
        let flag = matched.clone();
        publisher
            .matching_listener()
            .callback(move |status| flag.store(status.matching(), Ordering::Release))
            .background()
            .wait()
            .map_err(setup("declaring the matching listener"))?;
        Ok(Self { publisher, matched, send_timeout: Duration::from_millis(c.send_timeout_ms), _session: session })
    }
}

impl FrameSender for ZenohSender {
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        let started = Instant::now();
        while !self.matched.load(Ordering::Acquire) {
            if started.elapsed() >= self.send_timeout {
                return Err(TransportError::NoReceiver { transport: NAME, waited_ms: started.elapsed().as_millis() as u64 });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.publisher.put(frame.to_vec()).wait().map_err(|e| TransportError::Send { transport: NAME, bytes: frame.len(), detail: e.to_string() })
    }
}

pub struct ZenohReceiver {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    _session: zenoh::Session,
}

impl ZenohReceiver {
    pub fn open(c: &ZenohConfig, job: &str) -> Result<Self, TransportError> {
        check_job_name(NAME, job)?;
        let session = session(c, true)?;
        let subscriber = session
            .declare_subscriber(key(job))
            .with(zenoh::handlers::FifoChannel::new(c.receive_queue.max(1)))
            .wait()
            .map_err(setup("declaring the subscriber"))?;
        Ok(Self { subscriber, _session: session })
    }
}

impl FrameReceiver for ZenohReceiver {
    fn receive(&mut self, timeout: Duration, on_frame: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError> {
        let err = |e: zenoh::Error| TransportError::Receive { transport: NAME, detail: e.to_string() };
        let Some(first) = self.subscriber.recv_timeout(timeout).map_err(err)? else {
            return Ok(0);
        };
        on_frame(&first.payload().to_bytes());
        let mut n = 1;
        while let Some(sample) = self.subscriber.try_recv().map_err(err)? {
            on_frame(&sample.payload().to_bytes());
            n += 1;
        }
        Ok(n)
    }
}
