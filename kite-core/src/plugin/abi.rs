//! The decoder plugin's C ABI, version [`ABI_VERSION`].
//!
//! A plugin exports one symbol, [`ENTRY_SYMBOL`] (`kite_plugin_entry`), a
//! function returning a pointer to a static [`KitePluginApi`] table. The
//! table starts with a magic, the ABI version and the table's size, so a
//! runtime checks them before it touches anything else. Every function takes
//! and returns C types only, returns a [`Status`] code, never unwinds (each
//! export catches panics and reports [`STATUS_PANIC`]), and writes results
//! into memory the caller owns (strings into a caller buffer: the needed
//! length is always written to `*len`, and [`STATUS_BUFFER_TOO_SMALL`]
//! returned when `cap` is short). A handle from `open` belongs to the plugin
//! and is freed by its `close`; the runtime keeps the library loaded while any
//! handle is open.
//!
//! Units and frames: configurations are in the body's layout (`kite inspect`):
//! a floating base first (translation in metres, world frame, then the 6D
//! rotation: the first two columns of the world-from-base rotation), then one
//! value per independent joint (radians or metres). Contacts are world-frame
//! positions (metres) and unit normals, 6 values each.

use std::ffi::c_void;

/// The ABI this KITE speaks.
pub const ABI_VERSION: u32 = 1;
/// The table's first 8 bytes.
pub const API_MAGIC: [u8; 8] = *b"KITEAPI\0";
/// The one symbol a plugin exports (NUL-terminated for dlsym).
pub const ENTRY_SYMBOL: &[u8] = b"kite_plugin_entry\0";

pub type Status = i32;
pub const STATUS_OK: Status = 0;
/// A null pointer, a wrong length, a non-finite number or an unknown key.
pub const STATUS_INVALID_ARGUMENT: Status = 1;
/// The plugin's payload is missing, corrupted or unreadable.
pub const STATUS_BAD_PAYLOAD: Status = 2;
/// A panic inside the plugin was caught.
pub const STATUS_PANIC: Status = 3;
pub const STATUS_BUFFER_TOO_SMALL: Status = 4;
/// The decoder failed (see `last_error`).
pub const STATUS_DECODER_ERROR: Status = 5;

/// Keys of `KitePluginApi::string`.
pub const KEY_BODY_NAME: u32 = 0;
pub const KEY_CONTENT_HASH: u32 = 1;
pub const KEY_KITE_VERSION: u32 = 2;
/// The whole metadata as JSON (see `bundle::BundleMeta`).
pub const KEY_METADATA_JSON: u32 = 3;
pub const KEY_RECIPE: u32 = 4;

/// Fixed-size facts about an open decoder.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct KitePluginInfo {
    /// Set by the caller to `size_of::<KitePluginInfo>()`; the plugin fills at most that many bytes.
    pub struct_size: u32,
    pub abi_version: u32,
    /// Configuration slots (the length of q).
    pub dof: u32,
    /// 1 if the first 9 slots are a floating base (translation + 6D rotation).
    pub floating_base: u32,
    /// dim(Z).
    pub z_dim: u32,
    /// Contacts psi accepts at most.
    pub max_contacts: u32,
    /// Values per contact (position 3 + normal 3).
    pub contact_features: u32,
    pub reserved: u32,
}

pub type OpenFn = unsafe extern "C" fn(out: *mut *mut c_void) -> Status;
pub type CloseFn = unsafe extern "C" fn(handle: *mut c_void) -> Status;
pub type InfoFn = unsafe extern "C" fn(handle: *mut c_void, out: *mut KitePluginInfo) -> Status;
pub type StringFn = unsafe extern "C" fn(handle: *mut c_void, key: u32, buf: *mut u8, cap: usize, len: *mut usize) -> Status;
pub type SlotNameFn = unsafe extern "C" fn(handle: *mut c_void, slot: u32, buf: *mut u8, cap: usize, len: *mut usize) -> Status;
pub type SlotLimitsFn = unsafe extern "C" fn(handle: *mut c_void, slot: u32, lower: *mut f64, upper: *mut f64) -> Status;
pub type DecodeFn = unsafe extern "C" fn(handle: *mut c_void, z: *const f32, z_len: usize, q_init: *const f64, q_len: usize, q_out: *mut f64) -> Status;
pub type EncodeFn = unsafe extern "C" fn(handle: *mut c_void, contacts: *const f64, k: usize, z_out: *mut f32, z_len: usize) -> Status;
/// With a null handle: the calling thread's last `open` error.
pub type LastErrorFn = unsafe extern "C" fn(handle: *mut c_void, buf: *mut u8, cap: usize, len: *mut usize) -> Status;

/// The table `kite_plugin_entry` returns.
#[repr(C)]
pub struct KitePluginApi {
    pub magic: [u8; 8],
    pub abi_version: u32,
    /// `size_of::<KitePluginApi>()` of the plugin's build.
    pub struct_size: u32,
    pub open: OpenFn,
    pub close: CloseFn,
    pub info: InfoFn,
    pub string: StringFn,
    pub slot_name: SlotNameFn,
    pub slot_limits: SlotLimitsFn,
    /// q_out (q_len values) = g(z, q_init).
    pub decode: DecodeFn,
    /// z_out (z_len values) = psi(contacts), `k` contacts of 6 values.
    pub encode: EncodeFn,
    pub last_error: LastErrorFn,
}

pub type EntryFn = unsafe extern "C" fn() -> *const KitePluginApi;

/// The ABI header every table starts with (what a runtime reads first).
#[repr(C)]
pub struct ApiHeader {
    pub magic: [u8; 8],
    pub abi_version: u32,
    pub struct_size: u32,
}

/// Copies `s` into a C buffer; writes the needed length (without NUL) to `len`.
///
/// # Safety
/// `buf` must be valid for `cap` bytes (or null with `cap` 0); `len` valid or null.
pub unsafe fn write_str(s: &str, buf: *mut u8, cap: usize, len: *mut usize) -> Status {
    let b = s.as_bytes();
    if !len.is_null() {
        *len = b.len();
    }
    if buf.is_null() || cap < b.len() + 1 {
        return if buf.is_null() && cap == 0 {
            STATUS_BUFFER_TOO_SMALL
        } else if buf.is_null() {
            STATUS_INVALID_ARGUMENT
        } else {
            STATUS_BUFFER_TOO_SMALL
        };
    }
    std::ptr::copy_nonoverlapping(b.as_ptr(), buf, b.len());
    *buf.add(b.len()) = 0;
    STATUS_OK
}

/// A readable name of a status code.
pub fn status_name(s: Status) -> &'static str {
    match s {
        STATUS_OK => "ok",
        STATUS_INVALID_ARGUMENT => "invalid argument",
        STATUS_BAD_PAYLOAD => "bad payload",
        STATUS_PANIC => "panic inside the plugin",
        STATUS_BUFFER_TOO_SMALL => "buffer too small",
        STATUS_DECODER_ERROR => "decoder error",
        _ => "unknown status",
    }
}
