//! Object dictionary of the Wuji hand: joint addressing, named SDO objects,
//! firmware versions and the feature flags derived from them.
//!
//! Per-joint objects live at `0x2000 + finger*0x800 + joint*0x100 + base`
//! (finger 0 = thumb .. 4 = little, joint 0..3 = URDF joint1..4); hand-level
//! objects have fixed indices. Values are little-endian on the wire, indices
//! big-endian (see [`crate::codec`]).

use std::fmt;

/// Fingers on one hand (thumb, index, middle, ring, little).
pub const FINGER_COUNT: usize = 5;
/// Joints per finger.
pub const JOINTS_PER_FINGER: usize = 4;
/// Actuated joints on one hand.
pub const JOINT_COUNT: usize = FINGER_COUNT * JOINTS_PER_FINGER;

/// Index of finger 0, joint 0, base 0.
pub const JOINT_INDEX_BASE: u16 = 0x2000;
/// Index distance between two fingers.
pub const FINGER_INDEX_STRIDE: u16 = 0x800;
/// Index distance between two joints of a finger.
pub const JOINT_INDEX_STRIDE: u16 = 0x100;

/// Size of an SDO value on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ValueSize {
    U8,
    U16,
    U32,
    U64,
}

impl ValueSize {
    /// Number of bytes.
    pub const fn bytes(self) -> usize {
        match self {
            ValueSize::U8 => 1,
            ValueSize::U16 => 2,
            ValueSize::U32 => 4,
            ValueSize::U64 => 8,
        }
    }
}

/// One joint, addressed like the vendor SDK: `finger(i).joint(j)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct JointId {
    /// 0 = thumb .. 4 = little.
    pub finger: u8,
    /// 0..3 = URDF joint1..joint4.
    pub joint: u8,
}

impl JointId {
    /// Joint from a flat index 0..20 (finger-major). `None` when out of range.
    pub fn from_flat(i: usize) -> Option<JointId> {
        (i < JOINT_COUNT).then_some(JointId { finger: (i / JOINTS_PER_FINGER) as u8, joint: (i % JOINTS_PER_FINGER) as u8 })
    }
    /// Flat index 0..20 (finger-major), the order of every `[_; 20]` array in this crate.
    pub fn flat(self) -> usize {
        self.finger as usize * JOINTS_PER_FINGER + self.joint as usize
    }
    /// All 20 joints in flat order.
    pub fn all() -> impl Iterator<Item = JointId> {
        (0..JOINT_COUNT).filter_map(JointId::from_flat)
    }
    /// Joint 0 (MCP flexion) of fingers 1..4 counts positive the other way on the
    /// device than in the URDF: positions, targets and limits are negated.
    pub fn is_reversed(self) -> bool {
        self.joint == 0 && self.finger != 0
    }
    /// URDF joint name, e.g. `right_finger2_joint1` for finger 1 joint 0.
    pub fn urdf_name(self, side: Handedness) -> String {
        format!("{}_finger{}_joint{}", side.prefix(), self.finger + 1, self.joint + 1)
    }
    /// First index of this joint's object block.
    pub fn index_base(self) -> u16 {
        JOINT_INDEX_BASE + self.finger as u16 * FINGER_INDEX_STRIDE + self.joint as u16 * JOINT_INDEX_STRIDE
    }
}

impl fmt::Display for JointId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "finger({}).joint({})", self.finger, self.joint)
    }
}

/// Which hand the device is (SDO 0x5090.0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handedness {
    Right,
    Left,
}

impl Handedness {
    /// Device encoding: 0 = right, 1 = left.
    pub fn from_raw(v: u8) -> Option<Handedness> {
        match v {
            HANDEDNESS_RIGHT => Some(Handedness::Right),
            HANDEDNESS_LEFT => Some(Handedness::Left),
            _ => None,
        }
    }
    pub fn raw(self) -> u8 {
        match self {
            Handedness::Right => HANDEDNESS_RIGHT,
            Handedness::Left => HANDEDNESS_LEFT,
        }
    }
    /// URDF joint name prefix.
    pub fn prefix(self) -> &'static str {
        match self {
            Handedness::Right => "right",
            Handedness::Left => "left",
        }
    }
}

/// Raw handedness value of a right hand.
pub const HANDEDNESS_RIGHT: u8 = 0;
/// Raw handedness value of a left hand.
pub const HANDEDNESS_LEFT: u8 = 1;

/// A concrete SDO object address.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ObjectId {
    pub index: u16,
    pub sub: u8,
}

impl ObjectId {
    pub const fn new(index: u16, sub: u8) -> Self {
        ObjectId { index, sub }
    }
}

impl fmt::Display for ObjectId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X}.{}", self.index, self.sub)?;
        if let Some((name, joint)) = describe(*self) {
            match joint {
                Some(j) => write!(f, " ({name}, {j})"),
                None => write!(f, " ({name})"),
            }
        } else {
            Ok(())
        }
    }
}

/// A named object that exists once per joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JointObject {
    pub name: &'static str,
    /// Offset inside the joint's index block.
    pub base: u8,
    pub sub: u8,
    pub size: ValueSize,
}

impl JointObject {
    /// Address of this object on `joint`.
    pub fn at(&self, joint: JointId) -> ObjectId {
        ObjectId::new(joint.index_base() + self.base as u16, self.sub)
    }
}

/// A named hand-level object.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HandObject {
    pub name: &'static str,
    pub id: ObjectId,
    pub size: ValueSize,
}

macro_rules! joint_objects {
    ($($(#[$m:meta])* $c:ident = $name:literal, $base:literal, $sub:literal, $size:ident;)*) => {
        /// Per-joint objects (address with [`JointObject::at`]).
        pub mod joint {
            use super::{JointObject, ValueSize};
            $( $(#[$m])* pub const $c: JointObject = JointObject { name: $name, base: $base, sub: $sub, size: ValueSize::$size }; )*
            /// Every per-joint object, for name look-ups.
            pub const ALL: &[JointObject] = &[$($c),*];
        }
    };
}

macro_rules! hand_objects {
    ($($(#[$m:meta])* $c:ident = $name:literal, $index:literal, $sub:literal, $size:ident;)*) => {
        /// Hand-level objects.
        pub mod hand {
            use super::{HandObject, ObjectId, ValueSize};
            $( $(#[$m])* pub const $c: HandObject = HandObject { name: $name, id: ObjectId::new($index, $sub), size: ValueSize::$size }; )*
            /// Every hand-level object, for name look-ups.
            pub const ALL: &[HandObject] = &[$($c),*];
        }
    };
}

joint_objects! {
    /// u32 {major, minor, patch, pre-char}, read-only.
    FIRMWARE_VERSION = "FirmwareVersion", 0x01, 1, U32;
    FIRMWARE_DATE = "FirmwareDate", 0x01, 2, U32;
    /// u16: see [`CONTROL_MODE_DEFAULT`](super::CONTROL_MODE_DEFAULT) and friends.
    CONTROL_MODE = "ControlMode", 0x02, 1, U16;
    SIN_LEVEL = "SinLevel", 0x05, 8, U16;
    /// f32 Hz, firmware low-pass on the target.
    POSITION_FILTER_CUTOFF_HZ = "PositionFilterCutoffFreq", 0x05, 19, U32;
    TORQUE_SLOPE_LIMIT_PER_CYCLE = "TorqueSlopeLimitPerCycle", 0x05, 20, U32;
    /// u16 mA.
    EFFORT_LIMIT_MA = "EffortLimit", 0x07, 2, U16;
    /// f32 V.
    BUS_VOLTAGE_V = "BusVoltage", 0x0B, 8, U32;
    /// f32 degC.
    TEMPERATURE_C = "Temperature", 0x0B, 9, U32;
    /// u16, write [`RESET_ERROR_VALUE`](super::RESET_ERROR_VALUE).
    RESET_ERROR = "ResetError", 0x0D, 4, U16;
    /// u32 error bits, see [`crate::safety::ERROR_BITS`].
    ERROR_CODE = "ErrorCode", 0x3F, 0, U32;
    /// u16 control word: [`CONTROL_WORD_ENABLE`](super::CONTROL_WORD_ENABLE) / [`CONTROL_WORD_DISABLE`](super::CONTROL_WORD_DISABLE).
    CONTROL_WORD = "Enabled", 0x40, 0, U16;
    /// i32 raw position.
    ACTUAL_POSITION = "ActualPosition", 0x64, 0, U32;
    /// i32 raw position.
    TARGET_POSITION = "TargetPosition", 0x7A, 0, U32;
    /// i32 raw, device frame (see [`upper_limit_object`](super::upper_limit_object)).
    LIMIT_SUB27 = "UpperLimit", 0x0E, 27, U32;
    LIMIT_SUB28 = "LowerLimit", 0x0E, 28, U32;
}

hand_objects! {
    /// u8: [`HANDEDNESS_RIGHT`](super::HANDEDNESS_RIGHT) / [`HANDEDNESS_LEFT`](super::HANDEDNESS_LEFT).
    HANDEDNESS = "Handedness", 0x5090, 0, U8;
    FIRMWARE_VERSION = "HandFirmwareVersion", 0x5201, 1, U32;
    FIRMWARE_DATE = "HandFirmwareDate", 0x5201, 2, U32;
    FULL_SYSTEM_VERSION = "FullSystemFirmwareVersion", 0x5201, 3, U32;
    PRODUCT_SN_1 = "ProductSN1", 0x5202, 1, U32;
    PRODUCT_SN_2 = "ProductSN2", 0x5202, 2, U32;
    PRODUCT_SN_3 = "ProductSN3", 0x5202, 3, U32;
    PRODUCT_SN_4 = "ProductSN4", 0x5202, 4, U32;
    PRODUCT_SN_5 = "ProductSN5", 0x5202, 5, U32;
    PRODUCT_SN_6 = "ProductSN6", 0x5202, 6, U32;
    /// u32 us.
    SYSTEM_TIME_US = "SystemTime", 0x520A, 1, U32;
    /// f32 degC.
    TEMPERATURE_C = "HandTemperature", 0x520A, 9, U32;
    /// f32 V; also the disconnect probe.
    INPUT_VOLTAGE_V = "InputVoltage", 0x520A, 10, U32;
    RPDO_DIRECTLY_DISTRIBUTE = "RPdoDirectlyDistribute", 0x52A0, 3, U8;
    TPDO_PROACTIVELY_REPORT = "TPdoProactivelyReport", 0x52A0, 4, U8;
    PDO_ENABLED = "PdoEnabled", 0x52A0, 5, U8;
    RPDO_ID = "RPdoId", 0x52A4, 1, U16;
    TPDO_ID = "TPdoId", 0x52A4, 2, U16;
    /// u32 us.
    PDO_INTERVAL_US = "PdoInterval", 0x52A4, 5, U32;
    RPDO_TRIGGER_OFFSET_US = "RPdoTriggerOffset", 0x52A4, 6, U32;
    TPDO_TRIGGER_OFFSET_US = "TPdoTriggerOffset", 0x52A4, 7, U32;
}

/// The product serial-number words, in order (6 x u32 LE ASCII).
pub const PRODUCT_SN_WORDS: [HandObject; 6] =
    [hand::PRODUCT_SN_1, hand::PRODUCT_SN_2, hand::PRODUCT_SN_3, hand::PRODUCT_SN_4, hand::PRODUCT_SN_5, hand::PRODUCT_SN_6];

/// Vendor default control mode (position, no realtime stream).
pub const CONTROL_MODE_DEFAULT: u16 = 6;
/// Realtime mode with the firmware target low-pass (joint fw >= 6.4.0-J).
pub const CONTROL_MODE_REALTIME_FIRMWARE_FILTER: u16 = 9;
/// Realtime mode that expects a host-side filter (older joint firmware).
pub const CONTROL_MODE_REALTIME_HOST_FILTER: u16 = 5;
/// Control word value that enables a joint.
pub const CONTROL_WORD_ENABLE: u16 = 1;
/// Control word value that disables a joint.
pub const CONTROL_WORD_DISABLE: u16 = 5;
/// Value written to ResetError.
pub const RESET_ERROR_VALUE: u16 = 1;
/// RPDO id the host sends (targets).
pub const RPDO_ID_TARGETS: u16 = 0x01;
/// TPDO id with positions only.
pub const TPDO_ID_POSITIONS: u16 = 0x01;
/// TPDO id with position, effort and error code per joint.
pub const TPDO_ID_POSITION_EFFORT_ERROR: u16 = 0x02;
/// PDO interval when the hand distributes RPDOs directly (fw >= 3.2.0-B), us.
pub const PDO_INTERVAL_DIRECT_US: u32 = 1000;
/// PDO interval otherwise, us.
pub const PDO_INTERVAL_LEGACY_US: u32 = 2000;

/// Object holding the URDF-frame upper limit of `joint` (sub-indices swap on reversed joints).
pub fn upper_limit_object(joint: JointId) -> ObjectId {
    if joint.is_reversed() {
        joint::LIMIT_SUB28.at(joint)
    } else {
        joint::LIMIT_SUB27.at(joint)
    }
}
/// Object holding the URDF-frame lower limit of `joint`.
pub fn lower_limit_object(joint: JointId) -> ObjectId {
    if joint.is_reversed() {
        joint::LIMIT_SUB27.at(joint)
    } else {
        joint::LIMIT_SUB28.at(joint)
    }
}

/// Decompose a per-joint index into (joint, base), if it is one.
pub fn split_joint_index(index: u16) -> Option<(JointId, u8)> {
    let off = index.checked_sub(JOINT_INDEX_BASE)?;
    let finger = off / FINGER_INDEX_STRIDE;
    let joint = (off % FINGER_INDEX_STRIDE) / JOINT_INDEX_STRIDE;
    let base = (off % JOINT_INDEX_STRIDE) as u8;
    (finger < FINGER_COUNT as u16 && joint < JOINTS_PER_FINGER as u16).then_some((JointId { finger: finger as u8, joint: joint as u8 }, base))
}

/// Name (and joint, for per-joint objects) of a known object.
pub fn describe(id: ObjectId) -> Option<(&'static str, Option<JointId>)> {
    if let Some(h) = hand::ALL.iter().find(|h| h.id == id) {
        return Some((h.name, None));
    }
    let (j, base) = split_joint_index(id.index)?;
    joint::ALL.iter().find(|o| o.base == base && o.sub == id.sub).map(|o| (o.name, Some(j)))
}

/// Firmware version `{major, minor, patch, pre}`, packed little-endian in a u32
/// (byte 0 = major). Ordered like the vendor: major, minor, patch, then the
/// pre-release character (`'\0'` sorts first, so 3.2.0 < 3.2.0-B).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct FirmwareVersion {
    pub major: u8,
    pub minor: u8,
    pub patch: u8,
    /// ASCII pre-release tag, 0 when none.
    pub pre: u8,
}

impl FirmwareVersion {
    pub const fn new(major: u8, minor: u8, patch: u8, pre: u8) -> Self {
        FirmwareVersion { major, minor, patch, pre }
    }
    pub fn from_raw(raw: u32) -> Self {
        let [major, minor, patch, pre] = raw.to_le_bytes();
        FirmwareVersion { major, minor, patch, pre }
    }
    pub fn raw(self) -> u32 {
        u32::from_le_bytes([self.major, self.minor, self.patch, self.pre])
    }
}

impl fmt::Display for FirmwareVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}", self.major, self.minor, self.patch)?;
        if self.pre != 0 {
            if self.pre.is_ascii_graphic() {
                write!(f, "-{}", self.pre as char)?;
            } else {
                write!(f, "-0x{:02X}", self.pre)?;
            }
        }
        Ok(())
    }
}

/// Oldest hand firmware the driver accepts.
pub const MIN_HAND_FIRMWARE: FirmwareVersion = FirmwareVersion::new(3, 0, 0, 0);
/// Hand firmware from which the full-system version object exists.
pub const FULL_SYSTEM_VERSION_SINCE: FirmwareVersion = FirmwareVersion::new(3, 1, 0, b'D');
/// Hand firmware from which RPDOs are distributed directly (1 kHz PDO interval).
pub const RPDO_DIRECT_SINCE: FirmwareVersion = FirmwareVersion::new(3, 2, 0, b'B');
/// Joint firmware from which the firmware target filter exists.
pub const FIRMWARE_FILTER_SINCE: FirmwareVersion = FirmwareVersion::new(6, 4, 0, b'J');
/// Full-system version from which TPDO proactive report, exception detection and SN exist.
pub const PROACTIVE_REPORT_SINCE: FirmwareVersion = FirmwareVersion::new(1, 1, 0, 0);
/// Full-system version from which effort feedback exists.
pub const EFFORT_FEEDBACK_SINCE: FirmwareVersion = FirmwareVersion::new(1, 2, 0, 0);

/// Capabilities derived from the firmware versions, like the vendor SDK.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Features {
    /// Joint firmware low-pass (control mode 9): all joints >= 6.4.0-J.
    pub firmware_filter: bool,
    /// Hand >= 3.2.0-B.
    pub rpdo_directly_distribute: bool,
    /// Full-system >= 1.1.0: TPDO proactive report.
    pub tpdo_proactively_report: bool,
    /// Full-system >= 1.1.0: per-joint error codes in TPDO 0x02.
    pub exception_detect: bool,
    /// Full-system >= 1.1.0: product serial number readable.
    pub product_sn: bool,
    /// Full-system >= 1.2.0.
    pub effort_feedback: bool,
}

impl Features {
    /// Feature flags for the given versions. `full_system` is `None` when the hand
    /// firmware predates the full-system version object.
    pub fn derive(hand: FirmwareVersion, joints: &[FirmwareVersion], full_system: Option<FirmwareVersion>) -> Self {
        let consistent = joints.windows(2).all(|w| w[0] == w[1]);
        let fs = full_system.unwrap_or_default();
        Features {
            firmware_filter: consistent && joints.first().is_some_and(|v| *v >= FIRMWARE_FILTER_SINCE),
            rpdo_directly_distribute: hand >= RPDO_DIRECT_SINCE,
            tpdo_proactively_report: fs >= PROACTIVE_REPORT_SINCE,
            exception_detect: fs >= PROACTIVE_REPORT_SINCE,
            product_sn: fs >= PROACTIVE_REPORT_SINCE,
            effort_feedback: fs >= EFFORT_FEEDBACK_SINCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_index_formula() {
        let j = JointId { finger: 2, joint: 3 };
        assert_eq!(joint::ACTUAL_POSITION.at(j), ObjectId::new(0x2000 + 2 * 0x800 + 3 * 0x100 + 0x64, 0));
        assert_eq!(split_joint_index(0x3364), Some((j, 0x64)));
        assert_eq!(split_joint_index(0x1FFF), None);
        assert_eq!(split_joint_index(0x2000 + 5 * 0x800), None);
    }

    #[test]
    fn reversed_joints_are_mcp_of_fingers_1_to_4() {
        let rev: Vec<usize> = JointId::all().filter(|j| j.is_reversed()).map(|j| j.flat()).collect();
        assert_eq!(rev, vec![4, 8, 12, 16]);
        let j = JointId { finger: 1, joint: 0 };
        assert_eq!(upper_limit_object(j).sub, 28);
        assert_eq!(lower_limit_object(JointId { finger: 0, joint: 0 }).sub, 28);
    }

    #[test]
    fn names_and_display() {
        let id = joint::TARGET_POSITION.at(JointId { finger: 1, joint: 0 });
        assert_eq!(id.to_string(), "0x287A.0 (TargetPosition, finger(1).joint(0))");
        assert_eq!(hand::INPUT_VOLTAGE_V.id.to_string(), "0x520A.10 (InputVoltage)");
        assert_eq!(JointId { finger: 4, joint: 3 }.urdf_name(Handedness::Right), "right_finger5_joint4");
    }

    #[test]
    fn firmware_order_and_features() {
        let v = FirmwareVersion::from_raw(u32::from_le_bytes([3, 2, 0, b'B']));
        assert_eq!(v.to_string(), "3.2.0-B");
        assert!(FirmwareVersion::new(3, 2, 0, 0) < RPDO_DIRECT_SINCE);
        let j = [FirmwareVersion::new(6, 4, 0, b'J'); JOINT_COUNT];
        let f = Features::derive(v, &j, Some(FirmwareVersion::new(1, 2, 0, 0)));
        assert!(f.firmware_filter && f.rpdo_directly_distribute && f.effort_feedback && f.tpdo_proactively_report);
        let mut j2 = j;
        j2[7] = FirmwareVersion::new(6, 3, 0, 0);
        let f2 = Features::derive(FirmwareVersion::new(3, 0, 0, 0), &j2, None);
        assert_eq!(f2, Features::default());
    }
}
