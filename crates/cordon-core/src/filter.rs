//! Measurement filtering: each agent smooths its own measurements before
//! its law sees them, against the chatter noisy measurements put into the
//! command (the paper's circular-motion figures).
//!
//! Every agent keeps, per neighbour and for the target, a track of the
//! measured relative position `r = p_k − p_j` (or `p_k − x_T`), updated at
//! every control sample, `dt` after the previous one. The filter knows
//! what the agent itself did: over the last period its own velocity was its
//! last command `u_k` (exact for the single integrator; a velocity loop's
//! lag is an error the filter absorbs like any other).
//!
//! **Neighbour tracks** are α-β filters on `r` aided by the agent's own
//! command, with the neighbour's velocity `ŵ_j` as the rate state:
//!
//! ```text
//! predict:  r⁻ = r̂ + dt (u_k − ŵ_j)
//! update:   e = z − r⁻,   r̂ = r⁻ + α e,   ŵ_j = ŵ_j − (β / dt) e
//! ```
//!
//! with `z` the measured offset and β = α² / (2 − α) (the Benedict–Bordner
//! choice, which trades noise against lag for a constant-velocity track).
//! With `α = 1` the estimate is the measurement, bit for bit (the update
//! is computed as `(1 − α) r⁻ + α z`).
//!
//! **The target track** filters the target-velocity estimate with a
//! first-order low-pass, `v̂_T = v̂_T + a (z_v − v̂_T)`, and the target
//! offset with the same α, predicted with the agent's own command and the
//! previous `v̂_T`: `r⁻ = r̂ + dt (u_k − v̂_T)`, `r̂ = r⁻ + α (z − r⁻)`.
//!
//! The first sample sets every track to its measurement (a neighbour's
//! velocity to zero: agents start at rest).
//!
//! **What it changes.** For white measurement noise of standard deviation
//! σ on each component, the α-β filter's steady-state position error has
//! standard deviation `σ √[(2α² + β(2 − 3α)) / (α(4 − 2α − β))]`
//! ([`MeasurementFilter::noise_ratio`]): 0.49σ at α = 0.3. The price is lag
//! when a neighbour accelerates: a constant relative acceleration `a`
//! leaves a bias of `a dt² (1 − α) / β`. The filter keeps no guarantee of
//! its own; with the safe mode on ([`crate::safe`]), that mode's margins
//! must cover the filtered errors, lag included. The study in
//! `docs/safe-mode.md` measures both effects.

use thiserror::Error;

use crate::geometry::Vector;

/// The filter's gains (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasurementFilter {
    /// α, the weight of a new relative-position measurement, in (0, 1].
    alpha: f64,
    /// β = α² / (2 − α), the weight of the rate correction.
    beta: f64,
    /// a, the low-pass weight of a new target-velocity measurement, in (0, 1].
    velocity_alpha: f64,
}

/// A gain outside (0, 1].
#[derive(Clone, Copy, Debug, Error, PartialEq)]
#[error("{name} must be in (0, 1], got {value}")]
pub struct FilterError {
    /// Which gain.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

/// One neighbour's track: its relative offset `r̂` (m) and velocity `ŵ_j` (m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track<const D: usize> {
    /// Estimated `p_k − p_j` (m).
    pub offset: Vector<D>,
    /// Estimated neighbour velocity (m/s).
    pub velocity: Vector<D>,
}

/// The target's track: offset `r̂ = p_k − x_T` (m) and velocity `v̂_T` (m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetTrack<const D: usize> {
    /// Estimated `p_k − x_T` (m).
    pub offset: Vector<D>,
    /// Estimated target velocity (m/s).
    pub velocity: Vector<D>,
}

impl<const D: usize> Default for Track<D> {
    fn default() -> Self {
        Self {
            offset: Vector::zeros(),
            velocity: Vector::zeros(),
        }
    }
}

impl<const D: usize> Default for TargetTrack<D> {
    fn default() -> Self {
        Self {
            offset: Vector::zeros(),
            velocity: Vector::zeros(),
        }
    }
}

impl MeasurementFilter {
    /// A filter with relative-position weight `alpha` and target-velocity
    /// weight `velocity_alpha`, both in (0, 1].
    pub fn new(alpha: f64, velocity_alpha: f64) -> Result<Self, FilterError> {
        for (name, value) in [("alpha", alpha), ("velocity_alpha", velocity_alpha)] {
            if !(value > 0.0 && value <= 1.0) {
                return Err(FilterError { name, value });
            }
        }
        Ok(Self {
            alpha,
            beta: alpha * alpha / (2.0 - alpha),
            velocity_alpha,
        })
    }

    /// α.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// β = α² / (2 − α).
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// The target-velocity weight a.
    pub fn velocity_alpha(&self) -> f64 {
        self.velocity_alpha
    }

    /// The steady-state ratio of a filtered position error's standard
    /// deviation to the measurement's, for white noise and a track without
    /// acceleration: `√[(2α² + β(2 − 3α)) / (α(4 − 2α − β))]`.
    pub fn noise_ratio(&self) -> f64 {
        let (a, b) = (self.alpha, self.beta);
        ((2.0 * a * a + b * (2.0 - 3.0 * a)) / (a * (4.0 - 2.0 * a - b))).sqrt()
    }

    /// Updates a neighbour's track with the measured offset `z` (m), the
    /// agent's own velocity `own` over the last `dt` (s), and returns the
    /// estimate. `first` starts the track at `z`.
    #[inline]
    pub fn neighbour<const D: usize>(
        &self,
        track: &mut Track<D>,
        z: Vector<D>,
        own: Vector<D>,
        dt: f64,
        first: bool,
    ) -> Vector<D> {
        if first {
            *track = Track {
                offset: z,
                velocity: Vector::zeros(),
            };
            return z;
        }
        let predicted = track.offset + (own - track.velocity) * dt;
        let e = z - predicted;
        // (1 − α) r⁻ + α z: exactly z when α = 1.
        track.offset = predicted * (1.0 - self.alpha) + z * self.alpha;
        track.velocity -= e * (self.beta / dt);
        track.offset
    }

    /// Updates the target's track with the measured offset `z` (m) and
    /// velocity `zv` (m/s), the agent's own velocity `own` over the last
    /// `dt` (s); returns the estimated offset and velocity.
    #[inline]
    pub fn target<const D: usize>(
        &self,
        track: &mut TargetTrack<D>,
        z: Vector<D>,
        zv: Vector<D>,
        own: Vector<D>,
        dt: f64,
        first: bool,
    ) -> (Vector<D>, Vector<D>) {
        if first {
            *track = TargetTrack {
                offset: z,
                velocity: zv,
            };
            return (z, zv);
        }
        let predicted = track.offset + (own - track.velocity) * dt;
        track.offset = predicted * (1.0 - self.alpha) + z * self.alpha;
        let a = self.velocity_alpha;
        track.velocity = track.velocity * (1.0 - a) + zv * a;
        (track.offset, track.velocity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    #[test]
    fn gains_outside_zero_to_one_are_refused_with_their_name() {
        assert_eq!(MeasurementFilter::new(0.0, 0.5).unwrap_err().name, "alpha");
        assert_eq!(MeasurementFilter::new(1.5, 0.5).unwrap_err().name, "alpha");
        assert_eq!(
            MeasurementFilter::new(0.5, f64::NAN).unwrap_err().name,
            "velocity_alpha"
        );
        assert!(MeasurementFilter::new(1.0, 1.0).is_ok());
    }

    #[test]
    fn unit_gains_return_the_measurement() {
        let f = MeasurementFilter::new(1.0, 1.0).unwrap();
        let mut t = Track::default();
        f.neighbour(&mut t, Vec2::new(1.0, 0.0), Vec2::zeros(), 0.01, true);
        let z = Vec2::new(1.3, -0.2);
        assert_eq!(f.neighbour(&mut t, z, Vec2::new(0.4, 0.1), 0.01, false), z);
        let mut tt = TargetTrack::default();
        f.target(&mut tt, z, z, Vec2::zeros(), 0.01, true);
        let (r, v) = f.target(
            &mut tt,
            Vec2::new(2.0, 1.0),
            Vec2::new(0.1, 0.2),
            Vec2::new(0.5, 0.0),
            0.01,
            false,
        );
        assert_eq!((r, v), (Vec2::new(2.0, 1.0), Vec2::new(0.1, 0.2)));
    }

    /// Two agents moving at constant, different velocities: the filtered
    /// offset follows the true one (no lag once the rate state has settled)
    /// and its error's spread is the stated ratio of the noise's.
    #[test]
    fn filtered_error_is_unbiased_and_shrunk_by_the_stated_ratio() {
        let f = MeasurementFilter::new(0.3, 0.2).unwrap();
        let dt = 0.01;
        let (own, theirs) = (Vec2::new(0.3, -0.1), Vec2::new(-0.2, 0.25));
        let sigma = 0.02;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let mut track = Track::default();
        let (mut sum, mut sum2, mut n) = (Vec2::zeros(), 0.0, 0.0);
        for step in 0..40_000 {
            let t = step as f64 * dt;
            let truth = Vec2::new(2.0, 1.0) + (own - theirs) * t;
            let noise = Vec2::new(rng.sample(StandardNormal), rng.sample(StandardNormal)) * sigma;
            let est = f.neighbour(&mut track, truth + noise, own, dt, step == 0);
            if step > 2000 {
                let e = est - truth;
                sum += e;
                sum2 += e.norm_squared();
                n += 1.0;
            }
        }
        let mean = sum / n;
        let sd = (sum2 / n / 2.0).sqrt();
        assert!(mean.norm() < 0.1 * sigma, "bias {mean}");
        let ratio = sd / sigma;
        assert!(
            (ratio - f.noise_ratio()).abs() < 0.03,
            "ratio {ratio} against {}",
            f.noise_ratio()
        );
        assert!(f.noise_ratio() < 0.5);
    }

    /// The agent's own command steps: the aided filter moves its estimate
    /// with it at once, where a filter blind to it would lag.
    #[test]
    fn own_command_moves_the_estimate_without_lag() {
        let f = MeasurementFilter::new(0.1, 0.1).unwrap();
        let dt = 0.01;
        let mut track = Track::default();
        let mut truth = Vec2::new(1.0, 0.0);
        f.neighbour(&mut track, truth, Vec2::zeros(), dt, true);
        let own = Vec2::new(1.0, 0.0);
        for _ in 0..50 {
            truth += own * dt;
            let est = f.neighbour(&mut track, truth, own, dt, false);
            assert!((est - truth).norm() < 1e-12, "{est} against {truth}");
        }
    }

    #[test]
    fn target_velocity_low_pass_converges_to_the_measured_mean() {
        let f = MeasurementFilter::new(0.5, 0.05).unwrap();
        let mut tt = TargetTrack::default();
        let vt = Vec2::new(0.2, 0.1);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let mut worst: f64 = 0.0;
        for step in 0..5000 {
            let zv = vt + Vec2::new(rng.sample(StandardNormal), rng.sample(StandardNormal)) * 0.02;
            let (_, v) = f.target(&mut tt, Vec2::new(3.0, 0.0), zv, vt, 0.01, step == 0);
            if step > 500 {
                worst = worst.max((v - vt).norm());
            }
        }
        // a = 0.05 shrinks each component's spread to √(a / (2 − a)) ≈ 0.16 of σ.
        assert!(worst < 0.02, "worst velocity error {worst}");
    }
}
