//! Contact extraction (paper appendix A.2.1) on constructed cases and on real
//! recorded demonstrations: a two-finger pinch gives two clusters at the pads,
//! a contact-free trajectory is discarded, one touched pad takes the fallback.

use std::path::{Path, PathBuf};

use kite_core::contact::labels::{episode_observations, ContactSource};
use kite_core::contact::{contacts_at, extract, trajectory_scores, Extraction, ObjectObservation, CONTACT_THRESHOLD};
use kite_core::embodiment::Embodiment;
use kite_core::geometry::{default_cache_dir, SurfaceGraph, Template};
use kite_core::sim::demos::{read_demos, record};
use kite_core::sim::kinematic::ObjectScene;
use kite_core::sim::Task;
use nalgebra::Vector3;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

struct Gripper {
    body: Embodiment,
    template: Template,
    graph: SurfaceGraph,
}

fn gripper() -> Gripper {
    let body = Embodiment::load(root().join("embodiments/robotiq_2f85.yaml")).unwrap();
    let (template, _) = Template::load_or_build(&body, &default_cache_dir()).unwrap();
    let graph = SurfaceGraph::build(&template, &body.model);
    Gripper { body, template, graph }
}

fn link_of(g: &Gripper, i: usize) -> &str {
    &g.body.model.links[g.template.points[i].link].name
}

/// The gripper half closed at the identity base.
fn half_closed(g: &Gripper) -> Vec<f64> {
    let mut q = g.template.canonical_q.clone();
    let layout = &g.body.model.layout;
    let s = layout.slots.iter().position(|s| s.joint.is_some()).unwrap();
    q[s] = 0.5 * (layout.slots[s].lower + layout.slots[s].upper);
    q
}

/// Radius of the patch a small pinched object touches on each pad (metres).
const PATCH_RADIUS_M: f64 = 0.006;

/// A small object pinched at the given pads at `q`: its surface 1 mm in front of
/// the pads' inner faces (the template points of those links whose normals face
/// the other pad) within [`PATCH_RADIUS_M`] of each face's centre.
fn object_at_pads(g: &Gripper, q: &[f64], pads: &[&str]) -> Vec<[f64; 3]> {
    object_at_pads_curved(g, q, pads, 0.0)
}

/// [`object_at_pads`] with the surface receding from each face's centre: a point
/// `r` metres from the centre is 1 mm + `slope` r in front of its template point,
/// so the contact scores fall from the centre outwards.
fn object_at_pads_curved(g: &Gripper, q: &[f64], pads: &[&str], slope: f64) -> Vec<[f64; 3]> {
    let poses = g.body.model.fk_plan::<f64>().poses(q);
    let (p, n) = g.template.world_all(&g.body.model, q, &poses);
    let centre = |name: &str| {
        let idx: Vec<usize> = (0..p.len()).filter(|&i| link_of(g, i) == name).collect();
        idx.iter().map(|&i| p[i].coords).sum::<Vector3<f64>>() / idx.len() as f64
    };
    let (l, r) = (centre("left_pad"), centre("right_pad"));
    let mut cloud = Vec::new();
    for &pad in pads {
        let towards = if pad == "left_pad" { (r - l).normalize() } else { (l - r).normalize() };
        let face: Vec<usize> = (0..p.len()).filter(|&i| link_of(g, i) == pad && n[i].dot(&towards) > 0.9).collect();
        let mid = face.iter().map(|&i| p[i].coords).sum::<Vector3<f64>>() / face.len() as f64;
        for &i in &face {
            let r = (p[i].coords - mid).norm();
            if r <= PATCH_RADIUS_M {
                let y = p[i] + n[i] * (0.001 + slope * r);
                cloud.push([y.x, y.y, y.z]);
            }
        }
    }
    assert!(cloud.len() >= 4, "constructed object has {} points", cloud.len());
    cloud
}

fn run(g: &Gripper, q: &[f64], clouds: Vec<Vec<[f64; 3]>>) -> Option<Extraction> {
    let qs = vec![q.to_vec(); clouds.len()];
    let objects: Vec<ObjectObservation> = clouds.into_iter().map(ObjectObservation::Cloud).collect();
    let scores = trajectory_scores(&g.template, &g.body.model, &qs, &objects);
    extract(&g.template, &g.graph, &scores)
}

#[test]
fn a_two_finger_pinch_gives_two_clusters_at_the_pads() {
    let g = gripper();
    let q = half_closed(&g);
    let cloud = object_at_pads(&g, &q, &["left_pad", "right_pad"]);
    // Two approach frames without the object in reach, then three in contact.
    let far: Vec<[f64; 3]> = cloud.iter().map(|y| [y[0], y[1], y[2] + 0.5]).collect();
    let x = run(&g, &q, vec![far.clone(), far, cloud.clone(), cloud.clone(), cloud]).expect("contact found");
    assert_eq!(x.k_traj, 2, "{x:?}");
    assert!(!x.fallback);
    assert_eq!(x.contact_frames, 3);
    let mut links: Vec<&str> = x.indices.iter().map(|&i| link_of(&g, i)).collect();
    links.sort();
    assert_eq!(links, ["left_pad", "right_pad"], "{x:?}");
    // c_t is FK of the selected points: on the pads, their normals facing each other.
    let c = contacts_at(&g.template, &g.body.model, &q, &x.indices);
    let n0 = Vector3::new(c[0][3], c[0][4], c[0][5]);
    let n1 = Vector3::new(c[1][3], c[1][4], c[1][5]);
    assert!(n0.dot(&n1) < -0.8, "pad normals {n0:?} {n1:?}");
    assert!((n0.norm() - 1.0).abs() < 1e-9);
}

#[test]
fn a_contact_free_trajectory_is_discarded() {
    let g = gripper();
    let q = half_closed(&g);
    let far: Vec<[f64; 3]> = object_at_pads(&g, &q, &["left_pad"]).iter().map(|y| [y[0] + 0.3, y[1], y[2]]).collect();
    assert!(run(&g, &q, vec![far.clone(), far, Vec::new()]).is_none());
}

#[test]
fn one_touched_pad_takes_the_two_representative_fallback() {
    let g = gripper();
    let q = half_closed(&g);
    // The surface recedes from the patch's centre (1 mm there, 4 mm at its rim), so the
    // scores have one order.
    let cloud = object_at_pads_curved(&g, &q, &["left_pad"], 0.5);
    let x = run(&g, &q, vec![cloud.clone(), cloud.clone()]).expect("contact found");
    assert_eq!(x.k_traj, 1);
    assert!(x.fallback);
    assert_eq!(x.indices.len(), 2);
    assert_ne!(x.indices[0], x.indices[1]);
    assert!(x.indices.iter().all(|&i| link_of(&g, i) == "left_pad"), "{x:?}");
    // The two are the cluster's two best-scored indices (trajectory-summed thresholded
    // scores, ties to the lower index), so both lie on the touched patch.
    let qs = vec![q.clone(); 2];
    let objects = vec![ObjectObservation::Cloud(cloud.clone()), ObjectObservation::Cloud(cloud)];
    let scores = trajectory_scores(&g.template, &g.body.model, &qs, &objects);
    let summed: Vec<f64> = (0..g.template.len()).map(|r| scores.iter().map(|s| if s[r] >= CONTACT_THRESHOLD { s[r] } else { 0.0 }).sum()).collect();
    let mut order: Vec<usize> = (0..summed.len()).filter(|&r| summed[r] > 0.0).collect();
    order.sort_by(|&a, &b| summed[b].total_cmp(&summed[a]).then(a.cmp(&b)));
    assert_eq!(x.indices, order[..2], "selected {:?}, scores {:?}", x.indices, order.iter().take(4).map(|&r| summed[r]).collect::<Vec<_>>());
    assert!(summed[order[1]] > summed[order[2]], "the constructed scores tie: {:?}", order.iter().take(4).map(|&r| summed[r]).collect::<Vec<_>>());
}

#[test]
fn recorded_robotiq_picks_contact_the_object_with_both_fingers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cube.mcap");
    let task_path = root().join("tasks/cube_pick.yaml");
    let stats = record(&task_path, "robotiq_2f85", 2, 5, kite_core::sim::demos::DemoEnd::Script, &out, None, &mut |_, _, _| {}).unwrap();
    assert_eq!(stats.successes, 2);
    let demos = read_demos(&out).unwrap();
    assert_eq!((demos.task.as_str(), demos.source.as_str(), demos.episodes.len()), ("cube_pick", "robotiq_2f85", 2));
    let g = gripper();
    let mut scene = ObjectScene::new(&Task::load(&task_path).unwrap()).unwrap();
    for ep in &demos.episodes {
        assert!(ep.success);
        assert!(ep.frames.iter().all(|f| f.cloud.len() == 256 && f.q.len() == g.body.model.layout.dim() && f.object.is_some()));
        let qs: Vec<Vec<f64>> = ep.frames.iter().map(|f| f.q.clone()).collect();
        for source in [ContactSource::Camera, ContactSource::Geometry] {
            let objects = episode_observations(ep, source, Some(&mut scene)).unwrap();
            let scores = trajectory_scores(&g.template, &g.body.model, &qs, &objects);
            let x = extract(&g.template, &g.graph, &scores).expect("the pick touches the cube");
            // No contact before the fingers close, contact while holding.
            assert!(x.contact_frames < ep.frames.len() && x.contact_frames > 5, "{source:?}: {x:?}");
            assert!(x.indices.len() >= 2, "{source:?}: {x:?}");
            let left = x.indices.iter().any(|&i| link_of(&g, i).starts_with("left"));
            let right = x.indices.iter().any(|&i| link_of(&g, i).starts_with("right"));
            assert!(left && right, "{source:?}: contacts on {:?}", x.indices.iter().map(|&i| link_of(&g, i)).collect::<Vec<_>>());
            if source == ContactSource::Geometry {
                // On the geometry the pinch holds a left and a right pad point whose
                // normals face each other and point at each other's contact (the
                // camera clouds, which the pads hide where they touch, give the
                // pads' sides instead).
                let last = &ep.frames[ep.frames.len() - 1].q;
                let c = contacts_at(&g.template, &g.body.model, last, &x.indices);
                let pn = |k: usize| (Vector3::new(c[k][0], c[k][1], c[k][2]), Vector3::new(c[k][3], c[k][4], c[k][5]));
                let facing = |a: usize, b: usize| {
                    let ((pa, na), (pb, nb)) = (pn(a), pn(b));
                    na.dot(&nb) < -0.9 && (pb - pa).dot(&na) > 0.02 && (pa - pb).dot(&nb) > 0.02
                };
                let pads = |side: &str| (0..x.indices.len()).filter(|&k| link_of(&g, x.indices[k]) == format!("{side}_pad")).collect::<Vec<_>>();
                let pinch = pads("left").iter().any(|&a| pads("right").iter().any(|&b| facing(a, b)));
                assert!(pinch, "no facing pad pair among {:?} (links {:?})", c, x.indices.iter().map(|&i| link_of(&g, i)).collect::<Vec<_>>());
            }
        }
    }
}

#[test]
fn geometry_labelling_needs_the_recorded_object_state() {
    use kite_core::sim::demos::{DemoEpisode, DemoFrame};
    let task = Task::load(root().join("tasks/cube_pick.yaml")).unwrap();
    let mut scene = ObjectScene::new(&task).unwrap();
    let frame = DemoFrame { step: 0, time_s: 0.0, q: vec![0.0; 10], q_target: None, cloud: vec![[0.0; 3]], object: None };
    let ep = DemoEpisode { episode: 3, seed: 7, success: true, frames: vec![frame] };
    let e = episode_observations(&ep, ContactSource::Geometry, Some(&mut scene)).err().expect("no object state").to_string();
    assert!(e.contains("episode 3 step 0") && e.contains("/object/state") && e.contains("--contact-source camera"), "{e}");
    // The camera clouds need no scene and no object state.
    let clouds = episode_observations(&ep, ContactSource::Camera, None).unwrap();
    assert!(matches!(&clouds[..], [ObjectObservation::Cloud(c)] if c.len() == 1));
    // The geometry follows the recorded object: the cube's one box geom sits at its recorded position.
    let mut ep = ep;
    let state = kite_core::sim::ObjectState { pos_m: [0.01, -0.02, 0.03], quat_wxyz: [1.0, 0.0, 0.0, 0.0], joints_m: Vec::new() };
    ep.frames[0].object = Some(state);
    let obs = episode_observations(&ep, ContactSource::Geometry, Some(&mut scene)).unwrap();
    let ObjectObservation::Geometry(shapes) = &obs[0] else { panic!("geometry expected") };
    assert_eq!(shapes.len(), 1);
    let t = shapes[0].0.translation.vector;
    assert!((t - Vector3::new(0.01, -0.02, 0.03)).norm() < 1e-9, "{t:?}");
}
