//! Training recipes (`recipes/*.yaml`): the body family, the architecture,
//! the optimiser and schedule, and the evaluation size. Unknown keys are
//! rejected. Family paths are relative to the recipe file.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::model::ModelConfig;
use super::LatentError;

/// The CPU-sized default recipe, embedded so `kite onboard` runs with no other argument.
pub const DEFAULT_RECIPE: &str = include_str!("../../../recipes/default.yaml");

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceKind {
    /// burn's pure-Rust CPU backend (gemm + SIMD + rayon).
    Flex,
    /// burn's CUDA backend (build with `--features cuda`).
    Cuda,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DataSource {
    /// Fresh pairs synthesized at every step from the kinematics (no dataset on disk).
    OnTheFly,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Optimiser steps; every step takes one batch from each body.
    pub steps: u64,
    pub batch_per_body: usize,
    /// Adam learning rate after warm-up.
    pub lr: f64,
    pub weight_decay: f64,
    pub warmup_steps: u64,
    /// Cosine decay to `lr * final_lr_fraction` at the last step.
    #[serde(default)]
    pub final_lr_fraction: f64,
    pub data: DataSource,
    /// Write a resumable checkpoint every this many steps (and at the end).
    pub checkpoint_every: u64,
    /// Wider q_init perturbations for part of every training batch (none: the
    /// appendix's noise for every example), see [`InitWidening`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_init_widening: Option<InitWidening>,
    /// Weight of the assignment supervision (0: none): a cross-entropy term per
    /// sorted-contact anchor between the decoder's per-anchor assignment over its
    /// body tokens and the tokens nearest to the template point the synthesis
    /// picked for that contact (`data::AssignmentTargets`), added to Eq. 5's loss
    /// (issue 21, item 5). The logged loss stays Eq. 5's.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub assignment_supervision: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// A share of each training batch whose q_init perturbation (appendix A.1.1:
/// 5 mm, 5 degrees, 0.05 of each joint's range) is scaled by `scale`: the
/// base's translation offset and rotation angle and each joint's offset
/// (clamped to the limits again); q_goal follows the mask as before. The
/// runtime applies the decoder from the measured configuration, which lies
/// farther from the intent's solution than the appendix's noise whenever the
/// body lags a moving source.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitWidening {
    /// Share of each batch's synthesized rows that is widened, in [0, 1].
    pub fraction: f64,
    /// Factor on their perturbation, at least 1.
    pub scale: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Held-out synthesized pairs per body.
    pub examples_per_body: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    pub name: String,
    #[serde(default)]
    pub description: Option<String>,
    pub device: DeviceKind,
    pub seed: u64,
    /// Embodiment YAMLs trained jointly.
    pub family: Vec<PathBuf>,
    pub model: ModelConfig,
    pub train: TrainConfig,
    pub eval: EvalConfig,
}

impl Recipe {
    pub fn from_yaml(file: &Path, text: &str) -> Result<Recipe, LatentError> {
        let r: Recipe = serde_yaml::from_str(text).map_err(|e| {
            let loc = e.location().map(|l| format!(":{}:{}", l.line(), l.column())).unwrap_or_default();
            LatentError::Recipe(format!("{}{loc}: {e}", file.display()))
        })?;
        let bad = |m: String| LatentError::Recipe(format!("{}: {m}", file.display()));
        r.model.validate().map_err(bad)?;
        if r.family.is_empty() {
            return Err(bad("`family` is empty; expected at least one embodiment YAML".into()));
        }
        let t = &r.train;
        if t.steps == 0 || t.batch_per_body == 0 || t.checkpoint_every == 0 {
            return Err(bad("train.steps, train.batch_per_body and train.checkpoint_every must be at least 1".into()));
        }
        if !(t.lr.is_finite() && t.lr > 0.0 && t.weight_decay.is_finite() && t.weight_decay >= 0.0) {
            return Err(bad(format!("train.lr ({}) must be positive and train.weight_decay ({}) non-negative", t.lr, t.weight_decay)));
        }
        if !(0.0..=1.0).contains(&t.final_lr_fraction) {
            return Err(bad("train.final_lr_fraction must lie in [0, 1]".into()));
        }
        if let Some(w) = &t.q_init_widening {
            if !((0.0..=1.0).contains(&w.fraction) && w.scale.is_finite() && w.scale >= 1.0) {
                return Err(bad(format!(
                    "train.q_init_widening: fraction {} must lie in [0, 1] and scale {} be a finite factor of at least 1",
                    w.fraction, w.scale
                )));
            }
        }
        if !(t.assignment_supervision.is_finite() && t.assignment_supervision >= 0.0) {
            return Err(bad(format!("train.assignment_supervision must be a weight of 0 or more, got {}", t.assignment_supervision)));
        }
        if t.assignment_supervision > 0.0 && (r.model.anchors != super::model::AnchorMode::SortedContacts || r.model.anchor_assignment_weight <= 0.0) {
            return Err(bad(
                "train.assignment_supervision supervises the per-anchor assignment of the contacts themselves: it needs model.anchors: sorted_contacts and a positive model.anchor_assignment_weight".into(),
            ));
        }
        if r.eval.examples_per_body == 0 {
            return Err(bad("eval.examples_per_body must be at least 1".into()));
        }
        Ok(r)
    }

    pub fn load(path: &Path) -> Result<(Recipe, PathBuf), LatentError> {
        let text = crate::io::read_yaml_input(path).map_err(|e| LatentError::Recipe(format!("{}: cannot read the recipe: {e}", path.display())))?;
        Ok((Self::from_yaml(path, &text)?, path.parent().unwrap_or(Path::new(".")).to_path_buf()))
    }

    /// The recipe at `path`, or the embedded default recipe (family paths then
    /// relative to `recipes/`), with the directory its family paths are relative to.
    pub fn load_or_default(path: Option<&Path>) -> Result<(Recipe, PathBuf), LatentError> {
        match path {
            Some(p) => Self::load(p),
            None => Ok((Self::from_yaml(Path::new("recipes/default.yaml (embedded)"), DEFAULT_RECIPE)?, PathBuf::from("recipes"))),
        }
    }

    /// Learning rate at `step` (0-based): linear warm-up, then cosine decay. A pure
    /// function of the step, so a resumed run follows the same schedule.
    pub fn lr_at(&self, step: u64) -> f64 {
        let t = &self.train;
        warmup_cosine_lr(t.lr, t.warmup_steps, t.steps, t.final_lr_fraction, step)
    }
}

/// Learning rate at `step` (0-based) of `steps`: linear warm-up over
/// `warmup_steps` to `lr`, then cosine decay to `lr * final_fraction` at the
/// last step. A pure function of the step, so a resumed run follows the same
/// schedule. Shared by the latent and policy trainings.
pub(crate) fn warmup_cosine_lr(lr: f64, warmup_steps: u64, steps: u64, final_fraction: f64, step: u64) -> f64 {
    if step < warmup_steps {
        return lr * (step + 1) as f64 / warmup_steps as f64;
    }
    let span = (steps.saturating_sub(warmup_steps)).max(1) as f64;
    let x = ((step - warmup_steps) as f64 / span).min(1.0);
    let lo = lr * final_fraction;
    lo + (lr - lo) * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
}
