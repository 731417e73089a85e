//! Training data of pi: validation of the episodes, normalisation, the
//! training windows (Diffusion Policy's `SequenceSampler`) and batches.
//!
//! A window of `horizon` frames starting at frame s (s may be negative, down
//! to -(n_obs_steps - 1), and run up to n_action_steps - 1 frames past the end;
//! frames outside the episode repeat its first or last frame, as Diffusion
//! Policy's padding) gives: the observations of its first `n_obs_steps` frames
//! f, each the cloud o_f and the previous target a_{f-1} (a_{-1} := a_0, the
//! value `Policy::act` gets at t = 0), and the targets a_f of all its frames.
//!
//! Every random draw of a step (the batch's windows, point subsets,
//! augmentation, diffusion noise and timesteps) comes from a generator seeded
//! by (recipe seed, step), so a batch is a pure function of the step.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::{Deserialize, Serialize};

use super::ddim::Ddim;
use super::model::sinusoidal_embedding;
use super::recipe::{AugmentConfig, PolicyRecipe};
use super::{PolicyEpisode, PolicyError};

/// Dimensions whose range is below this are mapped to 0 instead of scaled
/// (Diffusion Policy's `LinearNormalizer` `range_eps`).
pub const RANGE_EPS: f32 = 1e-4;

/// Per-dimension affine map of [min, max] onto [-1, 1] (mode `limits` of
/// Diffusion Policy's `LinearNormalizer`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    pub min: Vec<f32>,
    pub max: Vec<f32>,
}

impl Normaliser {
    pub fn fit<'a>(dim: usize, rows: impl Iterator<Item = &'a [f32]>) -> Normaliser {
        let mut min = vec![f32::INFINITY; dim];
        let mut max = vec![f32::NEG_INFINITY; dim];
        for r in rows {
            for (k, &v) in r.iter().enumerate() {
                min[k] = min[k].min(v);
                max[k] = max[k].max(v);
            }
        }
        Normaliser { min, max }
    }

    pub fn dim(&self) -> usize {
        self.min.len()
    }

    /// (scale, offset) of dimension k: y = scale x + offset.
    fn affine(&self, k: usize) -> (f32, f32) {
        let range = self.max[k] - self.min[k];
        if range < RANGE_EPS {
            (1.0, -self.min[k])
        } else {
            let s = 2.0 / range;
            (s, -1.0 - s * self.min[k])
        }
    }

    /// Appends the normalised `x` (length a multiple of `dim`, dimension k at index i % dim).
    pub fn normalise_into(&self, x: &[f32], out: &mut Vec<f32>) {
        let d = self.dim();
        out.extend(x.iter().enumerate().map(|(i, &v)| {
            let (s, o) = self.affine(i % d);
            s * v + o
        }));
    }

    pub fn denormalise(&self, y: &[f32]) -> Vec<f32> {
        let d = self.dim();
        y.iter()
            .enumerate()
            .map(|(i, &v)| {
                let (s, o) = self.affine(i % d);
                (v - o) / s
            })
            .collect()
    }

    pub fn is_finite(&self) -> bool {
        self.min.iter().chain(&self.max).all(|v| v.is_finite())
    }
}

/// The normalisers a policy stores: targets (per dimension) and cloud coordinates (per axis, metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalisers {
    pub target: Normaliser,
    pub cloud: Normaliser,
}

/// Checks a cloud: at least `num_points` points, all finite. `what` names it in the error.
pub fn check_cloud(cloud: &[[f32; 3]], num_points: usize, what: &dyn Fn() -> String) -> Result<(), PolicyError> {
    if cloud.len() < num_points {
        return Err(PolicyError::Input(format!(
            "{}: the cloud has {} points; the policy takes {num_points} (larger clouds are downsampled, smaller ones are not padded)",
            what(),
            cloud.len()
        )));
    }
    if let Some(i) = cloud.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(PolicyError::Input(format!("{}: point {i} of the cloud is not finite ({:?})", what(), cloud[i])));
    }
    Ok(())
}

/// Checks a target vector: `dim` finite values.
pub fn check_target(v: &[f32], dim: usize, what: &dyn Fn() -> String) -> Result<(), PolicyError> {
    if v.len() != dim {
        return Err(PolicyError::Input(format!("{}: {} values; the policy's target_dim is {dim}", what(), v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(PolicyError::Input(format!("{}: value {i} is not finite ({})", what(), v[i])));
    }
    Ok(())
}

/// Appends the cloud as the encoder's input: `num_points` points (a uniform
/// random subset without replacement if it has more, as iDP3's
/// `point_downsample`), noise-augmented in metres, normalised. `[num_points, 3]`.
pub fn prepare_cloud(cloud: &[[f32; 3]], num_points: usize, norm: &Normaliser, augment: Option<&AugmentConfig>, rng: &mut ChaCha8Rng, out: &mut Vec<f32>) {
    let mut pts: Vec<[f32; 3]> = if cloud.len() > num_points {
        rand::seq::index::sample(rng, cloud.len(), num_points).into_iter().map(|i| cloud[i]).collect()
    } else {
        cloud[..num_points].to_vec()
    };
    if let Some(a) = augment.filter(|a| !a.is_off()) {
        let jitter = Normal::new(0.0, a.point_noise_std_m).expect("validated non-negative std");
        let outlier = Normal::new(0.0, a.outlier_std_m).expect("validated non-negative std");
        for p in &mut pts {
            let is_outlier = a.outlier_fraction > 0.0 && rng.random_bool(a.outlier_fraction);
            for v in p.iter_mut() {
                let mut d = jitter.sample(rng);
                if is_outlier {
                    d += outlier.sample(rng);
                }
                *v += d as f32;
            }
        }
    }
    let flat: Vec<f32> = pts.iter().flatten().copied().collect();
    norm.normalise_into(&flat, out);
}

/// The episodes, checked, with their training windows.
pub struct Dataset<'a> {
    pub episodes: &'a [PolicyEpisode],
    /// (episode, first frame) of every window.
    pub windows: Vec<(usize, i64)>,
    pub norm: Normalisers,
    pub target_dim: usize,
}

/// One training batch, row-major, ready to upload.
pub struct Batch {
    pub n: usize,
    /// `[n * n_obs, num_points, 3]`, observation-major within an example.
    pub clouds: Vec<f32>,
    /// `[n * n_obs, D]` normalised a_{f-1}.
    pub prev: Vec<f32>,
    /// `[n, horizon, D]` the noised chunk.
    pub noisy: Vec<f32>,
    /// `[n, horizon, D]` what the network regresses (x_0 or the noise).
    pub target: Vec<f32>,
    /// `[n, step_embed_dim]` sinusoidal features of the diffusion timesteps.
    pub step_features: Vec<f32>,
}

/// The generator of step `step` (stream 2 step) or of epoch `epoch`'s order (stream 2 epoch + 1).
pub fn step_rng(seed: u64, step: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(2 * step);
    r
}

fn epoch_rng(seed: u64, epoch: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(2 * epoch + 1);
    r
}

impl<'a> Dataset<'a> {
    /// Checks the episodes against the recipe and `target_dim`; fits the normalisers.
    pub fn new(episodes: &'a [PolicyEpisode], recipe: &PolicyRecipe, target_dim: usize) -> Result<Dataset<'a>, PolicyError> {
        if episodes.is_empty() {
            return Err(PolicyError::Data("no episodes to train on".into()));
        }
        let data_err = |e: PolicyError| match e {
            PolicyError::Input(m) => PolicyError::Data(m),
            other => other,
        };
        let mut windows = Vec::new();
        let pad_before = recipe.n_obs_steps as i64 - 1;
        let pad_after = recipe.n_action_steps as i64 - 1;
        for (i, ep) in episodes.iter().enumerate() {
            if ep.clouds.is_empty() || ep.clouds.len() != ep.targets.len() {
                return Err(PolicyError::Data(format!(
                    "episode {i}: {} clouds and {} targets; expected the same number, at least 1",
                    ep.clouds.len(),
                    ep.targets.len()
                )));
            }
            for (t, (c, a)) in ep.clouds.iter().zip(&ep.targets).enumerate() {
                check_cloud(c, recipe.num_points, &|| format!("episode {i}, frame {t}")).map_err(data_err)?;
                check_target(a, target_dim, &|| format!("episode {i}, frame {t}: target")).map_err(data_err)?;
            }
            let len = ep.clouds.len() as i64;
            let last = (len - recipe.horizon as i64 + pad_after).max(-pad_before);
            windows.extend((-pad_before..=last).map(|s| (i, s)));
        }
        let target = Normaliser::fit(target_dim, episodes.iter().flat_map(|e| e.targets.iter().map(|v| v.as_slice())));
        let cloud = Normaliser::fit(3, episodes.iter().flat_map(|e| e.clouds.iter().flat_map(|c| c.iter().map(|p| p.as_slice()))));
        Ok(Dataset { episodes, windows, norm: Normalisers { target, cloud }, target_dim })
    }

    /// The windows of step `step`: epoch-wise shuffled order (a fresh permutation per epoch), the last batch of an epoch shorter.
    pub fn batch_windows(&self, seed: u64, step: u64, batch_size: usize) -> Vec<usize> {
        let per_epoch = self.windows.len().div_ceil(batch_size).max(1) as u64;
        let (epoch, k) = (step / per_epoch, (step % per_epoch) as usize);
        let mut order: Vec<usize> = (0..self.windows.len()).collect();
        order.shuffle(&mut epoch_rng(seed, epoch));
        order[k * batch_size..((k + 1) * batch_size).min(order.len())].to_vec()
    }

    /// Builds the batch of step `step`.
    pub fn batch(&self, recipe: &PolicyRecipe, ddim: &Ddim, step_embed_dim: usize, step: u64) -> Batch {
        let ids = self.batch_windows(recipe.seed, step, recipe.train.batch_size);
        let mut rng = step_rng(recipe.seed, step);
        let (n, d, h, no) = (ids.len(), self.target_dim, recipe.horizon, recipe.n_obs_steps);
        let mut b = Batch {
            n,
            clouds: Vec::with_capacity(n * no * recipe.num_points * 3),
            prev: Vec::with_capacity(n * no * d),
            noisy: Vec::with_capacity(n * h * d),
            target: Vec::with_capacity(n * h * d),
            step_features: Vec::new(),
        };
        let mut timesteps = Vec::with_capacity(n);
        let mut x0 = Vec::with_capacity(h * d);
        for &w in &ids {
            let (e, s) = self.windows[w];
            let ep = &self.episodes[e];
            let frame = |k: usize| (s + k as i64).clamp(0, ep.clouds.len() as i64 - 1) as usize;
            for k in 0..no {
                let f = frame(k);
                prepare_cloud(&ep.clouds[f], recipe.num_points, &self.norm.cloud, Some(&recipe.augment), &mut rng, &mut b.clouds);
                self.norm.target.normalise_into(&ep.targets[f.max(1) - 1], &mut b.prev);
            }
            x0.clear();
            for k in 0..h {
                self.norm.target.normalise_into(&ep.targets[frame(k)], &mut x0);
            }
            let noise: Vec<f32> = (0..h * d).map(|_| StandardNormal.sample(&mut rng)).collect();
            let t = rng.random_range(0..ddim.num_train_timesteps());
            timesteps.push(t);
            ddim.add_noise(&x0, &noise, t, &mut b.noisy);
            b.target.extend_from_slice(ddim.training_target(&x0, &noise));
        }
        b.step_features = sinusoidal_embedding(&timesteps, step_embed_dim);
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> Normaliser {
        // [-1, 1] per axis: normalisation is the identity.
        Normaliser { min: vec![-1.0; 3], max: vec![1.0; 3] }
    }

    #[test]
    fn downsampling_picks_distinct_points_of_the_cloud() {
        let cloud: Vec<[f32; 3]> = (0..100).map(|i| [i as f32 / 100.0, 0.0, 0.0]).collect();
        let mut out = Vec::new();
        prepare_cloud(&cloud, 40, &identity(), None, &mut step_rng(0, 0), &mut out);
        assert_eq!(out.len(), 40 * 3);
        let mut xs: Vec<i64> = out.chunks(3).map(|p| (p[0] * 100.0).round() as i64).collect();
        xs.sort();
        xs.dedup();
        assert_eq!(xs.len(), 40, "no point twice");
        assert!(xs.iter().all(|&x| (0..100).contains(&x)));
        let mut again = Vec::new();
        prepare_cloud(&cloud, 40, &identity(), None, &mut step_rng(0, 0), &mut again);
        assert_eq!(out, again, "seeded");
    }

    #[test]
    fn augmentation_adds_noise_of_the_configured_size() {
        let cloud = vec![[0.0f32; 3]; 4000];
        let a = AugmentConfig { point_noise_std_m: 0.003, outlier_fraction: 0.01, outlier_std_m: 0.1 };
        let mut out = Vec::new();
        prepare_cloud(&cloud, 4000, &identity(), Some(&a), &mut step_rng(1, 0), &mut out);
        let d: Vec<f32> = out.chunks(3).map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).collect();
        let outliers = d.iter().filter(|&&r| r > 0.03).count();
        // 1% outliers of 0.1 m (expected 40; their radius exceeds 3 cm with high probability).
        assert!((15..80).contains(&outliers), "{outliers} outliers");
        let inliers: Vec<f32> = d.iter().copied().filter(|&r| r <= 0.03).collect();
        let rms = (inliers.iter().map(|r| r * r).sum::<f32>() / inliers.len() as f32 / 3.0).sqrt();
        assert!((rms - 0.003).abs() < 0.0003, "per-axis rms {rms}");
        let mut clean = Vec::new();
        prepare_cloud(&cloud, 4000, &identity(), Some(&AugmentConfig::default()), &mut step_rng(1, 0), &mut clean);
        assert!(clean.iter().all(|&v| v == 0.0), "off by default");
    }

    #[test]
    fn normaliser_maps_limits_to_unit_range_and_back() {
        let rows = [vec![0.0f32, 5.0, 2.0], vec![10.0, 5.0, -2.0]];
        let n = Normaliser::fit(3, rows.iter().map(|r| r.as_slice()));
        let mut y = Vec::new();
        n.normalise_into(&[0.0, 5.0, 2.0, 10.0, 5.0, -2.0], &mut y);
        assert_eq!(y, vec![-1.0, 0.0, 1.0, 1.0, 0.0, -1.0], "constant dimensions map to 0");
        let back = n.denormalise(&y);
        for (a, b) in back.iter().zip([0.0, 5.0, 2.0, 10.0, 5.0, -2.0]) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}
