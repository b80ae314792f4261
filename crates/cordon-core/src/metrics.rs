//! Metrics computed while a run goes: they see each evaluated instant and
//! never feed back into the loop.
//!
//! Per-edge statistics are updated at every instant; W is taken at the
//! instants where it was evaluated (the first, the last and every recorded
//! one). Large formations are processed in parallel chunks whose results do
//! not depend on the chunking, so metrics are bit-identical for any thread
//! count.
//!
//! Each edge's least and largest squared distance are kept for every
//! edge (16 B); its time outside its bounds and first exit only from the
//! first instant it is found at or beyond one, in a list of records by
//! edge ([`VIOLATION_RECORD_BYTES`] each), so a run whose edges keep their
//! bounds holds none.

use rayon::prelude::*;

use std::sync::Arc;

use crate::formation::{EdgeBounds, Footprint, Formation};
use crate::geometry::{orientation_sign, signed_area2, Vector};
use crate::proximity::{Found, Nearest, Proximity};
pub(crate) use crate::violations::{Fresh, Ledger, Records};

/// Formations with at least this many edges (or agents) update their
/// metrics in parallel.
pub const PARALLEL_MIN: usize = 8192;
const CHUNK: usize = 2048;

/// Bytes of the record an edge gets the first time it is found at or
/// beyond a bound (its index, time outside and first exit), on top of the
/// stepping state [`Metrics::planned_footprint`] counts.
pub const VIOLATION_RECORD_BYTES: usize = crate::violations::RECORD_BYTES;

/// One evaluated instant of a run, as metrics and recorders see it.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a, const D: usize> {
    /// Time (s).
    pub t: f64,
    /// True agent positions (m).
    pub positions: &'a [Vector<D>],
    /// Saturated commands in force from `t` on (m/s); at the last instant,
    /// the command the law gives there (not applied).
    pub commands: &'a [Vector<D>],
    /// True target position (m).
    pub target_position: Vector<D>,
    /// True target velocity (m/s).
    pub target_velocity: Vector<D>,
    /// True distance of every edge, in edge order (m): read it through
    /// [`Frame::edge_distance`] and [`Frame::edge_distances`].
    pub edge_distances: EdgeDistances<'a>,
    /// True distance of every agent to the target (m): read it through
    /// [`Frame::target_distance`] and [`Frame::target_distances`]; given
    /// ones are valid when `full`.
    pub target_distances: TargetDistances<'a>,
    /// W of the law that runs, from true states; `None` if undefined (or
    /// not evaluated: see `full`).
    pub lyapunov: Option<f64>,
    /// Whether given `target_distances` and `lyapunov` were evaluated at
    /// this instant (always true for the instants handed to recorders).
    pub full: bool,
    /// Whether `commands` are applied after this instant (false at the end).
    pub applied: bool,
    /// What the agents measured at this instant when their measurements are
    /// noisy and a recorder asked for them ([`crate::sim::Recorder::wants_measurements`]);
    /// `None` otherwise (exact measurements are the true values).
    pub measured: Option<Measured<'a>>,
}

/// A frame's true edge distances (m).
///
/// The simulator keeps no array of them: it names the edges' ends and a
/// reader computes `|p_a − p_b|` from the frame's positions, with the
/// operations the step loop uses, so the same bits as a given array of
/// them. A model whose distances are not those of the frame's positions
/// (the vehicle model's are in 3D, its frames' positions in the plane)
/// gives them.
#[derive(Clone, Copy, Debug)]
pub enum EdgeDistances<'a> {
    /// One per edge, in edge order (m).
    Given(&'a [f64]),
    /// Each edge's ends (agent indices, in edge order): its distance is
    /// that of the frame's positions there.
    OfEnds(&'a [[u32; 2]]),
}

/// A frame's true distances of the agents to the target (m): given, or
/// `|p_k − x_T|` of the frame's positions and target position, computed
/// when read (see [`EdgeDistances`]).
#[derive(Clone, Copy, Debug)]
pub enum TargetDistances<'a> {
    /// One per agent (m).
    Given(&'a [f64]),
    /// Those of the frame's positions and target position.
    OfPositions,
}

impl<const D: usize> Frame<'_, D> {
    /// The number of edges whose distance the frame carries.
    pub fn edge_count(&self) -> usize {
        match self.edge_distances {
            EdgeDistances::Given(d) => d.len(),
            EdgeDistances::OfEnds(e) => e.len(),
        }
    }

    /// Edge `e`'s true distance (m). Panics if `e` is not an edge of the
    /// frame.
    #[inline]
    pub fn edge_distance(&self, e: usize) -> f64 {
        match self.edge_distances {
            EdgeDistances::Given(d) => d[e],
            EdgeDistances::OfEnds(ends) => {
                let [a, b] = ends[e];
                (self.positions[a as usize] - self.positions[b as usize]).norm()
            }
        }
    }

    /// Every edge's true distance, in edge order (m).
    pub fn edge_distances(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        (0..self.edge_count()).map(|e| self.edge_distance(e))
    }

    /// Agent `k`'s true distance to the target (m). Panics if `k` is not
    /// an agent of the frame.
    #[inline]
    pub fn target_distance(&self, k: usize) -> f64 {
        match self.target_distances {
            TargetDistances::Given(d) => d[k],
            TargetDistances::OfPositions => (self.positions[k] - self.target_position).norm(),
        }
    }

    /// Every agent's true distance to the target (m).
    pub fn target_distances(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        (0..self.positions.len()).map(|k| self.target_distance(k))
    }
}

/// The distances the agents measured at one instant, the values their laws
/// used: `|measured offset|` (m), noise included.
#[derive(Clone, Copy, Debug)]
pub struct Measured<'a> {
    /// Agent k's measured distance to the target, per agent (m).
    pub target_distances: &'a [f64],
    /// Agent k's measured distance to each neighbour, in the order of
    /// [`Formation::neighbour_ids`], all agents concatenated
    /// ([`Formation::offset`] indexes it) (m).
    pub neighbour_distances: &'a [f64],
}

/// Per-edge results.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeStats {
    /// Smallest true distance seen (m).
    pub min: f64,
    /// Largest true distance seen (m).
    pub max: f64,
    /// True distance at the end (m).
    pub final_distance: f64,
    /// Time spent with the distance at or beyond a bound (s): each evaluated
    /// instant found outside contributes the interval since the previous one.
    pub time_outside: f64,
    /// First time the edge was found at or beyond a bound (s).
    pub first_violation: Option<f64>,
    /// Smallest signed margin to the nearer bound (m); negative when violated.
    pub min_margin: f64,
    /// `min <= lower` or `max >= upper`.
    pub violated: bool,
}

/// What the step loop reads and writes per edge every instant: the
/// smallest and largest squared distance, 16 bytes. Squares need no root
/// per step, and `sqrt(min d²) = min d` exactly since the rounded root is
/// monotonic. `time_outside` and `first_violation` compare d² with the
/// squared bounds, which can differ from comparing d with the bounds only
/// when d is within an ulp of a bound.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EdgeAcc {
    min2: f64,
    max2: f64,
}

/// Per-agent results.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentStats {
    /// Largest applied command norm (m/s).
    pub max_command_norm: f64,
    /// Final distance to the target minus the standoff R_k (m).
    pub final_standoff_error: f64,
    /// Final position (m), first three axes.
    pub final_position: [f64; 3],
}

/// What one instant's passes update, borrowed from [`Metrics`].
pub(crate) struct Parts<'a> {
    /// Time since the previous instant (s).
    pub dt: f64,
    /// The first instant: triangle orientations become the references.
    pub first: bool,
    /// Whether triangles still need checking.
    pub watching: bool,
    /// (r_lo², r_hi²) per bound-table entry.
    pub bound2: &'a [[f64; 2]],
    pub edges: &'a mut [EdgeAcc],
    pub ledger: &'a mut Ledger,
    pub signs: &'a mut [i8],
    pub max_command2: &'a mut [f64],
    /// Running closest approach of two agents before this instant (m²).
    pub closest2: f64,
    /// Running closest approach to the target before this instant (m²).
    pub target2: f64,
    pub proximity: &'a mut Proximity,
}

/// What one instant's passes found, for [`Metrics::conclude`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Passes {
    pub edges_finite: bool,
    pub commands_finite: bool,
    /// The nearest edge below the running closest approach (`a` its index).
    pub edge: Nearest,
    /// The first triangle whose orientation changed.
    pub triangle: Option<u32>,
    /// The proximity pass's findings.
    pub found: Found,
    /// The agent nearest the target below the running minimum (`a` it).
    pub target: Nearest,
    /// Largest |u|² applied from this instant on (m²/s²).
    pub step_max_command2: f64,
}

/// The closest approach of two agents over a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// The two agents (indices, the smaller first).
    pub agents: [usize; 2],
    /// Their distance (m).
    pub distance: f64,
    /// The first instant they were that close (s).
    pub time: f64,
}

/// The closest approach of an agent to the target over a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestToTarget {
    /// The agent (index).
    pub agent: usize,
    /// Its distance to the target (m).
    pub distance: f64,
    /// The first instant it was that close (s).
    pub time: f64,
}

/// How the cyclic order changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OrderChangeKind {
    /// A graph triangle's orientation differed from its reference.
    Triangle,
    /// Two edges sharing no agent, which did not meet at the start, crossed.
    Crossing,
}

/// The first change of the cyclic order.
#[derive(Clone, Debug, PartialEq)]
pub struct OrderChange {
    /// Time (s).
    pub time: f64,
    /// A flipped triangle or two crossing edges.
    pub kind: OrderChangeKind,
    /// The triangle's three agents, or the two edges' four (first edge's
    /// ends, then the second's), as indices.
    pub agents: Vec<usize>,
}

/// Accumulates the run's metrics.
#[derive(Clone, Debug)]
pub struct Metrics {
    edges: Vec<EdgeAcc>,
    /// Time outside and first exit of the edges that have been outside.
    ledger: Ledger,
    /// The formation's table of distinct bounds, shared with it until
    /// moving bounds ([`Self::track_bounds`]) give the metrics their own.
    bound_table: Arc<Vec<EdgeBounds>>,
    /// (r_lo², r_hi²) of each entry of `bound_table`.
    bound2: Vec<[f64; 2]>,
    /// The formation's bound id of each edge (shared with it).
    bound_ids: Arc<Vec<u32>>,
    /// The formation's edge ends (shared with it), for the final distances.
    ends: Arc<Vec<[u32; 2]>>,
    max_command2: Vec<f64>,
    /// What the last instant leaves, allocated there (empty before it).
    last: Last,
    triangle_sign: Vec<i8>,
    order_changed_at: Option<f64>,
    order_change: Option<(OrderChangeKind, [u32; 4])>,
    proximity: Proximity,
    /// Running closest approach (agents) and its time (s).
    closest: Nearest,
    closest_t: f64,
    /// Running closest approach to the target (`a` the agent) and its time.
    target: Nearest,
    target_t: f64,
    last_max_command2: f64,
    non_finite_at: Option<f64>,
    lyapunov_initial: Option<f64>,
    lyapunov_final: Option<f64>,
    lyapunov_max_increase: f64,
    last_lyapunov: Option<f64>,
    last_t: Option<f64>,
    instants: usize,
    /// With moving bounds ([`Self::track_bounds`]): each edge's least
    /// margin against the bounds in force at each instant (m).
    moving_margins: Option<Vec<f64>>,
    /// The time `bound_table` holds with moving bounds (s).
    bounds_at: Option<f64>,
}

/// What the last instant of a run leaves: its positions, from which each
/// edge's final distance is taken when asked for, and each agent's
/// standoff error. Allocated at that instant, so the stepping state holds
/// none of it.
#[derive(Clone, Debug)]
struct Last {
    /// Positions, `dim` coordinates per agent (m).
    positions: Vec<f64>,
    dim: usize,
    /// The distance of two agents' positions, `dim` coordinates each: the
    /// norm of the difference of the step loop's vectors, so the same bits
    /// as the distance the run saw.
    distance: fn(&[f64], &[f64]) -> f64,
    /// Distance to the target minus the standoff R_k, per agent (m).
    standoff_errors: Vec<f64>,
}

/// The norm of the difference of two `D`-vectors given as slices.
fn distance_of<const D: usize>(a: &[f64], b: &[f64]) -> f64 {
    (Vector::<D>::from_column_slice(a) - Vector::<D>::from_column_slice(b)).norm()
}

impl Last {
    fn empty() -> Self {
        Self {
            positions: Vec::new(),
            dim: 0,
            distance: |_, _| f64::NAN,
            standoff_errors: Vec::new(),
        }
    }

    /// Agent `k`'s position, or `None` before the last instant.
    fn position(&self, k: usize) -> Option<&[f64]> {
        self.positions.get(k * self.dim..(k + 1) * self.dim)
    }

    fn bytes(&self) -> usize {
        (self.positions.capacity() + self.standoff_errors.capacity()) * std::mem::size_of::<f64>()
    }
}

/// One edge's squared bounds `(r_lo², r_hi², r²)` (m²).
pub(crate) type Squares = (f64, f64, f64);

/// What the edge pass reads at one instant.
#[derive(Clone, Copy)]
struct EdgeInputs<'a, const D: usize> {
    /// Endpoints of every edge.
    ends: &'a [[u32; 2]],
    /// Bound-table index of every edge.
    ids: &'a [u32],
    /// (r_lo², r_hi²) per bound-table entry.
    table2: &'a [[f64; 2]],
    /// Or, when not empty, every edge's squared bounds in edge order (the
    /// simulator's stream), read instead of `table2`.
    stream: &'a [Squares],
    /// True positions (m).
    positions: &'a [Vector<D>],
    /// Time (s) and the interval since the previous instant (s).
    t: f64,
    dt: f64,
    /// Running closest approach before this instant (m²).
    closest2: f64,
}

/// What an edge pass over some edges found: whether every distance was
/// finite, the nearest edge below the running closest approach, and the
/// edges found outside their bounds with no record yet.
pub(crate) type EdgesFound = (bool, Nearest, Fresh);

/// Joins the findings of two disjoint edge passes.
#[inline(always)]
pub(crate) fn join_found(a: EdgesFound, b: EdgesFound) -> EdgesFound {
    (a.0 && b.0, a.1.nearer(b.1), a.2.join(b.2))
}

/// `[r_lo², r_hi²]` (m²) of every entry of a bound table.
fn squares_of(table: &[EdgeBounds]) -> Vec<[f64; 2]> {
    table.iter().map(lo_hi_squares).collect()
}

/// `[r_lo², r_hi²]` (m²) of `b`.
#[inline]
fn lo_hi_squares(b: &EdgeBounds) -> [f64; 2] {
    let (lo2, hi2, _) = crate::lyapunov::squares(b);
    [lo2, hi2]
}

/// Whether squared distance `s` is at or beyond the squared bounds
/// `lo2`, `hi2` (m²).
#[inline(always)]
pub(crate) fn is_outside(s: f64, lo2: f64, hi2: f64) -> bool {
    s <= lo2 || s >= hi2
}

/// The squared distance of edge `[i, j]` between `positions` (m²).
#[inline(always)]
pub(crate) fn square_of<const D: usize>(positions: &[Vector<D>], [i, j]: [u32; 2]) -> f64 {
    (positions[i as usize] - positions[j as usize]).norm_squared()
}

/// Updates the edges `acc`, which are `inp.ends[..]`'s edges, the first
/// numbered `base`, from the true positions.
#[inline(always)]
fn update_edges<const D: usize>(
    acc: &mut [EdgeAcc],
    ledger: &Ledger,
    ends: &[[u32; 2]],
    ids: &[u32],
    base: u32,
    inp: EdgeInputs<'_, D>,
) -> EdgesFound {
    if inp.stream.is_empty() {
        let bounds = ids.iter().map(|&b| inp.table2[b as usize]);
        edges_with(acc, ledger, ends, bounds, base, inp)
    } else {
        let stream = &inp.stream[base as usize..base as usize + acc.len()];
        let bounds = stream.iter().map(|&(lo2, hi2, _)| [lo2, hi2]);
        edges_with(acc, ledger, ends, bounds, base, inp)
    }
}

/// [`update_edges`] with each edge's squared bounds `[r_lo², r_hi²]` (m²)
/// from `bounds`, in turn.
#[inline(always)]
fn edges_with<const D: usize>(
    acc: &mut [EdgeAcc],
    ledger: &Ledger,
    ends: &[[u32; 2]],
    bounds: impl Iterator<Item = [f64; 2]>,
    base: u32,
    inp: EdgeInputs<'_, D>,
) -> EdgesFound {
    let mut finite = true;
    let mut near = Nearest::above(inp.closest2);
    let mut rec = ledger.records(base, base + acc.len() as u32);
    for (e, ((a, &ends), [lo2, hi2])) in acc.iter_mut().zip(ends).zip(bounds).enumerate() {
        let s = square_of(inp.positions, ends);
        let e = base + e as u32;
        finite &= edge_update(a, &mut rec, e, s, lo2, hi2, inp.t, inp.dt);
        nearest_edge(&mut near, s, e);
    }
    (finite, near, rec.fresh())
}

/// Keeps edge `e` in `near` if its squared distance `s` is below it (the
/// first of equals).
#[inline(always)]
pub(crate) fn nearest_edge(near: &mut Nearest, s: f64, e: u32) {
    if s < near.d2 {
        *near = Nearest { d2: s, a: e, b: 0 };
    }
}

/// Edge `e`'s update from its true squared distance `s` and squared
/// bounds (m²) at time `t`, `dt` after the previous instant (s), with its
/// violation record in `rec`; returns whether `s` was finite.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn edge_update(
    a: &mut EdgeAcc,
    rec: &mut Records<'_>,
    e: u32,
    s: f64,
    lo2: f64,
    hi2: f64,
    t: f64,
    dt: f64,
) -> bool {
    a.min2 = a.min2.min(s);
    a.max2 = a.max2.max(s);
    if is_outside(s, lo2, hi2) {
        rec.outside(e, t, dt);
    }
    s.is_finite()
}

/// The edge pass of [`Metrics::observe`] for a caller that visits the
/// edges range by range, in any order and on any thread: each range's
/// statistics through [`Self::range`], then the joined findings through
/// [`Self::admit`]. The same updates, so the same bits.
#[derive(Clone, Copy)]
pub(crate) struct EdgeRanges<'a, const D: usize> {
    inp: EdgeInputs<'a, D>,
}

impl<'a, const D: usize> EdgeRanges<'a, D> {
    /// The edges of `formation` at `positions` (m), with the squared
    /// bounds `table2` of its bound table ([`Metrics::ensure_squares`]) or,
    /// when `stream` is not empty, every edge's squared bounds
    /// `(r_lo², r_hi², r²)` in edge order, at the instant `t` (s), `dt` (s)
    /// after the previous one, with the running closest approach
    /// `closest2` (m²).
    pub(crate) fn new(
        formation: &'a Formation,
        (table2, stream): (&'a [[f64; 2]], &'a [Squares]),
        positions: &'a [Vector<D>],
        (t, dt, closest2): (f64, f64, f64),
    ) -> Self {
        debug_assert!(stream.is_empty() || stream.len() == formation.edges().len());
        Self {
            inp: EdgeInputs {
                ends: formation.endpoints(),
                ids: formation.edge_bound_ids(),
                table2,
                stream,
                positions,
                t,
                dt,
                closest2,
            },
        }
    }

    /// Updates the edges `lo..lo + acc.len()`, whose statistics are `acc`.
    #[inline(always)]
    pub(crate) fn range(&self, acc: &mut [EdgeAcc], ledger: &Ledger, lo: usize) -> EdgesFound {
        let hi = lo + acc.len();
        let (ends, ids) = (&self.inp.ends[lo..hi], &self.inp.ids[lo..hi]);
        update_edges(acc, ledger, ends, ids, lo as u32, self.inp)
    }

    /// Records the edges `fresh` found outside their bounds.
    pub(crate) fn admit(&self, ledger: &mut Ledger, fresh: Fresh) {
        let inp = self.inp;
        ledger.admit(fresh, inp.t, inp.dt, |e| {
            let [lo2, hi2] = match inp.stream.get(e) {
                Some(&(lo2, hi2, _)) => [lo2, hi2],
                None => inp.table2[inp.ids[e] as usize],
            };
            is_outside(square_of(inp.positions, inp.ends[e]), lo2, hi2)
        });
    }
}

/// Updates every edge's statistics, in parallel chunks or in one loop,
/// then gives the edges found outside for the first time their records.
#[inline(always)]
fn edge_pass<const D: usize>(
    parallel: bool,
    edges: &mut [EdgeAcc],
    ledger: &mut Ledger,
    inp: EdgeInputs<'_, D>,
) -> (bool, Nearest) {
    let (finite, near, fresh) = if parallel {
        let shared = &*ledger;
        edges
            .par_chunks_mut(CHUNK)
            .zip(inp.ends.par_chunks(CHUNK))
            .zip(inp.ids.par_chunks(CHUNK))
            .enumerate()
            .map(|(c, ((acc, ends), ids))| update_edges(acc, shared, ends, ids, (c * CHUNK) as u32, inp))
            .reduce(|| (true, Nearest::above(inp.closest2), Fresh::NONE), join_found)
    } else {
        update_edges(edges, ledger, inp.ends, inp.ids, 0, inp)
    };
    EdgeRanges { inp }.admit(ledger, fresh);
    (finite, near)
}

/// The agent nearest the target whose squared distance is below `below`
/// (m²), the first of equals.
#[inline(always)]
fn target_pass<const D: usize>(
    parallel: bool,
    positions: &[Vector<D>],
    xt: Vector<D>,
    below: f64,
) -> Nearest {
    let scan = |k0: usize, p: &[Vector<D>]| {
        let mut near = Nearest::above(below);
        for (k, p) in p.iter().enumerate() {
            let d2 = (p - xt).norm_squared();
            if d2 < near.d2 {
                near = Nearest {
                    d2,
                    a: (k0 + k) as u32,
                    b: 0,
                };
            }
        }
        near
    };
    if parallel {
        positions
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, p)| scan(c * CHUNK, p))
            .reduce(|| Nearest::above(below), Nearest::nearer)
    } else {
        scan(0, positions)
    }
}

/// The order and closest-approach checks of one instant at `positions`
/// (m): while `watching`, every triangle's orientation against its
/// reference ([`triangle_pass`]), and the proximity pass, with `first`
/// whether this is the first instant and `closest2` the running closest
/// approach (m²); split over threads if `parallel`.
#[inline(always)]
pub(crate) fn order_pass<const D: usize>(
    parallel: bool,
    formation: &Formation,
    positions: &[Vector<D>],
    signs: &mut [i8],
    prox: &mut Proximity,
    (first, watching, closest2): (bool, bool, f64),
) -> (Option<u32>, Found) {
    let triangle = if watching {
        triangle_pass(parallel, formation.triangles(), signs, positions, first)
    } else {
        None
    };
    (
        triangle,
        prox.pass(formation, positions, closest2, watching, first, parallel),
    )
}

/// Checks every triangle's orientation against its reference; returns
/// the first (lowest-index) triangle whose orientation changed. At the
/// first instant, and for a triangle that started collinear (sign 0), the
/// orientation seen becomes the reference. Every reference is visited (no
/// short circuit).
#[inline(always)]
fn triangle_pass<const D: usize>(
    parallel: bool,
    tri: &[[u32; 3]],
    signs: &mut [i8],
    positions: &[Vector<D>],
    first: bool,
) -> Option<u32> {
    let check = |n: usize, (&[i, j, k], s0): (&[u32; 3], &mut i8)| {
        let s = orientation_sign(signed_area2(
            &positions[i as usize],
            &positions[j as usize],
            &positions[k as usize],
        ));
        if first || *s0 == 0 {
            *s0 = s;
            u32::MAX
        } else if s != *s0 {
            n as u32
        } else {
            u32::MAX
        }
    };
    let changed = if parallel {
        tri.par_iter()
            .zip(signs.par_iter_mut())
            .enumerate()
            .map(|(n, p)| check(n, p))
            .reduce(|| u32::MAX, u32::min)
    } else {
        let mut changed = u32::MAX;
        for (n, pair) in tri.iter().zip(signs.iter_mut()).enumerate() {
            changed = changed.min(check(n, pair));
        }
        changed
    };
    (changed != u32::MAX).then_some(changed)
}

/// Updates every agent's largest |u|²; returns whether all commands were
/// finite, and the largest |u|² of this instant.
#[inline(always)]
fn command_pass<const D: usize>(
    parallel: bool,
    max_command2: &mut [f64],
    commands: &[Vector<D>],
) -> (bool, f64) {
    let update = |m: &mut [f64], u: &[Vector<D>]| {
        let mut finite = true;
        let mut step: f64 = 0.0;
        for (m, u) in m.iter_mut().zip(u) {
            let n2 = u.norm_squared();
            finite &= n2.is_finite();
            *m = m.max(n2);
            step = step.max(n2);
        }
        (finite, step)
    };
    if parallel {
        max_command2
            .par_chunks_mut(CHUNK)
            .zip(commands.par_chunks(CHUNK))
            .map(|(m, u)| update(m, u))
            .reduce(|| (true, 0.0), |a, b| (a.0 && b.0, a.1.max(b.1)))
    } else {
        update(max_command2, commands)
    }
}

impl Metrics {
    /// Empty metrics for `formation`.
    pub fn new(formation: &Formation) -> Self {
        let n = formation.len();
        let e = formation.edges().len();
        let (bound_ids, bound_table) = formation.shared_bounds();
        Self {
            edges: vec![
                EdgeAcc {
                    min2: f64::INFINITY,
                    max2: f64::NEG_INFINITY,
                };
                e
            ],
            ledger: Ledger::default(),
            bound_table,
            // A formation whose bounds stream gives the simulator's fused
            // pass (and its noisy one pass, in edge order) the squares edge
            // by edge: the metrics' table is built only if their own pass,
            // or a noisy pass without that stream, runs (`ensure_squares`).
            bound2: if crate::edge_once::streams_bounds(formation) {
                Vec::new()
            } else {
                squares_of(formation.bound_table())
            },
            bound_ids,
            ends: formation.shared_endpoints(),
            max_command2: vec![0.0; n],
            last: Last::empty(),
            triangle_sign: vec![0; formation.triangles().len()],
            order_changed_at: None,
            order_change: None,
            proximity: Proximity::default(),
            closest: Nearest::above(f64::INFINITY),
            closest_t: f64::NAN,
            target: Nearest::above(f64::INFINITY),
            target_t: f64::NAN,
            last_max_command2: 0.0,
            non_finite_at: None,
            lyapunov_initial: None,
            lyapunov_final: None,
            lyapunov_max_increase: 0.0,
            last_lyapunov: None,
            last_t: None,
            instants: 0,
            moving_margins: None,
            bounds_at: None,
        }
    }

    /// The bounds in force at the next observed instant `t` (s) are those
    /// of `reshape` ([`crate::reshape`]), whose bound table is the
    /// formation's: from the first call on, each edge's margin is taken
    /// at every instant against the bounds of that instant, and
    /// [`EdgeStats::min_margin`], [`EdgeStats::violated`],
    /// [`Self::min_margin`] and [`Self::bounds_violated`] report those
    /// margins (a root per edge per instant). O(entries + E).
    pub fn track_bounds(&mut self, reshape: &crate::reshape::Reshape, t: f64) {
        if self.moving_margins.is_some()
            && self
                .bounds_at
                .is_some_and(|t0| t0 <= t && reshape.constant_between(t0, t))
        {
            return;
        }
        self.bounds_at = Some(t);
        self.ensure_squares();
        reshape.bounds_at(t, &mut Arc::make_mut(&mut self.bound_table)[..]);
        for (b2, b) in self.bound2.iter_mut().zip(self.bound_table.iter()) {
            *b2 = lo_hi_squares(b);
        }
        if self.moving_margins.is_none() {
            self.moving_margins = Some(vec![f64::INFINITY; self.edges.len()]);
        }
    }

    /// Each edge's margin at this instant against the bounds in force, into
    /// its running minimum (moving bounds only).
    fn moving_margin_pass<const D: usize>(&mut self, ends: &[[u32; 2]], positions: &[Vector<D>]) {
        let Some(margins) = self.moving_margins.as_mut() else {
            return;
        };
        for ((m, &[i, j]), &b) in margins.iter_mut().zip(ends).zip(self.bound_ids.iter()) {
            let d = (positions[i as usize] - positions[j as usize]).norm();
            *m = m.min(self.bound_table[b as usize].margin_at(d));
        }
    }

    /// Takes one evaluated instant into account: every edge's true distance
    /// (from `frame.positions`; `frame.edge_distances` is not read), the
    /// cyclic order (triangles and edge crossings), the closest approaches,
    /// command norms, and, at full instants, W. O(N + E + triangles) plus
    /// the proximity lists (see [`crate::proximity`]).
    #[inline]
    pub fn observe<const D: usize>(&mut self, formation: &Formation, frame: &Frame<'_, D>) {
        self.ensure_squares();
        let t = frame.t;
        let ends = formation.endpoints();
        self.moving_margin_pass(ends, frame.positions);
        let parallel = self.edges.len() >= PARALLEL_MIN || self.max_command2.len() >= PARALLEL_MIN;
        let positions = frame.positions;
        let applied = frame.applied;
        let xt = frame.target_position;
        let p = self.parts(t);
        let inp = EdgeInputs {
            ends,
            ids: formation.edge_bound_ids(),
            table2: p.bound2,
            stream: &[],
            positions,
            t,
            dt: p.dt,
            closest2: p.closest2,
        };
        let (first, watching, closest2, target2) = (p.first, p.watching, p.closest2, p.target2);
        let (edges, ledger, signs, max_command2, prox) =
            (p.edges, p.ledger, p.signs, p.max_command2, p.proximity);
        let mut order = |par: bool| {
            order_pass(
                par,
                formation,
                positions,
                signs,
                prox,
                (first, watching, closest2),
            )
        };
        let mut agents = |par: bool| {
            let (finite, step) = if applied {
                command_pass(par, max_command2, frame.commands)
            } else {
                (true, 0.0)
            };
            (finite, step, target_pass(par, positions, xt, target2))
        };
        let ((edges_finite, edge), ((triangle, found), (commands_finite, step, target))) = if parallel {
            rayon::join(
                || edge_pass(true, edges, ledger, inp),
                || rayon::join(|| order(true), || agents(true)),
            )
        } else {
            (
                edge_pass(false, edges, ledger, inp),
                (order(false), agents(false)),
            )
        };
        let passes = Passes {
            edges_finite,
            commands_finite,
            edge,
            triangle,
            found,
            target,
            step_max_command2: step,
        };
        self.conclude(formation, frame, passes);
    }

    /// Every agent moved at most `d` (m) since the previous observed
    /// instant. Without this call before an instant, the proximity lists
    /// are rebuilt there (exact either way, only slower).
    pub fn allow_motion(&mut self, d: f64) {
        self.proximity.allow_motion(d);
    }

    /// Turns the proximity pass (closest approach of two agents and edge
    /// crossings) on, the default, or off; off, [`Self::closest_approach`]
    /// is `None` and the order check watches triangles only (for measuring
    /// what the pass costs). Call it before the first instant.
    pub fn set_proximity(&mut self, on: bool) {
        self.proximity.set_on(on);
    }

    /// Largest |u| applied from the last observed instant on (m/s).
    pub fn last_command_norm(&self) -> f64 {
        self.last_max_command2.sqrt()
    }

    /// The per-instant state the passes of [`Self::observe`] update, for an
    /// instant at `t` (s): the simulator's fused path updates it itself.
    #[inline(always)]
    pub(crate) fn parts(&mut self, t: f64) -> Parts<'_> {
        let first = self.instants == 0;
        Parts {
            dt: self.last_t.map_or(0.0, |t0| t - t0),
            first,
            watching: first || self.order_changed_at.is_none(),
            bound2: &self.bound2,
            edges: &mut self.edges,
            ledger: &mut self.ledger,
            signs: &mut self.triangle_sign,
            max_command2: &mut self.max_command2,
            closest2: self.closest.d2,
            target2: self.target.d2,
            proximity: &mut self.proximity,
        }
    }

    /// Completes an instant whose passes ran. Reads `frame.positions` and
    /// `frame.target_distances` only at the last instant (`!frame.applied`).
    #[inline(always)]
    pub(crate) fn conclude<const D: usize>(
        &mut self,
        formation: &Formation,
        frame: &Frame<'_, D>,
        passes: Passes,
    ) {
        let t = frame.t;
        let ends = formation.endpoints();
        let positions = frame.positions;
        let applied = frame.applied;
        if !(passes.edges_finite && passes.commands_finite) && self.non_finite_at.is_none() {
            self.non_finite_at = Some(t);
        }
        if self.order_changed_at.is_none() && self.instants > 0 {
            let change = if let Some(k) = passes.triangle {
                let [a, b, c] = formation.triangles()[k as usize];
                Some((OrderChangeKind::Triangle, [a, b, c, u32::MAX]))
            } else if let Some([e, g]) = passes.found.crossing {
                let ([a, b], [c, d]) = (ends[e as usize], ends[g as usize]);
                Some((OrderChangeKind::Crossing, [a, b, c, d]))
            } else {
                None
            };
            if let Some(change) = change {
                self.order_changed_at = Some(t);
                self.order_change = Some(change);
            }
        }
        let mut near = passes.found.pair;
        if passes.edge.found() {
            let [a, b] = ends[passes.edge.a as usize];
            near = near.nearer(Nearest {
                d2: passes.edge.d2,
                a: a.min(b),
                b: a.max(b),
            });
        }
        if near.found() && near.d2 < self.closest.d2 {
            self.closest = near;
            self.closest_t = t;
        }
        if passes.target.found() && passes.target.d2 < self.target.d2 {
            self.target = passes.target;
            self.target_t = t;
        }
        self.last_max_command2 = passes.step_max_command2;
        if !applied {
            // The last instant: positions and standoff errors.
            let last = &mut self.last;
            last.positions.clear();
            last.positions.reserve_exact(positions.len() * D);
            last.positions
                .extend(positions.iter().flat_map(|p| p.iter().copied()));
            last.dim = D;
            last.distance = distance_of::<D>;
            last.standoff_errors.clear();
            last.standoff_errors.extend(
                frame
                    .target_distances()
                    .zip(formation.standoffs())
                    .map(|(d, r)| d - r),
            );
        }
        if frame.full {
            if self.instants == 0 {
                self.lyapunov_initial = frame.lyapunov;
            }
            if let (Some(prev), Some(w)) = (self.last_lyapunov, frame.lyapunov) {
                self.lyapunov_max_increase = self.lyapunov_max_increase.max(w - prev);
            }
            self.last_lyapunov = frame.lyapunov;
            self.lyapunov_final = frame.lyapunov;
        }
        self.last_t = Some(t);
        self.instants += 1;
    }

    /// Per-edge results, in edge order.
    pub fn edges(&self) -> Vec<EdgeStats> {
        (0..self.edges.len()).map(|e| self.edge(e)).collect()
    }

    /// Edge `e`'s results; panics past the last edge.
    pub fn edge(&self, e: usize) -> EdgeStats {
        let a = &self.edges[e];
        let (time_outside, first_violation) = match self.ledger.get(e) {
            Some((time, first)) => (time, Some(first)),
            None => (0.0, None),
        };
        let b = &self.bound_table[self.bound_ids[e] as usize];
        let (min, max) = (a.min2.sqrt(), a.max2.sqrt());
        let (min_margin, violated) = match &self.moving_margins {
            Some(m) => (m[e], m[e] <= 0.0 || first_violation.is_some()),
            None => (
                (min - b.lower).min(b.upper - max),
                min <= b.lower || max >= b.upper,
            ),
        };
        let [i, j] = self.ends[e];
        let final_distance = match (self.last.position(i as usize), self.last.position(j as usize)) {
            (Some(a), Some(b)) => (self.last.distance)(a, b),
            _ => f64::NAN,
        };
        EdgeStats {
            min,
            max,
            final_distance,
            time_outside,
            first_violation,
            min_margin,
            violated,
        }
    }

    /// Per-agent results, in agent order.
    pub fn agents(&self) -> Vec<AgentStats> {
        (0..self.max_command2.len())
            .map(|k| {
                let mut final_position = [f64::NAN; 3];
                if let Some(p) = self.last.position(k) {
                    for (v, &x) in final_position.iter_mut().zip(p) {
                        *v = x;
                    }
                }
                AgentStats {
                    max_command_norm: self.max_command2[k].sqrt(),
                    final_standoff_error: self.last.standoff_errors.get(k).copied().unwrap_or(f64::NAN),
                    final_position,
                }
            })
            .collect()
    }

    /// Whether any edge reached or crossed a bound.
    pub fn bounds_violated(&self) -> bool {
        if let Some(m) = &self.moving_margins {
            return m.iter().any(|&m| m <= 0.0) || self.ledger.any();
        }
        self.edges.iter().zip(self.bound_ids.iter()).any(|(a, &i)| {
            let b = &self.bound_table[i as usize];
            a.min2.sqrt() <= b.lower || a.max2.sqrt() >= b.upper
        })
    }

    /// Whether the cyclic order was kept: every triangle kept its
    /// orientation and no two edges sharing no agent that did not meet at
    /// the start crossed (first two axes).
    pub fn cyclic_order_preserved(&self) -> bool {
        self.order_changed_at.is_none()
    }

    /// First instant the cyclic order changed (s).
    pub fn order_changed_at(&self) -> Option<f64> {
        self.order_changed_at
    }

    /// The first change of the cyclic order: when, how, which agents.
    pub fn order_change(&self) -> Option<OrderChange> {
        let (kind, agents) = self.order_change?;
        Some(OrderChange {
            time: self.order_changed_at?,
            kind,
            agents: agents
                .iter()
                .filter(|&&a| a != u32::MAX)
                .map(|&a| a as usize)
                .collect(),
        })
    }

    /// The closest approach of two agents, linked or not, over the
    /// evaluated instants (exact: the minimum of all pair distances at
    /// every instant); `None` with fewer than two agents.
    pub fn closest_approach(&self) -> Option<Closest> {
        (self.closest.found() && self.proximity.on()).then(|| Closest {
            agents: [self.closest.a as usize, self.closest.b as usize],
            distance: self.closest.d2.sqrt(),
            time: self.closest_t,
        })
    }

    /// The closest approach of an agent to the target over the evaluated
    /// instants; `None` without agents.
    pub fn closest_to_target(&self) -> Option<ClosestToTarget> {
        self.target.found().then(|| ClosestToTarget {
            agent: self.target.a as usize,
            distance: self.target.d2.sqrt(),
            time: self.target_t,
        })
    }

    /// Whether edge crossings were part of the order check over the whole
    /// run (false for graphs of edges far longer than their spacing, see
    /// [`crate::proximity::CROSSING_BUDGET`]).
    pub fn crossings_checked(&self) -> bool {
        self.proximity.crossings_checked()
    }

    /// How many times the proximity lists were built.
    pub fn proximity_builds(&self) -> usize {
        self.proximity.builds()
    }

    /// How many times the agents' displacements were measured against the
    /// proximity lists' skin without a rebuild following.
    pub fn proximity_checks(&self) -> usize {
        self.proximity.checks()
    }

    /// First instant a distance or a command was NaN or infinite (s).
    pub fn non_finite_at(&self) -> Option<f64> {
        self.non_finite_at
    }

    /// Largest applied command norm over all agents (m/s).
    pub fn max_command_norm(&self) -> f64 {
        self.max_command2.iter().copied().fold(0.0, f64::max).sqrt()
    }

    /// Smallest signed margin to a bound over all edges (m); `None` without edges.
    pub fn min_margin(&self) -> Option<f64> {
        if let Some(m) = &self.moving_margins {
            return m.iter().copied().reduce(f64::min);
        }
        self.edges
            .iter()
            .zip(self.bound_ids.iter().map(|&i| &self.bound_table[i as usize]))
            .map(|(a, b)| (a.min2.sqrt() - b.lower).min(b.upper - a.max2.sqrt()))
            .reduce(f64::min)
    }

    /// Largest |final standoff error| over all agents (m).
    pub fn max_final_standoff_error(&self) -> f64 {
        self.last
            .standoff_errors
            .iter()
            .map(|e| e.abs())
            .fold(0.0, f64::max)
    }

    /// W at the first instant.
    pub fn lyapunov_initial(&self) -> Option<f64> {
        self.lyapunov_initial
    }

    /// W at the last instant.
    pub fn lyapunov_final(&self) -> Option<f64> {
        self.lyapunov_final
    }

    /// Largest increase of W between consecutive evaluated instants where
    /// both were defined (0 if W never increased).
    pub fn lyapunov_max_increase(&self) -> f64 {
        self.lyapunov_max_increase
    }

    /// Bytes of memory held. The bound ids and the table of bounds are
    /// the formation's, not counted here, until moving bounds give the
    /// metrics a table of their own (counted then, with each edge's
    /// margin against the moving bounds).
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        Self::bytes(
            self.edges.len(),
            self.max_command2.len(),
            self.bound2.len(),
            self.triangle_sign.len(),
        )
        .total()
            + self.proximity.memory_bytes()
            + self.last.bytes()
            + self.ledger.bytes()
            + self.moving_margins.as_ref().map_or(0, |m| {
                m.len() * size_of::<f64>() + self.bound_table.len() * size_of::<EdgeBounds>()
            })
    }

    /// The bytes [`Metrics::new`] of `formation` allocates, without
    /// building it: [`Self::memory_bytes`] before the first instant.
    pub fn planned_bytes(formation: &Formation) -> usize {
        Self::planned_footprint(formation, false).total()
    }

    /// What the metrics of `formation` hold while stepping, by what it
    /// grows with, when they build their own squared bounds (`own_pass`:
    /// their own edge pass runs, in per-agent runs, continuous time,
    /// replays and noisy runs whose stream is not in edge order; the first
    /// [`Self::observe`] then builds the squared bounds of a formation
    /// whose bounds stream) or when the simulator hands them each edge's
    /// (`false`, [`Self::planned_bytes`]: its fused edge-once pass, or its
    /// noisy one pass with the stream in edge order,
    /// [`crate::sim::Plan::squares_by_edge`]).
    pub fn planned_footprint(formation: &Formation, own_pass: bool) -> Footprint {
        let squares = own_pass || !crate::edge_once::streams_bounds(formation);
        Self::bytes(
            formation.edges().len(),
            formation.len(),
            if squares { formation.bound_table().len() } else { 0 },
            formation.triangles().len(),
        )
    }

    /// What the proximity pass's lists (closest approach of two agents,
    /// edge crossings; see [`crate::proximity`]) hold after the first
    /// instant of a run of `formation` from `positions` (m), by what it
    /// grows with: the lists are built there from the positions, so this
    /// builds them, in O(N log N + E). They are rebuilt as the agents move
    /// and grow or shrink with the pairs then near each other; with the
    /// pass off ([`Self::set_proximity`]) they hold nothing.
    pub fn proximity_footprint<const D: usize>(formation: &Formation, positions: &[Vector<D>]) -> Footprint {
        Proximity::at_start(formation, positions).footprint()
    }

    /// What the metrics of `formation` add when they track moving bounds
    /// ([`Self::track_bounds`], from its first call): each edge's running
    /// least margin (8 B per edge) and their own copy of the bound table
    /// (24 B per distinct bounds). Their squared bounds come on top: a run
    /// with moving bounds builds them (`own_pass` of
    /// [`Self::planned_footprint`]).
    pub fn planned_moving_bounds(formation: &Formation) -> Footprint {
        use std::mem::size_of;
        Footprint {
            agents: 0,
            edges: formation.edges().len() * size_of::<f64>()
                + std::mem::size_of_val(formation.bound_table()),
            other: 0,
        }
    }

    /// Builds the squared bounds their own pass reads, if not yet built.
    /// Builds, on first use, the squared bounds `[r_lo², r_hi²]` (m²) of
    /// every entry of the formation's bound table that [`Self::parts`]
    /// gives and the edge pass reads (also for a caller that runs it
    /// itself, [`EdgeRanges`]).
    pub(crate) fn ensure_squares(&mut self) {
        if self.bound2.len() != self.bound_table.len() {
            self.bound2 = squares_of(&self.bound_table);
        }
    }

    /// Per edge its least and largest squared distance; per agent its
    /// largest command; per distinct bounds their squares (those the
    /// metrics' own pass reads); per triangle a
    /// sign. (The bound ids, the bounds and the edge ends are the
    /// formation's; what the last instant leaves, D + 1 numbers per agent,
    /// is allocated there; an edge found outside its bounds gets a record
    /// of 20 B then, see [`crate::violations`].)
    fn bytes(edges: usize, agents: usize, bounds: usize, triangles: usize) -> Footprint {
        use std::mem::size_of;
        Footprint {
            agents: agents * size_of::<f64>(),
            edges: edges * size_of::<EdgeAcc>() + bounds * size_of::<[f64; 2]>() + triangles,
            other: 0,
        }
    }

    /// Number of instants observed.
    pub fn instants(&self) -> usize {
        self.instants
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::Edge;

    /// Runs a 5-agent ring through three instants in `D` dimensions and
    /// returns the metrics after the second and after the third (the
    /// last), with the last positions, the target there and the standoffs.
    #[allow(clippy::type_complexity)]
    fn three_instants<const D: usize>() -> (Formation, Metrics, Metrics, Vec<Vector<D>>, Vector<D>) {
        let n = 5;
        let bounds = EdgeBounds::new(1.0, 0.2, 3.0).unwrap();
        let edges = (0..n)
            .map(|k| Edge {
                a: k,
                b: (k + 1) % n,
                bounds,
            })
            .collect();
        let standoffs: Vec<f64> = (0..n).map(|k| 1.0 + 0.1 * k as f64).collect();
        let f = Formation::new(standoffs, edges).unwrap();
        let at = |i: usize| -> Vec<Vector<D>> {
            (0..n)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / n as f64 + 0.3 * i as f64;
                    Vector::<D>::from_fn(|c, _| match c {
                        0 => 1.3 * a.cos() + 0.01 * i as f64,
                        1 => 1.1 * a.sin() - 0.02 * k as f64,
                        _ => 0.1 * (k + c + i) as f64,
                    })
                })
                .collect()
        };
        let xt = Vector::<D>::from_fn(|c, _| 0.05 * (c + 1) as f64);
        let commands = vec![Vector::<D>::zeros(); n];
        let edge_d = vec![0.0; n];
        let mut m = Metrics::new(&f);
        let mut before = None;
        let mut last = Vec::new();
        for i in 0..3 {
            let p = at(i);
            let target_d: Vec<f64> = p.iter().map(|p| (p - xt).norm()).collect();
            let frame = Frame {
                t: 0.1 * i as f64,
                positions: &p,
                commands: &commands,
                target_position: xt,
                target_velocity: Vector::<D>::zeros(),
                edge_distances: EdgeDistances::Given(&edge_d),
                target_distances: TargetDistances::Given(&target_d),
                lyapunov: None,
                full: true,
                applied: i < 2,
                measured: None,
            };
            m.observe(&f, &frame);
            if i == 1 {
                before = Some(m.clone());
            }
            last = p;
        }
        (f, before.unwrap(), m, last, xt)
    }

    fn final_state_comes_from_the_last_instant_only<const D: usize>() {
        let (f, before, after, p, xt) = three_instants::<D>();
        assert_eq!(
            before.last.bytes(),
            0,
            "nothing of the end is held while stepping"
        );
        assert!(before.edges().iter().all(|e| e.final_distance.is_nan()));
        assert!(before.agents().iter().all(|a| a.final_standoff_error.is_nan()));
        assert_eq!(before.max_final_standoff_error(), 0.0);
        assert_eq!(after.last.bytes(), f.len() * (D + 1) * 8);
        for (e, s) in after.edges().iter().enumerate() {
            let [a, b] = f.endpoints()[e];
            let d = (p[a as usize] - p[b as usize]).norm();
            assert_eq!(s.final_distance.to_bits(), d.to_bits(), "edge {e}");
        }
        let mut largest: f64 = 0.0;
        for (k, s) in after.agents().iter().enumerate() {
            let err = (p[k] - xt).norm() - f.standoffs()[k];
            assert_eq!(s.final_standoff_error.to_bits(), err.to_bits(), "agent {k}");
            largest = largest.max(err.abs());
            for (c, got) in s.final_position.iter().enumerate() {
                let want = if c < D { p[k][c] } else { f64::NAN };
                assert_eq!(got.to_bits(), want.to_bits(), "agent {k} axis {c}");
            }
        }
        assert_eq!(after.max_final_standoff_error(), largest);
    }

    #[test]
    fn final_distances_positions_and_standoff_errors_come_from_the_last_instant_in_2d() {
        final_state_comes_from_the_last_instant_only::<2>();
    }

    #[test]
    fn final_distances_positions_and_standoff_errors_come_from_the_last_instant_in_3d() {
        final_state_comes_from_the_last_instant_only::<3>();
    }

    /// What [`Metrics::proximity_footprint`] plans is what the metrics'
    /// lists hold after the first instant, and it is what each part of
    /// them takes: 2 B per coordinate of an anchor and a frame's origin
    /// and step per 256 agents (the ring's frames are all 16-bit), 8 B
    /// per agent pair and per watched edge pair, about 2 B per edge (the
    /// packed offsets) and 4 B per pair that intersected at the start.
    #[test]
    fn proximity_footprint_is_what_the_first_instant_builds() {
        let n = 3000;
        let (f, x0) = crate::proximity::test_ring(n);
        let planned = Metrics::proximity_footprint(&f, &x0);
        let mut m = Metrics::new(&f);
        assert_eq!(
            m.proximity.footprint().total(),
            0,
            "nothing before the first instant"
        );
        let commands = vec![crate::Vec2::zeros(); n];
        let frame = Frame {
            t: 0.0,
            positions: &x0,
            commands: &commands,
            target_position: crate::Vec2::zeros(),
            target_velocity: crate::Vec2::zeros(),
            edge_distances: EdgeDistances::OfEnds(f.endpoints()),
            target_distances: TargetDistances::OfPositions,
            lyapunov: None,
            full: false,
            applied: true,
            measured: None,
        };
        m.observe(&f, &frame);
        let p = &m.proximity;
        assert_eq!(p.footprint(), planned);
        assert!(!p.edge_pairs.is_empty() && !p.initial_with.is_empty());
        assert_eq!(
            planned.agents,
            n * 2 * 2 + n.div_ceil(256) * std::mem::size_of::<[f64; 5]>() + p.pairs.len() * 8
        );
        assert_eq!(
            planned.edges,
            p.edge_pairs.len() * 8
                + (f.edges().len() + 1) * 2
                + (f.edges().len() + 1).div_ceil(64) * 4
                + p.initial_with.len() * 4
        );
    }
}
