//! Continuous-time runs do not depend on where the scene is placed.

mod common;

use common::{paper_formation, paper_initial};
use cordon_core::dynamics::SingleIntegrator;
use cordon_core::law::Blf;
use cordon_core::sim::{run_continuous, NoRecorder, Report};
use cordon_core::target::Target;
use cordon_core::Vec2;

/// The paper's straight-line case, everything shifted by `shift` (m).
fn paper_straight(shift: Vec2) -> Report<2> {
    let x0 = paper_initial().map(|p| p + shift);
    let f = paper_formation();
    let target = Target::Straight {
        position: Vec2::new(6.0, 4.0) + shift,
        velocity: Vec2::new(0.2, 0.2),
    };
    let law = Blf::new(0.03, 0.01);
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    run_continuous(
        &f,
        &target,
        &law,
        dynamics,
        &x0,
        20.0,
        (1e-6, 1e-9, 0.1),
        1,
        &mut NoRecorder,
    )
    .unwrap()
}

#[test]
fn continuous_runs_do_not_depend_on_where_the_scene_is() {
    let base = paper_straight(Vec2::zeros());
    for shift in [Vec2::new(1e5, -1e5), Vec2::new(1e6, 1e6)] {
        let moved = paper_straight(shift);
        assert_eq!(base.steps, moved.steps, "shift {shift:?}: same steps");
        for (a, b) in base.final_positions.iter().zip(&moved.final_positions) {
            assert!(
                (a - (b - shift)).norm() < 1e-6,
                "shift {shift:?}: {a} vs {}",
                b - shift
            );
        }
        for (a, b) in base.metrics.edges().iter().zip(moved.metrics.edges()) {
            assert!(
                (a.min - b.min).abs() < 1e-6,
                "shift {shift:?}: edge min {} vs {}",
                a.min,
                b.min
            );
        }
    }
}
