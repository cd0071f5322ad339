//! What every certificate check shares: decoding symmetric matrices from a
//! decision vector, eigenvalue margins computed by nalgebra alone, and the
//! closed-loop spectra.

use nalgebra::{DMatrix, Matrix4, RowVector4};
use serde::{Deserialize, Serialize};
use tandem::integrate::Discretization;
use tandem::{Gain, Mode, Plant};

/// Strict LMIs are imposed as `M <= -MARGIN I` (and `S >= MARGIN I`).
pub const MARGIN: f64 = 1e-6;
/// Number of free entries of a symmetric 4×4 matrix.
pub const SYM4: usize = 10;

/// The number of free entries of a symmetric `n`×`n` matrix.
pub fn triangle(n: usize) -> usize {
    n * (n + 1) / 2
}

/// The symmetric `n`×`n` matrix whose upper triangle, row by row, is `x`.
pub fn symmetric(n: usize, x: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(n, n);
    let mut next = 0;
    for i in 0..n {
        for j in i..n {
            m[(i, j)] = x[next];
            m[(j, i)] = x[next];
            next += 1;
        }
    }
    m
}

/// The symmetric 4×4 matrix whose upper triangle, row by row, is `x[..10]`.
pub fn sym4(x: &[f64]) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    let mut next = 0;
    for i in 0..4 {
        for j in i..4 {
            m[(i, j)] = x[next];
            m[(j, i)] = x[next];
            next += 1;
        }
    }
    m
}

pub fn row4(x: &[f64]) -> RowVector4<f64> {
    RowVector4::new(x[0], x[1], x[2], x[3])
}

pub fn to_dmatrix(m: &Matrix4<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(4, 4, |i, j| m[(i, j)])
}

/// One checked inequality: `max_eigenvalue < 0` passes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Margin {
    pub name: String,
    pub max_eigenvalue: f64,
}

/// The outcome of rebuilding every LMI of a certificate from its variables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    pub margins: Vec<Margin>,
    /// Any failed consistency condition that is not an eigenvalue (e.g. a gain bound).
    pub violations: Vec<String>,
}

impl CheckReport {
    pub fn new() -> Self {
        Self {
            margins: Vec::new(),
            violations: Vec::new(),
        }
    }

    /// Records `m < 0`.
    pub fn negative(&mut self, name: impl Into<String>, m: &DMatrix<f64>) {
        let sym = (m + m.transpose()) * 0.5;
        self.margins.push(Margin {
            name: name.into(),
            max_eigenvalue: sym.symmetric_eigenvalues().max(),
        });
    }

    pub fn passed(&self) -> bool {
        self.violations.is_empty() && self.margins.iter().all(|m| m.max_eigenvalue < 0.0)
    }

    pub fn worst(&self) -> Option<&Margin> {
        self.margins
            .iter()
            .max_by(|a, b| a.max_eigenvalue.total_cmp(&b.max_eigenvalue))
    }

    /// One line per checked inequality, for people.
    pub fn describe(&self) -> String {
        let mut out = String::new();
        for m in &self.margins {
            let verdict = if m.max_eigenvalue < 0.0 {
                "ok"
            } else {
                "FAILS"
            };
            out.push_str(&format!(
                "  {:<28} max eigenvalue {:>12.4e}  {verdict}\n",
                m.name, m.max_eigenvalue
            ));
        }
        for v in &self.violations {
            out.push_str(&format!("  FAILS: {v}\n"));
        }
        out
    }
}

impl Default for CheckReport {
    fn default() -> Self {
        Self::new()
    }
}

/// Largest real part of the eigenvalues of A_q + B K, per mode.
pub fn spectral_abscissae(plant: &Plant, k: &Gain) -> [f64; 2] {
    Mode::ALL.map(|mode| {
        let closed = plant.a(mode) + plant.input_matrix() * k;
        closed
            .complex_eigenvalues()
            .iter()
            .map(|l| l.re)
            .fold(f64::NEG_INFINITY, f64::max)
    })
}

/// Spectral radius of the sampled error dynamics Φ_q + Γ_q K per mode, at
/// the loop period: the continuous LMIs ignore sampling, and a gain that is
/// too large is unstable in the digital loop however good its certificate.
pub fn sampled_spectral_radii(plant: &Plant, k: &Gain, period: f64) -> [f64; 2] {
    Mode::ALL.map(|mode| {
        let step = Discretization::new(plant, mode, period);
        let closed = step.phi + step.gamma_input * k;
        closed
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sym4_fills_both_triangles() {
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        let m = sym4(&x);
        assert_eq!(m, m.transpose());
        assert_eq!(m[(0, 3)], 4.0);
        assert_eq!(m[(3, 3)], 10.0);
    }
}
