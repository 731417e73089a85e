//! Multi-view orthographic renders of 3-D point/segment scenes to PNG.
//!
//! The image is laid out as: a title band at the top, one square panel per
//! requested [`View`] side by side, and a legend band at the bottom (colour
//! swatches and names, wrapping into several rows of columns if long).
//! All panels share one metres-to-pixels scale, fitted to the scene's
//! projected extent in every requested view, so sizes compare across panels.
//! Each panel shows its view name with an axis triad and a scale bar
//! (the largest of 1 mm / 5 mm / 1 cm / 5 cm / 10 cm / 50 cm / 1 m / ... that
//! fits in 40 % of the panel width).
//!
//! Text is rasterised with `ab_glyph` from a system TrueType font (see
//! [`FONT_CANDIDATES`]; the `KITE_VIZ_FONT` environment variable may name
//! another, or be `none`/empty to disable text). Without a font the image is
//! rendered without text (legend column widths are then estimated from the
//! character count); rendering never fails for lack of one.
//!
//! View conventions (all are right-handed, i.e. never mirrored; world z is up):
//!
//! | view    | camera sits at | looks along | screen right | screen up |
//! |---------|----------------|-------------|--------------|-----------|
//! | `Front` | −y             | +y          | +x           | +z        |
//! | `Side`  | +x             | −x          | +y           | +z        |
//! | `Top`   | +z             | −z          | +x           | +y        |
//! | `Iso`   | (+x, −y, +z)   | (−1, +1, −1)/√3 | (x+y)/√2 | (−x+y+2z)/√6 |
//!
//! `Iso` is a 3/4 view between `Front` and `Side`, from above.

use std::path::Path;
use std::sync::OnceLock;

use ab_glyph::{point, Font, FontVec, PxScale, ScaleFont};
use nalgebra::{Point3, Vector3};
use tiny_skia::{Color, FillRule, LineCap, Paint, PathBuilder, Pixmap, PixmapPaint, PremultipliedColorU8, Rect, Stroke, Transform};

use super::RenderError;
use super::{write_atomic, VizError};

/// A 3-D scene: points (filled discs) and segments (lines), with a title and legend.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    pub title: String,
    pub points: Vec<ScenePoint>,
    pub segments: Vec<Segment>,
    /// Legend entries: name and swatch colour, drawn at the bottom in order.
    pub legend: Vec<(String, [u8; 3])>,
}

/// A point drawn as a filled anti-aliased disc (radius in pixels) with a thin darker outline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenePoint {
    pub p: Point3<f64>,
    pub colour: [u8; 3],
    pub radius_px: f32,
}

/// A segment drawn as an anti-aliased line with round caps (width in pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub colour: [u8; 3],
    pub width_px: f32,
}

/// An orthographic view; see the module docs for the exact axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum View {
    /// Camera on −y looking toward +y: x right, z up.
    Front,
    /// Camera on +x looking toward −x: y right, z up.
    Side,
    /// Camera on +z looking down (−z): x right, y up.
    Top,
    /// 3/4 view from (+x, −y, +z): x and y both run to the right, z up.
    Iso,
}

impl View {
    /// All four views, in the conventional order.
    pub const ALL: [View; 4] = [View::Front, View::Side, View::Top, View::Iso];

    /// The label drawn in the panel.
    pub fn name(self) -> &'static str {
        match self {
            View::Front => "Front",
            View::Side => "Side",
            View::Top => "Top",
            View::Iso => "Iso",
        }
    }

    /// Unit vectors `(right, up, toward_viewer)` in world coordinates, with
    /// `right × up = toward_viewer` (a non-mirrored view).
    pub fn axes(self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        match self {
            View::Front => (Vector3::x(), Vector3::z(), -Vector3::y()),
            View::Side => (Vector3::y(), Vector3::z(), Vector3::x()),
            View::Top => (Vector3::x(), Vector3::y(), Vector3::z()),
            View::Iso => (Vector3::new(1.0, 1.0, 0.0).normalize(), Vector3::new(-1.0, 1.0, 2.0).normalize(), Vector3::new(1.0, -1.0, 1.0).normalize()),
        }
    }

    /// Project a world point to `(u, v, depth)`: `u` to the right and `v` up (metres),
    /// `depth` toward the viewer (larger is nearer).
    pub fn project(self, p: &Point3<f64>) -> (f64, f64, f64) {
        let (r, u, t) = self.axes();
        let c = p.coords;
        (c.dot(&r), c.dot(&u), c.dot(&t))
    }
}

/// A distinct colour for category `i` (e.g. one per link). The first ten are a
/// hand-picked qualitative set; beyond that hues advance by the golden angle.
pub fn palette(i: usize) -> [u8; 3] {
    const BASE: [[u8; 3]; 10] = [
        [31, 119, 180],  // blue
        [255, 127, 14],  // orange
        [44, 160, 44],   // green
        [214, 39, 40],   // red
        [148, 103, 189], // purple
        [140, 86, 75],   // brown
        [227, 119, 194], // pink
        [127, 127, 127], // grey
        [188, 189, 34],  // olive
        [23, 190, 207],  // cyan
    ];
    if i < BASE.len() {
        return BASE[i];
    }
    let k = (i - BASE.len()) as f64;
    let hue = (0.07 + k * 0.618_033_988_749_895).fract() * 6.0;
    // Alternate saturation/value a little so neighbours differ in more than hue.
    let (s, v) = if (i - BASE.len()).is_multiple_of(2) { (0.70, 0.85) } else { (0.55, 0.70) };
    hsv_to_rgb(hue, s, v)
}

fn hsv_to_rgb(h6: f64, s: f64, v: f64) -> [u8; 3] {
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let q = |f: f64| ((f + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [q(r), q(g), q(b)]
}

// ---------------------------------------------------------------------------
// Fonts and text

/// System font files tried in order (after `$KITE_VIZ_FONT`, if set).
pub const FONT_CANDIDATES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/usr/share/fonts/gnu-free/FreeSans.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

thread_local! {
    static TEXT_DISABLED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with text rendering turned off on this thread (as on a machine without fonts).
pub fn without_text<R>(f: impl FnOnce() -> R) -> R {
    TEXT_DISABLED.with(|t| t.set(true));
    let r = f();
    TEXT_DISABLED.with(|t| t.set(false));
    r
}

fn font() -> Option<&'static FontVec> {
    if TEXT_DISABLED.with(|t| t.get()) {
        return None;
    }
    static FONT: OnceLock<Option<FontVec>> = OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var_os("KITE_VIZ_FONT");
        if env.as_ref().is_some_and(|v| v.is_empty() || v == "none") {
            return None;
        }
        env.map(std::path::PathBuf::from)
            .into_iter()
            .chain(FONT_CANDIDATES.iter().map(std::path::PathBuf::from))
            .find_map(|p| std::fs::read(&p).ok().and_then(|b| FontVec::try_from_vec(b).ok()))
    })
    .as_ref()
}

/// Whether a font was found (text is drawn only then).
pub fn has_font() -> bool {
    font().is_some()
}

fn text_width(font: &FontVec, px: f32, s: &str) -> f32 {
    let sf = font.as_scaled(PxScale::from(px));
    let mut w = 0.0;
    let mut prev = None;
    for c in s.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            w += sf.kern(p, id);
        }
        w += sf.h_advance(id);
        prev = Some(id);
    }
    w
}

/// Width of `s` in pixels: measured with the font if there is one, else estimated.
pub(crate) fn label_width(px: f32, s: &str) -> f32 {
    match font() {
        Some(f) => text_width(f, px, s),
        None => 0.6 * px * s.chars().count() as f32,
    }
}

/// Draw `s` with its baseline at `baseline`, starting at `x`. No-op without a font.
pub(crate) fn draw_text(pm: &mut Pixmap, px: f32, s: &str, x: f32, baseline: f32, rgb: [u8; 3]) {
    let Some(font) = font() else { return };
    let sf = font.as_scaled(PxScale::from(px));
    let (w, h) = (pm.width() as i32, pm.height() as i32);
    let mut caret = x;
    let mut prev = None;
    for c in s.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            caret += sf.kern(p, id);
        }
        prev = Some(id);
        let glyph = id.with_scale_and_position(PxScale::from(px), point(caret, baseline));
        caret += sf.h_advance(id);
        let Some(og) = font.outline_glyph(glyph) else {
            continue;
        };
        let b = og.px_bounds();
        let pixels = pm.pixels_mut();
        og.draw(|gx, gy, cov| {
            let xi = b.min.x as i32 + gx as i32;
            let yi = b.min.y as i32 + gy as i32;
            if xi < 0 || yi < 0 || xi >= w || yi >= h {
                return;
            }
            let idx = (yi * w + xi) as usize;
            pixels[idx] = blend_over(pixels[idx], rgb, cov.clamp(0.0, 1.0));
        });
    }
}

/// Source-over blend of an opaque colour with coverage `cov` onto a premultiplied pixel.
fn blend_over(dst: PremultipliedColorU8, rgb: [u8; 3], cov: f32) -> PremultipliedColorU8 {
    let k = 1.0 - cov;
    let mix = |s: u8, d: u8| (s as f32 * cov + d as f32 * k).round().clamp(0.0, 255.0) as u8;
    let a = mix(255, dst.alpha());
    PremultipliedColorU8::from_rgba(mix(rgb[0], dst.red()).min(a), mix(rgb[1], dst.green()).min(a), mix(rgb[2], dst.blue()).min(a), a).unwrap_or(dst)
}

// ---------------------------------------------------------------------------
// Layout

pub(crate) const BG: [u8; 3] = [244, 244, 241];
pub(crate) const PANEL_BG: [u8; 3] = [255, 255, 255];
pub(crate) const FRAME: [u8; 3] = [160, 160, 160];
pub(crate) const INK: [u8; 3] = [34, 34, 34];
pub(crate) const MUTED: [u8; 3] = [90, 90, 90];
/// Gap between a panel's frame and its slot in the image.
const PANEL_GAP: u32 = 3;

struct Layout {
    panel_px: u32,
    text_px: f32,
    title_h: u32,
    legend_top: u32,
    legend_cols: usize,
    legend_rows: usize,
    legend_col_w: f32,
    legend_row_h: f32,
    width: u32,
    height: u32,
}

impl Layout {
    fn new(scene: &Scene, n_views: usize, panel_px: u32) -> Layout {
        let text_px = (panel_px as f32 / 26.0).clamp(10.0, 16.0);
        let width = panel_px.saturating_mul(n_views.max(1) as u32);
        let title_h = if scene.title.is_empty() { PANEL_GAP * 2 } else { (text_px * 1.35 + 14.0).ceil() as u32 };
        let legend_row_h = (text_px + 7.0).ceil();
        let swatch = text_px;
        let max_name = scene.legend.iter().map(|(n, _)| label_width(text_px, n)).fold(0.0f32, f32::max);
        let legend_col_w = (swatch + 6.0 + max_name + 18.0).ceil();
        let usable = (width as f32 - 20.0).max(legend_col_w);
        let n = scene.legend.len();
        let legend_cols = ((usable / legend_col_w).floor() as usize).clamp(1, n.max(1));
        let legend_rows = n.div_ceil(legend_cols);
        let legend_top = title_h + panel_px;
        let legend_h = if n == 0 { PANEL_GAP * 2 } else { (legend_rows as f32 * legend_row_h + 12.0).ceil() as u32 };
        Layout { panel_px, text_px, title_h, legend_top, legend_cols, legend_rows, legend_col_w, legend_row_h, width, height: legend_top + legend_h }
    }

    /// Side of the square panel drawing area (inside the gap).
    fn inner(&self) -> u32 {
        self.panel_px - 2 * PANEL_GAP
    }
    /// Band at the panel's top kept for the view name.
    fn top_band(&self) -> f32 {
        self.text_px + 10.0
    }
    /// Band at the panel's bottom kept for the scale bar.
    fn bottom_band(&self) -> f32 {
        self.text_px + 16.0
    }
}

/// The size `(width, height)` in pixels of the image [`render`] writes for this
/// scene with `n_views` panels of `panel_px`: width is `n_views * panel_px`,
/// height adds the title and legend bands.
pub fn image_size(scene: &Scene, n_views: usize, panel_px: u32) -> (u32, u32) {
    let l = Layout::new(scene, n_views, panel_px);
    (l.width, l.height)
}

/// Smallest accepted `panel_px`.
pub const MIN_PANEL_PX: u32 = 64;

// ---------------------------------------------------------------------------
// Rendering

pub(crate) fn paint_rgb(rgb: [u8; 3]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
    p.anti_alias = true;
    p
}

pub(crate) fn darker(rgb: [u8; 3], f: f32) -> [u8; 3] {
    rgb.map(|c| (c as f32 * f).round() as u8)
}

fn finite(p: &Point3<f64>) -> bool {
    p.coords.iter().all(|c| c.is_finite())
}

/// Shared fit of the scene in every view: `(scale px/m, per-view centre (u, v))`.
fn fit(scene: &Scene, views: &[View], l: &Layout) -> (f64, Vec<(f64, f64)>) {
    let max_r =
        scene.points.iter().map(|p| p.radius_px).chain(scene.segments.iter().map(|s| s.width_px * 0.5)).filter(|r| r.is_finite()).fold(0.0f32, f32::max) as f64;
    let inner = l.inner() as f64;
    let margin = (inner * 0.05).max(10.0) + max_r;
    let avail_w = (inner - 2.0 * margin).max(8.0);
    let avail_h = (inner - 2.0 * margin - l.top_band() as f64 - l.bottom_band() as f64).max(8.0);

    let pts: Vec<&Point3<f64>> = scene.points.iter().map(|p| &p.p).chain(scene.segments.iter().flat_map(|s| [&s.a, &s.b])).filter(|p| finite(p)).collect();

    let mut scale = f64::INFINITY;
    let mut centres = Vec::with_capacity(views.len());
    for &view in views {
        let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &pts {
            let (u, v, _) = view.project(p);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        if pts.is_empty() {
            centres.push((0.0, 0.0));
            continue;
        }
        centres.push((0.5 * (u0 + u1), 0.5 * (v0 + v1)));
        let (du, dv) = (u1 - u0, v1 - v0);
        if du > 1e-12 {
            scale = scale.min(avail_w / du);
        }
        if dv > 1e-12 {
            scale = scale.min(avail_h / dv);
        }
    }
    if !scale.is_finite() {
        // Empty or single-point scene: show 10 cm across.
        scale = avail_w.min(avail_h) / 0.1;
    }
    (scale, centres)
}

/// Scale bar length in metres and its label.
fn scale_bar(scale: f64, max_px: f64) -> (f64, String) {
    const NICE: [f64; 12] = [0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1.0, 5.0, 10.0, 50.0, 100.0, 500.0];
    let m = NICE.iter().copied().rev().find(|m| m * scale <= max_px).unwrap_or(NICE[0]);
    let label = if m < 0.01 {
        format!("{} mm", (m * 1000.0).round())
    } else if m < 1.0 {
        format!("{} cm", (m * 100.0).round())
    } else {
        format!("{} m", m)
    };
    (m, label)
}

enum Item {
    Point(usize),
    Seg(usize),
}

fn render_panel(scene: &Scene, view: View, scale: f64, centre: (f64, f64), l: &Layout) -> Option<Pixmap> {
    let side = l.inner();
    let mut pm = Pixmap::new(side, side)?;
    pm.fill(Color::from_rgba8(PANEL_BG[0], PANEL_BG[1], PANEL_BG[2], 255));
    let sidef = side as f64;
    // Centre of the content box (between the label band and the scale bar band).
    let cx = sidef * 0.5;
    let cy = l.top_band() as f64 + (sidef - l.top_band() as f64 - l.bottom_band() as f64) * 0.5;
    let to_px = |p: &Point3<f64>| -> (f32, f32, f64) {
        let (u, v, d) = view.project(p);
        ((cx + (u - centre.0) * scale) as f32, (cy - (v - centre.1) * scale) as f32, d)
    };

    // Painter's order: farthest first; segments sorted by their midpoint.
    let mut items: Vec<(f64, Item)> = Vec::with_capacity(scene.points.len() + scene.segments.len());
    for (i, p) in scene.points.iter().enumerate() {
        if finite(&p.p) && p.radius_px.is_finite() && p.radius_px > 0.0 {
            items.push((view.project(&p.p).2, Item::Point(i)));
        }
    }
    for (i, s) in scene.segments.iter().enumerate() {
        if finite(&s.a) && finite(&s.b) && s.width_px.is_finite() && s.width_px > 0.0 {
            let d = 0.5 * (view.project(&s.a).2 + view.project(&s.b).2);
            items.push((d, Item::Seg(i)));
        }
    }
    items.sort_by(|a, b| a.0.total_cmp(&b.0));

    let id = Transform::identity();
    for (_, item) in &items {
        match *item {
            Item::Point(i) => {
                let sp = &scene.points[i];
                let (x, y, _) = to_px(&sp.p);
                let r = sp.radius_px;
                if let Some(circle) = PathBuilder::from_circle(x, y, r) {
                    pm.fill_path(&circle, &paint_rgb(sp.colour), FillRule::Winding, id, None);
                }
                if r >= 1.5 {
                    let w = (r * 0.22).clamp(0.6, 1.5);
                    if let Some(ring) = PathBuilder::from_circle(x, y, r - 0.5 * w) {
                        let stroke = Stroke { width: w, ..Stroke::default() };
                        pm.stroke_path(&ring, &paint_rgb(darker(sp.colour, 0.55)), &stroke, id, None);
                    }
                }
            }
            Item::Seg(i) => {
                let s = &scene.segments[i];
                let (ax, ay, _) = to_px(&s.a);
                let (bx, by, _) = to_px(&s.b);
                let mut pb = PathBuilder::new();
                pb.move_to(ax, ay);
                pb.line_to(bx, by);
                if let Some(path) = pb.finish() {
                    let stroke = Stroke { width: s.width_px, line_cap: LineCap::Round, ..Stroke::default() };
                    pm.stroke_path(&path, &paint_rgb(s.colour), &stroke, id, None);
                }
            }
        }
    }

    let tp = l.text_px;
    // View name.
    draw_text(&mut pm, tp, view.name(), 8.0, 6.0 + tp * 0.95, INK);

    // Axis triad, bottom right: x red, y green, z blue (axes pointing into the screen are skipped).
    let (right, up, _) = view.axes();
    let len = (sidef * 0.06).clamp(14.0, 40.0);
    let ox = (sidef - len - 14.0) as f32;
    let oy = (sidef - len - 10.0) as f32;
    let axes = [(Vector3::x(), [200u8, 40, 40], "x"), (Vector3::y(), [30, 150, 40], "y"), (Vector3::z(), [40, 80, 210], "z")];
    for (axis, col, name) in axes {
        let (du, dv) = (axis.dot(&right), axis.dot(&up));
        if (du * du + dv * dv).sqrt() < 0.2 {
            continue;
        }
        let ex = ox + (du * len) as f32;
        let ey = oy - (dv * len) as f32;
        let mut pb = PathBuilder::new();
        pb.move_to(ox, oy);
        pb.line_to(ex, ey);
        if let Some(path) = pb.finish() {
            let stroke = Stroke { width: 1.5, line_cap: LineCap::Round, ..Stroke::default() };
            pm.stroke_path(&path, &paint_rgb(col), &stroke, id, None);
        }
        let n = ((du * du + dv * dv).sqrt()) as f32;
        let (lx, ly) = (ex + (du as f32 / n) * 7.0, ey - (dv as f32 / n) * 7.0);
        let s = tp * 0.8;
        draw_text(&mut pm, s, name, lx - label_width(s, name) * 0.5, ly + s * 0.35, col);
    }

    // Scale bar, bottom left.
    let (metres, label) = scale_bar(scale, sidef * 0.4);
    let bar = (metres * scale) as f32;
    let (x0, yb) = (10.0f32, (sidef - 9.0) as f32);
    let mut pb = PathBuilder::new();
    pb.move_to(x0, yb - 4.0);
    pb.line_to(x0, yb);
    pb.line_to(x0 + bar, yb);
    pb.line_to(x0 + bar, yb - 4.0);
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width: 1.5, ..Stroke::default() };
        pm.stroke_path(&path, &paint_rgb(INK), &stroke, id, None);
    }
    let s = tp * 0.85;
    let lw = label_width(s, &label);
    let lx = (x0 + bar * 0.5 - lw * 0.5).max(x0);
    draw_text(&mut pm, s, &label, lx, yb - 6.0, MUTED);

    // Frame.
    if let Some(rect) = Rect::from_xywh(0.5, 0.5, side as f32 - 1.0, side as f32 - 1.0) {
        let path = PathBuilder::from_rect(rect);
        let stroke = Stroke { width: 1.0, ..Stroke::default() };
        pm.stroke_path(&path, &paint_rgb(FRAME), &stroke, id, None);
    }
    Some(pm)
}

/// Render `scene` in `views` (one square panel of `panel_px` each, left to right)
/// and write the PNG atomically to `path`. See the module docs for the layout.
///
/// Fails (naming `path`) if `views` is empty, `panel_px < MIN_PANEL_PX`, the
/// image would be too large, or the file cannot be written.
pub fn render(scene: &Scene, views: &[View], panel_px: u32, path: &Path) -> Result<(), VizError> {
    let bytes = render_to_bytes(scene, views, panel_px).map_err(|e| e.at(path))?;
    write_atomic(path, &bytes)
}

fn render_to_bytes(scene: &Scene, views: &[View], panel_px: u32) -> Result<Vec<u8>, RenderError> {
    if views.is_empty() {
        return Err(RenderError::Invalid("no views requested".into()));
    }
    if panel_px < MIN_PANEL_PX {
        return Err(RenderError::Invalid(format!("panel_px {panel_px} is below the minimum {MIN_PANEL_PX}")));
    }
    let l = Layout::new(scene, views.len(), panel_px);
    let mut pm = Pixmap::new(l.width, l.height).ok_or_else(|| RenderError::Invalid(format!("image of {}x{} px cannot be allocated", l.width, l.height)))?;
    pm.fill(Color::from_rgba8(BG[0], BG[1], BG[2], 255));

    let (scale, centres) = fit(scene, views, &l);
    for (i, (&view, &centre)) in views.iter().zip(&centres).enumerate() {
        let panel = render_panel(scene, view, scale, centre, &l).ok_or_else(|| RenderError::Invalid("panel cannot be allocated".into()))?;
        let x = (i as u32 * panel_px + PANEL_GAP) as i32;
        let y = (l.title_h + PANEL_GAP) as i32;
        pm.draw_pixmap(x, y, panel.as_ref(), &PixmapPaint::default(), Transform::identity(), None);
    }

    let tp = l.text_px;
    // Title: centred when it fits, else left-aligned.
    if !scene.title.is_empty() {
        let s = tp * 1.3;
        let w = label_width(s, &scene.title);
        let x = if w + 20.0 < l.width as f32 { (l.width as f32 - w) * 0.5 } else { 10.0 };
        draw_text(&mut pm, s, &scene.title, x, 6.0 + s, INK);
    }

    // Legend: column-major, `legend_cols` columns of `legend_rows` entries.
    let id = Transform::identity();
    for (i, (name, rgb)) in scene.legend.iter().enumerate() {
        let col = i / l.legend_rows.max(1);
        let row = i % l.legend_rows.max(1);
        debug_assert!(col < l.legend_cols);
        let x = 10.0 + col as f32 * l.legend_col_w;
        let y = l.legend_top as f32 + 6.0 + row as f32 * l.legend_row_h;
        let sw = tp;
        let ys = y + (l.legend_row_h - sw) * 0.5;
        if let Some(rect) = Rect::from_xywh(x, ys, sw, sw) {
            pm.fill_rect(rect, &paint_rgb(*rgb), id, None);
            let path = PathBuilder::from_rect(Rect::from_xywh(x + 0.5, ys + 0.5, sw - 1.0, sw - 1.0).unwrap_or(rect));
            let stroke = Stroke { width: 1.0, ..Stroke::default() };
            pm.stroke_path(&path, &paint_rgb(darker(*rgb, 0.55)), &stroke, id, None);
        }
        draw_text(&mut pm, tp, name, x + sw + 6.0, ys + sw * 0.85, INK);
    }

    pm.encode_png().map_err(|e| RenderError::Encode(e.to_string()))
}
