//! Target motions: the target's exact position and velocity at time t.
//!
//! More motions can be added by implementing [`TargetMotion`]; the
//! simulator only asks for position and velocity at an instant.

use crate::geometry::Vector;
use std::sync::Arc;

/// A target trajectory known in closed form.
pub trait TargetMotion<const D: usize>: Sync {
    /// Position x_T(t) (m) and velocity v_T(t) = dx_T/dt (m/s) at time `t`
    /// (s), together (the simulator asks for both at every instant).
    fn state(&self, t: f64) -> (Vector<D>, Vector<D>);

    /// The largest speed the target ever has (m/s).
    fn max_speed(&self) -> f64;

    /// Position x_T(t) (m) at time `t` (s).
    #[inline]
    fn position(&self, t: f64) -> Vector<D> {
        self.state(t).0
    }

    /// Velocity v_T(t) (m/s) at time `t` (s).
    #[inline]
    fn velocity(&self, t: f64) -> Vector<D> {
        self.state(t).1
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

/// A target motion evaluated once at the sampling instants of a run and
/// read back after: the runs of a sweep repeat one trajectory, and a table
/// lookup costs less than a sine and a cosine.
///
/// At `t = n dt` with `dt = 1 / rate` and `n = 0..=steps`, computed as the
/// sampled simulator computes its instants (`n as f64 * dt`), `state(t)` is
/// the stored value, bit for bit what the inner motion gives there. Any
/// other instant falls through to the inner motion, so a `Tabulated` motion
/// is the inner one everywhere. Clones share the table.
#[derive(Clone, Debug)]
pub struct Tabulated<const D: usize, T> {
    inner: T,
    rate: f64,
    dt: f64,
    states: Arc<[(Vector<D>, Vector<D>)]>,
}

impl<const D: usize, T: TargetMotion<D>> Tabulated<D, T> {
    /// Tabulates `inner` at `rate` (Hz, > 0) over `steps + 1` instants
    /// (`steps = round(duration rate)` for a run of `duration` s), 2·D·8
    /// bytes per instant.
    pub fn new(inner: T, rate: f64, steps: usize) -> Self {
        let dt = 1.0 / rate;
        let states = (0..=steps).map(|n| inner.state(n as f64 * dt)).collect();
        Tabulated {
            inner,
            rate,
            dt,
            states,
        }
    }

    /// Bytes of the table.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&*self.states)
    }

    /// Whether `other` reads the same table (a clone of this one).
    pub fn same_table(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.states, &other.states)
    }

    /// The motion this table samples.
    pub fn inner(&self) -> &T {
        &self.inner
    }
}

impl<const D: usize, T: TargetMotion<D>> TargetMotion<D> for Tabulated<D, T> {
    #[inline]
    fn state(&self, t: f64) -> (Vector<D>, Vector<D>) {
        let n = (t * self.rate).round();
        // `n < len` is false for NaN; the exact check makes any instant
        // that is not one of the table's fall through.
        if n >= 0.0 && n < self.states.len() as f64 {
            let i = n as usize;
            if (i as f64 * self.dt).to_bits() == t.to_bits() {
                return self.states[i];
            }
        }
        self.inner.state(t)
    }

    fn max_speed(&self) -> f64 {
        self.inner.max_speed()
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
            paper_circle(),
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

    /// The paper's circling target (section 3).
    fn paper_circle() -> Target<2> {
        Target::Circle {
            center: Vec2::new(6.0, 9.0),
            radius: 5.0,
            speed: 1.0,
            phase: -std::f64::consts::FRAC_PI_2,
            direction: Direction::Ccw,
        }
    }

    #[test]
    fn paper_circle_starts_at_six_four_and_keeps_its_speed() {
        let m = paper_circle();
        assert!((m.position(0.0) - Vec2::new(6.0, 4.0)).norm() < 1e-12);
        // ccw from the bottom of the circle moves in +x.
        assert!(m.velocity(0.0)[0] > 0.99);
        assert!((m.velocity(12.0).norm() - 1.0).abs() < 1e-12);
        assert!(((m.position(3.0) - Vec2::new(6.0, 9.0)).norm() - 5.0).abs() < 1e-12);
    }

    #[test]
    fn tabulated_motion_is_the_inner_motion_bit_for_bit_at_and_between_its_instants() {
        let m = paper_circle();
        let rate = 100.0;
        let tab = Tabulated::new(m, rate, 6000);
        assert_eq!(tab.bytes(), 6001 * 4 * 8);
        let bits = |(p, v): (Vec2, Vec2)| [p[0], p[1], v[0], v[1]].map(f64::to_bits);
        let dt = 1.0 / rate;
        for n in (0..=6000).chain([6001, 12000]) {
            let t = n as f64 * dt;
            assert_eq!(bits(tab.state(t)), bits(m.state(t)), "n = {n}");
        }
        // Instants off the table, before it and past it.
        for t in [0.005, 12.3456, -0.01, 60.01, 1e300] {
            let (a, b) = (bits(tab.state(t)), bits(m.state(t)));
            assert_eq!(a, b, "t = {t}");
        }
        // Not a number: NaN in both (Rust leaves a NaN's bits to the
        // optimiser, so only NaN-ness is the same).
        let nan = |(p, v): (Vec2, Vec2)| [p[0], p[1], v[0], v[1]].map(f64::is_nan);
        assert_eq!(nan(tab.state(f64::NAN)), nan(m.state(f64::NAN)));
        assert_eq!(nan(m.state(f64::NAN)), [true; 4]);
        // A clone shares the table.
        let c = tab.clone();
        assert!(c.same_table(&tab));
        assert!(!Tabulated::new(m, rate, 6000).same_table(&tab));
        assert_eq!(tab.max_speed(), 1.0);
    }

    /// Counts the instants it is asked for.
    struct Counted(Target<2>, std::sync::atomic::AtomicUsize);

    impl TargetMotion<2> for Counted {
        fn max_speed(&self) -> f64 {
            self.0.max_speed()
        }
        fn state(&self, t: f64) -> (Vec2, Vec2) {
            self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.0.state(t)
        }
    }

    #[test]
    fn tabulated_motion_reads_its_instants_from_the_table_and_asks_the_inner_motion_otherwise() {
        let inner = Counted(
            Target::Straight {
                position: Vec2::new(1.0, 2.0),
                velocity: Vec2::new(0.3, -0.1),
            },
            0.into(),
        );
        let tab = Tabulated::new(inner, 50.0, 100);
        let asked = || tab.inner().1.load(std::sync::atomic::Ordering::Relaxed);
        assert_eq!(asked(), 101);
        for n in 0..=100 {
            tab.state(n as f64 * (1.0 / 50.0));
        }
        assert_eq!(asked(), 101, "every instant of the table is read from it");
        tab.state(0.011);
        tab.state(101.0 / 50.0);
        assert_eq!(asked(), 103);
    }
}
