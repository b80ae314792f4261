//! Plots in the style of the paper's figures, drawn with plotters and
//! written as PNG and SVG (and an animated GIF). The font is embedded
//! (DejaVu Sans), so nothing needs to be installed.
//!
//! * distances: inter-agent distances with their bounds dashed in the same
//!   colour (Figs. 3a/b, 5a/b), and agent-target distances with the standoff
//!   radii dashed; for larger formations, the spread across edges of the
//!   margin to the nearer bound and across agents of the standoff error
//!   (smallest, median, largest);
//! * trajectories: agent and target paths, initial formation dashed, final
//!   formation solid, the standoff circle about the initial (dashed) and the
//!   final (solid) target position (Figs. 3c/d, 5c/d);
//! * controls: command components and magnitudes against u_max (Figs. 4,
//!   6); for larger formations, the spread of |u| across agents and the
//!   fraction at the speed limit;
//! * lyapunov: W(t) on a logarithmic axis (Theorem 1: non-increasing).
//!
//! Side-by-side panels (a comparison) share their axis ranges, and the
//! instant the cyclic order changed is marked. Sizes and fonts are chosen
//! so that a panel scaled to a column's width (8.5 cm for 860 to 900
//! pixels) keeps its tick labels near 6 pt, axis labels near 6.5 pt and
//! titles near 7.5 pt.

use std::io::Write as _;
use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::series::DashedLineSeries;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;
use rayon::prelude::*;

use cordon_core::Vec2;

use crate::output::{PlotTrace, TracePoint, PLOT_AGENTS, PLOT_EDGES};
use crate::scenario::Scenario;

pub(crate) const FONT: &str = "sans-serif";
/// Font sizes (pixels) of captions, tick labels, axis descriptions, legends.
const CAPTION: u32 = 28;
const TICKS: u32 = 23;
const DESC: u32 = 25;
const LEGEND: u32 = 20;
static FONT_ONCE: Once = Once::new();

pub(crate) fn register_font() {
    FONT_ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // The font is compiled in and known to parse; a failure here would
        // only lose text, never crash.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, bytes);
    });
}

pub(crate) fn perr<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plotting failed: {e}")
}

/// Ten distinguishable colours (matplotlib's tab10).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const TARGET: RGBColor = RGBColor(200, 0, 160);
const ORDER: RGBColor = RGBColor(120, 40, 200);
// Data series are drawn one pixel wide: plotters renders thicker lines as
// polygons that spike on steep, noisy segments.

pub(crate) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Characters of a scenario name that plot titles show at most.
pub const TITLE_CHARS: usize = 60;

/// `name` as a plot title shows it: at most [`TITLE_CHARS`] characters,
/// cut with an ellipsis (a long name would cost its length in glyph
/// lookups for every caption drawn).
pub fn short_name(name: &str) -> String {
    match name.char_indices().nth(TITLE_CHARS) {
        Some((i, _)) => format!("{}…", &name[..i]),
        None => name.to_string(),
    }
}

/// The panel title of a run of scenario `name` under `law`.
pub fn run_title(name: &str, law: &str) -> String {
    format!("{} ({})", short_name(name), law.to_uppercase())
}

/// One run to draw.
pub struct Run<'a> {
    /// Panel title.
    pub title: String,
    /// The scenario.
    pub scenario: &'a Scenario,
    /// Its trace.
    pub trace: &'a PlotTrace,
    /// When the cyclic order first changed (s), if it did.
    pub order_changed_at: Option<f64>,
}

/// Formations with more edges than this draw the spread across edges
/// instead of one line per edge.
pub const LINES_MAX_EDGES: usize = 8;
/// Formations with more agents than this draw spreads across agents.
pub const LINES_MAX_AGENTS: usize = 12;

fn range(values: impl Iterator<Item = f64>, pad_frac: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1e-9 * (1.0 + hi.abs())).max(1e-6);
    (lo - pad_frac * span, hi + pad_frac * span)
}

fn time_range(runs: &[Run<'_>]) -> (f64, f64) {
    let t1 = runs
        .iter()
        .filter_map(|r| r.trace.points.last().map(|p| p.t))
        .fold(0.0, f64::max);
    (0.0, if t1 > 0.0 { t1 } else { 1.0 })
}

type Area<DB> = DrawingArea<DB, Shift>;
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn draw_labels<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT, LEGEND))
        .draw()
        .map_err(perr)
}

/// A chart against time with the common style: caption, t axis in s, `y_desc`.
fn time_chart<'a, DB: DrawingBackend>(
    area: &'a Area<DB>,
    caption: String,
    t: (f64, f64),
    y: (f64, f64),
    y_desc: &str,
) -> Result<Chart<'a, DB>> {
    styled_chart(area, caption, t, y, ("t (s)", y_desc), &|x: &f64| tick(*x))
}

/// A chart with the common style (caption, margins, fonts, light grid),
/// axis descriptions `x_desc`, `y_desc` and x tick labels from `x_label`.
fn styled_chart<'a, DB: DrawingBackend>(
    area: &'a Area<DB>,
    caption: String,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (x_desc, y_desc): (&str, &str),
    x_label: &dyn Fn(&f64) -> String,
) -> Result<Chart<'a, DB>> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION))
        .margin(12)
        .margin_right(30)
        .x_label_area_size(62)
        .y_label_area_size(y_label_width(y0, y1))
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(x_label)
        .y_label_formatter(&|y: &f64| tick(*y))
        .label_style((FONT, TICKS))
        .axis_desc_style((FONT, DESC))
        .light_line_style(BLACK.mix(0.06))
        .draw()
        .map_err(perr)?;
    Ok(chart)
}

/// Room for the y tick labels of a range (about six labels at round
/// values) and the axis description, in pixels.
fn y_label_width(y0: f64, y1: f64) -> u32 {
    let step = ((y1 - y0).abs() / 6.0).max(1e-12);
    let decimals = (-step.log10()).ceil().clamp(0.0, 6.0) as u32;
    let int_digits = y0.abs().max(y1.abs()).max(1.0).log10().floor() as u32 + 1;
    let chars = int_digits + if decimals > 0 { decimals + 1 } else { 0 } + u32::from(y0 < 0.0);
    44 + chars.min(12) * (TICKS * 6 / 10)
}

/// A line through `points` with a marker at each, and a legend entry.
fn marked_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    label: &str,
) -> Result<()> {
    chart
        .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
        .map_err(perr)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(2)));
    chart
        .draw_series(points.into_iter().map(|p| Circle::new(p, 4, colour.filled())))
        .map_err(perr)?;
    Ok(())
}

/// A data series one pixel wide (plotters renders thicker lines as polygons
/// that spike on steep, noisy segments), with a legend entry if labelled.
fn data_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    points: impl IntoIterator<Item = (f64, f64)>,
    colour: RGBAColor,
    label: Option<String>,
) -> Result<()> {
    let series = chart
        .draw_series(LineSeries::new(points, colour.stroke_width(1)))
        .map_err(perr)?;
    if let Some(label) = label {
        series
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(2)));
    }
    Ok(())
}

/// A labelled dashed horizontal line at `y` from `x0` to `x1`: a bound, a
/// speed limit, a zero margin.
fn reference_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    (x0, x1): (f64, f64),
    y: f64,
    colour: RGBColor,
    width: u32,
    label: impl Into<String>,
) -> Result<()> {
    chart
        .draw_series(DashedLineSeries::new(
            vec![(x0, y), (x1, y)],
            10,
            6,
            colour.stroke_width(width),
        ))
        .map_err(perr)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(width)));
    Ok(())
}

/// The smallest-to-largest band of a spread over time, shaded, with its
/// median as a line and the extremes as thin lines, and legend entries.
fn spread_band<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    points: &[TracePoint],
    get: impl Fn(&TracePoint) -> [f64; 3],
    colour: RGBColor,
    what: &str,
) -> Result<()> {
    let s: Vec<(f64, [f64; 3])> = points
        .iter()
        .map(|p| (p.t, get(p)))
        .filter(|(_, v)| v.iter().all(|x| x.is_finite()))
        .collect();
    let mut poly: Vec<(f64, f64)> = s.iter().map(|(t, v)| (*t, v[2])).collect();
    poly.extend(s.iter().rev().map(|(t, v)| (*t, v[0])));
    chart
        .draw_series(std::iter::once(Polygon::new(poly, colour.mix(0.22).filled())))
        .map_err(perr)?
        .label(format!("{what}: smallest to largest"))
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 22, y + 6)], colour.mix(0.3).filled()));
    for i in [0, 2] {
        data_line(chart, s.iter().map(|(t, v)| (*t, v[i])), colour.mix(0.6), None)?;
    }
    chart
        .draw_series(LineSeries::new(
            s.iter().map(|(t, v)| (*t, v[1])),
            colour.stroke_width(2),
        ))
        .map_err(perr)?
        .label(format!("{what}: median"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(2)));
    Ok(())
}

/// A dashed vertical line at the instant the cyclic order changed, with a
/// legend entry.
fn order_mark<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    run: &Run<'_>,
    (y0, y1): (f64, f64),
) -> Result<()> {
    if let Some(t) = run.order_changed_at {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t, y0), (t, y1)],
                8,
                5,
                ORDER.stroke_width(2),
            ))
            .map_err(perr)?
            .label(format!("cyclic order changed, t = {} s", tick(t)))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], ORDER.stroke_width(2)));
    }
    Ok(())
}

fn many_edges(sc: &Scenario) -> bool {
    sc.formation.edges().len() > LINES_MAX_EDGES
}

/// Whether a formation is too large for per-agent lines and legends.
fn crowded(sc: &Scenario) -> bool {
    sc.formation.len() > LINES_MAX_AGENTS
}

/// Draws the distances panels of run `i` of `runs` into `area`.
pub fn draw_distances<DB: DrawingBackend>(area: &Area<DB>, i: usize, runs: &[Run<'_>]) -> Result<()> {
    register_font();
    let run = &runs[i];
    let sc = run.scenario;
    let tr = run.trace;
    let (top, bottom) = area.split_vertically((area.dim_in_pixel().1 as f64 * 0.55) as u32);
    let (t0, t1) = time_range(runs);
    let ne = sc.formation.edges().len();

    if many_edges(sc) {
        // Too many edges to tell apart: the spread of the margin to the
        // nearer bound across all of them, against the bound itself.
        let y = range(
            runs.iter()
                .flat_map(|r| r.trace.points.iter().flat_map(|p| [p.margin[0], p.margin[2]]))
                .chain([0.0]),
            0.08,
        );
        let mut chart = time_chart(
            &top,
            format!("{}: margin to the nearer bound, {ne} edges", run.title),
            (t0, t1),
            y,
            "min(d − lower, upper − d) (m)",
        )?;
        spread_band(
            &mut chart,
            &tr.points,
            |p| p.margin,
            colour(0),
            "margin over edges",
        )?;
        reference_line(&mut chart, (t0, t1), 0.0, RED, 1, "a bound (margin 0)")?;
        order_mark(&mut chart, run, y)?;
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        return draw_target_distances(&bottom, run, runs, (t0, t1));
    }

    // Inter-agent distances with bounds (moving with formation changes).
    let edges = sc.formation.edges();
    let y = range(
        runs.iter().flat_map(|r| {
            let n = r.scenario.formation.edges().len().min(PLOT_EDGES);
            r.trace
                .points
                .iter()
                .flat_map(|p| p.edge_distances.iter().copied())
                .chain((0..n).flat_map(|i| {
                    bound_path(r.scenario, i, (t0, t1))
                        .into_iter()
                        .flat_map(|[(_, lo), (_, hi)]| [lo, hi])
                }))
        }),
        0.05,
    );
    let mut chart = time_chart(
        &top,
        format!("{}: inter-agent distances", run.title),
        (t0, t1),
        y,
        "distance (m)",
    )?;
    for (i, e) in edges.iter().enumerate() {
        let c = colour(i);
        let [a, b] = sc.edge_ids(&e);
        if tr
            .points
            .iter()
            .any(|p| p.measured_edges.get(i).is_some_and(|d| d.is_finite()))
        {
            // What the first agent estimates, drawn over the true distance.
            data_line(
                &mut chart,
                tr.points.iter().filter_map(|p| {
                    p.measured_edges
                        .get(i)
                        .filter(|d| d.is_finite())
                        .map(|&d| (p.t, d))
                }),
                c.mix(0.45),
                Some(format!("{a}'s estimate of d {a}-{b}")),
            )?;
        }
        data_line(
            &mut chart,
            tr.points.iter().map(|p| (p.t, p.edge_distances[i])),
            c.to_rgba(),
            Some(format!("d {a}-{b}")),
        )?;
        let path = bound_path(sc, i, (t0, t1));
        for side in 0..2 {
            chart
                .draw_series(DashedLineSeries::new(
                    path.iter().map(|p| p[side]),
                    10,
                    6,
                    c.stroke_width(1),
                ))
                .map_err(perr)?;
        }
    }
    chart
        .draw_series(std::iter::once(PathElement::new(vec![], BLACK)))
        .map_err(perr)?
        .label("dashed: lower/upper bounds")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK.stroke_width(1)));
    order_mark(&mut chart, run, y)?;
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    draw_target_distances(&bottom, run, runs, (t0, t1))
}

/// Edge `i`'s bounds in force at `t` (s).
fn bounds_at(sc: &Scenario, i: usize, t: f64) -> cordon_core::formation::EdgeBounds {
    match &sc.reshape {
        Some(r) => r.entry_at(sc.formation.edge_bound_ids()[i] as usize, t),
        None => sc.formation.edge(i).bounds,
    }
}

/// Edge `i`'s lower and upper bounds over `(t0, t1)` (s, m): the two ends
/// of a fixed bound, or 400 points along a formation change.
fn bound_path(sc: &Scenario, i: usize, (t0, t1): (f64, f64)) -> Vec<[(f64, f64); 2]> {
    let at = |t: f64| {
        let b = bounds_at(sc, i, t);
        [(t, b.lower), (t, b.upper)]
    };
    match &sc.reshape {
        Some(_) => (0..=400).map(|k| at(t0 + (t1 - t0) * k as f64 / 400.0)).collect(),
        None => vec![at(t0), at(t1)],
    }
}

fn draw_target_distances<DB: DrawingBackend>(
    bottom: &Area<DB>,
    run: &Run<'_>,
    runs: &[Run<'_>],
    (t0, t1): (f64, f64),
) -> Result<()> {
    let sc = run.scenario;
    let tr = run.trace;
    if crowded(sc) {
        let y = range(
            runs.iter()
                .flat_map(|r| {
                    r.trace
                        .points
                        .iter()
                        .flat_map(|p| [p.standoff_error[0], p.standoff_error[2]])
                })
                .chain([0.0]),
            0.08,
        );
        let mut chart = time_chart(
            bottom,
            format!("{}: standoff error, {} agents", run.title, sc.formation.len()),
            (t0, t1),
            y,
            "d_kT − R_k (m)",
        )?;
        spread_band(
            &mut chart,
            &tr.points,
            |p| p.standoff_error,
            colour(1),
            "over agents",
        )?;
        reference_line(&mut chart, (t0, t1), 0.0, BLACK, 1, "on the standoff circle")?;
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        return Ok(());
    }
    // Agent-target distances with standoff radii.
    let na = sc.formation.len().min(PLOT_AGENTS);
    let y = range(
        runs.iter().flat_map(|r| {
            let st = r.scenario.formation.standoffs();
            let na = st.len().min(PLOT_AGENTS);
            r.trace
                .points
                .iter()
                .flat_map(|p| p.target_distances.iter().copied())
                .chain(st[..na].iter().copied())
                // Show the target itself (0) unless the radii dwarf the motion.
                .chain((st[..na].iter().copied().fold(0.0, f64::max) < 50.0).then_some(0.0))
        }),
        0.05,
    );
    // With a virtual agent, the distances are to it: what the agents track.
    let (what, tag) = match sc.virtual_agent {
        Some(_) => ("virtual agent", "Av"),
        None => ("target", "T"),
    };
    let mut chart = time_chart(
        bottom,
        format!("{}: agent-{what} distances", run.title),
        (t0, t1),
        y,
        &format!("distance to {what} (m)"),
    )?;
    for k in 0..na {
        let c = colour(k);
        data_line(
            &mut chart,
            tr.points.iter().map(|p| (p.t, p.target_distances[k])),
            c.to_rgba(),
            Some(format!("d {}-{tag}", sc.agent_ids[k])),
        )?;
        let r = sc.formation.standoffs()[k];
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t0, r), (t1, r)],
                10,
                6,
                c.stroke_width(1),
            ))
            .map_err(perr)?;
    }
    chart
        .draw_series(std::iter::once(PathElement::new(vec![], BLACK)))
        .map_err(perr)?
        .label("dashed: standoff radii")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK.stroke_width(1)));
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

/// Equal-aspect ranges covering `pts` for an area of `w` x `h` pixels.
fn equal_aspect(pts: impl Iterator<Item = Vec2>, w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in pts.filter(|p| p[0].is_finite() && p[1].is_finite()) {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if !x0.is_finite() {
        return ((-1.0, 1.0), (-1.0, 1.0));
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1e-3);
    let (mut x0, mut x1, mut y0, mut y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let (sx, sy) = ((x1 - x0) / w, (y1 - y0) / h);
    if sx > sy {
        let grow = (sx * h - (y1 - y0)) / 2.0;
        y0 -= grow;
        y1 += grow;
    } else {
        let grow = (sy * w - (x1 - x0)) / 2.0;
        x0 -= grow;
        x1 += grow;
    }
    ((x0, x1), (y0, y1))
}

fn circle_points(c: Vec2, r: f64) -> Vec<(f64, f64)> {
    (0..=120)
        .map(|i| {
            let th = std::f64::consts::TAU * i as f64 / 120.0;
            (c[0] + r * th.cos(), c[1] + r * th.sin())
        })
        .collect()
}

/// Every point a run's trajectory plot shows: paths, initial and final
/// formations, standoff circles about the target's first and last position.
fn trajectory_points<'a>(run: &'a Run<'_>) -> impl Iterator<Item = Vec2> + 'a {
    let tr = run.trace;
    let r_max = run
        .scenario
        .formation
        .standoffs()
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let start_target = tr.points.first().map_or(Vec2::zeros(), |p| p.target);
    tr.points
        .iter()
        .flat_map(|p| p.positions.iter().copied().chain(std::iter::once(p.target)))
        .chain(tr.initial.iter().copied())
        .chain(tr.last.iter().copied())
        .chain(
            circle_points(start_target, r_max)
                .into_iter()
                .chain(circle_points(tr.last_target, r_max))
                .map(|(x, y)| Vec2::new(x, y)),
        )
}

/// Positions at one instant: every agent when the trace has them.
struct Snapshot<'a> {
    positions: &'a [Vec2],
    target: Vec2,
}

fn formation_lines(sc: &Scenario, pos: &[Vec2]) -> Vec<[(f64, f64); 2]> {
    sc.formation
        .edges()
        .iter()
        .filter(|e| e.a < pos.len() && e.b < pos.len())
        .take(20_000)
        .map(|e| [(pos[e.a][0], pos[e.a][1]), (pos[e.b][0], pos[e.b][1])])
        .collect()
}

/// Draws the trajectory plot of run `i` of `runs` into `area` (side-by-side
/// panels share their extent).
pub fn draw_trajectories<DB: DrawingBackend>(area: &Area<DB>, i: usize, runs: &[Run<'_>]) -> Result<()> {
    register_font();
    let run = &runs[i];
    let sc = run.scenario;
    let tr = run.trace;
    let na = sc.formation.len().min(PLOT_AGENTS);
    let r_max = sc.formation.standoffs().iter().copied().fold(0.0, f64::max);
    let start_target = tr.points.first().map_or(Vec2::zeros(), |p| p.target);
    let (w, h) = area.dim_in_pixel();
    let ((x0, x1), (y0, y1)) = equal_aspect(
        runs.iter().flat_map(trajectory_points),
        (w as f64 - 130.0).max(10.0),
        (h as f64 - 130.0).max(10.0),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: trajectories", run.title), (FONT, CAPTION))
        .margin(14)
        .margin_right(30)
        .x_label_area_size(62)
        .y_label_area_size(y_label_width(y0, y1))
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|x: &f64| tick(*x))
        .y_label_formatter(&|y: &f64| tick(*y))
        .label_style((FONT, TICKS))
        .axis_desc_style((FONT, DESC))
        .light_line_style(BLACK.mix(0.06))
        .draw()
        .map_err(perr)?;
    // Target path and standoff circles.
    chart
        .draw_series(DashedLineSeries::new(
            tr.points.iter().map(|p| (p.target[0], p.target[1])),
            8,
            5,
            TARGET.stroke_width(1),
        ))
        .map_err(perr)?
        .label(if sc.virtual_agent.is_some() {
            "virtual agent path (what the agents track)"
        } else {
            "target T path"
        })
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], TARGET.stroke_width(1)));
    for (i, (o, &r)) in sc.obstacles.iter().zip(&sc.obstacle_radii).enumerate() {
        let disc = chart
            .draw_series(std::iter::once(Polygon::new(
                circle_points(o.center, r),
                BLACK.mix(0.35).filled(),
            )))
            .map_err(perr)?;
        if i == 0 {
            disc.label("obstacle (keep-out dashed)")
                .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 22, y + 5)], BLACK.mix(0.35).filled()));
        }
        chart
            .draw_series(DashedLineSeries::new(
                circle_points(o.center, o.obstacle.keep_out),
                5,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(perr)?;
    }
    if sc.virtual_agent.is_some() {
        // The target itself, which the virtual agent tracks.
        chart
            .draw_series(LineSeries::new(
                tr.points.iter().map(|p| {
                    let x = cordon_core::target::TargetMotion::position(&sc.target, p.t);
                    (x[0], x[1])
                }),
                BLACK.mix(0.7).stroke_width(1),
            ))
            .map_err(perr)?
            .label("target T path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], BLACK.mix(0.7).stroke_width(1)));
    }
    chart
        .draw_series(DashedLineSeries::new(
            circle_points(start_target, r_max),
            6,
            5,
            TARGET.stroke_width(1),
        ))
        .map_err(perr)?;
    chart
        .draw_series(LineSeries::new(
            circle_points(tr.last_target, r_max),
            TARGET.stroke_width(1),
        ))
        .map_err(perr)?
        .label(format!("standoff R = {} m (start dashed)", tick(r_max)))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], TARGET.stroke_width(1)));
    // Agent paths.
    for k in 0..na {
        let c = colour(k);
        let series = chart
            .draw_series(LineSeries::new(
                tr.points.iter().map(|p| (p.positions[k][0], p.positions[k][1])),
                c.mix(0.85).stroke_width(1),
            ))
            .map_err(perr)?;
        if !crowded(sc) {
            series
                .label(sc.agent_ids[k].clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(2)));
        }
    }
    let grey = RGBColor(60, 60, 60);
    if sc.formation.len() > 200 {
        // Large formations: every agent as a dot, initial light, final dark.
        let light = RGBColor(170, 170, 170);
        for (pos, c) in [(&tr.initial, light), (&tr.last, grey)] {
            chart
                .draw_series(pos.iter().take(200_000).map(|p| Pixel::new((p[0], p[1]), c)))
                .map_err(perr)?;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(vec![], grey)))
            .map_err(perr)?
            .label(format!(
                "{} agents: initial light, final dark",
                sc.formation.len()
            ))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], grey.stroke_width(2)));
        draw_labels(&mut chart, SeriesLabelPosition::UpperLeft)?;
        return Ok(());
    }
    // Initial formation dashed, final solid.
    for seg in formation_lines(sc, &tr.initial) {
        chart
            .draw_series(DashedLineSeries::new(seg.to_vec(), 6, 4, grey.stroke_width(1)))
            .map_err(perr)?;
    }
    for seg in formation_lines(sc, &tr.last) {
        chart
            .draw_series(LineSeries::new(seg.to_vec(), grey.stroke_width(2)))
            .map_err(perr)?;
    }
    chart
        .draw_series(std::iter::once(PathElement::new(vec![], grey)))
        .map_err(perr)?
        .label("formation: initial dashed, final solid")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], grey.stroke_width(2)));
    let snap = [
        Snapshot {
            positions: &tr.initial,
            target: start_target,
        },
        Snapshot {
            positions: &tr.last,
            target: tr.last_target,
        },
    ];
    for (i, s) in snap.iter().enumerate() {
        let filled = i == 1;
        let n_draw = s.positions.len().min(20_000);
        chart
            .draw_series(s.positions[..n_draw].iter().enumerate().map(|(k, p)| {
                let c = if k < na { colour(k) } else { grey };
                Circle::new(
                    (p[0], p[1]),
                    5,
                    if filled { c.filled() } else { c.stroke_width(2) },
                )
            }))
            .map_err(perr)?;
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (s.target[0], s.target[1]),
                8,
                if filled {
                    TARGET.filled()
                } else {
                    TARGET.stroke_width(2)
                },
            )))
            .map_err(perr)?;
    }
    if !crowded(sc) {
        chart
            .draw_series(
                tr.last.iter().zip(&sc.agent_ids).map(|(p, id)| {
                    Text::new(id.clone(), (p[0], p[1]), (FONT, LEGEND).into_font().color(&BLACK))
                }),
            )
            .map_err(perr)?;
    }
    draw_labels(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// Draws the controls panels of run `i` of `runs` into `area`.
pub fn draw_controls<DB: DrawingBackend>(area: &Area<DB>, i: usize, runs: &[Run<'_>]) -> Result<()> {
    register_font();
    let run = &runs[i];
    let sc = run.scenario;
    let tr = run.trace;
    let na = sc.formation.len().min(PLOT_AGENTS);
    let (t0, t1) = time_range(runs);
    let umax = sc.control.max_speed;
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    // The last instant's command is not applied; leave it out.
    let applied_of =
        |tr: &'_ PlotTrace| -> usize { tr.points.len().saturating_sub(1).max(1.min(tr.points.len())) };
    let applied = &tr.points[..applied_of(tr)];
    if crowded(sc) {
        let umax_all = runs
            .iter()
            .map(|r| r.scenario.control.max_speed)
            .fold(0.0, f64::max);
        let mut chart = time_chart(
            &top,
            format!("{}: command magnitude, {} agents", run.title, sc.formation.len()),
            (t0, t1),
            (0.0, umax_all * 1.12),
            "|u| (m/s)",
        )?;
        spread_band(&mut chart, applied, |p| p.speed, colour(0), "|u| over agents")?;
        chart
            .draw_series(LineSeries::new(
                applied.iter().map(|p| (p.t, p.target_velocity.norm())),
                BLACK.stroke_width(1),
            ))
            .map_err(perr)?
            .label("target speed |v_T|")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], BLACK.stroke_width(1)));
        reference_line(
            &mut chart,
            (t0, t1),
            umax,
            RED,
            1,
            format!("u_max = {} m/s", tick(umax)),
        )?;
        draw_labels(&mut chart, SeriesLabelPosition::LowerLeft)?;
        let mut chart = time_chart(
            &bottom,
            format!("{}: agents at the speed limit", run.title),
            (t0, t1),
            (-0.02, 1.05),
            "fraction of agents",
        )?;
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.saturated)),
            colour(3).to_rgba(),
            Some("|u| = u_max".into()),
        )?;
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        return Ok(());
    }
    // Components.
    let y = range(
        runs.iter().flat_map(|r| {
            r.trace.points[..applied_of(r.trace)]
                .iter()
                .flat_map(|p| p.commands.iter().flat_map(|u| [u[0], u[1]]))
        }),
        0.05,
    );
    let mut chart = time_chart(
        &top,
        format!("{}: command components", run.title),
        (t0, t1),
        y,
        "u (m/s)",
    )?;
    for k in 0..na {
        let c = colour(k);
        let id = &sc.agent_ids[k];
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.commands[k][0])),
            c.to_rgba(),
            Some(format!("{id} u_x")),
        )?;
        // u_y as a lighter solid line: long dashed series of many short
        // segments render with stray strokes in plotters.
        let light = c.mix(0.45);
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.commands[k][1])),
            light.to_rgba(),
            Some(format!("{id} u_y (light)")),
        )?;
    }
    for (axis, name) in [(0usize, "x"), (1, "y")] {
        chart
            .draw_series(LineSeries::new(
                applied.iter().map(|p| (p.t, p.target_velocity[axis])),
                BLACK.stroke_width(1),
            ))
            .map_err(perr)?
            .label(format!("target v_{name}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], BLACK.stroke_width(1)));
    }
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    // Magnitudes against u_max.
    let umax_all = runs
        .iter()
        .map(|r| r.scenario.control.max_speed)
        .fold(0.0, f64::max);
    let mut chart = time_chart(
        &bottom,
        format!("{}: command magnitude", run.title),
        (t0, t1),
        (0.0, umax_all * 1.12),
        "|u| (m/s)",
    )?;
    for k in 0..na {
        let c = colour(k);
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.commands[k].norm())),
            c.to_rgba(),
            Some(format!("|u| {}", sc.agent_ids[k])),
        )?;
    }
    reference_line(
        &mut chart,
        (t0, t1),
        umax,
        RED,
        1,
        format!("u_max = {} m/s", tick(umax)),
    )?;
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

/// Draws W(t) of run `i` of `runs` on a logarithmic axis into `area`.
pub fn draw_lyapunov<DB: DrawingBackend>(area: &Area<DB>, i: usize, runs: &[Run<'_>]) -> Result<()> {
    register_font();
    let run = &runs[i];
    let (t0, t1) = time_range(runs);
    let positive = |r: &Run<'_>| -> Vec<f64> {
        r.trace
            .points
            .iter()
            .filter_map(|p| p.lyapunov)
            .filter(|w| *w > 0.0 && w.is_finite())
            .collect()
    };
    let all: Vec<f64> = runs.iter().flat_map(positive).collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() {
        (lo / 2.0, hi * 2.0)
    } else {
        (1e-3, 1.0)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{}: W = K_T U + K V (law's own)", run.title),
            (FONT, CAPTION),
        )
        .margin(12)
        .margin_right(30)
        .x_label_area_size(62)
        .y_label_area_size(100)
        .build_cartesian_2d(t0..t1, (lo..hi).log_scale())
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("W (log scale)")
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|x: &f64| tick(*x))
        .y_label_formatter(&|y: &f64| format!("{y:.0e}"))
        .label_style((FONT, TICKS))
        .axis_desc_style((FONT, DESC))
        .light_line_style(BLACK.mix(0.06))
        .draw()
        .map_err(perr)?;
    // Gaps where W is undefined (a distance outside the bounds) or zero.
    let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for p in &run.trace.points {
        match p.lyapunov.filter(|w| *w > 0.0 && w.is_finite()) {
            Some(w) => segments.last_mut().map_or((), |s| s.push((p.t, w))),
            None => {
                if segments.last().is_some_and(|s| !s.is_empty()) {
                    segments.push(Vec::new());
                }
            }
        }
    }
    let c = colour(0);
    for (k, s) in segments.into_iter().filter(|s| !s.is_empty()).enumerate() {
        let series = chart
            .draw_series(LineSeries::new(s, c.stroke_width(2)))
            .map_err(perr)?;
        if k == 0 {
            series
                .label("W (gaps: undefined, a distance outside its bounds)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(2)));
        }
    }
    let none = positive(run).is_empty();
    if none {
        // Say why the panel is empty rather than leave a blank chart.
        let why = if run.scenario.reshape.is_some() {
            "W is not evaluated: its level sets move with [[formation_changes]]"
        } else {
            "W is undefined at every recorded instant of this run"
        };
        chart
            .draw_series(std::iter::once(Text::new(
                why,
                (t0 + 0.04 * (t1 - t0), (lo * hi).sqrt()),
                (FONT, DESC).into_font().color(&BLACK),
            )))
            .map_err(perr)?;
    }
    if let Some(t) = run.order_changed_at {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t, lo), (t, hi)],
                8,
                5,
                ORDER.stroke_width(2),
            ))
            .map_err(perr)?
            .label(format!("cyclic order changed, t = {} s", tick(t)))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], ORDER.stroke_width(2)));
    }
    if !none || run.order_changed_at.is_some() {
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// Which figure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    /// Distances and bounds.
    Distances,
    /// Trajectories.
    Trajectories,
    /// Commands.
    Controls,
    /// W(t).
    Lyapunov,
}

impl Figure {
    /// Every figure, in the order they are written.
    pub const ALL: [Figure; 4] = [
        Figure::Distances,
        Figure::Trajectories,
        Figure::Controls,
        Figure::Lyapunov,
    ];

    /// File stem.
    pub fn name(self) -> &'static str {
        match self {
            Figure::Distances => "distances",
            Figure::Trajectories => "trajectories",
            Figure::Controls => "controls",
            Figure::Lyapunov => "lyapunov",
        }
    }

    /// Pixels of one panel.
    fn size(self) -> (u32, u32) {
        match self {
            Figure::Distances => (900, 900),
            Figure::Trajectories => (860, 820),
            Figure::Controls => (900, 900),
            Figure::Lyapunov => (900, 520),
        }
    }

    fn draw<DB: DrawingBackend>(self, area: &Area<DB>, i: usize, runs: &[Run<'_>]) -> Result<()> {
        match self {
            Figure::Distances => draw_distances(area, i, runs),
            Figure::Trajectories => draw_trajectories(area, i, runs),
            Figure::Controls => draw_controls(area, i, runs),
            Figure::Lyapunov => draw_lyapunov(area, i, runs),
        }
    }
}

fn draw_panels<DB: DrawingBackend>(root: Area<DB>, figure: Figure, runs: &[Run<'_>]) -> Result<()> {
    root.fill(&WHITE).map_err(perr)?;
    let panels = root.split_evenly((1, runs.len().max(1)));
    for (i, area) in panels.iter().enumerate().take(runs.len()) {
        figure.draw(area, i, runs)?;
    }
    root.present().map_err(perr)?;
    Ok(())
}

/// Renders `runs` side by side (one for a run, two for a comparison) and
/// writes a PNG at `png` and, if given, the same figure as SVG at `svg`
/// (any file names; the formats are fixed).
pub fn write_figure(png: &Path, svg: Option<&Path>, figure: Figure, runs: &[Run<'_>]) -> Result<()> {
    let (w1, h) = figure.size();
    let w = w1 * runs.len().max(1) as u32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    draw_panels(
        BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
        figure,
        runs,
    )?;
    save_rgb(png, &buf, w, h)?;
    if let Some(svg) = svg {
        let mut text = String::new();
        draw_panels(
            SVGBackend::with_string(&mut text, (w, h)).into_drawing_area(),
            figure,
            runs,
        )?;
        std::fs::write(svg, text).map_err(|e| anyhow!("cannot write {}: {e}", svg.display()))?;
    }
    Ok(())
}

fn draw_paper_panels<DB: DrawingBackend>(root: Area<DB>, runs: &[Run<'_>]) -> Result<()> {
    root.fill(&WHITE).map_err(perr)?;
    let columns = root.split_evenly((1, runs.len().max(1)));
    for (i, area) in columns.iter().enumerate().take(runs.len()) {
        let (top, bottom) = area.split_vertically(PAPER_TOP);
        draw_distances(&top, i, runs)?;
        draw_controls(&bottom, i, runs)?;
    }
    root.present().map_err(perr)?;
    Ok(())
}

/// Height of the distance panels in [`write_paper_panels`] (pixels).
const PAPER_TOP: u32 = 900;

/// The paper's six-panel comparison (Fig. ROS_sim), one column per run
/// (BLF beside QLF): actual and estimated inter-vehicle distances with
/// their bounds, vehicle-target distances with the standoffs, and the
/// command's components and magnitude. PNG at `png`, SVG at `svg` if given.
pub fn write_paper_panels(png: &Path, svg: Option<&Path>, runs: &[Run<'_>]) -> Result<()> {
    let (w, h) = (900 * runs.len().max(1) as u32, PAPER_TOP + 700);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    draw_paper_panels(
        BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
        runs,
    )?;
    save_rgb(png, &buf, w, h)?;
    if let Some(svg) = svg {
        let mut text = String::new();
        draw_paper_panels(
            SVGBackend::with_string(&mut text, (w, h)).into_drawing_area(),
            runs,
        )?;
        std::fs::write(svg, text).map_err(|e| anyhow!("cannot write {}: {e}", svg.display()))?;
    }
    Ok(())
}

/// How an animation plays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Playback {
    /// Frames per second of playback, 1 to 50 (GIF delays are whole
    /// hundredths of a second).
    pub fps: u32,
    /// Simulated seconds per second of playback (1: real time).
    pub speed: f64,
}

impl Default for Playback {
    fn default() -> Self {
        Self { fps: 10, speed: 1.0 }
    }
}

/// Frames compressed together (in parallel) when writing an animation.
const GIF_BATCH: usize = 16;

/// Frames an animation holds at most; a longer one plays at fewer frames
/// per second (same duration), so encoding stays bounded.
pub const MAX_FRAMES: usize = 600;

/// The frames of an animation: (simulated time of each frame, delay after
/// each in hundredths of a second). The animation lasts `t_end / speed`
/// seconds of playback (at least one frame).
pub fn frame_times(t_end: f64, playback: Playback) -> (Vec<f64>, u16) {
    let play = (t_end / playback.speed).max(0.0);
    let wanted = (play * playback.fps as f64).ceil() as usize + 1;
    let n = wanted.clamp(1, MAX_FRAMES);
    let delay_cs = if n > 1 {
        (100.0 * play / (n - 1) as f64).round().clamp(2.0, 65_535.0) as u16
    } else {
        100
    };
    let times = (0..n)
        .map(|i| {
            if n > 1 {
                t_end * i as f64 / (n - 1) as f64
            } else {
                t_end
            }
        })
        .collect();
    (times, delay_cs)
}

/// The palette of an animation: a 6 × 6 × 6 colour cube, the figure
/// colours exactly, and greys; index 255 is transparent ("unchanged").
fn gif_palette() -> Vec<[u8; 3]> {
    let mut p = Vec::with_capacity(256);
    for r in 0..6u8 {
        for g in 0..6u8 {
            for b in 0..6u8 {
                p.push([r * 51, g * 51, b * 51]);
            }
        }
    }
    for c in PALETTE.iter().chain([&TARGET, &ORDER]) {
        p.push([c.0, c.1, c.2]);
        let m = |v: u8| ((v as u16 * 6 + 255 * 4) / 10) as u8;
        p.push([m(c.0), m(c.1), m(c.2)]);
    }
    let mut v = 8u8;
    while p.len() < 255 {
        p.push([v, v, v]);
        v = v.saturating_add(8);
    }
    p.truncate(255);
    p
}

/// Nearest palette index of every colour with 5 bits per channel.
fn gif_lut(palette: &[[u8; 3]]) -> Vec<u8> {
    let mut lut = vec![0u8; 1 << 15];
    for (key, slot) in lut.iter_mut().enumerate() {
        let c = [(key >> 10) & 31, (key >> 5) & 31, key & 31].map(|v| (v * 8 + 4) as i32);
        let mut best = (i32::MAX, 0usize);
        for (i, p) in palette.iter().enumerate() {
            let d: i32 = (0..3).map(|j| (c[j] - p[j] as i32).pow(2)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        *slot = best.1 as u8;
    }
    lut
}

/// The trace point of `tr` in force at time `t`: the last at or before it.
fn point_at(tr: &PlotTrace, t: f64) -> &TracePoint {
    let i = tr.points.partition_point(|p| p.t <= t).max(1) - 1;
    &tr.points[i.min(tr.points.len() - 1)]
}

/// Colour of an edge by its margin relative to the tighter side of its
/// window: green at the desired distance, orange half way, red at a bound.
fn margin_colour(rel: f64) -> RGBColor {
    let x = rel.clamp(0.0, 1.0);
    if x >= 0.5 {
        let f = (x - 0.5) * 2.0;
        RGBColor(
            (255.0 * (1.0 - f) + 30.0 * f) as u8,
            (150.0 + 10.0 * f) as u8,
            (30.0 * f) as u8,
        )
    } else {
        let f = x * 2.0;
        RGBColor((214.0 + 41.0 * f) as u8, (20.0 + 130.0 * f) as u8, 20)
    }
}

type Coords = Cartesian2d<RangedCoordf64, RangedCoordf64>;
/// A pixel rectangle: x range, y range.
type PixelRect = (std::ops::Range<i32>, std::ops::Range<i32>);

/// The still part of one run's animation panel (caption, axes, grid),
/// drawn once; returns the plotting area's coordinates (in the root's
/// pixels) and its pixel rectangle.
fn draw_background<DB: DrawingBackend>(
    area: &Area<DB>,
    run: &Run<'_>,
    ((x0, x1), (y0, y1)): ((f64, f64), (f64, f64)),
) -> Result<(Coords, PixelRect)> {
    let mut chart = ChartBuilder::on(area)
        .caption(run.title.clone(), (FONT, 22))
        .margin(12)
        .margin_right(24)
        .x_label_area_size(40)
        .y_label_area_size(y_label_width(y0, y1) - 10)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|x: &f64| tick(*x))
        .y_label_formatter(&|y: &f64| tick(*y))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 17))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(perr)?;
    Ok((
        chart.as_coord_spec().clone(),
        chart.plotting_area().get_pixel_range(),
    ))
}

/// The moving part of one run's animation panel at simulated time `t`,
/// drawn on `plot` (the panel's plotting area in data coordinates) and,
/// for text placed in pixels, on `root`.
fn draw_moving<DB: DrawingBackend>(
    root: &Area<DB>,
    plot: &DrawingArea<DB, Coords>,
    (pxr, pyr): &PixelRect,
    run: &Run<'_>,
    t: f64,
) -> Result<()> {
    let sc = run.scenario;
    let tr = run.trace;
    let p = point_at(tr, t);
    let now = tr.points.partition_point(|q| q.t <= t).max(1);
    let na = p.positions.len();
    let r_max = sc.formation.standoffs().iter().copied().fold(0.0, f64::max);
    let xy = |v: Vec2| (v[0], v[1]);
    let line = |pts: Vec<(f64, f64)>, style: ShapeStyle| -> Result<()> {
        plot.draw(&PathElement::new(pts, style)).map_err(perr)
    };
    line(
        tr.points[..now].iter().map(|q| xy(q.target)).collect(),
        TARGET.mix(0.5).stroke_width(1),
    )?;
    for e in DashedLineSeries::new(circle_points(p.target, r_max), 6, 4, TARGET.stroke_width(1)) {
        plot.draw(&e).map_err(perr)?;
    }
    // Recent paths: the last eighth of the run.
    let tail = (tr.points.last().map_or(0.0, |q| q.t) / 8.0).max(0.0);
    let from = tr
        .points
        .partition_point(|q| q.t < p.t - tail)
        .min(now.saturating_sub(1));
    for k in 0..na {
        line(
            tr.points[from..now].iter().map(|q| xy(q.positions[k])).collect(),
            colour(k).mix(0.6).stroke_width(2),
        )?;
    }
    // Linked pairs coloured by their margin to the nearer bound.
    let mut listed = Vec::new();
    for (i, e) in sc.formation.edges().iter().enumerate() {
        if e.a >= na || e.b >= na || i >= p.edge_distances.len() {
            continue;
        }
        let d = p.edge_distances[i];
        let b = bounds_at(sc, i, p.t);
        let window = (b.desired - b.lower).min(b.upper - b.desired);
        let rel = b.margin_at(d) / window;
        let c = margin_colour(rel);
        line(
            vec![xy(p.positions[e.a]), xy(p.positions[e.b])],
            c.stroke_width(if rel <= 0.0 { 4 } else { 2 }),
        )?;
        listed.push((i, d, c));
    }
    for k in 0..na {
        plot.draw(&Circle::new(xy(p.positions[k]), 6, colour(k).filled()))
            .map_err(perr)?;
    }
    if na <= LINES_MAX_AGENTS {
        for k in 0..na {
            plot.draw(&Text::new(
                sc.agent_ids[k].clone(),
                xy(p.positions[k]),
                (FONT, 17).into_font().color(&BLACK),
            ))
            .map_err(perr)?;
        }
    }
    plot.draw(&TriangleMarker::new(xy(p.target), 9, TARGET.filled()))
        .map_err(perr)?;
    // The time, and the linked pairs' distances against their bounds, in
    // the plotting area's upper left corner.
    let font = (FONT, 15).into_font();
    root.draw(&Text::new(
        format!("t = {:.1} s", p.t),
        (pxr.start + 8, pyr.start + 8),
        (FONT, 20).into_font().color(&BLACK),
    ))
    .map_err(perr)?;
    let rows = listed.len().min(6);
    // Below the time, so that what changes from frame to frame stays in
    // few rows (a frame holds the rectangle that changed).
    let top = pyr.start + 34;
    for (row, &(i, d, c)) in listed.iter().take(rows).enumerate() {
        let e = &sc.formation.edge(i);
        let [a, b] = sc.edge_ids(e);
        let bounds = bounds_at(sc, i, p.t);
        let text = format!(
            "{} {:.3} m in ({}, {})",
            short_pair(a, b),
            d,
            tick(bounds.lower),
            tick(bounds.upper)
        );
        let y = top + 18 * (row + 1) as i32;
        root.draw(&Text::new(text, (pxr.start + 8, y), font.clone().color(&c)))
            .map_err(perr)?;
    }
    if !listed.is_empty() {
        let y = top;
        let more = if listed.len() > rows {
            format!(", first {rows} of {}", listed.len())
        } else {
            String::new()
        };
        root.draw(&Text::new(
            format!("linked pairs: green at desired, red at a bound{more}"),
            (pxr.start + 8, y),
            font.color(&BLACK),
        ))
        .map_err(perr)?;
    }
    Ok(())
}

fn short_pair(a: &str, b: &str) -> String {
    let cut = |s: &str| short_name(s).chars().take(12).collect::<String>();
    format!("{}-{}", cut(a), cut(b))
}

/// Writes an animated GIF of `runs` side by side (one for a run, two for a
/// comparison), all at the same simulated instant in each frame: agents
/// with their ids, their recent paths, the linked pairs coloured by their
/// margin to the nearer bound (and, for up to six, their distances against
/// their bounds), the target and its standoff circle. Plays as
/// `playback` says (real time by default). `progress` is told each frame
/// drawn (frame, frames).
pub fn write_gif(
    path: &Path,
    runs: &[Run<'_>],
    playback: Playback,
    progress: &dyn Fn(usize, usize),
) -> Result<()> {
    register_font();
    if runs.iter().any(|r| r.trace.points.is_empty()) || runs.is_empty() {
        return Err(anyhow!("nothing was recorded to animate"));
    }
    let (w1, h) = (640u32, 640u32);
    let w = w1 * runs.len() as u32;
    let extent = equal_aspect(
        runs.iter().flat_map(|r| {
            let r_max = r
                .scenario
                .formation
                .standoffs()
                .iter()
                .copied()
                .fold(0.0, f64::max);
            r.trace
                .points
                .iter()
                .flat_map(move |p| {
                    p.positions.iter().copied().chain(
                        circle_points(p.target, r_max)
                            .into_iter()
                            .map(|(x, y)| Vec2::new(x, y)),
                    )
                })
                .chain(r.trace.initial.iter().take(PLOT_AGENTS).copied())
                .chain(r.trace.last.iter().take(PLOT_AGENTS).copied())
        }),
        w1 as f64 - 100.0,
        h as f64 - 100.0,
    );
    let t_end = runs
        .iter()
        .map(|r| r.trace.points.last().map_or(0.0, |p| p.t))
        .fold(0.0, f64::max);
    let (times, delay) = frame_times(t_end, playback);
    let palette = gif_palette();
    let lut = gif_lut(&palette);
    let flat: Vec<u8> = palette.iter().flatten().copied().chain([255, 255, 255]).collect();
    let file = std::fs::File::create(path).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    let mut out = std::io::BufWriter::new(file);
    {
        let mut enc = gif::Encoder::new(&mut out, w as u16, h as u16, &flat).map_err(perr)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(perr)?;
        // The still parts once; each frame copies them and draws what moves.
        let mut background = vec![255u8; (w * h * 3) as usize];
        let mut panels = Vec::with_capacity(runs.len());
        {
            let root = BitMapBackend::with_buffer(&mut background, (w, h)).into_drawing_area();
            for (area, run) in root.split_evenly((1, runs.len())).iter().zip(runs) {
                panels.push(draw_background(area, run, extent)?);
            }
            root.present().map_err(perr)?;
        }
        let mut rgb = background.clone();
        let mut batch: Vec<gif::Frame<'static>> = Vec::with_capacity(GIF_BATCH);
        let mut prev = vec![255u8; (w * h) as usize];
        let mut prev_rgb = vec![0u8; (w * h * 3) as usize];
        let mut idx = vec![0u8; (w * h) as usize];
        for (f, &t) in times.iter().enumerate() {
            rgb.copy_from_slice(&background);
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                for ((coords, rect), run) in panels.iter().zip(runs) {
                    let plot = root
                        .clone()
                        .shrink(
                            (rect.0.start, rect.1.start),
                            (
                                (rect.0.end - rect.0.start) as u32,
                                (rect.1.end - rect.1.start) as u32,
                            ),
                        )
                        .apply_coord_spec(coords.clone());
                    draw_moving(&root, &plot, rect, run, t)?;
                }
                root.present().map_err(perr)?;
            }
            // Pixels unchanged since the previous frame are transparent, and
            // the frame holds only the rectangle around those that changed.
            let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
            let row_len = 3 * w as usize;
            for (y, ((row, last_row), (out, last))) in rgb
                .chunks_exact(row_len)
                .zip(prev_rgb.chunks_exact_mut(row_len))
                .zip(
                    idx.chunks_exact_mut(w as usize)
                        .zip(prev.chunks_exact_mut(w as usize)),
                )
                .enumerate()
            {
                if f > 0 && row == &last_row[..] {
                    out.fill(255);
                    continue;
                }
                last_row.copy_from_slice(row);
                for (x, ((px, out), last)) in row
                    .chunks_exact(3)
                    .zip(out.iter_mut())
                    .zip(last.iter_mut())
                    .enumerate()
                {
                    let key =
                        ((px[0] as usize >> 3) << 10) | ((px[1] as usize >> 3) << 5) | (px[2] as usize >> 3);
                    let c = lut[key];
                    if f > 0 && c == *last {
                        *out = 255;
                    } else {
                        *out = c;
                        *last = c;
                        x0 = x0.min(x);
                        x1 = x1.max(x);
                        y0 = y0.min(y);
                        y1 = y1.max(y);
                    }
                }
            }
            if x0 > x1 {
                // Nothing changed: one transparent pixel.
                (x0, x1, y0, y1) = (0, 0, 0, 0);
            }
            let part: Vec<u8> = (y0..=y1)
                .flat_map(|y| idx[y * w as usize + x0..=y * w as usize + x1].iter().copied())
                .collect();
            let mut frame = gif::Frame::from_indexed_pixels(
                (x1 - x0 + 1) as u16,
                (y1 - y0 + 1) as u16,
                &part,
                (f > 0).then_some(255),
            );
            (frame.left, frame.top) = (x0 as u16, y0 as u16);
            frame.delay = delay;
            frame.dispose = gif::DisposalMethod::Keep;
            batch.push(frame);
            if batch.len() == GIF_BATCH || f + 1 == times.len() {
                // Compressing is most of the work: a batch of frames at once.
                batch.par_iter_mut().for_each(|fr| fr.make_lzw_pre_encoded());
                for fr in batch.drain(..) {
                    enc.write_lzw_pre_encoded_frame(&fr).map_err(perr)?;
                }
            }
            progress(f + 1, times.len());
        }
    }
    out.flush()
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// A short tick label: at most six decimals, trailing zeros trimmed.
fn tick(x: f64) -> String {
    let s = if x.abs() >= 100.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.6}")
    };
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

pub(crate) fn save_rgb(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<()> {
    image::save_buffer_with_format(path, buf, w, h, image::ColorType::Rgb8, image::ImageFormat::Png)
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}

/// x positions of sweep values: the numbers themselves when every value is
/// a number, else 0, 1, 2, ... with the values as labels.
fn sweep_positions(values: &[String]) -> (Vec<f64>, bool) {
    let nums: Option<Vec<f64>> = values
        .iter()
        .map(|v| v.parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect();
    match nums {
        Some(n) if n.len() > 1 && n.windows(2).all(|w| w[0] != w[1]) => (n, true),
        _ => ((0..values.len()).map(|i| i as f64).collect(), false),
    }
}

/// The unit of a dotted scenario key, from its last part, if it has one
/// (gains have law-dependent units and get none).
pub fn key_unit(key: &str) -> Option<&'static str> {
    let last = key.rsplit('.').next().unwrap_or(key);
    Some(match (key.starts_with("noise."), last) {
        (_, "rate") => "Hz",
        (true, "target_velocity") => "m/s",
        (_, "max_speed" | "speed") => "m/s",
        (_, "lower" | "upper" | "desired" | "distance" | "standoff" | "spacing" | "margin" | "radius") => "m",
        (_, "bearing" | "phase") => "rad",
        (_, "duration" | "max_step") => "s",
        _ => return None,
    })
}

/// A key with its unit for an axis description: `control.rate (Hz)`.
fn key_desc(key: &str) -> String {
    match key_unit(key) {
        Some(u) => format!("{key} ({u})"),
        None => key.to_string(),
    }
}

/// The 95 % Wilson score interval of a proportion of `k` in `n` (lower, upper).
pub fn wilson_interval(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, n, p) = (1.959_963_984_540_054_f64, n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// What a one-parameter sweep plot shows, per grid point.
pub struct SweepLine<'a> {
    /// Scenario name.
    pub name: &'a str,
    /// The varied key.
    pub key: &'a str,
    /// Its values.
    pub values: &'a [String],
    /// (violation rate, order-changed rate, worst margin (m)) per point.
    pub rates: &'a [(f64, f64, f64)],
    /// Median margin (m) per point.
    pub medians: &'a [f64],
    /// Runs finished per point.
    pub counts: &'a [usize],
    /// Seeds per point asked for.
    pub runs: usize,
}

fn draw_sweep_line<DB: DrawingBackend>(root: Area<DB>, s: &SweepLine<'_>) -> Result<()> {
    root.fill(&WHITE).map_err(perr)?;
    let (_, h) = root.dim_in_pixel();
    let (top, bottom) = root.split_vertically(h / 2);
    let name = &short_name(s.name);
    let (xs, numeric) = sweep_positions(s.values);
    let (x0, x1) = range(xs.iter().copied(), 0.05);
    let labels = s.values.to_vec();
    let fmt = move |x: &f64| -> String {
        if numeric {
            tick(*x)
        } else {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].clone()
            } else {
                String::new()
            }
        }
    };
    let desc = key_desc(s.key);
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut chart = styled_chart(
        &top,
        format!("{name}: {} seeds per value, 95 % intervals", s.runs),
        (x0, x1),
        (-0.02, 1.05),
        (&desc, "fraction of runs"),
        &fmt,
    )?;
    let line = |vals: Vec<f64>| order.iter().map(|&i| (xs[i], vals[i])).collect::<Vec<_>>();
    let cap = 0.012 * (x1 - x0);
    for (which, colour, label) in [
        (0usize, PALETTE[3], "bounds violated"),
        (1, PALETTE[0], "cyclic order changed"),
    ] {
        let rate = |r: &(f64, f64, f64)| if which == 0 { r.0 } else { r.1 };
        // Wilson intervals as error bars, the two series nudged apart.
        let nudge = if which == 0 { -cap / 2.0 } else { cap / 2.0 };
        for (i, r) in s.rates.iter().enumerate() {
            let n = s.counts.get(i).copied().unwrap_or(0);
            if n == 0 || !rate(r).is_finite() {
                continue;
            }
            let (lo, hi) = wilson_interval((rate(r) * n as f64).round() as usize, n);
            let x = xs[i] + nudge;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    colour.stroke_width(2),
                )))
                .map_err(perr)?;
            for y in [lo, hi] {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x - cap / 2.0, y), (x + cap / 2.0, y)],
                        colour.stroke_width(2),
                    )))
                    .map_err(perr)?;
            }
        }
        marked_line(
            &mut chart,
            line(s.rates.iter().map(rate).collect()),
            colour,
            label,
        )?;
    }
    draw_labels(&mut chart, SeriesLabelPosition::UpperLeft)?;
    let y = range(
        s.rates
            .iter()
            .map(|r| r.2)
            .chain(s.medians.iter().copied())
            .chain([0.0]),
        0.08,
    );
    let mut chart = styled_chart(
        &bottom,
        format!("{name}: margin to the nearest bound"),
        (x0, x1),
        y,
        (&desc, "margin (m)"),
        &fmt,
    )?;
    reference_line(&mut chart, (x0, x1), 0.0, RED, 1, "a bound (margin 0)")?;
    marked_line(
        &mut chart,
        line(s.rates.iter().map(|r| r.2).collect()),
        PALETTE[3],
        "worst run",
    )?;
    marked_line(&mut chart, line(s.medians.to_vec()), PALETTE[2], "median run")?;
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    root.present().map_err(perr)?;
    Ok(())
}

/// One-parameter sweep: violation and order-change rates with their 95 %
/// Wilson intervals, and the worst and median margins, against the
/// parameter; PNG at `png`, SVG at `svg` if given.
pub fn write_sweep_line(png: &Path, svg: Option<&Path>, s: &SweepLine<'_>) -> Result<()> {
    register_font();
    let (w, h) = (1000u32, 900u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    draw_sweep_line(
        BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
        s,
    )?;
    save_rgb(png, &buf, w, h)?;
    if let Some(svg) = svg {
        let mut text = String::new();
        draw_sweep_line(SVGBackend::with_string(&mut text, (w, h)).into_drawing_area(), s)?;
        std::fs::write(svg, text).map_err(|e| anyhow!("cannot write {}: {e}", svg.display()))?;
    }
    Ok(())
}

fn heat(v: f64, lo: f64, hi: f64) -> RGBColor {
    if !v.is_finite() {
        return RGBColor(220, 220, 220);
    }
    let x = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    // white-yellow-red
    let (r, g, b) = if x < 0.5 {
        (255.0, 255.0, 255.0 * (1.0 - 2.0 * x) + 120.0 * 2.0 * x)
    } else {
        (
            255.0 - 75.0 * (2.0 * x - 1.0),
            255.0 * (1.0 - (2.0 * x - 1.0)) + 40.0 * (2.0 * x - 1.0),
            120.0 * (2.0 - 2.0 * x),
        )
    };
    RGBColor(r as u8, g as u8, b as u8)
}

/// What a two-parameter sweep plot shows.
pub struct SweepGrid<'a> {
    /// Scenario name.
    pub name: &'a str,
    /// Rows (the first key) and columns (the second).
    pub axes: (&'a crate::sweep::Axis, &'a crate::sweep::Axis),
    /// (violation rate, order-changed rate, worst margin (m)) per cell, row-major.
    pub rates: &'a [(f64, f64, f64)],
    /// Seeds per cell asked for.
    pub runs: usize,
}

fn draw_sweep_heatmap<DB: DrawingBackend>(root: Area<DB>, s: &SweepGrid<'_>) -> Result<()> {
    root.fill(&WHITE).map_err(perr)?;
    let name = &short_name(s.name);
    let (rows, cols) = s.axes;
    let panels = root.split_evenly((1, 2));
    let (nr, nc) = (rows.values.len(), cols.values.len());
    let margins: Vec<f64> = s.rates.iter().map(|r| r.2).collect();
    let (mlo, mhi) = range(margins.iter().copied(), 0.0);
    // (title, unit, values, colour-scale low and high, small is hot)
    type Map<'a> = (&'a str, &'a str, Vec<f64>, f64, f64, bool);
    let maps: [Map<'_>; 2] = [
        (
            "bounds-violation rate",
            "fraction of runs",
            s.rates.iter().map(|r| r.0).collect(),
            0.0,
            1.0,
            false,
        ),
        (
            "worst margin to a bound",
            "margin (m)",
            margins.clone(),
            mlo,
            mhi,
            true,
        ),
    ];
    for (panel, (title, unit, vals, lo, hi, invert)) in panels.iter().zip(maps.iter()) {
        let (pw, _) = panel.dim_in_pixel();
        let (area, bar) = panel.split_horizontally(pw - 130);
        let colour_of = |v: f64| {
            // Margins: small (dangerous) is hot.
            if *invert {
                heat(hi - v + lo, *lo, *hi)
            } else {
                heat(v, *lo, *hi)
            }
        };
        let rl = rows.values.clone();
        let cl = cols.values.clone();
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("{name}: {title}, {} seeds per cell", s.runs), (FONT, 22))
            .margin(16)
            .x_label_area_size(60)
            .y_label_area_size(110)
            .build_cartesian_2d(-0.5..nc as f64 - 0.5, -0.5..nr as f64 - 0.5)
            .map_err(perr)?;
        let xf = move |x: &f64| cl.get(x.round() as usize).cloned().unwrap_or_default();
        let yf = move |y: &f64| rl.get(y.round() as usize).cloned().unwrap_or_default();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nc.max(2))
            .y_labels(nr.max(2))
            .x_desc(key_desc(&cols.key))
            .y_desc(key_desc(&rows.key))
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .label_style((FONT, TICKS))
            .axis_desc_style((FONT, DESC))
            .draw()
            .map_err(perr)?;
        for r in 0..nr {
            for c in 0..nc {
                let v = vals[r * nc + c];
                let (x, y) = (c as f64, r as f64);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                        colour_of(v).filled(),
                    )))
                    .map_err(perr)?;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                        WHITE.stroke_width(1),
                    )))
                    .map_err(perr)?;
                let text = if *invert {
                    format!("{v:.3} m")
                } else {
                    format!("{:.0} %", 100.0 * v)
                };
                let centred = (FONT, 18)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Center));
                chart
                    .draw_series(std::iter::once(Text::new(text, (x, y), centred)))
                    .map_err(perr)?;
            }
        }
        // The colour bar: the scale from lo (bottom) to hi (top).
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(60)
            .margin_bottom(76)
            .margin_right(8)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, *lo..*hi)
            .map_err(perr)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(5)
            .y_desc(*unit)
            .y_label_formatter(&|v: &f64| {
                if *invert {
                    tick(*v)
                } else {
                    format!("{:.0} %", 100.0 * v)
                }
            })
            .label_style((FONT, 17))
            .axis_desc_style((FONT, 18))
            .draw()
            .map_err(perr)?;
        let steps = 64;
        cb.draw_series((0..steps).map(|i| {
            let a = lo + (hi - lo) * i as f64 / steps as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], colour_of((a + b) / 2.0).filled())
        }))
        .map_err(perr)?;
    }
    root.present().map_err(perr)?;
    Ok(())
}

/// Two-parameter sweep: heat maps of the violation rate and of the worst
/// margin over the grid (rows: the first key, columns: the second), each
/// with its colour bar; PNG at `png`, SVG at `svg` if given.
pub fn write_sweep_heatmap(png: &Path, svg: Option<&Path>, s: &SweepGrid<'_>) -> Result<()> {
    register_font();
    let (w, h) = (1700u32, 760u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    draw_sweep_heatmap(
        BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
        s,
    )?;
    save_rgb(png, &buf, w, h)?;
    if let Some(svg) = svg {
        let mut text = String::new();
        draw_sweep_heatmap(SVGBackend::with_string(&mut text, (w, h)).into_drawing_area(), s)?;
        std::fs::write(svg, text).map_err(|e| anyhow!("cannot write {}: {e}", svg.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_titles_cut_long_scenario_names() {
        let long = "é".repeat(1 << 20);
        let t = run_title(&long, "blf");
        assert_eq!(t.chars().count(), TITLE_CHARS + 1 + " (BLF)".len());
        assert!(t.ends_with("… (BLF)"));
        assert_eq!(run_title("paper-straight", "qlf"), "paper-straight (QLF)");
    }

    #[test]
    fn animation_plays_in_real_time_by_default() {
        // 20 s at 10 frames per second: 201 frames 10 cs apart.
        let (t, delay) = frame_times(20.0, Playback::default());
        assert_eq!((t.len(), delay), (201, 10));
        assert_eq!((t[0], t[200]), (0.0, 20.0));
        // Twice as fast: half as long.
        let (t, delay) = frame_times(20.0, Playback { fps: 10, speed: 2.0 });
        assert_eq!((t.len(), delay), (101, 10));
        // A long run keeps its duration with fewer frames per second.
        let (t, delay) = frame_times(1000.0, Playback::default());
        assert_eq!(t.len(), MAX_FRAMES);
        let played = delay as f64 / 100.0 * (t.len() - 1) as f64;
        assert!((played - 1000.0).abs() < 0.01 * 1000.0, "{played} s");
    }

    #[test]
    fn wilson_interval_brackets_the_rate_and_narrows_with_runs() {
        let (lo, hi) = wilson_interval(0, 20);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.1611).abs() < 1e-3, "{hi}");
        let (lo, hi) = wilson_interval(50, 100);
        assert!(
            lo < 0.5 && hi > 0.5 && (hi - lo - 0.192).abs() < 2e-3,
            "{lo} {hi}"
        );
        let (lo2, hi2) = wilson_interval(500, 1000);
        assert!(hi2 - lo2 < (hi - lo) / 3.0);
    }

    #[test]
    fn sweep_axes_carry_the_units_of_their_keys() {
        assert_eq!(key_desc("control.rate"), "control.rate (Hz)");
        assert_eq!(key_desc("edges.0.lower"), "edges.0.lower (m)");
        assert_eq!(key_desc("noise.target_velocity"), "noise.target_velocity (m/s)");
        assert_eq!(key_desc("control.formation_gain"), "control.formation_gain");
    }
}
