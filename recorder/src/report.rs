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
    pub deadline_misses: u64,
    pub latency_p50_us: Option<f64>,
    pub latency_p99_us: Option<f64>,
    pub latency_p999_us: Option<f64>,
    pub latency_max_us: Option<f64>,
    pub complete: bool,
    pub damage: Option<String>,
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
        let threshold = 0.02 * initial;
        let settling_time_s = if errors.is_empty() {
            None
        } else {
            match errors.iter().rposition(|e| e.norm >= threshold) {
                None => Some(errors[0].t),
                Some(i) if i + 1 < errors.len() => Some(errors[i + 1].t),
                Some(_) => None,
            }
        };
        let ise: f64 = errors.iter().map(|e| e.norm * e.norm * dt).sum();
        let rms_error = if errors.is_empty() {
            0.0
        } else {
            (errors.iter().map(|e| e.norm * e.norm).sum::<f64>() / errors.len() as f64).sqrt()
        };
        let peak_abs_v = run.control.iter().map(|c| c.v.abs()).fold(0.0, f64::max);
        let control_energy = run.control.iter().map(|c| c.v * c.v * dt).sum();
        let lost_samples = run
            .master
            .windows(2)
            .map(|w| w[1].seq.saturating_sub(w[0].seq + 1))
            .sum();
        let mut latencies: Vec<f64> = run.timing.iter().map(|t| t.latency_us).collect();
        latencies.sort_by(f64::total_cmp);
        let gains = run.metadata.get("tandem.gains");
        Self {
            label: run.label.clone(),
            path: run.path.display().to_string(),
            gain: gains.and_then(|g| g.get("K").cloned()),
            method: gains.and_then(|g| g.get("method").cloned()),
            samples: errors.len(),
            duration_s: errors.last().map_or(0.0, |e| e.t) - errors.first().map_or(0.0, |e| e.t),
            initial_error: initial,
            settling_time_s,
            ise,
            rms_error,
            final_error: errors.last().map_or(0.0, |e| e.norm),
            peak_abs_v,
            control_energy,
            lost_samples,
            slave_gaps: run.timing.iter().filter(|t| t.gap).count() as u64,
            deadline_misses: run.timing.iter().filter(|t| t.deadline_miss).count() as u64,
            latency_p50_us: percentile(&latencies, 0.5),
            latency_p99_us: percentile(&latencies, 0.99),
            latency_p999_us: percentile(&latencies, 0.999),
            latency_max_us: latencies.last().copied(),
            complete: run.complete(),
            damage: run.damage.clone(),
        }
    }
}

fn opt(v: Option<f64>, precision: usize) -> String {
    v.map_or("–".to_string(), |v| format!("{v:.precision$}"))
}

/// How one row of the table shows a run.
type Cell = Box<dyn Fn(&Metrics) -> String>;

/// The runs side by side, one column each.
pub fn markdown(metrics: &[Metrics]) -> String {
    let mut out = String::from("| figure |");
    for m in metrics {
        out.push_str(&format!(" {} |", m.label));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(metrics.len()));
    out.push('\n');
    let rows: Vec<(&str, Cell)> = vec![
        (
            "gain method",
            Box::new(|m| m.method.clone().unwrap_or("–".into())),
        ),
        ("samples", Box::new(|m| m.samples.to_string())),
        ("duration (s)", Box::new(|m| format!("{:.3}", m.duration_s))),
        (
            "initial error",
            Box::new(|m| format!("{:.4}", m.initial_error)),
        ),
        (
            "settling time, 2 % (s)",
            Box::new(|m| opt(m.settling_time_s, 3)),
        ),
        ("ISE ∫|e|² dt", Box::new(|m| format!("{:.4e}", m.ise))),
        ("RMS error", Box::new(|m| format!("{:.4e}", m.rms_error))),
        (
            "final error",
            Box::new(|m| format!("{:.3e}", m.final_error)),
        ),
        (
            "peak abs v (N)",
            Box::new(|m| format!("{:.2}", m.peak_abs_v)),
        ),
        (
            "control energy ∫v² dt (N²s)",
            Box::new(|m| format!("{:.4e}", m.control_energy)),
        ),
        ("lost samples", Box::new(|m| m.lost_samples.to_string())),
        (
            "slave-reported gaps",
            Box::new(|m| m.slave_gaps.to_string()),
        ),
        (
            "deadline misses",
            Box::new(|m| m.deadline_misses.to_string()),
        ),
        ("latency p50 (µs)", Box::new(|m| opt(m.latency_p50_us, 1))),
        ("latency p99 (µs)", Box::new(|m| opt(m.latency_p99_us, 1))),
        (
            "latency p99.9 (µs)",
            Box::new(|m| opt(m.latency_p999_us, 1)),
        ),
        ("latency max (µs)", Box::new(|m| opt(m.latency_max_us, 1))),
        (
            "file",
            Box::new(|m| match &m.damage {
                None if m.complete => "complete".into(),
                None => "no summary".into(),
                Some(_) => "cut short (intact part read)".into(),
            }),
        ),
    ];
    for (name, cell) in rows {
        out.push_str(&format!("| {name} |"));
        for m in metrics {
            out.push_str(&format!(" {} |", cell(m)));
        }
        out.push('\n');
    }
    out
}
