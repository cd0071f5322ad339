//! How long before an expected event a loop stops sleeping and spins.
//!
//! A fixed spin window is a guess at the machine's wake-up lateness. The
//! adaptive policy measures that lateness on every sleep and spins for a
//! high quantile of the last few seconds of it (plus a margin, between a
//! floor and the period): short on a quiet machine, long under load. It
//! keeps its window in memory reserved at start, so the loop allocates
//! nothing.

use crate::clock::{monotonic_ns, sleep_until};

/// Lateness bins of 1 µs; later wake-ups count in the last bin (such a
/// wake-up already asks for the longest spin, the period).
const BINS: usize = 4096;
/// The spin is recomputed this often (in wake-ups): a scan of the bins
/// costs about a microsecond, so not every cycle.
const UPDATE_EVERY: u32 = 64;
/// Before this many wake-ups the window says too little: the spin stays at
/// its starting value.
const MIN_SAMPLES: usize = 256;

/// The fixed policy's spin when `--spin-us` is not given: this VM's
/// wake-ups land up to ~160 µs late at p99.
pub const FIXED_SPIN_NS: u64 = 300_000;

/// The wait policy of a loop process (`--wait`, `--spin-us`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WaitKind {
    /// Spin for a running high quantile of this machine's wake-up lateness.
    Adaptive,
    /// Spin for `--spin-us` before every expected event.
    Fixed,
}

impl std::fmt::Display for WaitKind {
    /// As the flag takes it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            WaitKind::Adaptive => "adaptive",
            WaitKind::Fixed => "fixed",
        })
    }
}

/// What the adaptive policy aims at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveParams {
    /// Share of wake-ups the spin should cover (0.9: all but 1 in 10).
    pub quantile: f64,
    pub margin_ns: u64,
    pub floor_ns: u64,
    /// Never more than this. Not the period: lateness from CPU contention
    /// grows with every spinning process, so a spin that followed it up
    /// would feed it (measured: master, slave and probe all climbed to the
    /// whole period, the recorder starved and wake-ups went 4.5 ms late at
    /// p99 on 2 vCPUs). Capped at the fixed policy's spin, adaptive never
    /// costs more CPU than fixed; capped at half the period, every cycle
    /// still sleeps and so still measures (a spin of the whole period never
    /// woke from a sleep again: at 10 kHz it stayed there, master and slave
    /// took 99 % of a CPU each and the recorder lost 86 % of the samples).
    pub ceiling_ns: u64,
    /// The spin until the window has enough samples.
    pub start_ns: u64,
    /// Wake-ups the quantile is taken over.
    pub window: usize,
}

impl AdaptiveParams {
    /// The defaults for a loop of `period_ns`: p90 over ~2 s (at least 2000
    /// wake-ups), +10 µs, at least 10 µs, at most the fixed policy's 300 µs
    /// (or half the period, if shorter), starting there. p90, not p99: measured
    /// side by side at 1 kHz (`benches/loop.rs`), p99 saved a tenth of the
    /// fixed spin's CPU, p90 more than half, with p50 latency within 1.25x.
    pub fn for_period(period_ns: u64) -> Self {
        let per_second = (1e9 / period_ns.max(1) as f64).ceil() as usize;
        Self {
            quantile: 0.9,
            margin_ns: 10_000,
            floor_ns: 10_000.min(period_ns / 4),
            ceiling_ns: FIXED_SPIN_NS.min(period_ns / 2),
            start_ns: FIXED_SPIN_NS.min(period_ns / 2),
            window: (2 * per_second).clamp(2_000, 200_000),
        }
    }
}

/// The wait flags as given (`--wait`, `--spin-us`, `--wait-quantile`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WaitChoice {
    pub wait: Option<WaitKind>,
    pub spin_us: Option<u64>,
    pub quantile: Option<f64>,
}

/// The spin to use before the next event, learned from wake-ups.
#[derive(Debug, Clone)]
pub enum Spin {
    Fixed(u64),
    Adaptive(AdaptiveSpin),
}

impl Spin {
    pub fn ns(&self) -> u64 {
        match self {
            Spin::Fixed(ns) => *ns,
            Spin::Adaptive(adaptive) => adaptive.spin_ns(),
        }
    }

    /// A sleep meant to end at `asked_ns` ended at `woke_ns`.
    pub fn woke(&mut self, asked_ns: u64, woke_ns: u64) {
        if let Spin::Adaptive(adaptive) = self {
            adaptive.record(woke_ns.saturating_sub(asked_ns));
        }
    }

    /// Sleeps until the spin before `deadline_ns`, learns how late that
    /// sleep ended, and spins to the deadline; returns the time then.
    pub fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        self.sleep_until(deadline_ns.saturating_sub(self.ns()));
        loop {
            let now = monotonic_ns();
            if now >= deadline_ns {
                return now;
            }
            std::hint::spin_loop();
        }
    }

    /// Sleeps until `wake_ns` (if still ahead) and learns how late it woke.
    pub fn sleep_until(&mut self, wake_ns: u64) {
        if monotonic_ns() < wake_ns {
            sleep_until(wake_ns);
            self.woke(wake_ns, monotonic_ns());
        }
    }

    /// The policy the flags ask for: `--spin-us` alone means fixed, as it
    /// always did; no flag means adaptive.
    pub fn from_flags(flags: WaitChoice, period_ns: u64) -> Result<Self, String> {
        let fixed = matches!(flags.wait, Some(WaitKind::Fixed)) || flags.spin_us.is_some();
        if fixed && flags.quantile.is_some() {
            return Err("--wait-quantile belongs to --wait adaptive, not the fixed spin".into());
        }
        match (flags.wait, flags.spin_us) {
            (Some(WaitKind::Adaptive), Some(_)) => {
                Err("--spin-us sets the fixed policy's spin: drop it, or say --wait fixed".into())
            }
            (None | Some(WaitKind::Adaptive), None) => {
                let mut params = AdaptiveParams::for_period(period_ns);
                params.quantile = flags.quantile.unwrap_or(params.quantile);
                Ok(Spin::Adaptive(AdaptiveSpin::new(params)))
            }
            (None | Some(WaitKind::Fixed), Some(us)) => Ok(Spin::Fixed(us * 1000)),
            (Some(WaitKind::Fixed), None) => Ok(Spin::Fixed(FIXED_SPIN_NS)),
        }
    }

    /// For the report: "adaptive (now 74 µs)" or "fixed 300 µs".
    pub fn describe(&self) -> String {
        match self {
            Spin::Fixed(ns) => format!("fixed spin {} µs", ns / 1000),
            Spin::Adaptive(a) => format!(
                "adaptive spin (p{} of wake-up lateness + {} µs; now {} µs)",
                a.params.quantile * 100.0,
                a.params.margin_ns / 1000,
                a.spin_ns() / 1000
            ),
        }
    }
}

/// A sliding window of wake-up lateness as a histogram, and the spin it
/// implies.
#[derive(Debug, Clone)]
pub struct AdaptiveSpin {
    params: AdaptiveParams,
    /// The window's bins in arrival order, to forget the oldest.
    ring: Vec<u16>,
    next: usize,
    counts: Vec<u32>,
    since_update: u32,
    spin_ns: u64,
}

impl AdaptiveSpin {
    pub fn new(params: AdaptiveParams) -> Self {
        Self {
            params,
            ring: Vec::with_capacity(params.window.max(1)),
            next: 0,
            counts: vec![0; BINS],
            since_update: 0,
            spin_ns: params.start_ns,
        }
    }

    pub fn spin_ns(&self) -> u64 {
        self.spin_ns
    }

    pub fn record(&mut self, lateness_ns: u64) {
        let bin = (lateness_ns / 1000).min(BINS as u64 - 1) as u16;
        if self.ring.len() < self.ring.capacity() {
            self.ring.push(bin);
        } else {
            let oldest = std::mem::replace(&mut self.ring[self.next], bin);
            self.counts[oldest as usize] -= 1;
            self.next = (self.next + 1) % self.ring.len();
        }
        self.counts[bin as usize] += 1;
        self.since_update += 1;
        if self.since_update >= UPDATE_EVERY && self.ring.len() >= MIN_SAMPLES {
            self.since_update = 0;
            self.spin_ns = self.spin_for(self.quantile_ns());
        }
    }

    /// The upper edge of the bin holding the window's quantile.
    fn quantile_ns(&self) -> u64 {
        let rank = (self.params.quantile * self.ring.len() as f64).ceil() as u64;
        let mut seen = 0u64;
        for (bin, count) in self.counts.iter().enumerate() {
            seen += u64::from(*count);
            if seen >= rank.max(1) {
                return (bin as u64 + 1) * 1000;
            }
        }
        BINS as u64 * 1000
    }

    fn spin_for(&self, lateness_ns: u64) -> u64 {
        (lateness_ns + self.params.margin_ns)
            .max(self.params.floor_ns)
            .min(self.params.ceiling_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 kHz loop covering p99, where the tails below are easy to read.
    fn one_ms() -> AdaptiveSpin {
        AdaptiveSpin::new(AdaptiveParams {
            quantile: 0.99,
            ..AdaptiveParams::for_period(1_000_000)
        })
    }

    #[test]
    fn the_default_p90_leaves_a_5_percent_tail_and_covers_a_20_percent_one() {
        let default = || AdaptiveSpin::new(AdaptiveParams::for_period(1_000_000));
        let (mut rare, mut common) = (default(), default());
        for i in 0..2000u64 {
            rare.record(if i % 20 == 0 { 150_000 } else { 20_000 });
            common.record(if i % 5 == 0 { 150_000 } else { 20_000 });
        }
        assert_eq!(
            rare.spin_ns(),
            31_000,
            "1 in 20 at 150 µs: not worth spinning for"
        );
        assert_eq!(common.spin_ns(), 161_000, "1 in 5 at 150 µs: covered");
    }

    #[test]
    fn the_flags_choose_the_policy() {
        let period = 1_000_000;
        let flags = |wait, spin_us, quantile| WaitChoice {
            wait,
            spin_us,
            quantile,
        };
        let adaptive = Spin::from_flags(flags(None, None, None), period).unwrap();
        let default = AdaptiveParams::for_period(period).quantile;
        assert!(matches!(adaptive, Spin::Adaptive(ref a) if a.params.quantile == default));
        let p99 = Spin::from_flags(flags(None, None, Some(0.99)), period).unwrap();
        assert!(matches!(p99, Spin::Adaptive(ref a) if a.params.quantile == 0.99));
        let spin = Spin::from_flags(flags(None, Some(150), None), period).unwrap();
        assert_eq!(spin.ns(), 150_000);
        let fixed = Spin::from_flags(flags(Some(WaitKind::Fixed), None, None), period).unwrap();
        assert_eq!(fixed.ns(), FIXED_SPIN_NS);
        let adaptive = Some(WaitKind::Adaptive);
        let err = Spin::from_flags(flags(adaptive, Some(1), None), period).unwrap_err();
        assert!(err.contains("--spin-us"), "{err}");
        let err = Spin::from_flags(flags(None, Some(100), Some(0.9)), period).unwrap_err();
        assert!(err.contains("--wait-quantile"), "{err}");
    }

    #[test]
    fn it_starts_at_the_fixed_policys_spin() {
        assert_eq!(one_ms().spin_ns(), 300_000);
    }

    #[test]
    fn a_quiet_machine_gets_a_short_spin() {
        let mut spin = one_ms();
        for i in 0..3000 {
            spin.record(20_000 + (i % 10) * 1000);
        }
        // p99 of 20..29 µs is 29 µs (bin edge 30 µs), + 10 µs margin.
        assert_eq!(spin.spin_ns(), 40_000);
    }

    #[test]
    fn a_loaded_machine_gets_a_longer_one_and_then_forgets_it() {
        let mut spin = one_ms();
        for i in 0..2000u64 {
            spin.record(if i % 20 == 0 { 400_000 } else { 20_000 });
        }
        let mut moderate = one_ms();
        for i in 0..2000u64 {
            moderate.record(if i % 20 == 0 { 150_000 } else { 20_000 });
        }
        assert_eq!(moderate.spin_ns(), 161_000, "5 % of wake-ups at 150 µs");
        assert_eq!(
            spin.spin_ns(),
            FIXED_SPIN_NS,
            "5 % of wake-ups at 400 µs: capped"
        );
        for _ in 0..2000 {
            spin.record(20_000);
        }
        assert_eq!(spin.spin_ns(), 31_000, "the window slid past the load");
    }

    #[test]
    fn the_spin_stays_between_the_floor_and_half_the_period() {
        let mut spin = one_ms();
        for _ in 0..3000 {
            spin.record(0);
        }
        assert_eq!(spin.spin_ns(), 11_000, "1 µs bin edge + margin");
        for _ in 0..3000 {
            spin.record(50_000_000);
        }
        assert_eq!(spin.spin_ns(), FIXED_SPIN_NS, "never past the fixed spin");
        let mut ten_khz = AdaptiveSpin::new(AdaptiveParams::for_period(100_000));
        assert_eq!(ten_khz.spin_ns(), 50_000, "it starts below a short period");
        for _ in 0..3000 {
            ten_khz.record(50_000_000);
        }
        assert_eq!(ten_khz.spin_ns(), 50_000, "nor past half a short period");
        let mut fast = AdaptiveSpin::new(AdaptiveParams {
            margin_ns: 0,
            ..AdaptiveParams::for_period(1_000_000)
        });
        for _ in 0..3000 {
            fast.record(0);
        }
        assert_eq!(fast.spin_ns(), 10_000, "the floor");
    }

    #[test]
    fn a_10_khz_loop_keeps_sleeping_and_so_keeps_measuring() {
        let period = 100_000;
        let mut spin = Spin::Adaptive(AdaptiveSpin::new(AdaptiveParams::for_period(period)));
        let mut deadline = monotonic_ns() + period;
        for _ in 0..1000 {
            spin.wait_until(deadline);
            deadline += period;
        }
        let Spin::Adaptive(adaptive) = spin else {
            unreachable!()
        };
        // A spin of the whole period would leave the window empty.
        assert!(adaptive.ring.len() >= 100, "{} sleeps", adaptive.ring.len());
    }

    #[test]
    fn the_window_never_grows_past_what_new_reserved() {
        // (The loops' counting allocator proves no allocation end to end.)
        let mut spin = one_ms();
        let reserved = spin.ring.as_ptr();
        for i in 0..10_000 {
            spin.record(i * 7919 % 2_000_000);
        }
        assert_eq!(spin.ring.len(), spin.params.window);
        assert_eq!(spin.ring.as_ptr(), reserved, "not reallocated");
    }
}
