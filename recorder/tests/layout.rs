//! The Foxglove layout in the repo plots only fields that exist.

use tandem_recorder::schema;

#[test]
fn every_plotted_path_names_a_recorded_field() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../foxglove/tandem-layout.json"
    ))
    .expect("layout file");
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let channels = schema::channels();
    let mut checked = 0;
    for (id, panel) in layout["configById"].as_object().unwrap() {
        let paths: Vec<String> = match panel["paths"].as_array() {
            Some(paths) => paths
                .iter()
                .map(|p| p["value"].as_str().unwrap().to_string())
                .collect(),
            None => panel["topicPath"]
                .as_str()
                .or(panel["topicToRender"].as_str())
                .map(|p| vec![p.to_string()])
                .unwrap_or_default(),
        };
        for path in paths {
            let (topic, field) = match path.rsplit_once('.') {
                Some((topic, field)) => (topic.to_string(), Some(field.to_string())),
                None => (path.clone(), None),
            };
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
    assert!(checked >= 15, "only {checked} paths");
}
