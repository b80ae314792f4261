//! Vehicles stepped four at a time in vector lanes get the same bits as
//! each stepped alone: the body, the autopilot's inner loops and the mixer.

#![allow(clippy::needless_range_loop)]

use cordon_vehicle::airframe::{Airframe, MAX_ROTORS};
use cordon_vehicle::autopilot::{Autopilot, Px4Params};
use cordon_vehicle::body::{BodyState, RigidBody};
use cordon_vehicle::frames::{Vec3, GRAVITY};
use cordon_vehicle::lanes::LANES;
use cordon_vehicle::mixer::Mixer;
use nalgebra::UnitQuaternion;
use proptest::prelude::*;

const H: f64 = 0.002;

/// Every float of a value, as its Debug text shows it (the shortest text
/// that reads back to the same bits, signed zeros apart).
fn bits<T: std::fmt::Debug>(v: &T) -> String {
    format!("{v:?}")
}

fn hover_speed(a: &Airframe) -> f64 {
    (a.mass * GRAVITY / (a.rotors.len() as f64 * a.motor_constant)).sqrt()
}

/// Four bodies unlike each other: tilted and turning in the air, rotors
/// spun up and slowing, one just above the ground and falling onto it,
/// commands below zero and above the rotors' limit.
fn four_bodies(a: &Airframe, seed: f64) -> ([BodyState; LANES], [[f64; MAX_ROTORS]; LANES]) {
    let omega = hover_speed(a);
    let mut states = [BodyState::at_rest(Vec3::new(0.0, 0.0, 4.0), 0.3); LANES];
    let mut cmds = [[0.0; MAX_ROTORS]; LANES];
    for (l, (s, c)) in states.iter_mut().zip(cmds.iter_mut()).enumerate() {
        let f = seed + l as f64;
        s.position = Vec3::new(f.sin(), f.cos(), if l == 3 { 0.0005 } else { 4.0 + f });
        s.velocity = Vec3::new(0.3 * f.cos(), -0.2 * f, if l == 3 { -1.0 } else { 0.1 });
        s.attitude = UnitQuaternion::from_euler_angles(0.2 * f.sin(), -0.15 * f.cos(), f);
        s.rates = Vec3::new(0.1 * f, -0.3, 0.05 * f.sin());
        for i in 0..a.rotors.len() {
            s.rotor_speeds[i] = omega * (0.8 + 0.05 * i as f64 + 0.01 * f);
            c[i] = omega * (1.0 + 0.1 * (f + i as f64).sin());
        }
        if l == 1 {
            c[0] = -50.0;
            c[1] = 1e5;
        }
    }
    (states, cmds)
}

#[test]
fn four_bodies_stepped_in_lanes_match_each_stepped_alone_bit_for_bit() {
    for a in [Airframe::typhoon_h480(), Airframe::quad_x()] {
        let body = RigidBody::new(a.clone(), 0.0);
        let (mut lanes, cmds) = four_bodies(&a, 0.7);
        let mut alone = lanes;
        let wind = Vec3::new(1.5, -0.5, 0.2);
        for _ in 0..500 {
            body.step_lanes(lanes.each_mut(), &cmds, wind, H);
            for (s, c) in alone.iter_mut().zip(&cmds) {
                body.step(s, c, wind, H);
            }
            assert_eq!(bits(&lanes), bits(&alone), "{}", a.name);
        }
        // The body that fell is on the ground; the others still fly.
        assert_eq!(lanes[3].position.z, 0.0);
        assert!(lanes[0].position.z > 1.0);
    }
}

/// Four autopilots in different phases: climbing to its altitude, holding,
/// tracking a fast offboard setpoint, and armed on the ground; another four with one disarmed (the lanes fall back to
/// one at a time). Each tick the lanes' commands and the autopilots' whole
/// state are those of copies updated alone.
#[test]
fn four_autopilots_updated_in_lanes_match_each_updated_alone_bit_for_bit() {
    let a = Airframe::typhoon_h480();
    let body = RigidBody::new(a.clone(), 0.0);
    for disarmed_lane in [None, Some(2)] {
        let (mut states, _) = four_bodies(&a, 0.2);
        let mut aps: Vec<Autopilot> = (0..LANES)
            .map(|_| Autopilot::new(&a, Px4Params::default(), 100.0))
            .collect();
        aps[0].takeoff(0.0, &states[0], 8.0);
        aps[1].takeoff(0.0, &states[1], states[1].position.z);
        aps[1].hold(&states[1]).unwrap();
        aps[2].takeoff(0.0, &states[2], 6.0);
        aps[2].set_velocity(0.0, Vec3::new(12.0, -9.0, 3.0));
        aps[2].start_offboard(0.0).unwrap();
        states[3].position.z = 0.0;
        states[3].velocity = Vec3::zeros();
        aps[3].arm(&states[3]);
        if let Some(d) = disarmed_lane {
            aps[d].disarm();
        }
        let mut alone = aps.clone();
        let x0 = states[2].position.x;
        for tick in 0..1500 {
            let t = tick as f64 * H;
            if tick % 8 == 0 && aps[2].armed() {
                aps[2].set_velocity(t, Vec3::new(12.0, -9.0, 3.0));
                alone[2].set_velocity(t, Vec3::new(12.0, -9.0, 3.0));
            }
            let [p, q, r, s] = &mut aps[..] else {
                unreachable!()
            };
            let cmds = Autopilot::update_lanes([p, q, r, s], t, H, &states);
            for l in 0..LANES {
                let c = alone[l].update(t, H, &states[l]);
                assert_eq!(bits(&cmds[l]), bits(&c), "tick {tick}, lane {l}");
                assert_eq!(bits(&aps[l]), bits(&alone[l]), "tick {tick}, lane {l}");
            }
            body.step_lanes(states.each_mut(), &cmds, Vec3::zeros(), H);
        }
        // Each did what its phase asks.
        assert!(states[0].position.z > 5.0, "the climbing one climbed");
        if disarmed_lane.is_none() {
            assert!(states[2].position.x > x0 + 2.0, "the offboard one flew east");
        }
        assert_eq!(
            states[3].position.z, 0.0,
            "the armed one on the ground stayed there"
        );
    }
}

proptest! {
    /// The mixer in lanes gives each vehicle its own allocation, whether
    /// its commands fit in [0, 1] or need desaturating.
    #[test]
    fn the_mixer_in_lanes_matches_each_allocation_alone(
        t in prop::array::uniform4(prop::array::uniform3(-0.6f64..0.6)),
        thrust in prop::array::uniform4(0.0f64..1.0),
        small in prop::array::uniform4(any::<bool>()),
    ) {
        for a in [Airframe::typhoon_h480(), Airframe::quad_x()] {
            let m = Mixer::new(&a);
            // Small torques keep some lanes inside their limits.
            let torque: [[f64; 3]; LANES] =
                std::array::from_fn(|l| if small[l] { t[l].map(|v| v * 0.01) } else { t[l] });
            let lanes = m.allocate_lanes(&torque, &thrust);
            for l in 0..LANES {
                prop_assert_eq!(bits(&lanes[l]), bits(&m.allocate(torque[l], thrust[l])));
            }
        }
    }
}
