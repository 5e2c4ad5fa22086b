//! Checkpoint distribution over gRPC on loopback: the time to pull a 2 MB policy, and the
//! time from a publication to an actor holding the new policy (watch announcement, fetch,
//! verify, load). Peer in the same run: loading the same checkpoint from local disk with
//! `Policy::load`, the floor any transfer adds to.
//!
//! `cargo bench -p glidepath-coordinator --bench checkpoints` (21 rounds each, median).

use std::time::{Duration, Instant};

use glidepath_actor::env::{Env, Pendulum};
use glidepath_coordinator::checkpoints::{CheckpointClient, CheckpointHub, serve};
use glidepath_coordinator::store::CheckpointStore;
use glidepath_learner::Policy;
use glidepath_learner::td3::{Td3, Td3Config};

/// A TD3 actor of ≈ 2 MB: 3 → 700 → 700 → 1 (≈ 0.49 M f32 parameters).
fn policy(version: u64) -> Policy {
    let p = Pendulum::new();
    let td3 = Td3::new(Td3Config { actor_hidden: vec![700, 700], critic_hidden: vec![8], ..Td3Config::pendulum() }, p.observation_space(), p.action_space(), version).expect("td3");
    let mut policy = td3.policy().expect("policy");
    policy.meta.policy_version = version;
    policy
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let root = std::env::temp_dir().join(format!("glidepath-bench-ckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let hub = CheckpointHub::new(CheckpointStore::open(&root, 3).expect("store"));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(serve(hub.clone(), glidepath_coordinator::auth::Gate::default(), None, listener, std::future::pending()));
    let mut client = CheckpointClient::connect(&format!("http://{addr}"), glidepath_coordinator::auth::Credentials::default()).await.expect("connect");

    let rounds = 21;
    let (mut pull, mut disk, mut publish_to_act) = (Vec::new(), Vec::new(), Vec::new());
    let mut size = 0;
    // As an actor does: a task waits on the watch stream and forwards announcements.
    let (tx, mut announcements) = tokio::sync::mpsc::unbounded_channel();
    let mut watcher = client.clone();
    tokio::spawn(async move {
        let mut watch = watcher.watch(0).await.expect("watch");
        while let Ok(Some(info)) = watch.message().await {
            let _ = tx.send(info);
        }
    });
    for v in 1..=rounds {
        let p = policy(v);
        // Publication → announcement → fetch → verified, loaded policy in the actor.
        let start = Instant::now();
        let info = tokio::task::block_in_place(|| hub.publish(&p)).expect("publish");
        let announced = announcements.recv().await.expect("announcement");
        let fetched = client.fetch(announced.version).await.expect("fetch");
        publish_to_act.push(start.elapsed());
        assert_eq!(fetched.meta.policy_version, v);
        size = info.size_bytes;
        // Pull alone: the same version again.
        let start = Instant::now();
        client.fetch_bundle(v).await.expect("fetch");
        pull.push(start.elapsed());
        let dir = root.join(format!("v{v:010}"));
        let start = Instant::now();
        Policy::load(&dir).expect("load");
        disk.push(start.elapsed());
    }
    let (pull, disk, latency) = (median(pull), median(disk), median(publish_to_act));
    println!("checkpoint bundle: {:.2} MB", size as f64 / 1e6);
    println!("| measurement | median |");
    println!("|---|---|");
    println!("| gRPC pull of the bundle (chunks + SHA-256 check) | {:.2} ms |", pull.as_secs_f64() * 1e3);
    println!("| publication → actor holds the verified, loaded policy | {:.2} ms |", latency.as_secs_f64() * 1e3);
    println!("| peer: Policy::load of the same checkpoint from local disk | {:.2} ms |", disk.as_secs_f64() * 1e3);
    println!("| pull / disk load | {:.2} |", pull.as_secs_f64() / disk.as_secs_f64());
    let _ = std::fs::remove_dir_all(&root);
}
