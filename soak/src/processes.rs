//! Starts the probe, recorder, slave and master of a soak and waits for
//! them: the probe first and last, so its record covers the whole loop.

use crate::Args;
use std::path::PathBuf;
use std::time::Duration;
use tandem_cli::Failure;
use tandem_launch::launch::{Launch, LoopFlags, Master, Probe, Recorder, Slave};
use tandem_launch::{Proc, binaries};

/// Where each process of the soak left its figures.
pub struct Outputs {
    pub mcap: PathBuf,
    pub slave_json: PathBuf,
    pub master_json: PathBuf,
    pub probe_json: PathBuf,
    /// Each process's resident memory over the run.
    pub residents: Vec<crate::memory::Resident>,
}

/// The probe wakes at most this often per CPU. Faster, its spin takes the
/// CPU that master, slave and recorder need: at 10 kHz on 2 vCPUs, probing
/// every period starved the recorder (86 % of the samples lost).
const PROBE_MAX_HZ: f64 = 1000.0;

/// Starts a launcher's binary beside this one (target/release/ in CI).
fn start<L: Launch>(launch: &L, quiet: bool) -> Result<Proc, Failure> {
    let dir = binaries::beside_current_exe();
    let mut command = launch.command_in(&dir);
    if quiet {
        command.stdout(std::process::Stdio::null());
    }
    let child = command.spawn().map_err(|e| {
        Failure::runtime(format!(
            "cannot start {} ({}): {e}",
            L::BINARY,
            dir.join(L::BINARY).display()
        ))
    })?;
    Ok(Proc::new(L::BINARY, child))
}

/// Waits for a clean exit; a failure or a hang is the message.
fn wait(process: &mut Proc, limit: Duration) -> Result<(), String> {
    let status = process.wait_within(limit)?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{} failed: {status}", process.name))
    }
}

/// The real-time knobs for one process, when asked for.
fn knobs(args: &Args, run: LoopFlags, cpu: usize) -> LoopFlags {
    if args.rt {
        LoopFlags {
            rt_priority: Some(50),
            cpu: Some(cpu),
            ..run
        }
    } else {
        run
    }
}

fn loop_flags(args: &Args, run_id: &str, stats_json: &std::path::Path, cpu: usize) -> LoopFlags {
    let run = LoopFlags {
        run_id: Some(run_id.into()),
        config: args.config.clone(),
        stats_json: Some(stats_json.to_path_buf()),
        ..LoopFlags::default()
    };
    knobs(args, run, cpu)
}

/// The soak's slave: the defaults but for the watchdog and the deadline.
fn slave(args: &Args, run_id: &str, outputs: &Outputs) -> Slave {
    Slave {
        run: loop_flags(args, run_id, &outputs.slave_json, 1),
        gains: args.gains.clone(),
        preset: args.gains.is_none().then(|| "paper".into()),
        rate: Some(args.rate),
        duration: Some(args.seconds),
        // A second of periods: a master missing that long is a fault of the
        // code; the host's stalls (up to 110 ms seen here) are the tail
        // gate's to judge, with the probe.
        watchdog_periods: Some(args.rate.ceil() as u64),
        // The digital loop's own deadline: v_k must be out before tick k+1.
        deadline_us: Some((1e6 / args.rate).round() as u64),
        late_input: Some(args.late_input),
        ..Slave::default()
    }
}

fn master(args: &Args, run_id: &str, outputs: &Outputs) -> Master {
    Master {
        run: loop_flags(args, run_id, &outputs.master_json, 0),
        rate: Some(args.rate),
        duration: Some(args.seconds),
        wait_subscribers: Some(2),
        ..Master::default()
    }
}

pub fn run(args: &Args, run_id: &str) -> Result<Outputs, Failure> {
    let out = &args.out;
    let mut outputs = Outputs {
        mcap: out.join("soak.mcap"),
        slave_json: out.join("slave.json"),
        master_json: out.join("master.json"),
        probe_json: out.join("probe.json"),
        residents: Vec::new(),
    };
    println!(
        "tandem-soak: {} s at {} Hz, run id {run_id}, output {}",
        args.seconds,
        args.rate,
        out.display()
    );
    // The probe outlives the loop by its margin; SIGTERM ends it after.
    let probe = Probe {
        rate: Some(args.rate),
        seconds: Some(args.seconds + 120.0),
        every: Some((args.rate / PROBE_MAX_HZ).ceil().max(1.0) as u64),
        json: Some(outputs.probe_json.clone()),
        // The recorder's status line speaks for the soak.
        quiet: true,
        ..Probe::default()
    };
    let mut probe = start(&probe, true)?;
    std::thread::sleep(Duration::from_millis(200));
    let recorder = Recorder {
        output: outputs.mcap.clone(),
        run_id: Some(run_id.into()),
        config: args.config.clone(),
        gains: args.gains.clone(),
        preset: args.gains.is_none().then(|| "paper".into()),
        rate: Some(args.rate),
        live: args.live.clone(),
        progress: true,
        duration: Some(args.seconds),
        format: args.format.clone(),
        ..Recorder::default()
    };
    let mut recorder = start(&recorder, false)?;
    let mut slave = start(&slave(args, run_id, &outputs), false)?;
    let mut master = start(&master(args, run_id, &outputs), false)?;
    let watch = crate::memory::Watch::start(
        vec![
            ("tandem-master", master.id()),
            ("tandem-slave", slave.id()),
            ("tandem-recorder", recorder.id()),
            ("tandem-probe", probe.id()),
        ],
        args.seconds,
    );
    let limit = Duration::from_secs_f64(args.seconds + 60.0);
    let mut failures: Vec<String> = [
        wait(&mut master, limit),
        wait(&mut slave, limit),
        wait(&mut recorder, limit),
    ]
    .into_iter()
    .filter_map(Result::err)
    .collect();
    outputs.residents = watch.finish();
    probe.signal(libc::SIGTERM);
    if let Err(e) = wait(&mut probe, Duration::from_secs(30)) {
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
