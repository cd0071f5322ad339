//! A status line while a run records, so `./run.sh` is never a silent
//! terminal: updated in place on a TTY, a plain line every few seconds in a
//! log. Printed by the recorder, which runs at idle priority: the loop never
//! waits for a terminal.

use tandem_cli::StatusLine;

/// What the line says, from the samples drained so far.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Status {
    /// Whether any slave sample has arrived (before that, t and |e| say nothing).
    pub started: bool,
    pub t: f64,
    pub error_norm: f64,
    pub deadline_misses: u64,
    pub lost: u64,
}

pub struct Progress {
    label: String,
    total_s: Option<f64>,
    status_line: StatusLine,
}

impl Progress {
    pub fn new(label: &str, total_s: Option<f64>) -> Self {
        Self {
            label: label.to_string(),
            total_s,
            status_line: StatusLine::on_stderr(),
        }
    }

    /// The status line, without its line ending.
    pub fn line(&self, status: &Status) -> String {
        if !status.started {
            return format!("{}: waiting for the first samples", self.label);
        }
        let of = self.total_s.map(|s| format!(" of {s}")).unwrap_or_default();
        format!(
            "{}: t = {:.1}{of} s, |e| = {:.3e}, deadline misses {}, recorder lost {}",
            self.label, status.t, status.error_norm, status.deadline_misses, status.lost
        )
    }

    /// Draws the line if its period has passed.
    pub fn update(&mut self, status: &Status, now_ns: u64) {
        if self.status_line.due(now_ns) {
            self.status_line.draw(&self.line(status));
        }
    }

    /// The last status, and the line ended.
    pub fn finish(&mut self, status: &Status) {
        self.status_line.finish(&self.line(status));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_says_time_of_total_error_and_misses() {
        let progress = Progress::new("theorem", Some(20.0));
        let status = Status {
            started: true,
            t: 12.34,
            error_norm: 3.2e-5,
            deadline_misses: 4,
            lost: 0,
        };
        assert_eq!(
            progress.line(&status),
            "theorem: t = 12.3 of 20 s, |e| = 3.200e-5, deadline misses 4, recorder lost 0"
        );
        let waiting = Status::default();
        assert_eq!(
            progress.line(&waiting),
            "theorem: waiting for the first samples"
        );
    }
}
