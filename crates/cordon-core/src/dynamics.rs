//! Agent dynamics.
//!
//! [`AgentDynamics`] is the swappable part of step 3 of the loop: it holds
//! a commanded velocity for `dt` and advances one agent's state. The paper's
//! model is [`SingleIntegrator`]; richer vehicles (a multirotor with a
//! cascaded velocity loop) implement the same trait with a larger state.

use crate::edge_once::{LANES, TILE};
use crate::geometry::Vector;

/// The velocity saturation of eq. (sat_control):
/// `sat(u) = u` if `|u| <= u_max`, else `u_max u / |u|`.
///
/// The scaled vector is shrunk by a further 4 ulp so that its computed norm
/// never exceeds `u_max` through rounding.
///
/// Commands too large for `|u|²` to be represented are rescaled by their
/// largest component first, so they still saturate along their direction;
/// a NaN or infinite command stays non-finite (the simulator stops on it).
#[inline]
pub fn saturate<const D: usize>(u: Vector<D>, max_speed: f64) -> Vector<D> {
    let n2 = u.norm_squared();
    if n2 <= max_speed * max_speed {
        u
    } else if n2.is_finite() {
        u * (max_speed / n2.sqrt() * (1.0 - 4.0 * f64::EPSILON))
    } else {
        let v = u / u.amax();
        v * (max_speed / v.norm() * (1.0 - 4.0 * f64::EPSILON))
    }
}

/// [`saturate`] of every command, `T` (a multiple of [`LANES`]) at a time
/// with the roots and divisions in vector lanes.
#[inline(always)]
fn saturate_tiles<const D: usize, const T: usize>(commands: &mut [Vector<D>], m: f64) {
    use wide::f64x8;
    let shrink = f64x8::splat(1.0 - 4.0 * f64::EPSILON);
    // Past a short tile's end the lanes hold zeros or the previous tile's
    // values: they give factors nobody reads.
    let mut n2 = [0.0; T];
    let mut factor = [0.0; T];
    for tile in commands.chunks_mut(T) {
        let mut finite = true;
        for (n, u) in n2.iter_mut().zip(tile.iter()) {
            *n = u.norm_squared();
            finite &= n.is_finite();
        }
        if !finite {
            for u in tile {
                *u = saturate(*u, m);
            }
            continue;
        }
        for i in (0..tile.len().div_ceil(LANES) * LANES).step_by(LANES) {
            let n = f64x8::new(n2[i..i + LANES].try_into().expect("8 lanes"));
            let f = f64x8::splat(m) / n.sqrt() * shrink;
            factor[i..i + LANES].copy_from_slice(&f.to_array());
        }
        for ((u, &n), &f) in tile.iter_mut().zip(&n2).zip(&factor) {
            // As in `saturate`: kept when within the limit, so a NaN limit
            // gives the same result.
            let within = n <= m * m;
            if !within {
                *u *= f;
            }
        }
    }
}

/// One agent's motion under a held velocity command.
///
/// The simulator keeps every agent's position in one contiguous array and
/// whatever else the model needs (velocity, attitude, controller integrators)
/// in a second one of [`AgentDynamics::Extra`]; the single integrator has
/// none, so its second array takes no memory.
pub trait AgentDynamics<const D: usize>: Sync {
    /// Internal state beyond the position.
    type Extra: Copy + Send + Sync + std::fmt::Debug;

    /// The internal state of an agent at rest at `position` (m).
    fn at_rest(&self, position: Vector<D>) -> Self::Extra;

    /// The command the vehicle accepts for a requested velocity (m/s).
    fn saturate(&self, command: Vector<D>) -> Vector<D>;

    /// [`Self::saturate`] of every command in `commands` (m/s), for the
    /// simulator's vectorised path; must give the same bits as `saturate`
    /// on each (the default calls it on each).
    #[inline(always)]
    fn saturate_all(&self, commands: &mut [Vector<D>]) {
        for u in commands {
            *u = self.saturate(*u);
        }
    }

    /// Advances one agent by `dt` (s) with `command` (already saturated) held.
    fn advance(&self, position: &mut Vector<D>, extra: &mut Self::Extra, command: Vector<D>, dt: f64);

    /// A bound on how far (m) any agent moves in `dt` (s) when no command
    /// exceeds `max_command_norm` (m/s); infinite (the default) when the
    /// model cannot bound it. The metrics' proximity lists are rebuilt
    /// only when the accumulated bound exceeds their skin.
    fn max_displacement(&self, max_command_norm: f64, dt: f64) -> f64 {
        let _ = (max_command_norm, dt);
        f64::INFINITY
    }
}

/// `dx/dt = sat(u, u_max)`: a holonomic point with a speed limit, eq. (sys_model).
///
/// The held-command update `x(t + dt) = x(t) + u dt` is exact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingleIntegrator {
    /// Speed bound u_max (m/s), > 0.
    pub max_speed: f64,
}

impl<const D: usize> AgentDynamics<D> for SingleIntegrator {
    type Extra = ();

    #[inline]
    fn at_rest(&self, _position: Vector<D>) {}

    #[inline(always)]
    fn saturate(&self, command: Vector<D>) -> Vector<D> {
        saturate(command, self.max_speed)
    }

    /// The square roots and divisions in vector lanes, [`TILE`] commands
    /// at a time; a tile with a command that is not finite goes through the
    /// scalar [`saturate`].
    #[inline(always)]
    fn saturate_all(&self, commands: &mut [Vector<D>]) {
        if commands.len() >= TILE {
            saturate_tiles::<D, TILE>(commands, self.max_speed);
        } else {
            saturate_tiles::<D, LANES>(commands, self.max_speed);
        }
    }

    #[inline(always)]
    fn advance(&self, position: &mut Vector<D>, _extra: &mut (), command: Vector<D>, dt: f64) {
        *position += command * dt;
    }

    /// `|u| dt` (rounding is bounded by the metrics).
    fn max_displacement(&self, max_command_norm: f64, dt: f64) -> f64 {
        max_command_norm * dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;

    #[test]
    fn saturation_caps_magnitude_and_keeps_direction() {
        let u = Vec2::new(30.0, 40.0);
        let s = saturate(u, 3.0);
        assert!((s.norm() - 3.0).abs() < 1e-12);
        assert!(s.norm() <= 3.0);
        for k in 1..1000 {
            let u = Vec2::new(k as f64 * 0.731, -(k as f64).sqrt() * 3.3);
            assert!(saturate(u, 3.0).norm() <= 3.0, "{u}");
        }
        assert!((s.normalize() - u.normalize()).norm() < 1e-12);
        // |u|² overflows: still saturates along u.
        let huge = Vec2::new(3e200, -4e200);
        let s = saturate(huge, 3.0);
        assert!((s - Vec2::new(1.8, -2.4)).norm() < 1e-12, "{s}");
        assert!(!saturate(Vec2::new(f64::NAN, 1.0), 3.0)[0].is_finite());
        let small = Vec2::new(0.1, -0.2);
        assert_eq!(saturate(small, 3.0), small);
    }
}
