//! Who may run code inside `kite`: plugin signatures and the trust store.
//!
//! A plugin is a shared library; loading it runs its initialisers inside the
//! host. A checksum anyone can recompute only detects damage, so `kite onboard`
//! also **signs** every plugin (ed25519) with a key of the machine that built
//! it, and the loader runs only plugins signed by a key in the **trust store**.
//!
//! Both live in the KITE configuration directory ([`config_dir`]):
//!
//! - `signing-key`: this machine's private key (the 32-byte ed25519 seed, hex),
//!   created on first use with mode 0600 (refused if anyone else may read it);
//!   its public key is added to the trust store when it is created, so a plugin
//!   emitted here runs here;
//! - `trusted-keys`: one trusted public key per line, `<64 hex digits> <label>`;
//!   `kite plugin trust add|list|remove` edits it (written atomically).
//!
//! The signature covers the SHA-256 of everything before the trailer, the
//! library and the payload (metadata, weights, the body's files), so an edited
//! and re-sealed plugin fails it ([`super::bundle`]).

use std::io::Write;
use std::path::{Path, PathBuf};

use ed25519_dalek::{Signer, SigningKey, VerifyingKey};

use super::PluginError;

/// The private key's file in the configuration directory.
pub const SIGNING_KEY_FILE: &str = "signing-key";
/// The trust store's file in the configuration directory.
pub const TRUSTED_KEYS_FILE: &str = "trusted-keys";
/// Domain separation of the signed message: what is signed is this, then the file's SHA-256.
pub const SIGNATURE_CONTEXT: &[u8] = b"KITE decoder plugin, ed25519 over SHA-256, v1\0";

fn err(path: &Path, m: impl std::fmt::Display) -> PluginError {
    PluginError::Trust(format!("{}: {m}", path.display()))
}

/// The KITE configuration directory: `$KITE_CONFIG_DIR`, else
/// `$XDG_CONFIG_HOME/kite`, else `$HOME/.config/kite`.
pub fn config_dir() -> Result<PathBuf, PluginError> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(d) = var("KITE_CONFIG_DIR") {
        return Ok(d);
    }
    if let Some(d) = var("XDG_CONFIG_HOME") {
        return Ok(d.join("kite"));
    }
    var("HOME")
        .map(|h| h.join(".config/kite"))
        .ok_or_else(|| PluginError::Trust("no configuration directory: set KITE_CONFIG_DIR (or HOME) to say where the signing key and trust store live".into()))
}

/// A public key as 64 lowercase hex digits.
pub fn key_hex(key: &VerifyingKey) -> String {
    hex(key.as_bytes())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex<const N: usize>(s: &str) -> Option<[u8; N]> {
    let s = s.trim();
    if s.len() != 2 * N || !s.is_ascii() {
        return None;
    }
    let mut out = [0u8; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

/// Parses a public key given as 64 hex digits.
pub fn parse_key(s: &str) -> Result<VerifyingKey, PluginError> {
    let bytes = unhex::<32>(s).ok_or_else(|| PluginError::Trust(format!("`{s}` is not a public key: expected 64 hex digits")))?;
    VerifyingKey::from_bytes(&bytes).map_err(|_| PluginError::Trust(format!("`{s}` is not a valid ed25519 public key")))
}

/// The message a plugin's signature signs: [`SIGNATURE_CONTEXT`], then `digest`.
pub fn signed_message(digest: &[u8; 32]) -> Vec<u8> {
    [SIGNATURE_CONTEXT, digest.as_slice()].concat()
}

/// Signs a file digest.
pub fn sign_digest(key: &SigningKey, digest: &[u8; 32]) -> [u8; 64] {
    key.sign(&signed_message(digest)).to_bytes()
}

/// Whether `signature` by `key` signs `digest` (strict verification).
pub fn verify_digest(key: &VerifyingKey, digest: &[u8; 32], signature: &[u8; 64]) -> bool {
    key.verify_strict(&signed_message(digest), &ed25519_dalek::Signature::from_bytes(signature)).is_ok()
}

/// This machine's signing key in `dir`, created on first use (mode 0600, its
/// public key added to the trust store as `label`); the bool says whether it was created now.
pub fn signing_key(dir: &Path, label: &str) -> Result<(SigningKey, bool), PluginError> {
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let path = dir.join(SIGNING_KEY_FILE);
    match std::fs::symlink_metadata(&path) {
        Ok(meta) => {
            if !meta.is_file() {
                return Err(err(&path, "not a regular file; expected this machine's private signing key"));
            }
            if meta.permissions().mode() & 0o077 != 0 {
                return Err(err(
                    &path,
                    format!(
                        "readable by others (mode {:o}); a private key must be mode 0600: `chmod 600 {}`",
                        meta.permissions().mode() & 0o777,
                        path.display()
                    ),
                ));
            }
            let text = crate::io::read_input_file(&path, 1024).map_err(|e| err(&path, format!("cannot read: {e}")))?;
            let seed = std::str::from_utf8(&text).ok().and_then(unhex::<32>).ok_or_else(|| err(&path, "not a signing key: expected 64 hex digits"))?;
            Ok((SigningKey::from_bytes(&seed), false))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::create_dir_all(dir).map_err(|e| err(dir, format!("cannot create the configuration directory: {e}")))?;
            let mut seed = [0u8; 32];
            std::fs::File::open("/dev/urandom")
                .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut seed))
                .map_err(|e| err(Path::new("/dev/urandom"), format!("cannot draw a key: {e}")))?;
            let key = SigningKey::from_bytes(&seed);
            // Written whole to a private temp file (O_EXCL, mode 0600 from the start:
            // never a moment when others can read it), then linked into place, which
            // fails if another process linked its key first: a reader never sees a
            // half-written key, and two first uses agree on one key.
            let tmp = crate::io::temp_path(&path);
            let _ = std::fs::remove_file(&tmp);
            let written = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o600)
                .open(&tmp)
                .and_then(|mut f| f.write_all(format!("{}\n", hex(&seed)).as_bytes()).and_then(|_| f.sync_all()))
                .and_then(|_| std::fs::hard_link(&tmp, &path));
            let _ = std::fs::remove_file(&tmp);
            match written {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return signing_key(dir, label),
                Err(e) => return Err(err(&path, format!("cannot write: {e}"))),
            }
            let mut store = TrustStore::load(dir)?;
            store.add(key.verifying_key(), label);
            store.save()?;
            Ok((key, true))
        }
        Err(e) => Err(err(&path, format!("cannot read: {e}"))),
    }
}

/// The trusted public keys of a configuration directory.
#[derive(Debug, Clone, PartialEq)]
pub struct TrustStore {
    pub path: PathBuf,
    pub keys: Vec<(VerifyingKey, String)>,
}

impl TrustStore {
    /// Reads `dir`'s trust store (empty when it does not exist); a malformed line is named.
    pub fn load(dir: &Path) -> Result<TrustStore, PluginError> {
        let path = dir.join(TRUSTED_KEYS_FILE);
        let mut keys = Vec::new();
        if path.exists() {
            let bytes = crate::io::read_input_file(&path, 1 << 20).map_err(|e| err(&path, format!("cannot read: {e}")))?;
            let text = String::from_utf8(bytes).map_err(|_| err(&path, "not UTF-8 text"))?;
            for (i, line) in text.lines().enumerate() {
                let line = line.trim();
                if line.is_empty() || line.starts_with('#') {
                    continue;
                }
                let (k, label) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
                let key = parse_key(k).map_err(|e| err(&path, format!("line {}: {e}", i + 1)))?;
                keys.push((key, label.trim().to_string()));
            }
        }
        Ok(TrustStore { path, keys })
    }

    pub fn contains(&self, key: &VerifyingKey) -> bool {
        self.keys.iter().any(|(k, _)| k == key)
    }

    /// The label a trusted key was added with.
    pub fn label(&self, key: &VerifyingKey) -> Option<&str> {
        self.keys.iter().find(|(k, _)| k == key).map(|(_, l)| l.as_str())
    }

    /// Adds `key` (or relabels it); returns whether it was new.
    pub fn add(&mut self, key: VerifyingKey, label: &str) -> bool {
        let label = label.split_whitespace().collect::<Vec<_>>().join(" ");
        match self.keys.iter_mut().find(|(k, _)| *k == key) {
            Some(entry) => {
                entry.1 = label;
                false
            }
            None => {
                self.keys.push((key, label));
                true
            }
        }
    }

    /// Removes `key`; returns whether it was there.
    pub fn remove(&mut self, key: &VerifyingKey) -> bool {
        let n = self.keys.len();
        self.keys.retain(|(k, _)| k != key);
        self.keys.len() != n
    }

    /// Writes the store atomically.
    pub fn save(&self) -> Result<(), PluginError> {
        if let Some(d) = self.path.parent() {
            std::fs::create_dir_all(d).map_err(|e| err(d, format!("cannot create: {e}")))?;
        }
        let mut text = String::from("# Public keys whose plugins `kite` loads (`kite plugin trust add|list|remove`).\n");
        for (k, label) in &self.keys {
            text.push_str(&format!("{} {label}\n", key_hex(k)));
        }
        crate::io::write_atomic(&self.path, text.as_bytes()).map_err(|e| err(&self.path, format!("cannot write: {e}")))
    }
}

/// What the loader accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct TrustPolicy {
    /// Keys whose plugins load.
    pub store: TrustStore,
    /// Development only: load unsigned or untrusted plugins too (the loader warns loudly).
    pub allow_unsigned: bool,
}

impl TrustPolicy {
    /// The trust store of [`config_dir`], unsigned plugins refused.
    pub fn from_config() -> Result<TrustPolicy, PluginError> {
        Ok(TrustPolicy { store: TrustStore::load(&config_dir()?)?, allow_unsigned: false })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_is_created_once_private_and_trusted() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let (key, created) = signing_key(dir.path(), "this machine").unwrap();
        assert!(created);
        let mode = std::fs::metadata(dir.path().join(SIGNING_KEY_FILE)).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        let (again, created) = signing_key(dir.path(), "this machine").unwrap();
        assert!(!created);
        assert_eq!(again.to_bytes(), key.to_bytes());
        let store = TrustStore::load(dir.path()).unwrap();
        assert!(store.contains(&key.verifying_key()));
        assert_eq!(store.label(&key.verifying_key()), Some("this machine"));
        // A key others can read is refused.
        std::fs::set_permissions(dir.path().join(SIGNING_KEY_FILE), std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = signing_key(dir.path(), "x").unwrap_err().to_string();
        assert!(e.contains("mode 644") && e.contains("chmod 600"), "{e}");
    }

    #[test]
    fn signatures_verify_only_for_their_digest_and_key() {
        let a = SigningKey::from_bytes(&[7u8; 32]);
        let b = SigningKey::from_bytes(&[9u8; 32]);
        let d = [1u8; 32];
        let s = sign_digest(&a, &d);
        assert!(verify_digest(&a.verifying_key(), &d, &s));
        assert!(!verify_digest(&b.verifying_key(), &d, &s));
        let mut other = d;
        other[0] ^= 1;
        assert!(!verify_digest(&a.verifying_key(), &other, &s));
    }

    #[test]
    fn the_store_round_trips_and_names_a_bad_line() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = TrustStore::load(dir.path()).unwrap();
        assert!(s.keys.is_empty());
        let k = SigningKey::from_bytes(&[3u8; 32]).verifying_key();
        assert!(s.add(k, "lab  robot\tone"));
        assert!(!s.add(k, "lab robot"));
        s.save().unwrap();
        let t = TrustStore::load(dir.path()).unwrap();
        assert_eq!(t.label(&k), Some("lab robot"));
        assert_eq!(parse_key(&key_hex(&k)).unwrap(), k);
        std::fs::write(dir.path().join(TRUSTED_KEYS_FILE), format!("{} ok\nnot-a-key x\n", key_hex(&k))).unwrap();
        let e = TrustStore::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("trusted-keys") && e.contains("line 2") && e.contains("64 hex digits"), "{e}");
        let mut t = t;
        assert!(t.remove(&k) && !t.remove(&k));
    }
}
