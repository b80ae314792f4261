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

/// A file read whole: its bytes, the column of each wanted name, the
/// header's field count, where the data rows start (byte, 1-based line)
/// and the file's name.
struct Table {
    bytes: Vec<u8>,
    at: Vec<Option<usize>>,
    fields: usize,
    start: usize,
    line: u64,
    name: String,
}

/// `path` read whole, its header checked: per name in `wanted`, its column
/// index; every `required` column must be there and no unknown one.
fn open(path: &Path, key: &str, wanted: &[&str], required: &[&str]) -> Result<Table, ScenarioError> {
    let name = path.display().to_string();
    let bytes =
        std::fs::read(path).map_err(|e| error(&name, None, key, format!("cannot read {name}: {e}")))?;
    let mut rd = reader(true).from_reader(&bytes[..]);
    let header = rd
        .headers()
        .map_err(|e| error(&name, Some(1), key, format!("cannot read the header: {e}")))?
        .clone();
    let next = rd.position().clone();
    drop(rd);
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
    Ok(Table {
        start: next.byte() as usize,
        line: next.line(),
        fields: header.len(),
        bytes,
        at,
        name,
    })
}

/// The reader every piece of a file is read with (`#` starts a comment
/// line); `headers` for the piece holding the header.
fn reader(headers: bool) -> csv::ReaderBuilder {
    let mut b = csv::ReaderBuilder::new();
    b.trim(csv::Trim::Headers)
        .comment(Some(b'#'))
        .has_headers(headers)
        .flexible(true);
    b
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

/// Bytes per piece of a file read in parallel.
const PIECE: usize = 1 << 20;

/// The data rows of `t` through `row`, which gets a state of its own per
/// piece (`S::default()` at the piece's start, for hints only: the
/// entries must not depend on it), each row and its index among the rows,
/// an index to name in an error only (a piece is read
/// first with its rows indexed from 0, and again with their true indices if
/// it fails); a malformed row is refused naming its line. Returns the
/// entries and each one's line, in file order.
///
/// A file without quotes (`"`) is cut at line ends into pieces of about
/// `piece` bytes that rayon's threads read at once, each piece's lines
/// counted from the newlines before it. A record cannot span pieces, since
/// only a quoted field holds a line end, and a quoted file is read as one
/// piece. The result, and the error of a bad file, are those of reading it
/// in one piece: the first piece that fails is read again with its rows'
/// true indices, so its error is the one a serial read gives.
fn rows<T: Send, S: Default>(
    t: &Table,
    key: &'static str,
    piece: usize,
    row: impl Fn(&mut S, &Row<'_>, usize) -> Result<T, ScenarioError> + Sync,
) -> Result<(Vec<T>, Vec<u64>), ScenarioError> {
    use rayon::prelude::*;
    let data = &t.bytes[t.start.min(t.bytes.len())..];
    let mut cuts = vec![0];
    if !data.contains(&b'"') {
        let mut at = piece.max(1);
        while at < data.len() {
            match data[at..].iter().position(|&b| b == b'\n') {
                Some(nl) if at + nl + 1 < data.len() => {
                    cuts.push(at + nl + 1);
                    at += nl + 1 + piece.max(1);
                }
                _ => break,
            }
        }
    }
    cuts.push(data.len());
    let spans: Vec<(usize, usize)> = cuts.windows(2).map(|w| (w[0], w[1])).collect();
    let newlines: Vec<u64> = spans
        .par_iter()
        .map(|&(a, b)| data[a..b].iter().filter(|&&c| c == b'\n').count() as u64)
        .collect();
    let firsts: Vec<u64> = newlines
        .iter()
        .scan(t.line, |line, &n| {
            let first = *line;
            *line += n;
            Some(first)
        })
        .collect();
    let read = |k: usize, base: usize| {
        let rows = newlines[k] as usize + 1;
        piece_rows(
            t,
            key,
            &data[spans[k].0..spans[k].1],
            (firsts[k], rows),
            base,
            &row,
        )
    };
    let mut parts: Vec<_> = (0..spans.len()).into_par_iter().map(|k| read(k, 0)).collect();
    if let Some(bad) = parts.iter().position(Result::is_err) {
        let base = parts[..bad]
            .iter()
            .map(|p| p.as_ref().map_or(0, |(v, _)| v.len()))
            .sum();
        return read(bad, base);
    }
    let total = parts.iter().map(|p| p.as_ref().map_or(0, |(v, _)| v.len())).sum();
    let (mut out, mut lines) = (Vec::with_capacity(total), Vec::with_capacity(total));
    for p in parts.drain(..) {
        let (v, l) = p.expect("no piece failed");
        out.extend(v);
        lines.extend(l);
    }
    Ok((out, lines))
}

/// The rows of one piece of `t`'s data, whose first line is `first` and
/// which holds at most `rows` rows, the rows indexed from `base`.
fn piece_rows<T, S: Default>(
    t: &Table,
    key: &'static str,
    bytes: &[u8],
    (first, rows): (u64, usize),
    base: usize,
    row: &impl Fn(&mut S, &Row<'_>, usize) -> Result<T, ScenarioError>,
) -> Result<(Vec<T>, Vec<u64>), ScenarioError> {
    let mut state = S::default();
    let mut rd = reader(false).from_reader(bytes);
    let (mut out, mut lines) = (Vec::with_capacity(rows), Vec::with_capacity(rows));
    let mut rec = csv::ByteRecord::new();
    loop {
        match rd.read_byte_record(&mut rec) {
            Ok(false) => break,
            Ok(true) => {
                let line = first + rec.position().map_or(0, |p| record_line(bytes, p)) - 1;
                if rec.len() != t.fields {
                    return Err(error(
                        &t.name,
                        Some(line),
                        key,
                        format!("has {} fields, the header {}", rec.len(), t.fields),
                    ));
                }
                out.push(row(
                    &mut state,
                    &Row {
                        rec: &rec,
                        name: &t.name,
                        line,
                        key,
                    },
                    base + out.len(),
                )?);
                lines.push(line);
            }
            Err(e) => {
                let line = e.position().map(|p| first + p.line() - 1);
                return Err(error(&t.name, line, key, e.to_string()));
            }
        }
    }
    Ok((out, lines))
}

/// The 1-based line, within `bytes`, of the record the reader placed at
/// `p`: the reader's position is where its search for the record began,
/// before the comment and empty lines it skipped, so those are skipped here.
fn record_line(bytes: &[u8], p: &csv::Position) -> u64 {
    let (mut at, mut line) = (p.byte() as usize, p.line());
    while at < bytes.len() {
        let end = bytes[at..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| at + e);
        let text = &bytes[at..end];
        if !(text.first() == Some(&b'#') || text.is_empty() || text == b"\r") {
            break;
        }
        at = end + 1;
        line += 1;
    }
    line
}

/// The agents of `path` as `[[agents]]` entries.
pub(super) fn agents(path: &Path) -> Result<(Vec<RawAgent>, Origin), ScenarioError> {
    agents_in_pieces(path, PIECE)
}

fn agents_in_pieces(path: &Path, piece: usize) -> Result<(Vec<RawAgent>, Origin), ScenarioError> {
    let key = "agents_file";
    let t = open(path, key, &AGENT_COLUMNS, &["id", "x", "y", "standoff"])?;
    let [id, x, y, z, standoff] = [t.at[0], t.at[1], t.at[2], t.at[3], t.at[4]];
    let (id, x, y, standoff) = (id.unwrap(), x.unwrap(), y.unwrap(), standoff.unwrap());
    let (agents, lines) = rows(&t, key, piece, |_: &mut (), r, _| {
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
    Ok((agents, Origin { name: t.name, lines }))
}

/// The edges of `path`, row by row: `entry` gets a hint state of its own
/// per piece of the file (see [`rows`]), each row's index, its agent ids
/// and `[desired, lower, upper]`, and validates it as an `[[edges]]`
/// entry; an error it returns is given the row's file and line. Returns
/// the entries, in file order, and where the rows came from.
pub(super) fn edges<T: Send, S: Default>(
    file: EdgesFile,
    entry: impl Fn(&mut S, usize, [&str; 2], [f64; 3]) -> Result<T, ScenarioError> + Sync,
) -> Result<(Vec<T>, Origin), ScenarioError> {
    edges_of(file.0, PIECE, entry)
}

/// An edges file read whole, its header checked (see [`edges`]).
pub(super) struct EdgesFile(Table);

/// Reads the edges file `path` and checks its header, so that its rows can
/// be read once the agents are known.
pub(super) fn open_edges(path: &Path) -> Result<EdgesFile, ScenarioError> {
    open(path, "edges_file", &EDGE_COLUMNS, &EDGE_COLUMNS).map(EdgesFile)
}

#[cfg(test)]
fn edges_in_pieces<T: Send, S: Default>(
    path: &Path,
    piece: usize,
    entry: impl Fn(&mut S, usize, [&str; 2], [f64; 3]) -> Result<T, ScenarioError> + Sync,
) -> Result<(Vec<T>, Origin), ScenarioError> {
    edges_of(open_edges(path)?.0, piece, entry)
}

fn edges_of<T: Send, S: Default>(
    t: Table,
    piece: usize,
    entry: impl Fn(&mut S, usize, [&str; 2], [f64; 3]) -> Result<T, ScenarioError> + Sync,
) -> Result<(Vec<T>, Origin), ScenarioError> {
    let key = "edges_file";
    let [a, b, desired, lower, upper] = [t.at[0], t.at[1], t.at[2], t.at[3], t.at[4]].map(Option::unwrap);
    let (out, lines) = rows(&t, key, piece, |state: &mut S, r, i| {
        let between = [r.text(a, "a")?, r.text(b, "b")?];
        let values = [
            r.number(desired, "desired")?,
            r.number(lower, "lower")?,
            r.number(upper, "upper")?,
        ];
        entry(state, i, between, values).map_err(|mut e| {
            e.source_name = t.name.clone();
            e.line = Some(r.line as usize);
            e.column = None;
            e
        })
    })?;
    Ok((out, Origin { name: t.name, lines }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `text` as the file `name` in a scratch directory of its own.
    fn file(name: &str, text: &str) -> (crate::test_scratch::Scratch, PathBuf) {
        let d = crate::test_scratch::Scratch::new("csv", name, true);
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        (d, p)
    }

    /// Each row's ends and values, refusing the end "BAD".
    fn entry(
        _: &mut (),
        i: usize,
        [a, b]: [&str; 2],
        v: [f64; 3],
    ) -> Result<(String, String, [f64; 3]), ScenarioError> {
        if b == "BAD" {
            return Err(error("", None, "edges_file", format!("edges[{i}] names BAD")));
        }
        Ok((a.to_string(), b.to_string(), v))
    }

    fn edges_text(rows: usize) -> String {
        let mut s = String::from("a,b,desired,lower,upper\n# a comment line\n");
        for k in 0..rows {
            s.push_str(&format!("A{k},A{},{}.5,1,{}\n", k + 1, k + 2, k + 3));
            if k % 7 == 3 {
                s.push_str("# another comment\n\n");
            }
        }
        s
    }

    #[test]
    fn a_file_read_in_many_pieces_gives_the_rows_and_lines_of_one_piece() {
        let (_d, p) = file("pieces.csv", &edges_text(300));
        let (one, from_one) = edges_in_pieces(&p, 1 << 30, entry).unwrap();
        let (many, from_many) = edges_in_pieces(&p, 64, entry).unwrap();
        assert_eq!(one.len(), 300);
        assert_eq!(one, many);
        assert_eq!(from_one.lines, from_many.lines);
        // The header is line 1, the comment line 2: the first row is line 3,
        // and every row's line holds that row.
        assert_eq!(from_one.lines[0], 3);
        let text = edges_text(300);
        let lines: Vec<&str> = text.lines().collect();
        for (r, &l) in one.iter().zip(&from_one.lines) {
            assert!(
                lines[l as usize - 1].starts_with(&format!("{},{},", r.0, r.1)),
                "line {l}"
            );
        }
        std::fs::remove_file(p).unwrap();
    }

    #[test]
    fn a_bad_row_read_in_pieces_is_refused_with_its_true_index_and_line() {
        let text = edges_text(300);
        let (one, _) = edges_in_pieces(&file("ok.csv", &text).1, 1 << 30, entry).unwrap();
        let (i, a) = (250, "A250");
        let line_of = |text: &str| {
            text.lines()
                .position(|l| l.starts_with(&format!("{a},")))
                .unwrap() as u64
                + 1
        };
        assert_eq!(one[i].0, a);
        for (what, bad) in [
            (
                "an entry refused",
                text.replacen(&format!("{a},A251,"), &format!("{a},BAD,"), 1),
            ),
            (
                "a short row",
                text.replacen(&format!("{a},A251,"), &format!("{a},"), 1),
            ),
            (
                "a number",
                text.replacen(&format!("{a},A251,252.5"), &format!("{a},A251,x"), 1),
            ),
        ] {
            let (_d, p) = file("bad.csv", &bad);
            let e1 = edges_in_pieces(&p, 1 << 30, entry).unwrap_err();
            let e2 = edges_in_pieces(&p, 64, entry).unwrap_err();
            assert_eq!(e1.to_string(), e2.to_string(), "{what}");
            assert_eq!(e2.line, Some(line_of(&bad) as usize), "{what}: {e2}");
            if what == "an entry refused" {
                assert!(e2.message.contains(&format!("edges[{i}]")), "{e2}");
            }
            std::fs::remove_file(p).unwrap();
        }
    }

    #[test]
    fn a_quoted_field_may_hold_a_line_end() {
        let mut text = String::from("id,x,y,standoff\n\"A\n0\",0,0,1\n");
        for k in 1..200 {
            text.push_str(&format!("A{k},{k},0,1\n"));
        }
        let (agents, from) = agents_in_pieces(&file("quoted.csv", &text).1, 16).unwrap();
        assert_eq!(agents.len(), 200);
        assert_eq!(agents[0].id, "A\n0");
        assert_eq!(agents[1].id, "A1");
        assert_eq!(from.lines[1], 4);
    }
}
