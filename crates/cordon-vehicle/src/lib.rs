//! # cordon-vehicle
//!
//! Multirotor vehicles for cordon's formation laws, as the paper's own
//! validation flies them (Typhoon H480 hexarotors under PX4, a 2D lidar
//! and a gimbal camera each). This crate does no I/O.
//!
//! * [`airframe`], [`body`], [`mixer`]: the multirotor: rigid body, rotors,
//!   motor lag, drag, and PX4's control allocation;
//! * [`autopilot`]: a PX4-like cascade (position, velocity, attitude and
//!   rate loops, by PX4 parameter name) with take-off, hold and offboard;
//! * [`sensors`], [`estimator`]: the paper's lidar and gimbal camera, and
//!   each agent's filter per neighbour;
//! * [`agent`]: the agent-side unit that runs the formation law on its own
//!   estimates, the same in simulation and on board;
//! * [`world`]: the multi-rate loop that flies a formation, and
//!   [`outcome`]: a run's result in the terms of the paper's Tables 1-3;
//! * [`frames`]: ENU/FLU inside, NED/FRD for PX4, converted in one place.
//!
//! A Typhoon H480 takes off to 4 m, hovers, then flies east at 1 m/s on an
//! offboard velocity setpoint, its body stepped at 500 Hz:
//!
//! ```
//! use cordon_vehicle::airframe::Airframe;
//! use cordon_vehicle::autopilot::{Mode, Px4Params};
//! use cordon_vehicle::frames::Vec3;
//! use cordon_vehicle::vehicle::Vehicle;
//!
//! let airframe = Airframe::typhoon_h480();
//! let params = Px4Params::for_airframe(&airframe);
//! // Position loop at 100 Hz; at rest at the origin facing east, ground at z = 0.
//! let mut v = Vehicle::new(airframe, params, 100.0, Vec3::zeros(), 0.0, 0.0);
//! let h = 1.0 / 500.0;
//! let state = v.state;
//! v.autopilot.takeoff(0.0, &state, 4.0);
//! let mut tick = 0u64;
//! while v.autopilot.mode() != Mode::Hold {
//!     v.step(tick as f64 * h, h, Vec3::zeros()); // still air
//!     tick += 1;
//! }
//! let t0 = tick as f64 * h;
//! v.autopilot.set_velocity(t0, Vec3::new(1.0, 0.0, 0.0)); // ENU (m/s)
//! v.autopilot.start_offboard(t0).unwrap();
//! for _ in 0..2500 {
//!     // 5 s, the setpoint renewed as a law would
//!     let t = tick as f64 * h;
//!     v.autopilot.set_velocity(t, Vec3::new(1.0, 0.0, 0.0));
//!     v.step(t, h, Vec3::zeros());
//!     tick += 1;
//! }
//! assert!((v.state.velocity.x - 1.0).abs() < 0.05);
//! assert!((v.state.position.z - 4.0).abs() < 0.1);
//! ```

// Rotor and agent indices address several fixed arrays at once.
#![allow(clippy::needless_range_loop)]

pub mod agent;
pub mod airframe;
pub mod autopilot;
pub mod body;
pub mod estimator;
pub mod frames;
pub mod lanes;
pub mod mixer;
pub mod outcome;
pub mod sensors;
pub mod step;
pub mod vehicle;
pub mod world;
