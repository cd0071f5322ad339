//! A global allocator that counts, so "the loop allocates nothing" is a
//! number in the stats, not a claim of review. Master and slave install it;
//! the soak gates on the count taken across their loops.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
/// Allocations made inside iceoryx2's calls (see [`in_transport`]).
static TRANSPORT_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

/// The system allocator, counting every allocation and reallocation.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations so far in this process (0 where the allocator is not installed).
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Allocations inside iceoryx2's calls so far.
pub fn transport_allocations() -> u64 {
    TRANSPORT_ALLOCATIONS.load(Ordering::Relaxed)
}

/// Runs `f` (an iceoryx2 call) and books its allocations to the transport:
/// iceoryx2 0.10's `loan_uninit` allocates one small `Rc` per sample, and a
/// receive or notify that meets a new peer port allocates to connect to it;
/// no caller can avoid either. Kept apart so our own code's count stays
/// exactly zero, and the soak checks the transport's stays at one per
/// published sample (no port is new after warm-up there).
/// Exact for a single-threaded loop, which master and slave are.
pub fn in_transport<T>(f: impl FnOnce() -> T) -> T {
    let before = allocations();
    let result = f();
    TRANSPORT_ALLOCATIONS.fetch_add(allocations() - before, Ordering::Relaxed);
    result
}

/// Minor plus major page faults of this process so far (`getrusage`).
pub fn page_faults() -> u64 {
    // SAFETY: a zeroed rusage is a valid out-parameter.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    (usage.ru_minflt + usage.ru_majflt) as u64
}

/// Cycles before the loop counts as warm: two seconds, so that the first
/// once-a-second statistics sample (its first loan touched two fresh pages
/// of the stats publisher at tick 1000 in a soak here) and a second of
/// ordinary cycles are behind it.
pub fn warm_cycles(rate_hz: f64) -> u64 {
    (2.0 * rate_hz).ceil() as u64
}

/// Allocations and page faults across a stretch of the loop: marked once the
/// loop is warm, read at its end.
#[derive(Debug, Clone, Default)]
pub struct LoopResources {
    warm: Option<Marks>,
    faults_seen: u64,
    /// CLOCK_MONOTONIC times at which a cycle saw new page faults, so the
    /// soak can lay them beside the probe's stalls (preallocated).
    fault_times_ns: Vec<u64>,
}

/// Page-fault times kept per run; later ones are only counted.
const MAX_FAULT_TIMES: usize = 256;

#[derive(Debug, Clone, Copy)]
struct Marks {
    allocations: u64,
    transport_allocations: u64,
    page_faults: u64,
}

impl Marks {
    fn now() -> Self {
        Self {
            allocations: allocations(),
            transport_allocations: transport_allocations(),
            page_faults: page_faults(),
        }
    }
}

/// What the loop used after warm-up.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LoopUsage {
    /// Our own code's allocations (the transport's excluded).
    pub allocations: u64,
    /// Allocations inside iceoryx2's calls (loans, new connections).
    pub transport_allocations: u64,
    pub page_faults: u64,
    /// When cycles saw new page faults (CLOCK_MONOTONIC ns).
    pub page_fault_times_ns: Vec<u64>,
}

impl LoopResources {
    /// Marks the start of the measured stretch (once; later calls are no-ops).
    pub fn mark_warm(&mut self) {
        if self.warm.is_none() {
            // Allocated before the marks, so it is not counted as the loop's.
            self.fault_times_ns = Vec::with_capacity(MAX_FAULT_TIMES);
            let marks = Marks::now();
            self.faults_seen = marks.page_faults;
            self.warm = Some(marks);
        }
    }

    /// After each warm cycle: notes when new page faults appeared (one
    /// getrusage call, no allocation).
    pub fn check_faults(&mut self, now_ns: u64) {
        if self.warm.is_none() {
            return;
        }
        let faults = page_faults();
        if faults > self.faults_seen {
            self.faults_seen = faults;
            if self.fault_times_ns.len() < self.fault_times_ns.capacity() {
                self.fault_times_ns.push(now_ns);
            }
        }
    }

    /// When cycles saw new page faults (CLOCK_MONOTONIC ns).
    pub fn fault_times_ns(&self) -> &[u64] {
        &self.fault_times_ns
    }

    /// Usage since [`LoopResources::mark_warm`] (zero if never warm).
    pub fn usage(&self) -> LoopUsage {
        let Some(warm) = self.warm else {
            return LoopUsage::default();
        };
        let now = Marks::now();
        let transport = now.transport_allocations - warm.transport_allocations;
        LoopUsage {
            allocations: now.allocations - warm.allocations - transport,
            transport_allocations: transport,
            page_faults: now.page_faults - warm.page_faults,
            page_fault_times_ns: self.fault_times_ns.clone(),
        }
    }
}

/// Touches `bytes` of stack now, so a deep call later in the loop (a
/// crossing located by Newton steps) does not fault a new stack page in.
#[inline(never)]
pub fn prefault_stack() {
    const BYTES: usize = 256 * 1024;
    let mut block = [0u8; BYTES];
    for i in (0..BYTES).step_by(4096) {
        // SAFETY: in bounds; volatile so the writes are not optimised away.
        unsafe { std::ptr::write_volatile(block.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&block);
}
