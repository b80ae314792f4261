//! `cordon fleet` on loopback: the paper's two hexarotors (Table 1 case 4)
//! as a world and two agent processes keep their bounds and write the
//! summary from the log; an agent killed mid-run leaves its vehicle to the
//! offboard-loss failsafe and rejoins when restarted; bad events are
//! refused before anything starts.
#![cfg(feature = "fleet")]

mod common;

use std::path::Path;

use common::{cordon, scratch};

/// Table 1 case 4 with `duration` s of law, written into `dir`: its path.
fn t1c4_file(dir: &Path, duration: f64) -> String {
    let p = dir.join("t1c4.toml");
    std::fs::write(&p, common::table1_case4(duration)).unwrap();
    p.to_str().unwrap().to_string()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

/// One fleet at a time: each is a world and an agent per vehicle that must
/// keep up with its clock, so two at once on a small machine would not.
static ONE_FLEET: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn fleet(args: &[&str]) -> std::process::Output {
    let _one = ONE_FLEET.lock().unwrap_or_else(|e| e.into_inner());
    cordon().arg("fleet").args(args).output().unwrap()
}

#[test]
fn a_fleet_of_table1_case4_keeps_its_bounds_and_writes_summary_log_world_and_fleet_files() {
    let (_dir, out) = fleet_t1c4("fleet-t1c4", 30.0, &["--speed", "4"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false, "{s}");
    let e = &s["edges"][0];
    assert!(
        e["min"].as_f64().unwrap() > 0.5 && e["max"].as_f64().unwrap() < 1.2,
        "{e}"
    );
    // The law ran its 30 s at 60 Hz of the world's clock.
    assert!(s["steps"].as_u64().unwrap() > 30 * 55, "{s}");
    let f = json(&out.join("fleet.json"));
    assert!(f["error"].is_null(), "{f}");
    for a in f["agents"].as_array().unwrap() {
        assert!(a["law_start"].as_f64().is_some(), "{a}");
        let ended = a["events"].as_array().unwrap().last().unwrap();
        assert_eq!(ended["success"], true, "{a}");
    }
    let w = json(&out.join("world.json"));
    // The world kept up with --speed 4.
    let achieved = w["achieved_speed"].as_f64().unwrap();
    assert!(achieved > 3.6, "{achieved} x real time");
    for v in w["vehicles"].as_array().unwrap() {
        assert!(v["offboard_lost_at"].is_null(), "{v}");
        assert_eq!(v["mode"], "hold", "{v}");
        // Setpoints at the law's 60 Hz (some instants lost when the machine
        // is busy), from the law's instant to the autopilot in less than
        // 5 ms of wall time on average (20 ms of the world's clock at 4 x).
        let rate = v["setpoint_rate"].as_f64().unwrap();
        assert!((40.0..66.0).contains(&rate), "{rate} setpoints per second: {v}");
        let age = v["setpoint_age_ms"]["mean"].as_f64().unwrap();
        assert!(age < 20.0, "setpoints {age} ms old on arrival: {v}");
    }
    assert!(out.join("log.mcap").is_file());
}

/// 20 % of the messages lost and the rest delayed by 200 to 300 ms of the
/// world's clock, on every link in both directions (MAVLink and the bus):
/// each agent measures the delay by TIMESYNC, decides for the moment its
/// setpoint will act and keeps to the speed its bound band allows over the
/// latency, and the pair stays inside its bounds.
#[test]
fn a_fleet_with_20_percent_loss_and_200_ms_delay_on_every_link_keeps_its_bounds() {
    let (_dir, out) = fleet_t1c4(
        "fleet-faults",
        30.0,
        &["--speed", "2", "--loss", "0.2", "--delay", "200"],
    );
    let s = json(&out.join("summary.json"));
    let e = &s["edges"][0];
    assert_eq!(s["bounds_violated"], false, "{e}");
    assert!(
        e["min"].as_f64().unwrap() > 0.5 && e["max"].as_f64().unwrap() < 1.2,
        "{e}"
    );
    // The speed limit over about half a second of latency (about 0.17 m/s
    // in the middle of the 0.7 m band), against the u_max = 1 m/s a clean
    // link flies at.
    let u = s["max_control_norm"].as_f64().unwrap();
    assert!(u < 0.5, "max |u| {u} m/s");
    for id in ["A1", "A2"] {
        let log = std::fs::read_to_string(out.join("logs").join(format!("agent-{id}.log"))).unwrap();
        assert!(log.contains("lost to the simulated faults"), "{log}");
        let delay: f64 = log
            .split("one-way delay ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|d| d.parse().ok())
            .unwrap_or_else(|| panic!("no measured delay: {log}"));
        // 200 ms plus up to 100 ms of jitter each way.
        assert!((0.2..0.32).contains(&delay), "{id}: one-way delay {delay} s");
    }
}

#[test]
fn a_fleet_refuses_unknown_agents_and_bad_times_and_writes_nothing() {
    let dir = scratch("fleet-bad");
    let sc = t1c4_file(&dir, 10.0);
    let out = dir.join("out");
    for (flag, value, needle) in [
        ("--kill", "B9@3", "no agent \"B9\""),
        ("--kill", "A1", "ID@SECONDS"),
        ("--restart", "A1@-2", "at least 0"),
        ("--loss", "1.5", "probability"),
    ] {
        let o = fleet(&[&sc, "--out", out.to_str().unwrap(), flag, value]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(needle) && err.contains(flag),
            "{flag} {value}: {err}"
        );
        assert!(!out.exists(), "{flag} {value} left {}", out.display());
    }
    let o = fleet(&["paper-straight", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[vehicle]"));
}

/// Runs `cordon fleet` of Table 1 case 4 (`duration` s of law) with
/// `extra` flags; panics with every process's log unless it succeeds. Returns the
/// scratch directory (removed when dropped) and the run's output in it.
fn fleet_t1c4(name: &str, duration: f64, extra: &[&str]) -> (common::Scratch, std::path::PathBuf) {
    let dir = scratch(name);
    let sc = t1c4_file(&dir, duration);
    let out = dir.join("out");
    let mut args = vec![sc.as_str(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = fleet(&args);
    let logs = |name: &str| std::fs::read_to_string(out.join("logs").join(name)).unwrap_or_default();
    assert!(
        o.status.success(),
        "{}\n{}\nA1: {}\nA2: {}\nA2 restarted: {}",
        String::from_utf8_lossy(&o.stderr),
        logs("world.log"),
        logs("agent-A1.log"),
        logs("agent-A2.log"),
        logs("agent-A2.restart.log")
    );
    (dir, out)
}

#[test]
fn a_killed_agents_vehicle_holds_through_the_offboard_loss_failsafe_and_its_restarted_agent_rejoins() {
    let (_dir, out) = fleet_t1c4("fleet-kill", 30.0, &["--kill", "A2@22", "--restart", "A2@28"]);
    let f = json(&out.join("fleet.json"));
    let a2 = &f["agents"][1];
    let ev = a2["events"].as_array().unwrap();
    let at = |key: &str| {
        ev.iter()
            .find_map(|e| e[key].as_f64())
            .unwrap_or_else(|| panic!("no {key}: {a2}"))
    };
    let (killed, restarted) = (at("killed_at"), at("restarted_at"));
    assert!(killed >= 22.0 && restarted >= 28.0 && restarted > killed, "{a2}");
    assert_eq!(ev.last().unwrap()["success"], true, "{a2}");
    let w = json(&out.join("world.json"));
    let v = &w["vehicles"][1];
    let lost = v["offboard_lost_at"]
        .as_f64()
        .unwrap_or_else(|| panic!("no offboard loss: {v}"));
    // COM_OF_LOSS_T = 1 s after the last setpoint, which came before the kill.
    assert!(
        lost > killed - 0.5 && lost < killed + 1.5,
        "offboard lost at {lost} s, killed at {killed} s: {v}"
    );
    let modes: Vec<&str> = v["modes_seen"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .collect();
    assert!(
        modes.contains(&"hold") && modes.contains(&"offboard"),
        "{modes:?}"
    );
    // The other vehicle never lost its setpoints.
    assert!(
        w["vehicles"][0]["offboard_lost_at"].is_null(),
        "{}",
        w["vehicles"][0]
    );
    // The restarted agent found its vehicle in the air and flew the law again.
    let log = std::fs::read_to_string(out.join("logs").join("agent-A2.restart.log")).unwrap();
    assert!(log.contains("in the air") && log.contains("OFFBOARD at"), "{log}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false, "{s}");
}
