//! A run's fault schedule, from its seed alone: the same seed and run
//! index give the same faults at the same times, on any machine.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// The processes of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Recorder,
    Slave,
    Master,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Recorder, Role::Slave, Role::Master];

    pub fn name(self) -> &'static str {
        match self {
            Role::Recorder => "recorder",
            Role::Slave => "slave",
            Role::Master => "master",
        }
    }
}

/// What is done to a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum FaultKind {
    /// SIGKILL, not started again.
    Kill,
    /// SIGSTOP, then SIGCONT this many ms later.
    Stop { ms: u64 },
    /// SIGKILL, then the same command again this many ms later.
    Restart { after_ms: u64 },
}

impl FaultKind {
    pub fn label(self) -> &'static str {
        match self {
            FaultKind::Kill => "kill",
            FaultKind::Stop { .. } => "stop",
            FaultKind::Restart { .. } => "restart",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fault {
    /// Since the run's start (ms).
    pub at_ms: u64,
    pub target: Role,
    #[serde(flatten)]
    pub kind: FaultKind,
}

/// One step of a schedule, at a time since the run's start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Start(Role),
    Kill(Role),
    Stop(Role),
    Resume(Role),
}

/// The faults of a run and the actions they expand to, in time order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunPlan {
    pub seed: u64,
    pub index: u64,
    pub faults: Vec<Fault>,
    #[serde(skip)]
    pub actions: Vec<(u64, Action)>,
}

/// The most faults one run gets.
pub const MAX_FAULTS: usize = 3;
/// Share of faults in the first moments of the run (the processes starting).
const AT_START_SHARE: f64 = 0.25;
/// The window "at the start" covers (ms).
const START_WINDOW_MS: u64 = 300;
/// A stop lasts between these (ms), log-uniform: 10 ms to past the peer
/// timeout (2 s).
const STOP_MS: (f64, f64) = (10.0, 3000.0);
/// A restart comes this long after the kill (ms).
const RESTART_MS: (u64, u64) = (50, 500);

/// The schedule of run `index` of `seed`, for runs of `seconds`.
pub fn plan(seed: u64, index: u64, seconds: f64) -> RunPlan {
    let mut rng =
        Xoshiro256PlusPlus::seed_from_u64(seed ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let span_ms = (seconds * 1000.0) as u64 + 1000;
    let count = rng.random_range(0..=MAX_FAULTS);
    let mut faults: Vec<Fault> = (0..count)
        .map(|_| {
            let at_ms = if rng.random_bool(AT_START_SHARE) {
                rng.random_range(0..START_WINDOW_MS)
            } else {
                rng.random_range(0..span_ms)
            };
            let target = Role::ALL[rng.random_range(0..Role::ALL.len())];
            let kind = match rng.random_range(0..3) {
                0 => FaultKind::Kill,
                1 => {
                    let (lo, hi) = (STOP_MS.0.ln(), STOP_MS.1.ln());
                    FaultKind::Stop {
                        ms: rng.random_range(lo..hi).exp().round() as u64,
                    }
                }
                _ => FaultKind::Restart {
                    after_ms: rng.random_range(RESTART_MS.0..=RESTART_MS.1),
                },
            };
            Fault {
                at_ms,
                target,
                kind,
            }
        })
        .collect();
    faults.sort_by_key(|f| f.at_ms);
    one_at_a_time(&mut faults);
    let actions = actions_of(&faults);
    RunPlan {
        seed,
        index,
        faults,
        actions,
    }
}

/// How long a fault keeps its process from its normal course (ms).
fn duration_ms(kind: FaultKind) -> u64 {
    match kind {
        FaultKind::Kill => 0,
        FaultKind::Stop { ms } => ms,
        FaultKind::Restart { after_ms } => after_ms,
    }
}

/// One fault at a time per process: a fault waits until the one before it
/// on the same process is over (its stop resumed, its restart started).
/// Two overlapping restarts would start two instances on one run id, which
/// the binaries rightly refuse (exit 2): a schedule's mistake, not a fault.
fn one_at_a_time(faults: &mut [Fault]) {
    let mut free_at = [0u64; Role::ALL.len()];
    for fault in faults.iter_mut() {
        let free = &mut free_at[fault.target as usize];
        fault.at_ms = fault.at_ms.max(*free);
        *free = fault.at_ms + duration_ms(fault.kind);
    }
    faults.sort_by_key(|f| f.at_ms);
}

/// The processes' starts at 0 (recorder, slave, then master, as `run.sh`
/// starts them), then each fault's actions, in time order.
pub fn actions_of(faults: &[Fault]) -> Vec<(u64, Action)> {
    let mut actions: Vec<(u64, Action)> =
        Role::ALL.iter().map(|&r| (0, Action::Start(r))).collect();
    for fault in faults {
        let (at, role) = (fault.at_ms, fault.target);
        match fault.kind {
            FaultKind::Kill => actions.push((at, Action::Kill(role))),
            FaultKind::Stop { ms } => {
                actions.push((at, Action::Stop(role)));
                actions.push((at + ms, Action::Resume(role)));
            }
            FaultKind::Restart { after_ms } => {
                actions.push((at, Action::Kill(role)));
                actions.push((at + after_ms, Action::Start(role)));
            }
        }
    }
    // Stable: equal times keep the order above (starts first).
    actions.sort_by_key(|(at, _)| *at);
    actions
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_and_index_give_the_same_schedule_every_time() {
        for index in 0..50 {
            assert_eq!(plan(42, index, 5.0), plan(42, index, 5.0));
        }
        let differ = (0..50)
            .filter(|&i| plan(42, i, 5.0) != plan(43, i, 5.0))
            .count();
        assert!(differ > 40, "other seeds, other schedules: {differ} of 50");
    }

    #[test]
    fn faults_cover_every_kind_and_target_and_the_start_of_the_run() {
        let faults: Vec<Fault> = (0..200).flat_map(|i| plan(7, i, 5.0).faults).collect();
        for kind in ["kill", "stop", "restart"] {
            assert!(faults.iter().any(|f| f.kind.label() == kind), "{kind}");
        }
        for role in Role::ALL {
            assert!(faults.iter().any(|f| f.target == role), "{role:?}");
        }
        assert!(faults.iter().any(|f| f.at_ms < START_WINDOW_MS));
        let latest = 6000 + (MAX_FAULTS as u64 - 1) * STOP_MS.1 as u64;
        assert!(faults.iter().all(|f| f.at_ms < latest));
        assert!(
            (0..200).any(|i| plan(7, i, 5.0).faults.is_empty()),
            "clean runs too"
        );
    }

    #[test]
    fn every_stop_is_resumed_and_every_restart_started_after_its_kill() {
        let faults = [
            Fault {
                at_ms: 100,
                target: Role::Slave,
                kind: FaultKind::Stop { ms: 2500 },
            },
            Fault {
                at_ms: 200,
                target: Role::Master,
                kind: FaultKind::Restart { after_ms: 300 },
            },
        ];
        assert_eq!(
            actions_of(&faults),
            [
                (0, Action::Start(Role::Recorder)),
                (0, Action::Start(Role::Slave)),
                (0, Action::Start(Role::Master)),
                (100, Action::Stop(Role::Slave)),
                (200, Action::Kill(Role::Master)),
                (500, Action::Start(Role::Master)),
                (2600, Action::Resume(Role::Slave)),
            ]
        );
    }

    #[test]
    fn no_schedule_starts_a_process_while_its_last_instance_may_run() {
        for index in 0..2000 {
            let plan = plan(11, index, 5.0);
            let mut alive = [false; Role::ALL.len()];
            for (at, action) in &plan.actions {
                match *action {
                    Action::Start(role) => {
                        let was = std::mem::replace(&mut alive[role as usize], true);
                        assert!(
                            !was,
                            "run {index}: {role:?} started twice at {at} ms: {plan:?}"
                        );
                    }
                    Action::Kill(role) => alive[role as usize] = false,
                    Action::Stop(_) | Action::Resume(_) => {}
                }
            }
        }
    }

    #[test]
    fn a_second_restart_waits_for_the_first_to_start_its_process() {
        // Two recorder restarts 90 ms apart (the CI failure of 2026-12-15).
        let restart = |at_ms, after_ms| Fault {
            at_ms,
            target: Role::Recorder,
            kind: FaultKind::Restart { after_ms },
        };
        let mut faults = [restart(5486, 190), restart(5576, 248)];
        one_at_a_time(&mut faults);
        assert_eq!(faults, [restart(5486, 190), restart(5676, 248)]);
        let slave_stop = Fault {
            at_ms: 5500,
            target: Role::Slave,
            kind: FaultKind::Stop { ms: 20 },
        };
        let mut mixed = [restart(5486, 190), slave_stop];
        one_at_a_time(&mut mixed);
        assert_eq!(mixed[1], slave_stop, "another process is not held back");
    }
}
