//! What every certificate check shares: decoding symmetric matrices from a
//! decision vector, and eigenvalue margins computed by nalgebra alone.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Strict LMIs are imposed as `M <= -MARGIN I` (and `S >= MARGIN I`).
pub const MARGIN: f64 = 1e-6;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_symmetric_matrix_fills_both_triangles() {
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        let m = symmetric(4, &x);
        assert_eq!(m, m.transpose());
        assert_eq!(m[(0, 3)], 4.0);
        assert_eq!(m[(3, 3)], 10.0);
        assert_eq!(triangle(4), 10);
    }
}
