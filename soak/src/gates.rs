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

/// G1: unexplained episodes within `budget` of the cycles, or within the
/// one-sided 99.9 % Poisson quantile of that budget; inconclusive when the
/// platform was out of its envelope.
pub fn tail_gate(unexplained: u64, cycles: u64, budget: f64, platform_in_envelope: bool) -> Gate {
    let mean = budget * cycles as f64;
    let limit = poisson_quantile(mean, 0.999).max(mean.floor() as u64);
    let mut gate = Gate::check(
        "G1",
        "unexplained miss episodes",
        format!("<= {limit} ({budget:.0e} of {cycles} cycles, 99.9 % Poisson quantile)"),
        format!(
            "{unexplained} ({:.1e} of cycles)",
            unexplained as f64 / cycles.max(1) as f64
        ),
        unexplained <= limit,
    );
    if !platform_in_envelope && gate.verdict == Verdict::Fail {
        gate.verdict = Verdict::Inconclusive;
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
        assert_eq!(tail_gate(20, 120_001, 1e-4, true).verdict, Verdict::Pass);
        assert_eq!(tail_gate(24, 120_001, 1e-4, true).verdict, Verdict::Pass);
        assert_eq!(tail_gate(25, 120_001, 1e-4, true).verdict, Verdict::Fail);
        assert_eq!(tail_gate(150, 30_001, 1e-4, true).verdict, Verdict::Fail);
        assert_eq!(
            tail_gate(150, 30_001, 1e-4, false).verdict,
            Verdict::Inconclusive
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
