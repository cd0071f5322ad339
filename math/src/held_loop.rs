//! The loop's error over one tick on z = [e_k; s c_{k-1}], c = v - u the
//! correction the plant got (docs/model.md, "Late answers, held input"):
//! one definition for the held-input certificate that is made of these
//! maps and for the report's bound that steps them, so the bound drawn is
//! the certificate's.

use nalgebra::DMatrix;

/// The scale of the held correction in z: s = 1 / max(1, |K|), so that
/// one bound on P suits every gain.
pub fn correction_scale(k: &DMatrix<f64>) -> f64 {
    1.0 / k.norm().max(1.0)
}

/// One mode's maps of z over a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct TickMaps {
    /// An on-time answer, c_k = K e_k: R = [[Phi + Gam K, 0], [s K, 0]].
    pub on_time: DMatrix<f64>,
    /// A held answer, c_k = c_{k-1} + d_k: H = [[Phi, Gam / s], [0, I]].
    pub held: DMatrix<f64>,
    /// What a held tick's drive step d_k = u_{k-1} - u_k adds: [Gam; s I].
    pub drive_step: DMatrix<f64>,
}

impl TickMaps {
    /// From the mode's zero-order-hold maps Phi (n x n), Gam (n x m) and
    /// the gain K (m x n).
    pub fn new(phi: &DMatrix<f64>, gam: &DMatrix<f64>, k: &DMatrix<f64>) -> Self {
        let (m, n) = k.shape();
        let s = correction_scale(k);
        let mut on_time = DMatrix::zeros(n + m, n + m);
        on_time.view_mut((0, 0), (n, n)).copy_from(&(phi + gam * k));
        on_time.view_mut((n, 0), (m, n)).copy_from(&(k * s));
        let mut held = DMatrix::zeros(n + m, n + m);
        held.view_mut((0, 0), (n, n)).copy_from(phi);
        held.view_mut((0, n), (n, m)).copy_from(&(gam / s));
        held.view_mut((n, n), (m, m)).fill_with_identity();
        let mut drive_step = DMatrix::zeros(n + m, m);
        drive_step.view_mut((0, 0), (n, m)).copy_from(gam);
        drive_step
            .view_mut((n, 0), (m, m))
            .copy_from(&(DMatrix::identity(m, m) * s));
        Self {
            on_time,
            held,
            drive_step,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_tick_keeps_the_correction_and_adds_the_drive_step() {
        let phi = DMatrix::from_row_slice(2, 2, &[0.9, 0.1, -0.1, 0.95]);
        let gam = DMatrix::from_row_slice(2, 1, &[0.01, 0.1]);
        let k = DMatrix::from_row_slice(1, 2, &[-3.0, -4.0]);
        let maps = TickMaps::new(&phi, &gam, &k);
        let s = correction_scale(&k);
        assert_eq!(s, 0.2);
        let (e, c_before, d) = (DMatrix::from_column_slice(2, 1, &[0.3, -0.2]), 0.7, 0.05);
        let z = DMatrix::from_column_slice(3, 1, &[e[0], e[1], s * c_before]);
        let next = &maps.held * &z + &maps.drive_step * d;
        let c = c_before + d;
        let e_next = &phi * &e + &gam * c;
        assert!((next.rows(0, 2) - e_next).abs().max() < 1e-15);
        assert!((next[2] - s * c).abs() < 1e-15);
        let on_time = &maps.on_time * &z;
        let c = (&k * &e)[0];
        assert!((on_time.rows(0, 2) - (&phi * &e + &gam * c)).abs().max() < 1e-15);
        assert!((on_time[2] - s * c).abs() < 1e-15);
    }
}
