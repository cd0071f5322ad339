//! The loop-as-it-runs certificates on the command line: `certify
//! --sampled`, `--held N,...`, `--max-held-for-rate R` for one gain, and
//! `robustness` for the four gains side by side.

use crate::{positive, solver_failure};
use tandem_cli::Failure;
use tandem_cli::certificate::{HeldRate, LoopCertificate, MaxHeld};
use tandem_synth::outcome::matrix_rows;
use tandem_synth::sampled;

/// Largest N a flag takes: the held certificate has 2 (N + 1) LMIs.
pub const MAX_HELD: usize = 2000;

#[derive(clap::Args)]
pub struct LoopArgs {
    /// Also certify the sampled loop: the decay rate of on-time answers at
    /// --rate, from the zero-order-hold error maps (docs/model.md, "The loop as
    /// it runs").
    #[arg(long)]
    pub sampled: bool,
    /// Loop rate for --sampled, --held and --max-held-for-rate (Hz;
    /// default: the config's).
    #[arg(long, allow_hyphen_values = true)]
    pub rate: Option<f64>,
    /// The rate certified when at most N consecutive answers are late and
    /// their ticks hold the previous input, for each N given.
    #[arg(long, value_delimiter = ',')]
    pub held: Vec<usize>,
    /// The most consecutive held ticks that still certify this decay rate
    /// (1/s), by bisection on N up to 2000.
    #[arg(long, allow_hyphen_values = true)]
    pub max_held_for_rate: Option<f64>,
}

impl LoopArgs {
    pub fn asked(&self) -> bool {
        self.sampled || !self.held.is_empty() || self.max_held_for_rate.is_some()
    }
}

/// The loop rate a flag or the config gives, checked.
pub fn loop_rate(flag: Option<f64>, config_rate: f64) -> Result<f64, Failure> {
    match flag {
        Some(hz) if hz.is_finite() && hz > 0.0 && hz <= tandem::config::MAX_RATE_HZ => Ok(hz),
        Some(hz) => Err(Failure::usage(format!(
            "--rate must be > 0 and at most {} Hz, got {hz}",
            tandem::config::MAX_RATE_HZ
        ))),
        None => Ok(config_rate),
    }
}

pub fn check_held(held: &[usize]) -> Result<(), Failure> {
    match held.iter().find(|&&n| n > MAX_HELD) {
        Some(n) => Err(Failure::usage(format!(
            "--held: at most {MAX_HELD} consecutive held ticks, got {n}"
        ))),
        None => Ok(()),
    }
}

/// The certificates `args` asks for.
/// `maps_at(period)` gives the object's error maps under the gain.
pub fn certify_loop(
    maps_at: impl Fn(f64) -> sampled::LoopMaps,
    args: &LoopArgs,
    config_rate: f64,
) -> Result<LoopCertificate, Failure> {
    let rate_hz = loop_rate(args.rate, config_rate)?;
    check_held(&args.held)?;
    let maps = maps_at(1.0 / rate_hz);
    let mut out = LoopCertificate {
        loop_rate_hz: rate_hz,
        sampled_decay_rate: None,
        sampled_certificate_p: None,
        held: Vec::new(),
        max_held_for_rate: None,
    };
    if args.sampled {
        let found = sampled::sampled_decay_rate(&maps).map_err(solver_failure)?;
        out.sampled_decay_rate = Some(found.as_ref().map(|(r, _)| *r));
        out.sampled_certificate_p = Some(found.as_ref().map(|(_, p)| matrix_rows(p)));
    }
    if !args.held.is_empty() {
        let found = sampled::held_curve(&maps, &args.held).map_err(solver_failure)?;
        out.held = args
            .held
            .iter()
            .zip(found)
            .map(|(n, found)| HeldRate {
                max_held: *n as u64,
                certified_rate: found.as_ref().map(|(rate, _)| *rate),
                certificate_p: found.as_ref().map(|(_, p)| matrix_rows(p)),
            })
            .collect();
    }
    if let Some(rate) = args.max_held_for_rate {
        let rate = positive("alpha", rate)
            .map_err(|_| Failure::usage(format!("--max-held-for-rate must be > 0, got {rate}")))?;
        let n = sampled::max_held_for_rate(&maps, rate, MAX_HELD).map_err(solver_failure)?;
        out.max_held_for_rate = Some(MaxHeld {
            rate,
            max_held: n.map(|n| n as u64),
            limit: MAX_HELD as u64,
        });
    }
    Ok(out)
}

/// The same, for people.
pub fn print_loop(found: &LoopCertificate) {
    let hz = found.loop_rate_hz;
    let rate = |r: Option<f64>| match r {
        Some(r) => format!("{r:.6} 1/s"),
        None => "none (no common quadratic P even at rate 0)".into(),
    };
    if let Some(r) = found.sampled_decay_rate {
        println!(
            "sampled loop at {hz} Hz, answers on time: certified decay rate {}",
            rate(r)
        );
    }
    for row in &found.held {
        println!(
            "at most {} consecutive held ticks at {hz} Hz: certified rate {}",
            row.max_held,
            rate(row.certified_rate)
        );
    }
    if let Some(m) = &found.max_held_for_rate {
        match m.max_held {
            Some(n) if n == m.limit => println!(
                "rate {} 1/s holds with {n} or more consecutive held ticks (searched up to {MAX_HELD})",
                m.rate
            ),
            Some(n) => println!(
                "rate {} 1/s holds with at most {n} consecutive held ticks",
                m.rate
            ),
            None => println!(
                "rate {} 1/s is not certified even with every answer on time",
                m.rate
            ),
        }
    }
}
