//! The runtime's view of "a body it drives": read the configuration q_t and an
//! observation, command q_{t+1}, advance one control period. [`MujocoBackend`]
//! implements it on a task scene; the physical Wuji hand will implement it
//! over USB (there `step` waits for the control period instead of simulating).

use crate::embodiment::ConfigLayout;

use super::env::ObjectState;
use super::error::Result;

/// One observation: the object-only point cloud (paper appendix B.1).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Time since reset (seconds).
    pub time_s: f64,
    /// Object points in the world frame (metres), exactly the task's point count
    /// (farthest-point sampled; repeated when fewer are visible).
    pub points: Vec<[f64; 3]>,
}

/// A body the runtime drives (simulated or physical).
///
/// Configurations use the body's [`ConfigLayout`]: with a floating base, base
/// translation (3, world frame, metres), base rotation in the 6D representation
/// (6), then one value per independent joint (radians or metres).
pub trait Backend {
    /// The layout of every q this backend reads or accepts.
    fn layout(&self) -> &ConfigLayout;
    /// Duration of one [`Backend::step`] (seconds).
    fn control_period_s(&self) -> f64;
    /// Starts a new episode: objects randomized from `seed` (simulation), the
    /// body at its initial configuration.
    fn reset(&mut self, seed: u64) -> Result<()>;
    /// The measured configuration q_t.
    fn q(&self) -> Vec<f64>;
    /// Sets the target q_{t+1} (length `layout().dim()`, finite; joint values are
    /// clamped into their limits, the 6D rotation is orthonormalized).
    fn command(&mut self, q_target: &[f64]) -> Result<()>;
    /// Advances one control period (simulates, or waits on hardware).
    fn step(&mut self) -> Result<()>;
    /// The current observation.
    fn observe(&mut self) -> Result<Observation>;
    /// The task object's state where the backend knows it (simulation: for the
    /// success detectors and recordings); `None` on hardware.
    fn object_state(&self) -> Option<ObjectState> {
        None
    }
}
