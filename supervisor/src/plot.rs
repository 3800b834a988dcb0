//! PNG figures with plotters (bitmap backend, embedded DejaVu Sans so that figures render the
//! same on every machine).

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

static FONT: Once = Once::new();

/// What plotters reports: its errors are generic over the drawing backend.
type DrawError = Box<dyn std::error::Error + Send + Sync>;

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot draw the figure: {source}", path.display())]
pub struct PlotError {
    /// The PNG.
    pub path: std::path::PathBuf,
    /// plotters' error (drawing or writing the bitmap).
    pub source: DrawError,
}

fn ensure_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, include_bytes!("../assets/DejaVuSans.ttf"));
    });
}

/// One line of a chart.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

/// One panel: a title, axis labels and lines.
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

/// Decorations shared by the panels of a figure.
#[derive(Default)]
pub struct Marks {
    /// Shaded intervals of x (fault windows), with a label.
    pub shaded: Vec<(f64, f64, String)>,
    /// Vertical lines (e.g. the collision instant), with a label.
    pub lines: Vec<(f64, String)>,
    /// Horizontal dashed limits (e.g. +-torque limit), with a label.
    pub limits: Vec<(f64, String)>,
}

fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for &(a, b) in &s.points {
            if a.is_finite() && b.is_finite() {
                x = (x.0.min(a), x.1.max(a));
                y = (y.0.min(b), y.1.max(b));
            }
        }
    }
    if !x.0.is_finite() {
        x = (0.0, 1.0);
    }
    if !y.0.is_finite() {
        y = (-1.0, 1.0);
    }
    if (y.1 - y.0).abs() < 1e-12 {
        y = (y.0 - 1e-3, y.1 + 1e-3);
    }
    let pad = 0.06 * (y.1 - y.0);
    (x, (y.0 - pad, y.1 + pad))
}

/// Draws `panels` stacked vertically into a PNG at `path`, with a figure title and x label.
pub fn figure(path: &Path, title: &str, x_label: &str, panels: &[Panel], marks: &Marks) -> Result<(), PlotError> {
    draw_figure(path, title, x_label, panels, marks).map_err(|source| PlotError { path: path.to_path_buf(), source })
}

fn draw_figure(path: &Path, title: &str, x_label: &str, panels: &[Panel], marks: &Marks) -> Result<(), DrawError> {
    ensure_font();
    let height = 120 + 330 * panels.len() as u32;
    let root = BitMapBackend::new(path, (1400, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 30))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas) {
        let ((x0, x1), (mut y0, mut y1)) = bounds(panel);
        // Limits (e.g. the torque limit) are always in view: the margin to them is the point.
        for (v, _) in marks.limits.iter().filter(|(v, _)| v.is_finite()) {
            let pad = 0.04 * (y1 - y0);
            y0 = y0.min(*v - pad);
            y1 = y1.max(*v + pad);
        }
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(95)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let span = (y1 - y0).abs().max(y0.abs().max(y1.abs()) * 1e-12);
        let y_fmt = move |v: &f64| {
            if span < 1e-2 || y0.abs().max(y1.abs()) >= 1e4 {
                format!("{v:.2e}")
            } else {
                let digits = (2.0 - span.log10().floor()).clamp(0.0, 6.0) as usize;
                format!("{v:.digits$}")
            }
        };
        chart
            .configure_mesh()
            .y_label_formatter(&y_fmt)
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .label_style(("sans-serif", 17))
            .axis_desc_style(("sans-serif", 19))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (k, (a, b, label)) in marks.shaded.iter().filter(|(a, b, _)| *b >= x0 && *a <= x1).enumerate() {
            let (a, b) = (a.max(x0), b.min(x1));
            let s = chart
                .draw_series(std::iter::once(Rectangle::new([(a, y0), (b, y1)], RGBColor(255, 170, 90).mix(0.25).filled())))?;
            if k == 0 {
                s.label(label.clone())
                    .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], RGBColor(255, 170, 90).mix(0.5).filled()));
            }
        }
        for (x, label) in marks.lines.iter().filter(|(x, _)| *x >= x0 && *x <= x1) {
            chart
                .draw_series(DashedLineSeries::new(vec![(*x, y0), (*x, y1)], 10, 5, BLACK.stroke_width(2)))?
                .label(label.clone())
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        }
        for (v, label) in &marks.limits {
            if *v >= y0 && *v <= y1 {
                let s =
                    chart.draw_series(DashedLineSeries::new(vec![(x0, *v), (x1, *v)], 8, 6, BLACK.mix(0.6).stroke_width(1)))?;
                // The lower limit of a +- pair carries no label: one legend entry for both.
                if !label.is_empty() {
                    s.label(label.clone()).legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.6)));
                }
            }
        }
        for (i, s) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            // plotters joins thick polylines with miters: a chattering signal (a sign flip every
            // sample) then grows spikes far outside the plot. Dense series get 1-pixel lines.
            let width = if s.points.len() > 2000 { 1 } else { 2 };
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()),
                    color.stroke_width(width),
                ))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 17))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(root.present()?)
}

/// A tick label on a logarithmic axis: plain numbers from 0.01 to 1e5, powers of ten beyond.
fn log_label(v: f64) -> String {
    if !(1e-2..1e5).contains(&v) {
        format!("{v:.0e}")
    } else if v >= 10.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// The range of the finite, positive values of `values` (for log axes), padded by `pad` decades.
fn log_range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && *v > 0.0) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (1.0, 10.0);
    }
    if hi / lo < 1.5 {
        hi *= 1.5;
        lo /= 1.5;
    }
    (lo / 10f64.powf(pad), hi * 10f64.powf(pad))
}

fn legend_chart<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    Ok(chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 17))
        .position(position)
        .draw()?)
}

/// Panels with both axes logarithmic (e.g. latency percentiles against rate or joint count).
/// Non-positive points are skipped.
pub fn log_log_figure(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<(), PlotError> {
    draw_log_log_figure(path, title, x_label, panels).map_err(|source| PlotError { path: path.to_path_buf(), source })
}

fn draw_log_log_figure(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<(), DrawError> {
    ensure_font();
    let height = 120 + 380 * panels.len() as u32;
    let root = BitMapBackend::new(path, (1200, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 28))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    let x_all = log_range(panels.iter().flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|p| p.0))), 0.05);
    for (panel, area) in panels.iter().zip(areas) {
        let y = log_range(panel.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)), 0.15);
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(80)
            .build_cartesian_2d((x_all.0..x_all.1).log_scale(), (y.0..y.1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .x_label_formatter(&|v| log_label(*v))
            .y_label_formatter(&|v| log_label(*v))
            .label_style(("sans-serif", 17))
            .axis_desc_style(("sans-serif", 19))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (i, s) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.0 > 0.0 && p.1 > 0.0 && p.1.is_finite()).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3)));
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))?;
        }
        legend_chart(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(root.present()?)
}

/// A latency distribution: the CDF (fraction of samples <= x, linear) above the complementary
/// CDF (fraction > x, logarithmic, where the tails show), both against a logarithmic latency
/// axis. Each series' points are `(latency, fraction <= latency)`.
pub fn cdf_figure(path: &Path, title: &str, x_label: &str, series: &[Series], marks: &[(f64, String)]) -> Result<(), PlotError> {
    draw_cdf_figure(path, title, x_label, series, marks).map_err(|source| PlotError { path: path.to_path_buf(), source })
}

fn draw_cdf_figure(path: &Path, title: &str, x_label: &str, series: &[Series], marks: &[(f64, String)]) -> Result<(), DrawError> {
    ensure_font();
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 26))?;
    let (top, bottom) = root.split_vertically(400);
    let x = log_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).chain(marks.iter().map(|m| m.0)), 0.05);
    let x_fmt = |v: &f64| if *v >= 10.0 { format!("{v:.0}") } else { format!("{v:.1}") };
    {
        let mut chart = ChartBuilder::on(&top)
            .caption("CDF", ("sans-serif", 20))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(80)
            .build_cartesian_2d((x.0..x.1).log_scale(), 0.0..1.0)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("fraction <= x")
            .x_label_formatter(&x_fmt)
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (i, s) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(s.points.iter().copied().filter(|p| p.0 > 0.0), color.stroke_width(2)))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3)));
        }
        for (v, label) in marks {
            chart
                .draw_series(DashedLineSeries::new(vec![(*v, 0.0), (*v, 1.0)], 10, 5, BLACK.stroke_width(2)))?
                .label(label.clone())
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        }
        legend_chart(&mut chart, SeriesLabelPosition::LowerRight)?;
    }
    let floor = 1e-5;
    let mut chart = ChartBuilder::on(&bottom)
        .caption("complementary CDF (tail)", ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d((x.0..x.1).log_scale(), (floor..1.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("fraction > x")
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (i, s) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let pts = s.points.iter().filter(|p| p.0 > 0.0 && 1.0 - p.1 >= floor).map(|p| (p.0, 1.0 - p.1));
        chart.draw_series(LineSeries::new(pts, color.stroke_width(2)))?;
    }
    for (v, _) in marks {
        chart.draw_series(DashedLineSeries::new(vec![(*v, floor), (*v, 1.0)], 10, 5, BLACK.stroke_width(2)))?;
    }
    Ok(root.present()?)
}
