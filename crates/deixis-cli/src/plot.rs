//! PNG plots of sweeps (F1 against keypoint noise and against distance).

use anyhow::{anyhow, Result};
use deixis_sim::experiment::Sweep;
use plotters::prelude::*;
use std::path::Path;

fn colour(i: usize) -> RGBColor {
    [
        RGBColor(120, 120, 120),
        RGBColor(214, 96, 39),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
    ][i % 4]
}

/// Draws the sweeps side by side into a PNG.
pub fn sweeps_png(path: &Path, sweeps: &[Sweep], title: &str) -> Result<()> {
    // The font is embedded; registering it twice is harmless.
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| anyhow!("the embedded font does not load"))?;
    let w = 560 * sweeps.len().max(1) as u32;
    let root = BitMapBackend::new(path, (w, 440)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(|e| anyhow!("{e}"))?;
    let panels = root.split_evenly((1, sweeps.len().max(1)));
    for (panel, s) in panels.iter().zip(sweeps) {
        let (x0, x1) = (
            s.xs.first().copied().unwrap_or(0.0),
            s.xs.last().copied().unwrap_or(1.0),
        );
        let mut chart = ChartBuilder::on(panel)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(48)
            .build_cartesian_2d(x0..x1, 0.0..1.0)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(s.x_label.as_str())
            .y_desc("F1")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for (i, (m, ys)) in s.f1.iter().enumerate() {
            let pts: Vec<(f64, f64)> = s.xs.iter().zip(ys).filter_map(|(x, y)| y.map(|y| (*x, y))).collect();
            let c = colour(i);
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(3)))
                .map_err(|e| anyhow!("{e}"))?
                .label(m.name())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
                .map_err(|e| anyhow!("{e}"))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::LowerLeft)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    root.present()
        .map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
