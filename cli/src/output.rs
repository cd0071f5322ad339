//! Output files checked before a run, so a run that would end in "cannot
//! write" after minutes of work fails at once instead, naming the flag.

use crate::exit::Failure;
use std::path::Path;

/// Checks before a run that an output file can be created: its directory
/// exists and is writable. A run that would end in "cannot write" after
/// minutes of work fails at once instead, naming the flag.
pub fn check_output(flag: &str, path: &Path) -> Result<(), Failure> {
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
    let c_dir = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes())
        .map_err(|_| Failure::usage(format!("{flag} {}: NUL in path", path.display())))?;
    // SAFETY: a valid NUL-terminated path; access(2) only reads it.
    if unsafe { libc::access(c_dir.as_ptr(), libc::W_OK) } != 0 {
        return Err(Failure::usage(format!(
            "{flag} {}: directory {} is not writable ({})",
            path.display(),
            dir.display(),
            std::io::Error::last_os_error()
        )));
    }
    Ok(())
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
    fn an_output_in_a_writable_directory_passes() {
        let beside = std::env::temp_dir().join(format!("tandem-cli-{}.json", std::process::id()));
        assert!(check_output("--json", &beside).is_ok());
        assert!(!beside.exists(), "the check creates nothing");
    }
}
