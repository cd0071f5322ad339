//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod exit;
pub mod recorded;
pub mod schema_check;
pub mod svg;
