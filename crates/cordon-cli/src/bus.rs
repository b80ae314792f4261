//! What `cordon world`, `cordon agent` and the log say to each other
//! besides MAVLink: the key expressions and message layouts of the data bus
//! (Zenoh with the `zenoh` feature; docs/bus.md).
//!
//! Every message is one JSON object. Positions and velocities are ENU
//! (x east, y north, z up; m and m/s), attitudes are FLU-to-ENU unit
//! quaternions `[w, x, y, z]`, and every `t` is the world's simulation time
//! in seconds, the clock the autopilot's `time_boot_ms` counts (so an agent
//! compares a message's age with its own clock, at any `--speed`).
//!
//! Keys, under a prefix (`cordon` by default), vehicles named by their
//! scenario ids:
//!
//! | key | from | message |
//! |---|---|---|
//! | `PREFIX/world/truth` | world | [`Truth`], at the law's rate |
//! | `PREFIX/vehicle/ID/target` | world | [`TargetMsg`], the target as this vehicle receives it |
//! | `PREFIX/vehicle/ID/lidar` | world | [`LidarMsg`], one scan |
//! | `PREFIX/vehicle/ID/camera` | world | [`CameraMsg`], one frame's marker detections |
//! | `PREFIX/agent/ID/gimbal` | agent | [`GimbalMsg`], where its gimbal should look |
//! | `PREFIX/agent/ID/state` | agent | [`AgentMsg`], its state, setpoint and estimates |

use cordon_vehicle::agent::OwnState;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::sensors::{LidarScan, MarkerDetection, TargetState};
use nalgebra::{Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// The default key prefix.
pub const DEFAULT_PREFIX: &str = "cordon";

/// The key expressions under one prefix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// Keys under `prefix`: one or more non-empty chunks separated by `/`,
    /// without the wildcards `*`, `$`, `?`, `#`.
    pub fn new(prefix: &str) -> Result<Self, String> {
        let bad = prefix.is_empty()
            || prefix.split('/').any(|c| c.is_empty())
            || prefix
                .chars()
                .any(|c| matches!(c, '*' | '$' | '?' | '#') || c.is_whitespace());
        if bad {
            return Err(format!(
                "bus prefix {prefix:?}: must be chunks separated by '/', none empty, without '*', '$', '?', '#' or spaces"
            ));
        }
        Ok(Keys {
            prefix: prefix.to_string(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Every key under the prefix (`PREFIX/**`).
    pub fn all(&self) -> String {
        format!("{}/**", self.prefix)
    }

    /// The world's ground truth.
    pub fn truth(&self) -> String {
        format!("{}/world/truth", self.prefix)
    }

    /// Vehicle `id`'s target feed.
    pub fn target(&self, id: &str) -> String {
        format!("{}/vehicle/{id}/target", self.prefix)
    }

    /// Vehicle `id`'s lidar.
    pub fn lidar(&self, id: &str) -> String {
        format!("{}/vehicle/{id}/lidar", self.prefix)
    }

    /// Vehicle `id`'s camera.
    pub fn camera(&self, id: &str) -> String {
        format!("{}/vehicle/{id}/camera", self.prefix)
    }

    /// Agent `id`'s gimbal command.
    pub fn gimbal(&self, id: &str) -> String {
        format!("{}/agent/{id}/gimbal", self.prefix)
    }

    /// Agent `id`'s state.
    pub fn agent(&self, id: &str) -> String {
        format!("{}/agent/{id}/state", self.prefix)
    }

    /// What a key is: `(kind, id)`, the id empty for the truth; `None` for a
    /// key not under this prefix or not one of the above.
    pub fn parse<'k>(&self, key: &'k str) -> Option<(Topic, &'k str)> {
        let rest = key.strip_prefix(self.prefix.as_str())?.strip_prefix('/')?;
        if rest == "world/truth" {
            return Some((Topic::Truth, ""));
        }
        let (head, rest) = rest.split_once('/')?;
        let (id, leaf) = rest.rsplit_once('/')?;
        if id.is_empty() {
            return None;
        }
        let kind = match (head, leaf) {
            ("vehicle", "target") => Topic::Target,
            ("vehicle", "lidar") => Topic::Lidar,
            ("vehicle", "camera") => Topic::Camera,
            ("agent", "gimbal") => Topic::Gimbal,
            ("agent", "state") => Topic::Agent,
            _ => return None,
        };
        Some((kind, id))
    }
}

/// The kinds of message on the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Topic {
    /// [`Truth`].
    Truth,
    /// [`TargetMsg`].
    Target,
    /// [`LidarMsg`].
    Lidar,
    /// [`CameraMsg`].
    Camera,
    /// [`GimbalMsg`].
    Gimbal,
    /// [`AgentMsg`].
    Agent,
}

fn v3(v: Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn q4(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.quaternion();
    [c.w, c.i, c.j, c.k]
}

/// A unit quaternion from `[w, x, y, z]` (normalised; identity if degenerate).
pub fn quaternion(q: [f64; 4]) -> UnitQuaternion<f64> {
    let c = Quaternion::new(q[0], q[1], q[2], q[3]);
    if c.norm() > 1e-9 && c.norm().is_finite() {
        UnitQuaternion::from_quaternion(c)
    } else {
        UnitQuaternion::identity()
    }
}

/// One vehicle in [`Truth`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleTruth {
    /// Scenario id.
    pub id: String,
    /// Position (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Attitude, FLU to ENU, `[w, x, y, z]`.
    pub attitude: [f64; 4],
    /// The autopilot's mode: `disarmed`, `takeoff`, `hold` or `offboard`.
    pub mode: String,
}

/// The world's ground truth at one instant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// Simulation time (s).
    pub t: f64,
    /// The target's position (m).
    pub target_position: [f64; 3],
    /// The target's velocity (m/s).
    pub target_velocity: [f64; 3],
    /// Every vehicle, in scenario order.
    pub vehicles: Vec<VehicleTruth>,
    /// The wind (m/s).
    pub wind: [f64; 3],
}

/// The target's state as one vehicle receives it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetMsg {
    /// When it was true (s).
    pub t: f64,
    /// Position (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
}

impl From<&TargetState> for TargetMsg {
    fn from(s: &TargetState) -> Self {
        TargetMsg {
            t: s.t,
            position: v3(s.position),
            velocity: v3(s.velocity),
        }
    }
}

impl From<&TargetMsg> for TargetState {
    fn from(m: &TargetMsg) -> Self {
        TargetState {
            t: m.t,
            position: m.position.into(),
            velocity: m.velocity.into(),
        }
    }
}

/// One lidar scan: ray `i` at angle `i · 2π / ranges.len()` from the
/// body's x axis (forward), counter-clockwise; `null` where nothing returned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LidarMsg {
    /// Time of the scan (s).
    pub t: f64,
    /// Range per ray (m), or `null`.
    pub ranges: Vec<Option<f64>>,
}

impl From<&LidarScan> for LidarMsg {
    fn from(s: &LidarScan) -> Self {
        LidarMsg {
            t: s.t,
            ranges: s.ranges.iter().map(|&r| r.is_finite().then_some(r)).collect(),
        }
    }
}

impl LidarMsg {
    /// Into `scan`, reusing its buffer (`null` as infinity).
    pub fn fill(&self, scan: &mut LidarScan) {
        scan.t = self.t;
        scan.ranges.clear();
        scan.ranges
            .extend(self.ranges.iter().map(|r| r.unwrap_or(f64::INFINITY)));
    }
}

/// One marker seen by the camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The id of the vehicle the marker is on.
    pub marker: String,
    /// The marker in the camera's optical frame (x right, y down, z along
    /// the optical axis; m).
    pub position: [f64; 3],
    /// The gimbal's roll relative to the body, as its encoders read it (rad).
    pub gimbal_roll: f64,
    /// Its pitch (rad).
    pub gimbal_pitch: f64,
    /// Its yaw (rad).
    pub gimbal_yaw: f64,
}

/// One camera frame's detections.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraMsg {
    /// Time of the frame (s).
    pub t: f64,
    /// The gimbal's yaw relative to the body at the frame, as its encoder
    /// reads it (rad), whether or not a marker was seen.
    pub gimbal_yaw: f64,
    /// The markers seen (possibly none).
    pub detections: Vec<Detection>,
}

impl CameraMsg {
    /// The detections as the estimator takes them, the markers' ids looked
    /// up in `ids` (unknown ids are skipped).
    pub fn detections<'a>(&'a self, ids: &'a [String]) -> impl Iterator<Item = MarkerDetection> + 'a {
        self.detections.iter().filter_map(move |d| {
            let marker = ids.iter().position(|i| *i == d.marker)?;
            Some(MarkerDetection {
                t: self.t,
                marker,
                position: d.position.into(),
                gimbal_roll: d.gimbal_roll,
                gimbal_pitch: d.gimbal_pitch,
                gimbal_yaw: d.gimbal_yaw,
            })
        })
    }
}

impl Detection {
    /// A detection of the estimator's, the marker named by `ids`.
    pub fn of(d: &MarkerDetection, ids: &[String]) -> Self {
        Detection {
            marker: ids[d.marker].clone(),
            position: v3(d.position),
            gimbal_roll: d.gimbal_roll,
            gimbal_pitch: d.gimbal_pitch,
            gimbal_yaw: d.gimbal_yaw,
        }
    }
}

/// Where an agent wants its gimbal to look.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GimbalMsg {
    /// When (s).
    pub t: f64,
    /// Yaw relative to the body (rad).
    pub yaw: f64,
}

/// One neighbour as an agent estimates it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The neighbour's id.
    pub neighbour: String,
    /// Estimated distance (m), `null` before its first measurement.
    pub distance: Option<f64>,
}

/// What an agent is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentPhase {
    /// Arming and switching to OFFBOARD.
    Starting,
    /// Climbing to the hold altitude.
    Climbing,
    /// Running the law.
    Law,
    /// In a failsafe: see [`AgentMsg::failsafe`].
    Failsafe,
}

/// An agent's state at one of its law instants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentMsg {
    /// Its clock (s).
    pub t: f64,
    /// What it is doing.
    pub phase: AgentPhase,
    /// When its law started (s), once it has.
    pub law_start: Option<f64>,
    /// Its own position, from its autopilot (m).
    pub position: [f64; 3],
    /// Its own velocity (m/s).
    pub velocity: [f64; 3],
    /// Its attitude, `[w, x, y, z]`.
    pub attitude: [f64; 4],
    /// The velocity setpoint it sent (m/s).
    pub setpoint: [f64; 3],
    /// Its distance to the target as it sees it (m), `null` before it knows.
    pub target_distance: Option<f64>,
    /// Its neighbours as it estimates them.
    pub estimates: Vec<Estimate>,
    /// The failsafe it is in and why, if any.
    pub failsafe: Option<String>,
}

impl AgentMsg {
    /// Its own state as neighbours take it (an exact fix, for runs without a camera).
    pub fn own(&self) -> OwnState {
        OwnState {
            t: self.t,
            position: self.position.into(),
            velocity: self.velocity.into(),
            attitude: quaternion(self.attitude),
        }
    }
}

/// The JSON of a message.
pub fn encode<M: Serialize>(m: &M) -> Vec<u8> {
    serde_json::to_vec(m).expect("bus messages are plain data")
}

/// A message from its JSON, or what is wrong with it.
pub fn decode<'a, M: Deserialize<'a>>(bytes: &'a [u8]) -> Result<M, String> {
    serde_json::from_slice(bytes).map_err(|e| e.to_string())
}

/// Into a [`Truth`] vehicle.
pub fn vehicle_truth(
    id: &str,
    position: Vec3,
    velocity: Vec3,
    attitude: &UnitQuaternion<f64>,
    mode: &str,
) -> VehicleTruth {
    VehicleTruth {
        id: id.to_string(),
        position: v3(position),
        velocity: v3(velocity),
        attitude: q4(attitude),
        mode: mode.to_string(),
    }
}

/// `[x, y, z]` of a vector.
pub fn array(v: Vec3) -> [f64; 3] {
    v3(v)
}

/// `[w, x, y, z]` of an attitude.
pub fn attitude_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    q4(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_built_under_the_prefix_and_parsed_back() {
        let k = Keys::new("lab/run1").unwrap();
        assert_eq!(k.lidar("A1"), "lab/run1/vehicle/A1/lidar");
        assert_eq!(k.all(), "lab/run1/**");
        assert_eq!(k.parse(&k.lidar("A1")), Some((Topic::Lidar, "A1")));
        assert_eq!(k.parse(&k.agent("A-2")), Some((Topic::Agent, "A-2")));
        assert_eq!(k.parse(&k.truth()), Some((Topic::Truth, "")));
        assert_eq!(k.parse("lab/run1/vehicle/A1/sonar"), None);
        assert_eq!(k.parse("lab/run2/vehicle/A1/lidar"), None);
        for bad in ["", "a//b", "a/*", "a b", "/a"] {
            assert!(Keys::new(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn a_scan_without_returns_travels_as_null_and_comes_back_infinite() {
        let scan = LidarScan {
            t: 1.5,
            ranges: vec![2.0, f64::INFINITY, 3.5],
        };
        let text = String::from_utf8(encode(&LidarMsg::from(&scan))).unwrap();
        assert_eq!(text, r#"{"t":1.5,"ranges":[2.0,null,3.5]}"#);
        let m: LidarMsg = decode(text.as_bytes()).unwrap();
        let mut back = LidarScan {
            t: 0.0,
            ranges: vec![9.0; 7],
        };
        m.fill(&mut back);
        assert_eq!(back, scan);
    }

    #[test]
    fn detections_name_their_marker_by_id_and_unknown_ids_are_skipped() {
        let ids = vec!["A1".to_string(), "A2".to_string()];
        let d = MarkerDetection {
            t: 2.0,
            marker: 1,
            position: Vec3::new(0.1, -0.2, 3.0),
            gimbal_roll: 0.01,
            gimbal_pitch: -0.02,
            gimbal_yaw: 0.5,
        };
        let mut m = CameraMsg {
            t: 2.0,
            gimbal_yaw: 0.5,
            detections: vec![Detection::of(&d, &ids)],
        };
        assert_eq!(m.detections[0].marker, "A2");
        let mut other = m.detections[0].clone();
        other.marker = "B7".into();
        m.detections.push(other);
        let back: Vec<_> = m.detections(&ids).collect();
        assert_eq!(back, vec![d]);
    }
}
