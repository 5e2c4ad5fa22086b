//! The same checks against both transports: many senders to one receiver, nothing lost,
//! order kept per sender, frames larger than the first shared-memory reservation, and a
//! clear error where no receiver exists.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use glidepath_proto::transport::iceoryx2::Iceoryx2Config;
use glidepath_proto::transport::zenoh::ZenohConfig;
use glidepath_proto::transport::{FrameReceiver, TransportConfig, TransportError};

/// A job name no other test (or earlier run) uses.
fn job(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!("t-{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free loopback port")
}

fn zenoh() -> TransportConfig {
    TransportConfig::Zenoh(ZenohConfig { endpoint: format!("tcp/127.0.0.1:{}", free_port()), send_timeout_ms: 1000, ..ZenohConfig::default() })
}

fn iceoryx2() -> TransportConfig {
    TransportConfig::Iceoryx2(Iceoryx2Config { send_timeout_ms: 1000, ..Iceoryx2Config::default() })
}

/// Frame `i` of sender `s`: its identity in the first 8 bytes, then filler bytes.
fn frame(s: u32, i: u32, len: usize) -> Vec<u8> {
    let mut f = vec![(i % 251) as u8; len.max(8)];
    f[..4].copy_from_slice(&s.to_le_bytes());
    f[4..8].copy_from_slice(&i.to_le_bytes());
    f
}

fn collect(rx: &mut dyn FrameReceiver, expected: usize, deadline: Duration) -> Vec<Vec<u8>> {
    let mut got = Vec::new();
    let start = Instant::now();
    while got.len() < expected && start.elapsed() < deadline {
        rx.receive(Duration::from_millis(100), &mut |f| got.push(f.to_vec())).expect("receive");
    }
    got
}

fn many_senders_lose_nothing_and_keep_order(t: TransportConfig) {
    let job = job(t.name());
    let mut rx = t.receiver(&job).expect("receiver");
    let (senders, frames) = (3u32, 400u32);
    let threads: Vec<_> = (0..senders)
        .map(|s| {
            let (t, job) = (t.clone(), job.clone());
            std::thread::spawn(move || {
                let mut tx = t.sender(&job).expect("sender");
                for i in 0..frames {
                    tx.send(&frame(s, i, 300 + (i as usize % 7) * 1000)).expect("send");
                }
                // Keep the sender alive until the receiver has drained its queue.
                std::thread::sleep(Duration::from_millis(500));
            })
        })
        .collect();
    let got = collect(rx.as_mut(), (senders * frames) as usize, Duration::from_secs(30));
    for th in threads {
        th.join().expect("sender thread");
    }
    assert_eq!(got.len(), (senders * frames) as usize, "{}: frames lost", t.name());
    let mut next: HashMap<u32, u32> = HashMap::new();
    for f in &got {
        let s = u32::from_le_bytes(f[..4].try_into().expect("4 bytes"));
        let i = u32::from_le_bytes(f[4..8].try_into().expect("4 bytes"));
        assert_eq!(i, *next.get(&s).unwrap_or(&0), "{}: sender {s} out of order", t.name());
        next.insert(s, i + 1);
        assert_eq!(f, &frame(s, i, f.len()), "{}: frame {s}/{i} corrupted", t.name());
    }
}

fn large_frames_arrive_intact(t: TransportConfig) {
    let job = job(t.name());
    let mut rx = t.receiver(&job).expect("receiver");
    let mut tx = t.sender(&job).expect("sender");
    // 1 MiB: above iceoryx2's initial 64 KiB reservation, so the sender's pool must grow.
    let big = frame(9, 1, 1 << 20);
    tx.send(&big).expect("send large");
    tx.send(&frame(9, 2, 16)).expect("send small");
    let got = collect(rx.as_mut(), 2, Duration::from_secs(10));
    assert_eq!(got, vec![big, frame(9, 2, 16)]);
}

fn no_receiver_is_a_clear_error(t: TransportConfig) {
    let mut tx = t.sender(&job(t.name())).expect("sender opens without a receiver");
    let err = tx.send(b"lost?").unwrap_err();
    assert!(matches!(err, TransportError::NoReceiver { .. }), "{}: {err}", t.name());
    assert!(err.to_string().contains("no receiver"), "{err}");
}

fn receive_times_out_empty(t: TransportConfig) {
    let mut rx = t.receiver(&job(t.name())).expect("receiver");
    let start = Instant::now();
    assert_eq!(rx.receive(Duration::ZERO, &mut |_| panic!("no frame was sent")).expect("receive"), 0);
    assert!(start.elapsed() < Duration::from_secs(1), "a zero timeout must not block");
    let start = Instant::now();
    assert_eq!(rx.receive(Duration::from_millis(50), &mut |_| panic!("no frame was sent")).expect("receive"), 0);
    assert!(start.elapsed() >= Duration::from_millis(40), "receive returned before its timeout");
}

#[test]
fn zenoh_many_senders_lose_nothing_and_keep_order() {
    many_senders_lose_nothing_and_keep_order(zenoh());
}

#[test]
fn iceoryx2_many_senders_lose_nothing_and_keep_order() {
    many_senders_lose_nothing_and_keep_order(iceoryx2());
}

#[test]
fn zenoh_large_frames_arrive_intact() {
    large_frames_arrive_intact(zenoh());
}

#[test]
fn iceoryx2_large_frames_arrive_intact() {
    large_frames_arrive_intact(iceoryx2());
}

#[test]
fn zenoh_without_receiver_is_a_clear_error() {
    no_receiver_is_a_clear_error(zenoh());
}

#[test]
fn iceoryx2_without_receiver_is_a_clear_error() {
    no_receiver_is_a_clear_error(iceoryx2());
}

#[test]
fn zenoh_receive_times_out_empty() {
    receive_times_out_empty(zenoh());
}

#[test]
fn iceoryx2_receive_times_out_empty() {
    receive_times_out_empty(iceoryx2());
}

#[test]
fn job_names_outside_the_safe_set_are_refused() {
    for t in [zenoh(), iceoryx2()] {
        let err = t.receiver("../etc").err().expect("refused");
        assert!(err.to_string().contains("invalid job name"), "{err}");
    }
}

/// Router mode (several hosts): a router opened from deploy/zenohd.json5 — only its
/// listening address moved to a free loopback port — relays between client senders and a
/// client receiver, losing nothing.
#[test]
fn zenoh_through_the_deploy_router_config() {
    use zenoh::Wait;
    let port = free_port();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/zenohd.json5");
    let mut config = zenoh::Config::from_file(path).expect("deploy/zenohd.json5 is a valid zenoh configuration");
    config.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).expect("endpoint");
    let _router = zenoh::open(config).wait().expect("router opens");
    let t = TransportConfig::Zenoh(ZenohConfig { endpoint: format!("tcp/127.0.0.1:{port}"), router: true, send_timeout_ms: 3000, ..ZenohConfig::default() });
    let job = job("router");
    let mut rx = t.receiver(&job).expect("receiver");
    let mut tx = t.sender(&job).expect("sender");
    for i in 0..200 {
        tx.send(&frame(0, i, 2000)).expect("send");
    }
    let got = collect(rx.as_mut(), 200, Duration::from_secs(10));
    assert_eq!(got.len(), 200);
    assert!(got.iter().enumerate().all(|(i, f)| f[4..8] == (i as u32).to_le_bytes()), "order kept");
}
