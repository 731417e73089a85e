//! Tests of the policy stage with `recipes/policy/tiny.yaml` on the synthetic task.

use std::path::Path;

use super::data::Normaliser;
use super::synthetic::synthetic_episodes;
use super::train::{resume, run, train_policy, Start, EMA_FILE, INFO_FILE, MODEL_FILE, OPTIMIZER_FILE};
use super::*;

const TARGET_DIM: usize = 6;
const FRAMES: usize = 30;
/// More than the tiny recipe's 32, so training and inference downsample.
const CLOUD_POINTS: usize = 48;

fn tiny() -> PolicyRecipe {
    PolicyRecipe::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../recipes/policy/tiny.yaml")).expect("tiny recipe")
}

fn meta() -> PolicyMeta {
    PolicyMeta { target_kind: "latent".into(), target_dim: TARGET_DIM, latent_checkpoint: "test-latent".into(), task: "synthetic".into() }
}

fn with_steps(mut r: PolicyRecipe, steps: u64) -> PolicyRecipe {
    r.train.steps = Some(steps);
    r.train.epochs = None;
    r.train.warmup_steps = r.train.warmup_steps.min(steps / 4);
    r
}

fn quiet() -> impl FnMut(usize, usize, f32) {
    |_, _, _| {}
}

/// Sum of squared errors (normalised units) of the policy, teacher-forced on
/// `episodes` (prev = the true a_{t-1}, a_0 at t = 0), and of predicting the
/// training targets' mean.
fn errors(policy: &mut Policy, episodes: &[PolicyEpisode], mean: &[f32], norm: &Normaliser) -> (f64, f64) {
    let (mut e_pol, mut e_mean) = (0.0, 0.0);
    let n = |v: &[f32]| {
        let mut o = Vec::new();
        norm.normalise_into(v, &mut o);
        o
    };
    let mean_n = n(mean);
    for (i, ep) in episodes.iter().enumerate() {
        policy.reset(i as u64);
        for t in 0..ep.clouds.len() {
            let prev = &ep.targets[t.max(1) - 1];
            let pred = n(&policy.act(&ep.clouds[t], prev).expect("act"));
            let truth = n(&ep.targets[t]);
            e_pol += pred.iter().zip(&truth).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>();
            e_mean += mean_n.iter().zip(&truth).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>();
        }
    }
    (e_pol, e_mean)
}

fn train_and_score(steps: u64, dir: &Path) -> f64 {
    let train_eps = synthetic_episodes(24, FRAMES, CLOUD_POINTS, TARGET_DIM, 1);
    let test_eps = synthetic_episodes(6, FRAMES, CLOUD_POINTS, TARGET_DIM, 2);
    let recipe = with_steps(tiny(), steps);
    let (mut policy, report) = train_policy(&train_eps, &recipe, meta(), dir, &mut quiet()).expect("train");
    assert_eq!(report.steps_run, steps);
    let all: Vec<&Vec<f32>> = train_eps.iter().flat_map(|e| &e.targets).collect();
    let mean: Vec<f32> = (0..TARGET_DIM).map(|k| all.iter().map(|v| v[k]).sum::<f32>() / all.len() as f32).collect();
    let norm = policy.info().norm.target.clone();
    let (e_pol, e_mean) = errors(&mut policy, &test_eps, &mean, &norm);
    e_pol / e_mean
}

#[test]
fn policy_learns_a_cloud_dependent_target() {
    let dir = tempfile::tempdir().unwrap();
    let trained = train_and_score(tiny().train.steps.unwrap(), dir.path());
    // Control: the same evaluation after one step is far from the bar, so the bar can fail.
    let control = train_and_score(1, &dir.path().join("control"));
    eprintln!("error ratio vs predicting the mean: trained {trained:.3}, after one step {control:.3}");
    assert!(control > 0.5, "an untrained policy should not pass the bar (ratio {control:.3})");
    assert!(trained < 0.5, "the trained policy's error is {trained:.3} of the mean predictor's; expected < 0.5");
}

#[test]
fn checkpoint_round_trip_gives_identical_actions() {
    let dir = tempfile::tempdir().unwrap();
    let eps = synthetic_episodes(4, 12, CLOUD_POINTS, TARGET_DIM, 5);
    let (mut a, _) = train_policy(&eps, &with_steps(tiny(), 8), meta(), dir.path(), &mut quiet()).unwrap();
    let mut b = Policy::load(dir.path()).unwrap();
    assert_eq!(b.meta(), &meta());
    b.expect("latent", "test-latent").unwrap();
    assert!(b.expect("latent", "other").unwrap_err().to_string().contains("`test-latent`"));
    assert!(b.expect("contact-slots", "test-latent").is_err());
    for p in [&mut a, &mut b] {
        p.reset(7);
    }
    for t in 0..10 {
        let prev = &eps[0].targets[t.max(1) - 1];
        assert_eq!(a.will_resample(), b.will_resample());
        let (x, y) = (a.act(&eps[0].clouds[t], prev).unwrap(), b.act(&eps[0].clouds[t], prev).unwrap());
        assert_eq!(x, y, "step {t}");
        assert_eq!(x.len(), TARGET_DIM);
    }
    // reset() restarts the episode: the same seed gives the same first action.
    a.reset(7);
    let first = a.act(&eps[0].clouds[0], &eps[0].targets[0]).unwrap();
    b.reset(7);
    assert_eq!(first, b.act(&eps[0].clouds[0], &eps[0].targets[0]).unwrap());
}

#[test]
fn training_is_deterministic_and_resumes_exactly() {
    let eps = synthetic_episodes(4, 12, CLOUD_POINTS, TARGET_DIM, 5);
    let mut r = with_steps(tiny(), 12);
    r.train.checkpoint_every = 5;
    let (d1, d2, d3) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    train_policy(&eps, &r, meta(), d1.path(), &mut quiet()).unwrap();
    train_policy(&eps, &r, meta(), d2.path(), &mut quiet()).unwrap();
    // Interrupted after step 7 (the checkpoint of step 5 survives), then resumed.
    run(&eps, &r, meta(), d3.path(), Start::Fresh, Some(7), &mut quiet()).unwrap();
    let (_, rep) = resume(&eps, &r, meta(), d3.path(), &mut quiet()).unwrap();
    assert_eq!(rep.resumed_from, Some(5));
    // (optimizer.bin is not compared byte for byte: burn serialises its state map in hash order.)
    for f in [EMA_FILE, MODEL_FILE] {
        let a = std::fs::read(d1.path().join(f)).unwrap();
        assert!(a == std::fs::read(d2.path().join(f)).unwrap(), "{f} differs between two identical trainings");
        assert!(a == std::fs::read(d3.path().join(f)).unwrap(), "{f} differs after an interrupted + resumed training");
    }
    assert!(d3.path().join(OPTIMIZER_FILE).is_file());
    // A different recipe is refused when resuming.
    let mut other = r.clone();
    other.seed += 1;
    let e = resume(&eps, &other, meta(), d3.path(), &mut quiet()).unwrap_err().to_string();
    assert!(e.contains("another recipe"), "{e}");
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let eps = synthetic_episodes(3, 10, CLOUD_POINTS, TARGET_DIM, 9);
    let r = with_steps(tiny(), 2);
    let (mut p, _) = train_policy(&eps, &r, meta(), dir.path(), &mut quiet()).unwrap();
    let cloud = &eps[0].clouds[0];
    let prev = &eps[0].targets[0];
    let msg = |e: PolicyError| e.to_string();
    let few = msg(p.act(&cloud[..10], prev).unwrap_err());
    assert!(few.contains("10 points") && few.contains("32"), "{few}");
    let short = msg(p.act(cloud, &prev[..3]).unwrap_err());
    assert!(short.contains("3 values") && short.contains("target_dim is 6"), "{short}");
    let mut nan = cloud.clone();
    nan[4][1] = f32::NAN;
    let e = msg(p.act(&nan, prev).unwrap_err());
    assert!(e.contains("point 4") && e.contains("not finite"), "{e}");
    let mut inf_prev = prev.clone();
    inf_prev[2] = f32::INFINITY;
    assert!(msg(p.act(cloud, &inf_prev).unwrap_err()).contains("value 2"));
    assert!(p.act(cloud, prev).is_ok(), "the policy still works after refused inputs");

    // Training data.
    let mut bad = eps.clone();
    bad[1].targets.pop();
    let e = msg(train_policy(&bad, &r, meta(), &dir.path().join("x"), &mut quiet()).unwrap_err());
    assert!(e.contains("episode 1") && e.contains("10 clouds and 9 targets"), "{e}");
    let mut bad = eps.clone();
    bad[2].clouds[3].truncate(5);
    let e = msg(train_policy(&bad, &r, meta(), &dir.path().join("x"), &mut quiet()).unwrap_err());
    assert!(e.contains("episode 2, frame 3") && e.contains("5 points"), "{e}");
    let e = msg(train_policy(&eps, &r, PolicyMeta { target_dim: 4, ..meta() }, &dir.path().join("x"), &mut quiet()).unwrap_err());
    assert!(e.contains("target_dim is 4"), "{e}");
    let e = msg(train_policy(&eps, &r, PolicyMeta { target_kind: "joints".into(), ..meta() }, &dir.path().join("x"), &mut quiet()).unwrap_err());
    assert!(e.contains("target_kind"), "{e}");
    assert!(train_policy(&[], &r, meta(), &dir.path().join("x"), &mut quiet()).is_err());

    // Checkpoints: a corrupted weight file, a foreign format, a missing directory.
    let ck = dir.path();
    let ema = std::fs::read(ck.join(EMA_FILE)).unwrap();
    std::fs::write(ck.join(EMA_FILE), &ema[..ema.len() / 2]).unwrap();
    let e = msg(Policy::load(ck).unwrap_err());
    assert!(e.contains(EMA_FILE) && e.contains("does not match"), "{e}");
    std::fs::write(ck.join(EMA_FILE), &ema).unwrap();
    assert!(Policy::load(ck).is_ok());
    let info = std::fs::read_to_string(ck.join(INFO_FILE)).unwrap();
    std::fs::write(ck.join(INFO_FILE), info.replacen("\"format\": 1", "\"format\": 99", 1)).unwrap();
    let e = msg(Policy::load(ck).unwrap_err());
    assert!(e.contains("format 99"), "{e}");
    std::fs::write(ck.join(INFO_FILE), "{ not json").unwrap();
    assert!(msg(Policy::load(ck).unwrap_err()).contains(INFO_FILE));
    let e = msg(Policy::load(&ck.join("nowhere")).unwrap_err());
    assert!(e.contains("policy checkpoint"), "{e}");
}

#[test]
fn shipped_recipes_parse_and_errors_name_the_field() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recipes/policy");
    for f in ["default.yaml", "paper.yaml", "tiny.yaml"] {
        PolicyRecipe::load(&root.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    PolicyRecipe::load_or_default(None).expect("the embedded default");
    let text = std::fs::read_to_string(root.join("tiny.yaml")).unwrap();
    let e = PolicyRecipe::from_yaml(Path::new("t.yaml"), &text.replace("horizon: 8", "horizon: 9")).unwrap_err().to_string();
    assert!(e.contains("t.yaml") && e.contains("`horizon` (9)"), "{e}");
    let e = PolicyRecipe::from_yaml(Path::new("t.yaml"), &text.replace("n_groups: 8", "n_groups: 5")).unwrap_err().to_string();
    assert!(e.contains("unet.down_dims") && e.contains("n_groups"), "{e}");
    let e = PolicyRecipe::from_yaml(Path::new("t.yaml"), &text.replace("seed: 0", "seed: 0\nbogus: 1")).unwrap_err().to_string();
    assert!(e.contains("t.yaml:") && e.contains("bogus"), "{e}");
    let e = PolicyRecipe::from_yaml(Path::new("t.yaml"), &text.replace("  steps: 300", "  steps: 300\n  epochs: 3")).unwrap_err().to_string();
    assert!(e.contains("exactly one of `train.epochs` and `train.steps`"), "{e}");
}

#[test]
fn epochs_set_the_number_of_steps() {
    let mut r = tiny();
    r.train.steps = None;
    r.train.epochs = Some(3);
    // 100 windows, batch 32: 4 steps per epoch.
    assert_eq!(r.total_steps(100), 12);
    let eps = synthetic_episodes(2, 10, CLOUD_POINTS, TARGET_DIM, 3);
    let data = super::data::Dataset::new(&eps, &r, TARGET_DIM).unwrap();
    // Windows per episode: starts -(n_obs-1) ..= len - horizon + n_action - 1 = -1 ..= 5.
    assert_eq!(data.windows.len(), 2 * 7);
    let per_epoch = r.steps_per_epoch(data.windows.len()) as usize;
    let mut seen: Vec<usize> = (0..per_epoch as u64).flat_map(|s| data.batch_windows(r.seed, s, r.train.batch_size)).collect();
    seen.sort();
    assert_eq!(seen, (0..data.windows.len()).collect::<Vec<_>>(), "an epoch visits every window once");
}
