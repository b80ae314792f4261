//! Runs a validated scenario: picks the concrete law, measurement model and
//! timing, so the step loop is monomorphised for each combination.

use cordon_core::dynamics::SingleIntegrator;
use cordon_core::formation::Footprint;
use cordon_core::law::Law;
use cordon_core::sensing::{MeasurementModel, Perfect};
use cordon_core::sim::{run_continuous, Plan, Recorder, Report, SimError, Simulator, System, Timing};
use cordon_core::target::TargetMotion;

use crate::scenario::{LawKind, Scenario};
use cordon_vehicle::world::VehicleReport;

/// Agent-steps up to which a recorded run is timed by a second, unrecorded
/// run (about a second of simulating at most).
const REPLAY_MAX_AGENT_STEPS: f64 = 5e7;

/// Runs `scenario` with its own law, handing recorded instants to `recorder`.
///
/// `wall_seconds` is the time spent simulating only. When the recorder
/// wants instants and the run is small, the run is first done without
/// recording, timed, then again with the recorder (the two give the same
/// bits: nothing in a run depends on its recorder); a recorded step costs
/// clock reads and evaluations that are output, not simulation. Larger runs
/// subtract the time spent inside the recorder instead.
pub fn simulate(
    scenario: &Scenario,
    recorder: &mut (impl Recorder<2> + Send),
) -> Result<Report<2>, SimError> {
    simulate_on(scenario, &scenario.target, recorder)
}

/// [`simulate`], and for a vehicle run ([`Scenario::vehicle`]) its vehicle
/// report as well.
pub fn simulate_full(
    scenario: &Scenario,
    recorder: &mut (impl Recorder<2> + Send),
) -> Result<(Report<2>, Option<VehicleReport>), SimError> {
    simulate_full_with(scenario, recorder, None)
}

/// [`simulate_full`], a vehicle run handing every law instant to `extra`
/// as well (a log; a kinematic run has none to hand).
pub fn simulate_full_with(
    scenario: &Scenario,
    recorder: &mut (impl Recorder<2> + Send),
    extra: Option<&mut (dyn cordon_vehicle::world::VehicleRecorder + Send)>,
) -> Result<(Report<2>, Option<VehicleReport>), SimError> {
    match &scenario.vehicle {
        Some(v) => crate::vehicle::simulate_with(scenario, v, recorder, extra).map(|(r, v)| (r, Some(v))),
        None => simulate(scenario, recorder).map(|r| (r, None)),
    }
}

/// [`simulate`] with the target following `target`, which must be the
/// scenario's motion (a [`cordon_core::target::Tabulated`] one, say); a
/// continuous-time run follows the scenario's own.
pub fn simulate_on<T: TargetMotion<2>>(
    scenario: &Scenario,
    target: &T,
    recorder: &mut (impl Recorder<2> + Send),
) -> Result<Report<2>, SimError> {
    if let Some(v) = &scenario.vehicle {
        return crate::vehicle::simulate(scenario, v, recorder).map(|(r, _)| r);
    }
    let steps = match scenario.timing {
        Timing::Sampled { rate } => scenario.duration * rate,
        Timing::Continuous { .. } => f64::INFINITY,
    };
    if recorder.wants_frames() && steps * scenario.formation.len() as f64 <= REPLAY_MAX_AGENT_STEPS {
        let timed = simulate_once(scenario, target, &mut cordon_core::sim::NoRecorder)?;
        let mut report = simulate_once(scenario, target, recorder)?;
        report.wall_seconds = timed.wall_seconds;
        return Ok(report);
    }
    simulate_once(scenario, target, recorder)
}

/// One run of `scenario` with the target following `target`, handing
/// recorded instants to `recorder`; `wall_seconds` excludes the time spent
/// inside it (no timing replay, unlike [`simulate_on`]).
pub fn simulate_once<T: TargetMotion<2>>(
    scenario: &Scenario,
    target: &T,
    recorder: &mut (impl Recorder<2> + Send),
) -> Result<Report<2>, SimError> {
    let (blf, qlf) = (
        scenario.extended(scenario.blf()),
        scenario.extended(scenario.qlf()),
    );
    // The agents track the target, or the virtual agent tracking it.
    let target = &scenario.tracked(target);
    match (scenario.law, scenario.safe(())) {
        (LawKind::Blf, None) => with_law(scenario, target, &blf, recorder),
        (LawKind::Qlf, None) => with_law(scenario, target, &qlf, recorder),
        (LawKind::Blf, Some(s)) => with_law(scenario, target, &s.with(blf), recorder),
        (LawKind::Qlf, Some(s)) => with_law(scenario, target, &s.with(qlf), recorder),
    }
}

fn with_law<T: TargetMotion<2>, L: Law<2>>(
    scenario: &Scenario,
    target: &T,
    law: &L,
    recorder: &mut (impl Recorder<2> + Send),
) -> Result<Report<2>, SimError> {
    let dynamics = SingleIntegrator {
        max_speed: scenario.control.max_speed,
    };
    match scenario.timing {
        Timing::Sampled { rate } => match &scenario.noise {
            Some(noise) => sampled(scenario, target, law, noise, &dynamics, rate, recorder),
            None => sampled(scenario, target, law, &Perfect, &dynamics, rate, recorder),
        },
        Timing::Continuous { rtol, atol, max_step } => run_continuous(
            &scenario.formation,
            &scenario.tracked(&scenario.target),
            law,
            dynamics,
            &scenario.initial,
            scenario.duration,
            (rtol, atol, max_step),
            scenario.output.every,
            recorder,
        ),
    }
}

fn sampled<T: TargetMotion<2>, L: Law<2>, M: MeasurementModel<2>>(
    scenario: &Scenario,
    target: &T,
    law: &L,
    sensing: &M,
    dynamics: &SingleIntegrator,
    rate: f64,
    recorder: &mut (impl Recorder<2> + Send),
) -> Result<Report<2>, SimError> {
    let sys = System {
        formation: &scenario.formation,
        target,
        law,
        sensing,
        dynamics,
    };
    let mut sim = Simulator::new(sys, &scenario.initial)?;
    sim.set_filter(scenario.filter);
    sim.set_obstacles(&scenario.obstacles);
    if let Some(r) = &scenario.reshape {
        // The agents steer by the bounds of the end of each period.
        sim.set_reshape(r, 1.0 / rate);
    }
    sim.run_sampled(rate, scenario.duration, scenario.output.every, recorder)
}

/// How the run of `scenario` steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stepping {
    /// Bytes the run holds while stepping, by what they grow with:
    /// formation, metrics and simulator state (planned from the
    /// formation's sizes, nothing allocated; the sum is
    /// [`Footprint::total`]), the proximity lists at the first instant
    /// included.
    pub footprint: Footprint,
    /// Of it, the proximity lists as the first instant builds them from
    /// the initial positions (they change as the agents move).
    pub proximity: Footprint,
    /// Whether each edge's term is evaluated once for both ends (exact
    /// measurements, a pairwise law, enough edges).
    pub edge_once: bool,
    /// Whether the agents are split over the cores.
    pub parallel: bool,
    /// Whether the decides read the edges' bounds as a stream
    /// (`cordon_core::sim::Plan::bounds_stream`).
    pub bounds_stream: bool,
    /// Whether the edge-once path keeps its terms tile by tile
    /// (`cordon_core::sim::Plan::terms_in_tiles`).
    pub terms_in_tiles: bool,
    /// Whether noisy decides and the metrics' edge and agent passes are
    /// one pass, tile by tile (`cordon_core::sim::Plan::noisy_tiles`).
    pub noisy_tiles: bool,
}

/// How the run of `scenario` steps (see [`Stepping`]).
pub fn stepping(scenario: &Scenario) -> Stepping {
    fn sim<L: Law<2>, M: MeasurementModel<2>>(sc: &Scenario, law: &L, sensing: &M) -> Plan
where {
        let dynamics = SingleIntegrator {
            max_speed: sc.control.max_speed,
        };
        let sys = System {
            formation: &sc.formation,
            target: &sc.target,
            law,
            sensing,
            dynamics: &dynamics,
        };
        Simulator::plan(
            &sys,
            sc.filter.is_some(),
            sc.obstacles.len(),
            sc.reshape.is_some(),
        )
    }
    // The plan depends on the law's kind (pairwise, or the safe filter's
    // per-agent law), not on BLF against QLF.
    let law = || scenario.extended(scenario.blf());
    let plan = match (scenario.safe(()), &scenario.noise) {
        (None, Some(n)) => sim(scenario, &law(), n),
        (None, None) => sim(scenario, &law(), &Perfect),
        (Some(s), Some(n)) => sim(scenario, &s.with(law()), n),
        (Some(s), None) => sim(scenario, &s.with(law()), &Perfect),
    };
    let sampled = matches!(scenario.timing, Timing::Sampled { .. });
    // The metrics build their own squared bounds unless the simulator
    // hands them each edge's.
    let own_pass = !(sampled && plan.hands_metrics_squares);
    let mut footprint = scenario.formation.footprint()
        + cordon_core::metrics::Metrics::planned_footprint(&scenario.formation, own_pass)
        + plan.footprint;
    if scenario.reshape.is_some() {
        footprint = footprint + cordon_core::metrics::Metrics::planned_moving_bounds(&scenario.formation);
    }
    let proximity =
        cordon_core::metrics::Metrics::proximity_footprint(&scenario.formation, &scenario.initial);
    Stepping {
        footprint: footprint + proximity,
        proximity,
        edge_once: plan.edge_once && sampled,
        bounds_stream: plan.bounds_stream && sampled,
        terms_in_tiles: plan.terms_in_tiles && sampled,
        noisy_tiles: plan.noisy_tiles && sampled,
        parallel: scenario.formation.len() >= cordon_core::sim::PARALLEL_MIN_AGENTS && sampled,
    }
}
