//! A synthetic, learnable imitation task for tests and benchmarks: the object
//! is a ball of radius `OBJECT_RADIUS_M` placed uniformly in a 10 x 10 cm
//! tabletop region (as the paper's tasks, appendix B.1); each frame's cloud is
//! a fresh sample of its surface (world frame, metres); the target is the
//! ball's centre (3 values), the episode's phase t / (T - 1) (1 value), and
//! further values mixing both (sin/cos of the phase at increasing frequency,
//! scaled centre coordinates), so it depends on the cloud and on time.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::PolicyEpisode;

/// Radius of the synthetic object, metres.
pub const OBJECT_RADIUS_M: f32 = 0.025;
/// Half-size of the square region the object is placed in, metres (paper: 10 x 10 cm).
pub const REGION_HALF_M: f32 = 0.05;

/// The target of frame `t` of `frames` for an object at `centre`, `dim` values.
pub fn synthetic_target(centre: [f32; 3], t: usize, frames: usize, dim: usize) -> Vec<f32> {
    let phase = t as f32 / (frames.max(2) - 1) as f32;
    (0..dim)
        .map(|k| match k {
            0..=2 => centre[k],
            3 => phase,
            _ if k % 2 == 0 => (std::f32::consts::PI * phase * (k / 2) as f32).sin(),
            _ => centre[k % 3] * (1 + k / 6) as f32 / REGION_HALF_M,
        })
        .collect()
}

/// `episodes` episodes of `frames` frames, clouds of `points` points, targets of `dim` values.
pub fn synthetic_episodes(episodes: usize, frames: usize, points: usize, dim: usize, seed: u64) -> Vec<PolicyEpisode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..episodes)
        .map(|_| {
            let centre = [rng.random_range(-REGION_HALF_M..REGION_HALF_M), rng.random_range(-REGION_HALF_M..REGION_HALF_M), OBJECT_RADIUS_M];
            let clouds = (0..frames)
                .map(|_| {
                    (0..points)
                        .map(|_| {
                            // Uniform on the sphere: a normalised Gaussian-free draw (z uniform, azimuth uniform).
                            let z: f32 = rng.random_range(-1.0..1.0);
                            let a: f32 = rng.random_range(0.0..std::f32::consts::TAU);
                            let r = (1.0 - z * z).sqrt();
                            [centre[0] + OBJECT_RADIUS_M * r * a.cos(), centre[1] + OBJECT_RADIUS_M * r * a.sin(), centre[2] + OBJECT_RADIUS_M * z]
                        })
                        .collect()
                })
                .collect();
            let targets = (0..frames).map(|t| synthetic_target(centre, t, frames, dim)).collect();
            PolicyEpisode { clouds, targets }
        })
        .collect()
}
