//! The least work one step of the ring benchmark can do: a reference kernel
//! that `bench/compare.py` times beside `cordon run`, so that BENCHMARKS.md
//! can say how far the simulator is from what this machine allows.
//!
//! It computes the same sampled BLF step as the simulator on the benchmark's
//! ring (N agents on a circle of radius N/(2π) m, each linked to the agents
//! 1..k places on, bounds ±10 % of the initial distance, the paper's gains,
//! a stationary target at the origin, dt = 0.01 s):
//!
//! ```text
//! u_i = -K_T (|x_i|² - R²) x_i - K Σ_j g(|x_i - x_j|²) (x_i - x_j),  sat(u_i),  x_i += u_i dt
//! ```
//!
//! with each edge's `g` (one division) evaluated once, the saturation's
//! square root and division, in 8-lane vectors over contiguous arrays. It
//! leaves out what a simulator of arbitrary formations has to do: no
//! neighbour lists (the ring's neighbours are at fixed offsets, so every
//! load is contiguous), no metrics unless `--stats` (which adds each edge's
//! smallest and largest squared distance, the largest part of cordon's
//! per-step statistics), no checks for non-finite values, no clamp band
//! checks beyond the clamp itself.
//!
//! ```text
//! cargo run --release -p cordon-core --example ring_floor -- N [--k K] [--steps S] [--stats] [--repeat R] [--check]
//! ```
//!
//! Prints one JSON object: the best of R runs, in ns per agent-step, on the
//! threads of rayon's pool (`RAYON_NUM_THREADS`), agents split in one
//! contiguous block per thread. `--check` then runs the kernel on the ring
//! shaken off its circle by up to 3 cm per axis, where every edge term
//! matters, and cordon's simulator on the same ring with and without the
//! formation term. It adds the largest distance between the kernel's final
//! positions and cordon's (m; the two order some operations differently,
//! so they agree to rounding, not to the bit) and fails unless that is at
//! most 1e-6 m and a thousand times smaller than the distance to cordon's
//! run without the formation term.

use std::f64::consts::PI;
use std::time::Instant;
use wide::f64x8;

const K_T: f64 = 0.03;
const K_F: f64 = 0.01;
const U_MAX: f64 = 3.0;
const DT: f64 = 0.01;
const CLAMP: f64 = 1e-3;
const LANES: usize = 8;

struct Args {
    n: usize,
    k: usize,
    steps: usize,
    stats: bool,
    repeat: usize,
    check: bool,
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut a = Args {
        n: 0,
        k: 2,
        steps: 100,
        stats: false,
        repeat: 3,
        check: false,
    };
    let num = |v: Option<String>, name: &str| -> Result<usize, String> {
        v.ok_or(format!("{name} needs a value"))?
            .parse()
            .map_err(|e| format!("{name}: {e}"))
    };
    while let Some(s) = it.next() {
        match s.as_str() {
            "--k" => a.k = num(it.next(), "--k")?,
            "--steps" => a.steps = num(it.next(), "--steps")?,
            "--repeat" => a.repeat = num(it.next(), "--repeat")?,
            "--stats" => a.stats = true,
            "--check" => a.check = true,
            _ => a.n = s.parse().map_err(|e| format!("agent count {s:?}: {e}"))?,
        }
    }
    if a.n < 2 * a.k + 1 || a.k == 0 || a.n % LANES != 0 {
        return Err(format!(
            "need N a multiple of {LANES} and N > 2k with k >= 1 (got N = {}, k = {})",
            a.n, a.k
        ));
    }
    Ok(a)
}

/// Per offset o: the squared bounds, desired distance and clamp window.
#[derive(Clone, Copy)]
struct Bounds {
    lo2: f64,
    hi2: f64,
    r2: f64,
    s_min: f64,
    s_max: f64,
}

/// One thread's share of one offset's edges: offset, terms, minima, maxima.
type EdgeBlock<'a> = (usize, &'a mut [f64], &'a mut [f64], &'a mut [f64], &'a mut [f64]);

struct Ring {
    n: usize,
    k: usize,
    radius: f64,
    /// Positions with k ghost agents at each end: index i + k is agent i.
    x: Vec<f64>,
    y: Vec<f64>,
    nx: Vec<f64>,
    ny: Vec<f64>,
    /// Per offset o (1..=k), the term of edge (i, i + o) at index i + k, for
    /// i in -k..n (the k edges before agent 0 are the last ones again).
    tx: Vec<Vec<f64>>,
    ty: Vec<Vec<f64>>,
    /// Per offset, each edge's smallest and largest squared distance.
    mn: Vec<Vec<f64>>,
    mx: Vec<Vec<f64>>,
    bounds: Vec<Bounds>,
}

impl Ring {
    /// The ring, at rest on its circle, or `shaken` by up to 3 cm per axis
    /// off it (a fixed pattern), so that every edge term is far from zero.
    fn new(n: usize, k: usize, shaken: bool) -> Ring {
        let radius = n as f64 / (2.0 * PI);
        let at = |i: usize| {
            let a = 2.0 * PI * (i % n) as f64 / n as f64;
            (radius * a.cos(), radius * a.sin())
        };
        let mut x = vec![0.0; n + 2 * k];
        let mut y = vec![0.0; n + 2 * k];
        for i in 0..n {
            let (px, py) = at(i);
            let (dx, dy) = if shaken {
                (0.03 * (1.7 * i as f64).sin(), 0.03 * (2.3 * i as f64).cos())
            } else {
                (0.0, 0.0)
            };
            (x[i + k], y[i + k]) = (px + dx, py + dy);
        }
        let bounds = (1..=k)
            .map(|o| {
                let (a, b) = (at(0), at(o));
                let d = ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
                let (lo2, hi2, r2) = ((0.9 * d).powi(2), (1.1 * d).powi(2), d * d);
                let eps = CLAMP * (r2 - lo2).min(hi2 - r2);
                Bounds {
                    lo2,
                    hi2,
                    r2,
                    s_min: lo2 + eps,
                    s_max: hi2 - eps,
                }
            })
            .collect();
        let mut r = Ring {
            n,
            k,
            radius,
            nx: x.clone(),
            ny: y.clone(),
            x,
            y,
            tx: vec![vec![0.0; n + k]; k],
            ty: vec![vec![0.0; n + k]; k],
            mn: vec![vec![f64::INFINITY; n]; k],
            mx: vec![vec![f64::NEG_INFINITY; n]; k],
            bounds,
        };
        r.ghosts();
        r
    }

    /// Copies the last k agents before agent 0 and the first k after agent n - 1.
    fn ghosts(&mut self) {
        let (n, k) = (self.n, self.k);
        for v in [&mut self.x, &mut self.y] {
            v.copy_within(n..n + k, 0);
            v.copy_within(k..2 * k, n + k);
        }
    }

    fn step(&mut self, stats: bool, threads: usize) {
        let (n, k) = (self.n, self.k);
        let block = n.div_ceil(threads).div_ceil(LANES) * LANES;
        // Edge pass: every edge's term once; first the k wrapped edges
        // before agent 0 of each offset, then agents 0..n in blocks.
        let (x, y, bounds) = (&self.x[..], &self.y[..], &self.bounds[..]);
        for (o, (tx, ty)) in self.tx.iter_mut().zip(self.ty.iter_mut()).enumerate() {
            edges(x, y, o + 1, &bounds[o], 0, &mut tx[..k], &mut ty[..k], None);
        }
        let mut blocks: Vec<Vec<EdgeBlock>> = (0..threads).map(|_| Vec::with_capacity(k)).collect();
        for (o, (((tx, ty), mn), mx)) in self
            .tx
            .iter_mut()
            .zip(self.ty.iter_mut())
            .zip(self.mn.iter_mut())
            .zip(self.mx.iter_mut())
            .enumerate()
        {
            for (c, (((tx, ty), mn), mx)) in tx[k..]
                .chunks_mut(block)
                .zip(ty[k..].chunks_mut(block))
                .zip(mn.chunks_mut(block))
                .zip(mx.chunks_mut(block))
                .enumerate()
            {
                blocks[c].push((o, tx, ty, mn, mx));
            }
        }
        rayon::scope(|s| {
            for (c, work) in blocks.into_iter().enumerate() {
                s.spawn(move |_| {
                    for (o, tx, ty, mn, mx) in work {
                        let st = stats.then_some((mn, mx));
                        edges(x, y, o + 1, &bounds[o], k + c * block, tx, ty, st);
                    }
                });
            }
        });
        // Agent pass: sum, target term, saturation, advance.
        let r2 = self.radius * self.radius;
        let (x, y, tx, ty) = (&self.x, &self.y, &self.tx, &self.ty);
        rayon::scope(|s| {
            for (c, (nx, ny)) in self.nx[k..n + k]
                .chunks_mut(block)
                .zip(self.ny[k..n + k].chunks_mut(block))
                .enumerate()
            {
                s.spawn(move |_| agents(x, y, tx, ty, k, r2, c * block, nx, ny));
            }
        });
        std::mem::swap(&mut self.x, &mut self.nx);
        std::mem::swap(&mut self.y, &mut self.ny);
        self.ghosts();
    }
}

#[inline(always)]
fn load(v: &[f64], i: usize) -> f64x8 {
    f64x8::new(v[i..i + LANES].try_into().expect("8 lanes"))
}

/// Terms of the edges (j, j + off) for ghost-array indices j = start + e,
/// e over the output slices.
#[allow(clippy::too_many_arguments)]
fn edges(
    x: &[f64],
    y: &[f64],
    off: usize,
    b: &Bounds,
    start: usize,
    tx: &mut [f64],
    ty: &mut [f64],
    mut stats: Option<(&mut [f64], &mut [f64])>,
) {
    let scalar = |j: usize| {
        let (dx, dy) = (x[j] - x[j + off], y[j] - y[j + off]);
        let s = dx * dx + dy * dy;
        (s, g(s.max(b.s_min).min(b.s_max), b), dx, dy)
    };
    let m = tx.len();
    let whole = m / LANES * LANES;
    let (lo2, hi2, r2) = (f64x8::splat(b.lo2), f64x8::splat(b.hi2), f64x8::splat(b.r2));
    let (smin, smax) = (f64x8::splat(b.s_min), f64x8::splat(b.s_max));
    let two = f64x8::splat(2.0);
    for e in (0..whole).step_by(LANES) {
        let j = start + e;
        let dx = load(x, j) - load(x, j + off);
        let dy = load(y, j) - load(y, j + off);
        let s = dx * dx + dy * dy;
        if let Some((mn, mx)) = stats.as_mut() {
            let (a, c) = (load(mn, e).min(s), load(mx, e).max(s));
            mn[e..e + LANES].copy_from_slice(a.as_array());
            mx[e..e + LANES].copy_from_slice(c.as_array());
        }
        let sc = s.max(smin).min(smax);
        let a = sc - r2;
        let bb = (hi2 - sc) * (sc - lo2);
        let gv = a * (two * bb - a * (hi2 - two * sc + lo2)) / (bb * bb);
        tx[e..e + LANES].copy_from_slice((gv * dx).as_array());
        ty[e..e + LANES].copy_from_slice((gv * dy).as_array());
    }
    for e in whole..m {
        let (s, gv, dx, dy) = scalar(start + e);
        if let Some((mn, mx)) = stats.as_mut() {
            mn[e] = mn[e].min(s);
            mx[e] = mx[e].max(s);
        }
        tx[e] = gv * dx;
        ty[e] = gv * dy;
    }
}

fn g(s: f64, b: &Bounds) -> f64 {
    let a = s - b.r2;
    let bb = (b.hi2 - s) * (s - b.lo2);
    a * (2.0 * bb - a * (b.hi2 - 2.0 * s + b.lo2)) / (bb * bb)
}

/// New positions of agents first..first + nx.len().
#[allow(clippy::too_many_arguments)]
fn agents(
    x: &[f64],
    y: &[f64],
    tx: &[Vec<f64>],
    ty: &[Vec<f64>],
    k: usize,
    r2: f64,
    first: usize,
    nx: &mut [f64],
    ny: &mut [f64],
) {
    let (kt, kf, um) = (f64x8::splat(K_T), f64x8::splat(K_F), f64x8::splat(U_MAX));
    let (dt, r2v, one) = (f64x8::splat(DT), f64x8::splat(r2), f64x8::splat(1.0));
    for e in (0..nx.len()).step_by(LANES) {
        let i = first + e;
        // Agent i's edges: (i, i + o) at index i + k, (i - o, i) at i + k - o.
        let (mut fx, mut fy) = (f64x8::ZERO, f64x8::ZERO);
        for o in 0..k {
            fx += load(&tx[o], i + k) - load(&tx[o], i + k - o - 1);
            fy += load(&ty[o], i + k) - load(&ty[o], i + k - o - 1);
        }
        let (px, py) = (load(x, i + k), load(y, i + k));
        let err = px * px + py * py - r2v;
        let ux = -(kt * err * px) - kf * fx;
        let uy = -(kt * err * py) - kf * fy;
        let m2 = ux * ux + uy * uy;
        let f = m2.simd_gt(um * um).select(um / m2.sqrt(), one);
        nx[e..e + LANES].copy_from_slice((px + ux * f * dt).as_array());
        ny[e..e + LANES].copy_from_slice((py + uy * f * dt).as_array());
    }
}

/// Runs the kernel on the shaken ring (where the edge terms matter) and
/// cordon's simulator on the same ring, with the formation gain and
/// without it; returns the largest distance (m) between the kernel's final
/// positions and each of cordon's.
pub fn check(n: usize, k: usize, steps: usize, stats: bool, threads: usize) -> (f64, f64) {
    use cordon_core::dynamics::SingleIntegrator;
    use cordon_core::formation::{Edge, EdgeBounds, Formation};
    use cordon_core::law::Blf;
    use cordon_core::sensing::Perfect;
    use cordon_core::sim::{NoRecorder, Simulator, System};
    use cordon_core::target::Target;
    use cordon_core::Vec2;

    let mut ring = Ring::new(n, k, true);
    let x0: Vec<Vec2> = (0..n).map(|i| Vec2::new(ring.x[i + k], ring.y[i + k])).collect();
    for _ in 0..steps {
        ring.step(stats, threads);
    }
    let mut edges = Vec::with_capacity(n * k);
    for i in 0..n {
        for o in 1..=k {
            let b = ring.bounds[o - 1];
            let (r, lo, hi) = (b.r2.sqrt(), b.lo2.sqrt(), b.hi2.sqrt());
            edges.push(Edge {
                a: i,
                b: (i + o) % n,
                bounds: EdgeBounds::new(r, lo, hi).expect("ordered bounds"),
            });
        }
    }
    let formation = Formation::new(vec![ring.radius; n], edges).expect("a ring");
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let dynamics = SingleIntegrator { max_speed: U_MAX };
    let cordon = |formation_gain: f64| {
        let law = Blf::new(K_T, formation_gain);
        let sys = System {
            formation: &formation,
            target: &target,
            law: &law,
            sensing: &Perfect,
            dynamics: &dynamics,
        };
        let report = Simulator::new(sys, &x0)
            .and_then(|mut s| s.run_sampled(1.0 / DT, steps as f64 * DT, steps.max(1), &mut NoRecorder))
            .expect("cordon runs the ring");
        (0..n)
            .map(|i| (report.final_positions[i] - Vec2::new(ring.x[i + k], ring.y[i + k])).norm())
            .fold(0.0, f64::max)
    };
    (cordon(K_F), cordon(0.0))
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("ring_floor: {e}");
            std::process::exit(2);
        }
    };
    let pool = match rayon::ThreadPoolBuilder::new().build() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("ring_floor: thread pool: {e}");
            std::process::exit(1);
        }
    };
    let threads = pool.current_num_threads();
    // The loop runs on a worker, as `cordon run`'s does.
    let best = pool.install(|| {
        let mut best = f64::INFINITY;
        for _ in 0..a.repeat.max(1) {
            let mut ring = Ring::new(a.n, a.k, false);
            let t0 = Instant::now();
            for _ in 0..a.steps {
                ring.step(a.stats, threads);
            }
            best = best.min(t0.elapsed().as_secs_f64());
        }
        best
    });
    let difference = if a.check {
        let (same, without) = pool.install(|| check(a.n, a.k, a.steps, a.stats, threads));
        // The kernel must end where cordon ends, and measurably away from
        // where cordon ends without the formation term.
        if same.is_nan() || same > 1e-6 || without.is_nan() || without < 1e3 * same.max(1e-9) {
            eprintln!(
                "ring_floor: on the shaken ring the kernel ends {same:e} m from cordon's run and \
                 {without:e} m from cordon's run without the formation term"
            );
            std::process::exit(1);
        }
        format!(", \"max_position_difference_m\": {same:e}, \"without_formation_term_m\": {without:e}")
    } else {
        String::new()
    };
    let per = best / (a.n * a.steps) as f64;
    println!(
        "{{\"agents\": {}, \"k\": {}, \"steps\": {}, \"stats\": {}, \"threads\": {}, \
         \"wall_seconds_best\": {best:.6e}, \"ns_per_agent_step\": {:.3}, \"agent_steps_per_second\": {:.4e}{difference}}}",
        a.n,
        a.k,
        a.steps,
        a.stats,
        threads,
        per * 1e9,
        1.0 / per
    );
}
