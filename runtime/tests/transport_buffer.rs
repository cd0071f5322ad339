//! The slave's subscriber keeps what it was promised: a burst of master
//! samples within its buffer arrives whole and in order.

use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wire::{MasterSample, RunId};

#[test]
fn a_burst_within_the_subscriber_buffer_arrives_whole() {
    let run = RunId::new(&format!("burst-{}", std::process::id())).unwrap();
    let transport = Transport::open(&run, "burst-test").unwrap();
    let service = transport.master_service().unwrap();
    let recorder_like = transport::subscriber(&service, 10_240).unwrap();
    let slave_like = transport::subscriber(&service, 100).unwrap();
    let publisher = transport::publisher(&service).unwrap();
    for burst in [5usize, 20, 60, 99] {
        for seq in 0..burst as u64 {
            let sample = MasterSample {
                seq,
                ..MasterSample::default()
            };
            transport::publish(&publisher, sample).unwrap();
        }
        let mut got = Vec::new();
        while let Some(s) = transport::take(&slave_like).unwrap() {
            got.push(s.seq);
        }
        assert_eq!(
            got,
            (0..burst as u64).collect::<Vec<_>>(),
            "burst of {burst}"
        );
        while transport::take(&recorder_like).unwrap().is_some() {}
    }
}
