//! FK agrees with an independent implementation (pinocchio 4.1.0, run by
//! scripts/fk_reference.py, results in tests/data/fk_reference/) on 1000 random
//! configurations of every URDF body and of four vendors' hand URDFs as published
//! (installed from PyPI packages by scripts/vendor-assets.sh):
//! max link-position error below 1e-6 m and rotation error below 1e-6 rad in f64.

use std::path::{Path, PathBuf};

use kite_core::embodiment::{rotation_to_6d, Embodiment, FLOATING_BASE_DOF};
use kite_core::npz::Npz;
use nalgebra::Matrix3;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Rotation angle between two rotation matrices, accurate for small angles.
fn rotation_error(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let r = a.transpose() * b;
    let s = 0.5 * ((r[(2, 1)] - r[(1, 2)]).powi(2) + (r[(0, 2)] - r[(2, 0)]).powi(2) + (r[(1, 0)] - r[(0, 1)]).powi(2)).sqrt();
    let c = 0.5 * (r.trace() - 1.0);
    s.atan2(c)
}

struct Errors {
    pos64: f64,
    rot64: f64,
    pos32: f64,
}

fn compare(yaml: &Path, reference: &str) -> Errors {
    let body = Embodiment::load(yaml).unwrap_or_else(|e| panic!("{e}"));
    let model = &body.model;
    let dir = root().join("tests/data/fk_reference");
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{reference}.json"))).unwrap()).unwrap();
    let mut z = Npz::open(&dir.join(format!("{reference}.npz"))).unwrap();
    let jv = z.require("joint_values", &[None, None]).unwrap();
    let bt = z.require("base_translation", &[None, Some(3)]).unwrap();
    let br = z.require("base_rotation", &[None, Some(3), Some(3)]).unwrap();
    let lp = z.require("link_positions", &[None, None, Some(3)]).unwrap();
    let lr = z.require("link_rotations", &[None, None, Some(3), Some(3)]).unwrap();
    let n = jv.shape[0];
    assert!(n >= 1000, "{reference}: {n} reference samples; the bar is 1000");
    let joint_names: Vec<&str> = meta["joint_names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    let link_names: Vec<&str> = meta["link_names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(joint_names.len() + FLOATING_BASE_DOF, model.dof(), "{reference}: independent joints");
    assert_eq!(link_names.len(), model.links.len(), "{reference}: link count");
    let slot: Vec<usize> = joint_names.iter().map(|j| model.layout.slot_index(j).unwrap_or_else(|| panic!("no slot {j}"))).collect();
    let link: Vec<usize> = link_names.iter().map(|l| model.link_index(l).unwrap_or_else(|| panic!("no link {l}"))).collect();
    let nj = joint_names.len();
    let nl = link_names.len();

    let mut qs = Vec::with_capacity(n * model.dof());
    for s in 0..n {
        let mut q = vec![0.0; model.dof()];
        q[..3].copy_from_slice(&bt.data[s * 3..s * 3 + 3]);
        let r = Matrix3::from_row_slice(&br.data[s * 9..s * 9 + 9]);
        q[3..9].copy_from_slice(&rotation_to_6d(&r));
        for (k, &i) in slot.iter().enumerate() {
            q[i] = jv.data[s * nj + k];
        }
        qs.extend(q);
    }
    let plan = model.fk_plan::<f64>();
    let l = plan.n_links();
    let mut out = vec![kite_core::embodiment::Pose::<f64>::identity(); n * l];
    plan.forward_batch_par(&qs, &mut out);
    let plan32 = model.fk_plan::<f32>();
    let qs32: Vec<f32> = qs.iter().map(|&v| v as f32).collect();
    let mut out32 = vec![kite_core::embodiment::Pose::<f32>::identity(); n * l];
    plan32.forward_batch(&qs32, &mut out32);

    let mut e = Errors { pos64: 0.0, rot64: 0.0, pos32: 0.0 };
    for s in 0..n {
        for (k, &li) in link.iter().enumerate() {
            let o = (s * nl + k) * 3;
            let p_ref = nalgebra::Vector3::new(lp.data[o], lp.data[o + 1], lp.data[o + 2]);
            let r_ref = Matrix3::from_row_slice(&lr.data[(s * nl + k) * 9..(s * nl + k) * 9 + 9]);
            let pose = &out[s * l + li];
            e.pos64 = e.pos64.max((pose.translation.vector - p_ref).norm());
            e.rot64 = e.rot64.max(rotation_error(pose.rotation.matrix(), &r_ref));
            let p32 = out32[s * l + li].translation.vector.cast::<f64>();
            e.pos32 = e.pos32.max((p32 - p_ref).norm());
        }
    }
    println!(
        "{reference}: {n} configurations x {nl} links vs {}: max position error {:.3e} m, max rotation error {:.3e} rad (f64); f32 max position error {:.3e} m",
        meta["generator"].as_str().unwrap_or("?"),
        e.pos64,
        e.rot64,
        e.pos32
    );
    assert!(e.pos64 < 1e-6, "{reference}: position error {} m", e.pos64);
    assert!(e.rot64 < 1e-6, "{reference}: rotation error {} rad", e.rot64);
    assert!(e.pos32 < 1e-4, "{reference}: f32 position error {} m", e.pos32);
    e
}

#[test]
fn fk_matches_pinocchio_robotiq_2f85() {
    compare(&root().join("embodiments/robotiq_2f85.yaml"), "robotiq_2f85");
}

#[test]
fn fk_matches_pinocchio_barrett() {
    compare(&root().join("embodiments/barrett.yaml"), "barrett");
}

#[test]
fn fk_matches_pinocchio_allegro() {
    compare(&root().join("embodiments/allegro.yaml"), "allegro");
}

#[test]
fn fk_matches_pinocchio_wuji() {
    compare(&root().join("embodiments/wuji.yaml"), "wuji");
}

#[test]
fn fk_matches_pinocchio_vendor_allegro_with_meshes() {
    let yaml = root().join("tests/data/vendor_allegro.yaml");
    let urdf = root().join(".deps/vendor/example-robot-data/robots/allegro_hand_description/urdf/allegro_right_hand.urdf");
    assert!(urdf.exists(), "the vendor Allegro URDF is missing at {}: run scripts/vendor-assets.sh (the README's test command does)", urdf.display());
    compare(&yaml, "vendor_allegro_right");
    // The vendor's file as published: package:// URIs resolved, every visual STL mesh loaded.
    let body = Embodiment::load(&yaml).unwrap();
    let meshes: usize = body.model.links.iter().map(|l| l.visual.iter().filter(|g| g.shape.kind_name() == "mesh").count()).sum();
    assert_eq!(meshes, 21, "visual meshes of the vendor Allegro");
    let collision: usize = body.model.links.iter().map(|l| l.geometry.len()).sum();
    assert_eq!(collision, 21, "collision geometries (boxes and spheres) of the vendor Allegro");
    for l in &body.model.links {
        for g in &l.visual {
            if let kite_core::embodiment::Shape::Mesh(m) = &g.shape {
                assert!(m.triangles.len() > 10 && m.area() > 1e-5, "{}: mesh {} looks empty", l.name, m.source.display());
            }
        }
    }
}

/// A vendor's body (its YAML in tests/data/) whose URDF scripts/vendor-assets.sh installs.
fn vendor(name: &str, urdf: &str) -> Embodiment {
    let urdf = root().join(urdf);
    assert!(urdf.exists(), "the vendor URDF is missing at {}: run scripts/vendor-assets.sh (the README's test command does)", urdf.display());
    let yaml = root().join(format!("tests/data/{name}.yaml"));
    compare(&yaml, name);
    Embodiment::load(&yaml).unwrap()
}

fn meshes(body: &Embodiment, visual: bool) -> Vec<&kite_core::embodiment::model::TriMesh> {
    body.model
        .links
        .iter()
        .flat_map(|l| if visual { &l.visual } else { &l.geometry })
        .filter_map(|g| if let kite_core::embodiment::Shape::Mesh(m) = &g.shape { Some(m.as_ref()) } else { None })
        .collect()
}

#[test]
fn fk_matches_pinocchio_vendor_f5d6_hand_with_glb_and_obj_meshes() {
    let body = vendor("vendor_f5d6_right", ".deps/vendor/dexmate-urdf/robots/hands/f5d6_hand/f5d6_right.urdf");
    let glb: Vec<_> = meshes(&body, true).into_iter().filter(|m| m.source.extension().is_some_and(|e| e == "glb")).collect();
    assert_eq!(glb.len(), 12, "GLB visual meshes");
    let obj: Vec<_> = meshes(&body, false).into_iter().filter(|m| m.source.extension().is_some_and(|e| e == "obj")).collect();
    assert_eq!(obj.len(), 12, "OBJ collision meshes are the body");
    for m in glb.iter().chain(&obj) {
        assert!(m.triangles.len() > 10 && m.area() > 1e-5, "mesh {} looks empty", m.source.display());
    }
    let mimics = body.model.joints.iter().filter(|j| matches!(j.drive, kite_core::embodiment::JointDrive::Mimic { .. })).count();
    assert_eq!(mimics, 5);
}

#[test]
fn fk_matches_pinocchio_vendor_dexs_gripper() {
    let body = vendor("vendor_dexs_gripper", ".deps/vendor/dexmate-urdf/robots/hands/dexs_gripper/dexs_gripper.urdf");
    assert!(meshes(&body, true).iter().all(|m| m.source.extension().is_some_and(|e| e == "glb")) && !meshes(&body, true).is_empty());
    assert!(!meshes(&body, false).is_empty());
}

#[test]
fn fk_matches_pinocchio_vendor_inspire_hand_with_mimic_joints() {
    let body = vendor("vendor_inspire_right", ".deps/vendor/fourier-robot-descriptions/assets/urdf/inspire_right_hand.urdf");
    let mimics = body.model.joints.iter().filter(|j| matches!(j.drive, kite_core::embodiment::JointDrive::Mimic { .. })).count();
    assert_eq!(mimics, 6);
    assert!(body.warnings.iter().any(|w| w.contains("on a fixed joint, ignored")), "the zero axis of a fixed joint is a warning: {:?}", body.warnings);
    assert!(meshes(&body, false).len() >= 10, "STL meshes by ../ paths");
}
