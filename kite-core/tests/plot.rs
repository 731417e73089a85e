//! Tests for `kite_core::viz::plot`: 2-D line charts rendered to PNG.

use std::path::Path;

use kite_core::viz::plot::{line_chart, Chart, Series, MIN_HEIGHT, MIN_WIDTH};
use kite_core::viz::png::{palette, without_text};
use kite_core::viz::VizError;
use tiny_skia::Pixmap;

/// Three decaying "loss" curves over 0..=3000 steps, with a little deterministic wiggle.
fn loss_chart() -> Chart {
    let curve = |scale: f64, rate: f64, floor: f64, phase: f64| -> Vec<(f64, f64)> {
        (0..=300)
            .map(|i| {
                let step = i as f64 * 10.0;
                let wiggle = 1.0 + 0.08 * (step * 0.013 + phase).sin();
                (step, (scale * (-rate * step).exp() + floor) * wiggle)
            })
            .collect()
    };
    Chart {
        title: "Training loss".to_string(),
        x_label: "step".to_string(),
        y_label: "loss".to_string(),
        log_y: true,
        series: vec![
            Series::new("train", palette(0), curve(5.0, 0.0020, 0.01, 0.0)),
            Series::new("validation", palette(1), curve(4.0, 0.0012, 0.05, 1.3)),
            Series::new("reconstruction", palette(2), curve(2.0, 0.0030, 0.002, 2.1)),
        ],
    }
}

/// Pixels whose colour is within `tol` of `rgb` on every channel.
fn count_colour(pm: &Pixmap, rgb: [u8; 3], tol: u8) -> usize {
    pm.pixels()
        .iter()
        .filter(|p| {
            let c = p.demultiply();
            c.alpha() == 255 && c.red().abs_diff(rgb[0]) <= tol && c.green().abs_diff(rgb[1]) <= tol && c.blue().abs_diff(rgb[2]) <= tol
        })
        .count()
}

fn load(path: &Path) -> Pixmap {
    Pixmap::load_png(path).unwrap_or_else(|e| panic!("decode {}: {e}", path.display()))
}

#[test]
fn renders_three_log_series_with_their_colours() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("loss.png");
    let chart = loss_chart();
    line_chart(&chart, 800, 500, &path).unwrap();
    let pm = load(&path);
    assert_eq!((pm.width(), pm.height()), (800, 500));
    for s in &chart.series {
        let n = count_colour(&pm, s.colour, 10);
        // Each curve is ~750 px long and 2 px wide; the legend swatch alone is < 60 px.
        assert!(n >= 400, "series {:?}: only {n} pixels of {:?}", s.name, s.colour);
    }
    // The background and the white plot area are both present, and nothing
    // but the PNG is left in the directory (no temp files).
    assert!(count_colour(&pm, [255, 255, 255], 0) > 800 * 500 / 3);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["loss.png"]);
}

#[test]
fn linear_chart_single_point_and_bad_points() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lin.png");
    let marker = [200, 30, 160];
    let chart = Chart {
        title: "Linear".into(),
        x_label: "x".into(),
        y_label: "y".into(),
        log_y: false,
        series: vec![
            Series::new(
                "sine",
                palette(0),
                (0..200)
                    .map(|i| {
                        let x = i as f64 * 0.05;
                        // A NaN and an infinity in the middle break the line, never the render.
                        let y = match i {
                            50 => f64::NAN,
                            51 => f64::INFINITY,
                            _ => x.sin(),
                        };
                        (x, y)
                    })
                    .collect(),
            ),
            Series::new("one point", marker, vec![(5.0, 0.25)]),
            Series::new("empty", palette(3), vec![(f64::NAN, 1.0)]),
        ],
    };
    line_chart(&chart, 400, 300, &path).unwrap();
    let pm = load(&path);
    assert_eq!((pm.width(), pm.height()), (400, 300));
    assert!(count_colour(&pm, palette(0), 10) >= 300);
    // The single point is a visible marker (plus its legend marker).
    assert!(count_colour(&pm, marker, 10) >= 30);

    // Points with y <= 0 are dropped on a log axis; the rest still draw.
    let log = Chart {
        log_y: true,
        series: vec![Series::new("mixed", palette(1), vec![(0.0, -1.0), (1.0, 0.0), (2.0, 1.0), (3.0, 10.0), (4.0, 100.0)])],
        ..Chart::default()
    };
    line_chart(&log, 300, 200, &path).unwrap();
    assert!(count_colour(&load(&path), palette(1), 10) >= 100);
}

#[test]
fn errors_name_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.png");
    let empty = Chart { title: "nothing".into(), ..Chart::default() };
    let e = line_chart(&empty, 800, 500, &path).unwrap_err();
    assert!(matches!(e, VizError::Invalid { .. }), "{e:?}");
    assert_eq!(e.path(), path.as_path());
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");

    for (w, h) in [(0, 500), (800, 0), (MIN_WIDTH - 1, MIN_HEIGHT)] {
        let e = line_chart(&loss_chart(), w, h, &path).unwrap_err();
        assert_eq!(e.path(), path.as_path());
        assert!(e.to_string().contains("bad.png"), "{e}");
    }
    assert!(!path.exists());

    // An unwritable destination is an I/O error naming it.
    let missing = dir.path().join("no/such/dir/plot.png");
    let e = line_chart(&loss_chart(), 400, 300, &missing).unwrap_err();
    assert!(matches!(e, VizError::Io { .. }), "{e:?}");
    assert_eq!(e.path(), missing.as_path());
}

#[test]
fn rendering_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    let chart = loss_chart();
    line_chart(&chart, 640, 400, &a).unwrap();
    line_chart(&chart, 640, 400, &b).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn renders_without_a_font_and_at_the_minimum_size() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.png");
    without_text(|| line_chart(&loss_chart(), MIN_WIDTH, MIN_HEIGHT, &path)).unwrap();
    let pm = load(&path);
    assert_eq!((pm.width(), pm.height()), (MIN_WIDTH, MIN_HEIGHT));
    line_chart(&loss_chart(), MIN_WIDTH, MIN_HEIGHT, &path).unwrap();
    // No drawable point at all still gives a chart.
    let none = Chart { log_y: true, series: vec![Series::new("neg", palette(0), vec![(0.0, -1.0)])], ..Chart::default() };
    line_chart(&none, 300, 200, &path).unwrap();
}
