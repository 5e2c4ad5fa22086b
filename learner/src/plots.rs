//! PNG plots for verification reports: learning curves and reward heat maps.
//!
//! Text is drawn with DejaVu Sans, bundled in `assets/` (its licence beside it), so the
//! plots look the same on any machine without system fonts.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;

#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {reason}")]
pub struct PlotError {
    pub path: String,
    pub reason: String,
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled file is a valid TrueType font; a failure here would be a build defect.
        plotters::style::register_font("sans-serif", FontStyle::Normal, include_bytes!("../assets/DejaVuSans.ttf"))
            .unwrap_or_else(|_| panic!("bundled DejaVuSans.ttf is not a valid font"));
    });
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError { path: path.display().to_string(), reason: e.to_string() }
}

/// One line per series of (x, y) points, with an optional horizontal threshold.
pub fn curves(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)], threshold: Option<f64>) -> Result<(), PlotError> {
    register_font();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in series.iter().flat_map(|(_, p)| p.iter()) {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    if let Some(t) = threshold {
        y0 = y0.min(t);
        y1 = y1.max(t);
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err(err(path, "no points to plot"));
    }
    let pad = ((y1 - y0) * 0.05).max(1e-6);
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
        .map_err(|e| err(path, e))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 15)).draw().map_err(|e| err(path, e))?;
    for (i, (name, points)) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))
            .map_err(|e| err(path, e))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    if let Some(t) = threshold {
        chart
            .draw_series(LineSeries::new([(x0, t), (x1, t)], BLACK.stroke_width(1)))
            .map_err(|e| err(path, e))?
            .label("threshold")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).label_font(("sans-serif", 14)).draw().map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}

/// A heat map of `values[row][col]` over x ∈ `x_range` (columns) and y ∈ `y_range` (rows,
/// first row at the bottom), viridis-coloured from its minimum to its maximum.
pub fn heat_map(path: &Path, title: &str, x_label: &str, y_label: &str, x_range: (f64, f64), y_range: (f64, f64), values: &[Vec<f32>]) -> Result<(), PlotError> {
    register_font();
    let (rows, cols) = (values.len(), values.first().map_or(0, |r| r.len()));
    if rows == 0 || cols == 0 {
        return Err(err(path, "empty grid"));
    }
    let (lo, hi) = values.iter().flatten().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let root = BitMapBackend::new(path, (820, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let (main, bar) = root.split_horizontally(720);
    let mut chart = ChartBuilder::on(&main)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(|e| err(path, e))?;
    chart.configure_mesh().disable_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 15)).draw().map_err(|e| err(path, e))?;
    let (dx, dy) = ((x_range.1 - x_range.0) / cols as f64, (y_range.1 - y_range.0) / rows as f64);
    let span = (hi - lo).max(1e-12);
    chart
        .draw_series(values.iter().enumerate().flat_map(|(r, row)| {
            row.iter().enumerate().map(move |(c, v)| {
                let (x, y) = (x_range.0 + c as f64 * dx, y_range.0 + r as f64 * dy);
                Rectangle::new([(x, y), (x + dx, y + dy)], ViridisRGB::get_color((v - lo) / span).filled())
            })
        }))
        .map_err(|e| err(path, e))?;
    // Colour bar: minimum at the bottom, maximum at the top.
    let mut scale = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(60)
        .y_label_area_size(0)
        .right_y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, lo as f64..hi.max(lo + 1e-6) as f64)
        .map_err(|e| err(path, e))?;
    scale.configure_mesh().disable_mesh().disable_x_axis().label_style(("sans-serif", 12)).draw().map_err(|e| err(path, e))?;
    let steps = 100;
    scale
        .draw_series((0..steps).map(|i| {
            let (a, b) = (lo as f64 + span as f64 * i as f64 / steps as f64, lo as f64 + span as f64 * (i + 1) as f64 / steps as f64);
            Rectangle::new([(0.0, a), (1.0, b)], ViridisRGB::get_color(i as f32 / steps as f32).filled())
        }))
        .map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}
