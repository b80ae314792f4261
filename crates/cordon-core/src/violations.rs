//! Violation records: each edge's time outside its bounds and first exit,
//! kept only for the edges that have been outside.
//!
//! A run whose edges keep their bounds, as a barrier law's do, holds no
//! record at all; an edge found at or beyond a bound gets one (20 B) at
//! the first such instant. The step loop's edge passes go in parallel
//! chunks of consecutive edges: each chunk reads its records through
//! [`Ledger::records`] and adds to the time outside of the edges it finds
//! outside (each record has one writer per instant), and reports the
//! edges it finds outside with no record yet as a [`Fresh`] span. After
//! the pass, [`Ledger::admit`] finds those edges again in that span and
//! gives them records, with the same values a dense array would hold.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// The edges a pass found outside their bounds with no record yet: the
/// lowest and highest index among them, and how many there are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Fresh {
    first: u32,
    last: u32,
    count: u32,
}

impl Fresh {
    /// No edge.
    pub(crate) const NONE: Self = Self {
        first: u32::MAX,
        last: 0,
        count: 0,
    };

    #[inline(always)]
    fn note(&mut self, e: u32) {
        self.first = self.first.min(e);
        self.last = self.last.max(e);
        self.count += 1;
    }

    /// The edges of two disjoint passes.
    #[inline(always)]
    pub(crate) fn join(self, o: Self) -> Self {
        Self {
            first: self.first.min(o.first),
            last: self.last.max(o.last),
            count: self.count + o.count,
        }
    }
}

/// Every record, in increasing edge order, as three parallel arrays.
#[derive(Debug, Default)]
pub(crate) struct Ledger {
    /// The edges that have been outside, increasing.
    edges: Vec<u32>,
    /// Each one's time outside (s), as `f64` bits.
    time: Vec<AtomicU64>,
    /// Each one's first instant outside (s), as `f64` bits (NaN while
    /// every such instant's time was NaN).
    first: Vec<AtomicU64>,
}

impl Clone for Ledger {
    fn clone(&self) -> Self {
        Self {
            edges: self.edges.clone(),
            time: copy(&self.time),
            first: copy(&self.first),
        }
    }
}

/// A copy of `a`'s values.
fn copy(a: &[AtomicU64]) -> Vec<AtomicU64> {
    a.iter().map(|t| AtomicU64::new(t.load(Relaxed))).collect()
}

/// The `f64` whose bits `a` holds (each record has one writer per
/// instant, and the pass's join orders it before any reader).
#[inline(always)]
fn read(a: &AtomicU64) -> f64 {
    f64::from_bits(a.load(Relaxed))
}

/// Bytes per record: the edge (4), its time outside (8), its first exit (8).
pub(crate) const RECORD_BYTES: usize = 20;

/// Spans of fresh edges longer than this are searched in parallel blocks
/// by [`Ledger::admit`].
pub(crate) const ADMIT_PARALLEL_SPAN: usize = 1 << 16;

/// Edges per block of [`Ledger::admit`]'s parallel search.
pub(crate) const ADMIT_BLOCK: u32 = 1 << 14;

impl Ledger {
    /// The records of edges `lo..hi`, for a pass that visits those edges
    /// in increasing order.
    #[inline]
    pub(crate) fn records(&self, lo: u32, hi: u32) -> Records<'_> {
        let a = self.edges.partition_point(|&e| e < lo);
        let b = a + self.edges[a..].partition_point(|&e| e < hi);
        Records {
            edges: &self.edges[a..b],
            time: &self.time[a..b],
            first: &self.first[a..b],
            next: 0,
            fresh: Fresh::NONE,
        }
    }

    /// Gives a record to each of the `fresh` edges, those for which
    /// `outside(e)` holds among the edges without a record in its span:
    /// time outside `0 + dt`, first exit `t` (s). O(span) to find them
    /// again, in parallel blocks of [`ADMIT_BLOCK`] edges when the span
    /// holds more than [`ADMIT_PARALLEL_SPAN`] (the same edges, in the same
    /// order), and O(records) to merge them in, at the instants that have
    /// any; nothing at the others. Each array is grown to its exact
    /// length, so the records hold [`RECORD_BYTES`] each.
    pub(crate) fn admit(&mut self, fresh: Fresh, t: f64, dt: f64, outside: impl Fn(usize) -> bool + Sync) {
        if fresh.count == 0 {
            return;
        }
        let edges = &self.edges;
        // The edges of `lo..hi` outside with no record, in order, until
        // `out` holds `limit`.
        let scan = |lo: u32, hi: u32, limit: usize, out: &mut Vec<u32>| {
            let mut have = edges.partition_point(|&e| e < lo);
            for e in lo..hi {
                if out.len() == limit {
                    break;
                }
                while edges.get(have).is_some_and(|&h| h < e) {
                    have += 1;
                }
                if edges.get(have) != Some(&e) && outside(e as usize) {
                    out.push(e);
                }
            }
        };
        let (end, count) = (fresh.last + 1, fresh.count as usize);
        let admitted = if (end - fresh.first) as usize > ADMIT_PARALLEL_SPAN {
            use rayon::prelude::*;
            let blocks: Vec<u32> = (fresh.first..end).step_by(ADMIT_BLOCK as usize).collect();
            let found: Vec<Vec<u32>> = blocks
                .into_par_iter()
                .map(|lo| {
                    let mut out = Vec::new();
                    scan(lo, lo.saturating_add(ADMIT_BLOCK).min(end), usize::MAX, &mut out);
                    out
                })
                .collect();
            found.concat()
        } else {
            let mut out = Vec::with_capacity(count);
            scan(fresh.first, end, count, &mut out);
            out
        };
        debug_assert_eq!(admitted.len(), count);
        // Merge from the back, in place.
        let (old, add) = (self.edges.len(), admitted.len());
        self.edges.reserve_exact(add);
        self.time.reserve_exact(add);
        self.first.reserve_exact(add);
        self.edges.resize(old + add, 0);
        self.time.resize_with(old + add, || AtomicU64::new(0));
        self.first.resize_with(old + add, || AtomicU64::new(0));
        let (mut i, mut j) = (old, add);
        for w in (0..old + add).rev() {
            if j == 0 {
                break;
            }
            if i > 0 && self.edges[i - 1] > admitted[j - 1] {
                i -= 1;
                self.edges[w] = self.edges[i];
                self.time.swap(w, i);
                self.first.swap(w, i);
            } else {
                j -= 1;
                self.edges[w] = admitted[j];
                self.time[w] = AtomicU64::new((0.0 + dt).to_bits());
                self.first[w] = AtomicU64::new(t.to_bits());
            }
        }
    }

    /// The record of edge `e`: its time outside (s) and first exit (s),
    /// `None` if it was never outside.
    pub(crate) fn get(&self, e: usize) -> Option<(f64, f64)> {
        let i = self.edges.binary_search(&u32::try_from(e).ok()?).ok()?;
        Some((read(&self.time[i]), read(&self.first[i])))
    }

    /// Whether any edge has been outside.
    pub(crate) fn any(&self) -> bool {
        !self.edges.is_empty()
    }

    /// How many edges have been outside.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.edges.len()
    }

    /// Bytes held.
    pub(crate) fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.edges.capacity() * size_of::<u32>()
            + (self.time.capacity() + self.first.capacity()) * size_of::<AtomicU64>()
    }
}

/// One pass's view of the records of its edges.
pub(crate) struct Records<'a> {
    edges: &'a [u32],
    time: &'a [AtomicU64],
    first: &'a [AtomicU64],
    /// The first record not yet passed.
    next: usize,
    /// The edges found outside with no record.
    fresh: Fresh,
}

impl Records<'_> {
    /// Edge `e` (above any edge given before) was found outside at time
    /// `t`, `dt` after the previous instant (s): adds `dt` to its time
    /// outside (and takes `t` as its first exit while that is NaN), or
    /// notes it as fresh.
    #[inline(always)]
    pub(crate) fn outside(&mut self, e: u32, t: f64, dt: f64) {
        while self.edges.get(self.next).is_some_and(|&h| h < e) {
            self.next += 1;
        }
        if self.edges.get(self.next) == Some(&e) {
            let c = &self.time[self.next];
            c.store((read(c) + dt).to_bits(), Relaxed);
            let f = &self.first[self.next];
            if read(f).is_nan() {
                f.store(t.to_bits(), Relaxed);
            }
        } else {
            self.fresh.note(e);
        }
    }

    /// The edges found outside with no record.
    pub(crate) fn fresh(&self) -> Fresh {
        self.fresh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `instants` of `(t, dt, outside edges)` over `n` edges through
    /// the ledger, in chunks of `chunk` edges, and through a dense array.
    fn both(n: usize, chunk: usize, instants: &[(f64, f64, Vec<u32>)]) -> (Ledger, Vec<(f64, f64)>) {
        let mut ledger = Ledger::default();
        let mut dense = vec![(0.0, f64::NAN); n];
        for (t, dt, out) in instants {
            let mut fresh = Fresh::NONE;
            for lo in (0..n).step_by(chunk) {
                let hi = (lo + chunk).min(n);
                let mut r = ledger.records(lo as u32, hi as u32);
                for &e in out.iter().filter(|&&e| (lo..hi).contains(&(e as usize))) {
                    r.outside(e, *t, *dt);
                }
                fresh = fresh.join(r.fresh());
            }
            ledger.admit(fresh, *t, *dt, |e| out.contains(&(e as u32)));
            for &e in out {
                let d = &mut dense[e as usize];
                d.0 += dt;
                if d.1.is_nan() {
                    d.1 = *t;
                }
            }
        }
        (ledger, dense)
    }

    /// Fresh edges spread over a span longer than
    /// [`ADMIT_PARALLEL_SPAN`] are found in parallel blocks: the same
    /// records as the dense array, in order.
    #[test]
    fn records_of_fresh_edges_spread_over_a_long_span_match_the_dense_array() {
        let n = 3 * ADMIT_PARALLEL_SPAN + 17;
        let spread = |k: u32, step: u32| (0..k).map(|i| (i * step) % n as u32).collect::<Vec<_>>();
        let mut late = spread(40, 4_999);
        late.sort_unstable();
        let instants = vec![
            (0.0, 0.0, vec![5, (n - 1) as u32]),
            (0.1, 0.1, late.clone()),
            // Fresh edges either side of the first block boundary (the
            // span starts at edge 100; edge 5 has its record).
            (
                0.2,
                0.1,
                vec![5, 100, 99 + ADMIT_BLOCK, 100 + ADMIT_BLOCK, (n - 2) as u32],
            ),
        ];
        assert!(
            (n - 1 - 5) > ADMIT_PARALLEL_SPAN,
            "the first instant's span is searched in parallel"
        );
        let (ledger, dense) = both(n, 4096, &instants);
        for (e, &(time, first)) in dense.iter().enumerate() {
            let got = ledger.get(e);
            if first.is_nan() {
                assert!(got.is_none(), "edge {e}");
            } else {
                let (gt, gf) = got.unwrap_or_else(|| panic!("edge {e} has no record"));
                assert_eq!(
                    (gt.to_bits(), gf.to_bits()),
                    (time.to_bits(), first.to_bits()),
                    "edge {e}"
                );
            }
        }
        let mut expected: Vec<u32> = instants.iter().flat_map(|i| i.2.clone()).collect();
        expected.sort_unstable();
        expected.dedup();
        assert_eq!(ledger.len(), expected.len());
        assert!(ledger.edges.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn records_hold_what_a_dense_array_holds_for_any_chunking() {
        let instants = vec![
            (0.0, 0.0, vec![3]),
            (0.1, 0.1, vec![3, 7, 40]),
            (0.2, 0.1, vec![]),
            (0.35, 0.15, vec![0, 7, 8, 39, 63]),
            (0.4, 0.05, vec![1, 3, 63]),
            // An instant whose time is NaN: edge 9's first exit is the
            // next instant it is outside.
            (f64::NAN, 0.05, vec![3, 9]),
            (0.5, 0.1, vec![9]),
        ];
        for chunk in [1, 3, 8, 64] {
            let (ledger, dense) = both(64, chunk, &instants);
            for (e, &(time, first)) in dense.iter().enumerate() {
                match ledger.get(e) {
                    None => assert!(first.is_nan(), "edge {e} lost its record (chunk {chunk})"),
                    Some((lt, lf)) => {
                        assert_eq!(lt.to_bits(), time.to_bits(), "edge {e} time (chunk {chunk})");
                        assert_eq!(
                            lf.to_bits(),
                            first.to_bits(),
                            "edge {e} first exit (chunk {chunk})"
                        );
                    }
                }
            }
            assert_eq!(ledger.len(), 9, "one record per edge ever outside");
            assert_eq!(ledger.get(9).map(|r| r.1), Some(0.5));
            assert!(ledger.edges.windows(2).all(|w| w[0] < w[1]));
        }
    }

    #[test]
    fn a_ledger_of_edges_that_kept_their_bounds_holds_nothing() {
        let (ledger, _) = both(100, 10, &[(0.0, 0.0, vec![]), (0.1, 0.1, vec![])]);
        assert!(!ledger.any());
        assert_eq!(ledger.bytes(), 0);
        assert_eq!(ledger.get(5), None);
    }
}
