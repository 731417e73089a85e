//! Frame codec: 8-byte header, SDO and PDO sub-messages, 16-byte block padding
//! with a zeroed 2-byte CRC slot, and the position encoding.
//!
//! Layout of every frame (host and device):
//!
//! ```text
//! AA 55 | src | dst | desc_hi desc_lo | type | prefix | payload .. | 00 00 (CRC slot) | zero pad to 16 B
//! desc (big-endian u16) = (n_blocks - 1) << 10 | 0xA0
//! ```
//!
//! The decoders never panic on arbitrary input; they return [`CodecError`].

use std::f64::consts::PI;

use thiserror::Error;

use crate::od::{JointId, ObjectId, ValueSize, JOINT_COUNT};

/// First two bytes of every frame (`u16 0x55AA` little-endian).
pub const FRAME_MAGIC: [u8; 2] = [0xAA, 0x55];
/// Source address the host uses.
pub const HOST_ADDRESS: u8 = 0x00;
/// Destination address of the hand.
pub const DEVICE_ADDRESS: u8 = 0xA0;
/// Low 10 bits of the description ("max receive window").
pub const RECEIVE_WINDOW: u16 = 0xA0;
/// Mask of the receive-window bits of the description.
pub const RECEIVE_WINDOW_MASK: u16 = 0x03FF;
/// Shift of the block-count field in the description.
pub const BLOCK_COUNT_SHIFT: u16 = 10;
/// Frames are a whole number of blocks of this many bytes.
pub const BLOCK_LEN: usize = 16;
/// Header length in bytes.
pub const HEADER_LEN: usize = 8;
/// Trailing CRC slot (zero-filled on the hand path).
pub const CRC_SLOT_LEN: usize = 2;
/// Largest frame, bytes (32 blocks).
pub const MAX_FRAME_LEN: usize = 512;
/// Largest payload that fits one frame.
pub const MAX_PAYLOAD_LEN: usize = MAX_FRAME_LEN - HEADER_LEN - CRC_SLOT_LEN;
/// Header prefix byte.
pub const FRAME_PREFIX: u8 = 0x00;

/// Frame type byte of SDO frames.
pub const FRAME_TYPE_SDO: u8 = 0x21;
/// Frame type byte of PDO frames.
pub const FRAME_TYPE_PDO: u8 = 0x11;

/// SDO control bytes.
pub mod sdo_control {
    pub const READ_REQUEST: u8 = 0x30;
    pub const WRITE_U8: u8 = 0x20;
    pub const WRITE_U16: u8 = 0x22;
    pub const WRITE_U32: u8 = 0x24;
    pub const WRITE_U64: u8 = 0x28;
    pub const READ_OK_U8: u8 = 0x35;
    pub const READ_OK_U16: u8 = 0x37;
    pub const READ_OK_U32: u8 = 0x39;
    pub const READ_OK_U64: u8 = 0x3D;
    pub const READ_ERROR: u8 = 0x33;
    pub const WRITE_OK: u8 = 0x21;
    pub const WRITE_ERROR: u8 = 0x23;
    /// Ends the sub-message list (padding).
    pub const END: u8 = 0x00;
}

/// PDO ids.
pub mod pdo_id {
    /// write_id of a host read request.
    pub const WRITE_NONE: u8 = 0x00;
    /// write_id of a host target command.
    pub const WRITE_TARGETS: u8 = 0x01;
    /// write_id / read_id of a latency test.
    pub const LATENCY_TEST: u8 = 0xD0;
    /// write_id the simulated device puts in front of its TPDOs (the host ignores it).
    pub const DEVICE_WRITE_ID: u8 = 0x00;
}

/// Radians to raw position counts: `INT32_MAX / (2 pi)`.
pub const RAW_COUNTS_PER_RAD: f64 = i32::MAX as f64 / (2.0 * PI);

/// Bytes of one joint in TPDO 0x02 (i32 pos, f32 effort, u32 error).
pub const FULL_FEEDBACK_JOINT_LEN: usize = 12;
/// Bytes of a latency-test result (20 joints x 6 u32 + 2 u32).
pub const LATENCY_RESULT_LEN: usize = JOINT_COUNT * 6 * 4 + 2 * 4;

/// Encode radians (URDF sign) as the device's raw position:
/// `raw = round(clamp(rad * INT32_MAX / (2 pi)))`, negated on reversed joints.
/// NaN encodes as 0; callers must reject non-finite targets before this.
pub fn rad_to_raw(rad: f64, reversed: bool) -> i32 {
    let scaled = (rad * RAW_COUNTS_PER_RAD).clamp(i32::MIN as f64, i32::MAX as f64).round();
    let raw = scaled as i32; // saturating cast, NaN -> 0
    if reversed {
        raw.saturating_neg()
    } else {
        raw
    }
}

/// Decode a raw device position into radians (URDF sign).
pub fn raw_to_rad(raw: i32, reversed: bool) -> f64 {
    let raw = if reversed { raw.saturating_neg() } else { raw };
    raw as f64 / RAW_COUNTS_PER_RAD
}

/// Errors of the frame codec.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CodecError {
    #[error("frame too short: {len} bytes, header needs {HEADER_LEN}")]
    TooShort { len: usize },
    #[error("bad frame magic {found:02X?}, expected AA 55")]
    BadMagic { found: [u8; 2] },
    #[error("unknown frame type 0x{0:02X}")]
    UnknownFrameType(u8),
    #[error("unknown SDO control byte 0x{control:02X} at payload offset {offset}")]
    UnknownSdoControl { control: u8, offset: usize },
    #[error("truncated {what} at payload offset {offset}: needs {needed} bytes, {available} left")]
    Truncated { what: &'static str, offset: usize, needed: usize, available: usize },
    #[error("unknown PDO ids write_id=0x{write_id:02X} read_id=0x{read_id:02X}")]
    UnknownPdo { write_id: u8, read_id: u8 },
    #[error("payload of {len} bytes exceeds the {max}-byte frame payload limit")]
    PayloadTooLong { len: usize, max: usize },
}

/// A raw SDO value with its wire size. Equality is on size and the zero-extended bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SdoValue {
    pub size: ValueSize,
    /// Little-endian value, zero-extended.
    pub raw: u64,
}

impl SdoValue {
    pub fn u8(v: u8) -> Self {
        SdoValue { size: ValueSize::U8, raw: v as u64 }
    }
    pub fn u16(v: u16) -> Self {
        SdoValue { size: ValueSize::U16, raw: v as u64 }
    }
    pub fn u32(v: u32) -> Self {
        SdoValue { size: ValueSize::U32, raw: v as u64 }
    }
    pub fn i32(v: i32) -> Self {
        Self::u32(v as u32)
    }
    pub fn f32(v: f32) -> Self {
        Self::u32(v.to_bits())
    }
    pub fn u64(v: u64) -> Self {
        SdoValue { size: ValueSize::U64, raw: v }
    }
    /// Value of `size` from little-endian bytes (the slice must hold `size` bytes).
    fn from_le(size: ValueSize, b: &[u8]) -> Self {
        let mut buf = [0u8; 8];
        buf[..size.bytes()].copy_from_slice(&b[..size.bytes()]);
        SdoValue { size, raw: u64::from_le_bytes(buf) }
    }
    fn write_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.raw.to_le_bytes()[..self.size.bytes()]);
    }
    pub fn as_u8(&self) -> u8 {
        self.raw as u8
    }
    pub fn as_u16(&self) -> u16 {
        self.raw as u16
    }
    pub fn as_u32(&self) -> u32 {
        self.raw as u32
    }
    pub fn as_i32(&self) -> i32 {
        self.raw as u32 as i32
    }
    pub fn as_f32(&self) -> f32 {
        f32::from_bits(self.raw as u32)
    }
}

/// One SDO sub-message, either direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SdoMessage {
    /// Host: `[0x30, idx_hi, idx_lo, sub]`.
    ReadRequest { object: ObjectId },
    /// Host: `[0x20|0x22|0x24|0x28, idx_hi, idx_lo, sub, value LE]`.
    WriteRequest { object: ObjectId, value: SdoValue },
    /// Device: `[0x35|0x37|0x39|0x3D, idx_hi, idx_lo, sub, value LE]`.
    ReadOk { object: ObjectId, value: SdoValue },
    /// Device: `[0x33, idx_hi, idx_lo, sub, u32 err LE]`.
    ReadError { object: ObjectId, code: u32 },
    /// Device: `[0x21, idx_hi, idx_lo, sub]`.
    WriteOk { object: ObjectId },
    /// Device: `[0x23, idx_hi, idx_lo, sub, u32 err LE]`.
    WriteError { object: ObjectId, code: u32 },
}

impl SdoMessage {
    /// Object this message is about.
    pub fn object(&self) -> ObjectId {
        match *self {
            SdoMessage::ReadRequest { object }
            | SdoMessage::WriteRequest { object, .. }
            | SdoMessage::ReadOk { object, .. }
            | SdoMessage::ReadError { object, .. }
            | SdoMessage::WriteOk { object }
            | SdoMessage::WriteError { object, .. } => object,
        }
    }

    /// Encoded length in bytes.
    pub fn encoded_len(&self) -> usize {
        match self {
            SdoMessage::ReadRequest { .. } | SdoMessage::WriteOk { .. } => 4,
            SdoMessage::WriteRequest { value, .. } | SdoMessage::ReadOk { value, .. } => 4 + value.size.bytes(),
            SdoMessage::ReadError { .. } | SdoMessage::WriteError { .. } => 8,
        }
    }

    /// Append the encoded sub-message to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        use sdo_control::*;
        let (control, object) = match *self {
            SdoMessage::ReadRequest { object } => (READ_REQUEST, object),
            SdoMessage::WriteRequest { object, value } => (
                match value.size {
                    ValueSize::U8 => WRITE_U8,
                    ValueSize::U16 => WRITE_U16,
                    ValueSize::U32 => WRITE_U32,
                    ValueSize::U64 => WRITE_U64,
                },
                object,
            ),
            SdoMessage::ReadOk { object, value } => (
                match value.size {
                    ValueSize::U8 => READ_OK_U8,
                    ValueSize::U16 => READ_OK_U16,
                    ValueSize::U32 => READ_OK_U32,
                    ValueSize::U64 => READ_OK_U64,
                },
                object,
            ),
            SdoMessage::ReadError { object, .. } => (READ_ERROR, object),
            SdoMessage::WriteOk { object } => (WRITE_OK, object),
            SdoMessage::WriteError { object, .. } => (WRITE_ERROR, object),
        };
        out.push(control);
        out.extend_from_slice(&object.index.to_be_bytes());
        out.push(object.sub);
        match *self {
            SdoMessage::WriteRequest { value, .. } | SdoMessage::ReadOk { value, .. } => value.write_le(out),
            SdoMessage::ReadError { code, .. } | SdoMessage::WriteError { code, .. } => out.extend_from_slice(&code.to_le_bytes()),
            _ => {}
        }
    }
}

/// Which feedback the device should send after a PDO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PdoReadId {
    /// No feedback.
    None = 0x00,
    /// TPDO 0x01: positions.
    Positions = 0x01,
    /// TPDO 0x02: position, effort and error code per joint.
    PositionEffortError = 0x02,
}

impl PdoReadId {
    pub fn from_raw(v: u8) -> Option<Self> {
        match v {
            0x00 => Some(PdoReadId::None),
            0x01 => Some(PdoReadId::Positions),
            0x02 => Some(PdoReadId::PositionEffortError),
            _ => None,
        }
    }
}

/// Host-to-device PDO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HostPdo {
    /// `{0x00, read_id}`.
    ReadRequest { read_id: PdoReadId },
    /// `{0x01, read_id, i32 target[5][4] LE, u32 timestamp_us LE}` (86 bytes).
    Command { read_id: PdoReadId, targets_raw: [i32; JOINT_COUNT], timestamp_us: u32 },
    /// `{0xD0, 0xD0, u32 id}`.
    LatencyTest { id: u32 },
}

/// One joint of TPDO 0x02.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RawJointFeedback {
    pub position_raw: i32,
    /// Effort as reported by the device (f32; the SDK exposes it unscaled).
    pub effort: f32,
    pub error_code: u32,
}

/// Device-to-host PDO.
#[derive(Clone, Debug, PartialEq)]
pub enum DevicePdo {
    /// read_id 0x01: raw positions.
    Positions([i32; JOINT_COUNT]),
    /// read_id 0x02: position, effort, error code per joint (boxed: 240 bytes).
    PositionEffortError(Box<[RawJointFeedback; JOINT_COUNT]>),
    /// read_id 0xD0: latency timestamps (raw u32 words, joint-major, then t5 and t_usb).
    LatencyTest(Vec<u32>),
}

/// A decoded frame sent by the device.
#[derive(Clone, Debug, PartialEq)]
pub enum DeviceFrame {
    Sdo(Vec<SdoMessage>),
    Pdo(DevicePdo),
}

/// A decoded frame sent by the host (what the device, or [`crate::fake::FakeHand`], parses).
#[derive(Clone, Debug, PartialEq)]
pub enum HostFrame {
    Sdo(Vec<SdoMessage>),
    Pdo(HostPdo),
}

/// Decoded 8-byte header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameHeader {
    pub source: u8,
    pub destination: u8,
    /// Frame length in 16-byte blocks as declared by the description.
    pub n_blocks: usize,
    pub receive_window: u16,
    pub frame_type: u8,
    pub prefix: u8,
}

/// Total frame length for a payload of `payload_len` bytes.
pub fn frame_len_for_payload(payload_len: usize) -> usize {
    (HEADER_LEN + payload_len + CRC_SLOT_LEN).div_ceil(BLOCK_LEN) * BLOCK_LEN
}

/// Wrap a payload into a frame of type `frame_type`: header, payload, zero CRC slot, zero padding.
pub fn encode_frame(frame_type: u8, payload: &[u8]) -> Result<Vec<u8>, CodecError> {
    if payload.len() > MAX_PAYLOAD_LEN {
        return Err(CodecError::PayloadTooLong { len: payload.len(), max: MAX_PAYLOAD_LEN });
    }
    let total = frame_len_for_payload(payload.len());
    let n_blocks = (total / BLOCK_LEN) as u16;
    let description = ((n_blocks - 1) << BLOCK_COUNT_SHIFT) | RECEIVE_WINDOW;
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&FRAME_MAGIC);
    out.push(HOST_ADDRESS);
    out.push(DEVICE_ADDRESS);
    out.extend_from_slice(&description.to_be_bytes());
    out.push(frame_type);
    out.push(FRAME_PREFIX);
    out.extend_from_slice(payload);
    out.resize(total, 0);
    Ok(out)
}

/// Encode SDO messages into as many frames as needed (each at most [`MAX_FRAME_LEN`]).
pub fn encode_sdo_frames(messages: &[SdoMessage]) -> Vec<Vec<u8>> {
    let mut frames = Vec::new();
    let mut payload = Vec::new();
    for m in messages {
        if payload.len() + m.encoded_len() > MAX_PAYLOAD_LEN {
            frames.push(encode_frame(FRAME_TYPE_SDO, &payload).expect("payload bounded by MAX_PAYLOAD_LEN"));
            payload.clear();
        }
        m.encode_into(&mut payload);
    }
    if !payload.is_empty() {
        frames.push(encode_frame(FRAME_TYPE_SDO, &payload).expect("payload bounded by MAX_PAYLOAD_LEN"));
    }
    frames
}

/// Encode one host PDO into a frame.
pub fn encode_host_pdo(pdo: &HostPdo) -> Vec<u8> {
    let mut p = Vec::with_capacity(2 + JOINT_COUNT * 4 + 4);
    match *pdo {
        HostPdo::ReadRequest { read_id } => {
            p.push(pdo_id::WRITE_NONE);
            p.push(read_id as u8);
        }
        HostPdo::Command { read_id, targets_raw, timestamp_us } => {
            p.push(pdo_id::WRITE_TARGETS);
            p.push(read_id as u8);
            for t in targets_raw {
                p.extend_from_slice(&t.to_le_bytes());
            }
            p.extend_from_slice(&timestamp_us.to_le_bytes());
        }
        HostPdo::LatencyTest { id } => {
            p.push(pdo_id::LATENCY_TEST);
            p.push(pdo_id::LATENCY_TEST);
            p.extend_from_slice(&id.to_le_bytes());
        }
    }
    encode_frame(FRAME_TYPE_PDO, &p).expect("PDO payload is small")
}

/// Encode one device PDO into a frame (used by the simulated device).
pub fn encode_device_pdo(pdo: &DevicePdo) -> Vec<u8> {
    let mut p = vec![pdo_id::DEVICE_WRITE_ID];
    match pdo {
        DevicePdo::Positions(pos) => {
            p.push(PdoReadId::Positions as u8);
            for v in pos {
                p.extend_from_slice(&v.to_le_bytes());
            }
        }
        DevicePdo::PositionEffortError(joints) => {
            p.push(PdoReadId::PositionEffortError as u8);
            for j in joints.iter() {
                p.extend_from_slice(&j.position_raw.to_le_bytes());
                p.extend_from_slice(&j.effort.to_le_bytes());
                p.extend_from_slice(&j.error_code.to_le_bytes());
            }
        }
        DevicePdo::LatencyTest(words) => {
            p.push(pdo_id::LATENCY_TEST);
            for w in words.iter().take(LATENCY_RESULT_LEN / 4) {
                p.extend_from_slice(&w.to_le_bytes());
            }
        }
    }
    encode_frame(FRAME_TYPE_PDO, &p).expect("device PDO payload fits one frame")
}

/// Parse the header. Does not require the declared length to match the buffer
/// (the vendor host does not validate it either).
pub fn decode_header(bytes: &[u8]) -> Result<FrameHeader, CodecError> {
    if bytes.len() < HEADER_LEN {
        return Err(CodecError::TooShort { len: bytes.len() });
    }
    if bytes[0..2] != FRAME_MAGIC {
        return Err(CodecError::BadMagic { found: [bytes[0], bytes[1]] });
    }
    let description = u16::from_be_bytes([bytes[4], bytes[5]]);
    Ok(FrameHeader {
        source: bytes[2],
        destination: bytes[3],
        n_blocks: (description >> BLOCK_COUNT_SHIFT) as usize + 1,
        receive_window: description & RECEIVE_WINDOW_MASK,
        frame_type: bytes[6],
        prefix: bytes[7],
    })
}

/// Cursor over a payload that never reads out of bounds.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CodecError> {
        let available = self.buf.len() - self.pos;
        if available < n {
            return Err(CodecError::Truncated { what, offset: self.pos, needed: n, available });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u32(&mut self, what: &'static str) -> Result<u32, CodecError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
}

fn decode_sdo_payload(payload: &[u8]) -> Result<Vec<SdoMessage>, CodecError> {
    use sdo_control::*;
    let mut r = Reader { buf: payload, pos: 0 };
    let mut out = Vec::new();
    while r.pos < payload.len() {
        let offset = r.pos;
        let control = payload[offset];
        if control == END {
            break;
        }
        let head = r.take(4, "SDO sub-message header")?;
        let object = ObjectId::new(u16::from_be_bytes([head[1], head[2]]), head[3]);
        let sized = |size: ValueSize, r: &mut Reader<'_>| -> Result<SdoValue, CodecError> {
            let b = r.take(size.bytes(), "SDO value")?;
            Ok(SdoValue::from_le(size, b))
        };
        let msg = match control {
            READ_REQUEST => SdoMessage::ReadRequest { object },
            WRITE_U8 => SdoMessage::WriteRequest { object, value: sized(ValueSize::U8, &mut r)? },
            WRITE_U16 => SdoMessage::WriteRequest { object, value: sized(ValueSize::U16, &mut r)? },
            WRITE_U32 => SdoMessage::WriteRequest { object, value: sized(ValueSize::U32, &mut r)? },
            WRITE_U64 => SdoMessage::WriteRequest { object, value: sized(ValueSize::U64, &mut r)? },
            READ_OK_U8 => SdoMessage::ReadOk { object, value: sized(ValueSize::U8, &mut r)? },
            READ_OK_U16 => SdoMessage::ReadOk { object, value: sized(ValueSize::U16, &mut r)? },
            READ_OK_U32 => SdoMessage::ReadOk { object, value: sized(ValueSize::U32, &mut r)? },
            READ_OK_U64 => SdoMessage::ReadOk { object, value: sized(ValueSize::U64, &mut r)? },
            READ_ERROR => SdoMessage::ReadError { object, code: r.u32("SDO error code")? },
            WRITE_OK => SdoMessage::WriteOk { object },
            WRITE_ERROR => SdoMessage::WriteError { object, code: r.u32("SDO error code")? },
            _ => return Err(CodecError::UnknownSdoControl { control, offset }),
        };
        out.push(msg);
    }
    Ok(out)
}

fn split_frame(bytes: &[u8]) -> Result<(FrameHeader, &[u8]), CodecError> {
    let h = decode_header(bytes)?;
    Ok((h, &bytes[HEADER_LEN..]))
}

/// Decode a frame sent by the device (what the host receives).
pub fn decode_device_frame(bytes: &[u8]) -> Result<DeviceFrame, CodecError> {
    let (h, payload) = split_frame(bytes)?;
    match h.frame_type {
        FRAME_TYPE_SDO => Ok(DeviceFrame::Sdo(decode_sdo_payload(payload)?)),
        FRAME_TYPE_PDO => {
            let mut r = Reader { buf: payload, pos: 0 };
            let ids = r.take(2, "PDO header")?;
            let (write_id, read_id) = (ids[0], ids[1]);
            match read_id {
                0x01 => {
                    let mut pos = [0i32; JOINT_COUNT];
                    for p in pos.iter_mut() {
                        *p = r.u32("TPDO 0x01 positions")? as i32;
                    }
                    Ok(DeviceFrame::Pdo(DevicePdo::Positions(pos)))
                }
                0x02 => {
                    let mut j = [RawJointFeedback::default(); JOINT_COUNT];
                    for f in j.iter_mut() {
                        let b = r.take(FULL_FEEDBACK_JOINT_LEN, "TPDO 0x02 joint")?;
                        f.position_raw = i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                        f.effort = f32::from_le_bytes([b[4], b[5], b[6], b[7]]);
                        f.error_code = u32::from_le_bytes([b[8], b[9], b[10], b[11]]);
                    }
                    Ok(DeviceFrame::Pdo(DevicePdo::PositionEffortError(Box::new(j))))
                }
                pdo_id::LATENCY_TEST => {
                    let mut words = Vec::with_capacity(LATENCY_RESULT_LEN / 4);
                    for _ in 0..LATENCY_RESULT_LEN / 4 {
                        words.push(r.u32("latency result")?);
                    }
                    Ok(DeviceFrame::Pdo(DevicePdo::LatencyTest(words)))
                }
                _ => Err(CodecError::UnknownPdo { write_id, read_id }),
            }
        }
        t => Err(CodecError::UnknownFrameType(t)),
    }
}

/// Decode a frame sent by the host (what the device receives).
pub fn decode_host_frame(bytes: &[u8]) -> Result<HostFrame, CodecError> {
    let (h, payload) = split_frame(bytes)?;
    match h.frame_type {
        FRAME_TYPE_SDO => Ok(HostFrame::Sdo(decode_sdo_payload(payload)?)),
        FRAME_TYPE_PDO => {
            let mut r = Reader { buf: payload, pos: 0 };
            let ids = r.take(2, "PDO header")?;
            let (write_id, read_id) = (ids[0], ids[1]);
            match write_id {
                pdo_id::WRITE_NONE => match PdoReadId::from_raw(read_id) {
                    Some(read_id) => Ok(HostFrame::Pdo(HostPdo::ReadRequest { read_id })),
                    None => Err(CodecError::UnknownPdo { write_id, read_id }),
                },
                pdo_id::WRITE_TARGETS => {
                    let read_id = PdoReadId::from_raw(read_id).ok_or(CodecError::UnknownPdo { write_id, read_id })?;
                    let mut targets_raw = [0i32; JOINT_COUNT];
                    for t in targets_raw.iter_mut() {
                        *t = r.u32("RPDO targets")? as i32;
                    }
                    let timestamp_us = r.u32("RPDO timestamp")?;
                    Ok(HostFrame::Pdo(HostPdo::Command { read_id, targets_raw, timestamp_us }))
                }
                pdo_id::LATENCY_TEST if read_id == pdo_id::LATENCY_TEST => Ok(HostFrame::Pdo(HostPdo::LatencyTest { id: r.u32("latency id")? })),
                _ => Err(CodecError::UnknownPdo { write_id, read_id }),
            }
        }
        t => Err(CodecError::UnknownFrameType(t)),
    }
}

/// Raw targets in device order and sign for URDF-sign radians.
pub fn targets_rad_to_raw(q_rad: &[f64; JOINT_COUNT]) -> [i32; JOINT_COUNT] {
    let mut out = [0i32; JOINT_COUNT];
    for j in JointId::all() {
        out[j.flat()] = rad_to_raw(q_rad[j.flat()], j.is_reversed());
    }
    out
}

/// URDF-sign radians from raw device positions.
pub fn raw_to_targets_rad(raw: &[i32; JOINT_COUNT]) -> [f64; JOINT_COUNT] {
    let mut out = [0f64; JOINT_COUNT];
    for j in JointId::all() {
        out[j.flat()] = raw_to_rad(raw[j.flat()], j.is_reversed());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_encoding_roundtrip_and_saturation() {
        assert_eq!(rad_to_raw(0.0, false), 0);
        assert_eq!(rad_to_raw(2.0 * PI, false), i32::MAX);
        assert_eq!(rad_to_raw(100.0, false), i32::MAX);
        assert_eq!(rad_to_raw(-100.0, false), i32::MIN);
        assert_eq!(rad_to_raw(-100.0, true), i32::MAX);
        assert_eq!(rad_to_raw(f64::NAN, false), 0);
        let r = rad_to_raw(1.0, true);
        assert!(r < 0);
        assert!((raw_to_rad(r, true) - 1.0).abs() < 1e-8);
    }

    #[test]
    fn frame_len_padding() {
        assert_eq!(frame_len_for_payload(0), 16);
        assert_eq!(frame_len_for_payload(6), 16);
        assert_eq!(frame_len_for_payload(7), 32);
        assert_eq!(frame_len_for_payload(86), 96);
        assert!(encode_frame(FRAME_TYPE_SDO, &[0; MAX_PAYLOAD_LEN + 1]).is_err());
        assert_eq!(encode_frame(FRAME_TYPE_SDO, &[1; MAX_PAYLOAD_LEN]).unwrap().len(), MAX_FRAME_LEN);
    }

    #[test]
    fn sdo_batches_split_into_frames() {
        let msgs: Vec<SdoMessage> =
            (0..200).map(|i| SdoMessage::WriteRequest { object: ObjectId::new(0x2000 + i, 0), value: SdoValue::u32(i as u32) }).collect();
        let frames = encode_sdo_frames(&msgs);
        assert!(frames.len() > 1);
        let mut back = Vec::new();
        for f in &frames {
            assert!(f.len() <= MAX_FRAME_LEN);
            match decode_host_frame(f).unwrap() {
                HostFrame::Sdo(m) => back.extend(m),
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(back, msgs);
    }
}
