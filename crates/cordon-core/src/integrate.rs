//! Adaptive embedded Runge-Kutta integration: Dormand-Prince 5(4).
//!
//! The problem is an [`OdeSystem`] that writes its derivative into an output
//! argument; the stepper [`Dopri5`] owns all its scratch (allocated once in
//! [`Dopri5::new`]), so integrating allocates nothing.
//!
//! Method (Dormand and Prince 1980; Hairer, Nørsett and Wanner, *Solving
//! Ordinary Differential Equations I*, II.5): seven stages with the FSAL
//! property, fifth-order solution, embedded fourth-order error estimate
//! `err = sqrt(mean_i((y5_i - y4_i) / (atol + rtol max(|y_i|, |y_new,i|)))²)`,
//! step accepted when `err <= 1`, next step `h · min(5, max(0.2, 0.9 err^-1/5))`
//! (no growth right after a rejection).

// Index loops mirror the Butcher tableau, stage by stage.
#![allow(clippy::needless_range_loop)]

use thiserror::Error;

/// `dy/dt = f(t, y)`.
pub trait OdeSystem {
    /// Writes `f(t, y)` into `dy` (same length as `y`).
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]);

    /// Whether `y` at `t` is a state the true solution can reach (for
    /// example, inside a barrier's domain). A step that ends outside is
    /// rejected and retried smaller, like one that misses the tolerance.
    fn admissible(&mut self, _t: f64, _y: &[f64]) -> bool {
        true
    }

    /// The point the relative tolerance is measured from at `t`, per
    /// component (zeros by default). A system whose solution is invariant
    /// under translation gives the moving frame's origin here, so the error
    /// control, and the steps it picks, do not depend on where the scene is.
    fn origin(&mut self, _t: f64, out: &mut [f64]) {
        out.fill(0.0);
    }
}

/// Why integration stopped early.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum IntegrationError {
    /// The step needed for the tolerance fell below the resolution of t.
    #[error("stopped at t = {t}: step size underflow (h = {h})")]
    StepSizeUnderflow {
        /// Time reached (s).
        t: f64,
        /// Step size that was too small (s).
        h: f64,
    },
    /// More steps than allowed.
    #[error("stopped at t = {t}: more than {max_steps} steps")]
    TooManySteps {
        /// Time reached (s).
        t: f64,
        /// The limit.
        max_steps: usize,
    },
    /// The derivative or the solution became NaN or infinite.
    #[error("stopped at t = {t}: the solution is not finite")]
    NonFinite {
        /// Time reached (s).
        t: f64,
    },
    /// The step observer asked to stop.
    #[error("stopped at t = {t} by the observer")]
    Stopped {
        /// Time reached (s).
        t: f64,
    },
}

/// What an integration did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Evaluations of the right-hand side.
    pub evaluations: usize,
}

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Dormand-Prince 5(4) stepper with its scratch.
#[derive(Clone, Debug)]
pub struct Dopri5 {
    /// Relative tolerance, > 0.
    pub rtol: f64,
    /// Absolute tolerance, > 0.
    pub atol: f64,
    /// Largest step allowed (s).
    pub max_step: f64,
    /// Most accepted + rejected steps allowed.
    pub max_steps: usize,
    k: [Vec<f64>; 7],
    ytmp: Vec<f64>,
    ynew: Vec<f64>,
    origin: Vec<f64>,
}

impl Dopri5 {
    /// A stepper for systems of dimension `n`.
    pub fn new(n: usize, rtol: f64, atol: f64) -> Self {
        Self {
            rtol,
            atol,
            max_step: f64::INFINITY,
            max_steps: 10_000_000,
            k: std::array::from_fn(|_| vec![0.0; n]),
            ytmp: vec![0.0; n],
            ynew: vec![0.0; n],
            origin: vec![0.0; n],
        }
    }

    fn initial_step(&mut self, sys: &mut impl OdeSystem, t0: f64, y: &[f64], span: f64) -> f64 {
        // Hairer's heuristic (HNW I, II.4).
        let n = y.len().max(1) as f64;
        sys.origin(t0, &mut self.origin);
        // Components measured from the system's origin.
        let rel: Vec<f64> = y.iter().zip(&self.origin).map(|(v, o)| v - o).collect();
        let sc = |yi: f64| self.atol + self.rtol * yi.abs();
        let d0 = (rel.iter().map(|&v| (v / sc(v)).powi(2)).sum::<f64>() / n).sqrt();
        let d1 = (rel
            .iter()
            .zip(&self.k[0])
            .map(|(&v, &f)| (f / sc(v)).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        let h0 = h0.min(span).min(self.max_step);
        for i in 0..y.len() {
            self.ytmp[i] = y[i] + h0 * self.k[0][i];
        }
        let (k0, rest) = self.k.split_at_mut(1);
        sys.rhs(t0 + h0, &self.ytmp, &mut rest[0]);
        let d2 = (rel
            .iter()
            .zip(k0[0].iter().zip(&rest[0]))
            .map(|(&v, (&a, &b))| ((b - a) / sc(v)).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
            / h0;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(0.2)
        };
        (100.0 * h0).min(h1).min(span).min(self.max_step)
    }

    /// Integrates `y` from `t0` to `t_end` in place.
    ///
    /// `on_step(t, y, dy)` is called at `t0` and after every accepted step
    /// with the solution and its derivative there (from the FSAL stage, so
    /// it costs no extra evaluation); returning `false` stops integration
    /// with [`IntegrationError::Stopped`].
    pub fn integrate(
        &mut self,
        sys: &mut impl OdeSystem,
        t0: f64,
        t_end: f64,
        y: &mut [f64],
        mut on_step: impl FnMut(f64, &[f64], &[f64]) -> bool,
    ) -> Result<Stats, IntegrationError> {
        let n = y.len();
        assert_eq!(n, self.ytmp.len(), "system dimension does not match the stepper");
        let mut stats = Stats::default();
        let mut t = t0;
        sys.rhs(t, y, &mut self.k[0]);
        stats.evaluations += 1;
        if !on_step(t, y, &self.k[0]) {
            return Err(IntegrationError::Stopped { t });
        }
        if t_end <= t0 {
            return Ok(stats);
        }
        let mut h = self.initial_step(sys, t0, y, t_end - t0);
        stats.evaluations += 1;
        let mut last_rejected = false;
        loop {
            if stats.accepted + stats.rejected >= self.max_steps {
                return Err(IntegrationError::TooManySteps {
                    t,
                    max_steps: self.max_steps,
                });
            }
            let remaining = t_end - t;
            // A step that would leave less than 1 % of itself to go is
            // stretched to the end, so the run never ends on a sliver
            // (rounding can leave one as small as an ulp of t).
            let last = h * 1.01 >= remaining;
            if last {
                h = remaining;
            }
            if h <= f64::EPSILON * t.abs().max(1.0) * 4.0 {
                return Err(IntegrationError::StepSizeUnderflow { t, h });
            }
            self.stages(sys, t, h, y);
            stats.evaluations += 6;
            sys.origin(t, &mut self.origin);
            let mut err = 0.0;
            for i in 0..n {
                let k = &self.k;
                let e = h
                    * (E1 * k[0][i]
                        + E3 * k[2][i]
                        + E4 * k[3][i]
                        + E5 * k[4][i]
                        + E6 * k[5][i]
                        + E7 * k[6][i]);
                let o = self.origin[i];
                let sc = self.atol + self.rtol * (y[i] - o).abs().max((self.ynew[i] - o).abs());
                err += (e / sc) * (e / sc);
            }
            let err = (err / n.max(1) as f64).sqrt();
            if !err.is_finite() {
                if h < 1e-300 {
                    return Err(IntegrationError::NonFinite { t });
                }
                h *= 0.1;
                stats.rejected += 1;
                last_rejected = true;
                continue;
            }
            let fac = if err == 0.0 { 5.0 } else { 0.9 * err.powf(-0.2) };
            if err <= 1.0 && !sys.admissible(t + h, &self.ynew) {
                stats.rejected += 1;
                h *= 0.25;
                last_rejected = true;
                continue;
            }
            if err <= 1.0 {
                stats.accepted += 1;
                t = if last { t_end } else { t + h };
                y.copy_from_slice(&self.ynew);
                self.k.swap(0, 6);
                if !on_step(t, y, &self.k[0]) {
                    return Err(IntegrationError::Stopped { t });
                }
                if last {
                    return Ok(stats);
                }
                let fac = if last_rejected { fac.min(1.0) } else { fac };
                h = (h * fac.clamp(0.2, 5.0)).min(self.max_step);
                last_rejected = false;
            } else {
                stats.rejected += 1;
                h *= fac.clamp(0.2, 1.0);
                last_rejected = true;
            }
        }
    }

    fn stages(&mut self, sys: &mut impl OdeSystem, t: f64, h: f64, y: &[f64]) {
        let n = y.len();
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let yt = &mut self.ytmp;
        for i in 0..n {
            yt[i] = y[i] + h * A21 * k1[i];
        }
        sys.rhs(t + C2 * h, yt, k2);
        for i in 0..n {
            yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        sys.rhs(t + C3 * h, yt, k3);
        for i in 0..n {
            yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        sys.rhs(t + C4 * h, yt, k4);
        for i in 0..n {
            yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        sys.rhs(t + C5 * h, yt, k5);
        for i in 0..n {
            yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        sys.rhs(t + h, yt, k6);
        let yn = &mut self.ynew;
        for i in 0..n {
            yn[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        }
        sys.rhs(t + h, yn, k7);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Durations whose last step rounding once left as a sliver of an ulp
    /// end exactly at `t_end`, without a step-size underflow.
    #[test]
    fn short_integrations_end_exactly_without_a_sliver_step() {
        for k in 1..=200 {
            let t_end = k as f64 * 0.00037;
            let mut d = Dopri5::new(1, 1e-8, 1e-10);
            d.max_step = t_end / 7.3;
            let mut y = [1.0];
            let mut last = 0.0;
            d.integrate(&mut Decay(0.7), 0.0, t_end, &mut y, |t, _, _| {
                last = t;
                true
            })
            .unwrap_or_else(|e| panic!("t_end = {t_end}: {e}"));
            assert_eq!(last, t_end);
            assert!((y[0] - (-0.7 * t_end).exp()).abs() < 1e-9);
        }
    }

    struct Decay(f64);
    impl OdeSystem for Decay {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = -self.0 * y[0];
        }
    }

    struct Oscillator;
    impl OdeSystem for Oscillator {
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = y[1];
            dy[1] = -y[0];
        }
    }

    /// y' = y cos t, y(0) = 1 has y = exp(sin t): time-dependent, nonlinear in t.
    struct ExpSin;
    impl OdeSystem for ExpSin {
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = y[0] * t.cos();
        }
    }

    #[test]
    fn exponential_decay_matches_closed_form_within_tolerance() {
        let mut y = [1.0];
        let mut s = Dopri5::new(1, 1e-10, 1e-12);
        let stats = s
            .integrate(&mut Decay(2.0), 0.0, 3.0, &mut y, |_, _, _| true)
            .unwrap();
        assert!((y[0] - (-6.0f64).exp()).abs() < 1e-10, "{}", y[0]);
        assert!(stats.accepted > 5);
    }

    #[test]
    fn harmonic_oscillator_returns_after_one_period() {
        let mut y = [1.0, 0.0];
        let mut s = Dopri5::new(2, 1e-10, 1e-12);
        s.integrate(
            &mut Oscillator,
            0.0,
            2.0 * std::f64::consts::PI,
            &mut y,
            |_, _, _| true,
        )
        .unwrap();
        assert!((y[0] - 1.0).abs() < 1e-8 && y[1].abs() < 1e-8, "{y:?}");
    }

    #[test]
    fn time_dependent_problem_and_observer_sees_every_accepted_step() {
        let mut y = [1.0];
        let mut s = Dopri5::new(1, 1e-9, 1e-12);
        let mut last_t = -1.0;
        let mut calls = 0;
        let stats = s
            .integrate(&mut ExpSin, 0.0, 10.0, &mut y, |t, y, dy| {
                assert!(t > last_t);
                // The derivative handed to the observer is f(t, y).
                assert!((dy[0] - y[0] * t.cos()).abs() < 1e-12);
                last_t = t;
                calls += 1;
                true
            })
            .unwrap();
        assert_eq!(calls, stats.accepted + 1);
        assert_eq!(last_t, 10.0);
        assert!((y[0] - 10.0f64.sin().exp()).abs() < 1e-7);
    }

    #[test]
    fn looser_tolerance_takes_fewer_steps_and_error_scales_like_fifth_order() {
        let run = |tol: f64| {
            let mut y = [1.0, 0.0];
            let mut s = Dopri5::new(2, tol, tol);
            let st = s
                .integrate(&mut Oscillator, 0.0, 20.0, &mut y, |_, _, _| true)
                .unwrap();
            (
                st.accepted,
                (y[0] - 20.0f64.cos()).abs().max((y[1] + 20.0f64.sin()).abs()),
            )
        };
        let (n_loose, e_loose) = run(1e-5);
        let (n_tight, e_tight) = run(1e-10);
        assert!(n_tight > n_loose);
        assert!(e_tight < e_loose);
        // Steps grow like tol^(-1/5): 1e5 in tolerance is ~10x in steps.
        let ratio = n_tight as f64 / n_loose as f64;
        assert!((5.0..20.0).contains(&ratio), "step ratio {ratio}");
    }

    #[test]
    fn observer_can_stop_integration() {
        let mut y = [1.0];
        let mut s = Dopri5::new(1, 1e-6, 1e-9);
        let r = s.integrate(&mut Decay(1.0), 0.0, 5.0, &mut y, |t, _, _| t < 1.0);
        assert!(matches!(r, Err(IntegrationError::Stopped { t }) if t >= 1.0));
    }

    /// y' = 1 from 0, admissible only while y < 0.5 + t / 2: the admissible
    /// check makes the solver refuse to step past it, so it stops with an
    /// underflow instead of returning an inadmissible state.
    struct Fence;
    impl OdeSystem for Fence {
        fn rhs(&mut self, _t: f64, _y: &[f64], dy: &mut [f64]) {
            dy[0] = 1.0;
        }
        fn admissible(&mut self, t: f64, y: &[f64]) -> bool {
            y[0] < 0.5 + t / 2.0
        }
    }

    #[test]
    fn inadmissible_steps_are_rejected() {
        let mut y = [0.0];
        let mut s = Dopri5::new(1, 1e-6, 1e-9);
        let mut last = 0.0;
        let r = s.integrate(&mut Fence, 0.0, 5.0, &mut y, |t, y, _| {
            assert!(y[0] < 0.5 + t / 2.0, "inadmissible state accepted at t = {t}");
            last = t;
            true
        });
        assert!(r.is_err());
        assert!(last < 1.0);
    }

    #[test]
    fn max_step_is_respected() {
        let mut y = [1.0];
        let mut s = Dopri5::new(1, 1e-3, 1e-3);
        s.max_step = 0.1;
        let mut prev = 0.0;
        s.integrate(&mut Decay(0.01), 0.0, 2.0, &mut y, |t, _, _| {
            assert!(t - prev <= 0.1 + 1e-12);
            prev = t;
            true
        })
        .unwrap();
    }
}
