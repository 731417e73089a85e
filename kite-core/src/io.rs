//! File output shared by the stages: atomic writes (temp file in the target
//! directory, then rename, so a reader never sees a half-written file) and a
//! small safetensors layer (named little-endian tensors, one JSON metadata
//! entry so that the bytes are reproducible).

use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

/// Largest YAML input KITE reads (bodies, tasks, recipes): real ones are a few KiB.
pub const MAX_YAML_BYTES: u64 = 1 << 20;
/// Largest URDF (or MJCF scene) KITE reads.
pub const MAX_MODEL_FILE_BYTES: u64 = 64 << 20;
/// Deepest nesting of YAML flow collections (`[` / `{`) KITE parses: the YAML
/// parser's time grows faster than the input with the depth.
pub const MAX_YAML_FLOW_DEPTH: usize = 64;

/// Reads an input file after checking, without opening it, that it is a
/// regular file (a FIFO or a device would block or never end) of at most
/// `max_bytes`. The error is an `InvalidInput` io::Error saying which check failed.
pub fn read_input_file(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a regular file (a directory, FIFO or device)"));
    }
    if meta.len() > max_bytes {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{} bytes; at most {max_bytes} are read", meta.len())));
    }
    std::fs::read(path)
}

/// [`read_input_file`] for YAML text ([`MAX_YAML_BYTES`], UTF-8, flow
/// collections nested at most [`MAX_YAML_FLOW_DEPTH`] deep, outside quotes and comments).
pub fn read_yaml_input(path: &Path) -> std::io::Result<String> {
    let bytes = read_input_file(path, MAX_YAML_BYTES)?;
    let text = String::from_utf8(bytes).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))?;
    if let Some(line) = flow_depth_exceeded(&text, MAX_YAML_FLOW_DEPTH) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("line {line}: flow collections nested more than {MAX_YAML_FLOW_DEPTH} deep"),
        ));
    }
    Ok(text)
}

/// The 1-based line where `[` / `{` nesting (outside quotes and `#` comments) first passes `max`.
fn flow_depth_exceeded(text: &str, max: usize) -> Option<usize> {
    let (mut depth, mut line) = (0usize, 1usize);
    let mut quote: Option<char> = None;
    let mut comment = false;
    for c in text.chars() {
        match (c, quote) {
            ('\n', _) => {
                line += 1;
                comment = false;
            }
            _ if comment => {}
            (q, Some(open)) if q == open => quote = None,
            (_, Some(_)) => {}
            ('"' | '\'', None) => quote = Some(c),
            ('#', None) => comment = true,
            ('[' | '{', None) => {
                depth += 1;
                if depth > max {
                    return Some(line);
                }
            }
            (']' | '}', None) => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    None
}

/// A temp path beside `path` (same directory, so the rename is atomic).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Whether process `pid` is alive (signal 0 reaches it, or exists but is not ours).
fn process_alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 sends nothing; it only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Removes the [`temp_path`] leftovers in `dir` of processes that no longer
/// run (a run killed mid-write), and returns what it removed. A temp file of a
/// live process (another run writing now, or this one) is kept.
pub fn remove_stale_temps(dir: &Path) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return removed };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name.strip_prefix('.').and_then(|n| n.rsplit_once(".tmp-")).and_then(|(_, pid)| pid.parse::<i32>().ok()) else { continue };
        if pid > 0
            && pid != std::process::id() as i32
            && !process_alive(pid)
            && e.file_type().is_ok_and(|t| t.is_file())
            && std::fs::remove_file(e.path()).is_ok()
        {
            removed.push(e.path());
        }
    }
    removed.sort();
    removed
}

/// An exclusive advisory lock (`flock`) on an output directory, held until the
/// value is dropped or the process ends (the kernel releases it even after a
/// kill, so a crashed run never leaves a stale lock). The directory itself is
/// locked: no lock file is added to it. Two writers into one directory (two
/// `kite synth`, two trainings) would otherwise interleave their files; the
/// second is refused with [`LockError::Busy`], naming the holder.
#[derive(Debug)]
pub struct DirLock {
    _handle: std::fs::File,
    pub dir: PathBuf,
}

/// Why an output directory could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process (or another handle of this one) holds the directory.
    #[error("{}: the output directory is in use by {holder}; wait for it to finish or choose another output directory", dir.display())]
    Busy { dir: PathBuf, holder: String },
    #[error("{}: cannot lock the output directory: {message}", dir.display())]
    Io { dir: PathBuf, message: String },
}

impl DirLock {
    /// Creates `dir` if needed and locks it, without waiting.
    pub fn acquire(dir: &Path) -> Result<DirLock, LockError> {
        let io = |e: std::io::Error| LockError::Io { dir: dir.to_path_buf(), message: e.to_string() };
        if dir.exists() && !dir.is_dir() {
            return Err(LockError::Io { dir: dir.to_path_buf(), message: "the output path exists and is not a directory".into() });
        }
        std::fs::create_dir_all(dir).map_err(io)?;
        let handle = std::fs::File::open(dir).map_err(io)?;
        match handle.try_lock() {
            Ok(()) => Ok(DirLock { _handle: handle, dir: dir.to_path_buf() }),
            Err(std::fs::TryLockError::WouldBlock) => Err(LockError::Busy { dir: dir.to_path_buf(), holder: lock_holder(&handle) }),
            Err(std::fs::TryLockError::Error(e)) => Err(io(e)),
        }
    }
}

/// Who holds the `flock` on the file behind `handle`, from `/proc/locks` (Linux:
/// the holder's PID by inode) and the holder's command line; "another process"
/// where that cannot be read.
fn lock_holder(handle: &std::fs::File) -> String {
    use std::os::unix::fs::MetadataExt;
    let Ok(inode) = handle.metadata().map(|m| m.ino()) else { return "another process".into() };
    let locks = std::fs::read_to_string("/proc/locks").unwrap_or_default();
    // "1: FLOCK  ADVISORY  WRITE 4242 08:01:1234567 0 EOF"
    let pid = locks.lines().find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        let at = f.iter().position(|w| *w == "FLOCK")?;
        let (pid, id) = (f.get(at + 3)?, f.get(at + 4)?);
        (id.rsplit(':').next()?.parse::<u64>().ok()? == inode).then(|| pid.parse::<u32>().ok()).flatten()
    });
    let Some(pid) = pid else { return "another process".into() };
    let cmd = std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| b.split(|&c| c == 0).filter(|a| !a.is_empty()).map(|a| String::from_utf8_lossy(a).into_owned()).collect::<Vec<_>>().join(" "))
        .unwrap_or_default();
    let own = if pid == std::process::id() { ", this process" } else { "" };
    if cmd.is_empty() {
        format!("process {pid}{own}")
    } else {
        format!("process {pid}{own} (`{}`)", cmd.chars().take(160).collect::<String>())
    }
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

#[cfg(test)]
mod input_tests {
    use super::*;

    #[test]
    fn flow_depth_counts_brackets_outside_quotes_and_comments() {
        assert_eq!(flow_depth_exceeded("a: [[1, 2], {b: [3]}]\n", 3), None);
        assert_eq!(flow_depth_exceeded("a: [[[[1]]]]\n", 3), Some(1));
        assert_eq!(flow_depth_exceeded("a: 1\nb: {c: {d: {e: 1}}}\n", 2), Some(2));
        // Brackets in quoted scalars and comments do not count.
        assert_eq!(flow_depth_exceeded("a: \"[[[[\"\nb: '{{{{'\n# [[[[\n", 3), None);
    }

    #[test]
    fn a_locked_directory_is_refused_naming_its_holder_and_free_after_the_drop() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let first = DirLock::acquire(&out).unwrap();
        assert!(out.is_dir(), "acquire creates the directory");
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0, "no lock file is added");
        match DirLock::acquire(&out) {
            Err(LockError::Busy { dir, holder }) => {
                assert_eq!(dir, out);
                assert!(holder.contains(&std::process::id().to_string()), "{holder}");
            }
            other => panic!("expected Busy, got {other:?}"),
        }
        drop(first);
        // Free again once dropped (a child another test forks in this process shares the
        // descriptor until it execs, so allow a moment).
        let again = (0..200).find_map(|_| {
            DirLock::acquire(&out).ok().or_else(|| {
                std::thread::sleep(std::time::Duration::from_millis(5));
                None
            })
        });
        assert!(again.is_some(), "the directory stayed locked after the lock was dropped");
        let file = dir.path().join("f");
        std::fs::write(&file, "x").unwrap();
        assert!(matches!(DirLock::acquire(&file), Err(LockError::Io { .. })));
    }

    #[test]
    fn stale_temps_of_dead_processes_are_removed_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        // A process that has exited: a child we waited for.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = dir.path().join(format!(".shard-00000.safetensors.tmp-{dead}"));
        let ours = temp_path(&dir.path().join("shard-00001.safetensors"));
        let parent = dir.path().join(format!(".manifest.json.tmp-{}", std::os::unix::process::parent_id()));
        let other = dir.path().join("shard-00000.safetensors");
        for p in [&stale, &ours, &parent, &other] {
            std::fs::write(p, b"x").unwrap();
        }
        assert_eq!(remove_stale_temps(dir.path()), vec![stale.clone()]);
        assert!(!stale.exists() && ours.exists() && parent.exists() && other.exists());
    }

    #[test]
    fn input_files_are_checked_for_kind_and_size_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        let big = dir.path().join("big.yaml");
        std::fs::write(&big, vec![b'a'; 2048]).unwrap();
        let e = read_input_file(&big, 1024).unwrap_err();
        assert!(e.to_string().contains("2048 bytes; at most 1024"), "{e}");
        assert_eq!(read_input_file(&big, 4096).unwrap().len(), 2048);
        let e = read_input_file(dir.path(), 1024).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
    }
}
