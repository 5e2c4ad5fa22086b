//! Across hosts: the coordinator (with its replay and learner) runs in one network
//! namespace, two actors in two others, joined by veth pairs on a bridge — test hosts of
//! our own, 10.77.N.0/24. The actors join with `actor --coordinator https://10.77.N.1:PORT
//! --tls-ca ca.pem` (gRPC over TLS, with the job's token), stream transitions over zenoh
//! (TCP) to the replay, and follow the learner's new checkpoints over gRPC. Skipped, with
//! a message, where namespaces cannot be made (needs root and `ip`).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use glidepath_proto::v1::JobStatus;
use prost::Message;

mod common;
use common::free_port;
use common::netns::{Hosts, delayed_link, in_ns, wait};

/// A job's service tables for a coordinator at `host`: gRPC over TLS (the certificates
/// of `common::test_pki` in `pki/`) with the token in `token`, zenoh to the replay.
fn service(host: &str, grpc: u16, replay: u16, zenoh: u16) -> String {
    format!(
        r#"[grpc]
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
"#
    )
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
    let tables = service(&host, grpc, replay, zenoh);
    let config = format!(
        r#"
[job]
name = "multihost-{pid}"
total_steps = 3000

{tables}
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

/// Paper 002's setup broke under 60 ms between its simulator and learner (§4.3). Here
/// two actors sit behind 60 ms ± 10 ms links (both ways: gRPC for registration and
/// checkpoints, zenoh for transitions) and PPO trains with a policy lag of one version,
/// so an actor keeps collecting while the next version is on its way: the job reaches
/// its budget, every transition arrives once and in order (a lost frame would be
/// counted undelivered, a reordered one refused as malformed), the rollouts collected a
/// version behind are counted, few arrive too old to use, and CartPole is still learned.
#[test]
fn actors_behind_60_ms_links_lose_nothing_and_their_lagging_rollouts_are_counted() {
    let Some(hosts) = Hosts::create(2) else {
        eprintln!("SKIPPED actors_behind_60_ms_links_lose_nothing_and_their_lagging_rollouts_are_counted: cannot create network namespaces here (needs root and iproute2)");
        return;
    };
    let host = hosts.coordinator_ip();
    let (grpc, replay, zenoh) = (free_port(), free_port(), free_port());
    let dir = std::env::temp_dir().join(format!("glidepath-latency-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let pki = common::test_pki(&dir.join("pki"), &[&host]);
    std::fs::write(dir.join("token"), "latency-test-token\n").expect("token");
    let tables = service(&host, grpc, replay, zenoh);
    let config = format!(
        r#"
[job]
name = "latency-{pid}"
seed = 3
total_steps = 40960

{tables}
[actors]
count = 0
envs_per_actor = 4

[env]
kind = "cartpole"

[algorithm]
kind = "ppo"
preset = "cartpole"
max_policy_lag = 1

# One update trains on both remote actors' rollouts.
[algorithm.set]
n_envs = 8

[evaluation]
every_steps = 8192
episodes = 5
"#,
        pid = std::process::id()
    );
    let cfg = dir.join("run.in.toml");
    std::fs::write(&cfg, config).expect("config");
    let run = dir.join("run");
    let up_log = dir.join("up.log");
    let mut up = in_ns(&hosts.coordinator, env!("CARGO_BIN_EXE_coordinator"))
        .args(["up", "--config"])
        .arg(&cfg)
        .arg("--run-dir")
        .arg(&run)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&up_log).expect("log"))
        .spawn()
        .expect("coordinator up");
    let mut relays = Vec::new();
    let logs: Vec<PathBuf> = (0..2).map(|i| dir.join(format!("actor-{i}.log"))).collect();
    let mut actors: Vec<Child> = Vec::new();
    for (i, (ns, log)) in hosts.actors.iter().zip(&logs).enumerate() {
        let (local_grpc, local_zenoh) = (free_port(), free_port());
        for (listen, to) in [(local_grpc, format!("{host}:{grpc}")), (local_zenoh, format!("{host}:{zenoh}"))] {
            relays.push(delayed_link(ns, listen, &to, 60, i as u32).unwrap_or_else(|e| panic!("relay in {ns}: {e}")));
        }
        let out = std::fs::File::create(log).expect("log");
        let actor = in_ns(ns, env!("CARGO_BIN_EXE_actor"))
            .args(["--coordinator", &format!("https://127.0.0.1:{local_grpc}"), "--tls-server-name", &host, "--zenoh-endpoint", &format!("tcp/127.0.0.1:{local_zenoh}")])
            .arg("--tls-ca")
            .arg(&pki.ca)
            .arg("--token-file")
            .arg(dir.join("token"))
            .stdout(Stdio::null())
            .stderr(out)
            .spawn()
            .expect("actor");
        actors.push(actor);
    }
    let up_status = wait(&mut up, Duration::from_secs(300));
    let actor_status: Vec<_> = actors.iter_mut().map(|a| wait(a, Duration::from_secs(30))).collect();
    for mut r in relays {
        let _ = r.kill();
        let _ = r.wait();
    }
    let read_log = |p: &PathBuf| std::fs::read_to_string(p).unwrap_or_default();
    assert!(up_status.is_some_and(|s| s.success()), "coordinator up: {up_status:?}\n{}\nactor logs: {:?}", read_log(&up_log), logs.iter().map(read_log).collect::<Vec<_>>());
    for (i, (status, log)) in actor_status.iter().zip(&logs).enumerate() {
        assert!(status.is_some_and(|s| s.success()), "actor {i} behind the delayed link: {status:?}\n{}", read_log(log));
    }
    let s = JobStatus::decode(std::fs::read(run.join("status.pb")).expect("status.pb").as_slice()).expect("status");
    let a = s.accounting.expect("accounting");
    assert!(s.finish_reason.contains("step budget") && a.produced >= 40960, "{s:?}");
    assert_eq!(a.accounted(), a.produced, "every transition is accounted for: {a:?}");
    assert_eq!(a.dropped_undelivered + a.dropped_malformed + a.dropped_overflow + a.dropped_actor_died + a.dropped_replay_restart, 0, "nothing lost, nothing refused out of order: {a:?}");
    // Each actor may collect a second rollout with a version while the next one travels:
    // the learner takes those a version behind, and says how many. Paced by the versions
    // published, the actors collect little that arrives too old to use (a rollout or so
    // at the end).
    assert!(a.consumed_behind > 0 && a.consumed_behind <= a.consumed, "rollouts collected a version behind: {a:?}");
    assert!(a.dropped_stale * 20 < a.produced, "actors kept at most one rollout ahead: {a:?}");
    // Learned across the delayed links: rl-zoo's CartPole PPO passes a mean return of
    // 150 (random play: about 22) well within 40 k steps.
    let csv = std::fs::read_to_string(run.join("evaluations.csv")).expect("evaluations.csv");
    let best = csv.lines().skip(1).filter_map(|l| l.split(',').nth(3)?.parse::<f64>().ok()).fold(f64::MIN, f64::max);
    assert!(best >= 150.0, "best evaluation return {best} behind 60 ms links:\n{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}
