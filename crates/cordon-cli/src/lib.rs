//! # cordon-cli
//!
//! The `cordon` command as a library: scenario files ([`scenario`]),
//! formation generators ([`generate`]) and the memory they need
//! ([`limits`]), running them ([`runner`], [`sweep`]), output files
//! ([`output`]) written all or nothing ([`staging`]), signals
//! ([`interrupt`]), numbers on the terminal ([`show`]) and plots ([`plot`]).
//! With the `mavlink` feature: `cordon world`'s PX4-like MAVLink faces
//! (`mavlink_face`), `cordon agent`'s offboard link (`agent_link`) and the
//! PX4 conventions both share (`px4`). With the `mcap` feature: MCAP logs
//! of the bus messages with Foxglove's schemas (`mcap_log`) and `cordon
//! replay`, a run's outputs rebuilt from one (`replay`).
//! The binary is glue over these.

/// Writes `text` to standard output and flushes it. A closed pipe
/// (`cordon ... | head`) ends the output quietly; any other write error (a
/// full disk) is an error.
pub fn print(text: &str) -> Result<(), app::AppError> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(app::AppError::Failed(anyhow::anyhow!(
            "cannot write to standard output: {e}"
        ))),
        _ => Ok(()),
    }
}

/// A command-line number that must be positive and finite.
pub fn positive_number(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

/// [`print`] with `format!` arguments: `out!("{x}")?`.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::print(&format!($($arg)*))
    };
}

/// [`out!`] with a newline.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::print(&format!("{}\n", format_args!($($arg)*)))
    };
}

#[cfg(feature = "mavlink")]
pub mod agent_link;
pub mod app;
pub mod bus;
pub mod faults;
#[cfg(feature = "fleet")]
pub mod fleet;
pub mod generate;
pub mod interrupt;
pub mod limits;
#[cfg(feature = "mavlink")]
pub mod mavlink_face;
#[cfg(feature = "mcap")]
pub mod mcap_log;
pub mod output;
pub mod plot;
pub mod presets;
#[cfg(feature = "mavlink")]
pub mod px4;
#[cfg(feature = "mcap")]
pub mod replay;
pub mod reproduce;
pub mod runner;
pub mod scenario;
pub mod show;
pub mod staging;
pub mod sweep;
pub mod tune;
pub mod vehicle;
#[cfg(all(feature = "zenoh", feature = "mavlink"))]
pub mod world_bus;
#[cfg(feature = "zenoh")]
pub mod zbus;

#[cfg(test)]
#[path = "../tests/common/scratch.rs"]
pub(crate) mod test_scratch;
#[cfg(test)]
mod test_scratch_tests {
    use crate::test_scratch::Scratch;

    #[test]
    fn a_scratch_directory_goes_when_its_test_passes_and_stays_when_it_fails() {
        let passed = Scratch::new("scratch", "passed", true);
        let path = passed.to_path_buf();
        std::fs::write(path.join("f"), "x").unwrap();
        drop(passed);
        assert!(!path.exists(), "{} left behind", path.display());

        let failed = std::thread::spawn(|| {
            let d = Scratch::new("scratch", "failed", true);
            let path = d.to_path_buf();
            std::panic::panic_any(path);
        })
        .join()
        .expect_err("the thread panics");
        let path = failed.downcast::<std::path::PathBuf>().expect("the path");
        assert!(path.is_dir(), "{} removed on a failure", path.display());
        std::fs::remove_dir_all(*path).unwrap();
    }
}
