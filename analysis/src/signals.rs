//! What the figures call a run's signals: the names and units of its
//! states, drives and controls, Fig. 4's panels (states sharing a unit
//! share one) and the axes' labels. The paper's family keeps its own
//! panels (positions, velocities) and labels; a model's follow its file.

use tandem_format::model_channels::{Field, ModelChannels};
use tandem_format::ticks::ChannelFields;

/// A panel of Fig. 4: the states it draws, master and slave.
#[derive(Debug, Clone, PartialEq)]
pub struct StatePanel {
    /// `(a) positions`.
    pub name: String,
    /// The y axis, with the unit.
    pub axis: String,
    /// Indices into the state vector.
    pub states: Vec<usize>,
}

pub use tandem::signal::Signal;

/// A channel's field as the figures label it.
fn signal_of(field: &Field) -> Signal {
    Signal {
        name: field.name.clone(),
        unit: field.unit.clone(),
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Signals {
    pub states: Vec<Signal>,
    /// The master's drives, one per input.
    pub drives: Vec<Signal>,
    /// The slave's control of each input (the legend's text).
    pub controls: Vec<String>,
    pub panels: Vec<StatePanel>,
    /// Fig. 5's y axis.
    pub input_axis: String,
    /// Fig. 6's y axis: the norm and the units of what it is taken over.
    pub error_axis: String,
}

impl Default for Signals {
    fn default() -> Self {
        Self::family()
    }
}

/// States sharing a unit, in the order each unit first appears.
fn by_unit(states: &[Signal]) -> Vec<(String, Vec<usize>)> {
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, state) in states.iter().enumerate() {
        match groups.iter_mut().find(|(unit, _)| *unit == state.unit) {
            Some((_, members)) => members.push(i),
            None => groups.push((state.unit.clone(), vec![i])),
        }
    }
    groups
}

fn names(states: &[Signal], members: &[usize]) -> String {
    let names: Vec<&str> = members.iter().map(|&i| states[i].name.as_str()).collect();
    names.join(", ")
}

/// `‖e‖₂ = ‖y − x‖₂ (p1, p2 in m; v1, v2 in m/s)`.
fn error_axis(states: &[Signal]) -> String {
    let groups: Vec<String> = (by_unit(states).iter())
        .map(|(unit, members)| format!("{} in {unit}", names(states, members)))
        .collect();
    format!("‖e‖₂ = ‖y − x‖₂ ({})", groups.join("; "))
}

impl Signals {
    /// The paper's object: the panels and labels of the paper's figures.
    pub fn family() -> Self {
        let channels = ModelChannels::family();
        let states: Vec<Signal> = channels.states().iter().map(signal_of).collect();
        let panel = |name: &str, axis: &str, states: Vec<usize>| StatePanel {
            name: name.into(),
            axis: axis.into(),
            states,
        };
        Self {
            error_axis: error_axis(&states),
            states,
            drives: vec![Signal {
                name: "u, the master's drive".into(),
                unit: "N".into(),
            }],
            controls: vec!["v, the slave's control law (N)".into()],
            panels: vec![
                panel("(a) positions", "position (m)", vec![0, 2]),
                panel("(b) velocities", "velocity (m/s)", vec![1, 3]),
            ],
            input_axis: "force (N)".into(),
        }
    }

    /// A model's: a panel per unit, its drives and controls by name.
    pub fn of_model(channels: &ModelChannels) -> Self {
        let states: Vec<Signal> = channels.states().iter().map(signal_of).collect();
        let panels = (by_unit(&states).into_iter().enumerate())
            .map(|(i, (unit, members))| StatePanel {
                name: format!(
                    "({}) {}",
                    char::from(b'a' + i as u8),
                    names(&states, &members)
                ),
                axis: format!("{} ({unit})", names(&states, &members)),
                states: members,
            })
            .collect();
        let drives: Vec<Signal> = (channels.inputs().iter())
            .map(|u| Signal {
                name: format!("{}, the master's drive", u.name),
                unit: u.unit.clone(),
            })
            .collect();
        let controls = (channels.controls().iter().zip(channels.inputs()))
            .map(|(v, u)| format!("{}, the slave's control of {} ({})", v.name, u.name, u.unit))
            .collect();
        let mut units: Vec<&str> = channels.inputs().iter().map(|u| u.unit.as_str()).collect();
        units.dedup();
        Self {
            error_axis: error_axis(&states),
            states,
            drives,
            controls,
            panels,
            input_axis: format!("input ({})", units.join(", ")),
        }
    }

    /// The signals of a recording read with `fields`.
    pub fn of_fields(fields: &ChannelFields) -> Self {
        match fields.model() {
            None => Self::family(),
            Some(_) => Self::of_model(fields.channels()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::pwa::PwaModel;

    #[test]
    fn the_family_keeps_the_paper_s_panels_and_axis() {
        let family = Signals::family();
        assert_eq!(
            family.error_axis,
            "‖e‖₂ = ‖y − x‖₂ (p1, p2 in m; v1, v2 in m/s)"
        );
        assert_eq!(family.panels[1].states, [1, 3]);
    }

    #[test]
    fn a_model_s_states_share_a_panel_per_unit() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/chain.toml");
        let model = PwaModel::load(path.as_ref()).unwrap();
        let signals = Signals::of_model(&ModelChannels::of(&model).unwrap());
        assert_eq!(signals.states.len(), 8);
        assert_eq!(signals.panels.len(), 2, "{:?}", signals.panels);
        assert_eq!(signals.drives.len(), 4);
        assert!(
            signals.error_axis.contains(" in m; "),
            "{}",
            signals.error_axis
        );
    }
}
