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
//! # A formation in a dozen lines
//!
//! Three agents circle a target moving along y = x at their 2 m standoff,
//! each linked pair held inside its bounds by the barrier law, eq.
//! (blf_control), sampled at 100 Hz:
//!
//! ```
//! use cordon_core::dynamics::SingleIntegrator;
//! use cordon_core::formation::{Edge, EdgeBounds, Formation};
//! use cordon_core::law::Blf;
//! use cordon_core::sensing::Perfect;
//! use cordon_core::sim::{NoRecorder, Simulator, System};
//! use cordon_core::target::Target;
//! use cordon_core::Vec2;
//!
//! // Edges: (agent a, agent b, desired, lower, upper), metres.
//! let edge = |a, b, d, lower, upper| Edge { a, b, bounds: EdgeBounds::new(d, lower, upper).unwrap() };
//! let formation = Formation::new(
//!     vec![2.0; 3], // standoff radii R_k (m)
//!     vec![edge(0, 1, 2.0, 1.8, 2.2), edge(1, 2, 3.464, 3.2, 3.6), edge(2, 0, 4.0, 3.8, 4.2)],
//! )
//! .unwrap();
//! let target = Target::Straight { position: Vec2::new(6.0, 4.0), velocity: Vec2::new(0.2, 0.2) };
//! let law = Blf::new(0.03, 0.01); // K_T, K
//! let dynamics = SingleIntegrator { max_speed: 3.0 }; // u_max (m/s)
//! let system = System { formation: &formation, target: &target, law: &law, sensing: &Perfect, dynamics: &dynamics };
//! let start = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 1.732), Vec2::new(4.0, 0.0)];
//! let report = Simulator::new(system, &start)
//!     .unwrap()
//!     .run_sampled(100.0, 60.0, 1, &mut NoRecorder) // rate (Hz), duration (s)
//!     .unwrap();
//! assert!(!report.metrics.bounds_violated());
//! for e in report.metrics.edges() {
//!     println!("edge distance stayed in [{:.3}, {:.3}] m", e.min, e.max);
//! }
//! ```
//!
//! Swap `Blf` for [`law::Qlf`] to see the quadratic law let the agents
//! leave their bounds; give `sensing` a [`sensing::GaussianNoise`] for the
//! paper's noisy measurements. `examples/triangle.rs` is the same program
//! with both laws side by side (`cargo run -p cordon-core --example
//! triangle`).
//!
//! Vectors are `nalgebra` static vectors of dimension `D` ([`Vector`]);
//! everything but the cyclic-order metric is dimension-generic, and that one
//! uses the first two axes (the ground plane).

pub mod dynamics;
pub mod edge_once;
pub mod extension;
pub mod filter;
pub mod formation;
pub mod generate;
pub mod geometry;
pub mod integrate;
pub mod law;
pub mod lyapunov;
pub mod metrics;
pub mod obstacle;
pub mod proximity;
pub mod reshape;
pub mod safe;
pub mod sensing;
pub mod sim;
pub mod target;
mod violations;

pub use geometry::{Vec2, Vector};
