//! `--late-input hold`: how many consecutive late answers the paper's K is
//! certified to tolerate at the run's rate (`tandem-synth certify
//! --max-held-for-rate`), against the longest run of held ticks the run saw.

use crate::Args;
use crate::gates::Gate;
use tandem_cli::Failure;
use tandem_runtime::stats_json::SlaveReport;

pub use tandem_cli::certificate::HeldBudget;

/// The budget for this run, from `tandem-synth certify` of its gain
/// (`--preset paper` unless `--gains`) at `--rate HZ`, beside us:
/// `--hold-rate`, or half the on-time rate.
pub fn budget(args: &Args) -> Result<HeldBudget, Failure> {
    let mut gain = args.gain_flags();
    gain.extend(["--rate".into(), args.rate.to_string().into()]);
    let synth = tandem_cli::certificate::synth_beside_current_exe();
    let budget = tandem_cli::certificate::held_budget(&synth, &gain, args.hold_rate)
        .map_err(Failure::runtime)?;
    if budget.on_time_rate.is_none() {
        return Err(Failure::runtime(
            "the gain has no sampled certificate at this rate",
        ));
    }
    Ok(budget)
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
            budget.rate.unwrap_or(f64::NAN),
            budget.on_time_rate.unwrap_or(f64::NAN)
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
            on_time_rate: Some(0.78),
            on_time_overshoot: Some(9.0),
            rate: Some(0.39),
            max_held,
        };
        let verdict = |b: &HeldBudget, run| run_gate(b, run, 10, 1e-9).verdict;
        assert_eq!(verdict(&budget(Some(180)), 180), Verdict::Pass);
        assert_eq!(verdict(&budget(Some(180)), 181), Verdict::Fail);
        // Not even on time: no run is within budget, not even none.
        assert_eq!(verdict(&budget(None), 0), Verdict::Fail);
    }
}
