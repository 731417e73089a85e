//! Surface templates, surface graphs and body tokens of every shipped body.

use std::path::{Path, PathBuf};

use kite_core::embodiment::{Embodiment, Shape};
use kite_core::geometry::surface::QueryShape;
use kite_core::geometry::{BodyTokens, SurfaceGraph, Template};
use nalgebra::Point3;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn body(name: &str) -> Embodiment {
    Embodiment::load(root().join(format!("embodiments/{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"))
}

const RIGID: [&str; 5] = ["robotiq_2f85", "barrett", "allegro", "wuji", "robotiq_stick"];

/// Distance from a link-frame point to the nearest geometry of that link, and
/// the offset test of the normal: p + d n must be outside at distance ~d and
/// p - d n inside (for a solid), with d = 0.2 mm.
fn check_rigid_point(b: &Embodiment, link: usize, p: &Point3<f64>, n: &nalgebra::Vector3<f64>) -> (f64, f64, bool) {
    let l = &b.model.links[link];
    let d = 2e-4;
    let mut best = (f64::INFINITY, 0.0, false);
    for g in &l.geometry {
        let q = QueryShape::new(&g.shape);
        let inv = g.origin.inverse();
        let local = inv * p;
        let dist = q.distance_to_surface(&local);
        if dist < best.0 {
            let out = inv * (p + n * d);
            let inn = inv * (p - n * d);
            // cos(angle between n and the surface normal) ~ distance of the offset point / d.
            let cos = q.distance_to_surface(&out) / d;
            let outward = !q.contains(&out) && (matches!(g.shape, Shape::Mesh(_)) || q.contains(&inn));
            best = (dist, cos, outward);
        }
    }
    best
}

/// The fraction of a link's collision surface not buried inside another
/// geometry of the body at the canonical configuration, by independent sampling.
fn exposed_fraction(b: &Embodiment, link: usize) -> f64 {
    use rand::SeedableRng;
    let m = &b.model;
    let poses = m.fk_plan::<f64>().poses(&m.neutral_configuration());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let others: Vec<(nalgebra::IsometryMatrix3<f64>, QueryShape, usize, usize)> = m
        .links
        .iter()
        .enumerate()
        .flat_map(|(l, lk)| lk.geometry.iter().enumerate().map(move |(gi, g)| (l, gi, g)))
        .map(|(l, gi, g)| ((poses[l] * g.origin).inverse(), QueryShape::new(&g.shape), l, gi))
        .collect();
    let geoms = &m.links[link].geometry;
    let (mut exposed, n) = (0, 4000);
    for i in 0..n {
        let gi = i % geoms.len();
        let (p, _) = kite_core::geometry::surface::sample(&geoms[gi].shape, &mut rng);
        let w = poses[link] * (geoms[gi].origin * p);
        let hidden = others.iter().any(|(inv, q, l, g)| !(*l == link && *g == gi) && q.contains_deeper_than(&(inv * w), 1e-4));
        exposed += (!hidden) as usize;
    }
    exposed as f64 / n as f64
}

#[test]
fn template_points_lie_on_their_link_surface_with_outward_normals() {
    for name in RIGID {
        let b = body(name);
        let t = Template::build(&b, 1024, 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.len(), 1024);
        let (mut max_d, mut min_cos, mut inward) = (0.0f64, 1.0f64, 0);
        for p in &t.points {
            let (d, cos, outward) = check_rigid_point(&b, p.link, &Point3::from(p.local_position), &p.local_normal);
            max_d = max_d.max(d);
            min_cos = min_cos.min(cos);
            inward += (!outward) as usize;
            assert!((p.local_normal.norm() - 1.0).abs() < 1e-9);
        }
        // Every contact-capable link with exposed surface carries points.
        let covered: std::collections::BTreeSet<usize> = t.points.iter().map(|p| p.link).collect();
        let missing: Vec<String> = b
            .contact_links
            .iter()
            .filter(|l| !covered.contains(l))
            .filter_map(|&l| {
                let f = exposed_fraction(&b, l);
                (f > 0.002).then(|| format!("{} ({:.1}% exposed)", b.model.links[l].name, 100.0 * f))
            })
            .collect();
        let buried: Vec<&str> = b.contact_links.iter().filter(|l| !covered.contains(l)).map(|&l| b.model.links[l].name.as_str()).collect();
        if !buried.is_empty() {
            println!("{name}: links with no exposed surface (inside other geometry at the canonical configuration): {buried:?}");
        }
        let s = t.stats(&b.model);
        println!(
            "{name}: 1024 points on {} links; max distance to the link surface {max_d:.2e} m; min normal cosine {min_cos:.4}; NN spacing mean {:.2} mm, CV {:.3}",
            covered.len(),
            1e3 * s.nn_mean_m,
            s.nn_cv
        );
        assert!(max_d < 1e-5, "{name}: a point is {max_d} m from its link's surface");
        assert!(min_cos > 0.99, "{name}: a normal is off the surface normal (cos {min_cos})");
        assert_eq!(inward, 0, "{name}: {inward} normals do not point outward");
        assert!(missing.is_empty(), "{name}: contact links without template points: {missing:?}");
        assert!(t.points.iter().all(|p| b.contact_links.contains(&p.link)), "{name}: a point on a non-contact link");
    }
}

#[test]
fn mano_template_rides_on_the_skin() {
    let b = body("human");
    let t = Template::build(&b, 1024, 0).unwrap();
    let skin = b.model.skin.as_ref().unwrap();
    let q = b.model.neutral_configuration();
    let poses = b.model.fk_plan::<f64>().poses(&q);
    let verts = skin.vertices(&q, &poses);
    let mesh_vertices = verts.clone();
    let mesh = kite_core::embodiment::model::TriMesh { source: PathBuf::new(), vertices: verts, triangles: skin.faces.clone() };
    let qs = QueryShape::new(&Shape::Mesh(std::sync::Arc::new(mesh)));
    let mut max_d: f64 = 0.0;
    let mut min_cos: f64 = 1.0;
    let mut inward = Vec::new();
    for (i, (p, n)) in t.canonical_positions.iter().zip(&t.canonical_normals).enumerate() {
        max_d = max_d.max(qs.distance_to_surface(p));
        // The normal is the bound skin triangle's normal, recomputed here from the skinned vertices.
        let bind = t.points[i].skin.expect("MANO points are bound to the skin");
        let [a, bb, c] = bind.vertices.map(|v| mesh_vertices[v as usize]);
        let face_n = (bb - a).cross(&(c - a)).normalize();
        min_cos = min_cos.min(face_n.dot(n));
        // Outward: a small step along the normal leaves the closed skin. (In the skin's creases,
        // thumb web and between fingers, another sheet lies a fraction of a millimetre away, so the
        // step is kept small.)
        if qs.contains(&(p + n * 2e-5)) {
            inward.push((i, b.model.links[t.points[i].link].name.clone()));
        }
    }
    assert!(inward.is_empty(), "MANO normals point inward at {inward:?}");
    let s = t.stats(&b.model);
    println!(
        "human (MANO skin): max distance {max_d:.2e} m, min normal cosine {min_cos:.4}; NN spacing mean {:.2} mm, CV {:.3}; {} links carry points",
        1e3 * s.nn_mean_m,
        s.nn_cv,
        s.points_per_link.len()
    );
    assert!(max_d < 1e-5 && min_cos > 0.99, "max distance {max_d}, min cosine {min_cos}");
    assert_eq!(s.points_per_link.len(), 16, "every MANO joint's region carries points");
    // Points ride with the skinning: posing a finger moves its points, not the others'.
    let mut q2 = q.clone();
    let slot = b.model.layout.slot_index("index2_z").unwrap();
    q2[slot] = 1.2;
    let poses2 = b.model.fk_plan::<f64>().poses(&q2);
    let (p2, _) = t.world_all(&b.model, &q2, &poses2);
    let index3 = b.model.link_index("index3").unwrap();
    let thumb3 = b.model.link_index("thumb3").unwrap();
    for (i, pt) in t.points.iter().enumerate() {
        let moved = (p2[i] - t.canonical_positions[i]).norm();
        if pt.link == index3 {
            assert!(moved > 5e-3, "an index-tip point moved only {moved} m");
        }
        if pt.link == thumb3 {
            assert!(moved < 1e-9, "a thumb point moved {moved} m when the index flexed");
        }
    }
}

#[test]
fn templates_are_deterministic_and_cache_round_trips() {
    let b = body("allegro");
    let a = Template::build(&b, 256, 7).unwrap();
    let c = Template::build(&b, 256, 7).unwrap();
    assert_eq!(a.points, c.points);
    let d = Template::build(&b, 256, 8).unwrap();
    assert_ne!(a.points, d.points, "another seed gives another template");
    let dir = tempfile::tempdir().unwrap();
    let mut b2 = b.clone();
    b2.spec.template.points = 256;
    b2.spec.template.seed = 7;
    let (t1, cached1) = Template::load_or_build(&b2, dir.path()).unwrap();
    let (t2, cached2) = Template::load_or_build(&b2, dir.path()).unwrap();
    assert!(!cached1 && cached2);
    assert_eq!(t1.points, t2.points);
    assert_eq!(t1.canonical_positions, t2.canonical_positions);
    // A template file of another body is refused with a clear message.
    let w = body("wuji");
    let file = std::fs::read_dir(dir.path().join("templates")).unwrap().next().unwrap().unwrap().path();
    let e = Template::load(&file, &w).unwrap_err().to_string();
    assert!(e.contains("made for body") && e.contains("allegro"), "{e}");
    // A template with a non-finite point is never saved (so never cached) and is named.
    let mut bad = t1.clone();
    bad.points[3].local_position.x = f64::NAN;
    let e = bad.check_finite().unwrap_err();
    assert!(e.contains("template point 3") && e.contains("non-finite"), "{e}");
    let out = dir.path().join("bad.safetensors");
    let e = bad.save(&out).unwrap_err().to_string();
    assert!(e.contains("not written") && e.contains("template point 3"), "{e}");
    assert!(!out.exists(), "a non-finite template was written");
}

#[test]
fn buried_geometry_gets_no_points() {
    // Two overlapping boxes on one link: no template point may lie inside the other box.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("r.urdf"),
        r#"<robot name="r"><link name="a">
  <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  <collision><origin xyz="0.05 0 0"/><geometry><box size="0.06 0.06 0.06"/></geometry></collision></link></robot>"#,
    )
    .unwrap();
    std::fs::write(dir.path().join("r.yaml"), "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n").unwrap();
    let b = Embodiment::load(dir.path().join("r.yaml")).unwrap();
    let t = Template::build(&b, 300, 0).unwrap();
    for p in &t.canonical_positions {
        let inside_big = p.x.abs() < 0.05 - 1e-4 && p.y.abs() < 0.05 - 1e-4 && p.z.abs() < 0.05 - 1e-4;
        let inside_small = (p.x - 0.05).abs() < 0.03 - 1e-4 && p.y.abs() < 0.03 - 1e-4 && p.z.abs() < 0.03 - 1e-4;
        assert!(!inside_big && !inside_small, "point {p} is buried");
    }
}

#[test]
fn no_contact_geometry_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("r.urdf"),
        r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint></robot>"#,
    )
    .unwrap();
    std::fs::write(dir.path().join("r.yaml"), "name: bare\nkind: urdf\nurdf:\n  path: r.urdf\n").unwrap();
    let b = Embodiment::load(dir.path().join("r.yaml")).unwrap();
    let e = Template::build(&b, 64, 0).unwrap_err().to_string();
    assert!(e.contains("r.yaml") && e.contains("no contact-capable surface") && e.contains("collision"), "{e}");
}

#[test]
fn surface_graph_stays_on_the_surface() {
    for name in ["wuji", "allegro", "barrett", "human"] {
        let b = body(name);
        let t = Template::build(&b, 1024, 0).unwrap();
        let g = SurfaceGraph::build(&t, &b.model);
        // Adjacent links: the same link, or parent and child with only point-less links between.
        let has: Vec<bool> = (0..b.model.links.len()).map(|l| t.points.iter().any(|p| p.link == l)).collect();
        let parent: Vec<Option<usize>> = (0..b.model.links.len())
            .map(|l| {
                let mut c = b.model.links[l].parent_link(&b.model.joints);
                while let Some(x) = c.filter(|&x| !has[x]) {
                    c = b.model.links[x].parent_link(&b.model.joints);
                }
                c
            })
            .collect();
        for (i, nb) in g.neighbours.iter().enumerate() {
            for &j in nb {
                let (a, c) = (t.points[i].link, t.points[j as usize].link);
                assert!(a == c || parent[a] == Some(c) || parent[c] == Some(a), "{name}: edge between non-adjacent links");
                assert!(g.neighbours[j as usize].contains(&(i as u32)), "{name}: graph is not symmetric");
            }
        }
        let all: Vec<usize> = (0..t.len()).collect();
        let comps = g.components(&all);
        println!("{name}: surface graph {} edges, radius {:.2} mm, {} component(s) over the whole template", g.edge_count(), 1e3 * g.radius_m, comps.len());
        assert!(comps.len() == 1, "{name}: the template splits into {} pieces", comps.len());
        assert!(g.neighbours.iter().all(|n| !n.is_empty()), "{name}: an isolated template point");
    }
    // Two fingertips are separate components even when touching the same object.
    let b = body("wuji");
    let t = Template::build(&b, 1024, 0).unwrap();
    let g = SurfaceGraph::build(&t, &b.model);
    let tip = |n: &str| b.model.link_index(n).unwrap();
    let (t1, t2) = (tip("right_finger1_tip_link"), tip("right_finger2_tip_link"));
    let subset: Vec<usize> = (0..t.len()).filter(|&i| t.points[i].link == t1 || t.points[i].link == t2).collect();
    assert_eq!(g.components(&subset).len(), 2, "thumb tip and index tip");
}

#[test]
fn body_tokens_follow_fk() {
    for name in ["wuji", "human", "robotiq_stick"] {
        let b = body(name);
        let t = Template::build(&b, 1024, 0).unwrap();
        let tok = BodyTokens::choose(&t, 32);
        assert_eq!(tok.len(), 32);
        let uniq: std::collections::BTreeSet<usize> = tok.indices.iter().copied().collect();
        assert_eq!(uniq.len(), 32);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        let q = b.model.sample_configuration(&mut rng, 0.4);
        let poses = b.model.fk_plan::<f64>().poses(&q);
        let st = t.skin_state(&b.model, &q, &poses);
        let w = tok.world(&t, &b.model, &poses, st.as_ref());
        let (pos, nor) = t.world_all(&b.model, &q, &poses);
        for ((p, r), &i) in w.iter().zip(&tok.indices) {
            assert!((p - pos[i]).norm() < 1e-12);
            assert!((r.column(2) - nor[i]).norm() < 1e-9, "token z axis is the surface normal");
            assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-9 && (r.determinant() - 1.0).abs() < 1e-9);
        }
        let mut f = Vec::new();
        tok.features(&t, &b.model, &poses, st.as_ref(), &mut f);
        assert_eq!(f.len(), 32 * kite_core::geometry::tokens::TOKEN_FEATURES);
        // Tokens are spread: their minimum pairwise distance is well above the template spacing.
        let mut min = f64::INFINITY;
        for a in 0..32 {
            for c in a + 1..32 {
                min = min.min((t.canonical_positions[tok.indices[a]] - t.canonical_positions[tok.indices[c]]).norm());
            }
        }
        assert!(min > 2.0 * t.stats(&b.model).nn_mean_m, "{name}: tokens bunch up ({min} m)");
    }
}
