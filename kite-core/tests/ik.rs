//! Damped-least-squares IK given the true point correspondence (the decoder
//! evaluation's upper-bound reference): on synthesized examples the contacts
//! are FK of the selected template points at q_contact, so IK started from
//! q_init must bring the points back onto them. Also: the analytic Jacobian
//! against central differences, the normal option, and degenerate inputs.
//!
//! Timings are wall-clock per solve in the test profile (kite-core at
//! opt-level 1, dependencies at 2); run with `--test-threads=1 --nocapture`
//! for figures that are not disturbed by the other tests.

use std::path::{Path, PathBuf};
use std::time::Instant;

use kite_core::embodiment::model::JointDrive;
use kite_core::embodiment::Embodiment;
use kite_core::geometry::Template;
use kite_core::ik::{dls_ik, dls_ik_with_normals, ik_unknowns, point_jacobian, IkOptions};
use kite_core::synth::{Sampler, Scratch};
use nalgebra::{Point3, Vector3};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn load(name: &str) -> (Embodiment, Template) {
    let b = Embodiment::load(root().join(format!("embodiments/{name}.yaml"))).unwrap_or_else(|e| panic!("{e}"));
    let t = Template::build(&b, 1024, 0).unwrap();
    (b, t)
}

/// Largest distance between template points `idx` at `q` and `targets` (independent of the solver).
fn max_error(b: &Embodiment, t: &Template, q: &[f64], idx: &[usize], targets: &[Point3<f64>]) -> f64 {
    let poses = b.model.fk_plan::<f64>().poses(q);
    let (x, _) = t.world_all(&b.model, q, &poses);
    idx.iter().zip(targets).map(|(&p, c)| (x[p] - c).norm()).fold(0.0, f64::max)
}

fn joints_within_limits(b: &Embodiment, q: &[f64]) -> bool {
    let m = &b.model;
    m.layout.slots.iter().zip(q).skip(m.layout.joint_offset()).all(|(s, &v)| v >= s.lower && v <= s.upper)
}

fn example_targets(e: &kite_core::synth::Example) -> (Vec<usize>, Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let idx = e.indices[..e.k].iter().map(|&i| i as usize).collect();
    let x = e.contacts[..e.k].iter().map(|c| Point3::new(c[0], c[1], c[2])).collect();
    let n = e.contacts[..e.k].iter().map(|c| Vector3::new(c[3], c[4], c[5])).collect();
    (idx, x, n)
}

/// Figures of one pass over the examples.
#[derive(Default)]
struct Pass {
    final_sum: f64,
    final_max: f64,
    iterations: usize,
    iterations_max: usize,
    converged: usize,
    times: Vec<f64>,
}

/// 200 synthesized examples of `name`: targets = the contacts, start = q_init;
/// once with the default options and once with a 1e-8 m tolerance (how exact it gets).
fn solves_synthesized_examples(name: &str) {
    const N: u64 = 200;
    let (b, t) = load(name);
    let m = &b.model;
    let sampler = Sampler::new(m, &t);
    let default = IkOptions::default();
    let tight = IkOptions { tolerance_m: 1e-8, ..IkOptions::default() };
    let mut sc = Scratch::default();
    let (mut init_sum, mut init_max) = (0.0, 0.0f64);
    let mut passes = [Pass::default(), Pass::default()];
    for i in 0..N {
        let e = sampler.example(21, i, &mut sc);
        let (idx, targets, _) = example_targets(&e);
        let e0 = max_error(&b, &t, &e.q_init, &idx, &targets);
        init_sum += e0;
        init_max = init_max.max(e0);
        for (pass, opts) in passes.iter_mut().zip([&default, &tight]) {
            let start = Instant::now();
            let r = dls_ik(m, &t, &e.q_init, &idx, &targets, opts);
            pass.times.push(start.elapsed().as_secs_f64());
            assert!(r.q.iter().all(|v| v.is_finite()), "{name} example {i}: non-finite q");
            assert!(joints_within_limits(&b, &r.q), "{name} example {i}: a joint slot left its limits");
            assert!(r.iterations <= opts.max_iterations);
            let e1 = max_error(&b, &t, &r.q, &idx, &targets);
            assert!((e1 - r.max_error_m).abs() < 1e-9, "{name} example {i}: reported error {} but FK gives {e1}", r.max_error_m);
            pass.final_sum += e1;
            pass.final_max = pass.final_max.max(e1);
            pass.iterations += r.iterations;
            pass.iterations_max = pass.iterations_max.max(r.iterations);
            pass.converged += (e1 < opts.tolerance_m) as usize;
        }
    }
    let n = N as f64;
    println!(
        "{name}: dof {} ({} unknowns), {N} examples; max point error per example at q_init: mean {:.2} mm, max {:.2} mm",
        m.dof(),
        ik_unknowns(m),
        1e3 * init_sum / n,
        1e3 * init_max
    );
    for (pass, opts) in passes.iter_mut().zip([&default, &tight]) {
        pass.times.sort_by(f64::total_cmp);
        println!(
            "  tolerance {:.0e} m: after IK mean {:.2e} mm, max {:.2e} mm; {}/{N} below tolerance; iterations mean {:.2}, max {}; \
             time per solve mean {:.0} us, median {:.0} us, max {:.0} us",
            opts.tolerance_m,
            1e3 * pass.final_sum / n,
            1e3 * pass.final_max,
            pass.converged,
            pass.iterations as f64 / n,
            pass.iterations_max,
            1e6 * pass.times.iter().sum::<f64>() / n,
            1e6 * pass.times[pass.times.len() / 2],
            1e6 * pass.times[pass.times.len() - 1],
        );
    }
    let [d, tt] = &passes;
    assert!(d.final_sum < 0.1 * init_sum, "{name}: mean final error {} is not below 10% of the initial {}", d.final_sum / n, init_sum / n);
    assert!(d.converged as f64 >= 0.9 * n, "{name}: only {} of {N} solves reached the tolerance", d.converged);
    assert!(tt.final_sum < 1e-3 * init_sum, "{name}: with a 1e-8 m tolerance the mean error is still {} m", tt.final_sum / n);
}

#[test]
fn wuji_synthesized_examples() {
    solves_synthesized_examples("wuji");
}

#[test]
fn allegro_synthesized_examples() {
    solves_synthesized_examples("allegro");
}

#[test]
fn barrett_synthesized_examples() {
    solves_synthesized_examples("barrett");
}

#[test]
fn human_mano_synthesized_examples() {
    solves_synthesized_examples("human");
}

/// The analytic Jacobian (revolute, prismatic, mimic, floating base) equals central differences.
#[test]
fn analytic_jacobian_matches_central_differences() {
    for name in ["wuji", "allegro", "barrett", "robotiq_2f85"] {
        let (b, t) = load(name);
        let m = &b.model;
        let sampler = Sampler::new(m, &t);
        let mut sc = Scratch::default();
        let mut worst: f64 = 0.0;
        for i in 0..20 {
            let e = sampler.example(4, i, &mut sc);
            let idx: Vec<usize> = (0..t.len()).step_by(37).collect();
            let ja = point_jacobian(m, &t, &e.q_contact, &idx, false);
            let jn = point_jacobian(m, &t, &e.q_contact, &idx, true);
            assert_eq!(ja.shape(), (3 * idx.len(), ik_unknowns(m)));
            worst = worst.max((&ja - &jn).abs().max());
        }
        println!("{name}: max |J_analytic - J_numerical| = {worst:.2e}");
        assert!(worst < 1e-6, "{name}: analytic Jacobian differs from central differences by {worst}");
    }
    // Ball joints: the MANO hand's template with its points made rigid (riding on their
    // dominant link instead of the skin), so that the analytic path is taken.
    let (b, mut t) = load("human");
    t.points.iter_mut().for_each(|p| p.skin = None);
    let m = &b.model;
    let sampler = Sampler::new(m, &t);
    let mut sc = Scratch::default();
    let mut worst: f64 = 0.0;
    for i in 0..20 {
        let e = sampler.example(4, i, &mut sc);
        let idx: Vec<usize> = (0..t.len()).step_by(37).collect();
        let ja = point_jacobian(m, &t, &e.q_contact, &idx, false);
        let jn = point_jacobian(m, &t, &e.q_contact, &idx, true);
        worst = worst.max((&ja - &jn).abs().max());
    }
    println!("human (rigid points, ball joints): max |J_analytic - J_numerical| = {worst:.2e}");
    assert!(worst < 1e-6, "ball-joint Jacobian differs from central differences by {worst}");
}

/// With `use_normals`, the points' normals are turned onto the target normals too.
#[test]
fn normals_option_matches_normals() {
    let (b, t) = load("wuji");
    let m = &b.model;
    let sampler = Sampler::new(m, &t);
    let mut sc = Scratch::default();
    let opts = IkOptions { use_normals: true, ..IkOptions::default() };
    let plan = m.fk_plan::<f64>();
    let (mut before, mut after, mut pos) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..50 {
        let e = sampler.example(8, i, &mut sc);
        let (idx, x, nrm) = example_targets(&e);
        let normal_err = |q: &[f64]| {
            let (_, n) = t.world_all(m, q, &plan.poses(q));
            idx.iter().zip(&nrm).map(|(&p, c)| (n[p] - c).norm()).fold(0.0, f64::max)
        };
        let r = dls_ik_with_normals(m, &t, &e.q_init, &idx, &x, &nrm, &opts);
        before = before.max(normal_err(&e.q_init));
        after = after.max(normal_err(&r.q));
        pos = pos.max(r.max_error_m);
        assert!(joints_within_limits(&b, &r.q));
    }
    println!("wuji with normals: max normal error {before:.3} -> {after:.2e}; max position error {:.4} mm", 1e3 * pos);
    assert!(after < 0.1 * before && pos < 1e-3);
}

#[test]
fn degenerate_inputs_do_not_panic() {
    let (b, t) = load("wuji");
    let m = &b.model;
    let opts = IkOptions::default();
    let sampler = Sampler::new(m, &t);
    let e = sampler.example(1, 0, &mut Scratch::default());
    let (idx, x, _) = example_targets(&e);
    let finite = |q: &[f64]| q.iter().all(|v| v.is_finite());

    // Zero points: q_init unchanged.
    let r = dls_ik(m, &t, &e.q_init, &[], &[], &opts);
    assert_eq!(r.q, e.q_init);
    assert_eq!((r.iterations, r.max_error_m), (0, 0.0));

    // Already at the solution (the sampler's f32 contacts are within 2e-6 m of f64 FK): no iteration.
    let r = dls_ik(m, &t, &e.q_contact, &idx, &x, &opts);
    assert_eq!(r.iterations, 0);
    assert!(r.max_error_m < 2e-6, "{}", r.max_error_m);

    // Two points pulled 10 m apart: unreachable; terminates with a finite, in-limit result.
    let far = [Point3::new(5.0, 0.0, 0.0), Point3::new(-5.0, 0.0, 0.0)];
    let start = Instant::now();
    let r = dls_ik(m, &t, &e.q_init, &idx[..2], &far, &opts);
    println!("unreachable: {} iterations, {:.0} us, error {:.3} m", r.iterations, 1e6 * start.elapsed().as_secs_f64(), r.max_error_m);
    assert!(r.iterations <= opts.max_iterations && finite(&r.q) && r.max_error_m.is_finite() && r.max_error_m > 4.0);
    assert!(joints_within_limits(&b, &r.q));

    // One point 1 km away: the floating base carries it there.
    let r = dls_ik(m, &t, &e.q_init, &idx[..1], &[Point3::new(1000.0, -300.0, 20.0)], &opts);
    assert!(r.iterations <= opts.max_iterations && finite(&r.q) && r.max_error_m < 1e-3, "{r:?}");

    // Absurdly far and non-finite targets, bad indices, mismatched lengths.
    let r = dls_ik(m, &t, &e.q_init, &idx[..2], &[Point3::new(1e300, 0.0, 0.0), Point3::new(-1e300, 1e300, 0.0)], &opts);
    assert!(finite(&r.q) && !r.max_error_m.is_nan() && r.iterations <= opts.max_iterations);
    let r = dls_ik(m, &t, &e.q_init, &[idx[0], idx[1]], &[Point3::new(f64::NAN, 0.0, 0.0), x[1]], &opts);
    assert!(finite(&r.q) && r.max_error_m < 1e-4, "the NaN target is ignored, the other matched: {r:?}");
    let r = dls_ik(m, &t, &e.q_init, &[usize::MAX, t.len()], &x[..2], &opts);
    assert_eq!(r.q, e.q_init);
    let r = dls_ik(m, &t, &e.q_init, &idx, &x[..1], &opts);
    assert!(finite(&r.q) && r.max_error_m < 1e-4);
    // The same point twice with two different targets: a compromise, no failure.
    let r = dls_ik(m, &t, &e.q_init, &[idx[0], idx[0]], &[x[0], x[0] + Vector3::new(0.0, 0.01, 0.0)], &opts);
    assert!(finite(&r.q) && (r.max_error_m - 0.005).abs() < 1e-4, "{r:?}");

    // Bad configurations.
    let r = dls_ik(m, &t, &e.q_init[..5], &idx, &x, &opts);
    assert_eq!(r.q, &e.q_init[..5]);
    assert!(r.max_error_m.is_infinite() && r.iterations == 0);
    let mut q = e.q_init.clone();
    q[3..9].copy_from_slice(&[0.0; 6]);
    q[0] = f64::NAN;
    q[12] = f64::INFINITY;
    q[15] = 1e9;
    let r = dls_ik(m, &t, &q, &idx, &x, &opts);
    assert!(finite(&r.q) && joints_within_limits(&b, &r.q) && r.max_error_m.is_finite());
    let mut q = e.q_init.clone();
    let a1 = [q[3], q[4], q[5]];
    q[6..9].copy_from_slice(&a1); // parallel 6D columns
    let r = dls_ik(m, &t, &q, &idx, &x, &opts);
    assert!(finite(&r.q) && r.max_error_m.is_finite());

    // Odd options.
    for o in [
        IkOptions { max_iterations: 0, ..IkOptions::default() },
        IkOptions { damping: 0.0, ..IkOptions::default() },
        IkOptions { damping: f64::NAN, tolerance_m: f64::NAN, ..IkOptions::default() },
        IkOptions { damping: -1.0, tolerance_m: -1.0, ..IkOptions::default() },
        IkOptions { damping: 1e9, ..IkOptions::default() },
        IkOptions { use_normals: true, normal_weight_m: f64::INFINITY, ..IkOptions::default() },
    ] {
        let r = dls_ik_with_normals(m, &t, &e.q_init, &idx, &x, &[Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 0.0)], &o);
        assert!(finite(&r.q) && r.max_error_m.is_finite() && r.iterations <= o.max_iterations, "{o:?}: {r:?}");
        assert!(joints_within_limits(&b, &r.q));
    }

    // MANO: zero points and an unreachable pair.
    let (hb, ht) = load("human");
    let he = Sampler::new(&hb.model, &ht).example(1, 0, &mut Scratch::default());
    let r = dls_ik(&hb.model, &ht, &he.q_init, &[], &[], &opts);
    assert_eq!(r.q, he.q_init);
    let (hidx, _, _) = example_targets(&he);
    let r = dls_ik(&hb.model, &ht, &he.q_init, &hidx[..2], &far, &opts);
    assert!(r.iterations <= opts.max_iterations && finite(&r.q) && r.max_error_m.is_finite());
    assert!(joints_within_limits(&hb, &r.q));
}

/// `fixed_base` moves the joints alone: the base slots come back exactly as
/// given, a fingertip target within reach of the finger is still reached, and
/// without the option the same solve moves the base.
#[test]
fn a_held_base_stays_put_while_the_joints_reach() {
    let (b, t) = load("wuji");
    let m = &b.model;
    let sampler = Sampler::new(m, &t);
    let mut sc = Scratch::default();
    let base = m.layout.joint_offset();
    assert!(base > 0, "the Wuji hand has a floating base");
    let (mut tried, mut reached) = (0, 0);
    for i in 0..20 {
        let e = sampler.example(5, i, &mut sc);
        let (idx, _, _) = example_targets(&e);
        // The first selected point on a finger (not on the palm, which only the base moves),
        // and a target 3 mm off it along its normal at q_contact: the joints can reach it.
        let moved_by_a_joint = |p: usize| m.path_joints(t.points[p].link).iter().any(|&j| matches!(m.joints[j].drive, JointDrive::Config { .. }));
        let Some(&p) = idx.iter().find(|&&p| moved_by_a_joint(p)) else { continue };
        tried += 1;
        let poses = m.fk_plan::<f64>().poses(&e.q_contact);
        let (x, n) = t.world_all(m, &e.q_contact, &poses);
        let target = [x[p] + n[p] * 0.003];
        let held = dls_ik(m, &t, &e.q_contact, &[p], &target, &IkOptions { fixed_base: true, ..IkOptions::default() });
        assert_eq!(&held.q[..base], &e.q_contact[..base], "example {i}: the held base moved");
        assert!(joints_within_limits(&b, &held.q));
        let free = dls_ik(m, &t, &e.q_contact, &[p], &target, &IkOptions::default());
        assert!(free.q[..base].iter().zip(&e.q_contact[..base]).any(|(a, c)| a != c), "example {i}: a free base is used");
        if held.max_error_m < 1e-3 {
            reached += 1;
        }
    }
    assert!(tried >= 15, "only {tried} of 20 examples select a point on a finger");
    assert!(reached * 2 >= tried, "the joints alone reached {reached} of {tried} targets 3 mm off the surface");
}
