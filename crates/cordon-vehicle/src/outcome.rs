//! The outcome of a run in the terms of the paper's Tables 1-3.
//!
//! Times are counted from the law's start. With `w_e = upper − lower`:
//!
//! * `within_bounds`: every true edge distance stayed strictly inside its
//!   bounds at every observed instant after the law started;
//! * `settle_time`: the first time after which every edge stays within
//!   `0.05 w_e` of its desired distance (0 without edges);
//! * `standoff_settle_time`: the first time after which every agent stays
//!   within `0.05 R_k` of its standoff radius R_k;
//! * `convergence`: from the later of the two, `fast` up to
//!   [`FAST_WITHIN`] s, `slow` after, `none` if either never settles;
//! * `standoff_oscillation`: the largest peak-to-peak standoff error
//!   `d_k − R_k` of any agent over the last third of the run (m).

use cordon_core::formation::Formation;

/// Convergence up to this time (s) after the law starts is fast.
pub const FAST_WITHIN: f64 = 60.0;

/// How fast a run converged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Convergence {
    /// Both settled within [`FAST_WITHIN`] s.
    Fast,
    /// Both settled, the later after [`FAST_WITHIN`] s.
    Slow,
    /// One never settled.
    None,
}

impl Convergence {
    /// "fast", "slow" or "none".
    pub fn as_str(self) -> &'static str {
        match self {
            Convergence::Fast => "fast",
            Convergence::Slow => "slow",
            Convergence::None => "none",
        }
    }
}

/// The outcome of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// See the module docs.
    pub within_bounds: bool,
    /// See the module docs (s).
    pub settle_time: Option<f64>,
    /// See the module docs (s).
    pub standoff_settle_time: Option<f64>,
    /// See the module docs.
    pub convergence: Convergence,
    /// See the module docs (m).
    pub standoff_oscillation: f64,
}

/// Accumulates an [`Outcome`] instant by instant, O(N + E) each.
#[derive(Clone, Debug)]
pub struct OutcomeTracker {
    duration: f64,
    within: bool,
    settle: Option<f64>,
    standoff: Option<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl OutcomeTracker {
    /// A tracker for a run whose law runs `duration` (s) with `agents` agents.
    pub fn new(duration: f64, agents: usize) -> Self {
        OutcomeTracker {
            duration,
            within: true,
            settle: None,
            standoff: None,
            lo: vec![f64::INFINITY; agents],
            hi: vec![f64::NEG_INFINITY; agents],
        }
    }

    /// One instant `t` (s since the law's start): true edge distances in
    /// edge order and true agent-target distances (m).
    pub fn observe(
        &mut self,
        formation: &Formation,
        t: f64,
        edge_distances: &[f64],
        target_distances: &[f64],
    ) {
        let mut edges_in = true;
        for (e, &d) in formation.edges().iter().zip(edge_distances) {
            let b = &e.bounds;
            if !b.contains(d) {
                self.within = false;
            }
            if (d - b.desired).abs() > 0.05 * (b.upper - b.lower) {
                edges_in = false;
            }
        }
        let mut standoff_in = true;
        let last_third = t >= self.duration * 2.0 / 3.0;
        for (k, (&d, &r)) in target_distances.iter().zip(formation.standoffs()).enumerate() {
            let e = d - r;
            if e.abs() > 0.05 * r {
                standoff_in = false;
            }
            if last_third {
                self.lo[k] = self.lo[k].min(e);
                self.hi[k] = self.hi[k].max(e);
            }
        }
        self.settle = if edges_in { self.settle.or(Some(t)) } else { None };
        self.standoff = if standoff_in {
            self.standoff.or(Some(t))
        } else {
            None
        };
    }

    /// The outcome so far.
    pub fn outcome(&self) -> Outcome {
        let convergence = match (self.settle, self.standoff) {
            (Some(a), Some(b)) if a.max(b) <= FAST_WITHIN => Convergence::Fast,
            (Some(_), Some(_)) => Convergence::Slow,
            _ => Convergence::None,
        };
        let standoff_oscillation = self
            .lo
            .iter()
            .zip(&self.hi)
            .map(|(l, h)| if h >= l { h - l } else { 0.0 })
            .fold(0.0, f64::max);
        Outcome {
            within_bounds: self.within,
            settle_time: self.settle,
            standoff_settle_time: self.standoff,
            convergence,
            standoff_oscillation,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cordon_core::formation::{Edge, EdgeBounds};

    fn pair() -> Formation {
        let e = Edge {
            a: 0,
            b: 1,
            bounds: EdgeBounds::new(0.85, 0.5, 1.2).unwrap(),
        };
        Formation::new(vec![2.0, 2.0], vec![e]).unwrap()
    }

    #[test]
    fn settling_is_the_start_of_the_last_stay_inside_the_bands() {
        let f = pair();
        let mut o = OutcomeTracker::new(90.0, 2);
        // Band half-width 0.05 · 0.7 = 0.035 m about 0.85; standoff band 0.1 m.
        for (t, d, s) in [
            (0.0, 1.0, 3.0),
            (10.0, 0.86, 2.05),
            (20.0, 0.95, 2.0),
            (30.0, 0.86, 2.0),
            (70.0, 0.85, 2.01),
        ] {
            o.observe(&f, t, &[d], &[s, s]);
        }
        let out = o.outcome();
        assert_eq!(out.settle_time, Some(30.0));
        assert_eq!(out.standoff_settle_time, Some(10.0));
        assert_eq!(out.convergence, Convergence::Fast);
        assert!(out.within_bounds);
        // Last third: t ≥ 60, one instant: no oscillation.
        assert_eq!(out.standoff_oscillation, 0.0);
    }

    #[test]
    fn a_bound_crossed_once_and_never_settling_is_reported() {
        let f = pair();
        let mut o = OutcomeTracker::new(90.0, 2);
        o.observe(&f, 0.0, &[1.0], &[2.0, 2.0]);
        o.observe(&f, 65.0, &[1.25], &[2.3, 2.0]);
        o.observe(&f, 80.0, &[1.1], &[1.8, 2.0]);
        let out = o.outcome();
        assert!(!out.within_bounds);
        assert_eq!(out.settle_time, None);
        assert_eq!(out.convergence, Convergence::None);
        assert!((out.standoff_oscillation - 0.5).abs() < 1e-12);
    }
}
