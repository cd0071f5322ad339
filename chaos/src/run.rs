//! Carries out a run's plan on the real binaries: starts them as `run.sh`
//! does, signals them at the planned times, and waits, with a bound, for
//! every process to end by itself.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use tandem_chaos::plan::{Action, Role, RunPlan};
use tandem_launch::launch::{Launch, LoopFlags, Master, Recorder, Slave};

/// Where and how long a run goes.
#[derive(Debug, Clone)]
pub struct Setup {
    pub bin_dir: PathBuf,
    pub dir: PathBuf,
    pub run_id: String,
    pub seconds: f64,
    /// What the processes run; None: the paper's scenario.
    pub config: Option<PathBuf>,
    /// The gains file; None: the paper's published K.
    pub gains: Option<PathBuf>,
}

/// Once the last fault is done, every process must have ended within the
/// run's length and this: the slave's and the recorder's start timeouts
/// (30 s) are the longest wait any of them has by default.
pub const END_GRACE: Duration = Duration::from_secs(45);

/// One started process.
#[derive(Debug)]
pub struct Instance {
    pub role: Role,
    pub number: usize,
    pub started: Duration,
    pub ended: Option<Duration>,
    pub status: Option<ExitStatus>,
    /// SIGKILLed by the plan (a kill or a restart).
    pub killed: bool,
    /// Still running at the bound: killed by the chaos test, a failure.
    pub hung: bool,
    pub stderr: PathBuf,
    /// The recording (recorder) or the statistics file (master, slave).
    pub output: PathBuf,
    child: Option<Child>,
}

impl Instance {
    fn signal(&self, signal: i32) -> bool {
        match &self.child {
            // SAFETY: kill(2) on our own child, which is not yet reaped.
            Some(child) if self.status.is_none() => unsafe {
                libc::kill(child.id() as i32, signal) == 0
            },
            _ => false,
        }
    }

    fn poll(&mut self, now: Duration) {
        if self.status.is_some() {
            return;
        }
        if let Some(child) = &mut self.child
            && let Ok(Some(status)) = child.try_wait()
        {
            self.status = Some(status);
            self.ended = Some(now);
        }
    }

    pub fn alive(&self) -> bool {
        self.status.is_none()
    }
}

/// What was done, and what came of it.
#[derive(Debug, Default)]
pub struct Outcome {
    pub instances: Vec<Instance>,
    /// Faults applied and skipped (their target had already ended), by kind.
    pub applied: Vec<(Role, &'static str)>,
    pub skipped: Vec<(Role, &'static str)>,
    pub elapsed: Duration,
}

impl Outcome {
    fn current(&mut self, role: Role) -> Option<&mut Instance> {
        self.instances.iter_mut().rev().find(|i| i.role == role)
    }
}

/// The command of instance `number` of `role`: the defaults a user gets,
/// as `run.sh` starts them (the master waits for recorder and slave).
fn command(setup: &Setup, role: Role, number: usize) -> (Command, PathBuf) {
    let run = LoopFlags {
        run_id: Some(setup.run_id.clone()),
        config: setup.config.clone(),
        ..LoopFlags::default()
    };
    let file = |ext: &str| setup.dir.join(format!("{}-{number}.{ext}", role.name()));
    match role {
        Role::Recorder => {
            let output = file("mcap");
            let recorder = Recorder {
                output: output.clone(),
                run_id: Some(setup.run_id.clone()),
                config: setup.config.clone(),
                gains: setup.gains.clone(),
                ..Recorder::default()
            };
            (recorder.command_in(&setup.bin_dir), output)
        }
        Role::Slave => {
            let stats = file("json");
            let slave = Slave {
                run: LoopFlags {
                    stats_json: Some(stats.clone()),
                    ..run
                },
                gains: setup.gains.clone(),
                preset: setup.gains.is_none().then(|| "paper".into()),
                ..Slave::default()
            };
            (slave.command_in(&setup.bin_dir), stats)
        }
        Role::Master => {
            let stats = file("json");
            let master = Master {
                run: LoopFlags {
                    stats_json: Some(stats.clone()),
                    ..run
                },
                duration: Some(setup.seconds),
                wait_subscribers: Some(2),
                ..Master::default()
            };
            (master.command_in(&setup.bin_dir), stats)
        }
    }
}

fn start(setup: &Setup, role: Role, outcome: &mut Outcome, now: Duration) -> Result<(), String> {
    let number = outcome.instances.iter().filter(|i| i.role == role).count();
    let (mut command, output) = command(setup, role, number);
    let stderr = setup.dir.join(format!("{}-{number}.stderr", role.name()));
    let file = std::fs::File::create(&stderr).map_err(|e| format!("{}: {e}", stderr.display()))?;
    let child = command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .map_err(|e| {
            format!(
                "starting {} from {}: {e}",
                role.name(),
                setup.bin_dir.display()
            )
        })?;
    outcome.instances.push(Instance {
        role,
        number,
        started: now,
        ended: None,
        status: None,
        killed: false,
        hung: false,
        stderr,
        output,
        child: Some(child),
    });
    Ok(())
}

/// Applies one action; a fault on a process that has already ended is
/// counted as skipped.
fn apply(
    setup: &Setup,
    action: Action,
    outcome: &mut Outcome,
    now: Duration,
) -> Result<(), String> {
    let (role, label, signal) = match action {
        Action::Start(role) => {
            let restart = outcome.instances.iter().any(|i| i.role == role);
            if restart {
                outcome.applied.push((role, "restart"));
            }
            return start(setup, role, outcome, now);
        }
        Action::Kill(role) => (role, "kill", libc::SIGKILL),
        Action::Stop(role) => (role, "stop", libc::SIGSTOP),
        Action::Resume(role) => (role, "resume", libc::SIGCONT),
    };
    let sent = outcome
        .current(role)
        .map(|instance| {
            let sent = instance.signal(signal);
            if sent && signal == libc::SIGKILL {
                instance.killed = true;
            }
            sent
        })
        .unwrap_or(false);
    match (label, sent) {
        ("resume", _) => {}
        (_, true) => outcome.applied.push((role, label)),
        (_, false) => outcome.skipped.push((role, label)),
    }
    Ok(())
}

/// Sleeps until `until` since `t0`, noting exits meanwhile.
fn pass_time(outcome: &mut Outcome, t0: Instant, until: Duration) {
    loop {
        let now = t0.elapsed();
        for instance in &mut outcome.instances {
            instance.poll(now);
        }
        if now >= until {
            return;
        }
        std::thread::sleep((until - now).min(Duration::from_millis(5)));
    }
}

/// Runs `plan` in `setup.dir` and waits for every process.
pub fn execute(setup: &Setup, plan: &RunPlan) -> Result<Outcome, String> {
    std::fs::create_dir_all(&setup.dir).map_err(|e| format!("{}: {e}", setup.dir.display()))?;
    let mut outcome = Outcome::default();
    let t0 = Instant::now();
    let mut last = Duration::ZERO;
    for &(at_ms, action) in &plan.actions {
        let at = Duration::from_millis(at_ms);
        pass_time(&mut outcome, t0, at);
        apply(setup, action, &mut outcome, t0.elapsed())?;
        last = at;
    }
    let bound = last + Duration::from_secs_f64(setup.seconds) + END_GRACE;
    while outcome.instances.iter().any(Instance::alive) && t0.elapsed() < bound {
        pass_time(&mut outcome, t0, t0.elapsed() + Duration::from_millis(20));
    }
    for instance in outcome.instances.iter_mut().filter(|i| i.alive()) {
        instance.hung = true;
        instance.signal(libc::SIGCONT);
        instance.signal(libc::SIGKILL);
    }
    pass_time(&mut outcome, t0, t0.elapsed() + Duration::from_millis(100));
    outcome.elapsed = t0.elapsed();
    Ok(outcome)
}

/// The last lines of a file, for a failure message.
pub fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n    ")
}
