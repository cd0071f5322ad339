//! The bound a gain's certificate puts on a run's error, drawn over the
//! measured error in Fig. 6: |e(t_k)| <= sqrt(cond P) e^(-rate (t_k - t_0))
//! |e(t_0)| for the sampled loop at the recorded object and rate with every
//! answer on time (docs/model.md, "The loop as it runs").

use crate::verify::Envelope;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorBound {
    /// sqrt(cond P) of the on-time sampled certificate.
    pub overshoot: f64,
    /// Its decay rate (1/s).
    pub rate: f64,
    /// The first recorded error sample: its time (s) and norm.
    pub t0: f64,
    pub e0: f64,
}

impl ErrorBound {
    /// The bound of the loop as it ran, or why there is none: no
    /// certificate for the object, none at this rate, or answers that were
    /// not all on time (the on-time certificate does not cover held ticks).
    pub fn of(timing: &Envelope, first_error: Option<(f64, f64)>) -> Result<Self, String> {
        if !timing.object_certified {
            return Err("the object lies outside the gain's certificate".into());
        }
        let (Some(rate), Some(overshoot)) = (timing.on_time_rate, timing.on_time_overshoot) else {
            return Err("the gain has no sampled certificate at the recorded rate".into());
        };
        let held = timing.longest_held_run.max(timing.longest_safe_run);
        if held > 0 {
            return Err(held_finding(held, timing));
        }
        let (t0, e0) = first_error.ok_or("the file holds no error sample")?;
        Ok(Self {
            overshoot,
            rate,
            t0,
            e0,
        })
    }

    /// The bound at time `t` (s).
    pub fn at(&self, t: f64) -> f64 {
        self.overshoot * (-self.rate * (t - self.t0)).exp() * self.e0
    }

    /// `9.41 e^(-0.786 t) ‖e(0)‖`, for a legend.
    pub fn describe(&self) -> String {
        format!("{:.3} e^(-{:.4} t) ‖e(0)‖", self.overshoot, self.rate)
    }
}

/// Why a run with held (or safe) ticks gets no on-time bound, with the
/// finding `verify` judges it by: the held-input certificate's rate for up
/// to N_max held ticks in a row. Where answers were held `report` draws
/// that certificate's bound instead (`crate::held_bound`); safe ticks are
/// outside the error's model (the master's ticks missed), so a run with
/// them gets neither.
fn held_finding(held: u64, timing: &Envelope) -> String {
    let certificate = match (timing.rate, timing.max_held) {
        (Some(rate), Some(n)) if held <= n => format!(
            "inside the held-input certificate ({rate:.4} 1/s for up to N_max {n} in a row)"
        ),
        (Some(rate), Some(n)) => format!(
            "outside the held-input certificate ({rate:.4} 1/s for up to N_max {n} in a row)"
        ),
        _ => "no held-input certificate".to_string(),
    };
    let safe = match timing.longest_safe_run {
        0 => String::new(),
        n => format!(" ({n} in a row in safe mode, outside the error's model)"),
    };
    format!(
        "up to {held} consecutive ticks were held{safe}, {certificate}: the on-time bound does \
         not cover them"
    )
}

/// How far above double precision's unit round-off, times the largest
/// state, an error may lie and still be round-off: master and slave each
/// integrate every tick in floating point.
pub const ROUND_OFF_ULPS: f64 = 64.0;

/// The smallest error floating point resolves in states as large as
/// `state_scale` (max |x_i|): [`ROUND_OFF_ULPS`] ε `state_scale`.
pub fn round_off_floor(state_scale: f64) -> f64 {
    ROUND_OFF_ULPS * f64::EPSILON * state_scale
}

/// An error against its certified bound. The bound is exact arithmetic's
/// and falls below what the loop's floating point can resolve (Chua's
/// incremental gain: 5e-24 after 25 s), so an error at round-off is inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AgainstBound {
    Below,
    AtRoundOff { floor: f64 },
    Above { floor: f64 },
}

impl AgainstBound {
    /// The one rule for "the error is inside its certified bound", for the
    /// soak's gate and the report's figure alike.
    pub fn judge(error: f64, bound: f64, state_scale: f64) -> Self {
        let floor = round_off_floor(state_scale);
        if error <= bound {
            Self::Below
        } else if error <= floor {
            Self::AtRoundOff { floor }
        } else {
            Self::Above { floor }
        }
    }

    pub fn inside(&self) -> bool {
        !matches!(self, Self::Above { .. })
    }
}

/// The drawn |e| above its certified bound from `from` (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AboveBound {
    pub from: f64,
    /// The largest |e| above the bound.
    pub highest: f64,
    /// That error against the bound (at its time) and the round-off floor.
    pub judged: AgainstBound,
}

impl AboveBound {
    /// Whether it is all round-off.
    pub fn round_off(&self) -> bool {
        self.judged.inside()
    }

    /// [`ROUND_OFF_ULPS`] ε max|x|.
    pub fn floor(&self) -> f64 {
        match self.judged {
            AgainstBound::AtRoundOff { floor } | AgainstBound::Above { floor } => floor,
            AgainstBound::Below => 0.0,
        }
    }

    /// For the bound's legend entry.
    pub fn describe(&self) -> String {
        if self.round_off() {
            format!(
                "; ‖e‖ meets it from t = {:.1} s at double precision's round-off (≤ {:.1e} = {} ε max|x|)",
                self.from,
                self.floor(),
                ROUND_OFF_ULPS
            )
        } else {
            format!(
                "; ‖e‖ ABOVE it from t = {:.1} s (up to {:.2e})",
                self.from, self.highest
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::verify::Timing;

    #[test]
    fn an_error_at_round_off_is_inside_a_bound_below_it_and_one_above_both_is_not() {
        // Chua after 25 s of its incremental gain (|x| about 2.5): the
        // soak's figures of the false failure.
        assert_eq!(
            AgainstBound::judge(3.789e-15, 5.109e-24, 2.5),
            AgainstBound::AtRoundOff {
                floor: round_off_floor(2.5)
            }
        );
        assert!(AgainstBound::judge(3.789e-15, 5.109e-24, 2.5).inside());
        assert_eq!(AgainstBound::judge(1e-3, 1e-2, 2.5), AgainstBound::Below);
        let above = AgainstBound::judge(1e-9, 5e-24, 2.5);
        assert!(!above.inside(), "{above:?}");
        assert!((round_off_floor(2.5) - 64.0 * f64::EPSILON * 2.5).abs() < 1e-30);
    }

    fn certified() -> Envelope {
        Envelope {
            on_time_rate: Some(0.5),
            on_time_overshoot: Some(4.0),
            rate: Some(0.25),
            max_held: Some(100),
            longest_held_run: 0,
            longest_safe_run: 0,
            inside: true,
            finding: Timing::Inside,
            object: "certified: the plant it was made for".into(),
            object_certified: true,
            why: None,
        }
    }

    #[test]
    fn the_bound_starts_at_the_overshoot_times_the_first_error_and_decays_at_the_rate() {
        let bound = ErrorBound::of(&certified(), Some((1.0, 2.0))).unwrap();
        assert_eq!(bound.at(1.0), 8.0);
        assert!((bound.at(3.0) - 8.0 * (-1.0f64).exp()).abs() < 1e-15);
        assert_eq!(bound.describe(), "4.000 e^(-0.5000 t) ‖e(0)‖");
    }

    #[test]
    fn there_is_no_bound_without_an_on_time_certificate_for_the_run_as_it_ran() {
        let why = |timing: Envelope| ErrorBound::of(&timing, Some((0.0, 1.0))).unwrap_err();
        let outside = Envelope {
            object_certified: false,
            object: "outside its certificate: k = 2.5".into(),
            ..certified()
        };
        assert!(why(outside).contains("outside the gain's certificate"));
        let no_rate = Envelope {
            on_time_rate: None,
            ..certified()
        };
        assert!(why(no_rate).contains("no sampled certificate"));
        let held = Envelope {
            longest_held_run: 3,
            ..certified()
        };
        assert!(why(held.clone()).contains("3 consecutive ticks were held"));
        assert!(
            why(held).contains("inside the held-input certificate (0.2500 1/s for up to N_max 100")
        );
        let long = Envelope {
            longest_held_run: 101,
            ..certified()
        };
        assert!(why(long).contains("outside the held-input certificate"));
        let safe = Envelope {
            longest_safe_run: 7,
            ..certified()
        };
        assert!(why(safe).contains("7 consecutive"));
        assert!(ErrorBound::of(&certified(), None).is_err());
    }
}
