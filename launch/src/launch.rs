//! Typed launchers: each binary's flags as struct fields (`None` and
//! `false` leave the binary's default), turned into one argv in one place.
//! Values go out as `--flag=value`, so negative numbers and NaN reach the
//! binary's own validation instead of clap's flag parsing.

use crate::process::Proc;
use std::ffi::OsString;
use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
pub use tandem_runtime::wait::WaitKind;

/// Builds an argv from fields.
#[derive(Default)]
struct Argv(Vec<OsString>);

impl Argv {
    fn word(&mut self, word: impl Into<OsString>) -> &mut Self {
        self.0.push(word.into());
        self
    }

    fn switch(&mut self, name: &str, on: bool) -> &mut Self {
        if on {
            self.word(format!("--{name}"));
        }
        self
    }

    fn value<T: Display>(&mut self, name: &str, value: &Option<T>) -> &mut Self {
        if let Some(value) = value {
            self.word(format!("--{name}={value}"));
        }
        self
    }

    fn path(&mut self, name: &str, value: &Option<PathBuf>) -> &mut Self {
        if let Some(path) = value {
            let mut flag = OsString::from(format!("--{name}="));
            flag.push(path);
            self.word(flag);
        }
        self
    }
}

/// A binary and its argv; where the binary lives is the caller's choice.
pub trait Launch {
    const BINARY: &'static str;

    fn argv(&self) -> Vec<OsString>;

    /// The command for the binary in `dir`.
    fn command_in(&self, dir: &Path) -> Command {
        let mut command = Command::new(dir.join(Self::BINARY));
        command.args(self.argv());
        command
    }

    /// The release binary (built once per test process).
    fn command(&self) -> Command {
        self.command_in(crate::binaries::release_dir())
    }

    /// Started with stdout dropped and stderr shown with the test's output.
    fn spawn(&self) -> Proc {
        let child = self
            .command()
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {}: {e}", Self::BINARY));
        Proc::new(Self::BINARY, child)
    }

    /// Started with stderr piped, to read once it has ended.
    fn spawn_piped(&self) -> Proc {
        crate::process::spawn_piped(Self::BINARY, self.command())
    }

    /// Run to the end, output captured.
    fn output(&self) -> Output {
        self.command()
            .output()
            .unwrap_or_else(|e| panic!("running {}: {e}", Self::BINARY))
    }
}

/// The flags master and slave share (`tandem_runtime::cli::RunArgs`).
#[derive(Debug, Clone, Default)]
pub struct LoopFlags {
    pub run_id: Option<String>,
    pub config: Option<PathBuf>,
    pub stats_json: Option<PathBuf>,
    pub wait: Option<WaitKind>,
    pub spin_us: Option<u64>,
    pub wait_quantile: Option<f64>,
    pub rt_priority: Option<u8>,
    pub cpu: Option<usize>,
    pub no_mlockall: bool,
    pub hold_cpu_dma_latency: bool,
    /// Words passed as they are, after the typed flags: only for tests of
    /// text no typed field can hold (`--peer-timeout-ms=-1`).
    pub raw: Vec<String>,
}

impl LoopFlags {
    pub fn run(run_id: &str) -> Self {
        Self {
            run_id: Some(run_id.into()),
            ..Self::default()
        }
    }

    fn push(&self, argv: &mut Argv) {
        argv.value("run-id", &self.run_id)
            .path("config", &self.config)
            .path("stats-json", &self.stats_json)
            .value("wait", &self.wait)
            .value("spin-us", &self.spin_us)
            .value("wait-quantile", &self.wait_quantile)
            .value("rt-priority", &self.rt_priority)
            .value("cpu", &self.cpu)
            .switch("no-mlockall", self.no_mlockall)
            .switch("hold-cpu-dma-latency", self.hold_cpu_dma_latency);
        for word in &self.raw {
            argv.word(word);
        }
    }
}

/// `tandem-master`.
#[derive(Debug, Clone, Default)]
pub struct Master {
    pub run: LoopFlags,
    pub rate: Option<f64>,
    pub duration: Option<f64>,
    pub lockstep: bool,
    pub wait_subscribers: Option<u64>,
    pub wait_timeout: Option<f64>,
    pub peer_timeout_ms: Option<u64>,
}

impl Master {
    /// The defaults on run `run_id`.
    pub fn new(run_id: &str) -> Self {
        Self {
            run: LoopFlags::run(run_id),
            ..Self::default()
        }
    }

    /// The same launch, writing `--stats-json` to `path`.
    pub fn writing_stats(mut self, path: &Path) -> Self {
        self.run.stats_json = Some(path.to_path_buf());
        self
    }
}

impl Launch for Master {
    const BINARY: &'static str = "tandem-master";

    fn argv(&self) -> Vec<OsString> {
        let mut argv = Argv::default();
        self.run.push(&mut argv);
        argv.value("rate", &self.rate)
            .value("duration", &self.duration)
            .switch("lockstep", self.lockstep)
            .value("wait-subscribers", &self.wait_subscribers)
            .value("wait-timeout", &self.wait_timeout)
            .value("peer-timeout-ms", &self.peer_timeout_ms);
        argv.0
    }
}

/// `tandem-slave`.
#[derive(Debug, Clone, Default)]
pub struct Slave {
    pub run: LoopFlags,
    pub gains: Option<PathBuf>,
    pub preset: Option<String>,
    pub allow_plant_mismatch: bool,
    pub rate: Option<f64>,
    pub duration: Option<f64>,
    pub deadline_us: Option<u64>,
    pub trace: Option<PathBuf>,
    pub start_timeout: Option<f64>,
    pub watchdog_periods: Option<u64>,
    pub safe_input: Option<String>,
    pub late_input: Option<tandem_runtime::late_input::LateInput>,
    pub peer_timeout_ms: Option<u64>,
}

impl Slave {
    /// The defaults on run `run_id`, no gain chosen yet.
    pub fn new(run_id: &str) -> Self {
        Self {
            run: LoopFlags::run(run_id),
            ..Self::default()
        }
    }

    /// The defaults with the paper's gain, on run `run_id`.
    pub fn paper(run_id: &str) -> Self {
        Self::preset(run_id, "paper")
    }

    pub fn preset(run_id: &str, preset: &str) -> Self {
        Self {
            run: LoopFlags::run(run_id),
            preset: Some(preset.into()),
            ..Self::default()
        }
    }

    /// The same launch, writing `--stats-json` to `path`.
    pub fn writing_stats(mut self, path: &Path) -> Self {
        self.run.stats_json = Some(path.to_path_buf());
        self
    }
}

impl Launch for Slave {
    const BINARY: &'static str = "tandem-slave";

    fn argv(&self) -> Vec<OsString> {
        let mut argv = Argv::default();
        self.run.push(&mut argv);
        argv.path("gains", &self.gains)
            .value("preset", &self.preset)
            .switch("allow-plant-mismatch", self.allow_plant_mismatch)
            .value("rate", &self.rate)
            .value("duration", &self.duration)
            .value("deadline-us", &self.deadline_us)
            .path("trace", &self.trace)
            .value("start-timeout", &self.start_timeout)
            .value("watchdog-periods", &self.watchdog_periods)
            .value("safe-input", &self.safe_input)
            .value("late-input", &self.late_input)
            .value("peer-timeout-ms", &self.peer_timeout_ms);
        argv.0
    }
}

/// `tandem-recorder record`.
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    pub output: PathBuf,
    pub run_id: Option<String>,
    pub config: Option<PathBuf>,
    pub rate: Option<f64>,
    pub gains: Option<PathBuf>,
    pub preset: Option<String>,
    pub allow_plant_mismatch: bool,
    pub idle_timeout: Option<f64>,
    pub start_timeout: Option<f64>,
    /// `--live ADDR`: serve the run over the Foxglove WebSocket protocol.
    pub live: Option<String>,
    pub progress: bool,
    pub duration: Option<f64>,
    /// `--split-seconds`: a new part of the recording this often.
    pub split_seconds: Option<f64>,
    /// `--format`: `json` (v1) or `protobuf` (v2).
    pub format: Option<String>,
}

impl Recorder {
    /// Records run `run_id` into `output`.
    pub fn new(run_id: &str, output: PathBuf) -> Self {
        Self {
            output,
            run_id: Some(run_id.into()),
            ..Self::default()
        }
    }
}

impl Launch for Recorder {
    const BINARY: &'static str = "tandem-recorder";

    fn argv(&self) -> Vec<OsString> {
        let mut argv = Argv::default();
        argv.word("record")
            .path("output", &Some(self.output.clone()))
            .value("run-id", &self.run_id)
            .path("config", &self.config)
            .value("rate", &self.rate)
            .path("gains", &self.gains)
            .value("preset", &self.preset)
            .switch("allow-plant-mismatch", self.allow_plant_mismatch)
            .value("idle-timeout", &self.idle_timeout)
            .value("start-timeout", &self.start_timeout)
            .value("live", &self.live)
            .switch("progress", self.progress)
            .value("duration", &self.duration)
            .value("split-seconds", &self.split_seconds)
            .value("format", &self.format);
        argv.0
    }
}

/// `tandem-recorder report`.
#[derive(Debug, Clone, Default)]
pub struct Report {
    pub files: Vec<PathBuf>,
    pub out: Option<PathBuf>,
    pub json: bool,
}

impl Launch for Report {
    const BINARY: &'static str = "tandem-recorder";

    fn argv(&self) -> Vec<OsString> {
        let mut argv = Argv::default();
        argv.word("report")
            .path("out", &self.out)
            .switch("json", self.json);
        for file in &self.files {
            argv.word(file);
        }
        argv.0
    }
}

/// `tandem-probe`.
#[derive(Debug, Clone, Default)]
pub struct Probe {
    pub rate: Option<f64>,
    pub seconds: Option<f64>,
    pub wait: Option<WaitKind>,
    pub spin_us: Option<u64>,
    pub wait_quantile: Option<f64>,
    pub phase: Option<f64>,
    pub every: Option<u64>,
    pub stall_us: Option<u64>,
    pub cpus: Vec<usize>,
    pub no_mlockall: bool,
    pub quiet: bool,
    pub rt_priority: Option<u8>,
    pub hold_cpu_dma_latency: bool,
    pub json: Option<PathBuf>,
}

impl Launch for Probe {
    const BINARY: &'static str = "tandem-probe";

    fn argv(&self) -> Vec<OsString> {
        let cpus = (!self.cpus.is_empty()).then(|| {
            let list: Vec<String> = self.cpus.iter().map(usize::to_string).collect();
            list.join(",")
        });
        let mut argv = Argv::default();
        argv.value("rate", &self.rate)
            .value("seconds", &self.seconds)
            .value("wait", &self.wait)
            .value("spin-us", &self.spin_us)
            .value("wait-quantile", &self.wait_quantile)
            .value("phase", &self.phase)
            .value("every", &self.every)
            .value("stall-us", &self.stall_us)
            .value("cpus", &cpus)
            .switch("no-mlockall", self.no_mlockall)
            .switch("quiet", self.quiet)
            .value("rt-priority", &self.rt_priority)
            .switch("hold-cpu-dma-latency", self.hold_cpu_dma_latency)
            .path("json", &self.json);
        argv.0
    }
}
