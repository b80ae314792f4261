//! `cordon sweep`: many runs of one scenario in parallel, over noise seeds
//! and a grid of parameter values.
//!
//! Run `index = point · runs + i` uses grid point `point` (the first `--vary`
//! key varies slowest) and seed `noise.seed + i`. Every grid point is
//! validated before anything runs. Runs are spread over the cores with
//! rayon; each run is deterministic, and rows are written in index order, so
//! the files do not depend on the thread count. Ctrl-C stops starting new
//! runs; the rows finished so far are written and marked interrupted.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;

use crate::app::{load, AppError};
use crate::output::{check_out_dir, Staging, SWEEP_FILES};
use crate::plot;
use crate::runner;
use crate::scenario::{LawKind, Overrides, Scenario};
use cordon_core::sim::Timing;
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
    /// Largest |final standoff error| (m).
    pub max_final_standoff_error: f64,
    /// Total time outside bounds summed over edges (s).
    pub time_outside: f64,
    /// Simulation time of this run (s).
    pub wall_seconds: f64,
}

#[derive(Serialize)]
struct PointSummary {
    values: Vec<String>,
    runs: usize,
    violation_rate: f64,
    order_changed_rate: f64,
    worst_margin: f64,
    median_margin: f64,
    mean_max_final_standoff_error: f64,
}

#[derive(Serialize)]
struct AxisJson<'a> {
    key: &'a str,
    values: &'a [String],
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
fn target_tables(scenarios: &[Scenario], runs: usize, budget: usize) -> Vec<Option<Tabulated<2, Target<2>>>> {
    let keys: Vec<Option<TableKey>> = scenarios.iter().map(table_key).collect();
    let mut uses: HashMap<TableKey, usize> = HashMap::new();
    for k in keys.iter().flatten() {
        *uses.entry(*k).or_default() += runs;
    }
    let mut made: HashMap<TableKey, Tabulated<2, Target<2>>> = HashMap::new();
    let mut bytes = 0usize;
    scenarios
        .iter()
        .zip(&keys)
        .map(|(sc, key)| {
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
            let t = Tabulated::new(sc.target, rate, steps);
            made.insert(key, t.clone());
            Some(t)
        })
        .collect()
}

fn run_one(
    sc: &Scenario,
    table: Option<&Tabulated<2, Target<2>>>,
    point: usize,
    i: usize,
    runs: usize,
) -> Result<Row, String> {
    let mut sc = sc.clone();
    let base = sc.noise.map_or(0, |n| n.seed);
    let seed = base.wrapping_add(i as u64);
    if let Some(n) = sc.noise.as_mut() {
        n.seed = seed;
    }
    let mut none = cordon_core::sim::NoRecorder;
    let report = match table {
        Some(t) => runner::simulate_on(&sc, t, &mut none),
        None => runner::simulate(&sc, &mut none),
    }
    .map_err(|e| e.to_string())?;
    let m = &report.metrics;
    Ok(Row {
        index: point * runs + i,
        point,
        seed,
        bounds_violated: m.bounds_violated(),
        cyclic_order_preserved: m.cyclic_order_preserved(),
        order_changed_at: m.order_changed_at(),
        closest: m.closest_approach().map(|c| (c.agents, c.distance, c.time)),
        closest_to_target: m.closest_to_target().map(|c| (c.agent, c.distance, c.time)),
        collision: sc.collided(m),
        min_margin_edge: m
            .edges()
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.min_margin.total_cmp(&b.1.min_margin))
            .map(|(i, _)| i),
        max_control_norm: m.max_command_norm(),
        min_margin: m.min_margin().unwrap_or(f64::INFINITY),
        max_final_standoff_error: m.max_final_standoff_error(),
        time_outside: m.edges().iter().map(|e| e.time_outside).fold(0.0, |a, b| a + b),
        wall_seconds: report.wall_seconds,
    })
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

/// `cordon sweep`.
pub fn sweep(args: &SweepArgs, stop: Arc<AtomicBool>) -> Result<bool, AppError> {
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
            if a.values[..i].contains(v) {
                return Err(AppError::Input(format!(
                    "--vary {}: the value {v} is given twice",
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
    // Validate every grid point before anything runs or is written.
    let mut scenarios = Vec::with_capacity(points.len());
    for p in &points {
        let set = axes
            .iter()
            .zip(p)
            .map(|(a, &i)| (a.key.clone(), a.values[i].clone()))
            .collect::<Vec<_>>();
        let o = Overrides {
            law: args.law,
            seed: None,
            set: set.clone(),
        };
        let sc = load(&args.scenario, &o).map_err(|e| match e {
            AppError::Input(m) if !set.is_empty() => {
                let at: Vec<String> = set.iter().map(|(k, v)| format!("{k}={v}")).collect();
                AppError::Input(format!("{m} (at --vary point {})", at.join(" ")))
            }
            other => other,
        })?;
        scenarios.push(sc);
    }
    let first = &scenarios[0];
    if first.noise.is_none() && args.runs > 1 && !args.quiet {
        eprintln!("warning: the scenario has no [noise]: every seed gives the same run");
    }
    check_out_dir(&args.out).map_err(AppError::Input)?;
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads).max(1);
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
    let tables = target_tables(&scenarios, runs, MAX_TABLE_BYTES);
    let results: Vec<Option<Result<Row, String>>> = pool.install(|| {
        (0..planned)
            .into_par_iter()
            .map(|index| {
                if stop.load(Ordering::Relaxed) {
                    return None;
                }
                let (point, i) = (index / runs, index % runs);
                let r = run_one(&scenarios[point], tables[point].as_ref(), point, i, runs);
                bar.inc(1);
                Some(r)
            })
            .collect()
    });
    let wall_seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let mut rows = Vec::with_capacity(planned);
    for r in results.into_iter().flatten() {
        rows.push(r.map_err(|e| AppError::Failed(anyhow::anyhow!("a run failed: {e}")))?);
    }
    let interrupted = rows.len() < planned;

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
            "max_final_standoff_error",
            "time_outside",
            "order_changed_at",
            "min_margin_edge",
            "min_margin_between",
            "closest_approach",
            "closest_agent_a",
            "closest_agent_b",
            "closest_approach_time",
            "closest_to_target",
            "closest_to_target_agent",
            "closest_to_target_time",
            "collision",
            "wall_seconds",
        ]
        .map(String::from),
    );
    w.write_record(&header).context("cannot write runs.csv")?;
    for r in &rows {
        let sc = &scenarios[r.point];
        let mut rec = vec![r.index.to_string(), r.seed.to_string()];
        rec.extend(
            axes.iter()
                .zip(&points[r.point])
                .map(|(a, &i)| a.values[i].clone()),
        );
        rec.push(r.bounds_violated.to_string());
        rec.push(r.cyclic_order_preserved.to_string());
        rec.push(num(r.max_control_norm));
        rec.push(num(r.min_margin));
        rec.push(num(r.max_final_standoff_error));
        rec.push(num(r.time_outside));
        let opt = |v: Option<f64>| v.map_or(String::new(), num);
        rec.push(opt(r.order_changed_at));
        let edge = r.min_margin_edge.map(|i| &sc.formation.edges()[i]);
        rec.push(r.min_margin_edge.map_or(String::new(), |i| i.to_string()));
        rec.push(edge.map_or(String::new(), |e| sc.edge_ids(e).join(" ")));
        let id = |k: usize| sc.agent_ids[k].clone();
        match r.closest {
            Some((ab, d, t)) => rec.extend([num(d), id(ab[0]), id(ab[1]), num(t)]),
            None => rec.extend([String::new(), String::new(), String::new(), String::new()]),
        }
        match r.closest_to_target {
            Some((k, d, t)) => rec.extend([num(d), id(k), num(t)]),
            None => rec.extend([String::new(), String::new(), String::new()]),
        }
        rec.push(r.collision.map_or(String::new(), |c| c.to_string()));
        rec.push(num(r.wall_seconds));
        w.write_record(&rec).context("cannot write runs.csv")?;
    }
    let mut inner = w
        .into_inner()
        .map_err(|e| AppError::Failed(anyhow::anyhow!("cannot write runs.csv: {}", e.error())))?;
    inner.flush().context("cannot write runs.csv")?;

    // Per-point summaries.
    let mut summaries = Vec::with_capacity(points.len());
    for (pi, p) in points.iter().enumerate() {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.point == pi).collect();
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
            values: axes.iter().zip(p).map(|(a, &i)| a.values[i].clone()).collect(),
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
    let violated = rows.iter().filter(|r| r.bounds_violated).count();
    let changed = rows.iter().filter(|r| !r.cyclic_order_preserved).count();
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
                values: &a.values,
            })
            .collect(),
        points: summaries,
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
    match axes.len() {
        1 if !rows.is_empty() => {
            let p = stage.path("sweep.png");
            plot::write_sweep_line(
                &p,
                &first.name,
                &axes[0].key,
                &axes[0].values,
                &rates,
                &medians,
                runs,
            )?;
        }
        2 if !rows.is_empty() => {
            let p = stage.path("sweep-heatmap.png");
            plot::write_sweep_heatmap(&p, &first.name, (&axes[0], &axes[1]), &rates, runs)?;
        }
        _ => {}
    }
    let written = stage.commit()?;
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
            "  bounds violated in {violated} runs, cyclic order changed in {changed} runs"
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
        out!("{s}");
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
        let tables = target_tables(&[a.clone(), b.clone(), c.clone()], 3, MAX_TABLE_BYTES);
        for (point, sc) in [&a, &b, &c].into_iter().enumerate() {
            let t = tables[point].as_ref().expect("a table");
            for i in 0..3 {
                let with = run_one(sc, Some(t), point, i, 3).unwrap();
                let without = run_one(sc, None, point, i, 3).unwrap();
                assert_eq!(row_bits(&with), row_bits(&without), "point {point}, seed {i}");
            }
        }
    }

    #[test]
    fn points_that_share_a_trajectory_share_one_table_within_the_budget() {
        let [a, b, c] = three_points();
        let t = target_tables(&[a.clone(), b.clone(), c.clone()], 2, MAX_TABLE_BYTES);
        let (ta, tb, tc) = (
            t[0].as_ref().unwrap(),
            t[1].as_ref().unwrap(),
            t[2].as_ref().unwrap(),
        );
        assert!(ta.same_table(tb), "only the gain differs");
        assert!(!ta.same_table(tc), "the target's speed differs");
        assert_eq!(ta.bytes(), 501 * 32);
        // A budget of one table: the second trajectory goes without.
        let t = target_tables(&[a.clone(), c.clone()], 2, 501 * 32);
        assert!(t[0].is_some() && t[1].is_none());
        // One run of each trajectory: nothing to share.
        let t = target_tables(&[a.clone(), c.clone()], 1, MAX_TABLE_BYTES);
        assert!(t.iter().all(Option::is_none));
        // Straight-line and fixed targets are evaluated as they go.
        assert!(target_tables(&[preset("paper-straight", &[])], 10, MAX_TABLE_BYTES)[0].is_none());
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
