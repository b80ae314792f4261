//! Simulator benchmarks (divan): one step and whole runs of the paper's
//! presets, one step of large rings and the build of a ring's proximity
//! lists. `cargo bench -p cordon-core`.
//! `bench/compare.py` puts the whole-run figures beside NumPy's.

use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::generate::ring;
use cordon_core::law::Blf;
use cordon_core::sensing::{GaussianNoise, Perfect};
use cordon_core::sim::{NoRecorder, Simulator, System};
use cordon_core::target::{Direction, Target};
use cordon_core::Vec2;
use divan::Bencher;

fn main() {
    divan::main();
}

fn paper() -> (Formation, Vec<Vec2>) {
    let s3 = 3.0_f64.sqrt();
    let e = |a, b, d, lo, hi| Edge {
        a,
        b,
        bounds: EdgeBounds::new(d, lo, hi).unwrap(),
    };
    let f = Formation::new(
        vec![2.0; 3],
        vec![
            e(0, 1, 2.0, 1.8, 2.2),
            e(1, 2, 2.0 * s3, 3.2, 3.6),
            e(2, 0, 4.0, 3.8, 4.2),
        ],
    )
    .unwrap();
    (
        f,
        vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, s3), Vec2::new(4.0, 0.0)],
    )
}

const STRAIGHT: Target<2> = Target::Straight {
    position: Vec2::new(6.0, 4.0),
    velocity: Vec2::new(0.2, 0.2),
};

const CIRCLE: Target<2> = Target::Circle {
    center: Vec2::new(6.0, 9.0),
    radius: 5.0,
    speed: 1.0,
    phase: -std::f64::consts::FRAC_PI_2,
    direction: Direction::Ccw,
};

const NOISE: GaussianNoise = GaussianNoise {
    seed: 7,
    distance: 0.02,
    bearing: 0.0,
    target_velocity: 0.02,
};

const DYN: SingleIntegrator = SingleIntegrator { max_speed: 3.0 };

/// The benches' system: `f` tracking `target` under `law`, measured by
/// `sensing`, each agent a single integrator at 3 m/s.
fn system<'a, M>(
    f: &'a Formation,
    target: &'a Target<2>,
    law: &'a Blf,
    sensing: &'a M,
) -> System<'a, 2, Target<2>, Blf, M, SingleIntegrator> {
    System {
        formation: f,
        target,
        law,
        sensing,
        dynamics: &DYN,
    }
}

/// The rings' target, standing at their centre.
const AT_ORIGIN: Target<2> = Target::Stationary {
    position: Vec2::new(0.0, 0.0),
};

/// One sense-decide-advance step of the paper's three agents.
#[divan::bench]
fn paper_step(b: Bencher) {
    let (f, x0) = paper();
    let law = Blf::new(0.03, 0.01);
    let sys = system(&f, &STRAIGHT, &law, &Perfect);
    let mut s = Simulator::new(sys, &x0).unwrap();
    b.bench_local(|| {
        s.decide(divan::black_box(1.0));
        s.advance(0.01);
    });
}

/// The whole `paper-straight` preset: 10,000 steps with metrics, no output.
#[divan::bench]
fn paper_straight_run(b: Bencher) {
    let (f, x0) = paper();
    let law = Blf::new(0.03, 0.01);
    b.bench_local(|| {
        let sys = system(&f, &STRAIGHT, &law, &Perfect);
        Simulator::new(sys, &x0)
            .unwrap()
            .run_sampled(100.0, 100.0, 1_000_000, &mut NoRecorder)
            .unwrap()
    });
}

/// The whole `paper-circle-noisy` preset: 6,000 steps with noise and metrics.
#[divan::bench]
fn paper_circle_noisy_run(b: Bencher) {
    let (f, x0) = paper();
    let law = Blf::new(0.03, 0.01);
    b.bench_local(|| {
        let sys = system(&f, &CIRCLE, &law, &NOISE);
        Simulator::new(sys, &x0)
            .unwrap()
            .run_sampled(100.0, 60.0, 1_000_000, &mut NoRecorder)
            .unwrap()
    });
}

fn ring_formation(n: usize) -> (Formation, Vec<Vec2>) {
    let (p, pairs) = ring(n, 2, 1.0).unwrap();
    let edges = pairs
        .into_iter()
        .map(|(a, b)| {
            let d = (p[a] - p[b]).norm();
            Edge {
                a,
                b,
                bounds: EdgeBounds::new(d, 0.9 * d, 1.1 * d).unwrap(),
            }
        })
        .collect();
    let r = p[0].norm();
    (Formation::new(vec![r; n], edges).unwrap(), p)
}

/// One step (decide, advance) of a ring with k = 2, in parallel, by the
/// edge-once path (`edge_once = true`) or with every agent evaluating its
/// own observation (`false`).
#[divan::bench(args = [10_000, 100_000, 1_000_000], consts = [true, false], sample_count = 20)]
fn ring_step<const EDGE_ONCE: bool>(b: Bencher, n: usize) {
    let (f, x0) = ring_formation(n);
    let law = Blf::new(0.03, 0.01);
    let sys = system(&f, &AT_ORIGIN, &law, &Perfect);
    let mut s = Simulator::new(sys, &x0).unwrap();
    s.set_edge_once(EDGE_ONCE);
    b.counter(divan::counter::ItemsCount::new(n)).bench_local(|| {
        s.decide(0.0);
        s.advance(0.01);
    });
}

/// One noisy decide of a ring with k = 2 (distance and target-velocity
/// noise, σ = 0.02, seven normal draws per agent), in parallel: the
/// per-agent path noisy runs take, its random streams included.
#[divan::bench(args = [100_000], sample_count = 30)]
fn ring_decide_noisy(b: Bencher, n: usize) {
    let (f, x0) = ring_formation(n);
    let law = Blf::new(0.03, 0.01);
    let sys = system(&f, &AT_ORIGIN, &law, &NOISE);
    let mut s = Simulator::new(sys, &x0).unwrap();
    let mut t = 0.0;
    b.counter(divan::counter::ItemsCount::new(n)).bench_local(|| {
        s.decide(t);
        t += 0.01;
    });
}

/// A noisy run of a ring with k = 2 (the noise of [`ring_decide_noisy`]),
/// 0.3 s at 100 Hz with every metric, in parallel: decides and the
/// metrics' edge and agent passes in one pass tile by tile (`TILES =
/// true`), or the decide then the metrics' own passes (`false`). Each
/// iteration builds the run's metrics and proximity lists too.
#[divan::bench(args = [100_000], consts = [true, false], sample_count = 10)]
fn ring_run_noisy<const TILES: bool>(b: Bencher, n: usize) {
    let (f, x0) = ring_formation(n);
    let law = Blf::new(0.03, 0.01);
    b.counter(divan::counter::ItemsCount::new(n * 30))
        .bench_local(|| {
            let sys = system(&f, &AT_ORIGIN, &law, &NOISE);
            let mut s = Simulator::new(sys, &x0).unwrap();
            s.set_noisy_tiles(TILES);
            s.run_sampled(100.0, 0.3, 1_000_000, &mut NoRecorder).unwrap()
        });
}

/// The proximity lists of the order and collision checks built at a
/// ring's first instant (`Metrics::proximity_footprint` builds them as the
/// run does): the closest-approach bound, the agent pairs, the edge pairs
/// and the pairs that intersect at the start.
#[divan::bench(args = [100_000, 1_000_000], sample_count = 5)]
fn ring_proximity_build(b: Bencher, n: usize) {
    let (f, x0) = ring_formation(n);
    b.counter(divan::counter::ItemsCount::new(n))
        .bench_local(|| cordon_core::metrics::Metrics::proximity_footprint(&f, &x0));
}
