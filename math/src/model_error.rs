//! A mistake in a model file, named by its entry (`mode[1].A[2]`), and
//! the checks of its names and labels that every part of a model shares.

/// The longest name of a model, a state or an input, in characters.
pub const MAX_NAME_CHARS: usize = 32;
/// The longest mode name or unit, in characters (they are labels, shown in
/// figures and legends, never part of a message path).
pub const MAX_LABEL_CHARS: usize = 64;

/// A mistake in a model, naming its entry.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{entry}: {message}")]
pub struct ModelError {
    pub entry: String,
    pub message: String,
}

pub fn error(entry: impl Into<String>, message: impl Into<String>) -> ModelError {
    ModelError {
        entry: entry.into(),
        message: message.into(),
    }
}

/// A name that is a field of the recording's messages and a word in a
/// Foxglove message path (`/master/state.x1`) and that prints as itself:
/// an ASCII letter, then letters, digits and underscores.
pub fn identifier(entry: &str, name: &str) -> Result<(), ModelError> {
    let mut chars = name.chars();
    let first_letter = chars.next().is_some_and(|c| c.is_ascii_alphabetic());
    let rest = chars.all(|c| c.is_ascii_alphanumeric() || c == '_');
    if name.is_empty() {
        return Err(error(entry, "is empty"));
    }
    if name.chars().count() > MAX_NAME_CHARS {
        return Err(error(
            entry,
            format!(
                "{:?} has {} characters; a name has at most {MAX_NAME_CHARS}",
                name,
                name.chars().count()
            ),
        ));
    }
    if !(first_letter && rest) {
        return Err(error(
            entry,
            format!(
                "{name:?} is not a name: a name is an ASCII letter, then letters, digits and \
                 underscores (a field in Foxglove's message paths, and text any terminal prints)"
            ),
        ));
    }
    Ok(())
}

/// A label (a mode's name, a unit): any text but control characters, which
/// a terminal would act on.
pub fn label(entry: &str, text: &str) -> Result<(), ModelError> {
    if text.chars().any(char::is_control) {
        return Err(error(entry, format!("{text:?} holds a control character")));
    }
    if text.chars().count() > MAX_LABEL_CHARS {
        return Err(error(
            entry,
            format!("{text:?} is longer than {MAX_LABEL_CHARS} characters"),
        ));
    }
    Ok(())
}
