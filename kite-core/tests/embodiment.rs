//! Kinematic-model behaviour: the joint-mask relation, batching, 6D rotations,
//! composites, mesh formats, and URDF extensions skipped with a warning.

use std::path::{Path, PathBuf};

use kite_core::embodiment::{rotation_from_6d, rotation_to_6d, Embodiment, JointDrive, Pose, Shape};
use nalgebra::Rotation3;
use proptest::prelude::*;
use rand::SeedableRng;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn body(name: &str) -> Embodiment {
    Embodiment::load(root().join(format!("embodiments/{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"))
}

const BODIES: [&str; 6] = ["robotiq_2f85", "barrett", "allegro", "wuji", "robotiq_stick", "human"];

fn pose_bits(p: &Pose<f64>) -> Vec<u64> {
    p.rotation.matrix().iter().chain(p.translation.vector.iter()).map(|v| v.to_bits()).collect()
}

fn pose_distance(a: &Pose<f64>, b: &Pose<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm() + (a.rotation.matrix() - b.rotation.matrix()).norm()
}

/// Moving a slot outside a link's mask never moves that link (bit for bit);
/// moving one inside does, for generic configurations.
fn check_mask(b: &Embodiment, seed: u64, slot: usize, frac: f64) -> Result<(), TestCaseError> {
    let model = &b.model;
    let plan = model.fk_plan::<f64>();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let q = model.sample_configuration(&mut rng, 0.4);
    let s = &model.layout.slots[slot];
    let mut q2 = q.clone();
    if s.lower.is_finite() && s.upper.is_finite() && s.joint.is_some() {
        // Stay inside the limits: move by a fraction of the range toward the far side.
        let range = s.upper - s.lower;
        let step = (0.05 + 0.2 * frac) * range;
        q2[slot] = if q[slot] + step <= s.upper { q[slot] + step } else { q[slot] - step };
    } else {
        q2[slot] += 0.05 + 0.2 * frac;
    }
    let a = plan.poses(&q);
    let c = plan.poses(&q2);
    for l in 0..model.links.len() {
        if model.slot_affects[slot][l] {
            prop_assert!(
                pose_distance(&a[l], &c[l]) > 1e-9,
                "{}: slot {} ({}) is in the mask of link {} but moving it did not move the link",
                model.name,
                slot,
                s.name,
                model.links[l].name
            );
        } else {
            prop_assert_eq!(pose_bits(&a[l]), pose_bits(&c[l]), "{}: slot {} moved link {} outside its mask", model.name, s.name, model.links[l].name);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]
    #[test]
    fn joint_mask_matches_motion(which in 0usize..6, seed in any::<u64>(), slot_pick in 0usize..1000, frac in 0.0f64..1.0) {
        let b = body(BODIES[which]);
        let slot = slot_pick % b.model.dof();
        check_mask(&b, seed, slot, frac)?;
    }
}

#[test]
fn joint_mask_every_slot_of_every_body() {
    for name in BODIES {
        let b = body(name);
        for slot in 0..b.model.dof() {
            check_mask(&b, 7 + slot as u64, slot, 0.5).unwrap();
        }
        // Every joint slot affects at least its own child link; no slot is a no-op.
        for (s, row) in b.model.slot_affects.iter().enumerate() {
            assert!(row.iter().any(|&a| a), "{name}: slot {s} affects no link");
        }
    }
}

#[test]
fn mask_of_a_fingertip_covers_its_chain_only() {
    let b = body("wuji");
    let m = &b.model;
    let tip = m.link_index("right_finger2_tip_link").unwrap();
    let mask = m.joint_mask(&[tip]);
    let on: Vec<&str> = (0..m.dof()).filter(|&s| mask[s]).map(|s| m.layout.slots[s].name.as_str()).collect();
    assert_eq!(
        &on[9..],
        &["right_finger2_joint1", "right_finger2_joint2", "right_finger2_joint3", "right_finger2_joint4"],
        "joint slots that move the index fingertip"
    );
    assert_eq!(on.len(), 13, "9 floating-base slots + 4 finger joints");
    // Mimic joints make their leader affect the follower's links.
    let r = body("robotiq_2f85");
    let pad = r.model.link_index("right_pad").unwrap();
    let mask = r.model.joint_mask(&[pad]);
    assert!(mask[r.model.layout.slot_index("finger_joint").unwrap()], "right pad follows finger_joint through a mimic chain");
}

#[test]
fn serial_and_parallel_batches_are_identical() {
    let b = body("wuji");
    let plan = b.model.fk_plan::<f64>();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let n = 2000;
    let qs: Vec<f64> = (0..n).flat_map(|_| b.model.sample_configuration(&mut rng, 0.4)).collect();
    let l = plan.n_links();
    let mut a = vec![Pose::<f64>::identity(); n * l];
    let mut c = a.clone();
    plan.forward_batch(&qs, &mut a);
    plan.forward_batch_par(&qs, &mut c);
    assert!(a.iter().zip(&c).all(|(x, y)| pose_bits(x) == pose_bits(y)));
    // One configuration at a time gives the same as the batch.
    let single = plan.poses(&qs[b.model.dof() * 17..b.model.dof() * 18]);
    assert!(single.iter().zip(&a[17 * l..18 * l]).all(|(x, y)| pose_bits(x) == pose_bits(y)));
}

#[test]
fn six_d_rotation_round_trips() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..1000 {
        let r = kite_core::embodiment::model::uniform_rotation(&mut rng);
        let back = rotation_from_6d(&rotation_to_6d(r.matrix()));
        assert!((back - r.matrix()).norm() < 1e-12);
        // A scaled, skewed 6D input still gives an orthonormal rotation with det +1.
        let mut v = rotation_to_6d(r.matrix());
        for k in 0..3 {
            v[k] *= 3.0;
            v[3 + k] = 1.7 * v[3 + k] + 0.4 * v[k];
        }
        let m = rotation_from_6d(&v);
        assert!((m.transpose() * m - nalgebra::Matrix3::identity()).norm() < 1e-12);
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        assert!((m - r.matrix()).norm() < 1e-12, "Gram-Schmidt keeps the first column's direction and the plane");
    }
}

#[test]
fn composite_locks_the_gripper_and_carries_the_stick() {
    let stick = body("robotiq_stick");
    let grip = body("robotiq_2f85");
    assert_eq!(stick.model.dof(), 9, "Robotiq+Stick is driven in 6D pose only");
    assert!(stick.model.joints.iter().all(|j| !matches!(j.drive, JointDrive::Config { .. } | JointDrive::Mimic { .. })));
    // With the gripper at the locked value, every shared link has the same pose in both bodies.
    let mut q = grip.model.neutral_configuration();
    q[grip.model.layout.slot_index("finger_joint").unwrap()] = 0.696;
    q[..3].copy_from_slice(&[0.1, -0.2, 0.3]);
    let r = Rotation3::from_euler_angles(0.3, -0.5, 1.1);
    q[3..9].copy_from_slice(&rotation_to_6d(r.matrix()));
    let pg = grip.model.fk_plan::<f64>().poses(&q);
    let ps = stick.model.fk_plan::<f64>().poses(&q[..9]);
    for (i, l) in grip.model.links.iter().enumerate() {
        let j = stick.model.link_index(&l.name).unwrap();
        assert!(pose_distance(&pg[i], &ps[j]) < 1e-12, "link {}", l.name);
    }
    let s = stick.model.link_index("stick").unwrap();
    let base = stick.model.link_index("base_link").unwrap();
    let rel = ps[base].inverse() * ps[s];
    assert!((rel.translation.vector - nalgebra::Vector3::new(0.0, 0.0, 0.11)).norm() < 1e-12);
    assert_eq!(stick.contact_links, vec![s]);
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A unit cube (side 1) as binary STL, ASCII STL, OBJ and COLLADA, authored here.
fn cube_triangles() -> Vec<[[f32; 3]; 3]> {
    let v = |i: usize| [(i & 1) as f32 - 0.5, ((i >> 1) & 1) as f32 - 0.5, ((i >> 2) & 1) as f32 - 0.5];
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    quads.iter().flat_map(|q| [[v(q[0]), v(q[1]), v(q[2])], [v(q[0]), v(q[2]), v(q[3])]]).collect()
}

fn write_meshes(dir: &Path) {
    let tris = cube_triangles();
    let mut bin = vec![0u8; 80];
    bin.extend((tris.len() as u32).to_le_bytes());
    for t in &tris {
        bin.extend([0u8; 12]);
        for p in t {
            for c in p {
                bin.extend(c.to_le_bytes());
            }
        }
        bin.extend([0u8; 2]);
    }
    std::fs::write(dir.join("cube_bin.stl"), bin).unwrap();
    let mut ascii = String::from("solid cube\n");
    for t in &tris {
        ascii += "facet normal 0 0 0\nouter loop\n";
        for p in t {
            ascii += &format!("vertex {} {} {}\n", p[0], p[1], p[2]);
        }
        ascii += "endloop\nendfacet\n";
    }
    ascii += "endsolid cube\n";
    std::fs::write(dir.join("cube_ascii.stl"), ascii).unwrap();
    let mut obj = String::new();
    for t in &tris {
        for p in t {
            obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
        }
    }
    for i in 0..tris.len() {
        obj += &format!("f {} {} {}\n", 3 * i + 1, 3 * i + 2, 3 * i + 3);
    }
    std::fs::write(dir.join("cube.obj"), obj).unwrap();
    let pos: Vec<String> = tris.iter().flatten().flat_map(|p| p.iter().map(|c| c.to_string())).collect();
    let idx: Vec<String> = (0..tris.len() * 3).map(|i| i.to_string()).collect();
    let dae = format!(
        r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="cube" name="cube"><mesh>
      <source id="cube-pos"><float_array id="cube-pos-array" count="{n}">{pos}</float_array>
        <technique_common><accessor source="#cube-pos-array" count="{v}" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
        </accessor></technique_common></source>
      <vertices id="cube-vtx"><input semantic="POSITION" source="#cube-pos"/></vertices>
      <triangles count="{t}"><input semantic="VERTEX" source="#cube-vtx" offset="0"/><p>{idx}</p></triangles>
    </mesh></geometry>
  </library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="n"><instance_geometry url="#cube"/></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>"##,
        n = pos.len(),
        v = tris.len() * 3,
        t = tris.len(),
        pos = pos.join(" "),
        idx = idx.join(" ")
    );
    std::fs::write(dir.join("cube.dae"), dae).unwrap();
}

#[test]
fn meshes_load_in_every_format_with_scale_and_extensions_are_skipped_with_warnings() {
    let dir = tempfile::tempdir().unwrap();
    write_meshes(dir.path());
    std::fs::create_dir_all(dir.path().join("pkgs/my_robot/meshes")).unwrap();
    std::fs::copy(dir.path().join("cube_bin.stl"), dir.path().join("pkgs/my_robot/meshes/cube.stl")).unwrap();
    write(
        dir.path(),
        "robot.urdf",
        r#"<?xml version="1.0"?>
<robot name="meshy" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="base">
    <collision><geometry><mesh filename="cube_bin.stl" scale="0.01 0.02 0.03"/></geometry></collision>
    <collision><origin xyz="0 0 0.1"/><geometry><mesh filename="package://my_robot/meshes/cube.stl"/></geometry></collision>
    <drake:proximity_properties><drake:mu_static value="1"/></drake:proximity_properties>
  </link>
  <link name="a"><visual><geometry><mesh filename="cube_ascii.stl" scale="0.02 0.02 0.02"/></geometry></visual></link>
  <link name="b"><collision><geometry><mesh filename="cube.obj" scale="0.03 0.03 0.03"/></geometry></collision></link>
  <link name="c"><collision><geometry><mesh filename="cube.dae" scale="0.04 0.04 0.04"/></geometry></collision></link>
  <link name="d"><collision><geometry><capsule radius="0.01" length="0.05"/></geometry></collision>
                 <collision><geometry><cylinder radius="0.01" length="0.05"/></geometry></collision></link>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="jb" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1"/></joint>
  <joint name="jc" type="continuous"><parent link="b"/><child link="c"/><axis xyz="0 1 0"/></joint>
  <joint name="jd" type="fixed"><parent link="c"/><child link="d"/></joint>
  <gazebo reference="base"><material>Gazebo/Grey</material></gazebo>
  <xacro:property name="unused" value="1"/>
</robot>"#,
    );
    let yaml = write(dir.path(), "meshy.yaml", "name: meshy\nkind: urdf\nbase: fixed\nurdf:\n  path: robot.urdf\n  packages:\n    my_robot: pkgs/my_robot\n");
    let b = Embodiment::load(&yaml).unwrap_or_else(|e| panic!("{e}"));
    let m = &b.model;
    assert_eq!(m.dof(), 3, "revolute + prismatic + continuous");
    let extent = |link: &str, i: usize| -> [f64; 3] {
        let l = &m.links[m.link_index(link).unwrap()];
        let Shape::Mesh(mesh) = &l.geometry[i].shape else { panic!("{link}: expected a mesh") };
        let mut ext = [0.0f64; 3];
        for k in 0..3 {
            let (lo, hi) = mesh.vertices.iter().fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v[k]), hi.max(v[k])));
            ext[k] = hi - lo;
        }
        ext
    };
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    assert!(close(extent("base", 0), [0.01, 0.02, 0.03]), "binary STL with scale: {:?}", extent("base", 0));
    assert!(close(extent("base", 1), [1.0, 1.0, 1.0]), "package:// mesh");
    assert!(close(extent("a", 0), [0.02; 3]), "ASCII STL (visual fallback): {:?}", extent("a", 0));
    assert!(close(extent("b", 0), [0.03; 3]), "OBJ: {:?}", extent("b", 0));
    assert!(close(extent("c", 0), [0.04; 3]), "DAE: {:?}", extent("c", 0));
    let a = &m.links[m.link_index("a").unwrap()];
    assert_eq!(a.geometry[0].role, kite_core::embodiment::model::GeometryRole::Visual, "visual used when no collision");
    let d = &m.links[m.link_index("d").unwrap()];
    assert_eq!(d.geometry.iter().map(|g| g.shape.kind_name()).collect::<Vec<_>>(), ["capsule", "cylinder"]);
    for l in &m.links {
        for g in &l.geometry {
            if let Shape::Mesh(mesh) = &g.shape {
                assert_eq!(mesh.triangles.len(), 12);
            }
        }
    }
    let w = b.warnings.join("\n");
    assert!(w.contains("drake:proximity_properties"), "warnings: {w}");
    assert!(w.contains("<gazebo>"), "warnings: {w}");
    assert!(w.contains("xacro:property"), "warnings: {w}");
    assert!(w.contains("namespace prefix `drake:`"), "warnings: {w}");
    assert!(w.contains("robot.urdf:"), "warnings name the file: {w}");
}

/// The unit cube as glTF 2.0 pieces: its binary buffer (8 f32 positions, then 36
/// u32 indices) and the JSON that describes it, with one node that scales it by
/// `scale` and moves it by `translation`, the buffer given by `uri` (none: GLB).
fn gltf_cube(uri: Option<&str>, translation: [f32; 3], scale: [f32; 3]) -> (String, Vec<u8>) {
    let v = |i: usize| [(i & 1) as f32 - 0.5, ((i >> 1) & 1) as f32 - 0.5, ((i >> 2) & 1) as f32 - 0.5];
    let quads = [[0u32, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let mut bin = Vec::new();
    for i in 0..8 {
        for c in v(i) {
            bin.extend(c.to_le_bytes());
        }
    }
    for q in quads {
        for i in [q[0], q[1], q[2], q[0], q[2], q[3]] {
            bin.extend(i.to_le_bytes());
        }
    }
    let uri = uri.map(|u| format!(r#","uri":"{u}""#)).unwrap_or_default();
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"children":[1],"translation":[{},{},{}]}},{{"mesh":0,"scale":[{},{},{}]}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
"buffers":[{{"byteLength":{}{uri}}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":96}},{{"buffer":0,"byteOffset":96,"byteLength":144}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":8,"type":"VEC3","min":[-0.5,-0.5,-0.5],"max":[0.5,0.5,0.5]}},
{{"bufferView":1,"componentType":5125,"count":36,"type":"SCALAR"}}]}}"#,
        translation[0],
        translation[1],
        translation[2],
        scale[0],
        scale[1],
        scale[2],
        bin.len()
    );
    (json, bin)
}

/// A GLB container (header, JSON chunk padded with spaces, BIN chunk padded with zeros).
fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(0x4E4F_534Au32.to_le_bytes());
    out.extend(j);
    out.extend((b.len() as u32).to_le_bytes());
    out.extend(0x004E_4942u32.to_le_bytes());
    out.extend(b);
    out
}

fn mesh_bounds(b: &Embodiment, link: &str, i: usize) -> ([f64; 3], [f64; 3], usize) {
    let m = &b.model;
    let l = &m.links[m.link_index(link).unwrap()];
    let Shape::Mesh(mesh) = &l.geometry[i].shape else { panic!("{link}: expected a mesh, got {}", l.geometry[i].shape.kind_name()) };
    let mut lo = [f64::MAX; 3];
    let mut hi = [f64::MIN; 3];
    for v in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (lo, hi, mesh.triangles.len())
}

#[test]
fn gltf_glb_and_obj_in_mixed_face_forms_load_as_vendors_publish_them() {
    use base64::Engine as _;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // GLB: node translation (0.1, 0, 0) over a child scaled (0.02, 0.04, 0.06).
    let (json, bin) = gltf_cube(None, [0.1, 0.0, 0.0], [0.02, 0.04, 0.06]);
    std::fs::write(d.join("cube.glb"), glb(&json, &bin)).unwrap();
    // .gltf with its buffer in a .bin beside it, and with the buffer as a data URI.
    let (json, bin) = gltf_cube(Some("cube.bin"), [0.0, 0.0, 0.2], [0.03, 0.03, 0.03]);
    std::fs::write(d.join("cube_ext.gltf"), json).unwrap();
    std::fs::write(d.join("cube.bin"), &bin).unwrap();
    let uri = format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bin));
    let (json, _) = gltf_cube(Some(&uri), [0.0; 3], [0.05, 0.05, 0.05]);
    std::fs::write(d.join("cube_embedded.gltf"), json).unwrap();
    // OBJ whose faces mix every form common tools write (v, v/vt, v//vn, v/vt/vn), one a quad.
    let mut obj = String::from("# mixed face forms\n");
    for i in 0..8 {
        obj += &format!("v {} {} {}\n", (i & 1) as f64 - 0.5, ((i >> 1) & 1) as f64 - 0.5, ((i >> 2) & 1) as f64 - 0.5);
    }
    obj += "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 -1\nvn 0 0 1\nvn 0 -1 0\nvn 0 1 0\nvn -1 0 0\nvn 1 0 0\n";
    obj += "f 1//1 3//1 4//1\nf 1//1 4//1 2//1\n"; // v//vn
    obj += "f 5/1/2 6/2/2 8/3/2 7/4/2\n"; // v/vt/vn, a quad
    obj += "f 1 2 6\nf 1 6 5\n"; // v
    obj += "f 3/1 7/2 8/3\nf 3/1 8/3 4/4\n"; // v/vt
    obj += "f -8//5 -3//5 -4//5\nf 1/1/5 5//5 7/3/5\n"; // negative indices; forms mixed in one face
    obj += "f 2 4 8\nf 2 8 6\n";
    std::fs::write(d.join("mixed.obj"), obj).unwrap();
    write(
        d,
        "r.urdf",
        r#"<robot name="vendor">
  <link name="a"><collision><geometry><mesh filename="cube.glb"/></geometry></collision></link>
  <link name="b"><collision><geometry><mesh filename="cube_ext.gltf"/></geometry></collision></link>
  <link name="c"><collision><geometry><mesh filename="cube_embedded.gltf"/></geometry></collision></link>
  <link name="e"><collision><geometry><mesh filename="mixed.obj" scale="0.01 0.01 0.01"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>
  <joint name="j3" type="fixed"><parent link="c"/><child link="e"/></joint>
</robot>"#,
    );
    let yaml = write(d, "vendor.yaml", "name: vendor\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n");
    let b = Embodiment::load(&yaml).unwrap_or_else(|e| panic!("{e}"));
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    let (lo, hi, n) = mesh_bounds(&b, "a", 0);
    assert_eq!(n, 12, "GLB triangles");
    assert!(close(lo, [0.09, -0.02, -0.03]) && close(hi, [0.11, 0.02, 0.03]), "GLB with its node transforms: {lo:?} {hi:?}");
    let (lo, hi, n) = mesh_bounds(&b, "b", 0);
    assert_eq!(n, 12);
    assert!(close(lo, [-0.015, -0.015, 0.185]) && close(hi, [0.015, 0.015, 0.215]), "glTF with an external buffer: {lo:?} {hi:?}");
    let (lo, hi, _) = mesh_bounds(&b, "c", 0);
    assert!(close(lo, [-0.025; 3]) && close(hi, [0.025; 3]), "glTF with a data URI: {lo:?} {hi:?}");
    let (lo, hi, n) = mesh_bounds(&b, "e", 0);
    assert_eq!(n, 12, "mixed-form OBJ, the quad triangulated");
    assert!(close(lo, [-0.005; 3]) && close(hi, [0.005; 3]), "OBJ: {lo:?} {hi:?}");
    // The closed cube keeps its volume (1 cm^3 scaled): no face lost or flipped.
    let m = &b.model;
    let l = &m.links[m.link_index("e").unwrap()];
    let Shape::Mesh(mesh) = &l.geometry[0].shape else { unreachable!() };
    let volume: f64 = mesh
        .triangles
        .iter()
        .map(|t| mesh.vertices[t[0] as usize].coords.dot(&mesh.vertices[t[1] as usize].coords.cross(&mesh.vertices[t[2] as usize].coords)) / 6.0)
        .sum();
    assert!((volume.abs() - 1e-6).abs() < 1e-9, "OBJ cube volume {volume}");
}

#[test]
fn a_visual_mesh_that_cannot_be_read_is_a_warning_and_urdf_geometry_chooses_the_body() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_meshes(d);
    std::fs::write(d.join("broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    write(
        d,
        "r.urdf",
        r#"<robot name="r">
  <link name="a">
    <visual><geometry><mesh filename="palm.fbx"/></geometry></visual>
    <visual><geometry><mesh filename="broken.obj"/></geometry></visual>
    <visual><geometry><mesh filename="cube.obj" scale="0.05 0.05 0.05"/></geometry></visual>
    <collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision>
  </link>
  <link name="b"><visual><geometry><mesh filename="cube_bin.stl" scale="0.03 0.03 0.03"/></geometry></visual></link>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#,
    );
    let yaml = write(d, "r.yaml", "name: r\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n");
    let b = Embodiment::load(&yaml).unwrap_or_else(|e| panic!("a bad visual mesh must not stop the body: {e}"));
    let m = &b.model;
    let a = &m.links[m.link_index("a").unwrap()];
    assert_eq!(a.geometry.iter().map(|g| g.shape.kind_name()).collect::<Vec<_>>(), ["box"], "collision geometry is the body");
    let w = b.warnings.join("\n");
    assert!(w.contains("palm.fbx") && w.contains("unsupported format `.fbx`"), "warnings: {w}");
    assert!(w.contains("broken.obj") && w.contains("left out"), "warnings: {w}");
    assert!(w.contains("r.urdf:"), "the warning names where: {w}");
    // `geometry: visual`: the visual meshes are the body; the bad ones are then errors.
    let yaml = write(d, "rv.yaml", "name: rv\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n  geometry: visual\n");
    let e = match Embodiment::load(&yaml) {
        Ok(_) => panic!("a visual body with an unreadable visual mesh is refused"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("palm.fbx") && e.contains("r.urdf:"), "{e}");
    let fixed = std::fs::read_to_string(d.join("r.urdf"))
        .unwrap()
        .replace("<visual><geometry><mesh filename=\"palm.fbx\"/></geometry></visual>", "")
        .replace("<visual><geometry><mesh filename=\"broken.obj\"/></geometry></visual>", "");
    std::fs::write(d.join("r.urdf"), fixed).unwrap();
    let b = Embodiment::load(&yaml).unwrap_or_else(|e| panic!("{e}"));
    let (lo, hi, _) = mesh_bounds(&b, "a", 0);
    assert!((hi[0] - lo[0] - 0.05).abs() < 1e-9, "the visual OBJ is the body: {lo:?} {hi:?}");
    let (lo, hi, _) = mesh_bounds(&b, "b", 0);
    assert!((hi[0] - lo[0] - 0.03).abs() < 1e-9, "a link without collision geometry keeps its visual one: {lo:?} {hi:?}");
    let e = Embodiment::load(write(d, "bad.yaml", "name: rv\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n  geometry: both\n")).err().unwrap().to_string();
    assert!(e.contains("bad.yaml") && e.contains("geometry") && e.contains("collision") && e.contains("visual"), "{e}");
}

#[test]
fn continuous_joint_limits_and_overrides() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "r.urdf",
        r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
  <joint name="spin" type="continuous"><parent link="a"/><child link="b"/></joint>
  <joint name="spin2" type="continuous"><parent link="b"/><child link="c"/></joint></robot>"#,
    );
    let yaml = write(dir.path(), "r.yaml", "name: r\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n  joint_limits:\n    spin2: [-0.5, 0.25]\n");
    let b = Embodiment::load(&yaml).unwrap();
    let s = &b.model.layout.slots;
    assert_eq!((s[0].lower, s[0].upper), (-std::f64::consts::PI, std::f64::consts::PI));
    assert_eq!((s[1].lower, s[1].upper), (-0.5, 0.25));
}
