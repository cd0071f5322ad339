//! `tandem-soak`: master, slave and recorder for SOAK_SECONDS (default 120)
//! at SOAK_RATE Hz (default 1000), then the verdict. Always prints its
//! figures; exits 4 if a budget is exceeded: any lost sample, a missing
//! master (50 periods), deadline misses above SOAK_MISS_BUDGET of the cycles
//! (default 1e-3; the deadline is one period, when the loop needs v_k), an
//! incomplete MCAP, or a synchronization error that has not converged.
//! SOAK_RT=1 turns on the real-time knobs (SCHED_FIFO, pinning, mlockall).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};
use tandem::exit::Exit;
use tandem_recorder::read::Recording;
use tandem_recorder::report::Metrics;

/// |e| at the end of the run must be below this (the paper gain reaches
/// ~1e-12 by 20 s).
const CONVERGED: f64 = 1e-6;

fn env_f64(name: &str, default: f64) -> Result<f64, String> {
    match std::env::var(name) {
        Err(_) => Ok(default),
        Ok(text) => text
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| format!("{name} must be a number > 0, got {text:?}")),
    }
}

fn sibling(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("own path");
    exe.with_file_name(name)
}

fn spawn(name: &str, args: &[String]) -> Result<Child, String> {
    Command::new(sibling(name))
        .args(args)
        .spawn()
        .map_err(|e| format!("cannot start {name} ({}): {e}", sibling(name).display()))
}

fn wait(child: &mut Child, name: &str, limit: Duration) -> Result<(), String> {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
            return if status.success() {
                Ok(())
            } else {
                Err(format!("{name} failed: {status}"))
            };
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            return Err(format!("{name} did not finish within {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// CPU time the hypervisor took from this VM (all CPUs), in ms, from the
/// `steal` column of /proc/stat; None where the kernel does not report it.
fn steal_ms() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let cpu = stat.lines().find(|l| l.starts_with("cpu "))?;
    let steal: u64 = cpu.split_whitespace().nth(8)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    Some(steal * 1000 / ticks)
}

fn read_json(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn main() -> ExitCode {
    match soak() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => Exit::Budget.into(),
        Err(message) => {
            eprintln!("tandem-soak: error: {message}");
            Exit::Runtime.into()
        }
    }
}

fn soak() -> Result<bool, String> {
    let seconds = env_f64("SOAK_SECONDS", 120.0)?;
    let rate = env_f64("SOAK_RATE", 1000.0)?;
    let budget = env_f64("SOAK_MISS_BUDGET", 1e-3)?;
    let out = PathBuf::from(std::env::var("SOAK_OUT").unwrap_or_else(|_| "target/soak".into()));
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let id = format!("soak-{}", std::process::id());
    let mcap = out.join("soak.mcap");
    let slave_json = out.join("slave.json");
    let master_json = out.join("master.json");
    let (rate_s, seconds_s) = (rate.to_string(), seconds.to_string());
    let deadline_us = (1e6 / rate).round() as u64;
    let s = |v: &str| v.to_string();
    // SOAK_RT=1: the real-time knobs (SCHED_FIFO, one CPU each, mlockall).
    let realtime = std::env::var("SOAK_RT").is_ok_and(|v| v == "1");
    let knobs = |cpu: &str| -> Vec<String> {
        if realtime {
            vec![
                s("--rt-priority"),
                s("50"),
                s("--cpu"),
                s(cpu),
                s("--mlockall"),
            ]
        } else {
            Vec::new()
        }
    };
    let steal_before = steal_ms();
    println!(
        "tandem-soak: {seconds} s at {rate} Hz, run id {id}, output {}",
        out.display()
    );
    let mut recorder = spawn(
        "tandem-recorder",
        &[
            s("record"),
            s("-o"),
            mcap.display().to_string(),
            s("--run-id"),
            id.clone(),
            s("--preset"),
            s("paper"),
            s("--rate"),
            rate_s.clone(),
        ],
    )?;
    let mut slave = spawn(
        "tandem-slave",
        &[
            s("--preset"),
            s("paper"),
            s("--run-id"),
            id.clone(),
            s("--rate"),
            rate_s.clone(),
            s("--duration"),
            seconds_s.clone(),
            s("--stats-json"),
            slave_json.display().to_string(),
            // A stall of a few ms happens on this VM; 50 periods is a real loss.
            s("--watchdog-periods"),
            s("50"),
            // The digital loop's own deadline: v_k must be out before tick k+1.
            s("--deadline-us"),
            deadline_us.to_string(),
        ]
        .into_iter()
        .chain(knobs("1"))
        .collect::<Vec<_>>(),
    )?;
    let mut master = spawn(
        "tandem-master",
        &[
            s("--run-id"),
            id.clone(),
            s("--rate"),
            rate_s,
            s("--duration"),
            seconds_s,
            s("--wait-subscribers"),
            s("2"),
            s("--stats-json"),
            master_json.display().to_string(),
        ]
        .into_iter()
        .chain(knobs("0"))
        .collect::<Vec<_>>(),
    )?;
    let limit = Duration::from_secs_f64(seconds + 60.0);
    let results = [
        wait(&mut master, "tandem-master", limit),
        wait(&mut slave, "tandem-slave", limit),
        wait(&mut recorder, "tandem-recorder", limit),
    ];
    for result in &results {
        if let Err(e) = result {
            eprintln!("tandem-soak: {e}");
        }
    }
    if results.iter().any(Result::is_err) {
        return Err("a process of the soak failed".into());
    }

    let stolen = steal_before
        .zip(steal_ms())
        .map(|(a, b)| b.saturating_sub(a));
    let slave = read_json(&slave_json)?;
    let master = read_json(&master_json)?;
    let recording = Recording::load(&mcap).map_err(|e| e.to_string())?;
    let number = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let cycles = slave["cycles"].as_u64().unwrap_or(0);
    let expected = (seconds * rate).round() as u64 + 1;
    let lost = slave["lost_samples"].as_u64().unwrap_or(u64::MAX);
    let misses = slave["deadline_misses"].as_u64().unwrap_or(u64::MAX);
    let miss_ratio = misses as f64 / cycles.max(1) as f64;
    let final_error = number(&slave["final_error_norm"]);
    let watchdog_trips = slave["watchdog_trips"].as_u64().unwrap_or(u64::MAX);
    let half_period_misses = recording
        .timing
        .iter()
        .filter(|t| t.latency_us > deadline_us as f64 / 2.0)
        .count();
    // Gaps in the recorded master stream, counted as the report counts them.
    let recorder_lost = Metrics::of(&recording).lost_samples;
    let latency = &slave["latency_us"];
    let jitter = &master["jitter_us"];
    println!("figures:");
    println!("  cycles                      {cycles} (expected {expected})");
    println!("  lost samples                {lost}");
    println!("  watchdog trips (50 periods) {watchdog_trips}");
    println!(
        "  deadline misses             {misses} ({miss_ratio:.2e} of cycles; budget {budget:.0e}; deadline {} µs)",
        slave["deadline_us"]
    );
    println!(
        "  answers later than T/2      {half_period_misses} ({:.2e} of cycles; the slave's default deadline, not gated)",
        half_period_misses as f64 / cycles.max(1) as f64
    );
    println!(
        "  latency master->slave (µs)  p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        number(&latency["p50_us"]),
        number(&latency["p99_us"]),
        number(&latency["p999_us"]),
        number(&latency["max_us"])
    );
    println!(
        "  master tick jitter (µs)     p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}; overruns {}",
        number(&jitter["p50_us"]),
        number(&jitter["p99_us"]),
        number(&jitter["p999_us"]),
        number(&jitter["max_us"]),
        master["overruns"]
    );
    let recorder_cpu = recording
        .metadata
        .get("tandem.recorder")
        .and_then(|m| m.get("cpu_percent"))
        .cloned()
        .unwrap_or_else(|| "?".into());
    println!(
        "  CPU                         master {:.1} %, slave {:.1} %, recorder {recorder_cpu} %",
        number(&master["cpu_percent"]),
        number(&slave["cpu_percent"])
    );
    match stolen {
        Some(ms) => println!(
            "  CPU stolen by the host      {ms} ms over {seconds} s on 2 vCPUs (/proc/stat steal)"
        ),
        None => println!("  CPU stolen by the host      not reported by this kernel"),
    }
    println!(
        "  recording                   {} master, {} slave samples; {} missing; complete {}",
        recording.master.len(),
        recording.slave.len(),
        recorder_lost,
        recording.complete()
    );
    println!("  final |e|                   {final_error:.3e} (converged below {CONVERGED:.0e})");

    let checks = [
        ("every tick answered", cycles == expected),
        ("no lost samples", lost == 0),
        ("master never missing", watchdog_trips == 0),
        ("deadline misses within budget", miss_ratio <= budget),
        (
            "MCAP complete, every sample recorded",
            recording.complete()
                && recording.master.len() as u64 == expected
                && recording.slave.len() as u64 == expected
                && recorder_lost == 0,
        ),
        ("synchronization converged", final_error < CONVERGED),
    ];
    let mut ok = true;
    for (name, passed) in checks {
        println!("  {} {name}", if passed { "PASS" } else { "FAIL" });
        ok &= passed;
    }
    println!(
        "tandem-soak: {}",
        if ok { "passed" } else { "FAILED (exit 4)" }
    );
    Ok(ok)
}
