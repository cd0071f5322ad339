//! Speed of the plant step and of the whole reference simulation.
//! Targets: a full 20 s run at 1 kHz in ≤ 5 ms.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tandem::integrate::Integrator;
use tandem::{Config, Gain, Plant, PlantParams, Simulation, State};

fn plant_step(c: &mut Criterion) {
    let params = PlantParams::PAPER;
    let integrator = Integrator::new(Plant::new(params), 1e-3);
    c.bench_function("plant_step/no_crossing", |b| {
        let start = State::new(0.5, 0.1, 0.4, 0.2);
        b.iter(|| {
            let mut s = black_box(start);
            integrator.step(&mut s, black_box(0.7));
            s
        })
    });
    c.bench_function("plant_step/one_crossing", |b| {
        let start = State::new(0.2, 0.05, params.d2 - 5e-6, 0.01);
        b.iter(|| {
            let mut s = black_box(start);
            integrator.step(&mut s, black_box(0.7));
            s
        })
    });
}

fn full_simulation(c: &mut Criterion) {
    let config = Config::default();
    let gain = Gain::from(tandem::gains::K_PAPER);
    c.bench_function("simulation/paper_20s_1khz", |b| {
        b.iter(|| {
            Simulation::new(black_box(&config), gain)
                .map(|tick| tick.error().norm())
                .last()
        })
    });
}

criterion_group!(benches, plant_step, full_simulation);
criterion_main!(benches);
