//! Why a recording's reading stopped before its end, and whose doing it
//! was: the run's (a file cut short) or the file set's (parts that are not
//! one recording).

/// Why a recording's reading stopped before its end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    pub kind: DamageKind,
    pub why: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DamageKind {
    /// The file ends early or is corrupt: the run stopped being written.
    CutShort,
    /// The files named as the recording's parts do not make one recording
    /// (a chain that loops back, a part of another run or recording): the
    /// file set is wrong, not the run.
    FileSet,
}

impl Damage {
    pub fn cut_short(why: impl Into<String>) -> Self {
        Self {
            kind: DamageKind::CutShort,
            why: why.into(),
        }
    }

    pub fn file_set(why: impl Into<String>) -> Self {
        Self {
            kind: DamageKind::FileSet,
            why: why.into(),
        }
    }
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.why)
    }
}
