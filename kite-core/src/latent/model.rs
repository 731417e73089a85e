//! The latent intent space (paper Sec. 3.2-3.3, appendix A.1.2) in burn.
//!
//! - Encoder psi: each contact (position / `POSITION_SCALE_M` with Fourier
//!   features, normal) is embedded by a linear layer; `readout_tokens`
//!   learnable read-out tokens are prepended; a pre-norm Transformer encoder
//!   runs over the set with padded contacts masked out (no positional
//!   encoding, so psi is permutation-invariant); the read-out tokens,
//!   layer-normalised and projected, concatenated, are z. (The paper names one
//!   read-out token; several let psi keep several contacts apart at this
//!   small width. `readout_tokens: 1` is the paper's form.)
//! - Decoder g^e: z is unpacked into `queries` intent query tokens, each with
//!   `anchors_per_query` anchors: a position and a direction in the workspace
//!   frame (appendix A.1.2: "both sets of tokens lie in the same workspace
//!   frame"). The body tokens at q_init (position and orientation) are the
//!   other token set. Correspondence: every body token attends over the
//!   anchors (and a learnt "no contact" slot) with logits from their distance
//!   and the agreement of their directions; the attention gives each token a
//!   displacement toward the contacts it should realise, rotated into the
//!   frame of the base at q_init. These geometric features join the token
//!   embedding; the intent queries cross-attend to the body tokens
//!   (Transformer decoder); the attended queries, flattened, with a
//!   projection of the normalised q_init, go through a shared MLP whose output
//!   the body's projector maps to the residual q_init -> q_goal in the base
//!   frame (see `data::ResidualCoding`). Added to it: a kinematic step, the
//!   residual that best moves the body tokens by their displacements (learnt
//!   corrections added) weighted by their attention mass (learnt factors
//!   applied), (J^T M J + lambda I) dx = J^T M d with J the tokens' Jacobian
//!   at q_init from the body's kinematics, solved by a few differentiable
//!   conjugate-gradient iterations. Optionally (`assignment_scorer_hidden`) a
//!   learnt term joins the per-anchor assignment's logits, which
//!   `train.assignment_supervision` trains toward the synthesized pairs' true
//!   template points (an ablation: it did not raise task success,
//!   docs/results/ladder.md).
//!
//! Shared across bodies: the encoder (with its anchor pointers), the unpacker,
//! the correspondence block and kinematic step, the token embedding, the
//! cross-attention decoder and the MLP. Body-specific (the action-space
//! projectors): the q_init input projection and the output projection.

use burn::module::{Module, Param};
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput, TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{Gelu, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{log_softmax, relu, softmax};
use burn::tensor::{Bool, Device, Int, Tensor};
use serde::{Deserialize, Serialize};

use crate::geometry::tokens::TOKEN_FEATURES;
use crate::synth::{CONTACT_FEATURES, K_MAX, SD_TRANSLATION_M};

/// Workspace positions are divided by this before entering the networks, metres
/// (the synthesized base translation spans +-0.40 m, paper appendix A.1.1).
pub const POSITION_SCALE_M: f32 = 0.25;
/// Largest [`ModelConfig::anchor_assignment_facing_logit`]: beyond this the
/// softmax is a hard gate already (e^-100), and larger values only lose precision.
pub const MAX_FACING_LOGIT: f64 = 100.0;

/// Architecture hyper-parameters (a recipe's `model:` section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub d_model: usize,
    pub heads: usize,
    pub d_ff: usize,
    pub encoder_layers: usize,
    pub decoder_layers: usize,
    /// dim(Z).
    pub z_dim: usize,
    /// Intent query tokens z is unpacked into (paper: 4).
    pub queries: usize,
    /// Fourier features of positions: sin/cos at pi * 2^k for k < this (0 = raw positions only).
    #[serde(default)]
    pub fourier_octaves: usize,
    /// Read-out tokens of psi; z is their projections concatenated (z_dim must be a multiple).
    #[serde(default = "one")]
    pub readout_tokens: usize,
    /// Anchors (workspace position + direction) per intent query.
    #[serde(default = "two")]
    pub anchors_per_query: usize,
    /// Width of the per-token geometric features.
    #[serde(default = "sixteen")]
    pub token_hidden: usize,
    /// Initial distance scale of the correspondence attention, metres.
    #[serde(default = "default_sigma")]
    pub correspondence_sigma_m: f64,
    /// Template points (farthest-point order) the decoder's correspondence
    /// and kinematic step use; the first `tokens.count` of the body (32) are
    /// also the cross-attention's body tokens.
    #[serde(default)]
    pub geometry_tokens: usize,
    /// Conjugate-gradient iterations of the kinematic step (0: none), see [`SharedDecoder::forward`].
    #[serde(default = "default_cg")]
    pub kinematic_step_iterations: usize,
    /// Weight of the per-anchor assignment in the kinematic step (0: off): every
    /// anchor also pulls its nearest body tokens toward it (a softmax over the
    /// tokens, so an anchor far from the body still acts), see [`SharedDecoder::forward`].
    #[serde(default)]
    pub anchor_assignment_weight: f64,
    /// Distance scale of that assignment, metres (0: the correspondence's
    /// learnt scale). A few millimetres make it pick the nearest tokens
    /// almost exclusively, so the kinematic step lands a body point on each
    /// anchor instead of a blend of the tokens around it.
    #[serde(default)]
    pub anchor_assignment_sigma_m: f64,
    /// Cost of facing the wrong way in that assignment, logits: a body token
    /// whose outward normal makes the angle theta with the anchor's normal (the
    /// outward normal the contact asks for) has its logit lowered by
    /// `anchor_assignment_facing_logit * (1 - cos theta) / 2`, so the back of a
    /// finger no longer realizes a contact because it is the nearest part
    /// (0: the learnt normal agreement alone). A decoding setting, like the
    /// refinement: training does not apply it (a synthesized pair starts 5 mm
    /// from its answer, where the nearest tokens face their anchors), so a recipe
    /// that differs from another only here trains the same weights. Off by
    /// default: on the cube it lifts the self cell and costs the other hands
    /// (docs/results/ladder.md).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub anchor_assignment_facing_logit: f64,
    /// Hidden width of a learnt term of that assignment's logits (0: distance and
    /// normal agreement alone): a small MLP scores every (body token, anchor) pair
    /// from the anchor's offset to the token and the anchor's place in the set (base
    /// frame), both normals, and where the token sits on the body, so that the
    /// assignment can learn which body part realizes which contact. Trained by the
    /// task loss and, with `train.assignment_supervision`, by the synthesized
    /// pairs' true template points (issue 21, item 5). See [`AssignmentScorer`].
    #[serde(default, skip_serializing_if = "is_zero")]
    pub assignment_scorer_hidden: usize,
    /// How psi forms the anchors of z (see [`AnchorMode`]).
    #[serde(default)]
    pub anchors: AnchorMode,
    /// Damped-least-squares iterations of the contact refinement after every
    /// decoder application (0: none), see [`super::refine`]. Not trained
    /// through: it changes what the decoder commands, not its training.
    #[serde(default)]
    pub refine_iterations: usize,
    /// Anchors farther than this from their best-matching body point are not refined, metres.
    #[serde(default = "default_refine_radius")]
    pub refine_radius_m: f64,
    /// Matching cost of a fully opposed normal in the refinement, as a distance, metres.
    #[serde(default = "default_refine_normal_cost")]
    pub refine_normal_cost_m: f64,
    /// Weight of the normal residual in the refinement's iterations, metres per unit of normal difference (0: positions only).
    #[serde(default)]
    pub refine_normal_weight_m: f64,
    /// Grip depth of the refinement: refined points go this far past their anchors along the anchor normal, metres.
    #[serde(default)]
    pub refine_press_m: f64,
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn default_refine_radius() -> f64 {
    0.02
}

fn default_refine_normal_cost() -> f64 {
    0.02
}

/// How psi forms the anchors it writes into z.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnchorMode {
    /// Learnt soft pointers over the contacts: each anchor is a softmax-weighted
    /// blend of the contacts (measured: 2-4 mm from the nearest contact on
    /// held-out sets after the default recipe, which bounds the decoder's error).
    #[default]
    Pointer,
    /// The contacts themselves, in a canonical order (ascending world x, then
    /// cycled to fill every anchor slot): exact, and still permutation
    /// invariant. Needs at least K_MAX (6) anchors.
    SortedContacts,
}

fn default_cg() -> usize {
    6
}

fn one() -> usize {
    1
}
fn two() -> usize {
    2
}
fn sixteen() -> usize {
    16
}
fn default_sigma() -> f64 {
    0.02
}

/// Scale of the anchor pointer logits (over layer-normalised contact
/// features): large enough that each anchor starts pointing at mostly one
/// contact rather than at the centroid of the set.
pub const POINTER_SHARPNESS: f32 = 6.0;

/// Values per anchor in z: position (3, workspace frame / `POSITION_SCALE_M`) + direction (3).
pub const ANCHOR_FEATURES: usize = 6;

/// Per-token geometric features: displacement (3, base frame, units of the
/// q_init translation noise), attended anchor direction (3, base frame), attention mass (1).
pub const GEO_FEATURES: usize = 7;

/// The decoder's inputs for a batch (see `data::DecoderInputs`).
pub struct DecoderTensors {
    /// [B, T, TOKEN_FEATURES] world frame, positions scaled.
    pub tokens: Tensor<3>,
    /// [B, T, 3] world-frame normals.
    pub normals: Tensor<3>,
    /// [B, T, TOKEN_FEATURES] base frame at q_init, positions scaled.
    pub tokens_body: Tensor<3>,
    /// [B, 3, 3] world-from-base rotation at q_init.
    pub base_rotation: Tensor<3>,
    /// [B, dof] normalised q_init.
    pub q_norm: Tensor<2>,
    /// [B, T * 3, out_dim] Jacobian of the token positions (base frame) w.r.t. the residual coordinates.
    pub jacobian: Tensor<3>,
    /// The first this many tokens are the cross-attention's body tokens.
    pub attention_tokens: usize,
}

/// Shape of one body's projectors.
#[derive(Debug, Clone, Copy)]
pub struct HeadShape {
    pub dof: usize,
    pub out_dim: usize,
}

/// `[..., 3]` positions (scaled) -> `[..., 3 + 6 * octaves]`: the positions, then
/// sin and cos of pi 2^k times each coordinate (k < octaves), so small
/// displacements change the features by more than their size.
pub fn fourier(x: Tensor<3>, octaves: usize) -> Tensor<3> {
    if octaves == 0 {
        return x;
    }
    let [b, n, _] = x.dims();
    let device = x.device();
    let freqs: Vec<f32> = (0..octaves).map(|k| std::f32::consts::PI * (1u32 << k) as f32).collect();
    let f = Tensor::<1>::from_data(burn::tensor::TensorData::new(freqs, [octaves]), &device).reshape([1, 1, 1, octaves]);
    let arg = (x.clone().reshape([b, n, 3, 1]) * f).reshape([b, n, 3 * octaves]);
    Tensor::cat(vec![x, arg.clone().sin(), arg.cos()], 2)
}

#[derive(Module, Debug)]
pub struct Encoder {
    octaves: usize,
    readouts: usize,
    anchors: usize,
    /// [`AnchorMode::SortedContacts`].
    sorted_anchors: bool,
    embed: Linear,
    /// The pointers ([`AnchorMode::Pointer`]); kept, unused, with sorted
    /// anchors so that every recipe's checkpoint has the same tensors.
    pointer_norm: LayerNorm,
    pointer: Linear,
    readout: Param<Tensor<3>>,
    layers: TransformerEncoder,
    norm: LayerNorm,
    out: Linear,
}

#[derive(Module, Debug)]
pub struct SharedDecoder {
    pub(super) octaves: usize,
    pub(super) unpack: Linear,
    pub(super) log_sigma: Param<Tensor<1>>,
    pub(super) log_damping: Param<Tensor<1>>,
    pub(super) step_gain: Param<Tensor<1>>,
    pub(super) cg_iterations: usize,
    pub(super) assignment_weight: f32,
    /// 1 / (2 sigma^2) of the assignment in scaled position units (0: the correspondence's).
    pub(super) assignment_inv_two_s2: f32,
    /// [`ModelConfig::anchor_assignment_facing_logit`].
    pub(super) assignment_facing_logit: f32,
    pub(super) normal_gain: Param<Tensor<1>>,
    /// The learnt term of the assignment's logits ([`ModelConfig::assignment_scorer_hidden`]).
    pub(super) scorer: Option<AssignmentScorer>,
    pub(super) null_logit: Param<Tensor<1>>,
    pub(super) geo_in: Linear,
    pub(super) geo_hidden: Linear,
    pub(super) step_refine: Linear,
    pub(super) token_embed: Linear,
    pub(super) cross: TransformerDecoder,
    pub(super) mlp_in: Linear,
    pub(super) mlp_hidden: Linear,
    pub(super) act: Gelu,
    pub(super) queries: usize,
    pub(super) anchors: usize,
    pub(super) d_model: usize,
    /// The contact refinement after the decoder ([`ModelConfig::refinement`]; not a parameter).
    #[module(skip)]
    pub(super) refinement: super::refine::Refinement,
}

/// Inputs of [`AssignmentScorer`] per (token, anchor) pair, all in the frame of
/// the base at q_init: the anchor's offset from the token (3, units of the q_init
/// translation noise), the anchor's offset from the anchors' centroid (3, scaled
/// positions), the anchor's direction (3), the token's normal (3) and its position
/// on the body (3, scaled).
pub const SCORER_FEATURES: usize = 15;

/// A learnt term of the per-anchor assignment's logits: one hidden ReLU layer over
/// [`SCORER_FEATURES`] for every (body token, anchor) pair, shared by every body.
#[derive(Module, Debug)]
pub struct AssignmentScorer {
    hidden: Linear,
    out: Linear,
}

impl AssignmentScorer {
    /// `x` [B, T, 3] token positions and `normals` [B, T, 3] (world, scaled),
    /// `body` [B, T, 3] token positions in the base frame (scaled), `ap` / `an`
    /// [B, A, 3] anchor positions (world, scaled) and directions, `rot` [B, 3, 3]
    /// world-from-base; returns [B, T, A].
    fn forward(&self, x: Tensor<3>, normals: Tensor<3>, body: Tensor<3>, ap: Tensor<3>, an: Tensor<3>, rot: Tensor<3>) -> Tensor<3> {
        let [b, t, _] = x.dims();
        let a = ap.dims()[1];
        let to_units = POSITION_SCALE_M / SD_TRANSLATION_M as f32;
        // Row vectors times world-from-base: base-frame coordinates.
        let xb = x.matmul(rot.clone());
        let apb = ap.matmul(rot.clone());
        let anb = an.matmul(rot.clone());
        let nb = normals.matmul(rot);
        let centred = apb.clone() - apb.clone().mean_dim(1);
        // The hidden layer on the concatenated features, computed as its
        // per-anchor and per-token parts (the same weights, [SCORER_FEATURES, h]):
        // the offset (anchor - token) splits into the two, so only their sum and
        // the activation run over the [B, T, A, h] pairs.
        let w = self.hidden.weight.val();
        let h = w.dims()[1];
        let rows = |r: std::ops::Range<usize>| w.clone().slice([r, 0..h]).unsqueeze_dim::<3>(0).expand([b, 3, h]);
        let per_anchor = apb.matmul(rows(0..3)).mul_scalar(to_units) + centred.matmul(rows(3..6)) + anb.matmul(rows(6..9));
        let mut per_token = nb.matmul(rows(9..12)) + body.matmul(rows(12..15)) - xb.matmul(rows(0..3)).mul_scalar(to_units);
        if let Some(bias) = &self.hidden.bias {
            per_token = per_token + bias.val().reshape([1, 1, h]);
        }
        // ReLU, not the GELU of the other layers: an exact GELU's erf over every pair cost
        // as much as the rest of a training step.
        let hidden = relu(per_anchor.reshape([b, 1, a, h]) + per_token.reshape([b, t, 1, h]));
        let wo = self.out.weight.val().reshape([1, 1, 1, h]);
        let mut score = (hidden * wo).sum_dim(3).reshape([b, t, a]);
        if let Some(bias) = &self.out.bias {
            score = score + bias.val().reshape([1, 1, 1]);
        }
        score
    }
}

/// The action-space projectors of one body.
#[derive(Module, Debug)]
pub struct BodyHead {
    pub(super) q_in: Linear,
    pub(super) q_out: Linear,
}

#[derive(Module, Debug)]
pub struct LatentModel {
    pub encoder: Encoder,
    pub decoder: SharedDecoder,
    pub heads: Vec<BodyHead>,
}

/// Builds a module whose random weights are a pure function of `seed`.
///
/// burn's backends keep one process-wide generator, and parameters are drawn
/// lazily, on first use. So two trainings in one process (parallel tests, a
/// library user's threads) would interleave their draws, and the same seed
/// would not give the same weights. Here the generator is seeded and every
/// parameter drawn while no other caller can draw. Every model that KITE
/// trains is built through here.
pub fn seeded_module<M: Module>(device: &Device, seed: u64, build: impl FnOnce() -> M) -> M {
    struct Materialise;
    impl burn::module::ModuleVisitor for Materialise {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let _ = param.val();
        }
    }
    static BACKEND_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _held = BACKEND_RNG.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    device.seed(seed);
    let module = build();
    module.visit(&mut Materialise);
    module
}

impl ModelConfig {
    pub fn validate(&self) -> Result<(), String> {
        if self.d_model == 0 || self.heads == 0 || !self.d_model.is_multiple_of(self.heads) {
            return Err(format!("model.d_model ({}) must be a positive multiple of model.heads ({})", self.d_model, self.heads));
        }
        if self.z_dim == 0 || self.queries == 0 || self.d_ff == 0 || self.encoder_layers == 0 || self.decoder_layers == 0 {
            return Err("model: z_dim, queries, d_ff, encoder_layers and decoder_layers must be at least 1".into());
        }
        let anchor_dims = self.anchor_count() * ANCHOR_FEATURES;
        if self.readout_tokens == 0 || self.z_dim <= anchor_dims || !(self.z_dim - anchor_dims).is_multiple_of(self.readout_tokens) {
            return Err(format!(
                "model.z_dim ({}) must be {anchor_dims} (queries x anchors_per_query x {ANCHOR_FEATURES} anchor values) plus a positive multiple of model.readout_tokens ({})",
                self.z_dim, self.readout_tokens
            ));
        }
        if self.anchors == AnchorMode::SortedContacts && self.anchor_count() < K_MAX {
            return Err(format!(
                "model.anchors: sorted_contacts puts every contact in an anchor slot, so queries x anchors_per_query ({}) must be at least {K_MAX}",
                self.anchor_count()
            ));
        }
        if self.assignment_scorer_hidden > 0 && self.anchor_assignment_weight <= 0.0 {
            return Err(format!(
                "model.assignment_scorer_hidden ({}) scores the per-anchor assignment, which model.anchor_assignment_weight (0) turns off; set a positive weight or drop the scorer",
                self.assignment_scorer_hidden
            ));
        }
        if self.anchors_per_query == 0 || self.token_hidden == 0 {
            return Err("model: anchors_per_query and token_hidden must be at least 1".into());
        }
        if !(self.anchor_assignment_sigma_m >= 0.0 && self.anchor_assignment_sigma_m.is_finite()) {
            return Err(format!("model.anchor_assignment_sigma_m must be a length in metres, 0 or more, got {}", self.anchor_assignment_sigma_m));
        }
        if !(self.anchor_assignment_facing_logit >= 0.0 && self.anchor_assignment_facing_logit <= MAX_FACING_LOGIT) {
            return Err(format!(
                "model.anchor_assignment_facing_logit must be a cost in logits in [0, {MAX_FACING_LOGIT}], got {}",
                self.anchor_assignment_facing_logit
            ));
        }
        if self.anchor_assignment_facing_logit > 0.0 && self.anchor_assignment_weight == 0.0 {
            return Err("model.anchor_assignment_facing_logit shapes the per-anchor assignment, which model.anchor_assignment_weight (0) turns off".into());
        }
        if !(self.refine_radius_m > 0.0 && self.refine_radius_m.is_finite()) {
            return Err(format!("model.refine_radius_m must be a positive length in metres, got {}", self.refine_radius_m));
        }
        for (field, v) in [
            ("refine_normal_cost_m", self.refine_normal_cost_m),
            ("refine_normal_weight_m", self.refine_normal_weight_m),
            ("refine_press_m", self.refine_press_m),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("model.{field} must be a length in metres, 0 or more, got {v}"));
            }
        }
        if !(self.correspondence_sigma_m > 0.0 && self.correspondence_sigma_m.is_finite()) {
            return Err(format!("model.correspondence_sigma_m must be a positive length in metres, got {}", self.correspondence_sigma_m));
        }
        Ok(())
    }

    /// The contact refinement's settings.
    pub fn refinement(&self) -> super::refine::Refinement {
        super::refine::Refinement {
            iterations: self.refine_iterations,
            radius_m: self.refine_radius_m,
            normal_cost_m: self.refine_normal_cost_m,
            normal_weight_m: self.refine_normal_weight_m,
            press_m: self.refine_press_m,
        }
    }

    /// Anchors carried by z: queries x anchors_per_query.
    pub fn anchor_count(&self) -> usize {
        self.queries * self.anchors_per_query
    }

    /// Dimensions of z after its anchors: the read-out tokens' features.
    pub fn feature_dim(&self) -> usize {
        self.z_dim - self.anchor_count() * ANCHOR_FEATURES
    }

    fn init_encoder(&self, device: &Device) -> Encoder {
        let d = self.d_model;
        Encoder {
            octaves: self.fourier_octaves,
            readouts: self.readout_tokens,
            anchors: self.anchor_count(),
            sorted_anchors: self.anchors == AnchorMode::SortedContacts,
            embed: LinearConfig::new(CONTACT_FEATURES + 6 * self.fourier_octaves, d).init(device),
            pointer_norm: LayerNormConfig::new(d).init(device),
            pointer: LinearConfig::new(d, self.anchor_count()).init(device),
            readout: Param::from_tensor(Tensor::random([1, self.readout_tokens, d], burn::tensor::Distribution::Normal(0.0, 0.02), device)),
            layers: TransformerEncoderConfig::new(d, self.d_ff, self.heads, self.encoder_layers).with_dropout(0.0).with_norm_first(true).init(device),
            norm: LayerNormConfig::new(d).init(device),
            out: LinearConfig::new(d, self.feature_dim() / self.readout_tokens).init(device),
        }
    }

    /// 1 / (2 sigma^2) of the anchor assignment in scaled position units (0: the correspondence's).
    fn assignment_inv_two_s2(&self) -> f32 {
        if self.anchor_assignment_sigma_m > 0.0 {
            (0.5 / (self.anchor_assignment_sigma_m / POSITION_SCALE_M as f64).powi(2)) as f32
        } else {
            0.0
        }
    }

    /// The settings a reference implementation outside Rust needs
    /// (`scripts/torch_latent_reference.py`), for `attention_tokens` body tokens in the cross-attention.
    pub fn reference_config(&self, attention_tokens: usize) -> serde_json::Value {
        serde_json::json!({
            "d_model": self.d_model,
            "heads": self.heads,
            "d_ff": self.d_ff,
            "encoder_layers": self.encoder_layers,
            "decoder_layers": self.decoder_layers,
            "readout_tokens": self.readout_tokens,
            "sorted_anchors": self.anchors == AnchorMode::SortedContacts,
            "queries": self.queries,
            "anchors_per_query": self.anchors_per_query,
            "octaves": self.fourier_octaves,
            "cg_iterations": self.kinematic_step_iterations,
            "assignment_weight": self.anchor_assignment_weight as f32,
            "assignment_inv_two_s2": self.assignment_inv_two_s2(),
            "assignment_facing_logit": self.anchor_assignment_facing_logit as f32,
            "assignment_scorer_hidden": self.assignment_scorer_hidden,
            "attention_tokens": attention_tokens,
            "position_scale_m": POSITION_SCALE_M,
            "sd_translation_m": SD_TRANSLATION_M,
        })
    }

    fn init_decoder(&self, device: &Device) -> SharedDecoder {
        let d = self.d_model;
        SharedDecoder {
            octaves: self.fourier_octaves,
            unpack: LinearConfig::new(self.z_dim, self.queries * d).init(device),
            log_sigma: Param::from_tensor(Tensor::from_data(
                burn::tensor::TensorData::new(vec![(self.correspondence_sigma_m / POSITION_SCALE_M as f64).ln() as f32], [1]),
                device,
            )),
            normal_gain: Param::from_tensor(Tensor::from_data(burn::tensor::TensorData::new(vec![1.0f32], [1]), device)),
            log_damping: Param::from_tensor(Tensor::from_data(burn::tensor::TensorData::new(vec![0.0f32], [1]), device)),
            step_gain: Param::from_tensor(Tensor::from_data(burn::tensor::TensorData::new(vec![1.0f32], [1]), device)),
            cg_iterations: self.kinematic_step_iterations,
            assignment_weight: self.anchor_assignment_weight as f32,
            assignment_inv_two_s2: self.assignment_inv_two_s2(),
            assignment_facing_logit: self.anchor_assignment_facing_logit as f32,
            null_logit: Param::from_tensor(Tensor::from_data(burn::tensor::TensorData::new(vec![-2.0f32], [1]), device)),
            scorer: (self.assignment_scorer_hidden > 0).then(|| AssignmentScorer {
                hidden: LinearConfig::new(SCORER_FEATURES, self.assignment_scorer_hidden).init(device),
                // Zero at start: training begins from the geometric assignment.
                out: LinearConfig::new(self.assignment_scorer_hidden, 1).with_initializer(burn::nn::Initializer::Zeros).init(device),
            }),
            geo_in: LinearConfig::new(GEO_FEATURES + TOKEN_FEATURES, self.token_hidden).init(device),
            geo_hidden: LinearConfig::new(self.token_hidden, d).init(device),
            // Learnt corrections of each token's displacement (3) and weight (1) in the kinematic
            // step; zero at start, so training begins from the plain geometric step.
            step_refine: LinearConfig::new(d, 4).with_initializer(burn::nn::Initializer::Zeros).init(device),
            token_embed: LinearConfig::new(TOKEN_FEATURES + 6 * self.fourier_octaves, d).init(device),
            cross: TransformerDecoderConfig::new(d, self.d_ff, self.heads, self.decoder_layers).with_dropout(0.0).with_norm_first(true).init(device),
            mlp_in: LinearConfig::new((self.queries + 1) * d, self.d_ff).init(device),
            mlp_hidden: LinearConfig::new(self.d_ff, d).init(device),
            act: Gelu::new(),
            queries: self.queries,
            anchors: self.anchors_per_query,
            d_model: d,
            refinement: self.refinement(),
        }
    }

    fn init_head(&self, shape: HeadShape, device: &Device) -> BodyHead {
        BodyHead {
            q_in: LinearConfig::new(shape.dof, self.d_model).init(device),
            // Start from "do nothing": the residual heads begin at zero.
            q_out: LinearConfig::new(self.d_model, shape.out_dim).with_initializer(burn::nn::Initializer::Zeros).init(device),
        }
    }

    /// A model to load weights into: its parameters stay undrawn until first
    /// use. To train, use [`Self::init_seeded`].
    pub fn init(&self, heads: &[HeadShape], device: &Device) -> LatentModel {
        LatentModel {
            encoder: self.init_encoder(device),
            decoder: self.init_decoder(device),
            heads: heads.iter().map(|&h| self.init_head(h, device)).collect(),
        }
    }

    /// A model whose random weights are a pure function of `seed` (see [`seeded_module`]).
    pub fn init_seeded(&self, heads: &[HeadShape], seed: u64, device: &Device) -> LatentModel {
        seeded_module(device, seed, || self.init(heads, device))
    }
}

impl Encoder {
    /// `contacts` [B, K_MAX, 6] (positions already scaled), `pad` [B, K_MAX] true where no contact.
    pub fn forward(&self, contacts: Tensor<3>, pad: Tensor<2, Bool>) -> Tensor<2> {
        let [b, _, _] = contacts.dims();
        let [_, k, f] = contacts.dims();
        let pos = fourier(contacts.clone().slice([0..b, 0..k, 0..3]), self.octaves);
        let x = self.embed.forward(Tensor::cat(vec![pos, contacts.clone().slice([0..b, 0..k, 3..f])], 2));
        let d = x.dims()[2];
        let nr = self.readouts;
        let r = self.readout.val().expand([b, nr, d]);
        let x = Tensor::cat(vec![r, x], 1);
        let device = pad.device();
        let keep_readout = Tensor::<2, Bool>::from_data(burn::tensor::TensorData::new(vec![false; b * nr], [b, nr]), &device);
        let pad = Tensor::cat(vec![keep_readout, pad], 1);
        let h = self.layers.forward(TransformerEncoderInput::new(x).mask_pad(pad.clone()));
        let first = h.clone().slice([0..b, 0..nr]);
        let feats = self.out.forward(self.norm.forward(first));
        let zd = feats.dims()[2];
        let na = self.anchors;
        let padf = pad.slice([0..b, nr..nr + k]).float(); // [B, K], 1 where no contact
        let anchors = if self.sorted_anchors {
            sorted_contact_anchors(contacts, padf, na)
        } else {
            // Soft pointers over the contacts (masked softmax over the set).
            let hc = h.slice([0..b, nr..nr + k]);
            let logits = self.pointer.forward(self.pointer_norm.forward(hc)).mul_scalar(POINTER_SHARPNESS) - padf.reshape([b, k, 1]).mul_scalar(1e9);
            let alpha = softmax(logits, 1).swap_dims(1, 2); // [B, A, K]
            alpha.matmul(contacts) // [B, A, 6]
        };
        Tensor::cat(vec![anchors.reshape([b, na * ANCHOR_FEATURES]), feats.reshape([b, nr * zd])], 1)
    }
}

/// [`AnchorMode::SortedContacts`]: `na` anchors from `contacts` [B, K, F]
/// (`padf` [B, K] is 1 where a slot holds no contact): the real contacts in
/// ascending world x, repeated cyclically to fill the `na` slots.
fn sorted_contact_anchors(contacts: Tensor<3>, padf: Tensor<2>, na: usize) -> Tensor<3> {
    let [b, k, f] = contacts.dims();
    let device = contacts.device();
    // Padded slots sort last (positions are scaled to a few units at most).
    let key = contacts.clone().slice([0..b, 0..k, 0..1]).reshape([b, k]) + padf.clone().mul_scalar(1e6);
    let order = key.argsort(1); // [B, K]
    let count = padf.neg().add_scalar(1.0).sum_dim(1).int().clamp_min(1); // [B, 1]
    let slots = Tensor::<1, Int>::arange(0..na as i64, &device).reshape([1, na]).expand([b, na]);
    let pick = slots.remainder(count.expand([b, na])); // [B, A]
    let index = order.gather(1, pick).reshape([b, na, 1]).expand([b, na, f]);
    contacts.gather(1, index)
}

impl SharedDecoder {
    /// The contact refinement applied after this decoder (see [`super::refine`]).
    pub fn refinement(&self) -> super::refine::Refinement {
        self.refinement
    }

    /// Anchors carried by z (its first `anchor_count() * ANCHOR_FEATURES` values).
    pub fn anchor_count(&self) -> usize {
        self.queries * self.anchors
    }

    /// `z` [B, Z] and the decoder's inputs at q_init; returns the residual
    /// q_init -> q_goal in the coordinates of `data::ResidualCoding` [B, out_dim].
    pub fn forward(&self, head: &BodyHead, z: Tensor<2>, inp: DecoderTensors) -> Tensor<2> {
        self.forward_with_assignment(head, z, inp).0
    }

    /// [`Self::forward`], and the per-anchor assignment's log-probabilities over
    /// the body tokens, [B, T, A] (None when `anchor_assignment_weight` is 0).
    pub fn forward_with_assignment(&self, head: &BodyHead, z: Tensor<2>, inp: DecoderTensors) -> (Tensor<2>, Option<Tensor<3>>) {
        let [b, _] = z.dims();
        let d = self.d_model;
        let na = self.queries * self.anchors;
        let queries = self.unpack.forward(z.clone()).reshape([b, self.queries, d]);
        let anchors = z.slice([0..b, 0..na * ANCHOR_FEATURES]).reshape([b, na, ANCHOR_FEATURES]);
        let ap = anchors.clone().slice([0..b, 0..na, 0..3]);
        let an = anchors.slice([0..b, 0..na, 3..6]);
        let [_, t, f] = inp.tokens.dims();
        let x = inp.tokens.clone().slice([0..b, 0..t, 0..3]);

        // Correspondence: body tokens attend over the anchors (+ a "no contact" slot).
        let x2 = x.clone().powi_scalar(2).sum_dim(2); // [B, T, 1]
        let p2 = ap.clone().powi_scalar(2).sum_dim(2).reshape([b, 1, na]);
        let xp = x.clone().matmul(ap.clone().swap_dims(1, 2)); // [B, T, A]
        let d2 = (x2 + p2 - xp.mul_scalar(2.0)).clamp_min(0.0);
        let inv_two_s2 = (self.log_sigma.val().mul_scalar(-2.0)).exp().mul_scalar(0.5).reshape([1, 1, 1]);
        let gain = self.normal_gain.val().reshape([1, 1, 1]);
        // Cosine between every token's normal and every anchor's (also the facing cost's input).
        let cos = inp.normals.clone().matmul(an.clone().swap_dims(1, 2));
        let agreement = cos.clone() * gain;
        let logits = d2.clone().neg() * inv_two_s2 + agreement.clone();
        let null = self.null_logit.val().reshape([1, 1, 1]).expand([b, t, 1]);
        // Per-anchor assignment (kinematic step only): each anchor over the tokens.
        let assign_logp = (self.assignment_weight > 0.0).then(|| {
            let l = if self.assignment_inv_two_s2 > 0.0 { d2.neg().mul_scalar(self.assignment_inv_two_s2) + agreement.clone() } else { logits.clone() };
            // Facing the wrong way costs facing * (1 - cos) / 2.
            let l = if self.assignment_facing_logit > 0.0 { l + (cos - 1.0).mul_scalar(0.5 * self.assignment_facing_logit) } else { l };
            let l = match &self.scorer {
                Some(s) => {
                    let body = inp.tokens_body.clone().slice([0..b, 0..t, 0..3]);
                    l + s.forward(x.clone(), inp.normals.clone(), body, ap.clone(), an.clone(), inp.base_rotation.clone())
                }
                None => l,
            };
            log_softmax(l, 1)
        });
        let assign = assign_logp.clone().map(|lp| lp.exp().mul_scalar(self.assignment_weight));
        let w = softmax(Tensor::cat(vec![logits, null], 2), 2).slice([0..b, 0..t, 0..na]);
        let mass = w.clone().sum_dim(2); // [B, T, 1]
        let disp_w = w.clone().matmul(ap.clone()) - x.clone() * mass.clone();
        let dir_w = w.matmul(an);
        let to_units = POSITION_SCALE_M / SD_TRANSLATION_M as f32;
        let disp_b = disp_w.matmul(inp.base_rotation.clone()).mul_scalar(to_units);
        // The assignment's weighted displacements (base frame, residual units) and masses.
        let assigned = assign.map(|v| {
            let mass_v = v.clone().sum_dim(2); // [B, T, 1]
            let disp_v = v.matmul(ap.clone()) - x.clone() * mass_v.clone();
            (disp_v.matmul(inp.base_rotation.clone()).mul_scalar(to_units), mass_v)
        });
        let dir_b = dir_w.matmul(inp.base_rotation);
        let geo = Tensor::cat(vec![disp_b.clone(), dir_b, mass.clone(), inp.tokens_body], 2);
        let geo = self.geo_hidden.forward(self.act.forward(self.geo_in.forward(geo)));
        let refine = self.step_refine.forward(geo.clone()); // [B, T, 4]
        let disp_step = disp_b.clone() + refine.clone().slice([0..b, 0..t, 0..3]);
        let mass_step = mass.clone() * (refine.slice([0..b, 0..t, 3..4]).exp());

        let ta = inp.attention_tokens.min(t);
        let pos = fourier(x.slice([0..b, 0..ta]), self.octaves);
        let memory = self.token_embed.forward(Tensor::cat(vec![pos, inp.tokens.slice([0..b, 0..ta, 3..f])], 2)) + geo.slice([0..b, 0..ta]);
        let attended = self.cross.forward(TransformerDecoderInput::new(queries, memory));
        let flat = attended.reshape([b, self.queries * d]);
        let q = head.q_in.forward(inp.q_norm);
        let h = self.act.forward(self.mlp_in.forward(Tensor::cat(vec![flat, q], 1)));
        let h = self.act.forward(self.mlp_hidden.forward(h));
        let out = head.q_out.forward(h);
        if self.cg_iterations == 0 {
            return (out, assign_logp);
        }
        // Kinematic step: the residual dx that best moves the body tokens by
        // their displacements, weighted by their attention mass:
        // (J^T M J + lambda I) dx = J^T M d, solved by a few conjugate-gradient
        // iterations (differentiable; J from FK at q_init, d and M learnt).
        let od = inp.jacobian.dims()[2];
        let jac = inp.jacobian;
        // Weighted least squares over the tokens: sum_t m_t |J_t dx - d_t|^2, plus, with
        // the assignment, sum_{t,a} v_ta |J_t dx - (anchor_a - x_t)|^2.
        let (rhs_disp, mass_total) = match assigned {
            None => (disp_step * mass_step.clone().expand([b, t, 3]), mass_step),
            Some((disp_v, mass_v)) => (disp_step * mass_step.clone().expand([b, t, 3]) + disp_v, mass_step + mass_v),
        };
        let m3 = mass_total.expand([b, t, 3]).reshape([b, t * 3, 1]);
        let d = rhs_disp.reshape([b, t * 3, 1]);
        let lambda = self.log_damping.val().exp().reshape([1, 1]);
        let jt = jac.clone().swap_dims(1, 2); // [B, od, 3T]
                                              // J^T M J once ([B, od, od]; od is at most the body's DOF), so that each
                                              // iteration is one small matmul instead of two over the 3T token rows.
        let normal = jt.clone().matmul(jac * m3.expand([b, t * 3, od]));
        let apply = |v: Tensor<2>| -> Tensor<2> {
            // (J^T M J + lambda) v for v [B, od]
            let r = normal.clone().matmul(v.clone().reshape([b, od, 1])).reshape([b, od]);
            r + v * lambda.clone()
        };
        let rhs = jt.clone().matmul(d).reshape([b, od]);
        let eps = 1e-6;
        let mut x = rhs.zeros_like();
        let mut r = rhs.clone();
        let mut p = rhs;
        let mut rr = r.clone().powi_scalar(2).sum_dim(1); // [B, 1]
        for _ in 0..self.cg_iterations {
            let ap = apply(p.clone());
            let alpha = rr.clone() / ((p.clone() * ap.clone()).sum_dim(1) + eps);
            x = x + p.clone() * alpha.clone();
            r = r - ap * alpha;
            let rr_new = r.clone().powi_scalar(2).sum_dim(1);
            let beta = rr_new.clone() / (rr + eps);
            p = r.clone() + p * beta;
            rr = rr_new;
        }
        (out + x * self.step_gain.val().reshape([1, 1]), assign_logp)
    }
}

impl LatentModel {
    pub fn encode(&self, contacts: Tensor<3>, pad: Tensor<2, Bool>) -> Tensor<2> {
        self.encoder.forward(contacts, pad)
    }

    pub fn decode(&self, body: usize, z: Tensor<2>, inputs: DecoderTensors) -> Tensor<2> {
        self.decoder.forward(&self.heads[body], z, inputs)
    }

    /// Parameter counts: (shared decoder, per-body projectors of body `e`, encoder).
    pub fn parameter_counts(&self, body: usize) -> (usize, usize, usize) {
        (self.decoder.num_params(), self.heads[body].num_params(), self.encoder.num_params())
    }
}

/// Contacts per example fed to psi.
pub const ENCODER_TOKENS: usize = K_MAX;

/// Gives every parameter an id from its position in the module tree. burn draws
/// parameter ids at random, and Adam's saved moments are keyed by id; stable
/// ids let a resumed run find its optimizer state again. Used by every
/// trained module of the crate (the policy's too), through [`with_stable_ids`].
pub(crate) struct StableIds(u64);

impl burn::module::ModuleMapper for StableIds {
    fn map_float<const D: usize>(&mut self, mut param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        self.0 += 1;
        param.id = burn::module::ParamId::from(self.0);
        param
    }
}

impl LatentModel {
    /// See [`StableIds`]; applied to every model the training builds.
    pub fn with_stable_ids(self) -> Self {
        with_stable_ids(self)
    }
}

/// `module` with parameter ids numbered by position in its module tree (see [`StableIds`]).
pub(crate) fn with_stable_ids<M: Module>(module: M) -> M {
    module.map(&mut StableIds(0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    /// The scorer's split hidden layer equals the layer on the concatenated
    /// per-pair features (what `scripts/torch_latent_reference.py` computes).
    #[test]
    fn the_split_scorer_equals_the_layer_on_concatenated_features() {
        let device = Device::flex();
        let (b, t, a, h) = (2, 5, 3, 4);
        let scorer = seeded_module(&device, 7, || AssignmentScorer {
            hidden: LinearConfig::new(SCORER_FEATURES, h).init(&device),
            out: LinearConfig::new(h, 1).init(&device),
        });
        let r = |dims: [usize; 3]| Tensor::<3>::random(dims, Distribution::Normal(0.0, 0.3), &device);
        let (x, normals, body, ap, an) = (r([b, t, 3]), r([b, t, 3]), r([b, t, 3]), r([b, a, 3]), r([b, a, 3]));
        // An orthonormal world-from-base rotation per example (the z axis turned by 0.3 / 1.1 rad).
        let rot_data: Vec<f32> = [0.3f32, 1.1].iter().flat_map(|&th| [th.cos(), -th.sin(), 0.0, th.sin(), th.cos(), 0.0, 0.0, 0.0, 1.0]).collect();
        let rot = Tensor::<3>::from_data(burn::tensor::TensorData::new(rot_data, [b, 3, 3]), &device);
        let split = scorer.forward(x.clone(), normals.clone(), body.clone(), ap.clone(), an.clone(), rot.clone());

        let to_units = POSITION_SCALE_M / SD_TRANSLATION_M as f32;
        let (xb, apb, anb, nb) = (x.matmul(rot.clone()), ap.matmul(rot.clone()), an.matmul(rot.clone()), normals.matmul(rot));
        let centred = apb.clone() - apb.clone().mean_dim(1);
        let offset = (apb.reshape([b, 1, a, 3]) - xb.reshape([b, t, 1, 3])).mul_scalar(to_units);
        let per_anchor = |v: Tensor<3>| v.reshape([b, 1, a, 3]).expand([b, t, a, 3]);
        let per_token = |v: Tensor<3>| v.reshape([b, t, 1, 3]).expand([b, t, a, 3]);
        let f = Tensor::cat(vec![offset, per_anchor(centred), per_anchor(anb), per_token(nb), per_token(body)], 3);
        let naive = scorer.out.forward(relu(scorer.hidden.forward(f))).reshape([b, t, a]);
        let diff = (split - naive).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-5, "split and concatenated scorers differ by {diff}");
    }
}
