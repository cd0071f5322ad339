//! The decay-rate bisection every certificate and synthesis shares: the
//! largest rate at which a problem is feasible, to a relative tolerance.

use crate::sdp::SdpError;

/// S (or P) is kept within I <= S <= COND_BOUND I: the certificate's
/// overshoot factor sqrt(cond) stays at most 1e3, and the problem bounded.
pub const COND_BOUND: f64 = 1e6;
/// Relative tolerance of the decay-rate bisections.
pub const BISECTION_RELATIVE_TOLERANCE: f64 = 1e-4;

/// Bisection for the largest alpha for which `feasible(alpha)` holds, from
/// `lo` (known feasible) up; `hi` doubles until infeasible first.
pub fn bisect_largest<T>(
    mut feasible: impl FnMut(f64) -> Result<Option<T>, SdpError>,
    start: f64,
    ceiling: f64,
) -> Result<Option<(f64, T)>, SdpError> {
    let mut best = match feasible(start)? {
        Some(found) => (start, found),
        None => return Ok(None),
    };
    let mut hi = (start * 2.0).max(1e-3).min(ceiling);
    while hi < ceiling {
        match feasible(hi)? {
            Some(found) => {
                best = (hi, found);
                hi = (hi * 2.0).min(ceiling);
            }
            None => break,
        }
    }
    if hi >= ceiling
        && let Some(found) = feasible(ceiling)?
    {
        return Ok(Some((ceiling, found)));
    }
    let mut lo = best.0;
    while hi - lo > BISECTION_RELATIVE_TOLERANCE * lo.max(1e-12) {
        let mid = 0.5 * (lo + hi);
        match feasible(mid)? {
            Some(found) => {
                best = (mid, found);
                lo = mid;
            }
            None => hi = mid,
        }
    }
    Ok(Some(best))
}
