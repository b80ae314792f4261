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
        "hexagon-virtual",
        "The ring about a virtual agent (fig. ma_trk_prb): a BLF on each agent's distance to it",
        include_str!("../../../scenarios/hexagon-virtual.toml"),
    ),
    (
        "far-target",
        "paper-straight with noise, the target 50 m away: saturation lets the bounds go",
        include_str!("../../../scenarios/far-target.toml"),
    ),
    (
        "far-target-scheduled",
        "far-target with gain scheduling: the target term capped, K raised far from the target",
        include_str!("../../../scenarios/far-target-scheduled.toml"),
    ),
    (
        "obstacle",
        "paper-straight with a static obstacle on A3's path, kept clear by a barrier",
        include_str!("../../../scenarios/obstacle.toml"),
    ),
    (
        "table2-tighten",
        "Formation change on the fly: Table 2's bounds tighten from (0.5, 2.0) to (0.5, 1.3) mid-run",
        include_str!("../../../scenarios/table2-tighten.toml"),
    ),
    (
        "paper-circle-reshape",
        "paper-circle-noisy with A1-A2 moved at 30 s to bounds that exclude where the pair sits",
        include_str!("../../../scenarios/paper-circle-reshape.toml"),
    ),
    (
        "ring-large",
        "Scale: a generated ring of 10,000 agents, two neighbours each side",
        include_str!("../../../scenarios/ring-large.toml"),
    ),
    (
        "table1-case1",
        "Table 1 case 1: two hexarotors, stationary target, bounds (0.5, 2.0)",
        include_str!("../../../scenarios/table1-case1.toml"),
    ),
    (
        "table1-case2",
        "Table 1 case 2: two hexarotors, stationary target, bounds (0.5, 1.3)",
        include_str!("../../../scenarios/table1-case2.toml"),
    ),
    (
        "table1-case3",
        "Table 1 case 3: two hexarotors, stationary target, bounds (0.5, 1.2), case 1 gains",
        include_str!("../../../scenarios/table1-case3.toml"),
    ),
    (
        "table1-case4",
        "Table 1 case 4: two hexarotors, stationary target, bounds (0.5, 1.2), reduced gains (Fig. ROS_sim)",
        include_str!("../../../scenarios/table1-case4.toml"),
    ),
    (
        "table2-case1",
        "Table 2 case 1: two hexarotors, straight-line target at 0.11 m/s, bounds (0.5, 2.0)",
        include_str!("../../../scenarios/table2-case1.toml"),
    ),
    (
        "table2-case2",
        "Table 2 case 2: two hexarotors, straight-line target at 0.11 m/s, bounds (0.5, 1.3)",
        include_str!("../../../scenarios/table2-case2.toml"),
    ),
    (
        "table2-case3",
        "Table 2 case 3: two hexarotors, straight-line target at 0.17 m/s, bounds (0.5, 2.0)",
        include_str!("../../../scenarios/table2-case3.toml"),
    ),
    (
        "table2-case4",
        "Table 2 case 4: two hexarotors, straight-line target at 0.17 m/s, bounds (0.5, 1.3)",
        include_str!("../../../scenarios/table2-case4.toml"),
    ),
    (
        "table3-case1",
        "Table 3 case 1: two hexarotors, circling target at 0.17 m/s, bounds (0.5, 2.0)",
        include_str!("../../../scenarios/table3-case1.toml"),
    ),
    (
        "table3-case2",
        "Table 3 case 2: two hexarotors, circling target at 0.17 m/s, bounds (0.5, 1.3)",
        include_str!("../../../scenarios/table3-case2.toml"),
    ),
    (
        "table3-case3",
        "Table 3 case 3: two hexarotors, circling target at 0.6 m/s, bounds (0.5, 2.0)",
        include_str!("../../../scenarios/table3-case3.toml"),
    ),
    (
        "table3-case4",
        "Table 3 case 4: two hexarotors, circling target at 0.6 m/s, bounds (0.5, 1.3)",
        include_str!("../../../scenarios/table3-case4.toml"),
    ),
];

/// The preset called `name`.
pub fn find(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|p| p.0 == name).map(|p| p.2)
}
