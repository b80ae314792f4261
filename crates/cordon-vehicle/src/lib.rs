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

// Rotor and agent indices address several fixed arrays at once.
#![allow(clippy::needless_range_loop)]

pub mod agent;
pub mod airframe;
pub mod autopilot;
pub mod body;
pub mod estimator;
pub mod frames;
pub mod mixer;
pub mod outcome;
pub mod sensors;
pub mod step;
pub mod vehicle;
pub mod world;
