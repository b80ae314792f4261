//! The Lyapunov functions of the paper and their analytic gradients.
//!
//! Notation: for agent k, `x_kT = x_k - x_T`, `d_k = |x_kT|`; for an edge
//! (i, j), `x_ij = x_i - x_j`, `d_ij = |x_ij|`, desired distance `r`, bounds
//! `r_lo < r < r_hi`. Every function works with squared distances, so no
//! square root or unit vector is needed and `d = 0` is not a singularity.
//!
//! * Target tracking, eq. (target_lyapunov):
//!   `U_k = (d_k² - R_k²)² / 4`, gradient `∇_{x_kT} U_k = (d_k² - R_k²) x_kT`.
//! * Barrier, eq. (blf_ia): `V_ij = a² / (2 b)` with `a = d_ij² - r²`,
//!   `b = (r_hi² - d_ij²)(d_ij² - r_lo²)`, defined on `r_lo < d_ij < r_hi`
//!   only, where it is finite and tends to infinity at both bounds. Gradient,
//!   eq. (der_blf_ia): `∇_{x_ij} V_ij = a (2b - a (r_hi² - 2 d_ij² + r_lo²)) / b² · x_ij`.
//! * Quadratic: `Q_ij = (d_ij² - r²)² / 4`, gradient `(d_ij² - r²) x_ij`.
//! * Combined: `W = K_T U + K V` (BLF) or `W_Q = K_T U + K Q` (QLF).
//!
//! Because `V_ij` depends on `x_i - x_j` only, `∂W/∂x_k = K_T ∇U_k + K Σ_j
//! ∇_{x_kj} V_kj`, and the laws of [`crate::law`] are `u_k = v_T - ∂W/∂x_k`.

use crate::formation::{EdgeBounds, Formation};
use crate::geometry::Vector;

/// `U_k = (d_k² - R_k²)² / 4` (m⁴) for `to_target = x_k - x_T` (m) and standoff `R_k` (m).
#[inline]
pub fn target_potential<const D: usize>(to_target: &Vector<D>, standoff: f64) -> f64 {
    let e = to_target.norm_squared() - standoff * standoff;
    0.25 * e * e
}

/// `∇_{x_kT} U_k = (d_k² - R_k²) x_kT` (m³).
#[inline]
pub fn target_gradient<const D: usize>(to_target: &Vector<D>, standoff: f64) -> Vector<D> {
    to_target * (to_target.norm_squared() - standoff * standoff)
}

/// `V_ij = (d² - r²)² / (2 (r_hi² - d²)(d² - r_lo²))` (dimensionless) for
/// the squared distance `s = d²` (m²); `None` outside `r_lo < d < r_hi`.
#[inline]
pub fn barrier_potential_sq(s: f64, bounds: &EdgeBounds) -> Option<f64> {
    let (lo2, hi2, r2) = squares(bounds);
    let b = (hi2 - s) * (s - lo2);
    if !(s > lo2 && s < hi2 && b > 0.0) {
        return None;
    }
    let a = s - r2;
    Some(0.5 * a * a / b)
}

/// The scalar `g(s) = a (2b - a (r_hi² - 2s + r_lo²)) / b²` (1/m²) with
/// `∇_{x_ij} V_ij = g(d²) x_ij`; `None` outside the open domain.
#[inline]
pub fn barrier_gradient_scale_sq(s: f64, bounds: &EdgeBounds) -> Option<f64> {
    let (lo2, hi2, r2) = squares(bounds);
    let b = (hi2 - s) * (s - lo2);
    if !(s > lo2 && s < hi2 && b > 0.0) {
        return None;
    }
    Some(barrier_scale_unchecked(s, lo2, hi2, r2))
}

#[inline(always)]
pub(crate) fn barrier_scale_unchecked(s: f64, lo2: f64, hi2: f64, r2: f64) -> f64 {
    let b = (hi2 - s) * (s - lo2);
    let a = s - r2;
    let c = (-2.0f64).mul_add(s, hi2 + lo2);
    a * (-a).mul_add(c, 2.0 * b) / (b * b)
}

#[inline(always)]
pub(crate) fn squares(bounds: &EdgeBounds) -> (f64, f64, f64) {
    (
        bounds.lower * bounds.lower,
        bounds.upper * bounds.upper,
        bounds.desired * bounds.desired,
    )
}

/// `V_ij` for the offset `x_ij` (m); `None` outside the domain.
#[inline]
pub fn barrier_potential<const D: usize>(offset: &Vector<D>, bounds: &EdgeBounds) -> Option<f64> {
    barrier_potential_sq(offset.norm_squared(), bounds)
}

/// `∇_{x_ij} V_ij` (1/m); `None` outside the domain.
#[inline]
pub fn barrier_gradient<const D: usize>(offset: &Vector<D>, bounds: &EdgeBounds) -> Option<Vector<D>> {
    barrier_gradient_scale_sq(offset.norm_squared(), bounds).map(|g| offset * g)
}

/// `Q_ij = (d² - r²)² / 4` (m⁴).
#[inline]
pub fn quadratic_potential<const D: usize>(offset: &Vector<D>, bounds: &EdgeBounds) -> f64 {
    let a = offset.norm_squared() - bounds.desired * bounds.desired;
    0.25 * a * a
}

/// `∇_{x_ij} Q_ij = (d² - r²) x_ij` (m³).
#[inline]
pub fn quadratic_gradient<const D: usize>(offset: &Vector<D>, bounds: &EdgeBounds) -> Vector<D> {
    offset * (offset.norm_squared() - bounds.desired * bounds.desired)
}

/// Which formation term a Lyapunov function uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormationPotential {
    /// The barrier `V` of eq. (blf_ia).
    Barrier,
    /// The quadratic `Q` of the QLF comparison.
    Quadratic,
}

impl FormationPotential {
    /// The edge term for offset `x_ij`; `None` where it is undefined.
    #[inline]
    pub fn edge_value<const D: usize>(&self, offset: &Vector<D>, bounds: &EdgeBounds) -> Option<f64> {
        match self {
            FormationPotential::Barrier => barrier_potential(offset, bounds),
            FormationPotential::Quadratic => Some(quadratic_potential(offset, bounds)),
        }
    }

    /// The edge term's gradient with respect to `x_ij`; `None` where undefined.
    #[inline]
    pub fn edge_gradient<const D: usize>(
        &self,
        offset: &Vector<D>,
        bounds: &EdgeBounds,
    ) -> Option<Vector<D>> {
        match self {
            FormationPotential::Barrier => barrier_gradient(offset, bounds),
            FormationPotential::Quadratic => Some(quadratic_gradient(offset, bounds)),
        }
    }
}

/// `W = K_T U + K V` (or `K_T U + K Q`) over a whole formation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lyapunov {
    /// K_T (1/(m² s)), > 0.
    pub target_gain: f64,
    /// K (m²/s for the barrier, 1/(m² s) for the quadratic), > 0.
    pub formation_gain: f64,
    /// The formation term.
    pub potential: FormationPotential,
}

impl Lyapunov {
    /// W from true positions (m) and target position (m); `None` when a
    /// barrier term is undefined (an edge on or outside its bounds).
    pub fn value<const D: usize>(
        &self,
        formation: &Formation,
        positions: &[Vector<D>],
        target: &Vector<D>,
    ) -> Option<f64> {
        let mut u = 0.0;
        for (x, &r) in positions.iter().zip(formation.standoffs()) {
            u += target_potential(&(x - target), r);
        }
        let mut v = 0.0;
        for e in formation.edges() {
            v += self
                .potential
                .edge_value(&(positions[e.a] - positions[e.b]), &e.bounds)?;
        }
        Some(self.target_gain * u + self.formation_gain * v)
    }

    /// `∂W/∂x_k` for every agent, written into `out` (N entries); `None`
    /// when a barrier term is undefined.
    pub fn gradient<const D: usize>(
        &self,
        formation: &Formation,
        positions: &[Vector<D>],
        target: &Vector<D>,
        out: &mut [Vector<D>],
    ) -> Option<()> {
        for (k, (x, &r)) in positions.iter().zip(formation.standoffs()).enumerate() {
            out[k] = target_gradient(&(x - target), r) * self.target_gain;
        }
        for e in formation.edges() {
            let g = self
                .potential
                .edge_gradient(&(positions[e.a] - positions[e.b]), &e.bounds)?
                * self.formation_gain;
            out[e.a] += g;
            out[e.b] -= g;
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::Edge;
    use crate::Vec2;

    fn fd_grad(f: impl Fn(&Vec2) -> f64, x: &Vec2) -> Vec2 {
        let h = 1e-6;
        let mut g = Vec2::zeros();
        for i in 0..2 {
            let mut p = *x;
            let mut m = *x;
            p[i] += h;
            m[i] -= h;
            g[i] = (f(&p) - f(&m)) / (2.0 * h);
        }
        g
    }

    fn close(a: &Vec2, b: &Vec2, rel: f64) -> bool {
        (a - b).norm() <= rel * (1.0 + b.norm())
    }

    #[test]
    fn target_gradient_matches_finite_differences() {
        for x in [Vec2::new(0.3, -1.7), Vec2::new(3.0, 4.0), Vec2::new(-0.01, 0.02)] {
            let g = target_gradient(&x, 2.0);
            let fd = fd_grad(|y| target_potential(y, 2.0), &x);
            assert!(close(&g, &fd, 1e-6), "{g} vs {fd}");
        }
    }

    #[test]
    fn barrier_gradient_matches_finite_differences_inside_domain() {
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        for (d, th) in [(1.81, 0.3), (1.95, 2.0), (2.0, -1.0), (2.15, 0.7), (2.199, 4.0)] {
            let x = Vec2::new(d * f64::cos(th), d * f64::sin(th));
            let g = barrier_gradient(&x, &b).unwrap();
            let fd = fd_grad(|y| barrier_potential(y, &b).unwrap(), &x);
            assert!(close(&g, &fd, 1e-5), "d = {d}: {g} vs {fd}");
        }
    }

    #[test]
    fn barrier_is_zero_at_desired_and_undefined_outside() {
        let b = EdgeBounds::new(2.0, 1.8, 2.3).unwrap();
        assert_eq!(barrier_potential(&Vec2::new(2.0, 0.0), &b), Some(0.0));
        assert!(barrier_potential(&Vec2::new(1.8, 0.0), &b).is_none());
        assert!(barrier_potential(&Vec2::new(2.3, 0.0), &b).is_none());
        assert!(barrier_potential(&Vec2::new(0.0, 0.0), &b).is_none());
        assert!(barrier_gradient(&Vec2::new(2.5, 0.0), &b).is_none());
        // It grows without bound towards either bound.
        let near_lo = barrier_potential(&Vec2::new(1.8 + 1e-9, 0.0), &b).unwrap();
        let near_hi = barrier_potential(&Vec2::new(2.3 - 1e-9, 0.0), &b).unwrap();
        assert!(near_lo > 1e6 && near_hi > 1e6);
    }

    #[test]
    fn quadratic_gradient_matches_finite_differences() {
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        for x in [Vec2::new(0.5, 0.1), Vec2::new(3.0, -2.0)] {
            let fd = fd_grad(|y| quadratic_potential(y, &b), &x);
            assert!(close(&quadratic_gradient(&x, &b), &fd, 1e-6));
        }
    }

    #[test]
    fn whole_formation_gradient_matches_finite_differences_of_w() {
        let s3 = 3.0_f64.sqrt();
        let f = Formation::new(
            vec![2.0, 2.5, 2.0],
            vec![
                Edge {
                    a: 0,
                    b: 1,
                    bounds: EdgeBounds::new(2.0, 1.8, 2.2).unwrap(),
                },
                Edge {
                    a: 1,
                    b: 2,
                    bounds: EdgeBounds::new(2.0 * s3, 3.2, 3.6).unwrap(),
                },
                Edge {
                    a: 2,
                    b: 0,
                    bounds: EdgeBounds::new(4.0, 3.8, 4.2).unwrap(),
                },
            ],
        )
        .unwrap();
        let x = [
            Vec2::new(0.05, -0.02),
            Vec2::new(1.0, s3 + 0.03),
            Vec2::new(3.97, 0.01),
        ];
        let t = Vec2::new(6.0, 4.0);
        for potential in [FormationPotential::Barrier, FormationPotential::Quadratic] {
            let w = Lyapunov {
                target_gain: 0.03,
                formation_gain: 0.01,
                potential,
            };
            let mut g = [Vec2::zeros(); 3];
            w.gradient(&f, &x, &t, &mut g).unwrap();
            for k in 0..3 {
                let fd = fd_grad(
                    |y| {
                        let mut p = x;
                        p[k] = *y;
                        w.value(&f, &p, &t).unwrap()
                    },
                    &x[k],
                );
                assert!(
                    close(&g[k], &fd, 1e-6),
                    "{potential:?} agent {k}: {} vs {}",
                    g[k],
                    fd
                );
            }
        }
    }
}
