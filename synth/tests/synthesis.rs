//! The synthesis library against the paper's scenario.

use tandem::gains::{K_COMPARISON, K_PAPER};
use tandem::{Config, Gain, Plant, PlantParams, Simulation};
use tandem_synth::certificate::{sampled_spectral_radii, spectral_abscissae};
use tandem_synth::{incremental, theorem};

fn paper_plant() -> Plant {
    Plant::new(Config::default().plant)
}

#[test]
fn theorem_gain_is_hurwitz_and_synchronizes_by_five_seconds() {
    let plant = paper_plant();
    // At the paper's alpha1 = 1e-4 the LMIs leave K loosely determined (the
    // analytic-centre gain reaches 2.6e-3 at 5 s); alpha1 = 2 asks for more.
    for (alpha, bound_at_5s) in [(1e-4, 1e-2), (2.0, 1e-3)] {
        let outcome = theorem::synthesize(&plant, alpha).unwrap();
        assert!(outcome.solution.solved(), "{:?}", outcome.solution.status);
        let k = theorem::gain(&outcome.point).unwrap();
        let report = theorem::check(&plant, alpha, &k, &outcome.point);
        assert!(report.passed(), "{}", report.describe());
        for abscissa in spectral_abscissae(&plant, &k) {
            assert!(abscissa < 0.0, "not Hurwitz: {abscissa}");
        }
        for radius in sampled_spectral_radii(&plant, &k, 1e-3) {
            assert!(radius < 1.0);
        }
        let errors = Simulation::error_norms_at(&Config::default(), k, &[5.0, 20.0]);
        assert!(
            errors[0] < bound_at_5s,
            "alpha {alpha}: |e(5)| = {}",
            errors[0]
        );
        assert!(errors[1] < 1e-6, "alpha {alpha}: |e(20)| = {}", errors[1]);
    }
}

#[test]
fn presets_are_certified_and_the_paper_decays_faster() {
    let plant = paper_plant();
    let (paper, _) = incremental::certified_decay_rate(&plant, &Gain::from(K_PAPER))
        .unwrap()
        .expect("paper gain certified");
    let (comparison, _) = incremental::certified_decay_rate(&plant, &Gain::from(K_COMPARISON))
        .unwrap()
        .expect("comparison gain certified");
    assert!(comparison > 0.0);
    assert!(
        paper > comparison,
        "paper {paper} vs comparison {comparison}"
    );
    // No quadratic certificate beats the slowest closed-loop eigenvalue.
    let slowest = spectral_abscissae(&plant, &Gain::from(K_PAPER))
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(paper <= -slowest);
}

#[test]
fn both_presets_satisfy_the_theorem_for_their_fixed_gain() {
    let plant = paper_plant();
    for k in [K_PAPER, K_COMPARISON] {
        let (feasible, _) = theorem::feasible_for_gain(&plant, 1e-4, &Gain::from(k)).unwrap();
        assert!(feasible, "{k:?}");
    }
    // A destabilizing gain cannot satisfy them.
    let bad = Gain::new(5000.0, 0.0, 0.0, 0.0);
    let (feasible, _) = theorem::feasible_for_gain(&plant, 1e-4, &bad).unwrap();
    assert!(!feasible);
}

#[test]
fn incremental_maximize_decay_beats_the_paper_gain_under_its_norm() {
    let plant = paper_plant();
    let outcome = incremental::maximize_decay(&plant, 2000.0)
        .unwrap()
        .unwrap();
    let (paper, _) = incremental::certified_decay_rate(&plant, &Gain::from(K_PAPER))
        .unwrap()
        .unwrap();
    assert!(outcome.alpha >= paper, "{} < {paper}", outcome.alpha);
    assert!(outcome.k.norm() <= 2000.0 * (1.0 + 1e-6));
    assert!(incremental::check(&plant, &outcome).passed());
    // And the analysis of that gain agrees with its synthesis certificate.
    let (rate, _) = incremental::certified_decay_rate(&plant, &outcome.k)
        .unwrap()
        .unwrap();
    assert!(
        rate >= outcome.alpha * (1.0 - 1e-3),
        "{rate} vs {}",
        outcome.alpha
    );
}

#[test]
fn the_independent_check_rejects_tampered_certificates() {
    let plant = paper_plant();
    let alpha = 1e-4;
    let outcome = theorem::synthesize(&plant, alpha).unwrap();
    let k = theorem::gain(&outcome.point).unwrap();
    assert!(theorem::check(&plant, alpha, &k, &outcome.point).passed());

    let mut indefinite = outcome.point.clone();
    indefinite.s[(0, 0)] = -indefinite.s[(0, 0)];
    assert!(!theorem::check(&plant, alpha, &k, &indefinite).passed());

    let mut wrong_multiplier = outcome.point.clone();
    wrong_multiplier.pairs[2].xi = 1.0;
    assert!(!theorem::check(&plant, alpha, &k, &wrong_multiplier).passed());

    let mut tampered_k = k;
    tampered_k[0] += 1.0;
    let report = theorem::check(&plant, alpha, &tampered_k, &outcome.point);
    assert!(!report.passed(), "K changed but R = K S was not checked");

    let mut inc = incremental::maximize_decay(&plant, 1000.0)
        .unwrap()
        .unwrap();
    assert!(incremental::check(&plant, &inc).passed());
    inc.alpha *= 1.5;
    assert!(
        !incremental::check(&plant, &inc).passed(),
        "decay rate inflated"
    );
    inc.alpha /= 1.5;
    inc.k[0] += 5000.0;
    assert!(!incremental::check(&plant, &inc).passed(), "gain tampered");
}

fn vertices(text: &str) -> Vec<Plant> {
    tandem_synth::uncertain::ParamBox::parse(text)
        .unwrap()
        .vertices(&PlantParams::PAPER)
        .into_iter()
        .map(Plant::new)
        .collect()
}

fn robust(text: &str, form: incremental::GainBoundForm) -> incremental::IncrementalOutcome {
    let plants = vertices(text);
    incremental::Synthesis {
        plants: &plants,
        max_gain: Some(1929.0),
        form,
    }
    .maximize_decay()
    .unwrap()
    .unwrap()
}

#[test]
fn robust_synthesis_is_certified_at_every_vertex_and_beats_the_paper_gain_on_its_box() {
    use tandem_synth::uncertain::{BoxVerdict, ParamBox, certify_box};
    let outcome = robust("k=5:10", incremental::GainBoundForm::ThroughS);
    assert!(incremental::check_over_plants(&vertices("k=5:10"), &outcome).passed());
    assert!(outcome.k.norm() <= 1929.0 * (1.0 + 1e-6));
    let region = ParamBox::parse("k=5:10").unwrap();
    let paper = match certify_box(&PlantParams::PAPER, &region, &Gain::from(K_PAPER)).unwrap() {
        BoxVerdict::Certified { rate, .. } => rate,
        other => panic!("{other:?}"),
    };
    assert!(outcome.alpha > 2.0 * paper, "{} vs {paper}", outcome.alpha);
    // Its K certified again by analysis, with a P of its own.
    match certify_box(&PlantParams::PAPER, &region, &outcome.k).unwrap() {
        BoxVerdict::Certified { rate, .. } => assert!(rate >= outcome.alpha * (1.0 - 1e-3)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_robust_box_of_one_point_is_the_nominal_synthesis_and_a_wider_box_costs_rate() {
    let form = incremental::GainBoundForm::ThroughS;
    let point = robust("k=10:10", form).alpha;
    let nominal = incremental::maximize_decay(&Plant::new(PlantParams::PAPER), 1929.0)
        .unwrap()
        .unwrap()
        .alpha;
    assert_eq!(point, nominal);
    let narrow = robust("k=8:12", form).alpha;
    let wide = robust("k=5:20", form).alpha;
    assert!(
        nominal > narrow && narrow > wide,
        "{nominal} {narrow} {wide}"
    );
}

#[test]
fn the_gain_bound_through_s_certifies_faster_and_its_bisection_rises_with_the_bound() {
    let plant = Plant::new(PlantParams::PAPER);
    let rate = |bound: f64, form| {
        incremental::Synthesis {
            form,
            ..incremental::Synthesis::nominal(&plant, Some(bound))
        }
        .maximize_decay()
        .unwrap()
        .unwrap()
        .alpha
    };
    let through_s: Vec<f64> = [500.0, 1000.0, 1929.0, 2000.0]
        .iter()
        .map(|&g| rate(g, incremental::GainBoundForm::ThroughS))
        .collect();
    assert!(
        through_s.windows(2).all(|w| w[1] >= w[0]),
        "a looser bound never certifies less: {through_s:?}"
    );
    let through_identity = rate(1929.0, incremental::GainBoundForm::ThroughIdentity);
    assert!(
        through_s[2] > 1.2 * through_identity,
        "{} vs {through_identity}",
        through_s[2]
    );
}
