//! All-or-nothing output: every file a command writes (`run`, `compare`,
//! `sweep`) is staged in a hidden directory inside the output directory and
//! moved into place only once all are complete.
//!
//! * The output directory is locked (`.cordon.lock`, an advisory lock held
//!   for the command's life): a second command on the same `--out` fails at
//!   once instead of mixing its files with the first's.
//! * Before anything moves, every destination is checked (absent or a
//!   regular file, its directory absent or a directory); then each staged
//!   file is renamed over its destination, which replaces it atomically.
//! * Names the command owns but did not write this time are removed, so no
//!   stale file of an earlier run stays beside the new ones.
//! * A failure, a signal (see [`crate::interrupt`]) or dropping an
//!   uncommitted `Staging` removes the staging directory, the lock file and
//!   every directory the command created for `--out`.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::interrupt::{self, Pending};

/// The lock file in an output directory.
pub const LOCK_FILE: &str = ".cordon.lock";
/// Prefix of the staging directory in an output directory.
const STAGE_PREFIX: &str = ".cordon-partial-";

/// Staged outputs of one command (see the module documentation).
pub struct Staging {
    dir: PathBuf,
    stage: PathBuf,
    files: Vec<String>,
    owned: Vec<String>,
    key: u64,
    pending: Pending,
    _lock: File,
    committed: bool,
}

/// The names `cordon run` writes into its directory.
pub const RUN_FILES: &[&str] = &[
    "summary.json",
    "timeseries.csv",
    "distances.png",
    "distances.svg",
    "trajectories.png",
    "trajectories.svg",
    "controls.png",
    "controls.svg",
    "lyapunov.png",
    "lyapunov.svg",
    "animation.gif",
    "log.mcap",
];
/// The names `cordon compare` writes at the top of its directory (and
/// [`RUN_FILES`] in `blf/` and `qlf/`).
pub const COMPARE_FILES: &[&str] = &[
    "compare.md",
    "compare-distances.png",
    "compare-distances.svg",
    "compare-trajectories.png",
    "compare-trajectories.svg",
    "compare-controls.png",
    "compare-controls.svg",
    "compare-lyapunov.png",
    "compare-lyapunov.svg",
    "compare-animation.gif",
];
/// The names `cordon sweep` writes.
pub const SWEEP_FILES: &[&str] = &[
    "runs.csv",
    "sweep.json",
    "sweep.png",
    "sweep.svg",
    "sweep-heatmap.png",
    "sweep-heatmap.svg",
];

/// The relative names `cordon compare` owns.
pub fn compare_names() -> Vec<String> {
    let mut v: Vec<String> = COMPARE_FILES.iter().map(|s| s.to_string()).collect();
    for law in ["blf", "qlf"] {
        v.extend(RUN_FILES.iter().map(|f| format!("{law}/{f}")));
    }
    v
}

/// Checks that `dir` can take the files `owned` (relative names): the
/// nearest existing ancestor is a directory, `dir` is not a dangling
/// symbolic link, and no owned name is a directory or other non-file.
pub fn check_out_dir<S: AsRef<str>>(dir: &Path, owned: &[S]) -> std::result::Result<(), String> {
    let shown = dir.display();
    if dir.as_os_str().is_empty() {
        return Err("--out: the directory name is empty".into());
    }
    for p in dir.ancestors().filter(|p| !p.as_os_str().is_empty()) {
        match fs::symlink_metadata(p) {
            Err(_) => continue,
            Ok(m) if m.file_type().is_symlink() && !p.exists() => {
                return Err(format!(
                    "--out {shown}: {} is a symbolic link to nothing",
                    p.display()
                ))
            }
            Ok(_) if !p.is_dir() => {
                return Err(format!(
                    "--out {shown}: {} exists and is not a directory",
                    p.display()
                ))
            }
            Ok(_) => break,
        }
    }
    for name in owned {
        let p = dir.join(name.as_ref());
        if let Some(parent) = p.parent().filter(|q| *q != dir) {
            if parent.exists() && !parent.is_dir() {
                return Err(format!(
                    "--out {shown}: {} is in the way (not a directory)",
                    parent.display()
                ));
            }
        }
        if let Ok(m) = fs::symlink_metadata(&p) {
            if !(m.is_file() || m.file_type().is_symlink() && p.is_file()) {
                return Err(format!(
                    "--out {shown}: {} is in the way (not a regular file)",
                    p.display()
                ));
            }
        }
    }
    Ok(())
}

impl Staging {
    /// Creates `dir` (and missing parents), locks it and makes its staging
    /// directory. `owned` are the relative names this command writes.
    pub fn new<S: AsRef<str>>(dir: &Path, owned: &[S]) -> Result<Self> {
        let owned: Vec<String> = owned.iter().map(|s| s.as_ref().to_string()).collect();
        check_out_dir(dir, &owned).map_err(anyhow::Error::msg)?;
        // Directories to create, deepest first.
        let created: Vec<PathBuf> = dir
            .ancestors()
            .filter(|p| !p.as_os_str().is_empty())
            .take_while(|p| fs::symlink_metadata(p).is_err())
            .map(Path::to_path_buf)
            .collect();
        let mut pending = Pending {
            created,
            ..Pending::default()
        };
        // Every directory and file made here is made under the guard of
        // the pending list, so a signal's handler, which holds the same
        // guard from its first removal to the exit, removes either all of
        // it or finds none of it begun.
        let mut list = interrupt::hold();
        let key = interrupt::register(&mut list, pending.clone());
        // Until `Self` exists, failures clean up here.
        let fail = |list: &mut Vec<(u64, Pending)>, pending: &Pending, e: anyhow::Error| -> anyhow::Error {
            pending.remove();
            interrupt::unregister(list, key);
            e
        };
        if let Err(e) = fs::create_dir_all(dir) {
            return Err(fail(
                &mut list,
                &pending,
                anyhow::anyhow!("cannot create output directory {}: {e}", dir.display()),
            ));
        }
        let lock_path = dir.join(LOCK_FILE);
        let lock = match lock_dir(&lock_path) {
            Ok(l) => l,
            Err(e) => return Err(fail(&mut list, &pending, e)),
        };
        pending.lock = Some(lock_path);
        // The lock is ours: staging directories left by killed commands
        // are no one's.
        if let Ok(entries) = fs::read_dir(dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(STAGE_PREFIX) {
                    let _ = fs::remove_dir_all(e.path());
                }
            }
        }
        let stage = dir.join(format!("{STAGE_PREFIX}{}", std::process::id()));
        pending.stage = Some(stage.clone());
        interrupt::update(&mut list, key, pending.clone());
        if let Err(e) = fs::create_dir(&stage) {
            return Err(fail(
                &mut list,
                &pending,
                anyhow::anyhow!("cannot write in {}: {e}", dir.display()),
            ));
        }
        drop(list);
        Ok(Self {
            dir: dir.to_path_buf(),
            stage,
            files: Vec::new(),
            owned,
            key,
            pending,
            _lock: lock,
            committed: false,
        })
    }

    /// The output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The staged path of the final file `name` (relative, `/`-separated),
    /// creating its directory in the stage.
    ///
    /// The directory is made under the guard of the pending list, so a
    /// signal's handler cannot remove the stage between the two and leave
    /// a stage made again after it (the handler holds the guard until the
    /// process exits). A file the caller then creates in a removed stage
    /// fails, which the exit overtakes.
    pub fn path(&mut self, name: &str) -> PathBuf {
        let _list = interrupt::hold();
        self.path_held(name)
    }

    /// [`Self::path`] for a caller holding the guard.
    fn path_held(&mut self, name: &str) -> PathBuf {
        let p = self.stage.join(name);
        if let Some(parent) = p.parent() {
            let _ = fs::create_dir_all(parent);
        }
        if !self.files.iter().any(|f| f == name) {
            self.files.push(name.to_string());
        }
        p
    }

    /// Creates the staged file for `name`, its directory and the file
    /// both under the guard of the pending list (see [`Self::path`]).
    pub fn create(&mut self, name: &str) -> Result<BufWriter<File>> {
        let list = interrupt::hold();
        let p = self.path_held(name);
        let f =
            File::create(&p).with_context(|| format!("cannot write {}", self.dir.join(name).display()))?;
        drop(list);
        Ok(BufWriter::with_capacity(1 << 16, f))
    }

    /// Writes `bytes` as `name`.
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let mut w = self.create(name)?;
        w.write_all(bytes)
            .and_then(|()| w.flush())
            .with_context(|| format!("cannot write {}", self.dir.join(name).display()))?;
        Ok(())
    }

    /// Moves every staged file into place; returns their final paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        let mut list = interrupt::hold();
        let written: Vec<&String> = self
            .files
            .iter()
            .filter(|f| self.stage.join(f.as_str()).is_file())
            .collect();
        // Nothing moves unless everything can.
        check_out_dir(&self.dir, &self.owned).map_err(anyhow::Error::msg)?;
        for f in &written {
            if let Some(parent) = self.dir.join(f.as_str()).parent() {
                if fs::symlink_metadata(parent).is_ok() && !parent.is_dir() {
                    bail!("cannot write {}: it is not a directory", parent.display());
                }
            }
        }
        for name in &self.owned {
            let p = self.dir.join(name);
            if !written.contains(&name) && p.is_file() {
                let _ = fs::remove_file(&p);
            }
        }
        let mut out = Vec::with_capacity(written.len());
        for f in &written {
            let fin = self.dir.join(f.as_str());
            if let Some(parent) = fin.parent() {
                fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
            }
            fs::rename(self.stage.join(f.as_str()), &fin)
                .with_context(|| format!("cannot move {} into place", fin.display()))?;
            out.push(fin);
        }
        self.committed = true;
        // The outputs are in place: the created directories stay.
        let done = Pending {
            created: Vec::new(),
            ..self.pending.clone()
        };
        done.remove();
        interrupt::unregister(&mut list, self.key);
        Ok(out)
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let mut list = interrupt::hold();
            self.pending.remove();
            interrupt::unregister(&mut list, self.key);
        }
    }
}

/// Opens and locks `path`, failing at once if another command holds it.
fn lock_dir(path: &Path) -> Result<File> {
    for _ in 0..3 {
        let f = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        if !try_lock(&f).with_context(|| format!("cannot lock {}", path.display()))? {
            bail!(
                "--out {}: another cordon command is writing there (it holds {LOCK_FILE}); \
                 wait for it or choose another directory",
                path.parent().unwrap_or(path).display()
            );
        }
        // The holder before us may have removed the file as we opened it:
        // the lock counts only if it is on the file the path names.
        if same_file(&f, path) {
            return Ok(f);
        }
    }
    bail!("cannot lock {}: it keeps being replaced", path.display())
}

/// An exclusive advisory lock (`flock`) on `f`, released when the process
/// ends however it ends; `Ok(false)` if another process holds one.
#[cfg(unix)]
fn try_lock(f: &File) -> std::io::Result<bool> {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a descriptor `f` owns for the duration of the call.
    let r = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.kind() == std::io::ErrorKind::WouldBlock {
        Ok(false)
    } else {
        Err(e)
    }
}

/// Without `flock`, the lock file's presence is not checked.
#[cfg(not(unix))]
fn try_lock(_: &File) -> std::io::Result<bool> {
    Ok(true)
}

#[cfg(unix)]
fn same_file(f: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (f.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    path.exists()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn scratch(name: &str) -> crate::test_scratch::Scratch {
        crate::test_scratch::Scratch::new("staging", name, true)
    }

    #[test]
    fn an_uncommitted_staging_removes_its_files_and_the_directories_it_made() {
        let root = scratch("drop");
        let out = root.join("a/b/c");
        {
            let mut s = Staging::new(&out, RUN_FILES).unwrap();
            s.write("summary.json", b"{}").unwrap();
            assert!(out.join(LOCK_FILE).exists());
        }
        assert_eq!(fs::read_dir(&root).unwrap().count(), 0, "a/b/c stayed");
    }

    #[test]
    fn a_signal_handler_removing_the_stage_sees_no_file_made_after_it() {
        use std::sync::atomic::{AtomicBool, Ordering};
        let root = scratch("race");
        let out = root.join("out");
        let mut s = Staging::new(&out, RUN_FILES).unwrap();
        let stage = s.stage.clone();
        let pending = s.pending.clone();
        let stop = AtomicBool::new(false);
        std::thread::scope(|scope| {
            let writer = scope.spawn(|| {
                let mut i = 0u32;
                while !stop.load(Ordering::SeqCst) {
                    let _ = s.create(&format!("sub/f{}", i % 64));
                    i += 1;
                }
            });
            std::thread::sleep(Duration::from_millis(20));
            // What the handler does: hold the guard, remove, and (here)
            // wait instead of exiting.
            let list = interrupt::hold();
            pending.remove();
            std::thread::sleep(Duration::from_millis(150));
            let left = stage.exists();
            stop.store(true, Ordering::SeqCst);
            drop(list);
            writer.join().unwrap();
            assert!(!left, "the stage was made again after the handler removed it");
        });
    }

    #[test]
    fn a_commit_moves_every_file_and_removes_stale_owned_ones() {
        let root = scratch("commit");
        let out = root.join("out");
        fs::create_dir_all(out.join("blf")).unwrap();
        fs::write(out.join("blf/animation.gif"), b"old").unwrap();
        fs::write(out.join("notes.txt"), b"mine").unwrap();
        let mut s = Staging::new(&out, &compare_names()).unwrap();
        s.write("compare.md", b"table").unwrap();
        s.write("blf/summary.json", b"{}").unwrap();
        let written = s.commit().unwrap();
        assert_eq!(written.len(), 2);
        assert_eq!(fs::read(out.join("blf/summary.json")).unwrap(), b"{}");
        assert!(!out.join("blf/animation.gif").exists(), "stale owned file stayed");
        assert_eq!(fs::read(out.join("notes.txt")).unwrap(), b"mine");
        let mut names: Vec<String> = fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["blf", "compare.md", "notes.txt"]);
    }

    #[test]
    fn a_second_staging_of_a_locked_directory_fails() {
        let dir = scratch("lock");
        let out = dir.join("out");
        let first = Staging::new(&out, SWEEP_FILES).unwrap();
        let second = Staging::new(&out, SWEEP_FILES);
        let e = second.err().expect("the directory is locked").to_string();
        assert!(e.contains("another cordon command"), "{e}");
        drop(first);
        assert!(
            Staging::new(&out, SWEEP_FILES).is_ok(),
            "the lock went with the first"
        );
    }
}
