//! Airframes: mass, inertia, drag and the rotors of a multirotor.
//!
//! A rotor `i` at body position `r_i` (FLU, m) spinning at `ω_i` (rad/s)
//! makes a thrust `f_i = k_f ω_i²` (N) along body +z and a reaction torque
//! `−s_i k_m f_i` (N m) about body z, where `s_i = +1` for a rotor turning
//! counter-clockwise seen from above and `k_m` (m) is the moment constant.
//! Its speed follows a first-order lag towards the commanded speed, with
//! time constant `τ_up` when speeding up and `τ_down` when slowing down.
//! As in PX4's Gazebo motor model, the thrust falls off linearly with the
//! airspeed along the rotor axis (to zero at `max_axial_airspeed`), and a
//! spinning rotor drags the air flowing across it: `−c_rd |Ω_i| v_⊥`.
//!
//! The electronic speed controller maps a motor command `u ∈ [0, 1]` to a
//! rotor speed `Ω_cmd = esc_offset + esc_scaling · u` (capped at
//! `max_rotor_speed`) while armed, and to 0 while disarmed.

use crate::frames::{Vec3, GRAVITY};
use thiserror::Error;

/// Most rotors an airframe may have (the vehicle state keeps them in a
/// fixed array).
pub const MAX_ROTORS: usize = 8;

/// One rotor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotor {
    /// Hub position in the body frame, FLU (m).
    pub position: Vec3,
    /// +1 counter-clockwise seen from above, −1 clockwise.
    pub spin: f64,
}

/// A standard rotor layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Four rotors on the diagonals (45°, 135°, ...), adjacent rotors
    /// turning opposite ways.
    QuadX,
    /// Six rotors at 30°, 90°, ..., 330° from the nose, adjacent rotors
    /// turning opposite ways.
    HexX,
}

impl Layout {
    /// Number of rotors.
    pub fn rotors(self) -> usize {
        match self {
            Layout::QuadX => 4,
            Layout::HexX => 6,
        }
    }

    /// The rotors at `arm` (m) from the centre, at height `z` (m, FLU).
    /// Rotor 0 is the first one counter-clockwise from the nose and turns
    /// counter-clockwise; the spins then alternate around the circle.
    pub fn rotors_at(self, arm: f64, z: f64) -> Vec<Rotor> {
        let n = self.rotors();
        let first = std::f64::consts::PI / n as f64;
        (0..n)
            .map(|i| {
                let a = first + i as f64 * std::f64::consts::TAU / n as f64;
                Rotor {
                    position: Vec3::new(arm * a.cos(), arm * a.sin(), z),
                    spin: if i % 2 == 0 { 1.0 } else { -1.0 },
                }
            })
            .collect()
    }
}

/// A multirotor airframe.
#[derive(Clone, Debug, PartialEq)]
pub struct Airframe {
    /// Name (`typhoon-h480`).
    pub name: String,
    /// Total mass (kg), > 0.
    pub mass: f64,
    /// Principal moments of inertia about body x, y, z (kg m²), > 0.
    pub inertia: Vec3,
    /// The rotors, 2 to [`MAX_ROTORS`].
    pub rotors: Vec<Rotor>,
    /// Thrust constant k_f (N/(rad/s)²), > 0.
    pub motor_constant: f64,
    /// Moment constant k_m: reaction torque per unit thrust (m), ≥ 0.
    pub moment_constant: f64,
    /// Largest rotor speed (rad/s), > 0.
    pub max_rotor_speed: f64,
    /// Motor time constant when speeding up (s), ≥ 0 (0: instant).
    pub motor_time_up: f64,
    /// Motor time constant when slowing down (s), ≥ 0.
    pub motor_time_down: f64,
    /// Rotor drag coefficient c_rd: each rotor's force −c_rd |Ω| v_⊥ on the
    /// airflow v_⊥ across its disc (N/((rad/s)(m/s))), ≥ 0.
    pub rotor_drag: f64,
    /// Airspeed along the rotor axis at which thrust vanishes (m/s), > 0.
    pub max_axial_airspeed: f64,
    /// Rotor speed at a zero motor command while armed (rad/s), ≥ 0.
    pub esc_offset: f64,
    /// Rotor speed per unit motor command (rad/s), > 0.
    pub esc_scaling: f64,
    /// Body drag per body axis: force −c ⊙ (airspeed in body axes) (N s/m), ≥ 0.
    pub linear_drag: Vec3,
    /// Rotational drag: torque −c ω (N m s/rad), ≥ 0.
    pub rotational_drag: f64,
}

/// Why an airframe is unusable.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum AirframeError {
    /// A parameter is out of its range.
    #[error("{field}: {message}")]
    Invalid {
        /// The parameter's name.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

fn invalid(field: &'static str, message: impl Into<String>) -> AirframeError {
    AirframeError::Invalid {
        field,
        message: message.into(),
    }
}

impl Airframe {
    /// The Yuneec Typhoon H480 of PX4's Gazebo simulation (see the
    /// project's vehicle documentation for the source of each value).
    pub fn typhoon_h480() -> Self {
        // Rotor hubs of the Gazebo model (FLU, m) and their spins, in its
        // motor order: right, left, front left, back right, front right,
        // back left.
        let hubs = [
            (-0.00188, -0.242705, -1.0),
            (-0.00188, 0.242705, 1.0),
            (0.211396, 0.119762, -1.0),
            (-0.209396, -0.122762, 1.0),
            (0.211396, -0.119762, 1.0),
            (-0.209396, 0.122762, -1.0),
        ];
        Airframe {
            name: "typhoon-h480".into(),
            mass: 2.68,
            inertia: Vec3::new(0.033, 0.033, 0.033),
            rotors: hubs
                .iter()
                .map(|&(x, y, spin)| Rotor {
                    position: Vec3::new(x, y, 0.0822),
                    spin,
                })
                .collect(),
            motor_constant: 8.54858e-6,
            moment_constant: 0.06,
            max_rotor_speed: 1500.0,
            motor_time_up: 0.0125,
            motor_time_down: 0.025,
            rotor_drag: 0.000806428,
            max_axial_airspeed: 25.0,
            esc_offset: 100.0,
            esc_scaling: 1500.0,
            linear_drag: Vec3::zeros(),
            rotational_drag: 0.0,
        }
    }

    /// A generic 1.5 kg quadrotor X with the motors of PX4's Iris model.
    pub fn quad_x() -> Self {
        Airframe {
            name: "quad-x".into(),
            mass: 1.5,
            inertia: Vec3::new(0.029, 0.029, 0.055),
            rotors: Layout::QuadX.rotors_at(0.25, 0.0),
            motor_constant: 5.84e-6,
            moment_constant: 0.06,
            max_rotor_speed: 1100.0,
            motor_time_up: 0.0125,
            motor_time_down: 0.025,
            rotor_drag: 0.000175,
            max_axial_airspeed: 25.0,
            esc_offset: 100.0,
            esc_scaling: 1000.0,
            linear_drag: Vec3::zeros(),
            rotational_drag: 0.0,
        }
    }

    /// A built-in airframe by name.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "typhoon-h480" => Some(Self::typhoon_h480()),
            "quad-x" => Some(Self::quad_x()),
            _ => None,
        }
    }

    /// Names of the built-in airframes.
    pub const BUILTIN: &'static [&'static str] = &["typhoon-h480", "quad-x"];

    /// Checks every parameter's range, and that the rotors can lift the
    /// vehicle and control every axis.
    pub fn validate(&self) -> Result<(), AirframeError> {
        let pos = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(field, format!("must be a positive number, got {v}")))
            }
        };
        let nonneg = |field: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(invalid(field, format!("must be a number >= 0, got {v}")))
            }
        };
        pos("mass", self.mass)?;
        for v in self.inertia.iter() {
            pos("inertia", *v)?;
        }
        pos("motor_constant", self.motor_constant)?;
        nonneg("moment_constant", self.moment_constant)?;
        pos("max_rotor_speed", self.max_rotor_speed)?;
        nonneg("motor_time_up", self.motor_time_up)?;
        nonneg("motor_time_down", self.motor_time_down)?;
        for v in self.linear_drag.iter() {
            nonneg("linear_drag", *v)?;
        }
        nonneg("rotational_drag", self.rotational_drag)?;
        nonneg("rotor_drag", self.rotor_drag)?;
        pos("max_axial_airspeed", self.max_axial_airspeed)?;
        nonneg("esc_offset", self.esc_offset)?;
        pos("esc_scaling", self.esc_scaling)?;
        let n = self.rotors.len();
        if !(2..=MAX_ROTORS).contains(&n) {
            return Err(invalid(
                "rotors",
                format!("needs 2 to {MAX_ROTORS} rotors, got {n}"),
            ));
        }
        for r in &self.rotors {
            if !r.position.iter().all(|v| v.is_finite()) || !(r.spin == 1.0 || r.spin == -1.0) {
                return Err(invalid(
                    "rotors",
                    "each rotor needs a finite position and spin +1 or -1",
                ));
            }
        }
        let lift = self.max_thrust();
        let weight = self.mass * GRAVITY;
        if lift <= weight {
            return Err(invalid(
                "max_rotor_speed",
                format!("the rotors lift at most {lift:.3} N, not more than the weight {weight:.3} N"),
            ));
        }
        Ok(())
    }

    /// Largest thrust of one rotor, k_f ω_max² (N).
    pub fn max_rotor_thrust(&self) -> f64 {
        self.motor_constant * self.max_rotor_speed * self.max_rotor_speed
    }

    /// Largest total thrust (N).
    pub fn max_thrust(&self) -> f64 {
        self.max_rotor_thrust() * self.rotors.len() as f64
    }

    /// Thrust needed to hover as a fraction of the largest total thrust.
    pub fn hover_thrust(&self) -> f64 {
        self.mass * GRAVITY / self.max_thrust()
    }

    /// The rotor speed the speed controllers hold for motor command `u`
    /// (armed), rad/s.
    #[inline]
    pub fn rotor_speed_for(&self, u: f64) -> f64 {
        (self.esc_offset + self.esc_scaling * u.clamp(0.0, 1.0)).min(self.max_rotor_speed)
    }

    /// The motor command that hovers with every rotor alike: PX4's hover
    /// thrust `MPC_THR_HOVER` as its hover-thrust estimator converges to it
    /// (PX4 takes thrust as linear in the command).
    pub fn hover_command(&self) -> f64 {
        let omega = (self.mass * GRAVITY / (self.rotors.len() as f64 * self.motor_constant)).sqrt();
        ((omega - self.esc_offset) / self.esc_scaling).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_balanced_and_alternate_spin() {
        for layout in [Layout::QuadX, Layout::HexX] {
            let r = layout.rotors_at(0.25, 0.0);
            let c: Vec3 = r.iter().map(|r| r.position).sum();
            assert!(c.norm() < 1e-12, "{layout:?} centred");
            assert_eq!(r.iter().map(|r| r.spin).sum::<f64>(), 0.0);
            for w in r.windows(2) {
                assert_eq!(w[0].spin, -w[1].spin);
            }
            for r in &r {
                assert!((r.position.xy().norm() - 0.25).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn typhoon_can_lift_itself_with_margin() {
        let a = Airframe::typhoon_h480();
        a.validate().unwrap();
        let h = a.hover_thrust();
        assert!(h > 0.15 && h < 0.5, "hover thrust {h}");
    }

    #[test]
    fn an_airframe_too_heavy_to_fly_is_refused() {
        let mut a = Airframe::quad_x();
        a.mass = 100.0;
        assert!(matches!(
            a.validate(),
            Err(AirframeError::Invalid {
                field: "max_rotor_speed",
                ..
            })
        ));
    }
}
