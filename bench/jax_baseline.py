#!/usr/bin/env python3
"""JAX baseline for cordon's sampled-data formation-control loop.

The same model and the same cases as `numpy_baseline.py` (its module
docstring has the equations), written the way a JAX user would write them:
float64 (`jax_enable_x64`), the whole run one `jax.jit`-compiled function,
the time loop a `lax.fori_loop` (rings) or `lax.scan` (noisy runs), edge
sums by `.at[].add` (a scatter-add), and a Monte Carlo sweep as `jax.vmap`
over seeds, sharded over the CPU's cores with `jax.pmap` (one XLA host
device per core, `--xla_force_host_platform_device_count`).

Two cases:

* `ring`: N agents on a ring, k neighbour offsets, stationary target, 100
  steps at 100 Hz, noise-free; optionally (`--metrics`) with the per-step
  metrics cordon keeps (each edge's smallest and largest squared distance,
  its time at or beyond a bound and first violation, whether any triangle
  changed orientation, every agent's largest |u|^2). Agent-steps per second.
* `sweep`: `paper-circle-noisy` (3 agents, 6,000 steps, sv = sd = 0.02) for
  `--runs` seeds at once, each run keeping its edges' smallest and largest
  distance. Seconds per run. The noise is JAX's own generator
  (`jax.random`, a key per run split per step), so the runs are the same
  model as cordon's and NumPy's but not the same draws.

Only the compiled run is timed: every timed call follows a call with the
same shapes that compiled it, and ends with `block_until_ready`.

Usage:

    python3 bench/jax_baseline.py ring [--n N] [--k K] [--steps S] [--metrics] [--repeat R] [--json]
    python3 bench/jax_baseline.py sweep [--runs R] [--repeat R] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

CORES = os.cpu_count() or 1
# One XLA host device per core, so that pmap can use them all; must be set
# before JAX starts.
os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={CORES}")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax import lax  # noqa: E402

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy_baseline as nb  # noqa: E402  (the cases and constants)


def blf_scale(s, lo2, hi2, r2, clamp=nb.BLF_CLAMP):
    """The BLF edge scalar g(s), s clamped into the domain as in cordon's Blf."""
    eps = clamp * jnp.minimum(r2 - lo2, hi2 - r2)
    s = jnp.clip(s, lo2 + eps, hi2 - eps)
    b = (hi2 - s) * (s - lo2)
    a = s - r2
    return a * (2.0 * b - a * (hi2 - 2.0 * s + lo2)) / (b * b)


def saturate_factor(u2):
    """u_max / |u| where |u| > u_max, else 1."""
    return jnp.where(u2 > nb.U_MAX * nb.U_MAX, nb.U_MAX / jnp.sqrt(jnp.maximum(u2, 1e-300)), 1.0)


# --------------------------------------------------------------------------
# ring: one jit-compiled run of `steps` steps
# --------------------------------------------------------------------------


def ring_run(case: nb.Case, metrics: bool):
    """A compiled function (px, py) -> final state of `case` (stationary
    target at the origin, noise-free)."""
    n = len(case.x0)
    i = jnp.asarray(case.edges[:, 0])
    j = jnp.asarray(case.edges[:, 1])
    r2 = jnp.asarray(case.desired**2)
    lo2 = jnp.asarray(case.lower**2)
    hi2 = jnp.asarray(case.upper**2)
    R2 = jnp.asarray(case.standoff**2)
    dt = 1.0 / case.rate
    xT, vT = case.target.at(0.0)
    xT0, xT1, vT0, vT1 = (float(v) for v in (xT[0], xT[1], vT[0], vT[1]))
    tri = jnp.asarray(nb.ring_triangles(n, (case.edges.shape[0] // n)))
    ta, tb, tc = tri[:, 0], tri[:, 1], tri[:, 2]

    def command(px, py):
        tx, ty = px - xT0, py - xT1
        e_T = tx * tx + ty * ty - R2
        dx, dy = px[i] - px[j], py[i] - py[j]
        s = dx * dx + dy * dy
        g = blf_scale(s, lo2, hi2, r2)
        gx, gy = g * dx, g * dy
        fx = jnp.zeros(n).at[i].add(gx).at[j].add(-gx)
        fy = jnp.zeros(n).at[i].add(gy).at[j].add(-gy)
        ux = vT0 - (tx * e_T * nb.K_T + fx * nb.K_F)
        uy = vT1 - (ty * e_T * nb.K_T + fy * nb.K_F)
        u2 = ux * ux + uy * uy
        c = saturate_factor(u2)
        return ux * c, uy * c, s, u2 * c * c

    def area_sign(px, py):
        area = (px[tb] - px[ta]) * (py[tc] - py[ta]) - (py[tb] - py[ta]) * (px[tc] - px[ta])
        return jnp.sign(area)

    if not metrics:
        def body(_, st):
            px, py = st
            ux, uy, _, _ = command(px, py)
            return px + ux * dt, py + uy * dt

        @jax.jit
        def run(px, py):
            return lax.fori_loop(0, case.steps, body, (px, py))

        return run

    def body_m(step, st):
        px, py, min2, max2, time_out, first, max_u2, ref, changed = st
        t = step * dt
        ux, uy, s, u2s = command(px, py)
        min2 = jnp.minimum(min2, s)
        max2 = jnp.maximum(max2, s)
        outside = (s <= lo2) | (s >= hi2)
        time_out = time_out + jnp.where(outside, dt, 0.0)
        first = jnp.where(outside & jnp.isnan(first), t, first)
        sign = area_sign(px, py)
        changed = jnp.where(jnp.isnan(changed) & jnp.any(sign != ref), t, changed)
        max_u2 = jnp.maximum(max_u2, u2s)
        return px + ux * dt, py + uy * dt, min2, max2, time_out, first, max_u2, ref, changed

    @jax.jit
    def run_m(px, py):
        e = r2.shape[0]
        st = (px, py, jnp.full(e, jnp.inf), jnp.full(e, -jnp.inf), jnp.zeros(e), jnp.full(e, jnp.nan),
              jnp.zeros(n), area_sign(px, py), jnp.nan)
        return lax.fori_loop(0, case.steps, body_m, st)

    return run_m


# --------------------------------------------------------------------------
# sweep: paper-circle-noisy, vmap over seeds, pmap over cores
# --------------------------------------------------------------------------


def sweep_run(case: nb.Case):
    """A compiled function keys (devices, runs per device, 2) -> per-run
    final positions and each edge's smallest and largest distance."""
    own, nbr, r2, lo2, hi2 = (jnp.asarray(a) for a in nb.half_edges(case))
    ei, ej = jnp.asarray(case.edges[:, 0]), jnp.asarray(case.edges[:, 1])
    R2 = jnp.asarray(case.standoff**2)
    x0 = jnp.asarray(case.x0)
    n_agents = x0.shape[0]
    dt = 1.0 / case.rate
    sv, sd = case.noise.sv, case.noise.sd
    tg = case.target
    w = tg.speed / tg.radius

    def rescale(v, key):
        d = jnp.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        noisy = jnp.maximum(0.0, d + sd * jax.random.normal(key, d.shape))
        f = jnp.where(d > 0.0, noisy / jnp.where(d > 0.0, d, 1.0), 0.0)
        return v * f[:, None]

    def step(carry, n):
        x, key, dmin, dmax = carry
        key, k1, k2, k3 = jax.random.split(key, 4)
        th = tg.phase + w * (n * dt)
        s_, c_ = jnp.sin(th), jnp.cos(th)
        xT = jnp.array([tg.center[0] + tg.radius * c_, tg.center[1] + tg.radius * s_])
        vT = jnp.array([-tg.speed * s_, tg.speed * c_])
        x_kT = rescale(x - xT, k1)
        v_T = vT + sv * jax.random.normal(k2, x.shape)
        x_kj = rescale(x[own] - x[nbr], k3)
        e_T = x_kT[:, 0] * x_kT[:, 0] + x_kT[:, 1] * x_kT[:, 1] - R2
        g_T = x_kT * e_T[:, None] * nb.K_T
        s = x_kj[:, 0] * x_kj[:, 0] + x_kj[:, 1] * x_kj[:, 1]
        f = jnp.zeros_like(x).at[own].add(x_kj * blf_scale(s, lo2, hi2, r2)[:, None])
        u = v_T - (g_T + f * nb.K_F)
        u2 = u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1]
        x = x + u * saturate_factor(u2)[:, None] * dt
        de = x[ei] - x[ej]
        d = jnp.sqrt(de[:, 0] * de[:, 0] + de[:, 1] * de[:, 1])
        return (x, key, jnp.minimum(dmin, d), jnp.maximum(dmax, d)), None

    def one(key):
        e = ei.shape[0]
        d0 = x0[ei] - x0[ej]
        d0 = jnp.sqrt(d0[:, 0] * d0[:, 0] + d0[:, 1] * d0[:, 1])
        (x, _, dmin, dmax), _ = lax.scan(step, (x0, key, d0, d0), jnp.arange(case.steps))
        del e
        return x, dmin, dmax

    return jax.pmap(jax.vmap(one)), n_agents


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------


def timed(fn, *args, repeat: int):
    """Compiles with one call, then times `repeat` calls; returns
    (last result, wall seconds of each timed call)."""
    jax.block_until_ready(fn(*args))
    walls, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        walls.append(time.perf_counter() - t0)
    return out, walls


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("case", choices=["ring", "sweep"])
    p.add_argument("--n", type=int, default=10_000, help="ring: number of agents")
    p.add_argument("--k", type=int, default=2, help="ring: neighbour offsets 1..k")
    p.add_argument("--steps", type=int, default=100, help="ring: steps")
    p.add_argument("--metrics", action="store_true", help="ring: keep cordon's per-step metrics")
    p.add_argument("--runs", type=int, default=10_000, help="sweep: runs (seeds)")
    p.add_argument("--seed", type=int, default=0, help="sweep: the first run's seed")
    p.add_argument("--repeat", type=int, default=3, help="timed calls (best and median reported)")
    p.add_argument("--json", action="store_true", help="print JSON")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error("--repeat must be >= 1")
    info = dict(jax=jax.__version__, python=platform.python_version(), devices=jax.local_device_count(),
                backend=jax.default_backend(), x64=bool(jax.config.jax_enable_x64))

    if a.case == "ring":
        case = nb.ring(a.n, a.k, steps=a.steps)
        run = ring_run(case, a.metrics)
        px, py = jnp.asarray(case.x0[:, 0]), jnp.asarray(case.x0[:, 1])
        st, walls = timed(run, px, py, repeat=a.repeat)
        x = np.stack([np.asarray(st[0]), np.asarray(st[1])], axis=1)
        best = min(walls)
        out = dict(case="ring", implementation="jit fori_loop", agents=a.n, k=a.k, edges=len(case.edges),
                   steps=case.steps, metrics=a.metrics, repeat=a.repeat, wall_seconds_best=best,
                   wall_seconds_median=statistics.median(walls), wall_seconds=walls,
                   agent_steps_per_second=a.n * case.steps / best, ns_per_agent_step=1e9 * best / (a.n * case.steps),
                   first_positions=x[:3].tolist(), checksum=float(x.sum()), **info)
        if a.metrics:
            out["triangle_changed_at"] = None if math.isnan(float(st[8])) else float(st[8])
            out["edges_outside"] = int(np.sum(~np.isnan(np.asarray(st[5]))))
    else:
        case = nb.paper_circle_noisy()
        dev = jax.local_device_count()
        per = -(-a.runs // dev)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(a.seed, a.seed + dev * per))
        keys = keys.reshape(dev, per, *keys.shape[1:])
        run, _ = sweep_run(case)
        (x, dmin, dmax), walls = timed(run, keys, repeat=a.repeat)
        runs = dev * per
        best = min(walls)
        lo = np.asarray(case.lower)
        hi = np.asarray(case.upper)
        dmin = np.asarray(dmin).reshape(runs, -1)
        dmax = np.asarray(dmax).reshape(runs, -1)
        kept = np.all((dmin > lo) & (dmax < hi), axis=1)
        out = dict(case="sweep paper-circle-noisy", implementation="jit pmap(vmap(scan))", runs=runs,
                   steps=case.steps, repeat=a.repeat, wall_seconds_best=best,
                   wall_seconds_median=statistics.median(walls), wall_seconds=walls,
                   seconds_per_run=best / runs, runs_within_bounds=int(kept.sum()),
                   least_distance_m=float(dmin.min()), **info)

    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{out['case']} ({out['implementation']}, JAX {info['jax']} on {info['devices']} "
              f"{info['backend']} devices, x64 {info['x64']})")
        print(f"  wall best {best:.6f} s, median {out['wall_seconds_median']:.6f} s over {a.repeat} calls")
        if a.case == "ring":
            print(f"  {out['agent_steps_per_second']:.4g} agent-steps/s, {out['ns_per_agent_step']:.2f} ns per "
                  f"agent-step; checksum {out['checksum']:.12g}")
        else:
            print(f"  {out['seconds_per_run'] * 1e3:.4f} ms per run; {out['runs_within_bounds']} of "
                  f"{out['runs']} runs within bounds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
