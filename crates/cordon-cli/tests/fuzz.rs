//! The scenario parser never panics: random text, and valid scenarios with
//! random edits, give either a scenario or an error.

use cordon_cli::scenario::{load, Overrides};
use proptest::prelude::*;

const PRESETS: [&str; 3] = [
    include_str!("../../../scenarios/paper-straight.toml"),
    include_str!("../../../scenarios/paper-circle-noisy.toml"),
    include_str!("../../../scenarios/hexagon.toml"),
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
    #![proptest_config(ProptestConfig { cases: 600, .. ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(s in "\\PC{0,400}") {
        let _ = load(&s, "fuzz.toml", &Overrides::default());
    }

    #[test]
    fn mutated_scenarios_never_panic(
        which in 0usize..3,
        edits in proptest::collection::vec((0usize..100_000, 0usize..64, 0usize..64), 1..6)
    ) {
        let text = mutate(PRESETS[which], &edits);
        let _ = load(&text, "fuzz.toml", &Overrides::default());
    }

    #[test]
    fn overrides_never_panic(key in "[a-z_.0-9]{1,24}", value in "\\PC{0,12}") {
        let o = Overrides { law: None, seed: Some(3), set: vec![(key, value)] };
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
