//! Every simulation body in every task scene (MuJoCo): it loads, holds its
//! initial configuration, and tracks a commanded trajectory.

use std::path::{Path, PathBuf};

use kite_core::sim::{Backend, MujocoBackend, Task};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn task(name: &str) -> Task {
    Task::load(root().join(format!("tasks/{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"))
}

/// The five simulated bodies of the paper (Sec. 4.1); the MANO hand is kinematic only.
const BODIES: [&str; 5] = ["robotiq_2f85", "barrett", "allegro", "wuji", "robotiq_stick"];
const TASKS: [&str; 3] = ["cube_pick", "keyboard_press", "bottle_pump"];

/// Drift limit over 2 s of holding (the bar): 1 mm.
const HOLD_DRIFT_LIMIT_M: f64 = 1e-3;
const HOLD_S: f64 = 2.0;

/// Tracking tolerances along the smooth test trajectory below, against the target of the
/// current or the previous command (one control period of lag is inherent). Measured
/// (this machine): base <= 0.11 mm and 0.0012 rad, joints <= 0.015 rad (Barrett).
const TRACK_BASE_POS_TOL_M: f64 = 0.001;
const TRACK_BASE_ROT_TOL_RAD: f64 = 0.005;
const TRACK_JOINT_TOL_RAD: f64 = 0.03;

fn max_drift(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    a.iter().zip(b).map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()).fold(0.0, f64::max)
}

fn rot_err(q: &[f64], r: &[f64]) -> f64 {
    use kite_core::embodiment::rotation_from_6d;
    let a = rotation_from_6d(&q[3..9]);
    let b = rotation_from_6d(&r[3..9]);
    let rel = a.transpose() * b;
    ((rel.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}

#[test]
fn every_body_loads_holds_and_tracks_in_every_task() {
    let mut report = Vec::new();
    for t in TASKS {
        let task = task(t);
        for b in BODIES {
            let mut env = MujocoBackend::new(&task, b).unwrap_or_else(|e| panic!("{t}/{b}: {e}"));
            // hold: command the initial configuration for 2 s
            let q0 = env.q();
            let p0 = env.link_positions();
            let steps = (HOLD_S / env.control_period_s()).round() as usize;
            for _ in 0..steps {
                env.command(&q0).unwrap();
                env.step().unwrap();
            }
            let drift = max_drift(&p0, &env.link_positions());
            assert!(drift < HOLD_DRIFT_LIMIT_M, "{t}/{b}: link drift {drift:.2e} m over {HOLD_S} s (limit {HOLD_DRIFT_LIMIT_M} m)");

            // track: over 2 s, the base moves 5 cm along +x and 3 cm up and turns 0.3 rad about
            // world z; every joint moves a quarter of the way towards its upper limit (cosine profile)
            let layout = env.layout().clone();
            let j0 = layout.joint_offset();
            let target_at = |s: f64| {
                let s = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
                let mut q = q0.clone();
                q[0] += 0.05 * s;
                q[2] += 0.03 * s;
                let r = kite_core::embodiment::rotation_from_6d(&q0[3..9]);
                let rz = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.3 * s);
                q[3..9].copy_from_slice(&kite_core::embodiment::rotation_to_6d(&(rz.matrix() * r)));
                for (i, slot) in layout.slots.iter().enumerate().skip(j0) {
                    q[i] = q0[i] + 0.25 * s * (slot.upper - q0[i]);
                }
                q
            };
            let n = (2.0 / env.control_period_s()).round() as usize;
            let (mut e_pos, mut e_rot, mut e_joint) = (0.0f64, 0.0f64, 0.0f64);
            // settle 0.5 s at the end so the final error is measured too
            for k in 0..n + 10 {
                let s = ((k + 1) as f64 / n as f64).min(1.0);
                let qt = target_at(s);
                env.command(&qt).unwrap();
                env.step().unwrap();
                let q = env.q();
                // error against the target of the previous command period (one period of lag is inherent)
                let qt_prev = target_at((k as f64 / n as f64).min(1.0));
                let pos = ((0..3).map(|i| (q[i] - qt[i]).powi(2)).sum::<f64>().sqrt()).min((0..3).map(|i| (q[i] - qt_prev[i]).powi(2)).sum::<f64>().sqrt());
                e_pos = e_pos.max(pos);
                e_rot = e_rot.max(rot_err(&q, &qt).min(rot_err(&q, &qt_prev)));
                for i in j0..q.len() {
                    e_joint = e_joint.max((q[i] - qt[i]).abs().min((q[i] - qt_prev[i]).abs()));
                }
            }
            report.push(format!("{t:15} {b:14} drift {:.3} mm  track base {:.2} mm {:.4} rad  joints {:.4} rad", drift * 1e3, e_pos * 1e3, e_rot, e_joint));
            assert!(e_pos < TRACK_BASE_POS_TOL_M, "{t}/{b}: base position error {e_pos:.4} m (tolerance {TRACK_BASE_POS_TOL_M} m)");
            assert!(e_rot < TRACK_BASE_ROT_TOL_RAD, "{t}/{b}: base rotation error {e_rot:.4} rad (tolerance {TRACK_BASE_ROT_TOL_RAD} rad)");
            assert!(e_joint < TRACK_JOINT_TOL_RAD, "{t}/{b}: joint error {e_joint:.4} rad (tolerance {TRACK_JOINT_TOL_RAD} rad)");
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn mano_hand_is_refused_with_the_reason() {
    let task = task("keyboard_press");
    let err = MujocoBackend::new(&task, "human").err().expect("MANO is kinematic only");
    let msg = err.to_string();
    assert!(msg.contains("kinematic only"), "{msg}");
}

#[test]
fn same_seed_same_episode() {
    let task = task("cube_pick");
    let mut a = MujocoBackend::new(&task, "robotiq_2f85").unwrap();
    let mut b = MujocoBackend::new(&task, "robotiq_2f85").unwrap();
    a.reset(7).unwrap();
    b.reset(7).unwrap();
    assert_eq!(a.episode(), b.episode());
    for _ in 0..5 {
        a.step().unwrap();
        b.step().unwrap();
    }
    assert_eq!(a.q(), b.q());
    assert_eq!(a.object_state(), b.object_state());
    a.reset(8).unwrap();
    assert_ne!(a.episode(), b.episode());
    let ep = a.episode();
    let side = ep.cube_side_m.unwrap();
    assert!((0.035..=0.05).contains(&side), "{side}");
    assert!(ep.offset_xy_m.iter().all(|v| v.abs() <= 0.05));
}

/// A body whose collision geometry is a mesh given as ASCII STL (MuJoCo itself rejects ASCII
/// STL; the generated MJCF inlines the vertices): a Robotiq with an ASCII-STL block as a tool.
#[test]
fn ascii_stl_mesh_body_simulates() {
    let dir = tempfile::tempdir().unwrap();
    // a 2 cm cube as 12 triangles, ASCII STL
    let v = |x: f64, y: f64, z: f64| format!("vertex {x} {y} {z}");
    let h = 0.01;
    let quads = [
        [[-h, -h, -h], [h, -h, -h], [h, h, -h], [-h, h, -h]],
        [[-h, -h, h], [-h, h, h], [h, h, h], [h, -h, h]],
        [[-h, -h, -h], [-h, -h, h], [h, -h, h], [h, -h, -h]],
        [[-h, h, -h], [h, h, -h], [h, h, h], [-h, h, h]],
        [[-h, -h, -h], [-h, h, -h], [-h, h, h], [-h, -h, h]],
        [[h, -h, -h], [h, -h, h], [h, h, h], [h, h, -h]],
    ];
    let mut stl = String::from("solid block\n");
    for q in quads {
        for t in [[0, 1, 2], [0, 2, 3]] {
            stl += "facet normal 0 0 0\nouter loop\n";
            for i in t {
                stl += &format!("{}\n", v(q[i][0], q[i][1], q[i][2]));
            }
            stl += "endloop\nendfacet\n";
        }
    }
    stl += "endsolid block\n";
    std::fs::write(dir.path().join("block.stl"), stl).unwrap();
    let emb = root().join("embodiments");
    std::fs::write(
        dir.path().join("mesh_gripper.yaml"),
        format!(
            "name: mesh_gripper\nkind: composite\ncomposite:\n  body: {}\n  tools:\n    - name: block\n      link: base_link\n      origin: {{ xyz: [0.0, 0.0, -0.02] }}\n      geometry:\n        - shape: {{ mesh: {{ path: block.stl }} }}\n",
            emb.join("robotiq_2f85.yaml").display()
        ),
    )
    .unwrap();
    let yaml = std::fs::read_to_string(root().join("tasks/cube_pick.yaml")).unwrap();
    let yaml = yaml
        .replace("bodies_dir: ../embodiments", &format!("bodies_dir: {}", dir.path().display()))
        .replace("scene: cube_pick.xml", &format!("scene: {}", root().join("tasks/cube_pick.xml").display()))
        .replace("bodies:\n", "bodies:\n  mesh_gripper: { base_xyz_m: [0.0, 0.0, 0.30], base_rpy_rad: [3.141592653589793, 0.0, 0.0] }\n");
    let tp = dir.path().join("cube_pick.yaml");
    std::fs::write(&tp, yaml).unwrap();
    let task = Task::load(&tp).unwrap();
    let mut env = MujocoBackend::new(&task, "mesh_gripper").unwrap_or_else(|e| panic!("{e}"));
    let m = env.model();
    let nmesh = m.ffi().nmesh;
    assert_eq!(nmesh, 1, "the block is a MuJoCo mesh");
    let q0 = env.q();
    let p0 = env.link_positions();
    for _ in 0..40 {
        env.command(&q0).unwrap();
        env.step().unwrap();
    }
    assert!(max_drift(&p0, &env.link_positions()) < HOLD_DRIFT_LIMIT_M);
}

#[test]
fn sim_section_reaches_the_mjcf() {
    use kite_core::sim::mjcf::{body_mjcf, SimParams};
    let mut body = kite_core::embodiment::Embodiment::load(root().join("embodiments/robotiq_2f85.yaml")).unwrap();
    let p = SimParams::of(&body);
    assert_eq!((p.joint_kp, p.joint_kv, p.condim), (2.0, 0.1, 4), "the YAML's sim: section");
    body.spec.sim.as_mut().unwrap().joint_kp = Some(7.5);
    body.spec.sim.as_mut().unwrap().condim = Some(6);
    let m = body_mjcf(&body, &kite_core::embodiment::model::Pose64::identity()).unwrap();
    assert!(m.actuator.contains("kp=\"7.5\""), "{}", m.actuator);
    assert!(m.worldbody.contains("condim=\"6\""));
    // one actuator (finger_joint), five mimic equalities plus the base weld
    assert_eq!(m.actuator.matches("<position").count(), 1);
    assert_eq!(m.equality.matches("<joint").count(), 5);
    assert_eq!(m.equality.matches("<weld").count(), 1);
}

/// A body the task does not list: `allegro.yaml`'s model under a new name, in a
/// folder of its own, named by its path for this process.
fn new_hand(dir: &Path, name: &str, start: &str) -> PathBuf {
    let urdf = root().join("embodiments/models/allegro/allegro.urdf");
    let yaml = format!("name: {name}\nkind: urdf\nbase: floating\nurdf:\n  path: {}\nsim:\n  joint_kp: 2.0\n  joint_kv: 0.1\n  joint_armature: 0.002\n  friction: [1.0, 0.01, 0.0001]\n  density: 1000\n  condim: 4\n  base_timeconst_s: 0.01\n{start}", urdf.display());
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(&p, yaml).unwrap();
    p
}

#[test]
fn a_body_the_task_does_not_list_starts_at_its_own_or_a_derived_pose() {
    use kite_core::embodiment::Embodiment;
    let dir = tempfile::tempdir().unwrap();
    let t = task("bottle_pump");
    // Not registered, not beside the tasks: the error says how to name it.
    let e = t.body_path("new_hand_a").unwrap_err().to_string();
    assert!(e.contains("no body `new_hand_a`") && e.contains("--target path/to/new_hand_a.yaml"), "{e}");

    // No `start:`: above the table centre, base +z down, the lowest point 0.25 m up.
    let derived = new_hand(dir.path(), "new_hand_a", "");
    assert_eq!(kite_core::sim::task::register_body_file(&derived).unwrap(), "new_hand_a");
    assert_eq!(t.body_path("new_hand_a").unwrap(), std::fs::canonicalize(&derived).unwrap());
    let body = Embodiment::load(&derived).unwrap();
    let (init, from) = t.initial_for(&body);
    assert_eq!(from, body.path, "the start comes from the body");
    assert_eq!(init.base_rpy_rad, [std::f64::consts::PI, 0.0, 0.0]);
    assert_eq!(&init.base_xyz_m[..2], &[0.0, 0.0]);
    let mut env = MujocoBackend::new(&t, "new_hand_a").unwrap_or_else(|e| panic!("{e}"));
    let q0 = env.q().to_vec();
    assert!((q0[2] - init.base_xyz_m[2]).abs() < 1e-3, "the base starts at the derived height: {} vs {}", q0[2], init.base_xyz_m[2]);
    // The lowest link origin is above the clearance minus the geometry's extent, and
    // well clear of the bottle (0.15 m with its pump head).
    let poses = body.model.fk_plan::<f64>().poses(&q0);
    let lowest = poses.iter().map(|p| p.translation.vector.z).fold(f64::INFINITY, f64::min);
    assert!((kite_core::sim::task::DERIVED_START_CLEARANCE_M - 1e-6..0.40).contains(&lowest), "lowest link origin at {lowest} m");
    let bottle = env.object_state().pos_m;
    env.reset(1).unwrap();
    assert_eq!(env.object_state().pos_m[2], bottle[2], "the hand does not touch the bottle at reset");

    // A `start:` block: the base where it says, the joints set.
    let own = new_hand(dir.path(), "new_hand_b", "start:\n  base_xyz_m: [0.02, -0.01, 0.5]\n  joints: { joint_1.0: 0.4 }\n");
    kite_core::sim::task::register_body_file(&own).unwrap();
    let env = MujocoBackend::new(&t, "new_hand_b").unwrap_or_else(|e| panic!("{e}"));
    let b = Embodiment::load(&own).unwrap();
    let q = env.q();
    assert!((q[0] - 0.02).abs() < 1e-3 && (q[1] + 0.01).abs() < 1e-3 && (q[2] - 0.5).abs() < 1e-3, "{:?}", &q[..3]);
    assert!((q[b.model.layout.slot_index("joint_1.0").unwrap()] - 0.4).abs() < 0.02);

    // A start joint the body does not have is refused, naming the body's YAML.
    let bad = new_hand(dir.path(), "new_hand_c", "start:\n  joints: { thumb_joint: 0.4 }\n");
    kite_core::sim::task::register_body_file(&bad).unwrap();
    let e = match MujocoBackend::new(&t, "new_hand_c") {
        Ok(_) => panic!("an unknown start joint is refused"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("new_hand_c.yaml") && e.contains("start.joints") && e.contains("thumb_joint"), "{e}");
    // The task's own entry wins over a body's start.
    let (init, from) = t.initial_for(&Embodiment::load(root().join("embodiments/allegro.yaml")).unwrap());
    assert_eq!((from, init.base_xyz_m), (t.path.clone(), [0.0, 0.0, 0.45]));
}
