//! Policy training recipes (`recipes/policy/*.yaml`): architecture, noise
//! schedule, optimiser, EMA and augmentation. Unknown keys are rejected; every
//! error names the file and the field. The iDP3 value of each setting is in
//! `recipes/policy/paper.yaml`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::PolicyError;
pub use crate::latent::recipe::DeviceKind;

/// The CPU-sized default recipe, embedded so commands run without `--recipe`.
pub const DEFAULT_RECIPE: &str = include_str!("../../../recipes/policy/default.yaml");

/// The multi-stage PointNet over the cloud and the MLP over a_{t-1}.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// Width of the per-point layers (iDP3 `h_dim`: 128).
    pub hidden: usize,
    /// Stages (per-point layer, global max-pool, fuse; iDP3 `num_layers`: 4).
    pub stages: usize,
    /// Cloud feature size after the final projection and max-pool (iDP3 `out_channels`: 128).
    pub out_dim: usize,
    /// LayerNorm after each per-point layer and on the pooled feature (iDP3 `use_layernorm`).
    pub layernorm: bool,
    /// Layer widths of the MLP over a_{t-1}, the last being its output (DP3 `state_mlp_size`: [64, 64]).
    pub state_mlp: Vec<usize>,
}

/// The conditional 1-D UNet denoiser (Diffusion Policy's `ConditionalUnet1D`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnetConfig {
    /// Channels per level (iDP3: [256, 512, 1024]); the horizon halves at each level but the last.
    pub down_dims: Vec<usize>,
    pub kernel_size: usize,
    /// GroupNorm groups (every entry of `down_dims` must be a multiple).
    pub n_groups: usize,
    pub diffusion_step_embed_dim: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaSchedule {
    /// The cosine schedule (Nichol & Dhariwal 2021) as diffusers' `squaredcos_cap_v2`, betas capped at 0.999.
    SquaredcosCapV2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictionType {
    /// The network predicts the clean chunk x_0 (iDP3, DP3).
    Sample,
    /// The network predicts the noise (Diffusion Policy's image configs).
    Epsilon,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionConfig {
    pub num_train_timesteps: usize,
    pub num_inference_steps: usize,
    pub beta_schedule: BetaSchedule,
    pub prediction_type: PredictionType,
    /// Clamp the predicted x_0 to [-1, 1] at every DDIM step.
    pub clip_sample: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmaConfig {
    /// diffusers `EMAModel`: decay = 1 - (1 + step)^-power, capped at `max_value`.
    pub power: f64,
    pub max_value: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub batch_size: usize,
    /// Length of training: passes over the training windows (iDP3: 301) ...
    #[serde(default)]
    pub epochs: Option<u64>,
    /// ... or optimiser steps (exactly one of `epochs` and `steps`).
    #[serde(default)]
    pub steps: Option<u64>,
    /// AdamW learning rate after warm-up; cosine decay to 0 at the last step.
    pub lr: f64,
    pub betas: [f64; 2],
    pub eps: f64,
    pub weight_decay: f64,
    pub warmup_steps: u64,
    pub ema: EmaConfig,
    /// Write a resumable checkpoint every this many steps (and at the end).
    pub checkpoint_every: u64,
    /// Append a line to `metrics.jsonl` every this many steps.
    #[serde(default = "default_log_every")]
    pub log_every: u64,
}

fn default_log_every() -> u64 {
    10
}

/// Point-cloud noise augmentation (appendix C.4), applied in metres before normalisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AugmentConfig {
    /// Zero-mean Gaussian noise on every point, metres (paper, real world: 0.003).
    #[serde(default)]
    pub point_noise_std_m: f64,
    /// Fraction of points that also get outlier noise (paper: 0.01) ...
    #[serde(default)]
    pub outlier_fraction: f64,
    /// ... of this standard deviation, metres (paper: 0.1).
    #[serde(default)]
    pub outlier_std_m: f64,
}

impl AugmentConfig {
    pub fn is_off(&self) -> bool {
        self.point_noise_std_m == 0.0 && (self.outlier_fraction == 0.0 || self.outlier_std_m == 0.0)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyRecipe {
    pub name: String,
    #[serde(default)]
    pub description: Option<String>,
    pub device: DeviceKind,
    pub seed: u64,
    /// Points per cloud the encoder sees; larger clouds are downsampled uniformly at random (iDP3).
    pub num_points: usize,
    /// Observations in the condition (iDP3: 2).
    pub n_obs_steps: usize,
    /// Targets per predicted chunk (iDP3: 16).
    pub horizon: usize,
    /// Targets of a chunk executed before resampling (iDP3: 15).
    pub n_action_steps: usize,
    pub encoder: EncoderConfig,
    pub unet: UnetConfig,
    pub diffusion: DiffusionConfig,
    pub train: TrainConfig,
    #[serde(default)]
    pub augment: AugmentConfig,
}

impl PolicyRecipe {
    pub fn from_yaml(file: &Path, text: &str) -> Result<PolicyRecipe, PolicyError> {
        let r: PolicyRecipe = serde_yaml::from_str(text).map_err(|e| {
            let loc = e.location().map(|l| format!(":{}:{}", l.line(), l.column())).unwrap_or_default();
            PolicyError::Recipe(format!("{}{loc}: {e}", file.display()))
        })?;
        r.validate().map_err(|m| PolicyError::Recipe(format!("{}: {m}", file.display())))?;
        Ok(r)
    }

    pub fn load(path: &Path) -> Result<PolicyRecipe, PolicyError> {
        let text = std::fs::read_to_string(path).map_err(|e| PolicyError::Recipe(format!("{}: cannot read the recipe: {e}", path.display())))?;
        Self::from_yaml(path, &text)
    }

    /// The recipe at `path`, or the embedded default.
    pub fn load_or_default(path: Option<&Path>) -> Result<PolicyRecipe, PolicyError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::from_yaml(Path::new("recipes/policy/default.yaml (embedded)"), DEFAULT_RECIPE),
        }
    }

    /// Checks the fields against each other; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: usize, f: &str| if v == 0 { Err(format!("`{f}` must be at least 1")) } else { Ok(()) };
        pos(self.num_points, "num_points")?;
        pos(self.n_obs_steps, "n_obs_steps")?;
        pos(self.horizon, "horizon")?;
        pos(self.n_action_steps, "n_action_steps")?;
        if self.n_obs_steps - 1 + self.n_action_steps > self.horizon {
            return Err(format!(
                "`n_action_steps` ({}) + `n_obs_steps` - 1 ({}) exceeds `horizon` ({}): the executed targets start at chunk index n_obs_steps - 1",
                self.n_action_steps,
                self.n_obs_steps - 1,
                self.horizon
            ));
        }
        let e = &self.encoder;
        pos(e.hidden, "encoder.hidden")?;
        pos(e.stages, "encoder.stages")?;
        pos(e.out_dim, "encoder.out_dim")?;
        if e.state_mlp.is_empty() || e.state_mlp.contains(&0) {
            return Err("`encoder.state_mlp` must list at least one positive layer width".into());
        }
        let u = &self.unet;
        if u.down_dims.is_empty() {
            return Err("`unet.down_dims` must list at least one level".into());
        }
        pos(u.n_groups, "unet.n_groups")?;
        if let Some(d) = u.down_dims.iter().find(|&&d| d == 0 || d % u.n_groups != 0) {
            return Err(format!("`unet.down_dims` entry {d} is not a positive multiple of `unet.n_groups` ({})", u.n_groups));
        }
        if u.kernel_size.is_multiple_of(2) {
            return Err(format!("`unet.kernel_size` ({}) must be odd (same-length convolutions)", u.kernel_size));
        }
        if u.diffusion_step_embed_dim < 4 || !u.diffusion_step_embed_dim.is_multiple_of(2) {
            return Err(format!("`unet.diffusion_step_embed_dim` ({}) must be even and at least 4", u.diffusion_step_embed_dim));
        }
        let halvings = u.down_dims.len() - 1;
        if !self.horizon.is_multiple_of(1 << halvings) {
            return Err(format!(
                "`horizon` ({}) must be divisible by 2^{halvings} (the UNet halves it at each of its {} levels but the last)",
                self.horizon,
                u.down_dims.len()
            ));
        }
        let d = &self.diffusion;
        pos(d.num_train_timesteps, "diffusion.num_train_timesteps")?;
        if d.num_inference_steps == 0 || d.num_inference_steps > d.num_train_timesteps {
            return Err(format!(
                "`diffusion.num_inference_steps` ({}) must lie in 1..=diffusion.num_train_timesteps ({})",
                d.num_inference_steps, d.num_train_timesteps
            ));
        }
        let t = &self.train;
        pos(t.batch_size, "train.batch_size")?;
        match (t.epochs, t.steps) {
            (Some(n), None) | (None, Some(n)) if n > 0 => {}
            _ => return Err("set exactly one of `train.epochs` and `train.steps`, to at least 1".into()),
        }
        if t.checkpoint_every == 0 || t.log_every == 0 {
            return Err("`train.checkpoint_every` and `train.log_every` must be at least 1".into());
        }
        if !(t.lr.is_finite() && t.lr > 0.0) {
            return Err(format!("`train.lr` ({}) must be positive", t.lr));
        }
        if !(t.weight_decay.is_finite() && t.weight_decay >= 0.0 && t.eps.is_finite() && t.eps > 0.0) {
            return Err("`train.weight_decay` must be non-negative and `train.eps` positive".into());
        }
        if !t.betas.iter().all(|b| (0.0..1.0).contains(b)) {
            return Err(format!("`train.betas` ({:?}) must lie in [0, 1)", t.betas));
        }
        if !(t.ema.power.is_finite() && t.ema.power > 0.0 && (0.0..=1.0).contains(&t.ema.max_value)) {
            return Err("`train.ema.power` must be positive and `train.ema.max_value` in [0, 1]".into());
        }
        let a = &self.augment;
        let len_ok = |v: f64| v.is_finite() && v >= 0.0;
        if !len_ok(a.point_noise_std_m) || !len_ok(a.outlier_std_m) || !(0.0..=1.0).contains(&a.outlier_fraction) {
            return Err("`augment`: the standard deviations must be non-negative lengths in metres, `outlier_fraction` in [0, 1]".into());
        }
        Ok(())
    }

    /// Optimiser steps for a dataset of `windows` training windows.
    pub fn total_steps(&self, windows: usize) -> u64 {
        match (self.train.steps, self.train.epochs) {
            (Some(s), _) => s,
            (None, Some(e)) => e * self.steps_per_epoch(windows),
            (None, None) => 0,
        }
    }

    pub fn steps_per_epoch(&self, windows: usize) -> u64 {
        windows.div_ceil(self.train.batch_size).max(1) as u64
    }

    /// Learning rate at `step` of `total` (warm-up, then cosine decay to 0 as diffusers' `cosine`).
    pub fn lr_at(&self, step: u64, total: u64) -> f64 {
        crate::latent::recipe::warmup_cosine_lr(self.train.lr, self.train.warmup_steps, total, 0.0, step)
    }
}
