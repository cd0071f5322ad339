//! Figures of merit of a recorded run, and the side-by-side table.

use serde::{Deserialize, Serialize};
use tandem_format::read::{FileInfo, Recording, Sample, Stored, Visit};
use tandem_format::stream::StreamAccount;
use tandem_runtime::stats::Percentiles;
use tandem_runtime::wire::Flags;

/// What `report --json` prints: each run's figures, and where the table
/// and the plots were written.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReportOutput {
    pub runs: Vec<Metrics>,
    pub table: std::path::PathBuf,
    pub plots: Vec<std::path::PathBuf>,
    /// `replay`'s: each replay written, and what it assumed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub replays: Vec<crate::what_if::ReplaySummary>,
}

/// The last component of `path`, for a legend.
fn file_name(path: &str) -> &str {
    std::path::Path::new(path)
        .file_name()
        .and_then(|name| name.to_str())
        .unwrap_or(path)
}

/// A run's synchronization and loop figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Metrics {
    pub label: String,
    pub path: String,
    /// The recording this one replays under another gain (`replay`'s).
    #[serde(default)]
    pub replay_of: Option<String>,
    pub gain: Option<String>,
    pub method: Option<String>,
    /// The gain's certified decay rate (1/s) as recorded with it, if any.
    pub certified_decay_rate: Option<f64>,
    /// Whether that certificate covers the run's object (its plant or its
    /// box); None for a file recorded before the recorder said so.
    pub object_certified: Option<bool>,
    /// Slave answers (its error samples, safe ones included).
    pub samples: usize,
    pub master_samples: u64,
    pub duration_s: f64,
    pub initial_error: f64,
    /// When the first error sample was taken (s).
    pub first_error_t: Option<f64>,
    /// The certificate's bound on |e| for the run as it ran (Fig. 6 draws
    /// it), from `verify`'s figures; None with `error_bound_missing` saying
    /// why.
    pub error_bound: Option<crate::error_bound::ErrorBound>,
    /// A run whose answers were held: the held-input certificate's bound
    /// for its longest held run, stepped tick by tick, in place of it.
    #[serde(default)]
    pub held_error_bound: Option<crate::held_bound::HeldErrorBound>,
    pub error_bound_missing: Option<String>,
    /// First time after which |e| stays under 2 % of |e(0)|.
    pub settling_time_s: Option<f64>,
    /// ∫ |e|² dt.
    pub ise: f64,
    pub rms_error: f64,
    pub final_error: f64,
    pub peak_abs_v: f64,
    /// The largest |x_i| of the master: the scale of round-off in e.
    #[serde(default)]
    pub master_state_high: f64,
    /// ∫ v² dt.
    pub control_energy: f64,
    /// The controls' unit (the family's N; a model's inputs', joined).
    #[serde(default = "newton")]
    pub control_unit: String,
    /// Master samples missing from the recording (`tandem_format::stream`:
    /// the ticks of each stream before its first recorded one, and gaps).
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
    /// Master publish to slave publish over the answers (safe-mode ticks
    /// left out); None without one. Mean and max exact, the quantiles to 5
    /// significant digits.
    pub latency_us: Option<Percentiles>,
    pub complete: bool,
    pub damage: Option<String>,
    /// `verify`'s replay, said in a few words (None: not verified).
    pub replay: Option<String>,
    /// `verify`'s timing against the certificate, in a few words.
    pub timing_certificate: Option<String>,
    /// `verify`'s verdict in one word.
    pub verdict: Option<crate::verify::Word>,
    /// Whether the file holds its whole run, and where it ends.
    pub completeness: Option<crate::completeness::Completeness>,
}

impl Metrics {
    /// The figures with `verify`'s verdict on the same file.
    pub fn with_verdict(mut self, verdict: &crate::verify::Verdict) -> Self {
        let r = &verdict.replay;
        self.replay = Some(match &r.first_divergence {
            None if r.close > 0 => format!(
                "identical ({} ticks, {} of them within {:e}: an earlier stepper's)",
                r.compared,
                r.close,
                crate::replay::EARLIER_STEPPER_TOLERANCE
            ),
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
        self.verdict = Some(verdict.verdict);
        let first = self.first_error_t.map(|t| (t, self.initial_error));
        match crate::error_bound::ErrorBound::of(t, first) {
            Ok(bound) => (self.error_bound, self.error_bound_missing) = (Some(bound), None),
            Err(why) => self.error_bound_missing = Some(why),
        }
        self
    }

    /// The held-input bound `report` drew for the run, or why it could not.
    pub fn with_held_bound(
        mut self,
        held: Result<&crate::held_bound::HeldErrorBound, String>,
    ) -> Self {
        match held {
            Ok(bound) => {
                (self.held_error_bound, self.error_bound_missing) = (Some(bound.clone()), None)
            }
            Err(why) => {
                let before = self.error_bound_missing.take().unwrap_or_default();
                self.error_bound_missing = Some(format!("{before}; no held bound: {why}"));
            }
        }
        self
    }

    /// The rate of the bound drawn for the run, if one is.
    fn bound_rate(&self) -> Option<f64> {
        (self.error_bound.map(|b| b.rate)).or(self.held_error_bound.as_ref().map(|b| b.rate))
    }

    /// Fig. 6's legend for the run: its label, how its gain was made and
    /// the rate certified for the loop as it ran.
    pub fn legend(&self) -> String {
        let method = self.method.as_deref().unwrap_or("gain not recorded");
        let replayed = match &self.replay_of {
            Some(source) => format!(", replaying {}", file_name(source)),
            None => String::new(),
        };
        match self.bound_rate() {
            Some(rate) => format!(
                "{}: {method}{replayed}, certified {rate:.4} 1/s",
                self.label
            ),
            None => format!("{}: {method}{replayed}, no certified bound", self.label),
        }
    }

    /// The figures with the completeness finding of the same file.
    pub fn with_completeness(mut self, found: crate::completeness::Completeness) -> Self {
        self.completeness = Some(found);
        self
    }
}

impl Metrics {
    /// The figures of a recording in memory.
    pub fn of(run: &Recording) -> Self {
        let mut figures = Figures::default();
        for sample in run.samples() {
            figures.take(&sample);
        }
        figures.metrics(&run.info())
    }
}

/// Latencies are kept to the nanosecond below 262 µs and to 5 significant
/// digits above (hdrhistogram): a bounded histogram instead of every value.
const LATENCY_DIGITS: u8 = 5;
/// Latencies above this (ns) count as this much.
const LATENCY_HIGHEST_NS: u64 = 60_000_000_000;

/// The running sums and counts the figures need, taken one sample at a
/// time in file order: memory does not grow with the recording.
#[derive(Debug, Clone)]
pub struct Figures {
    errors: u64,
    /// t of the first two error samples: their step is the run's dt.
    first_t: Option<f64>,
    dt: Option<f64>,
    initial_error: f64,
    final_error: f64,
    /// |e|² and v² taken before dt is known (the first error sample, and
    /// the controls beside it).
    early_ise: Vec<f64>,
    early_energy: Vec<f64>,
    ise: f64,
    control_energy: f64,
    sum_squares: f64,
    settling: Settling,
    span: StreamSpans,
    peak_abs_v: f64,
    master_state_high: f64,
    master: StreamAccount,
    slave: u64,
    safe_ticks: u64,
    slave_gaps: u64,
    deadline_misses: u64,
    stale_samples: u64,
    latencies: hdrhistogram::Histogram<u32>,
    latency_max_us: Option<f64>,
    latency_sum_us: f64,
}

impl Default for Figures {
    fn default() -> Self {
        Self {
            errors: 0,
            first_t: None,
            dt: None,
            initial_error: 0.0,
            final_error: 0.0,
            early_ise: Vec::new(),
            early_energy: Vec::new(),
            // from +0.0: an empty f64 `sum()` is -0.0, printed "-0.0000e0".
            ise: 0.0,
            control_energy: 0.0,
            sum_squares: 0.0,
            settling: Settling::default(),
            span: StreamSpans::default(),
            peak_abs_v: 0.0,
            master_state_high: 0.0,
            master: StreamAccount::default(),
            slave: 0,
            safe_ticks: 0,
            slave_gaps: 0,
            deadline_misses: 0,
            stale_samples: 0,
            latencies: hdrhistogram::Histogram::new_with_bounds(
                1,
                LATENCY_HIGHEST_NS,
                LATENCY_DIGITS,
            )
            .expect("valid histogram bounds"),
            latency_max_us: None,
            latency_sum_us: 0.0,
        }
    }
}

impl Visit for Figures {
    fn sample(&mut self, sample: &Sample, _: &Stored<'_>) {
        self.take(sample);
    }
}

impl Figures {
    pub fn take(&mut self, sample: &Sample) {
        match sample {
            Sample::Error(e) => self.error(e.t, e.norm),
            Sample::Control(c) => {
                // |v|² and max |v_i| over the inputs (the padding is zeros).
                let square = c.v.norm_squared();
                self.peak_abs_v = self.peak_abs_v.max(c.v.amax());
                match self.dt {
                    Some(dt) => self.control_energy += square * dt,
                    None => self.early_energy.push(square),
                }
            }
            Sample::Master(m) => {
                self.master_state_high = self.master_state_high.max(m.x.amax());
                self.master
                    .arrive(m.seq, None, m.flags().contains(Flags::FINAL));
            }
            Sample::Slave(_) => self.slave += 1,
            Sample::Timing(t) => self.timing(t),
            Sample::SlaveStats(s) => {
                self.stale_samples = self.stale_samples.max(s.counters.stale_samples)
            }
            _ => {}
        }
    }

    fn error(&mut self, t: f64, norm: f64) {
        self.errors += 1;
        if self.errors == 1 {
            self.initial_error = norm;
            self.settling = Settling::below(0.02 * norm);
        }
        self.final_error = norm;
        self.sum_squares += norm * norm;
        self.settling.take(t, norm);
        self.span.take(t);
        match (self.first_t, self.dt) {
            (None, _) => self.first_t = Some(t),
            (Some(first), None) => self.set_dt(t - first),
            _ => {}
        }
        match self.dt {
            Some(dt) => self.ise += norm * norm * dt,
            None => self.early_ise.push(norm * norm),
        }
    }

    /// The step is known: the terms taken before it are summed, in order.
    fn set_dt(&mut self, dt: f64) {
        self.dt = Some(dt);
        for square in std::mem::take(&mut self.early_ise) {
            self.ise += square * dt;
        }
        for square in std::mem::take(&mut self.early_energy) {
            self.control_energy += square * dt;
        }
    }

    fn timing(&mut self, t: &tandem_format::schema::LoopTiming) {
        self.slave_gaps += u64::from(t.gap);
        self.deadline_misses += u64::from(t.deadline_miss);
        if t.safe_mode {
            self.safe_ticks += 1;
            return;
        }
        // The recorder writes whole nanoseconds over 1e3.
        let ns = (t.latency_us * 1e3).round().max(0.0) as u64;
        self.latencies.saturating_record(ns);
        self.latency_sum_us += t.latency_us;
        self.latency_max_us = Some(
            self.latency_max_us
                .map_or(t.latency_us, |m| m.max(t.latency_us)),
        );
    }

    fn latency(&self) -> Option<Percentiles> {
        let max_us = self.latency_max_us?;
        let mean_us = self.latency_sum_us / self.latencies.len() as f64;
        Some(Percentiles::of(&self.latencies, mean_us, max_us))
    }

    /// The figures, with what the file says besides the samples.
    pub fn metrics(mut self, info: &FileInfo) -> Metrics {
        if self.dt.is_none() {
            self.set_dt(0.0);
        }
        let rms_error = if self.errors == 0 {
            0.0
        } else {
            (self.sum_squares / self.errors as f64).sqrt()
        };
        let answers = self.slave - self.safe_ticks.min(self.slave);
        let gains = info.metadata.get(tandem_format::metadata::GAINS);
        let entry = |name: &str| gains.and_then(|g| g.get(name));
        Metrics {
            control_unit: control_unit(info),
            label: info.label.clone(),
            path: info.path.display().to_string(),
            replay_of: (info.metadata.get(tandem_format::metadata::REPLAY))
                .and_then(|r| r.get(tandem_format::metadata::REPLAY_SOURCE))
                .cloned(),
            gain: entry(tandem_format::metadata::GAIN_K).cloned(),
            method: entry(tandem_format::metadata::GAIN_METHOD).cloned(),
            certified_decay_rate: entry(tandem_format::metadata::GAIN_CERTIFIED_DECAY_RATE)
                .and_then(|r| r.parse().ok()),
            object_certified: entry(tandem_format::metadata::GAIN_OBJECT_CERTIFIED)
                .and_then(|r| r.parse().ok()),
            samples: self.errors as usize,
            master_samples: self.master.recorded,
            duration_s: self.span.total(),
            initial_error: self.initial_error,
            first_error_t: self.first_t,
            error_bound: None,
            held_error_bound: None,
            error_bound_missing: Some("not verified".into()),
            settling_time_s: self.settling.time(),
            ise: self.ise,
            rms_error,
            final_error: self.final_error,
            peak_abs_v: self.peak_abs_v,
            master_state_high: self.master_state_high,
            control_energy: self.control_energy,
            lost_samples: self.master.lost,
            slave_gaps: self.slave_gaps,
            unanswered_ticks: self.master.recorded.saturating_sub(answers),
            safe_ticks: self.safe_ticks,
            stale_samples: self.stale_samples,
            streams: self.master.streams,
            deadline_misses: self.deadline_misses,
            latency_us: self.latency(),
            complete: info.complete(),
            damage: info.damage.as_ref().map(ToString::to_string),
            replay: None,
            timing_certificate: None,
            verdict: None,
            completeness: None,
        }
    }
}

/// When |e| last fell below 2 % of its initial value for good: the time
/// of the first sample of the final stretch below the threshold.
#[derive(Debug, Clone, Copy, Default)]
struct Settling {
    threshold: f64,
    since: Option<f64>,
    seen: bool,
}

impl Settling {
    fn below(threshold: f64) -> Self {
        Self {
            threshold,
            since: None,
            seen: false,
        }
    }

    fn take(&mut self, t: f64, norm: f64) {
        self.seen = true;
        if norm >= self.threshold {
            self.since = None;
        } else if self.since.is_none() {
            self.since = Some(t);
        }
    }

    /// None: it never settled, or there is no sample.
    fn time(&self) -> Option<f64> {
        self.since.filter(|_| self.seen)
    }
}

/// Total sim time covered: a restarted master starts t again at 0, so the
/// spans of the streams add up.
#[derive(Debug, Clone, Copy, Default)]
struct StreamSpans {
    total: f64,
    span: Option<(f64, f64)>,
}

impl StreamSpans {
    fn take(&mut self, t: f64) {
        self.span = match self.span {
            Some((first, last)) if t >= last => Some((first, t)),
            Some((first, last)) => {
                self.total += last - first;
                Some((t, t))
            }
            None => Some((t, t)),
        };
    }

    fn total(&self) -> f64 {
        self.total + self.span.map_or(0.0, |(first, last)| last - first)
    }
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

fn newton() -> String {
    "N".into()
}

/// The unit of the recording's controls: its model's inputs', or N.
fn control_unit(info: &FileInfo) -> String {
    let fields = tandem_format::ticks::ChannelFields::of_file(info);
    let Ok(fields) = fields else { return newton() };
    let mut units: Vec<&str> = (fields.channels().controls().iter())
        .map(|c| c.unit.as_str())
        .collect();
    units.dedup();
    units.join(", ")
}

/// `unit²s`, or `s` for a dimensionless one.
fn energy_unit(unit: &str) -> String {
    match unit {
        "1" => "s".into(),
        unit => format!("{unit}²s"),
    }
}

/// How one row of the table shows a run.
type Cell = Box<dyn Fn(&Metrics) -> String>;

/// The rows on the run's error and effort; `unit`, the controls'.
fn error_rows(unit: &str) -> Vec<(String, Cell)> {
    let unless_empty = |precision: usize, value: fn(&Metrics) -> f64| -> Cell {
        Box::new(move |m| {
            if m.samples == 0 {
                "–".into()
            } else {
                format!("{:.precision$}", value(m))
            }
        })
    };
    let rows: Vec<(&str, Cell)> = vec![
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
        (
            "certified bound on ‖e‖ (as run)",
            Box::new(
                |m| match (&m.error_bound, &m.held_error_bound, &m.error_bound_missing) {
                    (Some(b), _, _) => b.describe(),
                    (None, Some(held), _) => held.describe_with_finding(),
                    (None, None, Some(why)) => format!("none: {why}"),
                    (None, None, None) => "–".into(),
                },
            ),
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
    ];
    let effort: [(String, Cell); 2] = [
        (
            format!("peak abs v ({unit})"),
            unless_empty(2, |m| m.peak_abs_v),
        ),
        (
            format!("control energy ∫v² dt ({})", energy_unit(unit)),
            Box::new(|m| if_samples(m, m.control_energy, 4)),
        ),
    ];
    (rows.into_iter())
        .map(|(name, cell)| (name.to_string(), cell))
        .chain(effort)
        .collect()
}

/// One figure of the latency distribution, "–" where there is none.
fn latency_row(name: &'static str, pick: fn(&Percentiles) -> f64) -> (&'static str, Cell) {
    (
        name,
        Box::new(move |m| opt(m.latency_us.as_ref().map(pick), 1)),
    )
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
        latency_row("latency p50 (µs)", |p| p.p50_us),
        latency_row("latency p99 (µs)", |p| p.p99_us),
        latency_row("latency p99.9 (µs)", |p| p.p999_us),
        latency_row("latency max (µs)", |p| p.max_us),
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
            Box::new(|m| match (&m.completeness, &m.damage) {
                (Some(c), _) if c.file_set_wrong => match c.last_tick {
                    Some(tick) => format!("parts not one recording, read to tick {tick}"),
                    None => "parts not one recording, no tick".into(),
                },
                (Some(c), _) if !c.complete => match c.last_tick {
                    Some(tick) => format!("cut short after tick {tick} (intact part read)"),
                    None => "cut short, no tick (intact part read)".into(),
                },
                (Some(_), _) => "complete".into(),
                (None, None) if m.complete => "complete".into(),
                (None, None) => "no summary".into(),
                (None, Some(_)) => "cut short (intact part read)".into(),
            }),
        ),
        (
            "verdict (verify)",
            Box::new(|m| m.verdict.map_or("–".into(), |w| w.to_string())),
        ),
    ]
}

/// The runs side by side, one column each.
pub fn markdown(metrics: &[Metrics]) -> String {
    let mut out = String::from("| figure |");
    for m in metrics {
        out.push_str(&format!(" {} |", tandem::printable::text(&m.label)));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(metrics.len()));
    out.push('\n');
    let unit = metrics.first().map_or("N", |m| m.control_unit.as_str());
    let loop_rows = loop_rows().into_iter().map(|(n, c)| (n.to_string(), c));
    for (name, cell) in error_rows(unit).into_iter().chain(loop_rows) {
        out.push_str(&format!("| {name} |"));
        for m in metrics {
            out.push_str(&format!(" {} |", tandem::printable::text(&cell(m))));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use tandem::pwa_integrate::{InputVector, StateVector};
    use tandem_format::schema::LoopTiming;
    use tandem_format::ticks::{ControlTick, ErrorTick};

    /// A run of `n` answers with a wobbling error, a spike of v, latencies
    /// of whole nanoseconds (some above the histogram's exact range) and
    /// a stretch of safe ticks.
    fn run(n: u64) -> Recording {
        let mut run = Recording::default();
        for k in 0..n {
            let t = k as f64 * 1e-3;
            let norm = (-(k as f64) / 300.0).exp() * (1.0 + 0.3 * (k as f64).sin());
            let safe = (500..520).contains(&k);
            let latency_ns = 20_000 + (k * 7919) % 400_000 + if k == 777 { 9_000_000 } else { 0 };
            run.error.push(ErrorTick {
                t,
                seq: k,
                e: StateVector::from_fn(|i, _| if i == 0 { norm } else { 0.0 }),
                norm,
            });
            let v = if k == 42 { -900.0 } else { t.cos() };
            run.control.push(ControlTick {
                t,
                seq: k,
                v: InputVector::from_fn(|i, _| if i == 0 { v } else { 0.0 }),
            });
            run.timing.push(LoopTiming {
                t,
                seq: k,
                latency_us: latency_ns as f64 / 1e3,
                receive_latency_us: 0.0,
                deadline_miss: k % 100 == 0,
                gap: k == 3,
                safe_mode: safe,
                held: false,
            });
        }
        run
    }

    /// The figures as their definitions say, from the whole run at once.
    fn by_definition(run: &Recording) -> (f64, f64, f64, f64, Option<f64>, [Option<f64>; 4]) {
        let e = &run.error;
        let dt = e[1].t - e[0].t;
        let ise = e.iter().fold(0.0, |a, e| a + e.norm * e.norm * dt);
        let energy = run
            .control
            .iter()
            .fold(0.0, |a, c| a + c.v[0] * c.v[0] * dt);
        let rms = (e.iter().map(|e| e.norm * e.norm).sum::<f64>() / e.len() as f64).sqrt();
        let peak = run.control.iter().map(|c| c.v[0].abs()).fold(0.0, f64::max);
        let threshold = 0.02 * e[0].norm;
        let settling = match e.iter().rposition(|e| e.norm >= threshold) {
            None => Some(e[0].t),
            Some(i) if i + 1 < e.len() => Some(e[i + 1].t),
            Some(_) => None,
        };
        let mut latencies: Vec<f64> = run
            .timing
            .iter()
            .filter(|t| !t.safe_mode)
            .map(|t| t.latency_us)
            .collect();
        latencies.sort_by(f64::total_cmp);
        let at = |q: f64| {
            let rank = ((q * latencies.len() as f64).ceil() as usize).clamp(1, latencies.len());
            Some(latencies[rank - 1])
        };
        (
            ise,
            energy,
            rms,
            peak,
            settling,
            [at(0.5), at(0.99), at(0.999), latencies.last().copied()],
        )
    }

    #[test]
    fn the_running_figures_equal_their_definitions_over_the_whole_run() {
        let run = run(5000);
        let m = Metrics::of(&run);
        let (ise, energy, rms, peak, settling, latencies) = by_definition(&run);
        assert_eq!(m.ise.to_bits(), ise.to_bits());
        assert_eq!(m.control_energy.to_bits(), energy.to_bits());
        assert_eq!(m.rms_error.to_bits(), rms.to_bits());
        assert_eq!((m.peak_abs_v, m.settling_time_s), (peak, settling));
        assert!(settling.is_some());
        // p50 lies in the histogram's exact range; p99, p99.9 above it,
        // where it keeps 5 significant digits.
        let latency = m.latency_us.unwrap();
        assert_eq!(Some(latency.p50_us), latencies[0]);
        for (got, want) in [
            (Some(latency.p99_us), latencies[1]),
            (Some(latency.p999_us), latencies[2]),
        ] {
            let (got, want) = (got.unwrap(), want.unwrap());
            assert!((got - want).abs() <= want * 1e-5, "{got} vs {want}");
        }
        assert_eq!(Some(latency.max_us), latencies[3]);
        assert_eq!((m.safe_ticks, m.slave_gaps, m.deadline_misses), (20, 1, 50));
        assert_eq!(m.samples, 5000);
    }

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
        let mut spans = StreamSpans::default();
        assert_eq!(spans.total(), 0.0);
        for t in [0.0, 1.0, 2.0, 0.0, 0.5, 3.0] {
            spans.take(t);
        }
        assert_eq!(spans.total(), 5.0);
    }
}
