//! The registry of onboarded bodies: one JSON file (by default
//! `out/registry.json`, beside the other outputs) that `kite onboard` updates
//! and every command reads to find a body by its name: its YAML (absolute, so
//! the body loads from any directory), the latent checkpoint whose family holds
//! it, and its plugin. Writes take a lock on the file's folder and replace the
//! file atomically; a registry that cannot be read is reported, never overwritten.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Where commands look for the registry: `$KITE_REGISTRY` when set, else
/// `out/registry.json` (relative to the working directory, as the other default
/// outputs are; `kite onboard` writes it beside its latent root, `out/latent`).
pub fn default_path() -> PathBuf {
    match std::env::var_os("KITE_REGISTRY") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from("out").join("registry.json"),
    }
}

/// The registry `kite onboard` updates for a latent root: beside it
/// (`out/latent` -> `out/registry.json`).
pub fn beside(latent_root: &Path) -> PathBuf {
    latent_root.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).join("registry.json")
}

/// The registry's format version.
pub const FORMAT: u32 = 1;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Entry {
    /// The body's YAML, absolute.
    pub yaml: PathBuf,
    /// The body's content hash when it was onboarded (YAML, URDF, meshes).
    pub content_hash: String,
    /// The latent checkpoint directory whose family holds the body, absolute.
    pub checkpoint: PathBuf,
    /// That checkpoint's family, in its order.
    pub family: Vec<String>,
    /// The body's plugin decoder, absolute.
    pub plugin: PathBuf,
    /// The onboarding's report (`report.json`), absolute.
    pub report: PathBuf,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Registry {
    pub format: u32,
    /// Body name -> its latest onboarding.
    pub bodies: BTreeMap<String, Entry>,
}

#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    #[error("{path}: cannot read the registry of onboarded bodies: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a registry of onboarded bodies ({message}); move it aside and onboard again")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: cannot write the registry of onboarded bodies: {source}")]
    Write { path: PathBuf, source: std::io::Error },
}

/// The registry at `path` (empty when the file does not exist).
pub fn load(path: &Path) -> Result<Registry, RegistryError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Registry { format: FORMAT, ..Default::default() }),
        Err(source) => return Err(RegistryError::Read { path: path.to_path_buf(), source }),
    };
    let r: Registry = serde_json::from_str(&text).map_err(|e| RegistryError::Invalid { path: path.to_path_buf(), message: e.to_string() })?;
    if r.format != FORMAT {
        return Err(RegistryError::Invalid { path: path.to_path_buf(), message: format!("format {}, this KITE reads {FORMAT}", r.format) });
    }
    Ok(r)
}

/// Records (or replaces) body `name`'s entry, under a lock on the registry's
/// folder, writing the whole file atomically. The lock is released when the file handle drops.
pub fn record(path: &Path, name: &str, entry: Entry) -> Result<(), RegistryError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let write_err = |source| RegistryError::Write { path: path.to_path_buf(), source };
    std::fs::create_dir_all(dir).map_err(write_err)?;
    // A blocking flock on the folder: held for one read-modify-write, so two
    // onboardings that finish together wait for each other instead of losing an entry.
    let lock = std::fs::File::open(dir).map_err(write_err)?;
    lock.lock().map_err(write_err)?;
    let mut r = load(path)?;
    r.format = FORMAT;
    r.bodies.insert(name.to_string(), entry);
    let text = serde_json::to_string_pretty(&r).map_err(|e| write_err(std::io::Error::other(e)))?;
    crate::io::write_atomic(path, text.as_bytes()).map_err(write_err)
}

/// Body `name`'s entry in the registry at `path`, if any. A registry that cannot
/// be read is a warning here (the caller goes on as if it had no entry).
pub fn lookup(path: &Path, name: &str) -> Option<Entry> {
    match load(path) {
        Ok(r) => r.bodies.get(name).cloned(),
        Err(e) => {
            tracing::warn!("{e}");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(tag: &str) -> Entry {
        Entry {
            yaml: PathBuf::from(format!("/hands/{tag}.yaml")),
            content_hash: tag.into(),
            checkpoint: PathBuf::from("/out/latent/default/checkpoint"),
            family: vec![tag.into()],
            plugin: PathBuf::from(format!("/out/onboard/{tag}/p.so")),
            report: PathBuf::from(format!("/out/onboard/{tag}/report.json")),
        }
    }

    #[test]
    fn entries_are_recorded_replaced_and_kept_by_concurrent_writers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out").join("registry.json");
        assert!(load(&path).unwrap().bodies.is_empty(), "no file: an empty registry");
        assert_eq!(lookup(&path, "a"), None);
        record(&path, "a", entry("a")).unwrap();
        record(&path, "a", entry("a2")).unwrap();
        assert_eq!(lookup(&path, "a"), Some(entry("a2")), "the latest onboarding wins");
        std::thread::scope(|s| {
            for i in 0..8 {
                let path = &path;
                s.spawn(move || record(path, &format!("b{i}"), entry(&format!("b{i}"))).unwrap());
            }
        });
        let r = load(&path).unwrap();
        assert_eq!(r.bodies.len(), 9, "no writer lost another's entry: {:?}", r.bodies.keys().collect::<Vec<_>>());
        assert!(!std::fs::read_dir(path.parent().unwrap()).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().contains(".tmp")), "no temp file left");
    }

    #[test]
    fn a_registry_that_does_not_read_is_refused_and_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("registry.json");
        std::fs::write(&path, "{ not json").unwrap();
        assert!(matches!(load(&path), Err(RegistryError::Invalid { .. })));
        let e = record(&path, "a", entry("a")).unwrap_err();
        assert!(e.to_string().contains("registry.json") && e.to_string().contains("not a registry"), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{ not json", "left as it was");
        assert_eq!(lookup(&path, "a"), None, "a lookup goes on without it");
        std::fs::write(&path, r#"{"format": 9, "bodies": {}}"#).unwrap();
        assert!(load(&path).unwrap_err().to_string().contains("format 9"));
    }

    #[test]
    fn the_registry_of_a_latent_root_lies_beside_it() {
        assert_eq!(beside(Path::new("out/latent")), PathBuf::from("out/registry.json"));
        assert_eq!(beside(Path::new("latent")), PathBuf::from("./registry.json"));
    }
}
