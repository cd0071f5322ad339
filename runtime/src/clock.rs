//! CLOCK_MONOTONIC time, absolute-deadline sleeps and process CPU time: the
//! loop is paced by absolute deadlines so that it never drifts.

/// Nanoseconds on CLOCK_MONOTONIC, shared by every process on the machine.
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CPU time this process has used (user + system), in nanoseconds.
pub fn process_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; these clocks always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute, so a late
/// wake-up never shifts the following deadlines).
pub fn sleep_until(deadline_ns: u64) {
    let ts = timespec(deadline_ns);
    // EINTR only shortens the sleep; the callers re-check the clock.
    // SAFETY: `ts` is valid for the call; a null remainder is allowed with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// Nanoseconds as a `timespec` (absolute or relative, as the call takes it).
pub fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// Asks the kernel for 1 ns timer slack (the default 50 µs would show up
/// as jitter on every sleep).
pub fn tighten_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes a plain integer and affects only this thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
}

/// The period of a loop at `rate_hz`, to the nearest nanosecond: master,
/// slave, probe and soak put their deadlines on this one value.
pub fn period_ns(rate_hz: f64) -> u64 {
    (1e9 / rate_hz).round() as u64
}

/// CPU time as a share of wall time (%), 0 before any wall time passed.
pub fn cpu_percent(cpu_ns: u64, wall_ns: u64) -> f64 {
    if wall_ns == 0 {
        0.0
    } else {
        100.0 * cpu_ns as f64 / wall_ns as f64
    }
}

/// Something done once a period on one clock, such as the statistics once
/// a second: the next time is a period after the last one due, not after
/// `now`, so a late check does not shift the ones after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Every {
    next_ns: u64,
    period_ns: u64,
}

impl Every {
    /// Once a second, first at `start_ns` + 1 s.
    pub fn second_after(start_ns: u64) -> Self {
        Self {
            next_ns: start_ns + 1_000_000_000,
            period_ns: 1_000_000_000,
        }
    }

    /// Whether it is due at `now_ns`; when it is, the next is a period on.
    pub fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns += self.period_ns;
        true
    }
}

/// The first multiple of `period_ns` at or after `ns`: loops and the probe
/// put their deadlines on one grid of CLOCK_MONOTONIC, so a probe offset by
/// half a period really waits between the loop's deadlines.
pub fn align_up(ns: u64, period_ns: u64) -> u64 {
    ns.div_ceil(period_ns.max(1)) * period_ns.max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_period_is_rounded_to_the_nanosecond_and_cpu_share_is_zero_before_time() {
        assert_eq!(period_ns(1000.0), 1_000_000);
        assert_eq!(period_ns(3000.0), 333_333);
        assert_eq!(period_ns(7.0), 142_857_143);
        assert_eq!(cpu_percent(5, 0), 0.0);
        assert_eq!(cpu_percent(25, 100), 25.0);
    }

    #[test]
    fn once_a_second_is_due_on_its_own_grid_whatever_the_checks_lateness() {
        let mut stats = Every::second_after(5_000);
        assert!(!stats.due(5_000));
        assert!(!stats.due(1_000_004_999));
        assert!(stats.due(1_000_005_000));
        assert!(!stats.due(1_000_005_001), "once for that second");
        // Checked late: due once, and the next stays on the grid.
        assert!(stats.due(2_700_000_000));
        assert!(!stats.due(3_000_004_999));
        assert!(stats.due(3_000_005_000));
    }
}
