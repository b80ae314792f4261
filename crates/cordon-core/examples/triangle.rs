//! The paper's straight-line case, BLF beside QLF, as a program to start
//! from: three agents circle a target moving along y = x at their standoff
//! radius, each linked pair kept inside its bounds.
//!
//! ```text
//! cargo run -p cordon-core --example triangle
//! ```

use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::law::{Blf, Law, Qlf};
use cordon_core::metrics::Frame;
use cordon_core::sensing::Perfect;
use cordon_core::sim::{RecordError, Recorder, Report, Simulator, System};
use cordon_core::target::Target;
use cordon_core::Vec2;

/// Prints every agent's position once a second of simulated time.
struct EverySecond;

impl Recorder<2> for EverySecond {
    fn record(&mut self, f: &Frame<'_, 2>) -> Result<(), RecordError> {
        if (f.t * 100.0).round() as u64 % 1000 == 0 {
            let p: Vec<String> = f
                .positions
                .iter()
                .map(|p| format!("({:6.2}, {:6.2})", p.x, p.y))
                .collect();
            println!("  t = {:5.1} s  {}", f.t, p.join("  "));
        }
        Ok(())
    }
}

fn run(law: &impl Law<2>) -> Report<2> {
    // Standoff radii R_k (m) and edges: desired distance in (lower, upper), m.
    let edge = |a, b, desired, lower, upper| Edge {
        a,
        b,
        bounds: EdgeBounds::new(desired, lower, upper).expect("lower < desired < upper"),
    };
    let formation = Formation::new(
        vec![2.0; 3],
        vec![
            edge(0, 1, 2.0, 1.8, 2.2),
            edge(1, 2, 12f64.sqrt(), 3.2, 3.6),
            edge(2, 0, 4.0, 3.8, 4.2),
        ],
    )
    .expect("a valid formation");
    let target = Target::Straight {
        position: Vec2::new(6.0, 4.0),
        velocity: Vec2::new(0.2, 0.2),
    };
    let dynamics = SingleIntegrator { max_speed: 3.0 };
    let system = System {
        formation: &formation,
        target: &target,
        law,
        sensing: &Perfect,
        dynamics: &dynamics,
    };
    let start = [
        Vec2::new(0.0, 0.0),
        Vec2::new(1.0, 3f64.sqrt()),
        Vec2::new(4.0, 0.0),
    ];
    Simulator::new(system, &start)
        .expect("a start inside every bound")
        .run_sampled(100.0, 100.0, 1, &mut EverySecond)
        .expect("a finite run")
}

fn main() {
    for (name, report) in [
        ("BLF", {
            println!("BLF, K_T = 0.03, K = 0.01:");
            run(&Blf::new(0.03, 0.01))
        }),
        ("QLF", {
            println!("QLF, same gains:");
            run(&Qlf {
                target_gain: 0.03,
                formation_gain: 0.01,
            })
        }),
    ] {
        let m = &report.metrics;
        println!(
            "{name}: bounds {}, cyclic order {}",
            if m.bounds_violated() { "violated" } else { "kept" },
            if m.cyclic_order_preserved() {
                "preserved"
            } else {
                "changed"
            }
        );
        for (e, s) in ["A1-A2", "A2-A3", "A3-A1"].iter().zip(m.edges()) {
            println!(
                "  {e}: distance in [{:.3}, {:.3}] m, final {:.3} m",
                s.min, s.max, s.final_distance
            );
        }
    }
}
