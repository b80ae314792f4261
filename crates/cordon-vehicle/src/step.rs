//! A velocity-setpoint step from hover, as one tunes an airframe: the
//! vehicle takes off to `altitude`, hovers for `hover` s, then is streamed
//! the setpoint `v_sp` (ENU, m/s) in offboard mode for `duration` s.
//!
//! With the response `y(t) = v(t)·ŝ / |v_sp|` along the step's direction
//! `ŝ` (t from the step):
//!
//! * `rise_time`: from `y` first reaching 0.1 to it first reaching 0.9 (s);
//! * `overshoot`: `max y − 1`, at least 0 (fraction of the step);
//! * `settling_time`: the last time `|y − 1|` exceeds 0.02 (s);
//! * `steady_state_error`: `|1 − mean y|` over the last second (fraction);
//! * `hover_thrust`: the rotors' thrust in hover as a fraction of their
//!   full thrust, and `hover_command` the autopilot's normalised thrust
//!   setpoint then (PX4's MPC_THR_HOVER when its estimate has converged).

use crate::airframe::Airframe;
use crate::autopilot::{Mode, Px4Params};
use crate::frames::Vec3;
use crate::vehicle::Vehicle;

/// One sample of a step response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepSample {
    /// Time from the step (s).
    pub t: f64,
    /// Velocity (ENU, m/s).
    pub velocity: Vec3,
    /// Normalised collective thrust setpoint.
    pub thrust: f64,
    /// Tilt of the body from vertical (rad).
    pub tilt: f64,
}

/// A step response and its figures.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResponse {
    /// The setpoint (ENU, m/s).
    pub setpoint: Vec3,
    /// Samples at the position loop's rate, from the step.
    pub samples: Vec<StepSample>,
    /// See the module docs (s); `None` if never reached.
    pub rise_time: Option<f64>,
    /// See the module docs.
    pub overshoot: f64,
    /// See the module docs (s).
    pub settling_time: f64,
    /// See the module docs.
    pub steady_state_error: f64,
    /// See the module docs.
    pub hover_thrust: f64,
    /// See the module docs.
    pub hover_command: f64,
}

/// Runs the step of the module docs at a physics rate of `physics_rate` Hz.
pub fn velocity_step(
    airframe: &Airframe,
    params: &Px4Params,
    setpoint: Vec3,
    altitude: f64,
    hover: f64,
    duration: f64,
    physics_rate: f64,
) -> StepResponse {
    let h = 1.0 / physics_rate;
    let mut v = Vehicle::new(airframe.clone(), params.clone(), 100.0, Vec3::zeros(), 0.0, 0.0);
    v.autopilot.takeoff(0.0, &v.state, altitude);
    let mut t = 0.0;
    let mut tick = 0u64;
    let step = |v: &mut Vehicle, tick: &mut u64| {
        let t = *tick as f64 * h;
        v.step(t, h, Vec3::zeros());
        *tick += 1;
        t + h
    };
    // Take off, then hover.
    while v.autopilot.mode() != Mode::Hold && t < 120.0 {
        t = step(&mut v, &mut tick);
    }
    let hover_end = t + hover;
    while t < hover_end {
        t = step(&mut v, &mut tick);
    }
    let (thrust, _) = v.body.wrench(&v.state.rotor_speeds);
    let hover_thrust = thrust / airframe.max_thrust();
    let hover_command = v.autopilot.thrust();
    let t0 = t;
    v.autopilot.set_velocity(t, setpoint);
    let _ = v.autopilot.start_offboard(t);
    let mut samples = Vec::new();
    let sample_every = (physics_rate / 100.0).round().max(1.0) as u64;
    while t < t0 + duration {
        if tick % (physics_rate / 50.0).round().max(1.0) as u64 == 0 {
            v.autopilot.set_velocity(t, setpoint);
        }
        t = step(&mut v, &mut tick);
        if tick % sample_every == 0 {
            let up = v.state.attitude * Vec3::z();
            samples.push(StepSample {
                t: t - t0,
                velocity: v.state.velocity,
                thrust: v.autopilot.thrust(),
                tilt: up.z.clamp(-1.0, 1.0).acos(),
            });
        }
    }
    let mag = setpoint.norm();
    let dir = if mag > 0.0 { setpoint / mag } else { Vec3::x() };
    let y: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| {
            (
                s.t,
                if mag > 0.0 {
                    s.velocity.dot(&dir) / mag
                } else {
                    0.0
                },
            )
        })
        .collect();
    let first = |level: f64| y.iter().find(|(_, v)| *v >= level).map(|(t, _)| *t);
    let rise_time = match (first(0.1), first(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let overshoot = (y.iter().map(|(_, v)| *v).fold(f64::NEG_INFINITY, f64::max) - 1.0).max(0.0);
    let settling_time = y
        .iter()
        .rev()
        .find(|(_, v)| (v - 1.0).abs() > 0.02)
        .map_or(0.0, |(t, _)| *t);
    let tail: Vec<f64> = y
        .iter()
        .filter(|(t, _)| *t >= duration - 1.0)
        .map(|(_, v)| *v)
        .collect();
    let mean = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    StepResponse {
        setpoint,
        samples,
        rise_time,
        overshoot,
        settling_time,
        steady_state_error: (1.0 - mean).abs(),
        hover_thrust,
        hover_command,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typhoon_step_response_is_fast_damped_and_hovers_at_its_physical_thrust() {
        let a = Airframe::typhoon_h480();
        let p = Px4Params::for_airframe(&a);
        let r = velocity_step(&a, &p, Vec3::new(1.0, 0.0, 0.0), 4.0, 3.0, 15.0, 500.0);
        let rise = r.rise_time.expect("reaches 90 %");
        assert!(rise > 0.1 && rise < 3.0, "rise {rise}");
        assert!(r.overshoot < 0.3, "overshoot {}", r.overshoot);
        assert!(
            r.steady_state_error < 0.02,
            "steady-state error {}",
            r.steady_state_error
        );
        assert!(r.settling_time < 12.0, "settling {}", r.settling_time);
        assert!(
            (r.hover_thrust - a.hover_thrust()).abs() < 0.01,
            "hover {}",
            r.hover_thrust
        );
        assert!((r.hover_command - p.MPC_THR_HOVER).abs() < 0.02);
    }
}
