//! What the order and collision checks cost: a whole run of a large ring
//! with every per-step metric, and the same run without the proximity pass
//! (`Simulator::set_proximity(false)`: no closest approach of two agents,
//! no edge-crossing check). `bench/compare.py` prints the ratio.
//!
//! The ring: N agents on a circle of radius N/(2π) m, each linked to the
//! agents 1 and 2 places on, bounds ±10 % of the initial distance, standoff
//! 5 % inside the ring, the `ring-large` preset's gains (K_T R² = 0.25 /s,
//! K = 0.01, u_max = 3 m/s), a target moving at 0.5 m/s, S steps at 100 Hz.
//! Every agent starts at the speed limit heading inwards, and the ring
//! contracts without diverging.
//!
//! ```text
//! cargo run --release -p cordon-core --example ring_checks -- [N] [--steps S] [--repeat R]
//! ```
//!
//! Runs with and without the pass alternately, R times each (default N =
//! 10^5, S = 400, R = 3), on the threads of rayon's pool
//! (`RAYON_NUM_THREADS`), and prints one JSON object: the best and median
//! ns per agent-step of each, the ratio of the best and of the medians,
//! and the pass's list builds and displacement checks in one run. Fails if
//! the two runs' final positions differ: the pass only watches.

use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::{Edge, EdgeBounds, Formation};
use cordon_core::generate::ring;
use cordon_core::law::Blf;
use cordon_core::sensing::Perfect;
use cordon_core::sim::{NoRecorder, Simulator, System};
use cordon_core::target::Target;
use cordon_core::Vec2;
use std::time::Instant;

const DYN: SingleIntegrator = SingleIntegrator { max_speed: 3.0 };

fn parse() -> Result<(usize, usize, usize), String> {
    let (mut n, mut steps, mut repeat) = (100_000, 400, 3);
    let mut it = std::env::args().skip(1);
    let num = |v: Option<String>, name: &str| -> Result<usize, String> {
        v.ok_or(format!("{name} needs a value"))?
            .parse()
            .map_err(|e| format!("{name}: {e}"))
    };
    while let Some(s) = it.next() {
        match s.as_str() {
            "--steps" => steps = num(it.next(), "--steps")?,
            "--repeat" => repeat = num(it.next(), "--repeat")?,
            _ => n = s.parse().map_err(|e| format!("agent count {s:?}: {e}"))?,
        }
    }
    if n < 5 || steps == 0 || repeat == 0 {
        return Err(format!(
            "need N >= 5, S >= 1, R >= 1 (got N = {n}, S = {steps}, R = {repeat})"
        ));
    }
    Ok((n, steps, repeat))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let (n, steps, repeat) = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("ring_checks: {e}");
            std::process::exit(2);
        }
    };
    let (p, pairs) = ring(n, 2, 1.0).expect("a ring of N >= 5 agents");
    let edges = pairs
        .into_iter()
        .map(|(a, b)| {
            let d = (p[a] - p[b]).norm();
            Edge {
                a,
                b,
                bounds: EdgeBounds::new(d, 0.9 * d, 1.1 * d).expect("bounds around d"),
            }
        })
        .collect();
    let r = p[0].norm();
    let f = Formation::new(vec![0.95 * r; n], edges).expect("a valid ring");
    let target = Target::Straight {
        position: Vec2::zeros(),
        velocity: Vec2::new(0.5, 0.0),
    };
    let law = Blf::new(0.25 / (r * r), 0.01);
    let duration = steps as f64 / 100.0;
    let once = |proximity: bool| {
        let sys = System {
            formation: &f,
            target: &target,
            law: &law,
            sensing: &Perfect,
            dynamics: &DYN,
        };
        let mut s = Simulator::new(sys, &p).expect("a valid start");
        s.set_proximity(proximity);
        let t0 = Instant::now();
        let out = s
            .run_sampled(100.0, duration, usize::MAX, &mut NoRecorder)
            .expect("a run that keeps finite values");
        let secs = t0.elapsed().as_secs_f64();
        let counts = (out.metrics.proximity_builds(), out.metrics.proximity_checks());
        (1e9 * secs / (n * steps) as f64, s.positions().to_vec(), counts)
    };
    let (mut with, mut without) = (Vec::new(), Vec::new());
    let mut counts = (0, 0);
    for _ in 0..repeat {
        let (a, pa, c) = once(true);
        let (b, pb, _) = once(false);
        if pa != pb {
            eprintln!("ring_checks: the run with the proximity pass ended elsewhere");
            std::process::exit(1);
        }
        with.push(a);
        without.push(b);
        counts = c;
    }
    let best = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let (bw, bo) = (best(&with), best(&without));
    let (mw, mo) = (median(&mut with), median(&mut without));
    println!(
        "{{\"agents\": {n}, \"steps\": {steps}, \"repeat\": {repeat}, \"threads\": {}, \
         \"with_ns_per_agent_step\": {bw:.3}, \"without_ns_per_agent_step\": {bo:.3}, \
         \"with_median\": {mw:.3}, \"without_median\": {mo:.3}, \
         \"ratio\": {:.4}, \"ratio_median\": {:.4}, \"builds\": {}, \"checks\": {}}}",
        rayon::current_num_threads(),
        bw / bo,
        mw / mo,
        counts.0,
        counts.1
    );
}
