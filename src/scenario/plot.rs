//! The PNG of a scenario run, laid out as the thesis's experiment figures: ball position, body
//! lean and arm joint angles over time, with the payload.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::register_font;

use super::record::Recorder;

pub(crate) const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans-subset.ttf");

/// A panel: a title, a y-axis label and the channels drawn in it (name, legend, scale).
pub struct Panel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub series: Vec<(&'a str, &'a str, f64)>,
}

const COLORS: [RGBColor; 8] = [
    RGBColor(0, 90, 181),
    RGBColor(220, 50, 32),
    RGBColor(0, 150, 80),
    RGBColor(230, 150, 0),
    RGBColor(120, 60, 170),
    RGBColor(90, 90, 90),
    RGBColor(0, 170, 200),
    RGBColor(200, 0, 140),
];

/// Draw `panels` over the recorder's `t` channel into `path`.
pub fn plot(rec: &Recorder, title: &str, panels: &[Panel<'_>], path: &Path) -> Result<(), String> {
    register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "the shipped font does not parse".to_string())?;
    let t = rec.channel("t").ok_or("no time channel")?;
    let (t0, t1) = (t.first().copied().unwrap_or(0.0), t.last().copied().unwrap_or(1.0).max(1e-3));
    let height = 60 + 330 * panels.len() as u32;
    let root = BitMapBackend::new(path, (1200, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (name, _, scale) in &panel.series {
            if let Some(c) = rec.channel(name) {
                for v in c.iter().map(|v| v * scale).filter(|v| v.is_finite()) {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        if !lo.is_finite() {
            lo = -1.0;
            hi = 1.0;
        }
        let pad = ((hi - lo) * 0.08).max(1e-3);
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(|e| e.to_string())?;
        for (k, (name, legend, scale)) in panel.series.iter().enumerate() {
            let Some(c) = rec.channel(name) else { continue };
            let color = COLORS[k % COLORS.len()];
            let dashed = name.ends_with("_ref") || name.ends_with("_cmd");
            let points: Vec<(f64, f64)> =
                t.iter().zip(c).map(|(a, b)| (*a, b * scale)).filter(|p| p.1.is_finite()).collect();
            let style = ShapeStyle { color: color.to_rgba(), filled: false, stroke_width: if dashed { 1 } else { 2 } };
            chart.draw_series(LineSeries::new(points, style)).map_err(|e| e.to_string())?.label(*legend).legend(
                move |(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 24, y)],
                        ShapeStyle { color: color.to_rgba(), filled: false, stroke_width: 3 },
                    )
                },
            );
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}
