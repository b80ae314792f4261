//! `cordon sweep`: many runs of one scenario in parallel, over noise seeds
//! and a grid of parameter values.
//!
//! Run `index = point · runs + i` uses grid point `point` (the first `--vary`
//! key varies slowest) and seed `noise.seed + i`. Every grid point is
//! validated before anything runs. Runs are spread over the cores with
//! rayon; each run is deterministic, and rows are written in index order, so
//! the files do not depend on the thread count. Ctrl-C (or SIGTERM, SIGHUP)
//! while the runs go stops them, the running ones too; the rows finished so
//! far are written and marked interrupted. A run whose state becomes
//! non-finite is a row of its own, marked with its error; the others stand.

use std::fmt::Write as _;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;

use crate::app::{read_source, AppError};
use crate::interrupt;
use crate::plot;
use crate::runner;
use crate::scenario::{parse_value, LawKind, Overrides, Scenario};
use crate::staging::{check_out_dir, Staging, SWEEP_FILES};
use cordon_core::metrics::Frame;
use cordon_core::sim::{RecordError, Recorder, SimError, Timing};
use cordon_core::target::{Direction, Tabulated, Target};
use std::collections::HashMap;

/// Most runs one sweep may plan (a row of results each).
pub const MAX_RUNS: usize = 10_000_000;

/// Options of `cordon sweep`.
pub struct SweepArgs {
    /// Scenario file or preset.
    pub scenario: String,
    /// Output directory.
    pub out: PathBuf,
    /// Seeds per grid point.
    pub runs: usize,
    /// Law override.
    pub law: Option<LawKind>,
    /// `KEY=V1,V2,...` specifications.
    pub vary: Vec<String>,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Print nothing on standard output.
    pub quiet: bool,
    /// The scenario's text and name, when it comes as text rather than a
    /// file or preset name (`scenario` is then unused).
    pub text: Option<(String, String)>,
    /// Run only this slice of the run indices and write a shard.
    pub shard: Option<Shard>,
    /// `--safe`: every grid point with `control.safe = true`.
    pub safe: bool,
}

/// One `--vary` key and its values (as TOML value text).
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted scenario key.
    pub key: String,
    /// Values in the order given.
    pub values: Vec<String>,
}

/// Splits `KEY=V1,V2,...`; commas inside brackets or quotes belong to a value.
pub fn parse_vary(spec: &str) -> Result<Axis, String> {
    let (key, rest) = spec
        .split_once('=')
        .ok_or_else(|| format!("--vary {spec}: expected KEY=V1,V2,..."))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("--vary {spec}: the key is empty"));
    }
    let mut values = Vec::new();
    let (mut depth, mut quoted, mut cur) = (0i32, false, String::new());
    for ch in rest.chars() {
        match ch {
            '"' => quoted = !quoted,
            '[' | '{' if !quoted => depth += 1,
            ']' | '}' if !quoted => depth -= 1,
            ',' if depth == 0 && !quoted => {
                values.push(std::mem::take(&mut cur).trim().to_string());
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    values.push(cur.trim().to_string());
    if values.iter().any(|v| v.is_empty()) {
        return Err(format!("--vary {spec}: a value is empty"));
    }
    Ok(Axis {
        key: key.to_string(),
        values,
    })
}

/// One finished run.
#[derive(Clone, Debug)]
pub struct Row {
    /// Run index.
    pub index: usize,
    /// Grid point.
    pub point: usize,
    /// Noise seed used.
    pub seed: u64,
    /// Any edge reached a bound.
    pub bounds_violated: bool,
    /// Every triangle kept its orientation and no new edge crossing.
    pub cyclic_order_preserved: bool,
    /// First time the order changed (s).
    pub order_changed_at: Option<f64>,
    /// Closest approach of two agents: their indices, distance (m), time (s).
    pub closest: Option<([usize; 2], f64, f64)>,
    /// Closest approach to the target: agent index, distance (m), time (s).
    pub closest_to_target: Option<(usize, f64, f64)>,
    /// The closest approach came within `collision_radius`.
    pub collision: Option<bool>,
    /// Index of the edge that came closest to a bound.
    pub min_margin_edge: Option<usize>,
    /// Peak applied command (m/s).
    pub max_control_norm: f64,
    /// Smallest signed distance to a bound over the run (m).
    pub min_margin: f64,
    /// The edge that came closest to a bound, by its agents' ids
    /// (`A1-A2`); empty without edges.
    pub closest_edge: String,
    /// Largest |final standoff error| (m).
    pub max_final_standoff_error: f64,
    /// Total time outside bounds summed over edges (s).
    pub time_outside: f64,
    /// The formation's command chatter (m/s, see
    /// [`cordon_core::sim::Report::command_chatter`]); NaN in continuous time.
    pub command_chatter: f64,
    /// Least distance of any agent from any obstacle's keep-out disc (m);
    /// NaN without obstacles.
    pub obstacle_margin: f64,
    /// Simulation time of this run (s).
    pub wall_seconds: f64,
    /// Why the run failed (its metrics are then NaN), if it did.
    pub error: Option<String>,
}

#[derive(Clone, Serialize)]
struct PointSummary {
    values: Vec<serde_json::Value>,
    runs: usize,
    bounds_violated_runs: usize,
    violation_rate: f64,
    /// Wilson score interval of the violation rate at 95 % confidence.
    violation_rate_ci95: [f64; 2],
    /// Mean over the runs of the time some edge spent outside its bounds (s).
    mean_time_outside: f64,
    /// Mean over the runs of the formation's command chatter (m/s); null
    /// in continuous time.
    mean_command_chatter: f64,
    /// The least obstacle margin of any run (m); left out without obstacles.
    #[serde(skip_serializing_if = "Option::is_none")]
    worst_obstacle_margin: Option<f64>,
    order_changed_rate: f64,
    worst_margin: f64,
    median_margin: f64,
    mean_max_final_standoff_error: f64,
}

#[derive(Serialize)]
struct FailedJson {
    index: usize,
    seed: u64,
    values: Vec<serde_json::Value>,
    error: String,
}

#[derive(Serialize)]
struct AxisJson<'a> {
    key: &'a str,
    values: Vec<serde_json::Value>,
}

#[derive(Serialize)]
struct SweepJson<'a> {
    runs: usize,
    wall_seconds: f64,
    bounds_violated_runs: usize,
    order_changed_runs: usize,
    scenario: &'a str,
    law: &'a str,
    safe: bool,
    planned_runs: usize,
    runs_per_point: usize,
    threads: usize,
    interrupted: bool,
    seconds_per_run: f64,
    vary: Vec<AxisJson<'a>>,
    /// Merged from this many shards (`cordon merge`): `wall_seconds` is
    /// then their sum and `threads` the most any of them used.
    #[serde(skip_serializing_if = "Option::is_none")]
    shards: Option<usize>,
    points: Vec<PointSummary>,
    failed_runs: Vec<FailedJson>,
}

/// A `--vary` value as JSON of its TOML type (a number, boolean, string or
/// array), as the scenario reads it.
fn typed_value(text: &str) -> serde_json::Value {
    crate::scenario::parse_value(text)
        .ok()
        .and_then(|v| serde_json::to_value(v).ok())
        .unwrap_or_else(|| serde_json::Value::String(text.to_string()))
}

fn grid(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut points = vec![Vec::new()];
    for a in axes {
        let mut next = Vec::with_capacity(points.len() * a.values.len());
        for p in &points {
            for i in 0..a.values.len() {
                let mut q = p.clone();
                q.push(i);
                next.push(q);
            }
        }
        points = next;
    }
    points
}

/// Bytes of target tables one sweep may hold.
const MAX_TABLE_BYTES: usize = 256 << 20;

/// The circling target, rate and step count of a sampled run, as bits.
type TableKey = ([u64; 5], bool, u64, usize);

fn table_key(sc: &Scenario) -> Option<TableKey> {
    let (Timing::Sampled { rate }, Some(steps)) = (sc.timing, sc.steps()) else {
        return None;
    };
    match sc.target {
        Target::Circle {
            center,
            radius,
            speed,
            phase,
            direction,
        } => Some((
            [center[0], center[1], radius, speed, phase].map(f64::to_bits),
            direction == Direction::Ccw,
            rate.to_bits(),
            steps,
        )),
        // Fixed and straight-line targets take a few multiply-adds, less
        // than a lookup.
        _ => None,
    }
}

/// One table of the target's states per circling trajectory (target, rate
/// and step count) that more than one run of the sweep follows, shared by
/// those runs: a circle costs a sine, a cosine and a division per step.
/// Tables stop being made past `budget` bytes; the other points evaluate
/// the target as they go, with the same bits.
fn target_tables(
    scenarios: &[(Option<TableKey>, Target<2>)],
    runs: usize,
    budget: usize,
) -> Vec<Option<Tabulated<2, Target<2>>>> {
    let keys: Vec<Option<TableKey>> = scenarios.iter().map(|p| p.0).collect();
    let mut uses: HashMap<TableKey, usize> = HashMap::new();
    for k in keys.iter().flatten() {
        *uses.entry(*k).or_default() += runs;
    }
    let mut made: HashMap<TableKey, Tabulated<2, Target<2>>> = HashMap::new();
    let mut bytes = 0usize;
    scenarios
        .iter()
        .zip(&keys)
        .map(|((_, target), key)| {
            let key = (*key)?;
            if let Some(t) = made.get(&key) {
                return Some(t.clone());
            }
            let (rate, steps) = (f64::from_bits(key.2), key.3);
            let size = steps
                .checked_add(1)?
                .checked_mul(4 * std::mem::size_of::<f64>())?;
            let total = bytes.checked_add(size)?;
            if uses[&key] < 2 || total > budget {
                return None;
            }
            bytes = total;
            let t = Tabulated::new(*target, rate, steps);
            made.insert(key, t.clone());
            Some(t)
        })
        .collect()
}

/// What a sweep needs of a grid point to plan its target tables.
fn plan(sc: &Scenario) -> (Option<TableKey>, Target<2>) {
    (table_key(sc), sc.target)
}

/// Stops a run once `stop` is set (polled every [`poll_every`] steps).
struct Poll<'a>(&'a AtomicBool);

#[derive(Debug, thiserror::Error)]
#[error("interrupted")]
struct Interrupted;

impl Recorder<2> for Poll<'_> {
    fn record(&mut self, _: &Frame<'_, 2>) -> Result<(), RecordError> {
        if self.0.load(Ordering::Relaxed) {
            return Err(RecordError(Box::new(Interrupted)));
        }
        Ok(())
    }
}

/// Steps between two polls of the stop flag: about 5 · 10^4 agent-steps, so a
/// poll (one evaluation of the distances, O(N + E)) costs under 1.6 % of
/// a step's work however large the formation.
fn poll_every(sc: &Scenario) -> usize {
    (50_000 / sc.formation.len().max(1)).max(64)
}

/// Runs seed `i` of grid point `point`; `None` when `stop` ended it first.
fn run_one(
    sc: &Scenario,
    table: Option<&Tabulated<2, Target<2>>>,
    point: usize,
    i: usize,
    runs: usize,
    stop: &AtomicBool,
) -> Option<Row> {
    let mut sc = sc.clone();
    let base = sc.noise.map_or(0, |n| n.seed);
    let seed = base.wrapping_add(i as u64);
    if let Some(n) = sc.noise.as_mut() {
        n.seed = seed;
    }
    sc.output.every = poll_every(&sc);
    let mut poll = Poll(stop);
    let result = match table {
        Some(t) => runner::simulate_once(&sc, t, &mut poll),
        None => runner::simulate_once(&sc, &sc.target, &mut poll),
    };
    let mut row = Row {
        index: point * runs + i,
        point,
        seed,
        bounds_violated: false,
        cyclic_order_preserved: false,
        max_control_norm: f64::NAN,
        order_changed_at: None,
        closest: None,
        closest_to_target: None,
        collision: None,
        min_margin_edge: None,
        min_margin: f64::NAN,
        closest_edge: String::new(),
        max_final_standoff_error: f64::NAN,
        time_outside: f64::NAN,
        command_chatter: f64::NAN,
        obstacle_margin: f64::NAN,
        wall_seconds: f64::NAN,
        error: None,
    };
    let report = match result {
        Ok(r) => r,
        Err(SimError::Record(_)) if stop.load(Ordering::Relaxed) => return None,
        Err(e) => {
            row.error = Some(e.to_string());
            return Some(row);
        }
    };
    let m = &report.metrics;
    row.bounds_violated = m.bounds_violated();
    row.cyclic_order_preserved = m.cyclic_order_preserved();
    row.order_changed_at = m.order_changed_at();
    row.closest = m.closest_approach().map(|c| (c.agents, c.distance, c.time));
    row.closest_to_target = m.closest_to_target().map(|c| (c.agent, c.distance, c.time));
    row.collision = sc.collided(m);
    row.max_control_norm = m.max_command_norm();
    row.min_margin = m.min_margin().unwrap_or(f64::INFINITY);
    row.max_final_standoff_error = m.max_final_standoff_error();
    let edges = m.edges();
    row.time_outside = edges.iter().map(|e| e.time_outside).fold(0.0, |a, b| a + b);
    row.command_chatter = report.formation_chatter().unwrap_or(f64::NAN);
    row.obstacle_margin = report.obstacle_margin.unwrap_or(f64::NAN);
    if let Some((k, _)) = edges
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.min_margin.total_cmp(&b.1.min_margin))
    {
        row.closest_edge = sc.edge_ids(&sc.formation.edge(k)).join("-");
        row.min_margin_edge = Some(k);
    }
    row.wall_seconds = report.wall_seconds;
    Some(row)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn num(v: f64) -> String {
    if v.is_finite() {
        let mut b = ryu::Buffer::new();
        b.format_finite(v).to_string()
    } else {
        String::new()
    }
}

/// Whether two `--vary` values are the same value (`0.01` and `1e-2`,
/// `1` and `1.0`), not just the same text.
fn same_value(a: &str, b: &str) -> bool {
    match (parse_value(a), parse_value(b)) {
        (Ok(x), Ok(y)) => match (as_number(&x), as_number(&y)) {
            (Some(p), Some(q)) => p == q,
            _ => x == y,
        },
        _ => a == b,
    }
}

fn as_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Bytes of validated grid points a sweep keeps for its runs; past this it
/// rebuilds each point's scenario as its runs come (same text, same bits).
const MAX_KEPT_BYTES: usize = 512 << 20;

/// Loads grid point `p`, without a time series (a sweep writes none).
fn load_point(args: &SweepArgs, src: &Source, axes: &[Axis], p: &[usize]) -> Result<Scenario, AppError> {
    let varied: Vec<(String, String)> = axes
        .iter()
        .zip(p)
        .map(|(a, &i)| (a.key.clone(), a.values[i].clone()))
        .collect();
    let mut set = vec![("output.timeseries".to_string(), "false".to_string())];
    set.extend(varied.iter().cloned());
    let o = Overrides {
        law: args.law,
        seed: None,
        set,
        safe: args.safe,
    };
    crate::scenario::load(&src.text, &src.name, &o).map_err(|e| match AppError::from(e) {
        AppError::Input(m) if !varied.is_empty() => {
            let at: Vec<String> = varied.iter().map(|(k, v)| format!("{k}={v}")).collect();
            AppError::Input(format!("{m} (at --vary point {})", at.join(" ")))
        }
        other => other,
    })
}

/// Loads and validates every grid point. The scenarios are kept while
/// their formations fit in `budget` bytes (`None` past it: each point is
/// then rebuilt as its runs come); the plans (target tables) and the first
/// scenario are kept always.
#[allow(clippy::type_complexity)]
fn validate_points(
    args: &SweepArgs,
    src: &Source,
    axes: &[Axis],
    points: &[Vec<usize>],
    budget: usize,
) -> Result<
    (
        Option<Vec<Scenario>>,
        Vec<(Option<TableKey>, Target<2>)>,
        Scenario,
    ),
    AppError,
> {
    let mut kept: Option<Vec<Scenario>> = Some(Vec::new());
    let mut plans = Vec::with_capacity(points.len());
    let mut bytes = 0usize;
    let mut first: Option<Scenario> = None;
    for p in points {
        if interrupt::stopped() {
            interrupt::abandon();
        }
        let sc = load_point(args, src, axes, p)?;
        plans.push(plan(&sc));
        bytes = bytes.saturating_add(sc.formation.memory_bytes() + 64 * sc.formation.len());
        if first.is_none() {
            first = Some(sc.clone());
        }
        if bytes > budget {
            kept = None;
        }
        if let Some(k) = kept.as_mut() {
            k.push(sc);
        }
    }
    let first = first.ok_or_else(|| AppError::Input("the sweep has no grid point".into()))?;
    Ok((kept, plans, first))
}

/// Runs every planned run in `range` (`index = point · runs + i`) on the
/// current rayon pool, in index order; `None` for the runs `stop` ended or
/// kept from starting, `Err` where a point could not be rebuilt.
#[allow(clippy::too_many_arguments)]
fn run_all(
    args: &SweepArgs,
    src: &Source,
    axes: &[Axis],
    points: &[Vec<usize>],
    kept: Option<&[Scenario]>,
    tables: &[Option<Tabulated<2, Target<2>>>],
    range: Range<usize>,
    stop: &AtomicBool,
    done: &(dyn Fn() + Sync),
) -> Vec<Option<Result<Row, String>>> {
    let runs = args.runs;
    range
        .into_par_iter()
        .map_init(
            || None::<(usize, Scenario)>,
            |cache, index| {
                if stop.load(Ordering::Relaxed) {
                    return None;
                }
                let (point, i) = (index / runs, index % runs);
                let sc = match kept {
                    Some(k) => &k[point],
                    None => {
                        if cache.as_ref().map(|c| c.0) != Some(point) {
                            match load_point(args, src, axes, &points[point]) {
                                Ok(sc) => *cache = Some((point, sc)),
                                Err(e) => return Some(Err(e.to_string())),
                            }
                        }
                        &cache.as_ref()?.1
                    }
                };
                let r = run_one(sc, tables[point].as_ref(), point, i, runs, stop)?;
                done();
                Some(Ok(r))
            },
        )
        .collect()
}

/// `--shard I/N`: the I-th (from 1) of N disjoint, contiguous slices of a
/// sweep's run indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Shard {
    /// Which slice, 1..=count.
    pub index: usize,
    /// How many slices.
    pub count: usize,
}

/// Most shards one sweep may be cut into.
pub const MAX_SHARDS: usize = 1_000_000;

impl Shard {
    /// Parses `I/N` (1 ≤ I ≤ N ≤ [`MAX_SHARDS`]).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = |why: &str| format!("--shard {text}: {why}");
        let (i, n) = text
            .split_once('/')
            .ok_or_else(|| bad("expected I/N, the I-th of N shards (I from 1)"))?;
        let num = |s: &str, what: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| bad(&format!("{what} is not a whole number")))
        };
        let (index, count) = (num(i, "I")?, num(n, "N")?);
        if count == 0 || count > MAX_SHARDS {
            return Err(bad(&format!("N must be in 1..={MAX_SHARDS}")));
        }
        if index == 0 || index > count {
            return Err(bad(&format!("I must be in 1..={count} (shards count from 1)")));
        }
        Ok(Shard { index, count })
    }

    /// The run indices of this shard among `planned`: `[(I−1)·P/N, I·P/N)`.
    pub fn range(&self, planned: usize) -> Range<usize> {
        let at = |k: usize| (k as u128 * planned as u128 / self.count as u128) as usize;
        at(self.index - 1)..at(self.index)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The scenario text a sweep loads every grid point from, read once.
struct Source {
    text: String,
    name: String,
}

/// A sweep's identity: FNV-1a (64 bits) of the scenario text, the law
/// override, the runs per point and the `--vary` axes, as hexadecimal. Two
/// shards merge only when theirs agree.
fn fingerprint(src: &Source, args: &SweepArgs, axes: &[Axis]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // A separator no UTF-8 text holds.
        h ^= 0xff;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    eat(src.text.as_bytes());
    eat(args.law.map_or("", |l| l.as_str()).as_bytes());
    eat(args.runs.to_string().as_bytes());
    if args.safe {
        eat(b"--safe");
    }
    for a in axes {
        eat(a.key.as_bytes());
        for v in &a.values {
            eat(v.as_bytes());
        }
    }
    format!("{h:016x}")
}

/// What identifies a sweep and its grid, written into every shard.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct SweepMeta {
    /// The scenario's name.
    pub scenario: String,
    /// The law of the first grid point.
    pub law: String,
    /// Runs of the whole sweep.
    pub planned_runs: usize,
    /// Seeds per grid point.
    pub runs_per_point: usize,
    /// The `--vary` axes: keys and values as given.
    pub vary: Vec<AxisMeta>,
    /// See [`fingerprint`].
    pub fingerprint: String,
    /// Whether the first grid point runs the safe mode (`control.safe`).
    #[serde(default)]
    pub safe: bool,
}

impl SweepMeta {
    /// The `--vary` axes.
    pub fn axes(&self) -> Vec<Axis> {
        self.vary
            .iter()
            .map(|a| Axis {
                key: a.key.clone(),
                values: a.values.clone(),
            })
            .collect()
    }
}

/// A `--vary` axis in `shard.json`.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct AxisMeta {
    /// Dotted scenario key.
    pub key: String,
    /// Values as given (TOML value text).
    pub values: Vec<String>,
}

/// One row of `runs.csv` as written, and what `sweep.json` counts of it.
#[derive(Clone, Debug)]
pub struct Record {
    /// Run index.
    pub index: usize,
    /// Noise seed.
    pub seed: u64,
    /// Grid point (`index / runs_per_point`).
    pub point: usize,
    /// Any edge reached a bound.
    pub bounds_violated: bool,
    /// The cyclic order held.
    pub cyclic_order_preserved: bool,
    /// Smallest margin (m).
    pub min_margin: f64,
    /// Largest |final standoff error| (m).
    pub max_final_standoff_error: f64,
    /// Time some edge spent outside its bounds, summed over the edges (s).
    pub time_outside: f64,
    /// The formation's command chatter (m/s; NaN in continuous time).
    pub command_chatter: f64,
    /// Least obstacle margin (m; NaN without obstacles).
    pub obstacle_margin: f64,
    /// The run's error, if it failed.
    pub error: Option<String>,
    /// The fields of its `runs.csv` row, in header order.
    pub fields: Vec<String>,
}

/// The rows of a sweep or of a slice of one, as `runs.csv` has them.
#[derive(Clone, Debug)]
pub struct SweepTable {
    /// Identity and grid.
    pub meta: SweepMeta,
    /// The header of `runs.csv`.
    pub header: Vec<String>,
    /// Rows in index order.
    pub records: Vec<Record>,
    /// The run indices this table was to cover.
    pub range: Range<usize>,
    /// The shard it is, if it is one.
    pub shard: Option<Shard>,
    /// Seconds spent simulating (summed over shards when merged).
    pub wall_seconds: f64,
    /// Worker threads (the most any shard used when merged).
    pub threads: usize,
    /// Whether a signal stopped it before every run finished.
    pub interrupted: bool,
    /// How many shards it was merged from, if it was.
    pub merged_shards: Option<usize>,
}

/// Columns of `runs.csv` after the varied keys.
const RESULT_COLUMNS: [&str; 20] = [
    "bounds_violated",
    "cyclic_order_preserved",
    "max_control_norm",
    "min_margin",
    "closest_edge",
    "max_final_standoff_error",
    "time_outside",
    "order_changed_at",
    "closest_approach",
    "closest_agent_a",
    "closest_agent_b",
    "closest_approach_time",
    "closest_to_target",
    "closest_to_target_agent",
    "closest_to_target_time",
    "collision",
    "command_chatter",
    "obstacle_margin",
    "error",
    "wall_seconds",
];

fn header_of(axes: &[Axis]) -> Vec<String> {
    let mut header: Vec<String> = vec!["index".into(), "seed".into()];
    header.extend(axes.iter().map(|a| a.key.clone()));
    header.extend(RESULT_COLUMNS.map(String::from));
    header
}

/// `row` as a `runs.csv` record (agent ids from `sc`, the first grid point:
/// a `--vary` key that changes the agents would change them; an index then
/// stands in).
fn record_of(r: &Row, sc: &Scenario, axes: &[Axis], points: &[Vec<usize>]) -> Record {
    let mut rec = vec![r.index.to_string(), r.seed.to_string()];
    rec.extend(
        axes.iter()
            .zip(&points[r.point])
            .map(|(a, &i)| a.values[i].clone()),
    );
    let flag = |b: bool| {
        if r.error.is_some() {
            String::new()
        } else {
            b.to_string()
        }
    };
    rec.push(flag(r.bounds_violated));
    rec.push(flag(r.cyclic_order_preserved));
    rec.push(num(r.max_control_norm));
    rec.push(num(r.min_margin));
    rec.push(r.closest_edge.clone());
    rec.push(num(r.max_final_standoff_error));
    rec.push(num(r.time_outside));
    let opt = |v: Option<f64>| v.map_or(String::new(), num);
    rec.push(opt(r.order_changed_at));
    let id = |k: usize| sc.agent_ids.get(k).cloned().unwrap_or_else(|| format!("#{k}"));
    match r.closest {
        Some((ab, d, t)) => rec.extend([num(d), id(ab[0]), id(ab[1]), num(t)]),
        None => rec.extend([String::new(), String::new(), String::new(), String::new()]),
    }
    match r.closest_to_target {
        Some((k, d, t)) => rec.extend([num(d), id(k), num(t)]),
        None => rec.extend([String::new(), String::new(), String::new()]),
    }
    rec.push(r.collision.map_or(String::new(), |c| c.to_string()));
    rec.push(if r.command_chatter.is_nan() {
        String::new()
    } else {
        num(r.command_chatter)
    });
    rec.push(if r.obstacle_margin.is_nan() {
        String::new()
    } else {
        num(r.obstacle_margin)
    });
    rec.push(r.error.clone().unwrap_or_default());
    rec.push(num(r.wall_seconds));
    Record {
        index: r.index,
        seed: r.seed,
        point: r.point,
        bounds_violated: r.bounds_violated,
        cyclic_order_preserved: r.cyclic_order_preserved,
        min_margin: r.min_margin,
        max_final_standoff_error: r.max_final_standoff_error,
        time_outside: r.time_outside,
        command_chatter: r.command_chatter,
        obstacle_margin: r.obstacle_margin,
        error: r.error.clone(),
        fields: rec,
    }
}

fn parse_axes(args: &SweepArgs) -> Result<Vec<Axis>, AppError> {
    let mut axes = Vec::new();
    for spec in &args.vary {
        let a = parse_vary(spec).map_err(AppError::Input)?;
        if a.key == "law" && args.law.is_some() {
            return Err(AppError::Input(
                "give either --law or --vary law=..., not both".into(),
            ));
        }
        if axes.iter().any(|b: &Axis| b.key == a.key) {
            return Err(AppError::Input(format!(
                "--vary {}: the key is varied twice",
                a.key
            )));
        }
        for (i, v) in a.values.iter().enumerate() {
            if let Some(w) = a.values[..i].iter().find(|w| same_value(w, v)) {
                let same = if w == v {
                    String::new()
                } else {
                    format!(" (as {w})")
                };
                return Err(AppError::Input(format!(
                    "--vary {}: the value {v} is given twice{same}",
                    a.key
                )));
            }
        }
        axes.push(a);
    }
    Ok(axes)
}

/// Validates the sweep, runs its runs (the shard's, if it is one) and
/// returns their rows without writing anything. `before_runs` is called
/// once everything is validated, before the first run (it may refuse, as
/// an output directory that cannot be written does).
pub fn compute(
    args: &SweepArgs,
    before_runs: &mut dyn FnMut(&Scenario, usize) -> Result<(), AppError>,
) -> Result<SweepTable, AppError> {
    if args.runs == 0 {
        return Err(AppError::Input("--runs must be at least 1".into()));
    }
    let axes = parse_axes(args)?;
    let points = grid(&axes);
    let planned = points
        .len()
        .checked_mul(args.runs)
        .filter(|&p| p <= MAX_RUNS)
        .ok_or_else(|| {
            AppError::Input(format!(
                "--runs {} over {} grid points is more than {MAX_RUNS} runs; split the sweep",
                args.runs,
                points.len()
            ))
        })?;
    if let Some(t) = args.threads {
        if !(1..=1024).contains(&t) {
            return Err(AppError::Input(format!("--threads must be in 1..=1024, got {t}")));
        }
    }
    let range = args.shard.map_or(0..planned, |s| s.range(planned));
    let src = match &args.text {
        Some((text, name)) => Source {
            text: text.clone(),
            name: name.clone(),
        },
        None => {
            let (text, name) = read_source(&args.scenario)?;
            Source { text, name }
        }
    };
    // From here a signal stops the sweep: while it validates, nothing is
    // written; once it runs, the runs stop (the running ones at their next
    // poll) and the rows finished so far are written.
    interrupt::cooperative(true);
    // Validate every grid point before anything runs or is written.
    let (kept, plans, first) = validate_points(args, &src, &axes, &points, MAX_KEPT_BYTES)?;
    if interrupt::stopped() {
        interrupt::abandon();
    }
    if first.noise.is_none() && args.runs > 1 && !args.quiet {
        eprintln!("warning: the scenario has no [noise]: every seed gives the same run");
    }
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads).max(1);
    // Each worker holds a grid point's scenario and the copy its run steps.
    let f = &first.formation;
    let per_run =
        crate::limits::bytes_needed(f.len() as f64, f.edges().len() as f64, f.triangles().len() as f64);
    crate::limits::check_memory(per_run * (2 * threads + 1) as f64).map_err(|m| {
        AppError::Input(format!(
            "--threads {threads}: {m} ({threads} runs at once); use fewer threads"
        ))
    })?;
    before_runs(&first, threads)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| AppError::Failed(anyhow::anyhow!("cannot start {threads} threads: {e}")))?;

    let bar = indicatif::ProgressBar::with_draw_target(
        Some(range.len() as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {per_sec}  ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if args.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let start = Instant::now();
    let tables = target_tables(&plans, args.runs, MAX_TABLE_BYTES);
    let stop = interrupt::stop_flag();
    let results = pool.install(|| {
        run_all(
            args,
            &src,
            &axes,
            &points,
            kept.as_deref(),
            &tables,
            range.clone(),
            stop,
            &|| bar.inc(1),
        )
    });
    let wall_seconds = start.elapsed().as_secs_f64();
    // From here a signal abandons the sweep: its files are complete or absent.
    interrupt::cooperative(false);
    bar.finish_and_clear();
    drop(kept);
    let mut records = Vec::with_capacity(range.len());
    for r in results.into_iter().flatten() {
        let row = r.map_err(|e| AppError::Failed(anyhow::anyhow!("a grid point failed to load: {e}")))?;
        records.push(record_of(&row, &first, &axes, &points));
    }
    // A signal that came as the last runs finished still marks the sweep.
    let interrupted = records.len() < range.len() || interrupt::stopped();
    Ok(SweepTable {
        meta: SweepMeta {
            scenario: first.name.clone(),
            law: first.law.as_str().to_string(),
            planned_runs: planned,
            runs_per_point: args.runs,
            vary: axes
                .iter()
                .map(|a| AxisMeta {
                    key: a.key.clone(),
                    values: a.values.clone(),
                })
                .collect(),
            fingerprint: fingerprint(&src, args, &axes),
            safe: first.control.safe.is_some(),
        },
        header: header_of(&axes),
        records,
        range,
        shard: args.shard,
        wall_seconds,
        threads,
        interrupted,
        merged_shards: None,
    })
}

/// Validates the sweep as [`compute`] does (arguments and every grid
/// point) and runs nothing.
pub fn validate(args: &SweepArgs) -> Result<(), AppError> {
    let mut valid = false;
    let r = compute(args, &mut |_, _| {
        valid = true;
        // Stops `compute` here, before its first run.
        Err(AppError::Input(String::new()))
    });
    match r {
        _ if valid => Ok(()),
        Err(e) => Err(e),
        Ok(_) => Ok(()),
    }
}

/// `cordon sweep`: `Ok(true)` when a signal stopped it (the rows finished
/// so far are written). With `--shard`, writes the shard (`runs.csv` and
/// `shard.json`) for `cordon merge`.
pub fn sweep(args: &SweepArgs) -> Result<bool, AppError> {
    let owned = if args.shard.is_some() {
        SHARD_FILES
    } else {
        SWEEP_FILES
    };
    let mut stage = None;
    let table = compute(args, &mut |_, _| {
        check_out_dir(&args.out, owned).map_err(AppError::Input)?;
        stage = Some(Staging::new(&args.out, owned)?);
        Ok(())
    })?;
    let mut stage = stage.ok_or_else(|| AppError::Failed(anyhow::anyhow!("the sweep did not start")))?;
    let interrupted = table.interrupted;
    if table.shard.is_some() {
        write_shard(&mut stage, &table)?;
        let written = stage.commit()?;
        if !args.quiet {
            let s = table.shard.map(|s| s.to_string()).unwrap_or_default();
            outln!(
                "{}: shard {s}, runs {}..{} ({} of {}) in {:.3} s on {} threads{}\n  wrote {}: {}",
                table.meta.scenario,
                table.range.start,
                table.range.end,
                table.records.len(),
                table.meta.planned_runs,
                table.wall_seconds,
                table.threads,
                if interrupted { ", INTERRUPTED" } else { "" },
                args.out.display(),
                names(&written)
            )?;
        }
        return Ok(interrupted);
    }
    let json = write_sweep(&mut stage, &table, args.quiet)?;
    let written = stage.commit()?;
    report(&table, &json, &args.out, &written, args.quiet)?;
    Ok(interrupted)
}

fn names(written: &[PathBuf]) -> String {
    let names: Vec<String> = written
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    names.join(", ")
}

/// The names a shard directory holds.
pub const SHARD_FILES: &[&str] = &["runs.csv", "shard.json"];

/// `shard.json`: which slice of which sweep a shard directory holds.
#[derive(Serialize, serde::Deserialize)]
struct ShardJson {
    format: String,
    shard: Shard,
    first_index: usize,
    end_index: usize,
    rows: usize,
    interrupted: bool,
    wall_seconds: f64,
    threads: usize,
    sweep: SweepMeta,
}

const SHARD_FORMAT: &str = "cordon-sweep-shard/1";

/// The `runs.csv` text of `table`.
pub fn runs_csv(table: &SweepTable) -> Result<Vec<u8>, AppError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&table.header).context("cannot write runs.csv")?;
    for r in &table.records {
        w.write_record(&r.fields).context("cannot write runs.csv")?;
    }
    w.into_inner()
        .map_err(|e| AppError::Failed(anyhow::anyhow!("cannot write runs.csv: {}", e.error())))
}

/// The `shard.json` text of a shard's `table`.
pub fn shard_json(table: &SweepTable) -> Result<String, AppError> {
    let shard = table
        .shard
        .ok_or_else(|| AppError::Failed(anyhow::anyhow!("not a shard")))?;
    let j = ShardJson {
        format: SHARD_FORMAT.into(),
        shard,
        first_index: table.range.start,
        end_index: table.range.end,
        rows: table.records.len(),
        interrupted: table.interrupted,
        wall_seconds: table.wall_seconds,
        threads: table.threads,
        sweep: table.meta.clone(),
    };
    let mut text = serde_json::to_string_pretty(&j).map_err(|e| AppError::Failed(e.into()))?;
    text.push('\n');
    Ok(text)
}

fn write_shard(stage: &mut Staging, table: &SweepTable) -> Result<(), AppError> {
    stage.write("runs.csv", &runs_csv(table)?)?;
    stage.write("shard.json", shard_json(table)?.as_bytes())?;
    Ok(())
}

/// One shard as read back: where it came from (for messages), its
/// `shard.json` and `runs.csv` texts.
pub struct ShardText {
    /// Where it was read from (a directory, a task).
    pub origin: String,
    /// `shard.json`.
    pub json: String,
    /// `runs.csv`.
    pub csv: String,
}

fn parse_bool(s: &str) -> bool {
    s == "true"
}

fn parse_num(s: &str) -> f64 {
    if s.is_empty() {
        f64::NAN
    } else {
        s.parse().unwrap_or(f64::NAN)
    }
}

/// Checks that `shards` are every slice of one sweep, once each, complete,
/// and joins their rows into the sweep's table (rows equal to the
/// unsharded sweep's, timings aside). Errors name the shard at fault.
pub fn merge_tables(shards: &[ShardText]) -> Result<SweepTable, AppError> {
    let bad = |m: String| AppError::Input(m);
    if shards.is_empty() {
        return Err(bad("merge: no shard given".into()));
    }
    let mut parsed: Vec<(usize, ShardJson)> = Vec::with_capacity(shards.len());
    for (k, s) in shards.iter().enumerate() {
        let j: ShardJson = serde_json::from_str(&s.json).map_err(|e| {
            bad(format!(
                "{}: shard.json is not a cordon sweep shard: {e}",
                s.origin
            ))
        })?;
        if j.format != SHARD_FORMAT {
            return Err(bad(format!(
                "{}: shard.json has format {:?}, this cordon reads {SHARD_FORMAT:?}",
                s.origin, j.format
            )));
        }
        parsed.push((k, j));
    }
    let (k0, j0) = &parsed[0];
    let o0 = &shards[*k0].origin;
    for (k, j) in &parsed[1..] {
        let o = &shards[*k].origin;
        if j.sweep.fingerprint != j0.sweep.fingerprint || j.sweep != j0.sweep {
            return Err(bad(format!(
                "{o} and {o0} are shards of different sweeps (scenario {:?} and {:?}, fingerprints {} and {})",
                j.sweep.scenario, j0.sweep.scenario, j.sweep.fingerprint, j0.sweep.fingerprint
            )));
        }
        if j.shard.count != j0.shard.count {
            return Err(bad(format!(
                "{o} is shard {} but {o0} is shard {}: one sweep is cut into one number of shards",
                j.shard, j0.shard
            )));
        }
    }
    let count = j0.shard.count;
    let planned = j0.sweep.planned_runs;
    let mut by_index: Vec<Option<usize>> = vec![None; count];
    for (k, j) in &parsed {
        let slot = &mut by_index[j.shard.index - 1];
        if let Some(other) = *slot {
            return Err(bad(format!(
                "shard {} is given twice: {} and {}",
                j.shard, shards[other].origin, shards[*k].origin
            )));
        }
        *slot = Some(*k);
        let want = j.shard.range(planned);
        if j.first_index != want.start || j.end_index != want.end {
            return Err(bad(format!(
                "{}: shard {} should hold runs {}..{}, it says {}..{}",
                shards[*k].origin, j.shard, want.start, want.end, j.first_index, j.end_index
            )));
        }
        if j.interrupted || j.rows != want.len() {
            return Err(bad(format!(
                "{}: shard {} is incomplete ({} of {} runs{}); run it again",
                shards[*k].origin,
                j.shard,
                j.rows,
                want.len(),
                if j.interrupted { ", interrupted" } else { "" }
            )));
        }
    }
    let missing: Vec<String> = by_index
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| format!("{}/{count}", i + 1))
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().take(10).map(String::as_str).collect();
        return Err(bad(format!(
            "{} of {count} shards missing: {}{}",
            missing.len(),
            shown.join(", "),
            if missing.len() > 10 { ", ..." } else { "" }
        )));
    }
    let axes = j0.sweep.axes();
    let header = header_of(&axes);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or(0);
    let (c_viol, c_cyc, c_margin, c_err, c_final) = (
        col("bounds_violated"),
        col("cyclic_order_preserved"),
        col("min_margin"),
        col("error"),
        col("max_final_standoff_error"),
    );
    let c_outside = col("time_outside");
    let c_chatter = col("command_chatter");
    let c_obstacle = col("obstacle_margin");
    let runs = j0.sweep.runs_per_point.max(1);
    let mut records = Vec::with_capacity(planned);
    let (mut wall, mut threads) = (0.0, 0);
    for k in by_index.into_iter().flatten() {
        let (s, j) = (&shards[k], &parsed.iter().find(|p| p.0 == k).expect("parsed").1);
        wall += j.wall_seconds;
        threads = threads.max(j.threads);
        let mut rd = csv::Reader::from_reader(s.csv.as_bytes());
        let got: Vec<String> = rd
            .headers()
            .map_err(|e| bad(format!("{}: runs.csv: {e}", s.origin)))?
            .iter()
            .map(String::from)
            .collect();
        if got != header {
            return Err(bad(format!(
                "{}: runs.csv has the columns {}, expected {}",
                s.origin,
                got.join(","),
                header.join(",")
            )));
        }
        let want = j.shard.range(planned);
        let mut next = want.start;
        for rec in rd.records() {
            let rec = rec.map_err(|e| bad(format!("{}: runs.csv: {e}", s.origin)))?;
            let fields: Vec<String> = rec.iter().map(String::from).collect();
            let index: usize = fields[0]
                .parse()
                .map_err(|_| bad(format!("{}: runs.csv: bad run index {:?}", s.origin, fields[0])))?;
            let seed: u64 = fields[1]
                .parse()
                .map_err(|_| bad(format!("{}: runs.csv: bad seed {:?}", s.origin, fields[1])))?;
            if index != next {
                return Err(bad(format!(
                    "{}: runs.csv: run {index} where run {next} should be (shard {})",
                    s.origin, j.shard
                )));
            }
            next += 1;
            let error = (!fields[c_err].is_empty()).then(|| fields[c_err].clone());
            records.push(Record {
                index,
                seed,
                point: index / runs,
                bounds_violated: parse_bool(&fields[c_viol]),
                cyclic_order_preserved: parse_bool(&fields[c_cyc]),
                min_margin: parse_num(&fields[c_margin]),
                max_final_standoff_error: parse_num(&fields[c_final]),
                time_outside: parse_num(&fields[c_outside]),
                command_chatter: parse_num(&fields[c_chatter]),
                obstacle_margin: parse_num(&fields[c_obstacle]),
                error,
                fields,
            });
        }
        if next != want.end {
            return Err(bad(format!(
                "{}: runs.csv holds runs {}..{next}, shard {} is runs {}..{}",
                s.origin, want.start, j.shard, want.start, want.end
            )));
        }
    }
    Ok(SweepTable {
        meta: j0.sweep.clone(),
        header,
        records,
        range: 0..planned,
        shard: None,
        wall_seconds: wall,
        threads,
        interrupted: false,
        merged_shards: Some(count),
    })
}

/// `cordon merge OUT SHARD_DIR...`: checks the shards and writes the
/// sweep's `runs.csv`, `sweep.json` and plots into `out`; on any error
/// nothing is written.
pub fn merge(out: &std::path::Path, dirs: &[PathBuf], quiet: bool) -> Result<(), AppError> {
    let mut shards = Vec::with_capacity(dirs.len());
    for d in dirs {
        let read = |name: &str| {
            std::fs::read_to_string(d.join(name)).map_err(|e| {
                AppError::Input(format!(
                    "{}: cannot read {name}: {e} (is it a shard directory of `cordon sweep --shard`?)",
                    d.display()
                ))
            })
        };
        shards.push(ShardText {
            origin: d.display().to_string(),
            json: read("shard.json")?,
            csv: read("runs.csv")?,
        });
    }
    let table = merge_tables(&shards)?;
    write_table(out, &table, quiet)
}

/// Writes a whole sweep's `table` (computed or merged) into `out` as
/// `cordon sweep` does: `runs.csv`, `sweep.json` and the plot, all or
/// nothing.
pub fn write_table(out: &std::path::Path, table: &SweepTable, quiet: bool) -> Result<(), AppError> {
    if table.shard.is_some() {
        return Err(AppError::Input(
            "a shard is written with its shard.json (cordon sweep --shard), not as a sweep".into(),
        ));
    }
    check_out_dir(out, SWEEP_FILES).map_err(AppError::Input)?;
    let mut stage = Staging::new(out, SWEEP_FILES)?;
    let json = write_sweep(&mut stage, table, quiet)?;
    let written = stage.commit()?;
    report(table, &json, out, &written, quiet)
}

/// Writes `runs.csv`, `sweep.json` and the plot of a whole sweep's table.
/// The Wilson score interval at 95 % confidence (z = 1.96) of a rate of
/// `k` in `n` trials; `[NaN, NaN]` without trials. Unlike `k/n ± 1.96 σ`
/// it stays inside [0, 1] and is not empty at `k = 0`: zero in 10,000 gives
/// an upper end of 3.8e-4.
pub fn wilson95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [f64::NAN, f64::NAN];
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_963_984_540_054);
    let p = k / n;
    let centre = p + z * z / (2.0 * n);
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    let scale = 1.0 + z * z / n;
    [
        ((centre - half) / scale).max(0.0),
        ((centre + half) / scale).min(1.0),
    ]
}

fn write_sweep(stage: &mut Staging, table: &SweepTable, quiet: bool) -> Result<SweepJsonOwned, AppError> {
    let axes = table.meta.axes();
    let points = grid(&axes);
    let runs = table.meta.runs_per_point;
    let typed_of = |point: usize| -> Vec<serde_json::Value> {
        axes.iter()
            .zip(&points[point])
            .map(|(a, &i)| typed_value(&a.values[i]))
            .collect()
    };
    stage.write("runs.csv", &runs_csv(table)?)?;
    let rows = &table.records;

    // Per-point summaries over the runs that finished without error, in
    // one pass over the rows.
    let mut by_point: Vec<Vec<&Record>> = vec![Vec::new(); points.len()];
    for r in rows.iter().filter(|r| r.error.is_none()) {
        by_point[r.point].push(r);
    }
    let mut summaries = Vec::with_capacity(points.len());
    for (pi, mine) in by_point.iter().enumerate() {
        let n = mine.len();
        let rate = |f: &dyn Fn(&Record) -> bool| {
            if n == 0 {
                f64::NAN
            } else {
                mine.iter().filter(|r| f(r)).count() as f64 / n as f64
            }
        };
        let mut margins: Vec<f64> = mine.iter().map(|r| r.min_margin).collect();
        let violated = mine.iter().filter(|r| r.bounds_violated).count();
        summaries.push(PointSummary {
            values: typed_of(pi),
            runs: n,
            bounds_violated_runs: violated,
            violation_rate: rate(&|r| r.bounds_violated),
            violation_rate_ci95: wilson95(violated, n),
            mean_time_outside: if n == 0 {
                f64::NAN
            } else {
                mine.iter().map(|r| r.time_outside).sum::<f64>() / n as f64
            },
            worst_obstacle_margin: mine
                .iter()
                .map(|r| r.obstacle_margin)
                .filter(|m| !m.is_nan())
                .reduce(f64::min),
            mean_command_chatter: if n == 0 {
                f64::NAN
            } else {
                mine.iter().map(|r| r.command_chatter).sum::<f64>() / n as f64
            },
            order_changed_rate: rate(&|r| !r.cyclic_order_preserved),
            worst_margin: margins.iter().copied().fold(f64::INFINITY, f64::min),
            median_margin: median(&mut margins),
            mean_max_final_standoff_error: if n == 0 {
                f64::NAN
            } else {
                mine.iter().map(|r| r.max_final_standoff_error).sum::<f64>() / n as f64
            },
        });
    }
    let ok = || rows.iter().filter(|r| r.error.is_none());
    let violated = ok().filter(|r| r.bounds_violated).count();
    let changed = ok().filter(|r| !r.cyclic_order_preserved).count();
    let failed: Vec<FailedJson> = rows
        .iter()
        .filter_map(|r| {
            Some(FailedJson {
                index: r.index,
                seed: r.seed,
                values: typed_of(r.point),
                error: r.error.clone()?,
            })
        })
        .collect();
    let json = SweepJson {
        runs: rows.len(),
        wall_seconds: table.wall_seconds,
        bounds_violated_runs: violated,
        order_changed_runs: changed,
        scenario: &table.meta.scenario,
        law: &table.meta.law,
        safe: table.meta.safe,
        planned_runs: table.meta.planned_runs,
        runs_per_point: runs,
        threads: table.threads,
        interrupted: table.interrupted,
        seconds_per_run: if rows.is_empty() {
            0.0
        } else {
            table.wall_seconds / rows.len() as f64
        },
        vary: axes
            .iter()
            .map(|a| AxisJson {
                key: &a.key,
                values: a.values.iter().map(|v| typed_value(v)).collect(),
            })
            .collect(),
        shards: table.merged_shards,
        points: summaries,
        failed_runs: failed,
    };
    let mut text = serde_json::to_string_pretty(&json).map_err(|e| AppError::Failed(e.into()))?;
    text.push('\n');
    stage.write("sweep.json", text.as_bytes())?;

    // Plots: a line plot for one key, a heat map for two.
    let rates: Vec<(f64, f64, f64)> = json
        .points
        .iter()
        .map(|p| (p.violation_rate, p.order_changed_rate, p.worst_margin))
        .collect();
    let medians: Vec<f64> = json.points.iter().map(|p| p.median_margin).collect();
    let counts: Vec<usize> = json.points.iter().map(|p| p.runs).collect();
    let name = &table.meta.scenario;
    match axes.len() {
        1 if !rows.is_empty() => {
            let (png, svg) = (stage.path("sweep.png"), stage.path("sweep.svg"));
            let line = plot::SweepLine {
                name,
                key: &axes[0].key,
                values: &axes[0].values,
                rates: &rates,
                medians: &medians,
                counts: &counts,
                runs,
            };
            plot::write_sweep_line(&png, Some(&svg), &line)?;
        }
        2 if !rows.is_empty() => {
            let (png, svg) = (stage.path("sweep-heatmap.png"), stage.path("sweep-heatmap.svg"));
            let grid = plot::SweepGrid {
                name,
                axes: (&axes[0], &axes[1]),
                rates: &rates,
                runs,
            };
            plot::write_sweep_heatmap(&png, Some(&svg), &grid)?;
        }
        n => {
            if !quiet && !rows.is_empty() {
                outln!(
                    "note: no sweep plot: it needs one --vary key (sweep.png) or two (sweep-heatmap.png), and {n} {} given",
                    if n == 1 { "was" } else { "were" }
                )?;
            }
        }
    }
    Ok(SweepJsonOwned {
        violated,
        changed,
        seconds_per_run: json.seconds_per_run,
        points: json.points.clone(),
        failed: json
            .failed_runs
            .iter()
            .map(|f| (f.index, f.seed, f.values.clone(), f.error.clone()))
            .collect(),
    })
}

/// What the report after a sweep prints of its `sweep.json`.
struct SweepJsonOwned {
    violated: usize,
    changed: usize,
    seconds_per_run: f64,
    points: Vec<PointSummary>,
    failed: Vec<(usize, u64, Vec<serde_json::Value>, String)>,
}

fn report(
    table: &SweepTable,
    json: &SweepJsonOwned,
    out: &std::path::Path,
    written: &[PathBuf],
    quiet: bool,
) -> Result<(), AppError> {
    let keys: Vec<&str> = table.meta.vary.iter().map(|a| a.key.as_str()).collect();
    for (index, seed, values, error) in json.failed.iter().take(5) {
        let at: Vec<String> = keys
            .iter()
            .zip(values)
            .map(|(k, v)| format!(" {k}={v}"))
            .collect();
        eprintln!(
            "warning: run {index} (seed {seed}{}) failed: {error}",
            at.join("")
        );
    }
    if json.failed.len() > 5 {
        eprintln!(
            "warning: {} runs failed in all; runs.csv marks each in its error column",
            json.failed.len()
        );
    }
    if quiet {
        return Ok(());
    }
    let rows = table.records.len();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} of {} runs in {:.3} s on {} threads ({:.3} ms per run){}",
        table.meta.scenario,
        rows,
        table.meta.planned_runs,
        table.wall_seconds,
        table.threads,
        1e3 * json.seconds_per_run,
        if table.interrupted { ", INTERRUPTED" } else { "" }
    );
    let _ = writeln!(
        s,
        "  bounds violated in {} runs, cyclic order changed in {} runs{}",
        json.violated,
        json.changed,
        if json.failed.is_empty() {
            String::new()
        } else {
            format!(", {} runs failed", json.failed.len())
        }
    );
    if !keys.is_empty() {
        for p in &json.points {
            let at: Vec<String> = keys
                .iter()
                .zip(&p.values)
                .map(|(k, v)| format!("{k}={v}"))
                .collect();
            let [lo, hi] = p.violation_rate_ci95;
            let _ = writeln!(
                s,
                "  {}: bounds violated in {} of {} runs (rate {:.4}, 95% CI {lo:.4} to {hi:.4}), \
                 order changed {:.3}, worst margin {:.4} m, mean final standoff error {:.4} m{}",
                at.join(" "),
                p.bounds_violated_runs,
                p.runs,
                p.violation_rate,
                p.order_changed_rate,
                p.worst_margin,
                p.mean_max_final_standoff_error,
                if p.mean_command_chatter.is_nan() {
                    String::new()
                } else {
                    format!(", command chatter {:.4} m/s", p.mean_command_chatter)
                } + &p
                    .worst_obstacle_margin
                    .map_or(String::new(), |m| format!(", worst obstacle margin {m:.4} m")),
            );
        }
    }
    let _ = writeln!(s, "  wrote {}: {}", out.display(), names(written));
    out!("{s}")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use cordon_core::target::TargetMotion;
    use cordon_core::Vec2;

    #[test]
    fn vary_values_split_on_top_level_commas_only() {
        let a = parse_vary("control.formation_gain=0.01,0.02, 0.04").unwrap();
        assert_eq!(a.key, "control.formation_gain");
        assert_eq!(a.values, vec!["0.01", "0.02", "0.04"]);
        let b = parse_vary("target.velocity=[0.2, 0.2],[0.5,0.0]").unwrap();
        assert_eq!(b.values, vec!["[0.2, 0.2]", "[0.5,0.0]"]);
        assert!(parse_vary("novalue").is_err());
        assert!(parse_vary("k=1,,2").is_err());
    }

    #[test]
    fn grid_varies_the_first_key_slowest() {
        let axes = [
            Axis {
                key: "a".into(),
                values: vec!["1".into(), "2".into()],
            },
            Axis {
                key: "b".into(),
                values: vec!["x".into(), "y".into(), "z".into()],
            },
        ];
        let g = grid(&axes);
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], vec![0, 0]);
        assert_eq!(g[1], vec![0, 1]);
        assert_eq!(g[3], vec![1, 0]);
    }

    fn preset(name: &str, set: &[(&str, &str)]) -> Scenario {
        let o = Overrides {
            law: None,
            seed: None,
            set: set.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
            safe: false,
        };
        crate::app::load(name, &o).unwrap()
    }

    /// A row without its wall time, as bits.
    fn row_bits(r: &Row) -> (usize, usize, u64, bool, bool, [u64; 4]) {
        let f = [
            r.max_control_norm,
            r.min_margin,
            r.max_final_standoff_error,
            r.time_outside,
        ];
        (
            r.index,
            r.point,
            r.seed,
            r.bounds_violated,
            r.cyclic_order_preserved,
            f.map(f64::to_bits),
        )
    }

    /// Three grid points of a 5 s paper-circle-noisy: as given, another
    /// formation gain (the same trajectory), another target speed (not).
    fn three_points() -> [Scenario; 3] {
        let base = ("duration", "5.0");
        [
            preset("paper-circle-noisy", &[base]),
            preset("paper-circle-noisy", &[base, ("control.formation_gain", "0.02")]),
            preset("paper-circle-noisy", &[base, ("target.speed", "0.5")]),
        ]
    }

    #[test]
    fn runs_on_a_target_table_give_the_rows_of_runs_without_one() {
        let [a, b, c] = three_points();
        let tables = target_tables(&[plan(&a), plan(&b), plan(&c)], 3, MAX_TABLE_BYTES);
        let go = AtomicBool::new(false);
        for (point, sc) in [&a, &b, &c].into_iter().enumerate() {
            let t = tables[point].as_ref().expect("a table");
            for i in 0..3 {
                let with = run_one(sc, Some(t), point, i, 3, &go).unwrap();
                let without = run_one(sc, None, point, i, 3, &go).unwrap();
                assert_eq!(row_bits(&with), row_bits(&without), "point {point}, seed {i}");
            }
        }
    }

    #[test]
    fn points_that_share_a_trajectory_share_one_table_within_the_budget() {
        let [a, b, c] = three_points();
        let t = target_tables(&[plan(&a), plan(&b), plan(&c)], 2, MAX_TABLE_BYTES);
        let (ta, tb, tc) = (
            t[0].as_ref().unwrap(),
            t[1].as_ref().unwrap(),
            t[2].as_ref().unwrap(),
        );
        assert!(ta.same_table(tb), "only the gain differs");
        assert!(!ta.same_table(tc), "the target's speed differs");
        assert_eq!(ta.bytes(), 501 * 32);
        // A budget of one table: the second trajectory goes without.
        let t = target_tables(&[plan(&a), plan(&c)], 2, 501 * 32);
        assert!(t[0].is_some() && t[1].is_none());
        // One run of each trajectory: nothing to share.
        let t = target_tables(&[plan(&a), plan(&c)], 1, MAX_TABLE_BYTES);
        assert!(t.iter().all(Option::is_none));
        // Straight-line and fixed targets are evaluated as they go.
        assert!(target_tables(&[plan(&preset("paper-straight", &[]))], 10, MAX_TABLE_BYTES)[0].is_none());
    }

    #[test]
    fn polling_for_a_stop_leaves_the_rows_of_an_unpolled_run() {
        for name in ["paper-circle-noisy", "paper-straight", "ring-large"] {
            let sc = preset(name, &[("duration", "0.5")]);
            let polled = run_one(&sc, None, 0, 1, 2, &AtomicBool::new(false)).unwrap();
            let mut plain = sc.clone();
            if let Some(n) = plain.noise.as_mut() {
                n.seed += 1;
            }
            let r = runner::simulate(&plain, &mut cordon_core::sim::NoRecorder).unwrap();
            let m = &r.metrics;
            assert_eq!(
                polled.min_margin.to_bits(),
                m.min_margin().unwrap().to_bits(),
                "{name}"
            );
            assert_eq!(
                polled.max_control_norm.to_bits(),
                m.max_command_norm().to_bits(),
                "{name}"
            );
            assert_eq!(
                polled.cyclic_order_preserved,
                m.cyclic_order_preserved(),
                "{name}"
            );
        }
    }

    #[test]
    fn a_set_stop_flag_ends_a_run_before_its_row() {
        let sc = preset("ring-large", &[]);
        assert!(run_one(&sc, None, 0, 0, 1, &AtomicBool::new(true)).is_none());
    }

    #[test]
    fn a_run_that_goes_non_finite_is_a_row_with_its_error() {
        let mut sc = preset("paper-straight", &[("duration", "1.0")]);
        sc.control.formation_gain = 1e308;
        sc.control.target_gain = 1e308;
        let row = run_one(&sc, None, 4, 2, 3, &AtomicBool::new(false)).unwrap();
        assert_eq!((row.index, row.seed), (14, 2));
        assert!(
            row.error.as_deref().unwrap_or("").contains("non-finite"),
            "{row:?}"
        );
        assert!(row.max_control_norm.is_nan());
    }

    #[test]
    fn vary_values_are_compared_as_values() {
        assert!(same_value("0.01", "1e-2"));
        assert!(same_value("1", "1.0"));
        assert!(same_value("cw", "\"cw\""));
        assert!(!same_value("0.01", "0.02"));
        assert!(!same_value("[1, 2]", "[2, 1]"));
    }

    #[test]
    fn past_the_budget_no_point_is_kept_and_the_rows_are_the_same() {
        let dir = std::env::temp_dir().join(format!("cordon-sweep-budget-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("c.toml");
        let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
            .replace("duration = 60.0", "duration = 2.0");
        std::fs::write(&f, text).unwrap();
        let args = SweepArgs {
            scenario: f.to_string_lossy().into_owned(),
            out: dir.join("out"),
            runs: 3,
            law: None,
            vary: Vec::new(),
            threads: None,
            quiet: true,
            text: None,
            shard: None,
            safe: false,
        };
        let (text, name) = read_source(&args.scenario).unwrap();
        let src = Source { text, name };
        let axes = [Axis {
            key: "control.formation_gain".into(),
            values: vec!["0.005".into(), "0.01".into(), "0.02".into()],
        }];
        let points = grid(&axes);
        let go = AtomicBool::new(false);
        let mut all = Vec::new();
        for budget in [usize::MAX, 0] {
            let (kept, plans, first) = validate_points(&args, &src, &axes, &points, budget).unwrap();
            assert_eq!(kept.is_some(), budget > 0);
            assert_eq!(plans.len(), 3);
            assert!(!first.output.timeseries, "a sweep writes no time series");
            let tables = target_tables(&plans, args.runs, MAX_TABLE_BYTES);
            let rows: Vec<_> = run_all(
                &args,
                &src,
                &axes,
                &points,
                kept.as_deref(),
                &tables,
                0..9,
                &go,
                &|| {},
            )
            .into_iter()
            .map(|r| row_bits(&r.unwrap().unwrap()))
            .collect();
            assert_eq!(rows.len(), 9);
            all.push(rows);
        }
        assert_eq!(all[0], all[1]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A circling target that counts the instants it is asked for.
    struct Counted(Target<2>, std::sync::atomic::AtomicUsize);

    impl TargetMotion<2> for Counted {
        fn max_speed(&self) -> f64 {
            self.0.max_speed()
        }
        fn state(&self, t: f64) -> (Vec2, Vec2) {
            self.1.fetch_add(1, Ordering::Relaxed);
            self.0.state(t)
        }
    }

    #[test]
    fn a_sampled_run_reads_every_instant_from_its_target_table() {
        for name in ["paper-circle-noisy", "paper-straight"] {
            let sc = preset(name, &[("duration", "3.0"), ("output.every", "7")]);
            let steps = sc.steps().unwrap();
            let Timing::Sampled { rate } = sc.timing else {
                panic!("sampled")
            };
            let tab = Tabulated::new(Counted(sc.target, 0.into()), rate, steps);
            let report = runner::simulate_on(&sc, &tab, &mut cordon_core::sim::NoRecorder).unwrap();
            assert_eq!(report.steps, steps);
            assert_eq!(tab.inner().1.load(Ordering::Relaxed), steps + 1, "{name}");
        }
    }
}
