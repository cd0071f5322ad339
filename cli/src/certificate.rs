//! The loop certificate as `tandem-synth certify --json` writes it and
//! `verify` and the soak read it: one type on both sides of the process
//! boundary, so a renamed field fails to compile instead of reading `None`;
//! and the one helper that runs `tandem-synth` for a held-tick budget.

use serde::{Deserialize, Serialize};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The loop part of `tandem-synth certify --json`: only what was asked for
/// is present (`--sampled`, `--held`, `--max-held-for-rate`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopCertificate {
    pub loop_rate_hz: f64,
    /// `--sampled`: the decay rate with every answer on time (1/s); inner
    /// None: no common quadratic P even at rate 0.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub sampled_decay_rate: Option<Option<f64>>,
    /// `--sampled`: the certificate's P, row by row.
    #[serde(
        rename = "sampled_certificate_P",
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub sampled_certificate_p: Option<Option<Vec<Vec<f64>>>>,
    /// `--held N,...`: the rate certified with at most N consecutive held
    /// ticks, in the order asked.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held: Vec<HeldRate>,
    /// `--max-held-for-rate R`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_held_for_rate: Option<MaxHeld>,
}

/// A field that is there, even as `null`, is Some.
fn present<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldRate {
    pub max_held: u64,
    /// None: not certified even at rate 0.
    pub certified_rate: Option<f64>,
    /// Its P on z = [e; s c], row by row: what the report's bound under
    /// held ticks steps.
    #[serde(
        rename = "certificate_P",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub certificate_p: Option<Vec<Vec<f64>>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaxHeld {
    /// The decay rate asked for (1/s).
    pub rate: f64,
    /// The most consecutive held ticks that still certify it; None: not
    /// even with every answer on time.
    pub max_held: Option<u64>,
    /// The largest N searched.
    pub limit: u64,
}

/// What a gain is certified for in the loop as it runs: the on-time
/// sampled rate and its P's overshoot, the rate held ticks may cost (half
/// of it unless given), and N_max at that rate. None where there is no
/// certificate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HeldBudget {
    pub on_time_rate: Option<f64>,
    /// sqrt(cond P) of the on-time certificate: with every answer on time,
    /// |e(t_k)| <= overshoot e^(-on_time_rate t_k) |e(0)|.
    pub on_time_overshoot: Option<f64>,
    pub rate: Option<f64>,
    pub max_held: Option<u64>,
}

/// `tandem-synth` beside the running binary (as the release build puts them).
pub fn synth_beside_current_exe() -> PathBuf {
    crate::beside_current_exe().join("tandem-synth")
}

/// `SYNTH certify GAIN-ARGS --json EXTRA`, its output read as the loop
/// certificate; the error names the binary and what it said.
pub fn certify(
    synth: &Path,
    gain: &[OsString],
    extra: &[String],
) -> Result<LoopCertificate, String> {
    let out = Command::new(synth)
        .arg("certify")
        .args(gain)
        .arg("--json")
        .args(extra)
        .output()
        .map_err(|e| format!("cannot run {} (N_max needs it): {e}", synth.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{} certify failed: {}",
            synth.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| format!("tandem-synth certify --json: {e}"))
}

/// The held-tick budget of the gain `gain` names: the on-time sampled rate,
/// then N_max at `rate` (default half the on-time rate).
pub fn held_budget(
    synth: &Path,
    gain: &[OsString],
    rate: Option<f64>,
) -> Result<HeldBudget, String> {
    let sampled = certify(synth, gain, &["--sampled".into()])?;
    let on_time_rate = sampled.sampled_decay_rate.flatten();
    let on_time_overshoot = sampled
        .sampled_certificate_p
        .flatten()
        .and_then(|p| overshoot(&p));
    let Some(rate) = rate.or(on_time_rate.map(|r| r / 2.0)) else {
        return Ok(HeldBudget {
            on_time_rate,
            on_time_overshoot,
            rate: None,
            max_held: None,
        });
    };
    let held = certify(
        synth,
        gain,
        &["--max-held-for-rate".into(), rate.to_string()],
    )?;
    Ok(HeldBudget {
        on_time_rate,
        on_time_overshoot,
        rate: Some(rate),
        max_held: held.max_held_for_rate.and_then(|m| m.max_held),
    })
}

/// The held-input certificate of the gain `gain` names for up to
/// `max_held` held ticks in a row, with its P.
pub fn held_rate(synth: &Path, gain: &[OsString], max_held: u64) -> Result<HeldRate, String> {
    let found = certify(synth, gain, &["--held".into(), max_held.to_string()])?;
    (found.held.into_iter().next())
        .ok_or_else(|| format!("{} certify --held {max_held} gave no row", synth.display()))
}

/// sqrt(cond P) of a certificate's P given row by row: how far |e| may
/// grow before the P-norm's decay shows. None unless P is square,
/// symmetric and positive definite.
pub fn overshoot(rows: &[Vec<f64>]) -> Option<f64> {
    let n = rows.len();
    if n == 0 || rows.iter().any(|r| r.len() != n) {
        return None;
    }
    let p = nalgebra::DMatrix::from_fn(n, n, |i, j| rows[i][j]);
    let scale = p.amax().max(f64::MIN_POSITIVE);
    if (&p - p.transpose()).amax() > 1e-9 * scale {
        return None;
    }
    let eigen = p.symmetric_eigenvalues();
    let (low, high) = (eigen.min(), eigen.max());
    (low > 0.0 && high.is_finite()).then(|| (high / low).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overshoot_is_the_root_of_p_s_condition_number() {
        let p = vec![vec![4.0, 0.0], vec![0.0, 1.0]];
        assert_eq!(overshoot(&p), Some(2.0));
        assert_eq!(
            overshoot(&[vec![1.0, 2.0], vec![2.0, 1.0]]),
            None,
            "indefinite"
        );
        assert_eq!(
            overshoot(&[vec![1.0, 1.0], vec![0.0, 1.0]]),
            None,
            "not symmetric"
        );
        assert_eq!(overshoot(&[vec![1.0, 0.0]]), None, "not square");
        assert_eq!(overshoot(&[]), None);
    }

    #[test]
    fn only_what_was_asked_is_written_and_a_null_reads_as_asked() {
        let bare = LoopCertificate {
            loop_rate_hz: 1000.0,
            sampled_decay_rate: None,
            sampled_certificate_p: None,
            held: vec![],
            max_held_for_rate: None,
        };
        assert_eq!(
            serde_json::to_string(&bare).unwrap(),
            r#"{"loop_rate_hz":1000.0}"#
        );
        let none_found: LoopCertificate = serde_json::from_str(
            r#"{"loop_rate_hz": 1000.0, "sampled_decay_rate": null, "K": [1, 2]}"#,
        )
        .unwrap();
        assert_eq!(none_found.sampled_decay_rate, Some(None));
        let asked = LoopCertificate {
            sampled_decay_rate: Some(Some(0.78)),
            max_held_for_rate: Some(MaxHeld {
                rate: 0.39,
                max_held: Some(195),
                limit: 2000,
            }),
            ..bare
        };
        let text = serde_json::to_string(&asked).unwrap();
        assert_eq!(
            serde_json::from_str::<LoopCertificate>(&text).unwrap(),
            asked
        );
    }

    #[test]
    fn a_missing_synth_is_named() {
        let why = held_budget(Path::new("/no/such/tandem-synth"), &[], None).unwrap_err();
        assert!(why.starts_with("cannot run /no/such/tandem-synth"), "{why}");
    }
}
