//! [`MujocoBackend`]: one body in one task scene, implementing [`Backend`].
//!
//! The scene MJCF (`tasks/<task>.xml`) and the body's generated MJCF
//! ([`super::mjcf`]) are compiled together through MjSpec (which reports
//! MuJoCo's full error text). Every [`Backend::reset`] randomizes the object
//! from the seed (cube side, yaw, position; keyboard or bottle position in the
//! region) by editing the spec and recompiling, then puts the body at the
//! task's initial configuration.

use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::backend::{Backend, Observation};
use super::camera::{self, CameraRig, NoiseSpec};
use super::error::{Result, SimError};
use super::mjcf::{self, BodyMjcf};
use super::task::{ObjectKind, Task};
use crate::embodiment::model::JointDrive;
use crate::embodiment::{rotation_from_6d, rotation_to_6d, BaseKind, ConfigLayout, Embodiment, FLOATING_BASE_DOF};

/// The scene text with the body's sections appended before the closing `</mujoco>`
/// (MJCF allows repeated sections).
pub fn compose_scene(task: &Task, body: &BodyMjcf) -> Result<String> {
    let xml = &task.scene_xml;
    let end = xml
        .rfind("</mujoco>")
        .ok_or_else(|| SimError::in_file(&task.scene_path, "not an MJCF document: no closing `</mujoco>` tag; expected a <mujoco> root element"))?;
    Ok(format!("{}{}{}", &xml[..end], body.sections(), &xml[end..]))
}

/// Parses `xml` into an MjSpec, or an error naming `what` with MuJoCo's message.
pub fn parse_spec(xml: &str, file: &std::path::Path, what: &str) -> Result<MjSpec> {
    MjSpec::from_xml_string(xml).map_err(|e| SimError::in_file(file, format!("{what} is not valid MJCF: {e}")))
}

/// Object randomization of one episode, drawn from its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeParams {
    pub seed: u64,
    /// Object position offset from the region centre (world x, y; metres).
    pub offset_xy_m: [f64; 2],
    /// Object root position at reset (world, metres).
    pub object_pos_m: [f64; 3],
    /// Cube only: side length (metres) and yaw (radians).
    pub cube_side_m: Option<f64>,
    pub cube_yaw_rad: Option<f64>,
}

/// The object's state: root pose and the joint values of keys or pump.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectState {
    /// Root body position (world, metres).
    pub pos_m: [f64; 3],
    /// Root body orientation (w, x, y, z).
    pub quat_wxyz: [f64; 4],
    /// Named slide joints (keys or pump): value in metres, 0 = up, negative = depressed.
    pub joints_m: Vec<(String, f64)>,
}

struct SlotMap {
    slot: usize,
    qpos: usize,
    actuator: usize,
    lower: f64,
    upper: f64,
}

struct MimicMap {
    qpos: usize,
    leader_slot: usize,
    multiplier: f64,
    offset: f64,
}

struct Ids {
    base_qpos: Option<usize>,
    mocap: Option<usize>,
    slots: Vec<SlotMap>,
    mimics: Vec<MimicMap>,
    obj: ObjectIds,
}

/// Where the object lives in a compiled scene.
pub(crate) struct ObjectIds {
    body: usize,
    /// Per model body: is it the object or one of its descendants.
    pub(crate) bodies: Vec<bool>,
    /// Object slide joints (keys / pump) and their qpos addresses.
    joints: Vec<(String, usize)>,
    /// qpos address of the object's free joint, when it floats.
    free_qpos: Option<usize>,
}

impl ObjectIds {
    pub(crate) fn state(&self, data: &MjData<Arc<MjModel>>) -> ObjectState {
        let qpos = data.qpos();
        ObjectState {
            pos_m: data.xpos()[self.body],
            quat_wxyz: data.xquat()[self.body],
            joints_m: self.joints.iter().map(|(n, a)| (n.clone(), qpos[*a])).collect(),
        }
    }

    /// Writes `state` into `data` (root pose when the object floats, named joints), zero velocity, forward.
    pub(crate) fn set_state(&self, data: &mut MjData<Arc<MjModel>>, state: &ObjectState, task: &Task) -> Result<()> {
        if let Some(a) = self.free_qpos {
            let qpos = data.qpos_mut();
            qpos[a..a + 3].copy_from_slice(&state.pos_m);
            qpos[a + 3..a + 7].copy_from_slice(&state.quat_wxyz);
        }
        for (name, v) in &state.joints_m {
            let (_, a) = self
                .joints
                .iter()
                .find(|(n, _)| n == name)
                .ok_or_else(|| SimError::new(format!("the object of task `{}` has no joint `{name}`", task.name())))?;
            data.qpos_mut()[*a] = *v;
        }
        data.qvel_mut().iter_mut().for_each(|v| *v = 0.0);
        data.forward();
        Ok(())
    }
}

/// One body in one task scene, simulated by MuJoCo.
pub struct MujocoBackend {
    pub task: Task,
    pub body: Embodiment,
    body_mjcf: BodyMjcf,
    spec: MjSpec,
    data: MjData<Arc<MjModel>>,
    ids: Ids,
    substeps: usize,
    initial_q: Vec<f64>,
    episode: EpisodeParams,
    rig: CameraRig,
    noise: Option<(NoiseSpec, ChaCha8Rng)>,
    /// The last object cloud [`Backend::observe`] returned this episode (held while no camera sees the object).
    last_cloud: Vec<[f64; 3]>,
}

impl MujocoBackend {
    /// Loads body `body_name` (from the task's `bodies_dir`) into `task` and resets with seed 0.
    pub fn new(task: &Task, body_name: &str) -> Result<Self> {
        let path = task.body_path(body_name)?;
        let body = Embodiment::load(&path)?;
        Self::with_body(task, body)
    }

    /// As [`Self::new`] with an already loaded body, which starts where the task
    /// says, else at its own start ([`Task::initial_for`]).
    pub fn with_body(task: &Task, body: Embodiment) -> Result<Self> {
        let (init, from) = task.initial_for(&body);
        let initial_q = initial_configuration(&from, &body, &init)?;
        let root = root_pose(&body, &initial_q);
        let body_mjcf = mjcf::body_mjcf(&body, &root)?;
        let xml = compose_scene(task, &body_mjcf)?;
        let spec = parse_spec(&xml, &task.scene_path, &format!("the scene with body `{}` inserted", body.model.name))?;
        let rig = CameraRig::from_task(task);
        let mut me = Self::build(task.clone(), body, body_mjcf, spec, initial_q, rig)?;
        me.reset(0)?;
        Ok(me)
    }

    fn build(task: Task, body: Embodiment, body_mjcf: BodyMjcf, mut spec: MjSpec, initial_q: Vec<f64>, rig: CameraRig) -> Result<Self> {
        let model = Arc::new(compile(&mut spec, &task)?);
        let ids = resolve_ids(&task, &body, &body_mjcf, &model)?;
        let dt = model.opt().timestep;
        let ratio = task.spec.control_period_s / dt;
        let substeps = ratio.round() as usize;
        if substeps == 0 || (ratio - substeps as f64).abs() > 1e-6 {
            return Err(SimError::in_file(
                &task.path,
                format!("field `control_period_s`: {} s is not a positive multiple of the scene's time step {dt} s", task.spec.control_period_s),
            ));
        }
        rig.check(&model, &task)?;
        let data = MjData::new(model);
        let episode = EpisodeParams { seed: 0, offset_xy_m: [0.0; 2], object_pos_m: [0.0; 3], cube_side_m: None, cube_yaw_rad: None };
        Ok(Self { task, body, body_mjcf, spec, data, ids, substeps, initial_q, episode, rig, noise: None, last_cloud: Vec::new() })
    }

    /// Adds the appendix C.4 noise to every later observation (None: clean clouds).
    pub fn set_noise(&mut self, noise: Option<NoiseSpec>, seed: u64) {
        self.noise = noise.map(|n| (n, ChaCha8Rng::seed_from_u64(seed)));
    }

    pub fn episode(&self) -> &EpisodeParams {
        &self.episode
    }
    pub fn initial_q(&self) -> &[f64] {
        &self.initial_q
    }
    /// Replaces the configuration every later reset starts the body from
    /// (checked: the body's dimension, finite values).
    pub fn set_initial_q(&mut self, q: &[f64]) -> Result<()> {
        self.check_q(q)?;
        self.initial_q = q.to_vec();
        Ok(())
    }
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }
    /// Mutable MuJoCo data, for tests and tools that construct states (call `forward` after edits).
    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }
    /// Simulated time since reset (seconds).
    pub fn time_s(&self) -> f64 {
        self.data.time()
    }
    /// Physics steps per control period.
    pub fn substeps(&self) -> usize {
        self.substeps
    }
    /// MJCF body names of the body's links (index = link index).
    pub fn link_bodies(&self) -> &[String] {
        &self.body_mjcf.link_bodies
    }

    /// World positions (metres) of every link of the body.
    pub fn link_positions(&self) -> Vec<[f64; 3]> {
        let m = self.data.model();
        self.body_mjcf
            .link_bodies
            .iter()
            .map(|n| {
                let id = m.name_to_id(MjtObjBase::mjOBJ_BODY, n).expect("resolved at build");
                self.data.xpos()[id]
            })
            .collect()
    }

    /// The object's state now.
    pub fn object_state(&self) -> ObjectState {
        self.ids.obj.state(&self.data)
    }

    /// Puts the object into `state` (tests and kinematic rollouts): the root pose
    /// when the object floats (a free joint), and the named key/pump joints; zero velocity.
    pub fn set_object_state(&mut self, state: &ObjectState) -> Result<()> {
        self.ids.obj.set_state(&mut self.data, state, &self.task)
    }

    /// Runs MuJoCo's forward pass (positions, contacts) without advancing time.
    pub fn forward(&mut self) {
        self.data.forward();
    }

    /// One physics step (the time step of the scene).
    pub fn physics_step(&mut self) -> Result<()> {
        self.data.step();
        if self.data.qpos().iter().any(|v| !v.is_finite()) {
            return Err(SimError::in_file(&self.task.scene_path, format!("the simulation diverged (non-finite state) at t = {:.3} s", self.data.time())));
        }
        Ok(())
    }

    /// The object-only point cloud with the number of raw hits per camera.
    pub fn point_cloud(&mut self) -> Result<(Vec<[f64; 3]>, Vec<usize>)> {
        object_cloud(&self.rig, &mut self.data, &self.ids.obj, &self.task, &mut self.noise)
    }

    /// Sets the body's state to configuration `q` (positions, mimics, mocap, actuator targets), zero velocity.
    pub fn set_configuration(&mut self, q: &[f64]) -> Result<()> {
        self.check_q(q)?;
        {
            let qpos = self.data.qpos_mut();
            if let Some(a) = self.ids.base_qpos {
                let quat = quat_from_6d(&q[3..FLOATING_BASE_DOF]);
                qpos[a..a + 3].copy_from_slice(&q[..3]);
                qpos[a + 3..a + 7].copy_from_slice(&quat);
            }
            for s in &self.ids.slots {
                qpos[s.qpos] = q[s.slot].clamp(s.lower, s.upper);
            }
            for m in &self.ids.mimics {
                qpos[m.qpos] = m.multiplier * q[m.leader_slot] + m.offset;
            }
        }
        self.data.qvel_mut().iter_mut().for_each(|v| *v = 0.0);
        self.command(q)?;
        self.data.forward();
        Ok(())
    }

    fn check_q(&self, q: &[f64]) -> Result<()> {
        let dim = self.body.model.layout.dim();
        if q.len() != dim {
            return Err(SimError::new(format!("body `{}`: a configuration has {dim} values, got {}", self.body.model.name, q.len())));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(SimError::new(format!(
                "body `{}`: configuration value {i} (`{}`) is {}; expected a finite number",
                self.body.model.name, self.body.model.layout.slots[i].name, q[i]
            )));
        }
        Ok(())
    }
}

/// The object randomization of episode `seed` (deterministic).
pub fn sample_episode(task: &Task, seed: u64) -> EpisodeParams {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let o = &task.spec.object;
    let mut u = |half: f64| if half > 0.0 { rng.random_range(-half..=half) } else { 0.0 };
    let offset = [u(o.region_size_m[0] * 0.5), u(o.region_size_m[1] * 0.5)];
    let (side, yaw) = match o.kind() {
        ObjectKind::Cube(c) => {
            let side = if c.side_m[1] > c.side_m[0] { rng.random_range(c.side_m[0]..=c.side_m[1]) } else { c.side_m[0] };
            let yaw = if c.yaw_rad[1] > c.yaw_rad[0] { rng.random_range(c.yaw_rad[0]..=c.yaw_rad[1]) } else { c.yaw_rad[0] };
            (Some(side), Some(yaw))
        }
        _ => (None, None),
    };
    EpisodeParams { seed, offset_xy_m: offset, object_pos_m: [0.0; 3], cube_side_m: side, cube_yaw_rad: yaw }
}

/// The object-only point cloud of the current state (FPS to the rig's point count, optional noise).
pub(crate) fn object_cloud(
    rig: &CameraRig,
    data: &mut MjData<Arc<MjModel>>,
    obj: &ObjectIds,
    task: &Task,
    noise: &mut Option<(NoiseSpec, ChaCha8Rng)>,
) -> Result<(Vec<[f64; 3]>, Vec<usize>)> {
    let (pts, per_cam) = rig.object_points(data, &obj.bodies);
    if pts.is_empty() {
        return Err(SimError::in_file(&task.scene_path, "no camera sees the object (fully occluded or out of view)"));
    }
    let mut cloud = camera::farthest_point_sample(&pts, rig.points);
    if let Some((spec, rng)) = noise {
        camera::add_noise(&mut cloud, spec, rng);
    }
    Ok((cloud, per_cam))
}

/// Applies the episode's randomization to the scene spec (object position, cube size and
/// yaw) and records the object's position in `ep`.
pub(crate) fn apply_episode(spec: &mut MjSpec, task: &Task, ep: &mut EpisodeParams) -> Result<()> {
    let o = &task.spec.object;
    let scene = &task.scene_path;
    let base_pos = {
        let b = spec.body(&o.body).ok_or_else(|| SimError::in_file(scene, format!("no body named `{}` (object.body)", o.body)))?;
        *b.pos()
    };
    let mut pos = [o.region_center_m[0] + ep.offset_xy_m[0], o.region_center_m[1] + ep.offset_xy_m[1], base_pos[2]];
    if let (ObjectKind::Cube(c), Some(side), Some(yaw)) = (o.kind(), ep.cube_side_m, ep.cube_yaw_rad) {
        pos[2] = side * 0.5;
        let g = spec.geom_mut(&c.geom).ok_or_else(|| SimError::in_file(scene, format!("no geom named `{}` (object.cube.geom)", c.geom)))?;
        *g.size_mut() = [side * 0.5; 3];
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let b = spec.body_mut(&o.body).expect("checked above");
        *b.quat_mut() = [q.w, q.i, q.j, q.k];
    }
    // x, y from the region; z stays the scene's (a cube rests on the table top, z = 0)
    *spec.body_mut(&o.body).expect("checked above").pos_mut() = pos;
    ep.object_pos_m = pos;
    Ok(())
}

/// Compiles the spec, naming the scene file in errors.
pub(crate) fn compile(spec: &mut MjSpec, task: &Task) -> Result<MjModel> {
    spec.compile().map_err(|e| SimError::in_file(&task.scene_path, format!("MuJoCo cannot compile the scene: {e}")))
}

/// MuJoCo quaternion (w x y z) of a 6D rotation.
pub fn quat_from_6d(r6: &[f64]) -> [f64; 4] {
    let m = rotation_from_6d(r6);
    mjcf::mj_quat(&Rotation3::from_matrix_unchecked(m))
}

/// The 6D rotation of a MuJoCo quaternion (w x y z).
pub fn r6_from_quat(q: &[f64]) -> [f64; 6] {
    let uq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    rotation_to_6d(uq.to_rotation_matrix().matrix())
}

/// The rotation of roll, pitch, yaw (radians), URDF convention R = Rz(yaw) Ry(pitch) Rx(roll).
pub fn rotation_rpy(rpy: [f64; 3]) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

fn root_pose(body: &Embodiment, q: &[f64]) -> crate::embodiment::model::Pose64 {
    if body.model.layout.base == BaseKind::Floating {
        let r = Rotation3::from_matrix_unchecked(rotation_from_6d(&q[3..FLOATING_BASE_DOF]));
        crate::embodiment::model::Pose64::from_parts(nalgebra::Translation3::new(q[0], q[1], q[2]), r)
    } else {
        crate::embodiment::model::Pose64::identity()
    }
}

/// The task's initial configuration of `body` as a configuration vector.
/// `init` as a configuration of `body`; errors name `file` (the task or the body YAML it came from).
pub fn initial_configuration(file: &Path, body: &Embodiment, init: &super::task::InitialSpec) -> Result<Vec<f64>> {
    let field = if body.path == file { "start".to_string() } else { format!("bodies.{}", body.model.name) };
    let m = &body.model;
    let mut q = m.neutral_configuration();
    if m.layout.base == BaseKind::Floating {
        q[..3].copy_from_slice(&init.base_xyz_m);
        q[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(&rotation_rpy(init.base_rpy_rad)));
    }
    for (name, v) in &init.joints {
        let s = m.layout.slot_index(name).filter(|&s| s >= m.layout.joint_offset()).ok_or_else(|| {
            let names: Vec<&str> = m.layout.slots[m.layout.joint_offset()..].iter().map(|s| s.name.as_str()).collect();
            SimError::in_file(
                file,
                format!("field `{field}.joints`: `{name}` is not an independent joint of `{}`; expected one of {}", m.name, names.join(", ")),
            )
        })?;
        let slot = &m.layout.slots[s];
        if *v < slot.lower || *v > slot.upper {
            return Err(SimError::in_file(file, format!("field `{field}.joints.{name}`: {v} is outside the joint limits [{}, {}]", slot.lower, slot.upper)));
        }
        q[s] = *v;
    }
    Ok(q)
}

fn resolve_ids(task: &Task, body: &Embodiment, bm: &BodyMjcf, model: &MjModel) -> Result<Ids> {
    let need = |ty: MjtObjBase, name: &str, what: &str| {
        model.name_to_id(ty, name).ok_or_else(|| SimError::in_file(&task.scene_path, format!("the compiled scene has no {what} named `{name}`")))
    };
    let jnt_qposadr = model.jnt_qposadr();
    let base_qpos = match &bm.base_joint {
        Some(n) => Some(jnt_qposadr[need(MjtObjBase::mjOBJ_JOINT, n, "joint")?] as usize),
        None => None,
    };
    let mocap = match &bm.base_target {
        Some(n) => {
            let b = need(MjtObjBase::mjOBJ_BODY, n, "body")?;
            Some(model.body_mocapid()[b] as usize)
        }
        None => None,
    };
    let layout = &body.model.layout;
    let mut slots = Vec::new();
    for sj in &bm.slot_joints {
        let j = need(MjtObjBase::mjOBJ_JOINT, &sj.name, "joint")?;
        let a = need(MjtObjBase::mjOBJ_ACTUATOR, &sj.name, "actuator")?;
        let s = &layout.slots[sj.slot];
        slots.push(SlotMap { slot: sj.slot, qpos: jnt_qposadr[j] as usize, actuator: a, lower: s.lower, upper: s.upper });
    }
    let mut mimics = Vec::new();
    for joint in &body.model.joints {
        if let JointDrive::Mimic { leader_offset, multiplier, offset, .. } = joint.drive {
            let j = need(MjtObjBase::mjOBJ_JOINT, &format!("{}{}", bm.prefix, joint.name), "joint")?;
            mimics.push(MimicMap { qpos: jnt_qposadr[j] as usize, leader_slot: leader_offset, multiplier, offset });
        }
    }
    let obj = resolve_object(task, model)?;
    Ok(Ids { base_qpos, mocap, slots, mimics, obj })
}

/// The object's ids in a compiled scene.
pub(crate) fn resolve_object(task: &Task, model: &MjModel) -> Result<ObjectIds> {
    let jnt_qposadr = model.jnt_qposadr();
    let need = |ty: MjtObjBase, name: &str, what: &str| {
        model.name_to_id(ty, name).ok_or_else(|| SimError::in_file(&task.scene_path, format!("the compiled scene has no {what} named `{name}`")))
    };
    let o = &task.spec.object;
    let object_body = model
        .name_to_id(MjtObjBase::mjOBJ_BODY, &o.body)
        .ok_or_else(|| SimError::in_file(&task.path, format!("field `object.body`: the scene {} has no body named `{}`", task.scene_path.display(), o.body)))?;
    let parent = model.body_parentid();
    let nbody = parent.len();
    let mut object_bodies = vec![false; nbody];
    for b in 0..nbody {
        let mut c = b;
        while c != 0 {
            if c == object_body {
                object_bodies[b] = true;
                break;
            }
            c = parent[c] as usize;
        }
    }
    let joint_names: Vec<String> = match o.kind() {
        ObjectKind::Cube(_) => vec![],
        ObjectKind::Keyboard(k) => k.keys.clone(),
        ObjectKind::Bottle(b) => vec![b.pump_joint.clone()],
    };
    let mut object_joints = Vec::new();
    for n in joint_names {
        let j = model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, &n)
            .ok_or_else(|| SimError::in_file(&task.path, format!("field `object`: the scene {} has no joint named `{n}`", task.scene_path.display())))?;
        object_joints.push((n, jnt_qposadr[j] as usize));
    }
    if let ObjectKind::Cube(c) = o.kind() {
        need(MjtObjBase::mjOBJ_GEOM, &c.geom, "geom (object.cube.geom)")?;
    }
    let jnt_body = model.jnt_bodyid();
    let jnt_type = model.jnt_type();
    let object_free_qpos =
        (0..jnt_body.len()).find(|&j| jnt_body[j] as usize == object_body && jnt_type[j] == MjtJoint::mjJNT_FREE).map(|j| jnt_qposadr[j] as usize);
    Ok(ObjectIds { body: object_body, bodies: object_bodies, joints: object_joints, free_qpos: object_free_qpos })
}

impl Backend for MujocoBackend {
    fn layout(&self) -> &ConfigLayout {
        &self.body.model.layout
    }

    fn control_period_s(&self) -> f64 {
        self.task.spec.control_period_s
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        let mut ep = sample_episode(&self.task, seed);
        apply_episode(&mut self.spec, &self.task, &mut ep)?;
        let model = Arc::new(compile(&mut self.spec, &self.task)?);
        self.data = MjData::new(model);
        self.episode = ep;
        self.last_cloud.clear();
        let q0 = self.initial_q.clone();
        self.set_configuration(&q0)?;
        Ok(())
    }

    fn q(&self) -> Vec<f64> {
        let layout = &self.body.model.layout;
        let mut q = vec![0.0; layout.dim()];
        let qpos = self.data.qpos();
        if let Some(a) = self.ids.base_qpos {
            q[..3].copy_from_slice(&qpos[a..a + 3]);
            q[3..FLOATING_BASE_DOF].copy_from_slice(&r6_from_quat(&qpos[a + 3..a + 7]));
        }
        for s in &self.ids.slots {
            q[s.slot] = qpos[s.qpos];
        }
        q
    }

    fn command(&mut self, q_target: &[f64]) -> Result<()> {
        self.check_q(q_target)?;
        if let Some(mid) = self.ids.mocap {
            let quat = quat_from_6d(&q_target[3..FLOATING_BASE_DOF]);
            if quat.iter().any(|v| !v.is_finite()) {
                return Err(SimError::new(format!("body `{}`: the commanded 6D rotation is degenerate (zero or parallel columns)", self.body.model.name)));
            }
            self.data.mocap_pos_mut()[mid].copy_from_slice(&q_target[..3]);
            self.data.mocap_quat_mut()[mid] = quat;
        }
        let ctrl = self.data.ctrl_mut();
        for s in &self.ids.slots {
            ctrl[s.actuator] = q_target[s.slot].clamp(s.lower, s.upper);
        }
        Ok(())
    }

    fn step(&mut self) -> Result<()> {
        for _ in 0..self.substeps {
            self.physics_step()?;
        }
        Ok(())
    }

    /// The object cloud; while no camera sees the object (the hand around it, or
    /// lifted out of view) the last cloud of the episode is held, as a tracker
    /// holds its last detection. Before any cloud was seen that is an error.
    fn observe(&mut self) -> Result<Observation> {
        let points = match self.point_cloud() {
            Ok((points, _)) => points,
            Err(e) if self.last_cloud.is_empty() => return Err(e),
            Err(e) => {
                tracing::debug!("t = {:.3} s: {e}; holding the last object cloud", self.data.time());
                self.last_cloud.clone()
            }
        };
        self.last_cloud.clone_from(&points);
        Ok(Observation { time_s: self.data.time(), points })
    }

    fn object_state(&self) -> Option<ObjectState> {
        Some(MujocoBackend::object_state(self))
    }
}
