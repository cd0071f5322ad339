//! Exit codes as tests assert them: `tests/exit_codes.rs` finds every
//! `assert_exit("PROGRAM", Exit::NAME, ...)` in the test sources, so each
//! code docs/loop.md gives a program is shown returned by some test.

use std::process::Output;
use tandem_cli::Exit;

/// Asserts that `program` ended with `expected`, showing what it said.
pub fn assert_exit(program: &str, expected: Exit, out: &Output) {
    assert_eq!(
        out.status.code(),
        Some(i32::from(expected.code())),
        "{program}: expected exit {} ({}), got {}\nstdout: {}\nstderr: {}",
        expected.code(),
        expected.meaning(),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
