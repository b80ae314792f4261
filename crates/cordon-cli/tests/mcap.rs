//! MCAP logs end to end: `cordon run --log` writes one, `cordon replay`
//! rebuilds the run from it, and bad logs are refused without output.

#[path = "common/scratch.rs"]
mod scratch;
use scratch::Scratch;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cordon_cli::bus::{self, AgentMsg, AgentPhase, Keys, Truth};
use cordon_cli::mcap_log::{McapLog, Source};

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> Scratch {
    Scratch::new("mcap", name, true)
}

fn run(args: &[&str]) -> Output {
    cordon().args(args).output().unwrap()
}

fn run_ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(
        o.status.success(),
        "cordon {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Three hexarotors about a moving target, short: the triangle's order and
/// all three edges are in play; the lidar on, the neighbours' positions
/// known exactly (no camera).
const SCENARIO: &str = r#"
name = "log-triangle"
duration = 6.0
law = "blf"

[control]
target_gain = 0.03
formation_gain = 0.01
max_speed = 1.0
rate = 30.0

[target]
motion = "straight"
position = [2.0, 1.0]
velocity = [0.1, 0.05]

[[agents]]
id = "A1"
position = [0.0, 0.0, 0.0]
standoff = 2.0

[[agents]]
id = "A2"
position = [1.0, 1.732, 0.0]
standoff = 2.0

[[agents]]
id = "A3"
position = [2.0, 0.0, 0.0]
standoff = 2.0

[[edges]]
between = ["A1", "A2"]
desired = 2.0
lower = 1.5
upper = 2.5

[[edges]]
between = ["A2", "A3"]
desired = 2.0
lower = 1.5
upper = 2.5

[[edges]]
between = ["A3", "A1"]
desired = 2.0
lower = 1.5
upper = 2.5

[vehicle]
model = "typhoon-h480"
altitude = 1.5
settle = 0.5
physics_rate = 250.0
seed = 3

[sensors.camera]
enabled = false
"#;

/// A scenario file in `dir`.
fn scenario_file(dir: &Path) -> PathBuf {
    let p = dir.join("triangle.toml");
    std::fs::write(&p, SCENARIO).unwrap();
    p
}

/// Runs the scenario with `--log` into `dir/run`: the run directory.
fn logged_run(dir: &Path) -> PathBuf {
    logged_run_of(&scenario_file(dir), &dir.join("run"))
}

/// Runs `sc` with `--log` into `out`.
fn logged_run_of(sc: &Path, out: &Path) -> PathBuf {
    run_ok(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--log",
        "-q",
    ]);
    out.to_path_buf()
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// Whether two JSON values are equal, numbers within 1e-9 relative; the
/// first difference's path otherwise.
fn same(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Result<(), String> {
    use serde_json::Value::*;
    match (a, b) {
        (Number(x), Number(y)) if close(x.as_f64().unwrap(), y.as_f64().unwrap()) => Ok(()),
        (Object(x), Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            if kx != ky {
                return Err(format!("{path}: keys {kx:?} and {ky:?}"));
            }
            x.iter()
                .try_for_each(|(k, v)| same(v, &y[k], &format!("{path}.{k}")))
        }
        (Array(x), Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (p, q))| same(p, q, &format!("{path}[{i}]"))),
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} and {b}")),
    }
}

/// Replays `run_dir/log.mcap` into `replay_dir` and checks that the replay
/// has the run's summary (timings and the physics aside) and time series;
/// the replay's summary.
fn check_replay_reproduces(run_dir: &Path, replay_dir: &Path) -> serde_json::Value {
    let log = run_dir.join("log.mcap");
    assert!(log.is_file());
    let printed = run_ok(&[
        "replay",
        log.to_str().unwrap(),
        "--out",
        replay_dir.to_str().unwrap(),
    ]);
    assert!(printed.contains(": replay of"), "{printed}");
    assert!(printed.contains("wrote"), "{printed}");
    let mut a = json(&run_dir.join("summary.json"));
    let mut b = json(&replay_dir.join("summary.json"));
    let full = b.clone();
    // What only the physics knows is in the run's `vehicle`; the replay
    // says what the log knows in `replay`.
    let vehicle = a.as_object_mut().unwrap().remove("vehicle").unwrap();
    let replay = b.as_object_mut().unwrap().remove("replay").unwrap();
    for s in [&mut a, &mut b] {
        s.as_object_mut().unwrap().remove("wall_seconds");
    }
    same(&a, &b, "summary").unwrap();
    for k in [
        "law_start",
        "max_estimation_error",
        "rms_estimation_error",
        "offboard_lost",
    ] {
        same(&vehicle[k], &replay[k], k).unwrap();
    }
    assert_eq!(
        std::fs::read_to_string(run_dir.join("timeseries.csv")).unwrap(),
        std::fs::read_to_string(replay_dir.join("timeseries.csv")).unwrap()
    );
    assert!(replay_dir.join("distances.png").is_file());
    assert!(!replay_dir.join("log.mcap").exists());
    full
}

#[test]
fn replaying_a_run_log_reproduces_the_runs_summary_and_time_series() {
    let dir = scratch("reproduce");
    let s = check_replay_reproduces(&logged_run(&dir), &dir.join("replay"));
    // The comparison has something to compare: every edge and agent, the
    // agents moving.
    assert_eq!(s["edges"].as_array().unwrap().len(), 3);
    assert_eq!(s["agents"].as_array().unwrap().len(), 3);
    assert!(s["steps"].as_u64().unwrap() > 150, "{}", s["steps"]);
    assert!(
        s["max_control_norm"].as_f64().unwrap() > 0.1,
        "{}",
        s["max_control_norm"]
    );
}

#[test]
fn replaying_a_logged_table_row_with_cameras_reproduces_its_estimates() {
    let dir = scratch("reproduce-camera");
    let sc = dir.join("table1-case4.toml");
    std::fs::write(&sc, table1_case4().replace("duration = 200.0", "duration = 5.0")).unwrap();
    let s = check_replay_reproduces(&logged_run_of(&sc, &dir.join("run")), &dir.join("replay"));
    assert!(
        s["replay"]["max_estimation_error"].as_f64().unwrap() > 0.0,
        "{}",
        s["replay"]
    );
    assert!(
        s["max_control_norm"].as_f64().unwrap() > 0.1,
        "{}",
        s["max_control_norm"]
    );
}

/// Topic → (schema name, schema encoding, message encoding, messages).
fn channels(log: &Path) -> BTreeMap<String, (String, String, String, usize)> {
    let bytes = std::fs::read(log).unwrap();
    let mut out: BTreeMap<String, (String, String, String, usize)> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let c = &m.channel;
        let (name, enc) = c.schema.as_ref().map_or((String::new(), String::new()), |s| {
            (s.name.clone(), s.encoding.clone())
        });
        let e = out
            .entry(c.topic.clone())
            .or_insert((name, enc, c.message_encoding.clone(), 0));
        e.3 += 1;
        let _: serde_json::Value = serde_json::from_slice(&m.data).expect("messages are JSON");
    }
    out
}

#[test]
fn a_run_log_holds_its_scenario_the_bus_channels_and_foxglove_scenes() {
    let dir = scratch("channels");
    let run_dir = logged_run(&dir);
    let log = run_dir.join("log.mcap");
    let ch = channels(&log);
    let steps = json(&run_dir.join("summary.json"))["steps"].as_u64().unwrap() as usize;
    let want = [
        ("cordon/world/truth", "cordon.Truth"),
        ("cordon/agent/A1/state", "cordon.AgentMsg"),
        ("cordon/agent/A3/state", "cordon.AgentMsg"),
        ("cordon/foxglove/scene", "foxglove.SceneUpdate"),
        ("cordon/foxglove/tf", "foxglove.FrameTransforms"),
        ("cordon/foxglove/pose/A2", "foxglove.PoseInFrame"),
    ];
    for (topic, schema) in want {
        let (name, enc, msg_enc, n) = ch.get(topic).unwrap_or_else(|| panic!("no {topic} in {ch:?}"));
        assert_eq!(name, schema, "{topic}");
        assert_eq!(enc, "jsonschema", "{topic}");
        assert_eq!(msg_enc, "json", "{topic}");
        assert_eq!(*n, steps, "{topic}: one message per law instant");
    }
    let bytes = std::fs::read(&log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let idx = summary
        .attachment_indexes
        .iter()
        .find(|a| a.name == "scenario.toml")
        .expect("the scenario attachment");
    let att = mcap::read::attachment(&bytes, idx).unwrap();
    assert_eq!(std::str::from_utf8(&att.data).unwrap(), SCENARIO);
    let meta = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "cordon")
        .expect("the cordon metadata");
    let meta = mcap::read::metadata(&bytes, meta).unwrap().metadata;
    assert_eq!(meta["prefix"], "cordon");
    assert_eq!(meta["version"], env!("CARGO_PKG_VERSION"));
    // Zstandard chunks.
    assert!(mcap::read::LinearReader::new(&bytes).unwrap().any(|r| matches!(
        r.unwrap(),
        mcap::records::Record::Chunk { header, .. } if header.compression == "zstd"
    )));
}

#[test]
fn replay_refuses_a_missing_file_a_non_mcap_file_and_a_log_without_a_scenario() {
    let dir = scratch("bad");
    let out = dir.join("out");
    let not_mcap = dir.join("notes.mcap");
    std::fs::write(&not_mcap, "just text\n").unwrap();
    let bare = dir.join("bare.mcap");
    {
        let mut w =
            mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&bare).unwrap())).unwrap();
        let ch = w
            .add_channel(0, "cordon/world/truth", "json", &BTreeMap::new())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            },
            b"{}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let truncated = dir.join("truncated.mcap");
    let whole = std::fs::read(logged_run(&dir).join("log.mcap")).unwrap();
    std::fs::write(&truncated, &whole[..whole.len() / 2]).unwrap();
    for (log, says) in [
        (dir.join("absent.mcap"), "cannot read"),
        (not_mcap, "is not an MCAP file"),
        (bare, "has no scenario.toml attachment"),
        (truncated, "is not a complete MCAP file"),
    ] {
        let o = run(&["replay", log.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", log.display());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{}: {err}", log.display());
        assert!(err.contains(log.to_str().unwrap()), "{err}");
        assert!(!out.exists(), "{} left {}", log.display(), out.display());
    }
}

fn truth(t: f64) -> Truth {
    Truth {
        t,
        target_position: [5.0, 5.0, 4.0],
        target_velocity: [0.0; 3],
        vehicles: ["A1", "A2"]
            .iter()
            .enumerate()
            .map(|(k, id)| bus::VehicleTruth {
                id: id.to_string(),
                position: [k as f64, 0.0, 0.1],
                velocity: [0.0; 3],
                attitude: [1.0, 0.0, 0.0, 0.0],
                mode: "takeoff".into(),
            })
            .collect(),
        wind: [0.0; 3],
    }
}

fn climbing(t: f64) -> AgentMsg {
    AgentMsg {
        t,
        phase: AgentPhase::Climbing,
        law_start: None,
        position: [0.0, 0.0, 0.1],
        velocity: [0.0; 3],
        attitude: [1.0, 0.0, 0.0, 0.0],
        setpoint: [0.0, 0.0, 1.0],
        target_distance: None,
        estimates: Vec::new(),
        failsafe: None,
    }
}

fn table1_case4() -> String {
    std::fs::read_to_string(format!(
        "{}/../../scenarios/table1-case4.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn replay_refuses_a_log_in_which_no_agent_started_its_law() {
    let dir = scratch("unstarted");
    let path = dir.join("climb.mcap");
    let text = table1_case4();
    let keys = Keys::new("lab").unwrap();
    let mut log = McapLog::create(&path, &Source::new(&text), keys.clone()).unwrap();
    for i in 0..5 {
        let t = i as f64 * 0.1;
        log.record(&keys.truth(), &bus::encode(&truth(t))).unwrap();
        for id in ["A1", "A2"] {
            log.record(&keys.agent(id), &bus::encode(&climbing(t))).unwrap();
        }
    }
    log.finish().unwrap();
    let out = dir.join("out");
    let o = run(&["replay", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no agent started its law"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_log_not_finished_leaves_no_file_behind() {
    let dir = scratch("unfinished");
    let path = dir.join("gone.mcap");
    let text = table1_case4();
    {
        let mut log = McapLog::create(&path, &Source::new(&text), Keys::new("cordon").unwrap()).unwrap();
        log.record("cordon/world/truth", &bus::encode(&truth(1.0)))
            .unwrap();
    }
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn unknown_keys_are_kept_without_a_schema_and_bad_messages_are_refused() {
    let dir = scratch("unknown");
    let path = dir.join("mixed.mcap");
    let text = table1_case4();
    let keys = Keys::new("cordon").unwrap();
    let mut log = McapLog::create(&path, &Source::new(&text), keys.clone()).unwrap();
    log.record("cordon/extra/note", br#"{"t": 2.5, "text": "hello"}"#)
        .unwrap();
    let e = log
        .record(&keys.truth(), b"{\"t\": 1.0}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("cordon/world/truth") && e.contains("Truth"), "{e}");
    let e = log
        .record("cordon/extra/note", b"not json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a JSON message"), "{e}");
    log.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(msgs.len(), 1, "the refused messages were written");
    assert_eq!(msgs[0].channel.topic, "cordon/extra/note");
    assert!(msgs[0].channel.schema.is_none());
    assert_eq!(msgs[0].log_time, 2_500_000_000);
}

#[test]
fn run_log_needs_a_vehicle_scenario_and_writes_nothing_without_one() {
    let dir = scratch("kinematic");
    let out = dir.join("out");
    let o = run(&["run", "stationary", "--out", out.to_str().unwrap(), "--log"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--log") && err.contains("[vehicle]"), "{err}");
    assert!(!out.exists());
}
