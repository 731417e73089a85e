//! Safety logic that sits between a runtime and the hand: joint limits
//! (device factory limits intersected with the body's URDF/YAML limits),
//! per-step velocity limiting, rejection of non-finite / wrong-length input,
//! and the decoding of device error bits. Pure logic, no I/O; the
//! [`crate::backend::HandBackend`] applies it.

use thiserror::Error;

use crate::codec::{rad_to_raw, raw_to_rad, RAW_COUNTS_PER_RAD};
use crate::od::{Handedness, JointId, JOINT_COUNT};

/// One device position LSB, rad (about 2.9e-9 rad).
pub const DEVICE_LSB_RAD: f64 = 1.0 / RAW_COUNTS_PER_RAD;
/// Differences below this are grid rounding, not rate limiting, rad.
pub const GRID_TOLERANCE_RAD: f64 = 4.0 * DEVICE_LSB_RAD;

/// Largest effort (current) limit the hand accepts, A.
pub const MAX_EFFORT_LIMIT_A: f64 = 3.5;
/// Vendor default effort limit, A.
pub const DEFAULT_EFFORT_LIMIT_A: f64 = 1.5;
/// Milliamps per amp (EffortLimit is stored in mA).
pub const MILLIAMPS_PER_AMP: f64 = 1000.0;

/// Clamp an effort limit into `[0, MAX_EFFORT_LIMIT_A]` A; NaN becomes the default.
pub fn clamp_effort_limit_a(a: f64) -> f64 {
    if a.is_nan() {
        DEFAULT_EFFORT_LIMIT_A
    } else {
        a.clamp(0.0, MAX_EFFORT_LIMIT_A)
    }
}

/// One joint's position range, rad.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    pub lower_rad: f64,
    pub upper_rad: f64,
}

impl JointLimit {
    pub fn clamp(&self, q_rad: f64) -> f64 {
        q_rad.clamp(self.lower_rad, self.upper_rad)
    }
    pub fn contains(&self, q_rad: f64) -> bool {
        q_rad >= self.lower_rad && q_rad <= self.upper_rad
    }
}

/// Joint limits of a body as given by its URDF/YAML: names and `[lower, upper]` rad.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct BodyLimits {
    pub joints: Vec<(String, [f64; 2])>,
}

impl BodyLimits {
    pub fn new(joints: impl IntoIterator<Item = (String, [f64; 2])>) -> Self {
        BodyLimits { joints: joints.into_iter().collect() }
    }
}

/// Limits of the right Wuji hand from the vendor URDF (wuji-hand-description
/// v2026.04.27, `embodiments/models/wuji/wuji.urdf`), rad, flat joint order.
pub const WUJI_RIGHT_URDF_LIMITS_RAD: [(&str, f64, f64); JOINT_COUNT] = [
    ("right_finger1_joint1", 0.0475, 1.6033),
    ("right_finger1_joint2", -0.1387, 0.9324),
    ("right_finger1_joint3", -0.4642, 1.5623),
    ("right_finger1_joint4", -0.4699, 1.5568),
    ("right_finger2_joint1", -0.1585, 1.5604),
    ("right_finger2_joint2", -0.37, 0.37),
    ("right_finger2_joint3", -0.4777, 1.5485),
    ("right_finger2_joint4", -0.4683, 1.5753),
    ("right_finger3_joint1", -0.1644, 1.5516),
    ("right_finger3_joint2", -0.37, 0.37),
    ("right_finger3_joint3", -0.4739, 1.5512),
    ("right_finger3_joint4", -0.4684, 1.5745),
    ("right_finger4_joint1", -0.1554, 1.5585),
    ("right_finger4_joint2", -0.37, 0.37),
    ("right_finger4_joint3", -0.4765, 1.5487),
    ("right_finger4_joint4", -0.4777, 1.5634),
    ("right_finger5_joint1", -0.1626, 1.5585),
    ("right_finger5_joint2", -0.37, 0.37),
    ("right_finger5_joint3", -0.4768, 1.549),
    ("right_finger5_joint4", -0.4683, 1.5735),
];

/// [`WUJI_RIGHT_URDF_LIMITS_RAD`] as [`BodyLimits`].
pub fn wuji_right_urdf_limits() -> BodyLimits {
    BodyLimits::new(WUJI_RIGHT_URDF_LIMITS_RAD.iter().map(|(n, l, u)| (n.to_string(), [*l, *u])))
}

/// Errors of building the safety limits.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LimitsError {
    #[error("body limits lack joint {0}")]
    MissingJoint(String),
    #[error("body limits name joint {0} twice")]
    DuplicateJoint(String),
    #[error("body limits name unknown joint {0} (expected {1}_finger{{1..5}}_joint{{1..4}})")]
    UnknownJoint(String, &'static str),
    #[error("joint {joint}: limit [{lower_rad}, {upper_rad}] rad is not a finite, ordered range")]
    InvalidRange { joint: String, lower_rad: f64, upper_rad: f64 },
    #[error(
        "joint {joint}: device range [{dev_lower_rad:.4}, {dev_upper_rad:.4}] and body range [{body_lower_rad:.4}, {body_upper_rad:.4}] rad do not overlap"
    )]
    EmptyIntersection { joint: String, dev_lower_rad: f64, dev_upper_rad: f64, body_lower_rad: f64, body_upper_rad: f64 },
}

/// Intersect the device factory limits with the body limits. Every one of the
/// 20 joints must appear in `body` exactly once under its URDF name for `side`.
pub fn intersect_limits(factory: &[JointLimit; JOINT_COUNT], body: &BodyLimits, side: Handedness) -> Result<[JointLimit; JOINT_COUNT], LimitsError> {
    let names: Vec<String> = JointId::all().map(|j| j.urdf_name(side)).collect();
    let mut body_by_joint: [Option<[f64; 2]>; JOINT_COUNT] = [None; JOINT_COUNT];
    for (name, range) in &body.joints {
        let Some(i) = names.iter().position(|n| n == name) else {
            return Err(LimitsError::UnknownJoint(name.clone(), side.prefix()));
        };
        if body_by_joint[i].is_some() {
            return Err(LimitsError::DuplicateJoint(name.clone()));
        }
        let [lo, hi] = *range;
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(LimitsError::InvalidRange { joint: name.clone(), lower_rad: lo, upper_rad: hi });
        }
        body_by_joint[i] = Some(*range);
    }
    let mut out = [JointLimit { lower_rad: 0.0, upper_rad: 0.0 }; JOINT_COUNT];
    for i in 0..JOINT_COUNT {
        let Some([blo, bhi]) = body_by_joint[i] else { return Err(LimitsError::MissingJoint(names[i].clone())) };
        let f = factory[i];
        if !(f.lower_rad.is_finite() && f.upper_rad.is_finite() && f.lower_rad <= f.upper_rad) {
            return Err(LimitsError::InvalidRange { joint: names[i].clone(), lower_rad: f.lower_rad, upper_rad: f.upper_rad });
        }
        let lo = blo.max(f.lower_rad);
        let hi = bhi.min(f.upper_rad);
        if lo > hi {
            return Err(LimitsError::EmptyIntersection {
                joint: names[i].clone(),
                dev_lower_rad: f.lower_rad,
                dev_upper_rad: f.upper_rad,
                body_lower_rad: blo,
                body_upper_rad: bhi,
            });
        }
        out[i] = JointLimit { lower_rad: lo, upper_rad: hi };
    }
    Ok(out)
}

/// Why a command was not applied and the last safe target held instead.
#[derive(Clone, Debug, PartialEq)]
pub enum HoldReason {
    /// The command had the wrong number of joints.
    WrongLength { expected: usize, got: usize },
    /// A joint target was NaN or infinite.
    NonFinite { joint: usize },
    /// The loop missed its deadline: the command came `late_by_us` after the
    /// watchdog period; the stale command was dropped and the position held.
    MissedDeadline { late_by_us: u64 },
    /// The runtime asked to hold.
    Requested,
}

/// Why the hand was stopped (disabled) and will refuse further commands.
#[derive(Clone, Debug, PartialEq)]
pub enum StopReason {
    /// A joint reported a critical error bit.
    CriticalError { joint: usize, code: u32, names: Vec<&'static str> },
    /// The device stopped answering (probe failed) or the transport reported a disconnect.
    Disconnected { detail: String },
    /// `stop()` was called.
    Stopped,
    /// No command (or hold) arrived for `silent_ms`: the watchdog thread disabled the joints.
    Watchdog { silent_ms: u64 },
}

/// What `HandBackend::command` did with one command.
#[derive(Clone, Debug, PartialEq)]
pub enum SafetyOutcome {
    /// A target was sent. `clamped_joints` / `rate_limited_joints` are bit masks
    /// over the flat joint index (bit i = joint i) of joints whose target was
    /// moved into the limits / shortened by the velocity limit.
    /// `warning_joints`: joints with non-critical error bits set.
    /// `frozen_joints`: joints last measured outside their limits, whose targets
    /// were not moved (their last safe target was sent again).
    /// `recovering_joints`: joints that started outside their limits and are
    /// being brought back at the velocity limit ([`SafetyFilter`]).
    /// `unacknowledged`: earlier commands the device has not acknowledged yet:
    /// those sent since its newest feedback frame (every command asks for one,
    /// and the protocol has no other acknowledgement). 0 on a live link; it grows
    /// while the device is silent, until the backend stops on the silence.
    Applied { clamped_joints: u32, rate_limited_joints: u32, warning_joints: u32, frozen_joints: u32, recovering_joints: u32, unacknowledged: u32 },
    /// The last safe target was re-sent; the command was not applied.
    Held(HoldReason),
    /// The hand is disabled; nothing was sent.
    Stopped(StopReason),
}

/// Snap `q_rad` (already inside `lim`) onto the device's position grid
/// (1 LSB = 2 pi / INT32_MAX rad) without leaving `lim`, so that the value the
/// device decodes is exactly the one checked here. The sign flip of reversed
/// joints negates the raw value exactly, so one grid serves all joints.
pub fn snap_to_device_grid(q_rad: f64, lim: JointLimit) -> f64 {
    let mut raw = rad_to_raw(q_rad, false);
    if raw_to_rad(raw, false) > lim.upper_rad {
        raw = raw.saturating_sub(1);
    }
    if raw_to_rad(raw, false) < lim.lower_rad {
        raw = raw.saturating_add(1);
    }
    raw_to_rad(raw, false)
}

/// `q_rad` rounded onto the device's position grid (no limits: a recovering joint's target).
fn on_device_grid(q_rad: f64) -> f64 {
    raw_to_rad(rad_to_raw(q_rad, false), false)
}

/// Limits plus velocity limiting plus the last safe target.
///
/// A joint that starts outside its limits (the hand was moved by hand, or the
/// limits are narrower than where it rests) is *recovering*: its first target is
/// where it is, and each later target steps at most the velocity limit toward
/// the range, never away from it, until it is inside; from then on it is
/// limited like every other joint. Jumping to the nearest limit at once would
/// command a step of the full distance at the servo's gain.
#[derive(Clone, Debug)]
pub struct SafetyFilter {
    limits: [JointLimit; JOINT_COUNT],
    max_velocity_rad_s: f64,
    nominal_dt_s: f64,
    last_safe_rad: [f64; JOINT_COUNT],
    /// Bit i: joint i started outside its limits and has not reached them yet.
    recovering: u32,
}

/// Result of filtering one command.
#[derive(Clone, Debug, PartialEq)]
pub enum Filtered {
    Target { q_rad: [f64; JOINT_COUNT], clamped_joints: u32, rate_limited_joints: u32 },
    Hold(HoldReason),
}

impl SafetyFilter {
    /// `start_rad` (the measured position) becomes the first safe target. A
    /// joint whose start lies outside its limits keeps it and is brought back at
    /// the velocity limit ([`Self::recovering_joints`]); a non-finite start is
    /// replaced by the lower limit. `max_velocity_rad_s` (> 0) times the step's
    /// dt (at most `nominal_dt_s`) bounds each step.
    pub fn new(limits: [JointLimit; JOINT_COUNT], max_velocity_rad_s: f64, nominal_dt_s: f64, start_rad: &[f64; JOINT_COUNT]) -> Self {
        let mut last = [0.0; JOINT_COUNT];
        let mut recovering = 0u32;
        for i in 0..JOINT_COUNT {
            let s = if start_rad[i].is_finite() { start_rad[i] } else { limits[i].lower_rad };
            if limits[i].contains(s) {
                last[i] = snap_to_device_grid(s, limits[i]);
            } else {
                last[i] = on_device_grid(s);
                recovering |= 1 << i;
            }
        }
        SafetyFilter { limits, max_velocity_rad_s: max_velocity_rad_s.max(0.0), nominal_dt_s: nominal_dt_s.max(0.0), last_safe_rad: last, recovering }
    }

    /// Bit mask of the joints that started outside their limits and are still
    /// being brought back (their targets lie between where they started and the
    /// range, each step toward it).
    pub fn recovering_joints(&self) -> u32 {
        self.recovering
    }

    pub fn limits(&self) -> &[JointLimit; JOINT_COUNT] {
        &self.limits
    }
    pub fn last_safe_rad(&self) -> &[f64; JOINT_COUNT] {
        &self.last_safe_rad
    }
    /// Largest per-step change of any joint, rad.
    pub fn max_step_rad(&self) -> f64 {
        self.max_velocity_rad_s * self.nominal_dt_s
    }

    /// Filter a command issued `dt_s` after the previous one. The step is
    /// limited to `max_velocity_rad_s * min(dt_s, nominal_dt_s)`.
    pub fn filter(&mut self, q_rad: &[f64], dt_s: f64) -> Filtered {
        self.filter_frozen(q_rad, dt_s, 0)
    }

    /// [`Self::filter`], the joints of the bit mask `frozen` kept at their last
    /// safe target whatever the command asks (joints measured outside their limits).
    pub fn filter_frozen(&mut self, q_rad: &[f64], dt_s: f64, frozen: u32) -> Filtered {
        self.filter_tracking(q_rad, dt_s, frozen, None)
    }

    /// [`Self::filter_frozen`], the velocity limit also applied from the measured
    /// position: with `measured = Some((q_measured_rad, max_gap_rad))` a target
    /// lies within `max_gap_rad` of the joint's measured position. When the
    /// last safe target is farther than that (the joint was blocked or pushed),
    /// the target moves toward the measured position by at most one step: the
    /// step from the last target stays bounded, and the gap (and with it the
    /// force) only shrinks. A grip keeps a gap up to `max_gap_rad`.
    pub fn filter_tracking(&mut self, q_rad: &[f64], dt_s: f64, frozen: u32, measured: Option<(&[f64; JOINT_COUNT], f64)>) -> Filtered {
        if q_rad.len() != JOINT_COUNT {
            return Filtered::Hold(HoldReason::WrongLength { expected: JOINT_COUNT, got: q_rad.len() });
        }
        if let Some(joint) = q_rad.iter().position(|v| !v.is_finite()) {
            return Filtered::Hold(HoldReason::NonFinite { joint });
        }
        // A recovering joint is outside its limits on purpose: it is brought back, not frozen.
        let frozen = frozen & !self.recovering;
        let dt = if dt_s.is_finite() { dt_s.clamp(0.0, self.nominal_dt_s) } else { self.nominal_dt_s };
        let max_step = self.max_velocity_rad_s * dt;
        let mut out = [0.0; JOINT_COUNT];
        let (mut clamped, mut limited) = (0u32, 0u32);
        for i in 0..JOINT_COUNT {
            let lim = self.limits[i];
            let c = lim.clamp(q_rad[i]);
            if c != q_rad[i] {
                clamped |= 1 << i;
            }
            let prev = self.last_safe_rad[i];
            if frozen & (1 << i) != 0 {
                out[i] = prev;
                continue;
            }
            let mut step = (c - prev).clamp(-max_step, max_step);
            if let Some((m, gap)) = measured.filter(|(m, _)| m[i].is_finite()) {
                // Keep prev + step within [m - gap, m + gap], never stepping more than max_step.
                let (lo, hi) = (m[i] - gap - prev, m[i] + gap - prev);
                step = if lo > hi {
                    step
                } else if lo > max_step {
                    max_step
                } else if hi < -max_step {
                    -max_step
                } else {
                    step.clamp(lo.max(-max_step), hi.min(max_step))
                };
            }
            if (step - (c - prev)).abs() > GRID_TOLERANCE_RAD {
                limited |= 1 << i;
            }
            if self.recovering & (1 << i) != 0 {
                // prev lies outside the range and c inside it: step toward the range
                // only (the tracking bound may shorten the step, never reverse it).
                let toward = if prev < lim.lower_rad { step.max(0.0) } else { step.min(0.0) };
                let next = prev + toward;
                if lim.contains(next) {
                    self.recovering &= !(1 << i);
                    out[i] = snap_to_device_grid(next, lim);
                } else {
                    out[i] = on_device_grid(next);
                }
                continue;
            }
            // prev is inside the limits and the step moves toward c (inside too),
            // but clamp again so rounding can never leave the range.
            out[i] = snap_to_device_grid(lim.clamp(prev + step), lim);
        }
        self.last_safe_rad = out;
        Filtered::Target { q_rad: out, clamped_joints: clamped, rate_limited_joints: limited }
    }
}

/// How the backend reacts to an error bit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// Disable the hand.
    Critical,
    /// Report and continue.
    Warning,
}

/// One documented error bit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErrorBit {
    pub bit: u8,
    pub name: &'static str,
    pub severity: Severity,
}

const fn eb(bit: u8, name: &'static str, severity: Severity) -> ErrorBit {
    ErrorBit { bit, name, severity }
}

/// The per-joint error bits (ErrorCode 0x3F.0 and TPDO 0x02), from the vendor's error table.
pub const ERROR_BITS: &[ErrorBit] = &[
    eb(0, "ADC failure", Severity::Critical),
    eb(1, "driver communication fault", Severity::Warning),
    eb(2, "driver fault", Severity::Warning),
    eb(3, "encoder1 communication fault", Severity::Critical),
    eb(4, "encoder1 noise", Severity::Warning),
    eb(5, "bus overvoltage", Severity::Warning),
    eb(6, "bus undervoltage", Severity::Warning),
    eb(7, "transmission slip", Severity::Critical),
    eb(8, "phase overcurrent", Severity::Warning),
    eb(13, "overtemperature", Severity::Warning),
    eb(14, "board info invalid", Severity::Critical),
    eb(16, "encoder2 communication fault", Severity::Warning),
    eb(17, "encoder2 noise", Severity::Warning),
    eb(18, "flash erase failed", Severity::Warning),
    eb(19, "flash verify failed", Severity::Warning),
    eb(20, "flash write failed", Severity::Warning),
    eb(21, "user config verify failed", Severity::Warning),
    eb(22, "flash write count limit", Severity::Warning),
];

/// Name of an undocumented bit.
pub const UNKNOWN_ERROR_BIT: &str = "undocumented error bit";

/// Decode an error code into its bits (undocumented bits are warnings).
pub fn decode_error_code(code: u32) -> Vec<ErrorBit> {
    (0..32u8)
        .filter(|b| code & (1 << b) != 0)
        .map(|b| ERROR_BITS.iter().copied().find(|e| e.bit == b).unwrap_or(eb(b, UNKNOWN_ERROR_BIT, Severity::Warning)))
        .collect()
}

/// Bit mask of the critical error bits.
pub fn critical_mask() -> u32 {
    ERROR_BITS.iter().filter(|e| e.severity == Severity::Critical).fold(0, |m, e| m | 1 << e.bit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wide() -> [JointLimit; JOINT_COUNT] {
        [JointLimit { lower_rad: -2.0, upper_rad: 2.0 }; JOINT_COUNT]
    }

    #[test]
    fn critical_bits_are_the_documented_four() {
        assert_eq!(critical_mask(), 1 | 1 << 3 | 1 << 7 | 1 << 14);
        let d = decode_error_code(1 << 13 | 1 << 30);
        assert_eq!(d[0].name, "overtemperature");
        assert_eq!(d[1].name, UNKNOWN_ERROR_BIT);
        assert!(d.iter().all(|e| e.severity == Severity::Warning));
    }

    #[test]
    fn intersection_and_errors() {
        let lim = intersect_limits(&wide(), &wuji_right_urdf_limits(), Handedness::Right).unwrap();
        assert_eq!(lim[0], JointLimit { lower_rad: 0.0475, upper_rad: 1.6033 });
        let mut narrow = wide();
        narrow[1] = JointLimit { lower_rad: 0.0, upper_rad: 0.5 };
        let lim = intersect_limits(&narrow, &wuji_right_urdf_limits(), Handedness::Right).unwrap();
        assert_eq!(lim[1], JointLimit { lower_rad: 0.0, upper_rad: 0.5 });
        let mut body = wuji_right_urdf_limits();
        body.joints.pop();
        assert_eq!(intersect_limits(&wide(), &body, Handedness::Right), Err(LimitsError::MissingJoint("right_finger5_joint4".into())));
        assert!(matches!(intersect_limits(&wide(), &wuji_right_urdf_limits(), Handedness::Left), Err(LimitsError::UnknownJoint(..))));
        let mut far = wide();
        far[2] = JointLimit { lower_rad: 1.9, upper_rad: 2.0 };
        assert!(matches!(intersect_limits(&far, &wuji_right_urdf_limits(), Handedness::Right), Err(LimitsError::EmptyIntersection { .. })));
    }

    #[test]
    fn filter_clamps_rate_limits_and_holds() {
        let mut f = SafetyFilter::new(wide(), 1.0, 0.01, &[0.0; JOINT_COUNT]);
        let Filtered::Target { q_rad, clamped_joints, rate_limited_joints } = f.filter(&[5.0; JOINT_COUNT], 0.01) else { panic!() };
        assert!((q_rad[0] - 0.01).abs() < 1e-8);
        assert_eq!(clamped_joints, (1 << JOINT_COUNT) - 1);
        assert_eq!(rate_limited_joints, (1 << JOINT_COUNT) - 1);
        // dt larger than nominal does not allow a larger step.
        let Filtered::Target { q_rad, .. } = f.filter(&[5.0; JOINT_COUNT], 1.0) else { panic!() };
        assert!((q_rad[0] - 0.02).abs() < 1e-8);
        assert_eq!(f.filter(&[0.0; 3], 0.01), Filtered::Hold(HoldReason::WrongLength { expected: 20, got: 3 }));
        let mut bad = [0.0; JOINT_COUNT];
        bad[7] = f64::NAN;
        assert_eq!(f.filter(&bad, 0.01), Filtered::Hold(HoldReason::NonFinite { joint: 7 }));
        assert!((f.last_safe_rad()[0] - 0.02).abs() < 1e-8);
        assert_eq!(clamp_effort_limit_a(9.0), MAX_EFFORT_LIMIT_A);
        assert_eq!(clamp_effort_limit_a(f64::NAN), DEFAULT_EFFORT_LIMIT_A);
    }

    #[test]
    fn a_joint_starting_outside_its_limits_is_brought_back_at_the_rate_limit() {
        let lim = [JointLimit { lower_rad: 0.0, upper_rad: 1.0 }; JOINT_COUNT];
        let mut start = [0.5; JOINT_COUNT];
        start[2] = -0.105; // below: 10.5 steps of 0.01 rad away
        start[5] = 1.035; // above: 3.5 steps away
        let mut f = SafetyFilter::new(lim, 1.0, 0.01, &start);
        assert_eq!(f.recovering_joints(), (1 << 2) | (1 << 5));
        assert!((f.last_safe_rad()[2] + 0.105).abs() < 1e-8, "the first target is where the joint is, not the limit");
        let mut q2 = vec![f.last_safe_rad()[2]];
        for k in 0..12 {
            // Commands that ask for the far end of the range, and one further out (clamped into it).
            let mut cmd = [0.5; JOINT_COUNT];
            cmd[2] = if k == 3 { -5.0 } else { 1.0 };
            cmd[5] = 0.0;
            // The frozen mask (joints measured outside) does not hold a recovering joint.
            let Filtered::Target { q_rad, .. } = f.filter_frozen(&cmd, 0.01, 1 << 2) else { panic!() };
            q2.push(q_rad[2]);
            assert_eq!(lim[5].contains(q_rad[5]), k >= 3, "joint 5 is back at the 4th step: {} at step {k}", q_rad[5]);
        }
        for w in q2.windows(2) {
            let d = w[1] - w[0];
            assert!((-1e-8..=0.01 + GRID_TOLERANCE_RAD).contains(&d), "joint 2 steps toward the range, at most 0.01 rad: {d}");
        }
        let back = q2.iter().position(|&q| lim[2].contains(q)).expect("joint 2 reaches its range");
        assert_eq!(back, 11, "10.5 steps away: back inside at the 11th ({q2:?})");
        assert_eq!(f.recovering_joints(), 0);
        // Back inside, it is an ordinary joint: clamped to the range from now on.
        let Filtered::Target { q_rad, .. } = f.filter(&[-5.0; JOINT_COUNT], 0.01) else { panic!() };
        assert!(lim[2].contains(q_rad[2]));
    }
}
