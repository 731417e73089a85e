//! The decoder g^e for one (z, q) on the CPU without burn: the computation of
//! [`SharedDecoder::forward`] and the body's [`BodyHead`] for a batch of one,
//! on weights copied out of the model once.
//!
//! burn's flex backend spends most of a batch-of-one forward on the cost of
//! each operation (allocation, layout checks, dispatch), not on arithmetic:
//! the decoder is about 1.1 M multiply-adds for Wuji with 128 body tokens.
//! Here the products are plain loops over row-major slices that the compiler
//! vectorises, and nothing is allocated per operation beyond its output. The
//! runtime decodes with this ([`crate::plugin::runtime::RuntimeDecoder::decode`]);
//! training, batched evaluation and the references of `kite bench latent` and
//! `kite bench plugin` keep burn's forward. `tests/latent.rs` checks that the
//! two agree (to float rounding: the order of the sums differs).
//!
//! The products use fused multiply-adds where the CPU has them (detected at
//! run time, like burn's own matrix products), so two CPUs of different kinds
//! may round the last bits differently; on one machine the result is the same
//! on every call.

use burn::nn::{LayerNorm, Linear};

use super::data::DecoderInputs;
use super::model::{BodyHead, SharedDecoder, ANCHOR_FEATURES, POSITION_SCALE_M};
use crate::geometry::tokens::TOKEN_FEATURES;
use crate::synth::SD_TRANSLATION_M;

/// burn's `TransformerDecoderConfig` default `layer_norm_eps`, which the model keeps.
const LAYER_NORM_EPSILON: f32 = 1e-5;

/// The conjugate-gradient guard of [`SharedDecoder::forward`]'s kinematic step.
const CG_EPSILON: f32 = 1e-6;

fn values<const D: usize>(t: burn::tensor::Tensor<D>, what: &str) -> Result<Vec<f32>, String> {
    t.into_data().try_to_vec::<f32>().map_err(|e| format!("{what}: not f32 values ({e:?})"))
}

fn scalar(p: &burn::module::Param<burn::tensor::Tensor<1>>, what: &str) -> Result<f32, String> {
    values(p.val(), what)?.first().copied().ok_or_else(|| format!("{what}: empty"))
}

/// out [rows, n] += x [rows, k] w [k, n], all row-major. Blocks of output
/// columns (32, then 8) of two rows at a time are held in registers while the
/// k rows of w stream past, so w is read once per row pair and the output is
/// never reloaded; the last n mod 8 columns are plain loops. On x86-64 CPUs
/// with AVX2 and FMA (detected at run time) it is compiled for them with fused
/// multiply-adds; elsewhere for the baseline target.
fn matmul_acc(x: &[f32], w: &[f32], out: &mut [f32], k: usize, n: usize) {
    assert!(k > 0 && n > 0 && x.len().is_multiple_of(k) && w.len() == k * n && out.len() == x.len() / k * n, "matmul_acc: shapes disagree");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA, checked just above.
        return unsafe { matmul_acc_avx2(x, w, out, k, n) };
    }
    matmul_acc_rows::<false>(x, w, out, k, n)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matmul_acc_avx2(x: &[f32], w: &[f32], out: &mut [f32], k: usize, n: usize) {
    matmul_acc_rows::<true>(x, w, out, k, n)
}

/// f32 lanes of one AVX register.
const LANES: usize = 8;

#[inline(always)]
fn madd<const FUSED: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FUSED {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// Columns c0..c0 + C of the R rows `x` [R, k] into `out` [R, n].
#[inline(always)]
fn block<const R: usize, const C: usize, const FUSED: bool>(x: &[f32], w: &[f32], out: &mut [f32], k: usize, n: usize, c0: usize) {
    let mut acc = [[0.0f32; C]; R];
    for r in 0..R {
        acc[r].copy_from_slice(&out[r * n + c0..r * n + c0 + C]);
    }
    for kk in 0..k {
        let wr: &[f32; C] = w[kk * n + c0..kk * n + c0 + C].try_into().expect("C columns of w");
        for r in 0..R {
            let xv = x[r * k + kk];
            for j in 0..C {
                acc[r][j] = madd::<FUSED>(xv, wr[j], acc[r][j]);
            }
        }
    }
    for r in 0..R {
        out[r * n + c0..r * n + c0 + C].copy_from_slice(&acc[r]);
    }
}

#[inline(always)]
fn rows_of<const R: usize, const FUSED: bool>(x: &[f32], w: &[f32], out: &mut [f32], k: usize, n: usize) {
    let mut c0 = 0;
    while c0 + 4 * LANES <= n {
        block::<R, { 4 * LANES }, FUSED>(x, w, out, k, n, c0);
        c0 += 4 * LANES;
    }
    while c0 + LANES <= n {
        block::<R, LANES, FUSED>(x, w, out, k, n, c0);
        c0 += LANES;
    }
    if c0 < n {
        for r in 0..R {
            let rest = &mut out[r * n + c0..(r + 1) * n];
            for (kk, &xv) in x[r * k..(r + 1) * k].iter().enumerate() {
                for (o, &wv) in rest.iter_mut().zip(&w[kk * n + c0..(kk + 1) * n]) {
                    *o = madd::<FUSED>(xv, wv, *o);
                }
            }
        }
    }
}

#[inline(always)]
fn matmul_acc_rows<const FUSED: bool>(x: &[f32], w: &[f32], out: &mut [f32], k: usize, n: usize) {
    let pairs = x.len() / k / 2;
    for (xr, or) in x.chunks_exact(2 * k).zip(out.chunks_exact_mut(2 * n)) {
        rows_of::<2, FUSED>(xr, w, or, k, n);
    }
    if x.len() / k % 2 == 1 {
        rows_of::<1, FUSED>(&x[2 * pairs * k..], w, &mut out[2 * pairs * n..], k, n);
    }
}

/// The dot product of `a` and `b` in [`LANES`] x 4 partial sums (dispatched like [`matmul_acc`]).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "dot: lengths disagree");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA, checked just above.
        return unsafe { dot_avx2(a, b) };
    }
    dot_lanes::<false>(a, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_avx2(a: &[f32], b: &[f32]) -> f32 {
    dot_lanes::<true>(a, b)
}

#[inline(always)]
fn dot_lanes<const FUSED: bool>(a: &[f32], b: &[f32]) -> f32 {
    const W: usize = 4 * LANES;
    let mut acc = [0.0f32; W];
    for (ca, cb) in a.chunks_exact(W).zip(b.chunks_exact(W)) {
        for j in 0..W {
            acc[j] = madd::<FUSED>(ca[j], cb[j], acc[j]);
        }
    }
    let tail = a.len() / W * W;
    acc.iter().sum::<f32>() + a[tail..].iter().zip(&b[tail..]).map(|(x, y)| x * y).sum::<f32>()
}

/// A linear layer: weight [d_in, d_out] (burn's layout) with its columns
/// padded with zeros to a multiple of [`LANES`], and the bias padded likewise.
struct Dense {
    w: Vec<f32>,
    b: Vec<f32>,
    d_in: usize,
    d_out: usize,
    padded: usize,
}

impl Dense {
    fn of(l: &Linear, what: &str) -> Result<Dense, String> {
        let [d_in, d_out] = l.weight.val().dims();
        let padded = d_out.div_ceil(LANES) * LANES;
        let raw = values(l.weight.val(), what)?;
        let mut w = vec![0.0; d_in * padded];
        for (dst, src) in w.chunks_exact_mut(padded).zip(raw.chunks_exact(d_out)) {
            dst[..d_out].copy_from_slice(src);
        }
        let mut b = vec![0.0; padded];
        if let Some(bias) = &l.bias {
            b[..d_out].copy_from_slice(&values(bias.val(), what)?);
        }
        Ok(Dense { w, b, d_in, d_out, padded })
    }

    /// x [rows, d_in] -> [rows, d_out].
    fn apply(&self, x: &[f32], rows: usize) -> Vec<f32> {
        debug_assert_eq!(x.len(), rows * self.d_in);
        let mut out = self.b.repeat(rows);
        matmul_acc(x, &self.w, &mut out, self.d_in, self.padded);
        if self.padded != self.d_out {
            for r in 1..rows {
                out.copy_within(r * self.padded..r * self.padded + self.d_out, r * self.d_out);
            }
            out.truncate(rows * self.d_out);
        }
        out
    }
}

fn gelu(v: &mut [f32]) {
    for x in v {
        *x = 0.5 * *x * (1.0 + libm::erff(*x / std::f32::consts::SQRT_2));
    }
}

/// Softmax of `v` in place.
fn softmax(v: &mut [f32]) {
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for x in v.iter_mut() {
        *x = (*x - max).exp();
        sum += *x;
    }
    for x in v.iter_mut() {
        *x /= sum;
    }
}

struct Norm {
    gamma: Vec<f32>,
    beta: Option<Vec<f32>>,
}

impl Norm {
    fn of(n: &LayerNorm, what: &str) -> Result<Norm, String> {
        Ok(Norm { gamma: values(n.gamma.val(), what)?, beta: n.beta.as_ref().map(|b| values(b.val(), what)).transpose()? })
    }

    /// Each row of x [rows, d] normalised (biased variance), scaled and shifted.
    fn apply(&self, x: &[f32]) -> Vec<f32> {
        let d = self.gamma.len();
        let mut out = vec![0.0; x.len()];
        for (row, o) in x.chunks(d).zip(out.chunks_mut(d)) {
            let mean = row.iter().sum::<f32>() / d as f32;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
            let inv_std = 1.0 / (var + LAYER_NORM_EPSILON).sqrt();
            for i in 0..d {
                o[i] = (row[i] - mean) * inv_std * self.gamma[i] + self.beta.as_ref().map_or(0.0, |b| b[i]);
            }
        }
        out
    }
}

/// burn's multi-head attention without masks or dropout.
struct Attention {
    query: Dense,
    key: Dense,
    value: Dense,
    output: Dense,
    heads: usize,
}

impl Attention {
    fn of(a: &burn::nn::attention::MultiHeadAttention, what: &str) -> Result<Attention, String> {
        if a.quiet_softmax {
            return Err(format!("{what}: quiet softmax is not supported by the single-example decoder"));
        }
        Ok(Attention {
            query: Dense::of(&a.query, what)?,
            key: Dense::of(&a.key, what)?,
            value: Dense::of(&a.value, what)?,
            output: Dense::of(&a.output, what)?,
            heads: a.n_heads,
        })
    }

    /// `x` [nq, d] attends over `memory` [nk, d].
    fn apply(&self, x: &[f32], nq: usize, memory: &[f32], nk: usize) -> Vec<f32> {
        let d = self.query.d_out;
        let dk = d / self.heads;
        let q = self.query.apply(x, nq);
        let k = self.key.apply(memory, nk);
        let v = self.value.apply(memory, nk);
        let scale = (dk as f32).sqrt();
        // Keys transposed ([d, nk]), so that each head's scores are one product.
        let mut k_t = vec![0.0f32; d * nk];
        for (j, row) in k.chunks_exact(d).enumerate() {
            for (c, &v) in row.iter().enumerate() {
                k_t[c * nk + j] = v;
            }
        }
        let mut context = vec![0.0; nq * d];
        let mut w = vec![0.0; nk];
        let mut full = vec![0.0; d];
        for h in 0..self.heads {
            let o = h * dk;
            for i in 0..nq {
                w.fill(0.0);
                matmul_acc(&q[i * d + o..i * d + o + dk], &k_t[o * nk..(o + dk) * nk], &mut w, dk, nk);
                for s in w.iter_mut() {
                    *s /= scale;
                }
                softmax(&mut w);
                // The weighted values over all d columns, of which this head keeps its dk.
                full.fill(0.0);
                matmul_acc(&w, &v, &mut full, nk, d);
                context[i * d + o..i * d + o + dk].copy_from_slice(&full[o..o + dk]);
            }
        }
        self.output.apply(&context, nq)
    }
}

/// One pre-norm Transformer decoder layer (burn's `norm_first` order: norm_3
/// before self-attention, norm_1 before cross-attention, norm_2 before the
/// feed-forward block).
struct Layer {
    self_attn: Attention,
    cross_attn: Attention,
    ff_in: Dense,
    ff_out: Dense,
    norm_1: Norm,
    norm_2: Norm,
    norm_3: Norm,
}

/// The single-example decoder of one body (see the module docs).
pub struct DecoderKernel {
    octaves: usize,
    queries: usize,
    anchors: usize,
    d_model: usize,
    unpack: Dense,
    /// 1 / (2 sigma^2) of the correspondence, scaled position units.
    inv_two_s2: f32,
    normal_gain: f32,
    null_logit: f32,
    damping: f32,
    step_gain: f32,
    cg_iterations: usize,
    assignment_weight: f32,
    assignment_inv_two_s2: f32,
    assignment_facing_logit: f32,
    geo_in: Dense,
    geo_hidden: Dense,
    step_refine: Dense,
    token_embed: Dense,
    layers: Vec<Layer>,
    mlp_in: Dense,
    mlp_hidden: Dense,
    q_in: Dense,
    q_out: Dense,
}

impl DecoderKernel {
    /// The decoder `shared` with the projectors `head`, weights copied out.
    pub fn new(shared: &SharedDecoder, head: &BodyHead) -> Result<DecoderKernel, String> {
        let p = shared;
        if p.act.approximate {
            return Err("the single-example decoder supports the exact GELU only".into());
        }
        if !p.cross.norm_first {
            return Err("the single-example decoder supports the pre-norm (norm_first) Transformer decoder only".into());
        }
        let layers = p
            .cross
            .layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let what = format!("decoder layer {i}");
                match &l.pwff.activation {
                    burn::nn::activation::Activation::Gelu(g) if !g.approximate => {}
                    _ => return Err(format!("{what}: the single-example decoder supports a GELU feed-forward block only")),
                }
                Ok(Layer {
                    self_attn: Attention::of(&l.self_attn, &what)?,
                    cross_attn: Attention::of(&l.cross_attn, &what)?,
                    ff_in: Dense::of(&l.pwff.linear_inner, &what)?,
                    ff_out: Dense::of(&l.pwff.linear_outer, &what)?,
                    norm_1: Norm::of(&l.norm_1, &what)?,
                    norm_2: Norm::of(&l.norm_2, &what)?,
                    norm_3: Norm::of(&l.norm_3, &what)?,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let log_sigma = scalar(&p.log_sigma, "log_sigma")?;
        Ok(DecoderKernel {
            octaves: p.octaves,
            queries: p.queries,
            anchors: p.queries * p.anchors,
            d_model: p.d_model,
            unpack: Dense::of(&p.unpack, "unpack")?,
            inv_two_s2: (log_sigma * -2.0).exp() * 0.5,
            normal_gain: scalar(&p.normal_gain, "normal_gain")?,
            null_logit: scalar(&p.null_logit, "null_logit")?,
            damping: scalar(&p.log_damping, "log_damping")?.exp(),
            step_gain: scalar(&p.step_gain, "step_gain")?,
            cg_iterations: p.cg_iterations,
            assignment_weight: p.assignment_weight,
            assignment_inv_two_s2: p.assignment_inv_two_s2,
            assignment_facing_logit: p.assignment_facing_logit,
            geo_in: Dense::of(&p.geo_in, "geo_in")?,
            geo_hidden: Dense::of(&p.geo_hidden, "geo_hidden")?,
            step_refine: Dense::of(&p.step_refine, "step_refine")?,
            token_embed: Dense::of(&p.token_embed, "token_embed")?,
            layers,
            mlp_in: Dense::of(&p.mlp_in, "mlp_in")?,
            mlp_hidden: Dense::of(&p.mlp_hidden, "mlp_hidden")?,
            q_in: Dense::of(&head.q_in, "q_in")?,
            q_out: Dense::of(&head.q_out, "q_out")?,
        })
    }

    /// The residual q_init -> q_goal (coordinates of `data::ResidualCoding`)
    /// for `z` and the inputs of one configuration (`inp.n == 1`).
    pub fn forward(&self, z: &[f32], inp: &DecoderInputs) -> Vec<f32> {
        assert_eq!(inp.n, 1, "the single-example decoder takes one configuration");
        let (t, f, na, d) = (inp.tokens_per_body, TOKEN_FEATURES, self.anchors, self.d_model);
        let anchor = |a: usize| &z[a * ANCHOR_FEATURES..(a + 1) * ANCHOR_FEATURES];
        let x = |i: usize| &inp.tokens[i * f..i * f + 3];
        let dot3 = |a: &[f32], b: &[f32]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

        // Correspondence: body tokens over the anchors and the "no contact" slot.
        let mut d2 = vec![0.0f32; t * na];
        let mut agreement = vec![0.0f32; t * na];
        let mut facing = vec![0.0f32; t * na];
        for i in 0..t {
            let x2 = dot3(x(i), x(i));
            let n = &inp.token_normals[i * 3..i * 3 + 3];
            for a in 0..na {
                let (p, dir) = (&anchor(a)[0..3], &anchor(a)[3..6]);
                d2[i * na + a] = ((x2 + dot3(p, p)) - dot3(x(i), p) * 2.0).max(0.0);
                let cos = dot3(n, dir);
                agreement[i * na + a] = cos * self.normal_gain;
                facing[i * na + a] = (cos - 1.0) * (0.5 * self.assignment_facing_logit);
            }
        }
        let mut w = vec![0.0f32; t * (na + 1)];
        for i in 0..t {
            let row = &mut w[i * (na + 1)..(i + 1) * (na + 1)];
            for a in 0..na {
                row[a] = -d2[i * na + a] * self.inv_two_s2 + agreement[i * na + a];
            }
            row[na] = self.null_logit;
            softmax(row);
        }
        // Per-anchor assignment over the tokens (kinematic step only).
        let assign = (self.assignment_weight > 0.0).then(|| {
            let mut v = vec![0.0f32; t * na];
            let mut column = vec![0.0f32; t];
            for a in 0..na {
                for (i, c) in column.iter_mut().enumerate() {
                    let k = i * na + a;
                    *c = if self.assignment_inv_two_s2 > 0.0 {
                        -d2[k] * self.assignment_inv_two_s2 + agreement[k]
                    } else {
                        -d2[k] * self.inv_two_s2 + agreement[k]
                    } + facing[k];
                }
                softmax(&mut column);
                for (i, c) in column.iter().enumerate() {
                    v[i * na + a] = c * self.assignment_weight;
                }
            }
            v
        });

        let r0 = &inp.base_rotation[..9];
        // Row vector u [3] times R (row-major 3x3).
        let times_r = |u: [f32; 3]| -> [f32; 3] { std::array::from_fn(|j| u[0] * r0[j] + u[1] * r0[3 + j] + u[2] * r0[6 + j]) };
        let to_units = POSITION_SCALE_M / SD_TRANSLATION_M as f32;
        // Displacement of token i toward the anchors weighted by `wt` [na]
        // (base frame, residual units), and the weights' sum.
        let displacement = |i: usize, wt: &[f32]| -> ([f32; 3], f32) {
            let mut s = [0.0f32; 3];
            let mut mass = 0.0f32;
            for (a, &wa) in wt.iter().enumerate() {
                let p = anchor(a);
                mass += wa;
                for k in 0..3 {
                    s[k] += wa * p[k];
                }
            }
            let u = std::array::from_fn(|k| s[k] - x(i)[k] * mass);
            (times_r(u).map(|v| v * to_units), mass)
        };
        let mut geo_x = vec![0.0f32; t * (7 + f)];
        let mut mass = vec![0.0f32; t];
        let mut disp_b = vec![[0.0f32; 3]; t];
        for i in 0..t {
            let (db, m) = displacement(i, &w[i * (na + 1)..i * (na + 1) + na]);
            let mut dir = [0.0f32; 3];
            for a in 0..na {
                for k in 0..3 {
                    dir[k] += w[i * (na + 1) + a] * anchor(a)[3 + k];
                }
            }
            let dir_b = times_r(dir);
            let g = &mut geo_x[i * (7 + f)..(i + 1) * (7 + f)];
            g[0..3].copy_from_slice(&db);
            g[3..6].copy_from_slice(&dir_b);
            g[6] = m;
            g[7..].copy_from_slice(&inp.tokens_body[i * f..(i + 1) * f]);
            mass[i] = m;
            disp_b[i] = db;
        }
        let mut h = self.geo_in.apply(&geo_x, t);
        gelu(&mut h);
        let geo = self.geo_hidden.apply(&h, t); // [T, d]
        let refine = self.step_refine.apply(&geo, t); // [T, 4]

        // Memory: the first `attention_tokens` body tokens, embedded, plus their geometry.
        let ta = inp.attention_tokens.min(t);
        let oct = self.octaves;
        let width = 3 + 6 * oct + (f - 3);
        let mut mem_x = vec![0.0f32; ta * width];
        for i in 0..ta {
            let row = &mut mem_x[i * width..(i + 1) * width];
            row[0..3].copy_from_slice(x(i));
            for c in 0..3 {
                for k in 0..oct {
                    let arg = x(i)[c] * (std::f32::consts::PI * (1u32 << k) as f32);
                    row[3 + c * oct + k] = arg.sin();
                    row[3 + 3 * oct + c * oct + k] = arg.cos();
                }
            }
            row[3 + 6 * oct..].copy_from_slice(&inp.tokens[i * f + 3..(i + 1) * f]);
        }
        let mut memory = self.token_embed.apply(&mem_x, ta);
        for (m, g) in memory.iter_mut().zip(&geo[..ta * d]) {
            *m += g;
        }
        let nq = self.queries;
        let mut target = self.unpack.apply(z, 1); // [Q, d]
        for l in &self.layers {
            let normed = l.norm_3.apply(&target);
            let s = l.self_attn.apply(&normed, nq, &normed, nq);
            add(&mut target, &s);
            let c = l.cross_attn.apply(&l.norm_1.apply(&target), nq, &memory, ta);
            add(&mut target, &c);
            let mut hidden = l.ff_in.apply(&l.norm_2.apply(&target), nq);
            gelu(&mut hidden);
            add(&mut target, &l.ff_out.apply(&hidden, nq));
        }
        let mut flat = target;
        flat.extend(self.q_in.apply(&inp.q_init_norm[..inp.dof], 1));
        let mut h = self.mlp_in.apply(&flat, 1);
        gelu(&mut h);
        let mut h = self.mlp_hidden.apply(&h, 1);
        gelu(&mut h);
        let mut out = self.q_out.apply(&h, 1);
        if self.cg_iterations == 0 {
            return out;
        }

        // Kinematic step: (J^T M J + lambda I) dx = J^T M d by conjugate gradients.
        let od = inp.out_dim;
        let mut rhs_disp = vec![0.0f32; 3 * t];
        let mut m3 = vec![0.0f32; 3 * t];
        for i in 0..t {
            let r = &refine[i * 4..i * 4 + 4];
            let mass_step = mass[i] * r[3].exp();
            let (disp_v, mass_v) = match &assign {
                Some(v) => displacement(i, &v[i * na..(i + 1) * na]),
                None => ([0.0; 3], 0.0),
            };
            for k in 0..3 {
                rhs_disp[3 * i + k] = (disp_b[i][k] + r[k]) * mass_step + disp_v[k];
                m3[3 * i + k] = mass_step + mass_v;
            }
        }
        // Products with J [3T, od] and its transpose, never J^T M J itself: per
        // iteration J^T (M (J p)) costs 2 x 3T x od multiply-adds against
        // 3T x od^2 to form the normal matrix once.
        let jac = &inp.jacobian[..3 * t * od];
        let mut jac_t = vec![0.0f32; od * 3 * t];
        for (r, row) in jac.chunks_exact(od).enumerate() {
            for (o, &v) in row.iter().enumerate() {
                jac_t[o * 3 * t + r] = v;
            }
        }
        // J^T y as one dot product per row of J^T.
        let jt_times = |y: &[f32]| -> Vec<f32> { jac_t.chunks_exact(3 * t).map(|row| dot(row, y)).collect() };
        let rhs = jt_times(&rhs_disp);
        let mut jp = vec![0.0f32; 3 * t];
        let mut apply = |v: &[f32]| -> Vec<f32> {
            jp.fill(0.0);
            matmul_acc(v, &jac_t, &mut jp, od, 3 * t);
            for (j, m) in jp.iter_mut().zip(&m3) {
                *j *= m;
            }
            jt_times(&jp).iter().zip(v).map(|(a, b)| a + b * self.damping).collect()
        };
        let sum_sq = |v: &[f32]| v.iter().map(|a| a * a).sum::<f32>();
        let mut dx = vec![0.0f32; od];
        let mut r = rhs.clone();
        let mut p = rhs;
        let mut rr = sum_sq(&r);
        for _ in 0..self.cg_iterations {
            let ap = apply(&p);
            let alpha = rr / (p.iter().zip(&ap).map(|(a, b)| a * b).sum::<f32>() + CG_EPSILON);
            for o in 0..od {
                dx[o] += p[o] * alpha;
                r[o] -= ap[o] * alpha;
            }
            let rr_new = sum_sq(&r);
            let beta = rr_new / (rr + CG_EPSILON);
            for o in 0..od {
                p[o] = r[o] + p[o] * beta;
            }
            rr = rr_new;
        }
        for o in 0..od {
            out[o] += dx[o] * self.step_gain;
        }
        out
    }
}

fn add(a: &mut [f32], b: &[f32]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked products (both code paths, every remainder case) against the textbook triple loop.
    #[test]
    fn blocked_products_match_the_plain_definition() {
        let value = |i: usize| ((i * 7919 % 1000) as f32 - 500.0) / 250.0;
        for rows in [1, 2, 3, 5] {
            for k in [1, 5, 16, 40] {
                for n in [1, 7, 8, 26, 33, 64, 72] {
                    let x: Vec<f32> = (0..rows * k).map(value).collect();
                    let w: Vec<f32> = (0..k * n).map(|i| value(i + 13)).collect();
                    let start: Vec<f32> = (0..rows * n).map(|i| value(i + 29)).collect();
                    let mut want = start.clone();
                    for r in 0..rows {
                        for c in 0..n {
                            for j in 0..k {
                                want[r * n + c] += x[r * k + j] * w[j * n + c];
                            }
                        }
                    }
                    let mut plain = start.clone();
                    matmul_acc_rows::<false>(&x, &w, &mut plain, k, n);
                    let mut dispatched = start.clone();
                    matmul_acc(&x, &w, &mut dispatched, k, n);
                    for (name, got) in [("portable", &plain), ("dispatched", &dispatched)] {
                        for (g, e) in got.iter().zip(&want) {
                            assert!((g - e).abs() <= 1e-4 * (1.0 + e.abs()), "{name} rows {rows} k {k} n {n}: {g} vs {e}");
                        }
                    }
                    let d = dot(&x[..k], &w[..k]);
                    let e: f32 = x[..k].iter().zip(&w[..k]).map(|(a, b)| a * b).sum();
                    assert!((d - e).abs() <= 1e-4 * (1.0 + e.abs()), "dot k {k}: {d} vs {e}");
                }
            }
        }
    }
}
