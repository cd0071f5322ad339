//! `tandem-chaos`: many short runs of master, slave and recorder with
//! seeded faults (SIGKILL, SIGSTOP/SIGCONT of random length, restart) on
//! random processes at random times, the start included; after each run,
//! the invariants of `check`. Any seed replays: `--seed S [--only N]`.

mod check;
mod run;

use clap::Parser;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;
use tandem_chaos::plan;
use tandem_chaos::summary::{RunResult, Summary};
use tandem_cli::{Exit, Failure, run_main};

#[derive(Parser, Debug)]
#[command(
    name = "tandem-chaos",
    version,
    about = "Seeded faults over many short runs, and the invariants after each",
    after_help = Exit::help(&[Exit::Ok, Exit::Runtime, Exit::Usage, Exit::CheckFailed]),
)]
struct Args {
    /// How many runs.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    runs: u64,
    /// Length of each run (the master's --duration, s).
    #[arg(long, default_value_t = 5.0, value_parser = tandem_runtime::cli::timeout_seconds)]
    seconds: f64,
    /// The schedule's seed (default: from the clock; printed either way).
    #[arg(long)]
    seed: Option<u64>,
    /// Only run number N of the seed (to replay one that failed).
    #[arg(long)]
    only: Option<u64>,
    /// Where the binaries are (default: beside this one).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Where each run's files go; a run that passes is removed.
    #[arg(long, default_value = "target/tandem-chaos")]
    out: PathBuf,
    /// Keep the files of runs that passed too.
    #[arg(long)]
    keep: bool,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// What the processes run (default: the paper's §4.2): the family's
    /// named parameters, or `model = "PATH"` naming a model file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The slave's and recorder's gains file (default: the paper's
    /// published K); a model's run needs one.
    #[arg(long)]
    gains: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    run_main("tandem-chaos", || chaos(Args::parse()))
}

fn seed_from_clock() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(1)
}

fn chaos(args: Args) -> Result<(), Failure> {
    let seed = args.seed.unwrap_or_else(seed_from_clock);
    let bin_dir = args
        .bin_dir
        .clone()
        .unwrap_or_else(tandem_launch::binaries::beside_current_exe);
    for name in ["tandem-master", "tandem-slave", "tandem-recorder"] {
        if !bin_dir.join(name).is_file() {
            return Err(Failure::usage(format!(
                "--bin-dir {}: no {name} there (cargo build --release first)",
                bin_dir.display()
            )));
        }
    }
    tandem_cli::gain::check_run_files(args.config.as_deref(), args.gains.as_deref())?;
    let indices: Vec<u64> = match args.only {
        Some(index) => vec![index],
        None => (0..args.runs).collect(),
    };
    eprintln!(
        "tandem-chaos: seed {seed}, {} runs of {} s (replay one: --seed {seed} --only N)",
        indices.len(),
        args.seconds
    );
    let started = Instant::now();
    let mut results = Vec::new();
    for &index in &indices {
        let result = one_run(&args, &bin_dir, seed, index)?;
        results.push(result);
        let tally = Tally::of(&results, indices.len(), started.elapsed().as_secs_f64());
        print_result(results.last().expect("just pushed"), &tally);
    }
    let swept = final_sweep(seed, &results);
    summarize(
        &args,
        seed,
        &results,
        &swept,
        started.elapsed().as_secs_f64(),
    )
}

/// The run id of run `index`: unique to this process, within 48 characters.
fn run_id(seed: u64, index: u64) -> String {
    format!(
        "chaos-{}-{:x}-{index}",
        std::process::id(),
        seed & 0xffff_ffff
    )
}

fn one_run(
    args: &Args,
    bin_dir: &std::path::Path,
    seed: u64,
    index: u64,
) -> Result<RunResult, Failure> {
    let plan = plan::plan(seed, index, args.seconds);
    let setup = run::Setup {
        bin_dir: bin_dir.to_path_buf(),
        dir: args.out.join(format!("{seed}-{index}")),
        run_id: run_id(seed, index),
        seconds: args.seconds,
        config: args.config.clone(),
        gains: args.gains.clone(),
    };
    let outcome = run::execute(&setup, &plan).map_err(Failure::runtime)?;
    let mut failures: Vec<String> = outcome
        .instances
        .iter()
        .filter_map(check::ending_failure)
        .collect();
    for instance in &outcome.instances {
        let out = setup.dir.join(format!("report-{}", instance.number));
        failures.extend(check::report_failure(bin_dir, instance, &out));
    }
    failures.extend(check::stream_failures(&outcome));
    let left = check::leftovers(&setup.run_id);
    let left_for_sweep = if left.is_empty() {
        0
    } else if check::ended_by_a_kill(&outcome) {
        left.len()
    } else {
        failures.push(format!(
            "left behind by processes that ended by themselves: {left:?}"
        ));
        0
    };
    if failures.is_empty() && !args.keep {
        let _ = std::fs::remove_dir_all(&setup.dir);
    }
    Ok(RunResult {
        index,
        faults: plan.faults,
        failures,
        left_for_sweep,
        seconds: outcome.elapsed.as_secs_f64(),
    })
}

/// Where the whole chaos run stands after a run: its status line.
struct Tally {
    done: usize,
    total: usize,
    failed: usize,
    elapsed_s: f64,
}

impl Tally {
    fn of(results: &[RunResult], total: usize, elapsed_s: f64) -> Self {
        Self {
            done: results.len(),
            total,
            failed: results.iter().filter(|r| !r.failures.is_empty()).count(),
            elapsed_s,
        }
    }
}

fn print_result(result: &RunResult, tally: &Tally) {
    let faults: Vec<String> = result
        .faults
        .iter()
        .map(|f| {
            let detail = match f.kind {
                plan::FaultKind::Kill => String::new(),
                plan::FaultKind::Stop { ms } => format!(" for {ms} ms"),
                plan::FaultKind::Restart { after_ms } => format!(" after {after_ms} ms"),
            };
            format!(
                "{} {} at {} ms{detail}",
                f.target.name(),
                f.kind.label(),
                f.at_ms
            )
        })
        .collect();
    let verdict = if result.failures.is_empty() {
        "ok".to_string()
    } else {
        format!("FAILED:\n  - {}", result.failures.join("\n  - "))
    };
    eprintln!(
        "run {} ({} of {}, {:.0} s so far, {} failed): [{}] {:.1} s: {verdict}",
        result.index,
        tally.done,
        tally.total,
        tally.elapsed_s,
        tally.failed,
        faults.join("; "),
        result.seconds
    );
}

/// A process of a fresh run id sweeps its user's dead runs; after it,
/// nothing of any run may be left.
fn final_sweep(seed: u64, results: &[RunResult]) -> Vec<String> {
    if results.iter().any(|r| r.left_for_sweep > 0) {
        // A sweep leaves a run alone until its files have settled.
        std::thread::sleep(tandem_runtime::sweep::SETTLED + std::time::Duration::from_secs(1));
    }
    let sweeper = format!("chaos-{}-sweep", std::process::id());
    if let Ok(run) = tandem_runtime::wire::RunId::new(&sweeper)
        && let Ok(transport) = tandem_runtime::transport::Transport::open(&run, "tandem-chaos")
    {
        drop(transport);
    }
    results
        .iter()
        .flat_map(|r| check::leftovers(&run_id(seed, r.index)))
        .chain(check::leftovers(&sweeper))
        .collect()
}

fn summarize(
    args: &Args,
    seed: u64,
    results: &[RunResult],
    swept: &[String],
    seconds: f64,
) -> Result<(), Failure> {
    let mut by_kind: BTreeMap<String, u64> = BTreeMap::new();
    for fault in results.iter().flat_map(|r| &r.faults) {
        *by_kind
            .entry(format!("{} {}", fault.target.name(), fault.kind.label()))
            .or_default() += 1;
    }
    let failed: Vec<u64> = results
        .iter()
        .filter(|r| !r.failures.is_empty())
        .map(|r| r.index)
        .collect();
    let faults: u64 = by_kind.values().sum();
    let kinds: Vec<String> = by_kind.iter().map(|(k, n)| format!("{k} {n}")).collect();
    eprintln!(
        "tandem-chaos: seed {seed}: {} runs, {faults} faults ({}), {} failed {failed:?}, {:.0} s; \
         left for the sweep by killed runs: {}; left after it: {}",
        results.len(),
        kinds.join(", "),
        failed.len(),
        seconds,
        results.iter().map(|r| r.left_for_sweep).sum::<usize>(),
        swept.len()
    );
    if let Some(path) = &args.json {
        let summary = Summary {
            seed,
            runs: results.len(),
            faults,
            faults_by_kind: by_kind.clone(),
            failed_runs: failed.clone(),
            left_after_sweep: swept.to_vec(),
            results: results.to_vec(),
            seconds,
        };
        tandem_runtime::cli::write_json(path, &summary)?;
    }
    if !failed.is_empty() || !swept.is_empty() {
        return Err(Failure::new(
            Exit::CheckFailed,
            format!(
                "{} of {} runs broke an invariant{}: replay with --seed {seed} --only N",
                failed.len(),
                results.len(),
                if swept.is_empty() {
                    String::new()
                } else {
                    format!(", {} files left after the sweep", swept.len())
                }
            ),
        ));
    }
    Ok(())
}
