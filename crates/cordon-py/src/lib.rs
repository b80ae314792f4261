//! `cordon._cordon`: the native half of the Python package `cordon`.
//!
//! Thin: every function here loads a scenario with the command line's own
//! code ([`cordon_cli::scenario::load`]) and runs it with the command
//! line's own runner and sweep, so the numbers are those of `cordon run`
//! and `cordon sweep`. The Python half (`python/cordon/__init__.py`) gives
//! the public interface, its docstrings and its types.

use cordon_cli::app::{self, AppError};
use cordon_cli::scenario::{self, LawKind, Overrides, Scenario, ScenarioError};
use cordon_cli::sweep::{self, Shard, ShardText, SweepArgs, SweepTable};
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::Formation;
use cordon_core::law::Law;
use cordon_core::sensing::{GaussianNoise, MeasurementModel, Perfect};
use cordon_core::sim::{Simulator, System, Timing};
use cordon_core::target::{Target, TargetMotion};
use cordon_core::Vec2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

create_exception!(
    _cordon,
    ScenarioInputError,
    PyValueError,
    "A scenario or an argument that cordon refuses; the message names the field, as the command line's does."
);

/// A scenario error as Python's exception: `args` are the message and the
/// dotted field (empty when the error names none).
fn scenario_err(e: ScenarioError) -> PyErr {
    ScenarioInputError::new_err((e.to_string(), e.field.clone()))
}

fn app_err(e: AppError) -> PyErr {
    match e {
        AppError::Input(m) => ScenarioInputError::new_err((m, String::new())),
        other => PyRuntimeError::new_err(format!("{other:#}")),
    }
}

fn law_of(law: Option<&str>) -> PyResult<Option<LawKind>> {
    match law {
        None => Ok(None),
        Some("blf") => Ok(Some(LawKind::Blf)),
        Some("qlf") => Ok(Some(LawKind::Qlf)),
        Some(other) => Err(ScenarioInputError::new_err((
            format!("law: expected \"blf\" or \"qlf\", got {other:?}"),
            "law".to_string(),
        ))),
    }
}

fn load(text: &str, name: &str, law: Option<&str>, seed: Option<u64>, safe: bool) -> PyResult<Scenario> {
    let o = Overrides {
        law: law_of(law)?,
        seed,
        set: Vec::new(),
        safe,
    };
    scenario::load(text, name, &o).map_err(scenario_err)
}

/// The text and name of a scenario file or built-in preset, as `cordon`
/// reads its SCENARIO argument.
#[pyfunction]
fn read_source(arg: &str) -> PyResult<(String, String)> {
    app::read_source(arg).map_err(app_err)
}

/// The names of the built-in presets.
#[pyfunction]
fn presets() -> Vec<String> {
    cordon_cli::presets::PRESETS
        .iter()
        .map(|p| p.0.to_string())
        .collect()
}

/// A Python value as a TOML value; `at` is its dotted path, for errors.
fn to_toml(v: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    let bad = |what: &str| {
        ScenarioInputError::new_err((format!("{at}: {what}"), at.trim_start_matches('.').to_string()))
    };
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v
            .extract()
            .map_err(|_| bad("an integer outside the 64-bit range TOML holds"))?;
        return Ok(toml::Value::Integer(i));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract().map_err(|_| bad("a key that is not a string"))?;
            let path = format!("{at}.{k}");
            if x.is_none() {
                continue;
            }
            t.insert(k, to_toml(&x, &path)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            out.push(to_toml(&x?, &format!("{at}.{i}"))?);
        }
        return Ok(toml::Value::Array(out));
    }
    // NumPy scalars and arrays, and anything else that converts.
    if let Ok(f) = v.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    if let Ok(l) = v.call_method0("tolist") {
        return to_toml(&l, at);
    }
    Err(bad(&format!(
        "a {} cannot be written in a scenario (numbers, booleans, strings, lists and dicts can)",
        v.get_type().name()?
    )))
}

/// A scenario given as a dict, as the TOML text `cordon` reads (keys with
/// the value `None` are left out).
#[pyfunction]
fn dict_to_toml(d: &Bound<'_, PyDict>) -> PyResult<String> {
    match to_toml(d.as_any(), "")? {
        toml::Value::Table(t) => toml::to_string(&t).map_err(|e| {
            ScenarioInputError::new_err((format!("cannot write the scenario: {e}"), String::new()))
        }),
        _ => unreachable!("a dict converts to a table"),
    }
}

/// One `--vary` value as TOML value text.
#[pyfunction]
fn value_to_toml(v: &Bound<'_, PyAny>, key: &str) -> PyResult<String> {
    Ok(to_toml(v, key)?.to_string())
}

/// Validates a scenario; returns what `cordon check` reports of its size:
/// (name, law, agent ids, edges as id pairs, sampled rate or None, duration).
#[pyfunction]
#[pyo3(signature = (text, name, law=None, seed=None))]
#[allow(clippy::type_complexity)]
fn check(
    text: &str,
    name: &str,
    law: Option<&str>,
    seed: Option<u64>,
) -> PyResult<(
    String,
    String,
    Vec<String>,
    Vec<(String, String)>,
    Option<f64>,
    f64,
)> {
    let sc = load(text, name, law, seed, false)?;
    let edges = sc
        .formation
        .edges()
        .iter()
        .map(|e| {
            let [a, b] = sc.edge_ids(&e);
            (a.to_string(), b.to_string())
        })
        .collect();
    let rate = match sc.timing {
        Timing::Sampled { rate } => Some(rate),
        Timing::Continuous { .. } => None,
    };
    Ok((
        sc.name.clone(),
        sc.law.as_str().to_string(),
        sc.agent_ids.clone(),
        edges,
        rate,
        sc.duration,
    ))
}

/// Runs a scenario: (summary.json text, column names, columns as float64
/// arrays). `safe` turns the sampled-data safe mode on (`--safe`).
#[pyfunction]
#[pyo3(signature = (text, name, law=None, seed=None, safe=false))]
#[allow(clippy::type_complexity)]
fn run<'py>(
    py: Python<'py>,
    text: &str,
    name: &str,
    law: Option<&str>,
    seed: Option<u64>,
    safe: bool,
) -> PyResult<(String, Vec<String>, Vec<Bound<'py, PyArray1<f64>>>)> {
    let sc = load(text, name, law, seed, safe)?;
    let out = py.detach(|| app::run_in_memory(&sc)).map_err(app_err)?;
    let cols = out.columns.into_iter().map(|c| c.into_pyarray(py)).collect();
    Ok((out.summary, out.header, cols))
}

/// Columns of `runs.csv` that hold text whatever their values.
const TEXT_COLUMNS: [&str; 5] = [
    "closest_edge",
    "closest_agent_a",
    "closest_agent_b",
    "closest_to_target_agent",
    "error",
];

/// `runs.csv`'s columns as arrays: `index` int64, `seed` uint64, text
/// columns (and varied values that are not numbers or booleans) lists of
/// str, booleans bool (float64 1/0/NaN when a row has none, as a failed
/// run), numbers float64 (NaN where the file has no value).
fn table_columns<'py>(py: Python<'py>, t: &SweepTable) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for (j, name) in t.header.iter().enumerate() {
        let cells: Vec<&str> = t.records.iter().map(|r| r.fields[j].as_str()).collect();
        let filled = || cells.iter().filter(|c| !c.is_empty());
        let value: Bound<'py, PyAny> = if name == "index" {
            let v: Vec<i64> = t.records.iter().map(|r| r.index as i64).collect();
            v.into_pyarray(py).into_any()
        } else if name == "seed" {
            let v: Vec<u64> = t.records.iter().map(|r| r.seed).collect();
            v.into_pyarray(py).into_any()
        } else if TEXT_COLUMNS.contains(&name.as_str()) {
            PyList::new(py, &cells)?.into_any()
        } else if filled().count() > 0 && filled().all(|c| *c == "true" || *c == "false") {
            if filled().count() == cells.len() {
                let v: Vec<bool> = cells.iter().map(|c| *c == "true").collect();
                v.into_pyarray(py).into_any()
            } else {
                let v: Vec<f64> = cells
                    .iter()
                    .map(|c| match *c {
                        "true" => 1.0,
                        "false" => 0.0,
                        _ => f64::NAN,
                    })
                    .collect();
                v.into_pyarray(py).into_any()
            }
        } else if filled().all(|c| c.parse::<f64>().is_ok()) {
            let v: Vec<f64> = cells
                .iter()
                .map(|c| c.parse::<f64>().unwrap_or(f64::NAN))
                .collect();
            v.into_pyarray(py).into_any()
        } else {
            PyList::new(py, &cells)?.into_any()
        };
        out.set_item(name, value)?;
    }
    Ok(out)
}

/// A sweep's table, kept on the Rust side until asked for.
#[pyclass(module = "cordon._cordon", frozen)]
struct Table {
    table: SweepTable,
}

#[pymethods]
impl Table {
    /// `runs.csv`'s columns (see `cordon.sweep`).
    fn columns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        table_columns(py, &self.table)
    }
    /// The header of `runs.csv`.
    #[getter]
    fn header(&self) -> Vec<String> {
        self.table.header.clone()
    }
    /// Seconds spent simulating.
    #[getter]
    fn wall_seconds(&self) -> f64 {
        self.table.wall_seconds
    }
    /// Runs of the whole sweep.
    #[getter]
    fn planned_runs(&self) -> usize {
        self.table.meta.planned_runs
    }
    /// Whether every planned run of the table's range has its row.
    #[getter]
    fn complete(&self) -> bool {
        !self.table.interrupted && self.table.records.len() == self.table.range.len()
    }
    /// The shard's `shard.json` and `runs.csv` texts (a shard only), as
    /// `cordon sweep --shard` writes them.
    fn shard_texts(&self) -> PyResult<(String, String)> {
        let json = sweep::shard_json(&self.table).map_err(app_err)?;
        let csv = sweep::runs_csv(&self.table).map_err(app_err)?;
        Ok((json, String::from_utf8(csv).unwrap_or_default()))
    }
    /// Writes the sweep's `runs.csv`, `sweep.json` and plot into `out`, as
    /// `cordon sweep` does (a whole sweep, not a shard).
    fn write(&self, py: Python<'_>, out: std::path::PathBuf) -> PyResult<()> {
        py.detach(|| sweep::write_table(&out, &self.table, true))
            .map_err(app_err)
    }
}

/// The arguments of a sweep of the scenario `text`, quiet, writing nothing.
#[allow(clippy::too_many_arguments)]
fn sweep_args(
    text: String,
    name: String,
    runs: usize,
    law: Option<&str>,
    vary: Vec<String>,
    threads: Option<usize>,
    shard: Option<(usize, usize)>,
    safe: bool,
) -> PyResult<SweepArgs> {
    let shard = match shard {
        Some((i, n)) => Some(Shard::parse(&format!("{i}/{n}")).map_err(|m| {
            ScenarioInputError::new_err((m.replace("--shard", "shard"), "shard".to_string()))
        })?),
        None => None,
    };
    Ok(SweepArgs {
        scenario: name.clone(),
        out: std::path::PathBuf::new(),
        runs,
        law: law_of(law)?,
        vary,
        threads,
        quiet: true,
        text: Some((text, name)),
        shard,
        // `--safe`; without it the safe mode is the scenario's own (`control.safe`).
        safe,
    })
}

/// Runs a sweep, or one shard `(i, n)` of it, without writing anything.
#[pyfunction]
#[pyo3(signature = (text, name, runs, law=None, vary=Vec::new(), threads=None, shard=None, safe=false))]
#[allow(clippy::too_many_arguments)]
fn sweep_table(
    py: Python<'_>,
    text: String,
    name: String,
    runs: usize,
    law: Option<&str>,
    vary: Vec<String>,
    threads: Option<usize>,
    shard: Option<(usize, usize)>,
    safe: bool,
) -> PyResult<Table> {
    let args = sweep_args(text, name, runs, law, vary, threads, shard, safe)?;
    let table = py
        .detach(|| sweep::compute(&args, &mut |_, _| Ok(())))
        .map_err(app_err)?;
    Ok(Table { table })
}

/// Validates a sweep (its arguments and every grid point) and runs nothing.
#[pyfunction]
#[pyo3(signature = (text, name, runs, law=None, vary=Vec::new(), safe=false))]
fn sweep_validate(
    py: Python<'_>,
    text: String,
    name: String,
    runs: usize,
    law: Option<&str>,
    vary: Vec<String>,
    safe: bool,
) -> PyResult<()> {
    let args = sweep_args(text, name, runs, law, vary, Some(1), None, safe)?;
    py.detach(|| sweep::validate(&args)).map_err(app_err)
}

/// Merges shards given as `(origin, shard.json text, runs.csv text)`.
#[pyfunction]
fn merge_shards(py: Python<'_>, shards: Vec<(String, String, String)>) -> PyResult<Table> {
    let texts: Vec<ShardText> = shards
        .into_iter()
        .map(|(origin, json, csv)| ShardText { origin, json, csv })
        .collect();
    let table = py.detach(|| sweep::merge_tables(&texts)).map_err(app_err)?;
    Ok(Table { table })
}

/// What a stepped run does not change.
struct Parts<L, M> {
    formation: Formation,
    target: Target<2>,
    law: L,
    sensing: M,
    dynamics: SingleIntegrator,
}

#[ouroboros::self_referencing]
struct Owned<L: Law<2> + 'static, M: MeasurementModel<2> + 'static> {
    parts: Box<Parts<L, M>>,
    #[borrows(parts)]
    #[not_covariant]
    sim: Simulator<'this, 2, Target<2>, L, M, SingleIntegrator>,
}

/// A sampled run stepped by hand.
trait Stepped {
    /// Decides at `t`, replaces the commands in `overrides`, holds them for `dt`.
    fn step(&mut self, t: f64, dt: f64, overrides: &[(usize, Vec2)]);
    fn positions(&self) -> Vec<f64>;
    fn commands(&self) -> Vec<f64>;
}

impl<L: Law<2> + 'static, M: MeasurementModel<2> + 'static> Stepped for Owned<L, M> {
    fn step(&mut self, t: f64, dt: f64, overrides: &[(usize, Vec2)]) {
        self.with_sim_mut(|s| {
            s.decide(t);
            for &(k, u) in overrides {
                s.set_command(k, u);
            }
            s.advance(dt);
        })
    }
    fn positions(&self) -> Vec<f64> {
        self.with_sim(|s| s.positions().iter().flat_map(|p| [p[0], p[1]]).collect())
    }
    fn commands(&self) -> Vec<f64> {
        self.with_sim(|s| s.commands().iter().flat_map(|p| [p[0], p[1]]).collect())
    }
}

// The builder's closure takes the owner as ouroboros holds it, boxed.
#[allow(clippy::borrowed_box)]
fn stepped<L: Law<2> + 'static, M: MeasurementModel<2> + 'static>(
    sc: &Scenario,
    law: L,
    sensing: M,
) -> PyResult<Box<dyn Stepped>>
where
{
    let parts = Box::new(Parts {
        formation: sc.formation.clone(),
        target: sc.target,
        law,
        sensing,
        dynamics: SingleIntegrator {
            max_speed: sc.control.max_speed,
        },
    });
    let initial = sc.initial.clone();
    let filter = sc.filter;
    let owned = OwnedTryBuilder {
        parts,
        sim_builder: |p: &Box<Parts<L, M>>| {
            let sys = System {
                formation: &p.formation,
                target: &p.target,
                law: &p.law,
                sensing: &p.sensing,
                dynamics: &p.dynamics,
            };
            Simulator::new(sys, &initial).map(|mut s| {
                s.set_filter(filter);
                s
            })
        },
    }
    .try_build()
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(Box::new(owned))
}

fn with_sensing<L: Law<2> + 'static>(sc: &Scenario, law: L) -> PyResult<Box<dyn Stepped>> {
    match sc.noise {
        Some(n) => stepped::<L, GaussianNoise>(sc, law, n),
        None => stepped(sc, law, Perfect),
    }
}

/// A sampled-data run stepped one control sample at a time.
#[pyclass(module = "cordon._cordon", unsendable)]
struct Stepper {
    inner: Box<dyn Stepped>,
    target: Target<2>,
    dt: f64,
    n: u64,
    steps: u64,
    agents: usize,
}

#[pymethods]
impl Stepper {
    #[new]
    #[pyo3(signature = (text, name, law=None, seed=None, safe=false))]
    fn new(text: &str, name: &str, law: Option<&str>, seed: Option<u64>, safe: bool) -> PyResult<Self> {
        let sc = load(text, name, law, seed, safe)?;
        if sc.vehicle.is_some() {
            return Err(ScenarioInputError::new_err((
                format!(
                    "{}: Simulation steps the kinematic agents; a [vehicle] scenario runs with cordon.run",
                    sc.name
                ),
                "vehicle".to_string(),
            )));
        }
        let (Timing::Sampled { rate }, Some(steps)) = (sc.timing, sc.steps()) else {
            return Err(ScenarioInputError::new_err((
                format!(
                    "{}: Simulation steps a sampled-data run; give control.rate (Hz)",
                    sc.name
                ),
                "control.rate".to_string(),
            )));
        };
        if !sc.obstacles.is_empty() {
            return Err(ScenarioInputError::new_err((
                format!(
                    "{}: Simulation does not step [[obstacles]] yet; run the scenario with cordon.run",
                    sc.name
                ),
                "obstacles".to_string(),
            )));
        }
        if sc.reshape.is_some() {
            return Err(ScenarioInputError::new_err((
                format!(
                    "{}: Simulation does not step [[formation_changes]] yet; run the scenario with cordon.run",
                    sc.name
                ),
                "formation_changes".to_string(),
            )));
        }
        if sc.virtual_agent.is_some() {
            return Err(ScenarioInputError::new_err((
                format!(
                    "{}: Simulation steps agents that track the target itself; run a [virtual_agent] scenario with cordon.run",
                    sc.name
                ),
                "virtual_agent".to_string(),
            )));
        }
        let inner = match (sc.law, sc.safe(())) {
            (LawKind::Blf, None) => with_sensing(&sc, sc.extended(sc.blf()))?,
            (LawKind::Qlf, None) => with_sensing(&sc, sc.extended(sc.qlf()))?,
            (LawKind::Blf, Some(s)) => with_sensing(&sc, s.with(sc.extended(sc.blf())))?,
            (LawKind::Qlf, Some(s)) => with_sensing(&sc, s.with(sc.extended(sc.qlf())))?,
        };
        Ok(Stepper {
            inner,
            target: sc.target,
            dt: 1.0 / rate,
            n: 0,
            steps: steps as u64,
            agents: sc.formation.len(),
        })
    }

    /// Time of the next sample (s): `n / rate`.
    #[getter]
    fn t(&self) -> f64 {
        self.n as f64 * self.dt
    }

    /// Samples taken so far.
    #[getter]
    fn n(&self) -> u64 {
        self.n
    }

    /// The scenario's number of samples, `round(duration · rate)`.
    #[getter]
    fn steps(&self) -> u64 {
        self.steps
    }

    /// Sample period (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// Takes `n` samples; `overrides` (agent index, (ux, uy)) replace
    /// those agents' commands at each of them.
    #[pyo3(signature = (n=1, overrides=Vec::new()))]
    fn step(&mut self, n: u64, overrides: Vec<(usize, (f64, f64))>) -> PyResult<()> {
        let mut o = Vec::with_capacity(overrides.len());
        for (k, (ux, uy)) in overrides {
            if k >= self.agents {
                return Err(ScenarioInputError::new_err((
                    format!("override: agent {k} does not exist ({} agents)", self.agents),
                    "override".to_string(),
                )));
            }
            if !(ux.is_finite() && uy.is_finite()) {
                return Err(ScenarioInputError::new_err((
                    format!("override: agent {k}'s command ({ux}, {uy}) is not finite"),
                    "override".to_string(),
                )));
            }
            o.push((k, Vec2::new(ux, uy)));
        }
        for _ in 0..n {
            let t = self.n as f64 * self.dt;
            self.inner.step(t, self.dt, &o);
            self.n += 1;
        }
        Ok(())
    }

    /// Positions (m), an (N, 2) array.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v = self.inner.positions();
        v.into_pyarray(py).reshape([self.agents, 2])
    }

    /// Commands of the last sample (m/s, saturated), an (N, 2) array.
    fn commands<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v = self.inner.commands();
        v.into_pyarray(py).reshape([self.agents, 2])
    }

    /// The target's position (m) and velocity (m/s) at [`Self::t`].
    fn target(&self) -> ((f64, f64), (f64, f64)) {
        let (x, v) = self.target.state(self.t());
        ((x[0], x[1]), (v[0], v[1]))
    }
}

#[pymodule]
fn _cordon(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ScenarioInputError", m.py().get_type::<ScenarioInputError>())?;
    m.add_function(wrap_pyfunction!(read_source, m)?)?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(dict_to_toml, m)?)?;
    m.add_function(wrap_pyfunction!(value_to_toml, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_table, m)?)?;
    m.add_function(wrap_pyfunction!(merge_shards, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_validate, m)?)?;
    m.add_class::<Table>()?;
    m.add_class::<Stepper>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
