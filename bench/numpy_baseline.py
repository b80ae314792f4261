#!/usr/bin/env python3
"""Plain-NumPy baseline for cordon's sampled-data formation-control loop.

This is the code a user would otherwise write by hand in NumPy, used to
compare speed (and, noise-free, final states) with the Rust simulator.

Model (N holonomic agents, single integrators with speed saturation). For
agent k with position x_k, target x_T(t), target velocity v_T(t), standoff
R_k, and for each graph neighbour j with desired distance r and bounds
lo < r < hi:

    x_kT = x_k - x_T,   x_kj = x_k - x_j,   s = |x_kj|^2
    a = s - r^2,        b = (hi^2 - s)(s - lo^2)

    BLF: u_k = v_T - K_T (|x_kT|^2 - R_k^2) x_kT
                   - K sum_j [a (2b - a (hi^2 - 2s + lo^2)) / b^2] x_kj
    QLF: u_k = v_T - K_T (|x_kT|^2 - R_k^2) x_kT - K sum_j (s - r^2) x_kj

    saturation: sat(u) = u if |u| <= u_max, else u_max u / |u|

The BLF edge term is only defined for lo < |x_kj| < hi. As in cordon's
`Blf`, a measured s outside is evaluated at s clamped into
[lo^2 + eps, hi^2 - eps], eps = clamp min(r^2 - lo^2, hi^2 - r^2), clamp = 1e-3; inside
that interval (every noise-free BLF run here) the clamp does nothing.

Sampled-data loop at rate f, dt = 1/f, steps = round(duration f):

    for n in 0..steps:
        t = n dt
        u_k = sat(law(measurements of x(t), x_T(t), v_T(t)))   every agent k
        x_k += u_k dt

Noise model (the noisy case only), fresh per agent and per sample: each
component of the target-velocity estimate gets N(0, sv^2); every measured
relative vector (to the target and to each neighbour, each end of an edge
measuring on its own) has its length d replaced by max(0, d + N(0, sd^2))
along the same direction (a zero vector stays zero).

Two implementations, both a Python loop over steps with NumPy inside:

* `simulate_loop`: the paper's 3-agent example. Half-edge arrays (one entry
  per (agent, neighbour) pair, sorted by agent then neighbour, the order of
  cordon's adjacency lists) and `np.add.at` to sum each agent's edge terms.
* `simulate_vectorised`: large N. Per step every operation is over all
  agents or all undirected edges at once; each edge term is computed once,
  added to one end and subtracted from the other (x_ji = -x_ij, same s),
  and `np.bincount` accumulates the per-agent sums.

Usage:

    python3 bench/numpy_baseline.py straight|circle-noisy|ring \
        [--n N] [--k K] [--steps S] [--repeat R] [--law blf|qlf] \
        [--seed SEED] [--check] [--json]

Only the stepping loop is timed, never the setup.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from dataclasses import dataclass

import numpy as np

# Gains and limits of the paper's example (section 3, Table 1).
K_T = 0.03  # target gain K_T (1/(m^2 s))
K_F = 0.01  # formation gain K
U_MAX = 3.0  # speed limit u_max (m/s)
RATE = 100.0  # control rate f (Hz)
BLF_CLAMP = 1e-3  # clamp fraction of the BLF domain policy (cordon's Blf::DEFAULT_CLAMP)


# --------------------------------------------------------------------------
# Problem description
# --------------------------------------------------------------------------


@dataclass
class Straight:
    """x_T(t) = p0 + v t, v_T = v."""

    p0: tuple[float, float]
    v: tuple[float, float]

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        p = np.array([self.p0[0] + self.v[0] * t, self.p0[1] + self.v[1] * t])
        return p, np.array(self.v, dtype=float)


@dataclass
class Circle:
    """Counter-clockwise circle: th = ph + w t, w = speed / R,
    x_T = c + R (cos th, sin th), v_T = speed (-sin th, cos th)."""

    center: tuple[float, float]
    radius: float
    speed: float
    phase: float

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        th = self.phase + (self.speed / self.radius) * t
        s, c = math.sin(th), math.cos(th)
        p = np.array([self.center[0] + self.radius * c, self.center[1] + self.radius * s])
        v = np.array([-self.speed * s, self.speed * c])
        return p, v


@dataclass
class Stationary:
    """x_T = p, v_T = 0."""

    p: tuple[float, float]

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.p, dtype=float), np.zeros(2)


@dataclass
class Noise:
    """sv: std of each target-velocity component (m/s); sd: std of each
    measured distance (m)."""

    sv: float
    sd: float
    seed: int


@dataclass
class Case:
    """Agents, graph, target and run length of one scenario."""

    name: str
    x0: np.ndarray  # (N, 2) initial positions (m)
    standoff: np.ndarray  # (N,) R_k (m)
    edges: np.ndarray  # (E, 2) agent indices (i, j), int
    desired: np.ndarray  # (E,) r (m)
    lower: np.ndarray  # (E,) lo (m)
    upper: np.ndarray  # (E,) hi (m)
    target: object  # Straight | Circle | Stationary
    steps: int
    rate: float = RATE
    noise: Noise | None = None


def paper_agents() -> dict:
    """The paper's three agents A1, A2, A3 and their triangle graph."""
    s3 = math.sqrt(3.0)
    return dict(
        x0=np.array([[0.0, 0.0], [1.0, s3], [4.0, 0.0]]),
        standoff=np.full(3, 2.0),
        edges=np.array([[0, 1], [1, 2], [2, 0]]),  # A1-A2, A2-A3, A3-A1
        desired=np.array([2.0, 2.0 * s3, 4.0]),
        lower=np.array([1.8, 3.2, 3.8]),
        upper=np.array([2.2, 3.6, 4.2]),
    )


def paper_straight() -> Case:
    """Preset "paper-straight": target from (6, 4) at (0.2, 0.2) m/s, 100 s."""
    return Case(
        name="paper-straight",
        target=Straight(p0=(6.0, 4.0), v=(0.2, 0.2)),
        steps=round(100.0 * RATE),
        **paper_agents(),
    )


def paper_circle_noisy(seed: int = 0) -> Case:
    """Preset "paper-circle-noisy": circle of radius 5 about (6, 9), speed
    1 m/s, phase -pi/2, ccw; 60 s; sv = sd = 0.02."""
    return Case(
        name="paper-circle-noisy",
        target=Circle(center=(6.0, 9.0), radius=5.0, speed=1.0, phase=-math.pi / 2),
        steps=round(60.0 * RATE),
        noise=Noise(sv=0.02, sd=0.02, seed=seed),
        **paper_agents(),
    )


def ring(n: int, k: int, radius: float | None = None, steps: int = 100) -> Case:
    """A ring of n agents around a stationary target at the origin.

    * agent i at angle th_i = 2 pi i / n (evaluated as (2 pi i) / n) on a
      circle of `radius` (default n / (2 pi), so neighbours are ~1 m apart):
      x_i = (radius cos th_i, radius sin th_i);
    * edges (i, (i + o) mod n) for o = 1..k, listed by o then i (E = n k);
    * desired distance r = |x_i - x_j| at t = 0 (sqrt(dx^2 + dy^2)),
      bounds lo = r (1 - 0.1), hi = r (1 + 0.1);
    * standoff R_i = radius; gains and rate as in the paper example.
    """
    if n < 3 or k < 1 or 2 * k >= n:
        raise ValueError(f"ring needs n >= 3 and 1 <= k < n/2, got n={n}, k={k}")
    if radius is None:
        radius = n * 1.0 / (2.0 * math.pi)
    # math.cos/sin (the C library's) so the geometry is reproducible elsewhere.
    th = [2.0 * math.pi * i / n for i in range(n)]
    x0 = np.array([[radius * math.cos(a), radius * math.sin(a)] for a in th])
    i = np.tile(np.arange(n), k)
    j = (i + np.repeat(np.arange(1, k + 1), n)) % n
    d = x0[i] - x0[j]
    desired = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    margin = 0.1
    return Case(
        name="ring",
        x0=x0,
        standoff=np.full(n, radius),
        edges=np.stack([i, j], axis=1),
        desired=desired,
        lower=desired * (1.0 - margin),
        upper=desired * (1.0 + margin),
        target=Stationary(p=(0.0, 0.0)),
        steps=steps,
    )


# --------------------------------------------------------------------------
# Edge terms: the scalar g(s) with grad_{x_kj} V_kj = g(s) x_kj
# --------------------------------------------------------------------------


def blf_scale(s, lo2, hi2, r2, clamp=BLF_CLAMP):
    """BLF: g(s) = a (2b - a (hi^2 - 2s + lo^2)) / b^2, a = s - r^2,
    b = (hi^2 - s)(s - lo^2), with s clamped into the domain (see module doc)."""
    eps = clamp * np.minimum(r2 - lo2, hi2 - r2)
    s = np.clip(s, lo2 + eps, hi2 - eps)
    b = (hi2 - s) * (s - lo2)
    a = s - r2
    return a * (2.0 * b - a * (hi2 - 2.0 * s + lo2)) / (b * b)


def qlf_scale(s, lo2, hi2, r2, clamp=None):
    """QLF: g(s) = s - r^2 (the bounds play no part)."""
    return s - r2


LAWS = {"blf": blf_scale, "qlf": qlf_scale}


def rescale_length(v: np.ndarray, sd: float, rng: np.random.Generator) -> np.ndarray:
    """Noisy distance: each row v (length d) becomes max(0, d + sd n) v / d,
    n ~ N(0, 1); zero rows stay zero."""
    d = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
    noisy = np.maximum(0.0, d + sd * rng.standard_normal(d.shape[0]))
    f = np.divide(noisy, d, out=np.zeros_like(d), where=d > 0.0)
    return v * f[:, None]


# --------------------------------------------------------------------------
# (a) small N: loop over steps, half-edge arrays and np.add.at
# --------------------------------------------------------------------------


def half_edges(case: Case):
    """Both directions of every edge, sorted by owner agent then neighbour:
    (owner k, neighbour j, r^2, lo^2, hi^2) per half-edge."""
    i, j = case.edges[:, 0], case.edges[:, 1]
    own = np.concatenate([i, j])
    nbr = np.concatenate([j, i])
    e = np.concatenate([np.arange(len(i))] * 2)
    order = np.lexsort((nbr, own))
    own, nbr, e = own[order], nbr[order], e[order]
    return own, nbr, case.desired[e] ** 2, case.lower[e] ** 2, case.upper[e] ** 2


def simulate_loop(case: Case, law: str = "blf", record: bool = False):
    """Runs `case` with the small-N implementation.

    Returns (final positions (N, 2), wall seconds of the stepping loop,
    trajectory (steps + 1, N, 2) if `record` else None).
    """
    scale = LAWS[law]
    own, nbr, r2, lo2, hi2 = half_edges(case)
    R2 = case.standoff * case.standoff
    dt = 1.0 / case.rate
    noise = case.noise
    rng = np.random.default_rng(noise.seed) if noise else None
    n_agents = len(case.x0)
    x = case.x0.copy()
    traj = np.empty((case.steps + 1, n_agents, 2)) if record else None

    start = time.perf_counter()
    for n in range(case.steps):
        if record:
            traj[n] = x
        t = n * dt
        xT, vT = case.target.at(t)
        x_kT = x - xT  # (N, 2) measured from the target to each agent
        x_kj = x[own] - x[nbr]  # (H, 2) measured from each neighbour
        v_T = np.broadcast_to(vT, x.shape)
        if noise:
            x_kT = rescale_length(x_kT, noise.sd, rng)
            v_T = v_T + noise.sv * rng.standard_normal(x.shape)
            x_kj = rescale_length(x_kj, noise.sd, rng)
        # K_T (|x_kT|^2 - R_k^2) x_kT
        e_T = x_kT[:, 0] * x_kT[:, 0] + x_kT[:, 1] * x_kT[:, 1] - R2
        g_T = x_kT * e_T[:, None] * K_T
        # sum_j g(s) x_kj per agent
        s = x_kj[:, 0] * x_kj[:, 0] + x_kj[:, 1] * x_kj[:, 1]
        f = np.zeros_like(x)
        np.add.at(f, own, x_kj * scale(s, lo2, hi2, r2)[:, None])
        u = v_T - (g_T + f * K_F)
        # saturation
        u2 = u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1]
        over = u2 > U_MAX * U_MAX
        if over.any():
            u[over] *= (U_MAX / np.sqrt(u2[over]))[:, None]
        x += u * dt
    wall = time.perf_counter() - start
    if record:
        traj[case.steps] = x
    return x, wall, traj


# --------------------------------------------------------------------------
# (a') small N, written plainly: a loop over agents and neighbours per step
# --------------------------------------------------------------------------


def simulate_plain(case: Case, law: str = "blf"):
    """The loop as a first NumPy translation of the equations would be:
    per step, per agent, a 2-vector for each term, neighbours from an
    adjacency list. Noise as in `simulate_loop`. Returns (final positions,
    wall seconds)."""
    scale = LAWS[law]
    n_agents = len(case.x0)
    nbrs = [[] for _ in range(n_agents)]
    for e, (a, b) in enumerate(case.edges):
        for k, j in ((a, b), (b, a)):
            nbrs[k].append((j, case.desired[e] ** 2, case.lower[e] ** 2, case.upper[e] ** 2))
    for lst in nbrs:
        lst.sort(key=lambda q: q[0])
    dt = 1.0 / case.rate
    noise = case.noise
    rng = np.random.default_rng(noise.seed) if noise else None

    def measure(v):
        if not noise:
            return v
        d = np.linalg.norm(v)
        return v * (max(0.0, d + noise.sd * rng.standard_normal()) / d) if d > 0 else v

    x = case.x0.copy()
    start = time.perf_counter()
    for n in range(case.steps):
        t = n * dt
        xT, vT = case.target.at(t)
        u = np.zeros_like(x)
        for k in range(n_agents):
            x_kT = measure(x[k] - xT)
            v_T = vT + noise.sv * rng.standard_normal(2) if noise else vT
            uk = v_T - K_T * (x_kT @ x_kT - case.standoff[k] ** 2) * x_kT
            for j, r2, lo2, hi2 in nbrs[k]:
                x_kj = measure(x[k] - x[j])
                uk = uk - K_F * scale(x_kj @ x_kj, lo2, hi2, r2) * x_kj
            speed = np.linalg.norm(uk)
            if speed > U_MAX:
                uk = uk * (U_MAX / speed)
            u[k] = uk
        x = x + u * dt
    return x, time.perf_counter() - start


# --------------------------------------------------------------------------
# (b) large N: every step fully vectorised over agents and edges
# --------------------------------------------------------------------------


def ring_triangles(n: int, k: int) -> np.ndarray:
    """The triangles of a ring with offsets 1..k: (i, i + a, i + a + b) mod n
    for a, b >= 1, a + b <= k (what cordon's triangle enumeration finds)."""
    i = np.arange(n)
    tri = [np.stack([i, (i + a) % n, (i + a + b) % n], axis=1)
           for a in range(1, k + 1) for b in range(1, k + 1 - a)]
    return np.concatenate(tri) if tri else np.zeros((0, 3), dtype=int)


def simulate_vectorised(case: Case, law: str = "blf", metrics: bool = False, triangles=None):
    """Runs a noise-free `case` with the large-N implementation.

    Positions are kept as separate x and y arrays (what np.bincount's 1-D
    weights want). With `metrics`, each step also keeps what cordon's run
    reports: every edge's smallest and largest squared distance, its time
    at or beyond a bound and first violation, whether any triangle of
    `triangles` changed orientation (checked until one does), and every
    agent's largest |u|^2. Returns (final positions (N, 2), wall seconds).
    """
    if case.noise:
        raise ValueError("the vectorised implementation is noise-free")
    scale = LAWS[law]
    n_agents = len(case.x0)
    i, j = case.edges[:, 0], case.edges[:, 1]
    ends = np.concatenate([i, j])  # edge term goes +g to i, -g to j
    r2, lo2, hi2 = case.desired**2, case.lower**2, case.upper**2
    R2 = case.standoff * case.standoff
    dt = 1.0 / case.rate
    px, py = case.x0[:, 0].copy(), case.x0[:, 1].copy()
    if metrics:
        n_edges = len(case.edges)
        min2, max2 = np.full(n_edges, np.inf), np.full(n_edges, -np.inf)
        time_out, first = np.zeros(n_edges), np.full(n_edges, np.nan)
        max_u2 = np.zeros(n_agents)
        tri = np.zeros((0, 3), dtype=int) if triangles is None else triangles
        ta, tb, tc = tri[:, 0], tri[:, 1], tri[:, 2]
        ref, changed_at = None, None

    start = time.perf_counter()
    for n in range(case.steps):
        t = n * dt
        xT, vT = case.target.at(t)
        # K_T (|x_kT|^2 - R_k^2) x_kT
        tx, ty = px - xT[0], py - xT[1]
        e_T = tx * tx + ty * ty - R2
        # edge terms g(s) x_ij, once per undirected edge
        dx, dy = px[i] - px[j], py[i] - py[j]
        s = dx * dx + dy * dy
        g = scale(s, lo2, hi2, r2)
        gx, gy = g * dx, g * dy
        fx = np.bincount(ends, np.concatenate([gx, -gx]), minlength=n_agents)
        fy = np.bincount(ends, np.concatenate([gy, -gy]), minlength=n_agents)
        ux = vT[0] - (tx * e_T * K_T + fx * K_F)
        uy = vT[1] - (ty * e_T * K_T + fy * K_F)
        # saturation: multiply by u_max / |u| where |u| > u_max, else by 1
        u2 = ux * ux + uy * uy
        with np.errstate(divide="ignore"):  # u = 0 gives inf, never selected
            c = np.where(u2 > U_MAX * U_MAX, U_MAX / np.sqrt(u2), 1.0)
        if metrics:
            if not (np.isfinite(s).all() and np.isfinite(u2).all()):
                raise FloatingPointError(f"non-finite state at t = {t}")
            np.minimum(min2, s, out=min2)
            np.maximum(max2, s, out=max2)
            outside = (s <= lo2) | (s >= hi2)
            if outside.any():
                time_out[outside] += dt
                first[outside & np.isnan(first)] = t
            if changed_at is None and len(tri):
                area = (px[tb] - px[ta]) * (py[tc] - py[ta]) - (py[tb] - py[ta]) * (px[tc] - px[ta])
                sign = np.sign(area)
                if ref is None:
                    ref = sign
                elif np.any(sign != ref):
                    changed_at = t
            np.maximum(max_u2, u2 * c * c, out=max_u2)
        px += ux * c * dt
        py += uy * c * dt
    wall = time.perf_counter() - start
    return np.stack([px, py], axis=1), wall


# --------------------------------------------------------------------------
# --check: bounds and ordering over a recorded run
# --------------------------------------------------------------------------


def signed_area2(a, b, c):
    """Twice the signed area of (a, b, c): > 0 counter-clockwise."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
        c[..., 0] - a[..., 0]
    )


def check(case: Case, traj: np.ndarray) -> dict:
    """Edge distances and the side of A2 w.r.t. line A1-A3 at every sample
    t_n, n = 0..steps."""
    i, j = case.edges[:, 0], case.edges[:, 1]
    d = np.linalg.norm(traj[:, i] - traj[:, j], axis=2)  # (steps + 1, E)
    names = [f"A{a + 1}-A{b + 1}" for a, b in case.edges]
    edges = []
    for e, name in enumerate(names):
        lo, hi = float(case.lower[e]), float(case.upper[e])
        dmin, dmax = float(d[:, e].min()), float(d[:, e].max())
        edges.append(
            dict(edge=name, lower=lo, upper=hi, min=dmin, max=dmax, kept=bool(lo < dmin and dmax < hi))
        )
    area = signed_area2(traj[:, 0], traj[:, 2], traj[:, 1])  # (A1, A3, A2)
    flipped = bool(np.any(np.sign(area) != np.sign(area[0])))
    return dict(
        edges=edges,
        bounds_kept=all(e["kept"] for e in edges),
        area2_a1_a3_a2=dict(
            initial=float(area[0]), min=float(area.min()), max=float(area.max()), final=float(area[-1])
        ),
        a2_crossed_a1_a3=flipped,
    )


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("case", choices=["straight", "circle-noisy", "ring"])
    p.add_argument("--n", type=int, default=10_000, help="ring: number of agents")
    p.add_argument("--k", type=int, default=2, help="ring: neighbour offsets 1..k")
    p.add_argument("--steps", type=int, default=None, help="override the case's step count")
    p.add_argument("--repeat", type=int, default=3, help="timed runs (best and median reported)")
    p.add_argument("--law", choices=sorted(LAWS), default="blf")
    p.add_argument("--seed", type=int, default=0, help="circle-noisy: noise seed")
    p.add_argument("--check", action="store_true", help="straight/circle-noisy: bounds and ordering report")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--metrics", action="store_true",
                   help="ring: also keep cordon's per-step metrics (edge min/max and violations, "
                        "triangle orientation, largest command)")
    p.add_argument("--impl", choices=["auto", "loop", "plain"], default="auto",
                   help="straight/circle-noisy: edge-vectorised loop (default) or the plain per-agent loop")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error("--repeat must be >= 1")

    if a.case == "straight":
        case = paper_straight()
    elif a.case == "circle-noisy":
        case = paper_circle_noisy(a.seed)
    else:
        if a.check:
            p.error("--check is for straight and circle-noisy")
        case = ring(a.n, a.k)
    if a.steps is not None:
        case.steps = a.steps

    walls = []
    for _ in range(a.repeat):
        if a.case == "ring":
            tri = ring_triangles(a.n, a.k) if a.metrics else None
            x, wall = simulate_vectorised(case, a.law, a.metrics, tri)
        elif a.impl == "plain":
            x, wall = simulate_plain(case, a.law)
        else:
            x, wall, _ = simulate_loop(case, a.law)
        walls.append(wall)

    n_agents, n_edges = len(case.x0), len(case.edges)
    best = min(walls)
    out = dict(
        case=case.name,
        implementation="vectorised" if a.case == "ring" else ("plain" if a.impl == "plain" else "loop"),
        law=a.law,
        agents=n_agents,
        edges=n_edges,
        steps=case.steps,
        repeat=a.repeat,
        wall_seconds_best=best,
        wall_seconds_median=statistics.median(walls),
        wall_seconds=walls,
        agent_steps_per_second=n_agents * case.steps / best if best > 0 else None,
        numpy=np.__version__,
        python=platform.python_version(),
    )
    if case.noise:
        out["noise"] = dict(sv=case.noise.sv, sd=case.noise.sd, seed=case.noise.seed)
    if a.case == "ring":
        out["k"] = a.k
        out["metrics"] = a.metrics
        out["radius"] = float(case.standoff[0])
        out["first_positions"] = x[:3].tolist()
        out["checksum"] = float(x.sum())
    else:
        out["final_positions"] = x.tolist()
    if a.check:
        _, _, traj = simulate_loop(case, a.law, record=True)  # untimed
        out["check"] = check(case, traj)

    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{out['case']} ({out['implementation']}, {a.law}): {n_agents} agents, {n_edges} edges, "
              f"{case.steps} steps")
        print(f"  wall best {best:.6f} s, median {out['wall_seconds_median']:.6f} s over {a.repeat} runs, "
              f"{out['agent_steps_per_second']:.4g} agent-steps/s")
        pos = out.get("final_positions", out.get("first_positions"))
        label = "final positions" if "final_positions" in out else "first 3 final positions"
        print(f"  {label}: " + ", ".join(f"({px:.12g}, {py:.12g})" for px, py in pos))
        if "checksum" in out:
            print(f"  checksum (sum of all coordinates): {out['checksum']:.12g}")
        if a.check:
            c = out["check"]
            for e in c["edges"]:
                print(f"  {e['edge']}: min {e['min']:.6f}, max {e['max']:.6f} "
                      f"in ({e['lower']}, {e['upper']}): {'kept' if e['kept'] else 'VIOLATED'}")
            ar = c["area2_a1_a3_a2"]
            print(f"  2*area(A1, A3, A2): initial {ar['initial']:.6f}, min {ar['min']:.6f}, "
                  f"max {ar['max']:.6f}, final {ar['final']:.6f}; "
                  f"A2 crossed A1-A3: {c['a2_crossed_a1_a3']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
