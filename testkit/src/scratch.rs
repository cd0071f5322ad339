//! A directory and a run id of one test, so tests that run in parallel
//! never share files or iceoryx2 services.

use std::path::PathBuf;

pub struct Scratch {
    pub id: String,
    pub dir: PathBuf,
}

impl Scratch {
    /// `test` must be unique among the tests of one test binary; the pid
    /// makes it unique across binaries and runs.
    pub fn new(test: &str) -> Self {
        let id = format!("{test}-{}", std::process::id());
        let dir = std::env::temp_dir().join(format!("tandem-it-{id}"));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("scratch {}: {e}", dir.display()));
        Self { id, dir }
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes a file into the scratch directory and returns its path.
    pub fn file(&self, name: &str, contents: &str) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, contents).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        path
    }
}

impl Drop for Scratch {
    /// Kept when the test failed, as evidence; removed otherwise.
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}
