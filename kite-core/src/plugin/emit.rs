//! Writing a plugin file: the generic decoder library (built from
//! `plugins/decoder`) followed by one body's payload and the signed trailer,
//! written atomically and made executable.

use std::path::{Path, PathBuf};

use super::bundle::{has_trailer, is_elf, seal_signed};
use super::runtime::RuntimeDecoder;
use super::PluginError;

/// File name of the generic decoder library cargo builds.
pub const GENERIC_LIBRARY: &str = "libkite_decoder_plugin.so";

/// Where the generic library is: `$KITE_PLUGIN_LIBRARY`, else beside the running executable.
pub fn generic_library() -> Result<PathBuf, PluginError> {
    if let Some(p) = std::env::var_os("KITE_PLUGIN_LIBRARY") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().map_err(|e| PluginError::Invalid(format!("cannot locate the kite executable: {e}")))?;
    let p = exe.parent().unwrap_or(Path::new(".")).join(GENERIC_LIBRARY);
    if !p.exists() {
        return Err(PluginError::Invalid(format!(
            "{}: the generic decoder plugin library is missing; build it with `cargo build --release -p kite-decoder-plugin` (the ./kite wrapper does), or set KITE_PLUGIN_LIBRARY",
            p.display()
        )));
    }
    Ok(p)
}

/// Writes the plugin of `decoder` to `out`, signed by `key` ([`super::trust`]).
pub fn emit(decoder: &RuntimeDecoder, library: &Path, out: &Path, key: &ed25519_dalek::SigningKey) -> Result<u64, PluginError> {
    let lib = std::fs::read(library).map_err(|e| PluginError::Invalid(format!("{}: cannot read the generic plugin library: {e}", library.display())))?;
    if !is_elf(&lib) {
        return Err(PluginError::Invalid(format!("{}: not a shared library", library.display())));
    }
    if has_trailer(&lib) {
        return Err(PluginError::Invalid(format!("{}: already carries a payload; expected the generic library", library.display())));
    }
    let payload = decoder.to_bundle()?.to_bytes()?;
    let file = seal_signed(&lib, &payload, key);
    if let Some(d) = out.parent() {
        std::fs::create_dir_all(d).map_err(|e| PluginError::Invalid(format!("{}: {e}", d.display())))?;
    }
    crate::io::write_atomic(out, &file).map_err(|e| PluginError::Invalid(format!("{}: {e}", out.display())))?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(out, std::fs::Permissions::from_mode(0o755)).map_err(|e| PluginError::Invalid(format!("{}: {e}", out.display())))?;
    Ok(file.len() as u64)
}
