//! Speed of the LMI solves: Theorem 4.1 (target ≤ 5 ms median), the
//! certification of a fixed gain with its bisection (target ≤ 200 ms), and
//! the held-input certificates of the four gains for N up to 200 (target
//! ≤ 5 s; one thread here, `tandem-synth robustness` uses every CPU).
//! All on the model code every object runs through: the paper's object is
//! the built-in `models/paper.toml`; beside it Theorem 4.1 for Chua's
//! circuit (9 mode pairs, target < 1 s) and at the mode limit
//! (`models/thin-cells.toml`, 576 mode pairs).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Duration;
use tandem::model_config::PAPER_MODEL;
use tandem::pwa::PwaModel;
use tandem_synth::progress::Progress;
use tandem_synth::{incremental, pwa_theorem, sampled};

fn row(k: [f64; 4]) -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 4, &k)
}

fn solves(c: &mut Criterion) {
    let plant = PwaModel::parse(PAPER_MODEL).unwrap();
    let mut group = c.benchmark_group("synth");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(5));
    group.bench_function("theorem_solve_alpha_1e-4", |b| {
        b.iter(|| pwa_theorem::synthesize(black_box(&plant), 1e-4, &Progress::silent()).unwrap())
    });
    group.bench_function("certify_paper_bisection", |b| {
        let k = row(tandem::gains::K_PAPER);
        b.iter(|| incremental::certified_decay_rate(black_box(&plant), &k).unwrap())
    });
    group.bench_function("incremental_maximize_decay_2000", |b| {
        b.iter(|| incremental::maximize_decay(black_box(&plant), 2000.0).unwrap())
    });
    let chua = PwaModel::parse(include_str!("../models/chua.toml")).unwrap();
    group.bench_function("model_theorem_chua_9_pairs", |b| {
        b.iter(|| pwa_theorem::synthesize(black_box(&chua), 1e-4, &Progress::silent()).unwrap())
    });
    group.finish();
}

fn loop_certificates(c: &mut Criterion) {
    let plant = PwaModel::parse(PAPER_MODEL).unwrap();
    let theorem_k = pwa_theorem::synthesize(&plant, 1e-4, &Progress::silent())
        .unwrap()
        .point
        .gain()
        .unwrap();
    let incremental_k = incremental::maximize_decay(&plant, 1865.0)
        .unwrap()
        .unwrap()
        .k;
    let gains = [
        row(tandem::gains::K_PAPER),
        row(tandem::gains::K_COMPARISON),
        theorem_k,
        incremental_k,
    ];
    let held = [0, 1, 2, 5, 10, 20, 50, 100, 200];
    let mut group = c.benchmark_group("loop_certificates");
    group.sample_size(10);
    group.bench_function("four_gains_held_0_to_200", |b| {
        b.iter(|| {
            for k in &gains {
                let maps = sampled::LoopMaps::of_model(black_box(&plant), k, 1e-3);
                sampled::held_rates(&maps, &held).unwrap();
            }
        })
    });
    group.bench_function("paper_sampled_rate_1khz", |b| {
        b.iter(|| {
            let maps = sampled::LoopMaps::of_model(black_box(&plant), &gains[0], 1e-3);
            sampled::sampled_decay_rate(&maps).unwrap()
        })
    });
    group.finish();
}

/// Theorem 4.1 on a model of the most modes a model may have (24 cells,
/// 576 mode pairs: `models/thin-cells.toml`): what the mode limit was
/// chosen from. Ten solves of several seconds each.
fn at_the_mode_limit(c: &mut Criterion) {
    let thin = PwaModel::parse(include_str!("../models/thin-cells.toml")).unwrap();
    assert_eq!(thin.modes.len(), tandem::pwa::MAX_MODES);
    let mut group = c.benchmark_group("synth_limit");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(60));
    group.bench_function("model_theorem_at_the_mode_limit", |b| {
        b.iter(|| pwa_theorem::synthesize(black_box(&thin), 1e-4, &Progress::silent()).unwrap())
    });
    group.finish();
}

criterion_group!(benches, solves, loop_certificates, at_the_mode_limit);
criterion_main!(benches);
