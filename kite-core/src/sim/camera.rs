//! Object-only point clouds (paper appendix B.1): two fixed external depth
//! cameras, one ray per pixel cast with `mj_multiRay` against every geom (so
//! the body and the table occlude the object, as a real depth camera would);
//! hits on the object's geoms (the object body and its descendants: the
//! simulator's segmentation) are kept, then farthest-point sampled to the task's
//! point count (256), repeated cyclically when fewer are visible. The appendix
//! C.4 noise (3 mm Gaussian on every point, 0.1 m Gaussian on 1% of the points)
//! is an option.
//!
//! Camera frame (MuJoCo): x right, y up, the camera looks along -z; `fovy` is the
//! vertical field of view in degrees; pixel (u, v) has v = 0 at the top.

use mujoco_rs::prelude::*;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::error::{Result, SimError};
use super::task::Task;

/// Appendix C.4: standard deviation of the sensor noise on every point (metres).
pub const SENSOR_NOISE_STD_M: f64 = 0.003;
/// Appendix C.4: standard deviation of the depth-outlier noise (metres) ...
pub const OUTLIER_NOISE_STD_M: f64 = 0.1;
/// ... added to this fraction of the points.
pub const OUTLIER_FRACTION: f64 = 0.01;

/// The appendix C.4 point-cloud augmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSpec {
    pub sensor_std_m: f64,
    pub outlier_std_m: f64,
    pub outlier_fraction: f64,
}

impl Default for NoiseSpec {
    /// The paper's values (appendix C.4).
    fn default() -> Self {
        Self { sensor_std_m: SENSOR_NOISE_STD_M, outlier_std_m: OUTLIER_NOISE_STD_M, outlier_fraction: OUTLIER_FRACTION }
    }
}

/// The task's depth cameras.
#[derive(Debug, Clone)]
pub struct CameraRig {
    pub names: Vec<String>,
    pub width: usize,
    pub height: usize,
    pub points: usize,
    pub max_range_m: f64,
}

impl CameraRig {
    pub fn from_task(task: &Task) -> Self {
        let c = &task.spec.cameras;
        Self { names: c.names.clone(), width: c.resolution[0], height: c.resolution[1], points: c.points, max_range_m: c.max_range_m }
    }

    /// Every camera must exist in the compiled scene.
    pub fn check(&self, model: &MjModel, task: &Task) -> Result<()> {
        for n in &self.names {
            if model.name_to_id(MjtObjBase::mjOBJ_CAMERA, n).is_none() {
                return Err(SimError::in_file(&task.path, format!("field `cameras.names`: the scene {} has no camera named `{n}`", task.scene_path.display())));
            }
        }
        Ok(())
    }

    /// Ray directions of one camera in its own frame (not normalized: z = -1).
    fn directions_camera_frame(&self, fovy_deg: f64) -> Vec<[f64; 3]> {
        let t = (fovy_deg.to_radians() * 0.5).tan();
        let aspect = self.width as f64 / self.height as f64;
        let mut dirs = Vec::with_capacity(self.width * self.height);
        for v in 0..self.height {
            for u in 0..self.width {
                let x = (2.0 * (u as f64 + 0.5) / self.width as f64 - 1.0) * t * aspect;
                let y = (1.0 - 2.0 * (v as f64 + 0.5) / self.height as f64) * t;
                dirs.push([x, y, -1.0]);
            }
        }
        dirs
    }

    /// World-frame object hits (metres) of all cameras, in camera then pixel
    /// order, and the number of hits per camera. `object_bodies[b]` marks the object's bodies.
    pub fn object_points(&self, data: &mut MjData<std::sync::Arc<MjModel>>, object_bodies: &[bool]) -> (Vec<[f64; 3]>, Vec<usize>) {
        let mut out = Vec::new();
        let mut per_cam = Vec::with_capacity(self.names.len());
        for name in &self.names {
            let (pos, xmat, fovy, geom_body) = {
                let m = data.model();
                let c = m.name_to_id(MjtObjBase::mjOBJ_CAMERA, name).expect("checked at build");
                let geom_body: Vec<usize> = m.geom_bodyid().iter().map(|b| *b as usize).collect();
                (data.cam_xpos()[c], data.cam_xmat()[c], m.cam_fovy()[c], geom_body)
            };
            let local = self.directions_camera_frame(fovy);
            // cam_xmat is row-major: world = R * local
            let world: Vec<[f64; 3]> = local
                .iter()
                .map(|d| {
                    [
                        xmat[0] * d[0] + xmat[1] * d[1] + xmat[2] * d[2],
                        xmat[3] * d[0] + xmat[4] * d[1] + xmat[5] * d[2],
                        xmat[6] * d[0] + xmat[7] * d[1] + xmat[8] * d[2],
                    ]
                })
                .collect();
            let (geoms, dist) = data.multi_ray(&pos, &world, None, true, None, self.max_range_m, None);
            let before = out.len();
            for ((g, d), dir) in geoms.iter().zip(&dist).zip(&world) {
                if let Some(g) = g {
                    if *d >= 0.0 && object_bodies[geom_body[*g]] {
                        out.push([pos[0] + d * dir[0], pos[1] + d * dir[1], pos[2] + d * dir[2]]);
                    }
                }
            }
            per_cam.push(out.len() - before);
        }
        (out, per_cam)
    }
}

/// Farthest-point sampling of `n` points, starting from the first point
/// (deterministic). With fewer than `n` input points, all of them are repeated
/// cyclically up to `n`. `points` must not be empty.
pub fn farthest_point_sample(points: &[[f64; 3]], n: usize) -> Vec<[f64; 3]> {
    assert!(!points.is_empty(), "farthest_point_sample needs at least one point");
    if points.len() <= n {
        return (0..n).map(|i| points[i % points.len()]).collect();
    }
    let d2 = |a: &[f64; 3], b: &[f64; 3]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
    let mut chosen = Vec::with_capacity(n);
    let mut best = vec![f64::INFINITY; points.len()];
    let mut cur = 0usize;
    for _ in 0..n {
        chosen.push(points[cur]);
        let c = points[cur];
        let mut far = 0usize;
        let mut far_d = -1.0;
        for (i, p) in points.iter().enumerate() {
            let d = d2(p, &c);
            if d < best[i] {
                best[i] = d;
            }
            if best[i] > far_d {
                far_d = best[i];
                far = i;
            }
        }
        cur = far;
    }
    chosen
}

/// Adds the appendix C.4 noise in place: Gaussian `sensor_std_m` on every
/// point, and Gaussian `outlier_std_m` on `round(outlier_fraction * n)` points drawn without replacement.
pub fn add_noise<R: Rng + ?Sized>(points: &mut [[f64; 3]], spec: &NoiseSpec, rng: &mut R) {
    let sensor = Normal::new(0.0, spec.sensor_std_m.max(0.0)).expect("finite std");
    let outlier = Normal::new(0.0, spec.outlier_std_m.max(0.0)).expect("finite std");
    for p in points.iter_mut() {
        for c in p.iter_mut() {
            *c += sensor.sample(rng);
        }
    }
    let k = (spec.outlier_fraction * points.len() as f64).round() as usize;
    let idx = rand::seq::index::sample(rng, points.len(), k.min(points.len()));
    for i in idx.iter() {
        for c in points[i].iter_mut() {
            *c += outlier.sample(rng);
        }
    }
}
