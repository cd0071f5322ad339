//! Certificates of the loop as it runs (`docs/model.md`, "The loop as it
//! runs"): the zero-order-hold error maps at the loop's period, the sampled
//! decay rate of on-time answers, and the rate under at most N consecutive
//! late answers whose ticks hold the previous input.
//!
//! Every inequality is written in the well-conditioned form
//! `F^T P + P F + h F^T P F + g P <= 0` with `M = I + h F` and
//! `g = (1 - exp(-2 alpha h)) / h`, exactly equivalent to
//! `M^T P M <= exp(-2 alpha h) P`: at 1 kHz the margins of the latter are
//! ~1e-4 of P, below the solver's tolerance.

use crate::bisection::COND_BOUND;
use crate::certificate_check::{CheckReport, MARGIN, symmetric};
use crate::sdp::{Constraint, Problem, SdpError};
use nalgebra::DMatrix;
use tandem::held_loop::TickMaps;
use tandem::pwa::PwaModel;

/// One step map of a certificate: `M` over `h` seconds, in mode `mode`.
#[derive(Debug, Clone)]
pub struct Block {
    pub name: String,
    pub h: f64,
    /// `(M - I) / h`.
    pub f: DMatrix<f64>,
}

impl Block {
    fn new(name: String, m: DMatrix<f64>, h: f64) -> Self {
        let identity = DMatrix::identity(m.nrows(), m.ncols());
        Self {
            name,
            h,
            f: (m - identity) / h,
        }
    }

    /// `F^T P + P F + h F^T P F + g(alpha) P`: negative semidefinite iff
    /// `M^T P M <= exp(-2 alpha h) P`.
    pub fn lmi(&self, p: &DMatrix<f64>, alpha: f64) -> DMatrix<f64> {
        let g = -(-2.0 * alpha * self.h).exp_m1() / self.h;
        let f = &self.f;
        f.transpose() * p + p * f + (f.transpose() * p * f) * self.h + p * g
    }
}

/// The zero-order-hold error maps of one object under one gain at one
/// period: per mode, Phi_q = exp(A_q T) and Gam_q = int_0^T exp(A_q s) ds B,
/// and K (m x n). Every certificate of the loop is built from these alone.
#[derive(Debug, Clone)]
pub struct LoopMaps {
    pub period: f64,
    pub k: DMatrix<f64>,
    /// (Phi_q, Gam_q) per mode, in the object's mode order.
    pub modes: Vec<(DMatrix<f64>, DMatrix<f64>)>,
}

impl LoopMaps {
    /// Any model file, by its modes' exponentials.
    pub fn of_model(model: &PwaModel, k: &DMatrix<f64>, period: f64) -> Self {
        let modes = (0..model.modes.len())
            .map(|q| tandem::pwa_integrate::input_zoh(model, q, period))
            .collect();
        Self {
            period,
            k: k.clone(),
            modes,
        }
    }

    /// Per mode, the spectral radius of Phi_q + Gam_q K.
    pub fn spectral_radii(&self) -> Vec<f64> {
        self.modes
            .iter()
            .map(|(phi, gam)| {
                (phi + gam * &self.k)
                    .complex_eigenvalues()
                    .iter()
                    .map(|l| l.norm())
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// The largest of them.
    pub fn spectral_radius(&self) -> f64 {
        self.spectral_radii().into_iter().fold(0.0, f64::max)
    }
}

/// On-time answers: e_{k+1} = (Phi_q + Gam_q K) e_k, per mode.
pub fn on_time_blocks(maps: &LoopMaps) -> Vec<Block> {
    maps.modes
        .iter()
        .enumerate()
        .map(|(q, (phi, gam))| {
            let name = format!("on time, mode {}", q + 1);
            Block::new(name, phi + gam * &maps.k, maps.period)
        })
        .collect()
}

pub use tandem::held_loop::correction_scale;

/// Held answers on z = [e_k; s c_{k-1}] (n + m states): per mode, one
/// on-time tick then n held ticks, M_n = H_q^n R_q, for n = 0..=max_held.
pub fn held_blocks(maps: &LoopMaps, max_held: usize) -> Vec<Block> {
    let mut blocks = Vec::with_capacity(maps.modes.len() * (max_held + 1));
    for (q, (phi, gam)) in maps.modes.iter().enumerate() {
        let tick = TickMaps::new(phi, gam, &maps.k);
        let mut product = tick.on_time;
        for held_ticks in 0..=max_held {
            let name = format!("{held_ticks} held after an on-time tick, mode {}", q + 1);
            let h = (held_ticks + 1) as f64 * maps.period;
            blocks.push(Block::new(name, product.clone(), h));
            product = &tick.held * product;
        }
    }
    blocks
}

/// `I <= P <= COND_BOUND I` and every block's LMI at `alpha`, on the
/// decision vector (the upper triangle of P).
fn constraints(blocks: &[Block], dim: usize, alpha: f64, x: &[f64]) -> Vec<Constraint> {
    let p = symmetric(dim, x);
    let identity = DMatrix::identity(dim, dim);
    let mut out: Vec<Constraint> = blocks
        .iter()
        .map(|block| Constraint {
            name: block.name.clone(),
            matrix: block.lmi(&p, alpha),
            margin: MARGIN,
        })
        .collect();
    out.push(Constraint {
        name: "P >= I".into(),
        matrix: &identity - &p,
        margin: 0.0,
    });
    out.push(Constraint {
        name: format!("P <= {COND_BOUND:e} I"),
        matrix: p - identity * COND_BOUND,
        margin: 0.0,
    });
    out
}

/// The independent check of a returned P with nalgebra alone.
pub fn check(blocks: &[Block], p: &DMatrix<f64>, alpha: f64) -> CheckReport {
    let mut report = CheckReport::new();
    let dim = p.nrows();
    report.negative("I - P <= 0", &(DMatrix::identity(dim, dim) - p));
    for block in blocks {
        report.negative(block.name.clone(), &block.lmi(p, alpha));
    }
    report
}

/// A common P certifying every block at `alpha`, checked; None if the
/// solver finds none or its P fails the check.
///
/// Solved on a few blocks first (per mode the first, the last and powers
/// of two between), then checked on all; the blocks the P violates join
/// and it is solved again. A subset is a relaxation, so its infeasibility
/// is the whole set's; a P that passes the check on every block is a
/// certificate of the whole set. Most of a long hold's blocks never bind:
/// a solve of 402 LMIs took ~0.3 s, one of a dozen a few ms.
pub fn certifies(blocks: &[Block], alpha: f64) -> Result<Option<DMatrix<f64>>, SdpError> {
    let mut active = seed(blocks.len());
    for _ in 0..MAX_ROUNDS {
        let subset: Vec<Block> = active.iter().map(|&i| blocks[i].clone()).collect();
        let Some(p) = solve_blocks(&subset, alpha)? else {
            return Ok(None);
        };
        let violated = violated(blocks, &p, alpha, &active);
        if violated.is_empty() {
            return Ok(check(blocks, &p, alpha).passed().then_some(p));
        }
        active.extend(violated);
        active.sort_unstable();
    }
    // Still adding blocks: solve them all at once.
    solve_blocks(blocks, alpha)
}

/// Rounds of adding violated blocks before solving them all.
const MAX_ROUNDS: usize = 8;
/// Violated blocks added per round, the worst first.
const ADD_PER_ROUND: usize = 16;

/// The first blocks to solve on: per mode (the blocks are grouped by mode,
/// n ascending), n = 0, 1, 2, 4, ... and the last.
fn seed(len: usize) -> Vec<usize> {
    let per_mode = (len / 2).max(1);
    let mut picks = Vec::new();
    for start in (0..len).step_by(per_mode) {
        let mut n = 0;
        while n < per_mode {
            picks.push(start + n);
            n = if n == 0 { 1 } else { n * 2 };
        }
        picks.push(start + per_mode - 1);
    }
    picks.retain(|&i| i < len);
    picks.sort_unstable();
    picks.dedup();
    picks
}

/// Blocks outside `active` whose LMI `p` does not keep negative, the worst
/// first, at most [`ADD_PER_ROUND`].
fn violated(blocks: &[Block], p: &DMatrix<f64>, alpha: f64, active: &[usize]) -> Vec<usize> {
    let mut bad: Vec<(f64, usize)> = blocks
        .iter()
        .enumerate()
        .filter(|(i, _)| active.binary_search(i).is_err())
        .filter_map(|(i, block)| {
            let lmi = block.lmi(p, alpha);
            let worst = ((&lmi + lmi.transpose()) * 0.5)
                .symmetric_eigenvalues()
                .max();
            (worst >= 0.0).then_some((worst, i))
        })
        .collect();
    bad.sort_by(|a, b| b.0.total_cmp(&a.0));
    bad.into_iter()
        .take(ADD_PER_ROUND)
        .map(|(_, i)| i)
        .collect()
}

/// One solve on exactly these blocks, checked on them.
fn solve_blocks(blocks: &[Block], alpha: f64) -> Result<Option<DMatrix<f64>>, SdpError> {
    let dim = blocks[0].f.nrows();
    let n_vars = dim * (dim + 1) / 2;
    let solution = Problem {
        n_vars,
        objective: vec![0.0; n_vars],
        system: Box::new(move |x: &[f64]| constraints(blocks, dim, alpha, x)),
        bound: None,
    }
    .solve()?;
    if !solution.solved() {
        return Ok(None);
    }
    let p = symmetric(dim, &solution.x);
    Ok(check(blocks, &p, alpha).passed().then_some(p))
}

/// No quadratic certificate beats the slowest on-time mode: -ln(rho)/T.
fn rate_ceiling(maps: &LoopMaps) -> f64 {
    -maps.spectral_radius().ln() / maps.period
}

/// Relative tolerance of the rate bisections: a tenth of a percent, as
/// the figures are reported (each step is a solve of up to 4002 LMIs).
pub const RATE_TOLERANCE: f64 = 1e-3;

/// The largest rate a given P certifies for every block: block n allows
/// `g <= -lambda_max(P^{-1/2} (F^T P + P F + h F^T P F) P^{-1/2})`, i.e.
/// `alpha = -ln(1 - h g) / (2 h)`; the least over the blocks, a hair
/// below so the strict check passes. A solver's P usually certifies more
/// than the rate it was asked for, which saves bisection steps.
fn rate_of(blocks: &[Block], p: &DMatrix<f64>) -> Option<f64> {
    let l = p.clone().cholesky()?.l();
    let l_inv = l.try_inverse()?;
    let mut alpha = f64::INFINITY;
    for block in blocks {
        let lmi = block.lmi(p, 0.0);
        let scaled = &l_inv * lmi * l_inv.transpose();
        let g = -((&scaled + scaled.transpose()) * 0.5)
            .symmetric_eigenvalues()
            .max();
        let decay = 1.0 - block.h * g;
        if decay <= 0.0 {
            continue;
        }
        alpha = alpha.min(-decay.ln() / (2.0 * block.h));
    }
    (alpha.is_finite() && alpha > 0.0).then_some(alpha * (1.0 - 1e-9))
}

/// The largest rate the blocks certify (1/s) with its P, by bisection
/// below the on-time ceiling; None if not even rate 0.
pub fn largest_rate(
    maps: &LoopMaps,
    blocks: &[Block],
) -> Result<Option<(f64, DMatrix<f64>)>, SdpError> {
    largest_rate_below(rate_ceiling(maps), blocks)
}

/// The same, below a known upper bound on the rate.
fn largest_rate_below(
    ceiling: f64,
    blocks: &[Block],
) -> Result<Option<(f64, DMatrix<f64>)>, SdpError> {
    if !ceiling.is_finite() || ceiling <= 0.0 {
        return Ok(None);
    }
    let Some(p) = certifies(blocks, 0.0)? else {
        return Ok(None);
    };
    let mut best = improved(blocks, 0.0, p);
    let mut hi = ceiling;
    while hi - best.0 > RATE_TOLERANCE * best.0.max(1e-9) {
        let mid = 0.5 * (best.0 + hi);
        match certifies(blocks, mid)? {
            Some(p) => best = improved(blocks, mid, p),
            None => hi = mid,
        }
    }
    Ok(Some(best))
}

/// The rate `p` certifies if it beats `alpha` and passes the check.
fn improved(blocks: &[Block], alpha: f64, p: DMatrix<f64>) -> (f64, DMatrix<f64>) {
    match rate_of(blocks, &p) {
        Some(better) if better > alpha && check(blocks, &p, better).passed() => (better, p),
        _ => (alpha, p),
    }
}

/// The sampled decay rate of on-time answers at `period`.
pub fn sampled_decay_rate(maps: &LoopMaps) -> Result<Option<(f64, DMatrix<f64>)>, SdpError> {
    largest_rate(maps, &on_time_blocks(maps))
}

/// The rate certified with at most `max_held` consecutive held ticks.
pub fn held_decay_rate(
    maps: &LoopMaps,
    max_held: usize,
) -> Result<Option<(f64, DMatrix<f64>)>, SdpError> {
    largest_rate(maps, &held_blocks(maps, max_held))
}

/// A certified rate (1/s) and the P that certifies it.
pub type RateWithP = (f64, DMatrix<f64>);

/// The held rate for each N of `held` (any order), with its P: ascending,
/// each N's rate bounds the next one's from above (more blocks certify
/// less), which narrows its bisection.
pub fn held_curve(maps: &LoopMaps, held: &[usize]) -> Result<Vec<Option<RateWithP>>, SdpError> {
    let mut order: Vec<usize> = (0..held.len()).collect();
    order.sort_by_key(|&i| held[i]);
    let mut found: Vec<Option<RateWithP>> = vec![None; held.len()];
    let mut ceiling = rate_ceiling(maps);
    for &i in &order {
        if !(ceiling.is_finite() && ceiling > 0.0) {
            break;
        }
        let blocks = held_blocks(maps, held[i]);
        found[i] = largest_rate_below(ceiling, &blocks)?;
        // A hair above: the bound came from a bisection, not exactly.
        ceiling = found[i]
            .as_ref()
            .map_or(0.0, |(r, _)| r * (1.0 + RATE_TOLERANCE));
    }
    // A P for N certifies every smaller N at its rate too (a subset of the
    // blocks), so no smaller N reports less than a larger one.
    let mut floor: Option<RateWithP> = None;
    for &i in order.iter().rev() {
        let beaten = match (&found[i], &floor) {
            (Some((r, _)), Some((f, _))) => f > r,
            (None, Some(_)) => true,
            _ => false,
        };
        if beaten {
            found[i] = floor.clone();
        }
        floor = found[i].clone();
    }
    Ok(found)
}

/// Only the rates of [`held_curve`].
pub fn held_rates(maps: &LoopMaps, held: &[usize]) -> Result<Vec<Option<f64>>, SdpError> {
    Ok(held_curve(maps, held)?
        .into_iter()
        .map(|found| found.map(|(rate, _)| rate))
        .collect())
}

/// The most consecutive held ticks that still certify `rate`, up to
/// `limit` (None: not even with every answer on time). Feasibility only
/// shrinks as N grows (more blocks), so bisection on N is exact.
pub fn max_held_for_rate(
    maps: &LoopMaps,
    rate: f64,
    limit: usize,
) -> Result<Option<usize>, SdpError> {
    let holds = |n: usize| -> Result<bool, SdpError> {
        Ok(certifies(&held_blocks(maps, n), rate)?.is_some())
    };
    if !holds(0)? {
        return Ok(None);
    }
    let (mut good, mut bad) = (0, 1);
    while bad <= limit && holds(bad)? {
        good = bad;
        bad *= 2;
    }
    if bad > limit {
        if holds(limit)? {
            return Ok(Some(limit));
        }
        bad = limit;
    }
    while bad - good > 1 {
        let mid = (good + bad) / 2;
        if holds(mid)? {
            good = mid;
        } else {
            bad = mid;
        }
    }
    Ok(Some(good))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_lmi_is_the_discrete_lyapunov_inequality_divided_by_h() {
        let m = DMatrix::from_row_slice(2, 2, &[0.9, 0.05, -0.02, 0.95]);
        let p = DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.5]);
        let (h, alpha) = (1e-3, 0.5);
        let block = Block::new("test".into(), m.clone(), h);
        let direct = m.transpose() * &p * &m - &p * (-2.0 * alpha * h).exp();
        let scaled = block.lmi(&p, alpha) * h;
        assert!((direct - scaled).abs().max() < 1e-12);
    }

    #[test]
    fn the_first_subset_has_both_ends_and_powers_of_two_per_mode() {
        assert_eq!(seed(2), vec![0, 1]);
        let picks = seed(402);
        for i in [0, 1, 2, 4, 128, 200, 201, 202, 203, 205, 329, 401] {
            assert!(picks.contains(&i), "{i} in {picks:?}");
        }
        assert!(picks.len() < 25, "{picks:?}");
    }

    #[test]
    fn the_subset_solve_decides_as_the_whole_set_does() {
        let plant = PwaModel::parse(tandem::model_config::PAPER_MODEL).unwrap();
        let k = DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER);
        let blocks = held_blocks(&LoopMaps::of_model(&plant, &k, 1e-3), 50);
        for alpha in [0.5, 0.76, 0.78, 0.9] {
            let subset = certifies(&blocks, alpha).unwrap();
            let whole = solve_blocks(&blocks, alpha).unwrap();
            assert_eq!(subset.is_some(), whole.is_some(), "alpha {alpha}");
            if let Some(p) = subset {
                assert!(check(&blocks, &p, alpha).passed());
            }
        }
    }

    #[test]
    fn held_ticks_keep_the_correction_and_advance_the_plant_with_it() {
        let plant = PwaModel::parse(tandem::model_config::PAPER_MODEL).unwrap();
        let k = DMatrix::from_row_slice(1, 4, &tandem::gains::K_PAPER);
        let period = 1e-3;
        let maps = LoopMaps::of_model(&plant, &k, period);
        let blocks = held_blocks(&maps, 2);
        // Mode 1, n = 1: one on-time tick then one held tick.
        let one_held = &blocks[1];
        let m = &one_held.f * one_held.h + DMatrix::identity(5, 5);
        let (phi, gam) = &maps.modes[0];
        let e0 = DMatrix::from_column_slice(4, 1, &[0.1, -0.2, 0.05, 0.3]);
        let c = &maps.k * &e0;
        let e1 = phi * &e0 + gam * &c;
        let e2 = phi * &e1 + gam * &c;
        let mut z0 = DMatrix::zeros(5, 1);
        z0.view_mut((0, 0), (4, 1)).copy_from(&e0);
        let z2 = m * z0;
        let s = correction_scale(&maps.k);
        assert!((z2.rows(0, 4) - e2).abs().max() < 1e-9);
        assert!((z2[(4, 0)] - s * c[(0, 0)]).abs() < 1e-12);
    }
}
