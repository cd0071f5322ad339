//! The synthesis library on the paper's scenario, the built-in
//! `models/paper.toml`.

use nalgebra::DMatrix;
use tandem::gains::{K_COMPARISON, K_PAPER};
use tandem::loop_sim::LoopSimulation;
use tandem::model_box::ModelBox;
use tandem::model_config::PAPER_MODEL;
use tandem::pwa::PwaModel;
use tandem::run_config::RunConfig;
use tandem_synth::incremental::{self, GainBound, GainBoundForm, Synthesized};
use tandem_synth::progress::Progress;
use tandem_synth::pwa_theorem;
use tandem_synth::sampled::LoopMaps;

fn paper() -> PwaModel {
    PwaModel::parse(PAPER_MODEL).unwrap()
}

fn row(k: [f64; 4]) -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 4, &k)
}

fn rate(model: &PwaModel, k: &DMatrix<f64>) -> f64 {
    incremental::certified_decay_rate(model, k)
        .unwrap()
        .unwrap()
        .0
}

#[test]
fn theorem_gain_is_hurwitz_and_synchronizes_by_five_seconds() {
    let model = paper();
    // At the paper's alpha1 = 1e-4 the LMIs leave K loosely determined (the
    // analytic-centre gain reaches 2.6e-3 at 5 s); alpha1 = 2 asks for more.
    for (alpha, bound_at_5s) in [(1e-4, 1e-2), (2.0, 1e-3)] {
        let outcome = pwa_theorem::synthesize(&model, alpha, &Progress::silent()).unwrap();
        assert!(outcome.solution.solved(), "{:?}", outcome.solution.status);
        let k = outcome.point.gain().unwrap();
        let report = pwa_theorem::check(&model, alpha, &k, &outcome.point);
        assert!(report.passed(), "{}", report.describe());
        for abscissa in incremental::spectral_abscissae(&model, &k) {
            assert!(abscissa < 0.0, "not Hurwitz: {abscissa}");
        }
        for radius in LoopMaps::of_model(&model, &k, 1e-3).spectral_radii() {
            assert!(radius < 1.0);
        }
        let ticks: Vec<_> = LoopSimulation::new(&RunConfig::paper(), &k).collect();
        let errors = [5_000, 20_000].map(|tick| ticks[tick].error().norm());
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
    let model = paper();
    let paper = rate(&model, &row(K_PAPER));
    let comparison = rate(&model, &row(K_COMPARISON));
    assert!(comparison > 0.0);
    assert!(
        paper > comparison,
        "paper {paper} vs comparison {comparison}"
    );
    // No quadratic certificate beats the slowest closed-loop eigenvalue.
    let slowest = incremental::spectral_abscissae(&model, &row(K_PAPER))
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(paper <= -slowest);
}

#[test]
fn both_presets_satisfy_the_theorem_for_their_fixed_gain() {
    let model = paper();
    let feasible = |k: [f64; 4]| {
        pwa_theorem::feasible_for_gain(&model, 1e-4, &row(k), &Progress::silent())
            .unwrap()
            .0
    };
    for k in [K_PAPER, K_COMPARISON] {
        assert!(feasible(k), "{k:?}");
    }
    // A destabilizing gain cannot satisfy them.
    assert!(!feasible([5000.0, 0.0, 0.0, 0.0]));
}

fn checked(models: &[PwaModel], found: &Synthesized) -> bool {
    incremental::check_s_form(models, &found.k, found.alpha, &found.s).passed()
}

#[test]
fn incremental_maximize_decay_beats_the_paper_gain_under_its_norm() {
    let model = paper();
    let outcome = incremental::maximize_decay(&model, 2000.0)
        .unwrap()
        .unwrap();
    let paper = rate(&model, &row(K_PAPER));
    assert!(outcome.alpha >= paper, "{} < {paper}", outcome.alpha);
    assert!(incremental::spectral_norm(&outcome.k) <= 2000.0 * (1.0 + 1e-6));
    assert!(checked(std::slice::from_ref(&model), &outcome));
    // And the analysis of that gain agrees with its synthesis certificate.
    let analysed = rate(&model, &outcome.k);
    assert!(
        analysed >= outcome.alpha * (1.0 - 1e-3),
        "{analysed} vs {}",
        outcome.alpha
    );
}

#[test]
fn the_independent_check_rejects_tampered_certificates() {
    let model = paper();
    let alpha = 1e-4;
    let outcome = pwa_theorem::synthesize(&model, alpha, &Progress::silent()).unwrap();
    let k = outcome.point.gain().unwrap();
    assert!(pwa_theorem::check(&model, alpha, &k, &outcome.point).passed());

    let mut indefinite = outcome.point.clone();
    indefinite.s[(0, 0)] = -indefinite.s[(0, 0)];
    assert!(!pwa_theorem::check(&model, alpha, &k, &indefinite).passed());

    let mut wrong_multiplier = outcome.point.clone();
    wrong_multiplier.pairs[2].xi = 1.0;
    assert!(!pwa_theorem::check(&model, alpha, &k, &wrong_multiplier).passed());

    let mut tampered_k = k;
    tampered_k[(0, 0)] += 1.0;
    let report = pwa_theorem::check(&model, alpha, &tampered_k, &outcome.point);
    assert!(!report.passed(), "K changed but R = K S was not checked");

    let models = std::slice::from_ref(&model);
    let mut inc = incremental::maximize_decay(&model, 1000.0)
        .unwrap()
        .unwrap();
    assert!(checked(models, &inc));
    inc.alpha *= 1.5;
    assert!(!checked(models, &inc), "decay rate inflated");
    inc.alpha /= 1.5;
    inc.k[(0, 0)] += 5000.0;
    assert!(!checked(models, &inc), "gain tampered");
}

fn vertices(text: &str) -> Vec<PwaModel> {
    let model = paper();
    ModelBox::parse(text, &model)
        .unwrap()
        .vertices(&model)
        .unwrap()
}

fn robust(text: &str, form: GainBoundForm) -> Synthesized {
    let bound = GainBound {
        max_gain: Some(1929.0),
        form,
    };
    incremental::maximize_decay_over(&vertices(text), bound)
        .unwrap()
        .unwrap()
}

fn box_rate(text: &str, k: &DMatrix<f64>) -> f64 {
    incremental::certified_decay_rate_over(&vertices(text), k)
        .unwrap()
        .expect("certified over the box")
        .0
}

#[test]
fn robust_synthesis_is_certified_at_every_vertex_and_beats_the_paper_gain_on_its_box() {
    let outcome = robust("k=5:10", GainBoundForm::ThroughS);
    assert!(checked(&vertices("k=5:10"), &outcome));
    assert!(incremental::spectral_norm(&outcome.k) <= 1929.0 * (1.0 + 1e-6));
    let paper = box_rate("k=5:10", &row(K_PAPER));
    assert!(outcome.alpha > 2.0 * paper, "{} vs {paper}", outcome.alpha);
    // Its K certified again by analysis, with a P of its own.
    assert!(box_rate("k=5:10", &outcome.k) >= outcome.alpha * (1.0 - 1e-3));
}

#[test]
fn a_robust_box_of_one_point_is_the_nominal_synthesis_and_a_wider_box_costs_rate() {
    let form = GainBoundForm::ThroughS;
    let point = robust("k=10:10", form).alpha;
    let nominal = incremental::maximize_decay(&paper(), 1929.0)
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
    let model = paper();
    let rate = |bound: f64, form| {
        let bound = GainBound {
            max_gain: Some(bound),
            form,
        };
        incremental::maximize_decay_over(std::slice::from_ref(&model), bound)
            .unwrap()
            .unwrap()
            .alpha
    };
    let through_s: Vec<f64> = [500.0, 1000.0, 1929.0, 2000.0]
        .iter()
        .map(|&g| rate(g, GainBoundForm::ThroughS))
        .collect();
    assert!(
        through_s.windows(2).all(|w| w[1] >= w[0]),
        "a looser bound never certifies less: {through_s:?}"
    );
    let through_identity = rate(1929.0, GainBoundForm::ThroughIdentity);
    assert!(
        through_s[2] > 1.2 * through_identity,
        "{} vs {through_identity}",
        through_s[2]
    );
}
