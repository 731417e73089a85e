//! The runtime's closed loop on MuJoCo: a fixed decoder drives the body to its
//! target; the loop stops on source exhaustion, max steps and the callback;
//! mismatched dimensions are refused up front; a non-finite decoder output or
//! intent is never commanded (the last command is held).

use std::cell::Cell;
use std::path::{Path, PathBuf};

use kite_core::embodiment::ConfigLayout;
use kite_core::runtime::{run_episode, Decoder, FixedIntent, HoldCause, IntentSource, RuntimeError, StopCause, MAX_CONSECUTIVE_HOLDS};
use kite_core::sim::{Backend, MujocoBackend, Observation, Task};

const Z_DIM: usize = 4;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn gripper() -> MujocoBackend {
    let task = Task::load(root().join("tasks/cube_pick.yaml")).unwrap_or_else(|e| panic!("{e}"));
    MujocoBackend::new(&task, "robotiq_2f85").unwrap_or_else(|e| panic!("{e}"))
}

/// Slot of the gripper's one independent joint.
fn finger_slot(env: &MujocoBackend) -> usize {
    env.body.model.layout.slot_index("finger_joint").expect("robotiq has finger_joint")
}

/// A reachable target: the initial pose 3 cm higher, the gripper half closed.
fn target(env: &MujocoBackend) -> Vec<f64> {
    let mut q = env.initial_q().to_vec();
    q[2] += 0.03;
    q[finger_slot(env)] = 0.4;
    q
}

/// Returns `q` whatever the intent; NaN in slot 0 on the steps listed in `nan_on`
/// (counting decode calls).
struct FixedDecoder {
    q: Vec<f64>,
    z_dim: usize,
    nan_on: Vec<usize>,
    calls: Cell<usize>,
}

impl FixedDecoder {
    fn new(q: Vec<f64>) -> Self {
        Self { q, z_dim: Z_DIM, nan_on: Vec::new(), calls: Cell::new(0) }
    }
}

impl Decoder for FixedDecoder {
    fn dof(&self) -> usize {
        self.q.len()
    }
    fn z_dim(&self) -> usize {
        self.z_dim
    }
    fn decode(&self, z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        assert_eq!(z.len(), self.z_dim);
        assert_eq!(q.len(), self.q.len());
        let k = self.calls.get();
        self.calls.set(k + 1);
        let mut out = self.q.clone();
        if self.nan_on.contains(&k) {
            out[0] = f64::NAN;
        }
        Ok(out)
    }
}

/// Wraps a backend and records every command it receives.
struct Recording<B: Backend> {
    inner: B,
    commands: Vec<Vec<f64>>,
}

impl<B: Backend> Backend for Recording<B> {
    fn layout(&self) -> &ConfigLayout {
        self.inner.layout()
    }
    fn control_period_s(&self) -> f64 {
        self.inner.control_period_s()
    }
    fn reset(&mut self, seed: u64) -> kite_core::sim::Result<()> {
        self.inner.reset(seed)
    }
    fn q(&self) -> Vec<f64> {
        self.inner.q()
    }
    fn command(&mut self, q: &[f64]) -> kite_core::sim::Result<()> {
        self.commands.push(q.to_vec());
        self.inner.command(q)
    }
    fn step(&mut self) -> kite_core::sim::Result<()> {
        self.inner.step()
    }
    fn observe(&mut self) -> kite_core::sim::Result<Observation> {
        self.inner.observe()
    }
}

fn zeros(steps: usize) -> FixedIntent {
    FixedIntent { z: vec![0.0; Z_DIM], steps }
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn runtime_loop_drives_the_body_to_the_decoded_target() {
    let mut env = gripper();
    let goal = target(&env);
    let dec = FixedDecoder::new(goal.clone());
    let q0 = env.initial_q().to_vec();
    assert!(max_err(&q0, &goal) > 0.3, "the target must differ from the start");
    let out = run_episode(&mut env, &mut zeros(40), &dec, 7, 100, &mut |_, _| Ok(true)).unwrap();
    assert_eq!(out.stopped, StopCause::SourceExhausted);
    assert_eq!(out.steps, 40);
    assert_eq!(out.holds, 0);
    assert_eq!(out.records.len(), 40);
    // Records: measured q before the command, time increasing by the control period.
    assert!(max_err(&out.records[0].q, &q0) < 1e-9);
    assert!(out.records.iter().all(|r| r.q_command == goal && r.held.is_none()));
    let dt = env.control_period_s();
    assert!((out.records[1].time_s - out.records[0].time_s - dt).abs() < 1e-9);
    // 2 s of simulated time: the base (mocap-tracked) and the finger are at the target.
    let q = env.q();
    let s = finger_slot(&env);
    assert!((q[s] - goal[s]).abs() < 0.02, "finger {} vs {}", q[s], goal[s]);
    assert!(max_err(&q[..3], &goal[..3]) < 0.005, "base {:?} vs {:?}", &q[..3], &goal[..3]);
    assert!(max_err(&q[3..9], &goal[3..9]) < 0.01, "rotation {:?} vs {:?}", &q[3..9], &goal[3..9]);
}

#[test]
fn runtime_loop_stops_at_max_steps_and_on_the_callback() {
    let mut env = gripper();
    let dec = FixedDecoder::new(target(&env));
    let out = run_episode(&mut env, &mut zeros(1000), &dec, 0, 5, &mut |_, _| Ok(true)).unwrap();
    assert_eq!((out.stopped, out.steps, out.records.len()), (StopCause::MaxSteps, 5, 5));

    // The callback sees the advanced backend and stops the episode when it returns false.
    let mut seen = Vec::new();
    let out = run_episode(&mut env, &mut zeros(1000), &dec, 0, 100, &mut |b, r| {
        seen.push((r.step, b.q()));
        Ok(r.step < 2)
    })
    .unwrap();
    assert_eq!((out.stopped, out.steps), (StopCause::Callback, 3));
    assert_eq!(seen.len(), 3);
    assert_ne!(seen[0].1, out.records[0].q, "on_step runs after the step");

    // A callback error ends the episode with that error.
    let e = run_episode(&mut env, &mut zeros(1000), &dec, 0, 100, &mut |_, _| Err(RuntimeError::Callback("recorder full".into()))).unwrap_err();
    assert!(e.to_string().contains("recorder full"), "{e}");

    // An empty source ends the episode before any command.
    let mut rec = Recording { inner: gripper(), commands: Vec::new() };
    let out = run_episode(&mut rec, &mut zeros(0), &dec, 0, 100, &mut |_, _| Ok(true)).unwrap();
    assert_eq!((out.stopped, out.steps), (StopCause::SourceExhausted, 0));
    assert!(rec.commands.is_empty());
}

#[test]
fn runtime_loop_refuses_mismatched_dimensions() {
    let mut env = gripper();
    let dim = env.layout().dim();
    // Decoder for another body (one slot more).
    let mut wrong = target(&env);
    wrong.push(0.0);
    let e = run_episode(&mut env, &mut zeros(3), &FixedDecoder::new(wrong), 0, 10, &mut |_, _| Ok(true)).unwrap_err();
    assert!(matches!(e, RuntimeError::Dimension(_)), "{e}");
    assert!(e.to_string().contains(&format!("{}", dim + 1)) && e.to_string().contains(&format!("{dim}")), "{e}");
    // Source whose dim(Z) differs from the decoder's.
    let dec = FixedDecoder::new(target(&env));
    let mut src = FixedIntent { z: vec![0.0; Z_DIM + 1], steps: 3 };
    let e = run_episode(&mut env, &mut src, &dec, 0, 10, &mut |_, _| Ok(true)).unwrap_err();
    assert!(matches!(e, RuntimeError::Dimension(_)) && e.to_string().contains("latent space"), "{e}");
    // A source that does not announce its dim(Z) is caught at the first intent.
    struct Anonymous;
    impl IntentSource for Anonymous {
        fn reset(&mut self, _: u64) -> Result<(), RuntimeError> {
            Ok(())
        }
        fn next(&mut self, _: &Observation, _: usize) -> Result<Option<Vec<f32>>, RuntimeError> {
            Ok(Some(vec![0.0; 2]))
        }
    }
    let e = run_episode(&mut env, &mut Anonymous, &dec, 0, 10, &mut |_, _| Ok(true)).unwrap_err();
    assert!(matches!(e, RuntimeError::Dimension(_)) && e.to_string().contains("step 0"), "{e}");
}

#[test]
fn runtime_loop_holds_the_last_command_on_non_finite_output() {
    let mut rec = Recording { inner: gripper(), commands: Vec::new() };
    let q0 = rec.inner.initial_q().to_vec();
    let goal = target(&rec.inner);
    let mut dec = FixedDecoder::new(goal.clone());
    // NaN on the first decode (hold the reset configuration) and on decodes 3 and 4.
    dec.nan_on = vec![0, 3, 4];
    let out = run_episode(&mut rec, &mut zeros(8), &dec, 1, 100, &mut |_, _| Ok(true)).unwrap();
    assert_eq!(out.steps, 8);
    assert_eq!(out.holds, 3);
    assert!(rec.commands.iter().flatten().all(|v| v.is_finite()), "a non-finite value reached the backend");
    assert_eq!(rec.commands.len(), 8);
    assert!(max_err(&rec.commands[0], &q0) < 1e-9, "step 0 holds the measured configuration after reset");
    assert_eq!(rec.commands[1], goal);
    assert_eq!(rec.commands[3], goal, "later holds re-send the last good command");
    assert_eq!(out.records[3].held, Some(HoldCause::NonFiniteCommand { slot: 0 }));
    assert_eq!(out.records[2].held, None);

    // A non-finite intent is not decoded and not commanded either.
    struct NanIntent;
    impl IntentSource for NanIntent {
        fn reset(&mut self, _: u64) -> Result<(), RuntimeError> {
            Ok(())
        }
        fn next(&mut self, _: &Observation, step: usize) -> Result<Option<Vec<f32>>, RuntimeError> {
            Ok((step < 3).then(|| vec![if step == 1 { f32::INFINITY } else { 0.0 }; Z_DIM]))
        }
    }
    let dec = FixedDecoder::new(goal.clone());
    let out = run_episode(&mut rec, &mut NanIntent, &dec, 1, 100, &mut |_, _| Ok(true)).unwrap();
    assert_eq!(out.holds, 1);
    assert_eq!(out.records[1].held, Some(HoldCause::NonFiniteIntent { index: 0 }));
    assert_eq!(dec.calls.get(), 2, "the non-finite intent was not decoded");

    // A decoder that never produces a finite command stalls the episode with an error.
    let mut dec = FixedDecoder::new(goal);
    dec.nan_on = (0..1000).collect();
    rec.commands.clear();
    let e = run_episode(&mut rec, &mut zeros(100), &dec, 1, 100, &mut |_, _| Ok(true)).unwrap_err();
    assert!(matches!(e, RuntimeError::Stalled { holds, .. } if holds == MAX_CONSECUTIVE_HOLDS), "{e}");
    assert_eq!(rec.commands.len(), MAX_CONSECUTIVE_HOLDS - 1);
    assert!(rec.commands.iter().all(|c| max_err(c, &q0) < 1e-9));
}
