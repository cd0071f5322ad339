//! The Foxglove layouts in the repo: v1's (the template) plots only fields
//! that exist, names every panel the way Foxglove reads it, and uses only
//! Plot settings Foxglove has; the shipped one is that template on v2's
//! paths, as `tandem-recorder layout` writes it for a v2 recording.

use serde_json::Value;
use tandem_format::model_channels::ModelChannels;
use tandem_format::model_layout::Layout;
use tandem_format::tick_format::TickFormat;

fn read(name: &str) -> String {
    let path = format!("{}/../foxglove/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn layout() -> Value {
    serde_json::from_str(&read("tandem-layout-v1.json")).unwrap()
}

#[test]
fn the_shipped_layout_is_the_v1_template_on_v2_s_paths() {
    let v2 = Layout::family().in_format(TickFormat::V2Protobuf, &["p1", "v1", "p2", "v2"]);
    let written = serde_json::to_string_pretty(&v2).unwrap() + "\n";
    assert_eq!(read("tandem-layout.json"), written);
    assert!(written.contains("\"/slave/tick.error.norm.@log10\""));
    assert!(!written.contains("/sync/error"));
}

/// The Plot panel's settings (Foxglove SDK `PlotConfig`, in the layout's
/// camelCase), plus the title key every panel shares.
const PLOT_KEYS: &[&str] = &[
    "foxglovePanelTitle",
    "paths",
    "showXAxisLabels",
    "showYAxisLabels",
    "showLegend",
    "legendDisplay",
    "showPlotValuesInLegend",
    "isSynced",
    "xAxisVal",
    "xAxisPath",
    "sidebarDimension",
    "minYValue",
    "maxYValue",
    "minXValue",
    "maxXValue",
    "followingViewWidth",
    "timeWindowMode",
    "playbackBarPosition",
    "axisScalesMode",
];

/// `/topic.field.@fn` -> (`/topic`, `field`); message path functions such as
/// `@log10` transform a field and are not part of it.
fn topic_and_field(path: &str) -> (String, Option<String>) {
    let plain = path.split(".@").next().unwrap();
    match plain.split_once('.') {
        Some((topic, field)) => (topic.to_string(), Some(field.to_string())),
        None => (plain.to_string(), None),
    }
}

fn panel_paths(panel: &Value) -> Vec<String> {
    match panel["paths"].as_array() {
        Some(paths) => paths
            .iter()
            .map(|p| p["value"].as_str().unwrap().to_string())
            .collect(),
        None => panel["topicPath"]
            .as_str()
            .or(panel["topicToRender"].as_str())
            .map(|p| vec![p.to_string()])
            .unwrap_or_default(),
    }
}

#[test]
fn every_plotted_path_names_a_recorded_field() {
    let channels = ModelChannels::family().channels();
    let mut checked = 0;
    for (id, panel) in layout()["configById"].as_object().unwrap() {
        for path in panel_paths(panel) {
            let (topic, field) = topic_and_field(&path);
            let (_, _, schema) = channels
                .iter()
                .find(|(t, _, _)| *t == topic)
                .unwrap_or_else(|| panic!("{id}: no channel {topic}"));
            if let Some(field) = field {
                assert!(
                    schema["properties"].get(&field).is_some(),
                    "{id}: {topic} has no field {field}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} paths");
}

#[test]
fn every_panel_has_a_title_foxglove_shows_and_known_settings() {
    for (id, panel) in layout()["configById"].as_object().unwrap() {
        let title = panel["foxglovePanelTitle"].as_str().unwrap_or("");
        assert!(!title.is_empty(), "{id}: no foxglovePanelTitle");
        if id.starts_with("Plot!") {
            for key in panel.as_object().unwrap().keys() {
                assert!(PLOT_KEYS.contains(&key.as_str()), "{id}: unknown key {key}");
            }
        }
    }
}

fn leaves(node: &Value, into: &mut Vec<String>) {
    match node {
        Value::String(id) => into.push(id.clone()),
        Value::Object(split) => {
            leaves(&split["first"], into);
            leaves(&split["second"], into);
        }
        other => panic!("layout node {other}"),
    }
}

#[test]
fn the_layout_shows_every_configured_panel_once() {
    let layout = layout();
    let mut shown = Vec::new();
    leaves(&layout["layout"], &mut shown);
    shown.sort();
    let mut configured: Vec<String> = layout["configById"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    configured.sort();
    assert_eq!(shown, configured);
}

#[test]
fn the_figure_of_the_error_is_on_a_log_scale_and_all_components_are_plotted() {
    let layout = layout();
    let mut paths: Vec<String> = Vec::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        paths.extend(panel_paths(panel));
    }
    assert!(paths.iter().any(|p| p == "/sync/error.norm.@log10"));
    for component in ["e1", "e2", "e3", "e4"] {
        assert!(
            paths.contains(&format!("/sync/error.{component}")),
            "{component}"
        );
    }
}
