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

/// A file under deploy/, found from the package directory cargo gives the test when it
/// runs it (not when it built it: a build cache shared between checkouts keeps a test
/// binary whose sources did not change, with the old checkout's path).
fn deploy_file(name: &str) -> String {
    let package = std::env::var("CARGO_MANIFEST_DIR").expect("cargo test sets CARGO_MANIFEST_DIR");
    format!("{package}/../deploy/{name}")
}

/// Router mode (several hosts): a router opened from deploy/zenohd.json5 — only its
/// listening address moved to a free loopback port — relays between client senders and a
/// client receiver, losing nothing.
#[test]
fn zenoh_through_the_deploy_router_config() {
    use zenoh::Wait;
    let port = free_port();
    let path = deploy_file("zenohd.json5");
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

/// A certificate authority and certificates it signs, in one directory (what deploy/tls.md
/// makes with openssl).
struct Pki {
    dir: std::path::PathBuf,
    issuer: rcgen::Issuer<'static, rcgen::KeyPair>,
}

impl Pki {
    fn new(dir: &std::path::Path) -> Self {
        std::fs::create_dir_all(dir).expect("pki dir");
        let key = rcgen::KeyPair::generate().expect("CA key");
        let mut params = rcgen::CertificateParams::new(Vec::<String>::new()).expect("CA params");
        params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
        params.distinguished_name.push(rcgen::DnType::CommonName, "Glidepath test CA");
        std::fs::write(dir.join("ca.pem"), params.self_signed(&key).expect("CA certificate").pem()).expect("write");
        Self { dir: dir.to_path_buf(), issuer: rcgen::Issuer::new(params, key) }
    }

    /// `NAME.pem` and `NAME.key`: a certificate for `localhost` whose subject's common
    /// name — what zenoh's access control matches — is `common_name`.
    fn issue(&self, name: &str, common_name: &str) {
        let key = rcgen::KeyPair::generate().expect("key");
        let mut params = rcgen::CertificateParams::new(vec!["localhost".to_owned()]).expect("params");
        params.distinguished_name.push(rcgen::DnType::CommonName, common_name);
        std::fs::write(self.dir.join(format!("{name}.pem")), params.signed_by(&key, &self.issuer).expect("certificate").pem()).expect("write");
        std::fs::write(self.dir.join(format!("{name}.key")), key.serialize_pem()).expect("write");
    }

    /// deploy/zenoh/FILE with its certificate paths moved here (and `renames` applied).
    fn deployed(&self, file: &str, renames: &[(&str, &str)]) -> std::path::PathBuf {
        let path = deploy_file(&format!("zenoh/{file}"));
        let mut text = std::fs::read_to_string(&path).expect("a deploy file").replace("/etc/glidepath/zenoh/", &format!("{}/", self.dir.display()));
        for (from, to) in renames {
            text = text.replace(from, to);
        }
        let out = self.dir.join(format!("{}-{file}", renames.len()));
        std::fs::write(&out, text).expect("write");
        out
    }
}

/// Several hosts, secured: a router opened from deploy/zenoh/zenohd-tls.json5 (TLS,
/// client certificates, access control by common name) with the replay and the actors
/// as clients using deploy/zenoh/replay-tls.json5 and actor-tls.json5 — only the
/// certificate paths and the port changed. Actors' frames arrive; a client whose
/// certificate the same authority signed for another name is allowed nothing (it never
/// sees the replay subscribe, so its send finds no receiver), and a plain-TCP client
/// cannot connect at all.
#[test]
fn zenoh_over_tls_with_access_control_through_the_deploy_router() {
    use zenoh::Wait;
    let pki = Pki::new(&std::env::temp_dir().join(format!("glidepath-zenoh-tls-{}", std::process::id())));
    for (name, cn) in [("zenohd", "glidepath-zenohd"), ("replay", "glidepath-replay"), ("actor", "glidepath-actor"), ("stranger", "someone-else")] {
        pki.issue(name, cn);
    }
    let port = free_port();
    let mut config = zenoh::Config::from_file(pki.deployed("zenohd-tls.json5", &[])).expect("deploy/zenoh/zenohd-tls.json5 is a valid zenoh configuration");
    config.insert_json5("listen/endpoints", &format!("[\"tls/localhost:{port}\"]")).expect("endpoint");
    let _router = zenoh::open(config).wait().expect("router opens");
    let client = |config_file, endpoint: String| TransportConfig::Zenoh(ZenohConfig { endpoint, router: true, send_timeout_ms: 3000, config_file: Some(config_file), ..ZenohConfig::default() });
    let tls = format!("tls/localhost:{port}");
    let job = job("tls");
    let mut rx = client(pki.deployed("replay-tls.json5", &[]), tls.clone()).receiver(&job).expect("the replay connects");
    let mut tx = client(pki.deployed("actor-tls.json5", &[]), tls.clone()).sender(&job).expect("an actor connects");
    for i in 0..50 {
        tx.send(&frame(0, i, 2000)).expect("an actor's send");
    }
    assert_eq!(collect(rx.as_mut(), 50, Duration::from_secs(10)).len(), 50, "the actor's frames arrive");
    let mut stranger = client(pki.deployed("actor-tls.json5", &[("actor.pem", "stranger.pem"), ("actor.key", "stranger.key")]), tls).sender(&job).expect("TLS itself accepts the stranger's certificate");
    let err = stranger.send(&frame(1, 0, 100)).expect_err("access control hides the replay from the stranger");
    assert!(matches!(err, TransportError::NoReceiver { .. }), "{err}");
    assert_eq!(collect(rx.as_mut(), 1, Duration::from_secs(1)).len(), 0, "nothing of the stranger's arrives");
    let plain = client(pki.deployed("actor-tls.json5", &[]), format!("tcp/localhost:{port}"));
    assert!(plain.sender(&job).and_then(|mut s| s.send(&frame(2, 0, 100))).is_err(), "a plain-TCP client reaches nothing");
    let _ = std::fs::remove_dir_all(&pki.dir);
}
