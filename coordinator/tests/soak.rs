//! The 3-minute soak of issue 6 (the 30-minute one is `coordinator soak --config
//! deploy/soak.toml --run-dir runs/soak`, recorded in BENCHMARKS.md): the shipped soak job
//! on two cores with an actor SIGKILLed every 30 s and the learner once, judged by
//! `coordinator soak` itself — RSS growth, throughput between windows, accounting,
//! panics, a clean stop. It needs both cores to itself for three minutes, so it is not
//! part of the README's test command: run it with `cargo test --release -p
//! glidepath-coordinator --test soak -- --ignored` (docs/commands.md "Longer checks").

use std::process::Command;

mod common;
use common::free_port;

#[test]
#[ignore = "a 3-minute soak that needs both cores to itself: cargo test --release -p glidepath-coordinator --test soak -- --ignored"]
fn a_three_minute_soak_with_faults_passes() {
    let dir = std::env::temp_dir().join(format!("glidepath-soak-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    // Read at run time: a test binary from a shared build cache may outlive the clone it
    // was built in.
    let package = std::env::var("CARGO_MANIFEST_DIR").expect("cargo test sets CARGO_MANIFEST_DIR");
    let shipped = std::fs::read_to_string(format!("{package}/../deploy/soak.toml")).expect("deploy/soak.toml");
    // Its own job name (iceoryx2 services are named by it) and ports, beside other tests.
    let config = shipped.replace("name = \"soak\"", &format!("name = \"soak-test-{}\"", std::process::id()))
        + &format!("\n[grpc]\ncoordinator = \"127.0.0.1:{}\"\nreplay = \"127.0.0.1:{}\"\n", free_port(), free_port());
    let cfg = dir.join("soak.toml");
    std::fs::write(&cfg, config).expect("config");
    let run = dir.join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_coordinator"))
        .args(["soak", "--config"])
        .arg(&cfg)
        .arg("--run-dir")
        .arg(&run)
        .args(["--duration-s", "180", "--warmup-s", "45", "--windows", "3", "--kill-actor-every-s", "30"])
        .output()
        .expect("coordinator soak");
    let report = std::fs::read_to_string(run.join("soak-report.md")).unwrap_or_default();
    assert!(out.status.success(), "{report}\nstderr:\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(report.contains("**Verdict: passed.**"), "{report}");
    // The faults were injected and seen: five actor kills, one learner kill.
    assert_eq!(report.matches("SIGKILL actor").count(), 5, "{report}");
    assert!(report.contains("SIGKILL learner") && report.contains("learner 1, replay 0."), "{report}");
    let csv = std::fs::read_to_string(run.join("soak.csv")).expect("soak.csv");
    for role in ["coordinator", "replay", "learner", "actor"] {
        assert!(csv.lines().filter(|l| l.contains(&format!(",{role},"))).count() >= 30, "too few {role} samples:\n{csv}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
