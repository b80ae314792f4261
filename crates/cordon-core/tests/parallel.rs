//! Parallel stepping gives the same bits as serial stepping, for any thread
//! count, with and without noise.

mod common;

use common::report_bits;
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::Blf;
use cordon_core::sensing::{GaussianNoise, MeasurementModel, Perfect};
use cordon_core::sim::{NoRecorder, Report, Simulator, System, PARALLEL_MIN_AGENTS};
use cordon_core::target::Target;
use cordon_core::Vec2;

/// A ring of `n` agents, 1 m apart, each linked to 2 neighbours on each side.
fn ring(n: usize) -> (Formation, Vec<Vec2>) {
    let radius = n as f64 / std::f64::consts::TAU;
    let pos: Vec<Vec2> = (0..n)
        .map(|i| {
            let th = std::f64::consts::TAU * i as f64 / n as f64;
            Vec2::new(radius * th.cos(), radius * th.sin())
        })
        .collect();
    let mut edges = Vec::new();
    for i in 0..n {
        for o in 1..=2 {
            let j = (i + o) % n;
            let d = (pos[i] - pos[j]).norm();
            edges.push(Edge {
                a: i,
                b: j,
                bounds: EdgeBounds::new(d, 0.9 * d, 1.1 * d).unwrap(),
            });
        }
    }
    (Formation::new(vec![radius; n], edges).unwrap(), pos)
}

fn run<M: MeasurementModel<2>>(
    f: &Formation,
    x0: &[Vec2],
    sensing: &M,
    parallel: bool,
    threads: usize,
) -> Report<2>
where
{
    let target = Target::Straight {
        position: Vec2::new(0.0, 0.0),
        velocity: Vec2::new(0.1, 0.0),
    };
    // K_T scaled with the ring radius so the target term is well damped.
    let radius = x0[0].norm();
    let law = Blf::new(0.03 * 4.0 / (radius * radius), 0.01);
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    let sys = System {
        formation: f,
        target: &target,
        law: &law,
        sensing,
        dynamics: &dynamics,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut s = Simulator::new(sys, x0).unwrap();
        s.set_parallel(parallel);
        s.run_sampled(100.0, 0.5, 10, &mut NoRecorder).unwrap()
    })
}

#[test]
fn parallel_stepping_is_bit_identical_to_serial_for_any_thread_count() {
    let n = PARALLEL_MIN_AGENTS + 1500;
    let (f, x0) = ring(n);
    let noise = GaussianNoise {
        seed: 99,
        distance: 0.01,
        bearing: 0.005,
        target_velocity: 0.01,
    };
    let serial = report_bits(&run(&f, &x0, &noise, false, 1));
    for threads in [1, 2, 3] {
        assert_eq!(
            serial,
            report_bits(&run(&f, &x0, &noise, true, threads)),
            "{threads} threads, noisy"
        );
    }
    let serial = report_bits(&run(&f, &x0, &Perfect, false, 1));
    assert_eq!(
        serial,
        report_bits(&run(&f, &x0, &Perfect, true, 2)),
        "noise-free"
    );
}

#[test]
fn large_ring_keeps_its_bounds_under_blf() {
    let (f, x0) = ring(PARALLEL_MIN_AGENTS * 2);
    let r = run(&f, &x0, &Perfect, true, 2);
    assert!(!r.metrics.bounds_violated());
    assert!(r.metrics.cyclic_order_preserved());
}

#[test]
fn parallel_run_started_outside_the_pool_matches_serial() {
    // From outside rayon's pool the loop moves onto a worker; same bits.
    let (f, x0) = ring(PARALLEL_MIN_AGENTS + 100);
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let radius = x0[0].norm();
    let law = Blf::new(0.12 / (radius * radius), 0.01);
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    let noise = GaussianNoise {
        seed: 4,
        distance: 0.01,
        bearing: 0.0,
        target_velocity: 0.01,
    };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &noise,
        dynamics: &dynamics,
    };
    let mut a = Simulator::new(sys, &x0).unwrap();
    a.set_parallel(true);
    let ra = a.run_sampled(100.0, 0.3, 5, &mut NoRecorder).unwrap();
    let mut b = Simulator::new(sys, &x0).unwrap();
    b.set_parallel(false);
    let rb = b.run_sampled(100.0, 0.3, 5, &mut NoRecorder).unwrap();
    assert_eq!(report_bits(&ra), report_bits(&rb));
}
