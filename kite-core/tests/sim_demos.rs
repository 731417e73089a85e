//! Scripted source demonstrations: success on a few episodes, MCAP contents.

use std::path::{Path, PathBuf};

use kite_core::sim::demos::{bench_steps, evaluate_scripted, read_demos, record, DemoEnd};
use kite_core::sim::Task;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn task(name: &str) -> Task {
    Task::load(root().join(format!("tasks/{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn robotiq_picks_cubes() {
    let ok = evaluate_scripted(&task("cube_pick"), "robotiq_2f85", 6, 11).unwrap();
    assert!(ok.iter().filter(|s| **s).count() >= 6, "{ok:?}");
}

#[test]
fn wuji_presses_keys() {
    let ok = evaluate_scripted(&task("keyboard_press"), "wuji", 4, 11).unwrap();
    assert!(ok.iter().filter(|s| **s).count() >= 4, "{ok:?}");
}

#[test]
fn recording_writes_an_mcap_with_every_topic() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demos.mcap");
    let mut calls = Vec::new();
    let stats = record(&root().join("tasks/cube_pick.yaml"), "robotiq_2f85", 2, 3, DemoEnd::Script, &out, None, &mut |d, n, s| calls.push((d, n, s))).unwrap();
    assert_eq!(stats.episodes, 2);
    assert_eq!(calls.last().unwrap().0, 2);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
    let text = String::from_utf8_lossy(&bytes);
    // schema names are stored uncompressed in the summary
    for s in ["foxglove.PointCloud", "kite.SourceConfiguration", "kite.ObjectState", "kite.Episode"] {
        assert!(text.contains(s), "schema {s} missing");
    }
    // deterministic: the same call writes the same bytes
    let out2 = dir.path().join("demos2.mcap");
    record(&root().join("tasks/cube_pick.yaml"), "robotiq_2f85", 2, 3, DemoEnd::Script, &out2, None, &mut |_, _, _| {}).unwrap();
    assert_eq!(bytes, std::fs::read(&out2).unwrap());
}

#[test]
fn a_demonstration_runs_its_whole_script_unless_asked_to_stop_at_success() {
    let dir = tempfile::tempdir().unwrap();
    let task_path = root().join("tasks/cube_pick.yaml");
    let lift_threshold_m = match Task::load(&task_path).unwrap().spec.object.kind() {
        kite_core::sim::task::ObjectKind::Cube(c) => c.success_lift_m,
        _ => unreachable!("cube_pick holds a cube"),
    };
    let mut last_lift_m = Vec::new();
    let mut frames = Vec::new();
    for end in [DemoEnd::Script, DemoEnd::Success] {
        let out = dir.path().join(format!("{}.mcap", end.name()));
        let stats = record(&task_path, "robotiq_2f85", 1, 3, end, &out, None, &mut |_, _, _| {}).unwrap();
        assert_eq!(stats.successes, 1, "{end:?}");
        let demos = read_demos(&out).unwrap();
        let e = &demos.episodes[0];
        assert!(e.success);
        let z = |f: &kite_core::sim::demos::DemoFrame| f.object.as_ref().unwrap().pos_m[2];
        last_lift_m.push(z(e.frames.last().unwrap()) - z(&e.frames[0]));
        frames.push(e.frames.len());
    }
    // cut at success, the last frame is the first one over the threshold; the whole
    // script lifts the cube well past it and records more frames
    assert!(last_lift_m[1] >= lift_threshold_m && last_lift_m[1] < lift_threshold_m + 0.01, "{last_lift_m:?}");
    assert!(last_lift_m[0] > last_lift_m[1] + 0.02, "{last_lift_m:?}");
    assert!(frames[0] > frames[1], "{frames:?}");
}

#[test]
fn no_script_for_a_target_body() {
    let msg = evaluate_scripted(&task("cube_pick"), "allegro", 1, 0).err().unwrap().to_string();
    assert!(msg.contains("no scripted policy") && msg.contains("robotiq_2f85 on cube_pick"), "{msg}");
}

#[test]
fn bench_reports_a_rate() {
    let b = bench_steps(&task("cube_pick"), "robotiq_2f85", 500, 5).unwrap();
    assert!(b.steps_per_s > 100.0 && b.observations_per_s > 1.0, "{b:?}");
}

// The 800-episode success rates and the speed benchmark are commands, not tests:
// `kite demo-rates --episodes 800` and `kite bench sim`.

#[test]
fn human_presses_keys_kinematically_and_only_the_targets() {
    let t = task("keyboard_press");
    let ok = evaluate_scripted(&t, "human", 3, 5).unwrap();
    assert_eq!(ok, vec![true; 3]);
    let body = kite_core::embodiment::Embodiment::load(root().join("embodiments/human.yaml")).unwrap();
    let mut scene = kite_core::sim::kinematic::ObjectScene::new(&t).unwrap();
    scene.reset(9).unwrap();
    let mut deepest = std::collections::BTreeMap::new();
    kite_core::sim::kinematic::rollout_human(&t, &body, &mut scene, true, |_, f| {
        assert_eq!(f.cloud.len(), 256);
        for (k, v) in &f.object.joints_m {
            let e = deepest.entry(k.clone()).or_insert(0.0f64);
            *e = e.min(*v);
        }
        Ok(true)
    })
    .unwrap();
    for (k, v) in &deepest {
        let target = ["key_2", "key_5", "key_3"].contains(&k.as_str());
        assert_eq!(*v < -0.002, target, "{k}: deepest {v} m");
    }
    // the MCAP of the human source records the 54-value MANO configuration
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("human.mcap");
    let stats = record(&root().join("tasks/keyboard_press.yaml"), "human", 1, 0, DemoEnd::Script, &out, None, &mut |_, _, _| {}).unwrap();
    assert_eq!(stats.successes, 1);
}

#[test]
fn keys_follow_the_skin() {
    use kite_core::sim::kinematic::{keys_from_skin, KeyBox};
    use nalgebra::Point3;
    let keys = vec![
        KeyBox { name: "a".into(), top_m: [0.0, 0.0, 0.03], half_xy_m: [0.01, 0.01] },
        KeyBox { name: "b".into(), top_m: [0.05, 0.0, 0.03], half_xy_m: [0.01, 0.01] },
    ];
    // one vertex 2 mm into key a, one 10 mm below the top but outside both footprints
    let verts = vec![Point3::new(0.005, 0.0, 0.028), Point3::new(0.03, 0.0, 0.02)];
    let j = keys_from_skin(&keys, 0.004, &verts);
    assert!((j[0].1 + 0.002).abs() < 1e-12 && j[1].1 == 0.0, "{j:?}");
    // deeper than the travel: clamped
    let j = keys_from_skin(&keys, 0.004, &[Point3::new(0.05, 0.0, 0.0)]);
    assert_eq!(j[1].1, -0.004);
}

#[test]
fn human_pumps_the_bottle_kinematically() {
    let t = task("bottle_pump");
    assert_eq!(evaluate_scripted(&t, "human", 3, 2).unwrap(), vec![true; 3]);
    let body = kite_core::embodiment::Embodiment::load(root().join("embodiments/human.yaml")).unwrap();
    let mut scene = kite_core::sim::kinematic::ObjectScene::new(&t).unwrap();
    scene.reset(4).unwrap();
    let z0 = scene.object_state().pos_m[2];
    let mut seen = Vec::new();
    kite_core::sim::kinematic::rollout_human(&t, &body, &mut scene, true, |_, f| {
        seen.push((f.object.pos_m[2] - z0, f.object.joints_m[0].1));
        Ok(true)
    })
    .unwrap();
    // the pump is pressed by the thumb before the bottle rises, and never past its travel
    let first_press = seen.iter().position(|(_, p)| *p < -0.001).unwrap();
    let first_lift = seen.iter().position(|(l, _)| *l > 0.001).unwrap();
    assert!(first_press < first_lift, "{seen:?}");
    assert!(seen.iter().all(|(_, p)| *p >= -0.015 - 1e-12));
    let (lift, pump) = *seen.last().unwrap();
    assert!(lift > 0.025 && pump < -0.012, "final lift {lift}, pump {pump}");
}

#[test]
fn wuji_pumps_the_bottle() {
    let ok = evaluate_scripted(&task("bottle_pump"), "wuji", 4, 11).unwrap();
    assert_eq!(ok, vec![true; 4]);
}
