//! Contact extraction from source demonstrations (paper appendix A.2.1): which
//! template points of the source body touch the object, aggregated into a fixed
//! set of trajectory-level contact points, then c_t at every frame.
//!
//! O_t, what the object points y are (appendix A.2.1 says "the object point
//! cloud"; [`labels::ContactSource`] chooses):
//! - by default the object's solid geometry in the task scene at the recorded
//!   object state ([`frame_scores_on_geometry`]: y is the surface point nearest
//!   to p, and a template point inside the solid touches it);
//! - or the recorded camera clouds (256 points from two cameras, [`frame_scores`]).
//!   The body hides the object where it touches it, and a pad pressed a
//!   millimetre into the cube sees the cube's points behind its normal: on the
//!   recorded Robotiq picks the pads' inner faces then fall below the threshold
//!   and the extraction selects the pads' sides (normals across the grip, not
//!   facing each other; on the first held-out pick, four side faces).
//!
//! Per frame t and template point r (world position p, outward normal n after FK):
//! - alignment gamma = (y - p).n / (|y - p| + eps) for every object point y;
//! - aligned distance d = sqrt(min_y |p - y| exp(2 (1 - gamma))) (metres inside the root);
//! - contact score s = 2 (1 - sigmoid(10 d)); a candidate when s >= eta = 0.4
//!   (with distances in metres this is an aligned gap of up to 1.9 cm, and of
//!   0.26 mm for a point facing away from the object).
//!
//! Trajectory level:
//! - per frame, connected components of the candidates on the surface graph
//!   ([`crate::geometry::SurfaceGraph`]); K_traj = the mean component count, rounded
//!   and capped at 6. The mean runs over the frames that have at least one
//!   candidate (the appendix says "across the trajectory"; counting the approach
//!   frames without contact would halve K for a pick, so we read it as the
//!   contact frames and say so here);
//! - every index that is a candidate at some frame is pooled; K-means (K_traj
//!   clusters, farthest-point initialisation from the best-scored index, Lloyd
//!   iterations to convergence) in the canonical surface space
//!   ([`crate::geometry::Template::canonical_positions`]);
//! - each cluster's representative: the index with the largest trajectory-summed
//!   thresholded score sum_t s_tr [s_tr >= eta] (ties: the lower index);
//! - fewer than two clusters: two representatives from the one cluster, its two
//!   best-scored indices (the appendix does not say which two). Both lie where the
//!   contact was strongest, so the intent is that one spot. An earlier rule took
//!   the second at least half the cluster's extent away, which on the keyboard
//!   presses was a point of the distal link 1.6 cm above the fingertip: a
//!   decoder that reached both requests exactly laid the stick along the
//!   finger's pad and pressed no key (Oracle keyboard Wuji -> Robotiq+Stick 0%
//!   and -> Allegro 0% with the default recipe's weights and 4 decoder
//!   applications; 75% and 100% with this rule, docs/results/README.md);
//! - a trajectory without any candidate is discarded.

pub mod labels;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::embodiment::model::Pose64;
use crate::embodiment::KinematicModel;
use crate::geometry::surface::QueryShape;
use crate::geometry::{SurfaceGraph, Template};

/// The candidate threshold eta on the contact score (appendix A.2.1).
pub const CONTACT_THRESHOLD: f64 = 0.4;
/// K_max: at most this many trajectory-level contact points (appendix A.2.1).
pub const K_TRAJ_MAX: usize = 6;
/// The weight of the misalignment in the aligned distance, exp(ALIGNMENT_WEIGHT (1 - gamma)) (appendix A.2.1).
pub const ALIGNMENT_WEIGHT: f64 = 2.0;
/// The slope of the sigmoid in the contact score, sigmoid(SCORE_SLOPE d) (appendix A.2.1).
pub const SCORE_SLOPE: f64 = 10.0;
/// epsilon in the alignment term's denominator (metres).
pub const ALIGNMENT_EPS_M: f64 = 1e-9;
/// Lloyd iterations are stopped after this many even if assignments still change.
pub const KMEANS_MAX_ITERATIONS: usize = 100;

/// The contact score s for an aligned distance d (appendix A.2.1).
pub fn score_from_aligned_distance(d: f64) -> f64 {
    2.0 * (1.0 - 1.0 / (1.0 + (-SCORE_SLOPE * d).exp()))
}

/// The largest squared aligned distance d^2 = min_y |p - y| exp(...) whose score reaches
/// the threshold (metres): s >= eta iff 10 d <= ln((2 - eta) / eta).
pub fn candidate_bound_m() -> f64 {
    let d = ((2.0 - CONTACT_THRESHOLD) / CONTACT_THRESHOLD).ln() / SCORE_SLOPE;
    d * d
}

/// Contact scores s_r of every template point at one frame: `points`/`normals`
/// are the template in the world frame (metres; unit outward normals), `cloud`
/// the object-only point cloud (world frame, metres). An empty cloud scores 0.
pub fn frame_scores(points: &[Point3<f64>], normals: &[Vector3<f64>], cloud: &[[f64; 3]]) -> Vec<f64> {
    points
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            // exp(.) >= 1 because gamma <= 1, so an object point no nearer than the
            // best weighted distance so far cannot improve it: exact pruning.
            let mut best = f64::INFINITY;
            for y in cloud {
                let v = Vector3::new(y[0] - p.x, y[1] - p.y, y[2] - p.z);
                let dist = v.norm();
                if dist >= best {
                    continue;
                }
                let gamma = v.dot(n) / (dist + ALIGNMENT_EPS_M);
                let w = dist * (ALIGNMENT_WEIGHT * (1.0 - gamma)).exp();
                if w < best {
                    best = w;
                }
            }
            if best.is_finite() {
                score_from_aligned_distance(best.sqrt())
            } else {
                0.0
            }
        })
        .collect()
}

/// Contact scores of every template point against the object's solid geometry
/// (`shapes`: world-from-shape pose and shape) instead of a sampled cloud: O_t is
/// the whole continuous surface, so y in the aligned distance is the surface point
/// nearest to p. A template point inside the solid touches it: its aligned
/// distance is its depth (gamma = 1). The formula read on a cloud cannot see this
/// case: the object points nearest to a pad pressed 1 mm into a cube lie behind
/// the pad's normal (gamma near -1), so the pad scores below the threshold while
/// the pad's sides, facing the cube's face past the pad's edge, score as contacts.
/// No shape scores 0.
pub fn frame_scores_on_geometry(points: &[Point3<f64>], normals: &[Vector3<f64>], shapes: &[(Pose64, QueryShape)]) -> Vec<f64> {
    let inverse: Vec<Pose64> = shapes.iter().map(|(pose, _)| pose.inverse()).collect();
    points
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            let mut best = f64::INFINITY;
            for ((pose, shape), inv) in shapes.iter().zip(&inverse) {
                let (local, inside) = shape.nearest_surface_point(&(inv * p));
                let y = pose * local;
                let v = y - p;
                let dist = v.norm();
                let w = if inside {
                    dist
                } else {
                    let gamma = v.dot(n) / (dist + ALIGNMENT_EPS_M);
                    dist * (ALIGNMENT_WEIGHT * (1.0 - gamma)).exp()
                };
                best = best.min(w);
            }
            if best.is_finite() {
                score_from_aligned_distance(best.sqrt())
            } else {
                0.0
            }
        })
        .collect()
}

/// How many trajectory-level contact slots K_traj an extraction forms from the
/// per-frame connected components of the candidates (before the cap K_max).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SlotRule {
    /// The paper's rule (appendix A.2.1): the mean component count over the contact frames, rounded.
    #[default]
    Mean,
    /// The largest component count of any frame: a brief contact (a thumb's press of a
    /// few frames) keeps its own slot.
    Max,
    /// Always K_max clusters (fewer only when fewer distinct candidate points exist).
    Kmax,
}

impl SlotRule {
    /// K_traj for a trajectory whose contact frames had `mean` and `max` components.
    pub fn k_traj(self, mean: f64, max: usize) -> usize {
        let k = match self {
            SlotRule::Mean => mean.round() as usize,
            SlotRule::Max => max,
            SlotRule::Kmax => K_TRAJ_MAX,
        };
        k.clamp(1, K_TRAJ_MAX)
    }
    pub fn name(self) -> &'static str {
        match self {
            SlotRule::Mean => "mean",
            SlotRule::Max => "max",
            SlotRule::Kmax => "kmax",
        }
    }
}

/// What a frame's contact scores are measured against.
pub enum ObjectObservation {
    /// An object point cloud (world frame, metres): [`frame_scores`].
    Cloud(Vec<[f64; 3]>),
    /// The object's solid geometry: [`frame_scores_on_geometry`].
    Geometry(Vec<(Pose64, QueryShape)>),
}

/// What one trajectory's extraction found.
#[derive(Debug, Clone, PartialEq)]
pub struct Extraction {
    /// The selected template indices, one per contact slot (2 to 6).
    pub indices: Vec<usize>,
    /// K_traj (before the two-representative fallback).
    pub k_traj: usize,
    /// The mean per-frame component count over the contact frames.
    pub mean_components: f64,
    /// Frames with at least one candidate.
    pub contact_frames: usize,
    /// Distinct candidate indices pooled over the trajectory.
    pub pooled: usize,
    /// True when fewer than two clusters emerged and two representatives came from one.
    pub fallback: bool,
    /// The trajectory-summed thresholded score of each selected index.
    pub summed_scores: Vec<f64>,
}

/// Per-frame scores of a whole trajectory: frame t has the source configuration
/// `qs[t]` and the object observation `objects[t]`. Runs frames in parallel.
pub fn trajectory_scores(template: &Template, model: &KinematicModel, qs: &[Vec<f64>], objects: &[ObjectObservation]) -> Vec<Vec<f64>> {
    qs.par_iter()
        .zip(objects.par_iter())
        .map(|(q, object)| {
            let poses = model.fk_plan::<f64>().poses(q);
            let (p, n) = template.world_all(model, q, &poses);
            match object {
                ObjectObservation::Cloud(cloud) => frame_scores(&p, &n, cloud),
                ObjectObservation::Geometry(shapes) => frame_scores_on_geometry(&p, &n, shapes),
            }
        })
        .collect()
}

/// The trajectory-level contact points from per-frame scores `scores[t][r]`
/// (appendix A.2.1; the rules are in the module docs). `None`: no candidate at
/// any frame (the trajectory is discarded).
pub fn extract(template: &Template, graph: &SurfaceGraph, scores: &[Vec<f64>]) -> Option<Extraction> {
    extract_with(template, graph, scores, None)
}

/// [`extract`] with the number of clusters fixed to `slots` instead of K_traj (the
/// w/o-Latent ablation's fixed contact slots, appendix B.2); `None`: K_traj.
pub fn extract_with(template: &Template, graph: &SurfaceGraph, scores: &[Vec<f64>], slots: Option<usize>) -> Option<Extraction> {
    extract_by(template, graph, scores, slots, SlotRule::Mean)
}

/// [`extract_with`] with K_traj formed by `rule` (ignored when `slots` fixes the count).
pub fn extract_by(template: &Template, graph: &SurfaceGraph, scores: &[Vec<f64>], slots: Option<usize>, rule: SlotRule) -> Option<Extraction> {
    let r = template.len();
    let mut max_components = 0usize;
    let mut summed = vec![0.0; r];
    let mut components = 0usize;
    let mut contact_frames = 0usize;
    for s in scores {
        let cand: Vec<usize> = (0..r.min(s.len())).filter(|&i| s[i] >= CONTACT_THRESHOLD).collect();
        if cand.is_empty() {
            continue;
        }
        for &i in &cand {
            summed[i] += s[i];
        }
        let c = graph.components(&cand).len();
        components += c;
        max_components = max_components.max(c);
        contact_frames += 1;
    }
    if contact_frames == 0 {
        return None;
    }
    let mean_components = components as f64 / contact_frames as f64;
    let k_traj = rule.k_traj(mean_components, max_components);
    let pooled: Vec<usize> = (0..r).filter(|&i| summed[i] > 0.0).collect();
    let positions: Vec<Point3<f64>> = pooled.iter().map(|&i| template.canonical_positions[i]).collect();
    let weights: Vec<f64> = pooled.iter().map(|&i| summed[i]).collect();
    let clusters = kmeans(&positions, &weights, slots.unwrap_or(k_traj));
    let best_in = |members: &[usize]| -> usize {
        // Members are positions in `pooled`, ascending; strict > keeps the lower index on ties.
        let mut b = members[0];
        for &m in members {
            if weights[m] > weights[b] {
                b = m;
            }
        }
        b
    };
    let mut reps: Vec<usize> = clusters.iter().map(|c| pooled[best_in(c)]).collect();
    let fallback = clusters.len() < 2;
    if fallback {
        let members = &clusters[0];
        let first = best_in(members);
        let others: Vec<usize> = members.iter().copied().filter(|&m| m != first).collect();
        let second = if others.is_empty() { first } else { best_in(&others) };
        reps = vec![pooled[first], pooled[second]];
    } else {
        reps.sort_unstable();
    }
    // Fixed slots and fewer clusters than slots (fewer distinct pooled points):
    // the best-scored remaining pooled indices fill the rest, repeating when none is left.
    if let Some(k) = slots {
        let mut rest: Vec<usize> = (0..pooled.len()).filter(|&m| !reps.contains(&pooled[m])).collect();
        rest.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]).then(a.cmp(&b)));
        let mut rest = rest.into_iter();
        while reps.len() < k {
            reps.push(rest.next().map(|m| pooled[m]).unwrap_or(reps[0]));
        }
        reps.truncate(k);
    }
    Some(Extraction {
        summed_scores: reps.iter().map(|&i| summed[i]).collect(),
        indices: reps,
        k_traj,
        mean_components,
        contact_frames,
        pooled: pooled.len(),
        fallback,
    })
}

/// K-means of `points` into at most `k` clusters: farthest-point initialisation
/// starting from the point of largest `weight`, then Lloyd iterations (unweighted
/// means) until the assignment stops changing. Returns the non-empty clusters as
/// ascending member lists, ordered by their smallest member.
pub fn kmeans(points: &[Point3<f64>], weights: &[f64], k: usize) -> Vec<Vec<usize>> {
    let n = points.len();
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let k = k.min(n);
    let mut start = 0;
    for i in 1..n {
        if weights[i] > weights[start] {
            start = i;
        }
    }
    let mut centres = vec![points[start]];
    let mut nearest: Vec<f64> = points.iter().map(|p| (p - points[start]).norm_squared()).collect();
    while centres.len() < k {
        let mut far = 0;
        for i in 1..n {
            if nearest[i] > nearest[far] {
                far = i;
            }
        }
        if nearest[far] == 0.0 {
            break; // fewer distinct positions than k
        }
        centres.push(points[far]);
        for i in 0..n {
            nearest[i] = nearest[i].min((points[i] - points[far]).norm_squared());
        }
    }
    let assign = |centres: &[Point3<f64>]| -> Vec<usize> {
        points
            .iter()
            .map(|p| {
                let mut b = 0;
                for (c, centre) in centres.iter().enumerate() {
                    if (p - centre).norm_squared() < (p - centres[b]).norm_squared() {
                        b = c;
                    }
                }
                b
            })
            .collect()
    };
    let mut labels = assign(&centres);
    for _ in 0..KMEANS_MAX_ITERATIONS {
        for (c, centre) in centres.iter_mut().enumerate() {
            let (mut sum, mut count) = (Vector3::zeros(), 0usize);
            for i in 0..n {
                if labels[i] == c {
                    sum += points[i].coords;
                    count += 1;
                }
            }
            if count > 0 {
                *centre = Point3::from(sum / count as f64);
            }
        }
        let next = assign(&centres);
        if next == labels {
            break;
        }
        labels = next;
    }
    let mut clusters: Vec<Vec<usize>> = vec![Vec::new(); centres.len()];
    for (i, &l) in labels.iter().enumerate() {
        clusters[l].push(i);
    }
    clusters.retain(|c| !c.is_empty());
    clusters.sort_by_key(|c| c[0]);
    clusters
}

/// c_t: the selected template points at configuration `q` in the world frame,
/// each as (position in metres, unit outward normal).
pub fn contacts_at(template: &Template, model: &KinematicModel, q: &[f64], indices: &[usize]) -> Vec<[f64; 6]> {
    let poses = model.fk_plan::<f64>().poses(q);
    let skin = template.skin_state(model, q, &poses);
    indices
        .iter()
        .map(|&i| {
            let (p, n) = template.world_point(model, &poses, skin.as_ref(), i);
            [p.x, p.y, p.z, n.x, n.y, n.z]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn score_matches_the_formula_and_the_threshold_bound() {
        // s(0) = 2 (1 - 1/2) = 1; the bound is where s crosses eta.
        assert!((score_from_aligned_distance(0.0) - 1.0).abs() < 1e-12);
        let d = candidate_bound_m().sqrt();
        assert!((score_from_aligned_distance(d) - CONTACT_THRESHOLD).abs() < 1e-9);
        assert!(score_from_aligned_distance(d * 0.99) > CONTACT_THRESHOLD);
        assert!(score_from_aligned_distance(d * 1.01) < CONTACT_THRESHOLD);
    }

    #[test]
    fn frame_scores_prefer_facing_points_and_match_brute_force() {
        // A surface point at the origin with its normal along +z; the object 5 mm above (facing) or below (behind).
        let p = [Point3::origin(), Point3::origin()];
        let n = [Vector3::z(), -Vector3::z()];
        let cloud = vec![[0.0, 0.0, 0.005], [0.03, 0.0, 0.02]];
        let s = frame_scores(&p, &n, &cloud);
        // Facing: gamma = 1, d = sqrt(0.005).
        // (epsilon in gamma changes d by about 1e-7 relative)
        assert!((s[0] - score_from_aligned_distance(0.005f64.sqrt())).abs() < 1e-6);
        assert!(s[0] >= CONTACT_THRESHOLD);
        // Behind: the facing-away point's best is exp(4) x 5 mm or the other point's weighted distance.
        let brute = cloud
            .iter()
            .map(|y| {
                let v = Vector3::new(y[0], y[1], y[2]);
                let g = v.dot(&n[1]) / (v.norm() + ALIGNMENT_EPS_M);
                v.norm() * (2.0 * (1.0 - g)).exp()
            })
            .fold(f64::INFINITY, f64::min);
        assert!((s[1] - score_from_aligned_distance(brute.sqrt())).abs() < 1e-12);
        assert!(s[1] < CONTACT_THRESHOLD);
        assert_eq!(frame_scores(&p, &n, &[]), vec![0.0, 0.0]);
    }

    #[test]
    fn geometry_scores_count_pressed_points_and_follow_the_formula_outside() {
        use crate::embodiment::model::Shape;
        // A 5 cm box whose bottom face lies at z = -0.5 mm, and a cylinder (axis z) far away.
        let at = |x: f64, y: f64, z: f64| Pose64::from_parts(nalgebra::Translation3::new(x, y, z), nalgebra::Rotation3::identity());
        let cube = (at(0.0, 0.0, 0.0245), QueryShape::new(&Shape::Box { size: Vector3::new(0.05, 0.05, 0.05) }));
        let can = (at(1.0, 0.0, 0.0), QueryShape::new(&Shape::Cylinder { radius: 0.1, length: 0.2 }));
        let shapes = vec![cube, can];
        let p = [Point3::origin(), Point3::new(0.0, 0.0, -0.0055), Point3::new(0.0, 0.0, -0.0055), Point3::new(0.0, 0.0, -0.3)];
        let n = [-Vector3::z(), Vector3::z(), -Vector3::z(), Vector3::z()];
        let s = frame_scores_on_geometry(&p, &n, &shapes);
        // 0.5 mm inside: touching whatever the normal; the aligned distance is the depth.
        assert!((s[0] - score_from_aligned_distance(0.0005f64.sqrt())).abs() < 1e-6, "{s:?}");
        // 5 mm below, facing the face: gamma = 1, as on a cloud with a point straight above.
        let cloud = frame_scores(&p[1..2], &n[1..2], &[[0.0, 0.0, -0.0005]]);
        assert!((s[1] - cloud[0]).abs() < 1e-6 && s[1] >= CONTACT_THRESHOLD, "{s:?} {cloud:?}");
        // Facing away: gamma = -1, exp(4) x 5 mm, not a candidate; far away: 0 in effect.
        assert!((s[2] - score_from_aligned_distance((0.005 * 4f64.exp()).sqrt())).abs() < 1e-6 && s[2] < CONTACT_THRESHOLD, "{s:?}");
        assert!(s[3] < 0.05, "{s:?}");
        assert_eq!(frame_scores_on_geometry(&p, &n, &[]), vec![0.0; 4]);
    }

    #[test]
    fn nearest_surface_points_of_cylinders_keep_the_z_axis() {
        use crate::embodiment::model::Shape;
        let can = QueryShape::new(&Shape::Cylinder { radius: 0.1, length: 0.2 });
        let cases = [
            (Point3::new(0.0, 0.0, 1.0), Point3::new(0.0, 0.0, 0.1), false),
            (Point3::new(0.0, 0.0, -1.0), Point3::new(0.0, 0.0, -0.1), false),
            (Point3::new(0.0, 0.05, 0.0), Point3::new(0.0, 0.1, 0.0), true),
            (Point3::new(0.0, -0.3, 0.05), Point3::new(0.0, -0.1, 0.05), false),
        ];
        for (p, want, inside) in cases {
            let (got, is_in) = can.nearest_surface_point(&p);
            assert!((got - want).norm() < 1e-6 && is_in == inside, "{p:?}: {got:?} {is_in}");
        }
    }

    #[test]
    fn slot_rules_count_the_mean_the_largest_or_k_max_components() {
        // A pick whose contact frames had 2, 2, 2 and (briefly) 4 components.
        let (mean, max) = (2.5_f64, 4);
        assert_eq!(SlotRule::Mean.k_traj(mean, max), 3, "the paper's rule rounds the mean");
        assert_eq!(SlotRule::Mean.k_traj(2.4, max), 2);
        assert_eq!(SlotRule::Max.k_traj(mean, max), 4, "a brief contact keeps its slot");
        assert_eq!(SlotRule::Kmax.k_traj(mean, max), K_TRAJ_MAX);
        // Capped at K_max and at least one cluster.
        assert_eq!(SlotRule::Max.k_traj(9.0, 9), K_TRAJ_MAX);
        assert_eq!(SlotRule::Mean.k_traj(0.2, 1), 1);
    }

    #[test]
    fn kmeans_separates_two_blobs_and_is_deterministic() {
        let mut pts = Vec::new();
        for i in 0..10 {
            pts.push(Point3::new(0.001 * i as f64, 0.0, 0.0));
            pts.push(Point3::new(0.1 + 0.001 * i as f64, 0.0, 0.0));
        }
        let w = vec![1.0; pts.len()];
        let c = kmeans(&pts, &w, 2);
        assert_eq!(c.len(), 2);
        assert!(c[0].iter().all(|&i| i % 2 == 0) && c[1].iter().all(|&i| i % 2 == 1), "{c:?}");
        assert_eq!(c, kmeans(&pts, &w, 2));
        // More clusters than distinct positions: as many as there are.
        let same = vec![Point3::origin(); 4];
        assert_eq!(kmeans(&same, &[1.0; 4], 3).len(), 1);
    }
}
