//! The paper's proposed extensions that change what an agent computes
//! from its own observation: gain scheduling with the distance to the
//! target, a barrier on the distance to the target (for a ring about a
//! virtual agent), and the virtual agent itself.
//!
//! # Gain scheduling
//!
//! Far from its standoff circle the target term `K_T (d² − R²) x_kT` of
//! either law grows as `d³`. The command saturates at `u_max`, and
//! saturation scales every term down together, so the formation term,
//! which is what keeps the bounds, shrinks to a sliver of the command. On
//! `far-target` (paper-straight started 50 m from the target with the
//! paper's noise), 194 of 200 seeds cross a bound that way (see
//! `docs/extensions.md`).
//!
//! [`Extended`] evaluates the wrapped pairwise law with a target term and
//! a formation gain that depend on the agent's own measured distance to the
//! target, `d = |x_kT|`:
//!
//! ```text
//! t_k   = K_T (d² − R_k²) x_kT                 (or the standoff barrier below)
//! t_k  ← t_k · min(1, β u_max / |t_k|)          (the target term capped)
//! K(d)  = K · (1 + (c − 1) · min(1, max(0, d − R_k) / d_far))
//! u_k   = v_T − t_k − K(d) Σ_j φ(x_kj)
//! ```
//!
//! - The cap keeps the target term's magnitude at most `β u_max` (β =
//!   [`GainSchedule::target_share`], in (0, 1)): the target is approached
//!   at up to `β u_max`, and the formation term keeps at least `(1 − β)
//!   u_max` of the command before saturation cuts into it. Near the
//!   standoff circle, where the term is below the cap, the law is the
//!   paper's, unchanged.
//! - K rises linearly from the circle outward, to `c K` at `d_far` beyond
//!   it and after ([`GainSchedule::formation_factor`],
//!   [`GainSchedule::far`]); c = 1 keeps K.
//!
//! # A barrier on the distance to the target
//!
//! With [`StandoffBarrier`], U is replaced by a BLF on the agent's distance
//! to the target (in a ring about a virtual agent, to the virtual agent):
//! the target term becomes `K_s ∇V(x_kT)` with `V` the edge barrier of eq.
//! (blf_ia) for desired distance `R_k` and bounds `R_k ∓ m`, under the same
//! domain policy as the edges (clamped near and past a bound, pushing back
//! in). Inside the bounds the agent therefore never leaves `(R_k − m, R_k +
//! m)` in the continuous-time closed loop, by the argument of Theorem 1
//! applied to the sum of all barriers.
//!
//! Every agent computes all of this from its own observation, so the law
//! stays distributed. With neither option the wrapper is the law itself,
//! bit for bit. Otherwise the gains vary from agent to agent, so the law
//! has no single Lyapunov function `W` reported and no [`Pairwise`] form
//! (each agent evaluates its own observation).
//!
//! # The virtual agent
//!
//! [`VirtualAgent`] is the point the agents track in the paper's ring
//! (Fig. ma_trk_prb): it starts at `x_v(0)` (the agents' centroid, say)
//! and tracks the target with `dx_v/dt = v_T + K_v (x_T − x_v)`. The error
//! `e = x_T − x_v` then obeys `de/dt = −K_v e` whatever the target does, so
//! in closed form `x_v(t) = x_T(t) − e(0) e^{−K_v t}` and
//! `v_v(t) = v_T(t) + K_v e(0) e^{−K_v t}`. It is a [`TargetMotion`]: the
//! agents measure it as they would the target.

use thiserror::Error;

use crate::formation::EdgeBounds;
use crate::geometry::Vector;
use crate::law::{Law, Observation, Pairwise};
use crate::lyapunov::{target_gradient, Lyapunov};
use crate::target::TargetMotion;

/// The schedule's constants (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GainSchedule {
    /// β in (0, 1): the target term's largest share of `u_max`; `None`
    /// leaves it uncapped.
    pub target_share: Option<f64>,
    /// u_max (m/s), > 0.
    pub max_speed: f64,
    /// c > 0: K's factor at `far` beyond the standoff circle and after.
    pub formation_factor: f64,
    /// d_far (m), > 0: where K's factor reaches `formation_factor`.
    pub far: f64,
}

/// The barrier on the distance to the target (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StandoffBarrier {
    /// m (m), > 0 and below every standoff: the bounds are `R_k ∓ m`.
    pub margin: f64,
    /// K_s (m²/s), > 0: the gain of the barrier's gradient.
    pub gain: f64,
}

/// A constant outside its domain.
#[derive(Clone, Copy, Debug, Error, PartialEq)]
#[error("{name} {message}, got {value}")]
pub struct ExtensionError {
    /// Which constant.
    pub name: &'static str,
    /// What it must be.
    pub message: &'static str,
    /// Its value.
    pub value: f64,
}

fn positive(name: &'static str, value: f64) -> Result<(), ExtensionError> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(ExtensionError {
            name,
            message: "must be positive",
            value,
        })
    }
}

impl GainSchedule {
    /// No scheduling: the law's own gains everywhere.
    pub fn identity(max_speed: f64) -> Self {
        Self {
            target_share: None,
            max_speed,
            formation_factor: 1.0,
            far: 1.0,
        }
    }

    /// Checks every constant.
    pub fn validate(&self) -> Result<(), ExtensionError> {
        if let Some(b) = self.target_share {
            if !(b > 0.0 && b < 1.0) {
                return Err(ExtensionError {
                    name: "target_share",
                    message: "must be in (0, 1)",
                    value: b,
                });
            }
        }
        positive("max_speed", self.max_speed)?;
        positive("formation_factor", self.formation_factor)?;
        positive("far", self.far)
    }

    /// Whether it changes nothing.
    pub fn is_identity(&self) -> bool {
        self.target_share.is_none() && self.formation_factor == 1.0
    }

    /// K(d) for the law's K, standoff `r` (m) and measured target distance `d` (m).
    #[inline]
    pub fn formation_gain(&self, k: f64, r: f64, d: f64) -> f64 {
        if self.formation_factor == 1.0 {
            return k;
        }
        let ramp = ((d - r).max(0.0) / self.far).min(1.0);
        k * (1.0 + (self.formation_factor - 1.0) * ramp)
    }

    /// The target term `t` capped at `β u_max` (m/s).
    #[inline]
    pub fn cap<const D: usize>(&self, t: Vector<D>) -> Vector<D> {
        match self.target_share {
            Some(b) => {
                let (n, cap) = (t.norm(), b * self.max_speed);
                if n > cap {
                    t * (cap / n)
                } else {
                    t
                }
            }
            None => t,
        }
    }
}

impl StandoffBarrier {
    /// Checks the constants against the smallest standoff (m).
    pub fn validate(&self, least_standoff: f64) -> Result<(), ExtensionError> {
        positive("margin", self.margin)?;
        positive("gain", self.gain)?;
        if self.margin >= least_standoff {
            return Err(ExtensionError {
                name: "margin",
                message: "must be below every standoff radius",
                value: self.margin,
            });
        }
        Ok(())
    }

    /// Its bounds for standoff `r` (m).
    pub fn bounds(&self, r: f64) -> EdgeBounds {
        EdgeBounds {
            desired: r,
            lower: r - self.margin,
            upper: r + self.margin,
        }
    }
}

/// A pairwise law ([`Law::pairwise`]) with the extensions of the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extended<L> {
    /// The law extended.
    pub inner: L,
    /// Its pairwise form.
    form: Pairwise,
    /// The gain schedule.
    pub schedule: GainSchedule,
    /// The barrier on the target distance, if on.
    pub standoff: Option<StandoffBarrier>,
}

impl<L> Extended<L> {
    /// `inner` under `schedule`; `None` when `inner` has no pairwise form.
    pub fn new<const D: usize>(inner: L, schedule: GainSchedule) -> Option<Self>
    where
        L: Law<D>,
    {
        let form = inner.pairwise()?;
        Some(Self {
            inner,
            form,
            schedule,
            standoff: None,
        })
    }

    /// The same with the barrier on the target distance.
    pub fn with_standoff(self, standoff: Option<StandoffBarrier>) -> Self {
        Self { standoff, ..self }
    }

    /// Whether it is the inner law, unchanged.
    pub fn is_identity(&self) -> bool {
        self.schedule.is_identity() && self.standoff.is_none()
    }
}

impl<const D: usize, L: Law<D>> Law<D> for Extended<L> {
    #[inline]
    fn command(&self, obs: &Observation<'_, D>) -> Vector<D> {
        if self.is_identity() {
            return self.inner.command(obs);
        }
        let term = self.form.term;
        let mut f = Vector::<D>::zeros();
        for n in obs.neighbours {
            let c = term.constants(&n.bounds);
            f += n.offset * term.scale(n.offset.norm_squared(), &c);
        }
        let x = obs.to_target;
        let t = match self.standoff {
            Some(sb) => {
                let barrier = crate::law::EdgeTerm::Barrier {
                    clamp: match term {
                        crate::law::EdgeTerm::Barrier { clamp } => clamp,
                        crate::law::EdgeTerm::Quadratic => crate::law::Blf::DEFAULT_CLAMP,
                    },
                };
                let c = barrier.constants(&sb.bounds(obs.standoff));
                x * (sb.gain * barrier.scale(x.norm_squared(), &c))
            }
            None => target_gradient(&x, obs.standoff) * self.form.target_gain,
        };
        let k = self
            .schedule
            .formation_gain(self.form.formation_gain, obs.standoff, x.norm());
        crate::law::with_obstacles(obs.target_velocity - self.schedule.cap(t) - f * k, obs)
    }

    fn lyapunov(&self) -> Option<Lyapunov> {
        if self.is_identity() {
            self.inner.lyapunov()
        } else {
            None
        }
    }

    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn pairwise(&self) -> Option<Pairwise> {
        self.is_identity().then_some(self.form)
    }
}

/// The virtual agent of the module docs: it starts at `start` and tracks
/// `target` at rate `gain` (1/s).
#[derive(Clone, Copy, Debug)]
pub struct VirtualAgent<'a, const D: usize, T> {
    /// The target it tracks.
    pub target: &'a T,
    /// e(0) = x_T(0) − x_v(0) (m); zero when off.
    offset: Vector<D>,
    /// K_v (1/s); zero when off.
    gain: f64,
}

impl<'a, const D: usize, T: TargetMotion<D>> VirtualAgent<'a, D, T> {
    /// The virtual agent starting at `start` (m) with rate `gain` (1/s, > 0);
    /// `None` makes it the target itself.
    pub fn new(target: &'a T, virtual_agent: Option<(Vector<D>, f64)>) -> Self {
        match virtual_agent {
            Some((start, gain)) => Self {
                target,
                offset: target.position(0.0) - start,
                gain,
            },
            None => Self {
                target,
                offset: Vector::zeros(),
                gain: 0.0,
            },
        }
    }

    /// |x_T(t) − x_v(t)| (m).
    pub fn distance_to_target(&self, t: f64) -> f64 {
        self.offset.norm() * (-self.gain * t).exp()
    }
}

impl<const D: usize, T: TargetMotion<D>> TargetMotion<D> for VirtualAgent<'_, D, T> {
    #[inline]
    fn state(&self, t: f64) -> (Vector<D>, Vector<D>) {
        let (x, v) = self.target.state(t);
        if self.gain == 0.0 {
            return (x, v);
        }
        let e = self.offset * (-self.gain * t).exp();
        (x - e, v + e * self.gain)
    }

    fn max_speed(&self) -> f64 {
        self.target.max_speed() + self.gain * self.offset.norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::EdgeBounds;
    use crate::law::{Blf, NeighbourObservation};
    use crate::Vec2;

    fn schedule(share: Option<f64>, factor: f64) -> GainSchedule {
        GainSchedule {
            target_share: share,
            max_speed: 3.0,
            formation_factor: factor,
            far: 10.0,
        }
    }

    fn obs<'a>(to_target: Vec2, nb: &'a [NeighbourObservation<2>]) -> Observation<'a, 2> {
        Observation {
            to_target,
            target_velocity: Vec2::new(0.1, 0.0),
            standoff: 2.0,
            neighbours: nb,
            obstacles: &[],
        }
    }

    #[test]
    fn identity_schedule_is_the_law_bit_for_bit() {
        let b = EdgeBounds::new(2.0, 1.8, 2.2).unwrap();
        let nb = [NeighbourObservation {
            offset: Vec2::new(0.3, 1.85),
            bounds: b,
        }];
        let law = Blf::new(0.03, 0.01);
        let s = Extended::new::<2>(law, GainSchedule::identity(3.0)).unwrap();
        assert!(s.is_identity());
        for x in [Vec2::new(40.0, 3.0), Vec2::new(2.1, 0.2)] {
            assert_eq!(s.command(&obs(x, &nb)), law.command(&obs(x, &nb)));
        }
        assert!(Law::<2>::pairwise(&s).is_some());
    }

    #[test]
    fn target_term_is_capped_far_away_and_untouched_near_the_circle() {
        let law = Blf::new(0.03, 0.01);
        let s = Extended::new::<2>(law, schedule(Some(0.5), 1.0)).unwrap();
        let far = Vec2::new(50.0, 0.0);
        let u = s.command(&obs(far, &[]));
        let v_t = Vec2::new(0.1, 0.0);
        assert!(
            ((u - v_t).norm() - 1.5).abs() < 1e-12,
            "capped at 0.5 u_max: {}",
            (u - v_t).norm()
        );
        // Near the circle the law's own gain: the target term is small.
        let near = Vec2::new(2.3, 0.0);
        assert_eq!(s.command(&obs(near, &[])), law.command(&obs(near, &[])));
    }

    #[test]
    fn formation_gain_ramps_from_the_circle_to_far() {
        let g = schedule(None, 4.0);
        assert_eq!(g.formation_gain(0.01, 2.0, 2.0), 0.01);
        let k = g.formation_gain(0.01, 2.0, 7.0);
        assert!((k - 0.025).abs() < 1e-15, "half way: {k}");
        assert_eq!(g.formation_gain(0.01, 2.0, 100.0), 0.04);
    }

    #[test]
    fn standoff_barrier_pushes_back_in_from_both_sides() {
        let law = Blf::new(0.03, 0.01);
        let s = Extended::new::<2>(law, GainSchedule::identity(3.0))
            .unwrap()
            .with_standoff(Some(StandoffBarrier {
                margin: 0.5,
                gain: 0.01,
            }));
        let v = |x: f64| (s.command(&obs(Vec2::new(x, 0.0), &[])) - Vec2::new(0.1, 0.0)).x;
        assert!(v(1.6) > 0.0, "too close: outward");
        assert!(v(2.4) < 0.0, "too far: inward");
        assert!(v(2.0).abs() < 1e-15, "on the circle: nothing");
        assert!(v(1.51) > 10.0 * v(1.7), "the barrier steepens near its bound");
        assert!(
            v(1.0).is_finite() && v(1.0) > 0.0,
            "past the bound: clamped, still outward"
        );
    }

    #[test]
    fn virtual_agent_closes_on_the_target_exponentially_whatever_it_does() {
        let target = crate::target::Target::Circle {
            center: Vec2::new(5.0, 5.0),
            radius: 3.0,
            speed: 0.5,
            phase: 0.0,
            direction: crate::target::Direction::Ccw,
        };
        let va = VirtualAgent::new(&target, Some((Vec2::zeros(), 0.2)));
        assert_eq!(va.position(0.0), Vec2::zeros());
        for t in [1.0, 5.0, 20.0] {
            let gap = (target.position(t) - va.position(t)).norm();
            assert!((gap - va.distance_to_target(t)).abs() < 1e-12);
            // Its velocity is the derivative of its position.
            let h = 1e-6;
            let fd = (va.position(t + h) - va.position(t - h)) / (2.0 * h);
            assert!((fd - va.velocity(t)).norm() < 1e-6);
        }
        assert!(va.distance_to_target(20.0) < 0.02 * va.distance_to_target(0.0));
        let off = VirtualAgent::new(&target, None);
        assert_eq!(off.state(3.0), target.state(3.0));
    }

    #[test]
    fn schedules_outside_their_domain_are_refused_by_name() {
        assert_eq!(
            schedule(Some(1.0), 1.0).validate().unwrap_err().name,
            "target_share"
        );
        assert_eq!(
            schedule(None, 0.0).validate().unwrap_err().name,
            "formation_factor"
        );
        assert!(schedule(Some(0.5), 2.0).validate().is_ok());
    }
}
