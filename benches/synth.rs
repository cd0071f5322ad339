//! Speed of the LMI solves: Theorem 4.1 (target ≤ 5 ms median), the
//! certification of a fixed gain with its bisection (target ≤ 200 ms), and
//! the held-input certificates of the four gains for N up to 200 (target
//! ≤ 5 s; one thread here, `tandem-synth robustness` uses every CPU).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
use tandem::{Config, Gain, Plant};
use tandem_synth::{incremental, sampled, theorem};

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

fn loop_certificates(c: &mut Criterion) {
    let plant = Plant::new(Config::default().plant);
    let theorem_k = theorem::synthesize(&plant, 1e-4)
        .unwrap()
        .point
        .gain()
        .unwrap();
    let incremental_k = incremental::maximize_decay(&plant, 1865.0)
        .unwrap()
        .unwrap()
        .k;
    let gains = [
        Gain::from(tandem::gains::K_PAPER),
        Gain::from(tandem::gains::K_COMPARISON),
        theorem_k,
        incremental_k,
    ];
    let held = [0, 1, 2, 5, 10, 20, 50, 100, 200];
    let mut group = c.benchmark_group("loop_certificates");
    group.sample_size(10);
    group.bench_function("four_gains_held_0_to_200", |b| {
        b.iter(|| {
            for k in &gains {
                sampled::held_curve(black_box(&plant), k, 1e-3, &held).unwrap();
            }
        })
    });
    group.bench_function("paper_sampled_rate_1khz", |b| {
        b.iter(|| sampled::sampled_decay_rate(black_box(&plant), &gains[0], 1e-3).unwrap())
    });
    group.finish();
}

criterion_group!(benches, solves, loop_certificates);
criterion_main!(benches);
