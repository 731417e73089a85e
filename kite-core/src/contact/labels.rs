//! Latent intent labels of source demonstrations (paper appendix A.2.1, "Latent
//! intent labels"): per trajectory the selected template indices, per frame c_t
//! and z_t = psi(c_t) from a frozen latent checkpoint.
//!
//! c_t is FK of the selected points at the measured source configuration q_t
//! (the appendix's "after applying forward kinematics"). The commanded
//! configuration (recorded too) was tried instead, to carry a position-controlled
//! grasp's squeeze; on 10-episode checks of the nine cells it did no better (cube
//! worse: Robotiq -> Wuji 2/10 against 6/10; bottle 0/10 either way), so the
//! measured one stays.
//!
//! File (`kite label` writes `<demos>.labels.safetensors` beside the MCAP file):
//! one safetensors file, written atomically, with
//! - `z` f32 [F, dim Z]: z_t for every kept frame, episodes concatenated in order;
//! - `contacts` f32 [F, 6, 6]: c_t, K rows of (position m, unit normal), zero rows after K;
//! - `indices` i32 [E, 6]: the selected template indices per kept episode, -1 after K;
//! - `frames` i32 [E]: frames per kept episode;
//! - metadata (`kite` entry): [`LabelsMeta`] as JSON (task, source, hashes, the
//!   latent checkpoint's id, the contact source ([`ContactSource`]), per-episode
//!   extraction figures, discarded episodes).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{contacts_at, extract_by, trajectory_scores, Extraction, ObjectObservation, SlotRule, K_TRAJ_MAX};
use crate::embodiment::Embodiment;
use crate::geometry::{default_cache_dir, SurfaceGraph, Template};
use crate::io::{safetensors_bytes, write_atomic, Tensor, TensorFile};
use crate::plugin::runtime::PsiEncoder;
use crate::sim::demos::{read_demos, DemoEpisode, Demos};
use crate::sim::kinematic::ObjectScene;
use crate::sim::Task;

/// 3: contact scores on the object's geometry by default (`contact_source`).
/// 4: a one-cluster trajectory's two representatives are its two best-scored indices.
pub const LABELS_FORMAT: u32 = 4;

/// What the contact scores of a demonstration are measured against (O_t of
/// appendix A.2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ContactSource {
    /// The object's solid geometry (the task scene's geoms) at the recorded object
    /// state: [`super::frame_scores_on_geometry`].
    #[default]
    Geometry,
    /// The recorded object-only camera clouds (the policy's observation). The body
    /// hides the object where it touches it, so pads pressed on a cube score their
    /// sides, not their faces.
    Camera,
}

impl ContactSource {
    /// The body-less task scene that [`episode_observations`] needs for this source
    /// (None for the camera clouds, which are recorded).
    pub fn scene(self, task: &Task) -> Result<Option<ObjectScene>, LabelError> {
        match self {
            ContactSource::Geometry => Ok(Some(ObjectScene::new(task).map_err(input)?)),
            ContactSource::Camera => Ok(None),
        }
    }
}

/// The per-frame object observations of one episode for `source`: its recorded
/// clouds, or the object's geometry in `scene` (the episode's randomization is
/// re-made from its seed) at each recorded object state.
pub fn episode_observations(ep: &DemoEpisode, source: ContactSource, scene: Option<&mut ObjectScene>) -> Result<Vec<ObjectObservation>, LabelError> {
    match source {
        ContactSource::Camera => Ok(ep.frames.iter().map(|f| ObjectObservation::Cloud(f.cloud.clone())).collect()),
        ContactSource::Geometry => {
            let scene = scene.ok_or_else(|| input("contact source `geometry` needs the task scene"))?;
            scene.reset(ep.seed).map_err(input)?;
            ep.frames
                .iter()
                .map(|f| {
                    let state = f.object.as_ref().ok_or_else(|| {
                        input(format!("episode {} step {}: no /object/state recorded (an older `kite demo` file); re-record it, or use the camera clouds (--contact-source camera)", ep.episode, f.step))
                    })?;
                    Ok(ObjectObservation::Geometry(scene.object_geometry(state).map_err(input)?))
                })
                .collect()
        }
    }
}

/// Rows per frame in the `contacts` tensor (K_max) and features per row.
const ROW: usize = 6;

#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    #[error("{0}")]
    Input(String),
}

fn input(m: impl std::fmt::Display) -> LabelError {
    LabelError::Input(m.to_string())
}

/// Extraction figures of one kept episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLabelMeta {
    pub episode: usize,
    pub seed: u64,
    pub success: bool,
    pub frames: usize,
    pub indices: Vec<usize>,
    pub k_traj: usize,
    pub mean_components: f64,
    pub contact_frames: usize,
    pub fallback: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelsMeta {
    pub format: u32,
    pub task: String,
    pub source: String,
    pub source_hash: String,
    pub template_hash: String,
    /// The latent checkpoint directory psi came from, and its content id ([`checkpoint_id`]).
    pub latent_checkpoint: String,
    pub latent_id: String,
    pub z_dim: usize,
    /// The demonstration file's name and SHA-256.
    pub demos: String,
    pub demos_sha256: String,
    /// What the contact scores were measured against.
    pub contact_source: ContactSource,
    /// How K_traj was formed (absent in files written before the choice existed: the paper's mean rule).
    #[serde(default)]
    pub slot_rule: SlotRule,
    pub episodes: Vec<EpisodeLabelMeta>,
    /// Episodes without any contact candidate (appendix A.2.1: discarded).
    pub discarded: Vec<usize>,
}

/// One kept episode: c_t and z_t per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LabeledEpisode {
    pub meta: EpisodeLabelMeta,
    pub contacts: Vec<Vec<[f64; 6]>>,
    pub z: Vec<Vec<f32>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Labels {
    pub meta: LabelsMeta,
    pub episodes: Vec<LabeledEpisode>,
}

/// A latent checkpoint's content id: SHA-256 over its `checkpoint.json` and
/// `model.safetensors` (labels and policies name the checkpoint they belong to).
pub fn checkpoint_id(dir: &Path) -> Result<String, LabelError> {
    let mut h = Sha256::new();
    for f in ["checkpoint.json", "model.safetensors"] {
        let p = dir.join(f);
        let bytes = std::fs::read(&p).map_err(|e| input(format!("{}: cannot read the latent checkpoint: {e}", p.display())))?;
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(format!("{:x}", h.finalize()))
}

/// The default labels path beside a demonstration file: `x.mcap` -> `x.labels.safetensors`.
pub fn default_labels_path(demos: &Path) -> PathBuf {
    demos.with_extension("labels.safetensors")
}

/// Extraction of one episode (scores against `objects`, one per frame, then
/// [`super::extract_with`]); `None` when it has no contact.
pub fn extract_episode(
    template: &Template,
    body: &Embodiment,
    graph: &SurfaceGraph,
    ep: &DemoEpisode,
    objects: &[ObjectObservation],
    slots: Option<usize>,
    rule: SlotRule,
) -> Option<Extraction> {
    let qs: Vec<Vec<f64>> = ep.frames.iter().map(|f| f.q.clone()).collect();
    let scores = trajectory_scores(template, &body.model, &qs, objects);
    extract_by(template, graph, &scores, slots, rule)
}

/// Labels the demonstrations `demos_path` (recorded by `kite demo`) with psi of the
/// latent checkpoint `latent`; the task file is `task_path`, or `tasks/<task>.yaml`.
/// `progress(done, total)` per episode.
pub fn label_demos(demos_path: &Path, latent: &Path, task_path: Option<&Path>, progress: &mut dyn FnMut(usize, usize)) -> Result<Labels, LabelError> {
    label_demos_with(demos_path, latent, task_path, None, ContactSource::default(), SlotRule::default(), progress)
}

/// [`label_demos`] with `slots` contact slots per trajectory instead of K_traj
/// (the w/o-Latent ablation, appendix B.2; `None`: K_traj formed by `rule`) and the
/// contact scores measured against `source`.
#[allow(clippy::too_many_arguments)]
pub fn label_demos_with(
    demos_path: &Path,
    latent: &Path,
    task_path: Option<&Path>,
    slots: Option<usize>,
    source: ContactSource,
    rule: SlotRule,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Labels, LabelError> {
    let demos = read_demos(demos_path).map_err(input)?;
    let default_task = PathBuf::from("tasks").join(format!("{}.yaml", demos.task));
    let task_path = task_path.unwrap_or(&default_task);
    let task = Task::load(task_path).map_err(|e| input(format!("{e} (the demonstrations are of task `{}`; pass its YAML with --task)", demos.task)))?;
    if task.name() != demos.task {
        return Err(input(format!("{}: task `{}`, but {} holds demonstrations of `{}`", task_path.display(), task.name(), demos_path.display(), demos.task)));
    }
    let bytes = std::fs::read(demos_path).map_err(|e| input(format!("{}: {e}", demos_path.display())))?;
    let demos_sha256 = format!("{:x}", Sha256::digest(&bytes));
    label(&demos, demos_path, &demos_sha256, &task, latent, slots, source, rule, progress)
}

/// [`label_demos_with`] on demonstrations of `task` already read (the source body
/// is the task's body of that name).
#[allow(clippy::too_many_arguments)]
pub fn label(
    demos: &Demos,
    demos_path: &Path,
    demos_sha256: &str,
    task: &Task,
    latent: &Path,
    slots: Option<usize>,
    source: ContactSource,
    rule: SlotRule,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Labels, LabelError> {
    if slots.is_some_and(|k| !(2..=K_TRAJ_MAX).contains(&k)) {
        return Err(input(format!("{slots:?} contact slots; expected 2 to {K_TRAJ_MAX}")));
    }
    let body_path = task.body_path(&demos.source).map_err(input)?;
    let body = Embodiment::load(&body_path).map_err(input)?;
    let names: Vec<String> = body.model.layout.slots.iter().map(|s| s.name.clone()).collect();
    if !demos.slot_names.is_empty() && demos.slot_names != names {
        return Err(input(format!(
            "{}: the source configuration's slots ({} of them) differ from {}'s layout ({}); was the body changed since recording?",
            demos_path.display(),
            demos.slot_names.len(),
            body_path.display(),
            names.len()
        )));
    }
    let (template, _) = Template::load_or_build(&body, &default_cache_dir()).map_err(input)?;
    let graph = SurfaceGraph::build(&template, &body.model);
    let encoder = PsiEncoder::from_checkpoint(latent).map_err(input)?;
    let latent_id = checkpoint_id(latent)?;
    let mut scene = source.scene(task)?;
    let mut episodes = Vec::new();
    let mut discarded = Vec::new();
    let total = demos.episodes.len();
    for (k, ep) in demos.episodes.iter().enumerate() {
        for f in &ep.frames {
            if f.q.len() != body.model.layout.dim() || f.q_target.as_ref().is_some_and(|t| t.len() != f.q.len()) {
                return Err(input(format!(
                    "{}: episode {} step {}: q (or q_target) has {} values, {} has {}",
                    demos_path.display(),
                    ep.episode,
                    f.step,
                    f.q.len(),
                    body_path.display(),
                    body.model.layout.dim()
                )));
            }
        }
        let objects = episode_observations(ep, source, scene.as_mut()).map_err(|e| input(format!("{}: {e}", demos_path.display())))?;
        match extract_episode(&template, &body, &graph, ep, &objects, slots, rule) {
            None => discarded.push(ep.episode),
            Some(x) => {
                let contacts: Vec<Vec<[f64; 6]>> = ep.frames.iter().map(|f| contacts_at(&template, &body.model, &f.q, &x.indices)).collect();
                let z = encoder.encode_batch(&contacts).map_err(input)?;
                episodes.push(LabeledEpisode {
                    meta: EpisodeLabelMeta {
                        episode: ep.episode,
                        seed: ep.seed,
                        success: ep.success,
                        frames: ep.frames.len(),
                        indices: x.indices,
                        k_traj: x.k_traj,
                        mean_components: x.mean_components,
                        contact_frames: x.contact_frames,
                        fallback: x.fallback,
                    },
                    contacts,
                    z,
                });
            }
        }
        progress(k + 1, total);
    }
    let meta = LabelsMeta {
        format: LABELS_FORMAT,
        task: demos.task.clone(),
        source: demos.source.clone(),
        source_hash: body.content_hash.clone(),
        template_hash: template.content_hash(),
        latent_checkpoint: latent.display().to_string(),
        latent_id,
        z_dim: encoder.z_dim(),
        demos: demos_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        demos_sha256: demos_sha256.to_string(),
        contact_source: source,
        slot_rule: rule,
        episodes: episodes.iter().map(|e| e.meta.clone()).collect(),
        discarded,
    };
    Ok(Labels { meta, episodes })
}

impl Labels {
    /// Writes the labels file atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), LabelError> {
        let zd = self.meta.z_dim;
        let (mut z, mut c, mut idx, mut frames) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for e in &self.episodes {
            frames.push(e.z.len() as i32);
            for k in 0..K_TRAJ_MAX {
                idx.push(e.meta.indices.get(k).map(|&i| i as i32).unwrap_or(-1));
            }
            for (zt, ct) in e.z.iter().zip(&e.contacts) {
                z.extend_from_slice(zt);
                for k in 0..K_TRAJ_MAX {
                    let row = ct.get(k).copied().unwrap_or([0.0; ROW]);
                    c.extend(row.iter().map(|&v| v as f32));
                }
            }
        }
        let f = frames.iter().map(|&n| n as usize).sum::<usize>();
        let meta = serde_json::to_string(&self.meta).map_err(input)?;
        let bytes = safetensors_bytes(
            vec![
                ("z", Tensor::f32(vec![f, zd], &z)),
                ("contacts", Tensor::f32(vec![f, K_TRAJ_MAX, ROW], &c)),
                ("indices", Tensor::i32(vec![self.episodes.len(), K_TRAJ_MAX], &idx)),
                ("frames", Tensor::i32(vec![self.episodes.len()], &frames)),
            ],
            &meta,
        )
        .map_err(|e| input(format!("{}: {e}", path.display())))?;
        write_atomic(path, &bytes).map_err(|e| input(format!("{}: cannot write: {e}", path.display())))
    }

    /// Reads a labels file; errors name the file and what does not fit.
    pub fn load(path: &Path) -> Result<Labels, LabelError> {
        let bad = |m: String| input(format!("{}: {m}", path.display()));
        let file = TensorFile::read(path).map_err(|e| bad(format!("not a labels file: {e}")))?;
        let meta_text = file.meta().ok_or_else(|| bad("no labels metadata: not written by `kite label`".into()))?;
        let meta: LabelsMeta = serde_json::from_str(&meta_text).map_err(|e| bad(format!("labels metadata: {e}")))?;
        if meta.format != LABELS_FORMAT {
            return Err(bad(format!("labels format {}; this KITE reads {LABELS_FORMAT}", meta.format)));
        }
        let (zs, z) = file.f32("z").map_err(&bad)?;
        let (cs, c) = file.f32("contacts").map_err(&bad)?;
        let (_, frames) = file.i32("frames").map_err(&bad)?;
        let total: usize = frames.iter().map(|&n| n.max(0) as usize).sum();
        if zs != vec![total, meta.z_dim] || cs != vec![total, K_TRAJ_MAX, ROW] || frames.len() != meta.episodes.len() {
            return Err(bad(format!("tensor shapes z {zs:?}, contacts {cs:?}, {} episodes do not fit {} frames of dim Z {}", frames.len(), total, meta.z_dim)));
        }
        let mut episodes = Vec::with_capacity(meta.episodes.len());
        let mut at = 0usize;
        for em in &meta.episodes {
            let k = em.indices.len();
            if em.frames == 0 || !(1..=K_TRAJ_MAX).contains(&k) {
                return Err(bad(format!("episode {}: {} frames and {k} contacts", em.episode, em.frames)));
            }
            let mut ez = Vec::with_capacity(em.frames);
            let mut ec = Vec::with_capacity(em.frames);
            for t in at..at + em.frames {
                ez.push(z[t * meta.z_dim..(t + 1) * meta.z_dim].to_vec());
                let rows = (0..k)
                    .map(|r| {
                        let o = (t * K_TRAJ_MAX + r) * ROW;
                        std::array::from_fn(|f| c[o + f] as f64)
                    })
                    .collect();
                ec.push(rows);
            }
            at += em.frames;
            episodes.push(LabeledEpisode { meta: em.clone(), contacts: ec, z: ez });
        }
        if at != total {
            return Err(bad(format!("{total} frames stored, the episodes name {at}")));
        }
        Ok(Labels { meta, episodes })
    }
}
