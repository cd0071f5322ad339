//! The soak's verdicts. G0 is deterministic (counts that must be exact);
//! G1 judges the tail by attribution, failing only on a statistically
//! significant excess of unexplained misses; G2 compares the loop's bulk
//! to the probe's; G3 says when the platform itself is out of bounds.

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Pass,
    Fail,
    /// The platform was out of its envelope: the gate could not judge.
    Inconclusive,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gate {
    pub id: &'static str,
    pub name: String,
    pub threshold: String,
    pub observed: String,
    pub verdict: Verdict,
}

impl Gate {
    pub fn check(
        id: &'static str,
        name: &str,
        threshold: String,
        observed: String,
        ok: bool,
    ) -> Self {
        Self {
            id,
            name: name.to_string(),
            threshold,
            observed,
            verdict: if ok { Verdict::Pass } else { Verdict::Fail },
        }
    }
}

/// Smallest n with P(X <= n) >= q for X ~ Poisson(mean): the count that
/// noise alone exceeds with probability at most 1 - q.
pub fn poisson_quantile(mean: f64, q: f64) -> u64 {
    if mean <= 0.0 {
        return 0;
    }
    // Sum the pmf in log space, stable for large means.
    let mut n = 0u64;
    let mut log_pmf = -mean;
    let mut cdf = log_pmf.exp();
    while cdf < q {
        n += 1;
        log_pmf += mean.ln() - (n as f64).ln();
        cdf += log_pmf.exp();
        if n > 10 * (mean as u64 + 100) {
            break;
        }
    }
    n
}

/// Where the platform stood during the run, as G1 needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Envelope {
    Inside,
    /// Out of its envelope; the master's own unexplained overrun episodes
    /// (same run, same probe, no fault injected) measure how many late
    /// episodes this host makes that the probe does not see.
    Outside {
        control_unexplained: u64,
    },
}

/// G1: unexplained episodes within `budget` of the cycles, or within the
/// one-sided 99.9 % Poisson quantile of that budget. Out of the envelope,
/// the measured control count replaces the budget where it is larger: an
/// excess over it still fails; within it the gate cannot judge.
pub fn tail_gate(unexplained: u64, cycles: u64, budget: f64, envelope: Envelope) -> Gate {
    let mean = budget * cycles as f64;
    let limit = poisson_quantile(mean, 0.999).max(mean.floor() as u64);
    let observed = format!(
        "{unexplained} ({:.1e} of cycles)",
        unexplained as f64 / cycles.max(1) as f64
    );
    let threshold =
        format!("<= {limit} ({budget:.0e} of {cycles} cycles, 99.9 % Poisson quantile)");
    let mut gate = Gate::check(
        "G1",
        "unexplained miss episodes",
        threshold,
        observed,
        unexplained <= limit,
    );
    if let (
        Envelope::Outside {
            control_unexplained,
        },
        Verdict::Fail,
    ) = (envelope, gate.verdict)
    {
        let noise = mean.max(control_unexplained as f64);
        let control_limit = poisson_quantile(noise, 0.999).max(limit);
        gate.threshold.push_str(&format!(
            "; host out of its envelope: <= {control_limit} (the master's {control_unexplained} \
             unexplained overrun episodes, 99.9 % Poisson quantile), else inconclusive"
        ));
        if unexplained <= control_limit {
            gate.verdict = Verdict::Inconclusive;
        }
    }
    gate
}

/// G2: a loop figure may exceed the probe's by at most `margin_us`.
pub fn bulk_gate(
    id: &'static str,
    name: &str,
    loop_us: f64,
    probe_us: f64,
    margin_us: f64,
) -> Gate {
    Gate::check(
        id,
        name,
        format!("loop − probe <= {margin_us} µs"),
        format!(
            "{loop_us:.1} − {probe_us:.1} = {:.1} µs",
            loop_us - probe_us
        ),
        loop_us - probe_us <= margin_us,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_quantiles_match_tables() {
        // P(X <= 24 | 12) = 0.9992, P(X <= 23 | 12) = 0.9983.
        assert_eq!(poisson_quantile(12.0, 0.999), 24);
        // P(X <= 4 | 0.5) = 0.99983, P(X <= 3 | 0.5) = 0.99825.
        assert_eq!(poisson_quantile(0.5, 0.999), 4);
        assert_eq!(poisson_quantile(0.0, 0.999), 0);
        let big = poisson_quantile(10_000.0, 0.999);
        assert!((10_300..10_320).contains(&big), "{big}");
    }

    #[test]
    fn noise_alone_does_not_fail_the_tail_but_an_excess_does() {
        // 120 s at 1 kHz, budget 1e-4: mean 12, limit 24.
        let inside = Envelope::Inside;
        assert_eq!(tail_gate(20, 120_001, 1e-4, inside).verdict, Verdict::Pass);
        assert_eq!(tail_gate(24, 120_001, 1e-4, inside).verdict, Verdict::Pass);
        assert_eq!(tail_gate(25, 120_001, 1e-4, inside).verdict, Verdict::Fail);
        assert_eq!(tail_gate(150, 30_001, 1e-4, inside).verdict, Verdict::Fail);
    }

    #[test]
    fn out_of_the_envelope_the_master_s_unexplained_overruns_are_the_noise() {
        let outside = |control_unexplained| Envelope::Outside {
            control_unexplained,
        };
        // A stalled slave beside a quiet master still fails: 150 against
        // a limit of 10 from the budget (the master's 3 are below it).
        assert_eq!(
            tail_gate(150, 30_001, 1e-4, outside(3)).verdict,
            Verdict::Fail
        );
        // A host that makes as many episodes the probe cannot see in the
        // unstalled master leaves the gate unable to judge.
        let noisy = tail_gate(150, 30_001, 1e-4, outside(140));
        assert_eq!(noisy.verdict, Verdict::Inconclusive);
        assert!(
            noisy.threshold.contains("the master's 140"),
            "{}",
            noisy.threshold
        );
        // Above the control's own 99.9 % quantile (100 -> 132) it fails.
        assert_eq!(
            tail_gate(132, 30_001, 1e-4, outside(100)).verdict,
            Verdict::Inconclusive
        );
        assert_eq!(
            tail_gate(133, 30_001, 1e-4, outside(100)).verdict,
            Verdict::Fail
        );
        // Within the budget it passes wherever the host stood.
        assert_eq!(
            tail_gate(5, 30_001, 1e-4, outside(100)).verdict,
            Verdict::Pass
        );
    }

    #[test]
    fn the_bulk_gate_allows_its_margin_only() {
        assert_eq!(
            bulk_gate("G2", "p50", 60.0, 20.0, 50.0).verdict,
            Verdict::Pass
        );
        assert_eq!(
            bulk_gate("G2", "p50", 80.0, 20.0, 50.0).verdict,
            Verdict::Fail
        );
    }
}
