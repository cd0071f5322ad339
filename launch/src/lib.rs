//! Starting Tandem's binaries without copying a launch as a list of
//! strings: typed launchers whose flags are struct fields ([`launch`]), the
//! release binaries built once ([`binaries`]), and a child that is killed
//! if its owner fails first ([`process`]). The soak and the chaos run use
//! this directly; tests add `tandem-testkit`'s scratch directories.

pub mod binaries;
pub mod launch;
pub mod process;

pub use launch::{Launch, LoopFlags, Master, Probe, Recorder, Report, Slave};
pub use process::{Proc, exclusive};
