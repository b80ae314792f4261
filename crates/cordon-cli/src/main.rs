//! `cordon`: run, compare and check bounded-distance formation scenarios.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use cordon_cli::app::{self, AppError, CompareArgs, RunArgs};
use cordon_cli::scenario::LawKind;
use cordon_cli::sweep::{sweep, SweepArgs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "cordon",
    version,
    about = "Bounded-distance formation control (BLF/QLF) for drones tracking a target"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum LawArg {
    /// Barrier Lyapunov function law (keeps every edge within its bounds).
    Blf,
    /// Quadratic Lyapunov function law (for comparison).
    Qlf,
}

impl From<LawArg> for LawKind {
    fn from(l: LawArg) -> Self {
        match l {
            LawArg::Blf => LawKind::Blf,
            LawArg::Qlf => LawKind::Qlf,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario: summary.json, timeseries.csv and plots in DIR.
    Run {
        /// Scenario file, or the name of a built-in preset (see `cordon presets`).
        scenario: String,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Override the scenario's law.
        #[arg(long, value_enum)]
        law: Option<LawArg>,
        /// Override noise.seed.
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Also write animation.gif of the formation moving.
        #[arg(long)]
        animate: bool,
        /// Print nothing but errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run BLF and QLF on the same scenario and compare them side by side.
    Compare {
        /// Scenario file or preset name.
        scenario: String,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Override noise.seed.
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Also write each law's animation.gif.
        #[arg(long)]
        animate: bool,
    },
    /// Validate a scenario and print what it describes.
    Check {
        /// Scenario file or preset name.
        scenario: String,
        /// Check as if this law ran.
        #[arg(long, value_enum)]
        law: Option<LawArg>,
    },
    /// Run a scenario many times in parallel over noise seeds and a grid of
    /// parameter values: runs.csv, sweep.json and plots in DIR.
    Sweep {
        /// Scenario file or preset name.
        scenario: String,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Noise seeds per grid point: noise.seed + i for i = 0..N-1.
        #[arg(long, value_name = "N", default_value_t = 100)]
        runs: usize,
        /// Override the scenario's law.
        #[arg(long, value_enum)]
        law: Option<LawArg>,
        /// KEY=V1,V2,...: a dotted scenario key (control.formation_gain,
        /// edges.0.upper) and its values; repeat for a grid.
        #[arg(long, value_name = "KEY=V1,V2,...")]
        vary: Vec<String>,
        /// Worker threads (default: one per core).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        /// Print nothing on standard output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// List the built-in presets, or print one's TOML to start from.
    Presets {
        /// A preset whose scenario file to print.
        name: Option<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: Result<(), AppError> = match cli.command {
        Command::Run {
            scenario,
            out,
            law,
            seed,
            animate,
            quiet,
        } => app::run(&RunArgs {
            scenario,
            out,
            law: law.map(Into::into),
            seed,
            animate,
            quiet,
        }),
        Command::Compare {
            scenario,
            out,
            seed,
            animate,
        } => app::compare(&CompareArgs {
            scenario,
            out,
            seed,
            animate,
        }),
        Command::Check { scenario, law } => app::check(&scenario, law.map(Into::into)),
        Command::Sweep {
            scenario,
            out,
            runs,
            law,
            vary,
            threads,
            quiet,
        } => {
            let stop = Arc::new(AtomicBool::new(false));
            let flag = stop.clone();
            // Ctrl-C stops starting new runs; finished rows are kept.
            let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
            let args = SweepArgs {
                scenario,
                out,
                runs,
                law: law.map(Into::into),
                vary,
                threads,
                quiet,
            };
            match sweep(&args, stop) {
                Ok(true) => {
                    eprintln!("interrupted: the runs finished so far are written");
                    return ExitCode::from(130);
                }
                Ok(false) => Ok(()),
                Err(e) => Err(e),
            }
        }
        Command::Presets { name } => match name {
            None => {
                app::list_presets();
                Ok(())
            }
            Some(n) => app::show_preset(&n),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.status() as u8)
        }
    }
}
