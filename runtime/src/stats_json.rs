//! The statistics files master and slave write with `--stats-json`, as
//! types: the binaries serialize them and the tests, the soak and the
//! benches read them back, so a renamed field breaks the build, not a
//! string lookup at run time.

use crate::late_input::LateInput;
use crate::stats::{Counters, Miss, Percentiles};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tandem_cli::Failure;

/// What the loop used after warm-up, as the JSON names it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopUsageReport {
    pub loop_allocations: u64,
    pub loop_transport_allocations: u64,
    pub loop_page_faults: u64,
    #[serde(default)]
    pub loop_page_fault_times_ns: Vec<u64>,
    /// Connections iceoryx2 gave up on over the whole process (their
    /// samples are lost; see `transport::failed_connections`).
    #[serde(default)]
    pub failed_connections: u64,
}

impl From<crate::alloc_count::LoopUsage> for LoopUsageReport {
    fn from(usage: crate::alloc_count::LoopUsage) -> Self {
        Self {
            loop_allocations: usage.allocations,
            loop_transport_allocations: usage.transport_allocations,
            loop_page_faults: usage.page_faults,
            loop_page_fault_times_ns: usage.page_fault_times_ns,
            failed_connections: crate::transport::failed_connections(),
        }
    }
}

impl LoopUsageReport {
    /// The usage clause of the stderr summaries.
    pub fn summary(&self) -> String {
        format!(
            "loop allocations {} (+{} in iceoryx2), page faults {}, failed iceoryx2 connections {}",
            self.loop_allocations,
            self.loop_transport_allocations,
            self.loop_page_faults,
            self.failed_connections
        )
    }
}

impl MasterReport {
    /// The line `tandem-master` prints at exit, from the report it writes.
    pub fn summary(&self) -> String {
        format!(
            "tandem-master: {} ticks at {} Hz{}{}; tick jitter {}; overruns {}; crossings {}; \
             CPU {:.1} %; {}; {}",
            self.counters.cycles,
            self.rate_hz,
            if self.lockstep { " (lockstep)" } else { "" },
            if self.stopped_by_signal {
                ", stopped by signal"
            } else {
                ""
            },
            self.jitter_us,
            self.counters.overruns,
            self.counters.crossings,
            self.cpu_percent,
            self.usage.summary(),
            self.wait
        )
    }
}

impl SlaveReport {
    /// The lines `tandem-slave` prints at exit, from the report it writes.
    pub fn summary(&self) -> String {
        let mut text = format!(
            "tandem-slave: {} cycles; lost samples {}; deadline misses {} (deadline {} µs); \
             latency master publish -> slave publish {}; receive {}; compute {}; CPU {:.1} %; \
             watchdog trips {}, safe ticks {}, resyncs {}, stale {}; {}; {}{}",
            self.counters.cycles,
            self.counters.lost_samples,
            self.counters.deadline_misses,
            self.deadline_us.round(),
            self.latency_us,
            self.receive_latency_us,
            self.compute_us,
            self.cpu_percent,
            self.counters.watchdog_trips,
            self.counters.safe_ticks,
            self.counters.resyncs,
            self.counters.stale_samples,
            self.usage.summary(),
            self.wait,
            if self.stopped_by_signal {
                "; stopped by signal"
            } else {
                ""
            },
        );
        if self.late_input == LateInput::Hold {
            text.push_str(&format!(
                "\ntandem-slave: late input held on {} ticks (longest run {})",
                self.held_ticks, self.longest_held_run
            ));
        }
        if !self.object_certified {
            text.push_str(&format!(
                "\ntandem-slave: warning: the gain ran {}",
                self.certificate
            ));
        }
        text
    }
}

/// `tandem-master --stats-json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MasterReport {
    pub role: String,
    pub run_id: String,
    pub rate_hz: f64,
    pub lockstep: bool,
    #[serde(flatten)]
    pub counters: Counters,
    pub jitter_us: Percentiles,
    pub cpu_percent: f64,
    pub stopped_by_signal: bool,
    pub peer_lost: bool,
    pub recorder_dropped: bool,
    /// The wait policy and, if adaptive, its spin at the end.
    pub wait: String,
    #[serde(flatten)]
    pub usage: LoopUsageReport,
    /// The first overruns: tick, when it was due, when it woke.
    #[serde(default)]
    pub overruns_listed: Vec<Miss>,
    #[serde(default)]
    pub overruns_not_listed: u64,
}

/// `tandem-slave --stats-json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlaveReport {
    pub role: String,
    pub run_id: String,
    pub rate_hz: f64,
    #[serde(flatten)]
    pub counters: Counters,
    pub deadline_us: f64,
    /// Master publish to slave publish.
    pub latency_us: Percentiles,
    /// Master publish to the slave's receipt.
    pub receive_latency_us: Percentiles,
    /// The slave's receipt to its answer, on its own clock.
    pub compute_us: Percentiles,
    pub cpu_percent: f64,
    /// The time of the last master sample answered (None: none came).
    pub final_t: Option<f64>,
    pub final_error_norm: Option<f64>,
    pub stopped_by_signal: bool,
    pub peer_lost: bool,
    /// The wait policy and, if adaptive, its spin at the end.
    pub wait: String,
    #[serde(flatten)]
    pub usage: LoopUsageReport,
    /// The first misses, with the times the soak attributes them by.
    pub misses: Vec<Miss>,
    pub misses_not_listed: u64,
    /// `--late-input hold`: ticks on which the plant held the previous v,
    /// and the longest run of them back to back.
    #[serde(default)]
    pub held_ticks: u64,
    #[serde(default)]
    pub longest_held_run: u64,
    #[serde(default)]
    pub late_input: LateInput,
    /// Whether the gain's certificate covers the configured object, said
    /// as [`tandem::Coverage::describe`] does.
    #[serde(default)]
    pub certificate: String,
    #[serde(default = "certified_by_default")]
    pub object_certified: bool,
}

fn certified_by_default() -> bool {
    true
}

/// Writes a report as pretty JSON; the error names the file.
pub fn write<T: Serialize>(path: &Path, report: &T) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(report)
        .map_err(|e| Failure::runtime(format!("cannot serialize {}: {e}", path.display())))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))
}

/// The largest report read back. A report lists late events one by one:
/// on a noisy host a 120 s probe's reached 2.2 MB (CI, 2026-12-17), past
/// the 1 MiB a user's text input may have; this stays a bound.
pub const MAX_REPORT_BYTES: u64 = 64 << 20;

/// Reads a report back; the error names the file and the field.
pub fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, Failure> {
    let cannot =
        |e: std::io::Error| Failure::runtime(format!("cannot read {}: {e}", path.display()));
    let bytes = tandem::input::read_regular(path, Some(MAX_REPORT_BYTES)).map_err(cannot)?;
    serde_json::from_slice(&bytes).map_err(|e| Failure::runtime(format!("{}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_longer_than_a_text_input_reads() {
        let path = std::env::temp_dir().join(format!("tandem-report-{}.json", std::process::id()));
        let many: Vec<u64> = (0..300_000).collect();
        std::fs::write(&path, serde_json::to_string(&many).unwrap()).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > tandem::input::MAX_TEXT_BYTES);
        let back: Vec<u64> = read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(back.len(), 300_000);
    }

    #[test]
    fn a_slave_report_round_trips_with_flat_usage_fields() {
        let report = SlaveReport {
            role: "slave".into(),
            run_id: "r".into(),
            rate_hz: 1000.0,
            counters: Counters {
                cycles: 3,
                deadline_misses: 1,
                ..Default::default()
            },
            deadline_us: 1000.0,
            latency_us: Percentiles::default(),
            receive_latency_us: Percentiles::default(),
            compute_us: Percentiles::default(),
            cpu_percent: 1.0,
            final_t: Some(0.002),
            final_error_norm: None,
            stopped_by_signal: false,
            peer_lost: false,
            wait: "fixed spin 300 µs".into(),
            usage: LoopUsageReport {
                loop_allocations: 7,
                ..Default::default()
            },
            misses: vec![Miss {
                master_seq: 1,
                master_publish_ns: 2,
                publish_ns: 3,
            }],
            misses_not_listed: 0,
            held_ticks: 2,
            longest_held_run: 1,
            late_input: LateInput::Hold,
            certificate: "outside its certificate: k = 25 is outside 5..10".into(),
            object_certified: false,
        };
        let json = serde_json::to_value(&report).unwrap();
        assert_eq!(
            json["loop_allocations"], 7,
            "flat, as the files always had it"
        );
        assert_eq!(json["deadline_misses"], 1, "the counters flat too");
        let back: SlaveReport = serde_json::from_value(json).unwrap();
        assert_eq!(back, report);
    }

    #[test]
    fn a_missing_field_is_named_with_the_file() {
        let dir = std::env::temp_dir().join(format!("tandem-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("master.json");
        std::fs::write(&path, "{\"role\": \"master\"}").unwrap();
        let err = read::<MasterReport>(&path).unwrap_err().message;
        assert!(
            err.contains("master.json") && err.contains("run_id"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
