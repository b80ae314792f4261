//! Edge-once evaluation of a [`Pairwise`] law for exact measurements.
//!
//! With exact measurements agent `a` of edge `(a, b)` measures
//! `x_ab = x_a - x_b` and agent `b` measures `x_ba = -x_ab`, exactly. The
//! edge term is odd, `φ(-x) = -φ(x)` bit for bit, so each edge's term can be
//! computed once and read by both ends:
//!
//! ```text
//! edge pass:   t_e = φ(x_a - x_b)                                 every edge e = (a, b)
//! agent pass:  f_k = Σ_{h in CSR(k)} ±t_{e(h)}   (+ at the a end, - at the b end)
//!              u_k = sat(v_T - (K_T (|x_kT|² - R_k²) x_kT + K f_k))
//! ```
//!
//! `f_k` is summed in the order of agent k's own neighbour list, the order
//! the law sums its observation in, so every command has the same bits as
//! [`crate::law::Law::command`] on the agent's own observation (tested). The
//! barrier's division, the costly part, is done once per edge instead of
//! once per half-edge, in lanes of [`LANES`] edges with explicit SIMD
//! (`wide::f64x8`: one AVX-512 instruction, or two AVX2 ones). Built
//! without the `fma` target feature, the barrier is evaluated one edge at a
//! time instead, since the vector fused multiply-add would then round twice.
//!
//! When the edge list is in at most [`MAX_SEGMENTS`] segments by tile of
//! [`LOCAL_AGENTS`] agents (see [`LocalTiles`]: generated formations,
//! edge lists sorted by their first agent, a ring written offset by
//! offset), the two passes are one, tile by tile, and no array of terms
//! is kept:
//!
//! ```text
//! per tile j:  t_e = φ(x_a - x_b) into the tile's buffer     every edge e the tile owns (a in j)
//!              f_k = Σ_{h in CSR(k)} ±t_{e(h)}                every agent k of the tile, reading
//!                    the buffer, or recomputing t_e for an edge owned by another tile
//!              u_k = sat(...)
//! then:        every agent advances under u_k for dt          (other tiles read x until all are done)
//! ```
//!
//! A recomputed term goes through the same operations as the lanes' (the
//! lanes fuse multiply-adds exactly where [`EdgeTerm::scale`] does), so the
//! commands have the same bits either way (tested, with tiles whose edges
//! mostly reach into other tiles).
//!
//! Memory: one term vector per edge (8·D B) unless the tiles keep their
//! own (then 4 B per tile and segment), a signed edge index per
//! half-edge (4 B) and one [`EdgeConstants`] (40 B) per distinct bounds.
//! When the distinct bounds are many (a table past [`STREAM_TABLE_BYTES`]
//! with more than one entry per [`STREAM_EDGES_PER_ENTRY`] edges, as in a
//! formation whose edges each carry their own bounds), each edge also
//! keeps its squared bounds `(r_lo², r_hi², r²)` in edge order (24 B), and
//! the edge pass reads them as a stream and derives the clamp window from
//! them instead of looking each edge's bounds up in the table: the same
//! bits, without a cache miss per edge.

use crate::formation::Formation;
use crate::geometry::Vector;
use crate::law::{combine, EdgeConstants, EdgeTerm, Pairwise};
use crate::metrics::{edge_update, nearest_edge, EdgeAcc, EdgesFound, Fresh, Ledger, Records};
use crate::proximity::Nearest;

/// Whether the edge pass reads `formation`'s bounds as a per-edge stream
/// (see [`STREAM_TABLE_BYTES`]) rather than through its table.
pub fn streams_bounds(formation: &Formation) -> bool {
    let entries = formation.bound_table().len();
    entries * std::mem::size_of::<EdgeConstants>() > STREAM_TABLE_BYTES
        && entries * STREAM_EDGES_PER_ENTRY > formation.edges().len()
}

/// The squared bounds `(r_lo², r_hi², r²)` (m²) of `formation`'s
/// bound-table entries `ids`, in their order: the stream
/// [`streams_bounds`] speaks of.
pub(crate) fn bound_squares(
    formation: &Formation,
    ids: impl IntoIterator<Item = u32>,
) -> Vec<(f64, f64, f64)> {
    let table = formation.bound_table();
    ids.into_iter()
        .map(|id| crate::lyapunov::squares(&table[id as usize]))
        .collect()
}

/// Edges per vector block of the edge pass.
pub const LANES: usize = 8;
// The vector code uses `wide::f64x8`; tiles hold whole lanes.
const _: () = assert!(LANES == 8 && TILE % LANES == 0);
/// Marks a half-edge whose owner is the edge's `b` end.
use crate::formation::AT_B as SIGN;
/// Bound tables larger than this (B) are read as a per-edge stream when
/// they also have more than one entry per [`STREAM_EDGES_PER_ENTRY`] edges.
pub const STREAM_TABLE_BYTES: usize = 1 << 20;
/// See [`STREAM_TABLE_BYTES`].
pub const STREAM_EDGES_PER_ENTRY: usize = 8;

/// A pairwise law's form with its [`EdgeConstants`] per bound-table entry
/// (40 B per distinct bounds).
#[derive(Clone, Debug)]
pub(crate) struct PairwiseTable {
    pub form: Pairwise,
    pub constants: Vec<EdgeConstants>,
}

impl PairwiseTable {
    /// Bytes this table holds.
    pub(crate) fn memory_bytes(&self) -> usize {
        Self::planned_bytes(self.constants.len())
    }

    /// Bytes the table of a formation with `bounds` distinct bounds holds.
    pub(crate) fn planned_bytes(bounds: usize) -> usize {
        bounds * std::mem::size_of::<EdgeConstants>()
    }

    pub(crate) fn new(formation: &Formation, form: Pairwise) -> Self {
        let mut table = Self::empty(form);
        table.ensure(formation);
        table
    }

    /// The law's form without constants yet: for a run whose edge pass
    /// reads every edge's bounds as a stream, until a path that looks
    /// them up needs them ([`Self::ensure`]).
    pub(crate) fn empty(form: Pairwise) -> Self {
        Self {
            form,
            constants: Vec::new(),
        }
    }

    /// Fills the constants of `formation`'s table of bounds if they are
    /// not there yet. O(distinct bounds) the first time, O(1) after.
    #[inline]
    pub(crate) fn ensure(&mut self, formation: &Formation) {
        if !self.has_constants(formation) {
            let term = self.form.term;
            self.constants = formation
                .bound_table()
                .iter()
                .map(|b| term.constants(b))
                .collect();
        }
    }

    /// Whether the constants of `formation`'s table are there (see
    /// [`Self::empty`]).
    pub(crate) fn has_constants(&self, formation: &Formation) -> bool {
        self.constants.len() == formation.bound_table().len()
    }
}

/// Agents per tile of the fused pass (see [`LocalTiles`]): four tiles of
/// [`TILE`], so that each array the pass reads in several places (one per
/// segment) is read in runs of a few kB.
pub const LOCAL_AGENTS: usize = 4 * TILE;

/// Edges a tile of [`LOCAL_AGENTS`] agents may own for the fused pass to
/// keep their terms in its own buffer (see [`LocalTiles`]).
pub const LOCAL_EDGES: usize = 8192;

/// Segments of the edge list a formation may have for the fused pass to
/// keep its terms tile by tile (see [`LocalTiles`]).
pub const MAX_SEGMENTS: usize = 4;

/// The edges each tile of [`LOCAL_AGENTS`] agents owns (those whose `a`
/// end is in it), when the edge list is at most [`MAX_SEGMENTS`]
/// consecutive segments in each of which the tile of the `a` end,
/// `ends[e][0] / LOCAL_AGENTS`, never decreases, and no tile owns more
/// than [`LOCAL_EDGES`] edges.
///
/// Generated formations are one segment (each agent's links follow it), so
/// is any edge list sorted by its first column, and a ring written offset
/// by offset (every `(k, k + 1)`, then every `(k, k + 2)`) is one segment
/// per offset. Such a formation keeps no array of edge terms: the fused
/// pass computes each tile's own edges, segment by segment, into a buffer
/// of [`LOCAL_EDGES`] terms, then its agents' sums from it, and recomputes
/// (with the same bits) the terms of edges that reach into the tile from
/// another one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LocalTiles {
    /// Segments (1 to [`MAX_SEGMENTS`]).
    pub segments: usize,
    /// Tiles.
    pub tiles: usize,
    /// Edges the fullest tile owns (at most [`LOCAL_EDGES`]).
    pub most: usize,
    /// Per segment `s`, per tile `j` and one past the last, the first edge
    /// of that segment the tile owns: `starts[s * (tiles + 1) + j]`.
    starts: Vec<u32>,
}

impl LocalTiles {
    /// The tiles of `formation`, or `None` if its edges are not in
    /// segments as above.
    pub fn of(formation: &Formation) -> Option<Self> {
        let tiles = formation.len().div_ceil(LOCAL_AGENTS);
        let ends = formation.endpoints();
        let mut starts: Vec<u32> = Vec::with_capacity(tiles + 1);
        let mut segments = 1;
        // Where the current segment's starts begin; it has them for tiles
        // 0..starts.len() - seg.
        let mut seg = 0;
        starts.push(0);
        for (e, &[a, _]) in ends.iter().enumerate() {
            let tile = a as usize / LOCAL_AGENTS;
            if tile + 1 < starts.len() - seg {
                // A new segment: this one ends at e.
                while starts.len() - seg <= tiles {
                    starts.push(e as u32);
                }
                segments += 1;
                if segments > MAX_SEGMENTS {
                    return None;
                }
                seg = starts.len();
                starts.push(e as u32);
            }
            while starts.len() - seg <= tile {
                starts.push(e as u32);
            }
        }
        while starts.len() - seg <= tiles {
            starts.push(ends.len() as u32);
        }
        let mut t = Self {
            segments,
            tiles,
            most: 0,
            starts,
        };
        t.most = (0..tiles)
            .map(|j| (0..segments).map(|s| t.range(s, j).len()).sum::<usize>())
            .max()
            .unwrap_or(0);
        (t.most <= LOCAL_EDGES).then_some(t)
    }

    /// The edges of segment `s` that tile `j` owns.
    #[inline(always)]
    pub fn range(&self, s: usize, j: usize) -> std::ops::Range<usize> {
        self.start(s, j)..self.start(s, j + 1)
    }

    /// The first edge of segment `s` that tile `j` owns, or the segment's
    /// end for `j` the number of tiles.
    #[inline(always)]
    pub fn start(&self, s: usize, j: usize) -> usize {
        self.starts[s * (self.tiles + 1) + j] as usize
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.starts.len() * std::mem::size_of::<u32>()
    }
}

/// The edge-once state of one run: the edge terms (the agent pass sums
/// them through the formation's signed half-edge indices; the law and its
/// constants come from a [`PairwiseTable`]), or for a formation whose
/// edges are in segments by tile ([`LocalTiles`]) the edges each tile
/// owns.
#[derive(Clone, Debug)]
pub(crate) struct EdgeOnce<const D: usize> {
    /// Per edge: `φ(x_a - x_b)`; empty when the tiles keep their own.
    terms: Vec<Vector<D>>,
    /// Per edge, when the bounds stream: `(r_lo², r_hi², r²)` (m²); else empty.
    squares: Vec<(f64, f64, f64)>,
    /// The edges each tile owns when the tiles keep their own terms.
    tiles: Option<LocalTiles>,
}

impl<const D: usize> EdgeOnce<D> {
    /// The state for `formation`; `None` if the formation has more edges
    /// than a signed index can address.
    pub(crate) fn new(formation: &Formation) -> Option<Self> {
        if !Self::fits(formation) {
            return None;
        }
        let squares = if streams_bounds(formation) {
            bound_squares(formation, formation.edge_bound_ids().iter().copied())
        } else {
            Vec::new()
        };
        let tiles = LocalTiles::of(formation);
        let terms = match tiles {
            Some(_) => Vec::new(),
            None => vec![Vector::zeros(); formation.edges().len()],
        };
        Some(Self {
            terms,
            squares,
            tiles,
        })
    }

    /// The edges each tile owns when the tiles keep their own terms
    /// ([`LocalTiles`]).
    pub(crate) fn tiles(&self) -> Option<&LocalTiles> {
        self.tiles.as_ref()
    }

    /// Whether the edge pass reads the bounds as a stream.
    pub(crate) fn streams(&self) -> bool {
        !self.squares.is_empty()
    }

    /// Whether a signed index addresses every edge of `formation`.
    pub(crate) fn fits(formation: &Formation) -> bool {
        formation.edges().len() < SIGN as usize
    }

    /// Bytes this state holds.
    pub(crate) fn memory_bytes(&self) -> usize {
        let tiles = self.tiles.as_ref().map_or(0, LocalTiles::bytes);
        Self::bytes(self.terms.len(), self.squares.len(), tiles)
    }

    /// Bytes the state of `formation` holds, without building it (one
    /// O(E) look at whether its edges are in segments by tile).
    pub(crate) fn planned_bytes(formation: &Formation) -> usize {
        let e = formation.edges().len();
        let streamed = if streams_bounds(formation) { e } else { 0 };
        match LocalTiles::of(formation) {
            Some(tiles) => Self::bytes(0, streamed, tiles.bytes()),
            None => Self::bytes(e, streamed, 0),
        }
    }

    fn bytes(terms: usize, streamed: usize, tiles: usize) -> usize {
        terms * std::mem::size_of::<Vector<D>>() + streamed * std::mem::size_of::<(f64, f64, f64)>() + tiles
    }

    /// The per-edge squared bounds when they stream (else empty).
    pub(crate) fn squares(&self) -> &[(f64, f64, f64)] {
        &self.squares
    }

    /// The terms, for the edge pass to fill, and the per-edge squared
    /// bounds when they stream (else empty).
    pub(crate) fn terms_and_squares_mut(&mut self) -> (&mut [Vector<D>], &[(f64, f64, f64)]) {
        (&mut self.terms, &self.squares)
    }

    /// Agent k's unsaturated command from the filled terms, its position
    /// `p` and the target state (m, m/s).
    #[inline(always)]
    pub(crate) fn command(
        &self,
        pw: &PairwiseTable,
        formation: &Formation,
        k: usize,
        p: Vector<D>,
        xt: Vector<D>,
        vt: Vector<D>,
    ) -> Vector<D> {
        let mut f = Vector::<D>::zeros();
        for &h in &formation.signed_half_edges()[formation.span(k, k + 1)] {
            let t = self.terms[(h & !SIGN) as usize];
            if h & SIGN == 0 {
                f += t;
            } else {
                f -= t;
            }
        }
        combine(
            &(p - xt),
            formation.standoffs()[k],
            &vt,
            &f,
            pw.form.target_gain,
            pw.form.formation_gain,
        )
    }
}

/// The metrics an edge pass over every edge updates with the squared
/// distances it computes.
pub(crate) struct Observed<'a> {
    pub acc: &'a mut [EdgeAcc],
    pub ledger: &'a mut Ledger,
    pub at: PassAt,
}

/// The instant an observed edge pass is at.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PassAt {
    /// Time (s) and the interval since the previous instant (s).
    pub t: f64,
    pub dt: f64,
    /// The running closest approach before this instant (m²).
    pub closest2: f64,
}

impl PassAt {
    /// The observer of edges `lo..hi`, whose statistics are `acc` and
    /// whose records are `ledger`'s.
    pub(crate) fn observer<'a>(
        self,
        acc: &'a mut [EdgeAcc],
        ledger: &'a Ledger,
        lo: usize,
        hi: usize,
    ) -> EdgeObserver<'a> {
        EdgeObserver {
            acc,
            records: ledger.records(lo as u32, hi as u32),
            t: self.t,
            dt: self.dt,
            base: lo as u32,
            near: Nearest::above(self.closest2),
        }
    }
}

/// What an edge pass over some edges updates: their statistics and their
/// violation records.
pub(crate) struct EdgeObserver<'a> {
    pub acc: &'a mut [EdgeAcc],
    pub records: Records<'a>,
    /// Time (s) and the interval since the previous instant (s).
    pub t: f64,
    pub dt: f64,
    /// Index of the first edge of these slices.
    pub base: u32,
    /// The nearest edge so far below the running closest approach.
    pub near: Nearest,
}

/// Where the edge pass finds the constants of the `i`-th edge of a block.
pub(crate) trait ConstantsAt {
    fn at(&self, i: usize) -> EdgeConstants;
}

/// Through the bound table: `constants[ids[i]]`.
pub(crate) struct ByTable<'a> {
    pub constants: &'a [EdgeConstants],
    pub ids: &'a [u32],
}

impl ConstantsAt for ByTable<'_> {
    #[inline(always)]
    fn at(&self, i: usize) -> EdgeConstants {
        self.constants[self.ids[i] as usize]
    }
}

/// From each edge's own squared bounds, in edge order.
pub(crate) struct ByStream<'a> {
    pub term: EdgeTerm,
    pub squares: &'a [(f64, f64, f64)],
}

impl ConstantsAt for ByStream<'_> {
    #[inline(always)]
    fn at(&self, i: usize) -> EdgeConstants {
        self.term.constants_of_squares(self.squares[i])
    }
}

/// Fills `out[i] = φ(x_a - x_b)` for the edges `ends[i]` with constants
/// `constants.at(i)`, and updates `observer`'s edge metrics with the same
/// squared distances; returns whether they were all finite.
///
/// The edges go in tiles of [`TILE`]: one loop gathers offsets, squared
/// distances and constants into contiguous arrays, one computes `g` over
/// them in vector lanes, one writes the terms. (Vector loads of values just
/// stored one by one would stall on store forwarding.)
#[inline(always)]
pub(crate) fn edge_terms<const D: usize, K: ConstantsAt>(
    term: EdgeTerm,
    constants: &K,
    ends: &[[u32; 2]],
    positions: &[Vector<D>],
    out: &mut [Vector<D>],
    observer: Option<EdgeObserver<'_>>,
) -> EdgesFound {
    // Small formations take small tiles: a tile's arrays are initialised
    // once per call.
    if out.len() >= TILE {
        tiled::<D, TILE, K>(term, constants, ends, positions, out, observer)
    } else {
        tiled::<D, LANES, K>(term, constants, ends, positions, out, observer)
    }
}

#[inline(always)]
fn tiled<const D: usize, const T: usize, K: ConstantsAt>(
    term: EdgeTerm,
    constants: &K,
    ends: &[[u32; 2]],
    positions: &[Vector<D>],
    out: &mut [Vector<D>],
    mut observer: Option<EdgeObserver<'_>>,
) -> EdgesFound {
    let mut finite = true;
    let mut v = [Vector::<D>::zeros(); T];
    let mut tile = Tile::<T>::new();
    let n = out.len().min(ends.len());
    let mut start = 0;
    while start < n {
        let m = T.min(n - start);
        let (ends, out) = (&ends[start..start + m], &mut out[start..start + m]);
        for (i, &[a, b]) in ends.iter().enumerate() {
            let x = positions[a as usize] - positions[b as usize];
            let s = x.norm_squared();
            let k = constants.at(start + i);
            if let Some(ob) = observer.as_mut() {
                let e = start + i;
                let g = ob.base + e as u32;
                finite &= edge_update(&mut ob.acc[e], &mut ob.records, g, s, k.lo2, k.hi2, ob.t, ob.dt);
                nearest_edge(&mut ob.near, s, g);
            }
            v[i] = x;
            tile.set(i, s, &k);
        }
        scale_tile(term, &mut tile, m);
        for ((o, x), g) in out.iter_mut().zip(&v).zip(&tile.s) {
            *o = x * *g;
        }
        start += m;
    }
    match observer {
        Some(ob) => (finite, ob.near, ob.records.fresh()),
        None => (finite, Nearest::above(f64::INFINITY), Fresh::NONE),
    }
}

/// Edges (or agents) per tile of a vectorised pass.
pub const TILE: usize = 256;

/// A tile's (`T` a multiple of [`LANES`]) squared distances (replaced by `g`) and constants (m²).
pub(crate) struct Tile<const T: usize> {
    pub(crate) s: [f64; T],
    lo2: [f64; T],
    hi2: [f64; T],
    r2: [f64; T],
    s_min: [f64; T],
    s_max: [f64; T],
}

impl<const T: usize> Tile<T> {
    #[inline(always)]
    pub(crate) fn new() -> Self {
        // Finite starting values: the lanes past a short tile's end compute
        // from these or from the previous tile's, and nobody reads them.
        Self {
            s: [1.0; T],
            lo2: [0.0; T],
            hi2: [2.0; T],
            r2: [1.0; T],
            s_min: [0.5; T],
            s_max: [1.5; T],
        }
    }

    #[inline(always)]
    pub(crate) fn set(&mut self, i: usize, s: f64, k: &EdgeConstants) {
        self.s[i] = s;
        self.lo2[i] = k.lo2;
        self.hi2[i] = k.hi2;
        self.r2[i] = k.r2;
        self.s_min[i] = k.s_min;
        self.s_max[i] = k.s_max;
    }
}

/// `g(s)` of `term` ([`EdgeTerm::scale`]) over the first `m` entries of
/// the tile, in place, with the same bits.
#[inline(always)]
pub(crate) fn scale_tile<const T: usize>(term: EdgeTerm, t: &mut Tile<T>, m: usize) {
    match term {
        EdgeTerm::Barrier { .. } => barrier_tile(t, m),
        EdgeTerm::Quadratic => {
            for i in 0..m {
                t.s[i] -= t.r2[i];
            }
        }
    }
}

/// [`crate::law::barrier_scale_clamped`] over the first `m` entries of the
/// tile, [`LANES`] at a time: the same operations in the same order (fused
/// multiply-adds where the scalar code fuses), so the same bits.
#[cfg(target_feature = "fma")]
#[inline(always)]
fn barrier_tile<const T: usize>(t: &mut Tile<T>, m: usize) {
    use wide::f64x8;
    let lane = |a: &[f64; T], i: usize| f64x8::new(a[i..i + LANES].try_into().expect("8 lanes"));
    for i in (0..m.div_ceil(LANES) * LANES).step_by(LANES) {
        let s = lane(&t.s, i);
        let (lo2, hi2, r2) = (lane(&t.lo2, i), lane(&t.hi2, i), lane(&t.r2, i));
        let (s_min, s_max) = (lane(&t.s_min, i), lane(&t.s_max, i));
        // wide's max/min ignore a NaN operand as f64::max/min do, so a NaN
        // `s` clamps to `s_min` here as in the scalar code.
        let s = s.max(s_min).min(s_max);
        let b = (hi2 - s) * (s - lo2);
        let a = s - r2;
        let c = f64x8::splat(-2.0).mul_add(s, hi2 + lo2);
        let g = a * (-a).mul_add(c, f64x8::splat(2.0) * b) / (b * b);
        t.s[i..i + LANES].copy_from_slice(&g.to_array());
    }
}

/// Without hardware fused multiply-add, one at a time.
#[cfg(not(target_feature = "fma"))]
#[inline(always)]
fn barrier_tile<const T: usize>(t: &mut Tile<T>, m: usize) {
    for i in 0..m {
        t.s[i] = crate::law::barrier_scale_clamped(
            t.s[i],
            &EdgeConstants {
                lo2: t.lo2[i],
                hi2: t.hi2[i],
                r2: t.r2[i],
                s_min: t.s_min[i],
                s_max: t.s_max[i],
            },
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::{Edge, EdgeBounds};
    use proptest::prelude::*;

    fn formation(n: usize, pairs: &[(usize, usize)]) -> Formation {
        let bounds = EdgeBounds::new(1.0, 0.5, 2.0).unwrap();
        let edges = pairs.iter().map(|&(a, b)| Edge { a, b, bounds }).collect();
        Formation::new(vec![1.0; n], edges).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// An edge list cut into `cuts` runs, each sorted by its `a` end,
        /// is at most that many segments (fewer where two runs join up in
        /// order), and every edge is owned, once, by its `a` end's tile in
        /// its segment; a tile owning more than LOCAL_EDGES, or more than
        /// MAX_SEGMENTS segments, gives none.
        #[test]
        fn every_edge_is_owned_by_its_a_ends_tile(
            n in 3usize..6000, cuts in 1usize..7, seed in any::<u64>()
        ) {
            use rand::{RngExt, SeedableRng};
            let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
            let mut pairs = Vec::new();
            let mut seen = std::collections::HashSet::new();
            for _ in 0..cuts {
                let mut run: Vec<(usize, usize)> = (0..rng.random_range(0..2 * n))
                    .map(|_| {
                        let a = rng.random_range(0..n);
                        (a, (a + rng.random_range(1..n)) % n)
                    })
                    .collect();
                run.sort_by_key(|p| p.0);
                pairs.extend(run.into_iter().filter(|&(a, b)| seen.insert((a.min(b), a.max(b)))));
            }
            let f = formation(n, &pairs);
            let tiles = n.div_ceil(LOCAL_AGENTS);
            let most = (0..tiles)
                .map(|j| pairs.iter().filter(|p| p.0 / LOCAL_AGENTS == j).count())
                .max()
                .unwrap_or(0);
            let descents = pairs.windows(2).filter(|w| w[1].0 / LOCAL_AGENTS < w[0].0 / LOCAL_AGENTS).count();
            match LocalTiles::of(&f) {
                Some(t) => {
                    prop_assert_eq!(t.segments, descents + 1);
                    prop_assert!(t.segments <= cuts.min(MAX_SEGMENTS));
                    prop_assert!(most <= LOCAL_EDGES);
                    prop_assert_eq!(t.most, most);
                    let mut owner = vec![usize::MAX; pairs.len()];
                    for s in 0..t.segments {
                        for j in 0..tiles {
                            for e in t.range(s, j) {
                                prop_assert_eq!(owner[e], usize::MAX, "edge {} owned twice", e);
                                owner[e] = j;
                            }
                        }
                    }
                    for (e, p) in pairs.iter().enumerate() {
                        prop_assert_eq!(owner[e], p.0 / LOCAL_AGENTS, "edge {}", e);
                    }
                }
                None => {
                    prop_assert!(descents + 1 > MAX_SEGMENTS || most > LOCAL_EDGES);
                }
            }
        }
    }

    /// A ring written offset by offset is one segment per offset.
    #[test]
    fn a_ring_written_offset_by_offset_is_a_segment_per_offset() {
        let n = 5000;
        let pairs: Vec<_> = (1..=3)
            .flat_map(|o| (0..n).map(move |k| (k, (k + o) % n)))
            .collect();
        let t = LocalTiles::of(&formation(n, &pairs)).unwrap();
        assert_eq!((t.segments, t.tiles), (3, 5));
        const L: usize = LOCAL_AGENTS;
        assert_eq!(t.range(1, 1), n + L..n + 2 * L);
        assert_eq!(t.range(2, 4), 2 * n + 4 * L..3 * n);
        assert_eq!(t.bytes(), 3 * 6 * 4);
    }
}
