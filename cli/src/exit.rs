//! One exit-code scheme for every Tandem binary, so scripts and CI can tell
//! failures apart without parsing messages, and the `main` that applies it.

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
}
