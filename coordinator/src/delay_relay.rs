//! A TCP relay that holds every byte for a delay with jitter before passing it on, in
//! order: the link latency `tc qdisc … netem delay 60ms 10ms` would add, in user space,
//! for kernels without netem (this workstation's: `tc qdisc add dev … netem` answers
//! "Specified qdisc kind is unknown"). Put between an actor and the coordinator or the
//! zenoh router, it makes their link a long, jittery one.
//!
//! Each direction of each connection is a reader and a writer thread: the reader stamps
//! every chunk it reads with a release time — now + delay + a Gaussian jitter draw, never
//! earlier than the previous chunk's (TCP delivers in order; netem's reordering of
//! packets is undone by TCP's receiver anyway) — and the writer sends each chunk at its
//! time. A closed side closes the other once what it sent has been delivered.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

#[derive(Debug, thiserror::Error)]
pub enum RelayError {
    #[error("listening on {addr}: {source}")]
    Listen { addr: SocketAddr, source: std::io::Error },
    #[error("the jitter ({jitter_ms} ms) must be finite and ≥ 0, the delay ({delay_ms} ms) too")]
    Timing { delay_ms: f64, jitter_ms: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct RelayConfig {
    pub listen: SocketAddr,
    pub forward: SocketAddr,
    /// The one-way delay added to each direction, ms.
    pub delay_ms: f64,
    /// The standard deviation of the delay, ms (netem's jitter).
    pub jitter_ms: f64,
    pub seed: u64,
}

/// A running relay; stopped when dropped.
pub struct DelayRelay {
    local: SocketAddr,
    stop: Arc<AtomicBool>,
    relayed: Arc<AtomicU64>,
}

impl DelayRelay {
    pub fn spawn(config: RelayConfig) -> Result<Self, RelayError> {
        if !(config.delay_ms.is_finite() && config.delay_ms >= 0.0 && config.jitter_ms.is_finite() && config.jitter_ms >= 0.0) {
            return Err(RelayError::Timing { delay_ms: config.delay_ms, jitter_ms: config.jitter_ms });
        }
        let listener = TcpListener::bind(config.listen).map_err(|source| RelayError::Listen { addr: config.listen, source })?;
        let local = listener.local_addr().map_err(|source| RelayError::Listen { addr: config.listen, source })?;
        listener.set_nonblocking(true).map_err(|source| RelayError::Listen { addr: config.listen, source })?;
        let stop = Arc::new(AtomicBool::new(false));
        let relayed = Arc::new(AtomicU64::new(0));
        let (stop_accept, count) = (stop.clone(), relayed.clone());
        std::thread::spawn(move || {
            let mut connection = 0u64;
            while !stop_accept.load(Ordering::Relaxed) {
                match listener.accept() {
                    Ok((inbound, _)) => {
                        connection += 1;
                        let Ok(outbound) = TcpStream::connect(config.forward) else {
                            let _ = inbound.shutdown(Shutdown::Both);
                            continue;
                        };
                        let _ = inbound.set_nonblocking(false);
                        for (from, to, stream) in [(&inbound, &outbound, 0u64), (&outbound, &inbound, 1)] {
                            let (Ok(from), Ok(to)) = (from.try_clone(), to.try_clone()) else { continue };
                            let rng = ChaCha8Rng::seed_from_u64(config.seed ^ (connection << 1 | stream));
                            pump(from, to, config.delay_ms, config.jitter_ms, rng, stop_accept.clone(), count.clone());
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        });
        Ok(Self { local, stop, relayed })
    }

    /// Where clients connect.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Bytes delivered so far, both directions.
    pub fn relayed_bytes(&self) -> u64 {
        self.relayed.load(Ordering::Relaxed)
    }

}

impl Drop for DelayRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// One direction: a reader stamping chunks, a writer releasing them at their time.
fn pump(mut from: TcpStream, mut to: TcpStream, delay_ms: f64, jitter_ms: f64, mut rng: ChaCha8Rng, stop: Arc<AtomicBool>, count: Arc<AtomicU64>) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    let jitter = Normal::new(0.0, jitter_ms.max(1e-9)).ok();
    std::thread::spawn(move || {
        let mut last = Instant::now();
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    let extra = jitter.as_ref().map_or(0.0, |j| j.sample(&mut rng));
                    let wait = Duration::from_secs_f64(((delay_ms + extra).max(0.0)) / 1000.0);
                    let release = (Instant::now() + wait).max(last);
                    last = release;
                    if tx.send((release, buf[..n].to_vec())).is_err() {
                        break;
                    }
                }
            }
        }
    });
    std::thread::spawn(move || {
        for (release, bytes) in rx {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let now = Instant::now();
            if release > now {
                std::thread::sleep(release - now);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
            count.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        }
        let _ = to.shutdown(Shutdown::Write);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An echo server on loopback; its address.
    fn echo() -> SocketAddr {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        std::thread::spawn(move || {
            for s in l.incoming().flatten() {
                std::thread::spawn(move || {
                    let mut r = s.try_clone().unwrap();
                    let mut w = s;
                    let _ = std::io::copy(&mut r, &mut w);
                });
            }
        });
        addr
    }

    fn relay(delay_ms: f64, jitter_ms: f64) -> DelayRelay {
        DelayRelay::spawn(RelayConfig { listen: "127.0.0.1:0".parse().unwrap(), forward: echo(), delay_ms, jitter_ms, seed: 1 }).unwrap()
    }

    #[test]
    fn a_round_trip_takes_the_delay_twice() {
        let r = relay(60.0, 0.0);
        let mut s = TcpStream::connect(r.local_addr()).unwrap();
        s.set_nodelay(true).unwrap();
        let mut back = [0u8; 4];
        let started = Instant::now();
        s.write_all(b"ping").unwrap();
        s.read_exact(&mut back).unwrap();
        let rtt = started.elapsed();
        assert_eq!(&back, b"ping");
        assert!(rtt >= Duration::from_millis(120) && rtt < Duration::from_millis(400), "{rtt:?}");
        // The writer counts after its write: the count may trail the echo a little.
        let deadline = Instant::now() + Duration::from_secs(2);
        while r.relayed_bytes() < 8 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(r.relayed_bytes(), 8);
    }

    #[test]
    fn jitter_spreads_the_delay_and_never_reorders_bytes() {
        let r = relay(20.0, 10.0);
        let s = TcpStream::connect(r.local_addr()).unwrap();
        s.set_nodelay(true).unwrap();
        let mut reader = s.try_clone().unwrap();
        let mut writer = s;
        let sent: Vec<u8> = (0..20_000u32).flat_map(|i| i.to_le_bytes()).collect();
        let to_send = sent.clone();
        let w = std::thread::spawn(move || {
            for chunk in to_send.chunks(400) {
                writer.write_all(chunk).unwrap();
                std::thread::sleep(Duration::from_micros(200));
            }
            writer.shutdown(Shutdown::Write).unwrap();
        });
        let mut got = Vec::new();
        reader.read_to_end(&mut got).unwrap();
        w.join().unwrap();
        assert_eq!(got, sent, "every byte, in order, through the jitter");
    }

    #[test]
    fn bad_timings_are_refused() {
        let bad = RelayConfig { listen: "127.0.0.1:0".parse().unwrap(), forward: "127.0.0.1:9".parse().unwrap(), delay_ms: 60.0, jitter_ms: -1.0, seed: 0 };
        assert!(matches!(DelayRelay::spawn(bad), Err(RelayError::Timing { .. })));
    }
}
