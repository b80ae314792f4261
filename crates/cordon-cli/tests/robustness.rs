//! Hostile input and hostile conditions: sizes that would exhaust memory,
//! endless files, signals, concurrent commands on one directory, things in
//! the way of the outputs. Every case ends in a clear message and exit
//! status 2 (or 130 for a signal), a correct result, or outputs that are
//! complete or absent.

#[path = "common/scratch.rs"]
mod scratch;
use scratch::Scratch;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const STRAIGHT: &str = include_str!("../../../scenarios/paper-straight.toml");
const RING: &str = include_str!("../../../scenarios/ring-large.toml");

fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

fn scratch(name: &str) -> Scratch {
    Scratch::new("robust", name, true)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts exit 2 with one message holding every needle and no panic.
fn refused(o: &Output, needles: &[&str]) -> String {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "expected exit 2: {e}");
    assert!(!e.contains("panicked"), "{e}");
    for n in needles {
        assert!(e.contains(n), "stderr lacks {n:?}: {e}");
    }
    e
}

/// Every entry under `dir`, hidden ones too, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<String>) {
        if let Ok(rd) = std::fs::read_dir(d) {
            for e in rd.flatten() {
                let p = e.path();
                out.push(p.strip_prefix(root).unwrap().display().to_string());
                if p.is_dir() {
                    walk(root, &p, out);
                }
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

/// Waits until `p` exists (the command has reached its outputs).
fn wait_for(p: &Path, what: &str) {
    let t = Instant::now();
    while !p.exists() {
        assert!(t.elapsed() < Duration::from_secs(120), "{what} never appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The staging directory under `out`, once it exists.
fn wait_for_stage(out: &Path) {
    let t = Instant::now();
    loop {
        let staged = std::fs::read_dir(out).ok().is_some_and(|mut rd| {
            rd.any(|e| {
                e.map(|e| e.file_name().to_string_lossy().starts_with(".cordon-partial-"))
                    .unwrap_or(false)
            })
        });
        if staged {
            return;
        }
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no staging directory under {out:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A generated-formation scenario with `body` as its `[formation]` table.
fn generated(body: &str) -> String {
    format!(
        "duration = 1.0\n[control]\ntarget_gain = 1e-7\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 10.0\n\
         [target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n[formation]\n{body}\n\
         [output]\ntimeseries = false\nplots = false\n"
    )
}

#[test]
fn a_neighbour_count_whose_double_wraps_is_refused_not_a_panic() {
    let dir = scratch("wrap");
    let f = write(
        &dir,
        "s.toml",
        &generated("kind = \"ring\"\nagents = 5\nneighbours = 9223372036854775808"),
    );
    let o = cordon().arg("check").arg(&f).output().unwrap();
    refused(&o, &["formation.neighbours", "1..=2"]);
}

#[test]
fn formations_beyond_the_memory_at_hand_are_refused_with_the_figure_before_building() {
    let dir = scratch("memory");
    for (name, body, field) in [
        (
            "ring-dense",
            "kind = \"ring\"\nagents = 100000\nneighbours = 49999",
            "formation.neighbours",
        ),
        (
            "ring-max",
            "kind = \"ring\"\nagents = 50000000",
            "formation.agents",
        ),
        (
            "lattice-max",
            "kind = \"lattice\"\nagents = 50000000",
            "formation.agents",
        ),
    ] {
        let f = write(&dir, &format!("{name}.toml"), &generated(body));
        let t = Instant::now();
        let o = cordon().arg("check").arg(&f).output().unwrap();
        let e = refused(&o, &[field, "memory", "GB", "available"]);
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "{name}: took {:?}: {e}",
            t.elapsed()
        );
    }
}

#[cfg(target_os = "linux")]
#[test]
fn an_endless_scenario_file_is_refused_after_the_size_cap() {
    let t = Instant::now();
    let o = cordon().args(["check", "/dev/zero"]).output().unwrap();
    refused(&o, &["/dev/zero", "larger than 256 MB"]);
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
}

#[test]
fn a_directory_named_like_a_preset_does_not_shadow_it() {
    let dir = scratch("shadow");
    for _ in 0..2 {
        let o = cordon()
            .current_dir(&dir)
            .args(["run", "stationary", "--out", "stationary", "-q"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(dir.join("stationary/summary.json").is_file());
    let o = cordon().current_dir(&dir).args(["check", "."]).output().unwrap();
    refused(&o, &["is a directory"]);
}

/// A run long enough to be caught mid-way: the 10,000-agent ring for
/// 200 s with its time series.
fn long_ring(dir: &Path) -> PathBuf {
    let text = RING
        .replace("duration = 10.0", "duration = 200.0")
        .replace("timeseries = false", "timeseries = true");
    write(dir, "long.toml", &text)
}

#[cfg(unix)]
#[test]
fn a_signal_during_run_or_compare_leaves_no_file_and_no_directory() {
    let dir = scratch("signals");
    let f = long_ring(&dir);
    for (cmd, sig) in [("run", "INT"), ("run", "TERM"), ("compare", "HUP")] {
        let top = dir.join(format!("new-{cmd}-{sig}"));
        let out = top.join("a/b");
        let child = cordon()
            .arg(cmd)
            .arg(&f)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_for_stage(&out);
        std::thread::sleep(Duration::from_millis(300));
        signal(&child, sig);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{cmd} {sig}: {}", stderr(&o));
        assert!(!top.exists(), "{cmd} {sig}: left {:?}", tree(&top));
    }
    // Into an existing directory: the earlier outputs stay as they were.
    let out = dir.join("old");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("summary.json"), "old").unwrap();
    let child = cordon()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_stage(&out);
    signal(&child, "TERM");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    assert_eq!(tree(&out), vec!["summary.json"]);
    assert_eq!(std::fs::read_to_string(out.join("summary.json")).unwrap(), "old");
}

#[test]
fn something_in_the_way_of_an_output_moves_nothing() {
    let dir = scratch("in-the-way");
    let f = write(&dir, "s.toml", &STRAIGHT.replace("rate = 100.0", "rate = 10.0"));
    let out = dir.join("out");
    let o = cordon()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let before: Vec<(String, Vec<u8>)> = tree(&out)
        .into_iter()
        .map(|p| {
            let b = std::fs::read(out.join(&p)).unwrap();
            (p, b)
        })
        .collect();
    std::fs::remove_file(out.join("summary.json")).unwrap();
    std::fs::create_dir(out.join("summary.json")).unwrap();
    let f2 = write(&dir, "s2.toml", &STRAIGHT.replace("rate = 100.0", "rate = 20.0"));
    let o = cordon()
        .arg("run")
        .arg(&f2)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    refused(&o, &["summary.json", "in the way"]);
    for (p, b) in &before {
        if p != "summary.json" {
            assert_eq!(&std::fs::read(out.join(p)).unwrap(), b, "{p} changed");
        }
    }
    assert!(
        !tree(&out).iter().any(|p| p.contains(".cordon")),
        "{:?}",
        tree(&out)
    );
}

#[cfg(unix)]
#[test]
fn a_dangling_symlink_as_out_is_refused_clearly() {
    let dir = scratch("dangling");
    let link = dir.join("link");
    std::os::unix::fs::symlink(dir.join("nowhere"), &link).unwrap();
    let o = cordon()
        .args(["run", "stationary", "--out"])
        .arg(&link)
        .output()
        .unwrap();
    refused(&o, &["symbolic link to nothing"]);
    assert!(!dir.join("nowhere").exists());
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_standard_output_is_an_error_not_a_success() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let o = cordon()
        .args(["check", "paper-straight"])
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cannot write to standard output"),
        "{}",
        stderr(&o)
    );
    // A closed pipe (`| head`) is not an error.
    let mut child = cordon()
        .args(["check", "paper-straight"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
}

/// A noisy circle whose runs are long: 10^7 steps each.
fn long_circle(dir: &Path) -> PathBuf {
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
        .replace("duration = 60.0", "duration = 100000.0");
    write(dir, "long-circle.toml", &text)
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_the_runs_in_progress_of_a_one_thread_sweep_promptly() {
    let dir = scratch("sweep-stop");
    let f = long_circle(&dir);
    let out = dir.join("out");
    let child = cordon()
        .args(["sweep"])
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .args(["--runs", "4", "--threads", "1", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_stage(&out);
    std::thread::sleep(Duration::from_millis(500));
    let t = Instant::now();
    signal(&child, "INT");
    let o = child.wait_with_output().unwrap();
    let took = t.elapsed();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(took < Duration::from_secs(10), "took {took:?} to stop");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(j["interrupted"], true);
    assert!(j["runs"].as_u64().unwrap() < 4, "{}", j["runs"]);
}

#[cfg(unix)]
#[test]
fn two_sweeps_on_one_directory_do_not_mix_their_rows() {
    let dir = scratch("two-sweeps");
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
        .replace("duration = 60.0", "duration = 5.0");
    let f = write(&dir, "c.toml", &text);
    let out = dir.join("out");
    // The first sweep would take long; it is stopped once the second is done.
    let first = cordon()
        .args(["sweep"])
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .args(["--runs", "1000000", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(&out.join(".cordon.lock"), "the first sweep's lock");
    let second = cordon()
        .args(["sweep"])
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .args(["--runs", "7", "-q"])
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(1), "{}", stderr(&second));
    assert!(
        stderr(&second).contains("another cordon command"),
        "{}",
        stderr(&second)
    );
    signal(&first, "INT");
    let first = first.wait_with_output().unwrap();
    assert_eq!(first.status.code(), Some(130), "{}", stderr(&first));
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(j["planned_runs"], 1_000_000, "sweep.json is the first sweep's");
    assert_eq!(
        csv.lines().count() as u64 - 1,
        j["runs"].as_u64().unwrap(),
        "runs.csv and sweep.json agree"
    );
    assert_eq!(tree(&out), vec!["runs.csv", "sweep.json"]);
}

#[cfg(unix)]
#[test]
fn a_sweep_writes_no_time_series_so_none_is_estimated() {
    let dir = scratch("sweep-no-series");
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml");
    let f = write(&dir, "c.toml", text);
    let out = dir.join("out");
    // 6 * 10^7 steps: a run's time series would be about 25 GB.
    let child = cordon()
        .args(["sweep"])
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .args(["--runs", "1", "--vary", "duration=600000", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_stage(&out);
    signal(&child, "INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(!stderr(&o).contains("timeseries.csv would be"), "{}", stderr(&o));
}

/// `cordon check` on the straight preset with `from` replaced by `to`.
fn check_edited(dir: &Path, name: &str, from: &str, to: &str) -> Output {
    assert!(STRAIGHT.contains(from), "preset lacks {from:?}");
    let f = write(dir, &format!("{name}.toml"), &STRAIGHT.replacen(from, to, 1));
    cordon().arg("check").arg(&f).output().unwrap()
}

/// No number in a message is printed as a long string of digits.
fn no_long_digits(e: &str) {
    let longest = e
        .split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0);
    assert!(longest < 20, "a {longest}-digit number in {e}");
}

#[test]
fn numbers_beyond_double_precision_are_refused_where_they_enter() {
    let dir = scratch("magnitudes");
    for (name, from, to, field, shown) in [
        ("upper", "upper = 2.2", "upper = 1e200", "edges[0].upper", "1e200"),
        (
            "gain",
            "formation_gain = 0.01",
            "formation_gain = 1e308",
            "control.formation_gain",
            "1e308",
        ),
        (
            "position",
            "position = [4.0, 0.0]",
            "position = [4e15, 0.0]",
            "agents[2].position[0]",
            "4e15",
        ),
    ] {
        let o = check_edited(&dir, name, from, to);
        let e = refused(&o, &[field, shown, "double precision"]);
        no_long_digits(&e);
    }
    // Lengths so small that the barrier's denominator squared underflows.
    let tiny = STRAIGHT
        .replacen(
            "position = [1.0, 1.7320508075688772]",
            "position = [1e-80, 0.0]",
            1,
        )
        .replacen(
            "desired = 2.0\nlower = 1.8\nupper = 2.2",
            "desired = 1e-80\nlower = 0.9e-80\nupper = 1.1e-80",
            1,
        )
        .replace(
            "[[edges]]\nbetween = [\"A2\", \"A3\"]",
            "[[x]]\nbetween = [\"A2\", \"A3\"]",
        );
    let tiny = tiny.split("[[x]]").next().unwrap().to_string();
    let f = write(&dir, "tiny.toml", &tiny);
    let o = cordon().arg("check").arg(&f).output().unwrap();
    refused(&o, &["edges[0].lower", "double precision"]);
}

#[test]
fn ids_holding_invisible_format_characters_are_refused() {
    let dir = scratch("ids");
    for (id, code) in [
        ("A1\u{200B}", "U+200B"),
        ("\u{FEFF}A1", "U+FEFF"),
        ("\u{200B}", "U+200B"),
    ] {
        let o = check_edited(&dir, "id", "id = \"A1\"", &format!("id = \"{id}\""));
        refused(&o, &["agents[0].id", code]);
    }
}

#[test]
fn a_far_circle_phase_still_moves_the_target_at_its_speed() {
    let dir = scratch("phase");
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
        .replace("duration = 60.0", "duration = 5.0")
        .replace("phase = -1.5707963267948966", "phase = 1e17");
    let f = write(&dir, "c.toml", &text);
    let out = dir.join("out");
    let o = cordon()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let xy = |line: &str| -> (f64, f64) {
        let v: Vec<f64> = line
            .split(',')
            .skip(1)
            .take(2)
            .map(|s| s.parse().unwrap())
            .collect();
        (v[0], v[1])
    };
    let (a, b) = (xy(csv.lines().nth(1).unwrap()), xy(csv.lines().last().unwrap()));
    // 1 m/s on a 5 m circle for 5 s: one radian, a chord of 2 * 5 * sin(1/2).
    let chord = ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    assert!((chord - 10.0 * 0.5f64.sin()).abs() < 1e-6, "moved {chord} m");
}

#[test]
fn vary_values_equal_as_numbers_are_refused_as_one_point_twice() {
    let dir = scratch("vary-twice");
    let o = cordon()
        .args(["sweep", "paper-straight", "--out"])
        .arg(dir.join("out"))
        .args(["--runs", "1", "--vary", "control.formation_gain=0.01,1e-2"])
        .output()
        .unwrap();
    refused(&o, &["control.formation_gain", "1e-2", "twice", "0.01"]);
    assert!(!dir.join("out").exists());
}

#[test]
fn a_missing_top_level_key_is_named_not_blamed_on_line_one() {
    let dir = scratch("missing");
    let text = STRAIGHT.replacen("duration = 100.0\n", "", 1);
    let text = text
        .split_once("name = ")
        .map(|(_, r)| format!("name = {r}"))
        .unwrap();
    let f = write(&dir, "s.toml", &text);
    let o = cordon().arg("check").arg(&f).output().unwrap();
    let e = refused(&o, &["duration", "required"]);
    assert!(!e.contains("name"), "{e}");
    let o = check_edited(&dir, "gain", "max_speed = 3.0\n", "");
    refused(&o, &["control.max_speed", "required", "gain.toml:8"]);
}

#[test]
fn the_largest_seed_is_accepted_on_the_command_line_as_in_a_file() {
    let dir = scratch("seed");
    let text = include_str!("../../../scenarios/paper-circle-noisy.toml")
        .replace("duration = 60.0", "duration = 1.0")
        .replace("seed = 7", "seed = 18446744073709551615");
    let f = write(&dir, "file.toml", &text);
    let (a, b) = (dir.join("a"), dir.join("b"));
    let o = cordon()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&a)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = cordon()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(&b)
        .args(["-q", "--seed", "18446744073709551615"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |d: &Path| std::fs::read_to_string(d.join("timeseries.csv")).unwrap();
    assert_eq!(read(&a), read(&b));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["seed"], u64::MAX);
}

#[test]
fn a_huge_name_is_refused_before_it_titles_any_plot() {
    let dir = scratch("name");
    let long = "n".repeat(2 << 20);
    let t = Instant::now();
    let o = check_edited(
        &dir,
        "name",
        "name = \"paper-straight\"",
        &format!("name = \"{long}\""),
    );
    refused(&o, &["name", "2097152 characters"]);
    assert!(t.elapsed() < Duration::from_secs(10));
}

#[test]
fn terminal_numbers_are_shown_to_sensible_precision() {
    let o = cordon().args(["check", "hexagon"]).output().unwrap();
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    // The preset's desired distances are 1.9999999999999998 and the like.
    assert!(s.contains("desired 2 in (1.75, 2.25)"), "{s}");
    assert!(!s.contains("1.999999999"), "{s}");
    no_long_digits(&s);
}

#[test]
fn a_sweep_whose_parallel_runs_exceed_the_memory_is_refused_before_running() {
    let dir = scratch("sweep-memory");
    let f = write(&dir, "ring.toml", &generated("kind = \"ring\"\nagents = 100000"));
    let out = dir.join("out");
    let o = cordon()
        .args(["sweep"])
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .args(["--runs", "1", "--threads", "1024", "-q"])
        .output()
        .unwrap();
    refused(&o, &["--threads 1024", "memory", "fewer threads"]);
    assert!(!out.exists());
}

#[test]
fn continuous_runs_of_short_durations_complete_instead_of_underflowing() {
    let dir = scratch("short-continuous");
    for (i, d) in [0.01, 0.0137, 0.023, 0.031, 0.0449, 0.0613, 0.069]
        .iter()
        .enumerate()
    {
        let text = STRAIGHT
            .replace("rate = 100.0\n", "")
            .replace("duration = 100.0", &format!("duration = {d}"));
        let f = write(&dir, &format!("short{i}.toml"), &text);
        let out = dir.join(format!("out{i}"));
        let o = cordon()
            .args(["run", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q"])
            .output()
            .unwrap();
        assert!(o.status.success(), "duration {d}: {}", stderr(&o));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(s["mode"], "continuous");
    }
}
