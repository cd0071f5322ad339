//! The plant's matrices and cells are docs/model.md's, for the paper's parameters.

mod common;

use nalgebra::{Matrix4, Vector4};
use tandem::paper_plant::{Mode, P2, State};
use tandem::{Plant, PlantParams};

#[test]
fn matrices_equal_model_md() {
    let plant = Plant::new(PlantParams::PAPER);
    // m1 = 100, m2 = 1, c = c1 = 2, k = k2 = 10, d2 = 0.01.
    #[rustfmt::skip]
    let a1 = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        -0.1, -0.04, 0.1, 0.02,
        0.0, 0.0, 0.0, 1.0,
        10.0, 2.0, -10.0, -2.0,
    );
    let mut a2 = a1;
    a2[(3, 2)] = -20.0;
    assert_eq!(plant.a(Mode::Free), &a1);
    assert_eq!(plant.a(Mode::Engaged), &a2);
    assert_eq!(plant.affine(Mode::Free), &Vector4::zeros());
    assert_eq!(
        plant.affine(Mode::Engaged),
        &Vector4::new(0.0, 0.0, 0.0, 0.1)
    );
    assert_eq!(plant.input_matrix(), &Vector4::new(0.0, 0.01, 0.0, 0.0));
    let free = plant.cell(Mode::Free);
    assert_eq!(free.normal, Vector4::new(0.0, 0.0, 1.0, 0.0));
    assert_eq!(free.offset, -0.01);
    let engaged = plant.cell(Mode::Engaged);
    assert_eq!(engaged.normal, Vector4::new(0.0, 0.0, -1.0, 0.0));
    assert_eq!(engaged.offset, 0.01);
}

#[test]
fn modes_follow_the_cells() {
    let plant = Plant::new(PlantParams::PAPER);
    let at = |p2: f64| State::new(0.3, -0.1, p2, 0.2);
    assert_eq!(plant.mode_of(&at(0.0)), Mode::Free);
    assert_eq!(plant.mode_of(&at(0.01)), Mode::Free);
    assert_eq!(plant.mode_of(&at(0.010_000_1)), Mode::Engaged);
    for mode in Mode::ALL {
        let cell = plant.cell(mode);
        for p2 in [-1.0, 0.005, 0.015, 2.0] {
            let s = at(p2);
            let inside = cell.normal.dot(&s) + cell.offset < 0.0;
            assert_eq!(inside, plant.mode_of(&s) == mode, "p2 = {p2}, {mode:?}");
        }
    }
}

#[test]
fn vector_field_is_continuous_across_the_surface() {
    let params = PlantParams::PAPER;
    let plant = Plant::new(params);
    let mut s = State::new(0.7, -0.3, params.d2, 0.4);
    for input in [-2.0, 0.0, 1.5] {
        let f1 = plant.a(Mode::Free) * s + plant.affine(Mode::Free) + plant.input_matrix() * input;
        let f2 =
            plant.a(Mode::Engaged) * s + plant.affine(Mode::Engaged) + plant.input_matrix() * input;
        assert!((f1 - f2).norm() < 1e-15, "jump {}", (f1 - f2).norm());
        s[P2] = params.d2 + 1e-9;
        let above = plant.derivative(&s, input);
        s[P2] = params.d2 - 1e-9;
        let below = plant.derivative(&s, input);
        assert!((above - below).norm() < 1e-7);
        s[P2] = params.d2;
    }
}

#[test]
fn model_matches_the_force_equations() {
    let params = PlantParams::PAPER;
    let plant = Plant::new(params);
    for s in [[1.0, 0.2, 0.5, -0.3], [0.0, -0.1, -0.2, 0.4]] {
        let model = plant.derivative(&State::from(s), 0.8);
        let forces = common::reference::field(&params, &s, 0.8);
        assert!(common::reference::max_abs_diff(model.as_slice(), &forces) < 1e-14);
    }
}

#[test]
fn fingerprint_is_stable_and_sensitive() {
    let paper = PlantParams::PAPER;
    assert_eq!(paper.fingerprint(), PlantParams::PAPER.fingerprint());
    let mut other = paper;
    other.k2 = 10.000_000_1;
    assert_ne!(paper.fingerprint(), other.fingerprint());
    assert!(paper.fingerprint().starts_with("sha256:"));
}
