//! Command-line pieces every loop process shares, so the flags mean the same
//! everywhere.

use crate::wire::RunId;
use std::path::{Path, PathBuf};
use tandem_cli::Failure;

/// Flags common to the loop processes.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario TOML (default: the paper's §4.2).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Namespace of this run: iceoryx2 prefix and service names.
    #[arg(long, default_value = "default")]
    pub run_id: String,
    /// Write the final statistics as JSON to this file.
    #[arg(long)]
    pub stats_json: Option<PathBuf>,
    #[command(flatten)]
    pub wait: WaitArgs,
    #[command(flatten)]
    pub realtime: crate::realtime::RealtimeArgs,
}

/// The wait policy of a loop (master, slave, and the probe that stands in
/// for them).
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub struct WaitArgs {
    /// How long to spin before each expected event: adaptive (a running
    /// quantile of this machine's wake-up lateness, +10 µs, within 10 µs..
    /// 300 µs and at most half the period) or fixed (--spin-us, default 300).
    #[arg(long, value_enum)]
    pub wait: Option<crate::wait::WaitKind>,
    /// The fixed policy's spin (µs); alone it means --wait fixed.
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=100_000))]
    pub spin_us: Option<u64>,
    /// The adaptive policy's quantile of wake-up lateness to cover
    /// (0.5..=0.999; default 0.9).
    #[arg(long, value_parser = wait_quantile)]
    pub wait_quantile: Option<f64>,
}

impl WaitArgs {
    /// The policy for a loop of `period_ns`, or which flags clash.
    pub fn spin(&self, period_ns: u64) -> Result<crate::wait::Spin, String> {
        let choice = crate::wait::WaitChoice {
            wait: self.wait,
            spin_us: self.spin_us,
            quantile: self.wait_quantile,
        };
        crate::wait::Spin::from_flags(choice, period_ns)
    }
}

fn wait_quantile(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if (0.5..=0.999).contains(&value) {
        Ok(value)
    } else {
        Err(format!("must be within 0.5..=0.999, got {text}"))
    }
}

impl RunArgs {
    /// Checks the output files before the run starts.
    pub fn check_outputs(&self) -> Result<(), Failure> {
        match &self.stats_json {
            Some(path) => check_output("--stats-json", path),
            None => Ok(()),
        }
    }

    /// The wait policy for a loop of `period_ns`.
    pub fn spin(&self, period_ns: u64) -> Result<crate::wait::Spin, Failure> {
        self.wait.spin(period_ns).map_err(Failure::usage)
    }

    pub fn run_id(&self) -> Result<RunId, Failure> {
        RunId::new(&self.run_id).map_err(|e| Failure::usage(format!("--run-id: {e}")))
    }

    /// The config file of either kind (the family's or one naming a model
    /// file) with `rate`/`duration` overrides, validated again.
    pub fn run_config(
        &self,
        rate: Option<f64>,
        duration: Option<f64>,
    ) -> Result<tandem::run_config::RunConfig, Failure> {
        let mut run = tandem::run_config::RunConfig::load_or_paper(self.config.as_deref())?;
        let timing = run.timing_mut();
        if let Some(rate) = rate {
            timing.rate_hz = rate;
        }
        if let Some(duration) = duration {
            timing.duration_s = duration;
        }
        run.validate()
            .map_err(|e| Failure::usage(format!("{e} (after --rate/--duration)")))?;
        Ok(run)
    }
}

/// Writes a report as JSON to a file, naming the file on failure.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))
}

/// Longest timeout any flag takes (s): a day. Past it a deadline in
/// nanoseconds is still exact, and nothing in a run waits that long.
pub const MAX_TIMEOUT_S: f64 = 86_400.0;

/// A timeout flag in seconds: finite, > 0, at most [`MAX_TIMEOUT_S`]
/// (clap names the flag and exits 2 on anything else).
pub fn timeout_seconds(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if value.is_finite() && value > 0.0 && value <= MAX_TIMEOUT_S {
        Ok(value)
    } else {
        Err(format!(
            "must be > 0 and at most {MAX_TIMEOUT_S} s, got {text}"
        ))
    }
}

/// Seconds as nanoseconds, for a value [`timeout_seconds`] accepted.
pub fn seconds_to_ns(seconds: f64) -> u64 {
    (seconds * 1e9).round() as u64
}

pub use tandem_cli::{GainArgs, check_output};

/// A loop rate flag (Hz), within the rates a config accepts.
pub fn rate_hz(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a rate"))?;
    let (min, max) = (tandem::config::MIN_RATE_HZ, tandem::config::MAX_RATE_HZ);
    if (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(format!("must be within {min}..{max} Hz, got {text}"))
    }
}
