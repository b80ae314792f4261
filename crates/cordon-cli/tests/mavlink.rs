//! `cordon world` and `cordon agent` over MAVLink on loopback: the agent
//! flies a world's vehicle to its standoff circle, the world refuses
//! OFFBOARD without a setpoint stream, and a vehicle whose agent dies falls
//! back to hold after COM_OF_LOSS_T. Ports are chosen free by each test;
//! every process is killed when its test ends.
#![cfg(feature = "mavlink")]

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{cordon, drain, free_port, lines, scratch, wait_line, Proc};
use mavlink::dialects::common::{
    MavCmd, MavMessage, MavModeFlag, MavResult, COMMAND_LONG_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::{Connectable, MavConnection, MavHeader, UdpConfig, UdpMode};

/// One Typhoon on the ground at the origin, a stationary target at (6, 2),
/// standoff 3 m at 3 m altitude, no edges.
const ONE_AGENT: &str = r#"
name = "one-agent"
duration = 25.0
law = "blf"

[control]
target_gain = 0.05
formation_gain = 0.004
max_speed = 1.0
rate = 60.0

[target]
motion = "stationary"
position = [6.0, 2.0]

[[agents]]
id = "A1"
position = [0.0, 0.0, 0.0]
standoff = 3.0

[vehicle]
model = "typhoon-h480"
altitude = 3.0
"#;

fn write_scenario(dir: &Path) -> String {
    let p = dir.join("one-agent.toml");
    std::fs::write(&p, ONE_AGENT).unwrap();
    p.to_str().unwrap().to_string()
}

struct Ports {
    client: u16,
    vehicle: u16,
}

fn ports() -> Ports {
    Ports {
        client: free_port(),
        vehicle: free_port(),
    }
}

fn world(scenario: &str, p: &Ports, speed: f64, duration: f64, out: Option<&Path>) -> Proc {
    let mut c = cordon();
    c.args(["world", scenario, "-q", "--speed", &speed.to_string()])
        .args(["--duration", &duration.to_string()])
        .args(["--client-port-base", &p.client.to_string()])
        .args(["--vehicle-port-base", &p.vehicle.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    if let Some(o) = out {
        c.args(["--out", o.to_str().unwrap()]);
    }
    Proc(c.spawn().unwrap())
}

fn agent(scenario: &str, p: &Ports, duration: f64) -> Proc {
    Proc(
        cordon()
            .args(["agent", scenario, "--id", "A1"])
            .args(["--mavlink", &format!("udpin:127.0.0.1:{}", p.client)])
            .args(["--duration", &duration.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

fn world_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("world.json")).unwrap()).unwrap()
}

#[test]
fn an_agent_arms_takes_off_reaches_offboard_and_ends_on_its_standoff_circle() {
    let dir = scratch("circle");
    let sc = write_scenario(&dir);
    let p = ports();
    let out = dir.join("out");
    let mut w = world(&sc, &p, 5.0, 45.0, Some(&out));
    let mut a = agent(&sc, &p, 25.0);
    let rx = lines(&mut a);
    wait_line(&rx, "armed at", Duration::from_secs(20));
    wait_line(&rx, "OFFBOARD at", Duration::from_secs(10));
    wait_line(&rx, "the law starts", Duration::from_secs(20));
    let status = a.wait_for(Duration::from_secs(40));
    let rest = drain(&rx);
    assert!(status.success(), "agent: {status}; {rest}");
    assert!(rest.contains("AUTO.LOITER"), "{rest}");
    assert!(w.wait_for(Duration::from_secs(40)).success());
    let j = world_json(&out);
    let v = &j["vehicles"][0];
    let seen: Vec<&str> = v["modes_seen"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .collect();
    assert_eq!(seen, ["disarmed", "hold", "offboard"], "{v}");
    assert_eq!(v["mode"], "hold", "{v}");
    assert_eq!(v["px4_mode"], "AUTO.LOITER");
    assert_eq!(v["armed"], true);
    let pos: Vec<f64> = v["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let r = ((pos[0] - 6.0).powi(2) + (pos[1] - 2.0).powi(2)).sqrt();
    assert!((r - 3.0).abs() < 0.15, "{r} m from the target, standoff 3 m: {v}");
    assert!((pos[2] - 3.0).abs() < 0.15, "altitude {} m", pos[2]);
    // The law's 60 Hz in the world's clock (setpoints per simulated second;
    // 300 a wall-clock second at --speed 5), some instants lost when the
    // machine is busy with the other tests; at the law's rate in wall time
    // it would be 12.
    let rate = v["setpoint_rate"].as_f64().unwrap();
    assert!(rate > 40.0 && rate < 70.0, "setpoint rate {rate} Hz");
    assert!(v["offboard_lost_at"].is_null(), "{v}");
    // From a setpoint's arrival to the autopilot taking it (wall clock).
    let latency = v["setpoint_latency_ms"]["mean"].as_f64().unwrap();
    assert!(latency < 5.0, "{latency} ms on average");
}

fn client(port: u16) -> mavlink::Connection<MavMessage> {
    let mut c = UdpConfig::new(format!("127.0.0.1:{port}"), UdpMode::Udpin)
        .read_timeout(Duration::from_millis(100))
        .connect::<MavMessage>()
        .unwrap();
    c.set_allow_recv_any_version(true);
    c
}

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

/// Waits for a message `pick` accepts, up to `limit`.
fn expect<T>(
    c: &mavlink::Connection<MavMessage>,
    limit: Duration,
    mut pick: impl FnMut(&MavMessage) -> Option<T>,
) -> T {
    let start = Instant::now();
    while start.elapsed() < limit {
        if let Ok((_, m)) = c.recv() {
            if let Some(x) = pick(&m) {
                return x;
            }
        }
    }
    panic!("not received within {limit:?}");
}

fn command(c: &mavlink::Connection<MavMessage>, command: MavCmd, p1: f32, p2: f32, p3: f32) -> MavResult {
    c.send(
        &GCS,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            param1: p1,
            param2: p2,
            param3: p3,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    )
    .unwrap();
    expect(c, Duration::from_secs(3), |m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
        _ => None,
    })
}

#[test]
fn offboard_is_refused_until_setpoints_stream_then_accepted() {
    let dir = scratch("refused");
    let sc = write_scenario(&dir);
    let p = ports();
    let _w = world(&sc, &p, 1.0, 30.0, None);
    let c = client(p.client);
    let hb = expect(&c, Duration::from_secs(10), |m| match m {
        MavMessage::HEARTBEAT(h) => Some(h.clone()),
        _ => None,
    });
    assert!(!hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(
        command(&c, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let offboard =
        |c: &mavlink::Connection<MavMessage>| command(c, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0);
    assert_eq!(offboard(&c), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    // Now stream zero-velocity setpoints for a moment, as PX4 wants.
    for _ in 0..15 {
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            target_system: 1,
            target_component: 1,
            coordinate_frame: mavlink::dialects::common::MavFrame::MAV_FRAME_LOCAL_NED,
            type_mask: mavlink::dialects::common::PositionTargetTypemask::from_bits_truncate(0x0DC7),
            ..Default::default()
        };
        c.send(&GCS, &MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp))
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(offboard(&c), MavResult::MAV_RESULT_ACCEPTED);
    let mode = expect(&c, Duration::from_secs(5), |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == 6 << 16 => Some(h.base_mode),
        _ => None,
    });
    assert!(mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
}

#[test]
fn a_vehicle_whose_agent_is_killed_falls_back_to_hold_after_com_of_loss_t() {
    let dir = scratch("loss");
    let sc = write_scenario(&dir);
    let p = ports();
    let out = dir.join("out");
    let mut w = world(&sc, &p, 5.0, 30.0, Some(&out));
    let mut a = agent(&sc, &p, 1000.0);
    let rx = lines(&mut a);
    wait_line(&rx, "OFFBOARD at", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(500));
    drop(a);
    assert!(w.wait_for(Duration::from_secs(40)).success());
    let j = world_json(&out);
    let v = &j["vehicles"][0];
    assert_eq!(v["mode"], "hold", "{v}");
    assert_eq!(v["armed"], true);
    let lost = v["offboard_lost_at"].as_f64().expect("offboard lost");
    let last = v["last_setpoint_at"].as_f64().unwrap();
    // COM_OF_LOSS_T = 1 s, checked at the 100 Hz position loop.
    let gap = lost - last;
    assert!((1.0..1.02).contains(&gap), "lost {gap} s after the last setpoint");
    let z = v["position"][2].as_f64().unwrap();
    assert!(z > 0.5, "held at {z} m, not on the ground");
    let vel: f64 = v["velocity"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().powi(2))
        .sum::<f64>();
    assert!(vel.sqrt() < 0.1, "still moving at {} m/s", vel.sqrt());
}

#[test]
fn an_agent_with_neighbours_but_no_bus_is_refused_and_told_to_give_zenoh() {
    let o = cordon()
        .args([
            "agent",
            "table1-case1",
            "--id",
            "A1",
            "--mavlink",
            "udpin:127.0.0.1:9",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("neighbour") && err.contains("--zenoh"), "{err}");
}

#[test]
fn an_agent_names_an_unknown_id_and_lists_the_scenarios_agents() {
    let dir = scratch("id");
    let sc = write_scenario(&dir);
    let o = cordon()
        .args(["agent", &sc, "--id", "B7", "--mavlink", "udpin:127.0.0.1:9"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("B7") && err.contains("A1"), "{err}");
}

#[test]
fn an_agent_whose_arming_is_denied_gives_up_after_its_tries_naming_the_refusal() {
    use mavlink::dialects::common::{
        MavAutopilot, MavState, MavType, COMMAND_ACK_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    };
    let dir = scratch("denied");
    let sc = write_scenario(&dir);
    let port = free_port();
    let mut a = Proc(
        cordon()
            .args([
                "agent",
                &sc,
                "--id",
                "A1",
                "--mavlink",
                &format!("udpin:127.0.0.1:{port}"),
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let rx = lines(&mut a);
    // A stand-in autopilot that denies arming.
    let ap = UdpConfig::new(format!("127.0.0.1:{port}"), UdpMode::Udpout)
        .read_timeout(Duration::from_millis(5))
        .connect::<MavMessage>()
        .unwrap();
    let me = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let start = Instant::now();
    let (mut arms, mut modes, mut setpoints_before_arm) = (0, 0, 0);
    let mut next_hb = start;
    let status = loop {
        if let Some(s) = a.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the agent did not give up"
        );
        if Instant::now() >= next_hb {
            next_hb += Duration::from_millis(100);
            ap.send(
                &me,
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 3 << 16,
                    mavtype: MavType::MAV_TYPE_HEXAROTOR,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                    base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    system_status: MavState::MAV_STATE_STANDBY,
                    mavlink_version: 3,
                }),
            )
            .unwrap();
            ap.send(
                &me,
                &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: start.elapsed().as_millis() as u32,
                    ..Default::default()
                }),
            )
            .unwrap();
        }
        match ap.recv() {
            Ok((_, MavMessage::COMMAND_LONG(c))) => {
                if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM {
                    arms += 1;
                } else {
                    modes += 1;
                }
                ap.send(
                    &me,
                    &MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                        command: c.command,
                        result: MavResult::MAV_RESULT_DENIED,
                    }),
                )
                .unwrap();
            }
            Ok((_, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))) if arms == 0 => setpoints_before_arm += 1,
            _ => {}
        }
    };
    let err = drain(&rx);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("did not accept arming") && err.contains("MAV_RESULT_DENIED") && err.contains("5 tries"),
        "{err}"
    );
    assert_eq!((arms, modes), (5, 0), "{err}");
    assert!(
        setpoints_before_arm >= 5,
        "{setpoints_before_arm} setpoints before arming"
    );
}

#[cfg(unix)]
#[test]
fn an_agent_reports_a_lost_autopilot_and_on_ctrl_c_gives_up_on_hold_naming_the_failsafe() {
    let dir = scratch("lost-link");
    let sc = write_scenario(&dir);
    let p = ports();
    let w = world(&sc, &p, 5.0, 100.0, None);
    let mut a = agent(&sc, &p, 1000.0);
    let rx = lines(&mut a);
    wait_line(&rx, "OFFBOARD at", Duration::from_secs(30));
    drop(w);
    wait_line(&rx, "autopilot link lost", Duration::from_secs(5));
    // Ctrl-C: stop streaming and ask for hold, which nobody answers.
    let pid = a.0.id() as libc::pid_t;
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    let status = a.wait_for(Duration::from_secs(20));
    let err = drain(&rx);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(
        err.contains("did not accept AUTO.LOITER")
            && err.contains("no COMMAND_ACK")
            && err.contains("failsafe"),
        "{err}"
    );
}

#[cfg(unix)]
#[test]
fn ctrl_c_ends_a_world_and_writes_its_final_state() {
    let dir = scratch("sigint");
    let sc = write_scenario(&dir);
    let p = ports();
    let out = dir.join("out");
    let mut w = Proc(
        cordon()
            .args(["world", &sc, "--speed", "2", "--out", out.to_str().unwrap()])
            .args(["--client-port-base", &p.client.to_string()])
            .args(["--vehicle-port-base", &p.vehicle.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // The ports are open once the vehicle is announced.
    let mut first = String::new();
    BufReader::new(w.0.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(
        first.contains(&format!("listening on 127.0.0.1:{}", p.vehicle)),
        "{first}"
    );
    std::thread::sleep(Duration::from_millis(700));
    assert_eq!(unsafe { libc::kill(w.0.id() as libc::pid_t, libc::SIGINT) }, 0);
    assert!(w.wait_for(Duration::from_secs(10)).success());
    let j = world_json(&out);
    let t = j["t"].as_f64().unwrap();
    assert!(
        t > 1.0 && t < 10.0,
        "ran {t} simulated seconds in about 0.7 s at --speed 2"
    );
    let v = &j["vehicles"][0];
    assert_eq!(v["mode"], "disarmed");
    assert_eq!(v["position"], serde_json::json!([0.0, 0.0, 0.0]), "{v}");
}

#[test]
fn a_world_refuses_a_scenario_without_vehicles_and_names_the_section() {
    let o = cordon()
        .args(["world", "stationary", "--duration", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[vehicle]"), "{err}");
}

#[test]
fn a_restarted_agent_rejoins_its_held_vehicle_at_the_altitude_it_finds() {
    let dir = scratch("rejoin");
    let sc = write_scenario(&dir);
    let p = ports();
    let out = dir.join("out");
    let mut w = world(&sc, &p, 5.0, 60.0, Some(&out));
    let mut first = agent(&sc, &p, 1000.0);
    let rx = lines(&mut first);
    wait_line(&rx, "OFFBOARD at", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(100));
    // It dies climbing; the vehicle climbs on at its last setpoint until
    // the failsafe, then holds below the scenario's 3 m.
    drop(first);
    // COM_OF_LOSS_T passes (1 s simulated, 0.2 s of wall time) and the vehicle holds.
    std::thread::sleep(Duration::from_millis(800));
    let mut second = agent(&sc, &p, 20.0);
    let rx = lines(&mut second);
    let seen = wait_line(&rx, "hold altitude", Duration::from_secs(20));
    let line = seen.last().unwrap();
    assert!(
        line.contains("in the air") && line.contains("AUTO.LOITER"),
        "{line}"
    );
    let found: f64 = line
        .rsplit("hold altitude ")
        .next()
        .and_then(|s| s.trim_end_matches(" m").parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    assert!(
        found > 0.2 && found < 2.7,
        "found at {found} m, climbing to 3 m when its agent died"
    );
    assert!(second.wait_for(Duration::from_secs(40)).success());
    let rest = drain(&rx);
    assert!(!rest.contains("armed at"), "armed an armed vehicle: {rest}");
    assert!(rest.contains("OFFBOARD at"), "{rest}");
    assert!(w.wait_for(Duration::from_secs(40)).success());
    let v = &world_json(&out)["vehicles"][0];
    assert!(v["offboard_lost_at"].is_f64(), "{v}");
    assert_eq!(v["mode"], "hold");
    let pos: Vec<f64> = v["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let r = ((pos[0] - 6.0).powi(2) + (pos[1] - 2.0).powi(2)).sqrt();
    assert!((r - 3.0).abs() < 0.15, "{r} m from the target: {v}");
    assert!((pos[2] - found).abs() < 0.15, "at {} m, held {found} m", pos[2]);
}
