//! Body tokens (paper appendix A.1.2): `count` points of the template, each
//! with a surface position and an orientation, recomputed by FK at any
//! configuration; the decoder's view of the body.
//!
//! Choice: farthest-point sampling over the template's canonical positions,
//! starting from template point 0, so the tokens spread over the whole body.
//! Orientation: a frame whose z axis is the outward normal and whose x axis is
//! the parent link's x axis projected onto the tangent plane (its y axis when
//! x is nearly normal); for a MANO point, the skin triangle's first edge
//! projected onto the tangent plane. Each token's feature vector is its world
//! position (3, metres) followed by the 6D representation of its frame (6).

use nalgebra::{Matrix3, Point3, Vector3};

use super::template::{farthest_point_sampling, Template};
use crate::embodiment::mano::SkinState;
use crate::embodiment::model::Pose64;
use crate::embodiment::{rotation_to_6d, KinematicModel};

/// Values per token: position (3) + 6D orientation (6).
pub const TOKEN_FEATURES: usize = 9;

#[derive(Debug, Clone)]
pub struct BodyTokens {
    /// Template indices of the tokens.
    pub indices: Vec<usize>,
    /// Token frame in the parent link's frame (rigid points).
    pub local_frames: Vec<Matrix3<f64>>,
}

fn frame(normal: &Vector3<f64>, hint: &Vector3<f64>, fallback: &Vector3<f64>) -> Matrix3<f64> {
    let z = normal.normalize();
    let mut x = hint - z * z.dot(hint);
    if x.norm() < 1e-6 {
        x = fallback - z * z.dot(fallback);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z])
}

impl BodyTokens {
    pub fn choose(template: &Template, count: usize) -> BodyTokens {
        let indices = farthest_point_sampling(&template.canonical_positions, count, &[0]);
        let local_frames = indices.iter().map(|&i| frame(&template.points[i].local_normal, &Vector3::x(), &Vector3::y())).collect();
        BodyTokens { indices, local_frames }
    }

    pub fn len(&self) -> usize {
        self.indices.len()
    }
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// World position and frame of every token at a configuration.
    pub fn world(&self, template: &Template, model: &KinematicModel, poses: &[Pose64], skin: Option<&SkinState>) -> Vec<(Point3<f64>, Matrix3<f64>)> {
        self.indices
            .iter()
            .zip(&self.local_frames)
            .map(|(&i, local)| {
                let (p, n) = template.world_point(model, poses, skin, i);
                match (&template.points[i].skin, skin, &model.skin) {
                    (Some(b), Some(st), Some(s)) => {
                        let v0 = s.vertex(st, b.vertices[0] as usize);
                        let v1 = s.vertex(st, b.vertices[1] as usize);
                        (p, frame(&n, &(v1 - v0), &Vector3::y()))
                    }
                    _ => (p, poses[template.points[i].link].rotation.matrix() * local),
                }
            })
            .collect()
    }

    /// Token features (`count x TOKEN_FEATURES`, row-major) at a configuration.
    pub fn features(&self, template: &Template, model: &KinematicModel, poses: &[Pose64], skin: Option<&SkinState>, out: &mut Vec<f64>) {
        out.clear();
        for (p, r) in self.world(template, model, poses, skin) {
            out.extend_from_slice(&[p.x, p.y, p.z]);
            out.extend_from_slice(&rotation_to_6d(&r));
        }
    }
}
