//! # cordon-core
//!
//! The models, control laws and simulator of bounded-distance formation
//! control for target tracking (Hegde, Aloor and Ghose, "Bounded
//! Distance-control for Multi-UAV Formation Safety and Preservation in
//! Target-tracking Applications"). This crate does no I/O.
//!
//! One step of the sampled-data loop, from `t_n` to `t_{n+1}`, is the data
//! path of the whole crate (see [`sim`]):
//!
//! 1. **Sense** ([`sensing`]): each agent's measurement model turns the true
//!    world into that agent's local [`law::Observation`].
//! 2. **Decide** ([`law`]): each agent's law maps its observation to a
//!    command, saturated to `u_max` by the agent model ([`dynamics`]).
//! 3. **Hold and advance** ([`dynamics`], [`integrate`]): commands are held
//!    while the agents and the target ([`target`]) advance to `t_{n+1}`.
//! 4. **Observe** ([`metrics`], [`sim::Recorder`]): metrics and recorders see
//!    the new state; they never feed back.
//!
//! Vectors are `nalgebra` static vectors of dimension `D` ([`Vector`]);
//! everything but the cyclic-order metric is dimension-generic, and that one
//! uses the first two axes (the ground plane).

pub mod dynamics;
pub mod edge_once;
pub mod formation;
pub mod generate;
pub mod geometry;
pub mod integrate;
pub mod law;
pub mod lyapunov;
pub mod metrics;
pub mod proximity;
pub mod sensing;
pub mod sim;
pub mod target;

pub use geometry::{Vec2, Vector};
