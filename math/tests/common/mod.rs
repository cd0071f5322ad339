//! Helpers shared by the math crate's integration tests.
#![allow(dead_code)]

pub mod reference;
