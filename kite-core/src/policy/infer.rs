//! pi at run time: receding-horizon sampling as iDP3 (Diffusion Policy's
//! `predict_action` behind a `MultiStepWrapper`).
//!
//! Each [`Policy::act`] records the observation (o_t, a_{t-1}) in a history of
//! the last `n_obs_steps` (at the start of an episode the first observation is
//! repeated, as the wrapper pads). When the queue of planned targets is empty
//! it samples a chunk of `horizon` targets with DDIM from Gaussian noise,
//! conditioned on the history, and queues chunk indices n_obs_steps - 1 ..
//! n_obs_steps - 1 + n_action_steps (index n_obs_steps - 1 is the current
//! frame t); then it returns the head of the queue. All randomness (the
//! initial noise, the point subsets of clouds larger than `num_points`) comes
//! from a generator seeded by [`Policy::reset`].

use std::collections::VecDeque;
use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::data::{check_cloud, check_target, prepare_cloud};
use super::ddim::Ddim;
use super::model::{sinusoidal_embedding, PolicyNet};
use super::recipe::{DeviceKind, PolicyRecipe};
use super::train::{device, load_weights, read_info, PolicyInfo, EMA_FILE};
use super::{PolicyError, PolicyMeta};

pub struct Policy {
    net: PolicyNet,
    info: PolicyInfo,
    ddim: Ddim,
    device: Device,
    rng: ChaCha8Rng,
    /// The last `n_obs_steps` observations: (normalised cloud `[num_points * 3]`, normalised a_{t-1}).
    history: VecDeque<(Vec<f32>, Vec<f32>)>,
    /// Planned targets (denormalised), next first.
    queue: VecDeque<Vec<f32>>,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy").field("meta", &self.info.meta).field("step", &self.info.step).field("queued", &self.queue.len()).finish()
    }
}

impl Policy {
    /// Loads a checkpoint directory written by [`super::train`] for inference on the CPU (`flex`).
    pub fn load(dir: &Path) -> Result<Policy, PolicyError> {
        Self::load_on(dir, DeviceKind::Flex)
    }

    /// Loads a checkpoint for inference on `device`.
    pub fn load_on(dir: &Path, device_kind: DeviceKind) -> Result<Policy, PolicyError> {
        let info = read_info(dir)?;
        let dev = device(device_kind)?;
        let net = PolicyNet::new(&info.recipe, info.meta.target_dim, &dev);
        let net = load_weights(dir, EMA_FILE, &info.ema_sha256, net)?;
        Self::from_parts(net, info, dev)
    }

    pub(crate) fn from_parts(net: PolicyNet, info: PolicyInfo, device: Device) -> Result<Policy, PolicyError> {
        let ddim = Ddim::new(&info.recipe.diffusion);
        let seed = info.recipe.seed;
        Ok(Policy { net, info, ddim, device, rng: ChaCha8Rng::seed_from_u64(seed), history: VecDeque::new(), queue: VecDeque::new() })
    }

    pub fn meta(&self) -> &PolicyMeta {
        &self.info.meta
    }

    pub fn recipe(&self) -> &PolicyRecipe {
        &self.info.recipe
    }

    /// Refuses a policy trained on another latent space than `latent_checkpoint` (its content id)
    /// or for another target kind; the runtime calls this before composing pi with a decoder.
    pub fn expect(&self, target_kind: &str, latent_checkpoint: &str) -> Result<(), PolicyError> {
        let m = &self.info.meta;
        if m.target_kind != target_kind {
            return Err(PolicyError::Checkpoint(format!("the policy predicts `{}` targets, not `{target_kind}`", m.target_kind)));
        }
        if m.latent_checkpoint != latent_checkpoint {
            return Err(PolicyError::Checkpoint(format!(
                "the policy was trained on latent checkpoint `{}`, not `{latent_checkpoint}`; retrain it (`kite retarget-policy`) after the latent space changed",
                m.latent_checkpoint
            )));
        }
        Ok(())
    }

    /// Everything `policy.json` records (normalisers, step, hashes).
    pub fn info(&self) -> &PolicyInfo {
        &self.info
    }

    /// Start of an episode: clears the history and the planned targets, reseeds the sampler.
    pub fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.history.clear();
        self.queue.clear();
    }

    /// Parameters of the networks.
    pub fn num_params(&self) -> usize {
        burn::module::Module::num_params(&self.net)
    }

    /// Whether the next [`Policy::act`] samples a new chunk (its queue is empty).
    pub fn will_resample(&self) -> bool {
        self.queue.is_empty()
    }

    /// One decision step: given o_t (world frame, metres) and the previous
    /// target a_{t-1} (at t = 0 the episode's initial value), returns a_t.
    pub fn act(&mut self, cloud: &[[f32; 3]], prev: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let r = &self.info.recipe;
        let d = self.info.meta.target_dim;
        check_cloud(cloud, r.num_points, &|| "Policy::act: observation".to_string())?;
        check_target(prev, d, &|| "Policy::act: previous target".to_string())?;
        let mut c = Vec::with_capacity(r.num_points * 3);
        prepare_cloud(cloud, r.num_points, &self.info.norm.cloud, None, &mut self.rng, &mut c);
        let mut p = Vec::with_capacity(d);
        self.info.norm.target.normalise_into(prev, &mut p);
        let n_obs = r.n_obs_steps;
        if self.history.is_empty() {
            self.history.extend(std::iter::repeat_n((c, p), n_obs));
        } else {
            self.history.push_back((c, p));
            while self.history.len() > n_obs {
                self.history.pop_front();
            }
        }
        if self.queue.is_empty() {
            let chunk = self.sample_chunk()?;
            let start = n_obs - 1;
            let n_action = self.info.recipe.n_action_steps;
            self.queue.extend(chunk.chunks(d).skip(start).take(n_action).map(|row| row.to_vec()));
        }
        self.queue.pop_front().ok_or_else(|| PolicyError::Input("Policy::act: the sampled chunk was empty".into()))
    }

    /// A chunk `[horizon * target_dim]` (denormalised) from the current history.
    fn sample_chunk(&mut self) -> Result<Vec<f32>, PolicyError> {
        let r = &self.info.recipe;
        let (d, h, n_obs, np) = (self.info.meta.target_dim, r.horizon, r.n_obs_steps, r.num_points);
        let clouds: Vec<f32> = self.history.iter().flat_map(|(c, _)| c.iter().copied()).collect();
        let prev: Vec<f32> = self.history.iter().flat_map(|(_, p)| p.iter().copied()).collect();
        let clouds = Tensor::<3>::from_data(TensorData::new(clouds, [n_obs, np, 3]), &self.device);
        let prev = Tensor::<2>::from_data(TensorData::new(prev, [n_obs, d]), &self.device);
        let cond = self.net.condition(clouds, prev);
        let noise: Vec<f32> = (0..h * d).map(|_| StandardNormal.sample(&mut self.rng)).collect();
        let mut x = Tensor::<3>::from_data(TensorData::new(noise, [1, h, d]), &self.device);
        let dsed = self.net.step_embed_dim();
        for &t in &self.ddim.timesteps {
            let sf = Tensor::<2>::from_data(TensorData::new(sinusoidal_embedding(&[t], dsed), [1, dsed]), &self.device);
            let out = self.net.denoise(x.clone(), sf, cond.clone());
            x = self.ddim.step(out, t, x);
        }
        let v = x.into_data().try_to_vec::<f32>().map_err(|e| PolicyError::Input(format!("Policy::act: reading the sampled chunk: {e:?}")))?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(PolicyError::Input("Policy::act: the sampled chunk is not finite (a corrupt or diverged checkpoint?)".into()));
        }
        Ok(self.info.norm.target.denormalise(&v))
    }
}
