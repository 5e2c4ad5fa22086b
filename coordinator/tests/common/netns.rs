//! Test hosts of our own: network namespaces joined by veth pairs on a bridge
//! (10.77.N.0/24; the coordinator's namespace holds the bridge at .1), and links made long
//! by `coordinator relay` inside an actor's namespace. Needs root and iproute2.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// The namespaces and links of one test; removed on drop.
pub struct Hosts {
    pub coordinator: String,
    pub actors: Vec<String>,
    subnet: u32,
}

impl Hosts {
    pub fn create(n_actors: usize) -> Option<Self> {
        let pid = std::process::id();
        let subnet = 1 + pid % 250;
        let hosts = Self { coordinator: format!("gpc{pid}"), actors: (0..n_actors).map(|i| format!("gpa{pid}x{i}")).collect(), subnet };
        let c = hosts.coordinator.clone();
        let net = format!("10.77.{subnet}");
        let mut ok = ip(&["netns", "add", &c])
            && ip(&["-n", &c, "link", "set", "lo", "up"])
            && ip(&["-n", &c, "link", "add", "br0", "type", "bridge"])
            && ip(&["-n", &c, "addr", "add", &format!("{net}.1/24"), "dev", "br0"])
            && ip(&["-n", &c, "link", "set", "br0", "up"]);
        for (i, a) in hosts.actors.iter().enumerate() {
            let (outer, inner) = (format!("gpv{pid}x{i}"), format!("gpw{pid}x{i}"));
            ok = ok
                && ip(&["netns", "add", a])
                && ip(&["-n", a, "link", "set", "lo", "up"])
                && ip(&["link", "add", &outer, "netns", &c, "type", "veth", "peer", "name", &inner, "netns", a])
                && ip(&["-n", &c, "link", "set", &outer, "master", "br0"])
                && ip(&["-n", &c, "link", "set", &outer, "up"])
                && ip(&["-n", a, "addr", "add", &format!("{net}.{}/24", i + 2), "dev", &inner])
                && ip(&["-n", a, "link", "set", &inner, "up"]);
        }
        ok.then_some(hosts)
    }

    pub fn coordinator_ip(&self) -> String {
        format!("10.77.{}.1", self.subnet)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in self.actors.iter().chain(std::iter::once(&self.coordinator)) {
            ip(&["netns", "del", ns]);
        }
    }
}

pub fn in_ns(ns: &str, program: &str) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, program]);
    c
}

pub fn wait(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    None
}

/// A relay in `ns` that holds every byte `delay_ms` ± `jitter_ms` each way (what `tc
/// netem delay` would add on the link; this kernel has no netem), listening on the
/// namespace's loopback; `None` with its output if it did not start.
pub fn delayed_link(ns: &str, listen: u16, to: &str, delay_ms: u32, seed: u32) -> Result<Child, String> {
    let mut relay = in_ns(ns, env!("CARGO_BIN_EXE_coordinator"))
        .args(["relay", "--listen", &format!("127.0.0.1:{listen}"), "--to", to, "--delay-ms", &delay_ms.to_string(), "--jitter-ms", &(delay_ms / 6).to_string(), "--seed", &seed.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    let mut line = String::new();
    let stderr = relay.stderr.take().ok_or("no stderr")?;
    std::io::BufRead::read_line(&mut std::io::BufReader::new(stderr), &mut line).map_err(|e| e.to_string())?;
    if line.starts_with("relaying") { Ok(relay) } else { Err(line) }
}

