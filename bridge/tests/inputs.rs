//! A Zenoh config that is not a regular file is exit 2 saying what it is,
//! at once: Zenoh itself would wait on a named pipe for a writer forever.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn a_zenoh_config_that_is_not_a_file_is_exit_2_at_once() {
    let dir = std::env::temp_dir().join(format!("tandem-bridge-inputs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pipe = dir.join("zenoh.json5");
    let c_pipe = std::ffi::CString::new(pipe.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c_pipe.as_ptr(), 0o600) }, 0);
    for (path, what) in [
        (pipe.as_path(), "named pipe (FIFO)"),
        (std::path::Path::new("/dev/zero"), "character device"),
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_tandem-bridge"))
            .args([
                "--side",
                "slave",
                "--run-id",
                "bridge-inputs",
                "--zenoh-config",
            ])
            .arg(path)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let started = Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > Duration::from_secs(20) {
                let _ = child.kill();
                panic!("tandem-bridge hangs on {}", path.display());
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains("--zenoh-config") && stderr.contains(what),
            "{stderr}"
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}
