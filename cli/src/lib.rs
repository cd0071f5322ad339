//! What every Tandem binary's command line shares, with nothing of the
//! runtime (`tandem-synth` uses it without iceoryx2): one exit-code scheme
//! and the `main` that applies it ([`exit`]), output files checked before
//! a run ([`output`]), the flags that choose a gain ([`gain`]), a status
//! line for long work ([`status`]), and the loop certificate `tandem-synth`
//! writes and other binaries read ([`certificate`]).

pub mod certificate;
pub mod exit;
pub mod gain;
pub mod output;
pub mod status;

pub use exit::{Exit, Failure, run_main};
pub use gain::GainArgs;
pub use output::check_output;
pub use status::StatusLine;

/// The directory of the running executable: where a binary finds its
/// siblings (`tandem-synth` for a certificate, the soak's processes).
pub fn beside_current_exe() -> std::path::PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(std::path::Path::to_path_buf))
        .unwrap_or_else(|| std::path::PathBuf::from("."))
}
