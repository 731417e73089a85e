//! The generic decoder plugin. `kite onboard` appends one body's payload to a
//! copy of this library (see `kite_core::plugin::bundle`); at `open` the
//! library finds its own file (dladdr), checks the trailer and checksum, and
//! rebuilds the decoder from the payload. Every export follows
//! `kite_core::plugin::abi`: C types only, a status code, panics caught.

use std::cell::RefCell;
use std::ffi::{c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;

use kite_core::plugin::abi::*;
use kite_core::plugin::bundle::{unseal, Bundle};
use kite_core::plugin::runtime::RuntimeDecoder;

struct Handle {
    decoder: Mutex<RuntimeDecoder>,
    last_error: Mutex<String>,
    metadata_json: String,
}

thread_local! {
    static OPEN_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
}

static API: KitePluginApi = KitePluginApi {
    magic: API_MAGIC,
    abi_version: ABI_VERSION,
    struct_size: std::mem::size_of::<KitePluginApi>() as u32,
    open: kite_open,
    close: kite_close,
    info: kite_info,
    string: kite_string,
    slot_name: kite_slot_name,
    slot_limits: kite_slot_limits,
    decode: kite_decode,
    encode: kite_encode,
    last_error: kite_last_error,
};

/// The plugin's one exported symbol: the ABI table.
#[no_mangle]
pub extern "C" fn kite_plugin_entry() -> *const KitePluginApi {
    &API
}

fn guard(f: impl FnOnce() -> Status) -> Status {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(STATUS_PANIC)
}

/// This library's own file.
fn own_path() -> Result<std::path::PathBuf, String> {
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    // SAFETY: dladdr with the address of a function in this library and a valid out struct.
    let ok = unsafe { libc::dladdr(kite_plugin_entry as *const c_void, &mut info) };
    if ok == 0 || info.dli_fname.is_null() {
        return Err("cannot find this plugin's own file (dladdr failed)".into());
    }
    // SAFETY: dladdr returns a NUL-terminated path.
    let s = unsafe { CStr::from_ptr(info.dli_fname) }.to_string_lossy().into_owned();
    Ok(std::path::PathBuf::from(s))
}

fn open_decoder() -> Result<RuntimeDecoder, String> {
    let path = own_path()?;
    let bytes = std::fs::read(&path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let (_, payload) = unseal(&path, &bytes).map_err(|e| e.to_string())?;
    let bundle = Bundle::from_bytes(payload).map_err(|e| e.to_string())?;
    if bundle.meta.abi_version != ABI_VERSION {
        return Err(format!("payload written for ABI version {}, this library is version {ABI_VERSION}", bundle.meta.abi_version));
    }
    RuntimeDecoder::from_bundle(bundle).map_err(|e| e.to_string())
}

unsafe extern "C" fn kite_open(out: *mut *mut c_void) -> Status {
    guard(|| {
        if out.is_null() {
            return STATUS_INVALID_ARGUMENT;
        }
        match open_decoder() {
            Ok(d) => {
                let metadata_json = serde_json_string(&d);
                let h = Box::new(Handle { decoder: Mutex::new(d), last_error: Mutex::new(String::new()), metadata_json });
                *out = Box::into_raw(h) as *mut c_void;
                STATUS_OK
            }
            Err(e) => {
                OPEN_ERROR.with(|s| *s.borrow_mut() = e);
                *out = std::ptr::null_mut();
                STATUS_BAD_PAYLOAD
            }
        }
    })
}

fn serde_json_string(d: &RuntimeDecoder) -> String {
    kite_core::plugin::bundle::meta_json(&d.meta)
}

unsafe fn handle<'a>(h: *mut c_void) -> Option<&'a Handle> {
    (h as *const Handle).as_ref()
}

fn fail(h: &Handle, st: Status, msg: String) -> Status {
    if let Ok(mut e) = h.last_error.lock() {
        *e = msg;
    }
    st
}

unsafe extern "C" fn kite_close(h: *mut c_void) -> Status {
    guard(|| {
        if h.is_null() {
            return STATUS_INVALID_ARGUMENT;
        }
        drop(Box::from_raw(h as *mut Handle));
        STATUS_OK
    })
}

unsafe extern "C" fn kite_info(h: *mut c_void, out: *mut KitePluginInfo) -> Status {
    guard(|| {
        let (Some(h), false) = (handle(h), out.is_null()) else { return STATUS_INVALID_ARGUMENT };
        let d = h.decoder.lock().unwrap_or_else(|e| e.into_inner());
        let info = KitePluginInfo {
            struct_size: std::mem::size_of::<KitePluginInfo>() as u32,
            abi_version: ABI_VERSION,
            dof: d.dof() as u32,
            floating_base: d.meta.floating_base as u32,
            z_dim: d.z_dim() as u32,
            max_contacts: kite_core::synth::K_MAX as u32,
            contact_features: kite_core::synth::CONTACT_FEATURES as u32,
            reserved: 0,
        };
        // Fill no more than the caller's struct holds.
        let n = ((*out).struct_size as usize).min(std::mem::size_of::<KitePluginInfo>());
        if n < 8 {
            return STATUS_INVALID_ARGUMENT;
        }
        std::ptr::copy_nonoverlapping(&info as *const KitePluginInfo as *const u8, out as *mut u8, n);
        (*out).struct_size = n as u32;
        STATUS_OK
    })
}

unsafe extern "C" fn kite_string(h: *mut c_void, key: u32, buf: *mut u8, cap: usize, len: *mut usize) -> Status {
    guard(|| {
        let Some(h) = handle(h) else { return STATUS_INVALID_ARGUMENT };
        let d = h.decoder.lock().unwrap_or_else(|e| e.into_inner());
        let s = match key {
            KEY_BODY_NAME => d.meta.body.clone(),
            KEY_CONTENT_HASH => d.meta.content_hash.clone(),
            KEY_KITE_VERSION => d.meta.kite_version.clone(),
            KEY_METADATA_JSON => h.metadata_json.clone(),
            KEY_RECIPE => d.meta.recipe.clone(),
            _ => return fail(h, STATUS_INVALID_ARGUMENT, format!("unknown string key {key}")),
        };
        write_str(&s, buf, cap, len)
    })
}

unsafe extern "C" fn kite_slot_name(h: *mut c_void, slot: u32, buf: *mut u8, cap: usize, len: *mut usize) -> Status {
    guard(|| {
        let Some(h) = handle(h) else { return STATUS_INVALID_ARGUMENT };
        let d = h.decoder.lock().unwrap_or_else(|e| e.into_inner());
        match d.meta.slots.get(slot as usize) {
            Some(s) => write_str(&s.name, buf, cap, len),
            None => fail(h, STATUS_INVALID_ARGUMENT, format!("slot {slot}: the body has {} slots", d.meta.slots.len())),
        }
    })
}

unsafe extern "C" fn kite_slot_limits(h: *mut c_void, slot: u32, lower: *mut f64, upper: *mut f64) -> Status {
    guard(|| {
        let Some(h) = handle(h) else { return STATUS_INVALID_ARGUMENT };
        if lower.is_null() || upper.is_null() {
            return fail(h, STATUS_INVALID_ARGUMENT, "null output pointer".into());
        }
        let d = h.decoder.lock().unwrap_or_else(|e| e.into_inner());
        match d.meta.slots.get(slot as usize) {
            Some(s) => {
                *lower = s.lower.unwrap_or(f64::NEG_INFINITY);
                *upper = s.upper.unwrap_or(f64::INFINITY);
                STATUS_OK
            }
            None => fail(h, STATUS_INVALID_ARGUMENT, format!("slot {slot}: the body has {} slots", d.meta.slots.len())),
        }
    })
}

unsafe extern "C" fn kite_decode(h: *mut c_void, z: *const f32, z_len: usize, q_init: *const f64, q_len: usize, q_out: *mut f64) -> Status {
    guard(|| {
        let Some(h) = handle(h) else { return STATUS_INVALID_ARGUMENT };
        if z.is_null() || q_init.is_null() || q_out.is_null() {
            return fail(h, STATUS_INVALID_ARGUMENT, "null pointer".into());
        }
        let d = h.decoder.lock().unwrap_or_else(|e| e.into_inner());
        if z_len != d.z_dim() || q_len != d.dof() {
            return fail(h, STATUS_INVALID_ARGUMENT, format!("z_len {z_len} (expected {}), q_len {q_len} (expected {})", d.z_dim(), d.dof()));
        }
        let zs = std::slice::from_raw_parts(z, z_len);
        let qs = std::slice::from_raw_parts(q_init, q_len);
        match d.decode(zs, qs) {
            Ok(q) if q.len() != q_len => fail(h, STATUS_DECODER_ERROR, format!("decoded {} values for {q_len} slots", q.len())),
            Ok(q) => {
                std::ptr::copy_nonoverlapping(q.as_ptr(), q_out, q_len);
                STATUS_OK
            }
            Err(e) => fail(h, STATUS_DECODER_ERROR, e.to_string()),
        }
    })
}

unsafe extern "C" fn kite_encode(h: *mut c_void, contacts: *const f64, k: usize, z_out: *mut f32, z_len: usize) -> Status {
    guard(|| {
        let Some(h) = handle(h) else { return STATUS_INVALID_ARGUMENT };
        if contacts.is_null() || z_out.is_null() {
            return fail(h, STATUS_INVALID_ARGUMENT, "null pointer".into());
        }
        let d = h.decoder.lock().unwrap_or_else(|e| e.into_inner());
        if z_len != d.z_dim() || k == 0 || k > kite_core::synth::K_MAX {
            return fail(h, STATUS_INVALID_ARGUMENT, format!("z_len {z_len} (expected {}), {k} contacts (1 to {})", d.z_dim(), kite_core::synth::K_MAX));
        }
        let flat = std::slice::from_raw_parts(contacts, k * 6);
        let cs: Vec<[f64; 6]> = flat.chunks_exact(6).map(|c| c.try_into().expect("6 values")).collect();
        match d.encode(&cs) {
            Ok(z) if z.len() != z_len => fail(h, STATUS_DECODER_ERROR, format!("psi gave {} values for dim(Z) = {z_len}", z.len())),
            Ok(z) => {
                std::ptr::copy_nonoverlapping(z.as_ptr(), z_out, z_len);
                STATUS_OK
            }
            Err(e) => fail(h, STATUS_DECODER_ERROR, e.to_string()),
        }
    })
}

unsafe extern "C" fn kite_last_error(h: *mut c_void, buf: *mut u8, cap: usize, len: *mut usize) -> Status {
    guard(|| {
        let msg = match handle(h) {
            Some(h) => h.last_error.lock().map(|e| e.clone()).unwrap_or_default(),
            None => OPEN_ERROR.with(|s| s.borrow().clone()),
        };
        write_str(&msg, buf, cap, len)
    })
}
