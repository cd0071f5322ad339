//! The paper's run as the loop makes it (the reference loop, bit for bit
//! what master and slave publish), with latencies that vary as a real
//! run's do (a fixed-seed draw, 5-45 µs): trajectories and latencies are
//! what zstd meets in a recording, where a made-up smooth curve would
//! compress better than any real run. Shared by the recorder and replay
//! benches.

use tandem::loop_sim::LoopSimulation;
use tandem::run_config::RunConfig;
use tandem_runtime::wire::{Flags, MasterSample, ModelTag, SlaveSample, padded};

/// Each tick of `run` under the paper's K, as master and slave publish it.
#[allow(
    dead_code,
    reason = "each bench includes this file; one uses the held form only"
)]
pub fn samples(run: &RunConfig) -> impl Iterator<Item = (MasterSample, SlaveSample)> + use<> {
    samples_held(run, Vec::new())
}

/// The same with the answers of the ticks `held` late and held
/// (`--late-input hold`): the plant kept its previous input.
pub fn samples_held(
    run: &RunConfig,
    held: Vec<u64>,
) -> impl Iterator<Item = (MasterSample, SlaveSample)> + use<> {
    let gain = nalgebra::DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER);
    let model = ModelTag::of(run.model());
    let scenario = run.scenario_id();
    let mut draw = 0x2545_f491_4f6c_dd1du64;
    let mut jitter_ns = move || {
        draw ^= draw << 13;
        draw ^= draw >> 7;
        draw ^= draw << 17;
        5_000 + draw % 40_000
    };
    let simulation = LoopSimulation::replaying_held(run, &gain, held.clone());
    let flags_of = move |k: u64| match held.binary_search(&k) {
        Ok(_) => Flags::HELD,
        Err(_) => Flags::empty(),
    };
    simulation.map(move |tick| {
        let publish_ns = 1_000_000 * tick.k;
        let receive_ns = publish_ns + jitter_ns();
        let master = MasterSample {
            seq: tick.k,
            t: tick.t,
            publish_ns,
            scenario,
            stream: 1,
            model,
            state: padded(tick.x.as_slice()),
            input: padded(tick.u.as_slice()),
            mode: tick.mode_x,
            flags: Flags::empty(),
        };
        let slave = SlaveSample {
            seq: tick.k,
            master_seq: tick.k,
            t: tick.t,
            master_publish_ns: publish_ns,
            receive_ns,
            publish_ns: receive_ns + jitter_ns() / 8,
            model,
            state: padded(tick.y.as_slice()),
            input: padded(tick.v.as_slice()),
            error: padded(tick.error().as_slice()),
            mode: tick.mode_y,
            flags: flags_of(tick.k),
        };
        (master, slave)
    })
}
