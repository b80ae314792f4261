//! A PX4-like multicopter autopilot: the cascade of PX4's `mc_pos_control`,
//! `mc_att_control`, `mc_rate_control` and control allocator, in PX4's own
//! frames (NED world, FRD body; see [`crate::frames`] for the conversion).
//!
//! ```text
//! position   v_sp  = K_p ⊙ (p_sp − p) + v_ff, |v_sp,xy| ≤ MPC_XY_VEL_MAX,
//!                    −MPC_Z_VEL_MAX_UP ≤ v_sp,z ≤ MPC_Z_VEL_MAX_DN          (position rate)
//! velocity   a_sp  = K_vp ⊙ e + ∫K_vi ⊙ e − K_vd ⊙ v̇,  e = v_sp − v,
//!                    v̇ the finite difference of v low-passed at MPC_VELD_LP
//! thrust     body_z = normalize(−a_x, −a_y, g) tilted at most MPC_TILTMAX_AIR,
//!            T_z   = a_z · hover / g − hover,  T = min(T_z / body_z,z, −MPC_THR_MIN),
//!            thr   = T body_z; vertical priority keeping MPC_THR_XY_MARG for xy;
//!            anti-windup: vertical when the thrust limits are hit, horizontal
//!            by tracking (e_xy −= 2/K_vp (a_sp,xy − a_produced,xy) when saturated)
//! attitude   q_sp from body_z and the yaw setpoint; ω_sp = K_att ⊙ 2 imag(q⁻¹ q_sp),
//!            tilt first, yaw weighted by MC_YAW_WEIGHT; |ω_sp| ≤ MC_*RATE_MAX   (physics rate)
//! rates      τ = K (P e_ω + ∫I e_ω − D ω̇), ω̇ low-passed at IMU_DGYRO_CUTOFF,
//!            integrator frozen towards a saturated axis and while landed      (physics rate)
//! mixer      motors = mix(τ, |thr|) (crate::mixer), Ω_cmd = ESC(motors)
//! ```
//!
//! The attitude and rate loops are written once for one vehicle or
//! [`LANES`] of them in vector lanes ([`Autopilot::update_lanes`],
//! [`crate::lanes`]); the mixer of a group's vehicles runs in lanes too
//! unless one needs desaturating. Each vehicle gets the same bits either
//! way.
//!
//! The autopilot reads the true state of the body (a perfect estimator).
//! Its hover thrust is the airframe's hover command, as PX4's hover-thrust
//! estimator (on by default) converges to it.
//!
//! **Modes** (as PX4's): disarmed (motors stopped), take-off (climb to an
//! altitude at MPC_TKO_SPEED, ramped over MPC_TKO_RAMP_T), hold (position
//! hold where the mode was entered) and offboard (track the velocity
//! setpoints streamed to it). Arming ([`Autopilot::arm`]) puts a landed
//! vehicle in hold at idle thrust until take-off or offboard lifts it off.
//! Offboard needs setpoints streaming before it
//! is entered; if none arrives for COM_OF_LOSS_T the vehicle falls back
//! to hold at the position where the last one left it.

use nalgebra::UnitQuaternion;
use thiserror::Error;

use crate::airframe::{Airframe, MAX_ROTORS};
use crate::body::BodyState;
use crate::frames::{attitude_to_ned, enu_to_ned, ned_to_enu, yaw_of, yaw_to_ned, Vec3, GRAVITY};
use crate::lanes::{Real, Wide, LANES};
use crate::mixer::{Allocation, Mixer};

/// PX4 parameters, by their PX4 names (values in PX4's units: degrees
/// where PX4 takes degrees).
#[derive(Clone, Debug, PartialEq)]
#[allow(non_snake_case)]
pub struct Px4Params {
    /// Horizontal position gain (1/s).
    pub MPC_XY_P: f64,
    /// Vertical position gain (1/s).
    pub MPC_Z_P: f64,
    /// Horizontal velocity P gain ((m/s²)/(m/s)).
    pub MPC_XY_VEL_P_ACC: f64,
    /// Horizontal velocity I gain ((m/s²)/m).
    pub MPC_XY_VEL_I_ACC: f64,
    /// Horizontal velocity D gain ((m/s²)/(m/s²)).
    pub MPC_XY_VEL_D_ACC: f64,
    /// Vertical velocity P gain.
    pub MPC_Z_VEL_P_ACC: f64,
    /// Vertical velocity I gain.
    pub MPC_Z_VEL_I_ACC: f64,
    /// Vertical velocity D gain.
    pub MPC_Z_VEL_D_ACC: f64,
    /// Largest horizontal velocity setpoint (m/s).
    pub MPC_XY_VEL_MAX: f64,
    /// Largest climb rate (m/s).
    pub MPC_Z_VEL_MAX_UP: f64,
    /// Largest descent rate (m/s).
    pub MPC_Z_VEL_MAX_DN: f64,
    /// Largest tilt in the air (deg).
    pub MPC_TILTMAX_AIR: f64,
    /// Hover thrust (normalised); the airframe's hover command by default.
    pub MPC_THR_HOVER: f64,
    /// Least collective thrust in the air (normalised).
    pub MPC_THR_MIN: f64,
    /// Largest collective thrust (normalised).
    pub MPC_THR_MAX: f64,
    /// Horizontal thrust kept when vertical thrust has priority (normalised).
    pub MPC_THR_XY_MARG: f64,
    /// Cut-off of the velocity-derivative low-pass (Hz).
    pub MPC_VELD_LP: f64,
    /// Take-off climb rate (m/s).
    pub MPC_TKO_SPEED: f64,
    /// Take-off ramp time (s).
    pub MPC_TKO_RAMP_T: f64,
    /// Roll attitude gain (1/s).
    pub MC_ROLL_P: f64,
    /// Pitch attitude gain (1/s).
    pub MC_PITCH_P: f64,
    /// Yaw attitude gain (1/s).
    pub MC_YAW_P: f64,
    /// Weight of yaw against tilt in the attitude error, [0, 1].
    pub MC_YAW_WEIGHT: f64,
    /// Largest roll rate (deg/s).
    pub MC_ROLLRATE_MAX: f64,
    /// Largest pitch rate (deg/s).
    pub MC_PITCHRATE_MAX: f64,
    /// Largest yaw rate (deg/s).
    pub MC_YAWRATE_MAX: f64,
    /// Roll-rate P gain (normalised torque per rad/s).
    pub MC_ROLLRATE_P: f64,
    /// Roll-rate I gain.
    pub MC_ROLLRATE_I: f64,
    /// Roll-rate D gain.
    pub MC_ROLLRATE_D: f64,
    /// Roll-rate overall gain.
    pub MC_ROLLRATE_K: f64,
    /// Roll-rate integrator limit (normalised torque).
    pub MC_RR_INT_LIM: f64,
    /// Pitch-rate P gain.
    pub MC_PITCHRATE_P: f64,
    /// Pitch-rate I gain.
    pub MC_PITCHRATE_I: f64,
    /// Pitch-rate D gain.
    pub MC_PITCHRATE_D: f64,
    /// Pitch-rate overall gain.
    pub MC_PITCHRATE_K: f64,
    /// Pitch-rate integrator limit.
    pub MC_PR_INT_LIM: f64,
    /// Yaw-rate P gain.
    pub MC_YAWRATE_P: f64,
    /// Yaw-rate I gain.
    pub MC_YAWRATE_I: f64,
    /// Yaw-rate D gain.
    pub MC_YAWRATE_D: f64,
    /// Yaw-rate overall gain.
    pub MC_YAWRATE_K: f64,
    /// Yaw-rate integrator limit.
    pub MC_YR_INT_LIM: f64,
    /// Cut-off of the angular-acceleration low-pass the rate D terms use (Hz).
    pub IMU_DGYRO_CUTOFF: f64,
    /// Offboard setpoints older than this lose offboard control (s).
    pub COM_OF_LOSS_T: f64,
}

impl Default for Px4Params {
    /// PX4's parameter defaults.
    fn default() -> Self {
        Px4Params {
            MPC_XY_P: 0.95,
            MPC_Z_P: 1.0,
            MPC_XY_VEL_P_ACC: 1.8,
            MPC_XY_VEL_I_ACC: 0.4,
            MPC_XY_VEL_D_ACC: 0.2,
            MPC_Z_VEL_P_ACC: 4.0,
            MPC_Z_VEL_I_ACC: 2.0,
            MPC_Z_VEL_D_ACC: 0.0,
            MPC_XY_VEL_MAX: 12.0,
            MPC_Z_VEL_MAX_UP: 3.0,
            MPC_Z_VEL_MAX_DN: 1.5,
            MPC_TILTMAX_AIR: 45.0,
            MPC_THR_HOVER: 0.5,
            MPC_THR_MIN: 0.12,
            MPC_THR_MAX: 1.0,
            MPC_THR_XY_MARG: 0.3,
            MPC_VELD_LP: 5.0,
            MPC_TKO_SPEED: 1.5,
            MPC_TKO_RAMP_T: 3.0,
            MC_ROLL_P: 6.5,
            MC_PITCH_P: 6.5,
            MC_YAW_P: 2.8,
            MC_YAW_WEIGHT: 0.4,
            MC_ROLLRATE_MAX: 220.0,
            MC_PITCHRATE_MAX: 220.0,
            MC_YAWRATE_MAX: 200.0,
            MC_ROLLRATE_P: 0.15,
            MC_ROLLRATE_I: 0.2,
            MC_ROLLRATE_D: 0.003,
            MC_ROLLRATE_K: 1.0,
            MC_RR_INT_LIM: 0.3,
            MC_PITCHRATE_P: 0.15,
            MC_PITCHRATE_I: 0.2,
            MC_PITCHRATE_D: 0.003,
            MC_PITCHRATE_K: 1.0,
            MC_PR_INT_LIM: 0.3,
            MC_YAWRATE_P: 0.2,
            MC_YAWRATE_I: 0.1,
            MC_YAWRATE_D: 0.0,
            MC_YAWRATE_K: 1.0,
            MC_YR_INT_LIM: 0.3,
            IMU_DGYRO_CUTOFF: 30.0,
            COM_OF_LOSS_T: 1.0,
        }
    }
}

macro_rules! params_by_name {
    ($($name:ident),* $(,)?) => {
        impl Px4Params {
            /// Every parameter's name.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            /// Sets the parameter `name` to `value`.
            pub fn set(&mut self, name: &str, value: f64) -> Result<(), ParamError> {
                match name {
                    $(stringify!($name) => self.$name = value,)*
                    _ => return Err(ParamError::Unknown(name.to_string())),
                }
                Ok(())
            }

            /// The parameter `name`.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $(stringify!($name) => Some(self.$name),)*
                    _ => None,
                }
            }
        }
    };
}

params_by_name!(
    MPC_XY_P,
    MPC_Z_P,
    MPC_XY_VEL_P_ACC,
    MPC_XY_VEL_I_ACC,
    MPC_XY_VEL_D_ACC,
    MPC_Z_VEL_P_ACC,
    MPC_Z_VEL_I_ACC,
    MPC_Z_VEL_D_ACC,
    MPC_XY_VEL_MAX,
    MPC_Z_VEL_MAX_UP,
    MPC_Z_VEL_MAX_DN,
    MPC_TILTMAX_AIR,
    MPC_THR_HOVER,
    MPC_THR_MIN,
    MPC_THR_MAX,
    MPC_THR_XY_MARG,
    MPC_VELD_LP,
    MPC_TKO_SPEED,
    MPC_TKO_RAMP_T,
    MC_ROLL_P,
    MC_PITCH_P,
    MC_YAW_P,
    MC_YAW_WEIGHT,
    MC_ROLLRATE_MAX,
    MC_PITCHRATE_MAX,
    MC_YAWRATE_MAX,
    MC_ROLLRATE_P,
    MC_ROLLRATE_I,
    MC_ROLLRATE_D,
    MC_ROLLRATE_K,
    MC_RR_INT_LIM,
    MC_PITCHRATE_P,
    MC_PITCHRATE_I,
    MC_PITCHRATE_D,
    MC_PITCHRATE_K,
    MC_PR_INT_LIM,
    MC_YAWRATE_P,
    MC_YAWRATE_I,
    MC_YAWRATE_D,
    MC_YAWRATE_K,
    MC_YR_INT_LIM,
    IMU_DGYRO_CUTOFF,
    COM_OF_LOSS_T,
);

impl Px4Params {
    /// PX4's defaults with the overrides of the airframe's PX4 start-up
    /// file (the Typhoon H480's sets MC_ROLL_P, MC_PITCH_P 9, the roll- and
    /// pitch-rate P/I/D 0.08/0.04/0.001 and MPC_XY_VEL_P_ACC 3,
    /// MPC_XY_VEL_I_ACC 4), and the airframe's hover command as MPC_THR_HOVER.
    pub fn for_airframe(airframe: &Airframe) -> Self {
        let mut p = Px4Params {
            MPC_THR_HOVER: airframe.hover_command(),
            ..Px4Params::default()
        };
        if airframe.name == "typhoon-h480" {
            p.MC_ROLL_P = 9.0;
            p.MC_PITCH_P = 9.0;
            p.MC_ROLLRATE_P = 0.08;
            p.MC_ROLLRATE_I = 0.04;
            p.MC_ROLLRATE_D = 0.001;
            p.MC_PITCHRATE_P = 0.08;
            p.MC_PITCHRATE_I = 0.04;
            p.MC_PITCHRATE_D = 0.001;
            p.MPC_XY_VEL_P_ACC = 3.0;
            p.MPC_XY_VEL_I_ACC = 4.0;
        }
        p
    }

    /// Checks that every parameter is finite and in its range.
    pub fn validate(&self) -> Result<(), ParamError> {
        for name in Self::NAMES {
            let v = self.get(name).unwrap_or(f64::NAN);
            let ok = match *name {
                "MC_YAW_WEIGHT" => (0.0..=1.0).contains(&v),
                "MPC_TILTMAX_AIR" => v > 0.0 && v < 90.0,
                "MPC_THR_HOVER" | "MPC_THR_MAX" => v > 0.0 && v <= 1.0,
                "MPC_THR_MIN" | "MPC_THR_XY_MARG" => (0.0..1.0).contains(&v),
                n if n.ends_with("_P")
                    || n.ends_with("_MAX")
                    || n.ends_with("_MAX_UP")
                    || n.ends_with("_MAX_DN")
                    || n.ends_with("_K")
                    || n.ends_with("_LP")
                    || n.ends_with("CUTOFF")
                    || n == "MPC_TKO_SPEED"
                    || n == "COM_OF_LOSS_T"
                    || n.ends_with("P_ACC") =>
                {
                    v.is_finite() && v > 0.0
                }
                _ => v.is_finite() && v >= 0.0,
            };
            if !ok {
                return Err(ParamError::OutOfRange {
                    name: name.to_string(),
                    value: v,
                });
            }
        }
        if self.MPC_THR_MIN >= self.MPC_THR_MAX {
            return Err(ParamError::OutOfRange {
                name: "MPC_THR_MIN".into(),
                value: self.MPC_THR_MIN,
            });
        }
        Ok(())
    }
}

/// A bad PX4 parameter.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum ParamError {
    /// No such parameter.
    #[error("unknown PX4 parameter `{0}`")]
    Unknown(String),
    /// Out of its range.
    #[error("{name} = {value} is out of range")]
    OutOfRange {
        /// The parameter.
        name: String,
        /// Its value.
        value: f64,
    },
}

/// Flight mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Motors stopped.
    Disarmed,
    /// Climbing to `altitude` (m, ENU z) above the point it took off from.
    Takeoff {
        /// Target altitude (m, ENU z).
        altitude: f64,
        /// When the take-off began (s).
        since: f64,
    },
    /// Holding a position.
    Hold,
    /// Tracking streamed velocity setpoints.
    Offboard,
}

/// Why a mode change was refused.
#[derive(Clone, Copy, Debug, Error, PartialEq, Eq)]
pub enum ModeError {
    /// Offboard needs setpoints streaming first.
    #[error("offboard refused: no setpoint in the last COM_OF_LOSS_T seconds")]
    NoSetpoints,
    /// The vehicle must be armed.
    #[error("refused: the vehicle is disarmed")]
    Disarmed,
}

/// A first-order low-pass (alpha filter) with cut-off `hz` at sample interval `dt`.
#[inline]
fn lowpass(prev: Vec3, x: Vec3, hz: f64, dt: f64) -> Vec3 {
    prev + (x - prev) * lowpass_gain(hz, dt)
}

/// The gain `a = dt / (dt + 1/(2π f_c))` of [`lowpass`] at `hz` (Hz) and `dt` (s).
#[inline]
fn lowpass_gain(hz: f64, dt: f64) -> f64 {
    let rc = 1.0 / (std::f64::consts::TAU * hz);
    dt / (dt + rc)
}

/// The autopilot of one vehicle.
#[derive(Clone, Debug)]
pub struct Autopilot {
    /// Parameters.
    pub params: Px4Params,
    mixer: Mixer,
    airframe_speeds: (f64, f64, f64),
    mode: Mode,
    landed: bool,
    /// Position loop interval (s).
    position_dt: f64,
    next_position_loop: f64,
    // Setpoints (NED).
    pos_sp: Vec3,
    yaw_sp: f64,
    offboard_vel: Vec3,
    last_setpoint: f64,
    // Velocity loop state (NED).
    vel_int: Vec3,
    vel_prev: Option<Vec3>,
    vel_dot: Vec3,
    thr_sp: Vec3,
    q_sp: UnitQuaternion<f64>,
    // Rate loop state (FRD).
    rate_int: Vec3,
    rates_prev: Option<Vec3>,
    rates_dot: Vec3,
    unallocated: [f64; 3],
    offboard_lost_at: Option<f64>,
}

impl Autopilot {
    /// A disarmed autopilot for `airframe` whose position loop runs at
    /// `position_rate` (Hz; PX4 runs it on every local-position estimate,
    /// about 100 Hz).
    pub fn new(airframe: &Airframe, params: Px4Params, position_rate: f64) -> Self {
        Autopilot {
            params,
            mixer: Mixer::new(airframe),
            airframe_speeds: (
                airframe.esc_offset,
                airframe.esc_scaling,
                airframe.max_rotor_speed,
            ),
            mode: Mode::Disarmed,
            landed: true,
            position_dt: 1.0 / position_rate,
            next_position_loop: 0.0,
            pos_sp: Vec3::zeros(),
            yaw_sp: 0.0,
            offboard_vel: Vec3::zeros(),
            last_setpoint: f64::NEG_INFINITY,
            vel_int: Vec3::zeros(),
            vel_prev: None,
            vel_dot: Vec3::zeros(),
            thr_sp: Vec3::zeros(),
            q_sp: UnitQuaternion::identity(),
            rate_int: Vec3::zeros(),
            rates_prev: None,
            rates_dot: Vec3::zeros(),
            unallocated: [0.0; 3],
            offboard_lost_at: None,
        }
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Whether the motors run.
    pub fn armed(&self) -> bool {
        self.mode != Mode::Disarmed
    }

    /// When offboard control was last lost for want of setpoints (s).
    pub fn offboard_lost_at(&self) -> Option<f64> {
        self.offboard_lost_at
    }

    /// The collective thrust setpoint (normalised, 0..1).
    pub fn thrust(&self) -> f64 {
        self.thr_sp.norm()
    }

    /// The hover thrust in use (normalised).
    pub fn hover_thrust(&self) -> f64 {
        self.params.MPC_THR_HOVER
    }

    /// Arms and climbs to `altitude` (m, ENU z) above where the vehicle is,
    /// holding its heading.
    pub fn takeoff(&mut self, t: f64, state: &BodyState, altitude: f64) {
        let p = enu_to_ned(state.position);
        self.pos_sp = Vec3::new(p.x, p.y, -altitude);
        self.yaw_sp = yaw_to_ned(yaw_of(&state.attitude));
        self.mode = Mode::Takeoff { altitude, since: t };
    }

    /// Arms on the ground in hold, as PX4 arms: the motors idle at
    /// MPC_THR_MIN until a take-off or offboard mode lifts the vehicle off.
    /// Arming an armed vehicle changes nothing.
    pub fn arm(&mut self, state: &BodyState) {
        if self.armed() {
            return;
        }
        self.pos_sp = enu_to_ned(state.position);
        self.yaw_sp = yaw_to_ned(yaw_of(&state.attitude));
        self.landed = true;
        self.mode = Mode::Hold;
    }

    /// Whether the autopilot considers the vehicle landed (disarmed, or
    /// armed and not yet lifted off by take-off or offboard).
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// When the last offboard setpoint arrived (s; −∞ before the first).
    pub fn last_setpoint_at(&self) -> f64 {
        self.last_setpoint
    }

    /// Holds the current position.
    pub fn hold(&mut self, state: &BodyState) -> Result<(), ModeError> {
        if !self.armed() {
            return Err(ModeError::Disarmed);
        }
        self.pos_sp = enu_to_ned(state.position);
        self.mode = Mode::Hold;
        Ok(())
    }

    /// Stops the motors.
    pub fn disarm(&mut self) {
        self.mode = Mode::Disarmed;
    }

    /// A velocity setpoint (ENU, m/s) received at `t` (s): tracked in offboard mode.
    pub fn set_velocity(&mut self, t: f64, velocity_enu: Vec3) {
        self.offboard_vel = enu_to_ned(velocity_enu);
        self.last_setpoint = t;
    }

    /// Switches to offboard; refused unless armed and setpoints are streaming.
    pub fn start_offboard(&mut self, t: f64) -> Result<(), ModeError> {
        if !self.armed() {
            return Err(ModeError::Disarmed);
        }
        if t - self.last_setpoint > self.params.COM_OF_LOSS_T {
            return Err(ModeError::NoSetpoints);
        }
        self.mode = Mode::Offboard;
        self.landed = false;
        Ok(())
    }

    /// One physics step at `t` (s) of length `dt` (s): the rotor speed
    /// commands (rad/s) for the body in `state`.
    pub fn update(&mut self, t: f64, dt: f64, state: &BodyState) -> [f64; MAX_ROTORS] {
        match self.prepare(t, state) {
            Some((q, w)) => self.inner_alone(q, w, dt),
            None => [0.0; MAX_ROTORS],
        }
    }

    /// The inner loops and the mixer of this vehicle alone, from the
    /// attitude `q` and rates `w` of [`Autopilot::prepare`].
    #[inline]
    fn inner_alone(&mut self, q: UnitQuaternion<f64>, w: Vec3, dt: f64) -> [f64; MAX_ROTORS] {
        let mut x = self.loops_in(q, w);
        let torque = inner_loops(&self.params, dt, &mut x);
        self.loops_out(&x, |v| v);
        self.allocate(torque)
    }

    /// [`Autopilot::update`] for [`LANES`] autopilots of the same
    /// parameters and airframe, each with its own body state: the attitude
    /// and rate loops in vector lanes, with the same bits as each alone.
    pub fn update_lanes(
        aps: [&mut Autopilot; LANES],
        t: f64,
        dt: f64,
        states: &[BodyState; LANES],
    ) -> [[f64; MAX_ROTORS]; LANES] {
        let mut cmds = [[0.0; MAX_ROTORS]; LANES];
        let mut prepared = [None; LANES];
        let mut armed = 0;
        for l in 0..LANES {
            prepared[l] = aps[l].prepare(t, &states[l]);
            armed += usize::from(prepared[l].is_some());
        }
        if armed < LANES {
            // Some are disarmed: each alone.
            for l in 0..LANES {
                if let Some((q, w)) = prepared[l] {
                    cmds[l] = aps[l].inner_alone(q, w, dt);
                }
            }
            return cmds;
        }
        debug_assert!(aps.iter().all(|a| a.params == aps[0].params));
        let one = |l: usize| {
            let (q, w) = prepared[l].expect("armed");
            aps[l].loops_in(q, w)
        };
        let xs: [Loops<f64>; LANES] = std::array::from_fn(one);
        let mut x = Loops::<Wide>::gather(&xs);
        let torque = inner_loops(&aps[0].params, dt, &mut x);
        let torques: [[f64; 3]; LANES] = std::array::from_fn(|l| torque.map(|v| v.to_array()[l]));
        let thrusts: [f64; LANES] = std::array::from_fn(|l| aps[l].thr_sp.norm());
        let allocs = aps[0].mixer.allocate_lanes(&torques, &thrusts);
        for (l, ap) in aps.into_iter().enumerate() {
            ap.loops_out(&x, |v: Wide| v.to_array()[l]);
            cmds[l] = ap.commands(&allocs[l]);
        }
        cmds
    }

    /// The tick up to the attitude loop: the mode logic and the position
    /// loop when due; the attitude (NED/FRD) and body rates (FRD, rad/s) the
    /// inner loops take, or `None` when disarmed.
    #[inline]
    fn prepare(&mut self, t: f64, state: &BodyState) -> Option<(UnitQuaternion<f64>, Vec3)> {
        if self.mode == Mode::Disarmed {
            self.reset_integrators();
            self.landed = true;
            return None;
        }
        let p = enu_to_ned(state.position);
        let v = enu_to_ned(state.velocity);
        let q = attitude_to_ned(&state.attitude);
        // FLU rates to FRD.
        let w = Vec3::new(state.rates.x, -state.rates.y, -state.rates.z);
        if t + 1e-12 >= self.next_position_loop {
            self.next_position_loop += self.position_dt;
            if self.next_position_loop <= t {
                self.next_position_loop = t + self.position_dt;
            }
            self.position_loop(t, p, v);
        }
        Some((q, w))
    }

    /// What the inner loops read of this autopilot, with the attitude `q`
    /// and rates `w` of [`Autopilot::prepare`].
    #[inline]
    fn loops_in(&self, q: UnitQuaternion<f64>, w: Vec3) -> Loops<f64> {
        let (qc, sp) = (q.quaternion(), self.q_sp.quaternion());
        let prev = self.rates_prev.unwrap_or_else(Vec3::zeros);
        Loops {
            q: [qc.w, qc.i, qc.j, qc.k],
            q_sp: [sp.w, sp.i, sp.j, sp.k],
            w: [w.x, w.y, w.z],
            rates_prev: [prev.x, prev.y, prev.z],
            has_prev: if self.rates_prev.is_some() { 1.0 } else { 0.0 },
            rates_dot: [self.rates_dot.x, self.rates_dot.y, self.rates_dot.z],
            rate_int: [self.rate_int.x, self.rate_int.y, self.rate_int.z],
            landed: if self.landed { 1.0 } else { 0.0 },
            unallocated: self.unallocated,
        }
    }

    /// Keeps the rate loop's state from `x`, each value read by `lane`.
    #[inline]
    fn loops_out<R: Real>(&mut self, x: &Loops<R>, lane: impl Fn(R) -> f64) {
        let v = |a: &[R; 3]| Vec3::new(lane(a[0]), lane(a[1]), lane(a[2]));
        self.rates_prev = Some(v(&x.rates_prev));
        self.rates_dot = v(&x.rates_dot);
        self.rate_int = v(&x.rate_int);
    }

    /// The mixer's allocation of `torque` and the motors' speed commands (rad/s).
    #[inline]
    fn allocate(&mut self, torque: [f64; 3]) -> [f64; MAX_ROTORS] {
        let alloc = self.mixer.allocate(torque, self.thr_sp.norm());
        self.commands(&alloc)
    }

    /// The motors' speed commands (rad/s) of the mixer's `alloc`.
    #[inline]
    fn commands(&mut self, alloc: &Allocation) -> [f64; MAX_ROTORS] {
        self.unallocated = alloc.unallocated;
        let (offset, scaling, max) = self.airframe_speeds;
        let mut cmd = [0.0; MAX_ROTORS];
        for i in 0..self.mixer.motors() {
            cmd[i] = (offset + scaling * alloc.motors[i]).min(max);
        }
        cmd
    }

    fn reset_integrators(&mut self) {
        self.vel_int = Vec3::zeros();
        self.rate_int = Vec3::zeros();
        self.vel_prev = None;
        self.rates_prev = None;
        self.vel_dot = Vec3::zeros();
        self.rates_dot = Vec3::zeros();
        self.thr_sp = Vec3::zeros();
    }

    /// Mode logic, position and velocity control, thrust and attitude setpoints.
    fn position_loop(&mut self, t: f64, p: Vec3, v: Vec3) {
        let pr = &self.params;
        let dt = self.position_dt;
        let mut up_limit = pr.MPC_Z_VEL_MAX_UP;
        let (pos_sp, vel_ff) = match self.mode {
            Mode::Offboard => {
                if t - self.last_setpoint > pr.COM_OF_LOSS_T {
                    // Failsafe: hold where the vehicle is now.
                    self.offboard_lost_at = Some(t);
                    self.mode = Mode::Hold;
                    self.pos_sp = p;
                    (Some(p), Vec3::zeros())
                } else {
                    (None, self.offboard_vel)
                }
            }
            Mode::Takeoff { altitude, since } => {
                let ramp = ((t - since) / pr.MPC_TKO_RAMP_T.max(1e-6)).clamp(0.0, 1.0);
                up_limit = (pr.MPC_TKO_SPEED * ramp).max(0.1 * pr.MPC_TKO_SPEED);
                if (-p.z - altitude).abs() < 0.05 {
                    self.mode = Mode::Hold;
                }
                (Some(self.pos_sp), Vec3::zeros())
            }
            Mode::Hold if self.landed => {
                // Armed on the ground: idle thrust, level, until lifted off.
                self.thr_sp = Vec3::new(0.0, 0.0, -pr.MPC_THR_MIN);
                self.q_sp = bodyz_to_attitude(-self.thr_sp, self.yaw_sp);
                return;
            }
            Mode::Hold => (Some(self.pos_sp), Vec3::zeros()),
            Mode::Disarmed => return,
        };
        // Landed until the vehicle leaves the ground.
        if self.landed && matches!(self.mode, Mode::Takeoff { .. }) {
            self.landed = false;
        }
        // Position P with velocity feed-forward, then the limits.
        let kp = Vec3::new(pr.MPC_XY_P, pr.MPC_XY_P, pr.MPC_Z_P);
        let v_pos = pos_sp.map_or(Vec3::zeros(), |s| (s - p).component_mul(&kp));
        let xy = constrain_xy(v_pos.xy(), vel_ff.xy(), pr.MPC_XY_VEL_MAX);
        let vz = (v_pos.z + vel_ff.z).clamp(-up_limit, pr.MPC_Z_VEL_MAX_DN);
        let v_sp = Vec3::new(xy.x, xy.y, vz);
        // Velocity derivative: finite difference, low-passed.
        if let Some(prev) = self.vel_prev {
            self.vel_dot = lowpass(self.vel_dot, (v - prev) / dt, pr.MPC_VELD_LP, dt);
        }
        self.vel_prev = Some(v);
        self.velocity_control(v_sp, v, dt);
        self.q_sp = bodyz_to_attitude(-self.thr_sp, self.yaw_sp);
    }

    fn velocity_control(&mut self, v_sp: Vec3, v: Vec3, dt: f64) {
        let pr = &self.params;
        let g = GRAVITY;
        let kp = Vec3::new(pr.MPC_XY_VEL_P_ACC, pr.MPC_XY_VEL_P_ACC, pr.MPC_Z_VEL_P_ACC);
        let ki = Vec3::new(pr.MPC_XY_VEL_I_ACC, pr.MPC_XY_VEL_I_ACC, pr.MPC_Z_VEL_I_ACC);
        let kd = Vec3::new(pr.MPC_XY_VEL_D_ACC, pr.MPC_XY_VEL_D_ACC, pr.MPC_Z_VEL_D_ACC);
        self.vel_int.z = self.vel_int.z.clamp(-g, g);
        let mut e = v_sp - v;
        let a_sp = e.component_mul(&kp) + self.vel_int - self.vel_dot.component_mul(&kd);
        // Acceleration to thrust (tilt decoupled from vertical acceleration).
        let hover = pr.MPC_THR_HOVER;
        let thr_min = pr.MPC_THR_MIN.max(1e-3);
        let thr_max = pr.MPC_THR_MAX;
        let mut body_z = Vec3::new(-a_sp.x, -a_sp.y, g).normalize();
        limit_tilt(&mut body_z, pr.MPC_TILTMAX_AIR.to_radians());
        let thrust_ned_z = a_sp.z * (hover / g) - hover;
        let collective = (thrust_ned_z / body_z.z).min(-thr_min);
        let mut thr = body_z * collective;
        // Vertical anti-windup at the thrust limits.
        if (thr.z >= -thr_min && e.z >= 0.0) || (thr.z <= -thr_max && e.z <= 0.0) {
            e.z = 0.0;
        }
        // Vertical priority, keeping a horizontal margin.
        let txy = thr.xy().norm();
        let txy_alloc = txy.min(pr.MPC_THR_XY_MARG);
        thr.z = thr
            .z
            .max(-(thr_max * thr_max - txy_alloc * txy_alloc).max(0.0).sqrt());
        let txy_max = (thr_max * thr_max - thr.z * thr.z).max(0.0).sqrt();
        if txy > txy_max && txy > 0.0 {
            let s = txy_max / txy;
            thr.x *= s;
            thr.y *= s;
        }
        // Horizontal tracking anti-windup.
        let a_prod = thr.xy() * (g / hover);
        let a_xy = a_sp.xy();
        let a_lim = if a_xy.norm_squared() > a_prod.norm_squared() {
            a_prod
        } else {
            a_xy
        };
        let arw = 2.0 / pr.MPC_XY_VEL_P_ACC;
        e.x -= arw * (a_xy.x - a_lim.x);
        e.y -= arw * (a_xy.y - a_lim.y);
        if !self.landed {
            self.vel_int += e.component_mul(&ki) * dt;
        }
        self.thr_sp = thr;
    }

    /// The attitude setpoint (NED/FRD).
    pub fn attitude_setpoint(&self) -> UnitQuaternion<f64> {
        self.q_sp
    }

    /// The position setpoint of hold and take-off (ENU, m).
    pub fn position_setpoint(&self) -> Vec3 {
        ned_to_enu(self.pos_sp)
    }
}

/// PX4's ControlMath::constrainXY: `v0 + v1` limited to `max`, giving
/// priority to `v0` (the position correction) over `v1` (the feed-forward).
fn constrain_xy(v0: nalgebra::Vector2<f64>, v1: nalgebra::Vector2<f64>, max: f64) -> nalgebra::Vector2<f64> {
    let sum = v0 + v1;
    if sum.norm() <= max {
        return sum;
    }
    if v0.norm() >= max {
        return v0 / v0.norm() * max;
    }
    if v1.norm() < 1e-9 {
        return v0;
    }
    let u1 = v1 / v1.norm();
    let m = u1.dot(&v0);
    let c = v0.norm_squared() - max * max;
    let s = -m + (m * m - c).max(0.0).sqrt();
    v0 + u1 * s
}

/// Tilts `body_z` (unit, NED) back to at most `max` (rad) from vertical.
fn limit_tilt(body_z: &mut Vec3, max: f64) {
    let world = Vec3::z();
    let dot = body_z.dot(&world).clamp(-1.0, 1.0);
    let angle = dot.acos().min(max);
    let mut r = *body_z - world * dot;
    if r.norm_squared() < 1e-12 {
        r = Vec3::x();
    }
    *body_z = world * angle.cos() + r.normalize() * angle.sin();
}

/// PX4's bodyzToAttitude: the attitude (NED/FRD) whose body z axis is
/// `body_z` (normalised here) and whose heading is `yaw` (rad, NED).
fn bodyz_to_attitude(body_z: Vec3, yaw: f64) -> UnitQuaternion<f64> {
    let z = if body_z.norm_squared() < 1e-12 {
        Vec3::z()
    } else {
        body_z.normalize()
    };
    let y_c = Vec3::new(-yaw.sin(), yaw.cos(), 0.0);
    let mut x = y_c.cross(&z);
    if z.z < 0.0 {
        x = -x;
    }
    if z.z.abs() < 1e-6 {
        x = Vec3::z();
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m))
}

/// What the attitude and rate loops read and keep, for one vehicle or one
/// per lane: the attitude, its setpoint (NED/FRD quaternions w, x, y, z),
/// the body rates (FRD, rad/s), the rate loop's previous rates, whether it
/// has them (1 or 0), its filtered rate derivative and integral, whether
/// the vehicle is landed (1 or 0) and the torque the mixer left unallocated.
#[derive(Clone, Copy, Debug)]
struct Loops<R> {
    q: [R; 4],
    q_sp: [R; 4],
    w: [R; 3],
    rates_prev: [R; 3],
    has_prev: R,
    rates_dot: [R; 3],
    rate_int: [R; 3],
    landed: R,
    unallocated: [R; 3],
}

impl Loops<Wide> {
    /// One vehicle per lane.
    #[inline(always)]
    fn gather(xs: &[Loops<f64>; LANES]) -> Self {
        use crate::lanes::gather as g;
        fn each<const K: usize>(xs: &[Loops<f64>; LANES], f: impl Fn(&Loops<f64>) -> [f64; K]) -> [Wide; K] {
            let v: [[f64; K]; LANES] = std::array::from_fn(|l| f(&xs[l]));
            std::array::from_fn(|i| g(|l| v[l][i]))
        }
        Loops {
            q: each(xs, |x| x.q),
            q_sp: each(xs, |x| x.q_sp),
            w: each(xs, |x| x.w),
            rates_prev: each(xs, |x| x.rates_prev),
            has_prev: g(|l| xs[l].has_prev),
            rates_dot: each(xs, |x| x.rates_dot),
            rate_int: each(xs, |x| x.rate_int),
            landed: g(|l| xs[l].landed),
            unallocated: each(xs, |x| x.unallocated),
        }
    }
}

/// The Hamilton product `a ⊗ b` of quaternions (w, x, y, z).
#[inline(always)]
fn qmul<R: Real>(a: [R; 4], b: [R; 4]) -> [R; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The conjugate (the inverse of a unit quaternion).
#[inline(always)]
fn conj<R: Real>(a: [R; 4]) -> [R; 4] {
    [a[0], -a[1], -a[2], -a[3]]
}

/// `a` with a non-negative real part (the same rotation).
#[inline(always)]
fn canon<R: Real>(a: [R; 4]) -> [R; 4] {
    let neg = R::lt(a[0], R::splat(0.0));
    a.map(|c| R::select(neg, -c, c))
}

/// The yaw left between the reduced and the full attitude setpoint, `m`
/// (a turn (cos φ, 0, 0, sin φ) about z with cos φ ≥ 0), scaled by the yaw
/// weight `w`: PX4's `(cos(w acos(m_w)), 0, 0, sin(w asin(m_z)))`
/// normalised, with `φ = atan2(m_z, m_w)` standing for both angles (they
/// are equal for a turn about z), one sine and one cosine.
#[inline(always)]
fn weighted_yaw<R: Real>(m: [R; 4], w: f64) -> [R; 4] {
    let (sin_y, cos_y) = (R::splat(w) * m[3].atan2(m[0])).sin_cos();
    let n = (cos_y * cos_y + sin_y * sin_y).sqrt();
    let zero = R::splat(0.0);
    [cos_y / n, zero, zero, sin_y / n]
}

/// The body z axis of the unit quaternion `q` in the reference frame.
#[inline(always)]
fn z_axis<R: Real>(q: [R; 4]) -> [R; 3] {
    let two = R::splat(2.0);
    let [w, x, y, z] = q;
    [
        two * (x * z + w * y),
        two * (y * z - w * x),
        R::splat(1.0) - two * (x * x + y * y),
    ]
}

/// The loops PX4 runs on every attitude estimate, for one vehicle or one
/// per lane: the attitude P loop (mc_att_control) and the body-rate PID
/// (mc_rate_control). Returns the normalised torque (FRD) and keeps the
/// rate loop's state in `x`.
///
/// **Attitude.** The reduced setpoint turns the body z axis `e_z` onto the
/// setpoint's `e_zd` along the shortest arc, `(1 + e_z·e_zd, e_z × e_zd)`
/// normalised, as PX4 builds it (no trigonometry; the full setpoint where
/// the arc is undefined, for opposite axes). The yaw left between the
/// reduced and the full setpoint, a turn `m = (cos φ, 0, 0, sin φ)` about z
/// with `cos φ ≥ 0`, is scaled by the yaw weight `w` (MC_YAW_WEIGHT): PX4
/// writes it `(cos(w acos(m_w)), 0, 0, sin(w asin(m_z)))` normalised, the
/// same turn as `(cos wφ, 0, 0, sin wφ)` with `φ = atan2(m_z, m_w)`, which
/// takes one atan2 and one sine and cosine. The rate setpoint is
/// `2 (q_e,x, q_e,y, q_e,z) ⊙ (MC_ROLL_P, MC_PITCH_P, MC_YAW_P / w)` with
/// `q_e = q⁻¹ q_d` of non-negative real part, limited to MC_*RATE_MAX.
///
/// **Rates.** `τ = K_P e + ∫ − K_D ω̇_f` with `e` the rate error, `ω̇_f`
/// the rate derivative low-passed at IMU_DGYRO_CUTOFF, the integral
/// (MC_*RR_INT_LIM) frozen on the ground and, per axis, against the sign
/// the mixer could not give, and scaled by `max(1 − (e / 400°/s)², 0)`, as
/// PX4 does.
#[inline(always)]
fn inner_loops<R: Real>(pr: &Px4Params, dt: f64, x: &mut Loops<R>) -> [R; 3] {
    let s = R::splat;
    // Constants, in f64 whatever R.
    let yw = pr.MC_YAW_WEIGHT.clamp(0.0, 1.0);
    let mut k = [pr.MC_ROLL_P, pr.MC_PITCH_P, pr.MC_YAW_P];
    if yw > 1e-4 {
        k[2] /= yw;
    }
    let max = [pr.MC_ROLLRATE_MAX, pr.MC_PITCHRATE_MAX, pr.MC_YAWRATE_MAX].map(f64::to_radians);
    let kp = [
        pr.MC_ROLLRATE_P * pr.MC_ROLLRATE_K,
        pr.MC_PITCHRATE_P * pr.MC_PITCHRATE_K,
        pr.MC_YAWRATE_P * pr.MC_YAWRATE_K,
    ];
    let ki = [
        pr.MC_ROLLRATE_I * pr.MC_ROLLRATE_K,
        pr.MC_PITCHRATE_I * pr.MC_PITCHRATE_K,
        pr.MC_YAWRATE_I * pr.MC_YAWRATE_K,
    ];
    let kd = [
        pr.MC_ROLLRATE_D * pr.MC_ROLLRATE_K,
        pr.MC_PITCHRATE_D * pr.MC_PITCHRATE_K,
        pr.MC_YAWRATE_D * pr.MC_YAWRATE_K,
    ];
    let lim = [pr.MC_RR_INT_LIM, pr.MC_PR_INT_LIM, pr.MC_YR_INT_LIM];
    let alpha = lowpass_gain(pr.IMU_DGYRO_CUTOFF, dt);
    let big = 400f64.to_radians();

    // Attitude.
    let (q, qd) = (x.q, x.q_sp);
    let (e_z, e_zd) = (z_axis(q), z_axis(qd));
    let cr = [
        e_z[1] * e_zd[2] - e_z[2] * e_zd[1],
        e_z[2] * e_zd[0] - e_z[0] * e_zd[2],
        e_z[0] * e_zd[1] - e_z[1] * e_zd[0],
    ];
    let arc = [
        s(1.0) + (e_z[0] * e_zd[0] + e_z[1] * e_zd[1] + e_z[2] * e_zd[2]),
        cr[0],
        cr[1],
        cr[2],
    ];
    let norm = (arc[0] * arc[0] + arc[1] * arc[1] + arc[2] * arc[2] + arc[3] * arc[3]).sqrt();
    let r = arc.map(|c| c / norm);
    let edge = s(1.0 - 1e-5);
    let ok = R::gt(norm, s(1e-9)) & R::le(r[1].abs(), edge) & R::le(r[2].abs(), edge);
    let rq = qmul(r, q);
    let qd_red: [R; 4] = std::array::from_fn(|i| R::select(ok, rq[i], qd[i]));
    let m = canon(qmul(conj(qd_red), qd));
    let qd = qmul(qd_red, weighted_yaw(m, yw));
    let zero = s(0.0);
    let qe = canon(qmul(conj(q), qd));
    let rate_sp: [R; 3] = std::array::from_fn(|i| {
        let v = qe[i + 1] * s(2.0) * s(k[i]);
        v.max(s(-max[i])).min(s(max[i]))
    });

    // Rates.
    let has_prev = R::gt(x.has_prev, s(0.5));
    for i in 0..3 {
        let diff = (x.w[i] - x.rates_prev[i]) / s(dt);
        // lowpass(), lane by lane.
        let filtered = x.rates_dot[i] + (diff - x.rates_dot[i]) * s(alpha);
        x.rates_dot[i] = R::select(has_prev, filtered, x.rates_dot[i]);
    }
    x.rates_prev = x.w;
    x.has_prev = s(1.0);
    let flying = !R::gt(x.landed, s(0.5));
    let mut torque = [zero; 3];
    for i in 0..3 {
        let e = rate_sp[i] - x.w[i];
        torque[i] = e * s(kp[i]) + x.rate_int[i] - x.rates_dot[i] * s(kd[i]);
        let un = x.unallocated[i];
        let ei = R::select(
            R::gt(un, s(1e-6)),
            e.min(zero),
            R::select(R::lt(un, s(-1e-6)), e.max(zero), e),
        );
        let t = ei / s(big);
        let f = (s(1.0) - t * t).max(zero);
        let next = x.rate_int[i] + f * s(ki[i]) * ei * s(dt);
        let kept = next.max(s(-lim[i])).min(s(lim[i]));
        x.rate_int[i] = R::select(flying & next.finite(), kept, x.rate_int[i]);
    }
    torque
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Quaternion;

    #[test]
    fn the_weighted_yaw_is_px4s_acos_and_asin_formula() {
        for i in 0..=400 {
            // Half-angles across [−π/2, π/2], the ends included.
            let phi = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 400.0;
            let c = *UnitQuaternion::from_axis_angle(&Vec3::z_axis(), 2.0 * phi).quaternion();
            let m = canon([c.w, c.i, c.j, c.k]);
            let m = Quaternion::new(m[0], m[1], m[2], m[3]);
            for w in [0.0, 0.4, 1.0] {
                let px4 = UnitQuaternion::new_normalize(Quaternion::new(
                    (w * m.w.clamp(-1.0, 1.0).acos()).cos(),
                    0.0,
                    0.0,
                    (w * m.k.clamp(-1.0, 1.0).asin()).sin(),
                ));
                let y = weighted_yaw([m.w, m.i, m.j, m.k], w);
                let ours = UnitQuaternion::new_unchecked(Quaternion::new(y[0], y[1], y[2], y[3]));
                assert!(
                    ours.angle_to(&px4) < 1e-7,
                    "phi {phi}, w {w}: {ours} against {px4}"
                );
            }
        }
    }

    #[test]
    fn tilt_is_limited_and_kept_when_within_the_limit() {
        let mut z = Vec3::new(1.0, 0.0, 1.0).normalize();
        limit_tilt(&mut z, 30f64.to_radians());
        assert!((z.z.acos() - 30f64.to_radians()).abs() < 1e-12);
        assert!(z.x > 0.0 && z.y.abs() < 1e-12);
        let mut small = Vec3::new(0.1, 0.0, 1.0).normalize();
        let before = small;
        limit_tilt(&mut small, 30f64.to_radians());
        assert!((small - before).norm() < 1e-12);
    }

    #[test]
    fn level_thrust_gives_the_heading_as_the_only_rotation() {
        let q = bodyz_to_attitude(Vec3::z(), 0.7);
        assert!((q * Vec3::z() - Vec3::z()).norm() < 1e-12);
        let x = q * Vec3::x();
        assert!((x.y.atan2(x.x) - 0.7).abs() < 1e-12);
    }

    #[test]
    fn constrained_velocity_keeps_the_position_correction_first() {
        use nalgebra::Vector2;
        let v = constrain_xy(Vector2::new(3.0, 0.0), Vector2::new(0.0, 10.0), 5.0);
        assert!((v.norm() - 5.0).abs() < 1e-12);
        assert!((v.x - 3.0).abs() < 1e-12 && v.y > 0.0);
        let v = constrain_xy(Vector2::new(1.0, 1.0), Vector2::new(1.0, 0.0), 5.0);
        assert_eq!(v, Vector2::new(2.0, 1.0));
    }

    #[test]
    fn parameters_are_set_by_px4_name_and_unknown_names_refused() {
        let mut p = Px4Params::default();
        p.set("MPC_XY_VEL_P_ACC", 2.5).unwrap();
        assert_eq!(p.MPC_XY_VEL_P_ACC, 2.5);
        assert_eq!(p.get("MPC_XY_VEL_P_ACC"), Some(2.5));
        assert!(matches!(p.set("MPC_NOPE", 1.0), Err(ParamError::Unknown(_))));
        p.MPC_TILTMAX_AIR = 95.0;
        assert!(p.validate().is_err());
        assert!(Px4Params::default().validate().is_ok());
        let t = Px4Params::for_airframe(&Airframe::typhoon_h480());
        assert_eq!(t.MPC_XY_VEL_I_ACC, 4.0);
        assert!((t.MPC_THR_HOVER - 0.41).abs() < 0.01, "{}", t.MPC_THR_HOVER);
    }
}
