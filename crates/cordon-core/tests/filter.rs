//! Measurement filtering in the simulator: unit gains change nothing, the
//! filter is deterministic whatever the stepping, and on the paper's noisy
//! circle it cuts the command chatter.

mod common;

use common::{paper_circle_target, paper_formation, paper_initial, paper_noise, report_bits};
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::filter::MeasurementFilter;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::Blf;
use cordon_core::sensing::GaussianNoise;
use cordon_core::sim::{NoRecorder, Report, Simulator, System};
use cordon_core::target::Target;
use cordon_core::Vec2;

/// The paper's three agents (section 3), its circular target and its noise.
fn paper_circle(seed: u64, filter: Option<MeasurementFilter>, duration: f64) -> Report<2> {
    let f = paper_formation();
    let target = paper_circle_target();
    let noise = paper_noise(seed);
    let law = Blf::new(0.03, 0.01);
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &noise,
        dynamics: &dynamics,
    };
    let mut s = Simulator::new(sys, &paper_initial()).unwrap();
    s.set_filter(filter);
    s.run_sampled(100.0, duration, 1, &mut NoRecorder).unwrap()
}

#[test]
fn unit_gains_give_the_unfiltered_run() {
    let plain = paper_circle(3, None, 10.0);
    let unit = paper_circle(3, Some(MeasurementFilter::new(1.0, 1.0).unwrap()), 10.0);
    assert_eq!(report_bits(&plain), report_bits(&unit));
    let filtered = paper_circle(3, Some(MeasurementFilter::new(0.3, 0.1).unwrap()), 10.0);
    assert_ne!(report_bits(&plain), report_bits(&filtered));
}

#[test]
fn filtering_cuts_the_command_chatter_on_the_noisy_circle() {
    let f = MeasurementFilter::new(0.3, 0.1).unwrap();
    for seed in [1, 2] {
        let plain = paper_circle(seed, None, 30.0);
        let filtered = paper_circle(seed, Some(f), 30.0);
        let (a, b) = (
            plain.formation_chatter().unwrap(),
            filtered.formation_chatter().unwrap(),
        );
        assert!(b < 0.6 * a, "seed {seed}: chatter {b} against {a} m/s");
        // And the formation tracks the target no worse.
        let (ea, eb) = (
            plain.metrics.max_final_standoff_error(),
            filtered.metrics.max_final_standoff_error(),
        );
        assert!(eb < 1.5 * ea, "seed {seed}: standoff error {eb} against {ea} m");
    }
}

/// A ring of 5000 agents (parallel chunks, some split across neighbours'
/// lists) with noise and the filter: serial and parallel stepping give the
/// same bits.
#[test]
fn filtered_runs_are_the_same_bits_serial_and_parallel() {
    let n = 5000;
    let r = 200.0;
    let chord = 2.0 * r * (std::f64::consts::PI / n as f64).sin();
    let edges = (0..n)
        .map(|a| Edge {
            a,
            b: (a + 1) % n,
            bounds: EdgeBounds::new(chord, 0.5 * chord, 1.5 * chord).unwrap(),
        })
        .collect();
    let f = Formation::new(vec![r; n], edges).unwrap();
    let x0: Vec<Vec2> = (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Vec2::new(r * a.cos(), r * a.sin()) * 1.01
        })
        .collect();
    let target = Target::Straight {
        position: Vec2::zeros(),
        velocity: Vec2::new(0.1, 0.0),
    };
    let noise = GaussianNoise {
        seed: 4,
        distance: 0.01,
        bearing: 0.001,
        target_velocity: 0.01,
    };
    let law = Blf::new(0.03, 0.01);
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &noise,
        dynamics: &dynamics,
    };
    let run = |parallel: bool| {
        let mut s = Simulator::new(sys, &x0).unwrap();
        s.set_filter(Some(MeasurementFilter::new(0.4, 0.2).unwrap()));
        s.set_parallel(parallel);
        s.run_sampled(100.0, 0.2, 1, &mut NoRecorder).unwrap()
    };
    assert_eq!(report_bits(&run(false)), report_bits(&run(true)));
}
