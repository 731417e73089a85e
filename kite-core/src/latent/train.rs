//! Joint training of psi and every g^e over a body family (Eq. 5): each step
//! takes one batch from each body, sums the per-body mean squared residual
//! errors (normalised units, see `data`), and takes one Adam step.
//!
//! Checkpoints (`<out>/checkpoint/`): `model.safetensors` (burn-store),
//! `optimizer.bin` (Adam's moments), `checkpoint.json` (step, recipe, family
//! with content hashes and DOF, architecture). `checkpoint.json` is written
//! last and atomically, so an interrupted save leaves the previous checkpoint
//! valid. Training resumes from it exactly: batches are a pure function of
//! (seed, body, step) and the learning rate a pure function of the step.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams};
use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::{Bool, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use super::data::{AssignmentTargets, Batch, BodyData, DecoderInputs};
use super::model::{DecoderTensors, LatentModel, ModelConfig};
use super::recipe::{DeviceKind, Recipe};
use super::LatentError;
use crate::geometry::tokens::TOKEN_FEATURES;
use crate::io::write_atomic;
use crate::synth::{CONTACT_FEATURES, K_MAX};

/// 2: base-frame residual coding and the correspondence decoder.
pub const CHECKPOINT_FORMAT: u32 = 2;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyMember {
    pub name: String,
    pub content_hash: String,
    pub dof: usize,
    pub tokens: usize,
    /// Values of the body's residual coding (its projectors' output).
    #[serde(default)]
    pub out_dim: usize,
    /// The body's YAML (absolute) when the checkpoint was trained, so that the
    /// checkpoint finds its family from any directory; `content_hash` says
    /// whether it changed since. Kept in the checkpoint's `bodies.json`, not in
    /// `checkpoint.json`, so that the checkpoint's id does not depend on where
    /// the project lies; absent in checkpoints written before it was kept.
    #[serde(skip)]
    pub yaml: Option<PathBuf>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointInfo {
    pub format: u32,
    pub step: u64,
    pub recipe: Recipe,
    pub family: Vec<FamilyMember>,
    pub model: ModelConfig,
    /// Mean training loss per body over the steps since the last log line (None if not finite).
    pub last_loss: Vec<Option<f64>>,
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MetricsLine {
    pub step: u64,
    pub lr: f64,
    pub loss: Vec<f64>,
    pub elapsed_s: f64,
}

pub fn device(kind: DeviceKind) -> Result<Device, LatentError> {
    match kind {
        DeviceKind::Flex => Ok(Device::flex()),
        #[cfg(feature = "cuda")]
        DeviceKind::Cuda => Ok(Device::cuda(0)),
        #[cfg(not(feature = "cuda"))]
        DeviceKind::Cuda => Err(LatentError::Recipe(
            "the recipe asks for `device: cuda`, but this kite was built without CUDA; rebuild with `cargo build --release --features cuda`, or use `device: flex`".into(),
        )),
    }
}

/// Uploads the decoder's inputs.
pub fn decoder_tensors(d: &DecoderInputs, device: &Device) -> DecoderTensors {
    let (n, t) = (d.n, d.tokens_per_body);
    DecoderTensors {
        tokens: Tensor::from_data(TensorData::new(d.tokens.clone(), [n, t, TOKEN_FEATURES]), device),
        normals: Tensor::from_data(TensorData::new(d.token_normals.clone(), [n, t, 3]), device),
        tokens_body: Tensor::from_data(TensorData::new(d.tokens_body.clone(), [n, t, TOKEN_FEATURES]), device),
        base_rotation: Tensor::from_data(TensorData::new(d.base_rotation.clone(), [n, 3, 3]), device),
        q_norm: Tensor::from_data(TensorData::new(d.q_init_norm.clone(), [n, d.dof]), device),
        jacobian: Tensor::from_data(TensorData::new(d.jacobian.clone(), [n, t * 3, d.out_dim]), device),
        attention_tokens: d.attention_tokens,
    }
}

/// Uploads psi's input: (contacts, pad).
pub fn contact_tensors(b: &Batch, device: &Device) -> (Tensor<3>, Tensor<2, Bool>) {
    let c = Tensor::from_data(TensorData::new(b.contacts.clone(), [b.n, K_MAX, CONTACT_FEATURES]), device);
    let p = Tensor::from_data(TensorData::new(b.pad.clone(), [b.n, K_MAX]), device);
    (c, p)
}

/// Uploads a batch: (contacts, pad, decoder inputs, target).
pub fn batch_tensors(b: &Batch, device: &Device) -> (Tensor<3>, Tensor<2, Bool>, DecoderTensors, Tensor<2>) {
    let (c, p) = contact_tensors(b, device);
    let g = Tensor::from_data(TensorData::new(b.target.clone(), [b.n, b.out_dim]), device);
    (c, p, decoder_tensors(&b.decoder, device), g)
}

pub struct Checkpoint;

impl Checkpoint {
    pub fn dir(out: &Path) -> PathBuf {
        out.join("checkpoint")
    }

    pub fn read_info(dir: &Path) -> Result<CheckpointInfo, LatentError> {
        let p = dir.join("checkpoint.json");
        let text = std::fs::read_to_string(&p).map_err(|e| LatentError::Checkpoint(format!("{}: cannot read: {e}", p.display())))?;
        let info: CheckpointInfo = serde_json::from_str(&text).map_err(|e| LatentError::Checkpoint(format!("{}: not a KITE checkpoint: {e}", p.display())))?;
        if info.format != CHECKPOINT_FORMAT {
            return Err(LatentError::Checkpoint(format!("{}: checkpoint format {}; this KITE reads {CHECKPOINT_FORMAT}", p.display(), info.format)));
        }
        let mut info = info;
        // Each member's YAML, where the checkpoint kept it (a missing or unreadable
        // bodies.json leaves them unknown: the recipe and the registry still find them).
        if let Ok(text) = std::fs::read_to_string(dir.join(BODIES_FILE)) {
            if let Ok(kept) = serde_json::from_str::<Vec<KeptBody>>(&text) {
                for m in &mut info.family {
                    m.yaml = kept.iter().find(|k| k.name == m.name && k.content_hash == m.content_hash).map(|k| k.yaml.clone());
                }
            }
        }
        Ok(info)
    }

    /// Loads the model weights of a checkpoint into `model` (built for the same family and architecture).
    pub fn load_model(dir: &Path, mut model: LatentModel, allow_missing_heads: bool) -> Result<LatentModel, LatentError> {
        let p = dir.join("model.safetensors");
        let bytes = std::fs::read(&p).map_err(|e| LatentError::Checkpoint(format!("{}: cannot read: {e}", p.display())))?;
        if safetensors::SafeTensors::deserialize(&bytes).is_err() {
            return Err(LatentError::Checkpoint(format!("{}: corrupted (not a valid safetensors file)", p.display())));
        }
        let mut store = SafetensorsStore::from_bytes(Some(bytes)).allow_partial(allow_missing_heads);
        let res = model.load_from(&mut store).map_err(|e| LatentError::Checkpoint(format!("{}: cannot load the weights: {e}", p.display())))?;
        if !res.errors.is_empty() {
            return Err(LatentError::Checkpoint(format!("{}: {} tensor(s) do not fit this model (first: {:?})", p.display(), res.errors.len(), res.errors[0])));
        }
        if !allow_missing_heads && !res.missing.is_empty() {
            return Err(LatentError::Checkpoint(format!("{}: {} tensor(s) missing (first: {})", p.display(), res.missing.len(), res.missing[0].0)));
        }
        Ok(model)
    }

    fn save(out: &Path, info: &CheckpointInfo, model: &LatentModel, optimizer_bytes: Option<Vec<u8>>) -> Result<(), LatentError> {
        let dir = Self::dir(out);
        std::fs::create_dir_all(&dir).map_err(|e| LatentError::Checkpoint(format!("{}: {e}", dir.display())))?;
        let tmp = dir.join(format!(".model.safetensors.tmp-{}", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        let mut store = SafetensorsStore::from_file(&tmp).overwrite(true);
        model.save_into(&mut store).map_err(|e| LatentError::Checkpoint(format!("{}: cannot save the weights: {e}", tmp.display())))?;
        std::fs::rename(&tmp, dir.join("model.safetensors")).map_err(|e| LatentError::Checkpoint(format!("{}: {e}", dir.display())))?;
        if let Some(b) = optimizer_bytes {
            write_atomic(&dir.join("optimizer.bin"), &b).map_err(|e| LatentError::Checkpoint(format!("{}: {e}", dir.display())))?;
        }
        let kept: Vec<KeptBody> = info
            .family
            .iter()
            .filter_map(|m| m.yaml.clone().map(|yaml| KeptBody { name: m.name.clone(), content_hash: m.content_hash.clone(), yaml }))
            .collect();
        if !kept.is_empty() {
            let text = serde_json::to_string_pretty(&kept).expect("body paths serialise");
            write_atomic(&dir.join(BODIES_FILE), text.as_bytes()).map_err(|e| LatentError::Checkpoint(format!("{}: {e}", dir.display())))?;
        }
        let text = serde_json::to_string_pretty(info).expect("checkpoint info serialises");
        write_atomic(&dir.join("checkpoint.json"), text.as_bytes()).map_err(|e| LatentError::Checkpoint(format!("{}: {e}", dir.display())))
    }
}

/// The file of a checkpoint directory that keeps each family member's YAML path.
pub const BODIES_FILE: &str = "bodies.json";

/// One entry of [`BODIES_FILE`].
#[derive(Debug, Clone, Serialize, Deserialize)]
struct KeptBody {
    name: String,
    content_hash: String,
    yaml: PathBuf,
}

/// How training starts.
pub enum Start {
    /// A new run; an output directory that holds a checkpoint already is refused
    /// ([`LatentError::Exists`]).
    Fresh,
    /// A new run over the one in the output directory: its checkpoint, metrics,
    /// curves and evaluation are removed first (`kite train-latent --force`).
    Replace,
    /// Continue an interrupted run in the same output directory.
    Resume,
    /// Warm-start the shared weights (and the projectors of bodies it has) from
    /// the checkpoint `from`; `replace` as [`Start::Replace`], else as [`Start::Fresh`].
    Extend { from: PathBuf, replace: bool },
}

/// The files of a training run in its output directory, removed by [`Start::Replace`].
const RUN_FILES: [&str; 3] = ["metrics.jsonl", "curves.png", "eval.json"];

pub struct TrainSummary {
    pub steps: u64,
    pub seconds: f64,
    pub final_loss: Vec<f64>,
    pub resumed_from: Option<u64>,
}

/// Progress reports (one per step).
pub struct Progress<'a> {
    pub step: u64,
    pub steps: u64,
    pub loss: &'a [f64],
}

pub fn family_members(data: &[BodyData]) -> Vec<FamilyMember> {
    data.iter()
        .map(|d| FamilyMember {
            name: d.body.model.name.clone(),
            content_hash: d.body.content_hash.clone(),
            dof: d.dof(),
            tokens: d.attention_tokens,
            out_dim: d.coding.dim(),
            yaml: std::fs::canonicalize(&d.body.path).ok(),
        })
        .collect()
}

/// The YAML of every body of a checkpoint's family, in its order: the path the
/// checkpoint recorded when that file still exists, else the recipe's family
/// entry of that name (relative to `recipe_dir`), else the body's entry in the
/// registry of onboarded bodies, else `embodiments/<name>.yaml`.
pub fn checkpoint_family_paths(info: &CheckpointInfo, recipe_dir: &Path) -> Vec<PathBuf> {
    // Each recipe entry is loaded once, for its body's name.
    let named: Vec<(String, PathBuf)> =
        info.recipe.family.iter().map(|f| recipe_dir.join(f)).filter_map(|p| crate::embodiment::Embodiment::load(&p).ok().map(|b| (b.model.name, p))).collect();
    info.family
        .iter()
        .map(|m| {
            if let Some(p) = m.yaml.as_ref().filter(|p| p.exists()) {
                return p.clone();
            }
            named
                .iter()
                .find(|(n, _)| *n == m.name)
                .map(|(_, p)| p.clone())
                .or_else(|| crate::registry::lookup(&crate::registry::default_path(), &m.name).map(|e| e.yaml))
                .unwrap_or_else(|| PathBuf::from("embodiments").join(format!("{}.yaml", m.name)))
        })
        .collect()
}

/// Checks that a checkpoint's family matches bodies by name, DOF and content.
pub fn check_family(dir: &Path, info: &CheckpointInfo, family: &[FamilyMember], allow_new: bool) -> Result<(), LatentError> {
    for m in &info.family {
        match family.iter().find(|f| f.name == m.name) {
            None if allow_new => {
                return Err(LatentError::Checkpoint(format!(
                    "{}: the checkpoint's body `{}` is not in the new family; extension keeps every earlier body",
                    dir.display(),
                    m.name
                )))
            }
            None => return Err(LatentError::Checkpoint(format!("{}: the checkpoint was trained for another family (it has `{}`)", dir.display(), m.name))),
            Some(f) if f.dof != m.dof => {
                return Err(LatentError::Checkpoint(format!(
                    "{}: body `{}` has {} DOF here but {} in the checkpoint; the body changed",
                    dir.display(),
                    m.name,
                    f.dof,
                    m.dof
                )))
            }
            Some(f) if f.content_hash != m.content_hash => {
                return Err(LatentError::Checkpoint(format!(
                    "{}: body `{}` differs from the one the checkpoint was trained on (content hash {} vs {})",
                    dir.display(),
                    m.name,
                    &f.content_hash[..12],
                    &m.content_hash[..12]
                )))
            }
            Some(f) if f.tokens != m.tokens => {
                return Err(LatentError::Checkpoint(format!(
                    "{}: body `{}` has {} body tokens here, {} in the checkpoint",
                    dir.display(),
                    m.name,
                    f.tokens,
                    m.tokens
                )))
            }
            _ => {}
        }
    }
    if !allow_new && info.family.len() != family.len() {
        return Err(LatentError::Checkpoint(format!("{}: the checkpoint was trained for another family", dir.display())));
    }
    Ok(())
}

/// Trains the family; writes checkpoints and `metrics.jsonl` into `out`.
pub fn train(data: &[BodyData], recipe: &Recipe, out: &Path, start: Start, progress: &dyn Fn(Progress)) -> Result<(LatentModel, TrainSummary), LatentError> {
    let dev = device(recipe.device)?.autodiff();
    let family = family_members(data);
    let shapes: Vec<_> = data.iter().map(|d| d.head_shape()).collect();
    let mut model = recipe.model.init_seeded(&shapes, recipe.seed, &dev).with_stable_ids();
    let mut optimizer = AdamConfig::new().with_weight_decay(Some(burn::optim::decay::WeightDecayConfig::new(recipe.train.weight_decay as f32))).init();
    let mut first_step = 0u64;
    let mut resumed_from = None;
    std::fs::create_dir_all(out).map_err(|e| LatentError::Checkpoint(format!("{}: cannot create: {e}", out.display())))?;
    // Held to the end: a second training into this directory is refused, not interleaved.
    let _lock = crate::io::DirLock::acquire(out)?;
    let replace = match &start {
        Start::Fresh | Start::Extend { replace: false, .. } => {
            if let Ok(info) = Checkpoint::read_info(&Checkpoint::dir(out)) {
                return Err(LatentError::Exists { dir: out.to_path_buf(), step: info.step });
            }
            true
        }
        Start::Replace | Start::Extend { replace: true, .. } => {
            let ck = Checkpoint::dir(out);
            if ck.exists() {
                std::fs::remove_dir_all(&ck).map_err(|e| LatentError::Checkpoint(format!("{}: cannot remove the old checkpoint: {e}", ck.display())))?;
            }
            true
        }
        Start::Resume => false,
    };
    if replace {
        for f in RUN_FILES {
            let _ = std::fs::remove_file(out.join(f));
        }
    }
    match start {
        Start::Fresh | Start::Replace => {}
        Start::Resume => {
            let dir = Checkpoint::dir(out);
            let info = Checkpoint::read_info(&dir)?;
            check_family(&dir, &info, &family, false)?;
            if info.model != recipe.model || info.recipe.seed != recipe.seed {
                return Err(LatentError::Checkpoint(format!("{}: the checkpoint used another architecture or seed than this recipe", dir.display())));
            }
            model = Checkpoint::load_model(&dir, model, false)?.with_stable_ids();
            let ob = std::fs::read(dir.join("optimizer.bin")).map_err(|e| LatentError::Checkpoint(format!("{}: optimizer state: {e}", dir.display())))?;
            optimizer = optimizer
                .from_bytes(burn::tensor::Bytes::from_bytes_vec(ob))
                .map_err(|e| LatentError::Checkpoint(format!("{}: optimizer state: {e:?}", dir.display())))?;
            first_step = info.step;
            resumed_from = Some(info.step);
            truncate_metrics(&out.join("metrics.jsonl"), info.step);
        }
        Start::Extend { from: dir, .. } => {
            let info = Checkpoint::read_info(&dir)?;
            check_family(&dir, &info, &family, true)?;
            if info.model != recipe.model {
                return Err(LatentError::Checkpoint(format!("{}: the checkpoint's architecture differs from the recipe's `model:`", dir.display())));
            }
            // Heads are stored by position: order the new family's heads as the checkpoint's, new bodies last.
            for (i, m) in info.family.iter().enumerate() {
                if family.get(i).map(|f| &f.name) != Some(&m.name) {
                    return Err(LatentError::Checkpoint(format!(
                        "{}: extension keeps the checkpoint's bodies first and in order ({}); got {}",
                        dir.display(),
                        info.family.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", "),
                        family.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", ")
                    )));
                }
            }
            model = Checkpoint::load_model(&dir, model, true)?.with_stable_ids();
        }
    }

    // Decoding-only settings are not trained through (see ModelConfig): the checkpoint
    // carries them, and the runtime applies them.
    model.decoder.assignment_facing_logit = 0.0;

    let t0 = Instant::now();
    let steps = recipe.train.steps;
    let b = recipe.train.batch_per_body;
    let mut window = vec![0.0f64; data.len()];
    let mut window_n = 0u64;
    let mut last_loss = vec![f64::NAN; data.len()];
    let mut metrics = String::new();
    let supervision = recipe.train.assignment_supervision;
    let anchors = recipe.model.anchor_count();
    let targets: Vec<Option<AssignmentTargets>> = data.iter().map(|d| (supervision > 0.0).then(|| AssignmentTargets::new(d.template, &d.tokens))).collect();
    for step in first_step..steps {
        let lr = recipe.lr_at(step);
        let mut total: Option<Tensor<1>> = None;
        let mut losses = Vec::with_capacity(data.len());
        for (e, d) in data.iter().enumerate() {
            let batch = d.training_batch_widened(step, b, recipe.train.q_init_widening.as_ref());
            let (c, p, inputs, g) = batch_tensors(&batch, &dev);
            let z = model.encode(c, p);
            let (pred, assignment) = model.decoder.forward_with_assignment(&model.heads[e], z, inputs);
            let loss = (pred - g).powi_scalar(2).mean();
            losses.push(loss.clone());
            // Eq. 5's term, plus the assignment supervision's cross-entropy (not logged).
            let objective = match (&targets[e], assignment) {
                (Some(t), Some(logp)) => {
                    let (target, supervised) = t.for_batch(&batch, anchors);
                    let dims = logp.dims();
                    let target = Tensor::<3>::from_data(TensorData::new(target, dims), &dev);
                    loss + (target * logp).sum().neg().div_scalar(supervised.max(1) as f32).mul_scalar(supervision as f32)
                }
                _ => loss,
            };
            total = Some(match total {
                None => objective,
                Some(x) => x + objective,
            });
        }
        let total = total.expect("a family has at least one body");
        let grads = GradientsParams::from_grads(total.backward(), &model);
        model = optimizer.step(lr, model, grads);
        let vals: Vec<f64> = losses.into_iter().map(|l| l.into_scalar::<f32>() as f64).collect();
        for (w, v) in window.iter_mut().zip(&vals) {
            *w += v;
        }
        window_n += 1;
        progress(Progress { step: step + 1, steps, loss: &vals });
        let done = step + 1;
        if done % 10 == 0 || done == steps {
            let mean: Vec<f64> = window.iter().map(|w| w / window_n as f64).collect();
            metrics.push_str(&serde_json::to_string(&MetricsLine { step: done, lr, loss: mean.clone(), elapsed_s: t0.elapsed().as_secs_f64() }).unwrap());
            metrics.push('\n');
            last_loss = mean;
            window.iter_mut().for_each(|w| *w = 0.0);
            window_n = 0;
        }
        if done % recipe.train.checkpoint_every == 0 || done == steps {
            append(&out.join("metrics.jsonl"), &metrics)?;
            metrics.clear();
            let info = CheckpointInfo {
                format: CHECKPOINT_FORMAT,
                step: done,
                recipe: recipe.clone(),
                family: family.clone(),
                model: recipe.model.clone(),
                last_loss: (if window_n > 0 { window.iter().map(|w| w / window_n as f64).collect() } else { last_loss.clone() })
                    .into_iter()
                    .map(|v: f64| v.is_finite().then_some(v))
                    .collect(),
            };
            let ob = optimizer.into_bytes().map_err(|e| LatentError::Checkpoint(format!("optimizer state: {e:?}")))?;
            Checkpoint::save(out, &info, &model, Some(ob.to_vec()))?;
        }
    }
    let summary = TrainSummary { steps, seconds: t0.elapsed().as_secs_f64(), final_loss: last_loss, resumed_from };
    Ok((model, summary))
}

fn append(path: &Path, text: &str) -> Result<(), LatentError> {
    crate::io::append_text(path, text).map_err(|e| LatentError::Checkpoint(format!("{}: {e}", path.display())))
}

/// Drops the lines of a `metrics.jsonl` whose `step` is past `step` (written
/// after the checkpoint a run resumes from). Shared with the policy training.
pub(crate) fn truncate_metrics(path: &Path, step: u64) {
    if let Ok(text) = std::fs::read_to_string(path) {
        let kept: String = text
            .lines()
            .filter(|l| serde_json::from_str::<serde_json::Value>(l).is_ok_and(|m| m.get("step").and_then(|s| s.as_u64()).is_some_and(|s| s <= step)))
            .map(|l| format!("{l}\n"))
            .collect();
        let _ = write_atomic(path, kept.as_bytes());
    }
}

/// Reads `metrics.jsonl`.
pub fn read_metrics(path: &Path) -> Vec<MetricsLine> {
    std::fs::read_to_string(path).unwrap_or_default().lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}
