//! `kite retarget-policy` (paper Sec. 3.4): after a body joins the family and Z
//! changes, the source demonstrations are labelled again with the current psi
//! (appendix A.2.1) and pi is retrained on (o_t, z_{t-1}, z_t). The checkpoint
//! names the latent checkpoint it belongs to (`retarget.json` beside the
//! weights) and is refused with any other.
//!
//! The w/o-Latent ablation (appendix B.2) trains the same policy on raw contact
//! slots instead: a fixed number of contacts per task (two for cube picking,
//! three for keyboard pressing and bottle pumping), each (position m, unit
//! normal), flattened; at run time they go through psi into the same decoder.
//!
//! pi's proprioception at t = 0, a_{-1}, is the mean first-frame target of the
//! training demonstrations (training uses a_{-1} := a_0; at run time a_0 is not
//! known, and the source starts from the same pose in every episode, so a_0 hardly
//! varies).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::train::resume;
use super::{train, PolicyEpisode, PolicyError, PolicyMeta, PolicyRecipe, TrainReport};
use crate::contact::labels::{checkpoint_id, label_demos_with, ContactSource};
use crate::io::write_atomic;
use crate::sim::demos::read_demos;

pub const RETARGET_FILE: &str = "retarget.json";
pub const RETARGET_FORMAT: u32 = 1;
/// Values per contact slot: position (3, world frame, metres) and unit normal (3).
pub const SLOT_FEATURES: usize = 6;

/// The w/o-Latent ablation's contact slots per task (appendix B.2).
pub fn ablation_slots(task: &str) -> Option<usize> {
    match task {
        "cube_pick" => Some(2),
        "keyboard_press" | "bottle_pump" => Some(3),
        _ => None,
    }
}

/// What a retargeted policy was trained from (`retarget.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetargetInfo {
    pub format: u32,
    pub task: String,
    pub source: String,
    pub demos: String,
    pub demos_sha256: String,
    pub latent_checkpoint: String,
    pub latent_id: String,
    /// `latent` or `contact-slots`.
    pub target_kind: String,
    /// Contact slots of a `contact-slots` policy.
    pub slots: Option<usize>,
    /// a_{-1} at the first decision step (see the module docs).
    pub initial_target: Vec<f32>,
    pub episodes: usize,
    pub discarded: usize,
    pub frames: usize,
}

impl RetargetInfo {
    pub fn load(dir: &Path) -> Result<RetargetInfo, PolicyError> {
        let p = dir.join(RETARGET_FILE);
        let text = std::fs::read_to_string(&p)
            .map_err(|e| PolicyError::Checkpoint(format!("{}: cannot read ({e}); is this a `kite retarget-policy` checkpoint?", p.display())))?;
        let info: RetargetInfo = serde_json::from_str(&text).map_err(|e| PolicyError::Checkpoint(format!("{}: {e}", p.display())))?;
        if info.format != RETARGET_FORMAT {
            return Err(PolicyError::Checkpoint(format!("{}: format {}; this KITE reads {RETARGET_FORMAT}", p.display(), info.format)));
        }
        Ok(info)
    }
}

pub struct RetargetOptions<'a> {
    pub task_path: &'a Path,
    /// Source demonstrations recorded by `kite demo` (MCAP).
    pub demos: &'a Path,
    /// The latent checkpoint directory whose psi labels them.
    pub latent: &'a Path,
    pub recipe: &'a PolicyRecipe,
    pub out_dir: &'a Path,
    /// `latent` (KITE) or `contact-slots` (w/o Latent).
    pub target_kind: &'a str,
    /// Continue the interrupted training in `out_dir` from its last periodic
    /// checkpoint (same recipe, demonstrations and labels) instead of starting afresh.
    pub resume: bool,
}

/// Progress: (stage, done, total, loss).
pub type RetargetProgress<'a> = &'a mut dyn FnMut(&str, usize, usize, f32);

/// Labels the demonstrations and trains pi; writes the checkpoint and `retarget.json` into `out_dir`.
pub fn retarget_policy(o: &RetargetOptions<'_>, progress: RetargetProgress<'_>) -> Result<(TrainReport, RetargetInfo), PolicyError> {
    let data = |m: String| PolicyError::Data(m);
    let task_name = crate::sim::Task::load(o.task_path).map_err(|e| data(e.to_string()))?.name().to_string();
    let slots = match o.target_kind {
        "latent" => None,
        "contact-slots" => Some(
            ablation_slots(&task_name)
                .ok_or_else(|| data(format!("task `{task_name}` has no w/o-Latent slot count (appendix B.2 names cube_pick, keyboard_press, bottle_pump)")))?,
        ),
        other => return Err(data(format!("target kind `{other}`; expected `latent` or `contact-slots`"))),
    };
    let labels = label_demos_with(o.demos, o.latent, Some(o.task_path), slots, ContactSource::default(), crate::contact::SlotRule::default(), &mut |d, t| {
        progress("labelling", d, t, f32::NAN)
    })
    .map_err(|e| data(e.to_string()))?;
    let demos = read_demos(o.demos).map_err(|e| data(e.to_string()))?;
    let mut episodes = Vec::with_capacity(labels.episodes.len());
    for le in &labels.episodes {
        let de = demos
            .episodes
            .iter()
            .find(|d| d.episode == le.meta.episode)
            .ok_or_else(|| data(format!("{}: episode {} vanished", o.demos.display(), le.meta.episode)))?;
        let clouds = de.frames.iter().map(|f| f.cloud.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()).collect();
        let targets = match slots {
            None => le.z.clone(),
            Some(_) => le.contacts.iter().map(|c| c.iter().flatten().map(|&v| v as f32).collect()).collect(),
        };
        episodes.push(PolicyEpisode { clouds, targets });
    }
    if episodes.is_empty() {
        return Err(data(format!("{}: no demonstration with contact to learn from", o.demos.display())));
    }
    let target_dim = episodes[0].targets[0].len();
    let mut initial_target = vec![0.0f32; target_dim];
    for e in &episodes {
        for (a, v) in initial_target.iter_mut().zip(&e.targets[0]) {
            *a += v / episodes.len() as f32;
        }
    }
    let latent_id = checkpoint_id(o.latent).map_err(|e| data(e.to_string()))?;
    let meta = PolicyMeta { target_kind: o.target_kind.to_string(), target_dim, latent_checkpoint: latent_id.clone(), task: task_name.clone() };
    let report = if o.resume {
        resume(&episodes, o.recipe, meta, o.out_dir, &mut |s, t, l| progress("training", s, t, l))?.1
    } else {
        train(&episodes, o.recipe, meta, o.out_dir, &mut |s, t, l| progress("training", s, t, l))?
    };
    let info = RetargetInfo {
        format: RETARGET_FORMAT,
        task: task_name,
        source: labels.meta.source.clone(),
        demos: o.demos.display().to_string(),
        demos_sha256: labels.meta.demos_sha256.clone(),
        latent_checkpoint: o.latent.display().to_string(),
        latent_id,
        target_kind: o.target_kind.to_string(),
        slots,
        initial_target,
        episodes: episodes.len(),
        discarded: labels.meta.discarded.len(),
        frames: episodes.iter().map(|e| e.targets.len()).sum(),
    };
    let p: PathBuf = o.out_dir.join(RETARGET_FILE);
    let text = serde_json::to_string_pretty(&info).map_err(|e| PolicyError::Checkpoint(e.to_string()))?;
    write_atomic(&p, text.as_bytes()).map_err(|e| PolicyError::Checkpoint(format!("{}: cannot write: {e}", p.display())))?;
    Ok((report, info))
}
