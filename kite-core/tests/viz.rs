//! Tests for `kite_core::viz`: PNG scene renders and Foxglove MCAP output.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use base64::Engine as _;
use kite_core::viz::mcap::{McapWriter, POINT_CLOUD_SCHEMA, SCENE_UPDATE_SCHEMA};
use kite_core::viz::png::{self, palette, Scene, ScenePoint, Segment, View};
use nalgebra::Point3;

/// `n` points on a Fibonacci sphere of radius 5 cm, coloured in three bands by z,
/// with outward normals (1 cm long) as segments.
fn sphere_scene(n: usize) -> Scene {
    let r = 0.05;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut points = Vec::with_capacity(n);
    let mut segments = Vec::with_capacity(n);
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let rho = (1.0 - z * z).sqrt();
        let th = golden * i as f64;
        let dir = nalgebra::Vector3::new(rho * th.cos(), rho * th.sin(), z);
        let band = if z > 1.0 / 3.0 {
            0
        } else if z > -1.0 / 3.0 {
            1
        } else {
            2
        };
        let p = Point3::from(dir * r);
        points.push(ScenePoint { p, colour: palette(band), radius_px: 3.0 });
        segments.push(Segment { a: p, b: Point3::from(dir * (r + 0.01)), colour: [120, 120, 120], width_px: 1.0 });
    }
    Scene {
        title: format!("Sphere test: {n} points, r = 5 cm"),
        points,
        segments,
        legend: vec![("upper band".to_string(), palette(0)), ("middle band".to_string(), palette(1)), ("lower band".to_string(), palette(2))],
    }
}

fn dir_entries(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()
}

#[test]
fn view_axes_are_orthonormal_and_not_mirrored() {
    for v in View::ALL {
        let (r, u, t) = v.axes();
        assert!((r.norm() - 1.0).abs() < 1e-12 && (u.norm() - 1.0).abs() < 1e-12);
        assert!(r.dot(&u).abs() < 1e-12);
        assert!((r.cross(&u) - t).norm() < 1e-12, "{v:?}: right x up != toward viewer");
    }
    // Documented conventions.
    let p = Point3::new(1.0, 2.0, 3.0);
    assert_eq!(View::Front.project(&p), (1.0, 3.0, -2.0));
    assert_eq!(View::Side.project(&p), (2.0, 3.0, 1.0));
    assert_eq!(View::Top.project(&p), (1.0, 2.0, 3.0));
}

#[test]
fn palette_is_distinct() {
    let cols: BTreeSet<[u8; 3]> = (0..40).map(palette).collect();
    assert_eq!(cols.len(), 40);
}

#[test]
fn render_sphere_png() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sphere.png");
    let scene = sphere_scene(300);
    let panel = 320;
    png::render(&scene, &View::ALL, panel, &path).unwrap();
    assert_eq!(dir_entries(dir.path()), BTreeSet::from(["sphere.png".to_string()]), "temp file left behind");

    let pm = tiny_skia::Pixmap::load_png(&path).unwrap();
    let (w, h) = png::image_size(&scene, View::ALL.len(), panel);
    assert_eq!((pm.width(), pm.height()), (w, h));
    assert_eq!(w, 4 * panel);
    assert!(h > panel);

    let mut colours = BTreeSet::new();
    let mut counts: BTreeMap<[u8; 3], usize> = BTreeMap::new();
    for px in pm.pixels() {
        assert_eq!(px.alpha(), 255, "image must be opaque");
        let c = [px.red(), px.green(), px.blue()];
        colours.insert(c);
        *counts.entry(c).or_default() += 1;
    }
    assert!(colours.len() > 200, "only {} distinct colours", colours.len());
    for band in 0..3 {
        let n = counts.get(&palette(band)).copied().unwrap_or(0);
        assert!(n > 50, "point colour {:?} appears in only {n} pixels", palette(band));
    }

    // Same scene, same bytes.
    let path2 = dir.path().join("sphere2.png");
    png::render(&scene, &View::ALL, panel, &path2).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&path2).unwrap());
}

#[test]
fn render_edge_cases() {
    let dir = tempfile::tempdir().unwrap();
    // Empty scene, single point, one view: all fine.
    png::render(&Scene::default(), &[View::Top], 100, &dir.path().join("empty.png")).unwrap();
    let one = Scene { points: vec![ScenePoint { p: Point3::new(0.3, 0.2, 0.1), colour: [200, 0, 0], radius_px: 5.0 }], ..Scene::default() };
    png::render(&one, &[View::Iso, View::Front], 128, &dir.path().join("one.png")).unwrap();
    // Invalid arguments name the path.
    let bad = dir.path().join("bad.png");
    let e = png::render(&one, &[], 128, &bad).unwrap_err();
    assert!(e.to_string().contains(&*bad.to_string_lossy()), "{e}");
    assert!(png::render(&one, &[View::Top], 8, &bad).is_err());
    assert!(!bad.exists());
}

#[test]
fn png_into_missing_directory_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no_such_dir").join("out.png");
    let e = png::render(&sphere_scene(20), &[View::Front], 128, &path).unwrap_err();
    assert!(e.to_string().contains(&*path.to_string_lossy()), "error does not name the path: {e}");
    assert_eq!(e.path(), path.as_path());
    assert!(dir_entries(dir.path()).is_empty());
}

const STAGE_SCHEMA: &str = r#"{"title":"kite.StageInfo","type":"object","properties":{"stage":{"type":"string"},"n":{"type":"integer"}}}"#;

fn sphere_points(n: usize) -> Vec<[f32; 3]> {
    sphere_scene(n).points.iter().map(|p| [p.p.x as f32, p.p.y as f32, p.p.z as f32]).collect()
}

fn write_demo_mcap(path: &Path, n: usize) {
    let pts = sphere_points(n);
    let cols: Vec<[u8; 4]> = (0..n)
        .map(|i| {
            let c = palette(i % 3);
            [c[0], c[1], c[2], 255]
        })
        .collect();
    let segs: Vec<([f32; 3], [f32; 3])> = pts.iter().map(|p| (*p, [p[0] * 1.2, p[1] * 1.2, p[2] * 1.2])).collect();
    let mut w = McapWriter::create(path).unwrap();
    w.point_cloud("/cloud", 1_000_000_000, "world", &pts, None).unwrap();
    w.point_cloud("/cloud_rgb", 1_500_000_000, "world", &pts, Some(&cols)).unwrap();
    w.lines("/normals", 2_000_000_000, "world", "normals", &segs, [0.2, 0.4, 0.9, 1.0], 0.001).unwrap();
    w.lines("/normals", 2_250_000_001, "world", "normals", &segs[..5], [0.9, 0.4, 0.2, 1.0], 0.001).unwrap();
    w.json("/stage", "kite.StageInfo", STAGE_SCHEMA, 3_000_000_000, &serde_json::json!({"stage": "viz", "n": n})).unwrap();
    w.finish().unwrap();
}

#[test]
fn mcap_round_trip_and_determinism() {
    let dir = tempfile::tempdir().unwrap();
    let n = 123;
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    write_demo_mcap(&a, n);
    write_demo_mcap(&b, n);
    assert_eq!(dir_entries(dir.path()), BTreeSet::from(["a.mcap".to_string(), "b.mcap".to_string()]));
    let bytes = std::fs::read(&a).unwrap();
    assert_eq!(bytes, std::fs::read(&b).unwrap(), "MCAP output is not deterministic");

    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut schemas: BTreeMap<String, String> = BTreeMap::new();
    let mut seqs: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let topic = msg.channel.topic.clone();
        assert_eq!(msg.channel.message_encoding, "json");
        let schema = msg.channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let schema_doc: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert!(schema_doc.is_object());
        schemas.insert(topic.clone(), schema.name.clone());
        *counts.entry(topic.clone()).or_default() += 1;
        seqs.entry(topic.clone()).or_default().push(msg.sequence);
        assert_eq!(msg.log_time, msg.publish_time);

        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        match topic.as_str() {
            "/cloud" | "/cloud_rgb" => {
                let stride = if topic == "/cloud" { 12 } else { 16 };
                assert_eq!(v["point_stride"], stride);
                assert_eq!(v["frame_id"], "world");
                assert_eq!(v["pose"]["orientation"]["w"], 1.0);
                let t = msg.log_time;
                assert_eq!(v["timestamp"]["sec"], t / 1_000_000_000);
                assert_eq!(v["timestamp"]["nsec"], t % 1_000_000_000);
                let fields = v["fields"].as_array().unwrap();
                assert_eq!(fields.len(), if stride == 12 { 3 } else { 7 });
                assert_eq!(fields[0]["name"], "x");
                assert_eq!(fields[2]["offset"], 8);
                assert_eq!(fields[0]["type"], 7); // FLOAT32
                if stride == 16 {
                    assert_eq!(fields[3]["name"], "red");
                    assert_eq!(fields[6]["offset"], 15);
                    assert_eq!(fields[6]["type"], 1); // UINT8
                }
                let data = base64::engine::general_purpose::STANDARD.decode(v["data"].as_str().unwrap()).unwrap();
                assert_eq!(data.len(), stride * n);
                // First point decodes back.
                let x0 = f32::from_le_bytes(data[0..4].try_into().unwrap());
                assert_eq!(x0, sphere_points(n)[0][0]);
            }
            "/normals" => {
                assert_eq!(v["deletions"], serde_json::json!([]));
                let ents = v["entities"].as_array().unwrap();
                assert_eq!(ents.len(), 1);
                let e = &ents[0];
                assert_eq!(e["id"], "normals");
                for key in ["arrows", "cubes", "spheres", "cylinders", "triangles", "texts", "models", "metadata"] {
                    assert_eq!(e[key], serde_json::json!([]), "{key}");
                }
                let lines = e["lines"].as_array().unwrap();
                assert_eq!(lines.len(), 1);
                assert_eq!(lines[0]["type"], 2); // LINE_LIST
                assert_eq!(lines[0]["thickness"], 0.001);
                let npts = lines[0]["points"].as_array().unwrap().len();
                assert!(npts == 2 * n || npts == 10, "{npts}");
                assert_eq!(lines[0]["color"]["b"], if npts == 10 { 0.2 } else { 0.9 });
            }
            "/stage" => assert_eq!(v, serde_json::json!({"stage": "viz", "n": n})),
            other => panic!("unexpected topic {other}"),
        }
    }
    let expect_counts: BTreeMap<String, usize> = [("/cloud", 1), ("/cloud_rgb", 1), ("/normals", 2), ("/stage", 1)].map(|(t, c)| (t.to_string(), c)).into();
    assert_eq!(counts, expect_counts);
    assert_eq!(schemas["/cloud"], POINT_CLOUD_SCHEMA);
    assert_eq!(schemas["/cloud_rgb"], "foxglove.PointCloud");
    assert_eq!(schemas["/normals"], SCENE_UPDATE_SCHEMA);
    assert_eq!(schemas["/normals"], "foxglove.SceneUpdate");
    assert_eq!(schemas["/stage"], "kite.StageInfo");
    assert_eq!(seqs["/normals"], vec![0, 1]);
}

#[test]
fn mcap_errors() {
    let dir = tempfile::tempdir().unwrap();
    // A missing directory is created; a parent that is a file is an error naming it, and nothing is left behind.
    let nested = dir.path().join("new").join("x.mcap");
    McapWriter::create(&nested).unwrap().finish().unwrap();
    assert!(nested.exists());
    std::fs::remove_dir_all(dir.path().join("new")).unwrap();
    let file = dir.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    let bad = file.join("x.mcap");
    let e = McapWriter::create(&bad).unwrap_err();
    assert!(e.to_string().contains(&*file.to_string_lossy()), "{e}");
    std::fs::remove_file(&file).unwrap();
    assert!(dir_entries(dir.path()).is_empty());

    let path = dir.path().join("x.mcap");
    let mut w = McapWriter::create(&path).unwrap();
    // Colour count mismatch.
    let e = w.point_cloud("/c", 0, "world", &[[0.0; 3]; 3], Some(&[[0; 4]; 2])).unwrap_err();
    assert!(e.to_string().contains(&*path.to_string_lossy()), "{e}");
    // Topic reused with another schema.
    w.point_cloud("/c", 0, "world", &[[0.0; 3]; 3], None).unwrap();
    assert!(w.json("/c", "other", "{}", 1, &serde_json::json!({})).is_err());
    // Bad schema JSON.
    assert!(w.json("/j", "kite.X", "not json", 1, &serde_json::json!({})).is_err());
    // Non-finite line data.
    assert!(w.lines("/l", 0, "world", "a", &[([f32::NAN, 0.0, 0.0], [0.0; 3])], [1.0; 4], 0.01).is_err());
    // Dropped without finish: neither the file nor a temp file remains.
    drop(w);
    assert!(dir_entries(dir.path()).is_empty(), "{:?}", dir_entries(dir.path()));
}

/// Without a font (`KITE_VIZ_FONT=none`) rendering still works. The font is cached
/// per process, so this re-runs the test binary with the variable set.
#[test]
fn render_without_font() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nofont.png");
    png::without_text(|| {
        assert!(!png::has_font(), "text must be off inside without_text");
        png::render(&sphere_scene(50), &[View::Front, View::Iso], 200, &out).unwrap();
    });
    let pm = tiny_skia::Pixmap::load_png(&out).unwrap();
    let scene = sphere_scene(50);
    assert_eq!(pm.width(), 2 * 200);
    assert!(pm.height() > 200);
    let n = pm.pixels().iter().filter(|p| [p.red(), p.green(), p.blue()] == scene.points[0].colour).count();
    assert!(n > 20);
}
