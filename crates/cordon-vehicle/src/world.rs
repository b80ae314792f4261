//! The multi-rate loop of a vehicle run: physics, autopilots, sensors,
//! agents and observers, each at its own rate.
//!
//! With the physics step `h = 1 / physics_rate`, tick `n` at `t = n h`:
//!
//! ```text
//! for n in 0..:
//!     t = n h
//!     wind:      w(t) advanced by h (mean + seeded Ornstein-Uhlenbeck gusts)
//!     sensors:   for each vehicle k whose sensor is due (a periodic event of
//!                period P fires at the first tick at or after each m·P):
//!                  own state (law rate)   -> agent_k.on_own_state
//!                  target feed            -> agent_k.on_target
//!                  lidar scan             -> agent_k.on_lidar
//!                  camera frame, for each neighbour j whose marker is seen
//!                                         -> agent_k.on_camera
//!     law:       if due and started: u_k = agent_k.decide(t) -> autopilot_k setpoint;
//!                gimbal_k command from agent_k
//!     observe:   if a law instant after the start: metrics, outcome and the
//!                recorder see the true state (they never feed back)
//!     advance:   autopilot_k (its position loop at position_rate, its
//!                attitude and rate loops every tick) -> rotor commands;
//!                body_k stepped by h (RK4); gimbal_k slewed by h
//! ```
//!
//! Vehicles do not interact between events (sensor, target-feed and law
//! instants), so the loop steps each vehicle alone through the ticks up to
//! the next event (at most 64 at a time; the wind for them is drawn first,
//! in tick order) and visits the clocks only there: the same arithmetic in
//! the same order as one tick at a time. At an event each vehicle, on
//! whichever thread, senses (against the poses of every vehicle taken at
//! the event), decides, has its true state kept for the observers, then
//! steps on to the next event: one hand-off to the threads per event.
//! Vehicles are handed out in groups of [`LANES`] (by index, so the groups
//! do not depend on the thread count): a full group's autopilots run their
//! attitude and rate loops and mixers, and its bodies their Runge-Kutta
//! steps, in vector lanes ([`crate::lanes`]), with the same bits as each
//! vehicle stepped alone.
//!
//! Every vehicle takes off at t = 0 to the hold altitude and hovers; once
//! all hover, and `settle` s later, the law starts (each autopilot switches
//! to offboard with the agent's first setpoint) and runs for `duration` s.
//! Sensors run from t = 0, so the estimates exist when the law starts.
//! Times reported by metrics and the outcome count from the law's start.

use std::time::Instant;

use cordon_core::formation::Formation;
use cordon_core::law::Law;
use cordon_core::lyapunov::Lyapunov;
use cordon_core::metrics::{EdgeDistances, Frame, Measured, Metrics, TargetDistances};
use cordon_core::sim::{RecordError, SimError};
use cordon_core::target::TargetMotion;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;

use crate::agent::{Agent, AgentConfig, OwnState};
use crate::airframe::Airframe;
use crate::autopilot::{Autopilot, Mode, Px4Params};
use crate::body::RigidBody;
use crate::frames::Vec3;
use crate::lanes::LANES;
use crate::outcome::{Outcome, OutcomeTracker};
use crate::sensors::{
    camera_detect, lidar_scan, target_message, BodyShape, CameraConfig, Gimbal, LidarConfig, LidarScan, Pose,
    RayTable, TargetFeedConfig,
};
use crate::vehicle::Vehicle;

/// Wind: a mean plus seeded gusts, the same at every vehicle.
///
/// Each gust component follows `dg = −g/τ dt + σ sqrt(2/τ) dW`
/// (Ornstein-Uhlenbeck: stationary standard deviation σ, correlation time τ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindConfig {
    /// Mean wind (ENU, m/s).
    pub mean: Vec3,
    /// Gust standard deviation per axis (m/s), ≥ 0.
    pub turbulence: f64,
    /// Gust correlation time (s), > 0.
    pub time_constant: f64,
}

impl Default for WindConfig {
    /// Still air.
    fn default() -> Self {
        WindConfig {
            mean: Vec3::zeros(),
            turbulence: 0.0,
            time_constant: 2.0,
        }
    }
}

/// The wind of a run, advanced tick by tick: the mean plus seeded
/// Ornstein-Uhlenbeck gusts ([`WindConfig`]).
#[derive(Clone, Debug)]
pub struct Wind {
    cfg: WindConfig,
    rng: Pcg64Mcg,
    gust: Vec3,
}

impl Wind {
    /// Still gusts at the start of a run seeded with `seed`.
    pub fn new(cfg: WindConfig, seed: u64) -> Self {
        Wind {
            cfg,
            rng: Pcg64Mcg::seed_from_u64(mix(seed, 0)),
            gust: Vec3::zeros(),
        }
    }

    /// Advances the gusts by `h` (s) and returns the wind then (ENU, m/s).
    pub fn step(&mut self, h: f64) -> Vec3 {
        if self.cfg.turbulence > 0.0 {
            let tau = self.cfg.time_constant;
            let a = (-h / tau).exp();
            let s = self.cfg.turbulence * (1.0 - a * a).sqrt();
            for i in 0..3 {
                let z: f64 = self.rng.sample(StandardNormal);
                self.gust[i] = a * self.gust[i] + s * z;
            }
        }
        self.cfg.mean + self.gust
    }
}

/// Everything about a vehicle run that is not the formation, the law or the target.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldConfig {
    /// The airframe of every vehicle.
    pub airframe: Airframe,
    /// PX4 parameters of every vehicle.
    pub params: Px4Params,
    /// Physics rate (Hz), > 0.
    pub physics_rate: f64,
    /// The autopilot's position-loop rate (Hz), > 0.
    pub position_rate: f64,
    /// The law's rate (Hz), > 0 (60 in the paper).
    pub law_rate: f64,
    /// Hover before the law starts, once every vehicle is at altitude (s), ≥ 0.
    pub settle: f64,
    /// How long the law runs (s), > 0.
    pub duration: f64,
    /// Each agent's configuration (altitude, u_max, estimator, camera model).
    pub agent: AgentConfig,
    /// The lidar; `None` for none.
    pub lidar: Option<LidarConfig>,
    /// The camera; `None`: each agent is handed its neighbours' true
    /// positions at the law's rate instead of camera fixes.
    pub camera: Option<CameraConfig>,
    /// What the sensors see of a vehicle.
    pub shape: BodyShape,
    /// The target feed.
    pub target_feed: TargetFeedConfig,
    /// The wind.
    pub wind: WindConfig,
    /// Seed of every random stream (sensors, gusts).
    pub seed: u64,
    /// Ground height (m).
    pub ground: f64,
}

/// One observed instant of a vehicle run, for recorders.
pub struct VehicleFrame<'f> {
    /// The core frame (t counted from the law's start; 3D positions).
    pub frame: &'f Frame<'f, 3>,
    /// The simulation time of this instant (s after take-off began): the
    /// law's start plus the frame's `t`, as the clocks count it.
    pub time: f64,
    /// When the law started (s after take-off began).
    pub law_start: f64,
    /// The vehicles' true velocities (ENU, m/s).
    pub velocities: &'f [Vec3],
    /// The autopilots' modes.
    pub modes: &'f [Mode],
    /// Each agent's estimated distance to each of its neighbours, in CSR
    /// order of the formation (m; NaN before the first measurement); also
    /// the core frame's `measured`, with each agent's distance to the
    /// target as it sees it.
    pub estimated: &'f [f64],
    /// The vehicles' attitudes (FLU to ENU).
    pub attitudes: &'f [nalgebra::UnitQuaternion<f64>],
    /// Wind at this instant (ENU, m/s).
    pub wind: Vec3,
}

/// Sees the observed instants of a vehicle run.
pub trait VehicleRecorder {
    /// One instant.
    fn record(&mut self, f: &VehicleFrame<'_>) -> Result<(), RecordError>;
}

/// Records nothing.
pub struct NoVehicleRecorder;

impl VehicleRecorder for NoVehicleRecorder {
    fn record(&mut self, _: &VehicleFrame<'_>) -> Result<(), RecordError> {
        Ok(())
    }
}

/// What a vehicle run reports.
#[derive(Clone, Debug)]
pub struct VehicleReport {
    /// Law instants observed.
    pub steps: usize,
    /// Physics steps taken, take-off included.
    pub physics_steps: usize,
    /// Time simulating (s).
    pub wall_seconds: f64,
    /// When the law started (s after take-off began).
    pub law_start: f64,
    /// The core metrics over the law's run.
    pub metrics: Metrics,
    /// The outcome.
    pub outcome: Outcome,
    /// Final true positions (ENU, m).
    pub final_positions: Vec<Vec3>,
    /// Largest |estimated − true| neighbour distance after the law started (m).
    pub max_estimation_error: f64,
    /// Root mean square of that error (m).
    pub rms_estimation_error: f64,
    /// Vehicles whose autopilot fell back to hold for want of setpoints.
    pub offboard_lost: usize,
}

/// One vehicle of a run with everything that is its own: stepped alone
/// between events.
struct Lane<'a, L: Law<2>> {
    vehicle: Vehicle,
    agent: Agent<'a, L>,
    gimbal: Gimbal,
    /// Its sensors' stream.
    rng: Pcg64Mcg,
    scan: LidarScan,
    /// The tick since which it has hovered (at the start of the tick), while it has.
    hover_from: Option<u64>,
    /// What the observers see of it at a law instant.
    seen: Seen,
}

/// A vehicle's true state and command at a law instant, before it steps on.
struct Seen {
    command: Vec3,
    position: Vec3,
    velocity: Vec3,
    attitude: nalgebra::UnitQuaternion<f64>,
    mode: Mode,
}

/// The most physics ticks stepped between two looks at the clocks.
const MAX_CHUNK: usize = 64;

/// Formations of at least this many vehicles sense and step in parallel.
pub const PARALLEL_MIN_VEHICLES: usize = 8;

/// A periodic event of period `1/rate`, due at the first tick at or after
/// each multiple of its period.
#[derive(Clone, Copy, Debug)]
struct Every {
    period: f64,
    next: f64,
}

impl Every {
    fn new(rate: f64) -> Self {
        Every {
            period: 1.0 / rate,
            next: 0.0,
        }
    }

    /// Whether the event is due at `t` (without consuming it).
    #[inline]
    fn peek(&self, t: f64, h: f64) -> bool {
        t + 1e-9 * h >= self.next
    }

    #[inline]
    fn due(&mut self, t: f64, h: f64) -> bool {
        if t + 1e-9 * h >= self.next {
            let m = (t / self.period).floor() + 1.0;
            self.next = m * self.period;
            if self.next <= t + 1e-9 * h {
                self.next += self.period;
            }
            true
        } else {
            false
        }
    }
}

fn mix(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Runs a vehicle scenario: vehicles of `cfg.airframe` starting at rest at
/// `initial` (ENU, m), each with an agent running `law`, tracking `target`.
///
/// A formation of [`PARALLEL_MIN_VEHICLES`] or more runs its whole loop on
/// one of rayon's threads, so that the hand-off to the threads at each
/// event wakes no thread outside the pool.
pub fn run<T: TargetMotion<3>, L: Law<2>>(
    formation: &Formation,
    target: &T,
    law: &L,
    cfg: &WorldConfig,
    initial: &[Vec3],
    recorder: &mut (impl VehicleRecorder + Send),
) -> Result<VehicleReport, SimError> {
    if formation.len() >= PARALLEL_MIN_VEHICLES {
        rayon::scope(|_| run_here(formation, target, law, cfg, initial, recorder))
    } else {
        run_here(formation, target, law, cfg, initial, recorder)
    }
}

/// [`run`] on the calling thread.
fn run_here<T: TargetMotion<3>, L: Law<2>>(
    formation: &Formation,
    target: &T,
    law: &L,
    cfg: &WorldConfig,
    initial: &[Vec3],
    recorder: &mut impl VehicleRecorder,
) -> Result<VehicleReport, SimError> {
    let n = formation.len();
    if initial.len() != n {
        return Err(SimError::InitialPositions {
            expected: n,
            got: initial.len(),
        });
    }
    let h = 1.0 / cfg.physics_rate;
    let mut agent_cfg = cfg.agent;
    agent_cfg.shape = cfg.shape;
    if let Some(c) = cfg.camera {
        agent_cfg.camera = c;
    }
    // Every vehicle's body: the lanes of a group share it.
    let body = RigidBody::new(cfg.airframe.clone(), cfg.ground);
    let mut lanes: Vec<Lane<'_, L>> = initial
        .iter()
        .enumerate()
        .map(|(k, &p)| {
            let mut vehicle = Vehicle::new(
                cfg.airframe.clone(),
                cfg.params.clone(),
                cfg.position_rate,
                p,
                0.0,
                cfg.ground,
            );
            let s = vehicle.state;
            vehicle.autopilot.takeoff(0.0, &s, cfg.agent.altitude);
            Lane {
                vehicle,
                agent: Agent::new(k, formation, law, agent_cfg),
                gimbal: Gimbal::default(),
                rng: Pcg64Mcg::seed_from_u64(mix(cfg.seed, k as u64 + 1)),
                scan: LidarScan {
                    t: 0.0,
                    ranges: Vec::with_capacity(cfg.lidar.map_or(0, |l| l.beams)),
                },
                hover_from: None,
                seen: Seen {
                    command: Vec3::zeros(),
                    position: p,
                    velocity: Vec3::zeros(),
                    attitude: nalgebra::UnitQuaternion::identity(),
                    mode: Mode::Disarmed,
                },
            }
        })
        .collect();
    let mut wind_model = Wind::new(cfg.wind, cfg.seed);
    let rays = cfg.lidar.map(|l| RayTable::new(l.beams));
    let mut poses: Vec<Pose> = lanes
        .iter()
        .map(|l| Pose {
            position: l.vehicle.state.position,
            attitude: l.vehicle.state.attitude,
        })
        .collect();
    // Vehicles are stepped and sense in parallel from this many on; each
    // has its own stream, so the results do not depend on the thread count.
    let parallel = n >= PARALLEL_MIN_VEHICLES;
    let mut law_clock = Every::new(cfg.law_rate);
    let mut target_clock = Every::new(cfg.target_feed.rate);
    let mut lidar_clock = cfg.lidar.map(|l| Every::new(l.rate));
    let mut camera_clock = cfg.camera.map(|c| Every::new(c.rate));
    let mut metrics = Metrics::new(formation);
    let mut outcome = OutcomeTracker::new(cfg.duration, n);
    let lyapunov: Option<Lyapunov> = law.lyapunov();
    let mut positions = vec![Vec3::zeros(); n];
    let mut commands = vec![Vec3::zeros(); n];
    let mut attitudes = vec![nalgebra::UnitQuaternion::identity(); n];
    let mut velocities = vec![Vec3::zeros(); n];
    let mut modes = vec![Mode::Disarmed; n];
    let mut edge_d = vec![0.0; formation.edges().len()];
    let mut target_d = vec![0.0; n];
    let mut estimated = vec![f64::NAN; formation.half_edges().len()];
    let mut believed_target = vec![f64::NAN; n];
    let mut winds = [Vec3::zeros(); MAX_CHUNK];
    let mut law_start: Option<f64> = None;
    let mut steps = 0usize;
    let mut physics_steps = 0usize;
    let (mut est_max, mut est_sq, mut est_count) = (0.0f64, 0.0f64, 0usize);
    let start = Instant::now();
    let mut in_recorder = 0.0;
    let take_off_limit = 120.0;
    let mut tick: u64 = 0;
    let past_end = |t: f64, law_start: Option<f64>| match law_start {
        Some(t0) => t > t0 + cfg.duration + 0.5 * h,
        None => false,
    };
    loop {
        let t = tick as f64 * h;
        if past_end(t, law_start) {
            break;
        } else if law_start.is_none() && t > take_off_limit {
            return Err(SimError::NonFinite { t });
        }
        let wind = wind_model.step(h);
        for (p, l) in poses.iter_mut().zip(&lanes) {
            p.position = l.vehicle.state.position;
            p.attitude = l.vehicle.state.attitude;
        }
        let law_due = law_clock.due(t, h);
        let target_due = target_clock.due(t, h);
        let lidar_due = lidar_clock.as_mut().is_some_and(|c| c.due(t, h));
        let camera_due = camera_clock.as_mut().is_some_and(|c| c.due(t, h));
        let (xt, vt) = target.state(t);
        // Start the law once every vehicle hovers and has settled: at a law
        // instant after the tick from which all have hovered.
        if law_start.is_none() && law_due {
            let since = lanes.iter().try_fold(0u64, |m, l| l.hover_from.map(|f| m.max(f)));
            if let Some(s) = since {
                if tick > s && t >= s as f64 * h + cfg.settle {
                    law_start = Some(t);
                }
            }
        }
        let deciding = law_start.filter(|_| law_due);
        // The ticks up to the next event (vehicles do not interact between
        // events, so each is stepped through them alone), at most MAX_CHUNK.
        winds[0] = wind;
        let mut m = 1usize;
        while m < MAX_CHUNK {
            let tn = (tick + m as u64) as f64 * h;
            let event = law_clock.peek(tn, h)
                || target_clock.peek(tn, h)
                || lidar_clock.as_ref().is_some_and(|c| c.peek(tn, h))
                || camera_clock.as_ref().is_some_and(|c| c.peek(tn, h));
            if event || past_end(tn, law_start) || (law_start.is_none() && tn > take_off_limit) {
                break;
            }
            winds[m] = wind_model.step(h);
            m += 1;
        }
        let chunk = &winds[..m];
        let watch_hover = law_start.is_none();
        {
            let poses = &poses;
            // Each vehicle alone: its sensors, its law and gimbal, what the
            // observers see of it now, then its physics through the chunk.
            let visit = |k: usize, lane: &mut Lane<'_, L>| {
                let Lane {
                    vehicle: v,
                    agent,
                    gimbal,
                    rng,
                    scan,
                    seen,
                    ..
                } = lane;
                if law_due {
                    agent.on_own_state(OwnState {
                        t,
                        position: v.state.position,
                        velocity: v.state.velocity,
                        attitude: v.state.attitude,
                    });
                }
                if target_due {
                    agent.on_target(target_message(&cfg.target_feed, rng, t, xt, vt));
                }
                if lidar_due {
                    if let (Some(l), Some(rays)) = (&cfg.lidar, &rays) {
                        lidar_scan(l, rays, &cfg.shape, poses, k, rng, t, scan);
                        agent.on_lidar(scan);
                    }
                }
                match &cfg.camera {
                    Some(c) if camera_due => {
                        for j in formation.neighbour_ids(k) {
                            if let Some(det) =
                                camera_detect(c, &cfg.shape, poses, k, gimbal, j as usize, rng, t)
                            {
                                agent.on_camera(&det);
                            }
                        }
                    }
                    None if law_due => {
                        // No camera: the true neighbour positions, as if measured exactly.
                        for j in formation.neighbour_ids(k) {
                            agent.on_exact_fix(t, j as usize, poses[j as usize].position);
                        }
                    }
                    _ => {}
                }
                if law_due {
                    gimbal.command = agent.gimbal_command(gimbal.yaw);
                }
                if let Some(t0) = deciding {
                    seen.command = match agent.decide(t) {
                        Ok(u) => {
                            v.autopilot.set_velocity(t, u);
                            if v.autopilot.mode() == Mode::Hold && t == t0 {
                                let _ = v.autopilot.start_offboard(t);
                            }
                            u
                        }
                        Err(_) => Vec3::zeros(),
                    };
                    seen.position = v.state.position;
                    seen.velocity = v.state.velocity;
                    seen.attitude = v.state.attitude;
                    seen.mode = v.autopilot.mode();
                }
            };
            // Then the physics of a group of vehicles through the chunk: each
            // autopilot alone, the bodies in vector lanes when the group is
            // full (the same bits as one at a time).
            let advance = |group: &mut [Lane<'_, L>]| {
                for (j, &w) in chunk.iter().enumerate() {
                    let tj = (tick + j as u64) as f64 * h;
                    if let Ok(full) = <&mut [Lane<'_, L>; LANES]>::try_from(&mut *group) {
                        let states = full.each_ref().map(|l| l.vehicle.state);
                        let aps = full.each_mut().map(|l| &mut l.vehicle.autopilot);
                        let cmds = Autopilot::update_lanes(aps, tj, h, &states);
                        body.step_lanes(full.each_mut().map(|l| &mut l.vehicle.state), &cmds, w, h);
                    } else {
                        for l in group.iter_mut() {
                            l.vehicle.step(tj, h, w);
                        }
                    }
                    for l in group.iter_mut() {
                        if let Some(c) = &cfg.camera {
                            l.gimbal.step(h, c.gimbal_rate);
                        }
                        if watch_hover {
                            if l.vehicle.autopilot.mode() != Mode::Hold {
                                l.hover_from = None;
                            } else if l.hover_from.is_none() {
                                l.hover_from = Some(tick + j as u64 + 1);
                            }
                        }
                    }
                }
            };
            if parallel {
                lanes.par_chunks_mut(LANES).enumerate().for_each(|(g, group)| {
                    for (i, l) in group.iter_mut().enumerate() {
                        visit(g * LANES + i, l);
                    }
                    advance(group);
                });
            } else {
                for (g, group) in lanes.chunks_mut(LANES).enumerate() {
                    for (i, l) in group.iter_mut().enumerate() {
                        visit(g * LANES + i, l);
                    }
                    advance(group);
                }
            }
        }
        if let Some(t0) = deciding {
            // Observe the true state at t (the lanes kept it before stepping).
            let tr = t - t0;
            for (k, l) in lanes.iter().enumerate() {
                positions[k] = l.seen.position;
                attitudes[k] = l.seen.attitude;
                velocities[k] = l.seen.velocity;
                modes[k] = l.seen.mode;
                commands[k] = l.seen.command;
                target_d[k] = (positions[k] - xt).norm();
            }
            for (d, e) in edge_d.iter_mut().zip(formation.edges()) {
                *d = (positions[e.a] - positions[e.b]).norm();
            }
            for (k, l) in lanes.iter().enumerate() {
                believed_target[k] = l.agent.target_distance(t);
                for (slot, he) in formation.span(k, k + 1).enumerate() {
                    let j = formation.neighbour_ids(k).get(slot) as usize;
                    let est = l.agent.estimated_distance(slot);
                    estimated[he] = est;
                    if est.is_finite() {
                        let err = (est - (positions[k] - positions[j]).norm()).abs();
                        est_max = est_max.max(err);
                        est_sq += err * err;
                        est_count += 1;
                    }
                }
            }
            let last = tr + h > cfg.duration;
            let w = lyapunov
                .as_ref()
                .and_then(|l| l.value(formation, &positions, &xt));
            let frame = Frame {
                t: tr,
                positions: &positions,
                commands: &commands,
                target_position: xt,
                target_velocity: vt,
                edge_distances: EdgeDistances::Given(&edge_d),
                target_distances: TargetDistances::Given(&target_d),
                lyapunov: w,
                full: true,
                applied: !last,
                measured: Some(Measured {
                    target_distances: &believed_target,
                    neighbour_distances: &estimated,
                }),
            };
            metrics.observe(formation, &frame);
            if let Some(t) = metrics.non_finite_at() {
                return Err(SimError::NonFinite { t: t + t0 });
            }
            outcome.observe(formation, tr, &edge_d, &target_d);
            let r0 = Instant::now();
            recorder.record(&VehicleFrame {
                frame: &frame,
                time: t,
                law_start: t0,
                velocities: &velocities,
                modes: &modes,
                estimated: &estimated,
                attitudes: &attitudes,
                wind,
            })?;
            in_recorder += r0.elapsed().as_secs_f64();
            steps += 1;
        }
        physics_steps += m;
        tick += m as u64;
    }
    let wall_seconds = (start.elapsed().as_secs_f64() - in_recorder).max(0.0);
    Ok(VehicleReport {
        steps,
        physics_steps,
        wall_seconds,
        law_start: law_start.unwrap_or(f64::NAN),
        metrics,
        outcome: outcome.outcome(),
        final_positions: lanes.iter().map(|l| l.vehicle.state.position).collect(),
        max_estimation_error: est_max,
        rms_estimation_error: if est_count > 0 {
            (est_sq / est_count as f64).sqrt()
        } else {
            0.0
        },
        offboard_lost: lanes
            .iter()
            .filter(|l| l.vehicle.autopilot.offboard_lost_at().is_some())
            .count(),
    })
}

/// The paper's two laws, as one type: a vehicle run of either is compiled
/// once, in this crate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PaperLaw {
    /// Eq. (blf_control).
    Blf(cordon_core::law::Blf),
    /// Eq. (qlf_control).
    Qlf(cordon_core::law::Qlf),
    /// Eq. (blf_control) with the sampled-data safe filter ([`cordon_core::safe`]).
    SafeBlf(cordon_core::safe::Safe<cordon_core::law::Blf>),
    /// Eq. (qlf_control) with the sampled-data safe filter.
    SafeQlf(cordon_core::safe::Safe<cordon_core::law::Qlf>),
}

impl Law<2> for PaperLaw {
    #[inline]
    fn command(&self, obs: &cordon_core::law::Observation<'_, 2>) -> cordon_core::Vec2 {
        match self {
            PaperLaw::Blf(l) => l.command(obs),
            PaperLaw::Qlf(l) => l.command(obs),
            PaperLaw::SafeBlf(l) => l.command(obs),
            PaperLaw::SafeQlf(l) => l.command(obs),
        }
    }

    fn lyapunov(&self) -> Option<Lyapunov> {
        match self {
            PaperLaw::Blf(l) => Law::<2>::lyapunov(l),
            PaperLaw::Qlf(l) => Law::<2>::lyapunov(l),
            PaperLaw::SafeBlf(l) => Law::<2>::lyapunov(l),
            PaperLaw::SafeQlf(l) => Law::<2>::lyapunov(l),
        }
    }

    fn name(&self) -> &'static str {
        match self {
            PaperLaw::Blf(l) => Law::<2>::name(l),
            PaperLaw::Qlf(l) => Law::<2>::name(l),
            PaperLaw::SafeBlf(l) => Law::<2>::name(l),
            PaperLaw::SafeQlf(l) => Law::<2>::name(l),
        }
    }
}

impl VehicleRecorder for &mut (dyn VehicleRecorder + Send) {
    fn record(&mut self, f: &VehicleFrame<'_>) -> Result<(), RecordError> {
        (**self).record(f)
    }
}

/// [`run`] with one of the paper's laws and a scenario target.
pub fn run_paper(
    formation: &Formation,
    target: &cordon_core::target::Target<3>,
    law: &PaperLaw,
    cfg: &WorldConfig,
    initial: &[Vec3],
    mut recorder: &mut (dyn VehicleRecorder + Send),
) -> Result<VehicleReport, SimError> {
    run(formation, target, law, cfg, initial, &mut recorder)
}
