//! Real-time knobs: SCHED_FIFO priority and CPU affinity (off by default)
//! and mlockall (on by default: it needs no flag where it is allowed). Each one that the system refuses falls back with a
//! warning (a container or an unprivileged user often may not), never an
//! error: the loop still runs, only with less isolation.

/// What to ask of the kernel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::Args)]
pub struct RealtimeArgs {
    /// Run the loop thread under SCHED_FIFO with this priority (1-99).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Pin the process to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Do not lock memory. By default all current and future memory is
    /// locked (mlockall), so the loop takes no page faults (the soak counts
    /// them); without CAP_IPC_LOCK or an unlimited RLIMIT_MEMLOCK it is not
    /// tried (past the limit every later mapping would fail), and the loop
    /// runs on with a warning.
    #[arg(long)]
    pub no_mlockall: bool,
    /// Hold /dev/cpu_dma_latency at 0 for the process's life: idle CPUs stay
    /// out of deep idle states (with the `haltpoll` driver, idle vCPUs keep
    /// polling instead of exiting to the host). Needs root.
    #[arg(long)]
    pub hold_cpu_dma_latency: bool,
}

/// The open /dev/cpu_dma_latency: the request holds while it is open.
static DMA_LATENCY: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Asks the kernel for zero wake-up latency from idle (PM QoS) until exit.
pub fn hold_cpu_dma_latency() -> Result<(), String> {
    use std::io::Write;
    if DMA_LATENCY.get().is_some() {
        return Ok(());
    }
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .map_err(|e| format!("holding /dev/cpu_dma_latency at 0 refused ({e})"))?;
    file.write_all(&0i32.to_ne_bytes())
        .map_err(|e| format!("writing /dev/cpu_dma_latency failed ({e})"))?;
    let _ = DMA_LATENCY.set(file);
    Ok(())
}

/// How much memory this process may lock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MemoryLockLimit {
    Unlimited,
    Bytes(u64),
}

/// RLIMIT_MEMLOCK, or unlimited with CAP_IPC_LOCK (root has it). The soft
/// limit is raised to the hard one first.
pub fn memory_lock_limit() -> MemoryLockLimit {
    if has_ipc_lock_capability() {
        return MemoryLockLimit::Unlimited;
    }
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit and setrlimit on a valid struct.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) != 0 {
            return MemoryLockLimit::Bytes(0);
        }
        if limit.rlim_cur < limit.rlim_max {
            let raised = libc::rlimit {
                rlim_cur: limit.rlim_max,
                rlim_max: limit.rlim_max,
            };
            if libc::setrlimit(libc::RLIMIT_MEMLOCK, &raised) == 0 {
                limit = raised;
            }
        }
    }
    if limit.rlim_cur == libc::RLIM_INFINITY {
        MemoryLockLimit::Unlimited
    } else {
        MemoryLockLimit::Bytes(limit.rlim_cur)
    }
}

/// CAP_IPC_LOCK (bit 14) in this process's effective capabilities.
fn has_ipc_lock_capability() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| {
            let hex = status.lines().find_map(|l| l.strip_prefix("CapEff:"))?;
            u64::from_str_radix(hex.trim(), 16).ok()
        })
        .is_some_and(|caps| caps & (1 << 14) != 0)
}

/// Applies the requested knobs; returns one warning per knob that was refused.
pub fn apply(program: &str, args: &RealtimeArgs) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(priority) = args.rt_priority {
        let param = libc::sched_param {
            sched_priority: i32::from(priority),
        };
        // SAFETY: pid 0 is this thread's process; `param` is valid for the call.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            warnings.push(format!(
                "SCHED_FIFO priority {priority} refused ({}); running under the normal scheduler",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(cpu) = args.cpu {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET stays in bounds for cpu < CPU_SETSIZE.
        let refused = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if cpu >= libc::CPU_SETSIZE as usize {
                true
            } else {
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0
            }
        };
        if refused {
            warnings.push(format!(
                "pinning to CPU {cpu} refused ({}); running unpinned",
                std::io::Error::last_os_error()
            ));
        }
    }
    if !args.no_mlockall {
        match memory_lock_limit() {
            MemoryLockLimit::Unlimited => {
                // SAFETY: mlockall takes flags only.
                if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                    warnings.push(format!(
                        "mlockall refused ({}); memory may page",
                        std::io::Error::last_os_error()
                    ));
                }
            }
            MemoryLockLimit::Bytes(limit) => warnings.push(format!(
                "memory not locked: RLIMIT_MEMLOCK is {} KiB (ulimit -l), less than the \
                 shared memory a loop process maps (11-15 MiB), and under mlockall's \
                 MCL_FUTURE every mapping past it fails; memory may page (to lock it: \
                 ulimit -l unlimited, or run as root)",
                limit / 1024
            )),
        }
    }
    if args.hold_cpu_dma_latency
        && let Err(warning) = hold_cpu_dma_latency()
    {
        warnings.push(warning);
    }
    for warning in &warnings {
        eprintln!("{program}: warning: {warning}");
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_requested_changes_nothing() {
        let args = RealtimeArgs {
            no_mlockall: true,
            ..RealtimeArgs::default()
        };
        assert!(apply("test", &args).is_empty());
    }

    #[test]
    fn an_impossible_cpu_falls_back_with_a_warning() {
        let args = RealtimeArgs {
            cpu: Some(100_000),
            no_mlockall: true,
            ..RealtimeArgs::default()
        };
        let warnings = apply("test", &args);
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("CPU 100000"));
    }
}
