//! `cordon replay LOG.mcap --out DIR`: a run's `summary.json`,
//! `timeseries.csv` and plots rebuilt from an MCAP log ([`crate::mcap_log`]),
//! from nothing but what the log holds: its `scenario.toml` attachment, the
//! truth and the agents' states.
//!
//! The law's window runs from the latest of the agents' first `law_start`s
//! for the scenario's `duration` (to within half a physics step, as a
//! vehicle run ends). At each truth message in it the frame the metrics
//! see is rebuilt as a vehicle run builds it: true positions, distances and
//! W from the truth; each agent's command and estimates from its latest
//! state message at or before that instant. So the replay of a `cordon run
//! --log` reproduces the run's `summary.json` (timings aside); its
//! `vehicle` object, which needs the physics, is replaced by `replay`
//! (when the law started, instants replayed, the estimation errors, the
//! vehicles that fell back from offboard to hold, their final altitudes).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use cordon_core::law::Law as _;
use cordon_core::metrics::{EdgeDistances, Frame, Measured, Metrics, TargetDistances};
use cordon_core::sim::{Recorder, Report};
use cordon_vehicle::autopilot::Mode;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::outcome::{Outcome, OutcomeTracker};
use cordon_vehicle::world::{VehicleFrame, VehicleRecorder};

use crate::app::{self, AppError};
use crate::bus::{self, AgentMsg, Keys, Topic, Truth};
use crate::mcap_log::{Source, METADATA_NAME, SCENARIO_ATTACHMENT};
use crate::output::{summary_json as base_summary, CsvRecorder, PlotTrace};
use crate::plot::{self, Run};
use crate::scenario::{LawKind, Scenario};
use crate::show::num;
use crate::staging::{check_out_dir, Staging, RUN_FILES};

/// A log read back: its scenario and its truth and agent messages.
pub struct Log {
    /// What the log is called in messages (its path as given).
    pub name: String,
    /// The scenario, with the overrides it ran with.
    pub scenario: Scenario,
    /// The key prefix.
    pub keys: Keys,
    /// The truth messages, in time order.
    pub truths: Vec<Truth>,
    /// Each agent's state messages in time order, in scenario order.
    pub agents: Vec<Vec<AgentMsg>>,
    /// The metadata record `cordon`.
    pub metadata: BTreeMap<String, String>,
}

fn input(name: &str, what: impl std::fmt::Display) -> AppError {
    AppError::Input(format!("{name}: {what}"))
}

/// Reads a log: its scenario attachment (validated), metadata and every
/// truth and agent-state message. A missing file, one that is not MCAP, a
/// log without `scenario.toml` or with a message that does not decode is
/// an input error naming what is wrong.
pub fn read(path: &Path) -> Result<Log, AppError> {
    let name = path.display().to_string();
    if path.is_dir() {
        return Err(input(&name, "is a directory, not an MCAP log"));
    }
    let bytes = std::fs::read(path).map_err(|e| input(&name, format!("cannot read: {e}")))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(input(
            &name,
            "is not an MCAP file (it does not start with MCAP's magic bytes)",
        ));
    }
    let broken = |e: mcap::McapError| input(&name, format!("is not a complete MCAP file: {e}"));
    let mut scenario_text: Option<Vec<u8>> = None;
    let mut metadata = BTreeMap::new();
    for record in mcap::read::LinearReader::new(&bytes).map_err(broken)? {
        match record.map_err(broken)? {
            mcap::records::Record::Attachment { header, data, .. } if header.name == SCENARIO_ATTACHMENT => {
                scenario_text = Some(data.into_owned());
            }
            mcap::records::Record::Metadata(m) if m.name == METADATA_NAME => metadata = m.metadata,
            _ => {}
        }
    }
    let text = scenario_text.ok_or_else(|| {
        input(
            &name,
            format!(
                "has no {SCENARIO_ATTACHMENT} attachment, so its scenario is unknown (not a cordon log?)"
            ),
        )
    })?;
    let text = String::from_utf8(text).map_err(|_| {
        input(
            &name,
            format!("its {SCENARIO_ATTACHMENT} attachment is not UTF-8 text"),
        )
    })?;
    let law = match metadata.get("law") {
        Some(l) => Some(
            LawKind::parse(l)
                .ok_or_else(|| input(&name, format!("its metadata names an unknown law {l:?}")))?,
        ),
        None => None,
    };
    let seed = match metadata.get("seed") {
        Some(s) => Some(
            s.parse::<u64>()
                .map_err(|_| input(&name, format!("its metadata has a bad seed {s:?}")))?,
        ),
        None => None,
    };
    let source = Source {
        text: &text,
        name: metadata
            .get("scenario_name")
            .map_or(SCENARIO_ATTACHMENT, String::as_str),
        law,
        seed,
    };
    let scenario = source
        .load()
        .map_err(|e| input(&name, format!("its {SCENARIO_ATTACHMENT}: {e}")))?;
    if scenario.vehicle.is_none() {
        return Err(input(
            &name,
            format!(
                "its scenario {} has no [vehicle] section: replay reads logs of vehicle runs",
                scenario.name
            ),
        ));
    }
    let keys = Keys::new(metadata.get("prefix").map_or(bus::DEFAULT_PREFIX, String::as_str))
        .map_err(|e| input(&name, format!("its metadata: {e}")))?;
    let mut truths = Vec::new();
    let mut agents: Vec<Vec<AgentMsg>> = vec![Vec::new(); scenario.agent_ids.len()];
    for m in mcap::MessageStream::new(&bytes).map_err(broken)? {
        let m = m.map_err(broken)?;
        let topic = &m.channel.topic;
        let bad = |e: String| {
            input(
                &name,
                format!("the message on {topic} logged at {} ns: {e}", m.log_time),
            )
        };
        match keys.parse(topic) {
            Some((Topic::Truth, _)) => truths.push(bus::decode::<Truth>(&m.data).map_err(bad)?),
            Some((Topic::Agent, id)) => {
                if let Some(k) = scenario.agent_ids.iter().position(|a| a == id) {
                    agents[k].push(bus::decode::<AgentMsg>(&m.data).map_err(bad)?);
                }
            }
            _ => {}
        }
    }
    truths.sort_by(|a, b| a.t.total_cmp(&b.t));
    for a in &mut agents {
        a.sort_by(|x, y| x.t.total_cmp(&y.t));
    }
    Ok(Log {
        name,
        scenario,
        keys,
        truths,
        agents,
        metadata,
    })
}

/// What a replay found besides the planar report.
pub struct Replayed {
    /// The report every output uses (`wall_seconds`: the replay's time).
    pub report: Report<2>,
    /// The vehicle run's outcome over the window.
    pub outcome: Outcome,
    /// When the law started: the latest of the agents' first `law_start`s (s).
    pub law_start: f64,
    /// Agents whose state never showed a started law.
    pub not_started: Vec<String>,
    /// Largest |estimated − true| neighbour distance (m).
    pub max_estimation_error: f64,
    /// Its root mean square (m).
    pub rms_estimation_error: f64,
    /// Vehicles that fell back from offboard to hold in the window.
    pub offboard_lost: usize,
    /// Their altitudes at the last instant (m).
    pub final_altitudes: Vec<f64>,
}

/// The law window's frames of `log`, handed to `recorder` as a vehicle run
/// hands its own (horizontal plane, 3D distances); the metrics over them.
pub fn summarise<R: Recorder<2>>(log: &Log, recorder: &mut R) -> Result<Replayed, AppError> {
    let started = Instant::now();
    let sc = &log.scenario;
    let setup = sc.vehicle.as_ref().expect("read() keeps vehicle scenarios only");
    let formation = &sc.formation;
    let ids = &sc.agent_ids;
    let n = ids.len();
    let starts: Vec<Option<f64>> = log
        .agents
        .iter()
        .map(|msgs| msgs.iter().find_map(|m| m.law_start))
        .collect();
    let t0 = starts
        .iter()
        .flatten()
        .copied()
        .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))))
        .ok_or_else(|| {
            input(
                &log.name,
                "no agent started its law (no agent state has a law_start), so there is no law window to replay",
            )
        })?;
    let not_started: Vec<String> = ids
        .iter()
        .zip(&starts)
        .filter(|(_, s)| s.is_none())
        .map(|(id, _)| id.clone())
        .collect();
    let h = 1.0 / setup.world.physics_rate;
    let duration = sc.duration;
    let window: Vec<&Truth> = log
        .truths
        .iter()
        .filter(|m| m.t >= t0 && m.t - t0 <= duration + 0.5 * h)
        .collect();
    if window.is_empty() {
        return Err(input(
            &log.name,
            format!(
                "no truth message in the law window from t = {} s for {} s",
                num(t0),
                num(duration)
            ),
        ));
    }
    let law = crate::vehicle::paper_law(sc);
    let lyapunov = law.lyapunov();
    let mut metrics = Metrics::new(formation);
    let mut outcome = OutcomeTracker::new(duration, n);
    let mut planar = crate::vehicle::Planar::new(recorder, n);
    let mut positions = vec![Vec3::zeros(); n];
    let mut velocities = vec![Vec3::zeros(); n];
    let mut attitudes = vec![nalgebra::UnitQuaternion::identity(); n];
    let mut modes = vec![Mode::Hold; n];
    let mut commands = vec![Vec3::zeros(); n];
    let mut edge_d = vec![0.0; formation.edges().len()];
    let mut target_d = vec![0.0; n];
    let mut believed = vec![f64::NAN; n];
    let mut estimated = vec![f64::NAN; formation.half_edges().len()];
    let mut cursor = vec![0usize; n];
    let mut lost = vec![false; n];
    let mut flown = vec![false; n];
    let (mut est_max, mut est_sq, mut est_count) = (0.0f64, 0.0f64, 0usize);
    for (i, m) in window.iter().enumerate() {
        for (k, id) in ids.iter().enumerate() {
            let v = m.vehicles.iter().find(|v| v.id == *id).ok_or_else(|| {
                input(
                    &log.name,
                    format!("the truth at t = {} s has no vehicle {id}", m.t),
                )
            })?;
            positions[k] = v.position.into();
            velocities[k] = v.velocity.into();
            attitudes[k] = bus::quaternion(v.attitude);
            modes[k] = match v.mode.as_str() {
                "disarmed" => Mode::Disarmed,
                "takeoff" => Mode::Takeoff {
                    altitude: setup.world.agent.altitude,
                    since: 0.0,
                },
                "offboard" => Mode::Offboard,
                _ => Mode::Hold,
            };
            match v.mode.as_str() {
                "offboard" => flown[k] = true,
                "hold" if flown[k] => lost[k] = true,
                _ => {}
            }
        }
        let xt: Vec3 = m.target_position.into();
        let vt: Vec3 = m.target_velocity.into();
        for k in 0..n {
            target_d[k] = (positions[k] - xt).norm();
        }
        for (d, e) in edge_d.iter_mut().zip(formation.edges()) {
            *d = (positions[e.a] - positions[e.b]).norm();
        }
        // Each agent's latest state at or before this instant.
        for k in 0..n {
            let msgs = &log.agents[k];
            while cursor[k] < msgs.len() && msgs[cursor[k]].t <= m.t {
                cursor[k] += 1;
            }
            let latest = cursor[k].checked_sub(1).map(|c| &msgs[c]);
            commands[k] = latest.map_or(Vec3::zeros(), |a| a.setpoint.into());
            believed[k] = latest.and_then(|a| a.target_distance).unwrap_or(f64::NAN);
            for (slot, he) in formation.span(k, k + 1).enumerate() {
                let j = formation.neighbour_ids(k).get(slot) as usize;
                let est = latest
                    .and_then(|a| a.estimates.iter().find(|e| e.neighbour == ids[j]))
                    .and_then(|e| e.distance)
                    .unwrap_or(f64::NAN);
                estimated[he] = est;
                if est.is_finite() {
                    let err = (est - (positions[k] - positions[j]).norm()).abs();
                    est_max = est_max.max(err);
                    est_sq += err * err;
                    est_count += 1;
                }
            }
        }
        let tr = m.t - t0;
        let last = tr + h > duration || i + 1 == window.len();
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
                target_distances: &believed,
                neighbour_distances: &estimated,
            }),
        };
        metrics.observe(formation, &frame);
        outcome.observe(formation, tr, &edge_d, &target_d);
        planar
            .record(&VehicleFrame {
                frame: &frame,
                time: m.t,
                law_start: t0,
                velocities: &velocities,
                modes: &modes,
                estimated: &estimated,
                attitudes: &attitudes,
                wind: m.wind.into(),
            })
            .map_err(|e| AppError::Failed(anyhow::anyhow!("cannot record the replay: {e}")))?;
    }
    let report = Report {
        steps: window.len(),
        wall_seconds: started.elapsed().as_secs_f64(),
        metrics,
        final_positions: positions.iter().map(|p| p.xy()).collect(),
        solver: None,
        command_chatter: Vec::new(),
        obstacle_margin: None,
    };
    Ok(Replayed {
        report,
        outcome: outcome.outcome(),
        law_start: t0,
        not_started,
        max_estimation_error: est_max,
        rms_estimation_error: if est_count > 0 {
            (est_sq / est_count as f64).sqrt()
        } else {
            0.0
        },
        offboard_lost: lost.iter().filter(|&&l| l).count(),
        final_altitudes: positions.iter().map(|p| p.z).collect(),
    })
}

/// `summary.json` of a replay: the run's keys from the replayed metrics,
/// `outcome`, and `replay` in place of the run's `vehicle`.
pub fn summary_json(log: &Log, r: &Replayed) -> String {
    let base = base_summary(&log.scenario, &r.report);
    let mut v: serde_json::Value = match serde_json::from_str(&base) {
        Ok(v) => v,
        Err(_) => return base,
    };
    if let Some(m) = v.as_object_mut() {
        m.insert("outcome".into(), crate::vehicle::outcome_json(&r.outcome));
        m.insert(
            "replay".into(),
            serde_json::json!({
                "log_version": log.metadata.get("version"),
                "law_start": r.law_start,
                "instants": r.report.steps,
                "agents_not_started": r.not_started,
                "max_estimation_error": r.max_estimation_error,
                "rms_estimation_error": r.rms_estimation_error,
                "offboard_lost": r.offboard_lost,
                "final_altitudes": r.final_altitudes,
            }),
        );
    }
    let mut s = serde_json::to_string_pretty(&v).unwrap_or(base);
    s.push('\n');
    s
}

/// Options of `cordon replay`.
pub struct ReplayArgs {
    /// The log.
    pub log: PathBuf,
    /// Output directory.
    pub out: PathBuf,
    /// Print nothing on standard output.
    pub quiet: bool,
}

/// `cordon replay`: reads the log whole, then writes `summary.json`,
/// `timeseries.csv` and the plots (as the scenario's `[output]` asks) into
/// `--out`, all or nothing.
pub fn replay(args: &ReplayArgs) -> Result<(), AppError> {
    let log = read(&args.log)?;
    check_out_dir(&args.out, RUN_FILES).map_err(AppError::Input)?;
    let mut stage = Staging::new(&args.out, RUN_FILES)?;
    let (replayed, text) = write_into(&log, &mut stage)?;
    let written = stage.commit()?;
    warn_not_started(&log, &replayed);
    if !args.quiet {
        out!("{text}")?;
        let names: Vec<String> = written
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        outln!("  wrote {}: {}", args.out.display(), names.join(", "))?;
    }
    Ok(())
}

/// Warns of agents in `log` that never started their law.
pub fn warn_not_started(log: &Log, replayed: &Replayed) {
    if !replayed.not_started.is_empty() {
        eprintln!(
            "warning: {}: agents {} never started their law; the window starts at the others' latest start",
            log.name,
            replayed.not_started.join(", ")
        );
    }
}

/// Replays `log` into `stage`: `summary.json`, `timeseries.csv` and the
/// plots as the scenario's `[output]` asks. Returns the replay and the
/// text `cordon replay` prints about it.
pub fn write_into(log: &Log, stage: &mut Staging) -> Result<(Replayed, String), AppError> {
    let sc = &log.scenario;
    let mut trace = PlotTrace::new(sc);
    let replayed = if sc.output.timeseries {
        let w = stage.create("timeseries.csv")?;
        let mut csv = CsvRecorder::new(w, sc)?;
        let r = summarise(log, &mut (&mut csv, &mut trace))?;
        let mut inner = csv.finish()?;
        std::io::Write::flush(&mut inner).context("cannot write timeseries.csv")?;
        r
    } else {
        summarise(log, &mut trace)?
    };
    trace.finish();
    stage.write("summary.json", summary_json(log, &replayed).as_bytes())?;
    if sc.output.plots {
        let title = plot::run_title(&sc.name, sc.law.as_str());
        let run = Run {
            title,
            scenario: sc,
            trace: &trace,
            order_changed_at: replayed.report.metrics.order_changed_at(),
        };
        app::write_figures(stage, "", std::slice::from_ref(&run))?;
    }
    let r = &replayed.report;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: replay of {}: {} law, {}, law from t = {} s, {} instants over {} s",
        sc.name,
        log.name,
        sc.law.as_str(),
        app::mode_text(sc),
        num(replayed.law_start),
        r.steps,
        num(sc.duration)
    );
    let _ = writeln!(s, "  {}", app::verdict(sc, r));
    s.push_str(&app::edge_table(sc, r));
    Ok((replayed, s))
}
