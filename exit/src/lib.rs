//! One exit-code scheme for every Tandem binary, so scripts and CI can tell
//! failures apart without parsing messages.

use std::path::Path;

/// Process exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Exit {
    Ok = 0,
    /// Something failed at run time (I/O, IPC, solver crash).
    Runtime = 1,
    /// Bad usage or bad input (flags, config, gains file).
    Usage = 2,
    /// The synthesis problem is infeasible.
    Infeasible = 3,
    /// A deadline or lost-sample budget was exceeded.
    Budget = 4,
    /// The peer process was lost.
    PeerLost = 5,
}

impl Exit {
    pub fn code(self) -> u8 {
        self as u8
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(exit: Exit) -> Self {
        std::process::ExitCode::from(exit.code())
    }
}

/// An error on its way out of `main`, with the exit code it deserves.
#[derive(Debug)]
pub struct Failure {
    pub exit: Exit,
    pub message: String,
}

impl Failure {
    pub fn new(exit: Exit, message: impl std::fmt::Display) -> Self {
        Self {
            exit,
            message: message.to_string(),
        }
    }

    pub fn usage(message: impl std::fmt::Display) -> Self {
        Self::new(Exit::Usage, message)
    }

    pub fn runtime(message: impl std::fmt::Display) -> Self {
        Self::new(Exit::Runtime, message)
    }

    /// Prints the message to stderr under the program's name and returns the code.
    pub fn report(&self, program: &str) -> std::process::ExitCode {
        eprintln!("{program}: error: {}", self.message);
        self.exit.into()
    }
}

impl From<tandem::config::ConfigError> for Failure {
    fn from(e: tandem::config::ConfigError) -> Self {
        Self::usage(e)
    }
}

impl From<tandem::gains::GainsError> for Failure {
    fn from(e: tandem::gains::GainsError) -> Self {
        match e {
            tandem::gains::GainsError::Write { .. } => Self::runtime(e),
            _ => Self::usage(e),
        }
    }
}

/// Runs `body` and turns its outcome into an exit code.
pub fn run_main(
    program: &str,
    body: impl FnOnce() -> Result<(), Failure>,
) -> std::process::ExitCode {
    restore_default_sigpipe();
    match body() {
        Ok(()) => Exit::Ok.into(),
        Err(failure) => failure.report(program),
    }
}

/// Rust ignores SIGPIPE, which turns `tool | head` into a panic on the next
/// print; a command-line tool should end quietly instead, as others do.
fn restore_default_sigpipe() {
    // SAFETY: setting a signal disposition to its default has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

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
    fn the_codes_scripts_rely_on_do_not_move() {
        let codes = [
            Exit::Ok,
            Exit::Runtime,
            Exit::Usage,
            Exit::Infeasible,
            Exit::Budget,
            Exit::PeerLost,
        ]
        .map(Exit::code);
        assert_eq!(codes, [0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn an_output_that_cannot_be_created_is_usage_naming_the_flag() {
        let missing = check_output("--json", Path::new("/no/such/dir/out.json")).unwrap_err();
        assert_eq!(missing.exit, Exit::Usage);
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
        let beside = std::env::temp_dir().join(format!("tandem-exit-{}.json", std::process::id()));
        assert!(check_output("--json", &beside).is_ok());
        assert!(!beside.exists(), "the check creates nothing");
    }
}
