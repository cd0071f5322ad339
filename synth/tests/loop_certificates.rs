//! Certificates of the loop as it runs (docs/model.md, "The loop as it runs"):
//! the sampled rate meets the continuous one where sampling is fast, rates
//! fall as more consecutive answers may be late, and a gain that only
//! on-time answers keep stable is told apart.

use nalgebra::DMatrix;
use tandem::gains::{K_COMPARISON, K_PAPER};
use tandem::model_config::PAPER_MODEL;
use tandem::pwa::PwaModel;
use tandem_synth::{incremental, sampled};

fn paper_plant() -> PwaModel {
    PwaModel::parse(PAPER_MODEL).unwrap()
}

fn row(k: [f64; 4]) -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 4, &k)
}

const ONE_KHZ: f64 = 1e-3;

#[test]
fn the_paper_gains_sampled_rate_at_1_khz_is_its_continuous_rate_within_1_percent() {
    let plant = paper_plant();
    let k = row(K_PAPER);
    let (continuous, _) = incremental::certified_decay_rate(&plant, &k)
        .unwrap()
        .unwrap();
    let (sampled, p) =
        sampled::sampled_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ))
            .unwrap()
            .unwrap();
    let relative = (sampled - continuous).abs() / continuous;
    assert!(
        relative < 0.01,
        "sampled {sampled} vs continuous {continuous}"
    );
    // The returned P passes the nalgebra check on its own.
    let blocks = sampled::on_time_blocks(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ));
    assert!(sampled::check(&blocks, &p, sampled).passed());
}

#[test]
fn certified_rates_fall_as_more_consecutive_answers_may_be_late() {
    let plant = paper_plant();
    for k in [row(K_PAPER), row(K_COMPARISON)] {
        let rates: Vec<f64> = [0, 1, 10, 50]
            .iter()
            .map(|&n| {
                sampled::held_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ), n)
                    .unwrap()
                    .map_or(0.0, |(r, _)| r)
            })
            .collect();
        for pair in rates.windows(2) {
            assert!(pair[1] <= pair[0] * (1.0 + 1e-3), "{k}: {rates:?}");
        }
        assert!(rates[3] < rates[0], "{k}: holds cost nothing? {rates:?}");
    }
}

#[test]
fn held_n_0_is_the_sampled_rate() {
    let plant = paper_plant();
    let k = row(K_PAPER);
    let (on_time, _) =
        sampled::sampled_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ))
            .unwrap()
            .unwrap();
    let (held_0, _) =
        sampled::held_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ), 0)
            .unwrap()
            .unwrap();
    assert!(
        (held_0 - on_time).abs() <= 1e-3 * on_time,
        "{held_0} vs {on_time}"
    );
}

#[test]
fn a_gain_stable_on_time_but_not_under_long_holds_is_reported_as_such() {
    let plant = paper_plant();
    // Three times the paper's gain: certified on time (0.92 1/s), but a
    // correction held for long drives the error (found with `robustness`
    // and `certify --held`).
    let k = row(K_PAPER) * 3.0;
    let on_time =
        sampled::held_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ), 0).unwrap();
    assert!(on_time.is_some(), "certified with answers on time");
    let long_holds =
        sampled::held_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ), 200).unwrap();
    assert!(
        long_holds.is_none(),
        "200 held ticks: {long_holds:?} should not be certified"
    );
    let n_max = sampled::max_held_for_rate(
        &sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ),
        1e-3,
        2000,
    )
    .unwrap()
    .expect("rate 1e-3 with answers on time");
    assert!(n_max < 200, "N_max(1e-3) = {n_max}");
    // N_max is tight: one more held tick loses the rate.
    let at =
        |n| sampled::held_decay_rate(&sampled::LoopMaps::of_model(&plant, &k, ONE_KHZ), n).unwrap();
    assert!(at(n_max).is_some_and(|(r, _)| r >= 1e-3 * (1.0 - 1e-3)));
    assert!(at(n_max + 1).is_none_or(|(r, _)| r < 1e-3));
}
