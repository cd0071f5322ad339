//! The recorder: MCAP for Foxglove (JSON messages with JSON Schemas),
//! crash-bounded writing, and the report that compares runs.

pub mod answers;
pub mod completeness;
pub mod downsample;
pub mod figures;
pub mod live;
pub mod metadata;
pub mod pairing;
pub mod plots;
pub mod progress;
pub mod read;
pub mod record;
pub mod recording;
pub mod replay;
pub mod schema;
pub mod sink;
pub mod verify;
