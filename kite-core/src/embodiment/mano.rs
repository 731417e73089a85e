//! The MANO hand model: its file format (the official `MANO_RIGHT.pkl` keys,
//! read from an `.npz` conversion) and its forward function (shape blend,
//! joint regression, pose blend, chained rigid transforms, linear blend
//! skinning), implemented from the format's description in
//! `shared/reference/mano-format.md`.
//!
//! As a KITE body, the hand is a tree of 16 links (the MANO joints) joined by
//! ball joints whose axis-angle values are the MANO pose; the floating base is
//! the wrist (its rotation is MANO's global orientation and its translation the
//! wrist joint's world position). The skin's vertices ride on the links by
//! linear blend skinning ([`ManoSkin::vertices`]).

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Point3, Rotation3, Translation3, Vector3};

use super::error::{EmbodimentError, Result};
use super::model::{JointKind, Pose64};
use super::tree::{RawJoint, RawLink, RawTree};
use crate::npz::Npz;

/// MANO joint order: 0 wrist, 1-3 index, 4-6 middle, 7-9 pinky, 10-12 ring, 13-15 thumb.
pub const MANO_JOINT_NAMES: [&str; 16] = [
    "wrist", "index1", "index2", "index3", "middle1", "middle2", "middle3", "pinky1", "pinky2", "pinky3", "ring1", "ring2", "ring3", "thumb1", "thumb2",
    "thumb3",
];
pub const MANO_JOINTS: usize = 16;
/// Pose-blend features: 15 non-root joints x 9 entries of (R - I).
pub const MANO_POSE_FEATURES: usize = 135;

/// A MANO-format model.
#[derive(Debug, Clone)]
pub struct ManoModel {
    pub v_template: Vec<Vector3<f64>>,
    pub faces: Vec<[u32; 3]>,
    /// 16 x V, row-major.
    pub j_regressor: Vec<f64>,
    pub parents: [Option<usize>; MANO_JOINTS],
    /// V x 16, row-major.
    pub weights: Vec<f64>,
    /// (3V) x 135, row-major (row = 3 * vertex + coordinate).
    pub posedirs: Vec<f64>,
    /// (3V) x n_betas, row-major.
    pub shapedirs: Vec<f64>,
    pub n_betas: usize,
    /// 45 x 45 pose PCA basis (rows = components), when the file has one.
    pub hands_components: Option<Vec<f64>>,
    /// Mean hand pose (45 axis-angle values), zeros when the file has none.
    pub hands_mean: [f64; 45],
}

/// The result of the MANO forward function.
#[derive(Debug, Clone)]
pub struct ManoOutput {
    pub vertices: Vec<Point3<f64>>,
    /// Posed joint positions (metres, world).
    pub joints: Vec<Point3<f64>>,
    /// `world_T_joint_k` (G_k with the translation added).
    pub transforms: Vec<Pose64>,
}

fn mano_err(path: &Path, msg: impl Into<String>) -> EmbodimentError {
    EmbodimentError::new(path, msg)
}

impl ManoModel {
    pub fn n_vertices(&self) -> usize {
        self.v_template.len()
    }

    /// Loads a MANO-format `.npz` (keys as in the official pickle).
    pub fn load_npz(path: &Path) -> Result<Self> {
        let mut z = Npz::open(path).map_err(|m| mano_err(path, m))?;
        let e = |m: String| mano_err(path, format!("{m} (MANO-format model)"));
        let vt = z.require("v_template", &[None, Some(3)]).map_err(e)?;
        let nv = vt.shape[0];
        if nv == 0 {
            return Err(e("array `v_template` is empty".into()));
        }
        let f = z.require("f", &[None, Some(3)]).map_err(e)?;
        let jr = z.require("J_regressor", &[Some(MANO_JOINTS), Some(nv)]).map_err(e)?;
        let kt = z.require("kintree_table", &[Some(2), Some(MANO_JOINTS)]).map_err(e)?;
        let w = z.require("weights", &[Some(nv), Some(MANO_JOINTS)]).map_err(e)?;
        let pd = z.require("posedirs", &[Some(nv), Some(3), Some(MANO_POSE_FEATURES)]).map_err(e)?;
        let sd = z.require("shapedirs", &[Some(nv), Some(3), None]).map_err(e)?;
        let hc = match z.get("hands_components").map_err(e)? {
            Some(a) if a.shape == [45, 45] => Some(a.data),
            Some(a) => return Err(e(format!("array `hands_components` has shape {:?}; expected (45, 45)", a.shape))),
            None => None,
        };
        let mut hands_mean = [0.0; 45];
        if let Some(a) = z.get("hands_mean").map_err(e)? {
            if a.data.len() != 45 {
                return Err(e(format!("array `hands_mean` has {} values; expected 45", a.data.len())));
            }
            hands_mean.copy_from_slice(&a.data);
        }

        let mut faces = Vec::with_capacity(f.shape[0]);
        for t in f.data.chunks(3) {
            if t.iter().any(|&i| i < 0.0 || i as usize >= nv || i.fract() != 0.0) {
                return Err(e(format!("array `f` refers to vertex {t:?}, outside 0..{nv}")));
            }
            faces.push([t[0] as u32, t[1] as u32, t[2] as u32]);
        }
        let mut parents = [None; MANO_JOINTS];
        for k in 0..MANO_JOINTS {
            let p = kt.data[k];
            // The root's parent is stored as 4294967295 (uint32 -1) or -1.
            if p < 0.0 || p >= u32::MAX as f64 {
                if k != 0 {
                    return Err(e(format!("kintree_table: joint {k} has no parent; only joint 0 (the wrist) may be the root")));
                }
                continue;
            }
            let p = p as usize;
            if k == 0 || p >= k {
                return Err(e(format!("kintree_table: joint {k} has parent {p}; expected the wrist as root and parents listed before children")));
            }
            parents[k] = Some(p);
        }
        if parents[0].is_some() {
            return Err(e("kintree_table: joint 0 must be the root".into()));
        }
        for (i, row) in w.data.chunks(MANO_JOINTS).enumerate() {
            let s: f64 = row.iter().sum();
            if (s - 1.0).abs() > 1e-3 || row.iter().any(|v| *v < -1e-9) {
                return Err(e(format!("array `weights` row {i} sums to {s:.6}; skinning weights must be non-negative and sum to 1")));
            }
        }
        Ok(ManoModel {
            v_template: vt.data.chunks(3).map(|c| Vector3::new(c[0], c[1], c[2])).collect(),
            faces,
            j_regressor: jr.data,
            parents,
            weights: w.data,
            posedirs: pd.data,
            n_betas: sd.shape[2],
            shapedirs: sd.data,
            hands_components: hc,
            hands_mean,
        })
    }

    /// `v_template + shapedirs * betas` (betas shorter than the model's are zero-padded).
    pub fn shaped_vertices(&self, betas: &[f64]) -> Vec<Vector3<f64>> {
        assert!(betas.len() <= self.n_betas, "more betas than shape blend shapes");
        let s = self.n_betas;
        self.v_template
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let mut out = *v;
                for c in 0..3 {
                    let row = &self.shapedirs[(3 * i + c) * s..(3 * i + c) * s + s];
                    out[c] += row.iter().zip(betas).map(|(d, b)| d * b).sum::<f64>();
                }
                out
            })
            .collect()
    }

    /// `J_regressor * vertices`.
    pub fn regress_joints(&self, vertices: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let nv = vertices.len();
        (0..MANO_JOINTS)
            .map(|k| {
                let row = &self.j_regressor[k * nv..(k + 1) * nv];
                row.iter().zip(vertices).fold(Vector3::zeros(), |acc, (w, v)| acc + v * *w)
            })
            .collect()
    }

    /// The 45 finger pose values from `k` PCA coefficients; `hands_mean` is added unless `flat_hand_mean`.
    pub fn pose_from_pca(&self, coeffs: &[f64], flat_hand_mean: bool) -> std::result::Result<[f64; 45], String> {
        let basis = self.hands_components.as_ref().ok_or("this MANO model has no `hands_components` (pose PCA basis)")?;
        if coeffs.len() > 45 {
            return Err(format!("{} PCA coefficients; at most 45", coeffs.len()));
        }
        let mut out = if flat_hand_mean { [0.0; 45] } else { self.hands_mean };
        for (c, coef) in coeffs.iter().enumerate() {
            for (o, b) in out.iter_mut().zip(&basis[c * 45..(c + 1) * 45]) {
                *o += coef * b;
            }
        }
        Ok(out)
    }

    /// The MANO forward function. `pose` is the full 48-value axis-angle pose
    /// actually applied (global orientation, then 15 finger joints; add
    /// `hands_mean` beforehand if your convention requires it).
    pub fn forward(&self, pose: &[f64; 48], betas: &[f64], transl: [f64; 3]) -> ManoOutput {
        let shaped = self.shaped_vertices(betas);
        let j = self.regress_joints(&shaped);
        let rot: Vec<Matrix3<f64>> = (0..MANO_JOINTS).map(|k| *Rotation3::new(Vector3::new(pose[3 * k], pose[3 * k + 1], pose[3 * k + 2])).matrix()).collect();
        let t = Vector3::from(transl);
        let mut world: Vec<Pose64> = Vec::with_capacity(MANO_JOINTS);
        for k in 0..MANO_JOINTS {
            let local_t = match self.parents[k] {
                Some(p) => j[k] - j[p],
                None => j[k],
            };
            let local = Pose64::from_parts(Translation3::from(local_t), Rotation3::from_matrix_unchecked(rot[k]));
            world.push(match self.parents[k] {
                Some(p) => world[p] * local,
                None => local,
            });
        }
        for w in world.iter_mut() {
            w.translation.vector += t;
        }
        let vertices = lbs(&shaped, &j, &rot, &world, &self.posedirs, &self.weights);
        ManoOutput { vertices, joints: world.iter().map(|w| Point3::from(w.translation.vector)).collect(), transforms: world }
    }

    /// The kinematic tree of this hand with shape `betas`: 16 links named after
    /// the MANO joints, ball joints with `lower`/`upper` limits per joint (k = 1..15).
    pub(crate) fn tree(&self, path: &Path, betas: &[f64], lower: &[[f64; 3]; 15], upper: &[[f64; 3]; 15]) -> RawTree {
        let j = self.regress_joints(&self.shaped_vertices(betas));
        let links = MANO_JOINT_NAMES.iter().map(|n| RawLink { name: n.to_string(), geometry: Vec::new(), visual: Vec::new() }).collect();
        let joints = (1..MANO_JOINTS)
            .map(|k| {
                let p = self.parents[k].expect("non-root joint has a parent");
                RawJoint {
                    name: MANO_JOINT_NAMES[k].to_string(),
                    kind: JointKind::Ball,
                    parent: MANO_JOINT_NAMES[p].to_string(),
                    child: MANO_JOINT_NAMES[k].to_string(),
                    origin: Pose64::from_parts(Translation3::from(j[k] - j[p]), Rotation3::identity()),
                    lower: lower[k - 1].to_vec(),
                    upper: upper[k - 1].to_vec(),
                    velocity_limit: None,
                    effort_limit: None,
                    mimic: None,
                    locked: None,
                }
            })
            .collect();
        RawTree { name: "mano".into(), file: path.to_path_buf(), links, joints, positions: HashMap::new() }
    }
}

/// Pose blend then linear blend skinning. `world[k]` is `world_T_joint_k`
/// and `joints[k]` the rest joint position, so `A_k = world[k] * [I | -J_k]`.
fn lbs(shaped: &[Vector3<f64>], joints: &[Vector3<f64>], local_rot: &[Matrix3<f64>], world: &[Pose64], posedirs: &[f64], weights: &[f64]) -> Vec<Point3<f64>> {
    let mut feat = [0.0; MANO_POSE_FEATURES];
    for k in 1..MANO_JOINTS {
        let d = local_rot[k] - Matrix3::identity();
        for r in 0..3 {
            for c in 0..3 {
                feat[(k - 1) * 9 + r * 3 + c] = d[(r, c)];
            }
        }
    }
    let a: Vec<(Matrix3<f64>, Vector3<f64>)> = (0..MANO_JOINTS)
        .map(|k| {
            let r = *world[k].rotation.matrix();
            (r, world[k].translation.vector - r * joints[k])
        })
        .collect();
    shaped
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut p = *v;
            for c in 0..3 {
                let row = &posedirs[(3 * i + c) * MANO_POSE_FEATURES..(3 * i + c + 1) * MANO_POSE_FEATURES];
                p[c] += row.iter().zip(&feat).map(|(d, f)| d * f).sum::<f64>();
            }
            let w = &weights[i * MANO_JOINTS..(i + 1) * MANO_JOINTS];
            let mut out = Vector3::zeros();
            for k in 0..MANO_JOINTS {
                if w[k] != 0.0 {
                    out += (a[k].0 * p + a[k].1) * w[k];
                }
            }
            Point3::from(out)
        })
        .collect()
}

/// The skin of a MANO body with its shape fixed: what later stages need to
/// put surface points on the hand at any configuration.
#[derive(Debug, Clone)]
pub struct ManoSkin {
    pub shaped: Vec<Vector3<f64>>,
    /// Rest joint positions (MANO model frame).
    pub joints: Vec<Vector3<f64>>,
    pub faces: Vec<[u32; 3]>,
    pub weights: Vec<f64>,
    pub posedirs: Vec<f64>,
    /// MANO joint k -> index of its link in the kinematic model.
    pub link_of_joint: [usize; MANO_JOINTS],
    /// MANO joint k (1..15) -> configuration offset of its three axis-angle values.
    pub slot_of_joint: [usize; MANO_JOINTS],
}

impl ManoSkin {
    pub(crate) fn new(model: &ManoModel, betas: &[f64]) -> Self {
        let shaped = model.shaped_vertices(betas);
        let joints = model.regress_joints(&shaped);
        ManoSkin {
            shaped,
            joints,
            faces: model.faces.clone(),
            weights: model.weights.clone(),
            posedirs: model.posedirs.clone(),
            link_of_joint: [0; MANO_JOINTS],
            slot_of_joint: [0; MANO_JOINTS],
        }
    }

    /// The per-configuration part of skinning (pose-blend features and the
    /// joint transforms `A_k`), shared by every vertex evaluated at `q`.
    pub fn state(&self, q: &[f64], link_poses: &[Pose64]) -> SkinState {
        let mut feat = [0.0; MANO_POSE_FEATURES];
        for k in 1..MANO_JOINTS {
            let o = self.slot_of_joint[k];
            let d = Rotation3::new(Vector3::new(q[o], q[o + 1], q[o + 2])).matrix() - Matrix3::identity();
            for r in 0..3 {
                for c in 0..3 {
                    feat[(k - 1) * 9 + r * 3 + c] = d[(r, c)];
                }
            }
        }
        let a = std::array::from_fn(|k| {
            let w = link_poses[self.link_of_joint[k]];
            let r = *w.rotation.matrix();
            (r, w.translation.vector - r * self.joints[k])
        });
        SkinState { feat, a }
    }

    /// One skinned vertex (world frame, metres).
    #[inline]
    pub fn vertex(&self, st: &SkinState, i: usize) -> Point3<f64> {
        let mut p = self.shaped[i];
        for c in 0..3 {
            let row = &self.posedirs[(3 * i + c) * MANO_POSE_FEATURES..(3 * i + c + 1) * MANO_POSE_FEATURES];
            p[c] += row.iter().zip(&st.feat).map(|(d, f)| d * f).sum::<f64>();
        }
        let w = &self.weights[i * MANO_JOINTS..(i + 1) * MANO_JOINTS];
        let mut out = Vector3::zeros();
        for k in 0..MANO_JOINTS {
            if w[k] != 0.0 {
                out += (st.a[k].0 * p + st.a[k].1) * w[k];
            }
        }
        Point3::from(out)
    }

    /// Skin vertices (world frame, metres) at configuration `q`, given that
    /// configuration's link poses from FK.
    pub fn vertices(&self, q: &[f64], link_poses: &[Pose64]) -> Vec<Point3<f64>> {
        let st = self.state(q, link_poses);
        (0..self.shaped.len()).map(|i| self.vertex(&st, i)).collect()
    }

    /// Skinning weight of joint `k` on vertex `i`.
    pub fn weight(&self, i: usize, k: usize) -> f64 {
        self.weights[i * MANO_JOINTS + k]
    }
}

/// See [`ManoSkin::state`].
#[derive(Debug, Clone)]
pub struct SkinState {
    feat: [f64; MANO_POSE_FEATURES],
    a: [(Matrix3<f64>, Vector3<f64>); MANO_JOINTS],
}
