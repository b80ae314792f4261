"""Sweeps fanned out as Ray tasks, one shard each.

::

    import ray, cordon.ray
    ray.init()                      # or ray.init(address="auto") on a cluster
    rows = cordon.ray.sweep("paper-circle-noisy", runs=20000, shards=40)

Each task runs :func:`cordon.sweep_shard` through the bindings on a worker
and returns its shard as text (``shard.json`` and ``runs.csv``), so no file
system is shared; the driver checks and joins them with :func:`cordon.merge`
into the rows ``cordon sweep`` gives. The same code runs on a Ray cluster
unchanged: start the cluster (``ray start --head`` on one machine, ``ray
start --address=HEAD:6379`` on the others, each with ``pip install .`` of
this repository), then call ``ray.init(address="auto")`` before this.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Union

import numpy as np

import cordon

try:
    import ray as _ray
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError("cordon.ray needs Ray: pip install 'ray'") from e


@_ray.remote
def _shard_task(text: str, source: str, runs: int, shard, law, vary, threads, safe):
    sc = cordon.Scenario(text, source)
    s = cordon.sweep_shard(sc, runs=runs, shard=shard, law=law, vary=vary, threads=threads, safe=safe)
    return s.index, s.count, s.json, s.csv, s.wall_seconds


def _print_progress(done: int, total: int, runs_done: int, runs_total: int) -> None:
    sys.stderr.write(f"\r{done}/{total} shards, {runs_done}/{runs_total} runs")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def sweep(
    scenario: cordon.ScenarioLike,
    *,
    runs: int,
    shards: int,
    law: Optional[str] = None,
    vary: Optional[Mapping[str, Sequence[Any]]] = None,
    safe: bool = False,
    threads_per_task: int = 1,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    progress: Union[bool, Callable[[int, int, int, int], None]] = True,
) -> Dict[str, np.ndarray]:
    """Runs the sweep :func:`cordon.sweep` would run as ``shards`` Ray
    tasks, and returns the same columns (rows equal to ``cordon sweep``'s,
    timings aside).

    ``law``, ``vary`` and ``safe`` are those of :func:`cordon.sweep`
    (``safe=True`` is ``--safe``: every point in the safe mode).

    Ray must be initialised (``ray.init``). Each task takes
    ``threads_per_task`` CPUs and runs its shard on as many threads.
    ``progress`` is True (a line on standard error), False, or a function
    called as ``progress(shards_done, shards, runs_done, runs)`` after each
    shard. With ``out``, writes ``runs.csv``, ``sweep.json`` and the plot
    there, as ``cordon merge OUT`` does.
    """
    if not _ray.is_initialized():
        raise RuntimeError("cordon.ray.sweep: call ray.init() first (ray.init(address='auto') on a cluster)")
    sc = cordon.load(scenario)
    shards = int(shards)
    if shards < 1:
        raise cordon.ScenarioError(f"shards: must be at least 1, got {shards}", "shards")
    vary = dict(vary) if vary else None
    # Every grid point is validated here, before any task starts: a bad
    # grid fails at once with the message that names its field.
    cordon._cordon.sweep_validate(sc.text, sc.source, int(runs), law, cordon._vary_specs(vary), bool(safe))
    task = _shard_task.options(num_cpus=threads_per_task)
    pending = [
        task.remote(sc.text, sc.source, int(runs), (i, shards), law, vary, int(threads_per_task), bool(safe))
        for i in range(1, shards + 1)
    ]
    report = _print_progress if progress is True else (progress or None)
    done, results, runs_done, runs_total = 0, [], 0, None
    while pending:
        ready, pending = _ray.wait(pending, num_returns=1)
        for r in ready:
            index, count, j, c, wall = _ray.get(r)
            results.append(cordon.Shard(index, count, j, c, wall))
            done += 1
            runs_done += c.count("\n") - 1
            if runs_total is None:
                import json

                runs_total = json.loads(j)["sweep"]["planned_runs"]
            if report:
                report(done, shards, runs_done, runs_total)
    return cordon.merge(results, out=out)
