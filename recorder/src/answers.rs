//! Notices master ticks the slave leaves unanswered (a dead or stopped
//! slave), so the recording says so on `/events` instead of staying silent.

/// What the watch has to say after a drain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AnswerNews {
    /// Master ticks `from..=to` have gone unanswered.
    Silent { from: u64, to: u64 },
    /// The slave answers again, at master tick `at`.
    Back { at: u64 },
}

/// Tracks the newest master tick against the newest answered one.
#[derive(Debug, Clone)]
pub struct AnswerWatch {
    latest_master: Option<u64>,
    last_answered: Option<u64>,
    /// Unanswered ticks beyond which the slave counts as silent.
    limit: u64,
    silent: bool,
}

impl AnswerWatch {
    /// `limit`: how many master ticks may go unanswered (e.g. 100 ms of them).
    pub fn new(limit: u64) -> Self {
        Self {
            latest_master: None,
            last_answered: None,
            limit: limit.max(1),
            silent: false,
        }
    }

    pub fn master(&mut self, seq: u64) {
        if self.latest_master.is_some_and(|m| seq < m) {
            // A new master stream: answers to the old one do not count.
            self.last_answered = None;
        }
        self.latest_master = Some(seq);
    }

    /// An answer (not a safe tick) to master tick `master_seq`.
    pub fn answer(&mut self, master_seq: u64) -> Option<AnswerNews> {
        self.last_answered = Some(master_seq);
        if self.silent {
            self.silent = false;
            return Some(AnswerNews::Back { at: master_seq });
        }
        None
    }

    /// Checked after each drain: news once when the slave falls silent.
    pub fn check(&mut self) -> Option<AnswerNews> {
        let (latest, answered) = (self.latest_master?, self.last_answered?);
        if self.silent || latest <= answered + self.limit {
            return None;
        }
        self.silent = true;
        Some(AnswerNews::Silent {
            from: answered + 1,
            to: latest,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_slave_is_news_once_and_its_return_too() {
        let mut watch = AnswerWatch::new(100);
        for k in 0..=50 {
            watch.master(k);
            assert_eq!(watch.answer(k), None);
        }
        for k in 51..=150 {
            watch.master(k);
        }
        assert_eq!(
            watch.check(),
            None,
            "100 unanswered ticks are within the limit"
        );
        watch.master(151);
        assert_eq!(
            watch.check(),
            Some(AnswerNews::Silent { from: 51, to: 151 })
        );
        watch.master(400);
        assert_eq!(watch.check(), None, "said once");
        assert_eq!(watch.answer(400), Some(AnswerNews::Back { at: 400 }));
    }

    #[test]
    fn nothing_is_said_before_the_first_answer_or_across_a_new_stream() {
        let mut watch = AnswerWatch::new(10);
        for k in 0..100 {
            watch.master(k);
        }
        assert_eq!(watch.check(), None, "no slave yet");
        watch.answer(99);
        watch.master(0);
        watch.master(50);
        assert_eq!(watch.check(), None);
    }
}
