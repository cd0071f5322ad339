//! What Tandem concludes from a recording, with no live view or writer
//! linked: the report's figures and plots, the replay of the loop tick by
//! tick, `verify`'s verdict and whether a file holds its whole run.

pub mod completeness;
pub mod downsample;
pub mod error_bound;
pub mod figures;
pub mod held_bound;
pub mod pairing;
pub mod plots;
pub mod replay;
pub mod signals;
pub mod verify;
pub mod what_if;
