//! `cordon world`: the scenario's vehicles (the multirotor model and its
//! PX4-like autopilot) simulated in real time or `--speed` times faster,
//! each with a MAVLink face on UDP as PX4 SITL has one (docs/mavlink.md).
//!
//! Vehicle `i` (0-based) is MAVLink system `1 + i`, component 1 (the
//! autopilot). It sends from 127.0.0.1:(vehicle base + i) to
//! 127.0.0.1:(client base + i): PX4 SITL's 14580 + i and 14540 + i by
//! default, so a client listening on 14540 + i (`udpin:0.0.0.0:14540`)
//! hears it and its replies come back to 14580 + i.
//!
//! The loop, with `h = 1 / physics_rate` and `t` the simulation time:
//!
//! ```text
//! every tick:  wait until wall time × speed ≥ t (no wait at all if behind)
//!              each vehicle: handle the messages received, send telemetry
//!              that is due, step body and autopilot by h in the wind
//! ```
//!
//! Telemetry, by simulation time: HEARTBEAT and SYS_STATUS at 1 Hz (and a
//! HEARTBEAT at least once a second of wall time), EXTENDED_SYS_STATE at
//! 5 Hz, HOME_POSITION at 0.5 Hz, LOCAL_POSITION_NED and
//! ATTITUDE_QUATERNION at 50 Hz. Every `time_boot_ms` is simulation time.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::Receiver;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use cordon_core::target::TargetMotion;
use cordon_vehicle::autopilot::{Mode, ModeError};
use cordon_vehicle::body::BodyState;
use cordon_vehicle::frames::{attitude_to_ned, enu_to_ned, ned_to_enu, Vec3};
#[cfg(feature = "zenoh")]
use cordon_vehicle::sensors::Pose;
use cordon_vehicle::vehicle::Vehicle;
use cordon_vehicle::world::Wind;
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavResult, MavState,
    MavSysStatusSensor, MavType, MavVtolState, ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA,
    EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA, SYS_STATUS_DATA, TIMESYNC_DATA,
};
use mavlink::{Connectable, MavConnection, MavHeader, UdpConfig, UdpMode};
use serde_json::json;

use crate::app::{self, AppError};
#[cfg(feature = "zenoh")]
use crate::bus;
use crate::bus::Keys;
use crate::faults::{DelayLine, Faults};
use crate::interrupt;
use crate::px4::{self, Px4Mode, Received, FORCE_DISARM};
use crate::scenario::Overrides;
use crate::staging::{check_out_dir, Staging};

/// Where PX4 SITL's instance `i` sends: 14540 + i.
pub const CLIENT_PORT_BASE: u16 = 14540;
/// Where PX4 SITL's instance `i` listens: 14580 + i.
pub const VEHICLE_PORT_BASE: u16 = 14580;
/// MAVLink component id of the autopilot (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT: u8 = 1;
/// Take-off altitude above the vehicle when NAV_TAKEOFF gives none and
/// for AUTO.TAKEOFF (m; PX4's MIS_TAKEOFF_ALT).
pub const MIS_TAKEOFF_ALT: f64 = 2.5;
/// The file `cordon world --out` writes.
pub const WORLD_FILE: &str = "world.json";

/// `cordon world`'s arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct WorldArgs {
    /// Scenario file or preset name (with a [vehicle] section).
    pub scenario: String,
    /// Simulated seconds per wall-clock second (default 1: real time).
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = crate::positive_number, allow_negative_numbers = true)]
    pub speed: f64,
    /// Vehicle i sends to 127.0.0.1:(PORT + i).
    #[arg(long, value_name = "PORT", default_value_t = CLIENT_PORT_BASE)]
    pub client_port_base: u16,
    /// Vehicle i listens on 127.0.0.1:(PORT + i).
    #[arg(long, value_name = "PORT", default_value_t = VEHICLE_PORT_BASE)]
    pub vehicle_port_base: u16,
    /// Simulated seconds to run (default: until interrupted).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Write world.json (the final state of every vehicle) into DIR at the end.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Publish the sensors, the target and the ground truth on Zenoh,
    /// listening on this endpoint as a router (e.g. tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh: Option<String>,
    /// The bus's key prefix.
    #[arg(long, value_name = "PREFIX", default_value = crate::bus::DEFAULT_PREFIX)]
    pub bus_prefix: String,
    /// Simulated faults on every MAVLink message the vehicles receive:
    /// the probability that one is lost.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub loss: f64,
    /// Simulated delay on every MAVLink message the vehicles receive (ms),
    /// plus up to half as much again at random, which reorders them.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub delay: f64,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// What the autopilot reports in HEARTBEAT for a mode. A disarmed vehicle
/// reports POSCTL, PX4's mode at start-up.
pub fn px4_mode(mode: Mode) -> Px4Mode {
    match mode {
        Mode::Disarmed => Px4Mode::POSCTL,
        Mode::Takeoff { .. } => Px4Mode::TAKEOFF,
        Mode::Hold => Px4Mode::HOLD,
        Mode::Offboard => Px4Mode::OFFBOARD,
    }
}

/// cordon's name of an autopilot mode, as `world.json` lists them.
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Disarmed => "disarmed",
        Mode::Takeoff { .. } => "takeoff",
        Mode::Hold => "hold",
        Mode::Offboard => "offboard",
    }
}

/// LOCAL_POSITION_NED of a body state at `t` (s, simulation time): the
/// ENU position and velocity converted to NED by [`enu_to_ned`].
pub fn local_position_ned(t: f64, state: &BodyState) -> LOCAL_POSITION_NED_DATA {
    let p = enu_to_ned(state.position);
    let v = enu_to_ned(state.velocity);
    LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(t),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    }
}

/// ATTITUDE_QUATERNION of a body state at `t` (s): the FLU-to-ENU attitude
/// as PX4's FRD-to-NED one, rates in FRD (rad/s).
pub fn attitude_quaternion(t: f64, state: &BodyState) -> ATTITUDE_QUATERNION_DATA {
    let q = attitude_to_ned(&state.attitude);
    let c = q.quaternion();
    ATTITUDE_QUATERNION_DATA {
        time_boot_ms: time_boot_ms(t),
        q1: c.w as f32,
        q2: c.i as f32,
        q3: c.j as f32,
        q4: c.k as f32,
        rollspeed: state.rates.x as f32,
        pitchspeed: -state.rates.y as f32,
        yawspeed: -state.rates.z as f32,
    }
}

/// Milliseconds since boot for `t` (s).
pub fn time_boot_ms(t: f64) -> u32 {
    (t.max(0.0) * 1000.0) as u32
}

/// The velocity (ENU, m/s) a SET_POSITION_TARGET_LOCAL_NED asks for, or
/// why it is not taken: only velocity setpoints in MAV_FRAME_LOCAL_NED are.
pub fn setpoint_velocity(sp: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Result<Vec3, &'static str> {
    if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED {
        return Err("only MAV_FRAME_LOCAL_NED setpoints are taken");
    }
    if !px4::is_velocity_setpoint(sp.type_mask) {
        return Err("only velocity setpoints (position ignored, velocity used) are taken");
    }
    let v = Vec3::new(sp.vx as f64, sp.vy as f64, sp.vz as f64);
    if !v.iter().all(|c| c.is_finite()) {
        return Err("the velocity is not finite");
    }
    Ok(ned_to_enu(v))
}

/// One vehicle and its MAVLink face.
struct Face {
    index: usize,
    sysid: u8,
    vehicle: Vehicle,
    conn: Arc<mavlink::Connection<MavMessage>>,
    rx: Receiver<Received>,
    /// What the link's simulated faults hold back.
    line: DelayLine<Received>,
    mav_type: MavType,
    home: Vec3,
    ground: f64,
    last_mode: &'static str,
    modes_seen: Vec<&'static str>,
    next_heartbeat: f64,
    wall_heartbeat: Instant,
    next_status: f64,
    next_extended: f64,
    next_home: f64,
    next_position: f64,
    setpoints: u64,
    first_setpoint: Option<f64>,
    /// Wall time from a setpoint's arrival to the autopilot taking it (s): sum, largest.
    latency: (f64, f64),
    /// The world's time at taking a setpoint less the time it carries
    /// (`time_boot_ms`, the sender's clock), over setpoints that carry one
    /// (s of the world's clock): sum, largest, count.
    age: (f64, f64, u64),
    warned: Vec<&'static str>,
    quiet: bool,
}

impl Face {
    fn send(&self, message: &MavMessage) {
        let header = MavHeader {
            system_id: self.sysid,
            component_id: AUTOPILOT_COMPONENT,
            sequence: 0,
        };
        // Nobody listening yet is not an error for a UDP face.
        let _ = self.conn.send(&header, message);
    }

    fn on_ground(&self) -> bool {
        let s = &self.vehicle.state;
        s.position.z - self.ground < 0.1 && s.velocity.norm() < 0.3
    }

    fn landed_state(&self) -> MavLandedState {
        match self.vehicle.autopilot.mode() {
            Mode::Takeoff { .. } => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
            _ if self.vehicle.autopilot.landed() || self.on_ground() => {
                MavLandedState::MAV_LANDED_STATE_ON_GROUND
            }
            _ => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        }
    }

    fn heartbeat(&self) -> MavMessage {
        let ap = &self.vehicle.autopilot;
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if ap.armed() {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: px4_mode(ap.mode()).custom_mode(),
            mavtype: self.mav_type,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode,
            system_status: if ap.armed() {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn sys_status(&self) -> MavMessage {
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: sensors,
            load: 100,
            voltage_battery: 16_000,
            current_battery: -1,
            battery_remaining: 100,
            ..Default::default()
        })
    }

    fn extended_sys_state(&self) -> MavMessage {
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: self.landed_state(),
        })
    }

    /// HOME_POSITION: the start point, at latitude and longitude 0 with
    /// ENU z = 0 as 0 m above mean sea level.
    fn home_position(&self) -> MavMessage {
        let p = enu_to_ned(self.home);
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: 0,
            longitude: 0,
            altitude: (self.home.z * 1000.0) as i32,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
        })
    }

    fn telemetry(&mut self, t: f64) {
        let wall_due = self.wall_heartbeat.elapsed() >= Duration::from_secs(1);
        if t >= self.next_heartbeat || wall_due {
            self.send(&self.heartbeat());
            self.next_heartbeat = t + 1.0;
            self.wall_heartbeat = Instant::now();
        }
        if t >= self.next_status {
            self.send(&self.sys_status());
            self.next_status = t + 1.0;
        }
        if t >= self.next_extended {
            self.send(&self.extended_sys_state());
            self.next_extended = t + 0.2;
        }
        if t >= self.next_home {
            self.send(&self.home_position());
            self.next_home = t + 2.0;
        }
        if t >= self.next_position {
            let s = self.vehicle.state;
            self.send(&MavMessage::LOCAL_POSITION_NED(local_position_ned(t, &s)));
            self.send(&MavMessage::ATTITUDE_QUATERNION(attitude_quaternion(t, &s)));
            self.next_position = t + 0.02;
        }
    }

    fn warn_once(&mut self, what: &'static str) {
        if !self.warned.contains(&what) {
            self.warned.push(what);
            eprintln!("vehicle {}: ignored: {what}", self.index);
        }
    }

    fn for_us(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.sysid
    }

    fn handle(&mut self, t: f64, r: Received) {
        match r.message {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) if self.for_us(sp.target_system) => {
                match setpoint_velocity(&sp) {
                    Ok(v) => {
                        self.vehicle.autopilot.set_velocity(t, v);
                        self.setpoints += 1;
                        self.first_setpoint.get_or_insert(t);
                        let waited = r.at.elapsed().as_secs_f64();
                        self.latency.0 += waited;
                        self.latency.1 = self.latency.1.max(waited);
                        if sp.time_boot_ms > 0 {
                            let age = t - sp.time_boot_ms as f64 / 1000.0;
                            self.age = (self.age.0 + age, self.age.1.max(age), self.age.2 + 1);
                        }
                    }
                    Err(why) => self.warn_once(why),
                }
            }
            // PX4's answer to a time-sync request: its clock (ns, here
            // simulation time) and the request's own stamp.
            MavMessage::TIMESYNC(ts) if ts.tc1 == 0 => {
                self.send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: (t * 1e9).round() as i64,
                    ts1: ts.ts1,
                }));
            }
            MavMessage::COMMAND_LONG(c) if self.for_us(c.target_system) => {
                let result = self.command(t, &c);
                self.send(&MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                }));
            }
            _ => {}
        }
    }

    fn command(&mut self, t: f64, c: &COMMAND_LONG_DATA) -> MavResult {
        let state = self.vehicle.state;
        let on_ground = self.vehicle.autopilot.landed() || self.on_ground();
        let ap = &mut self.vehicle.autopilot;
        match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if c.param1 == 1.0 {
                    ap.arm(&state);
                    MavResult::MAV_RESULT_ACCEPTED
                } else if c.param1 == 0.0 {
                    if !ap.armed() || on_ground || c.param2 == FORCE_DISARM {
                        ap.disarm();
                        MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        // PX4 disarms in the air only when forced.
                        MavResult::MAV_RESULT_DENIED
                    }
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32;
                if !c.param1.is_finite() || (c.param1 as u32) & custom == 0 {
                    return MavResult::MAV_RESULT_DENIED;
                }
                let want = Px4Mode {
                    main: c.param2 as u8,
                    sub: c.param3 as u8,
                };
                let refused = |e: ModeError| match e {
                    ModeError::NoSetpoints | ModeError::Disarmed => {
                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                    }
                };
                match (want.main, want.sub) {
                    (px4::MAIN_OFFBOARD, _) => ap
                        .start_offboard(t)
                        .map_or_else(refused, |()| MavResult::MAV_RESULT_ACCEPTED),
                    (px4::MAIN_AUTO, px4::SUB_LOITER) => {
                        if ap.mode() == Mode::Hold {
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            ap.hold(&state)
                                .map_or_else(refused, |()| MavResult::MAV_RESULT_ACCEPTED)
                        }
                    }
                    (px4::MAIN_AUTO, px4::SUB_TAKEOFF) if ap.armed() => {
                        ap.takeoff(t, &state, state.position.z + MIS_TAKEOFF_ALT);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    (px4::MAIN_AUTO, px4::SUB_TAKEOFF) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                    // No manual control here: POSCTL is only where a disarmed vehicle is.
                    (px4::MAIN_POSCTL, _) if !ap.armed() => MavResult::MAV_RESULT_ACCEPTED,
                    _ => MavResult::MAV_RESULT_DENIED,
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                if !ap.armed() {
                    return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                // param7: altitude above mean sea level, which is ENU z here.
                let altitude = if c.param7.is_finite() {
                    c.param7 as f64
                } else {
                    state.position.z + MIS_TAKEOFF_ALT
                };
                if altitude <= state.position.z {
                    return MavResult::MAV_RESULT_DENIED;
                }
                ap.takeoff(t, &state, altitude);
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let m = match c.param1 as u32 {
                    0 => self.heartbeat(),
                    1 => self.sys_status(),
                    32 => MavMessage::LOCAL_POSITION_NED(local_position_ned(t, &state)),
                    31 => MavMessage::ATTITUDE_QUATERNION(attitude_quaternion(t, &state)),
                    242 => self.home_position(),
                    245 => self.extended_sys_state(),
                    _ => return MavResult::MAV_RESULT_DENIED,
                };
                self.send(&m);
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn note_mode(&mut self, t: f64) {
        let name = mode_name(self.vehicle.autopilot.mode());
        if name != self.last_mode {
            self.last_mode = name;
            if !self.modes_seen.contains(&name) {
                self.modes_seen.push(name);
            }
            if !self.quiet {
                let why = match (name, self.vehicle.autopilot.offboard_lost_at()) {
                    ("hold", Some(lost)) if (lost - t).abs() < 0.1 => " (offboard setpoints lost)",
                    _ => "",
                };
                eprintln!("vehicle {}: {name} at t = {t:.3} s{why}", self.index);
            }
        }
    }

    fn report(&self, t: f64, id: &str) -> serde_json::Value {
        let s = &self.vehicle.state;
        let ap = &self.vehicle.autopilot;
        let num = |x: f64| if x.is_finite() { json!(x) } else { json!(null) };
        let rate = match self.first_setpoint {
            Some(t0) if ap.last_setpoint_at() > t0 => {
                json!((self.setpoints.saturating_sub(1)) as f64 / (ap.last_setpoint_at() - t0))
            }
            _ => json!(null),
        };
        json!({
            "id": id,
            "system_id": self.sysid,
            "position": [s.position.x, s.position.y, s.position.z],
            "velocity": [s.velocity.x, s.velocity.y, s.velocity.z],
            "mode": mode_name(ap.mode()),
            "px4_mode": px4_mode(ap.mode()).name(),
            "armed": ap.armed(),
            "modes_seen": self.modes_seen,
            "setpoints": self.setpoints,
            "setpoint_rate": rate,
            "setpoint_latency_ms": {
                "mean": if self.setpoints > 0 { json!(1e3 * self.latency.0 / self.setpoints as f64) } else { json!(null) },
                "max": 1e3 * self.latency.1,
            },
            "setpoint_age_ms": {
                "mean": if self.age.2 > 0 { json!(1e3 * self.age.0 / self.age.2 as f64) } else { json!(null) },
                "max": if self.age.2 > 0 { json!(1e3 * self.age.1) } else { json!(null) },
            },
            "last_setpoint_at": num(ap.last_setpoint_at()),
            "offboard_lost_at": ap.offboard_lost_at(),
            "t": t,
        })
    }
}

#[cfg(feature = "zenoh")]
fn open_bus(
    args: &WorldArgs,
    keys: Keys,
    ids: &[String],
    cfg: &cordon_vehicle::world::WorldConfig,
) -> Result<Option<crate::world_bus::WorldBus>, AppError> {
    match &args.zenoh {
        Some(e) => {
            let bus = crate::zbus::Bus::open(&crate::zbus::Role::Listen(e.clone()))?;
            if !args.quiet {
                crate::outln!("bus: Zenoh router on {e}, keys under {}/", keys.prefix())?;
            }
            Ok(Some(crate::world_bus::WorldBus::new(bus, keys, ids, cfg)?))
        }
        None => Ok(None),
    }
}

/// Without the `zenoh` feature there is no bus to open.
#[cfg(not(feature = "zenoh"))]
fn open_bus(
    args: &WorldArgs,
    _keys: Keys,
    _ids: &[String],
    _cfg: &cordon_vehicle::world::WorldConfig,
) -> Result<Option<std::convert::Infallible>, AppError> {
    match &args.zenoh {
        Some(_) => Err(AppError::Input(NO_ZENOH.to_string())),
        None => Ok(None),
    }
}

/// What a build without the bus says to `--zenoh`.
pub const NO_ZENOH: &str =
    "--zenoh: this cordon was built without the Zenoh bus; build it with `--features cordon-cli/zenoh`";

/// `cordon world`.
pub fn world(args: &WorldArgs) -> Result<(), AppError> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(AppError::Input(format!(
            "--speed {}: must be a positive number",
            args.speed
        )));
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(AppError::Input(format!(
                "--duration {d}: must be a positive number of seconds"
            )));
        }
    }
    let sc = app::load(&args.scenario, &Overrides::default())?;
    let setup = sc.vehicle.as_ref().ok_or_else(|| {
        AppError::Input(format!(
            "{}: has no [vehicle] section; `cordon world` simulates vehicles (docs/scenario-v2.md)",
            args.scenario
        ))
    })?;
    let n = setup.initial.len();
    for (what, base) in [
        ("--client-port-base", args.client_port_base),
        ("--vehicle-port-base", args.vehicle_port_base),
    ] {
        if base as usize + n > 65536 || base == 0 {
            return Err(AppError::Input(format!(
                "{what} {base}: the {n} vehicles need ports {base} to {} in 1..=65535",
                base as usize + n - 1
            )));
        }
    }
    if let Some(dir) = &args.out {
        check_out_dir(dir, &[WORLD_FILE]).map_err(AppError::Input)?;
    }
    let faults = Faults::new(args.loss, args.delay).map_err(AppError::Input)?;
    let keys = Keys::new(&args.bus_prefix).map_err(|e| AppError::Input(format!("--bus-prefix: {e}")))?;
    let cfg = &setup.world;
    #[cfg_attr(not(feature = "zenoh"), allow(unused_mut))]
    let mut world_bus = open_bus(args, keys, &sc.agent_ids, cfg)?;
    let mav_type = match cfg.airframe.rotors.len() {
        4 => MavType::MAV_TYPE_QUADROTOR,
        6 => MavType::MAV_TYPE_HEXAROTOR,
        8 => MavType::MAV_TYPE_OCTOROTOR,
        _ => MavType::MAV_TYPE_GENERIC,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let mut faces = Vec::with_capacity(n);
    for (i, &p) in setup.initial.iter().enumerate() {
        let local = args.vehicle_port_base as usize + i;
        let remote = args.client_port_base as usize + i;
        let socket = std::net::UdpSocket::bind(("127.0.0.1", local as u16))
            .with_context(|| format!("vehicle {i}: cannot listen on UDP 127.0.0.1:{local}"))?;
        socket
            .connect(("127.0.0.1", remote as u16))
            .with_context(|| format!("vehicle {i}: cannot address UDP 127.0.0.1:{remote}"))?;
        let mut conn = UdpConfig::from_socket(socket, UdpMode::Udpout)
            .and_then(|c| c.read_timeout(Duration::from_millis(100)).connect::<MavMessage>())
            .with_context(|| format!("vehicle {i}: cannot open the MAVLink face"))?;
        conn.set_allow_recv_any_version(true);
        let conn = Arc::new(conn);
        let rx = px4::spawn_receiver(Arc::clone(&conn), Arc::clone(&stop));
        let vehicle = Vehicle::new(
            cfg.airframe.clone(),
            cfg.params.clone(),
            cfg.position_rate,
            p,
            0.0,
            cfg.ground,
        );
        if !args.quiet {
            crate::outln!(
                "vehicle {i} ({}): MAVLink system {}, sending to 127.0.0.1:{remote}, listening on 127.0.0.1:{local}",
                sc.agent_ids[i],
                i + 1
            )?;
        }
        faces.push(Face {
            index: i,
            sysid: (i + 1).min(255) as u8,
            vehicle,
            conn,
            rx,
            line: DelayLine::new(faults, cfg.seed ^ (0xFA_0000 + i as u64)),
            mav_type,
            home: p,
            ground: cfg.ground,
            last_mode: "disarmed",
            modes_seen: vec!["disarmed"],
            next_heartbeat: 0.0,
            wall_heartbeat: Instant::now(),
            next_status: 0.0,
            next_extended: 0.0,
            next_home: 0.0,
            next_position: 0.0,
            setpoints: 0,
            first_setpoint: None,
            latency: (0.0, 0.0),
            age: (0.0, 0.0, 0),
            warned: Vec::new(),
            quiet: args.quiet,
        });
    }
    // The first signal ends the run and writes world.json; a second abandons.
    interrupt::cooperative(true);
    let h = 1.0 / cfg.physics_rate;
    let mut wind = Wind::new(cfg.wind, cfg.seed);
    let start = Instant::now();
    let mut tick: u64 = 0;
    // How far the world fell behind `--speed` (s of its clock): largest.
    let mut behind: f64 = 0.0;
    let t = loop {
        let t = tick as f64 * h;
        if interrupt::stopped() || args.duration.is_some_and(|d| t >= d) {
            break t;
        }
        let ahead = t - args.speed * start.elapsed().as_secs_f64();
        if ahead > 0.0 {
            std::thread::sleep(Duration::from_secs_f64((ahead / args.speed).min(0.0005)));
            continue;
        }
        behind = behind.max(-ahead);
        let w = wind.step(h);
        #[cfg(feature = "zenoh")]
        if let Some(wb) = world_bus.as_mut() {
            let poses: Vec<Pose> = faces
                .iter()
                .map(|f| Pose {
                    position: f.vehicle.state.position,
                    attitude: f.vehicle.state.attitude,
                })
                .collect();
            let truths = || {
                faces
                    .iter()
                    .map(|f| {
                        let s = &f.vehicle.state;
                        let id = &sc.agent_ids[f.index];
                        bus::vehicle_truth(
                            id,
                            s.position,
                            s.velocity,
                            &s.attitude,
                            mode_name(f.vehicle.autopilot.mode()),
                        )
                    })
                    .collect()
            };
            wb.tick(t, h, cfg, &sc.formation, &poses, truths, setup.target.state(t), w);
        }
        let now = Instant::now();
        for f in faces.iter_mut() {
            while let Ok(r) = f.rx.try_recv() {
                f.line.push(r.at, r);
            }
            while let Some((at, mut r)) = f.line.pop_released(now) {
                r.at = at;
                f.handle(t, r);
            }
            f.telemetry(t);
            f.vehicle.step(t, h, w);
            f.note_mode(t);
        }
        tick += 1;
    };
    let wall = start.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    #[cfg(feature = "zenoh")]
    let published = world_bus.map(|wb| {
        let n = wb.published();
        wb.close();
        n
    });
    #[cfg(not(feature = "zenoh"))]
    let published: Option<u64> = world_bus.map(|never| match never {});
    let (target, _) = setup.target.state(t);
    let report = json!({
        "t": t,
        "speed": args.speed,
        "wall_seconds": wall,
        "achieved_speed": if wall > 0.0 { json!(t / wall) } else { json!(null) },
        "behind_max_s": behind,
        "target": [target.x, target.y, target.z],
        "vehicles": faces.iter().map(|f| f.report(t, &sc.agent_ids[f.index])).collect::<Vec<_>>(),
        "bus_messages": published,
        "faults": { "loss": args.loss, "delay_ms": args.delay },
    });
    if let Some(dir) = &args.out {
        let mut stage = Staging::new(dir, &[WORLD_FILE])?;
        let text = serde_json::to_string_pretty(&report).context("cannot encode world.json")?;
        stage.write(WORLD_FILE, format!("{text}\n").as_bytes())?;
        stage.commit()?;
    }
    interrupt::cooperative(false);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn state(p: Vec3, v: Vec3) -> BodyState {
        let mut s = BodyState::at_rest(p, 0.0);
        s.velocity = v;
        s
    }

    #[test]
    fn local_position_is_the_enu_state_in_ned() {
        let s = state(Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0));
        let m = local_position_ned(1.234, &s);
        assert_eq!(m.time_boot_ms, 1234);
        assert_eq!((m.x, m.y, m.z), (2.0, 1.0, -3.0));
        assert_eq!((m.vx, m.vy, m.vz), (5.0, 4.0, -6.0));
    }

    #[test]
    fn a_level_vehicle_facing_east_reports_a_ninety_degree_ned_heading() {
        let mut s = state(Vec3::zeros(), Vec3::zeros());
        s.attitude = UnitQuaternion::identity();
        let m = attitude_quaternion(0.0, &s);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            m.q1 as f64,
            m.q2 as f64,
            m.q3 as f64,
            m.q4 as f64,
        ));
        let (_, _, yaw) = q.euler_angles();
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "yaw {yaw}");
    }

    #[test]
    fn velocity_setpoints_in_local_ned_are_taken_in_enu_and_others_refused() {
        let mut sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            type_mask: px4::velocity_only_mask(),
            vx: 1.0,
            vy: -2.0,
            vz: -0.5,
            ..Default::default()
        };
        assert_eq!(setpoint_velocity(&sp), Ok(Vec3::new(-2.0, 1.0, 0.5)));
        sp.coordinate_frame = MavFrame::MAV_FRAME_BODY_FRD;
        assert!(setpoint_velocity(&sp).is_err());
        sp.coordinate_frame = MavFrame::MAV_FRAME_LOCAL_NED;
        sp.type_mask = mavlink::dialects::common::PositionTargetTypemask::empty();
        assert!(setpoint_velocity(&sp).unwrap_err().contains("velocity"));
    }
}
