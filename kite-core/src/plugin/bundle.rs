//! What a plugin file carries and how: `[shared library][payload][trailer]`.
//!
//! - The shared library is the generic decoder plugin (`plugins/decoder`),
//!   the same for every body; the dynamic loader ignores bytes past its ELF
//!   contents.
//! - The payload is a safetensors file of byte tensors: `file:<path>` for
//!   every file the body's YAML loads (paths relative to their common
//!   directory), `template` (the body's surface template), `model` (the
//!   latent checkpoint's encoder, shared decoder and this body's projectors,
//!   burn safetensors), and the metadata ([`BundleMeta`], JSON) in the header.
//! - The trailer ([`SIGNED_TRAILER_LEN`] bytes): payload length (u64 LE),
//!   SHA-256 of everything before the trailer, the signer's ed25519 public key,
//!   its signature of that digest ([`super::trust`]), and [`SIGNED_MAGIC`]. A
//!   truncated or altered file fails the checksum, and a re-sealed one the
//!   signature, before anything is loaded. The unsigned trailer of earlier
//!   plugins ([`TRAILER_LEN`] bytes: length, SHA-256, [`TRAILER_MAGIC`]) is
//!   still read; the loader runs such plugins only when told to allow unsigned ones.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::PluginError;
use crate::io::{safetensors_bytes, Tensor, TensorFile};
use crate::latent::model::ModelConfig;

/// A body's YAML name and its files: (name in the bundle, bytes) for the YAML and every file it references.
pub type BodyFiles = (String, Vec<(String, Vec<u8>)>);

/// Magic of the unsigned trailer.
pub const TRAILER_MAGIC: [u8; 8] = *b"KITEPLG1";
/// Unsigned trailer: payload length (8) + SHA-256 (32) + magic (8).
pub const TRAILER_LEN: usize = 48;
/// Magic of the signed trailer.
pub const SIGNED_MAGIC: [u8; 8] = *b"KITEPLG2";
/// Signed trailer: payload length (8) + SHA-256 (32) + public key (32) + signature (64) + magic (8).
pub const SIGNED_TRAILER_LEN: usize = 144;
/// Version of the payload layout.
pub const BUNDLE_FORMAT: u32 = 1;

/// One configuration slot as the plugin reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlotMeta {
    pub name: String,
    pub kind: String,
    /// None: unbounded (the floating base).
    pub lower: Option<f64>,
    pub upper: Option<f64>,
}

/// The plugin's metadata (also returned through the ABI as JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleMeta {
    pub format: u32,
    pub abi_version: u32,
    pub kite_version: String,
    pub body: String,
    /// Content hash of the body's files (the embodiment's identity).
    pub content_hash: String,
    pub template_hash: String,
    /// The body YAML inside the bundle.
    pub yaml: String,
    pub floating_base: bool,
    pub slots: Vec<SlotMeta>,
    pub z_dim: usize,
    pub model: ModelConfig,
    /// Seed of the recipe (body tokens and examples depend on it only through the template).
    pub seed: u64,
    pub recipe: String,
    /// The family the latent space was trained on, and at which step.
    pub family: Vec<String>,
    pub latent_step: u64,
}

/// `library` with `payload` and the unsigned trailer appended (a plugin the
/// loader refuses unless unsigned plugins are allowed; tests and tools).
pub fn seal(library: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(library.len() + payload.len() + TRAILER_LEN);
    out.extend_from_slice(library);
    out.extend_from_slice(payload);
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&digest);
    out.extend_from_slice(&TRAILER_MAGIC);
    out
}

/// `library` with `payload` and the signed trailer appended, signed by `key`.
pub fn seal_signed(library: &[u8], payload: &[u8], key: &ed25519_dalek::SigningKey) -> Vec<u8> {
    let mut out = Vec::with_capacity(library.len() + payload.len() + SIGNED_TRAILER_LEN);
    out.extend_from_slice(library);
    out.extend_from_slice(payload);
    let digest: [u8; 32] = Sha256::digest(&out).into();
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&digest);
    out.extend_from_slice(key.verifying_key().as_bytes());
    out.extend_from_slice(&super::trust::sign_digest(key, &digest));
    out.extend_from_slice(&SIGNED_MAGIC);
    out
}

/// Whether `bytes` start like an ELF shared object.
pub fn is_elf(bytes: &[u8]) -> bool {
    bytes.len() >= 64 && bytes[..4] == *b"\x7fELF"
}

/// Whether `bytes` end with a KITE trailer (signed or not).
pub fn has_trailer(bytes: &[u8]) -> bool {
    bytes.len() >= TRAILER_LEN && (bytes[bytes.len() - 8..] == TRAILER_MAGIC || bytes[bytes.len() - 8..] == SIGNED_MAGIC)
}

/// A plugin file split after its checks ([`unseal_signed`]).
pub struct Unsealed<'a> {
    pub library: &'a [u8],
    pub payload: &'a [u8],
    /// The key whose signature over the file's digest verified; None for an unsigned file.
    pub signer: Option<ed25519_dalek::VerifyingKey>,
}

/// Splits a plugin file into (library, payload) after checking its trailer,
/// checksum and, when it is signed, its signature.
pub fn unseal<'a>(file: &Path, bytes: &'a [u8]) -> Result<(&'a [u8], &'a [u8]), PluginError> {
    unseal_signed(file, bytes).map(|u| (u.library, u.payload))
}

/// [`unseal`], also naming the key that signed the file.
pub fn unseal_signed<'a>(file: &Path, bytes: &'a [u8]) -> Result<Unsealed<'a>, PluginError> {
    let bad = |m: String| PluginError::Invalid(format!("{}: {m}", file.display()));
    if !is_elf(bytes) {
        return Err(bad("not a shared library (no ELF header); expected a plugin written by `kite onboard`".into()));
    }
    let signed = bytes.len() >= SIGNED_TRAILER_LEN && bytes[bytes.len() - 8..] == SIGNED_MAGIC;
    if !signed && (bytes.len() < TRAILER_LEN || bytes[bytes.len() - 8..] != TRAILER_MAGIC) {
        return Err(bad("no KITE payload at the end of the file: truncated, or a library that `kite onboard` did not write".into()));
    }
    let t = bytes.len() - if signed { SIGNED_TRAILER_LEN } else { TRAILER_LEN };
    let plen = u64::from_le_bytes(bytes[t..t + 8].try_into().expect("8 bytes"));
    if plen > t as u64 {
        return Err(bad(format!("payload length {plen} exceeds the file ({} bytes): truncated or corrupted", bytes.len())));
    }
    let plen = plen as usize;
    let digest: [u8; 32] = Sha256::digest(&bytes[..t]).into();
    if digest.as_slice() != &bytes[t + 8..t + 40] {
        return Err(bad("checksum mismatch: the file was altered or corrupted after `kite onboard` wrote it".into()));
    }
    let signer = if signed {
        let key = ed25519_dalek::VerifyingKey::from_bytes(bytes[t + 40..t + 72].try_into().expect("32 bytes"))
            .map_err(|_| bad("the signer's public key is not a valid ed25519 key: the file was forged or corrupted".into()))?;
        let signature: [u8; 64] = bytes[t + 72..t + 136].try_into().expect("64 bytes");
        if !super::trust::verify_digest(&key, &digest, &signature) {
            return Err(bad(format!("signature mismatch: the file was altered and re-sealed after key {} signed it", super::trust::key_hex(&key))));
        }
        Some(key)
    } else {
        None
    };
    Ok(Unsealed { library: &bytes[..t - plen], payload: &bytes[t - plen..t], signer })
}

/// The payload's parts.
pub struct Bundle {
    pub meta: BundleMeta,
    /// (relative path, bytes) of the body's files.
    pub files: Vec<(String, Vec<u8>)>,
    pub template: Vec<u8>,
    pub model: Vec<u8>,
}

/// The common directory of `files`.
fn common_dir(files: &[PathBuf]) -> PathBuf {
    let mut it = files.iter().map(|f| f.parent().unwrap_or(Path::new("")).to_path_buf());
    let mut common = it.next().unwrap_or_default();
    for d in it {
        while !d.starts_with(&common) {
            if !common.pop() {
                break;
            }
        }
    }
    common
}

impl Bundle {
    /// Collects a body's files (relative to their common directory; the YAML first).
    pub fn body_files(yaml: &Path, sources: &[PathBuf]) -> Result<BodyFiles, PluginError> {
        let canon = |p: &Path| std::fs::canonicalize(p).map_err(|e| PluginError::Invalid(format!("{}: {e}", p.display())));
        let yaml = canon(yaml)?;
        let mut all = vec![yaml.clone()];
        for s in sources {
            let c = canon(s)?;
            if !all.contains(&c) {
                all.push(c);
            }
        }
        let root = common_dir(&all);
        let rel = |p: &Path| p.strip_prefix(&root).expect("under the common directory").to_string_lossy().into_owned();
        let files = all
            .iter()
            .map(|p| Ok((rel(p), std::fs::read(p).map_err(|e| PluginError::Invalid(format!("{}: {e}", p.display())))?)))
            .collect::<Result<Vec<_>, PluginError>>()?;
        Ok((rel(&yaml), files))
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, PluginError> {
        let mut tensors = vec![
            ("template".to_string(), Tensor::u8(vec![self.template.len()], &self.template)),
            ("model".to_string(), Tensor::u8(vec![self.model.len()], &self.model)),
        ];
        for (p, b) in &self.files {
            tensors.push((format!("file:{p}"), Tensor::u8(vec![b.len()], b)));
        }
        let meta = serde_json::to_string(&self.meta).expect("metadata serialises");
        safetensors_bytes(
            tensors.iter().map(|(n, t)| (n.as_str(), Tensor { dtype: t.dtype, shape: t.shape.clone(), data: Cow::Borrowed(&t.data[..]) })).collect(),
            &meta,
        )
        .map_err(PluginError::Invalid)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Bundle, PluginError> {
        let bad = |m: String| PluginError::Invalid(format!("plugin payload: {m}"));
        let f = TensorFile::from_bytes(bytes.to_vec()).map_err(bad)?;
        let meta: BundleMeta = serde_json::from_str(&f.meta().ok_or_else(|| bad("no metadata".into()))?).map_err(|e| bad(format!("metadata: {e}")))?;
        if meta.format != BUNDLE_FORMAT {
            return Err(bad(format!("payload format {}; this KITE reads {BUNDLE_FORMAT}", meta.format)));
        }
        let files = f
            .names()
            .into_iter()
            .filter_map(|n| n.strip_prefix("file:").map(str::to_string))
            .map(|p| Ok((p.clone(), f.u8(&format!("file:{p}")).map_err(bad)?.1)))
            .collect::<Result<Vec<_>, PluginError>>()?;
        Ok(Bundle { meta, files, template: f.u8("template").map_err(bad)?.1, model: f.u8("model").map_err(bad)?.1 })
    }
}

/// The metadata as JSON (what the ABI's `KEY_METADATA_JSON` returns).
pub fn meta_json(meta: &BundleMeta) -> String {
    serde_json::to_string(meta).expect("metadata serialises")
}
