//! The decoder at run time: one body's g^e (and psi), with everything it needs
//! (kinematic model, template, body tokens), built either from a latent
//! checkpoint and the body's YAML (in-process) or from a plugin's payload.
//! Both paths run the same code, so a plugin decodes exactly like the
//! checkpoint it was emitted from.

use std::path::Path;

use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::{Device, Tensor, TensorData};

use super::bundle::{Bundle, BundleMeta, SlotMeta, BUNDLE_FORMAT};
use super::PluginError;
use crate::embodiment::{rotation_from_6d, BaseKind, Embodiment, FLOATING_BASE_DOF};
use crate::geometry::Template;
use crate::latent::data::{Batch, BodyData};
use crate::latent::kernel::DecoderKernel;
use crate::latent::model::LatentModel;
use crate::latent::train::Checkpoint;
use crate::synth::{CONTACT_FEATURES, K_MAX};

/// One body's decoder, ready to run.
pub struct RuntimeDecoder {
    /// Borrows `*body` and `*template`; dropped first (see `Drop`).
    data: std::mem::ManuallyDrop<BodyData<'static>>,
    model: LatentModel,
    /// The decoder for one (z, q) without burn's per-operation cost (see [`crate::latent::kernel`]).
    kernel: DecoderKernel,
    device: Device,
    /// Owned, from `Box::into_raw`; freed in `Drop` after `data`.
    template: *mut Template,
    body: *mut Embodiment,
    pub meta: BundleMeta,
}

impl Drop for RuntimeDecoder {
    fn drop(&mut self) {
        // SAFETY: `data` is dropped once, before the allocations it borrows; the
        // pointers came from `Box::into_raw` in `assemble` and are freed once.
        unsafe {
            std::mem::ManuallyDrop::drop(&mut self.data);
            drop(Box::from_raw(self.template));
            drop(Box::from_raw(self.body));
        }
    }
}

/// The first 12 characters of a hash (for messages), whatever its length.
pub fn short(hash: &str) -> &str {
    hash.get(..12).unwrap_or(hash)
}

fn err(m: impl std::fmt::Display) -> PluginError {
    PluginError::Invalid(m.to_string())
}

impl RuntimeDecoder {
    fn assemble(body: Embodiment, template: Template, model: LatentModel, meta: BundleMeta) -> Result<RuntimeDecoder, PluginError> {
        let kernel = DecoderKernel::new(&model.decoder, &model.heads[0]).map_err(err)?;
        let body = Box::into_raw(Box::new(body));
        let template = Box::into_raw(Box::new(template));
        // SAFETY: the allocations are never moved, mutated or freed while `data`
        // lives (`Drop` drops `data` first); only shared references are made.
        let (b, t): (&'static Embodiment, &'static Template) = unsafe { (&*body, &*template) };
        let data = std::mem::ManuallyDrop::new(BodyData::new(b, t, &meta.model, meta.seed));
        Ok(RuntimeDecoder { data, model, kernel, device: Device::flex(), template, body, meta })
    }

    /// The decoder of body `yaml` from a latent checkpoint directory (its family must contain the body).
    pub fn from_checkpoint(checkpoint: &Path, yaml: &Path) -> Result<RuntimeDecoder, PluginError> {
        let info = Checkpoint::read_info(checkpoint).map_err(err)?;
        let body = Embodiment::load(yaml).map_err(err)?;
        let index = info.family.iter().position(|m| m.name == body.model.name).ok_or_else(|| {
            err(format!(
                "{}: body `{}` is not in this checkpoint's family ({}); onboard it first",
                checkpoint.display(),
                body.model.name,
                info.family.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })?;
        let member = &info.family[index];
        if member.content_hash != body.content_hash {
            return Err(err(format!(
                "{}: body `{}` changed since the checkpoint was trained (content hash {} there, {} now); retrain or onboard it again",
                checkpoint.display(),
                body.model.name,
                short(&member.content_hash),
                short(&body.content_hash)
            )));
        }
        let (template, _) = Template::load_or_build(&body, &crate::geometry::default_cache_dir()).map_err(err)?;
        // Build the whole family's shapes to load the checkpoint, then keep this body's head.
        let device = Device::flex();
        let data = BodyData::new(&body, &template, &info.model, info.recipe.seed);
        let mut shapes = Vec::new();
        for (i, m) in info.family.iter().enumerate() {
            shapes.push(if i == index { data.head_shape() } else { checkpoint_head_shape(m) });
        }
        drop(data);
        let full = info.model.init(&shapes, &device);
        let mut full = Checkpoint::load_model(checkpoint, full, true).map_err(err)?;
        let head = full.heads.swap_remove(index);
        let model = LatentModel { encoder: full.encoder, decoder: full.decoder, heads: vec![head] };
        let meta = BundleMeta {
            format: BUNDLE_FORMAT,
            abi_version: super::abi::ABI_VERSION,
            kite_version: env!("CARGO_PKG_VERSION").to_string(),
            body: body.model.name.clone(),
            content_hash: body.content_hash.clone(),
            template_hash: template.content_hash(),
            yaml: String::new(),
            floating_base: body.model.layout.base == BaseKind::Floating,
            slots: body
                .model
                .layout
                .slots
                .iter()
                .enumerate()
                .map(|(s, slot)| SlotMeta {
                    name: slot.name.clone(),
                    kind: if slot.joint.is_none() {
                        if s < 3 {
                            "base translation (m)".into()
                        } else {
                            "base rotation (6D)".into()
                        }
                    } else {
                        "joint".into()
                    },
                    lower: slot.lower.is_finite().then_some(slot.lower),
                    upper: slot.upper.is_finite().then_some(slot.upper),
                })
                .collect(),
            z_dim: info.model.z_dim,
            model: info.model.clone(),
            seed: info.recipe.seed,
            recipe: info.recipe.name.clone(),
            family: info.family.iter().map(|m| m.name.clone()).collect(),
            latent_step: info.step,
        };
        Self::assemble(body, template, model, meta)
    }

    /// The payload of a plugin for this decoder (see [`super::bundle`]).
    pub fn to_bundle(&self) -> Result<Bundle, PluginError> {
        let tmp = tempfile::tempdir().map_err(err)?;
        let tp = tmp.path().join("template.safetensors");
        self.data.template.save(&tp).map_err(err)?;
        let template = std::fs::read(&tp).map_err(err)?;
        let mp = tmp.path().join("model.safetensors");
        let mut store = SafetensorsStore::from_file(&mp).overwrite(true);
        self.model.save_into(&mut store).map_err(|e| err(format!("saving the decoder weights: {e}")))?;
        let model = std::fs::read(&mp).map_err(err)?;
        let (yaml, files) = Bundle::body_files(&self.data.body.path, &self.data.body.source_files)?;
        let mut meta = self.meta.clone();
        meta.yaml = yaml;
        Ok(Bundle { meta, files, template, model })
    }

    /// Rebuilds the decoder from a plugin's payload: the body's files are
    /// written to a private temporary directory, loaded like any body (and
    /// checked against the recorded content hash), then removed.
    pub fn from_bundle(bundle: Bundle) -> Result<RuntimeDecoder, PluginError> {
        let tmp = tempfile::tempdir().map_err(err)?;
        let inside =
            |rel: &Path| !rel.is_absolute() && !rel.components().any(|c| matches!(c, std::path::Component::ParentDir | std::path::Component::Prefix(_)));
        if !inside(Path::new(&bundle.meta.yaml)) {
            return Err(err(format!("plugin payload: the body YAML path `{}` leaves the bundle", bundle.meta.yaml)));
        }
        if bundle.meta.z_dim != bundle.meta.model.z_dim {
            return Err(err(format!("plugin payload: z_dim {} disagrees with the model's {}", bundle.meta.z_dim, bundle.meta.model.z_dim)));
        }
        for (rel, bytes) in &bundle.files {
            let rel = Path::new(rel);
            if !inside(rel) {
                return Err(err(format!("plugin payload: file path `{}` leaves the bundle", rel.display())));
            }
            let p = tmp.path().join(rel);
            if let Some(d) = p.parent() {
                std::fs::create_dir_all(d).map_err(err)?;
            }
            std::fs::write(&p, bytes).map_err(err)?;
        }
        let body = Embodiment::load(tmp.path().join(&bundle.meta.yaml)).map_err(|e| err(format!("plugin payload: the body does not load: {e}")))?;
        if body.content_hash != bundle.meta.content_hash {
            return Err(err(format!(
                "plugin payload: body content hash {} differs from the recorded {}",
                short(&body.content_hash),
                short(&bundle.meta.content_hash)
            )));
        }
        if bundle.meta.slots.len() != body.model.dof() {
            return Err(err(format!("plugin payload: {} slots recorded, the body has {}", bundle.meta.slots.len(), body.model.dof())));
        }
        let tp = tmp.path().join(".template.safetensors");
        std::fs::write(&tp, &bundle.template).map_err(err)?;
        let template = Template::load(&tp, &body).map_err(err)?;
        if template.content_hash() != bundle.meta.template_hash {
            return Err(err("plugin payload: template hash mismatch"));
        }
        let device = Device::flex();
        let shape = BodyData::new(&body, &template, &bundle.meta.model, bundle.meta.seed).head_shape();
        let model = bundle.meta.model.init(&[shape], &device);
        let mut store = SafetensorsStore::from_bytes(Some(bundle.model.clone()));
        let mut model = model;
        let res = model.load_from(&mut store).map_err(|e| err(format!("plugin payload: decoder weights: {e}")))?;
        if !res.errors.is_empty() || !res.missing.is_empty() {
            return Err(err(format!("plugin payload: decoder weights do not fit ({} errors, {} missing)", res.errors.len(), res.missing.len())));
        }
        Self::assemble(body, template, model, bundle.meta)
    }

    pub fn dof(&self) -> usize {
        self.data.dof()
    }

    pub fn z_dim(&self) -> usize {
        self.meta.z_dim
    }

    pub fn body(&self) -> &Embodiment {
        self.data.body
    }

    pub fn body_data(&self) -> &BodyData<'_> {
        &self.data
    }

    /// q_goal = g(z, q_init) (the body's layout; joints clamped to their limits).
    pub fn decode(&self, z: &[f32], q_init: &[f64]) -> Result<Vec<f64>, PluginError> {
        self.decode_with(z, q_init, &|inputs| Ok(self.kernel.forward(z, inputs)))
    }

    /// [`Self::decode`] through burn's forward for a batch of one instead of
    /// the single-example decoder: the reference of `kite bench plugin`.
    pub fn decode_reference(&self, z: &[f32], q_init: &[f64]) -> Result<Vec<f64>, PluginError> {
        self.decode_with(z, q_init, &|inputs| self.reference_residual(z, inputs))
    }

    /// burn's residual for `z` and one configuration's inputs (`inputs.n == 1`).
    pub fn reference_residual(&self, z: &[f32], inputs: &crate::latent::data::DecoderInputs) -> Result<Vec<f32>, PluginError> {
        let zt = Tensor::<2>::from_data(TensorData::new(z.to_vec(), [1, z.len()]), &self.device);
        let res = self.model.decode(0, zt, crate::latent::train::decoder_tensors(inputs, &self.device));
        res.into_data().try_to_vec::<f32>().map_err(|e| err(format!("{e:?}")))
    }

    /// The single-example decoder (the network of [`Self::decode`]).
    pub fn kernel(&self) -> &DecoderKernel {
        &self.kernel
    }

    fn decode_with(
        &self,
        z: &[f32],
        q_init: &[f64],
        network: &dyn Fn(&crate::latent::data::DecoderInputs) -> Result<Vec<f32>, PluginError>,
    ) -> Result<Vec<f64>, PluginError> {
        if z.len() != self.z_dim() {
            return Err(err(format!("z has {} values; this decoder's latent space has {}", z.len(), self.z_dim())));
        }
        if q_init.len() != self.dof() {
            return Err(err(format!("q_init has {} values; body `{}` has {} configuration slots", q_init.len(), self.meta.body, self.dof())));
        }
        if let Some(i) = z.iter().position(|v| !v.is_finite()) {
            return Err(err(format!("z[{i}] is not finite")));
        }
        if let Some(i) = q_init.iter().position(|v| !v.is_finite()) {
            return Err(err(format!("q_init[{i}] is not finite")));
        }
        if self.data.coding.floating {
            let r = &q_init[3..FLOATING_BASE_DOF];
            let a = nalgebra::Vector3::new(r[0], r[1], r[2]);
            let b = nalgebra::Vector3::new(r[3], r[4], r[5]);
            if a.norm() < 1e-9 || a.cross(&b).norm() < 1e-9 * a.norm() * b.norm().max(1e-300) {
                return Err(err("q_init's base rotation (slots 3..9, the 6D representation) is degenerate"));
            }
            let _ = rotation_from_6d(r);
        }
        let inputs = self.data.decoder_inputs(&[q_init]);
        let pred = network(&inputs)?;
        if pred.iter().any(|v| !v.is_finite()) {
            return Err(err("the decoder produced a non-finite value"));
        }
        Ok(crate::latent::refine::refine_decoded(
            &self.data,
            &self.model.decoder.refinement(),
            self.model.decoder.anchor_count(),
            z,
            self.data.coding.apply(q_init, &pred),
        ))
    }

    /// z = psi(contacts): 1 to 6 contacts (world position, unit normal).
    pub fn encode(&self, contacts: &[[f64; CONTACT_FEATURES]]) -> Result<Vec<f32>, PluginError> {
        let mut z = self.encode_batch(&[contacts.to_vec()])?;
        Ok(z.swap_remove(0))
    }

    /// z = psi(c) for many contact sets at once.
    pub fn encode_batch(&self, sets: &[Vec<[f64; CONTACT_FEATURES]>]) -> Result<Vec<Vec<f32>>, PluginError> {
        encode_sets(&self.model, &self.device, self.z_dim(), sets)
    }
}

/// psi alone, loaded from a latent checkpoint without any body: encodes the
/// contacts of any body, in the family or not (psi is shared by all bodies).
pub struct PsiEncoder {
    model: LatentModel,
    device: Device,
    z_dim: usize,
}

impl PsiEncoder {
    pub fn from_checkpoint(checkpoint: &Path) -> Result<PsiEncoder, PluginError> {
        let info = Checkpoint::read_info(checkpoint).map_err(err)?;
        let device = Device::flex();
        let shapes: Vec<_> = info.family.iter().map(checkpoint_head_shape).collect();
        let full = Checkpoint::load_model(checkpoint, info.model.init(&shapes, &device), false).map_err(err)?;
        let model = LatentModel { encoder: full.encoder, decoder: full.decoder, heads: Vec::new() };
        Ok(PsiEncoder { model, device, z_dim: info.model.z_dim })
    }

    pub fn z_dim(&self) -> usize {
        self.z_dim
    }

    /// z = psi(c) for many contact sets (each 1 to 6 contacts: world position m, unit normal).
    pub fn encode_batch(&self, sets: &[Vec<[f64; CONTACT_FEATURES]>]) -> Result<Vec<Vec<f32>>, PluginError> {
        encode_sets(&self.model, &self.device, self.z_dim, sets)
    }
}

/// psi over contact sets, validated, one forward pass per `CHUNK` sets.
fn encode_sets(model: &LatentModel, device: &Device, z_dim: usize, sets: &[Vec<[f64; CONTACT_FEATURES]>]) -> Result<Vec<Vec<f32>>, PluginError> {
    /// Sets per forward pass (bounds the activations' memory).
    const CHUNK: usize = 256;
    for (i, contacts) in sets.iter().enumerate() {
        if contacts.is_empty() || contacts.len() > K_MAX {
            return Err(err(format!("contact set {i}: {} contacts; psi takes 1 to {K_MAX}", contacts.len())));
        }
        if contacts.iter().flatten().any(|v| !v.is_finite()) {
            return Err(err(format!("contact set {i}: a contact value is not finite")));
        }
    }
    let mut out = Vec::with_capacity(sets.len());
    for chunk in sets.chunks(CHUNK) {
        let n = chunk.len();
        let (c, p) = Batch::contacts_only(chunk);
        let ct = Tensor::<3>::from_data(TensorData::new(c, [n, K_MAX, CONTACT_FEATURES]), device);
        let pt = Tensor::<2, burn::tensor::Bool>::from_data(TensorData::new(p, [n, K_MAX]), device);
        let z = model.encode(ct, pt).into_data().try_to_vec::<f32>().map_err(|e| err(format!("{e:?}")))?;
        out.extend(z.chunks_exact(z_dim).map(<[f32]>::to_vec));
    }
    Ok(out)
}

/// Shape of another family member's projectors as the checkpoint stores them
/// (needed to load the checkpoint by position; those heads are then dropped).
fn checkpoint_head_shape(m: &crate::latent::train::FamilyMember) -> crate::latent::model::HeadShape {
    crate::latent::model::HeadShape { dof: m.dof, out_dim: m.out_dim }
}
