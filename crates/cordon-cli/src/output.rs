//! Output files: `summary.json`, the streamed time series, the in-memory
//! plot trace; all-or-nothing writing into the output directory is
//! [`crate::staging`].

use std::io::Write;

use anyhow::Result;
use cordon_core::metrics::{Frame, Metrics, OrderChangeKind};
use cordon_core::sim::{RecordError, Recorder, Report, Timing};
use cordon_core::Vec2;
use serde::Serialize;

use crate::scenario::Scenario;

pub use crate::staging::{check_out_dir, Staging, COMPARE_FILES, RUN_FILES, SWEEP_FILES};

/// Rows a continuous-time run writes at most (beside the last): at most
/// one solver step in each interval `[i, i + 1) · duration / 10⁴`.
pub const CONTINUOUS_ROWS: usize = 10_000;

/// An agent id as it appears in a column name: unchanged when it is made of
/// ASCII letters, digits and `.` only; otherwise every byte outside that
/// set is written `%XX` (upper-case hexadecimal, as in URLs). The encoding
/// is injective and its output holds no `_` or `-`, so column names built
/// from it are unambiguous whatever the ids (the ids `t`, `target` and `W`
/// are reserved).
pub fn column_id(id: &str) -> String {
    let plain = |b: u8| b.is_ascii_alphanumeric() || b == b'.';
    let mut out = String::with_capacity(id.len());
    for b in id.bytes() {
        if plain(b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Whether the agents' measured distances differ from the true ones and
/// get columns of their own: with `[noise]`, and in a vehicle run (the
/// agents' estimates from their sensors).
fn measured_columns(scenario: &Scenario) -> bool {
    scenario.noise.is_some() || scenario.vehicle.is_some()
}

/// The header of `timeseries.csv` for `scenario` (see [`CsvRecorder`]).
pub fn timeseries_header(scenario: &Scenario) -> Vec<String> {
    let mut header: Vec<String> = ["t", "target_x", "target_y", "target_vx", "target_vy"]
        .into_iter()
        .map(String::from)
        .collect();
    let noisy = measured_columns(scenario);
    let ids: Vec<String> = scenario.agent_ids.iter().map(|id| column_id(id)).collect();
    for id in &ids {
        for s in ["x", "y", "ux", "uy", "sat", "dT"] {
            header.push(format!("{id}_{s}"));
        }
        if noisy {
            header.push(format!("{id}_mT"));
        }
    }
    for e in scenario.formation.edges() {
        let (a, b) = (&ids[e.a], &ids[e.b]);
        header.push(format!("d_{a}-{b}"));
        header.push(format!("margin_{a}-{b}"));
        if noisy {
            header.push(format!("dm_{a}-{b}"));
            header.push(format!("dm_{b}-{a}"));
        }
    }
    header.push("W".into());
    header
}

/// Streams every recorded instant to CSV as it comes; memory stays O(N + E).
///
/// Columns (agent ids as [`column_id`] writes them):
/// * `t` (s); `target_x`, `target_y` (m); `target_vx`, `target_vy` (m/s,
///   the true target velocity);
/// * per agent `ID`: `ID_x`, `ID_y` (m); `ID_ux`, `ID_uy` (m/s, saturated
///   command held from `t`); `ID_sat` (1 when that command is at the speed
///   limit, |u| ≥ u_max (1 − 10⁻¹²), else 0); `ID_dT` (m, true distance to
///   the target); with noise or vehicles, `ID_mT` (m, the distance to the target the
///   agent measured);
/// * per edge `A-B`: `d_A-B` (m, true distance); `margin_A-B` (m,
///   min(d − lower, upper − d), negative outside the bounds); with noise or vehicles,
///   `dm_A-B` (m, the distance to B that A measured) and `dm_B-A`;
/// * `W` (empty where undefined).
///
/// In continuous time, rows come at accepted solver steps (every
/// `output.every`-th): the first step in each interval of
/// `duration /` [`CONTINUOUS_ROWS`] s, and always the last.
pub type CsvRecorder<W> = SeriesRecorder<CsvSink<W>>;

/// Where the time series' fields go, row by row, in header order
/// ([`timeseries_header`]).
pub trait SeriesSink {
    /// A number (non-finite: no value).
    fn num(&mut self, v: f64) -> csv::Result<()>;
    /// A 0/1 flag.
    fn flag(&mut self, on: bool) -> csv::Result<()>;
    /// The end of a row.
    fn end_row(&mut self) -> csv::Result<()>;
}

/// The CSV text of `timeseries.csv`: shortest round-trip decimals, an
/// empty field for no value.
pub struct CsvSink<W: Write> {
    w: csv::Writer<W>,
    buf: ryu::Buffer,
}

impl<W: Write> SeriesSink for CsvSink<W> {
    #[inline]
    fn num(&mut self, v: f64) -> csv::Result<()> {
        if v.is_finite() {
            let s = self.buf.format_finite(v);
            self.w.write_field(s)
        } else {
            self.w.write_field("")
        }
    }
    #[inline]
    fn flag(&mut self, on: bool) -> csv::Result<()> {
        self.w.write_field(if on { "1" } else { "0" })
    }
    #[inline]
    fn end_row(&mut self) -> csv::Result<()> {
        self.w.write_record(None::<&[u8]>)
    }
}

/// The time series as columns of numbers, one per header name (no value:
/// NaN; a flag: 0.0 or 1.0): what the CSV file holds, parsed.
#[derive(Clone, Debug, Default)]
pub struct Columns {
    /// One column per header name.
    pub columns: Vec<Vec<f64>>,
    at: usize,
}

impl SeriesSink for Columns {
    #[inline]
    fn num(&mut self, v: f64) -> csv::Result<()> {
        self.columns[self.at].push(if v.is_finite() { v } else { f64::NAN });
        self.at += 1;
        Ok(())
    }
    #[inline]
    fn flag(&mut self, on: bool) -> csv::Result<()> {
        self.columns[self.at].push(if on { 1.0 } else { 0.0 });
        self.at += 1;
        Ok(())
    }
    #[inline]
    fn end_row(&mut self) -> csv::Result<()> {
        self.at = 0;
        Ok(())
    }
}

/// Streams every recorded instant to a [`SeriesSink`] as it comes (see
/// [`CsvRecorder`] for the columns).
pub struct SeriesRecorder<S> {
    sink: S,
    max_speed2: f64,
    bounds: Vec<cordon_core::formation::EdgeBounds>,
    moving: Option<MovingBounds>,
    /// Half-edge slots of (A measuring B, B measuring A) per edge, with noise.
    slots: Option<Vec<[usize; 2]>>,
    /// Continuous time: the least spacing of rows (s) and the next row time.
    spacing: Option<f64>,
    next: f64,
}

impl<W: Write> SeriesRecorder<CsvSink<W>> {
    /// Writes the header for `scenario`.
    pub fn new(inner: W, scenario: &Scenario) -> Result<Self> {
        let mut w = csv::WriterBuilder::new()
            .buffer_capacity(1 << 16)
            .from_writer(inner);
        w.write_record(timeseries_header(scenario))?;
        Ok(Self::with_sink(
            CsvSink {
                w,
                buf: ryu::Buffer::new(),
            },
            scenario,
        ))
    }

    /// Flushes and returns the inner writer.
    pub fn finish(self) -> Result<W> {
        self.sink
            .w
            .into_inner()
            .map_err(|e| anyhow::anyhow!("cannot finish the time series: {}", e.error()))
    }
}

impl SeriesRecorder<Columns> {
    /// Empty columns for `scenario`, one per [`timeseries_header`] name.
    pub fn columns(scenario: &Scenario) -> Self {
        let n = timeseries_header(scenario).len();
        Self::with_sink(
            Columns {
                columns: vec![Vec::new(); n],
                at: 0,
            },
            scenario,
        )
    }

    /// The columns recorded.
    pub fn into_columns(self) -> Vec<Vec<f64>> {
        self.sink.columns
    }
}

impl<S: SeriesSink> SeriesRecorder<S> {
    fn with_sink(sink: S, scenario: &Scenario) -> Self {
        let f = &scenario.formation;
        let slot = |k: usize, j: usize| -> usize {
            let ids = f.neighbour_ids(k);
            f.offset(k) + ids.iter().position(|n| n as usize == j).unwrap_or(0)
        };
        let slots = measured_columns(scenario).then(|| {
            f.edges()
                .iter()
                .map(|e| [slot(e.a, e.b), slot(e.b, e.a)])
                .collect()
        });
        let spacing = match scenario.timing {
            Timing::Continuous { .. } => Some(scenario.duration / CONTINUOUS_ROWS as f64),
            Timing::Sampled { .. } => None,
        };
        let m = scenario.control.max_speed * (1.0 - 1e-12);
        Self {
            sink,
            max_speed2: m * m,
            bounds: f.edges().iter().map(|e| e.bounds).collect(),
            moving: MovingBounds::of(scenario),
            slots,
            spacing,
            next: 0.0,
        }
    }
}

impl<S: SeriesSink> Recorder<2> for SeriesRecorder<S> {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        if let Some(dt) = self.spacing {
            if f.applied && f.t < self.next {
                return Ok(());
            }
            self.next = (f.t / dt).floor() * dt + dt;
        }
        if let Some(m) = &mut self.moving {
            m.refresh(f.t, &mut self.bounds);
        }
        let noisy = self.slots.is_some();
        let max_speed2 = self.max_speed2;
        let (sink, bounds, slots) = (&mut self.sink, &self.bounds, &self.slots);
        let mut go = || -> csv::Result<()> {
            sink.num(f.t)?;
            for v in [f.target_position, f.target_velocity] {
                sink.num(v[0])?;
                sink.num(v[1])?;
            }
            for k in 0..f.positions.len() {
                let u = f.commands[k];
                sink.num(f.positions[k][0])?;
                sink.num(f.positions[k][1])?;
                sink.num(u[0])?;
                sink.num(u[1])?;
                sink.flag(u.norm_squared() >= max_speed2)?;
                sink.num(f.target_distance(k))?;
                if noisy {
                    sink.num(f.measured.map_or(f64::NAN, |m| m.target_distances[k]))?;
                }
            }
            for (i, d) in f.edge_distances().enumerate() {
                sink.num(d)?;
                sink.num(bounds[i].margin_at(d))?;
                if let Some([ab, ba]) = slots.as_ref().map(|s| s[i]) {
                    let m = f.measured.map(|m| m.neighbour_distances);
                    sink.num(m.map_or(f64::NAN, |m| m[ab]))?;
                    sink.num(m.map_or(f64::NAN, |m| m[ba]))?;
                }
            }
            sink.num(f.lyapunov.unwrap_or(f64::NAN))?;
            sink.end_row()
        };
        go().map_err(|e| RecordError(Box::new(e)))
    }

    fn wants_measurements(&self) -> bool {
        self.slots.is_some()
    }
}

/// The bounds in force at each recorded instant of a run with
/// `[[formation_changes]]`, for the margins recorders write.
struct MovingBounds {
    reshape: cordon_core::reshape::Reshape,
    ids: Vec<u32>,
    table: Vec<cordon_core::formation::EdgeBounds>,
}

impl MovingBounds {
    fn of(scenario: &Scenario) -> Option<Self> {
        scenario.reshape.as_ref().map(|r| Self {
            reshape: r.clone(),
            ids: scenario.formation.edge_bound_ids().to_vec(),
            table: scenario.formation.bound_table().to_vec(),
        })
    }

    /// Every edge's bounds at `t` (s) into `bounds`. O(entries + E).
    fn refresh(&mut self, t: f64, bounds: &mut [cordon_core::formation::EdgeBounds]) {
        self.reshape.bounds_at(t, &mut self.table);
        for (b, &i) in bounds.iter_mut().zip(&self.ids) {
            *b = self.table[i as usize];
        }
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
    /// Those edges' distances as their first agent measures or estimates
    /// them (m; NaN before its first measurement); empty when the run
    /// hands no measurements to recorders (exact sensing).
    pub measured_edges: Vec<f64>,
    /// Smallest signed margin to a bound over all edges (m).
    pub min_margin: f64,
    /// Margin to the nearer bound, min(d − lower, upper − d), over all
    /// edges: smallest, median, largest (m); NaN without edges.
    pub margin: [f64; 3],
    /// Standoff error d_kT − R_k over all agents: smallest, median, largest (m).
    pub standoff_error: [f64; 3],
    /// Command magnitude |u_k| over all agents: smallest, median, largest (m/s).
    pub speed: [f64; 3],
    /// Fraction of agents whose command is at the speed limit.
    pub saturated: f64,
    /// W, if defined.
    pub lyapunov: Option<f64>,
}

/// Smallest, median (the upper one for an even count) and largest of
/// `v`, reordering it; NaN for an empty slice. O(len).
fn spread(v: &mut [f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    [lo, *m, hi]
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
    moving: Option<MovingBounds>,
    /// The half-edge (CSR index) from each plotted edge's first agent to its second.
    edge_half: Vec<usize>,
    standoffs: Vec<f64>,
    max_speed2: f64,
    scratch: Vec<f64>,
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
            moving: MovingBounds::of(scenario),
            edge_half: {
                let f = &scenario.formation;
                f.edges()
                    .iter()
                    .take(PLOT_EDGES)
                    .map(|e| {
                        let slot = f.neighbour_ids(e.a).iter().position(|j| j as usize == e.b);
                        f.offset(e.a) + slot.expect("an edge's second agent is a neighbour of its first")
                    })
                    .collect()
            },
            standoffs: scenario.formation.standoffs().to_vec(),
            max_speed2: (scenario.control.max_speed * (1.0 - 1e-12)).powi(2),
            scratch: Vec::with_capacity(scenario.formation.len().max(scenario.formation.edges().len())),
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
        if let Some(m) = &mut self.moving {
            m.refresh(f.t, &mut self.bounds);
        }
        let na = f.positions.len().min(PLOT_AGENTS);
        let ne = f.edge_count().min(PLOT_EDGES);
        let min_margin = f
            .edge_distances()
            .zip(&self.bounds)
            .map(|(d, b)| b.margin_at(d))
            .fold(f64::INFINITY, f64::min);
        let s = &mut self.scratch;
        s.clear();
        s.extend(f.edge_distances().zip(&self.bounds).map(|(d, b)| b.margin_at(d)));
        let margin = spread(s);
        s.clear();
        s.extend(f.target_distances().zip(&self.standoffs).map(|(d, &r)| d - r));
        let standoff_error = spread(s);
        s.clear();
        s.extend(f.commands.iter().map(|u| u.norm()));
        let speed = spread(s);
        let at_limit = f
            .commands
            .iter()
            .filter(|u| u.norm_squared() >= self.max_speed2)
            .count();
        let point = TracePoint {
            t: f.t,
            target: f.target_position,
            target_velocity: f.target_velocity,
            positions: f.positions[..na].to_vec(),
            commands: f.commands[..na].to_vec(),
            target_distances: f.target_distances().take(na).collect(),
            edge_distances: f.edge_distances().take(ne).collect(),
            measured_edges: match &f.measured {
                Some(m) => self.edge_half[..ne]
                    .iter()
                    .map(|&h| m.neighbour_distances[h])
                    .collect(),
                None => Vec::new(),
            },
            min_margin,
            margin,
            standoff_error,
            speed,
            saturated: at_limit as f64 / f.commands.len().max(1) as f64,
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
    /// With formation changes: the bounds in force at the end.
    #[serde(skip_serializing_if = "Option::is_none")]
    bounds_at_end: Option<BoundsSummary>,
}

#[derive(Serialize)]
struct BoundsSummary {
    desired: f64,
    lower: f64,
    upper: f64,
}

#[derive(Serialize)]
struct ChangeSummary<'a> {
    at: f64,
    duration: f64,
    /// The edges that change; `null` for every edge.
    edges: Option<Vec<[&'a str; 2]>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    desired: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lower: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    upper: Option<f64>,
}

#[derive(Serialize)]
struct AgentSummary<'a> {
    id: &'a str,
    standoff: f64,
    final_position: [f64; 2],
    final_standoff_error: f64,
    max_control_norm: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    command_chatter: Option<f64>,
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
    safe: bool,
    filter: Option<FilterSummary>,
    schedule: Option<ScheduleSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    standoff_barrier: Option<StandoffSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    virtual_agent: Option<VirtualSummary>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    obstacles: Vec<ObstacleSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    obstacle_margin: Option<f64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    formation_changes: Vec<ChangeSummary<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    command_chatter: Option<f64>,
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
struct ObstacleSummary {
    center: [f64; 2],
    radius: f64,
    keep_out: f64,
    influence: f64,
    gain: f64,
}

#[derive(Serialize)]
struct StandoffSummary {
    margin: f64,
    gain: f64,
}

#[derive(Serialize)]
struct VirtualSummary {
    gain: f64,
    start: [f64; 2],
    final_distance_to_target: f64,
}

#[derive(Serialize)]
struct ScheduleSummary {
    target_share: Option<f64>,
    formation_gain_far: f64,
    far_distance: f64,
}

#[derive(Serialize)]
struct FilterSummary {
    alpha: f64,
    velocity_alpha: f64,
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
        .enumerate()
        .map(|(i, (e, s))| EdgeSummary {
            between: scenario.edge_ids(&e),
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
            bounds_at_end: scenario.reshape.as_ref().map(|r| {
                let b = r.entry_at(scenario.formation.edge_bound_ids()[i] as usize, scenario.duration);
                BoundsSummary {
                    desired: b.desired,
                    lower: b.lower,
                    upper: b.upper,
                }
            }),
        })
        .collect();
    let agents = scenario
        .agent_ids
        .iter()
        .take(if lists { usize::MAX } else { 0 })
        .zip(m.agents())
        .zip(scenario.formation.standoffs())
        .enumerate()
        .map(|(k, ((id, a), &r))| AgentSummary {
            id,
            standoff: r,
            final_position: [a.final_position[0], a.final_position[1]],
            final_standoff_error: a.final_standoff_error,
            max_control_norm: a.max_command_norm,
            command_chatter: report.command_chatter.get(k).copied(),
        })
        .collect();
    let (mode, rate) = match scenario.timing {
        Timing::Sampled { rate } => ("sampled", Some(rate)),
        Timing::Continuous { .. } => ("continuous", None),
    };
    let s = Summary {
        scenario: &scenario.name,
        law: scenario.law.as_str(),
        safe: scenario.control.safe.is_some(),
        filter: scenario.filter.map(|f| FilterSummary {
            alpha: f.alpha(),
            velocity_alpha: f.velocity_alpha(),
        }),
        command_chatter: report.formation_chatter(),
        obstacles: scenario
            .obstacles
            .iter()
            .zip(&scenario.obstacle_radii)
            .map(|(o, &radius)| ObstacleSummary {
                center: [o.center[0], o.center[1]],
                radius,
                keep_out: o.obstacle.keep_out,
                influence: o.obstacle.influence,
                gain: o.obstacle.gain,
            })
            .collect(),
        obstacle_margin: report.obstacle_margin,
        formation_changes: scenario
            .reshape
            .iter()
            .flat_map(|r| r.changes())
            .map(|c| ChangeSummary {
                at: c.start,
                duration: c.duration,
                edges: (!c.edges.is_empty()).then(|| {
                    c.edges
                        .iter()
                        .map(|&e| scenario.edge_ids(&scenario.formation.edge(e)))
                        .collect()
                }),
                desired: c.desired,
                lower: c.lower,
                upper: c.upper,
            })
            .collect(),
        standoff_barrier: scenario.control.standoff.map(|b| StandoffSummary {
            margin: b.margin,
            gain: b.gain,
        }),
        virtual_agent: scenario.virtual_agent.map(|(start, gain)| VirtualSummary {
            gain,
            start: [start[0], start[1]],
            final_distance_to_target: scenario
                .tracked(&scenario.target)
                .distance_to_target(crate::app::simulated_time(scenario)),
        }),
        schedule: {
            let g = scenario.control.schedule;
            (!g.is_identity()).then_some(ScheduleSummary {
                target_share: g.target_share,
                formation_gain_far: g.formation_factor * scenario.control.formation_gain,
                far_distance: g.far,
            })
        },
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_gives_smallest_median_and_largest() {
        assert_eq!(spread(&mut [3.0, -1.0, 2.0, 7.0, 0.5]), [-1.0, 2.0, 7.0]);
        assert_eq!(spread(&mut [4.0, 1.0]), [1.0, 4.0, 4.0]);
        assert!(spread(&mut []).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn column_ids_are_plain_for_plain_ids_and_escaped_otherwise() {
        assert_eq!(column_id("A12.b"), "A12.b");
        assert_eq!(column_id("C_x"), "C%5Fx");
        assert_eq!(column_id("d_A-C"), "d%5FA%2DC");
        assert_eq!(column_id("%"), "%25");
        assert_eq!(column_id("é"), "%C3%A9");
    }
}
