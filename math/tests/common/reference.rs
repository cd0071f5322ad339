//! An independent reference: classical RK4 with a fine step on the equations
//! of motion written from forces (not from the model's matrices), in plain
//! arrays. The step straddling the kink of g loses only O(h^2) locally.

use tandem::PlantParams;

pub type Arr = [f64; 4];

/// s' from Newton's law: m1 p1'' = -k(p1-p2) - c(v1-v2) - c1 v1 + input,
/// m2 p2'' = k(p1-p2) + c(v1-v2) - k2 max(0, p2 - d2).
pub fn field(p: &PlantParams, s: &Arr, input: f64) -> Arr {
    let [p1, v1, p2, v2] = *s;
    let spring = p.k * (p1 - p2) + p.c * (v1 - v2);
    let contact = p.k2 * (p2 - p.d2).max(0.0);
    [
        v1,
        (-spring - p.c1 * v1 + input) / p.m1,
        v2,
        (spring - contact) / p.m2,
    ]
}

fn axpy(s: &Arr, h: f64, d: &Arr) -> Arr {
    [
        s[0] + h * d[0],
        s[1] + h * d[1],
        s[2] + h * d[2],
        s[3] + h * d[3],
    ]
}

/// Integrates over `duration` with `input` held, in `substeps` RK4 steps.
pub fn rk4(p: &PlantParams, s: &Arr, input: f64, duration: f64, substeps: usize) -> Arr {
    let h = duration / substeps as f64;
    let mut s = *s;
    for _ in 0..substeps {
        let k1 = field(p, &s, input);
        let k2 = field(p, &axpy(&s, h / 2.0, &k1), input);
        let k3 = field(p, &axpy(&s, h / 2.0, &k2), input);
        let k4 = field(p, &axpy(&s, h, &k3), input);
        for i in 0..4 {
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    s
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
