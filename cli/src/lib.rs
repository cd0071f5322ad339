//! What every Tandem binary's command line shares, with nothing of the
//! runtime (`tandem-synth` uses it without iceoryx2): one exit-code scheme
//! and the `main` that applies it ([`exit`]), output files checked before
//! a run ([`output`]), the flags that choose a gain ([`gain`]), and a status
//! line for long work ([`status`]).

pub mod exit;
pub mod gain;
pub mod output;
pub mod status;

pub use exit::{Exit, Failure, run_main};
pub use gain::GainArgs;
pub use output::check_output;
pub use status::StatusLine;
