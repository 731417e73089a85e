//! Bad input gives a clear error with the fix: a task naming an unknown body, a
//! broken MJCF scene, a missing MuJoCo library, bad `sim:` fields.

use std::path::{Path, PathBuf};

use kite_core::embodiment::EmbodimentSpec;
use kite_core::sim::{MujocoBackend, Task};

#[path = "../build_mujoco.rs"]
mod build_mujoco;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A copy of a task and its scene in a temp dir, with `edit` applied to the YAML and `scene_edit` to the MJCF.
fn temp_task(name: &str, edit: impl Fn(String) -> String, scene_edit: impl Fn(String) -> String) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let yaml = std::fs::read_to_string(root().join(format!("tasks/{name}.yaml"))).unwrap();
    let yaml = yaml.replace("bodies_dir: ../embodiments", &format!("bodies_dir: {}", root().join("embodiments").display()));
    let scene = std::fs::read_to_string(root().join(format!("tasks/{name}.xml"))).unwrap();
    let p = dir.path().join(format!("{name}.yaml"));
    std::fs::write(&p, edit(yaml)).unwrap();
    std::fs::write(dir.path().join(format!("{name}.xml")), scene_edit(scene)).unwrap();
    (dir, p)
}

#[test]
fn unknown_body_names_the_task_field_and_the_known_bodies() {
    let task = Task::load(root().join("tasks/cube_pick.yaml")).unwrap();
    let msg = MujocoBackend::new(&task, "no_such_hand").err().unwrap().to_string();
    assert!(msg.contains("cube_pick.yaml") && msg.contains("no_such_hand") && msg.contains("robotiq_2f85"), "{msg}");

    // a task listing a body whose YAML does not exist
    let (_d, p) = temp_task("cube_pick", |y| y.replace("  wuji: {", "  ghost_hand: { base_xyz_m: [0, 0, 0.4], base_rpy_rad: [0, 0, 0] }\n  wuji: {"), |s| s);
    let task = Task::load(&p).unwrap();
    let msg = MujocoBackend::new(&task, "ghost_hand").err().unwrap().to_string();
    assert!(msg.contains("ghost_hand.yaml") && msg.contains("does not exist"), "{msg}");
}

#[test]
fn broken_mjcf_names_the_scene_and_mujocos_reason() {
    let (_d, p) = temp_task("cube_pick", |y| y, |s| s.replace("<geom name=\"cube\" type=\"box\"", "<geom name=\"cube\" type=\"boxx\""));
    let task = Task::load(&p).unwrap();
    let msg = MujocoBackend::new(&task, "robotiq_2f85").err().unwrap().to_string();
    assert!(msg.contains("cube_pick.xml") && msg.contains("not valid MJCF") && msg.contains("boxx"), "{msg}");

    let (_d, p) = temp_task("cube_pick", |y| y, |s| s.replace("</mujoco>", ""));
    let task = Task::load(&p).unwrap();
    let msg = MujocoBackend::new(&task, "robotiq_2f85").err().unwrap().to_string();
    assert!(msg.contains("cube_pick.xml") && msg.contains("</mujoco>"), "{msg}");

    // a camera the task names but the scene lacks
    let (_d, p) = temp_task("cube_pick", |y| y.replace("names: [cam_right, cam_left]", "names: [cam_right, cam_top]"), |s| s);
    let task = Task::load(&p).unwrap();
    let msg = MujocoBackend::new(&task, "robotiq_2f85").err().unwrap().to_string();
    assert!(msg.contains("cameras.names") && msg.contains("cam_top"), "{msg}");
}

#[test]
fn bad_task_fields_are_named() {
    let (_d, p) = temp_task("cube_pick", |y| y.replace("max_steps: 120", "max_steps: 120\nmax_stepz: 3"), |s| s);
    let msg = Task::load(&p).err().unwrap().to_string();
    assert!(msg.contains("max_stepz"), "{msg}");
    let (_d, p) = temp_task("cube_pick", |y| y.replace("side_m: [0.035, 0.050]", "side_m: [0.05, 0.035]"), |s| s);
    let msg = Task::load(&p).err().unwrap().to_string();
    assert!(msg.contains("object.cube.side_m"), "{msg}");
    let (_d, p) = temp_task("keyboard_press", |y| y.replace("targets: [key_2, key_5, key_3]", "targets: [key_2, key_9]"), |s| s);
    let msg = Task::load(&p).err().unwrap().to_string();
    assert!(msg.contains("object.keyboard.targets") && msg.contains("key_9"), "{msg}");
    let (_d, p) = temp_task("cube_pick", |y| y.replace("joints: { finger_joint: 0.0 }", "joints: { finger_joint: 2.0 }"), |s| s);
    let task = Task::load(&p).unwrap();
    let msg = MujocoBackend::new(&task, "robotiq_2f85").err().unwrap().to_string();
    assert!(msg.contains("bodies.robotiq_2f85.joints.finger_joint") && msg.contains("outside the joint limits"), "{msg}");
}

#[test]
fn missing_mujoco_library_says_to_run_the_script() {
    let empty = tempfile::tempdir().unwrap();
    let msg = build_mujoco::check_mujoco_dir(Some(empty.path())).err().unwrap();
    assert!(msg.contains("libmujoco.so") && msg.contains("scripts/mujoco-lib.sh"), "{msg}");
    let msg = build_mujoco::check_mujoco_dir(None).err().unwrap();
    assert!(msg.contains("MUJOCO_DYNAMIC_LINK_DIR") && msg.contains("scripts/mujoco-lib.sh"), "{msg}");
    // the project's own directory passes (this test binary runs, so the library loaded)
    assert!(build_mujoco::check_mujoco_dir(Some(&root().join(".deps/mujoco"))).is_ok());
}

#[test]
fn sim_section_is_validated() {
    let f = Path::new("x.yaml");
    let base = "name: x\nkind: urdf\nurdf: { path: a.urdf }\n";
    assert!(EmbodimentSpec::from_yaml(f, &format!("{base}sim: {{ joint_kp: 2.0, condim: 4, density: 800 }}\n")).is_ok());
    let e = EmbodimentSpec::from_yaml(f, &format!("{base}sim: {{ condim: 5 }}\n")).err().unwrap().to_string();
    assert!(e.contains("sim.condim"), "{e}");
    let e = EmbodimentSpec::from_yaml(f, &format!("{base}sim: {{ joint_kpp: 2.0 }}\n")).err().unwrap().to_string();
    assert!(e.contains("joint_kpp"), "{e}");
    let e = EmbodimentSpec::from_yaml(f, &format!("{base}sim: {{ base_timeconst_s: 0 }}\n")).err().unwrap().to_string();
    assert!(e.contains("sim.base_timeconst_s"), "{e}");
}
