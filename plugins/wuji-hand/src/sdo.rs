//! SDO engine: batched requests over one [`Transport`], writes confirmed by
//! read-back, timeouts, and demultiplexing of PDO feedback that arrives while
//! an SDO exchange is in flight.

use std::collections::{HashMap, VecDeque};
use std::time::{Duration, Instant};

use thiserror::Error;

use crate::codec::{decode_device_frame, encode_sdo_frames, CodecError, DeviceFrame, DevicePdo, SdoMessage, SdoValue};
use crate::od::{ObjectId, ValueSize};
use crate::transport::{Transport, TransportError};

/// Vendor default SDO timeout.
pub const DEFAULT_SDO_TIMEOUT: Duration = Duration::from_millis(500);
/// Re-request period of unanswered SDOs (the vendor engine ticks at 199 Hz).
pub const DEFAULT_SDO_RETRY_INTERVAL: Duration = Duration::from_micros(5_025);

/// SDO timing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SdoConfig {
    /// Give up on a batch after this long.
    pub timeout: Duration,
    /// Re-send unanswered requests after this long.
    pub retry_interval: Duration,
}

impl Default for SdoConfig {
    fn default() -> Self {
        SdoConfig { timeout: DEFAULT_SDO_TIMEOUT, retry_interval: DEFAULT_SDO_RETRY_INTERVAL }
    }
}

/// What an SDO operation was doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SdoOp {
    Read,
    Write,
    /// Reading back a written value.
    Confirm,
}

impl std::fmt::Display for SdoOp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SdoOp::Read => "read",
            SdoOp::Write => "write",
            SdoOp::Confirm => "write confirmation (read-back)",
        })
    }
}

/// Errors of the SDO engine; each names the object (index.sub and name).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SdoError {
    #[error("SDO {op} of {object} timed out after {timeout_ms} ms ({pending} request(s) unanswered)")]
    Timeout { op: SdoOp, object: ObjectId, timeout_ms: u128, pending: usize },
    #[error("SDO read of {object} rejected by the device, error code 0x{code:08X}")]
    ReadRejected { object: ObjectId, code: u32 },
    #[error("SDO write of {object} rejected by the device, error code 0x{code:08X}")]
    WriteRejected { object: ObjectId, code: u32 },
    #[error("SDO write of {object} not confirmed: wrote 0x{written:X}, read back 0x{read_back:X}")]
    ConfirmMismatch { object: ObjectId, written: u64, read_back: u64 },
    #[error("SDO read of {object}: expected a {expected:?} value, device answered {got:?}")]
    SizeMismatch { object: ObjectId, expected: ValueSize, got: ValueSize },
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// Counters of the link, for status and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub frames_sent: u64,
    pub frames_received: u64,
    pub pdo_frames_received: u64,
    /// Frames the decoder rejected (dropped).
    pub malformed_frames: u64,
    /// SDO answers nobody waited for (late or duplicate).
    pub unsolicited_sdo: u64,
}

/// A transport plus frame demultiplexing: PDO feedback is kept as "latest",
/// SDO answers go to the engine.
pub struct Link<T: Transport> {
    transport: T,
    config: SdoConfig,
    latest_pdo: Option<(Instant, DevicePdo)>,
    stats: LinkStats,
    last_decode_error: Option<CodecError>,
    /// SDO answers that arrived while nobody waited for them (e.g. the
    /// backend's non-blocking probe), kept for [`Link::drain_sdo`].
    stash: VecDeque<SdoMessage>,
}

/// Most SDO answers kept for [`Link::drain_sdo`]; older ones are dropped and
/// counted as unsolicited.
pub const MAX_STASHED_SDO: usize = 256;

#[derive(Clone, Copy, PartialEq)]
enum WriteState {
    Write,
    AwaitAck,
    Confirm,
    AwaitReadBack,
    Done,
}

impl<T: Transport> Link<T> {
    pub fn new(transport: T, config: SdoConfig) -> Self {
        Link { transport, config, latest_pdo: None, stats: LinkStats::default(), last_decode_error: None, stash: VecDeque::new() }
    }

    pub fn config(&self) -> SdoConfig {
        self.config
    }
    pub fn set_config(&mut self, config: SdoConfig) {
        self.config = config;
    }
    pub fn stats(&self) -> LinkStats {
        self.stats
    }
    pub fn last_decode_error(&self) -> Option<&CodecError> {
        self.last_decode_error.as_ref()
    }
    pub fn transport(&self) -> &T {
        &self.transport
    }
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }
    pub fn is_connected(&self) -> bool {
        self.transport.is_connected()
    }

    /// Send one already-encoded frame.
    pub fn send_frame(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        self.transport.send(frame)?;
        self.stats.frames_sent += 1;
        Ok(())
    }

    /// Take the newest PDO feedback received so far (and when it arrived).
    pub fn take_latest_pdo(&mut self) -> Option<(Instant, DevicePdo)> {
        self.latest_pdo.take()
    }

    /// Receive at most one frame within `timeout`. PDO frames are stored as the
    /// latest feedback; SDO messages are returned. Malformed frames are counted
    /// and dropped.
    pub fn poll(&mut self, timeout: Duration) -> Result<Option<Vec<SdoMessage>>, TransportError> {
        let Some(bytes) = self.transport.recv(timeout)? else { return Ok(None) };
        self.stats.frames_received += 1;
        match decode_device_frame(&bytes) {
            Ok(DeviceFrame::Sdo(m)) => Ok(Some(m)),
            Ok(DeviceFrame::Pdo(p)) => {
                self.stats.pdo_frames_received += 1;
                self.latest_pdo = Some((Instant::now(), p));
                Ok(Some(Vec::new()))
            }
            Err(e) => {
                self.stats.malformed_frames += 1;
                self.last_decode_error = Some(e);
                Ok(Some(Vec::new()))
            }
        }
    }

    /// Keep an SDO answer nobody is waiting for, for [`Link::drain_sdo`].
    pub fn stash(&mut self, m: SdoMessage) {
        self.stash.push_back(m);
        if self.stash.len() > MAX_STASHED_SDO {
            self.stash.pop_front();
            self.stats.unsolicited_sdo += 1;
        }
    }

    /// Receive everything already waiting, without blocking, and return the
    /// SDO messages among it (PDO feedback is stored as usual).
    pub fn drain_sdo(&mut self) -> Result<Vec<SdoMessage>, TransportError> {
        let mut out: Vec<SdoMessage> = self.stash.drain(..).collect();
        while let Some(m) = self.poll(Duration::ZERO)? {
            out.extend(m);
        }
        Ok(out)
    }

    /// Send SDO requests without waiting for the answers (collect them with
    /// [`Link::drain_sdo`]).
    pub fn send_sdo_nowait(&mut self, msgs: &[SdoMessage]) -> Result<(), TransportError> {
        self.send_sdo(msgs)
    }

    fn send_sdo(&mut self, msgs: &[SdoMessage]) -> Result<(), TransportError> {
        for f in encode_sdo_frames(msgs) {
            self.send_frame(&f)?;
        }
        Ok(())
    }

    /// Read a batch of objects in as few frames as possible. Values come back
    /// in request order; each must arrive with the expected size.
    pub fn read(&mut self, objects: &[(ObjectId, ValueSize)]) -> Result<Vec<SdoValue>, SdoError> {
        let deadline = Instant::now() + self.config.timeout;
        let mut results: Vec<Option<SdoValue>> = vec![None; objects.len()];
        let mut slot: HashMap<ObjectId, Vec<usize>> = HashMap::new();
        for (i, (o, _)) in objects.iter().enumerate() {
            slot.entry(*o).or_default().push(i);
        }
        loop {
            let pending: Vec<SdoMessage> =
                objects.iter().zip(&results).filter(|(_, r)| r.is_none()).map(|((o, _), _)| SdoMessage::ReadRequest { object: *o }).collect();
            if pending.is_empty() {
                return Ok(results.into_iter().map(|r| r.expect("all answered")).collect());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(SdoError::Timeout {
                    op: SdoOp::Read,
                    object: pending[0].object(),
                    timeout_ms: self.config.timeout.as_millis(),
                    pending: pending.len(),
                });
            }
            self.send_sdo(&pending)?;
            let tick_end = (now + self.config.retry_interval).min(deadline);
            while results.iter().any(Option::is_none) {
                let now = Instant::now();
                if now >= tick_end {
                    break;
                }
                let Some(msgs) = self.poll(tick_end - now)? else { break };
                for m in msgs {
                    match m {
                        SdoMessage::ReadOk { object, value } => match slot.get(&object) {
                            Some(idx) => {
                                for &i in idx {
                                    let want = objects[i].1;
                                    if value.size != want {
                                        return Err(SdoError::SizeMismatch { object, expected: want, got: value.size });
                                    }
                                    results[i] = Some(value);
                                }
                            }
                            None => self.stash(m),
                        },
                        SdoMessage::ReadError { object, code } if slot.contains_key(&object) => {
                            return Err(SdoError::ReadRejected { object, code });
                        }
                        other => self.stash(other),
                    }
                }
            }
        }
    }

    /// Read one object.
    pub fn read_one(&mut self, object: ObjectId, size: ValueSize) -> Result<SdoValue, SdoError> {
        Ok(self.read(&[(object, size)])?[0])
    }

    /// Write a batch and confirm every value by reading it back (re-writing on
    /// mismatch) until all match or the timeout passes.
    pub fn write_confirmed(&mut self, writes: &[(ObjectId, SdoValue)]) -> Result<(), SdoError> {
        let deadline = Instant::now() + self.config.timeout;
        let mut state = vec![WriteState::Write; writes.len()];
        let mut last_read_back: Vec<Option<u64>> = vec![None; writes.len()];
        let index: HashMap<ObjectId, usize> = writes.iter().enumerate().map(|(i, (o, _))| (*o, i)).collect();
        loop {
            if state.iter().all(|s| *s == WriteState::Done) {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                let (i, s) = state.iter().enumerate().find(|(_, s)| **s != WriteState::Done).expect("one pending");
                let (object, value) = writes[i];
                if let Some(read_back) = last_read_back[i] {
                    return Err(SdoError::ConfirmMismatch { object, written: value.raw, read_back });
                }
                let op = if matches!(s, WriteState::Write | WriteState::AwaitAck) { SdoOp::Write } else { SdoOp::Confirm };
                return Err(SdoError::Timeout {
                    op,
                    object,
                    timeout_ms: self.config.timeout.as_millis(),
                    pending: state.iter().filter(|s| **s != WriteState::Done).count(),
                });
            }
            let mut out = Vec::new();
            for (i, s) in state.iter_mut().enumerate() {
                let (object, value) = writes[i];
                match *s {
                    WriteState::Write | WriteState::AwaitAck => {
                        out.push(SdoMessage::WriteRequest { object, value });
                        *s = WriteState::AwaitAck;
                    }
                    WriteState::Confirm | WriteState::AwaitReadBack => {
                        out.push(SdoMessage::ReadRequest { object });
                        *s = WriteState::AwaitReadBack;
                    }
                    WriteState::Done => {}
                }
            }
            self.send_sdo(&out)?;
            let tick_end = (now + self.config.retry_interval).min(deadline);
            while state.iter().any(|s| matches!(s, WriteState::AwaitAck | WriteState::AwaitReadBack)) {
                let now = Instant::now();
                if now >= tick_end {
                    break;
                }
                let Some(msgs) = self.poll(tick_end - now)? else { break };
                for m in msgs {
                    let Some(&i) = index.get(&m.object()) else {
                        self.stash(m);
                        continue;
                    };
                    let (object, value) = writes[i];
                    match (m, state[i]) {
                        (SdoMessage::WriteOk { .. }, WriteState::AwaitAck) => state[i] = WriteState::Confirm,
                        (SdoMessage::WriteError { code, .. }, _) => {
                            return Err(SdoError::WriteRejected { object, code });
                        }
                        (SdoMessage::ReadOk { value: got, .. }, WriteState::AwaitReadBack) => {
                            if got.raw == value.raw && got.size == value.size {
                                state[i] = WriteState::Done;
                            } else {
                                last_read_back[i] = Some(got.raw);
                                state[i] = WriteState::Write;
                            }
                        }
                        (SdoMessage::ReadError { code, .. }, WriteState::AwaitReadBack) => {
                            return Err(SdoError::ReadRejected { object, code });
                        }
                        _ => self.stats.unsolicited_sdo += 1,
                    }
                }
            }
        }
    }
}
