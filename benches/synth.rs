//! Speed of the LMI solves: Theorem 4.1 (target ≤ 5 ms median) and the
//! certification of a fixed gain with its bisection (target ≤ 200 ms).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
use tandem::{Config, Gain, Plant};
use tandem_synth::{incremental, theorem};

fn solves(c: &mut Criterion) {
    let plant = Plant::new(Config::default().plant);
    let mut group = c.benchmark_group("synth");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(5));
    group.bench_function("theorem_solve_alpha_1e-4", |b| {
        b.iter(|| theorem::synthesize(black_box(&plant), 1e-4).unwrap())
    });
    group.bench_function("certify_paper_bisection", |b| {
        let k = Gain::from(tandem::gains::K_PAPER);
        b.iter(|| incremental::certified_decay_rate(black_box(&plant), &k).unwrap())
    });
    group.bench_function("incremental_maximize_decay_2000", |b| {
        b.iter(|| incremental::maximize_decay(black_box(&plant), 2000.0).unwrap())
    });
    group.finish();
}

criterion_group!(benches, solves);
criterion_main!(benches);
