//! Word of a long solve on stderr: Theorem 4.1 grows with the square of
//! the modes, so a large model's solve may take long, and a user waiting
//! on it is told where it is, never left with a silent terminal.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// When to speak: not before `first`, then every `every` (time passed in).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pacer {
    next: Duration,
    every: Duration,
}

impl Pacer {
    pub const SOLVE: Self = Self::new(Duration::from_secs(3), Duration::from_secs(5));

    pub const fn new(first: Duration, every: Duration) -> Self {
        Self { next: first, every }
    }

    /// Whether a line is due at `elapsed`; if so, the next is `every` later.
    pub fn due(&mut self, elapsed: Duration) -> bool {
        if elapsed < self.next {
            return false;
        }
        while self.next <= elapsed {
            self.next += self.every;
        }
        true
    }
}

struct State {
    label: String,
    start: Instant,
    pacer: Pacer,
}

/// Prints `label: what (N s)` to stderr when its [`Pacer`] says so; the
/// silent one prints nothing. Cheap to clone and to share with Clarabel's
/// per-iteration callback.
#[derive(Clone, Default)]
pub struct Progress {
    state: Option<Arc<Mutex<State>>>,
}

impl Progress {
    pub fn silent() -> Self {
        Self::default()
    }

    /// From now, under `label` (the program and the problem).
    pub fn to_stderr(label: impl Into<String>) -> Self {
        let state = State {
            label: label.into(),
            start: Instant::now(),
            pacer: Pacer::SOLVE,
        };
        Self {
            state: Some(Arc::new(Mutex::new(state))),
        }
    }

    /// Says `what()` if a line is due (`what` is only called then).
    pub fn at(&self, what: impl FnOnce() -> String) {
        let Some(state) = &self.state else {
            return;
        };
        let Ok(mut state) = state.lock() else {
            return;
        };
        let elapsed = state.start.elapsed();
        if state.pacer.due(elapsed) {
            eprintln!(
                "{}: {} ({:.0} s)",
                state.label,
                what(),
                elapsed.as_secs_f64()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_is_said_before_the_first_line_is_due_then_one_line_each_period() {
        let mut pacer = Pacer::new(Duration::from_secs(3), Duration::from_secs(5));
        let at = |s: f64| Duration::from_secs_f64(s);
        assert!(!pacer.due(at(0.0)) && !pacer.due(at(2.9)));
        assert!(pacer.due(at(3.0)));
        assert!(!pacer.due(at(7.9)));
        assert!(pacer.due(at(8.1)));
        // A long silence (one slow step) gives one line, not a burst.
        assert!(pacer.due(at(30.0)));
        assert!(!pacer.due(at(32.0)));
    }
}
