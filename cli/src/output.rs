//! Output files checked before a run, so a run that would end in "cannot
//! write" after minutes of work fails at once instead, naming the flag.

use crate::exit::Failure;
use std::path::Path;

/// Checks before a run that an output file can be written: it exists and is
/// writable (`/dev/stdout` in a directory nobody may write), or its
/// directory exists and is writable. A run that would end in "cannot
/// write" after minutes of work fails at once instead, naming the flag.
pub fn check_output(flag: &str, path: &Path) -> Result<(), Failure> {
    if path.exists() && !path.is_dir() && writable(path) {
        return Ok(());
    }
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(Failure::usage(format!(
            "{flag} {}: directory {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    if path.is_dir() {
        return Err(Failure::usage(format!(
            "{flag} {}: is a directory",
            path.display()
        )));
    }
    if path.as_os_str().as_encoded_bytes().contains(&0) {
        return Err(Failure::usage(format!(
            "{flag} {}: NUL in path",
            path.display()
        )));
    }
    if !writable(dir) {
        return Err(Failure::usage(format!(
            "{flag} {}: directory {} is not writable ({})",
            path.display(),
            dir.display(),
            std::io::Error::last_os_error()
        )));
    }
    Ok(())
}

/// access(2) W_OK: what this process may write, as the kernel decides.
fn writable(path: &Path) -> bool {
    let Ok(c_path) = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()) else {
        return false;
    };
    // SAFETY: a valid NUL-terminated path; access(2) only reads it.
    unsafe { libc::access(c_path.as_ptr(), libc::W_OK) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_that_cannot_be_created_is_usage_naming_the_flag() {
        let missing = check_output("--json", Path::new("/no/such/dir/out.json")).unwrap_err();
        assert_eq!(missing.exit, crate::Exit::Usage);
        assert!(missing.message.starts_with("--json /no/such/dir/out.json"));
        assert!(
            missing.message.contains("does not exist"),
            "{}",
            missing.message
        );
        let dir = std::env::temp_dir();
        let directory = check_output("--csv", &dir).unwrap_err();
        assert!(
            directory.message.contains("is a directory"),
            "{}",
            directory.message
        );
    }

    #[test]
    fn an_existing_writable_file_passes_in_a_directory_nobody_may_write() {
        assert!(check_output("--json", Path::new("/dev/null")).is_ok());
    }

    #[test]
    fn an_output_in_a_writable_directory_passes() {
        let beside = std::env::temp_dir().join(format!("tandem-cli-{}.json", std::process::id()));
        assert!(check_output("--json", &beside).is_ok());
        assert!(!beside.exists(), "the check creates nothing");
    }
}
