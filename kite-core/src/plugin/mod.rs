//! Stage 5: plugin decoders. `kite onboard` emits one shared library per body
//! that carries its decoder (weights, kinematic model, template, body tokens)
//! behind a versioned C ABI ([`abi`]); the runtime loads it with libloading
//! ([`loader`]) and refuses wrong, foreign or damaged files.
//!
//! - [`abi`]: the C ABI (tables, status codes).
//! - [`bundle`]: the file layout (library + payload + signed, checksummed trailer).
//! - [`trust`]: plugin signatures, this machine's signing key and the trust store.
//! - [`runtime`]: the decoder at run time (the same code in-process and inside a plugin).
//! - [`loader`]: the runtime's loader.
//! - [`emit`]: writing a plugin file.

pub mod abi;
pub mod bundle;
pub mod emit;
pub mod loader;
pub mod runtime;
pub mod trust;

#[derive(Debug, thiserror::Error)]
pub enum PluginError {
    #[error("{0}")]
    Invalid(String),
    /// A plugin that is unsigned, signed by a key not in the trust store, or a
    /// signing key or trust store that cannot be used (names the file or key).
    #[error("{0}")]
    Trust(String),
}
