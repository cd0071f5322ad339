//! A Foxglove layout for a model's recording: the paper's layout
//! (`foxglove/tandem-layout-v1.json`, on v1's paths) with its vector panels
//! drawing the model's states, inputs and error components instead of p1,
//! v1, p2, v2, moved onto v2's paths for a v2 recording (the shipped
//! `foxglove/tandem-layout.json` is the paper's so moved).

use crate::model_channels::ModelChannels;
use crate::tick_format::TickFormat;
use crate::tick_proto::v2_path;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// The paper's layout on v1's paths: the template every layout is made from.
pub const FAMILY_LAYOUT: &str = include_str!("../../foxglove/tandem-layout-v1.json");

/// A Foxglove layout: its panels by id, the rest kept as it is.
#[derive(Debug, Serialize, Deserialize)]
pub struct Layout {
    #[serde(rename = "configById")]
    pub panels: BTreeMap<String, Panel>,
    #[serde(flatten)]
    rest: Map<String, Value>,
}

/// One panel's settings: its title and, for a plot, its lines.
#[derive(Debug, Serialize, Deserialize)]
pub struct Panel {
    #[serde(rename = "foxglovePanelTitle")]
    pub title: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paths: Option<Vec<PlotPath>>,
    #[serde(flatten)]
    rest: Map<String, Value>,
}

/// One line of a Plot panel (Foxglove's message path and its label).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct PlotPath {
    pub value: String,
    pub enabled: bool,
    pub timestamp_method: String,
    pub label: String,
}

fn line(topic: &str, field: &str, label: String) -> PlotPath {
    PlotPath {
        value: format!("{topic}.{field}"),
        enabled: true,
        timestamp_method: "publishTime".into(),
        label,
    }
}

fn state_lines(states: &[&str]) -> Vec<PlotPath> {
    (states.iter())
        .flat_map(|s| {
            [
                line("/master/state", s, format!("master {s}")),
                line("/slave/state", s, format!("slave {s}")),
            ]
        })
        .collect()
}

fn titled(part: &[&str]) -> String {
    match part {
        [] => "States: none".to_string(),
        [only] => format!("State {only}, master vs slave"),
        [a, .., b] => format!("States {a} to {b}, master vs slave"),
    }
}

impl Layout {
    pub fn family() -> Self {
        serde_json::from_str(FAMILY_LAYOUT).expect("the shipped layout is a layout")
    }

    /// Sets a panel's title and lines.
    fn plot(&mut self, id: &str, title: String, lines: Vec<PlotPath>) {
        let panel = self.panels.get_mut(id).expect("the shipped layout's panel");
        panel.title = title;
        panel.paths = Some(lines);
    }

    /// The family's layout with the model's fields in its vector panels.
    pub fn of_model(channels: &ModelChannels) -> Self {
        let mut layout = Self::family();
        let states = channels.state_names();
        let (first, second) = states.split_at(states.len().div_ceil(2));
        layout.plot("Plot!positions", titled(first), state_lines(first));
        layout.plot("Plot!velocities", titled(second), state_lines(second));
        let controls = (channels.control_names().into_iter())
            .map(|c| line("/slave/control", c, format!("slave control {c}")));
        let drives = (channels.input_names().into_iter())
            .map(|u| line("/master/state", u, format!("master drive {u}")));
        let title = "Control v = u + K e and the drive u".to_string();
        layout.plot("Plot!control", title, controls.chain(drives).collect());
        let errors = (channels.error_names().iter().zip(&states))
            .map(|(e, s)| line("/sync/error", e, format!("{e}: {s} y - x")))
            .collect();
        let title = "Synchronization error e = y - x, by component".to_string();
        layout.plot("Plot!error_components", title, errors);
        layout
    }

    /// This layout for a recording in `format`: v2's paths are v1's moved
    /// onto its two tick messages (`/sync/error.norm` is
    /// `/slave/tick.error.norm`, a master's state `/master/tick.state.p1`,
    /// its drive `/master/tick.drive.u`). `states` names the model's states.
    pub fn in_format(mut self, format: TickFormat, states: &[&str]) -> Self {
        if format == TickFormat::V2Protobuf {
            for panel in self.panels.values_mut() {
                let lines = panel.paths.iter_mut().flatten();
                for line in lines {
                    line.value = v2_path(&line.value, states);
                }
                // v2's latencies are the integer ns they are measured in.
                if (panel.paths.iter().flatten()).any(|l| l.value.ends_with("latency_ns")) {
                    panel.title = panel.title.replace("(µs)", "(ns)");
                }
            }
        }
        self
    }

    /// This v2 layout for a recording of the first v2, whose latencies are
    /// µs doubles (`/slave/tick.latency_us`).
    pub fn with_latencies_in_us(mut self) -> Self {
        for panel in self.panels.values_mut() {
            let lines = panel.paths.iter_mut().flatten();
            let latencies = lines.filter(|l| l.value.ends_with("latency_ns"));
            let mut moved = false;
            for line in latencies {
                line.value = format!("{}_us", line.value.trim_end_matches("_ns"));
                moved = true;
            }
            if moved {
                panel.title = panel.title.replace("(ns)", "(µs)");
            }
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::pwa::PwaModel;

    fn channels(name: &str) -> ModelChannels {
        let path = format!("{}/../models/{name}", env!("CARGO_MANIFEST_DIR"));
        ModelChannels::of(&PwaModel::parse(&std::fs::read_to_string(path).unwrap()).unwrap())
            .unwrap()
    }

    fn paths(layout: &Layout, panel: &str) -> Vec<String> {
        (layout.panels[panel].paths.as_ref().unwrap().iter())
            .map(|p| p.value.clone())
            .collect()
    }

    #[test]
    fn every_path_of_a_model_s_layout_names_a_field_of_its_channels() {
        for name in ["chua.toml", "chain.toml", "paper.toml"] {
            let channels = channels(name);
            let layout = Layout::of_model(&channels);
            let schemas = channels.channels();
            let mut checked = 0;
            for (panel, config) in &layout.panels {
                let Some(lines) = &config.paths else {
                    continue;
                };
                for path in lines.iter().map(|p| p.value.as_str()) {
                    let plain = path.split(".@").next().unwrap();
                    let (topic, field) = plain.split_once('.').unwrap();
                    let schema = &schemas.iter().find(|(t, ..)| *t == topic).unwrap().2;
                    assert!(
                        schema["properties"].get(field).is_some(),
                        "{name}: {panel}: {path}"
                    );
                    checked += 1;
                }
            }
            assert!(checked > 10, "{name}: {checked} paths");
        }
        let chua = Layout::of_model(&channels("chua.toml"));
        assert_eq!(
            paths(&chua, "Plot!positions"),
            [
                "/master/state.x1",
                "/slave/state.x1",
                "/master/state.x2",
                "/slave/state.x2"
            ]
        );
        assert_eq!(
            paths(&chua, "Plot!velocities"),
            ["/master/state.x3", "/slave/state.x3"]
        );
        assert_eq!(
            paths(&chua, "Plot!control"),
            ["/slave/control.v", "/master/state.v"]
        );
        let chain = Layout::of_model(&channels("chain.toml"));
        let family: Value = serde_json::from_str(FAMILY_LAYOUT).unwrap();
        let round_trip = serde_json::to_value(Layout::family()).unwrap();
        assert_eq!(
            round_trip, family,
            "reading and writing keeps every setting"
        );
        assert_eq!(paths(&chain, "Plot!error_components").len(), 8);
        let v2 = Layout::family().in_format(TickFormat::V2Protobuf, &["p1", "v1", "p2", "v2"]);
        let all: Vec<String> = v2
            .panels
            .keys()
            .flat_map(|id| match &v2.panels[id].paths {
                Some(_) => paths(&v2, id),
                None => vec![],
            })
            .collect();
        for moved in [
            "/master/tick.state.p1",
            "/slave/tick.state.v2",
            "/master/tick.drive.u",
            "/slave/tick.control.v",
            "/slave/tick.error.norm.@log10",
            "/slave/tick.error.e3",
            "/slave/tick.latency_ns",
            "/slave/tick.receive_latency_ns",
            "/master/stats.jitter_p99_us",
        ] {
            assert!(all.iter().any(|p| p == moved), "{moved} in {all:?}");
        }
        assert!(
            !all.iter()
                .any(|p| p.starts_with("/sync/") || p.starts_with("/loop/"))
        );
        assert_eq!(
            paths(&chain, "Plot!control").len(),
            8,
            "4 controls, 4 drives"
        );
    }
}
