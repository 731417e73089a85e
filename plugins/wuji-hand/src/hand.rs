//! The hand driver: init sequence, factory limits, enable/disable, realtime
//! PDO targets and feedback. It does no clamping of its own; runtimes go
//! through [`crate::backend::HandBackend`], which adds the safety layer.

use std::time::{Duration, Instant};

use thiserror::Error;

use crate::codec::{encode_host_pdo, raw_to_rad, targets_rad_to_raw, DevicePdo, HostPdo, PdoReadId, SdoValue};
use crate::od::{
    hand, joint, lower_limit_object, upper_limit_object, Features, FirmwareVersion, Handedness, JointId, ObjectId, ValueSize, CONTROL_MODE_DEFAULT,
    CONTROL_MODE_REALTIME_FIRMWARE_FILTER, CONTROL_MODE_REALTIME_HOST_FILTER, CONTROL_WORD_DISABLE, CONTROL_WORD_ENABLE, FULL_SYSTEM_VERSION_SINCE,
    JOINT_COUNT, MIN_HAND_FIRMWARE, PDO_INTERVAL_DIRECT_US, PDO_INTERVAL_LEGACY_US, PRODUCT_SN_WORDS, RESET_ERROR_VALUE, RPDO_ID_TARGETS, TPDO_ID_POSITIONS,
    TPDO_ID_POSITION_EFFORT_ERROR,
};
use crate::safety::{clamp_effort_limit_a, JointLimit, DEFAULT_EFFORT_LIMIT_A, MILLIAMPS_PER_AMP};
use crate::sdo::{Link, LinkStats, SdoConfig, SdoError};
use crate::transport::{Transport, TransportError};

/// Vendor default cutoff of the firmware target low-pass, Hz.
pub const DEFAULT_FILTER_CUTOFF_HZ: f32 = 5.0;
/// SDO timeout used for the best-effort disable on drop.
pub const DROP_DISABLE_TIMEOUT: Duration = Duration::from_millis(100);

/// Errors of the driver.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HandError {
    #[error(transparent)]
    Sdo(#[from] SdoError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("hand firmware {found} is older than the supported {MIN_HAND_FIRMWARE}; ask the vendor for an upgrade")]
    FirmwareTooOld { found: FirmwareVersion },
    #[error("invalid handedness value {0} in 0x5090.0 (expected 0 = right or 1 = left)")]
    InvalidHandedness(u8),
    #[error("device factory limit of {joint} is not an ordered range: [{lower_rad}, {upper_rad}] rad")]
    InvalidFactoryLimit { joint: JointId, lower_rad: f64, upper_rad: f64 },
}

/// Driver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandConfig {
    pub sdo: SdoConfig,
    /// Per-joint effort (current) limit, A; clamped to <= 3.5 A.
    pub effort_limit_a: f64,
    /// Firmware low-pass cutoff on targets, Hz (firmware-filter path only).
    pub filter_cutoff_hz: f32,
}

impl Default for HandConfig {
    fn default() -> Self {
        HandConfig { sdo: SdoConfig::default(), effort_limit_a: DEFAULT_EFFORT_LIMIT_A, filter_cutoff_hz: DEFAULT_FILTER_CUTOFF_HZ }
    }
}

/// What the init sequence learned about the device.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceInfo {
    pub hand_firmware: FirmwareVersion,
    /// `None` on hand firmware older than 3.1.0-D.
    pub full_system_firmware: Option<FirmwareVersion>,
    pub joint_firmware: [FirmwareVersion; JOINT_COUNT],
    pub features: Features,
    pub handedness: Handedness,
    /// Product serial number (full-system >= 1.1.0).
    pub product_sn: Option<String>,
    /// Control mode written at init.
    pub control_mode: u16,
    /// Effort limit written at init, A.
    pub effort_limit_a: f64,
    /// Feedback requested with each PDO command.
    pub feedback: PdoReadId,
}

/// One feedback sample in URDF sign.
#[derive(Clone, Debug, PartialEq)]
pub struct Feedback {
    pub positions_rad: [f64; JOINT_COUNT],
    /// Effort as reported in TPDO 0x02 (the SDK's unit, A), if requested.
    pub efforts: Option<[f64; JOINT_COUNT]>,
    /// Per-joint error codes, if TPDO 0x02 is used.
    pub error_codes: Option<[u32; JOINT_COUNT]>,
    pub received_at: Instant,
}

impl Feedback {
    fn from_pdo(at: Instant, p: &DevicePdo) -> Option<Feedback> {
        let rad = |raw: i32, j: JointId| raw_to_rad(raw, j.is_reversed());
        match p {
            DevicePdo::Positions(pos) => {
                let mut q = [0.0; JOINT_COUNT];
                for j in JointId::all() {
                    q[j.flat()] = rad(pos[j.flat()], j);
                }
                Some(Feedback { positions_rad: q, efforts: None, error_codes: None, received_at: at })
            }
            DevicePdo::PositionEffortError(js) => {
                let (mut q, mut e, mut c) = ([0.0; JOINT_COUNT], [0.0; JOINT_COUNT], [0u32; JOINT_COUNT]);
                for j in JointId::all() {
                    let f = js[j.flat()];
                    q[j.flat()] = rad(f.position_raw, j);
                    e[j.flat()] = f.effort as f64;
                    c[j.flat()] = f.error_code;
                }
                Some(Feedback { positions_rad: q, efforts: Some(e), error_codes: Some(c), received_at: at })
            }
            DevicePdo::LatencyTest(_) => None,
        }
    }
}

/// The Wuji hand driver over any [`Transport`].
pub struct Hand<T: Transport> {
    link: Link<T>,
    config: HandConfig,
    info: DeviceInfo,
    factory_limits: [JointLimit; JOINT_COUNT],
    enabled: bool,
    latest_feedback: Option<Feedback>,
    start: Instant,
}

fn joint_objects(o: crate::od::JointObject) -> Vec<(ObjectId, ValueSize)> {
    JointId::all().map(|j| (o.at(j), o.size)).collect()
}

impl<T: Transport> Hand<T> {
    /// Connect and run the init sequence:
    /// 1. read hand, full-system and 20 joint firmware versions, derive features
    ///    (hand < 3.0.0 is refused), handedness and serial number;
    /// 2. disable all joints;
    /// 3. control mode (9 with firmware filter, else 5), firmware filter cutoff,
    ///    PDO config (RPDO 0x01, TPDO 0x02 or 0x01, interval 1000/2000 us,
    ///    enabled), effort limit (clamped to <= 3.5 A), RPDO direct / TPDO
    ///    proactive report when supported;
    /// 4. read the factory limits.
    ///
    /// Joints stay disabled; call [`Hand::enable`].
    pub fn connect(transport: T, config: HandConfig) -> Result<Self, HandError> {
        let mut link = Link::new(transport, config.sdo);
        let hand_fw = FirmwareVersion::from_raw(link.read_one(hand::FIRMWARE_VERSION.id, ValueSize::U32)?.as_u32());
        if hand_fw < MIN_HAND_FIRMWARE {
            return Err(HandError::FirmwareTooOld { found: hand_fw });
        }
        let jv = link.read(&joint_objects(joint::FIRMWARE_VERSION))?;
        let mut joint_fw = [FirmwareVersion::default(); JOINT_COUNT];
        for (d, v) in joint_fw.iter_mut().zip(&jv) {
            *d = FirmwareVersion::from_raw(v.as_u32());
        }
        let full = if hand_fw >= FULL_SYSTEM_VERSION_SINCE {
            Some(FirmwareVersion::from_raw(link.read_one(hand::FULL_SYSTEM_VERSION.id, ValueSize::U32)?.as_u32()))
        } else {
            None
        };
        let features = Features::derive(hand_fw, &joint_fw, full);
        let h = link.read_one(hand::HANDEDNESS.id, ValueSize::U8)?.as_u8();
        let handedness = Handedness::from_raw(h).ok_or(HandError::InvalidHandedness(h))?;
        let product_sn = if features.product_sn {
            let words = link.read(&PRODUCT_SN_WORDS.map(|o| (o.id, o.size)))?;
            let bytes: Vec<u8> = words.iter().flat_map(|w| w.as_u32().to_le_bytes()).filter(|b| *b != 0).collect();
            Some(String::from_utf8_lossy(&bytes).trim().to_string())
        } else {
            None
        };

        // Disable everything before touching the configuration.
        let disable: Vec<_> = JointId::all().map(|j| (joint::CONTROL_WORD.at(j), SdoValue::u16(CONTROL_WORD_DISABLE))).collect();
        link.write_confirmed(&disable)?;

        let control_mode = if features.firmware_filter { CONTROL_MODE_REALTIME_FIRMWARE_FILTER } else { CONTROL_MODE_REALTIME_HOST_FILTER };
        let effort_limit_a = clamp_effort_limit_a(config.effort_limit_a);
        let effort_ma = (effort_limit_a * MILLIAMPS_PER_AMP).round() as u16;
        let feedback = if features.exception_detect { PdoReadId::PositionEffortError } else { PdoReadId::Positions };
        let mut writes: Vec<(ObjectId, SdoValue)> = Vec::new();
        for j in JointId::all() {
            writes.push((joint::CONTROL_MODE.at(j), SdoValue::u16(control_mode)));
            writes.push((joint::EFFORT_LIMIT_MA.at(j), SdoValue::u16(effort_ma)));
            if features.firmware_filter {
                writes.push((joint::POSITION_FILTER_CUTOFF_HZ.at(j), SdoValue::f32(config.filter_cutoff_hz)));
            }
        }
        writes.push((hand::RPDO_ID.id, SdoValue::u16(RPDO_ID_TARGETS)));
        writes.push((
            hand::TPDO_ID.id,
            SdoValue::u16(if feedback == PdoReadId::PositionEffortError { TPDO_ID_POSITION_EFFORT_ERROR } else { TPDO_ID_POSITIONS }),
        ));
        writes.push((hand::PDO_INTERVAL_US.id, SdoValue::u32(if features.rpdo_directly_distribute { PDO_INTERVAL_DIRECT_US } else { PDO_INTERVAL_LEGACY_US })));
        writes.push((hand::PDO_ENABLED.id, SdoValue::u8(1)));
        if features.rpdo_directly_distribute {
            writes.push((hand::RPDO_DIRECTLY_DISTRIBUTE.id, SdoValue::u8(1)));
        }
        if features.tpdo_proactively_report {
            writes.push((hand::TPDO_PROACTIVELY_REPORT.id, SdoValue::u8(1)));
        }
        link.write_confirmed(&writes)?;

        let info = DeviceInfo {
            hand_firmware: hand_fw,
            full_system_firmware: full,
            joint_firmware: joint_fw,
            features,
            handedness,
            product_sn,
            control_mode,
            effort_limit_a,
            feedback,
        };
        let mut hand = Hand {
            link,
            config,
            info,
            factory_limits: [JointLimit { lower_rad: 0.0, upper_rad: 0.0 }; JOINT_COUNT],
            enabled: false,
            latest_feedback: None,
            start: Instant::now(),
        };
        hand.factory_limits = hand.read_factory_limits()?;
        Ok(hand)
    }

    /// Read the factory-calibrated limits (URDF sign, rad).
    pub fn read_factory_limits(&mut self) -> Result<[JointLimit; JOINT_COUNT], HandError> {
        let mut req = Vec::new();
        for j in JointId::all() {
            req.push((upper_limit_object(j), ValueSize::U32));
            req.push((lower_limit_object(j), ValueSize::U32));
        }
        let v = self.link.read(&req)?;
        let mut out = [JointLimit { lower_rad: 0.0, upper_rad: 0.0 }; JOINT_COUNT];
        for j in JointId::all() {
            let i = j.flat();
            let upper_rad = raw_to_rad(v[2 * i].as_i32(), j.is_reversed());
            let lower_rad = raw_to_rad(v[2 * i + 1].as_i32(), j.is_reversed());
            if lower_rad > upper_rad {
                return Err(HandError::InvalidFactoryLimit { joint: j, lower_rad, upper_rad });
            }
            out[i] = JointLimit { lower_rad, upper_rad };
        }
        Ok(out)
    }

    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }
    pub fn config(&self) -> &HandConfig {
        &self.config
    }
    pub fn factory_limits(&self) -> &[JointLimit; JOINT_COUNT] {
        &self.factory_limits
    }
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }
    pub fn link_stats(&self) -> LinkStats {
        self.link.stats()
    }
    pub fn link(&self) -> &Link<T> {
        &self.link
    }
    pub fn link_mut(&mut self) -> &mut Link<T> {
        &mut self.link
    }

    /// Write the control word of every joint (confirmed).
    fn set_enabled(&mut self, on: bool) -> Result<(), HandError> {
        let w = if on { CONTROL_WORD_ENABLE } else { CONTROL_WORD_DISABLE };
        let writes: Vec<_> = JointId::all().map(|j| (joint::CONTROL_WORD.at(j), SdoValue::u16(w))).collect();
        self.link.write_confirmed(&writes)?;
        self.enabled = on;
        Ok(())
    }

    /// Enable all joints. Send a target at the current position first
    /// ([`Hand::send_targets_rad`]) so the joints do not jump.
    /// If enabling cannot be confirmed, the joints are disabled again (best effort).
    pub fn enable(&mut self) -> Result<(), HandError> {
        let r = self.set_enabled(true);
        if r.is_err() {
            let _ = self.set_enabled(false);
            self.enabled = false;
        }
        r
    }

    /// Disable all joints (confirmed by read-back).
    pub fn disable(&mut self) -> Result<(), HandError> {
        let r = self.set_enabled(false);
        if r.is_err() {
            // We could not confirm; assume nothing about the device.
            self.enabled = false;
        }
        r
    }

    /// Send one PDO target frame (URDF sign, rad) and request feedback.
    /// **No limit checks**: this is the raw driver. Use
    /// [`crate::backend::HandBackend::command`].
    pub fn send_targets_rad(&mut self, q_rad: &[f64; JOINT_COUNT]) -> Result<(), HandError> {
        let timestamp_us = self.start.elapsed().as_micros() as u32;
        let frame = encode_host_pdo(&HostPdo::Command { read_id: self.info.feedback, targets_raw: targets_rad_to_raw(q_rad), timestamp_us });
        self.link.send_frame(&frame)?;
        Ok(())
    }

    /// Ask for one feedback frame without sending a target.
    pub fn request_feedback(&mut self) -> Result<(), HandError> {
        let frame = encode_host_pdo(&HostPdo::ReadRequest { read_id: self.info.feedback });
        self.link.send_frame(&frame)?;
        Ok(())
    }

    /// Process incoming frames for up to `timeout` or until a new feedback
    /// frame arrived; returns the newest feedback seen so far.
    pub fn poll_feedback(&mut self, timeout: Duration) -> Result<Option<&Feedback>, HandError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some((at, p)) = self.link.take_latest_pdo() {
                if let Some(f) = Feedback::from_pdo(at, &p) {
                    self.latest_feedback = Some(f);
                    break;
                }
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            let got = self.link.poll(deadline - now)?;
            if let Some(msgs) = &got {
                for m in msgs {
                    self.link.stash(*m);
                }
            }
            if got.is_none() {
                // timed out
                if let Some((at, p)) = self.link.take_latest_pdo() {
                    self.latest_feedback = Feedback::from_pdo(at, &p).or(self.latest_feedback.take());
                }
                break;
            }
        }
        Ok(self.latest_feedback.as_ref())
    }

    /// Newest feedback without waiting.
    pub fn latest_feedback(&self) -> Option<&Feedback> {
        self.latest_feedback.as_ref()
    }

    /// Read positions over SDO (slow path, URDF sign, rad).
    pub fn read_positions_sdo(&mut self) -> Result<[f64; JOINT_COUNT], HandError> {
        let v = self.link.read(&joint_objects(joint::ACTUAL_POSITION))?;
        let mut q = [0.0; JOINT_COUNT];
        for j in JointId::all() {
            q[j.flat()] = raw_to_rad(v[j.flat()].as_i32(), j.is_reversed());
        }
        Ok(q)
    }

    /// Read per-joint error codes over SDO.
    pub fn read_error_codes_sdo(&mut self) -> Result<[u32; JOINT_COUNT], HandError> {
        let v = self.link.read(&joint_objects(joint::ERROR_CODE))?;
        let mut c = [0u32; JOINT_COUNT];
        for (d, s) in c.iter_mut().zip(&v) {
            *d = s.as_u32();
        }
        Ok(c)
    }

    /// Per-joint temperatures, degC.
    pub fn read_joint_temperatures_c(&mut self) -> Result<[f32; JOINT_COUNT], HandError> {
        let v = self.link.read(&joint_objects(joint::TEMPERATURE_C))?;
        let mut t = [0f32; JOINT_COUNT];
        for (d, s) in t.iter_mut().zip(&v) {
            *d = s.as_f32();
        }
        Ok(t)
    }

    /// Input voltage, V. Also the disconnect probe.
    pub fn read_input_voltage_v(&mut self) -> Result<f32, HandError> {
        Ok(self.link.read_one(hand::INPUT_VOLTAGE_V.id, ValueSize::U32)?.as_f32())
    }

    /// Hand board temperature, degC.
    pub fn read_hand_temperature_c(&mut self) -> Result<f32, HandError> {
        Ok(self.link.read_one(hand::TEMPERATURE_C.id, ValueSize::U32)?.as_f32())
    }

    /// Clear the error code of one joint (write ResetError = 1). Do not call in a loop.
    pub fn reset_error(&mut self, j: JointId) -> Result<(), HandError> {
        self.link.write_confirmed(&[(joint::RESET_ERROR.at(j), SdoValue::u16(RESET_ERROR_VALUE))])?;
        Ok(())
    }

    /// Disable the joints, restore the default control mode and stop the PDO stream.
    pub fn shutdown(&mut self) -> Result<(), HandError> {
        self.disable()?;
        let mut writes: Vec<_> = JointId::all().map(|j| (joint::CONTROL_MODE.at(j), SdoValue::u16(CONTROL_MODE_DEFAULT))).collect();
        writes.push((hand::PDO_ENABLED.id, SdoValue::u8(0)));
        self.link.write_confirmed(&writes)?;
        Ok(())
    }
}

impl<T: Transport> Drop for Hand<T> {
    /// Best effort: disable every joint (short timeout; errors are ignored).
    fn drop(&mut self) {
        if self.enabled && self.link.is_connected() {
            let mut cfg = self.link.config();
            cfg.timeout = cfg.timeout.min(DROP_DISABLE_TIMEOUT);
            self.link.set_config(cfg);
            let _ = self.disable();
        }
    }
}
