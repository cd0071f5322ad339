//! Every decision of the recorder, with time passed in and no I/O: what a
//! sample means for its stream's accounting (first seen, gap, new stream,
//! duplicate), what is news for `/events`, and when the recording ends.
//! `record::record` only drains, writes and sleeps around it.

use crate::answers::{AnswerNews, AnswerWatch};
use crate::progress::Status;
use tandem_format::schema::{LOG_ERROR, LOG_INFO, LOG_WARNING};
use tandem_format::stream::{Arrival, StreamAccount};
use tandem_runtime::wire::{
    Flags, MasterSample, ModelTag, ROLE_MASTER, ROLE_SLAVE, RecorderProgress, Role, SlaveSample,
    StatsSample,
};

/// Events about misses and gaps are summarized at most this often.
pub const EVENT_PERIOD_NS: u64 = 1_000_000_000;
/// How long to wait for the final statistics after both final samples.
pub const FINAL_STATS_WAIT_NS: u64 = 500_000_000;

/// Why the recording ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Both final samples, and the final statistics (or a wait for them).
    Complete,
    /// Samples came, then none for the idle timeout.
    Idle,
    /// No sample within the start timeout.
    NothingArrived,
    /// Samples of another model than the recorder's came (none recorded).
    ForeignModel { theirs: ModelTag },
}

/// Summaries that wait for the event period.
#[derive(Debug, Default)]
struct Pending {
    misses: u64,
    gaps: u64,
    safe: bool,
    last_event_ns: u64,
}

/// The recorder's state between drains.
#[derive(Debug)]
pub struct RecorderCore {
    pub master: StreamAccount,
    pub slave: StreamAccount,
    pub stats_samples: u64,
    pub deadline_misses: u64,
    pub slave_gaps: u64,
    answers: AnswerWatch,
    pending: Pending,
    final_stats: u32,
    finals_ns: Option<u64>,
    started_ns: u64,
    last_sample_ns: Option<u64>,
    idle_timeout_ns: u64,
    start_timeout_ns: u64,
    status: Status,
    events: Vec<(u8, String)>,
    /// The slave's stats said OUTSIDE_CERTIFICATE (reported once).
    pub outside_certificate: bool,
    /// The model the recording's channels are of.
    model: ModelTag,
    /// The first other model a sample was of.
    foreign: Option<ModelTag>,
}

impl RecorderCore {
    /// `rate_hz`: 100 ms of unanswered master ticks is news.
    pub fn new(
        rate_hz: f64,
        model: ModelTag,
        (idle_timeout_ns, start_timeout_ns): (u64, u64),
        now_ns: u64,
    ) -> Self {
        Self {
            master: StreamAccount::default(),
            slave: StreamAccount::default(),
            stats_samples: 0,
            deadline_misses: 0,
            slave_gaps: 0,
            answers: AnswerWatch::new((rate_hz / 10.0).ceil() as u64),
            pending: Pending::default(),
            final_stats: 0,
            finals_ns: None,
            started_ns: now_ns,
            last_sample_ns: None,
            idle_timeout_ns,
            start_timeout_ns,
            status: Status::default(),
            events: Vec::new(),
            outside_certificate: false,
            model,
            foreign: None,
        }
    }

    /// Whether a sample of model `tag` may be recorded: the recording's
    /// channels name one model's states, so another's are refused, said
    /// once, and end the recording.
    pub fn admits(&mut self, tag: ModelTag) -> bool {
        if tag == self.model {
            return true;
        }
        if self.foreign.is_none() {
            self.foreign = Some(tag);
            self.event(
                LOG_ERROR,
                format!(
                    "samples of another model ({}; ours: {}), not recorded",
                    tag.describe(),
                    self.model.describe()
                ),
            );
        }
        false
    }

    fn event(&mut self, level: u8, text: String) {
        self.events.push((level, text));
    }

    /// The events since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<(u8, String)> {
        std::mem::take(&mut self.events)
    }

    pub fn on_master(&mut self, s: &MasterSample, now_ns: u64) {
        self.last_sample_ns = Some(now_ns);
        let last = s.flags.contains(Flags::FINAL);
        match self.master.arrive(s.seq, Some(s.stream), last) {
            Arrival::First { seq } => {
                self.event(LOG_INFO, format!("master stream starts at tick {seq}"));
                if seq > 0 {
                    self.event(LOG_WARNING, lost_before("master", seq));
                }
            }
            Arrival::Gap { lost, seq } => self.event(
                LOG_WARNING,
                format!("recorder lost {lost} master samples before tick {seq}"),
            ),
            Arrival::NewStream { seq } => {
                self.event(LOG_WARNING, format!("new master stream at tick {seq}"));
            }
            Arrival::Duplicate { seq } => {
                self.event(LOG_WARNING, format!("master tick {seq} again (duplicate)"));
            }
            Arrival::InOrder => {}
        }
        self.answers.master(s.seq);
        if last {
            self.event(
                LOG_INFO,
                format!("master final tick {} (t = {} s)", s.seq, s.t),
            );
        }
    }

    pub fn on_slave(&mut self, s: &SlaveSample, now_ns: u64) {
        self.last_sample_ns = Some(now_ns);
        match self
            .slave
            .arrive(s.seq, None, s.flags.contains(Flags::FINAL))
        {
            Arrival::First { seq } if seq > 0 => self.event(LOG_WARNING, lost_before("slave", seq)),
            Arrival::Gap { lost, seq } => self.event(
                LOG_WARNING,
                format!("recorder lost {lost} slave samples before {seq}"),
            ),
            Arrival::NewStream { seq } => {
                self.event(LOG_WARNING, format!("new slave stream at sample {seq}"));
            }
            _ => {}
        }
        if s.flags.contains(Flags::DEADLINE_MISS) {
            self.deadline_misses += 1;
            self.pending.misses += 1;
        }
        if s.flags.contains(Flags::GAP) {
            self.slave_gaps += 1;
            self.pending.gaps += 1;
        }
        let safe = s.flags.contains(Flags::SAFE_MODE);
        if !safe && let Some(news) = self.answers.answer(s.master_seq) {
            self.answer_news(news);
        }
        if safe != self.pending.safe {
            self.pending.safe = safe;
            if safe {
                self.event(
                    LOG_ERROR,
                    format!("slave in safe mode at t = {} s: master lost", s.t),
                );
            } else {
                self.event(LOG_INFO, format!("slave resynchronized at t = {} s", s.t));
            }
        }
        self.status.started = true;
        self.status.t = s.t;
        self.status.error_norm = s.error.iter().map(|v| v * v).sum::<f64>().sqrt();
    }

    pub fn on_stats(&mut self, s: &StatsSample) {
        self.stats_samples += 1;
        let known = matches!(Role::of(s.role), Some(Role::Master | Role::Slave));
        if s.flags.contains(Flags::FINAL) && known {
            self.final_stats |= s.role;
        }
        let outside = s.flags.contains(Flags::OUTSIDE_CERTIFICATE);
        if outside && Role::of(s.role) == Some(Role::Slave) && !self.outside_certificate {
            self.outside_certificate = true;
            self.event(
                LOG_WARNING,
                "the slave reports its object lies outside its gain's certificate".into(),
            );
        }
    }

    fn answer_news(&mut self, news: AnswerNews) {
        match news {
            AnswerNews::Silent { from, to } => self.event(
                LOG_ERROR,
                format!("slave silent: master ticks {from}..{to} unanswered"),
            ),
            AnswerNews::Back { at } => {
                self.event(LOG_INFO, format!("slave answers again at tick {at}"));
            }
        }
    }

    /// After each drain: news that waited for it, and whether to stop.
    pub fn after_drain(&mut self, now_ns: u64) -> Option<Ending> {
        if let Some(theirs) = self.foreign {
            return Some(Ending::ForeignModel { theirs });
        }
        if let Some(news) = self.answers.check() {
            self.answer_news(news);
        }
        self.summarize(now_ns);
        let finished = self.master.final_seen && self.slave.final_seen && {
            let since = *self.finals_ns.get_or_insert(now_ns);
            self.final_stats == ROLE_MASTER | ROLE_SLAVE || now_ns > since + FINAL_STATS_WAIT_NS
        };
        if finished {
            self.event(
                LOG_INFO,
                "run complete: master and slave final samples recorded".into(),
            );
            return Some(Ending::Complete);
        }
        match self.last_sample_ns {
            Some(last) if now_ns.saturating_sub(last) > self.idle_timeout_ns => {
                self.event(
                    LOG_WARNING,
                    format!(
                        "no samples for {:?}: peers gone, stopping",
                        std::time::Duration::from_nanos(self.idle_timeout_ns)
                    ),
                );
                Some(Ending::Idle)
            }
            None if now_ns.saturating_sub(self.started_ns) > self.start_timeout_ns => {
                self.event(
                    LOG_ERROR,
                    format!(
                        "no sample within {:?} of the start: no run on this run id",
                        std::time::Duration::from_nanos(self.start_timeout_ns)
                    ),
                );
                Some(Ending::NothingArrived)
            }
            _ => None,
        }
    }

    /// Deadline misses and slave gaps, at most once an event period.
    fn summarize(&mut self, now_ns: u64) {
        let pending = &self.pending;
        if (pending.misses == 0 && pending.gaps == 0)
            || now_ns < pending.last_event_ns + EVENT_PERIOD_NS
        {
            return;
        }
        let (misses, gaps) = (pending.misses, pending.gaps);
        if misses > 0 {
            self.event(LOG_WARNING, format!("{misses} deadline misses"));
        }
        if gaps > 0 {
            self.event(
                LOG_WARNING,
                format!("slave saw {gaps} sample gaps (lost samples)"),
            );
        }
        self.pending.misses = 0;
        self.pending.gaps = 0;
        self.pending.last_event_ns = now_ns;
    }

    /// What the recorder tells a master about itself after each drain.
    pub fn progress(&self, now_ns: u64) -> RecorderProgress {
        RecorderProgress {
            master_ticks: self.master.next_seq(),
            publish_ns: now_ns,
        }
    }

    /// The status line's figures.
    pub fn status(&self) -> Status {
        Status {
            deadline_misses: self.deadline_misses,
            lost: self.master.lost + self.slave.lost,
            ..self.status
        }
    }
}

/// The event for samples lost before the first one the recorder saw.
fn lost_before(stream: &str, first_seq: u64) -> String {
    format!(
        "recorder lost the first {first_seq} {stream} samples (its stream starts at {first_seq}, not 0)"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000 * MS;
    /// CLOCK_MONOTONIC at the recorder's start in these tests.
    const T0: u64 = 7 * S;

    fn recording() -> RecorderCore {
        RecorderCore::new(1000.0, paper_tag(), (5 * S, 30 * S), T0)
    }

    fn paper_tag() -> ModelTag {
        ModelTag::of_config(&tandem::Config::default())
    }

    fn master(seq: u64, stream: u64) -> MasterSample {
        MasterSample {
            seq,
            stream,
            t: seq as f64 / 1000.0,
            ..MasterSample::default()
        }
    }

    fn answer(seq: u64, master_seq: u64) -> SlaveSample {
        SlaveSample {
            seq,
            master_seq,
            t: master_seq as f64 / 1000.0,
            ..SlaveSample::default()
        }
    }

    fn texts(r: &mut RecorderCore) -> Vec<String> {
        r.take_events().into_iter().map(|(_, text)| text).collect()
    }

    /// The master's final tick `k` and the slave's final answer to it.
    fn finals(r: &mut RecorderCore, k: u64, now: u64) {
        let mut last = master(k, 1);
        last.flags = Flags::FINAL;
        r.on_master(&last, now);
        let mut final_answer = answer(k, k);
        final_answer.flags = Flags::FINAL;
        r.on_slave(&final_answer, now);
    }

    /// Master and slave ticks `ticks`, answered one for one, at 1 ms each.
    fn run_ticks(r: &mut RecorderCore, ticks: std::ops::Range<u64>, stream: u64) {
        for k in ticks {
            let now = T0 + k * MS;
            r.on_master(&master(k, stream), now);
            r.on_slave(&answer(k, k), now);
        }
    }

    #[test]
    fn a_whole_run_is_recorded_and_ends_complete_with_the_final_statistics() {
        let mut r = recording();
        run_ticks(&mut r, 0..100, 1);
        finals(&mut r, 100, T0 + 100 * MS);
        assert_eq!(
            r.after_drain(T0 + 101 * MS),
            None,
            "waits for the final statistics"
        );
        for role in [ROLE_MASTER, ROLE_SLAVE] {
            r.on_stats(&StatsSample {
                role,
                flags: Flags::FINAL,
                ..StatsSample::default()
            });
        }
        assert_eq!(r.after_drain(T0 + 102 * MS), Some(Ending::Complete));
        assert_eq!((r.master.recorded, r.master.lost), (101, 0));
        assert_eq!((r.slave.recorded, r.slave.lost), (101, 0));
        assert!(
            texts(&mut r).contains(&"run complete: master and slave final samples recorded".into())
        );
    }

    #[test]
    fn a_slave_outside_its_certificate_is_said_once_on_events() {
        let mut r = recording();
        let outside = StatsSample {
            role: ROLE_SLAVE,
            flags: Flags::OUTSIDE_CERTIFICATE,
            ..StatsSample::default()
        };
        r.on_stats(&StatsSample {
            role: ROLE_MASTER,
            flags: Flags::OUTSIDE_CERTIFICATE,
            ..StatsSample::default()
        });
        assert!(!r.outside_certificate, "only the slave's word counts");
        r.on_stats(&outside);
        r.on_stats(&outside);
        let events = texts(&mut r);
        let said: Vec<&String> = events
            .iter()
            .filter(|e| e.contains("outside its gain's certificate"))
            .collect();
        assert_eq!(said.len(), 1, "{events:?}");
        assert!(r.outside_certificate);
    }

    #[test]
    fn final_statistics_of_an_unknown_role_do_not_stand_in_for_master_and_slave() {
        let mut r = recording();
        finals(&mut r, 0, T0);
        r.on_stats(&StatsSample {
            role: ROLE_MASTER | ROLE_SLAVE,
            flags: Flags::FINAL,
            ..StatsSample::default()
        });
        assert_eq!(r.after_drain(T0 + MS), None, "3 is no role: still waiting");
        assert_eq!(r.stats_samples, 1);
    }

    #[test]
    fn without_final_statistics_the_recording_ends_half_a_second_after_both_finals() {
        let mut r = recording();
        finals(&mut r, 0, T0);
        assert_eq!(r.after_drain(T0 + MS), None);
        assert_eq!(r.after_drain(T0 + MS + FINAL_STATS_WAIT_NS), None);
        assert_eq!(
            r.after_drain(T0 + 2 * MS + FINAL_STATS_WAIT_NS),
            Some(Ending::Complete)
        );
    }

    #[test]
    fn a_first_sample_that_is_late_counts_the_ones_before_it_lost() {
        let mut r = recording();
        r.on_master(&master(250, 1), T0);
        r.on_slave(&answer(249, 250), T0);
        assert_eq!((r.master.recorded, r.master.lost), (1, 250));
        assert_eq!((r.slave.recorded, r.slave.lost), (1, 249));
        let events = texts(&mut r);
        assert!(
            events.contains(&"master stream starts at tick 250".into()),
            "{events:?}"
        );
        assert!(
            events
                .iter()
                .any(|e| e.starts_with("recorder lost the first 250 master"))
        );
        assert!(
            events
                .iter()
                .any(|e| e.starts_with("recorder lost the first 249 slave"))
        );
    }

    #[test]
    fn a_gap_on_either_stream_is_counted_and_said_once() {
        let mut r = recording();
        run_ticks(&mut r, 0..10, 1);
        r.on_master(&master(15, 1), T0 + 15 * MS);
        r.on_slave(&answer(13, 15), T0 + 15 * MS);
        assert_eq!(r.master.lost, 5);
        assert_eq!(r.slave.lost, 3);
        let events = texts(&mut r);
        assert!(events.contains(&"recorder lost 5 master samples before tick 15".into()));
        assert!(events.contains(&"recorder lost 3 slave samples before 13".into()));
        r.on_master(&master(16, 1), T0 + 16 * MS);
        assert_eq!(r.master.lost, 5, "in order again: nothing more lost");
    }

    #[test]
    fn a_duplicate_master_tick_is_neither_lost_nor_a_new_stream() {
        let mut r = recording();
        run_ticks(&mut r, 0..10, 1);
        r.on_master(&master(9, 1), T0 + 11 * MS);
        assert_eq!(
            (r.master.duplicates, r.master.streams, r.master.lost),
            (1, 1, 0)
        );
        r.on_master(&master(10, 1), T0 + 12 * MS);
        assert_eq!(r.master.lost, 0, "the stream goes on where it was");
        assert!(texts(&mut r).contains(&"master tick 9 again (duplicate)".into()));
    }

    #[test]
    fn a_restarted_master_is_a_second_stream_and_its_ticks_are_counted_from_its_start() {
        let mut r = recording();
        run_ticks(&mut r, 0..50, 1);
        // The new master's first sample the recorder sees is its tick 3.
        r.on_master(&master(3, 2), T0 + 60 * MS);
        assert_eq!(r.master.streams, 2);
        assert_eq!(r.master.lost, 3);
        assert_eq!(r.progress(T0).master_ticks, 4);
        assert!(texts(&mut r).contains(&"new master stream at tick 3".into()));
    }

    #[test]
    fn a_restarted_slave_starts_its_sequence_again_as_a_new_stream() {
        let mut r = recording();
        run_ticks(&mut r, 0..50, 1);
        r.on_slave(&answer(0, 60), T0 + 60 * MS);
        assert_eq!(
            (r.slave.streams, r.slave.lost, r.slave.recorded),
            (2, 0, 51)
        );
        assert!(texts(&mut r).contains(&"new slave stream at sample 0".into()));
    }

    #[test]
    fn a_silent_slave_is_news_once_and_its_return_too() {
        let mut r = recording();
        run_ticks(&mut r, 0..10, 1);
        for k in 10..200 {
            r.on_master(&master(k, 1), T0 + k * MS);
        }
        assert_eq!(r.after_drain(T0 + 200 * MS), None);
        assert_eq!(r.after_drain(T0 + 201 * MS), None);
        r.on_slave(&answer(10, 200), T0 + 202 * MS);
        let events = texts(&mut r);
        let silent: Vec<&String> = events
            .iter()
            .filter(|e| e.starts_with("slave silent"))
            .collect();
        assert_eq!(silent, ["slave silent: master ticks 10..199 unanswered"]);
        assert!(events.contains(&"slave answers again at tick 200".into()));
    }

    #[test]
    fn safe_mode_is_said_on_entry_and_on_resynchronization() {
        let mut r = recording();
        let mut safe = answer(0, 0);
        safe.flags = Flags::SAFE_MODE;
        r.on_slave(&safe, T0);
        r.on_slave(&answer(1, 1), T0 + MS);
        let events = texts(&mut r);
        assert!(
            events[0].starts_with("slave in safe mode at t = 0 s"),
            "{events:?}"
        );
        assert!(events[1].starts_with("slave resynchronized"), "{events:?}");
    }

    #[test]
    fn the_idle_timeout_runs_from_the_last_sample() {
        let mut r = recording();
        run_ticks(&mut r, 0..10, 1);
        let last = T0 + 9 * MS;
        assert_eq!(r.after_drain(last + 5 * S), None);
        assert_eq!(r.after_drain(last + 5 * S + 1), Some(Ending::Idle));
    }

    #[test]
    fn samples_of_another_model_are_refused_once_and_end_the_recording() {
        let mut r = recording();
        let chua = ModelTag {
            fingerprint: 0x3c89_8c54_b4e7_32e2,
            states: 3,
            inputs: 1,
        };
        assert!(r.admits(paper_tag()));
        assert!(!r.admits(chua));
        assert!(!r.admits(chua), "every such sample is refused");
        let events = r.take_events();
        assert_eq!(events.len(), 1, "said once: {events:?}");
        assert_eq!(events[0].0, LOG_ERROR);
        assert!(
            events[0].1.contains("another model (3 states, 1 input")
                && events[0].1.contains("ours: 4 states, 1 input"),
            "{events:?}"
        );
        assert_eq!(
            r.after_drain(T0 + MS),
            Some(Ending::ForeignModel { theirs: chua })
        );
    }

    #[test]
    fn a_recorder_that_never_gets_a_sample_ends_at_its_start_timeout() {
        let mut r = recording();
        assert_eq!(r.after_drain(T0 + 30 * S), None);
        assert_eq!(r.after_drain(T0 + 30 * S + 1), Some(Ending::NothingArrived));
        r.on_stats(&StatsSample::default());
        assert_eq!(r.stats_samples, 1);
    }

    #[test]
    fn a_recorder_stalled_past_its_buffer_counts_what_overflowed() {
        // A 10240-sample buffer kept the newest ticks of a 5 s stall: the
        // drain after it finds tick 15000 where 4760 was expected.
        let mut r = recording();
        run_ticks(&mut r, 0..4760, 1);
        run_ticks(&mut r, 15_000..15_100, 1);
        assert_eq!(r.master.lost, 15_000 - 4760);
        assert_eq!(r.master.recorded + r.master.lost, 15_100);
        assert_eq!(r.slave.recorded + r.slave.lost, 15_100);
        assert_eq!(r.status().lost, 2 * (15_000 - 4760));
    }

    #[test]
    fn misses_and_gaps_are_summarized_at_most_once_an_event_period() {
        let mut r = recording();
        for k in 0..5 {
            let mut late = answer(k, k);
            late.flags = Flags::DEADLINE_MISS | if k == 2 { Flags::GAP } else { Flags::empty() };
            r.on_slave(&late, T0 + k * MS);
        }
        r.take_events();
        r.after_drain(EVENT_PERIOD_NS + T0);
        assert_eq!(
            texts(&mut r),
            [
                "5 deadline misses",
                "slave saw 1 sample gaps (lost samples)"
            ]
        );
        let mut late = answer(5, 5);
        late.flags = Flags::DEADLINE_MISS;
        r.on_slave(&late, T0 + 1500 * MS);
        r.after_drain(T0 + 1500 * MS);
        assert!(texts(&mut r).is_empty(), "not again within the period");
        r.after_drain(T0 + 2 * S);
        assert_eq!(texts(&mut r), ["1 deadline misses"]);
        assert_eq!(r.deadline_misses, 6);
        assert_eq!(r.slave_gaps, 1);
    }

    #[test]
    fn progress_tells_the_master_the_tick_the_recorder_waits_for() {
        let mut r = recording();
        assert_eq!(r.progress(T0).master_ticks, 0, "none yet");
        run_ticks(&mut r, 0..42, 1);
        let progress = r.progress(T0 + 50 * MS);
        assert_eq!(
            (progress.master_ticks, progress.publish_ns),
            (42, T0 + 50 * MS)
        );
    }

    #[test]
    fn the_status_line_has_the_latest_answer_and_losses_of_both_streams() {
        let mut r = recording();
        assert!(!r.status().started);
        r.on_master(&master(3, 1), T0);
        let mut a = answer(0, 3);
        a.t = 0.003;
        a.error = tandem_runtime::wire::padded(&[3.0, 4.0, 0.0, 0.0]);
        r.on_slave(&a, T0);
        r.on_slave(&answer(2, 4), T0 + MS);
        let status = r.status();
        assert!(status.started);
        assert_eq!((status.t, status.lost), (0.004, 3 + 1));
        assert_eq!(status.error_norm, 0.0, "the latest answer's |e|");
        a.seq = 3;
        r.on_slave(&a, T0 + 2 * MS);
        assert_eq!(r.status().error_norm, 5.0);
    }

    #[test]
    fn a_master_restarted_after_its_final_tick_must_end_again() {
        let mut r = recording();
        finals(&mut r, 10, T0);
        r.on_master(&master(0, 2), T0 + MS);
        assert!(!r.master.final_seen, "the new stream has not ended");
        assert_eq!(r.after_drain(T0 + 2 * MS + FINAL_STATS_WAIT_NS), None);
        let mut last = master(1, 2);
        last.flags = Flags::FINAL;
        r.on_master(&last, T0 + 3 * MS);
        assert!(r.after_drain(T0 + 4 * MS).is_none(), "waits for statistics");
        assert_eq!(
            r.after_drain(T0 + 5 * MS + FINAL_STATS_WAIT_NS),
            Some(Ending::Complete)
        );
        assert_eq!((r.master.streams, r.master.recorded), (2, 3));
    }
}
