//! The paper's claims on its own numerical example (section 3, Table 1):
//! three agents, K_T = 0.03, K = 0.01, u_max = 3 m/s.

mod common;

use common::{paper_circle_target, paper_formation, paper_initial, paper_noise, report_bits};
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::geometry::signed_area2;
use cordon_core::law::{Blf, Law, Qlf};
use cordon_core::lyapunov::Lyapunov;
use cordon_core::metrics::Frame;
use cordon_core::sensing::{GaussianNoise, MeasurementModel, Perfect};
use cordon_core::sim::{run_continuous, NoRecorder, RecordError, Recorder, Report, Simulator, System};
use cordon_core::target::Target;
use cordon_core::Vec2;

fn straight() -> Target<2> {
    Target::Straight {
        position: Vec2::new(6.0, 4.0),
        velocity: Vec2::new(0.2, 0.2),
    }
}

fn circle() -> Target<2> {
    paper_circle_target()
}

const U_MAX: f64 = 3.0;

/// Records the signed area of (A1, A3, A2) and the largest command norm.
#[derive(Default)]
struct Trace {
    side_of_a2: Vec<f64>,
    commands: Vec<[Vec2; 3]>,
    w: Vec<Option<f64>>,
}

impl Recorder<2> for Trace {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        let p = f.positions;
        self.side_of_a2.push(signed_area2(&p[0], &p[2], &p[1]));
        self.commands.push([f.commands[0], f.commands[1], f.commands[2]]);
        self.w.push(f.lyapunov);
        Ok(())
    }
}

fn sampled<L: Law<2>, M: MeasurementModel<2>>(
    law: &L,
    target: &Target<2>,
    sensing: &M,
    duration: f64,
    rec: &mut (impl Recorder<2> + Send),
) -> Report<2> {
    let f = paper_formation();
    let dynamics = SingleIntegrator { max_speed: U_MAX };
    let sys = System {
        formation: &f,
        target,
        law,
        sensing,
        dynamics: &dynamics,
    };
    Simulator::new(sys, &paper_initial())
        .unwrap()
        .run_sampled(100.0, duration, 1, rec)
        .unwrap()
}

#[test]
fn blf_keeps_bounds_and_cyclic_order_on_paper_straight() {
    let mut trace = Trace::default();
    let r = sampled(&Blf::new(0.03, 0.01), &straight(), &Perfect, 100.0, &mut trace);
    assert_eq!(r.steps, 10_000);
    assert!(!r.metrics.bounds_violated(), "{:?}", r.metrics.edges());
    assert!(r.metrics.cyclic_order_preserved());
    for e in r.metrics.edges() {
        assert!(e.min_margin > 0.0);
    }
    // A2 stays on its initial side of the line A1-A3.
    assert!(trace.side_of_a2.iter().all(|&s| s > 0.0));
}

#[test]
fn qlf_reorders_agents_and_violates_bounds_on_paper_straight() {
    let mut trace = Trace::default();
    let r = sampled(
        &Qlf {
            target_gain: 0.03,
            formation_gain: 0.01,
        },
        &straight(),
        &Perfect,
        100.0,
        &mut trace,
    );
    assert!(r.metrics.bounds_violated());
    assert!(!r.metrics.cyclic_order_preserved());
    // Agent 2 crosses the line joining agents 1 and 3.
    assert!(trace.side_of_a2[0] > 0.0);
    assert!(trace.side_of_a2.iter().any(|&s| s < 0.0));
    // The A1-A2 distance drops well under its lower bound (collision risk).
    assert!(r.metrics.edges()[0].min < 1.8);
}

#[test]
fn commands_never_exceed_max_speed_with_either_law() {
    for noisy in [false, true] {
        let noise = paper_noise(3);
        let mut t1 = Trace::default();
        let mut t2 = Trace::default();
        let (r1, r2) = if noisy {
            (
                sampled(&Blf::new(0.03, 0.01), &circle(), &noise, 60.0, &mut t1),
                sampled(
                    &Qlf {
                        target_gain: 0.03,
                        formation_gain: 0.01,
                    },
                    &circle(),
                    &noise,
                    60.0,
                    &mut t2,
                ),
            )
        } else {
            (
                sampled(&Blf::new(0.03, 0.01), &straight(), &Perfect, 100.0, &mut t1),
                sampled(
                    &Qlf {
                        target_gain: 0.03,
                        formation_gain: 0.01,
                    },
                    &straight(),
                    &Perfect,
                    100.0,
                    &mut t2,
                ),
            )
        };
        for (r, t) in [(r1, t1), (r2, t2)] {
            assert!(r.metrics.max_command_norm() <= U_MAX);
            // Saturation is active early on: the bound is reached, not just respected.
            assert!(r.metrics.max_command_norm() > U_MAX * 0.999);
            for c in t.commands.iter().flatten() {
                assert!(c.norm() <= U_MAX);
            }
        }
    }
}

#[test]
fn blf_agent_velocities_converge_to_target_velocity_on_paper_straight() {
    let mut trace = Trace::default();
    let r = sampled(&Blf::new(0.03, 0.01), &straight(), &Perfect, 100.0, &mut trace);
    let last = trace.commands.last().unwrap();
    for u in last {
        assert!((u - Vec2::new(0.2, 0.2)).norm() < 0.01, "final command {u}");
    }
    // Early on they do not match it (the test could fail).
    assert!((trace.commands[0][0] - Vec2::new(0.2, 0.2)).norm() > 1.0);
    assert!(r.metrics.max_final_standoff_error() < 0.3);
}

#[test]
fn w_decreases_along_noise_free_continuous_blf_run() {
    let f = paper_formation();
    let law = Blf::new(0.03, 0.01);
    let mut trace = Trace::default();
    let r = run_continuous(
        &f,
        &straight(),
        &law,
        SingleIntegrator { max_speed: U_MAX },
        &paper_initial(),
        100.0,
        (1e-9, 1e-11, 0.1),
        1,
        &mut trace,
    )
    .unwrap();
    assert!(r.steps >= 1000);
    let w: Vec<f64> = trace.w.iter().map(|w| w.unwrap()).collect();
    for pair in w.windows(2) {
        assert!(
            pair[1] <= pair[0] + 1e-9 * (1.0 + pair[0]),
            "W rose: {} -> {}",
            pair[0],
            pair[1]
        );
    }
    assert!(w.last().unwrap() < &(w[0] * 1e-2));
    assert!(!r.metrics.bounds_violated());
    assert!(r.metrics.cyclic_order_preserved());
}

/// Theorem 1: on unsaturated, noise-free states inside the safe set,
/// dW/dt = -Σ_k |u_k - v_T|². dW/dt is taken by central differences of W
/// along the closed-loop velocity field, independent of the law's code.
#[test]
fn theorem_1_dw_dt_equals_minus_sum_of_squared_velocity_errors() {
    let f = paper_formation();
    let vt = Vec2::new(0.2, -0.1);
    for (law_name, lyap) in [("blf", 0), ("qlf", 1)] {
        let blf = Blf::new(0.03, 0.01);
        let qlf = Qlf {
            target_gain: 0.03,
            formation_gain: 0.01,
        };
        let w: Lyapunov = if lyap == 0 {
            Law::<2>::lyapunov(&blf).unwrap()
        } else {
            Law::<2>::lyapunov(&qlf).unwrap()
        };
        // States near the standoff circles so no command saturates.
        let s3 = 3.0_f64.sqrt();
        let xt = Vec2::new(2.0, 0.6);
        let cases = [
            [
                Vec2::new(0.05, 0.02),
                Vec2::new(1.02, s3 - 0.03),
                Vec2::new(3.96, 0.03),
            ],
            [
                Vec2::new(0.2, 0.0),
                Vec2::new(1.2, s3 + 0.1),
                Vec2::new(4.1, -0.05),
            ],
            [Vec2::new(-0.05, 0.2), Vec2::new(0.8, 1.9), Vec2::new(3.85, 0.4)],
        ];
        for x in cases {
            let target = Target::Straight {
                position: xt,
                velocity: vt,
            };
            let dynamics = SingleIntegrator { max_speed: 1e9 };
            let mut u = [Vec2::zeros(); 3];
            if law_name == "blf" {
                let sys = System {
                    formation: &f,
                    target: &target,
                    law: &blf,
                    sensing: &Perfect,
                    dynamics: &dynamics,
                };
                let mut s = Simulator::new(sys, &x).unwrap();
                s.decide(0.0);
                u.copy_from_slice(s.commands());
            } else {
                let sys = System {
                    formation: &f,
                    target: &target,
                    law: &qlf,
                    sensing: &Perfect,
                    dynamics: &dynamics,
                };
                let mut s = Simulator::new(sys, &x).unwrap();
                s.decide(0.0);
                u.copy_from_slice(s.commands());
            }
            for uk in &u {
                assert!(
                    uk.norm() < 3.0,
                    "{law_name}: state is saturated, choose another: {u:?}"
                );
            }
            let h = 1e-6;
            let at = |s: f64| {
                let p: Vec<Vec2> = x.iter().zip(&u).map(|(x, u)| x + u * s).collect();
                w.value(&f, &p, &(xt + vt * s)).unwrap()
            };
            let dw = (at(h) - at(-h)) / (2.0 * h);
            let expected: f64 = -u.iter().map(|uk| (uk - vt).norm_squared()).sum::<f64>();
            assert!(
                expected < -1e-4,
                "{law_name}: the state should be off equilibrium"
            );
            assert!(
                (dw - expected).abs() <= 1e-6 * expected.abs(),
                "{law_name}: dW/dt = {dw}, -sum |u - vT|^2 = {expected}"
            );
        }
    }
}

#[test]
fn same_seed_twice_gives_bit_identical_runs_and_other_seed_differs() {
    let run = |seed| {
        let noise = GaussianNoise {
            seed,
            distance: 0.02,
            bearing: 0.01,
            target_velocity: 0.02,
        };
        sampled(&Blf::new(0.03, 0.01), &circle(), &noise, 20.0, &mut NoRecorder)
    };
    let bits = |r: &Report<2>| -> Vec<u64> {
        r.final_positions
            .iter()
            .flat_map(|p| p.iter().map(|v| v.to_bits()))
            .collect()
    };
    let (a, b, c) = (run(7), run(7), run(8));
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(
        a.metrics.edges()[0].min.to_bits(),
        b.metrics.edges()[0].min.to_bits()
    );
    assert_ne!(bits(&a), bits(&c));
}

#[test]
fn blf_keeps_bounds_on_paper_circle_with_paper_noise_for_most_seeds() {
    // The spec: the plain law runs within millimetres of the A1-A2 lower
    // bound early on and some seeds graze it. Most seeds keep every bound.
    let mut kept = 0;
    let seeds = 10;
    for seed in 0..seeds {
        let noise = paper_noise(seed);
        let r = sampled(&Blf::new(0.03, 0.01), &circle(), &noise, 60.0, &mut NoRecorder);
        assert!(r.metrics.cyclic_order_preserved(), "seed {seed}");
        if !r.metrics.bounds_violated() {
            kept += 1;
        }
    }
    assert!(kept >= seeds / 2, "only {kept} of {seeds} seeds kept the bounds");
}

#[test]
fn recording_does_not_change_a_run() {
    // The CLI times a recorded run by replaying it unrecorded: both must
    // give the same bits.
    let noise = GaussianNoise {
        seed: 5,
        distance: 0.02,
        bearing: 0.01,
        target_velocity: 0.02,
    };
    let quiet = sampled(&Blf::new(0.03, 0.01), &circle(), &noise, 10.0, &mut NoRecorder);
    let mut trace = Trace::default();
    let loud = sampled(&Blf::new(0.03, 0.01), &circle(), &noise, 10.0, &mut trace);
    assert_eq!(trace.commands.len(), 1001);
    assert_eq!(report_bits(&quiet), report_bits(&loud));
}

#[test]
fn non_finite_state_stops_the_run_with_an_error() {
    // Agents 1e300 m apart: d² overflows, so distances are infinite.
    let f = Formation::new(
        vec![1.0; 2],
        vec![Edge {
            a: 0,
            b: 1,
            bounds: EdgeBounds::new(1e300, 0.5e300, 1.5e300).unwrap(),
        }],
    )
    .unwrap();
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let law = Qlf {
        target_gain: 0.03,
        formation_gain: 0.01,
    };
    let dynamics = SingleIntegrator { max_speed: U_MAX };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let r = Simulator::new(sys, &[Vec2::zeros(), Vec2::new(1e300, 0.0)])
        .unwrap()
        .run_sampled(10.0, 1.0, 1, &mut NoRecorder);
    assert!(
        matches!(r, Err(cordon_core::sim::SimError::NonFinite { t }) if t == 0.0),
        "{r:?}"
    );
}

#[test]
fn collinear_start_takes_its_first_orientation_as_reference() {
    // A2 starts on the line A1-A3 and leaves it to one side for good.
    let e = |a, b, d: f64| Edge {
        a,
        b,
        bounds: EdgeBounds::new(d, 0.5 * d, 1.5 * d).unwrap(),
    };
    let f = Formation::new(vec![2.0; 3], vec![e(0, 1, 2.0), e(1, 2, 2.0), e(2, 0, 4.0)]).unwrap();
    let target = Target::Stationary {
        position: Vec2::new(2.0, 3.0),
    };
    let law = Blf::new(0.03, 0.01);
    let dynamics = SingleIntegrator { max_speed: U_MAX };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let x0 = [Vec2::new(0.0, 0.0), Vec2::new(2.0, 0.0), Vec2::new(4.0, 0.0)];
    let r = Simulator::new(sys, &x0)
        .unwrap()
        .run_sampled(100.0, 5.0, 1, &mut NoRecorder)
        .unwrap();
    assert!(
        r.metrics.cyclic_order_preserved(),
        "changed at {:?}",
        r.metrics.order_changed_at()
    );
}

/// Records the agents' measured distances and their commands.
#[derive(Default)]
struct Measurements {
    target: Vec<Vec<f64>>,
    neighbours: Vec<Vec<f64>>,
    commands: Vec<[Vec2; 3]>,
    positions: Vec<[Vec2; 3]>,
    /// Target position and velocity at each frame (m, m/s).
    target_state: Vec<(Vec2, Vec2)>,
}

impl Recorder<2> for Measurements {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        let m = f.measured.expect("measured distances with noise");
        self.target.push(m.target_distances.to_vec());
        self.neighbours.push(m.neighbour_distances.to_vec());
        self.commands.push([f.commands[0], f.commands[1], f.commands[2]]);
        self.positions
            .push([f.positions[0], f.positions[1], f.positions[2]]);
        self.target_state.push((f.target_position, f.target_velocity));
        Ok(())
    }

    fn wants_measurements(&self) -> bool {
        true
    }
}

#[test]
fn measured_distances_are_the_ones_the_agents_decide_on() {
    use cordon_core::dynamics::saturate;
    use cordon_core::law::{NeighbourObservation, Observation};
    let noise = GaussianNoise {
        seed: 3,
        distance: 0.02,
        bearing: 0.01,
        target_velocity: 0.02,
    };
    let law = Blf::new(0.03, 0.01);
    let mut m = Measurements::default();
    let r = sampled(&law, &circle(), &noise, 1.0, &mut m);
    // Asking for the measurements does not change the run.
    let r0 = sampled(&law, &circle(), &noise, 1.0, &mut NoRecorder);
    assert_eq!(report_bits(&r), report_bits(&r0));
    assert_eq!(m.target.len(), 101);
    // At decide n (the frame at t = n / rate), each agent draws from its
    // stream of decide n, in the order the agent measures: the recorded
    // distances are those the law used.
    let f = paper_formation();
    assert_eq!(m.positions[0].to_vec(), paper_initial());
    for (n, k) in [0, 1, 57].into_iter().flat_map(|n| (0..3).map(move |k| (n, k))) {
        let (x0, (xt, vt)) = (m.positions[n], m.target_state[n]);
        let key = MeasurementModel::<2>::decide_key(&noise, n as u64);
        let mut s = MeasurementModel::<2>::stream(&noise, key, k);
        let to_target = noise.relative(&mut s, x0[k] - xt);
        let target_velocity = noise.target_velocity(&mut s, vt);
        let neighbours: Vec<NeighbourObservation<2>> = f
            .neighbours(k)
            .map(|h| NeighbourObservation {
                offset: noise.relative(&mut s, x0[k] - x0[h.neighbour as usize]),
                bounds: f.edge(h.edge as usize).bounds,
            })
            .collect();
        let obs = Observation {
            to_target,
            target_velocity,
            standoff: 2.0,
            neighbours: &neighbours,
            obstacles: &[],
        };
        assert_eq!(
            saturate(law.command(&obs), U_MAX),
            m.commands[n][k],
            "decide {n}, A{}",
            k + 1
        );
        assert_eq!(m.target[n][k], to_target.norm());
        assert_ne!(m.target[n][k], (x0[k] - xt).norm());
        for (i, o) in neighbours.iter().enumerate() {
            assert_eq!(m.neighbours[n][f.offset(k) + i], o.offset.norm());
        }
    }
}
