//! Near pairs in space: the closest approach of any two agents (linked or
//! not) and the crossing of graph edges, without visiting all pairs.
//!
//! Both use candidate lists in the manner of Verlet lists, built together
//! from a uniform grid (cells sorted by key, neighbouring cells reached
//! with monotone pointers: O(N log N) for the sort and O(N + pairs) for
//! the rest) at *anchor* positions, with a *skin* `s`. Let `δ_k` be agent
//! k's displacement since the anchors and `Δ = δ₁ + δ₂` the sum of the
//! two largest. The lists stay valid while `Δ < 2s`:
//!
//! * **agent pairs**: at build time, every unlinked pair closer than
//!   `c + 2s`, where `c` is the closest approach found so far. A pair not
//!   on the list was at least `c + 2s` apart, and its distance has since
//!   shrunk by at most `δ_i + δ_j ≤ Δ < 2s`: it is still farther than `c`,
//!   which the running minimum never exceeds, so it cannot be the closest
//!   pair. Linked pairs are the edges, whose distances the edge pass
//!   computes anyway. The reported minimum is therefore the exact minimum
//!   over the evaluated instants of all N(N-1)/2 pair distances.
//! * **edge pairs** (first two axes): every pair of edges sharing no agent
//!   whose segments are at most `2s` apart and did not intersect at the
//!   start (pairs whose bounding boxes, grown by `s`, do not overlap are
//!   farther than that). Every point of a segment moves at most as far as
//!   the farther of its ends, and two edges sharing no agent have four
//!   distinct ends, so the distance of two segments shrinks by at most
//!   `Δ`. Two segments cross (each one's line strictly separates the
//!   other's ends) only at distance 0, so a pair off the list cannot cross
//!   while the list is valid, and a listed pair at distance `d` at the
//!   build needs only be tested once `Δ ≥ d`: the list is kept in 64
//!   bands of `d` over `[0, 2s]`, nearest band first (a counting sort,
//!   O(pairs)), and an instant tests the bands whose nearest pair is due
//!   at a bound on `Δ`. The list keeps the pairs (8 B each) and each
//!   band's nearest distance and end, so an instant may test the rest of
//!   a band early: a pair tested early cannot cross, so the crossing found
//!   is the same. Within a band the pairs are in the build's order, so of
//!   two edge pairs first crossing at one instant the one named is the
//!   first in that order. (The count of due pairs also decides when
//!   crowding forces a measurement, which may then come earlier by at
//!   most a band's width, `2s / 64`, of the bound on `Δ`.)
//!
//! **Common motion.** The displacements are measured from a reference
//! motion `T(a) = m + λ (a - ā)` fitted to the agents (ā the anchors'
//! mean, m the agents' mean, λ > 0 a least-squares scale): `δ_k =
//! |x_k - T(a_k)|`. Since `|T(a_i) - T(a_j)| = λ |a_i - a_j|` and `T` is
//! affine, every distance above is at least λ times its value at the build
//! minus `Δ`, so the lists stay valid while `Δ < λ (c + 2s) - c` and
//! `Δ < 2 λ s`, and a listed edge pair at `d` is tested once `Δ ≥ λ d`.
//! With λ = 1 and m = ā these are plain displacements; the fit lets a
//! formation that drifts and contracts together (a ring closing on its
//! target at the speed limit) keep its lists. The anchors are kept as
//! `a_k - ā` in 16-bit frames of 256 agents (2 B per coordinate; see
//! the `anchors` module), each read back within a bound `ε` of its value (at most
//! `s / 64`, or single precision's `2^-24 max_k |a_k - ā|` where that is
//! larger); the measured `Δ` then counts `2 λ ε` more, since each `δ_k`
//! computed from a rounded anchor is within `λ ε` of the exact one.
//!
//! `Δ` is not measured at every instant. The simulator reports a bound on
//! each step's motion (see [`crate::metrics::Metrics::allow_motion`]); the
//! bound on `Δ` is the `Δ` measured at the last check (with `T` then
//! fitted, kept until the next) plus twice the motion reported since, plus
//! a bound on rounding. Only when that bound reaches the limit (or no
//! motion was reported), or when more than N/8 edge pairs would be due,
//! are the displacements measured (O(N)); the lists are rebuilt when the
//! measured `Δ` is past half the limit (past the limit when no motion is
//! reported, as then every instant measures) or still leaves more than N/8
//! edge pairs due.

//! The skin is half the larger of `c` and the formation's spacing (its
//! mean edge length, or the mean spacing over its bounding box when that
//! is smaller). Large
//! formations build and check in parallel, in blocks of fixed size whose
//! results are combined in a fixed order (minima tie-broken by agent
//! indices), so results do not depend on the thread count.

mod anchors;

use rayon::prelude::*;

use anchors::Anchors;

use crate::formation::{CsrOffsets, Footprint, Formation};
use crate::geometry::{orientation_sign, Vector};

/// The watched edge pairs are kept in this many bands of their build
/// distance over `[0, 2s]` (see `Proximity::due`).
const EDGE_BANDS: usize = 64;
/// Lists and formations from this size on are built and checked in parallel.
const PARALLEL_MIN: usize = 8192;
/// Entries per block of a parallel grid search or pass.
const BLOCK: usize = 4096;
// A block's agents are whole frames of anchors.
const _: () = assert!(BLOCK % anchors::FRAME == 0);

/// The nearest pair or agent seen at one instant, as a squared distance
/// (m²) and indices (`a`, `b` agents; or `a` an edge index and `b` unused;
/// or `a` an agent for the target).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Nearest {
    pub d2: f64,
    pub a: u32,
    pub b: u32,
}

impl Nearest {
    /// Nothing below `d2` found yet.
    pub(crate) fn above(d2: f64) -> Self {
        Self {
            d2,
            a: u32::MAX,
            b: u32::MAX,
        }
    }

    pub(crate) fn found(&self) -> bool {
        self.a != u32::MAX
    }

    /// The nearer of two, ties to the smaller `(a, b)`: associative and
    /// commutative, so a parallel reduction gives the same result for any
    /// chunking.
    pub(crate) fn nearer(self, other: Self) -> Self {
        if !other.found() {
            return self;
        }
        if !self.found() {
            return other;
        }
        if other.d2 < self.d2 || (other.d2 == self.d2 && (other.a, other.b) < (self.a, self.b)) {
            other
        } else {
            self
        }
    }
}

/// What the proximity pass found at one instant.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Found {
    /// The nearest unlinked pair below the running minimum, if any.
    pub pair: Nearest,
    /// The first watched pair of edges that crosses, as edge indices.
    pub crossing: Option<[u32; 2]>,
}

/// Scratch of a grid search, kept between builds.
#[derive(Clone, Debug, Default)]
struct Grid {
    /// (cell key, point index), sorted.
    entries: Vec<(u64, u32)>,
}

/// Largest number of grid dimensions (agents' axes beyond the third are
/// left out of the cells; pairs are still filtered on all axes).
const GRID_DIMS: usize = 3;
/// Cells per axis, with a margin of one on each side.
const SIDE: i64 = (1 << 20) + 3;

fn key(c: &[i64; 3]) -> i64 {
    c[0] + SIDE * (c[1] + SIDE * c[2])
}

fn unkey(k: u64) -> [i64; 3] {
    let k = k as i64;
    [k % SIDE, (k / SIDE) % SIDE, k / (SIDE * SIDE)]
}

impl Grid {
    /// Calls `f(acc, i, j)` (i ≠ j, each unordered pair once) for every
    /// pair of `points` whose cells of side `h` (m) touch: a superset of
    /// the pairs within `h` of each other along every axis. `K` ≤ 3 axes
    /// are used. The sorted points are split into blocks of [`BLOCK`], the
    /// pairs of block `b` go to `accs[b]` (reset by `fresh` first), in an
    /// order that does not depend on `parallel` or the thread count. Gives
    /// up after `limit` pairs; returns whether every pair was visited.
    #[allow(clippy::too_many_arguments)]
    fn pairs<const K: usize, A: Send + Default>(
        &mut self,
        points: &[[f64; K]],
        h: f64,
        limit: usize,
        parallel: bool,
        accs: &mut Vec<A>,
        fresh: impl Fn(&mut A) + Sync,
        f: impl Fn(&mut A, u32, u32) + Sync,
    ) -> bool {
        let n = points.len();
        accs.truncate(0);
        if n < 2 {
            return true;
        }
        let k = K.min(GRID_DIMS);
        let mut lo = [f64::INFINITY; K];
        let mut hi = [f64::NEG_INFINITY; K];
        for p in points {
            for a in 0..k {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let extent = (0..k).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        // At most 2^20 cells per axis (keys fit in 63 bits); coarser cells
        // only give a larger superset.
        let mut h = h;
        if h.is_nan() || h <= extent / f64::from(1u32 << 20) {
            h = extent / f64::from(1u32 << 20);
        }
        if h.is_nan() || h <= 0.0 || !h.is_finite() {
            // All points coincide, or positions are not finite: one cell.
            h = f64::INFINITY;
        }
        let cell = |p: &[f64; K], a: usize| -> i64 {
            if h.is_infinite() {
                return 1;
            }
            // NaN casts to 0; the clamp keeps keys in range for any input.
            (((p[a] - lo[a]) / h).floor() as i64 + 1).clamp(0, SIDE - 1)
        };
        let entry = |i: usize, e: &mut (u64, u32)| {
            let mut c = [0i64; 3];
            for (a, v) in c.iter_mut().enumerate().take(k) {
                *v = cell(&points[i], a);
            }
            *e = (key(&c) as u64, i as u32);
        };
        self.entries.clear();
        self.entries.resize(n, (0, 0));
        let parallel = parallel && n >= PARALLEL_MIN;
        if parallel {
            self.entries
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, e)| entry(i, e));
            // The entries are distinct: the order is the same however sorted.
            self.entries.par_sort_unstable();
        } else {
            for (i, e) in self.entries.iter_mut().enumerate() {
                entry(i, e);
            }
            self.entries.sort_unstable();
        }
        let blocks = n.div_ceil(BLOCK);
        accs.resize_with(blocks, A::default);
        let entries = &self.entries[..];
        let run = |b: usize, acc: &mut A| {
            fresh(acc);
            block(entries, k, b * BLOCK, ((b + 1) * BLOCK).min(n), limit, acc, &f)
        };
        let visited: usize = if parallel {
            accs.par_iter_mut()
                .enumerate()
                .map(|(b, acc)| run(b, acc))
                .reduce(|| 0, usize::saturating_add)
        } else {
            accs.iter_mut()
                .enumerate()
                .map(|(b, acc)| run(b, acc))
                .fold(0, usize::saturating_add)
        };
        visited <= limit
    }
}

/// The pairs of the sorted `entries` from `p0` to `p1` (the first of each
/// pair there) for [`Grid::pairs`]; returns how many were visited (more
/// than `limit` if it gave up).
fn block<A>(
    entries: &[(u64, u32)],
    k: usize,
    p0: usize,
    p1: usize,
    limit: usize,
    acc: &mut A,
    f: &impl Fn(&mut A, u32, u32),
) -> usize {
    let n = entries.len();
    let mut visited = 0usize;
    // One monotone pointer per row of neighbouring cells (rows run along
    // axis 0): 3^(k-1) of them; a key's neighbours' keys are the key plus
    // fixed offsets, so they grow with it.
    let rows: usize = 3usize.pow(k.saturating_sub(1) as u32);
    let bounds = |c: &[i64; 3], r: usize| {
        let mut lo_c = *c;
        let mut rr = r;
        for v in lo_c.iter_mut().take(k).skip(1) {
            *v += (rr % 3) as i64 - 1;
            rr /= 3;
        }
        let mut hi_c = lo_c;
        lo_c[0] -= 1;
        hi_c[0] += 1;
        (key(&lo_c) as u64, key(&hi_c) as u64)
    };
    let mut ptr = [0usize; 9];
    if p0 < p1 {
        let c = unkey(entries[p0].0);
        for (r, q0) in ptr.iter_mut().enumerate().take(rows) {
            let (kl, _) = bounds(&c, r);
            *q0 = entries.partition_point(|e| e.0 < kl);
        }
    }
    for p in p0..p1 {
        let c = unkey(entries[p].0);
        for (r, q0) in ptr.iter_mut().enumerate().take(rows) {
            let (kl, kh) = bounds(&c, r);
            while *q0 < n && entries[*q0].0 < kl {
                *q0 += 1;
            }
            let mut q = (*q0).max(p + 1);
            while q < n && entries[q].0 <= kh {
                visited += 1;
                if visited > limit {
                    return visited;
                }
                f(acc, entries[p].1, entries[q].1);
                q += 1;
            }
        }
    }
    visited
}

/// One block's watched edge pairs (segment distance, edges) and, at the
/// first instant, the packed pairs that intersect.
type EdgeBlock = (Vec<(f64, [u32; 2])>, Vec<u64>);

/// Whether `a < b` holds (false when either is NaN, so a NaN bound
/// measures or rebuilds).
fn below(a: f64, b: f64) -> bool {
    a.partial_cmp(&b) == Some(std::cmp::Ordering::Less)
}

/// The candidate lists and their validity.
#[derive(Clone, Debug)]
pub(crate) struct Proximity {
    /// Whether the pass runs at all (see [`crate::metrics::Metrics::set_proximity`]).
    on: bool,
    built: bool,
    /// Whether the edge-pair list was built with the agent-pair list.
    edges_built: bool,
    skin: f64,
    /// Positions at the last build less their mean, in 16-bit frames
    /// (see [`anchors`]), with a bound on their rounding.
    anchors: Anchors,
    /// `Δ` measured at the last check (m), from the reference motion then fitted.
    measured: f64,
    /// The reference motion's scale, `λ` (1 at a build).
    lambda: f64,
    /// The running closest approach at the build, `c` (m).
    c_build: f64,
    /// Per-block sums of a fit, `dims + 1` values per block.
    fit_blocks: Vec<f64>,
    /// Motion reported since the last check, rounding included (m).
    moved: f64,
    /// Whether a motion bound was reported since the previous instant.
    bounded: bool,
    /// Largest coordinate plus the cut-off at the last build (m): scales
    /// the rounding bounds.
    scale: f64,
    pub(crate) pairs: Vec<[u32; 2]>,
    /// Watched edge pairs, band by band of their segment distance at the
    /// build (nearest band first; within a band in the build's order).
    pub(crate) edge_pairs: Vec<[u32; 2]>,
    /// The bands holding pairs, in order: each one's smallest build
    /// distance (m) and the end of its pairs in `edge_pairs`; all an
    /// instant needs to know which prefix of the list is due.
    edge_bands: Vec<(f64, usize)>,
    /// Edge pairs whose segments intersected at the start: for edge `e`,
    /// the larger edges `initial_with[initial_at(e)..initial_at(e + 1)]`
    /// (the offsets packed as the formation's are, about 2 B per edge).
    initial_at: CsrOffsets,
    pub(crate) initial_with: Vec<u32>,
    grid: Grid,
    points: Vec<[f64; 3]>,
    midpoints: Vec<[f64; 2]>,
    pair_blocks: Vec<Vec<[u32; 2]>>,
    edge_blocks: Vec<EdgeBlock>,
    min_blocks: Vec<f64>,
    builds: usize,
    checks: usize,
    /// The crossing check was given up (see [`CROSSING_BUDGET`]).
    crossings_off: bool,
}

impl Default for Proximity {
    fn default() -> Self {
        Self {
            on: true,
            built: false,
            edges_built: false,
            skin: 0.0,
            anchors: Anchors::default(),
            measured: 0.0,
            lambda: 1.0,
            c_build: 0.0,
            fit_blocks: Vec::new(),
            moved: 0.0,
            bounded: false,
            scale: 0.0,
            pairs: Vec::new(),
            edge_pairs: Vec::new(),
            edge_bands: Vec::new(),
            initial_at: CsrOffsets::default(),
            initial_with: Vec::new(),
            grid: Grid::default(),
            points: Vec::new(),
            midpoints: Vec::new(),
            pair_blocks: Vec::new(),
            edge_blocks: Vec::new(),
            min_blocks: Vec::new(),
            builds: 0,
            checks: 0,
            crossings_off: false,
        }
    }
}

/// The edge-crossing check visits at most this many candidate edge pairs
/// per edge and agent when it builds its list; a graph whose edges are so
/// long against their spacing that more pairs of them are near each other
/// (Θ(E²) of them) has its crossings left unchecked (triangles still are),
/// and [`crate::metrics::Metrics::crossings_checked`] says so.
pub const CROSSING_BUDGET: usize = 64;

fn pack(e: u32, f: u32) -> u64 {
    (u64::from(e.min(f)) << 32) | u64::from(e.max(f))
}

/// A point on the first two axes (m).
type P2 = [f64; 2];

#[inline(always)]
fn plane<const D: usize>(p: &Vector<D>) -> P2 {
    [p[0], if D > 1 { p[1] } else { 0.0 }]
}

/// The sign of twice the signed area of `(a, b, c)`, as
/// [`signed_area2`](crate::geometry::signed_area2) computes it.
#[inline(always)]
fn orient(a: &P2, b: &P2, c: &P2) -> i8 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let (acx, acy) = (c[0] - a[0], c[1] - a[1]);
    orientation_sign(abx * acy - aby * acx)
}

/// Whether the segments `p1 p2` and `p3 p4` cross properly: each one's line
/// strictly separates the other's ends.
#[inline(always)]
fn crosses(p1: &P2, p2: &P2, p3: &P2, p4: &P2) -> bool {
    orient(p3, p4, p1) * orient(p3, p4, p2) < 0 && orient(p1, p2, p3) * orient(p1, p2, p4) < 0
}

/// Whether the closed segments `p1 p2` and `p3 p4` have a point in common.
fn intersect(p1: &P2, p2: &P2, p3: &P2, p4: &P2) -> bool {
    let o1 = orient(p3, p4, p1);
    let o2 = orient(p3, p4, p2);
    let o3 = orient(p1, p2, p3);
    let o4 = orient(p1, p2, p4);
    if o1 * o2 < 0 && o3 * o4 < 0 {
        return true;
    }
    let on = |a: &P2, b: &P2, p: &P2| {
        p[0] >= a[0].min(b[0]) && p[0] <= a[0].max(b[0]) && p[1] >= a[1].min(b[1]) && p[1] <= a[1].max(b[1])
    };
    (o1 == 0 && on(p3, p4, p1))
        || (o2 == 0 && on(p3, p4, p2))
        || (o3 == 0 && on(p1, p2, p3))
        || (o4 == 0 && on(p1, p2, p4))
}

/// Squared distance from `p` to the segment `a b` (m²).
fn point_segment2(p: &P2, a: &P2, b: &P2) -> f64 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let (apx, apy) = (p[0] - a[0], p[1] - a[1]);
    let l2 = abx * abx + aby * aby;
    let t = if l2 > 0.0 {
        ((apx * abx + apy * aby) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (apx - abx * t, apy - aby * t);
    dx * dx + dy * dy
}

/// Distance between the segments `p1 p2` and `p3 p4` when they do not
/// intersect (m).
fn segment_distance(p1: &P2, p2: &P2, p3: &P2, p4: &P2) -> f64 {
    point_segment2(p1, p3, p4)
        .min(point_segment2(p2, p3, p4))
        .min(point_segment2(p3, p1, p2))
        .min(point_segment2(p4, p1, p2))
        .sqrt()
}

/// Distance between the segments `p1 p2` and `p3 p4` (m), 0 when they
/// `meet` (have a point in common, see [`intersect`]).
fn pair_distance(p1: &P2, p2: &P2, p3: &P2, p4: &P2, meet: bool) -> f64 {
    if meet {
        0.0
    } else {
        segment_distance(p1, p2, p3, p4)
    }
}

/// A watched pair's distance as the list keeps it (m): shaded down so
/// that the rounding of the distance cannot delay a test.
fn shaded(dist: f64) -> f64 {
    dist * (1.0 - 1e-9)
}

/// Scratch of a build (the grid's points and cells, each block's finds)
/// holding more than this (B) is given back once the lists are built:
/// kept, it would more than double the memory of the lists between
/// builds, which are rare next to the steps (a build costs O(N + E) and
/// its allocations little beside that). Smaller scratch is kept, and a
/// rebuild of a small formation allocates nothing.
const KEEP_SCRATCH_BYTES: usize = 1 << 20;

/// Frees `scratch` (holding `held` bytes) if it passes [`KEEP_SCRATCH_BYTES`].
fn release_if_large<T>(scratch: &mut Vec<T>, held: usize) {
    if held > KEEP_SCRATCH_BYTES {
        *scratch = Vec::new();
    }
}

/// [`release_if_large`] of an array of plain entries.
fn release_array_if_large<T>(scratch: &mut Vec<T>) {
    let held = scratch.capacity() * std::mem::size_of::<T>();
    release_if_large(scratch, held);
}

fn linked(f: &Formation, i: u32, j: u32) -> bool {
    f.neighbour_ids(i as usize).contains(j)
}

/// The two largest of `a` and `b`'s pairs, largest first.
fn top2(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    if b.0 > a.0 {
        (b.0, a.0.max(b.1))
    } else {
        (a.0, a.1.max(b.0))
    }
}

impl Proximity {
    /// Bytes held.
    pub(crate) fn memory_bytes(&self) -> usize {
        self.footprint().total()
    }

    /// What the lists hold, by what it grows with: per agent its anchor
    /// (D × 2 B, and a frame's origin and step per [`anchors::FRAME`]
    /// agents; D × 4 B more in a frame kept in single precision) and the
    /// unlinked agent pairs (8 B each); per edge the watched edge pairs
    /// (8 B each) and the pairs that intersected at the
    /// start (about 2 B per edge and 4 B per pair); the rest is the builds'
    /// scratch a small formation keeps, the fits' block sums and the
    /// bands of the watched pairs (at most [`EDGE_BANDS`] of 16 B).
    pub(crate) fn footprint(&self) -> Footprint {
        use std::mem::size_of;
        Footprint {
            agents: self.anchors.bytes() + self.pairs.capacity() * size_of::<[u32; 2]>(),
            edges: self.edge_pairs.capacity() * size_of::<[u32; 2]>()
                + self.initial_at.bytes()
                + self.initial_with.capacity() * size_of::<u32>(),
            other: self.grid.entries.capacity() * size_of::<(u64, u32)>()
                + self.points.capacity() * size_of::<[f64; 3]>()
                + self.midpoints.capacity() * size_of::<[f64; 2]>()
                + self.pair_blocks.iter().map(|b| b.capacity() * 8).sum::<usize>()
                + self
                    .edge_blocks
                    .iter()
                    .map(|b| b.0.capacity() * 16 + b.1.capacity() * 8)
                    .sum::<usize>()
                + (self.fit_blocks.capacity() + self.min_blocks.capacity()) * size_of::<f64>()
                + self.edge_bands.capacity() * size_of::<(f64, usize)>(),
        }
    }

    /// The lists of `formation`'s run at its first instant, with the
    /// agents at `positions` (m): what [`Self::pass`] builds there.
    pub(crate) fn at_start<const D: usize>(formation: &Formation, positions: &[Vector<D>]) -> Self {
        let mut p = Self::default();
        p.pass(formation, positions, f64::INFINITY, true, true, true);
        p
    }

    /// Turns the pass on (the default) or off.
    pub(crate) fn set_on(&mut self, on: bool) {
        self.on = on;
    }

    /// Whether the pass runs.
    pub(crate) fn on(&self) -> bool {
        self.on
    }

    /// Every agent moved at most `d` (m) since the previous instant.
    pub(crate) fn allow_motion(&mut self, d: f64) {
        // Each coordinate of x + u dt is rounded once: within an ulp of the
        // largest coordinate, bounded here with room to spare.
        self.moved += d + 16.0 * f64::EPSILON * (self.scale + d);
        self.bounded = d.is_finite();
    }

    /// Whether edge crossings were checked over the whole run.
    pub(crate) fn crossings_checked(&self) -> bool {
        self.on && !self.crossings_off
    }

    /// Times the lists were built.
    pub(crate) fn builds(&self) -> usize {
        self.builds
    }

    /// Times the displacements were measured without a rebuild following.
    pub(crate) fn checks(&self) -> usize {
        self.checks
    }

    /// A bound on the rounding of the distances and displacements compared
    /// against the skin (m).
    fn slack(&self) -> f64 {
        64.0 * f64::EPSILON * self.scale
    }

    /// Fits the reference motion `x ↦ m + λ (a - ā)` (ā the anchors' mean,
    /// m the agents' mean, λ the least-squares scale, 1 if that is not
    /// positive and finite) and returns λ and the two largest displacements
    /// from it (m), largest first; a non-finite one counts as infinite.
    /// Sums are taken per block of [`BLOCK`] agents and the blocks added in
    /// order, so the result does not depend on `parallel` or the thread count.
    fn displacements<const D: usize>(&mut self, positions: &[Vector<D>], parallel: bool) -> (f64, f64, f64) {
        let n = positions.len();
        let parallel = parallel && n >= PARALLEL_MIN;
        let anchors = &self.anchors;
        let sums = |k0: usize, p: &[Vector<D>], out: &mut [f64]| {
            out.fill(0.0);
            anchors.each(k0, p, |x, a| {
                for i in 0..D {
                    out[i] += x[i];
                    out[D] += a[i] * x[i];
                }
            });
        };
        self.fit_blocks.clear();
        self.fit_blocks.resize(n.div_ceil(BLOCK) * (D + 1), 0.0);
        if parallel {
            self.fit_blocks
                .par_chunks_mut(D + 1)
                .zip(positions.par_chunks(BLOCK))
                .enumerate()
                .for_each(|(c, (out, p))| sums(c * BLOCK, p, out));
        } else {
            for (c, (out, p)) in self
                .fit_blocks
                .chunks_mut(D + 1)
                .zip(positions.chunks(BLOCK))
                .enumerate()
            {
                sums(c * BLOCK, p, out);
            }
        }
        let mut m = [0.0; D];
        let mut cross = 0.0;
        for b in self.fit_blocks.chunks(D + 1) {
            for i in 0..D {
                m[i] += b[i];
            }
            cross += b[D];
        }
        for v in &mut m {
            *v /= n as f64;
        }
        let mut lambda = cross / self.anchors.var;
        if !(lambda.is_finite() && lambda > 0.0) {
            lambda = 1.0;
        }
        let scan = |k0: usize, p: &[Vector<D>]| {
            let mut t = (0.0f64, 0.0f64);
            anchors.each(k0, p, |x, a| {
                let mut s = 0.0;
                for i in 0..D {
                    let d = x[i] - m[i] - lambda * a[i];
                    s += d * d;
                }
                let s = if s.is_nan() { f64::INFINITY } else { s };
                if s > t.0 {
                    t = (s, t.0);
                } else if s > t.1 {
                    t.1 = s;
                }
            });
            t
        };
        let (a, b) = if parallel {
            positions
                .par_chunks(BLOCK)
                .enumerate()
                .map(|(c, p)| scan(c * BLOCK, p))
                .reduce(|| (0.0, 0.0), top2)
        } else {
            scan(0, positions)
        };
        (lambda, a.sqrt(), b.sqrt())
    }

    /// How many listed edge pairs an instant tests at a bound `reach` on
    /// `Δ` (m): those of every band whose nearest pair at the build has
    /// `λ d ≤ reach`. A pair is due once `λ d ≤ Δ`; each band's pairs are
    /// no nearer than its nearest, and no farther than the next band's
    /// nearest, so each due pair is in a band that is due, and a pair
    /// tested early only costs a test.
    fn due(&self, reach: f64) -> usize {
        let lambda = self.lambda;
        let bands = self.edge_bands.partition_point(|&(d, _)| lambda * d <= reach);
        bands.checked_sub(1).map_or(0, |b| self.edge_bands[b].1)
    }

    /// The bound on `Δ` below which the lists are valid (m): with the
    /// reference motion of scale λ, a pair at `d` at the build is at least
    /// `λ d - Δ` apart, so pairs off the list (at least `c + 2s`) stay
    /// farther than `c` while `Δ < λ (c + 2s) - c`, and edges off the list
    /// (farther than `2s`) cannot cross while `Δ < 2 λ s`.
    fn limit(&self) -> f64 {
        let (l, s, c) = (self.lambda, self.skin, self.c_build);
        (l * (c + 2.0 * s) - c).min(2.0 * l * s)
    }

    /// One instant at `positions`: rebuilds the lists if needed, then checks
    /// them. `closest2` is the running minimum squared distance before this
    /// instant (m², infinite at first); `watch` whether edge crossings are
    /// still watched; `first` whether this is the first instant; `parallel`
    /// whether large lists may split (the result is the same either way).
    pub(crate) fn pass<const D: usize>(
        &mut self,
        f: &Formation,
        positions: &[Vector<D>],
        closest2: f64,
        watch: bool,
        first: bool,
        parallel: bool,
    ) -> Found {
        let none = Found {
            pair: Nearest::above(closest2),
            crossing: None,
        };
        if !self.on {
            return none;
        }
        let watch = watch && !self.crossings_off && D >= 2;
        let mut rebuild = first || !self.built || (watch && !self.edges_built);
        if !rebuild {
            let bound = self.measured + 2.0 * self.moved + self.slack();
            // How many edge pairs an instant may test before measuring
            // (or rebuilding) is cheaper.
            let budget = (positions.len() / 8).max(256);
            let crowded = |p: &Self, reach: f64| watch && p.due(reach) > budget;
            if !self.bounded || !below(bound, self.limit()) || crowded(self, bound) {
                let (lambda, d1, d2) = self.displacements(positions, parallel);
                self.lambda = lambda;
                // The anchors' rounding moves each displacement by at most
                // λ times its bound.
                self.measured = d1 + d2 + 2.0 * lambda * self.anchors.err;
                self.moved = 0.0;
                // With a motion bound, a measurement past half the limit
                // rebuilds at once: the next would come too soon.
                let room = if self.bounded { 0.5 } else { 1.0 };
                let measured = self.measured + self.slack();
                rebuild = !below(measured, room * self.limit()) || crowded(self, measured);
                self.checks += usize::from(!rebuild);
            }
        }
        self.bounded = false;
        if rebuild {
            self.build(f, positions, closest2, watch, first, parallel);
            if !self.built {
                return none;
            }
        }
        // A bound on Δ now.
        let reach = self.measured + 2.0 * self.moved + self.slack();
        let scan = |ps: &[[u32; 2]]| {
            let mut near = Nearest::above(closest2);
            for &[i, j] in ps {
                let d2 = (positions[i as usize] - positions[j as usize]).norm_squared();
                if d2 < near.d2 || (d2 == near.d2 && near.found() && (i, j) < (near.a, near.b)) {
                    near = Nearest { d2, a: i, b: j };
                }
            }
            near
        };
        let pair = if parallel && self.pairs.len() >= PARALLEL_MIN {
            self.pairs
                .par_chunks(BLOCK)
                .map(scan)
                .reduce(|| Nearest::above(closest2), Nearest::nearer)
        } else {
            scan(&self.pairs)
        };
        let mut crossing = None;
        if watch && self.edges_built {
            let ends = f.endpoints();
            let due = self.due(reach);
            let test = |&[e, g]: &[u32; 2]| {
                let [a, b] = ends[e as usize];
                let [c, d] = ends[g as usize];
                let p = |k: u32| plane(&positions[k as usize]);
                crosses(&p(a), &p(b), &p(c), &p(d))
            };
            let due = &self.edge_pairs[..due];
            let at = if parallel && due.len() >= PARALLEL_MIN {
                due.par_iter().position_first(test)
            } else {
                due.iter().position(test)
            };
            crossing = at.map(|k| due[k]);
        }
        Found { pair, crossing }
    }

    fn build<const D: usize>(
        &mut self,
        f: &Formation,
        positions: &[Vector<D>],
        closest2: f64,
        watch: bool,
        first: bool,
        parallel: bool,
    ) {
        self.builds += 1;
        let n = positions.len();
        self.built = true;
        self.edges_built = false;
        self.measured = 0.0;
        self.lambda = 1.0;
        self.moved = 0.0;
        self.pairs.clear();
        self.edge_pairs.clear();
        self.edge_bands.clear();
        self.points.clear();
        self.points.extend(positions.iter().map(|p| {
            let mut q = [0.0; 3];
            for (a, v) in q.iter_mut().enumerate().take(D.min(GRID_DIMS)) {
                *v = p[a];
            }
            q
        }));
        let ends = f.endpoints();
        let mut scale: f64 = 0.0;
        for p in positions {
            scale = scale.max(p.amax());
        }
        if !scale.is_finite() || positions.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
            // The run stops at this instant (the edge pass sees it too, or
            // a recorder does); nothing near can be said.
            self.built = false;
            return;
        }
        let (mut sum_edge, mut shortest) = (0.0, f64::INFINITY);
        for &[a, b] in ends {
            let d = (positions[a as usize] - positions[b as usize]).norm();
            sum_edge += d;
            shortest = shortest.min(d);
        }
        let mean_edge = if ends.is_empty() {
            f64::NAN
        } else {
            sum_edge / ends.len() as f64
        };
        let even = self.mean_spacing(positions);
        // An upper bound on the closest approach: the shortest edge, the
        // distance of a pair, when it is no longer than the mean spacing
        // (lists cut at it are then no longer than at that spacing), else
        // a grid search.
        let mut c = closest2.sqrt();
        if !c.is_finite() {
            c = if shortest <= even {
                shortest
            } else {
                self.upper_bound(positions, parallel)
            };
        }
        // The length scale of the formation: its mean edge length (a ring's
        // spacing), or the mean spacing over the bounding box when that is
        // smaller (edges across the formation) or there are no edges.
        let spacing = if mean_edge.is_finite() && mean_edge > 0.0 {
            if even > 0.0 {
                mean_edge.min(even)
            } else {
                mean_edge
            }
        } else {
            even
        };
        let mut skin = 0.5 * c.max(spacing);
        if !skin.is_finite() || skin <= 0.0 {
            skin = 0.0;
        }
        self.skin = skin;
        self.c_build = if c.is_finite() { c } else { 0.0 };
        // Each anchor relative to the anchors' mean, in 16-bit frames.
        self.anchors.keep(positions, skin, parallel && n >= PARALLEL_MIN);
        let cut = c + 2.0 * skin;
        self.scale = scale + cut;
        if n >= 2 && c.is_finite() {
            let cut2 = cut * cut;
            self.grid.pairs(
                &self.points,
                cut,
                usize::MAX,
                parallel,
                &mut self.pair_blocks,
                Vec::clear,
                |acc, i, j| {
                    let (i, j) = (i.min(j), i.max(j));
                    if (positions[i as usize] - positions[j as usize]).norm_squared() < cut2
                        && !linked(f, i, j)
                    {
                        acc.push([i, j]);
                    }
                },
            );
            self.pairs
                .reserve_exact(self.pair_blocks.iter().map(Vec::len).sum());
            for b in &self.pair_blocks {
                self.pairs.extend_from_slice(b);
            }
            let held = self.pair_blocks.iter().map(|b| b.capacity() * 8).sum();
            release_if_large(&mut self.pair_blocks, held);
        }
        if watch {
            if D >= 2 && ends.len() >= 2 {
                self.build_edges(f, positions, first, parallel);
            } else {
                // Nothing to cross.
                self.edges_built = true;
            }
        }
        // The grid's points and cells are refilled at every build.
        release_array_if_large(&mut self.points);
        release_array_if_large(&mut self.midpoints);
        release_array_if_large(&mut self.grid.entries);
    }

    /// The edge-pair list (and at the `first` instant, the pairs that
    /// intersect at the start).
    fn build_edges<const D: usize>(
        &mut self,
        f: &Formation,
        positions: &[Vector<D>],
        first: bool,
        parallel: bool,
    ) {
        let n = positions.len();
        let ends = f.endpoints();
        let s = self.skin;
        let p = |k: u32| plane(&positions[k as usize]);
        let mut longest: f64 = 0.0;
        self.midpoints.clear();
        for &[a, b] in ends {
            let (pa, pb) = (p(a), p(b));
            longest = longest.max((pa[0] - pb[0]).abs()).max((pa[1] - pb[1]).abs());
            self.midpoints
                .push([0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1])]);
        }
        // Two boxes grown by s overlap only if their midpoints are within
        // (longest + 2s) of each other along each axis.
        let h = longest + 2.0 * s;
        let (at, with) = (&self.initial_at, &self.initial_with);
        let initial = |e: u32, g: u32| {
            let e = e as usize;
            !first && e + 1 < at.len() && with[at.get(e)..at.get(e + 1)].contains(&g)
        };
        let limit = CROSSING_BUDGET * (ends.len() + n);
        let complete = self.grid.pairs(
            &self.midpoints,
            h,
            limit,
            parallel,
            &mut self.edge_blocks,
            |acc| {
                acc.0.clear();
                acc.1.clear();
            },
            |acc, e, g| {
                let (e, g) = (e.min(g), e.max(g));
                let [a, b] = ends[e as usize];
                let [c, d] = ends[g as usize];
                if a == c || a == d || b == c || b == d {
                    return;
                }
                let (pa, pb, pc, pd) = (p(a), p(b), p(c), p(d));
                for ax in 0..2 {
                    let (l1, h1) = (pa[ax].min(pb[ax]) - s, pa[ax].max(pb[ax]) + s);
                    let (l2, h2) = (pc[ax].min(pd[ax]) - s, pc[ax].max(pd[ax]) + s);
                    if !(l1 <= h2 && l2 <= h1) {
                        return;
                    }
                }
                let meet = intersect(&pa, &pb, &pc, &pd);
                if first && meet {
                    acc.1.push(pack(e, g));
                    return;
                }
                if initial(e, g) {
                    return;
                }
                let dist = pair_distance(&pa, &pb, &pc, &pd, meet);
                if dist <= 2.0 * s {
                    acc.0.push((shaded(dist), [e, g]));
                }
            },
        );
        if !complete {
            // Edges much longer than their spacing: Θ(E²) near pairs.
            self.crossings_off = true;
            self.edge_blocks = Vec::new();
            return;
        }
        // Banded by distance (a counting sort: a band's index does not
        // decrease with the distance); the list keeps the pairs, and each
        // band its nearest distance and its end.
        self.band_edge_pairs(s);
        if first {
            let mut packed: Vec<u64> = self
                .edge_blocks
                .iter()
                .flat_map(|b| b.1.iter().copied())
                .collect();
            packed.sort_unstable();
            let mut at = vec![0usize; ends.len() + 1];
            for &k in &packed {
                at[(k >> 32) as usize + 1] += 1;
            }
            for e in 0..ends.len() {
                at[e + 1] += at[e];
            }
            self.initial_at = CsrOffsets::new(&at);
            self.initial_with.clear();
            self.initial_with
                .extend(packed.iter().map(|&k| (k & u64::from(u32::MAX)) as u32));
        }
        let held = self
            .edge_blocks
            .iter()
            .map(|b| b.0.capacity() * 16 + b.1.capacity() * 8)
            .sum();
        release_if_large(&mut self.edge_blocks, held);
        self.edges_built = true;
    }

    /// Puts the watched pairs of the edge blocks into `edge_pairs`, band by
    /// band of their distance over `[0, 2 skin]`, and fills `edge_bands`:
    /// two passes over the pairs in the blocks' order, so the same lists
    /// whatever the thread count.
    fn band_edge_pairs(&mut self, skin: f64) {
        let width = 2.0 * skin;
        let scale = if width > 0.0 && width.is_finite() {
            EDGE_BANDS as f64 / width
        } else {
            0.0
        };
        // `as` saturates (NaN to 0): in range for any distance.
        let band = |d: f64| ((d * scale) as usize).min(EDGE_BANDS - 1);
        let mut count = [0usize; EDGE_BANDS];
        let mut nearest = [f64::INFINITY; EDGE_BANDS];
        for b in &self.edge_blocks {
            for &(d, _) in &b.0 {
                let k = band(d);
                count[k] += 1;
                nearest[k] = nearest[k].min(d);
            }
        }
        let mut at = [0usize; EDGE_BANDS];
        let mut end = 0;
        self.edge_bands.clear();
        for k in 0..EDGE_BANDS {
            at[k] = end;
            end += count[k];
            if count[k] > 0 {
                self.edge_bands.push((nearest[k], end));
            }
        }
        self.edge_pairs.clear();
        self.edge_pairs.reserve_exact(end);
        self.edge_pairs.resize(end, [0, 0]);
        for b in &self.edge_blocks {
            for &(d, pair) in &b.0 {
                let k = band(d);
                self.edge_pairs[at[k]] = pair;
                at[k] += 1;
            }
        }
    }

    /// Mean spacing of `positions` if spread evenly over their bounding box (m).
    fn mean_spacing<const D: usize>(&self, positions: &[Vector<D>]) -> f64 {
        let n = positions.len();
        if n < 2 {
            return f64::NAN;
        }
        let mut extent: f64 = 0.0;
        for a in 0..D.min(GRID_DIMS) {
            let (lo, hi) = positions
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                    (l.min(p[a]), h.max(p[a]))
                });
            extent = extent.max(hi - lo);
        }
        extent / (n as f64).powf(1.0 / D.clamp(1, GRID_DIMS) as f64)
    }

    /// The distance of some pair of agents, near the closest: a grid search
    /// at the mean spacing, doubled until it finds a pair (m); infinite
    /// with fewer than two agents.
    fn upper_bound<const D: usize>(&mut self, positions: &[Vector<D>], parallel: bool) -> f64 {
        if positions.len() < 2 {
            return f64::INFINITY;
        }
        let d0 = (positions[0] - positions[1]).norm();
        let mut h = self.mean_spacing(positions);
        if h.is_nan() || h <= 0.0 || !h.is_finite() {
            return d0;
        }
        for _ in 0..64 {
            let h2 = h * h;
            self.grid.pairs(
                &self.points,
                h,
                usize::MAX,
                parallel,
                &mut self.min_blocks,
                |m| *m = f64::INFINITY,
                |m, i, j| {
                    let d2 = (positions[i as usize] - positions[j as usize]).norm_squared();
                    if d2 <= h2 {
                        *m = m.min(d2);
                    }
                },
            );
            let best = self.min_blocks.iter().copied().fold(f64::INFINITY, f64::min);
            if best.is_finite() {
                return best.sqrt();
            }
            h *= 2.0;
        }
        d0
    }
}

/// A ring of `n` agents 1 m apart, each linked to the next two, its
/// bounds half and one and a half times each edge's length (for tests).
#[cfg(test)]
pub(crate) fn test_ring(n: usize) -> (Formation, Vec<crate::Vec2>) {
    use crate::formation::{Edge, EdgeBounds};
    let (x0, pairs) = crate::generate::ring(n, 2, 1.0).unwrap();
    let edges = pairs
        .iter()
        .map(|&(a, b)| {
            let d = (x0[a] - x0[b]).norm();
            Edge {
                a,
                b,
                bounds: EdgeBounds::new(d, 0.5 * d, 1.5 * d).unwrap(),
            }
        })
        .collect();
    (Formation::new(vec![1.0; n], edges).unwrap(), x0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pair within `h` along both axes, by a sweep along the first
    /// (all pairs of a window sorted by x), sorted.
    fn brute(points: &[[f64; 2]], h: f64) -> Vec<(u32, u32)> {
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| points[a][0].total_cmp(&points[b][0]));
        let mut v = Vec::new();
        for (k, &i) in order.iter().enumerate() {
            for &j in &order[k + 1..] {
                if points[j][0] - points[i][0] > h {
                    break;
                }
                if (points[i][1] - points[j][1]).abs() <= h {
                    v.push((i.min(j) as u32, i.max(j) as u32));
                }
            }
        }
        v.sort_unstable();
        v
    }

    #[test]
    fn grid_finds_every_pair_within_the_cell_size_once_serial_or_parallel() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        // More points than a parallel search needs, spread unevenly.
        let points: Vec<[f64; 2]> = (0..3 * PARALLEL_MIN / 2)
            .map(|k| {
                let w = if k % 3 == 0 { 400.0 } else { 100.0 };
                [rnd() * w - 10.0, rnd() * 20.0]
            })
            .collect();
        let mut g = Grid::default();
        let mut accs: Vec<Vec<(u32, u32)>> = Vec::new();
        for h in [0.01, 0.3, 1.5] {
            assert!(
                g.pairs(&points, h, usize::MAX, false, &mut accs, Vec::clear, |a, i, j| a
                    .push((i.min(j), i.max(j))))
            );
            let found = accs.concat();
            assert!(
                g.pairs(&points, h, usize::MAX, true, &mut accs, Vec::clear, |a, i, j| a
                    .push((i.min(j), i.max(j))))
            );
            assert_eq!(found, accs.concat(), "parallel search differs at h = {h}");
            let mut sorted = found.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), found.len(), "a pair reported twice at h = {h}");
            for p in brute(&points, h) {
                assert!(sorted.binary_search(&p).is_ok(), "pair {p:?} missed at h = {h}");
            }
        }
    }

    /// A build of a large formation gives its grid's and blocks' scratch
    /// back and keeps its lists; a small one keeps its scratch. Either
    /// way the next build finds the same lists.
    #[test]
    fn builds_give_back_large_scratch_and_keep_small_scratch() {
        for (n, kept) in [(200, true), (60_000, false)] {
            let (f, x0) = test_ring(n);
            let mut p = Proximity::default();
            p.build(&f, &x0, 1.0, true, true, false);
            assert!(p.edges_built && !p.crossings_off, "{n} agents");
            assert!(!p.edge_pairs.is_empty(), "{n} agents");
            let lists = (p.pairs.clone(), p.edge_pairs.clone(), p.initial_with.clone());
            for (what, held) in [
                ("points", p.points.capacity()),
                ("midpoints", p.midpoints.capacity()),
                ("cells", p.grid.entries.capacity()),
                ("edge blocks", p.edge_blocks.len()),
            ] {
                assert_eq!(held > 0, kept, "{n} agents: {what}");
            }
            p.build(&f, &x0, 1.0, true, false, false);
            assert_eq!(
                (p.pairs.clone(), p.edge_pairs.clone()),
                (lists.0, lists.1),
                "{n} agents"
            );
            assert_eq!(p.initial_with, lists.2, "{n} agents");
        }
    }

    /// The build's (shaded) segment distance of the watched pair `[e, g]`
    /// at `x` (m), computed as a build computes it.
    fn build_distance(f: &Formation, x: &[crate::Vec2], [e, g]: [u32; 2]) -> f64 {
        let ends = f.endpoints();
        let ([a, b], [c, d]) = (ends[e as usize], ends[g as usize]);
        let p = |k: u32| plane(&x[k as usize]);
        let (pa, pb, pc, pd) = (p(a), p(b), p(c), p(d));
        shaded(pair_distance(&pa, &pb, &pc, &pd, intersect(&pa, &pb, &pc, &pd)))
    }

    /// On jittered rings, small and large, built serially and in
    /// parallel (the same lists): each band's pairs lie between its
    /// nearest distance and the next band's, and as a bound on Δ grows
    /// from 0 past the farthest pair, every watched pair whose build
    /// distance is within it lies in the prefix an instant tests, which
    /// holds no more than the due bands.
    #[test]
    fn bands_hold_every_due_pair_in_the_tested_prefix() {
        for n in [300, 30_000] {
            let (f, mut x) = test_ring(n);
            let mut seed = 0x2545_F491_4F6C_DD1Du64;
            for p in &mut x {
                for v in p.iter_mut() {
                    seed = seed
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    *v += ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.6;
                }
            }
            let built = |parallel: bool| {
                let mut p = Proximity::default();
                p.pass(&f, &x, f64::INFINITY, true, true, parallel);
                p
            };
            let p = built(true);
            let serial = built(false);
            assert_eq!(p.edge_pairs, serial.edge_pairs, "{n} agents");
            assert_eq!(p.edge_bands, serial.edge_bands, "{n} agents");
            assert!(
                p.edges_built && p.edge_pairs.len() > n,
                "{n} agents: {} pairs",
                p.edge_pairs.len()
            );
            assert!(p.edge_bands.len() > 8, "{n} agents: {} bands", p.edge_bands.len());
            let d: Vec<f64> = p.edge_pairs.iter().map(|&q| build_distance(&f, &x, q)).collect();
            let mut start = 0;
            for (b, &(near, end)) in p.edge_bands.iter().enumerate() {
                let next = p.edge_bands.get(b + 1).map_or(f64::INFINITY, |x| x.0);
                let band = &d[start..end];
                assert!(!band.is_empty(), "{n} agents: band {b} empty");
                assert_eq!(
                    band.iter().copied().fold(f64::INFINITY, f64::min),
                    near,
                    "{n} agents: band {b}"
                );
                assert!(
                    band.iter().all(|&v| v <= next),
                    "{n} agents: band {b} reaches past the next"
                );
                start = end;
            }
            assert_eq!(start, d.len(), "{n} agents");
            let limit = 2.0 * p.skin;
            for i in 0..=40 {
                let reach = limit * f64::from(i) / 32.0;
                let due = p.due(reach);
                for (k, &v) in d.iter().enumerate() {
                    if v <= reach {
                        assert!(k < due, "{n} agents: a pair at {v} m not tested at {reach} m");
                    }
                }
                // Nothing past the first band whose nearest is beyond reach.
                let beyond = p.edge_bands.iter().position(|&(near, _)| near > reach);
                if let Some(b) = beyond {
                    let from = if b == 0 { 0 } else { p.edge_bands[b - 1].1 };
                    assert_eq!(due, from, "{n} agents at {reach} m");
                }
            }
            assert_eq!(p.due(limit), d.len(), "{n} agents: every pair due at 2s");
        }
    }

    /// Each anchor read back from its frame is within the bound the
    /// measured displacements add, for agents from 1 m to 10^8 m from
    /// their mean, in 2D and 3D, in index order along a line (16-bit
    /// frames, the bound at most skin / 64) and scattered (single
    /// precision, the bound no looser than twice the farthest agent's
    /// rounding can be).
    fn anchors_within_their_rounding_bound<const D: usize>() {
        use crate::geometry::Vector;
        let mut z: u64 = 99;
        let mut next = || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for scale in [1.0, 1e3, 1e8] {
            for ordered in [true, false] {
                let n: usize = 1500;
                let x: Vec<Vector<D>> = (0..n)
                    .map(|k| {
                        Vector::<D>::from_fn(|i, _| {
                            let along = if ordered && i == 0 {
                                k as f64 / n as f64
                            } else {
                                0.0
                            };
                            7.0 + scale * (next() * if ordered { 1e-3 } else { 1.0 } + along)
                        })
                    })
                    .collect();
                // Half the spacing along the line; scattered, a skin far
                // below what 16 bits of a frame give.
                let skin = if ordered {
                    0.5 * scale / n as f64
                } else {
                    1e-7 * scale
                };
                let mut anchors = anchors::Anchors::default();
                anchors.keep(&x, skin, false);
                let mut again = anchors::Anchors::default();
                again.keep(&x, skin, true);
                assert_eq!(
                    (again.err, again.var),
                    (anchors.err, anchors.var),
                    "in parallel the same"
                );
                let (mut worst, mut far): (f64, f64) = (0.0, 0.0);
                let mut k = 0;
                anchors.each(0, &x, |xk, a| {
                    let (mut e2, mut v2) = (0.0, 0.0);
                    for i in 0..D {
                        let v = xk[i] - anchors.mean[i];
                        e2 += (a[i] - v).powi(2);
                        v2 += v * v;
                    }
                    worst = worst.max(e2.sqrt());
                    far = far.max(v2.sqrt());
                    k += 1;
                });
                let at = format!("{scale} m, ordered {ordered}");
                assert_eq!(k, n, "{at}: every anchor read back");
                assert!(
                    worst > 0.0 && worst <= anchors.err,
                    "{at}: {worst} > {}",
                    anchors.err
                );
                let single = anchors.single_frames();
                if ordered {
                    assert_eq!(single, 0, "{at}: 16-bit frames");
                    assert!(
                        anchors.err <= skin / 64.0,
                        "{at}: {} against skin {skin}",
                        anchors.err
                    );
                } else {
                    assert_eq!(single, n.div_ceil(anchors::FRAME), "{at}: single precision");
                    assert!(
                        anchors.err <= far * f64::from(f32::EPSILON),
                        "{at}: {}",
                        anchors.err
                    );
                }
            }
        }
    }

    #[test]
    fn anchors_are_within_their_rounding_bound_in_2d() {
        anchors_within_their_rounding_bound::<2>();
    }

    #[test]
    fn anchors_are_within_their_rounding_bound_in_3d() {
        anchors_within_their_rounding_bound::<3>();
    }

    #[test]
    fn segments_that_touch_intersect_but_do_not_cross() {
        let v = |x: f64, y: f64| [x, y];
        assert!(crosses(&v(0.0, 0.0), &v(2.0, 2.0), &v(0.0, 2.0), &v(2.0, 0.0)));
        assert!(!crosses(&v(0.0, 0.0), &v(1.0, 0.0), &v(1.0, 0.0), &v(1.0, 1.0)));
        assert!(intersect(&v(0.0, 0.0), &v(1.0, 0.0), &v(1.0, 0.0), &v(1.0, 1.0)));
        assert!(!intersect(&v(0.0, 0.0), &v(1.0, 0.0), &v(2.0, 0.0), &v(3.0, 0.0)));
    }
}
