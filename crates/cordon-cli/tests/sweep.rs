//! `cordon sweep`: the contract's files, the grid, determinism across thread
//! counts, validation before running, and Ctrl-C keeping finished rows.

#[path = "common/scratch.rs"]
mod scratch;
use scratch::Scratch;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> Scratch {
    Scratch::new("sweep", name, false)
}

/// A short noisy circle so debug-build sweeps stay quick.
fn short_circle(dir: &PathBuf, duration: f64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
        .replace("duration = 60.0", &format!("duration = {duration}"));
    let f = dir.join("circle.toml");
    std::fs::write(&f, text).unwrap();
    f
}

/// `cordon sweep SCENARIO --out OUT`, further arguments to add.
fn sweep(scenario: &Path, out: &Path) -> Command {
    let mut c = cordon();
    c.arg("sweep").arg(scenario).arg("--out").arg(out);
    c
}

fn rows_without_wall(csv: &str) -> Vec<String> {
    csv.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_string())
        .collect()
}

#[test]
fn sweep_writes_runs_csv_and_sweep_json_for_the_whole_grid() {
    let dir = scratch("grid");
    let f = short_circle(&dir, 3.0);
    let out = dir.join("out");
    let o = sweep(&f, &out)
        .args(["--runs", "4"])
        .args([
            "--vary",
            "control.formation_gain=0.01,0.02,0.04",
            "--vary",
            "edges.0.upper=2.1,2.2",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    for col in [
        "index",
        "seed",
        "control.formation_gain",
        "edges.0.upper",
        "bounds_violated",
        "cyclic_order_preserved",
        "max_control_norm",
        "min_margin",
        "max_final_standoff_error",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "runs.csv lacks {col}: {header}"
        );
    }
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 3 * 2 * 4);
    // Index 5 is grid point 1 (gain 0.01, upper 2.2), seed 7 + 1.
    let r5: Vec<&str> = rows[5].split(',').collect();
    assert_eq!(&r5[..4], &["5", "8", "0.01", "2.2"]);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(j["runs"], 24);
    for k in ["wall_seconds", "bounds_violated_runs", "order_changed_runs"] {
        assert!(j.get(k).is_some(), "sweep.json lacks {k}");
    }
    let violated = rows
        .iter()
        .filter(|r| r.split(',').nth(4) == Some("true"))
        .count();
    assert_eq!(j["bounds_violated_runs"], violated as u64);
    assert_eq!(j["points"].as_array().unwrap().len(), 6);
    let png = std::fs::read(out.join("sweep-heatmap.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
}

#[test]
fn sweep_results_do_not_depend_on_the_thread_count() {
    let dir = scratch("threads");
    let f = short_circle(&dir, 2.0);
    let mut outputs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.join(format!("out{threads}"));
        let o = sweep(&f, &out)
            .args(["--runs", "12", "-q"])
            .args(["--threads", threads, "--vary", "noise.distance=0.01,0.05"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        outputs.push(rows_without_wall(
            &std::fs::read_to_string(out.join("runs.csv")).unwrap(),
        ));
    }
    assert_eq!(outputs[0], outputs[1]);
    // Different seeds do give different runs.
    let margins: std::collections::HashSet<&str> = outputs[0][1..]
        .iter()
        .map(|r| r.split(',').nth(6).unwrap())
        .collect();
    assert!(margins.len() > 6);
}

#[test]
fn one_key_sweep_plots_rates_against_the_value() {
    let dir = scratch("line");
    let f = short_circle(&dir, 2.0);
    let out = dir.join("out");
    let o = sweep(&f, &out)
        .args(["--runs", "3", "-q"])
        .args(["--vary", "noise.distance=0.0,0.02,0.04"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(out.join("sweep.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
}

#[test]
fn invalid_grid_point_is_rejected_before_anything_runs() {
    let dir = scratch("invalid");
    let f = short_circle(&dir, 2.0);
    let out = dir.join("out");
    let o = sweep(&f, &out)
        .args(["--runs", "3"])
        .args(["--vary", "edges.0.upper=2.3,1.9"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("edges[0]") && err.contains("edges.0.upper=1.9"),
        "{err}"
    );
    assert!(!out.exists());
    let o = sweep(&f, &out)
        .args(["--vary", "control.no_such=1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no_such"));
    assert!(!out.exists());
}

#[test]
fn ctrl_c_stops_cleanly_and_keeps_finished_rows() {
    let dir = scratch("interrupt");
    let f = short_circle(&dir, 20.0);
    let out = dir.join("out");
    let child = sweep(&f, &out)
        .args(["--runs", "100000", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!(rows > 0 && rows < 100_000, "{rows} rows");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(j["interrupted"], true);
    assert_eq!(j["runs"], rows as u64);
}

#[test]
fn vary_names_edges_by_their_agents_and_sweep_json_keeps_value_types() {
    let dir = scratch("named");
    let f = short_circle(&dir, 2.0);
    let out = dir.join("out");
    let o = sweep(&f, &out)
        .args(["--runs", "2"])
        .args(["--vary", "edges.A2-A1.upper=2.1,2.3"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(j["vary"][0]["key"], "edges.A2-A1.upper");
    // Numbers, not strings.
    assert_eq!(j["vary"][0]["values"], serde_json::json!([2.1, 2.3]));
    assert_eq!(j["points"][1]["values"], serde_json::json!([2.3]));
    // The named edge is the first one: its upper bound moved, so the
    // runs differ between the two points only through it.
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|c| *c == "closest_edge")
        .expect("a closest_edge column");
    for row in csv.lines().skip(1) {
        let edge = row.split(',').nth(col).unwrap();
        assert!(["A1-A2", "A2-A3", "A3-A1"].contains(&edge), "{row}");
    }
    let bad = sweep(&f, &dir.join("bad"))
        .args(["--runs", "1", "--vary", "edges.A1-A9.upper=2.1"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("no entry named A1-A9"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

#[test]
fn a_sweep_with_no_vary_key_says_it_writes_no_plot() {
    let dir = scratch("noplot");
    let f = short_circle(&dir, 1.0);
    let out = dir.join("out");
    let o = sweep(&f, &out).args(["--runs", "2"]).output().unwrap();
    assert!(o.status.success());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("no sweep plot"), "{stdout}");
    assert!(!out.join("sweep.png").exists() && !out.join("sweep-heatmap.png").exists());
}

/// `sweep.json` without the keys that depend on timing or on how the
/// runs were spread (threads, shards).
fn sweep_json_without_timings(path: &Path) -> serde_json::Value {
    let mut j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let o = j.as_object_mut().unwrap();
    for k in ["wall_seconds", "seconds_per_run", "threads", "shards"] {
        o.remove(k);
    }
    j
}

#[test]
fn a_sweep_cut_into_shards_and_merged_gives_the_rows_and_counts_of_the_unsharded_sweep() {
    let dir = scratch("shards");
    let f = short_circle(&dir, 3.0);
    let grid = ["--runs", "5", "--vary", "control.formation_gain=0.01,0.02,0.04"];
    let full = dir.join("full");
    let o = sweep(&f, &full).args(grid).arg("-q").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // 15 runs in 4 shards: slices of 3, 4, 4 and 4 runs.
    let mut shard_dirs = Vec::new();
    for i in 1..=4 {
        let d = dir.join(format!("shard{i}"));
        let o = sweep(&f, &d)
            .args(grid)
            .args(["--shard", &format!("{i}/4"), "--threads", "1"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = std::fs::read_to_string(d.join("runs.csv")).unwrap();
        assert_eq!(csv.lines().count() - 1, [3, 4, 4, 4][i - 1], "rows of shard {i}");
        assert!(!d.join("sweep.json").exists(), "a shard writes no sweep.json");
        shard_dirs.push(d);
    }
    // Given in any order.
    shard_dirs.reverse();
    let merged = dir.join("merged");
    let o = cordon()
        .arg("merge")
        .arg(&merged)
        .args(&shard_dirs)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |d: &Path| std::fs::read_to_string(d.join("runs.csv")).unwrap();
    assert_eq!(rows_without_wall(&read(&merged)), rows_without_wall(&read(&full)));
    assert_eq!(
        sweep_json_without_timings(&merged.join("sweep.json")),
        sweep_json_without_timings(&full.join("sweep.json"))
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(j["shards"], 4);
    assert!(merged.join("sweep.png").exists(), "the merged sweep has its plot");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn merge_refuses_missing_repeated_foreign_and_incomplete_shards_and_writes_nothing() {
    let dir = scratch("merge-bad");
    let f = short_circle(&dir, 1.0);
    let shard = |name: &str, runs: &str, i: usize| -> PathBuf {
        let d = dir.join(name);
        let o = sweep(&f, &d)
            .args(["--runs", runs, "-q", "--shard", &format!("{i}/3")])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        d
    };
    let (a, b, c) = (shard("a", "6", 1), shard("b", "6", 2), shard("c", "6", 3));
    let foreign = shard("other", "7", 3);
    let out = dir.join("out");
    let merge = |dirs: &[&PathBuf]| {
        let o = cordon().arg("merge").arg(&out).args(dirs).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "a bad merge is an input error");
        assert!(!out.exists(), "nothing is written");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = merge(&[&a, &c]);
    assert!(e.contains("1 of 3 shards missing: 2/3"), "{e}");
    let e = merge(&[&a, &b, &b, &c]);
    assert!(e.contains("shard 2/3 is given twice"), "{e}");
    let e = merge(&[&a, &b, &foreign]);
    assert!(e.contains("different sweeps"), "{e}");
    // A shard with a row taken out.
    let csv = std::fs::read_to_string(b.join("runs.csv")).unwrap();
    let mut lines: Vec<&str> = csv.lines().collect();
    lines.pop();
    std::fs::write(b.join("runs.csv"), lines.join("\n") + "\n").unwrap();
    let e = merge(&[&a, &b, &c]);
    assert!(e.contains("holds runs 2..3, shard 2/3 is runs 2..4"), "{e}");
    let e = merge(&[&a, &b, &dir]);
    assert!(e.contains("cannot read shard.json"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_shard_outside_its_count_is_refused_before_anything_runs() {
    let dir = scratch("shard-arg");
    let f = short_circle(&dir, 1.0);
    for (arg, says) in [
        ("0/3", "I must be in 1..=3"),
        ("4/3", "I must be in 1..=3"),
        ("1/0", "N must be in"),
        ("2", "expected I/N"),
    ] {
        let out = dir.join("out");
        let o = sweep(&f, &out).args(["--shard", arg]).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "--shard {arg}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(says), "--shard {arg}: {e}");
        assert!(!out.exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Seeds of `paper-circle-noisy` on which the plain BLF law crosses a bound
/// (found by a 1000-seed sweep: 21 of 1000 do).
const CROSSING_SEEDS: &str = "44,68,70,140,180";

#[test]
fn safe_mode_keeps_the_bounds_on_seeds_where_the_plain_law_leaves_them() {
    let dir = scratch("safe");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let o = sweep(Path::new("paper-circle-noisy"), &out)
        .args(["--runs", "1", "--vary"])
        .arg(format!("noise.seed={CROSSING_SEEDS}"))
        .args(["--vary", "control.safe=false,true"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["safe"], false, "the first grid point runs the plain law");
    let points = json["points"].as_array().unwrap();
    assert_eq!(points.len(), 10);
    for p in points {
        let safe = p["values"][1].as_bool().unwrap();
        let violated = p["bounds_violated_runs"].as_u64().unwrap();
        assert_eq!(violated, if safe { 0 } else { 1 }, "{p}");
        if safe {
            assert!(p["worst_margin"].as_f64().unwrap() > 0.0, "{p}");
            assert_eq!(p["mean_time_outside"].as_f64().unwrap(), 0.0, "{p}");
        } else {
            assert!(p["mean_time_outside"].as_f64().unwrap() > 0.0, "{p}");
        }
        let ci = p["violation_rate_ci95"].as_array().unwrap();
        assert!(ci[0].as_f64().unwrap() <= ci[1].as_f64().unwrap());
    }
    assert!(
        stdout.contains("control.safe=true: bounds violated in 0 of 1 runs"),
        "{stdout}"
    );
    // `--safe` is the same as `--vary control.safe=true`, and says so.
    let out2 = dir.join("flag");
    let o = sweep(Path::new("paper-circle-noisy"), &out2)
        .args(["--runs", "1", "--safe", "--vary"])
        .arg(format!("noise.seed={CROSSING_SEEDS}"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["safe"], true);
    assert_eq!(json["bounds_violated_runs"], 0);
}

/// With the paper's noise the safe mode keeps every agent of `obstacle`
/// outside the keep-out disc, as it keeps the edges inside their bounds:
/// its filter limits each agent's approach speed to the obstacle too.
#[test]
fn safe_mode_keeps_noisy_agents_out_of_the_obstacle_keep_out_disc() {
    let dir = scratch("safe-obstacle");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let o = sweep(Path::new("obstacle"), &out)
        .args(["--runs", "6", "--safe"])
        .args(["--vary", "duration=60.0"])
        .args([
            "--vary",
            "noise.distance=0.02",
            "--vary",
            "noise.target_velocity=0.02",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (margin, violated) = (col("obstacle_margin"), col("bounds_violated"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    for r in rows {
        let m: f64 = r[margin].parse().unwrap();
        assert!(m > 0.0, "an agent {:.3} m inside the keep-out disc: {r:?}", -m);
        assert_eq!(r[violated], "false", "{r:?}");
    }
}

#[test]
fn filter_sweep_reports_less_chatter_per_point_and_per_run() {
    let dir = scratch("filter");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let o = sweep(Path::new("paper-circle-noisy"), &out)
        .args([
            "--runs",
            "2",
            "--vary",
            "duration=10.0",
            "--vary",
            "filter.alpha=1,0.3",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let points = json["points"].as_array().unwrap();
    let chatter: Vec<f64> = points
        .iter()
        .map(|p| p["mean_command_chatter"].as_f64().unwrap())
        .collect();
    assert!(chatter[1] < 0.5 * chatter[0], "{chatter:?}");
    let mut rd = csv::Reader::from_path(out.join("runs.csv")).unwrap();
    let header = rd.headers().unwrap().clone();
    let col = header.iter().position(|h| h == "command_chatter").unwrap();
    let n = header.len();
    assert_eq!(
        (&header[n - 2], &header[n - 1]),
        ("error", "wall_seconds"),
        "error and wall_seconds stay last"
    );
    let per_run: Vec<f64> = rd.records().map(|r| r.unwrap()[col].parse().unwrap()).collect();
    assert_eq!(per_run.len(), 4);
    let mean1 = (per_run[2] + per_run[3]) / 2.0;
    assert!(
        (mean1 - chatter[1]).abs() < 1e-9,
        "{per_run:?} against {chatter:?}"
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("command chatter"), "{stdout}");
}

/// `cordon tune` on a short noisy circle whose A1-A2 desired distance sits
/// 5 cm from its lower bound: it moves that distance, picks a gain, and the
/// sweep of its tuned.toml gives its verification's counts again.
#[test]
fn tune_moves_a_tight_desired_distance_picks_a_verified_gain_and_its_sweep_reproduces_it() {
    let dir = scratch("tune");
    let f = short_circle(&dir, 8.0);
    let text = std::fs::read_to_string(&f).unwrap().replacen(
        "desired = 2.0\nlower = 1.8",
        "desired = 1.85\nlower = 1.8",
        1,
    );
    assert!(text.contains("desired = 1.85"));
    std::fs::write(&f, text).unwrap();
    let out = dir.join("tuned");
    let o = cordon()
        .arg("tune")
        .arg(&f)
        .args(["--runs", "30", "--confidence", "0.8", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for step in ["1. margins", "2. gain", "3. verification", "4. recommendation"] {
        assert!(stdout.contains(step), "{step}: {stdout}");
    }
    // 2 u_max T + 4 sd = 0.06 + 0.08 m: desired 1.85 moves to 1.8 + 0.14.
    assert!(stdout.contains("A1-A2: desired 1.85 m -> 1.94 m"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tune.json")).unwrap()).unwrap();
    let cands = json["candidates"].as_array().unwrap();
    assert_eq!(cands[0]["formation_gain"], 0.01, "K_0 first");
    let rec = &json["recommended"];
    assert_eq!(rec["meets"], true);
    assert!(rec["violation_rate_ci95"][1].as_f64().unwrap() <= 0.2 + 1e-12);
    let k = rec["formation_gain"].as_f64().unwrap();
    let tuned = out.join("tuned.toml");
    let t = std::fs::read_to_string(&tuned).unwrap();
    assert!(t.starts_with("# "), "{t}");
    assert!(t.contains("desired = 1.94"), "{t}");
    // The same seeds again, from the tuned file: the same counts.
    let again = dir.join("again");
    let o = sweep(&tuned, &again)
        .args(["--runs", "30", "-q"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(again.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(s["bounds_violated_runs"], rec["bounds_violated_runs"], "K = {k}");
    let p = &s["points"][0];
    assert_eq!(p["worst_margin"], rec["worst_margin"]);
}

#[test]
fn tune_refuses_what_it_cannot_tune_and_names_why() {
    let dir = scratch("tune-refuse");
    let f = short_circle(&dir, 2.0);
    let base = std::fs::read_to_string(&f).unwrap();
    let cases = [
        ("qlf", base.replacen("law = \"blf\"", "law = \"qlf\"", 1), "QLF"),
        (
            "safe",
            base.replacen("rate = 100.0", "rate = 100.0\nsafe = true", 1),
            "safe mode is on",
        ),
    ];
    for (name, text, needle) in cases {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap();
        let o = cordon().arg("tune").arg(&file).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
    }
    let o = cordon()
        .args(["tune", "paper-straight", "--confidence", "1.0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--confidence"));
}
