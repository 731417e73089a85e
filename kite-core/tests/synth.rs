//! Kinematics-only synthesis (appendix A.1.1): contacts are FK of the template
//! at q_contact, the goal/mask rule, the sampling distributions, byte-identical
//! output for any thread count, and all-or-nothing storage.

use std::path::{Path, PathBuf};

use kite_core::embodiment::{rotation_from_6d, Embodiment};
use kite_core::geometry::Template;
use kite_core::synth::store::{synthesize, Dataset, SynthOptions};
use kite_core::synth::{Sampler, K_MAX, K_MIN, SD_JOINT_FRACTION_OF_RANGE, SD_ROTATION_DEG, SD_TRANSLATION_M};
use nalgebra::{Matrix4, Point3, UnitQuaternion, Vector3};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn load(name: &str) -> (Embodiment, Template) {
    let b = Embodiment::load(root().join(format!("embodiments/{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"));
    let t = Template::build(&b, 1024, 0).unwrap();
    (b, t)
}

fn synth(b: &Embodiment, t: &Template, n: u64, seed: u64, shard: usize, dir: &Path) -> kite_core::synth::store::Manifest {
    synthesize(b, t, &SynthOptions { n, seed, shard_size: shard, out_dir: dir.to_path_buf(), force: false }, &|_| {}).unwrap()
}

#[test]
fn stored_contacts_are_fk_of_the_template_and_goals_follow_the_mask() {
    for name in ["wuji", "robotiq_2f85", "human", "robotiq_stick"] {
        let (b, t) = load(name);
        let m = &b.model;
        let dir = tempfile::tempdir().unwrap();
        let man = synth(&b, &t, 3000, 5, 1024, dir.path());
        assert_eq!(man.shards.len(), 3);
        let ds = Dataset::open(dir.path()).unwrap();
        ds.verify().unwrap();
        let dof = m.dof();
        let plan = m.fk_plan::<f64>();
        let mut max_err: f64 = 0.0;
        let mut seen = 0;
        for s in 0..ds.manifest.shards.len() {
            let sh = ds.shard(s).unwrap();
            for e in 0..sh.n {
                let q: Vec<f64> = sh.q_contact[e * dof..(e + 1) * dof].iter().map(|&v| v as f64).collect();
                let poses = plan.poses(&q);
                // Independent recomputation: the link pose applied to the stored local point, or the
                // whole skin evaluated and interpolated for a MANO point.
                let verts = m.skin.as_ref().map(|sk| sk.vertices(&q, &poses));
                let k = sh.k[e] as usize;
                assert!((K_MIN..=K_MAX).contains(&k));
                let mut links = Vec::new();
                for j in 0..K_MAX {
                    let idx = sh.indices[e * K_MAX + j];
                    let c = &sh.contacts[(e * K_MAX + j) * 6..(e * K_MAX + j + 1) * 6];
                    if j >= k {
                        assert_eq!(idx, -1);
                        assert!(c.iter().all(|&v| v == 0.0));
                        continue;
                    }
                    let p = &t.points[idx as usize];
                    let (x, n) = match (&p.skin, &verts) {
                        (Some(bind), Some(v)) => {
                            let [a, bb, cc] = bind.vertices.map(|i| v[i as usize]);
                            let x = a.coords * bind.bary[0] + bb.coords * bind.bary[1] + cc.coords * bind.bary[2];
                            (Point3::from(x), (bb - a).cross(&(cc - a)).normalize())
                        }
                        _ => (poses[p.link] * Point3::from(p.local_position), poses[p.link].rotation * p.local_normal),
                    };
                    max_err = max_err.max((x - Point3::new(c[0] as f64, c[1] as f64, c[2] as f64)).norm());
                    assert!((n - Vector3::new(c[3] as f64, c[4] as f64, c[5] as f64)).norm() < 1e-4);
                    links.extend(t.moved_by[idx as usize].iter().copied());
                }
                for sl in 0..dof {
                    let mask = sh.mask[e * dof + sl] == 1;
                    let want = links.iter().any(|&l| m.slot_affects[sl][l]);
                    assert_eq!(mask, want, "{name}: mask of slot {sl}");
                    let (g, i, c) = (sh.q_goal[e * dof + sl], sh.q_init[e * dof + sl], sh.q_contact[e * dof + sl]);
                    if mask {
                        assert_eq!(g.to_bits(), c.to_bits());
                    } else {
                        assert_eq!(g.to_bits(), i.to_bits(), "{name}: an unmasked joint of q_goal differs from q_init");
                    }
                    let slot = &m.layout.slots[sl];
                    if slot.joint.is_some() {
                        assert!(i as f64 >= slot.lower - 1e-6 && i as f64 <= slot.upper + 1e-6, "q_init outside the limits");
                    }
                }
                assert!(sh.mask[e * dof..e * dof + 9].iter().all(|&v| v == 1), "base slots are always masked in");
                seen += 1;
            }
        }
        assert_eq!(seen, 3000);
        println!("{name}: 3000 stored examples; max |c - FK_T(q_contact)| = {max_err:.2e} m (f32 storage)");
        assert!(max_err < 2e-5, "{name}: contact error {max_err}");
    }
}

/// Masked slots of q_goal are q_contact's, the others q_init's; the contacts are f64 FK of the
/// example's q_contact to within the sampler's f32 arithmetic; and for a rigid body FK of q_goal
/// at the selected points is exactly FK of q_contact (the mask covers every joint on their chains).
#[test]
fn goal_equals_contact_on_masked_slots_and_reproduces_c() {
    for name in ["wuji", "barrett", "allegro"] {
        let (b, t) = load(name);
        let m = &b.model;
        let s = Sampler::new(m, &t);
        let mut partial = 0;
        let plan = m.fk_plan::<f64>();
        let mut sc = kite_core::synth::Scratch::default();
        let (mut max_err, mut max_c): (f64, f64) = (0.0, 0.0);
        for i in 0..500 {
            let e = s.example(9, i, &mut sc);
            for sl in 0..m.dof() {
                let want = if e.mask[sl] { e.q_contact[sl] } else { e.q_init[sl] };
                assert_eq!(e.q_goal[sl].to_bits(), want.to_bits());
            }
            let pc = plan.poses(&e.q_contact);
            let pg = plan.poses(&e.q_goal);
            let (xc, _) = t.world_all(m, &e.q_contact, &pc);
            let (xg, _) = t.world_all(m, &e.q_goal, &pg);
            for j in 0..e.k {
                let p = e.indices[j] as usize;
                max_err = max_err.max((xc[p] - xg[p]).norm());
                let c = Point3::new(e.contacts[j][0], e.contacts[j][1], e.contacts[j][2]);
                max_c = max_c.max((c - xc[p]).norm());
            }
            partial += e.mask.iter().any(|&x| !x) as usize;
        }
        assert!(partial > 100, "{name}: only {partial} of 500 masks leave a joint frozen");
        println!("{name}: max |FK_T(q_goal) - FK_T(q_contact)| at the selected points = {max_err:.2e} m; max |c - FK_T(q_contact)| = {max_c:.2e} m");
        assert!(max_err < 1e-12);
        // f32 FK through a floating base and a finger chain (about 1 m of lever arm at most).
        assert!(max_c < 2e-6, "{name}: contact {max_c} m from f64 FK");
    }
}

#[test]
fn sampling_distributions_match_the_appendix() {
    let (b, t) = load("wuji");
    let m = &b.model;
    let s = Sampler::new(m, &t);
    let n = 20_000u64;
    let mut scratch = kite_core::synth::Scratch::default();
    let mut k_count = [0usize; K_MAX + 1];
    let mut trans = Vec::new();
    let mut qq = Matrix4::<f64>::zeros();
    let mut rot_noise_sq = 0.0;
    for i in 0..n {
        let e = s.example(11, i, &mut scratch);
        k_count[e.k] += 1;
        trans.extend_from_slice(&e.q_contact[..3]);
        let r = rotation_from_6d(&e.q_contact[3..9]);
        let q = UnitQuaternion::from_matrix(&r);
        let v = q.coords;
        qq += v * v.transpose();
        let ri = rotation_from_6d(&e.q_init[3..9]);
        let w = nalgebra::Rotation3::from_matrix_unchecked(r.transpose() * ri).scaled_axis();
        rot_noise_sq += w.norm_squared();
    }
    // K uniform over {2..6}: chi-square with 4 degrees of freedom, p = 0.001 critical value 18.47.
    let expect = n as f64 / 5.0;
    let chi2: f64 = (K_MIN..=K_MAX).map(|k| (k_count[k] as f64 - expect).powi(2) / expect).sum();
    println!("K counts {:?}, chi-square {chi2:.2}", &k_count[K_MIN..]);
    assert!(chi2 < 18.47, "K is not uniform: chi-square {chi2}");
    // Base translation uniform in [-0.4, 0.4]^3: bounds, mean 0, variance 0.8^2/12.
    for a in 0..3 {
        let xs: Vec<f64> = trans.iter().skip(a).step_by(3).copied().collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(xs.iter().all(|x| x.abs() <= 0.4));
        assert!(mean.abs() < 0.01 && (var - 0.64 / 12.0).abs() < 0.003, "axis {a}: mean {mean}, var {var}");
        // Kolmogorov-Smirnov against U(-0.4, 0.4): critical value at p = 0.001 is 1.95 / sqrt(n).
        let mut sorted = xs.clone();
        sorted.sort_by(f64::total_cmp);
        let d = sorted.iter().enumerate().map(|(i, x)| ((i as f64 + 1.0) / xs.len() as f64 - (x + 0.4) / 0.8).abs()).fold(0.0, f64::max);
        assert!(d < 1.95 / (xs.len() as f64).sqrt(), "axis {a}: KS statistic {d}");
    }
    // Uniform rotations: E[q q^T] = I/4 for unit quaternions.
    let qq = qq / n as f64;
    let dev = (qq - Matrix4::identity() / 4.0).abs().max();
    println!("E[q q^T] max deviation from I/4: {dev:.4}");
    assert!(dev < 0.01, "{qq}");
    // Rotation noise: w ~ N(0, sigma^2 I_3) so E|w|^2 = 3 sigma^2.
    let sigma = SD_ROTATION_DEG.to_radians();
    let ratio = (rot_noise_sq / n as f64 / (3.0 * sigma * sigma)).sqrt();
    println!("rotation noise sd / 5 deg = {ratio:.4}");
    assert!((ratio - 1.0).abs() < 0.05);
}

#[test]
fn joint_and_translation_noise_have_the_stated_sd() {
    let (b, t) = load("allegro");
    let m = &b.model;
    let s = Sampler::new(m, &t);
    let mut sc = kite_core::synth::Scratch::default();
    let n = 20_000;
    let dof = m.dof();
    let mut sq = vec![0.0; dof];
    let mut tr = 0.0;
    for i in 0..n {
        // The noise the sampler drew before clamping, and the (never clamped) base translation.
        let noise = s.joint_noise(3, i, &mut sc);
        for (a, v) in sq.iter_mut().zip(&noise) {
            *a += v * v;
        }
        let e = s.example(3, i, &mut sc);
        tr += (0..3).map(|a| (e.q_init[a] - e.q_contact[a]).powi(2)).sum::<f64>();
        // q_init is q_contact plus that noise, clamped to the limits.
        for sl in 9..dof {
            let slot = &m.layout.slots[sl];
            let want = ((e.q_contact[sl] as f32 + noise[sl] as f32) as f64).clamp(slot.lower, slot.upper);
            assert!((e.q_init[sl] - want).abs() < 1e-6, "slot {sl}: q_init {} vs {want}", e.q_init[sl]);
        }
    }
    let mut worst: f64 = 0.0;
    for sl in 9..dof {
        let slot = &m.layout.slots[sl];
        let want = SD_JOINT_FRACTION_OF_RANGE * (slot.upper - slot.lower);
        let got = (sq[sl] / n as f64).sqrt();
        worst = worst.max((got / want - 1.0).abs());
    }
    let tsd = (tr / (3 * n) as f64).sqrt();
    println!("joint noise sd: worst relative deviation {worst:.4}; translation sd {tsd:.5} m");
    assert!(worst < 0.05, "joint noise sd off by {worst}");
    assert!((tsd / SD_TRANSLATION_M - 1.0).abs() < 0.05);
}

/// The shard writer (blocks of 64 lanes, SIMD) and `Sampler::example` (one lane) give the same
/// bits for every example, including a last partial block and a start that is not a block boundary.
#[test]
fn shard_rows_are_bit_identical_to_single_examples() {
    use kite_core::synth::store::Shard;
    for name in ["wuji", "human", "robotiq_stick"] {
        let (b, t) = load(name);
        let s = Sampler::new(&b.model, &t);
        let shard = Shard::generate(&s, 7, 1000 + 13, 1500);
        let rows = shard.examples();
        let mut sc = kite_core::synth::Scratch::default();
        for (i, row) in rows.iter().enumerate() {
            let e = s.example(7, 1013 + i as u64, &mut sc);
            assert_eq!(&e, row, "{name}: example {i}");
        }
    }
}

#[test]
fn same_seed_same_bytes_with_one_and_two_threads() {
    let (b, t) = load("wuji");
    let d1 = tempfile::tempdir().unwrap();
    let d2 = tempfile::tempdir().unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    one.install(|| synth(&b, &t, 5000, 42, 2048, d1.path()));
    two.install(|| synth(&b, &t, 5000, 42, 2048, d2.path()));
    let files = |d: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name()).collect();
        v.sort();
        v
    };
    assert_eq!(files(d1.path()), files(d2.path()));
    for f in files(d1.path()) {
        assert_eq!(std::fs::read(d1.path().join(&f)).unwrap(), std::fs::read(d2.path().join(&f)).unwrap(), "{f:?} differs");
    }
    // Another seed gives other data.
    let d3 = tempfile::tempdir().unwrap();
    synth(&b, &t, 5000, 43, 2048, d3.path());
    assert_ne!(std::fs::read(d1.path().join("shard-00000.safetensors")).unwrap(), std::fs::read(d3.path().join("shard-00000.safetensors")).unwrap());
}

#[test]
fn bad_output_and_counts_are_refused_without_leftovers() {
    let (b, t) = load("robotiq_2f85");
    let dir = tempfile::tempdir().unwrap();
    let opts = |n: u64, out: PathBuf| SynthOptions { n, seed: 0, shard_size: 100, out_dir: out, force: true };
    let e = synthesize(&b, &t, &opts(0, dir.path().join("d")), &|_| {}).unwrap_err().to_string();
    assert!(e.contains("N = 0"), "{e}");
    let file = dir.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let e = synthesize(&b, &t, &opts(10, file.clone()), &|_| {}).unwrap_err().to_string();
    assert!(e.contains("a_file") && e.contains("is a file"), "{e}");
    // A directory nobody can create files in (procfs refuses even root).
    let e = synthesize(&b, &t, &opts(10, PathBuf::from("/proc/kite-synth-test")), &|_| {}).unwrap_err().to_string();
    assert!(e.contains("/proc/kite-synth-test") && e.contains("cannot create"), "{e}");
    // Rewriting a dataset with fewer shards removes the stale ones.
    let out = dir.path().join("ds");
    synthesize(&b, &t, &opts(450, out.clone()), &|_| {}).unwrap();
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 6);
    synthesize(&b, &t, &opts(150, out.clone()), &|_| {}).unwrap();
    let names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names.len(), 3, "{names:?}");
    // A corrupted shard is detected.
    let shard = out.join("shard-00000.safetensors");
    let mut bytes = std::fs::read(&shard).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&shard, bytes).unwrap();
    let e = Dataset::open(&out).unwrap().verify().unwrap_err().to_string();
    assert!(e.contains("SHA-256 mismatch"), "{e}");
    // ... by every reader, not only --verify.
    let e = match Dataset::open(&out).unwrap().shard(0) {
        Ok(_) => panic!("a corrupt shard was read"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("shard 0: SHA-256 mismatch") && e.contains("--verify"), "{e}");
}

#[test]
fn a_reused_shard_holds_exactly_what_a_fresh_one_does() {
    use kite_core::synth::store::Shard;
    let (b, t) = load("wuji");
    let sampler = Sampler::new(&b.model, &t);
    let mut reused = Shard::generate(&sampler, 1, 0, 1000);
    // smaller, another seed and offset: nothing of the first fill may remain
    reused.generate_into(&sampler, 2, 5000, 700);
    let fresh = Shard::generate(&sampler, 2, 5000, 700);
    assert_eq!(reused.n, 700);
    assert_eq!(reused.contacts.len(), fresh.contacts.len());
    assert_eq!(reused.examples(), fresh.examples());
}
