//! Agents and edges from CSV files (`agents_file`, `edges_file`): the same
//! entries as `[[agents]]` and `[[edges]]`, one per row, for formations too
//! large for TOML.
//!
//! `agents_file` has the columns `id`, `x`, `y` (m), optionally `z` (m),
//! and `standoff` (m); `edges_file` has `a`, `b` (agent ids), `desired`,
//! `lower` and `upper` (m). Columns may come in any order; an unknown or
//! missing column, a row with the wrong number of fields or a value that is
//! not a number is refused naming the file, the line and the column. The
//! rows then go through the same validation as `[[agents]]` and
//! `[[edges]]`, whose messages name the file and the row's line.
//! Relative paths are taken from the scenario file's directory.

use std::path::{Path, PathBuf};

use super::{RawAgent, ScenarioError};

/// Where the entries of a list came from: a CSV file and each entry's line.
#[derive(Clone, Debug)]
pub(super) struct Origin {
    /// The file, as named in errors.
    pub name: String,
    /// The 1-based line of each row, in entry order.
    pub lines: Vec<u64>,
}

const AGENT_COLUMNS: [&str; 5] = ["id", "x", "y", "z", "standoff"];
const EDGE_COLUMNS: [&str; 5] = ["a", "b", "desired", "lower", "upper"];

/// `file` relative to the scenario `source_name`'s directory.
pub(super) fn resolve(source_name: &str, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    match Path::new(source_name).parent() {
        Some(dir) if Path::new(source_name).is_file() => dir.join(p),
        _ => p.to_path_buf(),
    }
}

fn error(name: &str, line: Option<u64>, field: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError {
        field: field.to_string(),
        message: message.into(),
        line: line.map(|l| l as usize),
        column: None,
        source_name: name.to_string(),
    }
}

/// A file's reader, the column of each wanted name, and the file's name.
type Opened = (csv::Reader<std::fs::File>, Vec<Option<usize>>, String);

/// A reader of `path` and, per name in `wanted`, its column index; every
/// `required` column must be there and no unknown one.
fn open(path: &Path, key: &str, wanted: &[&str], required: &[&str]) -> Result<Opened, ScenarioError> {
    let name = path.display().to_string();
    let file =
        std::fs::File::open(path).map_err(|e| error(&name, None, key, format!("cannot read {name}: {e}")))?;
    let mut rd = csv::ReaderBuilder::new()
        .trim(csv::Trim::Headers)
        .comment(Some(b'#'))
        .buffer_capacity(1 << 20)
        .from_reader(file);
    let header = rd
        .headers()
        .map_err(|e| error(&name, Some(1), key, format!("cannot read the header: {e}")))?
        .clone();
    let mut at = vec![None; wanted.len()];
    for (i, h) in header.iter().enumerate() {
        match wanted.iter().position(|&w| w == h) {
            Some(w) if at[w].is_some() => {
                return Err(error(&name, Some(1), key, format!("column {h:?} appears twice")));
            }
            Some(w) => at[w] = Some(i),
            None => {
                return Err(error(
                    &name,
                    Some(1),
                    key,
                    format!("unknown column {h:?} (the columns are {})", wanted.join(", ")),
                ));
            }
        }
    }
    for r in required {
        let w = wanted
            .iter()
            .position(|w| w == r)
            .expect("a required column is wanted");
        if at[w].is_none() {
            return Err(error(
                &name,
                Some(1),
                key,
                format!("the header lacks the column {r:?}"),
            ));
        }
    }
    Ok((rd, at, name))
}

/// One data row being read: its fields and where it is.
struct Row<'r> {
    rec: &'r csv::ByteRecord,
    name: &'r str,
    line: u64,
    key: &'static str,
}

impl Row<'_> {
    /// Field `i` (column `column`) as text, trimmed.
    fn text(&self, i: usize, column: &str) -> Result<&str, ScenarioError> {
        std::str::from_utf8(&self.rec[i]).map(str::trim).map_err(|_| {
            error(
                self.name,
                Some(self.line),
                self.key,
                format!("column {column}: not UTF-8 text"),
            )
        })
    }

    /// Field `i` (column `column`) as a number.
    fn number(&self, i: usize, column: &str) -> Result<f64, ScenarioError> {
        let s = self.text(i, column)?;
        s.parse::<f64>().map_err(|_| {
            error(
                self.name,
                Some(self.line),
                self.key,
                format!("column {column}: {s:?} is not a number"),
            )
        })
    }
}

/// Reads the rows of `rd` with `row`; a malformed row is refused naming
/// its line. Returns the entries and each one's line.
fn rows<T>(
    rd: &mut csv::Reader<std::fs::File>,
    name: &str,
    key: &'static str,
    mut row: impl FnMut(&Row<'_>) -> Result<T, ScenarioError>,
) -> Result<(Vec<T>, Vec<u64>), ScenarioError> {
    let (mut out, mut lines) = (Vec::new(), Vec::new());
    let mut rec = csv::ByteRecord::new();
    loop {
        match rd.read_byte_record(&mut rec) {
            Ok(false) => break,
            Ok(true) => {
                let line = rec.position().map_or(0, |p| p.line());
                out.push(row(&Row {
                    rec: &rec,
                    name,
                    line,
                    key,
                })?);
                lines.push(line);
            }
            Err(e) => {
                let line = e.position().map(|p| p.line());
                let msg = match e.kind() {
                    csv::ErrorKind::UnequalLengths {
                        expected_len, len, ..
                    } => {
                        format!("has {len} fields, the header {expected_len}")
                    }
                    _ => e.to_string(),
                };
                return Err(error(name, line, key, msg));
            }
        }
    }
    Ok((out, lines))
}

/// The agents of `path` as `[[agents]]` entries.
pub(super) fn agents(path: &Path) -> Result<(Vec<RawAgent>, Origin), ScenarioError> {
    let key = "agents_file";
    let (mut rd, at, name) = open(path, key, &AGENT_COLUMNS, &["id", "x", "y", "standoff"])?;
    let [id, x, y, z, standoff] = [at[0], at[1], at[2], at[3], at[4]];
    let (id, x, y, standoff) = (id.unwrap(), x.unwrap(), y.unwrap(), standoff.unwrap());
    let (agents, lines) = rows(&mut rd, &name, key, |r| {
        let mut position = vec![r.number(x, "x")?, r.number(y, "y")?];
        if let Some(z) = z {
            position.push(r.number(z, "z")?);
        }
        Ok(RawAgent {
            id: r.text(id, "id")?.to_string(),
            position,
            standoff: r.number(standoff, "standoff")?,
        })
    })?;
    Ok((agents, Origin { name, lines }))
}

/// The edges of `path`, row by row: `entry` gets each row's index, its
/// agent ids and `[desired, lower, upper]`, and validates it as an
/// `[[edges]]` entry; an error it returns is given the row's file and line.
/// Returns where the rows came from.
pub(super) fn edges_into(
    path: &Path,
    mut entry: impl FnMut(usize, [&str; 2], [f64; 3]) -> Result<(), ScenarioError>,
) -> Result<Origin, ScenarioError> {
    let key = "edges_file";
    let (mut rd, at, name) = open(path, key, &EDGE_COLUMNS, &EDGE_COLUMNS)?;
    let [a, b, desired, lower, upper] = [at[0], at[1], at[2], at[3], at[4]].map(Option::unwrap);
    let mut i = 0;
    let (_, lines) = rows(&mut rd, &name, key, |r| {
        let between = [r.text(a, "a")?, r.text(b, "b")?];
        let values = [
            r.number(desired, "desired")?,
            r.number(lower, "lower")?,
            r.number(upper, "upper")?,
        ];
        entry(i, between, values).map_err(|mut e| {
            e.source_name = name.clone();
            e.line = Some(r.line as usize);
            e.column = None;
            e
        })?;
        i += 1;
        Ok(())
    })?;
    Ok(Origin { name, lines })
}
