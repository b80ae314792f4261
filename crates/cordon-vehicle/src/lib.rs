//! # cordon-vehicle
//!
//! Multirotor vehicles for cordon's formation laws, as the paper's own
//! validation flies them (Typhoon H480 hexarotors under PX4, a 2D lidar
//! and a gimbal camera each). This crate does no I/O.

pub mod airframe;
pub mod autopilot;
pub mod body;
pub mod frames;
pub mod mixer;
pub mod sensors;
pub mod vehicle;
