//! Frames over iceoryx2 shared memory, for processes on one host. A frame is copied once,
//! into a loaned shared-memory slice; the receiver reads it in place. After each frame
//! the sender notifies an event service, so the receiver sleeps in `timed_wait` instead
//! of polling (a polling receiver starves the senders on 2 cores).
//!
//! Every process opens the services with the same settings ([`Iceoryx2Config`]): iceoryx2
//! fixes them when the first process creates the service.

use std::time::{Duration, Instant};

use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::ipc_threadsafe;
use serde::{Deserialize, Serialize};

use super::{FrameReceiver, FrameSender, TransportError, check_job_name};

const NAME: &str = "iceoryx2";
type Service = ipc_threadsafe::Service;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Iceoryx2Config {
    /// Most sender processes of one job.
    pub max_senders: usize,
    /// Frames the receiver queues before senders wait.
    pub receive_queue: usize,
    /// Shared memory first reserved per sender for one frame; grows (by powers of two)
    /// when a larger frame is sent.
    pub initial_frame_bytes: usize,
    /// How long a sender waits for a receiver to exist, or for a full one to take a frame,
    /// before the send fails (a dead or stopped receiver must not block actors forever).
    pub send_timeout_ms: u64,
}

impl Default for Iceoryx2Config {
    fn default() -> Self {
        Self { max_senders: 64, receive_queue: 64, initial_frame_bytes: 64 << 10, send_timeout_ms: 2000 }
    }
}

fn setup(what: &'static str) -> impl FnOnce(String) -> TransportError {
    move |detail| TransportError::Setup { transport: NAME, what, detail }
}

fn node() -> Result<Node<Service>, TransportError> {
    // Signals stay with the application: the coordinator handles Ctrl-C itself.
    NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<Service>().map_err(|e| setup("creating a node")(format!("{e:?}")))
}

fn service_name(job: &str, suffix: &str) -> Result<ServiceName, TransportError> {
    let name = format!("glidepath/{job}/{suffix}");
    ServiceName::new(&name).map_err(|e| setup("service name")(format!("{name}: {e:?}")))
}

struct Services {
    frames: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, [u8], ()>,
    ready: iceoryx2::service::port_factory::event::PortFactory<Service>,
}

fn services(node: &Node<Service>, c: &Iceoryx2Config, job: &str) -> Result<Services, TransportError> {
    check_job_name(NAME, job)?;
    let frames = node
        .service_builder(&service_name(job, "frames")?)
        .publish_subscribe::<[u8]>()
        .max_publishers(c.max_senders)
        .max_subscribers(2)
        .subscriber_max_buffer_size(c.receive_queue)
        .history_size(0)
        // Full queues push back on senders instead of overwriting unread frames.
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(|e| setup("opening the frame service")(format!("{e:?}")))?;
    let ready = node
        .service_builder(&service_name(job, "frames-ready")?)
        .event()
        .max_notifiers(c.max_senders)
        .max_listeners(2)
        .open_or_create()
        .map_err(|e| setup("opening the event service")(format!("{e:?}")))?;
    Ok(Services { frames, ready })
}

pub struct Iceoryx2Sender {
    publisher: iceoryx2::port::publisher::Publisher<Service, [u8], ()>,
    notifier: iceoryx2::port::notifier::Notifier<Service>,
    send_timeout: Duration,
    _services: Services,
    _node: Node<Service>,
}

impl Iceoryx2Sender {
    pub fn open(c: &Iceoryx2Config, job: &str) -> Result<Self, TransportError> {
        let node = node()?;
        let services = services(&node, c, job)?;
        let timeout = Duration::from_millis(c.send_timeout_ms);
        let publisher = services
            .frames
            .publisher_builder()
            .initial_max_slice_len(c.initial_frame_bytes)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if info.elapsed_time < timeout { BackpressureAction::Retry } else { BackpressureAction::DiscardDataAndFail }
            })
            .create()
            .map_err(|e| setup("creating the publisher")(format!("{e:?}")))?;
        let notifier = services.ready.notifier_builder().create().map_err(|e| setup("creating the notifier")(format!("{e:?}")))?;
        Ok(Self { publisher, notifier, send_timeout: timeout, _services: services, _node: node })
    }
}

impl FrameSender for Iceoryx2Sender {
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        let fail = |detail: String| TransportError::Send { transport: NAME, bytes: frame.len(), detail };
        // A sample sent before the publisher is connected to the receiver reaches no one
        // (`send` returns 0 deliveries): send again until it is delivered or time is up.
        let started = Instant::now();
        loop {
            let sample = self.publisher.loan_slice_uninit(frame.len()).map_err(|e| fail(format!("loaning shared memory: {e:?}")))?;
            let delivered = sample.write_from_slice(frame).send().map_err(|e| fail(format!("{e:?}")))?;
            if delivered > 0 {
                break;
            }
            if started.elapsed() >= self.send_timeout {
                return Err(TransportError::NoReceiver { transport: NAME, waited_ms: started.elapsed().as_millis() as u64 });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.notifier.notify().map_err(|e| fail(format!("notifying: {e:?}")))?;
        Ok(())
    }
}

pub struct Iceoryx2Receiver {
    subscriber: iceoryx2::port::subscriber::Subscriber<Service, [u8], ()>,
    listener: iceoryx2::port::listener::Listener<Service>,
    last_cleanup: Instant,
    _services: Services,
    node: Node<Service>,
}

impl Iceoryx2Receiver {
    pub fn open(c: &Iceoryx2Config, job: &str) -> Result<Self, TransportError> {
        let node = node()?;
        // A receiver that died (SIGKILL) before this one, a replay the coordinator now
        // restarts, left its subscriber registered: reclaim it, so its slot is free and
        // senders stop waiting on its full queue.
        node.try_cleanup_dead_nodes();
        let services = services(&node, c, job)?;
        let subscriber = services.frames.subscriber_builder().buffer_size(c.receive_queue).create().map_err(|e| setup("creating the subscriber")(format!("{e:?}")))?;
        let listener = services.ready.listener_builder().create().map_err(|e| setup("creating the listener")(format!("{e:?}")))?;
        Ok(Self { subscriber, listener, last_cleanup: Instant::now(), _services: services, node })
    }

    fn drain(&mut self, on_frame: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError> {
        let mut n = 0;
        while let Some(sample) = self.subscriber.receive().map_err(|e| TransportError::Receive { transport: NAME, detail: format!("{e:?}") })? {
            on_frame(sample.payload());
            n += 1;
        }
        Ok(n)
    }
}

impl FrameReceiver for Iceoryx2Receiver {
    fn receive(&mut self, timeout: Duration, on_frame: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError> {
        let n = self.drain(on_frame)?;
        if n > 0 {
            return Ok(n);
        }
        // Senders killed with SIGKILL leave their ports registered; reclaim them now and
        // then so their shared memory and queue slots come back.
        if self.last_cleanup.elapsed() > Duration::from_secs(1) {
            self.node.try_cleanup_dead_nodes();
            self.last_cleanup = Instant::now();
        }
        let waited = if timeout.is_zero() { self.listener.try_wait(|_| {}) } else { self.listener.timed_wait(|_| {}, timeout) };
        waited.map_err(|e| TransportError::Receive { transport: NAME, detail: format!("{e:?}") })?;
        self.drain(on_frame)
    }
}
