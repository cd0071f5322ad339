//! Runs whose every process was killed (SIGKILL, a bus error, a power cut
//! of the container) leave their iceoryx2 node, service and shared-memory
//! files behind: nothing of that run id is left alive to clean them, and a
//! new run takes a new id. Each process sweeps its user's dead runs when it
//! opens its transport, with iceoryx2's own cleanup of dead nodes.

use iceoryx2::node::{DeadNodeView, NodeView};
use iceoryx2::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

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

/// The run-id prefixes of management segments named in /dev/shm:
/// `tandem_<id>_<40 hex>_node.<version>.global_mgmt` (the id may hold
/// underscores, so the prefix is what precedes the hash).
pub fn segment_prefixes_in<'a>(names: impl IntoIterator<Item = &'a str>) -> BTreeSet<String> {
    names
        .into_iter()
        .filter_map(|name| {
            let before = &name[..name.strip_suffix(".global_mgmt")?.rfind("_node.")?];
            let hash_at = before.len().checked_sub(40)?;
            let hash = &before[hash_at..];
            let prefix = &before[..hash_at];
            let is_hash = hash.bytes().all(|b| b.is_ascii_hexdigit());
            (is_hash && prefix.starts_with("tandem_") && prefix.ends_with('_'))
                .then(|| prefix.to_string())
        })
        .collect()
}

/// Removes the management segment and orphaned files of runs that have
/// no node file at all, once the segment is [`SETTLED`]: every process of
/// such a run was killed after iceoryx2 made the segment and before it
/// made the node's monitor, so no node-based sweep can see it.
fn sweep_nodeless_runs(config: &Config, own_prefix: &str, node_names: &[String]) {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return;
    };
    // Only this user's: another user's run keeps its nodes where this
    // process cannot see them, and root could remove its live segment.
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let segments: Vec<String> = entries
        .flatten()
        .filter(|e| {
            use std::os::unix::fs::MetadataExt;
            e.metadata().is_ok_and(|m| m.uid() == me)
        })
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".global_mgmt"))
        .collect();
    for prefix in segment_prefixes_in(segments.iter().map(String::as_str)) {
        let has_nodes = node_names.iter().any(|n| n.starts_with(&prefix));
        let files = segments.iter().filter(|n| n.starts_with(&prefix));
        let settled = older_than(files.map(|n| Path::new(SHM_DIR).join(n)), SETTLED);
        if prefix != own_prefix && !has_nodes && settled {
            remove_run_leftovers(config, &prefix, SETTLED);
        }
    }
}

/// Removes the resources of every run in `config`'s root but `own_prefix`
/// whose nodes are all dead and settled, and its management segment; and
/// those of runs that left only a management segment.
/// Returns how many dead nodes were removed.
pub fn sweep_dead_runs(config: &Config, own_prefix: &str) -> usize {
    let node_dir = node_dir_of(config);
    let Ok(entries) = std::fs::read_dir(&node_dir) else {
        return 0;
    };
    let names: Vec<String> = entries
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    sweep_nodeless_runs(config, own_prefix, &names);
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
        removed += remove_dead(&node_dir, &prefix, dead);
        removed += remove_run_leftovers(config, &prefix, SETTLED);
    }
    removed
}

/// Where iceoryx2 keeps its shared-memory segments on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// What a run with no node left leaves behind, unchanged for `min_age`:
/// stranded node monitors, service files and segments of peers killed
/// while they created them, and the management segment iceoryx2 keeps per
/// prefix. The sweep of dead runs and a run's last process both end so.
/// Returns how many stranded monitors went.
pub fn remove_run_leftovers(config: &Config, prefix: &str, min_age: Duration) -> usize {
    let removed = remove_stranded_monitors(&node_dir_of(config), prefix, min_age);
    remove_orphaned_files(&service_dir_of(config), prefix, min_age);
    remove_orphaned_files(Path::new(SHM_DIR), prefix, min_age);
    remove_management_segments(prefix);
    removed
}

/// Removes a run's `…global_mgmt` segments (only those: data segments
/// belong to iceoryx2's own cleanup of dead nodes).
fn remove_management_segments(prefix: &str) {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(prefix) && name.ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Removes what the dead nodes `dead` of run `prefix` left.
fn remove_dead(node_dir: &Path, prefix: &str, dead: Vec<DeadNodeView<ipc::Service>>) -> usize {
    let mut removed = 0;
    for view in dead {
        let cleaned = if view.details().is_none() {
            remove_monitor_of(node_dir, prefix, view.id().value())
        } else {
            view.try_remove_stale_resources().is_ok()
        };
        removed += usize::from(cleaned);
    }
    removed
}

/// Removes the dead nodes of this process's own run (`config`), leaving
/// every other node alone: a peer killed while it created a service leaves
/// the service hanging in creation until its remains go.
pub fn remove_dead_peers(config: &Config) -> usize {
    let mut dead = Vec::new();
    let listed = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if listed.is_err() {
        return 0;
    }
    let prefix = config.global.prefix.to_string();
    remove_dead(&node_dir_of(config), &prefix, dead)
}

/// The directory of a config's node files.
pub fn node_dir_of(config: &Config) -> PathBuf {
    PathBuf::from(String::from_utf8_lossy(config.global.node_dir().as_bytes()).as_ref())
}

/// The directory of a config's service files.
pub fn service_dir_of(config: &Config) -> PathBuf {
    PathBuf::from(String::from_utf8_lossy(config.global.service_dir().as_bytes()).as_ref())
}

/// Removes the run's files in `dir` unchanged for `min_age`, for a run
/// with no node left: its service files, and in /dev/shm its segments. A
/// process killed while it created a service leaves its static config
/// file, or the service's dynamic config segment, behind with no node
/// attached, and iceoryx2 removes a service only when its last node leaves
/// it. Every process creates its node before it opens a service, so with
/// no node of the run alive no one uses these files; `min_age` spares a
/// process that is starting just now.
pub fn remove_orphaned_files(dir: &Path, prefix: &str, min_age: Duration) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let orphans: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|path| {
            path.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(prefix))
                && older_than([path], min_age)
        })
        .collect();
    for path in &orphans {
        let _ = std::fs::remove_file(path);
    }
    orphans.len()
}

/// iceoryx2 creates a node's monitor files with its "init" permission
/// (owner write only) and gives them their final permissions once the
/// state file is locked. A process killed in between leaves a node that
/// iceoryx2 reports as starting forever, lists nowhere and never cleans:
/// its context file still has the init permission and no one holds its
/// state file's lock.
const INIT_PERMISSION: u32 = 0o200;

/// How old the files of a node killed while starting must be before the
/// last process of its run removes them (a node is created in microseconds).
pub const STRANDED_AGE: Duration = Duration::from_secs(1);

/// The state files (`<prefix><id>.node_monitor`) of the run's nodes whose
/// process died while iceoryx2 created their monitor, unchanged for `min_age`.
pub fn stranded_monitors(node_dir: &Path, prefix: &str, min_age: Duration) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(node_dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .map(|e| e.path())
        .filter(|path| {
            path.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".node_monitor"))
        })
        .filter(|state| {
            let context = with_suffix(state, "_context");
            let init = std::fs::metadata(&context).is_ok_and(|m| {
                std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o7777
                    == INIT_PERMISSION
            });
            init && older_than([state, &context], min_age) && !write_locked(state)
        })
        .collect()
}

/// A dead node that died before writing its details: without them
/// iceoryx2 looks for its cleaner lock under its default root, not ours,
/// and cannot clean it. Its process is gone (iceoryx2 found it dead), so
/// its monitor files are removed here. Whether the node was one of those.
pub fn remove_monitor_of(node_dir: &Path, prefix: &str, node_id: u128) -> bool {
    let state = node_dir.join(format!("{prefix}{node_id}.node_monitor"));
    let existed = state.exists();
    remove_monitor_files(&state);
    existed
}

fn remove_monitor_files(state: &Path) {
    for file in [
        with_suffix(state, "_owner_lock"),
        with_suffix(state, "_context"),
        state.to_path_buf(),
    ] {
        let _ = std::fs::remove_file(file);
    }
}

/// Removes [`stranded_monitors`]: the state, context and owner-lock files.
pub fn remove_stranded_monitors(node_dir: &Path, prefix: &str, min_age: Duration) -> usize {
    let stranded = stranded_monitors(node_dir, prefix, min_age);
    for state in &stranded {
        for file in [
            with_suffix(state, "_owner_lock"),
            with_suffix(state, "_context"),
            state.clone(),
        ] {
            let _ = std::fs::remove_file(file);
        }
    }
    stranded.len()
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(suffix);
    PathBuf::from(name)
}

fn older_than<P: AsRef<Path>>(paths: impl IntoIterator<Item = P>, min_age: Duration) -> bool {
    paths.into_iter().all(|path| {
        std::fs::metadata(path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= min_age)
    })
}

/// Whether another process holds a write lock on the file (fcntl, as
/// iceoryx2 locks it); a file that cannot be opened counts as locked.
fn write_locked(path: &Path) -> bool {
    use std::os::fd::AsRawFd;
    let Ok(file) = std::fs::OpenOptions::new().write(true).open(path) else {
        return true;
    };
    // SAFETY: a zeroed flock is a valid argument; F_GETLK only fills it in.
    let mut lock: libc::flock = unsafe { std::mem::zeroed() };
    lock.l_type = libc::F_WRLCK as libc::c_short;
    lock.l_whence = libc::SEEK_SET as libc::c_short;
    // SAFETY: a valid open descriptor and a valid flock.
    let asked = unsafe { libc::fcntl(file.as_raw_fd(), libc::F_GETLK, &mut lock) };
    asked != 0 || lock.l_type != libc::F_UNLCK as libc::c_short
}

/// A run is swept only when its node files have not changed for
/// [`SETTLED`]: a run that is starting is never touched.
pub const SETTLED: std::time::Duration = std::time::Duration::from_secs(10);

fn settled(node_dir: &Path, names: &[String], prefix: &str) -> bool {
    let files = names.iter().filter(|n| n.starts_with(prefix));
    older_than(files.map(|name| node_dir.join(name)), SETTLED)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    /// The three monitor files of node `id`, `age` old, the context with `mode`.
    fn monitor(dir: &Path, id: &str, mode: u32, age: Duration) -> PathBuf {
        let state = dir.join(format!("tandem_run-s_{id}.node_monitor"));
        for file in [
            with_suffix(&state, "_owner_lock"),
            with_suffix(&state, "_context"),
            state.clone(),
        ] {
            let handle = std::fs::File::create(&file).unwrap();
            handle
                .set_modified(std::time::SystemTime::now() - age)
                .unwrap();
        }
        let context = with_suffix(&state, "_context");
        std::fs::set_permissions(&context, std::fs::Permissions::from_mode(mode)).unwrap();
        state
    }

    #[test]
    fn a_node_killed_while_iceoryx2_created_it_is_removed_and_no_other() {
        let dir = std::env::temp_dir().join(format!("tandem-stranded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let old = Duration::from_secs(20);
        let stranded = monitor(&dir, "1", INIT_PERMISSION, old);
        let finished = monitor(&dir, "2", 0o640, old);
        let young = monitor(&dir, "3", INIT_PERMISSION, Duration::ZERO);
        assert_eq!(
            stranded_monitors(&dir, "tandem_run-s_", STRANDED_AGE),
            std::slice::from_ref(&stranded)
        );
        assert!(stranded_monitors(&dir, "tandem_other_", STRANDED_AGE).is_empty());
        assert_eq!(
            remove_stranded_monitors(&dir, "tandem_run-s_", STRANDED_AGE),
            1
        );
        let left: BTreeSet<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left.len(), 6, "{left:?}");
        assert!(!stranded.exists() && finished.exists() && young.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_run_without_nodes_loses_its_settled_service_files_and_segments_and_no_others() {
        let dir = std::env::temp_dir().join(format!("tandem-orphans-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let touch = |name: &str, age: Duration| {
            let path = dir.join(name);
            let file = std::fs::File::create(&path).unwrap();
            file.set_modified(std::time::SystemTime::now() - age)
                .unwrap();
            path
        };
        let orphan = touch("tandem_run-o_3c55.service", Duration::from_secs(5));
        // A service's dynamic config, as a process killed creating it leaves it in /dev/shm.
        let segment = touch(
            "tandem_run-o_3c55_7922847190.dynamic",
            Duration::from_secs(5),
        );
        let fresh = touch("tandem_run-o_77aa.service", Duration::ZERO);
        let other_run = touch("tandem_run-p_3c55.service", Duration::from_secs(5));
        assert_eq!(
            remove_orphaned_files(&dir, "tandem_run-o_", STRANDED_AGE),
            2
        );
        assert!(!orphan.exists() && !segment.exists());
        assert!(fresh.exists() && other_run.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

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

    /// A chaos run whose three processes were killed within 233 ms left
    /// only this segment (CI, 2026-12-17): its prefix must be found.
    #[test]
    fn run_prefixes_are_read_from_management_segment_names() {
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        let names = [
            format!("tandem_chaos-14131-287d000d-1_{hash}_node.0_10_0.global_mgmt"),
            format!("tandem_with_under_scores_{hash}_node.0_10_0.global_mgmt"),
            format!("iox2_{hash}_node.0_10_0.global_mgmt"),
            format!("tandem_short_{}_node.0_10_0.global_mgmt", &hash[..12]),
            format!("tandem_run-a_{hash}_node.0_10_0.dynamic"),
        ];
        let found: Vec<String> = segment_prefixes_in(names.iter().map(String::as_str))
            .into_iter()
            .collect();
        assert_eq!(
            found,
            [
                "tandem_chaos-14131-287d000d-1_",
                "tandem_with_under_scores_"
            ]
        );
    }

    /// A settled segment of a run with no node goes; a young one stays.
    #[test]
    fn a_run_that_left_only_its_management_segment_is_swept() {
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        let segment = |run: &str, age: Duration| {
            let path = Path::new(SHM_DIR).join(format!(
                "tandem_{run}-{}_{hash}_node.0_10_0.global_mgmt",
                std::process::id()
            ));
            let file = std::fs::File::create(&path).unwrap();
            file.set_modified(std::time::SystemTime::now() - age)
                .unwrap();
            path
        };
        let killed = segment("sweep-nodeless", SETTLED * 2);
        let starting = segment("sweep-starting", Duration::ZERO);
        // Opening a transport sweeps, as every process does.
        let run = crate::wire::RunId::new(&format!("sweep-own-{}", std::process::id())).unwrap();
        let transport = crate::transport::Transport::open(&run, "sweeper").unwrap();
        assert!(
            !killed.exists(),
            "the settled segment of a run without nodes stays"
        );
        assert!(starting.exists(), "a run that is starting lost its segment");
        let _ = std::fs::remove_file(&starting);
        drop(transport);
    }
}
