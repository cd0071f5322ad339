//! Figures of merit of a recorded run, and the side-by-side table.

use crate::read::Recording;
use serde::Serialize;

/// A run's synchronization and loop figures.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    pub label: String,
    pub path: String,
    pub gain: Option<String>,
    pub method: Option<String>,
    /// The gain's certified decay rate (1/s) as recorded with it, if any.
    pub certified_decay_rate: Option<f64>,
    /// Whether that certificate covers the run's object (its plant or its
    /// box); None for a file recorded before the recorder said so.
    pub object_certified: Option<bool>,
    pub samples: usize,
    pub duration_s: f64,
    pub initial_error: f64,
    /// First time after which |e| stays under 2 % of |e(0)|.
    pub settling_time_s: Option<f64>,
    /// ∫ |e|² dt.
    pub ise: f64,
    pub rms_error: f64,
    pub final_error: f64,
    pub peak_abs_v: f64,
    /// ∫ v² dt.
    pub control_energy: f64,
    /// Master samples missing from the recording (gaps in the sequence).
    pub lost_samples: u64,
    /// Ticks the slave reported as lost (it held its input over them).
    pub slave_gaps: u64,
    /// Recorded master ticks without a recorded answer (a dead slave's).
    pub unanswered_ticks: u64,
    /// Slave samples sent in safe mode (its master missing): they differ
    /// from the reference by design and are left out of the latencies.
    pub safe_ticks: u64,
    /// Master streams in the file (a restarted master adds one).
    pub streams: u64,
    /// Late samples of ticks the slave's safe mode had covered, from its
    /// last statistics in the file (never applied twice).
    pub stale_samples: u64,
    pub deadline_misses: u64,
    pub latency_p50_us: Option<f64>,
    pub latency_p99_us: Option<f64>,
    pub latency_p999_us: Option<f64>,
    pub latency_max_us: Option<f64>,
    pub complete: bool,
    pub damage: Option<String>,
    /// `verify`'s replay, said in a few words (None: not verified).
    pub replay: Option<String>,
    /// `verify`'s timing against the certificate, in a few words.
    pub timing_certificate: Option<String>,
}

impl Metrics {
    /// The figures with `verify`'s verdict on the same file.
    pub fn with_verdict(mut self, verdict: &crate::verify::Verdict) -> Self {
        let r = &verdict.replay;
        self.replay = Some(match &r.first_divergence {
            None => format!("identical ({} ticks)", r.compared),
            Some(d) => format!("diverges at tick {} ({} {})", d.tick, d.topic, d.field),
        });
        let t = &verdict.timing;
        let n_max = t.max_held.map_or("none".into(), |n| n.to_string());
        let runs = t.longest_held_run.max(t.longest_safe_run);
        self.timing_certificate = Some(match &t.why {
            None => format!("yes ({runs} <= N_max {n_max})"),
            Some(why) => format!("no: {why}"),
        });
        self
    }
}

fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[rank - 1])
}

impl Metrics {
    pub fn of(run: &Recording) -> Self {
        let errors = &run.error;
        let dt = match errors.as_slice() {
            [a, b, ..] => b.t - a.t,
            _ => 0.0,
        };
        let initial = errors.first().map_or(0.0, |e| e.norm);
        // fold from +0.0: an empty f64 `sum()` is -0.0, printed "-0.0000e0".
        let ise: f64 = errors.iter().fold(0.0, |a, e| a + e.norm * e.norm * dt);
        let rms_error = if errors.is_empty() {
            0.0
        } else {
            (errors.iter().map(|e| e.norm * e.norm).sum::<f64>() / errors.len() as f64).sqrt()
        };
        let peak_abs_v = run.control.iter().map(|c| c.v.abs()).fold(0.0, f64::max);
        let control_energy = run.control.iter().fold(0.0, |a, c| a + c.v * c.v * dt);
        let lost_samples = run
            .master
            .windows(2)
            .map(|w| w[1].seq.saturating_sub(w[0].seq + 1))
            .sum();
        let latencies = answer_latencies(run);
        let safe_ticks = run.timing.iter().filter(|t| t.safe_mode).count() as u64;
        let answers = run.slave.len() as u64 - safe_ticks.min(run.slave.len() as u64);
        let gains = run.metadata.get(crate::metadata::GAINS);
        Self {
            label: run.label.clone(),
            path: run.path.display().to_string(),
            gain: gains.and_then(|g| g.get(crate::metadata::GAIN_K).cloned()),
            method: gains.and_then(|g| g.get(crate::metadata::GAIN_METHOD).cloned()),
            certified_decay_rate: gains
                .and_then(|g| g.get(crate::metadata::GAIN_CERTIFIED_DECAY_RATE))
                .and_then(|r| r.parse().ok()),
            object_certified: gains
                .and_then(|g| g.get(crate::metadata::GAIN_OBJECT_CERTIFIED))
                .and_then(|r| r.parse().ok()),
            samples: errors.len(),
            duration_s: spans_of_streams(errors.iter().map(|e| e.t)),
            initial_error: initial,
            settling_time_s: settling_time(errors),
            ise,
            rms_error,
            final_error: errors.last().map_or(0.0, |e| e.norm),
            peak_abs_v,
            control_energy,
            lost_samples,
            slave_gaps: run.timing.iter().filter(|t| t.gap).count() as u64,
            unanswered_ticks: (run.master.len() as u64).saturating_sub(answers),
            safe_ticks,
            stale_samples: run
                .slave_stats
                .iter()
                .map(|s| s.stale_samples)
                .max()
                .unwrap_or(0),
            streams: streams(run),
            deadline_misses: run.timing.iter().filter(|t| t.deadline_miss).count() as u64,
            latency_p50_us: percentile(&latencies, 0.5),
            latency_p99_us: percentile(&latencies, 0.99),
            latency_p999_us: percentile(&latencies, 0.999),
            latency_max_us: latencies.last().copied(),
            complete: run.complete(),
            damage: run.damage.clone(),
            replay: None,
            timing_certificate: None,
        }
    }
}

/// When |e| last fell below 2 % of its initial value for good (None: it
/// never did, or there is no sample).
fn settling_time(errors: &[crate::schema::SyncError]) -> Option<f64> {
    let threshold = 0.02 * errors.first()?.norm;
    match errors.iter().rposition(|e| e.norm >= threshold) {
        None => Some(errors[0].t),
        Some(i) if i + 1 < errors.len() => Some(errors[i + 1].t),
        Some(_) => None,
    }
}

/// The latencies of the slave's answers (safe-mode samples left out), sorted.
fn answer_latencies(run: &Recording) -> Vec<f64> {
    let mut latencies: Vec<f64> = run
        .timing
        .iter()
        .filter(|t| !t.safe_mode)
        .map(|t| t.latency_us)
        .collect();
    latencies.sort_by(f64::total_cmp);
    latencies
}

/// Master streams in the file: each step back in its ticks is a restart.
fn streams(run: &Recording) -> u64 {
    let restarts = run
        .master
        .windows(2)
        .filter(|w| w[1].seq < w[0].seq)
        .count() as u64;
    restarts + u64::from(!run.master.is_empty())
}

/// Total sim time covered: a restarted master starts t again at 0, so the
/// spans of the streams add up.
fn spans_of_streams(times: impl Iterator<Item = f64>) -> f64 {
    let mut total = 0.0;
    let mut span: Option<(f64, f64)> = None;
    for t in times {
        span = match span {
            Some((first, last)) if t >= last => Some((first, t)),
            Some((first, last)) => {
                total += last - first;
                Some((t, t))
            }
            None => Some((t, t)),
        };
    }
    total + span.map_or(0.0, |(first, last)| last - first)
}

fn opt(v: Option<f64>, precision: usize) -> String {
    v.map_or("–".to_string(), |v| format!("{v:.precision$}"))
}

/// A figure of the error, or "–" for a run without samples (where 0 would
/// read as perfect synchronization).
fn if_samples(m: &Metrics, value: f64, precision: usize) -> String {
    if m.samples == 0 {
        "–".into()
    } else {
        format!("{value:.precision$e}")
    }
}

/// How one row of the table shows a run.
type Cell = Box<dyn Fn(&Metrics) -> String>;

/// The rows on the run's error and effort.
fn error_rows() -> Vec<(&'static str, Cell)> {
    let unless_empty = |precision: usize, value: fn(&Metrics) -> f64| -> Cell {
        Box::new(move |m| {
            if m.samples == 0 {
                "–".into()
            } else {
                format!("{:.precision$}", value(m))
            }
        })
    };
    vec![
        (
            "gain method",
            Box::new(|m| m.method.clone().unwrap_or("–".into())),
        ),
        (
            "certified decay rate (1/s)",
            Box::new(|m| match m.object_certified {
                Some(false) => "none for this object".into(),
                _ => opt(m.certified_decay_rate, 4),
            }),
        ),
        (
            "object in the gain's certificate",
            Box::new(|m| match m.object_certified {
                Some(true) => "yes".into(),
                Some(false) => "no".into(),
                None => "–".into(),
            }),
        ),
        ("samples", Box::new(|m| m.samples.to_string())),
        ("duration (s)", Box::new(|m| format!("{:.3}", m.duration_s))),
        ("initial error", unless_empty(4, |m| m.initial_error)),
        (
            "settling time, 2 % (s)",
            Box::new(|m| opt(m.settling_time_s, 3)),
        ),
        ("ISE ∫|e|² dt", Box::new(|m| if_samples(m, m.ise, 4))),
        ("RMS error", Box::new(|m| if_samples(m, m.rms_error, 4))),
        ("final error", Box::new(|m| if_samples(m, m.final_error, 3))),
        ("peak abs v (N)", unless_empty(2, |m| m.peak_abs_v)),
        (
            "control energy ∫v² dt (N²s)",
            Box::new(|m| if_samples(m, m.control_energy, 4)),
        ),
    ]
}

/// The rows on how the loop ran and what the file holds.
fn loop_rows() -> Vec<(&'static str, Cell)> {
    let count = |value: fn(&Metrics) -> u64| -> Cell { Box::new(move |m| value(m).to_string()) };
    vec![
        ("lost samples", count(|m| m.lost_samples)),
        ("slave-reported gaps", count(|m| m.slave_gaps)),
        ("unanswered master ticks", count(|m| m.unanswered_ticks)),
        ("safe-mode ticks", count(|m| m.safe_ticks)),
        ("stale samples (skipped)", count(|m| m.stale_samples)),
        ("master streams", count(|m| m.streams)),
        ("deadline misses", count(|m| m.deadline_misses)),
        ("latency p50 (µs)", Box::new(|m| opt(m.latency_p50_us, 1))),
        ("latency p99 (µs)", Box::new(|m| opt(m.latency_p99_us, 1))),
        (
            "latency p99.9 (µs)",
            Box::new(|m| opt(m.latency_p999_us, 1)),
        ),
        ("latency max (µs)", Box::new(|m| opt(m.latency_max_us, 1))),
        (
            "replay (verify)",
            Box::new(|m| m.replay.clone().unwrap_or("–".into())),
        ),
        (
            "timing inside the certificate",
            Box::new(|m| m.timing_certificate.clone().unwrap_or("–".into())),
        ),
        (
            "file",
            Box::new(|m| match &m.damage {
                None if m.complete => "complete".into(),
                None => "no summary".into(),
                Some(_) => "cut short (intact part read)".into(),
            }),
        ),
    ]
}

/// The runs side by side, one column each.
pub fn markdown(metrics: &[Metrics]) -> String {
    let mut out = String::from("| figure |");
    for m in metrics {
        out.push_str(&format!(" {} |", m.label));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(metrics.len()));
    out.push('\n');
    for (name, cell) in error_rows().into_iter().chain(loop_rows()) {
        out.push_str(&format!("| {name} |"));
        for m in metrics {
            out.push_str(&format!(" {} |", cell(m)));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn a_run_without_samples_shows_dashes_not_zero_error() {
        let metrics = Metrics::of(&Recording::default());
        let table = markdown(&[metrics]);
        assert!(!table.contains("e0"), "{table}");
        for row in ["ISE", "RMS error", "final error", "initial error"] {
            let line = table.lines().find(|l| l.contains(row)).unwrap();
            assert!(line.ends_with("| – |"), "{line}");
        }
    }

    #[test]
    fn the_table_shows_the_recorded_certified_rate() {
        let mut run = Recording::default();
        run.metadata.insert(
            "tandem.gains".into(),
            BTreeMap::from([("certified_decay_rate".into(), "0.786".into())]),
        );
        let table = markdown(&[Metrics::of(&run), Metrics::of(&Recording::default())]);
        let row = table
            .lines()
            .find(|l| l.contains("certified decay rate"))
            .unwrap();
        assert_eq!(row, "| certified decay rate (1/s) | 0.7860 | – |");
    }

    #[test]
    fn a_rate_certified_for_another_object_is_not_shown_as_this_runs() {
        let gains = |certified: &str| {
            let mut run = Recording::default();
            run.metadata.insert(
                "tandem.gains".into(),
                BTreeMap::from([
                    ("certified_decay_rate".into(), "0.786".into()),
                    ("object_certified".into(), certified.into()),
                ]),
            );
            Metrics::of(&run)
        };
        let table = markdown(&[
            gains("false"),
            gains("true"),
            Metrics::of(&Recording::default()),
        ]);
        let row = |name: &str| {
            table
                .lines()
                .find(|l| l.contains(name))
                .unwrap()
                .to_string()
        };
        assert_eq!(
            row("certified decay rate"),
            "| certified decay rate (1/s) | none for this object | 0.7860 | – |"
        );
        assert_eq!(
            row("object in the gain's certificate"),
            "| object in the gain's certificate | no | yes | – |"
        );
    }

    #[test]
    fn the_spans_of_restarted_streams_add_up() {
        let times = [0.0, 1.0, 2.0, 0.0, 0.5, 3.0];
        assert_eq!(spans_of_streams(times.into_iter()), 5.0);
        assert_eq!(spans_of_streams(std::iter::empty()), 0.0);
    }
}
