//! The replay of a recorded run, tick by tick: the loop's arithmetic
//! (`tandem::sim`'s master and slave sides, the ones the processes use)
//! fed the recorded held flags, compared bit for bit with what was
//! recorded. Pure: `verify` feeds it the file's ticks in order.

use serde::{Deserialize, Serialize};
use tandem::sim::{MasterSide, SlaveSide};
use tandem::{Config, Gain, Mode, State};
use tandem_format::schema::{LoopTiming, MasterState, SlaveControl, SlaveState, SyncError};
use tandem_runtime::stats::RunLength;

/// The slave's answer to one master tick, as recorded (its four messages).
#[derive(Debug, Clone, Copy)]
pub struct Answer {
    pub state: SlaveState,
    pub error: SyncError,
    pub control: SlaveControl,
    pub timing: LoopTiming,
}

/// The first recorded value the replay does not reproduce.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Divergence {
    pub tick: u64,
    pub topic: String,
    pub field: String,
    pub recorded: f64,
    pub replayed: f64,
}

/// Ticks the replay could not reproduce, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub from: u64,
    pub to: u64,
    pub reason: String,
}

/// What a replay found.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ReplayOutcome {
    /// Ticks replayed and compared.
    pub compared: u64,
    /// Of those, ticks whose every value equals the replay's, bit for bit.
    pub identical: u64,
    pub first_divergence: Option<Divergence>,
    pub not_replayable: Vec<Interval>,
    pub held_ticks: u64,
    pub longest_held_run: u64,
    /// Master streams in the file (a restarted master adds one).
    pub streams: u64,
}

impl ReplayOutcome {
    /// Every replayable tick identical.
    pub fn identical_where_replayable(&self) -> bool {
        self.first_divergence.is_none() && self.identical == self.compared
    }
}

/// The loop as the replay runs it, from the last replayed tick.
struct Loop {
    master: MasterSide,
    slave: SlaveSide,
    /// What the slave's plant got on the last tick (for a held one).
    applied: Option<f64>,
}

pub struct Replay {
    config: Config,
    gain: Gain,
    running: Option<Loop>,
    held_run: RunLength,
    outcome: ReplayOutcome,
}

impl Replay {
    pub fn new(config: &Config, gain: Gain) -> Self {
        Self {
            config: *config,
            gain,
            // From the config's initial states: tick 0 checks them too.
            running: Some(Loop {
                master: MasterSide::new(config),
                slave: SlaveSide::new(config, gain),
                applied: None,
            }),
            held_run: RunLength::default(),
            outcome: ReplayOutcome::default(),
        }
    }

    /// A tick that cannot be replayed; the replay resumes from the
    /// recorded states of the next one it gets.
    pub fn skip(&mut self, tick: u64, reason: &str) {
        self.running = None;
        self.held_run.end();
        match self.outcome.not_replayable.last_mut() {
            Some(last) if last.to + 1 == tick && last.reason == reason => last.to = tick,
            _ => self.outcome.not_replayable.push(Interval {
                from: tick,
                to: tick,
                reason: reason.to_string(),
            }),
        }
    }

    /// Ticks `from..=to` that cannot be replayed, for one reason.
    pub fn skip_range(&mut self, from: u64, to: u64, reason: &str) {
        if from > to {
            return;
        }
        self.skip(from, reason);
        if let Some(last) = self.outcome.not_replayable.last_mut() {
            last.to = to;
        }
    }

    /// A new master stream starts: nothing carries over.
    pub fn restart(&mut self) {
        self.running = None;
        self.held_run.end();
    }

    /// One recorded tick: compare, then advance as the slave did.
    pub fn tick(&mut self, master: &MasterState, answer: &Answer) {
        let tick = master.seq;
        let mut running = match self.running.take() {
            Some(running) if running.master.tick() == tick => running,
            _ => self.resume(master, answer),
        };
        let x = *running.master.state();
        let u = running.master.input();
        let v = running.slave.control(&x, u);
        let replayed = Replayed {
            t: running.master.time(),
            x,
            u,
            mode_x: running.master.mode(),
            y: *running.slave.state(),
            mode_y: running.slave.mode(),
            v,
            e: running.slave.error(&x),
        };
        self.outcome.compared += 1;
        if let Some(divergence) = first_difference(tick, &replayed, master, answer) {
            self.outcome.first_divergence.get_or_insert(divergence);
            // From the recorded states again: one wrong value is one tick.
            return;
        }
        self.outcome.identical += 1;
        let held = answer.timing.held;
        self.count_held(held);
        let applied = if held { running.applied } else { Some(v) };
        let Some(applied) = applied else {
            return; // held on the first tick after a resume: input unknown
        };
        running.master.advance();
        running.slave.advance(applied);
        running.applied = Some(applied);
        self.running = Some(running);
    }

    fn count_held(&mut self, held: bool) {
        if held {
            self.outcome.held_ticks += 1;
            self.held_run.extend();
            self.outcome.longest_held_run = self.held_run.longest();
        } else {
            self.held_run.end();
        }
    }

    fn resume(&self, master: &MasterState, answer: &Answer) -> Loop {
        let x = State::from([master.p1, master.v1, master.p2, master.v2]);
        let s = &answer.state;
        let y = State::from([s.p1, s.v1, s.p2, s.v2]);
        Loop {
            master: MasterSide::resumed(&self.config, master.seq, x),
            slave: SlaveSide::resumed(&self.config, self.gain, y),
            applied: None,
        }
    }

    pub fn finish(self) -> ReplayOutcome {
        self.outcome
    }
}

/// One tick's values as the replay computes them.
struct Replayed {
    t: f64,
    x: State,
    u: f64,
    mode_x: Mode,
    y: State,
    mode_y: Mode,
    v: f64,
    e: State,
}

/// The first recorded value that differs from the replay's, in the order
/// master state, slave state, control, error.
fn first_difference(
    tick: u64,
    replayed: &Replayed,
    master: &MasterState,
    answer: &Answer,
) -> Option<Divergence> {
    use tandem_format::schema::{MASTER_STATE, SLAVE_CONTROL, SLAVE_STATE, SYNC_ERROR};
    let (s, e) = (&answer.state, &answer.error);
    let x = &replayed.x;
    let y = &replayed.y;
    let r = &replayed.e;
    let values: [(&'static str, &'static str, f64, f64); 17] = [
        (MASTER_STATE, "t", master.t, replayed.t),
        (MASTER_STATE, "p1", master.p1, x[0]),
        (MASTER_STATE, "v1", master.v1, x[1]),
        (MASTER_STATE, "p2", master.p2, x[2]),
        (MASTER_STATE, "v2", master.v2, x[3]),
        (MASTER_STATE, "u", master.u, replayed.u),
        (
            MASTER_STATE,
            "mode",
            master.mode.into(),
            replayed.mode_x.number().into(),
        ),
        (SLAVE_STATE, "p1", s.p1, y[0]),
        (SLAVE_STATE, "v1", s.v1, y[1]),
        (SLAVE_STATE, "p2", s.p2, y[2]),
        (SLAVE_STATE, "v2", s.v2, y[3]),
        (
            SLAVE_STATE,
            "mode",
            s.mode.into(),
            replayed.mode_y.number().into(),
        ),
        (SLAVE_CONTROL, "v", answer.control.v, replayed.v),
        (SYNC_ERROR, "e1", e.e1, r[0]),
        (SYNC_ERROR, "e2", e.e2, r[1]),
        (SYNC_ERROR, "e3", e.e3, r[2]),
        (SYNC_ERROR, "e4", e.e4, r[3]),
    ];
    values
        .into_iter()
        .find(|(_, _, recorded, replayed)| recorded.to_bits() != replayed.to_bits())
        .map(|(topic, field, recorded, replayed)| Divergence {
            tick,
            topic: topic.to_string(),
            field: field.to_string(),
            recorded,
            replayed,
        })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use tandem::sim::{Simulation, Tick};

    fn config() -> Config {
        let mut config = Config::default();
        config.timing.duration_s = 0.5;
        config
    }

    fn gain() -> Gain {
        Gain::from(tandem::gains::K_PAPER)
    }

    /// A tick of the reference as the recorder writes it.
    pub(crate) fn recorded(tick: &Tick, held: bool) -> (MasterState, Answer) {
        let (x, y, e) = (tick.x, tick.y, tick.error());
        let master = MasterState {
            t: tick.t,
            seq: tick.k,
            p1: x[0],
            v1: x[1],
            p2: x[2],
            v2: x[3],
            u: tick.u,
            mode: tick.mode_x.number(),
            flags: 0,
        };
        let answer = Answer {
            state: SlaveState {
                t: tick.t,
                seq: tick.k,
                master_seq: tick.k,
                p1: y[0],
                v1: y[1],
                p2: y[2],
                v2: y[3],
                mode: tick.mode_y.number(),
                flags: 0,
            },
            error: SyncError {
                t: tick.t,
                seq: tick.k,
                e1: e[0],
                e2: e[1],
                e3: e[2],
                e4: e[3],
                norm: e.norm(),
            },
            control: SlaveControl {
                t: tick.t,
                seq: tick.k,
                v: tick.v,
            },
            timing: LoopTiming {
                t: tick.t,
                seq: tick.k,
                latency_us: 0.0,
                receive_latency_us: 0.0,
                deadline_miss: false,
                gap: false,
                safe_mode: false,
                held,
            },
        };
        (master, answer)
    }

    fn reference(held: &[u64]) -> Vec<(MasterState, Answer)> {
        Simulation::replaying_held(&config(), gain(), held.iter().copied())
            .map(|tick| recorded(&tick, held.contains(&tick.k)))
            .collect()
    }

    fn replay(ticks: &[(MasterState, Answer)]) -> ReplayOutcome {
        let mut replay = Replay::new(&config(), gain());
        for (master, answer) in ticks {
            replay.tick(master, answer);
        }
        replay.finish()
    }

    #[test]
    fn the_reference_replays_identical_held_ticks_included() {
        let clean = replay(&reference(&[]));
        assert_eq!((clean.compared, clean.identical), (501, 501));
        assert!(clean.identical_where_replayable());
        let held = [100, 101, 102, 300];
        let outcome = replay(&reference(&held));
        assert!(outcome.identical_where_replayable(), "{outcome:?}");
        assert_eq!((outcome.held_ticks, outcome.longest_held_run), (4, 3));
        // Replayed as if on time, the held ticks' successors diverge.
        let mut wrong = reference(&held);
        wrong.iter_mut().for_each(|(_, a)| a.timing.held = false);
        let divergence = replay(&wrong).first_divergence.unwrap();
        assert_eq!(
            (divergence.tick, divergence.topic.as_str()),
            (101, "/slave/state")
        );
    }

    #[test]
    fn one_unit_in_the_last_place_is_found_at_its_tick_and_only_there() {
        let mut ticks = reference(&[]);
        let v = &mut ticks[250].1.control.v;
        *v = f64::from_bits(v.to_bits() + 1);
        let outcome = replay(&ticks);
        let divergence = outcome.first_divergence.clone().unwrap();
        assert_eq!(
            (
                divergence.tick,
                divergence.topic.as_str(),
                divergence.field.as_str()
            ),
            (250, "/slave/control", "v")
        );
        assert_eq!(
            divergence.recorded.to_bits(),
            divergence.replayed.to_bits() + 1
        );
        assert_eq!((outcome.compared, outcome.identical), (501, 500));
    }

    #[test]
    fn skipped_ticks_are_named_as_intervals_and_the_replay_resumes_after_them() {
        let ticks = reference(&[]);
        let mut replay = Replay::new(&config(), gain());
        for (master, answer) in &ticks {
            match master.seq {
                10..=19 => replay.skip(master.seq, "slave in safe mode"),
                40 => replay.skip(40, "master sample not recorded"),
                _ => replay.tick(master, answer),
            }
        }
        let outcome = replay.finish();
        assert!(outcome.identical_where_replayable(), "{outcome:?}");
        assert_eq!(outcome.compared, 501 - 11);
        assert_eq!(
            outcome.not_replayable,
            [
                Interval {
                    from: 10,
                    to: 19,
                    reason: "slave in safe mode".into()
                },
                Interval {
                    from: 40,
                    to: 40,
                    reason: "master sample not recorded".into()
                },
            ]
        );
    }

    #[test]
    fn a_wrong_initial_state_is_a_divergence_at_tick_zero() {
        let mut ticks = reference(&[]);
        ticks[0].1.state.v2 = 0.5;
        let divergence = replay(&ticks).first_divergence.unwrap();
        assert_eq!((divergence.tick, divergence.field.as_str()), (0, "v2"));
    }
}
