//! The sampled-data safe mode: a filter on any law's command that keeps
//! every edge inside its bounds, and every agent out of every obstacle's
//! keep-out disc, between samples, under saturation and bounded
//! measurement error.
//!
//! # Why the plain law can leave its bounds
//!
//! Theorem 1 holds for the continuous-time, noise-free closed loop. A
//! sampled controller holds its command for a period `T`; near a bound the
//! barrier's push is saturated at `u_max`, and a distance measured with
//! error `e` puts the barrier's wall at the wrong place. Within one period
//! two agents can close by up to `2 u_max T` (6 cm at the paper's 3 m/s and
//! 100 Hz), which is more than the few millimetres the paper's noisy
//! circular run keeps from its lower bound.
//!
//! # The filter
//!
//! [`Safe`] wraps a law. Agent k computes the law's command `u⁰`, saturates
//! it to `u_max`, then returns the command `u` closest to `u⁰` (Euclidean)
//! inside `|u| ≤ u_max` and, for every neighbour j, inside an interval on
//! its *opening speed relative to the target* `n̂·(u - v̂_T)`, with
//! `n̂ = x̂_kj / d̂` the measured unit vector from j to k, `d̂ = |x̂_kj|` the
//! measured distance and `v̂_T` the agent's own target-velocity estimate:
//!
//! ```text
//! l_kj ≤ n̂·(u - v̂_T) ≤ h_kj
//! l_kj = -a + ρ,      a = max(0, κ (d̂ - m_d - r_lo) / (2T))
//! h_kj = max(-β, b) - ρ,
//!        b = (κ (r_hi² - (d̂ + m_d)²) - 4 T² V²) / (4 T (d̂ + m_d)),   β = T V² / r_lo
//! V = u_max + e_v,    ρ = e_v + m_v + 2 sin(m_b / 2) (u_max + |v̂_T|)
//! ```
//!
//! where `m_d` (m) bounds the distance error, `m_b` (rad) the bearing
//! error, `m_v` (m/s) the target-velocity error along any direction and
//! `e_v` (m/s) the velocity loop's tracking error ([`Margins`]);
//! `κ` ([`GAP_FRACTION`] = 1/2) is the fraction of the gap to a bound that
//! one period may close. Measuring the opening speed against the target's
//! velocity lets a formation translate with its target while an edge sits
//! at its margin: both ends move with the target, and only their motion
//! relative to it is limited.
//!
//! An agent that measures obstacles ([`crate::obstacle`]) also keeps out
//! of each one's keep-out disc of radius `ρ_o`: with `ô` the measured unit
//! vector from the obstacle's centre to the agent and `d̂_o` the measured
//! distance, its approach speed is limited as a lower bound is, but with
//! one mover and in the ground frame (the obstacle is static):
//!
//! ```text
//! ô·u ≥ -a_o + ρ_b,   a_o = max(0, κ (d̂_o - m_d - ρ_o) / T),   ρ_b = e_v + 2 sin(m_b / 2) u_max
//! ```
//!
//! Each agent decides from its own observation only: nothing is exchanged.
//! The problem is a two-dimensional quadratic programme with at most
//! `2 n_k + n_o` half-planes and a disc; its optimum is `u⁰`, or the projection
//! of `u⁰` onto one constraint's boundary, or a crossing of two
//! boundaries, and [`Safe`] finds it exactly by trying those candidates
//! (only when `u⁰` itself breaks a constraint, so an inactive filter costs
//! one pass over the neighbours). If an edge's interval is empty (its
//! bounds narrower than the margins allow) the side of the bound nearer to
//! `d̂` is kept. If no command meets every constraint at once (two
//! neighbours demanding opposite motions), the filter returns the candidate
//! with the smallest largest violation.
//!
//! # Why it keeps the bounds
//!
//! Assume (i) every agent runs the filter with the same `T`, `u_max` and
//! margins, sampling at the same instants; (ii) each measured distance is
//! within `m_d` of the truth, each measured bearing within `m_b` and each
//! target-velocity estimate within `m_v` along every direction;
//! (iii) over each period every agent's true velocity `v` stays within
//! `e_v` of its command (`e_v = 0` for the paper's single integrator: the
//! command is the velocity); (iv) the edge starts inside its bounds; and
//! (v) `4 T² V² < κ (r_lo² + r_hi²)`: two agents move less in a period
//! than the size of their bounds (6 cm against 2 m in the paper); and
//! (vi) `|v_T| + m_v + ρ + β ≤ u_max`: each agent can follow its estimate
//! of the target and still close an edge at its margin at `ρ + β` relative
//! to it (`u = v̂_T - (ρ + β) n̂` meets its interval and the speed limit).
//! Where (vi) fails an agent may not be able to meet its interval at all;
//! the filter then returns its least-violating command and the guarantee
//! is lost (a target at 2.14 m/s with `m_v` = 0.5 m/s and `u_max` = 3 m/s
//! takes an edge at its margin past its upper bound, tested).
//! Let `d₀` be the true distance at a sample, `n` the true unit vector and
//! `w = v_k - v_j = (v_k - v_T) - (v_j - v_T)`. By (ii) and (iii) each
//! agent's true opening speed relative to the target, `n·(v - v_T)`, lies
//! within `ρ` of the `n̂·(u - v̂_T)` it constrained (the direction's error
//! moves it by at most `2 sin(m_b/2) |u - v̂_T|`), so over the period
//! `n·w ≥ -(a_k + a_j)` and `n·w ≤ max(-β, b_k) + max(-β, b_j)`.
//!
//! * *Lower bound.* `d(t) ≥ n·x(t) = d₀ + ∫ n·w ≥ d₀ - (a_k + a_j) t`, and
//!   `a ≤ κ (d₀ - r_lo)/(2T)` because `d̂ - m_d ≤ d₀`; so
//!   `d(t) - r_lo ≥ (1 - κ)(d₀ - r_lo) > 0` on the whole period (when an
//!   agent's `a` is clipped at 0, it does not close at all). With the
//!   clipping at 0, moving with the estimated target velocity meets every
//!   lower constraint when `ρ = 0`.
//! * *Obstacles.* With `o` the true unit vector from the centre and `d₀`
//!   the true distance, `d(t) ≥ o·(x(t) - c_o) = d₀ + ∫ o·v`, and
//!   `o·v ≥ ô·u - 2 sin(m_b/2) |u| - e_v ≥ -a_o` by (ii) and (iii); as
//!   `d̂_o - m_d ≤ d₀`, `d(t) - ρ_o ≥ (1 - κ)(d₀ - ρ_o) > 0` on the whole
//!   period. (An obstacle and an edge can demand opposite motions; the
//!   filter then returns its least-violating command, as for two edges.)
//! * *Upper bound.* `d(t)² = d₀² + 2 d₀ ∫ n·w + |∫ w|²` with `|w| ≤ 2V`,
//!   a convex function of `t`, so its largest value on the period is at an
//!   end. By (v) `b` is decreasing in the distance, so
//!   `b(d̂ + m_d) ≤ b(d₀)`, and with both agents at `b(d₀)` the worst case
//!   gives `d(T)² ≤ d₀² + κ (r_hi² - d₀²) < r_hi²`. Where `b < -β` the
//!   agent must close at `β` at least; two agents doing so gain at most `4T²V²` from the
//!   sideways motion and lose `4 d₀ T β ≥ 4T²V²` (as `d₀ ≥ r_lo`), so the
//!   distance does not grow. One agent clipped and one not gives
//!   `d(T)² ≤ d₀² + κ (r_hi² - d₀²)/2 < r_hi²`.
//!
//! By induction on the samples every edge stays inside `(r_lo, r_hi)` for
//! all time, and every agent that starts outside an obstacle's keep-out
//! disc stays outside it. The margins come from the noise: with Gaussian errors of
//! standard deviation σ, `m_d = z σ_d`, `m_b = z σ_b` and `m_v = z σ_v`
//! (a per-component σ_v is the same σ_v along any direction), and (ii) holds
//! for each measurement with probability `1 - 2Φ(-z)`. A violation needs
//! more than that: near the lower bound the allowed closing is set by both
//! agents' draws together, and the distance settles about `z σ_d` inside
//! the bound, so it takes an error beyond roughly `z σ_d √2` to cross.
//!
//! # With a vehicle
//!
//! A multirotor's velocity loop does not reach its setpoint at once:
//! assumption (iii) asks for a bound `e_v` on the difference between the
//! vehicle's velocity and the setpoint over the period after each sample.
//! With PX4's velocity loop at its defaults and a 60 Hz law the difference
//! is of the order of the setpoint's change per period times the loop's
//! lag; `e_v` must be set from the airframe's step response
//! (`cordon vehicle step`). The filter then tightens every interval by
//! `e_v` and counts the vehicles' speed as `u_max + e_v`.

use crate::dynamics::saturate;
use crate::law::{Law, NeighbourObservation, Observation, Pairwise};
use crate::lyapunov::Lyapunov;
use crate::obstacle::ObstacleObservation;
use crate::Vec2;

/// The error bounds the safe filter assumes ([module docs](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Margins {
    /// m_d, the largest distance measurement error (m), ≥ 0.
    pub distance: f64,
    /// m_b, the largest bearing measurement error (rad), in [0, π].
    pub bearing: f64,
    /// m_v, the largest error of the target-velocity estimate along any
    /// direction (m/s), ≥ 0.
    pub target_velocity: f64,
    /// e_v, the largest velocity tracking error (m/s), ≥ 0 (0 for the
    /// single integrator: its velocity is its command).
    pub velocity_error: f64,
}

/// Any law with the sampled-data safe filter of the [module docs](self).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Safe<L> {
    /// The law whose command is filtered.
    pub inner: L,
    /// T, the control period (s), > 0: commands are held this long.
    pub period: f64,
    /// u_max, the speed limit (m/s), > 0.
    pub max_speed: f64,
    /// The error bounds assumed.
    pub margins: Margins,
    /// Constants of the intervals, from the fields above.
    k: Derived,
}

/// What every interval shares, computed once by [`Safe::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct Derived {
    /// 1 / (2T) (1/s).
    inv_2t: f64,
    /// 1 / (4T) (1/s).
    inv_4t: f64,
    /// 4 T² V² (m²).
    sideways2: f64,
    /// T V² (m²/s), β r_lo.
    beta_lo: f64,
    /// e_v + m_v (m/s), the part of ρ that does not depend on the command.
    rho_fixed: f64,
    /// 2 sin(m_b / 2), the largest distance between a true and a measured
    /// unit direction.
    chord: f64,
    /// 1 / T (1/s).
    inv_t: f64,
    /// ρ_b = e_v + 2 sin(m_b / 2) u_max (m/s), an obstacle's tightening.
    rho_obstacle: f64,
}

/// One agent's constraints: per neighbour, its unit direction and interval.
#[derive(Clone, Copy)]
struct Constraint {
    /// g in `g·u ≤ c` (a unit vector).
    g: Vec2,
    /// c (m/s).
    c: f64,
}

impl<L> Safe<L> {
    /// The filter around `inner` for control period `period` (s), speed
    /// limit `max_speed` (m/s) and `margins`.
    pub fn new(inner: L, period: f64, max_speed: f64, margins: Margins) -> Self {
        let v = max_speed + margins.velocity_error;
        Safe {
            inner,
            period,
            max_speed,
            margins,
            k: Derived {
                inv_2t: 1.0 / (2.0 * period),
                inv_4t: 1.0 / (4.0 * period),
                sideways2: 4.0 * period * period * v * v,
                beta_lo: period * v * v,
                rho_fixed: margins.velocity_error + margins.target_velocity,
                chord: 2.0 * (0.5 * margins.bearing).sin(),
                inv_t: 1.0 / period,
                rho_obstacle: margins.velocity_error + 2.0 * (0.5 * margins.bearing).sin() * max_speed,
            },
        }
    }

    /// The same filter around another law.
    pub fn with<M>(&self, inner: M) -> Safe<M> {
        Safe {
            inner,
            period: self.period,
            max_speed: self.max_speed,
            margins: self.margins,
            k: self.k,
        }
    }

    /// ρ (m/s) for an agent whose target-velocity estimate is `vt` (m/s).
    #[inline]
    pub fn rho(&self, vt: &Vec2) -> f64 {
        if self.k.chord == 0.0 {
            return self.k.rho_fixed;
        }
        self.k.rho_fixed + self.k.chord * (self.max_speed + vt.norm())
    }

    /// The interval `[l, h]` (m/s) of the module docs on the opening speed
    /// relative to the target, `n̂·(u - v̂_T)`, for a neighbour measured at
    /// `d` (m) with bounds `lower`, `upper` (m) and tightening `rho` (m/s);
    /// an infinite end when the interval had to be opened on that side.
    pub fn interval(&self, d: f64, lower: f64, upper: f64, rho: f64) -> (f64, f64) {
        let k = &self.k;
        let d_lo = d - self.margins.distance;
        let d_up = d + self.margins.distance;
        let a = (GAP_FRACTION * (d_lo - lower) * k.inv_2t).max(0.0);
        let beta = k.beta_lo / lower;
        let b = (GAP_FRACTION * (upper * upper - d_up * d_up) - k.sideways2) * k.inv_4t / d_up;
        let (l, h) = (rho - a, b.max(-beta) - rho);
        if l <= h {
            (l, h)
        } else if d < 0.5 * (lower + upper) {
            (l, f64::INFINITY)
        } else {
            (f64::NEG_INFINITY, h)
        }
    }

    /// The two constraints on `u` of neighbour `offset` (m) with `bounds`,
    /// for target-velocity estimate `vt` (m/s) and tightening `rho` (m/s):
    /// the upper end of the interval, then the lower end, each `c = ∞`
    /// when absent (no direction, or the interval opened on that side).
    #[inline]
    fn constraints(&self, offset: &Vec2, lower: f64, upper: f64, vt: &Vec2, rho: f64) -> [Constraint; 2] {
        let d = offset.norm();
        if !(d > 0.0 && d.is_finite()) {
            return [Constraint::NONE; 2];
        }
        let dir = offset / d;
        let (l, h) = self.interval(d, lower, upper, rho);
        let shift = dir.dot(vt);
        [
            Constraint { g: dir, c: h + shift },
            Constraint {
                g: -dir,
                c: -(l + shift),
            },
        ]
    }

    /// The constraint on `u` of an obstacle measured at `offset` (m, from
    /// its centre to the agent) with keep-out radius `keep_out` (m):
    /// `-ô·u ≤ a_o - ρ_b` of the module docs; absent (`c = ∞`) when the
    /// offset gives no direction.
    #[inline]
    fn obstacle_constraint(&self, offset: &Vec2, keep_out: f64) -> Constraint {
        let d = offset.norm();
        if !(d > 0.0 && d.is_finite()) {
            return Constraint::NONE;
        }
        let gap = d - self.margins.distance - keep_out;
        let a = (GAP_FRACTION * gap * self.k.inv_t).max(0.0);
        Constraint {
            g: -(offset / d),
            c: a - self.k.rho_obstacle,
        }
    }

    /// The filtered command for the saturated nominal command `u0`.
    pub fn filter(&self, obs: &Observation<'_, 2>, u0: Vec2) -> Vec2 {
        let (n, no) = (obs.neighbours.len(), obs.obstacles.len());
        let (vt, rho) = (obs.target_velocity, self.rho(&obs.target_velocity));
        let of = |nb: &NeighbourObservation<2>| {
            self.constraints(&nb.offset, nb.bounds.lower, nb.bounds.upper, &vt, rho)
        };
        let of_obstacle =
            |o: &ObstacleObservation<'_, 2>| self.obstacle_constraint(&o.offset, o.obstacle.keep_out);
        let meets_one = |k: Constraint| k.g.dot(&u0) <= k.c;
        let meets = |[hi, lo]: [Constraint; 2]| meets_one(hi) && meets_one(lo);
        if n <= MAX_BUFFERED && no <= MAX_BUFFERED {
            // One pass computes the constraints and checks the command: the
            // usual case, every constraint met, ends there.
            let mut buf = [[Constraint::NONE; 2]; MAX_BUFFERED];
            let mut obuf = [Constraint::NONE; MAX_BUFFERED];
            let mut all = true;
            for (slot, nb) in buf.iter_mut().zip(obs.neighbours) {
                *slot = of(nb);
                all &= meets(*slot);
            }
            for (slot, o) in obuf.iter_mut().zip(obs.obstacles) {
                *slot = of_obstacle(o);
                all &= meets_one(*slot);
            }
            if all {
                return u0;
            }
            self.solve(u0, 2 * n + no, |i| {
                if i < 2 * n {
                    buf[i / 2][i % 2]
                } else {
                    obuf[i - 2 * n]
                }
            })
        } else {
            if obs.neighbours.iter().all(|nb| meets(of(nb)))
                && obs.obstacles.iter().all(|o| meets_one(of_obstacle(o)))
            {
                return u0;
            }
            self.solve(u0, 2 * n + no, |i| {
                if i < 2 * n {
                    of(&obs.neighbours[i / 2])[i % 2]
                } else {
                    of_obstacle(&obs.obstacles[i - 2 * n])
                }
            })
        }
    }

    /// The largest violation (m/s) by `u` of any of the `m` constraints
    /// `get(i)`, or of the speed limit; 0 when `u` meets them all.
    #[inline]
    fn violation(&self, m: usize, get: &impl Fn(usize) -> Constraint, u: &Vec2) -> f64 {
        let n2 = u.norm_squared();
        let mut worst = if n2 > self.max_speed * self.max_speed {
            n2.sqrt() - self.max_speed
        } else {
            0.0
        };
        for i in 0..m {
            let k = get(i);
            worst = worst.max(k.g.dot(u) - k.c);
        }
        worst
    }

    /// The point of `|u| ≤ u_max` and the `m` half-planes `get(i)` nearest
    /// to `u0` (already inside the disc).
    fn solve(&self, u0: Vec2, m: usize, get: impl Fn(usize) -> Constraint) -> Vec2 {
        // Tolerance of a candidate on a boundary, for the rounding of its
        // construction (m/s).
        let tol = 1e-12 * (1.0 + self.max_speed);
        // The projection onto the feasible set lies inside each half-plane:
        // if projecting onto one violated half-plane lands in all the
        // others, that is the answer (the usual case, one active edge).
        for i in 0..m {
            let k = get(i);
            let over = k.g.dot(&u0) - k.c;
            if over > 0.0 {
                let p = u0 - k.g * over;
                if self.violation(m, &get, &p) <= tol {
                    return p;
                }
            }
        }
        let r = self.max_speed;
        let mut best: Option<(f64, Vec2)> = None;
        let mut fallback = (self.violation(m, &get, &Vec2::zeros()), Vec2::zeros());
        let mut consider = |u: Vec2, best: &mut Option<(f64, Vec2)>| {
            let v = self.violation(m, &get, &u);
            if v <= tol {
                let dist = (u - u0).norm_squared();
                if best.is_none_or(|(b, _)| dist < b) {
                    *best = Some((dist, u));
                }
            } else if v < fallback.0 {
                fallback = (v, u);
            }
        };
        for i in 0..m {
            let ki = get(i);
            if !ki.c.is_finite() {
                continue;
            }
            // Where the boundary g·u = c crosses the speed circle.
            let along = r * r - ki.c * ki.c;
            if along >= 0.0 {
                let foot = ki.g * ki.c;
                let tangent = Vec2::new(-ki.g.y, ki.g.x) * along.sqrt();
                consider(foot + tangent, &mut best);
                consider(foot - tangent, &mut best);
            }
            // Where it crosses another boundary.
            for j in i + 1..m {
                let kj = get(j);
                if !kj.c.is_finite() {
                    continue;
                }
                let det = ki.g.x * kj.g.y - ki.g.y * kj.g.x;
                if det.abs() < 1e-12 {
                    continue;
                }
                let x = (ki.c * kj.g.y - kj.c * ki.g.y) / det;
                let y = (ki.g.x * kj.c - kj.g.x * ki.c) / det;
                consider(Vec2::new(x, y), &mut best);
            }
        }
        match best {
            Some((_, u)) => u,
            None => fallback.1,
        }
    }
}

/// κ, the fraction of the gap to a bound that one period may close: the
/// distance never reaches the bound, only approaches it geometrically.
pub const GAP_FRACTION: f64 = 0.5;

/// Neighbours (and obstacles) up to which an agent's constraints are
/// computed once into a buffer on the stack; beyond, they are recomputed
/// where needed.
const MAX_BUFFERED: usize = 8;

impl Constraint {
    /// An absent constraint: every `u` meets `g·u ≤ ∞`.
    const NONE: Constraint = Constraint {
        g: Vec2::new(0.0, 0.0),
        c: f64::INFINITY,
    };
}

impl<L: Law<2>> Law<2> for Safe<L> {
    /// The inner law's command saturated to u_max, then filtered.
    #[inline]
    fn command(&self, obs: &Observation<'_, 2>) -> Vec2 {
        let u0 = saturate(self.inner.command(obs), self.max_speed);
        self.filter(obs, u0)
    }

    fn lyapunov(&self) -> Option<Lyapunov> {
        self.inner.lyapunov()
    }

    fn name(&self) -> &'static str {
        self.inner.name()
    }

    /// None: the filter acts on each agent's own sum, not edge by edge.
    fn pairwise(&self) -> Option<Pairwise> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::EdgeBounds;
    use crate::law::Blf;
    use crate::obstacle::Obstacle;
    use proptest::prelude::*;

    fn safe(distance_margin: f64) -> Safe<Blf> {
        Safe::new(
            Blf::new(0.03, 0.01),
            0.01,
            3.0,
            Margins {
                distance: distance_margin,
                ..Margins::default()
            },
        )
    }

    fn obs<'a>(to_target: Vec2, neighbours: &'a [NeighbourObservation<2>]) -> Observation<'a, 2> {
        Observation {
            to_target,
            target_velocity: Vec2::zeros(),
            standoff: 2.0,
            neighbours,
            obstacles: &[],
        }
    }

    #[test]
    fn an_inactive_filter_returns_the_saturated_command_unchanged() {
        let s = safe(0.08);
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        let nb = [NeighbourObservation {
            offset: Vec2::new(0.0, 2.0),
            bounds: b,
        }];
        let o = obs(Vec2::new(2.5, 0.0), &nb);
        let plain = saturate(Law::<2>::command(&s.inner, &o), 3.0);
        assert_eq!(Law::<2>::command(&s, &o), plain);
    }

    #[test]
    fn near_the_lower_bound_the_closing_speed_is_cut_and_the_sideways_part_kept() {
        let s = safe(0.0);
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        // The neighbour is 1.81 m away along +y; the nominal command moves
        // toward it at 2 m/s and sideways at 1 m/s.
        let nb = [NeighbourObservation {
            offset: Vec2::new(0.0, 1.81),
            bounds: b,
        }];
        let o = obs(Vec2::new(2.0, 0.0), &nb);
        let u = s.filter(&o, Vec2::new(1.0, -2.0));
        let a = GAP_FRACTION * (1.81 - 1.8) / (2.0 * 0.01);
        assert!((u.y + a).abs() < 1e-9, "closing at {} instead of {a}", -u.y);
        assert!((u.x - 1.0).abs() < 1e-9, "sideways part changed: {}", u.x);
    }

    #[test]
    fn the_closest_admissible_command_is_found_between_two_neighbours() {
        let s = safe(0.0);
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        // Neighbours at the lower bound on +x and on +y: no closing to either.
        let nb = [
            NeighbourObservation {
                offset: Vec2::new(-1.8, 0.0),
                bounds: b,
            },
            NeighbourObservation {
                offset: Vec2::new(0.0, -1.8),
                bounds: b,
            },
        ];
        let o = obs(Vec2::new(2.0, 0.0), &nb);
        let u = s.filter(&o, Vec2::new(1.0, 2.0));
        assert!(u.norm() < 1e-12, "expected the vertex at 0, got {u:?}");
        let u = s.filter(&o, Vec2::new(1.0, -2.0));
        assert!((u - Vec2::new(0.0, -2.0)).norm() < 1e-12, "got {u:?}");
    }

    /// Two agents that both filter, against the worst motion the filter
    /// allows: whatever their nominal commands and however their measured
    /// distances err within the margin, the true distance stays inside the
    /// bounds over the whole period.
    fn step_pair(s: &Safe<Blf>, xk: Vec2, xj: Vec2, uk: Vec2, uj: Vec2, ek: f64, ej: f64) -> (Vec2, Vec2) {
        step_pair_moving(s, [xk, xj], [uk, uj], [ek, ej], [Vec2::zeros(); 2])
    }

    /// [`step_pair`] with each agent's target-velocity estimate.
    fn step_pair_moving(
        s: &Safe<Blf>,
        x: [Vec2; 2],
        u: [Vec2; 2],
        e: [f64; 2],
        vt: [Vec2; 2],
    ) -> (Vec2, Vec2) {
        let ([xk, xj], [uk, uj], [ek, ej]) = (x, u, e);
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        let off = xk - xj;
        let d = off.norm();
        let nk = [NeighbourObservation {
            offset: off * ((d + ek) / d),
            bounds: b,
        }];
        let nj = [NeighbourObservation {
            offset: -off * ((d + ej) / d),
            bounds: b,
        }];
        let seen = |n, v| Observation {
            target_velocity: v,
            ..obs(Vec2::new(5.0, 0.0), n)
        };
        let fk = s.filter(&seen(&nk, vt[0]), saturate(uk, s.max_speed));
        let fj = s.filter(&seen(&nj, vt[1]), saturate(uj, s.max_speed));
        (fk, fj)
    }

    proptest! {
        #[test]
        fn two_filtered_agents_never_leave_their_bounds_with_errors_inside_the_margin(
            th in -3.2f64..3.2, d0 in 1.8001f64..2.1999,
            cmds in proptest::collection::vec((-4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0,
                -1.0f64..1.0, -1.0f64..1.0), 1..200),
        ) {
            let s = safe(0.02);
            let mut xk = Vec2::new(d0 * th.cos(), d0 * th.sin());
            let mut xj = Vec2::zeros();
            for (a, b, c, e, ek, ej) in cmds {
                let (uk, uj) = step_pair(&s, xk, xj, Vec2::new(a, b), Vec2::new(c, e), 0.02 * ek, 0.02 * ej);
                prop_assert!(uk.norm() <= 3.0 + 1e-12 && uj.norm() <= 3.0 + 1e-12);
                for q in 1..=8 {
                    let t = s.period * q as f64 / 8.0;
                    let d = ((xk + uk * t) - (xj + uj * t)).norm();
                    prop_assert!(d > 1.8 - 1e-12 && d < 2.2 + 1e-12, "distance {d} at {t} s");
                }
                xk += uk * s.period;
                xj += uj * s.period;
            }
        }
    }

    proptest! {
        /// The same with a moving target whose velocity each agent knows
        /// only within m_v (0.5 m/s, large enough to matter): both ends may move with the target at the
        /// margin, and the estimates' disagreement never closes the edge
        /// past its bound.
        #[test]
        fn filtered_agents_tracking_a_moving_target_keep_their_bounds_with_velocity_errors_inside_the_margin(
            th in -3.2f64..3.2, d0 in 1.8001f64..2.1999,
            // Target speeds up to √1.25 · 1.7 = 1.90 m/s: with ρ = 0.5 and
            // β = 0.05 m/s, assumption (vi) holds (1.90 + 0.5 + 0.55 ≤ 3).
            cmds in proptest::collection::vec((-4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0, -4.0f64..4.0,
                -1.0f64..1.0, -1.0f64..1.0, -1.7f64..1.7, -3.2f64..3.2, -3.2f64..3.2), 1..200),
        ) {
            let margins = Margins { distance: 0.02, target_velocity: 0.5, ..Margins::default() };
            let s = Safe::new(Blf::new(0.03, 0.01), 0.01, 3.0, margins);
            let mut xk = Vec2::new(d0 * th.cos(), d0 * th.sin());
            let mut xj = Vec2::zeros();
            for (a, b, c, e, ek, ej, speed, phk, phj) in cmds {
                let v_t = Vec2::new(speed, 0.5 * speed);
                let est = |ph: f64| v_t + Vec2::new(ph.cos(), ph.sin()) * 0.5;
                let (uk, uj) = step_pair_moving(
                    &s,
                    [xk, xj],
                    [Vec2::new(a, b), Vec2::new(c, e)],
                    [0.02 * ek, 0.02 * ej],
                    [est(phk), est(phj)],
                );
                for q in 1..=8 {
                    let t = s.period * q as f64 / 8.0;
                    let d = ((xk + uk * t) - (xj + uj * t)).norm();
                    prop_assert!(d > 1.8 && d < 2.2, "distance {d} at {t} s");
                }
                xk += uk * s.period;
                xj += uj * s.period;
            }
        }
    }

    fn obstacle_at_origin(offset: Vec2, o: &Obstacle) -> [ObstacleObservation<'_, 2>; 1] {
        [ObstacleObservation { offset, obstacle: o }]
    }

    /// The obstacle of the tests: a keep-out disc of 1 m.
    const DISC: Obstacle = Obstacle {
        keep_out: 1.0,
        influence: 2.0,
        gain: 0.1,
    };

    /// The filter with distance and bearing margins (0.02 m, 0.05 rad).
    fn safe_with_bearing() -> Safe<Blf> {
        let margins = Margins {
            distance: 0.02,
            bearing: 0.05,
            ..Margins::default()
        };
        Safe::new(Blf::new(0.03, 0.01), 0.01, 3.0, margins)
    }

    #[test]
    fn near_an_obstacle_the_approach_speed_is_cut_and_the_sideways_part_kept() {
        let s = safe(0.02);
        let o = DISC;
        // 1.03 m from the centre along +x, the nominal command heads in at
        // 2 m/s and sideways at 1 m/s.
        let seen = obstacle_at_origin(Vec2::new(1.03, 0.0), &o);
        let ob = Observation {
            obstacles: &seen,
            ..obs(Vec2::new(3.0, 0.0), &[])
        };
        let u = s.filter(&ob, Vec2::new(-2.0, 1.0));
        let a = GAP_FRACTION * (1.03 - 0.02 - 1.0) / 0.01;
        assert!((u.x + a).abs() < 1e-9, "approaching at {} instead of {a}", -u.x);
        assert!((u.y - 1.0).abs() < 1e-9, "sideways part changed: {}", u.y);
        // Leaving, or far away, the command is unchanged.
        assert_eq!(s.filter(&ob, Vec2::new(2.0, 1.0)), Vec2::new(2.0, 1.0));
        let far = obstacle_at_origin(Vec2::new(5.0, 0.0), &o);
        let ob = Observation {
            obstacles: &far,
            ..obs(Vec2::new(3.0, 0.0), &[])
        };
        assert_eq!(s.filter(&ob, Vec2::new(-2.0, 1.0)), Vec2::new(-2.0, 1.0));
    }

    /// The bearing term ρ_b is needed: an agent 0.5 mm outside the disc,
    /// whose measured direction is 0.05 rad off (m_b = 0.05) and whose
    /// nominal command runs almost along the disc's edge, stays outside
    /// over the period; with the constraint's ρ_b left out it would not.
    #[test]
    fn a_bearing_error_inside_its_margin_does_not_take_an_agent_into_the_disc() {
        let (s, o) = (safe_with_bearing(), DISC);
        let x = Vec2::new(1.0005, 0.0);
        let seen = obstacle_at_origin(Vec2::new(0.05f64.cos(), 0.05f64.sin()) * 1.0205, &o);
        let ob = Observation {
            obstacles: &seen,
            ..obs(Vec2::new(5.0, 0.0), &[])
        };
        let u = s.filter(&ob, saturate(Vec2::new(-0.175, 2.995), 3.0));
        for q in 1..=64 {
            let t = s.period * q as f64 / 64.0;
            let r = (x + u * t).norm();
            assert!(r > 1.0, "{r} m from the centre at {t} s");
        }
        // Without ρ_b: the same constraint with c = a_o lets it in.
        let d = 1.0205;
        let a = GAP_FRACTION * (d - 0.02 - 1.0) / 0.01;
        let dir = Vec2::new(0.05f64.cos(), 0.05f64.sin());
        let u0 = saturate(Vec2::new(-0.175, 2.995), 3.0);
        let over = -dir.dot(&u0) - a;
        assert!(over > 0.0, "the nominal command breaks the constraint");
        let loose = u0 + dir * over;
        let r = (x + loose * s.period).norm();
        assert!(r < 1.0, "without ρ_b the agent ends {r} m from the centre");
    }

    proptest! {
        /// An agent that filters, driven by any nominal command toward or
        /// past an obstacle, with distance and bearing errors inside the
        /// margins, never enters the keep-out disc over a period.
        #[test]
        fn a_filtered_agent_never_enters_a_keep_out_disc_with_errors_inside_the_margins(
            th in -3.2f64..3.2, d0 in 1.0001f64..1.5,
            cmds in proptest::collection::vec((-4.0f64..4.0, -4.0f64..4.0, -1.0f64..1.0, -1.0f64..1.0), 1..200),
        ) {
            let (s, o) = (safe_with_bearing(), DISC);
            let mut x = Vec2::new(d0 * th.cos(), d0 * th.sin());
            for (a, b, ed, eb) in cmds {
                let d = x.norm();
                let (sn, cs) = (0.05 * eb).sin_cos();
                let turned = Vec2::new(cs * x.x - sn * x.y, sn * x.x + cs * x.y);
                let seen = obstacle_at_origin(turned * ((d + 0.02 * ed) / d), &o);
                let ob = Observation { obstacles: &seen, ..obs(Vec2::new(5.0, 0.0), &[]) };
                let u = s.filter(&ob, saturate(Vec2::new(a, b), 3.0));
                prop_assert!(u.norm() <= 3.0 + 1e-12);
                for q in 1..=8 {
                    let t = s.period * q as f64 / 8.0;
                    let r = (x + u * t).norm();
                    prop_assert!(r > 1.0, "{r} m from the centre at {t} s");
                }
                x += u * s.period;
            }
        }
    }

    /// Assumption (vi) is needed: a target too fast for the margins
    /// (2.14 m/s, so 2.14 + 0.5 + 0.55 > 3) leaves the agent that must
    /// outrun it no command that meets its interval, and an edge 1.5 cm
    /// inside its upper bound leaves it within a period. With the same
    /// geometry and a target slow enough for (vi), it does not.
    #[test]
    fn a_target_too_fast_for_the_margins_can_take_an_edge_past_its_bound() {
        let margins = Margins {
            distance: 0.02,
            target_velocity: 0.5,
            ..Margins::default()
        };
        let s = Safe::new(Blf::new(0.03, 0.01), 0.01, 3.0, margins);
        let th: f64 = 0.131_433_098_818_280_33;
        let xk = Vec2::new(2.185_212_469_270_48 * th.cos(), 2.185_212_469_270_48 * th.sin());
        let xj = Vec2::zeros();
        let distance_after = |speed: f64| {
            let v_t = Vec2::new(speed, 0.5 * speed);
            let est = v_t + Vec2::new(0.5, 0.0);
            let (uk, uj) = step_pair_moving(
                &s,
                [xk, xj],
                [Vec2::new(1.608_547_671_297_532_4, 0.0), Vec2::zeros()],
                [0.0, 0.0],
                [est, est],
            );
            ((xk + uk * s.period) - (xj + uj * s.period)).norm()
        };
        let fast = distance_after(1.917_986_074_335_101_6);
        assert!(fast > 2.2, "the fast target's edge stays at {fast}");
        let slow = distance_after(1.7);
        assert!(slow < 2.2, "the slow target's edge reaches {slow}");
    }

    #[test]
    fn the_plain_law_saturated_near_a_bound_leaves_it_where_the_filter_does_not() {
        // Both agents pushed toward each other at u_max from 1 cm outside
        // the lower bound: unfiltered they cross it within a period.
        let s = safe(0.0);
        let xk = Vec2::new(1.81, 0.0);
        let xj = Vec2::zeros();
        let push = Vec2::new(-3.0, 0.0);
        let plain = ((xk + push * s.period) - (xj - push * s.period)).norm();
        assert!(plain < 1.8, "the unfiltered pair stays at {plain}");
        let (uk, uj) = step_pair(&s, xk, xj, push, -push, 0.0, 0.0);
        let filtered = ((xk + uk * s.period) - (xj + uj * s.period)).norm();
        assert!(filtered >= 1.8 - 1e-12, "the filtered pair reaches {filtered}");
    }
}
