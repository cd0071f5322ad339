//! Speed of a model's step and of the whole reference loop. Targets: the
//! paper's object <= 30 ns a step (<= 6 µs with a crossing located),
//! Chua's circuit <= 30 ns, the 8-state chain <= 150 ns; the paper's 20 s
//! run at 1 kHz in <= 5 ms.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tandem::PlantParams;
use tandem::loop_sim::LoopSimulation;
use tandem::run_config::RunConfig;

/// Arithmetic the project does not change, a 4x4 product on the stack:
/// its figure beside the steps' shows the host's noise in the same run.
fn host_reference(c: &mut Criterion) {
    let a = nalgebra::Matrix4::<f64>::from_fn(|i, j| 1.0 / (1 + i + j) as f64);
    let x = nalgebra::Vector4::new(0.5, 0.1, 0.4, 0.2);
    c.bench_function("host_reference/matrix4_vector4", |b| {
        b.iter(|| black_box(&a) * black_box(x))
    });
}

/// A model's step (`FixedPwa`, what master and slave run, with the last
/// step's mode as its first guess as they pass it): the paper's object,
/// Chua's circuit and the 8-state chain, with and without a crossing
/// located in the step.
fn model_step(c: &mut Criterion) {
    use tandem::pwa::PwaModel;
    use tandem::pwa_integrate::{FixedPwa, InputVector, StateVector};
    let model = |name: &str| {
        let path = format!("{}/../models/{name}", env!("CARGO_MANIFEST_DIR"));
        PwaModel::load(std::path::Path::new(&path)).unwrap()
    };
    let state = |values: &[f64]| StateVector::from_fn(|i, _| values.get(i).copied().unwrap_or(0.0));
    let d2 = PlantParams::PAPER.d2;
    let cases = [
        ("paper", "no_crossing", state(&[0.5, 0.1, 0.4, 0.2])),
        (
            "paper",
            "one_crossing",
            state(&[0.2, 0.05, d2 - 5e-6, 0.01]),
        ),
        ("chua", "no_crossing", state(&[0.1, 0.0, 0.0])),
        ("chua", "one_crossing", state(&[0.99999, 0.5, 0.0])),
        ("chain", "no_crossing", state(&[0.0; 8])),
        (
            "chain",
            "one_crossing",
            state(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.05 - 5e-6, 0.01]),
        ),
    ];
    for (name, case, start) in cases {
        let stepper = FixedPwa::new(&model(&format!("{name}.toml")), 1e-3);
        let input = InputVector::from_fn(|i, _| if i == 0 { 0.7 } else { 0.0 });
        let guess = stepper.entering_mode(&start, &input, 0);
        let mut probe = start;
        let crossings = stepper.step(&mut probe, &input, guess).crossings;
        assert_eq!(
            crossings > 0,
            case == "one_crossing",
            "{name} {case}: {crossings}"
        );
        c.bench_function(&format!("model_step/{name}/{case}"), |b| {
            b.iter(|| {
                let mut x = black_box(start);
                stepper.step(&mut x, black_box(&input), guess);
                x
            })
        });
    }
}

fn full_simulation(c: &mut Criterion) {
    let run = RunConfig::paper();
    let gain = nalgebra::DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER);
    c.bench_function("simulation/paper_20s_1khz", |b| {
        b.iter(|| {
            LoopSimulation::new(black_box(&run), &gain)
                .map(|tick| tick.error().norm())
                .last()
        })
    });
}

criterion_group!(benches, host_reference, model_step, full_simulation);
criterion_main!(benches);
