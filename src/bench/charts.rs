//! Log-log charts of the benchmarks (plotters, with DejaVu Sans embedded for the text).

use std::path::Path;
use std::sync::Once;

use anyhow::Context as _;
use plotters::prelude::*;

/// One line (or set of markers) of a panel.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    /// Join the points (a line), or only mark them.
    pub joined: bool,
    /// Draw thick and dashed-looking (the Pareto front, y = x).
    pub emphasis: bool,
}

/// One panel: a titled log-log plot.
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// Colours by index, distinct on white (twelve, so the speed chart's eleven lines differ).
pub fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 12] = [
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
        RGBColor(0, 0, 0),
        RGBColor(120, 60, 0),
    ];
    P[i % P.len()]
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is a compile-time constant known to parse; a failure would leave the
        // charts without text, not stop the benchmark.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return 1e-3..1.0;
    }
    let (lo, hi) = (
        lo.log10().floor(),
        hi.log10().ceil().max(lo.log10().floor() + 1.0),
    );
    10f64.powf(lo)..10f64.powf(hi)
}

/// Draws panels side by side (`columns` per row) into a PNG at `path`, written under a
/// temporary name and renamed when complete.
pub fn draw(path: &Path, size: (u32, u32), columns: usize, panels: &[Panel]) -> anyhow::Result<()> {
    register_font();
    let tmp = path.with_file_name(format!(
        ".{}.tmp.png",
        path.file_stem().and_then(|s| s.to_str()).unwrap_or("chart")
    ));
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE)?;
        let rows = panels.len().div_ceil(columns.max(1));
        let areas = root.split_evenly((rows, columns.max(1)));
        for (panel, area) in panels.iter().zip(areas) {
            let xs = log_range(
                panel
                    .series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|p| p.0)),
            );
            let ys = log_range(
                panel
                    .series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|p| p.1)),
            );
            let mut chart = ChartBuilder::on(&area)
                .caption(&panel.title, ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(xs.log_scale(), ys.log_scale())?;
            chart
                .configure_mesh()
                .x_desc(&panel.x_label)
                .y_desc(&panel.y_label)
                .x_label_formatter(&|v| format!("{v:.0e}"))
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .label_style(("sans-serif", 13))
                .draw()?;
            for s in &panel.series {
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
                    .collect();
                let color = s.color;
                let width = if s.emphasis { 3 } else { 2 };
                let anno = if s.joined {
                    chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(width)))?
                } else {
                    chart.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                };
                anno.label(&s.name).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                });
                chart
                    .draw_series(pts.iter().map(|p| {
                        Circle::new(*p, if s.emphasis { 5 } else { 3 }, color.filled())
                    }))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
        root.present()
            .with_context(|| format!("cannot write {}", tmp.display()))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
