//! What the chaos test plans and what it reports: the fault schedule from a
//! seed, and the summary `--json` writes, which its test reads back.

pub mod plan;
pub mod summary;
