//! `tandem-probe`: qualifies a machine before its loop figures are trusted,
//! in the spirit of cyclictest. One thread per CPU, pinned, waits for
//! absolute deadlines at the loop's rate with the loop's own code path
//! ([`tandem_runtime::wait::Spin::wait_until`]: sleep, then spin) and records how late
//! it got control: a 1 µs histogram up to 20 ms and a list of stalls with
//! their CLOCK_MONOTONIC times, so a loop's miss can be laid beside them.

pub mod platform;

use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use tandem_runtime::clock::{monotonic_ns, tighten_timer_slack};
use tandem_runtime::shutdown::StopFlag;
use tandem_runtime::wait::Spin;

/// Histogram bins: 1 µs each, up to this many; later wake-ups overflow.
pub const HISTOGRAM_BINS: usize = 20_000;
/// Stalls listed per CPU (preallocated); more are only counted.
pub const MAX_STALLS: usize = 100_000;
/// A machine is fit when at most this share of wake-ups is a period late.
pub const FIT_SHARE: f64 = 1e-4;

#[derive(Debug, Clone)]
pub struct ProbeOptions {
    pub rate_hz: f64,
    pub seconds: f64,
    /// The loop's wait policy (its `--wait`, `--spin-us`, `--wait-quantile`),
    /// checked before the run.
    pub wait: tandem_runtime::cli::WaitArgs,
    /// Deadlines offset by this fraction of the period from the grid the
    /// master's ticks are on ([`tandem_runtime::clock::align_up`]), so that beside
    /// a running loop the probe's spin never overlaps the loop's own.
    pub phase: f64,
    /// One deadline every this many periods (1: every period). Beside a
    /// fast loop the probe's spin would otherwise take the CPU the loop and
    /// the recorder need; the spin and the verdict stay the period's.
    pub every: u64,
    /// Wake-ups later than this are listed as stalls (µs).
    pub stall_us: u64,
    pub cpus: Vec<usize>,
    /// Run each thread under SCHED_FIFO at this priority.
    pub rt_priority: Option<u8>,
    /// Print a status line while probing (elapsed of total, wake-ups a
    /// period late so far per CPU).
    pub status_line: bool,
}

/// An interval in which a probe thread wanted its CPU and did not get it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stall {
    pub cpu: usize,
    pub from_ns: u64,
    pub to_ns: u64,
}

impl Stall {
    pub fn lateness_us(&self) -> f64 {
        (self.to_ns - self.from_ns) as f64 / 1e3
    }
}

/// One CPU's lateness figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CpuFigures {
    pub cpu: usize,
    pub pinned: bool,
    pub cycles: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub over_100us: u64,
    pub over_500us: u64,
    pub over_1ms: u64,
    pub over_5ms: u64,
    /// Later than one period of the probed rate.
    pub over_period: u64,
    /// Later than the histogram's 20 ms.
    pub overflow: u64,
    pub stalls_not_listed: u64,
}

impl CpuFigures {
    pub fn share_over_period(&self) -> f64 {
        self.over_period as f64 / self.cycles.max(1) as f64
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeReport {
    pub rate_hz: f64,
    pub seconds: f64,
    /// The spin at the end (the fixed one, or the adaptive one's last), CPU 0.
    pub spin_us: u64,
    /// The wait policy, as the loops report theirs.
    #[serde(default)]
    pub wait: String,
    pub phase: f64,
    /// One deadline every this many periods.
    #[serde(default = "every_period")]
    pub every: u64,
    pub stall_us: u64,
    pub mlocked: bool,
    /// /dev/cpu_dma_latency was held at 0 while probing.
    #[serde(default)]
    pub cpu_dma_latency_held: bool,
    /// SCHED_FIFO priority of the probe threads, if asked for.
    #[serde(default)]
    pub rt_priority: Option<u8>,
    pub platform: platform::Platform,
    /// CPU the host took from the VM during the probe (ms), where reported.
    pub steal_ms: Option<u64>,
    pub cpus: Vec<CpuFigures>,
    pub stalls: Vec<Stall>,
    pub fit: bool,
    pub verdict: String,
}

impl ProbeReport {
    /// The worst CPU's share of wake-ups more than one period late.
    pub fn worst_share_over_period(&self) -> f64 {
        self.cpus
            .iter()
            .map(CpuFigures::share_over_period)
            .fold(0.0, f64::max)
    }

    /// The longest stall: a merged interval of back-to-back late
    /// deadlines can outlast the latest single wake-up.
    pub fn max_stall_us(&self) -> f64 {
        let listed = self.stalls.iter().map(Stall::lateness_us);
        self.cpus
            .iter()
            .map(|c| c.max_us)
            .chain(listed)
            .fold(0.0, f64::max)
    }

    /// The longest stall overlapping [from_ns, to_ns], if any.
    pub fn stall_overlapping(&self, from_ns: u64, to_ns: u64) -> Option<&Stall> {
        let first = self.stalls.partition_point(|s| s.to_ns < from_ns);
        self.stalls[first..]
            .iter()
            .take_while(|s| s.from_ns <= to_ns.saturating_add(MAX_STALL_SPAN_NS))
            .filter(|s| s.from_ns <= to_ns && s.to_ns >= from_ns)
            .max_by_key(|s| s.to_ns - s.from_ns)
    }
}

fn every_period() -> u64 {
    1
}

/// Stalls are sorted by end; one may start this long before its end.
const MAX_STALL_SPAN_NS: u64 = 60_000_000_000;

/// `vec![0; n]` maps zero pages lazily: writing every element now means
/// the first late wake-up in a new bin does not also take a page fault.
fn prefaulted(mut values: Vec<u64>) -> Vec<u64> {
    std::hint::black_box(&mut values);
    values.fill(0);
    values
}

/// An empty vector whose capacity has been written once.
fn prefaulted_capacity(capacity: usize) -> Vec<Stall> {
    let mut stalls = Vec::with_capacity(capacity);
    let blank = Stall {
        cpu: 0,
        from_ns: 0,
        to_ns: 0,
    };
    stalls.resize(capacity, blank);
    std::hint::black_box(&mut stalls);
    stalls.clear();
    stalls
}

/// What one thread saw, preallocated before its loop.
struct Lateness {
    bins: Vec<u64>,
    overflow: u64,
    max_ns: u64,
    cycles: u64,
    over_period: u64,
    stalls: Vec<Stall>,
    stalls_not_listed: u64,
}

impl Lateness {
    fn new() -> Self {
        Self {
            bins: prefaulted(vec![0; HISTOGRAM_BINS]),
            overflow: 0,
            max_ns: 0,
            cycles: 0,
            over_period: 0,
            stalls: prefaulted_capacity(MAX_STALLS),
            stalls_not_listed: 0,
        }
    }

    fn record(
        &mut self,
        cpu: usize,
        deadline_ns: u64,
        woke_ns: u64,
        period_ns: u64,
        stall_ns: u64,
    ) {
        let late = woke_ns - deadline_ns;
        self.cycles += 1;
        self.max_ns = self.max_ns.max(late);
        match self.bins.get_mut((late / 1000) as usize) {
            Some(bin) => *bin += 1,
            None => self.overflow += 1,
        }
        if late > period_ns {
            self.over_period += 1;
        }
        if late <= stall_ns {
            return;
        }
        // Deadlines passed during one stall come back to back: one interval.
        if let Some(last) = self.stalls.last_mut()
            && deadline_ns <= last.to_ns
        {
            last.to_ns = last.to_ns.max(woke_ns);
        } else if self.stalls.len() < self.stalls.capacity() {
            self.stalls.push(Stall {
                cpu,
                from_ns: deadline_ns,
                to_ns: woke_ns,
            });
        } else {
            self.stalls_not_listed += 1;
        }
    }

    fn count_over(&self, us: usize) -> u64 {
        self.bins[us.min(HISTOGRAM_BINS)..].iter().sum::<u64>() + self.overflow
    }

    fn percentile_us(&self, q: f64) -> f64 {
        let target = (q * self.cycles as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (us, count) in self.bins.iter().enumerate() {
            seen += count;
            if seen >= target {
                return us as f64;
            }
        }
        self.max_ns as f64 / 1e3
    }

    fn figures(&self, cpu: usize, pinned: bool) -> CpuFigures {
        CpuFigures {
            cpu,
            pinned,
            cycles: self.cycles,
            p50_us: self.percentile_us(0.5),
            p99_us: self.percentile_us(0.99),
            p999_us: self.percentile_us(0.999),
            max_us: self.max_ns as f64 / 1e3,
            over_100us: self.count_over(101),
            over_500us: self.count_over(501),
            over_1ms: self.count_over(1001),
            over_5ms: self.count_over(5001),
            over_period: self.over_period,
            overflow: self.overflow,
            stalls_not_listed: self.stalls_not_listed,
        }
    }
}

/// The deadlines one probe thread keeps: `cycles` of them, every
/// `every` periods from `start_ns`.
#[derive(Debug, Clone, Copy)]
struct Schedule {
    start_ns: u64,
    period_ns: u64,
    every: u64,
    cycles: u64,
    stall_ns: u64,
}

/// One CPU's probe thread: pinned (and SCHED_FIFO when asked), waking at
/// each deadline with the loop's wait. Returns its lateness, whether the
/// pin held, and the wait (it learned this CPU's lateness).
fn probe_cpu(
    cpu: usize,
    schedule: Schedule,
    rt_priority: Option<u8>,
    mut spin: Spin,
    stop: StopFlag,
    late_so_far: Arc<AtomicU64>,
) -> std::thread::JoinHandle<(Lateness, bool, Spin)> {
    std::thread::spawn(move || {
        let pinned = platform::pin_thread(cpu);
        if let Some(priority) = rt_priority {
            platform::fifo_thread(priority);
        }
        tighten_timer_slack();
        let mut lateness = Lateness::new();
        let Schedule {
            start_ns,
            period_ns,
            every,
            cycles,
            stall_ns,
        } = schedule;
        for k in 0..cycles {
            if stop.requested() {
                break;
            }
            let deadline = start_ns + k * every * period_ns;
            let woke = spin.wait_until(deadline);
            lateness.record(cpu, deadline, woke, period_ns, stall_ns);
            late_so_far.store(lateness.over_period, Ordering::Relaxed);
        }
        (lateness, pinned, spin)
    })
}

/// The probe's status line until its threads end: elapsed of total, and
/// the wake-ups a period late so far on each CPU.
fn show_progress<T>(
    options: &ProbeOptions,
    threads: &[std::thread::JoinHandle<T>],
    late: &[Arc<AtomicU64>],
) {
    let start = std::time::Instant::now();
    let mut status = tandem_cli::StatusLine::on_stderr();
    let line = || {
        let per_cpu: Vec<String> = options
            .cpus
            .iter()
            .zip(late)
            .map(|(cpu, n)| format!("CPU {cpu} {}", n.load(Ordering::Relaxed)))
            .collect();
        format!(
            "tandem-probe: {:.0} of {} s, wake-ups a period late: {}",
            start.elapsed().as_secs_f64(),
            options.seconds,
            per_cpu.join(", ")
        )
    };
    while !threads.iter().all(|t| t.is_finished()) {
        status.update(tandem_cli::status::since(start), line);
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    status.finish(&line());
}

/// Runs one pinned thread per CPU until `seconds` pass or `stop` is set.
pub fn run(options: &ProbeOptions, mlocked: bool, stop: &StopFlag) -> ProbeReport {
    let period_ns = tandem_runtime::clock::period_ns(options.rate_hz);
    let every = options.every.max(1);
    // A common start, so every CPU's deadlines fall at the same instants.
    let schedule = Schedule {
        start_ns: tandem_runtime::clock::align_up(monotonic_ns() + 20_000_000, period_ns)
            + (options.phase * period_ns as f64) as u64,
        period_ns,
        every,
        cycles: (options.seconds * options.rate_hz / every as f64).ceil() as u64,
        stall_ns: options.stall_us * 1000,
    };
    let steal_before = platform::steal_ms();
    let late: Vec<Arc<AtomicU64>> = options.cpus.iter().map(|_| Arc::default()).collect();
    let threads: Vec<_> = options
        .cpus
        .iter()
        .zip(&late)
        .map(|(&cpu, late)| {
            let spin = options
                .wait
                .spin(period_ns)
                .expect("checked before the run");
            probe_cpu(
                cpu,
                schedule,
                options.rt_priority,
                spin,
                stop.clone(),
                late.clone(),
            )
        })
        .collect();
    if options.status_line {
        show_progress(options, &threads, &late);
    }
    let mut spins = Vec::new();
    let results: Vec<(usize, Lateness, bool)> = options
        .cpus
        .iter()
        .zip(threads)
        .map(|(&cpu, thread)| {
            let (lateness, pinned, spin) = thread.join().expect("probe thread");
            spins.push(spin);
            (cpu, lateness, pinned)
        })
        .collect();
    let steal_ms = steal_before
        .zip(platform::steal_ms())
        .map(|(a, b)| b.saturating_sub(a));
    let mut stalls: Vec<Stall> = results
        .iter()
        .flat_map(|(_, l, _)| l.stalls.iter().copied())
        .collect();
    stalls.sort_by_key(|s| s.to_ns);
    let mut report = ProbeReport {
        rate_hz: options.rate_hz,
        seconds: options.seconds,
        spin_us: spins.first().map_or(0, |s| s.ns() / 1000),
        wait: spins.first().map(Spin::describe).unwrap_or_default(),
        phase: options.phase,
        every,
        stall_us: options.stall_us,
        mlocked,
        cpu_dma_latency_held: false,
        rt_priority: options.rt_priority,
        platform: platform::Platform::read(),
        steal_ms,
        cpus: results
            .iter()
            .map(|(cpu, l, pinned)| l.figures(*cpu, *pinned))
            .collect(),
        stalls,
        fit: false,
        verdict: String::new(),
    };
    (report.fit, report.verdict) = verdict(&report);
    report
}

/// "fit for R Hz with a one-period deadline: yes/no, because ...".
pub fn verdict(report: &ProbeReport) -> (bool, String) {
    let period_us = 1e6 / report.rate_hz;
    let worst = report
        .cpus
        .iter()
        .max_by(|a, b| a.share_over_period().total_cmp(&b.share_over_period()));
    let Some(worst) = worst else {
        return (false, "no CPU was probed".into());
    };
    let share = worst.share_over_period();
    let fit = share <= FIT_SHARE;
    let because = format!(
        "{share:.1e} of wake-ups on CPU {} were more than one period ({period_us:.0} µs) late \
         (limit {FIT_SHARE:.0e}; worst {:.0} µs)",
        worst.cpu, worst.max_us
    );
    let line = format!(
        "fit for {} Hz with a one-period deadline: {}, because {because}",
        report.rate_hz,
        if fit { "yes" } else { "no" }
    );
    (fit, line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_to_back_late_deadlines_make_one_stall() {
        let mut l = Lateness::new();
        let period = 1_000_000;
        l.record(0, 0, 100, period, 200_000);
        // A 3.5 ms stall: the deadlines at 1, 2 and 3 ms all wake at 4.5 ms.
        for k in 1..=3 {
            l.record(0, k * period, 4_500_000, period, 200_000);
        }
        l.record(0, 4 * period, 4_500_000, period, 200_000);
        l.record(0, 5 * period, 5_000_010, period, 200_000);
        assert_eq!(
            l.stalls,
            vec![Stall {
                cpu: 0,
                from_ns: period,
                to_ns: 4_500_000
            }]
        );
        assert_eq!(l.over_period, 3);
        assert_eq!(l.cycles, 6);
        let f = l.figures(0, true);
        assert_eq!(f.over_1ms, 3);
        assert_eq!(f.over_100us, 4);
        assert_eq!(
            f.p50_us, 500.0,
            "the 3rd of 6: 0, 0, 500, 1500, 2500, 3500 µs"
        );
        assert_eq!(f.max_us, 3500.0);
    }

    #[test]
    fn lateness_past_the_histogram_overflows_and_keeps_its_max() {
        let mut l = Lateness::new();
        l.record(1, 0, 30_000_000, 1_000_000, 100_000);
        assert_eq!(l.overflow, 1);
        let f = l.figures(1, false);
        assert_eq!(f.over_5ms, 1);
        assert_eq!(f.max_us, 30_000.0);
        assert_eq!(f.p50_us, 30_000.0);
    }

    #[test]
    fn a_stall_is_found_by_overlap_and_the_verdict_names_the_cpu() {
        let figures = |cpu, over_period| CpuFigures {
            cpu,
            pinned: true,
            cycles: 10_000,
            p50_us: 1.0,
            p99_us: 5.0,
            p999_us: 50.0,
            max_us: 4000.0,
            over_100us: 0,
            over_500us: 0,
            over_1ms: over_period,
            over_5ms: 0,
            over_period,
            overflow: 0,
            stalls_not_listed: 0,
        };
        let mut report = ProbeReport {
            rate_hz: 1000.0,
            seconds: 10.0,
            spin_us: 300,
            wait: "fixed spin 300 µs".into(),
            phase: 0.5,
            every: 1,
            stall_us: 100,
            mlocked: false,
            cpu_dma_latency_held: false,
            rt_priority: None,
            platform: platform::Platform::read(),
            steal_ms: None,
            cpus: vec![figures(0, 0), figures(1, 30)],
            stalls: vec![
                Stall {
                    cpu: 1,
                    from_ns: 1_000,
                    to_ns: 2_000,
                },
                Stall {
                    cpu: 0,
                    from_ns: 10_000,
                    to_ns: 15_000,
                },
            ],
            fit: false,
            verdict: String::new(),
        };
        assert_eq!(report.stall_overlapping(1_500, 1_600).unwrap().cpu, 1);
        assert_eq!(report.stall_overlapping(14_000, 20_000).unwrap().cpu, 0);
        assert!(report.stall_overlapping(3_000, 9_000).is_none());
        let (fit, line) = verdict(&report);
        assert!(!fit);
        assert!(
            line.contains("no, because 3.0e-3 of wake-ups on CPU 1"),
            "{line}"
        );
        report.cpus[1].over_period = 1;
        assert!(verdict(&report).0);
    }
}
