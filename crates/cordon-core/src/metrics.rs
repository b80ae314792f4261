//! Metrics computed while a run goes: they see each evaluated instant and
//! never feed back into the loop.

use crate::formation::Formation;
use crate::geometry::{orientation_sign, signed_area2, Vector};

/// One evaluated instant of a run, as metrics and recorders see it.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a, const D: usize> {
    /// Time (s).
    pub t: f64,
    /// True agent positions (m).
    pub positions: &'a [Vector<D>],
    /// Saturated commands in force from `t` on (m/s); at the last instant,
    /// the command the law gives there (not applied).
    pub commands: &'a [Vector<D>],
    /// True target position (m).
    pub target_position: Vector<D>,
    /// True target velocity (m/s).
    pub target_velocity: Vector<D>,
    /// True distance of every edge, in edge order (m).
    pub edge_distances: &'a [f64],
    /// True distance of every agent to the target (m).
    pub target_distances: &'a [f64],
    /// W of the law that runs, from true states; `None` if undefined.
    pub lyapunov: Option<f64>,
    /// Whether `commands` are applied after this instant (false at the end).
    pub applied: bool,
}

/// Per-edge results.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeStats {
    /// Smallest true distance seen (m).
    pub min: f64,
    /// Largest true distance seen (m).
    pub max: f64,
    /// True distance at the end (m).
    pub final_distance: f64,
    /// Time spent with the distance at or beyond a bound (s): each evaluated
    /// instant found outside contributes the interval since the previous one.
    pub time_outside: f64,
    /// First time the edge was found at or beyond a bound (s).
    pub first_violation: Option<f64>,
    /// Smallest signed margin to the nearer bound (m); negative when violated.
    pub min_margin: f64,
}

impl EdgeStats {
    /// `min <= lower` or `max >= upper`.
    pub fn violated(&self) -> bool {
        self.first_violation.is_some()
    }
}

/// Per-agent results.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentStats {
    /// Largest applied command norm (m/s).
    pub max_command_norm: f64,
    /// Final distance to the target minus the standoff R_k (m).
    pub final_standoff_error: f64,
    /// Final position (m).
    pub final_position: [f64; 3],
}

/// Accumulates the run's metrics.
#[derive(Clone, Debug)]
pub struct Metrics {
    edges: Vec<EdgeStats>,
    agents: Vec<AgentStats>,
    triangle_sign: Vec<i8>,
    order_changed_at: Option<f64>,
    lyapunov_initial: Option<f64>,
    lyapunov_final: Option<f64>,
    lyapunov_max_increase: f64,
    last_lyapunov: Option<f64>,
    last_t: Option<f64>,
    instants: usize,
}

impl Metrics {
    /// Empty metrics for `formation`.
    pub fn new(formation: &Formation) -> Self {
        Self {
            edges: vec![
                EdgeStats {
                    min: f64::INFINITY,
                    max: f64::NEG_INFINITY,
                    final_distance: f64::NAN,
                    time_outside: 0.0,
                    first_violation: None,
                    min_margin: f64::INFINITY,
                };
                formation.edges().len()
            ],
            agents: vec![
                AgentStats {
                    max_command_norm: 0.0,
                    final_standoff_error: f64::NAN,
                    final_position: [f64::NAN; 3],
                };
                formation.len()
            ],
            triangle_sign: Vec::with_capacity(formation.triangles().len()),
            order_changed_at: None,
            lyapunov_initial: None,
            lyapunov_final: None,
            lyapunov_max_increase: 0.0,
            last_lyapunov: None,
            last_t: None,
            instants: 0,
        }
    }

    /// Takes one evaluated instant into account. O(N + E + triangles).
    pub fn observe<const D: usize>(&mut self, formation: &Formation, frame: &Frame<'_, D>) {
        let dt = self.last_t.map_or(0.0, |t0| frame.t - t0);
        for ((s, e), &d) in self
            .edges
            .iter_mut()
            .zip(formation.edges())
            .zip(frame.edge_distances)
        {
            s.min = s.min.min(d);
            s.max = s.max.max(d);
            s.final_distance = d;
            let m = e.bounds.margin_at(d);
            s.min_margin = s.min_margin.min(m);
            if m <= 0.0 {
                s.time_outside += dt;
                s.first_violation.get_or_insert(frame.t);
            }
        }
        let tri = formation.triangles();
        if self.instants == 0 {
            self.triangle_sign.extend(tri.iter().map(|&[i, j, k]| {
                orientation_sign(signed_area2(
                    &frame.positions[i as usize],
                    &frame.positions[j as usize],
                    &frame.positions[k as usize],
                ))
            }));
        } else if self.order_changed_at.is_none() {
            for (&[i, j, k], &s0) in tri.iter().zip(&self.triangle_sign) {
                let s = orientation_sign(signed_area2(
                    &frame.positions[i as usize],
                    &frame.positions[j as usize],
                    &frame.positions[k as usize],
                ));
                if s != s0 {
                    self.order_changed_at = Some(frame.t);
                    break;
                }
            }
        }
        for (k, a) in self.agents.iter_mut().enumerate() {
            if frame.applied {
                a.max_command_norm = a.max_command_norm.max(frame.commands[k].norm());
            }
            a.final_standoff_error = frame.target_distances[k] - formation.standoffs()[k];
            for (i, p) in a.final_position.iter_mut().enumerate().take(D.min(3)) {
                *p = frame.positions[k][i];
            }
        }
        if self.instants == 0 {
            self.lyapunov_initial = frame.lyapunov;
        }
        if let (Some(prev), Some(w)) = (self.last_lyapunov, frame.lyapunov) {
            self.lyapunov_max_increase = self.lyapunov_max_increase.max(w - prev);
        }
        self.last_lyapunov = frame.lyapunov;
        self.lyapunov_final = frame.lyapunov;
        self.last_t = Some(frame.t);
        self.instants += 1;
    }

    /// Per-edge results, in edge order.
    pub fn edges(&self) -> &[EdgeStats] {
        &self.edges
    }

    /// Per-agent results, in agent order.
    pub fn agents(&self) -> &[AgentStats] {
        &self.agents
    }

    /// Whether any edge reached or crossed a bound.
    pub fn bounds_violated(&self) -> bool {
        self.edges.iter().any(EdgeStats::violated)
    }

    /// Whether every triangle kept its orientation (true without triangles).
    pub fn cyclic_order_preserved(&self) -> bool {
        self.order_changed_at.is_none()
    }

    /// First instant a triangle's orientation differed from the initial one (s).
    pub fn order_changed_at(&self) -> Option<f64> {
        self.order_changed_at
    }

    /// Largest applied command norm over all agents (m/s).
    pub fn max_command_norm(&self) -> f64 {
        self.agents.iter().map(|a| a.max_command_norm).fold(0.0, f64::max)
    }

    /// Smallest signed margin to a bound over all edges (m); `None` without edges.
    pub fn min_margin(&self) -> Option<f64> {
        self.edges.iter().map(|e| e.min_margin).reduce(f64::min)
    }

    /// Largest |final standoff error| over all agents (m).
    pub fn max_final_standoff_error(&self) -> f64 {
        self.agents
            .iter()
            .map(|a| a.final_standoff_error.abs())
            .fold(0.0, f64::max)
    }

    /// W at the first instant.
    pub fn lyapunov_initial(&self) -> Option<f64> {
        self.lyapunov_initial
    }

    /// W at the last instant.
    pub fn lyapunov_final(&self) -> Option<f64> {
        self.lyapunov_final
    }

    /// Largest increase of W between consecutive instants where both were
    /// defined (0 if W never increased).
    pub fn lyapunov_max_increase(&self) -> f64 {
        self.lyapunov_max_increase
    }

    /// Number of instants observed.
    pub fn instants(&self) -> usize {
        self.instants
    }
}
