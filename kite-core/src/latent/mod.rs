//! Stage 4: the shared latent intent space (paper Sec. 3.2-3.3, appendix
//! A.1.2): the set encoder psi and the per-body decoders g^e in burn, joint
//! training over a body family from synthesized pairs, checkpoints, extension
//! to a new body, decoder evaluation, and the runtime's single-example decoder
//! without burn ([`kernel`]).

pub mod curves;
pub mod data;
pub mod eval;
pub mod kernel;
pub mod model;
pub mod recipe;
pub mod refine;
pub mod train;

#[derive(Debug, thiserror::Error)]
pub enum LatentError {
    #[error("{0}")]
    Recipe(String),
    #[error("{0}")]
    Checkpoint(String),
    #[error(transparent)]
    Embodiment(#[from] crate::embodiment::EmbodimentError),
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
    /// Another process trains into the output directory now.
    #[error(transparent)]
    Locked(#[from] crate::io::LockError),
    /// The output directory holds a training run and the start neither resumes nor replaces it.
    #[error("{}: holds a training run already (checkpoint at step {step}); pass --resume to continue it or --force to replace it, or choose another output directory", dir.display())]
    Exists { dir: std::path::PathBuf, step: u64 },
}
