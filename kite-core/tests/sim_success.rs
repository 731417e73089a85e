//! Success detectors (paper appendix B.1) on constructed states, in the real scenes.

use std::path::{Path, PathBuf};

use kite_core::sim::success::{bottle_pumped, cube_lifted, key_pressed, SuccessDetector};
use kite_core::sim::{MujocoBackend, Task};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn env(task: &str, body: &str) -> (Task, MujocoBackend) {
    let t = Task::load(root().join(format!("tasks/{task}.yaml"))).unwrap_or_else(|e| panic!("{e}"));
    let b = MujocoBackend::new(&t, body).unwrap_or_else(|e| panic!("{e}"));
    (t, b)
}

#[test]
fn thresholds_are_the_appendix_values() {
    assert!(cube_lifted(0.02, 0.0701, 0.05));
    assert!(!cube_lifted(0.02, 0.0699, 0.05));
    assert!(key_pressed(-0.0021, 0.004, 0.5));
    assert!(!key_pressed(-0.0019, 0.004, 0.5));
    assert!(bottle_pumped(0.06, 0.0701, -0.0101, 0.01, 0.01));
    assert!(!bottle_pumped(0.06, 0.0699, -0.0101, 0.01, 0.01));
    assert!(!bottle_pumped(0.06, 0.0701, -0.0099, 0.01, 0.01));
}

#[test]
fn cube_lifted_and_not_lifted() {
    let (task, mut env) = env("cube_pick", "robotiq_2f85");
    let s0 = env.object_state();
    let mut det = SuccessDetector::new(&task, &s0);
    assert!(!det.update(&s0), "resting cube is not a success");
    let mut s = s0.clone();
    s.pos_m[2] += 0.04;
    env.set_object_state(&s).unwrap();
    let read = env.object_state();
    assert!((read.pos_m[2] - s.pos_m[2]).abs() < 1e-9);
    assert!(!det.update(&read), "4 cm is not lifted enough");
    s.pos_m[2] = s0.pos_m[2] + 0.051;
    env.set_object_state(&s).unwrap();
    assert!(det.update(&env.object_state()), "5.1 cm is lifted");
}

#[test]
fn keys_pressed_and_not_pressed() {
    let (task, mut env) = env("keyboard_press", "wuji");
    let s0 = env.object_state();
    assert_eq!(s0.joints_m.len(), 8);
    let mut det = SuccessDetector::new(&task, &s0);
    assert!(!det.update(&s0));
    let press = |s: &mut kite_core::sim::ObjectState, key: &str, v: f64| {
        s.joints_m.iter_mut().find(|(n, _)| n == key).unwrap().1 = v;
    };
    // targets key_2, key_5, key_3; travel 4 mm
    let mut s = s0.clone();
    press(&mut s, "key_2", -0.003);
    press(&mut s, "key_5", -0.0015); // 37.5%: not pressed
    env.set_object_state(&s).unwrap();
    assert!(!det.update(&env.object_state()));
    press(&mut s, "key_2", 0.0);
    press(&mut s, "key_5", -0.0025);
    press(&mut s, "key_4", -0.004); // not a target
    env.set_object_state(&s).unwrap();
    assert!(!det.update(&env.object_state()), "key_3 was never pressed");
    press(&mut s, "key_5", 0.0);
    press(&mut s, "key_3", -0.0021);
    env.set_object_state(&s).unwrap();
    assert!(det.update(&env.object_state()), "every target pressed in turn");
    assert_eq!(det.press_order(), &[0, 1, 2]);
    // all at once, read back from the simulator
    let mut all = s0.clone();
    for k in ["key_2", "key_5", "key_3"] {
        press(&mut all, k, -0.0021);
    }
    env.set_object_state(&all).unwrap();
    assert!(SuccessDetector::new(&task, &s0).state_meets(&env.object_state()));
}

#[test]
fn bottle_lifted_and_pumped_together() {
    let (task, mut env) = env("bottle_pump", "wuji");
    let s0 = env.object_state();
    let det = SuccessDetector::new(&task, &s0);
    let mut s = s0.clone();
    s.pos_m[2] += 0.02;
    env.set_object_state(&s).unwrap();
    assert!(!det.state_meets(&env.object_state()), "lifted, pump up");
    s.pos_m[2] = s0.pos_m[2];
    s.joints_m[0].1 = -0.012;
    env.set_object_state(&s).unwrap();
    assert!(!det.state_meets(&env.object_state()), "pumped, not lifted");
    s.pos_m[2] = s0.pos_m[2] + 0.011;
    env.set_object_state(&s).unwrap();
    assert!(det.state_meets(&env.object_state()), "lifted 1.1 cm and pumped 1.2 cm");
    s.joints_m[0].1 = -0.009;
    env.set_object_state(&s).unwrap();
    assert!(!det.state_meets(&env.object_state()), "pump 0.9 cm is not enough");
}

#[test]
fn spring_returns_a_released_key() {
    let (_task, mut env) = env("keyboard_press", "robotiq_stick");
    let mut s = env.object_state();
    s.joints_m[3].1 = -0.004;
    env.set_object_state(&s).unwrap();
    for _ in 0..100 {
        env.physics_step().unwrap();
    }
    let v = env.object_state().joints_m[3].1;
    assert!(v > -0.0002, "key_3 did not spring back: {v}");
}
