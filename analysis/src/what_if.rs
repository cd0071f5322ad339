//! A recorded run under another gain: the recorded master ticks (its
//! states and drive do not depend on the slave's gain) and the recorded
//! timing (which answers were late and held, where the slave was in safe
//! mode), the slave's arithmetic (`tandem::loop_side::Slave`, the one the
//! process runs) with the other gain. Pure: the recorder's `replay` feeds
//! it a file's ticks through the [`crate::pairing::Pairing`] and writes
//! what it answers.

use crate::replay::{Answer, PairedTicks};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use tandem::loop_side::Slave;
use tandem::pwa_integrate::{InputVector, StateVector};
use tandem::run_config::RunConfig;
use tandem_format::ticks::MasterTick;
use tandem_runtime::stats::RunLength;
use tandem_runtime::wire::Flags;

/// What the slave's plant got in safe mode (`tandem-slave --safe-input`;
/// the recording does not say).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SafeInput {
    Zero,
    Hold,
}

/// How many ticks the replay answered, and how many rest on what it
/// assumes rather than on what was recorded.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WhatIfCounts {
    /// Master ticks answered with the new gain.
    pub answered: u64,
    /// Of those, held: the plant kept its previous input (as recorded).
    pub held: u64,
    pub longest_held_run: u64,
    /// Safe ticks: the plant got the safe input, as the slave gave it.
    pub safe: u64,
    /// Ticks without a recorded answer or master sample (lost, cut): the
    /// plant kept its input, as the slave does over lost samples.
    pub unanswered: u64,
    /// Times the slave's own sequence stepped back (a restarted slave):
    /// the replay restarts it from its initial state too.
    pub slave_restarts: u64,
}

/// What `tandem-recorder replay` wrote, and what it assumed (`--json`'s
/// `replays`, beside the report's figures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplaySummary {
    pub source: PathBuf,
    pub output: PathBuf,
    /// The gain replayed under (a path or `preset:NAME`), and what its
    /// certificate covers, as the slave would say it.
    pub gain: String,
    pub certificate: String,
    /// The source's gain, as its record names it.
    pub source_gain: Option<String>,
    /// Whether the source holds its whole run: a replay of a file cut
    /// short is cut short too.
    pub source_complete: bool,
    pub counts: WhatIfCounts,
}

impl WhatIfCounts {
    /// Ticks whose replay assumes the timing does not depend on the gain.
    pub fn assumed(&self) -> u64 {
        self.held + self.safe + self.unanswered
    }
}

pub struct WhatIf {
    run: RunConfig,
    gain: DMatrix<f64>,
    safe_input: SafeInput,
    slave: Slave,
    /// What the plant got over the last tick: held, lost and (hold) safe ticks keep it.
    applied: InputVector,
    crossed: bool,
    /// The last master state answered: a safe tick's error is from it.
    last_master_state: StateVector,
    last_slave_seq: Option<u64>,
    held_run: RunLength,
    counts: WhatIfCounts,
    answers: Vec<Answer>,
}

impl WhatIf {
    /// The slave of `run` with gain `gain` (m x n of its model).
    pub fn new(run: &RunConfig, gain: &DMatrix<f64>, safe_input: SafeInput) -> Self {
        Self {
            slave: Slave::new(run, gain),
            run: run.clone(),
            gain: gain.clone(),
            safe_input,
            applied: InputVector::zeros(),
            crossed: false,
            last_master_state: StateVector::zeros(),
            last_slave_seq: None,
            held_run: RunLength::default(),
            counts: WhatIfCounts::default(),
            answers: Vec::new(),
        }
    }

    /// The answers decided since the last call, in tick order.
    pub fn drain(&mut self) -> std::vec::Drain<'_, Answer> {
        self.answers.drain(..)
    }

    pub fn counts(&self) -> &WhatIfCounts {
        &self.counts
    }

    fn advance(&mut self, input: InputVector) {
        self.crossed = self.slave.advance(&input) > 0;
        self.applied = input;
    }

    /// A slave whose own sequence steps back was restarted: so is ours.
    fn follow_slave_restart(&mut self, slave_seq: u64) {
        if self.last_slave_seq.is_some_and(|last| slave_seq < last) {
            self.slave = Slave::new(&self.run, &self.gain);
            self.applied = InputVector::zeros();
            self.crossed = false;
            self.counts.slave_restarts += 1;
        }
        self.last_slave_seq = Some(slave_seq);
    }
}

impl PairedTicks for WhatIf {
    fn tick(&mut self, master: &MasterTick, answer: &Answer) {
        self.follow_slave_restart(answer.state.seq);
        let v = self.slave.control(&master.x, &master.u);
        let e = self.slave.error(&master.x);
        self.last_master_state = master.x;
        let mut flags = Flags::from_bits_truncate(answer.state.flags) - Flags::CROSSED;
        if self.crossed {
            flags |= Flags::CROSSED;
        }
        let mut replayed = *answer;
        replayed.state.y = self.slave.state();
        replayed.state.mode = self.slave.mode();
        replayed.state.flags = flags.bits();
        replayed.error.e = e;
        replayed.error.norm = e.norm();
        replayed.control.v = v;
        self.answers.push(replayed);
        self.counts.answered += 1;
        let held = answer.timing.held;
        if held {
            self.counts.held += 1;
            self.held_run.extend();
            self.counts.longest_held_run = self.held_run.longest();
        } else {
            self.held_run.end();
        }
        self.advance(if held { self.applied } else { v });
    }

    fn skip(&mut self, _tick: u64, _reason: &str) {
        self.held_run.end();
        self.counts.unanswered += 1;
        self.advance(self.applied);
    }

    /// As the slave's safe tick: its state and the error from the last
    /// master state it had, then the plant on the safe input.
    fn safe(&mut self, _tick: u64, answer: Option<&Answer>) {
        self.held_run.end();
        self.counts.safe += 1;
        let input = match self.safe_input {
            SafeInput::Zero => InputVector::zeros(),
            SafeInput::Hold => self.applied,
        };
        if let Some(answer) = answer {
            let e = self.slave.error(&self.last_master_state);
            let mut replayed = *answer;
            replayed.state.y = self.slave.state();
            replayed.state.mode = self.slave.mode();
            replayed.error.e = e;
            replayed.error.norm = e.norm();
            replayed.control.v = input;
            self.answers.push(replayed);
        }
        self.advance(input);
    }

    /// The slave keeps its state across a master's restart, as the process does.
    fn restart(&mut self) {
        self.held_run.end();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::tests::recorded;
    use tandem::Config;
    use tandem::gains::{K_COMPARISON, K_PAPER};
    use tandem::loop_sim::LoopSimulation;

    fn run() -> RunConfig {
        let mut config = Config::default();
        config.timing.duration_s = 0.5;
        RunConfig::of_plant_file(config).unwrap()
    }

    fn gain(k: &[f64; 4]) -> DMatrix<f64> {
        DMatrix::from_row_slice(1, 4, k)
    }

    fn replayed(ticks: &[(MasterTick, Answer)], k: &[f64; 4]) -> Vec<Answer> {
        let mut what_if = WhatIf::new(&run(), &gain(k), SafeInput::Zero);
        for (master, answer) in ticks {
            what_if.tick(master, answer);
        }
        what_if.drain().collect()
    }

    fn loop_of(k: &[f64; 4], held: &[u64]) -> Vec<(MasterTick, Answer)> {
        LoopSimulation::replaying_held(&run(), &gain(k), held.iter().copied())
            .map(|tick| recorded(&tick, held.contains(&tick.k)))
            .collect()
    }

    fn bits(answers: &[Answer]) -> Vec<Vec<u64>> {
        (answers.iter())
            .map(|a| {
                (a.state.y.iter().chain(&a.error.e).chain(a.control.v.iter()))
                    .chain([&a.error.norm])
                    .map(|v| v.to_bits())
                    .chain([u64::from(a.state.mode)])
                    .collect()
            })
            .collect()
    }

    #[test]
    fn the_paper_run_under_the_comparison_gain_is_the_comparison_run_bit_for_bit() {
        let comparison = loop_of(&K_COMPARISON, &[]);
        let answers: Vec<Answer> = comparison.iter().map(|(_, a)| *a).collect();
        let replay = replayed(&loop_of(&K_PAPER, &[]), &K_COMPARISON);
        assert_eq!(replay.len(), 501);
        assert_eq!(bits(&replay), bits(&answers));
        // And not the run it was replayed from.
        let paper: Vec<Answer> = loop_of(&K_PAPER, &[]).iter().map(|(_, a)| *a).collect();
        assert_ne!(bits(&replay), bits(&paper));
    }

    #[test]
    fn held_ticks_are_held_under_the_new_gain_too() {
        let held = [100, 101, 102, 300];
        let expected: Vec<Answer> = (loop_of(&K_COMPARISON, &held).iter())
            .map(|(_, a)| *a)
            .collect();
        let mut what_if = WhatIf::new(&run(), &gain(&K_COMPARISON), SafeInput::Zero);
        for (master, answer) in &loop_of(&K_PAPER, &held) {
            what_if.tick(master, answer);
        }
        let counts = what_if.counts().clone();
        let replay: Vec<Answer> = what_if.drain().collect();
        assert_eq!(bits(&replay), bits(&expected));
        assert!(
            replay
                .iter()
                .zip(&expected)
                .all(|(r, e)| r.timing == e.timing)
        );
        assert_eq!(
            (counts.held, counts.longest_held_run, counts.assumed()),
            (4, 3, 4)
        );
    }

    #[test]
    fn lost_and_safe_ticks_step_the_plant_with_the_input_the_slave_gives_them() {
        let ticks = loop_of(&K_PAPER, &[]);
        let outcome = |safe_input| {
            let mut what_if = WhatIf::new(&run(), &gain(&K_COMPARISON), safe_input);
            for (master, answer) in &ticks {
                match master.seq {
                    10..=12 => what_if.safe(master.seq, None),
                    20 => what_if.skip(20, "master sample not recorded"),
                    _ => what_if.tick(master, answer),
                }
            }
            let counts = what_if.counts().clone();
            (counts, what_if.drain().collect::<Vec<_>>())
        };
        let (counts, zero) = outcome(SafeInput::Zero);
        assert_eq!(
            (counts.safe, counts.unanswered, counts.answered),
            (3, 1, 497)
        );
        let (_, hold) = outcome(SafeInput::Hold);
        // Before safe mode the two agree; after it they do not.
        assert_eq!(bits(&zero[..10]), bits(&hold[..10]));
        assert_ne!(bits(&zero[10..11]), bits(&hold[10..11]));
        // The hold case by hand: four ticks with the input of tick 9.
        let mut slave = Slave::new(&run(), &gain(&K_COMPARISON));
        let mut v = InputVector::zeros();
        for (master, _) in &ticks[..10] {
            v = slave.control(&master.x, &master.u);
            slave.advance(&v);
        }
        (0..3).for_each(|_| _ = slave.advance(&v));
        assert_eq!(hold[10].state.y, slave.state());
    }

    #[test]
    fn a_restarted_slave_starts_over_from_its_initial_state() {
        let mut ticks = loop_of(&K_PAPER, &[]);
        ticks[200..]
            .iter_mut()
            .for_each(|(_, a)| a.state.seq -= 200);
        let replay = replayed(&ticks, &K_COMPARISON);
        let initial = Slave::new(&run(), &gain(&K_COMPARISON)).state();
        assert_eq!(replay[200].state.y, initial);
        assert_ne!(replay[199].state.y, initial);
    }
}
