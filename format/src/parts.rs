//! The parts of a split recording as one chain (docs/recording.md, "Parts"):
//! each file read once, each the next part of the same recording and run.
//! A file set made by hand (a part copied over another, a part of another
//! run dropped in) must end the reading as a wrong file set, naming both
//! files, never loop or be judged as the loop's doing.

use crate::damage::Damage;
use crate::metadata;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tandem::printable;

/// A file's identity on its file system: two names of one file (a hard or
/// symbolic link) are the same part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileId {
    device: u64,
    inode: u64,
}

impl FileId {
    pub fn of(meta: &std::fs::Metadata) -> Self {
        use std::os::unix::fs::MetadataExt;
        Self {
            device: meta.dev(),
            inode: meta.ino(),
        }
    }
}

/// What a later part must say of itself, from the part that names it.
#[derive(Debug)]
struct Expected {
    path: PathBuf,
    /// Its place in the chain, from 1.
    index: usize,
    /// The recording of the part that names it, if that part says.
    recording: Option<String>,
    previous: PathBuf,
    /// Its part record came first and agreed.
    confirmed: bool,
}

/// The chain so far: the files read, the first part's run id, and what the
/// part being read must say.
#[derive(Debug)]
pub struct PartChain {
    first: PathBuf,
    read: Vec<Option<FileId>>,
    run_id: Option<String>,
    expected: Option<Expected>,
}

impl PartChain {
    /// A chain that begins at `first` (`id`: None for bytes in memory).
    pub fn new(first: &Path, id: Option<FileId>) -> Self {
        Self {
            first: first.to_path_buf(),
            read: vec![id],
            run_id: None,
            expected: None,
        }
    }

    /// Goes on from `previous` into `next`, which `previous`'s next-part
    /// record names (with `recording`, its recording id, if it has one):
    /// a file read before is a loop.
    pub fn go_on(
        &mut self,
        previous: &Path,
        next: &Path,
        id: FileId,
        recording: Option<String>,
    ) -> Result<(), Damage> {
        if let Some(at) = self.read.iter().position(|seen| *seen == Some(id)) {
            return Err(Damage::file_set(format!(
                "{} names {} as its next part, which was read before as part {}: the chain \
                 of parts loops back",
                printable::path(previous),
                printable::path(next),
                at + 1
            )));
        }
        self.read.push(Some(id));
        self.expected = Some(Expected {
            path: next.to_path_buf(),
            index: self.read.len(),
            recording,
            previous: previous.to_path_buf(),
            confirmed: false,
        });
        Ok(())
    }

    /// A metadata record of the part being read.
    pub fn metadata(
        &mut self,
        name: &str,
        entries: &BTreeMap<String, String>,
    ) -> Result<(), Damage> {
        match &mut self.expected {
            Some(expected) if !expected.confirmed => {
                if name != metadata::PART {
                    return Err(self.not_a_part());
                }
                self.confirm(entries)
            }
            _ if name == metadata::RUN => self.same_run(entries),
            _ => Ok(()),
        }
    }

    /// Any other record with content (a message, an attachment): a later
    /// part's part record comes before it.
    pub fn content(&self) -> Result<(), Damage> {
        match &self.expected {
            Some(expected) if !expected.confirmed => Err(self.not_a_part()),
            _ => Ok(()),
        }
    }

    /// A part read to its end: a later part without its part record is not one.
    pub fn end_of_part(&self) -> Result<(), Damage> {
        self.content()
    }

    fn not_a_part(&self) -> Damage {
        let Some(expected) = &self.expected else {
            return Damage::file_set("not a part");
        };
        Damage::file_set(format!(
            "{} is named as part {} of the recording {} begins, but it does not begin with a \
             part record ({}): it is not a part of that recording (a copy of another file?)",
            printable::path(&expected.path),
            expected.index,
            printable::path(&self.first),
            metadata::PART
        ))
    }

    fn confirm(&mut self, entries: &BTreeMap<String, String>) -> Result<(), Damage> {
        let Some(expected) = &mut self.expected else {
            return Ok(());
        };
        let path = printable::path(&expected.path);
        let index = entries.get(metadata::PART_INDEX).map(String::as_str);
        if index != Some(expected.index.to_string().as_str()) {
            return Err(Damage::file_set(format!(
                "{path} is named as part {} of the recording {} begins, but says it is part {}",
                expected.index,
                printable::path(&self.first),
                printable::text(index.unwrap_or("(none)"))
            )));
        }
        let theirs = entries.get(metadata::PART_RECORDING);
        if let (Some(ours), Some(theirs)) = (&expected.recording, theirs)
            && ours != theirs
        {
            return Err(Damage::file_set(format!(
                "{path} is part {} of another recording ({}) than {} ({ours}): the file set \
                 mixes two recordings",
                expected.index,
                printable::text(theirs),
                printable::path(&expected.previous)
            )));
        }
        expected.confirmed = true;
        Ok(())
    }

    /// The first part's run id is the recording's; a later part of another
    /// run does not belong to it.
    fn same_run(&mut self, entries: &BTreeMap<String, String>) -> Result<(), Damage> {
        let theirs = entries.get(metadata::RUN_ID);
        let Some(expected) = &self.expected else {
            self.run_id = theirs.cloned();
            return Ok(());
        };
        match (&self.run_id, theirs) {
            (Some(ours), Some(theirs)) if ours != theirs => Err(Damage::file_set(format!(
                "{} is of run {}, not of run {} that {} records: the file set mixes two runs",
                printable::path(&expected.path),
                printable::text(theirs),
                printable::text(ours),
                printable::path(&self.first)
            ))),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::damage::DamageKind;

    fn id(inode: u64) -> FileId {
        FileId { device: 1, inode }
    }

    fn entries(pairs: &[(&str, &str)]) -> BTreeMap<String, String> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    fn part(index: &str, recording: &str) -> BTreeMap<String, String> {
        entries(&[
            (metadata::PART_INDEX, index),
            (metadata::PART_RECORDING, recording),
        ])
    }

    fn chain() -> PartChain {
        let mut chain = PartChain::new(Path::new("run.mcap"), Some(id(1)));
        let run = entries(&[(metadata::RUN_ID, "a")]);
        chain.metadata(metadata::RUN, &run).unwrap();
        chain
    }

    #[test]
    fn each_next_part_of_the_same_recording_and_run_goes_on() {
        let mut chain = chain();
        let (first, second) = (Path::new("run.mcap"), Path::new("run.002.mcap"));
        chain.go_on(first, second, id(2), Some("r".into())).unwrap();
        chain.metadata(metadata::PART, &part("2", "r")).unwrap();
        let run = entries(&[(metadata::RUN_ID, "a")]);
        chain.metadata(metadata::RUN, &run).unwrap();
        chain.content().unwrap();
        chain.end_of_part().unwrap();
        let third = Path::new("run.003.mcap");
        chain.go_on(second, third, id(3), None).unwrap();
        chain.metadata(metadata::PART, &part("3", "r")).unwrap();
    }

    #[test]
    fn a_file_read_before_is_a_loop_naming_both_files() {
        let mut chain = chain();
        let (first, second) = (Path::new("run.mcap"), Path::new("run.002.mcap"));
        chain.go_on(first, second, id(2), None).unwrap();
        chain.metadata(metadata::PART, &part("2", "r")).unwrap();
        let looped = chain.go_on(second, first, id(1), None).unwrap_err();
        assert_eq!(looped.kind, DamageKind::FileSet);
        assert!(
            looped.why.contains("run.002.mcap names run.mcap") && looped.why.contains("part 1"),
            "{looped}"
        );
        let itself = chain.go_on(second, second, id(2), None).unwrap_err();
        assert!(itself.why.contains("loops back"), "{itself}");
    }

    #[test]
    fn a_later_part_that_is_not_the_next_of_this_recording_and_run_is_named() {
        let go = || {
            let mut chain = chain();
            let next = Path::new("run.002.mcap");
            chain
                .go_on(Path::new("run.mcap"), next, id(2), Some("r".into()))
                .unwrap();
            chain
        };
        let copy = go().content().unwrap_err();
        assert!(
            copy.why.contains("does not begin with a part record"),
            "{copy}"
        );
        let copy = go().metadata(metadata::RUN, &BTreeMap::new()).unwrap_err();
        assert!(
            copy.why.contains("run.002.mcap is named as part 2"),
            "{copy}"
        );
        let third = go().metadata(metadata::PART, &part("3", "r")).unwrap_err();
        assert!(third.why.contains("says it is part 3"), "{third}");
        let other = go().metadata(metadata::PART, &part("2", "s")).unwrap_err();
        assert!(other.why.contains("mixes two recordings"), "{other}");
        let mut chain = go();
        chain.metadata(metadata::PART, &part("2", "r")).unwrap();
        let run = entries(&[(metadata::RUN_ID, "b")]);
        let swapped = chain.metadata(metadata::RUN, &run).unwrap_err();
        assert!(
            swapped
                .why
                .contains("of run b, not of run a that run.mcap records"),
            "{swapped}"
        );
        assert_eq!(swapped.kind, DamageKind::FileSet);
    }
}
