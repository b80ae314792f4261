//! Vehicle physics benchmarks (divan): one Runge-Kutta step of a
//! Typhoon H480's body (alone and four in vector lanes) and one physics tick of a hovering vehicle (autopilot, mixer and body). `cargo bench -p cordon-vehicle`.
//! `bench/compare.py` times whole vehicle runs.

use cordon_vehicle::airframe::{Airframe, MAX_ROTORS};
use cordon_vehicle::autopilot::Px4Params;
use cordon_vehicle::body::{BodyState, RigidBody};
use cordon_vehicle::frames::{Vec3, GRAVITY};
use cordon_vehicle::lanes::LANES;
use cordon_vehicle::vehicle::Vehicle;
use divan::{black_box, Bencher};

fn main() {
    divan::main();
}

const H: f64 = 0.002;

/// A Typhoon at 10 m with its rotors at hover speed, slightly tilted and
/// turning, in a light wind: every term of the right-hand side is live.
fn hovering() -> (RigidBody, BodyState, [f64; MAX_ROTORS]) {
    let a = Airframe::typhoon_h480();
    let omega = (a.mass * GRAVITY / (a.rotors.len() as f64 * a.motor_constant)).sqrt();
    let mut cmd = [0.0; MAX_ROTORS];
    for (i, c) in cmd.iter_mut().enumerate().take(a.rotors.len()) {
        *c = omega * (1.0 + 0.01 * i as f64);
    }
    let body = RigidBody::new(a, -1e9);
    let mut s = BodyState::at_rest(Vec3::new(0.0, 0.0, 10.0), 0.3);
    s.rotor_speeds = cmd;
    s.velocity = Vec3::new(0.5, -0.2, 0.1);
    s.rates = Vec3::new(0.1, -0.05, 0.2);
    (body, s, cmd)
}

const WIND: Vec3 = Vec3::new(1.0, 0.5, 0.0);

#[divan::bench]
fn body_step_one(b: Bencher) {
    let (body, mut s, cmd) = hovering();
    b.bench_local(|| {
        body.step(black_box(&mut s), &cmd, WIND, H);
    });
}

/// The same step for `LANES` vehicles at once in vector lanes (divide by
/// `LANES` for a vehicle's share).
#[divan::bench]
fn body_step_four_in_lanes(b: Bencher) {
    let (body, s, cmd) = hovering();
    let mut s4 = [s; LANES];
    for (i, s) in s4.iter_mut().enumerate() {
        s.velocity.x += 0.1 * i as f64;
    }
    b.bench_local(|| {
        body.step_lanes(black_box(&mut s4).each_mut(), &[cmd; LANES], WIND, H);
    });
}

/// One physics tick of a vehicle holding its position at 4 m: the
/// attitude and rate loops, the mixer and the body (the position loop
/// every fifth tick, at 100 Hz).
#[divan::bench]
fn vehicle_tick_hold(b: Bencher) {
    let a = Airframe::typhoon_h480();
    let mut v = Vehicle::new(a, Px4Params::default(), 100.0, Vec3::zeros(), 0.0, 0.0);
    let s = v.state;
    v.autopilot.takeoff(0.0, &s, 4.0);
    let mut t = 0.0;
    for _ in 0..10_000 {
        v.step(t, H, Vec3::zeros());
        t += H;
    }
    b.bench_local(|| {
        v.step(black_box(t), H, WIND);
        t += H;
    });
}
