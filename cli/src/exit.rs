//! One exit-code scheme for every Tandem binary and script, so scripts and
//! CI can tell failures apart without parsing messages, and the `main` that
//! applies it. Each binary lists the codes it returns in its `--help`
//! ([`Exit::help`]); docs/loop.md's table is checked against both.

/// Process exit status: a code means the same thing in every binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Exit {
    Ok = 0,
    /// The program could not do its work (I/O, IPC, solver crash).
    Runtime = 1,
    /// Bad usage or bad input (flags, config, gains file, a recording that
    /// cannot be read).
    Usage = 2,
    /// No certificate: the synthesis is infeasible, or a recording's gain
    /// has none for its object.
    NoCertificate = 3,
    /// A budget was exceeded: deadlines, lost samples, held ticks past N_max.
    Budget = 4,
    /// The peer process was lost.
    PeerLost = 5,
    /// A replay differs from its recording.
    Diverged = 6,
    /// A recording is cut short.
    Incomplete = 7,
    /// A check failed: a fault run broke an invariant, or a run was judged
    /// other than expected.
    CheckFailed = 8,
    /// This machine lacks what the program needs (root, network namespaces).
    Unavailable = 9,
}

impl Exit {
    /// Every code, in order.
    pub const ALL: [Exit; 10] = [
        Exit::Ok,
        Exit::Runtime,
        Exit::Usage,
        Exit::NoCertificate,
        Exit::Budget,
        Exit::PeerLost,
        Exit::Diverged,
        Exit::Incomplete,
        Exit::CheckFailed,
        Exit::Unavailable,
    ];

    pub fn code(self) -> u8 {
        self as u8
    }

    /// What the code means, in the words of every `--help` and the docs.
    pub fn meaning(self) -> &'static str {
        match self {
            Exit::Ok => "ok",
            Exit::Runtime => "runtime failure (I/O, IPC, solver crash)",
            Exit::Usage => {
                "bad usage or bad input (flags, config, gains file, unreadable recording)"
            }
            Exit::NoCertificate => {
                "no certificate (infeasible synthesis, or the gain has none for the object)"
            }
            Exit::Budget => "a budget exceeded (deadlines, lost samples, held ticks past N_max)",
            Exit::PeerLost => "peer lost",
            Exit::Diverged => "a replay differs from its recording",
            Exit::Incomplete => "a recording is cut short",
            Exit::CheckFailed => {
                "a check failed (a broken invariant, a run judged other than expected)"
            }
            Exit::Unavailable => "unavailable on this machine (root, network namespaces)",
        }
    }

    /// The "Exit codes:" section of a binary's `--help`, for the codes it
    /// returns.
    pub fn help(codes: &[Exit]) -> String {
        let mut out = String::from("Exit codes:");
        for exit in codes {
            out.push_str(&format!("\n  {}  {}", exit.code(), exit.meaning()));
        }
        out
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

    /// Prints the message to stderr under the program's name and returns
    /// the code; a control character from a file or path in it is escaped.
    pub fn report(&self, program: &str) -> std::process::ExitCode {
        let message = tandem::printable::lines(&self.message);
        eprintln!("{program}: error: {message}");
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
        let codes = Exit::ALL.map(Exit::code);
        assert_eq!(codes, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
    }
}
