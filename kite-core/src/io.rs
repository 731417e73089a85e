//! File output shared by the stages: atomic writes (temp file in the target
//! directory, then rename, so a reader never sees a half-written file) and a
//! small safetensors layer (named little-endian tensors, one JSON metadata
//! entry so that the bytes are reproducible).

use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

/// A temp path beside `path` (same directory, so the rename is atomic).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `bytes` to `path` atomically. On failure nothing is left behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_data()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Appends `text` to the file at `path` (created if missing), e.g. a line of a `metrics.jsonl`.
pub fn append_text(path: &Path, text: &str) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
    f.write_all(text.as_bytes())
}

/// One tensor to write: dtype, shape and little-endian bytes (borrowed from
/// the values on a little-endian machine, so serialising copies them once).
pub struct Tensor<'a> {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub data: Cow<'a, [u8]>,
}

/// `v` as little-endian bytes: a view of its memory on a little-endian machine, a copy otherwise.
fn le_bytes<'a, T: bytemuck::Pod, const N: usize>(v: &'a [T], to_le: impl Fn(&T) -> [u8; N]) -> Cow<'a, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(v))
    } else {
        Cow::Owned(v.iter().flat_map(to_le).collect())
    }
}

impl<'a> Tensor<'a> {
    pub fn f32(shape: Vec<usize>, v: &'a [f32]) -> Self {
        Tensor { dtype: Dtype::F32, shape, data: le_bytes(v, |x| x.to_le_bytes()) }
    }
    pub fn f64(shape: Vec<usize>, v: &'a [f64]) -> Self {
        Tensor { dtype: Dtype::F64, shape, data: le_bytes(v, |x| x.to_le_bytes()) }
    }
    pub fn i32(shape: Vec<usize>, v: &'a [i32]) -> Self {
        Tensor { dtype: Dtype::I32, shape, data: le_bytes(v, |x| x.to_le_bytes()) }
    }
    pub fn u8(shape: Vec<usize>, v: &'a [u8]) -> Self {
        Tensor { dtype: Dtype::U8, shape, data: Cow::Borrowed(v) }
    }
}

/// Serialises tensors (sorted by name by safetensors) with one metadata entry `kite` = `meta`.
pub fn safetensors_bytes(tensors: Vec<(&str, Tensor<'_>)>, meta: &str) -> Result<Vec<u8>, String> {
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|(n, t)| Ok((n.to_string(), TensorView::new(t.dtype, t.shape.clone(), &t.data).map_err(|e| format!("tensor `{n}`: {e}"))?)))
        .collect::<Result<_, String>>()?;
    let mut info = HashMap::new();
    info.insert("kite".to_string(), meta.to_string());
    safetensors::serialize(views, Some(info)).map_err(|e| e.to_string())
}

/// A read safetensors file.
pub struct TensorFile {
    bytes: Vec<u8>,
}

impl TensorFile {
    pub fn read(path: &Path) -> Result<Self, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
        SafeTensors::deserialize(&bytes).map_err(|e| format!("not a valid safetensors file: {e}"))?;
        Ok(TensorFile { bytes })
    }
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Self, String> {
        SafeTensors::deserialize(&bytes).map_err(|e| format!("not a valid safetensors file: {e}"))?;
        Ok(TensorFile { bytes })
    }
    /// Tensor names, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut n: Vec<String> = self.st().names().into_iter().map(|s| s.to_string()).collect();
        n.sort();
        n
    }
    fn st(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).expect("validated in read")
    }
    pub fn meta(&self) -> Option<String> {
        let (_, m) = SafeTensors::read_metadata(&self.bytes).ok()?;
        m.metadata().as_ref()?.get("kite").cloned()
    }
    fn raw(&self, name: &str, dtype: Dtype) -> Result<(Vec<usize>, Vec<u8>), String> {
        let st = self.st();
        let t = st.tensor(name).map_err(|_| format!("no tensor `{name}`"))?;
        if t.dtype() != dtype {
            return Err(format!("tensor `{name}` is {:?}; expected {dtype:?}", t.dtype()));
        }
        Ok((t.shape().to_vec(), t.data().to_vec()))
    }
    pub fn f64(&self, name: &str) -> Result<(Vec<usize>, Vec<f64>), String> {
        let (s, d) = self.raw(name, Dtype::F64)?;
        Ok((s, d.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()))
    }
    pub fn f32(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>), String> {
        let (s, d) = self.raw(name, Dtype::F32)?;
        Ok((s, d.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()))
    }
    pub fn i32(&self, name: &str) -> Result<(Vec<usize>, Vec<i32>), String> {
        let (s, d) = self.raw(name, Dtype::I32)?;
        Ok((s, d.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect()))
    }
    pub fn u8(&self, name: &str) -> Result<(Vec<usize>, Vec<u8>), String> {
        self.raw(name, Dtype::U8)
    }
}
