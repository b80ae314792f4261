"""Sweeps spread over workers: the Slurm job-array scripts of docs/slurm
run as Slurm would run them (each array task with its SLURM_ variables,
then the merge), and cordon.ray on a local Ray instance started here; both
give the rows of `cordon sweep`.
"""

import csv
import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
CORDON = os.environ.get("CORDON_BIN", str(ROOT / "target" / "debug" / "cordon"))
SLURM = ROOT / "docs" / "slurm"


def short_circle(tmp_path, duration=2.0):
    text = subprocess.run([CORDON, "presets", "paper-circle-noisy"], check=True, capture_output=True, text=True).stdout
    text = "\n".join(f"duration = {duration}" if l.startswith("duration =") else l for l in text.splitlines())
    f = tmp_path / "circle.toml"
    f.write_text(text + "\n")
    return f


def rows(path):
    with open(path, newline="") as f:
        r = list(csv.reader(f))
    wall = r[0].index("wall_seconds")
    return [row[:wall] + row[wall + 1 :] for row in r]


def run_array(env, tasks):
    """Runs sweep.sbatch as array tasks 1..tasks, then merge.sbatch, as Slurm would."""
    for i in range(1, tasks + 1):
        r = subprocess.run(["bash", str(SLURM / "sweep.sbatch")], env={**env, "SLURM_ARRAY_TASK_ID": str(i)},
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    r = subprocess.run(["bash", str(SLURM / "merge.sbatch")], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def whole_sweep(f, out, *flags):
    """`cordon sweep` of the test's grid, unsharded, into `out`; its rows."""
    subprocess.run([CORDON, "sweep", str(f), "--runs", "5", "--vary", "control.formation_gain=0.01,0.02",
                    *flags, "--out", str(out), "-q"], check=True)
    return rows(out / "runs.csv")


def test_the_slurm_array_scripts_shard_and_merge_into_the_rows_of_cordon_sweep(tmp_path):
    f = short_circle(tmp_path)
    out = tmp_path / "slurm"
    env = {
        **os.environ,
        "CORDON": CORDON,
        "CORDON_SCENARIO": str(f),
        "CORDON_RUNS": "5",
        "CORDON_OUT": str(out),
        "CORDON_VARY": "control.formation_gain=0.01,0.02",
        "SLURM_CPUS_PER_TASK": "1",
        "SLURM_ARRAY_TASK_COUNT": "3",
    }
    run_array(env, 3)
    plain = whole_sweep(f, tmp_path / "full")
    assert rows(out / "merged" / "runs.csv") == plain
    # CORDON_SAFE=1 shards the sweep of --safe; anything but 1 or 0 is refused.
    safe_out = tmp_path / "slurm-safe"
    safe_env = {**env, "CORDON_OUT": str(safe_out), "CORDON_SAFE": "1", "SLURM_ARRAY_TASK_COUNT": "2"}
    run_array(safe_env, 2)
    safe = whole_sweep(f, tmp_path / "full-safe", "--safe")
    assert rows(safe_out / "merged" / "runs.csv") == safe
    assert safe != plain
    r = subprocess.run(["bash", str(SLURM / "sweep.sbatch")],
                       env={**safe_env, "CORDON_SAFE": "yes", "SLURM_ARRAY_TASK_ID": "1"},
                       capture_output=True, text=True)
    assert r.returncode == 2 and "CORDON_SAFE" in r.stderr
    # A lost array task fails the merge, and it writes nothing.
    import shutil

    shutil.rmtree(out / "shards" / "2")
    shutil.rmtree(out / "merged")
    r = subprocess.run(["bash", str(SLURM / "merge.sbatch")], env=env, capture_output=True, text=True)
    assert r.returncode == 2 and "shards missing: 2/3" in r.stderr
    assert not (out / "merged").exists()
    # Outside an array the task script says what it needs.
    r = subprocess.run(["bash", str(SLURM / "sweep.sbatch")],
                       env={k: v for k, v in env.items() if not k.startswith("SLURM_ARRAY")},
                       capture_output=True, text=True)
    assert r.returncode != 0 and "Slurm array task" in r.stderr


def test_a_ray_sweep_on_a_local_two_worker_instance_gives_the_rows_of_cordon_sweep(tmp_path):
    ray = pytest.importorskip("ray")
    import cordon
    import cordon.ray

    f = short_circle(tmp_path)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        seen = []
        got = cordon.ray.sweep(f, runs=6, shards=5, vary={"control.formation_gain": [0.01, 0.02]},
                               progress=lambda *a: seen.append(a), out=tmp_path / "ray")
        assert [s[0] for s in seen] == [1, 2, 3, 4, 5] and seen[-1][2:] == (12, 12)
        with pytest.raises(cordon.ScenarioError, match="formation_gain"):
            cordon.ray.sweep(f, runs=2, shards=2, vary={"control.formation_gain": [-1.0]})
        safe = cordon.ray.sweep(f, runs=4, shards=3, safe=True, progress=False)
    finally:
        ray.shutdown()
    # safe=True is the sweep of the safe mode, and the safe mode changes the runs.
    whole_safe = cordon.sweep(f, runs=4, safe=True)
    plain = cordon.sweep(f, runs=4)
    for k in whole_safe:
        if k != "wall_seconds":
            np.testing.assert_array_equal(safe[k], whole_safe[k], err_msg=k)
    assert any(not np.array_equal(whole_safe[k], plain[k], equal_nan=True)
               for k in whole_safe if k != "wall_seconds" and whole_safe[k].dtype.kind == "f")
    whole = cordon.sweep(f, runs=6, vary={"control.formation_gain": [0.01, 0.02]})
    for k in whole:
        if k != "wall_seconds":
            np.testing.assert_array_equal(got[k], whole[k], err_msg=k)
    full = tmp_path / "full"
    subprocess.run([CORDON, "sweep", str(f), "--runs", "6", "--vary", "control.formation_gain=0.01,0.02",
                    "--out", str(full), "-q"], check=True)
    assert rows(tmp_path / "ray" / "runs.csv") == rows(full / "runs.csv")
