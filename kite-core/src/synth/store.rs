//! Synthesized datasets on disk: a directory of safetensors shards plus
//! `manifest.json` (body hash, template hash, seed, counts, layout, the
//! sampler's parameters, and each shard's SHA-256).
//!
//! Shard tensors (n examples, dof configuration values, K_MAX = 6):
//! `contacts` f32 [n, 6, 6] (position xyz then normal xyz, world frame, zero
//! past k), `k` u8 [n], `indices` i32 [n, 6] (template indices, -1 past k),
//! `q_contact`, `q_init`, `q_goal` f32 [n, dof], `mask` u8 [n, dof].
//! (For a rigid body q_contact is implied on every slot that moves a selected
//! point, so FK of q_goal reproduces c; a MANO skin's pose correctives also
//! depend on joints outside the kinematic-tree mask, so q_contact is kept.)
//!
//! Writing is all-or-nothing: shards are generated one at a time (memory does
//! not grow with N) into temp files, and only when every shard is written are
//! they renamed into place and the manifest written (atomically). On any error
//! the temp files are removed and a previous dataset in the directory is left
//! as it was.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{RowScratch, Rows, Sampler, CONTACT_FEATURES, K_MAX};
use crate::embodiment::Embodiment;
use crate::geometry::Template;
use crate::io::{safetensors_bytes, temp_path, write_atomic, Tensor, TensorFile};

pub const MANIFEST: &str = "manifest.json";

thread_local! {
    /// Each worker thread's block arrays, kept between chunks and shards.
    static ROW_SCRATCH: std::cell::RefCell<RowScratch> = std::cell::RefCell::default();
}
pub const FORMAT: u32 = 1;
pub const DEFAULT_SHARD_SIZE: usize = 65_536;

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{0}")]
    Invalid(String),
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    /// Another process writes into the output directory now.
    #[error(transparent)]
    Locked(#[from] crate::io::LockError),
    /// The output directory holds a finished dataset and [`SynthOptions::force`] is off.
    #[error("{}: holds a dataset already ({dataset}); pass --force to replace it, or choose another output directory", dir.display())]
    Exists { dir: PathBuf, dataset: String },
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> SynthError {
    SynthError::Io { path: path.to_path_buf(), message: e.to_string() }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ShardInfo {
    pub file: String,
    pub n: u64,
    pub sha256: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SlotInfo {
    pub name: String,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub format: u32,
    pub body: String,
    pub body_hash: String,
    pub template_hash: String,
    pub template_points: usize,
    pub seed: u64,
    pub n: u64,
    pub shard_size: u64,
    pub dof: usize,
    pub k_max: usize,
    pub layout: Vec<SlotInfo>,
    /// The sampler's settings (appendix A.1.1), for the record.
    pub params: serde_json::Value,
    pub shards: Vec<ShardInfo>,
}

#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub n: u64,
    pub seed: u64,
    pub shard_size: usize,
    pub out_dir: PathBuf,
    /// Replace a dataset already in `out_dir` (refused with [`SynthError::Exists`] otherwise).
    pub force: bool,
}

/// One shard in memory.
#[derive(Debug, Clone)]
pub struct Shard {
    pub n: usize,
    pub dof: usize,
    pub contacts: LineBuf<f32>,
    pub k: LineBuf<u8>,
    pub indices: LineBuf<i32>,
    pub q_contact: LineBuf<f32>,
    pub q_init: LineBuf<f32>,
    pub q_goal: LineBuf<f32>,
    pub mask: LineBuf<u8>,
}

/// 64 bytes on a 64-byte boundary: one cache line.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u8; 64]);
// SAFETY: 64 bytes with no padding (size equals alignment), valid for any bits.
unsafe impl bytemuck::Zeroable for Line {}
// SAFETY: as above; Copy and 'static.
unsafe impl bytemuck::Pod for Line {}

/// A resizable buffer of `T` (f32, i32 or u8) that starts on a cache line. The
/// shard writer's non-temporal stores then fill whole lines: a `Vec`'s large
/// buffer starts 16 bytes into a page, so every block's rows would begin and end
/// in lines shared with the next block (5-8% slower in memory here).
#[derive(Clone, Default)]
pub struct LineBuf<T> {
    lines: Vec<Line>,
    len: usize,
    _t: std::marker::PhantomData<T>,
}

impl<T: bytemuck::Pod> LineBuf<T> {
    /// `len` copies of `value`.
    pub fn filled(len: usize, value: T) -> Self {
        let mut b = LineBuf { lines: Vec::new(), len: 0, _t: std::marker::PhantomData };
        b.resize(len, value);
        b
    }

    /// Like [`Vec::resize`] (the storage never shrinks, like a `Vec`'s capacity).
    pub fn resize(&mut self, len: usize, value: T) {
        let old = self.len;
        self.resize_for_overwrite(len);
        if len > old {
            self[old..].fill(value);
        }
    }

    /// Sets the length without writing the elements: they hold whatever this buffer
    /// held there before (zero where it never reached), for a caller that overwrites
    /// them all (a reused shard need not clear 35 MB first).
    pub fn resize_for_overwrite(&mut self, len: usize) {
        let lines = (len * std::mem::size_of::<T>()).div_ceil(64);
        if lines > self.lines.len() {
            self.lines.resize(lines, Line([0; 64]));
        }
        self.len = len;
    }
}

impl<T: bytemuck::Pod> From<Vec<T>> for LineBuf<T> {
    fn from(v: Vec<T>) -> Self {
        let mut b = LineBuf::filled(v.len(), T::zeroed());
        b.copy_from_slice(&v);
        b
    }
}

impl<T: bytemuck::Pod> std::ops::Deref for LineBuf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &bytemuck::cast_slice(&self.lines)[..self.len]
    }
}

impl<T: bytemuck::Pod> std::ops::DerefMut for LineBuf<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut bytemuck::cast_slice_mut(&mut self.lines)[..self.len]
    }
}

impl<T: bytemuck::Pod + std::fmt::Debug> std::fmt::Debug for LineBuf<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl Shard {
    /// A shard with no examples, to be filled by [`Shard::generate_into`].
    pub fn empty(dof: usize) -> Shard {
        Shard {
            n: 0,
            dof,
            contacts: LineBuf::default(),
            k: LineBuf::default(),
            indices: LineBuf::default(),
            q_contact: LineBuf::default(),
            q_init: LineBuf::default(),
            q_goal: LineBuf::default(),
            mask: LineBuf::default(),
        }
    }

    /// Generates examples `start..start + n` (in parallel on rayon's pool).
    pub fn generate(sampler: &Sampler, seed: u64, start: u64, n: usize) -> Shard {
        let mut s = Shard::empty(sampler.dof());
        s.generate_into(sampler, seed, start, n);
        s
    }

    /// Fills this shard with examples `start..start + n`, reusing its buffers
    /// (every value is overwritten, so a reused shard holds nothing of the last).
    pub fn generate_into(&mut self, sampler: &Sampler, seed: u64, start: u64, n: usize) {
        let dof = sampler.dof();
        let cf = K_MAX * CONTACT_FEATURES;
        let s = self;
        s.n = n;
        s.dof = dof;
        // (every element is written below)
        s.contacts.resize_for_overwrite(n * cf);
        s.k.resize_for_overwrite(n);
        s.indices.resize_for_overwrite(n * K_MAX);
        for q in [&mut s.q_contact, &mut s.q_init, &mut s.q_goal] {
            q.resize_for_overwrite(n * dof);
        }
        s.mask.resize_for_overwrite(n * dof);
        const CHUNK: usize = 512;
        (
            s.contacts.par_chunks_mut(CHUNK * cf),
            s.k.par_chunks_mut(CHUNK),
            s.indices.par_chunks_mut(CHUNK * K_MAX),
            s.q_contact.par_chunks_mut(CHUNK * dof),
            s.q_init.par_chunks_mut(CHUNK * dof),
            s.q_goal.par_chunks_mut(CHUNK * dof),
            s.mask.par_chunks_mut(CHUNK * dof),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(b, (contacts, k, indices, q_contact, q_init, q_goal, mask))| {
                let rows = Rows { contacts, k, indices, q_contact, q_init, q_goal, mask };
                ROW_SCRATCH.with_borrow_mut(|sc| sampler.fill_rows(seed, start + (b * CHUNK) as u64, rows, sc));
            });
    }

    /// The shard's examples (values widened from the stored f32).
    pub fn examples(&self) -> Vec<crate::synth::Example> {
        let d = self.dof;
        let cf = K_MAX * CONTACT_FEATURES;
        (0..self.n)
            .map(|i| {
                let mut contacts = [[0.0; CONTACT_FEATURES]; K_MAX];
                for (j, c) in contacts.iter_mut().enumerate() {
                    for (f, v) in c.iter_mut().enumerate() {
                        *v = self.contacts[i * cf + j * CONTACT_FEATURES + f] as f64;
                    }
                }
                let mut indices = [-1i32; K_MAX];
                indices.copy_from_slice(&self.indices[i * K_MAX..(i + 1) * K_MAX]);
                let w = |v: &[f32]| v[i * d..(i + 1) * d].iter().map(|&x| x as f64).collect::<Vec<f64>>();
                crate::synth::Example {
                    k: self.k[i] as usize,
                    indices,
                    contacts,
                    q_contact: w(&self.q_contact),
                    q_init: w(&self.q_init),
                    q_goal: w(&self.q_goal),
                    mask: self.mask[i * d..(i + 1) * d].iter().map(|&m| m != 0).collect(),
                }
            })
            .collect()
    }

    /// The shard's file bytes; a shard holding a non-finite value is refused
    /// (never committed), with the first such example named.
    fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let (n, d) = (self.n, self.dof);
        for (name, values, per) in [
            ("contacts", &self.contacts[..], K_MAX * CONTACT_FEATURES),
            ("q_contact", &self.q_contact[..], d),
            ("q_init", &self.q_init[..], d),
            ("q_goal", &self.q_goal[..], d),
        ] {
            if let Some(i) = values.iter().take(n * per).position(|v| !v.is_finite()) {
                return Err(format!(
                    "example {} of the shard has a non-finite {name} value; the body's limits or geometry hold values no robot has (see `kite inspect`)",
                    i / per.max(1)
                ));
            }
        }
        safetensors_bytes(
            vec![
                ("contacts", Tensor::f32(vec![n, K_MAX, CONTACT_FEATURES], &self.contacts)),
                ("k", Tensor::u8(vec![n], &self.k)),
                ("indices", Tensor::i32(vec![n, K_MAX], &self.indices)),
                ("q_contact", Tensor::f32(vec![n, d], &self.q_contact)),
                ("q_init", Tensor::f32(vec![n, d], &self.q_init)),
                ("q_goal", Tensor::f32(vec![n, d], &self.q_goal)),
                ("mask", Tensor::u8(vec![n, d], &self.mask)),
            ],
            &serde_json::json!({ "format": FORMAT }).to_string(),
        )
    }

    pub fn read(path: &Path, dof: usize) -> Result<Shard, SynthError> {
        let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
        Self::from_file_bytes(path, bytes, dof)
    }

    /// A shard from the bytes of its file `path` (named in errors).
    pub fn from_file_bytes(path: &Path, bytes: Vec<u8>, dof: usize) -> Result<Shard, SynthError> {
        let f = TensorFile::from_bytes(bytes).map_err(|e| io_err(path, e))?;
        let e = |m: String| io_err(path, m);
        let (ks, k) = f.u8("k").map_err(e)?;
        let n = ks[0];
        let (_, contacts) = f.f32("contacts").map_err(e)?;
        let (_, indices) = f.i32("indices").map_err(e)?;
        let (qs, q_contact) = f.f32("q_contact").map_err(e)?;
        let (_, q_init) = f.f32("q_init").map_err(e)?;
        let (_, q_goal) = f.f32("q_goal").map_err(e)?;
        let (_, mask) = f.u8("mask").map_err(e)?;
        if qs != [n, dof] || contacts.len() != n * K_MAX * CONTACT_FEATURES || indices.len() != n * K_MAX || mask.len() != n * dof {
            return Err(io_err(path, format!("tensor shapes disagree with {n} examples of {dof} DOF")));
        }
        Ok(Shard {
            n,
            dof,
            contacts: contacts.into(),
            k: k.into(),
            indices: indices.into(),
            q_contact: q_contact.into(),
            q_init: q_init.into(),
            q_goal: q_goal.into(),
            mask: mask.into(),
        })
    }
}

fn shard_name(i: usize) -> String {
    format!("shard-{i:05}.safetensors")
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// What the writing stage leaves: (temp, final) path of every shard written, and their records.
type Written = (Vec<(PathBuf, PathBuf)>, Vec<ShardInfo>);

fn remove_temps(temps: &[(PathBuf, PathBuf)]) {
    for (t, _) in temps {
        let _ = std::fs::remove_file(t);
    }
}

/// The writing stage of [`synthesize`]: each shard's bytes to a temp file in
/// `dir`, hashed. Returns the (temp, final) paths and the shards' records; on
/// an error it removes every temp file it wrote.
fn write_shards(
    dir: &Path,
    rx: std::sync::mpsc::Receiver<(usize, usize, Vec<u8>)>,
    shard_size: u64,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Written, SynthError> {
    let mut temps: Vec<(PathBuf, PathBuf)> = Vec::new();
    let mut shards = Vec::new();
    for (s, count, bytes) in rx {
        let name = shard_name(s);
        let final_path = dir.join(&name);
        let tmp = temp_path(&final_path);
        // No fsync per shard: the rename is atomic for readers, and the manifest's
        // SHA-256 of every shard (Dataset::verify) catches a shard damaged by a crash.
        // The hash runs beside the write (both only read the bytes).
        let (written, sha256) = std::thread::scope(|scope| {
            let hash = scope.spawn(|| sha256_hex(&bytes));
            let written = std::fs::write(&tmp, &bytes);
            (written, hash.join().expect("hashing does not panic"))
        });
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            remove_temps(&temps);
            return Err(io_err(&tmp, format!("cannot write shard {name}: {e}")));
        }
        temps.push((tmp, final_path));
        shards.push(ShardInfo { file: name, n: count as u64, sha256 });
        progress(s as u64 * shard_size + count as u64);
    }
    Ok((temps, shards))
}

/// Synthesizes `opts.n` pairs for `body` into `opts.out_dir`. `progress` is
/// called with the number of examples done after each shard.
pub fn synthesize(body: &Embodiment, template: &Template, opts: &SynthOptions, progress: &(dyn Fn(u64) + Sync)) -> Result<Manifest, SynthError> {
    if opts.n == 0 {
        return Err(SynthError::Invalid("N = 0: nothing to synthesize; expected N >= 1".into()));
    }
    if opts.shard_size == 0 {
        return Err(SynthError::Invalid("shard size 0; expected at least 1".into()));
    }
    let dir = &opts.out_dir;
    if dir.exists() && !dir.is_dir() {
        return Err(io_err(dir, "the output path exists and is a file, not a directory"));
    }
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, format!("cannot create the output directory: {e}")))?;
    // Held to the end: a second writer into this directory is refused, not interleaved.
    let _lock = crate::io::DirLock::acquire(dir)?;
    if !opts.force && dir.join(MANIFEST).exists() {
        let dataset = match std::fs::read(dir.join(MANIFEST)).ok().and_then(|b| serde_json::from_slice::<Manifest>(&b).ok()) {
            Some(m) => format!("{} pairs of `{}`", m.n, m.body),
            None => format!("an unreadable {MANIFEST}"),
        };
        return Err(SynthError::Exists { dir: dir.clone(), dataset });
    }
    for p in crate::io::remove_stale_temps(dir) {
        tracing::warn!("removed {}, left by an interrupted run whose process no longer runs", p.display());
    }
    let sampler = Sampler::new(&body.model, template);
    let n_shards = opts.n.div_ceil(opts.shard_size as u64) as usize;
    // A pipeline of two stages: while the writer thread writes and hashes shard
    // s, rayon's pool generates shard s + 1 into the same reused buffers.
    let (temps, shards) = std::thread::scope(|scope| -> Result<Written, SynthError> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, usize, Vec<u8>)>(1);
        let writer = scope.spawn(move || write_shards(dir, rx, opts.shard_size as u64, progress));
        let mut shard = Shard::empty(sampler.dof());
        let mut failed = None;
        for s in 0..n_shards {
            let start = s as u64 * opts.shard_size as u64;
            let count = (opts.n - start).min(opts.shard_size as u64) as usize;
            shard.generate_into(&sampler, opts.seed, start, count);
            match shard.to_bytes() {
                // a closed channel means the writer failed; its error is returned below
                Ok(bytes) => {
                    if tx.send((s, count, bytes)).is_err() {
                        break;
                    }
                }
                Err(e) => {
                    failed = Some(SynthError::Invalid(e));
                    break;
                }
            }
        }
        drop(tx);
        let written = writer.join().unwrap_or_else(|_| Err(SynthError::Invalid("the shard writer thread panicked".into())));
        match (written, failed) {
            (Ok((temps, _)), Some(e)) => {
                remove_temps(&temps);
                Err(e)
            }
            (r, _) => r,
        }
    })?;
    let model = &body.model;
    let manifest = Manifest {
        format: FORMAT,
        body: model.name.clone(),
        body_hash: body.content_hash.clone(),
        template_hash: template.content_hash(),
        template_points: template.len(),
        seed: opts.seed,
        n: opts.n,
        shard_size: opts.shard_size as u64,
        dof: model.dof(),
        k_max: K_MAX,
        layout: model
            .layout
            .slots
            .iter()
            .map(|s| SlotInfo { name: s.name.clone(), lower: s.lower.is_finite().then_some(s.lower), upper: s.upper.is_finite().then_some(s.upper) })
            .collect(),
        params: serde_json::json!({
            "base_half_extent_m": super::BASE_HALF_EXTENT_M,
            "k_min": super::K_MIN, "k_max": K_MAX,
            "sd_translation_m": super::SD_TRANSLATION_M,
            "sd_rotation_deg": super::SD_ROTATION_DEG,
            "sd_joint_fraction_of_range": super::SD_JOINT_FRACTION_OF_RANGE,
            "rng": "xoshiro256++ per example, seeded through SplitMix64 from (seed, example index)",
        }),
        shards,
    };
    let manifest_text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
    // Commit: the old manifest goes first, so a crash here never leaves a manifest naming mixed shards.
    let manifest_path = dir.join(MANIFEST);
    if manifest_path.exists() {
        if let Err(e) = std::fs::remove_file(&manifest_path) {
            remove_temps(&temps);
            return Err(io_err(&manifest_path, e));
        }
    }
    for (t, f) in &temps {
        std::fs::rename(t, f).map_err(|e| {
            remove_temps(&temps);
            io_err(f, e)
        })?;
    }
    // Shards of an earlier, larger dataset in the same directory.
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("shard-") && name.ends_with(".safetensors") && !manifest.shards.iter().any(|s| s.file == name) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    write_atomic(&manifest_path, manifest_text.as_bytes()).map_err(|e| io_err(&manifest_path, e))?;
    Ok(manifest)
}

/// A dataset directory written by [`synthesize`].
pub struct Dataset {
    pub dir: PathBuf,
    pub manifest: Manifest,
}

impl Dataset {
    pub fn open(dir: &Path) -> Result<Dataset, SynthError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, format!("cannot read the dataset manifest: {e}")))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| io_err(&path, format!("not a KITE dataset manifest: {e}")))?;
        if manifest.format != FORMAT {
            return Err(io_err(&path, format!("dataset format {}; this KITE reads format {FORMAT}", manifest.format)));
        }
        Ok(Dataset { dir: dir.to_path_buf(), manifest })
    }

    /// Shard `i`, after checking its bytes against the manifest's SHA-256 (every
    /// reader does: a flipped byte is never trained on).
    pub fn shard(&self, i: usize) -> Result<Shard, SynthError> {
        let info = self.manifest.shards.get(i).ok_or_else(|| SynthError::Invalid(format!("shard {i} out of range")))?;
        let p = self.dir.join(&info.file);
        let bytes = std::fs::read(&p).map_err(|e| io_err(&p, format!("shard {i} of the manifest: {e}")))?;
        if sha256_hex(&bytes) != info.sha256 {
            return Err(io_err(&p, format!("shard {i}: SHA-256 mismatch: the shard is corrupt or was changed (`kite synth --verify {}`)", self.dir.display())));
        }
        let s = Shard::from_file_bytes(&p, bytes, self.manifest.dof)?;
        if s.n as u64 != info.n {
            return Err(io_err(&self.dir.join(&info.file), format!("{} examples; the manifest says {}", s.n, info.n)));
        }
        Ok(s)
    }

    /// Checks every shard against the manifest, in order, and names the first
    /// that fails: its SHA-256, that it parses with the manifest's DOF and holds
    /// the number of examples the manifest gives it; then that the shards add up
    /// to the manifest's `n` in `ceil(n / shard_size)` shards (an edited count).
    pub fn verify(&self) -> Result<(), SynthError> {
        let m = &self.manifest;
        for i in 0..m.shards.len() {
            self.shard(i)?;
        }
        let total: u64 = m.shards.iter().map(|s| s.n).sum();
        let expected_shards = if m.shard_size == 0 { 0 } else { m.n.div_ceil(m.shard_size) as usize };
        if total != m.n || m.shards.len() != expected_shards {
            return Err(io_err(
                &self.dir.join(MANIFEST),
                format!("the manifest says {} pairs in shards of {}, but lists {} shard(s) of {total} pairs: it was edited", m.n, m.shard_size, m.shards.len()),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::LineBuf;

    /// A shard holding a non-finite value is never turned into file bytes.
    #[test]
    fn a_shard_with_a_non_finite_value_is_refused() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        let body = crate::embodiment::Embodiment::load(root.join("embodiments/robotiq_2f85.yaml")).unwrap();
        let template = crate::geometry::Template::build(&body, 64, 0).unwrap();
        let sampler = crate::synth::Sampler::new(&body.model, &template);
        let mut shard = super::Shard::empty(sampler.dof());
        shard.generate_into(&sampler, 0, 0, 4);
        assert!(shard.to_bytes().is_ok());
        let d = sampler.dof();
        shard.q_init[2 * d + 1] = f32::NAN;
        let e = shard.to_bytes().unwrap_err();
        assert!(e.contains("example 2") && e.contains("q_init"), "{e}");
    }

    #[test]
    fn line_buffers_start_on_a_cache_line_and_resize_like_a_vec() {
        let mut b = LineBuf::filled(5, 1.5f32);
        let mut v = vec![1.5f32; 5];
        for (len, value) in [(100_000, 2.0), (3, 9.0), (17, -1.0), (0, 4.0), (40, 0.25)] {
            b.resize(len, value);
            v.resize(len, value);
            assert_eq!(&b[..], &v[..]);
            assert_eq!(b.as_ptr() as usize % 64, 0, "len {len}");
        }
        b[7] = 3.0;
        v[7] = 3.0;
        let c = LineBuf::from(v.clone());
        assert_eq!((&b[..], &c[..]), (&v[..], &v[..]));
        assert_eq!(c.as_ptr() as usize % 64, 0);
        let mut stale = LineBuf::filled(100, 5u8);
        stale.resize_for_overwrite(10);
        stale.resize_for_overwrite(200);
        assert!(stale[..100].iter().all(|&x| x == 5) && stale[100..].iter().all(|&x| x == 0));
        let bytes = LineBuf::filled(65, 7u8);
        assert_eq!((bytes.len(), bytes.iter().all(|&x| x == 7)), (65, true));
    }
}
