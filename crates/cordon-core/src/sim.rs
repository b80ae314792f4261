//! The simulator: the sense, decide, hold-and-advance, observe loop.
//!
//! A [`System`] is immutable: formation, target motion, law, measurement
//! model and agent dynamics. Everything that changes during a run (agent
//! states, commands, the decide count that keys the random streams,
//! scratch) lives in a [`Simulator`],
//! allocated once in [`Simulator::new`]; the step loop allocates nothing.
//!
//! Sampled-data mode ([`Timing::Sampled`]), with `dt = 1 / rate` and
//! `steps = round(duration · rate)`:
//!
//! ```text
//! for n in 0..=steps:
//!     t_n = n dt
//!     sense:   obs_k = measure_k(x(t_n), x_T(t_n), v_T(t_n))      every agent k
//!     decide:  u_k = sat(law(obs_k), u_max)                       every agent k
//!     observe: metrics and recorder see (t_n, x(t_n), u, ...)     (recorder every n-th)
//!     if n < steps:
//!         hold and advance: x_k(t_{n+1}) = x_k(t_n) + u_k dt      exact for the single integrator
//! ```
//!
//! The last instant's command is computed (and shown to recorders) but not
//! applied. A non-finite distance or command stops the run with
//! [`SimError::NonFinite`]. Continuous-time mode ([`Timing::Continuous`])
//! integrates the noise-free closed loop `dx_k/dt = sat(law(obs_k(t, x)))`
//! with [`crate::integrate::Dopri5`] and observes every accepted step; for a
//! barrier law, a step that would leave the barrier's domain is retried
//! smaller (the true solution never leaves it).
//!
//! Cost per step is O(N + E): each agent visits its own CSR neighbour list.
//! From [`PARALLEL_MIN_AGENTS`] agents on, the agents are split into chunks
//! stepped in parallel; the results are the same bits for any thread count.
//!
//! With exact measurements and a [`crate::law::Pairwise`] law, from
//! [`EDGE_ONCE_MIN_EDGES`] edges on, decide and observe run as the
//! edge-once passes of [`crate::edge_once`] (each edge's term once, the
//! edge metrics from the same squared distances, and at instants no
//! recorder sees, the advance in the same pass as the commands; or, for an
//! edge list in segments by tile, edge and agent passes fused tile by
//! tile, then the advance): the same bits as the loop above. With noisy
//! measurements, a pairwise law and no filter or obstacles, chunks of at least 64 agents decide in tiles: each
//! agent's draws in its own order first, then every measurement and
//! barrier term of the tile side by side in vector lanes (`decide_tiles`),
//! again with the same bits. When the edges are in segments by tile too,
//! a sampled noisy run decides and observes in one pass
//! ([`Simulator::noisy_tiles`]): each tile of 1024 agents updates the
//! statistics of the edges it owns, decides its agents, then takes their
//! command statistics, beside the triangle and proximity pass.

// Agent index k addresses several parallel arrays at once.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use rayon::prelude::*;

use thiserror::Error;

use crate::dynamics::{AgentDynamics, SingleIntegrator};
use crate::edge_once::{
    bound_squares, edge_terms, scale_tile, ByStream, ByTable, ConstantsAt, EdgeOnce, LocalTiles, Observed,
    PairwiseTable, PassAt, Tile, LOCAL_AGENTS, LOCAL_EDGES, MAX_SEGMENTS, TILE,
};
use crate::filter::{MeasurementFilter, TargetTrack, Track};
use crate::formation::{EdgeBounds, Footprint, Formation, AT_B as SIGN};
use crate::geometry::Vector;
use crate::integrate::{Dopri5, IntegrationError, OdeSystem, Stats};
use crate::law::{combine, EdgeTerm, Law, NeighbourObservation, Observation};
use crate::lyapunov::Lyapunov;
use crate::metrics::{
    is_outside, join_found, order_pass, square_of, EdgeAcc, EdgeDistances, EdgeRanges, EdgesFound, Frame,
    Fresh, Ledger, Measured, Metrics, Passes, TargetDistances,
};
use crate::obstacle::{ObstacleObservation, ObstacleSite};
use crate::proximity::{Found, Nearest};
use crate::reshape::Reshape;
use crate::sensing::{MeasurementModel, Perfect};
use crate::target::TargetMotion;

/// Everything that does not change during a run.
pub struct System<'a, const D: usize, T, L, M, Y> {
    /// Agents and graph.
    pub formation: &'a Formation,
    /// Target motion.
    pub target: &'a T,
    /// Control law, the same for every agent.
    pub law: &'a L,
    /// Measurement model, the same for every agent (each with its own stream).
    pub sensing: &'a M,
    /// Agent dynamics.
    pub dynamics: &'a Y,
}

impl<const D: usize, T, L, M, Y> Clone for System<'_, D, T, L, M, Y> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<const D: usize, T, L, M, Y> Copy for System<'_, D, T, L, M, Y> {}

/// How time advances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Timing {
    /// Sampled-data control at `rate` Hz with zero-order hold.
    Sampled {
        /// Control rate (Hz), > 0.
        rate: f64,
    },
    /// Continuous-time closed loop, adaptive Dormand-Prince 5(4).
    Continuous {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance (m).
        atol: f64,
        /// Largest step (s).
        max_step: f64,
    },
}

/// What to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOptions {
    /// Simulated time (s), > 0.
    pub duration: f64,
    /// Sampled or continuous.
    pub timing: Timing,
    /// Hand every n-th evaluated instant to the recorder (the first and the
    /// last are always handed), ≥ 1.
    pub record_every: usize,
}

/// An error a recorder reports; the run stops there.
#[derive(Debug, Error)]
#[error(transparent)]
pub struct RecordError(#[from] pub Box<dyn std::error::Error + Send + Sync>);

/// Something that sees recorded instants (time series writers, plot traces).
pub trait Recorder<const D: usize> {
    /// Sees one recorded instant.
    fn record(&mut self, frame: &Frame<'_, D>) -> Result<(), RecordError>;

    /// Whether this recorder wants any instants but the first and the last
    /// (false lets the loop skip evaluating them).
    fn wants_frames(&self) -> bool {
        true
    }

    /// Whether this recorder wants the agents' measured distances
    /// ([`Frame::measured`]) at the instants it sees (default false; they
    /// cost a second pass over the measurements at those instants only).
    fn wants_measurements(&self) -> bool {
        false
    }
}

/// Records nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoRecorder;

impl<const D: usize> Recorder<D> for NoRecorder {
    fn record(&mut self, _: &Frame<'_, D>) -> Result<(), RecordError> {
        Ok(())
    }

    fn wants_frames(&self) -> bool {
        false
    }
}

impl<const D: usize, A: Recorder<D>, B: Recorder<D>> Recorder<D> for (A, B) {
    fn record(&mut self, frame: &Frame<'_, D>) -> Result<(), RecordError> {
        self.0.record(frame)?;
        self.1.record(frame)
    }

    fn wants_frames(&self) -> bool {
        self.0.wants_frames() || self.1.wants_frames()
    }

    fn wants_measurements(&self) -> bool {
        self.0.wants_measurements() || self.1.wants_measurements()
    }
}

impl<const D: usize, R: Recorder<D> + ?Sized> Recorder<D> for &mut R {
    fn record(&mut self, frame: &Frame<'_, D>) -> Result<(), RecordError> {
        (**self).record(frame)
    }

    fn wants_frames(&self) -> bool {
        (**self).wants_frames()
    }

    fn wants_measurements(&self) -> bool {
        (**self).wants_measurements()
    }
}

/// Why a run could not complete.
#[derive(Debug, Error)]
pub enum SimError {
    /// The initial positions do not match the formation.
    #[error("expected {expected} initial positions, got {got}")]
    InitialPositions {
        /// Agents in the formation.
        expected: usize,
        /// Positions given.
        got: usize,
    },
    /// A recorder failed.
    #[error("recording failed: {0}")]
    Record(RecordError),
    /// The integrator failed (continuous mode).
    #[error("integration failed: {0}")]
    Integration(IntegrationError),
    /// A position or command became NaN or infinite: the parameters are
    /// outside what double precision can represent. The simulator's state
    /// after this error (positions, commands) is unspecified.
    #[error(
        "the state became non-finite (NaN or infinite) at t = {t} s; gains, distances or \
         control.barrier_clamp are outside what double precision can represent"
    )]
    NonFinite {
        /// Time of the first non-finite instant (s).
        t: f64,
    },
}

impl From<RecordError> for SimError {
    fn from(e: RecordError) -> Self {
        SimError::Record(e)
    }
}

impl From<IntegrationError> for SimError {
    fn from(e: IntegrationError) -> Self {
        SimError::Integration(e)
    }
}

/// The result of a completed run.
#[derive(Clone, Debug)]
pub struct Report<const D: usize> {
    /// Control samples (sampled) or accepted solver steps (continuous).
    pub steps: usize,
    /// Time spent simulating, first step to last, excluding the time spent
    /// inside recorders (s).
    pub wall_seconds: f64,
    /// Metrics of the run.
    pub metrics: Metrics,
    /// Final true positions (m).
    pub final_positions: Vec<Vector<D>>,
    /// Solver statistics (continuous mode only).
    pub solver: Option<Stats>,
    /// Each agent's command chatter (m/s): the root mean square of the
    /// change of its command from one control sample to the next,
    /// `√(Σ_n |u_k(t_n) − u_k(t_{n−1})|² / steps)` over n = 1..=steps.
    /// Empty in continuous time.
    pub command_chatter: Vec<f64>,
    /// The smallest distance of any agent from any obstacle's keep-out
    /// disc over the run (m; negative: inside one), sampled runs with
    /// obstacles only ([`Simulator::set_obstacles`]).
    pub obstacle_margin: Option<f64>,
}

impl<const D: usize> Report<D> {
    /// The formation's command chatter (m/s): the root mean square of
    /// every agent's (see [`Report::command_chatter`]); `None` in
    /// continuous time or without agents.
    pub fn formation_chatter(&self) -> Option<f64> {
        let c = &self.command_chatter;
        (!c.is_empty()).then(|| (c.iter().map(|x| x * x).sum::<f64>() / c.len() as f64).sqrt())
    }
}

/// Placeholder bounds of unused scratch slots (never read by a law).
const BLANK_BOUNDS: crate::formation::EdgeBounds = crate::formation::EdgeBounds {
    desired: 1.0,
    lower: 0.5,
    upper: 2.0,
};

/// Formations with at least this many agents step in parallel (rayon).
pub const PARALLEL_MIN_AGENTS: usize = 4096;
/// Formations with at least this many edges take the edge-once path when
/// measurements are exact and the law is pairwise (below, its fixed cost
/// per step outweighs what it saves).
pub const EDGE_ONCE_MIN_EDGES: usize = 32;
/// Agents per parallel task.
const CHUNK: usize = 1024;

/// What a simulator would hold and how it would step ([`Simulator::plan`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// Its [`Simulator::memory_bytes`] by what it grows with (B; the sum
    /// is [`Footprint::total`]).
    pub footprint: Footprint,
    /// Its [`Simulator::edge_once`].
    pub edge_once: bool,
    /// Whether its decides read the edges' bounds as a stream in edge or
    /// half-edge order ([`crate::edge_once::streams_bounds`]) rather than
    /// through the bound table.
    pub bounds_stream: bool,
    /// Its [`Simulator::edge_terms_in_tiles`].
    pub terms_in_tiles: bool,
    /// Its [`Simulator::noisy_tiles`].
    pub noisy_tiles: bool,
    /// Whether the squared bounds noisy decides stream are laid out in
    /// edge order, one entry per edge, rather than per half-edge (the
    /// bounds stream and the edges are grouped by tile); when the run also
    /// takes [`Simulator::noisy_tiles`], that pass hands them to the
    /// metrics, which build none of their own.
    pub squares_by_edge: bool,
    /// Whether a sampled run hands the metrics each edge's squared bounds
    /// (its fused edge-once pass, or its noisy one pass with the stream in
    /// edge order), so that they build none of their own: `own_pass` of
    /// [`crate::metrics::Metrics::planned_footprint`] is its negation.
    pub hands_metrics_squares: bool,
}

/// The mutable state of a run.
///
/// Stepping is per agent: agent k's command depends only on the positions
/// at `t_n`, its own random stream of that decide and its own scratch, so splitting the
/// agents over threads gives the same bits for any thread count.
pub struct Simulator<'a, const D: usize, T, L, M: MeasurementModel<D>, Y: AgentDynamics<D>> {
    sys: System<'a, D, T, L, M, Y>,
    extra: Vec<Y::Extra>,
    positions: Vec<Vector<D>>,
    commands: Vec<Vector<D>>,
    /// The number of decides so far: with the agent's index and the seed,
    /// it keys each agent's random stream at the next decide
    /// ([`MeasurementModel::stream`]), so no random state is kept.
    decides: u64,
    /// One scratch list per chunk of agents, each as long as the largest degree.
    scratch: Vec<Vec<NeighbourObservation<D>>>,
    /// Measured distances at recorded instants (to the target, per agent;
    /// to each neighbour, per half-edge), allocated when a recorder asks.
    measured_target: Vec<f64>,
    measured_neighbours: Vec<f64>,
    lyapunov: Option<Lyapunov>,
    parallel: bool,
    /// A pairwise law's form and edge constants (any measurements).
    pairwise: Option<PairwiseTable>,
    /// Noisy measurements, a pairwise law and bounds that stream
    /// ([`crate::edge_once::streams_bounds`]): the squared bounds
    /// `(r_lo², r_hi², r²)` (m²) the decides read, per edge in edge order
    /// when `squares_by_edge`, else per half-edge in CSR order (see
    /// [`HalfSquares`]); else empty.
    half_squares: Vec<(f64, f64, f64)>,
    /// Whether `half_squares` is in edge order: the edges are grouped by
    /// tile ([`LocalTiles::of`]).
    squares_by_edge: bool,
    /// Exact measurements and a pairwise law: each edge's term once.
    edge_once: Option<EdgeOnce<D>>,
    use_edge_once: bool,
    /// Noisy measurements, a pairwise law, at least [`TILE_AGENTS`] agents
    /// and edges grouped by tile: the tiles of the pass that decides and
    /// observes at once ([`Self::noisy_tiles`]).
    noisy_tiles: Option<LocalTiles>,
    use_noisy_tiles: bool,
    /// Whether the metrics run their proximity pass.
    proximity: bool,
    /// The measurement filter and its tracks, if on.
    filter: Option<FilterState<D>>,
    /// Per agent, Σ |u(t_n) − u(t_{n−1})|² (m²/s²) over the decides so far.
    chatter: Vec<f64>,
    /// Decides after the first.
    chatter_samples: usize,
    /// The time of the last decide (s).
    last_decide: Option<f64>,
    /// Static obstacles every agent measures and avoids.
    obstacles: &'a [ObstacleSite<D>],
    /// One obstacle-observation list per chunk of agents.
    obstacle_scratch: Vec<Vec<ObstacleObservation<'a, D>>>,
    /// Formation changes on the fly, if any.
    reshape: Option<LiveBounds<'a>>,
}

/// A schedule of formation changes and the bounds the agents steer by now.
struct LiveBounds<'a> {
    schedule: &'a Reshape,
    /// The bound table at the last decide's time plus `lead` (m).
    table: Vec<EdgeBounds>,
    /// How far ahead of a decide the agents take the bounds (s).
    lead: f64,
    /// The time `table` holds (s), if it was evaluated yet.
    at: Option<f64>,
}

/// The measurement filter's state: a target track per agent and a track
/// per half-edge, the half-edges of each chunk of [`CHUNK`] agents in a
/// list of their own (CSR order), so chunks step in parallel.
struct FilterState<const D: usize> {
    filter: MeasurementFilter,
    targets: Vec<TargetTrack<D>>,
    tracks: Vec<Vec<Track<D>>>,
}

/// One agent's filter for one decide: its tracks, the time since the last
/// decide (s) and whether this is the first.
struct AgentFilter<'s, const D: usize> {
    filter: &'s MeasurementFilter,
    target: &'s mut TargetTrack<D>,
    tracks: &'s mut [Track<D>],
    dt: f64,
    first: bool,
}

/// The edge-once passes split their work into four contiguous blocks per
/// thread of the pool (each a multiple of [`TILE`]): large enough that a
/// core mostly works on the same agents and edges from step to step, small
/// enough that a worker that wakes late does not leave one core with half
/// the step. (The blocks never change a result.)
fn block_len(len: usize) -> usize {
    len.div_ceil(4 * rayon::current_num_threads().max(1))
        .div_ceil(TILE)
        .max(1)
        * TILE
}

/// Agent k's measurements and saturated command. For a pairwise law
/// (`pairwise` given) the law's formula is evaluated here with the edge
/// constants computed once per distinct bounds, rather than through
/// [`Law::command`] on a built observation: the same operations in the same
/// order, so the same bits, with the same draws from the agent's stream.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn decide_agent<'a, const D: usize, L: Law<D>, M: MeasurementModel<D>, Y: AgentDynamics<D>>(
    formation: &'a Formation,
    law: &L,
    pairwise: Option<&PairwiseTable>,
    sensing: &M,
    dynamics: &Y,
    positions: &[Vector<D>],
    k: usize,
    xt: Vector<D>,
    vt: Vector<D>,
    stream: &mut M::Stream,
    scratch: &mut [NeighbourObservation<D>],
    filter: Option<(AgentFilter<'_, D>, Vector<D>)>,
    obstacles: &'a [ObstacleSite<D>],
    obstacle_scratch: &mut [ObstacleObservation<'a, D>],
    table: &[EdgeBounds],
    squares: HalfSquares<'_>,
) -> Vector<D> {
    let p = positions[k];
    let mut to_target = sensing.relative(stream, p - xt);
    let mut target_velocity = sensing.target_velocity(stream, vt);
    let nbrs = formation.neighbour_ids(k);
    let bound_ids = formation.neighbour_bound_ids(k);
    // All measurements first, then the law: its divisions do not wait on
    // the random draws. (The pairwise path reads the bounds' constants,
    // the others the bounds, filled in below.)
    for (slot, j) in scratch.iter_mut().zip(nbrs) {
        slot.offset = sensing.relative(stream, p - positions[j as usize]);
    }
    for (slot, site) in obstacle_scratch.iter_mut().zip(obstacles) {
        *slot = ObstacleObservation {
            offset: sensing.relative(stream, p - site.center),
            obstacle: &site.obstacle,
        };
    }
    if let Some((af, own)) = filter {
        (to_target, target_velocity) =
            af.filter
                .target(af.target, to_target, target_velocity, own, af.dt, af.first);
        for (slot, track) in scratch.iter_mut().zip(af.tracks.iter_mut()) {
            slot.offset = af.filter.neighbour(track, slot.offset, own, af.dt, af.first);
        }
    }
    if let Some(pw) = pairwise.filter(|_| obstacles.is_empty()) {
        let term = pw.form.term;
        let mut f = Vector::<D>::zeros();
        if squares.is_empty() {
            for (n, b) in scratch.iter().zip(bound_ids) {
                f += n.offset * term.scale(n.offset.norm_squared(), &pw.constants[b as usize]);
            }
        } else {
            // The agent's half-edges' squared bounds, streamed: the same
            // constants as the table's.
            squares.each(formation, formation.span(k, k + 1), |i, sq| {
                let n = &scratch[i];
                f += n.offset * term.scale(n.offset.norm_squared(), &term.constants_of_squares(sq));
            });
        }
        return dynamics.saturate(combine(
            &to_target,
            formation.standoffs()[k],
            &target_velocity,
            &f,
            pw.form.target_gain,
            pw.form.formation_gain,
        ));
    }
    for (slot, b) in scratch.iter_mut().zip(bound_ids) {
        slot.bounds = table[b as usize];
    }
    let obs = Observation {
        to_target,
        target_velocity,
        standoff: formation.standoffs()[k],
        neighbours: &scratch[..nbrs.len()],
        obstacles: &obstacle_scratch[..obstacles.len()],
    };
    dynamics.saturate(law.command(&obs))
}

/// The squared bounds `(r_lo², r_hi², r²)` (m²) that noisy decides read
/// as a stream when the formation's bounds stream
/// ([`crate::edge_once::streams_bounds`]), or none (`squares` empty).
///
/// When the edges are grouped by tile ([`LocalTiles::of`]) they are in
/// edge order, 24 B per edge, and each half-edge reads its edge's through
/// its signed edge index: the edges a tile's agents hold are then close
/// to one another. Otherwise each half-edge holds its own copy in CSR
/// order, 48 B per edge, so that scattered edges still read as a stream.
/// Either way a half-edge gets the squares of its edge's bounds, so the
/// same bits.
#[derive(Clone, Copy)]
struct HalfSquares<'s> {
    squares: &'s [(f64, f64, f64)],
    by_edge: bool,
}

impl HalfSquares<'_> {
    /// No stream: the decides read the law's table of constants.
    const NONE: Self = Self {
        squares: &[],
        by_edge: false,
    };

    fn is_empty(&self) -> bool {
        self.squares.is_empty()
    }

    /// `f(i, squares)` for the half-edges `h.start + i` of `h` (CSR order),
    /// in turn.
    #[inline(always)]
    fn each(
        &self,
        formation: &Formation,
        h: std::ops::Range<usize>,
        mut f: impl FnMut(usize, (f64, f64, f64)),
    ) {
        if self.by_edge {
            for (i, &e) in formation.signed_half_edges()[h].iter().enumerate() {
                f(i, self.squares[(e & !SIGN) as usize]);
            }
        } else {
            for (i, &sq) in self.squares[h].iter().enumerate() {
                f(i, sq);
            }
        }
    }
}

/// Agents per tile of [`decide_tiles`]; chunks of fewer agents (small
/// formations) decide agent by agent instead.
const TILE_AGENTS: usize = 64;
/// Half-edges per tile of [`decide_tiles`] (a multiple of [`crate::edge_once::LANES`]).
const TILE_HALF: usize = 256;
const _: () = assert!(TILE_HALF % crate::edge_once::LANES == 0);

/// A tile's measurements: per half-edge the true offset (replaced by the
/// measured one), its squared length and its draws, with the barrier's
/// inputs and results; per agent the same for the target, the measured
/// target velocity and the command.
struct MeasuredTile<const D: usize, W> {
    x: [Vector<D>; TILE_HALF],
    s: [f64; TILE_HALF],
    w: [W; TILE_HALF],
    g: Tile<TILE_HALF>,
    to_target: [Vector<D>; TILE_AGENTS],
    st: [f64; TILE_AGENTS],
    wt: [W; TILE_AGENTS],
    velocity: [Vector<D>; TILE_AGENTS],
    u: [Vector<D>; TILE_AGENTS],
}

/// The saturated commands `cmds` of the agents `k0..k0 + cmds.len()` under
/// a pairwise law, without a filter or obstacles, a tile of up to
/// [`TILE_AGENTS`] agents and [`TILE_HALF`] half-edges at a time:
///
/// ```text
/// draws:     each agent in turn takes its draws from its own stream of
///            the decide's `key`, in the order decide_agent takes them
///            (target, target velocity, neighbours)
/// measure:   every offset of the tile becomes its measurement, in lanes
/// barrier:   g(|x̃_kj|²) for every half-edge of the tile, in lanes
/// sum:       u_k = sat(ṽ_T - (K_T (|x̃_kT|² - R_k²) x̃_kT + K Σ_j g x̃_kj))
/// ```
///
/// The same operations on each value as [`decide_agent`], so the same bits;
/// only their order across agents changes. An agent with more than
/// [`TILE_HALF`] neighbours decides alone, through [`decide_agent`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn decide_tiles<const D: usize, L: Law<D>, M: MeasurementModel<D>, Y: AgentDynamics<D>>(
    formation: &Formation,
    law: &L,
    pw: &PairwiseTable,
    sensing: &M,
    dynamics: &Y,
    positions: &[Vector<D>],
    k0: usize,
    (xt, vt): (Vector<D>, Vector<D>),
    cmds: &mut [Vector<D>],
    key: M::Key,
    chatter: &mut [f64],
    accumulate: bool,
    scratch: &mut [NeighbourObservation<D>],
    table: &[EdgeBounds],
    half_squares: HalfSquares<'_>,
) {
    let standoffs = formation.standoffs();
    let (kt, kf) = (pw.form.target_gain, pw.form.formation_gain);
    let mut t = MeasuredTile::<D, M::Draw> {
        x: [Vector::zeros(); TILE_HALF],
        s: [0.0; TILE_HALF],
        w: [M::Draw::default(); TILE_HALF],
        g: Tile::new(),
        to_target: [Vector::zeros(); TILE_AGENTS],
        st: [0.0; TILE_AGENTS],
        wt: [M::Draw::default(); TILE_AGENTS],
        velocity: [Vector::zeros(); TILE_AGENTS],
        u: [Vector::zeros(); TILE_AGENTS],
    };
    let n = cmds.len().min(chatter.len());
    // A tile's agents' first half-edges, from the tile's first: agent
    // `k0 + i + a` holds `at[a]..at[a + 1]`, read from the formation once.
    let mut at = [0usize; TILE_AGENTS + 1];
    let mut i = 0;
    while i < n {
        let h0 = formation.offset(k0 + i);
        let mut e = i;
        while e < n && e - i < TILE_AGENTS {
            let next = formation.offset(k0 + e + 1) - h0;
            if next > TILE_HALF {
                break;
            }
            e += 1;
            at[e - i] = next;
        }
        if e == i {
            let k = k0 + i;
            let old = cmds[i];
            cmds[i] = decide_agent(
                formation,
                law,
                Some(pw),
                sensing,
                dynamics,
                positions,
                k,
                xt,
                vt,
                &mut sensing.stream(key, k),
                scratch,
                None,
                &[],
                &mut [],
                table,
                half_squares,
            );
            if accumulate {
                chatter[i] += (cmds[i] - old).norm_squared();
            }
            i += 1;
            continue;
        }
        let (na, m) = (e - i, at[e - i]);
        // The true offsets first, then the draws: the draws' loop holds
        // nothing but each stream's chain.
        let (ids, hx, hs) = (
            formation.neighbour_ids_from(k0 + i, k0 + e),
            &mut t.x[..m],
            &mut t.s[..m],
        );
        for (a, ((tx, ts), p)) in t.to_target[..na]
            .iter_mut()
            .zip(&mut t.st[..na])
            .zip(&positions[k0 + i..k0 + e])
            .enumerate()
        {
            let x = p - xt;
            *tx = x;
            *ts = x.norm_squared();
            let r = at[a]..at[a + 1];
            for ((x, s), j) in hx[r.clone()].iter_mut().zip(&mut hs[r.clone()]).zip(ids.slice(r)) {
                *x = p - positions[j as usize];
                *s = x.norm_squared();
            }
        }
        for a in 0..na {
            let k = k0 + i + a;
            let stream = &mut sensing.stream(key, k);
            t.wt[a] = sensing.draw_relative(stream, t.st[a]);
            t.velocity[a] = sensing.target_velocity(stream, vt);
            let r = at[a]..at[a + 1];
            for (w, &s) in t.w[r.clone()].iter_mut().zip(&t.s[r]) {
                *w = sensing.draw_relative(stream, s);
            }
        }
        sensing.apply_relative(&mut t.to_target[..na], &t.st[..na], &t.wt[..na]);
        sensing.apply_relative(&mut t.x[..m], &t.s[..m], &t.w[..m]);
        if half_squares.is_empty() {
            // The tile's half-edges in CSR order.
            for (h, b) in formation.neighbour_bound_ids_from(k0 + i, k0 + e).enumerate() {
                t.g.set(h, t.x[h].norm_squared(), &pw.constants[b as usize]);
            }
        } else {
            // The tile's half-edges in CSR order, their bounds a stream.
            half_squares.each(formation, h0..h0 + m, |h, sq| {
                let k = pw.form.term.constants_of_squares(sq);
                t.g.set(h, t.x[h].norm_squared(), &k);
            });
        }
        scale_tile(pw.form.term, &mut t.g, m);
        for a in 0..na {
            let k = k0 + i + a;
            let mut f = Vector::<D>::zeros();
            for h in at[a]..at[a + 1] {
                f += t.x[h] * t.g.s[h];
            }
            t.u[a] = combine(&t.to_target[a], standoffs[k], &t.velocity[a], &f, kt, kf);
        }
        dynamics.saturate_all(&mut t.u[..na]);
        for ((c, z), u) in cmds[i..e].iter_mut().zip(&mut chatter[i..e]).zip(&t.u[..na]) {
            if accumulate {
                *z += (*u - *c).norm_squared();
            }
            *c = *u;
        }
        i = e;
    }
}

impl<'a, const D: usize, T, L, M, Y> Simulator<'a, D, T, L, M, Y>
where
    T: TargetMotion<D>,
    L: Law<D>,
    M: MeasurementModel<D>,
    Y: AgentDynamics<D>,
{
    /// Allocates the run's state with agents at rest at `initial` (m).
    /// Large formations step in parallel ([`PARALLEL_MIN_AGENTS`]).
    pub fn new(sys: System<'a, D, T, L, M, Y>, initial: &[Vector<D>]) -> Result<Self, SimError> {
        let n = sys.formation.len();
        if initial.len() != n {
            return Err(SimError::InitialPositions {
                expected: n,
                got: initial.len(),
            });
        }
        let max_degree = (0..n)
            .map(|k| sys.formation.neighbours(k).len())
            .max()
            .unwrap_or(0);
        let blank = NeighbourObservation {
            offset: Vector::zeros(),
            bounds: BLANK_BOUNDS,
        };
        let form = sys.law.pairwise();
        let edge_once = if sys.sensing.is_exact() && form.is_some() {
            EdgeOnce::new(sys.formation)
        } else {
            None
        };
        // The law's constants per distinct bounds: built below
        // (`constants_for_the_path`) unless every read streams the bounds.
        let pairwise = form.map(PairwiseTable::empty);
        let noisy_tiles = if Self::observes_noisy_tiles(&sys) {
            LocalTiles::of(sys.formation)
        } else {
            None
        };
        let squares_by_edge = Self::squares_by_edge(
            &sys,
            noisy_tiles.is_some() || LocalTiles::of(sys.formation).is_some(),
        );
        let half_squares = if !Self::streams_half_edges(&sys) {
            Vec::new()
        } else if squares_by_edge {
            bound_squares(sys.formation, sys.formation.edge_bound_ids().iter().copied())
        } else {
            bound_squares(sys.formation, sys.formation.half_edge_bound_ids())
        };
        let mut s = Self {
            extra: initial.iter().map(|&p| sys.dynamics.at_rest(p)).collect(),
            positions: initial.to_vec(),
            commands: vec![Vector::zeros(); n],
            decides: 0,
            scratch: vec![vec![blank; max_degree]; n.div_ceil(CHUNK).max(1)],
            measured_target: Vec::new(),
            measured_neighbours: Vec::new(),
            lyapunov: sys.law.lyapunov(),
            parallel: n >= PARALLEL_MIN_AGENTS,
            pairwise,
            half_squares,
            squares_by_edge,
            edge_once,
            use_edge_once: sys.formation.edges().len() >= EDGE_ONCE_MIN_EDGES,
            noisy_tiles,
            use_noisy_tiles: true,
            proximity: true,
            filter: None,
            chatter: vec![0.0; n],
            chatter_samples: 0,
            last_decide: None,
            obstacles: &[],
            obstacle_scratch: vec![Vec::new(); n.div_ceil(CHUNK).max(1)],
            reshape: None,
            sys,
        };
        s.constants_for_the_path();
        Ok(s)
    }

    /// Formation changes on the fly ([`crate::reshape`]): from the next
    /// decide on, every agent steers by the bounds `reshape` gives at the
    /// decide's time plus `lead` (s; the control period for sampled
    /// control, see the module docs there), and a sampled run's metrics
    /// check every instant against the bounds in force then. The
    /// formation must be the one [`Reshape::new`] returned. A run with
    /// changes takes the per-agent path, and does not evaluate W (its
    /// level sets move with the bounds).
    pub fn set_reshape(&mut self, reshape: &'a Reshape, lead: f64) {
        let table = self.sys.formation.bound_table().to_vec();
        assert_eq!(
            table.len(),
            reshape.len(),
            "the formation is not the one the schedule was built for"
        );
        // W's level sets move with the bounds: it is not evaluated.
        self.lyapunov = None;
        self.reshape = Some(LiveBounds {
            schedule: reshape,
            table,
            lead,
            at: None,
        });
        self.constants_for_the_path();
    }

    /// Builds the table of the law's edge constants unless the path the
    /// run takes reads every edge's or half-edge's bounds as a stream
    /// (see [`PairwiseTable::empty`]): the edge-once path of a formation
    /// whose bounds stream, or a noisy run with its half-edges' squared
    /// bounds and no moving bounds. Called whenever the path may change.
    fn constants_for_the_path(&mut self) {
        let streamed = if self.edge_once() {
            self.edge_once.as_ref().is_some_and(|eo| eo.streams())
        } else {
            !self.half_squares.is_empty() && self.reshape.is_none()
        };
        if !streamed {
            if let Some(pw) = self.pairwise.as_mut() {
                pw.ensure(self.sys.formation);
            }
        }
    }

    /// Brings the bounds the agents steer by to decide time `t` (s), and
    /// a pairwise law's constants with them.
    fn move_bounds(&mut self, t: f64) {
        let Some(live) = self.reshape.as_mut() else {
            return;
        };
        let now = t + live.lead;
        // Between changes the table (and the constants) already hold.
        if live
            .at
            .is_some_and(|t0| t0 <= now && live.schedule.constant_between(t0, now))
        {
            return;
        }
        live.at = Some(now);
        live.schedule.bounds_at(now, &mut live.table);
        if let Some(pw) = self.pairwise.as_mut() {
            for (c, b) in pw.constants.iter_mut().zip(&live.table) {
                *c = pw.form.term.constants(b);
            }
        }
    }

    /// Turns measurement filtering ([`crate::filter`]) on with `filter`,
    /// or off with `None` (the default): every agent's law then sees its
    /// filtered measurements. The tracks start at the next decide. A
    /// filtered run takes the per-agent path (never the edge-once one).
    pub fn set_filter(&mut self, filter: Option<MeasurementFilter>) {
        self.last_decide = None;
        self.filter = filter.map(|filter| {
            let f = self.sys.formation;
            let n = f.len();
            let tracks = (0..n.div_ceil(CHUNK).max(1))
                .map(|c| {
                    let (a, b) = ((c * CHUNK).min(n), ((c + 1) * CHUNK).min(n));
                    vec![Track::default(); f.span(a, b).len()]
                })
                .collect();
            FilterState {
                filter,
                targets: vec![TargetTrack::default(); n],
                tracks,
            }
        });
        self.constants_for_the_path();
    }

    /// Static obstacles ([`crate::obstacle`]): every agent measures its
    /// offset to each with its own noise (after its neighbours, so a run
    /// without obstacles draws as before) and its law adds their pushes.
    /// A run with obstacles takes the per-agent path.
    pub fn set_obstacles(&mut self, sites: &'a [ObstacleSite<D>]) {
        self.obstacles = sites;
        let blank = |site: &'a ObstacleSite<D>| ObstacleObservation {
            offset: Vector::zeros(),
            obstacle: &site.obstacle,
        };
        for s in &mut self.obstacle_scratch {
            *s = sites.iter().map(blank).collect();
        }
        self.constants_for_the_path();
    }

    /// The smallest distance of any agent from any obstacle's keep-out
    /// disc at the current positions (m); infinite without obstacles.
    fn obstacle_margin_now(&self) -> f64 {
        let mut m = f64::INFINITY;
        for p in &self.positions {
            for site in self.obstacles {
                m = m.min((p - site.center).norm() - site.obstacle.keep_out);
            }
        }
        m
    }

    /// Each agent's command chatter so far (m/s), as in
    /// [`Report::command_chatter`].
    pub fn command_chatter(&self) -> Vec<f64> {
        let n = self.chatter_samples.max(1) as f64;
        self.chatter.iter().map(|s| (s / n).sqrt()).collect()
    }

    /// Forces serial (`false`) or parallel (`true`) stepping; the results
    /// are the same bits either way.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    /// Turns the edge-once evaluation of exact-measurement pairwise laws on
    /// (the default from [`EDGE_ONCE_MIN_EDGES`] edges) or off, which makes
    /// every agent evaluate its own observation (the same bits as
    /// [`Law::command`] on it); the results are the same bits either way.
    pub fn set_edge_once(&mut self, on: bool) {
        self.use_edge_once = on;
        self.constants_for_the_path();
    }

    /// Turns the noisy path's single pass ([`Self::noisy_tiles`]) on, the
    /// default, or off, which decides first and then runs the metrics'
    /// passes ([`Metrics::observe`]); the results are the same bits either
    /// way.
    pub fn set_noisy_tiles(&mut self, on: bool) {
        self.use_noisy_tiles = on;
    }

    /// Whether a sampled run's noisy decides and the metrics' edge and
    /// agent passes are one pass, tile by tile of
    /// [`crate::edge_once::LOCAL_AGENTS`] agents: each tile updates the
    /// statistics of the edges it owns (from the true positions), decides
    /// its agents from their noisy measurements, then takes their command
    /// statistics and their distances to the target, while the triangle
    /// and proximity pass runs beside it. Noisy measurements, a pairwise
    /// law, at least 64 agents, no filter, obstacles or moving bounds, and
    /// edges grouped by tile as for [`Self::edge_terms_in_tiles`]. The same
    /// bits as the separate passes.
    pub fn noisy_tiles(&self) -> bool {
        self.use_noisy_tiles && self.noisy_tiles.is_some() && self.unadorned()
    }

    /// Whether the run has no filter, obstacles or moving bounds, as the
    /// edge-once path and the noisy tiles' single pass need.
    fn unadorned(&self) -> bool {
        self.filter.is_none() && self.obstacles.is_empty() && self.reshape.is_none()
    }

    /// Whether `sys` has what [`Self::noisy_tiles`] asks of the system:
    /// noisy measurements, a pairwise law and at least [`TILE_AGENTS`]
    /// agents.
    fn observes_noisy_tiles(sys: &System<'a, D, T, L, M, Y>) -> bool {
        !sys.sensing.is_exact() && sys.law.pairwise().is_some() && sys.formation.len() >= TILE_AGENTS
    }

    /// Turns the metrics' proximity pass (closest approach of two agents,
    /// edge crossings) on, the default, or off: see
    /// [`Metrics::set_proximity`]. Everything else is the same bits.
    pub fn set_proximity(&mut self, on: bool) {
        self.proximity = on;
    }

    /// Whether commands come from the edge-once path (see [`crate::edge_once`]).
    pub fn edge_once(&self) -> bool {
        self.use_edge_once && self.edge_once.is_some() && self.unadorned()
    }

    /// Whether the edge-once path keeps its edge terms tile by tile
    /// rather than in an array of one per edge: the formation's edge list
    /// is in at most [`crate::edge_once::MAX_SEGMENTS`] segments by the
    /// tile of [`crate::edge_once::LOCAL_AGENTS`] agents their `a` end is
    /// in, each tile owning at most [`crate::edge_once::LOCAL_EDGES`] of
    /// them ([`crate::edge_once::LocalTiles`]; generated formations and
    /// edge lists sorted by their first agent are one segment). 8·D B less
    /// per edge, the same bits.
    pub fn edge_terms_in_tiles(&self) -> bool {
        self.edge_once() && self.edge_once.as_ref().is_some_and(|eo| eo.tiles().is_some())
    }

    /// True agent positions (m).
    pub fn positions(&self) -> &[Vector<D>] {
        &self.positions
    }

    /// Whether the squared bounds the noisy decides stream are in edge
    /// order ([`HalfSquares`]): they stream, and the edges are `grouped`
    /// by tile ([`LocalTiles::of`]).
    fn squares_by_edge(sys: &System<'a, D, T, L, M, Y>, grouped: bool) -> bool {
        Self::streams_half_edges(sys) && grouped
    }

    /// Whether noisy tiles read each half-edge's squared bounds as a
    /// stream: noisy measurements, a pairwise law, and bounds that stream
    /// ([`crate::edge_once::streams_bounds`]).
    fn streams_half_edges(sys: &System<'a, D, T, L, M, Y>) -> bool {
        !sys.sensing.is_exact()
            && sys.law.pairwise().is_some()
            && crate::edge_once::streams_bounds(sys.formation)
    }

    /// Bytes of memory this run's state holds, beyond the formation and the
    /// metrics: per agent its position, command, extra dynamics state
    /// and chatter; the scratch lists; the edge-once terms; the streamed squared bounds
    /// (per edge or per half-edge) if any; the law's edge constants; the filter's tracks and the moving bounds'
    /// table if on. (The buffers of measured distances, allocated when a
    /// recorder asks for them, are not counted.)
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.positions.len() * (2 * size_of::<Vector<D>>() + size_of::<Y::Extra>() + 8)
            + self
                .scratch
                .iter()
                .map(|s| s.len() * size_of::<NeighbourObservation<D>>())
                .sum::<usize>()
            + self
                .obstacle_scratch
                .iter()
                .map(|s| s.len() * size_of::<ObstacleObservation<'a, D>>())
                .sum::<usize>()
            + self.edge_once.as_ref().map_or(0, |e| e.memory_bytes())
            + self.half_squares.len() * size_of::<(f64, f64, f64)>()
            + self.noisy_tiles.as_ref().map_or(0, |t| t.bytes())
            + self.pairwise.as_ref().map_or(0, |p| p.memory_bytes())
            + self.filter.as_ref().map_or(0, |f| {
                f.targets.len() * size_of::<TargetTrack<D>>()
                    + f.tracks.iter().map(|t| t.len()).sum::<usize>() * size_of::<Track<D>>()
            })
            + self
                .reshape
                .as_ref()
                .map_or(0, |r| r.table.len() * size_of::<EdgeBounds>())
    }

    /// What a simulator of `sys` would hold and how it would step after
    /// [`Self::new`], [`Self::set_filter`] (with a filter if `filter`),
    /// [`Self::set_obstacles`] with `obstacles` sites and
    /// [`Self::set_reshape`] (if `reshape`): its [`Self::memory_bytes`] and
    /// [`Self::edge_once`], from the formation's sizes alone, without
    /// allocating any of it.
    pub fn plan(sys: &System<'a, D, T, L, M, Y>, filter: bool, obstacles: usize, reshape: bool) -> Plan {
        use std::mem::size_of;
        let f = sys.formation;
        let (n, e) = (f.len(), f.edges().len());
        let chunks = n.div_ceil(CHUNK).max(1);
        let max_degree = f.max_degree();
        let pairwise = sys.law.pairwise().is_some();
        let edge_once = sys.sensing.is_exact() && pairwise && EdgeOnce::<D>::fits(f);
        // Whether the run steps edge-once (and then reads no table of the
        // law's constants if the bounds stream).
        let edge_once_only = edge_once && e >= EDGE_ONCE_MIN_EDGES && !filter && obstacles == 0 && !reshape;
        // The edges' tiles if they are grouped by tile (looked for only
        // where a path reads them), and the noisy one pass's if it applies.
        let grouped = (edge_once || Self::observes_noisy_tiles(sys) || Self::streams_half_edges(sys))
            .then(|| LocalTiles::of(f))
            .flatten();
        let noisy_tiles = grouped.as_ref().filter(|_| Self::observes_noisy_tiles(sys));
        let footprint = Footprint {
            agents: n * (2 * size_of::<Vector<D>>() + size_of::<Y::Extra>() + 8)
                + if filter {
                    n * size_of::<TargetTrack<D>>()
                } else {
                    0
                },
            edges: if edge_once {
                EdgeOnce::<D>::planned_bytes(f)
            } else {
                0
            } + if pairwise
                && !if edge_once_only {
                    crate::edge_once::streams_bounds(f)
                } else {
                    Self::streams_half_edges(sys) && !reshape
                } {
                PairwiseTable::planned_bytes(f.bound_table().len())
            } else {
                0
            } + if !Self::streams_half_edges(sys) {
                0
            } else if grouped.is_some() {
                e * size_of::<(f64, f64, f64)>()
            } else {
                f.half_edges().len() * size_of::<(f64, f64, f64)>()
            } + noisy_tiles.map_or(0, |t| t.bytes())
                + if filter {
                    f.half_edges().len() * size_of::<Track<D>>()
                } else {
                    0
                }
                + if reshape {
                    std::mem::size_of_val(f.bound_table())
                } else {
                    0
                },
            other: chunks * max_degree * size_of::<NeighbourObservation<D>>()
                + chunks * obstacles * size_of::<ObstacleObservation<'a, D>>(),
        };
        let edge_once = edge_once_only;
        let tiles = !sys.sensing.is_exact() && !filter && obstacles == 0 && !reshape;
        let noisy_tiles = tiles && noisy_tiles.is_some();
        let squares_by_edge = Self::squares_by_edge(sys, grouped.is_some());
        Plan {
            footprint,
            edge_once,
            bounds_stream: (edge_once && crate::edge_once::streams_bounds(f))
                || (tiles && Self::streams_half_edges(sys)),
            terms_in_tiles: edge_once && grouped.is_some(),
            noisy_tiles,
            squares_by_edge,
            hands_metrics_squares: edge_once || (noisy_tiles && squares_by_edge),
        }
    }

    /// The commands of the last [`Self::decide`] (m/s).
    pub fn commands(&self) -> &[Vector<D>] {
        &self.commands
    }

    /// Replaces agent `k`'s command of the last [`Self::decide`] with `u`
    /// (m/s), saturated as the dynamics saturate every command: an agent
    /// driven by a controller of the caller's own beside the law's agents.
    /// The next [`Self::advance`] holds it.
    pub fn set_command(&mut self, k: usize, u: Vector<D>) {
        self.commands[k] = self.sys.dynamics.saturate(u);
    }

    /// Steps 1 and 2 at time `t` (s): every agent measures and decides.
    /// With a filter on, a decide at a time not after the last one starts
    /// the tracks afresh.
    #[inline]
    pub fn decide(&mut self, t: f64) {
        let (xt, vt) = self.sys.target.state(t);
        self.decide_with(t, xt, vt);
    }

    /// Counts a decide at `t` (s): whether it adds to the chatter (a
    /// decide after the first) and the key of its random streams.
    fn begin_decide(&mut self, t: f64) -> (bool, M::Key) {
        let accumulate = self.last_decide.is_some();
        self.last_decide = Some(t);
        self.chatter_samples += accumulate as usize;
        let key = self.sys.sensing.decide_key(self.decides);
        self.decides += 1;
        (accumulate, key)
    }

    /// The time since the last decide (s) and whether the tracks start now.
    fn filter_clock(&self, t: f64) -> (f64, bool) {
        match self.last_decide {
            Some(t0) if t > t0 => (t - t0, false),
            _ => (0.0, true),
        }
    }

    #[inline]
    fn decide_with(&mut self, t: f64, xt: Vector<D>, vt: Vector<D>) {
        let (dt, first) = self.filter_clock(t);
        let (accumulate, key) = self.begin_decide(t);
        if self.edge_once() {
            return self.decide_edge_once(xt, vt, accumulate);
        }
        debug_assert!(self
            .pairwise
            .as_ref()
            .is_none_or(|pw| pw.has_constants(self.sys.formation)
                || (!self.half_squares.is_empty() && self.reshape.is_none())));
        self.move_bounds(t);
        let sys = self.sys;
        let positions = &self.positions;
        let pairwise = self.pairwise.as_ref();
        let table = self
            .reshape
            .as_ref()
            .map_or(sys.formation.bound_table(), |r| &r.table[..]);
        let formation = sys.formation;
        let obstacles = self.obstacles;
        // Moving bounds update the table's constants, not the stream.
        let half_squares = if self.reshape.is_none() {
            HalfSquares {
                squares: &self.half_squares,
                by_edge: self.squares_by_edge,
            }
        } else {
            HalfSquares::NONE
        };
        let chunk =
            |c: usize,
             cmds: &mut [Vector<D>],
             (scratch, oscratch): (&mut [NeighbourObservation<D>], &mut [ObstacleObservation<'a, D>]),
             chatter: &mut [f64],
             filter: Option<(&MeasurementFilter, &mut [TargetTrack<D>], &mut [Track<D>])>| {
                let k0 = c * CHUNK;
                let base = formation.offset(k0);
                if let Some(pw) = pairwise.filter(|_| filter.is_none() && obstacles.is_empty()) {
                    if cmds.len() >= TILE_AGENTS {
                        return decide_tiles(
                            sys.formation,
                            sys.law,
                            pw,
                            sys.sensing,
                            sys.dynamics,
                            positions,
                            k0,
                            (xt, vt),
                            cmds,
                            key,
                            chatter,
                            accumulate,
                            scratch,
                            table,
                            half_squares,
                        );
                    }
                }
                let mut filter = filter;
                for (i, u) in cmds.iter_mut().enumerate() {
                    let k = k0 + i;
                    let old = *u;
                    let af = filter.as_mut().map(|(f, targets, tracks)| {
                        (
                            AgentFilter {
                                filter: f,
                                target: &mut targets[i],
                                tracks: &mut tracks
                                    [formation.offset(k) - base..formation.offset(k + 1) - base],
                                dt,
                                first,
                            },
                            old,
                        )
                    });
                    *u = decide_agent(
                        sys.formation,
                        sys.law,
                        pairwise,
                        sys.sensing,
                        sys.dynamics,
                        positions,
                        k,
                        xt,
                        vt,
                        &mut sys.sensing.stream(key, k),
                        scratch,
                        af,
                        obstacles,
                        oscratch,
                        table,
                        half_squares,
                    );
                    if accumulate {
                        chatter[i] += (*u - old).norm_squared();
                    }
                }
            };
        match (self.parallel, self.filter.as_mut()) {
            (true, None) => self
                .commands
                .par_chunks_mut(CHUNK)
                .zip(
                    self.scratch
                        .par_iter_mut()
                        .zip(self.obstacle_scratch.par_iter_mut()),
                )
                .zip(self.chatter.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(c, ((cmds, (scratch, oscratch)), chatter))| {
                    chunk(c, cmds, (scratch, oscratch), chatter, None)
                }),
            (true, Some(fs)) => {
                let f = &fs.filter;
                self.commands
                    .par_chunks_mut(CHUNK)
                    .zip(
                        self.scratch
                            .par_iter_mut()
                            .zip(self.obstacle_scratch.par_iter_mut()),
                    )
                    .zip(self.chatter.par_chunks_mut(CHUNK))
                    .zip(fs.targets.par_chunks_mut(CHUNK))
                    .zip(fs.tracks.par_iter_mut())
                    .enumerate()
                    .for_each(
                        |(c, ((((cmds, (scratch, oscratch)), chatter), targets), tracks))| {
                            chunk(c, cmds, (scratch, oscratch), chatter, Some((f, targets, tracks)))
                        },
                    )
            }
            (false, filter) => {
                // One chunk list each when serial: chunk c's agents are
                // c * CHUNK.., its tracks its own list.
                let (cmds, chatter) = (&mut self.commands, &mut self.chatter);
                let scratch = &mut self.scratch[0];
                let oscratch = &mut self.obstacle_scratch[0];
                match filter {
                    None => chunk(0, cmds, (scratch, oscratch), chatter, None),
                    Some(fs) => {
                        let f = &fs.filter;
                        let n = cmds.len();
                        for (c, tracks) in fs.tracks.iter_mut().enumerate() {
                            let r = (c * CHUNK).min(n)..((c + 1) * CHUNK).min(n);
                            chunk(
                                c,
                                &mut cmds[r.clone()],
                                (&mut *scratch, &mut *oscratch),
                                &mut chatter[r.clone()],
                                Some((f, &mut fs.targets[r], tracks)),
                            );
                        }
                    }
                }
            }
        }
    }

    /// The edge-once decide: edge terms, then every agent's sum.
    #[inline]
    fn decide_edge_once(&mut self, xt: Vector<D>, vt: Vector<D>, accumulate: bool) {
        let eo = self.edge_once.as_mut().expect("edge-once state");
        let pw = self.pairwise.as_ref().expect("a pairwise law");
        if eo.tiles().is_some() {
            let out = LocalOut {
                commands: &mut self.commands,
                chatter: &mut self.chatter,
                max2: None,
                acc: None,
            };
            let inp = LocalInputs {
                f: self.sys.formation,
                eo,
                pw,
                dynamics: self.sys.dynamics,
                positions: &self.positions,
                parallel: self.parallel,
                target: (xt, vt),
                accumulate,
                target_below: -1.0,
            };
            local_pass(inp, out, None);
            return;
        }
        edge_pass(self.sys.formation, &self.positions, eo, pw, self.parallel, None);
        let mut agents = Agents {
            positions: &mut self.positions,
            extra: &mut self.extra,
            commands: &mut self.commands,
            chatter: &mut self.chatter,
            accumulate,
        };
        agents.pass(&self.sys, eo, pw, self.parallel, xt, vt, None, -1.0, None);
    }

    /// One instant of the edge-once path with its metrics: the edge pass
    /// (terms and edge statistics from the same squared distances) beside
    /// the triangle pass, then the agent pass with the command statistics,
    /// advancing the agents by `advance` (s) if given. The same bits as
    /// decide, [`Metrics::observe`] and [`Self::advance`] in turn.
    #[allow(clippy::too_many_arguments)]
    fn step_observed(
        &mut self,
        metrics: &mut Metrics,
        t: f64,
        xt: Vector<D>,
        vt: Vector<D>,
        applied: bool,
        advance: Option<f64>,
    ) -> Passes {
        // Exact measurements: the decide's key draws nothing.
        let (accumulate, _) = self.begin_decide(t);
        let parallel = self.parallel;
        let f = self.sys.formation;
        let p = metrics.parts(t);
        let (first, watching, closest2, target2) = (p.first, p.watching, p.closest2, p.target2);
        let (signs, prox) = (p.signs, p.proximity);
        let ob = Observed {
            acc: p.edges,
            ledger: p.ledger,
            at: PassAt {
                t,
                dt: p.dt,
                closest2,
            },
        };
        let eo = self.edge_once.as_mut().expect("edge-once state");
        let pw = self.pairwise.as_ref().expect("a pairwise law");
        let positions = &self.positions;
        let mut order = |par: bool| order_pass(par, f, positions, signs, prox, (first, watching, closest2));
        let (r, edges_finite, edge, triangle, found) = if let Some(tiles) = eo.tiles() {
            // The tiles keep their own terms: commands and edge statistics
            // in one pass beside the triangle pass, then the advance.
            let out = LocalOut {
                commands: &mut self.commands,
                chatter: &mut self.chatter,
                max2: applied.then_some(p.max_command2),
                acc: Some(segment_slices(ob.acc, tiles)),
            };
            let inp = |parallel: bool| LocalInputs {
                f,
                eo: &*eo,
                pw,
                dynamics: self.sys.dynamics,
                positions,
                parallel,
                target: (xt, vt),
                accumulate,
                target_below: target2,
            };
            let observer = Some((ob.ledger, ob.at));
            let local = |par: bool| local_pass(inp(par), out, observer);
            let ((r, edges_finite, edge), (triangle, found)) = if parallel {
                rayon::join(|| local(true), || order(true))
            } else {
                (local(false), order(false))
            };
            // A non-finite distance stops the run before the agents move.
            if let Some(dt) = advance.filter(|_| edges_finite) {
                self.advance(dt);
            }
            (r, edges_finite, edge, triangle, found)
        } else {
            let ((edges_finite, edge), (triangle, found)) = if parallel {
                rayon::join(|| edge_pass(f, positions, eo, pw, true, Some(ob)), || order(true))
            } else {
                (edge_pass(f, positions, eo, pw, false, Some(ob)), order(false))
            };
            let mut agents = Agents {
                positions: &mut self.positions,
                extra: &mut self.extra,
                commands: &mut self.commands,
                chatter: &mut self.chatter,
                accumulate,
            };
            let max2 = applied.then_some(p.max_command2);
            let advance = advance.filter(|_| edges_finite);
            let r = agents.pass(&self.sys, eo, pw, parallel, xt, vt, max2, target2, advance);
            (r, edges_finite, edge, triangle, found)
        };
        r.passes(applied, edges_finite, edge, (triangle, found))
    }

    /// One instant of the noisy path with its metrics ([`Self::noisy_tiles`]):
    /// the tiles' decides with the edge, command and target statistics,
    /// beside the triangle and proximity pass. The same bits as
    /// [`Self::decide`] and [`Metrics::observe`] in turn.
    fn step_observed_noisy(
        &mut self,
        metrics: &mut Metrics,
        t: f64,
        xt: Vector<D>,
        vt: Vector<D>,
        applied: bool,
    ) -> Passes {
        let (accumulate, key) = self.begin_decide(t);
        // The edges' squared bounds from the decides' stream when it is in
        // edge order, else from the metrics' own.
        let stream = if self.squares_by_edge {
            &self.half_squares[..]
        } else {
            metrics.ensure_squares();
            &[]
        };
        let (parallel, sys) = (self.parallel, self.sys);
        let f = sys.formation;
        let p = metrics.parts(t);
        let (first, watching, closest2, target2) = (p.first, p.watching, p.closest2, p.target2);
        let (signs, prox, ledger) = (p.signs, p.proximity, p.ledger);
        let positions = &self.positions;
        let tiles = self.noisy_tiles.as_ref().expect("the noisy tiles");
        let edges = EdgeRanges::new(f, (p.bound2, stream), positions, (t, p.dt, closest2));
        let mut order = |par: bool| order_pass(par, f, positions, signs, prox, (first, watching, closest2));
        let out = LocalOut {
            commands: &mut self.commands,
            chatter: &mut self.chatter,
            max2: applied.then_some(p.max_command2),
            acc: Some(segment_slices(p.edges, tiles)),
        };
        let n = out.commands.len();
        let pass = NoisyPass {
            formation: f,
            law: sys.law,
            pw: self.pairwise.as_ref().expect("a pairwise law"),
            sensing: sys.sensing,
            dynamics: sys.dynamics,
            positions,
            target: (xt, vt),
            key,
            accumulate,
            table: f.bound_table(),
            half_squares: HalfSquares {
                squares: &self.half_squares,
                by_edge: self.squares_by_edge,
            },
            tiles,
            edges,
            ledger,
            target_below: target2,
        };
        let scratch = &mut self.scratch[..];
        let ((r, (edges_finite, edge, fresh)), (triangle, found)) = if parallel {
            rayon::join(|| pass.split(0, out, scratch, block_len(n)), || order(true))
        } else {
            (pass.split(0, out, scratch, n.max(1)), order(false))
        };
        edges.admit(ledger, fresh);
        r.passes(applied, edges_finite, edge, (triangle, found))
    }

    /// Step 3: holds the commands for `dt` (s) and advances every agent.
    #[inline(always)]
    pub fn advance(&mut self, dt: f64) {
        let dynamics = self.sys.dynamics;
        if self.parallel {
            self.positions
                .par_chunks_mut(CHUNK)
                .zip(self.extra.par_chunks_mut(CHUNK))
                .zip(self.commands.par_chunks(CHUNK))
                .for_each(|((p, x), u)| {
                    for ((p, x), u) in p.iter_mut().zip(x.iter_mut()).zip(u) {
                        dynamics.advance(p, x, *u, dt);
                    }
                });
        } else {
            for ((p, x), u) in self
                .positions
                .iter_mut()
                .zip(self.extra.iter_mut())
                .zip(&self.commands)
            {
                dynamics.advance(p, x, *u, dt);
            }
        }
    }

    /// Every agent's measured distances at the current positions, as its
    /// next [`Self::decide`] will draw them: each agent's stream of that
    /// decide's number draws in the order `decide` does (target offset,
    /// target velocity, then each neighbour's offset); nothing is kept. With a filter on, they are the filtered distances
    /// the law will see, from copies of the tracks. O(N + E), no
    /// allocation.
    fn measure_into(&mut self, t: f64, xt: Vector<D>, vt: Vector<D>) {
        let f = self.sys.formation;
        let sensing = self.sys.sensing;
        let (dt, first) = self.filter_clock(t);
        let key = sensing.decide_key(self.decides);
        for k in 0..self.positions.len() {
            let mut stream = sensing.stream(key, k);
            let p = self.positions[k];
            let own = self.commands[k];
            let to_target = sensing.relative(&mut stream, p - xt);
            let zv = sensing.target_velocity(&mut stream, vt);
            self.measured_target[k] = match &self.filter {
                Some(fs) => {
                    let mut track = fs.targets[k];
                    fs.filter
                        .target(&mut track, to_target, zv, own, dt, first)
                        .0
                        .norm()
                }
                None => to_target.norm(),
            };
            let out = &mut self.measured_neighbours[f.span(k, k + 1)];
            let base = f.offset((k / CHUNK) * CHUNK);
            for (i, (m, j)) in out.iter_mut().zip(f.neighbour_ids(k)).enumerate() {
                let z = sensing.relative(&mut stream, p - self.positions[j as usize]);
                *m = match &self.filter {
                    Some(fs) => {
                        let mut track = fs.tracks[k / CHUNK][f.offset(k) - base + i];
                        fs.filter.neighbour(&mut track, z, own, dt, first).norm()
                    }
                    None => z.norm(),
                };
            }
        }
    }

    /// Runs the sampled-data loop of the module docs from t = 0.
    ///
    /// A parallel run executes its whole loop on a worker of rayon's pool,
    /// so each step's parallel phases split there instead of being sent to
    /// the pool from outside, which would cost a cross-thread hand-off per
    /// phase.
    pub fn run_sampled(
        &mut self,
        rate: f64,
        duration: f64,
        record_every: usize,
        recorder: &mut (impl Recorder<D> + Send),
    ) -> Result<Report<D>, SimError>
    where
        Y::Extra: Send,
        T: Sync,
    {
        if self.parallel && rayon::current_thread_index().is_none() {
            return rayon::scope(|_| self.run_sampled_here(rate, duration, record_every, recorder));
        }
        self.run_sampled_here(rate, duration, record_every, recorder)
    }

    fn run_sampled_here(
        &mut self,
        rate: f64,
        duration: f64,
        record_every: usize,
        recorder: &mut impl Recorder<D>,
    ) -> Result<Report<D>, SimError> {
        let steps = (duration * rate).round() as usize;
        let dt = 1.0 / rate;
        let every = record_every.max(1);
        let wants = recorder.wants_frames();
        let mut metrics = Metrics::new(self.sys.formation);
        metrics.set_proximity(self.proximity);
        let start = Instant::now();
        let mut in_recorder = 0.0;
        let fused = self.edge_once();
        let noisy_tiles = !fused && self.noisy_tiles();
        let measure =
            recorder.wants_measurements() && (!self.sys.sensing.is_exact() || self.filter.is_some());
        let mut obstacle_margin = f64::INFINITY;
        if measure {
            self.measured_target = vec![0.0; self.positions.len()];
            self.measured_neighbours = vec![0.0; self.sys.formation.half_edges().len()];
        }
        for n in 0..=steps {
            let t = n as f64 * dt;
            let (xt, vt) = self.sys.target.state(t);
            let record = (wants && n % every == 0) || n == 0 || n == steps;
            let applied = n < steps;
            if measure && record {
                self.measure_into(t, xt, vt);
            }
            // The edge-once path observes while it decides, and advances in
            // the same pass at instants no recorder sees.
            let mut advanced = false;
            let fused_result = if fused {
                advanced = applied && !record;
                Some(self.step_observed(&mut metrics, t, xt, vt, applied, advanced.then_some(dt)))
            } else if noisy_tiles {
                Some(self.step_observed_noisy(&mut metrics, t, xt, vt, applied))
            } else {
                self.decide_with(t, xt, vt);
                None
            };
            // Metrics compute edge distances themselves, and recorders from
            // the positions when they read them; W at recorded instants only.
            let w = if record {
                self.lyapunov
                    .as_ref()
                    .and_then(|l| l.value(self.sys.formation, &self.positions, &xt))
            } else {
                None
            };
            let frame = Frame {
                t,
                positions: &self.positions,
                commands: &self.commands,
                target_position: xt,
                target_velocity: vt,
                edge_distances: EdgeDistances::OfEnds(self.sys.formation.endpoints()),
                target_distances: TargetDistances::OfPositions,
                lyapunov: w,
                full: record,
                applied,
                measured: (measure && record).then_some(Measured {
                    target_distances: &self.measured_target,
                    neighbour_distances: &self.measured_neighbours,
                }),
            };
            if let Some(live) = &self.reshape {
                metrics.track_bounds(live.schedule, t);
            }
            match fused_result {
                Some(passes) => metrics.conclude(self.sys.formation, &frame, passes),
                None => metrics.observe(self.sys.formation, &frame),
            }
            if applied {
                metrics.allow_motion(
                    self.sys
                        .dynamics
                        .max_displacement(metrics.last_command_norm(), dt),
                );
            }
            if let Some(t) = metrics.non_finite_at() {
                return Err(SimError::NonFinite { t });
            }
            if record {
                let r0 = Instant::now();
                recorder.record(&frame)?;
                in_recorder += r0.elapsed().as_secs_f64();
            }
            if !self.obstacles.is_empty() {
                obstacle_margin = obstacle_margin.min(self.obstacle_margin_now());
            }
            if applied && !advanced {
                self.advance(dt);
            }
        }
        let wall_seconds = (start.elapsed().as_secs_f64() - in_recorder).max(0.0);
        Ok(Report {
            steps,
            wall_seconds,
            metrics,
            final_positions: self.positions.clone(),
            solver: None,
            command_chatter: self.command_chatter(),
            obstacle_margin: (!self.obstacles.is_empty()).then_some(obstacle_margin),
        })
    }
}

/// The edge-once edge pass (see [`crate::edge_once`]) over every edge,
/// updating the observer's edge statistics and violation records from the
/// same squared distances when given; returns whether every distance was
/// finite (true without one) and the observer's nearest edge.
fn edge_pass<const D: usize>(
    f: &Formation,
    positions: &[Vector<D>],
    eo: &mut EdgeOnce<D>,
    pw: &PairwiseTable,
    parallel: bool,
    observer: Option<Observed<'_>>,
) -> (bool, Nearest) {
    let (constants, term) = (&pw.constants[..], pw.form.term);
    let (ends, ids) = (f.endpoints(), f.edge_bound_ids());
    let (terms, squares) = eo.terms_and_squares_mut();
    if squares.is_empty() {
        let at = |lo: usize, hi: usize| ByTable {
            constants,
            ids: &ids[lo..hi],
        };
        edge_pass_with(ends, positions, terms, term, parallel, observer, at)
    } else {
        let at = |lo: usize, hi: usize| ByStream {
            term,
            squares: &squares[lo..hi],
        };
        edge_pass_with(ends, positions, terms, term, parallel, observer, at)
    }
}

/// [`edge_pass`] with the constants of edges `lo..hi` from `at(lo, hi)`.
fn edge_pass_with<const D: usize, K: ConstantsAt, A: Fn(usize, usize) -> K + Sync>(
    ends: &[[u32; 2]],
    positions: &[Vector<D>],
    terms: &mut [Vector<D>],
    term: EdgeTerm,
    parallel: bool,
    observer: Option<Observed<'_>>,
    at: A,
) -> (bool, Nearest) {
    let (acc, ledger, pass) = match observer {
        Some(Observed { acc, ledger, at: p }) => (Some(acc), Some(ledger), Some(p)),
        None => (None, None, None),
    };
    let chunks = acc.zip(ledger.as_deref()).zip(pass).map(|((a, l), p)| (a, l, p));
    let (finite, near, fresh) = edge_pass_over(ends, positions, terms, term, parallel, chunks, &at);
    if let (Some(ledger), Some(p)) = (ledger, pass) {
        ledger.admit(fresh, p.t, p.dt, |e| {
            let k = at(e, e + 1).at(0);
            is_outside(square_of(positions, ends[e]), k.lo2, k.hi2)
        });
    }
    (finite, near)
}

/// The edge pass of [`edge_pass_with`] in chunks, without admitting the
/// edges found outside for the first time.
fn edge_pass_over<const D: usize, K: ConstantsAt, A: Fn(usize, usize) -> K + Sync>(
    ends: &[[u32; 2]],
    positions: &[Vector<D>],
    terms: &mut [Vector<D>],
    term: EdgeTerm,
    parallel: bool,
    observer: Option<(&mut [EdgeAcc], &Ledger, PassAt)>,
    at: &A,
) -> EdgesFound {
    let n = terms.len();
    if !parallel {
        let ob = observer.map(|(acc, ledger, p)| p.observer(acc, ledger, 0, n));
        return edge_terms(term, &at(0, n), ends, positions, terms, ob);
    }
    let chunk = block_len(n);
    let parts = terms
        .par_chunks_mut(chunk)
        .zip(ends.par_chunks(chunk))
        .enumerate();
    let none = (true, Nearest::above(f64::INFINITY), Fresh::NONE);
    let range = |c: usize, len: usize| (c * chunk, c * chunk + len);
    match observer {
        None => parts
            .map(|(c, (out, ends))| {
                let (lo, hi) = range(c, out.len());
                edge_terms(term, &at(lo, hi), ends, positions, out, None)
            })
            .reduce(|| none, join_found),
        Some((acc, ledger, p)) => parts
            .zip(acc.par_chunks_mut(chunk))
            .map(|((c, (out, ends)), acc)| {
                let (lo, hi) = range(c, out.len());
                let ob = p.observer(acc, ledger, lo, hi);
                edge_terms(term, &at(lo, hi), ends, positions, out, Some(ob))
            })
            .reduce(|| none, join_found),
    }
}

/// The per-agent arrays the agent pass writes.
struct Agents<'s, const D: usize, X> {
    positions: &'s mut [Vector<D>],
    extra: &'s mut [X],
    commands: &'s mut [Vector<D>],
    /// Where each agent's squared command change adds up.
    chatter: &'s mut [f64],
    /// Whether it adds up (a decide after the first).
    accumulate: bool,
}

/// What the agent pass found: whether every command was finite (true
/// without statistics), the largest |u|² (m²/s², 0 without statistics) and
/// the agent nearest the target below the running minimum (when asked).
#[derive(Clone, Copy, Debug)]
struct AgentResult {
    finite: bool,
    max2: f64,
    target: Nearest,
}

impl AgentResult {
    /// What the metrics conclude an instant from: these agents' result
    /// (their commands' only if `applied`), the edges' (whether their
    /// distances were finite, the nearest) and the triangle and proximity
    /// pass's.
    fn passes(
        self,
        applied: bool,
        edges_finite: bool,
        edge: Nearest,
        (triangle, found): (Option<u32>, Found),
    ) -> Passes {
        Passes {
            edges_finite,
            commands_finite: !applied || self.finite,
            edge,
            triangle,
            found,
            target: self.target,
            step_max_command2: self.max2,
        }
    }

    fn join(self, o: Self) -> Self {
        Self {
            finite: self.finite && o.finite,
            max2: self.max2.max(o.max2),
            target: self.target.nearer(o.target),
        }
    }
}

impl<const D: usize, X: Send> Agents<'_, D, X> {
    /// The edge-once agent pass over the filled terms: every command, then,
    /// when given, the largest-command statistics, the agent nearest the
    /// target below `target_below` (m²) and the advance by `dt` (s).
    #[allow(clippy::too_many_arguments)]
    fn pass<T, L, M, Y>(
        &mut self,
        sys: &System<'_, D, T, L, M, Y>,
        eo: &EdgeOnce<D>,
        pw: &PairwiseTable,
        parallel: bool,
        xt: Vector<D>,
        vt: Vector<D>,
        max_command2: Option<&mut [f64]>,
        target_below: f64,
        advance: Option<f64>,
    ) -> AgentResult
    where
        Y: AgentDynamics<D, Extra = X>,
    {
        let f = sys.formation;
        let dynamics = sys.dynamics;
        let block = |k0: usize, a: Agents<'_, D, X>, max2: Option<&mut [f64]>| {
            agent_block(f, eo, pw, dynamics, k0, a, max2, xt, vt, target_below, advance)
        };
        let none = AgentResult {
            finite: true,
            max2: 0.0,
            target: Nearest::above(target_below),
        };
        if !parallel {
            let a = Agents {
                positions: &mut *self.positions,
                extra: &mut *self.extra,
                commands: &mut *self.commands,
                chatter: &mut *self.chatter,
                accumulate: self.accumulate,
            };
            return block(0, a, max_command2);
        }
        let chunk = block_len(self.commands.len());
        let accumulate = self.accumulate;
        let chunks = self
            .positions
            .par_chunks_mut(chunk)
            .zip(self.extra.par_chunks_mut(chunk))
            .zip(self.commands.par_chunks_mut(chunk))
            .zip(self.chatter.par_chunks_mut(chunk))
            .enumerate();
        let agents = |(((positions, extra), commands), chatter)| Agents {
            positions,
            extra,
            commands,
            chatter,
            accumulate,
        };
        match max_command2 {
            Some(m) => chunks
                .zip(m.par_chunks_mut(chunk))
                .map(|((c, a), m)| block(c * chunk, agents(a), Some(m)))
                .reduce(|| none, AgentResult::join),
            None => chunks
                .map(|(c, a)| block(c * chunk, agents(a), None))
                .reduce(|| none, AgentResult::join),
        }
    }
}

/// The agent pass over the agents `k0..` in `a`, [`TILE`] at a time:
/// commands, saturation (vectorised by the dynamics), then statistics, the
/// agent nearest the target below `target_below` (m²) and the advance.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn agent_block<const D: usize, Y: AgentDynamics<D>>(
    f: &Formation,
    eo: &EdgeOnce<D>,
    pw: &PairwiseTable,
    dynamics: &Y,
    k0: usize,
    a: Agents<'_, D, Y::Extra>,
    mut max2: Option<&mut [f64]>,
    xt: Vector<D>,
    vt: Vector<D>,
    target_below: f64,
    advance: Option<f64>,
) -> AgentResult {
    let mut r = AgentResult {
        finite: true,
        max2: 0.0,
        target: Nearest::above(target_below),
    };
    let n = a.commands.len();
    let mut start = 0;
    let mut old = [Vector::<D>::zeros(); TILE];
    while start < n {
        let m = TILE.min(n - start);
        let tile = start..start + m;
        for i in tile.clone() {
            old[i - start] = a.commands[i];
            a.commands[i] = eo.command(pw, f, k0 + i, a.positions[i], xt, vt);
        }
        let stats = TileStats {
            chatter: a.accumulate.then_some(&mut a.chatter[tile.clone()]),
            max2: max2.as_deref_mut().map(|m| &mut m[tile.clone()]),
        };
        finish_tile(
            dynamics,
            &mut a.commands[tile.clone()],
            &old,
            stats,
            &a.positions[tile.clone()],
            k0 + start,
            xt,
            &mut r,
        );
        if let Some(dt) = advance {
            for i in tile {
                dynamics.advance(&mut a.positions[i], &mut a.extra[i], a.commands[i], dt);
            }
        }
        start += m;
    }
    r
}

/// What a tile of agents adds its commands to: each one's chatter sum
/// (when the sums add up) and largest squared command (when kept).
struct TileStats<'s> {
    chatter: Option<&'s mut [f64]>,
    max2: Option<&'s mut [f64]>,
}

/// The end of a decide for a tile of agents `k..k + commands.len()`
/// whose unsaturated commands are in `commands` and previous ones in
/// `old`, at `positions` (m): the saturation (vectorised by the dynamics),
/// the chatter sums, the command statistics and the agent nearest the
/// target, into `r`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn finish_tile<const D: usize, Y: AgentDynamics<D>>(
    dynamics: &Y,
    commands: &mut [Vector<D>],
    old: &[Vector<D>],
    stats: TileStats<'_>,
    positions: &[Vector<D>],
    k: usize,
    xt: Vector<D>,
    r: &mut AgentResult,
) {
    dynamics.saturate_all(commands);
    if let Some(chatter) = stats.chatter {
        for ((z, u), o) in chatter.iter_mut().zip(&*commands).zip(old) {
            *z += (*u - *o).norm_squared();
        }
    }
    if let Some(mx) = stats.max2 {
        command_stats(mx, commands, r);
    }
    nearest_target(positions, k, xt, r);
}

/// Each agent's largest squared command `max2` (m²/s²) against its
/// command `commands` (m/s), with whether they are finite and the largest
/// of the instant, into `r`.
#[inline(always)]
fn command_stats<const D: usize>(max2: &mut [f64], commands: &[Vector<D>], r: &mut AgentResult) {
    for (m, u) in max2.iter_mut().zip(commands) {
        let n2 = u.norm_squared();
        r.finite &= n2.is_finite();
        *m = m.max(n2);
        r.max2 = r.max2.max(n2);
    }
}

/// The agent of `k..k + positions.len()` at `positions` (m) nearest the
/// target at `xt` (m), if nearer than `r`'s (the first of equals).
#[inline(always)]
fn nearest_target<const D: usize>(positions: &[Vector<D>], k: usize, xt: Vector<D>, r: &mut AgentResult) {
    for (i, p) in positions.iter().enumerate() {
        let d2 = (p - xt).norm_squared();
        if d2 < r.target.d2 {
            r.target = Nearest {
                d2,
                a: (k + i) as u32,
                b: 0,
            };
        }
    }
}

/// The arrays the tile-local pass writes for agents `k0..`: their
/// commands and chatter sums, with statistics their largest squared
/// commands and the statistics of the edges their tiles own.
struct LocalOut<'s, const D: usize> {
    commands: &'s mut [Vector<D>],
    chatter: &'s mut [f64],
    max2: Option<&'s mut [f64]>,
    /// Per segment of the edge list, the statistics of the edges of that
    /// segment these agents' tiles own.
    acc: Option<[&'s mut [EdgeAcc]; MAX_SEGMENTS]>,
}

/// `acc` cut into the segments of `tiles`' edge list (the rest empty).
fn segment_slices<'a>(acc: &'a mut [EdgeAcc], tiles: &LocalTiles) -> [&'a mut [EdgeAcc]; MAX_SEGMENTS] {
    let mut out: [&mut [EdgeAcc]; MAX_SEGMENTS] = Default::default();
    let mut rest = acc;
    for (s, o) in out.iter_mut().enumerate().take(tiles.segments) {
        let len = tiles.start(s, tiles.tiles) - tiles.start(s, 0);
        let (a, b) = std::mem::take(&mut rest).split_at_mut(len);
        *o = a;
        rest = b;
    }
    out
}

impl<'s, const D: usize> LocalOut<'s, D> {
    /// These agents, `k0..` (`k0` a multiple of [`LOCAL_AGENTS`]), cut on
    /// the tile boundary nearest their middle ([`Self::split_at`]):
    /// `Ok((half, before, after))` with `before` the first `half` agents,
    /// or `Err(self)`, uncut, when they are at most `chunk` agents or a
    /// single tile.
    fn halves(self, tiles: &LocalTiles, k0: usize, chunk: usize) -> Result<(usize, Self, Self), Self> {
        let n = self.commands.len();
        let half = (n / 2).div_ceil(LOCAL_AGENTS) * LOCAL_AGENTS;
        if n <= chunk || half >= n {
            return Err(self);
        }
        let (j0, j) = (k0 / LOCAL_AGENTS, (k0 + half) / LOCAL_AGENTS);
        let mut e = [0; MAX_SEGMENTS];
        for (s, e) in e.iter_mut().enumerate().take(tiles.segments) {
            *e = tiles.start(s, j) - tiles.start(s, j0);
        }
        let (before, after) = self.split_at(half, e);
        Ok((half, before, after))
    }

    /// The agents before `k` (a multiple of [`TILE`]) and after, each
    /// segment's edges split where the tile `k / TILE` from here owns
    /// them: at `e[s]` from this part's first.
    fn split_at(self, k: usize, e: [usize; MAX_SEGMENTS]) -> (Self, Self) {
        let (c1, c2) = self.commands.split_at_mut(k);
        let (z1, z2) = self.chatter.split_at_mut(k);
        let (m1, m2) = match self.max2 {
            Some(m) => {
                let (a, b) = m.split_at_mut(k);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        let (a1, a2) = match self.acc {
            Some(a) => {
                let (mut x, mut y): ([&mut [EdgeAcc]; MAX_SEGMENTS], [&mut [EdgeAcc]; MAX_SEGMENTS]) =
                    Default::default();
                for (s, a) in a.into_iter().enumerate() {
                    (x[s], y[s]) = a.split_at_mut(e[s].min(a.len()));
                }
                (Some(x), Some(y))
            }
            None => (None, None),
        };
        (
            Self {
                commands: c1,
                chatter: z1,
                max2: m1,
                acc: a1,
            },
            Self {
                commands: c2,
                chatter: z2,
                max2: m2,
                acc: a2,
            },
        )
    }
}

/// The edge-once pass of a formation whose edges are grouped by tile
/// ([`crate::edge_once::LocalTiles`]), one tile of [`LOCAL_AGENTS`] agents at a
/// time: the terms of the edges the tile owns into a buffer of its own
/// (with their statistics when observed), then each agent's sum in its own
/// neighbour order, reading the buffer, or for an edge owned by another
/// tile recomputing its term with the same operations, so the same bits as
/// the terms' array; then the saturation, the chatter and the command
/// statistics. The agents do not move here: other tiles read their
/// positions.
struct LocalPass<'s, const D: usize, Y, A> {
    inp: LocalInputs<'s, D, Y>,
    tiles: &'s LocalTiles,
    at: &'s A,
    observe: Option<(&'s Ledger, PassAt)>,
}

impl<const D: usize, Y: AgentDynamics<D>, K: ConstantsAt, A: Fn(usize, usize) -> K + Sync>
    LocalPass<'_, D, Y, A>
{
    /// The pass over agents `k0..` of `out`, split in halves on tile
    /// boundaries down to `chunk` agents, the halves in parallel.
    fn split(&self, k0: usize, out: LocalOut<'_, D>, chunk: usize) -> (AgentResult, EdgesFound) {
        let (half, left, right) = match out.halves(self.tiles, k0, chunk) {
            Ok(h) => h,
            Err(out) => {
                // The segments' count fixed at compile time for the few a
                // formation usually has, so their loops unroll,
                // and their buffer no larger than the fullest tile needs (it
                // is initialised at every call).
                const SMALL: usize = LOCAL_EDGES / 4;
                return match (self.tiles.segments, self.tiles.most <= SMALL) {
                    (1, true) => self.run::<1, SMALL>(k0, out),
                    (2, true) => self.run::<2, SMALL>(k0, out),
                    _ => self.run::<MAX_SEGMENTS, LOCAL_EDGES>(k0, out),
                };
            }
        };
        let (a, b) = rayon::join(
            || self.split(k0, left, chunk),
            || self.split(k0 + half, right, chunk),
        );
        (a.0.join(b.0), join_found(a.1, b.1))
    }

    /// The pass over agents `k0..` of `out` (`k0` a multiple of
    /// [`LOCAL_AGENTS`]) for a formation of at most `S` segments whose
    /// tiles own at most `C` edges each.
    fn run<const S: usize, const C: usize>(
        &self,
        k0: usize,
        mut out: LocalOut<'_, D>,
    ) -> (AgentResult, EdgesFound) {
        debug_assert_eq!(k0 % LOCAL_AGENTS, 0);
        let (f, positions, (xt, vt)) = (self.inp.f, self.inp.positions, self.inp.target);
        let (ends, half) = (f.endpoints(), f.signed_half_edges());
        let standoffs = f.standoffs();
        let term = self.inp.pw.form.term;
        let (kt, kf) = (self.inp.pw.form.target_gain, self.inp.pw.form.formation_gain);
        debug_assert!(self.tiles.most <= C);
        let mut local = [Vector::<D>::zeros(); C];
        let mut old = [Vector::<D>::zeros(); TILE];
        let mut r = AgentResult {
            finite: true,
            max2: 0.0,
            target: Nearest::above(self.inp.target_below),
        };
        let mut found: EdgesFound = (true, Nearest::above(f64::INFINITY), Fresh::NONE);
        debug_assert!(self.tiles.segments <= S);
        let segments = self.tiles.segments.min(S);
        let mut e0 = [0; MAX_SEGMENTS];
        for (s, e) in e0.iter_mut().enumerate().take(segments) {
            *e = self.tiles.start(s, k0 / LOCAL_AGENTS);
        }
        // Per segment, the tile's edges there and where their terms are.
        let mut own = [(0usize, 0usize, 0usize); S];
        let n = out.commands.len();
        let mut start = 0;
        while start < n {
            let end = n.min(start + LOCAL_AGENTS);
            let j = (k0 + start) / LOCAL_AGENTS;
            let mut at = 0;
            for s in 0..segments {
                let r = self.tiles.range(s, j);
                let ob = match (out.acc.as_mut(), self.observe) {
                    (Some(acc), Some((ledger, p))) => {
                        let acc = &mut acc[s][r.start - e0[s]..r.end - e0[s]];
                        Some(p.observer(acc, ledger, r.start, r.end))
                    }
                    _ => None,
                };
                let mine = &mut local[at..at + r.len()];
                let terms = edge_terms(
                    term,
                    &(self.at)(r.start, r.end),
                    &ends[r.clone()],
                    positions,
                    mine,
                    ob,
                );
                found = join_found(found, terms);
                own[s] = (r.start, r.end, at);
                at += r.len();
            }
            // The tile's agents, TILE at a time.
            let mut sub = start;
            while sub < end {
                let m = TILE.min(end - sub);
                for i in sub..sub + m {
                    let k = k0 + i;
                    let mut sum = Vector::<D>::zeros();
                    for &h in &half[f.span(k, k + 1)] {
                        let e = (h & !SIGN) as usize;
                        let mut t = None;
                        for &(lo, hi, at) in &own {
                            if e.wrapping_sub(lo) < hi - lo {
                                t = Some(local[at + e - lo]);
                                break;
                            }
                        }
                        let t = t.unwrap_or_else(|| {
                            let [a, b] = ends[e];
                            let x = positions[a as usize] - positions[b as usize];
                            x * term.scale(x.norm_squared(), &(self.at)(e, e + 1).at(0))
                        });
                        if h & SIGN == 0 {
                            sum += t;
                        } else {
                            sum -= t;
                        }
                    }
                    old[i - sub] = out.commands[i];
                    out.commands[i] = combine(&(positions[k] - xt), standoffs[k], &vt, &sum, kt, kf);
                }
                let tile = sub..sub + m;
                let stats = TileStats {
                    chatter: self.inp.accumulate.then_some(&mut out.chatter[tile.clone()]),
                    max2: out.max2.as_deref_mut().map(|m| &mut m[tile.clone()]),
                };
                let (tile_positions, commands) =
                    (&positions[k0 + sub..k0 + sub + m], &mut out.commands[tile]);
                finish_tile(
                    self.inp.dynamics,
                    commands,
                    &old,
                    stats,
                    tile_positions,
                    k0 + sub,
                    xt,
                    &mut r,
                );
                sub += m;
            }
            start = end;
        }
        (r, found)
    }
}

/// What the tile-local pass reads besides its constants (see [`LocalPass`]).
struct LocalInputs<'s, const D: usize, Y> {
    f: &'s Formation,
    eo: &'s EdgeOnce<D>,
    pw: &'s PairwiseTable,
    dynamics: &'s Y,
    positions: &'s [Vector<D>],
    parallel: bool,
    /// Target position and velocity (m, m/s).
    target: (Vector<D>, Vector<D>),
    /// Whether the chatter sums add up.
    accumulate: bool,
    /// The running closest approach to the target (m²).
    target_below: f64,
}

/// The tile-local edge-once pass ([`LocalPass`]) over every agent, with
/// the edge statistics and violation records of `observer` when given;
/// returns the agents' result and whether every edge distance was finite
/// (true without an observer) with the observer's nearest edge.
fn local_pass<const D: usize, Y: AgentDynamics<D>>(
    inp: LocalInputs<'_, D, Y>,
    out: LocalOut<'_, D>,
    observer: Option<(&mut Ledger, PassAt)>,
) -> (AgentResult, bool, Nearest) {
    let (pw, f) = (inp.pw, inp.f);
    let (constants, term, ids) = (&pw.constants[..], pw.form.term, f.edge_bound_ids());
    let squares = inp.eo.squares();
    if squares.is_empty() {
        let at = |lo: usize, hi: usize| ByTable {
            constants,
            ids: &ids[lo..hi],
        };
        local_pass_with(inp, out, observer, &at)
    } else {
        let at = |lo: usize, hi: usize| ByStream {
            term,
            squares: &squares[lo..hi],
        };
        local_pass_with(inp, out, observer, &at)
    }
}

/// [`local_pass`] with the constants of edges `lo..hi` from `at(lo, hi)`.
fn local_pass_with<const D: usize, Y: AgentDynamics<D>, K: ConstantsAt, A: Fn(usize, usize) -> K + Sync>(
    inp: LocalInputs<'_, D, Y>,
    out: LocalOut<'_, D>,
    observer: Option<(&mut Ledger, PassAt)>,
    at: &A,
) -> (AgentResult, bool, Nearest) {
    let (ledger, pass) = match observer {
        Some((l, p)) => (Some(l), Some(p)),
        None => (None, None),
    };
    let (f, positions, parallel) = (inp.f, inp.positions, inp.parallel);
    let lp = LocalPass {
        tiles: inp.eo.tiles().expect("the tiles' edges"),
        inp,
        at,
        observe: ledger.as_deref().zip(pass),
    };
    let n = out.commands.len();
    let chunk = if parallel { block_len(n) } else { n.max(1) };
    let (r, (finite, near, fresh)) = lp.split(0, out, chunk);
    if let (Some(ledger), Some(p)) = (ledger, pass) {
        let ends = f.endpoints();
        ledger.admit(fresh, p.t, p.dt, |e| {
            let k = at(e, e + 1).at(0);
            is_outside(square_of(positions, ends[e]), k.lo2, k.hi2)
        });
    }
    (r, finite, near)
}

/// A noisy decide and the metrics' edge and agent passes in one pass
/// ([`Simulator::noisy_tiles`]), one tile of [`LOCAL_AGENTS`] agents at a
/// time: the statistics of the edges the tile owns, from the true
/// positions as [`Metrics::observe`] computes them
/// ([`crate::metrics::EdgeRanges`]); the tile's decides ([`decide_tiles`],
/// each agent from its own stream); then its command statistics and its
/// agent nearest the target. Every edge, agent and draw sees the same
/// values as in the separate passes, so the same bits.
struct NoisyPass<'s, const D: usize, L, M: MeasurementModel<D>, Y> {
    formation: &'s Formation,
    law: &'s L,
    pw: &'s PairwiseTable,
    sensing: &'s M,
    dynamics: &'s Y,
    positions: &'s [Vector<D>],
    /// Target position and velocity (m, m/s).
    target: (Vector<D>, Vector<D>),
    key: M::Key,
    /// Whether the chatter sums add up.
    accumulate: bool,
    table: &'s [EdgeBounds],
    half_squares: HalfSquares<'s>,
    tiles: &'s LocalTiles,
    edges: EdgeRanges<'s, D>,
    ledger: &'s Ledger,
    /// The running closest approach to the target (m²).
    target_below: f64,
}

// A tile of the pass is a chunk of the simulator's scratch lists.
const _: () = assert!(LOCAL_AGENTS % CHUNK == 0);

impl<const D: usize, L: Law<D>, M: MeasurementModel<D>, Y: AgentDynamics<D>> NoisyPass<'_, D, L, M, Y> {
    /// The pass over agents `k0..` of `out` (`k0` a multiple of
    /// [`LOCAL_AGENTS`]), whose scratch lists are `scratch`, split in
    /// halves on tile boundaries down to `chunk` agents, the halves in
    /// parallel.
    fn split(
        &self,
        k0: usize,
        out: LocalOut<'_, D>,
        scratch: &mut [Vec<NeighbourObservation<D>>],
        chunk: usize,
    ) -> (AgentResult, EdgesFound) {
        let (half, left, right) = match out.halves(self.tiles, k0, chunk) {
            Ok(h) => h,
            Err(out) => return self.run(k0, out, scratch),
        };
        let (s1, s2) = scratch.split_at_mut(half / CHUNK);
        let (a, b) = rayon::join(
            || self.split(k0, left, s1, chunk),
            || self.split(k0 + half, right, s2, chunk),
        );
        (a.0.join(b.0), join_found(a.1, b.1))
    }

    /// The pass over agents `k0..` of `out`, a tile at a time.
    fn run(
        &self,
        k0: usize,
        mut out: LocalOut<'_, D>,
        scratch: &mut [Vec<NeighbourObservation<D>>],
    ) -> (AgentResult, EdgesFound) {
        debug_assert_eq!(k0 % LOCAL_AGENTS, 0);
        let mut r = AgentResult {
            finite: true,
            max2: 0.0,
            target: Nearest::above(self.target_below),
        };
        let mut found: EdgesFound = (true, Nearest::above(f64::INFINITY), Fresh::NONE);
        let segments = self.tiles.segments;
        let mut e0 = [0; MAX_SEGMENTS];
        for (s, e) in e0.iter_mut().enumerate().take(segments) {
            *e = self.tiles.start(s, k0 / LOCAL_AGENTS);
        }
        let n = out.commands.len();
        let mut start = 0;
        while start < n {
            let end = n.min(start + LOCAL_AGENTS);
            if let Some(acc) = out.acc.as_mut() {
                for (s, acc) in acc.iter_mut().enumerate().take(segments) {
                    let rg = self.tiles.range(s, (k0 + start) / LOCAL_AGENTS);
                    let acc = &mut acc[rg.start - e0[s]..rg.end - e0[s]];
                    found = join_found(found, self.edges.range(acc, self.ledger, rg.start));
                }
            }
            let k = k0 + start;
            let (commands, chatter) = (&mut out.commands[start..end], &mut out.chatter[start..end]);
            decide_tiles(
                self.formation,
                self.law,
                self.pw,
                self.sensing,
                self.dynamics,
                self.positions,
                k,
                self.target,
                commands,
                self.key,
                chatter,
                self.accumulate,
                &mut scratch[start / CHUNK],
                self.table,
                self.half_squares,
            );
            if let Some(mx) = out.max2.as_deref_mut() {
                command_stats(&mut mx[start..end], &out.commands[start..end], &mut r);
            }
            nearest_target(&self.positions[k..k0 + end], k, self.target.0, &mut r);
            start = end;
        }
        (r, found)
    }
}

/// The noise-free closed loop `dx_k/dt = sat(law(obs_k(t, x)), u_max)` of
/// single integrators, as an ODE on the flat positions `[x_0, x_1, ...]`.
pub struct ClosedLoop<'a, const D: usize, T, L> {
    formation: &'a Formation,
    target: &'a T,
    law: &'a L,
    dynamics: SingleIntegrator,
    positions: Vec<Vector<D>>,
    scratch: Vec<NeighbourObservation<D>>,
    pairwise: Option<PairwiseTable>,
    barrier: bool,
}

impl<'a, const D: usize, T: TargetMotion<D>, L: Law<D>> ClosedLoop<'a, D, T, L> {
    /// The closed loop of `formation` under `law`, tracking `target`.
    pub fn new(formation: &'a Formation, target: &'a T, law: &'a L, dynamics: SingleIntegrator) -> Self {
        let n = formation.len();
        let max_degree = (0..n).map(|k| formation.neighbours(k).len()).max().unwrap_or(0);
        let nb = NeighbourObservation {
            offset: Vector::zeros(),
            bounds: BLANK_BOUNDS,
        };
        Self {
            formation,
            target,
            law,
            dynamics,
            positions: vec![Vector::zeros(); n],
            scratch: vec![nb; max_degree],
            pairwise: law.pairwise().map(|form| PairwiseTable::new(formation, form)),
            barrier: law
                .lyapunov()
                .is_some_and(|l| l.potential == crate::lyapunov::FormationPotential::Barrier),
        }
    }
}

fn unflatten<const D: usize>(y: &[f64], out: &mut [Vector<D>]) {
    for (p, c) in out.iter_mut().zip(y.chunks_exact(D)) {
        *p = Vector::from_column_slice(c);
    }
}

impl<const D: usize, T: TargetMotion<D>, L: Law<D>> OdeSystem for ClosedLoop<'_, D, T, L> {
    /// For a barrier law, a state with an edge on or outside its bounds is
    /// not on any solution (Theorem 1): a step that lands there is a
    /// numerical error and is retried smaller.
    fn admissible(&mut self, _t: f64, y: &[f64]) -> bool {
        if !self.barrier {
            return true;
        }
        let p = |k: usize| Vector::<D>::from_column_slice(&y[k * D..(k + 1) * D]);
        self.formation
            .edges()
            .iter()
            .all(|e| e.bounds.contains((p(e.a) - p(e.b)).norm()))
    }
    /// The target's position: the closed loop is invariant under a
    /// translation of the agents and the target together.
    fn origin(&mut self, t: f64, out: &mut [f64]) {
        let (xt, _) = self.target.state(t);
        for c in out.chunks_exact_mut(D) {
            c.copy_from_slice(xt.as_slice());
        }
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
        unflatten(y, &mut self.positions);
        let (xt, vt) = self.target.state(t);
        for k in 0..self.positions.len() {
            let u = decide_agent(
                self.formation,
                self.law,
                self.pairwise.as_ref(),
                &Perfect,
                &self.dynamics,
                &self.positions,
                k,
                xt,
                vt,
                &mut (),
                &mut self.scratch,
                None,
                &[],
                &mut [],
                self.formation.bound_table(),
                HalfSquares::NONE,
            );
            dy[k * D..(k + 1) * D].copy_from_slice(u.as_slice());
        }
    }
}

/// Runs the continuous-time closed loop of single integrators with exact
/// measurements from `initial` (m) for `duration` (s).
#[allow(clippy::too_many_arguments)]
pub fn run_continuous<const D: usize, T: TargetMotion<D>, L: Law<D>>(
    formation: &Formation,
    target: &T,
    law: &L,
    dynamics: SingleIntegrator,
    initial: &[Vector<D>],
    duration: f64,
    (rtol, atol, max_step): (f64, f64, f64),
    record_every: usize,
    recorder: &mut impl Recorder<D>,
) -> Result<Report<D>, SimError> {
    let n = formation.len();
    if initial.len() != n {
        return Err(SimError::InitialPositions {
            expected: n,
            got: initial.len(),
        });
    }
    let mut sys = ClosedLoop::new(formation, target, law, dynamics);
    let mut y: Vec<f64> = initial.iter().flat_map(|p| p.iter().copied()).collect();
    let mut stepper = Dopri5::new(y.len(), rtol, atol);
    stepper.max_step = max_step;
    let lyapunov = law.lyapunov();
    let mut metrics = Metrics::new(formation);
    let mut positions = vec![Vector::<D>::zeros(); n];
    let mut commands = vec![Vector::<D>::zeros(); n];
    let every = record_every.max(1);
    let mut count = 0usize;
    let mut record_error = None;
    let mut in_recorder = 0.0;
    let start = Instant::now();
    let mut t_prev = 0.0;
    let result = stepper.integrate(&mut sys, 0.0, duration, &mut y, |t, y, dy| {
        // A Dormand-Prince step moves each agent by h Σ b_i k_i with every
        // |k_i| ≤ u_max and Σ |b_i| < 1.65.
        metrics.allow_motion(2.0 * dynamics.max_speed * (t - t_prev));
        t_prev = t;
        unflatten(y, &mut positions);
        unflatten(dy, &mut commands);
        let (xt, vt) = target.state(t);
        let w = lyapunov
            .as_ref()
            .and_then(|l| l.value(formation, &positions, &xt));
        let last = t >= duration;
        let frame = Frame {
            t,
            positions: &positions,
            commands: &commands,
            target_position: xt,
            target_velocity: vt,
            edge_distances: EdgeDistances::OfEnds(formation.endpoints()),
            target_distances: TargetDistances::OfPositions,
            lyapunov: w,
            full: true,
            applied: !last,
            measured: None,
        };
        metrics.observe(formation, &frame);
        if metrics.non_finite_at().is_some() {
            return false;
        }
        if count % every == 0 || last {
            let r0 = Instant::now();
            if let Err(e) = recorder.record(&frame) {
                record_error = Some(e);
                return false;
            }
            in_recorder += r0.elapsed().as_secs_f64();
        }
        count += 1;
        true
    });
    let wall_seconds = (start.elapsed().as_secs_f64() - in_recorder).max(0.0);
    if let Some(e) = record_error {
        return Err(SimError::Record(e));
    }
    if let Some(t) = metrics.non_finite_at() {
        return Err(SimError::NonFinite { t });
    }
    let stats = result?;
    Ok(Report {
        steps: stats.accepted,
        wall_seconds,
        metrics,
        final_positions: positions,
        solver: Some(stats),
        command_chatter: Vec::new(),
        obstacle_margin: None,
    })
}
