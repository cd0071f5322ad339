//! The recording format, for every tool that writes or reads a Tandem MCAP
//! file: the channels and their JSON Schemas, the metadata records, the
//! streaming reader, and what a lost sample is (`stream`).

pub mod damage;
pub mod file_info;
pub mod metadata;
pub mod model_channels;
pub mod model_layout;
pub mod parts;
pub mod read;
pub mod run_record;
pub mod schema;
pub mod stream;
pub mod tick_channels;
pub mod tick_format;
pub mod tick_proto;
pub mod tick_values;
pub mod ticks;
