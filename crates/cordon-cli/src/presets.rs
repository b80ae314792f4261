//! Built-in scenarios, the files of `scenarios/` compiled into the binary.

/// (name, what it reproduces, TOML text).
pub const PRESETS: &[(&str, &str, &str)] = &[
    (
        "paper-straight",
        "Figs. 3-4: BLF keeps bounds and cyclic order, QLF lets A2 cross A1-A3",
        include_str!("../../../scenarios/paper-straight.toml"),
    ),
    (
        "paper-circle-noisy",
        "Figs. 5-6: circular target with noise on distances and target velocity",
        include_str!("../../../scenarios/paper-circle-noisy.toml"),
    ),
    (
        "stationary",
        "Table 1 style: two agents about a stationary target",
        include_str!("../../../scenarios/stationary.toml"),
    ),
    (
        "hexagon",
        "The six-agent ring of the paper's extension (fig. ma_trk_prb)",
        include_str!("../../../scenarios/hexagon.toml"),
    ),
    (
        "ring-large",
        "Scale: a generated ring of 10,000 agents, two neighbours each side",
        include_str!("../../../scenarios/ring-large.toml"),
    ),
];

/// The preset called `name`.
pub fn find(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|p| p.0 == name).map(|p| p.2)
}
