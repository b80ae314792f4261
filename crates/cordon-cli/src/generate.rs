//! Formation generators: `[formation]` in a scenario instead of listing
//! `[[agents]]` and `[[edges]]` by hand.
//!
//! ```toml
//! [formation]
//! kind = "ring"        # "ring" | "lattice" | "disc"
//! agents = 100000      # N >= 1 (>= 3 for a ring)
//! spacing = 1.0        # m: ring neighbours' straight distance, lattice pitch, disc mean spacing
//! neighbours = 2       # ring: link offsets 1..k (a whole number); disc: link radius = neighbours * spacing (any number >= 1)
//! bounds = 0.1         # lower/upper = desired * (1 -/+ bounds), in (0, 1) ...
//! margin = 0.2         # ... or desired -/+ margin (m); give one of the two
//! standoff = 2.0       # m, optional: default is each agent's initial distance to the target (exactly)
//! seed = 0             # disc: placement of the points
//! ```
//!
//! Desired distances are the initial distances, so every formation starts
//! exactly at its desired shape (inside the BLF's bounds). Agents are placed
//! about the target's position at t = 0. Cost O(N + E).

use cordon_core::formation::{Edge, EdgeBounds};
use cordon_core::generate::{disc, lattice, ring, GenError};
use cordon_core::Vec2;
use serde::Deserialize;

use crate::show::num;

/// The raw `[formation]` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGenerator {
    kind: Kind,
    agents: u64,
    spacing: Option<f64>,
    neighbours: Option<Neighbours>,
    bounds: Option<f64>,
    margin: Option<f64>,
    standoff: Option<f64>,
    seed: Option<u64>,
}

/// `neighbours`: a whole number (ring offsets; any u64, so that a huge
/// one is refused by range rather than by the parser) or, for a disc, any
/// number.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(untagged)]
enum Neighbours {
    Whole(u64),
    Real(f64),
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum Kind {
    Ring,
    Lattice,
    Disc,
}

/// Largest generated formation.
pub const MAX_AGENTS: u64 = 50_000_000;

type Parts = (Vec<String>, Vec<Vec2>, Vec<f64>, Vec<Edge>);

fn err(field: &str, msg: impl Into<String>) -> GenError {
    (field.to_string(), msg.into())
}

/// Builds agent ids, initial positions, standoffs and edges about `center`.
pub fn build(g: &RawGenerator, center: Vec2) -> Result<Parts, GenError> {
    if g.agents == 0 || g.agents > MAX_AGENTS {
        return Err(err(
            "agents",
            format!("must be in 1..={MAX_AGENTS}, got {}", g.agents),
        ));
    }
    let n = g.agents as usize;
    let spacing = g.spacing.unwrap_or(1.0);
    if !(1e-6..=1e6).contains(&spacing) {
        return Err(err(
            "spacing",
            format!("must be in [1e-6, 1e6] m, got {}", num(spacing)),
        ));
    }
    let bound = match (g.bounds, g.margin) {
        (Some(_), Some(_)) => {
            return Err(err(
                "margin",
                "give either bounds (a fraction) or margin (m), not both",
            ))
        }
        (Some(f), None) if f.is_finite() && f > 0.0 && f < 1.0 => Bound::Fraction(f),
        (Some(f), None) => return Err(err("bounds", format!("must be in (0, 1), got {}", num(f)))),
        (None, Some(m)) if m.is_finite() && m > 0.0 && m < spacing * 1e6 => Bound::Margin(m),
        (None, Some(m)) => {
            return Err(err(
                "margin",
                format!("must be a finite number in (0, 1e6 spacings), got {}", num(m)),
            ))
        }
        (None, None) => Bound::Fraction(0.1),
    };
    if let Some(r) = g.standoff {
        if !(r.is_finite() && r > 0.0 && r < 1e12) {
            return Err(err(
                "standoff",
                format!("must be a number in (0, 1e12) m, got {}", num(r)),
            ));
        }
    }
    // Ring offsets are whole numbers; a disc's link radius (in spacings) any number.
    let (k, kf) = match g.neighbours {
        None => match g.kind {
            Kind::Disc => (2, 2.0),
            _ => (1, 1.0),
        },
        Some(Neighbours::Whole(i)) => (i, i as f64),
        Some(Neighbours::Real(f)) if g.kind == Kind::Disc => (f.max(0.0) as u64, f),
        // A whole number written as a float, or a negative one: the
        // generator's range check says what is allowed.
        Some(Neighbours::Real(f)) if f.fract() == 0.0 => (if f >= 1.0 { f as u64 } else { 0 }, f.max(0.0)),
        Some(Neighbours::Real(f)) => {
            return Err(err(
                "neighbours",
                format!(
                    "must be a whole number for kind = \"{}\" (link offsets 1..k), got {f}",
                    g.kind.name()
                ),
            ))
        }
    };
    // The memory the formation will need, before any of it is built.
    let (edges, triangles) = size(g.kind, n as f64, kf);
    crate::limits::check_memory(crate::limits::bytes_needed(n as f64, edges, triangles)).map_err(|m| {
        let field = if g.neighbours.is_some() && edges > n as f64 {
            "neighbours"
        } else {
            "agents"
        };
        err(
            field,
            format!("{m} ({n} agents, about {edges:.3e} edges and {triangles:.3e} triangles)"),
        )
    })?;
    // The cyclic-order check holds every triangle: a graph that would have
    // far more than it may is refused before it is built, not after.
    if triangles > cordon_core::formation::MAX_TRIANGLES as f64 {
        return Err(err(
            if g.neighbours.is_some() {
                "neighbours"
            } else {
                "agents"
            },
            format!(
                "the graph would have about {triangles:.3e} triangles, more than the {:e} whose \
                 orientation a run can track",
                cordon_core::formation::MAX_TRIANGLES as f64
            ),
        ));
    }
    let (positions, pairs) = match g.kind {
        Kind::Ring => ring(n, k, spacing)?,
        Kind::Lattice => {
            if g.neighbours.is_some() {
                return Err(err(
                    "neighbours",
                    "does not apply to kind = \"lattice\" (each agent links to its 6 lattice neighbours)",
                ));
            }
            lattice(n, spacing)
        }
        Kind::Disc => disc(n, kf, spacing, g.seed.unwrap_or(0))?,
    };
    if g.kind != Kind::Disc && g.seed.is_some() {
        return Err(err("seed", "applies only to kind = \"disc\""));
    }
    let positions: Vec<Vec2> = positions.into_iter().map(|p| p + center).collect();
    let mut edges = Vec::with_capacity(pairs.len());
    let ring_radius = cordon_core::generate::ring_radius(n, spacing);
    for (a, b) in pairs {
        // Exact desired distances where the geometry has them (every ring
        // edge at offset o is the chord 2 R sin(pi o / N); lattice edges are
        // one pitch), so edges share bounds bit for bit.
        let d = match g.kind {
            Kind::Ring => {
                let o = (b + n - a) % n;
                2.0 * ring_radius * (std::f64::consts::PI * o as f64 / n as f64).sin()
            }
            Kind::Lattice => spacing,
            Kind::Disc => (positions[a] - positions[b]).norm(),
        };
        let (lo, hi) = match bound {
            Bound::Fraction(f) => (d * (1.0 - f), d * (1.0 + f)),
            Bound::Margin(m) => (d - m, d + m),
        };
        let bounds = EdgeBounds::new(d, lo, hi).map_err(|e| {
            err(
                if matches!(bound, Bound::Margin(_)) {
                    "margin"
                } else {
                    "bounds"
                },
                format!("edge between agents {a} and {b} (distance {} m): {e}", num(d)),
            )
        })?;
        edges.push(Edge { a, b, bounds });
    }
    let standoffs = match g.standoff {
        Some(r) => vec![r; n],
        None => {
            // Each agent's own initial distance, exactly: an agent that
            // starts on the target has none, and needs `standoff` given.
            let mut v = Vec::with_capacity(n);
            for (i, p) in positions.iter().enumerate() {
                let d = (p - center).norm();
                if d < 1e-9 * spacing {
                    return Err(err(
                        "standoff",
                        format!("agent A{} starts on the target, so it has no initial distance to take as its standoff; give standoff", i + 1),
                    ));
                }
                v.push(d);
            }
            v
        }
    };
    let ids = (0..n).map(|i| format!("A{}", i + 1)).collect();
    Ok((ids, positions, standoffs, edges))
}

/// About how many edges and triangles a generated formation of `n` agents
/// has, from its kind and `neighbours` = `k` alone.
fn size(kind: Kind, n: f64, k: f64) -> (f64, f64) {
    match kind {
        // Offsets 1..k: N k edges; a triangle per pair of offsets a + b <= k.
        Kind::Ring => (n * k.min(n), n * k.min(n) * (k.min(n) - 1.0) / 2.0),
        // Three edges and two triangles per agent inside the patch.
        Kind::Lattice => (3.0 * n, 2.0 * n),
        // About pi k^2 neighbours each; two of them are linked with
        // probability 1 - 3 sqrt(3) / (4 pi) in a random geometric graph,
        // and up to 1 as the link radius takes in the whole disc.
        Kind::Disc => {
            let degree = (std::f64::consts::PI * k * k).min(n - 1.0);
            let p = (1.0 - 3.0 * 3f64.sqrt() / (4.0 * std::f64::consts::PI)).max(degree / (n - 1.0).max(1.0));
            (n * degree / 2.0, n * degree * degree * p / 6.0)
        }
    }
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Ring => "ring",
            Kind::Lattice => "lattice",
            Kind::Disc => "disc",
        }
    }
}

#[derive(Clone, Copy)]
enum Bound {
    Fraction(f64),
    Margin(f64),
}
