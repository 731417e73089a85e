//! A body in MuJoCo, generated from its [`Embodiment`] (the same YAML the
//! kinematic stages read): one MJCF body per link, one MJCF joint per moving
//! joint, collision geoms from the link geometry (meshes inlined as vertex and
//! face lists, so the source mesh format, ASCII STL included, never reaches
//! MuJoCo), position actuators on the independent joints, equality constraints
//! for mimic joints, and the floating base.
//!
//! **Floating base: a mocap body plus a weld.** The root link carries a free
//! joint; a mocap body `<prefix>base_target` is welded to it. Commanding the
//! base sets the mocap pose (position + quaternion, exactly the 6D pose of the
//! configuration vector), and the weld pulls the root onto it through MuJoCo's
//! soft constraint (time constant [`SimParams::base_timeconst_s`]). This keeps
//! the rotation free of the gimbal singularities that three actuated hinges
//! would add, and the base still reacts physically to contacts. The bodies
//! are the paper's floating tabletop embodiments (appendix B.1); their links
//! have gravity compensation (`gravcomp = 1`), standing in for the arm
//! controller that holds a mounted hand.
//!
//! Locked joints (composite bodies) and their mimics become rigid: the child
//! body is placed at the locked value. Tools of composite bodies are ordinary
//! links with geoms. MANO bodies (ball joints) are kinematic only and refused.
//!
//! Names: every MJCF element of a body is prefixed with `<body name>/`
//! (links `robotiq_2f85/base_link`, joints and actuators by joint name).

use std::fmt::Write as _;

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::error::{Result, SimError};
use crate::embodiment::model::{JointDrive, JointKind, Pose64, Shape};
use crate::embodiment::{BaseKind, BodyKind, Embodiment};

/// Collision bit of body geoms (`contype`): they touch objects (`conaffinity`
/// [`OBJECT_AFFINITY`]) but not each other.
pub const BODY_CONTYPE: u32 = 2;
/// `conaffinity` of body geoms: bit 0, which table and objects carry in `contype`.
pub const BODY_CONAFFINITY: u32 = 1;
/// `conaffinity` the task scenes give object geoms: bits 0 (table) and 1 (bodies).
pub const OBJECT_AFFINITY: u32 = 3;
/// Geom group of body geoms (MuJoCo visual/ray group).
pub const BODY_GEOM_GROUP: u32 = 1;

/// Default position gain (N m / rad, or N / m for prismatic joints).
pub const DEFAULT_JOINT_KP: f64 = 2.0;
/// Default actuator damping (N m s / rad); with [`DEFAULT_JOINT_ARMATURE`] about critical damping
/// (2 sqrt(kp * armature) = 0.13).
pub const DEFAULT_JOINT_KV: f64 = 0.1;
/// Default reflected rotor inertia per joint (kg m^2). It dominates the tiny link inertias of
/// the primitive models and keeps the position loop stable at a 2 ms step (natural frequency
/// sqrt(kp / armature) = 32 rad/s).
pub const DEFAULT_JOINT_ARMATURE: f64 = 0.002;
/// Default geom friction (sliding, torsional, rolling): MuJoCo's defaults with more torsional
/// friction so that a pinch grasp resists spinning.
pub const DEFAULT_FRICTION: [f64; 3] = [1.0, 0.01, 0.0001];
/// Default link density (kg / m^3) for mass and inertia from the collision geometry.
pub const DEFAULT_DENSITY: f64 = 1000.0;
/// Default time constant of the base weld (s): stiff but at least 2 x the 2 ms step
/// (MuJoCo's stability condition for soft constraints).
pub const DEFAULT_BASE_TIMECONST_S: f64 = 0.01;
/// Default contact dimensionality: 4 = normal + 2 tangential + torsional friction.
pub const DEFAULT_CONDIM: u32 = 4;
/// Time constant of the mimic equality constraints (s).
pub const MIMIC_TIMECONST_S: f64 = 0.005;
/// Mass (kg) and diagonal inertia (kg m^2) given to a moving link without geometry
/// (MuJoCo refuses massless moving bodies).
const PLACEHOLDER_MASS_KG: f64 = 1e-3;
const PLACEHOLDER_INERTIA: f64 = 1e-7;

/// The simulation parameters of a body: its YAML `sim:` section over the defaults above.
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    pub joint_kp: f64,
    pub joint_kv: f64,
    pub joint_armature: f64,
    pub friction: [f64; 3],
    pub density_kg_m3: f64,
    pub base_timeconst_s: f64,
    pub condim: u32,
}

impl SimParams {
    pub fn of(body: &Embodiment) -> Self {
        let s = body.spec.sim.as_ref();
        Self {
            joint_kp: s.and_then(|s| s.joint_kp).unwrap_or(DEFAULT_JOINT_KP),
            joint_kv: s.and_then(|s| s.joint_kv).unwrap_or(DEFAULT_JOINT_KV),
            joint_armature: s.and_then(|s| s.joint_armature).unwrap_or(DEFAULT_JOINT_ARMATURE),
            friction: s.and_then(|s| s.friction).unwrap_or(DEFAULT_FRICTION),
            density_kg_m3: s.and_then(|s| s.density).unwrap_or(DEFAULT_DENSITY),
            base_timeconst_s: s.and_then(|s| s.base_timeconst_s).unwrap_or(DEFAULT_BASE_TIMECONST_S),
            condim: s.and_then(|s| s.condim).unwrap_or(DEFAULT_CONDIM),
        }
    }
}

/// How a configuration slot maps onto the compiled model.
#[derive(Debug, Clone)]
pub struct SlotJoint {
    /// Slot index in the [`crate::embodiment::ConfigLayout`].
    pub slot: usize,
    /// MJCF joint name (also the actuator name).
    pub name: String,
}

/// The MJCF fragments of one body, to be placed into a scene's sections.
#[derive(Debug, Clone, Default)]
pub struct BodyMjcf {
    pub prefix: String,
    pub asset: String,
    pub worldbody: String,
    pub actuator: String,
    pub equality: String,
    /// Joint slots (after the floating base) in layout order.
    pub slot_joints: Vec<SlotJoint>,
    /// MJCF body name of each link (index = link index).
    pub link_bodies: Vec<String>,
    /// Free joint of the root and the mocap body, when the base floats.
    pub base_joint: Option<String>,
    pub base_target: Option<String>,
}

impl BodyMjcf {
    /// The fragments as one `<mujoco>` document (sections may repeat in MJCF,
    /// so this can be appended to a scene).
    pub fn sections(&self) -> String {
        let mut s = String::new();
        for (tag, body) in [("asset", &self.asset), ("worldbody", &self.worldbody), ("actuator", &self.actuator), ("equality", &self.equality)] {
            if !body.is_empty() {
                let _ = write!(s, "  <{tag}>\n{body}  </{tag}>\n");
            }
        }
        s
    }
}

fn v3(v: &Vector3<f64>) -> String {
    format!("{:.9} {:.9} {:.9}", v.x, v.y, v.z)
}

/// MuJoCo quaternion (w x y z) of a rotation matrix.
pub fn mj_quat(r: &Rotation3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(r);
    [q.w, q.i, q.j, q.k]
}

fn quat_str(r: &Rotation3<f64>) -> String {
    let q = mj_quat(r);
    format!("{:.12} {:.12} {:.12} {:.12}", q[0], q[1], q[2], q[3])
}

fn pose_attrs(p: &Pose64) -> String {
    format!("pos=\"{}\" quat=\"{}\"", v3(&p.translation.vector), quat_str(&p.rotation))
}

/// The rigid motion of a one-DOF joint at `value` in its joint frame.
fn joint_motion(kind: &JointKind, value: f64) -> Pose64 {
    match kind {
        JointKind::Revolute { axis } | JointKind::Continuous { axis } => {
            let a = nalgebra::Unit::new_normalize(Vector3::from(*axis));
            Pose64::from_parts(nalgebra::Translation3::identity(), Rotation3::from_axis_angle(&a, value))
        }
        JointKind::Prismatic { axis } => Pose64::from_parts(nalgebra::Translation3::from(Vector3::from(*axis) * value), Rotation3::identity()),
        JointKind::Fixed | JointKind::Ball => Pose64::identity(),
    }
}

/// Generates the MJCF of `body` with its root at `root_pose` (world frame; used
/// for the root body and the mocap target's initial placement).
pub fn body_mjcf(body: &Embodiment, root_pose: &Pose64) -> Result<BodyMjcf> {
    let m = &body.model;
    if m.kind == BodyKind::Mano || m.joints.iter().any(|j| j.kind == JointKind::Ball) {
        return Err(SimError::in_file(
            &body.path,
            format!(
                "body `{}` is a MANO hand (ball joints): it is kinematic only and is not simulated; use it as the kinematic source (sim::kinematic)",
                m.name
            ),
        ));
    }
    let p = SimParams::of(body);
    let prefix = format!("{}/", m.name);
    let mut out = BodyMjcf { prefix: prefix.clone(), ..Default::default() };
    out.link_bodies = m.links.iter().map(|l| format!("{prefix}{}", l.name)).collect();

    // children of each link, in joint order
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); m.links.len()];
    for (j, joint) in m.joints.iter().enumerate() {
        children[joint.parent_link].push(j);
    }
    let mut mesh_count = 0usize;
    let mut wb = String::new();
    let root_attrs = pose_attrs(root_pose);
    let _ = writeln!(wb, "    <body name=\"{}\" {root_attrs} gravcomp=\"1\">", out.link_bodies[0]);
    if m.layout.base == BaseKind::Floating {
        let fj = format!("{prefix}base");
        let _ = writeln!(wb, "      <freejoint name=\"{fj}\"/>");
        out.base_joint = Some(fj);
    }
    // depth-first emission with an explicit stack of (link, depth, closing)
    #[allow(clippy::too_many_arguments)]
    fn emit(
        body: &Embodiment,
        p: &SimParams,
        out: &mut BodyMjcf,
        children: &[Vec<usize>],
        link: usize,
        depth: usize,
        wb: &mut String,
        mesh_count: &mut usize,
    ) -> Result<()> {
        let m = &body.model;
        let ind = "  ".repeat(depth + 3);
        let moving = link != 0 && {
            let j = &m.joints[m.links[link].parent_joint.expect("non-root link")];
            matches!(j.drive, JointDrive::Config { .. } | JointDrive::Mimic { .. }) && j.kind != JointKind::Fixed
        };
        let geoms = &m.links[link].geometry;
        if geoms.is_empty() && (moving || (link == 0 && m.layout.base == BaseKind::Floating)) {
            let _ = writeln!(wb, "{ind}<inertial pos=\"0 0 0\" mass=\"{PLACEHOLDER_MASS_KG}\" diaginertia=\"{PLACEHOLDER_INERTIA} {PLACEHOLDER_INERTIA} {PLACEHOLDER_INERTIA}\"/>");
        }
        for (k, g) in geoms.iter().enumerate() {
            let name = format!("{}/g{k}", out.link_bodies[link]);
            let common = format!(
                "name=\"{name}\" {} contype=\"{BODY_CONTYPE}\" conaffinity=\"{BODY_CONAFFINITY}\" group=\"{BODY_GEOM_GROUP}\" condim=\"{}\" friction=\"{} {} {}\" density=\"{}\"",
                pose_attrs(&g.origin), p.condim, p.friction[0], p.friction[1], p.friction[2], p.density_kg_m3
            );
            match &g.shape {
                Shape::Box { size } => {
                    let _ = writeln!(wb, "{ind}<geom type=\"box\" size=\"{}\" {common}/>", v3(&(size * 0.5)));
                }
                Shape::Cylinder { radius, length } => {
                    let _ = writeln!(wb, "{ind}<geom type=\"cylinder\" size=\"{radius} {}\" {common}/>", length * 0.5);
                }
                Shape::Capsule { radius, length } => {
                    let _ = writeln!(wb, "{ind}<geom type=\"capsule\" size=\"{radius} {}\" {common}/>", length * 0.5);
                }
                Shape::Sphere { radius } => {
                    let _ = writeln!(wb, "{ind}<geom type=\"sphere\" size=\"{radius}\" {common}/>");
                }
                Shape::Mesh(mesh) => {
                    if mesh.triangles.is_empty() {
                        return Err(SimError::in_file(&mesh.source, "mesh has no triangles; expected a closed triangle mesh for a collision geom"));
                    }
                    let mname = format!("{}mesh{}", out.prefix, *mesh_count);
                    *mesh_count += 1;
                    let mut vs = String::new();
                    for v in &mesh.vertices {
                        let _ = write!(vs, "{:.7} {:.7} {:.7} ", v.x, v.y, v.z);
                    }
                    let mut fs = String::new();
                    for t in &mesh.triangles {
                        let _ = write!(fs, "{} {} {} ", t[0], t[1], t[2]);
                    }
                    let _ = writeln!(out.asset, "    <mesh name=\"{mname}\" vertex=\"{}\" face=\"{}\" inertia=\"shell\"/>", vs.trim_end(), fs.trim_end());
                    let _ = writeln!(wb, "{ind}<geom type=\"mesh\" mesh=\"{mname}\" {common}/>");
                }
            }
        }
        for &j in &children[link] {
            let joint = &m.joints[j];
            let child = joint.child_link;
            let (placement, mj_joint) = match (&joint.kind, &joint.drive) {
                (JointKind::Fixed, _) | (_, JointDrive::None) => (joint.origin, None),
                (kind, JointDrive::Locked { value }) => (joint.origin * joint_motion(kind, *value), None),
                (kind, JointDrive::Config { .. }) | (kind, JointDrive::Mimic { .. }) => (joint.origin, Some(kind)),
            };
            let _ = writeln!(wb, "{ind}<body name=\"{}\" {} gravcomp=\"1\">", out.link_bodies[child], pose_attrs(&placement));
            if let Some(kind) = mj_joint {
                let jname = format!("{}{}", out.prefix, joint.name);
                let (ty, axis) = match kind {
                    JointKind::Revolute { axis } | JointKind::Continuous { axis } => ("hinge", axis),
                    JointKind::Prismatic { axis } => ("slide", axis),
                    JointKind::Fixed | JointKind::Ball => unreachable!("handled above"),
                };
                let limited = !matches!(kind, JointKind::Continuous { .. });
                let range = if limited { format!(" range=\"{} {}\"", joint.lower[0], joint.upper[0]) } else { String::new() };
                let _ = writeln!(
                    wb,
                    "{ind}  <joint name=\"{jname}\" type=\"{ty}\" axis=\"{} {} {}\" limited=\"{limited}\"{range} armature=\"{}\"/>",
                    axis[0], axis[1], axis[2], p.joint_armature
                );
                match &joint.drive {
                    JointDrive::Config { offset } => {
                        let force =
                            joint.effort_limit.filter(|e| *e > 0.0).map(|e| format!(" forcelimited=\"true\" forcerange=\"{} {e}\"", -e)).unwrap_or_default();
                        let _ = writeln!(
                            out.actuator,
                            "    <position name=\"{jname}\" joint=\"{jname}\" kp=\"{}\" kv=\"{}\" ctrllimited=\"true\" ctrlrange=\"{} {}\"{force}/>",
                            p.joint_kp, p.joint_kv, joint.lower[0], joint.upper[0]
                        );
                        out.slot_joints.push(SlotJoint { slot: *offset, name: jname.clone() });
                    }
                    JointDrive::Mimic { leader, multiplier, offset, .. } => {
                        let lname = format!("{}{}", out.prefix, m.joints[*leader].name);
                        let _ = writeln!(
                            out.equality,
                            "    <joint name=\"{jname}/mimic\" joint1=\"{jname}\" joint2=\"{lname}\" polycoef=\"{offset} {multiplier} 0 0 0\" solref=\"{MIMIC_TIMECONST_S} 1\"/>"
                        );
                    }
                    _ => unreachable!("only config and mimic joints move"),
                }
            }
            emit(body, p, out, children, child, depth + 1, wb, mesh_count)?;
            let _ = writeln!(wb, "{ind}</body>");
        }
        Ok(())
    }
    emit(body, &p, &mut out, &children, 0, 0, &mut wb, &mut mesh_count)?;
    let _ = writeln!(wb, "    </body>");
    if out.base_joint.is_some() {
        let target = format!("{prefix}base_target");
        let _ = writeln!(wb, "    <body name=\"{target}\" mocap=\"true\" {root_attrs}/>");
        let _ = writeln!(
            out.equality,
            "    <weld name=\"{prefix}base_weld\" body1=\"{target}\" body2=\"{}\" relpose=\"0 0 0 1 0 0 0\" solref=\"{} 1\"/>",
            out.link_bodies[0], p.base_timeconst_s
        );
        out.base_target = Some(target);
    }
    out.slot_joints.sort_by_key(|s| s.slot);
    out.worldbody = wb;
    Ok(out)
}
