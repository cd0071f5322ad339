//! Gain synthesis for Tandem: the paper's Theorem 4.1 and the incremental
//! (polytopic) certificate of `docs/model.md`, solved with Clarabel, and
//! checks of every certificate with nalgebra alone.

// Link OpenBLAS/LAPACK for Clarabel's SDP path.
extern crate blas_src;
extern crate lapack_src;

pub mod bisection;
pub mod certificate_check;
pub mod incremental;
pub mod outcome;
pub mod progress;
pub mod pwa_theorem;
pub mod sampled;
pub mod sdp;
