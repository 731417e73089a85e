//! Exponential moving average of the weights, as Diffusion Policy's
//! `EMAModel` (diffusers' rule), used by iDP3 with `power: 0.75`,
//! `max_value: 0.9999`: at optimisation step s (0-based, counted before the
//! update), with k = max(0, s - update_after_step - 1),
//! decay = 0 if k = 0, else clamp(1 - (1 + k / inv_gamma)^-power, min_value, max_value),
//! and every weight becomes decay * ema + (1 - decay) * weight.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;

use super::recipe::EmaConfig;

/// Diffusion Policy's `EMAModel` defaults that iDP3 does not override.
pub const UPDATE_AFTER_STEP: u64 = 0;
pub const INV_GAMMA: f64 = 1.0;
pub const MIN_VALUE: f64 = 0.0;

/// The decay applied at optimisation step `optimization_step` (see the module docs).
pub fn ema_decay(cfg: &EmaConfig, optimization_step: u64) -> f64 {
    let k = optimization_step.saturating_sub(UPDATE_AFTER_STEP + 1);
    if k == 0 {
        return 0.0;
    }
    let value = 1.0 - (1.0 + k as f64 / INV_GAMMA).powf(-cfg.power);
    value.clamp(MIN_VALUE, cfg.max_value)
}

/// The averaged copy of a module (on the plain, non-autodiff device).
#[derive(Debug, Clone)]
pub struct Ema<M: Module> {
    pub model: M,
    /// Updates applied so far (diffusers' `optimization_step`).
    pub optimization_step: u64,
    cfg: EmaConfig,
}

struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

struct Blend {
    sources: std::vec::IntoIter<Tensor<1>>,
    decay: f64,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let src = self.sources.next().expect("the EMA copy has the trained module's structure");
        let decay = self.decay;
        param.map(|ema| {
            let src = src.reshape(ema.dims());
            if decay == 0.0 {
                src
            } else {
                ema.mul_scalar(decay) + src.mul_scalar(1.0 - decay)
            }
        })
    }
}

impl<M: Module> Ema<M> {
    /// Starts from a copy of `trained` (its plain-device weights).
    pub fn new(trained: &M, cfg: EmaConfig) -> Self {
        Ema { model: trained.valid(), optimization_step: 0, cfg }
    }

    /// Resumes with saved averaged weights after `optimization_step` updates.
    pub fn resume(model: M, optimization_step: u64, cfg: EmaConfig) -> Self {
        Ema { model, optimization_step, cfg }
    }

    /// One update towards the weights of `trained` (after an optimiser step).
    pub fn update(&mut self, trained: &M) {
        let decay = ema_decay(&self.cfg, self.optimization_step);
        let mut c = Collect(Vec::new());
        trained.valid().visit(&mut c);
        let mut blend = Blend { sources: c.0.into_iter(), decay };
        self.model = self.model.clone().map(&mut blend);
        self.optimization_step += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::tensor::Device;

    fn cfg() -> EmaConfig {
        EmaConfig { power: 0.75, max_value: 0.9999 }
    }

    #[test]
    fn decay_follows_diffusers_rule() {
        let c = cfg();
        assert_eq!(ema_decay(&c, 0), 0.0);
        assert_eq!(ema_decay(&c, 1), 0.0);
        for s in [2u64, 3, 10, 100, 1000] {
            let k = (s - 1) as f64;
            let want = 1.0 - (1.0 + k).powf(-0.75);
            assert!((ema_decay(&c, s) - want).abs() < 1e-15, "step {s}");
        }
        assert_eq!(ema_decay(&c, 10_000_000_000), 0.9999, "capped at max_value");
    }

    fn weights(m: &Linear) -> Vec<f32> {
        m.weight.val().into_data().try_to_vec::<f32>().unwrap()
    }

    #[test]
    fn update_blends_weights_by_the_decay() {
        let dev = Device::flex();
        let a: Linear = crate::latent::model::seeded_module(&dev, 3, || LinearConfig::new(3, 2).init(&dev));
        let b: Linear = crate::latent::model::seeded_module(&dev, 4, || LinearConfig::new(3, 2).init(&dev));
        let mut ema = Ema::new(&a, cfg());
        ema.update(&b); // step 0: decay 0 -> copy of b
        assert_eq!(weights(&ema.model), weights(&b));
        ema.update(&a); // step 1: decay 0 -> copy of a
        assert_eq!(weights(&ema.model), weights(&a));
        ema.update(&b); // step 2: decay 1 - 2^-0.75
        let d = 1.0 - 2f64.powf(-0.75);
        for ((e, x), y) in weights(&ema.model).iter().zip(weights(&a)).zip(weights(&b)) {
            let want = d * x as f64 + (1.0 - d) * y as f64;
            assert!((*e as f64 - want).abs() < 1e-6, "{e} vs {want}");
        }
        assert_eq!(ema.optimization_step, 3);
    }
}
