//! Scratch directories for tests, removed when the test that made them
//! passes and kept, for a look at what went wrong, when it fails.

use std::ffi::OsStr;
use std::ops::Deref;
use std::path::{Path, PathBuf};

/// `<temporary directory>/cordon-<kind>-<process id>-<name>`, removed when
/// dropped unless the thread is panicking (a failing test).
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl Scratch {
    /// The directory, emptied of what an earlier test left; created too
    /// when `create`.
    pub fn new(kind: &str, name: &str, create: bool) -> Scratch {
        let d = std::env::temp_dir().join(format!("cordon-{kind}-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        if create {
            std::fs::create_dir_all(&d).unwrap();
        }
        Scratch(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl Deref for Scratch {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<OsStr> for Scratch {
    fn as_ref(&self) -> &OsStr {
        self.0.as_os_str()
    }
}
