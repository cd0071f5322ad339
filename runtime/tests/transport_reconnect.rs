//! Where iceoryx2 allocates when a peer comes back: a bridge restarted
//! mid-run is a new publisher of the master's samples and a new listener
//! of the slave's events. The slave's own code must still count zero; what
//! iceoryx2 allocates to connect the new port is booked to the transport.
//! One test in this binary, so no other test's thread allocates meanwhile.

use tandem_runtime::alloc_count::{CountingAllocator, allocations, transport_allocations};
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wire::{MasterSample, RunId};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Own (non-transport) allocations made by `f`.
fn own_allocations(f: impl FnOnce()) -> u64 {
    let (all, booked) = (allocations(), transport_allocations());
    f();
    (allocations() - all) - (transport_allocations() - booked)
}

#[test]
fn a_restarted_peer_costs_the_slave_no_allocation_of_its_own() {
    let run = RunId::new(&format!("reconnect-{}", std::process::id())).unwrap();
    let slave_side = Transport::open(&run, "slave-like").unwrap();
    let samples = transport::subscriber(&slave_side.master_service().unwrap(), 64).unwrap();
    let events = transport::listener(&slave_side.master_event().unwrap()).unwrap();
    let notifier = transport::notifier(&slave_side.slave_event().unwrap()).unwrap();

    for generation in 0..3u64 {
        // The bridge: its own node, a publisher of master samples and a
        // listener of the slave's events, as tandem-bridge opens them.
        let bridge = Transport::open(&run, &format!("bridge-like-{generation}")).unwrap();
        let publisher = transport::publisher(&bridge.master_service().unwrap()).unwrap();
        let bridge_events = transport::listener(&bridge.slave_event().unwrap()).unwrap();
        for seq in 0..5 {
            let sample = MasterSample {
                seq: generation * 100 + seq,
                ..MasterSample::default()
            };
            transport::publish(&publisher, sample).unwrap();
            let own = own_allocations(|| {
                let got = transport::take(&samples).unwrap();
                assert_eq!(got.map(|s| s.seq), Some(sample.seq));
                let _ = transport::take(&samples).unwrap();
                transport::notify(&notifier);
                transport::wait_for_event(&events, 0);
            });
            assert_eq!(own, 0, "generation {generation}, sample {seq}");
        }
        drop(bridge_events);
        drop(publisher);
        drop(bridge);
    }
}
