#!/usr/bin/env python3
"""cordon beside plain NumPy, on the same machine, in one command.

    python3 bench/compare.py            # full comparison (a few minutes)
    python3 bench/compare.py --quick    # fewer repeats, no 10^6 ring

Builds cordon in release mode, makes a virtual environment with NumPy and
JAX (bench/requirements.txt) in bench/.venv if there is none, then times:

* paper-straight (3 agents, 10,000 steps) and paper-circle-noisy (3 agents,
  6,000 steps, noise): `cordon run` with outputs off, its `wall_seconds`,
  against the NumPy loop (`numpy_baseline.py`, edge-vectorised and plain
  per-agent versions), each the best of several runs;
* `cordon sweep paper-circle-noisy --runs 10000`: wall time per run against
  one run of each NumPy loop, and against the same sweep in JAX
  (`jax_baseline.py sweep`: float64, `lax.scan` over the steps, `vmap`
  over the seeds, `pmap` over the cores), seconds per run;
* rings of N = 10^4, 10^5 (and 10^6) agents with k = 2, 100 steps at 100 Hz,
  outputs off: agent-steps per second against the vectorised NumPy version,
  stepping only and with the per-step metrics cordon keeps (edge minima,
  maxima and violations, triangle orientation, largest command); the same
  rings again with every agent and edge a row of CSV files, each edge its
  own bounds (`explicit`), against the JAX step (`jax_baseline.py ring`:
  one jit-compiled `lax.fori_loop`, float64), stepping only and with the
  same metrics;
* beside each ring, the reference kernel `ring_floor` (an example of
  cordon-core): the same BLF step over contiguous arrays at the ring's fixed
  neighbour offsets, in 8-lane vectors, with no neighbour lists and no
  metrics, and again with each edge's smallest and largest squared distance.
  It is the least work a step can do, so it bounds what any simulator of
  this loop reaches on the machine; it checks its final positions against
  cordon's run of the same ring.
* loading: `cordon check` of a ring of 10^5 (and 10^6) agents, k = 2, with
  every edge its own row in CSV files (`agents_file`, `edges_file`), its
  wall time and peak memory, beside the same 10^5 ring written in TOML;
* the ring of 10^5 agents again with distance and target-velocity noise
  (every agent deciding from its own measurements), alternating with the
  exact ring, and the ratio of their medians;
* the order and collision checks (`ring_checks`, an example of cordon-core):
  400 steps of a ring of 10^5 agents with the `ring-large` preset's gains,
  with every per-step metric and again without the proximity pass (closest
  approach of two agents, edge crossings), alternately; the ratio is what
  those checks cost.
* vehicle runs (500 Hz physics, PX4-like autopilot, lidar and camera): two
  hexarotors of Table 1 case 4 for 100 s, and a ring of 100 hexarotors for
  60 s: simulated time, take-off included, against computing time.

Prints a table of ratios and writes it to bench/out/results.json. Only the
simulating is timed on either side (cordon's `wall_seconds`, NumPy's stepping
loop), never parsing, set-up or output.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "bench"
VENV = BENCH / ".venv"
CORDON = ROOT / "target" / "release" / "cordon"
FLOOR = ROOT / "target" / "release" / "examples" / "ring_floor"
CHECKS = ROOT / "target" / "release" / "examples" / "ring_checks"


def sh(cmd, **kw) -> str:
    r = subprocess.run(cmd, check=True, capture_output=True, text=True, **kw)
    return r.stdout


def numpy_python() -> str:
    """bench/.venv's Python, with bench/requirements.txt (NumPy, JAX)
    installed: made if there is none, completed if a package is missing."""
    py = VENV / "bin" / "python"
    if not py.exists():
        print("creating bench/.venv with NumPy and JAX ...", file=sys.stderr)
        venv.create(VENV, with_pip=True)
    if subprocess.run([str(py), "-c", "import numpy, jax"], capture_output=True).returncode != 0:
        print("installing bench/requirements.txt into bench/.venv ...", file=sys.stderr)
        sh([str(py), "-m", "pip", "install", "-q", "-r", str(BENCH / "requirements.txt")])
    return str(py)


def numpy_env() -> dict:
    # Older OpenBLAS workarounds slow a current NumPy; unset them for timing.
    env = dict(os.environ)
    env.pop("OPENBLAS_CORETYPE", None)
    env.pop("OPENBLAS_L2_SIZE", None)
    return env


def run_numpy(py: str, *args: str) -> dict:
    out = sh([py, str(BENCH / "numpy_baseline.py"), *args, "--json"], env=numpy_env())
    return json.loads(out)


def run_jax(py: str, *args: str) -> dict:
    out = sh([py, str(BENCH / "jax_baseline.py"), *args, "--json"], env=numpy_env())
    return json.loads(out)


def cordon_run(scenario_text: str, repeat: int, tmp: Path) -> dict:
    """The fastest of `repeat` runs of the scenario text (wall_seconds)."""
    f = tmp / "scenario.toml"
    f.write_text(scenario_text)
    return cordon_run_file(f, repeat, tmp)


def outputs_off(text: str) -> str:
    return text + "\n[output]\ntimeseries = false\nplots = false\n"


RING = """name = "ring-bench"
duration = 1.0
[control]
target_gain = 0.03
formation_gain = 0.01
max_speed = 3.0
rate = 100.0
[target]
motion = "stationary"
position = [0.0, 0.0]
[formation]
kind = "ring"
agents = {n}
spacing = 1.0
neighbours = 2
bounds = 0.1
[output]
every = 1000
timeseries = false
plots = false
summary_lists = false
"""


# The same ring with distance and target-velocity noise: every agent
# decides from its own noisy measurements (the per-agent path).
RING_NOISY = RING + "[noise]\ndistance = 0.02\ntarget_velocity = 0.02\nseed = 7\n"

# The ring's other tables when its agents and edges are CSV rows.
RING_EXPLICIT = RING.split("[formation]")[0] + "[output]" + RING.split("[output]")[1]


def cordon_run_file(scenario: Path, repeat: int, tmp: Path) -> dict:
    """The fastest of `repeat` runs of the scenario file (wall_seconds)."""
    best = None
    for _ in range(repeat):
        out = tmp / "out"
        sh([str(CORDON), "run", str(scenario), "--out", str(out), "-q"])
        s = json.loads((out / "summary.json").read_text())
        if best is None or s["wall_seconds"] < best["wall_seconds"]:
            best = s
    return best


VEHICLE_RING = """name = "vehicle-ring-bench"
duration = 60.0
[control]
target_gain = 0.0005
formation_gain = 0.01
max_speed = 1.0
rate = 60.0
[target]
motion = "straight"
position = [0.0, 0.0]
velocity = [0.2, 0.0]
[formation]
kind = "ring"
agents = 100
spacing = 2.0
neighbours = 1
bounds = 0.3
[vehicle]
model = "typhoon-h480"
[output]
timeseries = false
plots = false
"""


LOAD_HEAD = ('name = "csv-ring"\nduration = 1.0\n[control]\ntarget_gain = 1e-9\nformation_gain = 0.01\n'
             'max_speed = 1.0\nrate = 100.0\n[target]\nmotion = "stationary"\nposition = [0.0, 0.0]\n')


def write_ring_files(n: int, d: Path, head: str = LOAD_HEAD, toml: bool = True) -> tuple:
    """A ring of n agents at 1 m spacing, k = 2, every edge its own row
    with its own bounds: agents.csv, edges.csv, the scenario naming them
    (`head` its other tables), and the same ring in TOML ([[agents]],
    [[edges]]) when `toml` and n is at most 10^5. It is NumPy's and JAX's
    ring (`numpy_baseline.ring`) to the bit: agent i at angle 2 pi i / n on
    a circle of radius n / (2 pi), each edge's desired distance the
    distance between its ends as written, its bounds 0.9 and 1.1 times it
    (so the bounds differ from edge to edge in their last digits, as a
    converted data set's do)."""
    import math
    radius = n * 1.0 / (2.0 * math.pi)
    agents = ["id,x,y,standoff"]
    edges = ["a,b,desired,lower,upper"]
    xy = []
    for k in range(n):
        a = 2.0 * math.pi * k / n
        xy.append((radius * math.cos(a), radius * math.sin(a)))
        agents.append(f"A{k},{xy[-1][0]!r},{xy[-1][1]!r},{radius!r}")
    for j in (1, 2):
        for k in range(n):
            dx, dy = xy[k][0] - xy[(k + j) % n][0], xy[k][1] - xy[(k + j) % n][1]
            c = math.sqrt(dx * dx + dy * dy)
            edges.append(f"A{k},A{(k + j) % n},{c!r},{c * (1.0 - 0.1)!r},{c * (1.0 + 0.1)!r}")
    (d / "agents.csv").write_text("\n".join(agents) + "\n")
    (d / "edges.csv").write_text("\n".join(edges) + "\n")
    csv_s = d / "csv.toml"
    csv_s.write_text('agents_file = "agents.csv"\nedges_file = "edges.csv"\n' + head)
    toml_s = None
    if toml and n <= 100_000:
        rows = [head]
        for line in agents[1:]:
            i, x, y, r = line.split(",")
            rows.append(f'[[agents]]\nid = "{i}"\nposition = [{x}, {y}]\nstandoff = {r}\n')
        for line in edges[1:]:
            a, b, de, lo, hi = line.split(",")
            rows.append(f'[[edges]]\nbetween = ["{a}", "{b}"]\ndesired = {de}\nlower = {lo}\nupper = {hi}\n')
        toml_s = d / "toml.toml"
        toml_s.write_text("".join(rows))
    return csv_s, toml_s


def write_ring_files_apart(n: int, d: Path, head: str = LOAD_HEAD, toml: bool = True) -> tuple:
    """`write_ring_files` in a Python process of its own, so that this one
    stays small: a child's peak resident memory (`ru_maxrss`) counts from
    its parent's at the fork, so a large bench process would inflate every
    `cordon check` measured after it."""
    code = ("import json, sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); import compare; "
            "a = json.loads(sys.argv[2]); "
            "r = compare.write_ring_files(a['n'], Path(a['d']), a['head'], a['toml']); "
            "print(json.dumps([None if p is None else str(p) for p in r]))")
    out = sh([sys.executable, "-c", code, str(BENCH), json.dumps(dict(n=n, d=str(d), head=head, toml=toml))])
    csv_s, toml_s = json.loads(out)
    return Path(csv_s), None if toml_s is None else Path(toml_s)


def timed_check(scenario: Path) -> tuple:
    """`cordon check` of a scenario: wall seconds and peak resident MB."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(CORDON), "check", str(scenario)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise RuntimeError(f"cordon check {scenario}: {proc.stderr.read().decode()}")
    return wall, usage.ru_maxrss / 1024.0


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats and no 10^6-agent ring")
    p.add_argument("--no-build", action="store_true", help="use the existing release build")
    a = p.parse_args()
    repeat = 3 if a.quick else 7
    if not a.no_build:
        print("building cordon (release) ...", file=sys.stderr)
        subprocess.run(["cargo", "build", "--release", "-q", "-p", "cordon-cli"], cwd=ROOT, check=True)
        for ex in ["ring_floor", "ring_checks"]:
            subprocess.run(["cargo", "build", "--release", "-q", "-p", "cordon-core", "--example", ex],
                           cwd=ROOT, check=True)
    py = numpy_python()
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="cordon-bench-"))
    try:
        straight = (ROOT / "scenarios" / "paper-straight.toml").read_text()
        circle = (ROOT / "scenarios" / "paper-circle-noisy.toml").read_text()

        print("paper-straight ...", file=sys.stderr)
        c = cordon_run(outputs_off(straight), repeat, tmp)
        nl = run_numpy(py, "straight", "--repeat", str(repeat))
        npl = run_numpy(py, "straight", "--impl", "plain", "--repeat", str(max(2, repeat // 2)))
        rows.append(dict(case="paper-straight run (10,000 steps)", cordon_s=c["wall_seconds"],
                         numpy_loop_s=nl["wall_seconds_best"], numpy_plain_s=npl["wall_seconds_best"]))

        print("paper-circle-noisy ...", file=sys.stderr)
        c = cordon_run(outputs_off(circle), repeat, tmp)
        cl = run_numpy(py, "circle-noisy", "--repeat", str(repeat))
        cpl = run_numpy(py, "circle-noisy", "--impl", "plain", "--repeat", str(max(2, repeat // 2)))
        rows.append(dict(case="paper-circle-noisy run (6,000 steps, noise)", cordon_s=c["wall_seconds"],
                         numpy_loop_s=cl["wall_seconds_best"], numpy_plain_s=cpl["wall_seconds_best"]))

        print("sweep of 10,000 noisy runs ...", file=sys.stderr)
        sweep_runs = 2000 if a.quick else 10000
        out = tmp / "sweep"
        sh([str(CORDON), "sweep", str(ROOT / "scenarios" / "paper-circle-noisy.toml"), "--out", str(out),
            "--runs", str(sweep_runs), "-q"])
        sj = json.loads((out / "sweep.json").read_text())
        per_run = sj["wall_seconds"] / sj["runs"]
        rows.append(dict(case=f"sweep paper-circle-noisy, per run ({sj['runs']} runs in "
                              f"{sj['wall_seconds']:.2f} s, {sj['threads']} threads)",
                         cordon_s=per_run, numpy_loop_s=cl["wall_seconds_best"],
                         numpy_plain_s=cpl["wall_seconds_best"]))
        print("the same sweep in JAX (vmap over seeds, pmap over cores) ...", file=sys.stderr)
        js = run_jax(py, "sweep", "--runs", "500" if a.quick else "2000", "--repeat", "2")
        jax_sweep = dict(cordon_s_per_run=per_run, cordon_runs=sj["runs"], jax_s_per_run=js["seconds_per_run"],
                         jax_runs=js["runs"], jax_devices=js["devices"], ratio=js["seconds_per_run"] / per_run)

        ring_rows = []
        sizes = [10_000, 100_000] if a.quick else [10_000, 100_000, 1_000_000]
        for n in sizes:
            print(f"ring of {n} agents ...", file=sys.stderr)
            c = cordon_run(RING.format(n=n), 3 if n < 1_000_000 else 2, tmp)
            d = tmp / f"explicit-{n}"
            d.mkdir()
            ex_s, _ = write_ring_files_apart(n, d, head=RING_EXPLICIT, toml=False)
            ce = cordon_run_file(ex_s, 3 if n < 1_000_000 else 2, tmp)
            shutil.rmtree(d)
            reps = "3" if n < 1_000_000 else "1"
            jreps = "3" if n < 1_000_000 else "2"
            jv = run_jax(py, "ring", "--n", str(n), "--k", "2", "--steps", "100", "--repeat", jreps)
            jm = run_jax(py, "ring", "--n", str(n), "--k", "2", "--steps", "100", "--repeat", jreps, "--metrics")
            nv = run_numpy(py, "ring", "--n", str(n), "--k", "2", "--steps", "100", "--repeat", reps)
            nm = run_numpy(py, "ring", "--n", str(n), "--k", "2", "--steps", "100", "--repeat", reps,
                           "--metrics")
            steps = c["steps"]
            fl = json.loads(sh([str(FLOOR), str(n), "--k", "2", "--steps", str(steps), "--repeat", "5",
                                "--check"]))
            fs = json.loads(sh([str(FLOOR), str(n), "--k", "2", "--steps", str(steps), "--repeat", "5",
                                "--stats"]))
            ring_rows.append(dict(agents=n, steps=steps,
                                  floor_ns_per_agent_step=fl["ns_per_agent_step"],
                                  floor_max_position_difference_m=fl["max_position_difference_m"],
                                  floor_stats_ns_per_agent_step=fs["ns_per_agent_step"],
                                  cordon_agent_steps_per_s=n * steps / c["wall_seconds"],
                                  cordon_ns_per_agent_step=1e9 * c["wall_seconds"] / (n * steps),
                                  numpy_agent_steps_per_s=nv["agent_steps_per_second"],
                                  numpy_metrics_agent_steps_per_s=nm["agent_steps_per_second"],
                                  cordon_explicit_agent_steps_per_s=n * ce["steps"] / ce["wall_seconds"],
                                  cordon_explicit_ns_per_agent_step=1e9 * ce["wall_seconds"] / (n * ce["steps"]),
                                  jax_agent_steps_per_s=jv["agent_steps_per_second"],
                                  jax_metrics_agent_steps_per_s=jm["agent_steps_per_second"],
                                  jax_devices=jv["devices"]))
        print("the ring of 100,000 agents with noise, alternating with the exact one ...", file=sys.stderr)
        exact_s, noisy_s = [], []
        for _ in range(3 if a.quick else 5):
            exact_s.append(cordon_run(RING.format(n=100_000), 1, tmp)["wall_seconds"])
            noisy_s.append(cordon_run(RING_NOISY.format(n=100_000), 1, tmp)["wall_seconds"])
        ns = 1e9 / (100_000 * 100)
        noisy = dict(agents=100_000, steps=100, exact_ns=sorted(x * ns for x in exact_s),
                     noisy_ns=sorted(x * ns for x in noisy_s))
        noisy["ratio_median"] = statistics.median(noisy["noisy_ns"]) / statistics.median(noisy["exact_ns"])
        print("order and collision checks on a ring of 100,000 agents ...", file=sys.stderr)
        checks = json.loads(sh([str(CHECKS), "100000", "--steps", "400", "--repeat", "3" if a.quick else "5"]))
        vehicle_rows = []
        t1c4 = (ROOT / "scenarios" / "table1-case4.toml").read_text().replace("duration = 200.0", "duration = 100.0")
        for case, text in [("2 hexarotors, Table 1 case 4, 100 s, lidar and camera", t1c4),
                           ("100 hexarotors in a ring, 60 s, lidar and camera", VEHICLE_RING)]:
            print(f"{case} ...", file=sys.stderr)
            c = cordon_run(outputs_off(text) if "[output]" not in text else text, 3, tmp)
            simulated = c["duration"] + c["vehicle"]["law_start"]
            vehicle_rows.append(dict(case=case, simulated_s=simulated, cordon_s=c["wall_seconds"],
                                     real_time_factor=simulated / c["wall_seconds"],
                                     physics_steps=c["vehicle"]["physics_steps"]))
        load_rows = []
        for n in ([100_000] if a.quick else [100_000, 1_000_000]):
            print(f"loading a ring of {n} agents from CSV files ...", file=sys.stderr)
            d = tmp / f"load-{n}"
            d.mkdir()
            csv_s, toml_s = write_ring_files_apart(n, d)
            wall, mb = min(timed_check(csv_s) for _ in range(3))
            row = dict(agents=n, edges=2 * n, csv_bytes=(d / "agents.csv").stat().st_size
                       + (d / "edges.csv").stat().st_size, csv_check_s=wall, csv_peak_mb=mb)
            if toml_s is not None:
                tw, tmb = timed_check(toml_s)
                row.update(toml_bytes=toml_s.stat().st_size, toml_check_s=tw, toml_peak_mb=tmb)
            load_rows.append(row)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"\nmachine: {machine()}")
    print(f"NumPy {nl['numpy']}, JAX {js['jax']} (x64, {js['devices']} CPU devices), Python {nl['python']}\n")
    print("| case | cordon (s) | NumPy loop (s) | ratio | NumPy plain (s) | ratio |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        r["ratio_loop"] = r["numpy_loop_s"] / r["cordon_s"]
        r["ratio_plain"] = r["numpy_plain_s"] / r["cordon_s"]
        print(f"| {r['case']} | {r['cordon_s']:.6f} | {r['numpy_loop_s']:.4f} | {r['ratio_loop']:.0f}x "
              f"| {r['numpy_plain_s']:.4f} | {r['ratio_plain']:.0f}x |")
    print("\n| ring, k = 2, 100 steps | cordon agent-steps/s | ns per agent-step "
          "| NumPy vectorised agent-steps/s | ratio | NumPy with cordon's metrics | ratio |")
    print("|---|---|---|---|---|---|---|")
    for r in ring_rows:
        r["ratio"] = r["cordon_agent_steps_per_s"] / r["numpy_agent_steps_per_s"]
        r["ratio_metrics"] = r["cordon_agent_steps_per_s"] / r["numpy_metrics_agent_steps_per_s"]
        print(f"| {r['agents']:,} agents | {r['cordon_agent_steps_per_s']:.3g} | {r['cordon_ns_per_agent_step']:.1f} "
              f"| {r['numpy_agent_steps_per_s']:.3g} | {r['ratio']:.1f}x "
              f"| {r['numpy_metrics_agent_steps_per_s']:.3g} | {r['ratio_metrics']:.1f}x |")
    print("\n| sweep paper-circle-noisy | cordon s per run | JAX s per run | JAX / cordon |")
    print("|---|---|---|---|")
    print(f"| cordon {jax_sweep['cordon_runs']} runs, JAX {jax_sweep['jax_runs']} runs "
          f"(vmap over seeds, pmap over {jax_sweep['jax_devices']} cores) | {jax_sweep['cordon_s_per_run']:.6f} "
          f"| {jax_sweep['jax_s_per_run']:.6f} | {jax_sweep['ratio']:.1f}x |")
    print("\n| ring, k = 2, 100 steps, all metrics | cordon generated ns/agent-step | cordon explicit (CSV, "
          "each edge its own bounds) | JAX jit, stepping only | JAX with cordon's metrics "
          "| explicit vs JAX | explicit vs JAX with metrics |")
    print("|---|---|---|---|---|---|---|")
    for r in ring_rows:
        r["explicit_over_jax"] = r["cordon_explicit_agent_steps_per_s"] / r["jax_agent_steps_per_s"]
        r["explicit_over_jax_metrics"] = r["cordon_explicit_agent_steps_per_s"] / r["jax_metrics_agent_steps_per_s"]
        print(f"| {r['agents']:,} agents | {r['cordon_ns_per_agent_step']:.1f} "
              f"| {r['cordon_explicit_ns_per_agent_step']:.1f} | {1e9 / r['jax_agent_steps_per_s']:.1f} "
              f"| {1e9 / r['jax_metrics_agent_steps_per_s']:.1f} | {r['explicit_over_jax']:.1f}x "
              f"| {r['explicit_over_jax_metrics']:.1f}x |")
    print("\n| ring, k = 2, 100 steps | floor kernel ns per agent-step | vs NumPy vectorised "
          "| floor with edge min/max | vs NumPy vectorised | cordon / floor with edge min/max |")
    print("|---|---|---|---|---|---|")
    for r in ring_rows:
        numpy_ns = 1e9 / r["numpy_agent_steps_per_s"]
        r["floor_ratio"] = numpy_ns / r["floor_ns_per_agent_step"]
        r["floor_stats_ratio"] = numpy_ns / r["floor_stats_ns_per_agent_step"]
        r["cordon_over_floor_stats"] = r["cordon_ns_per_agent_step"] / r["floor_stats_ns_per_agent_step"]
        print(f"| {r['agents']:,} agents | {r['floor_ns_per_agent_step']:.2f} | {r['floor_ratio']:.1f}x "
              f"| {r['floor_stats_ns_per_agent_step']:.2f} | {r['floor_stats_ratio']:.1f}x "
              f"| {r['cordon_over_floor_stats']:.1f} |")
    if ring_rows:
        d = max(r["floor_max_position_difference_m"] for r in ring_rows)
        print(f"\nfloor kernel against cordon's run of the same ring: final positions within {d:.1e} m")
    if len(ring_rows) >= 2:
        lo, hi = ring_rows[0], ring_rows[-1]
        print(f"\ntime per agent-step, {hi['agents']:,} vs {lo['agents']:,} agents: "
              f"{hi['cordon_ns_per_agent_step'] / lo['cordon_ns_per_agent_step']:.2f}x")
    print("\n| ring of 10^5 agents, 400 steps, ring-large gains | ns per agent-step, best (median) |")
    print("|---|---|")
    print(f"| every metric | {checks['with_ns_per_agent_step']:.1f} ({checks['with_median']:.1f}) |")
    print(f"| without the order and collision checks | {checks['without_ns_per_agent_step']:.1f} "
          f"({checks['without_median']:.1f}) |")
    print(f"| what the checks cost | {100 * (checks['ratio'] - 1):+.0f} % "
          f"({100 * (checks['ratio_median'] - 1):+.0f} %), {checks['threads']} threads, "
          f"{checks['builds']} list builds, {checks['checks']} displacement checks |")
    print("\n| ring of 10^5 agents, k = 2, 100 steps, every metric | fastest | median | slowest (ns per agent-step) |")
    print("|---|---|---|---|")
    for name, key in [("exact measurements", "exact_ns"), ("distance and target-velocity noise", "noisy_ns")]:
        v = noisy[key]
        print(f"| {name} | {v[0]:.1f} | {statistics.median(v):.1f} | {v[-1]:.1f} |")
    print(f"| noisy against exact, medians (asked: at most 2) | | {noisy['ratio_median']:.2f}x | |")
    print("\n| vehicle run (500 Hz physics) | simulated, take-off included (s) | computing (s) | times real time |")
    print("|---|---|---|---|")
    for r in vehicle_rows:
        print(f"| {r['case']} | {r['simulated_s']:.1f} | {r['cordon_s']:.3f} | {r['real_time_factor']:.0f}x |")
    print("\n| `cordon check` of a ring, k = 2, every edge its own row | files (MB) | seconds | peak memory (MB) |")
    print("|---|---|---|---|")
    for r in load_rows:
        print(f"| {r['agents']:,} agents, {r['edges']:,} edges, CSV files | {r['csv_bytes'] / 1e6:.0f} "
              f"| {r['csv_check_s']:.2f} | {r['csv_peak_mb']:.0f} |")
        if "toml_check_s" in r:
            print(f"| the same in TOML | {r['toml_bytes'] / 1e6:.0f} | {r['toml_check_s']:.2f} "
                  f"| {r['toml_peak_mb']:.0f} |")
    res = dict(machine=machine(), numpy=nl["numpy"], jax=js["jax"], python=nl["python"], runs=rows,
               jax_sweep=jax_sweep, rings=ring_rows, noisy_ring=noisy,
               checks=checks, vehicles=vehicle_rows, loading=load_rows)
    (BENCH / "out").mkdir(exist_ok=True)
    (BENCH / "out" / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    print("\nwrote bench/out/results.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
