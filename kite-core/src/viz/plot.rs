//! 2-D line charts (training curves and the like) rendered to PNG.
//!
//! [`line_chart`] draws every [`Series`] of a [`Chart`] as an anti-aliased
//! polyline inside a framed plot area with light grid lines, tick marks and
//! tick labels, axis labels (the y label is drawn rotated), a title, and a
//! legend. The image is written atomically like the other viz writers.
//!
//! Axes:
//! - x is always linear; y is linear, or log10 when [`Chart::log_y`] is set.
//! - A linear axis uses "nice" steps (1, 2 or 5 × 10ⁿ) and is widened to the
//!   enclosing multiples of the step, so both ends carry a tick. The tick count
//!   follows the available pixels, and on x it is reduced until the labels fit
//!   side by side.
//! - A log axis spanning more than two decades of data runs from decade to
//!   decade with a labelled tick at every power of ten (labels are thinned when
//!   they would collide; unlabelled minor grid lines at 2…9 × 10ⁿ are drawn
//!   when a decade is tall enough). Over two decades or less the ends snap to
//!   1, 2 or 5 × 10ⁿ and the 2 and 5 ticks are labelled too; when the axis
//!   spans one decade or less every 1…9 × 10ⁿ tick is offered a label (on a
//!   very narrow range the ends then snap to 1…9 × 10ⁿ). Labels that would
//!   collide are dropped, least important (not a power of ten) first.
//!
//! Data handling: points with a non-finite coordinate (and, for `log_y`,
//! points with `y <= 0`) are skipped and break the line, so a gap shows where
//! they were. A point that ends up with no drawable neighbour on either side
//! (for example the only point of a series) is drawn as a filled circular
//! marker. Series are drawn in order, later ones on top. A chart with no
//! drawable point at all still renders (empty axes, "no data").
//!
//! Legend: one entry per series with a non-empty name (a series with no
//! drawable point is listed with "(no data)"). It is placed inside the plot
//! area in the corner that no curve passes through (trying top-right,
//! top-left, bottom-right, bottom-left); if every corner is crossed, or the box
//! would be too large, it goes in a band below the plot instead (when that
//! would leave less than half the plot height, a crowded corner is used after
//! all; when the image is too small for the legend anywhere, it is left out).
//!
//! Text uses the same font lookup as [`super::png`] (and obeys
//! [`super::png::without_text`]); without a font the layout is the same but no
//! text is drawn. Rendering is deterministic: the same chart and size give
//! byte-identical PNGs.

use std::path::Path;

use tiny_skia::{Color, FillRule, LineCap, LineJoin, Mask, PathBuilder, Pixmap, PixmapPaint, Rect, Stroke, Transform};

use super::png::{darker, draw_text, has_font, label_width, paint_rgb, BG, FRAME, INK, MUTED, PANEL_BG};
use super::RenderError;
use super::{write_atomic, VizError};

/// One line of a [`Chart`]: `(x, y)` points joined in the given order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend text; a series with an empty name has no legend entry.
    pub name: String,
    pub colour: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(name: impl Into<String>, colour: [u8; 3], points: Vec<(f64, f64)>) -> Series {
        Series { name: name.into(), colour, points }
    }
}

/// A 2-D line chart; see the module docs for how it is drawn.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Chart {
    /// Drawn centred above the plot (omitted when empty).
    pub title: String,
    /// Drawn centred below the x tick labels (omitted when empty).
    pub x_label: String,
    /// Drawn rotated, left of the y tick labels (omitted when empty).
    pub y_label: String,
    /// Use a log10 y axis (points with `y <= 0` are then skipped).
    pub log_y: bool,
    pub series: Vec<Series>,
}

/// Smallest accepted image width in pixels.
pub const MIN_WIDTH: u32 = 160;
/// Smallest accepted image height in pixels.
pub const MIN_HEIGHT: u32 = 120;
/// Largest accepted image width or height in pixels.
pub const MAX_SIDE: u32 = 16384;

/// Render `chart` as a `width_px` × `height_px` PNG and write it atomically to `path`.
///
/// Fails (naming `path`) if the chart has no series, the size is below
/// [`MIN_WIDTH`] × [`MIN_HEIGHT`] (zero included) or above [`MAX_SIDE`], or
/// the file cannot be written.
pub fn line_chart(chart: &Chart, width_px: u32, height_px: u32, path: &Path) -> Result<(), VizError> {
    let bytes = render_to_bytes(chart, width_px, height_px).map_err(|e| e.at(path))?;
    write_atomic(path, &bytes)
}

// ---------------------------------------------------------------------------
// Data

/// Drawable runs per series (split at skipped points) and the overall ranges.
struct Data {
    runs: Vec<Vec<Vec<(f64, f64)>>>,
    x: Option<(f64, f64)>,
    /// In data units (all > 0 for a log axis).
    y: Option<(f64, f64)>,
}

fn prepare(chart: &Chart) -> Data {
    let valid = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite() && (!chart.log_y || y > 0.0);
    let mut x: Option<(f64, f64)> = None;
    let mut y: Option<(f64, f64)> = None;
    let grow = |r: &mut Option<(f64, f64)>, v: f64| {
        *r = Some(match *r {
            None => (v, v),
            Some((a, b)) => (a.min(v), b.max(v)),
        })
    };
    let mut runs = Vec::with_capacity(chart.series.len());
    for s in &chart.series {
        let mut series_runs: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        for p in &s.points {
            if valid(p) {
                grow(&mut x, p.0);
                grow(&mut y, p.1);
                cur.push(*p);
            } else if !cur.is_empty() {
                series_runs.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            series_runs.push(cur);
        }
        runs.push(series_runs);
    }
    Data { runs, x, y }
}

// ---------------------------------------------------------------------------
// Axes and ticks

#[derive(Debug, Clone)]
struct Tick {
    /// Position in axis space (log10 of the value for a log axis).
    pos: f64,
    label: Option<String>,
    /// Lower is more important when labels collide.
    priority: u8,
    /// Drawn with a stronger grid line and a tick mark even when unlabelled.
    major: bool,
}

#[derive(Debug, Clone)]
struct Axis {
    /// Limits in axis space.
    lo: f64,
    hi: f64,
    log: bool,
    ticks: Vec<Tick>,
}

impl Axis {
    /// Position of axis-space `t` as a fraction of the axis length (overflow-safe).
    fn frac_pos(&self, t: f64) -> f64 {
        let span = self.hi * 0.5 - self.lo * 0.5;
        if span > 0.0 {
            (t * 0.5 - self.lo * 0.5) / span
        } else {
            0.5
        }
    }
    /// Position of data value `v` as a fraction of the axis length.
    fn frac(&self, v: f64) -> f64 {
        self.frac_pos(if self.log { v.log10() } else { v })
    }
}

/// A 1, 2 or 5 × 10ⁿ step giving about `target` intervals over `span`.
fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    if raw.is_nan() || raw <= 0.0 || !raw.is_finite() {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let m = if norm <= 1.0 + 1e-9 {
        1.0
    } else if norm <= 2.0 + 1e-9 {
        2.0
    } else if norm <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// Trim trailing zeros from the mantissa of a `{:e}`-formatted number.
fn trim_exp(s: String) -> String {
    match s.split_once('e') {
        Some((m, e)) if m.contains('.') => {
            let m = m.trim_end_matches('0').trim_end_matches('.');
            format!("{m}e{e}")
        }
        _ => s,
    }
}

/// Tick label for `v` on a linear axis with `step`: as many decimals as the
/// step needs (the same for every tick), or `1.5e6`-style when the axis
/// reaches 10⁶ or stays below 10⁻³.
fn format_linear(v: f64, step: f64, max_abs: f64) -> String {
    // Snap rounding noise (and -0) to zero.
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    let step_mag = (step.log10() + 1e-9).floor();
    if !(1e-3..1e6).contains(&max_abs) {
        if v == 0.0 {
            return "0".to_string();
        }
        let p = ((v.abs().log10() + 1e-9).floor() - step_mag).clamp(0.0, 8.0) as usize;
        trim_exp(format!("{:.*e}", p, v))
    } else {
        let d = (-step_mag).clamp(0.0, 12.0) as usize;
        format!("{:.*}", d, v)
    }
}

/// A linear axis over `[min, max]` with about `target` intervals.
fn linear_axis(min: f64, max: f64, target: usize) -> Axis {
    let (mut a, mut b) = (min, max);
    if b <= a {
        let d = if a == 0.0 { 1.0 } else { a.abs() * 0.1 };
        a -= d;
        b += d;
    }
    // Half-span times two avoids overflow when the ends are near ±f64::MAX.
    let step = nice_step(2.0 * (b * 0.5 - a * 0.5), target);
    let mut lo = (a / step).floor() * step;
    let mut hi = (b / step).ceil() * step;
    if !lo.is_finite() || lo > a {
        lo = a;
    }
    if !hi.is_finite() || hi < b {
        hi = b;
    }
    let max_abs = lo.abs().max(hi.abs());
    let first = (lo / step).ceil() * step;
    let n = ((hi / step - first / step) + 1e-9).floor();
    let n = if n.is_finite() { n.clamp(0.0, 200.0) as usize } else { 0 };
    let ticks = (0..=n)
        .map(|k| first + k as f64 * step)
        .filter(|&v| v >= lo - step * 1e-9 && v <= hi + step * 1e-9)
        .map(|v| Tick { pos: v, label: Some(format_linear(v, step, max_abs)), priority: 0, major: true })
        .collect();
    Axis { lo, hi, log: false, ticks }
}

/// Label for `m × 10^k`.
fn format_pow(m: u32, k: i32) -> String {
    if (0..=5).contains(&k) {
        format!("{}", m as u64 * 10u64.pow(k as u32))
    } else if (-4..0).contains(&k) {
        format!("{:.*}", (-k) as usize, m as f64 * 10f64.powi(k))
    } else {
        format!("{m}e{k}")
    }
}

/// A log10 axis over data values `[min, max]` (both > 0), `px` pixels long.
fn log_axis(min: f64, max: f64, px: f32) -> Axis {
    let (mut a, mut b) = (min.log10(), max.log10());
    if b - a <= 1e-12 {
        a -= 2f64.log10();
        b += 2f64.log10();
    }
    let mut ticks = Vec::new();
    if b - a > 2.0 {
        // Decade mode.
        let lo = a.floor();
        let hi = b.ceil();
        let per_decade = px as f64 / (hi - lo);
        let (klo, khi) = (lo as i32, hi as i32);
        for k in klo..=khi {
            ticks.push(Tick { pos: k as f64, label: Some(format_pow(1, k)), priority: 0, major: per_decade >= 6.0 });
            if k < khi && per_decade >= 40.0 {
                for m in 2..=9u32 {
                    ticks.push(Tick { pos: k as f64 + (m as f64).log10(), label: None, priority: 3, major: false });
                }
            }
        }
        return Axis { lo, hi, log: true, ticks };
    }
    // Narrow range: snap the ends to 1/2/5 × 10ⁿ (or to 1…9 × 10ⁿ when that
    // would leave fewer than three labelled ticks).
    let (k0, k1) = (a.floor() as i32 - 1, b.ceil() as i32 + 1);
    let cands = |ms: &[u32]| -> Vec<(f64, u32, i32)> {
        let mut v = Vec::new();
        for k in k0..=k1 {
            for &m in ms {
                v.push((k as f64 + (m as f64).log10(), m, k));
            }
        }
        v
    };
    let limits = |c: &[(f64, u32, i32)]| -> (f64, f64) {
        let lo = c.iter().map(|t| t.0).filter(|&t| t <= a + 1e-12).fold(f64::NEG_INFINITY, f64::max);
        let hi = c.iter().map(|t| t.0).filter(|&t| t >= b - 1e-12).fold(f64::INFINITY, f64::min);
        (lo, hi)
    };
    let in_range = |t: f64, lo: f64, hi: f64| t >= lo - 1e-12 && t <= hi + 1e-12;
    let c125 = cands(&[1, 2, 5]);
    let (mut lo, mut hi) = limits(&c125);
    let mut labelled: Vec<u32> = vec![1, 2, 5];
    if c125.iter().filter(|t| in_range(t.0, lo, hi)).count() < 3 {
        let c19 = cands(&[1, 2, 3, 4, 5, 6, 7, 8, 9]);
        (lo, hi) = limits(&c19);
    }
    if hi - lo <= 1.0 + 1e-9 {
        // Within one decade: offer every 1…9 × 10ⁿ (thinned when they collide).
        labelled = (1..=9).collect();
    }
    for (t, m, k) in cands(&[1, 2, 3, 4, 5, 6, 7, 8, 9]) {
        if !in_range(t, lo, hi) {
            continue;
        }
        let label = labelled.contains(&m).then(|| format_pow(m, k));
        let priority = match m {
            1 => 0,
            2 | 5 => 1,
            _ if label.is_some() => 2,
            _ => 3,
        };
        ticks.push(Tick { pos: t, label, priority, major: m == 1 });
    }
    Axis { lo, hi, log: true, ticks }
}

/// Which tick labels to show: greedily by priority, then position, skipping a
/// label that would come closer than `gap(i, j)` pixels to one already placed.
fn place_labels(axis: &Axis, len_px: f32, gap: impl Fn(usize, usize) -> f32) -> Vec<bool> {
    let mut order: Vec<usize> = (0..axis.ticks.len()).filter(|&i| axis.ticks[i].label.is_some()).collect();
    order.sort_by_key(|&i| (axis.ticks[i].priority, i));
    let at = |i: usize| axis.frac_pos(axis.ticks[i].pos) as f32 * len_px;
    let mut shown = vec![false; axis.ticks.len()];
    let mut placed: Vec<usize> = Vec::new();
    for i in order {
        if placed.iter().all(|&j| (at(i) - at(j)).abs() >= gap(i, j)) {
            shown[i] = true;
            placed.push(i);
        }
    }
    shown
}

// ---------------------------------------------------------------------------
// Layout

const PAD: f32 = 8.0;
const TICK_LEN: f32 = 4.0;
const GRID_MAJOR: [u8; 3] = [222, 222, 222];
const GRID_MINOR: [u8; 3] = [239, 239, 239];
/// Length of the line sample in a legend entry.
const SWATCH_W: f32 = 22.0;

struct Layout {
    tp: f32,
    /// Plot area in pixels (integers), `x0 < x1`, `y0 < y1`.
    x0: f32,
    y0: f32,
    x1: f32,
    y1: f32,
    xa: Axis,
    ya: Axis,
    x_shown: Vec<bool>,
    y_shown: Vec<bool>,
    title_baseline: f32,
    x_tick_baseline: f32,
    x_label_baseline: f32,
    /// Top of the legend band below the plot (the image height when none).
    band_top: f32,
}

impl Layout {
    fn tick_px(&self) -> f32 {
        self.tp * 0.9
    }
    fn plot_w(&self) -> f32 {
        self.x1 - self.x0
    }
    fn plot_h(&self) -> f32 {
        self.y1 - self.y0
    }
    fn px(&self, x: f64, y: f64) -> (f32, f32) {
        (self.x0 + (self.xa.frac(x) * self.plot_w() as f64) as f32, self.y1 - (self.ya.frac(y) * self.plot_h() as f64) as f32)
    }
}

fn text_size(width: u32, height: u32) -> f32 {
    (width.min(height) as f32 / 36.0).clamp(10.0, 15.0)
}

fn x_axis_fitting(data: &Data, plot_w: f32, tick_px: f32) -> (Axis, Vec<bool>) {
    let (xmin, xmax) = data.x.unwrap_or((0.0, 1.0));
    let mut target = ((plot_w / 90.0).round() as usize).clamp(3, 10);
    let data_span = xmax - xmin;
    // How much of the axis is beyond the data.
    let waste = |a: &Axis| (a.hi * 0.5 - a.lo * 0.5) / (data_span * 0.5);
    let mut finer: Option<(Axis, Vec<bool>)> = None;
    loop {
        let axis = linear_axis(xmin, xmax, target);
        let widths: Vec<f32> = axis.ticks.iter().map(|t| t.label.as_deref().map_or(0.0, |s| label_width(tick_px, s))).collect();
        let gap = |i: usize, j: usize| 0.5 * (widths[i] + widths[j]) + tick_px * 0.9;
        let shown = place_labels(&axis, plot_w, gap);
        let all = axis.ticks.iter().zip(&shown).all(|(t, &s)| s || t.label.is_none());
        if all {
            return (axis, shown);
        }
        if target <= 2 {
            // Nothing fits every label: rather than a coarse step that leaves
            // much of the axis empty, keep the finer step with thinned labels.
            return match finer {
                Some((fa, fs)) if data_span > 0.0 && waste(&axis) > 1.2 && waste(&fa) < waste(&axis) && fs.iter().filter(|&&s| s).count() >= 2 => (fa, fs),
                _ => (axis, shown),
            };
        }
        finer = Some((axis, shown));
        target -= 1;
    }
}

fn layout(chart: &Chart, data: &Data, width: u32, height: u32, band_h: f32) -> Result<Layout, String> {
    let (w, h) = (width as f32, height as f32);
    let tp = text_size(width, height);
    let tick_px = tp * 0.9;
    let title_px = tp * 1.3;

    // Vertical bands.
    let (top, title_baseline) =
        if chart.title.is_empty() { ((tick_px * 0.6 + 6.0).max(10.0).ceil(), 0.0) } else { ((PAD + title_px * 1.2 + 8.0).ceil(), PAD + title_px * 0.95) };
    let x_tick_off = TICK_LEN + 3.0 + tick_px * 0.95;
    let x_label_off = x_tick_off + tick_px * 0.25 + 6.0 + tp * 0.95;
    let bottom = if chart.x_label.is_empty() { x_tick_off + tick_px * 0.25 + PAD } else { x_label_off + tp * 0.25 + PAD };
    let band_top = h - band_h;
    let y0 = top;
    let y1 = (band_top - bottom).floor();
    let plot_h = y1 - y0;
    if plot_h < 24.0 {
        return Err(format!("image of {width}x{height} px is too small for the axes and labels"));
    }

    // y axis and its labels.
    let ya = match (chart.log_y, data.y) {
        (true, Some((a, b))) => log_axis(a, b, plot_h),
        (true, None) => log_axis(1.0, 10.0, plot_h),
        (false, r) => {
            let (a, b) = r.unwrap_or((0.0, 1.0));
            let target = ((plot_h / (tp * 3.2)).round() as usize).clamp(2, 10);
            linear_axis(a, b, target)
        }
    };
    let y_shown = place_labels(&ya, plot_h, |_, _| tick_px * 1.8);
    let y_label_w =
        ya.ticks.iter().zip(&y_shown).filter(|(_, &s)| s).filter_map(|(t, _)| t.label.as_deref()).map(|s| label_width(tick_px, s)).fold(0.0f32, f32::max);
    let y_title_band = if chart.y_label.is_empty() { PAD } else { PAD + tp * 1.2 + 6.0 };
    let mut left = y_title_band + y_label_w + 4.0 + TICK_LEN;

    // x axis: the right margin must hold half of the last tick label, the left
    // one half of the first; two passes settle both.
    let mut right = 2.0 * PAD;
    let mut x = None;
    for _ in 0..3 {
        let plot_w = (w - left.ceil() - right.ceil()).floor();
        if plot_w < 24.0 {
            return Err(format!("image of {width}x{height} px is too small for the axes and labels"));
        }
        let (xa, x_shown) = x_axis_fitting(data, plot_w, tick_px);
        let edge = |first: bool| {
            let mut it = xa.ticks.iter().zip(&x_shown).filter(|(_, &s)| s);
            let t = if first { it.next() } else { it.next_back() };
            t.map_or(0.0, |(t, _)| {
                let s = t.label.as_deref().unwrap_or("");
                let half = 0.5 * label_width(tick_px, s);
                let f = xa.frac_pos(t.pos) as f32;
                if first {
                    half - f * plot_w
                } else {
                    half - (1.0 - f) * plot_w
                }
            })
        };
        let need_right = (edge(false) + PAD).max(2.0 * PAD);
        let need_left = edge(true) + PAD;
        let settled = need_right <= right + 0.5 && need_left <= left + 0.5;
        right = right.max(need_right);
        left = left.max(need_left);
        x = Some((xa, x_shown, plot_w));
        if settled {
            break;
        }
    }
    let x0 = left.ceil();
    let x1 = (w - right.ceil()).floor();
    if x1 - x0 < 24.0 {
        return Err(format!("image of {width}x{height} px is too small for the axes and labels"));
    }
    let (xa, x_shown) = match x {
        Some((xa, shown, pw)) if pw == x1 - x0 => (xa, shown),
        _ => x_axis_fitting(data, x1 - x0, tick_px),
    };
    Ok(Layout { tp, x0, y0, x1, y1, xa, ya, x_shown, y_shown, title_baseline, x_tick_baseline: y1 + x_tick_off, x_label_baseline: y1 + x_label_off, band_top })
}

// ---------------------------------------------------------------------------
// Legend

struct Entry {
    name: String,
    colour: [u8; 3],
    /// Every drawable point of the series is an isolated marker.
    marker_only: bool,
}

fn legend_entries(chart: &Chart, data: &Data) -> Vec<Entry> {
    chart
        .series
        .iter()
        .zip(&data.runs)
        .filter(|(s, _)| !s.name.is_empty())
        .map(|(s, runs)| Entry {
            name: if runs.is_empty() { format!("{} (no data)", s.name) } else { s.name.clone() },
            colour: s.colour,
            marker_only: !runs.is_empty() && runs.iter().all(|r| r.len() == 1),
        })
        .collect()
}

/// `s`, shortened with an ellipsis if needed to fit in `max_w` pixels.
fn fit_text(px: f32, s: &str, max_w: f32) -> String {
    if label_width(px, s) <= max_w {
        return s.to_string();
    }
    let chars: Vec<char> = s.chars().collect();
    let with = |n: usize| chars[..n].iter().collect::<String>() + "…";
    // Largest prefix that fits (binary search; widths grow with the prefix).
    let (mut lo, mut hi) = (0usize, chars.len());
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if label_width(px, &with(mid)) <= max_w {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    if lo == 0 && label_width(px, "…") > max_w {
        String::new()
    } else {
        with(lo)
    }
}

fn legend_px(l_tp: f32) -> f32 {
    l_tp * 0.95
}
fn legend_row_h(l_tp: f32) -> f32 {
    (legend_px(l_tp) * 1.55).ceil()
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Corner {
    TopRight,
    TopLeft,
    BottomRight,
    BottomLeft,
}

/// Legend box `(x, y, w, h)` for a corner of the plot area.
fn corner_box(l: &Layout, c: Corner, bw: f32, bh: f32) -> (f32, f32, f32, f32) {
    let inset = 8.0;
    let x = match c {
        Corner::TopLeft | Corner::BottomLeft => l.x0 + inset,
        _ => l.x1 - inset - bw,
    };
    let y = match c {
        Corner::TopLeft | Corner::TopRight => l.y0 + inset,
        _ => l.y1 - inset - bh,
    };
    (x.round(), y.round(), bw, bh)
}

/// How many curve samples (every ~2 px along each line, plus markers) fall in
/// `rect` grown by `margin`.
fn crowding(l: &Layout, data: &Data, rect: (f32, f32, f32, f32), margin: f32) -> usize {
    let (rx0, ry0) = (rect.0 - margin, rect.1 - margin);
    let (rx1, ry1) = (rect.0 + rect.2 + margin, rect.1 + rect.3 + margin);
    let inside = |(x, y): (f32, f32)| x >= rx0 && x <= rx1 && y >= ry0 && y <= ry1;
    let mut n = 0;
    for runs in &data.runs {
        for run in runs {
            let pts: Vec<(f32, f32)> = run.iter().map(|&(x, y)| l.px(x, y)).collect();
            if pts.len() == 1 {
                n += inside(pts[0]) as usize;
                continue;
            }
            for seg in pts.windows(2) {
                let (a, b) = (seg[0], seg[1]);
                let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
                let k = ((len / 2.0).ceil() as usize).clamp(1, 10_000);
                for i in 0..=k {
                    let t = i as f32 / k as f32;
                    n += inside((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)) as usize;
                }
            }
        }
    }
    n
}

enum LegendPlace {
    None,
    Inside { rect: (f32, f32, f32, f32) },
    Below { cols: usize, col_w: f32 },
}

/// Size of the inside box for `names` (already shortened).
fn inside_box_size(tp: f32, names: &[String]) -> (f32, f32) {
    let lp = legend_px(tp);
    let max_name = names.iter().map(|n| label_width(lp, n)).fold(0.0f32, f32::max);
    let bw = (7.0 + SWATCH_W + 6.0 + max_name + 8.0).ceil();
    let bh = (names.len() as f32 * legend_row_h(tp) + 8.0).ceil();
    (bw, bh)
}

/// Columns, column width and band height of the legend below the plot.
fn below_geometry(tp: f32, names: &[String], width: u32) -> (usize, f32, f32) {
    let lp = legend_px(tp);
    let max_name = names.iter().map(|n| label_width(lp, n)).fold(0.0f32, f32::max);
    let col_w = (SWATCH_W + 6.0 + max_name + 20.0).ceil();
    let usable = (width as f32 - 2.0 * PAD).max(col_w);
    let n = names.len();
    let cols = ((usable / col_w).floor() as usize).clamp(1, n.max(1));
    let rows = n.div_ceil(cols);
    let band = (rows as f32 * legend_row_h(tp) + 6.0).ceil();
    (cols, col_w, band)
}

// ---------------------------------------------------------------------------
// Drawing

fn line_width(width: u32, height: u32) -> f32 {
    (width.min(height) as f32 / 250.0).clamp(1.6, 3.5)
}

fn marker_radius(lw: f32) -> f32 {
    (lw * 2.5).max(4.5)
}

fn draw_marker(pm: &mut Pixmap, x: f32, y: f32, r: f32, rgb: [u8; 3]) {
    let id = Transform::identity();
    if let Some(c) = PathBuilder::from_circle(x, y, r) {
        pm.fill_path(&c, &paint_rgb(rgb), FillRule::Winding, id, None);
    }
    if let Some(ring) = PathBuilder::from_circle(x, y, r - 0.5) {
        let stroke = Stroke { width: 1.0, ..Stroke::default() };
        pm.stroke_path(&ring, &paint_rgb(darker(rgb, 0.55)), &stroke, id, None);
    }
}

fn draw_line(pm: &mut Pixmap, pts: &[(f32, f32)], width: f32, rgb: [u8; 3], mask: Option<&Mask>) {
    let mut pb = PathBuilder::new();
    pb.move_to(pts[0].0, pts[0].1);
    for p in &pts[1..] {
        pb.line_to(p.0, p.1);
    }
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width, line_cap: LineCap::Round, line_join: LineJoin::Round, ..Stroke::default() };
        pm.stroke_path(&path, &paint_rgb(rgb), &stroke, Transform::identity(), mask);
    }
}

/// A crisp 1-px horizontal or vertical line through pixel row/column `at`.
fn hairline(pm: &mut Pixmap, vertical: bool, at: f32, from: f32, to: f32, rgb: [u8; 3]) {
    let c = at.floor() + 0.5;
    let mut pb = PathBuilder::new();
    if vertical {
        pb.move_to(c, from);
        pb.line_to(c, to);
    } else {
        pb.move_to(from, c);
        pb.line_to(to, c);
    }
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width: 1.0, ..Stroke::default() };
        pm.stroke_path(&path, &paint_rgb(rgb), &stroke, Transform::identity(), None);
    }
}

/// Draw `s` rotated 90° anticlockwise (reading bottom to top), its glyph tops
/// facing `left`, centred vertically on `centre_y`. No-op without a font.
fn draw_text_vertical(pm: &mut Pixmap, px: f32, s: &str, left: f32, centre_y: f32, rgb: [u8; 3]) {
    if !has_font() || s.is_empty() {
        return;
    }
    let tw = label_width(px, s).ceil() as u32 + 4;
    let th = (px * 1.3).ceil() as u32 + 4;
    let Some(mut tmp) = Pixmap::new(tw, th) else {
        return;
    };
    draw_text(&mut tmp, px, s, 2.0, 2.0 + px * 0.95, rgb);
    let Some(mut rot) = Pixmap::new(th, tw) else {
        return;
    };
    {
        let src = tmp.pixels();
        let dst = rot.pixels_mut();
        for sy in 0..th {
            for sx in 0..tw {
                let (dx, dy) = (sy, tw - 1 - sx);
                dst[(dy * th + dx) as usize] = src[(sy * tw + sx) as usize];
            }
        }
    }
    let x = (left - 2.0).round() as i32;
    let y = (centre_y - tw as f32 * 0.5).round() as i32;
    pm.draw_pixmap(x, y, rot.as_ref(), &PixmapPaint::default(), Transform::identity(), None);
}

/// Draw `s` centred on `cx`, kept within the image horizontally.
fn draw_centred(pm: &mut Pixmap, px: f32, s: &str, cx: f32, baseline: f32, rgb: [u8; 3]) {
    let w = label_width(px, s);
    let x = (cx - 0.5 * w).clamp(2.0, (pm.width() as f32 - 2.0 - w).max(2.0));
    draw_text(pm, px, s, x, baseline, rgb);
}

fn draw_legend_entry(pm: &mut Pixmap, e: &Entry, x: f32, cy: f32, tp: f32, lw: f32) {
    if e.marker_only {
        draw_marker(pm, x + SWATCH_W * 0.5, cy, marker_radius(lw), e.colour);
    } else {
        draw_line(pm, &[(x, cy), (x + SWATCH_W, cy)], lw + 0.6, e.colour, None);
    }
    let lp = legend_px(tp);
    draw_text(pm, lp, &e.name, x + SWATCH_W + 6.0, cy + lp * 0.36, INK);
}

fn render_to_bytes(chart: &Chart, width: u32, height: u32) -> Result<Vec<u8>, RenderError> {
    if chart.series.is_empty() {
        return Err(RenderError::Invalid("chart has no series to plot".into()));
    }
    if width < MIN_WIDTH || height < MIN_HEIGHT {
        return Err(RenderError::Invalid(format!("image size {width}x{height} px is below the minimum {MIN_WIDTH}x{MIN_HEIGHT}")));
    }
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(RenderError::Invalid(format!("image size {width}x{height} px is above the maximum {MAX_SIDE}x{MAX_SIDE}")));
    }
    let data = prepare(chart);
    let mut l = layout(chart, &data, width, height, 0.0).map_err(RenderError::Invalid)?;
    let lw = line_width(width, height);

    // Legend placement.
    let mut entries = legend_entries(chart, &data);
    let mut place = LegendPlace::None;
    if !entries.is_empty() {
        let lp = legend_px(l.tp);
        let inside_names: Vec<String> = entries.iter().map(|e| fit_text(lp, &e.name, l.plot_w() * 0.45)).collect();
        let (bw, bh) = inside_box_size(l.tp, &inside_names);
        let fits = bw <= l.plot_w() * 0.6 && bh <= l.plot_h() * 0.6;
        let corners = [Corner::TopRight, Corner::TopLeft, Corner::BottomRight, Corner::BottomLeft];
        let (best, crowd) = corners
            .iter()
            .map(|&c| {
                let r = corner_box(&l, c, bw, bh);
                (c, crowding(&l, &data, r, 3.0 + lw))
            })
            .min_by_key(|&(_, n)| n)
            .expect("four corners");
        let mut below = None;
        let mut drop_legend = false;
        if !fits || crowd > 0 {
            let below_names: Vec<String> = entries.iter().map(|e| fit_text(lp, &e.name, width as f32 - 2.0 * PAD - SWATCH_W - 26.0)).collect();
            let (cols, col_w, band) = below_geometry(l.tp, &below_names, width);
            // Crowded but fitting: go below only if the plot keeps half its
            // height (else overlap a little). Not fitting: below whenever the
            // axes still fit, otherwise leave the legend out.
            match layout(chart, &data, width, height, band) {
                Ok(l2) if !fits || l2.plot_h() >= 0.5 * l.plot_h() => {
                    below = Some((l2, below_names, cols, col_w));
                }
                _ => drop_legend = !fits,
            }
        }
        match below {
            _ if drop_legend => {}
            Some((l2, names, cols, col_w)) => {
                l = l2;
                for (e, n) in entries.iter_mut().zip(names) {
                    e.name = n;
                }
                place = LegendPlace::Below { cols, col_w };
            }
            None => {
                for (e, n) in entries.iter_mut().zip(inside_names) {
                    e.name = n;
                }
                place = LegendPlace::Inside { rect: corner_box(&l, best, bw, bh) };
            }
        }
    }

    let mut pm = Pixmap::new(width, height).ok_or_else(|| RenderError::Invalid(format!("image of {width}x{height} px cannot be allocated")))?;
    pm.fill(Color::from_rgba8(BG[0], BG[1], BG[2], 255));
    let id = Transform::identity();
    let plot_rect = Rect::from_ltrb(l.x0, l.y0, l.x1, l.y1).ok_or_else(|| RenderError::Invalid("degenerate plot area".into()))?;
    pm.fill_rect(plot_rect, &paint_rgb(PANEL_BG), id, None);

    // Grid: minor first, then major/labelled on top.
    let (pw, ph) = (l.plot_w(), l.plot_h());
    for pass in 0..2 {
        for (t, &shown) in l.ya.ticks.iter().zip(&l.y_shown) {
            let strong = t.major || shown;
            if strong != (pass == 1) {
                continue;
            }
            let y = l.y1 - l.ya.frac_pos(t.pos) as f32 * ph;
            if y > l.y0 + 1.0 && y < l.y1 - 1.0 {
                let c = if strong { GRID_MAJOR } else { GRID_MINOR };
                hairline(&mut pm, false, y, l.x0, l.x1, c);
            }
        }
        for (t, &shown) in l.xa.ticks.iter().zip(&l.x_shown) {
            let strong = t.major || shown;
            if strong != (pass == 1) {
                continue;
            }
            let x = l.x0 + l.xa.frac_pos(t.pos) as f32 * pw;
            if x > l.x0 + 1.0 && x < l.x1 - 1.0 {
                let c = if strong { GRID_MAJOR } else { GRID_MINOR };
                hairline(&mut pm, true, x, l.y0, l.y1, c);
            }
        }
    }

    // Curves, clipped to the plot area; isolated points as markers.
    let mut mask = Mask::new(width, height).ok_or_else(|| RenderError::Invalid("clip mask cannot be allocated".into()))?;
    mask.fill_path(&PathBuilder::from_rect(plot_rect), FillRule::Winding, false, id);
    for (s, runs) in chart.series.iter().zip(&data.runs) {
        for run in runs {
            let pts: Vec<(f32, f32)> = run.iter().map(|&(x, y)| l.px(x, y)).collect();
            if pts.len() == 1 {
                draw_marker(&mut pm, pts[0].0, pts[0].1, marker_radius(lw), s.colour);
            } else {
                draw_line(&mut pm, &pts, lw, s.colour, Some(&mask));
            }
        }
    }
    if data.x.is_none() {
        draw_centred(&mut pm, l.tp, "no data", 0.5 * (l.x0 + l.x1), 0.5 * (l.y0 + l.y1) + l.tp * 0.36, MUTED);
    }

    // Frame and tick marks.
    if let Some(r) = Rect::from_xywh(l.x0 - 0.5, l.y0 - 0.5, pw + 1.0, ph + 1.0) {
        let stroke = Stroke { width: 1.0, ..Stroke::default() };
        pm.stroke_path(&PathBuilder::from_rect(r), &paint_rgb(FRAME), &stroke, id, None);
    }
    let tick_px = l.tick_px();
    for (t, &shown) in l.ya.ticks.iter().zip(&l.y_shown) {
        if !(t.major || shown) {
            continue;
        }
        let y = l.y1 - l.ya.frac_pos(t.pos) as f32 * ph;
        let len = if shown { TICK_LEN } else { TICK_LEN * 0.6 };
        let yy = y.floor().min(l.y1 - 1.0).max(l.y0);
        hairline(&mut pm, false, yy, l.x0 - len, l.x0, FRAME);
        if shown {
            let s = t.label.as_deref().unwrap_or("");
            let w = label_width(tick_px, s);
            draw_text(&mut pm, tick_px, s, l.x0 - TICK_LEN - 4.0 - w, y + tick_px * 0.36, MUTED);
        }
    }
    for (t, &shown) in l.xa.ticks.iter().zip(&l.x_shown) {
        if !(t.major || shown) {
            continue;
        }
        let x = l.x0 + l.xa.frac_pos(t.pos) as f32 * pw;
        let xx = x.floor().min(l.x1 - 1.0).max(l.x0);
        let len = if shown { TICK_LEN } else { TICK_LEN * 0.6 };
        hairline(&mut pm, true, xx, l.y1, l.y1 + len, FRAME);
        if shown {
            let s = t.label.as_deref().unwrap_or("");
            draw_centred(&mut pm, tick_px, s, x, l.x_tick_baseline, MUTED);
        }
    }

    // Axis labels and title.
    let (wf, hf) = (width as f32, height as f32);
    let cx = 0.5 * (l.x0 + l.x1);
    if !chart.x_label.is_empty() {
        let s = fit_text(l.tp, &chart.x_label, wf - 2.0 * PAD);
        draw_centred(&mut pm, l.tp, &s, cx, l.x_label_baseline, INK);
    }
    if !chart.y_label.is_empty() {
        let cy = 0.5 * (l.y0 + l.y1);
        let room = 2.0 * cy.min(hf - cy) - 2.0 * PAD;
        let s = fit_text(l.tp, &chart.y_label, room);
        draw_text_vertical(&mut pm, l.tp, &s, PAD, cy, INK);
    }
    if !chart.title.is_empty() {
        let title_px = l.tp * 1.3;
        let s = fit_text(title_px, &chart.title, wf - 2.0 * PAD);
        draw_centred(&mut pm, title_px, &s, cx, l.title_baseline, INK);
    }

    // Legend.
    let row_h = legend_row_h(l.tp);
    match place {
        LegendPlace::None => {}
        LegendPlace::Inside { rect: (bx, by, bw, bh) } => {
            if let Some(r) = Rect::from_xywh(bx, by, bw, bh) {
                pm.fill_rect(r, &paint_rgb(PANEL_BG), id, None);
            }
            if let Some(r) = Rect::from_xywh(bx + 0.5, by + 0.5, bw - 1.0, bh - 1.0) {
                let stroke = Stroke { width: 1.0, ..Stroke::default() };
                pm.stroke_path(&PathBuilder::from_rect(r), &paint_rgb(FRAME), &stroke, id, None);
            }
            for (i, e) in entries.iter().enumerate() {
                let cy = by + 4.0 + (i as f32 + 0.5) * row_h;
                draw_legend_entry(&mut pm, e, bx + 7.0, cy, l.tp, lw);
            }
        }
        LegendPlace::Below { cols, col_w } => {
            let block_w = cols as f32 * col_w - 20.0;
            let sx = (cx - 0.5 * block_w).min(wf - PAD - block_w).max(PAD).round();
            for (i, e) in entries.iter().enumerate() {
                let (col, row) = (i % cols, i / cols);
                let x = sx + col as f32 * col_w;
                let cy = l.band_top + 2.0 + (row as f32 + 0.5) * row_h;
                draw_legend_entry(&mut pm, e, x, cy, l.tp, lw);
            }
        }
    }

    pm.encode_png().map_err(|e| RenderError::Encode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(a: &Axis) -> Vec<String> {
        a.ticks.iter().filter_map(|t| t.label.clone()).collect()
    }

    #[test]
    fn linear_ticks_are_nice() {
        let a = linear_axis(0.0, 3000.0, 6);
        assert_eq!((a.lo, a.hi), (0.0, 3000.0));
        assert_eq!(labels(&a), ["0", "500", "1000", "1500", "2000", "2500", "3000"]);
        let a = linear_axis(0.013, 0.087, 4);
        assert_eq!(labels(&a), ["0.00", "0.02", "0.04", "0.06", "0.08", "0.10"]);
        let a = linear_axis(-1.0, 1.0, 4);
        assert_eq!(labels(&a), ["-1.0", "-0.5", "0.0", "0.5", "1.0"]);
        let a = linear_axis(0.0, 2.5e6, 5);
        assert_eq!(labels(&a), ["0", "5e5", "1e6", "1.5e6", "2e6", "2.5e6"]);
        // Degenerate and extreme ranges do not panic and keep the data inside.
        let a = linear_axis(5.0, 5.0, 5);
        assert!(a.lo < 5.0 && a.hi > 5.0);
        let a = linear_axis(-f64::MAX, f64::MAX, 5);
        assert!(a.lo.is_finite() && a.hi.is_finite() && a.ticks.len() <= 201);
    }

    #[test]
    fn log_ticks() {
        let a = log_axis(0.004, 2.5, 300.0);
        assert_eq!((a.lo, a.hi), (-3.0, 1.0));
        assert_eq!(labels(&a), ["0.001", "0.01", "0.1", "1", "10"]);
        let a = log_axis(0.3, 8.0, 300.0);
        assert_eq!(labels(&a), ["0.2", "0.5", "1", "2", "5", "10"]);
        let a = log_axis(0.3, 0.8, 300.0);
        assert_eq!((labels(&a).len(), labels(&a)[0].as_str()), (9, "0.2"));
        let a = log_axis(0.31, 0.33, 300.0);
        assert_eq!(labels(&a), ["0.3", "0.4"]);
        let a = log_axis(1e-30, 1e30, 300.0);
        assert_eq!(labels(&a).first().map(String::as_str), Some("1e-30"));
    }
}
