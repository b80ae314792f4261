//! Formation geometry generators: ring, triangulated lattice and random
//! geometric graph in a disc. Each returns agent positions (m, about the
//! origin) and the index pairs to link; cost O(N + E).

use rand::{RngExt, SeedableRng};

use crate::Vec2;

/// Why a geometry cannot be generated: (parameter name, message).
pub type GenError = (String, String);

fn err(field: &str, msg: impl Into<String>) -> GenError {
    (field.to_string(), msg.into())
}

/// Positions and the pairs to link.
pub type Geometry = (Vec<Vec2>, Vec<(usize, usize)>);

/// N agents on a circle, agent i at angle 2π i / N, neighbours on the
/// circle `spacing` apart in a straight line (the chord: radius
/// `spacing / (2 sin(π/N))`), linked to agents i + 1, ..., i + k (mod N).
pub fn ring(n: usize, k: u64, spacing: f64) -> Result<Geometry, GenError> {
    if n < 3 {
        return Err(err("agents", format!("a ring needs at least 3 agents, got {n}")));
    }
    // k <= (n - 1) / 2 is 2k < n without forming 2k, which can wrap.
    let Some(k) = usize::try_from(k)
        .ok()
        .filter(|&k| (1..=(n - 1) / 2).contains(&k))
    else {
        return Err(err(
            "neighbours",
            format!(
                "must be in 1..={} for {n} agents (offsets 1..k must not meet around the ring)",
                (n - 1) / 2
            ),
        ));
    };
    let radius = ring_radius(n, spacing);
    let positions = (0..n)
        .map(|i| {
            let th = std::f64::consts::TAU * i as f64 / n as f64;
            Vec2::new(radius * th.cos(), radius * th.sin())
        })
        .collect();
    let mut pairs = Vec::with_capacity(n * k);
    for i in 0..n {
        for o in 1..=k {
            pairs.push((i, (i + o) % n));
        }
    }
    Ok((positions, pairs))
}

/// The radius (m) of a ring of `n` agents whose neighbours are `spacing`
/// (m) apart in a straight line: `spacing / (2 sin(π/n))`.
pub fn ring_radius(n: usize, spacing: f64) -> f64 {
    spacing / (2.0 * (std::f64::consts::PI / n as f64).sin())
}

/// A triangulated (hexagonal-packing) lattice of N agents with pitch
/// `spacing`, filled row by row in a near-square patch centred on the
/// origin; each agent links to its lattice neighbours.
pub fn lattice(n: usize, spacing: f64) -> Geometry {
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    let rows = n.div_ceil(cols);
    let h = spacing * 3.0_f64.sqrt() / 2.0;
    let x0 = -(cols as f64 - 1.0) * spacing / 2.0;
    let y0 = -(rows as f64 - 1.0) * h / 2.0;
    // A tiny offset keeps any agent off the target itself.
    let nudge = Vec2::new(0.25 * spacing, 0.0);
    let mut positions = Vec::with_capacity(n);
    for i in 0..n {
        let (r, c) = (i / cols, i % cols);
        let shift = if r % 2 == 1 { spacing / 2.0 } else { 0.0 };
        positions.push(Vec2::new(x0 + c as f64 * spacing + shift, y0 + r as f64 * h) + nudge);
    }
    let at = |r: usize, c: usize| -> Option<usize> {
        let i = r * cols + c;
        (c < cols && i < n).then_some(i)
    };
    let mut pairs = Vec::with_capacity(3 * n);
    for i in 0..n {
        let (r, c) = (i / cols, i % cols);
        if let Some(j) = at(r, c + 1) {
            pairs.push((i, j));
        }
        // Upward neighbours: in an even row, (r+1, c-1) and (r+1, c); in an
        // odd (shifted) row, (r+1, c) and (r+1, c+1).
        let ups: [Option<usize>; 2] = if r % 2 == 0 {
            [c.checked_sub(1).and_then(|cc| at(r + 1, cc)), at(r + 1, c)]
        } else {
            [at(r + 1, c), at(r + 1, c + 1)]
        };
        pairs.extend(ups.into_iter().flatten().map(|j| (i, j)));
    }
    (positions, pairs)
}

/// N points uniform in a disc of area N · spacing² (mean spacing `spacing`),
/// points closer than spacing / 4 to an earlier one are redrawn; pairs
/// closer than `k · spacing` are linked (a random geometric graph; `k` the
/// link radius in spacings, any real number ≥ 1), found with a uniform
/// grid in O(N + E).
pub fn disc(n: usize, k: f64, spacing: f64, seed: u64) -> Result<Geometry, GenError> {
    if !(k.is_finite() && k >= 1.0) {
        return Err(err(
            "neighbours",
            format!("must be a number >= 1 (link radius = neighbours * spacing), got {k}"),
        ));
    }
    // About pi k^2 neighbours per agent: keep the graph sparse.
    let degree = (std::f64::consts::PI * k.powi(2)).min(n.saturating_sub(1) as f64);
    if degree > 1000.0 || degree * n as f64 / 2.0 > 5e7 {
        return Err(err(
            "neighbours",
            format!(
                "{k} gives about {:.0} neighbours per agent and {:.2e} edges; keep neighbours <= 17 and \
                 the edges below 5e7",
                degree,
                degree * n as f64 / 2.0
            ),
        ));
    }
    let link = k * spacing;
    let radius = (n as f64 / std::f64::consts::PI).sqrt() * spacing;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let cell = link.max(spacing);
    let dim = ((2.0 * radius / cell).ceil() as usize + 1).max(1);
    if dim.saturating_mul(dim) > 400_000_000 {
        return Err(err("neighbours", "link radius too small for this many agents"));
    }
    let cell_of = |p: &Vec2| -> usize {
        let cx = (((p[0] + radius) / cell) as usize).min(dim - 1);
        let cy = (((p[1] + radius) / cell) as usize).min(dim - 1);
        cy * dim + cx
    };
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); dim * dim];
    let mut positions: Vec<Vec2> = Vec::with_capacity(n);
    let min_sep2 = (spacing / 4.0).powi(2);
    let mut tries = 0usize;
    while positions.len() < n {
        tries += 1;
        if tries > 100 * n + 1000 {
            return Err(err("spacing", "could not place the points (too dense)"));
        }
        let r = radius * rng.random::<f64>().sqrt();
        let th = std::f64::consts::TAU * rng.random::<f64>();
        let p = Vec2::new(r * th.cos() + 1e-3 * spacing, r * th.sin());
        let c = cell_of(&p);
        let (cx, cy) = ((c % dim) as isize, (c / dim) as isize);
        let mut ok = true;
        'scan: for dy in -1..=1isize {
            for dx in -1..=1isize {
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x >= dim as isize || y >= dim as isize {
                    continue;
                }
                for &j in &grid[y as usize * dim + x as usize] {
                    if (positions[j as usize] - p).norm_squared() < min_sep2 {
                        ok = false;
                        break 'scan;
                    }
                }
            }
        }
        if ok {
            grid[c].push(positions.len() as u32);
            positions.push(p);
        }
    }
    let mut pairs = Vec::new();
    let link2 = link * link;
    for (i, p) in positions.iter().enumerate() {
        let c = cell_of(p);
        let (cx, cy) = ((c % dim) as isize, (c / dim) as isize);
        for dy in -1..=1isize {
            for dx in -1..=1isize {
                let (x, y) = (cx + dx, cy + dy);
                if x < 0 || y < 0 || x >= dim as isize || y >= dim as isize {
                    continue;
                }
                for &j in &grid[y as usize * dim + x as usize] {
                    let j = j as usize;
                    if j > i && (positions[j] - p).norm_squared() < link2 {
                        pairs.push((i, j));
                    }
                }
            }
        }
    }
    Ok((positions, pairs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_links_each_agent_to_k_on_each_side_with_unit_spacing() {
        let (p, pairs) = ring(100, 2, 1.0).unwrap();
        assert_eq!(pairs.len(), 200);
        let d01 = (p[0] - p[1]).norm();
        assert!((d01 - 1.0).abs() < 1e-12, "{d01}");
        assert!(ring(4, 2, 1.0).is_err());
    }

    #[test]
    fn ring_spacing_is_the_straight_distance_between_neighbours_even_for_few_agents() {
        for n in [3, 5, 8] {
            let (p, _) = ring(n, 1, 2.0).unwrap();
            for i in 0..n {
                let d = (p[i] - p[(i + 1) % n]).norm();
                assert!((d - 2.0).abs() < 1e-12, "{n} agents: {d}");
            }
        }
    }

    #[test]
    fn ring_refuses_neighbour_counts_whose_double_wraps() {
        for k in [1u64 << 63, u64::MAX, (1u64 << 63) + 3, 3] {
            assert!(ring(5, k, 1.0).is_err(), "k = {k}");
        }
        assert_eq!(ring(5, 2, 1.0).unwrap().1.len(), 10);
    }

    #[test]
    fn lattice_interior_agents_have_six_neighbours() {
        let n = 100;
        let (_, pairs) = lattice(n, 1.0);
        let mut deg = vec![0; n];
        for (a, b) in &pairs {
            deg[*a] += 1;
            deg[*b] += 1;
        }
        assert_eq!(deg[55], 6);
        assert!(deg.iter().all(|&d| (2..=6).contains(&d)));
    }

    #[test]
    fn lattice_neighbours_are_one_pitch_apart() {
        let (p, pairs) = lattice(50, 2.0);
        for (a, b) in pairs {
            assert!(((p[a] - p[b]).norm() - 2.0).abs() < 1e-9);
        }
    }

    #[test]
    fn disc_graph_links_exactly_the_pairs_within_the_link_radius() {
        let (p, pairs) = disc(300, 2.0, 1.0, 5).unwrap();
        let mut brute = 0;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                if (p[i] - p[j]).norm() < 2.0 {
                    brute += 1;
                }
            }
        }
        assert_eq!(pairs.len(), brute);
        assert_eq!(disc(300, 2.0, 1.0, 5).unwrap().0, p, "same seed, same points");
    }
}
