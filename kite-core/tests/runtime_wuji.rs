//! The physical Wuji hand as a runtime backend, against the simulated device
//! (`kite_wuji::FakeHand`): the closed loop reaches a decoded joint target with
//! the base held at the mount; faults mid-episode stop the loop with the reason
//! and leave the hand as the safety layer defines; non-finite decoder output
//! never reaches the device; a missing camera fails before the hand is touched;
//! joints are mapped by name; calibration and cloud files are checked.

use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::time::Instant;

use kite_core::embodiment::Embodiment;
use kite_core::runtime::wuji::{joint_map, FileCloud, FixedCloud, MountCalibration, NoCamera, PoseSpec, WujiBackend, WujiConfig};
use kite_core::runtime::{run_episode, Decoder, FixedIntent, RuntimeError, StopCause};
use kite_core::sim::Backend;
use kite_wuji::fake::{FakeConfig, FakeHand, Fault};
use kite_wuji::od::Handedness;
use kite_wuji::safety::StopReason;

const Z_DIM: usize = 3;
/// 100 Hz, the safety layer's default rate.
const PERIOD_S: f64 = 0.01;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn wuji() -> Embodiment {
    Embodiment::load(root().join("embodiments/wuji.yaml")).unwrap_or_else(|e| panic!("{e}"))
}

/// The hand above the table, fingers down (keyboard_press's initial Wuji pose).
fn mount() -> MountCalibration {
    let mut m = MountCalibration::at(PoseSpec { xyz_m: [0.0, 0.0, 0.40], rpy_rad: [std::f64::consts::PI, 0.0, 0.0] });
    m.camera = PoseSpec { xyz_m: [0.5, 0.0, 1.0], rpy_rad: [0.0, 0.0, 0.0] };
    m
}

fn cloud() -> Box<FixedCloud> {
    Box::new(FixedCloud { points: vec![[0.0, 0.0, -0.95], [0.01, 0.0, -0.95], [0.0, 0.02, -0.96]], name: "test cloud".into() })
}

fn config() -> WujiConfig {
    WujiConfig { control_period_s: PERIOD_S, points: 8, ..WujiConfig::default() }
}

fn start(fake: &FakeHand) -> WujiBackend<kite_wuji::FakeTransport> {
    WujiBackend::start(fake.transport(), &wuji(), mount(), cloud(), config()).unwrap_or_else(|e| panic!("{e}"))
}

/// Every joint at 40% of its range; the base 10 cm off the mount (must be ignored).
fn target(body: &Embodiment) -> Vec<f64> {
    let l = &body.model.layout;
    let mut q = body.model.neutral_configuration();
    q[0] = 0.1;
    q[2] = 0.3;
    for s in l.joint_offset()..l.dim() {
        q[s] = l.slots[s].lower + 0.4 * (l.slots[s].upper - l.slots[s].lower);
    }
    q
}

struct FixedDecoder {
    q: Vec<f64>,
    nan_from: usize,
    calls: Cell<usize>,
}

impl Decoder for FixedDecoder {
    fn dof(&self) -> usize {
        self.q.len()
    }
    fn z_dim(&self) -> usize {
        Z_DIM
    }
    fn decode(&self, _z: &[f32], _q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        let k = self.calls.get();
        self.calls.set(k + 1);
        let mut q = self.q.clone();
        if k >= self.nan_from && k.is_multiple_of(2) {
            q[12] = f64::NAN;
        }
        Ok(q)
    }
}

fn decoder(q: Vec<f64>) -> FixedDecoder {
    FixedDecoder { q, nan_from: usize::MAX, calls: Cell::new(0) }
}

fn intents(steps: usize) -> FixedIntent {
    FixedIntent { z: vec![0.0; Z_DIM], steps }
}

/// The fake's joint positions in the body's slot order.
fn device_q_by_slot(body: &Embodiment, fake: &FakeHand, side: Handedness) -> Vec<(usize, f64)> {
    let pos = fake.positions_rad();
    kite_wuji::od::JointId::all().map(|j| (body.model.layout.slot_index(&j.urdf_name(side)).unwrap(), pos[j.flat()])).collect()
}

#[test]
fn runtime_wuji_closed_loop_reaches_the_target_with_the_base_at_the_mount() {
    let body = wuji();
    let fake = FakeHand::new(FakeConfig::default());
    let mut hand = start(&fake);
    let goal = target(&body);
    let steps = 100;
    let t = Instant::now();
    let out = run_episode(&mut hand, &mut intents(steps), &decoder(goal.clone()), 0, 1000, &mut |_, _| Ok(true)).unwrap();
    let wall = t.elapsed().as_secs_f64();
    assert_eq!((out.stopped, out.steps, out.holds), (StopCause::SourceExhausted, steps, 0));
    // The device's joints reached the decoded target (mapped by name).
    for (slot, v) in device_q_by_slot(&body, &fake, Handedness::Right) {
        assert!((v - goal[slot]).abs() < 0.02, "slot {slot} (`{}`): device {v}, target {}", body.model.layout.slots[slot].name, goal[slot]);
    }
    // q: the base at the mount whatever the command, the joints measured.
    let q = hand.q();
    let base = mount().base_q();
    assert_eq!(&q[..9], &base[..]);
    assert!((9..q.len()).all(|s| (q[s] - goal[s]).abs() < 0.02));
    let st = hand.stats();
    assert!((st.max_base_deviation_m - (0.1f64.powi(2) + 0.1f64.powi(2)).sqrt()).abs() < 1e-9, "{st:?}");
    assert_eq!(st.steps, steps);
    // Deadline-based: the steps took at least steps * period, and not much more.
    assert!(wall >= steps as f64 * PERIOD_S - 1e-3, "{wall} s for {steps} steps of {PERIOD_S} s");
    assert!(wall < steps as f64 * PERIOD_S + 0.6, "{wall} s for {steps} steps ({} missed deadlines)", st.missed_deadlines);
    // Observations: camera-frame points moved into the world frame (camera at (0.5, 0, 1)), FPS-padded to 8.
    let obs = hand.observe().unwrap();
    assert_eq!(obs.points.len(), 8);
    assert!(obs.points.iter().all(|p| (p[0] - 0.5).abs() < 0.02 && (p[2] - 0.05).abs() < 0.011), "{:?}", obs.points);
    hand.shutdown().unwrap();
    assert!(fake.enabled_joints().iter().all(|e| !e), "shutdown disables the hand");
    assert!(matches!(hand.fault(), Some(StopReason::Stopped)));
    assert!(hand.reset(0).is_err(), "a stopped hand cannot start an episode");
}

#[test]
fn runtime_wuji_disconnect_mid_episode_stops_the_loop() {
    let fake = FakeHand::new(FakeConfig::default());
    let mut hand = start(&fake);
    let f = fake.clone();
    let sent = Cell::new(0);
    let e = run_episode(&mut hand, &mut intents(100), &decoder(target(&wuji())), 0, 1000, &mut |_, r| {
        if r.step == 10 {
            sent.set(f.received_targets_rad().len());
            f.inject(Fault::Disconnect);
        }
        Ok(true)
    })
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RuntimeError::Backend { .. }) && msg.contains("disconnected") && msg.contains("step 11"), "{msg}");
    assert!(matches!(hand.fault(), Some(StopReason::Disconnected { .. })), "{:?}", hand.fault());
    assert_eq!(fake.received_targets_rad().len(), sent.get(), "nothing reached the device after the disconnect");
    // Every later use refuses, with the reason.
    assert!(hand.command(&target(&wuji())).unwrap_err().to_string().contains("disconnected"));
    assert!(hand.reset(0).unwrap_err().to_string().contains("disconnected"));
}

#[test]
fn runtime_wuji_critical_error_disables_the_hand_and_stops_the_loop() {
    let fake = FakeHand::new(FakeConfig::default());
    let mut hand = start(&fake);
    assert!(fake.enabled_joints().iter().all(|e| *e));
    let f = fake.clone();
    // Bit 0 (ADC failure) is critical.
    let e = run_episode(&mut hand, &mut intents(100), &decoder(target(&wuji())), 0, 1000, &mut |_, r| {
        if r.step == 5 {
            f.set_error_code(7, 1);
        }
        Ok(true)
    })
    .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("critical error") && msg.contains("disabled"), "{msg}");
    assert!(matches!(hand.fault(), Some(StopReason::CriticalError { joint: 7, .. })), "{:?}", hand.fault());
    assert!(fake.enabled_joints().iter().all(|e| !e), "a critical error disables every joint");
}

#[test]
fn runtime_wuji_non_finite_output_never_reaches_the_device() {
    let body = wuji();
    let fake = FakeHand::new(FakeConfig::default());
    let mut hand = start(&fake);
    let mut dec = decoder(target(&body));
    dec.nan_from = 3; // every other decode from the fourth on has a NaN joint
    let out = run_episode(&mut hand, &mut intents(20), &dec, 0, 1000, &mut |_, _| Ok(true)).unwrap();
    assert_eq!(out.steps, 20);
    assert!(out.holds >= 8, "{}", out.holds);
    // A direct command with NaN or a wrong length is refused and not sent.
    let mut bad = target(&body);
    bad[15] = f64::NAN;
    assert!(hand.command(&bad).unwrap_err().to_string().contains("not sent"));
    assert!(hand.command(&bad[..20]).is_err());
    let rx = fake.received_targets_rad();
    assert!(rx.len() > 20);
    let lim = fake.factory_limits();
    for t in &rx {
        for (i, v) in t.iter().enumerate() {
            assert!(v.is_finite() && *v >= lim[i].lower_rad - 1e-6 && *v <= lim[i].upper_rad + 1e-6, "joint {i}: {v}");
        }
    }
    assert!(hand.fault().is_none());
}

#[test]
fn runtime_wuji_missing_camera_fails_before_the_hand_is_touched() {
    let fake = FakeHand::new(FakeConfig::default());
    let e = WujiBackend::start(fake.transport(), &wuji(), mount(), Box::new(NoCamera), config()).err().expect("no camera must fail");
    assert!(e.to_string().contains("no camera") && e.to_string().contains("--cloud"), "{e}");
    assert_eq!(fake.stats().sdo_requests, 0);
    assert!(fake.enabled_joints().iter().all(|e| !e));
    // An empty recorded cloud is refused at start too.
    let empty = Box::new(FixedCloud { points: vec![], name: "empty".into() });
    assert!(WujiBackend::start(fake.transport(), &wuji(), mount(), empty, config()).is_err());
}

#[test]
fn runtime_wuji_joints_are_mapped_by_name() {
    let body = wuji();
    let l = &body.model.layout;
    let mut names: Vec<String> = l.slots[9..].iter().map(|s| s.name.clone()).collect();
    names.reverse();
    let map = joint_map(l, "wuji", &names).unwrap();
    assert!(map.iter().zip(&names).all(|(s, n)| l.slots[*s].name == *n));
    // A device joint the body lacks, and a body joint the device lacks.
    names[0] = "right_finger6_joint1".into();
    let e = joint_map(l, "wuji", &names).unwrap_err().to_string();
    assert!(e.contains("right_finger6_joint1"), "{e}");
    names.pop();
    names[0] = "right_finger5_joint4".into();
    let e = joint_map(l, "wuji", &names).unwrap_err().to_string();
    assert!(e.contains("right_finger1_joint1") && e.contains("the hand has none"), "{e}");
    // A left hand does not drive the right-hand body.
    let fake = FakeHand::new(FakeConfig { handedness: Handedness::Left, ..FakeConfig::default() });
    let e = WujiBackend::start(fake.transport(), &body, mount(), cloud(), config()).err().expect("wrong side must fail").to_string();
    assert!(e.contains("left_finger"), "{e}");
}

#[test]
fn runtime_wuji_calibration_and_cloud_files_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("mount.yaml");
    std::fs::write(&good, "hand_base: { xyz_m: [0.0, 0.1, 0.4], rpy_rad: [3.141592653589793, 0.0, 0.0] }\ncamera: { xyz_m: [0.6, 0.0, 0.5], rpy_rad: [0.0, 0.5, 3.14] }\nnote: test\n").unwrap();
    let c = MountCalibration::load(&good).unwrap();
    let b = c.base_q();
    assert_eq!(&b[..3], &[0.0, 0.1, 0.4]);
    assert!((b[3] - 1.0).abs() < 1e-12 && (b[7] + 1.0).abs() < 1e-9, "{b:?}"); // Rx(pi): columns (1,0,0), (0,-1,0)
    for (text, expect) in [
        ("hand_base: { xyz_m: [0.0, 0.1], rpy_rad: [0, 0, 0] }\n", "hand_base"),
        ("hand_base: { xyz_m: [0, 0, 0], rpy_rad: [0, 0, 0] }\ncamra: {}\n", "camra"),
        ("hand_base: { xyz_m: [0, 0, .nan], rpy_rad: [0, 0, 0] }\n", "hand_base"),
    ] {
        let p = dir.path().join("bad.yaml");
        std::fs::write(&p, text).unwrap();
        let e = MountCalibration::load(&p).unwrap_err().to_string();
        assert!(e.contains("bad.yaml") && e.contains(expect), "{e}");
    }
    let j = dir.path().join("c.json");
    std::fs::write(&j, r#"{"points": [[0, 0, 1], [0.1, 0, 1]]}"#).unwrap();
    assert_eq!(FileCloud::load(&j).unwrap().path, j);
    let x = dir.path().join("c.xyz");
    std::fs::write(&x, "# x y z\n0 0 1\n0.1, 0, 1\n").unwrap();
    assert!(FileCloud::load(&x).is_ok());
    std::fs::write(&x, "0 0 1\n0.1 0\n").unwrap();
    let e = FileCloud::load(&x).unwrap_err().to_string();
    assert!(e.contains("line 2") && e.contains("c.xyz"), "{e}");
    assert!(FileCloud::load(&dir.path().join("missing.json")).is_err());
}
