//! Prints the reference digital loop's trajectory as CSV, one row per tick.
//!
//! `cargo run --release --example simulate -- --gains paper|comparison|FILE [--config FILE]`

use clap::Parser;
use std::io::Write;
use std::path::PathBuf;
use tandem::exit::{Failure, run_main};
use tandem::sim::{Simulation, Tick};
use tandem::{Config, FingerprintCheck};

#[derive(Parser)]
#[command(about = "Print the reference simulation of the digital loop as CSV")]
struct Args {
    /// `paper`, `comparison`, or a gains file.
    #[arg(long)]
    gains: String,
    /// Scenario TOML (default: the paper's §4.2 scenario).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Accept a gains file made for other plant parameters.
    #[arg(long)]
    allow_plant_mismatch: bool,
}

fn main() -> std::process::ExitCode {
    run_main("simulate", || {
        let args = Args::parse();
        let config = Config::load_or_paper(args.config.as_deref())?;
        let check = if args.allow_plant_mismatch {
            FingerprintCheck::Override
        } else {
            FingerprintCheck::Enforce
        };
        let gains = tandem::gains::resolve(&args.gains, &config.plant, check)?;
        let stdout = std::io::stdout();
        let mut out = std::io::BufWriter::new(stdout.lock());
        let write_error = |e: std::io::Error| Failure::runtime(format!("writing CSV: {e}"));
        writeln!(out, "{}", Tick::CSV_HEADER).map_err(write_error)?;
        for tick in Simulation::new(&config, gains.k) {
            writeln!(out, "{}", tick.csv_row()).map_err(write_error)?;
        }
        out.flush().map_err(write_error)
    })
}
