//! Ctrl-C for the whole `coordinator` process, counted from the first job on: a command
//! that runs several steps (`pilot run`: import, two jobs, evaluations) stops between
//! them, and a second Ctrl-C cuts a job's orderly stop short. Tokio keeps its SIGINT
//! handler for the rest of the process once installed, so one listener must serve every
//! job — a listener per job would leave Ctrl-C ignored after the first.

use std::sync::Once;
use std::sync::atomic::{AtomicU32, Ordering};

static INTERRUPTS: AtomicU32 = AtomicU32::new(0);
static LISTENER: Once = Once::new();

/// Start counting Ctrl-C presses (once per process; later calls do nothing).
pub fn listen() {
    LISTENER.call_once(|| {
        std::thread::spawn(|| {
            let Ok(runtime) = tokio::runtime::Builder::new_current_thread().enable_io().build() else {
                eprintln!("coordinator: cannot watch for Ctrl-C (no signal runtime); stop it with SIGTERM");
                return;
            };
            runtime.block_on(async {
                while tokio::signal::ctrl_c().await.is_ok() {
                    if INTERRUPTS.fetch_add(1, Ordering::Relaxed) == 1 {
                        eprintln!("coordinator: second Ctrl-C: stopping now, without waiting for the job's processes to finish");
                    }
                }
            });
        });
    });
}

/// Ctrl-C presses since [`listen`].
pub fn count() -> u32 {
    INTERRUPTS.load(Ordering::Relaxed)
}

/// Whether Ctrl-C was pressed.
pub fn interrupted() -> bool {
    count() > 0
}

/// Whether Ctrl-C was pressed again: stop without waiting.
pub fn hurried() -> bool {
    count() > 1
}
