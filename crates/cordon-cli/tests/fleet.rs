//! `cordon fleet` on loopback: the paper's two hexarotors (Table 1 case 4)
//! as a world and two agent processes keep their bounds and write the
//! summary from the log; bad events are refused before anything starts.
#![cfg(feature = "fleet")]

mod common;

use std::path::Path;

use common::{cordon, scratch};

fn table1_case4(dir: &Path, duration: f64) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/table1-case4.toml"
    ))
    .unwrap()
    .replace("duration = 200.0", &format!("duration = {duration}"));
    let p = dir.join("t1c4.toml");
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

fn fleet(args: &[&str]) -> std::process::Output {
    cordon().arg("fleet").args(args).output().unwrap()
}

#[test]
fn a_fleet_of_table1_case4_keeps_its_bounds_and_writes_summary_log_world_and_fleet_files() {
    let dir = scratch("fleet-t1c4");
    let sc = table1_case4(&dir, 30.0);
    let out = dir.join("out");
    let o = fleet(&[&sc, "--out", out.to_str().unwrap(), "--speed", "4"]);
    let logs = |name: &str| std::fs::read_to_string(out.join("logs").join(name)).unwrap_or_default();
    assert!(
        o.status.success(),
        "{}\n{}\nA1: {}\nA2: {}",
        String::from_utf8_lossy(&o.stderr),
        logs("world.log"),
        logs("agent-A1.log"),
        logs("agent-A2.log")
    );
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
    for v in w["vehicles"].as_array().unwrap() {
        assert!(v["offboard_lost_at"].is_null(), "{v}");
        assert_eq!(v["mode"], "hold", "{v}");
    }
    assert!(out.join("log.mcap").is_file());
}

#[test]
fn a_fleet_refuses_unknown_agents_and_bad_times_and_writes_nothing() {
    let dir = scratch("fleet-bad");
    let sc = table1_case4(&dir, 10.0);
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
