//! Tandem: master–slave synchronization of two piecewise-affine
//! mass–spring–damper systems (two robots carrying one object), after
//! Mkaouar & Boubaker, as made consistent in `shared/MODEL.md`.
//!
//! This library holds what every process shares: the plant model, the exact
//! integrator, the config and gains files, the wire types and the in-process
//! reference simulator.

pub mod alloc_count;
pub mod cli;
pub mod clock;
pub mod config;
pub mod exit;
pub mod gains;
pub mod integrate;
pub mod model;
pub mod realtime;
pub mod shutdown;
pub mod sim;
pub mod stats;
pub mod transport;
pub mod wire;

pub use config::Config;
pub use exit::{Exit, Failure};
pub use gains::{FingerprintCheck, Gains};
pub use model::{Gain, Mode, Plant, PlantParams, State};
pub use sim::Simulation;
