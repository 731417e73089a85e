//! Training and evaluation batches for the latent space, synthesized on the
//! fly from each body's kinematics (the CPU recipes draw fresh pairs at every
//! step, so there is no epoch and no overfitting to a fixed set; example i of
//! body e at step s is the same whatever the thread count or an interruption).
//!
//! Normalisation: positions are divided by `POSITION_SCALE_M`; the decoder's
//! q_init input has the base translation divided by `POSITION_SCALE_M`, the 6D
//! rotation as is, and each joint mapped to [-1, 1] over its limits.
//!
//! The decoder's output is the residual from q_init to q_goal in the frame of
//! the base at q_init ("base frame"): for a floating base, the translation
//! R0^T (t_goal - t_init) and the rotation vector log(R0^T R_goal) (3 values,
//! where R0 = R_init), then the joint differences; each divided by the scale
//! of the q_init noise (appendix A.1.1: 5 mm, 5 degrees, 0.05 x the joint's
//! range), so metres and radians weigh alike in the loss. The loss is Eq. 5's
//! squared error on q_goal in these coordinates; [`ResidualCoding::apply`]
//! turns a prediction back into q_goal exactly.

use rayon::prelude::*;

use super::model::POSITION_SCALE_M;
use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::embodiment::model::Pose64;
use crate::embodiment::{rotation_from_6d, rotation_to_6d, BaseKind, Embodiment, FkPlan, FLOATING_BASE_DOF};
use crate::geometry::tokens::TOKEN_FEATURES;
use crate::geometry::{BodyTokens, Template};
use crate::synth::{Example, Sampler, Scratch, CONTACT_FEATURES, K_MAX, SD_JOINT_FRACTION_OF_RANGE, SD_ROTATION_DEG, SD_TRANSLATION_M};

/// Per-slot normalisation of one body's configuration.
#[derive(Debug, Clone)]
pub struct SlotNorm {
    pub centre: Vec<f64>,
    pub half_range: Vec<f64>,
}

impl SlotNorm {
    pub fn new(body: &Embodiment) -> SlotNorm {
        let m = &body.model;
        let mut centre = Vec::new();
        let mut half = Vec::new();
        for (s, slot) in m.layout.slots.iter().enumerate() {
            let floating = m.layout.base == BaseKind::Floating;
            if floating && s < 3 {
                centre.push(0.0);
                half.push(POSITION_SCALE_M as f64);
            } else if floating && s < FLOATING_BASE_DOF {
                centre.push(0.0);
                half.push(1.0);
            } else {
                let range = (slot.upper - slot.lower).max(1e-9);
                centre.push(0.5 * (slot.upper + slot.lower));
                half.push(0.5 * range);
            }
        }
        SlotNorm { centre, half_range: half }
    }

    pub fn normalise_into(&self, q: &[f64], out: &mut [f32]) {
        for i in 0..q.len() {
            out[i] = ((q[i] - self.centre[i]) / self.half_range[i]) as f32;
        }
    }
}

/// Values of a floating base's residual: translation (3) + rotation vector (3).
pub const BASE_RESIDUAL_DIM: usize = 6;

/// The decoder's output coordinates (see the module docs): residual from
/// q_init to q_goal in the base frame at q_init, in units of the q_init noise.
#[derive(Debug, Clone)]
pub struct ResidualCoding {
    pub floating: bool,
    /// Configuration slots.
    pub dof: usize,
    /// Unit of each output value (m, rad, or the joint's unit).
    pub unit: Vec<f64>,
    /// Limits of every configuration slot (the decoded q is clamped to the joint limits).
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl ResidualCoding {
    pub fn new(body: &Embodiment) -> ResidualCoding {
        let m = &body.model;
        let floating = m.layout.base == BaseKind::Floating;
        let mut unit = Vec::new();
        if floating {
            unit.extend([SD_TRANSLATION_M; 3]);
            unit.extend([SD_ROTATION_DEG.to_radians(); 3]);
        }
        for slot in m.layout.slots.iter().skip(m.layout.joint_offset()) {
            unit.push(SD_JOINT_FRACTION_OF_RANGE * (slot.upper - slot.lower).max(1e-9));
        }
        let lower = m.layout.slots.iter().map(|s| s.lower).collect();
        let upper = m.layout.slots.iter().map(|s| s.upper).collect();
        ResidualCoding { floating, dof: m.dof(), unit, lower, upper }
    }

    /// Output values per example.
    pub fn dim(&self) -> usize {
        self.unit.len()
    }

    fn joint_offset(&self) -> usize {
        if self.floating {
            FLOATING_BASE_DOF
        } else {
            0
        }
    }

    /// Base pose at `q` (rotation R0 and translation t0, world frame), identity for a fixed base.
    pub fn base_frame(&self, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
        if self.floating {
            (rotation_from_6d(&q[3..FLOATING_BASE_DOF]), Vector3::new(q[0], q[1], q[2]))
        } else {
            (Matrix3::identity(), Vector3::zeros())
        }
    }

    /// The target of one example: `(q_init, q_goal)` -> output values.
    pub fn encode(&self, q_init: &[f64], q_goal: &[f64], out: &mut [f32]) {
        let j0 = self.joint_offset();
        let mut o = 0;
        if self.floating {
            let (r0, t0) = self.base_frame(q_init);
            let (rg, tg) = self.base_frame(q_goal);
            let dt = r0.transpose() * (tg - t0);
            let w = Rotation3::from_matrix_unchecked(r0.transpose() * rg).scaled_axis();
            for k in 0..3 {
                out[k] = (dt[k] / self.unit[k]) as f32;
                out[3 + k] = (w[k] / self.unit[3 + k]) as f32;
            }
            o = BASE_RESIDUAL_DIM;
        }
        for s in j0..self.dof {
            out[o] = ((q_goal[s] - q_init[s]) / self.unit[o]) as f32;
            o += 1;
        }
    }

    /// q_goal from q_init and a predicted output; joints clamped to their limits.
    pub fn apply(&self, q_init: &[f64], pred: &[f32]) -> Vec<f64> {
        let mut q = q_init.to_vec();
        let j0 = self.joint_offset();
        let mut o = 0;
        if self.floating {
            let (r0, t0) = self.base_frame(q_init);
            let dt = Vector3::new(pred[0] as f64 * self.unit[0], pred[1] as f64 * self.unit[1], pred[2] as f64 * self.unit[2]);
            let w = Vector3::new(pred[3] as f64 * self.unit[3], pred[4] as f64 * self.unit[4], pred[5] as f64 * self.unit[5]);
            let t = t0 + r0 * dt;
            let r = r0 * Rotation3::new(w).matrix();
            q[..3].copy_from_slice(&[t.x, t.y, t.z]);
            q[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(&r));
            o = BASE_RESIDUAL_DIM;
        }
        for s in j0..self.dof {
            q[s] = (q_init[s] + pred[o] as f64 * self.unit[o]).clamp(self.lower[s], self.upper[s]);
            o += 1;
        }
        q
    }
}

/// Everything the latent stage needs about one body.
pub struct BodyData<'a> {
    pub body: &'a Embodiment,
    pub template: &'a Template,
    /// The decoder's body points (farthest-point order); the first
    /// `attention_tokens` are the body tokens of the cross-attention.
    pub tokens: BodyTokens,
    pub attention_tokens: usize,
    pub norm: SlotNorm,
    pub coding: ResidualCoding,
    pub sampler: Sampler<'a>,
    pub plan: FkPlan<f64>,
    /// Stream seed for this body's training examples.
    pub seed: u64,
    /// Pairs from this body's own task demonstrations, mixed into its training
    /// batches (the kinematics-sufficiency study, paper Sec. 4.4); empty for
    /// every recipe: the decoders train on synthesized pairs only.
    pub demo_pairs: Vec<Example>,
    /// The share of each training batch drawn from `demo_pairs` (when it is not empty).
    pub demo_fraction: f64,
}

/// Seed of body `name`'s example stream under the recipe seed (independent of the family's order).
pub fn body_seed(seed: u64, name: &str) -> u64 {
    // FNV-1a of the name, mixed with the seed.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Held-out examples come from another stream than training ones.
pub const EVAL_STREAM: u64 = 0x5EED_E7A1_0000_0000;
/// The stream that picks demonstration pairs for training batches.
const DEMO_STREAM: u64 = 0xDE30_5EED_0000_0000;

impl<'a> BodyData<'a> {
    /// `model` sets how many template points the decoder's correspondence uses
    /// (`geometry_tokens`); the body's own `tokens.count` how many of them
    /// (the first, farthest-point order) are the cross-attention's body tokens.
    pub fn new(body: &'a Embodiment, template: &'a Template, model: &super::model::ModelConfig, seed: u64) -> Self {
        let attention = body.spec.tokens.count;
        BodyData {
            body,
            template,
            tokens: BodyTokens::choose(template, attention.max(model.geometry_tokens).min(template.points.len())),
            attention_tokens: attention,
            norm: SlotNorm::new(body),
            coding: ResidualCoding::new(body),
            sampler: Sampler::new(&body.model, template),
            plan: body.model.fk_plan(),
            seed: body_seed(seed, &body.model.name),
            demo_pairs: Vec::new(),
            demo_fraction: 0.0,
        }
    }

    /// Rows of a training batch taken from `demo_pairs` out of `n`: none without
    /// pairs, else `demo_fraction` of the batch, at least one and at most `n`.
    pub fn demo_rows(&self, n: usize) -> usize {
        if self.demo_pairs.is_empty() || self.demo_fraction <= 0.0 {
            0
        } else {
            ((n as f64 * self.demo_fraction).round() as usize).clamp(1, n)
        }
    }

    /// The training batch of `step` (n rows): synthesized examples of the body's
    /// stream, the last [`Self::demo_rows`] of them replaced by demonstration
    /// pairs drawn uniformly (with replacement) from a per-step stream.
    pub fn training_batch(&self, step: u64, n: usize) -> Batch {
        self.training_batch_widened(step, n, None)
    }

    /// [`Self::training_batch`] with the first `fraction` of its synthesized rows
    /// widened by [`Self::widen_init`] (recipe `train.q_init_widening`; `None`: none).
    pub fn training_batch_widened(&self, step: u64, n: usize, widening: Option<&super::recipe::InitWidening>) -> Batch {
        let from_demos = self.demo_rows(n);
        let synthesized = n - from_demos;
        let mut examples = self.examples(self.seed, step * n as u64, synthesized);
        if let Some(w) = widening {
            let wide = ((synthesized as f64) * w.fraction).round() as usize;
            for e in examples.iter_mut().take(wide) {
                self.widen_init(e, w.scale);
            }
        }
        if from_demos > 0 {
            use rand::Rng;
            let mut rng = Sampler::rng(self.seed ^ DEMO_STREAM, step);
            examples.extend((0..from_demos).map(|_| self.demo_pairs[rng.random_range(0..self.demo_pairs.len())].clone()));
        }
        Batch::from_examples(self, examples)
    }

    /// Scales an example's q_init perturbation by `scale`: the base translation
    /// offset, the base rotation's angle (R_init = R_contact exp(scale w)), each
    /// joint's offset (clamped to its limits); q_goal = m q_contact + (1 - m) q_init again.
    pub fn widen_init(&self, e: &mut Example, scale: f64) {
        let layout = &self.body.model.layout;
        let (qc, qi) = (&e.q_contact, &mut e.q_init);
        let j0 = layout.joint_offset();
        if layout.base == BaseKind::Floating {
            for a in 0..3 {
                qi[a] = qc[a] + scale * (qi[a] - qc[a]);
            }
            let rc = Rotation3::from_matrix_unchecked(rotation_from_6d(&qc[3..FLOATING_BASE_DOF]));
            let ri = Rotation3::from_matrix_unchecked(rotation_from_6d(&qi[3..FLOATING_BASE_DOF]));
            let w = (rc.inverse() * ri).scaled_axis();
            let wide = rc * Rotation3::new(w * scale);
            qi[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(wide.matrix()));
        }
        for (s, slot) in layout.slots.iter().enumerate().skip(j0) {
            let v = qc[s] + scale * (qi[s] - qc[s]);
            qi[s] = if slot.lower.is_finite() && slot.upper.is_finite() { v.clamp(slot.lower, slot.upper) } else { v };
        }
        for s in 0..qi.len() {
            e.q_goal[s] = if e.mask[s] { qc[s] } else { qi[s] };
        }
    }

    pub fn dof(&self) -> usize {
        self.body.model.dof()
    }

    /// Shape of this body's projectors.
    pub fn head_shape(&self) -> super::model::HeadShape {
        super::model::HeadShape { dof: self.dof(), out_dim: self.coding.dim() }
    }

    /// The decoder's inputs at configuration `q` (one example's rows of [`DecoderInputs`]).
    pub fn decoder_inputs_into(&self, q: &[f64], poses: &mut Vec<Pose64>, out: DecoderRow<'_>) {
        let m = &self.body.model;
        poses.resize(self.plan.n_links(), Pose64::identity());
        self.plan.forward(q, poses);
        let skin = self.template.skin_state(m, q, poses);
        let (r0, t0) = self.coding.base_frame(q);
        let s = POSITION_SCALE_M as f64;
        for (i, (p, r)) in self.tokens.world(self.template, m, poses, skin.as_ref()).into_iter().enumerate() {
            let w = &mut out.tokens[i * TOKEN_FEATURES..(i + 1) * TOKEN_FEATURES];
            let r6 = rotation_to_6d(&r);
            for k in 0..3 {
                w[k] = (p[k] / s) as f32;
            }
            for k in 0..6 {
                w[3 + k] = r6[k] as f32;
            }
            let n = r.column(2);
            let g = &mut out.token_normals[i * 3..(i + 1) * 3];
            for k in 0..3 {
                g[k] = n[k] as f32;
            }
            let pb = r0.transpose() * (p.coords - t0);
            let rb = r0.transpose() * r;
            let b = &mut out.tokens_body[i * TOKEN_FEATURES..(i + 1) * TOKEN_FEATURES];
            let rb6 = rotation_to_6d(&rb);
            for k in 0..3 {
                b[k] = (pb[k] / s) as f32;
            }
            for k in 0..6 {
                b[3 + k] = rb6[k] as f32;
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                out.base_rotation[r * 3 + c] = r0[(r, c)] as f32;
            }
        }
        self.norm.normalise_into(q, out.q_init_norm);
        // Jacobian of the token positions: world rows and [`crate::ik`]'s unknowns
        // (dt world, dw base, joint slots) -> base rows and the residual coding.
        let j = crate::ik::point_jacobian(m, self.template, q, &self.tokens.indices, false);
        let od = self.coding.dim();
        let rt = r0.transpose();
        for i in 0..self.tokens.len() {
            for o in 0..od {
                let col = Vector3::new(j[(3 * i, o)], j[(3 * i + 1, o)], j[(3 * i + 2, o)]);
                // dt in the world frame = R0 dt_base, so that column becomes R0^T I R0 = I in the base frame.
                let base = if self.coding.floating && o < 3 {
                    Vector3::new(f64::from(u8::from(o == 0)), f64::from(u8::from(o == 1)), f64::from(u8::from(o == 2)))
                } else {
                    rt * col
                };
                for k in 0..3 {
                    out.jacobian[(3 * i + k) * od + o] = (base[k] * self.coding.unit[o] / SD_TRANSLATION_M) as f32;
                }
            }
        }
    }

    /// The decoder's inputs for a list of configurations.
    pub fn decoder_inputs(&self, qs: &[&[f64]]) -> DecoderInputs {
        let mut d = DecoderInputs::new(qs.len(), self.tokens.len(), self.dof(), self.coding.dim());
        d.attention_tokens = self.attention_tokens;
        let rows = d.rows_mut();
        if qs.len() == 1 {
            // One configuration (the runtime's case) on the calling thread: handing it to
            // rayon's pool and waiting would cost a thread wake-up and two context switches.
            let mut poses = Vec::new();
            for (row, q) in rows.into_iter().zip(qs) {
                self.decoder_inputs_into(q, &mut poses, row);
            }
        } else {
            rows.into_par_iter().zip(qs.par_iter()).for_each_init(Vec::new, |poses, (row, q)| self.decoder_inputs_into(q, poses, row));
        }
        d
    }

    /// Examples `start..start + n` of the stream `seed`, as a batch.
    pub fn batch(&self, seed: u64, start: u64, n: usize) -> Batch {
        Batch::from_examples(self, self.examples(seed, start, n))
    }

    /// Synthesized examples `start..start + n` of the stream `seed`.
    fn examples(&self, seed: u64, start: u64, n: usize) -> Vec<Example> {
        (0..n).into_par_iter().with_min_len(32).map_init(Scratch::default, |sc, i| self.sampler.example(seed, start + i as u64, sc)).collect()
    }
}

/// A batch in the networks' units, row-major f32.
pub struct Batch {
    pub n: usize,
    pub dof: usize,
    pub tokens_per_body: usize,
    /// [n, K_MAX, 6]
    pub contacts: Vec<f32>,
    /// [n, K_MAX], true where there is no contact.
    pub pad: Vec<bool>,
    /// The decoder's inputs at q_init.
    pub decoder: DecoderInputs,
    /// Values of [`ResidualCoding`] per example.
    pub out_dim: usize,
    /// [n, out_dim] the residual q_init -> q_goal, see [`ResidualCoding`].
    pub target: Vec<f32>,
    pub examples: Vec<Example>,
}

impl Batch {
    pub fn from_examples(data: &BodyData, examples: Vec<Example>) -> Batch {
        let n = examples.len();
        let dof = data.dof();
        let od = data.coding.dim();
        let mut b = Batch {
            n,
            dof,
            tokens_per_body: data.tokens.len(),
            contacts: vec![0.0; n * K_MAX * CONTACT_FEATURES],
            pad: vec![true; n * K_MAX],
            decoder: DecoderInputs { attention_tokens: data.attention_tokens, ..DecoderInputs::new(n, data.tokens.len(), dof, od) },
            out_dim: od,
            target: vec![0.0; n * od],
            examples: Vec::new(),
        };
        let cf = K_MAX * CONTACT_FEATURES;
        let rows = b.decoder.rows_mut();
        b.contacts
            .par_chunks_mut(cf)
            .zip(b.pad.par_chunks_mut(K_MAX))
            .zip(rows.into_par_iter())
            .zip(b.target.par_chunks_mut(od))
            .zip(examples.par_iter())
            .for_each_init(Vec::new, |poses, ((((c, p), row), tg), e)| {
                for j in 0..e.k {
                    for f in 0..CONTACT_FEATURES {
                        let v = e.contacts[j][f];
                        c[j * CONTACT_FEATURES + f] = if f < 3 { (v / POSITION_SCALE_M as f64) as f32 } else { v as f32 };
                    }
                    p[j] = false;
                }
                data.decoder_inputs_into(&e.q_init, poses, row);
                data.coding.encode(&e.q_init, &e.q_goal, tg);
            });
        b.examples = examples;
        b
    }

    /// Contact sets as given to psi, for an arbitrary list of (position, normal) sets in the world frame.
    pub fn contacts_only(sets: &[Vec<[f64; 6]>]) -> (Vec<f32>, Vec<bool>) {
        let mut c = vec![0.0f32; sets.len() * K_MAX * CONTACT_FEATURES];
        let mut p = vec![true; sets.len() * K_MAX];
        for (i, s) in sets.iter().enumerate() {
            for (j, ct) in s.iter().take(K_MAX).enumerate() {
                for f in 0..CONTACT_FEATURES {
                    c[(i * K_MAX + j) * CONTACT_FEATURES + f] = if f < 3 { (ct[f] / POSITION_SCALE_M as f64) as f32 } else { ct[f] as f32 };
                }
                p[i * K_MAX + j] = false;
            }
        }
        (c, p)
    }
}

/// The decoder's inputs for `n` configurations of one body, row-major f32.
#[derive(Debug, Clone)]
pub struct DecoderInputs {
    pub n: usize,
    pub tokens_per_body: usize,
    /// The first this many tokens are the cross-attention's body tokens.
    pub attention_tokens: usize,
    pub dof: usize,
    /// [n, T, TOKEN_FEATURES] body tokens in the world frame (position / `POSITION_SCALE_M`, 6D frame).
    pub tokens: Vec<f32>,
    /// [n, T, 3] outward surface normal at each token, world frame.
    pub token_normals: Vec<f32>,
    /// [n, T, TOKEN_FEATURES] body tokens in the base frame at q (same units).
    pub tokens_body: Vec<f32>,
    /// [n, 3, 3] rotation of the base frame, world from base, row-major.
    pub base_rotation: Vec<f32>,
    /// [n, dof] normalised q.
    pub q_init_norm: Vec<f32>,
    /// Values of the residual coding (see [`ResidualCoding`]).
    pub out_dim: usize,
    /// [n, T * 3, out_dim] Jacobian of the token positions (base frame, in
    /// units of the q_init translation noise) with respect to the residual
    /// coordinates at q (row 3 i + k: coordinate k of token i).
    pub jacobian: Vec<f32>,
}

/// One example's rows of [`DecoderInputs`].
pub struct DecoderRow<'a> {
    pub tokens: &'a mut [f32],
    pub token_normals: &'a mut [f32],
    pub tokens_body: &'a mut [f32],
    pub base_rotation: &'a mut [f32],
    pub q_init_norm: &'a mut [f32],
    pub jacobian: &'a mut [f32],
}

impl DecoderInputs {
    pub fn new(n: usize, t: usize, dof: usize, out_dim: usize) -> DecoderInputs {
        DecoderInputs {
            n,
            tokens_per_body: t,
            attention_tokens: t,
            dof,
            out_dim,
            jacobian: vec![0.0; n * t * 3 * out_dim],
            tokens: vec![0.0; n * t * TOKEN_FEATURES],
            token_normals: vec![0.0; n * t * 3],
            tokens_body: vec![0.0; n * t * TOKEN_FEATURES],
            base_rotation: vec![0.0; n * 9],
            q_init_norm: vec![0.0; n * dof],
        }
    }

    pub fn rows_mut(&mut self) -> Vec<DecoderRow<'_>> {
        let t = self.tokens_per_body;
        self.tokens
            .chunks_mut(t * TOKEN_FEATURES)
            .zip(self.token_normals.chunks_mut(t * 3))
            .zip(self.tokens_body.chunks_mut(t * TOKEN_FEATURES))
            .zip(self.base_rotation.chunks_mut(9))
            .zip(self.q_init_norm.chunks_mut(self.dof.max(1)))
            .zip(self.jacobian.chunks_mut((t * 3 * self.out_dim).max(1)))
            .map(|(((((tokens, token_normals), tokens_body), base_rotation), q_init_norm), jacobian)| DecoderRow {
                tokens,
                token_normals,
                tokens_body,
                base_rotation,
                q_init_norm,
                jacobian,
            })
            .collect()
    }
}

/// Body tokens per template point in an [`AssignmentTargets`] row.
pub const ASSIGNMENT_TARGET_TOKENS: usize = 4;

/// Where on the body each template point lies, in terms of the decoder's body
/// tokens: the soft targets of the assignment supervision
/// (`train.assignment_supervision`). For template point i: the
/// [`ASSIGNMENT_TARGET_TOKENS`] tokens of its own link nearest to it (any link's
/// if its link has none), weighted exp(-d^2 / 2 s^2) with s the nearest one's
/// distance (at least [`ASSIGNMENT_TARGET_MIN_SPREAD_M`]), normalised. Distances
/// are taken at the template's canonical configuration (rigid within a link).
#[derive(Debug, Clone)]
pub struct AssignmentTargets {
    per_point: Vec<Vec<(usize, f32)>>,
    tokens: usize,
}

/// Smallest spread of an [`AssignmentTargets`] row, metres (a point that is a token keeps some weight on its neighbours).
pub const ASSIGNMENT_TARGET_MIN_SPREAD_M: f64 = 0.002;

impl AssignmentTargets {
    pub fn new(template: &Template, tokens: &BodyTokens) -> AssignmentTargets {
        let pos = &template.canonical_positions;
        let per_point = (0..template.points.len())
            .map(|i| {
                let link = template.points[i].link;
                let dist = |&(_, j): &(usize, usize)| (pos[j] - pos[i]).norm();
                let mut cands: Vec<(usize, usize)> = tokens.indices.iter().copied().enumerate().filter(|&(_, j)| template.points[j].link == link).collect();
                if cands.is_empty() {
                    cands = tokens.indices.iter().copied().enumerate().collect();
                }
                cands.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
                cands.truncate(ASSIGNMENT_TARGET_TOKENS);
                let s = cands.first().map(dist).unwrap_or(0.0).max(ASSIGNMENT_TARGET_MIN_SPREAD_M);
                let w: Vec<f64> = cands.iter().map(|c| (-dist(c).powi(2) / (2.0 * s * s)).exp()).collect();
                let total: f64 = w.iter().sum();
                cands.iter().zip(w).map(|(&(t, _), w)| (t, (w / total) as f32)).collect()
            })
            .collect();
        AssignmentTargets { per_point, tokens: tokens.len() }
    }

    /// The targets of `batch`'s per-anchor assignment, [n, T, anchors] (the
    /// layout of `SharedDecoder::forward_with_assignment`'s log-probabilities),
    /// for `anchors` sorted-contact anchors (`model::AnchorMode::SortedContacts`:
    /// the contacts in ascending world x, cycled), and how many anchors carry one
    /// (an example without template indices, e.g. a demonstration pair, carries none).
    pub fn for_batch(&self, batch: &Batch, anchors: usize) -> (Vec<f32>, usize) {
        let t = self.tokens;
        let mut out = vec![0.0f32; batch.n * t * anchors];
        let mut supervised = 0;
        for (i, e) in batch.examples.iter().enumerate() {
            let k = e.k.min(K_MAX);
            if k == 0 || e.indices[..k].iter().any(|&ix| ix < 0 || ix as usize >= self.per_point.len()) {
                continue;
            }
            // The order of `model::sorted_contact_anchors`: psi's scaled x, ascending.
            let x = |j: usize| batch.contacts[(i * K_MAX + j) * CONTACT_FEATURES];
            let mut order: Vec<usize> = (0..k).collect();
            order.sort_by(|&a, &b| x(a).total_cmp(&x(b)));
            for a in 0..anchors {
                let point = e.indices[order[a % k]] as usize;
                for &(tok, w) in &self.per_point[point] {
                    out[(i * t + tok) * anchors + a] = w;
                }
                supervised += 1;
            }
        }
        (out, supervised)
    }
}
