//! The child processes of `coordinator up`: started in process groups of their own (a
//! Ctrl-C at the terminal reaches the coordinator only, which then stops them in order)
//! and bound to the coordinator's life (Linux's parent-death signal: if the coordinator
//! is killed, its children get SIGTERM instead of lingering). An actor or learner that exits
//! unexpectedly is restarted with exponential backoff.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum SuperviseError {
    #[error("cannot start {name} ({program})")]
    Spawn { name: String, program: PathBuf, source: std::io::Error },
    #[error("cannot open the log file {path}")]
    Log { path: PathBuf, source: std::io::Error },
    #[error("waiting for {name}")]
    Wait { name: String, source: std::io::Error },
}

/// One supervised process: how to start it, and the running instance.
pub struct Supervised {
    pub name: String,
    program: PathBuf,
    args: Vec<String>,
    /// Set in the child's environment (secrets go here, never on its command line).
    envs: Vec<(String, String)>,
    log: PathBuf,
    child: Option<Child>,
    pub restarts: u32,
    /// Exits since the process last ran for [`STABLE_AFTER`]: what the backoff grows with.
    pub failures_in_a_row: u32,
    started_at: Option<Instant>,
    restart_at: Option<Instant>,
}

/// A process that ran this long before exiting starts its backoff from 1 s again: a job
/// that loses an actor now and then over a night must not wait 30 s for each.
pub const STABLE_AFTER: Duration = Duration::from_secs(60);

/// Backoff before the n-th restart: 1 s, 2 s, 4 s … up to 30 s.
pub fn backoff(restarts: u32) -> Duration {
    Duration::from_secs(1u64 << restarts.min(5)).min(Duration::from_secs(30))
}

impl Supervised {
    /// Stdout and stderr go to `log_dir/NAME.log` (appended across restarts).
    pub fn new(name: &str, program: &Path, args: Vec<String>, log_dir: &Path) -> Self {
        Self { name: name.to_owned(), program: program.to_path_buf(), args, envs: Vec::new(), log: log_dir.join(format!("{name}.log")), child: None, restarts: 0, failures_in_a_row: 0, started_at: None, restart_at: None }
    }

    /// Set `key` in the child's environment.
    pub fn env(mut self, key: &str, value: &str) -> Self {
        self.envs.push((key.to_owned(), value.to_owned()));
        self
    }

    pub fn start(&mut self) -> Result<(), SuperviseError> {
        let log_err = |source| SuperviseError::Log { path: self.log.clone(), source };
        let out = File::options().create(true).append(true).open(&self.log).map_err(log_err)?;
        let err = out.try_clone().map_err(log_err)?;
        let mut command = Command::new(&self.program);
        command.args(&self.args).envs(self.envs.iter().map(|(k, v)| (k, v))).stdin(Stdio::null()).stdout(out).stderr(err).process_group(0);
        // SAFETY: the closure runs in the forked child before exec and only makes two
        // async-signal-safe system calls.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The coordinator may have died between fork and prctl.
                if libc::getppid() == 1 {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let child = command.spawn().map_err(|source| SuperviseError::Spawn { name: self.name.clone(), program: self.program.clone(), source })?;
        self.child = Some(child);
        self.started_at = Some(Instant::now());
        self.restart_at = None;
        Ok(())
    }

    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    pub fn running(&self) -> bool {
        self.child.is_some()
    }

    /// The exit status if the process has ended since the last call.
    pub fn poll(&mut self) -> Result<Option<ExitStatus>, SuperviseError> {
        let Some(child) = self.child.as_mut() else { return Ok(None) };
        let status = child.try_wait().map_err(|source| SuperviseError::Wait { name: self.name.clone(), source })?;
        if status.is_some() {
            self.child = None;
        }
        Ok(status)
    }

    /// The error the process last reported in its log — the binaries' `Error: …` line
    /// (a backtrace may follow it), else the last non-empty line — and where the log is.
    pub fn last_words(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let error = text.lines().rev().find(|l| l.starts_with("Error: ")).or_else(|| text.lines().rev().find(|l| !l.trim().is_empty()));
        match error {
            Some(line) => format!("{} (log: {})", line.trim(), self.log.display()),
            None => format!("see {}", self.log.display()),
        }
    }

    /// Schedule a restart after the backoff; returns the delay.
    pub fn schedule_restart(&mut self) -> Duration {
        if self.started_at.is_some_and(|t| t.elapsed() >= STABLE_AFTER) {
            self.failures_in_a_row = 0;
        }
        let delay = backoff(self.failures_in_a_row);
        self.failures_in_a_row += 1;
        self.restarts += 1;
        self.restart_at = Some(Instant::now() + delay);
        delay
    }

    /// Start again if a scheduled restart is due; returns whether it started.
    pub fn restart_if_due(&mut self, now: Instant) -> Result<bool, SuperviseError> {
        match self.restart_at {
            Some(t) if now >= t && self.child.is_none() => self.start().map(|()| true),
            _ => Ok(false),
        }
    }

    /// Signal the whole process group of the child.
    pub fn signal(&self, signal: i32) {
        if let Some(pid) = self.pid() {
            // SAFETY: kill(2) with a negative pid signals the child's process group.
            unsafe {
                libc::kill(-(pid as i32), signal);
            }
        }
    }

    /// SIGTERM, then SIGKILL after `grace` if it is still there; reaps it.
    pub fn stop(&mut self, grace: Duration) -> Result<(), SuperviseError> {
        self.restart_at = None;
        if self.child.is_none() {
            return Ok(());
        }
        self.signal(libc::SIGTERM);
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if self.poll()?.is_some() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        self.signal(libc::SIGKILL);
        if let Some(mut child) = self.child.take() {
            child.wait().map_err(|source| SuperviseError::Wait { name: self.name.clone(), source })?;
        }
        Ok(())
    }

    /// Wait up to `timeout` for the process to exit on its own.
    pub fn wait_for_exit(&mut self, timeout: Duration) -> Result<bool, SuperviseError> {
        self.wait_for_exit_unless(timeout, || false)
    }

    /// As [`Self::wait_for_exit`], giving up early once `abort` says so.
    pub fn wait_for_exit_unless(&mut self, timeout: Duration, abort: impl Fn() -> bool) -> Result<bool, SuperviseError> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.child.is_none() || self.poll()?.is_some() {
                return Ok(true);
            }
            if Instant::now() >= deadline || abort() {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn last_words_are_the_error_a_process_reported_before_its_backtrace() {
        let dir = std::env::temp_dir().join(format!("glidepath-last-words-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = Supervised::new("probe", Path::new("/bin/sh"), vec!["-c".into(), "echo starting; echo 'Error: no steady glide at 10.3 m/s' >&2; echo; echo 'Stack backtrace:' >&2; echo '  20: _start' >&2; exit 1".into()], &dir);
        s.start().unwrap();
        assert!(s.wait_for_exit(Duration::from_secs(10)).unwrap());
        assert!(s.last_words().starts_with("Error: no steady glide at 10.3 m/s (log: "), "{}", s.last_words());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn backoff_doubles_up_to_thirty_seconds() {
        let b: Vec<u64> = (0..8).map(|n| backoff(n).as_secs()).collect();
        assert_eq!(b, [1, 2, 4, 8, 16, 30, 30, 30]);
    }

    #[test]
    fn stop_ends_the_whole_process_group_of_a_child() {
        let dir = std::env::temp_dir().join(format!("glidepath-supervise-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        // A shell that ignores SIGTERM and has a grandchild: both must be gone after stop.
        let script = "trap '' TERM; sleep 300 & echo $! > grandchild; wait";
        let mut s = Supervised::new("stubborn", Path::new("/bin/sh"), vec!["-c".into(), format!("cd {} && {script}", dir.display())], &dir);
        s.start().expect("start");
        let pid_file = dir.join("grandchild");
        let deadline = Instant::now() + Duration::from_secs(10);
        while !pid_file.exists() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(100));
        let grandchild: i32 = std::fs::read_to_string(&pid_file).expect("pid").trim().parse().expect("number");
        s.stop(Duration::from_millis(300)).expect("stop");
        assert!(!s.running());
        // The grandchild was in the group: gone (or a zombie of init, reaped shortly).
        let deadline = Instant::now() + Duration::from_secs(5);
        // SAFETY: signal 0 only checks whether the process exists.
        while unsafe { libc::kill(grandchild, 0) } == 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_ne!(unsafe { libc::kill(grandchild, 0) }, 0, "grandchild {grandchild} survived");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
