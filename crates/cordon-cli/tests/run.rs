//! `cordon run`, `compare` and `check` end to end: the files the contract
//! promises, their contents, and reproducibility.

#[path = "common/scratch.rs"]
mod scratch;
use scratch::Scratch;
use std::path::PathBuf;
use std::process::Command;

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> Scratch {
    Scratch::new("run", name, false)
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

fn is_svg(p: &PathBuf) -> bool {
    std::fs::read_to_string(p)
        .map(|t| t.starts_with("<svg") && t.trim_end().ends_with("</svg>") && t.contains("<text"))
        .unwrap_or(false)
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
    assert_eq!(
        header,
        "t,target_x,target_y,target_vx,target_vy,\
         A1_x,A1_y,A1_ux,A1_uy,A1_sat,A1_dT,A2_x,A2_y,A2_ux,A2_uy,A2_sat,A2_dT,\
         A3_x,A3_y,A3_ux,A3_uy,A3_sat,A3_dT,\
         d_A1-A2,margin_A1-A2,d_A2-A3,margin_A2-A3,d_A3-A1,margin_A3-A1,W"
    );
    assert_eq!(lines.count(), 10_001);
    for f in ["distances", "trajectories", "controls", "lyapunov"] {
        assert!(is_png(&out.join(format!("{f}.png"))), "{f}");
        assert!(is_svg(&out.join(format!("{f}.svg"))), "{f}");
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

/// A GIF's frames composed onto one canvas: (width, height, each frame's
/// delay in hundredths of a second, the composed palette indices of the
/// first and the last frame).
fn read_gif(path: &std::path::Path) -> (u16, u16, Vec<u16>, Vec<u8>, Vec<u8>) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (d.width(), d.height());
    let mut canvas = vec![0u8; w as usize * h as usize];
    let (mut delays, mut first) = (Vec::new(), Vec::new());
    while let Some(f) = d.read_next_frame().unwrap() {
        // Each frame is a rectangle of the canvas; transparent pixels keep
        // what the frames before drew.
        assert!(f.left + f.width <= w && f.top + f.height <= h);
        for (k, &i) in f.buffer.iter().enumerate() {
            let (x, y) = (
                f.left as usize + k % f.width as usize,
                f.top as usize + k / f.width as usize,
            );
            if Some(i) != f.transparent {
                canvas[y * w as usize + x] = i;
            }
        }
        if delays.is_empty() {
            first = canvas.clone();
        }
        delays.push(f.delay);
    }
    (w, h, delays, first, canvas)
}

#[test]
fn animation_plays_in_real_time_at_the_frame_rate_asked_for() {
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
        "--fps",
        "2",
        "-q",
    ]);
    let (w, h, delays, first, last) = read_gif(&out.join("animation.gif"));
    assert_eq!((w, h), (640, 640));
    // 20 s at 2 frames per second: 41 frames 50 cs apart, 20 s of playback.
    assert_eq!(delays.len(), 41);
    assert!(delays.iter().all(|&d| d == 50), "{delays:?}");
    assert_ne!(first, last, "the formation does not move");
    // Twice the speed: half the frames.
    let out2 = dir.join("out2");
    run_ok(&[
        "run",
        f.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
        "--animate",
        "--fps",
        "2",
        "--speed",
        "2",
        "-q",
    ]);
    assert_eq!(read_gif(&out2.join("animation.gif")).2.len(), 21);
}

#[test]
fn animation_options_out_of_range_are_refused() {
    for args in [
        ["--fps", "0"],
        ["--fps", "51"],
        ["--speed", "0"],
        ["--speed", "-1"],
    ] {
        let out = scratch("gif-bad");
        let o = cordon()
            .args(["run", "stationary", "--out", out.to_str().unwrap(), "--animate"])
            .args(args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(args[0]), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

#[test]
fn compare_animate_writes_one_side_by_side_gif() {
    let dir = scratch("compare-gif");
    std::fs::create_dir_all(&dir).unwrap();
    let text =
        include_str!("../../../scenarios/paper-straight.toml").replace("duration = 100.0", "duration = 5.0");
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&[
        "compare",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--animate",
        "--fps",
        "4",
    ]);
    let (w, h, delays, ..) = read_gif(&out.join("compare-animation.gif"));
    assert_eq!((w, h), (1280, 640));
    assert_eq!(delays.len(), 21);
    assert!(!out.join("blf/animation.gif").exists());
    assert!(!out.join("qlf/animation.gif").exists());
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
    for f in ["distances", "trajectories", "controls", "lyapunov"] {
        assert!(is_png(&out.join(format!("compare-{f}.png"))), "{f}");
        assert!(is_svg(&out.join(format!("compare-{f}.svg"))), "{f}");
        assert!(is_svg(&out.join(format!("blf/{f}.svg"))), "{f}");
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

/// `cordon check` names the path each run steps by: agent by agent, the
/// edge-once pass with its terms tile by tile, the noisy one pass, and
/// agent by agent again under the safe mode's per-agent filter.
#[test]
fn check_says_how_the_run_steps() {
    let out = run_ok(&["check", "paper-circle-noisy"]);
    assert!(
        out.contains("stepping: each agent from its own observation, one core"),
        "{out}"
    );
    // A generated ring's edges follow their first agent: the edge-once
    // pass keeps their terms tile by tile.
    let out = run_ok(&["check", "ring-large"]);
    assert!(
        out.contains(
            "stepping: each edge's term once for both ends (exact measurements), kept tile by tile, \
             agents split over the cores"
        ),
        "{out}"
    );
    // The same ring with noise: each agent decides from its own
    // measurements, and the metrics observe in the same pass.
    let dir = scratch("check-noisy-ring");
    std::fs::create_dir_all(&dir).unwrap();
    let noisy = dir.join("noisy-ring.toml");
    let text = include_str!("../../../scenarios/ring-large.toml");
    std::fs::write(&noisy, format!("{text}\n[noise]\ndistance = 0.02\nseed = 3\n")).unwrap();
    let out = run_ok(&["check", noisy.to_str().unwrap()]);
    assert!(
        out.contains(
            "stepping: each agent from its own observation, observed in the same pass tile by tile, \
             agents split over the cores"
        ),
        "{out}"
    );
    // With the safe mode on, each agent's command goes through its own
    // filter: the same ring steps agent by agent, exact or noisy.
    let text = text.replace("rate = 100.0", "rate = 100.0\nsafe = true");
    for (name, extra) in [
        ("safe-ring.toml", ""),
        ("safe-noisy-ring.toml", "\n[noise]\ndistance = 0.02\nseed = 3\n"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, format!("{text}{extra}")).unwrap();
        let out = run_ok(&["check", path.to_str().unwrap()]);
        assert!(out.contains("safe mode on"), "{out}");
        assert!(
            out.contains("stepping: each agent from its own observation, agents split over the cores"),
            "{name}: {out}"
        );
    }
}

/// `cordon check` warns when the safe mode's speed assumption fails: a
/// target at 2.9 m/s leaves no room under u_max = 3 m/s for the margins;
/// the preset's 1 m/s does.
#[test]
fn check_warns_when_the_target_is_too_fast_for_the_safe_modes_margins() {
    let dir = scratch("safe-speed");
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
        .replace("rate = 100.0", "rate = 100.0\nsafe = true");
    let slow = dir.join("slow.toml");
    std::fs::write(&slow, &text).unwrap();
    let out = run_ok(&["check", slow.to_str().unwrap()]);
    assert!(out.contains("safe mode on"), "{out}");
    assert!(!out.contains("keeps its guarantee while"), "{out}");
    let fast = dir.join("fast.toml");
    std::fs::write(&fast, text.replace("speed = 1.0", "speed = 2.9")).unwrap();
    let out = run_ok(&["check", fast.to_str().unwrap()]);
    let line = out
        .lines()
        .find(|l| l.contains("keeps its guarantee while"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        line.contains("here 2.9 + ") && line.contains("against u_max = 3 m/s"),
        "{line}"
    );
}

/// `cordon check` splits the memory while stepping into bytes per agent,
/// per edge and the rest, and they add up to the total it prints; of it
/// the proximity lists as built at the start take their own share, with
/// the anchors' two 16-bit coordinates per agent and 40 B per frame of
/// 256 agents: 4 B per agent on a ring of 10^4, 4 + 40/3 on three agents.
#[test]
fn check_reports_memory_per_agent_and_per_edge_adding_up_to_the_total() {
    for (preset, anchors) in [("ring-large", 4.0), ("paper-circle-noisy", 17.0)] {
        let out = run_ok(&["check", preset]);
        let line = out
            .lines()
            .find(|l| l.contains("memory while stepping"))
            .unwrap_or_else(|| panic!("{out}"));
        let num = |after: &str| -> f64 {
            let at = line.find(after).unwrap_or_else(|| panic!("{after:?} in {line}"));
            line[..at].split_whitespace().last().unwrap().parse().unwrap()
        };
        let (total, agents, edges) = (num(" MB for"), num(" agents and"), num(" edges:"));
        let (per_agent, per_edge, other) = (num(" B per agent"), num(" B per edge"), num(" kB other"));
        assert!(per_agent > 16.0 && per_edge > 16.0, "{line}");
        let sum = agents * per_agent + edges * per_edge + other * 1e3;
        // Each share is rounded to a byte, the rest up to a kB.
        let slack = 0.5 * (agents + edges) + 1e3;
        assert!(
            (sum - total * 1e6).abs() <= slack + 500.0,
            "{line}: {sum} B against {total} MB"
        );
        let lists = &line[line.find("proximity lists").unwrap_or_else(|| panic!("{line}"))..];
        let num = |after: &str| -> f64 {
            let at = lists
                .find(after)
                .unwrap_or_else(|| panic!("{after:?} in {lists}"));
            lists[..at].split_whitespace().last().unwrap().parse().unwrap()
        };
        let (lists_mb, lists_agent) = (num(" MB,"), num(" B per agent"));
        assert!(lists_mb < total && lists_agent < per_agent, "{line}");
        assert_eq!(lists_agent, anchors, "{line}");
        assert!(num(" B per edge") > 0.0, "{line}");
    }
}

/// `cordon check` says how the decides read the edges' bounds: through a
/// table when few edges differ (a generated ring), as a stream when every
/// edge of a large formation has bounds of its own, exact or noisy.
#[test]
fn check_says_whether_the_bounds_stream() {
    let out = run_ok(&["check", "ring-large"]);
    assert!(
        out.contains("edge bounds: 2 distinct for 20000 edges, looked up in a table"),
        "{out}"
    );
    let dir = scratch("bounds-stream");
    std::fs::create_dir_all(&dir).unwrap();
    // A ring of 30,000 agents 1 m apart whose edges' desired distances
    // differ edge to edge.
    let n = 30_000;
    let radius = n as f64 / std::f64::consts::TAU;
    let mut agents = String::from("id,x,y,standoff\n");
    let mut edges = String::from("a,b,desired,lower,upper\n");
    for k in 0..n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        agents.push_str(&format!(
            "A{k},{},{},{radius}\n",
            radius * a.cos(),
            radius * a.sin()
        ));
        let r = 1.0 + 1e-6 * k as f64;
        edges.push_str(&format!("A{k},A{},{r},{},{}\n", (k + 1) % n, 0.8 * r, 1.2 * r));
    }
    std::fs::write(dir.join("agents.csv"), agents).unwrap();
    std::fs::write(dir.join("edges.csv"), edges).unwrap();
    let head =
        "agents_file = \"agents.csv\"\nedges_file = \"edges.csv\"\nname = \"own-bounds\"\nduration = 1.0\n\
                [control]\ntarget_gain = 1e-9\nformation_gain = 0.01\nmax_speed = 1.0\nrate = 100.0\n\
                [target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n";
    for (name, extra) in [("exact", ""), ("noisy", "[noise]\nseed = 1\ndistance = 0.01\n")] {
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, format!("{head}{extra}")).unwrap();
        let out = run_ok(&["check", f.to_str().unwrap()]);
        assert!(
            out.contains(&format!(
                "edge bounds: {n} distinct for {n} edges, each edge's read as a stream"
            )),
            "{name}: {out}"
        );
    }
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

/// The time series as a header and rows of numbers (empty fields as NaN).
fn read_series(path: &std::path::Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

#[test]
fn timeseries_columns_stay_unambiguous_for_ids_with_dashes_and_underscores() {
    let dir = scratch("ids");
    std::fs::create_dir_all(&dir).unwrap();
    let text = r#"
name = "ids"
duration = 0.5
[control]
target_gain = 0.03
formation_gain = 0.01
max_speed = 3.0
rate = 10.0
[target]
motion = "stationary"
position = [0.0, 0.0]
[[agents]]
id = "A"
position = [2.0, 0.0]
standoff = 2.0
[[agents]]
id = "C_x"
position = [0.0, 2.0]
standoff = 2.0
[[agents]]
id = "d_A-C"
position = [-2.0, 0.0]
standoff = 2.0
[[agents]]
id = "x y"
position = [0.0, -2.0]
standoff = 2.0
[[edges]]
between = ["A", "C_x"]
desired = 2.8284271247461903
lower = 2.0
upper = 4.0
[[edges]]
between = ["d_A-C", "x y"]
desired = 2.8284271247461903
lower = 2.0
upper = 4.0
[output]
plots = false
"#;
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let (header, rows) = read_series(&out.join("timeseries.csv"));
    let distinct: std::collections::HashSet<&String> = header.iter().collect();
    assert_eq!(distinct.len(), header.len(), "repeated column in {header:?}");
    for name in [
        "A_x",
        "C%5Fx_x",
        "d%5FA%2DC_x",
        "x%20y_x",
        "d_A-C%5Fx",
        "margin_A-C%5Fx",
        "d_d%5FA%2DC-x%20y",
    ] {
        col(&header, name);
    }
    assert!(rows.iter().all(|r| r.len() == header.len()));
    // The edge A-C_x starts at 2 sqrt(2).
    let d = rows[0][col(&header, "d_A-C%5Fx")];
    assert!((d - 8f64.sqrt()).abs() < 1e-12, "{d}");
}

#[test]
fn timeseries_records_target_velocity_margins_and_saturation() {
    let out = scratch("ts-columns");
    run_ok(&["run", "paper-straight", "--out", out.to_str().unwrap(), "-q"]);
    let (h, rows) = read_series(&out.join("timeseries.csv"));
    let (vx, vy) = (col(&h, "target_vx"), col(&h, "target_vy"));
    let (d, m) = (col(&h, "d_A1-A2"), col(&h, "margin_A1-A2"));
    let (ux, uy, sat) = (col(&h, "A2_ux"), col(&h, "A2_uy"), col(&h, "A2_sat"));
    let mut saturated = 0;
    for r in &rows {
        assert_eq!((r[vx], r[vy]), (0.2, 0.2));
        assert_eq!(r[m], (r[d] - 1.8).min(2.2 - r[d]));
        let speed = r[ux].hypot(r[uy]);
        assert_eq!(
            r[sat] == 1.0,
            speed > 3.0 * (1.0 - 1e-9),
            "|u| = {speed}, sat = {}",
            r[sat]
        );
        saturated += r[sat] as usize;
    }
    // The agents start far from their standoff and saturate at first, then not.
    assert!(rows[0][sat] == 1.0 && rows.last().unwrap()[sat] == 0.0);
    assert!(saturated > 0 && saturated < rows.len());
}

#[test]
fn timeseries_holds_each_agents_measured_distances_beside_the_true_ones() {
    let out = scratch("ts-measured");
    run_ok(&["run", "paper-circle-noisy", "--out", out.to_str().unwrap(), "-q"]);
    let (h, rows) = read_series(&out.join("timeseries.csv"));
    let d = col(&h, "d_A1-A2");
    let (ab, ba) = (col(&h, "dm_A1-A2"), col(&h, "dm_A2-A1"));
    let (dt, mt) = (col(&h, "A1_dT"), col(&h, "A1_mT"));
    let sd = |k: usize, truth: usize| {
        let e: Vec<f64> = rows.iter().map(|r| r[k] - r[truth]).collect();
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    };
    // The scenario's distance noise is 0.02 m, drawn by each end separately.
    for (k, truth) in [(ab, d), (ba, d), (mt, dt)] {
        let s = sd(k, truth);
        assert!((0.018..0.022).contains(&s), "{} error sd {s}", h[k]);
    }
    assert!(rows.iter().filter(|r| r[ab] != r[ba]).count() > rows.len() - 2);
}

#[test]
fn continuous_time_series_is_bounded_in_rows() {
    let dir = scratch("ts-continuous");
    std::fs::create_dir_all(&dir).unwrap();
    // Small steps forced by max_step: 40,000 solver steps in 4 s.
    let text = include_str!("../../../scenarios/paper-straight.toml")
        .replace("duration = 100.0", "duration = 4.0")
        .replace("rate = 100.0", "max_step = 1e-4")
        + "\n[output]\nplots = false\n";
    let f = dir.join("s.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let steps = json(&out.join("summary.json"))["steps"].as_u64().unwrap();
    assert!(steps >= 40_000, "{steps} steps");
    let (_, rows) = read_series(&out.join("timeseries.csv"));
    assert!(rows.len() <= 10_002 && rows.len() > 9_000, "{} rows", rows.len());
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    assert_eq!((t[0], *t.last().unwrap()), (0.0, 4.0));
    // At most one row in each interval of duration / 10^4, except the last.
    let slot = |t: f64| (t / (4.0 / 10_000.0)).floor();
    assert!(t[..t.len() - 1].windows(2).all(|w| slot(w[1]) > slot(w[0])));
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

/// paper-straight with its control rate replaced, written to a scratch file.
fn paper_straight_at(rate: &str, dir: &std::path::Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let f = dir.join(format!("paper-straight-{rate}.toml"));
    let text = include_str!("../../../scenarios/paper-straight.toml")
        .replace("rate = 100.0", &format!("rate = {rate}"));
    std::fs::write(&f, text).unwrap();
    f
}

#[test]
fn check_warns_when_one_sample_period_can_close_the_least_margin_and_names_the_rate_needed() {
    let dir = scratch("sampling-warning");
    let slow = paper_straight_at("35.0", &dir);
    let out = cordon().args(["check", slow.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // 2 u_max / rate = 6/35 m against A2-A3's 0.1359 m above its desired distance.
    assert!(stdout.contains("close 0.1714 m per sample period"), "{stdout}");
    assert!(stdout.contains("45 Hz or more"), "{stdout}");
    assert!(stderr.contains("warning: at 35 Hz"), "{stderr}");
    let out = run_ok(&["check", "paper-straight"]);
    assert!(!out.contains("per sample period"), "{out}");
}

#[test]
fn paper_straight_leaves_its_bounds_below_the_warned_rate_and_keeps_them_above_it() {
    let dir = scratch("sampling-rates");
    for (rate, violated) in [("35.0", true), ("50.0", false)] {
        let f = paper_straight_at(rate, &dir);
        let out = dir.join(format!("out-{rate}"));
        run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
        let s = json(&out.join("summary.json"));
        assert_eq!(s["bounds_violated"], violated, "at {rate} Hz");
    }
}

/// A generated formation's scenario text with `formation` as the body of
/// its `[formation]` table.
fn generated_text(formation: &str) -> String {
    format!(
        "duration = 1.0\n[control]\ntarget_gain = 0.0005\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 50.0\n\
         [target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n[formation]\n{formation}\nbounds = 0.1\n"
    )
}

#[test]
fn generator_parameters_mean_what_their_names_say() {
    let dir = scratch("gen-meaning");
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, body: &str| {
        let f = dir.join(name);
        std::fs::write(&f, generated_text(body)).unwrap();
        f
    };
    // Ring spacing is the straight distance between neighbours, also for
    // a triangle (whose arc would be 21 % longer).
    let f = write("ring.toml", "kind = \"ring\"\nagents = 3\nspacing = 2.0");
    let out = run_ok(&["check", f.to_str().unwrap()]);
    assert_eq!(out.matches("desired 2 in").count(), 3, "{out}");
    // A disc's link radius may be fractional: 1.5 spacings links more
    // pairs than 1 and fewer than 2.
    let edges = |k: &str| {
        let f = write(
            &format!("disc-{k}.toml"),
            &format!("kind = \"disc\"\nagents = 200\nseed = 1\nneighbours = {k}"),
        );
        let o = run_ok(&["check", f.to_str().unwrap()]);
        let line = o.lines().find(|l| l.contains(" edges, ")).unwrap().to_string();
        line.split_whitespace().nth(2).unwrap().parse::<usize>().unwrap()
    };
    let (e1, e15, e2) = (edges("1"), edges("1.5"), edges("2.0"));
    assert!(e1 < e15 && e15 < e2, "{e1} {e15} {e2}");
    // A ring's neighbours are offsets: a fraction is refused by name.
    let f = write("ring-frac.toml", "kind = \"ring\"\nagents = 10\nneighbours = 1.5");
    let o = cordon().args(["check", f.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("neighbours") && err.contains("whole number"),
        "{err}"
    );
    // Without `standoff`, each agent's standoff is its initial distance,
    // however close to the target it starts.
    let f = write("lattice.toml", "kind = \"lattice\"\nagents = 7\nspacing = 2.0");
    let out = run_ok(&["check", f.to_str().unwrap()]);
    let mut seen = 0;
    for l in out.lines().filter(|l| l.contains("m from the target")) {
        // "    A1: at (x, y), standoff R m, D m from the target"
        let r: f64 = l
            .split("standoff ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let d: f64 = l
            .split(", ")
            .last()
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!((r - d).abs() < 1e-3, "{l}");
        seen += 1;
    }
    assert_eq!(seen, 7, "{out}");
}

#[test]
fn continuous_time_integrates_the_exact_barrier_so_a_tiny_formation_gain_keeps_its_bounds() {
    // With K = 1e-6 the barrier's force near a bound is all that holds the
    // agents: a capped (clamped) force let the solver's steps through it
    // and the run ended in step-size underflow.
    let dir = scratch("exact-barrier");
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../../scenarios/paper-straight.toml")
        .replace("rate = 100.0", "rtol = 1e-6\natol = 1e-9")
        .replace("formation_gain = 0.01", "formation_gain = 1e-6");
    let f = dir.join("s.toml");
    std::fs::write(&f, &text).unwrap();
    let out = dir.join("out");
    run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false);
    for e in s["edges"].as_array().unwrap() {
        assert!(e["min_margin"].as_f64().unwrap() > 0.0, "{e}");
    }
    // A clamp is a sampled-data policy: in continuous time it is refused.
    let f2 = dir.join("clamped.toml");
    std::fs::write(
        &f2,
        text.replace(
            "formation_gain = 1e-6",
            "formation_gain = 1e-6\nbarrier_clamp = 0.1",
        ),
    )
    .unwrap();
    let o = cordon().args(["check", f2.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("control.barrier_clamp") && err.contains("sampled runs only"),
        "{err}"
    );
}

#[test]
fn check_warns_when_barrier_clamp_caps_the_push_below_u_max_and_names_a_clamp_that_does_not() {
    let dir = scratch("clamp-warning");
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml").replace(
        "formation_gain = 0.01",
        "formation_gain = 0.01\nbarrier_clamp = 0.1",
    );
    let f = dir.join("s.toml");
    std::fs::write(&f, &text).unwrap();
    let out = run_ok(&["check", f.to_str().unwrap()]);
    assert!(out.contains("caps the barrier's push at 1.135 m/s"), "{out}");
    let fix: f64 = out
        .split("barrier_clamp = ")
        .nth(2)
        .and_then(|s| s.split(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    // The named clamp indeed reaches u_max: no warning with it.
    std::fs::write(
        &f,
        text.replace("barrier_clamp = 0.1", &format!("barrier_clamp = {fix}")),
    )
    .unwrap();
    let out = run_ok(&["check", f.to_str().unwrap()]);
    assert!(!out.contains("caps the barrier's push"), "{out}");
    // The default clamp does not warn.
    assert!(!run_ok(&["check", "paper-circle-noisy"]).contains("caps the barrier's push"));
}

#[test]
fn check_warns_when_the_sampled_target_term_is_too_stiff_and_such_a_ring_diverges() {
    let dir = scratch("stiff-target");
    std::fs::create_dir_all(&dir).unwrap();
    // 2000 agents 1 m apart: R = 318 m, so 2 K_T R² = 6079 /s at K_T = 0.03.
    let ring = |kt: &str| {
        format!(
            "duration = 1.0\n[control]\ntarget_gain = {kt}\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 100.0\n\
             [target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n\
             [formation]\nkind = \"ring\"\nagents = 2000\nspacing = 1.0\nneighbours = 2\nbounds = 0.1\n\
             [output]\nevery = 100\ntimeseries = false\nplots = false\n"
        )
    };
    let run = |kt: &str| {
        let f = dir.join(format!("ring-{kt}.toml"));
        std::fs::write(&f, ring(kt)).unwrap();
        let o = cordon().args(["check", f.to_str().unwrap()]).output().unwrap();
        assert!(o.status.success());
        let warned = String::from_utf8_lossy(&o.stdout).contains("the target term is too stiff for 100 Hz");
        let out = dir.join(format!("out-{kt}"));
        run_ok(&["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"]);
        let s = json(&out.join("summary.json"));
        (warned, s["lyapunov"]["max_increase"].as_f64().unwrap_or(0.0))
    };
    let (warned, rise) = run("0.03");
    assert!(warned);
    assert!(rise > 1.0, "W rose by {rise}: the ring should diverge");
    // Below the named bound, K_T < rate / (2 R²) = 4.9e-4: no warning, W does not grow.
    let (warned, rise) = run("4e-4");
    assert!(!warned);
    assert!(rise < 1e-12, "W rose by {rise}");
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

/// A pentagon of side 2 m around the origin, linked only to its ring
/// neighbours (no triangle), chasing the target of `hexagon`.
fn pentagon_ring() -> String {
    let r = 1.0 / (std::f64::consts::PI / 5.0).sin();
    let mut s = String::from(
        "name = \"pentagon-ring\"\nduration = 60.0\nlaw = \"blf\"\n\
         [control]\ntarget_gain = 0.03\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 200.0\n\
         [target]\nmotion = \"straight\"\nposition = [8.0, 6.0]\nvelocity = [0.3, 0.15]\n\
         [output]\nevery = 100\ntimeseries = false\nplots = false\n",
    );
    for k in 0..5 {
        let th = std::f64::consts::TAU * k as f64 / 5.0;
        s += &format!(
            "[[agents]]\nid = \"A{}\"\nposition = [{}, {}]\nstandoff = 2.0\n",
            k + 1,
            r * th.cos(),
            r * th.sin()
        );
    }
    for k in 0..5 {
        s += &format!(
            "[[edges]]\nbetween = [\"A{}\", \"A{}\"]\ndesired = 2.0\nlower = 1.75\nupper = 2.25\n",
            k + 1,
            (k + 1) % 5 + 1
        );
    }
    s
}

#[test]
fn compare_reports_a_pentagon_ring_folding_under_qlf_as_order_not_preserved() {
    let out = scratch("pentagon");
    let file = std::env::temp_dir().join(format!("cordon-pentagon-{}.toml", std::process::id()));
    std::fs::write(&file, pentagon_ring()).unwrap();
    let stdout = run_ok(&["compare", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    // No triangle to watch: only the edge-crossing check can see the fold.
    assert!(
        stdout.contains("| cyclic order preserved | yes | no |"),
        "{stdout}"
    );
    let s = json(&out.join("qlf/summary.json"));
    assert_eq!(s["order_change"]["kind"], "crossing");
    assert_eq!(s["order_change"]["agents"].as_array().unwrap().len(), 4);
    assert!(s["order_changed_at"].as_f64().unwrap() > 0.0);
    let blf = json(&out.join("blf/summary.json"));
    assert!(blf["order_changed_at"].is_null());
    assert!(blf["order_change"].is_null());
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(&file);
}

#[test]
fn an_agent_of_hexagon_passes_about_0_7_m_from_the_target() {
    let out = scratch("hexagon-target");
    run_ok(&["run", "hexagon", "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    let t = &s["closest_to_target"];
    let d = t["distance"].as_f64().unwrap();
    assert!((0.6..0.8).contains(&d), "closest to the target {d} m");
    assert!(t["time"].as_f64().unwrap() > 0.0);
    assert!(t["agent"].as_str().unwrap().starts_with('A'));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn filter_section_cuts_the_command_chatter_and_summary_and_check_say_so() {
    let dir = scratch("filter");
    let (plain, filtered) = (dir.join("plain"), dir.join("filtered"));
    let p = |d: &PathBuf| d.to_str().unwrap().to_string();
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("filtered.toml");
    let text = format!(
        "{}\n[filter]\nalpha = 0.3\n",
        include_str!("../../../scenarios/paper-circle-noisy.toml")
    );
    std::fs::write(&f, text).unwrap();
    run_ok(&["run", "paper-circle-noisy", "--out", &p(&plain), "-q"]);
    run_ok(&["run", f.to_str().unwrap(), "--out", &p(&filtered), "-q"]);
    let (a, b) = (
        json(&plain.join("summary.json")),
        json(&filtered.join("summary.json")),
    );
    assert!(a["filter"].is_null());
    assert_eq!(b["filter"]["alpha"], 0.3);
    assert_eq!(b["filter"]["velocity_alpha"], 0.1, "the default");
    let (ca, cb) = (
        a["command_chatter"].as_f64().unwrap(),
        b["command_chatter"].as_f64().unwrap(),
    );
    assert!(cb < 0.5 * ca, "chatter {cb} m/s filtered against {ca} m/s");
    let agent = b["agents"][0]["command_chatter"].as_f64().unwrap();
    assert!(agent > 0.0 && agent < ca);
    let stdout = run_ok(&["check", f.to_str().unwrap()]);
    assert!(
        stdout.contains("measurement filter on: alpha = 0.3, beta = 0.0529411765, velocity_alpha = 0.1"),
        "{stdout}"
    );
}

#[test]
fn safe_flag_keeps_the_bounds_the_plain_law_crosses_and_says_so() {
    let dir = scratch("safe");
    let (plain, safe) = (dir.join("plain"), dir.join("safe"));
    let p = |d: &PathBuf| d.to_str().unwrap().to_string();
    run_ok(&[
        "run",
        "paper-circle-noisy",
        "--seed",
        "44",
        "--out",
        &p(&plain),
        "-q",
    ]);
    run_ok(&[
        "run",
        "paper-circle-noisy",
        "--seed",
        "44",
        "--safe",
        "--out",
        &p(&safe),
        "-q",
    ]);
    let (a, b) = (
        json(&plain.join("summary.json")),
        json(&safe.join("summary.json")),
    );
    assert_eq!(a["safe"], false);
    assert_eq!(
        a["bounds_violated"], true,
        "seed 44 crosses a bound with the plain law"
    );
    assert_eq!(b["safe"], true);
    assert_eq!(b["bounds_violated"], false);
    assert!(b["min_margin"].as_f64().unwrap() > 0.0);
    // `cordon check` states the margins the file's noise gives (z = 4).
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("safe.toml");
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml").replacen(
        "rate = 100.0",
        "rate = 100.0\nsafe = true",
        1,
    );
    std::fs::write(&f, text).unwrap();
    let stdout = run_ok(&["check", f.to_str().unwrap()]);
    assert!(
        stdout.contains("safe mode on: margins m_d = 0.08 m, m_b = 0 rad, m_v = 0.08 m/s (z = 4)"),
        "{stdout}"
    );
}

#[test]
fn compare_with_safe_keeps_even_the_quadratic_law_inside_its_bounds() {
    let out = scratch("compare-safe");
    run_ok(&[
        "compare",
        "paper-straight",
        "--safe",
        "--out",
        out.to_str().unwrap(),
    ]);
    for law in ["blf", "qlf"] {
        let s = json(&out.join(format!("{law}/summary.json")));
        assert_eq!(s["safe"], true, "{law}");
        assert_eq!(s["bounds_violated"], false, "{law}: {}", s["min_margin"]);
    }
}

/// The ring about a virtual agent (fig. ma_trk_prb): with a BLF on each
/// agent's distance to the virtual agent, every agent stays inside its
/// standoff bounds (2 -/+ 0.5 m) of it all the way, while the virtual agent
/// closes on the target; `hexagon`, the same ring under U, passes 0.77 m
/// from its target.
#[test]
fn hexagon_virtual_keeps_every_agent_within_its_standoff_bounds_of_the_virtual_agent() {
    let out = scratch("hexagon-virtual");
    run_ok(&["run", "hexagon-virtual", "--out", out.to_str().unwrap(), "-q"]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false);
    assert_eq!(s["cyclic_order_preserved"], true);
    assert_eq!(s["standoff_barrier"]["margin"], 0.5);
    let va = &s["virtual_agent"];
    assert_eq!(va["gain"], 0.1);
    assert!(va["final_distance_to_target"].as_f64().unwrap() < 1e-3, "{va}");
    // Every recorded distance to the virtual agent, inside (1.5, 2.5) m.
    let mut rd = csv::Reader::from_path(out.join("timeseries.csv")).unwrap();
    let header = rd.headers().unwrap().clone();
    let cols: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].ends_with("_dT"))
        .collect();
    assert_eq!(cols.len(), 6);
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for r in rd.records() {
        let r = r.unwrap();
        for &c in &cols {
            let d: f64 = r[c].parse().unwrap();
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    assert!(
        lo > 1.5 && hi < 2.5,
        "distances to the virtual agent in [{lo}, {hi}] m"
    );
    let t = s["closest_to_target"]["distance"].as_f64().unwrap();
    assert!(t > 1.5, "closest to the virtual agent {t} m");
    // The figure shows the target's own path beside the virtual agent's.
    assert!(out.join("trajectories.png").exists());
    let stdout = run_ok(&["check", "hexagon-virtual"]);
    assert!(stdout.contains("virtual agent: from"), "{stdout}");
    assert!(stdout.contains("standoff barrier on"), "{stdout}");
}

/// Gain scheduling: started 50 m from its target, the plain law crosses a
/// bound on nearly every seed; with the target term capped and K raised
/// far from the target, on none of the same seeds.
#[test]
fn gain_scheduling_keeps_the_bounds_the_far_target_approach_crosses() {
    let dir = scratch("far");
    let mut counts = Vec::new();
    for preset in ["far-target", "far-target-scheduled"] {
        let out = dir.join(preset);
        let o = Command::new(env!("CARGO_BIN_EXE_cordon"))
            .args(["sweep", preset, "--runs", "4", "-q", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = json(&out.join("sweep.json"));
        counts.push(s["bounds_violated_runs"].as_u64().unwrap());
    }
    assert!(counts[0] >= 3, "plain: {counts:?}");
    assert_eq!(counts[1], 0, "scheduled: {counts:?}");
    let stdout = run_ok(&["check", "far-target-scheduled"]);
    assert!(
        stdout.contains("gain schedule on: target term capped at 0.75 u_max; K from 0.01 m^2/s at the standoff circle to 0.16 m^2/s 10 m beyond it"),
        "{stdout}"
    );
}

/// A static obstacle on A3's path (where paper-straight's A3 passes within
/// 5 cm of its centre): the barrier keeps every agent out of its keep-out
/// disc while every edge stays inside its bounds and the order holds.
#[test]
fn obstacle_is_kept_clear_while_the_formation_keeps_its_bounds() {
    let dir = scratch("obstacle");
    let (with, without) = (dir.join("with"), dir.join("without"));
    run_ok(&["run", "obstacle", "--out", with.to_str().unwrap(), "-q"]);
    run_ok(&["run", "paper-straight", "--out", without.to_str().unwrap(), "-q"]);
    let s = json(&with.join("summary.json"));
    assert_eq!(s["bounds_violated"], false);
    assert_eq!(s["cyclic_order_preserved"], true);
    let m = s["obstacle_margin"].as_f64().unwrap();
    assert!(m > 0.3, "obstacle margin {m} m");
    assert_eq!(s["obstacles"][0]["keep_out"].as_f64().unwrap(), 0.4 + 0.2);
    // Without the obstacle's term, A3 runs through its centre.
    let mut rd = csv::Reader::from_path(without.join("timeseries.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let (x, y) = (
        h.iter().position(|c| c == "A3_x").unwrap(),
        h.iter().position(|c| c == "A3_y").unwrap(),
    );
    let closest = rd
        .records()
        .map(|r| {
            let r = r.unwrap();
            let (px, py): (f64, f64) = (r[x].parse().unwrap(), r[y].parse().unwrap());
            (px - 17.8).hypot(py - 13.4)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        closest < 0.1,
        "paper-straight's A3 passes {closest} m from the centre"
    );
    assert!(json(&without.join("summary.json"))
        .get("obstacle_margin")
        .is_none());
    // A sweep reports it per run and per point.
    let sw = dir.join("sweep");
    let o = Command::new(env!("CARGO_BIN_EXE_cordon"))
        .args([
            "sweep",
            "obstacle",
            "--runs",
            "1",
            "-q",
            "--vary",
            "control.formation_gain=0.01,0.02",
            "--out",
        ])
        .arg(&sw)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j = json(&sw.join("sweep.json"));
    assert_eq!(j["points"][0]["worst_obstacle_margin"].as_f64().unwrap(), m);
    let csv = std::fs::read_to_string(sw.join("runs.csv")).unwrap();
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .contains(",obstacle_margin,error,wall_seconds"));
}

/// Table 2's tightening from (0.5, 2.0) to (0.5, 1.3) in one run: the pair
/// ends about the new desired distance, every instant inside the bounds
/// then in force, and the outputs carry the bounds as they moved.
#[test]
fn a_formation_change_moves_the_bounds_the_run_reports_and_plots() {
    let dir = scratch("reshape");
    let out = dir.join("out");
    let text = run_ok(&["run", "table2-tighten", "--out", out.to_str().unwrap()]);
    assert!(text.contains("in (0.5, 2) then (0.5, 1.3)"), "{text}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["bounds_violated"], false);
    let c = &s["formation_changes"][0];
    assert_eq!(c["at"].as_f64(), Some(100.0));
    assert_eq!(c["duration"].as_f64(), Some(10.0));
    assert!(c["edges"].is_null(), "every edge: {c}");
    let e = &s["edges"][0];
    assert_eq!(e["upper"].as_f64(), Some(2.0), "the bounds at the start");
    assert_eq!(e["bounds_at_end"]["upper"].as_f64(), Some(1.3));
    assert_eq!(e["bounds_at_end"]["desired"].as_f64(), Some(0.9));
    let fin = e["final"].as_f64().unwrap();
    assert!((fin - 0.9).abs() < 0.05, "final distance {fin}");
    assert!(e["min_margin"].as_f64().unwrap() > 0.0);
    // The timeseries margin is against the bounds in force at each row:
    // min(d − 0.5, 1.3 − d) at the end, min(d − 0.5, 2 − d) before 100 s.
    let mut rd = csv::Reader::from_path(out.join("timeseries.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (t, d, m) = (col("t"), col("d_A1-A2"), col("margin_A1-A2"));
    let rows: Vec<[f64; 3]> = rd
        .records()
        .map(|r| {
            let r = r.unwrap();
            [
                r[t].parse().unwrap(),
                r[d].parse().unwrap(),
                r[m].parse().unwrap(),
            ]
        })
        .collect();
    let upper_at = |t: f64| {
        let x: f64 = ((t - 100.0) / 10.0).clamp(0.0, 1.0);
        2.0 + (1.3 - 2.0) * x * x * (3.0 - 2.0 * x)
    };
    for &[t, d, m] in rows.iter().step_by(97) {
        let expect = (d - 0.5).min(upper_at(t) - d);
        assert!(
            (m - expect).abs() < 1e-9,
            "at {t} s: margin {m}, expected {expect}"
        );
    }
    assert!(is_png(&out.join("distances.png")));
    let o = cordon().args(["check", "table2-tighten"]).output().unwrap();
    let check = String::from_utf8_lossy(&o.stdout);
    assert!(
        check.contains("formation change at 100 s over 10 s: every edge to lower 0.5, upper 1.3"),
        "{check}"
    );
    // A scenario with changes is not tuned as one.
    let o = cordon()
        .args(["tune", "table2-tighten", "--runs", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[[formation_changes]]"));
}

/// A ring of `n` agents written as CSV files and as `[[agents]]` and
/// `[[edges]]`: the scenario head, the agents CSV, the edges CSV and the
/// same entries in TOML.
fn ring_files(n: usize) -> (String, String, String, String) {
    let head = "name = \"csv-ring\"\nduration = 2.0\n\n[control]\ntarget_gain = 0.03\nformation_gain = 0.01\nmax_speed = 1.0\nrate = 50.0\n\n[target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n";
    let radius = 20.0;
    let chord = 2.0 * radius * (std::f64::consts::PI / n as f64).sin();
    let (mut agents, mut edges, mut toml) = (
        String::from("id,x,y,standoff\n"),
        String::from("a,b,desired,lower,upper\n"),
        String::new(),
    );
    for k in 0..n {
        let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        let (x, y) = (1.01 * radius * a.cos(), 1.01 * radius * a.sin());
        agents.push_str(&format!("A{k},{x},{y},{radius}\n"));
        toml.push_str(&format!(
            "[[agents]]\nid = \"A{k}\"\nposition = [{x:?}, {y:?}]\nstandoff = {radius:?}\n"
        ));
    }
    for k in 0..n {
        let (lo, hi) = (0.8 * chord, 1.2 * chord);
        edges.push_str(&format!("A{k},A{},{chord},{lo},{hi}\n", (k + 1) % n));
        toml.push_str(&format!(
            "[[edges]]\nbetween = [\"A{k}\", \"A{}\"]\ndesired = {chord:?}\nlower = {lo:?}\nupper = {hi:?}\n",
            (k + 1) % n
        ));
    }
    (head.to_string(), agents, edges, toml)
}

/// Agents and edges from CSV files run as the same entries in TOML do, bit
/// for bit, and a bad row is refused naming the file, its line and what is
/// wrong, with the messages `[[agents]]` and `[[edges]]` get.
#[test]
fn agents_and_edges_from_csv_files_run_as_the_same_entries_in_toml() {
    let dir = scratch("csv-files");
    std::fs::create_dir_all(&dir).unwrap();
    let (head, agents, edges, toml) = ring_files(40);
    std::fs::write(dir.join("agents.csv"), &agents).unwrap();
    std::fs::write(dir.join("edges.csv"), &edges).unwrap();
    let csv_scenario = dir.join("csv.toml");
    std::fs::write(
        &csv_scenario,
        format!("agents_file = \"agents.csv\"\nedges_file = \"edges.csv\"\n{head}"),
    )
    .unwrap();
    let toml_scenario = dir.join("toml.toml");
    std::fs::write(&toml_scenario, format!("{head}{toml}")).unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    // From another directory: the files are found beside the scenario.
    let o = cordon()
        .current_dir(std::env::temp_dir())
        .args([
            "run",
            csv_scenario.to_str().unwrap(),
            "--out",
            a.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    run_ok(&[
        "run",
        toml_scenario.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "-q",
    ]);
    let (sa, sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
    assert_eq!(sa["edges"], sb["edges"]);
    assert_eq!(sa["agents"], sb["agents"]);
    assert_eq!(sa["edges"].as_array().unwrap().len(), 40);

    let refuse = |agents: &str, edges: &str, needles: &[&str]| {
        std::fs::write(dir.join("agents.csv"), agents).unwrap();
        std::fs::write(dir.join("edges.csv"), edges).unwrap();
        let o = cordon()
            .args(["check", csv_scenario.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        for n in needles {
            assert!(err.contains(n), "stderr lacks {n:?}: {err}");
        }
    };
    // Line 4 holds agent A2 (the header is line 1).
    refuse(
        &agents.replacen("A2,", "A1,", 1),
        &edges,
        &["agents.csv:4", "agents[2].id", "\"A1\""],
    );
    refuse(
        &agents.replacen(&format!(",{}\n", 20.0), ",-1\n", 1),
        &edges,
        &["agents.csv:2", "agents[0].standoff"],
    );
    refuse(
        &agents,
        &edges.replacen("A3,A4,", "A3,A99,", 1),
        &["edges.csv:5", "edges[3]", "A99"],
    );
    refuse(
        &agents,
        &edges.replacen("A0,A1,", "A0,A1,abc,", 1),
        &["edges.csv:2", "fields"],
    );
    let mut bad = edges.lines().map(String::from).collect::<Vec<_>>();
    bad[3] = "A2,A3,x,0.1,0.2".into();
    refuse(
        &agents,
        &(bad.join("\n") + "\n"),
        &["edges.csv:4", "column desired", "\"x\" is not a number"],
    );
    refuse(
        &agents.replacen("standoff", "radius", 1),
        &edges,
        &["agents.csv:1", "unknown column \"radius\""],
    );
    refuse(&agents, &edges.replacen(",upper", "", 1), &["edges.csv:1"]);
    std::fs::remove_file(dir.join("edges.csv")).unwrap();
    let o = cordon()
        .args(["check", csv_scenario.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("edges_file"));
    // Not both a file and entries.
    std::fs::write(dir.join("edges.csv"), &edges).unwrap();
    std::fs::write(dir.join("agents.csv"), &agents).unwrap();
    let both = dir.join("both.toml");
    std::fs::write(
        &both,
        format!("agents_file = \"agents.csv\"\nedges_file = \"edges.csv\"\n{head}{toml}"),
    )
    .unwrap();
    let o = cordon().args(["check", both.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("agents_file"));
}
