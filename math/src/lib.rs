//! Tandem: master–slave synchronization of two piecewise-affine
//! mass–spring–damper systems (two robots carrying one object), after
//! Mkaouar & Boubaker, as made consistent in `docs/model.md`.
//!
//! This crate is the math, with nothing of a process: models (the paper's
//! object and any PWA model file), the exact stepper, the config and gains
//! files and the in-process reference loop. `tandem-synth` adds only
//! `tandem-cli` (exit codes and `main`); the real-time processes add
//! `tandem-runtime` (iceoryx2, clocks, stats).

pub mod config;
pub mod expression;
pub mod gain_method;
pub mod gains;
pub mod held_loop;
pub mod input;
pub mod loop_side;
pub mod loop_sim;
pub mod model_box;
pub mod model_config;
pub mod model_error;
pub mod model_parameters;
pub mod paper_plant;
pub mod param_box;
pub mod printable;
pub mod pwa;
pub mod pwa_gains;
pub mod pwa_integrate;
pub mod pwa_scenario;
pub mod pwa_stepper;
pub mod run_config;
pub mod signal;

pub use config::Config;
pub use gains::{Coverage, FingerprintCheck, Gains};
pub use paper_plant::{Gain, Mode, Plant, PlantParams, State};
