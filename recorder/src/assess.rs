//! A recorded file read once for what `report` and `verify` say of it:
//! its figures and curves, or its verdict.

use std::path::Path;
use tandem_analysis::completeness::{Completeness, Extent};
use tandem_analysis::figures::{Figures, Metrics};
use tandem_analysis::held_bound::{self, held_run_to_bound};
use tandem_analysis::plots::Curves;
use tandem_analysis::signals::Signals;
use tandem_analysis::verify::{self, Judgement, Verifier, VerifyError};
use tandem_cli::Failure;
use tandem_format::read::{self, FileInfo, ReadError, Visit};
use tandem_format::ticks::ChannelFields;

/// A file that cannot be read is exit 2, naming it.
pub fn unreadable(e: ReadError) -> Failure {
    match e {
        ReadError::Io { .. }
        | ReadError::NotMcap { .. }
        | ReadError::NotTandem { .. }
        | ReadError::BadMessage { .. } => Failure::usage(e),
    }
}

/// A recording's header, then one pass over it into `visit` (made from
/// the header and its channels' fields: the family's, or its model's).
pub fn read_into<V: Visit>(
    path: &Path,
    visit: impl FnOnce(&FileInfo, &ChannelFields) -> V,
) -> Result<(FileInfo, V), Failure> {
    let header = read::header(path).map_err(unreadable)?;
    let fields = ChannelFields::of_file(&header).map_err(Failure::usage)?;
    let mut visit = visit(&header, &fields);
    let info = read::read(path, &fields, &mut visit).map_err(unreadable)?;
    Ok((info, visit))
}

/// The judgement of one file: unreadable when it cannot be read or lacks
/// what a replay needs; Err only when the certificate's figures cannot be
/// had (the tool is broken, not the file).
pub fn judge(path: &Path) -> Result<Judgement, Failure> {
    let (info, verifier) = match read_into(path, |header, _| Verifier::new(header)) {
        Ok(read) => read,
        Err(failure) => return Ok(Judgement::unreadable(path, failure.message)),
    };
    match verifier.finish(&info, verify::certified_budget) {
        Ok(verdict) => Ok(Judgement::Judged(Box::new(verdict))),
        Err(VerifyError::Unreplayable(why)) => Ok(Judgement::unreadable(
            path,
            format!("{}: {why}", path.display()),
        )),
        Err(VerifyError::Budget(why)) => {
            Err(Failure::runtime(format!("{}: {why}", path.display())))
        }
    }
}

/// One file's figures, curves and verdict, from one pass over it.
pub fn report_on(path: &Path) -> Result<(Metrics, Curves), Failure> {
    let (info, visit) = read_into(path, |header, fields| {
        let curves = Curves::of_signals(Signals::of_fields(fields));
        (
            (Figures::default(), Extent::default()),
            (curves, Verifier::new(header)),
        )
    })?;
    let ((figures, extent), (curves, verifier)) = visit;
    let completeness = Completeness::of(&info, &extent);
    if !completeness.complete {
        eprintln!(
            "tandem-recorder: warning: {} is {}; reporting its intact part",
            tandem::printable::path(path),
            tandem::printable::text(&completeness.describe())
        );
    }
    let metrics = figures.metrics(&info).with_completeness(completeness);
    // A file a replay cannot use still gets its figures.
    let Ok(verdict) = verifier.finish(&info, verify::certified_budget) else {
        return Ok((metrics, curves));
    };
    let metrics = metrics.with_verdict(&verdict);
    match held_run_to_bound(&verdict.timing).map(|n| held_bound::of_file(path, &info, n)) {
        Some(Ok(held)) => {
            let metrics = metrics.with_held_bound(Ok(&held.summary));
            let mut curves = curves;
            curves.held_bound = Some(held);
            Ok((metrics, curves))
        }
        Some(Err(why)) => Ok((metrics.with_held_bound(Err(why)), curves)),
        None => Ok((metrics, curves)),
    }
}
