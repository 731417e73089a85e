//! Kinematics-only sufficiency (paper Sec. 4.4, figure "Effect of adding
//! target-task demonstrations to the action decoder"): N_demo demonstrations
//! of the task on the *target* body are added to its decoder's training, and
//! the Oracle-Intent success of the cell is measured for each N_demo.
//!
//! For every N_demo (the paper: 0, 10, 50, 200, bottle pumping on the Allegro):
//!
//! 1. the target's scripted demonstrations (seed [`TARGET_DEMO_SEED`], apart
//!    from the held-out source episodes) are recorded once; the first N_demo
//!    successful ones are used;
//! 2. each is turned into decoder pairs by the same contact extraction as the
//!    source labels (appendix A.2.1): the trajectory's selected template points,
//!    and for every frame t >= 1 the pair (c_t at the measured q_t; q_init =
//!    q_{t-1} measured; q_goal = the configuration commanded at t), which is how
//!    the runtime applies the decoder (z of the next frame from the current q);
//! 3. the whole family is trained on, warm-started from the base checkpoint
//!    for `steps` steps of its recipe, the target's batches carrying a share
//!    `demo_fraction` of demonstration pairs. N_demo = 0 gets the same
//!    fine-tuning without pairs, so that every point has had the same training;
//! 4. the held-out source demonstrations are labelled with the new psi and the
//!    cell is rolled out (Oracle Intent).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{eval_oracle, held_out_labels, input, CellResult, EvalError};
use crate::contact::contacts_at;
use crate::contact::labels::checkpoint_id;
use crate::contact::labels::{episode_observations, extract_episode, ContactSource};
use crate::contact::ObjectObservation;
use crate::embodiment::Embodiment;
use crate::geometry::{default_cache_dir, SurfaceGraph, Template};
use crate::io::write_atomic;
use crate::latent::data::BodyData;
use crate::latent::train::{checkpoint_family_paths, train, Checkpoint, Start};
use crate::sim::demos::{read_demos, DemoEpisode};
use crate::sim::Task;
use crate::synth::{Example, CONTACT_FEATURES, K_MAX};
use crate::viz::bars::{bar_chart, BarChart, BarGroup};

/// The paper's N_demo values.
pub const PAPER_N_DEMO: [usize; 4] = [0, 10, 50, 200];
/// Base seed of the target's demonstrations (the held-out source episodes use
/// [`super::HELD_OUT_DEMO_SEED`], training demonstrations of sources seed 0).
pub const TARGET_DEMO_SEED: u64 = 2_000;
/// Default share of the target's training batch taken from demonstration pairs.
pub const DEFAULT_DEMO_FRACTION: f64 = 0.25;
/// Default fine-tuning steps per point (a quarter of the default recipe's run).
pub const DEFAULT_FINETUNE_STEPS: u64 = 500;

pub struct SufficiencyOptions<'a> {
    pub task_path: &'a Path,
    pub source: &'a str,
    pub target: &'a str,
    /// N_demo values, in the order to run them.
    pub n_demo: &'a [usize],
    /// Held-out source episodes per point.
    pub episodes: usize,
    /// The base checkpoint (its family must hold the target).
    pub latent: &'a Path,
    pub steps: u64,
    pub demo_fraction: f64,
    pub decoder_iterations: usize,
    /// The press after the decoder.
    pub press: crate::runtime::press::PressSettings,
    /// Everything goes under `<out>/sufficiency/`.
    pub out: &'a Path,
    /// Keep points of `<stem>.json` measured with the same settings (base
    /// checkpoint, steps, share, episodes, decoder iterations) instead of
    /// training and rolling them out again.
    pub reuse: bool,
}

/// One point of the curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SufficiencyPoint {
    pub n_demo: usize,
    /// Decoder pairs from those demonstrations.
    pub pairs: usize,
    /// The checkpoint fine-tuned from (content id) and the share of demonstration rows.
    pub base_latent_id: String,
    pub demo_fraction: f64,
    pub finetune_steps: u64,
    pub finetune_s: f64,
    pub checkpoint: PathBuf,
    pub result: CellResult,
}

/// What a progress report is about.
pub enum Stage<'a> {
    TargetDemos { done: usize, total: usize },
    Training { n_demo: usize, step: u64, steps: u64 },
    Rollouts { n_demo: usize, done: usize, total: usize, successes: usize },
    Done(&'a SufficiencyPoint),
}

/// Decoder pairs of one target demonstration (see the module docs); none when
/// the extraction finds no contact.
pub fn demo_pairs(template: &Template, body: &Embodiment, graph: &SurfaceGraph, ep: &DemoEpisode, objects: &[ObjectObservation]) -> Vec<Example> {
    let Some(x) = extract_episode(template, body, graph, ep, objects, None, crate::contact::SlotRule::default()) else {
        return Vec::new();
    };
    let k = x.indices.len().min(K_MAX);
    let mut indices = [-1i32; K_MAX];
    for (o, &i) in indices.iter_mut().zip(&x.indices[..k]) {
        *o = i as i32;
    }
    ep.frames
        .windows(2)
        .map(|w| {
            let (prev, now) = (&w[0], &w[1]);
            let mut contacts = [[0.0; CONTACT_FEATURES]; K_MAX];
            for (c, v) in contacts.iter_mut().zip(contacts_at(template, &body.model, &now.q, &x.indices[..k])) {
                *c = v;
            }
            let q_goal = now.q_target.clone().unwrap_or_else(|| now.q.clone());
            Example { k, indices, contacts, q_contact: now.q.clone(), q_init: prev.q.clone(), mask: vec![true; q_goal.len()], q_goal }
        })
        .collect()
}

/// Runs the study; writes `<out>/sufficiency/<stem>.{md,csv,png,json}` after
/// every point (so an interrupted run keeps what it measured). Returns the
/// points and the path stem.
pub fn run(opts: &SufficiencyOptions<'_>, progress: &mut dyn FnMut(Stage<'_>)) -> Result<(Vec<SufficiencyPoint>, PathBuf), EvalError> {
    if opts.n_demo.is_empty() {
        return Err(input("no N_demo values; expected e.g. 0,10,50,200"));
    }
    if !(opts.demo_fraction > 0.0 && opts.demo_fraction <= 1.0) {
        return Err(input(format!("demonstration share {}; expected a fraction in (0, 1]", opts.demo_fraction)));
    }
    if opts.steps == 0 {
        return Err(input("0 fine-tuning steps; expected at least 1"));
    }
    let task = Task::load(opts.task_path).map_err(input)?;
    let target_yaml = task.body_path(opts.target).map_err(input)?;
    let dir = opts.out.join("sufficiency");
    std::fs::create_dir_all(&dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    let stem = format!("sufficiency_{}_{}_{}", task.name(), opts.source, opts.target);

    // The base checkpoint's family, with the target in it.
    let base = Checkpoint::read_info(opts.latent).map_err(input)?;
    // Bodies the task knows come from its bodies directory; others (if any) as `kite eval-decoder` finds them.
    let paths: Vec<PathBuf> = match base.family.iter().map(|m| task.body_path(&m.name).ok()).collect::<Option<Vec<_>>>() {
        Some(p) => p,
        None => checkpoint_family_paths(&base, Path::new("recipes")),
    };
    let mut bodies = Vec::new();
    for p in &paths {
        bodies.push(Embodiment::load(p).map_err(input)?);
    }
    let target_body = Embodiment::load(&target_yaml).map_err(input)?;
    let target_index = bodies.iter().position(|b| b.model.name == target_body.model.name).ok_or_else(|| {
        input(format!(
            "{}: the checkpoint's family ({}) has no `{}`",
            opts.latent.display(),
            base.family.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", "),
            opts.target
        ))
    })?;
    let mut templates = Vec::new();
    for b in &bodies {
        templates.push(Template::load_or_build(b, &default_cache_dir()).map_err(input)?.0);
    }

    let base_id = checkpoint_id(opts.latent).map_err(input)?;
    let stored: Vec<SufficiencyPoint> = if opts.reuse {
        std::fs::read_to_string(dir.join(format!("{stem}.json"))).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default()
    } else {
        Vec::new()
    };
    let same = |p: &SufficiencyPoint, n: usize| {
        p.n_demo == n
            && p.base_latent_id == base_id
            && p.demo_fraction == opts.demo_fraction
            && p.finetune_steps == opts.steps
            && p.result.episodes.len() + p.result.discarded == opts.episodes
            && p.result.decoder_iterations == opts.decoder_iterations
            && p.result.press == opts.press
            && p.result.source == opts.source
            && p.result.target == opts.target
    };
    // 1-2: the target's demonstrations, as decoder pairs per successful episode.
    let most = opts.n_demo.iter().copied().filter(|&n| !stored.iter().any(|p| same(p, n))).max().unwrap_or(0);
    let mut per_demo: Vec<Vec<Example>> = Vec::new();
    if most > 0 {
        let end = crate::sim::demos::DemoEnd::default();
        let demos_path = dir.join(crate::sim::demos::recording_name(task.name(), opts.target, TARGET_DEMO_SEED, most, end));
        if !demos_path.exists() {
            crate::sim::demos::record(opts.task_path, opts.target, most, TARGET_DEMO_SEED, end, &demos_path, None, &mut |done, total, _| {
                progress(Stage::TargetDemos { done, total })
            })
            .map_err(input)?;
        }
        let demos = read_demos(&demos_path).map_err(input)?;
        let (t, b) = (&templates[target_index], &bodies[target_index]);
        let graph = SurfaceGraph::build(t, &b.model);
        let source = ContactSource::default();
        let mut scene = source.scene(&task).map_err(input)?;
        for e in demos.episodes.iter().filter(|e| e.success) {
            let objects = episode_observations(e, source, scene.as_mut()).map_err(|err| input(format!("{}: {err}", demos_path.display())))?;
            let pairs = demo_pairs(t, b, &graph, e, &objects);
            if !pairs.is_empty() {
                per_demo.push(pairs);
            }
        }
        if per_demo.len() < most {
            return Err(input(format!(
                "{}: {} of {most} target demonstrations succeeded with contact; N_demo = {most} needs that many",
                demos_path.display(),
                per_demo.len()
            )));
        }
    }

    let mut recipe = base.recipe.clone();
    recipe.train.steps = opts.steps;
    recipe.train.checkpoint_every = recipe.train.checkpoint_every.min(opts.steps);
    let mut points: Vec<SufficiencyPoint> = Vec::new();
    for &n in opts.n_demo {
        if let Some(p) = stored.iter().find(|p| same(p, n)) {
            points.push(p.clone());
            progress(Stage::Done(points.last().expect("just pushed")));
            write_points(&dir, &stem, &points)?;
            continue;
        }
        // 3: fine-tune the family with the first n demonstrations' pairs on the target.
        let mut data: Vec<BodyData> = bodies.iter().zip(&templates).map(|(b, t)| BodyData::new(b, t, &recipe.model, recipe.seed)).collect();
        data[target_index].demo_pairs = per_demo.iter().take(n).flatten().cloned().collect();
        data[target_index].demo_fraction = opts.demo_fraction;
        let pairs = data[target_index].demo_pairs.len();
        let run_dir = dir.join(format!("{stem}_n{n}"));
        let summary = {
            // the trainer's callback is Fn; `progress` is FnMut
            let report = std::cell::RefCell::new(&mut *progress);
            train(&data, &recipe, &run_dir, Start::Extend { from: opts.latent.to_path_buf(), replace: true }, &|p| {
                (report.borrow_mut())(Stage::Training { n_demo: n, step: p.step, steps: p.steps })
            })
            .map_err(input)?
            .1
        };
        let checkpoint = Checkpoint::dir(&run_dir);
        // 4: the cell, labelled with the new psi (held-out source demonstrations under `dir`).
        let (labels, _) =
            held_out_labels(opts.task_path, opts.source, opts.episodes, &checkpoint, crate::contact::SlotRule::default(), &dir, &mut |_, _, _| {})?;
        let result =
            eval_oracle(opts.task_path, opts.target, &labels, &checkpoint, opts.decoder_iterations, opts.press, None, &mut |done, total, successes| {
                progress(Stage::Rollouts { n_demo: n, done, total, successes })
            })?;
        points.push(SufficiencyPoint {
            n_demo: n,
            pairs,
            base_latent_id: base_id.clone(),
            demo_fraction: opts.demo_fraction,
            finetune_steps: opts.steps,
            finetune_s: summary.seconds,
            checkpoint,
            result,
        });
        progress(Stage::Done(points.last().expect("just pushed")));
        write_points(&dir, &stem, &points)?;
    }
    Ok((points, dir.join(stem)))
}

/// Markdown of the points.
pub fn markdown(points: &[SufficiencyPoint]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "| N_demo (target) | decoder pairs | ours: success | decoder contact error (mm) | measured contact error (mm) | fine-tuning |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for p in points {
        let r = &p.result;
        let mm = |v| super::table::opt(v, 1);
        let _ = writeln!(
            s,
            "| {} | {} | **{:.0}%** ({}/{}) | {} | {} | {} steps, {:.0} s |",
            p.n_demo,
            p.pairs,
            r.success_pct(),
            r.successes(),
            r.episodes.len(),
            mm(r.mean_decoder_contact_mm()),
            mm(r.mean_measured_contact_mm()),
            p.finetune_steps,
            p.finetune_s
        );
    }
    s
}

fn write_points(dir: &Path, stem: &str, points: &[SufficiencyPoint]) -> Result<(), EvalError> {
    let io = |e: std::io::Error| input(format!("{}: {e}", dir.display()));
    let cell = points.first().map(|p| format!("{} {} -> {}", p.result.task, p.result.source, p.result.target)).unwrap_or_default();
    let md = format!(
        "# Kinematics-only sufficiency, Oracle Intent, {cell}\n\nThe paper's curve is flat (target demonstrations do not materially help).\n\n{}",
        markdown(points)
    );
    write_atomic(&dir.join(format!("{stem}.md")), md.as_bytes()).map_err(io)?;
    let mut csv = String::from("n_demo,pairs,episodes,successes,success_pct,decoder_contact_mm,measured_contact_mm,finetune_steps,finetune_s\n");
    for p in points {
        let r = &p.result;
        let mm = super::table::csv_opt;
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.2},{},{},{},{:.1}",
            p.n_demo,
            p.pairs,
            r.episodes.len(),
            r.successes(),
            r.success_pct(),
            mm(r.mean_decoder_contact_mm()),
            mm(r.mean_measured_contact_mm()),
            p.finetune_steps,
            p.finetune_s
        );
    }
    write_atomic(&dir.join(format!("{stem}.csv")), csv.as_bytes()).map_err(io)?;
    let json = serde_json::to_string_pretty(points).map_err(input)?;
    write_atomic(&dir.join(format!("{stem}.json")), json.as_bytes()).map_err(io)?;
    let chart = BarChart {
        title: format!("Target demonstrations in the decoder's training (Oracle Intent, {cell})"),
        y_label: "success (%)".into(),
        series: vec![("ours (this machine)".into(), super::table::OURS_RGB)],
        groups: points.iter().map(|p| BarGroup { label: format!("N_demo = {}", p.n_demo), values: vec![Some(p.result.success_pct())] }).collect(),
        y_max: 100.0,
        y_step: 20.0,
    };
    bar_chart(&chart, (160 + 150 * points.len() as u32).max(900), 440, &dir.join(format!("{stem}.png"))).map_err(input)
}
