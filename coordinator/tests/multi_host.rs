//! Across hosts: the coordinator (with its replay and learner) runs in one network
//! namespace, two actors in two others, joined by veth pairs on a bridge — test hosts of
//! our own, 10.77.N.0/24. The actors join with `actor --coordinator https://10.77.N.1:PORT
//! --tls-ca ca.pem` (gRPC over TLS, with the job's token), stream transitions over zenoh
//! (TCP) to the replay, and follow the learner's new checkpoints over gRPC. Skipped, with
//! a message, where namespaces cannot be made (needs root and `ip`).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use glidepath_proto::v1::JobStatus;
use prost::Message;

mod common;
use common::free_port;

fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// The namespaces and links of one test; removed on drop.
struct Hosts {
    coordinator: String,
    actors: Vec<String>,
    subnet: u32,
}

impl Hosts {
    fn create(n_actors: usize) -> Option<Self> {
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

    fn coordinator_ip(&self) -> String {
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

fn in_ns(ns: &str, program: &str) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, program]);
    c
}

fn wait(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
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

#[test]
fn actors_in_other_network_namespaces_join_stream_and_follow_checkpoints() {
    let Some(hosts) = Hosts::create(2) else {
        eprintln!("SKIPPED actors_in_other_network_namespaces_join_stream_and_follow_checkpoints: cannot create network namespaces here (needs root and iproute2)");
        return;
    };
    let host = hosts.coordinator_ip();
    let (grpc, replay, zenoh) = (free_port(), free_port(), free_port());
    let dir = std::env::temp_dir().join(format!("glidepath-multihost-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let config = format!(
        r#"
[job]
name = "multihost-{pid}"
total_steps = 3000

[grpc]
coordinator = "{host}:{grpc}"
replay = "127.0.0.1:{replay}"
token_file = "token"

[grpc.tls]
cert_file = "pki/coordinator.pem"
key_file = "pki/coordinator.key"
ca_file = "pki/ca.pem"
server_name = "{host}"

[transport]
kind = "zenoh"
endpoint = "tcp/{host}:{zenoh}"

[actors]
count = 0
envs_per_actor = 2
batch_len = 64

[env]
kind = "pendulum"

[algorithm]
kind = "td3"
preset = "pendulum"
publish_every = 50

[algorithm.set]
learning_starts = 300
buffer_size = 10000
actor_hidden = [128, 128]
critic_hidden = [128, 128]
"#,
        pid = std::process::id()
    );
    let cfg: PathBuf = dir.join("run.in.toml");
    let pki = common::test_pki(&dir.join("pki"), &[&host]);
    // A job reachable from other hosts needs a token: refused without one, before
    // anything starts.
    let open = dir.join("open.toml");
    std::fs::write(&open, config.replace("token_file = \"token\"\n", "")).expect("config");
    let refused = Command::new(env!("CARGO_BIN_EXE_coordinator")).args(["up", "--config"]).arg(&open).arg("--run-dir").arg(dir.join("open")).env_remove("GLIDEPATH_TOKEN").output().expect("up");
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && err.contains("GLIDEPATH_TOKEN") && !dir.join("open").exists(), "{err}");
    let token = dir.join("token");
    std::fs::write(&token, "multi-host-test-token\n").expect("token");
    std::fs::write(&cfg, config).expect("config");
    let run = dir.join("run");
    let mut up = in_ns(&hosts.coordinator, env!("CARGO_BIN_EXE_coordinator"))
        .args(["up", "--config"])
        .arg(&cfg)
        .arg("--run-dir")
        .arg(&run)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("coordinator up");
    let url = format!("https://{host}:{grpc}");
    let logs: Vec<PathBuf> = (0..2).map(|i| dir.join(format!("remote-actor-{i}.log"))).collect();
    let mut actors: Vec<Child> = hosts
        .actors
        .iter()
        .zip(&logs)
        .enumerate()
        .map(|(i, (ns, log))| {
            let out = std::fs::File::create(log).expect("log");
            // One actor reads the token from a file, the other from the environment.
            let mut actor = in_ns(ns, env!("CARGO_BIN_EXE_actor"));
            actor.args(["--coordinator", &url]).arg("--tls-ca").arg(&pki.ca).env_remove("GLIDEPATH_TOKEN");
            if i == 0 {
                actor.arg("--token-file").arg(&token);
            } else {
                actor.env("GLIDEPATH_TOKEN", "multi-host-test-token");
            }
            actor.stdout(Stdio::null()).stderr(out).spawn().expect("actor")
        })
        .collect();
    // An actor without the token is turned away, told why.
    let stranger = in_ns(&hosts.actors[0], env!("CARGO_BIN_EXE_actor")).args(["--coordinator", &url]).arg("--tls-ca").arg(&pki.ca).env_remove("GLIDEPATH_TOKEN").output().expect("actor");
    let err = String::from_utf8_lossy(&stranger.stderr);
    assert!(!stranger.status.success() && err.contains("needs its token"), "{err}");
    let up_status = wait(&mut up, Duration::from_secs(240));
    let actor_status: Vec<_> = actors.iter_mut().map(|a| wait(a, Duration::from_secs(30))).collect();
    let read_log = |p: &PathBuf| std::fs::read_to_string(p).unwrap_or_default();
    assert!(up_status.is_some_and(|s| s.success()), "coordinator up: {up_status:?}\nactor logs: {:?}", logs.iter().map(read_log).collect::<Vec<_>>());
    let s = JobStatus::decode(std::fs::read(run.join("status.pb")).expect("status.pb").as_slice()).expect("status");
    let a = s.accounting.expect("accounting");
    assert!(s.finish_reason.contains("step budget") && a.produced >= 3000, "{s:?}");
    let accounted = a.accounted();
    assert_eq!(accounted, a.produced, "every transition of the remote actors arrived: {a:?}");
    // The coordinator divides the job's pace between the two remote actors (none run on
    // its host), so the learner (the bottleneck with these networks) trains at the
    // configured one gradient step per transition. Measured here: 0.96–1.0 shared, 0.57
    // with each actor taking the whole share (the last report trails the last transitions).
    assert!(s.replay_ratio > 0.8 && s.replay_ratio <= 1.0 + 1e-9, "replay ratio {} with two remote actors", s.replay_ratio);
    for (i, (status, log)) in actor_status.iter().zip(&logs).enumerate() {
        let text = read_log(log);
        assert!(status.is_some_and(|s| s.success()), "remote actor {i}: {status:?}\n{text}");
        // "stopped after N steps with policy version V": the actor switched to new versions.
        let version: u64 = text.rsplit("policy version ").next().and_then(|v| v.trim().parse().ok()).unwrap_or(0);
        assert!(version >= 3, "remote actor {i} never moved past the first checkpoints:\n{text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
