//! The order check that sees edge crossings and the closest approaches,
//! against brute force over all pairs.

use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::geometry::{orientation_sign, signed_area2};
use cordon_core::metrics::{EdgeDistances, Frame, Metrics, OrderChangeKind, TargetDistances};
use cordon_core::Vec2;

/// A small deterministic generator in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn edge(f: &[Vec2], a: usize, b: usize) -> Edge {
    let d = (f[a] - f[b]).norm();
    Edge {
        a,
        b,
        bounds: EdgeBounds::new(d, 0.5 * d, 2.0 * d).unwrap(),
    }
}

/// Feeds `frames` (positions per instant, `dt` apart) to fresh metrics,
/// telling them each step's largest displacement when `bounded`.
fn observe(f: &Formation, frames: &[Vec<Vec2>], target: &[Vec2], dt: f64, bounded: bool) -> Metrics {
    let n = f.len();
    let mut m = Metrics::new(f);
    let commands = vec![Vec2::zeros(); n];
    let edge_d = vec![0.0; f.edges().len()];
    let target_d = vec![0.0; n];
    for (i, p) in frames.iter().enumerate() {
        if bounded && i > 0 {
            let moved = p
                .iter()
                .zip(&frames[i - 1])
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            m.allow_motion(moved);
        }
        let frame = Frame {
            t: i as f64 * dt,
            positions: p,
            commands: &commands,
            target_position: target[i],
            target_velocity: Vec2::zeros(),
            edge_distances: EdgeDistances::Given(&edge_d),
            target_distances: TargetDistances::Given(&target_d),
            lyapunov: None,
            full: i + 1 == frames.len(),
            applied: i + 1 < frames.len(),
            measured: None,
        };
        m.observe(f, &frame);
    }
    m
}

/// Agent k of a pentagon of radius 1 at angle 2πk/5 · (1 + s): s = 0 is the
/// pentagon, s = 1 the star (each agent where the pentagon's second
/// neighbour was).
fn folding(s: f64) -> Vec<Vec2> {
    (0..5)
        .map(|k| {
            let th = std::f64::consts::TAU * k as f64 / 5.0 * (1.0 + s);
            Vec2::new(th.cos(), th.sin())
        })
        .collect()
}

#[test]
fn order_check_sees_a_ring_folding_into_a_star() {
    let x0 = folding(0.0);
    let f = Formation::new(vec![1.0; 5], (0..5).map(|k| edge(&x0, k, (k + 1) % 5)).collect()).unwrap();
    assert!(
        f.triangles().is_empty(),
        "a ring of five has no triangle to watch"
    );
    let frames: Vec<Vec<Vec2>> = (0..=100).map(|i| folding(i as f64 / 100.0)).collect();
    let target = vec![Vec2::zeros(); frames.len()];
    for bounded in [true, false] {
        let m = observe(&f, &frames, &target, 0.1, bounded);
        assert!(!m.cyclic_order_preserved());
        let c = m.order_change().unwrap();
        assert_eq!(c.kind, OrderChangeKind::Crossing);
        assert_eq!(c.agents.len(), 4);
        assert_eq!(Some(c.time), m.order_changed_at());
        // The star is reached at s = 1; edges start crossing well before.
        assert!(c.time > 0.0 && c.time < 10.0, "{}", c.time);
        // The first instant two edges cross, by brute force.
        let first = frames.iter().position(|p| any_new_crossing(&f, &x0, p)).unwrap();
        assert_eq!(c.time, first as f64 * 0.1);
    }
}

#[test]
fn order_check_keeps_a_rotating_ring() {
    let x0 = folding(0.0);
    let f = Formation::new(vec![1.0; 5], (0..5).map(|k| edge(&x0, k, (k + 1) % 5)).collect()).unwrap();
    let frames: Vec<Vec<Vec2>> = (0..=50)
        .map(|i| {
            let r = i as f64 * 0.1;
            x0.iter()
                .map(|p| Vec2::new(p[0] * r.cos() - p[1] * r.sin(), p[0] * r.sin() + p[1] * r.cos()))
                .collect()
        })
        .collect();
    let m = observe(&f, &frames, &vec![Vec2::zeros(); frames.len()], 0.1, true);
    assert!(m.cyclic_order_preserved());
    assert_eq!(m.order_change(), None);
}

fn cross(p1: Vec2, p2: Vec2, p3: Vec2, p4: Vec2) -> bool {
    let o = |a: Vec2, b: Vec2, c: Vec2| orientation_sign(signed_area2(&a, &b, &c));
    o(p3, p4, p1) * o(p3, p4, p2) < 0 && o(p1, p2, p3) * o(p1, p2, p4) < 0
}

fn touch(p1: Vec2, p2: Vec2, p3: Vec2, p4: Vec2) -> bool {
    // Random positions are never collinear: touching is crossing here.
    cross(p1, p2, p3, p4)
}

/// Whether two edges sharing no agent, apart at `x0`, cross at `p`.
fn any_new_crossing(f: &Formation, x0: &[Vec2], p: &[Vec2]) -> bool {
    let e = f.endpoints();
    for i in 0..e.len() {
        for j in i + 1..e.len() {
            let ([a, b], [c, d]) = (e[i].map(|v| v as usize), e[j].map(|v| v as usize));
            if a == c || a == d || b == c || b == d {
                continue;
            }
            if !touch(x0[a], x0[b], x0[c], x0[d]) && cross(p[a], p[b], p[c], p[d]) {
                return true;
            }
        }
    }
    false
}

fn any_flip(f: &Formation, x0: &[Vec2], p: &[Vec2]) -> bool {
    f.triangles().iter().any(|&[i, j, k]| {
        let s = |x: &[Vec2]| orientation_sign(signed_area2(&x[i as usize], &x[j as usize], &x[k as usize]));
        s(p) != s(x0)
    })
}

/// Agents scattered over a square with random links to near agents, then
/// shaken by up to `step` per axis per instant.
fn random_run(seed: u64, n: usize, instants: usize, step: f64) -> (Formation, Vec<Vec<Vec2>>, Vec<Vec2>) {
    let mut r = Lcg(seed);
    let side = (n as f64).sqrt() * 2.0;
    let x0: Vec<Vec2> = (0..n)
        .map(|_| Vec2::new(r.next() * side, r.next() * side))
        .collect();
    let mut edges = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            if (x0[a] - x0[b]).norm() < 2.5 && r.next() < 0.5 {
                edges.push(edge(&x0, a, b));
            }
        }
    }
    let f = Formation::new(vec![1.0; n], edges).unwrap();
    let mut frames = vec![x0];
    let mut target = vec![Vec2::new(side / 2.0, side / 2.0)];
    for _ in 1..instants {
        let last = frames.last().unwrap();
        frames.push(
            last.iter()
                .map(|p| p + Vec2::new((r.next() - 0.5) * 2.0 * step, (r.next() - 0.5) * 2.0 * step))
                .collect(),
        );
        let t = *target.last().unwrap();
        target.push(t + Vec2::new((r.next() - 0.5) * step, (r.next() - 0.5) * step));
    }
    (f, frames, target)
}

#[test]
fn closest_approach_is_the_exact_minimum_over_all_pairs_and_instants() {
    for (seed, step, bounded) in [(1, 0.05, true), (2, 0.3, true), (3, 0.05, false), (4, 1.0, true)] {
        let (f, frames, target) = random_run(seed, 150, 60, step);
        let m = observe(&f, &frames, &target, 0.01, bounded);
        // Brute force: every pair at every instant, earliest instant first.
        let mut best = (f64::INFINITY, [0, 0], 0.0);
        let mut best_target = (f64::INFINITY, 0, 0.0);
        for (i, p) in frames.iter().enumerate() {
            for a in 0..p.len() {
                for b in a + 1..p.len() {
                    let d = (p[a] - p[b]).norm_squared();
                    if d < best.0 {
                        best = (d, [a, b], i as f64 * 0.01);
                    }
                }
                let d = (p[a] - target[i]).norm_squared();
                if d < best_target.0 {
                    best_target = (d, a, i as f64 * 0.01);
                }
            }
        }
        let c = m.closest_approach().unwrap();
        assert_eq!(c.distance, best.0.sqrt(), "seed {seed}");
        assert_eq!(c.agents, best.1, "seed {seed}");
        assert_eq!(c.time, best.2, "seed {seed}");
        let t = m.closest_to_target().unwrap();
        assert_eq!(
            (t.distance, t.agent, t.time),
            (best_target.0.sqrt(), best_target.1, best_target.2)
        );
        if bounded && step < 0.1 {
            assert!(
                m.proximity_builds() < 20,
                "{} builds for small steps",
                m.proximity_builds()
            );
        }
    }
}

#[test]
fn order_check_agrees_with_brute_force_on_random_formations() {
    let mut changed = 0;
    for seed in 10..22 {
        let (f, frames, target) = random_run(seed, 60, 40, 0.15);
        let m = observe(&f, &frames, &target, 1.0, true);
        let x0 = &frames[0];
        let first = frames
            .iter()
            .position(|p| any_flip(&f, x0, p) || any_new_crossing(&f, x0, p));
        assert_eq!(m.order_changed_at(), first.map(|i| i as f64), "seed {seed}");
        changed += usize::from(first.is_some());
    }
    assert!(
        changed >= 3,
        "the shaking changes the order in some runs ({changed})"
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

    /// Random small formations shaken by random steps, with and without a
    /// motion bound: the closest approaches are the brute-force minima over
    /// all pairs and instants (distance, pair and time), and the order
    /// changes exactly when brute force over all edge pairs and triangles
    /// says so.
    #[test]
    fn closest_approach_and_order_check_equal_brute_force_on_random_formations(
        seed in 0u64..1_000_000,
        n in 2usize..70,
        step in 0.001f64..1.5,
        bounded: bool,
    ) {
        let (f, frames, target) = random_run(seed, n, 25, step);
        let m = observe(&f, &frames, &target, 0.5, bounded);
        let mut best = (f64::INFINITY, [0, 0], 0.0);
        let mut best_target = (f64::INFINITY, 0, 0.0);
        for (i, p) in frames.iter().enumerate() {
            for a in 0..p.len() {
                for b in a + 1..p.len() {
                    let d = (p[a] - p[b]).norm_squared();
                    if d < best.0 {
                        best = (d, [a, b], i as f64 * 0.5);
                    }
                }
                let d = (p[a] - target[i]).norm_squared();
                if d < best_target.0 {
                    best_target = (d, a, i as f64 * 0.5);
                }
            }
        }
        let c = m.closest_approach().unwrap();
        proptest::prop_assert_eq!((c.distance, c.agents, c.time), (best.0.sqrt(), best.1, best.2));
        let t = m.closest_to_target().unwrap();
        proptest::prop_assert_eq!(
            (t.distance, t.agent, t.time),
            (best_target.0.sqrt(), best_target.1, best_target.2)
        );
        let x0 = &frames[0];
        let first = frames
            .iter()
            .position(|p| any_flip(&f, x0, p) || any_new_crossing(&f, x0, p));
        proptest::prop_assert_eq!(m.order_changed_at(), first.map(|i| i as f64 * 0.5));
    }
}

#[test]
fn a_ring_contracting_and_drifting_together_keeps_its_lists_and_its_exact_minimum() {
    // 300 agents on a circle, linked to ring neighbours, shrinking by 0.2 %
    // and drifting 0.4 m per instant (each agent moves about as far as the
    // spacing over the run) with a little jitter: the reference motion
    // absorbs the common part, so the lists are built once.
    let n = 300;
    let r0 = n as f64 / std::f64::consts::TAU;
    let x0: Vec<Vec2> = (0..n)
        .map(|k| {
            let th = std::f64::consts::TAU * k as f64 / n as f64;
            Vec2::new(r0 * th.cos(), r0 * th.sin())
        })
        .collect();
    let f = Formation::new(vec![1.0; n], (0..n).map(|k| edge(&x0, k, (k + 1) % n)).collect()).unwrap();
    let mut rng = Lcg(5);
    let frames: Vec<Vec<Vec2>> = (0..120)
        .map(|i| {
            let s = 1.0 - 0.002 * i as f64;
            x0.iter()
                .map(|p| p * s + Vec2::new(0.4 * i as f64, 0.0) + Vec2::new(rng.next(), rng.next()) * 1e-3)
                .collect()
        })
        .collect();
    let target = vec![Vec2::zeros(); frames.len()];
    let m = observe(&f, &frames, &target, 0.1, true);
    assert_eq!(m.proximity_builds(), 1, "{} checks", m.proximity_checks());
    assert!(m.proximity_checks() > 10, "{} checks", m.proximity_checks());
    let mut best = (f64::INFINITY, [0, 0], 0.0);
    for (i, p) in frames.iter().enumerate() {
        for a in 0..n {
            for b in a + 1..n {
                let d = (p[a] - p[b]).norm_squared();
                if d < best.0 {
                    best = (d, [a, b], i as f64 * 0.1);
                }
            }
        }
    }
    let c = m.closest_approach().unwrap();
    assert_eq!((c.distance, c.agents, c.time), (best.0.sqrt(), best.1, best.2));
    assert!(m.cyclic_order_preserved());
}

#[test]
fn proximity_results_are_the_same_bits_on_one_and_two_threads() {
    // Enough agents, near pairs and edges for every parallel path.
    let (f, frames, target) = random_run(77, 9000, 8, 0.4);
    assert!(f.edges().len() >= 8192, "{} edges", f.edges().len());
    let bits = |threads: usize, bounded: bool| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let m = pool.install(|| observe(&f, &frames, &target, 0.1, bounded));
        let c = m.closest_approach().unwrap();
        let t = m.closest_to_target().unwrap();
        let o = m.order_change();
        (
            [
                c.distance.to_bits(),
                c.time.to_bits(),
                t.distance.to_bits(),
                t.time.to_bits(),
            ],
            (c.agents, t.agent),
            o.map(|o| (o.time.to_bits(), o.agents)),
            m.proximity_builds(),
        )
    };
    for bounded in [true, false] {
        let one = bits(1, bounded);
        assert!(one.2.is_some(), "the shaking changes the order");
        assert_eq!(one, bits(2, bounded), "bounded: {bounded}");
    }
}

/// The proximity lists keep each anchor relative to the anchors' mean in
/// single precision, which at 10^8 m from the mean is a multiple of 8 m:
/// here two unlinked agents 7.8 m apart each have the anchor 100000008 m,
/// 3.9 m from each. When both move onto it they meet, though every
/// displacement measured from the rounded anchors is 0; the measured
/// displacements count the rounding, so the lists are rebuilt and the
/// meeting is the closest approach.
#[test]
fn agents_moving_onto_their_rounded_anchors_are_still_found() {
    let x0 = vec![
        Vec2::new(-1e8 - 8.0, 0.0),
        Vec2::new(-1e8 - 8.0, 1.0),
        Vec2::new(1e8 + 4.1, 0.0),
        Vec2::new(1e8 + 11.9, 0.0),
    ];
    assert_eq!((x0[2][0] - 0.0) as f32, (x0[3][0] - 0.0) as f32);
    let f = Formation::new(vec![1.0; 4], vec![edge(&x0, 0, 1)]).unwrap();
    let mut x1 = x0.clone();
    x1[2][0] = 1e8 + 8.0;
    x1[3][0] = 1e8 + 8.0;
    let target = [Vec2::new(0.0, 1e3); 2];
    for bounded in [true, false] {
        let m = observe(&f, &[x0.clone(), x1.clone()], &target, 0.01, bounded);
        let c = m.closest_approach().unwrap();
        assert_eq!(
            (c.distance, c.agents, c.time),
            (0.0, [2, 3], 0.01),
            "bounded: {bounded}"
        );
    }
}
