//! Frames, and the one place where they are converted.
//!
//! Inside cordon every vehicle quantity is in the scenario's frame, **ENU**
//! (x east, y north, z up, m), and body quantities in **FLU** (x forward,
//! y left, z up). An attitude `q` is the rotation that takes body vectors
//! into the world frame: `v_world = q * v_body`.
//!
//! PX4 and MAVLink use **NED** (x north, y east, z down) and a body frame
//! **FRD** (x forward, y right, z down). The conversions below are the
//! only ones in the project; each is its own inverse for vectors.
//!
//! ```text
//! ENU (e, n, u)  <->  NED (n, e, -u)          enu_to_ned / ned_to_enu
//! FLU (f, l, u)  <->  FRD (f, -l, -u)         flu_to_frd / frd_to_flu
//! q_ned_frd = T_ned_enu · q_enu_flu · T_flu_frd
//! yaw_ned = π/2 − yaw_enu (heading from north, clockwise; ENU yaw from east, counter-clockwise)
//! ```

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// A 3-vector (m, m/s, rad/s, N or N m, as the field says).
pub type Vec3 = Vector3<f64>;

/// Standard gravity (m/s²).
pub const GRAVITY: f64 = 9.80665;

/// An ENU vector in NED: `(n, e, -u)`.
#[inline]
pub fn enu_to_ned(v: Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// A NED vector in ENU (the same swap: the map is its own inverse).
#[inline]
pub fn ned_to_enu(v: Vec3) -> Vec3 {
    enu_to_ned(v)
}

/// A FLU body vector in FRD: `(f, -l, -u)`.
#[inline]
pub fn flu_to_frd(v: Vec3) -> Vec3 {
    Vec3::new(v.x, -v.y, -v.z)
}

/// A FRD body vector in FLU (its own inverse).
#[inline]
pub fn frd_to_flu(v: Vec3) -> Vec3 {
    flu_to_frd(v)
}

fn t_ned_enu() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0))
}

fn t_flu_frd() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0))
}

/// The attitude `q_enu_flu` (FLU body to ENU) as PX4's `q_ned_frd` (FRD body to NED).
///
/// `q_ned_frd = q_ned_enu ⊗ q_enu_flu ⊗ q_flu_frd` with the constant
/// half-turns `q_ned_enu = (0, 1/√2, 1/√2, 0)` (about the axis between east
/// and north) and `q_flu_frd = (0, 1, 0, 0)` (about forward): two
/// quaternion products, done at every physics tick by the autopilot.
#[inline]
pub fn attitude_to_ned(q_enu_flu: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let a = nalgebra::Quaternion::new(0.0, s, s, 0.0);
    let b = nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0);
    UnitQuaternion::new_unchecked(a * q_enu_flu.quaternion() * b)
}

/// PX4's `q_ned_frd` as cordon's `q_enu_flu`.
pub fn attitude_from_ned(q_ned_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    // T_ned_enu and T_flu_frd are their own inverses.
    let r = t_ned_enu() * q_ned_frd.to_rotation_matrix() * t_flu_frd();
    UnitQuaternion::from_rotation_matrix(&r)
}

/// ENU yaw (rad, from east, counter-clockwise) as NED yaw (from north, clockwise).
#[inline]
pub fn yaw_to_ned(yaw_enu: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_enu)
}

/// NED yaw as ENU yaw (the same map: it is its own inverse).
#[inline]
pub fn yaw_from_ned(yaw_ned: f64) -> f64 {
    yaw_to_ned(yaw_ned)
}

/// An angle wrapped into (−π, π] (rad).
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    if a > -std::f64::consts::PI && a <= std::f64::consts::PI {
        // Already there (the remainder below would return it unchanged).
        return a;
    }
    let two_pi = std::f64::consts::TAU;
    let mut a = a % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a <= -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

/// The yaw (rad, about world z, from the world x axis) of an attitude:
/// the heading of its body x axis projected on the ground plane.
#[inline]
pub fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vec3::x();
    x.y.atan2(x.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).norm() < 1e-12
    }

    #[test]
    fn east_north_up_axes_map_to_ned_axes() {
        assert_eq!(enu_to_ned(Vec3::x()), Vec3::y()); // east is NED y
        assert_eq!(enu_to_ned(Vec3::y()), Vec3::x()); // north is NED x
        assert_eq!(enu_to_ned(Vec3::z()), -Vec3::z()); // up is NED -z
        let v = Vec3::new(1.5, -2.0, 3.25);
        assert_eq!(ned_to_enu(enu_to_ned(v)), v);
        assert_eq!(frd_to_flu(flu_to_frd(v)), v);
        assert_eq!(flu_to_frd(Vec3::y()), -Vec3::y()); // left is -right
        assert_eq!(flu_to_frd(Vec3::z()), -Vec3::z()); // up is -down
    }

    /// A rotation about each axis in cordon's frames rotates the converted
    /// vectors the same way in PX4's: `ned(q v) = q_ned (frd(v))`.
    #[test]
    fn attitudes_rotate_vectors_the_same_way_in_both_frame_pairs() {
        for axis in [Vec3::x_axis(), Vec3::y_axis(), Vec3::z_axis()] {
            for angle in [0.3, -1.1, 2.5] {
                let q = UnitQuaternion::from_axis_angle(&axis, angle);
                let qn = attitude_to_ned(&q);
                for v in [Vec3::x(), Vec3::y(), Vec3::z(), Vec3::new(0.3, -0.7, 1.9)] {
                    assert!(
                        close(enu_to_ned(q * v), qn * flu_to_frd(v)),
                        "axis {axis:?} angle {angle}"
                    );
                }
                let back = attitude_from_ned(&qn);
                assert!(back.angle_to(&q) < 1e-12);
            }
        }
    }

    #[test]
    fn level_attitude_facing_east_is_ned_yaw_of_ninety_degrees() {
        let level_east = UnitQuaternion::identity();
        let qn = attitude_to_ned(&level_east);
        // Body forward (FRD x) points east = NED y.
        assert!(close(qn * Vec3::x(), Vec3::y()));
        assert!((yaw_of(&qn) - FRAC_PI_2).abs() < 1e-12);
        assert!((yaw_to_ned(0.0) - FRAC_PI_2).abs() < 1e-12);
        // Facing north: ENU yaw π/2, NED yaw 0.
        assert!(yaw_to_ned(FRAC_PI_2).abs() < 1e-12);
        assert!((yaw_from_ned(yaw_to_ned(0.4)) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn pitching_nose_down_about_body_y_tilts_thrust_forward() {
        // FLU: a positive rotation about +y (left) pitches the nose down,
        // so body up (thrust) leans forward (+x): q * z has a +x part.
        let q = UnitQuaternion::from_axis_angle(&Vec3::y_axis(), 0.2);
        let up = q * Vec3::z();
        assert!(up.x > 0.0 && up.z > 0.0);
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
