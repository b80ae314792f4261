//! # cordon-cli
//!
//! The `cordon` command as a library: scenario files ([`scenario`]),
//! formation generators ([`generate`]), running them ([`runner`]), output
//! files ([`output`]) and plots ([`plot`]). The binary is glue over these.

/// Prints to standard output, ignoring a closed pipe (`cordon ... | head`).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout().lock(), $($arg)*);
    }};
}

/// [`out!`] with a newline.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

pub mod app;
pub mod generate;
pub mod output;
pub mod plot;
pub mod presets;
pub mod reproduce;
pub mod runner;
pub mod scenario;
pub mod sweep;
pub mod vehicle;
