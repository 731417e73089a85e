//! Runs of the closed loop (`runtime::run::run_backend`): episodes, success
//! detection ending an episode, MCAP recording (deterministic, kept when a run
//! fails), the Wuji hand through the same entry point, and the intent-source
//! integration point.

use std::path::{Path, PathBuf};

use kite_core::embodiment::{ConfigLayout, Embodiment};
use kite_core::runtime::run::{intent_source_from_args, run_backend, IntentSpec, RunOptions};
use kite_core::runtime::wuji::{FixedCloud, MountCalibration, PoseSpec, WujiBackend, WujiConfig};
use kite_core::runtime::{Decoder, FixedIntent, RuntimeError, StopCause};
use kite_core::sim::{Backend, MujocoBackend, ObjectState, Observation, SimError, Task};

const Z_DIM: usize = 2;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn cube_task() -> Task {
    Task::load(root().join("tasks/cube_pick.yaml")).unwrap_or_else(|e| panic!("{e}"))
}

/// Decodes to the current configuration (holds still).
struct Still {
    dof: usize,
}

impl Decoder for Still {
    fn dof(&self) -> usize {
        self.dof
    }
    fn z_dim(&self) -> usize {
        Z_DIM
    }
    fn decode(&self, _z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        Ok(q.to_vec())
    }
}

/// A MuJoCo backend whose object reads as lifted 10 cm from step `lift_at` of
/// every episode, and whose `step` fails at step `fail_at` of episode `fail_in`.
struct Scripted {
    env: MujocoBackend,
    steps: usize,
    episode: usize,
    lift_at: usize,
    fail: Option<(usize, usize)>,
}

impl Backend for Scripted {
    fn layout(&self) -> &ConfigLayout {
        self.env.layout()
    }
    fn control_period_s(&self) -> f64 {
        self.env.control_period_s()
    }
    fn reset(&mut self, seed: u64) -> kite_core::sim::Result<()> {
        if self.steps > 0 || self.episode > 0 {
            self.episode += 1;
        }
        self.steps = 0;
        self.env.reset(seed)
    }
    fn q(&self) -> Vec<f64> {
        self.env.q()
    }
    fn command(&mut self, q: &[f64]) -> kite_core::sim::Result<()> {
        self.env.command(q)
    }
    fn step(&mut self) -> kite_core::sim::Result<()> {
        if self.fail == Some((self.episode, self.steps)) {
            return Err(SimError::new("injected failure"));
        }
        self.steps += 1;
        self.env.step()
    }
    fn observe(&mut self) -> kite_core::sim::Result<Observation> {
        self.env.observe()
    }
    fn object_state(&self) -> Option<ObjectState> {
        let mut s = self.env.object_state();
        if self.steps >= self.lift_at {
            s.pos_m[2] += 0.10;
        }
        Some(s)
    }
}

fn scripted(lift_at: usize, fail: Option<(usize, usize)>) -> Scripted {
    Scripted { env: MujocoBackend::new(&cube_task(), "robotiq_2f85").unwrap(), steps: 0, episode: 0, lift_at, fail }
}

fn opts(episodes: usize, max_steps: usize, record: Option<PathBuf>) -> RunOptions {
    RunOptions { episodes, seed: 4, max_steps, record, backend_name: "mujoco".into() }
}

fn zeros() -> FixedIntent {
    FixedIntent { z: vec![0.0; Z_DIM], steps: 1000 }
}

#[test]
fn runtime_run_detects_success_and_records_an_mcap() {
    let task = cube_task();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    let mut b = scripted(3, None);
    let dec = Still { dof: b.layout().dim() };
    let mut seen = Vec::new();
    let r = run_backend(&mut b, &mut zeros(), &dec, Some(&task), &opts(2, 20, Some(out.clone())), &mut |e| seen.push(e.episode)).unwrap();
    assert_eq!(seen, vec![0, 1]);
    assert_eq!(r.successes(), (2, 2));
    // The detector fires after step 2 (3 steps run): the episode ends there.
    assert!(r.episodes.iter().all(|e| e.steps == 3 && e.stopped == StopCause::Callback && e.success == Some(true)), "{:?}", r.episodes);
    assert_ne!(r.episodes[0].seed, r.episodes[1].seed);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
    let text = String::from_utf8_lossy(&bytes);
    for s in ["foxglove.PointCloud", "kite.RuntimeStep", "kite.ObjectState", "kite.RuntimeEpisode", "/runtime/step"] {
        assert!(text.contains(s), "{s} missing from the recording");
    }
    // Deterministic on MuJoCo: the same run writes the same bytes.
    let out2 = dir.path().join("run2.mcap");
    let mut b = scripted(3, None);
    run_backend(&mut b, &mut zeros(), &dec, Some(&task), &opts(2, 20, Some(out2.clone())), &mut |_| {}).unwrap();
    assert_eq!(bytes, std::fs::read(&out2).unwrap());

    // Without a lift, the episode runs to max steps and fails; without a task the outcome is unknown.
    let mut b = scripted(usize::MAX, None);
    let r = run_backend(&mut b, &mut zeros(), &dec, Some(&task), &opts(1, 6, None), &mut |_| {}).unwrap();
    assert_eq!((r.episodes[0].stopped, r.episodes[0].success), (StopCause::MaxSteps, Some(false)));
    let r = run_backend(&mut b, &mut zeros(), &dec, None, &opts(1, 6, None), &mut |_| {}).unwrap();
    assert_eq!(r.episodes[0].success, None);
}

#[test]
fn runtime_run_failure_names_the_episode_and_keeps_the_recording() {
    let task = cube_task();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fail.mcap");
    let mut b = scripted(usize::MAX, Some((1, 2)));
    let dec = Still { dof: b.layout().dim() };
    let e = run_backend(&mut b, &mut zeros(), &dec, Some(&task), &opts(3, 5, Some(out.clone())), &mut |_| {}).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("episode 1") && msg.contains("step 2") && msg.contains("injected failure"), "{msg}");
    match e {
        RuntimeError::Episode { episode: 1, source, .. } => assert!(matches!(*source, RuntimeError::Backend { .. })),
        other => panic!("{other:?}"),
    }
    let text = String::from_utf8_lossy(&std::fs::read(&out).unwrap()).into_owned();
    assert!(text.contains("kite.RuntimeEpisode"));
}

#[test]
fn runtime_run_drives_the_fake_wuji_hand() {
    let body = Embodiment::load(root().join("embodiments/wuji.yaml")).unwrap();
    let fake = kite_wuji::FakeHand::new(kite_wuji::FakeConfig::default());
    let cloud = Box::new(FixedCloud { points: vec![[0.0, 0.0, 0.05]; 3], name: "test".into() });
    let cfg = WujiConfig { control_period_s: 0.01, points: 4, ..WujiConfig::default() };
    let mount = MountCalibration::at(PoseSpec { xyz_m: [0.0, 0.0, 0.4], rpy_rad: [0.0; 3] });
    let mut hand = WujiBackend::start(fake.transport(), &body, mount, cloud, cfg).unwrap();
    let dec = Still { dof: hand.layout().dim() };
    let dir = tempfile::tempdir().unwrap();
    let mut o = opts(2, 10, Some(dir.path().join("wuji.mcap")));
    o.backend_name = "wuji".into();
    let task = cube_task();
    let r = run_backend(&mut hand, &mut zeros(), &dec, Some(&task), &o, &mut |_| {}).unwrap();
    assert_eq!(r.episodes.len(), 2);
    assert!(r.episodes.iter().all(|e| e.steps == 10 && e.success.is_none()), "hardware has no success detector: {:?}", r.episodes);
    assert_eq!(hand.stats().steps, 20);
    assert!(fake.received_targets_rad().len() >= 20);
}

#[test]
fn runtime_run_intent_sources_are_selected_and_missing_files_are_clear_errors() {
    let s = intent_source_from_args(&IntentSpec::DevZero, 7, 3).unwrap();
    assert_eq!(s.z_dim(), Some(7));
    let e = intent_source_from_args(&IntentSpec::Policy { policy: "no-such-ckpt".into(), latent: "no-such-latent".into() }, 7, 3)
        .err()
        .expect("missing policy")
        .to_string();
    assert!(e.contains("no-such-ckpt"), "{e}");
    let e = intent_source_from_args(&IntentSpec::Intents("no-such-labels.safetensors".into()), 7, 3).err().expect("missing labels").to_string();
    assert!(e.contains("no-such-labels.safetensors"), "{e}");
}
