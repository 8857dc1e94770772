//! `dexmouse plot EPISODE.mcap -o FILE.png|svg`: the page a researcher opens after a session to see that an
//! episode's data is good. One panel per glove finger (the operator's and the robot's positions, shaded where the
//! glove rendered force), the rendered force of every finger, the glove-to-feedback latency over time, and each
//! camera's frame intervals and capture-to-receive times.
//!
//! [`series`] reads the episode (bytes in, time series out); this module draws it with `plotters`, the same code
//! for PNG (a bitmap, text in the DejaVu Sans font built into the binary) and SVG.

pub mod series;

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

pub use series::{EpisodePlot, PlotError, read};

/// The font of every label (Bitstream Vera license: `assets/DejaVuSans-LICENSE`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// The image's width, and each panel's height, in pixels.
const WIDTH: u32 = 1400;
const PANEL_HEIGHT: u32 = 230;

const OPERATOR: RGBColor = RGBColor(31, 119, 180);
const ROBOT: RGBColor = RGBColor(214, 39, 40);
const ENGAGED: RGBColor = RGBColor(44, 160, 44);
const PALETTE: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
];

/// The image format, from the output's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// A PNG bitmap.
    Png,
    /// An SVG drawing.
    Svg,
}

impl ImageFormat {
    /// The format `path`'s extension names.
    pub fn of(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "png" => Some(Self::Png),
            "svg" => Some(Self::Svg),
            _ => None,
        }
    }
}

fn draw_err(e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// The span of `values` with a margin, never empty.
fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    lo - pad..hi + pad
}

type Chart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

type DrawResult<T, DB> = Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    y_label: &str,
) -> DrawResult<Chart<'a, DB>, DB> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc("s")
        .y_desc(y_label)
        .label_style(("sans-serif", 12))
        .light_line_style(WHITE)
        .draw()?;
    Ok(chart)
}

/// Draws the labels of `chart`'s series in its corner.
fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> DrawResult<(), DB> {
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
}

/// Draws `plot` on `root`.
fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, plot: &EpisodePlot) -> DrawResult<(), DB> {
    root.fill(&WHITE)?;
    let rows = 7 + plot.cameras.len();
    let areas = root.split_evenly((rows, 1));
    let x = 0.0..plot.duration_s.max(1e-3);
    for (i, (finger, area)) in plot.fingers.iter().zip(&areas).enumerate() {
        let y = range(finger.operator_deg.iter().chain(&finger.robot_deg).map(|p| p.1));
        let title =
            format!("{} (rig {}): operator and robot, shaded where force engaged", series::FINGERS[i], plot.rig);
        let mut chart = panel(area, &title, x.clone(), y.clone(), "deg")?;
        chart.draw_series(
            finger.engaged.iter().map(|&(a, b)| Rectangle::new([(a, y.start), (b, y.end)], ENGAGED.mix(0.18).filled())),
        )?;
        chart
            .draw_series(LineSeries::new(finger.operator_deg.iter().copied(), OPERATOR.stroke_width(2)))?
            .label("operator (glove)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], OPERATOR.stroke_width(2)));
        if !finger.robot_deg.is_empty() {
            chart
                .draw_series(LineSeries::new(finger.robot_deg.iter().copied(), ROBOT.stroke_width(2)))?
                .label("robot (in glove ticks)")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], ROBOT.stroke_width(2)));
        }
        legend(&mut chart)?;
    }
    let area = &areas[5];
    let y = range(plot.fingers.iter().flat_map(|f| f.force_ma.iter().map(|p| p.1)).chain([0.0]));
    let mut chart = panel(area, "rendered force: feedback current per finger", x.clone(), y, "mA")?;
    for (i, f) in plot.fingers.iter().enumerate() {
        let color = PALETTE[i];
        chart
            .draw_series(LineSeries::new(f.force_ma.iter().copied(), color.stroke_width(2)))?
            .label(series::FINGERS[i])
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    legend(&mut chart)?;
    let area = &areas[6];
    let y = range(plot.feedback_latency_ms.iter().map(|p| p.1).chain([0.0]));
    let mut chart = panel(area, "latency: glove frame at the edge to the robot's feedback for it", x.clone(), y, "ms")?;
    chart.draw_series(plot.feedback_latency_ms.iter().map(|&p| Circle::new(p, 1, OPERATOR.filled())))?;
    for ((name, c), area) in plot.cameras.iter().zip(&areas[7..]) {
        let y = range(c.interval_ms.iter().chain(&c.capture_to_receive_ms).map(|p| p.1).chain([0.0]));
        let title = format!("camera {name}: frame intervals and capture to receive ({} dropped)", c.dropped);
        let mut chart = panel(area, &title, x.clone(), y, "ms")?;
        chart
            .draw_series(c.interval_ms.iter().map(|&p| Circle::new(p, 2, PALETTE[0].filled())))?
            .label("interval since the previous frame")
            .legend(|(x, y)| Circle::new((x + 9, y), 3, PALETTE[0].filled()));
        chart
            .draw_series(c.capture_to_receive_ms.iter().map(|&p| Circle::new(p, 2, PALETTE[1].filled())))?
            .label("capture to receive")
            .legend(|(x, y)| Circle::new((x + 9, y), 3, PALETTE[1].filled()));
        legend(&mut chart)?;
    }
    root.present()
}

fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The one embedded font is valid; were it not, labels would be missing and the plot still drawn.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The image's height for `plot`.
pub fn height(plot: &EpisodePlot) -> u32 {
    PANEL_HEIGHT * (7 + plot.cameras.len() as u32)
}

/// Renders `plot` as `format`: the file's bytes.
pub fn render(plot: &EpisodePlot, format: ImageFormat) -> Result<Vec<u8>, PlotError> {
    register();
    let size = (WIDTH, height(plot));
    match format {
        ImageFormat::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
                draw(&root, plot).map_err(draw_err)?;
            }
            Ok(svg.into_bytes())
        }
        ImageFormat::Png => {
            let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                draw(&root, plot).map_err(draw_err)?;
            }
            let mut png = Vec::new();
            let mut encoder = png::Encoder::new(&mut png, size.0, size.1);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(draw_err)?;
            writer.write_image_data(&rgb).map_err(draw_err)?;
            writer.finish().map_err(draw_err)?;
            Ok(png)
        }
    }
}

/// Plots the episode in `episode` to `out` (PNG or SVG by its extension): what the plot shows.
pub fn plot_file(episode: &Path, out: &Path) -> Result<EpisodePlot, PlotError> {
    let format =
        ImageFormat::of(out).ok_or_else(|| PlotError::Draw(format!("{}: give a .png or .svg file", out.display())))?;
    let bytes = std::fs::read(episode).map_err(|e| PlotError::Mcap(format!("{}: {e}", episode.display())))?;
    let plot = read(&bytes)?;
    let image = render(&plot, format)?;
    std::fs::write(out, image).map_err(|e| PlotError::Draw(format!("{}: {e}", out.display())))?;
    Ok(plot)
}

#[cfg(test)]
mod tests;
