#!/usr/bin/env python3
"""The Python package against the command line, and Ray on one worker
against two, on the same machine, in one command.

    python3 bench/python_bindings.py            # installs into bench/.venv-py, then measures
    python3 bench/python_bindings.py --quick    # fewer repeats, 2,000 runs for Ray

Makes bench/.venv-py (once) with `pip install .` of this repository (the
release build of the bindings) and Ray, builds the release `cordon`, then
times:

* `run` of paper-straight: the simulating time (`summary.json`'s
  `wall_seconds`) of `cordon.run` against `cordon run`'s, best of several;
  and the whole `cordon.run` call (load, simulate, the time series as
  arrays);
* a sweep of 10,000 runs of paper-circle-noisy: `cordon.sweep` (the whole
  call, the columns as arrays) against the whole `cordon sweep` command,
  and the simulating time of each;
* `cordon.ray.sweep` of 20,000 runs of paper-circle-noisy in 16 shards on a
  local Ray instance with one worker and with two (each after one warm-up
  task, so worker start-up is not counted), and the merged rows against
  `cordon.sweep`'s.

Prints the ratios and writes them to bench/out/python.json.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
VENV = ROOT / "bench" / ".venv-py"


def outer(argv):
    py = VENV / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    if not py.exists() or "--reinstall" in argv or not (VENV / ".installed").exists():
        subprocess.run([str(py), "-m", "pip", "install", "-q", str(ROOT), "ray==2.61.0"], check=True)
        (VENV / ".installed").write_text("")
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "cordon-cli"], cwd=ROOT, check=True)
    os.execv(str(py), [str(py), __file__, "--inner", *[a for a in argv if a != "--reinstall"]])


def best(f, n):
    return min(f() for _ in range(n))


def inner(quick: bool):
    import numpy as np

    import cordon
    import cordon.ray
    import ray

    cli = str(ROOT / "target" / "release" / "cordon")
    reps = 3 if quick else 7
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="cordon-bench-py-"))
    res = {}

    def cli_run():
        out = tmp / "run"
        subprocess.run([cli, "run", "paper-straight", "--out", str(out), "-q"], check=True)
        return json.loads((out / "summary.json").read_text())["wall_seconds"]

    def py_run():
        return cordon.run("paper-straight").summary["wall_seconds"]

    def py_call():
        t = time.perf_counter()
        cordon.run("paper-straight")
        return time.perf_counter() - t

    a, b, c = best(cli_run, reps), best(py_run, reps), best(py_call, reps)
    res["run"] = {"cli_simulating_s": a, "python_simulating_s": b, "ratio": b / a, "python_whole_call_s": c}
    print(f"run paper-straight: simulating {b * 1e3:.3f} ms from Python, {a * 1e3:.3f} ms from the CLI: "
          f"{b / a:.3f}x (whole Python call {c * 1e3:.2f} ms)")

    runs = 10_000

    def cli_sweep():
        out = tmp / "sweep"
        t = time.perf_counter()
        subprocess.run([cli, "sweep", "paper-circle-noisy", "--runs", str(runs), "--out", str(out), "-q"], check=True)
        whole = time.perf_counter() - t
        return whole, json.loads((out / "sweep.json").read_text())["wall_seconds"]

    def py_sweep():
        t = time.perf_counter()
        rows = cordon.sweep("paper-circle-noisy", runs=runs)
        whole = time.perf_counter() - t
        return whole, float(np.sum(rows["wall_seconds"]))

    sr = 2 if quick else 3
    cw = min(cli_sweep() for _ in range(sr))
    pw = min(py_sweep() for _ in range(sr))
    res["sweep"] = {"runs": runs, "cli_whole_s": cw[0], "python_whole_s": pw[0], "ratio": pw[0] / cw[0],
                    "cli_simulating_s": cw[1]}
    print(f"sweep of {runs} runs: {pw[0]:.3f} s from Python, {cw[0]:.3f} s for `cordon sweep`: {pw[0] / cw[0]:.3f}x")

    ray_runs = 2_000 if quick else 20_000
    timings = {}
    for workers in (1, 2):
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
        try:
            cordon.ray.sweep("paper-circle-noisy", runs=workers * 2, shards=workers, progress=False)
            t = time.perf_counter()
            got = cordon.ray.sweep("paper-circle-noisy", runs=ray_runs, shards=16, progress=False)
            timings[workers] = time.perf_counter() - t
        finally:
            ray.shutdown()
    whole = cordon.sweep("paper-circle-noisy", runs=ray_runs)
    def equal(a, b):
        return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")

    same = all(equal(got[k], whole[k]) for k in whole if k != "wall_seconds")
    res["ray"] = {"runs": ray_runs, "one_worker_s": timings[1], "two_workers_s": timings[2],
                  "speedup": timings[1] / timings[2], "rows_equal_to_sweep": same}
    print(f"Ray sweep of {ray_runs} runs in 16 shards: {timings[1]:.3f} s on one worker, {timings[2]:.3f} s on two: "
          f"{timings[1] / timings[2]:.2f}x; rows equal to cordon.sweep's: {same}")
    out = ROOT / "bench" / "out"
    out.mkdir(exist_ok=True)
    (out / "python.json").write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--reinstall", action="store_true", help="reinstall the package into bench/.venv-py")
    a = ap.parse_args()
    if a.inner:
        inner(a.quick)
    else:
        outer(sys.argv[1:])
