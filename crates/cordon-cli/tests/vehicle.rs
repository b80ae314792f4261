//! Vehicle runs end to end: the Tables 1-3 presets, `cordon vehicle step`,
//! `cordon reproduce tables`, and the version-2 sections' validation.

#[path = "common/scratch.rs"]
mod scratch;
use scratch::Scratch;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> Scratch {
    Scratch::new("vehicle", name, false)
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

fn preset(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn presets_list_every_row_of_tables_one_to_three() {
    let out = run_ok(&["presets"]);
    for t in 1..=3 {
        for c in 1..=4 {
            assert!(out.contains(&format!("table{t}-case{c}")), "{out}");
        }
    }
}

#[test]
fn a_table_row_runs_on_hexarotors_and_reports_its_outcome() {
    let out = scratch("t1c4");
    run_ok(&["run", "table1-case4", "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    let o = &s["outcome"];
    assert_eq!(o["within_bounds"], true, "{o}");
    assert!(["fast", "slow", "none"].contains(&o["convergence"].as_str().unwrap()));
    assert!(o["standoff_oscillation"].as_f64().unwrap() >= 0.0);
    assert_eq!(s["vehicle"]["model"], "typhoon-h480");
    // The hexarotors fly at the hold altitude, 4 m.
    for z in s["vehicle"]["final_altitudes"].as_array().unwrap() {
        assert!((z.as_f64().unwrap() - 4.0).abs() < 0.05, "{z}");
    }
    assert_eq!(s["bounds_violated"], false);
    assert!(out.join("timeseries.csv").is_file() && out.join("distances.png").is_file());
}

#[test]
fn the_same_vehicle_scenario_and_seed_give_the_same_bits() {
    let (a, b) = (scratch("same-a"), scratch("same-b"));
    for d in [&a, &b] {
        run_ok(&["run", "table3-case3", "--out", d.to_str().unwrap(), "-q"]);
    }
    let ts = |d: &PathBuf| std::fs::read(d.join("timeseries.csv")).unwrap();
    assert_eq!(ts(&a), ts(&b));
}

#[test]
fn vehicle_step_reports_a_damped_response_and_the_hover_thrust() {
    let out = scratch("step");
    run_ok(&[
        "vehicle",
        "step",
        "--velocity",
        "1,0,0",
        "--out",
        out.to_str().unwrap(),
    ]);
    let s = json(&out.join("step.json"));
    let rise = s["rise_time"].as_f64().unwrap();
    assert!(rise > 0.1 && rise < 3.0, "{s}");
    assert!(s["overshoot"].as_f64().unwrap() < 0.3);
    assert!(s["steady_state_error"].as_f64().unwrap() < 0.02);
    let hover = s["hover_thrust"].as_f64().unwrap();
    assert!(
        (hover - 0.228).abs() < 0.01,
        "Typhoon hovers at 2.68 kg · g / 115.4 N: {hover}"
    );
    assert!(out.join("step.png").is_file());
    let bad = run(&[
        "vehicle",
        "step",
        "--velocity",
        "1,0",
        "--out",
        scratch("bad").to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("VX,VY,VZ"));
}

#[test]
fn reproduce_tables_writes_every_row_beside_the_papers_observation() {
    let out = scratch("tables");
    run_ok(&["reproduce", "tables", "--out", out.to_str().unwrap(), "-q"]);
    let rows = json(&out.join("tables.json"));
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 13);
    for r in rows {
        for k in ["table", "case", "law", "outcome", "paper", "agrees"] {
            assert!(r.get(k).is_some(), "{k} in {r}");
        }
        let dir = match r["law"].as_str().unwrap() {
            "qlf" => "table1-case4-qlf".to_string(),
            _ => format!("table{}-case{}", r["table"], r["case"]),
        };
        assert!(out.join(&dir).join("summary.json").is_file(), "{dir}");
    }
    let qlf = rows.iter().find(|r| r["law"] == "qlf").unwrap();
    assert_eq!(qlf["outcome"]["within_bounds"], false);
    let md = std::fs::read_to_string(out.join("tables.md")).unwrap();
    assert!(md.contains("| Table 3 case 4 | BLF |"), "{md}");
}

#[test]
fn vehicle_sections_are_validated_and_name_the_field() {
    let base = preset("table1-case1");
    let dir = scratch("bad-sections");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, text, needle) in [
        (
            "px4",
            format!("{base}\n[vehicle.px4]\nMPC_NOPE = 1.0\n"),
            "vehicle.px4.MPC_NOPE",
        ),
        (
            "tilt",
            format!("{base}\n[vehicle.px4]\nMPC_TILTMAX_AIR = 120.0\n"),
            "vehicle.px4.MPC_TILTMAX_AIR",
        ),
        (
            "model",
            base.replace("model = \"typhoon-h480\"", "model = \"blimp\""),
            "vehicle.model",
        ),
        (
            "noise",
            format!("{base}\n[noise]\ndistance = 0.01\n"),
            "[sensors]",
        ),
        (
            "heavy",
            format!("{base}\n[vehicle.airframe]\nmass = 50.0\n"),
            "vehicle.airframe",
        ),
        (
            "sensors-alone",
            preset("stationary") + "\n[sensors.lidar]\nrate = 5.5\n",
            "add a [vehicle] section",
        ),
        ("norate", base.replace("rate = 60.0", ""), "control.rate"),
    ] {
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        let o = run(&["check", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
    }
}

#[test]
fn on_hexarotors_the_safe_mode_with_the_velocity_loops_error_keeps_the_quadratic_law_inside_its_bounds() {
    let dir = scratch("safe-qlf");
    std::fs::create_dir_all(&dir).unwrap();
    let (plain, safe) = (dir.join("plain"), dir.join("safe"));
    run_ok(&[
        "run",
        "table1-case4",
        "--law",
        "qlf",
        "--out",
        plain.to_str().unwrap(),
        "-q",
    ]);
    let f = dir.join("safe.toml");
    let text = preset("table1-case4").replacen(
        "rate = 60.0",
        "rate = 60.0\nsafe = true\nsafe_velocity_error = 0.1",
        1,
    );
    assert!(text.contains("safe_velocity_error"));
    std::fs::write(&f, text).unwrap();
    run_ok(&[
        "run",
        f.to_str().unwrap(),
        "--law",
        "qlf",
        "--out",
        safe.to_str().unwrap(),
        "-q",
    ]);
    let (a, b) = (
        json(&plain.join("summary.json")),
        json(&safe.join("summary.json")),
    );
    assert_eq!(
        a["bounds_violated"], true,
        "QLF crosses the lower bound on hexarotors"
    );
    assert_eq!(b["safe"], true);
    assert_eq!(b["bounds_violated"], false, "{}", b["min_margin"]);
    assert_eq!(b["outcome"]["within_bounds"], true);
}
