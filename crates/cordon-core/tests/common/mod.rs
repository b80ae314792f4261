//! Helpers shared by the integration tests.

use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::sensing::GaussianNoise;
use cordon_core::sim::Report;
use cordon_core::target::{Direction, Target};
use cordon_core::Vec2;

/// The paper's three agents (section 3): standoff 2 m, edges A1-A2 2 m in
/// (1.8, 2.2), A2-A3 2√3 m in (3.2, 3.6), A3-A1 4 m in (3.8, 4.2).
#[allow(dead_code)]
pub fn paper_formation() -> Formation {
    let e = |a, b, d, lo, hi| Edge {
        a,
        b,
        bounds: EdgeBounds::new(d, lo, hi).unwrap(),
    };
    Formation::new(
        vec![2.0; 3],
        vec![
            e(0, 1, 2.0, 1.8, 2.2),
            e(1, 2, 2.0 * 3f64.sqrt(), 3.2, 3.6),
            e(2, 0, 4.0, 3.8, 4.2),
        ],
    )
    .unwrap()
}

/// The paper's initial positions (m).
#[allow(dead_code)]
pub fn paper_initial() -> [Vec2; 3] {
    [
        Vec2::new(0.0, 0.0),
        Vec2::new(1.0, 3f64.sqrt()),
        Vec2::new(4.0, 0.0),
    ]
}

/// The paper's circular target (section 3): centre (6, 9) m, radius 5 m,
/// 1 m/s counter-clockwise, starting at (6, 4).
#[allow(dead_code)]
pub fn paper_circle_target() -> Target<2> {
    Target::Circle {
        center: Vec2::new(6.0, 9.0),
        radius: 5.0,
        speed: 1.0,
        phase: -std::f64::consts::FRAC_PI_2,
        direction: Direction::Ccw,
    }
}

/// The paper's noise of the circular case: 0.02 m on distances, 0.02 m/s
/// on the target velocity.
#[allow(dead_code)]
pub fn paper_noise(seed: u64) -> GaussianNoise {
    GaussianNoise {
        seed,
        distance: 0.02,
        bearing: 0.0,
        target_velocity: 0.02,
    }
}

/// Every number a 2D run reports, as bits: final positions, each edge's
/// statistics, each agent's, the order and non-finite instants (and which
/// agents changed the order), the closest approaches of two agents and to
/// the target (agents, distance, time) W at the first and last instants and each agent's command chatter. Two runs are the same run when these are equal.
/// W's largest increase is left out: it is taken between the instants W is
/// evaluated at, which are the recorded ones.
#[allow(dead_code)]
pub fn report_bits(r: &Report<2>) -> Vec<u64> {
    let mut v: Vec<u64> = r
        .final_positions
        .iter()
        .flat_map(|p| [p[0].to_bits(), p[1].to_bits()])
        .collect();
    for e in r.metrics.edges() {
        v.extend([e.min, e.max, e.time_outside, e.final_distance].map(f64::to_bits));
        v.push(e.first_violation.unwrap_or(-1.0).to_bits());
    }
    for a in r.metrics.agents() {
        v.extend([a.max_command_norm, a.final_standoff_error].map(f64::to_bits));
    }
    v.push(r.metrics.order_changed_at().unwrap_or(-1.0).to_bits());
    if let Some(c) = r.metrics.order_change() {
        v.extend(c.agents.iter().map(|&a| a as u64));
    }
    v.push(r.metrics.non_finite_at().unwrap_or(-1.0).to_bits());
    match r.metrics.closest_approach() {
        Some(c) => v.extend([
            c.agents[0] as u64,
            c.agents[1] as u64,
            c.distance.to_bits(),
            c.time.to_bits(),
        ]),
        None => v.push(u64::MAX),
    }
    match r.metrics.closest_to_target() {
        Some(c) => v.extend([c.agent as u64, c.distance.to_bits(), c.time.to_bits()]),
        None => v.push(u64::MAX),
    }
    v.extend(r.command_chatter.iter().map(|c| c.to_bits()));
    v.push(r.metrics.lyapunov_initial().unwrap_or(f64::NAN).to_bits());
    v.push(r.metrics.lyapunov_final().unwrap_or(f64::NAN).to_bits());
    v
}
