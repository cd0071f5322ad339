//! Whether a recording holds its whole run: a file cut short (a recorder
//! killed mid-run, an interrupted copy) still reads and replays up to the
//! cut, so its verdict must say where the evidence ends, never pass as whole.

use serde::{Deserialize, Serialize};
use tandem_format::read::{DamageKind, FileInfo, Sample, Stored, Visit};

/// How far a file's master stream reaches, as it is read.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Extent {
    /// The last master sample in file order: (seq, t).
    last_tick: Option<(u64, f64)>,
    /// The master's latest statistics: (ticks so far, whether final).
    published: Option<(u64, bool)>,
}

impl Visit for Extent {
    fn sample(&mut self, sample: &Sample, _: &Stored<'_>) {
        self.take(sample);
    }
}

impl Extent {
    pub fn take(&mut self, sample: &Sample) {
        match sample {
            Sample::Master(m) => self.last_tick = Some((m.seq, m.t)),
            Sample::MasterStats(s) => self.published = Some((s.counters.cycles, s.last)),
            _ => {}
        }
    }
}

/// The completeness finding of one file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Completeness {
    /// The file ends with its end record (the recorder's `tandem.recorder`
    /// metadata, written last) and nothing is damaged.
    pub complete: bool,
    /// Sequence number and time (s) of the last master tick present.
    pub last_tick: Option<u64>,
    pub last_tick_t: Option<f64>,
    /// Ticks the master had published by its latest statistics in the file.
    pub published: Option<u64>,
    /// Whether those are the master's final statistics.
    pub published_final: bool,
    /// Why the file is not complete.
    pub why: Option<String>,
    /// The files named as its parts are not one recording (the file set
    /// is wrong, not the run).
    #[serde(default)]
    pub file_set_wrong: bool,
}

impl Completeness {
    /// The finding for a file read to its end (`info`), whose master stream
    /// reached as far as `extent`.
    pub fn of(info: &FileInfo, extent: &Extent) -> Self {
        let end_record = info
            .metadata
            .contains_key(tandem_format::metadata::RECORDER);
        let why = match (&info.damage, end_record) {
            (Some(damage), _) => Some(damage.why.clone()),
            (None, false) => Some(format!(
                "no end record (the `{}` metadata the recorder writes last)",
                tandem_format::metadata::RECORDER
            )),
            (None, true) => None,
        };
        Self {
            complete: why.is_none(),
            last_tick: extent.last_tick.map(|(seq, _)| seq),
            last_tick_t: extent.last_tick.map(|(_, t)| t),
            published: extent.published.map(|(n, _)| n),
            published_final: extent.published.is_some_and(|(_, last)| last),
            why,
            file_set_wrong: info
                .damage
                .as_ref()
                .is_some_and(|d| d.kind == DamageKind::FileSet),
        }
    }

    /// One line for people: "complete (...)" or "cut short: why (...)".
    pub fn describe(&self) -> String {
        let tick = match (self.last_tick, self.last_tick_t) {
            (Some(seq), Some(t)) => format!("last tick present {seq} (t = {t:.3} s)"),
            _ => "no master tick present".to_string(),
        };
        let published = match (self.published, self.published_final) {
            (Some(n), true) => format!(", the master published {n} ticks (its final statistics)"),
            (Some(n), false) => {
                format!(", the master had published {n} ticks by its last statistics in the file")
            }
            (None, _) => ", no master statistics in the file".to_string(),
        };
        match &self.why {
            None => format!("complete ({tick}{published})"),
            Some(why) if self.file_set_wrong => {
                format!("in parts that are not one recording: {why} ({tick}{published})")
            }
            Some(why) => format!("cut short: {why} ({tick}{published})"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use tandem_format::schema::MasterStats;
    use tandem_format::ticks::MasterTick;

    fn master(seq: u64) -> Sample {
        Sample::Master(MasterTick {
            t: seq as f64 / 1000.0,
            seq,
            x: Default::default(),
            u: Default::default(),
            mode: 1,
            flags: 0,
        })
    }

    fn stats(cycles: u64, last: bool) -> Sample {
        Sample::MasterStats(MasterStats {
            t: 0.0,
            seq: 0,
            counters: tandem_runtime::stats::Counters {
                cycles,
                ..Default::default()
            },
            cpu_percent: 0.0,
            jitter_p50_us: 0.0,
            jitter_p99_us: 0.0,
            jitter_p999_us: 0.0,
            jitter_max_us: 0.0,
            last,
        })
    }

    fn extent(samples: &[Sample]) -> Extent {
        let mut extent = Extent::default();
        samples.iter().for_each(|s| extent.take(s));
        extent
    }

    fn ended() -> FileInfo {
        FileInfo {
            metadata: BTreeMap::from([(
                tandem_format::metadata::RECORDER.to_string(),
                BTreeMap::new(),
            )]),
            ..FileInfo::default()
        }
    }

    #[test]
    fn a_file_with_its_end_record_and_no_damage_is_complete() {
        let found = Completeness::of(&ended(), &extent(&[master(0), master(1), stats(2, true)]));
        assert!(found.complete);
        assert_eq!((found.last_tick, found.published), (Some(1), Some(2)));
        assert_eq!(
            found.describe(),
            "complete (last tick present 1 (t = 0.001 s), the master published 2 ticks (its final statistics))"
        );
    }

    #[test]
    fn damage_or_a_missing_end_record_is_cut_short_naming_the_last_tick() {
        let mut damaged = ended();
        damaged.damage = Some(tandem_format::read::Damage::cut_short(
            "the file ends at byte 9000 inside a record",
        ));
        let samples = [master(0), stats(1, false), master(1), master(2)];
        let found = Completeness::of(&damaged, &extent(&samples));
        assert!(!found.complete);
        assert_eq!(
            found.describe(),
            "cut short: the file ends at byte 9000 inside a record (last tick present 2 \
             (t = 0.002 s), the master had published 1 ticks by its last statistics in the file)"
        );
        let found = Completeness::of(&FileInfo::default(), &extent(&[]));
        assert!(!found.complete);
        assert_eq!(
            found.describe(),
            "cut short: no end record (the `tandem.recorder` metadata the recorder writes last) \
             (no master tick present, no master statistics in the file)"
        );
    }

    #[test]
    fn parts_that_are_not_one_recording_are_said_so_never_cut_short() {
        let mut mixed = ended();
        mixed.damage = Some(tandem_format::read::Damage::file_set(
            "b/run.002.mcap is of run x, not of run y that b/run.mcap records",
        ));
        let found = Completeness::of(&mixed, &extent(&[master(0)]));
        assert!(!found.complete && found.file_set_wrong);
        let said = found.describe();
        assert!(
            said.starts_with("in parts that are not one recording: b/run.002.mcap")
                && !said.contains("cut short"),
            "{said}"
        );
    }
}
