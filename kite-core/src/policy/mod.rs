//! Stage 6: the latent policy pi (paper Sec. 3.4, appendix A.2.2 and B.1), an
//! iDP3-style point-cloud diffusion policy in burn.
//!
//! pi maps the object-only point cloud o_t (world frame, metres) and the
//! previous target a_{t-1} (the previous latent z_{t-1} in place of the base
//! policy's proprioception, Sec. 3.4) to a chunk of future targets a_t. The
//! targets are latents z_t = psi(c_t), or raw contact slots for the
//! w/o-Latent ablation (appendix B.2); the policy only sees a fixed-length
//! vector per frame.
//!
//! As iDP3 (YanjieZe/Improved-3D-Diffusion-Policy, `config/idp3.yaml`):
//! - observation encoder ([`model`]): a multi-stage PointNet over the cloud
//!   (per-point layers, global max-pool fed back at each stage, the stages'
//!   features concatenated and max-pooled), and an MLP over a_{t-1} (DP3's
//!   `state_mlp`); the features of the last `n_obs_steps` = 2 observations,
//!   concatenated, are the global condition;
//! - denoiser: Diffusion Policy's conditional 1-D temporal UNet with FiLM
//!   conditioning at down/mid/up, kernel 5, GroupNorm 8, Mish, a sinusoidal
//!   diffusion-step embedding;
//! - noise ([`ddim`]): diffusers' DDIM with squaredcos_cap_v2 betas,
//!   `prediction_type: sample`, `clip_sample`, 50 train / 10 inference steps;
//! - training ([`train`]): the native diffusion loss (MSE to the clean chunk)
//!   over windows of `horizon` = 16 targets, AdamW with a warm-up + cosine
//!   schedule, EMA weights (diffusers' `EMAModel`, power 0.75, max 0.9999,
//!   [`ema`]) used for inference, per-dimension min/max normalisation of
//!   targets and clouds to [-1, 1] (DP3's `LinearNormalizer`, mode `limits`);
//! - inference ([`infer`]): receding horizon: sample a chunk, execute
//!   `n_action_steps` = 15 of it, resample.
//!
//! Optional point-cloud noise augmentation (appendix C.4: 0.003 m Gaussian on
//! all points, 0.1 m on 1% of them as depth outliers) is a recipe switch, off
//! in the simulation recipes.

pub mod data;
pub mod ddim;
pub mod ema;
pub mod infer;
pub mod model;
pub mod recipe;
pub mod retarget;
pub mod synthetic;
pub mod train;

#[cfg(test)]
mod tests;

pub use infer::Policy;
pub use recipe::PolicyRecipe;
pub use train::{train, TrainReport};

use serde::{Deserialize, Serialize};

/// One demonstration: per frame t, the object-only cloud o_t (world frame,
/// metres, N points, N = 256 in the tasks) and the target vector a_t (the
/// latent z_t, or raw contact slots for the w/o-Latent ablation; fixed length
/// per dataset).
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyEpisode {
    pub clouds: Vec<Vec<[f32; 3]>>,
    pub targets: Vec<Vec<f32>>,
}

/// What a policy predicts and what it belongs to; stored in the checkpoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// `"latent"` (z_t) or `"contact-slots"` (the w/o-Latent ablation).
    pub target_kind: String,
    /// Length of every target vector a_t.
    pub target_dim: usize,
    /// Content id of the latent checkpoint the targets came from (opaque here).
    pub latent_checkpoint: String,
    /// The task the demonstrations are of.
    pub task: String,
}

/// The target kinds [`PolicyMeta::target_kind`] may name.
pub const TARGET_KINDS: [&str; 2] = ["latent", "contact-slots"];

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A recipe that cannot be read or is inconsistent (names the file and field).
    #[error("{0}")]
    Recipe(String),
    /// Training data that does not fit the recipe or the metadata.
    #[error("{0}")]
    Data(String),
    /// A bad argument to [`Policy::act`] (wrong length, non-finite values).
    #[error("{0}")]
    Input(String),
    /// A checkpoint that cannot be written, read, or is incompatible.
    #[error("{0}")]
    Checkpoint(String),
    /// Another process trains into the output directory now.
    #[error(transparent)]
    Locked(#[from] crate::io::LockError),
}

impl PolicyMeta {
    pub fn validate(&self) -> Result<(), PolicyError> {
        if !TARGET_KINDS.contains(&self.target_kind.as_str()) {
            return Err(PolicyError::Data(format!("PolicyMeta.target_kind is `{}`; expected one of {}", self.target_kind, TARGET_KINDS.join(", "))));
        }
        if self.target_dim == 0 {
            return Err(PolicyError::Data("PolicyMeta.target_dim must be at least 1".into()));
        }
        Ok(())
    }
}
