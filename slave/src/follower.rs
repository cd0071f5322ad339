//! The slave's logic as a state machine: which master sample to answer and
//! how, when the master counts as missing, safe mode on the slave's own
//! clock, streams and resynchronization. Time comes in as arguments and
//! nothing here does I/O, so a unit test drives it one cycle at a time;
//! `main.rs` keeps the ports, the wait, publishing and the statistics
//! service (ros2_control's `update` apart from its lifecycle).

use nalgebra::DMatrix;
use tandem::loop_side::Slave;
use tandem::pwa_integrate::{InputVector, StateVector};
use tandem::run_config::RunConfig;
use tandem_runtime::stats::{LoopStats, Miss, MissLog, RunLength};
use tandem_runtime::wire::{Flags, MasterSample, ModelTag, ROLE_SLAVE, SlaveSample};

/// The input held in safe mode: zero force, or the last v.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SafeInput {
    Zero,
    Hold,
}

pub use tandem_runtime::late_input::LateInput;

/// The slave's knobs, validated once, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub period_ns: u64,
    /// A later answer is a deadline miss.
    pub deadline_ns: u64,
    /// Real time: silence this long puts the slave in safe mode.
    pub watchdog_ns: u64,
    /// How long to wait for the first sample.
    pub start_timeout_ns: u64,
    /// Lockstep: silence this long is a lost master. Real time: leave safe
    /// mode after this long (0 = stay until a master returns).
    pub peer_timeout_ns: u64,
    pub safe_input: SafeInput,
    pub late_input: LateInput,
}

/// Safe mode: the master is missing; the slave keeps its own clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafeMode {
    pub since_ns: u64,
    pub next_tick_ns: u64,
    /// Safe ticks so far: the plant is this far past the last answered tick.
    pub ticks: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    AwaitingFirst,
    /// Answering the master's samples as they come.
    Following {
        lockstep: bool,
    },
    Safe(SafeMode),
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// The master's final tick was answered (or arrived already covered).
    Final,
    /// No first sample, no lockstep sample, or safe mode past its timeout.
    PeerLost,
    /// v or e stopped being finite at this tick: nothing was sent for it.
    Diverged { tick: u64 },
    /// The master runs another scenario (its id).
    ForeignScenario { theirs: u64 },
    /// The master's samples are of another model (its tag).
    ForeignModel { theirs: ModelTag },
}

/// What to do after an event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Stamp with [`Follower::stamp`], publish, then [`Follower::advance`].
    Answer(SlaveSample),
    /// Publish this safe-mode sample (the plant has already moved on).
    SafeTick(SlaveSample),
    /// A sample of a tick already covered: nothing to send.
    Skip,
    Stop(StopReason),
}

pub struct Follower {
    params: Params,
    rate_hz: f64,
    scenario: u64,
    model: ModelTag,
    slave: Slave,
    phase: Phase,
    last: Option<MasterSample>,
    stream: Option<u64>,
    last_receive_ns: u64,
    /// The input the plant got last: what a lost sample's ticks, safe mode
    /// (`--safe-input hold`) and a held tick keep.
    held_input: InputVector,
    /// Held ticks so far, the current run of them and the longest.
    pub held_ticks: u64,
    held_run: RunLength,
    crossed: bool,
    /// Our own sample sequence: answers and safe ticks, never reset.
    published: u64,
    pub stats: LoopStats,
    pub misses: MissLog,
}

impl Follower {
    /// The follower of `run`'s slave with gain `k` (m x n of its model).
    pub fn new(params: Params, run: &RunConfig, k: &DMatrix<f64>, now_ns: u64) -> Self {
        Self {
            params,
            rate_hz: run.timing().rate_hz,
            scenario: run.scenario_id(),
            model: ModelTag::of(run.model()),
            slave: Slave::new(run, k),
            phase: Phase::AwaitingFirst,
            last: None,
            stream: None,
            last_receive_ns: now_ns,
            held_input: InputVector::zeros(),
            held_ticks: 0,
            held_run: RunLength::default(),
            crossed: false,
            published: 0,
            stats: LoopStats::new(ROLE_SLAVE),
            misses: MissLog::new(),
        }
    }

    /// [`RunConfig::scenario_id`] of our scenario.
    pub fn scenario(&self) -> u64 {
        self.scenario
    }

    /// The model our samples are of.
    pub fn model(&self) -> ModelTag {
        self.model
    }

    /// For tests, which check the phase after each event.
    #[cfg(test)]
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The last master sample answered (or that ended the run).
    pub fn last(&self) -> Option<&MasterSample> {
        self.last.as_ref()
    }

    pub fn slave(&self) -> &Slave {
        &self.slave
    }

    /// The most held ticks back to back so far.
    pub fn longest_held_run(&self) -> u64 {
        self.held_run.longest()
    }

    /// When the wait for the next sample gives up: then call [`Follower::on_timeout`].
    pub fn deadline(&self) -> u64 {
        let p = &self.params;
        match self.phase {
            Phase::AwaitingFirst => self.last_receive_ns + p.start_timeout_ns,
            Phase::Following { lockstep: true } => self.last_receive_ns + p.peer_timeout_ns,
            Phase::Following { lockstep: false } => self.last_receive_ns + p.watchdog_ns,
            Phase::Safe(mode) => mode.next_tick_ns,
        }
    }

    /// When the next sample is due, if the master paces itself: the wait
    /// sleeps until just before it and spins around it. The master's
    /// deadlines lie on the period grid of CLOCK_MONOTONIC and it publishes
    /// at them, so the next one is the grid point after the last sample's
    /// own: a late sample does not push the wait late too.
    pub fn expected_ns(&self) -> Option<u64> {
        let period = self.params.period_ns.max(1);
        match (self.phase, &self.last) {
            (Phase::Following { lockstep: false }, Some(last)) => {
                Some(last.publish_ns / period * period + period)
            }
            _ => None,
        }
    }

    /// No sample until [`Follower::deadline`].
    pub fn on_timeout(&mut self, now_ns: u64) -> Action {
        let previous = match (self.phase, self.last) {
            (Phase::AwaitingFirst, _) | (Phase::Following { lockstep: true }, _) | (_, None) => {
                return Action::Stop(StopReason::PeerLost);
            }
            (_, Some(previous)) => previous,
        };
        let mut mode = match self.phase {
            Phase::Safe(mode) => mode,
            _ => {
                self.stats.counters.watchdog_trips += 1;
                SafeMode {
                    since_ns: now_ns,
                    next_tick_ns: now_ns,
                    ticks: 0,
                }
            }
        };
        let timeout = self.params.peer_timeout_ns;
        if timeout > 0 && now_ns > mode.since_ns + timeout {
            return Action::Stop(StopReason::PeerLost);
        }
        let input = match self.params.safe_input {
            SafeInput::Zero => InputVector::zeros(),
            SafeInput::Hold => self.held_input,
        };
        let x = state_of(previous.x());
        let sample = SlaveSample {
            seq: self.next_seq(),
            master_seq: previous.seq,
            t: previous.t + (mode.ticks + 1) as f64 / self.rate_hz,
            master_publish_ns: previous.publish_ns,
            receive_ns: now_ns,
            publish_ns: now_ns,
            model: self.model,
            state: self.slave.state().into(),
            input: input.into(),
            error: self.slave.error(&x).into(),
            mode: self.slave.mode(),
            flags: Flags::SAFE_MODE,
        };
        self.slave.advance(&input);
        mode.ticks += 1;
        mode.next_tick_ns += self.params.period_ns;
        self.stats.counters.safe_ticks += 1;
        self.phase = Phase::Safe(mode);
        Action::SafeTick(sample)
    }

    /// A master sample, taken at `receive_ns`.
    pub fn on_sample(&mut self, master: &MasterSample, receive_ns: u64) -> Action {
        self.last_receive_ns = receive_ns;
        if master.model != self.model {
            return Action::Stop(StopReason::ForeignModel {
                theirs: master.model,
            });
        }
        if master.scenario != self.scenario {
            return Action::Stop(StopReason::ForeignScenario {
                theirs: master.scenario,
            });
        }
        let new_stream = self.stream != Some(master.stream);
        if new_stream {
            if self.stream.is_some() {
                self.stats.counters.resyncs += 1;
            }
            self.stream = Some(master.stream);
        } else if master.seq < self.expected_seq(master) {
            // Already covered: a late sample, or one safe mode ticked past.
            self.stats.counters.stale_samples += 1;
            if master.flags.contains(Flags::FINAL) {
                // The master's last word still ends the run.
                self.last = Some(*master);
                return Action::Stop(StopReason::Final);
            }
            return Action::Skip;
        }
        let mut flags = self.catch_up(master, new_stream);
        let x = state_of(master.x());
        let v = self.slave.control(&x, &input_of(master.u()));
        let e = self.slave.error(&x);
        if !(v.norm().is_finite() && e.norm().is_finite()) {
            return Action::Stop(StopReason::Diverged { tick: master.seq });
        }
        if self.crossed {
            flags |= Flags::CROSSED;
        }
        self.phase = Phase::Following {
            lockstep: master.flags.contains(Flags::LOCKSTEP),
        };
        self.last = Some(*master);
        Action::Answer(SlaveSample {
            seq: self.next_seq(),
            master_seq: master.seq,
            t: master.t,
            master_publish_ns: master.publish_ns,
            receive_ns,
            publish_ns: 0,
            model: self.model,
            state: self.slave.state().into(),
            input: v.into(),
            error: e.into(),
            mode: self.slave.mode(),
            flags: flags | (master.flags & Flags::FINAL),
        })
    }

    /// The tick the next sample of the current stream should carry.
    fn expected_seq(&self, master: &MasterSample) -> u64 {
        match (self.last, self.phase) {
            (None, _) => master.seq,
            (Some(previous), Phase::Safe(mode)) => previous.seq + 1 + mode.ticks,
            (Some(previous), _) => previous.seq + 1,
        }
    }

    /// Lost samples: the plant follows the master's clock with the input
    /// held over the missing ticks. Returns the flags for the answer.
    fn catch_up(&mut self, master: &MasterSample, new_stream: bool) -> Flags {
        let expected = if new_stream {
            master.seq
        } else {
            self.expected_seq(master)
        };
        if master.seq <= expected {
            return Flags::empty();
        }
        let gap = master.seq - expected;
        self.stats.counters.lost_samples += gap;
        for _ in 0..gap {
            self.slave.advance(&self.held_input);
        }
        Flags::GAP
    }

    /// What the plant gets over the answer's tick: v, or on a held tick
    /// the input it already has.
    fn applied(&mut self, answer: &SlaveSample) -> InputVector {
        if !answer.flags.contains(Flags::HELD) {
            self.held_run.end();
            return input_of(answer.v());
        }
        self.held_ticks += 1;
        self.held_run.extend();
        self.held_input
    }

    fn next_seq(&mut self) -> u64 {
        let seq = self.published;
        self.published += 1;
        seq
    }

    /// Sets the answer's publish time, flags and logs a deadline miss, and
    /// counts the cycle; call just before publishing it.
    pub fn stamp(&mut self, answer: &mut SlaveSample, publish_ns: u64) {
        answer.publish_ns = publish_ns;
        let latency = publish_ns.saturating_sub(answer.master_publish_ns);
        if latency > self.params.deadline_ns {
            answer.flags |= Flags::DEADLINE_MISS;
            self.stats.counters.deadline_misses += 1;
            self.misses.push(Miss {
                master_seq: answer.master_seq,
                master_publish_ns: answer.master_publish_ns,
                publish_ns,
            });
        }
        // The final answer has no tick after it for the plant to hold over.
        let holds =
            self.params.late_input == LateInput::Hold && !answer.flags.contains(Flags::FINAL);
        if holds && latency > self.params.period_ns {
            answer.flags |= Flags::HELD;
        }
        self.stats.latency.record(latency);
        self.stats
            .receive
            .record(answer.receive_ns.saturating_sub(answer.master_publish_ns));
        self.stats
            .compute
            .record(publish_ns.saturating_sub(answer.receive_ns));
        self.stats.counters.cycles += 1;
        self.stats.last_t = answer.t;
    }

    /// After an answer went out: the run ends on the final tick, otherwise
    /// the plant moves to the next tick with v held.
    pub fn advance(&mut self, answer: &SlaveSample) -> Option<StopReason> {
        if answer.flags.contains(Flags::FINAL) {
            return Some(StopReason::Final);
        }
        let input = self.applied(answer);
        let crossings = self.slave.advance(&input);
        self.held_input = input;
        self.crossed = crossings > 0;
        self.stats.counters.crossings += u64::from(crossings);
        None
    }
}

/// A sample's used states at capacity (zeros past them, whatever the
/// wire held there).
fn state_of(used: &[f64]) -> StateVector {
    StateVector::from_fn(|i, _| used.get(i).copied().unwrap_or(0.0))
}

/// A sample's used inputs at capacity.
fn input_of(used: &[f64]) -> InputVector {
    InputVector::from_fn(|i, _| used.get(i).copied().unwrap_or(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::Config;
    use tandem::loop_side::{Master, Slave};
    use tandem::loop_sim::LoopSimulation;
    use tandem_runtime::wire::Flags;

    const PERIOD: u64 = 1_000_000;
    /// CLOCK_MONOTONIC of tick 0 in these tests.
    const T0: u64 = 5_000_000_000;

    fn params() -> Params {
        Params {
            period_ns: PERIOD,
            deadline_ns: PERIOD / 2,
            watchdog_ns: 3 * PERIOD,
            start_timeout_ns: 30_000_000_000,
            peer_timeout_ns: 2_000_000_000,
            safe_input: SafeInput::Zero,
            late_input: LateInput::Ideal,
        }
    }

    fn gain() -> DMatrix<f64> {
        DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER)
    }

    /// The master's real samples for ticks 0..n, published on time.
    fn master_samples(config: &Config, n: u64, flags: Flags) -> Vec<MasterSample> {
        let mut master = Master::new(&RunConfig::of_plant_file(*config).unwrap());
        let last_tick = config.timing.last_tick();
        (0..n)
            .map(|k| {
                let sample = MasterSample {
                    seq: k,
                    t: master.time(),
                    publish_ns: T0 + k * PERIOD,
                    scenario: config.scenario_id(),
                    stream: 1,
                    model: ModelTag::of_config(config),
                    state: master.state().into(),
                    input: master.input().into(),
                    mode: master.mode(),
                    flags: flags
                        | if k == last_tick {
                            Flags::FINAL
                        } else {
                            Flags::empty()
                        },
                };
                master.advance();
                sample
            })
            .collect()
    }

    /// Receives `sample` 2 µs after its publish, answers and advances.
    fn answer(follower: &mut Follower, sample: &MasterSample) -> SlaveSample {
        let now = sample.publish_ns + 2_000;
        match follower.on_sample(sample, now) {
            Action::Answer(mut answer) => {
                follower.stamp(&mut answer, now + 1_000);
                follower.advance(&answer);
                answer
            }
            other => panic!("tick {}: expected an answer, got {other:?}", sample.seq),
        }
    }

    /// A follower of the family's `config`.
    fn family_follower(params: Params, config: &Config, k: DMatrix<f64>, now_ns: u64) -> Follower {
        Follower::new(
            params,
            &RunConfig::of_plant_file(*config).unwrap(),
            &k,
            now_ns,
        )
    }

    fn follower(config: &Config) -> Follower {
        family_follower(params(), config, gain(), T0 - 1_000_000)
    }

    #[test]
    fn answers_equal_the_reference_simulation_tick_for_tick() {
        let mut config = Config::default();
        config.timing.duration_s = 2.0;
        let mut f = follower(&config);
        let reference: Vec<_> =
            LoopSimulation::new(&RunConfig::of_plant_file(config).unwrap(), &gain()).collect();
        for (sample, tick) in master_samples(&config, 2001, Flags::empty())
            .iter()
            .zip(&reference)
        {
            let answer = answer(&mut f, sample);
            assert_eq!(answer.y(), &tick.y.as_slice()[..4], "tick {}", tick.k);
            assert_eq!(answer.v(), &tick.v.as_slice()[..1]);
        }
        assert_eq!(f.stats.counters.cycles, 2001);
    }

    #[test]
    fn late_answers_held_equal_the_reference_replaying_those_ticks() {
        let mut config = Config::default();
        config.timing.duration_s = 2.0;
        let hold = Params {
            late_input: LateInput::Hold,
            ..params()
        };
        let mut f = family_follower(hold, &config, gain(), T0 - 1_000_000);
        // Ticks 100..=104, 700 and the final 2000 answered 1.5 periods
        // late; the rest at 3 µs. The final one is not held: no tick follows.
        let late = |k: u64| (100..=104).contains(&k) || k == 700 || k == 2000;
        let held: Vec<u64> = (0..2000).filter(|&k| late(k)).collect();
        let run = RunConfig::of_plant_file(config).unwrap();
        let reference = LoopSimulation::replaying_held(&run, &gain(), held.clone());
        let ideal = LoopSimulation::new(&run, &gain());
        for (sample, tick) in master_samples(&config, 2001, Flags::empty())
            .iter()
            .zip(reference)
        {
            let now = sample.publish_ns + 2_000;
            let Action::Answer(mut answer) = f.on_sample(sample, now) else {
                panic!("tick {}: no answer", sample.seq);
            };
            let publish = if late(sample.seq) {
                sample.publish_ns + PERIOD * 3 / 2
            } else {
                now + 1_000
            };
            f.stamp(&mut answer, publish);
            assert_eq!(
                answer.flags.contains(Flags::HELD),
                held.contains(&sample.seq)
            );
            f.advance(&answer);
            assert_eq!(answer.y(), &tick.y.as_slice()[..4], "tick {}", tick.k);
            assert_eq!(
                answer.v(),
                &tick.v.as_slice()[..1],
                "v as computed, held or not"
            );
        }
        assert_eq!((f.held_ticks, f.longest_held_run()), (6, 5));
        // Holding changed the run: the ideal reference differs after tick 100.
        assert_ne!(f.slave().state(), ideal.last().unwrap().y);
    }

    #[test]
    fn ideal_late_input_never_holds() {
        let config = Config::default();
        let mut f = follower(&config);
        let sample = master_samples(&config, 1, Flags::empty())[0];
        let Action::Answer(mut answer) = f.on_sample(&sample, sample.publish_ns) else {
            panic!("no answer");
        };
        f.stamp(&mut answer, sample.publish_ns + 10 * PERIOD);
        assert!(!answer.flags.contains(Flags::HELD));
        assert!(answer.flags.contains(Flags::DEADLINE_MISS));
    }

    #[test]
    fn the_first_sample_is_awaited_until_the_start_timeout() {
        let config = Config::default();
        let mut f = follower(&config);
        assert_eq!(f.phase(), Phase::AwaitingFirst);
        assert_eq!(f.deadline(), T0 - 1_000_000 + 30_000_000_000);
        assert_eq!(f.expected_ns(), None);
        assert_eq!(
            f.on_timeout(f.deadline()),
            Action::Stop(StopReason::PeerLost)
        );
    }

    #[test]
    fn lost_samples_hold_the_input_and_flag_the_gap() {
        let config = Config::default();
        let samples = master_samples(&config, 10, Flags::empty());
        let mut f = follower(&config);
        let mut side = Slave::new(&RunConfig::of_plant_file(config).unwrap(), &gain());
        for s in &samples[..5] {
            let a = answer(&mut f, s);
            side.advance(&a.input.into());
        }
        let held = f.held_input;
        // Ticks 5 and 6 never arrive.
        let a = answer(&mut f, &samples[7]);
        side.advance(&held);
        side.advance(&held);
        assert_eq!(f.stats.counters.lost_samples, 2);
        assert!(a.flags.contains(Flags::GAP));
        assert_eq!(
            a.y(),
            &side.state().as_slice()[..4],
            "the plant stayed on the master's clock"
        );
        assert_eq!(a.seq, 5, "our own sequence has no gap");
    }

    #[test]
    fn a_model_s_follower_answers_as_the_reference_loop_bit_for_bit() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/chua.toml");
        let mut run = RunConfig::load_or_paper(Some(&path)).unwrap();
        run.timing_mut().duration_s = 3.0;
        let k = DMatrix::from_row_slice(1, 3, &[-20.0, -9.0, 0.0]);
        let mut f = Follower::new(params(), &run, &k, T0 - 1_000_000);
        let mut master = tandem::loop_side::Master::new(&run);
        let reference = tandem::loop_sim::LoopSimulation::new(&run, &k);
        let mut crossings = 0;
        for tick in reference {
            let k = tick.k;
            let sample = MasterSample {
                seq: k,
                t: master.time(),
                publish_ns: T0 + k * PERIOD,
                scenario: run.scenario_id(),
                stream: 1,
                model: ModelTag::of(run.model()),
                state: master.state().into(),
                input: master.input().into(),
                mode: master.mode(),
                flags: if k == run.timing().last_tick() {
                    Flags::FINAL
                } else {
                    Flags::empty()
                },
            };
            let answer = answer(&mut f, &sample);
            assert_eq!(answer.state, <[f64; 8]>::from(tick.y), "tick {k}");
            assert_eq!(answer.input, <[f64; 4]>::from(tick.v), "tick {k}");
            assert_eq!(answer.mode, tick.mode_y);
            assert_eq!((answer.y().len(), answer.v().len()), (3, 1));
            crossings += master.advance();
        }
        assert!(crossings > 0 && f.stats.counters.crossings > 0);
    }

    #[test]
    fn a_repeated_sample_is_skipped_as_stale() {
        let config = Config::default();
        let samples = master_samples(&config, 3, Flags::empty());
        let mut f = follower(&config);
        answer(&mut f, &samples[0]);
        answer(&mut f, &samples[1]);
        assert_eq!(f.on_sample(&samples[1], T0 + 3 * PERIOD), Action::Skip);
        assert_eq!(f.stats.counters.stale_samples, 1);
        assert_eq!(answer(&mut f, &samples[2]).seq, 2);
    }

    #[test]
    fn the_next_sample_is_expected_on_the_masters_grid_not_after_a_late_one() {
        let config = Config::default();
        let mut samples = master_samples(&config, 2, Flags::empty());
        samples[1].publish_ns += 300_000;
        let mut f = follower(&config);
        answer(&mut f, &samples[0]);
        assert_eq!(f.expected_ns(), Some(T0 + PERIOD));
        answer(&mut f, &samples[1]);
        assert_eq!(
            f.expected_ns(),
            Some(T0 + 2 * PERIOD),
            "tick 2's deadline, not 300 µs after it"
        );
    }

    #[test]
    fn silence_past_the_watchdog_starts_safe_mode_on_our_own_clock() {
        let config = Config::default();
        let samples = master_samples(&config, 5, Flags::empty());
        let mut f = follower(&config);
        for s in &samples {
            answer(&mut f, s);
        }
        let last_receive = samples[4].publish_ns + 2_000;
        assert_eq!(f.expected_ns(), Some(samples[4].publish_ns + PERIOD));
        assert_eq!(f.deadline(), last_receive + 3 * PERIOD);
        let trip = f.deadline();
        let Action::SafeTick(first) = f.on_timeout(trip) else {
            panic!("safe mode expected");
        };
        assert!(first.flags.contains(Flags::SAFE_MODE));
        assert_eq!((first.seq, first.master_seq), (5, 4));
        assert_eq!(f.stats.counters.watchdog_trips, 1);
        // Then once a period, the sequence running on.
        assert_eq!(f.deadline(), trip + PERIOD);
        let Action::SafeTick(second) = f.on_timeout(trip + PERIOD) else {
            panic!("a second safe tick");
        };
        assert_eq!(second.seq, 6);
        assert!((second.t - first.t - 0.001).abs() < 1e-12);
        assert_eq!(f.stats.counters.watchdog_trips, 1, "one trip, two ticks");
        assert_eq!(f.stats.counters.safe_ticks, 2);
    }

    #[test]
    fn a_late_sample_of_a_covered_tick_is_stale_and_the_next_one_is_answered() {
        let config = Config::default();
        let samples = master_samples(&config, 12, Flags::empty());
        let mut f = follower(&config);
        for s in &samples[..5] {
            answer(&mut f, s);
        }
        // Three safe ticks cover master ticks 5, 6 and 7.
        for _ in 0..3 {
            let deadline = f.deadline();
            assert!(matches!(f.on_timeout(deadline), Action::SafeTick(_)));
        }
        for late in &samples[5..8] {
            assert_eq!(
                f.on_sample(late, late.publish_ns + 9 * PERIOD),
                Action::Skip
            );
        }
        assert_eq!(f.stats.counters.stale_samples, 3);
        let a = answer(&mut f, &samples[8]);
        assert!(!a.flags.intersects(Flags::GAP | Flags::SAFE_MODE));
        assert_eq!(a.seq, 8, "answers and safe ticks share one sequence");
        assert_eq!(f.phase(), Phase::Following { lockstep: false });
        assert_eq!(f.stats.counters.lost_samples, 0);
    }

    #[test]
    fn safe_mode_ends_with_a_lost_master_after_the_peer_timeout() {
        let config = Config::default();
        let mut f = follower(&config);
        answer(&mut f, &master_samples(&config, 1, Flags::empty())[0]);
        let since = f.deadline();
        assert!(matches!(f.on_timeout(since), Action::SafeTick(_)));
        let mut ticks = 1;
        loop {
            let now = f.deadline();
            match f.on_timeout(now) {
                Action::SafeTick(_) => ticks += 1,
                Action::Stop(StopReason::PeerLost) => break,
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(
            ticks, 2001,
            "2 s of safe ticks at 1 kHz, and the one at the start"
        );
    }

    #[test]
    fn a_zero_peer_timeout_keeps_safe_mode_until_a_master_returns() {
        let config = Config::default();
        let mut f = family_follower(
            Params {
                peer_timeout_ns: 0,
                ..params()
            },
            &config,
            gain(),
            T0,
        );
        answer(&mut f, &master_samples(&config, 1, Flags::empty())[0]);
        for _ in 0..10_000 {
            let now = f.deadline();
            assert!(matches!(f.on_timeout(now), Action::SafeTick(_)));
        }
    }

    #[test]
    fn a_new_stream_is_followed_from_its_own_first_tick() {
        let config = Config::default();
        let samples = master_samples(&config, 20, Flags::empty());
        let mut f = follower(&config);
        for s in &samples[..10] {
            answer(&mut f, s);
        }
        let mut restarted = samples[0];
        restarted.stream = 2;
        let a = answer(&mut f, &restarted);
        assert_eq!(f.stats.counters.resyncs, 1);
        assert_eq!((a.seq, a.master_seq), (10, 0));
        assert_eq!(
            f.stats.counters.lost_samples + f.stats.counters.stale_samples,
            0
        );
    }

    #[test]
    fn lockstep_silence_is_a_lost_master_without_safe_mode() {
        let config = Config::default();
        let mut f = follower(&config);
        let s = master_samples(&config, 1, Flags::LOCKSTEP)[0];
        answer(&mut f, &s);
        assert_eq!(f.phase(), Phase::Following { lockstep: true });
        assert_eq!(f.expected_ns(), None, "lockstep is not paced");
        assert_eq!(f.deadline(), s.publish_ns + 2_000 + 2_000_000_000);
        assert_eq!(
            f.on_timeout(f.deadline()),
            Action::Stop(StopReason::PeerLost)
        );
        assert_eq!(f.stats.counters.safe_ticks, 0);
    }

    #[test]
    fn the_final_tick_ends_the_run_even_when_it_arrives_covered() {
        let mut config = Config::default();
        config.timing.duration_s = 0.005;
        let samples = master_samples(&config, 6, Flags::empty());
        let mut f = follower(&config);
        for s in &samples[..5] {
            answer(&mut f, s);
        }
        let now = samples[5].publish_ns + 2_000;
        let Action::Answer(mut last) = f.on_sample(&samples[5], now) else {
            panic!("the final tick is answered");
        };
        f.stamp(&mut last, now);
        assert_eq!(f.advance(&last), Some(StopReason::Final));

        let mut g = follower(&config);
        for s in &samples[..5] {
            answer(&mut g, s);
        }
        let deadline = g.deadline();
        assert!(matches!(g.on_timeout(deadline), Action::SafeTick(_)));
        assert_eq!(
            g.on_sample(&samples[5], deadline + 1),
            Action::Stop(StopReason::Final)
        );
    }

    #[test]
    fn a_master_of_another_scenario_is_refused() {
        let config = Config::default();
        let mut f = follower(&config);
        let mut s = master_samples(&config, 1, Flags::empty())[0];
        s.scenario ^= 1;
        assert_eq!(
            f.on_sample(&s, T0),
            Action::Stop(StopReason::ForeignScenario { theirs: s.scenario })
        );
    }

    #[test]
    fn a_master_of_another_model_is_refused_before_its_vectors_are_read() {
        let config = Config::default();
        let mut f = follower(&config);
        let ours = f.model();
        assert_eq!((ours.states, ours.inputs), (4, 1));
        let good = master_samples(&config, 1, Flags::empty())[0];
        let other_numbers = ModelTag {
            fingerprint: ours.fingerprint ^ 1,
            ..ours
        };
        let chua_shaped = ModelTag { states: 3, ..ours };
        for theirs in [other_numbers, chua_shaped] {
            let s = MasterSample {
                model: theirs,
                ..good
            };
            assert_eq!(
                f.on_sample(&s, T0),
                Action::Stop(StopReason::ForeignModel { theirs })
            );
        }
        assert!(matches!(f.on_sample(&good, T0), Action::Answer(_)));
    }

    #[test]
    fn a_diverging_gain_stops_before_a_non_finite_answer() {
        let mut config = Config::default();
        config.timing.duration_s = 20.0;
        // Finite and destabilizing: |v| overflows within a few seconds.
        let mut f = family_follower(params(), &config, DMatrix::from_element(1, 4, 1e6), T0);
        for sample in master_samples(&config, 20_001, Flags::empty()) {
            match f.on_sample(&sample, sample.publish_ns) {
                Action::Answer(mut answer) => {
                    assert!(
                        answer.v()[0].is_finite() && answer.error.iter().all(|e| e.is_finite())
                    );
                    f.stamp(&mut answer, sample.publish_ns);
                    f.advance(&answer);
                }
                Action::Stop(StopReason::Diverged { tick }) => {
                    assert_eq!(f.last().unwrap().seq, tick - 1, "the last answered tick");
                    return;
                }
                other => panic!("{other:?}"),
            }
        }
        panic!("K = 1e6 did not diverge in 20 s");
    }

    #[test]
    fn a_late_answer_is_a_deadline_miss_with_its_times() {
        let config = Config::default();
        let mut f = follower(&config);
        let s = master_samples(&config, 1, Flags::empty())[0];
        let Action::Answer(mut a) = f.on_sample(&s, s.publish_ns + 10) else {
            panic!();
        };
        f.stamp(&mut a, s.publish_ns + PERIOD / 2 + 1);
        assert!(a.flags.contains(Flags::DEADLINE_MISS));
        assert_eq!(f.stats.counters.deadline_misses, 1);
        assert_eq!(
            f.misses.entries(),
            &[Miss {
                master_seq: 0,
                master_publish_ns: s.publish_ns,
                publish_ns: s.publish_ns + PERIOD / 2 + 1
            }]
        );
    }
}
