//! Success detectors, exactly as the paper's appendix B.1 states them:
//! - cube picking: the cube is lifted at least 5 cm (its centre above its height at reset);
//! - keyboard pressing: every target key is depressed past 50% of its travel (each
//!   target key at some time of the episode: the keys are pressed in sequence);
//! - bottle pumping: the bottle is lifted at least 1 cm and the pump button is
//!   depressed at least 1 cm (both in the same state).
//!
//! An episode succeeds once its detector fires (the appendix's "task termination").

use super::env::ObjectState;
use super::task::{ObjectKind, Task};

/// Cube lifted: `z_m - z0_m >= lift_m` (world z of the cube centre, metres).
pub fn cube_lifted(z0_m: f64, z_m: f64, lift_m: f64) -> bool {
    z_m - z0_m >= lift_m
}

/// Key pressed: its slide joint (0 = up, -travel = bottom) is past `fraction` of the travel.
pub fn key_pressed(joint_m: f64, travel_m: f64, fraction: f64) -> bool {
    -joint_m >= fraction * travel_m
}

/// Bottle pumped: lifted by `lift_m` and pump (slide joint, 0 = up) depressed by `pump_m`, together.
pub fn bottle_pumped(z0_m: f64, z_m: f64, pump_joint_m: f64, lift_m: f64, pump_m: f64) -> bool {
    z_m - z0_m >= lift_m && -pump_joint_m >= pump_m
}

/// The detector of one episode.
#[derive(Debug, Clone)]
pub struct SuccessDetector {
    criterion: Criterion,
    /// Object root height at reset (world z, metres).
    z0_m: f64,
    /// Keyboard: which target keys have been pressed, and in which order (indices into the targets).
    pressed: Vec<bool>,
    press_order: Vec<usize>,
    succeeded: bool,
}

#[derive(Debug, Clone)]
enum Criterion {
    Cube { lift_m: f64 },
    Keys { targets: Vec<String>, travel_m: f64, fraction: f64 },
    Bottle { pump_joint: String, lift_m: f64, pump_m: f64 },
}

fn joint(state: &ObjectState, name: &str) -> f64 {
    state.joints_m.iter().find(|(n, _)| n == name).map(|(_, v)| *v).unwrap_or(0.0)
}

impl SuccessDetector {
    /// A detector for `task`, with the object's state at reset.
    pub fn new(task: &Task, initial: &ObjectState) -> Self {
        let criterion = match task.spec.object.kind() {
            ObjectKind::Cube(c) => Criterion::Cube { lift_m: c.success_lift_m },
            ObjectKind::Keyboard(k) => Criterion::Keys { targets: k.targets.clone(), travel_m: k.travel_m, fraction: k.success_fraction },
            ObjectKind::Bottle(b) => Criterion::Bottle { pump_joint: b.pump_joint.clone(), lift_m: b.success_lift_m, pump_m: b.success_pump_m },
        };
        let n = match &criterion {
            Criterion::Keys { targets, .. } => targets.len(),
            _ => 0,
        };
        Self { criterion, z0_m: initial.pos_m[2], pressed: vec![false; n], press_order: Vec::new(), succeeded: false }
    }

    /// Whether `state` alone meets the criterion (keyboard: every target key pressed now).
    pub fn state_meets(&self, state: &ObjectState) -> bool {
        match &self.criterion {
            Criterion::Cube { lift_m } => cube_lifted(self.z0_m, state.pos_m[2], *lift_m),
            Criterion::Keys { targets, travel_m, fraction } => targets.iter().all(|t| key_pressed(joint(state, t), *travel_m, *fraction)),
            Criterion::Bottle { pump_joint, lift_m, pump_m } => bottle_pumped(self.z0_m, state.pos_m[2], joint(state, pump_joint), *lift_m, *pump_m),
        }
    }

    /// Feeds one state; returns whether the episode has succeeded so far.
    pub fn update(&mut self, state: &ObjectState) -> bool {
        match &self.criterion {
            Criterion::Keys { targets, travel_m, fraction } => {
                for (i, t) in targets.iter().enumerate() {
                    if !self.pressed[i] && key_pressed(joint(state, t), *travel_m, *fraction) {
                        self.pressed[i] = true;
                        self.press_order.push(i);
                    }
                }
                if self.pressed.iter().all(|p| *p) {
                    self.succeeded = true;
                }
            }
            _ => {
                if self.state_meets(state) {
                    self.succeeded = true;
                }
            }
        }
        self.succeeded
    }

    pub fn succeeded(&self) -> bool {
        self.succeeded
    }
    /// Keyboard: the order in which the target keys were first pressed (indices into the targets).
    pub fn press_order(&self) -> &[usize] {
        &self.press_order
    }
}
