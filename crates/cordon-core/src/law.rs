//! Control laws: one agent's command from that agent's local observation.
//!
//! A [`Law`] sees only an [`Observation`]: the agent's measured position
//! relative to the target, its estimate of the target velocity, its own
//! standoff radius, and its measured position relative to each graph
//! neighbour with that edge's bounds. It never sees global state, so the
//! same code runs in the simulator and on board a vehicle fed by its sensors.
//!
//! The laws return the *unsaturated* command; the agent model saturates it
//! (eq. (sat_control), [`crate::dynamics`]).

use crate::formation::EdgeBounds;
use crate::geometry::Vector;
use crate::lyapunov::{
    barrier_scale_unchecked, quadratic_gradient, squares, target_gradient, FormationPotential, Lyapunov,
};
use crate::obstacle::ObstacleObservation;

/// What agent k measured about one neighbour j.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourObservation<const D: usize> {
    /// Measured `x_k - x_j` (m): from the neighbour to this agent.
    pub offset: Vector<D>,
    /// The edge's desired distance and bounds (m), from the agent's
    /// configuration.
    pub bounds: EdgeBounds,
}

/// Everything agent k knows when it decides.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a, const D: usize> {
    /// Measured `x_kT = x_k - x_T` (m): from the target to this agent.
    pub to_target: Vector<D>,
    /// Estimated target velocity v_T (m/s).
    pub target_velocity: Vector<D>,
    /// This agent's standoff radius R_k (m).
    pub standoff: f64,
    /// One entry per graph neighbour.
    pub neighbours: &'a [NeighbourObservation<D>],
    /// One entry per static obstacle ([`crate::obstacle`]); empty without.
    pub obstacles: &'a [ObstacleObservation<'a, D>],
}

/// A decentralised control law.
pub trait Law<const D: usize>: Sync + Send {
    /// The unsaturated velocity command u_k (m/s) for this observation.
    fn command(&self, obs: &Observation<'_, D>) -> Vector<D>;

    /// The Lyapunov function `W` this law descends, if it has one (used by
    /// metrics, never by the law itself).
    fn lyapunov(&self) -> Option<Lyapunov>;

    /// A short name ("blf", "qlf").
    fn name(&self) -> &'static str;

    /// The law's [`Pairwise`] form, if it has one. A law that returns `Some`
    /// promises that [`Law::command`] computes exactly
    /// `combine(Σ_j φ(offset_j))` as [`Pairwise`] describes, summing the
    /// neighbours in the order given, so that the simulator may evaluate
    /// each edge's term once when measurements are exact.
    fn pairwise(&self) -> Option<Pairwise> {
        None
    }
}

/// `u_k = v_T - K_T ∇U_k - K Σ_j edge(n_j)`: the gradient descent both laws
/// share, with the formation term's gradient per neighbour from `edge`.
#[inline(always)]
fn descend<const D: usize>(
    obs: &Observation<'_, D>,
    target_gain: f64,
    formation_gain: f64,
    edge: impl Fn(&NeighbourObservation<D>) -> Vector<D>,
) -> Vector<D> {
    let mut f = Vector::<D>::zeros();
    for n in obs.neighbours {
        f += edge(n);
    }
    let u = combine(
        &obs.to_target,
        obs.standoff,
        &obs.target_velocity,
        &f,
        target_gain,
        formation_gain,
    );
    with_obstacles(u, obs)
}

/// `u` plus every obstacle's push `−K_o ∇V_o` ([`crate::obstacle`]); `u`
/// itself, bit for bit, without obstacles.
#[inline(always)]
pub(crate) fn with_obstacles<const D: usize>(mut u: Vector<D>, obs: &Observation<'_, D>) -> Vector<D> {
    for o in obs.obstacles {
        u += o.obstacle.push(&o.offset);
    }
    u
}

/// `v_T - (K_T (|x_kT|² - R_k²) x_kT + K f)` for the summed formation term
/// `f = Σ_j φ(x_kj)`: the last step of every pairwise law, shared with the
/// simulator's edge-once path so that both give the same bits.
#[inline(always)]
pub(crate) fn combine<const D: usize>(
    to_target: &Vector<D>,
    standoff: f64,
    target_velocity: &Vector<D>,
    f: &Vector<D>,
    target_gain: f64,
    formation_gain: f64,
) -> Vector<D> {
    let g = target_gradient(to_target, standoff) * target_gain + f * formation_gain;
    target_velocity - g
}

/// The common form of the BLF and QLF laws:
///
/// ```text
/// u_k = v_T - K_T (|x_kT|² - R_k²) x_kT - K Σ_j φ(x_kj),   φ(x) = g(|x|²) x
/// ```
///
/// with the scalar `g` of [`EdgeTerm`]. `φ` is odd, `φ(-x) = -φ(x)`, and
/// exactly so in floating point (`|-x|² = |x|²` bit for bit, and negation
/// is exact). With exact measurements the two ends of an edge therefore see
/// opposite terms, and a simulator may evaluate each edge once and hand the
/// term to both ends with the same bits as each agent evaluating its own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pairwise {
    /// K_T (1/(m² s)).
    pub target_gain: f64,
    /// K (m²/s for the BLF, 1/(m² s) for the QLF).
    pub formation_gain: f64,
    /// The edge term φ.
    pub term: EdgeTerm,
}

/// The scalar `g(s)` of an edge term `φ(x) = g(|x|²) x`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EdgeTerm {
    /// The BLF gradient under the domain policy of [`Blf`], with its clamp fraction.
    Barrier {
        /// ε / min(r² - r_lo², r_hi² - r²).
        clamp: f64,
    },
    /// The QLF gradient `g(s) = s - r²`.
    Quadratic,
}

/// An edge's squared bounds and clamp window, computed once per distinct
/// bounds (m²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeConstants {
    /// r_lo².
    pub lo2: f64,
    /// r_hi².
    pub hi2: f64,
    /// r².
    pub r2: f64,
    /// Lower end of the clamp window, r_lo² + ε (barrier only).
    pub s_min: f64,
    /// Upper end of the clamp window, r_hi² - ε (barrier only).
    pub s_max: f64,
}

impl EdgeTerm {
    /// The constants `g` needs for an edge with these bounds.
    #[inline(always)]
    pub fn constants(&self, bounds: &EdgeBounds) -> EdgeConstants {
        self.constants_of_squares(squares(bounds))
    }

    /// [`Self::constants`] from the squared bounds `(r_lo², r_hi², r²)`
    /// (m²): the same bits.
    #[inline(always)]
    pub fn constants_of_squares(&self, (lo2, hi2, r2): (f64, f64, f64)) -> EdgeConstants {
        let eps = match *self {
            // ε is a fraction of the smaller margin in squared distance, so
            // the window always contains r² and the term's sign is never
            // flipped.
            EdgeTerm::Barrier { clamp } => clamp * (r2 - lo2).min(hi2 - r2),
            EdgeTerm::Quadratic => 0.0,
        };
        EdgeConstants {
            lo2,
            hi2,
            r2,
            s_min: lo2 + eps,
            s_max: hi2 - eps,
        }
    }

    /// `g(s)` (1/m² for the barrier, m² for the quadratic) at the squared
    /// distance `s` (m²); finite for every finite `s`.
    #[inline(always)]
    pub fn scale(&self, s: f64, c: &EdgeConstants) -> f64 {
        match *self {
            EdgeTerm::Barrier { .. } => barrier_scale_clamped(s, c),
            EdgeTerm::Quadratic => s - c.r2,
        }
    }
}

/// The barrier's `g(s)` at `s` clamped into `[s_min, s_max]`.
#[inline(always)]
pub(crate) fn barrier_scale_clamped(s: f64, c: &EdgeConstants) -> f64 {
    // Inside the clamp (the usual case) the branch is predicted and keeps
    // the min/max off the dependency chain. A NaN `s` clamps to `s_min`.
    let s = if s > c.s_min && s < c.s_max {
        s
    } else {
        s.max(c.s_min).min(c.s_max)
    };
    barrier_scale_unchecked(s, c.lo2, c.hi2, c.r2)
}

/// The barrier Lyapunov function law, eq. (blf_control):
///
/// ```text
/// u_k = v_T - K_T (d_k² - R_k²) x_kT
///           - K Σ_j a (2b - a (r_hi² - 2 d_kj² + r_lo²)) / b² · x_kj
/// a = d_kj² - r_kj²,  b = (r_hi² - d_kj²)(d_kj² - r_lo²)
/// ```
///
/// (the paper writes `d x̂` for `x`; the two are equal). With exact
/// measurements and no saturation this is `u_k = v_T - ∂W/∂x_k` and gives
/// `dW/dt = -Σ_k |u_k - v_T|²` (Theorem 1).
///
/// **Domain.** The barrier term is defined for `r_lo < d_kj < r_hi`. A
/// *measured* distance can fall outside (noise, sampling, saturation). The
/// law evaluates the term at the squared distance clamped into
/// `[r_lo² + ε, r_hi² - ε]`, with `ε = clamp · min(r² - r_lo², r_hi² - r²)`,
/// along the measured direction. Outside the domain the result is finite,
/// never NaN, and keeps the sign that pushes back into the domain:
/// repulsive (away from the neighbour) at or below the lower bound,
/// attractive at or above the upper bound. Inside the domain the clamp only
/// acts in the thin band within ε of a bound, where it caps the barrier's
/// force at its value at the band's edge (already far above what saturation
/// lets through). Because ε is a fraction of the smaller margin, `r²` always
/// lies inside the window and the clamp never flips the term's sign. A
/// measured offset of exactly zero gives no direction and contributes
/// nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blf {
    /// K_T (1/(m² s)), > 0.
    pub target_gain: f64,
    /// K (m²/s), > 0.
    pub formation_gain: f64,
    /// Fraction ε / min(r² - r_lo², r_hi² - r²) of the clamp at the bounds,
    /// in [1e-9, 0.5), or [`Blf::EXACT_CLAMP`].
    pub clamp: f64,
}

impl Blf {
    /// Default clamp fraction of the domain policy.
    pub const DEFAULT_CLAMP: f64 = 1e-3;

    /// The clamp of the exact barrier: a band of 10⁻¹² of the smaller
    /// margin (in squared distance), as close to a bound as double precision
    /// resolves, so that inside the domain the term is the paper's
    /// gradient and only a distance at or past a bound is clamped (the
    /// force there is finite). Continuous-time runs use it: their true
    /// state never reaches a bound (Theorem 1), and a capped force would
    /// let the solver's trial steps through it.
    pub const EXACT_CLAMP: f64 = 1e-12;

    /// The command magnitude (m/s) that the barrier term alone gives an
    /// agent whose neighbour is at the edge of the clamp's band by the
    /// nearer bound: what the clamp caps the barrier's push at. A clamp
    /// whose cap is below u_max can weaken the barrier; see
    /// `Blf::largest_clamp_keeping`.
    pub fn band_command(&self, bounds: &EdgeBounds) -> f64 {
        let c = EdgeTerm::Barrier { clamp: self.clamp }.constants(bounds);
        [c.s_min, c.s_max]
            .iter()
            .map(|&s| self.formation_gain * barrier_scale_clamped(s, &c).abs() * s.sqrt())
            .fold(f64::INFINITY, f64::min)
    }

    /// The largest clamp fraction in [1e-9, `self.clamp`] whose band
    /// command ([`Blf::band_command`]) on `bounds` is at least `u_max`
    /// (m/s), if one is; found by bisection on the logarithm.
    pub fn largest_clamp_keeping(&self, bounds: &EdgeBounds, u_max: f64) -> Option<f64> {
        let at = |clamp: f64| Blf { clamp, ..*self }.band_command(bounds);
        if at(self.clamp) >= u_max {
            return Some(self.clamp);
        }
        let (mut lo, mut hi) = (1e-9f64.ln(), self.clamp.ln());
        if at(lo.exp()) < u_max {
            return None;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if at(mid.exp()) >= u_max {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(lo.exp())
    }

    /// A BLF law with the default clamp.
    ///
    /// One agent's command from its own observation: 1 m outside its 2 m
    /// standoff, with a neighbour 0.1 m short of the 2 m desired distance,
    /// the target term pulls it in and the barrier pushes it away from the
    /// neighbour.
    ///
    /// ```
    /// use cordon_core::formation::EdgeBounds;
    /// use cordon_core::law::{Blf, Law, NeighbourObservation, Observation};
    /// use cordon_core::Vec2;
    ///
    /// let bounds = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
    /// let neighbours = [NeighbourObservation { offset: Vec2::new(0.0, 1.9), bounds }];
    /// let obs = Observation {
    ///     to_target: Vec2::new(3.0, 0.0), // from the target to this agent (m)
    ///     target_velocity: Vec2::zeros(),
    ///     standoff: 2.0,
    ///     neighbours: &neighbours,
    ///     obstacles: &[],
    /// };
    /// let u = Blf::new(0.03, 0.01).command(&obs);
    /// assert!(u.x < 0.0, "toward the standoff circle");
    /// assert!(u.y > 0.0, "away from the too-close neighbour");
    /// ```
    pub fn new(target_gain: f64, formation_gain: f64) -> Self {
        Self {
            target_gain,
            formation_gain,
            clamp: Self::DEFAULT_CLAMP,
        }
    }

    /// `∇_{x_kj} V_kj` under the domain policy: finite for every input.
    #[inline]
    pub fn edge_gradient<const D: usize>(&self, offset: &Vector<D>, bounds: &EdgeBounds) -> Vector<D> {
        let term = EdgeTerm::Barrier { clamp: self.clamp };
        offset * barrier_scale_clamped(offset.norm_squared(), &term.constants(bounds))
    }
}

impl<const D: usize> Law<D> for Blf {
    #[inline]
    fn command(&self, obs: &Observation<'_, D>) -> Vector<D> {
        descend(obs, self.target_gain, self.formation_gain, |n| {
            self.edge_gradient(&n.offset, &n.bounds)
        })
    }

    fn lyapunov(&self) -> Option<Lyapunov> {
        Some(Lyapunov {
            target_gain: self.target_gain,
            formation_gain: self.formation_gain,
            potential: FormationPotential::Barrier,
        })
    }

    fn name(&self) -> &'static str {
        "blf"
    }

    fn pairwise(&self) -> Option<Pairwise> {
        Some(Pairwise {
            target_gain: self.target_gain,
            formation_gain: self.formation_gain,
            term: EdgeTerm::Barrier { clamp: self.clamp },
        })
    }
}

/// The quadratic Lyapunov function law, eq. (qlf_control):
///
/// ```text
/// u_k = v_T - K_T (d_k² - R_k²) x_kT - K Σ_j (d_kj² - r_kj²) x_kj
/// ```
///
/// Defined everywhere; the bounds play no part, so agents may swap places
/// and collide.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Qlf {
    /// K_T (1/(m² s)), > 0.
    pub target_gain: f64,
    /// K (1/(m² s)), > 0.
    pub formation_gain: f64,
}

impl<const D: usize> Law<D> for Qlf {
    #[inline]
    fn command(&self, obs: &Observation<'_, D>) -> Vector<D> {
        descend(obs, self.target_gain, self.formation_gain, |n| {
            quadratic_gradient(&n.offset, &n.bounds)
        })
    }

    fn lyapunov(&self) -> Option<Lyapunov> {
        Some(Lyapunov {
            target_gain: self.target_gain,
            formation_gain: self.formation_gain,
            potential: FormationPotential::Quadratic,
        })
    }

    fn name(&self) -> &'static str {
        "qlf"
    }

    fn pairwise(&self) -> Option<Pairwise> {
        Some(Pairwise {
            target_gain: self.target_gain,
            formation_gain: self.formation_gain,
            term: EdgeTerm::Quadratic,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lyapunov::barrier_gradient;
    use crate::Vec2;
    use proptest::prelude::*;

    fn bounds() -> EdgeBounds {
        EdgeBounds::new(2.0, 1.8, 2.2).unwrap()
    }

    #[test]
    fn blf_edge_term_equals_exact_gradient_inside_the_clamp() {
        let law = Blf::new(0.03, 0.01);
        let x = Vec2::new(1.9, 0.3);
        let exact = barrier_gradient(&x, &bounds()).unwrap();
        assert_eq!(law.edge_gradient(&x, &bounds()), exact);
    }

    #[test]
    fn blf_at_agent_on_standoff_with_desired_neighbour_commands_target_velocity() {
        let law = Blf::new(0.03, 0.01);
        let b = bounds();
        let nb = [NeighbourObservation {
            offset: Vec2::new(0.0, 2.0),
            bounds: b,
        }];
        let obs = Observation {
            to_target: Vec2::new(2.0, 0.0),
            target_velocity: Vec2::new(0.2, 0.2),
            standoff: 2.0,
            neighbours: &nb,
            obstacles: &[],
        };
        let u = Law::<2>::command(&law, &obs);
        assert!((u - Vec2::new(0.2, 0.2)).norm() < 1e-12);
    }

    proptest! {
        /// Domain policy: whatever distance is measured, the barrier term is
        /// finite and points back into the domain.
        #[test]
        fn blf_measured_distance_outside_bounds_gives_finite_restoring_command(
            d in 0.0f64..10.0, th in -3.2f64..3.2
        ) {
            let law = Blf::new(0.03, 0.01);
            let b = bounds();
            let x = Vec2::new(d * th.cos(), d * th.sin());
            let g = law.edge_gradient(&x, &b);
            prop_assert!(g[0].is_finite() && g[1].is_finite());
            // The command contribution is -K g; its radial part (along x) is
            // positive (push away) below r, negative (pull in) above r.
            let radial = -(g.dot(&x));
            if d > 0.0 && d <= b.lower {
                prop_assert!(radial > 0.0, "d = {d}: radial = {radial}");
            }
            if d >= b.upper {
                prop_assert!(radial < 0.0, "d = {d}: radial = {radial}");
            }
            if d == 0.0 {
                prop_assert_eq!(g, Vec2::zeros());
            }
        }
    }

    #[test]
    fn blf_clamp_never_flips_the_sign_when_desired_hugs_a_bound() {
        // r just above r_lo: a clamp relative to the whole window would put
        // r² outside it and make the term attractive at the desired distance.
        let law = Blf::new(0.03, 0.01);
        let b = EdgeBounds::new(1.0001, 1.0, 10.0).unwrap();
        for d in [0.9, 1.0, 1.00001, 1.00005] {
            let x = Vec2::new(d, 0.0);
            assert!(-(law.edge_gradient(&x, &b).dot(&x)) > 0.0, "d = {d} must repel");
        }
        let x = Vec2::new(1.0001, 0.0);
        assert!(law.edge_gradient(&x, &b).norm() < 1e-9);
    }

    #[test]
    fn blf_beyond_bound_is_as_strong_as_just_inside_it() {
        let law = Blf::new(0.03, 0.01);
        let b = bounds();
        let far = law.edge_gradient(&Vec2::new(3.0, 0.0), &b).norm() / 3.0;
        let near = law.edge_gradient(&Vec2::new(2.19, 0.0), &b).norm() / 2.19;
        assert!(far > near, "clamped scale {far} should exceed {near}");
        assert!(far.is_finite());
    }
}
