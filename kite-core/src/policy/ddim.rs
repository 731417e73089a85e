//! The noise schedule and the DDIM sampler, as diffusers' `DDIMScheduler`
//! with the settings of DP3/iDP3 (`set_alpha_to_one: True`, `steps_offset: 0`,
//! `timestep_spacing: leading`, eta = 0).

use burn::tensor::Tensor;

use super::recipe::{BetaSchedule, DiffusionConfig, PredictionType};

/// diffusers' cap on the betas of `squaredcos_cap_v2` (`betas_for_alpha_bar(max_beta=0.999)`).
pub const MAX_BETA: f64 = 0.999;
/// Offset s of the cosine schedule (Nichol & Dhariwal 2021, Eq. 17; diffusers' `alpha_bar_fn`).
pub const COSINE_S: f64 = 0.008;
/// `clip_sample_range` of diffusers: the predicted x_0 is clamped to +-this.
pub const CLIP_SAMPLE_RANGE: f64 = 1.0;

/// alpha_bar(t) of the cosine schedule, t in [0, 1].
fn alpha_bar(t: f64) -> f64 {
    ((t + COSINE_S) / (1.0 + COSINE_S) * std::f64::consts::FRAC_PI_2).cos().powi(2)
}

/// beta_i = min(1 - alpha_bar((i+1)/T) / alpha_bar(i/T), MAX_BETA) for i < T.
pub fn squaredcos_cap_v2_betas(num_train_timesteps: usize) -> Vec<f64> {
    let n = num_train_timesteps as f64;
    (0..num_train_timesteps).map(|i| (1.0 - alpha_bar((i + 1) as f64 / n) / alpha_bar(i as f64 / n)).min(MAX_BETA)).collect()
}

#[derive(Debug, Clone)]
pub struct Ddim {
    /// alpha_bar_t = prod_{s <= t} (1 - beta_s), t < num_train_timesteps.
    pub alphas_cumprod: Vec<f64>,
    /// alpha_bar used after the last step (`set_alpha_to_one`: 1, so the final sample is the predicted x_0).
    pub final_alpha_cumprod: f64,
    /// Inference timesteps, descending (diffusers' "leading" spacing).
    pub timesteps: Vec<usize>,
    step_ratio: usize,
    prediction: PredictionType,
    clip: bool,
}

impl Ddim {
    pub fn new(c: &DiffusionConfig) -> Ddim {
        let betas = match c.beta_schedule {
            BetaSchedule::SquaredcosCapV2 => squaredcos_cap_v2_betas(c.num_train_timesteps),
        };
        let mut acc = 1.0;
        let alphas_cumprod = betas
            .iter()
            .map(|b| {
                acc *= 1.0 - b;
                acc
            })
            .collect();
        let step_ratio = c.num_train_timesteps / c.num_inference_steps;
        let timesteps = (0..c.num_inference_steps).rev().map(|i| i * step_ratio).collect();
        Ddim { alphas_cumprod, final_alpha_cumprod: 1.0, timesteps, step_ratio, prediction: c.prediction_type, clip: c.clip_sample }
    }

    pub fn num_train_timesteps(&self) -> usize {
        self.alphas_cumprod.len()
    }

    /// The forward process: sqrt(alpha_bar_t) x_0 + sqrt(1 - alpha_bar_t) noise.
    pub fn add_noise(&self, x0: &[f32], noise: &[f32], t: usize, out: &mut Vec<f32>) {
        let a = self.alphas_cumprod[t];
        let (sa, sn) = (a.sqrt() as f32, (1.0 - a).sqrt() as f32);
        out.extend(x0.iter().zip(noise).map(|(x, n)| sa * x + sn * n));
    }

    /// The regression target of the network for (x_0, noise): x_0 or the noise.
    pub fn training_target<'a>(&self, x0: &'a [f32], noise: &'a [f32]) -> &'a [f32] {
        match self.prediction {
            PredictionType::Sample => x0,
            PredictionType::Epsilon => noise,
        }
    }

    /// One deterministic DDIM step (eta = 0) from `sample` at timestep `t` given the
    /// network's output there; returns the sample at the previous inference timestep.
    pub fn step<const D: usize>(&self, model_output: Tensor<D>, t: usize, sample: Tensor<D>) -> Tensor<D> {
        let a_t = self.alphas_cumprod[t];
        let a_prev = if t >= self.step_ratio { self.alphas_cumprod[t - self.step_ratio] } else { self.final_alpha_cumprod };
        let b_t = 1.0 - a_t;
        // As diffusers: the noise estimate comes from the unclipped x_0 estimate.
        let (x0, eps) = match self.prediction {
            PredictionType::Sample => {
                let eps = (sample - model_output.clone().mul_scalar(a_t.sqrt())).div_scalar(b_t.sqrt());
                (model_output, eps)
            }
            PredictionType::Epsilon => {
                let x0 = (sample - model_output.clone().mul_scalar(b_t.sqrt())).div_scalar(a_t.sqrt());
                (x0, model_output)
            }
        };
        let x0 = if self.clip { x0.clamp(-CLIP_SAMPLE_RANGE, CLIP_SAMPLE_RANGE) } else { x0 };
        x0.mul_scalar(a_prev.sqrt()) + eps.mul_scalar((1.0 - a_prev).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn config(prediction_type: PredictionType) -> DiffusionConfig {
        DiffusionConfig { num_train_timesteps: 50, num_inference_steps: 10, beta_schedule: BetaSchedule::SquaredcosCapV2, prediction_type, clip_sample: true }
    }

    #[test]
    fn squaredcos_schedule_matches_reference_values() {
        let d = Ddim::new(&config(PredictionType::Sample));
        // Reference values computed independently (Python `math`, diffusers' formula) for T = 50.
        let betas = squaredcos_cap_v2_betas(50);
        assert!((betas[0] - 0.0017475135).abs() < 1e-8, "beta_0 = {}", betas[0]);
        assert!((betas[25] - 0.0630497774).abs() < 1e-8, "beta_25 = {}", betas[25]);
        assert_eq!(betas[49], MAX_BETA, "the last beta is capped");
        assert!((d.alphas_cumprod[0] - (1.0 - betas[0])).abs() < 1e-15);
        assert!((d.alphas_cumprod[24] - 0.4938435904).abs() < 1e-8, "alpha_bar_24 = {}", d.alphas_cumprod[24]);
        assert!(d.alphas_cumprod.windows(2).all(|w| w[1] < w[0]), "alpha_bar decreases");
        assert_eq!(d.timesteps, vec![45, 40, 35, 30, 25, 20, 15, 10, 5, 0]);
    }

    #[test]
    fn oracle_x0_model_recovers_x0() {
        let dev = Device::flex();
        for pred in [PredictionType::Sample, PredictionType::Epsilon] {
            let d = Ddim::new(&config(pred));
            let x0v: Vec<f32> = (0..24).map(|i| ((i as f32) * 0.37).sin() * 0.9).collect();
            let x0 = Tensor::<3>::from_data(TensorData::new(x0v.clone(), [2, 3, 4]), &dev);
            let noise: Vec<f32> = (0..24).map(|i| ((i as f32) * 1.71).cos() * 1.3).collect();
            let mut x = Tensor::<3>::from_data(TensorData::new(noise, [2, 3, 4]), &dev);
            for &t in &d.timesteps {
                let out = match pred {
                    PredictionType::Sample => x0.clone(),
                    PredictionType::Epsilon => {
                        // The exact noise of x_t given x_0.
                        let a = d.alphas_cumprod[t];
                        (x.clone() - x0.clone().mul_scalar(a.sqrt())).div_scalar((1.0 - a).sqrt())
                    }
                };
                x = d.step(out, t, x);
            }
            let got = x.into_data().try_to_vec::<f32>().unwrap();
            for (g, w) in got.iter().zip(&x0v) {
                assert!((g - w).abs() < 1e-4, "{pred:?}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn add_noise_follows_the_forward_process() {
        let d = Ddim::new(&config(PredictionType::Sample));
        let mut out = Vec::new();
        d.add_noise(&[1.0, -0.5], &[0.25, 2.0], 24, &mut out);
        let a = 0.4938435904f64;
        assert!((out[0] as f64 - (a.sqrt() + (1.0 - a).sqrt() * 0.25)).abs() < 1e-5);
        assert!((out[1] as f64 - (-0.5 * a.sqrt() + (1.0 - a).sqrt() * 2.0)).abs() < 1e-5);
    }
}
