//! Large scenario files: the `[[agents]]` and `[[edges]]` entries parsed
//! in pieces.
//!
//! The TOML parser holds a spanned document of everything it parses, about
//! 26 times the text's size, so a whole 10^6-agent file does not fit in
//! memory. The entries of a list of tables are independent of each other
//! and of the other tables, so a file is cut at its table headers into
//! segments: the `[[agents]]` and `[[edges]]` segments are parsed in
//! consecutive runs of about [`PIECE`] bytes on rayon's threads, each run a
//! slice of the text, and the other segments, joined in their order, as the
//! rest of the document. The result is what parsing the whole text gives.
//!
//! Anything this cannot be sure of is left to the whole parse (the caller's,
//! when [`parse`] returns `None`): a file under [`MIN_LEN`] bytes, a
//! multi-line string (which could hold a line that looks like a header), a
//! table under an entry (`[agents.x]`), entries also given inline
//! (`agents = [...]`), and any error at all, so a bad file gets the whole
//! parse's message.

use rayon::prelude::*;
use serde::Deserialize;

use super::{RawAgent, RawEdge, RawScenario};

/// Files shorter than this are parsed whole.
pub(super) const MIN_LEN: usize = 4 << 20;
/// Bytes of entries per piece.
pub(super) const PIECE: usize = 1 << 18;

/// The entries of one piece.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Entries {
    #[serde(default)]
    agents: Vec<RawAgent>,
    #[serde(default)]
    edges: Vec<RawEdge>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Header {
    /// `[[agents]]` or `[[edges]]`.
    Entry,
    /// Any other table header.
    Other,
    /// A table under an entry (`[agents.x]`, `[[edges.y]]`).
    Under,
}

/// The header a line opens, if it is one: `[key]` or `[[key]]` with a key
/// that starts as a bare or quoted key does (a line of a multi-line array,
/// such as `[1, 2]`, is not one).
fn header(line: &str) -> Option<Header> {
    let l = line.trim_start();
    let inner = l.strip_prefix("[[").or_else(|| l.strip_prefix('['))?;
    let inner = inner.trim_start();
    let first = inner.chars().next()?;
    if !(first.is_ascii_alphabetic() || first == '_' || first == '"' || first == '\'') {
        return None;
    }
    let close = if l.starts_with("[[") { "]]" } else { "]" };
    let end = inner.find(close)?;
    let key = inner[..end].trim();
    let rest = inner[end + close.len()..].trim_start();
    if !(rest.is_empty() || rest.starts_with('#')) {
        return None;
    }
    let entries = ["agents", "edges"];
    if close == "]]" && entries.contains(&key) {
        return Some(Header::Entry);
    }
    let root = key.split('.').next().unwrap_or("").trim();
    Some(
        if entries.contains(&root) || entries.iter().any(|e| root == format!("\"{e}\"")) {
            Header::Under
        } else {
            Header::Other
        },
    )
}

/// The scenario of `text`, as `toml::from_str` gives it, parsed in pieces;
/// `None` when the whole text is to be parsed instead (see the module).
pub(super) fn parse(text: &str) -> Option<RawScenario> {
    parse_with(text, MIN_LEN, PIECE)
}

fn parse_with(text: &str, min_len: usize, piece: usize) -> Option<RawScenario> {
    if text.len() < min_len || text.contains("\"\"\"") || text.contains("'''") {
        return None;
    }
    // Segments: (is an entry, start byte), each running to the next's start.
    let mut segments: Vec<(bool, usize)> = vec![(false, 0)];
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        match header(line) {
            Some(Header::Under) => return None,
            Some(h) => segments.push((h == Header::Entry, at)),
            None => {}
        }
        at += line.len();
    }
    let ends: Vec<usize> = segments.iter().skip(1).map(|s| s.1).chain([text.len()]).collect();
    let mut rest = String::new();
    let mut pieces: Vec<(usize, usize)> = Vec::new();
    for (&(entry, start), &end) in segments.iter().zip(&ends) {
        if !entry {
            rest.push_str(&text[start..end]);
            if !rest.ends_with('\n') {
                rest.push('\n');
            }
        } else {
            match pieces.last_mut() {
                Some(p) if p.1 == start && p.1 - p.0 < piece => p.1 = end,
                _ => pieces.push((start, end)),
            }
        }
    }
    if pieces.is_empty() {
        return None;
    }
    let mut raw: RawScenario = toml::from_str(&rest).ok()?;
    if !raw.agents.is_empty() || !raw.edges.is_empty() {
        return None;
    }
    let parts: Vec<Option<Entries>> = pieces
        .par_iter()
        .map(|&(a, b)| toml::from_str(&text[a..b]).ok())
        .collect();
    for p in parts {
        let p = p?;
        raw.agents.extend(p.agents);
        raw.edges.extend(p.edges);
    }
    Some(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scenario with tables before, between and after its entries.
    fn text(n: usize) -> String {
        let mut s = String::from(
            "name = \"pieces\"\nduration = 1.0\n\n[control]\ntarget_gain = 0.03\nformation_gain = 0.01\n\
             max_speed = 3.0\nrate = 100.0\n",
        );
        for k in 0..n {
            s.push_str(&format!(
                "[[agents]] # agent {k}\nid = \"A{k}\"\nposition = [{k}.5, -{k}.25]\nstandoff = {}\n\n",
                k + 1
            ));
            if k == n / 2 {
                s.push_str("[target]\nmotion = \"stationary\"\nposition = [0.0, 0.0]\n");
            }
        }
        for k in 0..n {
            s.push_str(&format!(
                "  [[ edges ]]\nbetween = [\"A{k}\", \"A{}\"]\ndesired = 1.0\nlower = 0.5\nupper = 1.5\n",
                (k + 1) % n
            ));
        }
        s.push_str("[output]\ntimeseries = false\n");
        s
    }

    fn whole(text: &str) -> String {
        format!("{:?}", toml::from_str::<RawScenario>(text).unwrap())
    }

    #[test]
    fn entries_parsed_in_pieces_are_the_whole_parse() {
        let t = text(300);
        let got = parse_with(&t, 0, 200).expect("splits");
        assert_eq!(format!("{got:?}"), whole(&t));
        assert_eq!(got.agents.len(), 300);
        assert_eq!(got.edges.len(), 300);
        // One piece gives the same.
        let one = parse_with(&t, 0, usize::MAX).expect("splits");
        assert_eq!(format!("{one:?}"), whole(&t));
    }

    #[test]
    fn what_pieces_cannot_be_sure_of_is_left_to_the_whole_parse() {
        let t = text(20);
        assert!(parse_with(&t, t.len() + 1, 200).is_none(), "short file");
        let quoted = t.replacen("name = \"pieces\"", "name = \"\"\"pieces\"\"\"", 1);
        assert!(parse_with(&quoted, 0, 200).is_none(), "multi-line string");
        let under = t.replacen("[output]", "[agents.extra]\nx = 1\n[output]", 1);
        assert!(parse_with(&under, 0, 200).is_none(), "a table under an entry");
        let inline = t.replacen(
            "duration = 1.0\n",
            "duration = 1.0\nagents = [{ id = \"Z\", position = [0.0, 0.0], standoff = 1.0 }]\n",
            1,
        );
        assert!(parse_with(&inline, 0, 200).is_none(), "entries also inline");
        let bad = t.replacen("standoff = 7\n", "", 1);
        assert!(parse_with(&bad, 0, 200).is_none(), "a bad entry");
        assert!(toml::from_str::<RawScenario>(&bad).is_err());
        let bad_rest = t.replacen("max_speed = 3.0", "max_speed = \"fast\"", 1);
        assert!(parse_with(&bad_rest, 0, 200).is_none(), "a bad table");
    }

    #[test]
    fn only_table_headers_cut_the_text() {
        assert!(header("[[agents]]\n") == Some(Header::Entry));
        assert!(header("  [[ edges ]]  # the edges\n") == Some(Header::Entry));
        assert!(header("[agents]\n") == Some(Header::Under));
        assert!(header("[[agents.x]]\n") == Some(Header::Under));
        assert!(header("[control]\n") == Some(Header::Other));
        assert!(header("[[obstacles]]\n") == Some(Header::Other));
        assert!(header("[1, 2],\n").is_none());
        assert!(header("[[0.0, 1.0], [2.0, 3.0]]\n").is_none());
        assert!(header("[control] x = 1\n").is_none());
        assert!(header("id = \"[[agents]]\"\n").is_none());
    }
}
