//! The kinematic limit: as the vehicle's time constants become small
//! against the law's, a vehicle run approaches the single-integrator run
//! of the same scenario (the paper's straight-line case, three agents).
//!
//! The scenario is slowed by `s`: gains, speeds and u_max divided by `s`,
//! the duration multiplied by it. The point-agent run is then the same
//! path, `s` times slower, while the Typhoon's velocity loop keeps its own
//! time constants: relative to the law it becomes `s` times faster.
//! (Stiffening PX4's gains instead stops helping at about three times
//! their defaults, where the cascade starts to oscillate; docs/vehicles.md.)

use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::Blf;
use cordon_core::metrics::Frame;
use cordon_core::sensing::Perfect;
use cordon_core::sim::{RecordError, Recorder, Simulator, System};
use cordon_core::target::Target;
use cordon_core::Vec2;
use cordon_vehicle::agent::AgentConfig;
use cordon_vehicle::airframe::Airframe;
use cordon_vehicle::autopilot::Px4Params;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::sensors::{BodyShape, TargetFeedConfig};
use cordon_vehicle::world::{run, VehicleFrame, VehicleRecorder, WindConfig, WorldConfig};

/// The law's rate (Hz), as in paper-straight.
const RATE: f64 = 100.0;

/// paper-straight, slowed by `s`.
struct Slowed {
    s: f64,
}

impl Slowed {
    fn duration(&self) -> f64 {
        30.0 * self.s
    }
    fn u_max(&self) -> f64 {
        3.0 / self.s
    }
    fn law(&self) -> Blf {
        Blf::new(0.03 / self.s, 0.01 / self.s)
    }
    fn target_velocity(&self) -> Vec2 {
        Vec2::new(0.2, 0.2) / self.s
    }
}

/// The formation of the preset `paper-straight`.
fn formation() -> Formation {
    let e = |a, b, d: f64, lo: f64, up: f64| Edge {
        a,
        b,
        bounds: EdgeBounds::new(d, lo, up).unwrap(),
    };
    Formation::new(
        vec![2.0; 3],
        vec![
            e(0, 1, 2.0, 1.8, 2.2),
            e(1, 2, 12f64.sqrt(), 3.2, 3.6),
            e(2, 0, 4.0, 3.8, 4.2),
        ],
    )
    .unwrap()
}

const TARGET_START: [f64; 2] = [6.0, 4.0];

/// Horizontal positions at each law instant.
#[derive(Default)]
struct Planar(Vec<[Vec2; 3]>);

impl VehicleRecorder for Planar {
    fn record(&mut self, f: &VehicleFrame<'_>) -> Result<(), RecordError> {
        let p = f.frame.positions;
        self.0.push(std::array::from_fn(|k| Vec2::new(p[k].x, p[k].y)));
        Ok(())
    }
}

impl Recorder<2> for Planar {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        self.0.push(std::array::from_fn(|k| f.positions[k]));
        Ok(())
    }
}

/// The Typhoon run (neighbours known exactly, the target too): its
/// horizontal positions at each law instant, and the law's start (s).
fn vehicle_run(sc: &Slowed) -> (Vec<[Vec2; 3]>, f64) {
    let v = sc.target_velocity();
    let target = Target::Straight {
        position: Vec3::new(TARGET_START[0], TARGET_START[1], 4.0),
        velocity: Vec3::new(v.x, v.y, 0.0),
    };
    let airframe = Airframe::typhoon_h480();
    let cfg = WorldConfig {
        params: Px4Params::for_airframe(&airframe),
        airframe,
        physics_rate: 500.0,
        position_rate: 100.0,
        law_rate: RATE,
        settle: 2.0,
        duration: sc.duration(),
        agent: AgentConfig::new(4.0, sc.u_max()),
        lidar: None,
        camera: None,
        shape: BodyShape::default(),
        target_feed: TargetFeedConfig {
            rate: RATE,
            ..TargetFeedConfig::default()
        },
        wind: WindConfig::default(),
        seed: 1,
        ground: 0.0,
    };
    let initial = [
        Vec3::zeros(),
        Vec3::new(1.0, 3f64.sqrt(), 0.0),
        Vec3::new(4.0, 0.0, 0.0),
    ];
    let mut rec = Planar::default();
    let r = run(&formation(), &target, &sc.law(), &cfg, &initial, &mut rec).unwrap();
    (rec.0, r.law_start)
}

/// The single-integrator run from the vehicles' positions at the law's
/// start, with the target where it is then.
fn kinematic_run(sc: &Slowed, start: &[Vec2; 3], law_start: f64) -> Vec<[Vec2; 3]> {
    let f = formation();
    let v = sc.target_velocity();
    let target = Target::Straight {
        position: Vec2::new(TARGET_START[0], TARGET_START[1]) + v * law_start,
        velocity: v,
    };
    let dynamics = SingleIntegrator {
        max_speed: sc.u_max(),
    };
    let law = sc.law();
    let sys = System {
        formation: &f,
        target: &target,
        law: &law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let mut rec = Planar::default();
    Simulator::new(sys, start)
        .unwrap()
        .run_sampled(RATE, sc.duration(), 1, &mut rec)
        .unwrap();
    rec.0
}

/// The largest horizontal distance between a vehicle and its point agent
/// over the run (m).
fn deviation(s: f64) -> f64 {
    let sc = Slowed { s };
    let (veh, t0) = vehicle_run(&sc);
    let kin = kinematic_run(&sc, &veh[0], t0);
    assert!(
        kin.len() > 100 && veh.len() + 1 >= kin.len(),
        "{} against {}",
        veh.len(),
        kin.len()
    );
    veh.iter()
        .zip(&kin)
        .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).norm()))
        .fold(0.0, f64::max)
}

#[test]
fn hexarotors_approach_the_single_integrator_as_paper_straight_slows_against_their_velocity_loop() {
    let (d1, d4, d16) = (deviation(1.0), deviation(4.0), deviation(16.0));
    // At full speed the formation breaks up (docs/vehicles.md); slowed,
    // the deviation shrinks about as 1/s.
    assert!(d1 > 2.0, "s = 1: {d1} m");
    assert!(d4 < d1 / 4.0, "s = 4: {d4} m against {d1} m at s = 1");
    assert!(d16 < d4 / 3.0, "s = 16: {d16} m against {d4} m at s = 4");
    assert!(d16 < 0.3, "s = 16: {d16} m");
}
