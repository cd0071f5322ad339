//! The invariants a user relies on after a run, whatever was done to it:
//! every process ended by itself, none crashed, every recording reads,
//! every master tick is recorded or counted lost, nothing is left behind.

use crate::run::{Instance, Outcome, tail};
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use tandem_chaos::plan::Role;
use tandem_format::metadata;
use tandem_runtime::stats_json::{MasterReport, SlaveReport};

/// Exit codes a process may end with when its peers were killed or
/// stopped: done (0), a budget exceeded (4), a peer lost (5).
pub const ALLOWED_EXITS: [i32; 3] = [0, 4, 5];

/// How an instance ended, as far as the invariants care.
pub fn ending_failure(instance: &Instance) -> Option<String> {
    let who = format!("{} #{}", instance.role.name(), instance.number);
    let stderr = std::fs::read_to_string(&instance.stderr).unwrap_or_default();
    if instance.hung {
        return Some(format!(
            "{who} had not ended by itself at the bound (started at {:.1} s): {}",
            instance.started.as_secs_f64(),
            tail(&instance.stderr, 3)
        ));
    }
    if stderr.contains("panicked") {
        return Some(format!("{who} panicked: {}", tail(&instance.stderr, 6)));
    }
    let status = instance.status?;
    if instance.killed {
        return None;
    }
    match (status.code(), status.signal()) {
        (Some(code), _) if ALLOWED_EXITS.contains(&code) => None,
        (Some(code), _) => Some(format!("{who} exit {code}: {}", tail(&instance.stderr, 3))),
        (None, Some(signal)) => Some(format!(
            "{who} died of signal {signal}: {}",
            tail(&instance.stderr, 3)
        )),
        (None, None) => Some(format!("{who} ended without a status")),
    }
}

/// `tandem-recorder report` must read every recording there is: with exit
/// 0, or 7 (cut short) only when its recorder did not finish it: killed,
/// or ended with an error (a peer that hung in creation: exit 5).
pub fn report_failure(bin_dir: &Path, instance: &Instance, out: &Path) -> Option<String> {
    if instance.role != Role::Recorder || !instance.output.exists() {
        return None;
    }
    let result = std::process::Command::new(bin_dir.join("tandem-recorder"))
        .arg("report")
        .arg("--json")
        .arg("--out")
        .arg(out)
        .arg(&instance.output)
        .output();
    let cut_short = i32::from(tandem_cli::Exit::Incomplete.code());
    match result {
        Ok(out) if out.status.success() => None,
        Ok(out) if unfinished(instance) && out.status.code() == Some(cut_short) => None,
        Ok(out) => Some(format!(
            "report on {} failed ({}): {}",
            instance.output.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )),
        Err(e) => Some(format!("report could not start: {e}")),
    }
}

/// A recorder that was killed or ended with an error leaves its file
/// without the end record.
fn unfinished(instance: &Instance) -> bool {
    left_unfinished(instance.killed, instance.status)
}

fn left_unfinished(killed: bool, status: Option<std::process::ExitStatus>) -> bool {
    killed || status.is_some_and(|s| s.code() != Some(0))
}

/// One stream's accounting in a recording and the count it must match.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Accounting {
    pub recorded: u64,
    pub lost: u64,
    pub published: u64,
}

/// `recorded + lost == published`, or what is missing.
pub fn accounting_failure(stream: &str, a: Accounting) -> Option<String> {
    (a.recorded + a.lost != a.published).then(|| {
        format!(
            "{stream} stream: recorded {} + lost {} = {}, but {} were published",
            a.recorded,
            a.lost,
            a.recorded + a.lost,
            a.published
        )
    })
}

/// The one instance of `role` that ran to its end untouched, if the run
/// had only that one.
fn sole_clean(outcome: &Outcome, role: Role) -> Option<&Instance> {
    let mut all = outcome.instances.iter().filter(|i| i.role == role);
    let first = all.next()?;
    let clean = !first.killed && !first.hung && first.status.is_some_and(|s| s.code() == Some(0));
    (all.next().is_none() && clean).then_some(first)
}

/// For each recording that ended by itself: every tick the sole, untouched
/// master (and slave) published is recorded or counted lost.
pub fn stream_failures(outcome: &Outcome) -> Vec<String> {
    let Some(master) = sole_clean(outcome, Role::Master) else {
        return Vec::new();
    };
    let Ok(master_report) = tandem_runtime::stats_json::read::<MasterReport>(&master.output) else {
        return vec![format!("master #0 ended 0 without its statistics file")];
    };
    let slave_report = sole_clean(outcome, Role::Slave)
        .and_then(|s| tandem_runtime::stats_json::read::<SlaveReport>(&s.output).ok());
    let mut failures = Vec::new();
    let recorders = outcome.instances.iter().filter(|i| {
        i.role == Role::Recorder && !i.killed && i.status.is_some_and(|s| s.code() == Some(0))
    });
    for recorder in recorders {
        let counts = match recorded_counts(&recorder.output) {
            Ok(counts) => counts,
            Err(e) => {
                failures.push(format!("recorder #{}: {e}", recorder.number));
                continue;
            }
        };
        let get = |key: &str| counts.get(key).copied().unwrap_or(0);
        let master_side = Accounting {
            recorded: get(metadata::MASTER_SAMPLES),
            lost: get(metadata::LOST_MASTER),
            published: master_report.counters.cycles,
        };
        failures.extend(
            accounting_failure("master", master_side)
                .map(|f| format!("recorder #{}: {f}", recorder.number)),
        );
        if let Some(slave) = &slave_report {
            let slave_side = Accounting {
                recorded: get(metadata::SLAVE_SAMPLES),
                lost: get(metadata::LOST_SLAVE),
                // Each answer and each safe tick is one sample.
                published: slave.counters.cycles + slave.counters.safe_ticks,
            };
            failures.extend(
                accounting_failure("slave", slave_side)
                    .map(|f| format!("recorder #{}: {f}", recorder.number)),
            );
        }
    }
    failures
}

/// The recorder's own counts, from the file's `tandem.recorder` metadata.
fn recorded_counts(path: &Path) -> Result<BTreeMap<String, u64>, String> {
    let recording = tandem_format::read::Recording::load(path).map_err(|e| e.to_string())?;
    let summary = recording
        .metadata
        .get(tandem_format::metadata::RECORDER)
        .ok_or_else(|| format!("{} has no tandem.recorder metadata", path.display()))?;
    Ok(summary
        .iter()
        .filter_map(|(k, v)| Some((k.clone(), v.parse().ok()?)))
        .collect())
}

/// What a run id left in /dev/shm and in the user's iceoryx2 directory.
pub fn leftovers(run_id: &str) -> Vec<String> {
    let Ok(run) = tandem_runtime::wire::RunId::new(run_id) else {
        return Vec::new();
    };
    let prefix = run.prefix();
    // SAFETY: geteuid has no preconditions.
    let root = tandem_runtime::user_root::path_for(unsafe { libc::geteuid() });
    let dirs = [
        std::path::PathBuf::from(tandem_runtime::transport::SHM_DIR),
        root.join("nodes"),
        root.join("services"),
    ];
    dirs.iter()
        .flat_map(|dir| {
            std::fs::read_dir(dir)
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with(&prefix))
                })
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Whether the last process of the run to end was SIGKILLed: then no one
/// of that run could clean up, and the next process's sweep must.
pub fn ended_by_a_kill(outcome: &Outcome) -> bool {
    outcome
        .instances
        .iter()
        .max_by_key(|i| i.ended)
        .is_some_and(|i| i.killed || i.hung)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorder_that_was_killed_or_failed_may_leave_its_file_cut_short() {
        let exit = |code: i32| Some(std::process::ExitStatus::from_raw(code << 8));
        assert!(!left_unfinished(false, exit(0)));
        assert!(left_unfinished(false, exit(5)), "hung in creation");
        assert!(left_unfinished(true, None));
    }

    #[test]
    fn accounting_that_adds_up_passes_and_one_that_does_not_names_the_figures() {
        let good = Accounting {
            recorded: 4000,
            lost: 1001,
            published: 5001,
        };
        assert_eq!(accounting_failure("master", good), None);
        let short = Accounting { lost: 0, ..good };
        let text = accounting_failure("slave", short).unwrap();
        assert_eq!(
            text,
            "slave stream: recorded 4000 + lost 0 = 4000, but 5001 were published"
        );
    }
}
