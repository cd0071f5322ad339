//! What a lost sample is, said once for the recorder, the report and
//! verify's pairing (docs/recording.md, "Lost samples"). A stream is one
//! run of a sender. Every sequence number a stream sent is either recorded
//! or counted lost: the ones before the first recorded (a late recorder, or
//! a restart whose first ticks were missed) and every gap. Where samples
//! carry a stream id (the master's on the wire), a new id begins a stream;
//! where they do not (the slave's, and every sample in a file), a step back
//! in `seq` does, and the same `seq` again is a duplicate.

/// What a sample was to its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// The first sample of the recording on this stream.
    First { seq: u64 },
    /// The next one.
    InOrder,
    /// `lost` samples before this one never arrived.
    Gap { lost: u64, seq: u64 },
    /// A new stream (a restarted peer) begins at `seq`.
    NewStream { seq: u64 },
    /// The same stream sent this tick again, or an older one.
    Duplicate { seq: u64 },
}

/// One stream's accounting: every sequence number the peer sent is either
/// recorded or counted lost, those before the first one seen included.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StreamAccount {
    next: Option<u64>,
    stream: Option<u64>,
    pub recorded: u64,
    pub lost: u64,
    pub duplicates: u64,
    /// Streams seen (a restarted peer starts another).
    pub streams: u64,
    pub final_seen: bool,
}

impl StreamAccount {
    /// A sample `seq` of stream `stream` (None where the samples carry no
    /// stream id: then a step back in `seq` is a new stream, the last `seq`
    /// again a duplicate).
    pub fn arrive(&mut self, seq: u64, stream: Option<u64>, last: bool) -> Arrival {
        self.recorded += 1;
        self.final_seen |= last;
        let new_stream_id = stream.is_some() && self.stream.is_some() && stream != self.stream;
        let arrival = match self.next {
            None => {
                self.streams = 1;
                self.lost += seq;
                Arrival::First { seq }
            }
            Some(_) if new_stream_id => self.begin_stream(seq),
            Some(expected) if seq == expected => Arrival::InOrder,
            Some(expected) if seq > expected => {
                self.lost += seq - expected;
                Arrival::Gap {
                    lost: seq - expected,
                    seq,
                }
            }
            Some(expected) if stream.is_some() || seq + 1 == expected => {
                self.duplicates += 1;
                return Arrival::Duplicate { seq };
            }
            Some(_) => self.begin_stream(seq),
        };
        self.stream = stream.or(self.stream);
        self.next = Some(seq + 1);
        arrival
    }

    fn begin_stream(&mut self, seq: u64) -> Arrival {
        self.streams += 1;
        self.final_seen = false;
        self.lost += seq;
        Arrival::NewStream { seq }
    }

    /// The sequence number expected next (0 before any).
    pub fn next_seq(&self) -> u64 {
        self.next.unwrap_or(0)
    }

    /// The highest sequence number of the current stream so far.
    pub fn last_seq(&self) -> Option<u64> {
        self.next.map(|next| next - 1)
    }

    pub fn started(&self) -> bool {
        self.next.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_tick_a_stream_sent_is_recorded_or_counted_lost() {
        let mut account = StreamAccount::default();
        let kept = (17..5_000u64).filter(|k| k % 7 != 0 && k % 11 != 3);
        let mut highest = 0;
        for seq in kept {
            account.arrive(seq, Some(9), false);
            highest = seq;
        }
        assert_eq!(account.recorded + account.lost, highest + 1);
        assert_eq!((account.streams, account.duplicates), (1, 0));
        assert_eq!(
            account.arrive(highest, Some(9), false),
            Arrival::Duplicate { seq: highest }
        );
        assert_eq!(
            account.recorded + account.lost,
            highest + 2,
            "a duplicate is recorded"
        );
    }

    #[test]
    fn without_a_stream_id_a_step_back_is_a_new_stream_and_the_same_tick_a_duplicate() {
        let mut account = StreamAccount::default();
        assert_eq!(account.arrive(3, None, false), Arrival::First { seq: 3 });
        for seq in 4..10 {
            assert_eq!(account.arrive(seq, None, false), Arrival::InOrder);
        }
        assert_eq!(
            account.arrive(9, None, false),
            Arrival::Duplicate { seq: 9 }
        );
        assert_eq!(
            account.arrive(0, None, false),
            Arrival::NewStream { seq: 0 }
        );
        assert_eq!(
            account.arrive(5, None, true),
            Arrival::Gap { lost: 4, seq: 5 }
        );
        assert_eq!(
            (account.streams, account.lost, account.duplicates),
            (2, 3 + 4, 1),
            "lost: ticks 0-2 before the first recorded, then 1-4 of the second stream"
        );
        assert!(account.final_seen);
    }
}
