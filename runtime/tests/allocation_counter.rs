//! The counting allocator sees an allocation made on purpose, and none
//! where nothing allocates: the loop's zero is a measurement. One test in
//! this binary, so no other test's thread allocates meanwhile.

use tandem_runtime::alloc_count::{CountingAllocator, LoopResources, allocations};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn the_counter_sees_a_deliberate_allocation_and_none_from_the_hot_path() {
    let mut resources = LoopResources::default();
    resources.mark_warm();
    let before = allocations();
    let boxed = std::hint::black_box(Box::new([7u8; 64]));
    assert_eq!(allocations(), before + 1, "the Box was counted");
    drop(boxed);
    assert_eq!(resources.usage().allocations, 1);

    let mut histogram = tandem_runtime::stats::LatencyHistogram::new();
    let before = allocations();
    for ns in [1, 1_000, 1_000_000, 60_000_000_000, u64::MAX] {
        histogram.record(ns);
    }
    std::hint::black_box(histogram.summary());
    assert_eq!(
        allocations(),
        before,
        "recording a latency and summing the distribution up allocate nothing"
    );
}
