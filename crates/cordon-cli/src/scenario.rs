//! Scenario files (TOML, contract `scenario-v1`): raw parsing, overrides,
//! and validation into the library's types before anything runs.
//!
//! Every rule of the contract's validation list gives a [`ScenarioError`]
//! that names the field (`edges[1].lower`) and, where the TOML text has it,
//! the line. Nothing here panics on any input.

use std::fmt;

use cordon_core::extension::{Extended, GainSchedule, StandoffBarrier, VirtualAgent};
use cordon_core::filter::MeasurementFilter;
use cordon_core::formation::{BoundsError, Edge, EdgeBounds, Formation, FormationError};
use cordon_core::law::Law;
use cordon_core::law::{Blf, Qlf};
use cordon_core::obstacle::{Obstacle, ObstacleSite};
use cordon_core::reshape::{Change, Reshape, ReshapeError};

mod csv_files;
mod toml_pieces;
use cordon_core::safe::{Margins, Safe};
use cordon_core::sensing::GaussianNoise;
use cordon_core::sim::Timing;
use cordon_core::target::{Direction, Target, TargetMotion};
use cordon_core::Vec2;
use serde::Deserialize;

use crate::generate::{self, RawGenerator};
use crate::show::num;

/// Most control samples a sampled run may have.
pub const MAX_STEPS: f64 = 1e9;

/// Largest time series a run may write, estimated before it starts (bytes).
pub const MAX_TIMESERIES_BYTES: f64 = 20e9;

/// Largest magnitude of any number a scenario gives (lengths in m, speeds
/// in m/s, gains, durations in s, rates in Hz, angles in rad). The laws
/// square distances and multiply them by gains (the BLF term is a ratio of
/// fourth powers), and the saturation squares the command: beyond this the
/// products overflow double precision long before a run ends.
pub const MAX_MAGNITUDE: f64 = 1e12;

/// Longest scenario `name`, in characters (it titles every plot).
pub const MAX_NAME_CHARS: usize = 256;

/// A scenario error: which field, what is wrong, and where.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError {
    /// Dotted path of the field (`control.rate`, `edges[2].upper`), or empty.
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// 1-based line in the scenario text, when known.
    pub line: Option<usize>,
    /// 1-based column, when known.
    pub column: Option<usize>,
    /// Name of the file, for messages.
    pub source_name: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.source_name)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
            if let Some(c) = self.column {
                write!(f, ":{c}")?;
            }
        }
        if self.field.is_empty() {
            write!(f, ": {}", self.message)
        } else {
            write!(f, ": {}: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for ScenarioError {}

/// Which law runs.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum LawKind {
    /// Barrier Lyapunov function law, eq. (blf_control).
    Blf,
    /// Quadratic Lyapunov function law, eq. (qlf_control).
    Qlf,
}

impl LawKind {
    /// "blf" or "qlf".
    pub fn as_str(self) -> &'static str {
        match self {
            LawKind::Blf => "blf",
            LawKind::Qlf => "qlf",
        }
    }

    /// Parses "blf" or "qlf".
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "blf" => Some(LawKind::Blf),
            "qlf" => Some(LawKind::Qlf),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum RawMotion {
    Stationary,
    Straight,
    Circle,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum RawDirection {
    Ccw,
    Cw,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Option<String>,
    duration: f64,
    #[serde(default)]
    law: Option<LawKind>,
    control: RawControl,
    target: RawTarget,
    #[serde(default)]
    agents: Vec<RawAgent>,
    #[serde(default)]
    edges: Vec<RawEdge>,
    agents_file: Option<String>,
    edges_file: Option<String>,
    formation: Option<RawGenerator>,
    noise: Option<RawNoise>,
    filter: Option<RawFilter>,
    virtual_agent: Option<RawVirtualAgent>,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    #[serde(default)]
    formation_changes: Vec<RawFormationChange>,
    output: Option<RawOutput>,
    vehicle: Option<crate::vehicle::RawVehicle>,
    sensors: Option<crate::vehicle::RawSensors>,
    estimator: Option<crate::vehicle::RawEstimator>,
    wind: Option<crate::vehicle::RawWind>,
    collision_radius: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawControl {
    target_gain: f64,
    formation_gain: f64,
    max_speed: f64,
    rate: Option<f64>,
    rtol: Option<f64>,
    atol: Option<f64>,
    max_step: Option<f64>,
    barrier_clamp: Option<f64>,
    safe: Option<bool>,
    safe_sigmas: Option<f64>,
    safe_margin: Option<f64>,
    safe_bearing_margin: Option<f64>,
    safe_velocity_error: Option<f64>,
    target_share: Option<f64>,
    formation_gain_far: Option<f64>,
    far_distance: Option<f64>,
    standoff_margin: Option<f64>,
    standoff_gain: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFormationChange {
    at: f64,
    duration: f64,
    edges: Option<Vec<Vec<String>>>,
    desired: Option<f64>,
    lower: Option<f64>,
    upper: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    center: Vec<f64>,
    radius: f64,
    clearance: Option<f64>,
    influence: Option<f64>,
    gain: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVirtualAgent {
    gain: f64,
    position: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    motion: RawMotion,
    position: Option<Vec<f64>>,
    velocity: Option<Vec<f64>>,
    center: Option<Vec<f64>>,
    radius: Option<f64>,
    speed: Option<f64>,
    phase: Option<f64>,
    direction: Option<RawDirection>,
    allow_fast: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAgent {
    id: String,
    position: Vec<f64>,
    standoff: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEdge {
    between: Vec<String>,
    desired: f64,
    lower: f64,
    upper: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoise {
    seed: Option<u64>,
    target_velocity: Option<f64>,
    distance: Option<f64>,
    bearing: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFilter {
    alpha: Option<f64>,
    velocity_alpha: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    every: Option<u64>,
    timeseries: Option<bool>,
    plots: Option<bool>,
    summary_lists: Option<bool>,
}

/// Control parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Control {
    /// K_T (1/(m² s)).
    pub target_gain: f64,
    /// K (m²/s for BLF, 1/(m² s) for QLF).
    pub formation_gain: f64,
    /// u_max (m/s).
    pub max_speed: f64,
    /// BLF domain-policy clamp fraction (see [`Blf`]).
    pub barrier_clamp: f64,
    /// The sampled-data safe mode (`control.safe = true`), if on.
    pub safe: Option<SafeMode>,
    /// Gain scheduling with the target distance (`control.target_share`,
    /// `control.formation_gain_far`, `control.far_distance`); the identity
    /// when none is given.
    pub schedule: GainSchedule,
    /// The barrier on each agent's distance to the target
    /// (`control.standoff_margin`, `control.standoff_gain`), if on.
    pub standoff: Option<StandoffBarrier>,
}

/// The margins of the sampled-data safe mode ([`cordon_core::safe`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafeMode {
    /// z, the margins in standard deviations of the stated noise
    /// (`control.safe_sigmas`, default [`SafeMode::DEFAULT_SIGMAS`]).
    pub sigmas: f64,
    /// The filter's margins: distance `control.safe_margin` or z σ_d,
    /// bearing `control.safe_bearing_margin` or z σ_b, target velocity
    /// z σ_v, velocity error `control.safe_velocity_error` (default 0: the
    /// single integrator's velocity is its command).
    pub margins: Margins,
}

impl SafeMode {
    /// The default z: a Gaussian error exceeds 4σ once in 15,787 draws, and
    /// crossing a bound takes more (see [`cordon_core::safe`]).
    pub const DEFAULT_SIGMAS: f64 = 4.0;
}

/// Output options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputOptions {
    /// Record every n-th instant.
    pub every: usize,
    /// Write the time series.
    pub timeseries: bool,
    /// Write the PNG plots.
    pub plots: bool,
    /// List every edge and agent in `summary.json` (default true; turn off
    /// for formations of millions of agents).
    pub summary_lists: bool,
}

/// A validated scenario: everything needed to run, in library types.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Free-text name (defaults to the file stem).
    pub name: String,
    /// Simulated time (s).
    pub duration: f64,
    /// The law that runs.
    pub law: LawKind,
    /// Gains and speed bound.
    pub control: Control,
    /// Sampled or continuous.
    pub timing: Timing,
    /// Target motion.
    pub target: Target<2>,
    /// Agent ids, in order.
    pub agent_ids: Vec<String>,
    /// Initial positions (m).
    pub initial: Vec<Vec2>,
    /// Agents and graph.
    pub formation: Formation,
    /// Measurement noise, if any.
    pub noise: Option<GaussianNoise>,
    /// Measurement filtering (`[filter]`), if on.
    pub filter: Option<MeasurementFilter>,
    /// Static circular obstacles (`[[obstacles]]`).
    pub obstacles: Vec<ObstacleSite<2>>,
    /// Each obstacle's own radius (m), beside its keep-out radius.
    pub obstacle_radii: Vec<f64>,
    /// Formation changes on the fly (`[[formation_changes]]`), validated
    /// against `formation`, whose bound table they split.
    pub reshape: Option<Reshape>,
    /// The virtual agent the agents track instead of the target
    /// (`[virtual_agent]`): its start (m) and rate K_v (1/s).
    pub virtual_agent: Option<(Vec2, f64)>,
    /// Output options.
    pub output: OutputOptions,
    /// Whether the target speed may reach u_max.
    pub allow_fast_target: bool,
    /// The vehicles, sensors and autopilots of a vehicle run (`[vehicle]`);
    /// `None` for the paper's kinematic model.
    pub vehicle: Option<crate::vehicle::VehicleSetup>,
    /// Two agents closer than this count as colliding (m).
    pub collision_radius: Option<f64>,
}

impl Scenario {
    /// Number of control samples or `None` in continuous mode.
    pub fn steps(&self) -> Option<usize> {
        match self.timing {
            Timing::Sampled { rate } => Some((self.duration * rate).round() as usize),
            Timing::Continuous { .. } => None,
        }
    }

    /// The edge's two agent ids.
    pub fn edge_ids(&self, e: &Edge) -> [&str; 2] {
        [&self.agent_ids[e.a], &self.agent_ids[e.b]]
    }

    /// The BLF law of this scenario: with `barrier_clamp` when sampled,
    /// the exact barrier ([`Blf::EXACT_CLAMP`]) in continuous time.
    pub fn blf(&self) -> Blf {
        Blf {
            target_gain: self.control.target_gain,
            formation_gain: self.control.formation_gain,
            clamp: match self.timing {
                Timing::Sampled { .. } => self.control.barrier_clamp,
                Timing::Continuous { .. } => Blf::EXACT_CLAMP,
            },
        }
    }

    /// The QLF law of this scenario.
    pub fn qlf(&self) -> Qlf {
        Qlf {
            target_gain: self.control.target_gain,
            formation_gain: self.control.formation_gain,
        }
    }

    /// `inner` (BLF or QLF) with the gain schedule and the standoff
    /// barrier of `[control]` (the law itself, bit for bit, when the
    /// scenario has neither).
    pub fn extended<L: Law<2>>(&self, inner: L) -> Extended<L> {
        Extended::new(inner, self.control.schedule)
            .expect("BLF and QLF are pairwise laws")
            .with_standoff(self.control.standoff)
    }

    /// What the agents track: the target, or the virtual agent of
    /// `[virtual_agent]` tracking it.
    pub fn tracked<'t, T: TargetMotion<2>>(&self, target: &'t T) -> VirtualAgent<'t, 2, T> {
        VirtualAgent::new(target, self.virtual_agent)
    }

    /// `inner` with the safe filter of `control.safe`, its period the
    /// control period; `None` when the safe mode is off.
    pub fn safe<L>(&self, inner: L) -> Option<Safe<L>> {
        let m = self.control.safe?;
        let Timing::Sampled { rate } = self.timing else {
            return None;
        };
        Some(Safe::new(inner, 1.0 / rate, self.control.max_speed, m.margins))
    }

    /// Whether the run's closest approach of two agents came within
    /// `collision_radius`; `None` without a radius or without a pair.
    pub fn collided(&self, m: &cordon_core::metrics::Metrics) -> Option<bool> {
        let r = self.collision_radius?;
        Some(m.closest_approach()?.distance < r)
    }

    /// γ = least operating margin / distance-noise std, eq. (dist-bnd-sel);
    /// `None` without edges or without distance noise.
    pub fn gamma(&self) -> Option<f64> {
        let sd = self.noise.map(|n| n.distance).filter(|&s| s > 0.0)?;
        Some(self.formation.least_margin()? / sd)
    }
}

/// Changes applied to the scenario before validation.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// `--law`.
    pub law: Option<LawKind>,
    /// `--seed`: replaces `noise.seed`.
    pub seed: Option<u64>,
    /// `--vary KEY=VALUE` assignments, as (dotted key, TOML value text).
    pub set: Vec<(String, String)>,
    /// `--safe`: sets `control.safe = true`.
    pub safe: bool,
}

impl Overrides {
    /// Whether no override goes through the TOML table (`--seed` is set on
    /// the parsed scenario, so all of u64 is allowed, as in a file).
    fn is_empty(&self) -> bool {
        self.law.is_none() && self.set.is_empty() && !self.safe
    }
}

struct Ctx<'a> {
    text: &'a str,
    source_name: &'a str,
    /// Where `[[agents]]` and `[[edges]]` came from when read from files.
    agents_from: Option<csv_files::Origin>,
    /// Set when the edges are read, which is while they are validated.
    edges_from: std::sync::OnceLock<csv_files::Origin>,
    /// The edges file, resolved.
    edges_path: Option<std::path::PathBuf>,
}

impl<'a> Ctx<'a> {
    fn new(text: &'a str, source_name: &'a str) -> Self {
        Self {
            text,
            source_name,
            agents_from: None,
            edges_from: std::sync::OnceLock::new(),
            edges_path: None,
        }
    }

    fn err(&self, field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
        let field = field.into();
        // An entry read from a file: its file and line.
        for (list, from) in [
            ("agents[", self.agents_from.as_ref()),
            ("edges[", self.edges_from.get()),
        ] {
            let Some(from) = from else { continue };
            let Some(rest) = field.strip_prefix(list) else {
                continue;
            };
            let Some(i) = rest.split(']').next().and_then(|i| i.parse::<usize>().ok()) else {
                continue;
            };
            return ScenarioError {
                line: from.lines.get(i).map(|&l| l as usize),
                column: None,
                source_name: from.name.clone(),
                field,
                message: message.into(),
            };
        }
        let (line, column) = self
            .locate(&field)
            .map(|o| line_col(self.text, o))
            .map_or((None, None), |(l, c)| (Some(l), Some(c)));
        ScenarioError {
            field,
            message: message.into(),
            line,
            column,
            source_name: self.source_name.to_string(),
        }
    }

    /// Byte offset of the deepest part of `field` found in the text. The
    /// spanned parse happens here, on the error path only.
    fn locate(&self, field: &str) -> Option<usize> {
        let root = toml::de::DeTable::parse(self.text).ok()?;
        let mut table = root.get_ref();
        let mut best = None;
        let parts = split_path(field);
        let mut i = 0;
        while i < parts.len() {
            let (key, index) = &parts[i];
            let (k, v) = table.get_key_value(key.as_str())?;
            best = Some(k.span().start);
            let mut value = v;
            if let Some(ix) = index {
                match value.get_ref() {
                    toml::de::DeValue::Array(items) => {
                        let item = items.get(*ix)?;
                        best = Some(item.span().start);
                        value = item;
                    }
                    _ => return best,
                }
            }
            match value.get_ref() {
                toml::de::DeValue::Table(t) => table = t,
                _ => return best,
            }
            i += 1;
        }
        best
    }
}

fn split_path(field: &str) -> Vec<(String, Option<usize>)> {
    field
        .split('.')
        .map(|p| match p.find('[') {
            Some(b) => (p[..b].to_string(), p[b + 1..].trim_end_matches(']').parse().ok()),
            None => (p.to_string(), None),
        })
        .collect()
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
    (line, col)
}

/// The dotted field written on 1-based `line` of `text` (`control.rate`,
/// `agents[2].position`), from the table headers above it.
fn field_at(text: &str, line: usize) -> Option<String> {
    let mut table = String::new();
    let mut counts: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut key = None;
    for (i, l) in text.lines().enumerate().take(line) {
        let t = l.trim();
        if let Some(h) = t.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
            let h = h.trim().to_string();
            let n = counts.entry(h.clone()).or_insert(0);
            table = format!("{h}[{n}]");
            *n += 1;
            key = None;
        } else if let Some(h) = t.strip_prefix('[').and_then(|r| r.split(']').next()) {
            table = h.trim().to_string();
            key = None;
        } else if let Some((k, _)) = t.split_once('=') {
            if i + 1 == line {
                let k = k.trim().trim_matches('"');
                if !k.is_empty() && !k.starts_with('#') {
                    key = Some(k.to_string());
                }
            }
        }
    }
    match key {
        Some(k) if table.is_empty() => Some(k),
        Some(k) => Some(format!("{table}.{k}")),
        None if !table.is_empty() => Some(table),
        None => None,
    }
}

fn toml_error(e: &toml::de::Error, text: &str, source_name: &str) -> ScenarioError {
    let (line, column) = e
        .span()
        .map(|s| line_col(text, s.start))
        .map_or((None, None), |(l, c)| (Some(l), Some(c)));
    let message = e.message().trim().to_string();
    // A missing key's span is the table that lacks it: a header line, or
    // the whole document for a top-level key, which no line holds.
    if let Some(key) = message
        .strip_prefix("missing field `")
        .and_then(|r| r.split('`').next())
    {
        let header = line.filter(|&l| {
            text.lines()
                .nth(l - 1)
                .is_some_and(|t| t.trim_start().starts_with('['))
        });
        let (field, line, column) = match header.and_then(|l| field_at(text, l)) {
            Some(table) => (format!("{table}.{key}"), line, column),
            None => (key.to_string(), None, None),
        };
        return ScenarioError {
            field,
            message: "is required".into(),
            line,
            column,
            source_name: source_name.to_string(),
        };
    }
    ScenarioError {
        field: line.and_then(|l| field_at(text, l)).unwrap_or_default(),
        message,
        line,
        column,
        source_name: source_name.to_string(),
    }
}

/// Applies `key = value` on a TOML table by dotted path; `edges.0.upper`
/// indexes arrays, and an array of tables can also be indexed by name:
/// `agents.A1.standoff` (the agent whose `id` is A1), `edges.A1-A2.lower`
/// (the edge between A1 and A2, either way round).
pub(crate) fn set_path(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{key}` is not a dotted key"));
    }
    // A name in place of an index: resolve it against the array's tables.
    if parts.len() >= 3 && parts[1].parse::<usize>().is_err() {
        if let Some(arr) = table.get(parts[0]).and_then(|v| v.as_array()) {
            if arr.iter().all(|v| v.is_table()) && !arr.is_empty() {
                let ix = element_named(arr, parts[1])
                    .ok_or_else(|| format!("`{}` has no entry named {}", parts[0], parts[1]))?;
                let key = format!("{}.{ix}.{}", parts[0], parts[2..].join("."));
                return set_path(table, &key, value);
            }
        }
    }
    let mut cur = table;
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        if last {
            cur.insert(part.to_string(), value);
            return Ok(());
        }
        let next_is_index = parts[i + 1].parse::<usize>().is_ok();
        let entry = cur
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if next_is_index {
            let ix: usize = parts[i + 1].parse().unwrap_or(0);
            let arr = entry
                .as_array_mut()
                .ok_or_else(|| format!("`{}` is not an array", parts[..=i].join(".")))?;
            let len = arr.len();
            let item = arr
                .get_mut(ix)
                .ok_or_else(|| format!("`{}` has {len} entries, no index {ix}", parts[..=i].join(".")))?;
            if i + 2 == parts.len() {
                *item = value;
                return Ok(());
            }
            // Skip the index part.
            let rest = parts[i + 2..].join(".");
            let t = item
                .as_table_mut()
                .ok_or_else(|| format!("`{}` is not a table", parts[..=i + 1].join(".")))?;
            return set_path(t, &rest, value);
        }
        cur = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{}` is not a table", parts[..=i].join(".")))?;
    }
    Ok(())
}

/// The index of the table in `arr` named `name`: by its `id`, or for an
/// edge by its `between` pair written `A-B` (either order; ids may
/// themselves contain `-`).
fn element_named(arr: &[toml::Value], name: &str) -> Option<usize> {
    arr.iter().position(|v| {
        let t = match v.as_table() {
            Some(t) => t,
            None => return false,
        };
        if t.get("id").and_then(|v| v.as_str()) == Some(name) {
            return true;
        }
        match t.get("between").and_then(|v| v.as_array()).map(|a| a.as_slice()) {
            Some([a, b]) => match (a.as_str(), b.as_str()) {
                (Some(a), Some(b)) => name == format!("{a}-{b}") || name == format!("{b}-{a}"),
                _ => false,
            },
            _ => false,
        }
    })
}

/// Parses a `--vary`/override value as TOML (`0.01`, `true`, `"cw"`, `[1, 2]`);
/// a bare word becomes a string.
pub fn parse_value(text: &str) -> Result<toml::Value, String> {
    let doc = format!("v = {text}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").ok_or_else(|| "empty value".to_string()),
        Err(_)
            if text.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
                && text
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') =>
        {
            Ok(toml::Value::String(text.to_string()))
        }
        Err(_) if text.starts_with(|c: char| c.is_ascii_digit() || c == '+' || c == '-' || c == '.') => Err(
            format!("`{text}` is not a valid number (out of range, or not TOML syntax)"),
        ),
        Err(e) => Err(format!("`{text}` is not a TOML value: {}", e.message().trim())),
    }
}

/// Parses and validates scenario `text`; `source_name` names it in errors
/// and gives the default name.
pub fn load(text: &str, source_name: &str, overrides: &Overrides) -> Result<Scenario, ScenarioError> {
    // A large file's entries in pieces (the same result; see toml_pieces).
    let pieces = if overrides.is_empty() {
        toml_pieces::parse(text)
    } else {
        None
    };
    let raw: RawScenario = match pieces.map_or_else(|| toml::from_str(text), Ok) {
        Ok(r) => r,
        Err(e) => return Err(toml_error(&e, text, source_name)),
    };
    let raw = if overrides.is_empty() {
        raw
    } else {
        let err = |field: &str, message: String| ScenarioError {
            field: field.into(),
            message,
            line: None,
            column: None,
            source_name: source_name.into(),
        };
        let steps = override_steps(overrides).map_err(|(f, m)| err(&f, m))?;
        let base: toml::Table = toml::from_str(text).map_err(|e| toml_error(&e, text, source_name))?;
        let mut table = base.clone();
        for (k, v) in &steps {
            set_path(&mut table, k, v.clone()).map_err(|m| err(k, m))?;
        }
        match RawScenario::deserialize(toml::Value::Table(table)) {
            Ok(r) => r,
            Err(e) => {
                return Err(err(
                    &blame_override(base, &steps),
                    format!("{} (set by an override)", e.message().trim()),
                ))
            }
        }
    };
    let mut raw = raw;
    if let Some(seed) = overrides.seed {
        match raw.noise.as_mut() {
            Some(n) => n.seed = Some(seed),
            None => {
                raw.noise = Some(RawNoise {
                    seed: Some(seed),
                    target_velocity: None,
                    distance: None,
                    bearing: None,
                })
            }
        }
    }
    let mut ctx = Ctx::new(text, source_name);
    read_files(&mut raw, &mut ctx)?;
    validate(raw, &ctx)
}

/// `agents_file` and `edges_file`: their rows become the `[[agents]]` and
/// `[[edges]]` entries, remembered in `ctx` with their lines (see
/// [`csv_files`]).
fn read_files(raw: &mut RawScenario, ctx: &mut Ctx<'_>) -> Result<(), ScenarioError> {
    if raw.agents_file.is_some() && !raw.agents.is_empty() {
        return Err(ctx.err(
            "agents_file",
            "give either agents_file or [[agents]] entries, not both",
        ));
    }
    if raw.edges_file.is_some() && !raw.edges.is_empty() {
        return Err(ctx.err(
            "edges_file",
            "give either edges_file or [[edges]] entries, not both",
        ));
    }
    if let Some(f) = raw.agents_file.take() {
        let (agents, from) = csv_files::agents(&csv_files::resolve(ctx.source_name, &f))?;
        raw.agents = agents;
        ctx.agents_from = Some(from);
    }
    // The edges file is read while the edges are validated (see `explicit`).
    ctx.edges_path = raw
        .edges_file
        .as_ref()
        .map(|f| csv_files::resolve(ctx.source_name, f));
    Ok(())
}

/// The overrides as (dotted key, TOML value) assignments, in the order
/// they apply; an error names the key.
fn override_steps(overrides: &Overrides) -> Result<Vec<(String, toml::Value)>, (String, String)> {
    let mut steps = Vec::new();
    if let Some(law) = overrides.law {
        steps.push(("law".to_string(), toml::Value::String(law.as_str().into())));
    }
    if overrides.safe {
        steps.push(("control.safe".to_string(), toml::Value::Boolean(true)));
    }
    for (key, value) in &overrides.set {
        steps.push((key.clone(), parse_value(value).map_err(|m| (key.clone(), m))?));
    }
    Ok(steps)
}

/// The first assignment after which the scenario no longer deserializes.
fn blame_override(mut table: toml::Table, steps: &[(String, toml::Value)]) -> String {
    for (k, v) in steps {
        if set_path(&mut table, k, v.clone()).is_err()
            || RawScenario::deserialize(toml::Value::Table(table.clone())).is_err()
        {
            return k.clone();
        }
    }
    String::new()
}

/// Every number of a scenario enters here: finite, and at most
/// [`MAX_MAGNITUDE`] in magnitude.
/// Whether `finite` accepts `v`.
#[inline]
fn in_range(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_MAGNITUDE
}

fn finite(ctx: &Ctx, field: &str, v: f64) -> Result<f64, ScenarioError> {
    if !v.is_finite() {
        return Err(ctx.err(field, format!("must be a finite number, got {v}")));
    }
    if v.abs() > MAX_MAGNITUDE {
        return Err(ctx.err(
            field,
            format!(
                "{} is beyond what the laws can square in double precision; \
                 numbers must be at most {MAX_MAGNITUDE:e} in magnitude",
                num(v)
            ),
        ));
    }
    Ok(v)
}

fn positive(ctx: &Ctx, field: &str, v: f64) -> Result<f64, ScenarioError> {
    finite(ctx, field, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(ctx.err(field, format!("must be > 0, got {}", num(v))))
    }
}

fn non_negative(ctx: &Ctx, field: &str, v: f64) -> Result<f64, ScenarioError> {
    finite(ctx, field, v)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(ctx.err(field, format!("must be >= 0, got {}", num(v))))
    }
}

fn vec2(ctx: &Ctx, field: &str, v: Vec<f64>) -> Result<Vec2, ScenarioError> {
    if v.len() != 2 {
        let unit = if field.ends_with("velocity") { "m/s" } else { "m" };
        return Err(ctx.err(
            field,
            format!("expected 2 numbers [x, y] ({unit}), got {}", v.len()),
        ));
    }
    for (i, c) in v.iter().enumerate() {
        finite(ctx, &format!("{field}[{i}]"), *c)?;
    }
    Ok(Vec2::new(v[0], v[1]))
}

/// A position in the plane; with `allow_z` (a vehicle run) three numbers
/// `[x, y, z]` are taken too, and the z returned.
fn plane(ctx: &Ctx, field: &str, v: Vec<f64>, allow_z: bool) -> Result<(Vec2, Option<f64>), ScenarioError> {
    if allow_z && v.len() == 3 {
        for (i, c) in v.iter().enumerate() {
            finite(ctx, &format!("{field}[{i}]"), *c)?;
        }
        return Ok((Vec2::new(v[0], v[1]), Some(v[2])));
    }
    Ok((vec2(ctx, field, v)?, None))
}

fn req_vec2(ctx: &Ctx, field: &str, v: Option<Vec<f64>>, motion: &str) -> Result<Vec2, ScenarioError> {
    vec2(ctx, field, required(ctx, field, v, motion)?)
}

fn required<T>(ctx: &Ctx, field: &str, v: Option<T>, motion: &str) -> Result<T, ScenarioError> {
    v.ok_or_else(|| ctx.err(field, format!("is required for motion = \"{motion}\"")))
}

/// The safe mode of `[control]`: `None` unless `safe = true`; its other
/// keys are refused without it, and in continuous time, where the law is
/// safe as it stands (Theorem 1).
fn safe_mode(
    ctx: &Ctx,
    c: &RawControl,
    noise: Option<&GaussianNoise>,
) -> Result<Option<SafeMode>, ScenarioError> {
    let extras = [
        ("control.safe_sigmas", c.safe_sigmas),
        ("control.safe_margin", c.safe_margin),
        ("control.safe_bearing_margin", c.safe_bearing_margin),
        ("control.safe_velocity_error", c.safe_velocity_error),
    ];
    if c.safe != Some(true) {
        if let Some((name, _)) = extras.iter().find(|(_, v)| v.is_some()) {
            return Err(ctx.err(*name, "applies only with control.safe = true"));
        }
        return Ok(None);
    }
    if c.rate.is_none() {
        return Err(ctx.err(
            "control.safe",
            "applies to sampled runs only (control.rate): in continuous time the BLF law keeps its bounds as it is (Theorem 1)",
        ));
    }
    for (name, v) in extras {
        if let Some(v) = v {
            non_negative(ctx, name, v)?;
        }
    }
    let sigmas = c.safe_sigmas.unwrap_or(SafeMode::DEFAULT_SIGMAS);
    let bearing_margin = c
        .safe_bearing_margin
        .unwrap_or(sigmas * noise.map_or(0.0, |n| n.bearing));
    if bearing_margin > std::f64::consts::PI {
        return Err(ctx.err(
            if c.safe_bearing_margin.is_some() {
                "control.safe_bearing_margin"
            } else {
                "control.safe_sigmas"
            },
            format!(
                "gives a bearing margin of {} rad, more than pi",
                num(bearing_margin)
            ),
        ));
    }
    Ok(Some(SafeMode {
        sigmas,
        margins: Margins {
            distance: c
                .safe_margin
                .unwrap_or(sigmas * noise.map_or(0.0, |n| n.distance)),
            bearing: bearing_margin,
            target_velocity: sigmas * noise.map_or(0.0, |n| n.target_velocity),
            velocity_error: c.safe_velocity_error.unwrap_or(0.0),
        },
    }))
}

/// The measurement filter of `[filter]`: α (default
/// [`FILTER_DEFAULT_ALPHA`]) and the target-velocity weight (default
/// [`FILTER_DEFAULT_VELOCITY_ALPHA`]), each in (0, 1]; sampled kinematic
/// runs only.
fn measurement_filter(
    ctx: &Ctx,
    raw: &RawScenario,
    vehicle_on: bool,
) -> Result<Option<MeasurementFilter>, ScenarioError> {
    let Some(f) = &raw.filter else {
        return Ok(None);
    };
    if vehicle_on {
        return Err(ctx.err(
            "filter",
            "does not apply to a vehicle run: its estimator ([estimator]) filters the sensors",
        ));
    }
    if raw.control.rate.is_none() {
        return Err(ctx.err(
            "filter",
            "filters control samples: it needs sampled-data control (control.rate)",
        ));
    }
    let alpha = f.alpha.unwrap_or(FILTER_DEFAULT_ALPHA);
    let velocity_alpha = f.velocity_alpha.unwrap_or(FILTER_DEFAULT_VELOCITY_ALPHA);
    MeasurementFilter::new(alpha, velocity_alpha)
        .map_err(|e| {
            ctx.err(
                format!("filter.{}", e.name),
                format!("must be in (0, 1], got {}", num(e.value)),
            )
        })
        .map(Some)
}

/// `filter.alpha` when not given: the filtered distance error's spread is
/// about half the measurement's ([`MeasurementFilter::noise_ratio`]).
pub const FILTER_DEFAULT_ALPHA: f64 = 0.3;
/// `filter.velocity_alpha` when not given: at 100 Hz a time constant of
/// about 0.1 s.
pub const FILTER_DEFAULT_VELOCITY_ALPHA: f64 = 0.1;

/// The gain schedule of `[control]` (see [`cordon_core::schedule`]):
/// `target_share` β in (0, 1); `formation_gain_far` (m²/s) reached
/// `far_distance` (m, default [`DEFAULT_FAR_DISTANCE`]) beyond the standoff
/// circle.
fn gain_schedule(ctx: &Ctx, c: &RawControl) -> Result<GainSchedule, ScenarioError> {
    let mut g = GainSchedule::identity(c.max_speed);
    if let Some(b) = c.target_share {
        finite(ctx, "control.target_share", b)?;
        if !(b > 0.0 && b < 1.0) {
            return Err(ctx.err(
                "control.target_share",
                format!("must be in (0, 1) (a share of max_speed), got {}", num(b)),
            ));
        }
        g.target_share = Some(b);
    }
    if c.far_distance.is_some() && c.formation_gain_far.is_none() {
        return Err(ctx.err(
            "control.far_distance",
            "applies only with control.formation_gain_far",
        ));
    }
    if let Some(k) = c.formation_gain_far {
        let k = positive(ctx, "control.formation_gain_far", k)?;
        g.formation_factor = k / c.formation_gain;
        g.far = positive(
            ctx,
            "control.far_distance",
            c.far_distance.unwrap_or(DEFAULT_FAR_DISTANCE),
        )?;
    }
    Ok(g)
}

/// `[[obstacles]]`: each `center` (m), `radius` (m, > 0), `clearance` (m,
/// ≥ 0, default 0), `influence` (m, beyond radius + clearance, default
/// [`DEFAULT_OBSTACLE_REACH`] beyond it) and `gain` (1/s, default
/// [`DEFAULT_OBSTACLE_GAIN`]); sampled kinematic runs only, every agent
/// starting outside every keep-out disc.
fn obstacles_of(
    ctx: &Ctx,
    raw: &RawScenario,
    initial: &[Vec2],
    ids: &[String],
) -> Result<(Vec<ObstacleSite<2>>, Vec<f64>), ScenarioError> {
    if raw.obstacles.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    if raw.vehicle.is_some() {
        return Err(ctx.err("obstacles", "applies to kinematic runs only (no [vehicle])"));
    }
    if raw.control.rate.is_none() {
        return Err(ctx.err("obstacles", "obstacles need sampled-data control (control.rate)"));
    }
    let (mut sites, mut radii) = (Vec::new(), Vec::new());
    for (i, o) in raw.obstacles.iter().enumerate() {
        let f = |k: &str| format!("obstacles[{i}].{k}");
        let center = vec2(ctx, &f("center"), o.center.clone())?;
        let radius = positive(ctx, &f("radius"), o.radius)?;
        let clearance = non_negative(ctx, &f("clearance"), o.clearance.unwrap_or(0.0))?;
        let keep_out = radius + clearance;
        let influence = match o.influence {
            Some(v) => {
                let v = positive(ctx, &f("influence"), v)?;
                if v <= keep_out {
                    return Err(ctx.err(
                        f("influence"),
                        format!(
                            "must be beyond radius + clearance = {} m, got {}",
                            num(keep_out),
                            num(v)
                        ),
                    ));
                }
                v
            }
            None => keep_out + DEFAULT_OBSTACLE_REACH,
        };
        let gain = positive(ctx, &f("gain"), o.gain.unwrap_or(DEFAULT_OBSTACLE_GAIN))?;
        for (id, p) in ids.iter().zip(initial) {
            let d = (p - center).norm();
            if d <= keep_out {
                return Err(ctx.err(
                    f("center"),
                    format!(
                        "agent {id} starts {} m from its centre, inside radius + clearance = {} m",
                        num(d),
                        num(keep_out)
                    ),
                ));
            }
        }
        sites.push(ObstacleSite {
            center,
            obstacle: Obstacle {
                keep_out,
                influence,
                gain,
            },
        });
        radii.push(radius);
    }
    Ok((sites, radii))
}

/// `[[formation_changes]]`: each `at` (s, before the run ends), `duration`
/// (s, ≥ 0), `edges` (pairs of agent ids; every edge when absent), and new
/// `desired`, `lower`, `upper` (m; a bound not given keeps its value, the
/// desired distance defaults to the middle of the new bounds). A bound may
/// move inward at up to u_max / 2 (see [`cordon_core::reshape`]). Sampled
/// kinematic runs only.
fn formation_changes(
    ctx: &Ctx,
    raw: &RawScenario,
    formation: Formation,
    ids: &[String],
    duration: f64,
    max_speed: f64,
) -> Result<(Formation, Option<Reshape>), ScenarioError> {
    if raw.formation_changes.is_empty() {
        return Ok((formation, None));
    }
    if raw.vehicle.is_some() {
        return Err(ctx.err(
            "formation_changes",
            "applies to kinematic runs only (no [vehicle])",
        ));
    }
    if raw.control.rate.is_none() {
        return Err(ctx.err(
            "formation_changes",
            "formation changes need sampled-data control (control.rate)",
        ));
    }
    let index: std::collections::HashMap<&str, usize> =
        ids.iter().enumerate().map(|(i, id)| (id.as_str(), i)).collect();
    let mut edge_of = std::collections::HashMap::new();
    for (e, edge) in formation.edges().iter().enumerate() {
        edge_of.insert((edge.a.min(edge.b), edge.a.max(edge.b)), e);
    }
    let mut changes = Vec::with_capacity(raw.formation_changes.len());
    for (i, c) in raw.formation_changes.iter().enumerate() {
        let f = |k: &str| format!("formation_changes[{i}].{k}");
        let at = non_negative(ctx, &f("at"), c.at)?;
        if at >= duration {
            return Err(ctx.err(
                f("at"),
                format!(
                    "starts at {} s, not before the run ends ({} s)",
                    num(at),
                    num(duration)
                ),
            ));
        }
        let span = non_negative(ctx, &f("duration"), c.duration)?;
        let mut edges = Vec::new();
        for (j, pair) in c.edges.iter().flatten().enumerate() {
            let field = format!("formation_changes[{i}].edges[{j}]");
            let [a, b] = pair.as_slice() else {
                return Err(ctx.err(field, format!("must name two agents, got {}", pair.len())));
            };
            let find = |id: &String| {
                index
                    .get(id.as_str())
                    .copied()
                    .ok_or_else(|| ctx.err(field.clone(), format!("no agent with id {id:?}")))
            };
            let (ia, ib) = (find(a)?, find(b)?);
            let Some(&e) = edge_of.get(&(ia.min(ib), ia.max(ib))) else {
                return Err(ctx.err(field, format!("no edge between {a} and {b}")));
            };
            edges.push(e);
        }
        if c.edges.as_ref().is_some_and(|e| e.is_empty()) {
            return Err(ctx.err(f("edges"), "is empty: leave it out to change every edge"));
        }
        changes.push(Change {
            start: at,
            duration: span,
            edges,
            desired: c.desired,
            lower: c.lower,
            upper: c.upper,
        });
    }
    let limit = 0.5 * max_speed;
    let ends: Vec<[usize; 2]> = formation.edges().iter().map(|e| [e.a, e.b]).collect();
    let name = |e: usize| format!("{}-{}", ids[ends[e][0]], ids[ends[e][1]]);
    Reshape::new(formation, &changes, limit)
        .map(|(f, r)| (f, Some(r)))
        .map_err(|e| match e {
            ReshapeError::BadTime { change, field, value } => ctx.err(
                format!(
                    "formation_changes[{change}].{}",
                    if field == "start" { "at" } else { field }
                ),
                format!("must be a finite number >= 0 (s), got {}", num(value)),
            ),
            ReshapeError::Empty { change } => ctx.err(
                format!("formation_changes[{change}]"),
                "gives no desired, lower or upper: nothing changes",
            ),
            ReshapeError::UnknownEdge { change, edge, .. } => ctx.err(
                format!("formation_changes[{change}].edges"),
                format!("edge {edge} does not exist"),
            ),
            ReshapeError::Overlap {
                change,
                other,
                edge,
                until,
            } => ctx.err(
                format!("formation_changes[{change}].at"),
                format!(
                    "edge {} is still moving under formation_changes[{other}] until {} s",
                    name(edge),
                    num(until)
                ),
            ),
            ReshapeError::Bounds { change, edge, source } => ctx.err(
                format!("formation_changes[{change}]"),
                format!("the new values of edge {}: {source}", name(edge)),
            ),
            ReshapeError::TooFast {
                change,
                edge,
                bound,
                delta,
                duration,
                speed,
                limit,
                needed,
            } => ctx.err(
                format!("formation_changes[{change}].duration"),
                format!(
                    "the {bound} bound of edge {} moves inward at up to {} m/s (1.5 x {} m over {} s), \
                     more than u_max / 2 = {} m/s; give a duration of at least {} s",
                    name(edge),
                    num(round4(speed)),
                    num(round4(delta)),
                    num(duration),
                    num(limit),
                    num((needed * 1e3 - 1e-6).ceil() / 1e3)
                ),
            ),
        })
}

/// `x` to four decimals, for messages.
fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

/// How far beyond its keep-out disc an obstacle acts by default (m).
pub const DEFAULT_OBSTACLE_REACH: f64 = 2.0;
/// An obstacle's gain K_o by default (1/s).
pub const DEFAULT_OBSTACLE_GAIN: f64 = 0.01;

/// `control.far_distance` when not given (m).
pub const DEFAULT_FAR_DISTANCE: f64 = 10.0;

fn validate(raw: RawScenario, ctx: &Ctx) -> Result<Scenario, ScenarioError> {
    let duration = positive(ctx, "duration", raw.duration)?;
    if duration < 1e-9 {
        return Err(ctx.err("duration", format!("must be at least 1e-9 s, got {duration:e}")));
    }
    let law = raw.law.unwrap_or(LawKind::Blf);
    let c = &raw.control;
    let mut control = Control {
        safe: None,
        target_gain: positive(ctx, "control.target_gain", c.target_gain)?,
        formation_gain: positive(ctx, "control.formation_gain", c.formation_gain)?,
        max_speed: positive(ctx, "control.max_speed", c.max_speed)?,
        barrier_clamp: match c.barrier_clamp {
            None => Blf::DEFAULT_CLAMP,
            Some(v) => {
                finite(ctx, "control.barrier_clamp", v)?;
                if !(1e-9..0.5).contains(&v) {
                    return Err(ctx.err(
                        "control.barrier_clamp",
                        format!("must be in [1e-9, 0.5), got {}", num(v)),
                    ));
                }
                v
            }
        },
        schedule: GainSchedule::identity(1.0),
        standoff: None,
    };
    control.schedule = gain_schedule(ctx, c)?;
    if c.standoff_gain.is_some() && c.standoff_margin.is_none() {
        return Err(ctx.err(
            "control.standoff_gain",
            "applies only with control.standoff_margin",
        ));
    }
    if let Some(m) = c.standoff_margin {
        control.standoff = Some(StandoffBarrier {
            margin: positive(ctx, "control.standoff_margin", m)?,
            gain: positive(
                ctx,
                "control.standoff_gain",
                c.standoff_gain.unwrap_or(control.formation_gain),
            )?,
        });
    }
    if raw.vehicle.is_some() {
        let extension = [
            ("control.target_share", c.target_share.is_some()),
            ("control.formation_gain_far", c.formation_gain_far.is_some()),
            ("control.standoff_margin", c.standoff_margin.is_some()),
            ("virtual_agent", raw.virtual_agent.is_some()),
        ];
        if let Some((name, _)) = extension.iter().find(|(_, on)| *on) {
            return Err(ctx.err(*name, "applies to kinematic runs only (no [vehicle])"));
        }
    }
    if c.rate.is_none() && c.barrier_clamp.is_some() {
        return Err(ctx.err(
            "control.barrier_clamp",
            "applies to sampled runs only (control.rate): continuous time integrates the exact barrier",
        ));
    }
    let timing = match c.rate {
        Some(rate) => {
            let rate = positive(ctx, "control.rate", rate)?;
            for (name, v) in [
                ("control.rtol", c.rtol),
                ("control.atol", c.atol),
                ("control.max_step", c.max_step),
            ] {
                if v.is_some() {
                    return Err(ctx.err(
                        name,
                        "applies only to continuous-time runs (without control.rate)",
                    ));
                }
            }
            if (duration * rate).round() < 1.0 {
                return Err(ctx.err(
                    "control.rate",
                    format!("duration * rate = {} gives no control step", num(duration * rate)),
                ));
            }
            if (duration * rate).round() > MAX_STEPS {
                return Err(ctx.err(
                    "control.rate",
                    format!(
                        "duration * rate = {:.3e} steps, more than the limit of {MAX_STEPS:e}",
                        duration * rate
                    ),
                ));
            }
            Timing::Sampled { rate }
        }
        None => {
            let max_step = match c.max_step {
                Some(v) => positive(ctx, "control.max_step", v)?,
                None => (duration / 1000.0).min(0.1),
            };
            let least_steps = duration / max_step;
            if least_steps > 1e7 {
                return Err(ctx.err(
                    "control.max_step",
                    format!(
                        "duration / max_step = {least_steps:.3e} solver steps at least, above the limit of 10^7; \
                         set a larger control.max_step or use sampled control (control.rate)"
                    ),
                ));
            }
            Timing::Continuous {
                max_step,
                rtol: match c.rtol {
                    Some(v) => positive(ctx, "control.rtol", v)?,
                    None => 1e-8,
                },
                atol: match c.atol {
                    Some(v) => positive(ctx, "control.atol", v)?,
                    None => 1e-10,
                },
            }
        }
    };

    let t = &raw.target;
    // Which keys each motion takes; any other present key is an error.
    let present = [
        ("position", t.position.is_some()),
        ("velocity", t.velocity.is_some()),
        ("center", t.center.is_some()),
        ("radius", t.radius.is_some()),
        ("speed", t.speed.is_some()),
        ("phase", t.phase.is_some()),
        ("direction", t.direction.is_some()),
    ];
    let (motion_name, allowed): (&str, &[&str]) = match t.motion {
        RawMotion::Stationary => ("stationary", &["position"]),
        RawMotion::Straight => ("straight", &["position", "velocity"]),
        RawMotion::Circle => ("circle", &["center", "radius", "speed", "phase", "direction"]),
    };
    for (key, is_set) in present {
        if is_set && !allowed.contains(&key) {
            return Err(ctx.err(
                format!("target.{key}"),
                format!("does not apply to motion = \"{motion_name}\""),
            ));
        }
    }
    let vehicle_on = raw.vehicle.is_some();
    // A vehicle run's target may carry a z: its altitude (m).
    let mut target_z = None;
    let mut target_point = |field: &str, v: Option<Vec<f64>>, motion: &str| -> Result<Vec2, ScenarioError> {
        let (p, z) = plane(ctx, field, required(ctx, field, v, motion)?, vehicle_on)?;
        target_z = z;
        Ok(p)
    };
    let target = match t.motion {
        RawMotion::Stationary => Target::Stationary {
            position: target_point("target.position", t.position.clone(), "stationary")?,
        },
        RawMotion::Straight => Target::Straight {
            position: target_point("target.position", t.position.clone(), "straight")?,
            velocity: req_vec2(ctx, "target.velocity", t.velocity.clone(), "straight")?,
        },
        RawMotion::Circle => Target::Circle {
            center: target_point("target.center", t.center.clone(), "circle")?,
            radius: positive(
                ctx,
                "target.radius",
                required(ctx, "target.radius", t.radius, "circle")?,
            )?,
            speed: positive(
                ctx,
                "target.speed",
                required(ctx, "target.speed", t.speed, "circle")?,
            )?,
            // An angle far from zero would swallow the motion's increments
            // (at 1e17 rad one ulp is 16 rad): taken modulo 2 pi.
            phase: {
                let p = t.phase.unwrap_or(0.0);
                if !p.is_finite() {
                    return Err(ctx.err("target.phase", format!("must be a finite number, got {p}")));
                }
                if p.abs() > std::f64::consts::TAU {
                    p.rem_euclid(std::f64::consts::TAU)
                } else {
                    p
                }
            },
            direction: match t.direction.unwrap_or(RawDirection::Ccw) {
                RawDirection::Ccw => Direction::Ccw,
                RawDirection::Cw => Direction::Cw,
            },
        },
    };
    let allow_fast_target = t.allow_fast.unwrap_or(false);
    let target_speed = target.max_speed();
    if target_speed >= control.max_speed && !allow_fast_target {
        let field = if t.motion == RawMotion::Circle {
            "target.speed"
        } else {
            "target.velocity"
        };
        return Err(ctx.err(
            field,
            format!(
                "target speed {} m/s is at or above control.max_speed = {} m/s, so the agents cannot keep up \
                 (Theorem 1 needs |v_T| < u_max); set target.allow_fast = true to run it anyway",
                num(target_speed),
                num(control.max_speed)
            ),
        ));
    }

    // Agents and edges: explicit lists, or a generator.
    let (agent_ids, initial, standoffs, edges) = match &raw.formation {
        Some(g) => {
            if !raw.agents.is_empty() {
                return Err(ctx.err(
                    "agents",
                    "give either [[agents]] and [[edges]] or a [formation] generator, not both",
                ));
            }
            if !raw.edges.is_empty() || raw.edges_file.is_some() {
                return Err(ctx.err(
                    "edges",
                    "give either [[agents]] and [[edges]] or a [formation] generator, not both",
                ));
            }
            let center = target.position(0.0);
            generate::build(g, center).map_err(|(field, msg)| ctx.err(format!("formation.{field}"), msg))?
        }
        None => {
            let parts = explicit(ctx, &raw)?;
            let bytes = explicit_bytes(parts.1.len(), &parts.3);
            crate::limits::check_memory(bytes).map_err(|m| ctx.err("agents", m))?;
            parts
        }
    };
    let formation = Formation::new(standoffs, edges).map_err(|e| formation_error(ctx, &raw, e))?;

    let filter = measurement_filter(ctx, &raw, vehicle_on)?;
    let (formation, reshape) = formation_changes(ctx, &raw, formation, &agent_ids, duration, c.max_speed)?;
    let (obstacles, obstacle_radii) = obstacles_of(ctx, &raw, &initial, &agent_ids)?;
    let virtual_agent = match &raw.virtual_agent {
        None => None,
        Some(v) => {
            let gain = positive(ctx, "virtual_agent.gain", v.gain)?;
            let start = match &v.position {
                Some(p) => vec2(ctx, "virtual_agent.position", p.clone())?,
                // The agents' centroid (validated below with the agents).
                None => {
                    let ps: Vec<Vec2> = raw
                        .agents
                        .iter()
                        .filter(|a| a.position.len() >= 2)
                        .map(|a| Vec2::new(a.position[0], a.position[1]))
                        .collect();
                    if ps.is_empty() {
                        return Err(ctx.err(
                            "virtual_agent.position",
                            "is required when the agents come from a [formation] generator",
                        ));
                    }
                    ps.iter().fold(Vec2::zeros(), |a, p| a + p) / ps.len() as f64
                }
            };
            let speed = VirtualAgent::new(&target, Some((start, gain))).max_speed();
            if speed >= control.max_speed && !allow_fast_target {
                return Err(ctx.err(
                    "virtual_agent.gain",
                    format!(
                        "gives the virtual agent a peak speed of {} m/s (target speed + gain x its start's distance from the target), at or above control.max_speed = {} m/s; lower the gain",
                        num(speed),
                        num(control.max_speed)
                    ),
                ));
            }
            Some((start, gain))
        }
    };
    let noise = match &raw.noise {
        None => None,
        Some(_) if vehicle_on => {
            return Err(ctx.err(
                "noise",
                "does not apply to a vehicle run: its sensors' errors are set in [sensors]",
            ))
        }
        // A [noise] without any noise (only a seed, as `--seed` gives) has
        // no effect, in continuous time too.
        Some(n)
            if c.rate.is_none()
                && [n.distance, n.bearing, n.target_velocity]
                    .iter()
                    .all(|v| v.unwrap_or(0.0) == 0.0) =>
        {
            None
        }
        Some(n) => {
            if c.rate.is_none() {
                return Err(ctx.err(
                    "noise",
                    "measurement noise needs sampled-data control: set control.rate",
                ));
            }
            Some(GaussianNoise {
                seed: n.seed.unwrap_or(0),
                distance: non_negative(ctx, "noise.distance", n.distance.unwrap_or(0.0))?,
                bearing: non_negative(ctx, "noise.bearing", n.bearing.unwrap_or(0.0))?,
                target_velocity: non_negative(
                    ctx,
                    "noise.target_velocity",
                    n.target_velocity.unwrap_or(0.0),
                )?,
            })
        }
    };

    control.safe = safe_mode(ctx, c, noise.as_ref())?;

    if law == LawKind::Blf {
        for (i, e) in formation.edges().iter().enumerate() {
            let d = (initial[e.a] - initial[e.b]).norm();
            if !e.bounds.contains(d) {
                let field = if raw.formation.is_some() {
                    "formation".to_string()
                } else {
                    format!("edges[{i}]")
                };
                return Err(ctx.err(
                    field,
                    format!(
                        "initial distance {} m between {} and {} is outside (lower, upper) = {}; \
                         the BLF law needs every edge to start inside its bounds (Theorem 1)",
                        num(d),
                        agent_ids[e.a],
                        agent_ids[e.b],
                        crate::show::pair(e.bounds.lower, e.bounds.upper)
                    ),
                ));
            }
        }
    }

    if law == LawKind::Blf {
        let k = control.formation_gain;
        let clamp = if c.rate.is_some() {
            control.barrier_clamp
        } else {
            Blf::EXACT_CLAMP
        };
        if let Some((i, e)) = formation
            .edges()
            .iter()
            .enumerate()
            .find(|(_, e)| !barrier_fits(&e.bounds, k, clamp))
        {
            let field = if raw.formation.is_some() {
                "formation".to_string()
            } else {
                format!("edges[{i}].lower")
            };
            return Err(ctx.err(
                field,
                format!(
                    "the bounds {} about {} with control.formation_gain = {} put the BLF term beyond double \
                     precision near the bounds; widen the bounds or lower the gain",
                    crate::show::pair(e.bounds.lower, e.bounds.upper),
                    num(e.bounds.desired),
                    num(k)
                ),
            ));
        }
    }

    let output = match &raw.output {
        None => OutputOptions {
            every: 1,
            timeseries: true,
            plots: true,
            summary_lists: true,
        },
        Some(o) => OutputOptions {
            every: match o.every {
                None => 1,
                Some(0) => return Err(ctx.err("output.every", "must be >= 1, got 0")),
                Some(v) => usize::try_from(v).map_err(|_| ctx.err("output.every", "is too large"))?,
            },
            timeseries: o.timeseries.unwrap_or(true),
            plots: o.plots.unwrap_or(true),
            summary_lists: o.summary_lists.unwrap_or(true),
        },
    };

    if output.timeseries {
        if let Some(steps) = match timing {
            Timing::Sampled { rate } => Some((duration * rate).round()),
            Timing::Continuous { .. } => None,
        } {
            let rows = steps / output.every as f64 + 2.0;
            let columns = 4.0 + 5.0 * formation.len() as f64 + formation.edges().len() as f64;
            let bytes = rows * columns * 19.0;
            if bytes > MAX_TIMESERIES_BYTES {
                return Err(ctx.err(
                    "output.every",
                    format!(
                        "timeseries.csv would be about {:.0} GB; set a larger output.every or output.timeseries = false",
                        bytes / 1e9
                    ),
                ));
            }
        }
    }

    let name = match raw.name {
        Some(n) if n.chars().count() > MAX_NAME_CHARS => {
            return Err(ctx.err(
                "name",
                format!(
                    "is {} characters long, more than {MAX_NAME_CHARS}",
                    n.chars().count()
                ),
            ))
        }
        Some(n) if n.chars().any(|c| c.is_control() || is_format_char(c)) => {
            return Err(ctx.err("name", "must not contain control or invisible format characters"))
        }
        Some(n) => n,
        None => std::path::Path::new(ctx.source_name)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into()),
    };
    let sections = crate::vehicle::RawSections {
        vehicle: raw.vehicle.as_ref(),
        sensors: raw.sensors.as_ref(),
        estimator: raw.estimator.as_ref(),
        wind: raw.wind.as_ref(),
    };
    if !vehicle_on {
        for (name, present) in [
            ("sensors", sections.sensors.is_some()),
            ("estimator", sections.estimator.is_some()),
            ("wind", sections.wind.is_some()),
        ] {
            if present {
                return Err(ctx.err(name, "applies to vehicle runs only: add a [vehicle] section"));
            }
        }
    }
    let vehicle = match vehicle_on {
        false => None,
        true => {
            let agent_z: Vec<Option<f64>> = if raw.formation.is_some() {
                vec![None; initial.len()]
            } else {
                raw.agents
                    .iter()
                    .map(|a| (a.position.len() == 3).then(|| a.position[2]))
                    .collect()
            };
            let rate = match timing {
                Timing::Sampled { rate } => Some(rate),
                Timing::Continuous { .. } => None,
            };
            Some(
                crate::vehicle::build(
                    &sections,
                    rate,
                    control.max_speed,
                    duration,
                    &initial,
                    &agent_z,
                    &target,
                    target_z,
                )
                .map_err(|(f, m)| ctx.err(f, m))?,
            )
        }
    };
    let collision_radius = match raw.collision_radius {
        Some(r) => Some(positive(ctx, "collision_radius", r)?),
        None => None,
    };
    if let Some(sb) = control.standoff {
        let least = formation
            .standoffs()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if sb.margin >= least {
            return Err(ctx.err(
                "control.standoff_margin",
                format!(
                    "must be below every standoff radius (the least is {} m), got {}",
                    num(least),
                    num(sb.margin)
                ),
            ));
        }
    }
    Ok(Scenario {
        obstacles,
        obstacle_radii,
        reshape,
        virtual_agent,
        filter,
        vehicle,
        collision_radius,
        name,
        duration,
        law,
        control,
        timing,
        target,
        agent_ids,
        initial,
        formation,
        noise,
        output,
        allow_fast_target,
    })
}

type Parts = (Vec<String>, Vec<Vec2>, Vec<f64>, Vec<Edge>);

fn explicit(ctx: &Ctx, raw: &RawScenario) -> Result<Parts, ScenarioError> {
    if raw.agents.is_empty() {
        return Err(ctx.err(
            "agents",
            "at least one [[agents]] entry (or a [formation] generator) is required",
        ));
    }
    use rayon::prelude::*;
    let vehicle_on = raw.vehicle.is_some();
    // Each entry on its own first, in parallel (a million agents from a
    // file), then the ids in order up to the first entry that failed; that
    // entry is then validated in full, so the error is the one a pass in
    // order gives.
    let checked: Vec<Option<(Vec2, f64)>> = raw
        .agents
        .par_iter()
        .map(|a| agent_alone(a, vehicle_on))
        .collect();
    let bad = checked.iter().position(Option::is_none);
    // The edges file is read while the ids are indexed.
    let (index, edges_file) = rayon::join(
        || {
            let mut index: rustc_hash::FxHashMap<&str, usize> =
                rustc_hash::FxHashMap::with_capacity_and_hasher(raw.agents.len(), Default::default());
            for (i, a) in raw.agents[..bad.unwrap_or(raw.agents.len())].iter().enumerate() {
                if let Some(first) = index.insert(a.id.as_str(), i) {
                    return Err(duplicate_id(ctx, i, a, first));
                }
            }
            Ok(index)
        },
        || {
            ctx.edges_path
                .as_deref()
                .filter(|_| bad.is_none())
                .map(csv_files::open_edges)
        },
    );
    let index = index?;
    if let Some(i) = bad {
        return Err(agent_entry(ctx, &index, i, &raw.agents[i], vehicle_on)
            .expect_err("an entry that fails alone fails in full"));
    }
    let ids: Vec<String> = raw.agents.par_iter().map(|a| a.id.clone()).collect();
    let initial: Vec<Vec2> = checked.iter().map(|c| c.expect("checked").0).collect();
    let standoffs: Vec<f64> = checked.iter().map(|c| c.expect("checked").1).collect();
    let mut edges = Vec::with_capacity(raw.edges.len());
    match &ctx.edges_path {
        // Rows from a file go straight into edges, validated as they come.
        Some(path) => {
            let file = match edges_file {
                Some(file) => file?,
                None => csv_files::open_edges(path)?,
            };
            let (read, from) = csv_files::edges(file, |near: &mut Near, i, between, values| {
                edge_entry(
                    ctx,
                    |end, id| near.find(&ids, &index, end, id),
                    i,
                    between,
                    values,
                )
            })?;
            edges = read;
            let _ = ctx.edges_from.set(from);
        }
        None => {
            for (i, e) in raw.edges.iter().enumerate() {
                let [a, b] = e.between.as_slice() else {
                    return Err(ctx.err(
                        format!("edges[{i}].between"),
                        format!("expected 2 agent ids, got {}", e.between.len()),
                    ));
                };
                edges.push(edge_entry(
                    ctx,
                    |_, id| index.get(id).copied(),
                    i,
                    [a, b],
                    [e.desired, e.lower, e.upper],
                )?);
            }
        }
    }
    // Each edge's time-series column `d_A-B` must be unique (ids may hold
    // '-'; without one, distinct pairs give distinct columns).
    let dashes = ids.iter().any(|id| id.contains('-'));
    let mut columns = std::collections::HashMap::with_capacity(if dashes { edges.len() } else { 0 });
    for (i, e) in edges.iter().enumerate().filter(|_| dashes) {
        if let Some(first) = columns.insert(format!("{}-{}", ids[e.a], ids[e.b]), i) {
            return Err(ctx.err(
                format!("edges[{i}].between"),
                format!(
                    "gives the same time-series column d_{}-{} as edges[{first}]; rename an agent",
                    ids[e.a], ids[e.b]
                ),
            ));
        }
    }
    Ok((ids, initial, standoffs, edges))
}

/// Agent entry `a`'s position (m) and standoff (m) when every check of the
/// entry on its own passes (its id's form, its position and standoff), or
/// `None`; whether its id is new is checked apart.
fn agent_alone(a: &RawAgent, vehicle_on: bool) -> Option<(Vec2, f64)> {
    let id_ok = !a.id.trim().is_empty()
        && !a.id.chars().any(|c| c.is_control() || is_format_char(c))
        && !matches!(a.id.as_str(), "target" | "t" | "W");
    let p = &a.position;
    let at_ok = (p.len() == 2 || (vehicle_on && p.len() == 3)) && p.iter().all(|&c| in_range(c));
    let standoff_ok = in_range(a.standoff) && a.standoff > 0.0;
    (id_ok && at_ok && standoff_ok).then(|| (Vec2::new(p[0], p[1]), a.standoff))
}

fn duplicate_id(ctx: &Ctx, i: usize, a: &RawAgent, first: usize) -> ScenarioError {
    ctx.err(
        format!("agents[{i}].id"),
        format!("\"{}\" is already the id of agents[{first}]", a.id),
    )
}

/// Agent entry `i`, validated in full against the ids before it (`index`):
/// its position (m) and standoff (m), or the first thing wrong with it.
fn agent_entry(
    ctx: &Ctx,
    index: &rustc_hash::FxHashMap<&str, usize>,
    i: usize,
    a: &RawAgent,
    vehicle_on: bool,
) -> Result<(Vec2, f64), ScenarioError> {
    if a.id.trim().is_empty() {
        return Err(ctx.err(format!("agents[{i}].id"), "must not be empty"));
    }
    if a.id.chars().any(char::is_control) {
        return Err(ctx.err(
            format!("agents[{i}].id"),
            "must not contain control characters (newlines, tabs)",
        ));
    }
    if let Some(c) = a.id.chars().find(|&c| is_format_char(c)) {
        return Err(ctx.err(
            format!("agents[{i}].id"),
            format!(
                "contains the invisible format character U+{:04X}; ids that look the same must be the same",
                c as u32
            ),
        ));
    }
    if a.id == "target" || a.id == "t" || a.id == "W" {
        return Err(ctx.err(
            format!("agents[{i}].id"),
            format!("\"{}\" is reserved (it names a time-series column)", a.id),
        ));
    }
    if let Some(&first) = index.get(a.id.as_str()) {
        return Err(duplicate_id(ctx, i, a, first));
    }
    let p = plane(
        ctx,
        &format!("agents[{i}].position"),
        a.position.clone(),
        vehicle_on,
    )?
    .0;
    let r = positive(ctx, &format!("agents[{i}].standoff"), a.standoff)?;
    Ok((p, r))
}

/// Where the agents of the last edge row were found: rows of a data file
/// often name the agents after the last row's (a ring's, a file sorted by
/// its first column). Those are checked first, in the id list in index
/// order, before the map of every id. (Ids are unique, so the index found
/// is the map's.)
#[derive(Default)]
struct Near {
    last: [Option<usize>; 2],
}

impl Near {
    /// The index of the agent named `id` at end `end` (0 or 1) of a row;
    /// `ids` in index order, `index` the map of every id.
    fn find(
        &mut self,
        ids: &[String],
        index: &rustc_hash::FxHashMap<&str, usize>,
        end: usize,
        id: &str,
    ) -> Option<usize> {
        let found = self.last[end]
            .and_then(|l| {
                [l + 1, l]
                    .into_iter()
                    .find(|&k| ids.get(k).is_some_and(|s| s == id))
            })
            .or_else(|| index.get(id).copied());
        self.last[end] = found;
        found
    }
}

/// Edge `i` between the agents named `between`, with `[desired, lower,
/// upper]` (m), validated against the agents `find` resolves.
fn edge_entry(
    ctx: &Ctx,
    mut find: impl FnMut(usize, &str) -> Option<usize>,
    i: usize,
    between: [&str; 2],
    [desired, lower, upper]: [f64; 3],
) -> Result<Edge, ScenarioError> {
    let mut ends = [0usize; 2];
    for (j, id) in between.iter().enumerate() {
        ends[j] = find(j, id).ok_or_else(|| {
            ctx.err(
                format!("edges[{i}].between"),
                format!("names unknown agent \"{id}\""),
            )
        })?;
    }
    if ends[0] == ends[1] {
        return Err(ctx.err(
            format!("edges[{i}].between"),
            format!("names agent \"{}\" twice", between[0]),
        ));
    }
    let f = |name: &str| format!("edges[{i}].{name}");
    if !(in_range(desired) && in_range(lower) && in_range(upper)) {
        finite(ctx, &f("desired"), desired)?;
        finite(ctx, &f("lower"), lower)?;
        finite(ctx, &f("upper"), upper)?;
    }
    let bounds = EdgeBounds::new(desired, lower, upper).map_err(|b| match b {
        BoundsError::NonFinite => ctx.err(f("desired"), "must be finite"),
        BoundsError::LowerNotPositive { lower } => {
            ctx.err(f("lower"), format!("lower = {} must be > 0", num(lower)))
        }
        BoundsError::LowerNotBelowDesired { lower, desired } => ctx.err(
            f("lower"),
            format!("lower = {} must be < desired = {}", num(lower), num(desired)),
        ),
        BoundsError::DesiredNotBelowUpper { desired, upper } => ctx.err(
            f("desired"),
            format!("desired = {} must be < upper = {}", num(desired), num(upper)),
        ),
    })?;
    Ok(Edge {
        a: ends[0],
        b: ends[1],
        bounds,
    })
}

/// Peak bytes of a run of `n` listed agents and `edges`, with the
/// triangles bounded by the sum over edges of the smaller end degree / 3.
fn explicit_bytes(n: usize, edges: &[Edge]) -> f64 {
    let mut degree = vec![0u32; n];
    for e in edges {
        degree[e.a] = degree[e.a].saturating_add(1);
        degree[e.b] = degree[e.b].saturating_add(1);
    }
    let triangles: f64 = edges
        .iter()
        .map(|e| f64::from(degree[e.a].min(degree[e.b])))
        .sum::<f64>()
        / 3.0;
    crate::limits::bytes_needed(n as f64, edges.len() as f64, triangles)
}

/// Whether the BLF term of an edge, eq. (blf_control), stays finite and
/// squarable wherever the law evaluates it: the squared distance is clamped
/// into [r_lo² + ε, r_hi² − ε] (see [`Blf`]), where the barrier's
/// denominator b = (r_hi² − d²)(d² − r_lo²) is at least ε (r_hi² − r_lo² − ε),
/// so |term| <= 4 K r_hi⁶ r_hi / b_min².
fn barrier_fits(b: &EdgeBounds, k: f64, clamp: f64) -> bool {
    let (lo2, r2, hi2) = (b.lower * b.lower, b.desired * b.desired, b.upper * b.upper);
    let gap = (r2 - lo2).min(hi2 - r2);
    let eps = clamp * gap;
    let b_min = eps * (hi2 - lo2 - eps);
    let worst = 4.0 * k * hi2 * hi2 * hi2 * b.upper / (b_min * b_min);
    gap > 0.0 && b_min * b_min >= f64::MIN_POSITIVE && worst.is_finite() && worst < 1e150
}

/// Unicode format characters (general category Cf): zero-width spaces and
/// joiners, direction marks, the byte-order mark, invisible operators, tags.
/// They print as nothing, so `A1` and `A1` + U+200B would look the same.
pub fn is_format_char(c: char) -> bool {
    matches!(
        c as u32,
        0x00AD
            | 0x0600..=0x0605
            | 0x061C
            | 0x06DD
            | 0x070F
            | 0x0890..=0x0891
            | 0x08E2
            | 0x180E
            | 0x200B..=0x200F
            | 0x202A..=0x202E
            | 0x2060..=0x2064
            | 0x2066..=0x206F
            | 0xFEFF
            | 0xFFF9..=0xFFFB
            | 0x110BD
            | 0x110CD
            | 0x13430..=0x1343F
            | 0x1BCA0..=0x1BCA3
            | 0x1D173..=0x1D17A
            | 0xE0001
            | 0xE0020..=0xE007F
    )
}

fn formation_error(ctx: &Ctx, raw: &RawScenario, e: FormationError) -> ScenarioError {
    let generated = raw.formation.is_some();
    match e {
        FormationError::DuplicateEdge { edge, first } if !generated => ctx.err(
            format!("edges[{edge}].between"),
            format!("repeats the pair of edges[{first}] (each unordered pair at most once)"),
        ),
        FormationError::SelfLoop { edge, .. } if !generated => {
            ctx.err(format!("edges[{edge}].between"), e.to_string())
        }
        FormationError::BadStandoff { agent, .. } if !generated => {
            ctx.err(format!("agents[{agent}].standoff"), e.to_string())
        }
        other => ctx.err(if generated { "formation" } else { "agents" }, other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_at_names_tables_and_array_entries() {
        let t = "a = 1\n[control]\nrate = 2\n[[agents]]\nid = 1\n[[agents]]\nid = 2\n";
        assert_eq!(field_at(t, 1).as_deref(), Some("a"));
        assert_eq!(field_at(t, 3).as_deref(), Some("control.rate"));
        assert_eq!(field_at(t, 7).as_deref(), Some("agents[1].id"));
        assert_eq!(field_at(t, 6).as_deref(), Some("agents[1]"));
    }

    /// Looking for each row's agents next to the last row's finds what the
    /// map finds, whatever the rows' order: a ring's, its reverse, random
    /// rows, repeats and unknown ids.
    #[test]
    fn rows_agents_found_next_to_the_last_rows_are_the_maps() {
        let ids: Vec<String> = (0..50).map(|k| format!("A{k}")).collect();
        let index: rustc_hash::FxHashMap<&str, usize> =
            ids.iter().enumerate().map(|(i, s)| (s.as_str(), i)).collect();
        let mut rows: Vec<[String; 2]> = (0..50)
            .map(|k| [format!("A{k}"), format!("A{}", (k + 1) % 50)])
            .collect();
        rows.extend(
            (0..50)
                .rev()
                .map(|k| [format!("A{k}"), format!("A{}", (k * 7) % 50)]),
        );
        let mut z = 17u64;
        rows.extend((0..200).map(|_| {
            z = z.wrapping_mul(6364136223846793005).wrapping_add(1);
            let pick = |v: u64| {
                if v % 13 == 0 {
                    "B9".to_string()
                } else {
                    format!("A{}", v % 50)
                }
            };
            [pick(z >> 40), pick(z >> 20)]
        }));
        let mut near = Near::default();
        for row in &rows {
            for (end, id) in row.iter().enumerate() {
                assert_eq!(
                    near.find(&ids, &index, end, id),
                    index.get(id.as_str()).copied(),
                    "{row:?}"
                );
            }
        }
    }

    #[test]
    fn line_and_column_count_from_one() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn set_path_reaches_into_arrays_of_tables() {
        let mut t: toml::Table = toml::from_str("[[edges]]\nupper = 1.0\n[[edges]]\nupper = 2.0\n").unwrap();
        set_path(&mut t, "edges.1.upper", toml::Value::Float(3.0)).unwrap();
        assert_eq!(t["edges"][1]["upper"].as_float(), Some(3.0));
        assert!(set_path(&mut t, "edges.5.upper", toml::Value::Float(3.0)).is_err());
    }

    #[test]
    fn set_path_names_agents_by_id_and_edges_by_their_agents_either_way_round() {
        let mut t: toml::Table = toml::from_str(
            r#"
            [[agents]]
            id = "A1"
            [[agents]]
            id = "lead-2"
            [[edges]]
            between = ["A1", "lead-2"]
            [[edges]]
            between = ["lead-2", "A1"]
            "#,
        )
        .unwrap();
        set_path(&mut t, "agents.lead-2.standoff", toml::Value::Float(3.0)).unwrap();
        set_path(&mut t, "edges.lead-2-A1.upper", toml::Value::Float(2.5)).unwrap();
        let agents = t["agents"].as_array().unwrap();
        assert_eq!(agents[1]["standoff"].as_float(), Some(3.0));
        assert!(agents[0].get("standoff").is_none());
        // The first edge between them, whichever way round it is written.
        let edges = t["edges"].as_array().unwrap();
        assert_eq!(edges[0]["upper"].as_float(), Some(2.5));
        let e = set_path(&mut t, "edges.A1-A9.upper", toml::Value::Float(2.5)).unwrap_err();
        assert!(e.contains("no entry named A1-A9"), "{e}");
        set_path(&mut t, "control.formation_gain", toml::Value::Float(0.5)).unwrap();
        assert_eq!(t["control"]["formation_gain"].as_float(), Some(0.5));
    }

    #[test]
    fn values_parse_as_toml_and_bare_words_as_strings() {
        assert_eq!(parse_value("0.5").unwrap(), toml::Value::Float(0.5));
        assert_eq!(parse_value("3").unwrap(), toml::Value::Integer(3));
        assert_eq!(parse_value("cw").unwrap(), toml::Value::String("cw".into()));
        assert!(parse_value("[1,").is_err());
    }
}
