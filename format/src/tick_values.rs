//! What a reader gets from a tick's vector messages, whichever format
//! wrote them: the values at the samples' capacity (zeros past the
//! model's own).

use tandem::pwa_integrate::{InputVector, StateVector};
use tandem_runtime::wire::Flags;

/// A master tick: x_k and u_k at capacity (zeros past the model's own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MasterTick {
    pub t: f64,
    pub seq: u64,
    pub x: StateVector,
    pub u: InputVector,
    pub mode: u32,
    pub flags: u32,
}

impl MasterTick {
    /// The flags as the type the samples carry.
    pub fn flags(&self) -> Flags {
        Flags::from_bits_retain(self.flags)
    }
}

/// The slave's state y_k answering master tick `master_seq`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlaveTick {
    pub t: f64,
    pub seq: u64,
    pub master_seq: u64,
    pub y: StateVector,
    pub mode: u32,
    pub flags: u32,
}

impl SlaveTick {
    pub fn flags(&self) -> Flags {
        Flags::from_bits_retain(self.flags)
    }
}

/// The error e_k = y_k - x_k and its norm, as recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorTick {
    pub t: f64,
    pub seq: u64,
    pub e: StateVector,
    pub norm: f64,
}

/// The slave's control v_k = u_k + K e_k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlTick {
    pub t: f64,
    pub seq: u64,
    pub v: InputVector,
}
