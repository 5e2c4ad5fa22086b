//! The checkpoint store and the gRPC checkpoint service on loopback.

use std::path::PathBuf;
use std::time::Duration;

use glidepath_actor::env::{Env, Pendulum};
use glidepath_coordinator::auth::{Credentials, Gate, Secret, Tls};
use glidepath_coordinator::checkpoints::{CheckpointClient, CheckpointHub, FetchError, error_chain as causes, serve};
use glidepath_coordinator::store::{CheckpointStore, StoreError};
use glidepath_learner::Policy;
use glidepath_learner::td3::{Td3, Td3Config};

mod common;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("glidepath-coord-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A TD3 policy of the given hidden widths, tagged with `version`.
fn policy(version: u64, hidden: Vec<usize>, seed: u64) -> Policy {
    let p = Pendulum::new();
    let td3 = Td3::new(Td3Config { actor_hidden: hidden.clone(), critic_hidden: vec![8], ..Td3Config::pendulum() }, p.observation_space(), p.action_space(), seed).expect("td3");
    let mut policy = td3.policy().expect("policy");
    policy.meta.policy_version = version;
    policy
}

const OBS: [f32; 6] = [0.3, -0.9, 0.5, -0.2, 0.4, 1.5];

/// Versions are numbers, and the store reads only the directories it wrote: other names
/// are never taken for versions, and a version that is a link out of the store (a
/// `v0000000009 -> ../elsewhere`) is refused rather than followed.
#[test]
fn the_store_reads_only_its_own_version_directories() {
    let root = scratch("foreign");
    let mut store = CheckpointStore::open(&root, 5).expect("open");
    store.publish(&policy(1, vec![8], 1)).expect("publish");
    let outside = scratch("foreign-outside");
    policy(9, vec![8], 9).save(&outside).expect("save outside");
    for name in ["v1", "v+2", "v0000000003.bak", "v00000000004", "notes"] {
        policy(7, vec![8], 7).save(&root.join(name)).expect("a stray directory");
    }
    assert_eq!(CheckpointStore::open(&root, 5).expect("reopen").versions(), vec![1], "stray names are not versions");
    // A reader (eval beside a running job) leaves the writer's temporaries alone.
    std::fs::create_dir_all(root.join(".tmp-v0000000002")).expect("a write in progress");
    assert_eq!(CheckpointStore::open_read_only(&root).expect("read").versions(), vec![1]);
    assert!(root.join(".tmp-v0000000002").exists(), "a reader removed the writer's temporary");
    std::os::unix::fs::symlink(&outside, root.join("v0000000009")).expect("symlink");
    let err = CheckpointStore::open(&root, 5).err().expect("a linked version is refused");
    assert!(matches!(&err, StoreError::Foreign { path } if path.ends_with("v0000000009")), "{err}");
    std::fs::remove_file(root.join("v0000000009")).expect("unlink");
    assert_eq!(CheckpointStore::open(&root, 5).expect("reopen").latest().map(|i| i.version), Some(1));
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_dir_all(&outside);
}

#[test]
fn the_store_keeps_the_last_k_and_the_best_and_never_reuses_a_version() {
    let root = scratch("store");
    let mut store = CheckpointStore::open(&root, 2).expect("open");
    for v in 1..=3 {
        store.publish(&policy(v, vec![16], v)).expect("publish");
    }
    assert_eq!(store.versions(), vec![2, 3]);
    store.record_score(2, 10.0).expect("score");
    store.record_score(3, -5.0).expect("score");
    store.publish(&policy(4, vec![16], 4)).expect("publish");
    store.publish(&policy(5, vec![16], 5)).expect("publish");
    assert_eq!(store.versions(), vec![2, 4, 5], "version 2 stays as the best");
    assert_eq!(store.best(), Some(2));
    let err = store.publish(&policy(5, vec![16], 9)).unwrap_err();
    assert!(matches!(err, StoreError::VersionNotIncreasing { latest: 5, got: 5 }), "{err}");
    // A reopened store (a resumed run) finds the same versions and serves the latest.
    std::fs::create_dir_all(root.join(".tmp-v0000000006")).expect("leftover");
    let reopened = CheckpointStore::open(&root, 2).expect("reopen");
    assert_eq!(reopened.versions(), vec![2, 4, 5]);
    assert_eq!(reopened.latest().map(|i| i.version), Some(5));
    assert!(!root.join(".tmp-v0000000006").exists(), "an interrupted write is cleaned up");
    assert_eq!(reopened.best(), Some(2), "scores survive a reopen (scores.toml)");
    assert_eq!(reopened.load(4).expect("load").normalized_actions(&OBS).expect("act"), policy(4, vec![16], 4).normalized_actions(&OBS).expect("act"));
    // A corrupted stored version is refused by name.
    let weights = root.join("v0000000004").join("weights.safetensors");
    let mut bytes = std::fs::read(&weights).expect("read");
    let last = bytes.len() - 1;
    bytes[last] ^= 0x10;
    std::fs::write(&weights, bytes).expect("write");
    let err = CheckpointStore::open(&root, 2).err().expect("refused");
    assert!(err.to_string().contains("version 4"), "{err}");
    std::fs::remove_dir_all(&root).expect("cleanup");
}

/// A version under evaluation outlives newer publications until its score arrives, and is
/// then kept if it is the best and pruned if not; a released one is pruned at once.
#[test]
fn a_version_held_for_evaluation_is_kept_until_its_score_arrives() {
    let root = scratch("held");
    let mut store = CheckpointStore::open(&root, 1).expect("open");
    store.publish(&policy(1, vec![16], 1)).expect("publish");
    let (held, dir) = store.hold_latest().expect("a version");
    assert_eq!(held, 1);
    for v in 2..=4 {
        store.publish(&policy(v, vec![16], v)).expect("publish");
    }
    assert_eq!(store.versions(), vec![1, 4], "the held version survives keep_last = 1");
    assert!(dir.join("metadata.toml").exists());
    store.record_score(1, 0.5).expect("score");
    assert_eq!((store.versions(), store.best()), (vec![1, 4], Some(1)), "scored best: kept");
    let (held, _) = store.hold_latest().expect("a version");
    store.publish(&policy(5, vec![16], 5)).expect("publish");
    store.record_score(held, 0.9).expect("score");
    assert_eq!((store.versions(), store.best()), (vec![4, 5], Some(4)), "a better one replaces the best");
    let (held, _) = store.hold_latest().expect("a version");
    store.publish(&policy(6, vec![16], 6)).expect("publish");
    store.record_score(held, 0.1).expect("score");
    assert_eq!(store.versions(), vec![4, 6], "a worse one is pruned once scored");
    let (held, _) = store.hold_latest().expect("a version");
    store.publish(&policy(7, vec![16], 7)).expect("publish");
    assert_eq!(store.versions(), vec![4, 6, 7]);
    store.release(held).expect("release");
    assert_eq!(store.versions(), vec![4, 7], "a released version is pruned");
    std::fs::remove_dir_all(&root).expect("cleanup");
}

/// A client that must not be answered: it fails to connect or its first call fails.
async fn refused(why: &str, result: Result<CheckpointClient, FetchError>) {
    let outcome = match result {
        Err(e) => Err(e),
        Ok(mut c) => c.latest().await.map(|_| ()),
    };
    assert!(outcome.is_err(), "{why}: answered");
}

/// With `[grpc.tls]`, checkpoints travel over TLS: a client that trusts the job's
/// certificate authority fetches them; a plain client, one that trusts another
/// authority, and one that expects another name are refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn checkpoints_over_tls_reach_only_clients_that_verify_the_coordinator() {
    let root = scratch("tls");
    let pki = common::test_pki(&root.join("pki"), &["localhost", "127.0.0.1"]);
    let other = common::test_pki(&root.join("other-pki"), &["localhost"]);
    let hub = CheckpointHub::new(CheckpointStore::open(&root.join("store"), 3).expect("store"));
    hub.publish(&policy(1, vec![8], 1)).expect("publish");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let tls = Tls::server(&pki.cert, &pki.key).expect("server TLS");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(hub, Gate::default(), Some(tls), listener, async {
        let _ = stopped.await;
    }));
    let url = format!("https://127.0.0.1:{port}");
    for name in ["localhost", "127.0.0.1"] {
        let trusted = Credentials { tls: Some(Tls::client(&pki.ca, name).expect("client TLS")), ..Default::default() };
        let mut client = CheckpointClient::connect(&url, trusted).await.expect("a client trusting the job's authority connects");
        assert_eq!(client.latest().await.expect("latest").map(|i| i.version), Some(1), "{name}");
        assert_eq!(client.fetch(1).await.expect("fetch").meta.policy_version, 1);
    }
    refused("plain HTTP/2", CheckpointClient::connect(&format!("http://127.0.0.1:{port}"), Credentials::default()).await).await;
    let strange_ca = Credentials { tls: Some(Tls::client(&other.ca, "localhost").expect("client TLS")), ..Default::default() };
    refused("another authority", CheckpointClient::connect(&url, strange_ca).await).await;
    let wrong_name = Credentials { tls: Some(Tls::client(&pki.ca, "coordinator.example").expect("client TLS")), ..Default::default() };
    refused("another name", CheckpointClient::connect(&url, wrong_name).await).await;
    // Files that are not PEM are refused by name before anything is served.
    let err = Tls::server(&pki.key.with_extension("missing"), &pki.key).expect_err("missing");
    assert!(err.to_string().contains("coordinator.missing"), "{err}");
    std::fs::write(root.join("junk.pem"), "not a certificate").expect("write");
    let err = Tls::client(&root.join("junk.pem"), "localhost").expect_err("not PEM");
    assert!(err.to_string().contains("junk.pem") && err.to_string().contains("PEM"), "{err}");
    let _ = stop.send(());
    let _ = server.await;
    let _ = std::fs::remove_dir_all(&root);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn actors_watch_fetch_and_verify_checkpoints_over_grpc() {
    let root = scratch("grpc");
    let (job, learner) = (Secret::generate(), Secret::generate());
    let hub = CheckpointHub::new(CheckpointStore::open(&root, 3).expect("store")).with_publisher(learner.clone());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(hub.clone(), Gate::new(Some(job.clone())), None, listener, async {
        let _ = stopped.await;
    }));
    let url = format!("http://{addr}");
    // Without the job token nothing is answered.
    let mut stranger = CheckpointClient::connect(&url, Credentials::default()).await.expect("connect");
    let err = stranger.latest().await.expect_err("refused");
    assert!(matches!(&err, FetchError::Rpc(s) if s.code() == tonic::Code::Unauthenticated), "{err}");
    let mut client = CheckpointClient::connect(&url, Credentials { job: Some(job.clone()), ..Default::default() }).await.expect("connect");
    assert_eq!(client.latest().await.expect("latest"), None);
    // An actor holds the job token, not the learner's: it cannot publish.
    let err = client.publish(&policy(1, vec![8], 9)).await.expect_err("refused");
    assert!(matches!(&err, FetchError::Rpc(s) if s.code() == tonic::Code::PermissionDenied), "{err}");
    assert_eq!(client.latest().await.expect("latest"), None, "nothing was stored");
    let mut publisher = CheckpointClient::connect(&url, Credentials { job: Some(job.clone()), learner: Some(learner.clone()), tls: None }).await.expect("connect");

    // A policy of ≈ 4.4 MB: above gRPC's default 4 MiB message limit, so chunking matters.
    let big = policy(1, vec![1024, 1024], 1);
    let published = publisher.publish(&big).await.expect("the learner publishes");
    assert!(published.size_bytes > 4 << 20, "{published:?}");
    // A watcher that joins late hears of the latest version at once.
    let mut watch = tokio::time::timeout(Duration::from_secs(5), client.watch(0)).await.expect("watch in time").expect("watch");
    let announced = tokio::time::timeout(Duration::from_secs(5), watch.message()).await.expect("announced in time").expect("stream").expect("an info");
    assert_eq!(announced, published);
    let fetched = client.fetch(announced.version).await.expect("fetch");
    assert_eq!(fetched.meta, big.meta);
    assert_eq!(fetched.normalized_actions(&OBS).expect("act"), big.normalized_actions(&OBS).expect("act"));

    hub.publish(&policy(2, vec![32], 2)).expect("publish");
    let next = tokio::time::timeout(Duration::from_secs(5), watch.message()).await.expect("in time").expect("stream").expect("info");
    assert_eq!(next.version, 2);
    assert_eq!(client.latest().await.expect("latest").map(|i| i.version), Some(2));

    // Unknown versions and versions corrupted on disk are refused; nothing is loaded.
    let err = client.fetch(99).await.err().expect("refused");
    assert!(matches!(&err, FetchError::Rpc(s) if s.code() == tonic::Code::NotFound), "{err}");
    let weights = root.join("v0000000001").join("weights.safetensors");
    let mut bytes = std::fs::read(&weights).expect("read");
    bytes[4000] ^= 0x01;
    std::fs::write(&weights, bytes).expect("write");
    let err = client.fetch(1).await.err().expect("refused");
    assert!(err.to_string().contains("checkpoint service"), "{err}");

    let _ = stop.send(());
    server.await.expect("server task").expect("server");
    std::fs::remove_dir_all(&root).expect("cleanup");
}

/// A small tmpfs mounted for one test (needs root, as CI runs); unmounted on drop.
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: PathBuf, bytes: usize) -> Self {
        std::fs::create_dir_all(&dir).expect("mount point");
        let ok = std::process::Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"]).arg(&dir).status().is_ok_and(|s| s.success());
        assert!(ok, "mounting a tmpfs at {} failed: this test needs root (CI runs as root)", dir.display());
        Self(dir)
    }

    fn remount(&self, option: &str) {
        let ok = std::process::Command::new("mount").args(["-o", &format!("remount,{option}")]).arg(&self.0).status().is_ok_and(|s| s.success());
        assert!(ok, "remount {option}");
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}


/// A full disk and a read-only directory: publishing fails with an error naming the
/// cause, the versions stored before still load (also after reopening), no temporary is
/// left behind, and once there is room again the store goes on above them.
#[test]
fn a_full_disk_or_a_read_only_store_refuses_a_version_and_keeps_the_stored_ones() {
    let disk = SmallDisk::mount(scratch("small-disk"), 1 << 20);
    let root = disk.0.join("checkpoints");
    let mut store = CheckpointStore::open(&root, 5).expect("store");
    store.publish(&policy(1, vec![16], 1)).expect("v1 fits");
    // Fill the disk.
    let filler = disk.0.join("filler");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&filler).expect("filler");
        while f.write_all(&[0u8; 4096]).is_ok() {}
    }
    let err = store.publish(&policy(2, vec![16], 2)).expect_err("no room for v2");
    assert!(causes(&err).contains("No space left on device"), "{}", causes(&err));
    let intact = |store: &CheckpointStore| {
        assert_eq!(store.latest().map(|i| i.version), Some(1));
        assert!(store.load(1).is_ok_and(|p| p.meta.policy_version == 1), "v1 still loads");
        let leftovers: Vec<_> = std::fs::read_dir(&root).expect("root").flatten().map(|e| e.file_name()).filter(|n| n.to_string_lossy().starts_with(".tmp")).collect();
        assert!(leftovers.is_empty(), "temporaries left: {leftovers:?}");
    };
    intact(&store);
    intact(&CheckpointStore::open(&root, 5).expect("reopens"));
    // A read-only directory (root may write anywhere else, so the file system is remounted).
    std::fs::remove_file(&filler).expect("room again");
    disk.remount("ro");
    let err = store.publish(&policy(3, vec![16], 3)).expect_err("read-only");
    assert!(causes(&err).contains("Read-only file system"), "{}", causes(&err));
    disk.remount("rw");
    intact(&store);
    store.publish(&policy(4, vec![16], 4)).expect("room again");
    assert_eq!(store.versions(), vec![1, 4]);
    // The service's hub keeps the cause for `coordinator up`, which then stops the job.
    let hub = CheckpointHub::new(store);
    disk.remount("ro");
    assert!(hub.publish(&policy(5, vec![16], 5)).is_err());
    assert!(hub.store_failure().is_some_and(|why| why.contains("Read-only file system")), "{:?}", hub.store_failure());
    assert_eq!(hub.latest().map(|i| i.version), Some(4), "actors are not told of a version that was not stored");
    disk.remount("rw");
    hub.publish(&policy(6, vec![16], 6)).expect("stored");
    assert_eq!(hub.store_failure(), None);
}
