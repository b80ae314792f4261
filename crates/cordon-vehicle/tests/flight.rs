//! Physical facts a wrong vehicle model or autopilot would fail.

use cordon_vehicle::airframe::Airframe;
use cordon_vehicle::autopilot::{Mode, Px4Params};
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::vehicle::Vehicle;

const DT: f64 = 0.002;

fn typhoon_at(p: Vec3) -> Vehicle {
    let a = Airframe::typhoon_h480();
    let params = Px4Params::for_airframe(&a);
    Vehicle::new(a, params, 100.0, p, 0.0, 0.0)
}

/// Steps `v` from `t` for `secs` (s); returns the new time.
fn fly(v: &mut Vehicle, mut t: f64, secs: f64, mut each: impl FnMut(f64, &Vehicle)) -> f64 {
    let n = (secs / DT).round() as usize;
    for _ in 0..n {
        v.step(t, DT, Vec3::zeros());
        t += DT;
        each(t, v);
    }
    t
}

#[test]
fn takeoff_reaches_altitude_and_hover_holds_it_within_a_centimetre() {
    let mut v = typhoon_at(Vec3::new(1.0, 2.0, 0.0));
    v.autopilot.takeoff(0.0, &v.state, 4.0);
    let t = fly(&mut v, 0.0, 15.0, |_, _| {});
    assert_eq!(v.autopilot.mode(), Mode::Hold);
    let mut worst: f64 = 0.0;
    let mut drift: f64 = 0.0;
    fly(&mut v, t, 20.0, |_, v| {
        worst = worst.max((v.state.position.z - 4.0).abs());
        drift = drift.max((v.state.position.xy() - nalgebra::Vector2::new(1.0, 2.0)).norm());
    });
    assert!(worst < 0.01, "altitude error {worst} m");
    assert!(drift < 0.01, "horizontal drift {drift} m");
    let hover = v.autopilot.thrust();
    assert!(
        (hover - v.autopilot.hover_thrust()).abs() < 0.02,
        "thrust {hover}"
    );
}

#[test]
fn a_velocity_step_settles_to_the_setpoint() {
    let mut v = typhoon_at(Vec3::zeros());
    v.autopilot.takeoff(0.0, &v.state, 4.0);
    let mut t = fly(&mut v, 0.0, 15.0, |_, _| {});
    let sp = Vec3::new(1.0, 0.5, 0.0);
    v.autopilot.set_velocity(t, sp);
    v.autopilot.start_offboard(t).unwrap();
    let mut peak: f64 = 0.0;
    for _ in 0..100 {
        v.autopilot.set_velocity(t, sp);
        t = fly(&mut v, t, 0.1, |_, v| peak = peak.max(v.state.velocity.x));
    }
    let err = (v.state.velocity - sp).norm();
    assert!(err < 0.02 * sp.norm(), "velocity error {err} m/s after 10 s");
    assert!(peak < 1.5, "overshoot to {peak} m/s");
    assert!(
        (v.state.position.z - 4.0).abs() < 0.1,
        "altitude {}",
        v.state.position.z
    );
}

#[test]
fn without_setpoints_offboard_falls_back_to_hold_after_com_of_loss_t() {
    let mut v = typhoon_at(Vec3::zeros());
    v.autopilot.takeoff(0.0, &v.state, 4.0);
    let t = fly(&mut v, 0.0, 15.0, |_, _| {});
    v.autopilot.set_velocity(t, Vec3::new(1.0, 0.0, 0.0));
    v.autopilot.start_offboard(t).unwrap();
    let t2 = fly(&mut v, t, 0.9, |_, _| {});
    assert_eq!(v.autopilot.mode(), Mode::Offboard);
    let t3 = fly(&mut v, t2, 0.2, |_, _| {});
    assert_eq!(v.autopilot.mode(), Mode::Hold);
    let lost = v.autopilot.offboard_lost_at().unwrap();
    assert!(lost > t + 1.0 && lost < t + 1.02, "lost at {lost}");
    fly(&mut v, t3, 10.0, |_, _| {});
    assert!(
        v.state.velocity.norm() < 0.05,
        "still moving at {}",
        v.state.velocity.norm()
    );
}

#[test]
fn armed_on_the_ground_idles_there_until_offboard_climbs_it_off() {
    let mut v = typhoon_at(Vec3::new(2.0, -1.0, 0.0));
    v.autopilot.arm(&v.state);
    assert!(v.autopilot.armed() && v.autopilot.landed());
    assert_eq!(v.autopilot.mode(), Mode::Hold);
    let t = fly(&mut v, 0.0, 3.0, |_, _| {});
    assert!(
        v.state.position.z.abs() < 1e-3,
        "lifted to {} m",
        v.state.position.z
    );
    assert!(v.autopilot.thrust() < v.autopilot.hover_thrust() / 2.0);
    let up = Vec3::new(0.0, 0.0, 1.0);
    v.autopilot.set_velocity(t, up);
    v.autopilot.start_offboard(t).unwrap();
    assert!(!v.autopilot.landed());
    let mut t = t;
    for _ in 0..30 {
        v.autopilot.set_velocity(t, up);
        t = fly(&mut v, t, 0.1, |_, _| {});
    }
    assert!(
        (v.state.velocity.z - 1.0).abs() < 0.05,
        "climbing at {} m/s",
        v.state.velocity.z
    );
    assert!(v.state.position.z > 2.0, "at {} m after 3 s", v.state.position.z);
}
