//! Each process's resident memory over the soak, read from /proc once a
//! second: after its first minute nothing in master, slave, probe or
//! recorder may grow with the run (the recorder's index is per part).

use crate::gates::Gate;
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Resident memory is compared from this far into the run.
pub const SETTLED_S: f64 = 60.0;
/// How much it may grow from then to the end.
pub const FLAT_BYTES: u64 = 1_000_000;

/// One process's resident memory (bytes): at [`SETTLED_S`], at the loop's
/// end (the last reading up to it), the most between the two, and the most
/// seen at all (which includes the start and what a process does after
/// the loop, such as writing its statistics). Of it, at [`SETTLED_S`] and
/// at the end, the file-backed pages (`RssFile`: code paged in at first
/// use) and the shared memory (`RssShmem`: iceoryx2's segments, resident
/// once a slot is first touched), so that growth can be told apart from
/// the process's own heap.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Resident {
    pub process: String,
    pub at_settled: Option<u64>,
    pub at_end: Option<u64>,
    pub max_settled_to_end: Option<u64>,
    pub max: u64,
    pub shared_at_settled: Option<u64>,
    pub shared_at_end: Option<u64>,
    pub file_at_settled: Option<u64>,
    pub file_at_end: Option<u64>,
}

/// One reading of a process's memory (bytes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// `VmRSS`: everything resident.
    pub resident: u64,
    /// `RssShmem`: of it, shared memory.
    pub shared: u64,
    /// `RssFile`: of it, pages of files (the binary and its libraries).
    pub file: u64,
}

impl Resident {
    fn new(process: &str) -> Self {
        Self {
            process: process.to_string(),
            ..Self::default()
        }
    }

    /// A reading `elapsed_s` into a run that ends at `end_s`.
    pub fn observe(&mut self, elapsed_s: f64, reading: Reading, end_s: f64) {
        let bytes = reading.resident;
        self.max = self.max.max(bytes);
        if elapsed_s >= SETTLED_S && self.at_settled.is_none() {
            self.at_settled = Some(bytes);
            self.shared_at_settled = Some(reading.shared);
            self.file_at_settled = Some(reading.file);
        }
        if elapsed_s <= end_s {
            self.at_end = Some(bytes);
            self.shared_at_end = Some(reading.shared);
            self.file_at_end = Some(reading.file);
            if self.at_settled.is_some() {
                self.max_settled_to_end = Some(self.max_settled_to_end.unwrap_or(0).max(bytes));
            }
        }
    }

    /// The most it grew over its value at the first minute, up to the end,
    /// if it was read at both.
    pub fn growth(&self) -> Option<i64> {
        self.at_end?;
        Some(self.max_settled_to_end? as i64 - self.at_settled? as i64)
    }
}

impl Resident {
    /// How its shared memory changed from the first minute to the end.
    pub fn shared_growth(&self) -> Option<i64> {
        Some(self.shared_at_end? as i64 - self.shared_at_settled? as i64)
    }

    /// How its file-backed pages changed from the first minute to the end.
    pub fn file_growth(&self) -> Option<i64> {
        Some(self.file_at_end? as i64 - self.file_at_settled? as i64)
    }

    /// " (files +0.01, shared memory +0.28)": where its growth is, if read.
    fn growth_parts(&self) -> String {
        match (self.file_growth(), self.shared_growth()) {
            (Some(file), Some(shared)) => format!(
                " (files {:+.2}, shared memory {:+.2})",
                file as f64 / 1e6,
                shared as f64 / 1e6
            ),
            _ => String::new(),
        }
    }
}

/// G4, for a run long enough to have a settled value and a minute after
/// it; `None` for a shorter one.
pub fn gate(residents: &[Resident], seconds: f64) -> Option<Gate> {
    if seconds < 2.0 * SETTLED_S {
        return None;
    }
    let growths: Vec<String> = residents
        .iter()
        .map(|r| match r.growth() {
            Some(g) => format!(
                "{} {:+.2} MB{}",
                r.process,
                g as f64 / 1e6,
                r.growth_parts()
            ),
            None => format!("{} not read", r.process),
        })
        .collect();
    let flat = residents
        .iter()
        .all(|r| r.growth().is_some_and(|g| g <= FLAT_BYTES as i64));
    Some(Gate::check(
        "G4",
        "resident memory from 60 s to the end",
        format!(
            "each grows <= {:.1} MB over its 60 s value, at any reading",
            FLAT_BYTES as f64 / 1e6
        ),
        growths.join(", "),
        flat,
    ))
}

/// `VmRSS` and `RssShmem` of a live process.
fn read_memory(pid: u32) -> Option<Reading> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    parse_status(&status)
}

/// The two fields of a `/proc/PID/status` text, in bytes.
fn parse_status(status: &str) -> Option<Reading> {
    let kib = |field: &str| -> Option<u64> {
        let line = status.lines().find(|l| l.starts_with(field))?;
        let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb * 1024)
    };
    Some(Reading {
        resident: kib("VmRSS:")?,
        shared: kib("RssShmem:").unwrap_or(0),
        file: kib("RssFile:").unwrap_or(0),
    })
}

/// Reads the processes' memory once a second until stopped.
pub struct Watch {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Vec<Resident>>,
}

impl Watch {
    /// Watches `processes` (name, pid) of a loop that ends `end_s` from now.
    pub fn start(processes: Vec<(&'static str, u32)>, end_s: f64) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = stop.clone();
        let thread = std::thread::spawn(move || {
            let start = Instant::now();
            let mut residents: Vec<Resident> = processes
                .iter()
                .map(|(name, _)| Resident::new(name))
                .collect();
            while !stopped.load(Ordering::Relaxed) {
                let elapsed = start.elapsed().as_secs_f64();
                for ((_, pid), resident) in processes.iter().zip(&mut residents) {
                    if let Some(reading) = read_memory(*pid) {
                        resident.observe(elapsed, reading, end_s);
                    }
                }
                std::thread::sleep(Duration::from_secs(1));
            }
            residents
        });
        Self { stop, thread }
    }

    pub fn finish(self) -> Vec<Resident> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reading of `resident` bytes, a tenth of them shared.
    fn at(resident: u64) -> Reading {
        Reading {
            resident,
            shared: resident / 10,
            file: resident / 5,
        }
    }

    #[test]
    fn status_gives_resident_and_shared_memory_in_bytes() {
        let status = "Name:\ttandem-recorder\nVmRSS:\t   11868 kB\nRssAnon:\t    4096 kB\n\
                      RssFile:\t    5000 kB\nRssShmem:\t    2772 kB\n";
        assert_eq!(
            parse_status(status),
            Some(Reading {
                resident: 11868 * 1024,
                shared: 2772 * 1024,
                file: 5000 * 1024,
            })
        );
        assert_eq!(parse_status("Name:\tx\n"), None, "no VmRSS: not read");
    }

    #[test]
    fn growth_runs_from_the_first_minute_to_the_last_reading_of_the_loop() {
        let mut r = Resident::new("tandem-recorder");
        r.observe(1.0, at(5_000_000), 120.0);
        r.observe(60.5, at(10_000_000), 120.0);
        r.observe(90.0, at(10_400_000), 120.0);
        r.observe(119.5, at(10_100_000), 120.0);
        // After the loop's end: writing its summary, not growth with the run.
        r.observe(121.0, at(30_000_000), 120.0);
        assert_eq!(r.at_settled, Some(10_000_000));
        assert_eq!(r.at_end, Some(10_100_000));
        assert_eq!(
            r.growth(),
            Some(400_000),
            "the most it grew, not where it ended"
        );
        assert_eq!(r.max, 30_000_000);
        assert_eq!(r.shared_growth(), Some(10_000));
        assert_eq!(r.file_growth(), Some(20_000));
        let judged = gate(&[r.clone()], 120.0).unwrap();
        assert_eq!(judged.verdict, crate::gates::Verdict::Pass, "{judged:?}");
        r.observe(119.9, at(11_000_001), 120.0);
        let judged = gate(&[r], 120.0).unwrap();
        assert_eq!(judged.verdict, crate::gates::Verdict::Fail, "{judged:?}");
        assert!(
            judged
                .observed
                .contains("tandem-recorder +1.00 MB (files +0.20, shared memory +0.10)"),
            "{}",
            judged.observed
        );
    }

    #[test]
    fn a_run_shorter_than_two_minutes_or_a_process_never_read_is_not_passed() {
        assert!(gate(&[], 119.0).is_none());
        let unread = Resident::new("tandem-probe");
        let judged = gate(&[unread], 3600.0).unwrap();
        assert_eq!(judged.verdict, crate::gates::Verdict::Fail);
        assert!(judged.observed.contains("tandem-probe not read"));
    }
}
