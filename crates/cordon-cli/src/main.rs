//! `cordon`: run, compare and check bounded-distance formation scenarios.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use cordon_cli::app::{self, AppError, CompareArgs, RunArgs};
use cordon_cli::interrupt;
use cordon_cli::plot::Playback;
use cordon_cli::scenario::LawKind;
use cordon_cli::sweep::{sweep, Shard, SweepArgs};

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

/// How `--animate` plays.
#[derive(clap::Args)]
struct PlaybackArgs {
    /// Frames per second of the animation (1 to 50); a run longer than
    /// 600 frames plays at fewer, keeping its duration.
    #[arg(long, value_name = "N", default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=50))]
    fps: u32,
    /// Simulated seconds per second of the animation (default 1: real time).
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = positive_speed, allow_negative_numbers = true)]
    speed: f64,
}

fn positive_speed(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

impl PlaybackArgs {
    fn when(&self, animate: bool) -> Option<Playback> {
        animate.then_some(Playback {
            fps: self.fps,
            speed: self.speed,
        })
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
        #[command(flatten)]
        playback: PlaybackArgs,
        /// Print nothing but errors.
        #[arg(long, short)]
        quiet: bool,
        /// Also write log.mcap: a vehicle run's bus messages (truth and
        /// agent states at every law instant) with Foxglove's 3D scene
        /// (needs the `mcap` feature).
        #[arg(long)]
        log: bool,
        /// The sampled-data safe mode: every command filtered so that each
        /// edge stays inside its bounds between samples (control.safe = true).
        #[arg(long)]
        safe: bool,
    },
    /// Rebuild a run's summary.json, timeseries.csv and plots from an MCAP
    /// log (`cordon run --log`, or a fleet's).
    #[cfg(feature = "mcap")]
    Replay {
        /// The log (.mcap).
        log: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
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
        /// Also write compare-animation.gif, both laws side by side.
        #[arg(long)]
        animate: bool,
        #[command(flatten)]
        playback: PlaybackArgs,
        /// The sampled-data safe mode: every command filtered so that each
        /// edge stays inside its bounds between samples (control.safe = true).
        #[arg(long)]
        safe: bool,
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
        /// Run only the I-th (from 1) of N disjoint slices of the runs and
        /// write a shard (runs.csv, shard.json) for `cordon merge`.
        #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
        shard: Option<Shard>,
        /// The sampled-data safe mode: every command filtered so that each
        /// edge stays inside its bounds between samples (control.safe = true).
        #[arg(long)]
        safe: bool,
        /// Print nothing on standard output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Recommend bounds and a formation gain that keep every edge inside
    /// its bounds with a stated confidence, from the scenario's noise, rate
    /// and u_max; verify them with a sweep and print the reasoning.
    Tune {
        /// Scenario file or preset name (sampled, BLF, safe mode off).
        scenario: String,
        /// Write tuned.toml (the scenario with the recommendation) and
        /// tune.json (every candidate verified) here.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// The fraction of runs that must keep every bound: the upper end
        /// of the 95 % Wilson interval of the crossing rate at most 1 - C.
        #[arg(long, value_name = "C", default_value_t = cordon_cli::tune::DEFAULT_CONFIDENCE)]
        confidence: f64,
        /// Seeds per candidate (default: at least 1000, more for a
        /// confidence above 99.2 %).
        #[arg(long, value_name = "N")]
        runs: Option<usize>,
        /// z: measurement errors allowed for in the margins, in standard
        /// deviations.
        #[arg(long, value_name = "Z", default_value_t = 4.0)]
        sigmas: f64,
        /// Worker threads (default: one per core).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        /// Print nothing on standard output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Join the shards of one sweep (`cordon sweep --shard I/N`) into
    /// runs.csv, sweep.json and plots in OUT, as the unsharded sweep writes
    /// them. Every shard must be given once and complete; otherwise nothing
    /// is written.
    Merge {
        /// Output directory (created if missing).
        out: PathBuf,
        /// The shard directories, in any order.
        #[arg(required = true, value_name = "SHARD_DIR")]
        shards: Vec<PathBuf>,
        /// Print nothing on standard output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// List the built-in presets, or print one's TOML to start from.
    Presets {
        /// A preset whose scenario file to print.
        name: Option<String>,
    },
    /// Vehicle tools: the airframe's response to a velocity step.
    Vehicle {
        #[command(subcommand)]
        command: VehicleCommand,
    },
    /// Reproduce the paper's results on the vehicle model.
    Reproduce {
        #[command(subcommand)]
        what: ReproduceCommand,
    },
    /// Simulate the scenario's vehicles, each with a PX4-like MAVLink face
    /// on UDP (vehicle i sends to 127.0.0.1:14540+i, listens on 14580+i),
    /// and their sensors on the Zenoh bus (--zenoh).
    #[cfg(feature = "mavlink")]
    World(cordon_cli::mavlink_face::WorldArgs),
    /// Fly one vehicle of the scenario through its PX4 autopilot over
    /// MAVLink (offboard velocity setpoints), its sensors, target and
    /// neighbours from the Zenoh bus (--zenoh), then leave it in hold.
    #[cfg(feature = "mavlink")]
    Agent(cordon_cli::agent_link::AgentArgs),
    /// The world and one agent process per vehicle on loopback (MAVLink
    /// and Zenoh), with simulated link faults; summary.json from the
    /// world's ground truth and log.mcap.
    #[cfg(feature = "fleet")]
    Fleet(cordon_cli::fleet::FleetArgs),
}

#[derive(Subcommand)]
enum VehicleCommand {
    /// A velocity-setpoint step from hover: step.json (rise time,
    /// overshoot, settling time, steady-state error, hover thrust) and step.png.
    Step {
        /// Built-in airframe (typhoon-h480, quad-x).
        #[arg(long, default_value = "typhoon-h480")]
        model: String,
        /// The setpoint VX,VY,VZ (m/s, x east, y north, z up).
        #[arg(long, value_name = "VX,VY,VZ", allow_hyphen_values = true)]
        velocity: String,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Seconds recorded after the step.
        #[arg(long, default_value_t = 15.0)]
        duration: f64,
        /// Physics rate (Hz).
        #[arg(long, default_value_t = 500.0)]
        physics_rate: f64,
    },
}

#[derive(Subcommand)]
enum ReproduceCommand {
    /// The twelve rows of the paper's Tables 1-3 and BLF beside QLF on
    /// Table 1 case 4: tables.md, tables.json and each row's run.
    Tables {
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Print nothing on standard output.
        #[arg(long, short)]
        quiet: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // SIGINT, SIGTERM and SIGHUP abandon a command and leave no output;
    // a sweep that is simulating writes the rows finished so far.
    interrupt::install();
    let result: Result<(), AppError> = match cli.command {
        Command::Run {
            scenario,
            out,
            law,
            seed,
            animate,
            playback,
            quiet,
            log,
            safe,
        } => app::run(&RunArgs {
            scenario,
            out,
            law: law.map(Into::into),
            seed,
            animate: playback.when(animate),
            quiet,
            log,
            safe,
        }),
        #[cfg(feature = "mcap")]
        Command::Replay { log, out, quiet } => {
            cordon_cli::replay::replay(&cordon_cli::replay::ReplayArgs { log, out, quiet })
        }
        Command::Compare {
            scenario,
            out,
            seed,
            animate,
            playback,
            safe,
        } => app::compare(&CompareArgs {
            scenario,
            out,
            seed,
            animate: playback.when(animate),
            safe,
        }),
        Command::Check { scenario, law } => app::check(&scenario, law.map(Into::into)),
        Command::Sweep {
            scenario,
            out,
            runs,
            law,
            vary,
            threads,
            shard,
            quiet,
            safe,
        } => {
            let args = SweepArgs {
                scenario,
                out,
                runs,
                law: law.map(Into::into),
                vary,
                threads,
                quiet,
                text: None,
                shard,
                safe,
            };
            match sweep(&args) {
                Ok(true) => {
                    eprintln!("interrupted: the runs finished so far are written");
                    return ExitCode::from(130);
                }
                Ok(false) => Ok(()),
                Err(e) => Err(e),
            }
        }
        Command::Tune {
            scenario,
            out,
            confidence,
            runs,
            sigmas,
            threads,
            quiet,
        } => cordon_cli::tune::tune(&cordon_cli::tune::TuneArgs {
            scenario,
            out,
            confidence,
            runs,
            sigmas,
            threads,
            quiet,
        }),
        Command::Merge { out, shards, quiet } => cordon_cli::sweep::merge(&out, &shards, quiet),
        Command::Presets { name } => match name {
            None => app::list_presets(),
            Some(n) => app::show_preset(&n),
        },
        Command::Vehicle {
            command:
                VehicleCommand::Step {
                    model,
                    velocity,
                    out,
                    duration,
                    physics_rate,
                },
        } => cordon_cli::reproduce::step(&cordon_cli::reproduce::StepArgs {
            model,
            velocity,
            out,
            duration,
            physics_rate,
        }),
        Command::Reproduce {
            what: ReproduceCommand::Tables { out, quiet },
        } => cordon_cli::reproduce::tables(&out, quiet),
        #[cfg(feature = "mavlink")]
        Command::World(args) => cordon_cli::mavlink_face::world(&args),
        #[cfg(feature = "mavlink")]
        Command::Agent(args) => cordon_cli::agent_link::agent(&args),
        #[cfg(feature = "fleet")]
        Command::Fleet(args) => cordon_cli::fleet::fleet(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.status() as u8)
        }
    }
}
