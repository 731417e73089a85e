//! The kinematic model every later stage works on: a tree of links joined by
//! joints, a configuration layout, limits, collision geometry per link, and the
//! joint-to-affected-links relation that defines the appendix's joint mask
//! (paper appendix A.1.1, "Joint mask definition").
//!
//! Frames and units: every pose is `parent_T_child` (it maps child-frame
//! coordinates to parent-frame coordinates), lengths are metres, angles radians.
//! The world frame is the frame the floating base pose is expressed in.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{IsometryMatrix3, Point3, Vector3};
use serde::Serialize;

use super::mano::ManoSkin;

/// A rigid transform `a_T_b` in f64 (metres).
pub type Pose64 = IsometryMatrix3<f64>;

/// How the body's root link is attached to the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseKind {
    /// The root link is the world frame (identity pose).
    Fixed,
    /// The root link's pose is part of the configuration: 3 translation values
    /// (metres, world frame) followed by the continuous 6D rotation
    /// representation (the first two columns of the rotation matrix, Zhou et al.
    /// 2019), which is fit for regression because it has no discontinuity.
    Floating,
}

/// Number of configuration values the floating base takes: translation (3) + 6D rotation (6).
pub const FLOATING_BASE_DOF: usize = 9;

/// What a joint does to its child link, expressed in the joint frame
/// (the frame given by the joint's `origin`, relative to the parent link).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum JointKind {
    /// Rigid attachment.
    Fixed,
    /// Rotation by the joint value (radians) about a unit axis.
    Revolute { axis: [f64; 3] },
    /// Revolute without limits; configuration values are taken in [-pi, pi] for sampling.
    Continuous { axis: [f64; 3] },
    /// Translation by the joint value (metres) along a unit axis.
    Prismatic { axis: [f64; 3] },
    /// Three rotational DOF given as an axis-angle vector (radians), as MANO's pose.
    Ball,
}

impl JointKind {
    /// Configuration values this joint takes when it is independent.
    pub fn dof(&self) -> usize {
        match self {
            JointKind::Fixed => 0,
            JointKind::Ball => 3,
            _ => 1,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            JointKind::Fixed => "fixed",
            JointKind::Revolute { .. } => "revolute",
            JointKind::Continuous { .. } => "continuous",
            JointKind::Prismatic { .. } => "prismatic",
            JointKind::Ball => "ball",
        }
    }
}

/// Where a joint's value comes from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "source")]
pub enum JointDrive {
    /// No value (fixed joint).
    None,
    /// Read from the configuration vector starting at `offset` (`dof` values).
    Config { offset: usize },
    /// `value = multiplier * q[leader_offset] + offset`, already resolved through
    /// chains of mimics down to an independent joint.
    Mimic { leader: usize, leader_offset: usize, multiplier: f64, offset: f64 },
    /// A constant value (a joint locked by a composite body).
    Locked { value: f64 },
}

#[derive(Debug, Clone, Serialize)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent_link: usize,
    pub child_link: usize,
    /// `parent_link_T_joint`.
    #[serde(skip)]
    pub origin: Pose64,
    pub drive: JointDrive,
    /// Lower and upper limit per DOF (radians or metres).
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Velocity limit (rad/s or m/s) where the model gives one.
    pub velocity_limit: Option<f64>,
    /// Effort limit (N m or N) where the model gives one.
    pub effort_limit: Option<f64>,
}

/// A triangle mesh in its own frame, already scaled, metres.
#[derive(Debug, Clone)]
pub struct TriMesh {
    pub source: PathBuf,
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Total surface area in m^2.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let a = self.vertices[t[0] as usize];
                let b = self.vertices[t[1] as usize];
                let c = self.vertices[t[2] as usize];
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }
}

/// A geometric primitive or mesh, in the geometry frame (metres).
#[derive(Debug, Clone)]
pub enum Shape {
    /// Full side lengths along x, y, z.
    Box {
        size: Vector3<f64>,
    },
    /// Axis along z, centred on the origin.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// Axis along z; `length` is the distance between the two hemisphere centres.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    Mesh(Arc<TriMesh>),
}

impl Shape {
    pub fn kind_name(&self) -> &'static str {
        match self {
            Shape::Box { .. } => "box",
            Shape::Cylinder { .. } => "cylinder",
            Shape::Capsule { .. } => "capsule",
            Shape::Sphere { .. } => "sphere",
            Shape::Mesh(_) => "mesh",
        }
    }

    /// The radius of a sphere about the geometry's origin that holds the whole shape, metres.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Box { size } => size.norm() / 2.0,
            Shape::Sphere { radius } => *radius,
            Shape::Cylinder { radius, length } => (radius * radius + length * length / 4.0).sqrt(),
            Shape::Capsule { radius, length } => radius + length / 2.0,
            Shape::Mesh(m) => m.vertices.iter().map(|v| v.coords.norm()).fold(0.0, f64::max),
        }
    }
}

/// Whether a geometry came from `<collision>` or, as a fallback, `<visual>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GeometryRole {
    Collision,
    Visual,
}

#[derive(Debug, Clone)]
pub struct Geometry {
    /// `link_T_geometry`.
    pub origin: Pose64,
    pub shape: Shape,
    pub role: GeometryRole,
}

#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    /// Index of the joint whose child this link is (None for the root).
    pub parent_joint: Option<usize>,
    /// The geometry later stages use for contact: the link's collision
    /// geometry, or its visual geometry when it has no collision element.
    pub geometry: Vec<Geometry>,
    /// The visual geometry, kept for pictures.
    pub visual: Vec<Geometry>,
}

impl Link {
    pub fn parent_link(&self, joints: &[Joint]) -> Option<usize> {
        self.parent_joint.map(|j| joints[j].parent_link)
    }
}

/// One named slot of the configuration vector.
#[derive(Debug, Clone, Serialize)]
pub struct ConfigSlot {
    pub name: String,
    /// Index of the joint this slot drives; None for floating-base slots.
    pub joint: Option<usize>,
    pub lower: f64,
    pub upper: f64,
}

/// The configuration vector layout: `[base translation (3), base 6D rotation (6)]`
/// when the base floats, then the independent joints in the order the model file declares them (ball joints
/// contribute three axis-angle values each). Mimic and locked joints take no slot.
#[derive(Debug, Clone, Serialize)]
pub struct ConfigLayout {
    pub base: BaseKind,
    pub slots: Vec<ConfigSlot>,
}

impl ConfigLayout {
    pub fn dim(&self) -> usize {
        self.slots.len()
    }
    /// Offset of the first joint slot (after the floating base, if any).
    pub fn joint_offset(&self) -> usize {
        match self.base {
            BaseKind::Fixed => 0,
            BaseKind::Floating => FLOATING_BASE_DOF,
        }
    }
    pub fn slot_index(&self, name: &str) -> Option<usize> {
        self.slots.iter().position(|s| s.name == name)
    }
}

/// The family a body was described as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    Urdf,
    Mano,
    Composite,
}

/// A body's kinematic model.
#[derive(Debug, Clone)]
pub struct KinematicModel {
    pub name: String,
    pub kind: BodyKind,
    /// Links in topological order: every link comes after its parent; link 0 is the root.
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    pub layout: ConfigLayout,
    /// `slot_affects[s][l]`: configuration slot `s` moves link `l`. This is the
    /// appendix's joint mask relation: joint j affects link l iff j lies on the
    /// path from the root to l; a mimic joint on that path makes its leader
    /// affect l; every floating-base slot affects every link.
    pub slot_affects: Vec<Vec<bool>>,
    /// MANO skin (vertices that ride with linear blend skinning), when the body is a MANO hand.
    pub skin: Option<Arc<ManoSkin>>,
}

impl KinematicModel {
    pub fn dof(&self) -> usize {
        self.layout.dim()
    }
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Joint indices on the path from the root to `link`, root first.
    pub fn path_joints(&self, link: usize) -> Vec<usize> {
        let mut path = Vec::new();
        let mut l = link;
        while let Some(j) = self.links[l].parent_joint {
            path.push(j);
            l = self.joints[j].parent_link;
        }
        path.reverse();
        path
    }

    /// Configuration slots that joint `j`'s value depends on.
    pub fn joint_slots(&self, j: usize) -> Vec<usize> {
        let joint = &self.joints[j];
        match joint.drive {
            JointDrive::Config { offset } => (offset..offset + joint.kind.dof()).collect(),
            JointDrive::Mimic { leader_offset, .. } => vec![leader_offset],
            JointDrive::None | JointDrive::Locked { .. } => vec![],
        }
    }

    /// Computes `slot_affects` from the tree; called once by every builder.
    pub(crate) fn compute_slot_affects(&mut self) {
        let n_links = self.links.len();
        let dim = self.layout.dim();
        let mut affects = vec![vec![false; n_links]; dim];
        for l in 0..n_links {
            for j in self.path_joints(l) {
                for s in self.joint_slots(j) {
                    affects[s][l] = true;
                }
            }
        }
        if self.layout.base == BaseKind::Floating {
            for row in affects.iter_mut().take(FLOATING_BASE_DOF) {
                row.iter_mut().for_each(|a| *a = true);
            }
        }
        self.slot_affects = affects;
    }

    /// The joint mask of appendix A.1.1: `m[s] = 1` iff slot `s` affects a link in `links`.
    pub fn joint_mask(&self, links: &[usize]) -> Vec<bool> {
        self.slot_affects.iter().map(|row| links.iter().any(|&l| row[l])).collect()
    }

    /// A neutral configuration: base at the origin with identity rotation, every
    /// joint at 0 clamped into its limits.
    pub fn neutral_configuration(&self) -> Vec<f64> {
        let mut q: Vec<f64> = self.layout.slots.iter().map(|s| 0.0f64.clamp(s.lower, s.upper)).collect();
        if self.layout.base == BaseKind::Floating {
            q[..FLOATING_BASE_DOF].copy_from_slice(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        }
        q
    }

    /// Number of geometries of each shape kind, over all links.
    pub fn geometry_counts(&self) -> std::collections::BTreeMap<&'static str, usize> {
        let mut counts = std::collections::BTreeMap::new();
        for l in &self.links {
            for g in &l.geometry {
                *counts.entry(g.shape.kind_name()).or_insert(0) += 1;
            }
        }
        counts
    }
}

/// A rotation drawn uniformly on SO(3) (Shoemake's subgroup algorithm).
pub fn uniform_rotation<R: rand::Rng + ?Sized>(rng: &mut R) -> nalgebra::Rotation3<f64> {
    use std::f64::consts::TAU;
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = nalgebra::Quaternion::new(b * (TAU * u3).cos(), a * (TAU * u2).sin(), a * (TAU * u2).cos(), b * (TAU * u3).sin());
    nalgebra::UnitQuaternion::from_quaternion(q).to_rotation_matrix()
}

impl KinematicModel {
    /// A configuration drawn uniformly within the joint limits; a floating base
    /// gets a translation uniform in `[-base_half_extent, base_half_extent]^3`
    /// (metres) and a rotation uniform on SO(3) (paper appendix A.1.1).
    pub fn sample_configuration<R: rand::Rng + ?Sized>(&self, rng: &mut R, base_half_extent: f64) -> Vec<f64> {
        let mut q = vec![0.0; self.dof()];
        self.sample_configuration_into(rng, base_half_extent, &mut q);
        q
    }

    /// [`Self::sample_configuration`] into `q` (length `dof`).
    pub fn sample_configuration_into<R: rand::Rng + ?Sized>(&self, rng: &mut R, base_half_extent: f64, q: &mut [f64]) {
        let mut start = 0;
        if self.layout.base == BaseKind::Floating {
            for v in q.iter_mut().take(3) {
                *v = rng.random_range(-base_half_extent..=base_half_extent);
            }
            let r = uniform_rotation(rng);
            q[3..FLOATING_BASE_DOF].copy_from_slice(&super::fk::rotation_to_6d(r.matrix()));
            start = FLOATING_BASE_DOF;
        }
        for (v, s) in q[start..].iter_mut().zip(&self.layout.slots[start..]) {
            *v = if s.upper > s.lower { rng.random_range(s.lower..=s.upper) } else { s.lower };
        }
    }
}
