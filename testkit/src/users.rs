//! Running a binary as another user (root runs the tests, here and in CI):
//! for what a shared machine does to Tandem.

use crate::launch::Launch;
use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::process::Command;

/// Whether this test process may switch users.
pub fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// The uid of `name`, created (a system user without a home) if absent.
pub fn ensure_user(name: &str) -> u32 {
    let uid = |name: &str| {
        let out = Command::new("id")
            .args(["-u", name])
            .output()
            .expect("id runs");
        out.status
            .success()
            .then(|| {
                String::from_utf8_lossy(&out.stdout)
                    .trim()
                    .parse::<u32>()
                    .ok()
            })
            .flatten()
    };
    if let Some(uid) = uid(name) {
        return uid;
    }
    let status = Command::new("useradd")
        .args([
            "--system",
            "--no-create-home",
            "--shell",
            "/usr/sbin/nologin",
            name,
        ])
        .status()
        .expect("useradd runs");
    assert!(status.success(), "useradd {name} failed");
    uid(name).expect("the user just added")
}

/// A copy of `launch`'s release binary that any user can run (the checkout
/// may sit where others cannot read), under a directory named by `tag`.
fn shared_copy<L: Launch>(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-bin-{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    let copy = dir.join(L::BINARY);
    if !copy.exists() {
        std::fs::copy(crate::binaries::path(L::BINARY), &copy).unwrap();
        std::fs::set_permissions(&copy, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    copy
}

/// `launch` as `user`, by runuser, from the scratch directory `/`.
pub fn command_as<L: Launch>(user: &str, tag: &str, launch: &L) -> Command {
    let mut command = Command::new("runuser");
    command
        .args(["-u", user, "--"])
        .arg(shared_copy::<L>(tag))
        .args(launch.argv())
        .current_dir("/");
    command
}
