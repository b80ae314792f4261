//! One vehicle: its body and its autopilot, stepped at the physics rate.

use crate::airframe::Airframe;
use crate::autopilot::{Autopilot, Px4Params};
use crate::body::{BodyState, RigidBody};
use crate::frames::Vec3;

/// A multirotor with its autopilot.
#[derive(Clone, Debug)]
pub struct Vehicle {
    /// The body's forces and torques.
    pub body: RigidBody,
    /// The body's state.
    pub state: BodyState,
    /// The autopilot.
    pub autopilot: Autopilot,
}

impl Vehicle {
    /// A disarmed vehicle of `airframe` at rest at `position` (ENU, m)
    /// facing `yaw` (rad, ENU), over the ground at `ground` (m), with PX4's
    /// parameters `params` and the position loop at `position_rate` (Hz).
    pub fn new(
        airframe: Airframe,
        params: Px4Params,
        position_rate: f64,
        position: Vec3,
        yaw: f64,
        ground: f64,
    ) -> Self {
        let autopilot = Autopilot::new(&airframe, params, position_rate);
        Vehicle {
            body: RigidBody::new(airframe, ground),
            state: BodyState::at_rest(position, yaw),
            autopilot,
        }
    }

    /// One physics step from `t` (s) to `t + dt` in the wind `wind` (m/s).
    #[inline]
    pub fn step(&mut self, t: f64, dt: f64, wind: Vec3) {
        let cmd = self.autopilot.update(t, dt, &self.state);
        self.body.step(&mut self.state, &cmd, wind, dt);
    }
}
