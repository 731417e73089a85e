//! Stage: simulation. MuJoCo 3.17.0 through mujoco-rs 7 (the C library comes
//! from `scripts/mujoco-lib.sh`; see `kite-core/build.rs`).
//!
//! - [`task`]: the task files `tasks/<name>.yaml` (scene, object randomization,
//!   cameras, initial configurations, success thresholds of appendix B.1).
//! - [`mjcf`]: a body's MJCF generated from its embodiment YAML (links, geoms,
//!   actuators, mimic equalities, the mocap-welded floating base).
//! - [`backend`]: the [`Backend`] trait the runtime drives; [`env::MujocoBackend`]
//!   implements it.
//! - [`camera`]: object-only point clouds from two depth cameras, FPS to 256, noise.
//! - [`success`]: the success detectors.
//! - [`scripted`], [`demos`]: scripted source policies and MCAP demonstrations;
//!   [`kinematic`]: the MANO human source, rolled out without physics.
//! - [`picture`]: a PNG of a scene (point clouds and body) without a GL context.
//!
//! Frames and units: world frame z up with the table top at z = 0; metres,
//! radians, seconds; quaternions are MuJoCo's (w, x, y, z).

pub mod backend;
pub mod camera;
pub mod demos;
pub mod env;
pub mod error;
pub mod kinematic;
pub mod mjcf;
pub mod picture;
pub mod scripted;
pub mod success;
pub mod task;

pub use backend::{Backend, Observation};
pub use env::{MujocoBackend, ObjectState};
pub use error::{Result, SimError};
/// The MuJoCo bindings, for tools and tests that inspect the simulation state.
pub use mujoco_rs;
pub use task::Task;
