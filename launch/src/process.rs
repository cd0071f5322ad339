//! A started binary: waited for with a limit, signalled, and killed when
//! the test panics first, so a failed test leaves no loop running.

use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

pub struct Proc {
    pub name: &'static str,
    child: Child,
}

impl Proc {
    pub fn new(name: &'static str, child: Child) -> Self {
        Self { name, child }
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }

    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as i32, signal) };
    }

    /// What the process wrote to a piped stderr (empty when not piped).
    pub fn stderr_text(&mut self) -> String {
        use std::io::Read;
        let mut text = String::new();
        if let Some(stderr) = self.child.stderr.as_mut() {
            let _ = stderr.read_to_string(&mut text);
        }
        text
    }

    /// Waits for the exit; past `limit` the process is a hang: killed, and
    /// the test fails naming it.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        match self.wait_within(limit) {
            Ok(status) => status,
            Err(e) => panic!("{e}"),
        }
    }

    /// As [`Proc::wait`], but a hang is an error for the caller to report.
    pub fn wait_within(&mut self, limit: Duration) -> Result<ExitStatus, String> {
        let start = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return Ok(status),
                Ok(None) => {}
                Err(e) => return Err(format!("{}: {e}", self.name)),
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return Err(format!(
                    "{} (pid {}) did not finish within {limit:?}",
                    self.name,
                    self.child.id()
                ));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Starts `command` with stdout dropped and stderr piped, for
/// [`Proc::stderr_text`] once it has ended (a process that writes more than
/// a pipe holds, 64 KiB, would block: only for short runs).
pub fn spawn_piped(name: &'static str, mut command: std::process::Command) -> Proc {
    let child = command
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawning {name}: {e}"));
    Proc::new(name, child)
}

/// Serializes the tests of one test binary that need the machine to
/// themselves (a lockstep run goes as fast as the cores allow, and a
/// recorder starved of CPU would count losses instead of recording).
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
