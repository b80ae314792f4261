//! Measurement models: how an agent's sensors turn the true world into its
//! observation.
//!
//! Each agent owns a random stream ([`MeasurementModel::Stream`]) derived
//! from the scenario seed and the agent's index alone. An agent's draws
//! therefore never depend on other agents or on the order agents are
//! processed in, which keeps runs bit-identical whatever the thread count.

use crate::geometry::Vector;
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;

/// A sensor model for relative positions and the target velocity.
pub trait MeasurementModel<const D: usize>: Sync {
    /// Per-agent random state.
    type Stream: Clone + Send;

    /// The stream of agent `agent` (a function of the model's seed and the index only).
    fn stream(&self, agent: usize) -> Self::Stream;

    /// A measurement of the true relative position `truth` (m) of something
    /// seen from this agent, as distance and bearing.
    fn relative(&self, stream: &mut Self::Stream, truth: Vector<D>) -> Vector<D>;

    /// An estimate of the true target velocity `truth` (m/s).
    fn target_velocity(&self, stream: &mut Self::Stream, truth: Vector<D>) -> Vector<D>;

    /// Whether every measurement is the truth, unchanged, and draws nothing.
    /// The simulator then evaluates each edge's term once for both ends
    /// (see [`crate::law::Pairwise`]).
    fn is_exact(&self) -> bool {
        false
    }
}

/// Exact measurements.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Perfect;

impl<const D: usize> MeasurementModel<D> for Perfect {
    type Stream = ();

    fn stream(&self, _agent: usize) {}

    #[inline(always)]
    fn relative(&self, _: &mut (), truth: Vector<D>) -> Vector<D> {
        truth
    }

    #[inline(always)]
    fn target_velocity(&self, _: &mut (), truth: Vector<D>) -> Vector<D> {
        truth
    }

    fn is_exact(&self) -> bool {
        true
    }
}

/// Independent zero-mean Gaussian errors, drawn per agent, per quantity and
/// per sample:
///
/// * every measured distance `d` becomes `max(0, d + σ_d n)`;
/// * every measured bearing is rotated by `σ_b n` rad in the plane of the
///   first two axes (the azimuth; in 2D, the bearing);
/// * each component of the target-velocity estimate gets `σ_v n`,
///
/// with `n ~ N(0, 1)` fresh for each. A zero standard deviation draws
/// nothing. The relative vector of a measurement is rebuilt from the noisy
/// distance along the noisy bearing; a true offset of zero stays zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussianNoise {
    /// Seed of every agent's stream.
    pub seed: u64,
    /// σ_d, standard deviation of each measured distance (m), ≥ 0.
    pub distance: f64,
    /// σ_b, standard deviation of each measured bearing (rad), ≥ 0.
    pub bearing: f64,
    /// σ_v, standard deviation of each target-velocity component (m/s), ≥ 0.
    pub target_velocity: f64,
}

/// SplitMix64 finaliser: a bijective mix of 64 bits.
#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl<const D: usize> MeasurementModel<D> for GaussianNoise {
    type Stream = Pcg64Mcg;

    fn stream(&self, agent: usize) -> Pcg64Mcg {
        let hi = splitmix64(self.seed ^ splitmix64(agent as u64));
        let lo = splitmix64(hi ^ 0xD1B5_4A32_D192_ED03);
        Pcg64Mcg::new(((hi as u128) << 64) | lo as u128)
    }

    #[inline]
    fn relative(&self, stream: &mut Pcg64Mcg, truth: Vector<D>) -> Vector<D> {
        let mut v = truth;
        if self.distance > 0.0 {
            let d = v.norm();
            if d > 0.0 {
                let n: f64 = stream.sample(StandardNormal);
                v *= (d + self.distance * n).max(0.0) / d;
            }
        }
        if self.bearing > 0.0 && D >= 2 {
            let n: f64 = stream.sample(StandardNormal);
            let (s, c) = (self.bearing * n).sin_cos();
            let (x, y) = (v[0], v[1]);
            v[0] = c * x - s * y;
            v[1] = s * x + c * y;
        }
        v
    }

    #[inline]
    fn target_velocity(&self, stream: &mut Pcg64Mcg, truth: Vector<D>) -> Vector<D> {
        let mut v = truth;
        if self.target_velocity > 0.0 {
            for i in 0..D {
                let n: f64 = stream.sample(StandardNormal);
                v[i] += self.target_velocity * n;
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;

    fn model() -> GaussianNoise {
        GaussianNoise {
            seed: 7,
            distance: 0.02,
            bearing: 0.01,
            target_velocity: 0.05,
        }
    }

    #[test]
    fn same_seed_and_agent_give_the_same_draws_other_agents_differ() {
        let m = model();
        let mut a = MeasurementModel::<2>::stream(&m, 3);
        let mut b = MeasurementModel::<2>::stream(&m, 3);
        let mut c = MeasurementModel::<2>::stream(&m, 4);
        let x = Vec2::new(1.0, 2.0);
        let ra = m.relative(&mut a, x);
        assert_eq!(ra, m.relative(&mut b, x));
        assert_ne!(ra, m.relative(&mut c, x));
    }

    #[test]
    fn distance_noise_has_the_configured_standard_deviation() {
        let m = GaussianNoise {
            bearing: 0.0,
            ..model()
        };
        let mut s = MeasurementModel::<2>::stream(&m, 0);
        let x = Vec2::new(3.0, 4.0);
        let n = 20_000;
        let errs: Vec<f64> = (0..n).map(|_| m.relative(&mut s, x).norm() - 5.0).collect();
        let mean = errs.iter().sum::<f64>() / n as f64;
        let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(mean.abs() < 0.001, "mean {mean}");
        assert!((sd - 0.02).abs() < 0.001, "sd {sd}");
        // Distance-only noise keeps the bearing exactly.
        let r = m.relative(&mut s, x);
        assert!((r[1].atan2(r[0]) - 4.0f64.atan2(3.0)).abs() < 1e-12);
    }

    #[test]
    fn bearing_noise_keeps_distance_and_velocity_noise_is_per_component() {
        let m = GaussianNoise {
            distance: 0.0,
            target_velocity: 0.0,
            ..model()
        };
        let mut s = MeasurementModel::<2>::stream(&m, 1);
        let x = Vec2::new(3.0, 4.0);
        let r = m.relative(&mut s, x);
        assert!((r.norm() - 5.0).abs() < 1e-12);
        assert_ne!(r, x);
        let v = Vec2::new(0.2, 0.2);
        assert_eq!(m.target_velocity(&mut s, v), v);
        let mv = model();
        let mut s2 = MeasurementModel::<2>::stream(&mv, 1);
        assert_ne!(mv.target_velocity(&mut s2, v), v);
    }

    #[test]
    fn perfect_model_returns_the_truth() {
        let x = Vec2::new(-1.0, 0.5);
        assert_eq!(Perfect.relative(&mut (), x), x);
        assert_eq!(Perfect.target_velocity(&mut (), x), x);
    }
}
