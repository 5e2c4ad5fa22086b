//! Transitions per second from an actor into the replay service, through each transport,
//! and the CPU that costs.
//!
//! For each transport and batch size (64, 256, 2048 transitions of the glide `Default`
//! task: 13-D observations, 2-D actions) two paths are timed in the same run:
//! - `service`: the actor side encodes each batch as a protobuf frame, the transport carries
//!   it, and the receiver validates it and inserts every transition into an off-policy
//!   `ReplayService` (what a job does);
//! - `bare`: the same bytes sent and received with no encoding, validation or storage (the
//!   transport's own ceiling, the peer the service is compared with).
//!
//! CPU is the process's user + system time (sender, receiver and the transports' own
//! threads) per transition, quoted as the share of one core that 100 k transitions/s cost.
//!
//! `cargo bench -p glidepath-replay --bench transport` (GLIDEPATH_BENCH_SECONDS, default 3,
//! per measurement; 3 measurements each, median reported).

use std::time::{Duration, Instant};

use glidepath_proto::transport::iceoryx2::Iceoryx2Config;
use glidepath_proto::transport::zenoh::ZenohConfig;
use glidepath_proto::transport::TransportConfig;
use glidepath_proto::v1::{TransitionBatch, frame::Body};
use glidepath_proto::wire::{self, Limits};
use glidepath_replay::{Ingested, ReplayService, Storage};

const OBS: usize = 13;
const ACT: usize = 2;

fn cpu_seconds() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a rusage into the pointer it is given.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

fn batch(len: usize, k: u64) -> TransitionBatch {
    let x = (k % 97) as f32 * 0.01;
    TransitionBatch {
        policy_version: k / 100,
        obs_dim: OBS as u32,
        act_dim: ACT as u32,
        len: len as u32,
        obs: vec![x; len * OBS],
        actions: vec![0.1; len * ACT],
        rewards: vec![-0.5; len],
        next_obs: vec![x + 0.001; len * OBS],
        terminated: vec![false; len],
        truncated: vec![false; len],
        ..TransitionBatch::default()
    }
}

struct Run {
    transitions_per_s: f64,
    cpu_per_100k: f64,
}

fn run(t: &TransportConfig, job: &str, len: usize, service: bool, seconds: f64) -> Run {
    let mut rx = t.receiver(job).expect("receiver");
    let mut replay = ReplayService::new(&Storage::OffPolicy { capacity: 1_000_000, priority: None, gamma: 0.99 }, OBS, ACT, Limits::default()).expect("replay");
    let (t2, job2) = (t.clone(), job.to_owned());
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let raw = wire::encode("bench/0/0", 0, 0, Body::Transitions(batch(len, 0)));
    let sender = std::thread::spawn(move || {
        let mut tx = t2.sender(&job2).expect("sender");
        let mut seq = 0u64;
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            if service {
                let frame = wire::encode("bench/0/0", seq, seq * len as u64, Body::Transitions(batch(len, seq)));
                tx.send(&frame).expect("send");
            } else {
                tx.send(&raw).expect("send");
            }
            seq += 1;
        }
        seq
    });
    let received = std::cell::Cell::new(0usize);
    let mut on_frame = |f: &[u8]| {
        if service {
            match replay.ingest(f) {
                Ingested::Transitions(n) => received.set(received.get() + n),
                other => panic!("bench frame refused: {other:?}"),
            }
        } else {
            received.set(received.get() + len);
        }
    };
    // Warm up (connections, first shared-memory growth), then measure.
    let warm = Instant::now();
    while warm.elapsed() < Duration::from_millis(300) {
        rx.receive(Duration::from_millis(50), &mut on_frame).expect("receive");
    }
    let (start, cpu0, n0) = (Instant::now(), cpu_seconds(), received.get());
    while start.elapsed().as_secs_f64() < seconds {
        rx.receive(Duration::from_millis(50), &mut on_frame).expect("receive");
    }
    let (wall, cpu, n) = (start.elapsed().as_secs_f64(), cpu_seconds() - cpu0, received.get() - n0);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    // Drain so a sender blocked on a full queue can see the stop flag.
    let drain = Instant::now();
    while !sender.is_finished() && drain.elapsed() < Duration::from_secs(10) {
        rx.receive(Duration::from_millis(20), &mut on_frame).expect("receive");
    }
    sender.join().expect("sender thread");
    Run { transitions_per_s: n as f64 / wall, cpu_per_100k: cpu / n as f64 * 1e5 }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let seconds: f64 = std::env::var("GLIDEPATH_BENCH_SECONDS").ok().and_then(|v| v.parse().ok()).unwrap_or(3.0);
    let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port");
    let transports = [
        TransportConfig::Zenoh(ZenohConfig { endpoint: format!("tcp/127.0.0.1:{port}"), ..ZenohConfig::default() }),
        TransportConfig::Iceoryx2(Iceoryx2Config::default()),
    ];
    println!("| transport | batch | service transitions/s | bare transitions/s | service / bare | service CPU at 100 k/s | bare CPU at 100 k/s |");
    println!("|---|---|---|---|---|---|---|");
    let mut k = 0;
    for t in &transports {
        for len in [64, 256, 2048] {
            let mut results = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
            for _ in 0..3 {
                for (slot, service) in [(0, true), (2, false)] {
                    k += 1;
                    let r = run(t, &format!("bench-{}-{k}", std::process::id()), len, service, seconds);
                    results[slot].push(r.transitions_per_s);
                    results[slot + 1].push(r.cpu_per_100k);
                }
            }
            let [s, sc, b, bc] = results.map(median);
            println!("| {} | {len} | {:.0} | {:.0} | {:.2} | {:.1} % | {:.1} % |", t.name(), s, b, s / b, sc * 100.0, bc * 100.0);
        }
    }
}
