//! The scenario parser never panics: random text, and valid scenarios with
//! random edits, give either a scenario or an error; a scenario that loads
//! is checked (`cordon check`'s path) and stepped without a panic, and
//! generator tables of hostile sizes are refused quickly. Bounded: a few
//! thousand cases, seconds in a debug build.

use cordon_cli::runner;
use cordon_cli::scenario::{load, Overrides};
use cordon_core::sim::{NoRecorder, Timing};
use proptest::prelude::*;
use std::time::{Duration, Instant};

const PRESETS: [&str; 5] = [
    include_str!("../../../scenarios/paper-straight.toml"),
    include_str!("../../../scenarios/paper-circle-noisy.toml"),
    include_str!("../../../scenarios/hexagon.toml"),
    include_str!("../../../scenarios/stationary.toml"),
    include_str!("../../../scenarios/ring-large.toml"),
];

const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "[[",
    "]]",
    "\"",
    "\n",
    "nan",
    "inf",
    "-inf",
    "0",
    "-1",
    "1e308",
    "1e-320",
    "true",
    "{",
    "}",
    ",",
    "agents",
    "edges",
    "between",
    "lower",
    "upper",
    "desired",
    "rate",
    "noise",
    "seed",
    "formation",
    "kind",
    "ring",
    "disc",
    "lattice",
    "18446744073709551615",
    "-9223372036854775808",
    "\"A1\"",
    "[0.0, 0.0]",
    "9223372036854775808",
    "1e200",
    "1e17",
    "-0.0",
    "4.9e-324",
    "\"A1\u{200B}\"",
    "\u{FEFF}",
    "49999",
    "neighbours",
    "agents = 100000",
    "phase",
    "name",
    "every",
    "max_step",
    "barrier_clamp",
    "safe = true",
    "safe_sigmas",
    "law = \"qlf\"",
];

fn mutate(text: &str, edits: &[(usize, usize, usize)]) -> String {
    let mut s: Vec<char> = text.chars().collect();
    for &(pos, len, tok) in edits {
        if s.is_empty() {
            break;
        }
        let p = pos % s.len();
        let end = (p + len % 12).min(s.len());
        let t: Vec<char> = TOKENS[tok % TOKENS.len()].chars().collect();
        s.splice(p..end, t);
    }
    s.into_iter().collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(s in "\\PC{0,400}") {
        let _ = load(&s, "fuzz.toml", &Overrides::default());
    }

    #[test]
    fn mutated_scenarios_never_panic(
        which in 0usize..5,
        edits in proptest::collection::vec((0usize..100_000, 0usize..64, 0usize..64), 1..6)
    ) {
        let text = mutate(PRESETS[which], &edits);
        let _ = load(&text, "fuzz.toml", &Overrides::default());
    }

    #[test]
    fn scenarios_that_load_check_and_step_without_panic(
        which in 0usize..4,
        edits in proptest::collection::vec((0usize..100_000, 0usize..64, 0usize..64), 1..4)
    ) {
        let text = mutate(PRESETS[which], &edits);
        if let Ok(mut sc) = load(&text, "fuzz.toml", &Overrides::default()) {
            let _ = runner::stepping(&sc);
            // A few control steps (or a short continuous span) of it.
            sc.duration = match sc.timing {
                Timing::Sampled { rate } => sc.duration.min(20.0 / rate),
                Timing::Continuous { .. } => sc.duration.min(0.05),
            };
            if sc.duration * match sc.timing {
                Timing::Sampled { rate } => rate,
                Timing::Continuous { .. } => 1.0,
            } >= 0.5 && sc.formation.len() <= 1000 {
                let _ = runner::simulate(&sc, &mut NoRecorder);
            }
        }
    }

    #[test]
    fn generator_tables_of_hostile_sizes_are_refused_quickly_or_built(
        kind in prop::sample::select(vec!["ring", "lattice", "disc"]),
        agents in prop::sample::select(vec![0u64, 1, 2, 3, 5, 7, 100, 1000, 50_000_000, 50_000_001, u64::MAX]),
        neighbours in prop::option::of(prop::sample::select(vec![0u64, 1, 2, 3, 17, 18, 499, 49_999, 1 << 63, u64::MAX])),
        spacing in prop::option::of(prop::sample::select(vec![1e-7, 1e-6, 0.5, 1.0, 1e6, 1e7, -1.0])),
        bounds in prop::option::of(prop::sample::select(vec![0.0, 1e-12, 0.1, 0.999, 1.0])),
    ) {
        let mut body = format!("kind = \"{kind}\"\nagents = {agents}\n");
        if let Some(k) = neighbours {
            body += &format!("neighbours = {k}\n");
        }
        if let Some(s) = spacing {
            body += &format!("spacing = {s:?}\n");
        }
        if let Some(b) = bounds {
            body += &format!("bounds = {b:?}\n");
        }
        let text = format!(
            "duration = 1.0\n[control]\ntarget_gain = 0.03\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 10.0\n\
             [target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n[formation]\n{body}"
        );
        // Building what fits takes time in proportion to its size; what
        // does not fit is refused before anything is built.
        let t = Instant::now();
        let r = load(&text, "gen.toml", &Overrides::default());
        if r.is_err() {
            prop_assert!(t.elapsed() < Duration::from_secs(2), "refusing took {:?}: {text}", t.elapsed());
        }
    }

    #[test]
    fn overrides_never_panic(key in "[a-z_.0-9]{1,24}", value in "\\PC{0,12}") {
        let o = Overrides { law: None, seed: Some(3), set: vec![(key, value)], safe: false };
        let _ = load(PRESETS[0], "fuzz.toml", &o);
    }
}

#[test]
fn random_generator_tables_never_panic() {
    // Generators with extreme sizes fail cleanly (and fast) rather than panic.
    for body in [
        "kind = \"ring\"\nagents = 0",
        "kind = \"ring\"\nagents = 2",
        "kind = \"ring\"\nagents = 10\nneighbours = 5",
        "kind = \"disc\"\nagents = 100\nneighbours = 0",
        "kind = \"lattice\"\nagents = 1",
        "kind = \"ring\"\nagents = 18446744073709551615",
        "kind = \"disc\"\nagents = 50\nspacing = -1.0",
        "kind = \"ring\"\nagents = 30\nbounds = 1.5",
        "kind = \"ring\"\nagents = 30\nmargin = 5.0",
    ] {
        let text = format!(
            "duration = 1.0\n[control]\ntarget_gain = 0.03\nformation_gain = 0.01\nmax_speed = 3.0\nrate = 10.0\n[target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n[formation]\n{body}\n"
        );
        let _ = load(&text, "gen.toml", &Overrides::default());
    }
}
