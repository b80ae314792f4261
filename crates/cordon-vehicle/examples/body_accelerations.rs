//! A built-in airframe's body accelerations at given states (`body_accelerations
//! quad-x`; the Typhoon H480 by default), one state per line on standard
//! input, for comparison with another implementation:
//!
//! ```text
//! in:  px py pz  vx vy vz  qx qy qz qw  wx wy wz  Ω1 .. Ωn      (ENU m, m/s; body FLU rad/s; rad/s)
//! out: ax ay az  αx αy αz                                       (world m/s²; body rad/s²)
//! ```
//!
//! The airframe is taken without rotor drag (gravity 9.80665 m/s²).

use std::io::{BufRead, Write};

use cordon_vehicle::airframe::{Airframe, MAX_ROTORS};
use cordon_vehicle::body::{BodyState, RigidBody};
use cordon_vehicle::frames::Vec3;
use nalgebra::{Quaternion, UnitQuaternion};

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "typhoon-h480".into());
    let base = Airframe::builtin(&name).unwrap_or_else(|| panic!("unknown airframe {name}"));
    let n = base.rotors.len();
    let airframe = Airframe {
        rotor_drag: 0.0,
        max_axial_airspeed: f64::INFINITY,
        ..base
    };
    let body = RigidBody::new(airframe, f64::NEG_INFINITY);
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let line = line.expect("standard input");
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().expect("a number"))
            .collect();
        if v.is_empty() {
            continue;
        }
        assert_eq!(v.len(), 13 + n, "expected {} numbers per line", 13 + n);
        let mut rotor_speeds = [0.0; MAX_ROTORS];
        rotor_speeds[..n].copy_from_slice(&v[13..]);
        let state = BodyState {
            position: Vec3::new(v[0], v[1], v[2]),
            velocity: Vec3::new(v[3], v[4], v[5]),
            attitude: UnitQuaternion::from_quaternion(Quaternion::new(v[9], v[6], v[7], v[8])),
            rates: Vec3::new(v[10], v[11], v[12]),
            rotor_speeds,
        };
        let (a, alpha) = body.accelerations(&state, Vec3::zeros());
        writeln!(out, "{} {} {} {} {} {}", a.x, a.y, a.z, alpha.x, alpha.y, alpha.z)
            .expect("standard output");
    }
}
