//! KITE: zero-shot cross-embodiment manipulation.
//!
//! One module per pipeline stage; stages depend downward only
//! (see `DESIGN.md` in the shared folder and the README).
//!
//! - [`embodiment`]: YAML bodies -> kinematic models, batched FK (stage 1).
//! - [`bench`]: benchmark harnesses behind `kite bench ...`.
//! - [`policy`]: the latent policy pi, an iDP3-style point-cloud diffusion policy (stage 6).
//! - [`sim`]: MuJoCo task scenes, bodies in the simulator, the runtime [`sim::Backend`],
//!   object-only point clouds, scripted source demonstrations to MCAP.
//! - [`runtime`]: the closed loop (intent source -> decoder -> backend), shared by
//!   MuJoCo and the physical Wuji hand; `kite run`.

pub mod bench;
pub mod contact;
pub mod embodiment;
pub mod eval;
pub mod geometry;
pub mod ik;
pub mod io;
pub mod latent;
pub mod npz;
pub mod onboard;
pub mod plugin;
pub mod policy;
pub mod registry;
pub mod runtime;
pub mod sim;
pub mod synth;
pub mod viz;
