//! The latent stage on the tiny recipe: permutation invariance of psi,
//! parameter sharing, training, exact resume after an interruption, extension
//! to a new body, and refusal of mismatched or corrupted checkpoints.

use std::path::{Path, PathBuf};

use kite_core::embodiment::Embodiment;
use kite_core::geometry::Template;
use kite_core::latent::data::BodyData;
use kite_core::latent::eval::encode_sets;
use kite_core::latent::model::HeadShape;
use kite_core::latent::recipe::Recipe;
use kite_core::latent::train::{self, Checkpoint, Start};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn tiny() -> Recipe {
    Recipe::load(&root().join("recipes/tiny.yaml")).unwrap().0
}

/// The tiny recipe with sorted-contact anchors (8 slots, so every contact has one).
fn tiny_sorted() -> Recipe {
    use kite_core::latent::model::{AnchorMode, ANCHOR_FEATURES};
    let mut r = tiny();
    r.model.anchors = AnchorMode::SortedContacts;
    r.model.anchors_per_query = 2;
    r.model.z_dim = r.model.anchor_count() * ANCHOR_FEATURES + 4 * r.model.readout_tokens;
    r.model.validate().unwrap();
    r
}

/// [`tiny_sorted`] with the default recipe's per-anchor assignment (weight 1, 1 cm).
fn tiny_assigned() -> Recipe {
    let mut r = tiny_sorted();
    r.model.anchor_assignment_weight = 1.0;
    r.model.anchor_assignment_sigma_m = 0.01;
    r
}

struct Fam {
    bodies: Vec<Embodiment>,
    templates: Vec<Template>,
}

fn fam(names: &[&str]) -> Fam {
    let bodies: Vec<Embodiment> = names.iter().map(|n| Embodiment::load(root().join(format!("embodiments/{n}.yaml"))).unwrap()).collect();
    let templates = bodies.iter().map(|b| Template::build(b, 256, 0).unwrap()).collect();
    Fam { bodies, templates }
}

fn data<'a>(f: &'a Fam, r: &Recipe) -> Vec<BodyData<'a>> {
    f.bodies.iter().zip(&f.templates).map(|(b, t)| BodyData::new(b, t, &r.model, r.seed)).collect()
}

fn weights(dir: &Path) -> Vec<(String, Vec<f32>)> {
    let bytes = std::fs::read(dir.join("checkpoint/model.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut v: Vec<(String, Vec<f32>)> =
        st.tensors().into_iter().map(|(n, t)| (n, t.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn psi_is_permutation_invariant() {
    let r = tiny();
    let f = fam(&["robotiq_2f85", "barrett"]);
    let d = data(&f, &r);
    let dev = train::device(r.device).unwrap();
    let shapes: Vec<_> = d.iter().map(|x| x.head_shape()).collect();
    let model = r.model.init(&shapes, &dev);
    let batch = d[1].batch(1, 0, 64);
    let sets: Vec<Vec<[f64; 6]>> = batch.examples.iter().map(|e| e.contacts[..e.k].to_vec()).collect();
    let shuffled: Vec<Vec<[f64; 6]>> = sets.iter().map(|s| s.iter().rev().cloned().collect()).collect();
    let rotated: Vec<Vec<[f64; 6]>> = sets
        .iter()
        .map(|s| {
            let mut v = s.clone();
            v.rotate_left(1);
            v
        })
        .collect();
    let z = encode_sets(&model, &sets, &dev);
    for other in [encode_sets(&model, &shuffled, &dev), encode_sets(&model, &rotated, &dev)] {
        let max = z.iter().flatten().zip(other.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(max < 1e-5, "z changed by {max} when the contacts were reordered");
    }
    // Different contact sets give different latents.
    let spread = z[0].iter().zip(&z[1]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(spread > 1e-3);
}

#[test]
fn decoder_parameters_are_mostly_shared() {
    let (r, _) = Recipe::load(&root().join("recipes/default.yaml")).unwrap();
    let dev = train::device(r.device).unwrap();
    // Floating bases: 9 configuration slots, 6 residual values (see data::ResidualCoding).
    let shapes: Vec<HeadShape> = [10, 13, 25, 29, 9].iter().map(|&dof| HeadShape { dof, out_dim: dof - 3 }).collect();
    let m = r.model.init(&shapes, &dev);
    for (i, dof) in [10, 13, 25, 29, 9].iter().enumerate() {
        let (shared, head, _) = m.parameter_counts(i);
        let frac = shared as f64 / (shared + head) as f64;
        println!("default recipe: body with {dof} DOF: {shared} shared + {head} own decoder parameters = {:.1}% shared", 100.0 * frac);
        assert!(frac > 0.9);
    }
}

#[test]
fn training_resumes_exactly_after_an_interruption() {
    let r = tiny();
    let f = fam(&["robotiq_2f85", "barrett"]);
    let d = data(&f, &r);
    let a = tempfile::tempdir().unwrap();
    let (_, sa) = train::train(&d, &r, a.path(), Start::Fresh, &|_| {}).unwrap();
    assert_eq!(sa.steps, 12);
    assert!(sa.final_loss.iter().all(|l| l.is_finite()));
    // Interrupted at step 7 (after the step-5 checkpoint), then resumed.
    let b = tempfile::tempdir().unwrap();
    let interrupted = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train::train(&d, &r, b.path(), Start::Fresh, &|p| {
            if p.step == 7 {
                panic!("simulated interruption");
            }
        })
    }));
    assert!(interrupted.is_err());
    assert_eq!(Checkpoint::read_info(&Checkpoint::dir(b.path())).unwrap().step, 5);
    let (_, sb) = train::train(&d, &r, b.path(), Start::Resume, &|_| {}).unwrap();
    assert_eq!(sb.resumed_from, Some(5));
    let (wa, wb) = (weights(a.path()), weights(b.path()));
    assert_eq!(wa.len(), wb.len());
    let max = wa.iter().zip(&wb).flat_map(|(x, y)| x.1.iter().zip(&y.1).map(|(p, q)| (p - q).abs())).fold(0.0f32, f32::max);
    println!("resumed vs uninterrupted: max weight difference {max:e}; final losses {:?} vs {:?}", sa.final_loss, sb.final_loss);
    assert!(max <= 1e-6, "resumed weights differ by {max}");
    for (x, y) in sa.final_loss.iter().zip(&sb.final_loss) {
        assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0));
    }
    // The metrics log has one line per 10 steps and no duplicates after the resume.
    let lines = train::read_metrics(&b.path().join("metrics.jsonl"));
    let steps: Vec<u64> = lines.iter().map(|l| l.step).collect();
    assert_eq!(steps, vec![10, 12]);
}

#[test]
fn extension_adds_a_body_and_bad_checkpoints_are_refused() {
    let r = tiny();
    let f = fam(&["robotiq_2f85", "barrett"]);
    let d = data(&f, &r);
    let base = tempfile::tempdir().unwrap();
    train::train(&d, &r, base.path(), Start::Fresh, &|_| {}).unwrap();
    let ck = Checkpoint::dir(base.path());
    // Extension with a third body.
    let f3 = fam(&["robotiq_2f85", "barrett", "allegro"]);
    let d3 = data(&f3, &r);
    let ext = tempfile::tempdir().unwrap();
    let (_, s) = train::train(&d3, &r, ext.path(), Start::Extend { from: ck.clone(), replace: false }, &|_| {}).unwrap();
    assert_eq!(s.final_loss.len(), 3);
    let info = Checkpoint::read_info(&Checkpoint::dir(ext.path())).unwrap();
    assert_eq!(info.family.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(), ["robotiq_2f85", "barrett", "allegro"]);
    // The shared weights were warm-started: before any step they equal the base checkpoint's.
    // (Checked through a zero-step extension.)
    let mut r0 = r.clone();
    r0.train.steps = 1;
    r0.train.lr = 1e-12;
    let z = tempfile::tempdir().unwrap();
    train::train(&d3, &r0, z.path(), Start::Extend { from: ck.clone(), replace: false }, &|_| {}).unwrap();
    let wb = weights(base.path());
    let wz = weights(z.path());
    for (name, v) in &wb {
        let other = &wz.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("{name} missing after extension")).1;
        let max = v.iter().zip(other).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(max < 1e-5, "{name} was not warm-started ({max})");
    }
    // Another family: resume in the base directory with a different family is refused.
    let e = match train::train(&d3, &r, base.path(), Start::Resume, &|_| {}) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("resumed with another family"),
    };
    assert!(e.contains("another family"), "{e}");
    // A body whose DOF disagrees with the checkpoint.
    let mut info = Checkpoint::read_info(&ck).unwrap();
    info.family[1].dof += 1;
    let members = train::family_members(&d);
    let e = train::check_family(&ck, &info, &members, false).unwrap_err().to_string();
    assert!(e.contains("barrett") && e.contains("DOF"), "{e}");
    // A corrupted weights file.
    let bad = tempfile::tempdir().unwrap();
    let bad_ck = bad.path().join("checkpoint");
    std::fs::create_dir_all(&bad_ck).unwrap();
    std::fs::copy(ck.join("checkpoint.json"), bad_ck.join("checkpoint.json")).unwrap();
    let mut bytes = std::fs::read(ck.join("model.safetensors")).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(bad_ck.join("model.safetensors"), bytes).unwrap();
    let dev = train::device(r.device).unwrap();
    let shapes: Vec<_> = d.iter().map(|x| x.head_shape()).collect();
    let e = Checkpoint::load_model(&bad_ck, r.model.init(&shapes, &dev), false).unwrap_err().to_string();
    assert!(e.contains("model.safetensors") && e.contains("corrupted"), "{e}");
    // A checkpoint.json that is not one.
    std::fs::write(bad_ck.join("checkpoint.json"), "{ not json").unwrap();
    let e = Checkpoint::read_info(&bad_ck).unwrap_err().to_string();
    assert!(e.contains("not a KITE checkpoint"), "{e}");
}

#[test]
fn residual_coding_round_trips_to_q_goal() {
    let r = tiny();
    let f = fam(&["robotiq_2f85", "barrett"]);
    for x in &data(&f, &r) {
        let b = x.batch(3, 0, 48);
        let od = b.out_dim;
        assert_eq!(od, x.dof() - 3, "floating base: 3 + 3 residual values instead of 9 slots");
        for (i, e) in b.examples.iter().enumerate() {
            let q = x.coding.apply(&e.q_init, &b.target[i * od..(i + 1) * od]);
            for s in 0..x.dof() {
                assert!((q[s] - e.q_goal[s]).abs() < 1e-6, "{}: slot {s}: {} vs q_goal {}", x.body.model.name, q[s], e.q_goal[s]);
            }
        }
    }
}

#[test]
fn decoder_jacobian_matches_finite_differences() {
    // The kinematic step's Jacobian: token positions in the base frame at q (units of
    // the 5 mm translation noise) per unit of each residual coordinate.
    let r = tiny();
    let f = fam(&["robotiq_2f85", "barrett"]);
    for x in &data(&f, &r) {
        // An example whose joints are off their limits (the decoded q is clamped to them,
        // which would make a central difference one-sided).
        let m = &x.body.model;
        let margin = 1e-2;
        let e = x
            .batch(11, 0, 64)
            .examples
            .into_iter()
            .find(|e| m.layout.slots.iter().zip(&e.q_init).skip(m.layout.joint_offset()).all(|(s, v)| *v > s.lower + margin && *v < s.upper - margin))
            .expect("an example with every joint off its limits");
        let q = &e.q_init;
        let t = x.tokens.len();
        let od = x.coding.dim();
        let base = x.decoder_inputs(&[q]);
        let (r0, t0) = x.coding.base_frame(q);
        let world = |inp: &kite_core::latent::data::DecoderInputs, i: usize| {
            let s = kite_core::latent::model::POSITION_SCALE_M as f64;
            let w = &inp.tokens[i * 9..i * 9 + 3];
            nalgebra::Vector3::new(w[0] as f64 * s, w[1] as f64 * s, w[2] as f64 * s)
        };
        let h = 1e-2;
        let mut worst: f64 = 0.0;
        for o in 0..od {
            let mut step = vec![0.0f32; od];
            step[o] = h as f32;
            let qp = x.coding.apply(q, &step);
            step[o] = -h as f32;
            let qm = x.coding.apply(q, &step);
            let (ip, im) = (x.decoder_inputs(&[&qp]), x.decoder_inputs(&[&qm]));
            for i in 0..t {
                let d = r0.transpose() * (world(&ip, i) - world(&im, i)) / (2.0 * h) / kite_core::synth::SD_TRANSLATION_M;
                for k in 0..3 {
                    let j = base.jacobian[(3 * i + k) * od + o] as f64;
                    worst = worst.max((j - d[k]).abs());
                }
            }
        }
        let _ = t0;
        println!("{}: max |J - finite difference| = {worst:.2e} (units of 5 mm per residual unit)", x.body.model.name);
        // f32 token positions limit the finite difference to about 1e-3 here.
        assert!(worst < 1e-2, "{}: Jacobian off by {worst}", x.body.model.name);
    }
}

/// burn keeps one process-wide generator and draws parameters lazily: the
/// same seed must give the same model even while other threads initialise
/// models (the cause of a CI failure of the resume test above when tests ran
/// side by side).
#[test]
fn same_seed_gives_the_same_model_while_other_threads_initialise_models() {
    let r = tiny();
    let f = fam(&["robotiq_2f85", "barrett"]);
    let d = data(&f, &r);
    let shapes: Vec<_> = d.iter().map(|x| x.head_shape()).collect();
    let alone = tempfile::tempdir().unwrap();
    train::train(&d, &r, alone.path(), Start::Fresh, &|_| {}).unwrap();
    let busy = tempfile::tempdir().unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let drawn = std::thread::scope(|s| {
        let noise = s.spawn(|| {
            let dev = train::device(r.device).unwrap();
            let mut n = 0u32;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) || n == 0 {
                let _ = r.model.init_seeded(&shapes, n as u64, &dev);
                n += 1;
            }
            n
        });
        train::train(&d, &r, busy.path(), Start::Fresh, &|_| {}).unwrap();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        noise.join().unwrap()
    });
    let (wa, wb) = (weights(alone.path()), weights(busy.path()));
    let max = wa.iter().zip(&wb).flat_map(|(x, y)| x.1.iter().zip(&y.1).map(|(p, q)| (p - q).abs())).fold(0.0f32, f32::max);
    println!("{drawn} concurrent initialisations; max weight difference {max:e}");
    assert!(drawn > 0);
    assert_eq!(max, 0.0, "the same seed gave different weights while another thread drew random weights");
}

/// `anchors: sorted_contacts`: z's anchors are the contacts themselves, in
/// ascending world x, cycled over the slots, whatever the order they came in.
#[test]
fn sorted_contact_anchors_are_the_exact_contacts_in_a_canonical_order() {
    use kite_core::latent::model::{ANCHOR_FEATURES, POSITION_SCALE_M};
    let mut r = tiny_sorted();
    let f = fam(&["robotiq_2f85", "barrett"]);
    let d = data(&f, &r);
    let dev = train::device(r.device).unwrap();
    let shapes: Vec<_> = d.iter().map(|x| x.head_shape()).collect();
    let model = r.model.init_seeded(&shapes, 3, &dev);
    let batch = d[1].batch(1, 0, 64);
    let sets: Vec<Vec<[f64; 6]>> = batch.examples.iter().map(|e| e.contacts[..e.k].to_vec()).collect();
    let reversed: Vec<Vec<[f64; 6]>> = sets.iter().map(|s| s.iter().rev().cloned().collect()).collect();
    let z = encode_sets(&model, &sets, &dev);
    let other = encode_sets(&model, &reversed, &dev);
    let max = z.iter().flatten().zip(other.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(max < 1e-5, "z changed by {max} when the contacts were reordered");
    let na = r.model.anchor_count();
    for (set, z) in sets.iter().zip(&z) {
        let mut sorted = set.clone();
        sorted.sort_by(|a, b| a[0].total_cmp(&b[0]));
        for a in 0..na {
            let c = &sorted[a % sorted.len()];
            for j in 0..ANCHOR_FEATURES {
                let want = if j < 3 { c[j] / POSITION_SCALE_M as f64 } else { c[j] };
                assert!((z[a * ANCHOR_FEATURES + j] as f64 - want).abs() < 1e-6, "anchor {a} value {j}: {} vs {want}", z[a * ANCHOR_FEATURES + j]);
            }
        }
    }
    // Too few anchor slots for K_MAX contacts is a recipe error.
    r.model.anchors_per_query = 1;
    r.model.z_dim = r.model.anchor_count() * ANCHOR_FEATURES + 4 * r.model.readout_tokens;
    let e = r.model.validate().unwrap_err();
    assert!(e.contains("sorted_contacts") && e.contains("at least 6"), "{e}");
}

/// Every shipped latent recipe (recipes/*.yaml, recipes/ablations/*.yaml) loads,
/// validates and names family members that exist.
#[test]
fn every_shipped_latent_recipe_loads() {
    let mut n = 0;
    for dir in [root().join("recipes"), root().join("recipes/ablations")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().and_then(|e| e.to_str()) != Some("yaml") {
                continue;
            }
            let (r, base) = Recipe::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            r.model.validate().unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            for f in &r.family {
                assert!(base.join(f).exists(), "{}: family member {} does not exist", p.display(), f.display());
            }
            n += 1;
        }
    }
    assert!(n >= 8, "found {n} recipes");
}

#[test]
fn refinement_lands_the_best_matching_body_points_on_anchors_within_reach() {
    use kite_core::latent::refine::{anchor_targets, refine, Refinement};
    use nalgebra::{Point3, Vector3};
    let r = tiny();
    let f = fam(&["barrett"]);
    let x = &data(&f, &r)[0];
    let m = &x.body.model;
    let nearest = |q: &[f64], t: &Point3<f64>| {
        let poses = m.fk_plan::<f64>().poses(q);
        x.template.world_all(m, q, &poses).0.iter().map(|p| (p - t).norm()).fold(f64::INFINITY, f64::min)
    };
    let cfg = Refinement { iterations: 3, radius_m: 0.02, normal_cost_m: 0.02, normal_weight_m: 0.0, press_m: 0.0 };
    // Synthesized pairs: from q_init toward the contacts of q_goal (which some
    // configuration reaches). The tiny template is sparse (256 points), so a
    // contact's nearest point at q_init is often another one than at q_goal.
    let (mut before, mut after) = (Vec::new(), Vec::new());
    let examples = x.batch(21, 0, 24).examples;
    for e in &examples {
        let targets: Vec<(Point3<f64>, Vector3<f64>)> =
            e.contacts[..e.k].iter().map(|c| (Point3::new(c[0], c[1], c[2]), Vector3::new(c[3], c[4], c[5]))).collect();
        let refined = refine(x, &targets, &e.q_init, &cfg);
        for t in &targets {
            before.push(nearest(&e.q_init, &t.0));
            after.push(nearest(&refined, &t.0));
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let landed = after.iter().filter(|d| **d < 0.5e-3).count();
    let (mb, ma) = (median(&mut before), median(&mut after));
    println!("{} contacts: median nearest body point {:.2} mm -> {:.2} mm; {landed} within 0.5 mm", before.len(), mb * 1e3, ma * 1e3);
    // Without the refinement: the same distances, none landed.
    assert!(mb > 3e-3 && ma < 0.5 * mb, "{mb} -> {ma}");
    assert!(landed * 5 >= after.len(), "only {landed} of {} contacts landed", after.len());
    // Out of reach, or no iterations: nothing moves.
    let e = &examples[0];
    let poses = m.fk_plan::<f64>().poses(&e.q_init);
    let (xs, ns) = x.template.world_all(m, &e.q_init, &poses);
    let far = vec![(xs[0] + ns[0] * 0.05, ns[0])];
    assert_eq!(refine(x, &far, &e.q_init, &cfg), e.q_init);
    let near: Vec<(Point3<f64>, Vector3<f64>)> = e.contacts[..e.k].iter().map(|c| (Point3::new(c[0], c[1], c[2]), Vector3::new(c[3], c[4], c[5]))).collect();
    assert_eq!(refine(x, &near, &e.q_init, &Refinement { iterations: 0, ..cfg }), e.q_init);
    let targets = vec![(xs[0] + ns[0] * 0.004, ns[0]), (xs[1] + ns[1] * 0.004, ns[1])];
    // Pressing: the points go `press_m` past the anchors along their normals.
    let pressed = refine(x, &targets[..1], &e.q_init, &Refinement { press_m: 0.002, ..cfg });
    let want = targets[0].0 + targets[0].1 * 0.002;
    assert!(nearest(&pressed, &want) < 0.5 * nearest(&e.q_init, &want), "pressing: {} -> {}", nearest(&e.q_init, &want), nearest(&pressed, &want));

    // z's anchors: positions in units of POSITION_SCALE_M, repeats (the sorted-contact
    // anchors cycle the contacts) dropped, directions normalised.
    let s = kite_core::latent::model::POSITION_SCALE_M;
    let mut z = vec![0.0f32; 96];
    for (slot, k) in [0usize, 1, 0, 1].iter().enumerate() {
        let (p, n) = (targets[*k].0, targets[*k].1 * 2.0);
        z[slot * 6..slot * 6 + 6].copy_from_slice(&[p.x as f32 / s, p.y as f32 / s, p.z as f32 / s, n.x as f32, n.y as f32, n.z as f32]);
    }
    let a = anchor_targets(&z, 4);
    assert_eq!(a.len(), 2, "repeated anchors are one target");
    for (got, want) in a.iter().zip(&targets) {
        assert!((got.0 - want.0).norm() < 1e-6 && (got.1 - want.1).norm() < 1e-6);
    }
}

#[test]
fn widened_q_init_scales_the_perturbation_and_keeps_q_goal_and_limits() {
    use kite_core::embodiment::rotation_from_6d;
    use kite_core::latent::recipe::InitWidening;
    use nalgebra::Rotation3;
    let r = tiny();
    let f = fam(&["robotiq_2f85", "allegro"]);
    let angle = |a: &[f64], b: &[f64]| {
        let (ra, rb) = (Rotation3::from_matrix_unchecked(rotation_from_6d(&a[3..9])), Rotation3::from_matrix_unchecked(rotation_from_6d(&b[3..9])));
        (ra.inverse() * rb).angle()
    };
    for x in &data(&f, &r) {
        let plain = x.training_batch(5, 16);
        let w = InitWidening { fraction: 0.5, scale: 3.0 };
        let wide = x.training_batch_widened(5, 16, Some(&w));
        let none = InitWidening { fraction: 0.0, scale: 3.0 };
        assert_eq!(x.training_batch_widened(5, 16, Some(&none)).target, plain.target, "a zero share widens no row");
        let slots = &x.body.model.layout.slots;
        for (i, (p, e)) in plain.examples.iter().zip(&wide.examples).enumerate() {
            assert_eq!((&p.q_contact, &p.contacts, &p.mask), (&e.q_contact, &e.contacts, &e.mask), "row {i}: only q_init and q_goal change");
            let s = if i < 8 { 3.0 } else { 1.0 };
            for a in 0..3 {
                let (d0, d1) = (p.q_init[a] - p.q_contact[a], e.q_init[a] - e.q_contact[a]);
                assert!((d1 - s * d0).abs() < 1e-9, "row {i}, base axis {a}: offset {d1} against {s} x {d0}");
            }
            let (a0, a1) = (angle(&p.q_contact, &p.q_init), angle(&e.q_contact, &e.q_init));
            assert!((a1 - s * a0).abs() < 1e-6, "row {i}: rotation {a1} rad against {s} x {a0}");
            for (k, slot) in slots.iter().enumerate().skip(9) {
                assert!(e.q_init[k] >= slot.lower - 1e-12 && e.q_init[k] <= slot.upper + 1e-12, "row {i}, slot {k} outside its limits");
                let expect = if e.mask[k] { e.q_contact[k] } else { e.q_init[k] };
                assert_eq!(e.q_goal[k], expect, "row {i}, slot {k}: q_goal = m q_contact + (1 - m) q_init");
            }
            if s > 1.0 && p.q_init != p.q_contact {
                assert_ne!(p.q_init, e.q_init, "row {i} was not widened");
            }
        }
    }
    let path = root().join("recipes/tiny.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let bad = text.replacen("\ntrain:\n", "\ntrain:\n  q_init_widening: { fraction: 0.5, scale: 0.5 }\n", 1);
    let e = Recipe::from_yaml(&path, &bad).expect_err("a scale below 1 accepted").to_string();
    assert!(e.contains("tiny.yaml") && e.contains("train.q_init_widening"), "{e}");
}

#[test]
fn bad_refinement_settings_are_refused_with_the_field_named() {
    let path = root().join("recipes/tiny.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\nmodel:\n"), "tiny.yaml's model section moved");
    for (line, field) in [
        ("refine_press_m: -0.001", "model.refine_press_m"),
        ("refine_radius_m: 0", "model.refine_radius_m"),
        ("refine_normal_weight_m: .nan", "model.refine_normal_weight_m"),
    ] {
        let bad = text.replacen("\nmodel:\n", &format!("\nmodel:\n  refine_iterations: 2\n  {line}\n"), 1);
        let e = Recipe::from_yaml(&path, &bad).err().unwrap_or_else(|| panic!("`{line}` accepted")).to_string();
        assert!(e.contains("tiny.yaml") && e.contains(field), "{e}");
    }
    let good = text.replacen("\nmodel:\n", "\nmodel:\n  refine_iterations: 2\n", 1);
    let r = Recipe::from_yaml(&path, &good).unwrap().model.refinement();
    assert_eq!((r.iterations, r.radius_m, r.press_m), (2, 0.02, 0.0));
}

/// Every parameter moved by seeded noise, so that no layer keeps the zero
/// initialisation that hides it (the residual heads and the step corrections
/// start at zero).
struct Jitter(rand_chacha::ChaCha8Rng, f32);

impl burn::module::ModuleMapper for Jitter {
    fn map_float<const D: usize>(&mut self, param: burn::module::Param<burn::tensor::Tensor<D>>) -> burn::module::Param<burn::tensor::Tensor<D>> {
        use rand::Rng;
        let scale = self.1;
        let rng = &mut self.0;
        param.map(|t| {
            let shape = t.shape();
            let noise: Vec<f32> = (0..shape.num_elements()).map(|_| (rng.random::<f32>() - 0.5) * 2.0 * scale).collect();
            let n = burn::tensor::Tensor::<D>::from_data(burn::tensor::TensorData::new(noise, shape), &t.device());
            t + n
        })
    }
}

/// The runtime's single-example decoder (`latent::kernel`) computes what burn's
/// forward computes: on the default recipe's architecture (sorted-contact
/// anchors, 128 geometry tokens, the 1 cm assignment) for Wuji, Allegro and the
/// stick, and on the tiny recipe's (pointer anchors, the assignment sharing the
/// correspondence's width) for the gripper and Barrett, and with the facing
/// cost of the assignment for the Allegro, every weight jittered.
#[test]
fn single_example_decoder_matches_burns_forward() {
    use burn::module::Module;
    use kite_core::latent::kernel::DecoderKernel;
    use rand::SeedableRng;
    let default = Recipe::load(&root().join("recipes/default.yaml")).unwrap().0;
    let mut facing = default.clone();
    facing.model.anchor_assignment_facing_logit = 8.0;
    for (recipe, names) in [(default, &["wuji", "allegro", "robotiq_stick"][..]), (tiny(), &["robotiq_2f85", "barrett"][..]), (facing, &["allegro"][..])] {
        let f = fam(names);
        let d = data(&f, &recipe);
        let dev = train::device(recipe.device).unwrap();
        let shapes: Vec<_> = d.iter().map(|x| x.head_shape()).collect();
        let model = recipe.model.init_seeded(&shapes, 5, &dev).map(&mut Jitter(rand_chacha::ChaCha8Rng::seed_from_u64(9), 0.3));
        for (body, bd) in d.iter().enumerate() {
            let kernel = DecoderKernel::new(&model.decoder, &model.heads[body]).unwrap();
            let examples: Vec<_> = (0..12u64).map(|i| bd.sampler.example(31, i, &mut kite_core::synth::Scratch::default())).collect();
            let sets: Vec<Vec<[f64; 6]>> = examples.iter().map(|e| e.contacts[..e.k].to_vec()).collect();
            let zs = encode_sets(&model, &sets, &dev);
            let (mut worst, mut largest) = (0.0f32, 0.0f32);
            for (e, z) in examples.iter().zip(&zs) {
                let inputs = bd.decoder_inputs(&[&e.q_init]);
                let zt = burn::tensor::Tensor::<2>::from_data(burn::tensor::TensorData::new(z.clone(), [1, z.len()]), &dev);
                let want: Vec<f32> = model.decode(body, zt, train::decoder_tensors(&inputs, &dev)).into_data().try_to_vec::<f32>().unwrap();
                let got = kernel.forward(z, &inputs);
                assert_eq!(got.len(), want.len());
                for (g, w) in got.iter().zip(&want) {
                    worst = worst.max((g - w).abs());
                    largest = largest.max(w.abs());
                }
            }
            let name = &bd.body.model.name;
            if recipe.model.anchor_assignment_facing_logit > 0.0 {
                // The facing cost must change what is decoded, or its comparison is empty.
                let mut plain = model.clone();
                let mut cfg = recipe.model.clone();
                cfg.anchor_assignment_facing_logit = 0.0;
                plain.decoder = cfg.init_seeded(&shapes, 5, &dev).map(&mut Jitter(rand_chacha::ChaCha8Rng::seed_from_u64(9), 0.3)).decoder;
                let without = DecoderKernel::new(&plain.decoder, &plain.heads[body]).unwrap();
                let moved = examples.iter().zip(&zs).map(|(e, z)| {
                    let inputs = bd.decoder_inputs(&[&e.q_init]);
                    kernel.forward(z, &inputs).iter().zip(without.forward(z, &inputs)).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max)
                });
                let moved = moved.fold(0.0f32, f32::max);
                assert!(moved > 1e-3, "{name}: the facing cost does not change the decoded residual (max {moved})");
            }
            assert!(largest > 0.05, "{name}: the jittered decoder's residuals are all near zero ({largest}); the comparison would be empty");
            assert!(worst <= 2e-4 * (1.0 + largest), "{name}: the single-example decoder differs from burn's forward by {worst} (largest residual {largest})");
            eprintln!("{name}: max |kernel - burn| {worst:.2e}, largest residual {largest:.3}");
        }
    }
}

/// The facing cost of the assignment is a decoding setting: two recipes that
/// differ only there train the same weights, and the checkpoint keeps the setting.
#[test]
fn training_does_not_apply_the_facing_cost_and_the_checkpoint_keeps_it() {
    let mut r = tiny_assigned();
    r.train.steps = 20;
    r.train.batch_per_body = 8;
    r.train.checkpoint_every = 20;
    let f = fam(&["barrett"]);
    let d = data(&f, &r);
    // Every tensor's name and bytes (the file's header may list them in any order).
    let weights = |facing: f64| -> (Vec<(String, Vec<u8>)>, f64) {
        let mut r = r.clone();
        r.model.anchor_assignment_facing_logit = facing;
        let dir = tempfile::tempdir().unwrap();
        train::train(&d, &r, dir.path(), Start::Fresh, &|_| {}).unwrap();
        let ck = Checkpoint::dir(dir.path());
        let info = Checkpoint::read_info(&ck).unwrap();
        let bytes = std::fs::read(ck.join("model.safetensors")).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let mut t: Vec<(String, Vec<u8>)> = st.tensors().into_iter().map(|(n, v)| (n, v.data().to_vec())).collect();
        t.sort();
        (t, info.model.anchor_assignment_facing_logit)
    };
    let (plain, f0) = weights(0.0);
    let (facing, f8) = weights(8.0);
    assert_eq!((f0, f8), (0.0, 8.0), "the checkpoint records the recipe's facing cost");
    assert!(plain == facing, "the facing cost changed the trained weights");
    // Out of range, or without the assignment it shapes: refused, naming the field.
    for (facing, weight) in [(-1.0, 1.0), (1e6, 1.0), (4.0, 0.0)] {
        let mut m = r.model.clone();
        m.anchor_assignment_facing_logit = facing;
        m.anchor_assignment_weight = weight;
        let e = m.validate().expect_err("accepted");
        assert!(e.contains("anchor_assignment_facing_logit"), "{e}");
    }
}

/// The assignment supervision's targets: every template point's weights sum to
/// one, lie on body tokens of its own link, and a point that is a token puts most
/// of its weight on itself; a batch's targets follow the sorted-contact anchors.
#[test]
fn assignment_targets_name_the_picked_points_tokens_in_anchor_order() {
    use kite_core::latent::data::AssignmentTargets;
    let r = tiny();
    let f = fam(&["barrett"]);
    let d = data(&f, &r);
    let (tpl, tokens) = (d[0].template, &d[0].tokens);
    let targets = AssignmentTargets::new(tpl, tokens);
    let anchors = 8;
    let batch = d[0].batch(5, 0, 16);
    let (t, supervised) = targets.for_batch(&batch, anchors);
    let nt = tokens.len();
    assert_eq!(t.len(), batch.n * nt * anchors);
    assert_eq!(supervised, batch.n * anchors, "every synthesized example names its template points");
    for (i, e) in batch.examples.iter().enumerate() {
        let mut order: Vec<usize> = (0..e.k).collect();
        order.sort_by(|&a, &b| e.contacts[a][0].total_cmp(&e.contacts[b][0]));
        for a in 0..anchors {
            let point = e.indices[order[a % e.k]] as usize;
            let column: Vec<f32> = (0..nt).map(|j| t[(i * nt + j) * anchors + a]).collect();
            let sum: f32 = column.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "example {i} anchor {a}: weights sum to {sum}");
            let link = tpl.points[point].link;
            let has_tokens = tokens.indices.iter().any(|&j| tpl.points[j].link == link);
            for (j, w) in column.iter().enumerate() {
                if *w > 0.0 && has_tokens {
                    assert_eq!(tpl.points[tokens.indices[j]].link, link, "example {i} anchor {a}: weight on another link's token");
                }
            }
            if let Some(j) = tokens.indices.iter().position(|&x| x == point) {
                let best = column.iter().copied().fold(0.0f32, f32::max);
                assert_eq!(column[j], best, "example {i} anchor {a}: the picked point is token {j} but another token weighs more");
            }
        }
    }
}

/// Training with the assignment supervision and the learnt scorer makes the
/// decoder's per-anchor assignment put more mass on the picked points' tokens
/// than the same training without it (held-out pairs' cross-entropy).
#[test]
fn assignment_supervision_teaches_the_assignment_the_picked_points() {
    use burn::tensor::{Tensor, TensorData};
    use kite_core::latent::data::AssignmentTargets;
    let mut r = tiny_assigned();
    r.model.assignment_scorer_hidden = 8;
    r.train.steps = 200;
    r.train.lr = 3e-3;
    r.train.batch_per_body = 16;
    r.train.checkpoint_every = 200;
    let f = fam(&["barrett"]);
    let d = data(&f, &r);
    let dev = train::device(r.device).unwrap();
    let shapes: Vec<_> = d.iter().map(|x| x.head_shape()).collect();
    let targets = AssignmentTargets::new(d[0].template, &d[0].tokens);
    let held_out = d[0].batch(77, 0, 64);
    let cross_entropy = |weight: f64| -> f64 {
        let mut r = r.clone();
        r.train.assignment_supervision = weight;
        let dir = tempfile::tempdir().unwrap();
        train::train(&d, &r, dir.path(), Start::Fresh, &|_| {}).unwrap();
        let model = Checkpoint::load_model(&Checkpoint::dir(dir.path()), r.model.init(&shapes, &dev), false).unwrap();
        let (c, p, inputs, _) = train::batch_tensors(&held_out, &dev);
        let z = model.encode(c, p);
        let (_, logp) = model.decoder.forward_with_assignment(&model.heads[0], z, inputs);
        let logp = logp.expect("the assignment is on");
        let (t, n) = targets.for_batch(&held_out, r.model.anchor_count());
        let t = Tensor::<3>::from_data(TensorData::new(t, logp.dims()), &dev);
        -((t * logp).sum().into_scalar::<f32>() as f64) / n as f64
    };
    let (without, with) = (cross_entropy(0.0), cross_entropy(1.0));
    eprintln!("assignment cross-entropy: {with:.3} with the supervision, {without:.3} without");
    assert!(with.is_finite() && without.is_finite());
    assert!(with < 0.9 * without, "assignment cross-entropy on held-out pairs: {with:.3} with the supervision, {without:.3} without");
}
