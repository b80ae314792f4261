//! The commands of `cordon`: each reads and validates its input completely
//! before it runs anything or writes a file.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use cordon_core::metrics::OrderChangeKind;
use cordon_core::sim::{Report, Timing};
use cordon_core::target::{Target, TargetMotion};

use crate::output::{summary_json, CsvRecorder, PlotTrace};
use crate::plot::{self, Figure, Playback, Run};
use crate::presets;
use crate::runner;
use crate::scenario::{self, LawKind, Overrides, Scenario, ScenarioError};
use crate::show::{num, pair};
use crate::staging::{check_out_dir, compare_names, Staging, RUN_FILES};

/// An error with its exit status: 2 for bad input, 1 for everything else.
#[derive(Debug)]
pub enum AppError {
    /// The input is invalid (exit status 2).
    Input(String),
    /// Running or writing failed (exit status 1).
    Failed(anyhow::Error),
}

impl AppError {
    /// The process exit status.
    pub fn status(&self) -> i32 {
        match self {
            AppError::Input(_) => 2,
            AppError::Failed(_) => 1,
        }
    }
}

impl std::fmt::Display for AppError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AppError::Input(m) => write!(f, "{m}"),
            AppError::Failed(e) => write!(f, "{e:#}"),
        }
    }
}

impl From<anyhow::Error> for AppError {
    fn from(e: anyhow::Error) -> Self {
        AppError::Failed(e)
    }
}

impl From<ScenarioError> for AppError {
    fn from(e: ScenarioError) -> Self {
        AppError::Input(e.to_string())
    }
}

/// Reads a scenario from a file, or a built-in preset by name. A directory
/// is never a scenario: a directory named like a preset (an earlier run's
/// `--out hexagon`, say) leaves the preset meant. Files are read up to
/// [`MAX_SCENARIO_BYTES`](crate::limits::MAX_SCENARIO_BYTES).
pub fn read_source(arg: &str) -> Result<(String, String), AppError> {
    use std::io::Read as _;
    let path = Path::new(arg);
    let preset = presets::find(arg);
    let is_dir = path.is_dir();
    if path.exists() && !(is_dir && preset.is_some()) {
        if is_dir {
            return Err(AppError::Input(format!(
                "{arg}: is a directory, not a scenario file or a built-in preset"
            )));
        }
        let cannot = |e: std::io::Error| AppError::Input(format!("{arg}: cannot read: {e}"));
        let limit = crate::limits::MAX_SCENARIO_BYTES;
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .map_err(cannot)?
            .take(limit + 1)
            .read_to_end(&mut bytes)
            .map_err(cannot)?;
        if bytes.len() as u64 > limit {
            return Err(AppError::Input(format!(
                "{arg}: is larger than {} MB, the most a scenario file may hold",
                limit >> 20
            )));
        }
        let text =
            String::from_utf8(bytes).map_err(|_| AppError::Input(format!("{arg}: is not UTF-8 text")))?;
        return Ok((text, arg.to_string()));
    }
    if let Some(text) = preset {
        return Ok((text.to_string(), format!("{arg}.toml")));
    }
    let names: Vec<&str> = presets::PRESETS.iter().map(|p| p.0).collect();
    Err(AppError::Input(format!(
        "{arg}: no such file, and not a built-in preset (presets: {})",
        names.join(", ")
    )))
}

/// Loads and validates a scenario argument with overrides.
pub fn load(arg: &str, overrides: &Overrides) -> Result<Scenario, AppError> {
    let (text, name) = read_source(arg)?;
    Ok(scenario::load(&text, &name, overrides)?)
}

/// Simulated time (s): round(duration * rate) / rate in sampled mode.
pub fn simulated_time(sc: &Scenario) -> f64 {
    match sc.timing {
        Timing::Sampled { rate } => (sc.duration * rate).round() / rate,
        Timing::Continuous { .. } => sc.duration,
    }
}

/// Prints a warning about a disconnected graph (allowed, reported), and
/// about agents that start exactly on the target (the law gives them no
/// direction there).
fn report_graph(sc: &Scenario) {
    let x0 = sc.target.position(0.0);
    for (id, p) in sc.agent_ids.iter().zip(&sc.initial).take(1000) {
        if *p == x0 {
            eprintln!(
                "warning: agent {id} starts exactly on the target; the law gives it no direction there"
            );
        }
    }
    if !sc.formation.is_connected() {
        eprintln!(
            "warning: the graph has {} connected components; Theorem 1 assumes a connected graph",
            sc.formation.components()
        );
    }
}

/// Under sampled-data control, two linked agents at u_max change their
/// distance by up to 2 u_max / rate between two samples, while the
/// barrier acts only at the samples. When that exceeds the least operating
/// margin (desired distance to its nearer bound), one sample period can
/// carry an edge from its desired distance past a bound: the warning says
/// so, and the rate at which a period closes at most that margin,
/// 2 u_max / margin.
pub fn sampling_warning(sc: &Scenario) -> Option<String> {
    let Timing::Sampled { rate } = sc.timing else {
        return None;
    };
    let margin = sc.formation.least_margin()?;
    let closing = 2.0 * sc.control.max_speed / rate;
    (closing >= margin).then(|| {
        format!(
            "at {} Hz two agents at u_max = {} m/s close {:.4} m per sample period, at least the least operating margin {:.4} m: the barrier acts too late to keep that bound; {} Hz or more keeps the closing within it",
            num(rate),
            num(sc.control.max_speed),
            closing,
            margin,
            num((2.0 * sc.control.max_speed / margin * 1.0001).ceil())
        )
    })
}

/// The safe mode's guarantee (assumption (vi) of `cordon_core::safe`) asks
/// that every agent can follow its estimate of the target and still close
/// an edge at its margin: `|v_T| + m_v + ρ + β ≤ u_max`, with
/// `ρ = e_v + m_v + 2 sin(m_b / 2) (u_max + |v_T| + m_v)` and
/// `β = T (u_max + e_v)² / r_lo` for the smallest lower bound. The warning
/// gives the sum when it exceeds u_max.
pub fn safe_speed_warning(sc: &Scenario) -> Option<String> {
    let safe = sc.control.safe?;
    let Timing::Sampled { rate } = sc.timing else {
        return None;
    };
    let lower = sc
        .formation
        .bound_table()
        .iter()
        .map(|b| b.lower)
        .fold(f64::INFINITY, f64::min);
    if !lower.is_finite() {
        return None;
    }
    let (u, m) = (sc.control.max_speed, safe.margins);
    let target = sc.target.max_speed();
    let estimate = target + m.target_velocity;
    let rho = m.velocity_error + m.target_velocity + 2.0 * (m.bearing / 2.0).sin() * (u + estimate);
    let beta = (u + m.velocity_error).powi(2) / (rate * lower);
    let need = estimate + rho + beta;
    (need > u).then(|| {
        format!(
            "the safe mode keeps its guarantee while |v_T| + m_v + rho + beta <= u_max, here {} + {} + {:.4} + {:.4} = {:.4} m/s against u_max = {} m/s: an agent at an edge's margin may find no command inside its interval; a slower target, smaller margins or a larger u_max restore it",
            num(target),
            num(m.target_velocity),
            rho,
            beta,
            need,
            num(u)
        )
    })
}

/// Under sampled-data control, the target term alone moves an agent's
/// distance to the target by `δ' = −2 K_T R² δ` about its standoff R (to
/// first order in the error δ). Held for 1/rate, that update overshoots
/// when `2 K_T R² / rate > 1` and diverges when it exceeds 2: the warning
/// names the agent with the largest `K_T R²` and the rate above which the
/// update no longer overshoots, `2 K_T R²`.
pub fn target_term_warning(sc: &Scenario) -> Option<String> {
    let Timing::Sampled { rate } = sc.timing else {
        return None;
    };
    let kt = sc.control.target_gain;
    let (k, r) = sc
        .formation
        .standoffs()
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let stiffness = 2.0 * kt * r * r;
    (stiffness / rate > 1.0).then(|| {
        format!(
            "the target term is too stiff for {} Hz: 2 K_T R² = {} /s for {} (standoff {} m), so one sample period {} the standoff error (agents {} about their circles); {} Hz or more, or K_T below {}, keeps it from overshooting",
            num(rate),
            num(stiffness),
            sc.agent_ids[k],
            num(r),
            if stiffness / rate > 2.0 { "more than reverses" } else { "reverses" },
            if stiffness / rate > 2.0 { "diverge" } else { "oscillate" },
            num(stiffness.ceil()),
            num(rate / (2.0 * r * r))
        )
    })
}

/// Under the BLF with sampled control, whether `barrier_clamp` caps the
/// barrier's push below u_max on some edge (so the clamp, not the speed
/// limit, decides how hard an agent is pushed back near that bound), with
/// the largest clamp that would not. One pass over the distinct bounds.
pub fn clamp_warning(sc: &Scenario) -> Option<String> {
    if sc.law != LawKind::Blf || !matches!(sc.timing, Timing::Sampled { .. }) {
        return None;
    }
    let blf = sc.blf();
    let u_max = sc.control.max_speed;
    let (worst, b) = sc
        .formation
        .bound_table()
        .iter()
        .map(|b| (blf.band_command(b), b))
        .min_by(|x, y| x.0.total_cmp(&y.0))?;
    if worst >= u_max {
        return None;
    }
    let fix = match blf.largest_clamp_keeping(b, u_max) {
        Some(c) => format!("barrier_clamp = {c:.1e} or less keeps it at u_max"),
        None => "no clamp down to 1e-9 reaches u_max there: raise control.formation_gain".to_string(),
    };
    Some(format!(
        "barrier_clamp = {} caps the barrier's push at {:.3} m/s next to the bounds {} (below u_max = {} m/s), so the clamp weakens the barrier there; {fix}",
        num(sc.control.barrier_clamp),
        worst,
        pair(b.lower, b.upper),
        num(u_max)
    ))
}

pub(crate) fn mode_text(sc: &Scenario) -> String {
    match sc.timing {
        Timing::Sampled { rate } => format!("sampled at {} Hz", num(rate)),
        Timing::Continuous { rtol, atol, .. } => format!("continuous time, rtol {rtol:e}, atol {atol:e}"),
    }
}

/// Options of `cordon run`.
pub struct RunArgs {
    /// Scenario file or preset.
    pub scenario: String,
    /// Output directory.
    pub out: PathBuf,
    /// Law override.
    pub law: Option<LawKind>,
    /// Seed override.
    pub seed: Option<u64>,
    /// Also write an animated GIF, played as this says.
    pub animate: Option<Playback>,
    /// Print nothing on standard output (warnings and errors still go to standard error).
    pub quiet: bool,
    /// Also write `log.mcap`, the run's bus messages (a vehicle scenario
    /// and the `mcap` feature).
    pub log: bool,
    /// `--safe`: the sampled-data safe mode (`control.safe = true`).
    pub safe: bool,
}

/// The log `cordon run --log` writes.
pub const LOG_FILE: &str = "log.mcap";

/// Runs one scenario and writes its outputs into `stage`, each name after
/// `prefix` (`""` or `"blf/"`), returning the report, the plot trace
/// (recorded if the figures, the animation or `keep_trace` want it) and,
/// for a vehicle run, its vehicle report. Writes the figures if the
/// scenario asks for them, and `animation.gif` if `animate` is given; a
/// vehicle run hands each law instant to `extra` too (a log).
#[allow(clippy::too_many_arguments)]
fn run_into(
    sc: &Scenario,
    stage: &mut Staging,
    prefix: &str,
    animate: Option<Playback>,
    title: &str,
    progress: bool,
    keep_trace: bool,
    extra: Option<&mut (dyn cordon_vehicle::world::VehicleRecorder + Send)>,
) -> Result<(Report<2>, PlotTrace, Option<cordon_vehicle::world::VehicleReport>)> {
    let mut trace = PlotTrace::new(sc);
    let want_trace = sc.output.plots || animate.is_some() || keep_trace;
    let (report, vehicle) = if sc.output.timeseries {
        let w = stage.create(&format!("{prefix}timeseries.csv"))?;
        let mut csv = CsvRecorder::new(w, sc)?;
        let report = if want_trace {
            runner::simulate_full_with(sc, &mut (&mut csv, &mut trace), extra)
        } else {
            runner::simulate_full_with(sc, &mut csv, extra)
        }
        .context("the simulation stopped")?;
        let mut inner = csv.finish()?;
        inner.flush().context("cannot write timeseries.csv")?;
        report
    } else if want_trace {
        runner::simulate_full_with(sc, &mut trace, extra).context("the simulation stopped")?
    } else {
        runner::simulate_full_with(sc, &mut cordon_core::sim::NoRecorder, extra)
            .context("the simulation stopped")?
    };
    trace.finish();
    let summary = summary_json(sc, &report);
    let summary = match (&sc.vehicle, &vehicle) {
        (Some(setup), Some(v)) => crate::vehicle::summary_json(&summary, setup, v),
        _ => summary,
    };
    stage.write(&format!("{prefix}summary.json"), summary.as_bytes())?;
    let run = Run {
        title: title.to_string(),
        scenario: sc,
        trace: &trace,
        order_changed_at: report.metrics.order_changed_at(),
    };
    let runs = std::slice::from_ref(&run);
    if sc.output.plots {
        write_figures(stage, prefix, runs)?;
    }
    if let Some(playback) = animate {
        let p = stage.path(&format!("{prefix}animation.gif"));
        write_animation(&p, runs, playback, progress)?;
    }
    Ok((report, trace, vehicle))
}

/// One run of `sc` held in memory, as `cordon run` would write it.
pub struct InMemoryRun {
    /// The text of `summary.json`.
    pub summary: String,
    /// The names of the time series' columns ([`crate::output::timeseries_header`]).
    pub header: Vec<String>,
    /// The time series, a column per name (empty when the scenario sets
    /// `output.timeseries = false`); NaN where `timeseries.csv` has no value.
    pub columns: Vec<Vec<f64>>,
}

/// Runs `sc` and keeps its outputs in memory: the same numbers as the
/// files of `cordon run` for the same scenario and seed.
pub fn run_in_memory(sc: &Scenario) -> Result<InMemoryRun, AppError> {
    let (report, vehicle, header, columns) = if sc.output.timeseries {
        let mut rec = crate::output::SeriesRecorder::columns(sc);
        let (r, v) = runner::simulate_full(sc, &mut rec).context("the simulation stopped")?;
        (r, v, crate::output::timeseries_header(sc), rec.into_columns())
    } else {
        let (r, v) =
            runner::simulate_full(sc, &mut cordon_core::sim::NoRecorder).context("the simulation stopped")?;
        (r, v, Vec::new(), Vec::new())
    };
    let summary = summary_json(sc, &report);
    let summary = match (&sc.vehicle, &vehicle) {
        (Some(setup), Some(v)) => crate::vehicle::summary_json(&summary, setup, v),
        _ => summary,
    };
    Ok(InMemoryRun {
        summary,
        header,
        columns,
    })
}

/// Runs the vehicle scenario `sc` into `stage` under `prefix` as `cordon
/// run` writes its directory (figures on, no animation): its planar and
/// vehicle reports.
pub fn run_vehicle_into(
    sc: &Scenario,
    stage: &mut Staging,
    prefix: &str,
) -> Result<(Report<2>, PlotTrace, cordon_vehicle::world::VehicleReport), AppError> {
    let title = plot::run_title(&sc.name, sc.law.as_str());
    let (report, trace, vehicle) = run_into(sc, stage, prefix, None, &title, false, true, None)?;
    let vehicle = vehicle.ok_or_else(|| AppError::Input(format!("{}: has no [vehicle] section", sc.name)))?;
    Ok((report, trace, vehicle))
}

/// Writes every figure of `runs` side by side into `stage`, as PNG and SVG,
/// named `{prefix}{figure}.png` and `.svg`.
pub(crate) fn write_figures(stage: &mut Staging, prefix: &str, runs: &[Run<'_>]) -> Result<()> {
    for fig in Figure::ALL {
        let png = stage.path(&format!("{prefix}{}.png", fig.name()));
        let svg = stage.path(&format!("{prefix}{}.svg", fig.name()));
        plot::write_figure(&png, Some(&svg), fig, runs)?;
    }
    Ok(())
}

/// Writes the animated GIF of `runs`, with a progress bar on a terminal.
fn write_animation(path: &Path, runs: &[Run<'_>], playback: Playback, progress: bool) -> Result<()> {
    let bar = if progress {
        indicatif::ProgressBar::new(0)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("encoding animation {bar:30} {pos}/{len} frames, {eta} left")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = plot::write_gif(path, runs, playback, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    result
}

pub(crate) fn verdict(sc: &Scenario, report: &Report<2>) -> String {
    let m = &report.metrics;
    let mut s = format!(
        "bounds {}, cyclic order {}, max |u| = {:.4} m/s",
        if m.bounds_violated() { "VIOLATED" } else { "kept" },
        match m.order_changed_at() {
            None => "preserved".to_string(),
            Some(t) => format!("CHANGED at {t:.3} s"),
        },
        m.max_command_norm()
    );
    if let Some(c) = m.closest_approach() {
        let _ = write!(
            s,
            ", closest approach {:.4} m ({} {} at {:.3} s){}",
            c.distance,
            sc.agent_ids[c.agents[0]],
            sc.agent_ids[c.agents[1]],
            c.time,
            if sc.collided(m) == Some(true) {
                ", COLLISION"
            } else {
                ""
            }
        );
    }
    s
}

/// `cordon run`.
pub fn run(args: &RunArgs) -> Result<(), AppError> {
    let overrides = Overrides {
        law: args.law,
        seed: args.seed,
        set: Vec::new(),
        safe: args.safe,
    };
    let (text, name) = read_source(&args.scenario)?;
    let sc = scenario::load(&text, &name, &overrides)?;
    if args.log {
        if sc.vehicle.is_none() {
            return Err(AppError::Input(format!(
                "--log: {} has no [vehicle] section; only a vehicle run has bus messages to log",
                sc.name
            )));
        }
        if !cfg!(feature = "mcap") {
            return Err(AppError::Input(
                "--log: this cordon was built without the `mcap` feature".into(),
            ));
        }
    }
    check_out_dir(&args.out, RUN_FILES).map_err(AppError::Input)?;
    report_graph(&sc);
    let mut stage = Staging::new(&args.out, RUN_FILES)?;
    let title = plot::run_title(&sc.name, sc.law.as_str());
    #[cfg(feature = "mcap")]
    let (report, _, _) = if args.log {
        use crate::mcap_log::{McapLog, RunLogger, Source};
        let source = Source {
            text: &text,
            name: &name,
            law: args.law,
            seed: args.seed,
        };
        let keys = crate::bus::Keys::new(crate::bus::DEFAULT_PREFIX).map_err(AppError::Input)?;
        let mut log = McapLog::create(&stage.path(LOG_FILE), &source, keys)?;
        let out = {
            let mut logger = RunLogger::new(&mut log, &sc);
            run_into(
                &sc,
                &mut stage,
                "",
                args.animate,
                &title,
                !args.quiet,
                false,
                Some(&mut logger),
            )?
        };
        log.finish()?;
        out
    } else {
        run_into(
            &sc,
            &mut stage,
            "",
            args.animate,
            &title,
            !args.quiet,
            false,
            None,
        )?
    };
    #[cfg(not(feature = "mcap"))]
    let (report, _, _) = run_into(
        &sc,
        &mut stage,
        "",
        args.animate,
        &title,
        !args.quiet,
        false,
        None,
    )?;
    let written = stage.commit()?;
    if !args.quiet {
        outln!(
            "{}: {} law, {}, {} s simulated in {} steps, {:.6} s of computing",
            sc.name,
            sc.law.as_str(),
            mode_text(&sc),
            num(simulated_time(&sc)),
            report.steps,
            report.wall_seconds
        )?;
        outln!("  {}", verdict(&sc, &report))?;
        out!("{}", edge_table(&sc, &report))?;
        let names: Vec<String> = written
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        outln!("  wrote {}: {}", args.out.display(), names.join(", "))?;
    }
    Ok(())
}

pub(crate) fn edge_table(sc: &Scenario, report: &Report<2>) -> String {
    let mut s = String::new();
    let edges = sc.formation.edges();
    let show = edges.len().min(12);
    for (i, (e, st)) in edges.iter().zip(report.metrics.edges()).enumerate().take(show) {
        let [a, b] = sc.edge_ids(&e);
        // With formation changes: the bounds at the start, then at the end.
        let bounds = match &sc.reshape {
            Some(r) => {
                let end = r.entry_at(sc.formation.edge_bound_ids()[i] as usize, sc.duration);
                let (from, to) = (pair(e.bounds.lower, e.bounds.upper), pair(end.lower, end.upper));
                if from == to {
                    from
                } else {
                    format!("{from} then {to}, least margin {:.4}", st.min_margin)
                }
            }
            None => pair(e.bounds.lower, e.bounds.upper),
        };
        let _ = writeln!(
            s,
            "  {a}-{b}: min {:.4} max {:.4} final {:.4} in {}{}",
            st.min,
            st.max,
            st.final_distance,
            bounds,
            if st.violated {
                format!("  violated for {:.2} s", st.time_outside)
            } else {
                String::new()
            }
        );
    }
    if edges.len() > show {
        let violated = report.metrics.edges().iter().filter(|e| e.violated).count();
        let _ = writeln!(
            s,
            "  ... {} more edges; {violated} of {} violated; smallest margin {:.4} m",
            edges.len() - show,
            edges.len(),
            report.metrics.min_margin().unwrap_or(f64::NAN)
        );
    }
    s
}

/// Options of `cordon compare`.
pub struct CompareArgs {
    /// Scenario file or preset.
    pub scenario: String,
    /// Output directory.
    pub out: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
    /// Also write `compare-animation.gif`, both laws side by side, played
    /// as this says.
    pub animate: Option<Playback>,
    /// `--safe`: both laws with the sampled-data safe mode.
    pub safe: bool,
}

fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// The comparison table as Markdown.
pub fn compare_table(runs: &[(&Scenario, &Report<2>)]) -> String {
    let mut s = String::new();
    let (sc0, _) = runs[0];
    let _ = writeln!(s, "# {}: BLF and QLF compared\n", sc0.name);
    let _ = writeln!(
        s,
        "{}, {} s, {} agents, {} edges.\n",
        mode_text(sc0),
        num(sc0.duration),
        sc0.formation.len(),
        sc0.formation.edges().len()
    );
    let _ = write!(s, "| quantity |");
    for (sc, _) in runs {
        let _ = write!(s, " {} |", sc.law.as_str().to_uppercase());
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "|---|{}", "---|".repeat(runs.len()));
    let row = |s: &mut String, name: &str, f: &dyn Fn(&Scenario, &Report<2>) -> String| {
        let _ = write!(s, "| {name} |");
        for (sc, r) in runs {
            let _ = write!(s, " {} |", f(sc, r));
        }
        let _ = writeln!(s);
    };
    row(&mut s, "bounds kept", &|_, r| {
        yes_no(!r.metrics.bounds_violated()).into()
    });
    row(&mut s, "cyclic order preserved", &|_, r| {
        yes_no(r.metrics.cyclic_order_preserved()).into()
    });
    row(
        &mut s,
        "order changed at (s)",
        &|sc, r| match r.metrics.order_change() {
            Some(c) => {
                let ids: Vec<&str> = c.agents.iter().map(|&k| sc.agent_ids[k].as_str()).collect();
                let how = match c.kind {
                    OrderChangeKind::Triangle => "triangle",
                    OrderChangeKind::Crossing => "edges crossed:",
                };
                format!("{:.3} ({how} {})", c.time, ids.join(" "))
            }
            None => "-".into(),
        },
    );
    row(
        &mut s,
        "closest approach of two agents (m)",
        &|sc, r| match r.metrics.closest_approach() {
            Some(c) => format!(
                "{:.4} ({} {} at {:.3} s){}",
                c.distance,
                sc.agent_ids[c.agents[0]],
                sc.agent_ids[c.agents[1]],
                c.time,
                match sc.collided(&r.metrics) {
                    Some(true) => " COLLISION",
                    _ => "",
                }
            ),
            None => "n/a".into(),
        },
    );
    row(
        &mut s,
        "closest approach to the target (m)",
        &|sc, r| match r.metrics.closest_to_target() {
            Some(c) => format!("{:.4} ({} at {:.3} s)", c.distance, sc.agent_ids[c.agent], c.time),
            None => "n/a".into(),
        },
    );
    for (i, e) in sc0.formation.edges().iter().enumerate().take(PLOT_TABLE_EDGES) {
        let [a, b] = sc0.edge_ids(&e);
        row(
            &mut s,
            &format!(
                "{a}-{b} min / max (bounds {} / {})",
                num(e.bounds.lower),
                num(e.bounds.upper)
            ),
            &|_, r| {
                let st = r.metrics.edge(i);
                let mark = if st.violated { " (violated)" } else { "" };
                format!("{:.4} / {:.4}{mark}", st.min, st.max)
            },
        );
    }
    row(&mut s, "smallest margin to a bound (m)", &|_, r| {
        r.metrics
            .min_margin()
            .map_or("n/a (no edges)".into(), |m| format!("{m:.4}"))
    });
    for (k, id) in sc0.agent_ids.iter().enumerate().take(PLOT_TABLE_EDGES) {
        row(&mut s, &format!("{id} final standoff error (m)"), &|_, r| {
            format!("{:+.4}", r.metrics.agents()[k].final_standoff_error)
        });
    }
    row(&mut s, "peak command (m/s)", &|_, r| {
        format!("{:.4}", r.metrics.max_command_norm())
    });
    row(&mut s, "W initial / final", &|_, r| {
        let f = |v: Option<f64>| v.map_or("undefined".to_string(), |v| format!("{v:.4e}"));
        format!(
            "{} / {}",
            f(r.metrics.lyapunov_initial()),
            f(r.metrics.lyapunov_final())
        )
    });
    row(&mut s, "wall time (s)", &|_, r| format!("{:.6}", r.wall_seconds));
    s
}

const PLOT_TABLE_EDGES: usize = 24;

/// `cordon compare`.
pub fn compare(args: &CompareArgs) -> Result<(), AppError> {
    // Validate both laws before anything is written.
    let mut scenarios = Vec::new();
    for law in [LawKind::Blf, LawKind::Qlf] {
        let o = Overrides {
            law: Some(law),
            seed: args.seed,
            set: Vec::new(),
            safe: args.safe,
        };
        scenarios.push(load(&args.scenario, &o)?);
    }
    report_graph(&scenarios[0]);
    let owned = compare_names();
    check_out_dir(&args.out, &owned).map_err(AppError::Input)?;
    let mut stage = Staging::new(&args.out, &owned)?;
    let mut results = Vec::new();
    for sc in &scenarios {
        let prefix = format!("{}/", sc.law.as_str());
        let title = plot::run_title(&sc.name, sc.law.as_str());
        let (report, trace, _) = run_into(
            sc,
            &mut stage,
            &prefix,
            None,
            &title,
            false,
            args.animate.is_some(),
            None,
        )?;
        results.push((sc, report, trace, title));
    }
    let runs: Vec<Run<'_>> = results
        .iter()
        .map(|(sc, report, trace, title)| Run {
            title: title.clone(),
            scenario: sc,
            trace,
            order_changed_at: report.metrics.order_changed_at(),
        })
        .collect();
    if scenarios[0].output.plots {
        write_figures(&mut stage, "compare-", &runs)?;
    }
    if let Some(playback) = args.animate {
        let p = stage.path("compare-animation.gif");
        write_animation(&p, &runs, playback, true)?;
    }
    let pairs: Vec<(&Scenario, &Report<2>)> = results.iter().map(|(sc, r, ..)| (*sc, r)).collect();
    let table = compare_table(&pairs);
    stage.write("compare.md", table.as_bytes())?;
    drop(runs);
    let written = stage.commit()?;
    out!("{table}")?;
    let names: Vec<String> = written
        .iter()
        .filter_map(|p| {
            p.strip_prefix(&args.out)
                .ok()
                .map(|n| n.to_string_lossy().into_owned())
        })
        .filter(|n| !n.contains('/'))
        .collect();
    outln!(
        "\nwrote {0}: {1}, and each law's run in {0}/blf and {0}/qlf",
        args.out.display(),
        names.join(", ")
    )?;
    Ok(())
}

/// `cordon check`: what the scenario describes, without running it.
pub fn check(arg: &str, law: Option<LawKind>) -> Result<(), AppError> {
    let sc = load(
        arg,
        &Overrides {
            law,
            seed: None,
            set: Vec::new(),
            ..Overrides::default()
        },
    )?;
    let mut s = String::new();
    let _ = writeln!(s, "scenario {}: valid", sc.name);
    let _ = writeln!(
        s,
        "  law {}, {}, duration {} s{}",
        sc.law.as_str(),
        mode_text(&sc),
        num(sc.duration),
        match sc.steps() {
            Some(n) => format!(", {n} steps"),
            None => String::new(),
        }
    );
    let c = &sc.control;
    let _ = writeln!(
        s,
        "  gains K_T = {}, K = {}, u_max = {} m/s",
        num(c.target_gain),
        num(c.formation_gain),
        num(c.max_speed)
    );
    if let Some(m) = c.safe {
        let _ = writeln!(
            s,
            "  safe mode on: margins m_d = {} m, m_b = {} rad, m_v = {} m/s (z = {}), velocity error e_v = {} m/s",
            num(m.margins.distance),
            num(m.margins.bearing),
            num(m.margins.target_velocity),
            num(m.sigmas),
            num(m.margins.velocity_error)
        );
    }
    let g = c.schedule;
    if !g.is_identity() {
        let mut parts = Vec::new();
        if let Some(b) = g.target_share {
            parts.push(format!("target term capped at {} u_max", num(b)));
        }
        if g.formation_factor != 1.0 {
            parts.push(format!(
                "K from {} m^2/s at the standoff circle to {} m^2/s {} m beyond it",
                num(c.formation_gain),
                num(g.formation_factor * c.formation_gain),
                num(g.far)
            ));
        }
        let _ = writeln!(s, "  gain schedule on: {}", parts.join("; "));
    }
    if let Some(b) = c.standoff {
        let _ = writeln!(
            s,
            "  standoff barrier on: every agent kept between R - {} m and R + {} m of {} (gain {} m^2/s)",
            num(b.margin),
            num(b.margin),
            if sc.virtual_agent.is_some() {
                "the virtual agent"
            } else {
                "the target"
            },
            num(b.gain)
        );
    }
    if let Some(r) = &sc.reshape {
        for c in r.changes() {
            let which = if c.edges.is_empty() {
                "every edge".to_string()
            } else {
                let names: Vec<String> = c
                    .edges
                    .iter()
                    .take(6)
                    .map(|&e| sc.edge_ids(&sc.formation.edge(e)).join("-"))
                    .collect();
                let more = c.edges.len().saturating_sub(6);
                format!(
                    "{}{}",
                    names.join(", "),
                    if more > 0 {
                        format!(" and {more} more")
                    } else {
                        String::new()
                    }
                )
            };
            let given = [("desired", c.desired), ("lower", c.lower), ("upper", c.upper)]
                .iter()
                .filter_map(|(k, v)| v.map(|v| format!("{k} {}", num(v))))
                .collect::<Vec<_>>()
                .join(", ");
            let _ = writeln!(
                s,
                "  formation change at {} s over {} s: {which} to {given} (a bound moves inward at most u_max / 2 = {} m/s)",
                num(c.start),
                num(c.duration),
                num(0.5 * sc.control.max_speed)
            );
        }
    }
    for (o, r) in sc.obstacles.iter().zip(&sc.obstacle_radii) {
        let _ = writeln!(
            s,
            "  obstacle at {}: radius {} m, kept out of {} m, felt within {} m (gain {} 1/s)",
            pair(o.center[0], o.center[1]),
            num(*r),
            num(o.obstacle.keep_out),
            num(o.obstacle.influence),
            num(o.obstacle.gain)
        );
    }
    if let Some((p, g)) = sc.virtual_agent {
        let _ = writeln!(
            s,
            "  virtual agent: from {} tracking the target at K_v = {} 1/s (the agents track it)",
            pair(p[0], p[1]),
            num(g)
        );
    }
    if let Some(f) = sc.filter {
        let _ = writeln!(
            s,
            "  measurement filter on: alpha = {}, beta = {}, velocity_alpha = {} (filtered distance error {:.2} of the measured)",
            num(f.alpha()),
            num(f.beta()),
            num(f.velocity_alpha()),
            f.noise_ratio()
        );
    }
    let target = match sc.target {
        Target::Stationary { position } => format!("stationary at {}", pair(position[0], position[1])),
        Target::Straight { position, velocity } => format!(
            "straight from {} at {} m/s",
            pair(position[0], position[1]),
            pair(velocity[0], velocity[1])
        ),
        Target::Circle {
            center,
            radius,
            speed,
            ..
        } => {
            format!(
                "circle about {}, radius {} m, {} m/s",
                pair(center[0], center[1]),
                num(radius),
                num(speed)
            )
        }
    };
    let _ = writeln!(
        s,
        "  target {target}; peak speed {:.4} m/s",
        sc.target.max_speed()
    );
    let n = sc.formation.len();
    let _ = writeln!(
        s,
        "  {} agents, {} edges, {} triangles, {} connected component(s)",
        n,
        sc.formation.edges().len(),
        sc.formation.triangles().len(),
        sc.formation.components()
    );
    for (k, id) in sc.agent_ids.iter().enumerate().take(12) {
        let p = sc.initial[k];
        let d = (p - sc.target.position(0.0)).norm();
        let _ = writeln!(
            s,
            "    {id}: at {}, standoff {} m, {:.4} m from the target",
            pair(p[0], p[1]),
            num(sc.formation.standoffs()[k]),
            d
        );
    }
    if n > 12 {
        let _ = writeln!(s, "    ... {} more agents", n - 12);
    }
    for e in sc.formation.edges().iter().take(12) {
        let [a, b] = sc.edge_ids(&e);
        let d = (sc.initial[e.a] - sc.initial[e.b]).norm();
        let _ = writeln!(
            s,
            "    {a}-{b}: desired {} in {}, margins {:.4} below / {:.4} above, initial {:.4} ({})",
            num(e.bounds.desired),
            pair(e.bounds.lower, e.bounds.upper),
            e.bounds.desired - e.bounds.lower,
            e.bounds.upper - e.bounds.desired,
            d,
            if e.bounds.contains(d) { "inside" } else { "OUTSIDE" }
        );
    }
    if sc.formation.edges().len() > 12 {
        let _ = writeln!(s, "    ... {} more edges", sc.formation.edges().len() - 12);
    }
    match sc.formation.least_margin() {
        Some(m) => {
            let _ = write!(s, "  least operating margin {m:.4} m");
            match (sc.noise, sc.gamma()) {
                (Some(nz), Some(g)) => {
                    let _ = writeln!(
                        s,
                        "; distance noise {} m, gamma = {g:.2} (eq. dist-bnd-sel)",
                        num(nz.distance)
                    );
                }
                _ => {
                    let _ = writeln!(s, "; no distance noise, gamma undefined");
                }
            }
        }
        None => {
            let _ = writeln!(s, "  no edges");
        }
    }
    for w in [
        sampling_warning(&sc),
        safe_speed_warning(&sc),
        target_term_warning(&sc),
        clamp_warning(&sc),
    ]
    .into_iter()
    .flatten()
    {
        let _ = writeln!(s, "  warning: {w}");
        eprintln!("warning: {w}");
    }
    if let Some(nz) = sc.noise {
        let _ = writeln!(
            s,
            "  noise: seed {}, distance {} m, bearing {} rad, target velocity {} m/s",
            nz.seed,
            num(nz.distance),
            num(nz.bearing),
            num(nz.target_velocity)
        );
    }
    if let Some(v) = &sc.vehicle {
        s.push_str(&crate::vehicle::describe(v));
    }
    let st = runner::stepping(&sc);
    let edges = sc.formation.edges().len();
    let _ = writeln!(
        s,
        "  memory while stepping: {:.3} MB for {} agents and {} edges: {:.0} B per agent, {}{} kB other; of it the proximity lists of the order and collision checks, as built at the start: {:.3} MB, {:.0} B per agent{} (they are rebuilt as the agents move; {} B more per edge found outside its bounds)",
        st.footprint.total() as f64 / 1e6,
        n,
        edges,
        st.footprint.agents as f64 / n as f64,
        if edges > 0 {
            format!("{:.0} B per edge, ", st.footprint.edges as f64 / edges as f64)
        } else {
            String::new()
        },
        (st.footprint.other + if edges == 0 { st.footprint.edges } else { 0 }).div_ceil(1000),
        st.proximity.total() as f64 / 1e6,
        st.proximity.agents as f64 / n as f64,
        if edges > 0 {
            format!(", {:.0} B per edge", st.proximity.edges as f64 / edges as f64)
        } else {
            String::new()
        },
        cordon_core::metrics::VIOLATION_RECORD_BYTES
    );
    let peak = crate::limits::bytes_needed(
        n as f64,
        sc.formation.edges().len() as f64,
        sc.formation.triangles().len() as f64,
    );
    let _ = writeln!(
        s,
        "  memory at the peak of a run: about {}{}",
        crate::limits::human_bytes(peak),
        match crate::limits::bytes_available() {
            Some(a) => format!(" of {} available", crate::limits::human_bytes(a)),
            None => String::new(),
        }
    );
    let _ = writeln!(
        s,
        "  stepping: {}, {}",
        if st.terms_in_tiles {
            "each edge's term once for both ends (exact measurements), kept tile by tile"
        } else if st.edge_once {
            "each edge's term once for both ends (exact measurements)"
        } else if st.noisy_tiles {
            "each agent from its own observation, observed in the same pass tile by tile"
        } else {
            "each agent from its own observation"
        },
        if st.parallel {
            "agents split over the cores"
        } else {
            "one core"
        }
    );
    let _ = writeln!(
        s,
        "  edge bounds: {} distinct for {} edges, {}",
        sc.formation.bound_table().len(),
        sc.formation.edges().len(),
        if st.bounds_stream {
            "each edge's read as a stream (too many for a table in cache)"
        } else {
            "looked up in a table"
        }
    );
    let inside = sc
        .formation
        .edges()
        .iter()
        .all(|e| e.bounds.contains((sc.initial[e.a] - sc.initial[e.b]).norm()));
    let slow = sc.tracked(&sc.target).max_speed() < c.max_speed;
    let _ = writeln!(s, "  Theorem 1 preconditions:");
    let _ = writeln!(
        s,
        "    [{}] graph connected",
        if sc.formation.is_connected() { "x" } else { " " }
    );
    let _ = writeln!(
        s,
        "    [{}] every edge starts inside (lower, upper)",
        if inside { "x" } else { " " }
    );
    let _ = writeln!(s, "    [{}] target speed < u_max", if slow { "x" } else { " " });
    let _ = writeln!(
        s,
        "    [{}] exact measurements (no noise{})",
        if sc.noise.is_none() && sc.vehicle.is_none() {
            "x"
        } else {
            " "
        },
        if sc.vehicle.is_some() {
            "; the vehicles measure with their sensors"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "    [{}] continuous-time control (sampled-data control is not covered)",
        if matches!(sc.timing, Timing::Continuous { .. }) {
            "x"
        } else {
            " "
        }
    );
    out!("{s}")
}

/// `v` with up to six significant digits, trailing zeros dropped.
pub fn short(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// `cordon presets`.
pub fn list_presets() -> Result<(), AppError> {
    let mut s = String::new();
    for (name, what, _) in presets::PRESETS {
        let _ = writeln!(s, "{name:20} {what}");
    }
    out!("{s}")
}

/// `cordon presets NAME`: the preset's scenario file, to start from.
pub fn show_preset(name: &str) -> Result<(), AppError> {
    match presets::find(name) {
        Some(text) => {
            out!("{text}")?;
            Ok(())
        }
        None => {
            let names: Vec<&str> = presets::PRESETS.iter().map(|p| p.0).collect();
            Err(AppError::Input(format!(
                "no preset called {name:?}; the presets are {}",
                names.join(", ")
            )))
        }
    }
}
