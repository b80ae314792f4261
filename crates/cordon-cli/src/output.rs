//! Output files: `summary.json`, the streamed time series, the in-memory
//! plot trace, and all-or-nothing writing into the output directory.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use cordon_core::metrics::{Frame, Metrics, OrderChangeKind};
use cordon_core::sim::{RecordError, Recorder, Report, Timing};
use cordon_core::Vec2;
use serde::Serialize;

use crate::scenario::Scenario;

/// Files written into a directory appear only once all are complete: each
/// is written as a hidden `.NAME.partial` and renamed by [`Staging::commit`].
/// Dropping an uncommitted `Staging` removes its partial files.
pub struct Staging {
    dir: PathBuf,
    files: Vec<(PathBuf, PathBuf)>,
    committed: bool,
    created: bool,
    owned: &'static [&'static str],
}

/// The names `cordon run` writes into its directory.
pub const RUN_FILES: &[&str] = &[
    "summary.json",
    "timeseries.csv",
    "distances.png",
    "trajectories.png",
    "controls.png",
    "animation.gif",
];
/// The names `cordon compare` writes at the top of its directory.
pub const COMPARE_FILES: &[&str] = &[
    "compare.md",
    "compare-distances.png",
    "compare-trajectories.png",
    "compare-controls.png",
];
/// The names `cordon sweep` writes.
pub const SWEEP_FILES: &[&str] = &["runs.csv", "sweep.json", "sweep.png", "sweep-heatmap.png"];

impl Staging {
    /// Creates `dir` (and parents) if missing. `owned` are the names this
    /// command writes: those it does not write this time are removed on
    /// commit, so no stale file from an earlier run stays beside the new
    /// ones.
    pub fn new(dir: &Path, owned: &'static [&'static str]) -> Result<Self> {
        let created = !dir.exists();
        fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            files: Vec::new(),
            committed: false,
            created,
            owned,
        })
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// A partial path for the final file `name`.
    pub fn path(&mut self, name: &str) -> PathBuf {
        let tmp = self.dir.join(format!(".{name}.partial"));
        self.files.push((tmp.clone(), self.dir.join(name)));
        tmp
    }

    /// Creates the partial file for `name`.
    pub fn create(&mut self, name: &str) -> Result<BufWriter<File>> {
        let p = self.path(name);
        let f = File::create(&p).with_context(|| format!("cannot write {}", p.display()))?;
        Ok(BufWriter::with_capacity(1 << 16, f))
    }

    /// Writes `bytes` as `name`.
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let mut w = self.create(name)?;
        w.write_all(bytes)?;
        w.flush()?;
        Ok(())
    }

    /// Renames every partial file to its final name.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        for name in self.owned {
            let p = self.dir.join(name);
            if !self.files.iter().any(|(_, fin)| *fin == p) && p.is_file() {
                let _ = fs::remove_file(&p);
            }
        }
        let mut out = Vec::new();
        for (tmp, fin) in &self.files {
            if tmp.exists() {
                fs::rename(tmp, fin).with_context(|| format!("cannot move {} into place", fin.display()))?;
                out.push(fin.clone());
            }
        }
        self.committed = true;
        Ok(out)
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            for (tmp, _) in &self.files {
                let _ = fs::remove_file(tmp);
            }
            if self.created {
                // Only removes the directory if it is empty.
                let _ = fs::remove_dir(&self.dir);
            }
        }
    }
}

/// Checks that `dir` can be an output directory: missing, or a directory.
pub fn check_out_dir(dir: &Path) -> std::result::Result<(), String> {
    // The nearest existing ancestor (or the directory itself) must be a directory.
    for p in dir.ancestors().filter(|p| !p.as_os_str().is_empty()) {
        if p.exists() {
            if !p.is_dir() {
                return Err(format!(
                    "--out {}: {} exists and is not a directory",
                    dir.display(),
                    p.display()
                ));
            }
            break;
        }
    }
    Ok(())
}

/// Streams every recorded instant to CSV as it comes; memory stays O(N + E).
///
/// Columns: `t` (s); `target_x`, `target_y` (m); for each agent `ID`:
/// `ID_x`, `ID_y` (m), `ID_ux`, `ID_uy` (m/s, saturated command held from
/// `t`), `ID_dT` (m, distance to the target); for each edge `A-B`:
/// `d_A-B` (m); `W` (empty where undefined).
pub struct CsvRecorder<W: Write> {
    w: csv::Writer<W>,
    buf: ryu::Buffer,
}

impl<W: Write> CsvRecorder<W> {
    /// Writes the header for `scenario`.
    pub fn new(inner: W, scenario: &Scenario) -> Result<Self> {
        let mut w = csv::WriterBuilder::new()
            .buffer_capacity(1 << 16)
            .from_writer(inner);
        let mut header = vec!["t".to_string(), "target_x".into(), "target_y".into()];
        for id in &scenario.agent_ids {
            for s in ["x", "y", "ux", "uy", "dT"] {
                header.push(format!("{id}_{s}"));
            }
        }
        for e in scenario.formation.edges() {
            let [a, b] = scenario.edge_ids(e);
            header.push(format!("d_{a}-{b}"));
        }
        header.push("W".into());
        w.write_record(&header)?;
        Ok(Self {
            w,
            buf: ryu::Buffer::new(),
        })
    }

    fn num(&mut self, v: f64) -> csv::Result<()> {
        if v.is_finite() {
            let s = self.buf.format_finite(v);
            self.w.write_field(s)
        } else {
            self.w.write_field("")
        }
    }

    /// Flushes and returns the inner writer.
    pub fn finish(self) -> Result<W> {
        self.w
            .into_inner()
            .map_err(|e| anyhow::anyhow!("cannot finish the time series: {}", e.error()))
    }
}

impl<W: Write> Recorder<2> for CsvRecorder<W> {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        let mut go = || -> csv::Result<()> {
            self.num(f.t)?;
            self.num(f.target_position[0])?;
            self.num(f.target_position[1])?;
            for k in 0..f.positions.len() {
                self.num(f.positions[k][0])?;
                self.num(f.positions[k][1])?;
                self.num(f.commands[k][0])?;
                self.num(f.commands[k][1])?;
                self.num(f.target_distances[k])?;
            }
            for &d in f.edge_distances {
                self.num(d)?;
            }
            self.num(f.lyapunov.unwrap_or(f64::NAN))?;
            self.w.write_record(None::<&[u8]>)
        };
        go().map_err(|e| RecordError(Box::new(e)))
    }
}

/// Agents and edges whose individual series a plot draws at most.
pub const PLOT_AGENTS: usize = 24;
/// See [`PLOT_AGENTS`].
pub const PLOT_EDGES: usize = 36;
/// Points kept per series at most.
pub const PLOT_POINTS: usize = 4096;

/// One kept instant of the plot trace.
#[derive(Clone, Debug)]
pub struct TracePoint {
    /// Time (s).
    pub t: f64,
    /// Target position (m).
    pub target: Vec2,
    /// Target velocity (m/s).
    pub target_velocity: Vec2,
    /// Positions of the first [`PLOT_AGENTS`] agents (m).
    pub positions: Vec<Vec2>,
    /// Their commands (m/s).
    pub commands: Vec<Vec2>,
    /// Their distances to the target (m).
    pub target_distances: Vec<f64>,
    /// Distances of the first [`PLOT_EDGES`] edges (m).
    pub edge_distances: Vec<f64>,
    /// Smallest signed margin to a bound over all edges (m).
    pub min_margin: f64,
    /// W, if defined.
    pub lyapunov: Option<f64>,
}

/// A bounded in-memory trace for plots: when full it drops every other
/// point and keeps every second instant from then on, so memory stays
/// O(PLOT_POINTS) however long the run.
pub struct PlotTrace {
    /// Kept instants.
    pub points: Vec<TracePoint>,
    /// Every agent's initial position (m).
    pub initial: Vec<Vec2>,
    /// Every agent's final position (m).
    pub last: Vec<Vec2>,
    /// Target position at the last instant (m).
    pub last_target: Vec2,
    stride: usize,
    seen: usize,
    bounds: Vec<cordon_core::formation::EdgeBounds>,
    pending_last: Option<TracePoint>,
}

impl PlotTrace {
    /// An empty trace for `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            points: Vec::new(),
            initial: scenario.initial.clone(),
            last: scenario.initial.clone(),
            last_target: Vec2::zeros(),
            stride: 1,
            seen: 0,
            bounds: scenario.formation.edges().iter().map(|e| e.bounds).collect(),
            pending_last: None,
        }
    }

    /// The kept instants, ending with the last recorded one.
    pub fn finish(&mut self) {
        if let Some(p) = self.pending_last.take() {
            if self.points.last().map(|q| q.t) != Some(p.t) {
                self.points.push(p);
            }
        }
    }
}

impl Recorder<2> for PlotTrace {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        let na = f.positions.len().min(PLOT_AGENTS);
        let ne = f.edge_distances.len().min(PLOT_EDGES);
        let min_margin = f
            .edge_distances
            .iter()
            .zip(&self.bounds)
            .map(|(&d, b)| b.margin_at(d))
            .fold(f64::INFINITY, f64::min);
        let point = TracePoint {
            t: f.t,
            target: f.target_position,
            target_velocity: f.target_velocity,
            positions: f.positions[..na].to_vec(),
            commands: f.commands[..na].to_vec(),
            target_distances: f.target_distances[..na].to_vec(),
            edge_distances: f.edge_distances[..ne].to_vec(),
            min_margin,
            lyapunov: f.lyapunov,
        };
        if !f.applied {
            self.last.copy_from_slice(f.positions);
            self.last_target = f.target_position;
        }
        if self.seen % self.stride == 0 {
            self.points.push(point);
            if self.points.len() >= PLOT_POINTS {
                let mut i = 0;
                self.points.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
            self.pending_last = None;
        } else {
            self.pending_last = Some(point);
        }
        self.seen += 1;
        Ok(())
    }
}

#[derive(Serialize)]
struct EdgeSummary<'a> {
    between: [&'a str; 2],
    desired: f64,
    lower: f64,
    upper: f64,
    min: f64,
    max: f64,
    #[serde(rename = "final")]
    final_distance: f64,
    violated: bool,
    time_outside: f64,
    min_margin: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    first_violation: Option<f64>,
}

#[derive(Serialize)]
struct AgentSummary<'a> {
    id: &'a str,
    standoff: f64,
    final_position: [f64; 2],
    final_standoff_error: f64,
    max_control_norm: f64,
}

#[derive(Serialize)]
struct LyapunovSummary {
    #[serde(skip_serializing_if = "Option::is_none")]
    initial: Option<f64>,
    #[serde(rename = "final", skip_serializing_if = "Option::is_none")]
    final_value: Option<f64>,
    max_increase: f64,
}

#[derive(Serialize)]
struct Summary<'a> {
    scenario: &'a str,
    law: &'a str,
    duration: f64,
    steps: usize,
    wall_seconds: f64,
    bounds_violated: bool,
    cyclic_order_preserved: bool,
    max_control_norm: f64,
    edges: Vec<EdgeSummary<'a>>,
    agents: Vec<AgentSummary<'a>>,
    lyapunov: LyapunovSummary,
    mode: &'a str,
    simulated_time: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    rate: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    order_changed_at: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    order_change: Option<OrderChangeSummary<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    closest_approach: Option<ClosestSummary<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    closest_to_target: Option<ClosestToTargetSummary<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    collision_radius: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    collision: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    min_margin: Option<f64>,
    max_final_standoff_error: f64,
    graph_components: usize,
    triangles: usize,
}

#[derive(Serialize)]
struct OrderChangeSummary<'a> {
    kind: &'static str,
    agents: Vec<&'a str>,
}

#[derive(Serialize)]
struct ClosestSummary<'a> {
    agents: [&'a str; 2],
    distance: f64,
    time: f64,
}

#[derive(Serialize)]
struct ClosestToTargetSummary<'a> {
    agent: &'a str,
    distance: f64,
    time: f64,
}

/// `summary.json` of a run, per the contract plus additions.
pub fn summary_json(scenario: &Scenario, report: &Report<2>) -> String {
    let m: &Metrics = &report.metrics;
    let lists = scenario.output.summary_lists;
    let edges = scenario
        .formation
        .edges()
        .iter()
        .take(if lists { usize::MAX } else { 0 })
        .zip(m.edges())
        .map(|(e, s)| EdgeSummary {
            between: scenario.edge_ids(e),
            desired: e.bounds.desired,
            lower: e.bounds.lower,
            upper: e.bounds.upper,
            min: s.min,
            max: s.max,
            final_distance: s.final_distance,
            violated: s.violated,
            time_outside: s.time_outside,
            min_margin: s.min_margin,
            first_violation: s.first_violation,
        })
        .collect();
    let agents = scenario
        .agent_ids
        .iter()
        .take(if lists { usize::MAX } else { 0 })
        .zip(m.agents())
        .zip(scenario.formation.standoffs())
        .map(|((id, a), &r)| AgentSummary {
            id,
            standoff: r,
            final_position: [a.final_position[0], a.final_position[1]],
            final_standoff_error: a.final_standoff_error,
            max_control_norm: a.max_command_norm,
        })
        .collect();
    let (mode, rate) = match scenario.timing {
        Timing::Sampled { rate } => ("sampled", Some(rate)),
        Timing::Continuous { .. } => ("continuous", None),
    };
    let s = Summary {
        scenario: &scenario.name,
        law: scenario.law.as_str(),
        duration: scenario.duration,
        steps: report.steps,
        wall_seconds: report.wall_seconds,
        bounds_violated: m.bounds_violated(),
        cyclic_order_preserved: m.cyclic_order_preserved(),
        max_control_norm: m.max_command_norm(),
        edges,
        agents,
        lyapunov: LyapunovSummary {
            initial: m.lyapunov_initial(),
            final_value: m.lyapunov_final(),
            max_increase: m.lyapunov_max_increase(),
        },
        mode,
        simulated_time: crate::app::simulated_time(scenario),
        rate,
        seed: scenario.noise.map(|n| n.seed),
        order_changed_at: m.order_changed_at(),
        order_change: m.order_change().map(|c| OrderChangeSummary {
            kind: match c.kind {
                OrderChangeKind::Triangle => "triangle",
                OrderChangeKind::Crossing => "crossing",
            },
            agents: c.agents.iter().map(|&k| scenario.agent_ids[k].as_str()).collect(),
        }),
        closest_approach: m.closest_approach().map(|c| ClosestSummary {
            agents: c.agents.map(|k| scenario.agent_ids[k].as_str()),
            distance: c.distance,
            time: c.time,
        }),
        closest_to_target: m.closest_to_target().map(|c| ClosestToTargetSummary {
            agent: &scenario.agent_ids[c.agent],
            distance: c.distance,
            time: c.time,
        }),
        collision_radius: scenario.collision_radius,
        collision: scenario.collided(m),
        min_margin: m.min_margin(),
        max_final_standoff_error: m.max_final_standoff_error(),
        graph_components: scenario.formation.components(),
        triangles: scenario.formation.triangles().len(),
    };
    let mut out = serde_json::to_string_pretty(&s).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    out.push('\n');
    out
}
