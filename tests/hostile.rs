//! A hostile machine on the default flags: inputs that are not regular
//! files, a drive the loop cannot sample, a second user after root, a
//! planted iceoryx2 directory, a small /dev/shm.

use iceoryx2::prelude::PortFactory;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tandem_testkit::process::spawn_piped;
use tandem_testkit::users::{command_as, ensure_user, is_root};
use tandem_testkit::{
    Launch, Master, Recorder, Report, Scratch, Slave, assert_refused, edited, shared_memory_of,
};

const LIMIT: Duration = Duration::from_secs(60);

/// A named pipe nobody writes to, in the scratch directory.
fn fifo(scratch: &Scratch, name: &str) -> PathBuf {
    let path = scratch.path(name);
    let c_path = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
    path
}

#[test]
fn inputs_that_are_not_regular_files_are_exit_2_saying_what_they_are() {
    let scratch = Scratch::new("not-regular");
    let pipe = fifo(&scratch, "pipe");
    let cases: [(PathBuf, &str); 3] = [
        (pipe, "named pipe (FIFO)"),
        (PathBuf::from("/dev/zero"), "character device"),
        (scratch.dir.clone(), "a directory"),
    ];
    let mcap = scratch.path("never.mcap");
    for (path, what) in cases {
        let some = Some(path.clone());
        assert_refused(
            &edited(Master::new(&scratch.id), |m| m.run.config = some.clone()),
            what,
        );
        assert_refused(
            &edited(Slave::paper(&scratch.id), |s| s.run.config = some.clone()),
            what,
        );
        assert_refused(
            &Slave {
                gains: some.clone(),
                ..Slave::new(&scratch.id)
            },
            what,
        );
        for edit in [
            &(|r: &mut Recorder| r.config = some.clone()) as &dyn Fn(&mut Recorder),
            &|r: &mut Recorder| r.gains = some.clone(),
        ] {
            assert_refused(
                &edited(Recorder::new(&scratch.id, mcap.clone()), edit),
                what,
            );
        }
        assert_refused(
            &Report {
                files: vec![path.clone()],
                ..Report::default()
            },
            what,
        );
    }
    assert!(!mcap.exists(), "refused before creating the recording");
}

#[test]
fn a_drive_the_loop_cannot_sample_is_refused_by_every_binary_naming_drive_omega() {
    let scratch = Scratch::new("nyquist");
    let aliased = scratch.file(
        "aliased.toml",
        &tandem::config::PAPER_TOML.replace("omega = 1.5", "omega = 1e12"),
    );
    // 1000 rad/s is sampled at 1 kHz (Nyquist 3141.6 rad/s), not at 300 Hz
    // (942.5 rad/s): the check applies to the rate after --rate.
    let fast = scratch.file(
        "fast.toml",
        &tandem::config::PAPER_TOML.replace("omega = 1.5", "omega = 1000.0"),
    );
    assert_ne!(
        std::fs::read_to_string(&aliased).unwrap(),
        tandem::config::PAPER_TOML,
        "the paper config names omega as the test expects"
    );
    let mcap = scratch.path("never.mcap");
    for (config, rate) in [(&aliased, None), (&fast, Some(300.0))] {
        let some = Some(config.clone());
        assert_refused(
            &edited(Master::new(&scratch.id), |m| {
                m.run.config = some.clone();
                m.rate = rate;
            }),
            "drive.omega",
        );
        assert_refused(
            &edited(Slave::paper(&scratch.id), |s| {
                s.run.config = some.clone();
                s.rate = rate;
            }),
            "drive.omega",
        );
        assert_refused(
            &edited(Recorder::new(&scratch.id, mcap.clone()), |r| {
                r.config = some.clone();
                r.rate = rate;
            }),
            "drive.omega",
        );
    }
    assert!(!mcap.exists());
    // The same file at its own rate runs.
    let mut slave = Slave {
        run: tandem_testkit::LoopFlags {
            config: Some(fast.clone()),
            ..tandem_testkit::LoopFlags::run(&scratch.id)
        },
        ..Slave::paper(&scratch.id)
    }
    .spawn();
    let mut master = Master {
        duration: Some(0.5),
        ..edited(Master::new(&scratch.id), |m| {
            m.run.config = Some(fast.clone())
        })
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
}

/// Master and slave of `scratch`'s run, `seconds` long, as `user` (None:
/// this test's own user); both must exit 0.
fn run_loop_as(user: Option<&str>, scratch: &Scratch, seconds: f64) {
    let slave = Slave::paper(&scratch.id);
    let master = Master {
        duration: Some(seconds),
        ..Master::new(&scratch.id)
    };
    let (mut slave, mut master) = match user {
        Some(user) => (
            spawn_piped("tandem-slave", command_as(user, &scratch.id, &slave)),
            spawn_piped("tandem-master", command_as(user, &scratch.id, &master)),
        ),
        None => (slave.spawn_piped(), master.spawn_piped()),
    };
    for proc in [&mut master, &mut slave] {
        let status = proc.wait(LIMIT);
        let stderr = proc.stderr_text();
        assert!(
            status.success(),
            "{} as {user:?}: {status}: {stderr}",
            proc.name
        );
    }
}

#[test]
fn a_second_user_runs_after_root_and_neither_locks_the_other_out() {
    assert!(is_root(), "this test runs as root (it switches user)");
    run_loop_as(None, &Scratch::new("root-first"), 0.5);
    // iceoryx2's own default directory as an older Tandem, or any other
    // iceoryx2 program run by root, leaves it: root's, mode 0750.
    let default_root = Path::new("/tmp/iceoryx2");
    if !default_root.exists() {
        std::fs::create_dir(default_root).unwrap();
        std::fs::set_permissions(default_root, std::fs::Permissions::from_mode(0o750)).unwrap();
    }
    let theirs = Scratch::new("second-user");
    run_loop_as(Some("nobody"), &theirs, 0.5);
    run_loop_as(None, &Scratch::new("root-again"), 0.5);
    assert_eq!(shared_memory_of(&theirs.id), Vec::<String>::new());
}

#[test]
fn an_iceoryx2_directory_planted_by_another_user_is_refused_naming_it() {
    assert!(is_root(), "this test runs as root (it switches user)");
    let uid = ensure_user("tandem-planted");
    let planted = tandem_runtime::user_root::path_for(uid);
    let _ = std::fs::remove_dir_all(&planted);
    std::fs::create_dir(&planted).unwrap();
    let scratch = Scratch::new("planted");
    let out = command_as("tandem-planted", &scratch.id, &Master::new(&scratch.id))
        .output()
        .unwrap();
    std::fs::remove_dir_all(&planted).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let named = planted.to_string_lossy();
    assert!(stderr.contains(named.as_ref()), "{stderr}");
    assert!(stderr.contains("belongs to uid 0"), "{stderr}");
}

/// A word for `sh -c`, quoted.
fn quoted(word: &std::ffi::OsStr) -> String {
    format!("'{}'", word.to_string_lossy().replace('\'', "'\\''"))
}

/// A shell line starting `launch` (in the background when `background`).
fn shell_line(launch: &impl Launch, background: bool) -> String {
    let command = launch.command();
    let mut line = quoted(command.get_program());
    for arg in command.get_args() {
        line.push(' ');
        line.push_str(&quoted(arg));
    }
    if background {
        line.push_str(" & ");
    }
    line
}

/// Runs `script` in a mount namespace of its own whose /dev/shm is a
/// fresh tmpfs of `mib` MiB (as a container's `--shm-size`), and whose
/// iceoryx2 directory is its own too, as a container's /tmp would be:
/// iceoryx2's files there must not be seen by processes whose /dev/shm
/// is another.
fn with_shm_of(mib: u64, script: &str) -> std::process::Output {
    // SAFETY: geteuid has no preconditions.
    let root = tandem_runtime::user_root::path_for(unsafe { libc::geteuid() });
    std::fs::create_dir_all(&root).unwrap();
    // The mounts first, on their own: `mount && mount && a & b` would run
    // the mounts in the background beside `b`.
    let mount = format!(
        "mount -t tmpfs -o size={mib}m tmpfs /dev/shm || exit 9; \
         mount -t tmpfs -o mode=0700 tmpfs {} || exit 9; {script}",
        root.display()
    );
    let child = std::process::Command::new("unshare")
        .args(["-m", "sh", "-c", &mount])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut proc = tandem_testkit::Proc::new("unshare", child);
    let status = proc.wait(LIMIT);
    let stderr = proc.stderr_text();
    std::process::Output {
        status,
        stdout: Vec::new(),
        stderr: stderr.into_bytes(),
    }
}

#[test]
fn a_small_shared_memory_filesystem_is_exit_2_saying_how_much_is_needed() {
    assert!(
        is_root(),
        "this test mounts a tmpfs in a namespace of its own"
    );
    let scratch = Scratch::new("small-shm");
    let master = Master {
        duration: Some(0.5),
        wait_subscribers: Some(0),
        ..Master::new(&scratch.id)
    };
    // 8 MiB: less than the master's own sample segment (14 MB). It was
    // SIGBUS ("Bus error", exit 135) in iceoryx2's first touch of it.
    let out = with_shm_of(
        8,
        &format!("{}; echo \"exit $?\" >&2", shell_line(&master, false)),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("exit 2"), "{stderr}");
    assert!(stderr.contains("MiB in /dev/shm"), "{stderr}");
    assert!(stderr.contains("MiB free (of 8.0 MiB)"), "{stderr}");
    assert!(!stderr.contains("Bus error"), "{stderr}");
}

#[test]
fn a_whole_run_fits_in_the_shared_memory_the_docs_name_at_1_and_10_khz() {
    assert!(
        is_root(),
        "this test mounts a tmpfs in a namespace of its own"
    );
    for rate in [1000.0, 10_000.0] {
        let scratch = Scratch::new(&format!("run-shm-{rate}"));
        let recorder = Recorder {
            rate: Some(rate),
            ..Recorder::new(&scratch.id, scratch.path("run.mcap"))
        };
        let slave = Slave {
            rate: Some(rate),
            ..Slave::paper(&scratch.id)
        };
        let master = Master {
            rate: Some(rate),
            duration: Some(1.0),
            wait_subscribers: Some(2),
            ..Master::new(&scratch.id)
        };
        // Each exit status, and the most of /dev/shm the run used.
        let script = format!(
            "{}r=$!; {}s=$!; {}m=$!; peak=0; \
             while kill -0 $m 2>/dev/null; do \
               used=$(df -k --output=used /dev/shm | tail -1); \
               [ $used -gt $peak ] && peak=$used; sleep 0.05; done; \
             wait $m; echo \"master $?\" >&2; wait $s; echo \"slave $?\" >&2; \
             wait $r; echo \"recorder $?\" >&2; echo \"peak $peak KiB\" >&2",
            shell_line(&recorder, true),
            shell_line(&slave, true),
            shell_line(&master, true),
        );
        let need = tandem_runtime::shm_space::RUN_NEED_MIB;
        let out = with_shm_of(need, &script);
        let stderr = String::from_utf8_lossy(&out.stderr);
        for name in ["master", "slave", "recorder"] {
            assert!(stderr.contains(&format!("{name} 0")), "{rate} Hz: {stderr}");
        }
        let peak: u64 = stderr
            .lines()
            .find_map(|l| l.strip_prefix("peak ")?.strip_suffix(" KiB")?.parse().ok())
            .unwrap_or_else(|| panic!("{stderr}"));
        eprintln!(
            "{rate} Hz: /dev/shm peak {:.1} MiB of {need} MiB",
            peak as f64 / 1024.0
        );
        assert!(
            peak * 2 > need * 1024,
            "{need} MiB is not twice what it needs: {peak} KiB"
        );
    }
}

#[test]
fn a_bus_error_is_exit_2_naming_the_shared_memory() {
    let scratch = Scratch::new("sigbus");
    let mut master = Master {
        duration: Some(30.0),
        wait_subscribers: Some(0),
        ..Master::new(&scratch.id)
    }
    .spawn_piped();
    std::thread::sleep(Duration::from_millis(500));
    master.signal(libc::SIGBUS);
    let status = master.wait(LIMIT);
    let stderr = master.stderr_text();
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("bus error in shared memory: /dev/shm"),
        "{stderr}"
    );
    assert!(stderr.contains("KiB"), "{stderr}");
}

/// The `.data` segments of a run and their sizes.
fn data_segments(run: &tandem_runtime::wire::RunId) -> std::collections::BTreeMap<String, u64> {
    std::fs::read_dir(tandem_runtime::transport::SHM_DIR)
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            (name.starts_with(&run.prefix()) && name.ends_with(".data"))
                .then(|| (name, e.metadata().unwrap().len()))
        })
        .collect()
}

/// A new publisher of `service`'s segment against its estimate: within
/// 1 %, and the allocator's fixed few KiB on small segments.
fn assert_estimate<T: tandem_runtime::transport::Payload>(
    run: &tandem_runtime::wire::RunId,
    service: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        iceoryx2::prelude::ipc::Service,
        T,
        (),
    >,
) {
    let before = data_segments(run);
    let _publisher = tandem_runtime::transport::publisher(service).unwrap();
    let after = data_segments(run);
    let new: Vec<u64> = after
        .iter()
        .filter(|(name, _)| !before.contains_key(*name))
        .map(|(_, size)| *size)
        .collect();
    assert_eq!(new.len(), 1, "one new segment: {after:?}");
    let (estimate, actual) = (
        tandem_runtime::transport::data_segment_bytes(service),
        new[0],
    );
    eprintln!(
        "{}: estimate {estimate} B, created {actual} B",
        service.name().as_str()
    );
    assert!(
        estimate.abs_diff(actual) <= actual / 100 + 8192,
        "{estimate} vs {actual}"
    );
}

#[test]
fn the_data_segment_estimate_is_the_size_iceoryx2_creates() {
    let scratch = Scratch::new("segment-size");
    let run = tandem_runtime::wire::RunId::new(&scratch.id).unwrap();
    let transport = tandem_runtime::transport::Transport::open(&run, "segment-test").unwrap();
    assert_estimate(&run, &transport.master_service().unwrap());
    assert_estimate(&run, &transport.slave_service().unwrap());
    assert_estimate(&run, &transport.stats_service().unwrap());
}

#[test]
fn a_recorder_with_no_run_to_record_ends_by_itself_with_a_readable_file() {
    // On its default start timeout (30 s): a recorder whose master never
    // came waited forever, and a chaos run that killed the master at its
    // start never ended.
    let scratch = Scratch::new("lonely-recorder");
    let mcap = scratch.path("empty.mcap");
    let mut recorder = Recorder::new(&scratch.id, mcap.clone()).spawn_piped();
    let status = recorder.wait(LIMIT);
    let stderr = recorder.stderr_text();
    assert_eq!(status.code(), Some(5), "{stderr}");
    assert!(stderr.contains("within 30 s (--start-timeout)"), "{stderr}");
    let report = Report {
        files: vec![mcap],
        out: Some(scratch.path("report")),
        json: true,
    }
    .output();
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
}
