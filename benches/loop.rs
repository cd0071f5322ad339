//! The real loop: tandem-slave and tandem-master (release binaries) at
//! 1 kHz and 10 kHz for LOOP_BENCH_SECONDS each (default 10; the targets
//! speak of 600 s at 1 kHz and 60 s at 10 kHz). Prints end-to-end latency
//! percentiles, master jitter, deadline misses, lost samples and CPU.
//!
//! `LOOP_BENCH_SECONDS=60 cargo bench --bench loop` (LOOP_BENCH_RATES=1000,10000).

#[path = "../tests/common/processes.rs"]
mod processes;

use processes::{read_json, run_id, scratch, spawn, wait_for};
use std::time::Duration;

fn main() {
    let seconds: f64 = std::env::var("LOOP_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let rates: Vec<f64> = std::env::var("LOOP_BENCH_RATES")
        .unwrap_or_else(|_| "1000,10000".into())
        .split(',')
        .filter_map(|r| r.trim().parse().ok())
        .collect();
    let mut rows = Vec::new();
    for rate in rates {
        let tag = format!("loop-bench-{}", rate as u64);
        let dir = scratch(&tag);
        let id = run_id(&tag);
        let (slave_json, master_json) = (dir.join("slave.json"), dir.join("master.json"));
        let (rate_s, seconds_s) = (rate.to_string(), seconds.to_string());
        let mut slave = spawn(
            "tandem-slave",
            &[
                "--preset",
                "paper",
                "--run-id",
                &id,
                "--rate",
                &rate_s,
                "--duration",
                &seconds_s,
                "--watchdog-periods",
                "1000",
                "--stats-json",
                slave_json.to_str().unwrap(),
            ],
        );
        let mut master = spawn(
            "tandem-master",
            &[
                "--run-id",
                &id,
                "--rate",
                &rate_s,
                "--duration",
                &seconds_s,
                "--stats-json",
                master_json.to_str().unwrap(),
            ],
        );
        let limit = Duration::from_secs_f64(seconds + 60.0);
        assert!(wait_for(&mut master, limit).success());
        assert!(wait_for(&mut slave, limit).success());
        rows.push((rate, read_json(&slave_json), read_json(&master_json)));
    }
    println!(
        "\nloop benchmark: {seconds} s per rate, paper scenario, defaults (--spin-us 300, deadline T/2)"
    );
    println!(
        "{:>8} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>12} {:>6} {:>9} {:>9}",
        "rate Hz",
        "lat p50",
        "lat p99",
        "lat p99.9",
        "lat max",
        "jitter p99",
        "jitter max",
        "misses",
        "lost",
        "CPU mstr",
        "CPU slave"
    );
    for (rate, slave, master) in rows {
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        let cycles = slave["cycles"].as_u64().unwrap_or(0).max(1);
        let misses = slave["deadline_misses"].as_u64().unwrap_or(0);
        println!(
            "{:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>10.1} {:>5} ({:.0e}) {:>6} {:>8.1}% {:>8.1}%",
            rate,
            f(&slave["latency_us"]["p50_us"]),
            f(&slave["latency_us"]["p99_us"]),
            f(&slave["latency_us"]["p999_us"]),
            f(&slave["latency_us"]["max_us"]),
            f(&master["jitter_us"]["p99_us"]),
            f(&master["jitter_us"]["max_us"]),
            misses,
            misses as f64 / cycles as f64,
            slave["lost_samples"],
            f(&master["cpu_percent"]),
            f(&slave["cpu_percent"]),
        );
    }
    println!("(latency: master publish -> slave publish, µs; jitter: master tick lateness, µs)");
}
