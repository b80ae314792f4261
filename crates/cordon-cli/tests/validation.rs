//! Every rule of the contract's validation list: exit status 2, one clear
//! message naming the field, and nothing written.

#[path = "common/scratch.rs"]
mod scratch;
use scratch::Scratch;
use std::path::Path;
use std::process::Command;

const STRAIGHT: &str = include_str!("../../../scenarios/paper-straight.toml");

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> Scratch {
    Scratch::new("validation", name, true)
}

/// Runs `cordon run` on `text`; asserts exit 2, no output dir, and that
/// stderr mentions every `needle`. Returns stderr.
fn rejects(name: &str, text: &str, needles: &[&str]) -> String {
    let dir = scratch(name);
    let file = dir.join("s.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let o = cordon()
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{name}: expected exit 2, stderr: {err}");
    assert!(!out.exists(), "{name}: output directory was created");
    for n in needles {
        assert!(err.contains(n), "{name}: stderr lacks {n:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{name}: {err}");
    assert_eq!(err.lines().count(), 1, "{name}: one message expected: {err}");
    err
}

/// [`rejects`] for each (name, text in the preset, its replacement, needles).
fn rejects_each(cases: &[(&str, &str, &str, &[&str])]) {
    for &(name, from, to, needles) in cases {
        rejects(name, &replace(from, to), needles);
    }
}

fn replace(from: &str, to: &str) -> String {
    assert!(STRAIGHT.contains(from), "preset lacks {from:?}");
    STRAIGHT.replacen(from, to, 1)
}

#[test]
fn valid_preset_runs_so_the_mutations_below_are_what_fails() {
    let dir = scratch("valid");
    let file = dir.join("s.toml");
    std::fs::write(&file, STRAIGHT.replace("rate = 100.0", "rate = 10.0")).unwrap();
    let o = cordon().arg("check").arg(&file).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn unknown_key_is_rejected_with_its_line() {
    let e = rejects(
        "unknown",
        &replace("max_speed = 3.0", "max_speed = 3.0\nmax_sped = 2.0"),
        &["control.max_sped"],
    );
    assert!(e.contains("s.toml:12:"), "{e}");
    rejects("unknown-top", &format!("colour = 1\n{STRAIGHT}"), &["colour"]);
}

#[test]
fn missing_required_keys_are_named() {
    rejects_each(&[
        ("no-duration", "duration = 100.0\n", "", &["duration"]),
        ("no-gain", "target_gain = 0.03\n", "", &["target_gain"]),
        ("no-velocity", "velocity = [0.2, 0.2]\n", "", &["target.velocity"]),
    ]);
    let no_agents: String = STRAIGHT.split("[[agents]]").next().unwrap().to_string();
    rejects("no-agents", &no_agents, &["agents"]);
}

#[test]
fn non_finite_numbers_are_rejected() {
    rejects_each(&[
        (
            "nan-gain",
            "formation_gain = 0.01",
            "formation_gain = nan",
            &["control.formation_gain", "finite"],
        ),
        (
            "inf-position",
            "position = [4.0, 0.0]",
            "position = [inf, 0.0]",
            &["agents[2].position[0]", "finite"],
        ),
        (
            "inf-duration",
            "duration = 100.0",
            "duration = inf",
            &["duration"],
        ),
    ]);
}

#[test]
fn duplicate_and_empty_ids_are_rejected() {
    let e = rejects(
        "dup-id",
        &replace("id = \"A3\"", "id = \"A1\""),
        &["agents[2].id", "already"],
    );
    assert!(e.contains(":"), "{e}");
    rejects(
        "empty-id",
        &replace("id = \"A2\"", "id = \"\""),
        &["agents[1].id", "empty"],
    );
}

#[test]
fn bad_edges_are_rejected() {
    rejects_each(&[
        (
            "unknown-agent",
            "between = [\"A2\", \"A3\"]",
            "between = [\"A2\", \"A9\"]",
            &["edges[1].between", "A9"],
        ),
        (
            "self-edge",
            "between = [\"A2\", \"A3\"]",
            "between = [\"A2\", \"A2\"]",
            &["edges[1].between", "twice"],
        ),
        (
            "repeated-edge",
            "between = [\"A3\", \"A1\"]",
            "between = [\"A2\", \"A1\"]",
            &["edges[2].between", "repeats"],
        ),
    ]);
}

#[test]
fn bound_ordering_rules_are_enforced() {
    rejects_each(&[
        (
            "lower-ge-desired",
            "lower = 1.8",
            "lower = 2.0",
            &["edges[0].lower", "< desired"],
        ),
        (
            "desired-ge-upper",
            "upper = 2.2",
            "upper = 2.0",
            &["edges[0].desired", "< upper"],
        ),
        (
            "lower-nonpositive",
            "lower = 1.8",
            "lower = 0.0",
            &["edges[0].lower", "> 0"],
        ),
    ]);
}

#[test]
fn non_positive_parameters_are_rejected() {
    rejects_each(&[
        (
            "gain",
            "target_gain = 0.03",
            "target_gain = 0.0",
            &["control.target_gain", "> 0"],
        ),
        (
            "kgain",
            "formation_gain = 0.01",
            "formation_gain = -0.01",
            &["control.formation_gain"],
        ),
        (
            "speed",
            "max_speed = 3.0",
            "max_speed = 0.0",
            &["control.max_speed"],
        ),
        (
            "standoff",
            "standoff = 2.0",
            "standoff = -2.0",
            &["agents[0].standoff"],
        ),
        ("duration", "duration = 100.0", "duration = 0.0", &["duration"]),
        ("rate", "rate = 100.0", "rate = 0.0", &["control.rate"]),
    ]);
}

#[test]
fn noise_without_rate_is_rejected() {
    let t = replace("rate = 100.0\n", "").replacen("[[agents]]", "[noise]\ndistance = 0.02\n\n[[agents]]", 1);
    rejects("noise-no-rate", &t, &["noise", "control.rate"]);
}

#[test]
fn blf_needs_initial_distances_inside_bounds_qlf_does_not() {
    let t = replace("position = [4.0, 0.0]", "position = [4.5, 0.0]");
    let e = rejects("outside", &t, &["edges[", "outside"]);
    assert!(e.contains("A3"), "{e}");
    // The same file is fine for QLF.
    let dir = scratch("outside-qlf");
    let file = dir.join("s.toml");
    std::fs::write(&file, t.replace("rate = 100.0", "rate = 5.0")).unwrap();
    let o = cordon()
        .args(["check", "--law", "qlf"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn fast_target_is_an_error_unless_allowed() {
    let fast = replace("velocity = [0.2, 0.2]", "velocity = [3.0, 0.0]");
    rejects("fast", &fast, &["target.velocity", "allow_fast"]);
    let dir = scratch("fast-ok");
    let file = dir.join("s.toml");
    std::fs::write(
        &file,
        fast.replace(
            "velocity = [3.0, 0.0]",
            "velocity = [3.0, 0.0]\nallow_fast = true",
        ),
    )
    .unwrap();
    let o = cordon().arg("check").arg(&file).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn disconnected_graph_is_allowed_and_reported() {
    // Drop the edges touching A3: A3 is alone.
    let cut = STRAIGHT.find("[[edges]]\nbetween = [\"A2\", \"A3\"]").unwrap();
    let t = STRAIGHT[..cut].to_string()
        + "[[edges]]\nbetween = [\"A1\", \"A2\"]\ndesired = 2.0\nlower = 1.8\nupper = 2.2\n";
    let t = t
        .replacen(
            "[[edges]]\nbetween = [\"A1\", \"A2\"]\ndesired = 2.0\nlower = 1.8\nupper = 2.2\n",
            "",
            1,
        )
        .replace("rate = 100.0", "rate = 2.0");
    let dir = scratch("disconnected");
    let file = dir.join("s.toml");
    std::fs::write(&file, t).unwrap();
    let o = cordon().arg("check").arg(&file).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("2 connected component"), "{out}");
    assert!(out.contains("[ ] graph connected"), "{out}");
    let o = cordon()
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("connected components"));
}

#[test]
fn syntax_errors_give_line_and_column() {
    let e = rejects(
        "syntax",
        &replace("duration = 100.0", "duration = = 100.0"),
        &["s.toml:"],
    );
    assert!(e.contains("s.toml:5:"), "{e}");
}

#[test]
fn wrong_types_are_named() {
    rejects_each(&[
        (
            "type",
            "duration = 100.0",
            "duration = \"long\"",
            &["s.toml:5", "duration"],
        ),
        ("type-in-array", "id = \"A3\"", "id = 3", &["agents[2].id"]),
        (
            "type-in-array",
            "standoff = 2.0\n\n[[agents]]\nid = \"A3\"",
            "standoff = 2.0\n\n[[agents]]\nid = 3",
            &["agents[2].id"],
        ),
        ("law", "law = \"blf\"", "law = \"pid\"", &["pid"]),
        (
            "motion",
            "motion = \"straight\"",
            "motion = \"zigzag\"",
            &["zigzag"],
        ),
    ]);
}

#[test]
fn misplaced_target_keys_are_rejected() {
    rejects(
        "radius-on-straight",
        &replace("velocity = [0.2, 0.2]", "velocity = [0.2, 0.2]\nradius = 3.0"),
        &["target.radius", "straight"],
    );
}

#[test]
fn missing_file_and_non_toml_give_exit_2() {
    let o = cordon()
        .args(["run", "no/such/file.toml", "--out"])
        .arg(std::env::temp_dir().join("cordon-nothing"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no such file"));
    let dir = scratch("binary");
    let f = dir.join("b.toml");
    std::fs::write(&f, [0xffu8, 0xfe, 0x00, 0x12]).unwrap();
    let o = cordon().arg("check").arg(&f).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn rtol_with_rate_and_zero_every_are_rejected() {
    rejects(
        "rtol",
        &replace("rate = 100.0", "rate = 100.0\nrtol = 1e-6"),
        &["control.rtol"],
    );
    rejects(
        "every",
        &format!("{STRAIGHT}\n[output]\nevery = 0\n"),
        &["output.every"],
    );
}

#[allow(dead_code)]
fn exists(p: &Path) -> bool {
    p.exists()
}

#[test]
fn arrays_of_the_wrong_length_are_rejected() {
    rejects_each(&[
        (
            "pos3",
            "position = [4.0, 0.0]",
            "position = [4.0, 0.0, 1.0]",
            &["agents[2].position", "2 numbers"],
        ),
        (
            "between3",
            "between = [\"A2\", \"A3\"]",
            "between = [\"A2\", \"A3\", \"A1\"]",
            &["edges[1].between", "2 agent ids"],
        ),
        (
            "target1",
            "position = [6.0, 4.0]",
            "position = [6.0]",
            &["target.position"],
        ),
    ]);
}

#[test]
fn numeric_limits_are_checked_before_running() {
    rejects(
        "clamp",
        &replace("max_speed = 3.0", "max_speed = 3.0\nbarrier_clamp = 1e-17"),
        &["control.barrier_clamp"],
    );
    rejects(
        "long-continuous",
        &replace("rate = 100.0\n", "").replace("duration = 100.0", "duration = 1e7"),
        &["control.max_step", "10^7"],
    );
}

#[test]
fn dense_or_extreme_generators_are_rejected() {
    let gen = |body: &str| {
        format!(
            "duration = 1.0\n[control]\ntarget_gain = 0.03\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 10.0\n\
             [target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n[formation]\n{body}\n"
        )
    };
    rejects(
        "disc-dense",
        &gen("kind = \"disc\"\nagents = 3000\nneighbours = 100"),
        &["formation.neighbours"],
    );
    rejects(
        "ring-spacing",
        &gen("kind = \"ring\"\nagents = 10\nspacing = 1e200"),
        &["formation.spacing"],
    );
    let e = rejects(
        "ring-k",
        &gen("kind = \"ring\"\nagents = 10\nneighbours = 5"),
        &["formation.neighbours"],
    );
    assert!(e.contains("1..=4"), "{e}");
}

#[test]
fn out_that_is_a_file_is_bad_input() {
    let dir = scratch("out-file");
    let file = dir.join("s.toml");
    std::fs::write(&file, STRAIGHT).unwrap();
    let o = cordon()
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a directory"));
}

#[test]
fn sweep_overrides_are_named_when_they_break_the_scenario() {
    let dir = scratch("vary");
    let file = dir.join("s.toml");
    std::fs::write(&file, STRAIGHT).unwrap();
    let out = dir.join("out");
    let sweep = |args: &[&str]| {
        cordon()
            .arg("sweep")
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .args(args)
            .output()
            .unwrap()
    };
    for (vary, needle) in [
        ("control.rate=abc", "control.rate"),
        ("duration=1e400", "not a valid number"),
        ("law=xyz", "law"),
    ] {
        let o = sweep(&["--runs", "2", "--vary", vary]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{vary}: {err}");
        assert!(err.contains(needle), "{vary}: {err}");
        assert!(!out.exists(), "{vary}");
    }
    for args in [["--runs", "1000000000000"], ["--threads", "100000"]] {
        let o = sweep(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!out.exists(), "{args:?}");
    }
}

#[test]
fn runs_too_long_or_too_large_to_write_are_rejected_up_front() {
    rejects_each(&[
        ("rate", "rate = 100.0", "rate = 1e10", &["control.rate", "limit"]),
        ("csv", "rate = 100.0", "rate = 1e7", &["output.every", "GB"]),
        ("tiny", "duration = 100.0", "duration = 1e-12", &["duration"]),
        (
            "reserved-id",
            "id = \"A3\"",
            "id = \"target\"",
            &["agents[2].id", "reserved"],
        ),
    ]);
}

#[test]
fn safe_mode_keys_are_checked() {
    rejects_each(&[
        (
            "safe-continuous",
            "rate = 100.0\n",
            "safe = true\n",
            &["control.safe", "sampled runs only"],
        ),
        (
            "safe-sigmas-without-safe",
            "rate = 100.0\n",
            "rate = 100.0\nsafe_sigmas = 3.0\n",
            &["control.safe_sigmas", "control.safe = true"],
        ),
        (
            "safe-negative-margin",
            "rate = 100.0\n",
            "rate = 100.0\nsafe = true\nsafe_margin = -0.1\n",
            &["control.safe_margin", ">= 0"],
        ),
        (
            "safe-bearing-beyond-pi",
            "rate = 100.0\n",
            "rate = 100.0\nsafe = true\nsafe_bearing_margin = 4.0\n",
            &["control.safe_bearing_margin", "pi"],
        ),
    ]);
}

#[test]
fn filter_keys_are_checked() {
    let with = |text: String, filter: &str| format!("{text}\n[filter]\n{filter}");
    rejects(
        "filter-alpha-zero",
        &with(STRAIGHT.to_string(), "alpha = 0.0\n"),
        &["filter.alpha", "(0, 1]"],
    );
    rejects(
        "filter-velocity-alpha-above-one",
        &with(STRAIGHT.to_string(), "velocity_alpha = 1.5\n"),
        &["filter.velocity_alpha", "(0, 1]"],
    );
    rejects(
        "filter-unknown-key",
        &with(STRAIGHT.to_string(), "beta = 0.1\n"),
        &["beta"],
    );
    rejects(
        "filter-continuous",
        &with(replace("rate = 100.0\n", ""), "alpha = 0.3\n"),
        &["filter", "control.rate"],
    );
}

#[test]
fn extension_keys_are_checked() {
    rejects_each(&[
        (
            "target-share-one",
            "rate = 100.0\n",
            "rate = 100.0\ntarget_share = 1.0\n",
            &["control.target_share", "(0, 1)"],
        ),
        (
            "far-distance-alone",
            "rate = 100.0\n",
            "rate = 100.0\nfar_distance = 5.0\n",
            &["control.far_distance", "control.formation_gain_far"],
        ),
        (
            "standoff-margin-too-wide",
            "rate = 100.0\n",
            "rate = 100.0\nstandoff_margin = 2.0\n",
            &["control.standoff_margin", "standoff radius"],
        ),
        (
            "standoff-gain-alone",
            "rate = 100.0\n",
            "rate = 100.0\nstandoff_gain = 0.01\n",
            &["control.standoff_gain", "control.standoff_margin"],
        ),
    ]);
    // A virtual agent 10 m from the target at K_v = 1 1/s would outrun u_max.
    rejects(
        "virtual-agent-too-fast",
        &format!("{STRAIGHT}\n[virtual_agent]\ngain = 1.0\n"),
        &["virtual_agent.gain", "max_speed"],
    );
}

#[test]
fn obstacle_keys_are_checked() {
    let with = |o: &str| format!("{STRAIGHT}\n[[obstacles]]\n{o}");
    rejects(
        "obstacle-on-an-agent",
        &with("center = [0.1, 0.0]\nradius = 0.3\n"),
        &["obstacles[0].center", "agent A1 starts"],
    );
    rejects(
        "obstacle-influence-inside",
        &with("center = [10.0, 0.0]\nradius = 0.3\nclearance = 0.2\ninfluence = 0.4\n"),
        &["obstacles[0].influence", "radius + clearance"],
    );
    rejects(
        "obstacle-negative-radius",
        &with("center = [10.0, 0.0]\nradius = -1.0\n"),
        &["obstacles[0].radius"],
    );
    rejects(
        "obstacle-continuous",
        &format!(
            "{}\n[[obstacles]]\ncenter = [10.0, 0.0]\nradius = 0.3\n",
            replace("rate = 100.0\n", "")
        ),
        &["obstacles", "control.rate"],
    );
}

#[test]
fn formation_change_keys_are_checked() {
    let with = |c: &str| format!("{STRAIGHT}\n[[formation_changes]]\n{c}");
    // The upper bound 2.2 -> 1.4 over 0.5 s: 2.4 m/s against u_max / 2 = 1.5.
    let e = rejects(
        "change-too-fast",
        &with("at = 10.0\nduration = 0.5\nedges = [[\"A1\", \"A2\"]]\nlower = 1.0\nupper = 1.4\n"),
        &[
            "formation_changes[0].duration",
            "upper bound of edge A1-A2",
            "at least 0.8 s",
        ],
    );
    assert!(e.contains("u_max / 2 = 1.5 m/s"), "{e}");
    rejects(
        "change-unknown-agent",
        &with("at = 10.0\nduration = 5.0\nedges = [[\"A1\", \"A9\"]]\nupper = 2.4\n"),
        &["formation_changes[0].edges[0]", "no agent with id \"A9\""],
    );
    rejects(
        "change-after-the-end",
        &with("at = 100.0\nduration = 5.0\nupper = 2.4\n"),
        &["formation_changes[0].at", "not before the run ends (100 s)"],
    );
    rejects(
        "change-bad-bounds",
        &with("at = 10.0\nduration = 5.0\nedges = [[\"A2\", \"A1\"]]\ndesired = 2.5\n"),
        &[
            "formation_changes[0]",
            "edge A1-A2",
            "desired = 2.5 must be < upper = 2.2",
        ],
    );
    rejects(
        "change-nothing",
        &with("at = 10.0\nduration = 5.0\n"),
        &["formation_changes[0]", "nothing changes"],
    );
    rejects(
        "change-empty-edges",
        &with("at = 10.0\nduration = 5.0\nedges = []\nupper = 2.4\n"),
        &["formation_changes[0].edges", "leave it out"],
    );
    rejects(
        "change-overlap",
        &format!(
            "{}[[formation_changes]]\nat = 12.0\nduration = 5.0\nedges = [[\"A1\", \"A2\"]]\nupper = 2.3\n",
            with("at = 10.0\nduration = 5.0\nupper = 2.4\n")
        ),
        &[
            "formation_changes[1].at",
            "edge A1-A2 is still moving under formation_changes[0] until 15 s",
        ],
    );
    rejects(
        "change-continuous",
        &format!(
            "{}\n[[formation_changes]]\nat = 10.0\nduration = 5.0\nupper = 2.4\n",
            replace("rate = 100.0\n", "")
        ),
        &["formation_changes", "control.rate"],
    );
}
