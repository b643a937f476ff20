//! The charts of the reports and of `zo timing`, drawn with plotters. A [`Chart`] is data;
//! one drawing routine renders it both as SVG (what the Markdown reports embed) and as PNG
//! (for viewers that show no SVG), so the two copies cannot disagree. The PNG's text comes
//! from DejaVu Sans compiled into the binary: no system font is looked up, so a chart looks
//! the same on every machine.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
pub use plotters::style::RGBColor;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, FontTransform, register_font};

/// Series colours, in order; a line chart with more series than colours dashes the rest.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(0x48, 0x78, 0xa8),
    RGBColor(0xd0, 0x7a, 0x2c),
    RGBColor(0x5a, 0x9a, 0x50),
    RGBColor(0xb0, 0x4a, 0x5a),
    RGBColor(0x7a, 0x68, 0xa8),
    RGBColor(0x8a, 0x7a, 0x50),
    RGBColor(0xd8, 0x7c, 0xb8),
    RGBColor(0x70, 0x70, 0x70),
    RGBColor(0xa8, 0xa8, 0x28),
    RGBColor(0x28, 0xa8, 0xb8),
];
/// Reference lines, thresholds and markers.
pub const ALERT: RGBColor = RGBColor(0xc0, 0x30, 0x30);
const GRID: RGBColor = RGBColor(0xeb, 0xeb, 0xeb);
const AXIS_ZERO: RGBColor = RGBColor(0x88, 0x88, 0x88);

/// The PNG is drawn at this multiple of the SVG's size, so its text stays sharp.
const PNG_SCALE: f64 = 1.5;

/// One bar of a grouped bar chart: our value and, drawn as a black tick, a reference.
#[derive(Debug, Clone, Copy)]
pub struct Bar {
    pub value: Option<f64>,
    pub reference: Option<f64>,
}

/// One line of a line chart, with an optional ± spread per point (drawn as error bars).
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub spread: Vec<f64>,
    pub dashed: bool,
    /// A dot at every point: for a few measured points, not for a trace of a thousand steps.
    pub marked: bool,
}

/// One path in the plane: a name, its points and its colour.
#[derive(Debug, Clone)]
pub struct Path2 {
    pub name: String,
    pub points: Vec<[f64; 2]>,
    pub color: RGBColor,
}

/// One column of a strip chart: a label and its values (one point each).
#[derive(Debug, Clone)]
pub struct Strip {
    pub label: String,
    pub values: Vec<f64>,
}

#[derive(Debug, Clone)]
pub enum Chart {
    /// Groups of bars, one colour per series, each with its reference tick: e.g. our mean per
    /// attack beside the paper's for each env and network.
    Bars {
        title: String,
        y_label: String,
        series: Vec<String>,
        groups: Vec<(String, Vec<Bar>)>,
    },
    Lines {
        title: String,
        x_label: String,
        y_label: String,
        series: Vec<Series>,
        log_x: bool,
    },
    /// Latency by percentile, HdrHistogram's way: x is 1/(1 − q) on a log axis (labelled
    /// 90%, 99%, 99.9%, …), y the latency in µs on a log axis; points are (1/(1 − q), µs).
    Percentiles {
        title: String,
        series: Vec<Series>,
    },
    /// Trajectories with equal x and y scales (a map, not a chart): a dot at each start, an
    /// arrowhead at each end, plus labelled circles.
    Map {
        title: String,
        paths: Vec<Path2>,
        markers: Vec<(String, [f64; 2])>,
    },
    /// Every value of each column as a point, the mean as a bar, ± one standard deviation as
    /// a whisker, and labelled reference lines: configurations × seeds at a glance.
    Strips {
        title: String,
        y_label: String,
        strips: Vec<Strip>,
        references: Vec<(String, f64)>,
    },
}

type Drawn<DB> = std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

impl Chart {
    /// Writes `dir/stem.svg` and `dir/stem.png`, each through a temporary file and a rename.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<()> {
        for (ext, bytes) in [("svg", self.svg()?.into_bytes()), ("png", self.png()?)] {
            let path = dir.join(format!("{stem}.{ext}"));
            schedules::schedule::atomic_write(&path, &bytes)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(())
    }

    /// Writes one file in the format its extension names (`.svg` or `.png`).
    pub fn write_file(&self, path: &Path) -> Result<()> {
        let bytes = match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("svg") => self.svg()?.into_bytes(),
            Some("png") => self.png()?,
            _ => return Err(anyhow!("{}: a chart is written as .svg or .png", path.display())),
        };
        schedules::schedule::atomic_write(path, &bytes).with_context(|| format!("cannot write {}", path.display()))
    }

    pub fn svg(&self) -> Result<String> {
        register_fonts();
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, self.size(1.0)).into_drawing_area();
            self.draw(&root, 1.0).map_err(|e| anyhow!("cannot draw the chart: {e}"))?;
            root.present().map_err(|e| anyhow!("cannot draw the chart: {e}"))?;
        }
        Ok(text)
    }

    pub fn png(&self) -> Result<Vec<u8>> {
        register_fonts();
        let (w, h) = self.size(PNG_SCALE);
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            self.draw(&root, PNG_SCALE).map_err(|e| anyhow!("cannot draw the chart: {e}"))?;
            root.present().map_err(|e| anyhow!("cannot draw the chart: {e}"))?;
        }
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Best);
        let mut writer = encoder.write_header().context("cannot encode the PNG")?;
        writer.write_image_data(&rgb).context("cannot encode the PNG")?;
        writer.finish().context("cannot encode the PNG")?;
        Ok(out)
    }

    /// The canvas in pixels at scale `k`.
    fn size(&self, k: f64) -> (u32, u32) {
        let (w, h) = match self {
            Chart::Bars { series, groups, .. } => {
                ((120.0 + groups.len() as f64 * (series.len().max(1) as f64 * 16.0 + 18.0)).max(720.0), 520.0)
            }
            Chart::Lines { .. } | Chart::Percentiles { .. } => (800.0, 460.0),
            Chart::Map { .. } => (820.0, 660.0),
            Chart::Strips { strips, .. } => ((140.0 + strips.len() as f64 * 70.0).max(640.0), 540.0),
        };
        ((w * k).round() as u32, (h * k).round() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, k: f64) -> Drawn<DB> {
        root.fill(&WHITE)?;
        let ink = Ink { k };
        let (Chart::Bars { title, .. }
        | Chart::Lines { title, .. }
        | Chart::Percentiles { title, .. }
        | Chart::Map { title, .. }
        | Chart::Strips { title, .. }) = self;
        let area = root.titled(title, ink.font(16.0))?;
        match self {
            Chart::Bars { y_label, series, groups, .. } => bars(root, &area, ink, y_label, series, groups),
            Chart::Lines { x_label, y_label, series, log_x, .. } => {
                let (x_lo, x_hi) = x_extent(series, *log_x);
                let (y_lo, y_hi) = y_range(series.iter().flat_map(|s| {
                    s.points
                        .iter()
                        .zip(s.spread.iter().chain(std::iter::repeat(&0.0)))
                        .flat_map(|(p, e)| [p.1 - e, p.1 + e])
                }));
                let builder = || {
                    let mut b = ChartBuilder::on(&area);
                    b.margin(ink.px(12.0))
                        .margin_right(ink.px(32.0))
                        .x_label_area_size(ink.px(44.0))
                        .y_label_area_size(ink.px(72.0));
                    b
                };
                if *log_x {
                    let chart = builder().build_cartesian_2d((x_lo..x_hi).log_scale(), y_lo..y_hi)?;
                    lines(chart, (decade_tick, tick), ink, x_label, y_label, series)
                } else {
                    let chart = builder().build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
                    lines(chart, (tick, tick), ink, x_label, y_label, series)
                }
            }
            Chart::Percentiles { series, .. } => {
                let xs =
                    || series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).filter(|x| x.is_finite() && *x >= 1.0);
                let ys =
                    || series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).filter(|y| y.is_finite() && *y > 0.0);
                let x_hi = xs().fold(10.0, f64::max) * 1.5;
                let (y_lo, y_hi) = (ys().fold(1.0, f64::min) / 2.0, ys().fold(1.0, f64::max) * 2.0);
                let chart = ChartBuilder::on(&area)
                    .margin(ink.px(12.0))
                    .margin_right(ink.px(32.0))
                    .x_label_area_size(ink.px(44.0))
                    .y_label_area_size(ink.px(72.0))
                    .build_cartesian_2d((1.0..x_hi).log_scale(), (y_lo..y_hi).log_scale())?;
                lines(chart, (percentile_tick, decade_tick), ink, "percentile", "lateness (µs, log scale)", series)
            }
            Chart::Map { paths, markers, .. } => map(root, &area, ink, paths, markers),
            Chart::Strips { y_label, strips: columns, references, .. } => {
                strips(root, &area, ink, y_label, columns, references)
            }
        }
    }
}

/// Sizes at the chart's scale: the SVG at 1, the PNG larger.
#[derive(Clone, Copy)]
struct Ink {
    k: f64,
}

impl Ink {
    fn px(self, v: f64) -> u32 {
        (v * self.k).round() as u32
    }

    fn f(self, v: f64) -> f64 {
        v * self.k
    }

    fn font(self, size: f64) -> TextStyle<'static> {
        ("sans-serif", size * self.k).into_font().into()
    }

    fn line(self, color: RGBColor, width: f64) -> ShapeStyle {
        color.stroke_width(self.px(width).max(1))
    }
}

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // A font compiled in, so the PNG does not depend on which fonts the machine has.
        register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular()).ok().expect("DejaVu Sans parses");
    });
}

/// A tick label without trailing zeros: `6000`, `0.25`, `-1.5`.
fn tick(v: &f64) -> String {
    let a = v.abs();
    let digits = if a >= 100.0 || a == 0.0 {
        0
    } else if a >= 1.0 {
        2
    } else if a >= 0.01 {
        3
    } else {
        6
    };
    let text = format!("{v:.digits$}");
    let text = if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_string() } else { text };
    if text == "-0" { "0".into() } else { text }
}

/// On a log axis, labels only at 1, 2 and 5 × 10^k: the others crowd each other.
fn decade_tick(v: &f64) -> String {
    let mantissa = v / 10f64.powf(v.log10().floor());
    if [1.0, 2.0, 5.0, 10.0].iter().any(|m| (mantissa - m).abs() < 1e-6) { tick(v) } else { String::new() }
}

/// x = 1/(1 − q) as the percentile q: `90%` at 10, `99.9%` at 1000; only at decades (and 50%).
fn percentile_tick(v: &f64) -> String {
    let decade = (v.log10() - v.log10().round()).abs() < 1e-6;
    if (v - 2.0).abs() < 1e-9 || (decade && *v >= 10.0 - 1e-9) {
        let q = 100.0 * (1.0 - 1.0 / v);
        let text = format!("{q:.5}");
        format!("{}%", text.trim_end_matches('0').trim_end_matches('.'))
    } else if (v - 1.0).abs() < 1e-9 {
        "0%".into()
    } else {
        String::new()
    }
}

/// A range holding every value (and zero), padded a little.
fn y_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let pad = (hi - lo).max(1.0) * 0.06;
    (lo - pad, hi + pad)
}

fn x_extent(series: &[Series], log: bool) -> (f64, f64) {
    let xs =
        || series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).filter(|x| x.is_finite() && (!log || *x > 0.0));
    let lo = xs().fold(f64::INFINITY, f64::min);
    let hi = xs().fold(f64::NEG_INFINITY, f64::max);
    match (lo.is_finite() && hi > lo, log) {
        (true, true) => (lo / 1.25, hi * 1.25),
        (true, false) => (lo - (hi - lo) * 0.03, hi + (hi - lo) * 0.03),
        (false, true) => (lo.min(1.0).max(1e-9) / 2.0, lo.min(1.0).max(1e-9) * 2.0),
        (false, false) => (if lo.is_finite() { lo - 0.5 } else { 0.0 }, if lo.is_finite() { lo + 0.5 } else { 1.0 }),
    }
}

/// A plot with one slot per category along x (centred on 0, 1, …; labels drawn by
/// [`category_labels`]), a value axis with grid lines, and the zero line.
fn category_chart<'a, DB: DrawingBackend + 'a>(
    root: &DrawingArea<DB, Shift>,
    area: &'a DrawingArea<DB, Shift>,
    ink: Ink,
    labels: &[&str],
    (y_lo, y_hi): (f64, f64),
    y_label: &str,
) -> std::result::Result<
    ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    DrawingAreaErrorKind<DB::ErrorType>,
> {
    let n = labels.len().max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .margin(ink.px(12.0))
        .x_label_area_size(label_room(root, ink, labels))
        .y_label_area_size(ink.px(72.0))
        .build_cartesian_2d(-0.5..n - 0.5, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc(y_label)
        .y_labels(8)
        .y_label_formatter(&tick)
        .label_style(ink.font(12.0))
        .axis_desc_style(ink.font(13.0))
        .bold_line_style(ink.line(GRID, 1.0))
        .light_line_style(TRANSPARENT)
        .draw()?;
    chart
        .draw_series(std::iter::once(PathElement::new(vec![(-0.5, 0.0), (n - 0.5, 0.0)], ink.line(AXIS_ZERO, 1.0))))?;
    Ok(chart)
}

/// Category labels under the plot, turned a quarter so long names do not collide.
fn category_labels<DB: DrawingBackend, X: Ranged<ValueType = f64>>(
    root: &DrawingArea<DB, Shift>,
    chart: &ChartContext<'_, DB, Cartesian2d<X, RangedCoordf64>>,
    ink: Ink,
    y_lo: f64,
    labels: &[&str],
) -> Drawn<DB> {
    let style = ink.font(12.0).transform(FontTransform::Rotate270).pos(Pos::new(HPos::Right, VPos::Center));
    for (g, label) in labels.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(g as f64, y_lo));
        root.draw(&Text::new(label.to_string(), (x, y + ink.px(6.0) as i32), style.clone()))?;
    }
    Ok(())
}

/// Room under the plot for the longest category label.
fn label_room<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, ink: Ink, labels: &[&str]) -> u32 {
    let font = ink.font(12.0);
    let widest = labels.iter().filter_map(|l| root.estimate_text_size(l, &font).ok()).map(|s| s.0).max().unwrap_or(0);
    widest + ink.px(14.0)
}

/// A legend as rows of (swatch, name) in the band above the plot.
fn legend_band<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, ink: Ink, entries: &[(String, Swatch)]) -> Drawn<DB> {
    let font = ink.font(12.0);
    let (width, _) = area.dim_in_pixel();
    let (mut x, mut y) = (ink.px(70.0) as i32, ink.px(10.0) as i32);
    for (name, swatch) in entries {
        let text_w = area.estimate_text_size(name, &font).map(|s| s.0).unwrap_or(100) as i32;
        let item = ink.px(30.0) as i32 + text_w + ink.px(18.0) as i32;
        if x + item > width as i32 && x > ink.px(70.0) as i32 {
            x = ink.px(70.0) as i32;
            y += ink.px(18.0) as i32;
        }
        swatch.draw(area, ink, (x, y))?;
        area.draw(&Text::new(
            name.clone(),
            (x + ink.px(28.0) as i32, y),
            font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        x += item;
    }
    Ok(())
}

fn legend_rows(area_width: u32, ink: Ink, names: impl Iterator<Item = usize>) -> u32 {
    // Estimated without a font at hand: about 7 px per character at 12 px.
    let (mut rows, mut x) = (1u32, 70.0);
    for chars in names {
        let item = 30.0 + chars as f64 * 7.0 + 18.0;
        if x + item > area_width as f64 / ink.k && x > 70.0 {
            rows += 1;
            x = 70.0;
        }
        x += item;
    }
    rows
}

#[derive(Clone, Copy)]
enum Swatch {
    Block(RGBColor),
    Tick,
    Line(RGBColor, bool),
}

impl Swatch {
    fn draw<DB: DrawingBackend>(self, area: &DrawingArea<DB, Shift>, ink: Ink, (x, y): (i32, i32)) -> Drawn<DB> {
        let w = ink.px(22.0) as i32;
        let half = ink.px(5.0) as i32;
        match self {
            Swatch::Block(c) => area.draw(&Rectangle::new([(x, y - half), (x + w, y + half)], c.filled())),
            Swatch::Tick => area.draw(&PathElement::new(vec![(x, y), (x + w, y)], ink.line(BLACK, 2.0))),
            Swatch::Line(c, false) => area.draw(&PathElement::new(vec![(x, y), (x + w, y)], ink.line(c, 3.0))),
            Swatch::Line(c, true) => {
                area.draw(&DashedPathElement::new(vec![(x, y), (x + w, y)], ink.px(5.0), ink.px(3.0), ink.line(c, 3.0)))
            }
        }
    }
}

fn bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    area: &DrawingArea<DB, Shift>,
    ink: Ink,
    y_label: &str,
    series: &[String],
    groups: &[(String, Vec<Bar>)],
) -> Drawn<DB> {
    let mut entries: Vec<(String, Swatch)> = series
        .iter()
        .enumerate()
        .map(|(k, n)| (format!("{n} (ours)"), Swatch::Block(PALETTE[k % PALETTE.len()])))
        .collect();
    entries.push(("the paper's mean".into(), Swatch::Tick));
    let rows = legend_rows(area.dim_in_pixel().0, ink, entries.iter().map(|e| e.0.chars().count()));
    let (legend, plot) = area.split_vertically(ink.px(12.0 + 18.0 * rows as f64));
    legend_band(&legend, ink, &entries)?;

    let labels: Vec<&str> = groups.iter().map(|g| g.0.as_str()).collect();
    let (y_lo, y_hi) =
        y_range(groups.iter().flat_map(|(_, b)| b.iter().flat_map(|b| [b.value, b.reference])).flatten());
    let mut chart = category_chart(root, &plot, ink, &labels, (y_lo, y_hi), y_label)?;
    let per = series.len().max(1) as f64;
    let width = 0.8 / per;
    for (g, (_, row)) in groups.iter().enumerate() {
        for (k, bar) in row.iter().enumerate() {
            let x0 = g as f64 - 0.4 + k as f64 * width;
            let x1 = x0 + width * 0.92;
            if let Some(v) = bar.value.filter(|v| v.is_finite()) {
                let color = PALETTE[k % PALETTE.len()];
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, v.min(0.0)), (x1, v.max(0.0))],
                    color.filled(),
                )))?;
            }
            if let Some(r) = bar.reference.filter(|r| r.is_finite()) {
                chart.draw_series(std::iter::once(PathElement::new(vec![(x0, r), (x1, r)], ink.line(BLACK, 2.0))))?;
            }
        }
    }
    category_labels(root, &chart, ink, y_lo, &labels)
}

/// Formats the x and the y tick labels.
type TickFormats = (fn(&f64) -> String, fn(&f64) -> String);

/// Both axes described and labelled, light grid lines: every chart's frame but the
/// category charts' (which label their x slots themselves).
fn mesh<
    DB: DrawingBackend,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    ink: Ink,
    (x_label, y_label): (&str, &str),
    (x_format, y_format): TickFormats,
) -> Drawn<DB> {
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .label_style(ink.font(12.0))
        .axis_desc_style(ink.font(13.0))
        .bold_line_style(ink.line(GRID, 1.0))
        .light_line_style(TRANSPARENT)
        .draw()
}

fn lines<'a, DB, X, Y>(
    mut chart: ChartContext<'a, DB, Cartesian2d<X, Y>>,
    (x_format, y_format): TickFormats,
    ink: Ink,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Drawn<DB>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    mesh(&mut chart, ink, (x_label, y_label), (x_format, y_format))?;
    for (k, line) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let style = ink.line(color, 1.5);
        let line_dashed = line.dashed || k >= PALETTE.len();
        let points: Vec<(f64, f64)> =
            line.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
        let drawn = if line_dashed {
            chart.draw_series(DashedLineSeries::new(points, ink.px(6.0), ink.px(4.0), style))?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        let dashed = line_dashed;
        drawn.label(line.name.clone()).legend(move |(x, y)| {
            if dashed {
                DashedPathElement::new(
                    vec![(x, y), (x + ink.px(22.0) as i32, y)],
                    ink.px(5.0),
                    ink.px(3.0),
                    ink.line(color, 3.0),
                )
                .into_dyn()
            } else {
                PathElement::new(vec![(x, y), (x + ink.px(22.0) as i32, y)], ink.line(color, 3.0)).into_dyn()
            }
        });
        let bars =
            line.points.iter().zip(&line.spread).filter(|(p, e)| p.0.is_finite() && p.1.is_finite() && e.is_finite());
        chart.draw_series(bars.map(|(&(x, y), &e)| {
            ErrorBar::new_vertical(x, y - e, y, y + e, color.filled().stroke_width(ink.px(1.0).max(1)), ink.px(8.0))
        }))?;
        if line.marked || !line.spread.is_empty() {
            chart.draw_series(points_marked(&line.points).map(|p| Circle::new(p, ink.px(3.0), color.filled())))?;
        }
    }
    let corner = emptiest_corner(&chart, series);
    chart
        .configure_series_labels()
        .position(corner)
        .margin(ink.px(8.0))
        .legend_area_size(ink.px(30.0))
        .label_font(ink.font(12.0))
        .background_style(WHITE.mix(0.85))
        .border_style(ink.line(GRID, 1.0))
        .draw()
}

/// The plot corner with the fewest data points under where a legend would go.
fn emptiest_corner<DB: DrawingBackend, X: Ranged<ValueType = f64>, Y: Ranged<ValueType = f64>>(
    chart: &ChartContext<'_, DB, Cartesian2d<X, Y>>,
    series: &[Series],
) -> SeriesLabelPosition {
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let (w, h) = ((xs.end - xs.start) as f64, (ys.end - ys.start) as f64);
    let pixels: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| points_marked(&s.points))
        .map(|p| {
            let (x, y) = chart.backend_coord(&p);
            ((x - xs.start) as f64 / w, (y - ys.start) as f64 / h)
        })
        .collect();
    let crowd = |left: bool, top: bool| {
        pixels
            .iter()
            .filter(|(x, y)| (if left { *x < 0.4 } else { *x > 0.6 }) && (if top { *y < 0.35 } else { *y > 0.65 }))
            .count()
    };
    [
        (SeriesLabelPosition::UpperLeft, crowd(true, true)),
        (SeriesLabelPosition::UpperRight, crowd(false, true)),
        (SeriesLabelPosition::LowerLeft, crowd(true, false)),
        (SeriesLabelPosition::LowerRight, crowd(false, false)),
    ]
    .into_iter()
    .min_by_key(|c| c.1)
    .map(|c| c.0)
    .unwrap_or(SeriesLabelPosition::UpperLeft)
}

fn points_marked(points: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite())
}

fn map<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    area: &DrawingArea<DB, Shift>,
    ink: Ink,
    paths: &[Path2],
    markers: &[(String, [f64; 2])],
) -> Drawn<DB> {
    let (w, _) = area.dim_in_pixel();
    let (plot, legend) = area.split_horizontally(w - ink.px(180.0));
    let (margin, x_room, y_room) = (ink.px(12.0), ink.px(44.0), ink.px(72.0));
    let (pw, ph) = plot.dim_in_pixel();
    let (pw, ph) = ((pw - 2 * margin - y_room) as f64, (ph - 2 * margin - x_room) as f64);

    let all = || paths.iter().flat_map(|p| p.points.iter()).chain(markers.iter().map(|m| &m.1));
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in all().filter(|p| p[0].is_finite() && p[1].is_finite()) {
        x_lo = x_lo.min(p[0]);
        x_hi = x_hi.max(p[0]);
        y_lo = y_lo.min(p[1]);
        y_hi = y_hi.max(p[1]);
    }
    if !(x_lo.is_finite() && y_lo.is_finite()) {
        (x_lo, x_hi, y_lo, y_hi) = (0.0, 1.0, 0.0, 1.0);
    }
    // One scale for both axes, the data centred.
    let scale = (pw / ((x_hi - x_lo).max(1.0) * 1.08)).min(ph / ((y_hi - y_lo).max(1.0) * 1.08));
    let (xc, yc) = ((x_lo + x_hi) / 2.0, (y_lo + y_hi) / 2.0);
    let (hx, hy) = (pw / scale / 2.0, ph / scale / 2.0);
    let mut chart = ChartBuilder::on(&plot)
        .margin(margin)
        .x_label_area_size(x_room)
        .y_label_area_size(y_room)
        .build_cartesian_2d(xc - hx..xc + hx, yc - hy..yc + hy)?;
    mesh(&mut chart, ink, ("x", "y"), (tick, tick))?;
    for path in paths {
        let style = ink.line(path.color, 2.0);
        chart.draw_series(LineSeries::new(path.points.iter().map(|p| (p[0], p[1])), style))?;
        let (Some(a), Some(b)) = (path.points.first(), path.points.last()) else { continue };
        chart.draw_series(std::iter::once(Circle::new((a[0], a[1]), ink.px(4.0), path.color.filled())))?;
        // The arrowhead points along the last segment longer than two pixels.
        let far = |q: &&[f64; 2]| (q[0] - b[0]).hypot(q[1] - b[1]) * scale > ink.f(2.0);
        let prev = path.points.iter().rev().find(far).unwrap_or(a);
        let (dx, dy) = (b[0] - prev[0], b[1] - prev[1]);
        let len = dx.hypot(dy).max(1e-12);
        let (ux, uy) = (dx / len, dy / len);
        let (long, wide) = (ink.f(11.0) / scale, ink.f(5.0) / scale);
        let corner = |side: f64| (b[0] - long * ux - side * wide * uy, b[1] - long * uy + side * wide * ux);
        chart.draw_series(std::iter::once(Polygon::new(
            vec![(b[0], b[1]), corner(1.0), corner(-1.0)],
            path.color.filled(),
        )))?;
    }
    for (name, m) in markers {
        chart.draw_series(std::iter::once(Circle::new((m[0], m[1]), ink.px(10.0), ink.line(ALERT, 2.0))))?;
        let (x, y) = chart.backend_coord(&(m[0], m[1]));
        let at = (x + ink.px(13.0) as i32, y - ink.px(10.0) as i32);
        root.draw(&Text::new(name.clone(), at, ink.font(12.0).color(&ALERT).pos(Pos::new(HPos::Left, VPos::Center))))?;
    }
    for (k, path) in paths.iter().enumerate() {
        let y = ink.px(24.0 + 20.0 * k as f64) as i32;
        Swatch::Line(path.color, false).draw(&legend, ink, (ink.px(6.0) as i32, y))?;
        let style = ink.font(12.0).pos(Pos::new(HPos::Left, VPos::Center));
        legend.draw(&Text::new(path.name.clone(), (ink.px(34.0) as i32, y), style))?;
    }
    Ok(())
}

fn strips<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    area: &DrawingArea<DB, Shift>,
    ink: Ink,
    y_label: &str,
    columns: &[Strip],
    references: &[(String, f64)],
) -> Drawn<DB> {
    let labels: Vec<&str> = columns.iter().map(|c| c.label.as_str()).collect();
    let all = columns.iter().flat_map(|c| c.values.iter().copied()).chain(references.iter().map(|r| r.1));
    let (y_lo, y_hi) = y_range(all);
    let n = columns.len().max(1) as f64;
    let mut chart = category_chart(root, area, ink, &labels, (y_lo, y_hi), y_label)?;
    // Labels go at the right end unless that would print over the previous right-hand one.
    let mut right_labels: Vec<i32> = vec![];
    for (name, v) in references {
        chart.draw_series(std::iter::once(DashedPathElement::new(
            vec![(-0.5, *v), (n - 0.5, *v)],
            ink.px(6.0),
            ink.px(4.0),
            ink.line(ALERT, 1.0),
        )))?;
        let y = chart.backend_coord(&(n - 0.5, *v)).1;
        let right = right_labels.iter().all(|&other| (other - y).abs() > ink.px(15.0) as i32);
        let (x, anchor, shift) = if right {
            right_labels.push(y);
            (n - 0.5, HPos::Right, -(ink.px(4.0) as i32))
        } else {
            (-0.5, HPos::Left, ink.px(4.0) as i32)
        };
        let px = chart.backend_coord(&(x, *v)).0;
        let style = ink.font(12.0).color(&ALERT).pos(Pos::new(anchor, VPos::Bottom));
        root.draw(&Text::new(format!("{name} ({v:.0})"), (px + shift, y - ink.px(3.0) as i32), style))?;
    }
    for (k, column) in columns.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let c = k as f64;
        let count = column.values.len();
        chart.draw_series(column.values.iter().enumerate().map(|(j, &v)| {
            let dx = if count > 1 { (j as f64 / (count - 1) as f64 - 0.5) * 0.4 } else { 0.0 };
            Circle::new((c + dx, v), ink.px(3.0), color.mix(0.65).filled())
        }))?;
        if count > 0 {
            let (mean, std) = adversary::eval::mean_std(&column.values);
            chart.draw_series([
                PathElement::new(vec![(c - 0.3, mean), (c + 0.3, mean)], ink.line(BLACK, 3.0)),
                PathElement::new(vec![(c, mean - std), (c, mean + std)], ink.line(BLACK, 1.0)),
            ])?;
        }
    }
    category_labels(root, &chart, ink, y_lo, &labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(png: &[u8]) -> (u32, u32, Vec<u8>) {
        let mut reader = png::Decoder::new(std::io::Cursor::new(png)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn strip_chart() -> Chart {
        Chart::Strips {
            title: "study".into(),
            y_label: "total reward".into(),
            strips: vec![
                Strip { label: "defaults".into(), values: vec![-2400.0, -2100.0, -2700.0] },
                Strip { label: "sracos".into(), values: vec![-1200.0, -900.0] },
            ],
            references: vec![("paper".into(), -1337.0)],
        }
    }

    #[test]
    fn png_and_svg_are_drawn_from_the_same_data() {
        let chart = strip_chart();
        let svg = chart.svg().unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        for text in ["study", "total reward", "defaults", "sracos", "paper (-1337)"] {
            assert!(svg.contains(text), "the SVG lacks {text:?}");
        }
        let (w, h, rgb) = decode(&chart.png().unwrap());
        assert_eq!((w, h), chart.size(PNG_SCALE));
        // Text and marks were rasterized: the first palette colour and black are both present.
        let has = |c: [u8; 3]| rgb.chunks(3).any(|p| p == c);
        assert!(has([0, 0, 0]) && has([0xc0, 0x30, 0x30]), "no black or reference ink in the PNG");
        let dark = rgb.chunks(3).filter(|p| p.iter().all(|&v| v < 96)).count();
        assert!(dark > 500, "only {dark} dark pixels: the text was not drawn");
    }

    #[test]
    fn charts_are_deterministic_and_survive_empty_or_non_finite_data() {
        let empty = [
            Chart::Percentiles { title: "t".into(), series: vec![] },
            Chart::Bars { title: "t".into(), y_label: "y".into(), series: vec![], groups: vec![] },
            Chart::Lines { title: "t".into(), x_label: "x".into(), y_label: "y".into(), series: vec![], log_x: true },
            Chart::Map { title: "t".into(), paths: vec![], markers: vec![] },
            Chart::Strips { title: "t".into(), y_label: "y".into(), strips: vec![], references: vec![] },
            Chart::Lines {
                title: "t".into(),
                x_label: "x".into(),
                y_label: "y".into(),
                series: vec![Series {
                    name: "s".into(),
                    points: vec![(1.0, f64::NAN), (2.0, 3.0)],
                    spread: vec![],
                    dashed: true,
                    marked: true,
                }],
                log_x: false,
            },
        ];
        for chart in &empty {
            let svg = chart.svg().unwrap();
            assert!(!svg.contains("NaN") && !svg.contains("inf"), "{chart:?}");
            assert_eq!(chart.png().unwrap(), chart.png().unwrap());
        }
    }

    #[test]
    fn write_file_refuses_an_unknown_format() {
        let dir = std::env::temp_dir().join(format!("zo-chart-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let err = strip_chart().write_file(&dir.join("plot.jpg")).unwrap_err().to_string();
        assert!(err.contains(".svg or .png"), "{err}");
        assert!(!dir.join("plot.jpg").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
