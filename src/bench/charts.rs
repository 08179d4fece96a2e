//! Log-log charts of the benchmarks (plotters, with DejaVu Sans embedded for the text).

use std::ops::Range;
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

fn log_range(values: impl Iterator<Item = f64>) -> Range<f64> {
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

/// A panel's axis ranges, in data units (both ends above zero: the axes are logarithmic).
#[derive(Clone, Debug, PartialEq)]
pub struct Axes {
    pub x: Range<f64>,
    pub y: Range<f64>,
}

/// A panel's plot area in the picture's pixels: columns `x`, rows `y` (ends excluded).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlotArea {
    pub x: Range<i32>,
    pub y: Range<i32>,
}

impl PlotArea {
    pub fn contains(&self, x: i32, y: i32) -> bool {
        self.x.contains(&x) && self.y.contains(&y)
    }
}

/// Draws panels side by side (`columns` per row) into a PNG at `path`, written under a
/// temporary name and renamed when complete. The axes span the panels' points.
pub fn draw(path: &Path, size: (u32, u32), columns: usize, panels: &[Panel]) -> anyhow::Result<()> {
    let (img, _) = render(size, columns, panels, &[])?;
    crate::output::write_with(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })
    .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// [`draw`] with given axis ranges: `axes[i]`, where given, is panel i's (see [`render`]).
pub fn draw_with_axes(
    path: &Path,
    size: (u32, u32),
    columns: usize,
    panels: &[Panel],
    axes: &[Option<Axes>],
) -> anyhow::Result<()> {
    let (img, _) = render(size, columns, panels, axes)?;
    crate::output::write_with(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })
    .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Draws panels side by side (`columns` per row) into a picture of `size` pixels; returns
/// it with each panel's plot area. `axes[i]`, where given, is panel i's axis ranges;
/// otherwise they span the panel's points (decade to decade).
///
/// Every series stays inside its plot area: lines are cut at the area's border, a point
/// beyond the axes is marked by a triangle on the border pointing its way, and whatever a
/// stroke or marker puts outside the area is dropped (plotters itself does not clip), so
/// outside the plot areas the picture is the frame alone (titles, axes, labels).
pub fn render(
    size: (u32, u32),
    columns: usize,
    panels: &[Panel],
    axes: &[Option<Axes>],
) -> anyhow::Result<(image::RgbImage, Vec<PlotArea>)> {
    register_font();
    let axes: Vec<Axes> = panels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            axes.get(i)
                .cloned()
                .flatten()
                .unwrap_or_else(|| panel_axes(p))
        })
        .collect();
    let pixels = size.0 as usize * size.1 as usize * 3;
    let (mut picture, mut frame) = (vec![0u8; pixels], vec![0u8; pixels]);
    let areas = draw_panels(&mut picture, size, columns, panels, &axes, true)?;
    let frame_areas = draw_panels(&mut frame, size, columns, panels, &axes, false)?;
    anyhow::ensure!(
        areas == frame_areas,
        "the chart's layout changed between passes"
    );
    // Outside the plot areas the picture is the frame without the series.
    let width = size.0 as usize;
    for (i, (p, f)) in picture
        .chunks_exact_mut(3)
        .zip(frame.chunks_exact(3))
        .enumerate()
    {
        let (x, y) = ((i % width) as i32, (i / width) as i32);
        if !areas.iter().any(|a| a.contains(x, y)) {
            p.copy_from_slice(f);
        }
    }
    let img = image::RgbImage::from_raw(size.0, size.1, picture)
        .context("the chart's buffer has the wrong size")?;
    Ok((img, areas))
}

/// The axes that span a panel's points.
fn panel_axes(panel: &Panel) -> Axes {
    let points = || panel.series.iter().flat_map(|s| s.points.iter());
    Axes {
        x: log_range(points().map(|p| p.0)),
        y: log_range(points().map(|p| p.1)),
    }
}

/// Draws the panels into `buf` (RGB); with `series` false only their frames (titles, axes,
/// grids, labels). Returns the plot areas.
fn draw_panels(
    buf: &mut [u8],
    size: (u32, u32),
    columns: usize,
    panels: &[Panel],
    axes: &[Axes],
    series: bool,
) -> anyhow::Result<Vec<PlotArea>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let rows = panels.len().div_ceil(columns.max(1));
    let areas = root.split_evenly((rows, columns.max(1)));
    let mut plot_areas = Vec::new();
    for ((panel, axes), area) in panels.iter().zip(axes).zip(areas) {
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(axes.x.clone().log_scale(), axes.y.clone().log_scale())?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 13))
            .draw()?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        plot_areas.push(PlotArea { x: px, y: py });
        if !series {
            continue;
        }
        let bounds = LogBox::new(axes);
        for s in &panel.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
                .collect();
            let color = s.color;
            let width = if s.emphasis { 3 } else { 2 };
            if s.joined {
                for piece in bounds.clip_polyline(&pts) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        piece,
                        color.stroke_width(width),
                    )))?;
                }
            }
            let anno = chart.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?;
            anno.label(&s.name).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
            let radius = if s.emphasis { 5 } else { 3 };
            for &p in &pts {
                match bounds.outside(p) {
                    None => chart.draw_series(std::iter::once(Circle::new(
                        p,
                        radius,
                        color.filled(),
                    )))?,
                    // On the border where the point lies beyond it, pointing its way.
                    Some((at, dir)) => chart.draw_series(std::iter::once(
                        EmptyElement::at(at) + Polygon::new(arrowhead(dir, radius), color.filled()),
                    ))?,
                };
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    root.present().context("cannot draw the chart")?;
    Ok(plot_areas)
}

/// A triangle (pixel offsets) with its tip at (0, 0), pointing along `dir` (pixels, y down),
/// lying behind the tip: on a border point, inside the plot area.
fn arrowhead(dir: (f64, f64), radius: i32) -> Vec<(i32, i32)> {
    let len = dir.0.hypot(dir.1).max(1e-9);
    let (dx, dy) = (dir.0 / len, dir.1 / len);
    let (depth, half) = (3.0 * radius as f64 + 2.0, 1.5 * radius as f64 + 1.0);
    let (bx, by) = (-dx * depth, -dy * depth);
    let corner = |s: f64| {
        (
            (bx - dy * half * s).round() as i32,
            (by + dx * half * s).round() as i32,
        )
    };
    vec![(0, 0), corner(1.0), corner(-1.0)]
}

/// A point of a chart, (x, y).
type Point = (f64, f64);

/// A panel's axes in log10 units, for cutting series at the border.
struct LogBox {
    x: (f64, f64),
    y: (f64, f64),
}

impl LogBox {
    fn new(axes: &Axes) -> Self {
        let span = |r: &Range<f64>| {
            let (a, b) = (r.start.log10(), r.end.log10());
            (a.min(b), a.max(b))
        };
        Self {
            x: span(&axes.x),
            y: span(&axes.y),
        }
    }

    /// Where a point beyond the axes is marked (on the border, in data units) and which way
    /// it lies (in pixels, y down); `None` for a point within them.
    fn outside(&self, (x, y): (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
        let (lx, ly) = (x.log10(), y.log10());
        let side = |v: f64, (lo, hi): (f64, f64)| {
            if v < lo {
                -1.0
            } else if v > hi {
                1.0
            } else {
                0.0
            }
        };
        let (sx, sy) = (side(lx, self.x), side(ly, self.y));
        if sx == 0.0 && sy == 0.0 {
            return None;
        }
        let at = (
            10f64.powf(lx.clamp(self.x.0, self.x.1)),
            10f64.powf(ly.clamp(self.y.0, self.y.1)),
        );
        Some((at, (sx, -sy)))
    }

    /// The parts of a polyline (data units) inside the axes, each a polyline of its own.
    fn clip_polyline(&self, pts: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
        let log = |p: &(f64, f64)| (p.0.log10(), p.1.log10());
        let back = |p: (f64, f64)| (10f64.powf(p.0), 10f64.powf(p.1));
        let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut open = false;
        for w in pts.windows(2) {
            let Some((a, b, cut_end)) = self.clip_segment(log(&w[0]), log(&w[1])) else {
                open = false;
                continue;
            };
            match pieces.last_mut() {
                Some(piece) if open => piece.push(back(b)),
                _ => pieces.push(vec![back(a), back(b)]),
            }
            open = !cut_end;
        }
        pieces
    }

    /// Liang-Barsky: the part of segment a-b (log units) inside the box, and whether its end
    /// was cut off.
    fn clip_segment(&self, a: Point, b: Point) -> Option<(Point, Point, bool)> {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [
            (-dx, a.0 - self.x.0),
            (dx, self.x.1 - a.0),
            (-dy, a.1 - self.y.0),
            (dy, self.y.1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if t0 > t1 {
            return None;
        }
        let at = |t: f64| (a.0 + dx * t, a.1 + dy * t);
        Some((at(t0), at(t1), t1 < 1.0))
    }
}

/// A reference line y = anchor.y (x / anchor.x)^p through `anchor`, at the smallest and the
/// largest of `xs` (a power law is straight on the log-log axes).
pub fn power_law(xs: &[f64], anchor: (f64, f64), p: f64) -> Vec<(f64, f64)> {
    let finite = || xs.iter().copied().filter(|x| x.is_finite() && *x > 0.0);
    let (lo, hi) = (
        finite().fold(f64::INFINITY, f64::min),
        finite().fold(0.0, f64::max),
    );
    if !(lo.is_finite() && hi > 0.0) {
        return Vec::new();
    }
    [lo, hi]
        .iter()
        .map(|&x| (x, anchor.1 * (x / anchor.0).powf(p)))
        .collect()
}
