//! Training of pi: the diffusion loss (MSE between the network's output and
//! the clean chunk, `prediction_type: sample`) over training windows, AdamW
//! with linear warm-up and cosine decay, EMA weights after every step.
//!
//! Checkpoint (the output directory itself):
//! - `ema.safetensors`: the EMA weights, used for inference;
//! - `model.safetensors`, `optimizer.bin`: the raw weights and AdamW's state, for resuming;
//! - `policy.json` ([`PolicyInfo`]): format version, [`PolicyMeta`], the recipe, the
//!   normalisers, the step, and the SHA-256 of both weight files;
//! - `metrics.jsonl`: step, learning rate, mean loss, elapsed seconds.
//!
//! Every file is written to a temp name and renamed; `policy.json` goes last,
//! so an interrupted save leaves the previous checkpoint whole. The weight
//! files are byte-reproducible: the initialisation is seeded, every batch is
//! a pure function of (seed, step) (see [`super::data`]), and the safetensors
//! carry one fixed metadata entry. [`resume`] continues an interrupted run
//! to the same weights as an uninterrupted one.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::data::{Batch, Dataset, Normalisers};
use super::ddim::Ddim;
use super::ema::Ema;
use super::infer::Policy;
use super::model::PolicyNet;
use super::recipe::{DeviceKind, PolicyRecipe};
use super::{PolicyEpisode, PolicyError, PolicyMeta};
use crate::io::write_atomic;
use crate::latent::model::with_stable_ids;

/// Version of the checkpoint layout ([`PolicyInfo`] and the weight files).
pub const CHECKPOINT_FORMAT: u32 = 1;
pub const EMA_FILE: &str = "ema.safetensors";
pub const MODEL_FILE: &str = "model.safetensors";
pub const OPTIMIZER_FILE: &str = "optimizer.bin";
pub const INFO_FILE: &str = "policy.json";
pub const METRICS_FILE: &str = "metrics.jsonl";
/// The one metadata entry of the weight files (burn's default metadata is a hash map, whose order varies).
const WEIGHTS_METADATA: (&str, &str) = ("kite", "policy");

/// `policy.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyInfo {
    pub format: u32,
    pub meta: PolicyMeta,
    pub recipe: PolicyRecipe,
    pub norm: Normalisers,
    /// Optimiser steps done, of `total_steps`.
    pub step: u64,
    pub total_steps: u64,
    /// Training windows in the dataset.
    pub windows: usize,
    /// EMA updates applied (diffusers' `optimization_step`).
    pub ema_step: u64,
    /// SHA-256 (hex) of `ema.safetensors` and `model.safetensors`.
    pub ema_sha256: String,
    pub model_sha256: String,
    /// Mean loss over the last logged steps (None if not finite).
    pub last_loss: Option<f64>,
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MetricsLine {
    pub step: u64,
    pub lr: f64,
    pub loss: f64,
    pub elapsed_s: f64,
}

#[derive(Debug, Clone)]
pub struct TrainReport {
    /// Steps of the whole run, and the ones this call took.
    pub total_steps: u64,
    pub steps_run: u64,
    pub seconds: f64,
    pub steps_per_s: f64,
    /// Mean loss over the last logged window of steps.
    pub final_loss: f64,
    pub windows: usize,
    pub out_dir: PathBuf,
    pub resumed_from: Option<u64>,
}

pub(crate) fn device(kind: DeviceKind) -> Result<Device, PolicyError> {
    crate::latent::train::device(kind).map_err(|e| PolicyError::Recipe(e.to_string()))
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn ck(path: &Path, m: impl std::fmt::Display) -> PolicyError {
    PolicyError::Checkpoint(format!("{}: {m}", path.display()))
}

/// The safetensors bytes of a module (fixed metadata, so reproducible).
fn weight_bytes<M: ModuleSnapshot>(m: &M, what: &Path) -> Result<Vec<u8>, PolicyError> {
    let mut store = SafetensorsStore::from_bytes(None).clear_metadata().metadata(WEIGHTS_METADATA.0, WEIGHTS_METADATA.1);
    m.save_into(&mut store).map_err(|e| ck(what, format!("cannot serialise the weights: {e}")))?;
    store.get_bytes().map_err(|e| ck(what, format!("cannot serialise the weights: {e}")))
}

/// Reads `file` of `dir`, checks its SHA-256 against `want`, and loads it into `model`.
pub(crate) fn load_weights<M: ModuleSnapshot>(dir: &Path, file: &str, want_sha: &str, mut model: M) -> Result<M, PolicyError> {
    let p = dir.join(file);
    let bytes = std::fs::read(&p).map_err(|e| ck(&p, format!("cannot read: {e}")))?;
    let got = sha256_hex(&bytes);
    if got != want_sha {
        return Err(ck(
            &p,
            format!(
                "content hash {} does not match the {} recorded in {INFO_FILE} (corrupt, or from another run)",
                &got[..12],
                &want_sha[..want_sha.len().min(12)]
            ),
        ));
    }
    if safetensors::SafeTensors::deserialize(&bytes).is_err() {
        return Err(ck(&p, "corrupted (not a valid safetensors file)"));
    }
    let mut store = SafetensorsStore::from_bytes(Some(bytes));
    let res = model.load_from(&mut store).map_err(|e| ck(&p, format!("cannot load the weights: {e}")))?;
    if !res.errors.is_empty() {
        return Err(ck(&p, format!("{} tensor(s) do not fit this architecture (first: {:?})", res.errors.len(), res.errors[0])));
    }
    if !res.missing.is_empty() {
        return Err(ck(&p, format!("{} tensor(s) missing (first: {})", res.missing.len(), res.missing[0].0)));
    }
    Ok(model)
}

/// Reads and checks `policy.json` of a checkpoint directory.
pub fn read_info(dir: &Path) -> Result<PolicyInfo, PolicyError> {
    let p = dir.join(INFO_FILE);
    let text = std::fs::read_to_string(&p).map_err(|e| ck(&p, format!("cannot read (is {} a policy checkpoint?): {e}", dir.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| ck(&p, format!("not JSON: {e}")))?;
    match v.get("format").and_then(|f| f.as_u64()) {
        Some(f) if f == CHECKPOINT_FORMAT as u64 => {}
        Some(f) => return Err(ck(&p, format!("policy checkpoint format {f}; this KITE reads format {CHECKPOINT_FORMAT}"))),
        None => return Err(ck(&p, "no `format` field; not a KITE policy checkpoint")),
    }
    let info: PolicyInfo = serde_json::from_value(v).map_err(|e| ck(&p, format!("not a KITE policy checkpoint: {e}")))?;
    info.recipe.validate().map_err(|m| ck(&p, format!("recipe: {m}")))?;
    info.meta.validate().map_err(|e| ck(&p, e))?;
    if info.norm.target.dim() != info.meta.target_dim || info.norm.cloud.dim() != 3 || !info.norm.target.is_finite() || !info.norm.cloud.is_finite() {
        return Err(ck(&p, format!("the normalisers do not fit target_dim {} and 3-D points, or are not finite", info.meta.target_dim)));
    }
    Ok(info)
}

/// Uploads a batch's clouds, noised chunks and regression targets.
fn upload(b: &Batch, recipe: &PolicyRecipe, d: usize, dev: &Device) -> [Tensor<3>; 3] {
    let (n, no, h, p) = (b.n, recipe.n_obs_steps, recipe.horizon, recipe.num_points);
    [
        Tensor::from_data(TensorData::new(b.clouds.clone(), [n * no, p, 3]), dev),
        Tensor::from_data(TensorData::new(b.noisy.clone(), [n, h, d]), dev),
        Tensor::from_data(TensorData::new(b.target.clone(), [n, h, d]), dev),
    ]
}

/// How training starts.
pub(crate) enum Start {
    Fresh,
    Resume,
}

/// Trains pi on `episodes`; the checkpoint goes to `out_dir` (see the module docs).
/// `progress` gets (step done, total steps, loss of that step).
pub fn train(
    episodes: &[PolicyEpisode],
    recipe: &PolicyRecipe,
    meta: PolicyMeta,
    out_dir: &Path,
    progress: &mut dyn FnMut(usize, usize, f32),
) -> Result<TrainReport, PolicyError> {
    train_policy(episodes, recipe, meta, out_dir, progress).map(|(_, r)| r)
}

/// [`train`], also returning the trained policy (EMA weights) in memory.
pub fn train_policy(
    episodes: &[PolicyEpisode],
    recipe: &PolicyRecipe,
    meta: PolicyMeta,
    out_dir: &Path,
    progress: &mut dyn FnMut(usize, usize, f32),
) -> Result<(Policy, TrainReport), PolicyError> {
    run(episodes, recipe, meta, out_dir, Start::Fresh, None, progress)
}

/// Continues an interrupted [`train`] from the checkpoint in `out_dir` (same
/// episodes, recipe and meta; refused otherwise) to the weights an
/// uninterrupted run gives.
pub fn resume(
    episodes: &[PolicyEpisode],
    recipe: &PolicyRecipe,
    meta: PolicyMeta,
    out_dir: &Path,
    progress: &mut dyn FnMut(usize, usize, f32),
) -> Result<(Policy, TrainReport), PolicyError> {
    run(episodes, recipe, meta, out_dir, Start::Resume, None, progress)
}

/// The training loop; `stop_at` ends it early after that many steps (as an
/// interruption would: only the last periodic checkpoint is kept), for tests.
pub(crate) fn run(
    episodes: &[PolicyEpisode],
    recipe: &PolicyRecipe,
    meta: PolicyMeta,
    out_dir: &Path,
    start: Start,
    stop_at: Option<u64>,
    progress: &mut dyn FnMut(usize, usize, f32),
) -> Result<(Policy, TrainReport), PolicyError> {
    recipe.validate().map_err(|m| PolicyError::Recipe(format!("recipe `{}`: {m}", recipe.name)))?;
    meta.validate()?;
    let d = meta.target_dim;
    let data = Dataset::new(episodes, recipe, d)?;
    let total = recipe.total_steps(data.windows.len());
    let ddim = Ddim::new(&recipe.diffusion);
    let t = &recipe.train;

    let dev = device(recipe.device)?.autodiff();
    let mut model = with_stable_ids(PolicyNet::new_seeded(recipe, d, recipe.seed, &dev));
    let dsed = model.step_embed_dim();
    let mut optimizer = AdamWConfig::new()
        .with_beta_1(t.betas[0] as f32)
        .with_beta_2(t.betas[1] as f32)
        .with_epsilon(t.eps as f32)
        .with_weight_decay(t.weight_decay as f32)
        .init();
    let mut ema = Ema::new(&model, t.ema.clone());
    std::fs::create_dir_all(out_dir).map_err(|e| ck(out_dir, format!("cannot create: {e}")))?;
    // Held to the end: a second training into this directory is refused, not interleaved.
    let _lock = crate::io::DirLock::acquire(out_dir)?;
    let metrics_path = out_dir.join(METRICS_FILE);
    let mut first = 0u64;
    let mut resumed_from = None;
    match start {
        Start::Fresh => {
            let _ = std::fs::remove_file(&metrics_path);
        }
        Start::Resume => {
            let info = read_info(out_dir)?;
            if info.meta != meta || info.recipe != *recipe || info.windows != data.windows.len() || info.norm != data.norm {
                return Err(ck(out_dir, "the checkpoint was trained with another recipe, metadata or dataset; start a fresh training instead"));
            }
            model = with_stable_ids(load_weights(out_dir, MODEL_FILE, &info.model_sha256, model)?);
            let ema_model = load_weights(out_dir, EMA_FILE, &info.ema_sha256, ema.model.clone())?;
            ema = Ema::resume(ema_model, info.ema_step, t.ema.clone());
            let op = out_dir.join(OPTIMIZER_FILE);
            let ob = std::fs::read(&op).map_err(|e| ck(&op, format!("cannot read: {e}")))?;
            optimizer = optimizer.from_bytes(burn::tensor::Bytes::from_bytes_vec(ob)).map_err(|e| ck(&op, format!("not this run's optimizer state: {e:?}")))?;
            first = info.step;
            resumed_from = Some(info.step);
            crate::latent::train::truncate_metrics(&metrics_path, info.step);
        }
    }

    let t0 = Instant::now();
    let mut window = (0.0f64, 0u64);
    let mut last_loss = f64::NAN;
    let mut metrics = String::new();
    let end = stop_at.unwrap_or(total).min(total);
    for step in first..end {
        let lr = recipe.lr_at(step, total);
        let b = data.batch(recipe, &ddim, dsed, step);
        let [clouds, noisy, target] = upload(&b, recipe, d, &dev);
        let prev = Tensor::<2>::from_data(TensorData::new(b.prev.clone(), [b.n * recipe.n_obs_steps, d]), &dev);
        let sf = Tensor::<2>::from_data(TensorData::new(b.step_features.clone(), [b.n, dsed]), &dev);
        let cond = model.condition(clouds, prev);
        let pred = model.denoise(noisy, sf, cond);
        let loss = (pred - target).powi_scalar(2).mean();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let lv = loss.into_scalar::<f32>();
        if !lv.is_finite() {
            return Err(PolicyError::Data(format!("training diverged at step {step}: the loss is {lv}; lower train.lr or check the targets")));
        }
        model = optimizer.step(lr, model, grads);
        ema.update(&model);
        window.0 += lv as f64;
        window.1 += 1;
        let done = step + 1;
        progress(done as usize, total as usize, lv);
        if done % t.log_every == 0 || done == total {
            last_loss = window.0 / window.1 as f64;
            window = (0.0, 0);
            let line = MetricsLine { step: done, lr, loss: last_loss, elapsed_s: t0.elapsed().as_secs_f64() };
            metrics.push_str(&serde_json::to_string(&line).map_err(|e| ck(&metrics_path, e))?);
            metrics.push('\n');
        }
        if done % t.checkpoint_every == 0 || done == total {
            crate::io::append_text(&metrics_path, &metrics).map_err(|e| ck(&metrics_path, e))?;
            metrics.clear();
            let info_loss = if window.1 > 0 { window.0 / window.1 as f64 } else { last_loss };
            save(out_dir, &meta, recipe, &data, done, total, &model, &ema, &optimizer, info_loss)?;
        }
    }
    let seconds = t0.elapsed().as_secs_f64();
    let steps_run = end.saturating_sub(first);
    let info = read_info(out_dir)?;
    let policy = Policy::from_parts(ema.model, info, device(recipe.device)?)?;
    let report = TrainReport {
        total_steps: total,
        steps_run,
        seconds,
        steps_per_s: steps_run as f64 / seconds.max(f64::MIN_POSITIVE),
        final_loss: last_loss,
        windows: data.windows.len(),
        out_dir: out_dir.to_path_buf(),
        resumed_from,
    };
    Ok((policy, report))
}

#[allow(clippy::too_many_arguments)]
fn save(
    out: &Path,
    meta: &PolicyMeta,
    recipe: &PolicyRecipe,
    data: &Dataset,
    step: u64,
    total: u64,
    model: &PolicyNet,
    ema: &Ema<PolicyNet>,
    optimizer: &burn::optim::ModuleOptimizer,
    last_loss: f64,
) -> Result<(), PolicyError> {
    let ema_bytes = weight_bytes(&ema.model, &out.join(EMA_FILE))?;
    let model_bytes = weight_bytes(&model.valid(), &out.join(MODEL_FILE))?;
    let opt = optimizer.into_bytes().map_err(|e| ck(&out.join(OPTIMIZER_FILE), format!("cannot serialise the optimizer state: {e:?}")))?;
    for (file, bytes) in [(EMA_FILE, &ema_bytes[..]), (MODEL_FILE, &model_bytes[..]), (OPTIMIZER_FILE, &opt[..])] {
        let p = out.join(file);
        write_atomic(&p, bytes).map_err(|e| ck(&p, format!("cannot write: {e}")))?;
    }
    let info = PolicyInfo {
        format: CHECKPOINT_FORMAT,
        meta: meta.clone(),
        recipe: recipe.clone(),
        norm: data.norm.clone(),
        step,
        total_steps: total,
        windows: data.windows.len(),
        ema_step: ema.optimization_step,
        ema_sha256: sha256_hex(&ema_bytes),
        model_sha256: sha256_hex(&model_bytes),
        last_loss: last_loss.is_finite().then_some(last_loss),
    };
    let p = out.join(INFO_FILE);
    let text = serde_json::to_string_pretty(&info).map_err(|e| ck(&p, e))?;
    write_atomic(&p, text.as_bytes()).map_err(|e| ck(&p, format!("cannot write: {e}")))
}
