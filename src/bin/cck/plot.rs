//! Small chart helpers on top of plotters' SVG backend for `cck reproduce`: multi-panel figures
//! of line charts (linear or log y), marker scatters (e.g. eigenvalues in the complex plane with
//! the unit circle) and reference lines. Non-finite points (and non-positive ones on a log axis)
//! are skipped; a line is broken where they occur.

use plotters::chart::SeriesAnno;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// The font family every text element uses (registered from the bundled DejaVu Sans).
pub const FONT: &str = "sans-serif";

static FONT_ONCE: Once = Once::new();

/// Registers the bundled font with plotters' ab_glyph text layout (once per process).
pub fn register_font() {
    FONT_ONCE.call_once(|| {
        // The bundled file is a valid TrueType font; failure would only mean a broken build.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../../../assets/DejaVuSans.ttf"),
        );
    });
}

/// A colour-blind-friendly qualitative palette (Tableau 10).
pub const PALETTE: [RGBColor; 10] = [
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
];

/// Colour `i` of [`PALETTE`] (cycling).
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Marker shapes for scatter series.
#[allow(dead_code)] // a general helper: not every variant is used by every figure
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Dot,
    Cross,
    Triangle,
    Square,
}

/// How a series is drawn.
#[allow(dead_code)] // a general helper: not every variant is used by every figure
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// A solid polyline of the given stroke width.
    Line(u32),
    /// A dashed polyline of the given stroke width.
    Dashed(u32),
    /// Markers only, of the given size.
    Points(Marker, u32),
    /// A polyline with markers of the given size at its points.
    LineMarkers(Marker, u32),
}

/// One data series of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend entry; empty = not in the legend.
    pub label: String,
    pub color: RGBColor,
    pub kind: Kind,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn line(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
        Series {
            label: label.into(),
            color,
            kind: Kind::Line(2),
            points,
        }
    }

    pub fn points(
        label: impl Into<String>,
        color: RGBColor,
        marker: Marker,
        points: Vec<(f64, f64)>,
    ) -> Series {
        Series {
            label: label.into(),
            color,
            kind: Kind::Points(marker, 5),
            points,
        }
    }

    pub fn with_kind(mut self, kind: Kind) -> Series {
        self.kind = kind;
        self
    }
}

/// Where a panel's legend goes.
#[allow(dead_code)] // a general helper: not every variant is used by every figure
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Legend {
    None,
    UpperRight,
    UpperLeft,
    LowerRight,
    LowerLeft,
    MiddleRight,
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Logarithmic y axis (base 10).
    pub log_y: bool,
    /// Fixed axis ranges; `None` = fitted to the data (with a margin).
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// Horizontal reference lines (dashed grey): (y, label; empty = unlabelled).
    pub hlines: Vec<(f64, String)>,
    /// Vertical reference lines (dashed grey).
    pub vlines: Vec<f64>,
    /// Draw the unit circle and the axes (thin grey) where they are in view, and keep one unit
    /// the same length on both axes (the shorter range is widened about its centre).
    pub unit_circle: bool,
    pub legend: Legend,
}

impl Panel {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            log_y: false,
            x_range: None,
            y_range: None,
            hlines: Vec::new(),
            vlines: Vec::new(),
            unit_circle: false,
            legend: Legend::UpperRight,
        }
    }
}

/// A grid of panels with an overall title, written as one SVG.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    /// Pixel size of the whole figure.
    pub size: (u32, u32),
    /// Panel grid (rows, columns); panels fill it row by row.
    pub grid: (usize, usize),
    pub panels: Vec<Panel>,
    /// Entries of a legend strip under the title, shared by all panels (label, colour, kind);
    /// empty = none (panels may still have their own legends).
    pub legend: Vec<(String, RGBColor, Kind)>,
}

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("plotting: {e:?}")
}

/// Finite values only (and, on a log axis, positive y).
fn usable(p: &(f64, f64), log_y: bool) -> bool {
    p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0)
}

/// Splits a polyline at unusable points.
fn segments(points: &[(f64, f64)], log_y: bool) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for p in points {
        if usable(p, log_y) {
            cur.push(*p);
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo <= hi).then_some((lo, hi))
}

/// A linear range with 5 % margins (a degenerate range is widened).
fn pad_linear((lo, hi): (f64, f64)) -> (f64, f64) {
    let span = hi - lo;
    let m = if span > 0.0 {
        0.05 * span
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - m, hi + m)
}

/// A log range with margins of a quarter decade at each end (at least one decade).
fn pad_log((lo, hi): (f64, f64)) -> (f64, f64) {
    let (a, b) = (lo.log10(), hi.log10());
    let (a, b) = if b - a < 1.0 {
        ((a + b) / 2.0 - 0.5, (a + b) / 2.0 + 0.5)
    } else {
        (a, b)
    };
    (10f64.powf(a - 0.25), 10f64.powf(b + 0.25))
}

/// Labelled and light ticks of a log axis over `(lo, hi)` (0 < lo < hi). The labels are the
/// decades, with 2 and 5 between them where the range spans fewer than three decades and every
/// other decade where it spans more than twelve; the light lines are the integer multiples 1–9
/// of each decade. Written here because plotters' own log ticks draw a hundred light lines a
/// decade and label the decade above twice on short ranges.
fn log_ticks((lo, hi): (f64, f64)) -> (Vec<f64>, Vec<f64>) {
    let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let span = hi.log10() - lo.log10();
    let (mults, step): (&[f64], i32) = if span < 3.0 {
        (&[1.0, 2.0, 5.0], 1)
    } else if span > 12.0 {
        (&[1.0], 2)
    } else {
        (&[1.0], 1)
    };
    let inside = |v: &f64| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12);
    let mut bold = Vec::new();
    let mut light = Vec::new();
    for e in a..=b {
        let decade = 10f64.powi(e);
        if e.rem_euclid(step) == 0 {
            bold.extend(mults.iter().map(|m| m * decade).filter(inside));
        }
        light.extend((1..10).map(|m| m as f64 * decade).filter(inside));
    }
    (bold, light)
}

/// Compact tick labels: 0, 0.05, 1.5, 200, 1e-3, 2.5e4.
pub fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { String::new() };
    }
    let a = v.abs();
    if (1e-3..1e4).contains(&a) {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    } else {
        let mut e = a.log10().floor() as i32;
        let mut m = v / 10f64.powi(e);
        if (m.abs() - 10.0).abs() < 1e-9 {
            m /= 10.0;
            e += 1;
        }
        let ms = format!("{m:.2}");
        let ms = ms.trim_end_matches('0').trim_end_matches('.');
        match ms {
            "1" => format!("1e{e}"),
            "-1" => format!("-1e{e}"),
            _ => format!("{ms}e{e}"),
        }
    }
}

/// Rounds a tick value that is zero up to floating-point noise (e.g. −5.55e-17) to 0.
fn snap(v: f64, (lo, hi): (f64, f64)) -> f64 {
    if v.abs() <= 1e-9 * (hi - lo).abs() {
        0.0
    } else {
        v
    }
}

/// Pixel sizes of the chart decorations (also used to equalise axis scales).
const MARGIN: u32 = 12;
const X_LABEL_AREA: u32 = 45;
const Y_LABEL_AREA: u32 = 75;
const CAPTION: u32 = 28;

impl Figure {
    /// Renders the figure to `path` as SVG.
    pub fn write_svg(&self, path: &Path) -> Result<(), String> {
        register_font();
        let root = SVGBackend::new(path, self.size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let body = if self.title.is_empty() {
            root.clone()
        } else {
            root.titled(&self.title, (FONT, 22).into_font().color(&BLACK))
                .map_err(err)?
        };
        let body = if self.legend.is_empty() {
            body
        } else {
            let rows = legend_rows(&body, &self.legend);
            let (strip, rest) = body.split_vertically(LEGEND_ROW * rows.len() as u32 + 8);
            draw_legend_strip(&strip, &self.legend, &rows)?;
            rest
        };
        let areas = body.split_evenly(self.grid);
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(err)?;
        Ok(())
    }
}

const LEGEND_ROW: u32 = 24;
const LEGEND_ICON: i32 = 26;
const LEGEND_GAP: i32 = 28;

fn legend_style() -> TextStyle<'static> {
    (FONT, 14).into_font().color(&BLACK)
}

/// Splits legend entries into centred rows that fit the width: per row, (first, end, width).
fn legend_rows<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, RGBColor, Kind)],
) -> Vec<(usize, usize, i32)> {
    let width = area.dim_in_pixel().0 as i32 - 40;
    let w: Vec<i32> = entries
        .iter()
        .map(|(l, _, _)| {
            let tw = area
                .estimate_text_size(l, &legend_style())
                .map_or(8 * l.chars().count() as i32, |s| s.0 as i32);
            LEGEND_ICON + 6 + tw
        })
        .collect();
    let mut rows = Vec::new();
    let (mut first, mut acc) = (0, 0);
    for (i, wi) in w.iter().enumerate() {
        let add = if i == first { *wi } else { LEGEND_GAP + wi };
        if i > first && acc + add > width {
            rows.push((first, i, acc));
            first = i;
            acc = *wi;
        } else {
            acc += add;
        }
    }
    if first < entries.len() {
        rows.push((first, entries.len(), acc));
    }
    rows
}

fn draw_legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, RGBColor, Kind)],
    rows: &[(usize, usize, i32)],
) -> Result<(), String> {
    let width = area.dim_in_pixel().0 as i32;
    let style = legend_style().pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Left,
        plotters::style::text_anchor::VPos::Center,
    ));
    for (r, &(first, end, total)) in rows.iter().enumerate() {
        let y = 4 + LEGEND_ROW as i32 * r as i32 + LEGEND_ROW as i32 / 2;
        let mut x = (width - total) / 2;
        for (label, color, kind) in &entries[first..end] {
            let (color, kind) = (*color, *kind);
            let c = (x + LEGEND_ICON / 2, y);
            match kind {
                Kind::Line(w) | Kind::Dashed(w) | Kind::LineMarkers(_, w) => {
                    let w = if let Kind::LineMarkers(..) = kind {
                        2
                    } else {
                        w.max(2)
                    };
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + LEGEND_ICON, y)],
                        color.stroke_width(w),
                    ))
                    .map_err(err)?;
                }
                Kind::Points(..) => {}
            }
            if let Kind::Points(m, s) | Kind::LineMarkers(m, s) = kind {
                let s = s as i32;
                match m {
                    Marker::Circle => area.draw(&Circle::new(c, s, color.stroke_width(2))),
                    Marker::Dot => area.draw(&Circle::new(c, s, color.filled())),
                    Marker::Cross => area.draw(&Cross::new(c, s, color.stroke_width(2))),
                    Marker::Triangle => area.draw(&TriangleMarker::new(c, s + 2, color.filled())),
                    Marker::Square => area.draw(&Rectangle::new(
                        [(c.0 - s, c.1 - s), (c.0 + s, c.1 + s)],
                        color.filled(),
                    )),
                }
                .map_err(err)?;
            }
            area.draw(&Text::new(
                label.clone(),
                (x + LEGEND_ICON + 6, y),
                style.clone(),
            ))
            .map_err(err)?;
            let tw = area
                .estimate_text_size(label, &legend_style())
                .map_or(8 * label.chars().count() as i32, |s| s.0 as i32);
            x += LEGEND_ICON + 6 + tw + LEGEND_GAP;
        }
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
) -> Result<(), String> {
    let pts = || {
        p.series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|q| usable(q, p.log_y))
    };
    let mut x_range = match p.x_range {
        Some(r) => r,
        None => pad_linear(extent(pts().map(|q| q.0)).unwrap_or((0.0, 1.0))),
    };
    let mut y_range = match p.y_range {
        Some(r) => r,
        None => {
            let ys = pts().map(|q| q.1).chain(
                p.hlines
                    .iter()
                    .map(|h| h.0)
                    .filter(|v| v.is_finite() && (!p.log_y || *v > 0.0)),
            );
            let e = extent(ys);
            if p.log_y {
                pad_log(e.unwrap_or((1e-3, 1.0)))
            } else {
                pad_linear(e.unwrap_or((0.0, 1.0)))
            }
        }
    };
    if p.unit_circle {
        // One unit equally long on both axes: widen the range that is too short.
        let (w, h) = area.dim_in_pixel();
        let pw = w.saturating_sub(2 * MARGIN + Y_LABEL_AREA).max(10) as f64;
        let ph = h
            .saturating_sub(2 * MARGIN + X_LABEL_AREA + CAPTION)
            .max(10) as f64;
        let (sx, sy) = ((x_range.1 - x_range.0) / pw, (y_range.1 - y_range.0) / ph);
        if sx > sy {
            let c = (y_range.0 + y_range.1) / 2.0;
            let half = sx * ph / 2.0;
            y_range = (c - half, c + half);
        } else {
            let c = (x_range.0 + x_range.1) / 2.0;
            let half = sy * pw / 2.0;
            x_range = (c - half, c + half);
        }
    }
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&p.title, (FONT, 17).into_font().color(&BLACK))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA);
    if p.log_y {
        let (bold, light) = log_ticks(y_range);
        let y = (y_range.0..y_range.1).log_scale().with_key_points(bold).with_light_points(light);
        let chart = builder.build_cartesian_2d(x_range.0..x_range.1, y).map_err(err)?;
        finish(chart, p, x_range, y_range)
    } else {
        let chart = builder
            .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
            .map_err(err)?;
        finish(chart, p, x_range, y_range)
    }
}

/// Draws markers at `pts`; evaluates to the `SeriesAnno` (one concrete element type per arm:
/// plotters would need a boxed `DynElement` to be 'static).
macro_rules! draw_markers {
    ($chart:expr, $marker:expr, $size:expr, $color:expr, $pts:expr) => {{
        let s = $size as i32;
        let c = $color;
        let pts = $pts;
        match $marker {
            Marker::Circle => $chart.draw_series(
                pts.into_iter()
                    .map(|q| Circle::new(q, s, c.stroke_width(2))),
            ),
            Marker::Dot => {
                $chart.draw_series(pts.into_iter().map(|q| Circle::new(q, s, c.filled())))
            }
            Marker::Cross => {
                $chart.draw_series(pts.into_iter().map(|q| Cross::new(q, s, c.stroke_width(2))))
            }
            Marker::Triangle => $chart.draw_series(
                pts.into_iter()
                    .map(|q| TriangleMarker::new(q, s + 2, c.filled())),
            ),
            Marker::Square => $chart.draw_series(
                pts.into_iter()
                    .map(|q| EmptyElement::at(q) + Rectangle::new([(-s, -s), (s, s)], c.filled())),
            ),
        }
    }};
}

/// Sets the legend icon of a series: its line, its marker, or both.
fn set_legend<'a, DB: DrawingBackend + 'a>(
    anno: &mut SeriesAnno<'a, DB>,
    kind: Kind,
    color: RGBColor,
) {
    // Each arm hands plotters a concrete element type (a boxed `DynElement` would have to be
    // 'static there).
    macro_rules! icon {
        ($shape:expr) => {{
            anno.legend(move |(x, y)| EmptyElement::at((x + 11, y)) + $shape);
        }};
        (line, $shape:expr) => {{
            anno.legend(move |(x, y)| {
                EmptyElement::at((x + 11, y))
                    + PathElement::new(vec![(-11, 0), (11, 0)], color.stroke_width(2))
                    + $shape
            });
        }};
    }
    match kind {
        Kind::Line(w) | Kind::Dashed(w) => {
            icon!(PathElement::new(
                vec![(-11, 0), (11, 0)],
                color.stroke_width(w)
            ))
        }
        Kind::Points(m, s) => {
            let s = s as i32;
            match m {
                Marker::Circle => icon!(Circle::new((0, 0), s, color.stroke_width(2))),
                Marker::Dot => icon!(Circle::new((0, 0), s, color.filled())),
                Marker::Cross => icon!(Cross::new((0, 0), s, color.stroke_width(2))),
                Marker::Triangle => icon!(TriangleMarker::new((0, 0), s + 2, color.filled())),
                Marker::Square => icon!(Rectangle::new([(-s, -s), (s, s)], color.filled())),
            }
        }
        Kind::LineMarkers(m, s) => {
            let s = s as i32;
            match m {
                Marker::Circle => icon!(line, Circle::new((0, 0), s, color.stroke_width(2))),
                Marker::Dot => icon!(line, Circle::new((0, 0), s, color.filled())),
                Marker::Cross => icon!(line, Cross::new((0, 0), s, color.stroke_width(2))),
                Marker::Triangle => {
                    icon!(line, TriangleMarker::new((0, 0), s + 2, color.filled()))
                }
                Marker::Square => icon!(line, Rectangle::new([(-s, -s), (s, s)], color.filled())),
            }
        }
    }
}

fn finish<'a, DB, Y>(
    mut chart: ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    p: &Panel,
    x_range: (f64, f64),
    y_range: (f64, f64),
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let grey = RGBColor(120, 120, 120);
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .axis_desc_style((FONT, 15))
        .label_style((FONT, 13))
        .x_labels(8)
        .y_labels(if p.log_y { 12 } else { 8 })
        .x_label_formatter(&|v| tick(snap(*v, x_range)))
        .y_label_formatter(&|v| {
            if p.log_y {
                tick(*v)
            } else {
                tick(snap(*v, y_range))
            }
        })
        .bold_line_style(RGBColor(215, 215, 215).stroke_width(1))
        .light_line_style(RGBColor(242, 242, 242).stroke_width(1))
        .draw()
        .map_err(err)?;

    if p.unit_circle {
        let inside = |(x, y): (f64, f64)| {
            x >= x_range.0 && x <= x_range.1 && y >= y_range.0 && y <= y_range.1
        };
        // The circle, split where it leaves the visible window.
        let mut segs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for i in 0..=2880 {
            let a = i as f64 / 2880.0 * std::f64::consts::TAU;
            let q = (a.cos(), a.sin());
            if inside(q) {
                segs.last_mut().unwrap().push(q);
            } else if !segs.last().unwrap().is_empty() {
                segs.push(Vec::new());
            }
        }
        for s in segs.into_iter().filter(|s| s.len() > 1) {
            chart
                .draw_series(LineSeries::new(s, grey.stroke_width(1)))
                .map_err(err)?;
        }
        let axes_color = RGBColor(190, 190, 190);
        if y_range.0 < 0.0 && y_range.1 > 0.0 {
            chart
                .draw_series(LineSeries::new(
                    vec![(x_range.0, 0.0), (x_range.1, 0.0)],
                    axes_color.stroke_width(1),
                ))
                .map_err(err)?;
        }
        if x_range.0 < 0.0 && x_range.1 > 0.0 {
            chart
                .draw_series(LineSeries::new(
                    vec![(0.0, y_range.0), (0.0, y_range.1)],
                    axes_color.stroke_width(1),
                ))
                .map_err(err)?;
        }
    }
    for (y, label) in &p.hlines {
        if !(y.is_finite() && (!p.log_y || *y > 0.0)) {
            continue;
        }
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x_range.0, *y), (x_range.1, *y)],
                6,
                4,
                grey.stroke_width(1),
            ))
            .map_err(err)?;
        if !label.is_empty() {
            let x = x_range.1 - 0.005 * (x_range.1 - x_range.0);
            let style = (FONT, 12).into_font().color(&RGBColor(70, 70, 70)).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Right,
                    plotters::style::text_anchor::VPos::Bottom,
                ),
            );
            chart
                .draw_series(std::iter::once(Text::new(label.clone(), (x, *y), style)))
                .map_err(err)?;
        }
    }
    for x in &p.vlines {
        if x.is_finite() {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(*x, y_range.0), (*x, y_range.1)],
                    6,
                    4,
                    grey.stroke_width(1),
                ))
                .map_err(err)?;
        }
    }

    let mut any_label = false;
    for s in &p.series {
        let color = s.color;
        let kind = s.kind;
        let segs = segments(&s.points, p.log_y);
        let mut labelled = false;
        let label = s.label.clone();
        let register = |anno: &mut SeriesAnno<'a, DB>| {
            if !label.is_empty() {
                set_legend(anno.label(label.as_str()), kind, color);
            }
        };
        match kind {
            Kind::Line(_) | Kind::Dashed(_) | Kind::LineMarkers(..) => {
                let w = match kind {
                    Kind::Line(w) | Kind::Dashed(w) => w,
                    _ => 2,
                };
                for seg in &segs {
                    let anno = if let Kind::Dashed(_) = kind {
                        chart.draw_series(DashedLineSeries::new(
                            seg.clone(),
                            8,
                            5,
                            color.stroke_width(w),
                        ))
                    } else {
                        chart.draw_series(LineSeries::new(seg.clone(), color.stroke_width(w)))
                    }
                    .map_err(err)?;
                    if !labelled {
                        register(anno);
                        labelled = true;
                    }
                }
                if let Kind::LineMarkers(m, size) = kind {
                    let pts: Vec<(f64, f64)> = segs.concat();
                    draw_markers!(chart, m, size, color, pts).map_err(err)?;
                }
            }
            Kind::Points(m, size) => {
                let pts: Vec<(f64, f64)> = segs.concat();
                let anno = draw_markers!(chart, m, size, color, pts).map_err(err)?;
                register(anno);
                labelled = true;
            }
        }
        if labelled && !s.label.is_empty() {
            any_label = true;
        }
    }
    if any_label && p.legend != Legend::None {
        let pos = match p.legend {
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
            Legend::MiddleRight => SeriesLabelPosition::MiddleRight,
            _ => SeriesLabelPosition::UpperRight,
        };
        chart
            .configure_series_labels()
            .position(pos)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn log_ticks_label_each_value_once_and_stay_in_range() {
        // Under three decades: 1, 2, 5 of each decade; each value once (plotters gave 100 twice).
        let (bold, light) = super::log_ticks((3.0, 300.0));
        assert_eq!(bold, vec![5.0, 10.0, 20.0, 50.0, 100.0, 200.0]);
        assert_eq!(light.len(), 7 + 9 + 3); // 3–9, 10–90, 100–300
        assert!(light.windows(2).all(|w| w[0] < w[1]));
        // Between three and twelve decades: the decades.
        let (bold, _) = super::log_ticks((0.5, 2e5));
        assert_eq!(bold, vec![1.0, 10.0, 100.0, 1e3, 1e4, 1e5]);
        // Wider: every other decade.
        let (bold, _) = super::log_ticks((1e-9, 1e6));
        assert_eq!(bold.len(), 8);
        assert!(bold.iter().all(|v| (v.log10().round() as i32).rem_euclid(2) == 0));
    }
}
