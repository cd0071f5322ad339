//! The bound the held-input certificate puts on a run's error when answers
//! were late and their ticks held the previous input (docs/model.md, "Late
//! answers, held input"), drawn in Fig. 6 where the on-time bound does not
//! apply. The certificate's P (on z = [e; s c], for up to N held ticks in a
//! row) contracts every block "one on-time tick, then n <= N held" by
//! e^(-rate (n + 1) T); a held tick's drive step d_k = u_{k-1} - u_k is an
//! input it does not contract, so the bound steps it through the held maps
//! tick by tick:
//!
//! - at an on-time tick b, ||z_b||_P <= B_b, and B_0 = ||e_0||_S (S the
//!   Schur complement of P's correction block: R ignores c);
//! - j ticks later, all held since b: ||z_{b+j}||_P <= e^(-rate j T) B_b +
//!   sum_i g_{j-1-i} |d_{b+i}|, g_m = max_q ||H_q^m [Gam_q; s I]|| from
//!   the drive step into the P-norm;
//! - |e_k| <= ||z_k||_P / sqrt(lambda_min S).
//!
//! Pure: the report feeds it the file's ticks through the
//! [`crate::pairing::Pairing`], once verify has found the longest held run.

use crate::downsample::Downsampled;
use crate::error_bound::{AboveBound, AgainstBound};
use crate::pairing::Pairing;
use crate::replay::{Answer, PairedTicks};
use crate::verify::{Envelope, RebuiltRun};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tandem::held_loop::TickMaps;
use tandem::pwa_integrate::InputVector;
use tandem_format::read::FileInfo;
use tandem_format::ticks::MasterTick;

/// A held-input certificate as `tandem-synth certify --held N` gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldCertificate {
    /// The most consecutive held ticks it covers.
    pub max_held: u64,
    /// Its decay rate (1/s).
    pub rate: f64,
    /// P on z = [e; s c], (n + m) square.
    pub p: DMatrix<f64>,
}

/// What the report says of the bound it drew.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldErrorBound {
    pub rate: f64,
    pub max_held: u64,
    /// 1 / sqrt(lambda_min S): |e| per unit of ||z||_P.
    pub error_per_norm: f64,
    /// The first error bounded: its time (s).
    pub t0: f64,
    /// Ticks bounded.
    pub ticks: u64,
    /// The bound on |e| at the last of them.
    pub final_bound: f64,
    /// Where a recorded |e| first lies above the bound (s), if one does.
    pub above_from_s: Option<f64>,
    /// No recorded |e| above it but at double precision's round-off.
    pub inside: bool,
}

impl HeldErrorBound {
    /// For a legend.
    pub fn describe(&self) -> String {
        format!(
            "held-input certificate, up to {} held in a row: {:.3e} (e^(-{:.4} t) ‖e(0)‖_S + the drive's steps)",
            self.max_held, self.error_per_norm, self.rate
        )
    }

    /// For the report's table: the bound, and where the error breaks it.
    pub fn describe_with_finding(&self) -> String {
        match self.above_from_s {
            Some(t) if !self.inside => {
                format!("{}; ‖e‖ ABOVE it from t = {t:.1} s", self.describe())
            }
            _ => self.describe(),
        }
    }
}

/// The loop's maps a held bound steps, from the certificate and the
/// object's zero-order-hold maps per mode.
#[derive(Debug, Clone)]
pub struct HeldMaps {
    decay_per_tick: f64,
    /// g_m for m = 0..N.
    drive_gains: Vec<f64>,
    schur: DMatrix<f64>,
    error_per_norm: f64,
    summary: HeldErrorBound,
}

impl HeldMaps {
    /// None when P is not positive definite or its size is not n + m.
    pub fn new(
        certificate: &HeldCertificate,
        modes: &[(DMatrix<f64>, DMatrix<f64>)],
        k: &DMatrix<f64>,
        period: f64,
    ) -> Option<Self> {
        let (m, n) = k.shape();
        let p = &certificate.p;
        if p.shape() != (n + m, n + m) {
            return None;
        }
        let p_cc = p.view((n, n), (m, m)).clone_owned().try_inverse()?;
        let p_ec = p.view((0, n), (n, m)).clone_owned();
        let schur = p.view((0, 0), (n, n)).clone_owned() - &p_ec * p_cc * p_ec.transpose();
        let low = schur.clone().symmetric_eigenvalues().min();
        if low.is_nan() || low <= 0.0 {
            return None;
        }
        let maps: Vec<TickMaps> = (modes.iter())
            .map(|(phi, gam)| TickMaps::new(phi, gam, k))
            .collect();
        let error_per_norm = 1.0 / low.sqrt();
        Some(Self {
            decay_per_tick: (-certificate.rate * period).exp(),
            drive_gains: drive_gains(&maps, p, certificate.max_held as usize),
            schur,
            error_per_norm,
            summary: HeldErrorBound {
                rate: certificate.rate,
                max_held: certificate.max_held,
                error_per_norm,
                t0: 0.0,
                ticks: 0,
                final_bound: f64::INFINITY,
                above_from_s: None,
                inside: true,
            },
        })
    }

    /// ||e||_S: the least ||[e; c]||_P over c.
    fn start(&self, e: &[f64]) -> f64 {
        let e = DMatrix::from_column_slice(e.len(), 1, e);
        (e.transpose() * &self.schur * &e)[(0, 0)].max(0.0).sqrt()
    }
}

impl HeldMaps {
    /// For the recorded run: its model's maps at its period under its gain.
    pub fn of_run(certificate: &HeldCertificate, run: &RebuiltRun) -> Option<Self> {
        let model = run.run.model();
        let period = 1.0 / run.rate_hz();
        let modes: Vec<_> = (0..model.modes.len())
            .map(|q| tandem::pwa_integrate::input_zoh(model, q, period))
            .collect();
        Self::new(certificate, &modes, &run.k(), period)
    }
}

/// The held-input certificate for up to `max_held` held ticks in a row,
/// from `tandem-synth certify --held` as [`crate::verify::certified_budget`] has it; None:
/// there is none.
pub fn held_certificate(
    scenario: &RebuiltRun,
    max_held: u64,
) -> Result<Option<HeldCertificate>, String> {
    let row = crate::verify::with_gain_args(scenario, |gain_args| {
        tandem_cli::certificate::held_rate(
            &tandem_cli::certificate::synth_beside_current_exe(),
            gain_args,
            max_held,
        )
    })?;
    let (Some(rate), Some(rows)) = (row.certified_rate, row.certificate_p) else {
        return Ok(None);
    };
    let n = rows.len();
    if rows.iter().any(|r| r.len() != n) {
        return Err(format!(
            "tandem-synth certify --held {max_held}: P is not square"
        ));
    }
    Ok(Some(HeldCertificate {
        max_held,
        rate,
        p: DMatrix::from_fn(n, n, |i, j| rows[i][j]),
    }))
}

/// The held-input certificate's bound on the recorded run `info` describes,
/// whose longest held run is `max_held`, from a pass over the file (the
/// certificate is known once a first pass has found that run): memory
/// does not grow with the run.
pub fn of_file(path: &Path, info: &FileInfo, max_held: u64) -> Result<HeldCurve, String> {
    let run = crate::verify::rebuild(info)?;
    let certificate = held_certificate(&run, max_held)?
        .ok_or_else(|| format!("the gain has no held-input certificate for {max_held} in a row"))?;
    let maps = HeldMaps::of_run(&certificate, &run)
        .ok_or("the held-input certificate's P does not fit the model")?;
    let bound = HeldBound::new(maps, run.run.model().n_states());
    let mut pairing = Pairing::new(bound, run.rate_hz());
    tandem_format::read::read(path, &run.fields, &mut pairing).map_err(|e| e.to_string())?;
    pairing.end().0.finish()
}

/// The N a run's held bound is made for, its longest held run, where the
/// held-input certificate is what `verify` judges it by: answers held, the
/// object covered, every held run within N_max, no tick in safe mode.
pub fn held_run_to_bound(timing: &Envelope) -> Option<u64> {
    let held = timing.longest_held_run;
    let within = timing.max_held.is_some_and(|n| held <= n);
    (held > 0 && within && timing.object_certified && timing.longest_safe_run == 0).then_some(held)
}

/// g_m = max over modes of ||H_q^m G_q|| from the Euclidean norm into the
/// P-norm, m = 0..max_held.
fn drive_gains(maps: &[TickMaps], p: &DMatrix<f64>, max_held: usize) -> Vec<f64> {
    let mut gains = vec![0.0f64; max_held + 1];
    for tick in maps {
        let mut product = tick.drive_step.clone();
        for gain in gains.iter_mut() {
            let squared = (product.transpose() * p * &product).symmetric_eigenvalues();
            *gain = gain.max(squared.max().max(0.0).sqrt());
            product = &tick.held * product;
        }
    }
    gains
}

/// The bound since the last on-time tick.
#[derive(Debug, Clone)]
struct Block {
    /// B_b.
    start: f64,
    /// Ticks since it.
    elapsed: usize,
    /// |d| of each held tick since it.
    steps: Vec<f64>,
}

/// The held bound of one run, tick by tick, against its recorded error.
#[derive(Debug, Clone)]
pub struct HeldBound {
    maps: HeldMaps,
    block: Option<Block>,
    last_drive: Option<InputVector>,
    /// Why the bound stops (a tick it cannot bound).
    broken: Option<String>,
    points: Downsampled,
    /// The largest recorded |e| above the bound: |e|, the bound, its time.
    above: Option<(f64, f64, f64)>,
    first_above: Option<f64>,
    state_high: f64,
    /// n: the error's states in a recorded error vector.
    states: usize,
}

impl HeldBound {
    /// `states`: n, the model's state count.
    pub fn new(maps: HeldMaps, states: usize) -> Self {
        Self {
            maps,
            block: None,
            last_drive: None,
            broken: None,
            points: Downsampled::default(),
            above: None,
            first_above: None,
            state_high: 0.0,
            states,
        }
    }

    /// The bound on ||z_k||_P at the tick `elapsed` ticks after the block's
    /// start, every tick between held.
    fn bound(&self, block: &Block, elapsed: usize) -> f64 {
        let gains = &self.maps.drive_gains;
        let forced: f64 = (block.steps.iter().enumerate())
            .map(|(i, d)| gains[elapsed - 2 - i] * d)
            .sum();
        self.maps.decay_per_tick.powi(elapsed as i32) * block.start + forced
    }

    fn stop(&mut self, why: String) {
        if self.block.is_some() && self.broken.is_none() {
            self.broken = Some(why);
        }
    }

    fn judge(&mut self, t: f64, error: f64, bound: f64) {
        self.maps.summary.ticks += 1;
        self.maps.summary.final_bound = bound;
        self.points.push(t, bound);
        if error > bound {
            self.first_above.get_or_insert(t);
            if self.above.is_none_or(|(highest, _, _)| error > highest) {
                self.above = Some((error, bound, t));
            }
        }
    }

    /// The bound drawn, or why there is none.
    pub fn finish(self) -> Result<HeldCurve, String> {
        if let Some(why) = self.broken {
            return Err(why);
        }
        if self.block.is_none() {
            return Err("no answer was on time".into());
        }
        let above = self.above.map(|(highest, bound, _)| AboveBound {
            from: self.first_above.expect("an error above has a first"),
            highest,
            judged: AgainstBound::judge(highest, bound, self.state_high),
        });
        let mut summary = self.maps.summary;
        summary.above_from_s = above.map(|a| a.from);
        summary.inside = above.is_none_or(|a| a.round_off());
        Ok(HeldCurve {
            summary,
            points: self.points,
            above,
        })
    }
}

/// The held bound as Fig. 6 draws it.
#[derive(Debug, Clone)]
pub struct HeldCurve {
    pub summary: HeldErrorBound,
    pub points: Downsampled,
    pub above: Option<AboveBound>,
}

impl PairedTicks for HeldBound {
    fn tick(&mut self, master: &MasterTick, answer: &Answer) {
        self.state_high = self.state_high.max(master.x.amax());
        let step = self.last_drive.map(|last| (last - master.u).norm());
        self.last_drive = Some(master.u);
        if self.broken.is_some() {
            return;
        }
        let held = answer.timing.held;
        let (t, error) = (answer.error.t, answer.error.norm);
        let Some(mut block) = self.block.take() else {
            if !held {
                let start = self.maps.start(&answer.error.e.as_slice()[..self.states]);
                self.maps.summary.t0 = t;
                self.judge(t, error, start * self.maps.error_per_norm);
                self.block = Some(Block {
                    start,
                    elapsed: 0,
                    steps: Vec::new(),
                });
            }
            return;
        };
        block.elapsed += 1;
        let z = self.bound(&block, block.elapsed);
        self.judge(t, error, z * self.maps.error_per_norm);
        if !held {
            block = Block {
                start: z,
                elapsed: 0,
                steps: Vec::new(),
            };
        } else if block.steps.len() + 1 >= self.maps.drive_gains.len() {
            self.block = Some(block);
            return self.stop(format!(
                "tick {}: more than {} held in a row",
                master.seq, self.maps.summary.max_held
            ));
        } else {
            block.steps.push(step.unwrap_or(0.0));
        }
        self.block = Some(block);
    }

    fn skip(&mut self, tick: u64, reason: &str) {
        self.stop(format!("tick {tick}: {reason}"));
    }

    fn safe(&mut self, tick: u64, _answer: Option<&Answer>) {
        self.stop(format!(
            "tick {tick}: the slave was in safe mode (the master's missed ticks are outside the error's model)"
        ));
    }

    fn restart(&mut self) {
        self.stop("a new master stream starts".into());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::tests::recorded;
    use tandem::Config;
    use tandem::gains::K_PAPER;
    use tandem::loop_sim::LoopSimulation;
    use tandem::run_config::RunConfig;
    use tandem_synth::sampled::{LoopMaps, held_decay_rate};

    const PERIOD: f64 = 1e-3;

    fn run(seconds: f64) -> RunConfig {
        let mut config = Config::default();
        config.timing.duration_s = seconds;
        RunConfig::of_plant_file(config).unwrap()
    }

    fn gain() -> DMatrix<f64> {
        DMatrix::from_row_slice(1, 4, &K_PAPER)
    }

    /// The paper's object and K: its zero-order-hold maps and the
    /// held-input certificate for up to `max_held` in a row, as
    /// `tandem-synth certify --held` solves it.
    fn paper_maps(max_held: u64, rate_scale: f64) -> HeldMaps {
        let model = run(1.0).model().clone();
        let maps = LoopMaps::of_model(&model, &gain(), PERIOD);
        let (rate, p) = held_decay_rate(&maps, max_held as usize).unwrap().unwrap();
        let certificate = HeldCertificate {
            max_held,
            rate: rate * rate_scale,
            p,
        };
        HeldMaps::new(&certificate, &maps.modes, &gain(), PERIOD).unwrap()
    }

    /// Held runs of `length` every `every` ticks from tick 3.
    fn held_runs(length: u64, every: u64, seconds: f64) -> Vec<u64> {
        let ticks = (seconds / PERIOD) as u64;
        (3..ticks)
            .step_by(every as usize)
            .flat_map(|start| start..start + length)
            .collect()
    }

    fn bound_of(maps: HeldMaps, held: &[u64], seconds: f64) -> Result<HeldCurve, String> {
        let mut bound = HeldBound::new(maps, 4);
        for tick in LoopSimulation::replaying_held(&run(seconds), &gain(), held.iter().copied()) {
            let (master, answer) = recorded(&tick, held.contains(&tick.k));
            bound.tick(&master, &answer);
        }
        bound.finish()
    }

    #[test]
    fn every_tick_of_held_runs_up_to_n_lies_under_the_bound() {
        for (n, every) in [(1, 7), (12, 40), (40, 90), (150, 400)] {
            let held = held_runs(n, every, 4.0);
            let curve = bound_of(paper_maps(n, 1.0), &held, 4.0).unwrap();
            assert!(curve.above.is_none(), "N {n}: {:?}", curve.above);
            assert!(curve.summary.inside);
            assert_eq!(curve.summary.ticks, 4001);
            assert_eq!(curve.summary.max_held, n);
        }
    }

    #[test]
    fn a_rate_the_certificate_does_not_give_is_broken_by_the_error() {
        let held = held_runs(12, 40, 4.0);
        let curve = bound_of(paper_maps(12, 3.0), &held, 4.0).unwrap();
        let above = curve
            .above
            .expect("three times the certified rate is too fast");
        assert!(!above.round_off(), "{above:?}");
        assert!(!curve.summary.inside);
        assert_eq!(curve.summary.above_from_s, Some(above.from));
    }

    #[test]
    fn the_drive_s_steps_over_held_ticks_raise_the_bound() {
        let maps = paper_maps(12, 1.0);
        assert!(maps.drive_gains.iter().all(|g| *g > 0.0));
        let held = held_runs(12, 40, 2.0);
        let with = bound_of(maps.clone(), &held, 2.0).unwrap().points.points();
        let without = bound_of(maps, &[], 2.0).unwrap().points.points();
        let last = |points: &[(f64, f64)]| points.last().unwrap().1;
        assert!(
            last(&with) > last(&without),
            "{} {}",
            last(&with),
            last(&without)
        );
    }

    #[test]
    fn a_run_the_certificate_does_not_cover_gets_no_bound_and_says_why() {
        let longer = held_runs(13, 40, 1.0);
        let why = bound_of(paper_maps(12, 1.0), &longer, 1.0).unwrap_err();
        assert!(why.contains("more than 12 held in a row"), "{why}");
        let mut bound = HeldBound::new(paper_maps(1, 1.0), 4);
        let mut ticks = LoopSimulation::new(&run(0.1), &gain()).map(|t| recorded(&t, false));
        let (master, answer) = ticks.next().unwrap();
        bound.tick(&master, &answer);
        bound.safe(1, None);
        let why = bound.clone().finish().unwrap_err();
        assert!(
            why.starts_with("tick 1: the slave was in safe mode"),
            "{why}"
        );
        let mut lost = HeldBound::new(paper_maps(1, 1.0), 4);
        lost.tick(&master, &answer);
        lost.skip(1, "master sample not recorded");
        assert_eq!(
            lost.finish().unwrap_err(),
            "tick 1: master sample not recorded"
        );
        let none = HeldBound::new(paper_maps(1, 1.0), 4);
        assert_eq!(none.finish().unwrap_err(), "no answer was on time");
    }
}
