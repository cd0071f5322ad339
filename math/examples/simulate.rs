//! Prints the reference digital loop's trajectory as CSV, one row per tick.
//!
//! `cargo run --release --example simulate -- (--preset paper|comparison | --gains FILE) [--config FILE]`

use clap::Parser;
use std::io::Write;
use std::path::PathBuf;
use tandem::loop_sim::{Dimensions, LoopSimulation};
use tandem::run_config::RunConfig;
use tandem_cli::GainArgs;
use tandem_cli::{Failure, run_main};

#[derive(Parser)]
#[command(about = "Print the reference simulation of the digital loop as CSV")]
struct Args {
    #[command(flatten)]
    gain: GainArgs,
    /// Scenario TOML (default: the paper's §4.2 scenario).
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    run_main("simulate", || {
        let args = Args::parse();
        let run = RunConfig::load_or_paper(args.config.as_deref())?;
        let gain = args.gain.require_for(&run)?;
        let stdout = std::io::stdout();
        let mut out = std::io::BufWriter::new(stdout.lock());
        let write_error = |e: std::io::Error| Failure::runtime(format!("writing CSV: {e}"));
        let dims = Dimensions::of(&run);
        let k = gain.k;
        writeln!(out, "{}", dims.csv_header()).map_err(write_error)?;
        for tick in LoopSimulation::new(&run, &k) {
            writeln!(out, "{}", dims.csv_row(&tick)).map_err(write_error)?;
        }
        out.flush().map_err(write_error)
    })
}
