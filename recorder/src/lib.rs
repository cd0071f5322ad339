//! The recorder process: every decision of a recording with time passed in
//! (`recording`), the drain loop around it (`record`), the MCAP writer
//! (`sink`) and Foxglove's live view (`live`). The format is
//! `tandem-format`'s, the report and verify `tandem-analysis`'s.

pub mod answers;
pub mod assess;
pub mod live;
pub mod progress;
pub mod record;
pub mod recording;
pub mod run_records;
pub mod sink;
pub mod what_if;
