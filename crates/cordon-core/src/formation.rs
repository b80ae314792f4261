//! Formations: agents with standoff radii and an undirected graph whose
//! edges carry a desired distance and lower and upper bounds.
//!
//! A [`Formation`] is immutable once built and validated. Each agent's
//! neighbours are stored as a compressed adjacency list (CSR): the half-edges
//! of agent `k` are entries `offset(k)..offset(k + 1)` of the half-edge
//! arrays (`neighbours(k)`), so visiting every agent's neighbourhood costs
//! O(N + E). The offsets are packed (see `CsrOffsets`): about 2 B per
//! agent instead of 4.

use std::sync::Arc;
use thiserror::Error;

/// Desired distance and bounds of one edge (all in m), with
/// `0 < lower < desired < upper`.
///
/// The paper writes them `r_ij`, `underline r_ij` and `overline r_ij`; the
/// bounds may be asymmetric about the desired distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeBounds {
    /// Desired distance r (m).
    pub desired: f64,
    /// Lower bound r_lo (m), > 0.
    pub lower: f64,
    /// Upper bound r_hi (m).
    pub upper: f64,
}

impl EdgeBounds {
    /// Checks `0 < lower < desired < upper`, all finite.
    pub fn new(desired: f64, lower: f64, upper: f64) -> Result<Self, BoundsError> {
        if !(desired.is_finite() && lower.is_finite() && upper.is_finite()) {
            return Err(BoundsError::NonFinite);
        }
        if lower <= 0.0 {
            return Err(BoundsError::LowerNotPositive { lower });
        }
        if lower >= desired {
            return Err(BoundsError::LowerNotBelowDesired { lower, desired });
        }
        if desired >= upper {
            return Err(BoundsError::DesiredNotBelowUpper { desired, upper });
        }
        Ok(Self {
            desired,
            lower,
            upper,
        })
    }

    /// Least operating margin `min(r - r_lo, r_hi - r)` (m).
    pub fn margin(&self) -> f64 {
        (self.desired - self.lower).min(self.upper - self.desired)
    }

    /// Whether `lower < distance < upper` (the BLF's open domain).
    #[inline]
    pub fn contains(&self, distance: f64) -> bool {
        self.lower < distance && distance < self.upper
    }

    /// Signed distance to the nearest bound: positive inside, negative outside (m).
    #[inline]
    pub fn margin_at(&self, distance: f64) -> f64 {
        (distance - self.lower).min(self.upper - distance)
    }
}

/// Why a set of edge bounds is invalid.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum BoundsError {
    /// A bound or the desired distance is NaN or infinite.
    #[error("bounds must be finite numbers")]
    NonFinite,
    /// `lower <= 0`.
    #[error("lower = {lower} must be > 0")]
    LowerNotPositive {
        /// The offending lower bound (m).
        lower: f64,
    },
    /// `lower >= desired`.
    #[error("lower = {lower} must be < desired = {desired}")]
    LowerNotBelowDesired {
        /// Lower bound (m).
        lower: f64,
        /// Desired distance (m).
        desired: f64,
    },
    /// `desired >= upper`.
    #[error("desired = {desired} must be < upper = {upper}")]
    DesiredNotBelowUpper {
        /// Desired distance (m).
        desired: f64,
        /// Upper bound (m).
        upper: f64,
    },
}

/// One undirected edge between agents `a` and `b` (indices, `a != b`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// First agent index.
    pub a: usize,
    /// Second agent index.
    pub b: usize,
    /// Desired distance and bounds.
    pub bounds: EdgeBounds,
}

/// One direction of an edge as seen from the agent that owns it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HalfEdge {
    /// The neighbour's agent index.
    pub neighbour: u32,
    /// The index of the undirected edge in [`Formation::edges`].
    pub edge: u32,
}

/// The edges of a [`Formation`] in the order given, as [`Formation::edges`]
/// returns them: each [`Edge`] is rebuilt on the way out from the edge's
/// ends (`u32`) and its entry in the table of distinct bounds, so the
/// formation holds 12 B per edge for them instead of 40.
#[derive(Clone, Copy, Debug)]
pub struct Edges<'a> {
    endpoints: &'a [[u32; 2]],
    ids: &'a [u32],
    table: &'a [EdgeBounds],
}

impl<'a> Edges<'a> {
    /// Number of edges E.
    #[inline]
    pub fn len(&self) -> usize {
        self.endpoints.len()
    }

    /// Whether there are no edges.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.endpoints.is_empty()
    }

    /// Edge `e`, or `None` past the last.
    #[inline]
    pub fn get(&self, e: usize) -> Option<Edge> {
        let [a, b] = *self.endpoints.get(e)?;
        Some(Edge {
            a: a as usize,
            b: b as usize,
            bounds: self.table[self.ids[e] as usize],
        })
    }

    /// Edge `e`; panics past the last.
    #[inline]
    pub fn at(&self, e: usize) -> Edge {
        self.get(e)
            .unwrap_or_else(|| panic!("edge {e} out of range: the formation has {} edges", self.len()))
    }

    /// The edges one after another.
    #[inline]
    pub fn iter(&self) -> EdgeIter<'a> {
        EdgeIter {
            endpoints: self.endpoints.iter(),
            ids: self.ids.iter(),
            table: self.table,
        }
    }
}

impl<'a> IntoIterator for Edges<'a> {
    type Item = Edge;
    type IntoIter = EdgeIter<'a>;
    fn into_iter(self) -> EdgeIter<'a> {
        self.iter()
    }
}

/// Iterator over [`Edges`], in edge order.
#[derive(Clone, Debug)]
pub struct EdgeIter<'a> {
    endpoints: std::slice::Iter<'a, [u32; 2]>,
    ids: std::slice::Iter<'a, u32>,
    table: &'a [EdgeBounds],
}

impl EdgeIter<'_> {
    #[inline]
    fn edge(&self, [a, b]: [u32; 2], id: u32) -> Edge {
        Edge {
            a: a as usize,
            b: b as usize,
            bounds: self.table[id as usize],
        }
    }
}

impl Iterator for EdgeIter<'_> {
    type Item = Edge;
    #[inline]
    fn next(&mut self) -> Option<Edge> {
        let ends = *self.endpoints.next()?;
        let id = *self.ids.next()?;
        Some(self.edge(ends, id))
    }
    #[inline]
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.endpoints.size_hint()
    }
}

impl ExactSizeIterator for EdgeIter<'_> {}

impl DoubleEndedIterator for EdgeIter<'_> {
    #[inline]
    fn next_back(&mut self) -> Option<Edge> {
        let ends = *self.endpoints.next_back()?;
        let id = *self.ids.next_back()?;
        Some(self.edge(ends, id))
    }
}

/// The bit of a signed half-edge index ([`Formation::signed_half_edges`])
/// that says its owner is the edge's `b` end; the other 31 bits are the
/// edge's index.
pub const AT_B: u32 = 1 << 31;

/// The neighbours of a run of half-edges ([`Formation::neighbour_ids`],
/// [`Formation::neighbour_ids_from`]), in CSR order: each half-edge's
/// edge's other end. The formation keeps no array of them.
#[derive(Clone, Copy, Debug)]
pub struct NeighbourIds<'a> {
    signed: &'a [u32],
    ends: &'a [[u32; 2]],
}

impl<'a> NeighbourIds<'a> {
    /// How many half-edges.
    #[inline]
    pub fn len(&self) -> usize {
        self.signed.len()
    }

    /// Whether there are none.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.signed.is_empty()
    }

    /// The neighbour of half-edge `slot` of the run; panics past its end.
    #[inline]
    pub fn get(&self, slot: usize) -> u32 {
        neighbour_of(self.ends, self.signed[slot])
    }

    /// The half-edges `r` of the run (indices within it).
    #[inline]
    pub fn slice(&self, r: std::ops::Range<usize>) -> NeighbourIds<'a> {
        NeighbourIds {
            signed: &self.signed[r],
            ends: self.ends,
        }
    }

    /// The neighbours in order.
    #[inline]
    pub fn iter(&self) -> NeighbourIter<'a> {
        NeighbourIter {
            signed: self.signed.iter(),
            ends: self.ends,
        }
    }

    /// Whether agent `j` is among them.
    pub fn contains(&self, j: u32) -> bool {
        self.iter().any(|n| n == j)
    }

    /// The neighbours as a vector.
    pub fn to_vec(&self) -> Vec<u32> {
        self.iter().collect()
    }
}

impl<'a> IntoIterator for NeighbourIds<'a> {
    type Item = u32;
    type IntoIter = NeighbourIter<'a>;

    #[inline]
    fn into_iter(self) -> NeighbourIter<'a> {
        self.iter()
    }
}

/// The iterator of [`NeighbourIds`].
#[derive(Clone, Debug)]
pub struct NeighbourIter<'a> {
    signed: std::slice::Iter<'a, u32>,
    ends: &'a [[u32; 2]],
}

impl Iterator for NeighbourIter<'_> {
    type Item = u32;

    #[inline]
    fn next(&mut self) -> Option<u32> {
        self.signed.next().map(|&s| neighbour_of(self.ends, s))
    }

    #[inline]
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.signed.size_hint()
    }
}

impl ExactSizeIterator for NeighbourIter<'_> {}

impl DoubleEndedIterator for NeighbourIter<'_> {
    #[inline]
    fn next_back(&mut self) -> Option<u32> {
        self.signed.next_back().map(|&s| neighbour_of(self.ends, s))
    }
}

/// The bound ids of a run of half-edges ([`Formation::neighbour_bound_ids`],
/// [`Formation::half_edge_bound_ids`]): each half-edge's edge's entry of
/// [`Formation::edge_bound_ids`].
#[derive(Clone, Debug)]
pub struct BoundIds<'a> {
    edges: std::slice::Iter<'a, u32>,
    edge_bound: &'a [u32],
}

impl Iterator for BoundIds<'_> {
    type Item = u32;

    #[inline]
    fn next(&mut self) -> Option<u32> {
        self.edges.next().map(|&e| self.edge_bound[(e & !AT_B) as usize])
    }

    #[inline]
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.edges.size_hint()
    }
}

impl ExactSizeIterator for BoundIds<'_> {}

/// Half-edges in CSR order, as [`Formation::neighbours`] and
/// [`Formation::half_edges`] return them: each [`HalfEdge`] is rebuilt on
/// the way out from the signed edge indices and the edges' ends.
#[derive(Clone, Debug)]
pub struct HalfEdges<'a> {
    edge: std::slice::Iter<'a, u32>,
    ends: &'a [[u32; 2]],
}

/// The agent a half-edge with signed edge index `s` leads to: the other
/// end of its edge (its `a` end when [`AT_B`] is set, else its `b` end).
#[inline(always)]
fn neighbour_of(ends: &[[u32; 2]], s: u32) -> u32 {
    ends[(s & !AT_B) as usize][(s >> 31) as usize ^ 1]
}

impl Iterator for HalfEdges<'_> {
    type Item = HalfEdge;
    #[inline]
    fn next(&mut self) -> Option<HalfEdge> {
        let s = *self.edge.next()?;
        Some(HalfEdge {
            neighbour: neighbour_of(self.ends, s),
            edge: s & !AT_B,
        })
    }
    #[inline]
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.edge.size_hint()
    }
}

impl ExactSizeIterator for HalfEdges<'_> {}

impl DoubleEndedIterator for HalfEdges<'_> {
    #[inline]
    fn next_back(&mut self) -> Option<HalfEdge> {
        let s = *self.edge.next_back()?;
        Some(HalfEdge {
            neighbour: neighbour_of(self.ends, s),
            edge: s & !AT_B,
        })
    }
}

/// Why a formation is invalid. Indices refer to the order agents and edges
/// were given in.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum FormationError {
    /// There are no agents.
    #[error("a formation needs at least one agent")]
    NoAgents,
    /// A standoff radius is not a finite positive number.
    #[error("agent {agent}: standoff = {standoff} must be a finite number > 0")]
    BadStandoff {
        /// Agent index.
        agent: usize,
        /// The offending radius (m).
        standoff: f64,
    },
    /// An edge names an agent index that does not exist.
    #[error("edge {edge}: agent index {agent} does not exist (there are {agents} agents)")]
    UnknownAgent {
        /// Edge index.
        edge: usize,
        /// The bad agent index.
        agent: usize,
        /// Number of agents.
        agents: usize,
    },
    /// An edge joins an agent to itself.
    #[error("edge {edge}: joins agent {agent} to itself")]
    SelfLoop {
        /// Edge index.
        edge: usize,
        /// Agent index.
        agent: usize,
    },
    /// The same unordered pair appears twice.
    #[error("edge {edge}: repeats edge {first} (each pair at most once)")]
    DuplicateEdge {
        /// Edge index of the repeat.
        edge: usize,
        /// Edge index of the first occurrence.
        first: usize,
    },
    /// More agents or edges than the `u32` indices of the adjacency list
    /// hold (edges take 31 bits: the top bit of a half-edge's edge index
    /// says which end owns it).
    #[error("too many agents or edges (at most {} agents and {} edges)", u32::MAX, AT_B - 1)]
    TooLarge,
    /// The graph is so dense that its triangles would not fit in memory.
    #[error("the graph has more than {limit} triangles; it is too dense to check the cyclic order")]
    TooManyTriangles {
        /// The limit.
        limit: usize,
    },
}

/// Most triangles a formation may have (1.2 GB of indices).
pub const MAX_TRIANGLES: usize = 100_000_000;

/// Most agents in a group of [`CsrOffsets`]: `2^GROUP_SHIFT`.
const GROUP_SHIFT: u32 = 6;

/// CSR offsets (`o_0 = 0 ≤ o_1 ≤ … ≤ o_N`, half-edge indices) packed in
/// groups of `2^shift` consecutive entries: each group's first offset as
/// a `u32`, and each entry's difference from it as a `u16`, so `o_k =
/// first[k >> shift] + within[k]`. With groups of 64 that is 2 + 4/64 B
/// per agent instead of 4; `shift` is the largest, at most 6, whose groups
/// each span fewer than 2^16 half-edges (a group of one always does, as
/// its difference is 0).
#[derive(Clone, Debug, Default)]
pub(crate) struct CsrOffsets {
    shift: u32,
    first: Vec<u32>,
    within: Vec<u16>,
}

impl CsrOffsets {
    /// Packs `offsets` (non-decreasing, each below 2^32).
    pub(crate) fn new(offsets: &[usize]) -> Self {
        let fits = |shift: u32| {
            offsets
                .chunks(1 << shift)
                .all(|g| g[g.len() - 1] - g[0] <= usize::from(u16::MAX))
        };
        let shift = (0..=GROUP_SHIFT).rev().find(|&s| fits(s)).unwrap_or(0);
        let first = offsets.iter().step_by(1 << shift).map(|&o| o as u32).collect();
        let within = offsets
            .iter()
            .enumerate()
            .map(|(k, &o)| (o - offsets[(k >> shift) << shift]) as u16)
            .collect();
        Self { shift, first, within }
    }

    /// `o_k`.
    #[inline(always)]
    pub(crate) fn get(&self, k: usize) -> usize {
        self.first[k >> self.shift] as usize + usize::from(self.within[k])
    }

    /// How many offsets (N + 1 for N lists; 0 when empty).
    pub(crate) fn len(&self) -> usize {
        self.within.len()
    }

    /// Bytes held.
    pub(crate) fn bytes(&self) -> usize {
        self.first.capacity() * std::mem::size_of::<u32>()
            + self.within.capacity() * std::mem::size_of::<u16>()
    }
}

/// Agents (standoff radii) and their undirected, bounded-distance graph.
#[derive(Clone, Debug)]
pub struct Formation {
    standoff: Vec<f64>,
    /// CSR offsets, N + 1 of them (half-edges number at most 2^32 − 2).
    offsets: CsrOffsets,
    /// Edge index of each half-edge, agent after agent (CSR order), with
    /// [`AT_B`] set when the owner is the edge's `b` end.
    half_edge: Vec<u32>,
    /// Index into `bound_table` of each edge.
    /// (Shared with the metrics of the formation's runs.)
    edge_bound: Arc<Vec<u32>>,
    /// The distinct bounds of the formation.
    /// (Shared with the metrics of the formation's runs.)
    bound_table: Arc<Vec<EdgeBounds>>,
    /// Endpoints of each edge, compact.
    /// (Shared with the metrics of the formation's runs.)
    endpoints: Arc<Vec<[u32; 2]>>,
    triangles: Vec<[u32; 3]>,
    components: usize,
}

/// The distinct bounds of `edges` (exact bit patterns), in the order of
/// the first edge that has each, and each edge's entry among them.
///
/// Up to 2^16 edges one map finds them. Past that the edges are dealt by
/// a hash of their bounds into 64 shards whose maps (each small enough to
/// stay in cache) find each edge's first edge with the same bounds in
/// parallel; the entries are then numbered in edge order. Either way the
/// result is that of one map filled in edge order.
fn bound_ids(edges: &[Edge]) -> (Vec<EdgeBounds>, Vec<u32>) {
    use rayon::prelude::*;
    type Key = (u64, u64, u64);
    let key = |e: &Edge| -> Key {
        (
            e.bounds.desired.to_bits(),
            e.bounds.lower.to_bits(),
            e.bounds.upper.to_bits(),
        )
    };
    let m = edges.len();
    // first[e]: the first edge with e's bounds (e itself for that one).
    let mut first: Vec<u32> = (0..m as u32).collect();
    if m < 1 << 16 {
        let mut seen = rustc_hash::FxHashMap::default();
        for (e, x) in edges.iter().enumerate() {
            first[e] = *seen.entry(key(x)).or_insert(e as u32);
        }
    } else {
        const SHARD_BITS: u32 = 6;
        // A mix of its own, not the maps' hash: the maps see keys whose
        // shard bits agree, so those bits must not be theirs.
        let shard = |k: Key| {
            let h = (k.0 ^ k.1.rotate_left(21) ^ k.2.rotate_left(42)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            (h >> (64 - SHARD_BITS)) as usize
        };
        let of: Vec<u8> = edges.par_iter().map(|e| shard(key(e)) as u8).collect();
        let mut lists: Vec<Vec<u32>> = (0..1 << SHARD_BITS)
            .map(|_| Vec::with_capacity(m >> SHARD_BITS))
            .collect();
        for (e, &s) in of.iter().enumerate() {
            lists[s as usize].push(e as u32);
        }
        drop(of);
        let repeats: Vec<Vec<(u32, u32)>> = lists
            .par_iter()
            .map(|list| {
                let mut seen =
                    rustc_hash::FxHashMap::with_capacity_and_hasher(list.len(), Default::default());
                let mut out = Vec::new();
                for &e in list {
                    let f = *seen.entry(key(&edges[e as usize])).or_insert(e);
                    if f != e {
                        out.push((e, f));
                    }
                }
                out
            })
            .collect();
        drop(lists);
        for (e, f) in repeats.into_iter().flatten() {
            first[e as usize] = f;
        }
    }
    let mut table = Vec::new();
    let mut entry = vec![0u32; m];
    for (e, x) in edges.iter().enumerate() {
        if first[e] as usize == e {
            entry[e] = table.len() as u32;
            table.push(x.bounds);
        }
    }
    let ids = first.par_iter().map(|&f| entry[f as usize]).collect();
    (table, ids)
}

/// Bytes of a run's state by what they grow with (see `BENCHMARKS.md` for
/// what each byte is).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Footprint {
    /// Arrays with an entry per agent.
    pub agents: usize,
    /// Arrays with an entry per edge or per half-edge, and the tables of
    /// distinct bounds and of triangles (at most one entry per edge for
    /// the first, and for the second one per edge in a ring).
    pub edges: usize,
    /// The rest: scratch sized by the chunks of agents and the largest degree.
    pub other: usize,
}

impl Footprint {
    /// All of it (B).
    pub fn total(&self) -> usize {
        self.agents + self.edges + self.other
    }
}

impl std::ops::Add for Footprint {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            agents: self.agents + o.agents,
            edges: self.edges + o.edges,
            other: self.other + o.other,
        }
    }
}

impl Formation {
    /// Builds and validates a formation from standoff radii `R_k` (m) and
    /// edges. Cost O(N + E) plus the triangle enumeration, O(E^1.5).
    pub fn new(standoff: Vec<f64>, edges: Vec<Edge>) -> Result<Self, FormationError> {
        let n = standoff.len();
        if n == 0 {
            return Err(FormationError::NoAgents);
        }
        if n > u32::MAX as usize || edges.len() >= AT_B as usize {
            return Err(FormationError::TooLarge);
        }
        for (agent, &r) in standoff.iter().enumerate() {
            if !(r.is_finite() && r > 0.0) {
                return Err(FormationError::BadStandoff { agent, standoff: r });
            }
        }
        let mut degree = vec![0usize; n];
        for (i, e) in edges.iter().enumerate() {
            for agent in [e.a, e.b] {
                if agent >= n {
                    return Err(FormationError::UnknownAgent {
                        edge: i,
                        agent,
                        agents: n,
                    });
                }
            }
            if e.a == e.b {
                return Err(FormationError::SelfLoop { edge: i, agent: e.a });
            }
            degree[e.a] += 1;
            degree[e.b] += 1;
        }
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        for d in &degree {
            offsets.push(offsets.last().unwrap() + d);
        }
        let mut fill = offsets[..n].to_vec();
        let mut half_edges = vec![
            HalfEdge {
                neighbour: 0,
                edge: 0
            };
            2 * edges.len()
        ];
        for (i, e) in edges.iter().enumerate() {
            half_edges[fill[e.a]] = HalfEdge {
                neighbour: e.b as u32,
                edge: i as u32,
            };
            fill[e.a] += 1;
            half_edges[fill[e.b]] = HalfEdge {
                neighbour: e.a as u32,
                edge: i as u32,
            };
            fill[e.b] += 1;
        }
        // Sort each neighbourhood by neighbour index: duplicate detection and
        // triangle enumeration by merging.
        for k in 0..n {
            half_edges[offsets[k]..offsets[k + 1]].sort_unstable_by_key(|h| (h.neighbour, h.edge));
            for w in half_edges[offsets[k]..offsets[k + 1]].windows(2) {
                if w[0].neighbour == w[1].neighbour {
                    let (first, edge) = (w[0].edge.min(w[1].edge), w[0].edge.max(w[1].edge));
                    return Err(FormationError::DuplicateEdge {
                        edge: edge as usize,
                        first: first as usize,
                    });
                }
            }
        }
        // Deduplicate bounds (exact bit patterns): generated formations share a
        // handful, so the step loop reads a small table that stays in cache.
        let (bound_table, edge_bound) = bound_ids(&edges);
        let half_edge = (0..n)
            .flat_map(|k| {
                let edges = &edges;
                half_edges[offsets[k]..offsets[k + 1]]
                    .iter()
                    .map(move |h| h.edge | if edges[h.edge as usize].b == k { AT_B } else { 0 })
            })
            .collect();
        drop(half_edges);
        let endpoints = Arc::new(edges.iter().map(|e| [e.a as u32, e.b as u32]).collect());
        drop(edges);
        let mut f = Self {
            standoff,
            offsets: CsrOffsets::new(&offsets),
            half_edge,
            edge_bound: Arc::new(edge_bound),
            bound_table: Arc::new(bound_table),
            endpoints,
            triangles: Vec::new(),
            components: 0,
        };
        f.triangles = f
            .find_triangles()
            .ok_or(FormationError::TooManyTriangles { limit: MAX_TRIANGLES })?;
        f.components = f.count_components();
        Ok(f)
    }

    /// Number of agents N.
    pub fn len(&self) -> usize {
        self.standoff.len()
    }

    /// Always false: a formation has at least one agent.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Standoff radii R_k (m).
    pub fn standoffs(&self) -> &[f64] {
        &self.standoff
    }

    /// The edges in the order given, each rebuilt from its ends and its
    /// entry in [`Self::bound_table`] (the formation keeps no other copy).
    #[inline]
    pub fn edges(&self) -> Edges<'_> {
        Edges {
            endpoints: &self.endpoints,
            ids: &self.edge_bound,
            table: &self.bound_table,
        }
    }

    /// Edge `e` as given; panics past the last edge.
    #[inline]
    pub fn edge(&self, e: usize) -> Edge {
        self.edges().at(e)
    }

    /// Agent `k`'s half-edges, sorted by neighbour index.
    #[inline]
    pub fn neighbours(&self, k: usize) -> HalfEdges<'_> {
        let r = self.span(k, k + 1);
        HalfEdges {
            edge: self.half_edge[r].iter(),
            ends: &self.endpoints,
        }
    }

    /// Every half-edge's edge index, agent after agent (CSR order), with
    /// [`AT_B`] set when the agent is the edge's `b` end, where the edge's
    /// term `φ(x_a - x_b)` enters with a minus sign.
    #[inline]
    pub fn signed_half_edges(&self) -> &[u32] {
        &self.half_edge
    }

    /// Agent `k`'s neighbour indices, aligned with [`Self::neighbours`]
    /// (each half-edge's edge's other end, read through its signed edge
    /// index).
    #[inline]
    pub fn neighbour_ids(&self, k: usize) -> NeighbourIds<'_> {
        self.neighbour_ids_from(k, k + 1)
    }

    /// The neighbours of agents `a..b` (`a <= b <= len`), one list after another.
    #[inline]
    pub fn neighbour_ids_from(&self, a: usize, b: usize) -> NeighbourIds<'_> {
        NeighbourIds {
            signed: &self.half_edge[self.span(a, b)],
            ends: &self.endpoints,
        }
    }

    /// Indices into [`Self::bound_table`] of agent `k`'s half-edges,
    /// aligned with [`Self::neighbours`]: each its edge's
    /// ([`Self::edge_bound_ids`]), read through the half-edge's edge index.
    #[inline]
    pub fn neighbour_bound_ids(&self, k: usize) -> BoundIds<'_> {
        self.neighbour_bound_ids_from(k, k + 1)
    }

    /// The bound ids of agents `a..b`'s half-edges (`a <= b <= len`), one
    /// list after another.
    #[inline]
    pub fn neighbour_bound_ids_from(&self, a: usize, b: usize) -> BoundIds<'_> {
        BoundIds {
            edges: self.half_edge[self.span(a, b)].iter(),
            edge_bound: &self.edge_bound,
        }
    }

    /// Indices into [`Self::bound_table`] of every half-edge, agent after
    /// agent (CSR order), as [`Self::neighbour_bound_ids`].
    #[inline]
    pub fn half_edge_bound_ids(&self) -> BoundIds<'_> {
        BoundIds {
            edges: self.half_edge.iter(),
            edge_bound: &self.edge_bound,
        }
    }

    /// The distinct edge bounds of the formation, in the order of the first
    /// edge that has each.
    #[inline]
    pub fn bound_table(&self) -> &[EdgeBounds] {
        &self.bound_table
    }

    /// The same formation with its bound table regrouped: edge `e` reads
    /// entry `group[e]`, and edges of one group must have had the same
    /// bounds (see [`crate::reshape`]). O(E).
    pub(crate) fn with_bound_groups(mut self, group: &[u32]) -> Self {
        let n = group.iter().map(|&g| g as usize + 1).max().unwrap_or(0);
        let mut table = vec![
            EdgeBounds {
                desired: f64::NAN,
                lower: f64::NAN,
                upper: f64::NAN
            };
            n
        ];
        for (e, &g) in group.iter().enumerate() {
            let bounds = self.bound_table[self.edge_bound[e] as usize];
            debug_assert!(table[g as usize].desired.is_nan() || table[g as usize] == bounds);
            table[g as usize] = bounds;
        }
        self.edge_bound = Arc::new(group.to_vec());
        self.bound_table = Arc::new(table);
        self
    }

    /// Index into [`Self::bound_table`] of every edge.
    #[inline]
    pub fn edge_bound_ids(&self) -> &[u32] {
        &self.edge_bound
    }

    /// [`Self::edge_bound_ids`] and [`Self::bound_table`] as shared
    /// handles (a run's metrics read them without a copy of their own).
    pub(crate) fn shared_bounds(&self) -> (Arc<Vec<u32>>, Arc<Vec<EdgeBounds>>) {
        (Arc::clone(&self.edge_bound), Arc::clone(&self.bound_table))
    }

    /// Endpoints of every edge, in edge order.
    #[inline]
    pub fn endpoints(&self) -> &[[u32; 2]] {
        &self.endpoints
    }

    /// [`Self::endpoints`] as a shared handle.
    pub(crate) fn shared_endpoints(&self) -> Arc<Vec<[u32; 2]>> {
        Arc::clone(&self.endpoints)
    }

    /// Bytes of memory held (agents, edges, adjacency, triangles).
    pub fn memory_bytes(&self) -> usize {
        self.footprint().total()
    }

    /// [`Self::memory_bytes`] by what it grows with: per agent its standoff
    /// and CSR offset; per edge its ends as `u32`, its bound id, and its
    /// two half-edges (each its signed edge index, which gives its
    /// neighbour and its bound id through the edge); the distinct bounds;
    /// the triangles.
    pub fn footprint(&self) -> Footprint {
        use std::mem::size_of;
        Footprint {
            agents: self.standoff.len() * size_of::<f64>() + self.offsets.bytes(),
            edges: self.endpoints.len() * (size_of::<[u32; 2]>() + size_of::<u32>())
                + self.half_edge.len() * size_of::<u32>()
                + self.bound_table.len() * size_of::<EdgeBounds>()
                + self.triangles.len() * size_of::<[u32; 3]>(),
            other: 0,
        }
    }

    /// Agent `k`'s number of neighbours.
    #[inline]
    pub fn degree(&self, k: usize) -> usize {
        self.offset(k + 1) - self.offset(k)
    }

    /// The largest number of neighbours of any agent (0 without agents).
    pub fn max_degree(&self) -> usize {
        (0..self.len()).map(|k| self.degree(k)).max().unwrap_or(0)
    }

    /// The half-edges of agents `a..b` (`a <= b <= len`), as a range of
    /// indices into the half-edge arrays.
    #[inline(always)]
    pub fn span(&self, a: usize, b: usize) -> std::ops::Range<usize> {
        self.offsets.get(a)..self.offsets.get(b)
    }

    /// The first half-edge of agent `k` (`k <= len`; `len` gives 2E).
    #[inline(always)]
    pub fn offset(&self, k: usize) -> usize {
        self.offsets.get(k)
    }

    /// All half-edges, 2E entries, grouped by owning agent.
    pub fn half_edges(&self) -> HalfEdges<'_> {
        HalfEdges {
            edge: self.half_edge.iter(),
            ends: &self.endpoints,
        }
    }

    /// Every triangle of the graph (three agents pairwise joined), as agent
    /// indices `i < j < k`.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Number of connected components of the graph (1 when connected).
    pub fn components(&self) -> usize {
        self.components
    }

    /// Whether the graph is connected, as Theorem 1 assumes.
    pub fn is_connected(&self) -> bool {
        self.components == 1
    }

    /// The least operating margin over all edges, `min_(i,j) min(r - r_lo,
    /// r_hi - r)` (m); `None` without edges.
    pub fn least_margin(&self) -> Option<f64> {
        self.edges()
            .iter()
            .map(|e| e.bounds.margin())
            .min_by(|a, b| a.total_cmp(b))
    }

    /// Every triangle, in the order of its least agent, then the others;
    /// `None` past [`MAX_TRIANGLES`]. Blocks of agents are searched in
    /// parallel and joined in order.
    fn find_triangles(&self) -> Option<Vec<[u32; 3]>> {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicUsize, Ordering};
        const BLOCK: usize = 1 << 14;
        // Triangles of the blocks done so far: a block stops once its own
        // and theirs pass the limit, so no more than one limit's worth per
        // thread is ever held.
        let found = AtomicUsize::new(0);
        let blocks: Vec<Option<Vec<[u32; 3]>>> = (0..self.len().div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let t = self.triangles_from(b * BLOCK..((b + 1) * BLOCK).min(self.len()), &found);
                if let Some(t) = &t {
                    found.fetch_add(t.len(), Ordering::Relaxed);
                }
                t
            })
            .collect();
        let mut total = 0usize;
        for b in &blocks {
            total += b.as_ref()?.len();
            if total > MAX_TRIANGLES {
                return None;
            }
        }
        let mut out = Vec::with_capacity(total);
        for b in blocks {
            out.extend(b.expect("every block was checked"));
        }
        Some(out)
    }

    /// The triangles whose least agent is in `agents`, in order; `None`
    /// once they and the `found` elsewhere pass [`MAX_TRIANGLES`].
    fn triangles_from(
        &self,
        agents: std::ops::Range<usize>,
        found: &std::sync::atomic::AtomicUsize,
    ) -> Option<Vec<[u32; 3]>> {
        let mut out = Vec::new();
        for i in agents {
            let ni = self.neighbour_ids(i);
            for j in ni.iter().filter(|&j| j as usize > i) {
                let j = j as usize;
                let nj = self.neighbour_ids(j);
                // Merge the two sorted lists for common neighbours k > j.
                let (mut p, mut q) = (0, 0);
                while p < ni.len() && q < nj.len() {
                    let (a, b) = (ni.get(p), nj.get(q));
                    if a < b {
                        p += 1;
                    } else if b < a {
                        q += 1;
                    } else {
                        if a as usize > j {
                            if out.len() + found.load(std::sync::atomic::Ordering::Relaxed) >= MAX_TRIANGLES {
                                return None;
                            }
                            out.push([i as u32, j as u32, a]);
                        }
                        p += 1;
                        q += 1;
                    }
                }
            }
        }
        Some(out)
    }

    fn count_components(&self) -> usize {
        let n = self.len();
        let mut seen = vec![false; n];
        let mut stack = Vec::new();
        let mut count = 0;
        for s in 0..n {
            if seen[s] {
                continue;
            }
            count += 1;
            seen[s] = true;
            stack.push(s);
            while let Some(k) = stack.pop() {
                for j in self.neighbour_ids(k) {
                    let j = j as usize;
                    if !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn b(d: f64) -> EdgeBounds {
        EdgeBounds::new(d, d * 0.9, d * 1.1).unwrap()
    }

    fn e(a: usize, bb: usize) -> Edge {
        Edge {
            a,
            b: bb,
            bounds: b(1.0),
        }
    }

    /// The packed offsets give back every offset, in groups of 64 when
    /// they fit in 16 bits and in smaller groups when one agent holds more
    /// half-edges than that.
    #[test]
    fn packed_offsets_give_back_every_offset() {
        use proptest::prelude::*;
        use proptest::test_runner::TestRunner;
        let mut runner = TestRunner::default();
        let degrees = proptest::collection::vec(prop_oneof![8 => 0usize..12, 1 => 0usize..70_000], 0..300);
        runner
            .run(&degrees, |degrees| {
                let mut offsets = vec![0usize];
                for d in &degrees {
                    offsets.push(offsets.last().unwrap() + d);
                }
                let packed = CsrOffsets::new(&offsets);
                for (k, &o) in offsets.iter().enumerate() {
                    prop_assert_eq!(packed.get(k), o);
                }
                let groups_fit = offsets.chunks(64).all(|g| g[g.len() - 1] - g[0] <= 65_535);
                prop_assert_eq!(packed.shift == GROUP_SHIFT, groups_fit);
                Ok(())
            })
            .unwrap();
        // A ring's agents: 2 + 4/64 B each (and the end's entry).
        let ring: Vec<usize> = (0..=1_000).map(|k| 4 * k).collect();
        let packed = CsrOffsets::new(&ring);
        assert_eq!(packed.shift, GROUP_SHIFT);
        assert_eq!(packed.bytes(), 1_001 * 2 + 1_001usize.div_ceil(64) * 4);
    }

    #[test]
    fn bounds_reject_each_broken_ordering() {
        assert!(matches!(
            EdgeBounds::new(2.0, 0.0, 3.0),
            Err(BoundsError::LowerNotPositive { .. })
        ));
        assert!(matches!(
            EdgeBounds::new(2.0, 2.0, 3.0),
            Err(BoundsError::LowerNotBelowDesired { .. })
        ));
        assert!(matches!(
            EdgeBounds::new(3.0, 2.0, 3.0),
            Err(BoundsError::DesiredNotBelowUpper { .. })
        ));
        assert!(matches!(
            EdgeBounds::new(f64::NAN, 2.0, 3.0),
            Err(BoundsError::NonFinite)
        ));
        let ok = EdgeBounds::new(2.0, 1.8, 2.3).unwrap();
        assert!((ok.margin() - 0.2).abs() < 1e-12);
    }

    /// The bound table is each distinct bounds once, in the order of its
    /// first edge, and every edge reads its own bounds: the result of one
    /// map filled in edge order, on the one-map path and the sharded one
    /// (past 2^16 edges), with repeats near and far apart.
    #[test]
    fn bounds_are_shared_in_first_edge_order_on_both_paths() {
        for (n, kinds) in [(500, 37), (200_000, 70_000), (200_000, 3)] {
            let mut rng = 0x1234_5678_u64;
            let mut next = || {
                rng = rng
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (rng >> 33) as usize
            };
            let bounds = |i: usize| EdgeBounds::new(1.0 + i as f64 * 1e-7, 0.5, 3.0).unwrap();
            let edges: Vec<Edge> = (0..n)
                .map(|i| Edge {
                    a: i,
                    b: i + 1,
                    bounds: bounds(next() % kinds),
                })
                .collect();
            let mut seen = std::collections::HashMap::new();
            let mut table = Vec::new();
            let expected: Vec<u32> = edges
                .iter()
                .map(|e| {
                    let k = (
                        e.bounds.desired.to_bits(),
                        e.bounds.lower.to_bits(),
                        e.bounds.upper.to_bits(),
                    );
                    *seen.entry(k).or_insert_with(|| {
                        table.push(e.bounds);
                        table.len() as u32 - 1
                    })
                })
                .collect();
            let f = Formation::new(vec![1.0; n + 1], edges).unwrap();
            assert_eq!(f.edge_bound_ids(), &expected[..], "{n} edges");
            assert_eq!(f.bound_table(), &table[..], "{n} edges");
            for (e, &id) in f.edges().iter().zip(f.edge_bound_ids()) {
                assert_eq!(f.bound_table()[id as usize], e.bounds);
            }
        }
    }

    /// The formation keeps no copy of the edges as given, yet hands them
    /// back as given: ends, bounds and order, forwards, backwards and one
    /// by one, and each agent's half-edges name its own edges.
    #[test]
    fn edges_and_half_edges_come_back_as_given() {
        let b = |d: f64| EdgeBounds::new(d, 0.5 * d, 2.0 * d).unwrap();
        let given = vec![
            Edge {
                a: 3,
                b: 0,
                bounds: b(1.0),
            },
            Edge {
                a: 1,
                b: 2,
                bounds: b(2.5),
            },
            Edge {
                a: 0,
                b: 2,
                bounds: b(1.0),
            },
            Edge {
                a: 4,
                b: 1,
                bounds: b(3.0),
            },
            Edge {
                a: 2,
                b: 4,
                bounds: b(2.5),
            },
        ];
        let f = Formation::new(vec![1.0; 5], given.clone()).unwrap();
        assert_eq!(f.bound_table().len(), 3);
        assert_eq!(f.edges().len(), given.len());
        assert_eq!(f.edges().iter().collect::<Vec<_>>(), given);
        assert_eq!(
            f.edges().iter().rev().collect::<Vec<_>>(),
            given.iter().rev().copied().collect::<Vec<_>>()
        );
        for (i, e) in given.iter().enumerate() {
            assert_eq!(f.edge(i), *e);
            assert_eq!(f.edges().get(i), Some(*e));
        }
        assert_eq!(f.edges().get(given.len()), None);
        assert_eq!(f.half_edges().len(), 2 * given.len());
        for k in 0..f.len() {
            let halves: Vec<HalfEdge> = f.neighbours(k).collect();
            assert_eq!(
                halves.iter().map(|h| h.neighbour).collect::<Vec<_>>(),
                f.neighbour_ids(k).to_vec()
            );
            // Sorted by neighbour index, each once, and each the other end
            // of its own edge as given.
            let ids = f.neighbour_ids(k).to_vec();
            assert!(ids.windows(2).all(|w| w[0] < w[1]), "agent {k}: {ids:?}");
            for (slot, h) in halves.iter().enumerate() {
                let e = given[h.edge as usize];
                let other = if e.a == k { e.b } else { e.a };
                assert_eq!(f.neighbour_ids(k).get(slot) as usize, other, "agent {k}: {h:?}");
            }
            for h in &halves {
                let e = given[h.edge as usize];
                let ends = [e.a, e.b];
                assert!(
                    ends.contains(&k) && ends.contains(&(h.neighbour as usize)),
                    "agent {k}: {h:?}"
                );
            }
            let degree = given.iter().filter(|e| e.a == k || e.b == k).count();
            assert_eq!(halves.len(), degree, "agent {k}");
            let signed = &f.signed_half_edges()[f.span(k, k + 1)];
            for (h, &s) in halves.iter().zip(signed) {
                assert_eq!(s & !AT_B, h.edge);
                assert_eq!(s & AT_B != 0, given[h.edge as usize].b == k, "agent {k}: {h:?}");
            }
            // Each half-edge's bounds, through its bound id, are its edge's.
            let ids: Vec<u32> = f.neighbour_bound_ids(k).collect();
            assert_eq!(ids.len(), halves.len());
            for (h, &b) in halves.iter().zip(&ids) {
                assert_eq!(
                    f.bound_table()[b as usize],
                    given[h.edge as usize].bounds,
                    "agent {k}: {h:?}"
                );
            }
            assert_eq!(
                &f.half_edge_bound_ids().collect::<Vec<_>>()[f.span(k, k + 1)],
                &ids[..]
            );
        }
    }

    /// A ring of 40,000 agents (three blocks of the parallel search), each
    /// linked to the next two: its triangles are the runs of three, each
    /// once, in lexicographic order.
    #[test]
    fn triangles_of_a_large_ring_come_once_each_in_order() {
        let n = 40_000;
        let edges: Vec<Edge> = (0..n)
            .flat_map(|i| [e(i, (i + 1) % n), e(i, (i + 2) % n)])
            .collect();
        let f = Formation::new(vec![1.0; n], edges).unwrap();
        let mut expected: Vec<[u32; 3]> = (0..n)
            .map(|i| {
                let mut t = [i, (i + 1) % n, (i + 2) % n].map(|k| k as u32);
                t.sort_unstable();
                t
            })
            .collect();
        expected.sort_unstable();
        assert_eq!(f.triangles(), &expected[..]);
    }

    #[test]
    fn csr_lists_each_edge_from_both_ends() {
        let f = Formation::new(vec![1.0; 4], vec![e(0, 1), e(1, 2), e(2, 0), e(2, 3)]).unwrap();
        assert_eq!(f.half_edges().len(), 8);
        let n2: Vec<u32> = f.neighbours(2).map(|h| h.neighbour).collect();
        assert_eq!(n2, vec![0, 1, 3]);
        assert_eq!(f.neighbours(3).next().unwrap().edge, 3);
        assert_eq!(f.triangles(), &[[0, 1, 2]]);
        // All four edges share one bound: the table has one entry.
        assert_eq!(f.bound_table().len(), 1);
        assert_eq!(f.neighbour_ids(2).to_vec(), [0, 1, 3]);
        assert!(f.neighbour_bound_ids(2).all(|b| b == 0));
        assert_eq!(f.endpoints()[3], [2, 3]);
        assert!(f.is_connected());
    }

    #[test]
    fn formation_rejects_self_loops_duplicates_and_unknown_agents() {
        assert_eq!(
            Formation::new(vec![1.0; 2], vec![e(0, 0)]).unwrap_err(),
            FormationError::SelfLoop { edge: 0, agent: 0 }
        );
        assert_eq!(
            Formation::new(vec![1.0; 3], vec![e(0, 1), e(1, 2), e(1, 0)]).unwrap_err(),
            FormationError::DuplicateEdge { edge: 2, first: 0 }
        );
        assert!(matches!(
            Formation::new(vec![1.0; 2], vec![e(0, 2)]).unwrap_err(),
            FormationError::UnknownAgent { agent: 2, .. }
        ));
        assert!(matches!(
            Formation::new(vec![1.0, -1.0], vec![]).unwrap_err(),
            FormationError::BadStandoff { agent: 1, .. }
        ));
        assert_eq!(
            Formation::new(vec![], vec![]).unwrap_err(),
            FormationError::NoAgents
        );
    }

    #[test]
    fn disconnected_graph_is_allowed_and_counted() {
        let f = Formation::new(vec![1.0; 4], vec![e(0, 1), e(2, 3)]).unwrap();
        assert_eq!(f.components(), 2);
        assert!(!f.is_connected());
        assert!(f.triangles().is_empty());
    }

    #[test]
    fn complete_graph_on_four_agents_has_four_triangles() {
        let f = Formation::new(
            vec![1.0; 4],
            vec![e(0, 1), e(0, 2), e(0, 3), e(1, 2), e(1, 3), e(2, 3)],
        )
        .unwrap();
        assert_eq!(f.triangles().len(), 4);
    }
}
