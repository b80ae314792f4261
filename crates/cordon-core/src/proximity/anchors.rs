//! The lists' anchors (each agent's position at the last build, less the
//! anchors' mean ā) in 16-bit frames: 2 B per coordinate.
//!
//! The agents are taken in frames of [`FRAME`] consecutive indices. A
//! frame keeps an origin `o` (D numbers, m) and a step `h` (a power of two,
//! m), and each of its anchors as integers `q` with `|q| ≤ 32,000`, read
//! back as `â = o + q h`. With `r = a - ā` the anchor, `e` the largest
//! distance along an axis of a frame's anchors from the midpoint of their
//! range and `ρ` the largest `|r|` of the run's anchors, each read-back
//! coordinate is within `h / 2 + 4 u ρ` of `r`'s (`u = 2^-53`: the
//! subtraction, the frame's difference and the read-back's sum are each
//! rounded once; `q h` is exact), and the bound kept, `√D (h / 2 + 8 u
//! ρ)`, has room to spare.
//!
//! `h` is the smallest power of two with `e / h ≤ 32,000`, so a frame
//! spanning `2e` along an axis is read back to about `e / 64,000`. Where
//! agents that are consecutive by index are near each other (a ring, a
//! grid, a generated or converted formation), a frame spans a few hundred
//! spacings and its bound is a small fraction of the skin. A frame whose
//! bound would be more than `skin / 64` and more than single precision's
//! (`2^-24 ρ`, agents consecutive by index but far apart) keeps its
//! anchors in single precision instead (4 B per coordinate more), so the
//! lists' validity never costs more than the `skin / 64` or single
//! precision's rounding that the measured displacements then add.

use rayon::prelude::*;

use crate::geometry::Vector;

/// Agents per frame.
pub(super) const FRAME: usize = 256;
/// The largest `|q|` a frame's step allows (below `i16::MAX`, so that no
/// rounding reaches the end of the range).
const SPAN: f64 = 32_000.0;
/// The unit roundoff of double precision, `2^-53`.
const U: f64 = f64::EPSILON * 0.5;
/// The smallest step, a normal number: `q h` is then exact.
const MIN_STEP: f64 = 1.0 / (1u128 << 100) as f64;

/// One frame's origin and step.
#[derive(Clone, Copy, Debug, Default)]
struct Frame {
    /// `o` (m), the first D used.
    origin: [f64; 3],
    /// `h` (m); 0 for a frame kept in single precision.
    step: f64,
    /// Where a single-precision frame's coordinates start in `wide`.
    wide: usize,
}

/// The anchors of one build.
#[derive(Clone, Debug, Default)]
pub(super) struct Anchors {
    /// ā, the mean of the positions kept (m), the first D used.
    pub(super) mean: [f64; 3],
    /// `q`, D per agent (0 in a single-precision frame).
    q: Vec<i16>,
    frames: Vec<Frame>,
    /// The single-precision frames' `r`, D per agent, frame after frame.
    wide: Vec<f32>,
    /// A bound on `|â - r|` for every agent (m).
    pub(super) err: f64,
    /// `Σ |â|²` over the agents (m²).
    pub(super) var: f64,
}

/// The smallest power of two `h ≥ MIN_STEP` with `e / h ≤ SPAN`.
fn step_for(e: f64) -> f64 {
    let mut h = MIN_STEP;
    if e > h * SPAN {
        let exp = (e / SPAN).log2().floor() as i32;
        h = f64::from_bits(((exp.clamp(-1000, 1000) + 1023) as u64) << 52);
        while e / h > SPAN {
            h *= 2.0;
        }
        while h * 0.5 >= MIN_STEP && e / (h * 0.5) <= SPAN {
            h *= 0.5;
        }
    }
    h
}

impl Anchors {
    /// Bytes held.
    pub(super) fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.q.capacity() * size_of::<i16>()
            + self.frames.capacity() * size_of::<Frame>()
            + self.wide.capacity() * size_of::<f32>()
    }

    /// Keeps `positions` less their mean, with the frames' bound no looser
    /// than `skin / 64` (m) or single precision's; in parallel by frames
    /// if `parallel` (the same anchors either way).
    pub(super) fn keep<const D: usize>(&mut self, positions: &[Vector<D>], skin: f64, parallel: bool) {
        let n = positions.len();
        self.mean = [0.0; 3];
        for p in positions {
            for i in 0..D {
                self.mean[i] += p[i];
            }
        }
        for m in &mut self.mean[..D] {
            *m /= n as f64;
        }
        let mean = self.mean;
        let r = |p: &Vector<D>| -> [f64; D] { std::array::from_fn(|i| p[i] - mean[i]) };
        let far2 = |p: &[Vector<D>]| {
            p.iter()
                .map(|p| r(p).iter().map(|v| v * v).sum::<f64>())
                .fold(0.0, f64::max)
        };
        let rho = if parallel {
            positions.par_chunks(FRAME).map(far2).reduce(|| 0.0, f64::max)
        } else {
            far2(positions)
        }
        .sqrt();
        let single = rho * (f64::from(f32::EPSILON) * 0.5) * (1.0 + 1e-6) + 1e-40;
        let room = (skin / 64.0).max(single);
        let root_d = (D as f64).sqrt() * (1.0 + 1e-9);
        // Each frame's origin, step and integers, and its bound (0 for a
        // frame that goes to single precision).
        let quantise = |(p, q): (&[Vector<D>], &mut [i16])| -> (Frame, f64) {
            let mut lo = [f64::INFINITY; D];
            let mut hi = [f64::NEG_INFINITY; D];
            for p in p {
                let v = r(p);
                for i in 0..D {
                    lo[i] = lo[i].min(v[i]);
                    hi[i] = hi[i].max(v[i]);
                }
            }
            let mut frame = Frame::default();
            let mut e: f64 = 0.0;
            for i in 0..D {
                frame.origin[i] = 0.5 * lo[i] + 0.5 * hi[i];
                e = e.max(hi[i] - frame.origin[i]).max(frame.origin[i] - lo[i]);
            }
            // (The differences above are rounded: a little room.)
            let h = step_for(e * (1.0 + 4.0 * U) + 4.0 * U * rho);
            let bound = root_d * (0.5 * h + 8.0 * U * rho);
            // (A NaN bound goes to single precision.)
            if !bound.partial_cmp(&room).is_some_and(std::cmp::Ordering::is_le) {
                q.fill(0);
                return (frame, 0.0);
            }
            frame.step = h;
            for (p, q) in p.iter().zip(q.chunks_exact_mut(D)) {
                let v = r(p);
                for i in 0..D {
                    q[i] = ((v[i] - frame.origin[i]) / h).round().clamp(-SPAN, SPAN) as i16;
                }
            }
            (frame, bound)
        };
        self.q.clear();
        self.q.resize(n * D, 0);
        let done: Vec<(Frame, f64)> = if parallel {
            positions
                .par_chunks(FRAME)
                .zip(self.q.par_chunks_mut(FRAME * D))
                .map(quantise)
                .collect()
        } else {
            positions
                .chunks(FRAME)
                .zip(self.q.chunks_mut(FRAME * D))
                .map(quantise)
                .collect()
        };
        self.frames.clear();
        self.frames.reserve_exact(done.len());
        self.wide.clear();
        self.err = 0.0;
        for (c, &(mut frame, bound)) in done.iter().enumerate() {
            if frame.step == 0.0 {
                frame.wide = self.wide.len();
                let p = &positions[c * FRAME..((c + 1) * FRAME).min(n)];
                self.wide
                    .extend(p.iter().flat_map(|p| r(p).into_iter().map(|v| v as f32)));
                self.err = self.err.max(single);
            }
            self.err = self.err.max(bound);
            self.frames.push(frame);
        }
        self.wide.shrink_to_fit();
        let sum = |c: usize, p: &[Vector<D>]| {
            let mut s = 0.0;
            self.each(c * FRAME, p, |_, a| s += a.iter().map(|v| v * v).sum::<f64>());
            s
        };
        let sums: Vec<f64> = if parallel {
            positions
                .par_chunks(FRAME)
                .enumerate()
                .map(|(c, p)| sum(c, p))
                .collect()
        } else {
            positions
                .chunks(FRAME)
                .enumerate()
                .map(|(c, p)| sum(c, p))
                .collect()
        };
        self.var = sums.iter().sum();
    }

    /// Calls `f(x_k, â_k)` for the agents `k0..k0 + p.len()` (`k0` a
    /// multiple of [`FRAME`]) at positions `p`, in order.
    #[inline(always)]
    pub(super) fn each<const D: usize>(
        &self,
        k0: usize,
        p: &[Vector<D>],
        mut f: impl FnMut(&Vector<D>, [f64; D]),
    ) {
        debug_assert_eq!(k0 % FRAME, 0);
        for (c, p) in p.chunks(FRAME).enumerate() {
            let k = k0 + c * FRAME;
            let frame = &self.frames[k / FRAME];
            if frame.step > 0.0 {
                let (o, h) = (&frame.origin, frame.step);
                for (x, q) in p.iter().zip(self.q[k * D..].chunks_exact(D)) {
                    f(x, std::array::from_fn(|i| o[i] + f64::from(q[i]) * h));
                }
            } else {
                for (x, w) in p.iter().zip(self.wide[frame.wide..].chunks_exact(D)) {
                    f(x, std::array::from_fn(|i| f64::from(w[i])));
                }
            }
        }
    }

    /// How many frames keep single precision.
    #[cfg(test)]
    pub(super) fn single_frames(&self) -> usize {
        self.frames.iter().filter(|f| f.step == 0.0).count()
    }
}
