//! `--late-input hold`: how many consecutive late answers the paper's K is
//! certified to tolerate at the run's rate (`tandem-synth certify
//! --max-held-for-rate`), against the longest run of held ticks the run saw.

use crate::Args;
use crate::gates::Gate;
use serde::Serialize;
use std::process::Command;
use tandem_cli::Failure;
use tandem_runtime::report::SlaveReport;

/// The certificate's budget of held ticks.
#[derive(Debug, Clone, Serialize)]
pub struct HeldBudget {
    /// The sampled rate with every answer on time (1/s).
    pub on_time_rate: f64,
    /// The rate the run is configured to keep (1/s).
    pub rate: f64,
    /// N_max(rate): None if not even on-time answers certify it.
    pub max_held: Option<u64>,
}

/// `tandem-synth certify --preset paper --rate HZ ARGS --json`, beside us.
fn certify(args: &Args, extra: &[String]) -> Result<serde_json::Value, Failure> {
    let synth = tandem_launch::binaries::beside_current_exe().join("tandem-synth");
    let out = Command::new(&synth)
        .args(["certify", "--preset", "paper", "--json", "--rate"])
        .arg(args.rate.to_string())
        .args(extra)
        .output()
        .map_err(|e| Failure::runtime(format!("cannot run {}: {e}", synth.display())))?;
    if !out.status.success() {
        return Err(Failure::runtime(format!(
            "{} certify failed: {}",
            synth.display(),
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    serde_json::from_slice(&out.stdout)
        .map_err(|e| Failure::runtime(format!("tandem-synth certify --json: {e}")))
}

/// The budget for this run: `--hold-rate`, or half the on-time rate.
pub fn budget(args: &Args) -> Result<HeldBudget, Failure> {
    let sampled = certify(args, &["--sampled".into()])?;
    let on_time_rate = sampled["sampled_decay_rate"]
        .as_f64()
        .ok_or_else(|| Failure::runtime("the paper's K has no sampled certificate at this rate"))?;
    let rate = args.hold_rate.unwrap_or(on_time_rate / 2.0);
    let held = certify(args, &["--max-held-for-rate".into(), rate.to_string()])?;
    Ok(HeldBudget {
        on_time_rate,
        rate,
        max_held: held["max_held_for_rate"]["max_held"].as_u64(),
    })
}

/// G4: the longest run of held ticks within the certified budget.
pub fn gate(budget: &HeldBudget, slave: &SlaveReport) -> Gate {
    let final_error = slave.final_error_norm.unwrap_or(f64::NAN);
    run_gate(
        budget,
        slave.longest_held_run,
        slave.held_ticks,
        final_error,
    )
}

fn run_gate(budget: &HeldBudget, longest_run: u64, held_ticks: u64, final_error: f64) -> Gate {
    let limit = budget.max_held.map_or(-1, |n| n as i64);
    Gate::check(
        "G4",
        "longest run of held ticks vs the certificate",
        format!(
            "<= N_max({:.4} 1/s) = {limit} (on time {:.4} 1/s)",
            budget.rate, budget.on_time_rate
        ),
        format!("{longest_run} ({held_ticks} held ticks, final |e| {final_error:.3e})"),
        (longest_run as i64) <= limit,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gates::Verdict;

    #[test]
    fn the_longest_held_run_may_reach_the_certified_budget_and_no_further() {
        let budget = |max_held| HeldBudget {
            on_time_rate: 0.78,
            rate: 0.39,
            max_held,
        };
        let verdict = |b: &HeldBudget, run| run_gate(b, run, 10, 1e-9).verdict;
        assert_eq!(verdict(&budget(Some(180)), 180), Verdict::Pass);
        assert_eq!(verdict(&budget(Some(180)), 181), Verdict::Fail);
        // Not even on time: no run is within budget, not even none.
        assert_eq!(verdict(&budget(None), 0), Verdict::Fail);
    }
}
