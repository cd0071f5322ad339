//! A model's named signals.

use serde::Deserialize;

/// A state or an input: its name and unit, as figures and channels show it.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Signal {
    pub name: String,
    pub unit: String,
}
