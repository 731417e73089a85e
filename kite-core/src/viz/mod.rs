//! Small, dependency-light visualisation helpers shared by the pipeline stages.
//!
//! - [`png`]: multi-view orthographic renders of 3-D point/segment scenes to PNG
//!   (tiny-skia for rasterising, ab_glyph for text when a system font exists).
//! - [`mcap`]: an MCAP writer producing JSON-encoded messages with `jsonschema`
//!   schemas that Foxglove recognises (`foxglove.PointCloud`,
//!   `foxglove.SceneUpdate`), plus a generic channel for stage-specific messages.
//!
//! Every file is written atomically: the bytes go to a temporary file in the
//! destination directory, which is renamed into place only once complete.

pub mod bars;
pub mod mcap;
pub mod plot;
pub mod png;

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Errors from the visualisation writers. Every variant names the file involved.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error("viz: I/O error on {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("viz: cannot encode PNG {}: {message}", path.display())]
    PngEncode { path: PathBuf, message: String },
    #[error("viz: MCAP error writing {}: {source}", path.display())]
    Mcap {
        path: PathBuf,
        #[source]
        source: ::mcap::McapError,
    },
    #[error("viz: JSON error for {}: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("viz: invalid input for {}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

impl VizError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        VizError::Io { path: path.to_path_buf(), source }
    }
    pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> Self {
        VizError::Invalid { path: path.to_path_buf(), message: message.into() }
    }
    /// The file this error is about.
    pub fn path(&self) -> &Path {
        match self {
            VizError::Io { path, .. }
            | VizError::PngEncode { path, .. }
            | VizError::Mcap { path, .. }
            | VizError::Json { path, .. }
            | VizError::Invalid { path, .. } => path,
        }
    }
}

/// A unique temporary path next to `path` (same directory, so `rename` is atomic).
/// The name starts with `.` and ends in `.tmp` so it is easy to recognise.
pub(crate) fn temp_path_for(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "viz".to_string());
    let tmp_name = format!(".{name}.{}.{n}.tmp", std::process::id());
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(tmp_name),
        _ => PathBuf::from(tmp_name),
    }
}

/// Write `bytes` to `path` atomically (temp file in the same directory, fsync, rename).
/// On failure the temp file is removed; errors name `path`.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), VizError> {
    let tmp = temp_path_for(path);
    let result = (|| -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(VizError::io(path, e));
    }
    Ok(())
}

/// Why rendering an image failed, before the path is known.
pub(crate) enum RenderError {
    Invalid(String),
    Encode(String),
}

impl RenderError {
    /// The error for writing to `path`.
    pub(crate) fn at(self, path: &std::path::Path) -> VizError {
        match self {
            RenderError::Invalid(m) => VizError::invalid(path, m),
            RenderError::Encode(m) => VizError::PngEncode { path: path.to_path_buf(), message: m },
        }
    }
}
