//! Decoder evaluation on held-out synthesized pairs (a stream the training
//! never draws from), measured in the workspace and not only in joint space:
//!
//! - contact error: mean distance from each requested contact position to the
//!   body's contact-capable surface at the decoded q (mm; exact distance to
//!   the collision geometry, see [`SurfaceProbe`]). An intent asks for a
//!   contact, not for a particular body point (paper Sec. 3.2), and the
//!   decoder is never told which template point the synthesis picked, so this
//!   is the measure of whether the requested contact is realised;
//! - selected-point error: the stricter distance between FK(decoded q) at the
//!   template points the synthesis picked and the contacts (mm), and the angle
//!   between the normals there (degrees);
//! - joint-space error against q_goal (RMS over joint slots, radians or metres);
//! - motion of unmasked joints (mean |q - q_init| over joint slots with m = 0);
//!
//! each beside two references: q_init itself (doing nothing), and
//! damped-least-squares IK given the true point correspondence (an upper bound
//! the decoder does not get at run time), with the time per sample of each.
//!
//! The decoder is measured twice: one application q = g(z, q_init) (the
//! paper's form), and the iterated decoder the runtime commands by default,
//! q <- g(z, q) applied [`DEFAULT_DECODER_ITERATIONS`] times from q_init (the
//! body tokens recomputed by FK at each q).

use std::time::Instant;

use rayon::prelude::*;

use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::{Point3, Vector3};
use serde::Serialize;

use super::data::{Batch, BodyData, EVAL_STREAM};
use super::model::LatentModel;
use super::train::batch_tensors;
use crate::embodiment::model::Pose64;
use crate::geometry::surface::SurfaceProbe;
use crate::ik::{dls_ik, IkOptions};
use crate::synth::Example;

#[derive(Debug, Clone, Serialize, Default)]
pub struct Figures {
    /// Requested contact to the body's surface.
    pub contact_error_mm: f64,
    /// Requested contact to the template point the synthesis picked.
    pub selected_point_error_mm: f64,
    /// Requested contact to the nearest body point facing it (outward normal within
    /// [`crate::geometry::FACING_NORMAL_DEG`] of the contact's): a part that could realize it.
    pub facing_error_mm: f64,
    /// Share of requested contacts that no body point faces (left out of `facing_error_mm`), percent.
    pub unfaced_pct: f64,
    pub normal_error_deg: f64,
    pub joint_rmse: f64,
    pub unmasked_motion: f64,
    pub us_per_sample: f64,
}

/// Decoder applications per control step by default (the runtime's
/// `IteratedDecoder`): with the CPU-trained decoders one application leaves too
/// much of a moving source's contact error behind (Oracle Intent, 10 episodes,
/// an early default checkpoint with pointer anchors (2026-12-13): keyboard Wuji -> Wuji
/// 6/10 with 1, 8/10 with 2, 10/10 with 4; cube Robotiq -> Wuji 0/10, 2/10,
/// 4/10). The default recipe's decoder since 2026-12-17 (sorted-contact anchors,
/// each pulling the body tokens within about 1 cm, over 128 geometry tokens) moves
/// less per application and needs 8 (its held-out error is about the same with 4): Oracle cube Robotiq -> Wuji
/// 32% with 4 and 57% with 8, keyboard Wuji -> Robotiq+Stick 75% and 97%
/// (100 episodes each, measured 2026-12-17). 1 is the paper's form.
pub const DEFAULT_DECODER_ITERATIONS: usize = 8;

/// The bar a body's decoder must meet on held-out pairs: one application's
/// contact error at most this fraction of q_init's (the ratio every evaluation
/// prints; the onboard report gives the verdict).
pub const DECODER_RATIO_BAR: f64 = 0.5;

#[derive(Debug, Clone, Serialize)]
pub struct BodyEval {
    pub body: String,
    pub examples: usize,
    /// One application of the decoder (the paper's form).
    pub decoder: Figures,
    /// Applications in the iterated decoder measured in `iterated`.
    pub iterations: usize,
    /// The decoder applied `iterations` times from q_init (what the runtime commands).
    pub iterated: Figures,
    /// iterated contact error / q_init contact error.
    pub iterated_ratio_to_q_init: f64,
    pub q_init: Figures,
    pub ik: Figures,
    /// decoder contact error / q_init contact error.
    pub ratio_to_q_init: f64,
    /// The same for the selected-point error.
    pub selected_point_ratio: f64,
}

/// Decodes a batch: returns q for every example (f64, the body's layout).
pub fn decode_batch(model: &LatentModel, body: usize, data: &BodyData, batch: &Batch, device: &Device) -> Vec<Vec<f64>> {
    let (c, p, inputs, _) = batch_tensors(batch, device);
    let z = model.encode(c, p);
    let (r, na) = (model.decoder.refinement(), model.decoder.anchor_count());
    // z's values are read back only for the refinement.
    let zd = z.dims()[1];
    let zv: Vec<f32> = if r.iterations > 0 { z.clone().into_data().try_to_vec::<f32>().expect("f32 latents") } else { Vec::new() };
    let res = model.decode(body, z, inputs);
    let v: Vec<f32> = res.into_data().try_to_vec::<f32>().expect("f32 residuals");
    let od = batch.out_dim;
    let decoded = |(i, e): (usize, &Example)| data.coding.apply(&e.q_init, &v[i * od..(i + 1) * od]);
    if r.iterations == 0 {
        return batch.examples.iter().enumerate().map(decoded).collect();
    }
    batch
        .examples
        .par_iter()
        .enumerate()
        .map(|(i, e)| super::refine::refine(data, &super::refine::anchor_targets(&zv[i * zd..(i + 1) * zd], na), &decoded((i, e)), &r))
        .collect()
}

/// Encodes contact sets (world frame: position, normal) into z.
pub fn encode_sets(model: &LatentModel, sets: &[Vec<[f64; 6]>], device: &Device) -> Vec<Vec<f32>> {
    let (c, p) = Batch::contacts_only(sets);
    let n = sets.len();
    let c = Tensor::from_data(TensorData::new(c, [n, crate::synth::K_MAX, crate::synth::CONTACT_FEATURES]), device);
    let p = Tensor::from_data(TensorData::new(p, [n, crate::synth::K_MAX]), device);
    let z = model.encode(c, p);
    let zd = z.dims()[1];
    let v: Vec<f32> = z.into_data().try_to_vec::<f32>().expect("f32 latents");
    v.chunks(zd).map(<[f32]>::to_vec).collect()
}

fn figures(data: &BodyData, probe: &SurfaceProbe, examples: &[Example], qs: &[Vec<f64>]) -> Figures {
    let m = &data.body.model;
    let mut se = 0.0;
    let j0 = m.layout.joint_offset();
    let mut poses: Vec<Pose64> = vec![Pose64::identity(); data.plan.n_links()];
    let (mut ce, mut ne, mut npts) = (0.0, 0.0, 0usize);
    let (mut fe, mut nf) = (0.0, 0usize);
    let (mut jse, mut jn) = (0.0, 0usize);
    let (mut um, mut un) = (0.0, 0usize);
    for (e, q) in examples.iter().zip(qs) {
        data.plan.forward(q, &mut poses);
        let skin = data.template.skin_state(m, q, &poses);
        let (all, all_n) = data.template.world_all(m, q, &poses);
        let skinned: &[Point3<f64>] = if probe.is_skinned() { &all } else { &[] };
        for j in 0..e.k {
            let (x, n) = data.template.world_point(m, &poses, skin.as_ref(), e.indices[j] as usize);
            let c = &e.contacts[j];
            let cp = Point3::new(c[0], c[1], c[2]);
            ce += (x - cp).norm();
            se += probe.distance(&cp, &poses, skinned);
            let cn = Vector3::new(c[3], c[4], c[5]);
            if let Some(d) = crate::geometry::facing_distance(&all, &all_n, &cp, &cn) {
                fe += d;
                nf += 1;
            }
            ne += n.normalize().dot(&cn).clamp(-1.0, 1.0).acos();
            npts += 1;
        }
        for s in j0..q.len() {
            jse += (q[s] - e.q_goal[s]).powi(2);
            jn += 1;
            if !e.mask[s] {
                um += (q[s] - e.q_init[s]).abs();
                un += 1;
            }
        }
    }
    Figures {
        contact_error_mm: 1e3 * se / npts.max(1) as f64,
        selected_point_error_mm: 1e3 * ce / npts.max(1) as f64,
        facing_error_mm: 1e3 * fe / nf.max(1) as f64,
        unfaced_pct: 100.0 * (npts - nf) as f64 / npts.max(1) as f64,
        normal_error_deg: (ne / npts.max(1) as f64).to_degrees(),
        joint_rmse: (jse / jn.max(1) as f64).sqrt(),
        unmasked_motion: um / un.max(1) as f64,
        us_per_sample: 0.0,
    }
}

/// Evaluates body `index` of the family on `n` held-out pairs; IK on the first
/// `n_ik` of them; the iterated decoder with `iterations` applications.
pub fn evaluate(model: &LatentModel, index: usize, data: &BodyData, n: usize, n_ik: usize, iterations: usize, device: &Device) -> BodyEval {
    let batch = data.batch(held_out_seed(data), 0, n);
    evaluate_examples(model, index, data, batch.examples, n_ik, iterations, device)
}

/// q <- g(z, q), `applications` times, from `starts` (one q per example; the
/// examples' own q_init when None).
pub fn decode_iterated(
    model: &LatentModel,
    index: usize,
    data: &BodyData,
    examples: &[Example],
    starts: Option<&[Vec<f64>]>,
    applications: usize,
    device: &Device,
) -> Vec<Vec<f64>> {
    const CHUNK: usize = 256;
    let mut qs: Option<Vec<Vec<f64>>> = starts.map(<[_]>::to_vec);
    for _ in 0..applications {
        let mut next = Vec::with_capacity(examples.len());
        for (c, chunk) in examples.chunks(CHUNK).enumerate() {
            let from: Vec<Example> = match &qs {
                None => chunk.to_vec(),
                Some(q) => chunk.iter().zip(&q[c * CHUNK..]).map(|(e, q)| Example { q_init: q.clone(), ..e.clone() }).collect(),
            };
            next.extend(decode_batch(model, index, data, &Batch::from_examples(data, from), device));
        }
        qs = Some(next);
    }
    qs.unwrap_or_else(|| examples.iter().map(|e| e.q_init.clone()).collect())
}

/// The stream the held-out pairs of a body come from (never drawn by training).
pub fn held_out_seed(data: &BodyData) -> u64 {
    data.seed ^ EVAL_STREAM
}

/// Evaluates body `index` on given examples; IK on the first `n_ik`; the
/// iterated decoder with `iterations` applications.
pub fn evaluate_examples(
    model: &LatentModel,
    index: usize,
    data: &BodyData,
    examples: Vec<Example>,
    n_ik: usize,
    iterations: usize,
    device: &Device,
) -> BodyEval {
    let n = examples.len();
    let t = Instant::now();
    let qs = decode_iterated(model, index, data, &examples, None, 1, device);
    let dec_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
    let probe = SurfaceProbe::new(data.body);
    let mut decoder = figures(data, &probe, &examples, &qs);
    decoder.us_per_sample = dec_us;
    // The iterated decoder continues from the single application's output.
    let iterations = iterations.max(1);
    let t = Instant::now();
    let qs_iterated = decode_iterated(model, index, data, &examples, Some(&qs), iterations - 1, device);
    let it_us = dec_us + t.elapsed().as_secs_f64() * 1e6 / n as f64;
    let mut iterated = figures(data, &probe, &examples, &qs_iterated);
    iterated.us_per_sample = it_us;
    let init: Vec<Vec<f64>> = examples.iter().map(|e| e.q_init.clone()).collect();
    let q_init = figures(data, &probe, &examples, &init);
    let n_ik = n_ik.min(n);
    let t = Instant::now();
    let ik_q: Vec<Vec<f64>> = examples[..n_ik]
        .iter()
        .map(|e| {
            let idx: Vec<usize> = e.indices[..e.k].iter().map(|&i| i as usize).collect();
            let targets: Vec<Point3<f64>> = e.contacts[..e.k].iter().map(|c| Point3::new(c[0], c[1], c[2])).collect();
            dls_ik(&data.body.model, data.template, &e.q_init, &idx, &targets, &IkOptions::default()).q
        })
        .collect();
    let ik_us = t.elapsed().as_secs_f64() * 1e6 / n_ik.max(1) as f64;
    let mut ik = figures(data, &probe, &examples[..n_ik], &ik_q);
    ik.us_per_sample = ik_us;
    BodyEval {
        body: data.body.model.name.clone(),
        examples: n,
        ratio_to_q_init: decoder.contact_error_mm / q_init.contact_error_mm,
        iterated_ratio_to_q_init: iterated.contact_error_mm / q_init.contact_error_mm,
        iterations,
        iterated,
        selected_point_ratio: decoder.selected_point_error_mm / q_init.selected_point_error_mm,
        decoder,
        q_init,
        ik,
    }
}

impl BodyEval {
    /// Whether one application of the decoder meets [`DECODER_RATIO_BAR`].
    pub fn meets_bar(&self) -> bool {
        self.ratio_to_q_init.is_finite() && self.ratio_to_q_init <= DECODER_RATIO_BAR
    }
}
