//! Starts the probe, recorder, slave and master of a soak and waits for
//! them: the probe first and last, so its record covers the whole loop.

use crate::Args;
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};
use tandem::exit::Failure;

/// Where each process of the soak left its figures.
pub struct Outputs {
    pub mcap: PathBuf,
    pub slave_json: PathBuf,
    pub master_json: PathBuf,
    pub probe_json: PathBuf,
}

fn sibling(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from(name));
    exe.with_file_name(name)
}

fn spawn(name: &str, args: &[String]) -> Result<Child, Failure> {
    start(Command::new(sibling(name)).args(args), name)
}

/// A child whose stdout is dropped: the soak prints its figures itself.
fn spawn_quiet(name: &str, args: &[String]) -> Result<Child, Failure> {
    start(
        Command::new(sibling(name))
            .args(args)
            .stdout(std::process::Stdio::null()),
        name,
    )
}

fn start(command: &mut Command, name: &str) -> Result<Child, Failure> {
    command.spawn().map_err(|e| {
        Failure::runtime(format!(
            "cannot start {name} ({}): {e}",
            sibling(name).display()
        ))
    })
}

fn wait(child: &mut Child, name: &str, limit: Duration) -> Result<(), String> {
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(status)) if status.success() => return Ok(()),
            Ok(Some(status)) => return Err(format!("{name} failed: {status}")),
            Ok(None) => {}
            Err(e) => return Err(format!("{name}: {e}")),
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            return Err(format!("{name} did not finish within {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn strings(items: &[&str]) -> Vec<String> {
    items.iter().map(|s| s.to_string()).collect()
}

/// The real-time knobs for one process, when asked for.
fn knobs(args: &Args, cpu: &str) -> Vec<String> {
    if args.rt {
        strings(&["--rt-priority", "50", "--cpu", cpu])
    } else {
        Vec::new()
    }
}

/// The soak's slave: the defaults but for the watchdog and the deadline.
fn slave_args(args: &Args, run_id: &str, outputs: &Outputs) -> Vec<String> {
    let period_us = (1e6 / args.rate).round() as u64;
    let watchdog_periods = args.rate.ceil().to_string();
    let own = strings(&[
        "--preset",
        "paper",
        "--stats-json",
        &outputs.slave_json.display().to_string(),
        // A second of periods: a master missing that long is a fault of the
        // code; the host's stalls (up to 110 ms seen here) are the tail
        // gate's to judge, with the probe.
        "--watchdog-periods",
        &watchdog_periods,
        // The digital loop's own deadline: v_k must be out before tick k+1.
        "--deadline-us",
        &period_us.to_string(),
    ]);
    [loop_args(args, run_id), own].concat()
}

/// What master and slave of a soak share: run id, rate, duration.
fn loop_args(args: &Args, run_id: &str) -> Vec<String> {
    let (rate, seconds) = (args.rate.to_string(), args.seconds.to_string());
    strings(&["--run-id", run_id, "--rate", &rate, "--duration", &seconds])
}

fn master_args(args: &Args, run_id: &str, outputs: &Outputs) -> Vec<String> {
    let own = strings(&[
        "--wait-subscribers",
        "2",
        "--stats-json",
        &outputs.master_json.display().to_string(),
    ]);
    [loop_args(args, run_id), own].concat()
}

pub fn run(args: &Args, run_id: &str) -> Result<Outputs, Failure> {
    let out = &args.out;
    let outputs = Outputs {
        mcap: out.join("soak.mcap"),
        slave_json: out.join("slave.json"),
        master_json: out.join("master.json"),
        probe_json: out.join("probe.json"),
    };
    let (rate, seconds) = (args.rate.to_string(), args.seconds.to_string());
    println!(
        "tandem-soak: {seconds} s at {rate} Hz, run id {run_id}, output {}",
        out.display()
    );
    // The probe outlives the loop by its margin; SIGTERM ends it after.
    let mut probe = spawn_quiet(
        "tandem-probe",
        &strings(&[
            "--rate",
            &rate,
            "--seconds",
            &(args.seconds + 120.0).to_string(),
            "--json",
            &outputs.probe_json.display().to_string(),
        ]),
    )?;
    std::thread::sleep(Duration::from_millis(200));
    let mut recorder = spawn(
        "tandem-recorder",
        &strings(&[
            "record",
            "-o",
            &outputs.mcap.display().to_string(),
            "--run-id",
            run_id,
            "--preset",
            "paper",
            "--rate",
            &rate,
        ]),
    )?;
    let mut slave = spawn(
        "tandem-slave",
        &[slave_args(args, run_id, &outputs), knobs(args, "1")].concat(),
    )?;
    let mut master = spawn(
        "tandem-master",
        &[master_args(args, run_id, &outputs), knobs(args, "0")].concat(),
    )?;
    let limit = Duration::from_secs_f64(args.seconds + 60.0);
    let mut failures: Vec<String> = [
        wait(&mut master, "tandem-master", limit),
        wait(&mut slave, "tandem-slave", limit),
        wait(&mut recorder, "tandem-recorder", limit),
    ]
    .into_iter()
    .filter_map(Result::err)
    .collect();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(probe.id() as i32, libc::SIGTERM) };
    if let Err(e) = wait(&mut probe, "tandem-probe", Duration::from_secs(30)) {
        failures.push(e);
    }
    if failures.is_empty() {
        Ok(outputs)
    } else {
        Err(Failure::runtime(format!(
            "a process of the soak failed: {}",
            failures.join("; ")
        )))
    }
}
