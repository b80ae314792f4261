//! Formation changes on the fly in the simulator: an empty schedule changes
//! nothing but W, a tightening as between Table 2's cases keeps the state inside
//! the moving bounds, a tightening too fast for the pair is reported at the
//! instant it happens, and the run is the same bits whatever the stepping.

mod common;

use common::{paper_circle_target, paper_formation, paper_initial, paper_noise, report_bits};
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::Blf;
use cordon_core::reshape::{Change, Reshape};
use cordon_core::sensing::{GaussianNoise, MeasurementModel, Perfect};
use cordon_core::sim::{NoRecorder, Report, Simulator, System};
use cordon_core::target::Target;
use cordon_core::Vec2;

const RATE: f64 = 60.0;

/// Table 2 case 3 as a kinematic pair: standoff 3 m, the target along
/// y = x at 0.17 m/s, K_T = 0.0175, K = 0.045, u_max = 1 m/s, bounds
/// (0.5, 2.0) about 1.25 m.
fn table2_pair() -> Formation {
    Formation::new(
        vec![3.0; 2],
        vec![Edge {
            a: 0,
            b: 1,
            bounds: EdgeBounds::new(1.25, 0.5, 2.0).unwrap(),
        }],
    )
    .unwrap()
}

fn run_pair<M: MeasurementModel<2>>(changes: &[Change], sensing: &M, duration: f64) -> Report<2>
where
{
    let (f, reshape) = Reshape::new(table2_pair(), changes, f64::INFINITY).unwrap();
    let target = Target::Straight {
        position: Vec2::new(5.0, 5.0),
        velocity: Vec2::new(0.120208, 0.120208),
    };
    let law = Blf::new(0.0175, 0.045);
    let dynamics = SingleIntegrator { max_speed: 1.0 };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing,
        dynamics: &dynamics,
    };
    let mut sim = Simulator::new(sys, &[Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0)]).unwrap();
    sim.set_reshape(&reshape, 1.0 / RATE);
    sim.run_sampled(RATE, duration, 1, &mut NoRecorder).unwrap()
}

fn tighten(start: f64, duration: f64, upper: f64) -> Change {
    Change {
        start,
        duration,
        edges: Vec::new(),
        desired: None,
        lower: Some(0.5),
        upper: Some(upper),
    }
}

#[test]
fn an_empty_schedule_gives_the_same_bits_as_no_schedule_but_no_w() {
    let f = paper_formation();
    let target = paper_circle_target();
    let noise = paper_noise(7);
    let law = Blf::new(0.03, 0.01);
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    let (f2, reshape) = Reshape::new(f.clone(), &[], f64::INFINITY).unwrap();
    let run = |formation: &Formation, with: Option<&Reshape>| {
        let sys = System {
            formation,
            target: &target,
            law: &law,
            sensing: &noise,
            dynamics: &dynamics,
        };
        let mut sim = Simulator::new(sys, &paper_initial()).unwrap();
        if let Some(r) = with {
            sim.set_reshape(r, 0.01);
        }
        sim.run_sampled(100.0, 20.0, 1, &mut NoRecorder).unwrap()
    };
    let (plain, with) = (run(&f, None), run(&f2, Some(&reshape)));
    // Everything but W, which a run with a schedule does not evaluate (its
    // level sets move with the bounds): the last two of the bits.
    let (a, b) = (report_bits(&plain), report_bits(&with));
    assert_eq!(a[..a.len() - 2], b[..b.len() - 2]);
    assert!(plain.metrics.lyapunov_final().is_some());
    assert!(with.metrics.lyapunov_final().is_none());
}

#[test]
fn tightening_as_between_table_2_cases_keeps_the_pair_inside_the_moving_bounds() {
    let r = run_pair(&[tighten(100.0, 10.0, 1.3)], &Perfect, 200.0);
    let e = r.metrics.edges()[0];
    assert!(!e.violated, "{e:?}");
    assert!(e.min_margin > 0.0, "{e:?}");
    // It ends at the new desired distance, inside the new bounds.
    assert!((e.final_distance - 0.9).abs() < 0.05, "{e:?}");
    // Before the change it sat near the old desired distance, beyond the
    // new upper bound's reach of 1.3 m minus the new margin.
    let before = run_pair(&[tighten(100.0, 10.0, 1.3)], &Perfect, 99.0)
        .metrics
        .edges()[0];
    assert!((before.final_distance - 1.25).abs() < 0.05, "{before:?}");
}

#[test]
fn tightening_under_the_papers_noise_keeps_every_seed_inside_the_moving_bounds() {
    for seed in 0..8 {
        let noise = GaussianNoise {
            seed,
            distance: 0.02,
            bearing: 0.0,
            target_velocity: 0.02,
        };
        let r = run_pair(&[tighten(100.0, 10.0, 1.3)], &noise, 160.0);
        assert!(
            !r.metrics.bounds_violated(),
            "seed {seed}: {:?}",
            r.metrics.edges()[0]
        );
    }
}

#[test]
fn a_tightening_too_fast_to_follow_is_reported_even_when_the_bounds_widen_again() {
    // The upper bound falls from 2.0 to 1.0 m in 0.2 s while the pair sits
    // at 1.25 m, then opens again: the end-of-run bounds alone would hide it.
    let widen = Change {
        start: 120.0,
        duration: 0.0,
        edges: Vec::new(),
        desired: Some(1.25),
        lower: Some(0.5),
        upper: Some(2.0),
    };
    let r = run_pair(&[tighten(100.0, 0.2, 1.0), widen], &Perfect, 150.0);
    let e = r.metrics.edges()[0];
    assert!(e.violated && e.min_margin < 0.0, "{e:?}");
    let first = e.first_violation.expect("a first violation");
    assert!((100.0..101.0).contains(&first), "{e:?}");
    assert!(e.time_outside > 0.0 && e.time_outside < 20.0, "{e:?}");
    // The same run's extremes lie inside the final bounds.
    assert!(e.min > 0.5 && e.max < 2.0, "{e:?}");
    assert!(r.metrics.bounds_violated());
    assert!(r.metrics.min_margin().unwrap() < 0.0);
}

#[test]
fn a_run_with_changes_is_the_same_bits_serial_and_parallel() {
    let n = 5000;
    let chord = 2.0 * 50.0 * (std::f64::consts::PI / n as f64).sin();
    let b = EdgeBounds::new(chord, 0.5 * chord, 1.5 * chord).unwrap();
    let edges = (0..n)
        .map(|a| Edge {
            a,
            b: (a + 1) % n,
            bounds: b,
        })
        .collect();
    let f = Formation::new(vec![50.0; n], edges).unwrap();
    // Every other edge tightens to ±20 %.
    let half = Change {
        start: 0.1,
        duration: 0.2,
        edges: (0..n).step_by(2).collect(),
        desired: Some(chord),
        lower: Some(0.8 * chord),
        upper: Some(1.2 * chord),
    };
    let (f, reshape) = Reshape::new(f, &[half], f64::INFINITY).unwrap();
    assert_eq!(f.bound_table().len(), 2);
    let initial: Vec<Vec2> = (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Vec2::new(50.0 * a.cos(), 50.0 * a.sin())
        })
        .collect();
    let target = Target::Stationary {
        position: Vec2::zeros(),
    };
    let noise = GaussianNoise {
        seed: 3,
        distance: 0.001,
        bearing: 0.0,
        target_velocity: 0.0,
    };
    let law = Blf::new(0.03, 0.01);
    let dynamics = SingleIntegrator { max_speed: 1.0 };
    let run = |parallel: bool| {
        let sys = System {
            formation: &f,
            target: &target,
            law: &law,
            sensing: &noise,
            dynamics: &dynamics,
        };
        let mut sim = Simulator::new(sys, &initial).unwrap();
        sim.set_parallel(parallel);
        sim.set_reshape(&reshape, 0.01);
        sim.run_sampled(100.0, 0.5, 1, &mut NoRecorder).unwrap()
    };
    let (serial, parallel) = (run(false), run(true));
    assert_eq!(report_bits(&serial), report_bits(&parallel));
    let margins: Vec<u64> = serial
        .metrics
        .edges()
        .iter()
        .map(|e| e.min_margin.to_bits())
        .collect();
    let margins_par: Vec<u64> = parallel
        .metrics
        .edges()
        .iter()
        .map(|e| e.min_margin.to_bits())
        .collect();
    assert_eq!(margins, margins_par);
}
