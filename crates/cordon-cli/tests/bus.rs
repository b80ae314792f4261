//! `cordon world` and `cordon agent` over MAVLink and the Zenoh bus on
//! loopback: two agents fly the paper's Table 1 case 4 on their own lidar
//! and camera and keep their bounds, and an agent whose target feed goes
//! stale holds position until it returns. Ports are chosen free by each
//! test; every process is killed when its test ends.
#![cfg(feature = "fleet")]

mod common;

use std::process::Stdio;
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use common::{cordon, drain, lines, scratch, table1_case4, Proc};
use cordon_cli::bus::{self, AgentMsg, AgentPhase, CameraMsg, Keys, LidarMsg, TargetMsg, Topic, Truth};
use cordon_cli::zbus::{Bus, Incoming, Role};

fn free_tcp_port() -> u16 {
    cordon_cli::fleet::free_tcp_port().unwrap()
}

fn free_udp_run(count: u16) -> u16 {
    cordon_cli::fleet::free_udp_run(count as usize).unwrap()
}

struct Net {
    endpoint: String,
    client: u16,
    vehicle: u16,
}

fn net(vehicles: u16) -> Net {
    let base = free_udp_run(2 * vehicles);
    Net {
        endpoint: format!("tcp/127.0.0.1:{}", free_tcp_port()),
        client: base,
        vehicle: base + vehicles,
    }
}

fn world(scenario: &str, n: &Net, speed: f64, zenoh: bool) -> Proc {
    let mut c = cordon();
    c.args([
        "world",
        scenario,
        "-q",
        "--speed",
        &speed.to_string(),
        "--duration",
        "300",
    ])
    .args(["--client-port-base", &n.client.to_string()])
    .args(["--vehicle-port-base", &n.vehicle.to_string()])
    .stdin(Stdio::null())
    .stdout(Stdio::null());
    if zenoh {
        c.args(["--zenoh", &n.endpoint]);
    }
    Proc(c.spawn().unwrap())
}

fn agent(scenario: &str, n: &Net, index: u16, id: &str) -> Proc {
    Proc(
        cordon()
            .args(["agent", scenario, "--id", id, "--zenoh", &n.endpoint])
            .args(["--mavlink", &format!("udpin:127.0.0.1:{}", n.client + index)])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

/// Everything on the bus, from a client of the router at `endpoint`.
fn listen(endpoint: &str) -> (Bus, Receiver<Incoming>) {
    let mut b = Bus::open(&Role::Connect(endpoint.to_string())).unwrap();
    let (tx, rx) = channel();
    b.subscribe("cordon/**", tx).unwrap();
    (b, rx)
}

#[test]
fn two_agents_on_the_bus_fly_table1_case4_on_their_own_sensors_and_keep_the_bounds() {
    let dir = scratch("bus-t1c4");
    let sc = dir.join("t1c4.toml");
    std::fs::write(&sc, table1_case4(40.0)).unwrap();
    let sc = sc.to_str().unwrap();
    let n = net(2);
    let _w = world(sc, &n, 5.0, true);
    let (_bus, rx) = listen(&n.endpoint);
    let mut a1 = agent(sc, &n, 0, "A1");
    let mut a2 = agent(sc, &n, 1, "A2");
    let (e1, e2) = (lines(&mut a1), lines(&mut a2));
    let keys = Keys::new("cordon").unwrap();
    let mut truths: Vec<Truth> = Vec::new();
    let mut states: Vec<(String, AgentMsg)> = Vec::new();
    let (mut scans, mut frames_seen, mut targets) = (0, 0, 0);
    let start = Instant::now();
    let mut done = [None, None];
    while done.iter().any(Option::is_none) {
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "agents still flying after 90 s"
        );
        while let Ok(m) = rx.try_recv() {
            match keys.parse(&m.key) {
                Some((Topic::Truth, _)) => truths.push(bus::decode(&m.payload).unwrap()),
                Some((Topic::Agent, id)) => states.push((id.to_string(), bus::decode(&m.payload).unwrap())),
                Some((Topic::Lidar, _)) => {
                    let l: LidarMsg = bus::decode(&m.payload).unwrap();
                    assert_eq!(l.ranges.len(), 360);
                    scans += 1;
                }
                Some((Topic::Camera, _)) => {
                    let c: CameraMsg = bus::decode(&m.payload).unwrap();
                    frames_seen += !c.detections.is_empty() as usize;
                }
                Some((Topic::Target, _)) => {
                    let t: TargetMsg = bus::decode(&m.payload).unwrap();
                    assert_eq!(t.position, [5.0, 5.0, 4.0]);
                    targets += 1;
                }
                _ => {}
            }
        }
        for (k, a) in [&mut a1, &mut a2].into_iter().enumerate() {
            if done[k].is_none() {
                done[k] = a.0.try_wait().unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let (r1, r2) = (drain(&e1), drain(&e2));
    if let Ok(path) = std::env::var("CORDON_BUS_DUMP") {
        let mut text = String::new();
        for t in &truths {
            text += &format!("{{\"truth\":{}}}\n", String::from_utf8(bus::encode(t)).unwrap());
        }
        for (id, s) in &states {
            text += &format!(
                "{{\"id\":\"{id}\",\"state\":{}}}\n",
                String::from_utf8(bus::encode(s)).unwrap()
            );
        }
        std::fs::write(path, text).unwrap();
    }
    assert!(done.iter().all(|s| s.unwrap().success()), "A1: {r1}\nA2: {r2}");
    assert!(
        scans > 50 && frames_seen > 100 && targets > 1000,
        "{scans} {frames_seen} {targets}"
    );
    // The law's window: from when both agents run it.
    let start_of = |id: &str| {
        states
            .iter()
            .find(|(i, s)| i == id && s.phase == AgentPhase::Law)
            .map(|(_, s)| s.t)
            .unwrap_or_else(|| panic!("{id} never ran its law: {r1}\n{r2}"))
    };
    let t0 = start_of("A1").max(start_of("A2"));
    let window: Vec<&Truth> = truths.iter().filter(|t| t.t >= t0).collect();
    assert!(
        window.len() > 60 * 20,
        "{} truth instants in the law's window",
        window.len()
    );
    let horizontal = |t: &Truth| {
        let (p, q) = (t.vehicles[0].position, t.vehicles[1].position);
        (p[0] - q[0]).hypot(p[1] - q[1])
    };
    let (lo, hi) = window
        .iter()
        .map(|t| (horizontal(t), t.t))
        .fold(((f64::INFINITY, 0.0), (0.0f64, 0.0)), |(lo, hi), d| {
            (if d.0 < lo.0 { d } else { lo }, if d.0 > hi.0 { d } else { hi })
        });
    assert!(
        lo.0 > 0.5 && hi.0 < 1.2,
        "A1-A2 in [{:.3} at {:.2} s, {:.3} at {:.2} s] m, bounds (0.5, 1.2); law from {t0:.2} s, A1 from {:.2}, A2 from {:.2}",
        lo.0, lo.1, hi.0, hi.1, start_of("A1"), start_of("A2")
    );
    // Each agent's estimate of the other, from its own sensors, against the truth.
    let mut errors = Vec::new();
    for (_, s) in states.iter().filter(|(_, s)| s.phase == AgentPhase::Law) {
        let d = s.estimates[0].distance.expect("measured once the law runs");
        if let Some(tr) = truths
            .iter()
            .min_by(|a, b| (a.t - s.t).abs().total_cmp(&(b.t - s.t).abs()))
        {
            errors.push((d - horizontal(tr)).abs());
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(median < 0.1, "median estimation error {median:.3} m");
}

/// One Typhoon, no edges, target (6, 2) at 3 m, standoff 3 m.
const ONE_AGENT: &str = r#"
name = "one-agent"
duration = 30.0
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

#[test]
fn an_agent_holds_position_while_its_target_feed_is_stale_and_resumes_when_it_returns() {
    let dir = scratch("bus-stale");
    let sc = dir.join("one.toml");
    std::fs::write(&sc, ONE_AGENT).unwrap();
    let sc = sc.to_str().unwrap();
    let n = net(1);
    // The test is the bus: a router that feeds the target by hand.
    let mut router = Bus::open(&Role::Listen(n.endpoint.clone())).unwrap();
    let (tx, rx) = channel();
    router.subscribe("cordon/agent/A1/state", tx).unwrap();
    let _w = world(sc, &n, 2.0, false);
    let mut a = agent(sc, &n, 0, "A1");
    let err = lines(&mut a);
    let target = |t: f64| TargetMsg {
        t,
        position: [6.0, 2.0, 3.0],
        velocity: [0.0, 0.0, 0.0],
    };
    let mut last: Option<AgentMsg> = None;
    let mut law_since: Option<f64> = None;
    let mut silent_from: Option<f64> = None;
    let mut phases_in_silence = Vec::new();
    let mut phases_after = Vec::new();
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no end; last state {last:?}"
        );
        while let Ok(m) = rx.try_recv() {
            last = Some(bus::decode(&m.payload).unwrap());
        }
        if let Some(s) = &last {
            if s.phase == AgentPhase::Law {
                law_since.get_or_insert(s.t);
            }
            // 4 s of law, then 3 s without target messages, then 4 s with.
            let quiet = law_since.is_some_and(|t0| s.t > t0 + 4.0 && s.t < t0 + 7.0);
            if quiet {
                silent_from.get_or_insert(s.t);
                phases_in_silence.push((s.t, s.phase, (s.velocity[0]).hypot(s.velocity[1])));
            } else {
                router
                    .put("cordon/vehicle/A1/target", bus::encode(&target(s.t)))
                    .unwrap();
            }
            if law_since.is_some_and(|t0| s.t > t0 + 8.5) {
                phases_after.push(s.phase);
            }
            if law_since.is_some_and(|t0| s.t > t0 + 11.0) {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // Stale after 1 s of silence: in failsafe and nearly still by 1.5 s after.
    let t_quiet = silent_from.unwrap();
    let late: Vec<_> = phases_in_silence
        .iter()
        .filter(|(t, _, _)| *t > t_quiet + 1.5)
        .collect();
    assert!(!late.is_empty());
    assert!(
        late.iter().all(|(_, p, _)| *p == AgentPhase::Failsafe),
        "{late:?}"
    );
    let early: Vec<_> = phases_in_silence
        .iter()
        .filter(|(t, _, _)| *t < t_quiet + 0.9)
        .collect();
    assert!(early.iter().all(|(_, p, _)| *p == AgentPhase::Law), "{early:?}");
    let slowest = late.last().unwrap().2;
    assert!(slowest < 0.15, "still moving at {slowest} m/s in the failsafe");
    assert!(
        phases_after.iter().all(|p| *p == AgentPhase::Law),
        "{phases_after:?}"
    );
    drop(a);
    let text = drain(&err);
    assert!(
        text.contains("failsafe at") && text.contains("target data"),
        "{text}"
    );
    assert!(text.contains("failsafe cleared"), "{text}");
}
