//! What a run may take from the machine: the memory a formation needs,
//! estimated from its size before anything is built, against the memory
//! the process can have; and the largest scenario file read.

use cordon_core::formation::MAX_TRIANGLES;

/// Largest scenario file read (bytes); a longer one is refused unread.
pub const MAX_SCENARIO_BYTES: u64 = 256 << 20;

/// Peak bytes per agent while a formation is built and run: ids, positions,
/// standoffs, the adjacency offsets, metrics, the simulator's state and the
/// plot trace and the time-series header. Fitted, with margin, to the peak
/// resident memory of `cordon run` on rings of 5 · 10^4 to 2 · 10^5 agents
/// (1 to 8 neighbours each side) and a disc of 10^5 agents.
const BYTES_PER_AGENT: f64 = 800.0;
/// Peak bytes per edge: the generator's pairs, the edge list, both
/// half-edges, the bound indices, the edge metrics, the edge-once terms and
/// the edge's time-series column name.
const BYTES_PER_EDGE: f64 = 800.0;
/// Peak bytes per triangle: its indices, its orientation sign, and the list
/// doubling as it grows.
const BYTES_PER_TRIANGLE: f64 = 40.0;

/// Bytes a run of `agents` agents, `edges` edges and about `triangles`
/// triangles holds at its peak (the triangles are capped at what a
/// formation may have).
pub fn bytes_needed(agents: f64, edges: f64, triangles: f64) -> f64 {
    BYTES_PER_AGENT * agents
        + BYTES_PER_EDGE * edges
        + BYTES_PER_TRIANGLE * triangles.min(MAX_TRIANGLES as f64)
}

/// Bytes this process can still allocate: the least of the memory the
/// system has available, the control group's limit and the address-space
/// limit (Linux; `None` where none of them is known).
pub fn bytes_available() -> Option<f64> {
    let mut least: Option<f64> = None;
    let mut take = |v: Option<f64>| {
        if let Some(v) = v {
            least = Some(least.map_or(v, |l: f64| l.min(v)));
        }
    };
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    take(meminfo.as_deref().and_then(|m| kib_field(m, "MemAvailable:")));
    take(cgroup_room());
    take(address_space_room());
    least
}

fn kib_field(text: &str, key: &str) -> Option<f64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: f64 = line[key.len()..].split_whitespace().next()?.parse().ok()?;
    Some(kib * 1024.0)
}

/// Limit minus usage of the process's cgroup-v2 memory controller.
fn cgroup_room() -> Option<f64> {
    let cgroup = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = cgroup.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let dir = std::path::Path::new("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let max: f64 = std::fs::read_to_string(dir.join("memory.max"))
        .ok()?
        .trim()
        .parse()
        .ok()?;
    let current: f64 = std::fs::read_to_string(dir.join("memory.current"))
        .ok()
        .and_then(|c| c.trim().parse().ok())
        .unwrap_or(0.0);
    Some((max - current).max(0.0))
}

/// The soft address-space limit (`ulimit -v`) minus the address space in use.
fn address_space_room() -> Option<f64> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits.lines().find(|l| l.starts_with("Max address space"))?;
    let soft: f64 = line["Max address space".len()..]
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    let status = std::fs::read_to_string("/proc/self/status").ok();
    let used = status
        .as_deref()
        .and_then(|s| kib_field(s, "VmSize:"))
        .unwrap_or(0.0);
    Some((soft - used).max(0.0))
}

/// `Err` with both figures when a run needing `bytes` cannot have them.
pub fn check_memory(bytes: f64) -> Result<(), String> {
    match bytes_available() {
        Some(avail) if bytes > avail => Err(format!(
            "the run would need about {} of memory, more than the {} available",
            human_bytes(bytes),
            human_bytes(avail)
        )),
        _ => Ok(()),
    }
}

/// `1.23 GB`, `456 MB`, `12 kB`.
pub fn human_bytes(b: f64) -> String {
    if b >= 1e9 {
        format!("{:.3} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", (b / 1e3).ceil())
    }
}
