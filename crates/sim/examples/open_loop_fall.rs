//! Open-loop fall of the 7-DOF ballbot with both arms raised forward (shoulder flexion
//! `left_j1 = right_j1 = pi/2`, arm joints locked: a rigid robot), from a 0.01 rad forward
//! lean, with no input: without a payload and with 10 kg held in both hands. Each run stops at
//! the simulator's fall detection (20 deg tilt, the default `fall_angle`) or at 5 s. Writes
//! `crates/sim/open_loop_fall.png` (lean angle and ball position against time, both cases)
//! and prints the two fall times.
//!
//! Run: `cargo run -p ballbot-sim --release --example open_loop_fall [-- OUTPUT.png]`.
//!
//! The text is drawn with plotters' `ab_glyph` backend from the font shipped in
//! `assets/` at the repository root (a subset of DejaVu Sans), so the example needs no system font.

use std::error::Error;
use std::f64::consts::FRAC_PI_2;
use std::path::PathBuf;

use ballbot_sim::plant::{ARM0, BALL_X, LEAN_X};
use ballbot_sim::{Attachment, Payload, Sim, SimConfig, Variant};
use plotters::prelude::*;
use plotters::style::register_font;

const FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans-subset.ttf");
const T_END: f64 = 5.0;

/// One run: the time, lean x (deg) and ball x (m) at every step, and the fall time.
struct Run {
    label: String,
    t: Vec<f64>,
    lean_deg: Vec<f64>,
    ball_x: Vec<f64>,
    fall_time: Option<f64>,
}

fn simulate(payload_kg: f64) -> Result<Run, Box<dyn Error>> {
    let mut sim = Sim::new(SimConfig::new(Variant::SevenDof))?;
    let n = sim.nv();
    let arm_dof = Variant::SevenDof.arm_dof();
    let mut q = vec![0.0; n];
    q[LEAN_X] = 0.01;
    q[ARM0] = FRAC_PI_2; // left_j1: shoulder flexion, arm forward
    q[ARM0 + arm_dof] = FRAC_PI_2; // right_j1
    for i in ARM0..n {
        sim.set_locked(i, true)?;
    }
    sim.reset(Some(&q), None)?;
    if payload_kg > 0.0 {
        sim.add_payload(Attachment::BothHands, Payload::point(payload_kg))?;
    }
    let u = vec![0.0; sim.nu()];
    let label = if payload_kg > 0.0 { format!("{payload_kg:.0} kg in both hands") } else { "no payload".to_owned() };
    let mut run = Run { label, t: Vec::new(), lean_deg: Vec::new(), ball_x: Vec::new(), fall_time: None };
    let mut record = |s: &ballbot_sim::SimState| {
        run.t.push(s.t);
        run.lean_deg.push(s.q[LEAN_X].to_degrees());
        run.ball_x.push(s.q[BALL_X]);
    };
    record(sim.state());
    while sim.state().t < T_END - 0.5 * sim.dt() {
        let s = sim.step(&u)?;
        record(s);
        if s.fell {
            break;
        }
    }
    run.fall_time = sim.state().fall_time;
    Ok(run)
}

/// A tick label with no more decimals than it needs ("0.05", "0.1", "20", never "-0").
fn tick(x: &f64) -> String {
    let s = format!("{:.3}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

/// Every `stride`-th sample and the last one (thick lines through 1 ms samples look jagged).
fn decimate(t: &[f64], y: &[f64], stride: usize) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = t.iter().copied().zip(y.iter().copied()).step_by(stride).collect();
    if let (Some(&tl), Some(&yl)) = (t.last(), y.last()) {
        if out.last().map(|p| p.0) != Some(tl) {
            out.push((tl, yl));
        }
    }
    out
}

fn plot(runs: &[Run], fall_deg: f64, path: &PathBuf) -> Result<(), Box<dyn Error>> {
    register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "the shipped font does not parse")?;
    let root = BitMapBackend::new(path, (1200, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(60);
    title.draw(&Text::new(
        "Open-loop fall of the 7-DOF ballbot (no input), arms raised forward and rigid, from 0.01 rad lean",
        (60, 22),
        ("sans-serif", 26).into_font(),
    ))?;
    let panels = body.split_evenly((2, 1));
    let t_max = runs.iter().filter_map(|r| r.t.last().copied()).fold(0.0, f64::max);
    let t_axis = (t_max * 10.0).ceil() / 10.0;
    let colours = [RGBColor(0, 90, 181), RGBColor(220, 50, 32)];
    let style = |k: usize| ShapeStyle { color: colours[k % 2].to_rgba(), filled: false, stroke_width: 3 };
    let grey = ShapeStyle { color: RGBColor(90, 90, 90).to_rgba(), filled: false, stroke_width: 2 };

    type Pick = fn(&Run) -> &[f64];
    let series: [(&str, Pick, &str, SeriesLabelPosition); 2] = [
        ("lean angle (deg)", |r| &r.lean_deg, "(a) body lean", SeriesLabelPosition::UpperLeft),
        ("ball position (m)", |r| &r.ball_x, "(b) ball position", SeriesLabelPosition::LowerLeft),
    ];
    for (p, (panel, (y_label, pick, caption, legend_at))) in panels.iter().zip(series).enumerate() {
        let (mut lo, mut hi) =
            runs.iter().flat_map(|r| pick(r).iter().copied()).fold((0.0f64, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
        if p == 0 {
            hi = hi.max(fall_deg);
        }
        let pad = 0.06 * (hi - lo).max(1e-9);
        (lo, hi) = (lo - if lo < 0.0 { pad } else { 0.5 * pad }, hi + pad);
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 24))
            .margin(18)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..t_axis, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(y_label)
            .axis_desc_style(("sans-serif", 22))
            .label_style(("sans-serif", 18))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(205, 205, 205))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()?;
        if p == 0 {
            chart
                .draw_series(DashedLineSeries::new([(0.0, fall_deg), (t_axis, fall_deg)], 12, 8, grey))?
                .label(format!("fall detection ({fall_deg:.0} deg tilt)"))
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (12, 0)], grey)
                        + PathElement::new(vec![(18, 0), (30, 0)], grey)
                });
        }
        for (k, run) in runs.iter().enumerate() {
            let name = match run.fall_time {
                Some(tf) => format!("{} (falls at {tf:.3} s)", run.label),
                None => format!("{} (no fall in {T_END} s)", run.label),
            };
            chart
                .draw_series(LineSeries::new(decimate(&run.t, pick(run), 4), style(k)))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], style(k)));
        }
        chart
            .configure_series_labels()
            .position(legend_at)
            .margin(12)
            .label_font(("sans-serif", 20))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let path = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("open_loop_fall.png"));
    let runs = [simulate(0.0)?, simulate(10.0)?];
    for run in &runs {
        match run.fall_time {
            Some(t) => println!("{}: falls (20 deg tilt) at t = {t:.3} s", run.label),
            None => println!("{}: no fall within {T_END} s", run.label),
        }
    }
    plot(&runs, SimConfig::new(Variant::SevenDof).fall_angle.to_degrees(), &path)?;
    println!("wrote {}", path.display());
    Ok(())
}
