//! The plot of `vistel bench`: frame time per frame, one panel per participant count, one
//! line per method.

use super::{METHODS, MethodRun};
use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;
use std::path::Path;

/// Colours of the methods (implicit, lbs, naive).
const COLORS: [RGBColor; 3] = [RGBColor(200, 60, 40), RGBColor(40, 110, 200), RGBColor(120, 120, 120)];

/// Panel size in pixels.
const PANEL: (u32, u32) = (520, 360);

fn font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_ok()
    });
    if ok { Ok(()) } else { Err(anyhow!("the plot font did not load")) }
}

/// Writes `path` (PNG): for each `(participants, methods)` a panel of frame time against
/// frame index, methods in the order of [`METHODS`].
pub fn frame_times(path: &Path, runs: &[(usize, &[MethodRun])]) -> Result<()> {
    font()?;
    let (w, h) = (PANEL.0 * runs.len().max(1) as u32, PANEL.1);
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("plot: {e}"))?;
        let panels = root.split_evenly((1, runs.len().max(1)));
        for (area, (n, methods)) in panels.iter().zip(runs) {
            let frames = methods.iter().map(|m| m.frame.0.len()).max().unwrap_or(1).max(2);
            let top = methods.iter().flat_map(|m| m.frame.0.iter().copied()).fold(1.0f64, f64::max) * 1.4; // headroom for the legend
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{n} participant{}", if *n == 1 { "" } else { "s" }), ("sans-serif", 20))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(0usize..frames - 1, 0.0..top)
                .map_err(|e| anyhow!("plot: {e}"))?;
            chart
                .configure_mesh()
                .x_desc("frame")
                .y_desc("frame time (ms)")
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| anyhow!("plot: {e}"))?;
            for ((name, m), color) in METHODS.iter().zip(methods.iter()).zip(COLORS) {
                chart
                    .draw_series(LineSeries::new(m.frame.0.iter().copied().enumerate(), color.stroke_width(2)))
                    .map_err(|e| anyhow!("plot: {e}"))?
                    .label(format!("{name}: p50 {:.0} ms", m.frame.percentile(0.5)))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| anyhow!("plot: {e}"))?;
        }
        root.present().map_err(|e| anyhow!("plot: {e}"))?;
    }
    image::save_buffer(path, &buffer, w, h, image::ColorType::Rgb8)
        .with_context(|| format!("writing {}", path.display()))
}
