//! Text from a file or the command line, made safe to print: a name, a run
//! id or a path may hold control characters (a newline, BEL, an escape
//! sequence) that would move the cursor or recolour the terminal.

use std::borrow::Cow;
use std::path::Path;

/// `text` with every control character written as an escape (`\n`,
/// `\u{7}`), the rest as it is.
pub fn text(text: &str) -> Cow<'_, str> {
    escaped(text, char::is_control)
}

/// As [`text`], its line breaks kept: a message of several lines whose
/// parts may come from files.
pub fn lines(text: &str) -> Cow<'_, str> {
    escaped(text, |c| c.is_control() && c != '\n')
}

fn escaped(text: &str, escape: impl Fn(char) -> bool) -> Cow<'_, str> {
    if !text.chars().any(&escape) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if escape(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

/// A path as [`text`] prints it (bytes that are not UTF-8 shown as U+FFFD).
pub fn path(path: &Path) -> String {
    text(&path.to_string_lossy()).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped_and_the_rest_kept() {
        assert_eq!(text("run-1 µ ü"), "run-1 µ ü");
        assert!(matches!(text("plain"), Cow::Borrowed(_)));
        assert_eq!(text("a\nb\u{7}\u{1b}[31m"), "a\\nb\\u{7}\\u{1b}[31m");
        assert_eq!(text("\u{9b}2J"), "\\u{9b}2J");
        assert_eq!(path(Path::new("/tmp/x\ty.mcap")), "/tmp/x\\ty.mcap");
        assert_eq!(lines("one\ntwo\u{7}"), "one\ntwo\\u{7}");
    }
}
