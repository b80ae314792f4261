//! Formation changes on the fly: desired distances and bounds that move at
//! given times.
//!
//! # The move
//!
//! A [`Change`] moves the values of a set of edges, from those they hold
//! when it starts, `b₀ = (r₀, r_lo,0, r_hi,0)`, to new ones `b₁`, over a
//! duration `τ` (s) from its start `t₀` (s):
//!
//! ```text
//! b(t) = b₀ + (b₁ − b₀) s((t − t₀)/τ),    s(x) = 3x² − 2x³ on [0, 1]
//! ```
//!
//! `s` is the smoothstep: `s(0) = 0`, `s(1) = 1`, `s'(0) = s'(1) = 0`, with
//! its peak slope 3/2 at `x = 1/2`. Each value therefore moves at most
//! `1.5 |Δ| / τ` (m/s) and starts and stops without a jump in its speed.
//! The three values move with the same `s`, so `r_lo < r < r_hi` holds at
//! every instant: each difference is a convex combination of its values at
//! the two ends, both positive. Before `t₀` an edge keeps `b₀`, after
//! `t₀ + τ` it keeps `b₁`; `τ = 0` moves the values at once.
//!
//! # Why the state stays inside the bounds while they move
//!
//! A bound that moves *inward* (a lower bound rising, an upper bound
//! falling) must push the distance ahead of it. The BLF's barrier term
//! grows without bound as a distance nears a bound, so near a bound the
//! two agents of the edge close (or open) at up to `2 u_max`, and the
//! distance keeps ahead of a bound that moves more slowly than that.
//! [`Reshape::new`] refuses a change whose peak inward speed
//! `1.5 |Δ| / τ` exceeds the limit it is given (the command line gives
//! `u_max / 2`, which leaves the agents half their speed for tracking the
//! target and reports the duration needed). A bound that moves outward and
//! the desired distance move as fast as the user likes.
//!
//! This is an argument about the continuous-time law with exact
//! measurements; the metrics check it on every run instead of assuming it:
//! each edge's margin is taken at every instant against the bounds in
//! force at that instant ([`crate::metrics::Metrics::track_bounds`]).
//!
//! # Sampled control
//!
//! With a control period `T` the simulator gives every agent the bounds of
//! the end of the period, `b(t_n + T)` (its `lead`). A move is monotone, so
//! over the period `[t_n, t_n + T]` the bounds the agent steers by are the
//! tightest the period holds, and the safe mode's one-period guarantee
//! ([`crate::safe`]) carries over to moving bounds period by period.
//!
//! # Edges that share bounds
//!
//! A formation keeps one bound-table entry per distinct bounds. A change
//! may move some of the edges of an entry and not others, so
//! [`Reshape::new`] splits the table: edges share an entry only when they
//! had the same bounds and take part in the same changes.

use thiserror::Error;

use crate::formation::{BoundsError, EdgeBounds, Formation};

/// One formation change: the edges `edges` move to new values from `start`
/// over `duration`.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    /// Start time `t₀` (s), ≥ 0.
    pub start: f64,
    /// Duration `τ` (s), ≥ 0.
    pub duration: f64,
    /// The edges that move (indices into [`Formation::edges`]); empty for
    /// every edge.
    pub edges: Vec<usize>,
    /// New desired distance (m); `None` for the middle of the new bounds.
    pub desired: Option<f64>,
    /// New lower bound (m); `None` keeps the one in force at `start`.
    pub lower: Option<f64>,
    /// New upper bound (m); `None` keeps the one in force at `start`.
    pub upper: Option<f64>,
}

/// Why a set of changes is invalid. Changes and edges are named by their
/// index in the order given.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum ReshapeError {
    /// A start or duration is negative, NaN or infinite.
    #[error("change {change}: {field} = {value} must be a finite number >= 0 (s)")]
    BadTime {
        /// Change index.
        change: usize,
        /// "start" or "duration".
        field: &'static str,
        /// The offending value (s).
        value: f64,
    },
    /// A change gives neither a bound nor a desired distance.
    #[error("change {change}: gives no desired distance, lower or upper bound")]
    Empty {
        /// Change index.
        change: usize,
    },
    /// A change names an edge that does not exist.
    #[error("change {change}: edge {edge} does not exist (there are {edges} edges)")]
    UnknownEdge {
        /// Change index.
        change: usize,
        /// The bad edge index.
        edge: usize,
        /// How many edges the formation has.
        edges: usize,
    },
    /// Two changes move the same edge at overlapping times.
    #[error(
        "change {change}: edge {edge} is still moving under change {other} (until {until} s) when it starts"
    )]
    Overlap {
        /// The later change.
        change: usize,
        /// The change still moving the edge.
        other: usize,
        /// The edge both move.
        edge: usize,
        /// When the earlier change ends (s).
        until: f64,
    },
    /// The values a change moves an edge to are not valid bounds.
    #[error("change {change}, edge {edge}: {source}")]
    Bounds {
        /// Change index.
        change: usize,
        /// The edge.
        edge: usize,
        /// What is wrong with them.
        source: BoundsError,
    },
    /// A bound moves inward faster than the limit.
    #[error(
        "change {change}, edge {edge}: the {bound} bound moves inward at up to {speed:.4} m/s \
         (1.5 x {delta:.4} m over {duration} s), more than the {limit:.4} m/s allowed; \
         a duration of at least {needed:.4} s keeps it within"
    )]
    TooFast {
        /// Change index.
        change: usize,
        /// The edge.
        edge: usize,
        /// "lower" or "upper".
        bound: &'static str,
        /// How far it moves inward (m).
        delta: f64,
        /// The change's duration (s).
        duration: f64,
        /// Its peak speed, `1.5 delta / duration` (m/s).
        speed: f64,
        /// The limit (m/s).
        limit: f64,
        /// The shortest duration within the limit (s).
        needed: f64,
    },
}

/// One move of one bound-table entry.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    start: f64,
    duration: f64,
    from: EdgeBounds,
    to: EdgeBounds,
}

impl Segment {
    /// The values at `t` (s), for `t ≥ start`.
    #[inline]
    fn at(&self, t: f64) -> EdgeBounds {
        let x = if self.duration > 0.0 {
            ((t - self.start) / self.duration).clamp(0.0, 1.0)
        } else {
            1.0
        };
        if x >= 1.0 {
            return self.to;
        }
        let s = smoothstep(x);
        let mix = |a: f64, b: f64| a + (b - a) * s;
        EdgeBounds {
            desired: mix(self.from.desired, self.to.desired),
            lower: mix(self.from.lower, self.to.lower),
            upper: mix(self.from.upper, self.to.upper),
        }
    }
}

/// `s(x) = 3x² − 2x³` (the smoothstep), for `x` in [0, 1].
#[inline]
pub fn smoothstep(x: f64) -> f64 {
    x * x * (3.0 - 2.0 * x)
}

/// A validated schedule of formation changes over a formation's
/// bound-table entries (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Reshape {
    /// The entries' values before any change (m).
    base: Vec<EdgeBounds>,
    /// Segments of entry `i`: `segments[offsets[i]..offsets[i + 1]]`, in
    /// time order.
    offsets: Vec<usize>,
    segments: Vec<Segment>,
    /// When the last change ends (s).
    end: f64,
    changes: Vec<Change>,
}

impl Reshape {
    /// Validates `changes` against `formation` and splits its bound table
    /// (see the module docs); returns the formation to run and the
    /// schedule. `speed_limit` (m/s) caps the peak inward speed of a bound
    /// (`f64::INFINITY` for none). O(E + changes × their edges).
    pub fn new(
        formation: Formation,
        changes: &[Change],
        speed_limit: f64,
    ) -> Result<(Formation, Self), ReshapeError> {
        let n_edges = formation.edges().len();
        // The changes each edge takes part in, in time order.
        let mut member: Vec<Vec<u32>> = vec![Vec::new(); n_edges];
        let mut order: Vec<usize> = (0..changes.len()).collect();
        for (i, c) in changes.iter().enumerate() {
            for (field, value) in [("start", c.start), ("duration", c.duration)] {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(ReshapeError::BadTime {
                        change: i,
                        field,
                        value,
                    });
                }
            }
            if c.desired.is_none() && c.lower.is_none() && c.upper.is_none() {
                return Err(ReshapeError::Empty { change: i });
            }
            if let Some(&edge) = c.edges.iter().find(|&&e| e >= n_edges) {
                return Err(ReshapeError::UnknownEdge {
                    change: i,
                    edge,
                    edges: n_edges,
                });
            }
        }
        order.sort_by(|&a, &b| changes[a].start.total_cmp(&changes[b].start).then(a.cmp(&b)));
        for &i in &order {
            let c = &changes[i];
            if c.edges.is_empty() {
                member.iter_mut().for_each(|m| m.push(i as u32));
            } else {
                for &e in &c.edges {
                    if member[e].last() != Some(&(i as u32)) {
                        member[e].push(i as u32);
                    }
                }
            }
        }
        // One entry per (old entry, changes taken part in).
        let old = formation.edge_bound_ids();
        let mut groups = std::collections::HashMap::new();
        let mut first_edge: Vec<usize> = Vec::new();
        let group: Vec<u32> = (0..n_edges)
            .map(|e| {
                let next = groups.len() as u32;
                *groups.entry((old[e], member[e].clone())).or_insert_with(|| {
                    first_edge.push(e);
                    next
                })
            })
            .collect();
        let formation = formation.with_bound_groups(&group);
        let base = formation.bound_table().to_vec();
        let mut offsets = vec![0];
        let mut segments = Vec::new();
        let mut end: f64 = 0.0;
        for (g, &edge) in first_edge.iter().enumerate() {
            let mut now = base[g];
            let mut busy: Option<(usize, f64)> = None;
            for &i in &member[edge] {
                let (i, c) = (i as usize, &changes[i as usize]);
                if let Some((other, until)) = busy.filter(|&(_, until)| c.start < until) {
                    return Err(ReshapeError::Overlap {
                        change: i,
                        other,
                        edge,
                        until,
                    });
                }
                let lower = c.lower.unwrap_or(now.lower);
                let upper = c.upper.unwrap_or(now.upper);
                let desired = match (c.desired, c.lower.is_some() || c.upper.is_some()) {
                    (Some(d), _) => d,
                    (None, true) => 0.5 * (lower + upper),
                    (None, false) => now.desired,
                };
                let to = EdgeBounds::new(desired, lower, upper).map_err(|source| ReshapeError::Bounds {
                    change: i,
                    edge,
                    source,
                })?;
                for (bound, delta) in [("lower", to.lower - now.lower), ("upper", now.upper - to.upper)] {
                    if delta <= 0.0 {
                        continue;
                    }
                    let speed = 1.5 * delta / c.duration;
                    // (A relative tolerance: a duration at the limit passes.)
                    if speed > speed_limit * (1.0 + 1e-12) {
                        return Err(ReshapeError::TooFast {
                            change: i,
                            edge,
                            bound,
                            delta,
                            duration: c.duration,
                            speed,
                            limit: speed_limit,
                            needed: 1.5 * delta / speed_limit,
                        });
                    }
                }
                segments.push(Segment {
                    start: c.start,
                    duration: c.duration,
                    from: now,
                    to,
                });
                now = to;
                busy = Some((i, c.start + c.duration));
                end = end.max(c.start + c.duration);
            }
            offsets.push(segments.len());
        }
        Ok((
            formation,
            Self {
                base,
                offsets,
                segments,
                end,
                changes: changes.to_vec(),
            },
        ))
    }

    /// The changes as given.
    pub fn changes(&self) -> &[Change] {
        &self.changes
    }

    /// When the last change ends (s); 0 without changes.
    pub fn end(&self) -> f64 {
        self.end
    }

    /// Number of bound-table entries the schedule covers.
    pub fn len(&self) -> usize {
        self.base.len()
    }

    /// Whether the schedule covers no entries.
    pub fn is_empty(&self) -> bool {
        self.base.is_empty()
    }

    /// Entry `i`'s values at `t` (s).
    #[inline]
    pub fn entry_at(&self, i: usize, t: f64) -> EdgeBounds {
        self.segments[self.offsets[i]..self.offsets[i + 1]]
            .iter()
            .rev()
            .find(|s| s.start <= t)
            .map_or(self.base[i], |s| s.at(t))
    }

    /// Every entry's values at `t` (s) into `out` (one per entry).
    /// O(entries + segments), no allocation.
    pub fn bounds_at(&self, t: f64, out: &mut [EdgeBounds]) {
        for (i, b) in out.iter_mut().enumerate().take(self.base.len()) {
            *b = self.entry_at(i, t);
        }
    }

    /// Whether every value is the same at `t1` as at `t0 <= t1` (s): no
    /// change moves in between, so a table evaluated at `t0` holds.
    #[inline]
    pub fn constant_between(&self, t0: f64, t1: f64) -> bool {
        self.segments
            .iter()
            .all(|s| t1 < s.start || t0 >= s.start + s.duration)
    }

    /// Whether any value moves at `t` (s): some change has started and not
    /// ended.
    pub fn moving(&self, t: f64) -> bool {
        self.segments
            .iter()
            .any(|s| s.start <= t && t < s.start + s.duration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::Edge;

    fn pair_chain(n: usize) -> Formation {
        let b = EdgeBounds::new(1.25, 0.5, 2.0).unwrap();
        let edges = (0..n - 1)
            .map(|a| Edge {
                a,
                b: a + 1,
                bounds: b,
            })
            .collect();
        Formation::new(vec![3.0; n], edges).unwrap()
    }

    fn tighten(start: f64, duration: f64) -> Change {
        Change {
            start,
            duration,
            edges: Vec::new(),
            desired: None,
            lower: Some(0.5),
            upper: Some(1.3),
        }
    }

    #[test]
    fn a_change_starts_at_the_old_values_and_ends_at_the_new_with_the_middle_as_desired() {
        let (f, r) = Reshape::new(pair_chain(3), &[tighten(10.0, 4.0)], f64::INFINITY).unwrap();
        assert_eq!(f.bound_table().len(), 1);
        let old = EdgeBounds::new(1.25, 0.5, 2.0).unwrap();
        assert_eq!(r.entry_at(0, 0.0), old);
        assert_eq!(r.entry_at(0, 10.0), old);
        assert_eq!(r.entry_at(0, 14.0), EdgeBounds::new(0.9, 0.5, 1.3).unwrap());
        assert_eq!(r.entry_at(0, 100.0).desired, 0.9);
        let mid = r.entry_at(0, 12.0);
        assert!(
            (mid.upper - 1.65).abs() < 1e-12,
            "half way at the middle: {mid:?}"
        );
        assert!(r.moving(12.0) && !r.moving(9.9) && !r.moving(14.0));
        assert!(r.constant_between(0.0, 9.9) && r.constant_between(14.0, 50.0));
        assert!(!r.constant_between(9.0, 10.5) && !r.constant_between(13.0, 15.0));
        assert_eq!(r.entry_at(0, 14.0), r.entry_at(0, 50.0));
        assert_eq!(r.end(), 14.0);
    }

    #[test]
    fn bounds_move_monotonically_with_peak_speed_one_and_a_half_delta_over_tau_and_stay_ordered() {
        let (_, r) = Reshape::new(pair_chain(2), &[tighten(0.0, 2.0)], f64::INFINITY).unwrap();
        let h = 1e-4;
        let mut peak: f64 = 0.0;
        let mut prev = r.entry_at(0, 0.0);
        let mut t = h;
        while t <= 2.0 {
            let b = r.entry_at(0, t);
            assert!(
                b.upper <= prev.upper && b.desired <= prev.desired,
                "monotone at {t}"
            );
            assert!(b.lower < b.desired && b.desired < b.upper, "ordered at {t}");
            peak = peak.max((prev.upper - b.upper) / h);
            prev = b;
            t += h;
        }
        let expected = 1.5 * 0.7 / 2.0;
        assert!((peak - expected).abs() < 1e-3, "peak {peak} against {expected}");
        // Zero speed at both ends (C¹ with the constant pieces).
        let start_speed = (r.entry_at(0, 0.0).upper - r.entry_at(0, h).upper) / h;
        let end_speed = (r.entry_at(0, 2.0 - h).upper - r.entry_at(0, 2.0).upper) / h;
        assert!(
            start_speed < 1e-3 && end_speed < 1e-3,
            "{start_speed} {end_speed}"
        );
    }

    #[test]
    fn a_change_of_some_edges_splits_the_shared_bounds_and_leaves_the_others() {
        let mut c = tighten(1.0, 4.0);
        c.edges = vec![1];
        let (f, r) = Reshape::new(pair_chain(4), &[c], f64::INFINITY).unwrap();
        assert_eq!(f.bound_table().len(), 2);
        let ids = f.edge_bound_ids();
        assert_eq!(ids[0], ids[2]);
        assert_ne!(ids[0], ids[1]);
        assert_eq!(r.entry_at(ids[0] as usize, 50.0).upper, 2.0);
        assert_eq!(r.entry_at(ids[1] as usize, 50.0).upper, 1.3);
        // The half-edges read the split table too.
        assert_eq!(f.neighbour_bound_ids(1).collect::<Vec<_>>(), [ids[0], ids[1]]);
    }

    #[test]
    fn changes_in_sequence_start_each_from_where_the_last_ended() {
        let back = Change {
            start: 20.0,
            duration: 5.0,
            edges: Vec::new(),
            desired: Some(1.0),
            lower: None,
            upper: Some(2.0),
        };
        let (_, r) = Reshape::new(pair_chain(2), &[back, tighten(5.0, 5.0)], 1.0).unwrap();
        assert_eq!(r.entry_at(0, 15.0), EdgeBounds::new(0.9, 0.5, 1.3).unwrap());
        assert_eq!(r.entry_at(0, 25.0), EdgeBounds::new(1.0, 0.5, 2.0).unwrap());
    }

    #[test]
    fn overlapping_changes_of_one_edge_are_refused_naming_both() {
        let err = Reshape::new(pair_chain(2), &[tighten(0.0, 5.0), tighten(4.0, 5.0)], 1.0).unwrap_err();
        assert_eq!(
            err,
            ReshapeError::Overlap {
                change: 1,
                other: 0,
                edge: 0,
                until: 5.0
            }
        );
    }

    #[test]
    fn a_bound_moving_inward_faster_than_the_limit_is_refused_with_the_duration_needed() {
        let err = Reshape::new(pair_chain(2), &[tighten(0.0, 1.0)], 0.25).unwrap_err();
        match err {
            ReshapeError::TooFast {
                bound, speed, needed, ..
            } => {
                assert_eq!(bound, "upper");
                assert!((speed - 1.05).abs() < 1e-12);
                assert!((needed - 4.2).abs() < 1e-12);
            }
            e => panic!("{e}"),
        }
        // Widening at once is allowed.
        let widen = Change {
            start: 0.0,
            duration: 0.0,
            edges: Vec::new(),
            desired: None,
            lower: Some(0.4),
            upper: Some(2.5),
        };
        assert!(Reshape::new(pair_chain(2), &[widen], 0.25).is_ok());
    }

    #[test]
    fn invalid_new_bounds_unknown_edges_bad_times_and_empty_changes_are_named() {
        let mut bad = tighten(0.0, 5.0);
        bad.desired = Some(1.5);
        assert!(matches!(
            Reshape::new(pair_chain(2), &[bad], 1.0),
            Err(ReshapeError::Bounds {
                change: 0,
                edge: 0,
                ..
            })
        ));
        let mut unknown = tighten(0.0, 5.0);
        unknown.edges = vec![3];
        assert!(matches!(
            Reshape::new(pair_chain(2), &[unknown], 1.0),
            Err(ReshapeError::UnknownEdge {
                edge: 3,
                edges: 1,
                ..
            })
        ));
        assert!(matches!(
            Reshape::new(pair_chain(2), &[tighten(-1.0, 5.0)], 1.0),
            Err(ReshapeError::BadTime { field: "start", .. })
        ));
        let empty = Change {
            desired: None,
            lower: None,
            upper: None,
            ..tighten(0.0, 1.0)
        };
        assert_eq!(
            Reshape::new(pair_chain(2), &[empty], 1.0).unwrap_err(),
            ReshapeError::Empty { change: 0 }
        );
    }
}
