//! Near pairs in space: the closest approach of any two agents (linked or
//! not) and the crossing of graph edges, without visiting all pairs.
//!
//! Both use candidate lists in the manner of Verlet lists. A list is built
//! from a uniform grid (cells sorted by key, neighbouring cells reached
//! with monotone pointers, O(N log N) for the sort and O(N + pairs) for the
//! rest) and stays valid while every agent has moved at most a *skin* `s`
//! since it was built:
//!
//! * **agent pairs**: at build time, every unlinked pair closer than
//!   `c + 2s`, where `c` is the closest approach found so far. A pair that
//!   later comes closer than the running minimum (at most `c`) was closer
//!   than `c + 2s` at build time, since each end moved at most `s`. Linked
//!   pairs are the edges, whose distances the edge pass computes anyway.
//!   The reported minimum is therefore the exact minimum over the evaluated
//!   instants of all N(N-1)/2 pair distances.
//! * **edge pairs** (first two axes): every pair of edges sharing no agent
//!   whose bounding boxes, each grown by `s`, overlap, and whose segments
//!   did not intersect at the start. Two segments whose ends each moved at
//!   most `s` stay within `s` of where they were, so a pair that crosses
//!   later is on the list.
//!
//! The lists are rebuilt when the motion allowed since the last build
//! (reported by the simulator, see [`crate::metrics::Metrics::allow_motion`],
//! plus a bound on rounding) exceeds `s`, and at every instant when no
//! bound was reported. The agent-pair skin is a quarter of the larger of
//! `c` and the formation's spacing (its mean edge length, or the mean
//! spacing over its bounding box when that is smaller); the edge-pair skin
//! is at least a quarter of the mean edge length, and its list is kept
//! sorted by segment distance, so an instant checks only the pairs whose
//! ends have moved far enough to meet. A formation spread evenly gets
//! near-empty lists, rebuilt about every `s / (max |u| dt)` steps.
//! Everything is serial and depends
//! only on the positions, so results do not depend on the thread count.

use crate::formation::Formation;
use crate::geometry::{orientation_sign, Vector};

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
    entries: Vec<(u64, u32)>,
    cells: Vec<[i64; 3]>,
}

/// Largest number of grid dimensions (agents' axes beyond the third are
/// left out of the cells; pairs are still filtered on all axes).
const GRID_DIMS: usize = 3;

impl Grid {
    /// Calls `f(i, j)` (i ≠ j, each unordered pair once) for every pair of
    /// `points` whose cells of side `h` (m) touch: a superset of the pairs
    /// within `h` of each other along every axis. `K` ≤ 3 axes are used.
    /// Stops after `limit` pairs; returns whether every pair was visited.
    fn pairs<const K: usize>(
        &mut self,
        points: &[[f64; K]],
        h: f64,
        limit: usize,
        mut f: impl FnMut(u32, u32),
    ) -> bool {
        let mut visited = 0usize;
        let n = points.len();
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
        const SIDE: i64 = (1 << 20) + 3;
        let cell = |p: &[f64; K], a: usize| -> i64 {
            if h.is_infinite() {
                return 1;
            }
            // NaN casts to 0; the clamp keeps keys in range for any input.
            (((p[a] - lo[a]) / h).floor() as i64 + 1).clamp(0, SIDE - 1)
        };
        let key = |c: &[i64; 3]| -> u64 { (c[0] + SIDE * (c[1] + SIDE * c[2])) as u64 };
        self.entries.clear();
        self.cells.clear();
        for (i, p) in points.iter().enumerate() {
            let mut c = [0i64; 3];
            for (a, v) in c.iter_mut().enumerate().take(k) {
                *v = cell(p, a);
            }
            self.entries.push((key(&c), i as u32));
        }
        self.entries.sort_unstable();
        for &(_, i) in &self.entries {
            let p = &points[i as usize];
            let mut c = [0i64; 3];
            for (a, v) in c.iter_mut().enumerate().take(k) {
                *v = cell(p, a);
            }
            self.cells.push(c);
        }
        // One monotone pointer per row of neighbouring cells (rows run
        // along axis 0): 3^(k-1) of them.
        let rows: usize = 3usize.pow(k.saturating_sub(1) as u32);
        let mut ptr = [0usize; 9];
        for p in 0..n {
            let c = self.cells[p];
            for (r, q0) in ptr.iter_mut().enumerate().take(rows) {
                let mut lo_c = c;
                let mut rr = r;
                for v in lo_c.iter_mut().take(k).skip(1) {
                    *v += (rr % 3) as i64 - 1;
                    rr /= 3;
                }
                let mut hi_c = lo_c;
                lo_c[0] -= 1;
                hi_c[0] += 1;
                let (kl, kh) = (key(&lo_c), key(&hi_c));
                while *q0 < n && self.entries[*q0].0 < kl {
                    *q0 += 1;
                }
                let mut q = *q0;
                while q < n && self.entries[q].0 <= kh {
                    if q > p {
                        visited += 1;
                        if visited > limit {
                            return false;
                        }
                        f(self.entries[p].1, self.entries[q].1);
                    }
                    q += 1;
                }
            }
        }
        true
    }
}

/// The candidate lists and their validity.
#[derive(Clone, Debug, Default)]
pub(crate) struct Proximity {
    built: bool,
    edges_built: bool,
    /// Motion allowed since the last build of each list (m), including rounding.
    moved: f64,
    edges_moved: f64,
    edge_skin: f64,
    /// Whether a motion bound was reported since the previous instant.
    bounded: bool,
    skin: f64,
    /// Largest coordinate at the last build (m): scales the rounding bound.
    scale: f64,
    pairs: Vec<[u32; 2]>,
    /// Watched edge pairs with their segment distance at the build (m),
    /// nearest first: a pair cannot cross before its ends moved half that.
    edge_pairs: Vec<(f64, [u32; 2])>,
    /// Edge pairs (smaller index first, packed) whose segments intersected
    /// at the start, sorted.
    initial_crossings: Vec<u64>,
    grid: Grid,
    points: Vec<[f64; 3]>,
    midpoints: Vec<[f64; 2]>,
    builds: usize,
    /// The crossing check was given up (see [`CROSSING_BUDGET`]).
    crossings_off: bool,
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

fn linked(f: &Formation, i: u32, j: u32) -> bool {
    f.neighbour_ids(i as usize).contains(&j)
}

impl Proximity {
    /// Bytes held.
    pub(crate) fn memory_bytes(&self) -> usize {
        self.pairs.capacity() * 8
            + self.edge_pairs.capacity() * 16
            + self.initial_crossings.capacity() * 8
            + self.grid.entries.capacity() * 16
            + self.grid.cells.capacity() * 24
            + self.points.capacity() * 24
            + self.midpoints.capacity() * 16
    }

    /// Every agent moved at most `d` (m) since the previous instant.
    pub(crate) fn allow_motion(&mut self, d: f64) {
        // Each coordinate of x + u dt is rounded once: within an ulp of the
        // largest coordinate, bounded here with room to spare.
        let step = d + 16.0 * f64::EPSILON * (self.scale + self.skin.max(self.edge_skin) + d);
        self.moved += step;
        self.edges_moved += step;
        self.bounded = d.is_finite();
    }

    /// Whether edge crossings were checked over the whole run.
    pub(crate) fn crossings_checked(&self) -> bool {
        !self.crossings_off
    }

    /// Times the lists were built.
    pub(crate) fn builds(&self) -> usize {
        self.builds
    }

    /// One instant at `positions`: rebuilds the lists if needed, then checks
    /// them. `closest2` is the running minimum squared distance before this
    /// instant (m², infinite at first); `watch` whether edge crossings are
    /// still watched; `first` whether this is the first instant.
    pub(crate) fn pass<const D: usize>(
        &mut self,
        f: &Formation,
        positions: &[Vector<D>],
        closest2: f64,
        watch: bool,
        first: bool,
    ) -> Found {
        let stale = first
            || !self.built
            || !self.bounded
            || self.moved.partial_cmp(&self.skin) != Some(std::cmp::Ordering::Less)
                && self.moved != self.skin;
        let watch = watch && !self.crossings_off;
        let edges_stale = watch
            && (first
                || !self.edges_built
                || !self.bounded
                || self.edges_moved.partial_cmp(&self.edge_skin) != Some(std::cmp::Ordering::Less)
                    && self.edges_moved != self.edge_skin);
        self.bounded = false;
        if stale || edges_stale {
            self.build(f, positions, closest2, (stale, edges_stale), first);
        }
        let mut pair = Nearest::above(closest2);
        for &[i, j] in &self.pairs {
            let d2 = (positions[i as usize] - positions[j as usize]).norm_squared();
            if d2 < pair.d2 {
                pair = Nearest { d2, a: i, b: j };
            }
        }
        let mut crossing = None;
        if watch && D >= 2 {
            let ends = f.endpoints();
            let reach = 2.0 * self.edges_moved;
            for &(dist, [e, g]) in &self.edge_pairs {
                if dist > reach {
                    break;
                }
                let [a, b] = ends[e as usize];
                let [c, d] = ends[g as usize];
                let p = |k: u32| plane(&positions[k as usize]);
                if crosses(&p(a), &p(b), &p(c), &p(d)) {
                    crossing = Some([e, g]);
                    break;
                }
            }
        }
        Found { pair, crossing }
    }

    fn build<const D: usize>(
        &mut self,
        f: &Formation,
        positions: &[Vector<D>],
        closest2: f64,
        (pairs, edges): (bool, bool),
        first: bool,
    ) {
        self.builds += 1;
        let n = positions.len();
        if pairs {
            self.built = true;
            self.moved = 0.0;
            self.pairs.clear();
        }
        if edges {
            self.edges_built = true;
            self.edges_moved = 0.0;
            self.edge_pairs.clear();
        }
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
        self.scale = scale;
        if !scale.is_finite() || positions.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
            // The run stops at this instant (the edge pass sees it too, or
            // a recorder does); nothing near can be said.
            self.built = false;
            self.edges_built = false;
            self.pairs.clear();
            self.edge_pairs.clear();
            return;
        }
        let mean_edge = if ends.is_empty() {
            f64::NAN
        } else {
            ends.iter()
                .map(|&[a, b]| (positions[a as usize] - positions[b as usize]).norm())
                .sum::<f64>()
                / ends.len() as f64
        };
        // An upper bound on the closest approach.
        let mut c = closest2.sqrt();
        if !c.is_finite() {
            c = self.upper_bound(positions);
        }
        // The length scale of the formation: its mean edge length (a ring's
        // spacing), or the mean spacing over the bounding box when that is
        // smaller (edges across the formation) or there are no edges.
        let even = self.mean_spacing(positions);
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
        // Edge pairs: a skin of at least a quarter of the mean edge length
        // (pairs closer than twice that are checked at every instant), so
        // graphs of long edges, whose lists cost O(E²) to build, rebuild rarely.
        let edge_skin = if mean_edge.is_finite() {
            skin.max(0.25 * mean_edge)
        } else {
            skin
        };
        if pairs {
            self.skin = skin;
        }
        if edges {
            self.edge_skin = edge_skin;
        }
        if pairs && n >= 2 && c.is_finite() {
            let cut = c + 2.0 * skin;
            let cut2 = cut * cut;
            let pairs = &mut self.pairs;
            self.grid.pairs(&self.points, cut, usize::MAX, |i, j| {
                let (i, j) = (i.min(j), i.max(j));
                if (positions[i as usize] - positions[j as usize]).norm_squared() < cut2 && !linked(f, i, j) {
                    pairs.push([i, j]);
                }
            });
        }
        if edges && D >= 2 && ends.len() >= 2 {
            let skin = edge_skin;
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
            let h = longest + 2.0 * skin;
            let s = skin;
            let initial = &mut self.initial_crossings;
            let edge_pairs = &mut self.edge_pairs;
            let limit = CROSSING_BUDGET * (ends.len() + n);
            let complete = self.grid.pairs(&self.midpoints, h, limit, |e, g| {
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
                if first {
                    if intersect(&pa, &pb, &pc, &pd) {
                        initial.push(pack(e, g));
                        return;
                    }
                } else if initial.binary_search(&pack(e, g)).is_ok() {
                    return;
                }
                // Segments that do not meet stay apart while their ends
                // move less than half their distance (with room for rounding).
                // (Rounding of the distance is covered by the slack
                // `allow_motion` adds.)
                let dist = if intersect(&pa, &pb, &pc, &pd) {
                    0.0
                } else {
                    segment_distance(&pa, &pb, &pc, &pd)
                };
                if dist <= 2.0 * s {
                    edge_pairs.push((dist * (1.0 - 1e-9), [e, g]));
                }
            });
            if first {
                self.initial_crossings.sort_unstable();
            }
            if !complete {
                // Edges much longer than their spacing: Θ(E²) near pairs.
                self.crossings_off = true;
                self.edge_pairs.clear();
            }
            self.edge_pairs
                .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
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
    fn upper_bound<const D: usize>(&mut self, positions: &[Vector<D>]) -> f64 {
        if positions.len() < 2 {
            return f64::INFINITY;
        }
        let d0 = (positions[0] - positions[1]).norm();
        let mut h = self.mean_spacing(positions);
        if h.is_nan() || h <= 0.0 || !h.is_finite() {
            return d0;
        }
        for _ in 0..64 {
            let mut best = f64::INFINITY;
            let h2 = h * h;
            self.grid.pairs(&self.points, h, usize::MAX, |i, j| {
                let d2 = (positions[i as usize] - positions[j as usize]).norm_squared();
                if d2 <= h2 {
                    best = best.min(d2);
                }
            });
            if best.is_finite() {
                return best.sqrt();
            }
            h *= 2.0;
        }
        d0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(points: &[[f64; 2]], h: f64) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        for i in 0..points.len() {
            for j in i + 1..points.len() {
                if (points[i][0] - points[j][0]).abs() <= h && (points[i][1] - points[j][1]).abs() <= h {
                    v.push((i as u32, j as u32));
                }
            }
        }
        v
    }

    #[test]
    fn grid_finds_every_pair_within_the_cell_size_once() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let points: Vec<[f64; 2]> = (0..400).map(|_| [rnd() * 20.0 - 10.0, rnd() * 5.0]).collect();
        let mut g = Grid::default();
        for h in [0.05, 0.3, 1.0, 7.0, 100.0] {
            let mut found = Vec::new();
            assert!(g.pairs(&points, h, usize::MAX, |i, j| found.push((i.min(j), i.max(j)))));
            let mut sorted = found.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), found.len(), "a pair reported twice at h = {h}");
            for p in brute(&points, h) {
                assert!(sorted.binary_search(&p).is_ok(), "pair {p:?} missed at h = {h}");
            }
        }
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
