//! Which per-tick format a recording is in, as its `tandem` record says.

use std::fmt;

/// The `tandem` record's entry naming the format; absent in every
/// recording made before v2, which are v1.
pub const ENTRY: &str = "recording_format";

/// v1: five JSON messages a tick; v2: one protobuf message a tick a side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TickFormat {
    #[default]
    V1Json,
    V2Protobuf,
}

impl TickFormat {
    /// The format an entry names (None: a recording from before v2).
    pub fn of_entry(entry: Option<&str>) -> Result<Self, String> {
        match entry {
            None | Some("1") => Ok(Self::V1Json),
            Some("2") => Ok(Self::V2Protobuf),
            Some(other) => Err(format!(
                "recording format {other:?} is not one this build reads (1 or 2): a newer \
                 tandem-recorder wrote it"
            )),
        }
    }

    pub fn entry(self) -> &'static str {
        match self {
            Self::V1Json => "1",
            Self::V2Protobuf => "2",
        }
    }
}

impl fmt::Display for TickFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::V1Json => f.write_str("v1 (JSON)"),
            Self::V2Protobuf => f.write_str("v2 (protobuf)"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_without_the_entry_is_v1_and_an_unknown_one_is_refused_by_name() {
        assert_eq!(TickFormat::of_entry(None), Ok(TickFormat::V1Json));
        assert_eq!(TickFormat::of_entry(Some("2")), Ok(TickFormat::V2Protobuf));
        for format in [TickFormat::V1Json, TickFormat::V2Protobuf] {
            assert_eq!(TickFormat::of_entry(Some(format.entry())), Ok(format));
        }
        let error = TickFormat::of_entry(Some("3")).unwrap_err();
        assert!(error.contains("\"3\""), "{error}");
    }
}
