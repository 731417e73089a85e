//! Scripted source policies (paper appendix B.1, "Source demonstrations"):
//! open-loop waypoint scripts computed from the episode's object placement,
//! played back through the [`Backend`] as configuration targets.
//!
//! - `robotiq_2f85` on `cube_pick`: approach above the cube with the closing
//!   direction normal to a cube face (the cube yaw modulo 90 degrees), descend,
//!   close, lift.
//! - `wuji` on `keyboard_press`: fingers pointing down, index finger straight and
//!   the others curled; the index fingertip (found by forward kinematics) hovers
//!   over each target key in turn, presses it and rises.
//!
//! Parameters come from the task YAML's `scripted.<body>` section.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::env::{rotation_rpy, EpisodeParams, MujocoBackend};
use super::error::{Result, SimError};
use super::task::{ObjectKind, Task};
use crate::embodiment::{rotation_to_6d, Embodiment, FLOATING_BASE_DOF};

/// A pose-and-joints keyframe of a script.
#[derive(Debug, Clone)]
pub struct Keyframe {
    /// Time from the start of the episode (seconds).
    pub t_s: f64,
    /// Base position (world, metres).
    pub base_pos_m: Vector3<f64>,
    /// Base orientation (world).
    pub base_rot: UnitQuaternion<f64>,
    /// Joint part of the configuration (layout order, after the base).
    pub joints: Vec<f64>,
}

/// A script: keyframes, interpolated with a smooth (cosine) time profile between
/// consecutive frames (linear in position and joints, slerp in rotation).
#[derive(Debug, Clone)]
pub struct Script {
    pub frames: Vec<Keyframe>,
}

impl Script {
    /// Duration (seconds).
    pub fn duration_s(&self) -> f64 {
        self.frames.last().map(|f| f.t_s).unwrap_or(0.0)
    }

    /// The configuration (floating-base layout) at time `t_s`.
    pub fn q_at(&self, t_s: f64) -> Vec<f64> {
        let f = &self.frames;
        let k = f.iter().rposition(|k| k.t_s <= t_s).unwrap_or(0);
        let (a, b) = if k + 1 < f.len() { (&f[k], &f[k + 1]) } else { (&f[k], &f[k]) };
        let span = b.t_s - a.t_s;
        let s = if span > 0.0 { ((t_s - a.t_s) / span).clamp(0.0, 1.0) } else { 1.0 };
        let s = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
        let pos = a.base_pos_m.lerp(&b.base_pos_m, s);
        let rot = a.base_rot.slerp(&b.base_rot, s);
        let mut q = Vec::with_capacity(FLOATING_BASE_DOF + a.joints.len());
        q.extend_from_slice(pos.as_slice());
        q.extend_from_slice(&rotation_to_6d(rot.to_rotation_matrix().matrix()));
        q.extend(a.joints.iter().zip(&b.joints).map(|(x, y)| x + (y - x) * s));
        q
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotiqCubeParams {
    /// Fingertip clearance above the table at the grasp height (metres).
    pub tip_clearance_m: f64,
    /// Distance from the coupling face to the fingertips along the approach axis (metres).
    pub tip_reach_m: f64,
    /// Height of the pre-grasp pose above the grasp pose (metres).
    pub pregrasp_height_m: f64,
    /// Lift above the grasp pose (metres).
    pub lift_height_m: f64,
    /// finger_joint when open and when closing (radians).
    pub open_rad: f64,
    pub close_rad: f64,
    /// Durations (s) of approach, descend, close, hold, lift, hold.
    pub phases_s: [f64; 6],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WujiKeyboardParams {
    /// Finger posture: joint name -> value (radians); unlisted joints stay at their initial value.
    pub posture: std::collections::BTreeMap<String, f64>,
    /// The link whose origin presses the keys (the index fingertip).
    pub press_link: String,
    /// Hover height of the press link above a key top (metres).
    pub hover_m: f64,
    /// Depth of the press link below the key top at the bottom of a press (metres).
    pub press_depth_m: f64,
    /// Key top height above the keyboard body origin (metres).
    pub key_top_m: f64,
    /// Durations (s): approach the first key, move between keys, press down, hold, release.
    pub approach_s: f64,
    pub move_s: f64,
    pub press_s: f64,
    pub hold_s: f64,
    pub release_s: f64,
}

fn params<T: for<'de> Deserialize<'de>>(task: &Task, source: &str) -> Result<T> {
    let v = task
        .spec
        .scripted
        .get(source)
        .ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted`: no scripted policy parameters for source `{source}`")))?;
    serde_yaml::from_value(v.clone()).map_err(|e| SimError::in_file(&task.path, format!("field `scripted.{source}`: {e}")))
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandBottleParams {
    /// Hand orientation (roll, pitch, yaw; radians): palm facing the bottle, fingers horizontal.
    pub grasp_rpy_rad: [f64; 3],
    /// The palm point (hand frame, metres) put against the bottle.
    pub palm_point_hand_m: [f64; 3],
    /// Height of that palm point above the bottle root origin (metres).
    pub palm_height_m: f64,
    /// Bottle body radius (metres) and the approach distance of the palm from it.
    pub bottle_radius_m: f64,
    pub approach_gap_m: f64,
    /// Fingertip links that wrap the bottle (each moved by the joints of its own
    /// chain), and the angle (radians, about the bottle axis from the palm side,
    /// positive towards the fingers' direction) their tips reach, `squeeze_m`
    /// inside the surface.
    pub finger_tips: Vec<String>,
    pub wrap_angle_rad: f64,
    pub squeeze_m: f64,
    /// The thumb's tip link (moved by the joints of its chain); it hovers over the
    /// pump head and presses it.
    pub thumb_tip: String,
    /// Pump head top above the bottle root origin (metres); hover and press depth of the thumb tip.
    pub pump_top_m: f64,
    pub thumb_hover_m: f64,
    pub thumb_press_m: f64,
    /// Lift (metres).
    pub lift_m: f64,
    /// Open-hand posture (joint name -> radians).
    pub open_posture: std::collections::BTreeMap<String, f64>,
    /// Height above the approach point where the hand turns into the grasp orientation (metres).
    pub approach_height_m: f64,
    /// Durations (s): turn above, descend, contact, wrap, lift, thumb over the pump, press, hold.
    pub phases_s: [f64; 8],
}

/// Which scripted sources exist: (task, source body).
/// (`human` is the kinematic MANO source of [`super::kinematic`].)
pub const SCRIPTED_SOURCES: &[(&str, &str)] = &[
    ("cube_pick", "robotiq_2f85"),
    ("keyboard_press", "wuji"),
    ("keyboard_press", "human"),
    ("bottle_pump", "wuji"),
    ("bottle_pump", "allegro"),
    ("bottle_pump", "human"),
];

/// The script of `source` for the episode `ep` of `task`, starting at configuration `q0`.
pub fn script_for(task: &Task, body: &Embodiment, ep: &EpisodeParams, q0: &[f64]) -> Result<Script> {
    let source = body.model.name.as_str();
    match (task.spec.object.kind(), source) {
        (ObjectKind::Cube(_), "robotiq_2f85") => robotiq_cube(task, body, ep, q0, &params(task, source)?),
        (ObjectKind::Keyboard(k), "wuji") => wuji_keyboard(task, body, ep, q0, &params(task, source)?, &k.targets),
        (ObjectKind::Bottle(_), "wuji" | "allegro") => hand_bottle(task, body, ep, q0, &params(task, source)?),
        _ => {
            let known: Vec<String> = SCRIPTED_SOURCES.iter().map(|(t, s)| format!("{s} on {t}")).collect();
            Err(SimError::in_file(
                &task.path,
                format!("no scripted policy for source `{source}` on task `{}`; scripted sources: {}", task.name(), known.join(", ")),
            ))
        }
    }
}

fn base_of(q0: &[f64]) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let r = Rotation3::from_matrix_unchecked(crate::embodiment::rotation_from_6d(&q0[3..FLOATING_BASE_DOF]));
    (Vector3::new(q0[0], q0[1], q0[2]), UnitQuaternion::from_rotation_matrix(&r))
}

fn robotiq_cube(task: &Task, body: &Embodiment, ep: &EpisodeParams, q0: &[f64], p: &RobotiqCubeParams) -> Result<Script> {
    let layout = &body.model.layout;
    let slot = layout.slot_index("finger_joint").ok_or_else(|| SimError::in_file(&body.path, "the Robotiq script needs joint `finger_joint`"))?;
    let j0 = layout.joint_offset();
    let joints = |v: f64| {
        let mut j = q0[j0..].to_vec();
        j[slot - j0] = v;
        j
    };
    let (p0, r0) = base_of(q0);
    let yaw = ep.cube_yaw_rad.unwrap_or(0.0);
    // the closing axis must be normal to a cube face: yaw modulo 90 degrees, in [-45, 45] degrees
    let quarter = std::f64::consts::FRAC_PI_2;
    let psi = yaw - quarter * (yaw / quarter).round();
    let rot = UnitQuaternion::from_matrix(&(rotation_rpy([0.0, 0.0, psi]) * rotation_rpy([std::f64::consts::PI, 0.0, 0.0])));
    let c = ep.object_pos_m;
    let grasp_z = p.tip_clearance_m + p.tip_reach_m;
    let above = Vector3::new(c[0], c[1], grasp_z + p.pregrasp_height_m);
    let grasp = Vector3::new(c[0], c[1], grasp_z);
    let lifted = Vector3::new(c[0], c[1], grasp_z + p.lift_height_m);
    let mut t = 0.0;
    let mut frames = vec![Keyframe { t_s: 0.0, base_pos_m: p0, base_rot: r0, joints: joints(p.open_rad) }];
    let mut push = |dt: f64, pos: Vector3<f64>, j: f64| {
        t += dt;
        frames.push(Keyframe { t_s: t, base_pos_m: pos, base_rot: rot, joints: joints(j) });
    };
    let ph = p.phases_s;
    push(ph[0], above, p.open_rad);
    push(ph[1], grasp, p.open_rad);
    push(ph[2], grasp, p.close_rad);
    push(ph[3], grasp, p.close_rad);
    push(ph[4], lifted, p.close_rad);
    push(ph[5], lifted, p.close_rad);
    check_duration(task, &frames)?;
    Ok(Script { frames })
}

fn wuji_keyboard(task: &Task, body: &Embodiment, ep: &EpisodeParams, q0: &[f64], p: &WujiKeyboardParams, targets: &[String]) -> Result<Script> {
    let m = &body.model;
    let j0 = m.layout.joint_offset();
    let mut posture = q0.to_vec();
    for (name, v) in &p.posture {
        let s = m
            .layout
            .slot_index(name)
            .filter(|&s| s >= j0)
            .ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted.wuji.posture`: `{name}` is not a joint of `{}`", m.name)))?;
        posture[s] = *v;
    }
    let link = m
        .link_index(&p.press_link)
        .ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted.wuji.press_link`: `{}` is not a link of `{}`", p.press_link, m.name)))?;
    // the press link's offset in the base frame, at the posture (base at identity)
    let mut qb = posture.clone();
    qb[..FLOATING_BASE_DOF].copy_from_slice(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let poses = m.fk_plan::<f64>().poses(&qb);
    let tip_b = poses[link].translation.vector;
    let (p0, r0) = base_of(q0);
    let rot = r0;
    let key_xy = key_positions(task, ep, targets)?;
    let joints = posture[j0..].to_vec();
    let mut frames = vec![Keyframe { t_s: 0.0, base_pos_m: p0, base_rot: r0, joints: q0[j0..].to_vec() }];
    let mut t = 0.0;
    let base_for = |x: f64, y: f64, z: f64| Vector3::new(x, y, z) - rot * tip_b;
    let top = ep.object_pos_m[2] + p.key_top_m;
    for (i, (x, y)) in key_xy.iter().enumerate() {
        let hover = base_for(*x, *y, top + p.hover_m);
        let press = base_for(*x, *y, top - p.press_depth_m);
        t += if i == 0 { p.approach_s } else { p.move_s };
        frames.push(Keyframe { t_s: t, base_pos_m: hover, base_rot: rot, joints: joints.clone() });
        t += p.press_s;
        frames.push(Keyframe { t_s: t, base_pos_m: press, base_rot: rot, joints: joints.clone() });
        t += p.hold_s;
        frames.push(Keyframe { t_s: t, base_pos_m: press, base_rot: rot, joints: joints.clone() });
        t += p.release_s;
        frames.push(Keyframe { t_s: t, base_pos_m: hover, base_rot: rot, joints: joints.clone() });
    }
    check_duration(task, &frames)?;
    Ok(Script { frames })
}

/// World x, y of the target keys in this episode (the keyboard at the episode's position).
fn key_positions(task: &Task, ep: &EpisodeParams, targets: &[String]) -> Result<Vec<(f64, f64)>> {
    // key bodies are named after their joints in the scene; read their offsets from the scene text
    let doc = roxmltree::Document::parse(&task.scene_xml).map_err(|e| SimError::in_file(&task.scene_path, format!("not valid XML: {e}")))?;
    let mut out = Vec::new();
    for t in targets {
        let node = doc
            .descendants()
            .find(|n| n.has_tag_name("body") && n.attribute("name") == Some(t.as_str()))
            .ok_or_else(|| SimError::in_file(&task.scene_path, format!("no key body named `{t}` (object.keyboard.targets)")))?;
        let pos: Vec<f64> = node.attribute("pos").unwrap_or("0 0 0").split_whitespace().filter_map(|v| v.parse().ok()).collect();
        if pos.len() != 3 {
            return Err(SimError::in_file(&task.scene_path, format!("body `{t}`: `pos` must have three numbers")));
        }
        out.push((ep.object_pos_m[0] + pos[0], ep.object_pos_m[1] + pos[1]));
    }
    Ok(out)
}

fn check_duration(task: &Task, frames: &[Keyframe]) -> Result<()> {
    let total = frames.last().map(|f| f.t_s).unwrap_or(0.0);
    let limit = task.spec.max_steps as f64 * task.spec.control_period_s;
    if total > limit + 1e-9 {
        return Err(SimError::in_file(&task.path, format!("the scripted policy takes {total:.2} s, more than max_steps x control_period_s = {limit:.2} s")));
    }
    Ok(())
}

/// Rolls out the script on `backend` from its current reset state; calls `on_step`
/// after every decision step with (step index, commanded q). Returns the number of steps.
pub fn run_script(backend: &mut MujocoBackend, script: &Script, mut on_step: impl FnMut(&mut MujocoBackend, usize, &[f64]) -> Result<bool>) -> Result<usize> {
    use super::backend::Backend;
    let dt = backend.control_period_s();
    let n = (script.duration_s() / dt).ceil() as usize;
    for k in 0..n {
        let q = script.q_at((k + 1) as f64 * dt);
        backend.command(&q)?;
        backend.step()?;
        if !on_step(backend, k, &q)? {
            return Ok(k + 1);
        }
    }
    Ok(n)
}

/// Joint values that bring `link` as close as possible to `target` (world, metres),
/// changing only `slots` (coordinate descent with a halving step, within the limits;
/// deterministic). Returns the configuration and the remaining distance (metres).
pub fn reach(model: &crate::embodiment::KinematicModel, q: &[f64], slots: &[usize], link: usize, target: &Vector3<f64>) -> (Vec<f64>, f64) {
    /// Initial and final coordinate step (radians).
    const STEP0: f64 = 0.3;
    const STEP_MIN: f64 = 1e-3;
    let plan = model.fk_plan::<f64>();
    let dist = |q: &[f64]| (plan.poses(q)[link].translation.vector - target).norm();
    let mut q = q.to_vec();
    let mut best = dist(&q);
    let mut step = STEP0;
    while step > STEP_MIN {
        let mut improved = false;
        for &s in slots {
            let slot = &model.layout.slots[s];
            for dir in [1.0, -1.0] {
                let old = q[s];
                q[s] = (old + dir * step).clamp(slot.lower, slot.upper);
                let d = dist(&q);
                if d < best - 1e-9 {
                    best = d;
                    improved = true;
                } else {
                    q[s] = old;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    (q, best)
}

/// A dexterous hand's bottle script (Wuji, Allegro: palm normal +x, fingers +z,
/// thumb side +y in the hand frame): palm against the bottle, fingertips wrap
/// it, lift, then the thumb presses the pump.
fn hand_bottle(task: &Task, body: &Embodiment, ep: &EpisodeParams, q0: &[f64], p: &HandBottleParams) -> Result<Script> {
    let m = &body.model;
    let source = m.name.as_str();
    let j0 = m.layout.joint_offset();
    let rot = UnitQuaternion::from_matrix(&rotation_rpy(p.grasp_rpy_rad));
    let c = Vector3::from(ep.object_pos_m);
    let palm = rot * Vector3::from(p.palm_point_hand_m);
    let normal = rot * Vector3::x(); // palm normal, towards the bottle
    let normal = Vector3::new(normal.x, normal.y, 0.0).normalize();
    let base_at = |gap: f64, lift: f64| Vector3::new(c.x, c.y, c.z + p.palm_height_m + lift) - normal * (p.bottle_radius_m + gap) - palm;
    let far = base_at(p.approach_gap_m, 0.0);
    let touch = base_at(0.0, 0.0);
    let lifted = base_at(0.0, p.lift_m);
    let mut open = q0.to_vec();
    for (name, v) in &p.open_posture {
        let s = m
            .layout
            .slot_index(name)
            .filter(|&s| s >= j0)
            .ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted.{source}.open_posture`: `{name}` is not a joint of `{}`", m.name)))?;
        open[s] = *v;
    }
    // the joint slots on a link's chain: those of its finger
    let chain_slots = |link: usize| -> Vec<usize> { (j0..m.layout.dim()).filter(|&s| m.slot_affects[s][link]).collect() };
    let link_of = |name: &str| {
        m.link_index(name).ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted.{source}`: `{name}` is not a link of `{}`", m.name)))
    };
    // wrap: each fingertip to the point at `wrap_angle_rad` around the axis, at its own height
    let mut wrap = open.clone();
    wrap[..3].copy_from_slice(touch.as_slice());
    wrap[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(rot.to_rotation_matrix().matrix()));
    let plan = m.fk_plan::<f64>();
    let along = rot * Vector3::z(); // the fingers' direction
    let along = Vector3::new(along.x, along.y, 0.0).normalize();
    let r_in = p.bottle_radius_m - p.squeeze_m;
    for tip in &p.finger_tips {
        let l = link_of(tip)?;
        let z = plan.poses(&wrap)[l].translation.vector.z;
        // from the palm side (-normal), turning by the wrap angle towards `along`
        let a = p.wrap_angle_rad;
        let dir = -normal * a.cos() + along * a.sin();
        let target = Vector3::new(c.x, c.y, z) + dir * r_in;
        wrap = reach(m, &wrap, &chain_slots(l), l, &target).0;
    }
    // the thumb over the pump head (after the lift), then pressing it
    let thumb = link_of(&p.thumb_tip)?;
    let thumb_slots = chain_slots(thumb);
    let top = c.z + p.pump_top_m + p.lift_m;
    let mut at_lift = wrap.clone();
    at_lift[..3].copy_from_slice(lifted.as_slice());
    let (hover, _) = reach(m, &at_lift, &thumb_slots, thumb, &Vector3::new(c.x, c.y, top + p.thumb_hover_m));
    let (press, _) = reach(m, &hover, &thumb_slots, thumb, &Vector3::new(c.x, c.y, top - p.thumb_press_m));
    let (p0, r0) = base_of(q0);
    let mut frames = vec![Keyframe { t_s: 0.0, base_pos_m: p0, base_rot: r0, joints: q0[j0..].to_vec() }];
    let mut t = 0.0;
    let mut push = |dt: f64, pos: Vector3<f64>, j: &[f64]| {
        t += dt;
        frames.push(Keyframe { t_s: t, base_pos_m: pos, base_rot: rot, joints: j[j0..].to_vec() });
    };
    let ph = p.phases_s;
    // turn into the grasp orientation high above the approach point, then come down beside the bottle
    push(ph[0], far + Vector3::new(0.0, 0.0, p.approach_height_m), &open);
    push(ph[1], far, &open);
    push(ph[2], touch, &open);
    push(ph[3], touch, &wrap);
    push(ph[4], lifted, &wrap);
    push(ph[5], lifted, &hover);
    push(ph[6], lifted, &press);
    push(ph[7], lifted, &press);
    check_duration(task, &frames)?;
    Ok(Script { frames })
}
