//! Each agent's estimate of each neighbour, fusing its lidar and camera.
//!
//! A Kalman filter per neighbour on the neighbour's position and velocity
//! in the local (world, ENU) frame, `x = (p_j, v_j)`, with a nearly
//! constant velocity model: the velocity decays with time constant `τ_v`
//! (so a neighbour lost to the sensors is not extrapolated without bound)
//! and is driven by white acceleration of spectral density `q` (m²/s³):
//!
//! ```text
//! predict   x ← F x,  P ← F P Fᵀ + Q,   F = [I  τ_v(1 − e^(−dt/τ_v)) I; 0  e^(−dt/τ_v) I],
//!           Q = q [dt³/3 I  dt²/2 I; dt²/2 I  dt I]
//! camera    z = p_k + ᵁx_kj (eq. image_transformation), H = [I 0], R = σ_c(d)² I
//! lidar     z = (ρ, β): horizontal range to the neighbour's centre and its
//!           bearing in the local frame; h(x) = (|r_xy|, atan2(r_y, r_x)),
//!           r = p_j − p_k; the extended filter's update with R = diag(σ_ρ², σ_β²)
//! ```
//!
//! with `p_k` the agent's own position (from its autopilot). A measurement
//! whose normalised innovation exceeds the gate (χ² at 99.9 %) is
//! rejected as an outlier. Until its first measurement an estimate does
//! not exist; it starts at that measurement with a velocity of zero
//! (standard deviation 1 m/s).

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2};

use crate::frames::{wrap_pi, Vec3};

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;

/// χ² gates at 99.9 %: 3 and 2 degrees of freedom.
const GATE3: f64 = 16.27;
const GATE2: f64 = 13.82;

/// Filter parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorConfig {
    /// Acceleration spectral density of the neighbour's motion (m²/s³), > 0.
    pub process_noise: f64,
    /// Decay time of the velocity estimate between measurements (s), > 0.
    pub velocity_decay: f64,
    /// Range error the filter assumes for a lidar cluster (m), > 0.
    pub lidar_range_sigma: f64,
    /// Bearing error the filter assumes for a lidar cluster (rad), > 0.
    pub lidar_bearing_sigma: f64,
}

impl Default for EstimatorConfig {
    /// 0.5 m²/s³ of process noise, velocity decaying over 2 s; lidar
    /// clusters to 5 cm and 1°.
    fn default() -> Self {
        EstimatorConfig {
            process_noise: 0.5,
            velocity_decay: 2.0,
            lidar_range_sigma: 0.05,
            lidar_bearing_sigma: 1f64.to_radians(),
        }
    }
}

/// The motion model over `dt` (s): how far a unit velocity carries the
/// position, `τ_v (1 − e^(−dt/τ_v))` (s), and what is left of the
/// velocity, `e^(−dt/τ_v)`.
fn motion(cfg: &EstimatorConfig, dt: f64) -> (f64, f64) {
    let tau = cfg.velocity_decay;
    let decay = (-dt / tau).exp();
    (tau * (1.0 - decay), decay)
}

/// One neighbour's estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourFilter {
    x: V6,
    p: M6,
    t: f64,
    started: bool,
    /// Time of the last accepted measurement (s).
    pub last_update: f64,
    /// Measurements rejected by the gate.
    pub rejected: u64,
    /// The last exact fix (ENU, m), for the difference quotient.
    last_fix: Vec3,
}

impl Default for NeighbourFilter {
    fn default() -> Self {
        NeighbourFilter {
            x: V6::zeros(),
            p: M6::identity(),
            t: 0.0,
            started: false,
            last_update: f64::NEG_INFINITY,
            rejected: 0,
            last_fix: Vec3::zeros(),
        }
    }
}

impl NeighbourFilter {
    /// Whether a measurement has started the estimate.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Estimated position (ENU, m) at the filter's time.
    pub fn position(&self) -> Vec3 {
        Vec3::new(self.x[0], self.x[1], self.x[2])
    }

    /// Estimated position (ENU, m) at `t` (s), at or after the filter's
    /// time, by the motion model without changing the filter:
    /// `p + τ_v (1 − e^(−dt/τ_v)) v`; the filter's position for an earlier `t`.
    pub fn position_at(&self, cfg: &EstimatorConfig, t: f64) -> Vec3 {
        let dt = t - self.t;
        if !self.started || dt <= 0.0 {
            return self.position();
        }
        self.position() + self.velocity() * motion(cfg, dt).0
    }

    /// Estimated velocity (ENU, m/s).
    pub fn velocity(&self) -> Vec3 {
        Vec3::new(self.x[3], self.x[4], self.x[5])
    }

    /// Standard deviation of the position estimate along its worst axis (m).
    pub fn position_sigma(&self) -> f64 {
        self.p[(0, 0)].max(self.p[(1, 1)]).max(self.p[(2, 2)]).sqrt()
    }

    /// Predicts to `t` (s); no-op for an earlier time.
    pub fn predict(&mut self, cfg: &EstimatorConfig, t: f64) {
        let dt = t - self.t;
        if !self.started || dt <= 0.0 {
            self.t = self.t.max(t);
            return;
        }
        let (r, d) = motion(cfg, dt);
        // F = [[I, r I], [0, d I]] with P = [[A, B], [B', C]] in 3 × 3
        // blocks: F P Fᵀ = [[A + r (B + B') + r² C, d (B + r C)],
        // [d (B' + r C), d² C]], plus Q's blocks.
        let q = cfg.process_noise;
        let (q_pp, q_pv, q_vv) = (q * dt * dt * dt / 3.0, q * dt * dt / 2.0, q * dt);
        let p = self.p;
        for i in 0..3 {
            for j in 0..3 {
                let (a, b, bt, c) = (p[(i, j)], p[(i, j + 3)], p[(i + 3, j)], p[(i + 3, j + 3)]);
                let diag = if i == j { 1.0 } else { 0.0 };
                self.p[(i, j)] = a + r * (b + bt) + r * r * c + diag * q_pp;
                self.p[(i, j + 3)] = d * (b + r * c) + diag * q_pv;
                self.p[(i + 3, j)] = d * (bt + r * c) + diag * q_pv;
                self.p[(i + 3, j + 3)] = d * d * c + diag * q_vv;
            }
        }
        for i in 0..3 {
            self.x[i] += r * self.x[i + 3];
            self.x[i + 3] *= d;
        }
        self.t = t;
    }

    /// A camera fix of the neighbour's position (ENU, m) with standard
    /// deviation `sigma` (m) per axis, at `t`; false if gated out.
    pub fn update_position(&mut self, cfg: &EstimatorConfig, t: f64, z: Vec3, sigma: f64) -> bool {
        let r = Matrix3::identity() * (sigma * sigma);
        if !self.started {
            self.x = V6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0);
            self.p = M6::identity();
            for i in 0..3 {
                self.p[(i, i)] = sigma * sigma;
            }
            self.t = t;
            self.started = true;
            self.last_update = t;
            return true;
        }
        self.predict(cfg, t);
        // A fix older than the estimate (it came late) measures where the
        // estimate puts the neighbour `lag` before: `p − lag v`, with the
        // process noise over the lag added to its variance.
        let (lag, extra) = self.lag(cfg, t);
        let mut h = SMatrix::<f64, 3, 6>::from_fn(|i, j| if i == j { 1.0 } else { 0.0 });
        if lag > 0.0 {
            for i in 0..3 {
                h[(i, i + 3)] = -lag;
            }
        }
        let y = z - h * self.x;
        let s = h * self.p * h.transpose() + r + Matrix3::identity() * extra;
        let Some(si) = s.try_inverse() else {
            return false;
        };
        self.correct(t, &h, &y, &si, GATE3)
    }

    /// The neighbour's position known exactly (ENU, m) at `t` (s): the
    /// estimate becomes it, with no gate and no filtering, and the
    /// velocity becomes the difference quotient since the previous fix
    /// (zero at the first). For runs whose agents are handed true
    /// positions instead of camera fixes.
    pub fn set_exact(&mut self, t: f64, z: Vec3) {
        let dt = t - self.last_update;
        let v = if self.started && dt > 0.0 {
            (z - self.last_fix) / dt
        } else {
            Vec3::zeros()
        };
        self.x = V6::new(z.x, z.y, z.z, v.x, v.y, v.z);
        self.p = M6::identity() * 1e-12;
        self.t = t;
        self.started = true;
        self.last_update = t;
        self.last_fix = z;
    }

    /// A lidar fix: horizontal range `rho` (m) to the neighbour's centre
    /// and local bearing `beta` (rad), seen from `own` (ENU, m) at `t`;
    /// false if gated out or the estimate has not started.
    pub fn update_range_bearing(
        &mut self,
        cfg: &EstimatorConfig,
        t: f64,
        own: Vec3,
        rho: f64,
        beta: f64,
    ) -> bool {
        if !self.started {
            return false;
        }
        self.predict(cfg, t);
        // A scan older than the estimate (it came late, `own` is where the
        // vehicle was then): compared with where the estimate puts the
        // neighbour at the scan's time, `p − lag v`, with the process noise
        // over the lag added.
        let (lag, extra) = self.lag(cfg, t);
        let (rx, ry) = (
            self.x[0] - self.x[3] * lag - own.x,
            self.x[1] - self.x[4] * lag - own.y,
        );
        let r2 = rx * rx + ry * ry;
        if r2 < 1e-6 {
            return false;
        }
        let r = r2.sqrt();
        let mut h = SMatrix::<f64, 2, 6>::zeros();
        h[(0, 0)] = rx / r;
        h[(0, 1)] = ry / r;
        h[(1, 0)] = -ry / r2;
        h[(1, 1)] = rx / r2;
        if lag > 0.0 {
            for i in 0..2 {
                h[(i, 3)] = -lag * h[(i, 0)];
                h[(i, 4)] = -lag * h[(i, 1)];
            }
        }
        let y = Vector2::new(rho - r, wrap_pi(beta - ry.atan2(rx)));
        let rm = Matrix2::new(
            cfg.lidar_range_sigma.powi(2),
            0.0,
            0.0,
            cfg.lidar_bearing_sigma.powi(2),
        );
        let hp = h.fixed_view::<2, 3>(0, 0);
        let s = h * self.p * h.transpose() + rm + hp * hp.transpose() * extra;
        let Some(si) = s.try_inverse() else {
            return false;
        };
        self.correct(t, &h, &y, &si, GATE2)
    }

    /// The Kalman correction shared by every measurement: with innovation
    /// `y`, measurement matrix `h` and inverse innovation covariance `si`,
    /// rejects the measurement if `yᵀ S⁻¹ y` exceeds `gate`, else
    /// `K = P Hᵀ S⁻¹`, `x += K y`, `P = (I − K H) P` (kept symmetric).
    fn correct<const M: usize>(
        &mut self,
        t: f64,
        h: &SMatrix<f64, M, 6>,
        y: &SVector<f64, M>,
        si: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> bool {
        if (y.transpose() * si * y)[0] > gate {
            self.rejected += 1;
            return false;
        }
        let k = self.p * h.transpose() * si;
        self.x += k * y;
        self.p = (M6::identity() - k * h) * self.p;
        self.p = (self.p + self.p.transpose()) * 0.5;
        self.last_update = self.last_update.max(t);
        true
    }

    /// How much older `t` (s) is than the estimate (s, zero if it is not),
    /// and the variance per axis (m²) the process noise adds over that lag,
    /// `q lag³ / 3`: a late measurement is one of `p − lag v` (the
    /// velocity's own uncertainty enters through the measurement matrix).
    fn lag(&self, cfg: &EstimatorConfig, t: f64) -> (f64, f64) {
        let lag = (self.t - t).max(0.0);
        (lag, cfg.process_noise * lag.powi(3) / 3.0)
    }
}

/// One cluster of consecutive lidar returns: what a vehicle looks like
/// in a scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cluster {
    /// Bearing of the cluster's middle ray in the body frame (rad).
    pub bearing: f64,
    /// Least range in the cluster (m): the near surface.
    pub range: f64,
}

/// Splits a scan into clusters of consecutive finite returns whose ranges
/// differ by at most `jump` (m), wrapping around ray 0; writes them into
/// `out` (cleared first).
pub fn clusters(ranges: &[f64], jump: f64, out: &mut Vec<Cluster>) {
    out.clear();
    let n = ranges.len();
    if n == 0 {
        return;
    }
    // Start at a ray with no return (or a jump) so no cluster wraps.
    let start = (0..n).find(|&i| {
        let prev = ranges[(i + n - 1) % n];
        !ranges[i].is_finite() || !prev.is_finite() || (ranges[i] - prev).abs() > jump
    });
    let Some(start) = start else {
        return;
    };
    let step = std::f64::consts::TAU / n as f64;
    let mut i = 0;
    while i < n {
        let k = (start + i) % n;
        if !ranges[k].is_finite() {
            i += 1;
            continue;
        }
        let first = i;
        let mut min = ranges[k];
        let mut last = i;
        while last + 1 < n {
            let a = ranges[(start + last) % n];
            let b = ranges[(start + last + 1) % n];
            if !b.is_finite() || (b - a).abs() > jump {
                break;
            }
            min = min.min(b);
            last += 1;
        }
        let mid = (first + last) as f64 / 2.0;
        out.push(Cluster {
            bearing: wrap_pi((start as f64 + mid) * step),
            range: min,
        });
        i = last + 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_block_prediction_is_f_p_ft_plus_q() {
        let cfg = EstimatorConfig::default();
        let mut f = NeighbourFilter::default();
        // A started filter with correlated, asymmetric-looking entries
        // (P symmetric, as the filter keeps it) and a state to carry.
        let a = M6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1 + if i == j { 2.0 } else { 0.0 });
        f.p = a * a.transpose();
        f.x = V6::new(1.0, -2.0, 0.5, 0.3, 0.1, -0.2);
        f.started = true;
        f.t = 1.0;
        let (p0, x0) = (f.p, f.x);
        let dt = 0.04;
        f.predict(&cfg, 1.0 + dt);
        let (r, d) = motion(&cfg, dt);
        let mut fm = M6::identity();
        let mut qm = M6::zeros();
        let q = cfg.process_noise;
        for i in 0..3 {
            fm[(i, i + 3)] = r;
            fm[(i + 3, i + 3)] = d;
            qm[(i, i)] = q * dt * dt * dt / 3.0;
            qm[(i, i + 3)] = q * dt * dt / 2.0;
            qm[(i + 3, i)] = q * dt * dt / 2.0;
            qm[(i + 3, i + 3)] = q * dt;
        }
        let want = fm * p0 * fm.transpose() + qm;
        assert!((f.p - want).abs().max() < 1e-12, "{} against {want}", f.p);
        assert!((f.x - fm * x0).abs().max() < 1e-15);
        assert_eq!(f.t, 1.0 + dt);
    }

    #[test]
    fn clusters_are_split_at_gaps_and_jumps_and_join_across_ray_zero() {
        let mut r = vec![f64::INFINITY; 360];
        for i in [358, 359, 0, 1, 2] {
            r[i] = 2.0;
        }
        for (i, v) in (90..95).zip([3.0, 3.0, 5.0, 5.0, 5.0]) {
            r[i] = v;
        }
        let mut out = Vec::new();
        clusters(&r, 0.3, &mut out);
        assert_eq!(out.len(), 3, "{out:?}");
        let wrap = out.iter().find(|c| c.range == 2.0).unwrap();
        assert!(wrap.bearing.abs() < 1e-12, "{}", wrap.bearing);
        assert!(out.iter().any(|c| c.range == 3.0) && out.iter().any(|c| c.range == 5.0));
    }

    #[test]
    fn the_filter_converges_on_a_moving_neighbour_from_noisy_fixes() {
        use rand::{RngExt, SeedableRng};
        use rand_distr::StandardNormal;
        let cfg = EstimatorConfig::default();
        let mut f = NeighbourFilter::default();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let v = Vec3::new(0.3, -0.2, 0.0);
        let sigma = 0.05;
        let mut worst: f64 = 0.0;
        let mut mean_v = Vec3::zeros();
        for n in 0..600 {
            let t = n as f64 / 30.0;
            let truth = Vec3::new(2.0, 1.0, 4.0) + v * t;
            let noise = Vec3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal)) * sigma;
            f.update_position(&cfg, t, truth + noise, sigma);
            if n > 100 {
                worst = worst.max((f.position() - truth).norm());
            }
            if n >= 400 {
                mean_v += f.velocity() / 200.0;
            }
        }
        assert!(worst < 3.0 * sigma * 3f64.sqrt(), "worst error {worst}");
        assert!((mean_v - v).norm() < 0.1, "{mean_v}");
        // An outlier 2 m off is rejected.
        let (before, rejected) = (f.position(), f.rejected);
        assert!(rejected <= 3, "{rejected} of 600 fixes gated out");
        assert!(!f.update_position(&cfg, 20.0, before + Vec3::new(2.0, 0.0, 0.0), sigma));
        assert_eq!(f.rejected, rejected + 1);
    }

    #[test]
    fn a_range_and_bearing_fix_pulls_the_estimate_towards_it() {
        let cfg = EstimatorConfig::default();
        let mut f = NeighbourFilter::default();
        f.update_position(&cfg, 0.0, Vec3::new(2.0, 0.0, 4.0), 0.3);
        let own = Vec3::new(0.0, 0.0, 4.0);
        for n in 1..20 {
            f.update_range_bearing(&cfg, n as f64 * 0.18, own, 2.0, 0.2);
        }
        let p = f.position();
        assert!(((p.y).atan2(p.x) - 0.2).abs() < 0.02, "{p}");
        assert!((p.xy().norm() - 2.0).abs() < 0.05);
    }

    /// Looking ahead does not change the filter, and puts the neighbour
    /// where predicting to that time would.
    #[test]
    fn a_look_ahead_is_where_the_prediction_goes_and_leaves_the_filter_alone() {
        let cfg = EstimatorConfig::default();
        let mut f = NeighbourFilter::default();
        for n in 0..60 {
            let t = n as f64 / 30.0;
            f.update_position(&cfg, t, Vec3::new(1.0 + 0.5 * t, 2.0, 4.0), 0.02);
        }
        let before = f;
        let ahead = f.position_at(&cfg, f.t + 0.4);
        assert_eq!(f, before);
        assert!(ahead.x > f.position().x + 0.15, "{ahead} from {}", f.position());
        f.predict(&cfg, f.t + 0.4);
        assert!((f.position() - ahead).norm() < 1e-12);
        // Not behind the filter's time.
        assert_eq!(before.position_at(&cfg, before.t - 1.0), before.position());
    }

    /// Fixes of a neighbour moving at 1 m/s that each arrive late, after
    /// the filter has been predicted to the present: taken as measurements
    /// of where the neighbour was, the estimate of the present follows the
    /// truth; taken as present fixes, it would trail by the lag (0.1 m and
    /// 0.3 m here).
    #[test]
    fn a_late_fix_is_taken_as_a_measurement_of_the_past() {
        let cfg = EstimatorConfig::default();
        for (lag, within) in [(0.1, 0.03), (0.3, 0.15)] {
            let mut f = NeighbourFilter::default();
            let v = Vec3::new(1.0, 0.0, 0.0);
            let mut err: f64 = 0.0;
            for n in 0..300 {
                let now = n as f64 / 30.0;
                f.predict(&cfg, now);
                let taken = now - lag;
                f.update_position(&cfg, taken, v * taken, 0.02);
                if n > 150 {
                    err = err.max((f.position() - v * now).norm());
                }
            }
            assert!(
                err < within,
                "lag {lag} s: largest error of the present estimate {err} m"
            );
            assert!(f.last_update <= 299.0 / 30.0 - lag + 1e-9);
        }
    }
}
