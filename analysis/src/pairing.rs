//! Pairs each recorded master tick with the slave's answer to it as the
//! file goes by, and feeds the [`Replay`] in tick order, in bounded memory.
//!
//! In the file an answer comes a drain or so after its master tick, a
//! little before it at times; a tick is decided (replayed, or skipped with
//! its reason) as soon as the slave's side has gone past it, or when
//! [`WINDOW_TICKS`] later master ticks have come without its answer.
//! Master streams are told apart as [`tandem_format::stream`] says (a step
//! back in the tick), the slave's answers to them the same way by the tick
//! they answer; safe-mode samples stand in for the tick their time names.

use crate::replay::{Answer, PairedTicks, Replay, ReplayOutcome};
use std::collections::{BTreeMap, VecDeque};
use tandem_format::read::{Sample, Stored, Visit};
use tandem_format::schema::LoopTiming;
use tandem_format::stream::{Arrival, StreamAccount};
use tandem_format::ticks::{ControlTick, ErrorTick, MasterTick, SlaveTick};
use tandem_runtime::stats::RunLength;

/// How many master ticks an answer may come after its own in the file
/// (65 s at 1 kHz): past it, the tick is skipped as unanswered.
pub const WINDOW_TICKS: usize = 1 << 16;

/// The slave's four messages of one answer, zipped as they arrive.
#[derive(Default)]
struct Zip {
    state: VecDeque<SlaveTick>,
    error: VecDeque<ErrorTick>,
    control: VecDeque<ControlTick>,
    /// With the log time of the message that carried it.
    timing: VecDeque<(LoopTiming, u64)>,
}

impl Zip {
    fn next(&mut self) -> Option<Answer> {
        let whole = !self.state.is_empty()
            && !self.error.is_empty()
            && !self.control.is_empty()
            && !self.timing.is_empty();
        whole.then(|| {
            let (timing, log_time) = self.timing.pop_front().expect("checked");
            Answer {
                state: self.state.pop_front().expect("checked"),
                error: self.error.pop_front().expect("checked"),
                control: self.control.pop_front().expect("checked"),
                timing,
                log_time,
            }
        })
    }

    /// A topic missing from the file must not make the others pile up.
    fn bound(&mut self) {
        fn cut<T>(queue: &mut VecDeque<T>) {
            while queue.len() > WINDOW_TICKS {
                queue.pop_front();
            }
        }
        cut(&mut self.state);
        cut(&mut self.error);
        cut(&mut self.control);
        cut(&mut self.timing);
    }
}

/// The slave's side of the file: answers and safe ticks by segment (the
/// master stream they belong to).
#[derive(Default)]
struct AnswerLedger {
    segment: usize,
    /// The master ticks answered, as a stream: a new one is a new segment.
    answered: StreamAccount,
    answers: BTreeMap<(usize, u64), Answer>,
    /// The safe samples by the tick they stand in for.
    safe_answers: BTreeMap<(usize, u64), Answer>,
    /// Safe ticks as intervals: (segment, first tick) -> last tick.
    safe: BTreeMap<(usize, u64), u64>,
    /// The latest safe tick of the current segment.
    last_safe: Option<u64>,
    safe_run: RunLength,
}

impl AnswerLedger {
    fn take(&mut self, answer: Answer, rate_hz: f64) {
        if answer.timing.safe_mode {
            let tick = (answer.state.t * rate_hz).round() as u64;
            self.safe_answers
                .entry((self.segment, tick))
                .or_insert(answer);
            while self.safe_answers.len() > WINDOW_TICKS {
                self.safe_answers.pop_first();
            }
            self.safe_tick(tick);
            return;
        }
        let seq = answer.state.master_seq;
        if let Arrival::NewStream { .. } = self.answered.arrive(seq, None, false) {
            self.segment += 1;
            self.last_safe = None;
            self.safe_run.end();
        }
        self.answers.insert((self.segment, seq), answer);
        // Answers whose master ticks never come (a file without the
        // master's stream) wait no longer than ticks do.
        while self.answers.len() > WINDOW_TICKS {
            self.answers.pop_first();
        }
    }

    fn safe_tick(&mut self, tick: u64) {
        let key = (self.segment, tick);
        match self.safe.range_mut(..=key).next_back() {
            Some((&(segment, _), last)) if segment == self.segment && *last + 1 >= tick => {
                *last = (*last).max(tick);
            }
            _ => {
                self.safe.insert(key, tick);
            }
        }
        match self.last_safe {
            Some(last) if last == tick => {}
            Some(last) if last + 1 == tick => self.safe_run.extend(),
            _ => {
                self.safe_run.end();
                self.safe_run.extend();
            }
        }
        self.last_safe = Some(self.last_safe.map_or(tick, |last| last.max(tick)));
    }

    /// Whether the slave has gone past master tick `k` of stream `stream`.
    fn past(&self, stream: usize, k: u64) -> bool {
        self.segment > stream
            || (self.segment == stream
                && (self.answered.last_seq().is_some_and(|last| last > k)
                    || self.last_safe.is_some_and(|last| last >= k)))
    }

    fn safe_at(&self, stream: usize, k: u64) -> bool {
        self.safe
            .range(..=(stream, k))
            .next_back()
            .is_some_and(|(&(segment, _), &last)| segment == stream && last >= k)
    }

    /// Forget what lies before tick `k` of stream `stream`.
    fn prune(&mut self, stream: usize, k: u64) {
        self.answers = self.answers.split_off(&(stream, k));
        self.safe_answers = self.safe_answers.split_off(&(stream, k));
        let kept = self.safe.split_off(&(stream, 0));
        self.safe = kept;
        while let Some((&(segment, from), &last)) = self.safe.first_key_value() {
            if segment == stream && last < k {
                self.safe.remove(&(segment, from));
            } else {
                break;
            }
        }
    }
}

/// Where the replay stands in the master's ticks.
struct Position {
    stream: usize,
    /// The next tick of that stream the replay expects.
    expected: u64,
    /// The last tick decided.
    last: Option<u64>,
}

pub struct Pairing<R = Replay> {
    replay: R,
    rate_hz: f64,
    masters: VecDeque<(usize, MasterTick)>,
    master_stream: usize,
    master_account: StreamAccount,
    zip: Zip,
    slave: AnswerLedger,
    at: Option<Position>,
}

impl<R: PairedTicks> Pairing<R> {
    pub fn new(replay: R, rate_hz: f64) -> Self {
        Self {
            replay,
            rate_hz,
            masters: VecDeque::new(),
            master_stream: 0,
            master_account: StreamAccount::default(),
            zip: Zip::default(),
            slave: AnswerLedger::default(),
            at: None,
        }
    }

    pub fn master(&mut self, m: MasterTick) {
        match self.master_account.arrive(m.seq, None, false) {
            Arrival::NewStream { .. } => self.master_stream += 1,
            // Decided already: the replay takes each tick once.
            Arrival::Duplicate { .. } => return,
            _ => {}
        }
        self.masters.push_back((self.master_stream, m));
        self.feed(false);
    }

    pub fn slave_state(&mut self, s: SlaveTick) {
        self.zip.state.push_back(s);
        self.answered();
    }

    pub fn error(&mut self, e: ErrorTick) {
        self.zip.error.push_back(e);
        self.answered();
    }

    pub fn control(&mut self, c: ControlTick) {
        self.zip.control.push_back(c);
        self.answered();
    }

    /// What the pairing feeds, to take what it has made so far.
    pub fn consumer(&mut self) -> &mut R {
        &mut self.replay
    }

    /// One sample read from the file (at its message's `log_time`); the
    /// topics that are not ticks are left to others.
    pub fn take(&mut self, sample: &Sample, log_time: u64) {
        match sample {
            Sample::Master(m) => self.master(*m),
            Sample::Slave(s) => self.slave_state(*s),
            Sample::Error(e) => self.error(*e),
            Sample::Control(c) => self.control(*c),
            Sample::Timing(t) => self.timing(*t, log_time),
            _ => {}
        }
    }

    /// The answer's timing, which its message's `log_time` completes.
    pub fn timing(&mut self, t: LoopTiming, log_time: u64) {
        self.zip.timing.push_back((t, log_time));
        self.answered();
    }

    fn answered(&mut self) {
        self.zip.bound();
        if let Some(answer) = self.zip.next() {
            self.slave.take(answer, self.rate_hz);
            self.feed(false);
        }
    }

    /// The end of the file: every tick left is decided. Returns the
    /// consumer, the longest run of safe ticks and the master streams.
    pub fn end(mut self) -> (R, u64, u64) {
        self.feed(true);
        if let Some(at) = self.at.take() {
            self.trailing_safe(&at);
        }
        let safe = self.slave.safe_run.longest();
        (self.replay, safe, self.master_account.streams)
    }

    /// Decides master ticks in order while it can.
    fn feed(&mut self, end: bool) {
        while let Some(&(stream, ref master)) = self.masters.front() {
            let k = master.seq;
            if self.at.as_ref().is_none_or(|at| at.stream != stream) && !self.begin(stream, k, end)
            {
                return;
            }
            let crowded = self.masters.len() > WINDOW_TICKS;
            let answer = self.slave.answers.remove(&(stream, k));
            if answer.is_none() && !end && !crowded && !self.slave.past(stream, k) {
                return;
            }
            let (_, master) = self.masters.pop_front().expect("front");
            let at = self.at.as_mut().expect("begun");
            if k > at.expected {
                self.replay
                    .skip_range(at.expected, k - 1, "master sample not recorded");
            }
            match answer {
                Some(answer) => self.replay.tick(&master, &answer),
                None if self.slave.safe_at(stream, k) => {
                    let safe = self.slave.safe_answers.remove(&(stream, k));
                    self.replay.safe(k, safe.as_ref());
                }
                None if crowded => self.replay.skip(k, "no answer within the window"),
                None => self.replay.skip(k, "no answer recorded"),
            }
            at.expected = k + 1;
            at.last = Some(k);
            self.slave.prune(stream, k + 1);
        }
    }

    /// The replay moves to master stream `stream`, once the last one's
    /// trailing safe ticks are in (the slave answers the new stream, or the
    /// window is full, or the file ends). False: not yet.
    fn begin(&mut self, stream: usize, first: u64, end: bool) -> bool {
        if let Some(at) = &self.at {
            let closed = self.slave.segment > at.stream;
            if !closed && !end && self.masters.len() <= WINDOW_TICKS {
                return false;
            }
            let at = self.at.take().expect("some");
            self.trailing_safe(&at);
            self.replay.restart();
        }
        self.at = Some(Position {
            stream,
            expected: first,
            last: None,
        });
        true
    }

    /// Safe ticks past a stream's last sample: a master that died.
    fn trailing_safe(&mut self, at: &Position) {
        let after = at.last.map_or(0, |last| last + 1);
        let intervals: Vec<(u64, u64)> = self
            .slave
            .safe
            .range((at.stream, 0)..(at.stream + 1, 0))
            .map(|(&(_, from), &to)| (from.max(after), to))
            .filter(|(from, to)| from <= to)
            .collect();
        for tick in intervals.into_iter().flat_map(|(from, to)| from..=to) {
            let safe = self.slave.safe_answers.remove(&(at.stream, tick));
            self.replay.safe(tick, safe.as_ref());
        }
        self.slave.prune(at.stream + 1, 0);
    }
}

impl<R: PairedTicks> Visit for Pairing<R> {
    fn sample(&mut self, sample: &Sample, stored: &Stored<'_>) {
        self.take(sample, stored.log_time);
    }
}

impl Pairing<Replay> {
    /// The end of the file: the replay's outcome and the longest run of
    /// safe ticks.
    pub fn finish(self) -> (ReplayOutcome, u64) {
        let (replay, safe, streams) = self.end();
        let mut outcome = replay.finish();
        outcome.streams = streams;
        (outcome, safe)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::Interval;
    use crate::replay::tests::recorded;
    use nalgebra::DMatrix;
    use tandem::Config;
    use tandem::loop_sim::LoopSimulation;
    use tandem::run_config::RunConfig;
    use tandem_format::ticks::ChannelFields;

    fn run(seconds: f64) -> RunConfig {
        let mut config = Config::default();
        config.timing.duration_s = seconds;
        RunConfig::of_plant_file(config).unwrap()
    }

    fn gain() -> DMatrix<f64> {
        DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER)
    }

    fn reference(seconds: f64) -> Vec<(MasterTick, Answer)> {
        LoopSimulation::new(&run(seconds), &gain())
            .map(|tick| recorded(&tick, false))
            .collect()
    }

    fn pairing(seconds: f64) -> Pairing {
        let run = run(seconds);
        Pairing::new(
            Replay::new(&run, &gain(), &ChannelFields::family()),
            run.timing().rate_hz,
        )
    }

    fn answer(p: &mut Pairing, a: &Answer) {
        p.slave_state(a.state);
        p.error(a.error);
        p.control(a.control);
        p.timing(a.timing, a.log_time);
    }

    /// The ticks with each answer `lag` master ticks after its own (a
    /// negative lag: before it).
    fn fed(ticks: &[(MasterTick, Answer)], lag: i64) -> (ReplayOutcome, u64) {
        let mut p = pairing(ticks.len() as f64 / 1000.0);
        // (place in the file, answer after master at one place, tick)
        let mut order: Vec<(i64, bool, usize)> = (0..ticks.len())
            .flat_map(|k| [(k as i64, false, k), (k as i64 + lag, true, k)])
            .collect();
        order.sort();
        for (_, is_answer, k) in order {
            if is_answer {
                answer(&mut p, &ticks[k].1);
            } else {
                p.master(ticks[k].0);
            }
        }
        p.finish()
    }

    #[test]
    fn answers_before_or_long_after_their_ticks_replay_as_in_order_ones() {
        let ticks = reference(2.0);
        for lag in [0, 1, 37, 1500, -1, -25] {
            let (outcome, _) = fed(&ticks, lag);
            assert!(
                outcome.identical_where_replayable(),
                "lag {lag}: {outcome:?}"
            );
            assert_eq!(outcome.compared, 2001, "lag {lag}");
            assert!(outcome.not_replayable.is_empty(), "lag {lag}");
        }
    }

    #[test]
    fn a_slave_that_stops_answering_is_skipped_and_held_to_the_window() {
        let ticks = reference(70.0);
        let mut p = pairing(70.0);
        let mut most_waiting = 0;
        for (k, (master, a)) in ticks.iter().enumerate() {
            p.master(*master);
            if k < 1000 {
                answer(&mut p, a);
            }
            most_waiting = most_waiting.max(p.masters.len());
        }
        assert!(most_waiting <= WINDOW_TICKS + 1, "{most_waiting} waiting");
        let (outcome, _) = p.finish();
        assert_eq!(outcome.compared, 1000);
        let last = ticks.len() as u64 - 1;
        let window_end = last - WINDOW_TICKS as u64;
        assert_eq!(
            outcome.not_replayable,
            [
                Interval {
                    from: 1000,
                    to: window_end,
                    reason: "no answer within the window".into()
                },
                Interval {
                    from: window_end + 1,
                    to: last,
                    reason: "no answer recorded".into()
                }
            ]
        );
    }

    #[test]
    fn a_master_sample_the_recorder_lost_is_named_and_its_answer_dropped() {
        let ticks = reference(1.0);
        let mut p = pairing(1.0);
        for (master, a) in &ticks {
            if !(300..=302).contains(&master.seq) {
                p.master(*master);
            }
            answer(&mut p, a);
        }
        let (outcome, _) = p.finish();
        assert!(outcome.identical_where_replayable(), "{outcome:?}");
        assert_eq!(outcome.compared, 1001 - 3);
        assert_eq!(
            outcome.not_replayable,
            [Interval {
                from: 300,
                to: 302,
                reason: "master sample not recorded".into()
            }]
        );
        assert!(p_is_empty_after(&ticks));
    }

    #[test]
    fn answers_without_their_master_ticks_are_held_to_the_window() {
        let ticks = reference(70.0);
        let mut p = pairing(70.0);
        for (_, a) in &ticks {
            answer(&mut p, a);
        }
        assert_eq!(p.slave.answers.len(), WINDOW_TICKS);
        let (outcome, _) = p.finish();
        assert_eq!((outcome.compared, outcome.streams), (0, 0));
    }

    /// After a whole run nothing is left waiting.
    fn p_is_empty_after(ticks: &[(MasterTick, Answer)]) -> bool {
        let mut p = pairing(1.0);
        for (master, a) in ticks {
            p.master(*master);
            answer(&mut p, a);
        }
        p.masters.is_empty() && p.slave.answers.is_empty()
    }
}
