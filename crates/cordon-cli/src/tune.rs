//! `cordon tune SCENARIO`: bounds and a formation gain that keep every
//! edge inside its bounds with a stated confidence, from the scenario's
//! noise levels, control rate and speed limit, verified by a sweep that
//! it runs, with its reasoning printed.
//!
//! The reasoning, in the order it is printed:
//!
//! 1. **Margins** (eq. (dist-bnd-sel)). Between two samples an edge can
//!    change by up to `2 u_max T` (both ends at full speed), and a measured
//!    distance is off by up to `z σ_d`. An edge whose least margin
//!    `min(r − r_lo, r_hi − r)` is below `m = 2 u_max T + z σ_d` cannot be
//!    kept reliably by any gain: its desired distance is moved to the
//!    middle of its bounds when they are at least `2m` wide (the bounds
//!    are the user's requirement and stay), and otherwise its bounds are
//!    widened to `r ± m`. The required γ is `m / σ_d`.
//! 2. **Gain.** The plain law crosses a bound when, saturated, its
//!    formation term is too weak against the target term to turn an edge
//!    around within a period; a larger K pushes back earlier. Linearised
//!    about the desired distances, edge (i, j)'s distance error decays at
//!    `λ = 8 K r² / ((r_hi² − r²)(r² − r_lo²))` per end; the sampled loop
//!    stays well damped while `λ_max T ≤ 1/2`, with `λ_max` bounded by the
//!    largest sum of these rates over one agent's edges (Gershgorin). The
//!    candidates are `K_0 · 2^i`, i = 0..=7, up to that limit.
//! 3. **Verification.** Every candidate runs the same seeds
//!    (`noise.seed + i`, as `cordon sweep` draws them). A candidate meets
//!    the confidence `c` when the upper end of the 95 % Wilson interval of
//!    its crossing rate is at most `1 − c`.
//! 4. **Choice.** Of the candidates that meet it, with commands no noisier
//!    than `K_0`'s (command chatter) and final standoff errors at most 1.5
//!    times `K_0`'s, the one with the largest worst margin: the most room
//!    the gain buys without a worse formation. When no gain meets it, the
//!    safe mode ([`cordon_core::safe`]) is verified with `K_0` and with the
//!    gain of the largest worst margin.
//!
//! `tuned.toml` is the scenario with the recommendation applied;
//! `cordon sweep tuned.toml --runs N` gives the verification's counts again.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use crate::app::{read_source, AppError};
use crate::scenario::{self, LawKind, Overrides, Scenario};
use crate::staging::{check_out_dir, Staging};
use crate::sweep::{compute, wilson95, SweepArgs, SweepTable};
use cordon_core::sim::Timing;

/// The confidence when `--confidence` is not given.
pub const DEFAULT_CONFIDENCE: f64 = 0.99;
/// Doublings of the gain tried at most.
const MAX_DOUBLINGS: i32 = 7;
/// The largest `λ_max T` a candidate gain may reach.
const STIFFNESS_LIMIT: f64 = 0.5;
/// A candidate's final standoff error may be at most this many times `K_0`'s.
const STANDOFF_FACTOR: f64 = 1.5;
/// The files `cordon tune --out` writes.
pub const TUNE_FILES: &[&str] = &["tuned.toml", "tune.json"];

/// What `cordon tune` is asked.
#[derive(Clone, Debug)]
pub struct TuneArgs {
    /// Scenario file or preset.
    pub scenario: String,
    /// Where to write `tuned.toml` and `tune.json`, if anywhere.
    pub out: Option<PathBuf>,
    /// c: the fraction of runs that must keep every bound, in (0, 1).
    pub confidence: f64,
    /// Seeds per candidate (default from the confidence, at least 1000).
    pub runs: Option<usize>,
    /// z: measurement errors allowed for, in standard deviations.
    pub sigmas: f64,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Print nothing on standard output.
    pub quiet: bool,
}

/// One verified candidate.
#[derive(Clone, Debug, Serialize)]
pub struct Verified {
    /// K (m²/s).
    pub formation_gain: f64,
    /// Whether the safe mode is on.
    pub safe: bool,
    /// Runs verified.
    pub runs: usize,
    /// Runs that crossed a bound.
    pub bounds_violated_runs: usize,
    /// The 95 % Wilson interval of the crossing rate.
    pub violation_rate_ci95: [f64; 2],
    /// The smallest margin of any run (m; negative: a crossing).
    pub worst_margin: f64,
    /// Mean over the runs of the largest final standoff error (m).
    pub mean_max_final_standoff_error: f64,
    /// Mean command chatter (m/s).
    pub mean_command_chatter: f64,
    /// Runs that failed.
    pub failed_runs: usize,
    /// Whether it meets the confidence.
    pub meets: bool,
}

#[derive(Serialize)]
struct TuneJson<'a> {
    scenario: &'a str,
    confidence: f64,
    sigmas: f64,
    runs: usize,
    period: f64,
    max_speed: f64,
    noise: [f64; 3],
    required_margin: f64,
    least_margin: Option<f64>,
    gamma: Option<f64>,
    required_gamma: Option<f64>,
    edges_changed: usize,
    max_gain: f64,
    candidates: &'a [Verified],
    recommended: Option<&'a Verified>,
}

/// A change to the scenario's TOML, by dotted key.
type Change = (String, toml::Value);

/// `cordon tune`.
pub fn tune(args: &TuneArgs) -> Result<(), AppError> {
    let bad = AppError::Input;
    if !(args.confidence > 0.0 && args.confidence < 1.0) {
        return Err(bad(format!(
            "--confidence must be in (0, 1), got {}",
            args.confidence
        )));
    }
    if !(args.sigmas.is_finite() && args.sigmas > 0.0) {
        return Err(bad(format!("--sigmas must be positive, got {}", args.sigmas)));
    }
    // Zero crossings in n runs give a Wilson upper end of z²/(n + z²).
    let needed = (2.0 * 3.8415 * args.confidence / (1.0 - args.confidence)).ceil() as usize;
    let runs = args.runs.unwrap_or(needed.max(1000));
    if runs == 0 {
        return Err(bad("--runs must be at least 1".into()));
    }
    if let Some(out) = &args.out {
        check_out_dir(out, TUNE_FILES).map_err(AppError::Input)?;
    }
    let (text, name) = read_source(&args.scenario)?;
    let sc = scenario::load(&text, &name, &Overrides::default())?;
    let Timing::Sampled { rate } = sc.timing else {
        return Err(bad(format!(
            "{name}: tune needs sampled-data control (control.rate): in continuous time the BLF law keeps its bounds as it is"
        )));
    };
    if sc.vehicle.is_some() {
        return Err(bad(format!(
            "{name}: tune works on kinematic runs; a vehicle run's gains are tuned with cordon vehicle step and the tables"
        )));
    }
    if sc.reshape.is_some() {
        return Err(bad(format!(
            "{name}: tune recommends one set of bounds and its margins; a scenario with [[formation_changes]] has several: tune each phase as a scenario of its own"
        )));
    }
    if sc.law != LawKind::Blf {
        return Err(bad(format!(
            "{name}: tune recommends the BLF law's gain; the QLF law has no bounds to keep (use law = \"blf\")"
        )));
    }
    if sc.control.safe.is_some() {
        return Err(bad(format!(
            "{name}: the safe mode is on already; tune the plain law (control.safe = false) and it verifies the safe mode when no gain is enough"
        )));
    }
    let mut table: toml::Table = text.parse().map_err(|e| bad(format!("{name}: {e}")))?;
    let t = 1.0 / rate;
    let u_max = sc.control.max_speed;
    let (sd, sb, sv) = sc
        .noise
        .map_or((0.0, 0.0, 0.0), |n| (n.distance, n.bearing, n.target_velocity));
    let z = args.sigmas;
    let step = 2.0 * u_max * t;
    let need = step + z * sd;
    let mut s = String::new();
    let pct = 100.0 * args.confidence;
    let _ = writeln!(
        s,
        "cordon tune {}: every edge inside its bounds in at least {pct} % of runs (the upper end of a 95 % interval), verified on {runs} seeds per candidate",
        sc.name
    );
    let _ = writeln!(
        s,
        "  noise: distance sd {sd} m, bearing sd {sb} rad, target velocity sd {sv} m/s; period T = {} s; u_max = {u_max} m/s",
        fmt(t)
    );

    // 1. Margins.
    let least = sc.formation.least_margin();
    let changes = margin_changes(&table, need).map_err(|m| bad(format!("{name}: {m}")))?;
    let _ = write!(
        s,
        "  1. margins: between two samples an edge can change by up to 2 u_max T = {} m, and a measured distance is off by up to z sd = {} m (z = {z}); each edge needs a margin of at least {} m",
        fmt(step),
        fmt(z * sd),
        fmt(need)
    );
    if sd > 0.0 {
        let _ = write!(s, " (gamma at least {})", fmt(need / sd));
    }
    match least {
        Some(m) => {
            let _ = write!(s, ". The least margin is {} m", fmt(m));
            if sd > 0.0 {
                let _ = write!(s, " (gamma = {})", fmt(m / sd));
            }
        }
        None => {
            let _ = write!(s, ". The formation has no edges");
        }
    }
    if changes.edits.is_empty() {
        let _ = writeln!(s, ": the bounds are kept.");
    } else {
        let _ = writeln!(
            s,
            ": {} ({} moved to the middle of the bounds, {} widened to desired +/- {} m).",
            plural(changes.edges, "edge changes", "edges change"),
            plural(changes.moved, "desired distance", "desired distances"),
            plural(changes.widened, "edge's bounds", "edges' bounds"),
            fmt(need)
        );
        for line in changes.shown.iter() {
            let _ = writeln!(s, "     {line}");
        }
    }
    for (k, v) in &changes.edits {
        set(&mut table, k, v.clone()).map_err(|m| bad(format!("{name}: {k}: {m}")))?;
    }
    let adjusted_text = toml::to_string(&table).map_err(|e| AppError::Failed(e.into()))?;
    let adjusted = scenario::load(&adjusted_text, &name, &Overrides::default())?;

    // 2. Gain candidates.
    let k0 = sc.control.formation_gain;
    let unit = stiffness_per_gain(&adjusted);
    let max_gain = if unit > 0.0 {
        STIFFNESS_LIMIT / (t * unit)
    } else {
        f64::INFINITY
    };
    let gains: Vec<f64> = (0..=MAX_DOUBLINGS)
        .map(|i| k0 * 2f64.powi(i))
        .filter(|&k| k == k0 || k <= max_gain)
        .collect();
    let _ = writeln!(
        s,
        "  2. gain: the saturated law crosses when its formation term is too weak against the target term to turn an edge within a period; a larger K pushes back earlier. Linearised, the edges' errors decay at lambda <= K x {} 1/m^2, well damped while lambda T <= {STIFFNESS_LIMIT}: K up to {}. Candidates: K = {}.",
        fmt(unit),
        fmt(max_gain),
        gains.iter().map(|&k| fmt(k)).collect::<Vec<_>>().join(", ")
    );

    // 3. Verification.
    out_progress(args, &s)?;
    s.clear();
    let mut candidates = verify(args, &adjusted_text, &name, &gains, false, runs)?;
    let base = candidates[0].clone();
    let eligible = |c: &Verified| {
        c.meets
            && c.mean_command_chatter <= base.mean_command_chatter * (1.0 + 1e-9)
            && c.mean_max_final_standoff_error <= STANDOFF_FACTOR * base.mean_max_final_standoff_error
    };
    let mut chosen = candidates
        .iter()
        .filter(|c| eligible(c))
        .max_by(|a, b| a.worst_margin.total_cmp(&b.worst_margin))
        .cloned();
    let mut safe_note = None;
    if chosen.is_none() {
        // 4'. The safe mode, with K0 and with the gain of the most margin.
        let best = candidates
            .iter()
            .max_by(|a, b| a.worst_margin.total_cmp(&b.worst_margin))
            .map_or(k0, |c| c.formation_gain);
        let mut safe_gains = vec![k0];
        if best != k0 {
            safe_gains.push(best);
        }
        let safe = verify(args, &adjusted_text, &name, &safe_gains, true, runs)?;
        chosen = safe
            .iter()
            .filter(|c| {
                c.meets
                    && c.mean_max_final_standoff_error <= STANDOFF_FACTOR * base.mean_max_final_standoff_error
            })
            .max_by(|a, b| a.worst_margin.total_cmp(&b.worst_margin))
            .cloned();
        safe_note = Some(safe.len());
        candidates.extend(safe);
    }
    let _ = writeln!(
        s,
        "  3. verification ({runs} seeds each, noise.seed + i):\n     {:>12} {:>5} {:>9} {:>19} {:>13} {:>13} {:>13}",
        "K", "safe", "crossed", "rate 95 % CI", "worst margin", "standoff err", "chatter"
    );
    for c in &candidates {
        let [lo, hi] = c.violation_rate_ci95;
        let _ = writeln!(
            s,
            "     {:>12} {:>5} {:>9} {:>19} {:>11.1} mm {:>11.4} m {:>9.4} m/s{}",
            fmt(c.formation_gain),
            if c.safe { "yes" } else { "no" },
            format!("{}/{}", c.bounds_violated_runs, c.runs),
            format!("{:.2}-{:.2} %", 100.0 * lo, 100.0 * hi),
            1000.0 * c.worst_margin,
            c.mean_max_final_standoff_error,
            c.mean_command_chatter,
            if c.meets { "  meets" } else { "" }
        );
    }
    match &chosen {
        Some(c) => {
            let _ = writeln!(
                s,
                "  4. recommendation: K = {}{}{}: {} of {} runs crossed a bound (rate at most {:.2} % with 95 % confidence), worst margin {:.1} mm against {:.1} mm at K = {}, final standoff error {:.4} m, chatter {:.4} m/s.{}",
                fmt(c.formation_gain),
                if c.safe { " with the safe mode" } else { "" },
                if changes.edits.is_empty() { "" } else { " and the changed bounds above" },
                c.bounds_violated_runs,
                c.runs,
                100.0 * c.violation_rate_ci95[1],
                1000.0 * c.worst_margin,
                1000.0 * base.worst_margin,
                fmt(k0),
                c.mean_max_final_standoff_error,
                c.mean_command_chatter,
                if c.safe {
                    " No gain alone met the confidence without a worse formation."
                } else {
                    " Chosen among the candidates that meet it, with commands no noisier and standoff errors at most 1.5x K_0's, for the largest worst margin."
                }
            );
        }
        None => {
            let _ = writeln!(
                s,
                "  4. no recommendation: no gain up to {}{} kept the bounds with the confidence asked; widen the bounds, raise the control rate or lower the noise.",
                fmt(gains.last().copied().unwrap_or(k0)),
                if safe_note.is_some() { ", nor the safe mode," } else { "" }
            );
        }
    }
    let json = TuneJson {
        scenario: &sc.name,
        confidence: args.confidence,
        sigmas: z,
        runs,
        period: t,
        max_speed: u_max,
        noise: [sd, sb, sv],
        required_margin: need,
        least_margin: least,
        gamma: least.filter(|_| sd > 0.0).map(|m| m / sd),
        required_gamma: (sd > 0.0).then(|| need / sd),
        edges_changed: changes.edges,
        max_gain,
        candidates: &candidates,
        recommended: chosen.as_ref(),
    };
    if let Some(out) = &args.out {
        let mut stage = Staging::new(out, TUNE_FILES).map_err(AppError::Failed)?;
        let body = serde_json::to_string_pretty(&json).map_err(|e| AppError::Failed(e.into()))?;
        stage
            .write("tune.json", format!("{body}\n").as_bytes())
            .map_err(AppError::Failed)?;
        if let Some(c) = &chosen {
            let mut tuned = table.clone();
            set(
                &mut tuned,
                "control.formation_gain",
                toml::Value::Float(c.formation_gain),
            )
            .map_err(AppError::Input)?;
            if c.safe {
                set(&mut tuned, "control.safe", toml::Value::Boolean(true)).map_err(AppError::Input)?;
            }
            let body = toml::to_string(&tuned).map_err(|e| AppError::Failed(e.into()))?;
            let head = format!(
                "# {} tuned by cordon tune: K = {}{}, {} of {} seeds crossing a bound\n# (rate at most {:.2} % with 95 % confidence), confidence asked {pct} %.\n",
                sc.name,
                fmt(c.formation_gain),
                if c.safe { " with the safe mode" } else { "" },
                c.bounds_violated_runs,
                c.runs,
                100.0 * c.violation_rate_ci95[1]
            );
            stage
                .write("tuned.toml", format!("{head}{body}").as_bytes())
                .map_err(AppError::Failed)?;
        }
        let written = stage.commit().map_err(AppError::Failed)?;
        let names: Vec<String> = written
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        let _ = writeln!(s, "  wrote {}: {}", out.display(), names.join(", "));
    }
    out_progress(args, &s)?;
    match chosen {
        Some(_) => Ok(()),
        None => Err(AppError::Failed(anyhow::anyhow!(
            "{name}: no candidate kept the bounds in {pct} % of runs"
        ))),
    }
}

fn out_progress(args: &TuneArgs, s: &str) -> Result<(), AppError> {
    if args.quiet || s.is_empty() {
        return Ok(());
    }
    crate::out!("{s}")
}

/// `n` and the singular or plural noun.
fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// A number as the scenario files write it: shortest round-trip form.
fn fmt(v: f64) -> String {
    crate::show::num(v)
}

/// Sets a dotted key on the scenario table.
fn set(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    scenario::set_path(table, key, value)
}

/// The margin changes of step 1 (see the module docs).
struct MarginChanges {
    edits: Vec<Change>,
    edges: usize,
    moved: usize,
    widened: usize,
    /// Up to five edges' changes, as text.
    shown: Vec<String>,
}

fn margin_changes(table: &toml::Table, need: f64) -> Result<MarginChanges, String> {
    let mut c = MarginChanges {
        edits: Vec::new(),
        edges: 0,
        moved: 0,
        widened: 0,
        shown: Vec::new(),
    };
    let f64_of =
        |v: Option<&toml::Value>| v.and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
    if let Some(g) = table.get("formation").and_then(|v| v.as_table()) {
        // A generator's edges share one margin (m) or one fraction.
        let margin = f64_of(g.get("margin"));
        let short = match (margin, f64_of(g.get("bounds"))) {
            (Some(m), _) => m < need,
            // A fraction of each desired distance: checked on the built formation.
            (None, _) => false,
        };
        if short {
            c.edits
                .push(("formation.margin".into(), toml::Value::Float(need)));
            c.edges = 1;
            c.widened = 1;
            c.shown.push(format!(
                "formation.margin: {} m -> {} m",
                fmt(margin.unwrap_or(0.0)),
                fmt(need)
            ));
        }
        return Ok(c);
    }
    let Some(edges) = table.get("edges").and_then(|v| v.as_array()) else {
        return Ok(c);
    };
    for (i, e) in edges.iter().enumerate() {
        let Some(e) = e.as_table() else { continue };
        let (Some(r), Some(lo), Some(hi)) = (
            f64_of(e.get("desired")),
            f64_of(e.get("lower")),
            f64_of(e.get("upper")),
        ) else {
            continue;
        };
        if (r - lo).min(hi - r) >= need {
            continue;
        }
        c.edges += 1;
        let label = e
            .get("between")
            .and_then(|b| b.as_array())
            .map(|b| b.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join("-"))
            .unwrap_or_else(|| format!("#{i}"));
        let line = if hi - lo >= 2.0 * need {
            let moved = r.clamp(lo + need, hi - need);
            c.moved += 1;
            c.edits
                .push((format!("edges.{i}.desired"), toml::Value::Float(moved)));
            format!(
                "{label}: desired {} m -> {} m, bounds ({}, {}) m kept",
                fmt(r),
                fmt(moved),
                fmt(lo),
                fmt(hi)
            )
        } else {
            let (nlo, nhi) = (lo.min(r - need), hi.max(r + need));
            if nlo <= 0.0 {
                return Err(format!(
                    "edge {label} (desired {} m) cannot have a margin of {} m: that needs a lower bound of {} m; raise the desired distance, the rate, or lower the noise",
                    fmt(r),
                    fmt(need),
                    fmt(r - need)
                ));
            }
            c.widened += 1;
            c.edits
                .push((format!("edges.{i}.lower"), toml::Value::Float(nlo)));
            c.edits
                .push((format!("edges.{i}.upper"), toml::Value::Float(nhi)));
            format!(
                "{label}: bounds ({}, {}) m -> ({}, {}) m, desired {} m",
                fmt(lo),
                fmt(hi),
                fmt(nlo),
                fmt(nhi),
                fmt(r)
            )
        };
        if c.shown.len() < 5 {
            c.shown.push(line);
        }
    }
    Ok(c)
}

/// The Gershgorin bound of step 2 per unit K: the largest sum over one
/// agent's edges of `8 r² / ((r_hi² − r²)(r² − r_lo²))` (1/(m² s) per m²/s).
fn stiffness_per_gain(sc: &Scenario) -> f64 {
    let f = &sc.formation;
    let mut per_agent = vec![0.0; f.len()];
    for e in f.edges() {
        let b = &e.bounds;
        let (r2, lo2, hi2) = (b.desired * b.desired, b.lower * b.lower, b.upper * b.upper);
        let w = 8.0 * r2 / ((hi2 - r2) * (r2 - lo2));
        per_agent[e.a] += w;
        per_agent[e.b] += w;
    }
    per_agent.into_iter().fold(0.0, f64::max)
}

/// Runs `gains` (with the safe mode or not) on `runs` seeds each.
fn verify(
    args: &TuneArgs,
    text: &str,
    name: &str,
    gains: &[f64],
    safe: bool,
    runs: usize,
) -> Result<Vec<Verified>, AppError> {
    let vary = format!(
        "control.formation_gain={}",
        gains.iter().map(|&k| toml_float(k)).collect::<Vec<_>>().join(",")
    );
    let sweep = SweepArgs {
        scenario: name.to_string(),
        out: PathBuf::new(),
        runs,
        law: None,
        vary: vec![vary],
        threads: args.threads,
        quiet: args.quiet,
        text: Some((text.to_string(), name.to_string())),
        shard: None,
        safe,
    };
    let table = compute(&sweep, &mut |_, _| Ok(()))?;
    if table.interrupted {
        return Err(AppError::Failed(anyhow::anyhow!("interrupted: nothing written")));
    }
    Ok(gains
        .iter()
        .enumerate()
        .map(|(p, &k)| summarise(&table, p, k, safe, args.confidence))
        .collect())
}

/// A float as TOML text (always with a decimal point or exponent).
fn toml_float(v: f64) -> String {
    toml::Value::Float(v).to_string()
}

fn summarise(table: &SweepTable, point: usize, k: f64, safe: bool, confidence: f64) -> Verified {
    let mine: Vec<_> = table.records.iter().filter(|r| r.point == point).collect();
    let ok: Vec<_> = mine.iter().filter(|r| r.error.is_none()).collect();
    let n = mine.len();
    // A failed run counts as a crossing: nothing says it kept its bounds.
    let violated = mine
        .iter()
        .filter(|r| r.bounds_violated || r.error.is_some())
        .count();
    let ci = wilson95(violated, n);
    let mean = |f: &dyn Fn(&crate::sweep::Record) -> f64| {
        if ok.is_empty() {
            f64::NAN
        } else {
            ok.iter().map(|r| f(r)).sum::<f64>() / ok.len() as f64
        }
    };
    Verified {
        formation_gain: k,
        safe,
        runs: n,
        bounds_violated_runs: violated,
        violation_rate_ci95: ci,
        worst_margin: ok.iter().map(|r| r.min_margin).fold(f64::INFINITY, f64::min),
        mean_max_final_standoff_error: mean(&|r| r.max_final_standoff_error),
        mean_command_chatter: mean(&|r| r.command_chatter),
        failed_runs: n - ok.len(),
        meets: n > 0 && ci[1] <= 1.0 - confidence,
    }
}
