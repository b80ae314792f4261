//! Interruption: SIGINT (Ctrl-C), SIGTERM and SIGHUP.
//!
//! A signal abandons the command: every output staged so far, the lock on
//! the output directory and any directory the command created are removed,
//! and the process exits with status 130, so an interrupted command leaves
//! its output directory as it found it. The one exception is a sweep while
//! it simulates ([`cooperative`]): the first signal only asks the runs to
//! stop ([`stopped`]), the sweep writes the rows finished so far, and a
//! second signal abandons it.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

static STOP: AtomicBool = AtomicBool::new(false);
static COOPERATIVE: AtomicBool = AtomicBool::new(false);
static NEXT: AtomicU64 = AtomicU64::new(0);
static PENDING: Mutex<Vec<(u64, Pending)>> = Mutex::new(Vec::new());

/// What abandoning one unfinished output removes.
#[derive(Clone, Debug, Default)]
pub struct Pending {
    /// The staging directory (removed with its contents).
    pub stage: Option<PathBuf>,
    /// The lock file (removed; the lock goes with the process).
    pub lock: Option<PathBuf>,
    /// Directories the command created, deepest first (removed when empty).
    pub created: Vec<PathBuf>,
}

impl Pending {
    /// Removes what it names; safe to call twice.
    pub fn remove(&self) {
        if let Some(s) = &self.stage {
            // A file created while the directory is being emptied makes the
            // removal fail once; a second pass takes it.
            for _ in 0..3 {
                if std::fs::remove_dir_all(s).is_ok() || !s.exists() {
                    break;
                }
            }
        }
        if let Some(l) = &self.lock {
            let _ = std::fs::remove_file(l);
        }
        for d in &self.created {
            let _ = std::fs::remove_dir(d);
        }
    }
}

/// Installs the handler (once per process; later calls do nothing).
pub fn install() {
    let _ = ctrlc::set_handler(|| {
        if COOPERATIVE.load(Ordering::SeqCst) && !STOP.swap(true, Ordering::SeqCst) {
            return;
        }
        STOP.store(true, Ordering::SeqCst);
        abandon();
    });
}

/// Removes every pending output and exits with status 130.
pub fn abandon() -> ! {
    let pending = hold();
    for (_, p) in pending.iter() {
        p.remove();
    }
    eprintln!("interrupted: nothing written");
    std::process::exit(130)
}

/// Whether a signal has asked the command to stop.
pub fn stopped() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// The flag [`stopped`] reads, for loops that poll it.
pub fn stop_flag() -> &'static AtomicBool {
    &STOP
}

/// While `on`, the first signal only sets [`stopped`] (a sweep's runs stop
/// and its finished rows are written); otherwise a signal abandons.
pub fn cooperative(on: bool) {
    COOPERATIVE.store(on, Ordering::SeqCst);
}

/// Locks the pending list: the handler cannot abandon while the guard
/// lives, so a commit holding it completes or does not start.
pub fn hold() -> MutexGuard<'static, Vec<(u64, Pending)>> {
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Registers `p` in `list` (the guard of [`hold`]), returning its key.
/// The caller makes what `p` names under the same guard, so a signal's
/// handler finds it either not begun or there to remove.
pub fn register(list: &mut Vec<(u64, Pending)>, p: Pending) -> u64 {
    let key = NEXT.fetch_add(1, Ordering::Relaxed);
    list.push((key, p));
    key
}

/// Replaces the entry under `key` in `list` (the guard of [`hold`]).
pub fn update(list: &mut [(u64, Pending)], key: u64, p: Pending) {
    if let Some(e) = list.iter_mut().find(|e| e.0 == key) {
        e.1 = p;
    }
}

/// Removes the entry under `key` from `list` (the guard of [`hold`]).
pub fn unregister(list: &mut Vec<(u64, Pending)>, key: u64) {
    list.retain(|e| e.0 != key);
}
