//! Target motions: the target's exact position and velocity at time t.
//!
//! More motions can be added by implementing [`TargetMotion`]; the
//! simulator only asks for position and velocity at an instant.

use crate::geometry::Vector;

/// A target trajectory known in closed form.
pub trait TargetMotion<const D: usize>: Sync {
    /// Position x_T(t) (m) at time `t` (s).
    fn position(&self, t: f64) -> Vector<D>;
    /// Velocity v_T(t) = dx_T/dt (m/s) at time `t` (s).
    fn velocity(&self, t: f64) -> Vector<D>;
    /// The largest speed the target ever has (m/s).
    fn max_speed(&self) -> f64;

    /// Position (m) and velocity (m/s) together; implementations override it
    /// when the two share work.
    #[inline]
    fn state(&self, t: f64) -> (Vector<D>, Vector<D>) {
        (self.position(t), self.velocity(t))
    }
}

/// Direction of travel on a circle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Counter-clockwise (s = +1).
    Ccw,
    /// Clockwise (s = -1).
    Cw,
}

/// The target motions of the scenario contract.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target<const D: usize> {
    /// Fixed at `position` (m).
    Stationary {
        /// Position (m).
        position: Vector<D>,
    },
    /// `x_T(t) = position + velocity * t`.
    Straight {
        /// Position at t = 0 (m).
        position: Vector<D>,
        /// Constant velocity (m/s).
        velocity: Vector<D>,
    },
    /// `x_T(t) = center + radius (cos(phase + s w t), sin(phase + s w t))`
    /// in the first two axes, `w = speed / radius`, other axes constant.
    Circle {
        /// Centre (m).
        center: Vector<D>,
        /// Radius (m), > 0.
        radius: f64,
        /// Speed along the circle (m/s), > 0.
        speed: f64,
        /// Angle about the centre at t = 0 (rad).
        phase: f64,
        /// Sense of travel.
        direction: Direction,
    },
}

impl Direction {
    /// s = +1 (ccw) or -1 (cw).
    #[inline]
    pub fn sign(self) -> f64 {
        match self {
            Direction::Ccw => 1.0,
            Direction::Cw => -1.0,
        }
    }
}

impl<const D: usize> TargetMotion<D> for Target<D> {
    #[inline]
    fn position(&self, t: f64) -> Vector<D> {
        self.state(t).0
    }

    #[inline]
    fn velocity(&self, t: f64) -> Vector<D> {
        self.state(t).1
    }

    #[inline]
    fn state(&self, t: f64) -> (Vector<D>, Vector<D>) {
        match *self {
            Target::Stationary { position } => (position, Vector::zeros()),
            Target::Straight { position, velocity } => (position + velocity * t, velocity),
            Target::Circle {
                center,
                radius,
                speed,
                phase,
                direction,
            } => {
                let sign = direction.sign();
                let th = phase + sign * (speed / radius) * t;
                let (mut p, mut v) = (center, Vector::zeros());
                if D >= 2 {
                    let (s, c) = th.sin_cos();
                    p[0] += radius * c;
                    p[1] += radius * s;
                    v[0] = -sign * speed * s;
                    v[1] = sign * speed * c;
                }
                (p, v)
            }
        }
    }

    fn max_speed(&self) -> f64 {
        match *self {
            Target::Stationary { .. } => 0.0,
            Target::Straight { velocity, .. } => velocity.norm(),
            Target::Circle { speed, .. } => speed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;

    #[test]
    fn velocity_is_the_derivative_of_position_for_every_motion() {
        let motions = [
            Target::Stationary {
                position: Vec2::new(1.0, 2.0),
            },
            Target::Straight {
                position: Vec2::new(6.0, 4.0),
                velocity: Vec2::new(0.2, 0.2),
            },
            Target::Circle {
                center: Vec2::new(6.0, 9.0),
                radius: 5.0,
                speed: 1.0,
                phase: -std::f64::consts::FRAC_PI_2,
                direction: Direction::Ccw,
            },
            Target::Circle {
                center: Vec2::new(0.0, 0.0),
                radius: 2.0,
                speed: 0.5,
                phase: 0.3,
                direction: Direction::Cw,
            },
        ];
        for m in motions {
            for &t in &[0.0, 1.3, 17.0] {
                let h = 1e-6;
                let fd = (m.position(t + h) - m.position(t - h)) / (2.0 * h);
                assert!((fd - m.velocity(t)).norm() < 1e-7, "{m:?} at t = {t}");
                assert_eq!(m.state(t), (m.position(t), m.velocity(t)));
            }
        }
    }

    #[test]
    fn paper_circle_starts_at_six_four_and_keeps_its_speed() {
        let m = Target::Circle {
            center: Vec2::new(6.0, 9.0),
            radius: 5.0,
            speed: 1.0,
            phase: -std::f64::consts::FRAC_PI_2,
            direction: Direction::Ccw,
        };
        assert!((m.position(0.0) - Vec2::new(6.0, 4.0)).norm() < 1e-12);
        // ccw from the bottom of the circle moves in +x.
        assert!(m.velocity(0.0)[0] > 0.99);
        assert!((m.velocity(12.0).norm() - 1.0).abs() < 1e-12);
        assert!(((m.position(3.0) - Vec2::new(6.0, 9.0)).norm() - 5.0).abs() < 1e-12);
    }
}
