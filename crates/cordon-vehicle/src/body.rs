//! The multirotor's rigid body, its rotors and the air around it.
//!
//! State (world ENU, body FLU, see [`crate::frames`]): position `p` (m),
//! velocity `v` (m/s), attitude `q` (body to world), body rates `ω`
//! (rad/s) and the rotor speeds `Ω_i` (rad/s). With motor commands
//! `Ω_cmd,i` held over a step and a wind velocity `w` (m/s):
//!
//! ```text
//! a_b   = q⁻¹ (v − w)                                airspeed in body axes (m/s)
//! f_i   = k_f Ω_i² · clamp(1 − |a_b,z| / v_ax, 0, 1)  rotor thrust (N), along body +z
//! d     = −c_rd Σ|Ω_i| (a_b,x, a_b,y, 0)              rotor drag (N)
//! m dv/dt = q (Σ f_i ẑ + d − c_lin ⊙ a_b) − m g ẑ
//! dp/dt = v
//! dq/dt = ½ q ⊗ (0, ω)
//! I dω/dt = Σ r_i × f_i ẑ − Σ s_i k_m f_i ẑ − c_rot ω − ω × I ω
//! dΩ_i/dt = (Ω_cmd,i − Ω_i) / τ_i,   τ_i = τ_up if Ω_cmd,i > Ω_i else τ_down
//! ```
//!
//! **Integration.** One step of length `h` is the classical fourth-order
//! Runge-Kutta method on the whole state with the commands and the wind
//! held, followed by renormalising `q`. A motor with a zero time constant
//! jumps to its command at the start of the step. The physics rate (1/h)
//! is the scenario's (default 500 Hz). Inside a step the quaternion is off
//! the unit sphere; the right-hand side uses the rotation of `q / |q|`,
//! built from `q` with one division (`R = I + k (w [v]× + [v]×²)`,
//! `k = 2 / |q|²`). The step is `y + (h/6) (k₁ + 2k₂ + 2k₃ + k₄)`, with
//! `h/6` formed once.
//!
//! **Lanes.** [`RigidBody::step_lanes`] steps [`LANES`] vehicles of one
//! body at once, one per vector lane ([`crate::lanes`]): the same
//! right-hand side and Runge-Kutta code, so each vehicle gets the bits of
//! its own [`RigidBody::step`].
//!
//! **Ground.** The ground is the plane `z = ground` (m). A step that ends
//! below it puts the vehicle back on it, where the step began in x and y
//! (friction), with zero velocity and rates and a level attitude of the
//! same yaw: the vehicle rests there until its thrust exceeds its weight.

use nalgebra::{Quaternion, UnitQuaternion};

use crate::airframe::{Airframe, MAX_ROTORS};
use crate::frames::{yaw_of, Vec3, GRAVITY};
use crate::lanes::{Real, Wide, LANES};

/// The state of one vehicle's body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyState {
    /// Position, ENU (m).
    pub position: Vec3,
    /// Velocity, ENU (m/s).
    pub velocity: Vec3,
    /// Attitude: body FLU to world ENU.
    pub attitude: UnitQuaternion<f64>,
    /// Body rates, FLU (rad/s).
    pub rates: Vec3,
    /// Rotor speeds (rad/s); entries past the airframe's rotors are 0.
    pub rotor_speeds: [f64; MAX_ROTORS],
}

impl BodyState {
    /// At rest at `position` (m), level, facing `yaw` (rad), rotors stopped.
    pub fn at_rest(position: Vec3, yaw: f64) -> Self {
        Self {
            position,
            velocity: Vec3::zeros(),
            attitude: UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw),
            rates: Vec3::zeros(),
            rotor_speeds: [0.0; MAX_ROTORS],
        }
    }
}

/// A body state during a Runge-Kutta step, or its time derivative, as one
/// array: position (0..3), velocity (3..6), the quaternion w, i, j, k
/// (6..10, not yet renormalised), body rates (10..13) and the rotor speeds
/// (13..13 + MAX_ROTORS).
type Flat = [f64; FLAT];

const FLAT: usize = 13 + MAX_ROTORS;

fn flat_of(s: &BodyState) -> Flat {
    let mut x = [0.0; FLAT];
    x[0..3].copy_from_slice(s.position.as_slice());
    x[3..6].copy_from_slice(s.velocity.as_slice());
    let q = s.attitude.quaternion();
    x[6..10].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    x[10..13].copy_from_slice(s.rates.as_slice());
    x[13..].copy_from_slice(&s.rotor_speeds);
    x
}

/// `y + h d`, entry by entry.
#[inline(always)]
fn plus<R: Real>(y: &[R; FLAT], d: &[R; FLAT], h: R) -> [R; FLAT] {
    let mut out = [R::splat(0.0); FLAT];
    for i in 0..FLAT {
        out[i] = y[i] + d[i] * h;
    }
    out
}

/// Forces and torques of an airframe, precomputed.
#[derive(Clone, Debug)]
pub struct RigidBody {
    airframe: Airframe,
    n: usize,
    inv_inertia: Vec3,
    inv_mass: f64,
    /// 1/τ_up and 1/τ_down (1/s; 0 for an instant motor, which the step
    /// sets to its command instead).
    inv_tau: (f64, f64),
    /// Per rotor, per unit of Ω² (zero past the rotors): the roll and
    /// pitch torque arms `y_i` and `−x_i` (m) and the reaction torque
    /// `−s_i k_m` (m), so that the rotor loop is over a fixed length.
    arm_x: [f64; MAX_ROTORS],
    arm_y: [f64; MAX_ROTORS],
    reaction: [f64; MAX_ROTORS],
    /// 1 / v_ax (s/m).
    inv_axial: f64,
    /// Ground height (m).
    pub ground: f64,
}

impl RigidBody {
    /// The body of `airframe` (validated by the caller) over a ground at `ground` (m).
    pub fn new(airframe: Airframe, ground: f64) -> Self {
        let n = airframe.rotors.len();
        let inv_inertia = airframe.inertia.map(|i| 1.0 / i);
        let inv = |tau: f64| if tau > 0.0 { 1.0 / tau } else { 0.0 };
        let mut arm_x = [0.0; MAX_ROTORS];
        let mut arm_y = [0.0; MAX_ROTORS];
        let mut reaction = [0.0; MAX_ROTORS];
        for (i, r) in airframe.rotors.iter().enumerate() {
            arm_x[i] = r.position.y;
            arm_y[i] = -r.position.x;
            reaction[i] = -r.spin * airframe.moment_constant;
        }
        Self {
            inv_mass: 1.0 / airframe.mass,
            inv_tau: (inv(airframe.motor_time_up), inv(airframe.motor_time_down)),
            arm_x,
            arm_y,
            reaction,
            inv_axial: 1.0 / airframe.max_axial_airspeed,
            airframe,
            n,
            inv_inertia,
            ground,
        }
    }

    /// The airframe.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// Thrust of each rotor at the given speeds (N).
    #[inline]
    pub fn rotor_thrusts(&self, speeds: &[f64; MAX_ROTORS]) -> [f64; MAX_ROTORS] {
        let mut f = [0.0; MAX_ROTORS];
        for i in 0..self.n {
            f[i] = self.airframe.motor_constant * speeds[i] * speeds[i];
        }
        f
    }

    fn deriv(&self, x: &Flat, cmd: &[f64; MAX_ROTORS], wind: Vec3) -> Flat {
        self.deriv_in(x, cmd, [wind.x, wind.y, wind.z])
    }

    /// The right-hand side, in lanes of `R` (one vehicle per lane, all of
    /// this body): the same operations in the same order whatever `R`, so
    /// a vehicle's bits do not depend on the lanes it shares.
    #[inline(always)]
    fn deriv_in<R: Real>(&self, x: &[R; FLAT], cmd: &[R; MAX_ROTORS], wind: [R; 3]) -> [R; FLAT] {
        let a = &self.airframe;
        let s = R::splat;
        let (vx, vy, vz) = (x[3], x[4], x[5]);
        let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
        let (wx_, wy_, wz_) = (x[10], x[11], x[12]);
        // The rotation of the normalised quaternion (inside a step it drifts
        // off the unit sphere), built from q itself: with k = 2 / |q|²,
        // R = I + k (w [v]× + [v]×²).
        let k = s(2.0) / (qw * qw + qx * qx + qy * qy + qz * qz);
        let (xx, yy, zz) = (k * qx * qx, k * qy * qy, k * qz * qz);
        let (xy, xz, yz) = (k * qx * qy, k * qx * qz, k * qy * qz);
        let (wx, wy, wz) = (k * qw * qx, k * qw * qy, k * qw * qz);
        let one = s(1.0);
        let r = [
            [one - (yy + zz), xy - wz, xz + wy],
            [xy + wz, one - (xx + zz), yz - wx],
            [xz - wy, yz + wx, one - (xx + yy)],
        ];
        // Airspeed in body axes: Rᵀ (v − w).
        let (ex, ey, ez) = (vx - wind[0], vy - wind[1], vz - wind[2]);
        let air = [
            r[0][0] * ex + r[1][0] * ey + r[2][0] * ez,
            r[0][1] * ex + r[1][1] * ey + r[2][1] * ez,
            r[0][2] * ex + r[1][2] * ey + r[2][2] * ez,
        ];
        let axial = (one - air[2].abs() * s(self.inv_axial)).max(s(0.0)).min(one);
        let mut d = [R::splat(0.0); FLAT];
        // The rotor sums do not depend on the attitude: Σ Ω², its torque
        // moments and Σ |Ω|, over every slot (zero past the rotors).
        let zero = s(0.0);
        let (mut sq, mut tx, mut ty, mut tz, mut spin_sum) = (zero, zero, zero, zero, zero);
        let (up, down) = (s(self.inv_tau.0), s(self.inv_tau.1));
        for i in 0..MAX_ROTORS {
            let o = x[13 + i];
            let o2 = o * o;
            sq = sq + o2;
            tx = tx + s(self.arm_x[i]) * o2;
            ty = ty + s(self.arm_y[i]) * o2;
            tz = tz + s(self.reaction[i]) * o2;
            spin_sum = spin_sum + o.abs();
            let e = cmd[i] - o;
            d[13 + i] = e * R::if_positive(e, up, down);
        }
        let kf = s(a.motor_constant) * axial;
        let thrust = kf * sq;
        let crd = s(a.rotational_drag);
        let torque = [tx * kf - wx_ * crd, ty * kf - wy_ * crd, tz * kf - wz_ * crd];
        let rd = -(s(a.rotor_drag) * spin_sum);
        let ld = a.linear_drag;
        let f = [
            air[0] * rd - s(ld.x) * air[0],
            air[1] * rd - s(ld.y) * air[1],
            thrust - s(ld.z) * air[2],
        ];
        let im = s(self.inv_mass);
        for i in 0..3 {
            d[3 + i] = (r[i][0] * f[0] + r[i][1] * f[1] + r[i][2] * f[2]) * im;
        }
        d[5] = d[5] - s(GRAVITY);
        // I dω/dt = τ − ω × I ω.
        let (ix, iy, iz) = (s(a.inertia.x), s(a.inertia.y), s(a.inertia.z));
        let (iwx, iwy, iwz) = (ix * wx_, iy * wy_, iz * wz_);
        d[10] = (torque[0] - (wy_ * iwz - wz_ * iwy)) * s(self.inv_inertia.x);
        d[11] = (torque[1] - (wz_ * iwx - wx_ * iwz)) * s(self.inv_inertia.y);
        d[12] = (torque[2] - (wx_ * iwy - wy_ * iwx)) * s(self.inv_inertia.z);
        // dq/dt = ½ q ⊗ (0, ω).
        let half = s(0.5);
        d[6] = (zero - (qx * wx_ + qy * wy_ + qz * wz_)) * half;
        d[7] = (qw * wx_ + (qy * wz_ - qz * wy_)) * half;
        d[8] = (qw * wy_ + (qz * wx_ - qx * wz_)) * half;
        d[9] = (qw * wz_ + (qx * wy_ - qy * wx_)) * half;
        d[0] = vx;
        d[1] = vy;
        d[2] = vz;
        d
    }

    /// One classical Runge-Kutta step of length `h` from `y0` with the
    /// (clamped) commands `c` and the wind held, in lanes of `R`.
    #[inline(always)]
    fn rk4<R: Real>(&self, y0: &[R; FLAT], c: &[R; MAX_ROTORS], wind: [R; 3], h: f64) -> [R; FLAT] {
        let (hh, hf) = (R::splat(h / 2.0), R::splat(h));
        let k1 = self.deriv_in(y0, c, wind);
        let k2 = self.deriv_in(&plus(y0, &k1, hh), c, wind);
        let k3 = self.deriv_in(&plus(y0, &k2, hh), c, wind);
        let k4 = self.deriv_in(&plus(y0, &k3, hf), c, wind);
        // y0 + h/6 (k1 + 2 k2 + 2 k3 + k4), h/6 formed once.
        let (two, h6) = (R::splat(2.0), R::splat(h / 6.0));
        let mut combined = [R::splat(0.0); FLAT];
        for i in 0..FLAT {
            combined[i] = k1[i] + k2[i] * two + k3[i] * two + k4[i];
        }
        plus(y0, &combined, h6)
    }

    /// Advances `state` by `h` (s) with the rotor speed commands `cmd`
    /// (rad/s, clamped to [0, Ω_max]) and the wind `wind` (m/s) held.
    pub fn step(&self, state: &mut BodyState, cmd: &[f64; MAX_ROTORS], wind: Vec3, h: f64) {
        let (c, y0) = self.begin(state, cmd);
        let y = self.rk4(&y0, &c, [wind.x, wind.y, wind.z], h);
        self.finish(state, &y);
    }

    /// [`RigidBody::step`] for [`LANES`] vehicles of this body at once,
    /// each with its own state and commands, in one wind: the vehicles
    /// share the vector lanes of the arithmetic and each gets the same bits
    /// as its own `step`.
    pub fn step_lanes(
        &self,
        states: [&mut BodyState; LANES],
        cmds: &[[f64; MAX_ROTORS]; LANES],
        wind: Vec3,
        h: f64,
    ) {
        let mut y0 = [Wide::splat(0.0); FLAT];
        let mut c = [Wide::splat(0.0); MAX_ROTORS];
        let mut y0s = [[0.0; FLAT]; LANES];
        let mut cs = [[0.0; MAX_ROTORS]; LANES];
        for l in 0..LANES {
            let (cl, yl) = self.begin(states[l], &cmds[l]);
            y0s[l] = yl;
            cs[l] = cl;
        }
        for i in 0..FLAT {
            y0[i] = crate::lanes::gather(|l| y0s[l][i]);
        }
        for i in 0..MAX_ROTORS {
            c[i] = crate::lanes::gather(|l| cs[l][i]);
        }
        let w = [Wide::splat(wind.x), Wide::splat(wind.y), Wide::splat(wind.z)];
        let y = self.rk4(&y0, &c, w, h);
        let mut ys = [[0.0; FLAT]; LANES];
        for i in 0..FLAT {
            let lanes = y[i].to_array();
            for l in 0..LANES {
                ys[l][i] = lanes[l];
            }
        }
        for (state, yl) in states.into_iter().zip(&ys) {
            self.finish(state, yl);
        }
    }

    /// The commands clamped to [0, Ω_max], instant motors set to theirs,
    /// and the state to integrate from.
    #[inline]
    fn begin(&self, state: &mut BodyState, cmd: &[f64; MAX_ROTORS]) -> ([f64; MAX_ROTORS], Flat) {
        let a = &self.airframe;
        let mut c = [0.0; MAX_ROTORS];
        for i in 0..self.n {
            c[i] = cmd[i].clamp(0.0, a.max_rotor_speed);
            let tau = if c[i] > state.rotor_speeds[i] {
                a.motor_time_up
            } else {
                a.motor_time_down
            };
            if tau <= 0.0 {
                state.rotor_speeds[i] = c[i];
            }
        }
        (c, flat_of(state))
    }

    /// Writes the integrated `y` into `state`, with the ground contact
    /// against the position `before` the step.
    #[inline]
    fn finish(&self, state: &mut BodyState, y: &Flat) {
        let before = state.position;
        state.position = Vec3::new(y[0], y[1], y[2]);
        state.velocity = Vec3::new(y[3], y[4], y[5]);
        state.attitude = UnitQuaternion::from_quaternion(Quaternion::new(y[6], y[7], y[8], y[9]));
        state.rates = Vec3::new(y[10], y[11], y[12]);
        for i in 0..self.n {
            state.rotor_speeds[i] = y[13 + i].clamp(0.0, self.airframe.max_rotor_speed);
        }
        if state.position.z < self.ground {
            // Contact: friction holds the vehicle where it touched.
            state.position = Vec3::new(before.x, before.y, self.ground);
            state.velocity = Vec3::zeros();
            state.rates = Vec3::zeros();
            state.attitude = UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw_of(&state.attitude));
        }
    }

    /// The body's linear acceleration (world, m/s²) and angular
    /// acceleration (body, rad/s²) in `state` with the wind `wind` (m/s):
    /// the right-hand side the integrator steps.
    pub fn accelerations(&self, state: &BodyState, wind: Vec3) -> (Vec3, Vec3) {
        let d = self.deriv(&flat_of(state), &state.rotor_speeds, wind);
        (Vec3::new(d[3], d[4], d[5]), Vec3::new(d[10], d[11], d[12]))
    }

    /// Total thrust (N) and body torque (N m) at the given rotor speeds.
    pub fn wrench(&self, speeds: &[f64; MAX_ROTORS]) -> (f64, Vec3) {
        let a = &self.airframe;
        let f = self.rotor_thrusts(speeds);
        let mut torque = Vec3::zeros();
        for (r, &fi) in a.rotors.iter().zip(&f[..self.n]) {
            torque += r.position.cross(&Vec3::new(0.0, 0.0, fi));
            torque.z -= r.spin * a.moment_constant * fi;
        }
        (f[..self.n].iter().sum(), torque)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Typhoon's mass and motors on an exactly symmetric hexarotor,
    /// without drag.
    fn no_drag() -> Airframe {
        Airframe {
            rotors: crate::airframe::Layout::HexX.rotors_at(0.243, 0.0),
            linear_drag: Vec3::zeros(),
            rotational_drag: 0.0,
            rotor_drag: 0.0,
            max_axial_airspeed: 1e9,
            ..Airframe::typhoon_h480()
        }
    }

    #[test]
    fn motors_off_the_vehicle_falls_at_g() {
        let body = RigidBody::new(no_drag(), -1e9);
        let mut s = BodyState::at_rest(Vec3::new(0.0, 0.0, 100.0), 0.3);
        let h = 0.002;
        for _ in 0..500 {
            body.step(&mut s, &[0.0; MAX_ROTORS], Vec3::zeros(), h);
        }
        // 1 s of free fall: z = 100 - g/2, v = -g (RK4 is exact here).
        assert!(
            (s.position.z - (100.0 - GRAVITY / 2.0)).abs() < 1e-9,
            "{}",
            s.position.z
        );
        assert!((s.velocity.z + GRAVITY).abs() < 1e-9);
        assert!(s.velocity.xy().norm() < 1e-12 && s.rates.norm() < 1e-12);
    }

    #[test]
    fn equal_rotor_speeds_at_hover_thrust_balance_weight_and_make_no_torque() {
        let a = no_drag();
        let body = RigidBody::new(a.clone(), -1e9);
        let omega = (a.mass * GRAVITY / (6.0 * a.motor_constant)).sqrt();
        let mut cmd = [0.0; MAX_ROTORS];
        cmd[..6].fill(omega);
        let (thrust, torque) = body.wrench(&cmd);
        assert!((thrust - a.mass * GRAVITY).abs() < 1e-9);
        assert!(torque.norm() < 1e-12, "{torque}");
        let mut s = BodyState::at_rest(Vec3::new(0.0, 0.0, 10.0), 0.0);
        s.rotor_speeds = cmd;
        for _ in 0..1000 {
            body.step(&mut s, &cmd, Vec3::zeros(), 0.002);
        }
        assert!((s.position.z - 10.0).abs() < 1e-9 && s.velocity.norm() < 1e-9);
    }

    #[test]
    fn faster_rotors_on_the_left_roll_the_vehicle_right() {
        // Thrust on the +y (left) side makes a torque about +x (FLU):
        // the left side rises, i.e. the vehicle rolls to the right.
        let a = no_drag();
        let body = RigidBody::new(a.clone(), -1e9);
        let mut cmd = [0.0; MAX_ROTORS];
        for (i, r) in a.rotors.iter().enumerate() {
            cmd[i] = if r.position.y > 0.0 { 700.0 } else { 600.0 };
        }
        let (_, torque) = body.wrench(&cmd);
        assert!(torque.x > 0.0 && torque.y.abs() < 1e-9);
    }

    #[test]
    fn counter_clockwise_rotors_yaw_the_body_clockwise() {
        let a = no_drag();
        let body = RigidBody::new(a.clone(), -1e9);
        let mut cmd = [0.0; MAX_ROTORS];
        for (i, r) in a.rotors.iter().enumerate() {
            cmd[i] = if r.spin > 0.0 { 700.0 } else { 600.0 };
        }
        let (_, torque) = body.wrench(&cmd);
        assert!(torque.z < 0.0, "{torque}");
        assert!(torque.xy().norm() < 1e-9);
    }

    #[test]
    fn motor_lag_reaches_63_percent_in_one_time_constant() {
        let a = no_drag();
        let body = RigidBody::new(a.clone(), -1e9);
        let mut s = BodyState::at_rest(Vec3::new(0.0, 0.0, 100.0), 0.0);
        let mut cmd = [0.0; MAX_ROTORS];
        cmd[..6].fill(1000.0);
        let h = a.motor_time_up / 100.0;
        for _ in 0..100 {
            body.step(&mut s, &cmd, Vec3::zeros(), h);
        }
        let frac = s.rotor_speeds[0] / 1000.0;
        assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 1e-6, "{frac}");
    }

    #[test]
    fn a_vehicle_on_the_ground_with_idle_rotors_stays_there() {
        let body = RigidBody::new(Airframe::typhoon_h480(), 0.0);
        let mut s = BodyState::at_rest(Vec3::new(1.0, 2.0, 0.0), 0.5);
        let mut cmd = [0.0; MAX_ROTORS];
        cmd[..6].fill(300.0);
        for _ in 0..200 {
            body.step(&mut s, &cmd, Vec3::new(3.0, 0.0, 0.0), 0.002);
        }
        assert_eq!(s.position, Vec3::new(1.0, 2.0, 0.0));
        assert!((yaw_of(&s.attitude) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn drag_pulls_a_coasting_vehicle_towards_the_wind_velocity() {
        let a = Airframe::typhoon_h480();
        let body = RigidBody::new(a.clone(), -1e9);
        let omega = (a.mass * GRAVITY / (6.0 * a.motor_constant)).sqrt();
        let mut cmd = [0.0; MAX_ROTORS];
        cmd[..6].fill(omega);
        let mut s = BodyState::at_rest(Vec3::new(0.0, 0.0, 50.0), 0.0);
        s.rotor_speeds = cmd;
        let wind = Vec3::new(2.0, 0.0, 0.0);
        for _ in 0..500 {
            body.step(&mut s, &cmd, wind, 0.002);
        }
        // Drifts downwind, slower than the wind.
        assert!(s.velocity.x > 0.0 && s.velocity.x < 2.0, "{}", s.velocity.x);
    }
}
