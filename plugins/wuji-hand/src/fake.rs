//! `FakeHand`: an in-process simulated Wuji hand behind [`Transport`].
//!
//! It keeps an object dictionary, answers SDO and PDO frames like the device
//! (decoding them with the same codec), echoes written values on read-back,
//! moves enabled joints toward their targets with a first-order model,
//! streams TPDO feedback when proactive reporting is on, and injects faults on
//! request. Tests inspect what it received (e.g. every PDO target).
//!
//! Usable by a future `kite hand --fake`:
//! `HandBackend::start(FakeHand::new(FakeConfig::default()).transport(), ...)`.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::codec::{
    decode_host_frame, encode_device_pdo, encode_frame, encode_sdo_frames, rad_to_raw, raw_to_rad, DevicePdo, HostFrame, HostPdo, PdoReadId, RawJointFeedback,
    SdoMessage, SdoValue, FRAME_TYPE_SDO,
};
use crate::od::{
    hand, joint, lower_limit_object, split_joint_index, upper_limit_object, FirmwareVersion, Handedness, JointId, ObjectId, CONTROL_MODE_DEFAULT,
    CONTROL_WORD_DISABLE, CONTROL_WORD_ENABLE, JOINT_COUNT, PDO_INTERVAL_LEGACY_US, PRODUCT_SN_WORDS, RESET_ERROR_VALUE, TPDO_ID_POSITIONS,
};
use crate::safety::{JointLimit, DEFAULT_EFFORT_LIMIT_A, MAX_EFFORT_LIMIT_A, MILLIAMPS_PER_AMP, WUJI_RIGHT_URDF_LIMITS_RAD};
use crate::transport::{Transport, TransportError};

/// SDO abort code: object does not exist (CANopen 0x06020000).
pub const SDO_ERR_NO_OBJECT: u32 = 0x0602_0000;
/// SDO abort code: write to a read-only object (CANopen 0x06010002).
pub const SDO_ERR_READ_ONLY: u32 = 0x0601_0002;
/// SDO abort code: value out of range (CANopen 0x06090030).
pub const SDO_ERR_VALUE_RANGE: u32 = 0x0609_0030;
/// SDO abort code the fake uses for an injected write failure (general error 0x08000000).
pub const SDO_ERR_GENERAL: u32 = 0x0800_0000;
/// How much wider than the URDF the fake's factory limits are, rad.
pub const FACTORY_MARGIN_RAD: f64 = 0.02;
/// Sleep between polls of an empty receive queue.
pub const FAKE_POLL_INTERVAL: Duration = Duration::from_micros(50);
/// Largest physics step, s (longer gaps are split off).
pub const MAX_PHYSICS_STEP_S: f64 = 0.1;
/// Simulated effort per rad of tracking error, A/rad.
pub const EFFORT_PER_RAD_ERROR_A: f64 = 2.0;
/// Tolerance for "target outside the factory limits", rad (covers int32 rounding).
pub const LIMIT_CHECK_TOLERANCE_RAD: f64 = 1e-6;

/// What the simulated device is.
#[derive(Clone, Debug, PartialEq)]
pub struct FakeConfig {
    pub hand_firmware: FirmwareVersion,
    pub joint_firmware: FirmwareVersion,
    /// Reported when the hand firmware has the object (>= 3.1.0-D).
    pub full_system_firmware: FirmwareVersion,
    pub handedness: Handedness,
    /// URDF sign, rad.
    pub factory_limits: [JointLimit; JOINT_COUNT],
    pub initial_positions_rad: [f64; JOINT_COUNT],
    /// First-order time constant of each joint, s.
    pub time_constant_s: f64,
    pub input_voltage_v: f32,
    pub temperature_c: f32,
    pub product_sn: String,
}

impl Default for FakeConfig {
    /// Firmware new enough for every feature flag (hand 3.2.0-B, joints 6.4.0-J,
    /// full-system 1.2.0), right hand, factory limits 0.02 rad wider than the URDF.
    fn default() -> Self {
        let mut lim = [JointLimit { lower_rad: 0.0, upper_rad: 0.0 }; JOINT_COUNT];
        let mut q0 = [0.0; JOINT_COUNT];
        for (i, (_, lo, hi)) in WUJI_RIGHT_URDF_LIMITS_RAD.iter().enumerate() {
            lim[i] = JointLimit { lower_rad: lo - FACTORY_MARGIN_RAD, upper_rad: hi + FACTORY_MARGIN_RAD };
            q0[i] = 0.0f64.clamp(*lo, *hi);
        }
        FakeConfig {
            hand_firmware: FirmwareVersion::new(3, 2, 0, b'B'),
            joint_firmware: FirmwareVersion::new(6, 4, 0, b'J'),
            full_system_firmware: FirmwareVersion::new(1, 2, 0, 0),
            handedness: Handedness::Right,
            factory_limits: lim,
            initial_positions_rad: q0,
            time_constant_s: 0.02,
            input_voltage_v: 24.0,
            temperature_c: 35.0,
            product_sn: "WUJIFAKE0001".into(),
        }
    }
}

impl FakeConfig {
    /// Old firmware: hand 3.0.0, joints 6.3.0, no full-system version — no feature flags.
    pub fn legacy_firmware() -> Self {
        FakeConfig { hand_firmware: FirmwareVersion::new(3, 0, 0, 0), joint_firmware: FirmwareVersion::new(6, 3, 0, 0), ..FakeConfig::default() }
    }
}

/// Faults to inject.
#[derive(Clone, Debug, PartialEq)]
pub enum Fault {
    /// Swallow every frame: no SDO answers, no feedback (timeouts).
    NoAnswer,
    /// Unplugged: send and receive fail with [`TransportError::Disconnected`].
    Disconnect,
    /// Replace every reply by a malformed frame (bad magic, truncation, unknown codes, in turn).
    CorruptReplies,
    /// Put a malformed frame before every (correct) reply.
    GarbageBeforeReplies,
    /// Answer writes to `object` with an SDO write error.
    WriteFailure { object: ObjectId, code: u32 },
    /// Acknowledge writes to `object` but keep the old value (read-back mismatch).
    IgnoreWrites { object: ObjectId },
    /// Report position `offset_rad` away from the true one on `joint` (e.g. beyond its limit).
    PositionOffset { joint: usize, offset_rad: f64 },
}

/// What a timed fault does ([`TimedFault`]).
#[derive(Clone, Debug, PartialEq)]
pub enum TimedFaultKind {
    /// The cable is pulled ([`Fault::Disconnect`]).
    Disconnect,
    /// The device stops answering ([`Fault::NoAnswer`]).
    Silent,
    /// Joint `joint` (flat index) reports error bit `bit` (7, transmission slip, is critical).
    ErrorBit { joint: usize, bit: u8 },
    /// The host's control loop stops commanding (not a device fault: the caller stalls).
    Late,
}

/// A fault at a time after the start, for rehearsing faults without hardware:
/// `kite hand bench --fake --fault disconnect@2s|silent@1s|error-bit@1.5s|late@1s`.
/// `error-bit` takes an optional joint and bit: `error-bit@1.5s:3:7`.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedFault {
    pub at: Duration,
    pub kind: TimedFaultKind,
}

/// Default joint and bit of `error-bit@T`: joint 0, bit 7 (transmission slip, critical).
pub const DEFAULT_ERROR_BIT: (usize, u8) = (0, 7);

impl std::str::FromStr for TimedFault {
    type Err = String;
    fn from_str(spec: &str) -> Result<Self, String> {
        let usage = "expected KIND@TIME with KIND disconnect, silent, error-bit[:JOINT:BIT] or late and TIME seconds like 2s or 0.5 (at most 3600)";
        let (kind, rest) = spec.split_once('@').ok_or_else(|| format!("fault `{spec}`: {usage}"))?;
        let (time, extra) = match rest.split_once(':') {
            Some((t, e)) => (t, Some(e)),
            None => (rest, None),
        };
        let secs: f64 = time.trim_end_matches('s').parse().map_err(|_| format!("fault `{spec}`: time `{time}`; {usage}"))?;
        if !(secs.is_finite() && (0.0..=3600.0).contains(&secs)) {
            return Err(format!("fault `{spec}`: time {secs} s; {usage}"));
        }
        let kind = match (kind, extra) {
            ("disconnect", None) => TimedFaultKind::Disconnect,
            ("silent", None) => TimedFaultKind::Silent,
            ("late", None) => TimedFaultKind::Late,
            ("error-bit", None) => TimedFaultKind::ErrorBit { joint: DEFAULT_ERROR_BIT.0, bit: DEFAULT_ERROR_BIT.1 },
            ("error-bit", Some(e)) => {
                let (j, b) = e.split_once(':').ok_or_else(|| format!("fault `{spec}`: error-bit takes JOINT:BIT after the time"))?;
                let joint: usize =
                    j.parse().ok().filter(|&j| j < JOINT_COUNT).ok_or_else(|| format!("fault `{spec}`: joint `{j}`; expected 0 to {}", JOINT_COUNT - 1))?;
                let bit: u8 = b.parse().ok().filter(|&b| b < 32).ok_or_else(|| format!("fault `{spec}`: bit `{b}`; expected 0 to 31"))?;
                TimedFaultKind::ErrorBit { joint, bit }
            }
            _ => return Err(format!("fault `{spec}`: {usage}")),
        };
        Ok(TimedFault { at: Duration::from_secs_f64(secs), kind })
    }
}

/// Counters of the fake.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FakeStats {
    pub sdo_requests: u64,
    pub pdo_commands: u64,
    pub pdo_read_requests: u64,
    /// Frames the device could not decode.
    pub malformed_received: u64,
    /// PDO targets outside the factory limits (per joint).
    pub out_of_limit_targets: u64,
    /// PDO commands ignored because PdoEnabled was 0.
    pub pdo_ignored: u64,
    pub frames_sent: u64,
}

struct FakeState {
    cfg: FakeConfig,
    od: HashMap<ObjectId, SdoValue>,
    q_rad: [f64; JOINT_COUNT],
    target_rad: [f64; JOINT_COUNT],
    error_codes: [u32; JOINT_COUNT],
    out: VecDeque<Vec<u8>>,
    faults: Vec<Fault>,
    last_step: Instant,
    last_stream: Instant,
    received_targets: Vec<[f64; JOINT_COUNT]>,
    stats: FakeStats,
    corrupt_counter: u32,
}

/// Handle to the simulated hand; clone freely. Give [`FakeHand::transport`] to the driver.
#[derive(Clone)]
pub struct FakeHand {
    inner: Arc<Mutex<FakeState>>,
}

/// The driver's end of a [`FakeHand`].
pub struct FakeTransport {
    inner: Arc<Mutex<FakeState>>,
}

const WRITABLE_JOINT: &[crate::od::JointObject] = &[
    joint::CONTROL_MODE,
    joint::SIN_LEVEL,
    joint::POSITION_FILTER_CUTOFF_HZ,
    joint::TORQUE_SLOPE_LIMIT_PER_CYCLE,
    joint::EFFORT_LIMIT_MA,
    joint::RESET_ERROR,
    joint::CONTROL_WORD,
    joint::TARGET_POSITION,
];
const WRITABLE_HAND: &[crate::od::HandObject] = &[
    hand::RPDO_DIRECTLY_DISTRIBUTE,
    hand::TPDO_PROACTIVELY_REPORT,
    hand::PDO_ENABLED,
    hand::RPDO_ID,
    hand::TPDO_ID,
    hand::PDO_INTERVAL_US,
    hand::RPDO_TRIGGER_OFFSET_US,
    hand::TPDO_TRIGGER_OFFSET_US,
];

fn lock(m: &Mutex<FakeState>) -> MutexGuard<'_, FakeState> {
    // A panic in another test thread must not hide the device state.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl FakeHand {
    pub fn new(cfg: FakeConfig) -> Self {
        let mut od = HashMap::new();
        let fs_available = cfg.hand_firmware >= crate::od::FULL_SYSTEM_VERSION_SINCE;
        od.insert(hand::FIRMWARE_VERSION.id, SdoValue::u32(cfg.hand_firmware.raw()));
        od.insert(hand::FIRMWARE_DATE.id, SdoValue::u32(0x2026_0427));
        if fs_available {
            od.insert(hand::FULL_SYSTEM_VERSION.id, SdoValue::u32(cfg.full_system_firmware.raw()));
        }
        od.insert(hand::HANDEDNESS.id, SdoValue::u8(cfg.handedness.raw()));
        let mut sn = cfg.product_sn.clone().into_bytes();
        sn.resize(PRODUCT_SN_WORDS.len() * 4, 0);
        for (k, o) in PRODUCT_SN_WORDS.iter().enumerate() {
            od.insert(o.id, SdoValue::u32(u32::from_le_bytes([sn[4 * k], sn[4 * k + 1], sn[4 * k + 2], sn[4 * k + 3]])));
        }
        od.insert(hand::TEMPERATURE_C.id, SdoValue::f32(cfg.temperature_c));
        od.insert(hand::INPUT_VOLTAGE_V.id, SdoValue::f32(cfg.input_voltage_v));
        od.insert(hand::RPDO_DIRECTLY_DISTRIBUTE.id, SdoValue::u8(0));
        od.insert(hand::TPDO_PROACTIVELY_REPORT.id, SdoValue::u8(0));
        od.insert(hand::PDO_ENABLED.id, SdoValue::u8(0));
        od.insert(hand::RPDO_ID.id, SdoValue::u16(0));
        od.insert(hand::TPDO_ID.id, SdoValue::u16(TPDO_ID_POSITIONS));
        od.insert(hand::PDO_INTERVAL_US.id, SdoValue::u32(PDO_INTERVAL_LEGACY_US));
        od.insert(hand::RPDO_TRIGGER_OFFSET_US.id, SdoValue::u32(0));
        od.insert(hand::TPDO_TRIGGER_OFFSET_US.id, SdoValue::u32(0));
        for j in JointId::all() {
            let i = j.flat();
            od.insert(joint::FIRMWARE_VERSION.at(j), SdoValue::u32(cfg.joint_firmware.raw()));
            od.insert(joint::FIRMWARE_DATE.at(j), SdoValue::u32(0x2026_0427));
            od.insert(joint::CONTROL_MODE.at(j), SdoValue::u16(CONTROL_MODE_DEFAULT));
            od.insert(joint::SIN_LEVEL.at(j), SdoValue::u16(0));
            od.insert(joint::POSITION_FILTER_CUTOFF_HZ.at(j), SdoValue::f32(0.0));
            od.insert(joint::TORQUE_SLOPE_LIMIT_PER_CYCLE.at(j), SdoValue::f32(0.0));
            od.insert(joint::EFFORT_LIMIT_MA.at(j), SdoValue::u16((DEFAULT_EFFORT_LIMIT_A * MILLIAMPS_PER_AMP) as u16));
            od.insert(joint::BUS_VOLTAGE_V.at(j), SdoValue::f32(cfg.input_voltage_v));
            od.insert(joint::TEMPERATURE_C.at(j), SdoValue::f32(cfg.temperature_c));
            od.insert(joint::RESET_ERROR.at(j), SdoValue::u16(0));
            od.insert(joint::CONTROL_WORD.at(j), SdoValue::u16(CONTROL_WORD_DISABLE));
            let l = cfg.factory_limits[i];
            od.insert(upper_limit_object(j), SdoValue::i32(rad_to_raw(l.upper_rad, j.is_reversed())));
            od.insert(lower_limit_object(j), SdoValue::i32(rad_to_raw(l.lower_rad, j.is_reversed())));
        }
        let now = Instant::now();
        let q = cfg.initial_positions_rad;
        FakeHand {
            inner: Arc::new(Mutex::new(FakeState {
                cfg,
                od,
                q_rad: q,
                target_rad: q,
                error_codes: [0; JOINT_COUNT],
                out: VecDeque::new(),
                faults: Vec::new(),
                last_step: now,
                last_stream: now,
                received_targets: Vec::new(),
                stats: FakeStats::default(),
                corrupt_counter: 0,
            })),
        }
    }

    /// The driver's end.
    pub fn transport(&self) -> FakeTransport {
        FakeTransport { inner: self.inner.clone() }
    }

    /// Start injecting `fault` (stays until [`FakeHand::clear_faults`]).
    pub fn inject(&self, fault: Fault) {
        lock(&self.inner).faults.push(fault);
    }
    pub fn clear_faults(&self) {
        lock(&self.inner).faults.clear();
    }
    /// Injects the device faults of `faults` at their times after now, from a
    /// thread of their own ([`TimedFaultKind::Late`] is the caller's to act on; ignored here).
    pub fn schedule(&self, faults: &[TimedFault]) {
        let mut faults: Vec<TimedFault> = faults.iter().filter(|f| f.kind != TimedFaultKind::Late).cloned().collect();
        if faults.is_empty() {
            return;
        }
        faults.sort_by_key(|f| f.at);
        let me = self.clone();
        let t0 = Instant::now();
        std::thread::spawn(move || {
            for f in faults {
                std::thread::sleep((t0 + f.at).saturating_duration_since(Instant::now()));
                match f.kind {
                    TimedFaultKind::Disconnect => me.inject(Fault::Disconnect),
                    TimedFaultKind::Silent => me.inject(Fault::NoAnswer),
                    TimedFaultKind::ErrorBit { joint, bit } => me.set_error_code(joint, 1 << bit),
                    TimedFaultKind::Late => {}
                }
            }
        });
    }
    /// Set the error code of joint `joint` (flat index); reported in TPDO 0x02 and 0x3F.0.
    pub fn set_error_code(&self, joint: usize, code: u32) {
        if let Some(c) = lock(&self.inner).error_codes.get_mut(joint) {
            *c = code;
        }
    }
    /// Every PDO target received so far (URDF sign, rad).
    pub fn received_targets_rad(&self) -> Vec<[f64; JOINT_COUNT]> {
        lock(&self.inner).received_targets.clone()
    }
    pub fn stats(&self) -> FakeStats {
        lock(&self.inner).stats
    }
    /// True position of each joint (URDF sign, rad).
    pub fn positions_rad(&self) -> [f64; JOINT_COUNT] {
        lock(&self.inner).q_rad
    }
    /// Which joints are enabled (control word 1).
    pub fn enabled_joints(&self) -> [bool; JOINT_COUNT] {
        let s = lock(&self.inner);
        let mut e = [false; JOINT_COUNT];
        for j in JointId::all() {
            e[j.flat()] = s.enabled(j);
        }
        e
    }
    /// Current value of an object in the dictionary.
    pub fn object(&self, id: ObjectId) -> Option<SdoValue> {
        lock(&self.inner).od.get(&id).copied()
    }
    /// Factory limits the fake reports.
    pub fn factory_limits(&self) -> [JointLimit; JOINT_COUNT] {
        lock(&self.inner).cfg.factory_limits
    }
}

impl FakeState {
    fn has(&self, f: impl Fn(&Fault) -> bool) -> bool {
        self.faults.iter().any(f)
    }
    fn enabled(&self, j: JointId) -> bool {
        self.od.get(&joint::CONTROL_WORD.at(j)).map(|v| v.as_u16()) == Some(CONTROL_WORD_ENABLE)
    }
    fn od_u8(&self, o: crate::od::HandObject) -> u8 {
        self.od.get(&o.id).map(|v| v.as_u8()).unwrap_or(0)
    }

    fn step(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.last_step).as_secs_f64().min(MAX_PHYSICS_STEP_S);
        self.last_step = now;
        let alpha = 1.0 - (-dt / self.cfg.time_constant_s.max(1e-6)).exp();
        for j in JointId::all() {
            let i = j.flat();
            if self.enabled(j) {
                self.q_rad[i] += (self.target_rad[i] - self.q_rad[i]) * alpha;
            }
            self.q_rad[i] = self.cfg.factory_limits[i].clamp(self.q_rad[i]);
        }
    }

    fn reported_position_rad(&self, i: usize) -> f64 {
        let off: f64 = self
            .faults
            .iter()
            .filter_map(|f| match f {
                Fault::PositionOffset { joint, offset_rad } if *joint == i => Some(*offset_rad),
                _ => None,
            })
            .sum();
        self.q_rad[i] + off
    }

    fn feedback(&self, read_id: PdoReadId) -> Option<DevicePdo> {
        let raw = |j: JointId| rad_to_raw(self.reported_position_rad(j.flat()), j.is_reversed());
        match read_id {
            PdoReadId::None => None,
            PdoReadId::Positions => {
                let mut p = [0i32; JOINT_COUNT];
                for j in JointId::all() {
                    p[j.flat()] = raw(j);
                }
                Some(DevicePdo::Positions(p))
            }
            PdoReadId::PositionEffortError => {
                let mut f = [RawJointFeedback::default(); JOINT_COUNT];
                for j in JointId::all() {
                    let i = j.flat();
                    let limit_a = self.od.get(&joint::EFFORT_LIMIT_MA.at(j)).map(|v| v.as_u16() as f64 / MILLIAMPS_PER_AMP).unwrap_or(0.0);
                    let effort = if self.enabled(j) { ((self.target_rad[i] - self.q_rad[i]) * EFFORT_PER_RAD_ERROR_A).clamp(-limit_a, limit_a) } else { 0.0 };
                    f[i] = RawJointFeedback { position_raw: raw(j), effort: effort as f32, error_code: self.error_codes[i] };
                }
                Some(DevicePdo::PositionEffortError(Box::new(f)))
            }
        }
    }

    fn emit(&mut self, frame: Vec<u8>) {
        if self.has(|f| matches!(f, Fault::NoAnswer)) {
            return;
        }
        if self.has(|f| matches!(f, Fault::GarbageBeforeReplies)) {
            let g = self.corrupt(&frame);
            self.out.push_back(g);
        }
        if self.has(|f| matches!(f, Fault::CorruptReplies)) {
            let g = self.corrupt(&frame);
            self.out.push_back(g);
        } else {
            self.out.push_back(frame);
        }
        self.stats.frames_sent += 1;
    }

    /// A malformed version of `frame`, cycling through the kinds of damage.
    fn corrupt(&mut self, frame: &[u8]) -> Vec<u8> {
        self.corrupt_counter = self.corrupt_counter.wrapping_add(1);
        let mut f = frame.to_vec();
        match self.corrupt_counter % 4 {
            0 => {
                f[0] ^= 0xFF; // bad magic
            }
            1 => f.truncate(f.len().min(crate::codec::HEADER_LEN + 3)), // cut mid sub-message
            2 => {
                // Unknown SDO control byte.
                f = encode_frame(FRAME_TYPE_SDO, &[0x77, 0x20, 0x00, 0x00]).expect("small");
            }
            _ => {
                if f.len() > 6 {
                    f[6] = 0x5A; // unknown frame type
                }
            }
        }
        f
    }

    fn handle_frame(&mut self, bytes: &[u8]) {
        self.step(Instant::now());
        match decode_host_frame(bytes) {
            Err(_) => self.stats.malformed_received += 1,
            Ok(HostFrame::Sdo(msgs)) => {
                let replies: Vec<SdoMessage> = msgs.iter().filter_map(|m| self.handle_sdo(m)).collect();
                for f in encode_sdo_frames(&replies) {
                    self.emit(f);
                }
            }
            Ok(HostFrame::Pdo(p)) => self.handle_pdo(p),
        }
    }

    fn handle_pdo(&mut self, p: HostPdo) {
        match p {
            HostPdo::ReadRequest { read_id } => {
                self.stats.pdo_read_requests += 1;
                if let Some(fb) = self.feedback(read_id) {
                    self.emit(encode_device_pdo(&fb));
                }
            }
            HostPdo::Command { read_id, targets_raw, .. } => {
                self.stats.pdo_commands += 1;
                let mut q = [0.0; JOINT_COUNT];
                for j in JointId::all() {
                    let i = j.flat();
                    q[i] = raw_to_rad(targets_raw[i], j.is_reversed());
                    let l = self.cfg.factory_limits[i];
                    if q[i] < l.lower_rad - LIMIT_CHECK_TOLERANCE_RAD || q[i] > l.upper_rad + LIMIT_CHECK_TOLERANCE_RAD {
                        self.stats.out_of_limit_targets += 1;
                    }
                }
                self.received_targets.push(q);
                if self.od_u8(hand::PDO_ENABLED) == 0 {
                    self.stats.pdo_ignored += 1;
                    return;
                }
                for j in JointId::all() {
                    if self.enabled(j) {
                        let i = j.flat();
                        self.target_rad[i] = self.cfg.factory_limits[i].clamp(q[i]);
                    }
                }
                if let Some(fb) = self.feedback(read_id) {
                    self.emit(encode_device_pdo(&fb));
                }
            }
            HostPdo::LatencyTest { id } => {
                let mut words = vec![0u32; crate::codec::LATENCY_RESULT_LEN / 4];
                for k in 0..JOINT_COUNT {
                    words[k * 6] = id;
                }
                self.emit(encode_device_pdo(&DevicePdo::LatencyTest(words)));
            }
        }
    }

    fn is_writable(&self, id: ObjectId) -> bool {
        if WRITABLE_HAND.iter().any(|h| h.id == id) {
            return true;
        }
        match split_joint_index(id.index) {
            Some((_, base)) => WRITABLE_JOINT.iter().any(|o| o.base == base && o.sub == id.sub),
            None => false,
        }
    }

    fn handle_sdo(&mut self, m: &SdoMessage) -> Option<SdoMessage> {
        self.stats.sdo_requests += 1;
        match *m {
            SdoMessage::ReadRequest { object } => Some(self.read(object)),
            SdoMessage::WriteRequest { object, value } => Some(self.write(object, value)),
            // Responses sent to the device are nonsense; a real device would ignore them.
            _ => None,
        }
    }

    fn read(&self, object: ObjectId) -> SdoMessage {
        if let Some((j, base)) = split_joint_index(object.index) {
            let i = j.flat();
            if base == joint::ACTUAL_POSITION.base && object.sub == joint::ACTUAL_POSITION.sub {
                let raw = rad_to_raw(self.reported_position_rad(i), j.is_reversed());
                return SdoMessage::ReadOk { object, value: SdoValue::i32(raw) };
            }
            if base == joint::TARGET_POSITION.base && object.sub == joint::TARGET_POSITION.sub {
                let raw = rad_to_raw(self.target_rad[i], j.is_reversed());
                return SdoMessage::ReadOk { object, value: SdoValue::i32(raw) };
            }
            if base == joint::ERROR_CODE.base && object.sub == joint::ERROR_CODE.sub {
                return SdoMessage::ReadOk { object, value: SdoValue::u32(self.error_codes[i]) };
            }
        }
        if object == hand::SYSTEM_TIME_US.id {
            let t = self.last_step.elapsed().as_micros() as u32;
            return SdoMessage::ReadOk { object, value: SdoValue::u32(t) };
        }
        match self.od.get(&object) {
            Some(v) => SdoMessage::ReadOk { object, value: *v },
            None => SdoMessage::ReadError { object, code: SDO_ERR_NO_OBJECT },
        }
    }

    fn write(&mut self, object: ObjectId, value: SdoValue) -> SdoMessage {
        if let Some(code) = self.faults.iter().find_map(|f| match f {
            Fault::WriteFailure { object: o, code } if *o == object => Some(*code),
            _ => None,
        }) {
            return SdoMessage::WriteError { object, code };
        }
        if !self.is_writable(object) {
            return SdoMessage::WriteError { object, code: if self.od.contains_key(&object) { SDO_ERR_READ_ONLY } else { SDO_ERR_NO_OBJECT } };
        }
        if self.has(|f| matches!(f, Fault::IgnoreWrites { object: o } if *o == object)) {
            return SdoMessage::WriteOk { object };
        }
        if let Some((j, base)) = split_joint_index(object.index) {
            let i = j.flat();
            if base == joint::CONTROL_WORD.base && object.sub == joint::CONTROL_WORD.sub {
                match value.as_u16() {
                    CONTROL_WORD_ENABLE => {
                        if !self.enabled(j) {
                            self.target_rad[i] = self.q_rad[i];
                        }
                    }
                    CONTROL_WORD_DISABLE => {}
                    _ => return SdoMessage::WriteError { object, code: SDO_ERR_VALUE_RANGE },
                }
            }
            if base == joint::EFFORT_LIMIT_MA.base && object.sub == joint::EFFORT_LIMIT_MA.sub && value.as_u16() as f64 > MAX_EFFORT_LIMIT_A * MILLIAMPS_PER_AMP
            {
                return SdoMessage::WriteError { object, code: SDO_ERR_VALUE_RANGE };
            }
            if base == joint::RESET_ERROR.base && object.sub == joint::RESET_ERROR.sub && value.as_u16() == RESET_ERROR_VALUE {
                self.error_codes[i] = 0;
            }
            if base == joint::TARGET_POSITION.base && object.sub == joint::TARGET_POSITION.sub {
                if self.enabled(j) {
                    self.target_rad[i] = self.cfg.factory_limits[i].clamp(raw_to_rad(value.as_i32(), j.is_reversed()));
                }
                return SdoMessage::WriteOk { object };
            }
        }
        self.od.insert(object, value);
        SdoMessage::WriteOk { object }
    }

    fn maybe_stream(&mut self, now: Instant) {
        if !self.out.is_empty() || self.od_u8(hand::TPDO_PROACTIVELY_REPORT) == 0 || self.od_u8(hand::PDO_ENABLED) == 0 {
            return;
        }
        let interval_us = self.od.get(&hand::PDO_INTERVAL_US.id).map(|v| v.as_u32()).unwrap_or(PDO_INTERVAL_LEGACY_US);
        if now.saturating_duration_since(self.last_stream) < Duration::from_micros(interval_us as u64) {
            return;
        }
        self.last_stream = now;
        let read_id = match self.od.get(&hand::TPDO_ID.id).map(|v| v.as_u16()) {
            Some(2) => PdoReadId::PositionEffortError,
            _ => PdoReadId::Positions,
        };
        if let Some(fb) = self.feedback(read_id) {
            self.emit(encode_device_pdo(&fb));
        }
    }
}

impl Transport for FakeTransport {
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        let mut s = lock(&self.inner);
        if s.has(|f| matches!(f, Fault::Disconnect)) {
            return Err(TransportError::Disconnected);
        }
        if frame.len() > crate::codec::MAX_FRAME_LEN {
            return Err(TransportError::FrameTooLong { len: frame.len(), max: crate::codec::MAX_FRAME_LEN });
        }
        s.handle_frame(frame);
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, TransportError> {
        let deadline = Instant::now() + timeout;
        loop {
            {
                let mut s = lock(&self.inner);
                if s.has(|f| matches!(f, Fault::Disconnect)) {
                    return Err(TransportError::Disconnected);
                }
                let now = Instant::now();
                s.step(now);
                s.maybe_stream(now);
                if let Some(f) = s.out.pop_front() {
                    return Ok(Some(f));
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep(FAKE_POLL_INTERVAL.min(deadline - now));
        }
    }

    fn is_connected(&self) -> bool {
        !lock(&self.inner).has(|f| matches!(f, Fault::Disconnect))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fake_answers_sdo_read_and_echoes_writes() {
        let fake = FakeHand::new(FakeConfig::default());
        let mut t = fake.transport();
        let j = JointId { finger: 1, joint: 2 };
        let o = joint::CONTROL_MODE.at(j);
        let frames = encode_sdo_frames(&[
            SdoMessage::WriteRequest { object: o, value: SdoValue::u16(9) },
            SdoMessage::ReadRequest { object: o },
            SdoMessage::ReadRequest { object: ObjectId::new(0x1234, 0) },
        ]);
        t.send(&frames[0]).unwrap();
        let r = t.recv(Duration::from_millis(10)).unwrap().unwrap();
        let crate::codec::DeviceFrame::Sdo(m) = crate::codec::decode_device_frame(&r).unwrap() else { panic!() };
        assert_eq!(
            m,
            vec![
                SdoMessage::WriteOk { object: o },
                SdoMessage::ReadOk { object: o, value: SdoValue::u16(9) },
                SdoMessage::ReadError { object: ObjectId::new(0x1234, 0), code: SDO_ERR_NO_OBJECT },
            ]
        );
    }
}
