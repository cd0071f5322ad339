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

/// The first multiple of `period_ns` at or after `ns`: loops and the probe
/// put their deadlines on one grid of CLOCK_MONOTONIC, so a probe offset by
/// half a period really waits between the loop's deadlines.
pub fn align_up(ns: u64, period_ns: u64) -> u64 {
    ns.div_ceil(period_ns.max(1)) * period_ns.max(1)
}
