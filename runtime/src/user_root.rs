//! Each user's own iceoryx2 root directory. iceoryx2's default,
//! `/tmp/iceoryx2/`, is created by the first user who runs it, mode 0750:
//! every other user on the machine is then locked out. A directory per
//! user keeps users apart; each checks the directory it is given is really
//! its own before it trusts it.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Why a user's iceoryx2 directory cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "iceoryx2 directory {}: {problem}; {remedy}",
    path.display()
)]
pub struct RootError {
    pub path: PathBuf,
    pub problem: String,
    pub remedy: &'static str,
}

/// What a found directory entry is, as far as the check needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Found {
    pub is_dir: bool,
    pub is_symlink: bool,
    pub uid: u32,
    pub mode: u32,
}

impl Found {
    fn of(meta: &std::fs::Metadata) -> Self {
        Self {
            is_dir: meta.is_dir(),
            is_symlink: meta.file_type().is_symlink(),
            uid: meta.uid(),
            mode: meta.permissions().mode() & 0o7777,
        }
    }
}

const REMOVE: &str = "remove it (its owner, or root, can) and start again";

/// Whether `found` at `path` may serve as the directory of user `uid`:
/// a real directory (not a link someone planted), ours, and writable by
/// nobody else.
pub fn check(path: &Path, found: Found, uid: u32) -> Result<(), RootError> {
    let problem = if found.is_symlink {
        Some("is a symbolic link, not a directory".to_string())
    } else if !found.is_dir {
        Some("is not a directory".to_string())
    } else if found.uid != uid {
        Some(format!(
            "belongs to uid {}, not to this user (uid {uid})",
            found.uid
        ))
    } else if found.mode & 0o022 != 0 {
        Some(format!(
            "is writable by others (mode {:o})",
            found.mode & 0o777
        ))
    } else {
        None
    };
    match problem {
        Some(problem) => Err(RootError {
            path: path.to_path_buf(),
            problem,
            remedy: REMOVE,
        }),
        None => Ok(()),
    }
}

/// The iceoryx2 root directory of user `uid` (with the trailing slash
/// iceoryx2 expects).
pub fn path_for(uid: u32) -> PathBuf {
    PathBuf::from(format!("/tmp/iceoryx2-{uid}/"))
}

/// This process's iceoryx2 root, created (0700) if absent and checked.
pub fn prepare() -> Result<PathBuf, RootError> {
    // SAFETY: geteuid has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let path = path_for(uid);
    match std::fs::DirBuilder::new().mode(0o700).create(&path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(RootError {
                path,
                problem: format!("cannot be created: {e}"),
                remedy: "make /tmp writable for this user",
            });
        }
    }
    let meta = std::fs::symlink_metadata(&path).map_err(|e| RootError {
        path: path.clone(),
        problem: format!("cannot be read: {e}"),
        remedy: REMOVE,
    })?;
    check(&path, Found::of(&meta), uid)?;
    // iceoryx2 makes these on first use; made here, where one already there
    // is fine, processes starting together on a fresh root do not race
    // each other to make them.
    for sub in SUBDIRECTORIES {
        std::fs::DirBuilder::new()
            .mode(0o750)
            .recursive(true)
            .create(path.join(sub))
            .map_err(|e| RootError {
                path: path.join(sub),
                problem: format!("cannot be created: {e}"),
                remedy: REMOVE,
            })?;
    }
    Ok(path)
}

/// The directories iceoryx2 0.10 keeps under its root (`Global::node_dir`,
/// `Global::service_dir`).
pub const SUBDIRECTORIES: [&str; 2] = ["nodes", "services"];

#[cfg(test)]
mod tests {
    use super::*;

    const MINE: Found = Found {
        is_dir: true,
        is_symlink: false,
        uid: 1000,
        mode: 0o700,
    };

    #[test]
    fn my_own_private_directory_is_accepted() {
        assert_eq!(check(Path::new("/tmp/x"), MINE, 1000), Ok(()));
        let group_readable = Found {
            mode: 0o750,
            ..MINE
        };
        assert_eq!(check(Path::new("/tmp/x"), group_readable, 1000), Ok(()));
    }

    #[test]
    fn another_users_directory_is_refused_naming_both_users() {
        let err = check(Path::new("/tmp/iceoryx2-1000/"), MINE, 0).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("/tmp/iceoryx2-1000/"), "{text}");
        assert!(text.contains("belongs to uid 1000"), "{text}");
        assert!(text.contains("(uid 0)"), "{text}");
    }

    #[test]
    fn a_link_a_file_or_a_shared_directory_is_refused() {
        let path = Path::new("/tmp/x");
        let link = Found {
            is_symlink: true,
            is_dir: false,
            ..MINE
        };
        assert!(
            check(path, link, 1000)
                .unwrap_err()
                .problem
                .contains("symbolic link")
        );
        let file = Found {
            is_dir: false,
            ..MINE
        };
        assert!(
            check(path, file, 1000)
                .unwrap_err()
                .problem
                .contains("not a directory")
        );
        let open = Found {
            mode: 0o1777,
            ..MINE
        };
        assert!(
            check(path, open, 1000)
                .unwrap_err()
                .problem
                .contains("writable by others")
        );
    }

    #[test]
    fn each_user_has_a_directory_of_their_own() {
        assert_ne!(path_for(0), path_for(1000));
        assert!(path_for(1000).to_string_lossy().ends_with('/'));
    }
}
