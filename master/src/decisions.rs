//! Every decision of the master, with time passed in and no I/O: the
//! deadline grid and how late each tick woke, the sample of each tick and
//! which one is final, when statistics are due, how far a lockstep run lets
//! a recorder fall behind, and when a recorder at the start has caught up.
//! `main.rs` only waits, publishes and reads the clock around it.

use tandem::loop_side::Master;
use tandem::run_config::RunConfig;
use tandem_runtime::clock::Every;
use tandem_runtime::stats::{LoopStats, Miss, MissLog};
use tandem_runtime::wire::{Flags, MasterSample, ModelTag, ROLE_MASTER};

/// Tick k is due at `start_ns + k * period_ns` (absolute, so lateness never
/// accumulates).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid {
    pub start_ns: u64,
    pub period_ns: u64,
}

impl Grid {
    /// The first tick on a multiple of the period, at least two periods
    /// (and 2 ms) after `now_ns`: time to get to the first wait.
    pub fn after(now_ns: u64, period_ns: u64) -> Self {
        let start_ns =
            tandem_runtime::clock::align_up(now_ns + 2 * period_ns.max(1_000_000), period_ns);
        Self {
            start_ns,
            period_ns,
        }
    }

    pub fn deadline(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }
}

/// The master's loop state between ticks.
pub struct MasterCore {
    pub master: Master,
    pub stats: LoopStats,
    /// Overruns with their times: the soak attributes them as it does the
    /// slave's misses, a control no fault was injected into.
    pub overruns: MissLog,
    pub grid: Grid,
    last_tick: u64,
    scenario: u64,
    model: ModelTag,
    lockstep: bool,
    crossed: bool,
    stats_cadence: Every,
}

impl MasterCore {
    pub fn new(run: &RunConfig, lockstep: bool, now_ns: u64) -> Self {
        let period_ns = tandem_runtime::clock::period_ns(run.timing().rate_hz);
        let grid = Grid::after(now_ns, period_ns);
        Self {
            master: Master::new(run),
            stats: LoopStats::new(ROLE_MASTER),
            overruns: MissLog::new(),
            grid,
            last_tick: run.timing().last_tick(),
            scenario: run.scenario_id(),
            model: ModelTag::of(run.model()),
            lockstep,
            crossed: false,
            stats_cadence: Every::second_after(grid.start_ns),
        }
    }

    /// The tick to publish next.
    pub fn tick(&self) -> u64 {
        self.master.tick()
    }

    /// When tick `k` is due; a lockstep run is not paced.
    pub fn deadline(&self, k: u64) -> Option<u64> {
        (!self.lockstep).then(|| self.grid.deadline(k))
    }

    /// Tick `k` woke at `now_ns`: its lateness, and an overrun when it is
    /// more than one period late.
    pub fn woke(&mut self, k: u64, now_ns: u64) {
        let Some(deadline) = self.deadline(k) else {
            return;
        };
        let late = now_ns.saturating_sub(deadline);
        self.stats.latency.record(late);
        if late > self.grid.period_ns {
            self.stats.counters.overruns += 1;
            self.overruns.push(Miss {
                master_seq: k,
                master_publish_ns: deadline,
                publish_ns: now_ns,
            });
        }
    }

    /// Whether tick `k` is the run's last: the configured end, or a stop
    /// request (the slave then ends on it too).
    pub fn is_last(&self, k: u64, stop_requested: bool) -> bool {
        k >= self.last_tick || stop_requested
    }

    /// Tick `k`'s sample, published at `now_ns`.
    pub fn sample(&self, k: u64, now_ns: u64, last: bool) -> MasterSample {
        let mut flags = if self.lockstep {
            Flags::LOCKSTEP
        } else {
            Flags::empty()
        };
        if last {
            flags |= Flags::FINAL;
        }
        if self.crossed {
            flags |= Flags::CROSSED;
        }
        MasterSample {
            seq: k,
            t: self.master.time(),
            publish_ns: now_ns,
            scenario: self.scenario,
            stream: self.grid.start_ns,
            model: self.model,
            state: self.master.state().into(),
            input: self.master.input().into(),
            mode: self.master.mode(),
            flags,
        }
    }

    /// Counts a published sample of time `t`.
    pub fn published(&mut self, t: f64) {
        self.stats.counters.cycles += 1;
        self.stats.last_t = t;
    }

    /// The plant's step to the next tick.
    pub fn advance(&mut self) {
        let crossings = self.master.advance();
        self.crossed = crossings > 0;
        self.stats.counters.crossings += u64::from(crossings);
    }

    /// Whether the once-a-second statistics are due at `now_ns` (then the
    /// next are a second later on the grid's clock, not `now`'s).
    pub fn stats_due(&mut self, now_ns: u64) -> bool {
        self.stats_cadence.due(now_ns)
    }
}

/// Well inside the recorder's buffer.
pub const RECORDER_LAG: u64 = 2048;

/// Lockstep only: how far a running recorder may fall behind before the
/// master waits for it. A recorder that lets a wait run out is ignored
/// from then on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecorderLag {
    pub written: u64,
    pub ignored: bool,
}

impl RecorderLag {
    /// The recorder says it has written `master_ticks` ticks.
    pub fn reported(&mut self, master_ticks: u64) {
        self.written = self.written.max(master_ticks);
    }

    /// Whether the master waits before tick `k` (checked every 64 ticks).
    pub fn must_wait(&self, k: u64) -> bool {
        !self.ignored && k >= self.written + RECORDER_LAG && k.is_multiple_of(64)
    }

    /// Whether a wait before tick `k` may end: the recorder caught up.
    pub fn caught_up(&self, k: u64) -> bool {
        k < self.written + RECORDER_LAG
    }

    /// The wait ran out: the loop no longer waits for this recorder.
    pub fn give_up(&mut self) {
        self.ignored = true;
    }
}

/// Before tick 0: a recorder has received from every publisher once it
/// sent two reports after they were all up (the second comes from a drain
/// that started after the first was sent).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StartGate {
    fresh: u32,
}

impl StartGate {
    pub fn report(&mut self) {
        self.fresh += 1;
    }

    pub fn open(&self) -> bool {
        self.fresh >= 2
    }
}

/// Whom the master waits for before tick 0 (`--wait-subscribers`) and
/// what a missing one means once `--wait-timeout` is over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartPolicy {
    pub lockstep: bool,
    pub subscribers: u64,
    pub timeout_s: f64,
}

impl StartPolicy {
    /// `present` of the wanted subscribers came in time: a lockstep run
    /// refuses to start (it would wait for every answer of a slave that is
    /// not there), a paced run starts and says so.
    pub fn on_missing(&self, present: usize) -> Result<String, String> {
        let (wanted, timeout) = (self.subscribers, self.timeout_s);
        if self.lockstep {
            return Err(format!(
                "{present} of {wanted} subscribers within {timeout} s (--wait-subscribers); a \
                 lockstep run needs them all: the slave, and the recorder if one runs"
            ));
        }
        Ok(format!(
            "{present} of {wanted} subscribers after {timeout} s; starting anyway"
        ))
    }

    /// With a second subscriber (the slave beside the recorder), the
    /// recorder's start gate also waits for the slave's publisher.
    pub fn awaits_slave_publisher(&self) -> bool {
        self.subscribers >= 2
    }
}

/// How long a lockstep master waits for a lagging recorder: half the peer
/// timeout, since a lockstep slave waits that whole timeout for the next
/// sample (both at 2000 ms, a starved recorder cost the run its slave).
pub fn recorder_wait_ns(peer_timeout_ms: u64) -> u64 {
    peer_timeout_ms * 1_000_000 / 2
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const NOW: u64 = 5_000 * MS + 123_456;

    #[test]
    fn missing_subscribers_stop_a_lockstep_start_and_only_warn_a_paced_one() {
        let policy = StartPolicy {
            lockstep: true,
            subscribers: 2,
            timeout_s: 10.0,
        };
        let refused = policy.on_missing(1).unwrap_err();
        assert!(
            refused.contains("1 of 2 subscribers within 10 s"),
            "{refused}"
        );
        let paced = StartPolicy {
            lockstep: false,
            ..policy
        };
        assert!(paced.on_missing(0).unwrap().ends_with("starting anyway"));
        assert!(policy.awaits_slave_publisher());
        assert!(
            !StartPolicy {
                subscribers: 1,
                ..policy
            }
            .awaits_slave_publisher()
        );
        assert_eq!(recorder_wait_ns(2000), 1_000_000_000);
    }

    fn core(lockstep: bool) -> MasterCore {
        MasterCore::new(&RunConfig::paper(), lockstep, NOW)
    }

    #[test]
    fn the_grid_starts_on_a_period_two_periods_ahead_and_never_drifts() {
        let grid = Grid::after(NOW, MS);
        assert_eq!(grid.start_ns % MS, 0);
        assert!(grid.start_ns >= NOW + 2 * MS && grid.start_ns < NOW + 3 * MS);
        assert_eq!(grid.deadline(1_000_000), grid.start_ns + 1_000_000 * MS);
        // 10 kHz: still at least 2 ms ahead, on a 100 µs multiple.
        let fast = Grid::after(NOW, 100_000);
        assert_eq!(fast.start_ns % 100_000, 0);
        assert!(fast.start_ns >= NOW + 2 * MS);
    }

    #[test]
    fn a_tick_later_than_one_period_is_an_overrun_and_every_lateness_is_recorded() {
        let mut c = core(false);
        let due = c.grid.deadline(0);
        c.woke(0, due + 30_000);
        c.woke(1, c.grid.deadline(1) + MS);
        assert_eq!(
            c.stats.counters.overruns, 0,
            "exactly one period late is not an overrun"
        );
        c.woke(2, c.grid.deadline(2) + MS + 1);
        assert_eq!(c.stats.counters.overruns, 1);
        assert_eq!(
            c.overruns.entries(),
            [Miss {
                master_seq: 2,
                master_publish_ns: c.grid.deadline(2),
                publish_ns: c.grid.deadline(2) + MS + 1,
            }]
        );
        // Early (a spin that ended before the deadline) counts as on time.
        c.woke(3, c.grid.deadline(3) - 5);
        assert_eq!(c.stats.latency.count(), 4);
        assert_eq!(c.stats.counters.overruns, 1);
    }

    #[test]
    fn lockstep_is_not_paced_and_counts_no_lateness() {
        let mut c = core(true);
        assert_eq!(c.deadline(5), None);
        c.woke(5, NOW + 10_000 * MS);
        assert_eq!((c.stats.latency.count(), c.stats.counters.overruns), (0, 0));
        assert!(c.sample(0, NOW, false).flags.contains(Flags::LOCKSTEP));
    }

    #[test]
    fn the_last_tick_or_a_stop_request_makes_the_sample_final() {
        let c = core(false);
        let last_tick = tandem::Config::default().timing.last_tick();
        assert!(!c.is_last(last_tick - 1, false));
        assert!(c.is_last(last_tick, false));
        assert!(
            c.is_last(7, true),
            "a stop request ends the run on this tick"
        );
        let sample = c.sample(last_tick, NOW, true);
        assert!(sample.flags.contains(Flags::FINAL));
        assert!(!c.sample(3, NOW, false).flags.contains(Flags::FINAL));
    }

    #[test]
    fn samples_follow_the_reference_master_and_name_their_stream() {
        let config = tandem::Config::default();
        let mut c = core(false);
        let mut reference = Master::new(&RunConfig::of_plant_file(config).unwrap());
        for k in 0..500 {
            let sample = c.sample(k, NOW, false);
            assert_eq!(sample.seq, k);
            assert_eq!(sample.t, reference.time());
            assert_eq!(sample.x(), &reference.state().as_slice()[..4]);
            assert_eq!(sample.model, ModelTag::of_config(&config));
            assert_eq!(sample.stream, c.grid.start_ns, "a restart is a new stream");
            assert_eq!(sample.scenario, config.scenario_id());
            c.published(sample.t);
            c.advance();
            reference.advance();
        }
        assert_eq!(c.stats.counters.cycles, 500);
        assert_eq!(c.tick(), 500);
    }

    #[test]
    fn a_model_s_samples_carry_its_states_inputs_and_tag() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/chua.toml");
        let run = RunConfig::load_or_paper(Some(&path)).unwrap();
        let mut c = MasterCore::new(&run, false, NOW);
        let mut reference = Master::new(&run);
        let mut crossed = 0;
        for k in 0..3000 {
            let sample = c.sample(k, NOW, false);
            assert_eq!(sample.x().len(), 3);
            assert_eq!(sample.u(), [0.0], "Chua's master is not driven");
            assert_eq!(sample.state, <[f64; 8]>::from(reference.state()));
            assert_eq!(sample.mode, reference.mode());
            assert_eq!(sample.model, ModelTag::of(run.model()));
            assert_eq!(sample.scenario, run.scenario_id());
            crossed += u32::from(sample.flags.contains(Flags::CROSSED));
            c.advance();
            reference.advance();
        }
        assert!(crossed > 0, "the double scroll crosses x1 = ±1");
        assert_ne!(run.scenario_id(), tandem::Config::default().scenario_id());
    }

    #[test]
    fn statistics_are_due_once_a_second_on_the_grid() {
        let mut c = core(false);
        let first = c.grid.start_ns + 1_000_000_000;
        assert!(!c.stats_due(first - 1));
        assert!(c.stats_due(first));
        assert!(!c.stats_due(first + 1), "not again at once");
        // Late by 1.5 s: one now, the next still a second after the last due.
        assert!(c.stats_due(first + 2_500 * MS));
        assert!(c.stats_due(first + 2_500 * MS), "the one it missed");
        assert!(!c.stats_due(first + 2_500 * MS));
    }

    #[test]
    fn a_lockstep_master_waits_for_a_recorder_2048_ticks_behind_until_it_gives_up() {
        let mut lag = RecorderLag::default();
        assert!(!lag.must_wait(2047));
        assert!(!lag.must_wait(2049), "checked every 64 ticks only");
        assert!(lag.must_wait(2048));
        lag.reported(100);
        assert!(!lag.caught_up(2148));
        assert!(lag.caught_up(2147));
        assert!(!lag.must_wait(2112));
        lag.reported(50);
        assert_eq!(lag.written, 100, "a stale report does not go back");
        lag.give_up();
        assert!(
            !lag.must_wait(64 * 1000),
            "a recorder let go is not waited for again"
        );
    }

    #[test]
    fn the_start_gate_opens_on_the_second_report() {
        let mut gate = StartGate::default();
        assert!(!gate.open());
        gate.report();
        assert!(
            !gate.open(),
            "the first may come from a drain that began before"
        );
        gate.report();
        assert!(gate.open());
    }
}
