//! Contact refinement, the decoder's last stage (optional: `model.refine_iterations`).
//!
//! The learnt decoder lands the body a few millimetres from the requested
//! contacts: it sees the body through 32 tokens and the contacts through z's
//! anchors, and it is never told which body points should touch. The
//! refinement finishes the job geometrically, from the same inputs: for every
//! anchor carried by z (the requested contact position and normal, world
//! frame) it picks the body's template point at the decoded q that matches it
//! best (distance, plus a penalty for a normal that disagrees), and, for the
//! anchors within `refine_radius_m` of their match, runs a few damped
//! least-squares iterations ([`crate::ik`]) that bring those points onto the
//! anchors. The point choice is the decoder's own; no ground-truth
//! correspondence is used (unlike the IK reference of `kite eval-decoder`).
//! Only joints that move a matched point move (the same rule as the joint mask
//! of the synthesis, appendix A.1.1); an anchor farther than the radius is left
//! to the learnt decoder. It is not trained through: training and its loss are
//! unchanged.
//!
//! Measured (docs/results/README.md, "Contact refinement"): it brings the
//! held-out contact error of every body to 11-16% of q_init's, and it lowers
//! Oracle-Intent task success on every cell measured. So no shipped recipe
//! turns it on (`recipes/ablations/refined.yaml` does).

use nalgebra::{Point3, Vector3};

use super::data::BodyData;
use super::model::{ANCHOR_FEATURES, POSITION_SCALE_M};
use crate::embodiment::model::Pose64;
use crate::ik::{dls_ik_with_normals, IkOptions};

/// Settings of the refinement (from the recipe's `model:` section).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// DLS iterations (0: no refinement).
    pub iterations: usize,
    /// Anchors farther than this from their best-matching body point are not refined, metres.
    pub radius_m: f64,
    /// Matching cost of a fully opposed normal, as a distance, metres: a point's
    /// cost is |x - a|^2 + (normal_cost_m (1 - n . n_a) / 2)^2.
    pub normal_cost_m: f64,
    /// The refined points are placed this far past their anchors along the
    /// anchor's normal (the body's outward normal at a contact, so toward the
    /// object), metres: a grip depth for a position-controlled body (2 mm
    /// lowered Oracle success further, docs/results/README.md).
    pub press_m: f64,
    /// Weight of the normal residual in the DLS iterations (0: positions only), see [`IkOptions::normal_weight_m`].
    pub normal_weight_m: f64,
}

/// The anchors of `z` (`anchors` of them, the first `anchors * 6` values): world
/// position (metres) and unit direction; exact repeats (the sorted-contact
/// anchors cycle the contacts over the slots) and degenerate directions dropped.
pub fn anchor_targets(z: &[f32], anchors: usize) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let mut seen: Vec<&[f32]> = Vec::new();
    let mut out = Vec::new();
    for a in z.chunks_exact(ANCHOR_FEATURES).take(anchors) {
        if seen.contains(&a) {
            continue;
        }
        seen.push(a);
        let s = POSITION_SCALE_M as f64;
        let p = Point3::new(a[0] as f64 * s, a[1] as f64 * s, a[2] as f64 * s);
        let n = Vector3::new(a[3] as f64, a[4] as f64, a[5] as f64);
        let len = n.norm();
        if p.coords.iter().all(|v| v.is_finite()) && len.is_finite() && len > 1e-6 {
            out.push((p, n / len));
        }
    }
    out
}

/// One decoder application's output `q` refined toward the anchors of `z` (the
/// first `anchors` of them), as `r` says (unchanged without a refinement).
pub fn refine_decoded(data: &BodyData, r: &Refinement, anchors: usize, z: &[f32], q: Vec<f64>) -> Vec<f64> {
    if r.iterations == 0 {
        return q;
    }
    refine(data, &anchor_targets(z, anchors), &q, r)
}

/// q refined toward `targets` (see the module docs); `q` itself when nothing is in reach.
pub fn refine(data: &BodyData, targets: &[(Point3<f64>, Vector3<f64>)], q: &[f64], r: &Refinement) -> Vec<f64> {
    if r.iterations == 0 || targets.is_empty() {
        return q.to_vec();
    }
    let m = &data.body.model;
    let mut poses = vec![Pose64::identity(); data.plan.n_links()];
    data.plan.forward(q, &mut poses);
    let (xs, ns) = data.template.world_all(m, q, &poses);
    let (mut indices, mut goals, mut normals) = (Vec::new(), Vec::new(), Vec::new());
    for (a, na) in targets {
        let mut best = (f64::INFINITY, usize::MAX, f64::INFINITY);
        for (i, (x, n)) in xs.iter().zip(&ns).enumerate() {
            let d2 = (x - a).norm_squared();
            let c = d2 + (r.normal_cost_m * 0.5 * (1.0 - n.dot(na))).powi(2);
            if c < best.0 {
                best = (c, i, d2);
            }
        }
        if best.1 != usize::MAX && best.2.sqrt() <= r.radius_m && !indices.contains(&best.1) {
            indices.push(best.1);
            goals.push(a + na * r.press_m);
            normals.push(*na);
        }
    }
    if indices.is_empty() {
        return q.to_vec();
    }
    let opts = IkOptions { max_iterations: r.iterations, use_normals: r.normal_weight_m > 0.0, normal_weight_m: r.normal_weight_m, ..IkOptions::default() };
    dls_ik_with_normals(m, data.template, q, &indices, &goals, &normals, &opts).q
}
