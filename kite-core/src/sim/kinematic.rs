//! The human-hand (MANO) source, rolled out kinematically without physics
//! (paper appendix C.3): one authored demonstration relative to the object,
//! augmented per episode by the object's random position and by interpolating
//! the hand from the task's fixed initial pose to the demonstration. The hand is
//! not simulated; the object's state follows from the hand surface: a key is
//! depressed as far as the MANO skin reaches below its top within its footprint
//! (clamped to the travel), and the pump head likewise; on `bottle_pump` the
//! bottle follows the hand rigidly once the pump is pressed (the grasp itself is
//! not modelled: there is no physics). The perception is rendered in the task scene (object
//! only; the hand is not in the scene, so it does not occlude the object).
//!
//! Task YAML: `scripted.human` ([`HumanKeyboardParams`]) and `bodies.human`
//! (the initial pose).

use std::collections::BTreeMap;
use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use super::camera::{CameraRig, NoiseSpec};
use super::env::{self, apply_episode, compile, initial_configuration, parse_spec, resolve_object, rotation_rpy, EpisodeParams, ObjectIds, ObjectState};
use super::error::{Result, SimError};
use super::scripted::{Keyframe, Script};
use super::task::{ObjectKind, Task};
use crate::embodiment::model::{Pose64, Shape};
use crate::embodiment::{BodyKind, Embodiment, FLOATING_BASE_DOF};
use crate::geometry::surface::QueryShape;

/// The task scene without a body: object randomization, object state, point clouds.
pub struct ObjectScene {
    pub task: Task,
    spec: MjSpec,
    data: MjData<Arc<MjModel>>,
    obj: ObjectIds,
    rig: CameraRig,
    episode: EpisodeParams,
    noise: Option<(NoiseSpec, ChaCha8Rng)>,
}

impl ObjectScene {
    pub fn new(task: &Task) -> Result<Self> {
        let mut spec = parse_spec(&task.scene_xml, &task.scene_path, "the scene")?;
        let model = Arc::new(compile(&mut spec, task)?);
        let obj = resolve_object(task, &model)?;
        let rig = CameraRig::from_task(task);
        rig.check(&model, task)?;
        let data = MjData::new(model);
        let episode = env::sample_episode(task, 0);
        let mut me = Self { task: task.clone(), spec, data, obj, rig, episode, noise: None };
        me.reset(0)?;
        Ok(me)
    }

    /// Randomizes the object from `seed` and puts it at rest.
    pub fn reset(&mut self, seed: u64) -> Result<()> {
        let mut ep = env::sample_episode(&self.task, seed);
        apply_episode(&mut self.spec, &self.task, &mut ep)?;
        self.data = MjData::new(Arc::new(compile(&mut self.spec, &self.task)?));
        self.data.forward();
        self.episode = ep;
        Ok(())
    }

    pub fn set_noise(&mut self, noise: Option<NoiseSpec>, seed: u64) {
        use rand::SeedableRng;
        self.noise = noise.map(|n| (n, ChaCha8Rng::seed_from_u64(seed)));
    }
    pub fn episode(&self) -> &EpisodeParams {
        &self.episode
    }
    pub fn object_state(&self) -> ObjectState {
        self.obj.state(&self.data)
    }
    pub fn set_object_state(&mut self, state: &ObjectState) -> Result<()> {
        self.obj.set_state(&mut self.data, state, &self.task)
    }
    /// The object-only point cloud and the raw hits per camera.
    pub fn point_cloud(&mut self) -> Result<(Vec<[f64; 3]>, Vec<usize>)> {
        env::object_cloud(&self.rig, &mut self.data, &self.obj, &self.task, &mut self.noise)
    }

    /// The object's solid geometry at `state`: every geom of the object body and
    /// its descendants as (world-from-geom pose, shape). Boxes, cylinders,
    /// capsules and spheres; any other geom type is refused with its name.
    pub fn object_geometry(&mut self, state: &ObjectState) -> Result<Vec<(Pose64, QueryShape)>> {
        self.set_object_state(state)?;
        let m = self.data.model();
        let mut out = Vec::new();
        for (g, (&b, ty)) in m.geom_bodyid().iter().zip(m.geom_type()).enumerate() {
            if !self.obj.bodies[b as usize] {
                continue;
            }
            let s = m.geom_size()[g];
            let shape = match ty {
                MjtGeomBase::mjGEOM_BOX => Shape::Box { size: Vector3::new(2.0 * s[0], 2.0 * s[1], 2.0 * s[2]) },
                MjtGeomBase::mjGEOM_CYLINDER => Shape::Cylinder { radius: s[0], length: 2.0 * s[1] },
                MjtGeomBase::mjGEOM_CAPSULE => Shape::Capsule { radius: s[0], length: 2.0 * s[1] },
                MjtGeomBase::mjGEOM_SPHERE => Shape::Sphere { radius: s[0] },
                other => {
                    let name = m.id_to_name(MjtObjBase::mjOBJ_GEOM, g).unwrap_or("(unnamed)").to_string();
                    return Err(SimError::in_file(
                        &self.task.scene_path,
                        format!("object geom `{name}` has type {other:?}; contact extraction from the object's geometry handles box, cylinder, capsule and sphere geoms (use the camera clouds instead)"),
                    ));
                }
            };
            // geom_xmat is row-major: world = R * local.
            let r = self.data.geom_xmat()[g];
            let rot = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_row_slice(&r));
            let pose = Pose64::from_parts(nalgebra::Translation3::from(Vector3::from(self.data.geom_xpos()[g])), rot);
            out.push((pose, QueryShape::new(&shape)));
        }
        Ok(out)
    }

    /// World-frame centre (metres) and half sizes of the box geom named `name` (keys).
    fn box_geom(&self, name: &str) -> Result<([f64; 3], [f64; 3])> {
        let m = self.data.model();
        let g = m
            .name_to_id(MjtObjBase::mjOBJ_GEOM, name)
            .ok_or_else(|| SimError::in_file(&self.task.scene_path, format!("no geom named `{name}` (a key of object.keyboard.keys)")))?;
        let s = m.geom_size()[g];
        Ok((self.data.geom_xpos()[g], s))
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanKeyboardParams {
    /// Hand orientation while pressing, roll/pitch/yaw (radians).
    pub press_rpy_rad: [f64; 3],
    /// Finger pose: configuration slot name (`index1_z`, ...) -> axis-angle component (radians).
    pub posture: BTreeMap<String, f64>,
    /// The MANO joint whose skin presses (its lowest vertex, among those it moves most).
    pub press_joint: String,
    /// Hover height of the lowest skin point above a key top (metres).
    pub hover_m: f64,
    /// Depth of the lowest skin point below the key top at the bottom of a press (metres).
    pub press_depth_m: f64,
    /// Durations (s): approach the first key, move between keys, press, hold, release.
    pub approach_s: f64,
    pub move_s: f64,
    pub press_s: f64,
    pub hold_s: f64,
    pub release_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanBottleParams {
    /// Hand orientation while pumping, roll/pitch/yaw (radians).
    pub press_rpy_rad: [f64; 3],
    /// Finger pose: configuration slot name -> axis-angle component (radians).
    pub posture: BTreeMap<String, f64>,
    /// The MANO joint whose skin presses the pump (its lowest vertex).
    pub press_joint: String,
    /// Pump head geom (its top face is pressed).
    pub pump_head_geom: String,
    /// Hover of the pressing skin point above the pump head (metres) ...
    pub hover_m: f64,
    /// ... and the extra height of the approach, which reaches the press orientation high
    /// above the bottle before descending (metres; the rollout has no collisions).
    pub approach_clearance_m: f64,
    /// Depth of the pressing skin point below the pump head top at rest (metres).
    pub press_depth_m: f64,
    /// Lift of hand and bottle after the press (metres).
    pub lift_m: f64,
    /// Durations (s): approach (high), descend to the hover, press, lift, hold.
    pub phases_s: [f64; 5],
}

/// A human-hand rollout of one episode: per decision step the MANO configuration,
/// the object state derived from it, and the point cloud.
pub struct HumanFrame {
    pub q: Vec<f64>,
    pub object: ObjectState,
    pub cloud: Vec<[f64; 3]>,
}

fn skin(body: &Embodiment, q: &[f64]) -> Vec<Point3<f64>> {
    let poses = body.model.fk_plan::<f64>().poses(q);
    body.model.skin.as_ref().expect("MANO bodies have a skin").vertices(q, &poses)
}

fn human_params<T: for<'de> Deserialize<'de>>(task: &Task) -> Result<T> {
    let v = task.spec.scripted.get("human").ok_or_else(|| SimError::in_file(&task.path, "field `scripted`: no parameters for source `human`"))?;
    serde_yaml::from_value(v.clone()).map_err(|e| SimError::in_file(&task.path, format!("field `scripted.human`: {e}")))
}

/// The initial configuration, the posture (initial q with `posture` applied), and the
/// pressing point: the lowest skin vertex of `press_joint` at the posture turned to `rot`,
/// relative to the base (metres).
fn posture_and_press_point(
    task: &Task,
    body: &Embodiment,
    posture_map: &BTreeMap<String, f64>,
    press_joint: &str,
    rot: &UnitQuaternion<f64>,
) -> Result<(Vec<f64>, Vec<f64>, Vector3<f64>)> {
    let m = &body.model;
    let (init, from) = task.initial_for(body);
    let q0 = initial_configuration(&from, body, &init)?;
    let j0 = m.layout.joint_offset();
    let mut posture = q0.clone();
    for (name, val) in posture_map {
        let s = m.layout.slot_index(name).filter(|&s| s >= j0).ok_or_else(|| {
            SimError::in_file(&task.path, format!("field `scripted.human.posture`: `{name}` is not a configuration slot of `{}` (e.g. index1_z)", m.name))
        })?;
        posture[s] = *val;
    }
    let mut qb = posture.clone();
    qb[..3].copy_from_slice(&[0.0; 3]);
    qb[3..FLOATING_BASE_DOF].copy_from_slice(&crate::embodiment::rotation_to_6d(rot.to_rotation_matrix().matrix()));
    let sk = m.skin.as_ref().ok_or_else(|| SimError::in_file(&body.path, "the human source needs a MANO body (with a skin)"))?;
    let kj = crate::embodiment::mano::MANO_JOINT_NAMES
        .iter()
        .position(|n| *n == press_joint)
        .ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted.human.press_joint`: `{press_joint}` is not a MANO joint (e.g. index3)")))?;
    /// A vertex belongs to the pressing joint when that joint carries most of its skinning weight.
    const PRESS_WEIGHT_MIN: f64 = 0.5;
    let low = skin(body, &qb)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| sk.weight(*i, kj) > PRESS_WEIGHT_MIN)
        .map(|(_, v)| v)
        .min_by(|a, b| a.z.total_cmp(&b.z))
        .ok_or_else(|| SimError::in_file(&task.path, format!("field `scripted.human.press_joint`: no skin vertex follows `{press_joint}`")))?
        .coords;
    Ok((q0, posture, low))
}

/// The authored keyboard demonstration for the episode: from the task's initial
/// pose to a hover over each target key in turn, press, release.
pub fn human_keyboard_script(task: &Task, body: &Embodiment, scene: &ObjectScene) -> Result<Script> {
    let ObjectKind::Keyboard(k) = task.spec.object.kind() else {
        return Err(SimError::in_file(&task.path, "the human keyboard demonstration needs a keyboard task"));
    };
    let p: HumanKeyboardParams = human_params(task)?;
    let m = &body.model;
    let j0 = m.layout.joint_offset();
    let rot = UnitQuaternion::from_matrix(&rotation_rpy(p.press_rpy_rad));
    let (q0, posture, low) = posture_and_press_point(task, body, &p.posture, &p.press_joint, &rot)?;
    let r0 = UnitQuaternion::from_matrix(&crate::embodiment::rotation_from_6d(&q0[3..FLOATING_BASE_DOF]));
    let mut frames = vec![Keyframe { t_s: 0.0, base_pos_m: Vector3::new(q0[0], q0[1], q0[2]), base_rot: r0, joints: q0[j0..].to_vec() }];
    let joints = posture[j0..].to_vec();
    let mut t = 0.0;
    for (i, key) in k.targets.iter().enumerate() {
        let (c, h) = scene.box_geom(key)?;
        let top = c[2] + h[2];
        let at = |dz: f64| Vector3::new(c[0], c[1], top + dz) - low;
        t += if i == 0 { p.approach_s } else { p.move_s };
        frames.push(Keyframe { t_s: t, base_pos_m: at(p.hover_m), base_rot: rot, joints: joints.clone() });
        t += p.press_s;
        frames.push(Keyframe { t_s: t, base_pos_m: at(-p.press_depth_m), base_rot: rot, joints: joints.clone() });
        t += p.hold_s;
        frames.push(Keyframe { t_s: t, base_pos_m: at(-p.press_depth_m), base_rot: rot, joints: joints.clone() });
        t += p.release_s;
        frames.push(Keyframe { t_s: t, base_pos_m: at(p.hover_m), base_rot: rot, joints: joints.clone() });
    }
    let limit = task.spec.max_steps as f64 * task.spec.control_period_s;
    if t > limit + 1e-9 {
        return Err(SimError::in_file(&task.path, format!("the human demonstration takes {t:.2} s, more than max_steps x control_period_s = {limit:.2} s")));
    }
    Ok(Script { frames })
}

/// A key at rest: joint name, top-face centre (world, metres) and half sizes in x, y.
#[derive(Debug, Clone)]
pub struct KeyBox {
    pub name: String,
    pub top_m: [f64; 3],
    pub half_xy_m: [f64; 2],
}

/// The keys of the (reset, undisturbed) scene.
pub fn key_boxes(scene: &ObjectScene, keys: &[String]) -> Result<Vec<KeyBox>> {
    keys.iter()
        .map(|k| {
            let (c, h) = scene.box_geom(k)?;
            Ok(KeyBox { name: k.clone(), top_m: [c[0], c[1], c[2] + h[2]], half_xy_m: [h[0], h[1]] })
        })
        .collect()
}

/// Key joint values (metres, 0 = up) pressed by the hand surface `verts`: each key goes down
/// as far as the lowest vertex inside its footprint reaches below its top at rest, within its travel.
pub fn keys_from_skin(keys: &[KeyBox], travel_m: f64, verts: &[Point3<f64>]) -> Vec<(String, f64)> {
    keys.iter()
        .map(|k| {
            let low = verts
                .iter()
                .filter(|v| (v.x - k.top_m[0]).abs() <= k.half_xy_m[0] && (v.y - k.top_m[1]).abs() <= k.half_xy_m[1])
                .map(|v| v.z)
                .fold(f64::INFINITY, f64::min);
            (k.name.clone(), -(k.top_m[2] - low).clamp(0.0, travel_m))
        })
        .collect()
}

/// The authored bottle demonstration: from the initial pose to high above the pump
/// head, down to a hover, press it with the `press_joint` skin, then lift. Returns the script and the
/// time (s) at which the press is complete: from then on the bottle follows the hand
/// rigidly (the grasp is not modelled: there is no physics in this rollout).
pub fn human_bottle_script(task: &Task, body: &Embodiment, scene: &ObjectScene) -> Result<(Script, f64, HumanBottleParams)> {
    let p: HumanBottleParams = human_params(task)?;
    let j0 = body.model.layout.joint_offset();
    let rot = UnitQuaternion::from_matrix(&rotation_rpy(p.press_rpy_rad));
    let (q0, posture, low) = posture_and_press_point(task, body, &p.posture, &p.press_joint, &rot)?;
    let (c, h) = scene.box_geom(&p.pump_head_geom)?;
    let top = c[2] + h[2];
    let at = |dz: f64| Vector3::new(c[0], c[1], top + dz) - low;
    let r0 = UnitQuaternion::from_matrix(&crate::embodiment::rotation_from_6d(&q0[3..FLOATING_BASE_DOF]));
    let joints = posture[j0..].to_vec();
    let ph = p.phases_s;
    let pressed = at(-p.press_depth_m);
    let lifted = pressed + Vector3::new(0.0, 0.0, p.lift_m);
    let frames = vec![
        Keyframe { t_s: 0.0, base_pos_m: Vector3::new(q0[0], q0[1], q0[2]), base_rot: r0, joints: q0[j0..].to_vec() },
        Keyframe { t_s: ph[0], base_pos_m: at(p.hover_m + p.approach_clearance_m), base_rot: rot, joints: joints.clone() },
        Keyframe { t_s: ph[0] + ph[1], base_pos_m: at(p.hover_m), base_rot: rot, joints: joints.clone() },
        Keyframe { t_s: ph[0] + ph[1] + ph[2], base_pos_m: pressed, base_rot: rot, joints: joints.clone() },
        Keyframe { t_s: ph[0] + ph[1] + ph[2] + ph[3], base_pos_m: lifted, base_rot: rot, joints: joints.clone() },
        Keyframe { t_s: ph[0] + ph[1] + ph[2] + ph[3] + ph[4], base_pos_m: lifted, base_rot: rot, joints },
    ];
    let t = frames.last().map(|f| f.t_s).unwrap_or(0.0);
    let limit = task.spec.max_steps as f64 * task.spec.control_period_s;
    if t > limit + 1e-9 {
        return Err(SimError::in_file(&task.path, format!("the human demonstration takes {t:.2} s, more than max_steps x control_period_s = {limit:.2} s")));
    }
    Ok((Script { frames }, ph[0] + ph[1] + ph[2], p))
}

/// Rolls out the human demonstration of one episode (scene already reset); calls
/// `on_frame` for step 0 (the initial pose) and after every decision step. Point clouds
/// are rendered only with `clouds` (else empty).
pub fn rollout_human(
    task: &Task,
    body: &Embodiment,
    scene: &mut ObjectScene,
    clouds: bool,
    mut on_frame: impl FnMut(usize, &HumanFrame) -> Result<bool>,
) -> Result<usize> {
    if body.model.kind != BodyKind::Mano {
        return Err(SimError::in_file(&body.path, "the kinematic human source needs a MANO body"));
    }
    let k = match task.spec.object.kind() {
        ObjectKind::Keyboard(k) => k,
        ObjectKind::Bottle(b) => return rollout_human_bottle(task, body, scene, b, clouds, on_frame),
        ObjectKind::Cube(_) => {
            return Err(SimError::in_file(
                &task.path,
                format!("no human (MANO) demonstration for task `{}`; the human source exists for keyboard_press and bottle_pump", task.name()),
            ))
        }
    };
    let script = human_keyboard_script(task, body, scene)?;
    let rest = scene.object_state();
    let boxes = key_boxes(scene, &k.keys)?;
    let dt = task.spec.control_period_s;
    let n = (script.duration_s() / dt).ceil() as usize;
    for step in 0..=n {
        let q = script.q_at(step as f64 * dt);
        let verts = skin(body, &q);
        let mut st = rest.clone();
        st.joints_m = keys_from_skin(&boxes, k.travel_m, &verts);
        scene.set_object_state(&st)?;
        let cloud = if clouds { scene.point_cloud()?.0 } else { Vec::new() };
        let frame = HumanFrame { q, object: scene.object_state(), cloud };
        if !on_frame(step, &frame)? {
            return Ok(step);
        }
    }
    Ok(n)
}

fn rollout_human_bottle(
    task: &Task,
    body: &Embodiment,
    scene: &mut ObjectScene,
    b: &super::task::BottleSpec,
    clouds: bool,
    mut on_frame: impl FnMut(usize, &HumanFrame) -> Result<bool>,
) -> Result<usize> {
    let (script, t_grasp, p) = human_bottle_script(task, body, scene)?;
    let rest = scene.object_state();
    let (c, h) = scene.box_geom(&p.pump_head_geom)?;
    let rest_top = [c[0], c[1], c[2] + h[2]];
    let dt = task.spec.control_period_s;
    let n = (script.duration_s() / dt).ceil() as usize;
    let z_grasp = script.q_at(t_grasp)[2];
    for step in 0..=n {
        let t = step as f64 * dt;
        let q = script.q_at(t);
        // after the press the bottle rides with the hand (vertical offset of the base)
        let lift = if t >= t_grasp { q[2] - z_grasp } else { 0.0 };
        let verts = skin(body, &q);
        let top = rest_top[2] + lift;
        let low = verts.iter().filter(|v| (v.x - rest_top[0]).abs() <= h[0] && (v.y - rest_top[1]).abs() <= h[1]).map(|v| v.z).fold(f64::INFINITY, f64::min);
        let mut st = rest.clone();
        st.pos_m[2] += lift;
        st.joints_m = vec![(b.pump_joint.clone(), -(top - low).clamp(0.0, b.travel_m))];
        scene.set_object_state(&st)?;
        let cloud = if clouds { scene.point_cloud()?.0 } else { Vec::new() };
        let frame = HumanFrame { q, object: scene.object_state(), cloud };
        if !on_frame(step, &frame)? {
            return Ok(step);
        }
    }
    Ok(n)
}
