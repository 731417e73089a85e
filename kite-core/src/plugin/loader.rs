//! The runtime's side of the plugin ABI: loads a plugin file with libloading
//! after checking it (ELF header, trailer, checksum, signature by a trusted
//! key: [`super::trust`]), checks the ABI table (magic, version, size) before
//! using it, opens a decoder, and refuses a plugin built for another body than
//! the one being driven. The library stays loaded as long as the [`Plugin`]
//! lives; the decoder handle is closed first.
//!
//! The file is read once, through one descriptor; the checks run on those
//! bytes, and the dynamic loader maps exactly them: a private copy written
//! with O_EXCL into a fresh directory only this user can enter (mode 0700),
//! removed when the plugin is dropped. The path given is never opened again,
//! so a file swapped in after the check is never run.

use std::ffi::c_void;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::abi::*;
use super::bundle::{unseal_signed, BundleMeta};
use super::trust::{key_hex, TrustPolicy};
use super::PluginError;
use crate::embodiment::Embodiment;

/// Largest plugin file the loader reads (real ones are tens of MB).
pub const MAX_PLUGIN_BYTES: u64 = 1 << 30;

/// A loaded, open decoder plugin.
pub struct Plugin {
    api: *const KitePluginApi,
    handle: *mut c_void,
    pub info: KitePluginInfo,
    meta: Option<BundleMeta>,
    pub path: PathBuf,
    /// The key whose signature verified (None: an unsigned plugin, loaded because unsigned ones were allowed).
    pub signer: Option<ed25519_dalek::VerifyingKey>,
    /// The signer's label in the trust store (None when it is not trusted).
    pub signer_label: Option<String>,
    /// Seconds spent reading and verifying the file (checksum and signature), before the dynamic loader ran.
    pub verify_seconds: f64,
    // Unloaded after `Drop::drop` closed the handle.
    _lib: libloading::Library,
    // Last: the private copy the dynamic loader mapped, removed after the library is unloaded.
    _private: tempfile::TempDir,
}

fn bad(path: &Path, m: impl std::fmt::Display) -> PluginError {
    PluginError::Invalid(format!("{}: {m}", path.display()))
}

impl Plugin {
    /// Loads and opens a plugin file that `policy` trusts.
    pub fn load(path: &Path, policy: &TrustPolicy) -> Result<Plugin, PluginError> {
        Self::load_checked_then(path, policy, &|| {})
    }

    /// [`Self::load`], calling `between` after the file was read and verified and
    /// before anything is loaded (tests swap the file there to show it is never reopened).
    #[doc(hidden)]
    pub fn load_checked_then(path: &Path, policy: &TrustPolicy, between: &dyn Fn()) -> Result<Plugin, PluginError> {
        let t0 = std::time::Instant::now();
        let path = &std::fs::canonicalize(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
        // One descriptor: the bytes checked are the bytes loaded.
        let mut file = std::fs::File::open(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
        let meta = file.metadata().map_err(|e| bad(path, format!("cannot read: {e}")))?;
        if !meta.is_file() {
            return Err(bad(path, "not a regular file; expected a plugin written by `kite onboard`"));
        }
        if meta.len() > MAX_PLUGIN_BYTES {
            return Err(bad(path, format!("{} bytes; a plugin is at most {MAX_PLUGIN_BYTES}", meta.len())));
        }
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        Read::by_ref(&mut file).take(MAX_PLUGIN_BYTES + 1).read_to_end(&mut bytes).map_err(|e| bad(path, format!("cannot read: {e}")))?;
        drop(file);
        // Checked before the dynamic loader sees any byte: a truncated, altered,
        // re-sealed, unsigned or untrusted plugin is refused without running its code.
        let signer = unseal_signed(path, &bytes)?.signer;
        let signer_label = signer.and_then(|k| policy.store.label(&k).map(str::to_string));
        match (signer, &signer_label) {
            (_, Some(_)) => {}
            (None, None) if policy.allow_unsigned => {
                eprintln!("WARNING: {}: an UNSIGNED plugin is loaded because unsigned plugins are allowed (--allow-unsigned); its code runs inside kite", path.display());
            }
            (Some(k), None) if policy.allow_unsigned => {
                eprintln!(
                    "WARNING: {}: a plugin signed by the UNTRUSTED key {} is loaded because --allow-unsigned was given; its code runs inside kite",
                    path.display(),
                    key_hex(&k)
                );
            }
            (None, None) => {
                return Err(PluginError::Trust(format!(
                    "{}: the plugin is not signed, so its code is not run; emit it again with this KITE (`kite onboard` signs every plugin), or pass --allow-unsigned for development",
                    path.display()
                )))
            }
            (Some(k), None) => {
                let hex = key_hex(&k);
                return Err(PluginError::Trust(format!(
                    "{}: signed by key {hex}, which is not in the trust store ({}), so its code is not run. If you trust whoever built it: `kite plugin trust add {hex} --label NAME` (or `kite plugin trust add {}`)",
                    path.display(),
                    policy.store.path.display(),
                    path.display()
                )));
            }
        }
        let verify_seconds = t0.elapsed().as_secs_f64();
        between();
        let private = tempfile::Builder::new()
            .prefix("kite-plugin-")
            .tempdir()
            .map_err(|e| bad(path, format!("cannot create a private directory to load it from: {e}")))?;
        let copy = private.path().join(path.file_name().unwrap_or(std::ffi::OsStr::new("plugin.so")));
        {
            use std::os::unix::fs::OpenOptionsExt;
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o500)
                .open(&copy)
                .map_err(|e| bad(&copy, format!("cannot write the private copy: {e}")))?;
            f.write_all(&bytes).map_err(|e| bad(&copy, format!("cannot write the private copy: {e}")))?;
        }
        drop(bytes);
        // SAFETY: loading a library runs its initialisers; these are the bytes
        // that passed the checksum and a trusted key's signature (or an explicit
        // --allow-unsigned), in a private copy nobody else can replace.
        let lib = unsafe { libloading::Library::new(&copy) }.map_err(|e| {
            bad(path, format!("cannot be loaded as a shared library: {e} (loaded from a private copy in {}; if that file system is mounted noexec, set TMPDIR to one that is not)", private.path().display()))
        })?;
        // SAFETY: the symbol's type is the ABI's entry function; checked by name only,
        // so the table's header is verified before any other field is read.
        let entry: EntryFn =
            unsafe { *lib.get::<EntryFn>(ENTRY_SYMBOL).map_err(|_| bad(path, "missing symbol `kite_plugin_entry`: not a KITE decoder plugin"))? };
        // SAFETY: calling the plugin's entry (no arguments; returns a static table pointer).
        let api = unsafe { entry() };
        if api.is_null() {
            return Err(bad(path, "`kite_plugin_entry` returned null"));
        }
        // SAFETY: every ABI version's table starts with this header.
        let header = unsafe { &*(api as *const ApiHeader) };
        if header.magic != API_MAGIC {
            return Err(bad(path, "the plugin's ABI table has a wrong magic: not a KITE decoder plugin"));
        }
        if header.abi_version != ABI_VERSION {
            return Err(bad(
                path,
                format!(
                    "plugin ABI version {}; this runtime speaks version {ABI_VERSION}. Emit the plugin again with this KITE (`kite onboard`)",
                    header.abi_version
                ),
            ));
        }
        if (header.struct_size as usize) < std::mem::size_of::<KitePluginApi>() {
            return Err(bad(
                path,
                format!("plugin ABI table is {} bytes; version {ABI_VERSION} needs {}", header.struct_size, std::mem::size_of::<KitePluginApi>()),
            ));
        }
        // SAFETY: header checked; the table is static in the loaded library.
        let t = unsafe { &*api };
        let mut handle: *mut c_void = std::ptr::null_mut();
        // SAFETY: ABI call with a valid out pointer.
        let st = unsafe { (t.open)(&mut handle) };
        if st != STATUS_OK || handle.is_null() {
            let msg = read_string(|b, c, l| unsafe { (t.last_error)(std::ptr::null_mut(), b, c, l) }).unwrap_or_default();
            return Err(bad(path, format!("the plugin refused to open ({}): {msg}", status_name(st))));
        }
        // From here on, a failure must close the handle: build the Plugin first.
        let mut p = Plugin {
            api,
            handle,
            info: KitePluginInfo::default(),
            meta: None,
            path: path.to_path_buf(),
            signer,
            signer_label,
            verify_seconds,
            _lib: lib,
            _private: private,
        };
        let mut info = KitePluginInfo { struct_size: std::mem::size_of::<KitePluginInfo>() as u32, ..Default::default() };
        // SAFETY: ABI call with a valid out pointer sized by struct_size.
        p.check(unsafe { (t.info)(handle, &mut info) }, "info")?;
        p.info = info;
        let json = p.string(KEY_METADATA_JSON)?;
        p.meta = Some(serde_json::from_str(&json).map_err(|e| bad(path, format!("plugin metadata: {e}")))?);
        Ok(p)
    }

    /// The plugin's metadata (body, slots, latent space; read through the ABI).
    pub fn meta(&self) -> &BundleMeta {
        self.meta.as_ref().expect("set in load")
    }

    fn api(&self) -> &KitePluginApi {
        // SAFETY: checked in `load`; the library outlives `self`.
        unsafe { &*self.api }
    }

    fn check(&self, st: Status, what: &str) -> Result<(), PluginError> {
        if st == STATUS_OK {
            return Ok(());
        }
        let msg = read_string(|b, c, l| unsafe { (self.api().last_error)(self.handle, b, c, l) }).unwrap_or_default();
        Err(bad(&self.path, format!("{what}: {} {msg}", status_name(st))))
    }

    /// A metadata string through the ABI.
    pub fn string(&self, key: u32) -> Result<String, PluginError> {
        read_string(|b, c, l| unsafe { (self.api().string)(self.handle, key, b, c, l) })
            .map_err(|st| bad(&self.path, format!("string {key}: {}", status_name(st))))
    }

    /// Name of configuration slot `slot` through the ABI.
    pub fn slot_name(&self, slot: usize) -> Result<String, PluginError> {
        read_string(|b, c, l| unsafe { (self.api().slot_name)(self.handle, slot as u32, b, c, l) })
            .map_err(|st| bad(&self.path, format!("slot {slot}: {}", status_name(st))))
    }

    /// Limits of configuration slot `slot` through the ABI.
    pub fn slot_limits(&self, slot: usize) -> Result<(f64, f64), PluginError> {
        let (mut lo, mut hi) = (0.0, 0.0);
        // SAFETY: ABI call with valid out pointers.
        self.check(unsafe { (self.api().slot_limits)(self.handle, slot as u32, &mut lo, &mut hi) }, "slot_limits")?;
        Ok((lo, hi))
    }

    /// Refuses a plugin that was not built for `body` (by name and content hash).
    pub fn expect_body(&self, body: &Embodiment) -> Result<(), PluginError> {
        if self.meta().body != body.model.name {
            return Err(bad(
                &self.path,
                format!("this plugin decodes for body `{}`, but the runtime drives `{}` ({})", self.meta().body, body.model.name, body.path.display()),
            ));
        }
        if self.meta().content_hash != body.content_hash {
            return Err(bad(
                &self.path,
                format!(
                    "this plugin was built for another version of `{}` (content hash {}, the runtime's body has {}); onboard the body again",
                    body.model.name,
                    super::runtime::short(&self.meta().content_hash),
                    super::runtime::short(&body.content_hash)
                ),
            ));
        }
        Ok(())
    }

    /// q_goal = g(z, q_init) through the plugin.
    pub fn decode(&self, z: &[f32], q_init: &[f64]) -> Result<Vec<f64>, PluginError> {
        let mut out = vec![0.0; q_init.len()];
        // SAFETY: pointers and lengths of live slices; the plugin writes q_len values.
        let st = unsafe { (self.api().decode)(self.handle, z.as_ptr(), z.len(), q_init.as_ptr(), q_init.len(), out.as_mut_ptr()) };
        self.check(st, "decode")?;
        Ok(out)
    }

    /// z = psi(contacts) through the plugin.
    pub fn encode(&self, contacts: &[[f64; 6]]) -> Result<Vec<f32>, PluginError> {
        let mut z = vec![0.0f32; self.info.z_dim as usize];
        let flat: Vec<f64> = contacts.iter().flatten().copied().collect();
        // SAFETY: pointers and lengths of live slices.
        let st = unsafe { (self.api().encode)(self.handle, flat.as_ptr(), contacts.len(), z.as_mut_ptr(), z.len()) };
        self.check(st, "encode")?;
        Ok(z)
    }
}

impl Drop for Plugin {
    fn drop(&mut self) {
        if !self.handle.is_null() {
            // SAFETY: the handle came from this library's `open` and is closed once.
            unsafe {
                (self.api().close)(self.handle);
            }
            self.handle = std::ptr::null_mut();
        }
    }
}

/// Calls a string-returning ABI function with a growing buffer.
fn read_string(mut f: impl FnMut(*mut u8, usize, *mut usize) -> Status) -> Result<String, Status> {
    let mut cap = 256;
    loop {
        let mut buf = vec![0u8; cap];
        let mut len = 0usize;
        let st = f(buf.as_mut_ptr(), cap, &mut len);
        match st {
            STATUS_OK => {
                buf.truncate(len.min(cap));
                return Ok(String::from_utf8_lossy(&buf).into_owned());
            }
            STATUS_BUFFER_TOO_SMALL if len < (1 << 26) && len >= cap => cap = len + 1,
            s => return Err(s),
        }
    }
}
