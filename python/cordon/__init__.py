"""cordon from Python: bounded-distance formation control of drones that
track a target (Hegde, Aloor, Ghose), with the barrier Lyapunov function
law (BLF) and the quadratic one it is compared with (QLF).

The numbers are those of the ``cordon`` command line: the same Rust code
loads, validates and runs the scenario.

* :func:`load` reads a scenario from a file, a built-in preset name, a TOML
  string or a dict, and validates it (:class:`ScenarioError` names the
  field at fault).
* :func:`run` runs it: a :class:`Run` with the ``summary`` of
  ``summary.json`` and the ``timeseries`` of ``timeseries.csv``.
* :func:`sweep` runs it over noise seeds and a grid: the columns of
  ``runs.csv`` as NumPy arrays (:func:`sweep_shard` and :func:`merge` for
  sweeps spread over machines; :mod:`cordon.ray` for Ray).
* :class:`Simulation` steps a sampled run by hand, an agent's command
  replaced by the caller's own controller if wanted.

Units: metres, seconds, metres per second, hertz.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _cordon

__version__ = _cordon.__version__

__all__ = [
    "Scenario",
    "ScenarioError",
    "Run",
    "Shard",
    "Simulation",
    "load",
    "run",
    "sweep",
    "sweep_shard",
    "merge",
    "presets",
]

#: Raised for a scenario or an argument that cordon refuses. ``str(e)`` is
#: the command line's message (file, line and field where known);
#: ``e.field`` is the dotted field it names, or ``""``. A ``ValueError``.
ScenarioError = _cordon.ScenarioInputError
ScenarioError.field = property(lambda self: self.args[1] if len(self.args) > 1 else "")
ScenarioError.__str__ = lambda self: str(self.args[0]) if self.args else ""


class Scenario:
    """A validated scenario: its TOML text and the name errors and outputs
    use. Made by :func:`load`; every function that takes a scenario also
    takes what :func:`load` does."""

    __slots__ = ("text", "source", "name", "law", "agents", "edges", "rate", "duration")

    def __init__(self, text: str, source: str):
        name, law, agents, edges, rate, duration = _cordon.check(text, source)
        #: The scenario's TOML text.
        self.text: str = text
        #: Where it came from (a file, ``PRESET.toml``, ``<string>``, ``<dict>``).
        self.source: str = source
        #: Its name (``name`` in the file, else the file's stem).
        self.name: str = name
        #: ``"blf"`` or ``"qlf"``.
        self.law: str = law
        #: Agent ids, in the file's order (the index a :class:`Simulation` uses).
        self.agents: List[str] = list(agents)
        #: Edges as pairs of agent ids.
        self.edges: List[Tuple[str, str]] = [tuple(e) for e in edges]
        #: Control rate (Hz) of a sampled-data run, ``None`` in continuous time.
        self.rate: Optional[float] = rate
        #: Simulated time (s).
        self.duration: float = duration

    def __repr__(self) -> str:
        mode = f"{self.rate:g} Hz" if self.rate is not None else "continuous"
        return (
            f"Scenario({self.name!r}: {len(self.agents)} agents, {len(self.edges)} edges, "
            f"{self.law}, {self.duration:g} s, {mode})"
        )


ScenarioLike = Union[Scenario, str, "os.PathLike[str]", Mapping[str, Any]]


def _looks_like_toml(s: str) -> bool:
    return "\n" in s or ("=" in s and not os.path.exists(s))


def load(scenario: ScenarioLike) -> Scenario:
    """Reads and validates a scenario.

    ``scenario`` is a :class:`Scenario` (returned as is), a path, the name of
    a built-in preset (``cordon.presets()``), a TOML string, or a dict with
    the keys of the scenario file (``{"control": {"target_gain": 0.03, ...},
    "agents": [...], ...}``; ``None`` values are left out). Raises
    :class:`ScenarioError` naming the field at fault, as ``cordon check``.
    """
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, Mapping):
        return Scenario(_cordon.dict_to_toml(dict(scenario)), "<dict>")
    if isinstance(scenario, os.PathLike):
        text, source = _cordon.read_source(os.fspath(scenario))
        return Scenario(text, source)
    if isinstance(scenario, str):
        if _looks_like_toml(scenario):
            return Scenario(scenario, "<string>")
        text, source = _cordon.read_source(scenario)
        return Scenario(text, source)
    raise TypeError(
        f"a scenario is a path, a preset name, a TOML string or a dict, not {type(scenario).__name__}"
    )


def presets() -> List[str]:
    """The names of the built-in presets (``cordon presets``)."""
    return list(_cordon.presets())


class Run:
    """One run: ``summary`` (a dict with the keys of ``summary.json``) and
    ``timeseries`` (a dict of float64 arrays keyed by the columns of
    ``timeseries.csv``: ``t``, ``target_x``, ``A1_x``, ``d_A1-A2``, ``W``...;
    NaN where the file has no value)."""

    __slots__ = ("summary", "timeseries", "scenario")

    def __init__(self, summary: Dict[str, Any], timeseries: Dict[str, np.ndarray], scenario: Scenario):
        self.summary = summary
        self.timeseries = timeseries
        self.scenario = scenario

    def to_pandas(self):
        """The time series as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Run.to_pandas needs pandas: pip install pandas") from e
        return pd.DataFrame(self.timeseries)

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Run({s['scenario']!r}, {s['law']}, {s['steps']} steps, "
            f"bounds_violated={s['bounds_violated']}, cyclic_order_preserved={s['cyclic_order_preserved']})"
        )


def run(
    scenario: ScenarioLike, *, law: Optional[str] = None, seed: Optional[int] = None, safe: bool = False
) -> Run:
    """Runs ``scenario`` (see :func:`load`) as ``cordon run`` does.

    ``law`` (``"blf"`` or ``"qlf"``) and ``seed`` (the noise seed) override
    the scenario's, as ``--law`` and ``--seed``; ``safe=True`` turns the
    sampled-data safe mode on, as ``--safe`` (``control.safe = true``;
    otherwise the scenario's own setting holds). The numbers are the bits
    of ``cordon run``'s files for the same scenario and seed.
    ``summary["wall_seconds"]`` is the time spent simulating only.
    """
    sc = load(scenario)
    summary, header, columns = _cordon.run(sc.text, sc.source, law, seed, bool(safe))
    return Run(json.loads(summary), dict(zip(header, columns)), sc)


def _vary_specs(vary: Optional[Mapping[str, Sequence[Any]]]) -> List[str]:
    if not vary:
        return []
    specs = []
    for key, values in vary.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
            raise ScenarioError(f"vary: {key}: expected a list of values, got {values!r}", key)
        texts = [_cordon.value_to_toml(v, key) for v in values]
        if not texts:
            raise ScenarioError(f"vary: {key}: no values", key)
        specs.append(f"{key}=" + ",".join(texts))
    return specs


def _columns(table) -> Dict[str, np.ndarray]:
    cols = table.columns()
    return {k: (np.array(v, dtype=str) if isinstance(v, list) else v) for k, v in cols.items()}


def sweep(
    scenario: ScenarioLike,
    *,
    runs: int,
    law: Optional[str] = None,
    vary: Optional[Mapping[str, Sequence[Any]]] = None,
    threads: Optional[int] = None,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    safe: bool = False,
) -> Dict[str, np.ndarray]:
    """Runs ``scenario`` many times in parallel, as ``cordon sweep``.

    ``runs`` noise seeds (``noise.seed + i``) for every point of the grid
    ``vary`` spans: a dict of dotted scenario key to list of values
    (``{"control.formation_gain": [0.005, 0.01]}``; the first key varies
    slowest). Returns the columns of ``runs.csv``, a row per run in index
    order, as NumPy arrays: ``index`` int64, ``seed`` uint64, booleans bool
    (float64 1/0/NaN where a failed run has none), numbers float64 (NaN for
    no value), text (``closest_edge``, agent ids, ``error``) str. With
    ``out``, also writes ``runs.csv``, ``sweep.json`` and the plot there.
    ``safe=True`` runs every point in the safe mode, as ``--safe``.
    """
    sc = load(scenario)
    table = _cordon.sweep_table(sc.text, sc.source, int(runs), law, _vary_specs(vary), threads, None, bool(safe))
    if out is not None:
        table.write(os.fspath(out))
    return _columns(table)


class Shard:
    """One slice of a sweep, made by :func:`sweep_shard`: ``json`` and
    ``csv`` are the texts of the ``shard.json`` and ``runs.csv`` that
    ``cordon sweep --shard`` writes (plain strings, so a shard crosses
    process and machine boundaries as it is)."""

    __slots__ = ("index", "count", "json", "csv", "wall_seconds")

    def __init__(self, index: int, count: int, json_text: str, csv_text: str, wall_seconds: float):
        self.index, self.count = index, count
        self.json, self.csv = json_text, csv_text
        self.wall_seconds = wall_seconds

    def write(self, directory: Union[str, "os.PathLike[str]"]) -> None:
        """Writes the shard directory ``cordon merge`` reads."""
        os.makedirs(directory, exist_ok=True)
        for name, text in (("runs.csv", self.csv), ("shard.json", self.json)):
            tmp = os.path.join(directory, f".{name}.partial")
            with open(tmp, "w", encoding="utf-8", newline="") as f:
                f.write(text)
            os.replace(tmp, os.path.join(directory, name))

    def __repr__(self) -> str:
        return f"Shard({self.index}/{self.count})"


def sweep_shard(
    scenario: ScenarioLike,
    *,
    runs: int,
    shard: Tuple[int, int],
    law: Optional[str] = None,
    vary: Optional[Mapping[str, Sequence[Any]]] = None,
    threads: Optional[int] = None,
    safe: bool = False,
) -> Shard:
    """Runs shard ``shard = (i, n)`` (the i-th from 1 of n contiguous
    slices of the run indices) of the sweep :func:`sweep` would run, as
    ``cordon sweep --shard i/n`` does."""
    sc = load(scenario)
    i, n = shard
    table = _cordon.sweep_table(
        sc.text, sc.source, int(runs), law, _vary_specs(vary), threads, (int(i), int(n)), bool(safe)
    )
    j, c = table.shard_texts()
    return Shard(int(i), int(n), j, c, table.wall_seconds)


def merge(
    shards: Iterable[Union[Shard, str, "os.PathLike[str]"]],
    *,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
) -> Dict[str, np.ndarray]:
    """Joins every shard of one sweep (:class:`Shard` objects or shard
    directories) into the columns :func:`sweep` returns, checking as
    ``cordon merge`` does that they are of one sweep, each once and
    complete (:class:`ScenarioError` otherwise). With ``out``, writes the
    sweep's files there, as ``cordon merge OUT``."""
    parts = []
    for s in shards:
        if isinstance(s, Shard):
            parts.append((f"shard {s.index}/{s.count}", s.json, s.csv))
        else:
            d = os.fspath(s)
            with open(os.path.join(d, "shard.json"), encoding="utf-8") as f:
                j = f.read()
            with open(os.path.join(d, "runs.csv"), encoding="utf-8", newline="") as f:
                c = f.read()
            parts.append((d, j, c))
    table = _cordon.merge_shards(parts)
    if out is not None:
        table.write(os.fspath(out))
    return _columns(table)


class Simulation:
    """A sampled-data run stepped by hand, one control sample at a time.

    At each sample t_n = n / rate every agent measures (with the scenario's
    noise) and computes its saturated command; :meth:`step` then holds the
    commands for 1 / rate, as ``cordon run`` does, so stepping to the end
    reaches ``run``'s final positions bit for bit. ``override`` replaces
    chosen agents' commands (saturated at u_max as every command is): a
    learned or hand-written controller beside the law's agents. ``law``,
    ``seed`` and ``safe`` are those of :func:`run`.
    """

    def __init__(
        self, scenario: ScenarioLike, *, law: Optional[str] = None, seed: Optional[int] = None, safe: bool = False
    ):
        self.scenario = load(scenario)
        self._s = _cordon.Stepper(self.scenario.text, self.scenario.source, law, seed, bool(safe))
        self._index = {a: k for k, a in enumerate(self.scenario.agents)}

    @property
    def t(self) -> float:
        """Time of the next sample (s)."""
        return self._s.t

    @property
    def n(self) -> int:
        """Samples taken."""
        return self._s.n

    @property
    def steps(self) -> int:
        """The scenario's samples, round(duration * rate)."""
        return self._s.steps

    @property
    def dt(self) -> float:
        """Sample period (s)."""
        return self._s.dt

    @property
    def done(self) -> bool:
        """Whether the scenario's duration is reached."""
        return self._s.n >= self._s.steps

    @property
    def agents(self) -> List[str]:
        """Agent ids; row k of :attr:`positions` is agent ``agents[k]``."""
        return self.scenario.agents

    def step(self, n: int = 1, *, override: Optional[Mapping[Union[str, int], Sequence[float]]] = None) -> None:
        """Takes ``n`` samples. ``override`` maps agent ids (or indices) to a
        command ``(ux, uy)`` in m/s that replaces the law's at each of them."""
        pairs = []
        for a, u in (override or {}).items():
            if isinstance(a, str):
                if a not in self._index:
                    raise ScenarioError(f"override: no agent {a!r} (agents: {', '.join(self.agents)})", "override")
                a = self._index[a]
            ux, uy = (float(x) for x in u)
            pairs.append((int(a), (ux, uy)))
        self._s.step(int(n), pairs)

    @property
    def positions(self) -> np.ndarray:
        """Agent positions (m), shape (N, 2) (a fresh array)."""
        return self._s.positions()

    @property
    def commands(self) -> np.ndarray:
        """The commands the last sample held (m/s), shape (N, 2)."""
        return self._s.commands()

    @property
    def target(self) -> Tuple[np.ndarray, np.ndarray]:
        """The target's position (m) and velocity (m/s) at :attr:`t`."""
        x, v = self._s.target()
        return np.array(x), np.array(v)

    def distances(self) -> Dict[Tuple[str, str], float]:
        """True distance of every edge (m) now."""
        p = self.positions
        return {
            (a, b): float(np.hypot(*(p[self._index[a]] - p[self._index[b]]))) for a, b in self.scenario.edges
        }

    def __repr__(self) -> str:
        return f"Simulation({self.scenario.name!r}, t={self.t:g} s, {self.n}/{self.steps} samples)"
