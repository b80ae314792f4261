//! MCAP logs of the data bus ([`crate::bus`]), readable by Foxglove and by
//! `cordon replay` ([`crate::replay`]); docs/logs.md describes them.
//!
//! A log holds:
//!
//! * every bus message on a channel named by its key, JSON-encoded with a
//!   `jsonschema` schema describing the message (`cordon.Truth`,
//!   `cordon.AgentMsg`, ...); log and publish time are the message's
//!   simulation `t` in nanoseconds;
//! * derived from every [`Truth`], channels Foxglove's 3D panel shows:
//!   `PREFIX/foxglove/scene` (`foxglove.SceneUpdate`: the vehicles, the
//!   target, the graph's edges coloured by their margin to their bounds and
//!   the standoff circles), `PREFIX/foxglove/tf` (`foxglove.FrameTransforms`:
//!   frame `world`, ENU, to each vehicle's body frame named by its id and to
//!   `target`) and `PREFIX/foxglove/pose/ID` (`foxglove.PoseInFrame`);
//! * the scenario as the attachment `scenario.toml`, and a metadata record
//!   `cordon` with cordon's version, the key prefix, the name the scenario
//!   was read under and the `--law`/`--seed` overrides it ran with.
//!
//! Keys that are not bus keys under the log's prefix are kept too, on a
//! channel of their own with no schema, when their payload is JSON (its
//! `t`, if it has one, is the log time; else the latest one logged); a
//! payload that is not JSON, or a bus message that does not decode, is
//! refused with an error and nothing of it is written.
//!
//! The log is written to a hidden file beside its path and renamed into
//! place by [`McapLog::finish`]: a log that is not finished leaves nothing.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use cordon_core::formation::Formation;
use cordon_core::sim::RecordError;
use cordon_vehicle::autopilot::Mode;
use cordon_vehicle::world::{VehicleFrame, VehicleRecorder};
use serde_json::{json, Value};

use crate::app::AppError;
use crate::bus::{self, AgentMsg, AgentPhase, Estimate, Keys, Topic, Truth};
use crate::scenario::{self, LawKind, Overrides, Scenario};

/// The attachment holding the scenario.
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";
/// The metadata record's name.
pub const METADATA_NAME: &str = "cordon";
/// The `profile` of the log's header.
pub const PROFILE: &str = "cordon";

/// Where the scenario of a log came from: its text, the name it was read
/// under and the overrides it ran with.
#[derive(Clone, Debug)]
pub struct Source<'a> {
    /// The scenario file's text.
    pub text: &'a str,
    /// The name it was read under (a file, or `PRESET.toml`; the log keeps
    /// its file name).
    pub name: &'a str,
    /// `--law`, if given.
    pub law: Option<LawKind>,
    /// `--seed`, if given.
    pub seed: Option<u64>,
}

impl<'a> Source<'a> {
    /// A scenario's text, read as `scenario.toml` without overrides.
    pub fn new(text: &'a str) -> Self {
        Source {
            text,
            name: SCENARIO_ATTACHMENT,
            law: None,
            seed: None,
        }
    }

    /// The scenario, validated.
    pub fn load(&self) -> Result<Scenario, AppError> {
        let o = Overrides {
            law: self.law,
            seed: self.seed,
            set: Vec::new(),
            ..Overrides::default()
        };
        Ok(scenario::load(self.text, self.name, &o)?)
    }
}

/// Nanoseconds of a simulation time (s); 0 for negative or non-finite times.
pub fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round().min(u64::MAX as f64) as u64
    } else {
        0
    }
}

fn failed(path: &Path, e: impl std::fmt::Display) -> AppError {
    AppError::Failed(anyhow::anyhow!("cannot write the log {}: {e}", path.display()))
}

/// A log being written (see the module documentation).
pub struct McapLog {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    partial: PathBuf,
    keys: Keys,
    scene: Scene,
    /// Channel id and next sequence number per topic.
    channels: HashMap<String, (u16, u32)>,
    schemas: HashMap<&'static str, u16>,
    last_time: u64,
    finished: bool,
    /// The partial file's entry in [`crate::interrupt`]'s list: a signal
    /// removes it.
    pending: u64,
}

impl McapLog {
    /// Starts a log at `path` of the bus under `keys` for the scenario
    /// `source` (which must be valid: the scene needs its formation).
    pub fn create(path: &Path, source: &Source<'_>, keys: Keys) -> Result<McapLog, AppError> {
        let sc = source.load()?;
        let name = path
            .file_name()
            .ok_or_else(|| AppError::Input(format!("{}: not a file name", path.display())))?;
        let partial = path.with_file_name(format!(".{}.partial", name.to_string_lossy()));
        // A signal before `finish` removes the partial file (named as the
        // file to remove, like a lock file). It is registered and created
        // under one guard of the pending list, so a signal's handler finds
        // it either not begun or there to remove.
        let mut list = crate::interrupt::hold();
        let pending = crate::interrupt::register(
            &mut list,
            crate::interrupt::Pending {
                lock: Some(partial.clone()),
                ..Default::default()
            },
        );
        let file = File::create(&partial).map_err(|e| {
            crate::interrupt::unregister(&mut list, pending);
            failed(path, e)
        });
        drop(list);
        let file = file?;
        let unregister = || crate::interrupt::unregister(&mut crate::interrupt::hold(), pending);
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile(PROFILE)
            .library(format!("cordon {}", env!("CARGO_PKG_VERSION")));
        let writer = match opts.create(BufWriter::with_capacity(1 << 16, file)) {
            Ok(w) => w,
            Err(e) => {
                let _ = std::fs::remove_file(&partial);
                unregister();
                return Err(failed(path, e));
            }
        };
        let mut log = McapLog {
            writer: Some(writer),
            path: path.to_path_buf(),
            partial,
            keys: keys.clone(),
            scene: Scene::new(&sc),
            channels: HashMap::new(),
            schemas: HashMap::new(),
            last_time: 0,
            finished: false,
            pending,
        };
        log.w()
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: SCENARIO_ATTACHMENT.into(),
                media_type: "application/toml".into(),
                data: source.text.as_bytes().into(),
            })
            .map_err(|e| failed(path, e))?;
        let mut meta = BTreeMap::new();
        meta.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        meta.insert("prefix".to_string(), keys.prefix().to_string());
        // The file name only (it names the scenario when the file does not):
        // where the file was is no part of the log.
        let file_name = Path::new(source.name)
            .file_name()
            .map_or(source.name.into(), |n| n.to_string_lossy());
        meta.insert("scenario_name".to_string(), file_name.into_owned());
        if let Some(l) = source.law {
            meta.insert("law".to_string(), l.as_str().to_string());
        }
        if let Some(s) = source.seed {
            meta.insert("seed".to_string(), s.to_string());
        }
        log.w()
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.into(),
                metadata: meta,
            })
            .map_err(|e| failed(path, e))?;
        Ok(log)
    }

    /// The keys the log files messages under.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    fn channel(&mut self, topic: &str, schema: Option<&'static str>) -> Result<(u16, u32), AppError> {
        if let Some(c) = self.channels.get_mut(topic) {
            let out = *c;
            c.1 = c.1.wrapping_add(1);
            return Ok(out);
        }
        let schema_id = match schema {
            None => 0,
            Some(name) => match self.schemas.get(name) {
                Some(&id) => id,
                None => {
                    let text = serde_json::to_vec(&schema_of(name)).expect("schemas are JSON");
                    let id = self
                        .w()
                        .add_schema(name, "jsonschema", &text)
                        .map_err(|e| failed(&self.path, e))?;
                    self.schemas.insert(name, id);
                    id
                }
            },
        };
        let id = self
            .w()
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|e| failed(&self.path, e))?;
        self.channels.insert(topic.to_string(), (id, 1));
        Ok((id, 0))
    }

    fn write(
        &mut self,
        topic: &str,
        schema: Option<&'static str>,
        time: u64,
        data: &[u8],
    ) -> Result<(), AppError> {
        let (channel_id, sequence) = self.channel(topic, schema)?;
        self.w()
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence,
                    log_time: time,
                    publish_time: time,
                },
                data,
            )
            .map_err(|e| failed(&self.path, e))?;
        self.last_time = self.last_time.max(time);
        Ok(())
    }

    /// Logs one message as it travelled on the bus under `key`, with the
    /// Foxglove channels derived from it if it is the truth.
    pub fn record(&mut self, key: &str, payload: &[u8]) -> Result<(), AppError> {
        let bad = |what: &str, e: String| AppError::Input(format!("{key}: not a {what}: {e}"));
        let topic = self.keys.parse(key).map(|(t, _)| t);
        let (schema, t) = match topic {
            Some(Topic::Truth) => {
                let m: Truth = bus::decode(payload).map_err(|e| bad("Truth", e))?;
                self.write(key, Some(TRUTH), nanos(m.t), payload)?;
                return self.derive(&m);
            }
            Some(Topic::Target) => (
                TARGET,
                bus::decode::<bus::TargetMsg>(payload)
                    .map_err(|e| bad("TargetMsg", e))?
                    .t,
            ),
            Some(Topic::Lidar) => (
                LIDAR,
                bus::decode::<bus::LidarMsg>(payload)
                    .map_err(|e| bad("LidarMsg", e))?
                    .t,
            ),
            Some(Topic::Camera) => (
                CAMERA,
                bus::decode::<bus::CameraMsg>(payload)
                    .map_err(|e| bad("CameraMsg", e))?
                    .t,
            ),
            Some(Topic::Gimbal) => (
                GIMBAL,
                bus::decode::<bus::GimbalMsg>(payload)
                    .map_err(|e| bad("GimbalMsg", e))?
                    .t,
            ),
            Some(Topic::Agent) => (
                AGENT,
                bus::decode::<AgentMsg>(payload)
                    .map_err(|e| bad("AgentMsg", e))?
                    .t,
            ),
            None => {
                let v: Value =
                    serde_json::from_slice(payload).map_err(|e| bad("JSON message", e.to_string()))?;
                let time = v.get("t").and_then(Value::as_f64).map_or(self.last_time, nanos);
                return self.write(key, None, time, payload);
            }
        };
        self.write(key, Some(schema), nanos(t), payload)
    }

    /// The truth, its Foxglove channels too.
    pub fn record_truth(&mut self, m: &Truth) -> Result<(), AppError> {
        let key = self.keys.truth();
        self.write(&key, Some(TRUTH), nanos(m.t), &bus::encode(m))?;
        self.derive(m)
    }

    /// Agent `id`'s state.
    pub fn record_agent(&mut self, id: &str, m: &AgentMsg) -> Result<(), AppError> {
        let key = self.keys.agent(id);
        self.write(&key, Some(AGENT), nanos(m.t), &bus::encode(m))
    }

    fn derive(&mut self, m: &Truth) -> Result<(), AppError> {
        let time = nanos(m.t);
        let prefix = self.keys.prefix().to_string();
        let scene = self.scene.update(m);
        self.write(
            &format!("{prefix}/foxglove/scene"),
            Some(SCENE_UPDATE),
            time,
            &serde_json::to_vec(&scene).expect("JSON"),
        )?;
        let stamp = timestamp(m.t);
        let mut transforms: Vec<Value> = m
            .vehicles
            .iter()
            .map(|v| {
                json!({
                    "timestamp": stamp,
                    "parent_frame_id": WORLD_FRAME,
                    "child_frame_id": v.id,
                    "translation": vector3(v.position),
                    "rotation": quaternion(v.attitude),
                })
            })
            .collect();
        transforms.push(json!({
            "timestamp": stamp,
            "parent_frame_id": WORLD_FRAME,
            "child_frame_id": "target",
            "translation": vector3(m.target_position),
            "rotation": quaternion([1.0, 0.0, 0.0, 0.0]),
        }));
        self.write(
            &format!("{prefix}/foxglove/tf"),
            Some(FRAME_TRANSFORMS),
            time,
            &serde_json::to_vec(&json!({ "transforms": transforms })).expect("JSON"),
        )?;
        for v in &m.vehicles {
            let pose = json!({
                "timestamp": stamp,
                "frame_id": WORLD_FRAME,
                "pose": pose(v.position, v.attitude),
            });
            self.write(
                &format!("{prefix}/foxglove/pose/{}", v.id),
                Some(POSE_IN_FRAME),
                time,
                &serde_json::to_vec(&pose).expect("JSON"),
            )?;
        }
        Ok(())
    }

    fn w(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.writer.as_mut().expect("the writer is there until finish")
    }

    /// Writes the summary and moves the log into place.
    pub fn finish(mut self) -> Result<PathBuf, AppError> {
        let mut w = self.writer.take().expect("the writer is there until finish");
        w.finish().map_err(|e| failed(&self.path, e))?;
        let inner = w.into_inner();
        let file = inner.into_inner().map_err(|e| failed(&self.path, e.error()))?;
        file.sync_all().map_err(|e| failed(&self.path, e))?;
        drop(file);
        let mut list = crate::interrupt::hold();
        std::fs::rename(&self.partial, &self.path).map_err(|e| failed(&self.path, e))?;
        self.finished = true;
        crate::interrupt::unregister(&mut list, self.pending);
        Ok(self.path.clone())
    }
}

impl Drop for McapLog {
    fn drop(&mut self) {
        if !self.finished {
            drop(self.writer.take());
            let mut list = crate::interrupt::hold();
            let _ = std::fs::remove_file(&self.partial);
            crate::interrupt::unregister(&mut list, self.pending);
        }
    }
}

/// The frame of reference of the scene: x east, y north, z up.
pub const WORLD_FRAME: &str = "world";

fn timestamp(t: f64) -> Value {
    let ns = nanos(t);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn vector3(v: [f64; 3]) -> Value {
    json!({ "x": v[0], "y": v[1], "z": v[2] })
}

/// A bus quaternion `[w, x, y, z]` as Foxglove's `{x, y, z, w}`.
fn quaternion(q: [f64; 4]) -> Value {
    json!({ "x": q[1], "y": q[2], "z": q[3], "w": q[0] })
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Value {
    json!({ "position": vector3(p), "orientation": quaternion(q) })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// The colour of an edge at `margin` (m) from its nearer bound, out of its
/// operating margin `room` (desired distance to the nearer bound): green
/// with all of it left, through yellow, to red on or past a bound.
pub fn margin_color(margin: f64, room: f64) -> [f64; 3] {
    let f = if room > 0.0 && margin.is_finite() {
        (margin / room).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [(2.0 * (1.0 - f)).min(1.0), (2.0 * f).min(1.0), 0.0]
}

/// Points on the standoff circles.
const CIRCLE_POINTS: usize = 48;

/// What the scene needs of the scenario.
struct Scene {
    edges: Vec<(usize, usize, f64, f64, f64)>,
    standoffs: Vec<f64>,
    ids: Vec<String>,
}

impl Scene {
    fn new(sc: &Scenario) -> Self {
        let f: &Formation = &sc.formation;
        Scene {
            edges: f
                .edges()
                .iter()
                .map(|e| (e.a, e.b, e.bounds.lower, e.bounds.desired, e.bounds.upper))
                .collect(),
            standoffs: f.standoffs().to_vec(),
            ids: sc.agent_ids.clone(),
        }
    }

    /// The vehicles in scenario order (by id; those missing are left out).
    fn positions(&self, m: &Truth) -> Vec<Option<[f64; 3]>> {
        self.ids
            .iter()
            .map(|id| m.vehicles.iter().find(|v| v.id == *id).map(|v| v.position))
            .collect()
    }

    fn update(&self, m: &Truth) -> Value {
        let stamp = timestamp(m.t);
        let entity = |id: &str, extra: Value| {
            let mut e = json!({
                "timestamp": stamp,
                "frame_id": WORLD_FRAME,
                "id": id,
                "lifetime": { "sec": 0, "nsec": 0 },
                "frame_locked": false,
                "metadata": [],
                "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
                "lines": [], "triangles": [], "texts": [], "models": [],
            });
            if let (Some(e), Some(x)) = (e.as_object_mut(), extra.as_object()) {
                for (k, v) in x {
                    e.insert(k.clone(), v.clone());
                }
            }
            e
        };
        let identity = [1.0, 0.0, 0.0, 0.0];
        let vehicles: Vec<Value> = m
            .vehicles
            .iter()
            .map(|v| {
                json!({
                    "pose": pose(v.position, v.attitude),
                    "size": vector3([0.5, 0.5, 0.2]),
                    "color": color(0.2, 0.5, 1.0, 1.0),
                })
            })
            .collect();
        let labels: Vec<Value> = m
            .vehicles
            .iter()
            .map(|v| {
                let p = [v.position[0], v.position[1], v.position[2] + 0.5];
                json!({
                    "pose": pose(p, identity),
                    "billboard": true,
                    "font_size": 14.0,
                    "scale_invariant": true,
                    "color": color(1.0, 1.0, 1.0, 1.0),
                    "text": v.id,
                })
            })
            .collect();
        let at = self.positions(m);
        let mut points = Vec::new();
        let mut colors = Vec::new();
        for &(a, b, lower, desired, upper) in &self.edges {
            let (Some(pa), Some(pb)) = (at[a], at[b]) else {
                continue;
            };
            let d = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2)).sqrt();
            let margin = (d - lower).min(upper - d);
            let [r, g, bl] = margin_color(margin, (desired - lower).min(upper - desired));
            for p in [pa, pb] {
                points.push(vector3(p));
                colors.push(color(r, g, bl, 1.0));
            }
        }
        let edges = json!({
            "type": 2,
            "pose": pose([0.0; 3], identity),
            "thickness": 3.0,
            "scale_invariant": true,
            "points": points,
            "color": color(1.0, 1.0, 1.0, 1.0),
            "colors": colors,
            "indices": [],
        });
        let mut radii = self.standoffs.clone();
        radii.sort_by(f64::total_cmp);
        radii.dedup();
        let c = m.target_position;
        let circles: Vec<Value> = radii
            .iter()
            .map(|&r| {
                let pts: Vec<Value> = (0..CIRCLE_POINTS)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / CIRCLE_POINTS as f64;
                        vector3([c[0] + r * a.cos(), c[1] + r * a.sin(), c[2]])
                    })
                    .collect();
                json!({
                    "type": 1,
                    "pose": pose([0.0; 3], identity),
                    "thickness": 1.0,
                    "scale_invariant": true,
                    "points": pts,
                    "color": color(0.7, 0.7, 0.7, 0.8),
                    "colors": [],
                    "indices": [],
                })
            })
            .collect();
        json!({
            "deletions": [],
            "entities": [
                entity("vehicles", json!({ "spheres": vehicles, "texts": labels })),
                entity("target", json!({ "spheres": [{
                    "pose": pose(c, identity),
                    "size": vector3([0.4, 0.4, 0.4]),
                    "color": color(1.0, 0.2, 0.2, 1.0),
                }] })),
                entity("edges", json!({ "lines": [edges] })),
                entity("standoffs", json!({ "lines": circles })),
            ],
        })
    }
}

/// Hands a vehicle run's law instants to a log as the bus would carry
/// them: a [`Truth`] and one [`AgentMsg`] per agent at each.
pub struct RunLogger<'l> {
    log: &'l mut McapLog,
    formation: &'l Formation,
    ids: &'l [String],
}

impl<'l> RunLogger<'l> {
    /// Logs the run of `sc` into `log`.
    pub fn new(log: &'l mut McapLog, sc: &'l Scenario) -> Self {
        RunLogger {
            log,
            formation: &sc.formation,
            ids: &sc.agent_ids,
        }
    }
}

/// cordon's name of an autopilot mode (as [`bus::VehicleTruth::mode`] has it).
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Disarmed => "disarmed",
        Mode::Takeoff { .. } => "takeoff",
        Mode::Hold => "hold",
        Mode::Offboard => "offboard",
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl VehicleRecorder for RunLogger<'_> {
    fn record(&mut self, f: &VehicleFrame<'_>) -> Result<(), RecordError> {
        let fr = f.frame;
        let truth = Truth {
            t: f.time,
            target_position: bus::array(fr.target_position),
            target_velocity: bus::array(fr.target_velocity),
            vehicles: (0..self.ids.len())
                .map(|k| {
                    bus::vehicle_truth(
                        &self.ids[k],
                        fr.positions[k],
                        f.velocities[k],
                        &f.attitudes[k],
                        mode_name(f.modes[k]),
                    )
                })
                .collect(),
            wind: bus::array(f.wind),
        };
        let boxed = |e: AppError| RecordError(Box::new(std::io::Error::other(e.to_string())));
        for k in 0..self.ids.len() {
            let he = self.formation.offset(k);
            let m = AgentMsg {
                t: f.time,
                phase: AgentPhase::Law,
                law_start: Some(f.law_start),
                position: bus::array(fr.positions[k]),
                velocity: bus::array(f.velocities[k]),
                attitude: bus::attitude_array(&f.attitudes[k]),
                setpoint: bus::array(fr.commands[k]),
                target_distance: fr.measured.and_then(|m| finite(m.target_distances[k])),
                estimates: self
                    .formation
                    .neighbour_ids(k)
                    .iter()
                    .enumerate()
                    .map(|(s, j)| Estimate {
                        neighbour: self.ids[j as usize].clone(),
                        distance: finite(f.estimated[he + s]),
                    })
                    .collect(),
                failsafe: None,
            };
            self.log.record_agent(&self.ids[k], &m).map_err(boxed)?;
        }
        self.log.record_truth(&truth).map_err(boxed)
    }
}

// Schema names.
const TRUTH: &str = "cordon.Truth";
const TARGET: &str = "cordon.TargetMsg";
const LIDAR: &str = "cordon.LidarMsg";
const CAMERA: &str = "cordon.CameraMsg";
const GIMBAL: &str = "cordon.GimbalMsg";
const AGENT: &str = "cordon.AgentMsg";
const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";

fn obj(title: &str, description: &str, props: Value) -> Value {
    let required: Vec<String> = props
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": required,
    })
}

fn num(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn num_or_null(description: &str) -> Value {
    json!({ "type": ["number", "null"], "description": description })
}

fn array_of(items: Value, description: &str) -> Value {
    json!({ "type": "array", "items": items, "description": description })
}

fn triple(description: &str) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": description })
}

fn quad(description: &str) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "minItems": 4, "maxItems": 4, "description": description })
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn f_time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
        },
        "required": ["sec", "nsec"],
    })
}

fn f_vector3(description: &str) -> Value {
    obj(
        "foxglove.Vector3",
        description,
        json!({ "x": num("x"), "y": num("y"), "z": num("z") }),
    )
}

fn f_quaternion(description: &str) -> Value {
    obj(
        "foxglove.Quaternion",
        description,
        json!({ "x": num("x"), "y": num("y"), "z": num("z"), "w": num("w") }),
    )
}

fn f_pose(description: &str) -> Value {
    obj(
        "foxglove.Pose",
        description,
        json!({
            "position": f_vector3("Position"),
            "orientation": f_quaternion("Orientation"),
        }),
    )
}

fn f_color(description: &str) -> Value {
    obj(
        "foxglove.Color",
        description,
        json!({
            "r": num("Red, 0 to 1"), "g": num("Green, 0 to 1"),
            "b": num("Blue, 0 to 1"), "a": num("Alpha, 0 to 1"),
        }),
    )
}

fn f_shape(title: &str, description: &str) -> Value {
    obj(
        title,
        description,
        json!({
            "pose": f_pose("Centre and orientation"),
            "size": f_vector3("Size along each axis (m)"),
            "color": f_color("Colour"),
        }),
    )
}

fn f_scene_entity() -> Value {
    let mut e = obj(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene",
        json!({
            "timestamp": f_time("Timestamp of the entity"),
            "frame_id": string("Frame of reference"),
            "id": string("Identifier; replaces any earlier entity of the same id on the topic"),
            "lifetime": f_time("How long the entity stays (0: until replaced)"),
            "frame_locked": { "type": "boolean", "description": "Whether the entity follows its frame as it moves" },
            "metadata": array_of(obj("foxglove.KeyValuePair", "A key with its value",
                json!({ "key": string("Key"), "value": string("Value") })), "Metadata"),
            "arrows": array_of(json!({ "type": "object" }), "Arrow primitives (none here)"),
            "cubes": array_of(f_shape("foxglove.CubePrimitive", "A box"), "Cube primitives"),
            "spheres": array_of(f_shape("foxglove.SpherePrimitive", "A sphere or ellipsoid"), "Sphere primitives"),
            "cylinders": array_of(json!({ "type": "object" }), "Cylinder primitives (none here)"),
            "lines": array_of(obj("foxglove.LinePrimitive", "Points joined by lines", json!({
                "type": { "title": "foxglove.LineType", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
                          "oneOf": [
                              { "title": "LINE_STRIP", "const": 0 },
                              { "title": "LINE_LOOP", "const": 1 },
                              { "title": "LINE_LIST", "const": 2 },
                          ] },
                "pose": f_pose("Origin of the points"),
                "thickness": num("Thickness (pixels when scale_invariant)"),
                "scale_invariant": { "type": "boolean", "description": "Whether thickness is in pixels" },
                "points": array_of(f_vector3("A point"), "Points"),
                "color": f_color("Colour of the whole line, unless colors is non-empty"),
                "colors": array_of(f_color("A point's colour"), "Per-point colours"),
                "indices": array_of(json!({ "type": "integer", "minimum": 0 }), "Indices into points (empty: none)"),
            })), "Line primitives"),
            "triangles": array_of(json!({ "type": "object" }), "Triangle primitives (none here)"),
            "texts": array_of(obj("foxglove.TextPrimitive", "A text label", json!({
                "pose": f_pose("Centre of the text"),
                "billboard": { "type": "boolean", "description": "Whether it always faces the camera" },
                "font_size": num("Font size"),
                "scale_invariant": { "type": "boolean", "description": "Whether font_size is in pixels" },
                "color": f_color("Colour"),
                "text": string("Text"),
            })), "Text primitives"),
            "models": array_of(json!({ "type": "object" }), "Model primitives (none here)"),
        }),
    );
    e["description"] = json!("A visual element in a 3D scene: primitives sharing one frame of reference");
    e
}

/// The JSON schema of a schema name the log uses.
fn schema_of(name: &str) -> Value {
    let vehicle = obj(
        "cordon.VehicleTruth",
        "One vehicle's true state",
        json!({
            "id": string("Scenario id"),
            "position": triple("Position, ENU (m)"),
            "velocity": triple("Velocity, ENU (m/s)"),
            "attitude": quad("Attitude, FLU to ENU, [w, x, y, z]"),
            "mode": { "type": "string", "enum": ["disarmed", "takeoff", "hold", "offboard"],
                      "description": "The autopilot's mode" },
        }),
    );
    match name {
        TRUTH => obj(
            TRUTH,
            "The world's ground truth at one instant",
            json!({
                "t": num("Simulation time (s)"),
                "target_position": triple("The target's position (m)"),
                "target_velocity": triple("The target's velocity (m/s)"),
                "vehicles": array_of(vehicle, "Every vehicle, in scenario order"),
                "wind": triple("The wind (m/s)"),
            }),
        ),
        TARGET => obj(
            TARGET,
            "The target's state as one vehicle receives it",
            json!({
                "t": num("When it was true (s)"),
                "position": triple("Position (m)"),
                "velocity": triple("Velocity (m/s)"),
            }),
        ),
        LIDAR => obj(
            LIDAR,
            "One lidar scan: ray i at i 2pi / n from the body's x axis, counter-clockwise",
            json!({
                "t": num("Time of the scan (s)"),
                "ranges": array_of(num_or_null("Range (m), null where nothing returned"), "Range per ray"),
            }),
        ),
        CAMERA => obj(
            CAMERA,
            "One camera frame's marker detections",
            json!({
                "t": num("Time of the frame (s)"),
                "gimbal_yaw": num("Gimbal yaw relative to the body at the frame (rad)"),
                "detections": array_of(obj("cordon.Detection", "One marker seen", json!({
                    "marker": string("Id of the vehicle the marker is on"),
                    "position": triple("The marker in the optical frame (x right, y down, z along the axis; m)"),
                    "gimbal_roll": num("Gimbal roll relative to the body (rad)"),
                    "gimbal_pitch": num("Gimbal pitch (rad)"),
                    "gimbal_yaw": num("Gimbal yaw (rad)"),
                })), "The markers seen"),
            }),
        ),
        GIMBAL => obj(
            GIMBAL,
            "Where an agent wants its gimbal to look",
            json!({ "t": num("When (s)"), "yaw": num("Yaw relative to the body (rad)") }),
        ),
        AGENT => {
            let mut s = obj(
                AGENT,
                "An agent's state at one of its law instants",
                json!({
                    "t": num("Its clock (s)"),
                    "phase": { "type": "string", "enum": ["starting", "climbing", "law", "failsafe"],
                               "description": "What it is doing" },
                    "law_start": num_or_null("When its law started (s), null before"),
                    "position": triple("Its position (m)"),
                    "velocity": triple("Its velocity (m/s)"),
                    "attitude": quad("Its attitude, [w, x, y, z]"),
                    "setpoint": triple("The velocity setpoint it sent (m/s)"),
                    "target_distance": num_or_null("Its distance to the target as it sees it (m)"),
                    "estimates": array_of(obj("cordon.Estimate", "One neighbour as estimated", json!({
                        "neighbour": string("The neighbour's id"),
                        "distance": num_or_null("Estimated distance (m), null before a measurement"),
                    })), "Its neighbours as it estimates them"),
                    "failsafe": { "type": ["string", "null"], "description": "The failsafe it is in and why" },
                }),
            );
            s["required"] = json!([
                "t",
                "phase",
                "position",
                "velocity",
                "attitude",
                "setpoint",
                "estimates"
            ]);
            s
        }
        SCENE_UPDATE => obj(
            SCENE_UPDATE,
            "An update to the entities displayed in a 3D scene",
            json!({
                "deletions": array_of(obj("foxglove.SceneEntityDeletion", "Removes earlier entities", json!({
                    "timestamp": f_time("Entities older than this are deleted"),
                    "type": { "title": "foxglove.SceneEntityDeletionType",
                              "oneOf": [{ "title": "MATCHING_ID", "const": 0 }, { "title": "ALL", "const": 1 }] },
                    "id": string("Id to delete, for MATCHING_ID"),
                })), "Entities to delete"),
                "entities": array_of(f_scene_entity(), "Entities to add or replace"),
            }),
        ),
        FRAME_TRANSFORMS => obj(
            FRAME_TRANSFORMS,
            "An array of FrameTransform messages",
            json!({
                "transforms": array_of(obj("foxglove.FrameTransform", "A child frame's pose in its parent frame", json!({
                    "timestamp": f_time("Timestamp of the transform"),
                    "parent_frame_id": string("The parent frame"),
                    "child_frame_id": string("The child frame"),
                    "translation": f_vector3("The child's origin in the parent frame"),
                    "rotation": f_quaternion("The child's orientation in the parent frame"),
                })), "Transforms"),
            }),
        ),
        POSE_IN_FRAME => obj(
            POSE_IN_FRAME,
            "A timestamped pose in a named frame",
            json!({
                "timestamp": f_time("Timestamp of the pose"),
                "frame_id": string("Frame of reference"),
                "pose": f_pose("Pose in 3D space"),
            }),
        ),
        other => unreachable!("no schema {other}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_an_object_schema_titled_by_its_name() {
        for name in [
            TRUTH,
            TARGET,
            LIDAR,
            CAMERA,
            GIMBAL,
            AGENT,
            SCENE_UPDATE,
            FRAME_TRANSFORMS,
            POSE_IN_FRAME,
        ] {
            let s = schema_of(name);
            assert_eq!(s["title"], name);
            assert_eq!(s["type"], "object");
            assert!(!s["properties"].as_object().unwrap().is_empty());
        }
    }

    #[test]
    fn edges_turn_from_green_to_red_as_their_margin_runs_out() {
        assert_eq!(margin_color(0.2, 0.2), [0.0, 1.0, 0.0]);
        assert_eq!(margin_color(0.1, 0.2), [1.0, 1.0, 0.0]);
        assert_eq!(margin_color(0.0, 0.2), [1.0, 0.0, 0.0]);
        assert_eq!(margin_color(-0.05, 0.2), [1.0, 0.0, 0.0]);
    }

    #[test]
    fn times_become_nanoseconds_and_bad_ones_zero() {
        assert_eq!(nanos(1.5), 1_500_000_000);
        assert_eq!(nanos(-1.0), 0);
        assert_eq!(nanos(f64::NAN), 0);
        assert_eq!(timestamp(2.25), json!({"sec": 2, "nsec": 250_000_000}));
    }
}
