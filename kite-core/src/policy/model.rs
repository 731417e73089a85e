//! The networks of pi in burn: the observation encoder (iDP3's multi-stage
//! PointNet over the cloud and DP3's state MLP over a_{t-1}) and Diffusion
//! Policy's conditional 1-D UNet denoiser with FiLM conditioning.
//!
//! Shapes: clouds `[B, N, 3]` (normalised coordinates), targets `[B, H, D]`
//! (normalised, H = horizon), the global condition `[B, n_obs * F]`. PointNet's
//! 1x1 convolutions are `Linear` layers over the point axis (the same map).

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{GroupNorm, GroupNormConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig1d};
use burn::tensor::activation::{mish, relu};
use burn::tensor::{Device, Tensor};

use crate::latent::model::seeded_module;

use super::recipe::{EncoderConfig, PolicyRecipe, UnetConfig};

/// Period scale of the sinusoidal diffusion-step embedding (Diffusion Policy's
/// `SinusoidalPosEmb`, after the Transformer's positional encoding).
pub const SINUSOID_MAX_PERIOD: f64 = 10_000.0;
/// Width of the diffusion-step MLP's hidden layer, in multiples of the embedding (Diffusion Policy: 4).
pub const STEP_MLP_EXPANSION: usize = 4;
/// Kernel of the UNet's strided down-sampling convolution (Diffusion Policy's `Downsample1d`).
pub const DOWNSAMPLE_KERNEL: usize = 3;
/// Kernel of the UNet's transposed up-sampling convolution (Diffusion Policy's `Upsample1d`).
pub const UPSAMPLE_KERNEL: usize = 4;

/// The sinusoidal embedding of diffusion timesteps: `[len(t), dim]` row-major,
/// sin(t w_k) then cos(t w_k), w_k = exp(-ln(max_period) k / (dim/2 - 1)).
pub fn sinusoidal_embedding(timesteps: &[usize], dim: usize) -> Vec<f32> {
    let half = dim / 2;
    let scale = SINUSOID_MAX_PERIOD.ln() / (half.max(2) - 1) as f64;
    let mut out = Vec::with_capacity(timesteps.len() * dim);
    for &t in timesteps {
        let args: Vec<f64> = (0..half).map(|k| t as f64 * (-(k as f64) * scale).exp()).collect();
        out.extend(args.iter().map(|a| a.sin() as f32));
        out.extend(args.iter().map(|a| a.cos() as f32));
    }
    out
}

/// iDP3's `MultiStagePointNetEncoder`: a per-point layer, then `stages` times
/// (per-point layer; global max-pool concatenated to every point; fuse), the
/// stages' features concatenated, projected and max-pooled over the points.
/// With `layernorm`, each per-point layer is followed by LayerNorm (DP3's
/// `use_layernorm`) and the pooled feature is layer-normalised (DP3's final projection).
#[derive(Module, Debug)]
pub struct PointNet {
    conv_in: Linear,
    norm_in: Option<LayerNorm>,
    layers: Vec<Linear>,
    norms: Vec<LayerNorm>,
    global_layers: Vec<Linear>,
    conv_out: Linear,
    out_norm: Option<LayerNorm>,
}

impl PointNet {
    pub fn new(c: &EncoderConfig, device: &Device) -> Self {
        let h = c.hidden;
        let ln = |d: usize| LayerNormConfig::new(d).init(device);
        PointNet {
            conv_in: LinearConfig::new(3, h).init(device),
            norm_in: c.layernorm.then(|| ln(h)),
            layers: (0..c.stages).map(|_| LinearConfig::new(h, h).init(device)).collect(),
            norms: if c.layernorm { (0..c.stages).map(|_| ln(h)).collect() } else { Vec::new() },
            global_layers: (0..c.stages).map(|_| LinearConfig::new(2 * h, h).init(device)).collect(),
            conv_out: LinearConfig::new(h * c.stages, c.out_dim).init(device),
            out_norm: c.layernorm.then(|| ln(c.out_dim)),
        }
    }

    /// `[B, N, 3]` -> `[B, out_dim]`.
    pub fn forward(&self, points: Tensor<3>) -> Tensor<2> {
        let [b, n, _] = points.dims();
        let mut y = self.conv_in.forward(points);
        if let Some(ln) = &self.norm_in {
            y = ln.forward(y);
        }
        let mut y = relu(y);
        let mut feats = Vec::with_capacity(self.layers.len());
        for (i, (layer, global)) in self.layers.iter().zip(&self.global_layers).enumerate() {
            let mut z = layer.forward(y);
            if let Some(ln) = self.norms.get(i) {
                z = ln.forward(z);
            }
            let z = relu(z);
            let h = z.dims()[2];
            let g = z.clone().max_dim(1).expand([b, n, h]);
            y = relu(global.forward(Tensor::cat(vec![z, g], 2)));
            feats.push(y.clone());
        }
        let x = self.conv_out.forward(Tensor::cat(feats, 2));
        let d = x.dims()[2];
        let x = x.max_dim(1).reshape([b, d]);
        match &self.out_norm {
            Some(ln) => ln.forward(x),
            None => x,
        }
    }
}

/// DP3's `state_mlp` over the proprioception, here a_{t-1}: Linear/ReLU layers, no activation on the last.
#[derive(Module, Debug)]
pub struct StateMlp {
    layers: Vec<Linear>,
}

impl StateMlp {
    pub fn new(input: usize, widths: &[usize], device: &Device) -> Self {
        let mut dims = vec![input];
        dims.extend_from_slice(widths);
        StateMlp { layers: dims.windows(2).map(|w| LinearConfig::new(w[0], w[1]).init(device)).collect() }
    }

    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut x = x;
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if i < last {
                x = relu(x);
            }
        }
        x
    }
}

/// Conv1d -> GroupNorm -> Mish (Diffusion Policy's `Conv1dBlock`), same length.
#[derive(Module, Debug)]
pub struct Conv1dBlock {
    conv: Conv1d,
    norm: GroupNorm,
}

fn same_conv(cin: usize, cout: usize, k: usize, device: &Device) -> Conv1d {
    Conv1dConfig::new(cin, cout, k).with_padding(PaddingConfig1d::Explicit(k / 2, k / 2)).init(device)
}

impl Conv1dBlock {
    fn new(cin: usize, cout: usize, k: usize, groups: usize, device: &Device) -> Self {
        Conv1dBlock { conv: same_conv(cin, cout, k, device), norm: GroupNormConfig::new(groups, cout).init(device) }
    }
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        mish(self.norm.forward(self.conv.forward(x)))
    }
}

/// Diffusion Policy's `ConditionalResidualBlock1D` with `cond_predict_scale`
/// (FiLM): two conv blocks, the first's output scaled and shifted per channel
/// by a linear map of Mish(condition), plus a residual 1x1 convolution.
#[derive(Module, Debug)]
pub struct ResBlock {
    block0: Conv1dBlock,
    block1: Conv1dBlock,
    film: Linear,
    residual: Option<Conv1d>,
    channels: usize,
}

impl ResBlock {
    fn new(cin: usize, cout: usize, cond_dim: usize, u: &UnetConfig, device: &Device) -> Self {
        ResBlock {
            block0: Conv1dBlock::new(cin, cout, u.kernel_size, u.n_groups, device),
            block1: Conv1dBlock::new(cout, cout, u.kernel_size, u.n_groups, device),
            film: LinearConfig::new(cond_dim, 2 * cout).init(device),
            residual: (cin != cout).then(|| Conv1dConfig::new(cin, cout, 1).init(device)),
            channels: cout,
        }
    }

    /// `x` [B, C_in, L], `cond` [B, cond_dim] -> [B, C_out, L].
    fn forward(&self, x: Tensor<3>, cond: Tensor<2>) -> Tensor<3> {
        let out = self.block0.forward(x.clone());
        let [b, c, _] = out.dims();
        let film = self.film.forward(mish(cond)).reshape([b, 2, self.channels, 1]);
        let scale = film.clone().narrow(1, 0, 1).reshape([b, c, 1]);
        let bias = film.narrow(1, 1, 1).reshape([b, c, 1]);
        let out = self.block1.forward(out * scale + bias);
        let res = match &self.residual {
            Some(r) => r.forward(x),
            None => x,
        };
        out + res
    }
}

#[derive(Module, Debug)]
pub struct DownLevel {
    res0: ResBlock,
    res1: ResBlock,
    down: Option<Conv1d>,
}

#[derive(Module, Debug)]
pub struct UpLevel {
    res0: ResBlock,
    res1: ResBlock,
    up: Option<ConvTranspose1d>,
}

/// Diffusion Policy's `ConditionalUnet1D` with a global condition: the
/// condition of every residual block is [step embedding, global condition].
#[derive(Module, Debug)]
pub struct Unet {
    step_embed_dim: usize,
    step_in: Linear,
    step_out: Linear,
    down: Vec<DownLevel>,
    mid: Vec<ResBlock>,
    up: Vec<UpLevel>,
    final_block: Conv1dBlock,
    final_conv: Conv1d,
}

impl Unet {
    pub fn new(input_dim: usize, global_cond_dim: usize, u: &UnetConfig, device: &Device) -> Self {
        let dsed = u.diffusion_step_embed_dim;
        let cond = dsed + global_cond_dim;
        let mut all = vec![input_dim];
        all.extend_from_slice(&u.down_dims);
        let in_out: Vec<(usize, usize)> = all.windows(2).map(|w| (w[0], w[1])).collect();
        let levels = in_out.len();
        let down = in_out
            .iter()
            .enumerate()
            .map(|(i, &(a, b))| DownLevel {
                res0: ResBlock::new(a, b, cond, u, device),
                res1: ResBlock::new(b, b, cond, u, device),
                down: (i + 1 < levels).then(|| {
                    Conv1dConfig::new(b, b, DOWNSAMPLE_KERNEL)
                        .with_stride(2)
                        .with_padding(PaddingConfig1d::Explicit(DOWNSAMPLE_KERNEL / 2, DOWNSAMPLE_KERNEL / 2))
                        .init(device)
                }),
            })
            .collect();
        let mid_dim = *all.last().expect("at least one level");
        let mid = (0..2).map(|_| ResBlock::new(mid_dim, mid_dim, cond, u, device)).collect();
        // As Diffusion Policy: up levels for reversed(in_out[1:]), each up-sampling (its `is_last`
        // never holds for these), so the output has the input's length.
        let up = in_out[1..]
            .iter()
            .rev()
            .map(|&(a, b)| UpLevel {
                res0: ResBlock::new(2 * b, a, cond, u, device),
                res1: ResBlock::new(a, a, cond, u, device),
                up: Some(ConvTranspose1dConfig::new([a, a], UPSAMPLE_KERNEL).with_stride(2).with_padding(1).init(device)),
            })
            .collect();
        let start = u.down_dims[0];
        Unet {
            step_embed_dim: dsed,
            step_in: LinearConfig::new(dsed, dsed * STEP_MLP_EXPANSION).init(device),
            step_out: LinearConfig::new(dsed * STEP_MLP_EXPANSION, dsed).init(device),
            down,
            mid,
            up,
            final_block: Conv1dBlock::new(start, start, u.kernel_size, u.n_groups, device),
            final_conv: Conv1dConfig::new(start, input_dim, 1).init(device),
        }
    }

    pub fn step_embed_dim(&self) -> usize {
        self.step_embed_dim
    }

    /// `sample` [B, H, D], `step_features` [B, step_embed_dim] (see [`sinusoidal_embedding`]),
    /// `global_cond` [B, G] -> [B, H, D].
    pub fn forward(&self, sample: Tensor<3>, step_features: Tensor<2>, global_cond: Tensor<2>) -> Tensor<3> {
        let step = self.step_out.forward(mish(self.step_in.forward(step_features)));
        let cond = Tensor::cat(vec![step, global_cond], 1);
        let mut x = sample.swap_dims(1, 2);
        let mut skips = Vec::with_capacity(self.down.len());
        for level in &self.down {
            x = level.res0.forward(x, cond.clone());
            x = level.res1.forward(x, cond.clone());
            skips.push(x.clone());
            if let Some(d) = &level.down {
                x = d.forward(x);
            }
        }
        for m in &self.mid {
            x = m.forward(x, cond.clone());
        }
        for level in &self.up {
            let skip = skips.pop().expect("one skip per down level");
            x = Tensor::cat(vec![x, skip], 1);
            x = level.res0.forward(x, cond.clone());
            x = level.res1.forward(x, cond.clone());
            if let Some(u) = &level.up {
                x = u.forward(x);
            }
        }
        self.final_conv.forward(self.final_block.forward(x)).swap_dims(1, 2)
    }
}

/// pi's networks: the observation encoder and the denoiser.
#[derive(Module, Debug)]
pub struct PolicyNet {
    pointnet: PointNet,
    state_mlp: StateMlp,
    unet: Unet,
    n_obs: usize,
}

impl PolicyNet {
    /// A network whose random weights are a pure function of `seed` (see
    /// [`seeded_module`]); the one to train.
    pub fn new_seeded(recipe: &PolicyRecipe, target_dim: usize, seed: u64, device: &Device) -> Self {
        seeded_module(device, seed, || Self::new(recipe, target_dim, device))
    }

    /// A network to load weights into: its parameters stay undrawn until first use.
    pub fn new(recipe: &PolicyRecipe, target_dim: usize, device: &Device) -> Self {
        let e = &recipe.encoder;
        let feature = e.out_dim + e.state_mlp.last().copied().unwrap_or(0);
        PolicyNet {
            pointnet: PointNet::new(e, device),
            state_mlp: StateMlp::new(target_dim, &e.state_mlp, device),
            unet: Unet::new(target_dim, recipe.n_obs_steps * feature, &recipe.unet, device),
            n_obs: recipe.n_obs_steps,
        }
    }

    /// The global condition from `clouds` [B * n_obs, N, 3] and the previous
    /// targets `prev` [B * n_obs, D] (observation-major within each example) -> [B, n_obs * F].
    pub fn condition(&self, clouds: Tensor<3>, prev: Tensor<2>) -> Tensor<2> {
        let bo = clouds.dims()[0];
        let f = Tensor::cat(vec![self.pointnet.forward(clouds), self.state_mlp.forward(prev)], 1);
        let d = f.dims()[1];
        f.reshape([bo / self.n_obs, self.n_obs * d])
    }

    pub fn denoise(&self, sample: Tensor<3>, step_features: Tensor<2>, cond: Tensor<2>) -> Tensor<3> {
        self.unet.forward(sample, step_features, cond)
    }

    pub fn step_embed_dim(&self) -> usize {
        self.unet.step_embed_dim()
    }
}
