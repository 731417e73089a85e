//! The runtime-facing API: [`HandBackend`] (safety layer around [`Hand`]) and
//! [`control_loop_timing`] for `kite hand bench`.
//!
//! Every command goes through the safety layer:
//! * targets are clamped to the device factory limits intersected with the
//!   body limits, and each step is limited to `max_velocity_rad_s * dt`;
//! * NaN/inf or wrong-length commands are rejected and the last safe target is held;
//! * a watchdog: a command arriving later than `watchdog_timeout` after the
//!   previous one is dropped and the position held; and a watchdog **thread**,
//!   independent of the control loop, acts when no command arrives at all:
//!   after `watchdog_timeout` of silence it re-sends the hold, after a further
//!   `watchdog_disable_after` it disables every joint and stops the backend
//!   ([`StopReason::Watchdog`]), so a runtime that hangs or dies never leaves
//!   the hand enabled;
//! * error bits from the feedback (or SDO 0x3F on old firmware) are decoded:
//!   critical bits disable the hand, others are reported as warnings;
//! * a periodic non-blocking SDO probe (input voltage) detects a silent
//!   disconnect; a disconnect disables (best effort) and stops the backend.

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant};

use thiserror::Error;

use crate::codec::SdoMessage;
use crate::hand::{DeviceInfo, Feedback, Hand, HandConfig, HandError};
use crate::od::{hand as hand_od, joint as joint_od, JointId, JOINT_COUNT};
use crate::safety::{
    critical_mask, decode_error_code, intersect_limits, BodyLimits, ErrorBit, Filtered, HoldReason, JointLimit, LimitsError, SafetyFilter, SafetyOutcome,
    StopReason,
};
use crate::sdo::LinkStats;
use crate::transport::Transport;

/// Default nominal control rate, Hz.
pub const DEFAULT_RATE_HZ: f64 = 100.0;
/// Slowest control rate the backend accepts, Hz: below it the velocity limit's
/// dt (one period) lets a joint travel more than its whole range in one command.
pub const MIN_RATE_HZ: f64 = 1.0;
/// Fastest control rate the backend accepts, Hz: the device's own control cycle
/// (1 kHz, `../shared/reference/wuji-hand.md`); faster commands cannot be applied.
pub const MAX_RATE_HZ: f64 = 1000.0;
/// Longest `control_loop_timing` run.
pub const MAX_BENCH_DURATION: Duration = Duration::from_secs(3600);
/// Default per-joint velocity limit, rad/s (the URDF allows 8.1-13.6 rad/s; be conservative).
pub const DEFAULT_MAX_VELOCITY_RAD_S: f64 = 2.0;
/// The watchdog fires after this many nominal periods without a command...
pub const WATCHDOG_PERIODS: f64 = 5.0;
/// ...but never sooner than this.
pub const MIN_WATCHDOG_TIMEOUT: Duration = Duration::from_millis(10);
/// After the watchdog's hold, this much more silence disables the joints
/// (the target: disabled within 100 ms of the deadline).
pub const DEFAULT_WATCHDOG_DISABLE_AFTER: Duration = Duration::from_millis(50);
/// The watchdog thread looks at the time since the last command this often (at most).
pub const WATCHDOG_TICK: Duration = Duration::from_millis(2);
/// With the device's proactive feedback stream (a frame every 1-2 ms), no
/// feedback frame for this long means a silent link: the backend stops, so that
/// at most this much time of commands is reported `Applied` without the device
/// having been heard from.
pub const DEFAULT_SILENT_LINK_TIMEOUT: Duration = Duration::from_millis(50);
/// Default period of the disconnect probe (SDO read of the input voltage).
pub const DEFAULT_PROBE_INTERVAL: Duration = Duration::from_millis(200);
/// How long `read_state` waits for a feedback frame.
pub const DEFAULT_FEEDBACK_TIMEOUT: Duration = Duration::from_millis(50);
/// Largest gap between a joint's target and its measured position, rad (about
/// 20 degrees): the velocity limit also applies from the measured position, so a
/// blocked or pushed joint is never commanded far from where it is. A grip's
/// press (5 mm past the surface, docs/results/ladder.md) is 0.1-0.2 rad on the
/// Wuji's 30-50 mm finger links, well inside it.
pub const DEFAULT_MAX_TRACKING_GAP_RAD: f64 = 0.35;
/// A measurement older than this many control periods is not used for the tracking bound.
pub const TRACKING_FRESH_PERIODS: f64 = 2.0;
/// A measured joint counts as outside its limits beyond this margin, rad: a servo
/// holding a target at its limit may overshoot it slightly.
pub const MEASURED_LIMIT_TOLERANCE_RAD: f64 = 0.02;
/// `home` counts as reached when every measured joint is this close to home, rad.
pub const HOME_TOLERANCE_RAD: f64 = 0.05;
/// SDO timeout used for the best-effort disable of the fail-safe path.
pub const FAIL_SAFE_DISABLE_TIMEOUT: Duration = Duration::from_millis(100);

/// Settings of the backend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BackendConfig {
    pub hand: HandConfig,
    /// Nominal control rate, Hz; sets the dt of the velocity limit.
    pub rate_hz: f64,
    pub max_velocity_rad_s: f64,
    /// `None`: `max(WATCHDOG_PERIODS / rate_hz, MIN_WATCHDOG_TIMEOUT)`.
    pub watchdog_timeout: Option<Duration>,
    /// Silence after the watchdog's hold before it disables the joints.
    pub watchdog_disable_after: Duration,
    pub probe_interval: Duration,
    pub feedback_timeout: Duration,
    /// See [`DEFAULT_SILENT_LINK_TIMEOUT`] (used when the firmware streams feedback).
    pub silent_link_timeout: Duration,
    /// See [`DEFAULT_MAX_TRACKING_GAP_RAD`] (applied while the newest feedback is younger than [`TRACKING_FRESH_PERIODS`] periods).
    pub max_tracking_gap_rad: f64,
}

impl Default for BackendConfig {
    fn default() -> Self {
        BackendConfig {
            hand: HandConfig::default(),
            rate_hz: DEFAULT_RATE_HZ,
            max_velocity_rad_s: DEFAULT_MAX_VELOCITY_RAD_S,
            watchdog_timeout: None,
            watchdog_disable_after: DEFAULT_WATCHDOG_DISABLE_AFTER,
            probe_interval: DEFAULT_PROBE_INTERVAL,
            feedback_timeout: DEFAULT_FEEDBACK_TIMEOUT,
            silent_link_timeout: DEFAULT_SILENT_LINK_TIMEOUT,
            max_tracking_gap_rad: DEFAULT_MAX_TRACKING_GAP_RAD,
        }
    }
}

impl BackendConfig {
    /// Nominal period, s.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
    /// Effective watchdog timeout.
    pub fn watchdog(&self) -> Duration {
        self.watchdog_timeout.unwrap_or_else(|| Duration::from_secs_f64(WATCHDOG_PERIODS / self.rate_hz).max(MIN_WATCHDOG_TIMEOUT))
    }
}

/// Errors of the backend.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BackendError {
    #[error(transparent)]
    Hand(#[from] HandError),
    #[error(transparent)]
    Limits(#[from] LimitsError),
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("hand stopped: {0}")]
    Stopped(StopReason),
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::CriticalError { joint, code, names } => write!(
                f,
                "critical error on {} (code 0x{code:08X}: {})",
                JointId::from_flat(*joint).map(|j| j.to_string()).unwrap_or_else(|| format!("joint {joint}")),
                names.join(", ")
            ),
            StopReason::Disconnected { detail } => write!(f, "device disconnected ({detail})"),
            StopReason::Stopped => f.write_str("stopped by the runtime"),
            StopReason::Watchdog { silent_ms } => write!(f, "no command for {silent_ms} ms: the watchdog disabled the joints"),
        }
    }
}

/// Measured state.
#[derive(Clone, Debug, PartialEq)]
pub struct HandState {
    /// URDF sign, rad, flat joint order.
    pub positions_rad: [f64; JOINT_COUNT],
    /// Effort per joint as reported (A), when the firmware sends it.
    pub efforts: Option<[f64; JOINT_COUNT]>,
    pub error_codes: Option<[u32; JOINT_COUNT]>,
    /// Age of the sample.
    pub age: Duration,
    /// Bit i set: joint i is measured outside its safety limits.
    pub outside_limits_joints: u32,
}

/// Decoded error of one joint.
#[derive(Clone, Debug, PartialEq)]
pub struct JointErrorReport {
    pub joint: JointId,
    pub urdf_name: String,
    pub code: u32,
    pub bits: Vec<ErrorBit>,
}

/// What `kite hand status` prints.
#[derive(Clone, Debug, PartialEq)]
pub struct HandStatus {
    pub info: DeviceInfo,
    /// `None` while running.
    pub stopped: Option<StopReason>,
    pub enabled: bool,
    pub input_voltage_v: Option<f32>,
    pub hand_temperature_c: Option<f32>,
    pub joint_temperatures_c: Option<[f32; JOINT_COUNT]>,
    /// Joints with a non-zero error code.
    pub joint_errors: Vec<JointErrorReport>,
    /// Bit mask of joints with non-critical errors seen since start.
    pub warning_joints: u32,
    pub link: LinkStats,
    pub effort_limit_a: f64,
}

/// Result of [`HandBackend::home`].
#[derive(Clone, Debug, PartialEq)]
pub struct HomeReport {
    pub steps: usize,
    pub reached: bool,
    /// Largest |measured - home| at the end, rad.
    pub max_error_rad: f64,
    pub last_outcome: SafetyOutcome,
}

/// What the control loop and the watchdog thread share (behind one mutex).
struct Shared<T: Transport> {
    hand: Hand<T>,
    stopped: Option<StopReason>,
    last_command_at: Instant,
    /// The last safe target: what a hold re-sends.
    hold_rad: [f64; JOINT_COUNT],
    /// The watchdog has sent its hold for the current silence.
    watchdog_holding: bool,
    /// When the watchdog disabled the joints.
    watchdog_disabled_at: Option<Instant>,
    /// The SDO settings to restore after the fail-safe's short-timeout disable.
    sdo: crate::sdo::SdoConfig,
}

impl<T: Transport> Shared<T> {
    fn fail_safe(&mut self, reason: StopReason) -> SafetyOutcome {
        if self.stopped.is_none() {
            let mut c = self.hand.link().config();
            c.timeout = c.timeout.min(FAIL_SAFE_DISABLE_TIMEOUT);
            self.hand.link_mut().set_config(c);
            // Best effort; on a disconnect this fails, and the device keeps its last (safe) target.
            let _ = self.hand.disable();
            self.hand.link_mut().set_config(self.sdo);
            self.stopped = Some(reason);
        }
        SafetyOutcome::Stopped(self.stopped.clone().expect("set above"))
    }

    fn send_hold(&mut self) -> Option<StopReason> {
        let q = self.hold_rad;
        self.hand.send_targets_rad(&q).err().map(|e| StopReason::Disconnected { detail: e.to_string() })
    }
}

fn lock<T: Transport>(m: &Mutex<Shared<T>>) -> MutexGuard<'_, Shared<T>> {
    // A panic while holding the lock leaves plain data; keep using it (the fail-safe must still run).
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The watchdog thread: holds after `deadline` without a command, disables
/// after `deadline + disable_after`; ends with the backend.
fn watchdog_loop<T: Transport>(shared: Weak<Mutex<Shared<T>>>, quit: Arc<AtomicBool>, deadline: Duration, disable_after: Duration) {
    let tick = (deadline / 4).clamp(Duration::from_micros(500), WATCHDOG_TICK);
    while !quit.load(Ordering::Relaxed) {
        std::thread::sleep(tick);
        let Some(shared) = shared.upgrade() else { return };
        let mut s = lock(&shared);
        if s.stopped.is_some() {
            return;
        }
        let silent = s.last_command_at.elapsed();
        if silent > deadline + disable_after {
            s.fail_safe(StopReason::Watchdog { silent_ms: silent.as_millis() as u64 });
            s.watchdog_disabled_at = Some(Instant::now());
            return;
        }
        if silent > deadline && !s.watchdog_holding {
            s.watchdog_holding = true;
            if let Some(r) = s.send_hold() {
                s.fail_safe(r);
                return;
            }
        }
    }
}

/// The driver inside a [`HandBackend`], borrowed (see [`HandBackend::hand`]).
pub struct HandRef<'a, T: Transport>(MutexGuard<'a, Shared<T>>);

impl<T: Transport> std::ops::Deref for HandRef<'_, T> {
    type Target = Hand<T>;
    fn deref(&self) -> &Hand<T> {
        &self.0.hand
    }
}

/// The safety layer between a runtime and the hand.
pub struct HandBackend<T: Transport + 'static> {
    shared: Arc<Mutex<Shared<T>>>,
    watchdog: Option<(Arc<AtomicBool>, std::thread::JoinHandle<()>)>,
    cfg: BackendConfig,
    filter: SafetyFilter,
    joint_names: Vec<String>,
    last_probe_at: Instant,
    probe_pending_since: Option<Instant>,
    last_voltage_v: Option<f32>,
    last_error_codes: [u32; JOINT_COUNT],
    warning_joints: u32,
    /// Joints the last [`HandBackend::read_state`] measured outside their limits: not commanded.
    outside_joints: u32,
    /// When the last command was sent, and how many commands have been sent since
    /// the newest feedback frame ([`SafetyOutcome::Applied`]'s `unacknowledged`).
    last_sent_at: Option<Instant>,
    unacknowledged: u32,
    /// When the backend started (the silent-link check counts from here before the first feedback).
    started_at: Instant,
}

impl<T: Transport + 'static> HandBackend<T> {
    /// Connect, initialise, intersect the factory limits with `body` (joint
    /// names + [lower, upper] rad from the body's URDF/YAML), read the current
    /// position, hold it, then enable. The CLI calls this for every
    /// `kite hand` sub-command (with a `UsbTransport`, or a `FakeTransport` for `--fake`).
    pub fn start(transport: T, body: &BodyLimits, cfg: BackendConfig) -> Result<Self, BackendError> {
        if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&cfg.rate_hz) {
            return Err(BackendError::Config(format!("rate_hz must lie in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] Hz, got {}", cfg.rate_hz)));
        }
        if !(cfg.max_velocity_rad_s.is_finite() && cfg.max_velocity_rad_s > 0.0) {
            return Err(BackendError::Config(format!("max_velocity_rad_s must be positive, got {}", cfg.max_velocity_rad_s)));
        }
        if !(cfg.max_tracking_gap_rad.is_finite() && cfg.max_tracking_gap_rad > 0.0) {
            return Err(BackendError::Config(format!("max_tracking_gap_rad must be positive, got {}", cfg.max_tracking_gap_rad)));
        }
        if cfg.watchdog().is_zero() || cfg.watchdog() > Duration::from_secs(10) || cfg.watchdog_disable_after > Duration::from_secs(10) {
            return Err(BackendError::Config(format!(
                "the watchdog's deadline ({} ms) must lie in (0, 10 s] and its disable delay ({} ms) in [0, 10 s]",
                cfg.watchdog().as_millis(),
                cfg.watchdog_disable_after.as_millis()
            )));
        }
        let mut hand = Hand::connect(transport, cfg.hand)?;
        let side = hand.info().handedness;
        let limits = intersect_limits(hand.factory_limits(), body, side)?;
        let q0 = hand.read_positions_sdo()?;
        let filter = SafetyFilter::new(limits, cfg.max_velocity_rad_s, cfg.dt_s(), &q0);
        let hold = *filter.last_safe_rad();
        hand.send_targets_rad(&hold)?;
        hand.enable()?;
        hand.send_targets_rad(&hold)?;
        let now = Instant::now();
        let shared = Arc::new(Mutex::new(Shared {
            hand,
            stopped: None,
            last_command_at: now,
            hold_rad: hold,
            watchdog_holding: false,
            watchdog_disabled_at: None,
            sdo: cfg.hand.sdo,
        }));
        let quit = Arc::new(AtomicBool::new(false));
        let (weak, q) = (Arc::downgrade(&shared), quit.clone());
        let (deadline, disable_after) = (cfg.watchdog(), cfg.watchdog_disable_after);
        let thread = std::thread::Builder::new()
            .name("kite-wuji-watchdog".into())
            .spawn(move || watchdog_loop(weak, q, deadline, disable_after))
            .map_err(|e| BackendError::Config(format!("cannot start the watchdog thread: {e}")))?;
        Ok(HandBackend {
            shared,
            watchdog: Some((quit, thread)),
            cfg,
            filter,
            joint_names: JointId::all().map(|j| j.urdf_name(side)).collect(),
            last_probe_at: now,
            probe_pending_since: None,
            last_voltage_v: None,
            last_error_codes: [0; JOINT_COUNT],
            warning_joints: 0,
            outside_joints: 0,
            last_sent_at: None,
            unacknowledged: 0,
            started_at: now,
        })
    }

    /// Safety limits in use (factory ∩ body), rad, flat order; see [`HandBackend::joint_names`].
    /// `kite hand limits` prints these next to [`HandBackend::factory_limits`].
    pub fn limits(&self) -> &[JointLimit; JOINT_COUNT] {
        self.filter.limits()
    }
    /// Factory-calibrated limits read from the device, rad.
    pub fn factory_limits(&self) -> [JointLimit; JOINT_COUNT] {
        *lock(&self.shared).hand.factory_limits()
    }
    /// URDF names of the joints in flat order.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }
    pub fn config(&self) -> &BackendConfig {
        &self.cfg
    }
    /// Last target sent (always inside the limits), rad.
    pub fn last_target_rad(&self) -> &[f64; JOINT_COUNT] {
        self.filter.last_safe_rad()
    }
    /// `Some` once the backend has stopped (fault, watchdog or `stop`).
    pub fn stopped(&self) -> Option<StopReason> {
        lock(&self.shared).stopped.clone()
    }
    /// The driver (borrowed: the watchdog thread waits while this is held).
    pub fn hand(&self) -> HandRef<'_, T> {
        HandRef(lock(&self.shared))
    }
    /// When the watchdog disabled the joints (None: it has not).
    pub fn watchdog_disabled_at(&self) -> Option<Instant> {
        lock(&self.shared).watchdog_disabled_at
    }
    /// When the last command (or hold) arrived: the watchdog counts its silence from here.
    pub fn last_command_at(&self) -> Instant {
        lock(&self.shared).last_command_at
    }

    /// Check error codes; returns a stop reason for a critical bit.
    fn check_error_codes(&mut self, codes: &[u32; JOINT_COUNT]) -> Option<StopReason> {
        self.last_error_codes = *codes;
        let crit = critical_mask();
        for (i, &code) in codes.iter().enumerate() {
            if code & crit != 0 {
                let names = decode_error_code(code & crit).into_iter().map(|e| e.name).collect();
                return Some(StopReason::CriticalError { joint: i, code, names });
            }
            if code != 0 {
                self.warning_joints |= 1 << i;
            }
        }
        None
    }

    /// Process incoming frames, error bits and the disconnect probe.
    fn service(&mut self, g: &mut Shared<T>) -> Option<StopReason> {
        if !g.hand.link().is_connected() {
            return Some(StopReason::Disconnected { detail: "transport reported disconnect".into() });
        }
        let msgs = match g.hand.link_mut().drain_sdo() {
            Ok(m) => m,
            Err(e) => return Some(StopReason::Disconnected { detail: e.to_string() }),
        };
        let mut sdo_codes: Option<[u32; JOINT_COUNT]> = None;
        for m in msgs {
            if let SdoMessage::ReadOk { object, value } = m {
                if object == hand_od::INPUT_VOLTAGE_V.id {
                    self.probe_pending_since = None;
                    self.last_voltage_v = Some(value.as_f32());
                } else if let Some(j) = JointId::all().find(|j| joint_od::ERROR_CODE.at(*j) == object) {
                    sdo_codes.get_or_insert(self.last_error_codes)[j.flat()] = value.as_u32();
                }
            }
        }
        if let Ok(Some(f)) = g.hand.poll_feedback(Duration::ZERO) {
            if let Some(codes) = f.error_codes {
                if let Some(r) = self.check_error_codes(&codes) {
                    return Some(r);
                }
            }
        }
        if g.hand.info().features.tpdo_proactively_report {
            // The device streams feedback: silence means the link is gone, whatever the probe says yet.
            let heard = g.hand.latest_feedback().map(|f| f.received_at).unwrap_or(self.started_at).max(self.started_at);
            if heard.elapsed() > self.cfg.silent_link_timeout {
                return Some(StopReason::Disconnected {
                    detail: format!("no feedback frame for {} ms; the device streams one every 1-2 ms", heard.elapsed().as_millis()),
                });
            }
        }
        if let Some(codes) = sdo_codes {
            if let Some(r) = self.check_error_codes(&codes) {
                return Some(r);
            }
        }
        let now = Instant::now();
        if let Some(since) = self.probe_pending_since {
            if now.duration_since(since) > self.cfg.hand.sdo.timeout {
                return Some(StopReason::Disconnected {
                    detail: format!("no answer to the {} probe within {} ms", hand_od::INPUT_VOLTAGE_V.id, self.cfg.hand.sdo.timeout.as_millis()),
                });
            }
        } else if now.duration_since(self.last_probe_at) >= self.cfg.probe_interval {
            self.last_probe_at = now;
            let mut req = vec![SdoMessage::ReadRequest { object: hand_od::INPUT_VOLTAGE_V.id }];
            if !g.hand.info().features.exception_detect {
                // Old firmware: no error codes in the feedback, poll them.
                req.extend(JointId::all().map(|j| SdoMessage::ReadRequest { object: joint_od::ERROR_CODE.at(j) }));
            }
            if let Err(e) = g.hand.link_mut().send_sdo_nowait(&req) {
                return Some(StopReason::Disconnected { detail: e.to_string() });
            }
            self.probe_pending_since = Some(now);
        }
        None
    }

    /// Send one joint target (URDF order and names of [`HandBackend::joint_names`], rad)
    /// through the safety layer. Never panics; see [`SafetyOutcome`] for what happened.
    pub fn command(&mut self, q_target_rad: &[f64]) -> SafetyOutcome {
        let shared = self.shared.clone();
        let mut g = lock(&shared);
        if let Some(r) = &g.stopped {
            return SafetyOutcome::Stopped(r.clone());
        }
        if let Some(r) = self.service(&mut g) {
            return g.fail_safe(r);
        }
        let now = Instant::now();
        let gap = now.duration_since(g.last_command_at);
        g.last_command_at = now;
        g.watchdog_holding = false;
        let watchdog = self.cfg.watchdog();
        if gap > watchdog {
            if let Some(r) = g.send_hold() {
                return g.fail_safe(r);
            }
            return SafetyOutcome::Held(HoldReason::MissedDeadline { late_by_us: (gap - watchdog).as_micros() as u64 });
        }
        // The newest measured positions (the feedback stream, polled by `service`), when fresh.
        let fresh = Duration::from_secs_f64(TRACKING_FRESH_PERIODS * self.cfg.dt_s());
        let measured = g.hand.latest_feedback().filter(|f| f.received_at.elapsed() <= fresh).map(|f| f.positions_rad);
        // A feedback frame received after the last command acknowledges every command before it.
        if let (Some(heard), Some(sent)) = (g.hand.latest_feedback().map(|f| f.received_at), self.last_sent_at) {
            if heard >= sent {
                self.unacknowledged = 0;
            }
        }
        match self.filter.filter_tracking(q_target_rad, gap.as_secs_f64(), self.outside_joints, measured.as_ref().map(|q| (q, self.cfg.max_tracking_gap_rad))) {
            Filtered::Target { q_rad, clamped_joints, rate_limited_joints } => {
                if let Err(e) = g.hand.send_targets_rad(&q_rad) {
                    return g.fail_safe(StopReason::Disconnected { detail: e.to_string() });
                }
                g.hold_rad = q_rad;
                self.last_sent_at = Some(Instant::now());
                let unacknowledged = self.unacknowledged;
                self.unacknowledged = self.unacknowledged.saturating_add(1);
                let recovering_joints = self.filter.recovering_joints();
                SafetyOutcome::Applied {
                    clamped_joints,
                    rate_limited_joints,
                    warning_joints: self.warning_joints,
                    frozen_joints: self.outside_joints & !recovering_joints,
                    recovering_joints,
                    unacknowledged,
                }
            }
            Filtered::Hold(reason) => {
                if let Some(r) = g.send_hold() {
                    return g.fail_safe(r);
                }
                SafetyOutcome::Held(reason)
            }
        }
    }

    /// Re-send the last safe target (and reset the watchdog).
    pub fn hold(&mut self) -> SafetyOutcome {
        let shared = self.shared.clone();
        let mut g = lock(&shared);
        if let Some(r) = &g.stopped {
            return SafetyOutcome::Stopped(r.clone());
        }
        if let Some(r) = self.service(&mut g) {
            return g.fail_safe(r);
        }
        g.last_command_at = Instant::now();
        g.watchdog_holding = false;
        if let Some(r) = g.send_hold() {
            return g.fail_safe(r);
        }
        SafetyOutcome::Held(HoldReason::Requested)
    }

    /// Newest measured state (waits up to `feedback_timeout` for a fresh frame).
    pub fn read_state(&mut self) -> Result<HandState, BackendError> {
        let shared = self.shared.clone();
        let mut g = lock(&shared);
        if let Some(r) = &g.stopped {
            if matches!(r, StopReason::Disconnected { .. }) {
                return Err(BackendError::Stopped(r.clone()));
            }
        }
        if g.stopped.is_none() {
            if let Some(r) = self.service(&mut g) {
                g.fail_safe(r.clone());
                return Err(BackendError::Stopped(r));
            }
        }
        g.hand.request_feedback()?;
        let before = g.hand.latest_feedback().map(|f| f.received_at);
        let deadline = Instant::now() + self.cfg.feedback_timeout;
        loop {
            let f = g.hand.poll_feedback(deadline.saturating_duration_since(Instant::now()))?.map(|f| f.received_at);
            if f.is_some() && f != before || Instant::now() >= deadline {
                break;
            }
        }
        let f: Feedback = match g.hand.latest_feedback() {
            Some(f) => f.clone(),
            None => {
                let q = g.hand.read_positions_sdo()?;
                Feedback { positions_rad: q, efforts: None, error_codes: None, received_at: Instant::now() }
            }
        };
        let mut outside = 0u32;
        for (i, l) in self.filter.limits().iter().enumerate() {
            if !(l.lower_rad - MEASURED_LIMIT_TOLERANCE_RAD..=l.upper_rad + MEASURED_LIMIT_TOLERANCE_RAD).contains(&f.positions_rad[i]) {
                outside |= 1 << i;
            }
        }
        // A joint measured outside its limits is not commanded any further (its last
        // safe target is held) until a reading finds it back inside.
        self.outside_joints = outside;
        if let Some(codes) = f.error_codes {
            if let Some(r) = self.check_error_codes(&codes) {
                g.fail_safe(r);
            }
        }
        Ok(HandState {
            positions_rad: f.positions_rad,
            efforts: f.efforts,
            error_codes: f.error_codes,
            age: f.received_at.elapsed(),
            outside_limits_joints: outside,
        })
    }

    /// Firmware, temperatures, voltage and decoded per-joint errors (blocking
    /// SDO reads; for `kite hand status`, not for the control loop).
    pub fn status(&mut self) -> Result<HandStatus, BackendError> {
        let mut g = lock(&self.shared);
        let reachable = !matches!(g.stopped, Some(StopReason::Disconnected { .. }));
        let (mut v, mut t, mut jt, mut codes) = (self.last_voltage_v, None, None, self.last_error_codes);
        if reachable {
            v = Some(g.hand.read_input_voltage_v()?);
            t = Some(g.hand.read_hand_temperature_c()?);
            jt = Some(g.hand.read_joint_temperatures_c()?);
            codes = g.hand.read_error_codes_sdo()?;
        }
        let side = g.hand.info().handedness;
        let joint_errors = JointId::all()
            .filter(|j| codes[j.flat()] != 0)
            .map(|j| JointErrorReport { joint: j, urdf_name: j.urdf_name(side), code: codes[j.flat()], bits: decode_error_code(codes[j.flat()]) })
            .collect();
        Ok(HandStatus {
            info: g.hand.info().clone(),
            stopped: g.stopped.clone(),
            enabled: g.hand.is_enabled(),
            input_voltage_v: v,
            hand_temperature_c: t,
            joint_temperatures_c: jt,
            joint_errors,
            warning_joints: self.warning_joints,
            link: g.hand.link_stats(),
            effort_limit_a: g.hand.info().effort_limit_a,
        })
    }

    /// Home pose: every joint at 0 rad moved into its limits (open hand).
    pub fn home_pose_rad(&self) -> [f64; JOINT_COUNT] {
        let mut q = [0.0; JOINT_COUNT];
        for (i, l) in self.filter.limits().iter().enumerate() {
            q[i] = l.clamp(0.0);
        }
        q
    }

    /// Drive to [`HandBackend::home_pose_rad`] at the velocity limit, blocking,
    /// one command per nominal period, until the measured position is within
    /// [`HOME_TOLERANCE_RAD`] or `timeout` passes. For `kite hand home`.
    pub fn home(&mut self, timeout: Duration) -> Result<HomeReport, BackendError> {
        let home = self.home_pose_rad();
        let period = Duration::from_secs_f64(self.cfg.dt_s());
        let deadline = Instant::now() + timeout;
        let mut steps = 0;
        loop {
            let outcome = self.command(&home);
            steps += 1;
            if let SafetyOutcome::Stopped(r) = &outcome {
                return Err(BackendError::Stopped(r.clone()));
            }
            let target_done = self.filter.last_safe_rad().iter().zip(&home).all(|(a, b)| (a - b).abs() < crate::safety::GRID_TOLERANCE_RAD);
            let mut max_error_rad = f64::INFINITY;
            if target_done {
                let s = self.read_state()?;
                max_error_rad = s.positions_rad.iter().zip(&home).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                if max_error_rad < HOME_TOLERANCE_RAD {
                    return Ok(HomeReport { steps, reached: true, max_error_rad, last_outcome: outcome });
                }
            }
            if Instant::now() >= deadline {
                if !max_error_rad.is_finite() {
                    let s = self.read_state()?;
                    max_error_rad = s.positions_rad.iter().zip(&home).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                }
                return Ok(HomeReport { steps, reached: false, max_error_rad, last_outcome: outcome });
            }
            std::thread::sleep(period);
        }
    }

    /// Disable the joints, restore the default control mode, stop the PDO
    /// stream. Further commands return `Stopped(Stopped)`.
    pub fn stop(&mut self) -> Result<(), BackendError> {
        let mut g = lock(&self.shared);
        if g.stopped.is_some() {
            return Ok(());
        }
        g.stopped = Some(StopReason::Stopped);
        g.hand.shutdown()?;
        Ok(())
    }
}

impl<T: Transport + 'static> Drop for HandBackend<T> {
    /// Ends the watchdog thread; the driver then disables the joints as it drops.
    fn drop(&mut self) {
        if let Some((quit, thread)) = self.watchdog.take() {
            quit.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
    }
}

/// Percentiles of a sample, us.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Percentiles {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl Percentiles {
    /// Nearest-rank percentiles of `samples_us` (all zero when empty).
    pub fn of(samples_us: &mut [f64]) -> Self {
        if samples_us.is_empty() {
            return Percentiles::default();
        }
        samples_us.sort_by(|a, b| a.total_cmp(b));
        let rank = |p: f64| samples_us[((p * samples_us.len() as f64).ceil() as usize).clamp(1, samples_us.len()) - 1];
        Percentiles { p50_us: rank(0.50), p99_us: rank(0.99), max_us: *samples_us.last().expect("non-empty") }
    }
}

/// What [`control_loop_timing`] measured.
#[derive(Clone, Debug, PartialEq)]
pub struct TimingReport {
    pub rate_hz: f64,
    pub duration_s: f64,
    /// Loop iterations run.
    pub ticks: usize,
    /// Iterations whose work finished after the next deadline.
    pub missed_deadlines: usize,
    /// Wake-up lateness relative to the scheduled tick start, us.
    pub jitter: Percentiles,
    /// Time spent in `command` (safety layer + send + frame processing), us.
    pub command_time: Percentiles,
    pub applied: usize,
    /// The most earlier commands an `Applied` outcome reported unacknowledged (0 on a live link).
    pub max_unacknowledged: u32,
    pub held: usize,
    pub stopped: usize,
    pub feedback_frames: u64,
    pub malformed_frames: u64,
    /// Why the backend stopped during the run (an injected fault, the watchdog), if it did.
    pub stop_reason: Option<StopReason>,
    /// With a stall: how long after the watchdog's deadline the joints were disabled, ms.
    pub watchdog_disable_after_deadline_ms: Option<f64>,
}

impl fmt::Display for TimingReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "rate {:.0} Hz for {:.2} s: {} ticks, {} missed deadlines", self.rate_hz, self.duration_s, self.ticks, self.missed_deadlines)?;
        writeln!(f, "jitter (wake-up lateness) p50 {:.1} us, p99 {:.1} us, max {:.1} us", self.jitter.p50_us, self.jitter.p99_us, self.jitter.max_us)?;
        writeln!(f, "command time p50 {:.1} us, p99 {:.1} us, max {:.1} us", self.command_time.p50_us, self.command_time.p99_us, self.command_time.max_us)?;
        write!(
            f,
            "outcomes: {} applied (at most {} earlier commands unacknowledged), {} held, {} stopped; {} feedback frames, {} malformed",
            self.applied, self.max_unacknowledged, self.held, self.stopped, self.feedback_frames, self.malformed_frames
        )?;
        if let Some(r) = &self.stop_reason {
            write!(f, "\nstopped: {r}")?;
        }
        if let Some(ms) = self.watchdog_disable_after_deadline_ms {
            write!(f, "\nwatchdog: joints disabled {ms:.1} ms after the deadline")?;
        }
        Ok(())
    }
}

/// Margin before a deadline below which the loop spins instead of sleeping.
pub const SPIN_MARGIN: Duration = Duration::from_micros(200);
/// Amplitude of the benchmark trajectory as a fraction of each joint's range.
pub const BENCH_AMPLITUDE_FRACTION: f64 = 0.2;
/// Frequency of the benchmark trajectory, Hz.
pub const BENCH_TRAJECTORY_HZ: f64 = 0.5;

/// Sleeps until `t`, spinning for the last [`SPIN_MARGIN`] (a control loop's tick).
pub fn wait_until(t: Instant) {
    loop {
        let now = Instant::now();
        if now >= t {
            return;
        }
        let left = t - now;
        if left > SPIN_MARGIN {
            std::thread::sleep(left - SPIN_MARGIN);
        } else {
            std::hint::spin_loop();
        }
    }
}

/// Run a realtime loop at `rate_hz` for `duration`: start a backend on
/// `transport` with the limits of `body` (e.g. [`crate::safety::wuji_right_urdf_limits`]),
/// command a slow sinusoid around the middle of each joint's range every
/// tick, then stop. `kite hand bench` calls this (with `UsbTransport` or
/// `FakeTransport`). The rate must lie in [`MIN_RATE_HZ`, `MAX_RATE_HZ`] and
/// the duration in (0, [`MAX_BENCH_DURATION`]]; both are checked before the hand is touched.
pub fn control_loop_timing<T: Transport + 'static>(transport: T, body: &BodyLimits, rate_hz: f64, duration: Duration) -> Result<TimingReport, BackendError> {
    control_loop_timing_with(transport, body, rate_hz, duration, None)
}

/// [`control_loop_timing`], the loop stalling (no more commands) after
/// `stall_after`: the watchdog thread then holds and disables the hand, and the
/// report gives how long after the deadline it did (`kite hand bench --fault late@T`).
pub fn control_loop_timing_with<T: Transport + 'static>(
    transport: T,
    body: &BodyLimits,
    rate_hz: f64,
    duration: Duration,
    stall_after: Option<Duration>,
) -> Result<TimingReport, BackendError> {
    if duration.is_zero() || duration > MAX_BENCH_DURATION {
        return Err(BackendError::Config(format!(
            "the benchmark's duration must lie in (0, {}] s, got {} s",
            MAX_BENCH_DURATION.as_secs(),
            duration.as_secs_f64()
        )));
    }
    let cfg = BackendConfig { rate_hz, ..BackendConfig::default() };
    let mut backend = HandBackend::start(transport, body, cfg)?;
    let limits = *backend.limits();
    let mid: Vec<f64> = limits.iter().map(|l| 0.5 * (l.lower_rad + l.upper_rad)).collect();
    let amp: Vec<f64> = limits.iter().map(|l| BENCH_AMPLITUDE_FRACTION * (l.upper_rad - l.lower_rad)).collect();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let ticks_wanted = (duration.as_secs_f64() * rate_hz).round().max(1.0) as usize;
    let stats0 = backend.hand().link_stats();
    let (mut jitter, mut cmd_time) = (Vec::with_capacity(ticks_wanted), Vec::with_capacity(ticks_wanted));
    let (mut missed, mut applied, mut held, mut stopped, mut max_unacknowledged) = (0, 0, 0, 0, 0);
    let t0 = Instant::now() + period;
    let mut q = [0.0; JOINT_COUNT];
    for k in 0..ticks_wanted {
        let scheduled = t0 + period * k as u32;
        if stall_after.is_some_and(|s| scheduled >= t0 + s) {
            // The runtime hangs: nothing more is sent; only the watchdog thread acts.
            wait_until(t0 + duration);
            break;
        }
        wait_until(scheduled);
        let woke = Instant::now();
        jitter.push(woke.duration_since(scheduled).as_secs_f64() * 1e6);
        let t = (scheduled - t0).as_secs_f64();
        let phase = (2.0 * std::f64::consts::PI * BENCH_TRAJECTORY_HZ * t).sin();
        for i in 0..JOINT_COUNT {
            q[i] = mid[i] + amp[i] * phase;
        }
        let outcome = backend.command(&q);
        let done = Instant::now();
        cmd_time.push(done.duration_since(woke).as_secs_f64() * 1e6);
        if done > scheduled + period {
            missed += 1;
        }
        match outcome {
            SafetyOutcome::Applied { unacknowledged, .. } => {
                applied += 1;
                max_unacknowledged = max_unacknowledged.max(unacknowledged);
            }
            SafetyOutcome::Held(_) => held += 1,
            SafetyOutcome::Stopped(_) => stopped += 1,
        }
    }
    let stats1 = backend.hand().link_stats();
    let stop_reason = backend.stopped();
    let watchdog_disable_after_deadline_ms =
        backend.watchdog_disabled_at().map(|t| 1e3 * t.saturating_duration_since(backend.last_command_at() + backend.config().watchdog()).as_secs_f64());
    backend.stop()?;
    Ok(TimingReport {
        rate_hz,
        duration_s: duration.as_secs_f64(),
        ticks: jitter.len(),
        missed_deadlines: missed,
        jitter: Percentiles::of(&mut jitter),
        command_time: Percentiles::of(&mut cmd_time),
        applied,
        max_unacknowledged,
        held,
        stopped,
        feedback_frames: stats1.pdo_frames_received - stats0.pdo_frames_received,
        malformed_frames: stats1.malformed_frames - stats0.malformed_frames,
        stop_reason,
        watchdog_disable_after_deadline_ms,
    })
}
