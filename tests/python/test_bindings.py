"""The Python package `cordon` against the `cordon` command line: the same
numbers for the same scenario and seed, scenarios from every kind of
source, the errors that name their field, a simulation stepped by hand,
and sweeps cut into shards and merged.

Needs the package installed (scripts/test.sh builds it with maturin) and
the binary: CORDON_BIN (scripts/test.sh sets it).
"""

import csv
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import cordon

ROOT = pathlib.Path(__file__).resolve().parents[2]
CORDON = os.environ.get("CORDON_BIN", str(ROOT / "target" / "debug" / "cordon"))


def short(preset: str, duration: float) -> str:
    """A preset's TOML text with a shorter duration."""
    text = subprocess.run([CORDON, "presets", preset], check=True, capture_output=True, text=True).stdout
    lines = [f"duration = {duration}" if l.startswith("duration =") else l for l in text.splitlines()]
    return "\n".join(lines) + "\n"


def cli(*args):
    out = subprocess.run([CORDON, *map(str, args)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def same_float(a: float, b: str) -> bool:
    if b == "":
        return math.isnan(a)
    return a == float(b)


def without_timing(summary):
    s = dict(summary)
    s.pop("wall_seconds")
    return s


def test_run_gives_the_numbers_of_cordon_runs_files_for_the_same_seed(tmp_path):
    text = short("paper-circle-noisy", 4.0)
    f = tmp_path / "circle.toml"
    f.write_text(text)
    out = tmp_path / "run"
    cli("run", f, "--out", out, "--seed", 11, "-q")
    r = cordon.run(f, seed=11)
    with open(out / "summary.json") as fh:
        files = json.load(fh)
    assert without_timing(r.summary) == without_timing(files)
    assert r.summary["wall_seconds"] > 0
    header, rows = read_csv(out / "timeseries.csv")
    assert list(r.timeseries) == header
    assert len(rows) == 401
    for j, name in enumerate(header):
        col = r.timeseries[name]
        assert col.dtype == np.float64 and col.shape == (len(rows),)
        bad = [i for i, row in enumerate(rows) if not same_float(col[i], row[j])]
        assert not bad, f"{name}: rows {bad[:5]} differ"
    df = r.to_pandas()
    assert list(df.columns) == header and len(df) == len(rows)
    # Another seed is another run.
    other = cordon.run(f, seed=12)
    assert not np.array_equal(other.timeseries["A1_x"], r.timeseries["A1_x"])


def test_a_scenario_from_a_path_a_preset_a_toml_string_and_a_dict_runs_the_same():
    import tomllib

    text = short("paper-straight", 5.0)
    by_text = cordon.run(text)
    as_dict = tomllib.loads(text)
    by_dict = cordon.run(as_dict)
    assert without_timing(by_text.summary) | {"scenario": None} == without_timing(by_dict.summary) | {
        "scenario": None
    }
    for k in by_text.timeseries:
        np.testing.assert_array_equal(by_text.timeseries[k], by_dict.timeseries[k])
    preset = cordon.run("paper-straight")
    assert preset.summary["steps"] == 10000 and by_text.summary["steps"] == 500
    sc = cordon.load("paper-straight")
    assert sc.agents == ["A1", "A2", "A3"] and sc.rate == 100.0 and sc.law == "blf"
    assert ("A1", "A2") in sc.edges
    assert "paper-circle-noisy" in cordon.presets()


def test_a_refused_scenario_raises_scenario_error_naming_its_field():
    import tomllib

    d = tomllib.loads(short("paper-straight", 5.0))
    d["edges"][0]["lower"] = d["edges"][0]["desired"]
    with pytest.raises(cordon.ScenarioError) as e:
        cordon.load(d)
    assert "lower" in str(e.value) and e.value.field.startswith("edges")
    assert isinstance(e.value, ValueError)
    with pytest.raises(cordon.ScenarioError) as e:
        cordon.load(short("paper-straight", 5.0).replace("[control]", "[control]\nspeed_of_light = 3"))
    assert "speed_of_light" in str(e.value)
    with pytest.raises(cordon.ScenarioError) as e:
        cordon.load("no-such-preset")
    assert "not a built-in preset" in str(e.value)
    with pytest.raises(cordon.ScenarioError) as e:
        cordon.run("paper-straight", law="pid")
    assert e.value.field == "law"
    with pytest.raises(cordon.ScenarioError) as e:
        cordon.sweep("paper-circle-noisy", runs=2, vary={"control.formation_gain": [0.01, -1.0]})
    assert "formation_gain" in str(e.value) and "--vary point" in str(e.value)


def test_sweep_gives_the_rows_of_cordon_sweep(tmp_path):
    f = tmp_path / "circle.toml"
    f.write_text(short("paper-circle-noisy", 3.0))
    out = tmp_path / "sweep"
    cli("sweep", f, "--runs", 4, "--vary", "control.formation_gain=0.01,0.02", "--out", out, "-q")
    rows = cordon.sweep(f, runs=4, vary={"control.formation_gain": [0.01, 0.02]})
    header, lines = read_csv(out / "runs.csv")
    assert list(rows) == header
    assert rows["index"].dtype == np.int64 and rows["seed"].dtype == np.uint64
    assert rows["bounds_violated"].dtype == np.bool_
    assert rows["closest_edge"].dtype.kind == "U"
    for j, name in enumerate(header):
        if name == "wall_seconds":
            continue
        col = rows[name]
        for i, line in enumerate(lines):
            v = col[i]
            if col.dtype == np.bool_:
                assert v == (line[j] == "true"), (name, i)
            elif col.dtype.kind == "U":
                assert v == line[j], (name, i)
            elif col.dtype.kind in "iu":
                assert int(v) == int(line[j]), (name, i)
            else:
                assert same_float(float(v), line[j]), (name, i, v, line[j])


def test_stepping_to_the_end_reaches_the_final_positions_of_run_bit_for_bit():
    text = short("paper-circle-noisy", 5.0)
    sim = cordon.Simulation(text, seed=3)
    assert sim.steps == 500 and sim.dt == 0.01 and sim.t == 0.0
    while not sim.done:
        sim.step(50)
    final = np.array([a["final_position"] for a in cordon.run(text, seed=3).summary["agents"]])
    np.testing.assert_array_equal(sim.positions, final)
    assert sim.t == 5.0


def test_the_safe_keyword_is_the_command_lines_safe_flag(tmp_path):
    f = tmp_path / "circle.toml"
    f.write_text(short("paper-circle-noisy", 3.0))
    plain = cordon.run(f, seed=3)
    safe = cordon.run(f, seed=3, safe=True)
    assert safe.summary["safe"] and not plain.summary["safe"]
    out = tmp_path / "cli"
    cli("run", f, "--seed", 3, "--safe", "--out", out, "-q")
    with open(out / "summary.json") as fh:
        assert without_timing(safe.summary) == without_timing(json.load(fh))
    # The stepped run takes the same keyword and ends where run does.
    sim = cordon.Simulation(f, seed=3, safe=True)
    sim.step(sim.steps)
    final = np.array([a["final_position"] for a in safe.summary["agents"]])
    np.testing.assert_array_equal(sim.positions, final)
    # A sweep with safe=True is the sweep of control.safe = true.
    rows = cordon.sweep(f, runs=3, safe=True)
    same = cordon.sweep(f, runs=3, vary={"control.safe": [True]})
    for name in rows:
        if name not in ("wall_seconds", "control.safe"):
            np.testing.assert_array_equal(rows[name], same[name], err_msg=name)


def test_an_overridden_agent_moves_at_its_own_command_saturated_at_the_speed_limit():
    text = short("paper-straight", 5.0)
    sim = cordon.Simulation(text)
    plain = cordon.Simulation(text)
    before = sim.positions
    sim.step(override={"A2": (0.5, -0.25)})
    plain.step()
    after = sim.positions
    np.testing.assert_allclose(after[1] - before[1], np.array([0.5, -0.25]) * sim.dt, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(after[[0, 2]], plain.positions[[0, 2]])
    np.testing.assert_array_equal(sim.commands[1], [0.5, -0.25])
    # Beyond u_max (3 m/s) the command is saturated along its direction.
    sim.step(override={1: (30.0, 40.0)})
    np.testing.assert_allclose(sim.commands[1], [1.8, 2.4], rtol=1e-15)
    with pytest.raises(cordon.ScenarioError):
        sim.step(override={"A9": (0.0, 0.0)})
    with pytest.raises(cordon.ScenarioError):
        cordon.Simulation("paper-straight").step(override={0: (float("nan"), 0.0)})
    x, v = sim.target
    assert x.shape == (2,) and v.shape == (2,)
    assert set(sim.distances()) == set(sim.scenario.edges)


def test_shards_merged_in_python_equal_the_sweep_and_cordon_merge(tmp_path):
    text = short("paper-circle-noisy", 2.0)
    grid = {"control.formation_gain": [0.01, 0.02, 0.04]}
    whole = cordon.sweep(text, runs=3, vary=grid)
    shards = [cordon.sweep_shard(text, runs=3, vary=grid, shard=(i, 4)) for i in (3, 1, 4, 2)]
    merged = cordon.merge(shards, out=tmp_path / "merged")
    for k in whole:
        if k != "wall_seconds":
            np.testing.assert_array_equal(merged[k], whole[k], err_msg=k)
    for s in shards:
        s.write(tmp_path / f"shard{s.index}")
    cli("merge", tmp_path / "cli", *[tmp_path / f"shard{i}" for i in (1, 2, 3, 4)], "-q")
    a, b = read_csv(tmp_path / "cli" / "runs.csv"), read_csv(tmp_path / "merged" / "runs.csv")
    assert a[0] == b[0] and [r[:-1] for r in a[1]] == [r[:-1] for r in b[1]]
    with pytest.raises(cordon.ScenarioError, match="shards missing: 2/4"):
        cordon.merge([s for s in shards if s.index != 2])


def test_the_fig3_example_script_writes_its_figure(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "fig3.png"
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python" / "fig3.py"), "--out", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 20_000


def test_filter_and_extensions_reach_python_as_on_the_command_line():
    # [filter] cuts the command chatter; the summary says so, as cordon run's.
    plain = cordon.run(short("paper-circle-noisy", 10.0)).summary
    filtered = cordon.run(short("paper-circle-noisy", 10.0) + "\n[filter]\nalpha = 0.3\n").summary
    assert filtered["filter"] == {"alpha": 0.3, "velocity_alpha": 0.1}
    assert filtered["command_chatter"] < 0.5 * plain["command_chatter"]
    # The ring about a virtual agent runs through cordon.run ...
    ring = cordon.run(short("hexagon-virtual", 20.0)).summary
    assert ring["virtual_agent"]["gain"] == 0.1
    assert ring["closest_to_target"]["distance"] > 1.5
    assert not ring["bounds_violated"]
    # ... and the stepped Simulation refuses what it would ignore.
    for preset, field in (
        ("hexagon-virtual", "virtual_agent"),
        ("obstacle", "obstacles"),
        ("table2-tighten", "formation_changes"),
    ):
        with pytest.raises(cordon.ScenarioError) as e:
            cordon.Simulation(preset)
        assert e.value.field == field
