//! How a gain was made, as gains files, `--json` outputs and recordings
//! name it: one type, so a misspelt method in a file is an error naming it.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GainMethod {
    /// The paper's Theorem 4.1 (LMIs (11)(12)).
    Theorem,
    /// The incremental certificate's synthesis.
    Incremental,
    /// One K certified over a box of parameters (`--method robust`).
    Robust,
    /// Given by hand (`--gain`).
    Given,
    /// A published gain by name (`paper`, `comparison`, a model's
    /// `[[preset]]`), or unnamed (`preset`: `certify --preset` on a model
    /// names it in its origin).
    Preset(String),
}

impl fmt::Display for GainMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Theorem => f.write_str("theorem"),
            Self::Incremental => f.write_str("incremental"),
            Self::Robust => f.write_str("robust"),
            Self::Given => f.write_str("given"),
            Self::Preset(name) if name.is_empty() => f.write_str("preset"),
            Self::Preset(name) => write!(f, "preset:{name}"),
        }
    }
}

impl FromStr for GainMethod {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "theorem" => Ok(Self::Theorem),
            "incremental" => Ok(Self::Incremental),
            "robust" => Ok(Self::Robust),
            "given" => Ok(Self::Given),
            "preset" => Ok(Self::Preset(String::new())),
            _ => match text.strip_prefix("preset:") {
                Some(name) if !name.is_empty() => Ok(Self::Preset(name.into())),
                _ => Err(format!(
                    "method `{text}` is none of theorem, incremental, robust, given, preset:NAME"
                )),
            },
        }
    }
}

impl Serialize for GainMethod {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for GainMethod {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_reads_back_as_written() {
        for method in [
            GainMethod::Theorem,
            GainMethod::Incremental,
            GainMethod::Robust,
            GainMethod::Given,
            GainMethod::Preset("paper".into()),
            GainMethod::Preset(String::new()),
        ] {
            assert_eq!(method.to_string().parse::<GainMethod>(), Ok(method));
        }
    }

    #[test]
    fn an_unknown_method_is_named() {
        for text in ["theorm", "preset:", ""] {
            let error = text.parse::<GainMethod>().unwrap_err();
            assert!(error.contains(&format!("`{text}`")), "{error}");
        }
    }
}
