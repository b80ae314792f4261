//! The agent-side unit: what runs on board each vehicle.
//!
//! An [`Agent`] is fed measurements as they arrive (its own state from its
//! autopilot, the target's state, its lidar scans and its camera's marker
//! detections), keeps one [`NeighbourFilter`] per graph neighbour, and at
//! each control instant hands the same [`Law`] the kinematic simulator uses
//! an [`Observation`] built from its own estimates only, in the horizontal
//! plane. Its output is a velocity setpoint: the law's command saturated to
//! `u_max` horizontally, and `k_z (h − z)` (at most `max_climb`) vertically
//! to hold the altitude `h`. It also says where its gimbal should look.
//!
//! The same code runs inside `cordon run` (fed by simulated sensors) and
//! on a vehicle (fed by messages): nothing here reads global state.

use cordon_core::dynamics::saturate;
use cordon_core::formation::{EdgeBounds, Formation, NeighbourIds};
use cordon_core::law::{Law, NeighbourObservation, Observation};
use cordon_core::Vec2;
use nalgebra::UnitQuaternion;
use std::collections::VecDeque;

use crate::estimator::{clusters, Cluster, EstimatorConfig, NeighbourFilter};
use crate::frames::{wrap_pi, yaw_of, Vec3};
use crate::sensors::{detection_to_local, BodyShape, CameraConfig, LidarScan, MarkerDetection, TargetState};

/// Own states an agent keeps (about 2 s at the paper's 60 Hz), so that a
/// measurement that arrives late is placed where the vehicle was.
pub const HISTORY: usize = 128;

/// What an agent is configured with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentConfig {
    /// Hold altitude h (m, ENU z).
    pub altitude: f64,
    /// Altitude gain k_z (1/s), > 0.
    pub altitude_gain: f64,
    /// Largest vertical setpoint (m/s), > 0.
    pub max_climb: f64,
    /// Horizontal speed bound u_max (m/s), > 0.
    pub max_speed: f64,
    /// The neighbour filters' parameters.
    pub estimator: EstimatorConfig,
    /// The own camera (its mount and error model).
    pub camera: CameraConfig,
    /// The vehicles' shape (what the lidar sees, where the markers are).
    pub shape: BodyShape,
    /// Range jump that splits lidar clusters (m).
    pub cluster_jump: f64,
    /// Largest bearing difference for a lidar cluster to be a neighbour (rad).
    pub bearing_gate: f64,
}

impl AgentConfig {
    /// Defaults for a vehicle holding `altitude` (m) at speed bound `max_speed` (m/s).
    pub fn new(altitude: f64, max_speed: f64) -> Self {
        AgentConfig {
            altitude,
            altitude_gain: 1.0,
            max_climb: 1.0,
            max_speed,
            estimator: EstimatorConfig::default(),
            camera: CameraConfig::default(),
            shape: BodyShape::default(),
            cluster_jump: 0.3,
            bearing_gate: 15f64.to_radians(),
        }
    }
}

/// The agent's own state as its autopilot reports it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnState {
    /// Time (s).
    pub t: f64,
    /// Position, ENU (m).
    pub position: Vec3,
    /// Velocity, ENU (m/s).
    pub velocity: Vec3,
    /// Attitude, FLU to ENU.
    pub attitude: UnitQuaternion<f64>,
}

/// Why an agent cannot decide yet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NotReady {
    /// No state from the autopilot yet.
    OwnState,
    /// No target state yet.
    Target,
    /// A neighbour has never been measured (its index in the formation).
    Neighbour(usize),
}

/// One vehicle's agent.
pub struct Agent<'a, L> {
    index: usize,
    formation: &'a Formation,
    law: &'a L,
    cfg: AgentConfig,
    filters: Vec<NeighbourFilter>,
    own: Option<OwnState>,
    /// Recent own states, oldest first, for measurements that arrive late.
    history: VecDeque<OwnState>,
    target: Option<TargetState>,
    scratch: Vec<NeighbourObservation<2>>,
    clusters: Vec<Cluster>,
    /// The narrowest bound width of its edges (m; infinite without edges).
    width: f64,
}

const PLACEHOLDER: EdgeBounds = EdgeBounds {
    desired: 1.0,
    lower: 0.5,
    upper: 2.0,
};

impl<'a, L: Law<2>> Agent<'a, L> {
    /// The agent of vehicle `index` of `formation`, running `law`.
    pub fn new(index: usize, formation: &'a Formation, law: &'a L, cfg: AgentConfig) -> Self {
        let degree = formation.neighbour_ids(index).len();
        Agent {
            index,
            formation,
            law,
            cfg,
            filters: vec![NeighbourFilter::default(); degree],
            own: None,
            history: VecDeque::with_capacity(HISTORY),
            target: None,
            scratch: vec![
                NeighbourObservation {
                    offset: Vec2::zeros(),
                    bounds: PLACEHOLDER,
                };
                degree
            ],
            clusters: Vec::with_capacity(16),
            width: {
                let table = formation.bound_table();
                formation
                    .neighbour_bound_ids(index)
                    .map(|b| table[b as usize].upper - table[b as usize].lower)
                    .fold(f64::INFINITY, f64::min)
            },
        }
    }

    /// The vehicle's index.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Its configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// The neighbours' indices, in the order of [`Self::filters`].
    pub fn neighbours(&self) -> NeighbourIds<'_> {
        self.formation.neighbour_ids(self.index)
    }

    /// The neighbour filters.
    pub fn filters(&self) -> &[NeighbourFilter] {
        &self.filters
    }

    /// The last own state received.
    pub fn own(&self) -> Option<&OwnState> {
        self.own.as_ref()
    }

    /// Its own state from the autopilot. States are kept for
    /// [`HISTORY`] samples so that a measurement taken before the latest
    /// state is placed where the vehicle was when it was taken; a state
    /// older than the latest by up to 0.5 s is ignored (a reordered
    /// message), and one older by more starts the history again (a
    /// restarted autopilot).
    pub fn on_own_state(&mut self, s: OwnState) {
        match self.history.back() {
            Some(last) if s.t <= last.t && s.t >= last.t - 0.5 => {
                if s.t == last.t {
                    self.own = Some(s);
                }
                return;
            }
            Some(last) if s.t < last.t => self.history.clear(),
            _ => {}
        }
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(s);
        self.own = Some(s);
    }

    /// Its own state at `t` (s): the latest state for `t` at or after it;
    /// for an earlier `t`, positions and velocities interpolated linearly
    /// between the two states around it and the attitude of the nearer one
    /// (the oldest state kept for a `t` before it). `None` before any state.
    pub fn own_at(&self, t: f64) -> Option<OwnState> {
        let latest = self.own?;
        if t >= latest.t {
            return Some(latest);
        }
        let after = self.history.partition_point(|s| s.t <= t);
        if after == 0 {
            return self.history.front().copied().or(Some(latest));
        }
        let a = self.history[after - 1];
        let Some(&b) = self.history.get(after) else {
            return Some(a);
        };
        let w = ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0);
        Some(OwnState {
            t,
            position: a.position.lerp(&b.position, w),
            velocity: a.velocity.lerp(&b.velocity, w),
            attitude: if w < 0.5 { a.attitude } else { b.attitude },
        })
    }

    /// A target state message.
    pub fn on_target(&mut self, s: TargetState) {
        self.target = Some(s);
    }

    /// A lidar scan: clusters matched to started neighbour estimates by
    /// bearing (nearest within the gate) update them.
    pub fn on_lidar(&mut self, scan: &LidarScan) {
        let Some(own) = self.own_at(scan.t) else {
            return;
        };
        clusters(&scan.ranges, self.cfg.cluster_jump, &mut self.clusters);
        let yaw = yaw_of(&own.attitude);
        for c in &self.clusters {
            let beta = wrap_pi(yaw + c.bearing);
            let rho = c.range + self.cfg.shape.body_radius;
            let mut best: Option<(usize, f64)> = None;
            for (i, f) in self.filters.iter().enumerate() {
                if !f.started() {
                    continue;
                }
                let r = f.position() - own.position;
                let db = wrap_pi(r.y.atan2(r.x) - beta).abs();
                if db < self.cfg.bearing_gate && best.is_none_or(|(_, b)| db < b) {
                    best = Some((i, db));
                }
            }
            if let Some((i, _)) = best {
                self.filters[i].update_range_bearing(&self.cfg.estimator, scan.t, own.position, rho, beta);
            }
        }
    }

    /// A marker detection by its camera (the marker names the neighbour).
    pub fn on_camera(&mut self, det: &MarkerDetection) {
        let Some(own) = self.own_at(det.t) else {
            return;
        };
        let Some(slot) = self.neighbours().iter().position(|j| j as usize == det.marker) else {
            return;
        };
        let rel = detection_to_local(
            det,
            &own.attitude,
            self.cfg.camera.mount,
            self.cfg.shape.marker_offset,
        );
        let d = det.position.norm();
        let (s_lat, s_depth) = self.cfg.camera.sigmas(d);
        let sigma = s_lat.max(s_depth);
        self.filters[slot].update_position(&self.cfg.estimator, det.t, own.position + rel, sigma);
    }

    /// Where the gimbal should point, as a yaw relative to the body (rad),
    /// given where it points now (`current`): while a neighbour has never
    /// been measured, half a radian on from `current` at each call (a sweep
    /// that finds it); then at the neighbour whose estimate is least certain.
    pub fn gimbal_command(&self, current: f64) -> f64 {
        let Some(own) = self.own else {
            return current;
        };
        // A neighbour never measured yet: sweep until the camera finds it.
        if self.filters.iter().any(|f| !f.started()) {
            return wrap_pi(current + 0.5);
        }
        let pick = self
            .filters
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.position_sigma().total_cmp(&b.1.position_sigma()));
        match pick {
            Some((_, f)) => {
                let r = f.position() - own.position;
                wrap_pi(r.y.atan2(r.x) - yaw_of(&own.attitude))
            }
            None => wrap_pi(current + 0.5),
        }
    }

    /// The estimated distance (m) to each neighbour at the filters' time
    /// (NaN before a neighbour's first measurement).
    pub fn estimated_distance(&self, slot: usize) -> f64 {
        match (self.own, self.filters.get(slot)) {
            (Some(own), Some(f)) if f.started() => (f.position() - own.position).norm(),
            _ => f64::NAN,
        }
    }

    /// The distance to the target (m) this agent sees at `t` (s): from its
    /// own state to the target's last message moved on by its velocity
    /// (NaN before both are known).
    pub fn target_distance(&self, t: f64) -> f64 {
        match (self.own, self.target) {
            (Some(own), Some(tg)) => {
                (own.position - (tg.position + tg.velocity * (t - tg.t).max(0.0))).norm()
            }
            _ => f64::NAN,
        }
    }

    /// The velocity setpoint (ENU, m/s) at `t` (s), from the law on this
    /// agent's own observation: [`Self::decide_ahead`] with no lead.
    pub fn decide(&mut self, t: f64) -> Result<Vec3, NotReady> {
        self.decide_ahead(t, 0.0)
    }

    /// The velocity setpoint (ENU, m/s) decided at `t` (s) for the
    /// moment it takes effect, `t + lead` (`lead` ≥ 0 s: how long the
    /// setpoint takes to reach the autopilot). The law is handed the
    /// observation predicted to `t + lead`: its own horizontal position
    /// moved on from its latest state (taken at `t_s`) by that state's
    /// velocity, `p + v (t + lead − t_s)`; each neighbour's estimate moved
    /// on by its filter's motion model ([`NeighbourFilter::position_at`]);
    /// the target moved on by its velocity. Measurements and own states
    /// that arrive late are thereby used for the present, not the past, and
    /// the setpoint's own delay is allowed for: a Smith-predictor-like
    /// compensation of the link's latency. With a lead of zero and a state
    /// taken at `t`, nothing is moved on and this is the plain law.
    pub fn decide_ahead(&mut self, t: f64, lead: f64) -> Result<Vec3, NotReady> {
        let own = self.own.ok_or(NotReady::OwnState)?;
        let target = self.target.ok_or(NotReady::Target)?;
        let ids = self.formation.neighbour_ids(self.index);
        let mut bound_ids = self.formation.neighbour_bound_ids(self.index);
        let table = self.formation.bound_table();
        let lead = lead.max(0.0);
        let at = t + lead;
        let ahead = (at - own.t).max(0.0);
        let here = if ahead > 0.0 {
            let mut p = own.position;
            p.x += own.velocity.x * ahead;
            p.y += own.velocity.y * ahead;
            p
        } else {
            own.position
        };
        let mut margin = f64::INFINITY;
        for (slot, f) in self.filters.iter_mut().enumerate() {
            if !f.started() {
                return Err(NotReady::Neighbour(ids.get(slot) as usize));
            }
            f.predict(&self.cfg.estimator, t);
            let offset = here - f.position_at(&self.cfg.estimator, at);
            let b = &table[bound_ids.next().expect("one bound per neighbour") as usize];
            let d = offset.xy().norm();
            margin = margin.min(d - b.lower).min(b.upper - d);
            self.scratch[slot] = NeighbourObservation {
                offset: Vec2::new(offset.x, offset.y),
                bounds: *b,
            };
        }
        // The target moves on between its message and now.
        let xt = target.position + target.velocity * (at - target.t).max(0.0);
        let to_target = here - xt;
        let obs = Observation {
            to_target: Vec2::new(to_target.x, to_target.y),
            target_velocity: Vec2::new(target.velocity.x, target.velocity.y),
            standoff: self.formation.standoffs()[self.index],
            neighbours: &self.scratch,
            obstacles: &[],
        };
        // The latency the command is decided across is `ahead`: the age of
        // its own state at the moment the command takes effect.
        let u = saturate(self.law.command(&obs), self.speed_limit(ahead, margin));
        let vz = (self.cfg.altitude_gain * (self.cfg.altitude - own.position.z))
            .clamp(-self.cfg.max_climb, self.cfg.max_climb);
        Ok(Vec3::new(u.x, u.y, vz))
    }
}

impl<L> Agent<'_, L> {
    /// The horizontal speed bound (m/s) for a command decided across a
    /// latency of `latency` s (from the own state it is built on to the
    /// moment it takes effect), with `margin` (m) the least distance of an
    /// edge's predicted length to its nearer bound: `u_max`, and at most
    /// `max(m, w / 10) / (4 L)`, `w` the narrowest bound width
    /// `d_max − d_min` of this agent's edges.
    ///
    /// Two neighbours that both keep to it change their distance by at most
    /// `2 u L = m / 2` over the latency, however their commands turn within
    /// it: what the law cannot see yet, half the margin absorbs, and the
    /// closer an edge is to a bound the slower the agent goes. (The floor
    /// `w / 10` lets an agent outside its bounds move back in.) With no
    /// latency (a state taken at the decision, as inside `cordon run`) it
    /// is `u_max`.
    pub fn speed_limit(&self, latency: f64, margin: f64) -> f64 {
        if latency <= 0.0 || self.width.is_infinite() {
            return self.cfg.max_speed;
        }
        let m = margin.max(0.1 * self.width);
        self.cfg.max_speed.min(m / (4.0 * latency))
    }
}

impl<L: Law<2>> Agent<'_, L> {
    /// A neighbour's position known exactly (ENU, m) at `t` (s): for runs
    /// without a camera.
    pub fn on_exact_fix(&mut self, t: f64, neighbour: usize, position: Vec3) {
        if let Some(slot) = self.neighbours().iter().position(|j| j as usize == neighbour) {
            self.filters[slot].set_exact(t, position);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cordon_core::formation::Edge;
    use cordon_core::law::Blf;

    fn state(t: f64, x: f64) -> OwnState {
        OwnState {
            t,
            position: Vec3::new(x, 0.0, 4.0),
            velocity: Vec3::new(1.0, 0.0, 0.0),
            attitude: UnitQuaternion::identity(),
        }
    }

    #[test]
    fn own_states_are_looked_up_at_a_late_measurements_time_and_reordered_ones_ignored() {
        let f = Formation::new(
            vec![2.0; 2],
            vec![Edge {
                a: 0,
                b: 1,
                bounds: EdgeBounds::new(2.0, 1.5, 2.5).unwrap(),
            }],
        )
        .unwrap();
        let law = Blf::new(0.1, 0.1);
        let mut a = Agent::new(0, &f, &law, AgentConfig::new(4.0, 1.0));
        assert!(a.own_at(0.0).is_none());
        for k in 0..5 {
            a.on_own_state(state(0.1 * k as f64, 0.1 * k as f64));
        }
        // A message sent at 0.15 s that arrives after the one of 0.4 s.
        a.on_own_state(state(0.15, 7.0));
        assert_eq!(a.own().unwrap().t, 0.4);
        let mid = a.own_at(0.25).unwrap();
        assert!((mid.position.x - 0.25).abs() < 1e-12, "{}", mid.position.x);
        assert_eq!(a.own_at(1.0).unwrap().position.x, 0.4);
        assert_eq!(a.own_at(-3.0).unwrap().position.x, 0.0);
        // A restarted autopilot: its clock starts again, and so does the history.
        a.on_own_state(state(2.0, 2.0));
        a.on_own_state(state(0.01, 9.0));
        assert_eq!(a.own_at(0.005).unwrap().position.x, 9.0);
    }

    fn pair(lower: f64, upper: f64) -> Formation {
        Formation::new(
            vec![2.0; 2],
            vec![Edge {
                a: 0,
                b: 1,
                bounds: EdgeBounds::new((lower + upper) / 2.0, lower, upper).unwrap(),
            }],
        )
        .unwrap()
    }

    #[test]
    fn a_command_across_a_latency_covers_at_most_a_quarter_of_the_margin_per_latency() {
        let f = pair(0.5, 1.2);
        let law = Blf::new(0.1, 0.1);
        let a = Agent::new(0, &f, &law, AgentConfig::new(4.0, 1.0));
        assert_eq!(a.speed_limit(0.0, 0.35), 1.0);
        assert_eq!(a.speed_limit(0.05, 0.35), 1.0);
        // At the middle of the 0.7 m band (0.35 m from each bound), 0.5 s
        // of latency: 0.175 m/s; 0.1 m from a bound, 0.05 m/s.
        let close = |x: f64, y: f64| (x - y).abs() < 1e-12;
        assert!(
            close(a.speed_limit(0.5, 0.35), 0.175),
            "{}",
            a.speed_limit(0.5, 0.35)
        );
        assert!(
            close(a.speed_limit(0.5, 0.1), 0.05),
            "{}",
            a.speed_limit(0.5, 0.1)
        );
        // Outside the bounds, a tenth of the band still moves it back.
        assert!(
            close(a.speed_limit(0.5, -0.2), 0.035),
            "{}",
            a.speed_limit(0.5, -0.2)
        );
    }

    /// An own state 0.3 s old and a lead of 0.2 s: the law is handed the
    /// observation of 0.5 s after that state, the same command as an agent
    /// whose state was taken there and then.
    #[test]
    fn a_late_own_state_and_the_setpoints_lead_are_predicted_to_when_the_command_acts() {
        let f = pair(0.1, 100.0);
        let law = Blf::new(0.1, 0.1);
        let cfg = AgentConfig::new(4.0, 1.0);
        let target = TargetState {
            t: 0.0,
            position: Vec3::new(5.0, 5.0, 4.0),
            velocity: Vec3::new(0.2, 0.0, 0.0),
        };
        let neighbour = Vec3::new(2.0, 1.0, 4.0);
        let run = |s: OwnState, t: f64, lead: f64| {
            let mut a = Agent::new(0, &f, &law, cfg);
            a.on_own_state(s);
            a.on_target(target);
            a.on_exact_fix(0.0, 1, neighbour);
            a.decide_ahead(t, lead).unwrap()
        };
        let late = run(state(0.0, 0.0), 0.3, 0.2);
        let there = run(state(0.5, 0.5), 0.5, 0.0);
        assert!((late - there).norm() < 1e-12, "{late} against {there}");
        let unpredicted = run(state(0.5, 0.0), 0.5, 0.0);
        assert!(
            (late - unpredicted).norm() > 1e-3,
            "the prediction changed nothing"
        );
    }
}
