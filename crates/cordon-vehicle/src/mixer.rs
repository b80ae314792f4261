//! Control allocation: normalised torque and thrust to motor commands, as
//! PX4's multicopter control allocator builds and desaturates it.
//!
//! **Effectiveness.** In PX4's body frame (FRD) a rotor at `(x, y)` whose
//! thrust points up (`a = (0, 0, −1)`) contributes, per unit command,
//! roll `−y`, pitch `x`, yaw `k_m s` (s = +1 counter-clockwise seen from
//! above) and thrust `−1` along z. The rows of `B` (4 × n) are those four.
//!
//! **Mix.** `M = B⁺` (the pseudo-inverse, n × 4), normalised as PX4 does:
//! the roll and pitch columns are divided by `sqrt(max(|M_roll|², |M_pitch|²) / (n/2))`,
//! the yaw column by its largest entry, and the thrust column so that a
//! collective thrust `T` puts every motor at `T`. So a thrust of 1 is every
//! motor at full command, and the normalised torques are what PX4's rate
//! controller gains are tuned in.
//!
//! **Desaturation (airmode off).** `u = M_rp (τ_x, τ_y) + M_T T`, then:
//! reduce thrust only (never raise it) until no motor is above 1, then
//! shift along the roll and then the pitch column, then add yaw with a
//! 15 % higher upper limit and desaturate along yaw, then reduce thrust
//! again, and finally clip to [0, 1]. Yaw is the first axis given up,
//! thrust is never raised to make room for torque.

use nalgebra::DMatrix;

use crate::airframe::{Airframe, MAX_ROTORS};
use crate::lanes::{gather, Wide, LANES};

/// Extra headroom above full command allowed while desaturating yaw.
const YAW_MARGIN: f64 = 0.15;

/// What the allocator achieved against what was asked.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Allocation {
    /// Motor commands in [0, 1]; entries past the rotors are 0.
    pub motors: [f64; MAX_ROTORS],
    /// Normalised torque asked but not achieved (FRD roll, pitch, yaw):
    /// positive where the motors could not give as much as asked.
    pub unallocated: [f64; 3],
}

/// The mixer of an airframe.
#[derive(Clone, Debug)]
pub struct Mixer {
    n: usize,
    /// Columns: roll, pitch, yaw, thrust (commands per unit input).
    mix: [[f64; MAX_ROTORS]; 4],
    /// Normalised effectiveness (pseudo-inverse of the normalised mix), 3 × n:
    /// the torque the commands make.
    effect: [[f64; MAX_ROTORS]; 3],
}

impl Mixer {
    /// The normalised mix of `airframe`'s rotors.
    pub fn new(airframe: &Airframe) -> Self {
        let n = airframe.rotors.len();
        let b = DMatrix::from_fn(4, n, |r, i| {
            let rot = &airframe.rotors[i];
            // FLU to FRD: y changes sign.
            let (x, y) = (rot.position.x, -rot.position.y);
            match r {
                0 => -y,
                1 => x,
                2 => airframe.moment_constant * rot.spin,
                _ => -1.0,
            }
        });
        let m = b
            .clone()
            .pseudo_inverse(1e-12)
            .unwrap_or_else(|_| DMatrix::zeros(n, 4));
        let col = |c: usize| (0..n).map(|i| m[(i, c)]).collect::<Vec<f64>>();
        let norm2 = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        let (roll, pitch, yaw, thrust) = (col(0), col(1), col(2), col(3));
        let s_rp = (norm2(&roll).max(norm2(&pitch)) / (n as f64 / 2.0)).sqrt();
        let s_yaw = yaw.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let s_t = thrust.iter().map(|v| v.abs()).sum::<f64>() / n as f64;
        let mut mix = [[0.0; MAX_ROTORS]; 4];
        for i in 0..n {
            let clean = |v: f64| if v.abs() < 1e-9 { 0.0 } else { v };
            mix[0][i] = clean(if s_rp > 0.0 { roll[i] / s_rp } else { 0.0 });
            mix[1][i] = clean(if s_rp > 0.0 { pitch[i] / s_rp } else { 0.0 });
            mix[2][i] = clean(if s_yaw > 0.0 { yaw[i] / s_yaw } else { 0.0 });
            // Thrust input T ≥ 0 (up): PX4's z thrust is −T.
            mix[3][i] = clean(if s_t > 0.0 { -thrust[i] / s_t } else { 0.0 });
        }
        let mm = DMatrix::from_fn(n, 4, |i, c| mix[c][i]);
        let e = mm.pseudo_inverse(1e-12).unwrap_or_else(|_| DMatrix::zeros(4, n));
        let mut effect = [[0.0; MAX_ROTORS]; 3];
        for (r, row) in effect.iter_mut().enumerate() {
            for (i, v) in row.iter_mut().enumerate().take(n) {
                *v = e[(r, i)];
            }
        }
        Self { n, mix, effect }
    }

    /// Number of motors.
    pub fn motors(&self) -> usize {
        self.n
    }

    /// The mix column of input `c` (0 roll, 1 pitch, 2 yaw, 3 thrust).
    pub fn column(&self, c: usize) -> &[f64] {
        &self.mix[c][..self.n]
    }

    /// Motor commands for the normalised torque `torque` (FRD roll, pitch,
    /// yaw, about [−1, 1]) and collective thrust `thrust` ([0, 1]).
    pub fn allocate(&self, torque: [f64; 3], thrust: f64) -> Allocation {
        let n = self.n;
        let mut u = [0.0; MAX_ROTORS];
        for i in 0..n {
            u[i] = self.mix[0][i] * torque[0] + self.mix[1][i] * torque[1] + self.mix[3][i] * thrust;
        }
        let (roll, pitch, yaw, lift) = (&self.mix[0], &self.mix[1], &self.mix[2], &self.mix[3]);
        // Each pass leaves unsaturated commands as they are, so it is
        // skipped when every command is already within its limits.
        if !within(&u[..n], 1.0) {
            desaturate(&mut u[..n], &lift[..n], 1.0, true);
            desaturate(&mut u[..n], &roll[..n], 1.0, false);
            desaturate(&mut u[..n], &pitch[..n], 1.0, false);
        }
        for i in 0..n {
            u[i] += yaw[i] * torque[2];
        }
        if !within(&u[..n], 1.0) {
            desaturate(&mut u[..n], &yaw[..n], 1.0 + YAW_MARGIN, false);
            desaturate(&mut u[..n], &lift[..n], 1.0, true);
        }
        for v in &mut u[..n] {
            *v = v.clamp(0.0, 1.0);
        }
        let mut unallocated = [0.0; 3];
        for (r, un) in unallocated.iter_mut().enumerate() {
            let mut got = 0.0;
            for i in 0..n {
                got += self.effect[r][i] * u[i];
            }
            *un = torque[r] - got;
        }
        Allocation {
            motors: u,
            unallocated,
        }
    }

    /// [`Mixer::allocate`] for [`LANES`] vehicles of this mixer at once:
    /// the mix in vector lanes; a vehicle whose commands need desaturating
    /// is allocated alone. Each gets the same bits as its own `allocate`.
    pub fn allocate_lanes(&self, torque: &[[f64; 3]; LANES], thrust: &[f64; LANES]) -> [Allocation; LANES] {
        let n = self.n;
        let tx = gather(|l| torque[l][0]);
        let ty = gather(|l| torque[l][1]);
        let tz = gather(|l| torque[l][2]);
        let th = gather(|l| thrust[l]);
        let (zero, one) = (Wide::splat(0.0), Wide::splat(1.0));
        let mut u = [zero; MAX_ROTORS];
        // Lanes whose commands stay in [0, 1] before and after the yaw is
        // added (every lane to begin with).
        let mut inside = zero.simd_eq(zero);
        for i in 0..n {
            let m = |c: usize| Wide::splat(self.mix[c][i]);
            let v = m(0) * tx + m(1) * ty + m(3) * th;
            inside = inside & zero.simd_le(v) & v.simd_le(one);
            let v = v + m(2) * tz;
            inside = inside & zero.simd_le(v) & v.simd_le(one);
            u[i] = v;
        }
        let mut got = [zero; 3];
        for (r, g) in got.iter_mut().enumerate() {
            for i in 0..n {
                *g += Wide::splat(self.effect[r][i]) * u[i];
            }
        }
        let un = [tx - got[0], ty - got[1], tz - got[2]].map(|v| v.to_array());
        let u = u.map(|v| v.to_array());
        let ok = inside.to_bitmask();
        std::array::from_fn(|l| {
            if ok & (1 << l) == 0 {
                return self.allocate(torque[l], thrust[l]);
            }
            let mut motors = [0.0; MAX_ROTORS];
            for i in 0..n {
                motors[i] = u[i][l];
            }
            Allocation {
                motors,
                unallocated: [un[0][l], un[1][l], un[2][l]],
            }
        })
    }
}

/// Whether every entry of `u` is in [0, max].
#[inline]
fn within(u: &[f64], max: f64) -> bool {
    u.iter().all(|&x| (0.0..=max).contains(&x))
}

/// The gain k along `d` that brings the saturated entries of `u` back into
/// [0, max]: the sum of the smallest and the largest gain any one needs.
fn gain(u: &[f64], d: &[f64], max: f64) -> f64 {
    let (mut kmin, mut kmax) = (0.0f64, 0.0f64);
    for (&ui, &di) in u.iter().zip(d) {
        if di.abs() < 1e-9 {
            continue;
        }
        let k = if ui < 0.0 {
            (0.0 - ui) / di
        } else if ui > max {
            (max - ui) / di
        } else {
            continue;
        };
        kmin = kmin.min(k);
        kmax = kmax.max(k);
    }
    kmin + kmax
}

/// Shifts `u` along `d` to bring it into [0, max]; with `reduce_only`, only
/// by a negative gain (for the thrust column: never more thrust).
fn desaturate(u: &mut [f64], d: &[f64], max: f64, reduce_only: bool) {
    for half in [1.0, 0.5] {
        let mut k = gain(u, d, max);
        if reduce_only && k > 0.0 {
            k = 0.0;
        }
        if k == 0.0 {
            // Nothing saturated (or nothing that may move): the second
            // half-step would find the same.
            return;
        }
        for (ui, &di) in u.iter_mut().zip(d) {
            *ui += half * k * di;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collective_thrust_puts_every_motor_at_that_command() {
        let hex = Airframe {
            rotors: crate::airframe::Layout::HexX.rotors_at(0.243, 0.0),
            ..Airframe::typhoon_h480()
        };
        for (a, tol) in [
            (hex, 1e-9),
            (Airframe::quad_x(), 1e-9),
            (Airframe::typhoon_h480(), 0.01),
        ] {
            let m = Mixer::new(&a);
            let al = m.allocate([0.0; 3], 0.4);
            for i in 0..m.motors() {
                assert!((al.motors[i] - 0.4).abs() < tol, "{}: {:?}", a.name, al.motors);
            }
            let mean = al.motors[..m.motors()].iter().sum::<f64>() / m.motors() as f64;
            assert!((mean - 0.4).abs() < 1e-9);
            assert!(
                al.unallocated.iter().all(|v| v.abs() < 1e-6),
                "{:?}",
                al.unallocated
            );
        }
    }

    #[test]
    fn quad_x_roll_column_has_px4_magnitude() {
        let m = Mixer::new(&Airframe::quad_x());
        for v in m.column(0) {
            assert!((v.abs() - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9, "{v}");
        }
    }

    /// A positive FRD roll command (right wing down) speeds up the left
    /// rotors (FLU y > 0) and slows the right ones.
    #[test]
    fn positive_roll_speeds_up_the_left_rotors() {
        let a = Airframe::typhoon_h480();
        let m = Mixer::new(&a);
        let al = m.allocate([0.1, 0.0, 0.0], 0.4);
        for (i, r) in a.rotors.iter().enumerate() {
            if r.position.y > 0.01 {
                assert!(al.motors[i] > 0.4);
            } else if r.position.y < -0.01 {
                assert!(al.motors[i] < 0.4);
            }
        }
    }

    #[test]
    fn saturation_never_raises_thrust_and_gives_up_yaw_first() {
        let a = Airframe::typhoon_h480();
        let m = Mixer::new(&a);
        // Near full thrust with roll and yaw asked: thrust comes down,
        // roll is kept, yaw is what is not allocated.
        let al = m.allocate([0.3, 0.0, 0.8], 0.95);
        let mean: f64 = al.motors[..6].iter().sum::<f64>() / 6.0;
        assert!(mean <= 0.95 + 1e-9, "mean {mean}");
        assert!(al.motors[..6].iter().all(|&u| (0.0..=1.0).contains(&u)));
        assert!(al.unallocated[0].abs() < 0.05, "{:?}", al.unallocated);
        assert!(al.unallocated[2] > 0.1, "{:?}", al.unallocated);
    }
}
