//! The real loop: tandem-slave and tandem-master (release binaries) at
//! 1 kHz and 10 kHz for LOOP_BENCH_SECONDS each (default 10), once per wait
//! policy, side by side in one run: fixed 300 µs spin and adaptive, each
//! without and with /dev/cpu_dma_latency held at 0 (root only; refused, it
//! warns and runs on). Prints end-to-end latency percentiles, master
//! jitter, deadline misses, lost samples and CPU of each process.
//!
//! `LOOP_BENCH_SECONDS=60 cargo bench --bench loop` (LOOP_BENCH_RATES=1000,10000,
//! LOOP_BENCH_WAITS=fixed,adaptive,fixed+dma,adaptive+dma; `adaptive@0.99`
//! sets the adaptive policy's quantile).

use std::time::Duration;
use tandem_testkit::launch::WaitKind;
use tandem_testkit::{Launch, Master, MasterReport, Scratch, Slave, SlaveReport, read_report};

/// A wait policy as the bench names it: `fixed`, `adaptive`, `adaptive@Q`
/// (quantile Q of wake-up lateness), each with an optional `+dma`.
struct Variant {
    name: String,
    wait: WaitKind,
    quantile: Option<f64>,
    hold_dma: bool,
}

impl Variant {
    fn parse(name: &str) -> Option<Self> {
        let (wait, hold_dma) = match name.strip_suffix("+dma") {
            Some(base) => (base, true),
            None => (name, false),
        };
        let (wait, quantile) = match wait.split_once('@') {
            Some((wait, q)) => (wait, Some(q.parse().ok()?)),
            None => (wait, None),
        };
        let wait = match wait {
            "fixed" => WaitKind::Fixed,
            "adaptive" => WaitKind::Adaptive,
            _ => return None,
        };
        Some(Self {
            name: name.into(),
            wait,
            quantile,
            hold_dma,
        })
    }

    fn apply(&self, run: &mut tandem_testkit::LoopFlags) {
        run.wait = Some(self.wait);
        run.wait_quantile = self.quantile;
        run.hold_cpu_dma_latency = self.hold_dma;
    }
}

/// One run of the pair at `rate` for `seconds`; the reports of both.
fn run_pair(rate: f64, seconds: f64, variant: &Variant) -> (SlaveReport, MasterReport) {
    let scratch = Scratch::new(&format!(
        "loop-bench-{}-{}",
        rate as u64,
        variant.name.replace(['+', '@', '.'], "-")
    ));
    let (slave_json, master_json) = (scratch.path("slave.json"), scratch.path("master.json"));
    let mut slave = Slave {
        rate: Some(rate),
        duration: Some(seconds),
        watchdog_periods: Some(1000),
        ..Slave::paper(&scratch.id).writing_stats(&slave_json)
    };
    variant.apply(&mut slave.run);
    let mut slave = slave.spawn();
    let mut master = Master {
        rate: Some(rate),
        duration: Some(seconds),
        ..Master::new(&scratch.id).writing_stats(&master_json)
    };
    variant.apply(&mut master.run);
    let mut master = master.spawn();
    let limit = Duration::from_secs_f64(seconds + 60.0);
    assert!(master.wait(limit).success());
    assert!(slave.wait(limit).success());
    (read_report(&slave_json), read_report(&master_json))
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let seconds: f64 = env_or("LOOP_BENCH_SECONDS", 10.0);
    let rates: Vec<f64> = std::env::var("LOOP_BENCH_RATES")
        .unwrap_or_else(|_| "1000,10000".into())
        .split(',')
        .filter_map(|r| r.trim().parse().ok())
        .collect();
    let variants: Vec<Variant> = std::env::var("LOOP_BENCH_WAITS")
        .unwrap_or_else(|_| "fixed,adaptive,fixed+dma,adaptive+dma".into())
        .split(',')
        .map(|name| {
            Variant::parse(name.trim())
                .unwrap_or_else(|| panic!("LOOP_BENCH_WAITS: no wait policy {name:?}"))
        })
        .collect();
    let mut rows = Vec::new();
    let (total, started) = (rates.len() * variants.len(), std::time::Instant::now());
    let (mut misses, mut lost) = (0, 0);
    for rate in rates {
        for variant in &variants {
            let (slave, master) = run_pair(rate, seconds, variant);
            misses += slave.counters.deadline_misses;
            lost += slave.counters.lost_samples;
            rows.push((rate, variant.name.clone(), (slave, master)));
            let detail = format!("{rate} Hz {}; misses {misses}, lost {lost}", variant.name);
            let elapsed = started.elapsed().as_secs_f64();
            eprintln!(
                "{}",
                tandem_cli::status::step_line("loop bench", rows.len(), total, elapsed, &detail)
            );
        }
    }
    println!(
        "\nloop benchmark: {seconds} s per rate and wait policy, paper scenario, deadline T/2"
    );
    println!(
        "{:>8} {:>13} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>12} {:>6} {:>9} {:>9}",
        "rate Hz",
        "wait",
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
    for (rate, name, (slave, master)) in &rows {
        let (latency, jitter) = (slave.latency_us, master.jitter_us);
        println!(
            "{:>8} {:>13} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>10.1} {:>5} ({:.0e}) {:>6} {:>8.1}% {:>8.1}%",
            rate,
            name,
            latency.p50_us,
            latency.p99_us,
            latency.p999_us,
            latency.max_us,
            jitter.p99_us,
            jitter.max_us,
            slave.counters.deadline_misses,
            slave.counters.deadline_misses as f64 / slave.counters.cycles.max(1) as f64,
            slave.counters.lost_samples,
            master.cpu_percent,
            slave.cpu_percent,
        );
    }
    println!("(latency: master publish -> slave publish, µs; jitter: master tick lateness, µs)");
    for (rate, name, (slave, master)) in &rows {
        println!(
            "{rate} Hz {name}: master {}; slave {}",
            master.wait, slave.wait
        );
    }
}
