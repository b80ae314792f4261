//! Measurement models: how an agent's sensors turn the true world into its
//! observation.
//!
//! Each agent draws, at each decide, from a random stream
//! ([`MeasurementModel::Stream`]) that is a function of the scenario seed,
//! the agent's index and the decide's number alone: a counter-based
//! scheme, so a run keeps no random state between decides. An agent's
//! draws therefore never depend on other agents or on the order agents
//! are processed in, which keeps runs bit-identical whatever the thread
//! count.

use crate::geometry::Vector;
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;

/// A sensor model for relative positions and the target velocity.
pub trait MeasurementModel<const D: usize>: Sync {
    /// The random state of one agent's decide, built by [`Self::stream`]
    /// and dropped after it.
    type Stream;

    /// The random part of one [`Self::relative`] measurement, drawn apart
    /// from the arithmetic that applies it (see [`Self::draw_relative`]).
    type Draw: Copy + Default + Send;

    /// What every agent's stream of one decide shares, computed once per
    /// decide by [`Self::decide_key`].
    type Key: Copy + Send + Sync;

    /// The key of decide number `decide` (0 for a run's first decide): a
    /// function of the model's seed and the number only.
    fn decide_key(&self, decide: u64) -> Self::Key;

    /// The stream agent `agent` draws from at the decide of `key`: a
    /// function of the key and the index only.
    fn stream(&self, key: Self::Key, agent: usize) -> Self::Stream;

    /// A measurement of the true relative position `truth` (m) of something
    /// seen from this agent, as distance and bearing.
    fn relative(&self, stream: &mut Self::Stream, truth: Vector<D>) -> Vector<D>;

    /// An estimate of the true target velocity `truth` (m/s).
    fn target_velocity(&self, stream: &mut Self::Stream, truth: Vector<D>) -> Vector<D>;

    /// The draws [`Self::relative`] takes from `stream` for a true offset
    /// whose squared length is `s` (m²), in the same order.
    ///
    /// `relative(stream, x)` and `apply_relative` of `[x]`, `[|x|²]` and
    /// `[draw_relative(stream, |x|²)]` give the same bits and leave the
    /// stream in the same state, so a simulator can draw an agent's
    /// measurements first and apply many agents' side by side.
    fn draw_relative(&self, stream: &mut Self::Stream, s: f64) -> Self::Draw;

    /// Turns each true offset `offsets[i]` (m), with `squares[i] = |offsets[i]|²`
    /// (m²) as `nalgebra` computes it, into its measurement with the draws
    /// `draws[i]`, in place.
    fn apply_relative(&self, offsets: &mut [Vector<D>], squares: &[f64], draws: &[Self::Draw]);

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
    type Draw = ();
    type Key = ();

    fn decide_key(&self, _decide: u64) {}

    fn stream(&self, _key: (), _agent: usize) {}

    #[inline(always)]
    fn relative(&self, _: &mut (), truth: Vector<D>) -> Vector<D> {
        truth
    }

    #[inline(always)]
    fn target_velocity(&self, _: &mut (), truth: Vector<D>) -> Vector<D> {
        truth
    }

    #[inline(always)]
    fn draw_relative(&self, _: &mut (), _s: f64) {}

    #[inline(always)]
    fn apply_relative(&self, _: &mut [Vector<D>], _: &[f64], _: &[()]) {}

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
///
/// The normals come from `rand_distr`'s ziggurat on a `Pcg64Mcg` whose
/// 128-bit state is keyed by the seed `s`, the agent `k` and the decide
/// number `n`:
///
/// ```text
/// a = h(s ⊕ h(n)),  b = h(a ⊕ c)         (the decide's key, shared by its agents)
/// state(k, n) = h(a ⊕ k) · 2^64 + h(b ⊕ k)
/// ```
///
/// with `h` the SplitMix64 finaliser, a bijection of 64 bits, and `c` a
/// fixed odd constant. For one decide the agents' high words are distinct,
/// so no two agents of a decide share a stream.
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

impl GaussianNoise {
    /// One relative measurement of `truth` (`s = |truth|²`) with the draws `w`.
    #[inline(always)]
    fn apply_one<const D: usize>(&self, truth: Vector<D>, s: f64, w: (f64, f64)) -> Vector<D> {
        let mut v = truth;
        if self.distance > 0.0 {
            v = self.scale_one(v, s, w.0);
        }
        if self.bearing > 0.0 && D >= 2 {
            v = turn(v, self.bearing * w.1);
        }
        v
    }

    /// `v · max(0, d + σ_d n) / d` with `d = √s`, or `v` if `d` is not positive.
    #[inline(always)]
    fn scale_one<const D: usize>(&self, v: Vector<D>, s: f64, n: f64) -> Vector<D> {
        let d = s.sqrt();
        if d > 0.0 {
            v * ((d + self.distance * n).max(0.0) / d)
        } else {
            v
        }
    }
}

/// `v` turned by `angle` (rad) in the plane of its first two axes.
#[inline(always)]
fn turn<const D: usize>(mut v: Vector<D>, angle: f64) -> Vector<D> {
    let (s, c) = angle.sin_cos();
    let (x, y) = (v[0], v[1]);
    v[0] = c * x - s * y;
    v[1] = s * x + c * y;
    v
}

impl<const D: usize> MeasurementModel<D> for GaussianNoise {
    type Stream = Pcg64Mcg;
    type Draw = (f64, f64);
    /// `(a, b)` of the type's docs.
    type Key = (u64, u64);

    fn decide_key(&self, decide: u64) -> (u64, u64) {
        let a = splitmix64(self.seed ^ splitmix64(decide));
        (a, splitmix64(a ^ 0xD1B5_4A32_D192_ED03))
    }

    #[inline(always)]
    fn stream(&self, (a, b): (u64, u64), agent: usize) -> Pcg64Mcg {
        let hi = splitmix64(a ^ agent as u64);
        let lo = splitmix64(b ^ agent as u64);
        Pcg64Mcg::new(((hi as u128) << 64) | lo as u128)
    }

    #[inline]
    fn relative(&self, stream: &mut Pcg64Mcg, truth: Vector<D>) -> Vector<D> {
        let s = truth.norm_squared();
        let w = MeasurementModel::<D>::draw_relative(self, stream, s);
        self.apply_one(truth, s, w)
    }

    /// The distance draw (0 when none is taken) and the bearing draw.
    #[inline(always)]
    fn draw_relative(&self, stream: &mut Pcg64Mcg, s: f64) -> (f64, f64) {
        // `d > 0` for `d = √s` exactly when `s > 0` (NaN included).
        let n = if self.distance > 0.0 && s > 0.0 {
            stream.sample(StandardNormal)
        } else {
            0.0
        };
        let b = if self.bearing > 0.0 && D >= 2 {
            stream.sample(StandardNormal)
        } else {
            0.0
        };
        (n, b)
    }

    /// The distance factors `max(0, d + σ_d n) / d` four at a time in
    /// vector lanes (square root and division are correctly rounded in
    /// both, so the same bits as [`Self::relative`]); the bearings' turns
    /// one at a time.
    #[inline(always)]
    fn apply_relative(&self, offsets: &mut [Vector<D>], squares: &[f64], draws: &[(f64, f64)]) {
        use wide::f64x4;
        let n = offsets.len().min(squares.len()).min(draws.len());
        let (offsets, squares, draws) = (&mut offsets[..n], &squares[..n], &draws[..n]);
        if self.distance > 0.0 {
            let sigma = f64x4::splat(self.distance);
            let mut x = offsets.chunks_exact_mut(4);
            let mut s = squares.chunks_exact(4);
            let mut w = draws.chunks_exact(4);
            for ((x, s), w) in (&mut x).zip(&mut s).zip(&mut w) {
                let d = f64x4::new(s.try_into().expect("4 lanes")).sqrt();
                let z = f64x4::new([w[0].0, w[1].0, w[2].0, w[3].0]);
                // Where d is 0 or NaN the scalar code keeps the offset:
                // a factor of 1 does too.
                let f = wide::Select::select(
                    d.simd_gt(f64x4::ZERO),
                    (d + sigma * z).max(f64x4::ZERO) / d,
                    f64x4::ONE,
                )
                .to_array();
                for (x, f) in x.iter_mut().zip(f) {
                    *x *= f;
                }
            }
            for ((x, &s), w) in x
                .into_remainder()
                .iter_mut()
                .zip(s.remainder())
                .zip(w.remainder())
            {
                *x = self.scale_one(*x, s, w.0);
            }
        }
        if self.bearing > 0.0 && D >= 2 {
            for (x, w) in offsets.iter_mut().zip(draws) {
                *x = turn(*x, self.bearing * w.1);
            }
        }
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

    /// Agent `k`'s stream at decide `n`.
    fn stream_at(m: &GaussianNoise, k: usize, n: u64) -> Pcg64Mcg {
        MeasurementModel::<2>::stream(m, MeasurementModel::<2>::decide_key(m, n), k)
    }

    /// Agent `k`'s stream at a run's first decide.
    fn first_stream(m: &GaussianNoise, k: usize) -> Pcg64Mcg {
        stream_at(m, k, 0)
    }

    fn model() -> GaussianNoise {
        GaussianNoise {
            seed: 7,
            distance: 0.02,
            bearing: 0.01,
            target_velocity: 0.05,
        }
    }

    #[test]
    fn same_seed_agent_and_decide_give_the_same_draws_other_agents_and_decides_differ() {
        let m = model();
        let x = Vec2::new(1.0, 2.0);
        let draw = |k: usize, n: u64| m.relative(&mut stream_at(&m, k, n), x);
        let ra = draw(3, 5);
        assert_eq!(ra, draw(3, 5));
        assert_ne!(ra, draw(4, 5));
        assert_ne!(ra, draw(3, 6));
        let other = GaussianNoise { seed: 8, ..m };
        assert_ne!(ra, other.relative(&mut stream_at(&other, 3, 5), x));
    }

    #[test]
    fn no_two_agents_or_decides_start_the_same_stream() {
        use rand::Rng;
        let m = model();
        let mut first: Vec<u64> = (0..2000)
            .flat_map(|k| (0..200).map(move |n| (k, n)))
            .map(|(k, n)| stream_at(&m, k, n).next_u64())
            .collect();
        first.sort_unstable();
        first.dedup();
        assert_eq!(first.len(), 2000 * 200);
    }

    #[test]
    fn draws_across_agents_and_decides_are_standard_normal_and_uncorrelated() {
        // The first normal of each (agent, decide) stream, over neighbouring
        // agents and consecutive decides: mean 0, variance 1, and no
        // correlation between agent k's and agent k + 1's, nor between
        // decide n's and decide n + 1's.
        let m = model();
        let (na, nd) = (400usize, 100u64);
        let z: Vec<f64> = (0..na)
            .flat_map(|k| (0..nd).map(move |n| (k, n)))
            .map(|(k, n)| stream_at(&m, k, n).sample(StandardNormal))
            .collect();
        let len = z.len() as f64;
        let mean = z.iter().sum::<f64>() / len;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / len;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
        let at = |k: usize, n: u64| z[k * nd as usize + n as usize];
        let corr =
            |pairs: Vec<(f64, f64)>| pairs.iter().map(|(a, b)| a * b).sum::<f64>() / pairs.len() as f64;
        let agents = corr(
            (0..na - 1)
                .flat_map(|k| (0..nd).map(move |n| (at(k, n), at(k + 1, n))))
                .collect(),
        );
        let decides = corr(
            (0..na)
                .flat_map(|k| (0..nd - 1).map(move |n| (at(k, n), at(k, n + 1))))
                .collect(),
        );
        assert!(agents.abs() < 0.02, "neighbouring agents {agents}");
        assert!(decides.abs() < 0.02, "consecutive decides {decides}");
    }

    #[test]
    fn distance_noise_has_the_configured_standard_deviation() {
        let m = GaussianNoise {
            bearing: 0.0,
            ..model()
        };
        let mut s = first_stream(&m, 0);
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
        let mut s = first_stream(&m, 1);
        let x = Vec2::new(3.0, 4.0);
        let r = m.relative(&mut s, x);
        assert!((r.norm() - 5.0).abs() < 1e-12);
        assert_ne!(r, x);
        let v = Vec2::new(0.2, 0.2);
        assert_eq!(m.target_velocity(&mut s, v), v);
        let mv = model();
        let mut s2 = first_stream(&mv, 1);
        assert_ne!(mv.target_velocity(&mut s2, v), v);
    }

    /// Offsets of every kind: ordinary, zero, tiny, huge, infinite, NaN.
    fn offset() -> impl proptest::strategy::Strategy<Value = Vec2> {
        use proptest::prelude::*;
        let c = prop_oneof![
            6 => -50.0f64..50.0,
            1 => Just(0.0),
            1 => Just(-0.0),
            1 => Just(1e-300),
            1 => Just(1e300),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NAN),
        ];
        (c.clone(), c).prop_map(|(x, y)| Vec2::new(x, y))
    }

    proptest::proptest! {
        /// Drawing first and applying many side by side (in vector lanes
        /// and the scalar remainder) gives each measurement `relative`
        /// gives, bit for bit, and leaves the stream where it leaves it.
        #[test]
        fn draws_applied_in_lanes_equal_each_relative_measurement_bit_for_bit(
            truths in proptest::collection::vec(offset(), 0..23),
            distance in proptest::prop_oneof![proptest::strategy::Just(0.0), 1e-3f64..2.0],
            bearing in proptest::prop_oneof![proptest::strategy::Just(0.0), 1e-3f64..0.5],
            agent in 0usize..1000,
            decide in 0u64..1_000_000,
        ) {
            let m = GaussianNoise { seed: 11, distance, bearing, target_velocity: 0.1 };
            let mut one = stream_at(&m, agent, decide);
            let each: Vec<Vec2> = truths.iter().map(|&x| m.relative(&mut one, x)).collect();
            let mut batch = stream_at(&m, agent, decide);
            let squares: Vec<f64> = truths.iter().map(|x| x.norm_squared()).collect();
            let draws: Vec<(f64, f64)> = squares
                .iter()
                .map(|&s| MeasurementModel::<2>::draw_relative(&m, &mut batch, s))
                .collect();
            let mut applied = truths.clone();
            m.apply_relative(&mut applied, &squares, &draws);
            let bits = |v: &[Vec2]| v.iter().flat_map(|x| [x[0].to_bits(), x[1].to_bits()]).collect::<Vec<_>>();
            proptest::prop_assert_eq!(bits(&applied), bits(&each));
            let next = |s: &mut Pcg64Mcg| -> f64 { s.sample(StandardNormal) };
            proptest::prop_assert_eq!(next(&mut batch).to_bits(), next(&mut one).to_bits());
        }
    }

    #[test]
    fn perfect_model_returns_the_truth() {
        let x = Vec2::new(-1.0, 0.5);
        assert_eq!(Perfect.relative(&mut (), x), x);
        assert_eq!(Perfect.target_velocity(&mut (), x), x);
    }
}
