//! A status line while a run records, so `./run.sh` is never a silent
//! terminal: updated in place on a TTY, a plain line every few seconds in a
//! log. Printed by the recorder, which runs at idle priority: the loop never
//! waits for a terminal.

use std::io::{IsTerminal, Write};

/// How often the line is redrawn on a terminal, and written to a log.
const TTY_PERIOD_NS: u64 = 250_000_000;
const LOG_PERIOD_NS: u64 = 5_000_000_000;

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
    in_place: bool,
    period_ns: u64,
    next_ns: u64,
}

impl Progress {
    pub fn new(label: &str, total_s: Option<f64>) -> Self {
        let in_place = std::io::stderr().is_terminal();
        Self {
            label: label.to_string(),
            total_s,
            in_place,
            period_ns: if in_place {
                TTY_PERIOD_NS
            } else {
                LOG_PERIOD_NS
            },
            next_ns: 0,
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
        if now_ns < self.next_ns {
            return;
        }
        self.next_ns = now_ns + self.period_ns;
        self.draw(status);
    }

    fn draw(&mut self, status: &Status) {
        let line = self.line(status);
        let mut err = std::io::stderr().lock();
        // A failed write to the terminal is no reason to stop recording.
        let _ = if self.in_place {
            write!(err, "\r\x1b[2K{line}")
        } else {
            writeln!(err, "{line}")
        };
    }

    /// The last status, and the line ended.
    pub fn finish(&mut self, status: &Status) {
        self.draw(status);
        if self.in_place {
            let _ = writeln!(std::io::stderr());
        }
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

    #[test]
    fn it_draws_at_most_once_a_period() {
        let mut progress = Progress::new("x", None);
        progress.period_ns = 100;
        progress.in_place = false;
        let status = Status::default();
        progress.update(&status, 1000);
        assert_eq!(progress.next_ns, 1100);
        progress.update(&status, 1050);
        assert_eq!(progress.next_ns, 1100, "not redrawn within the period");
        progress.update(&status, 1100);
        assert_eq!(progress.next_ns, 1200);
    }
}
