//! A ring of nine Typhoons with lidar and camera: two full groups of four
//! vehicles stepped in vector lanes and one stepped alone. Every one takes
//! off, hovers at the hold altitude and keeps its bounds, and the run's
//! bits do not depend on the number of threads.

use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::Blf;
use cordon_core::target::Target;
use cordon_vehicle::agent::AgentConfig;
use cordon_vehicle::airframe::Airframe;
use cordon_vehicle::autopilot::Px4Params;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::lanes::LANES;
use cordon_vehicle::sensors::{BodyShape, CameraConfig, LidarConfig, TargetFeedConfig};
use cordon_vehicle::world::{
    run, NoVehicleRecorder, VehicleReport, WindConfig, WorldConfig, PARALLEL_MIN_VEHICLES,
};

const N: usize = 9;
const ALTITUDE: f64 = 4.0;

// Parallel (so grouped), with a group left short.
const _: () = assert!(N >= PARALLEL_MIN_VEHICLES && N % LANES != 0);

/// The ring's radius (m): neighbours 2 m apart.
fn radius() -> f64 {
    1.0 / (std::f64::consts::PI / N as f64).sin()
}

fn ring_run(threads: usize) -> VehicleReport {
    let r = radius();
    let at = |k: usize| {
        let a = std::f64::consts::TAU * k as f64 / N as f64;
        Vec3::new(r * a.cos(), r * a.sin(), 0.0)
    };
    let edges = (0..N)
        .map(|k| Edge {
            a: k,
            b: (k + 1) % N,
            bounds: EdgeBounds::new(2.0, 1.4, 2.6).unwrap(),
        })
        .collect();
    let formation = Formation::new(vec![r; N], edges).unwrap();
    let initial: Vec<Vec3> = (0..N).map(at).collect();
    let target = Target::Stationary {
        position: Vec3::new(0.0, 0.0, ALTITUDE),
    };
    let airframe = Airframe::typhoon_h480();
    let cfg = WorldConfig {
        params: Px4Params::for_airframe(&airframe),
        airframe,
        physics_rate: 500.0,
        position_rate: 100.0,
        law_rate: 60.0,
        settle: 1.0,
        duration: 6.0,
        agent: AgentConfig::new(ALTITUDE, 1.0),
        lidar: Some(LidarConfig::default()),
        camera: Some(CameraConfig::default()),
        shape: BodyShape::default(),
        target_feed: TargetFeedConfig::default(),
        wind: WindConfig {
            mean: Vec3::new(1.0, 0.5, 0.0),
            turbulence: 0.3,
            time_constant: 2.0,
        },
        seed: 11,
        ground: 0.0,
    };
    let law = Blf::new(0.03, 0.01);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| run(&formation, &target, &law, &cfg, &initial, &mut NoVehicleRecorder))
        .unwrap()
}

#[test]
fn nine_hexarotors_two_groups_in_lanes_and_one_alone_hover_and_keep_their_bounds_whatever_the_threads() {
    let one = ring_run(1);
    let two = ring_run(2);
    assert_eq!(
        format!("{:?}", one.final_positions),
        format!("{:?}", two.final_positions)
    );
    assert_eq!(format!("{:?}", one.outcome), format!("{:?}", two.outcome));
    assert_eq!(
        one.max_estimation_error.to_bits(),
        two.max_estimation_error.to_bits()
    );
    // Every vehicle took off, hovered and started the law.
    assert!(
        one.law_start.is_finite() && one.law_start > 2.0,
        "law start {}",
        one.law_start
    );
    assert_eq!(one.offboard_lost, 0);
    assert!(one.outcome.within_bounds, "{:?}", one.outcome);
    let r = radius();
    for (k, p) in one.final_positions.iter().enumerate() {
        // At the hold altitude in a gusty wind, the lone vehicle as the others.
        assert!((p.z - ALTITUDE).abs() < 0.05, "vehicle {k} at {} m", p.z);
        // Still about its standoff radius from the target.
        let d = p.xy().norm();
        assert!(
            (d - r).abs() < 0.2,
            "vehicle {k} {d} m from the target, standoff {r} m"
        );
    }
}
