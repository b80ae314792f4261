//! `cordon run`, `compare` and `check` end to end: the files the contract
//! promises, their contents, and reproducibility.

use std::path::PathBuf;
use std::process::Command;

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cordon-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run_ok(args: &[&str]) -> String {
    let o = cordon().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "cordon {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(path: &PathBuf) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn is_png(p: &PathBuf) -> bool {
    std::fs::read(p)
        .map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 10_000)
        .unwrap_or(false)
}

#[test]
fn run_writes_the_contract_summary_timeseries_and_plots() {
    let out = scratch("straight");
    let stdout = run_ok(&[
        "run",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper-straight.toml"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("bounds kept"), "{stdout}");
    let s = json(&out.join("summary.json"));
    for key in [
        "scenario",
        "law",
        "duration",
        "steps",
        "wall_seconds",
        "bounds_violated",
        "cyclic_order_preserved",
        "max_control_norm",
        "edges",
        "agents",
        "lyapunov",
    ] {
        assert!(s.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(s["scenario"], "paper-straight");
    assert_eq!(s["law"], "blf");
    assert_eq!(s["steps"], 10_000);
    assert_eq!(s["bounds_violated"], false);
    assert_eq!(s["cyclic_order_preserved"], true);
    assert!(s["max_control_norm"].as_f64().unwrap() <= 3.0);
    let e0 = &s["edges"][0];
    assert_eq!(e0["between"], serde_json::json!(["A1", "A2"]));
    for key in [
        "desired",
        "lower",
        "upper",
        "min",
        "max",
        "final",
        "violated",
        "time_outside",
    ] {
        assert!(e0.get(key).is_some(), "edge lacks {key}");
    }
    let a0 = &s["agents"][0];
    for key in [
        "id",
        "standoff",
        "final_position",
        "final_standoff_error",
        "max_control_norm",
    ] {
        assert!(a0.get(key).is_some(), "agent lacks {key}");
    }
    let w0 = s["lyapunov"]["initial"].as_f64().unwrap();
    let w1 = s["lyapunov"]["final"].as_f64().unwrap();
    assert!(w1 < w0 * 1e-3, "W {w0} -> {w1}");
    // Time series: header and one row per sample plus the last.
    let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = ts.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("t,target_x,target_y,A1_x,A1_y,A1_ux,A1_uy,A1_dT"));
    assert!(header.ends_with("d_A1-A2,d_A2-A3,d_A3-A1,W"));
    assert_eq!(lines.count(), 10_001);
    for f in ["distances.png", "trajectories.png", "controls.png"] {
        assert!(is_png(&out.join(f)), "{f}");
    }
    // No partial files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn output_every_decimates_and_keeps_the_last_state() {
    let dir = scratch("every");
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../../scenarios/paper-straight.toml").to_string()
        + "\n[output]\nevery = 7\nplots = false\n";
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let rows: Vec<&str> = ts.lines().skip(1).collect();
    // Samples 0, 7, 14, ..., 9996 and the last, 10000.
    assert_eq!(rows.len(), 10_000 / 7 + 1 + 1);
    assert!(
        rows.last().unwrap().starts_with("100"),
        "{}",
        rows.last().unwrap()
    );
    assert!(!out.join("distances.png").exists());
}

#[test]
fn same_seed_gives_identical_outputs_and_seed_flag_changes_them() {
    let a = scratch("seed-a");
    let b = scratch("seed-b");
    let c = scratch("seed-c");
    for (d, seed) in [(&a, "11"), (&b, "11"), (&c, "12")] {
        run_ok(&[
            "run",
            "paper-circle-noisy",
            "--out",
            d.to_str().unwrap(),
            "--seed",
            seed,
            "-q",
        ]);
    }
    let ts = |d: &PathBuf| std::fs::read(d.join("timeseries.csv")).unwrap();
    assert_eq!(ts(&a), ts(&b));
    assert_ne!(ts(&a), ts(&c));
    let strip = |d: &PathBuf| {
        let mut v = json(&d.join("summary.json"));
        v.as_object_mut().unwrap().remove("wall_seconds");
        v
    };
    assert_eq!(strip(&a), strip(&b));
    assert_eq!(strip(&a)["seed"], 11);
}

#[test]
fn law_flag_runs_qlf_which_breaks_the_paper_straight_formation() {
    let out = scratch("qlf");
    run_ok(&[
        "run",
        "paper-straight",
        "--out",
        out.to_str().unwrap(),
        "--law",
        "qlf",
        "-q",
    ]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["law"], "qlf");
    assert_eq!(s["bounds_violated"], true);
    assert_eq!(s["cyclic_order_preserved"], false);
    assert!(s["edges"][0]["time_outside"].as_f64().unwrap() > 1.0);
}

#[test]
fn animate_writes_a_gif() {
    let dir = scratch("gif");
    std::fs::create_dir_all(&dir).unwrap();
    let text =
        include_str!("../../../scenarios/stationary.toml").replace("duration = 200.0", "duration = 20.0");
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&[
        "run",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--animate",
        "-q",
    ]);
    let g = std::fs::read(out.join("animation.gif")).unwrap();
    assert!(g.starts_with(b"GIF89a") && g.len() > 50_000, "{} bytes", g.len());
}

#[test]
fn compare_writes_side_by_side_plots_and_a_table() {
    let out = scratch("compare");
    let stdout = run_ok(&["compare", "paper-straight", "--out", out.to_str().unwrap()]);
    assert!(stdout.contains("| bounds kept | yes | no |"), "{stdout}");
    assert!(
        stdout.contains("| cyclic order preserved | yes | no |"),
        "{stdout}"
    );
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(md.contains("A1-A2 min / max"));
    for f in [
        "compare-distances.png",
        "compare-trajectories.png",
        "compare-controls.png",
    ] {
        assert!(is_png(&out.join(f)), "{f}");
    }
    assert_eq!(json(&out.join("blf/summary.json"))["law"], "blf");
    assert_eq!(json(&out.join("qlf/summary.json"))["law"], "qlf");
}

#[test]
fn check_prints_gamma_and_theorem_preconditions() {
    let out = run_ok(&["check", "paper-circle-noisy"]);
    assert!(out.contains("gamma = 6.79"), "{out}");
    assert!(out.contains("[x] every edge starts inside"), "{out}");
    assert!(out.contains("[ ] exact measurements"), "{out}");
    let out = run_ok(&["check", "paper-straight"]);
    assert!(out.contains("gamma undefined"), "{out}");
}

#[test]
fn check_says_how_the_run_steps() {
    let out = run_ok(&["check", "paper-circle-noisy"]);
    assert!(
        out.contains("stepping: each agent from its own observation, one core"),
        "{out}"
    );
    let out = run_ok(&["check", "ring-large"]);
    assert!(
        out.contains(
            "stepping: each edge's term once for both ends (exact measurements), agents split over the cores"
        ),
        "{out}"
    );
}

#[test]
fn continuous_mode_runs_and_reports_solver_steps() {
    let dir = scratch("continuous");
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../../scenarios/paper-straight.toml")
        .replace("rate = 100.0", "rtol = 1e-7\natol = 1e-9");
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["mode"], "continuous");
    assert!(s["steps"].as_u64().unwrap() >= 1000);
    assert_eq!(s["bounds_violated"], false);
    assert!(s["lyapunov"]["max_increase"].as_f64().unwrap() < 1e-6);
}

#[test]
fn every_preset_validates() {
    let list = run_ok(&["presets"]);
    for name in list.lines().filter_map(|l| l.split_whitespace().next()) {
        run_ok(&["check", name]);
    }
    assert!(list.lines().count() >= 4);
}

#[test]
fn generated_lattice_and_disc_formations_run_and_keep_their_bounds() {
    for (kind, extra) in [
        ("lattice", ""),
        ("disc", "neighbours = 2\nseed = 3\n"),
        ("ring", "neighbours = 2\n"),
    ] {
        let dir = scratch(&format!("gen-{kind}"));
        std::fs::create_dir_all(&dir).unwrap();
        let text = format!(
            "duration = 2.0\n[control]\ntarget_gain = 0.0005\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 50.0\n\
             [target]\nmotion = \"straight\"\nposition = [0.0, 0.0]\nvelocity = [0.2, 0.1]\n\
             [formation]\nkind = \"{kind}\"\nagents = 60\nspacing = 1.5\nmargin = 0.3\n{extra}\
             [output]\nevery = 10\n"
        );
        let f = dir.join("s.toml");
        std::fs::write(&f, text).unwrap();
        let out = dir.join("out");
        run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
        let s = json(&out.join("summary.json"));
        assert_eq!(s["agents"].as_array().unwrap().len(), 60, "{kind}");
        let edges = s["edges"].as_array().unwrap();
        assert!(edges.len() >= 60, "{kind}: {} edges", edges.len());
        for e in edges {
            let (d, lo, hi) = (
                e["desired"].as_f64().unwrap(),
                e["lower"].as_f64().unwrap(),
                e["upper"].as_f64().unwrap(),
            );
            assert!(
                (d - lo - 0.3).abs() < 1e-9 && (hi - d - 0.3).abs() < 1e-9,
                "{kind}: margin"
            );
        }
        assert_eq!(s["bounds_violated"], false, "{kind}");
        assert!(is_png(&out.join("trajectories.png")));
    }
}

#[test]
fn blf_keeps_a_bound_that_the_desired_distance_hugs() {
    // desired 1.0001 in (1.0, 10.0), noise-free, continuous time (Theorem
    // 1's setting): the barrier must hold. A clamp wider than the 0.1 mm
    // margin used to turn the barrier attractive here.
    let dir = scratch("hug");
    std::fs::create_dir_all(&dir).unwrap();
    let text = "duration = 1.0\n[control]\ntarget_gain = 0.03\nformation_gain = 0.01\nmax_speed = 3.0\n\
        [target]\nmotion = \"stationary\"\nposition = [3.0, 0.0]\n\
        [[agents]]\nid = \"A1\"\nposition = [0.0, 0.0]\nstandoff = 0.4\n\
        [[agents]]\nid = \"A2\"\nposition = [1.00005, 0.0]\nstandoff = 0.4\n\
        [[edges]]\nbetween = [\"A1\", \"A2\"]\ndesired = 1.0001\nlower = 1.0\nupper = 10.0\n[output]\nplots = false\n";
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false, "min {}", s["edges"][0]["min"]);
}

#[test]
fn rerunning_into_a_directory_removes_outputs_this_run_does_not_write() {
    let out = scratch("stale");
    run_ok(&["run", "stationary", "--out", out.to_str().unwrap(), "-q"]);
    assert!(out.join("distances.png").exists());
    let dir = scratch("stale-scn");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("s.toml");
    std::fs::write(
        &f,
        include_str!("../../../scenarios/stationary.toml").to_string()
            + "\n[output]\nplots = false\ntimeseries = false\n",
    )
    .unwrap();
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    assert!(out.join("summary.json").exists());
    assert!(!out.join("distances.png").exists());
    assert!(!out.join("timeseries.csv").exists());
}

#[test]
fn loose_solver_tolerance_still_keeps_blf_bounds_in_continuous_mode() {
    // Steps that would leave the barrier's domain are rejected and retried.
    let dir = scratch("loose");
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../../scenarios/paper-straight.toml")
        .replace("rate = 100.0", "rtol = 1e-3\natol = 1e-3")
        .replace("duration = 100.0", "duration = 10.0")
        + "\n[output]\nplots = false\ntimeseries = false\n";
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false, "A1-A2 min {}", s["edges"][0]["min"]);
}

#[test]
fn summary_reports_closest_approaches_order_change_agents_and_collisions() {
    let out = scratch("closest");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/paper-straight.toml"
    ))
    .unwrap()
    .replacen("duration = ", "collision_radius = 1.0\nduration = ", 1);
    let file = std::env::temp_dir().join(format!("cordon-closest-{}.toml", std::process::id()));
    std::fs::write(&file, text).unwrap();
    run_ok(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--law",
        "qlf",
        "-q",
    ]);
    let s = json(&out.join("summary.json"));
    let c = &s["closest_approach"];
    let d = c["distance"].as_f64().unwrap();
    // The closest pair is at most as far as every edge's nearest instant.
    for e in s["edges"].as_array().unwrap() {
        assert!(d <= e["min"].as_f64().unwrap(), "{d} above an edge minimum {e}");
    }
    assert_eq!(c["agents"].as_array().unwrap().len(), 2);
    assert!(c["time"].as_f64().unwrap() >= 0.0);
    assert_eq!(s["collision"].as_bool().unwrap(), d < 1.0);
    let t = &s["closest_to_target"];
    assert!(t["distance"].as_f64().unwrap() >= 0.0 && t["agent"].is_string());
    // QLF changes the order of paper-straight: A2 crosses the line A1-A3.
    assert!(s["order_changed_at"].as_f64().is_some());
    assert_eq!(s["order_change"]["kind"], "triangle");
    assert_eq!(s["order_change"]["agents"].as_array().unwrap().len(), 3);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(&file);
}

#[test]
fn seed_has_no_effect_on_a_noise_free_continuous_scenario() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/paper-straight.toml"
    ))
    .unwrap()
    .lines()
    .filter(|l| !l.trim_start().starts_with("rate"))
    .collect::<Vec<_>>()
    .join("\n")
    .replacen("duration = 100.0", "duration = 2.0", 1);
    let file = std::env::temp_dir().join(format!("cordon-seed-{}.toml", std::process::id()));
    std::fs::write(&file, text).unwrap();
    let (a, b) = (scratch("quiet-seed-a"), scratch("quiet-seed-b"));
    run_ok(&["run", file.to_str().unwrap(), "--out", a.to_str().unwrap(), "-q"]);
    run_ok(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--seed",
        "7",
        "-q",
    ]);
    let (sa, sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
    assert_eq!(sa["mode"], "continuous");
    assert_eq!(sa["agents"], sb["agents"]);
    assert_eq!(sa["edges"], sb["edges"]);
    for d in [&a, &b] {
        let _ = std::fs::remove_dir_all(d);
    }
    let _ = std::fs::remove_file(&file);
}

#[test]
fn presets_name_prints_a_scenario_that_runs_as_a_file() {
    let text = run_ok(&["presets", "paper-straight"]);
    assert!(text.contains("[control]") && text.contains("name = \"paper-straight\""));
    let file = std::env::temp_dir().join(format!("cordon-preset-{}.toml", std::process::id()));
    std::fs::write(&file, &text).unwrap();
    let o = cordon().args(["check", file.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bad = cordon().args(["presets", "no-such"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("paper-straight"));
    let _ = std::fs::remove_file(&file);
}
