//! Grouped bar charts rendered to PNG (the transfer tables: our success rate
//! beside the paper's, per cell).
//!
//! Layout: a title, a legend row (one swatch per series), the plot with
//! horizontal grid lines at "nice" steps from 0 to [`BarChart::y_max`], one group
//! of bars per [`BarGroup`] with each value printed above its bar (a missing
//! value leaves a gap marked "n/a"), and each group's label below it (its lines
//! split at '\n'). Written atomically like the other viz writers; deterministic.

use std::path::Path;

use tiny_skia::{Pixmap, Rect, Transform};

use super::png::{draw_text, label_width, paint_rgb, BG, FRAME, INK, MUTED, PANEL_BG};
use super::{write_atomic, VizError};

/// One group of bars: a label and one value per series (None: not measured).
#[derive(Debug, Clone, PartialEq)]
pub struct BarGroup {
    pub label: String,
    pub values: Vec<Option<f64>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BarChart {
    pub title: String,
    pub y_label: String,
    /// Series names and colours, in the order of every group's values.
    pub series: Vec<(String, [u8; 3])>,
    pub groups: Vec<BarGroup>,
    /// The top of the y axis (data units); values above it are drawn to the top.
    pub y_max: f64,
    /// Grid step (data units).
    pub y_step: f64,
}

const TITLE_PX: f32 = 18.0;
const TEXT_PX: f32 = 13.0;
const MARGIN: f32 = 16.0;

/// Renders `chart` to a `width_px` x `height_px` PNG at `path` (atomically).
pub fn bar_chart(chart: &BarChart, width_px: u32, height_px: u32, path: &Path) -> Result<(), VizError> {
    if chart.groups.is_empty() || chart.series.is_empty() || chart.groups.iter().any(|g| g.values.len() != chart.series.len()) {
        return Err(VizError::invalid(path, "a bar chart needs groups with one value per series"));
    }
    if !(chart.y_max > 0.0 && chart.y_step > 0.0) {
        return Err(VizError::invalid(path, "a bar chart needs y_max > 0 and y_step > 0"));
    }
    let mut pm = Pixmap::new(width_px.max(320), height_px.max(240)).ok_or_else(|| VizError::invalid(path, "image size"))?;
    let (w, h) = (pm.width() as f32, pm.height() as f32);
    pm.fill(tiny_skia::Color::from_rgba8(BG[0], BG[1], BG[2], 255));
    let rect = |pm: &mut Pixmap, x: f32, y: f32, rw: f32, rh: f32, rgb: [u8; 3]| {
        if let Some(r) = Rect::from_xywh(x, y, rw.max(0.5), rh.max(0.5)) {
            pm.fill_rect(r, &paint_rgb(rgb), Transform::identity(), None);
        }
    };
    // Title and legend.
    let tw = label_width(TITLE_PX, &chart.title);
    draw_text(&mut pm, TITLE_PX, &chart.title, (w - tw) / 2.0, MARGIN + TITLE_PX, INK);
    let legend_y = MARGIN + TITLE_PX + 10.0;
    let mut x = MARGIN + 50.0;
    for (name, rgb) in &chart.series {
        rect(&mut pm, x, legend_y, 12.0, 12.0, *rgb);
        draw_text(&mut pm, TEXT_PX, name, x + 16.0, legend_y + 11.0, INK);
        x += 16.0 + label_width(TEXT_PX, name) + 24.0;
    }
    // Plot area.
    let label_lines = chart.groups.iter().map(|g| g.label.split('\n').count()).max().unwrap_or(1) as f32;
    let (left, top) = (MARGIN + 50.0, legend_y + 30.0);
    let bottom = h - MARGIN - label_lines * (TEXT_PX + 3.0) - 6.0;
    let right = w - MARGIN;
    rect(&mut pm, left, top, right - left, bottom - top, PANEL_BG);
    let y_of = |v: f64| bottom - ((v.clamp(0.0, chart.y_max) / chart.y_max) as f32) * (bottom - top);
    let mut v = 0.0;
    while v <= chart.y_max + 1e-9 {
        let y = y_of(v);
        rect(&mut pm, left, y, right - left, 1.0, if v == 0.0 { FRAME } else { [225, 225, 225] });
        let s = format!("{v:.0}");
        draw_text(&mut pm, TEXT_PX, &s, left - 6.0 - label_width(TEXT_PX, &s), y + 4.0, MUTED);
        v += chart.y_step;
    }
    // Rotated y labels are not available here: the y label goes above the axis.
    draw_text(&mut pm, TEXT_PX, &chart.y_label, MARGIN, top - 6.0, MUTED);
    let gw = (right - left) / chart.groups.len() as f32;
    let ns = chart.series.len() as f32;
    let bw = (gw * 0.8 / ns).max(1.0);
    for (gi, g) in chart.groups.iter().enumerate() {
        let g0 = left + gi as f32 * gw + gw * 0.1;
        for (si, val) in g.values.iter().enumerate() {
            let bx = g0 + si as f32 * bw;
            match val {
                Some(v) => {
                    let y = y_of(*v);
                    rect(&mut pm, bx + 1.0, y, bw - 2.0, bottom - y, chart.series[si].1);
                    let s = format!("{v:.0}");
                    draw_text(&mut pm, TEXT_PX - 2.0, &s, bx + (bw - label_width(TEXT_PX - 2.0, &s)) / 2.0, y - 3.0, INK);
                }
                None => {
                    let s = "n/a";
                    draw_text(&mut pm, TEXT_PX - 2.0, s, bx + (bw - label_width(TEXT_PX - 2.0, s)) / 2.0, bottom - 3.0, MUTED);
                }
            }
        }
        for (li, line) in g.label.split('\n').enumerate() {
            let lw = label_width(TEXT_PX, line);
            draw_text(&mut pm, TEXT_PX, line, left + gi as f32 * gw + (gw - lw) / 2.0, bottom + (li as f32 + 1.0) * (TEXT_PX + 3.0), INK);
        }
    }
    let bytes = pm.encode_png().map_err(|e| VizError::invalid(path, format!("PNG encoding: {e}")))?;
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> BarChart {
        BarChart {
            title: "t".into(),
            y_label: "%".into(),
            series: vec![("ours".into(), [200, 80, 40]), ("paper".into(), [120, 120, 120])],
            groups: vec![
                BarGroup { label: "a\nb".into(), values: vec![Some(50.0), Some(100.0)] },
                BarGroup { label: "c".into(), values: vec![None, Some(20.0)] },
            ],
            y_max: 100.0,
            y_step: 20.0,
        }
    }

    #[test]
    fn renders_deterministically_and_draws_bars() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a.png"), d.path().join("b.png"));
        bar_chart(&chart(), 640, 360, &a).unwrap();
        bar_chart(&chart(), 640, 360, &b).unwrap();
        let (ba, bb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert_eq!(ba, bb);
        // A different value changes the picture.
        let mut c = chart();
        c.groups[0].values[0] = Some(10.0);
        bar_chart(&c, 640, 360, &b).unwrap();
        assert_ne!(ba, std::fs::read(&b).unwrap());
    }

    #[test]
    fn mismatched_values_are_an_error() {
        let mut c = chart();
        c.groups[0].values.pop();
        let d = tempfile::tempdir().unwrap();
        assert!(bar_chart(&c, 640, 360, &d.path().join("x.png")).is_err());
    }
}
