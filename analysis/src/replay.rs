//! The replay of a recorded run, tick by tick: the loop's arithmetic
//! (`tandem::loop_side`'s master and slave, the ones the processes use,
//! for the paper's family or any model) fed the recorded held flags,
//! compared bit for bit with what was recorded (within a tolerance for a
//! recording an earlier stepper made). Pure: `verify` feeds it the file's
//! ticks in order.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tandem::loop_side::{Master, Slave};
use tandem::pwa_integrate::{InputVector, StateVector};
use tandem::run_config::RunConfig;
use tandem_format::schema::LoopTiming;
use tandem_format::tick_format::TickFormat;
use tandem_format::tick_proto::v2_path;
use tandem_format::ticks::{ChannelFields, ControlTick, ErrorTick, MasterTick, SlaveTick};
use tandem_runtime::stats::RunLength;

/// The slave's answer to one master tick, as recorded (its four messages).
#[derive(Debug, Clone, Copy)]
pub struct Answer {
    pub state: SlaveTick,
    pub error: ErrorTick,
    pub control: ControlTick,
    pub timing: LoopTiming,
    /// The MCAP log time of its (last) message: where a rewritten file puts it.
    pub log_time: u64,
}

/// Why a tick the slave spent in safe mode is not replayed.
pub const SAFE_MODE: &str = "slave in safe mode";

/// What a [`crate::pairing::Pairing`] feeds, in tick order: each master
/// tick with its answer, or the reason it has none.
pub trait PairedTicks {
    fn tick(&mut self, master: &MasterTick, answer: &Answer);
    /// A tick that cannot be replayed, for `reason`.
    fn skip(&mut self, tick: u64, reason: &str);
    /// A new master stream starts.
    fn restart(&mut self);

    /// A tick the slave spent in safe mode, with its safe sample where the
    /// file has it.
    fn safe(&mut self, tick: u64, _answer: Option<&Answer>) {
        self.skip(tick, SAFE_MODE);
    }

    /// Ticks `from..=to` that cannot be replayed, for one reason.
    fn skip_range(&mut self, from: u64, to: u64, reason: &str) {
        (from..=to).for_each(|tick| self.skip(tick, reason));
    }
}

/// How closely a replay must reproduce a recording: bit for bit when the
/// stepper that recorded it is the one the replay runs; within a relative
/// tolerance when an earlier one did (the same exact solution in another
/// arithmetic, e.g. crossings located by another search).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Exactness {
    Bits,
    /// |recorded - replayed| <= tolerance max(1, |recorded|).
    Within(f64),
}

impl Exactness {
    /// What a recording made by the stepper version `recorded`
    /// (None: before versions were recorded) is held to.
    pub fn of_recorded_stepper(recorded: Option<&str>) -> Self {
        let current = tandem::pwa_stepper::STEPPER_VERSION.to_string();
        if recorded == Some(current.as_str()) {
            Self::Bits
        } else {
            Self::Within(EARLIER_STEPPER_TOLERANCE)
        }
    }

    fn reproduces(self, recorded: f64, replayed: f64) -> bool {
        match self {
            Self::Bits => recorded.to_bits() == replayed.to_bits(),
            Self::Within(tolerance) => {
                recorded.to_bits() == replayed.to_bits()
                    || (recorded - replayed).abs() <= tolerance * recorded.abs().max(1.0)
            }
        }
    }
}

/// An earlier stepper's recording against today's: both exact to
/// round-off and crossings located to 1e-13 s.
pub const EARLIER_STEPPER_TOLERANCE: f64 = 1e-12;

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
    /// Ticks of a recording an earlier stepper made that the replay
    /// reproduces within [`Exactness::Within`], not bit for bit.
    #[serde(default)]
    pub close: u64,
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
        self.first_divergence.is_none() && self.identical + self.close == self.compared
    }
}

/// The loop as the replay runs it, from the last replayed tick.
struct Loop {
    master: Master,
    slave: Slave,
    /// What the slave's plant got on the last tick (for a held one).
    applied: Option<InputVector>,
}

pub struct Replay {
    run: RunConfig,
    exactness: Exactness,
    gain: DMatrix<f64>,
    names: Names,
    running: Option<Loop>,
    held_run: RunLength,
    outcome: ReplayOutcome,
}

impl Replay {
    /// The run `run` with gain `gain` (m x n of its model), its messages
    /// named by `fields`, reproduced bit for bit.
    pub fn new(run: &RunConfig, gain: &DMatrix<f64>, fields: &ChannelFields) -> Self {
        Self::held_to(run, gain, fields, Exactness::Bits)
    }

    /// As [`Replay::new`], reproduced as closely as `exactness` says.
    pub fn held_to(
        run: &RunConfig,
        gain: &DMatrix<f64>,
        fields: &ChannelFields,
        exactness: Exactness,
    ) -> Self {
        Self {
            exactness,
            // From the config's initial states: tick 0 checks them too.
            running: Some(Loop {
                master: Master::new(run),
                slave: Slave::new(run, gain),
                applied: None,
            }),
            run: run.clone(),
            gain: gain.clone(),
            names: Names::of(fields),
            held_run: RunLength::default(),
            outcome: ReplayOutcome::default(),
        }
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

    fn resume(&self, master: &MasterTick, answer: &Answer) -> Loop {
        Loop {
            master: Master::resumed(&self.run, master.seq, &master.x),
            slave: Slave::resumed(&self.run, &self.gain, &answer.state.y),
            applied: None,
        }
    }

    pub fn finish(self) -> ReplayOutcome {
        self.outcome
    }

    /// The first recorded value that differs from the replay's, in the
    /// order master state, slave state, control, error.
    fn first_difference(
        &self,
        tick: u64,
        replayed: &Replayed,
        master: &MasterTick,
        answer: &Answer,
        exactness: Exactness,
    ) -> Option<Divergence> {
        use tandem_format::schema::{MASTER_STATE, SLAVE_CONTROL, SLAVE_STATE, SYNC_ERROR};
        let names = &self.names;
        let first = |topic, names: &[String], recorded: &[f64], replayed: &[f64]| {
            first_differing(tick, topic, names, recorded, replayed, exactness)
        };
        let scalar = |topic, name: &str, recorded: f64, replayed: f64| {
            first_differing(
                tick,
                topic,
                &[name],
                &[recorded],
                &[replayed],
                Exactness::Bits,
            )
        };
        let mode = f64::from;
        let (s, e, c) = (&answer.state, &answer.error, &answer.control);
        scalar(MASTER_STATE, "t", master.t, replayed.t)
            .or_else(|| {
                first(
                    MASTER_STATE,
                    &names.states,
                    master.x.as_slice(),
                    replayed.x.as_slice(),
                )
            })
            .or_else(|| {
                first(
                    MASTER_STATE,
                    &names.inputs,
                    master.u.as_slice(),
                    replayed.u.as_slice(),
                )
            })
            .or_else(|| {
                scalar(
                    MASTER_STATE,
                    "mode",
                    mode(master.mode),
                    mode(replayed.mode_x),
                )
            })
            .or_else(|| {
                first(
                    SLAVE_STATE,
                    &names.states,
                    s.y.as_slice(),
                    replayed.y.as_slice(),
                )
            })
            .or_else(|| scalar(SLAVE_STATE, "mode", mode(s.mode), mode(replayed.mode_y)))
            .or_else(|| {
                first(
                    SLAVE_CONTROL,
                    &names.controls,
                    c.v.as_slice(),
                    replayed.v.as_slice(),
                )
            })
            .or_else(|| {
                first(
                    SYNC_ERROR,
                    &names.errors,
                    e.e.as_slice(),
                    replayed.e.as_slice(),
                )
            })
    }
}

impl PairedTicks for Replay {
    /// A tick that cannot be replayed; the replay resumes from the
    /// recorded states of the next one it gets.
    fn skip(&mut self, tick: u64, reason: &str) {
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
    fn skip_range(&mut self, from: u64, to: u64, reason: &str) {
        if from > to {
            return;
        }
        self.skip(from, reason);
        if let Some(last) = self.outcome.not_replayable.last_mut() {
            last.to = to;
        }
    }

    /// A new master stream starts: nothing carries over.
    fn restart(&mut self) {
        self.running = None;
        self.held_run.end();
    }

    /// One recorded tick: compare, then advance as the slave did.
    fn tick(&mut self, master: &MasterTick, answer: &Answer) {
        let tick = master.seq;
        let mut running = match self.running.take() {
            Some(running) if running.master.tick() == tick => running,
            _ => self.resume(master, answer),
        };
        let x = running.master.state();
        let u = running.master.input();
        let v = running.slave.control(&x, &u);
        let replayed = Replayed {
            t: running.master.time(),
            x,
            u,
            mode_x: running.master.mode(),
            y: running.slave.state(),
            mode_y: running.slave.mode(),
            v,
            e: running.slave.error(&x),
        };
        self.outcome.compared += 1;
        let differs = |exactness| self.first_difference(tick, &replayed, master, answer, exactness);
        if let Some(divergence) = differs(self.exactness) {
            let divergence = self.names.as_recorded(divergence);
            self.outcome.first_divergence.get_or_insert(divergence);
            // From the recorded states again: one wrong value is one tick.
            return;
        }
        let held = answer.timing.held;
        if differs(Exactness::Bits).is_some() {
            self.outcome.close += 1;
            self.count_held(held);
            // From the recorded states again: an earlier stepper's last
            // bits are not carried into the next tick.
            return;
        }
        self.outcome.identical += 1;
        self.count_held(held);
        let applied = if held { running.applied } else { Some(v) };
        let Some(applied) = applied else {
            return; // held on the first tick after a resume: input unknown
        };
        running.master.advance();
        running.slave.advance(&applied);
        running.applied = Some(applied);
        self.running = Some(running);
    }
}

/// The first of `names` whose recorded value is not the replayed one.
fn first_differing(
    tick: u64,
    topic: &str,
    names: &[impl AsRef<str>],
    recorded: &[f64],
    replayed: &[f64],
    exactness: Exactness,
) -> Option<Divergence> {
    (names.iter().zip(recorded).zip(replayed))
        .find(|((_, recorded), replayed)| !exactness.reproduces(**recorded, **replayed))
        .map(|((name, &recorded), &replayed)| Divergence {
            tick,
            topic: topic.to_string(),
            field: name.as_ref().to_string(),
            recorded,
            replayed,
        })
}

/// The field names of the values a replay compares, per vector.
#[derive(Debug, Clone)]
struct Names {
    /// The recording's format: a divergence is named as it stores the value.
    format: TickFormat,
    states: Vec<String>,
    inputs: Vec<String>,
    controls: Vec<String>,
    errors: Vec<String>,
}

impl Names {
    /// `divergence` on the topic and field its recording holds it in.
    fn as_recorded(&self, divergence: Divergence) -> Divergence {
        if self.format == TickFormat::V1Json {
            return divergence;
        }
        let states: Vec<&str> = self.states.iter().map(String::as_str).collect();
        let path = v2_path(
            &format!("{}.{}", divergence.topic, divergence.field),
            &states,
        );
        match path.split_once('.') {
            Some((topic, field)) => Divergence {
                topic: topic.to_string(),
                field: field.to_string(),
                ..divergence
            },
            None => divergence,
        }
    }

    fn of(fields: &ChannelFields) -> Self {
        let own = |names: Vec<&str>| names.into_iter().map(String::from).collect();
        let channels = fields.channels();
        Self {
            format: fields.format(),
            states: own(channels.state_names()),
            inputs: own(channels.input_names()),
            controls: own(channels.control_names()),
            errors: own(channels.error_names()),
        }
    }
}

/// One tick's values as the replay computes them.
struct Replayed {
    t: f64,
    x: StateVector,
    u: InputVector,
    mode_x: u32,
    y: StateVector,
    mode_y: u32,
    v: InputVector,
    e: StateVector,
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use tandem::Config;
    use tandem::loop_sim::{LoopSimulation, LoopTick};

    fn config() -> Config {
        let mut config = Config::default();
        config.timing.duration_s = 0.5;
        config
    }

    fn run() -> RunConfig {
        RunConfig::of_plant_file(config()).unwrap()
    }

    fn gain() -> DMatrix<f64> {
        DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER)
    }

    /// A tick of the reference as the recorder writes it.
    pub(crate) fn recorded(tick: &LoopTick, held: bool) -> (MasterTick, Answer) {
        let e = tick.y - tick.x;
        let master = MasterTick {
            t: tick.t,
            seq: tick.k,
            x: tick.x,
            u: tick.u,
            mode: tick.mode_x,
            flags: 0,
        };
        let answer = Answer {
            state: SlaveTick {
                t: tick.t,
                seq: tick.k,
                master_seq: tick.k,
                y: tick.y,
                mode: tick.mode_y,
                flags: 0,
            },
            error: ErrorTick {
                t: tick.t,
                seq: tick.k,
                e,
                norm: e.norm(),
            },
            control: ControlTick {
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
            log_time: tick.k,
        };
        (master, answer)
    }

    pub(crate) fn reference(held: &[u64]) -> Vec<(MasterTick, Answer)> {
        LoopSimulation::replaying_held(&run(), &gain(), held.iter().copied())
            .map(|tick| recorded(&tick, held.contains(&tick.k)))
            .collect()
    }

    fn replay(ticks: &[(MasterTick, Answer)]) -> ReplayOutcome {
        let mut replay = Replay::new(&run(), &gain(), &ChannelFields::family());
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
        let v = &mut ticks[250].1.control.v[0];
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
        let mut replay = Replay::new(&run(), &gain(), &ChannelFields::family());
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
        ticks[0].1.state.y[3] = 0.5;
        let divergence = replay(&ticks).first_divergence.unwrap();
        assert_eq!((divergence.tick, divergence.field.as_str()), (0, "v2"));
    }

    #[test]
    fn a_model_s_run_replays_identical_and_names_its_own_fields() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/chua.toml");
        let mut run = RunConfig::load_or_paper(Some(path.as_ref())).unwrap();
        run.timing_mut().duration_s = 2.0;
        let k = DMatrix::from_row_slice(1, 3, &[-18.4, -16.9, -0.21]);
        let fields = ChannelFields::of_model(run.model()).unwrap();
        let mut ticks: Vec<_> = LoopSimulation::new(&run, &k)
            .map(|tick| recorded(&tick, false))
            .collect();
        let outcome = |ticks: &[(MasterTick, Answer)]| {
            let mut replay = Replay::new(&run, &k, &fields);
            ticks.iter().for_each(|(m, a)| replay.tick(m, a));
            replay.finish()
        };
        let clean = outcome(&ticks);
        assert_eq!((clean.compared, clean.identical), (2001, 2001), "{clean:?}");
        let x3 = &mut ticks[1500].0.x[2];
        *x3 = f64::from_bits(x3.to_bits() ^ 1);
        let divergence = outcome(&ticks).first_divergence.unwrap();
        assert_eq!(
            (
                divergence.tick,
                divergence.topic.as_str(),
                divergence.field.as_str()
            ),
            (1500, "/master/state", "x3")
        );
    }
}
