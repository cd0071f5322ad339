//! Lays the slave's deadline misses beside the probe's stalls: a miss the
//! platform explains (a probe thread was also kept from its CPU) is the
//! host's; one it does not explain is the code's.

use serde::Serialize;
use tandem_probe::ProbeReport;
use tandem_runtime::stats::Miss;

/// Consecutive late answers: one cause, counted once.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Episode {
    pub first_seq: u64,
    pub misses: u64,
    /// The worst latency in the episode (µs).
    pub worst_latency_us: f64,
    /// When its worst answer went out (CLOCK_MONOTONIC ns).
    pub worst_publish_ns: u64,
    /// Lateness of the longest probe stall overlapping it (µs), if any.
    pub probe_stall_us: Option<f64>,
    pub probe_stall_cpu: Option<usize>,
}

impl Episode {
    pub fn explained(&self) -> bool {
        self.probe_stall_us.is_some()
    }
}

/// Groups misses into episodes and attributes each one: explained when a
/// probe stall overlaps [first master publish − one period, last slave publish].
pub fn episodes(misses: &[Miss], probe: &ProbeReport, period_ns: u64) -> Vec<Episode> {
    let mut sorted = misses.to_vec();
    sorted.sort_by_key(|m| m.master_seq);
    let mut groups: Vec<Vec<Miss>> = Vec::new();
    for miss in sorted {
        match groups.last_mut() {
            Some(group)
                if group
                    .last()
                    .is_some_and(|m| miss.master_seq == m.master_seq + 1) =>
            {
                group.push(miss)
            }
            _ => groups.push(vec![miss]),
        }
    }
    groups
        .iter()
        .map(|group| {
            let from = group[0].master_publish_ns.saturating_sub(period_ns);
            let to = group.iter().map(|m| m.publish_ns).max().unwrap_or(from);
            let worst = group
                .iter()
                .max_by_key(|m| m.publish_ns - m.master_publish_ns)
                .expect("a group is never empty");
            let stall = probe.stall_overlapping(from, to);
            Episode {
                first_seq: group[0].master_seq,
                misses: group.len() as u64,
                worst_latency_us: (worst.publish_ns - worst.master_publish_ns) as f64 / 1e3,
                worst_publish_ns: worst.publish_ns,
                probe_stall_us: stall.map(|s| s.lateness_us()),
                probe_stall_cpu: stall.map(|s| s.cpu),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_probe::{Stall, platform::Platform};

    fn probe(stalls: Vec<Stall>) -> ProbeReport {
        ProbeReport {
            rate_hz: 1000.0,
            seconds: 1.0,
            spin_us: 300,
            wait: "fixed spin 300 µs".into(),
            phase: 0.5,
            every: 1,
            stall_us: 100,
            mlocked: false,
            cpu_dma_latency_held: false,
            rt_priority: None,
            platform: Platform::read(),
            steal_ms: None,
            cpus: Vec::new(),
            stalls,
            fit: true,
            verdict: String::new(),
        }
    }

    fn miss(seq: u64, latency_ns: u64) -> Miss {
        let master_publish_ns = 10_000_000 + seq * 1_000_000;
        Miss {
            master_seq: seq,
            master_publish_ns,
            publish_ns: master_publish_ns + latency_ns,
        }
    }

    #[test]
    fn consecutive_misses_are_one_episode_and_overlap_explains_it() {
        let stalls = vec![Stall {
            cpu: 1,
            from_ns: 10_000_000 + 4_500_000,
            to_ns: 10_000_000 + 7_200_000,
        }];
        // Ticks 5, 6, 7 late by a stall; tick 40 late with no stall near.
        let misses = [
            miss(6, 1_500_000),
            miss(5, 2_400_000),
            miss(7, 1_100_000),
            miss(40, 3_000_000),
        ];
        let found = episodes(&misses, &probe(stalls), 1_000_000);
        assert_eq!(found.len(), 2);
        assert_eq!((found[0].first_seq, found[0].misses), (5, 3));
        assert_eq!(found[0].worst_latency_us, 2400.0);
        assert!(found[0].explained());
        assert_eq!(found[0].probe_stall_cpu, Some(1));
        assert_eq!((found[1].first_seq, found[1].misses), (40, 1));
        assert!(!found[1].explained());
    }

    #[test]
    fn a_stall_before_the_window_explains_nothing() {
        let stalls = vec![Stall {
            cpu: 0,
            from_ns: 1_000_000,
            to_ns: 2_000_000,
        }];
        let found = episodes(&[miss(10, 1_200_000)], &probe(stalls), 1_000_000);
        assert!(!found[0].explained());
    }
}
