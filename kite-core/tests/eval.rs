//! Labels and the Oracle-Intent evaluation end to end on the tiny recipe:
//! demonstrations -> contact extraction -> z_t = psi(c_t) -> a labels file that
//! round-trips -> closed-loop rollouts of another body in MuJoCo -> table files.
//! (Success rates need the default recipe; see `kite eval --table`.)

use std::path::{Path, PathBuf};

use kite_core::contact::labels::{checkpoint_id, label_demos, Labels};
use kite_core::contact::SlotRule;
use kite_core::embodiment::Embodiment;
use kite_core::eval::table::{csv, markdown, write_table};
use kite_core::eval::{eval_oracle, held_out_labels, HELD_OUT_DEMO_SEED};
use kite_core::geometry::{default_cache_dir, Template};
use kite_core::latent::data::BodyData;
use kite_core::latent::recipe::Recipe;
use kite_core::latent::train::{self, Checkpoint, Start};
use kite_core::plugin::runtime::PsiEncoder;
use kite_core::runtime::press::PressSettings;
use kite_core::runtime::{IntentSource, LabelIntents};
use kite_core::sim::Observation;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// The tiny recipe (Robotiq, Barrett) trained into `dir`; returns the checkpoint directory.
fn tiny_checkpoint(dir: &Path) -> PathBuf {
    let r = Recipe::load(&root().join("recipes/tiny.yaml")).unwrap().0;
    let bodies: Vec<Embodiment> = ["robotiq_2f85", "barrett"].iter().map(|n| Embodiment::load(root().join(format!("embodiments/{n}.yaml"))).unwrap()).collect();
    let templates: Vec<Template> = bodies.iter().map(|b| Template::load_or_build(b, &default_cache_dir()).unwrap().0).collect();
    let data: Vec<BodyData> = bodies.iter().zip(&templates).map(|(b, t)| BodyData::new(b, t, &r.model, r.seed)).collect();
    train::train(&data, &r, dir, Start::Fresh, &|_| {}).unwrap();
    Checkpoint::dir(dir)
}

#[test]
fn labels_round_trip_and_drive_an_oracle_rollout() {
    let work = tempfile::tempdir().unwrap();
    let ckpt = tiny_checkpoint(&work.path().join("latent"));
    let task = root().join("tasks/cube_pick.yaml");

    // Held-out demonstrations, labelled; a second call reuses both files.
    let (labels, demos) = held_out_labels(&task, "robotiq_2f85", 2, &ckpt, SlotRule::Mean, work.path(), &mut |_, _, _| {}).unwrap();
    assert!(demos.file_name().unwrap().to_string_lossy().contains(&format!("seed{HELD_OUT_DEMO_SEED}")));
    assert_eq!(labels.episodes.len() + labels.meta.discarded.len(), 2);
    assert_eq!(labels.episodes.len(), 2, "both picks touch the cube");
    let mtime = std::fs::metadata(&demos).unwrap().modified().unwrap();
    let (again, _) = held_out_labels(&task, "robotiq_2f85", 2, &ckpt, SlotRule::Mean, work.path(), &mut |_, _, _| {}).unwrap();
    assert_eq!(again.meta, labels.meta);
    assert_eq!(std::fs::metadata(&demos).unwrap().modified().unwrap(), mtime);

    // z_t is psi(c_t), frame by frame, and the file round-trips (contacts as f32).
    let psi = PsiEncoder::from_checkpoint(&ckpt).unwrap();
    let ep = &labels.episodes[0];
    assert_eq!(ep.z.len(), ep.meta.frames);
    assert!((2..=6).contains(&ep.meta.indices.len()));
    let z5 = psi.encode_batch(&[ep.contacts[5].clone()]).unwrap();
    assert_eq!(z5[0], ep.z[5]);
    let path = work.path().join("l.safetensors");
    labels.save(&path).unwrap();
    let back = Labels::load(&path).unwrap();
    assert_eq!(back.meta, labels.meta);
    assert_eq!(back.episodes[1].z, labels.episodes[1].z);
    let c = (back.episodes[1].contacts[7][0][2] - labels.episodes[1].contacts[7][0][2]).abs();
    assert!(c < 1e-6, "{c}");
    assert_eq!(labels.meta.latent_id, checkpoint_id(&ckpt).unwrap());

    // The oracle source replays the episode with the matching seed, frame k + 1 at step k, holding the last.
    let mut src = LabelIntents::new("l", back).unwrap();
    let obs = Observation { time_s: 0.0, points: Vec::new() };
    assert!(src.reset(12345).is_err());
    src.reset(labels.episodes[1].meta.seed).unwrap();
    assert_eq!(src.next(&obs, 0).unwrap().unwrap(), labels.episodes[1].z[1]);
    let last = labels.episodes[1].z.last().unwrap().clone();
    assert_eq!(src.next(&obs, 10_000).unwrap().unwrap(), last);

    // Closed-loop rollouts of the Barrett hand; every episode runs and reports finite diagnostics.
    let rec = work.path().join("rollouts.mcap");
    let mut calls = 0;
    let cell = eval_oracle(&task, "barrett", &labels, &ckpt, 2, PressSettings::off(), Some(&rec), &mut |_, _, _| calls += 1).unwrap();
    assert_eq!(calls, 2);
    assert_eq!(cell.episodes.len(), 2);
    for e in &cell.episodes {
        assert!(e.steps >= 1 && e.steps <= 120, "{e:?}");
        assert!(
            e.decoder_contact_mm.is_some_and(f64::is_finite) && e.measured_contact_mm.is_some_and(f64::is_finite) && e.tracking_base_mm.is_finite(),
            "{e:?}"
        );
        assert!(e.error.is_none(), "{e:?}");
    }
    assert_eq!(cell.successes(), cell.episodes.iter().filter(|e| e.success).count());
    let bytes = std::fs::read(&rec).unwrap();
    assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");

    // Table files: one CSV row per cell beside the paper's figure.
    let md = markdown("oracle", std::slice::from_ref(&cell));
    assert!(md.contains("Robotiq -> Barrett") && md.contains("100%"), "{md}");
    let table = csv("oracle", std::slice::from_ref(&cell));
    assert_eq!(table.lines().count(), 2);
    assert!(table.lines().nth(1).unwrap().starts_with("oracle,cube_pick,robotiq_2f85,barrett,2,"));
    let columns = |i: usize| table.lines().nth(i).unwrap().split(',').count();
    assert_eq!(columns(0), columns(1), "every header column has a value: {table}");
    write_table(work.path(), "t", "oracle", &[cell]).unwrap();
    for ext in ["md", "csv", "png"] {
        assert!(work.path().join(format!("t.{ext}")).exists());
    }

    // A body outside the checkpoint's family, and labels of another checkpoint, are refused.
    let e = eval_oracle(&task, "allegro", &labels, &ckpt, 1, PressSettings::off(), None, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("allegro") && e.contains("family"), "{e}");
    let mut other = labels.clone();
    other.meta.latent_id = "0".repeat(64);
    let e = eval_oracle(&task, "barrett", &other, &ckpt, 1, PressSettings::off(), None, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("label the demonstrations again"), "{e}");
}

#[test]
fn labelling_bad_input_is_a_clear_error() {
    let work = tempfile::tempdir().unwrap();
    let not_mcap = work.path().join("x.mcap");
    std::fs::write(&not_mcap, b"hello").unwrap();
    let e = label_demos(&not_mcap, work.path(), None, &mut |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("x.mcap") && e.contains("MCAP"), "{e}");
    let e = Labels::load(&not_mcap).unwrap_err().to_string();
    assert!(e.contains("x.mcap") && e.contains("not a labels file"), "{e}");
}

#[test]
fn a_retargeted_policy_drives_rollouts_and_belongs_to_its_latent_space() {
    use kite_core::eval::eval_policy;
    use kite_core::policy::retarget::{retarget_policy, RetargetInfo, RetargetOptions};
    use kite_core::policy::PolicyRecipe;
    use kite_core::runtime::policy::PolicyIntents;

    let work = tempfile::tempdir().unwrap();
    let ckpt = tiny_checkpoint(&work.path().join("latent"));
    let task = root().join("tasks/cube_pick.yaml");
    let demos = work.path().join("train.mcap");
    kite_core::sim::demos::record(&task, "robotiq_2f85", 2, 0, Default::default(), &demos, None, &mut |_, _, _| {}).unwrap();
    let recipe = PolicyRecipe::load(&root().join("recipes/policy/tiny.yaml")).unwrap();
    for (kind, mode, dim) in [("latent", "full", 32), ("contact-slots", "no-latent", 2 * 6)] {
        let out = work.path().join(kind);
        let opts = RetargetOptions { task_path: &task, demos: &demos, latent: &ckpt, recipe: &recipe, out_dir: &out, target_kind: kind, resume: false };
        let (report, info) = retarget_policy(&opts, &mut |_, _, _, _| {}).unwrap();
        assert!(report.total_steps > 0);
        // Resuming a finished training continues from its last checkpoint: nothing left to run.
        let (again, info_again) = retarget_policy(&RetargetOptions { resume: true, ..opts }, &mut |_, _, _, _| {}).unwrap();
        assert_eq!((again.resumed_from, again.steps_run), (Some(report.total_steps), 0));
        assert_eq!(info_again, info);
        assert_eq!((info.episodes, info.target_kind.as_str(), info.initial_target.len()), (2, kind, dim));
        assert_eq!(info.slots, (kind == "contact-slots").then_some(2), "cube: two slots (appendix B.2)");
        assert_eq!(RetargetInfo::load(&out).unwrap(), info);
        let cell = eval_policy(&task, "barrett", &out, &ckpt, 1, 1, PressSettings::off(), None, &mut |_, _, _| {}).unwrap();
        assert_eq!((cell.mode.as_str(), cell.episodes.len()), (mode, 1));
        assert!(cell.episodes[0].steps >= 1 && cell.episodes[0].decoder_contact_mm.is_none(), "{:?}", cell.episodes[0]);
    }
    // Another latent space (a second tiny training, another seed) refuses the policy.
    let mut r = Recipe::load(&root().join("recipes/tiny.yaml")).unwrap().0;
    r.seed = 99;
    let bodies: Vec<Embodiment> = ["robotiq_2f85", "barrett"].iter().map(|n| Embodiment::load(root().join(format!("embodiments/{n}.yaml"))).unwrap()).collect();
    let templates: Vec<Template> = bodies.iter().map(|b| Template::load_or_build(b, &default_cache_dir()).unwrap().0).collect();
    let data: Vec<BodyData> = bodies.iter().zip(&templates).map(|(b, t)| BodyData::new(b, t, &r.model, r.seed)).collect();
    let other = work.path().join("other");
    train::train(&data, &r, &other, Start::Fresh, &|_| {}).unwrap();
    let e = PolicyIntents::load(&work.path().join("latent"), &Checkpoint::dir(&other)).err().expect("another latent space").to_string();
    assert!(e.contains("retarget-policy"), "{e}");
}

#[test]
fn sufficiency_pairs_come_from_the_target_demonstrations_and_bad_input_is_refused() {
    use kite_core::eval::sufficiency::{demo_pairs, run, SufficiencyOptions};
    use kite_core::geometry::SurfaceGraph;
    let work = tempfile::tempdir().unwrap();
    let task = root().join("tasks/bottle_pump.yaml");
    let demos = work.path().join("allegro.mcap");
    kite_core::sim::demos::record(&task, "allegro", 1, 2000, Default::default(), &demos, None, &mut |_, _, _| {}).unwrap();
    let ep = &kite_core::sim::demos::read_demos(&demos).unwrap().episodes[0];
    assert!(ep.success, "the scripted Allegro pumps the bottle");
    let body = Embodiment::load(root().join("embodiments/allegro.yaml")).unwrap();
    let template = Template::load_or_build(&body, &default_cache_dir()).unwrap().0;
    let graph = SurfaceGraph::build(&template, &body.model);
    let mut scene = kite_core::sim::kinematic::ObjectScene::new(&kite_core::sim::Task::load(&task).unwrap()).unwrap();
    let objects = kite_core::contact::labels::episode_observations(ep, Default::default(), Some(&mut scene)).unwrap();
    let pairs = demo_pairs(&template, &body, &graph, ep, &objects);
    assert_eq!(pairs.len(), ep.frames.len() - 1);
    let plan = body.model.fk_plan::<f64>();
    for (i, p) in pairs.iter().enumerate() {
        let (prev, now) = (&ep.frames[i], &ep.frames[i + 1]);
        assert!((2..=6).contains(&p.k));
        assert_eq!(p.indices, pairs[0].indices, "one selection per trajectory");
        assert_eq!(p.q_init, prev.q);
        assert_eq!(&p.q_goal, now.q_target.as_ref().unwrap());
        // the contacts are the selected template points at the measured q_t, by FK here
        let poses = plan.poses(&now.q);
        for j in 0..p.k {
            let t = &template.points[p.indices[j] as usize];
            let x = poses[t.link] * nalgebra::Point3::from(t.local_position);
            let n = poses[t.link].rotation * t.local_normal;
            let c = p.contacts[j];
            assert!(
                (x - nalgebra::Point3::new(c[0], c[1], c[2])).norm() < 1e-9 && (n - nalgebra::Vector3::new(c[3], c[4], c[5])).norm() < 1e-9,
                "pair {i} contact {j}"
            );
        }
    }

    // Training batches: a quarter of the rows from the pairs, the rest the synthesized stream.
    let r = Recipe::load(&root().join("recipes/tiny.yaml")).unwrap().0;
    let mut data = BodyData::new(&body, &template, &r.model, r.seed);
    assert_eq!(data.demo_rows(8), 0);
    let plain = data.training_batch(3, 8);
    data.demo_pairs = pairs.clone();
    data.demo_fraction = 0.25;
    assert_eq!(data.demo_rows(8), 2);
    let mixed = data.training_batch(3, 8);
    assert_eq!(mixed.examples[..6], data.batch(data.seed, 24, 6).examples[..]);
    assert_eq!(mixed.examples[..6], plain.examples[..6]);
    for e in &mixed.examples[6..] {
        assert!(pairs.contains(e), "a demonstration row is one of the pairs");
    }
    assert_eq!(data.training_batch(3, 8).examples, mixed.examples, "deterministic per step");

    // Bad input.
    let ckpt = tiny_checkpoint(&work.path().join("latent"));
    let opts = |n_demo: &'static [usize], demo_fraction: f64, target: &'static str| SufficiencyOptions {
        task_path: &task,
        source: "wuji",
        target,
        n_demo,
        episodes: 2,
        latent: &ckpt,
        steps: 2,
        demo_fraction,
        decoder_iterations: 1,
        press: PressSettings::off(),
        out: work.path(),
        reuse: false,
    };
    let err = |o: SufficiencyOptions| run(&o, &mut |_| {}).map(|_| ()).unwrap_err().to_string();
    assert!(err(opts(&[], 0.25, "allegro")).contains("no N_demo values"));
    assert!(err(opts(&[0], 0.0, "allegro")).contains("expected a fraction in (0, 1]"));
    let e = err(opts(&[0], 0.25, "allegro"));
    assert!(e.contains("has no `allegro`") && e.contains("robotiq_2f85, barrett"), "{e}");
}
