//! The paper's two-hexarotor experiments (section "ROS Environment
//! Simulation Results") on cordon's vehicle model.

use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::{Blf, Qlf};
use cordon_core::target::Target;
use cordon_vehicle::agent::AgentConfig;
use cordon_vehicle::airframe::Airframe;
use cordon_vehicle::autopilot::Px4Params;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::sensors::{BodyShape, CameraConfig, LidarConfig, TargetFeedConfig};
use cordon_vehicle::world::{run, NoVehicleRecorder, VehicleReport, WindConfig, WorldConfig};

fn config(duration: f64) -> WorldConfig {
    let airframe = Airframe::typhoon_h480();
    WorldConfig {
        params: Px4Params::for_airframe(&airframe),
        airframe,
        physics_rate: 500.0,
        position_rate: 100.0,
        law_rate: 60.0,
        settle: 2.0,
        duration,
        agent: AgentConfig::new(4.0, 1.0),
        lidar: Some(LidarConfig::default()),
        camera: Some(CameraConfig::default()),
        shape: BodyShape::default(),
        target_feed: TargetFeedConfig::default(),
        wind: WindConfig::default(),
        seed: 1,
        ground: 0.0,
    }
}

fn pair(lower: f64, upper: f64, standoff: f64) -> Formation {
    let e = Edge {
        a: 0,
        b: 1,
        bounds: EdgeBounds::new((lower + upper) / 2.0, lower, upper).unwrap(),
    };
    Formation::new(vec![standoff; 2], vec![e]).unwrap()
}

/// The paper's target motions, all starting at (5, 5, 4) m: stationary;
/// along y = x at `speed`; a circle of radius 10 m at `speed`.
#[derive(Clone, Copy)]
enum Motion {
    Stationary,
    Straight(f64),
    Circle(f64),
}

fn target(m: Motion) -> Target<3> {
    let p = Vec3::new(5.0, 5.0, 4.0);
    match m {
        Motion::Stationary => Target::Stationary { position: p },
        Motion::Straight(s) => Target::Straight {
            position: p,
            velocity: Vec3::new(1.0, 1.0, 0.0) * (s / 2f64.sqrt()),
        },
        Motion::Circle(s) => Target::Circle {
            center: Vec3::new(-5.0, 5.0, 4.0),
            radius: 10.0,
            speed: s,
            phase: 0.0,
            direction: cordon_core::target::Direction::Ccw,
        },
    }
}

/// One row of Tables 1-3: bounds, gains K_T and K, the target's motion and
/// the standoff (2 m for Table 1, 3 m for Tables 2 and 3).
fn row(
    motion: Motion,
    standoff: f64,
    (lower, upper): (f64, f64),
    kt: f64,
    k: f64,
    qlf: bool,
) -> VehicleReport {
    let f = pair(lower, upper, standoff);
    let t = target(motion);
    let initial = [Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0)];
    let cfg = config(150.0);
    let r = if qlf {
        run(
            &f,
            &t,
            &Qlf {
                target_gain: kt,
                formation_gain: k,
            },
            &cfg,
            &initial,
            &mut NoVehicleRecorder,
        )
    } else {
        run(&f, &t, &Blf::new(kt, k), &cfg, &initial, &mut NoVehicleRecorder)
    };
    r.unwrap()
}

#[test]
fn blf_keeps_its_bounds_on_hexarotors_in_every_row_with_bounds_half_to_two_metres() {
    for (name, motion, r, kt, k) in [
        ("table1-case1", Motion::Stationary, 2.0, 0.02, 0.004),
        ("table2-case1", Motion::Straight(0.11), 3.0, 0.015, 0.0075),
        ("table2-case3", Motion::Straight(0.17), 3.0, 0.0175, 0.045),
        ("table3-case1", Motion::Circle(0.17), 3.0, 0.015, 0.015),
        ("table3-case3", Motion::Circle(0.6), 3.0, 0.0125, 0.045),
    ] {
        let rep = row(motion, r, (0.5, 2.0), kt, k, false);
        let e = &rep.metrics.edges()[0];
        assert!(
            rep.outcome.within_bounds,
            "{name}: edge in [{}, {}]",
            e.min, e.max
        );
        assert_eq!(rep.offboard_lost, 0, "{name}");
    }
}

#[test]
fn qlf_lets_the_hexarotors_close_in_where_blf_keeps_the_lower_bound_on_table1_case4() {
    let b = row(Motion::Stationary, 2.0, (0.5, 1.2), 0.004, 0.002, false);
    let q = row(Motion::Stationary, 2.0, (0.5, 1.2), 0.004, 0.002, true);
    let (eb, eq) = (&b.metrics.edges()[0], &q.metrics.edges()[0]);
    assert!(b.outcome.within_bounds && eb.min > 0.5, "BLF edge min {}", eb.min);
    assert!(
        !q.outcome.within_bounds && eq.min < 0.3,
        "QLF edge min {}",
        eq.min
    );
    // The inter-vehicle distance settles under BLF and never under QLF.
    assert!(b.outcome.settle_time.is_some());
    assert_eq!(q.outcome.settle_time, None);
}

/// The bound stated in the vehicle docs: with the camera's depth error
/// σ(d) = 5 mm + 1 % d², the neighbour-distance estimate's RMS error stays
/// under σ at the largest distance flown and its largest error under 4 σ.
#[test]
fn neighbour_distance_estimates_stay_within_the_configured_camera_noise() {
    let rep = row(Motion::Stationary, 2.0, (0.5, 2.0), 0.02, 0.004, false);
    let d_max = rep.metrics.edges()[0].max;
    let sigma = CameraConfig::default().sigmas(d_max).1;
    assert!(
        rep.rms_estimation_error < sigma,
        "rms {} vs σ {sigma}",
        rep.rms_estimation_error
    );
    assert!(
        rep.max_estimation_error < 4.0 * sigma,
        "max {} vs 4σ {}",
        rep.max_estimation_error,
        4.0 * sigma
    );
}

#[test]
fn standoff_oscillates_more_at_the_higher_target_speed_on_a_circle() {
    let slow = row(Motion::Circle(0.17), 3.0, (0.5, 2.0), 0.015, 0.015, false);
    let fast = row(Motion::Circle(0.6), 3.0, (0.5, 2.0), 0.0125, 0.045, false);
    let (a, b) = (
        slow.outcome.standoff_oscillation,
        fast.outcome.standoff_oscillation,
    );
    assert!(b > a, "0.6 m/s: {b} m against 0.17 m/s: {a} m");
}

/// The paper's "slower convergence to the desired distances" for Table 1
/// case 4 (K_T = 0.004, K = 0.002) than case 1 (K_T = 0.02, K = 0.004), in
/// the part the paper attributes to the reduced gains: the vehicle-target
/// distance. (The inter-vehicle distance is no slower here: case 4's
/// tighter bounds make the barrier steeper about its desired distance,
/// which offsets the smaller K; docs/vehicles.md gives both times.)
#[test]
fn table1_case4_settles_onto_its_standoff_slower_than_case1() {
    let c1 = row(Motion::Stationary, 2.0, (0.5, 2.0), 0.02, 0.004, false);
    let c4 = row(Motion::Stationary, 2.0, (0.5, 1.2), 0.004, 0.002, false);
    let (s1, s4) = (
        c1.outcome
            .standoff_settle_time
            .expect("case 1 settles onto its standoff"),
        c4.outcome
            .standoff_settle_time
            .expect("case 4 settles onto its standoff"),
    );
    assert!(
        s4 > 2.0 * s1,
        "standoff settles at {s4} s in case 4, {s1} s in case 1"
    );
}
