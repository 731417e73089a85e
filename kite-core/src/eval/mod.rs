//! Transfer evaluation (paper Sec. 4.2, Table 1): a source body's demonstrations
//! drive a structurally different target body in MuJoCo through the shared
//! latent space, and the task's detector says whether it worked.
//!
//! Oracle Intent (`kite eval --mode oracle`): the ground-truth intents of a
//! held-out source demonstration, z_t = psi(c_t) from contact extraction
//! ([`crate::contact`]), drive the target's decoder in closed loop: at decision
//! step k the target's measured q_k is read from MuJoCo, q_{k+1} = g(z_{k+1}, q_k)
//! is commanded and tracked (the intent of the source's next frame: the source
//! reached frame k+1 by executing its command of step k). When the source's
//! demonstration ends (it is recorded through its whole script,
//! [`crate::sim::demos::DemoEnd::Script`]), its last intent is held until the
//! task's step limit or the target's success.
//!
//! The target starts from its own initial configuration (task YAML) in the same
//! randomized scene as the source episode (the same episode seed), or from a
//! perturbed one ([`robustness`], `kite eval --init-robustness`).
//!
//! Held-out demonstrations: recorded with base seed [`HELD_OUT_DEMO_SEED`],
//! disjoint from `kite demo`'s default seed 0 used for training demonstrations
//! (episode seeds are `seed * 1000003 + i`, so the two sets do not overlap for
//! fewer than a million episodes).

pub mod ladder;
pub mod robustness;
pub mod sufficiency;
pub mod table;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use self::robustness::InitPerturbation;
use crate::contact::labels::{checkpoint_id, label_demos_with, ContactSource, Labels};
use crate::contact::SlotRule;
use crate::embodiment::Embodiment;
use crate::geometry::surface::SurfaceProbe;
use crate::geometry::{default_cache_dir, Template};
use crate::plugin::runtime::RuntimeDecoder;
use crate::runtime::policy::PolicyIntents;
use crate::runtime::press::{ContactPress, PressSettings};
use crate::runtime::{run_episode_filtered, CommandFilter, Decoder, EpisodeHooks, IteratedDecoder, LabelIntents, RuntimeError, StepRecord};
use crate::sim::demos::{recording_name, DemoEnd};
use crate::sim::success::SuccessDetector;
use crate::sim::{Backend, MujocoBackend, Task};
use crate::viz::mcap::McapWriter;

/// Base seed of the held-out source demonstrations (see the module docs).
pub const HELD_OUT_DEMO_SEED: u64 = 1_000;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

fn input(m: impl std::fmt::Display) -> EvalError {
    EvalError::Input(m.to_string())
}

/// The marker file of a folder `kite eval` writes into.
pub const OUTPUT_MARKER: &str = ".kite-eval";

/// What `kite eval` writes directly under its output folder (an older folder
/// holding any of these is taken as an evaluation's and gains the marker).
const OUTPUT_ENTRIES: [&str; 11] =
    ["demos", "oracle", "full", "no-latent", "replay-commanded", "replay-measured", "labelled-ik", "ladder", "sufficiency", "policy", OUTPUT_MARKER];

/// Claims `dir` for one evaluation: locks it for the whole run (a second
/// `kite eval` into it is refused, naming the first), and refuses a folder that
/// is not an evaluation's (not empty, without [`OUTPUT_MARKER`] or any of the
/// entries an evaluation writes), so that a mistyped `--out` never mixes tables
/// into someone else's files. Keep the lock while writing.
pub fn claim_output(dir: &Path) -> Result<crate::io::DirLock, EvalError> {
    if dir.is_dir() {
        let entries: Vec<String> = std::fs::read_dir(dir)
            .map_err(|e| input(format!("{}: cannot read the output folder: {e}", dir.display())))?
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect();
        if !entries.is_empty() && !entries.iter().any(|e| OUTPUT_ENTRIES.contains(&e.as_str())) {
            let mut shown: Vec<&str> = entries.iter().map(String::as_str).collect();
            shown.sort();
            shown.truncate(5);
            return Err(input(format!(
                "{}: not a `kite eval` output folder (it holds {}{}); choose an empty or new folder with --out",
                dir.display(),
                shown.join(", "),
                if entries.len() > 5 { ", ..." } else { "" }
            )));
        }
    }
    let lock = crate::io::DirLock::acquire(dir).map_err(input)?;
    let marker = dir.join(OUTPUT_MARKER);
    if !marker.exists() {
        crate::io::write_atomic(&marker, b"a folder kite eval writes into\n").map_err(|e| input(format!("{}: {e}", marker.display())))?;
    }
    Ok(lock)
}

/// One rollout's outcome and diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub episode: usize,
    pub seed: u64,
    pub success: bool,
    /// Decision steps run (up to the success step, or the task's limit).
    pub steps: usize,
    pub source_frames: usize,
    /// Mean over steps of the mean distance (mm) from the requested contacts to the
    /// target's surface at the decoded (commanded) q: the decoder's share of the
    /// error (Oracle Intent only: the requested contacts are known there).
    pub decoder_contact_mm: Option<f64>,
    /// The same at the measured q after the step: decoder and tracking together.
    pub measured_contact_mm: Option<f64>,
    /// Mean distance (mm) at the commanded q from the requested contacts to the
    /// nearest body point whose outward normal is within [`crate::geometry::FACING_NORMAL_DEG`]
    /// of the requested contact's (so that it faces the object the way the
    /// source's point did): unlike the nearest surface, a wrong body part that
    /// happens to pass near the contact does not count.
    /// Requests with no facing body point at all are left out of that mean and
    /// counted here (percent of requested contacts over the steps): the body is
    /// turned more than [`crate::geometry::FACING_NORMAL_DEG`] away from every way the request faces.
    #[serde(default)]
    pub decoder_opposed_mm: Option<f64>,
    #[serde(default)]
    pub unfaced_pct: Option<f64>,
    /// Self cells: mean distance (mm) at the commanded q from the requested
    /// contacts to the labels' own template points (the true correspondence).
    #[serde(default)]
    pub decoder_labelled_mm: Option<f64>,
    /// The object's largest rise above its initial height over the rollout (mm).
    #[serde(default)]
    pub peak_lift_mm: f64,
    /// The largest depression of any of the object's slide joints (keys, pump) over the rollout (mm).
    #[serde(default)]
    pub peak_depress_mm: f64,
    /// Mean over steps of |base translation measured - commanded| (mm), floating bases only.
    pub tracking_base_mm: f64,
    /// Mean over steps of the largest |joint measured - commanded| (rad or m).
    pub tracking_joint: f64,
    /// Steps that held the last command (non-finite or failed decoder output).
    pub holds: usize,
    /// Why the rollout stopped early, when the backend or the loop failed (counted as a failure).
    pub error: Option<String>,
}

/// One cell of a transfer table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    pub mode: String,
    pub task: String,
    pub source: String,
    pub target: String,
    pub episodes: Vec<EpisodeResult>,
    /// Held-out source episodes without contact (discarded by the extraction; not rolled out).
    pub discarded: usize,
    pub wall_s: f64,
    pub latent_id: String,
    pub decoder_iterations: usize,
    /// The press after the decoder ([`crate::runtime::press`]); absent in cells measured before it existed (no press).
    #[serde(default = "PressSettings::off")]
    pub press: PressSettings,
    /// The contact-slot rule of the labels whose intents drove the cell (Oracle and the ladder).
    #[serde(default)]
    pub slot_rule: SlotRule,
}

impl CellResult {
    pub fn successes(&self) -> usize {
        self.episodes.iter().filter(|e| e.success).count()
    }
    /// Success rate in percent over the rolled-out episodes.
    pub fn success_pct(&self) -> f64 {
        100.0 * self.successes() as f64 / self.episodes.len().max(1) as f64
    }
    pub fn episodes_per_min(&self) -> f64 {
        60.0 * self.episodes.len() as f64 / self.wall_s.max(1e-9)
    }
    fn mean(&self, f: impl Fn(&EpisodeResult) -> f64) -> f64 {
        self.episodes.iter().map(f).sum::<f64>() / self.episodes.len().max(1) as f64
    }
    fn mean_of(&self, f: impl Fn(&EpisodeResult) -> Option<f64>) -> Option<f64> {
        let v: Vec<f64> = self.episodes.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
    pub fn mean_decoder_contact_mm(&self) -> Option<f64> {
        self.mean_of(|e| e.decoder_contact_mm)
    }
    pub fn mean_measured_contact_mm(&self) -> Option<f64> {
        self.mean_of(|e| e.measured_contact_mm)
    }
    pub fn mean_decoder_opposed_mm(&self) -> Option<f64> {
        self.mean_of(|e| e.decoder_opposed_mm)
    }
    pub fn mean_unfaced_pct(&self) -> Option<f64> {
        self.mean_of(|e| e.unfaced_pct)
    }
    pub fn mean_peak_lift_mm(&self) -> f64 {
        self.mean(|e| e.peak_lift_mm)
    }
    pub fn mean_peak_depress_mm(&self) -> f64 {
        self.mean(|e| e.peak_depress_mm)
    }
    pub fn mean_decoder_labelled_mm(&self) -> Option<f64> {
        self.mean_of(|e| e.decoder_labelled_mm)
    }
    pub fn mean_tracking_base_mm(&self) -> f64 {
        self.mean(|e| e.tracking_base_mm)
    }
}

/// Progress of an evaluation: (episodes done, total, successes so far).
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize, usize);

/// The held-out source demonstrations of `task`/`source` and their labels under
/// `latent`, in `work_dir/demos/`: recorded and labelled when missing; reused when
/// the files exist, hold `episodes` episodes and were labelled by the same checkpoint
/// from the default contact source.
pub fn held_out_labels(
    task_path: &Path,
    source: &str,
    episodes: usize,
    latent: &Path,
    rule: SlotRule,
    work_dir: &Path,
    progress: Progress<'_>,
) -> Result<(Labels, PathBuf), EvalError> {
    let task = Task::load(task_path).map_err(input)?;
    let dir = work_dir.join("demos");
    std::fs::create_dir_all(&dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    let end = DemoEnd::default();
    let demos = dir.join(recording_name(task.name(), source, HELD_OUT_DEMO_SEED, episodes, end));
    // The paper's rule keeps the historical name; another rule has its own file.
    let labels_path = match rule {
        SlotRule::Mean => demos.with_extension("labels.safetensors"),
        r => demos.with_extension(format!("{}.labels.safetensors", r.name())),
    };
    let latent_id = checkpoint_id(latent).map_err(input)?;
    if labels_path.exists() && demos.exists() {
        if let Ok(l) = Labels::load(&labels_path) {
            if l.meta.latent_id == latent_id
                && l.meta.contact_source == ContactSource::default()
                && l.meta.slot_rule == rule
                && l.meta.episodes.len() + l.meta.discarded.len() == episodes
            {
                return Ok((l, demos));
            }
        }
    }
    if !demos.exists() {
        crate::sim::demos::record(task_path, source, episodes, HELD_OUT_DEMO_SEED, end, &demos, None, progress).map_err(input)?;
    }
    let labels = label_demos_with(&demos, latent, Some(task_path), None, ContactSource::default(), rule, &mut |_, _| {}).map_err(input)?;
    labels.save(&labels_path).map_err(input)?;
    Ok((labels, demos))
}

/// Per-step diagnostics accumulated over one rollout.
#[derive(Default)]
struct Diagnostics {
    steps: usize,
    decoder_mm: f64,
    measured_mm: f64,
    opposed_mm: f64,
    opposed_n: usize,
    unfaced: usize,
    requested: usize,
    labelled_mm: f64,
    peak_lift_mm: f64,
    peak_depress_mm: f64,
    base_mm: f64,
    joint: f64,
}

/// Mean distance (mm) from `contacts` (world positions) to the body's surface at the link `poses`.
fn contact_distance_mm(probe: &SurfaceProbe, poses: &[crate::embodiment::model::Pose64], contacts: &[[f64; 6]]) -> f64 {
    let sum: f64 = contacts.iter().map(|c| probe.distance(&nalgebra::Point3::new(c[0], c[1], c[2]), poses, &[])).sum();
    1000.0 * sum / contacts.len().max(1) as f64
}

/// Over `contacts`: (the sum of distances in mm to the nearest template point whose
/// normal is within [`crate::geometry::FACING_NORMAL_DEG`] of the contact's, how many contacts had
/// such a point, the mean distance in mm to the template point `labelled[i]` when given).
fn correspondence_mm(
    body: &Embodiment,
    template: &Template,
    q: &[f64],
    poses: &[crate::embodiment::model::Pose64],
    contacts: &[[f64; 6]],
    labelled: Option<&[usize]>,
) -> (f64, usize, Option<f64>) {
    let (xs, ns) = template.world_all(&body.model, q, poses);
    let (mut opposed, mut faced, mut own) = (0.0, 0, 0.0);
    for (i, c) in contacts.iter().enumerate() {
        let p = nalgebra::Point3::new(c[0], c[1], c[2]);
        let n = nalgebra::Vector3::new(c[3], c[4], c[5]);
        if let Some(d) = crate::geometry::facing_distance(&xs, &ns, &p, &n) {
            opposed += d;
            faced += 1;
        }
        if let Some(&j) = labelled.and_then(|l| l.get(i)) {
            own += xs.get(j).map_or(f64::INFINITY, |x| (x - p).norm());
        }
    }
    let k = contacts.len().max(1) as f64;
    (1000.0 * opposed, faced, labelled.map(|_| 1000.0 * own / k))
}

/// Rolls out Oracle Intent on `target` for every labelled episode of `labels`
/// (decoder from the latent checkpoint `latent`), recording to `record` when given.
#[allow(clippy::too_many_arguments)]
pub fn eval_oracle(
    task_path: &Path,
    target: &str,
    labels: &Labels,
    latent: &Path,
    decoder_iterations: usize,
    press: PressSettings,
    record: Option<&Path>,
    progress: Progress<'_>,
) -> Result<CellResult, EvalError> {
    eval_oracle_from(task_path, target, labels, latent, decoder_iterations, press, None, record, progress)
}

/// The task of `task_path`, refused unless `labels` were extracted on it.
fn labelled_task(task_path: &Path, labels: &Labels) -> Result<Task, EvalError> {
    let task = Task::load(task_path).map_err(input)?;
    if labels.meta.task != task.name() {
        return Err(input(format!("the labels are of task `{}`, not `{}`", labels.meta.task, task.name())));
    }
    Ok(task)
}

/// The labels' episodes as rollout jobs (with the labels' own points on a self cell).
fn label_jobs<'a>(labels: &'a Labels, target: &str) -> Vec<Job<'a>> {
    let own = labels.meta.source == target;
    labels
        .episodes
        .iter()
        .map(|e| Job { episode: e.meta.episode, seed: e.meta.seed, contacts: Some(&e.contacts), indices: own.then_some(&e.meta.indices[..]) })
        .collect()
}

/// A rung of the ceiling ladder below the learnt decoder ([`ladder`]) on a self
/// cell: the source's held-out demonstrations `demos` and their `labels` drive
/// the source body itself, then `press` after the rung's command.
#[allow(clippy::too_many_arguments)]
pub fn eval_rung(
    task_path: &Path,
    rung: ladder::Rung,
    labels: &Labels,
    demos: &Path,
    latent: &Path,
    press: PressSettings,
    record: Option<&Path>,
    progress: Progress<'_>,
) -> Result<CellResult, EvalError> {
    let task = labelled_task(task_path, labels)?;
    let target = labels.meta.source.clone();
    let episodes = ladder::frame_episodes(labels, demos)?;
    let body = Embodiment::load(&task.body_path(&target).map_err(input)?).map_err(input)?;
    let (template, _) = Template::load_or_build(&body, &default_cache_dir()).map_err(input)?;
    let decoder = ladder::LadderDecoder { rung, episodes: &episodes, model: &body.model, template: &template, ik: crate::ik::IkOptions::default() };
    let press_stage = ContactPress::new(&body.model, &template, press, Box::new(|z: &[f32]| ladder::frame_requests(&episodes, z)));
    let filter = press_stage.as_filter();
    let mut source = ladder::FrameIntents::new(&episodes);
    let jobs = label_jobs(labels, &target);
    let cell = Cell { mode: rung.mode(), source: &labels.meta.source, target: &target, discarded: labels.meta.discarded.len(), init: None };
    let latent_id = checkpoint_id(latent).map_err(input)?;
    let driver = Driver { decoder: &decoder, filter, iterations: 1, press };
    let mut r = rollouts(&task, &cell, &latent_id, &driver, &jobs, &mut source, record, progress)?;
    r.slot_rule = labels.meta.slot_rule;
    Ok(r)
}

/// [`eval_oracle`] with the target's starting pose perturbed per episode (`init`).
#[allow(clippy::too_many_arguments)]
pub fn eval_oracle_from(
    task_path: &Path,
    target: &str,
    labels: &Labels,
    latent: &Path,
    decoder_iterations: usize,
    press: PressSettings,
    init: Option<&InitPerturbation>,
    record: Option<&Path>,
    progress: Progress<'_>,
) -> Result<CellResult, EvalError> {
    let task = labelled_task(task_path, labels)?;
    let latent_id = checkpoint_id(latent).map_err(input)?;
    if labels.meta.latent_id != latent_id {
        return Err(input(format!(
            "the labels were made with latent checkpoint {} ({}), not {} ({}): label the demonstrations again with this checkpoint",
            labels.meta.latent_checkpoint,
            crate::plugin::runtime::short(&labels.meta.latent_id),
            latent.display(),
            crate::plugin::runtime::short(&latent_id)
        )));
    }
    let jobs = label_jobs(labels, target);
    let mut source = LabelIntents::new("held-out labels", labels.clone())?;
    let cell = Cell { mode: "oracle", source: &labels.meta.source, target, discarded: labels.meta.discarded.len(), init };
    let mut r = decoder_rollouts(&task, &cell, latent, &latent_id, decoder_iterations, press, &jobs, &mut source, record, progress)?;
    r.slot_rule = labels.meta.slot_rule;
    Ok(r)
}

/// The press after `decoder` (the latent checkpoint `latent`'s), reading z's anchors.
fn anchor_press<'a>(decoder: &'a RuntimeDecoder, press: PressSettings, latent: &Path) -> Result<ContactPress<'a>, EvalError> {
    let data = decoder.body_data();
    ContactPress::from_anchors(&data.body.model, data.template, press, &decoder.meta.model).map_err(|e| input(format!("{}: {e}", latent.display())))
}

/// The learnt decoder of `cell.target` (applied `decoder_iterations` times, then `press`) over `jobs`.
#[allow(clippy::too_many_arguments)]
fn decoder_rollouts(
    task: &Task,
    cell: &Cell<'_>,
    latent: &Path,
    latent_id: &str,
    decoder_iterations: usize,
    press: PressSettings,
    jobs: &[Job<'_>],
    source: &mut dyn crate::runtime::IntentSource,
    record: Option<&Path>,
    progress: Progress<'_>,
) -> Result<CellResult, EvalError> {
    if decoder_iterations == 0 {
        return Err(input("decoder iterations must be at least 1"));
    }
    let target_yaml = task.body_path(cell.target).map_err(input)?;
    let inner = RuntimeDecoder::from_checkpoint(latent, &target_yaml).map_err(input)?;
    let decoder = IteratedDecoder { inner: &inner, iterations: decoder_iterations };
    let press_stage = anchor_press(&inner, press, latent)?;
    let filter = press_stage.as_filter();
    let driver = Driver { decoder: &decoder, filter, iterations: decoder_iterations, press };
    rollouts(task, cell, latent_id, &driver, jobs, source, record, progress)
}

/// Rolls out pi (a `kite retarget-policy` checkpoint) composed with `target`'s decoder on
/// the scenes of the first `episodes` held-out source episodes (seeds from
/// [`HELD_OUT_DEMO_SEED`]): mode `full` for a latent policy, `no-latent` for a contact-slots one.
#[allow(clippy::too_many_arguments)]
pub fn eval_policy(
    task_path: &Path,
    target: &str,
    policy_dir: &Path,
    latent: &Path,
    episodes: usize,
    decoder_iterations: usize,
    press: PressSettings,
    record: Option<&Path>,
    progress: Progress<'_>,
) -> Result<CellResult, EvalError> {
    let task = Task::load(task_path).map_err(input)?;
    let mut source = PolicyIntents::load(policy_dir, latent)?;
    let info = source.info().clone();
    if info.task != task.name() {
        return Err(input(format!("{}: a policy for task `{}`, not `{}`", policy_dir.display(), info.task, task.name())));
    }
    let mode = if info.target_kind == "latent" { "full" } else { "no-latent" };
    let jobs: Vec<Job> =
        (0..episodes).map(|i| Job { episode: i, seed: crate::sim::demos::episode_seed(HELD_OUT_DEMO_SEED, i), contacts: None, indices: None }).collect();
    let cell = Cell { mode, source: &info.source, target, discarded: 0, init: None };
    let latent_id = checkpoint_id(latent).map_err(input)?;
    decoder_rollouts(&task, &cell, latent, &latent_id, decoder_iterations, press, &jobs, &mut source, record, progress)
}

/// One rollout to run: the scene's seed and, for Oracle Intent, the requested contacts per source frame.
struct Job<'a> {
    episode: usize,
    seed: u64,
    contacts: Option<&'a [Vec<[f64; 6]>]>,
    /// Self cells: the labels' own template points of the requested contacts.
    indices: Option<&'a [usize]>,
}

/// What produces the commands of a cell's rollouts.
struct Driver<'a> {
    decoder: &'a dyn Decoder,
    filter: Option<&'a dyn CommandFilter>,
    /// Decoder applications per step (recorded in the cell).
    iterations: usize,
    press: PressSettings,
}

/// The per-step callback of [`rollouts`] as [`EpisodeHooks`].
struct OnStep<'a>(&'a mut dyn FnMut(&mut dyn Backend, &StepRecord) -> Result<bool, RuntimeError>);

impl EpisodeHooks for OnStep<'_> {
    fn on_step(&mut self, backend: &mut dyn Backend, _obs: &crate::sim::Observation, rec: &StepRecord) -> Result<bool, RuntimeError> {
        (self.0)(backend, rec)
    }
}

struct Cell<'a> {
    mode: &'a str,
    source: &'a str,
    target: &'a str,
    discarded: usize,
    /// Perturbs the target's starting pose per episode.
    init: Option<&'a InitPerturbation>,
}

#[allow(clippy::too_many_arguments)]
fn rollouts(
    task: &Task,
    cell: &Cell<'_>,
    latent_id: &str,
    driver: &Driver<'_>,
    jobs: &[Job<'_>],
    source: &mut dyn crate::runtime::IntentSource,
    record: Option<&Path>,
    progress: Progress<'_>,
) -> Result<CellResult, EvalError> {
    let target = cell.target;
    let target_yaml = task.body_path(target).map_err(input)?;
    let body = Embodiment::load(&target_yaml).map_err(input)?;
    let probe = SurfaceProbe::new(&body);
    let (template, _) = Template::load_or_build(&body, &default_cache_dir()).map_err(input)?;
    let mut env = MujocoBackend::with_body(task, body.clone()).map_err(input)?;
    let mut writer = match record {
        Some(p) => Some(McapWriter::create(p).map_err(input)?),
        None => None,
    };
    let start = Instant::now();
    let max_steps = task.spec.max_steps;
    let base = body.model.layout.base == crate::embodiment::BaseKind::Floating;
    let joint_slots: Vec<usize> = body.model.layout.slots.iter().enumerate().filter(|(_, s)| s.joint.is_some()).map(|(i, _)| i).collect();
    let mut results: Vec<EpisodeResult> = Vec::with_capacity(jobs.len());
    let mut successes = 0;
    let stride = max_steps + 1;
    let task_initial_q = env.initial_q().to_vec();
    for (n, job) in jobs.iter().enumerate() {
        let seed = job.seed;
        if let Some(p) = cell.init {
            env.set_initial_q(&p.apply(&body, &task_initial_q, seed)?).map_err(input)?;
        }
        // The detector needs the object's state at reset; reset is deterministic in
        // the seed, and run_episode resets again to exactly this state.
        env.reset(seed).map_err(input)?;
        let initial = MujocoBackend::object_state(&env);
        let mut detector = SuccessDetector::new(task, &initial);
        let mut diag = Diagnostics::default();
        let mut on_step = |b: &mut dyn Backend, r: &StepRecord| -> Result<bool, RuntimeError> {
            let q_after = b.q();
            diag.steps += 1;
            let requested = job.contacts.map(|c| &c[(r.step + 1).min(c.len() - 1)]);
            let mut step_labelled_mm = None;
            if let Some(contacts) = requested {
                let commanded = body.model.fk_plan::<f64>().poses(&r.q_command);
                diag.decoder_mm += contact_distance_mm(&probe, &commanded, contacts);
                diag.measured_mm += contact_distance_mm(&probe, &body.model.fk_plan::<f64>().poses(&q_after), contacts);
                let (opposed, faced, own) = correspondence_mm(&body, &template, &r.q_command, &commanded, contacts, job.indices);
                diag.opposed_mm += opposed;
                diag.opposed_n += faced;
                diag.unfaced += contacts.len() - faced;
                diag.requested += contacts.len();
                diag.labelled_mm += own.unwrap_or(0.0);
                step_labelled_mm = own;
            }
            if base {
                diag.base_mm += 1000.0 * (0..3).map(|i| (q_after[i] - r.q_command[i]).powi(2)).sum::<f64>().sqrt();
            }
            diag.joint += joint_slots.iter().map(|&s| (q_after[s] - r.q_command[s]).abs()).fold(0.0, f64::max);
            let state = b.object_state().ok_or_else(|| RuntimeError::Callback("the backend reports no object state".into()))?;
            let done = detector.update(&state);
            diag.peak_lift_mm = diag.peak_lift_mm.max(1000.0 * (state.pos_m[2] - initial.pos_m[2]));
            diag.peak_depress_mm = state.joints_m.iter().fold(diag.peak_depress_mm, |m, (_, v)| m.max(-1000.0 * v));
            tracing::debug!(
                "episode {n} step {}: base {:?} m, object at {:?} m, joints {:?} m, commanded contacts {:?} mm from the labelled points",
                r.step,
                q_after.get(..3),
                state.pos_m,
                state.joints_m,
                step_labelled_mm
            );
            if let Some(w) = writer.as_mut() {
                let t = (((n * stride + r.step) as f64) * task.spec.control_period_s * 1e9).round() as u64;
                if let Some(contacts) = requested {
                    let pts: Vec<[f32; 3]> = contacts.iter().map(|c| [c[0] as f32, c[1] as f32, c[2] as f32]).collect();
                    w.point_cloud("/intent/contacts", t, "world", &pts, None).map_err(|e| RuntimeError::Callback(e.to_string()))?;
                }
                let msg = serde_json::json!({"episode": n, "step": r.step, "q": q_after, "q_command": r.q_command, "object_pos_m": state.pos_m});
                w.json("/target/q", "kite.TargetRollout", ROLLOUT_SCHEMA, t, &msg).map_err(|e| RuntimeError::Callback(e.to_string()))?;
            }
            Ok(!done)
        };
        // A rollout that fails in the backend (e.g. the hand hides the object from
        // both cameras) is a failed episode with its reason, not the end of the table.
        let (steps, holds, error) = match run_episode_filtered(&mut env, source, driver.decoder, driver.filter, seed, max_steps, &mut OnStep(&mut on_step)) {
            Ok(o) => (o.steps, o.holds, None),
            Err(e @ (RuntimeError::Backend { .. } | RuntimeError::Stalled { .. })) => (diag.steps, 0, Some(e.to_string())),
            Err(e) => return Err(e.into()),
        };
        let k = diag.steps.max(1) as f64;
        let success = detector.succeeded() && error.is_none();
        successes += success as usize;
        if let Some(w) = writer.as_mut() {
            let t = (((n * stride + steps) as f64) * task.spec.control_period_s * 1e9).round() as u64;
            let msg = serde_json::json!({"task": task.name(), "mode": cell.mode, "source": cell.source, "target": target, "episode": n, "seed": seed, "success": success, "steps": steps, "error": error});
            w.json("/episode", "kite.RolloutEpisode", EPISODE_SCHEMA, t, &msg).map_err(input)?;
        }
        results.push(EpisodeResult {
            episode: job.episode,
            seed,
            success,
            steps,
            source_frames: job.contacts.map(<[_]>::len).unwrap_or(0),
            decoder_contact_mm: job.contacts.map(|_| diag.decoder_mm / k),
            measured_contact_mm: job.contacts.map(|_| diag.measured_mm / k),
            decoder_opposed_mm: job.contacts.and((diag.opposed_n > 0).then(|| diag.opposed_mm / diag.opposed_n as f64)),
            unfaced_pct: job.contacts.map(|_| 100.0 * diag.unfaced as f64 / diag.requested.max(1) as f64),
            peak_lift_mm: diag.peak_lift_mm,
            peak_depress_mm: diag.peak_depress_mm,
            decoder_labelled_mm: job.contacts.and(job.indices).map(|_| diag.labelled_mm / k),
            tracking_base_mm: diag.base_mm / k,
            tracking_joint: diag.joint / k,
            holds,
            error,
        });
        progress(n + 1, jobs.len(), successes);
    }
    if let Some(w) = writer {
        w.finish().map_err(input)?;
    }
    Ok(CellResult {
        mode: cell.mode.to_string(),
        task: task.name().to_string(),
        source: cell.source.to_string(),
        target: target.to_string(),
        episodes: results,
        discarded: cell.discarded,
        wall_s: start.elapsed().as_secs_f64(),
        latent_id: latent_id.to_string(),
        decoder_iterations: driver.iterations,
        press: driver.press,
        slot_rule: SlotRule::default(),
    })
}

const ROLLOUT_SCHEMA: &str = r#"{"title":"kite.TargetRollout","type":"object","properties":{"episode":{"type":"integer"},"step":{"type":"integer"},"q":{"type":"array","items":{"type":"number"}},"q_command":{"type":"array","items":{"type":"number"}},"source_frame":{"type":"integer"},"object_pos_m":{"type":"array","items":{"type":"number"}}},"required":["episode","step","q","q_command"]}"#;
const EPISODE_SCHEMA: &str = r#"{"title":"kite.RolloutEpisode","type":"object","properties":{"task":{"type":"string"},"source":{"type":"string"},"target":{"type":"string"},"episode":{"type":"integer"},"seed":{"type":"integer"},"success":{"type":"boolean"},"steps":{"type":"integer"}},"required":["task","source","target","episode","seed","success"]}"#;

/// What to evaluate: mode, cells, and where things are.
pub struct EvalPlan<'a> {
    /// `oracle`, `full` or `no-latent`.
    pub mode: &'a str,
    pub cells: Vec<table::Cell>,
    /// Held-out source episodes per cell.
    pub episodes: usize,
    pub latent: &'a Path,
    /// Task YAMLs are `<tasks_dir>/<task>.yaml`.
    pub tasks_dir: &'a Path,
    /// Demonstrations, labels, rollouts and tables go here.
    pub out_dir: &'a Path,
    /// Record every rollout to `<out_dir>/<mode>/<task>_<source>_<target>.mcap`.
    pub record: bool,
    /// Table file stem in `<out_dir>/<mode>/`.
    pub table_stem: &'a str,
    /// Decoder applications per control step ([`IteratedDecoder`]).
    pub decoder_iterations: usize,
    /// The press after the decoder (or after a ladder rung's command).
    pub press: PressSettings,
    /// Contact slots of the held-out labels.
    pub slot_rule: SlotRule,
    /// Policies (`full`, `no-latent`) are `<policy_root>/<task>/<latent|contact-slots>/`.
    pub policy_root: &'a Path,
    /// Keep a cell whose `<cell>.json` was measured in this mode with the same
    /// latent checkpoint, episode count and decoder iterations (and, for a
    /// policy, after the policy was last written) instead of rolling it out again.
    pub reuse: bool,
}

/// A cell file that [`EvalPlan::reuse`] may keep, or None.
fn reusable_cell(path: &Path, plan: &EvalPlan<'_>, latent_id: &str, policy_dir: Option<&Path>) -> Option<CellResult> {
    let r: CellResult = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    let same = r.mode == plan.mode
        && r.latent_id == latent_id
        && r.episodes.len() + r.discarded == plan.episodes
        && (r.decoder_iterations == plan.decoder_iterations || ladder::Rung::from_mode(&r.mode).is_some())
        && r.press == plan.press
        && r.slot_rule == plan.slot_rule;
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let newer_than_policy = match policy_dir {
        None => true,
        Some(d) => matches!((modified(path), modified(&d.join(crate::policy::retarget::RETARGET_FILE))), (Some(c), Some(p)) if c > p),
    };
    (same && newer_than_policy).then_some(r)
}

/// Checks every cell's task, target body, its starting configuration in the
/// task and (for the decoder's modes) its place in the latent checkpoint's
/// family before any demonstration is recorded or any rollout runs.
fn preflight(plan: &EvalPlan<'_>) -> Result<(), EvalError> {
    // The ladder's rungs below the decoder do not run it.
    let info = match ladder::Rung::from_mode(plan.mode) {
        Some(_) => None,
        None => Some(crate::latent::train::Checkpoint::read_info(plan.latent).map_err(input)?),
    };
    for c in &plan.cells {
        let task = Task::load(plan.tasks_dir.join(format!("{}.yaml", c.task))).map_err(input)?;
        let yaml = task.body_path(&c.target).map_err(input)?;
        let body = Embodiment::load(&yaml).map_err(input)?;
        let (init, from) = task.initial_for(&body);
        crate::sim::env::initial_configuration(&from, &body, &init).map_err(input)?;
        if let Some(info) = &info {
            if !info.family.iter().any(|m| m.name == body.model.name) {
                return Err(input(format!(
                    "{}: body `{}` is not in this checkpoint's family ({}); onboard it first (`kite onboard {}`), or name the checkpoint that holds it with --latent",
                    plan.latent.display(),
                    body.model.name,
                    info.family.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", "),
                    yaml.display()
                )));
            }
        }
    }
    Ok(())
}

/// Progress of a plan: (cell index, cells, what is happening, episodes done, episodes total, successes).
pub type PlanProgress<'a> = &'a mut dyn FnMut(usize, usize, &str, usize, usize, usize);

/// Runs every cell of `plan` (held-out demonstrations and labels first, reused
/// when present), writes `<cell>.json` per cell and the table files, and returns the cells.
pub fn run_plan(plan: &EvalPlan<'_>, progress: PlanProgress<'_>) -> Result<Vec<CellResult>, EvalError> {
    let rung = ladder::Rung::from_mode(plan.mode);
    let policy_kind = match plan.mode {
        "oracle" => None,
        _ if rung.is_some() => None,
        "full" => Some("latent"),
        "no-latent" => Some("contact-slots"),
        other => return Err(input(format!("mode `{other}`; expected replay-commanded, replay-measured, labelled-ik, oracle, full or no-latent"))),
    };
    if let Some(r) = rung {
        if let Some(c) = plan.cells.iter().find(|c| c.source != c.target) {
            return Err(input(format!(
                "mode `{}` replays the source's own demonstrations and labels, so it runs on self cells only (source = target); {} {} -> {} is not one",
                r.mode(),
                c.task,
                c.source,
                c.target
            )));
        }
    }
    preflight(plan)?;
    let dir = plan.out_dir.join(plan.mode);
    std::fs::create_dir_all(&dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    let mut results = Vec::new();
    let n = plan.cells.len();
    // The checkpoint's content id, hashed once, when measured cells may be kept.
    let reuse_latent_id = if plan.reuse { Some(checkpoint_id(plan.latent).map_err(input)?) } else { None };
    for (i, c) in plan.cells.iter().enumerate() {
        let task_path = plan.tasks_dir.join(format!("{}.yaml", c.task));
        let stem = format!("{}_{}_{}", c.task, c.source, c.target);
        let record = plan.record.then(|| dir.join(format!("{stem}.mcap")));
        let what = format!("{} {} -> {}: rollouts", c.task, c.source, c.target);
        let cell_file = dir.join(format!("{stem}.json"));
        if let Some(latent_id) = &reuse_latent_id {
            let policy_dir = policy_kind.map(|k| plan.policy_root.join(&c.task).join(k));
            if let Some(r) = reusable_cell(&cell_file, plan, latent_id, policy_dir.as_deref()) {
                results.push(r);
                table::write_table(&dir, plan.table_stem, plan.mode, &results)?;
                continue;
            }
        }
        let r = match policy_kind {
            None => {
                let recording = format!("{} {} -> {}: source demonstrations", c.task, c.source, c.target);
                let (labels, demos) = held_out_labels(&task_path, &c.source, plan.episodes, plan.latent, plan.slot_rule, plan.out_dir, &mut |d, t, s| {
                    progress(i, n, &recording, d, t, s)
                })?;
                match rung {
                    Some(r) => {
                        eval_rung(&task_path, r, &labels, &demos, plan.latent, plan.press, record.as_deref(), &mut |d, t, s| progress(i, n, &what, d, t, s))?
                    }
                    None => {
                        eval_oracle(&task_path, &c.target, &labels, plan.latent, plan.decoder_iterations, plan.press, record.as_deref(), &mut |d, t, s| {
                            progress(i, n, &what, d, t, s)
                        })?
                    }
                }
            }
            Some(kind) => {
                let policy_dir = plan.policy_root.join(&c.task).join(kind);
                if !policy_dir.join(crate::policy::retarget::RETARGET_FILE).exists() {
                    return Err(input(format!(
                        "{}: no {kind} policy for {}; train it first: kite retarget-policy --task {} --demos <source demonstrations> --target {kind}",
                        policy_dir.display(),
                        c.task,
                        task_path.display()
                    )));
                }
                eval_policy(
                    &task_path,
                    &c.target,
                    &policy_dir,
                    plan.latent,
                    plan.episodes,
                    plan.decoder_iterations,
                    plan.press,
                    record.as_deref(),
                    &mut |d, t, s| progress(i, n, &what, d, t, s),
                )?
            }
        };
        let json = serde_json::to_string_pretty(&r).map_err(input)?;
        crate::io::write_atomic(&cell_file, json.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
        results.push(r);
        table::write_table(&dir, plan.table_stem, plan.mode, &results)?;
    }
    Ok(results)
}

/// The initialization-robustness rows ([`robustness`]) for one Oracle cell:
/// every row replays the same held-out labels from perturbed starting poses.
/// Writes `<out_dir>/oracle/init_robustness_<cell>.{json,md,csv,png}` after
/// every row and returns the rows.
#[allow(clippy::too_many_arguments)]
pub fn init_robustness(
    task_path: &Path,
    target: &str,
    labels: &Labels,
    latent: &Path,
    decoder_iterations: usize,
    press: PressSettings,
    rows: &[InitPerturbation],
    out_dir: &Path,
    progress: PlanProgress<'_>,
) -> Result<(Vec<(InitPerturbation, CellResult)>, PathBuf), EvalError> {
    let dir = out_dir.join("oracle");
    let task = Task::load(task_path).map_err(input)?;
    let stem = format!("init_robustness_{}_{}_{target}", task.name(), labels.meta.source);
    let mut done: Vec<(InitPerturbation, CellResult)> = Vec::new();
    for (i, p) in rows.iter().enumerate() {
        let what = format!("{}: rollouts", p.label);
        let r = eval_oracle_from(task_path, target, labels, latent, decoder_iterations, press, Some(p), None, &mut |d, t, s| {
            progress(i, rows.len(), &what, d, t, s)
        })?;
        done.push((*p, r));
        #[derive(Serialize)]
        struct Row<'a> {
            perturbation: &'a InitPerturbation,
            result: &'a CellResult,
        }
        let json: Vec<Row> = done.iter().map(|(perturbation, result)| Row { perturbation, result }).collect();
        let text = serde_json::to_string_pretty(&json).map_err(input)?;
        robustness::write_rows(&dir, &stem, &done)?; // creates `dir`
        crate::io::write_atomic(&dir.join(format!("{stem}.json")), text.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    }
    Ok((done, dir.join(stem)))
}

/// A picture of Oracle-Intent rollout `episode` (index into `labels`' kept
/// episodes) on `target` at decision step `at_step` (None: where it ended): the
/// target body, the object's cloud and the requested contacts of that step.
/// Returns the step drawn.
#[allow(clippy::too_many_arguments)]
pub fn oracle_picture(
    task_path: &Path,
    target: &str,
    labels: &Labels,
    episode: usize,
    latent: &Path,
    decoder_iterations: usize,
    press: PressSettings,
    at_step: Option<usize>,
    out_png: &Path,
) -> Result<usize, EvalError> {
    let task = Task::load(task_path).map_err(input)?;
    let ep = labels.episodes.get(episode).ok_or_else(|| input(format!("episode {episode}: the labels keep {} episodes", labels.episodes.len())))?;
    let target_yaml = task.body_path(target).map_err(input)?;
    let inner = RuntimeDecoder::from_checkpoint(latent, &target_yaml).map_err(input)?;
    let decoder = IteratedDecoder { inner: &inner, iterations: decoder_iterations.max(1) };
    let press_stage = anchor_press(&inner, press, latent)?;
    let filter = press_stage.as_filter();
    let mut env = MujocoBackend::new(&task, target).map_err(input)?;
    env.reset(ep.meta.seed).map_err(input)?;
    let mut detector = SuccessDetector::new(&task, &MujocoBackend::object_state(&env));
    let mut source = LabelIntents::one(ep.clone());
    let stop = at_step.unwrap_or(usize::MAX);
    let mut last = 0;
    let mut on_step = |b: &mut dyn Backend, r: &StepRecord| -> Result<bool, RuntimeError> {
        last = r.step;
        let done = b.object_state().is_some_and(|s| detector.update(&s));
        Ok(!done && r.step < stop)
    };
    // A backend failure ends the rollout where it happened; draw that state.
    match run_episode_filtered(&mut env, &mut source, &decoder, filter, ep.meta.seed, task.spec.max_steps, &mut OnStep(&mut on_step)) {
        Ok(_) | Err(RuntimeError::Backend { .. } | RuntimeError::Stalled { .. }) => {}
        Err(e) => return Err(e.into()),
    }
    let frame = (last + 1).min(ep.contacts.len() - 1);
    let marks: Vec<[f64; 3]> = ep.contacts[frame].iter().map(|c| [c[0], c[1], c[2]]).collect();
    let title = format!(
        "{} {} -> {}, episode {} (seed {}), step {last}: {}",
        task.name(),
        labels.meta.source,
        target,
        ep.meta.episode,
        ep.meta.seed,
        if detector.succeeded() { "success" } else { "no success yet" }
    );
    crate::sim::picture::state_picture(&mut env, &title, &marks, "requested contacts (oracle intent)", out_png).map_err(input)?;
    Ok(last)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_is_reused_only_when_it_was_measured_the_same_way_after_its_policy() {
        let dir = tempfile::tempdir().unwrap();
        let ep = |i: usize| EpisodeResult {
            episode: i,
            seed: i as u64,
            success: i.is_multiple_of(2),
            steps: 10,
            source_frames: 11,
            decoder_contact_mm: None,
            measured_contact_mm: None,
            decoder_opposed_mm: None,
            unfaced_pct: None,
            peak_lift_mm: 0.0,
            peak_depress_mm: 0.0,
            decoder_labelled_mm: None,
            tracking_base_mm: 0.0,
            tracking_joint: 0.0,
            holds: 0,
            error: None,
        };
        let cell = CellResult {
            mode: "full".into(),
            task: "t".into(),
            source: "s".into(),
            target: "g".into(),
            episodes: (0..3).map(ep).collect(),
            discarded: 1,
            wall_s: 1.0,
            latent_id: "abc".into(),
            decoder_iterations: 4,
            press: PressSettings::off(),
            slot_rule: SlotRule::Mean,
        };
        let file = dir.path().join("cell.json");
        std::fs::write(&file, serde_json::to_string(&cell).unwrap()).unwrap();
        let policy = dir.path().join("policy");
        std::fs::create_dir_all(&policy).unwrap();
        let retarget = policy.join(crate::policy::retarget::RETARGET_FILE);
        std::fs::write(&retarget, "{}").unwrap();
        let at = |p: &Path, secs: u64| {
            std::fs::File::options().write(true).open(p).unwrap().set_modified(std::time::UNIX_EPOCH + std::time::Duration::from_secs(secs)).unwrap()
        };
        at(&retarget, 1_000);
        at(&file, 2_000);
        let plan = |mode, episodes, decoder_iterations| EvalPlan {
            mode,
            cells: Vec::new(),
            episodes,
            latent: Path::new("unused"),
            tasks_dir: Path::new("unused"),
            out_dir: dir.path(),
            record: false,
            table_stem: "table",
            decoder_iterations,
            press: PressSettings::off(),
            slot_rule: SlotRule::Mean,
            policy_root: dir.path(),
            reuse: true,
        };
        assert_eq!(reusable_cell(&file, &plan("full", 4, 4), "abc", Some(&policy)), Some(cell.clone()));
        assert_eq!(reusable_cell(&file, &plan("full", 4, 4), "other checkpoint", Some(&policy)), None);
        assert_eq!(reusable_cell(&file, &plan("full", 100, 4), "abc", Some(&policy)), None);
        assert_eq!(reusable_cell(&file, &plan("full", 4, 1), "abc", Some(&policy)), None);
        assert_eq!(reusable_cell(&file, &plan("no-latent", 4, 4), "abc", Some(&policy)), None);
        // a policy retrained after the cell was measured
        at(&retarget, 3_000);
        assert_eq!(reusable_cell(&file, &plan("full", 4, 4), "abc", Some(&policy)), None);
        assert_eq!(reusable_cell(&file, &plan("oracle", 4, 4), "abc", None), None, "mode differs");
    }
}
