//! The edge-once path (exact measurements, each edge's term computed once
//! for both ends, in vector lanes) gives the same bits as every agent
//! evaluating its own observation with its law.

mod common;

use common::report_bits;
use cordon_core::dynamics::saturate;
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::edge_once::{streams_bounds, LocalTiles};
use cordon_core::filter::MeasurementFilter;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::{Blf, Law, NeighbourObservation, Observation, Qlf};
use cordon_core::metrics::Metrics;
use cordon_core::obstacle::{Obstacle, ObstacleSite};
use cordon_core::reshape::{Change, Reshape};
use cordon_core::sensing::{GaussianNoise, MeasurementModel, Perfect};
use cordon_core::sim::{NoRecorder, Recorder, Simulator, System, EDGE_ONCE_MIN_EDGES, PARALLEL_MIN_AGENTS};
use cordon_core::target::Target;
use cordon_core::Vec2;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

/// A random formation of `n` agents in a `side` m square with about `2n`
/// edges whose bounds are mostly around the initial distance, some not
/// (so measured distances fall inside, in the clamp band and outside).
fn random(n: usize, seed: u64, side: f64) -> (Formation, Vec<Vec2>) {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let pos: Vec<Vec2> = (0..n)
        .map(|_| Vec2::new(rng.random::<f64>() * side, rng.random::<f64>() * side))
        .collect();
    let mut seen = std::collections::HashSet::new();
    let mut edges = Vec::new();
    for _ in 0..2 * n {
        let a = rng.random_range(0..n);
        let b = rng.random_range(0..n);
        if a == b || !seen.insert((a.min(b), a.max(b))) {
            continue;
        }
        let d = (pos[a] - pos[b]).norm();
        // Desired distance within ±30 % of the initial one, margins 5-40 %.
        let r = d * rng.random_range(0.7..1.3);
        let lo = r * (1.0 - rng.random_range(0.05..0.4));
        let hi = r * (1.0 + rng.random_range(0.05..0.4));
        edges.push(Edge {
            a,
            b,
            bounds: EdgeBounds::new(r, lo, hi).unwrap(),
        });
    }
    (Formation::new(vec![side * 0.3; n], edges).unwrap(), pos)
}

/// `f` with its edges sorted by their `a` end (a stable sort), so that they
/// are grouped by tile and the edge-once path keeps its terms tile by tile.
fn grouped(f: &Formation) -> Formation {
    let mut edges: Vec<Edge> = f.edges().iter().collect();
    edges.sort_by_key(|e| e.a);
    Formation::new(f.standoffs().to_vec(), edges).unwrap()
}

/// Whether a simulator of `f` under `law` (exact measurements) keeps the
/// edge terms tile by tile, and its memory (B).
fn tiles_and_memory<const D: usize, L: Law<D>>(
    f: &Formation,
    law: &L,
    x0: &[cordon_core::Vector<D>],
) -> (bool, usize) {
    let target = Target::Stationary {
        position: cordon_core::Vector::<D>::zeros(),
    };
    let dynamics = SingleIntegrator { max_speed: 2.0 };
    let sys = System {
        formation: f,
        target: &target,
        law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let plan = Simulator::plan(&sys, false, 0, false);
    let s = Simulator::new(sys, x0).unwrap();
    assert_eq!(plan.terms_in_tiles, s.edge_terms_in_tiles());
    assert_eq!(plan.footprint.total(), s.memory_bytes());
    (s.edge_terms_in_tiles(), s.memory_bytes())
}

/// Runs `go` on a simulator of `f` under `law` with exact measurements, a
/// straight-line target from `target` at `velocity` (m, m/s) and speed
/// limit `max_speed` (m/s), on the edge-once path or not (checked).
fn with_exact_simulator<L: Law<2>, R>(
    (f, x0, law): (&Formation, &[Vec2], &L),
    (target, velocity, max_speed): (Vec2, Vec2, f64),
    edge_once: bool,
    go: impl FnOnce(&mut Simulator<'_, 2, Target<2>, L, Perfect, SingleIntegrator>) -> R,
) -> R {
    let target = Target::Straight {
        position: target,
        velocity,
    };
    let dynamics = SingleIntegrator { max_speed };
    let sys = System {
        formation: f,
        target: &target,
        law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let mut s = Simulator::new(sys, x0).unwrap();
    s.set_edge_once(edge_once);
    assert_eq!(s.edge_once(), edge_once);
    go(&mut s)
}

fn command_bits<L: Law<2>>(f: &Formation, x0: &[Vec2], law: &L, edge_once: bool) -> Vec<u64> {
    let motion = (Vec2::new(1.0, -2.0), Vec2::new(0.3, 0.1), 2.0);
    with_exact_simulator((f, x0, law), motion, edge_once, |s| {
        s.decide(0.7);
        s.commands()
            .iter()
            .flat_map(|u| [u[0].to_bits(), u[1].to_bits()])
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every command of the edge-once path equals the law's own, bit for
    /// bit, across tile and lane boundaries and the barrier's clamp.
    #[test]
    fn edge_once_commands_equal_each_agents_own_law_bit_for_bit(
        n in 2usize..2600, seed in any::<u64>(), side in 1.0f64..40.0, gain in 1e-4f64..1.0
    ) {
        let (f, x0) = random(n, seed, side);
        let blf = Blf { target_gain: 0.03, formation_gain: gain, clamp: 1e-3 };
        prop_assert_eq!(command_bits(&f, &x0, &blf, true), command_bits(&f, &x0, &blf, false));
        let qlf = Qlf { target_gain: 0.03, formation_gain: gain };
        prop_assert_eq!(command_bits(&f, &x0, &qlf, true), command_bits(&f, &x0, &qlf, false));
        // The same edges grouped by tile: each tile's terms in its own
        // buffer, the terms of edges reaching in from other tiles (most of
        // them here, the ends being random) recomputed.
        let g = grouped(&f);
        prop_assert_eq!(tiles_and_memory(&g, &blf, &x0).0, g.edges().len() >= EDGE_ONCE_MIN_EDGES);
        prop_assert_eq!(command_bits(&g, &x0, &blf, true), command_bits(&g, &x0, &blf, false));
        prop_assert_eq!(command_bits(&g, &x0, &qlf, true), command_bits(&g, &x0, &qlf, false));
    }
}

/// Formations whose edges are grouped by tile of agents keep no array of
/// edge terms (16 B per edge in 2D less, the tiles' first edges more);
/// edges out of order, or a tile owning more edges than its buffer holds,
/// keep the array.
#[test]
fn grouped_edges_keep_their_terms_tile_by_tile() {
    use cordon_core::edge_once::{LOCAL_AGENTS, LOCAL_EDGES};
    let blf = Blf::new(0.03, 0.05);
    let (f, x0) = random(3000, 4, 60.0);
    let g = grouped(&f);
    let (loose, loose_bytes) = tiles_and_memory(&f, &blf, &x0);
    let (tiled, tiled_bytes) = tiles_and_memory(&g, &blf, &x0);
    assert!(!loose && tiled);
    let tiles = 3000usize.div_ceil(LOCAL_AGENTS) + 1;
    assert_eq!(loose_bytes - tiled_bytes, 16 * f.edges().len() - 4 * tiles);
    // Agent 0 linked to LOCAL_EDGES + 1 others: tile 0 owns too many.
    let n = LOCAL_EDGES + 2;
    let hub = |count: usize| {
        let edges = (1..=count)
            .map(|b| Edge {
                a: 0,
                b,
                bounds: EdgeBounds::new(1.0, 0.5, 3.0).unwrap(),
            })
            .collect();
        Formation::new(vec![1.0; n], edges).unwrap()
    };
    let x0: Vec<Vec2> = (0..n).map(|k| Vec2::new(k as f64 * 1e-3, 1.0)).collect();
    assert!(tiles_and_memory(&hub(LOCAL_EDGES), &blf, &x0).0);
    assert!(!tiles_and_memory(&hub(LOCAL_EDGES + 1), &blf, &x0).0);
    // A tile owning its limit decides as each agent's own law does.
    let f = hub(LOCAL_EDGES);
    assert_eq!(
        command_bits(&f, &x0, &blf, true),
        command_bits(&f, &x0, &blf, false)
    );
}

/// Agent k's command as its law computes it through [`Law::command`], from
/// the observation its measurement model gives (the stream replayed in the
/// simulator's order: target, target velocity, neighbours).
fn law_command<L: Law<2>, M: MeasurementModel<2>>(
    f: &Formation,
    x: &[Vec2],
    law: &L,
    sensing: &M,
    k: usize,
    (xt, vt): (Vec2, Vec2),
) -> Vec2 {
    let mut stream = sensing.stream(sensing.decide_key(0), k);
    let to_target = sensing.relative(&mut stream, x[k] - xt);
    let target_velocity = sensing.target_velocity(&mut stream, vt);
    let table = f.bound_table();
    let neighbours: Vec<NeighbourObservation<2>> = f
        .neighbour_ids(k)
        .iter()
        .zip(f.neighbour_bound_ids(k))
        .map(|(j, b)| NeighbourObservation {
            offset: sensing.relative(&mut stream, x[k] - x[j as usize]),
            bounds: table[b as usize],
        })
        .collect();
    let obs = Observation {
        to_target,
        target_velocity,
        standoff: f.standoffs()[k],
        neighbours: &neighbours,
        obstacles: &[],
    };
    saturate(law.command(&obs), 2.0)
}

/// The instant (s) the one-decide tests decide at, the target they
/// track, and its position and velocity then (m, m/s).
const DECIDE_AT: f64 = 0.7;

fn decide_target() -> (Target<2>, (Vec2, Vec2)) {
    let target = Target::Straight {
        position: Vec2::new(1.0, -2.0),
        velocity: Vec2::new(0.3, 0.1),
    };
    let state = (
        Vec2::new(1.0 + 0.3 * DECIDE_AT, -2.0 + 0.1 * DECIDE_AT),
        Vec2::new(0.3, 0.1),
    );
    (target, state)
}

fn bits(u: &[Vec2]) -> Vec<u64> {
    u.iter().flat_map(|u| [u[0].to_bits(), u[1].to_bits()]).collect()
}

/// A fresh simulator's commands after one decide at [`DECIDE_AT`], serial
/// or split over the current pool's threads, as bits.
fn decided_bits<L: Law<2>, M: MeasurementModel<2>>(
    (f, x0): (&Formation, &[Vec2]),
    law: &L,
    sensing: &M,
    parallel: bool,
) -> Vec<u64>
where
{
    let (target, _) = decide_target();
    let dynamics = SingleIntegrator { max_speed: 2.0 };
    let sys = System {
        formation: f,
        target: &target,
        law,
        sensing,
        dynamics: &dynamics,
    };
    let mut s = Simulator::new(sys, x0).unwrap();
    s.set_parallel(parallel);
    s.decide(DECIDE_AT);
    bits(s.commands())
}

/// Every agent's own law's command at [`DECIDE_AT`], as bits.
fn law_bits<L: Law<2>, M: MeasurementModel<2>>(
    (f, x0): (&Formation, &[Vec2]),
    law: &L,
    sensing: &M,
) -> Vec<u64> {
    let (_, state) = decide_target();
    let u: Vec<Vec2> = (0..f.len())
        .map(|k| law_command(f, x0, law, sensing, k, state))
        .collect();
    bits(&u)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Both simulator paths give the law's own commands (through the `Law`
    /// trait), with exact and with noisy measurements.
    #[test]
    fn simulator_commands_equal_the_law_trait_on_each_agents_observation(
        n in 2usize..300, seed in any::<u64>(), side in 1.0f64..30.0
    ) {
        let (f, x0) = random(n, seed, side);
        let (target, _) = decide_target();
        let dynamics = SingleIntegrator { max_speed: 2.0 };
        let blf = Blf::new(0.03, 0.05);
        let noise = GaussianNoise { seed, distance: 0.05, bearing: 0.01, target_velocity: 0.02 };
        let exact = law_bits((&f, &x0), &blf, &Perfect);
        for edge_once in [true, false] {
            let sys = System { formation: &f, target: &target, law: &blf, sensing: &Perfect, dynamics: &dynamics };
            let mut s = Simulator::new(sys, &x0).unwrap();
            s.set_edge_once(edge_once);
            s.decide(DECIDE_AT);
            prop_assert_eq!(bits(s.commands()), exact.clone(), "exact, edge-once {}", edge_once);
        }
        prop_assert_eq!(decided_bits((&f, &x0), &blf, &noise, false), law_bits((&f, &x0), &blf, &noise), "noisy");
    }
}

/// `random(n, ..)` with agent 0 also linked to every agent from 1 up to
/// `hub` (bounds around the initial distance), so that with `hub` above
/// the simulator's tile of half-edges one agent decides alone.
fn with_hub(n: usize, seed: u64, side: f64, hub: usize) -> (Formation, Vec<Vec2>) {
    let (f, x0) = random(n, seed, side);
    let mut edges: Vec<Edge> = f.edges().iter().filter(|e| e.a != 0 && e.b != 0).collect();
    for b in 1..=hub.min(n - 1) {
        let d = (x0[0] - x0[b]).norm().max(1e-3);
        edges.push(Edge {
            a: if b % 2 == 0 { 0 } else { b },
            b: if b % 2 == 0 { b } else { 0 },
            bounds: EdgeBounds::new(d, 0.5 * d, 1.5 * d).unwrap(),
        });
    }
    (Formation::new(vec![side * 0.3; n], edges).unwrap(), x0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Formations large enough to decide in tiles (draws first, the
    /// measurements and barriers in lanes) give every agent's own law on
    /// its own observation, bit for bit, for both laws, each kind of
    /// noise, serial and parallel, with an agent of more neighbours than a
    /// tile holds among them.
    #[test]
    fn noisy_commands_decided_in_tiles_equal_each_agents_own_law_bit_for_bit(
        n in 64usize..1400, seed in any::<u64>(), side in 1.0f64..30.0,
        hub in prop_oneof![Just(0usize), 200usize..400], kind in 0usize..4,
    ) {
        let (f, x0) = with_hub(n, seed, side, hub);
        let (distance, bearing, velocity) = [(0.05, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, 0.0, 0.1), (0.05, 0.02, 0.1)][kind];
        let noise = GaussianNoise { seed, distance, bearing, target_velocity: velocity };
        let blf = Blf { target_gain: 0.03, formation_gain: 0.05, clamp: 1e-3 };
        let qlf = Qlf { target_gain: 0.03, formation_gain: 0.05 };
        let (expected_blf, expected_qlf) = (law_bits((&f, &x0), &blf, &noise), law_bits((&f, &x0), &qlf, &noise));
        for parallel in [false, true] {
            prop_assert_eq!(decided_bits((&f, &x0), &blf, &noise, parallel), expected_blf.clone(), "BLF, parallel {}", parallel);
            prop_assert_eq!(decided_bits((&f, &x0), &qlf, &noise, parallel), expected_qlf.clone(), "QLF, parallel {}", parallel);
        }
    }
}

fn plan_matches<L: Law<2>, M: MeasurementModel<2>>(
    f: &Formation,
    x0: &[Vec2],
    law: &L,
    sensing: &M,
    reshape: &Reshape,
) {
    let target = Target::Straight {
        position: Vec2::new(0.0, 0.0),
        velocity: Vec2::new(0.1, 0.0),
    };
    let dynamics = SingleIntegrator { max_speed: 2.0 };
    let sites = [Vec2::new(3.0, 3.0), Vec2::new(-5.0, 1.0)].map(|center| ObstacleSite {
        center,
        obstacle: Obstacle {
            keep_out: 0.5,
            influence: 2.0,
            gain: 0.1,
        },
    });
    for (filter, obstacles, moving) in
        (0..8).map(|i| (i & 1 == 1, if i & 2 == 2 { 2 } else { 0 }, i & 4 == 4))
    {
        let sys = System {
            formation: f,
            target: &target,
            law,
            sensing,
            dynamics: &dynamics,
        };
        let plan = Simulator::plan(&sys, filter, obstacles, moving);
        let mut s = Simulator::new(sys, x0).unwrap();
        s.set_filter(filter.then(|| MeasurementFilter::new(0.4, 0.2).unwrap()));
        s.set_obstacles(&sites[..obstacles]);
        if moving {
            s.set_reshape(reshape, 0.01);
        }
        let what = format!(
            "{} agents, filter {filter}, {obstacles} obstacles, reshape {moving}",
            f.len()
        );
        assert_eq!(plan.footprint.total(), s.memory_bytes(), "{what}");
        assert_eq!(plan.edge_once, s.edge_once(), "{what}");
        assert_eq!(plan.terms_in_tiles, s.edge_terms_in_tiles(), "{what}");
        assert_eq!(plan.noisy_tiles, s.noisy_tiles(), "{what}");
        if !filter {
            // Per agent: position and command (2 × 16 B) and the chatter
            // sum (8 B); no random state and no distances kept for recorders.
            assert_eq!(plan.footprint.agents, f.len() * 40, "{what}");
        }
    }
    assert_eq!(Metrics::planned_bytes(f), Metrics::new(f).memory_bytes());
}

/// `cordon check` reports a run's memory from `Simulator::plan` and
/// `Metrics::planned_bytes`, which allocate nothing: they give what a
/// simulator and metrics built for the run hold, and whether it steps
/// edge-once, for every law, measurement model and option.
#[test]
fn planned_memory_and_path_equal_a_built_simulators() {
    for (n, group) in [3, 20, 1500, 5000]
        .into_iter()
        .flat_map(|n| [(n, false), (n, true)])
    {
        let (f, x0) = random(n, n as u64, 20.0);
        let f = if group { grouped(&f) } else { f };
        let change = Change {
            start: 0.0,
            duration: 1.0,
            edges: Vec::new(),
            desired: None,
            lower: None,
            upper: Some(1e6),
        };
        let (f, reshape) = Reshape::new(f, &[change], f64::INFINITY).unwrap();
        let noise = GaussianNoise {
            seed: 1,
            distance: 0.02,
            bearing: 0.0,
            target_velocity: 0.01,
        };
        let (blf, qlf) = (
            Blf::new(0.03, 0.05),
            Qlf {
                target_gain: 0.03,
                formation_gain: 0.05,
            },
        );
        plan_matches(&f, &x0, &blf, &Perfect, &reshape);
        plan_matches(&f, &x0, &qlf, &Perfect, &reshape);
        plan_matches(&f, &x0, &blf, &noise, &reshape);
        plan_matches(&f, &x0, &qlf, &noise, &reshape);
    }
}

/// Records every instant's positions and commands.
#[derive(Default)]
struct Trace(Vec<u64>);

impl Recorder<2> for Trace {
    fn record(
        &mut self,
        frame: &cordon_core::metrics::Frame<'_, 2>,
    ) -> Result<(), cordon_core::sim::RecordError> {
        for (p, u) in frame.positions.iter().zip(frame.commands) {
            self.0.extend([p[0], p[1], u[0], u[1]].map(f64::to_bits));
        }
        Ok(())
    }
}

fn run<L: Law<2>>(
    f: &Formation,
    x0: &[Vec2],
    law: &L,
    edge_once: bool,
    parallel: bool,
    every: usize,
) -> (Vec<u64>, Vec<u64>) {
    run_at(f, x0, law, (edge_once, parallel), every, 50.0)
}

/// [`run`], 1 s at `rate` (Hz).
fn run_at<L: Law<2>>(
    f: &Formation,
    x0: &[Vec2],
    law: &L,
    (edge_once, parallel): (bool, bool),
    every: usize,
    rate: f64,
) -> (Vec<u64>, Vec<u64>) {
    let motion = (Vec2::new(0.0, 0.0), Vec2::new(0.2, 0.1), 1.5);
    with_exact_simulator((f, x0, law), motion, edge_once, |s| {
        s.set_parallel(parallel);
        let mut trace = Trace::default();
        let r = if every == 0 {
            s.run_sampled(rate, 1.0, 1, &mut NoRecorder).unwrap()
        } else {
            s.run_sampled(rate, 1.0, every, &mut trace).unwrap()
        };
        let mut bits = report_bits(&r);
        bits.push(r.metrics.lyapunov_max_increase().to_bits());
        (bits, trace.0)
    })
}

#[test]
fn edge_once_runs_equal_per_agent_runs_with_and_without_recording() {
    let (f, x0) = random(300, 11, 12.0);
    let blf = Blf::new(0.03, 0.05);
    let qlf = Qlf {
        target_gain: 0.03,
        formation_gain: 0.05,
    };
    // The edges as drawn (an array of terms) and grouped by tile.
    for (f, how) in [(&f, "as drawn"), (&grouped(&f), "grouped")] {
        for every in [0, 1, 7] {
            assert_eq!(
                run(f, &x0, &blf, true, false, every),
                run(f, &x0, &blf, false, false, every),
                "BLF, {how}, every {every}"
            );
            assert_eq!(
                run(f, &x0, &qlf, true, false, every),
                run(f, &x0, &qlf, false, false, every),
                "QLF, {how}, every {every}"
            );
        }
    }
    // Some edges of this formation start outside their bounds, so the
    // violation statistics are compared too.
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let dynamics = SingleIntegrator { max_speed: 1.5 };
    let sys = System {
        formation: &f,
        target: &target,
        law: &blf,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let r = Simulator::new(sys, &x0)
        .unwrap()
        .run_sampled(50.0, 1.0, 1, &mut NoRecorder)
        .unwrap();
    let violated = r
        .metrics
        .edges()
        .iter()
        .filter(|e| e.first_violation.is_some())
        .count();
    assert!(
        violated > 0 && violated < f.edges().len(),
        "{violated} violated edges"
    );
}

#[test]
fn parallel_edge_once_runs_equal_serial_per_agent_runs() {
    let (f, x0) = random(PARALLEL_MIN_AGENTS + 3001, 5, 90.0);
    let blf = Blf::new(0.03, 0.05);
    // As drawn (an array of terms), and grouped by tile (the tiles split
    // over the threads).
    for (f, how) in [(&f, "as drawn"), (&grouped(&f), "grouped")] {
        let reference = run(f, &x0, &blf, false, false, 10);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let fast = pool.install(|| run(f, &x0, &blf, true, true, 10));
            assert_eq!(fast, reference, "BLF, {how}, {threads} threads");
        }
    }
    let qlf = Qlf {
        target_gain: 0.03,
        formation_gain: 0.05,
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    assert_eq!(
        pool.install(|| run(&f, &x0, &qlf, true, true, 0)),
        run(&f, &x0, &qlf, false, false, 0),
        "QLF"
    );
}

/// Every instant's time and positions.
#[derive(Default)]
struct Instants(Vec<(f64, Vec<Vec2>)>);

impl Recorder<2> for Instants {
    fn record(
        &mut self,
        frame: &cordon_core::metrics::Frame<'_, 2>,
    ) -> Result<(), cordon_core::sim::RecordError> {
        self.0.push((frame.t, frame.positions.to_vec()));
        Ok(())
    }
}

/// Each edge's time outside its bounds and first exit (s), counted in a
/// dense array from every instant of `instants`: `d² <= r_lo²` or
/// `d² >= r_hi²` puts the interval since the previous instant outside.
fn dense_violations(f: &Formation, instants: &[(f64, Vec<Vec2>)]) -> Vec<(u64, u64)> {
    let mut dense = vec![(0.0f64, None::<f64>); f.edges().len()];
    let mut t0 = None;
    for (t, x) in instants {
        let dt = t0.map_or(0.0, |t0| t - t0);
        for (d, e) in dense.iter_mut().zip(f.edges()) {
            let s = (x[e.a] - x[e.b]).norm_squared();
            let (lo, hi) = (e.bounds.lower, e.bounds.upper);
            if s <= lo * lo || s >= hi * hi {
                d.0 += dt;
                d.1.get_or_insert(*t);
            }
        }
        t0 = Some(*t);
    }
    dense
        .iter()
        .map(|&(time, first)| (time.to_bits(), first.unwrap_or(-1.0).to_bits()))
        .collect()
}

/// The violation records (kept only for edges that leave their bounds,
/// updated by parallel chunks and taken in after each instant's pass) hold
/// each edge's time outside and first exit as a dense count over every
/// instant does, bit for bit: on the edge-once path without recording (1
/// and 3 threads, and serial), whose bounds stream here, and on the
/// per-agent path (the metrics' own pass, in parallel chunks); edges leave
/// at several instants, and some never do.
#[test]
fn violation_records_equal_a_dense_count_over_every_instant() {
    let (f, x0) = random(16_000, 5, 130.0);
    assert!(f.edges().len() >= cordon_core::metrics::PARALLEL_MIN);
    assert!(streams_bounds(&f), "each edge's bounds its own, streamed");
    // The edges as drawn (one array of terms) and grouped by tile.
    for f in [grouped(&f), f] {
        let qlf = Qlf {
            target_gain: 0.03,
            formation_gain: 0.05,
        };
        let motion = (Vec2::new(0.0, 0.0), Vec2::new(0.2, 0.1), 1.5);
        let of = |r: &cordon_core::sim::Report<2>| -> Vec<(u64, u64)> {
            r.metrics
                .edges()
                .iter()
                .map(|e| {
                    (
                        e.time_outside.to_bits(),
                        e.first_violation.unwrap_or(-1.0).to_bits(),
                    )
                })
                .collect()
        };
        // Recording every instant takes the per-agent path and the metrics'
        // own pass.
        let (instants, per_agent) = with_exact_simulator((&f, &x0, &qlf), motion, false, |s| {
            let mut all = Instants::default();
            let r = s.run_sampled(50.0, 0.6, 1, &mut all).unwrap();
            (all.0, of(&r))
        });
        assert_eq!(instants.len(), 31);
        let dense = dense_violations(&f, &instants);
        let left = dense.iter().filter(|d| d.1 != (-1.0f64).to_bits()).count();
        assert!(
            left > 0 && left < dense.len(),
            "{left} of {} edges left their bounds",
            dense.len()
        );
        let firsts: std::collections::BTreeSet<u64> = dense.iter().map(|d| d.1).collect();
        assert!(firsts.len() > 3, "edges leave at {} instants", firsts.len() - 1);
        assert!(per_agent == dense, "per agent");
        let edge_once = |threads: usize, parallel: bool| -> Vec<(u64, u64)> {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                with_exact_simulator((&f, &x0, &qlf), motion, true, |s| {
                    s.set_parallel(parallel);
                    of(&s.run_sampled(50.0, 0.6, 1, &mut NoRecorder).unwrap())
                })
            })
        };
        for threads in [1, 3] {
            assert!(edge_once(threads, true) == dense, "edge-once, {threads} threads");
        }
        assert!(edge_once(1, false) == dense, "edge-once, serial");
    }
}

/// Edges that each carry their own bounds, more of them than the bound
/// table is looked up past, are read as a stream of squared bounds in edge
/// order (by noisy decides too, each half-edge its edge's, or, when the
/// edges are scattered, each its own copy in half-edge order), and the runs are the
/// same bits as every agent's own law's, serial and parallel, both laws,
/// exact and noisy; a formation with few distinct bounds keeps the table.
/// The planned memory counts the streams.
#[test]
fn edges_with_bounds_of_their_own_stream_them_with_the_same_runs() {
    // A ring of 15,000 agents 1 m apart, k = 2, each edge's bounds its own.
    let n = 15_000;
    let radius = n as f64 / std::f64::consts::TAU;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    let x0: Vec<Vec2> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            Vec2::new(radius * a.cos(), radius * a.sin()) * rng.random_range(0.999..1.001)
        })
        .collect();
    let edges = (1..=2)
        .flat_map(|j| (0..n).map(move |a| (a, (a + j) % n)))
        .map(|(a, b)| {
            let r = (x0[a] - x0[b]).norm() * rng.random_range(0.95..1.05);
            Edge {
                a,
                b,
                bounds: EdgeBounds::new(r, 0.8 * r, 1.2 * r).unwrap(),
            }
        })
        .collect();
    let f = Formation::new(vec![radius; n], edges).unwrap();
    assert_eq!(f.bound_table().len(), 2 * n);
    assert!(streams_bounds(&f));
    assert!(!streams_bounds(&random(300, 11, 12.0).0));
    let blf = Blf::new(0.03, 0.05);
    // Written offset by offset, the edge list is two segments by tile.
    assert!(tiles_and_memory(&f, &blf, &x0).0);
    let reference = run_at(&f, &x0, &blf, (false, false), 2, 10.0);
    assert_eq!(
        run_at(&f, &x0, &blf, (true, false), 2, 10.0),
        reference,
        "BLF, serial"
    );
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let parallel = pool.install(|| run_at(&f, &x0, &blf, (true, true), 2, 10.0));
    assert_eq!(parallel, reference, "BLF, 2 threads");
    // The same edges grouped by tile stream their bounds in their new order.
    let g = grouped(&f);
    assert!(streams_bounds(&g) && tiles_and_memory(&g, &blf, &x0).0);
    let reference_g = run_at(&g, &x0, &blf, (false, false), 2, 10.0);
    for parallel in [false, true] {
        let got = pool.install(|| run_at(&g, &x0, &blf, (true, parallel), 2, 10.0));
        assert_eq!(got, reference_g, "BLF, grouped, parallel {parallel}");
    }
    let qlf = Qlf {
        target_gain: 0.03,
        formation_gain: 0.05,
    };
    assert_eq!(
        command_bits(&f, &x0, &qlf, true),
        command_bits(&f, &x0, &qlf, false),
        "QLF"
    );
    // The edge-once run reads no table of the law's constants (40 B per
    // distinct bounds); leaving the path builds it, then decides the same.
    let motion = (Vec2::new(1.0, -2.0), Vec2::new(0.3, 0.1), 2.0);
    let (on, off, decided) = with_exact_simulator((&f, &x0, &blf), motion, true, |s| {
        let on = s.memory_bytes();
        s.set_edge_once(false);
        s.decide(0.7);
        (on, s.memory_bytes(), bits(s.commands()))
    });
    assert_eq!(off - on, 40 * f.bound_table().len());
    assert_eq!(decided, command_bits(&f, &x0, &blf, true));
    // Noisy tiles read the edges' squared bounds as a stream too.
    let noise = GaussianNoise {
        seed: 3,
        distance: 0.05,
        bearing: 0.01,
        target_velocity: 0.02,
    };
    let expected = law_bits((&f, &x0), &blf, &noise);
    for parallel in [false, true] {
        let got = pool.install(|| decided_bits((&f, &x0), &blf, &noise, parallel));
        assert_eq!(got, expected, "noisy, parallel {parallel}");
    }
    // Grouped by tile (two segments here), each half-edge reads its edge's
    // squared bounds in edge order, 24 B per edge, and the noisy one pass
    // hands them to the metrics; scattered edges keep a copy per half-edge
    // in CSR order, 48 B per edge. The same bits either way.
    let mut order: Vec<usize> = (0..f.edges().len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let scattered =
        Formation::new(f.standoffs().to_vec(), order.iter().map(|&e| f.edge(e)).collect()).unwrap();
    assert!(streams_bounds(&scattered) && LocalTiles::of(&scattered).is_none());
    let noisy_plan = |f: &Formation| {
        let (target, _) = decide_target();
        let dynamics = SingleIntegrator { max_speed: 2.0 };
        let sys = System {
            formation: f,
            target: &target,
            law: &blf,
            sensing: &noise,
            dynamics: &dynamics,
        };
        Simulator::plan(&sys, false, 0, false)
    };
    let (by_edge, by_half) = (noisy_plan(&f), noisy_plan(&scattered));
    assert!(by_edge.squares_by_edge && by_edge.noisy_tiles && by_edge.hands_metrics_squares);
    assert!(!by_half.squares_by_edge && !by_half.noisy_tiles && !by_half.hands_metrics_squares);
    let tiles = LocalTiles::of(&f).unwrap().bytes();
    assert_eq!(
        by_half.footprint.edges + tiles,
        by_edge.footprint.edges + 24 * f.edges().len()
    );
    let expected = law_bits((&scattered, &x0), &blf, &noise);
    for parallel in [false, true] {
        let got = pool.install(|| decided_bits((&scattered, &x0), &blf, &noise, parallel));
        assert_eq!(got, expected, "noisy, scattered, parallel {parallel}");
    }
    // The metrics hold the squared bounds (16 B per distinct bounds) only
    // for their own pass: the fused edge-once run, which streams them,
    // holds none; the first instant their own pass observes builds them.
    let mut m = Metrics::new(&f);
    m.set_proximity(false);
    let (fused, own) = (
        Metrics::planned_footprint(&f, false).total(),
        Metrics::planned_footprint(&f, true).total(),
    );
    assert_eq!(own - fused, 16 * f.bound_table().len());
    assert_eq!(m.memory_bytes(), fused);
    let commands = vec![Vec2::zeros(); n];
    m.observe(
        &f,
        &cordon_core::metrics::Frame {
            t: 0.0,
            positions: &x0,
            commands: &commands,
            target_position: Vec2::zeros(),
            target_velocity: Vec2::zeros(),
            edge_distances: cordon_core::metrics::EdgeDistances::OfEnds(f.endpoints()),
            target_distances: cordon_core::metrics::TargetDistances::OfPositions,
            lyapunov: None,
            full: false,
            applied: true,
            measured: None,
        },
    );
    assert_eq!(m.memory_bytes(), own);
    let (f, reshape) = Reshape::new(f, &[], f64::INFINITY).unwrap();
    // Tracking moving bounds adds each edge's running margin and the
    // metrics' own copy of the bound table, as planned.
    let mut m = Metrics::new(&f);
    m.set_proximity(false);
    m.track_bounds(&reshape, 0.0);
    assert_eq!(
        m.memory_bytes(),
        (Metrics::planned_footprint(&f, true) + Metrics::planned_moving_bounds(&f)).total()
    );
    plan_matches(&f, &x0, &blf, &Perfect, &reshape);
    plan_matches(&f, &x0, &blf, &noise, &reshape);
    // A filtered noisy run decides agent by agent: from the stream of its
    // edges' squared bounds in edge order (the edges are grouped), or, with (unchanging) moving bounds, from
    // the table of the law's constants; the same bits either way.
    let (target, _) = decide_target();
    let dynamics = SingleIntegrator { max_speed: 2.0 };
    let filtered = |moving: bool| {
        let sys = System {
            formation: &f,
            target: &target,
            law: &blf,
            sensing: &noise,
            dynamics: &dynamics,
        };
        let mut s = Simulator::new(sys, &x0).unwrap();
        s.set_filter(Some(MeasurementFilter::new(0.4, 0.2).unwrap()));
        if moving {
            s.set_reshape(&reshape, 0.01);
        }
        s.decide(DECIDE_AT);
        bits(s.commands())
    };
    let (streamed, looked_up) = (filtered(false), filtered(true));
    assert_eq!(streamed.len(), 2 * n);
    let differ = streamed.iter().zip(&looked_up).filter(|(a, b)| a != b).count();
    assert_eq!(
        differ, 0,
        "filtered: components that differ, streamed against the table"
    );
}

#[test]
fn edge_once_commands_in_three_dimensions_equal_each_agents_own_law() {
    use cordon_core::Vector;
    let (f, x2) = random(300, 8, 10.0);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(8);
    let x0: Vec<Vector<3>> = x2
        .iter()
        .map(|p| Vector::<3>::new(p[0], p[1], rng.random::<f64>() * 3.0))
        .collect();
    let target = Target::Straight {
        position: Vector::<3>::new(1.0, 2.0, 0.5),
        velocity: Vector::<3>::new(0.2, 0.0, 0.1),
    };
    let law = Blf::new(0.03, 0.05);
    let dynamics = SingleIntegrator { max_speed: 2.0 };
    let commands = |edge_once: bool, f: &Formation| {
        let sys = System {
            formation: f,
            target: &target,
            law: &law,
            sensing: &Perfect,
            dynamics: &dynamics,
        };
        let mut s = Simulator::new(sys, &x0).unwrap();
        s.set_edge_once(edge_once);
        s.decide(0.3);
        s.commands()
            .iter()
            .flat_map(|u| u.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    assert_eq!(commands(true, &f), commands(false, &f));
    let g = grouped(&f);
    assert!(tiles_and_memory(&g, &law, &x0).0);
    assert_eq!(commands(true, &g), commands(false, &g));
}

#[test]
fn non_finite_runs_stop_at_the_same_instant_on_both_paths() {
    // Commands saturate even when they overflow, so start one agent at
    // infinity: its distances are not finite at the first instant.
    let (f, mut x0) = random(100, 2, 10.0);
    x0[7] = Vec2::new(f64::INFINITY, 0.0);
    let law = Blf::new(0.03, 0.05);
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let dynamics = SingleIntegrator { max_speed: 1.0 };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let stop = |edge_once: bool| {
        let mut s = Simulator::new(sys, &x0).unwrap();
        s.set_edge_once(edge_once);
        match s.run_sampled(50.0, 1.0, 1000, &mut NoRecorder) {
            Err(cordon_core::sim::SimError::NonFinite { t }) => t,
            other => panic!("expected a non-finite stop, got {:?}", other.map(|r| r.steps)),
        }
    };
    assert_eq!(stop(true), stop(false));
}

#[test]
fn saturating_a_block_with_a_non_finite_command_matches_the_scalar_saturation() {
    use cordon_core::dynamics::AgentDynamics;
    let d = SingleIntegrator { max_speed: 2.0 };
    let mut u: Vec<Vec2> = (0..300)
        .map(|i| Vec2::new((i as f64 - 150.0) * 0.05, (i % 7) as f64 - 3.0))
        .collect();
    u[5] = Vec2::new(f64::INFINITY, 1.0);
    u[270] = Vec2::new(3e200, -4e200);
    let expect: Vec<Vec2> = u.iter().map(|&v| saturate(v, 2.0)).collect();
    d.saturate_all(&mut u);
    for (a, b) in u.iter().zip(&expect) {
        let bits = |v: &Vec2| [v[0].to_bits(), v[1].to_bits()];
        // NaN results may differ in payload only where both are NaN.
        if a.iter().chain(b.iter()).any(|c| c.is_nan()) {
            assert!(
                a.iter().zip(b.iter()).all(|(x, y)| x.is_nan() == y.is_nan()),
                "{a} vs {b}"
            );
        } else {
            assert_eq!(bits(a), bits(b), "{a} vs {b}");
        }
    }
}

#[test]
fn edge_once_is_used_only_with_exact_measurements() {
    let (f, x0) = random(20, 3, 5.0);
    let law = Blf::new(0.03, 0.01);
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let dynamics = SingleIntegrator { max_speed: 1.0 };
    let noise = GaussianNoise {
        seed: 1,
        distance: 0.01,
        bearing: 0.0,
        target_velocity: 0.0,
    };
    let noisy = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &noise,
        dynamics: &dynamics,
    };
    let mut s = Simulator::new(noisy, &x0).unwrap();
    s.set_edge_once(true);
    assert!(!s.edge_once());
    let exact = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let mut s = Simulator::new(exact, &x0).unwrap();
    s.set_edge_once(true);
    assert!(s.edge_once());
    // By default, only from EDGE_ONCE_MIN_EDGES edges on: a path of 31 and
    // one of 32 edges.
    for (edges, on) in [(EDGE_ONCE_MIN_EDGES - 1, false), (EDGE_ONCE_MIN_EDGES, true)] {
        let chain = Formation::new(
            vec![1.0; edges + 1],
            (0..edges)
                .map(|a| Edge {
                    a,
                    b: a + 1,
                    bounds: EdgeBounds::new(1.0, 0.5, 1.5).unwrap(),
                })
                .collect(),
        )
        .unwrap();
        let y: Vec<Vec2> = (0..=edges).map(|i| Vec2::new(i as f64, 0.0)).collect();
        let sys = System {
            formation: &chain,
            ..exact
        };
        assert_eq!(Simulator::new(sys, &y).unwrap().edge_once(), on, "{edges} edges");
    }
    let (big, y0) = random(200, 3, 20.0);
    let exact = System {
        formation: &big,
        ..exact
    };
    assert!(Simulator::new(exact, &y0).unwrap().edge_once());
}

/// Each recorded frame's edge and target distances, as bits.
#[derive(Default)]
struct Distances {
    edges: Vec<Vec<u64>>,
    targets: Vec<Vec<u64>>,
    last_positions: Vec<Vec2>,
    last_target: Option<Vec2>,
}

impl Recorder<2> for Distances {
    fn record(
        &mut self,
        frame: &cordon_core::metrics::Frame<'_, 2>,
    ) -> Result<(), cordon_core::sim::RecordError> {
        assert_eq!(frame.edge_distances().len(), frame.edge_count());
        self.edges
            .push(frame.edge_distances().map(f64::to_bits).collect());
        self.targets
            .push(frame.target_distances().map(f64::to_bits).collect());
        self.last_positions = frame.positions.to_vec();
        self.last_target = Some(frame.target_position);
        Ok(())
    }
}

/// The simulator keeps no array of distances for recorders (8 B per agent
/// and per edge): a recorded frame computes each from its positions when
/// read, and they are the distances of the formation's edges between
/// those positions, bit for bit the metrics' final ones (the per-agent
/// state is checked in `plan_matches`).
#[test]
fn recorders_read_distances_from_the_frames_positions() {
    let (f, x0) = random(1500, 5, 20.0);
    let blf = Blf::new(0.03, 0.05);
    let motion = (Vec2::new(0.0, 0.0), Vec2::new(0.2, 0.1), 1.5);
    let mut rec = Distances::default();
    let r = with_exact_simulator((&f, &x0, &blf), motion, true, |s| {
        s.run_sampled(50.0, 1.0, 7, &mut rec).unwrap()
    });
    assert!(rec.edges.len() >= 8, "{} frames", rec.edges.len());
    let (p, xt) = (&rec.last_positions, rec.last_target.unwrap());
    let want: Vec<u64> = f
        .edges()
        .iter()
        .map(|e| (p[e.a] - p[e.b]).norm().to_bits())
        .collect();
    assert_eq!(rec.edges.last().unwrap(), &want);
    let finals: Vec<u64> = (0..f.edges().len())
        .map(|e| r.metrics.edge(e).final_distance.to_bits())
        .collect();
    assert_eq!(rec.edges.last().unwrap(), &finals);
    let want: Vec<u64> = p.iter().map(|q| (q - xt).norm().to_bits()).collect();
    assert_eq!(rec.targets.last().unwrap(), &want);
    // The frames moved: the first and last distances differ.
    assert_ne!(rec.edges.first(), rec.edges.last());
}

/// A noisy run of `f` from `x0` under `law` with `noise`, 0.6 s at 50 Hz,
/// recording every 7th instant, split over the current pool's threads or
/// not, deciding and observing in one pass if `tiles` and the formation
/// allows it (`allowed`, checked): the report's bits, W's largest increase
/// and the recorded frames, and how many edges were found outside their
/// bounds.
fn noisy_run<L: Law<2>>(
    (f, x0, law, noise): (&Formation, &[Vec2], &L, &GaussianNoise),
    (tiles, allowed, parallel): (bool, bool, bool),
) -> Result<(Vec<u64>, Vec<u64>, usize), cordon_core::sim::SimError> {
    let target = Target::Straight {
        position: Vec2::new(1.0, -2.0),
        velocity: Vec2::new(0.3, 0.1),
    };
    let dynamics = SingleIntegrator { max_speed: 1.5 };
    let sys = System {
        formation: f,
        target: &target,
        law,
        sensing: noise,
        dynamics: &dynamics,
    };
    let plan = Simulator::plan(&sys, false, 0, false);
    let mut s = Simulator::new(sys, x0).unwrap();
    assert_eq!(plan.noisy_tiles, allowed);
    assert_eq!(plan.footprint.total(), s.memory_bytes());
    s.set_noisy_tiles(tiles);
    s.set_parallel(parallel);
    assert_eq!(s.noisy_tiles(), tiles && allowed);
    let mut trace = Trace::default();
    let r = s.run_sampled(50.0, 0.6, 7, &mut trace)?;
    let mut bits = report_bits(&r);
    bits.push(r.metrics.lyapunov_max_increase().to_bits());
    let violated = r
        .metrics
        .edges()
        .iter()
        .filter(|e| e.first_violation.is_some())
        .count();
    Ok((bits, trace.0, violated))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6))]

    /// Noisy runs whose decides and metrics are one pass, tile by tile,
    /// report what the separate passes report, bit for bit: every edge's
    /// statistics and violation records, the order, the closest
    /// approaches, the commands' statistics and the recorded frames, for
    /// both laws (QLF on grouped edges), from one tile to three, serial
    /// and split over threads.
    #[test]
    fn noisy_runs_observed_in_the_deciding_pass_report_the_same_bits(
        n in 64usize..2600, seed in any::<u64>(), side in 3.0f64..40.0, parallel in any::<bool>()
    ) {
        let (f, x0) = random(n, seed, side);
        let noise = GaussianNoise { seed, distance: 0.05, bearing: 0.01, target_velocity: 0.02 };
        let blf = Blf::new(0.03, 0.05);
        let qlf = Qlf { target_gain: 0.03, formation_gain: 0.05 };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        // Grouped by tile (always allowed), and as drawn: allowed when one
        // tile holds every agent, else in too many segments, and then the
        // separate passes run either way.
        for (g, laws) in [(grouped(&f), 2), (f.clone(), 1)] {
            let allowed = cordon_core::edge_once::LocalTiles::of(&g).is_some();
            let one = pool.install(|| noisy_run((&g, &x0, &blf, &noise), (true, allowed, parallel))).unwrap();
            let separate = noisy_run((&g, &x0, &blf, &noise), (false, allowed, false)).unwrap();
            prop_assert_eq!(one, separate, "BLF, allowed {}", allowed);
            if laws == 2 {
                let one = pool.install(|| noisy_run((&g, &x0, &qlf, &noise), (true, allowed, parallel))).unwrap();
                let separate = noisy_run((&g, &x0, &qlf, &noise), (false, allowed, false)).unwrap();
                prop_assert_eq!(one, separate, "QLF, allowed {}", allowed);
            }
        }
    }
}

/// The noisy one pass reports what the separate passes report, bit for
/// bit, serial and on 3 threads: with edges found outside their bounds, an
/// agent with more neighbours than a tile holds, bounds shared through the
/// table, bounds streamed in edge order (the metrics then holding no table
/// of their own), and a run stopped by a non-finite distance.
#[test]
fn noisy_runs_in_one_pass_keep_violations_hubs_shared_and_streamed_bounds_and_non_finite_stops() {
    let noise = GaussianNoise {
        seed: 5,
        distance: 0.05,
        bearing: 0.01,
        target_velocity: 0.02,
    };
    let blf = Blf::new(0.03, 0.05);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
    let same = |f: &Formation, x0: &[Vec2], what: &str| {
        let reference = noisy_run((f, x0, &blf, &noise), (false, true, false));
        for parallel in [false, true] {
            let one = pool.install(|| noisy_run((f, x0, &blf, &noise), (true, true, parallel)));
            match (&one, &reference) {
                (Ok(a), Ok(b)) => assert_eq!(a, b, "{what}, parallel {parallel}"),
                (Err(a), Err(b)) => assert_eq!(format!("{a:?}"), format!("{b:?}"), "{what}"),
                _ => panic!("{what}: {:?} against {:?}", one.is_ok(), reference.is_ok()),
            }
        }
        reference
    };
    // Edges found outside their bounds get their records in either pass.
    let (f, x0) = random(2100, 4, 30.0);
    let g = grouped(&f);
    let (_, _, violated) = same(&g, &x0, "random").unwrap();
    assert!(
        violated > 0 && violated < g.edges().len(),
        "{violated} violated edges"
    );
    // An agent with more neighbours than a tile of half-edges holds
    // decides alone, from its chunk's scratch list.
    let (h, x0h) = with_hub(1500, 6, 20.0, 300);
    let h = grouped(&h);
    assert!(h.degree(0) > 256);
    assert!(same(&h, &x0h, "hub").is_ok());
    // A ring of two neighbours each side, written offset by offset (two
    // segments of edges), whose edges share one bound per offset: the
    // law's constants from the table rather than streamed.
    let n = 3000;
    let ring_x0: Vec<Vec2> = (0..n)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            Vec2::new(a.cos(), a.sin()) * 480.0
        })
        .collect();
    let ring = Formation::new(
        vec![480.0; n],
        (1..=2)
            .flat_map(|o| {
                let d = (ring_x0[0] - ring_x0[o]).norm();
                let bounds = EdgeBounds::new(d, 0.9 * d, 1.1 * d).unwrap();
                (0..n).map(move |a| Edge {
                    a,
                    b: (a + o) % n,
                    bounds,
                })
            })
            .collect(),
    )
    .unwrap();
    assert!(!streams_bounds(&ring));
    let tiles = cordon_core::edge_once::LocalTiles::of(&ring).unwrap();
    assert_eq!(tiles.segments, 2);
    assert!(same(&ring, &ring_x0, "shared bounds").is_ok());
    // Edges that each carry their own bounds stream them: the one pass
    // reads each edge's squared bounds in edge order and hands them to the
    // metrics, which keep the same records as their own pass does from
    // their table, and build no table (16 B per distinct bounds).
    let n = 22_000;
    let radius = n as f64 / std::f64::consts::TAU;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(13);
    let own_x0: Vec<Vec2> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            Vec2::new(a.cos(), a.sin()) * radius
        })
        .collect();
    let own = Formation::new(
        vec![radius; n],
        (1..=2)
            .flat_map(|o| (0..n).map(move |a| (a, (a + o) % n)))
            .map(|(a, b)| {
                let d = (own_x0[a] - own_x0[b]).norm();
                Edge {
                    a,
                    b,
                    bounds: EdgeBounds::new(
                        d,
                        d * rng.random_range(0.9..0.9999),
                        d * rng.random_range(1.0001..1.1),
                    )
                    .unwrap(),
                }
            })
            .collect(),
    )
    .unwrap();
    assert!(streams_bounds(&own) && LocalTiles::of(&own).is_some());
    let (_, _, violated) = same(&own, &own_x0, "own bounds").unwrap();
    assert!(
        violated > 0 && violated < own.edges().len(),
        "{violated} violated edges"
    );
    let metrics_bytes = |tiles: bool| {
        let target = Target::Stationary {
            position: Vec2::zeros(),
        };
        let dynamics = SingleIntegrator { max_speed: 1.5 };
        let sys = System {
            formation: &own,
            target: &target,
            law: &blf,
            sensing: &noise,
            dynamics: &dynamics,
        };
        let mut s = Simulator::new(sys, &own_x0).unwrap();
        s.set_noisy_tiles(tiles);
        assert_eq!(s.noisy_tiles(), tiles);
        let r = s.run_sampled(50.0, 0.1, 1, &mut NoRecorder).unwrap();
        r.metrics.memory_bytes()
    };
    assert_eq!(
        metrics_bytes(false) - metrics_bytes(true),
        16 * own.bound_table().len()
    );
    // A run whose distances stop being finite stops at the same instant.
    let mut x0 = x0;
    x0[1500] = Vec2::new(f64::INFINITY, 0.0);
    assert!(same(&g, &x0, "non-finite").is_err());
}
