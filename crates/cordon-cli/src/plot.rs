//! Plots in the style of the paper's figures, drawn with plotters into
//! in-memory bitmaps and written as PNG (and an animated GIF). The font is
//! embedded (DejaVu Sans), so nothing needs to be installed.
//!
//! * distances: inter-agent distances with their bounds dashed in the same
//!   colour (Figs. 3a/b, 5a/b), and agent-target distances with the standoff
//!   radii dashed;
//! * trajectories: agent and target paths, initial formation dashed, final
//!   formation solid, the standoff circle about the initial (dashed) and the
//!   final (solid) target position (Figs. 3c/d, 5c/d);
//! * controls: command components and magnitudes against u_max (Figs. 4, 6).

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::series::DashedLineSeries;
use plotters::style::FontStyle;

use cordon_core::Vec2;

use crate::output::{PlotTrace, PLOT_AGENTS, PLOT_EDGES};
use crate::scenario::Scenario;

const FONT: &str = "sans-serif";
static FONT_ONCE: Once = Once::new();

fn register_font() {
    FONT_ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // The font is compiled in and known to parse; a failure here would
        // only lose text, never crash.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, bytes);
    });
}

fn perr<E: std::fmt::Display>(e: E) -> anyhow::Error {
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
// Data series are drawn one pixel wide: plotters renders thicker lines as
// polygons that spike on steep, noisy segments.

fn colour(i: usize) -> RGBColor {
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
}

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

fn time_range(trace: &PlotTrace) -> (f64, f64) {
    let t1 = trace.points.last().map_or(1.0, |p| p.t);
    (0.0, if t1 > 0.0 { t1 } else { 1.0 })
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn draw_labels<'a, 'b: 'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
) -> Result<()>
where
    X: Ranged,
    Y: Ranged,
{
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT, 15))
        .draw()
        .map_err(perr)
}

type TimeChart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart against time with the common style: caption, t axis in s, `y_desc`.
fn time_chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: String,
    t: (f64, f64),
    y: (f64, f64),
    y_desc: &str,
) -> Result<TimeChart<'a, 'b>> {
    styled_chart(area, caption, t, y, ("t (s)", y_desc), &|x: &f64| tick(*x))
}

/// A chart with the common style (caption, margins, fonts, light grid),
/// axis descriptions `x_desc`, `y_desc` and x tick labels from `x_label`.
fn styled_chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: String,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (x_desc, y_desc): (&str, &str),
    x_label: &dyn Fn(&f64) -> String,
) -> Result<TimeChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 22))
        .margin(12)
        .margin_right(36)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(x_label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(BLACK.mix(0.06))
        .draw()
        .map_err(perr)?;
    Ok(chart)
}

/// A line through `points` with a marker at each, and a legend entry.
fn marked_line<'a, 'b: 'a>(
    chart: &mut TimeChart<'a, 'b>,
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
fn data_line<'a, 'b: 'a>(
    chart: &mut TimeChart<'a, 'b>,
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
fn reference_line<'a, 'b: 'a>(
    chart: &mut TimeChart<'a, 'b>,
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

/// Draws the distances panels of one run into `area`.
pub fn draw_distances(area: &Area<'_>, run: &Run<'_>) -> Result<()> {
    register_font();
    let sc = run.scenario;
    let tr = run.trace;
    let (top, bottom) = area.split_vertically((area.dim_in_pixel().1 as f64 * 0.55) as u32);
    let (t0, t1) = time_range(tr);
    let edges = &sc.formation.edges()[..sc.formation.edges().len().min(PLOT_EDGES)];
    let many = sc.formation.edges().len() > PLOT_EDGES;

    if many {
        // Too many edges to tell apart: the smallest margin to a bound over
        // all of them, against the bound itself.
        let (y0, y1) = range(tr.points.iter().map(|p| p.min_margin).chain([0.0]), 0.08);
        let mut chart = time_chart(
            &top,
            format!(
                "{}: smallest margin to a bound over all {} edges",
                run.title,
                sc.formation.edges().len()
            ),
            (t0, t1),
            (y0, y1),
            "margin (m)",
        )?;
        let c = colour(0);
        data_line(
            &mut chart,
            tr.points.iter().map(|p| (p.t, p.min_margin)),
            c.to_rgba(),
            Some("min over edges of min(d - lower, upper - d)".into()),
        )?;
        reference_line(&mut chart, (t0, t1), 0.0, RED, 1, "a bound")?;
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        return draw_target_distances(&bottom, run, t0, t1);
    }

    // Inter-agent distances with bounds.
    let (y0, y1) = range(
        tr.points
            .iter()
            .flat_map(|p| p.edge_distances.iter().copied())
            .chain(edges.iter().flat_map(|e| [e.bounds.lower, e.bounds.upper])),
        0.05,
    );
    let mut chart = time_chart(
        &top,
        format!("{}: inter-agent distances", run.title),
        (t0, t1),
        (y0, y1),
        "distance (m)",
    )?;
    for (i, e) in edges.iter().enumerate() {
        let c = colour(i);
        let [a, b] = sc.edge_ids(e);
        data_line(
            &mut chart,
            tr.points.iter().map(|p| (p.t, p.edge_distances[i])),
            c.to_rgba(),
            Some(format!("d {a}-{b}")),
        )?;
        for bound in [e.bounds.lower, e.bounds.upper] {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(t0, bound), (t1, bound)],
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
        .label(if many {
            format!(
                "dashed: bounds (first {PLOT_EDGES} of {} edges)",
                sc.formation.edges().len()
            )
        } else {
            "dashed: lower/upper bounds".to_string()
        })
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK.stroke_width(1)));
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    draw_target_distances(&bottom, run, t0, t1)
}

/// Whether a formation is too large for per-agent legends and markers.
fn crowded(sc: &Scenario) -> bool {
    sc.formation.len() > 12
}

fn draw_target_distances(bottom: &Area<'_>, run: &Run<'_>, t0: f64, t1: f64) -> Result<()> {
    let sc = run.scenario;
    let tr = run.trace;
    // Agent-target distances with standoff radii.
    let na = sc.formation.len().min(PLOT_AGENTS);
    let (y0, y1) = range(
        tr.points
            .iter()
            .flat_map(|p| p.target_distances.iter().copied())
            .chain(sc.formation.standoffs()[..na].iter().copied())
            // Show the target itself (0) unless the radii dwarf the motion.
            .chain(
                (sc.formation.standoffs()[..na].iter().copied().fold(0.0, f64::max) < 50.0).then_some(0.0),
            ),
        0.05,
    );
    let mut chart = time_chart(
        bottom,
        if crowded(sc) {
            format!("{}: agent-target distances (first {na} agents)", run.title)
        } else {
            format!("{}: agent-target distances", run.title)
        },
        (t0, t1),
        (y0, y1),
        "distance to target (m)",
    )?;
    for k in 0..na {
        let c = colour(k);
        data_line(
            &mut chart,
            tr.points.iter().map(|p| (p.t, p.target_distances[k])),
            c.to_rgba(),
            (!crowded(sc)).then(|| format!("d {}-T", sc.agent_ids[k])),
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
    if !crowded(sc) {
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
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

/// Draws the trajectory plot of one run into `area`.
pub fn draw_trajectories(area: &Area<'_>, run: &Run<'_>) -> Result<()> {
    register_font();
    let sc = run.scenario;
    let tr = run.trace;
    let na = sc.formation.len().min(PLOT_AGENTS);
    let r_max = sc.formation.standoffs().iter().copied().fold(0.0, f64::max);
    let start_target = tr.points.first().map_or(Vec2::zeros(), |p| p.target);
    let pts = tr
        .points
        .iter()
        .flat_map(|p| p.positions.iter().copied().chain(std::iter::once(p.target)))
        .chain(tr.initial.iter().copied())
        .chain(tr.last.iter().copied())
        .chain(
            circle_points(start_target, r_max)
                .into_iter()
                .map(|(x, y)| Vec2::new(x, y)),
        )
        .chain(
            circle_points(tr.last_target, r_max)
                .into_iter()
                .map(|(x, y)| Vec2::new(x, y)),
        );
    let (w, h) = area.dim_in_pixel();
    let ((x0, x1), (y0, y1)) = equal_aspect(pts, (w as f64 - 90.0).max(10.0), (h as f64 - 100.0).max(10.0));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: trajectories", run.title), (FONT, 22))
        .margin(14)
        .margin_right(30)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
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
        .label("target T path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], TARGET.stroke_width(1)));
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
        .label(format!("standoff circle R = {} m (start dashed)", tick(r_max)))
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
    if sc.formation.len() <= 12 {
        chart
            .draw_series(
                tr.last
                    .iter()
                    .zip(&sc.agent_ids)
                    .map(|(p, id)| Text::new(id.clone(), (p[0], p[1]), (FONT, 15).into_font().color(&BLACK))),
            )
            .map_err(perr)?;
    }
    draw_labels(&mut chart, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// Draws the controls panels of one run into `area`.
pub fn draw_controls(area: &Area<'_>, run: &Run<'_>) -> Result<()> {
    register_font();
    let sc = run.scenario;
    let tr = run.trace;
    let na = sc.formation.len().min(PLOT_AGENTS);
    let (t0, t1) = time_range(tr);
    let umax = sc.control.max_speed;
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    // Components. The last instant's command is not applied; leave it out.
    let applied = &tr.points[..tr.points.len().saturating_sub(1).max(1.min(tr.points.len()))];
    let (y0, y1) = range(
        applied
            .iter()
            .flat_map(|p| p.commands.iter().flat_map(|u| [u[0], u[1]])),
        0.05,
    );
    let mut chart = time_chart(
        &top,
        format!("{}: command components", run.title),
        (t0, t1),
        (y0, y1),
        "u (m/s)",
    )?;
    for k in 0..na {
        let c = colour(k);
        let id = &sc.agent_ids[k];
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.commands[k][0])),
            c.to_rgba(),
            (!crowded(sc)).then(|| format!("{id} u_x")),
        )?;
        // u_y as a lighter solid line: long dashed series of many short
        // segments render with stray strokes in plotters.
        let light = c.mix(0.45);
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.commands[k][1])),
            light.to_rgba(),
            (!crowded(sc)).then(|| format!("{id} u_y (light)")),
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
    let mut chart = time_chart(
        &bottom,
        format!("{}: command magnitude", run.title),
        (t0, t1),
        (0.0, umax * 1.12),
        "|u| (m/s)",
    )?;
    for k in 0..na {
        let c = colour(k);
        data_line(
            &mut chart,
            applied.iter().map(|p| (p.t, p.commands[k].norm())),
            c.to_rgba(),
            (!crowded(sc)).then(|| format!("|u| {}", sc.agent_ids[k])),
        )?;
    }
    reference_line(&mut chart, (t0, t1), umax, RED, 1, format!("u_max = {umax} m/s"))?;
    draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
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
}

impl Figure {
    /// File stem.
    pub fn name(self) -> &'static str {
        match self {
            Figure::Distances => "distances",
            Figure::Trajectories => "trajectories",
            Figure::Controls => "controls",
        }
    }

    fn size(self) -> (u32, u32) {
        match self {
            Figure::Distances => (1200, 1000),
            Figure::Trajectories => (1000, 900),
            Figure::Controls => (1200, 1000),
        }
    }

    fn draw(self, area: &Area<'_>, run: &Run<'_>) -> Result<()> {
        match self {
            Figure::Distances => draw_distances(area, run),
            Figure::Trajectories => draw_trajectories(area, run),
            Figure::Controls => draw_controls(area, run),
        }
    }
}

/// Renders `runs` side by side (one for a run, two for a comparison) and
/// writes a PNG at `path` (any file name; the format is always PNG).
pub fn write_png(path: &Path, figure: Figure, runs: &[Run<'_>]) -> Result<()> {
    let (w1, h) = figure.size();
    let w = w1 * runs.len().max(1) as u32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let panels = root.split_evenly((1, runs.len().max(1)));
        for (area, run) in panels.iter().zip(runs) {
            figure.draw(area, run)?;
        }
        root.present().map_err(perr)?;
    }
    save_rgb(path, &buf, w, h)
}

/// Writes an animated GIF of the formation moving: agents, their recent
/// paths, the formation's edges, the target and its standoff circle.
/// `frames` frames at `delay_ms` each.
pub fn write_gif(path: &Path, run: &Run<'_>, frames: usize, delay_ms: u32) -> Result<()> {
    register_font();
    let sc = run.scenario;
    let tr = run.trace;
    if tr.points.is_empty() {
        return Err(anyhow!("nothing was recorded to animate"));
    }
    let (w, h) = (640u32, 640u32);
    let na = sc.formation.len().min(PLOT_AGENTS);
    let r_max = sc.formation.standoffs().iter().copied().fold(0.0, f64::max);
    let pts = tr
        .points
        .iter()
        .flat_map(|p| {
            p.positions.iter().copied().chain(
                circle_points(p.target, r_max)
                    .into_iter()
                    .map(|(x, y)| Vec2::new(x, y)),
            )
        })
        .chain(tr.initial.iter().copied())
        .chain(tr.last.iter().copied());
    let ((x0, x1), (y0, y1)) = equal_aspect(pts, w as f64 - 80.0, h as f64 - 90.0);
    let root = BitMapBackend::gif(path, (w, h), delay_ms)
        .map_err(perr)?
        .into_drawing_area();
    let n = tr.points.len();
    let frames = frames.clamp(1, n);
    let grey = RGBColor(90, 90, 90);
    // Edges between the plotted agents only (all agents for small formations).
    let drawn_edges: Vec<(usize, usize)> = sc
        .formation
        .edges()
        .iter()
        .filter(|e| e.a < na && e.b < na)
        .map(|e| (e.a, e.b))
        .collect();
    for f in 0..frames {
        let i = if frames == 1 {
            n - 1
        } else {
            f * (n - 1) / (frames - 1)
        };
        let p = &tr.points[i];
        root.fill(&WHITE).map_err(perr)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{}   t = {:.1} s", run.title, p.t), (FONT, 22))
            .margin(12)
            .margin_right(36)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(perr)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style((FONT, 14))
            .light_line_style(BLACK.mix(0.05))
            .draw()
            .map_err(perr)?;
        chart
            .draw_series(LineSeries::new(
                tr.points[..=i].iter().map(|q| (q.target[0], q.target[1])),
                TARGET.mix(0.5),
            ))
            .map_err(perr)?;
        chart
            .draw_series(DashedLineSeries::new(
                circle_points(p.target, r_max),
                6,
                4,
                TARGET.stroke_width(1),
            ))
            .map_err(perr)?;
        for k in 0..na {
            let c = colour(k);
            let from = i.saturating_sub(n / 8);
            chart
                .draw_series(LineSeries::new(
                    tr.points[from..=i]
                        .iter()
                        .map(|q| (q.positions[k][0], q.positions[k][1])),
                    c.mix(0.6).stroke_width(2),
                ))
                .map_err(perr)?;
        }
        for &(a, b) in &drawn_edges {
            chart
                .draw_series(LineSeries::new(
                    vec![
                        (p.positions[a][0], p.positions[a][1]),
                        (p.positions[b][0], p.positions[b][1]),
                    ],
                    grey.stroke_width(1),
                ))
                .map_err(perr)?;
        }
        chart
            .draw_series(
                (0..na).map(|k| Circle::new((p.positions[k][0], p.positions[k][1]), 6, colour(k).filled())),
            )
            .map_err(perr)?;
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (p.target[0], p.target[1]),
                9,
                TARGET.filled(),
            )))
            .map_err(perr)?;
        root.present().map_err(perr)?;
    }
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

fn save_rgb(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<()> {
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

/// One-parameter sweep: violation and order-change rates, and the worst and
/// median margins, against the parameter. `rates[i] = (violation rate,
/// order-changed rate, worst margin)`.
pub fn write_sweep_line(
    path: &Path,
    name: &str,
    key: &str,
    values: &[String],
    rates: &[(f64, f64, f64)],
    medians: &[f64],
    runs: usize,
) -> Result<()> {
    register_font();
    let name = &short_name(name);
    let (w, h) = (1100u32, 900u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let (top, bottom) = root.split_vertically(h / 2);
        let (xs, numeric) = sweep_positions(values);
        let (x0, x1) = range(xs.iter().copied(), 0.05);
        let labels = values.to_vec();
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
        let mut order: Vec<usize> = (0..xs.len()).collect();
        order.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
        let mut chart = styled_chart(
            &top,
            format!("{name}: {runs} seeds per value"),
            (x0, x1),
            (-0.02, 1.05),
            (key, "fraction of runs"),
            &fmt,
        )?;
        let line = |vals: Vec<f64>| order.iter().map(|&i| (xs[i], vals[i])).collect::<Vec<_>>();
        marked_line(
            &mut chart,
            line(rates.iter().map(|r| r.0).collect()),
            PALETTE[3],
            "bounds violated",
        )?;
        marked_line(
            &mut chart,
            line(rates.iter().map(|r| r.1).collect()),
            PALETTE[0],
            "cyclic order changed",
        )?;
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        let (y0, y1) = range(
            rates
                .iter()
                .map(|r| r.2)
                .chain(medians.iter().copied())
                .chain([0.0]),
            0.08,
        );
        let mut chart = styled_chart(
            &bottom,
            format!("{name}: margin to the nearest bound"),
            (x0, x1),
            (y0, y1),
            (key, "margin (m)"),
            &fmt,
        )?;
        reference_line(&mut chart, (x0, x1), 0.0, RED, 1, "a bound (margin 0)")?;
        marked_line(
            &mut chart,
            line(rates.iter().map(|r| r.2).collect()),
            PALETTE[3],
            "worst run",
        )?;
        marked_line(&mut chart, line(medians.to_vec()), PALETTE[2], "median run")?;
        draw_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        root.present().map_err(perr)?;
    }
    save_rgb(path, &buf, w, h)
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

/// Two-parameter sweep: heat maps of the violation rate and of the worst
/// margin over the grid (rows: the first key, columns: the second).
pub fn write_sweep_heatmap(
    path: &Path,
    name: &str,
    (rows, cols): (&crate::sweep::Axis, &crate::sweep::Axis),
    rates: &[(f64, f64, f64)],
    runs: usize,
) -> Result<()> {
    register_font();
    let name = &short_name(name);
    let (w, h) = (1500u32, 720u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let panels = root.split_evenly((1, 2));
        let (nr, nc) = (rows.values.len(), cols.values.len());
        let margins: Vec<f64> = rates.iter().map(|r| r.2).collect();
        let (mlo, mhi) = range(margins.iter().copied(), 0.0);
        let maps: [(&str, Vec<f64>, f64, f64, bool); 2] = [
            (
                "bounds-violation rate",
                rates.iter().map(|r| r.0).collect(),
                0.0,
                1.0,
                false,
            ),
            ("worst margin to a bound (m)", margins.clone(), mlo, mhi, true),
        ];
        for (area, (title, vals, lo, hi, invert)) in panels.iter().zip(maps.iter()) {
            let rl = rows.values.clone();
            let cl = cols.values.clone();
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name}: {title}, {runs} seeds per cell"), (FONT, 20))
                .margin(16)
                .x_label_area_size(50)
                .y_label_area_size(90)
                .build_cartesian_2d(-0.5..nc as f64 - 0.5, -0.5..nr as f64 - 0.5)
                .map_err(perr)?;
            let xf = move |x: &f64| cl.get(x.round() as usize).cloned().unwrap_or_default();
            let yf = move |y: &f64| rl.get(y.round() as usize).cloned().unwrap_or_default();
            chart
                .configure_mesh()
                .disable_mesh()
                .x_labels(nc.max(2))
                .y_labels(nr.max(2))
                .x_desc(cols.key.as_str())
                .y_desc(rows.key.as_str())
                .x_label_formatter(&xf)
                .y_label_formatter(&yf)
                .label_style((FONT, 15))
                .axis_desc_style((FONT, 17))
                .draw()
                .map_err(perr)?;
            for r in 0..nr {
                for c in 0..nc {
                    let v = vals[r * nc + c];
                    // Margins: small (dangerous) is hot.
                    let col = if *invert {
                        heat(hi - v + lo, *lo, *hi)
                    } else {
                        heat(v, *lo, *hi)
                    };
                    let (x, y) = (c as f64, r as f64);
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                            col.filled(),
                        )))
                        .map_err(perr)?;
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                            WHITE.stroke_width(1),
                        )))
                        .map_err(perr)?;
                    let text = if *invert {
                        format!("{v:.3}")
                    } else {
                        format!("{:.0}%", 100.0 * v)
                    };
                    chart
                        .draw_series(std::iter::once(Text::new(
                            text,
                            (x - 0.18, y + 0.05),
                            (FONT, 16).into_font().color(&BLACK),
                        )))
                        .map_err(perr)?;
                }
            }
        }
        root.present().map_err(perr)?;
    }
    save_rgb(path, &buf, w, h)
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
}
