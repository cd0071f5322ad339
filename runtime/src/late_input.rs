//! What the slave's plant gets over a tick whose answer is late: one type
//! for the slave's flag, its statistics file, the soak and the launcher.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LateInput {
    /// v_k, as if it had arrived on time: sim time, bit-identical to the
    /// reference simulation whatever the host does.
    #[default]
    Ideal,
    /// Wall-clock actuator semantics: an answer more than one period after
    /// the master's sample is too late for its tick, and the plant holds
    /// the previously applied v (flagged `Flags::HELD`).
    Hold,
}

impl std::fmt::Display for LateInput {
    /// As the `--late-input` flag spells it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Ideal => "ideal",
            Self::Hold => "hold",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn the_flag_the_file_and_the_display_spell_it_alike() {
        for policy in [LateInput::Ideal, LateInput::Hold] {
            let flag = policy.to_possible_value().unwrap();
            assert_eq!(flag.get_name(), policy.to_string());
            let json = serde_json::to_string(&policy).unwrap();
            assert_eq!(json, format!("\"{policy}\""));
            assert_eq!(serde_json::from_str::<LateInput>(&json).unwrap(), policy);
        }
    }
}
