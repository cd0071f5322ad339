//! Runs whose every process was killed (SIGKILL, a bus error, a power cut
//! of the container) leave their iceoryx2 node, service and shared-memory
//! files behind: nothing of that run id is left alive to clean them, and a
//! new run takes a new id. Each process sweeps its user's dead runs when it
//! opens its transport, with iceoryx2's own cleanup of dead nodes.

use iceoryx2::prelude::*;
use std::collections::BTreeSet;

/// The run-id prefixes (`tandem_<id>_`) of node monitor files named in a
/// node directory: `tandem_<id>_<node id>.node_monitor`.
pub fn prefixes_in<'a>(names: impl IntoIterator<Item = &'a str>) -> BTreeSet<String> {
    names
        .into_iter()
        .filter_map(|name| {
            let stem = name.strip_suffix(".node_monitor")?;
            let (prefix, node_id) = stem.rsplit_once('_')?;
            let is_node_id = !node_id.is_empty() && node_id.bytes().all(|b| b.is_ascii_digit());
            (prefix.starts_with("tandem_") && is_node_id).then(|| format!("{prefix}_"))
        })
        .collect()
}

/// Removes the resources of every run in `config`'s root but `own_prefix`
/// whose nodes are all dead and settled, and its management segment.
/// Returns how many dead nodes were removed.
pub fn sweep_dead_runs(config: &Config, own_prefix: &str) -> usize {
    let node_dir = config.global.node_dir();
    let node_dir = std::path::PathBuf::from(String::from_utf8_lossy(node_dir.as_bytes()).as_ref());
    let Ok(entries) = std::fs::read_dir(&node_dir) else {
        return 0;
    };
    let names: Vec<String> = entries
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let mut removed = 0;
    for prefix in prefixes_in(names.iter().map(String::as_str)) {
        if prefix == own_prefix || !settled(&node_dir, &names, &prefix) {
            continue;
        }
        let mut run_config = config.clone();
        let Ok(name) = FileName::new(prefix.as_bytes()) else {
            continue;
        };
        run_config.global.prefix = name;
        // Only a run whose every node is dead: a node in any other state
        // (alive, being created, not ours to see) belongs to a run that may
        // still be going, and is left to that run.
        let mut dead = Vec::new();
        let mut others = 0;
        let listed = Node::<ipc::Service>::list(&run_config, |state| {
            match state {
                NodeState::Dead(view) => dead.push(view),
                _ => others += 1,
            }
            CallbackProgression::Continue
        });
        if listed.is_err() || others > 0 {
            continue;
        }
        for view in dead {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        crate::transport::remove_management_segments(&prefix);
    }
    removed
}

/// A run is swept only when its node files have not changed for
/// [`SETTLED`]: a run that is starting is never touched.
pub const SETTLED: std::time::Duration = std::time::Duration::from_secs(10);

fn settled(node_dir: &std::path::Path, names: &[String], prefix: &str) -> bool {
    names.iter().filter(|n| n.starts_with(prefix)).all(|name| {
        std::fs::metadata(node_dir.join(name))
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= SETTLED)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_prefixes_are_read_from_node_monitor_names() {
        let names = [
            "tandem_run-a_562793180980304347661187.node_monitor",
            "tandem_run-a_562793180980304347661187.node_monitor_context",
            "tandem_with_underscores_1.node_monitor",
            "562793180980304347661187",
            "other_app_12.node_monitor",
            "tandem_x_notanid.node_monitor",
        ];
        let found: Vec<String> = prefixes_in(names).into_iter().collect();
        assert_eq!(found, ["tandem_run-a_", "tandem_with_underscores_"]);
    }
}
