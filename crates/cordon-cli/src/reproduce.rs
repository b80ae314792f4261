//! `cordon vehicle step` and `cordon reproduce tables`: the vehicle model's
//! step response, and the paper's Tables 1-3 on it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use cordon_vehicle::airframe::Airframe;
use cordon_vehicle::autopilot::Px4Params;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::outcome::{Convergence, Outcome};
use cordon_vehicle::step::{velocity_step, StepResponse};
use plotters::prelude::*;
use serde::Serialize;

use crate::app::{self, AppError};
use crate::plot::{colour, perr, register_font, save_rgb, FONT};
use crate::scenario::{LawKind, Overrides};
use crate::staging::{check_out_dir, Staging, RUN_FILES};

/// Options of `cordon vehicle step`.
pub struct StepArgs {
    /// Built-in airframe.
    pub model: String,
    /// `VX,VY,VZ` (m/s, ENU).
    pub velocity: String,
    /// Output directory.
    pub out: PathBuf,
    /// Seconds after the step.
    pub duration: f64,
    /// Physics rate (Hz).
    pub physics_rate: f64,
}

/// The names `cordon vehicle step` writes.
pub const STEP_FILES: &[&str] = &["step.json", "step.png"];

fn parse_velocity(s: &str) -> Result<Vec3, AppError> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || {
        AppError::Input(format!(
            "--velocity {s}: expected three numbers VX,VY,VZ (m/s, ENU)"
        ))
    };
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut v = [0.0; 3];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = p.parse::<f64>().map_err(|_| bad())?;
        if !x.is_finite() {
            return Err(bad());
        }
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

#[derive(Serialize)]
struct StepJson<'a> {
    model: &'a str,
    setpoint: [f64; 3],
    rise_time: Option<f64>,
    overshoot: f64,
    settling_time: f64,
    steady_state_error: f64,
    hover_thrust: f64,
    hover_command: f64,
    physics_rate: f64,
}

/// `cordon vehicle step`.
pub fn step(args: &StepArgs) -> Result<(), AppError> {
    let airframe = Airframe::builtin(&args.model).ok_or_else(|| {
        AppError::Input(format!(
            "--model {}: unknown model (built in: {})",
            args.model,
            Airframe::BUILTIN.join(", ")
        ))
    })?;
    let sp = parse_velocity(&args.velocity)?;
    let params = Px4Params::for_airframe(&airframe);
    let (xy, z) = (sp.xy().norm(), sp.z);
    if xy > params.MPC_XY_VEL_MAX
        || z > params.MPC_Z_VEL_MAX_UP
        || -z > params.MPC_Z_VEL_MAX_DN
        || sp.norm() == 0.0
    {
        return Err(AppError::Input(format!(
            "--velocity {}: must be non-zero, at most MPC_XY_VEL_MAX = {} m/s horizontally, MPC_Z_VEL_MAX_UP = {} up and MPC_Z_VEL_MAX_DN = {} down",
            args.velocity, params.MPC_XY_VEL_MAX, params.MPC_Z_VEL_MAX_UP, params.MPC_Z_VEL_MAX_DN
        )));
    }
    if !(args.duration.is_finite() && args.duration >= 1.0 && args.duration <= 600.0) {
        return Err(AppError::Input("--duration must be in [1, 600] s".into()));
    }
    if !(args.physics_rate.is_finite() && (100.0..=20_000.0).contains(&args.physics_rate)) {
        return Err(AppError::Input(
            "--physics-rate must be in [100, 20000] Hz".into(),
        ));
    }
    check_out_dir(&args.out, STEP_FILES).map_err(AppError::Input)?;
    let r = velocity_step(&airframe, &params, sp, 4.0, 3.0, args.duration, args.physics_rate);
    let mut stage = Staging::new(&args.out, STEP_FILES)?;
    let json = StepJson {
        model: &airframe.name,
        setpoint: [sp.x, sp.y, sp.z],
        rise_time: r.rise_time,
        overshoot: r.overshoot,
        settling_time: r.settling_time,
        steady_state_error: r.steady_state_error,
        hover_thrust: r.hover_thrust,
        hover_command: r.hover_command,
        physics_rate: args.physics_rate,
    };
    let mut text = serde_json::to_string_pretty(&json).context("cannot encode step.json")?;
    text.push('\n');
    stage.write("step.json", text.as_bytes())?;
    let p = stage.path("step.png");
    write_step_png(&p, &airframe.name, &r)?;
    stage.commit()?;
    let f = |v: Option<f64>| v.map_or("never".to_string(), |v| format!("{v:.3} s"));
    outln!(
        "{}: step to ({}, {}, {}) m/s from hover: rise {}, overshoot {:.1} %, settling {:.3} s, steady-state error {:.2} %, hover thrust {:.3} of full (command {:.3})",
        airframe.name,
        sp.x,
        sp.y,
        sp.z,
        f(r.rise_time),
        100.0 * r.overshoot,
        r.settling_time,
        100.0 * r.steady_state_error,
        r.hover_thrust,
        r.hover_command
    )?;
    outln!("  wrote {}: step.json, step.png", args.out.display())?;
    Ok(())
}

fn write_step_png(path: &Path, name: &str, r: &StepResponse) -> Result<()> {
    register_font();
    let (w, h) = (1000u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let (top, bottom) = root.split_vertically(440);
        let t1 = r.samples.last().map_or(1.0, |s| s.t);
        let vmax = r
            .samples
            .iter()
            .flat_map(|s| s.velocity.iter().map(|v| v.abs()))
            .fold(r.setpoint.amax(), f64::max)
            * 1.15;
        let mut c = ChartBuilder::on(&top)
            .caption(format!("{name}: velocity step from hover"), (FONT, 24))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t1, -vmax..vmax)
            .map_err(perr)?;
        c.configure_mesh()
            .x_desc("time from the step (s)")
            .y_desc("velocity (m/s)")
            .label_style((FONT, 16))
            .draw()
            .map_err(perr)?;
        for (i, axis) in ["x (east)", "y (north)", "z (up)"].iter().enumerate() {
            let col = colour(i);
            c.draw_series(LineSeries::new(
                r.samples.iter().map(|s| (s.t, s.velocity[i])),
                col,
            ))
            .map_err(perr)?
            .label(format!("v_{axis}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
            let sp = r.setpoint[i];
            c.draw_series(DashedLineSeries::new(vec![(0.0, sp), (t1, sp)], 6, 4, col.into()))
                .map_err(perr)?;
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .draw()
            .map_err(perr)?;
        let tmax = r.samples.iter().map(|s| s.thrust).fold(r.hover_command, f64::max) * 1.2;
        let mut c2 = ChartBuilder::on(&bottom)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t1, 0.0..tmax)
            .map_err(perr)?;
        c2.configure_mesh()
            .x_desc("time from the step (s)")
            .y_desc("thrust setpoint (normalised)")
            .label_style((FONT, 16))
            .draw()
            .map_err(perr)?;
        c2.draw_series(LineSeries::new(
            r.samples.iter().map(|s| (s.t, s.thrust)),
            colour(3),
        ))
        .map_err(perr)?
        .label("collective thrust")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour(3)));
        c2.draw_series(DashedLineSeries::new(
            vec![(0.0, r.hover_command), (t1, r.hover_command)],
            6,
            4,
            BLACK.into(),
        ))
        .map_err(perr)?
        .label("hover (MPC_THR_HOVER)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        c2.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .draw()
            .map_err(perr)?;
        root.present().map_err(perr)?;
    }
    save_rgb(path, &buf, w, h)
}

/// What the paper observed for a row, as checkable claims.
struct Claim {
    within_bounds: bool,
    /// Expected convergence: fast, slow (the paper's "slow" or "very slow"), or none.
    convergence: Convergence,
    /// The paper says it oscillates about the standoff.
    oscillates: bool,
    text: &'static str,
}

/// Standoff oscillation (m) at or above which a row "oscillates".
pub const OSCILLATION: f64 = 0.05;

const ROWS: &[(u8, u8, Claim)] = &[
    (1, 1, Claim { within_bounds: true, convergence: Convergence::Fast, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, fast convergence to desired distances" }),
    (1, 2, Claim { within_bounds: true, convergence: Convergence::Fast, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, fast convergence to desired distances" }),
    (1, 3, Claim { within_bounds: false, convergence: Convergence::None, oscillates: false, text: "System does not stay within bounds, does not converge to the desired distances" }),
    (1, 4, Claim { within_bounds: true, convergence: Convergence::Slow, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, converges to the desired distances slowly due to the reduced gains" }),
    (2, 1, Claim { within_bounds: true, convergence: Convergence::Fast, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, fast convergence to desired distances" }),
    (2, 2, Claim { within_bounds: true, convergence: Convergence::Slow, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, very slow convergence to desired distances" }),
    (2, 3, Claim { within_bounds: true, convergence: Convergence::Fast, oscillates: true, text: "System exhibits oscillatory behaviour about the desired target-hex position, while maintaining inter-hex distances" }),
    (2, 4, Claim { within_bounds: true, convergence: Convergence::Slow, oscillates: true, text: "System exhibits oscillatory behaviour about the desired target-hex position, very slow convergence to desired distances" }),
    (3, 1, Claim { within_bounds: true, convergence: Convergence::Fast, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, fast convergence to desired distances" }),
    (3, 2, Claim { within_bounds: true, convergence: Convergence::Slow, oscillates: false, text: "Inter-hexa-rotor distance stays within bounds, slow convergence to desired distances" }),
    (3, 3, Claim { within_bounds: true, convergence: Convergence::Fast, oscillates: true, text: "System exhibits oscillatory behaviour about the desired target-hex position, while maintaining inter-hex distances" }),
    (3, 4, Claim { within_bounds: true, convergence: Convergence::Slow, oscillates: true, text: "System exhibits oscillatory behaviour about the desired target-hex position, slow convergence to inter-hex distances" }),
];

#[derive(Serialize)]
struct RowJson {
    table: u8,
    case: u8,
    law: &'static str,
    outcome: serde_json::Value,
    paper: &'static str,
    agrees: bool,
    disagreements: Vec<String>,
}

fn check(claim: &Claim, o: &Outcome) -> Vec<String> {
    let mut d = Vec::new();
    if o.within_bounds != claim.within_bounds {
        d.push(format!(
            "bounds {} where the paper's were {}",
            if o.within_bounds { "kept" } else { "left" },
            if claim.within_bounds { "kept" } else { "left" }
        ));
    }
    if o.convergence != claim.convergence {
        d.push(format!(
            "convergence {} where the paper's was {}",
            o.convergence.as_str(),
            claim.convergence.as_str()
        ));
    }
    if claim.oscillates && o.standoff_oscillation < OSCILLATION {
        d.push(format!(
            "standoff oscillation {:.3} m, below the {OSCILLATION} m that counts as oscillating",
            o.standoff_oscillation
        ));
    }
    d
}

/// The names `cordon reproduce tables` writes at the top of its directory.
pub const TABLE_FILES: &[&str] = &["tables.md", "tables.json", PAPER_FIGURE_PNG, PAPER_FIGURE_SVG];

/// Fig. ROS_sim's six panels: Table 1 case 4 under BLF beside QLF.
const PAPER_FIGURE_PNG: &str = "table1-case4-blf-vs-qlf.png";
const PAPER_FIGURE_SVG: &str = "table1-case4-blf-vs-qlf.svg";

/// The relative names `cordon reproduce tables` owns: its tables and each
/// row's run in its own directory.
pub fn table_names() -> Vec<String> {
    let mut v: Vec<String> = TABLE_FILES.iter().map(|s| s.to_string()).collect();
    let mut dirs: Vec<String> = ROWS.iter().map(|(t, c, _)| format!("table{t}-case{c}")).collect();
    dirs.push("table1-case4-qlf".into());
    for d in dirs {
        v.extend(RUN_FILES.iter().map(|f| format!("{d}/{f}")));
    }
    v
}

/// `cordon reproduce tables`: every file staged and moved into place only
/// once all rows have run.
pub fn tables(out: &Path, quiet: bool) -> Result<(), AppError> {
    let owned = table_names();
    check_out_dir(out, &owned).map_err(AppError::Input)?;
    // Validate every row first.
    let mut rows = Vec::new();
    for (t, c, claim) in ROWS {
        let name = format!("table{t}-case{c}");
        let sc = app::load(&name, &Overrides::default())?;
        rows.push((*t, *c, claim, name, sc));
    }
    let qlf = app::load(
        "table1-case4",
        &Overrides {
            law: Some(LawKind::Qlf),
            ..Overrides::default()
        },
    )?;
    let mut stage = Staging::new(out, &owned)?;
    let mut json = Vec::new();
    let mut md = String::new();
    let _ = writeln!(md, "# The paper's Tables 1-3 on cordon's hexarotors\n");
    let _ = writeln!(
        md,
        "Two Typhoon H480 hexarotors (PX4's Gazebo model), a PX4-like autopilot, lidar and gimbal camera per vehicle, the law at 60 Hz with u_max = 1 m/s; each row runs 200 s after take-off and hover. Times from the law's start.\n"
    );
    let _ = writeln!(
        md,
        "| row | law | within bounds | settle (s) | standoff settle (s) | convergence | standoff oscillation (m) | paper | agrees |\n|---|---|---|---|---|---|---|---|---|"
    );
    let fmt_t = |v: Option<f64>| v.map_or("never".to_string(), |v| format!("{v:.1}"));
    let mut blf_case4_settle = None;
    let mut blf_case4_trace = None;
    for (t, c, claim, name, sc) in &rows {
        let (_, trace, vehicle) = app::run_vehicle_into(sc, &mut stage, &format!("{name}/"))?;
        let o = vehicle.outcome;
        if (*t, *c) == (1, 4) {
            blf_case4_settle = Some(o.settle_time);
            blf_case4_trace = Some((trace, sc));
        }
        let d = check(claim, &o);
        let agrees = d.is_empty();
        let _ = writeln!(
            md,
            "| Table {t} case {c} | BLF | {} | {} | {} | {} | {:.3} | {} | {} |",
            if o.within_bounds { "yes" } else { "no" },
            fmt_t(o.settle_time),
            fmt_t(o.standoff_settle_time),
            o.convergence.as_str(),
            o.standoff_oscillation,
            claim.text,
            if agrees {
                "yes".to_string()
            } else {
                format!("no: {}", d.join("; "))
            }
        );
        json.push(RowJson {
            table: *t,
            case: *c,
            law: "blf",
            outcome: crate::vehicle::outcome_json(&o),
            paper: claim.text,
            agrees,
            disagreements: d,
        });
        if !quiet {
            outln!(
                "{name}: {}",
                if agrees {
                    "agrees with the paper"
                } else {
                    "differs from the paper"
                }
            )?;
        }
    }
    // BLF beside QLF on Table 1 case 4 (Fig. ROS_sim).
    let (_, qlf_trace, vq) = app::run_vehicle_into(&qlf, &mut stage, "table1-case4-qlf/")?;
    let oq = vq.outcome;
    if let Some((blf_trace, blf_sc)) = &blf_case4_trace {
        let runs = [
            crate::plot::Run {
                title: "Table 1 case 4, BLF".into(),
                scenario: blf_sc,
                trace: blf_trace,
                order_changed_at: None,
            },
            crate::plot::Run {
                title: "Table 1 case 4, QLF".into(),
                scenario: &qlf,
                trace: &qlf_trace,
                order_changed_at: None,
            },
        ];
        crate::plot::write_paper_panels(
            &stage.path(PAPER_FIGURE_PNG),
            Some(&stage.path(PAPER_FIGURE_SVG)),
            &runs,
        )?;
    }
    let slower = match (blf_case4_settle.flatten(), oq.settle_time) {
        (Some(b), Some(q)) => q > b,
        (Some(_), None) => true,
        _ => false,
    };
    let text = "BLF-control keeps the bounds and converges faster to the desired 0.85 m than QLF-control with the same gains (Fig. ROS_sim)";
    let d = if slower {
        Vec::new()
    } else {
        vec!["QLF settled no later than BLF".to_string()]
    };
    let _ = writeln!(
        md,
        "| Table 1 case 4 | QLF | {} | {} | {} | {} | {:.3} | {} | {} |",
        if oq.within_bounds { "yes" } else { "no" },
        fmt_t(oq.settle_time),
        fmt_t(oq.standoff_settle_time),
        oq.convergence.as_str(),
        oq.standoff_oscillation,
        text,
        if d.is_empty() {
            "yes".to_string()
        } else {
            format!("no: {}", d.join("; "))
        }
    );
    json.push(RowJson {
        table: 1,
        case: 4,
        law: "qlf",
        outcome: crate::vehicle::outcome_json(&oq),
        paper: text,
        agrees: d.is_empty(),
        disagreements: d,
    });
    let _ = writeln!(
        md,
        "\nEach row's run (summary.json, timeseries.csv, distances.png, controls.png, trajectories.png) is in its own directory; table1-case4-qlf is the QLF run of Fig. ROS_sim, and {PAPER_FIGURE_PNG} is that figure's six panels, BLF beside QLF: actual and estimated inter-vehicle distances with the bounds, vehicle-target distances, command components and magnitude. Settling: every edge within 5 % of its bound width of its desired distance, every agent within 5 % of its standoff; fast up to 60 s. A row oscillates when its peak-to-peak standoff error over the last third of the run is {OSCILLATION} m or more."
    );
    let mut js = serde_json::to_string_pretty(&json).context("cannot encode tables.json")?;
    js.push('\n');
    stage.write("tables.json", js.as_bytes())?;
    stage.write("tables.md", md.as_bytes())?;
    stage.commit()?;
    if !quiet {
        out!("{md}")?;
        outln!(
            "wrote {}: tables.md, tables.json and one directory per row",
            out.display()
        )?;
    }
    Ok(())
}
