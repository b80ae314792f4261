//! `cordon agent`: one vehicle's on-board unit ([`cordon_vehicle::agent::Agent`])
//! flying a PX4 autopilot over MAVLink, the way PX4's offboard API expects
//! (docs/mavlink.md).
//!
//! The order of things:
//!
//! 1. send HEARTBEAT (an onboard controller) once a second, from the start;
//! 2. wait for the autopilot's HEARTBEAT and LOCAL_POSITION_NED;
//! 3. stream velocity setpoints (SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_LOCAL_NED)
//!    for [`PRESTREAM`] before anything else, and from then on without a break;
//! 4. arm (MAV_CMD_COMPONENT_ARM_DISARM), then OFFBOARD (MAV_CMD_DO_SET_MODE
//!    1, 6, 0), each checked by its COMMAND_ACK, refused at most [`TRIES`]
//!    times and sent at most [`UNANSWERED_TRIES`] times;
//! 5. climb: a vehicle found on the ground is flown straight up, by offboard
//!    velocity setpoints, to the scenario's altitude (one found in the air
//!    holds the altitude it is at);
//! 6. the law at the scenario's rate for `duration` seconds of the agent's
//!    clock, counted from the end of the climb;
//! 7. stop streaming, AUTO.LOITER (MAV_CMD_DO_SET_MODE 1, 4, 3), exit.
//!
//! **Clock.** The agent's clock is the autopilot's ([`Clock`]): its
//! `time_boot_ms`, with the link's delay taken out by TIMESYNC round trips.
//! On a vehicle that is wall time; against a `cordon world --speed X` it
//! runs X times faster, so the law keeps its rate and duration in the
//! world's time. Each setpoint is decided for the moment it reaches the
//! autopilot, half a round trip on
//! ([`cordon_vehicle::agent::Agent::decide_ahead`]).

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cordon_core::formation::Formation;
use cordon_core::target::{Target, TargetMotion};
use cordon_vehicle::agent::{Agent, AgentConfig, OwnState};
use cordon_vehicle::frames::{attitude_from_ned, enu_to_ned, ned_to_enu, Vec3};
use cordon_vehicle::sensors::TargetState;
use cordon_vehicle::world::PaperLaw;
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA,
};
use mavlink::{Connectable, ConnectionAddress, MavConnection, MavHeader};
use nalgebra::{Quaternion, UnitQuaternion};

use crate::app::{self, AppError};
use crate::bus::{AgentPhase, Keys};
use crate::faults::{DelayLine, Faults};
use crate::interrupt;
use crate::px4::{self, Px4Mode, Received};
use crate::scenario::{Overrides, Scenario};

/// MAVLink component id of an onboard computer (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const AGENT_COMPONENT: u8 = 191;
/// Setpoints streamed before the first command (wall clock).
pub const PRESTREAM: Duration = Duration::from_millis(500);
/// Least setpoint rate on the link (Hz, wall clock): a setpoint is repeated
/// when the law has not produced one for `1 / MIN_STREAM_RATE`.
pub const MIN_STREAM_RATE: f64 = 20.0;
/// Refusals of each command before giving up.
pub const TRIES: u32 = 5;
/// Attempts of each command, answered or not, before giving up: on a link
/// that loses a fifth of the messages each way an attempt goes unanswered
/// with probability 0.36, eight in a row with 3 · 10⁻⁴.
pub const UNANSWERED_TRIES: u32 = 8;
/// How long each attempt waits for its COMMAND_ACK (wall clock).
pub const ACK_WAIT: Duration = Duration::from_millis(1000);
/// No autopilot HEARTBEAT for this long (wall clock) is a lost link: three
/// of PX4's 1 Hz heartbeats, so that one lost heartbeat is not (MAVSDK's
/// default timeout is the same).
pub const LINK_TIMEOUT: Duration = Duration::from_millis(3000);
/// How long to wait for the autopilot at the start (wall clock).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// Own state older than this (wall clock) is stale: the agent then asks
/// for zero velocity (hold where it is) until a fresh one arrives.
pub const STALE_STATE: Duration = Duration::from_millis(500);
/// The climb ends within this of the hold altitude (m).
pub const CLIMB_DONE: f64 = 0.3;
/// Target data older than this (s, the agent's clock) is stale: the agent
/// holds where it is (zero horizontal velocity, its altitude kept) until a
/// fresh message arrives.
pub const STALE_TARGET: f64 = 1.0;
/// A neighbour not measured for this long (s, the agent's clock) is stale:
/// the agent holds where it is until it is measured again.
pub const STALE_NEIGHBOUR: f64 = 1.0;

/// `cordon agent`'s arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct AgentArgs {
    /// Scenario file or preset name (with a [vehicle] section).
    pub scenario: String,
    /// The agent: its id in the scenario, or its 0-based index.
    #[arg(long, value_name = "ID")]
    pub id: String,
    /// The autopilot's MAVLink address (udpin:0.0.0.0:14540, udpout:HOST:PORT).
    #[arg(long, value_name = "ADDRESS")]
    pub mavlink: String,
    /// The Zenoh router to take sensors, target and neighbours from and
    /// publish the agent's state to (e.g. tcp/127.0.0.1:7447). Needed when
    /// the agent has neighbours.
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh: Option<String>,
    /// The bus's key prefix.
    #[arg(long, value_name = "PREFIX", default_value = crate::bus::DEFAULT_PREFIX)]
    pub bus_prefix: String,
    /// Seconds the law runs, in the autopilot's clock (default: the scenario's duration).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Simulated faults on every message the agent receives (MAVLink and
    /// bus): the probability that one is lost.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub loss: f64,
    /// Simulated delay on every message the agent receives (ms), plus up
    /// to half as much again at random, which reorders them.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub delay: f64,
    /// Print nothing but errors and warnings.
    #[arg(long, short)]
    pub quiet: bool,
}

/// How often the agent asks its autopilot for the time with TIMESYNC (wall clock).
pub const TIMESYNC_PERIOD: Duration = Duration::from_millis(250);
/// TIMESYNC round trips kept: the last two seconds' at [`TIMESYNC_PERIOD`].
pub const TIMESYNC_TRIPS: usize = 8;

/// One TIMESYNC round trip: the autopilot's time `t` (s) taken as its time
/// at the trip's wall-clock midpoint `mid` (the two ways assumed equally
/// long), and the trip's length `rtt` (s of wall time).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Trip {
    mid: Instant,
    t: f64,
    rtt: f64,
}

/// The agent's clock: the autopilot's time, from two sources.
///
/// * **Observed**: the `time_boot_ms` of the latest LOCAL_POSITION_NED,
///   moved on by wall time at the rate the autopilot's clock is seen to run
///   against it. A message cannot arrive before it is sent, so this is
///   never ahead of the autopilot: it trails it by the link's delay.
/// * **Synchronised**: MAVLink TIMESYNC, as MAVROS and MAVSDK keep PX4's
///   clock. Every [`TIMESYNC_PERIOD`] the agent sends `tc1 = 0` and
///   `ts1` its own time; the autopilot answers with `tc1` its time (ns)
///   and the same `ts1`. The reply of the shortest round trip among the
///   last [`TIMESYNC_TRIPS`] places the autopilot's time at that trip's
///   midpoint; the rate is the slope between the oldest and newest trips.
///
/// [`Clock::now`] is the synchronised time kept between the observed time
/// and the observed time plus a round trip (the most any one-way delay can
/// be), or the observed time alone before the first reply.
/// [`Clock::one_way_delay`] is half the mean round trip: how long a
/// setpoint takes to reach the autopilot, in its clock.
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    anchor: Option<(Instant, f64)>,
    last: Option<(Instant, f64)>,
    rate: f64,
    epoch: Instant,
    asked: Option<Instant>,
    trips: [Option<Trip>; TIMESYNC_TRIPS],
    next_trip: usize,
}

impl Default for Clock {
    fn default() -> Self {
        Clock {
            anchor: None,
            last: None,
            rate: 1.0,
            epoch: Instant::now(),
            asked: None,
            trips: [None; TIMESYNC_TRIPS],
            next_trip: 0,
        }
    }
}

impl Clock {
    /// The autopilot said it is `t` (s) at wall time `at`.
    /// A time earlier than the last one by up to 0.5 s is a reordered
    /// message and is ignored; earlier by more, a restarted autopilot.
    pub fn observe(&mut self, at: Instant, t: f64) {
        match (self.anchor, self.last) {
            (Some(_), Some((_, l_t))) if t < l_t && t >= l_t - 0.5 => return,
            (Some((a_at, a_t)), Some((_, l_t))) if t >= l_t => {
                let dw = at.saturating_duration_since(a_at).as_secs_f64();
                if dw >= 0.5 {
                    self.rate = ((t - a_t) / dw).clamp(0.01, 1000.0);
                    self.anchor = Some((at, t));
                }
            }
            // First time, or the autopilot restarted: start again.
            _ => {
                self.anchor = Some((at, t));
                self.rate = 1.0;
                self.trips = [None; TIMESYNC_TRIPS];
            }
        }
        self.last = Some((at, t));
    }

    /// The `ts1` of a TIMESYNC request to send at `now`, when one is due.
    pub fn timesync_request(&mut self, now: Instant) -> Option<i64> {
        if self
            .asked
            .is_some_and(|a| now.saturating_duration_since(a) < TIMESYNC_PERIOD)
        {
            return None;
        }
        self.asked = Some(now);
        Some(now.saturating_duration_since(self.epoch).as_nanos() as i64 + 1)
    }

    /// A TIMESYNC received at `at`. Requests (`tc1 = 0`) and replies to
    /// stamps this clock did not send are ignored.
    pub fn on_timesync(&mut self, at: Instant, tc1: i64, ts1: i64) {
        if tc1 <= 0 || ts1 <= 0 {
            return;
        }
        let Some(sent) = self.epoch.checked_add(Duration::from_nanos((ts1 - 1) as u64)) else {
            return;
        };
        if sent > at || at - sent > Duration::from_secs(5) {
            return;
        }
        let rtt = (at - sent).as_secs_f64();
        let t = tc1 as f64 * 1e-9;
        // A reply from before a restart of the autopilot.
        if self.last.is_some_and(|(_, l)| t < l - 0.5) {
            return;
        }
        self.trips[self.next_trip] = Some(Trip {
            mid: sent + (at - sent) / 2,
            t,
            rtt,
        });
        self.next_trip = (self.next_trip + 1) % TIMESYNC_TRIPS;
    }

    fn trips(&self) -> impl Iterator<Item = &Trip> + Clone {
        self.trips.iter().flatten()
    }

    /// The autopilot's seconds per wall-clock second: from the time-sync
    /// trips when they span a second or more, else from the observations.
    pub fn rate(&self) -> f64 {
        let oldest = self.trips().min_by_key(|t| t.mid);
        let newest = self.trips().max_by_key(|t| t.mid);
        match (oldest, newest) {
            (Some(a), Some(b)) => {
                let span = b.mid.saturating_duration_since(a.mid).as_secs_f64();
                if span >= 1.0 {
                    ((b.t - a.t) / span).clamp(0.01, 1000.0)
                } else {
                    self.rate
                }
            }
            _ => self.rate,
        }
    }

    /// The time (s) at wall time `now`; `None` before the first observation.
    /// The observed time is moved on from the last observation by at most
    /// [`STALE_STATE`], so a stalled autopilot stops the clock.
    pub fn now(&self, now: Instant) -> Option<f64> {
        let (at, t) = self.last?;
        let rate = self.rate();
        let dw = now.saturating_duration_since(at).min(STALE_STATE).as_secs_f64();
        let observed = t + rate * dw;
        let best = self.trips().min_by(|a, b| a.rtt.total_cmp(&b.rtt));
        Some(match best {
            Some(trip) => {
                let synced = trip.t + rate * now.saturating_duration_since(trip.mid).as_secs_f64();
                synced.clamp(observed, observed + rate * trip.rtt)
            }
            None => observed,
        })
    }

    /// Half the mean TIMESYNC round trip, in the autopilot's seconds (0
    /// before the first reply).
    pub fn one_way_delay(&self) -> f64 {
        let (sum, n) = self.trips().fold((0.0, 0usize), |(s, n), t| (s + t.rtt, n + 1));
        if n == 0 {
            0.0
        } else {
            self.rate() * sum / n as f64 / 2.0
        }
    }
}

/// SET_POSITION_TARGET_LOCAL_NED of a velocity (ENU, m/s) at `t` (s).
pub fn velocity_setpoint(t: f64, target: (u8, u8), v_enu: Vec3) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    let v = enu_to_ned(v_enu);
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: (t.max(0.0) * 1000.0) as u32,
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: px4::velocity_only_mask(),
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        ..Default::default()
    }
}

/// Which agent of `sc` `id` names: its id, else its 0-based index.
pub fn agent_index(sc: &Scenario, id: &str) -> Result<usize, AppError> {
    if let Some(i) = sc.agent_ids.iter().position(|a| a == id) {
        return Ok(i);
    }
    match id.parse::<usize>() {
        Ok(i) if i < sc.agent_ids.len() => Ok(i),
        _ => Err(AppError::Input(format!(
            "--id {id}: no such agent (the scenario's agents: {}; or an index 0..{})",
            sc.agent_ids.join(", "),
            sc.agent_ids.len()
        ))),
    }
}

/// What the agent knows of the autopilot.
#[derive(Default)]
struct Autopilot {
    id: Option<(u8, u8)>,
    heartbeat: Option<Instant>,
    armed: bool,
    mode: Option<Px4Mode>,
    landed: Option<MavLandedState>,
    own: Option<(Instant, OwnState)>,
    attitude: Option<UnitQuaternion<f64>>,
    clock: Clock,
    ack: Option<(MavCmd, MavResult)>,
}

impl Autopilot {
    fn take(&mut self, r: Received) {
        let from = (r.header.system_id, r.header.component_id);
        if let MavMessage::HEARTBEAT(hb) = &r.message {
            // The autopilot is the first system that says it is one.
            if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID && self.id.is_none_or(|id| id == from) {
                self.id = Some(from);
                self.heartbeat = Some(r.at);
                self.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.mode = Some(Px4Mode::from_custom_mode(hb.custom_mode));
            }
            return;
        }
        if self.id.is_some_and(|id| id.0 != from.0) {
            return;
        }
        match r.message {
            MavMessage::LOCAL_POSITION_NED(p) => {
                let t = p.time_boot_ms as f64 / 1000.0;
                // A reordered message older than the state it would replace.
                if self.own.is_some_and(|(_, o)| t < o.t && t >= o.t - 0.5) {
                    return;
                }
                self.clock.observe(r.at, t);
                let own = OwnState {
                    t,
                    position: ned_to_enu(Vec3::new(p.x as f64, p.y as f64, p.z as f64)),
                    velocity: ned_to_enu(Vec3::new(p.vx as f64, p.vy as f64, p.vz as f64)),
                    attitude: self.attitude.unwrap_or_else(UnitQuaternion::identity),
                };
                self.own = Some((r.at, own));
            }
            MavMessage::ATTITUDE_QUATERNION(q) => {
                let q = Quaternion::new(q.q1 as f64, q.q2 as f64, q.q3 as f64, q.q4 as f64);
                if q.norm() > 0.5 {
                    self.attitude = Some(attitude_from_ned(&UnitQuaternion::from_quaternion(q)));
                }
            }
            MavMessage::TIMESYNC(ts) => self.clock.on_timesync(r.at, ts.tc1, ts.ts1),
            MavMessage::EXTENDED_SYS_STATE(s) => self.landed = Some(s.landed_state),
            MavMessage::COMMAND_ACK(a) => self.ack = Some((a.command, a.result)),
            _ => {}
        }
    }

    fn on_ground(&self) -> bool {
        match self.landed {
            Some(l) => l == MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            None => !self.armed,
        }
    }
}

/// A command being tried.
#[derive(Clone, Copy, Debug)]
struct Pending {
    what: Request,
    tries: u32,
    refusals: u32,
    sent: Option<Instant>,
    last: Option<MavResult>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Request {
    Arm,
    Offboard,
    Hold,
}

impl Request {
    fn name(self) -> &'static str {
        match self {
            Request::Arm => "arming",
            Request::Offboard => "OFFBOARD",
            Request::Hold => "AUTO.LOITER (hold)",
        }
    }

    fn command(self, target: (u8, u8), confirmation: u8) -> COMMAND_LONG_DATA {
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        let (command, p1, p2, p3) = match self {
            Request::Arm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0),
            Request::Offboard => (
                MavCmd::MAV_CMD_DO_SET_MODE,
                custom,
                px4::MAIN_OFFBOARD as f32,
                0.0,
            ),
            Request::Hold => (
                MavCmd::MAV_CMD_DO_SET_MODE,
                custom,
                px4::MAIN_AUTO as f32,
                px4::SUB_LOITER as f32,
            ),
        };
        COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            param3: p3,
            command,
            target_system: target.0,
            target_component: target.1,
            confirmation,
            ..Default::default()
        }
    }
}

/// The link and the messages that come in on it.
struct Link {
    conn: Arc<mavlink::Connection<MavMessage>>,
    rx: Receiver<Received>,
    /// What the link's simulated faults hold back.
    line: DelayLine<Received>,
    ap: Autopilot,
    address: String,
    lost_since: Option<Instant>,
    last_heartbeat_sent: Option<Instant>,
}

impl Link {
    fn send(&self, m: &MavMessage) {
        let header = MavHeader {
            system_id: self.ap.id.map_or(1, |id| id.0),
            component_id: AGENT_COMPONENT,
            sequence: 0,
        };
        let _ = self.conn.send(&header, m);
    }

    /// Takes what arrived in the next `wait` and keeps up the heartbeat.
    fn pump(&mut self, wait: Duration) {
        let wait = match self.line.next_release() {
            Some(at) => wait.min(at.saturating_duration_since(Instant::now())),
            None => wait,
        };
        match self.rx.recv_timeout(wait) {
            Ok(r) => self.line.push(r.at, r),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
        }
        while let Ok(r) = self.rx.try_recv() {
            self.line.push(r.at, r);
        }
        let now = Instant::now();
        // A message counts as received when the (simulated) link delivers it.
        while let Some((at, mut r)) = self.line.pop_released(now) {
            r.at = at;
            self.ap.take(r);
        }
        if let Some(ts1) = self.ap.clock.timesync_request(now) {
            self.send(&MavMessage::TIMESYNC(TIMESYNC_DATA { tc1: 0, ts1 }));
        }
        if self
            .last_heartbeat_sent
            .is_none_or(|t| now - t >= Duration::from_secs(1))
        {
            self.last_heartbeat_sent = Some(now);
            self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
        }
        // A lost link is reported once, and its return.
        if let Some(hb) = self.ap.heartbeat {
            let silent = now.saturating_duration_since(hb);
            match self.lost_since {
                None if silent > LINK_TIMEOUT => {
                    self.lost_since = Some(hb);
                    eprintln!(
                        "autopilot link lost: no HEARTBEAT on {} for {:.1} s; still streaming and listening",
                        self.address,
                        silent.as_secs_f64()
                    );
                }
                Some(since) if silent <= LINK_TIMEOUT => {
                    eprintln!(
                        "autopilot link back after {:.1} s",
                        hb.saturating_duration_since(since).as_secs_f64()
                    );
                    self.lost_since = None;
                }
                _ => {}
            }
        }
    }

    fn up(&self) -> bool {
        self.lost_since.is_none() && self.ap.heartbeat.is_some()
    }

    /// Advances `p`: sends or resends its command, reads its ACK. `Ok(true)`
    /// once accepted; an error names what was refused after [`TRIES`].
    fn advance(&mut self, p: &mut Pending) -> Result<bool, AppError> {
        let Some(target) = self.ap.id else {
            return Ok(false);
        };
        let cmd = p.what.command(target, 0);
        if let Some((c, result)) = self.ap.ack {
            if c == cmd.command && p.sent.is_some() {
                self.ap.ack = None;
                match result {
                    MavResult::MAV_RESULT_ACCEPTED => return Ok(true),
                    MavResult::MAV_RESULT_IN_PROGRESS => {}
                    other => {
                        p.last = Some(other);
                        p.refusals += 1;
                        p.sent = None;
                    }
                }
            }
        }
        let due = match p.sent {
            None => true,
            Some(at) => at.elapsed() >= ACK_WAIT,
        };
        // A lost link does not use up the tries, except at the end: the
        // agent does not wait for a link that may never come back to ask
        // for hold (the autopilot's failsafe holds without it).
        if due && (self.up() || p.what == Request::Hold) {
            if p.refusals >= TRIES || p.tries >= UNANSWERED_TRIES {
                let why = match p.last {
                    Some(r) => format!("refused with {r:?}"),
                    None => "no COMMAND_ACK".to_string(),
                };
                return Err(AppError::Failed(anyhow::anyhow!(
                    "the autopilot on {} did not accept {} ({}; {} tries)",
                    self.address,
                    p.what.name(),
                    why,
                    p.tries
                )));
            }
            let cmd = p.what.command(target, p.tries.min(255) as u8);
            self.send(&MavMessage::COMMAND_LONG(cmd));
            p.tries += 1;
            p.sent = Some(Instant::now());
        }
        Ok(false)
    }
}

/// Where the flight is.
#[derive(Clone, Copy, Debug)]
enum Phase {
    Prestream { since: Instant },
    Command(Pending),
    Flying,
}

fn pending(what: Request) -> Pending {
    Pending {
        what,
        tries: 0,
        refusals: 0,
        sent: None,
        last: None,
    }
}

/// `cordon agent`.
pub fn agent(args: &AgentArgs) -> Result<(), AppError> {
    let sc = app::load(&args.scenario, &Overrides::default())?;
    let index = agent_index(&sc, &args.id)?;
    let faults = Faults::new(args.loss, args.delay).map_err(AppError::Input)?;
    let keys = Keys::new(&args.bus_prefix).map_err(|e| AppError::Input(format!("--bus-prefix: {e}")))?;
    let degree = sc.formation.neighbour_ids(index).len();
    if degree > 0 && args.zenoh.is_none() {
        return Err(AppError::Input(format!(
            "{}: agent {} has {degree} neighbour(s); their measurements come over the bus: give --zenoh ENDPOINT \
             (the `cordon world --zenoh` router)",
            args.scenario, sc.agent_ids[index]
        )));
    }
    let setup = sc.vehicle.as_ref().ok_or_else(|| {
        AppError::Input(format!(
            "{}: has no [vehicle] section; `cordon agent` takes its altitude, rates and gains from it (docs/scenario-v2.md)",
            args.scenario
        ))
    })?;
    let duration = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 => d,
        Some(d) => {
            return Err(AppError::Input(format!(
                "--duration {d}: must be a positive number of seconds"
            )))
        }
        None => sc.duration,
    };
    let address = ConnectionAddress::parse_address(&args.mavlink).map_err(|e| {
        AppError::Input(format!(
            "--mavlink {}: {e} (e.g. udpin:0.0.0.0:14540)",
            args.mavlink
        ))
    })?;
    let address = match address {
        ConnectionAddress::Udp(u) => ConnectionAddress::Udp(u.read_timeout(Duration::from_millis(100))),
        other => other,
    };
    let mut conn = address
        .connect::<MavMessage>()
        .map_err(|e| AppError::Failed(anyhow::anyhow!("--mavlink {}: cannot open: {e}", args.mavlink)))?;
    conn.set_allow_recv_any_version(true);
    let conn = Arc::new(conn);
    let stop = Arc::new(AtomicBool::new(false));
    let rx = px4::spawn_receiver(Arc::clone(&conn), Arc::clone(&stop));
    let bus = match &args.zenoh {
        Some(e) => Some(AgentBus::open(e, keys, &sc, index, faults, setup.world.seed)?),
        None => None,
    };
    let mut link = Link {
        conn,
        rx,
        line: DelayLine::new(faults, setup.world.seed ^ (0xA6_0000 + index as u64)),
        ap: Autopilot::default(),
        address: args.mavlink.clone(),
        lost_since: None,
        last_heartbeat_sent: None,
    };
    interrupt::cooperative(true);
    let mut bus = bus;
    let result = fly(args, &sc, setup, index, duration, &mut link, bus.as_mut());
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    if let Some(b) = bus {
        let (lost, passed) = b.inbox_counts();
        if !args.quiet && (lost > 0 || !faults.is_none()) {
            eprintln!("bus: {passed} messages taken, {lost} lost to the simulated faults");
        }
        b.close();
    }
    interrupt::cooperative(false);
    result
}

fn say(quiet: bool, text: std::fmt::Arguments<'_>) {
    if !quiet {
        eprintln!("{text}");
    }
}

fn fly(
    args: &AgentArgs,
    sc: &Scenario,
    setup: &crate::vehicle::VehicleSetup,
    index: usize,
    duration: f64,
    link: &mut Link,
    mut bus: Option<&mut AgentBus>,
) -> Result<(), AppError> {
    let quiet = args.quiet;
    let law_rate = setup.world.law_rate;
    let law: PaperLaw = crate::vehicle::paper_law(sc);
    // Wait for the autopilot.
    say(
        quiet,
        format_args!("waiting for an autopilot on {}", args.mavlink),
    );
    let started = Instant::now();
    while link.ap.id.is_none() || link.ap.own.is_none() {
        if interrupt::stopped() {
            say(quiet, format_args!("interrupted before an autopilot was found"));
            return Ok(());
        }
        if started.elapsed() > CONNECT_TIMEOUT {
            let missing = if link.ap.id.is_none() {
                "HEARTBEAT"
            } else {
                "LOCAL_POSITION_NED"
            };
            return Err(AppError::Failed(anyhow::anyhow!(
                "no {missing} from an autopilot on {} within {} s",
                args.mavlink,
                CONNECT_TIMEOUT.as_secs()
            )));
        }
        link.pump(Duration::from_millis(5));
    }
    let target_id = link.ap.id.unwrap_or((1, 1));
    let z0 = link.ap.own.map_or(0.0, |(_, s)| s.position.z);
    let mut cfg: AgentConfig = setup.world.agent;
    let climb = link.ap.on_ground();
    if !climb {
        // Found in the air: hold the altitude it is at.
        cfg.altitude = z0;
    }
    say(
        quiet,
        format_args!(
            "autopilot: system {} component {}, {}, {}; hold altitude {:.2} m",
            target_id.0,
            target_id.1,
            link.ap.mode.map_or("no mode".into(), |m| m.name()),
            if climb { "on the ground" } else { "in the air" },
            cfg.altitude
        ),
    );
    // The formation of one agent, so the law sees this agent alone.
    let formation: &Formation = &sc.formation;
    let mut agent = Agent::new(index, formation, &law, cfg);
    let target: &Target<3> = &setup.target;
    let mut phase = Phase::Prestream {
        since: Instant::now(),
    };
    let mut climbing = climb;
    let mut law_start: Option<f64> = None;
    let mut next_law = 0.0;
    let mut last_sent: Option<Instant> = None;
    let mut setpoint = Vec3::zeros();
    let mut stale_reported = false;
    let mut failsafe: Option<String> = None;
    let mut offboard_since: Option<Instant> = None;
    let mut sent = 0u64;
    let mut first_sent: Option<Instant> = None;
    loop {
        link.pump(Duration::from_millis(1));
        let now = Instant::now();
        let Some(t) = link.ap.clock.now(now) else {
            continue;
        };
        if interrupt::stopped() {
            say(quiet, format_args!("interrupted at t = {t:.2} s"));
            break;
        }
        if law_start.is_some_and(|t0| t - t0 >= duration) {
            say(
                quiet,
                format_args!("duration {duration} s reached at t = {t:.2} s"),
            );
            break;
        }
        // The setpoint: at each law instant of the agent's clock.
        let (state_at, own) = link.ap.own.expect("known since the wait");
        let stale = now.saturating_duration_since(state_at) > STALE_STATE;
        if !stale {
            agent.on_own_state(own);
        }
        if let Some(b) = bus.as_deref_mut() {
            b.take(&mut agent);
        }
        if t + 1e-9 >= next_law {
            next_law = ((t * law_rate).floor() + 1.0) / law_rate;
            let hold = Vec3::new(
                0.0,
                0.0,
                (cfg.altitude_gain * (cfg.altitude - own.position.z)).clamp(-cfg.max_climb, cfg.max_climb),
            );
            let mut doing = AgentPhase::Starting;
            if stale {
                if !stale_reported {
                    eprintln!(
                        "own state stale (no LOCAL_POSITION_NED for {:.1} s): asking for zero velocity",
                        now.saturating_duration_since(state_at).as_secs_f64()
                    );
                    stale_reported = true;
                }
                setpoint = Vec3::zeros();
                doing = AgentPhase::Failsafe;
                failsafe = Some("own state stale".to_string());
            } else {
                if stale_reported {
                    eprintln!("own state fresh again");
                    stale_reported = false;
                    failsafe = None;
                }
                if climbing && (cfg.altitude - own.position.z).abs() < CLIMB_DONE {
                    climbing = false;
                    say(
                        quiet,
                        format_args!(
                            "at altitude {:.2} m at t = {t:.2} s: the law starts",
                            own.position.z
                        ),
                    );
                }
                setpoint = if climbing {
                    doing = AgentPhase::Climbing;
                    hold
                } else if matches!(phase, Phase::Flying) {
                    let t0 = *law_start.get_or_insert(t);
                    if bus.is_none() {
                        let (p, v) = target.state(t - t0);
                        agent.on_target(TargetState {
                            t,
                            position: p,
                            velocity: v,
                        });
                    }
                    let why = bus.as_deref().and_then(|b| b.stale(&agent, t));
                    match (&why, &failsafe) {
                        (Some(w), None) => eprintln!("failsafe at t = {t:.2} s: {w}; holding position"),
                        (None, Some(_)) => eprintln!("failsafe cleared at t = {t:.2} s: the law resumes"),
                        _ => {}
                    }
                    failsafe = why;
                    if failsafe.is_some() {
                        doing = AgentPhase::Failsafe;
                        hold
                    } else {
                        doing = AgentPhase::Law;
                        agent
                            .decide_ahead(t, link.ap.clock.one_way_delay())
                            .unwrap_or(hold)
                    }
                } else {
                    Vec3::zeros()
                };
            }
            link.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(velocity_setpoint(
                t, target_id, setpoint,
            )));
            last_sent = Some(now);
            sent += 1;
            first_sent.get_or_insert(now);
            if let Some(b) = bus.as_deref_mut() {
                b.publish(&agent, t, doing, law_start, setpoint, failsafe.clone());
            }
        } else if last_sent.is_none_or(|s| now - s >= Duration::from_secs_f64(1.0 / MIN_STREAM_RATE)) {
            link.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(velocity_setpoint(
                t, target_id, setpoint,
            )));
            last_sent = Some(now);
            sent += 1;
        }
        phase = match phase {
            Phase::Prestream { since } if since.elapsed() >= PRESTREAM => {
                if link.ap.armed {
                    Phase::Command(pending(Request::Offboard))
                } else {
                    Phase::Command(pending(Request::Arm))
                }
            }
            Phase::Command(mut p) => {
                if link.advance(&mut p)? {
                    match p.what {
                        Request::Arm => {
                            say(quiet, format_args!("armed at t = {t:.2} s"));
                            Phase::Command(pending(Request::Offboard))
                        }
                        _ => {
                            say(quiet, format_args!("OFFBOARD at t = {t:.2} s"));
                            offboard_since = Some(now);
                            Phase::Flying
                        }
                    }
                } else {
                    Phase::Command(p)
                }
            }
            Phase::Flying => {
                // Left OFFBOARD (a failsafe, a pilot): ask again, once the
                // heartbeat has had time to show the switch.
                let settled = offboard_since.is_some_and(|s| s.elapsed() > Duration::from_millis(1500));
                let fresh = link
                    .ap
                    .heartbeat
                    .is_some_and(|h| offboard_since.is_some_and(|s| h > s));
                if settled && fresh && link.up() {
                    if !link.ap.armed {
                        eprintln!("the vehicle disarmed at t = {t:.2} s; arming again");
                        Phase::Command(pending(Request::Arm))
                    } else if link.ap.mode != Some(Px4Mode::OFFBOARD) {
                        eprintln!(
                            "the vehicle left OFFBOARD for {} at t = {t:.2} s; asking for OFFBOARD again",
                            link.ap.mode.map_or("?".into(), |m| m.name())
                        );
                        Phase::Command(pending(Request::Offboard))
                    } else {
                        Phase::Flying
                    }
                } else {
                    Phase::Flying
                }
            }
            other => other,
        };
    }
    if let Some(first) = first_sent {
        let secs = first.elapsed().as_secs_f64();
        if secs > 0.0 {
            say(
                quiet,
                format_args!(
                    "{sent} setpoints in {secs:.2} s of wall time ({:.1} per second; autopilot clock at {:.2} x wall; \
                     one-way delay {:.3} s of its clock by TIMESYNC)",
                    sent as f64 / secs,
                    link.ap.clock.rate(),
                    link.ap.clock.one_way_delay()
                ),
            );
        }
    }
    // Stop streaming; leave the vehicle in hold.
    let mut p = pending(Request::Hold);
    loop {
        match link.advance(&mut p) {
            Ok(true) => {
                say(quiet, format_args!("AUTO.LOITER: the vehicle holds; done"));
                return Ok(());
            }
            Ok(false) => {}
            Err(AppError::Failed(e)) => {
                return Err(AppError::Failed(anyhow::anyhow!(
                    "{e:#}; the setpoints have stopped, so the autopilot's offboard-loss failsafe \
                     holds the vehicle COM_OF_LOSS_T after the last one"
                )))
            }
            Err(e) => return Err(e),
        }
        link.pump(Duration::from_millis(5));
    }
}

/// An agent's side of the data bus (docs/bus.md): it takes its target
/// feed, lidar scans and camera frames (or, in a scenario without a
/// camera, its neighbours' shared states as exact fixes) and publishes its
/// own state and gimbal command.
#[cfg(feature = "zenoh")]
pub struct AgentBus {
    bus: crate::zbus::Bus,
    inbox: crate::zbus::Inbox,
    keys: Keys,
    ids: Vec<String>,
    neighbours: Vec<usize>,
    state: crate::zbus::Publisher,
    gimbal: Option<crate::zbus::Publisher>,
    shares_states: bool,
    scan: cordon_vehicle::sensors::LidarScan,
    last_target: Option<f64>,
    gimbal_yaw: f64,
    warned: bool,
}

#[cfg(feature = "zenoh")]
impl AgentBus {
    fn open(
        endpoint: &str,
        keys: Keys,
        sc: &Scenario,
        index: usize,
        faults: Faults,
        seed: u64,
    ) -> Result<Self, AppError> {
        use crate::zbus::{Bus, Inbox, Role};
        let mut bus = Bus::open(&Role::Connect(endpoint.to_string()))?;
        let ids = sc.agent_ids.clone();
        let me = &ids[index];
        let neighbours: Vec<usize> = sc
            .formation
            .neighbour_ids(index)
            .iter()
            .map(|j| j as usize)
            .collect();
        let camera = sc.vehicle.as_ref().is_some_and(|v| v.world.camera.is_some());
        let inbox = Inbox::new(faults, seed ^ (0xB0_0000 + index as u64));
        inbox.subscribe(&mut bus, &keys.target(me))?;
        inbox.subscribe(&mut bus, &keys.lidar(me))?;
        inbox.subscribe(&mut bus, &keys.camera(me))?;
        if !camera {
            for &j in &neighbours {
                inbox.subscribe(&mut bus, &keys.agent(&ids[j]))?;
            }
        }
        let state = bus.publisher(keys.agent(me))?;
        let gimbal = if camera {
            Some(bus.publisher(keys.gimbal(me))?)
        } else {
            None
        };
        Ok(AgentBus {
            bus,
            inbox,
            keys,
            ids,
            neighbours,
            state,
            gimbal,
            shares_states: !camera,
            scan: cordon_vehicle::sensors::LidarScan {
                t: 0.0,
                ranges: Vec::new(),
            },
            last_target: None,
            gimbal_yaw: 0.0,
            warned: false,
        })
    }

    /// Hands the agent what has arrived.
    fn take<L: cordon_core::law::Law<2>>(&mut self, agent: &mut Agent<'_, L>) {
        use crate::bus::{decode, AgentMsg, CameraMsg, LidarMsg, TargetMsg, Topic};
        let mut bad: Option<String> = None;
        let (keys, ids, neighbours) = (&self.keys, &self.ids, &self.neighbours);
        let (scan, last_target, gimbal_yaw) = (&mut self.scan, &mut self.last_target, &mut self.gimbal_yaw);
        let shares = self.shares_states;
        self.inbox.drain(|m| {
            let Some((topic, id)) = keys.parse(&m.key) else {
                return;
            };
            let r = match topic {
                Topic::Target => decode::<TargetMsg>(&m.payload).map(|msg| {
                    *last_target = Some(last_target.map_or(msg.t, |l: f64| l.max(msg.t)));
                    agent.on_target(TargetState::from(&msg));
                }),
                Topic::Lidar => decode::<LidarMsg>(&m.payload).map(|msg| {
                    msg.fill(scan);
                    agent.on_lidar(scan);
                }),
                Topic::Camera => decode::<CameraMsg>(&m.payload).map(|msg| {
                    *gimbal_yaw = msg.gimbal_yaw;
                    for d in msg.detections(ids) {
                        agent.on_camera(&d);
                    }
                }),
                Topic::Agent if shares => decode::<AgentMsg>(&m.payload).map(|msg| {
                    if let Some(&j) = neighbours.iter().find(|&&j| ids[j] == id) {
                        agent.on_exact_fix(msg.t, j, msg.own().position);
                    }
                }),
                _ => Ok(()),
            };
            if let Err(e) = r {
                bad.get_or_insert(format!("{}: {e}", m.key));
            }
        });
        if let (Some(b), false) = (bad, self.warned) {
            eprintln!("bus: ignored a message that is not the documented layout ({b}); further ones are ignored silently");
            self.warned = true;
        }
    }

    /// Why the agent should hold rather than run its law at `t`, if it should.
    fn stale<L: cordon_core::law::Law<2>>(&self, agent: &Agent<'_, L>, t: f64) -> Option<String> {
        match self.last_target {
            None => return Some("no target data yet".into()),
            Some(tt) if t - tt > STALE_TARGET => {
                return Some(format!(
                    "target data {:.2} s old (stale after {STALE_TARGET} s)",
                    t - tt
                ))
            }
            _ => {}
        }
        for (f, j) in agent.filters().iter().zip(agent.neighbours()) {
            if f.started() && t - f.last_update > STALE_NEIGHBOUR {
                return Some(format!(
                    "neighbour {} not measured for {:.2} s (stale after {STALE_NEIGHBOUR} s)",
                    self.ids[j as usize],
                    t - f.last_update
                ));
            }
        }
        None
    }

    /// Publishes the agent's state (and gimbal command) at a law instant.
    fn publish<L: cordon_core::law::Law<2>>(
        &mut self,
        agent: &Agent<'_, L>,
        t: f64,
        phase: AgentPhase,
        law_start: Option<f64>,
        setpoint: Vec3,
        failsafe: Option<String>,
    ) {
        use crate::bus::{array, attitude_array, encode, AgentMsg, Estimate, GimbalMsg};
        let Some(own) = agent.own() else {
            return;
        };
        let msg = AgentMsg {
            t,
            phase,
            law_start,
            position: array(own.position),
            velocity: array(own.velocity),
            attitude: attitude_array(&own.attitude),
            setpoint: array(setpoint),
            target_distance: Some(agent.target_distance(t)).filter(|d| d.is_finite()),
            estimates: agent
                .neighbours()
                .iter()
                .enumerate()
                .map(|(slot, j)| Estimate {
                    neighbour: self.ids[j as usize].clone(),
                    distance: Some(agent.estimated_distance(slot)).filter(|d| d.is_finite()),
                })
                .collect(),
            failsafe,
        };
        self.state.put(encode(&msg));
        if let Some(g) = &self.gimbal {
            let yaw = agent.gimbal_command(self.gimbal_yaw);
            g.put(encode(&GimbalMsg { t, yaw }));
        }
    }

    fn inbox_counts(&self) -> (u64, u64) {
        self.inbox.counts()
    }

    fn close(self) {
        self.bus.close();
    }
}

/// Without the `zenoh` feature there is no bus: this type has no values.
#[cfg(not(feature = "zenoh"))]
pub enum AgentBus {}

#[cfg(not(feature = "zenoh"))]
impl AgentBus {
    fn open(_: &str, _: Keys, _: &Scenario, _: usize, _: Faults, _: u64) -> Result<Self, AppError> {
        Err(AppError::Input(crate::mavlink_face::NO_ZENOH.to_string()))
    }
    fn take<L: cordon_core::law::Law<2>>(&mut self, _: &mut Agent<'_, L>) {
        match *self {}
    }
    fn stale<L: cordon_core::law::Law<2>>(&self, _: &Agent<'_, L>, _: f64) -> Option<String> {
        match *self {}
    }
    fn publish<L: cordon_core::law::Law<2>>(
        &mut self,
        _: &Agent<'_, L>,
        _: f64,
        _: AgentPhase,
        _: Option<f64>,
        _: Vec3,
        _: Option<String>,
    ) {
        match *self {}
    }
    fn inbox_counts(&self) -> (u64, u64) {
        match *self {}
    }
    fn close(self) {
        match self {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setpoints_carry_the_enu_velocity_in_local_ned() {
        let sp = velocity_setpoint(2.5, (3, 1), Vec3::new(1.0, 2.0, 0.5));
        assert_eq!(sp.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!((sp.vx, sp.vy, sp.vz), (2.0, 1.0, -0.5));
        assert_eq!((sp.target_system, sp.target_component), (3, 1));
        assert_eq!(sp.time_boot_ms, 2500);
        assert!(px4::is_velocity_setpoint(sp.type_mask));
    }

    #[test]
    fn the_clock_follows_an_autopilot_running_ten_times_faster() {
        let mut c = Clock::default();
        let w0 = Instant::now();
        for k in 0..=20 {
            let w = w0 + Duration::from_millis(50 * k);
            c.observe(w, 100.0 + 0.5 * k as f64);
        }
        assert!((c.rate() - 10.0).abs() < 1e-6, "rate {}", c.rate());
        let later = w0 + Duration::from_millis(1000 + 20);
        assert!((c.now(later).unwrap() - 110.2).abs() < 1e-6);
        // Never moved on by more than STALE_STATE of wall time.
        let much_later = w0 + Duration::from_secs(60);
        assert!((c.now(much_later).unwrap() - (110.0 + 10.0 * STALE_STATE.as_secs_f64())).abs() < 1e-6);
        // A restarted autopilot starts the clock again.
        c.observe(much_later, 0.1);
        assert!((c.now(much_later).unwrap() - 0.1).abs() < 1e-9);
        assert_eq!(c.rate(), 1.0);
    }

    /// An autopilot 4 times faster than the wall clock, behind a link that
    /// delays each message by 60 ms of wall time plus up to 30 ms: its
    /// telemetry alone puts the clock a quarter of a second of the
    /// autopilot's time behind; TIMESYNC round trips put it back to within
    /// a few hundredths, and measure the one-way delay.
    #[test]
    fn timesync_round_trips_take_the_links_delay_out_of_the_clock_and_measure_it() {
        let mut c = Clock::default();
        let w0 = c.epoch + Duration::from_secs(1);
        let truth = |w: Instant| 50.0 + 4.0 * w.saturating_duration_since(w0).as_secs_f64();
        let delay = |k: u64| Duration::from_millis(60 + (k * 7) % 31);
        let mut observed_only = Clock::default();
        let mut events: Vec<(Instant, u64)> = Vec::new();
        // Telemetry at 50 Hz (kind 0) and time-sync requests (kind 1), by send time.
        for k in 0..150u64 {
            events.push((w0 + Duration::from_millis(20 * k), 0));
        }
        for k in 0..12u64 {
            events.push((w0 + Duration::from_millis(250 * k + 3), 1));
        }
        events.sort();
        let mut arrivals: Vec<(Instant, f64, Option<i64>)> = Vec::new();
        for (k, &(sent, kind)) in events.iter().enumerate() {
            let k = k as u64;
            if kind == 0 {
                arrivals.push((sent + delay(k), truth(sent), None));
            } else {
                let ts1 = c.timesync_request(sent).expect("one request per period");
                let there = sent + delay(k);
                arrivals.push((there + delay(k + 3), truth(there), Some(ts1)));
            }
        }
        arrivals.sort_by_key(|a| a.0);
        for &(at, t, sync) in &arrivals {
            match sync {
                None => {
                    c.observe(at, t);
                    observed_only.observe(at, t);
                }
                Some(ts1) => c.on_timesync(at, (t * 1e9) as i64, ts1),
            }
        }
        let now = arrivals.last().unwrap().0;
        let lag_observed = truth(now) - observed_only.now(now).unwrap();
        assert!(lag_observed > 0.2, "telemetry alone: {lag_observed} s behind");
        let err = (c.now(now).unwrap() - truth(now)).abs();
        assert!(err < 0.04, "synchronised clock off by {err} s");
        assert!((c.rate() - 4.0).abs() < 0.02, "rate {}", c.rate());
        let d = c.one_way_delay();
        assert!(
            (0.26..0.36).contains(&d),
            "one-way delay {d} s of the autopilot's clock"
        );
        // A reply to a stamp it did not send changes nothing.
        let before = c.now(now);
        c.on_timesync(now, 1, i64::MAX / 2);
        c.on_timesync(now, (truth(now) * 1e9) as i64, 0);
        assert_eq!(c.now(now), before);
    }

    #[test]
    fn the_clock_ignores_a_reordered_time() {
        let mut c = Clock::default();
        let w0 = Instant::now();
        c.observe(w0, 10.0);
        c.observe(w0 + Duration::from_millis(100), 10.1);
        // A message sent before the last one, arriving after it.
        c.observe(w0 + Duration::from_millis(120), 10.02);
        let at = w0 + Duration::from_millis(120);
        assert!(
            (c.now(at).unwrap() - 10.12).abs() < 1e-9,
            "{}",
            c.now(at).unwrap()
        );
    }
}
