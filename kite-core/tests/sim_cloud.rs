//! Object-only point clouds: 256 points, all on the object, seen from both cameras.

use std::path::{Path, PathBuf};

use kite_core::sim::camera::{add_noise, farthest_point_sample, NoiseSpec};
use kite_core::sim::{Backend, MujocoBackend, Task};
use rand::SeedableRng;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn env(task: &str, body: &str) -> MujocoBackend {
    let t = Task::load(root().join(format!("tasks/{task}.yaml"))).unwrap_or_else(|e| panic!("{e}"));
    MujocoBackend::new(&t, body).unwrap_or_else(|e| panic!("{e}"))
}

/// Distance from `p` to the surface of a box (centre `c`, yaw `yaw`, half side `h`).
fn cube_surface_distance(p: [f64; 3], c: [f64; 3], yaw: f64, h: f64) -> f64 {
    let (s, co) = yaw.sin_cos();
    let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
    let l = [co * d[0] + s * d[1], -s * d[0] + co * d[1], d[2]];
    let outside: f64 = l.iter().map(|v| (v.abs() - h).max(0.0).powi(2)).sum::<f64>().sqrt();
    let inside = l.iter().map(|v| h - v.abs()).fold(f64::INFINITY, f64::min).max(0.0);
    outside.max(inside)
}

#[test]
fn cube_cloud_is_256_points_on_the_cube_from_both_cameras() {
    let mut env = env("cube_pick", "robotiq_2f85");
    for seed in [1u64, 2, 3] {
        env.reset(seed).unwrap();
        let ep = env.episode().clone();
        let (cloud, per_cam) = env.point_cloud().unwrap();
        assert_eq!(cloud.len(), 256);
        assert_eq!(per_cam.len(), 2);
        assert!(per_cam.iter().all(|n| *n >= 20), "each camera sees the cube: {per_cam:?}");
        let h = ep.cube_side_m.unwrap() * 0.5;
        let c = env.object_state().pos_m;
        for p in &cloud {
            let d = cube_surface_distance(*p, c, ep.cube_yaw_rad.unwrap(), h);
            assert!(d < 1e-4, "point {p:?} is {d} m from the cube surface (seed {seed})");
        }
        // not a single repeated pixel: the cube shows more than 256 pixels here
        let mut uniq = cloud.clone();
        uniq.sort_by(|a, b| a.partial_cmp(b).unwrap());
        uniq.dedup();
        assert_eq!(uniq.len(), 256);
    }
}

#[test]
fn keyboard_and_bottle_clouds_are_object_only() {
    for (t, body) in [("keyboard_press", "wuji"), ("bottle_pump", "wuji")] {
        let mut env = env(t, body);
        let (cloud, per_cam) = env.point_cloud().unwrap();
        assert_eq!(cloud.len(), 256, "{t}");
        assert!(per_cam.iter().all(|n| *n > 0), "{t}: {per_cam:?}");
        // no table points (z > 0) and nothing at the hand's height
        assert!(cloud.iter().all(|p| p[2] > 1e-4 && p[2] < 0.2), "{t}: a point off the object");
    }
}

#[test]
fn observation_is_deterministic() {
    let mut a = env("cube_pick", "robotiq_2f85");
    let mut b = env("cube_pick", "robotiq_2f85");
    a.reset(5).unwrap();
    b.reset(5).unwrap();
    assert_eq!(a.observe().unwrap(), b.observe().unwrap());
}

#[test]
fn fps_repeats_when_few_points_and_spreads_otherwise() {
    let few = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let s = farthest_point_sample(&few, 256);
    assert_eq!(s.len(), 256);
    assert_eq!(s[3], few[0]);
    let line: Vec<[f64; 3]> = (0..1001).map(|i| [i as f64 * 0.001, 0.0, 0.0]).collect();
    let s = farthest_point_sample(&line, 3);
    assert_eq!(s, vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0]]);
}

#[test]
fn noise_has_the_appendix_statistics() {
    let mut pts = vec![[0.0; 3]; 20000];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    add_noise(&mut pts, &NoiseSpec::default(), &mut rng);
    let far = pts.iter().filter(|p| p.iter().any(|v| v.abs() > 0.03)).count();
    // 1% outliers (200) with 0.1 m std: about 3/4 of them leave the 3 cm box; sensor noise (3 mm) never does
    assert!((120..=200).contains(&far), "{far}");
    let inliers: Vec<f64> = pts.iter().filter(|p| p.iter().all(|v| v.abs() < 0.02)).map(|p| p[0]).collect();
    let std = (inliers.iter().map(|v| v * v).sum::<f64>() / inliers.len() as f64).sqrt();
    assert!((std - 0.003).abs() < 0.0003, "{std}");
}

#[test]
fn picture_of_every_task_is_written() {
    let dir = tempfile::tempdir().unwrap();
    for (t, b) in [("cube_pick", "robotiq_2f85"), ("keyboard_press", "human"), ("bottle_pump", "wuji")] {
        let out = std::env::var_os("KITE_PICTURE_DIR").map(std::path::PathBuf::from).unwrap_or_else(|| dir.path().to_path_buf()).join(format!("{t}.png"));
        kite_core::sim::picture::picture(&root().join(format!("tasks/{t}.yaml")), b, 1, &out).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }
}

#[test]
fn an_occluded_object_keeps_its_last_cloud_within_an_episode_and_not_across_one() {
    let mut env = env("cube_pick", "robotiq_2f85");
    env.reset(1).unwrap();
    let seen = env.observe().unwrap();
    assert_eq!(seen.points.len(), 256);
    // The cube far outside both cameras' view: no camera sees it.
    let mut away = env.object_state();
    away.pos_m = [5.0, 5.0, -5.0];
    env.set_object_state(&away).unwrap();
    env.forward();
    let err = env.point_cloud().unwrap_err().to_string();
    assert!(err.contains("no camera sees the object"), "{err}");
    // The observation holds the last cloud seen this episode.
    assert_eq!(env.observe().unwrap().points, seen.points);
    // A new episode has seen nothing yet: the same view is an error there.
    env.reset(1).unwrap();
    env.set_object_state(&away).unwrap();
    env.forward();
    let err = env.observe().unwrap_err().to_string();
    assert!(err.contains("no camera sees the object"), "{err}");
}
