//! The summary `tandem-chaos --json` writes: one type for the writer and
//! for whoever reads it (the chaos test).

use crate::plan::Fault;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One run's verdict.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    pub index: u64,
    pub faults: Vec<Fault>,
    /// The invariants the run broke, one line each.
    pub failures: Vec<String>,
    /// Left by a run whose last process was killed, for the next sweep.
    pub left_for_sweep: usize,
    pub seconds: f64,
}

/// All runs of one seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub seed: u64,
    pub runs: usize,
    pub faults: u64,
    /// "master kill" and the like, with how many of each.
    pub faults_by_kind: BTreeMap<String, u64>,
    pub failed_runs: Vec<u64>,
    /// iceoryx2 resources still there after the final sweep.
    pub left_after_sweep: Vec<String>,
    pub results: Vec<RunResult>,
    pub seconds: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{FaultKind, Role};

    #[test]
    fn a_summary_reads_back_as_written_with_every_kind_of_fault() {
        let fault = |at_ms, target, kind| Fault {
            at_ms,
            target,
            kind,
        };
        let result = RunResult {
            index: 3,
            faults: vec![
                fault(34, Role::Slave, FaultKind::Stop { ms: 150 }),
                fault(176, Role::Master, FaultKind::Kill),
                fault(244, Role::Recorder, FaultKind::Restart { after_ms: 442 }),
            ],
            failures: vec!["report on r.mcap failed".into()],
            left_for_sweep: 1,
            seconds: 30.3,
        };
        let summary = Summary {
            seed: 1_797_502_939_393_657_732,
            runs: 1,
            faults: 3,
            faults_by_kind: BTreeMap::from([("master kill".to_string(), 1)]),
            failed_runs: vec![3],
            left_after_sweep: Vec::new(),
            results: vec![result],
            seconds: 30.3,
        };
        let text = serde_json::to_string(&summary).unwrap();
        assert!(text.contains(r#""kind":"stop","ms":150"#), "{text}");
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert_eq!(back.results[0].faults, summary.results[0].faults);
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
    }
}
