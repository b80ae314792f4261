//! Vehicle runs: the scenario sections that put the paper's hexarotors in
//! the loop (`[vehicle]`, `[sensors]`, `[estimator]`, `[wind]`, contract
//! version 2, docs/scenario-v2.md), and running them with the library's
//! multi-rate world ([`cordon_vehicle::world`]).
//!
//! A vehicle run reports what a kinematic one does, from the vehicles'
//! true positions in the horizontal plane (distances are 3D), so every
//! output file and figure is shared; `summary.json` adds `outcome` and
//! `vehicle`.

use cordon_core::metrics::Frame;
use cordon_core::sim::{RecordError, Recorder, Report, SimError};
use cordon_core::target::{Target, TargetMotion};
use cordon_core::Vec2;
use cordon_vehicle::agent::AgentConfig;
use cordon_vehicle::airframe::Airframe;
use cordon_vehicle::autopilot::Px4Params;
use cordon_vehicle::estimator::EstimatorConfig;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::outcome::Outcome;
use cordon_vehicle::sensors::{BodyShape, CameraConfig, LidarConfig, TargetFeedConfig};
use cordon_vehicle::world::{
    self, PaperLaw, VehicleFrame, VehicleRecorder, VehicleReport, WindConfig, WorldConfig,
};
use serde::Deserialize;

use crate::scenario::{LawKind, Scenario};

/// `[vehicle]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawVehicle {
    model: Option<String>,
    altitude: Option<f64>,
    physics_rate: Option<f64>,
    position_rate: Option<f64>,
    settle: Option<f64>,
    altitude_gain: Option<f64>,
    max_climb: Option<f64>,
    seed: Option<u64>,
    ground: Option<f64>,
    airframe: Option<RawAirframe>,
    px4: Option<toml::Table>,
}

/// `[vehicle.airframe]`: overrides of the model's values.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAirframe {
    mass: Option<f64>,
    inertia: Option<Vec<f64>>,
    layout: Option<String>,
    arm: Option<f64>,
    motor_constant: Option<f64>,
    moment_constant: Option<f64>,
    max_rotor_speed: Option<f64>,
    motor_time_up: Option<f64>,
    motor_time_down: Option<f64>,
    rotor_drag: Option<f64>,
    esc_offset: Option<f64>,
    esc_scaling: Option<f64>,
    linear_drag: Option<Vec<f64>>,
    rotational_drag: Option<f64>,
}

/// `[sensors]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSensors {
    lidar: Option<RawLidar>,
    camera: Option<RawCamera>,
    target: Option<RawTargetFeed>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLidar {
    enabled: Option<bool>,
    rate: Option<f64>,
    beams: Option<u32>,
    range_min: Option<f64>,
    range_max: Option<f64>,
    range_noise: Option<f64>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    enabled: Option<bool>,
    rate: Option<f64>,
    fov: Option<f64>,
    range_min: Option<f64>,
    range_max: Option<f64>,
    noise_base: Option<f64>,
    noise_lateral: Option<f64>,
    noise_depth: Option<f64>,
    dropout: Option<f64>,
    gimbal_rate: Option<f64>,
    encoder_noise: Option<f64>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTargetFeed {
    rate: Option<f64>,
    position_noise: Option<f64>,
    velocity_noise: Option<f64>,
}

/// `[estimator]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEstimator {
    process_noise: Option<f64>,
    velocity_decay: Option<f64>,
    lidar_range_sigma: Option<f64>,
    lidar_bearing_sigma: Option<f64>,
}

/// `[wind]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawWind {
    mean: Option<Vec<f64>>,
    turbulence: Option<f64>,
    time_constant: Option<f64>,
}

/// The raw version-2 sections of a scenario.
#[derive(Clone, Debug, Default)]
pub struct RawSections<'a> {
    /// `[vehicle]`.
    pub vehicle: Option<&'a RawVehicle>,
    /// `[sensors]`.
    pub sensors: Option<&'a RawSensors>,
    /// `[estimator]`.
    pub estimator: Option<&'a RawEstimator>,
    /// `[wind]`.
    pub wind: Option<&'a RawWind>,
}

/// A validated vehicle set-up.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleSetup {
    /// The world's configuration (rates, airframe, PX4 parameters, sensors).
    pub world: WorldConfig,
    /// Initial positions, on the ground unless a z is given (ENU, m).
    pub initial: Vec<Vec3>,
    /// The target in 3D: its z is the one given, else the hold altitude.
    pub target: Target<3>,
}

/// An error in a version-2 section: (field, message).
pub type FieldError = (String, String);

fn err(field: &str, message: impl Into<String>) -> FieldError {
    (field.to_string(), message.into())
}

fn pos(field: &str, v: f64) -> Result<f64, FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(err(field, format!("must be a positive number, got {v}")))
    }
}

fn nonneg(field: &str, v: f64) -> Result<f64, FieldError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(err(field, format!("must be a number >= 0, got {v}")))
    }
}

fn vec3(field: &str, v: &[f64]) -> Result<Vec3, FieldError> {
    if v.len() != 3 || !v.iter().all(|c| c.is_finite()) {
        return Err(err(
            field,
            format!("expected 3 finite numbers [x, y, z], got {v:?}"),
        ));
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// Builds the vehicle set-up. `agent_z` holds each agent's z if its
/// position had three numbers, `target_z` the target's (position or centre).
#[allow(clippy::too_many_arguments)]
pub fn build(
    s: &RawSections<'_>,
    rate: Option<f64>,
    max_speed: f64,
    duration: f64,
    initial: &[Vec2],
    agent_z: &[Option<f64>],
    target: &Target<2>,
    target_z: Option<f64>,
) -> Result<VehicleSetup, FieldError> {
    let v = s.vehicle.ok_or_else(|| err("vehicle", "is required"))?;
    let law_rate = rate.ok_or_else(|| {
        err(
            "control.rate",
            "a vehicle run needs the law's rate (the paper's is 60 Hz): set control.rate",
        )
    })?;
    let model = v.model.as_deref().unwrap_or("typhoon-h480");
    let mut airframe = Airframe::builtin(model).ok_or_else(|| {
        err(
            "vehicle.model",
            format!(
                "unknown model \"{model}\" (built in: {})",
                Airframe::BUILTIN.join(", ")
            ),
        )
    })?;
    if let Some(a) = &v.airframe {
        apply_airframe(&mut airframe, a)?;
    }
    airframe
        .validate()
        .map_err(|e| err("vehicle.airframe", e.to_string()))?;
    let mut params = Px4Params::for_airframe(&airframe);
    if let Some(px4) = &v.px4 {
        for (name, value) in px4 {
            let x = value
                .as_float()
                .or_else(|| value.as_integer().map(|i| i as f64))
                .ok_or_else(|| err(&format!("vehicle.px4.{name}"), "must be a number"))?;
            params
                .set(name, x)
                .map_err(|e| err(&format!("vehicle.px4.{name}"), e.to_string()))?;
        }
    }
    params.validate().map_err(|e| match e {
        cordon_vehicle::autopilot::ParamError::OutOfRange { name, value } => {
            err(&format!("vehicle.px4.{name}"), format!("{value} is out of range"))
        }
        other => err("vehicle.px4", other.to_string()),
    })?;
    let altitude = match v.altitude {
        Some(h) => pos("vehicle.altitude", h)?,
        None => 4.0,
    };
    let physics_rate = pos("vehicle.physics_rate", v.physics_rate.unwrap_or(500.0))?;
    if physics_rate < law_rate {
        return Err(err(
            "vehicle.physics_rate",
            format!("{physics_rate} Hz is below the law's rate {law_rate} Hz"),
        ));
    }
    if physics_rate * (duration + 120.0) > 2e9 {
        return Err(err(
            "vehicle.physics_rate",
            "too many physics steps for this duration",
        ));
    }
    let position_rate = pos("vehicle.position_rate", v.position_rate.unwrap_or(100.0))?;
    let mut agent = AgentConfig::new(altitude, max_speed);
    agent.altitude_gain = pos("vehicle.altitude_gain", v.altitude_gain.unwrap_or(1.0))?;
    agent.max_climb = pos("vehicle.max_climb", v.max_climb.unwrap_or(1.0))?;
    let sensors = s.sensors;
    let lidar = match sensors.and_then(|s| s.lidar.as_ref()) {
        Some(l) if l.enabled == Some(false) => None,
        l => {
            let d = LidarConfig::default();
            let c = LidarConfig {
                rate: pos("sensors.lidar.rate", l.and_then(|l| l.rate).unwrap_or(d.rate))?,
                beams: l.and_then(|l| l.beams).map_or(d.beams, |b| b as usize),
                range_min: nonneg(
                    "sensors.lidar.range_min",
                    l.and_then(|l| l.range_min).unwrap_or(d.range_min),
                )?,
                range_max: pos(
                    "sensors.lidar.range_max",
                    l.and_then(|l| l.range_max).unwrap_or(d.range_max),
                )?,
                range_noise: nonneg(
                    "sensors.lidar.range_noise",
                    l.and_then(|l| l.range_noise).unwrap_or(d.range_noise),
                )?,
            };
            if !(4..=100_000).contains(&c.beams) {
                return Err(err(
                    "sensors.lidar.beams",
                    format!("must be in 4..=100000, got {}", c.beams),
                ));
            }
            if c.range_min >= c.range_max {
                return Err(err("sensors.lidar.range_min", "must be below range_max"));
            }
            Some(c)
        }
    };
    let camera = match sensors.and_then(|s| s.camera.as_ref()) {
        Some(c) if c.enabled == Some(false) => None,
        c => {
            let d = CameraConfig::default();
            let f = |x: Option<f64>, dv: f64| x.unwrap_or(dv);
            let cfg = CameraConfig {
                rate: pos("sensors.camera.rate", f(c.and_then(|c| c.rate), d.rate))?,
                fov: pos("sensors.camera.fov", f(c.and_then(|c| c.fov), d.fov.to_degrees()))?.to_radians(),
                range_min: nonneg(
                    "sensors.camera.range_min",
                    f(c.and_then(|c| c.range_min), d.range_min),
                )?,
                range_max: pos(
                    "sensors.camera.range_max",
                    f(c.and_then(|c| c.range_max), d.range_max),
                )?,
                noise_base: nonneg(
                    "sensors.camera.noise_base",
                    f(c.and_then(|c| c.noise_base), d.noise_base),
                )?,
                noise_lateral: nonneg(
                    "sensors.camera.noise_lateral",
                    f(c.and_then(|c| c.noise_lateral), d.noise_lateral),
                )?,
                noise_depth: nonneg(
                    "sensors.camera.noise_depth",
                    f(c.and_then(|c| c.noise_depth), d.noise_depth),
                )?,
                dropout: nonneg("sensors.camera.dropout", f(c.and_then(|c| c.dropout), d.dropout))?,
                gimbal_rate: pos(
                    "sensors.camera.gimbal_rate",
                    f(c.and_then(|c| c.gimbal_rate), d.gimbal_rate.to_degrees()),
                )?
                .to_radians(),
                mount: d.mount,
                encoder_noise: nonneg(
                    "sensors.camera.encoder_noise",
                    f(c.and_then(|c| c.encoder_noise), d.encoder_noise.to_degrees()),
                )?
                .to_radians(),
            };
            if cfg.fov >= std::f64::consts::PI {
                return Err(err("sensors.camera.fov", "must be below 180 degrees"));
            }
            if cfg.dropout > 1.0 {
                return Err(err("sensors.camera.dropout", "is a probability: at most 1"));
            }
            if cfg.range_min >= cfg.range_max {
                return Err(err("sensors.camera.range_min", "must be below range_max"));
            }
            Some(cfg)
        }
    };
    let tf = sensors.and_then(|s| s.target.as_ref());
    let dtf = TargetFeedConfig {
        rate: law_rate,
        ..TargetFeedConfig::default()
    };
    let target_feed = TargetFeedConfig {
        rate: pos("sensors.target.rate", tf.and_then(|t| t.rate).unwrap_or(dtf.rate))?,
        position_noise: nonneg(
            "sensors.target.position_noise",
            tf.and_then(|t| t.position_noise).unwrap_or(0.0),
        )?,
        velocity_noise: nonneg(
            "sensors.target.velocity_noise",
            tf.and_then(|t| t.velocity_noise).unwrap_or(0.0),
        )?,
    };
    let de = EstimatorConfig::default();
    let e = s.estimator;
    agent.estimator = EstimatorConfig {
        process_noise: pos(
            "estimator.process_noise",
            e.and_then(|e| e.process_noise).unwrap_or(de.process_noise),
        )?,
        velocity_decay: pos(
            "estimator.velocity_decay",
            e.and_then(|e| e.velocity_decay).unwrap_or(de.velocity_decay),
        )?,
        lidar_range_sigma: pos(
            "estimator.lidar_range_sigma",
            e.and_then(|e| e.lidar_range_sigma)
                .unwrap_or(de.lidar_range_sigma),
        )?,
        lidar_bearing_sigma: pos(
            "estimator.lidar_bearing_sigma",
            e.and_then(|e| e.lidar_bearing_sigma)
                .unwrap_or(de.lidar_bearing_sigma.to_degrees()),
        )?
        .to_radians(),
    };
    let w = s.wind;
    let wind = WindConfig {
        mean: match w.and_then(|w| w.mean.as_ref()) {
            Some(m) => vec3("wind.mean", m)?,
            None => Vec3::zeros(),
        },
        turbulence: nonneg("wind.turbulence", w.and_then(|w| w.turbulence).unwrap_or(0.0))?,
        time_constant: pos(
            "wind.time_constant",
            w.and_then(|w| w.time_constant).unwrap_or(2.0),
        )?,
    };
    let ground = v.ground.unwrap_or(0.0);
    if !ground.is_finite() {
        return Err(err("vehicle.ground", "must be a finite number"));
    }
    let initial: Vec<Vec3> = initial
        .iter()
        .zip(agent_z)
        .map(|(p, z)| Vec3::new(p.x, p.y, z.unwrap_or(ground)))
        .collect();
    for (i, p) in initial.iter().enumerate() {
        if p.z < ground {
            return Err(err(&format!("agents[{i}].position"), "starts below the ground"));
        }
    }
    let tz = target_z.unwrap_or(altitude);
    let lift = |p: Vec2| Vec3::new(p.x, p.y, tz);
    let target = match *target {
        Target::Stationary { position } => Target::Stationary {
            position: lift(position),
        },
        Target::Straight { position, velocity } => Target::Straight {
            position: lift(position),
            velocity: Vec3::new(velocity.x, velocity.y, 0.0),
        },
        Target::Circle {
            center,
            radius,
            speed,
            phase,
            direction,
        } => Target::Circle {
            center: lift(center),
            radius,
            speed,
            phase,
            direction,
        },
    };
    Ok(VehicleSetup {
        world: WorldConfig {
            airframe,
            params,
            physics_rate,
            position_rate,
            law_rate,
            settle: nonneg("vehicle.settle", v.settle.unwrap_or(2.0))?,
            duration,
            agent,
            lidar,
            camera,
            shape: BodyShape::default(),
            target_feed,
            wind,
            seed: v.seed.unwrap_or(0),
            ground,
        },
        initial,
        target,
    })
}

fn apply_airframe(a: &mut Airframe, r: &RawAirframe) -> Result<(), FieldError> {
    let f = |name: &str| format!("vehicle.airframe.{name}");
    if let Some(m) = r.mass {
        a.mass = pos(&f("mass"), m)?;
    }
    if let Some(i) = &r.inertia {
        a.inertia = vec3(&f("inertia"), i)?;
    }
    if r.layout.is_some() || r.arm.is_some() {
        let layout = match r.layout.as_deref() {
            Some("hex-x") => cordon_vehicle::airframe::Layout::HexX,
            Some("quad-x") => cordon_vehicle::airframe::Layout::QuadX,
            None => match a.rotors.len() {
                4 => cordon_vehicle::airframe::Layout::QuadX,
                _ => cordon_vehicle::airframe::Layout::HexX,
            },
            Some(other) => {
                return Err(err(
                    &f("layout"),
                    format!("unknown layout \"{other}\" (hex-x, quad-x)"),
                ));
            }
        };
        let arm = match r.arm {
            Some(v) => pos(&f("arm"), v)?,
            None => a.rotors.iter().map(|r| r.position.xy().norm()).sum::<f64>() / a.rotors.len() as f64,
        };
        a.rotors = layout.rotors_at(arm, 0.0);
    }
    let set = |slot: &mut f64, v: Option<f64>, name: &str, positive: bool| -> Result<(), FieldError> {
        if let Some(v) = v {
            *slot = if positive {
                pos(&f(name), v)?
            } else {
                nonneg(&f(name), v)?
            };
        }
        Ok(())
    };
    set(&mut a.motor_constant, r.motor_constant, "motor_constant", true)?;
    set(
        &mut a.moment_constant,
        r.moment_constant,
        "moment_constant",
        false,
    )?;
    set(&mut a.max_rotor_speed, r.max_rotor_speed, "max_rotor_speed", true)?;
    set(&mut a.motor_time_up, r.motor_time_up, "motor_time_up", false)?;
    set(
        &mut a.motor_time_down,
        r.motor_time_down,
        "motor_time_down",
        false,
    )?;
    set(&mut a.rotor_drag, r.rotor_drag, "rotor_drag", false)?;
    set(&mut a.esc_offset, r.esc_offset, "esc_offset", false)?;
    set(&mut a.esc_scaling, r.esc_scaling, "esc_scaling", true)?;
    set(
        &mut a.rotational_drag,
        r.rotational_drag,
        "rotational_drag",
        false,
    )?;
    if let Some(d) = &r.linear_drag {
        a.linear_drag = vec3(&f("linear_drag"), d)?;
    }
    if a.name.ends_with("(modified)") {
        return Ok(());
    }
    a.name = format!("{} (modified)", a.name);
    Ok(())
}

/// Hands a vehicle run's frames to a planar recorder: positions, commands
/// and the target in the horizontal plane; distances as the vehicles have
/// them (3D).
pub(crate) struct Planar<'r, R> {
    inner: &'r mut R,
    positions: Vec<Vec2>,
    commands: Vec<Vec2>,
}

impl<'r, R> Planar<'r, R> {
    /// Hands the frames of a run of `n` vehicles to `inner`.
    pub(crate) fn new(inner: &'r mut R, n: usize) -> Self {
        Planar {
            inner,
            positions: vec![Vec2::zeros(); n],
            commands: vec![Vec2::zeros(); n],
        }
    }
}

/// A planar recorder's frames, and the same instants to a second vehicle
/// recorder (a log) if there is one.
struct Both<'r, 'x, R> {
    planar: Planar<'r, R>,
    extra: Option<&'x mut (dyn VehicleRecorder + Send)>,
}

impl<R: Recorder<2>> VehicleRecorder for Both<'_, '_, R> {
    fn record(&mut self, f: &VehicleFrame<'_>) -> Result<(), RecordError> {
        self.planar.record(f)?;
        match &mut self.extra {
            Some(x) => x.record(f),
            None => Ok(()),
        }
    }
}

impl<R: Recorder<2>> VehicleRecorder for Planar<'_, R> {
    fn record(&mut self, f: &VehicleFrame<'_>) -> Result<(), RecordError> {
        let fr = f.frame;
        for (p, q) in self.positions.iter_mut().zip(fr.positions) {
            *p = q.xy();
        }
        for (u, v) in self.commands.iter_mut().zip(fr.commands) {
            *u = v.xy();
        }
        let frame = Frame {
            t: fr.t,
            positions: &self.positions,
            commands: &self.commands,
            target_position: fr.target_position.xy(),
            target_velocity: fr.target_velocity.xy(),
            // The vehicle model gives its distances (in 3D); computed from
            // these planar positions they would differ.
            edge_distances: fr.edge_distances,
            target_distances: fr.target_distances,
            lyapunov: fr.lyapunov,
            full: fr.full,
            applied: fr.applied,
            measured: fr.measured,
        };
        self.inner.record(&frame)
    }
}

/// The scenario's law as the vehicle model's agents run it.
pub fn paper_law(sc: &Scenario) -> PaperLaw {
    match sc.law {
        LawKind::Blf => match sc.safe(sc.blf()) {
            Some(s) => PaperLaw::SafeBlf(s),
            None => PaperLaw::Blf(sc.blf()),
        },
        LawKind::Qlf => match sc.safe(sc.qlf()) {
            Some(s) => PaperLaw::SafeQlf(s),
            None => PaperLaw::Qlf(sc.qlf()),
        },
    }
}

/// Runs a vehicle scenario: the planar report every output uses, and the
/// vehicle report.
pub fn simulate<R: Recorder<2> + Send>(
    sc: &Scenario,
    setup: &VehicleSetup,
    recorder: &mut R,
) -> Result<(Report<2>, VehicleReport), SimError> {
    simulate_with(sc, setup, recorder, None)
}

/// [`simulate`], handing every law instant to `extra` as well (a log).
pub fn simulate_with<R: Recorder<2> + Send>(
    sc: &Scenario,
    setup: &VehicleSetup,
    recorder: &mut R,
    extra: Option<&mut (dyn VehicleRecorder + Send)>,
) -> Result<(Report<2>, VehicleReport), SimError> {
    let n = sc.formation.len();
    let mut both = Both {
        planar: Planar::new(recorder, n),
        extra,
    };
    let law = paper_law(sc);
    let report = world::run_paper(
        &sc.formation,
        &setup.target,
        &law,
        &setup.world,
        &setup.initial,
        &mut both,
    )?;
    let planar_report = Report {
        steps: report.steps,
        wall_seconds: report.wall_seconds,
        metrics: report.metrics.clone(),
        final_positions: report.final_positions.iter().map(|p| p.xy()).collect(),
        solver: None,
        command_chatter: Vec::new(),
        obstacle_margin: None,
    };
    Ok((planar_report, report))
}

/// `summary.json`'s `outcome` object.
pub fn outcome_json(o: &Outcome) -> serde_json::Value {
    serde_json::json!({
        "within_bounds": o.within_bounds,
        "settle_time": o.settle_time,
        "standoff_settle_time": o.standoff_settle_time,
        "convergence": o.convergence.as_str(),
        "standoff_oscillation": o.standoff_oscillation,
    })
}

/// The kinematic `summary.json` text with a vehicle run's additions:
/// `outcome` and `vehicle` (model, rates, when the law started, estimation
/// errors, physics steps, offboard losses).
pub fn summary_json(base: &str, setup: &VehicleSetup, r: &VehicleReport) -> String {
    let mut v: serde_json::Value = match serde_json::from_str(base) {
        Ok(v) => v,
        Err(_) => return base.to_string(),
    };
    if let Some(m) = v.as_object_mut() {
        m.insert("outcome".into(), outcome_json(&r.outcome));
        let w = &setup.world;
        m.insert(
            "vehicle".into(),
            serde_json::json!({
                "model": w.airframe.name,
                "physics_rate": w.physics_rate,
                "position_rate": w.position_rate,
                "law_rate": w.law_rate,
                "law_start": r.law_start,
                "physics_steps": r.physics_steps,
                "lidar": w.lidar.is_some(),
                "camera": w.camera.is_some(),
                "max_estimation_error": r.max_estimation_error,
                "rms_estimation_error": r.rms_estimation_error,
                "offboard_lost": r.offboard_lost,
                "final_altitudes": r.final_positions.iter().map(|p| p.z).collect::<Vec<_>>(),
            }),
        );
    }
    let mut s = serde_json::to_string_pretty(&v).unwrap_or_else(|_| base.to_string());
    s.push('\n');
    s
}

/// The largest speed of the target (m/s), as the kinematic check reads it.
pub fn target_speed(setup: &VehicleSetup) -> f64 {
    setup.target.max_speed()
}

/// What `cordon check` prints about a vehicle set-up.
pub fn describe(setup: &VehicleSetup) -> String {
    use std::fmt::Write as _;
    let w = &setup.world;
    let a = &w.airframe;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  vehicles: {} ({} rotors, {:.3} kg, full thrust {:.1} N, hovers at {:.3} of it, motor command {:.3})",
        a.name,
        a.rotors.len(),
        a.mass,
        a.max_thrust(),
        a.hover_thrust(),
        a.hover_command()
    );
    let _ = writeln!(
        s,
        "    take off to {} m, hover {} s, then the law at {} Hz; physics {} Hz, position loop {} Hz",
        w.agent.altitude, w.settle, w.law_rate, w.physics_rate, w.position_rate
    );
    let d = cordon_vehicle::autopilot::Px4Params::default();
    let changed: Vec<String> = cordon_vehicle::autopilot::Px4Params::NAMES
        .iter()
        .filter_map(|n| {
            let (v, dv) = (w.params.get(n)?, d.get(n)?);
            (v != dv).then(|| format!("{n} = {}", crate::app::short(v)))
        })
        .collect();
    let _ = writeln!(
        s,
        "    PX4 parameters other than PX4's defaults: {}",
        changed.join(", ")
    );
    match &w.lidar {
        Some(l) => {
            let _ = writeln!(
                s,
                "    lidar: {} Hz, {} rays, {}-{} m, range noise {} m",
                l.rate, l.beams, l.range_min, l.range_max, l.range_noise
            );
        }
        None => {
            let _ = writeln!(s, "    lidar: off");
        }
    }
    match &w.camera {
        Some(c) => {
            let _ = writeln!(
                s,
                "    camera: {} Hz, {:.0}° field of view, {}-{} m, errors {} m + {} d across and {} m + {} d² along the sight line, {} dropouts, gimbal {:.0}°/s",
                c.rate,
                c.fov.to_degrees(),
                c.range_min,
                c.range_max,
                c.noise_base,
                c.noise_lateral,
                c.noise_base,
                c.noise_depth,
                c.dropout,
                c.gimbal_rate.to_degrees()
            );
        }
        None => {
            let _ = writeln!(s, "    camera: off (neighbours' positions known exactly)");
        }
    }
    let t = &w.target_feed;
    let _ = writeln!(
        s,
        "    target feed: {} Hz, noise {} m and {} m/s; wind {:?} m/s with gusts of {} m/s",
        t.rate,
        t.position_noise,
        t.velocity_noise,
        [w.wind.mean.x, w.wind.mean.y, w.wind.mean.z],
        w.wind.turbulence
    );
    s
}
