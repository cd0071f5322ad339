//! A small LMI front end to Clarabel: each LMI is given as a function from the
//! decision vector to a symmetric matrix, affine in it. The coefficient
//! matrices are read off that function, so the same code that builds an LMI
//! for the solver rebuilds it from a solution for the independent check.

use crate::progress::Progress;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultInfo, DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, PSDTriangleConeT,
    SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;

/// One LMI at one decision vector: `matrix <= -margin I`.
#[derive(Debug, Clone)]
pub struct Constraint {
    pub name: String,
    pub matrix: DMatrix<f64>,
    pub margin: f64,
}

/// Builds every LMI of a problem from a decision vector, affine in it.
pub type System<'a> = Box<dyn Fn(&[f64]) -> Vec<Constraint> + 'a>;

/// minimize c^T x subject to LMIs and |x_i| <= bound.
pub struct Problem<'a> {
    pub n_vars: usize,
    pub objective: Vec<f64>,
    pub system: System<'a>,
    /// Box bound on every variable: keeps the feasible set bounded.
    pub bound: Option<f64>,
}

/// What the solver returned.
#[derive(Debug, Clone)]
pub struct Solution {
    pub x: Vec<f64>,
    pub status: SolverStatus,
    pub iterations: u32,
    pub solve_time_s: f64,
}

impl Solution {
    pub fn solved(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    }

    pub fn infeasible(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::PrimalInfeasible
                | SolverStatus::AlmostPrimalInfeasible
                | SolverStatus::DualInfeasible
                | SolverStatus::AlmostDualInfeasible
        )
    }

    pub fn status_name(&self) -> String {
        format!("{:?}", self.status)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SdpError {
    #[error("LMI `{name}` is not symmetric (asymmetry {asymmetry:e})")]
    NotSymmetric { name: String, asymmetry: f64 },
    #[error("Clarabel refused the problem: {0}")]
    Setup(String),
}

/// The upper triangle column by column, off-diagonals scaled by √2
/// (Clarabel's PSD triangle convention).
pub fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut out = Vec::with_capacity(n * (n + 1) / 2);
    for j in 0..n {
        for i in 0..=j {
            let scale = if i == j {
                1.0
            } else {
                std::f64::consts::SQRT_2
            };
            out.push(m[(i, j)] * scale);
        }
    }
    out
}

impl Problem<'_> {
    /// Solves with Clarabel. `s = b - A x` must lie in the cones: for each
    /// LMI, `s = svec(-M(x) - margin I)`, so column i of A is `svec(F_i)`.
    pub fn solve(&self) -> Result<Solution, SdpError> {
        self.solve_reporting(&Progress::silent())
    }

    /// As [`Problem::solve`], saying where it is on `progress`. The
    /// coefficients are read one variable at a time, so memory grows with
    /// the nonzeros, not with variables times LMIs.
    pub fn solve_reporting(&self, progress: &Progress) -> Result<Solution, SdpError> {
        let n = self.n_vars;
        let mut unit = vec![0.0; n];
        let at_zero = (self.system)(&unit);
        let mut b: Vec<f64> = Vec::new();
        let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
        let mut first_rows = Vec::with_capacity(at_zero.len());
        for lmi in &at_zero {
            let f0 = &lmi.matrix;
            let asymmetry = (f0 - f0.transpose()).abs().max();
            if asymmetry > 1e-9 * (1.0 + f0.abs().max()) {
                return Err(SdpError::NotSymmetric {
                    name: lmi.name.clone(),
                    asymmetry,
                });
            }
            let dim = f0.nrows();
            first_rows.push(b.len());
            let rhs = -f0 - DMatrix::<f64>::identity(dim, dim) * lmi.margin;
            b.extend(svec(&rhs));
            cones.push(PSDTriangleConeT(dim));
        }
        let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
        for var in 0..n {
            unit[var] = 1.0;
            let at_unit = (self.system)(&unit);
            unit[var] = 0.0;
            for ((lmi, f0), row0) in at_unit.iter().zip(&at_zero).zip(&first_rows) {
                let fi = &lmi.matrix - &f0.matrix;
                for (offset, value) in svec(&fi).into_iter().enumerate() {
                    if value != 0.0 {
                        ri.push(row0 + offset);
                        ci.push(var);
                        vi.push(value);
                    }
                }
            }
            progress.at(|| format!("reading the coefficients: variable {} of {n}", var + 1));
        }
        if let Some(bound) = self.bound {
            let row0 = b.len();
            for var in 0..n {
                ri.extend([row0 + 2 * var, row0 + 2 * var + 1]);
                ci.extend([var, var]);
                vi.extend([1.0, -1.0]);
                b.extend([bound, bound]);
            }
            cones.push(NonnegativeConeT(2 * n));
        }
        let a = CscMatrix::new_from_triplets(b.len(), n, ri, ci, vi);
        let p = CscMatrix::zeros((n, n));
        let settings = DefaultSettings {
            verbose: false,
            max_iter: 200,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &self.objective, &a, &b, &cones, settings)
            .map_err(|e| SdpError::Setup(e.to_string()))?;
        let report = progress.clone();
        solver.set_termination_callback(move |info: &DefaultInfo<f64>| {
            report.at(|| format!("Clarabel, iteration {}", info.iterations));
            false
        });
        solver.solve();
        let sol = &solver.solution;
        Ok(Solution {
            x: sol.x.clone(),
            status: sol.status,
            iterations: sol.iterations,
            solve_time_s: sol.solve_time,
        })
    }
}

/// What a phase-one solve says of a problem the main solve did not solve.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// No point meets every inequality with its margin: the least achievable
    /// largest eigenvalue over all of them is `least_violation`.
    Infeasible { least_violation: f64 },
    /// A point with every margin exists (the main solve had numerical trouble).
    Feasible { least_violation: f64 },
    /// Phase one did not finish either.
    Undecided { status: String },
}

impl Problem<'_> {
    /// Phase one: minimize t subject to every `M(x) <= t I` and t >= -1,
    /// always feasible, so its optimum decides feasibility robustly even
    /// where the main solve ends with InsufficientProgress.
    pub fn phase_one(&self) -> Result<Verdict, SdpError> {
        self.phase_one_reporting(&Progress::silent())
    }

    /// As [`Problem::phase_one`], saying where it is on `progress`.
    pub fn phase_one_reporting(&self, progress: &Progress) -> Result<Verdict, SdpError> {
        Ok(self.phase_one_point_reporting(progress)?.0)
    }

    /// Phase one's verdict, and its point when that meets every margin:
    /// a strictly feasible point that does not optimize the objective.
    pub fn phase_one_point(&self) -> Result<(Verdict, Option<Solution>), SdpError> {
        self.phase_one_point_reporting(&Progress::silent())
    }

    fn phase_one_point_reporting(
        &self,
        progress: &Progress,
    ) -> Result<(Verdict, Option<Solution>), SdpError> {
        let n = self.n_vars;
        let margin = self.system_margin().max(f64::MIN_POSITIVE);
        let solution = self.relaxed().solve_reporting(progress)?;
        if !solution.solved() {
            let status = solution.status_name();
            return Ok((Verdict::Undecided { status }, None));
        }
        let least_violation = solution.x[n];
        if least_violation > -margin {
            return Ok((Verdict::Infeasible { least_violation }, None));
        }
        let point = Solution {
            x: solution.x[..n].to_vec(),
            ..solution
        };
        Ok((Verdict::Feasible { least_violation }, Some(point)))
    }

    /// Every `M(x) <= t I`, t >= -1, minimizing t.
    fn relaxed(&self) -> Problem<'_> {
        let n = self.n_vars;
        let inner = &self.system;
        Problem {
            n_vars: n + 1,
            objective: {
                let mut c = vec![0.0; n + 1];
                c[n] = 1.0;
                c
            },
            system: Box::new(move |x: &[f64]| {
                let t = x[n];
                let mut out: Vec<Constraint> = inner(&x[..n])
                    .into_iter()
                    .map(|c| {
                        let dim = c.matrix.nrows();
                        Constraint {
                            name: c.name,
                            matrix: c.matrix - DMatrix::identity(dim, dim) * t,
                            margin: 0.0,
                        }
                    })
                    .collect();
                out.push(Constraint {
                    name: "t >= -1".into(),
                    matrix: DMatrix::from_element(1, 1, -1.0 - t),
                    margin: 0.0,
                });
                out
            }),
            bound: self.bound,
        }
    }

    /// The largest margin any inequality asks for.
    fn system_margin(&self) -> f64 {
        (self.system)(&vec![0.0; self.n_vars])
            .iter()
            .map(|c| c.margin)
            .fold(0.0, f64::max)
    }
}

/// Largest eigenvalue of a symmetric matrix, by nalgebra (not the solver).
pub fn max_eigenvalue(m: &DMatrix<f64>) -> f64 {
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues().max()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svec_scales_off_diagonals() {
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 3.0]);
        let v = svec(&m);
        assert_eq!(v.len(), 3);
        assert_eq!(v[0], 1.0);
        assert!((v[1] - 2.0 * std::f64::consts::SQRT_2).abs() < 1e-15);
        assert_eq!(v[2], 3.0);
    }

    #[test]
    fn solves_a_tiny_sdp() {
        // minimize x subject to [[x, 1], [1, x]] >= 0  ->  x = 1.
        let problem = Problem {
            n_vars: 1,
            objective: vec![1.0],
            system: Box::new(|x| {
                vec![Constraint {
                    name: "psd".into(),
                    matrix: -DMatrix::from_row_slice(2, 2, &[x[0], 1.0, 1.0, x[0]]),
                    margin: 0.0,
                }]
            }),
            bound: None,
        };
        let sol = problem.solve().unwrap();
        assert!(sol.solved(), "{:?}", sol.status);
        assert!((sol.x[0] - 1.0).abs() < 1e-6, "{}", sol.x[0]);
    }
}
