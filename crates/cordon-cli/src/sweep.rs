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
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;

use crate::app::{load, AppError};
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
    /// Simulation time of this run (s).
    pub wall_seconds: f64,
    /// Why the run failed (its metrics are then NaN), if it did.
    pub error: Option<String>,
}

#[derive(Serialize)]
struct PointSummary {
    values: Vec<serde_json::Value>,
    runs: usize,
    violation_rate: f64,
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
    planned_runs: usize,
    runs_per_point: usize,
    threads: usize,
    interrupted: bool,
    seconds_per_run: f64,
    vary: Vec<AxisJson<'a>>,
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
    if let Some((k, _)) = edges
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.min_margin.total_cmp(&b.1.min_margin))
    {
        row.closest_edge = sc.edge_ids(&sc.formation.edges()[k]).join("-");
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
fn load_point(args: &SweepArgs, axes: &[Axis], p: &[usize]) -> Result<Scenario, AppError> {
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
    };
    load(&args.scenario, &o).map_err(|e| match e {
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
        let sc = load_point(args, axes, p)?;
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

/// Runs every planned run (`index = point · runs + i`) on the current
/// rayon pool, in index order; `None` for the runs `stop` ended or kept
/// from starting, `Err` where a point could not be rebuilt.
fn run_all(
    args: &SweepArgs,
    axes: &[Axis],
    points: &[Vec<usize>],
    kept: Option<&[Scenario]>,
    tables: &[Option<Tabulated<2, Target<2>>>],
    stop: &AtomicBool,
    done: &(dyn Fn() + Sync),
) -> Vec<Option<Result<Row, String>>> {
    let runs = args.runs;
    (0..points.len() * runs)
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
                            match load_point(args, axes, &points[point]) {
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

/// `cordon sweep`: `Ok(true)` when a signal stopped it (the rows finished
/// so far are written).
pub fn sweep(args: &SweepArgs) -> Result<bool, AppError> {
    if args.runs == 0 {
        return Err(AppError::Input("--runs must be at least 1".into()));
    }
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
    // From here a signal stops the sweep: while it validates, nothing is
    // written; once it runs, the runs stop (the running ones at their next
    // poll) and the rows finished so far are written.
    interrupt::cooperative(true);
    // Validate every grid point before anything runs or is written.
    let (kept, plans, first) = validate_points(args, &axes, &points, MAX_KEPT_BYTES)?;
    if interrupt::stopped() {
        interrupt::abandon();
    }
    if first.noise.is_none() && args.runs > 1 && !args.quiet {
        eprintln!("warning: the scenario has no [noise]: every seed gives the same run");
    }
    check_out_dir(&args.out, SWEEP_FILES).map_err(AppError::Input)?;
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
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| AppError::Failed(anyhow::anyhow!("cannot start {threads} threads: {e}")))?;
    let mut stage = Staging::new(&args.out, SWEEP_FILES)?;

    let bar = indicatif::ProgressBar::with_draw_target(
        Some(planned as u64),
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
    let runs = args.runs;
    let tables = target_tables(&plans, runs, MAX_TABLE_BYTES);
    let stop = interrupt::stop_flag();
    let results = pool.install(|| {
        run_all(args, &axes, &points, kept.as_deref(), &tables, stop, &|| {
            bar.inc(1)
        })
    });
    let wall_seconds = start.elapsed().as_secs_f64();
    // From here a signal abandons the sweep: its files are complete or absent.
    interrupt::cooperative(false);
    bar.finish_and_clear();
    drop(kept);
    let mut rows = Vec::with_capacity(planned);
    for r in results.into_iter().flatten() {
        rows.push(r.map_err(|e| AppError::Failed(anyhow::anyhow!("a grid point failed to load: {e}")))?);
    }
    // A signal that came as the last runs finished still marks the sweep.
    let interrupted = rows.len() < planned || interrupt::stopped();
    let values_of = |point: usize| -> Vec<String> {
        axes.iter()
            .zip(&points[point])
            .map(|(a, &i)| a.values[i].clone())
            .collect()
    };
    let typed_of = |point: usize| -> Vec<serde_json::Value> {
        axes.iter()
            .zip(&points[point])
            .map(|(a, &i)| typed_value(&a.values[i]))
            .collect()
    };

    // runs.csv
    let mut w = csv::Writer::from_writer(stage.create("runs.csv")?);
    let mut header: Vec<String> = vec!["index".into(), "seed".into()];
    header.extend(axes.iter().map(|a| a.key.clone()));
    header.extend(
        [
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
            "error",
            "wall_seconds",
        ]
        .map(String::from),
    );
    w.write_record(&header).context("cannot write runs.csv")?;
    for r in &rows {
        // Agent ids of the first grid point (a --vary key that changes the
        // agents would change them; an index then stands in).
        let sc = &first;
        let mut rec = vec![r.index.to_string(), r.seed.to_string()];
        rec.extend(values_of(r.point));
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
        rec.push(r.error.clone().unwrap_or_default());
        rec.push(num(r.wall_seconds));
        w.write_record(&rec).context("cannot write runs.csv")?;
    }
    let mut inner = w
        .into_inner()
        .map_err(|e| AppError::Failed(anyhow::anyhow!("cannot write runs.csv: {}", e.error())))?;
    inner.flush().context("cannot write runs.csv")?;

    // Per-point summaries over the runs that finished without error, in
    // one pass over the rows.
    let mut by_point: Vec<Vec<&Row>> = vec![Vec::new(); points.len()];
    for r in rows.iter().filter(|r| r.error.is_none()) {
        by_point[r.point].push(r);
    }
    let mut summaries = Vec::with_capacity(points.len());
    for (pi, mine) in by_point.iter().enumerate() {
        let n = mine.len();
        let rate = |f: &dyn Fn(&Row) -> bool| {
            if n == 0 {
                f64::NAN
            } else {
                mine.iter().filter(|r| f(r)).count() as f64 / n as f64
            }
        };
        let mut margins: Vec<f64> = mine.iter().map(|r| r.min_margin).collect();
        summaries.push(PointSummary {
            values: typed_of(pi),
            runs: n,
            violation_rate: rate(&|r| r.bounds_violated),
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
        wall_seconds,
        bounds_violated_runs: violated,
        order_changed_runs: changed,
        scenario: &first.name,
        law: first.law.as_str(),
        planned_runs: planned,
        runs_per_point: runs,
        threads,
        interrupted,
        seconds_per_run: if rows.is_empty() {
            0.0
        } else {
            wall_seconds / rows.len() as f64
        },
        vary: axes
            .iter()
            .map(|a| AxisJson {
                key: &a.key,
                values: a.values.iter().map(|v| typed_value(v)).collect(),
            })
            .collect(),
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
    match axes.len() {
        1 if !rows.is_empty() => {
            let (png, svg) = (stage.path("sweep.png"), stage.path("sweep.svg"));
            let line = plot::SweepLine {
                name: &first.name,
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
                name: &first.name,
                axes: (&axes[0], &axes[1]),
                rates: &rates,
                runs,
            };
            plot::write_sweep_heatmap(&png, Some(&svg), &grid)?;
        }
        n => {
            if !args.quiet && !rows.is_empty() {
                outln!(
                    "note: no sweep plot: it needs one --vary key (sweep.png) or two (sweep-heatmap.png), and {n} {} given",
                    if n == 1 { "was" } else { "were" }
                )?;
            }
        }
    }
    let written = stage.commit()?;
    for f in json.failed_runs.iter().take(5) {
        let at: Vec<String> = axes
            .iter()
            .zip(&f.values)
            .map(|(a, v)| format!(" {}={v}", a.key))
            .collect();
        eprintln!(
            "warning: run {} (seed {}{}) failed: {}",
            f.index,
            f.seed,
            at.join(""),
            f.error
        );
    }
    if json.failed_runs.len() > 5 {
        eprintln!(
            "warning: {} runs failed in all; runs.csv marks each in its error column",
            json.failed_runs.len()
        );
    }
    if !args.quiet {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {} of {} runs in {:.3} s on {threads} threads ({:.3} ms per run){}",
            first.name,
            rows.len(),
            planned,
            wall_seconds,
            1e3 * json.seconds_per_run,
            if interrupted { ", INTERRUPTED" } else { "" }
        );
        let _ = writeln!(
            s,
            "  bounds violated in {violated} runs, cyclic order changed in {changed} runs{}",
            if json.failed_runs.is_empty() {
                String::new()
            } else {
                format!(", {} runs failed", json.failed_runs.len())
            }
        );
        if !axes.is_empty() {
            for p in &json.points {
                let at: Vec<String> = axes
                    .iter()
                    .zip(&p.values)
                    .map(|(a, v)| format!("{}={v}", a.key))
                    .collect();
                let _ = writeln!(
                    s,
                    "  {}: violation rate {:.3}, order changed {:.3}, worst margin {:.4} m",
                    at.join(" "),
                    p.violation_rate,
                    p.order_changed_rate,
                    p.worst_margin
                );
            }
        }
        let names: Vec<String> = written
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        let _ = writeln!(s, "  wrote {}: {}", args.out.display(), names.join(", "));
        out!("{s}")?;
    }
    Ok(interrupted)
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
        };
        load(name, &o).unwrap()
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
        };
        let axes = [Axis {
            key: "control.formation_gain".into(),
            values: vec!["0.005".into(), "0.01".into(), "0.02".into()],
        }];
        let points = grid(&axes);
        let go = AtomicBool::new(false);
        let mut all = Vec::new();
        for budget in [usize::MAX, 0] {
            let (kept, plans, first) = validate_points(&args, &axes, &points, budget).unwrap();
            assert_eq!(kept.is_some(), budget > 0);
            assert_eq!(plans.len(), 3);
            assert!(!first.output.timeseries, "a sweep writes no time series");
            let tables = target_tables(&plans, args.runs, MAX_TABLE_BYTES);
            let rows: Vec<_> = run_all(&args, &axes, &points, kept.as_deref(), &tables, &go, &|| {})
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
