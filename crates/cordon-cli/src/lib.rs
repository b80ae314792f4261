//! # cordon-cli
//!
//! The `cordon` command as a library: scenario files ([`scenario`]),
//! formation generators ([`generate`]), running them ([`runner`]), output
//! files ([`output`]) and plots ([`plot`]). The binary is glue over these.

pub mod app;
pub mod generate;
pub mod output;
pub mod plot;
pub mod presets;
pub mod runner;
pub mod scenario;
pub mod sweep;
