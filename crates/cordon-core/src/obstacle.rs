//! Static circular obstacles, kept at a bounded distance by barrier terms.
//!
//! An obstacle is a disc the agents must keep out of, of radius `ρ` (its
//! own radius plus a clearance, m) about its centre `c_o`, felt within an
//! influence radius `ρ_i > ρ`. Each agent measures its own offset
//! `x = x_k − c_o` to every obstacle and adds to its command
//!
//! ```text
//! − K_o ∇V_o(x),    V_o(x) = (ρ_i² − s)² / (s − ρ²)  for ρ² < s = |x|² < ρ_i²,  0 beyond,
//! ∇V_o(x) = 2 x dV_o/ds,   dV_o/ds = −(ρ_i² − s)(s − 2ρ² + ρ_i²) / (s − ρ²)²
//! ```
//!
//! `V_o` and its gradient vanish at the influence radius, so an agent
//! farther away than `ρ_i` is not affected and the command is continuous
//! across it. The term is repulsive (along `x`) everywhere inside, and grows
//! without bound as the agent nears the keep-out disc.
//!
//! **Why it is safe.** Add `Σ_k Σ_o K_o V_o` to the Lyapunov function `W`
//! of Theorem 1 (with `K_o` in place of the 1 the other terms carry). With
//! exact measurements and no saturation, `u_k = v_T − ∂W/∂x_k` and
//! `dW/dt = −Σ_k |u_k − v_T|² + Σ_k Σ_o K_o ∇V_o · v_T`: the obstacles are
//! static while the target moves. Near a keep-out disc the first sum grows
//! as `|∇V_o|²` and the second only as `|∇V_o| |v_T|`, so `dW/dt < 0`
//! there and `W` stays bounded, which keeps every agent outside every disc.
//! Sampling and saturation weaken this as they weaken the edges' barriers;
//! the study in `docs/extensions.md` measures it.
//!
//! **Domain policy.** A measured distance inside the keep-out disc
//! (noise, sampling) is evaluated at `s = ρ² + ε (ρ_i² − ρ²)` with
//! `ε = `[`Obstacle::CLAMP`], along the measured direction: finite, and
//! still pushing out. A measured offset of exactly zero gives no direction
//! and contributes nothing.

use crate::geometry::Vector;

/// One obstacle as every agent knows it (m, 1/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// ρ (m), > 0: radius of the disc kept out of (the obstacle's own
    /// radius plus the clearance wanted).
    pub keep_out: f64,
    /// ρ_i (m), > ρ: beyond this distance from the centre the obstacle
    /// does not act.
    pub influence: f64,
    /// K_o (1/s), > 0.
    pub gain: f64,
}

/// What agent k measured about one obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObstacleObservation<'a, const D: usize> {
    /// Measured `x_k − c_o` (m): from the obstacle's centre to this agent.
    pub offset: Vector<D>,
    /// The obstacle.
    pub obstacle: &'a Obstacle,
}

/// An obstacle and where it is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObstacleSite<const D: usize> {
    /// Its centre (m).
    pub center: Vector<D>,
    /// What it is.
    pub obstacle: Obstacle,
}

impl Obstacle {
    /// ε: the clamp's fraction of `ρ_i² − ρ²` above `ρ²`.
    pub const CLAMP: f64 = 1e-6;

    /// `V_o` at `offset` (m²); `None` at or inside the keep-out disc.
    pub fn potential<const D: usize>(&self, offset: &Vector<D>) -> Option<f64> {
        let (s, a, b) = (
            offset.norm_squared(),
            self.influence * self.influence,
            self.keep_out * self.keep_out,
        );
        if s <= b {
            return None;
        }
        if s >= a {
            return Some(0.0);
        }
        Some((a - s) * (a - s) / (s - b))
    }

    /// `∇V_o` at `offset` (m) under the domain policy: finite for every input.
    #[inline]
    pub fn gradient<const D: usize>(&self, offset: &Vector<D>) -> Vector<D> {
        let (a, b) = (self.influence * self.influence, self.keep_out * self.keep_out);
        let s = offset.norm_squared();
        if s >= a || s.is_nan() {
            // Beyond the influence radius, or a NaN offset: nothing.
            return Vector::zeros();
        }
        let s = s.max(b + Self::CLAMP * (a - b));
        let ds = -(a - s) * (s - 2.0 * b + a) / ((s - b) * (s - b));
        offset * (2.0 * ds)
    }

    /// The command term `−K_o ∇V_o` (m/s).
    #[inline]
    pub fn push<const D: usize>(&self, offset: &Vector<D>) -> Vector<D> {
        self.gradient(offset) * (-self.gain)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;

    fn ob() -> Obstacle {
        Obstacle {
            keep_out: 1.0,
            influence: 3.0,
            gain: 0.01,
        }
    }

    #[test]
    fn gradient_matches_finite_differences_and_vanishes_at_the_influence_radius() {
        let o = ob();
        for x in [Vec2::new(1.2, 0.3), Vec2::new(-2.0, 1.5), Vec2::new(0.0, 2.9)] {
            let g = o.gradient(&x);
            let h = 1e-6;
            for i in 0..2 {
                let mut e = Vec2::zeros();
                e[i] = h;
                let fd = (o.potential(&(x + e)).unwrap() - o.potential(&(x - e)).unwrap()) / (2.0 * h);
                assert!(
                    (fd - g[i]).abs() < 1e-4 * (1.0 + fd.abs()),
                    "{x}: {fd} against {}",
                    g[i]
                );
            }
        }
        assert_eq!(o.gradient(&Vec2::new(3.0, 0.0)), Vec2::zeros());
        // It vanishes continuously: linearly in the distance to ρ_i.
        let (g1, g2) = (
            o.gradient(&Vec2::new(2.999, 0.0)).norm(),
            o.gradient(&Vec2::new(2.9999, 0.0)).norm(),
        );
        assert!(g1 < 0.01 && (g2 / g1 - 0.1).abs() < 0.01, "{g1} then {g2}");
        assert_eq!(o.potential(&Vec2::new(5.0, 0.0)), Some(0.0));
    }

    #[test]
    fn push_is_outward_grows_near_the_disc_and_stays_finite_inside_it() {
        let o = ob();
        let at = |d: f64| o.push(&Vec2::new(d, 0.0)).x;
        assert!(at(2.0) > 0.0);
        assert!(at(1.05) > 50.0 * at(2.0));
        assert!(at(0.5).is_finite() && at(0.5) > 0.0, "inside: clamped, outward");
        assert_eq!(o.push(&Vec2::zeros()), Vec2::zeros());
        assert_eq!(o.potential(&Vec2::new(0.9, 0.0)), None);
    }
}
