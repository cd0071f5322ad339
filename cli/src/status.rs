//! A status line for long work, so no terminal or log stays silent: redrawn
//! in place on a terminal, a plain line every few seconds in a log. The
//! caller says what the line is and when it is; this decides when to draw.

use std::io::{IsTerminal, Write};

/// How often the line is redrawn on a terminal, and written to a log.
pub const TTY_PERIOD_NS: u64 = 250_000_000;
pub const LOG_PERIOD_NS: u64 = 5_000_000_000;

#[derive(Debug)]
pub struct StatusLine {
    in_place: bool,
    period_ns: u64,
    next_ns: u64,
}

impl Default for StatusLine {
    fn default() -> Self {
        Self::on_stderr()
    }
}

impl StatusLine {
    /// A line on stderr, in place when stderr is a terminal.
    pub fn on_stderr() -> Self {
        let in_place = std::io::stderr().is_terminal();
        Self::new(
            in_place,
            if in_place {
                TTY_PERIOD_NS
            } else {
                LOG_PERIOD_NS
            },
        )
    }

    pub fn new(in_place: bool, period_ns: u64) -> Self {
        Self {
            in_place,
            period_ns,
            next_ns: 0,
        }
    }

    /// Whether a line is due at `now_ns` (and if so, the next one is a
    /// period later).
    pub fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns = now_ns.saturating_add(self.period_ns);
        true
    }

    /// Draws `line()` if a line is due.
    pub fn update(&mut self, now_ns: u64, line: impl FnOnce() -> String) {
        if self.due(now_ns) {
            self.draw(&line());
        }
    }

    pub fn draw(&self, line: &str) {
        let mut err = std::io::stderr().lock();
        // A failed write to the terminal is no reason to stop the work.
        let _ = if self.in_place {
            write!(err, "\r\x1b[2K{line}")
        } else {
            writeln!(err, "{line}")
        };
    }

    /// The last line, and the line ended.
    pub fn finish(&self, line: &str) {
        self.draw(line);
        if self.in_place {
            let _ = writeln!(std::io::stderr());
        }
    }
}

/// The line after one step of work made of steps (a bench's runs):
/// `label: 3 of 8 done, 31 s so far; detail`.
pub fn step_line(label: &str, done: usize, total: usize, elapsed_s: f64, detail: &str) -> String {
    let detail = if detail.is_empty() {
        String::new()
    } else {
        format!("; {detail}")
    };
    format!("{label}: {done} of {total} done, {elapsed_s:.0} s so far{detail}")
}

/// Nanoseconds since `start`, for [`StatusLine::update`].
pub fn since(start: std::time::Instant) -> u64 {
    start.elapsed().as_nanos().min(u64::MAX as u128) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_is_due_at_most_once_a_period() {
        let mut status = StatusLine::new(false, 100);
        assert!(status.due(1000));
        assert!(!status.due(1050), "not again within the period");
        assert!(status.due(1100));
        assert!(!status.due(1199));
    }

    #[test]
    fn a_step_line_says_where_the_work_stands() {
        assert_eq!(
            step_line("loop bench", 3, 8, 31.4, "misses 12, lost 0"),
            "loop bench: 3 of 8 done, 31 s so far; misses 12, lost 0"
        );
        assert_eq!(step_line("x", 1, 2, 0.0, ""), "x: 1 of 2 done, 0 s so far");
    }

    #[test]
    fn the_line_is_made_only_when_due() {
        let mut status = StatusLine::new(false, 100);
        let mut made = 0;
        for now in [0, 10, 20, 100, 150] {
            status.update(now, || {
                made += 1;
                String::from("x")
            });
        }
        assert_eq!(made, 2);
    }
}
