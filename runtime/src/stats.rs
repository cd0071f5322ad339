//! Loop accounting: latency and jitter histograms (hdrhistogram, allocated
//! once up front so recording allocates nothing), lost samples, deadline
//! misses, overruns and CPU time. Never hidden: printed at exit, written as
//! JSON, published once a second.

use crate::clock::{monotonic_ns, process_cpu_ns};
use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Latencies from 1 ns to 60 s at 3 significant figures, and their exact
/// sum for the mean.
pub struct LatencyHistogram {
    histogram: Histogram<u64>,
    sum_ns: u128,
}

impl LatencyHistogram {
    pub fn new() -> Self {
        let mut histogram =
            Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid histogram bounds");
        // Writes every counter once, so recording a rare value later in the
        // loop does not fault a fresh page in.
        histogram.reset();
        Self {
            histogram,
            sum_ns: 0,
        }
    }

    /// Records a latency; out-of-range values saturate, so this never fails
    /// or allocates.
    pub fn record(&mut self, ns: u64) {
        let ns = ns.max(1);
        self.histogram.saturating_record(ns);
        self.sum_ns += u128::from(ns);
    }

    pub fn count(&self) -> u64 {
        self.histogram.len()
    }

    /// The distribution so far; one pass over the counters for every
    /// quantile, since the loops publish it once a second.
    pub fn summary(&self) -> Percentiles {
        let h = &self.histogram;
        if h.is_empty() {
            return Percentiles::default();
        }
        let mean_us = self.sum_ns as f64 / h.len() as f64 / 1e3;
        Percentiles::of(h, mean_us, h.max() as f64 / 1e3)
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// A run of consecutive events and the longest run so far: held ticks back
/// to back (the slave, the replay), safe ticks in a row (verify's pairing).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunLength {
    current: u64,
    longest: u64,
}

impl RunLength {
    /// One more event in the current run.
    pub fn extend(&mut self) {
        self.current += 1;
        self.longest = self.longest.max(self.current);
    }

    /// The run is broken; the next event starts a new one.
    pub fn end(&mut self) {
        self.current = 0;
    }

    pub fn current(&self) -> u64 {
        self.current
    }

    pub fn longest(&self) -> u64 {
        self.longest
    }
}

/// One latency distribution in microseconds: what the statistics sample
/// carries on the wire, the reports print and the recorder's statistics
/// messages show.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    Serialize,
    Deserialize,
    ZeroCopySend,
    bytemuck::Pod,
    bytemuck::Zeroable,
)]
#[repr(C)]
pub struct Percentiles {
    pub count: u64,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl Percentiles {
    /// The quantiles of `h` (recorded in ns), in one pass over its
    /// counters, beside the mean and max the caller keeps exactly.
    pub fn of<T: hdrhistogram::Counter>(h: &Histogram<T>, mean_us: f64, max_us: f64) -> Self {
        let mut quantiles = h
            .value_at_quantiles([0.5, 0.9, 0.99, 0.999])
            .map(|ns| ns as f64 / 1e3);
        let mut next = || quantiles.next().unwrap_or_default();
        let (p50_us, p90_us, p99_us, p999_us) = (next(), next(), next(), next());
        Self {
            count: h.len(),
            mean_us,
            p50_us,
            p90_us,
            p99_us,
            p999_us,
            max_us,
        }
    }
}

impl std::fmt::Display for Percentiles {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs (n = {})",
            self.p50_us, self.p99_us, self.p999_us, self.max_us, self.count
        )
    }
}

/// CPU share of this process since `start`.
#[derive(Debug, Clone, Copy)]
pub struct CpuMeter {
    wall_start_ns: u64,
    cpu_start_ns: u64,
}

impl CpuMeter {
    pub fn start() -> Self {
        Self {
            wall_start_ns: monotonic_ns(),
            cpu_start_ns: process_cpu_ns(),
        }
    }

    /// (cpu ns, wall ns) since start.
    pub fn elapsed(&self) -> (u64, u64) {
        (
            process_cpu_ns().saturating_sub(self.cpu_start_ns),
            monotonic_ns().saturating_sub(self.wall_start_ns),
        )
    }
}

/// Everything a loop process counts, as one type: the statistics sample
/// carries it on the wire, the recorder's statistics messages and the
/// `--stats-json` reports flatten it. A role leaves what it does not count
/// at 0.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
    ZeroCopySend,
    bytemuck::Pod,
    bytemuck::Zeroable,
)]
#[repr(C)]
pub struct Counters {
    /// ticks (master) or answers (slave) so far
    pub cycles: u64,
    /// master samples never seen
    pub lost_samples: u64,
    /// answers later than the deadline
    pub deadline_misses: u64,
    /// ticks started over one period late
    pub overruns: u64,
    /// crossings of a cell boundary in the plant's steps
    pub crossings: u64,
    /// late samples of ticks safe mode covered
    pub stale_samples: u64,
    /// ticks sent in safe mode
    pub safe_ticks: u64,
    /// entries into safe mode
    pub watchdog_trips: u64,
    /// new master streams followed after the first
    pub resyncs: u64,
}

/// Everything one process counts in its loop.
pub struct LoopStats {
    pub role: u32,
    pub counters: Counters,
    /// Master: tick jitter. Slave: master publish -> slave publish.
    pub latency: LatencyHistogram,
    /// Slave: master publish -> slave receive.
    pub receive: LatencyHistogram,
    /// Slave: its own receive -> publish (the answer's compute time), on
    /// the slave's clock alone, so it means the same across hosts.
    pub compute: LatencyHistogram,
    pub cpu: CpuMeter,
    pub last_t: f64,
}

impl LoopStats {
    pub fn new(role: u32) -> Self {
        Self {
            role,
            counters: Counters::default(),
            latency: LatencyHistogram::new(),
            receive: LatencyHistogram::new(),
            compute: LatencyHistogram::new(),
            cpu: CpuMeter::start(),
            last_t: 0.0,
        }
    }

    pub fn cpu_percent(&self) -> f64 {
        let (cpu, wall) = self.cpu.elapsed();
        crate::clock::cpu_percent(cpu, wall)
    }
}

/// One answer later than the deadline, with the times the soak needs to
/// attribute it (CLOCK_MONOTONIC ns, comparable across processes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Miss {
    pub master_seq: u64,
    pub master_publish_ns: u64,
    pub publish_ns: u64,
}

/// The first [`MissLog::CAPACITY`] deadline misses, preallocated so the
/// loop never allocates to log one; further ones are only counted.
#[derive(Debug, Clone, Default)]
pub struct MissLog {
    entries: Vec<Miss>,
    pub dropped: u64,
}

impl MissLog {
    pub const CAPACITY: usize = 20_000;

    pub fn new() -> Self {
        Self {
            entries: Vec::with_capacity(Self::CAPACITY),
            dropped: 0,
        }
    }

    pub fn push(&mut self, miss: Miss) {
        if self.entries.len() < self.entries.capacity() {
            self.entries.push(miss);
        } else {
            self.dropped += 1;
        }
    }

    pub fn entries(&self) -> &[Miss] {
        &self.entries
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_length_keeps_its_longest_run_across_breaks() {
        let mut run = RunLength::default();
        for _ in 0..3 {
            run.extend();
        }
        run.end();
        run.extend();
        assert_eq!((run.current(), run.longest()), (1, 3));
        for _ in 0..4 {
            run.extend();
        }
        assert_eq!((run.current(), run.longest()), (5, 5));
    }
}
