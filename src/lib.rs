//! Tandem: master–slave synchronization of two piecewise-affine
//! mass–spring–damper systems (two robots carrying one object), after
//! Mkaouar & Boubaker, as made consistent in `shared/MODEL.md`.
//!
//! This crate is the math, with nothing of the runtime: the plant model,
//! the exact integrator, the config and gains files, the in-process
//! reference simulator and the exit codes. `tandem-synth` needs only this;
//! the real-time processes add `tandem-runtime` (iceoryx2, clocks, stats).

pub mod config;
pub mod exit;
pub mod gains;
pub mod input;
pub mod integrate;
pub mod model;
pub mod sim;

pub use config::Config;
pub use exit::{Exit, Failure};
pub use gains::{FingerprintCheck, Gains};
pub use model::{Gain, Mode, Plant, PlantParams, State};
pub use sim::Simulation;
