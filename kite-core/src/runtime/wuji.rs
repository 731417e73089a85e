//! The physical Wuji hand as a [`Backend`]: [`WujiBackend`] wraps the safety
//! layer [`kite_wuji::backend::HandBackend`] (limits, velocity limit, NaN
//! rejection, watchdog, error bits, disconnect detection) and a point-cloud
//! source ([`CloudSource`]).
//!
//! **The base is not driven.** The Wuji body in KITE (`embodiments/wuji.yaml`)
//! has a floating base (translation + 6D rotation, slots 0..9) and 20 joints. The
//! physical hand is mounted on an arm that KITE does not drive, so the base part
//! of q is held fixed at the mounting pose of the calibration ([`MountCalibration`],
//! appendix C.4; `docs/wuji-hardware.md`): [`Backend::q`] reports the mount pose,
//! and the base part of every command is dropped (its largest deviation from the
//! mount is kept in [`WujiStats`] and warned about once past
//! [`BASE_DEVIATION_WARN_M`] / [`BASE_DEVIATION_WARN_RAD`]).
//!
//! **Joints** go through `HandBackend` in its flat device order; the body's joint
//! slots are mapped to the device joints **by name** ([`joint_map`]): every
//! device joint needs a slot of the same URDF name and every body joint a device
//! joint, or start fails naming the joint. Signs: both sides use the URDF sign
//! convention (the driver's codec flips the reversed joints; see
//! `plugins/wuji-hand/src/codec.rs`), so values pass through unchanged, in radians.
//!
//! **Timing.** [`Backend::step`] waits for the next control deadline (deadlines
//! at `t0 + k * period`, so wake-up latency does not accumulate); a step that
//! starts after its deadline counts as missed and re-anchors the schedule.
//! Then it reads the measured joints; [`Backend::q`] returns that measurement.
//!
//! **Faults.** A `HandBackend` stop (disconnect, critical error bits, stop) makes
//! `command`/`step` fail with the reason; the hand is left as `HandBackend`
//! leaves it (critical errors: disabled; disconnect: a best-effort disable,
//! otherwise the device keeps its last, safe, target). [`WujiBackend::fault`]
//! gives the reason as a value.
//!
//! **Observations.** The object-only point cloud comes from a [`CloudSource`]
//! (camera frame, metres), is transformed into the world frame with the
//! calibration's camera pose and farthest-point sampled to the policy's point
//! count. No camera driver is in this build: [`FileCloud`] / [`FixedCloud`]
//! serve recorded clouds (with the fake hand, or for a dry run), and
//! [`NoCamera`] fails at start with a message saying so.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;

use kite_wuji::backend::{wait_until, BackendConfig, HandBackend};
use kite_wuji::od::JOINT_COUNT;
use kite_wuji::safety::{BodyLimits, SafetyOutcome, StopReason};
use kite_wuji::transport::Transport;

use super::RuntimeError;
use crate::embodiment::{rotation_from_6d, rotation_to_6d, BaseKind, ConfigLayout, Embodiment, FLOATING_BASE_DOF};
use crate::sim::camera::farthest_point_sample;
use crate::sim::env::rotation_rpy;
use crate::sim::{Backend, Observation, SimError};

/// Default decision period on hardware (seconds): the tasks' `control_period_s`.
pub const DEFAULT_CONTROL_PERIOD_S: f64 = 0.05;
/// Default points per observation (DESIGN.md, appendix B.1: 256).
pub const DEFAULT_CLOUD_POINTS: usize = 256;
/// Default time allowed to home the hand at each reset (seconds).
pub const DEFAULT_HOME_TIMEOUT_S: f64 = 10.0;
/// A commanded base translation this far from the mount (metres) is warned about once.
pub const BASE_DEVIATION_WARN_M: f64 = 0.01;
/// A commanded base rotation this far from the mount (radians) is warned about once.
pub const BASE_DEVIATION_WARN_RAD: f64 = 0.1;

fn cfg_err(file: &Path, m: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Config(format!("{}: {m}", file.display()))
}

/// A rigid pose in the calibration's world frame: position (metres) and roll,
/// pitch, yaw (radians, URDF convention R = Rz(yaw) Ry(pitch) Rx(roll)).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    pub xyz_m: [f64; 3],
    pub rpy_rad: [f64; 3],
}

impl PoseSpec {
    pub const IDENTITY: PoseSpec = PoseSpec { xyz_m: [0.0; 3], rpy_rad: [0.0; 3] };

    pub fn rotation(&self) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(rotation_rpy(self.rpy_rad))
    }
    /// World coordinates of a point given in this pose's frame.
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let v = self.rotation() * Vector3::new(p[0], p[1], p[2]) + Vector3::from(self.xyz_m);
        [v.x, v.y, v.z]
    }
    fn check(&self, file: &Path, field: &str) -> Result<(), RuntimeError> {
        if self.xyz_m.iter().chain(&self.rpy_rad).any(|v| !v.is_finite()) {
            return Err(cfg_err(file, format!("field `{field}`: every value must be a finite number")));
        }
        Ok(())
    }
}

/// The deployment calibration (appendix C.4; `docs/wuji-hardware.md`): where the
/// hand's base and the camera are in the world frame, the frame of the matched
/// simulation scene and of the policy's point clouds (z up, table top at z = 0).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountCalibration {
    /// The hand base (the body's root link) pose: the base part of every q.
    pub hand_base: PoseSpec,
    /// The camera pose (`T_world_camera`, from hand-eye calibration); the cloud
    /// source's points are in this camera's frame. Default: the identity (the
    /// source already delivers world-frame points).
    #[serde(default = "identity")]
    pub camera: PoseSpec,
    /// Free text: when and how it was measured.
    #[serde(default)]
    pub note: Option<String>,
}

fn identity() -> PoseSpec {
    PoseSpec::IDENTITY
}

impl MountCalibration {
    /// A calibration with the hand base at `hand_base` and world-frame clouds.
    pub fn at(hand_base: PoseSpec) -> Self {
        Self { hand_base, camera: PoseSpec::IDENTITY, note: None }
    }

    /// Reads a calibration YAML (unknown keys are errors; errors name the file and field).
    pub fn load(path: &Path) -> Result<Self, RuntimeError> {
        let text = std::fs::read_to_string(path).map_err(|e| cfg_err(path, format!("cannot read the calibration: {e}")))?;
        let c: MountCalibration =
            serde_yaml::from_str(&text).map_err(|e| cfg_err(path, format!("not a valid calibration ({e}); see docs/wuji-hardware.md")))?;
        c.hand_base.check(path, "hand_base")?;
        c.camera.check(path, "camera")?;
        Ok(c)
    }

    /// The base part of q (translation, 6D rotation) for a floating-base body.
    pub fn base_q(&self) -> [f64; FLOATING_BASE_DOF] {
        let mut q = [0.0; FLOATING_BASE_DOF];
        q[..3].copy_from_slice(&self.hand_base.xyz_m);
        q[3..].copy_from_slice(&rotation_to_6d(self.hand_base.rotation().matrix()));
        q
    }
}

/// Where the object-only point cloud comes from (a calibrated depth camera, or a
/// recorded cloud). Points are in the camera frame, metres; already cropped to
/// the workspace with the table and the robot removed (docs/wuji-hardware.md).
pub trait CloudSource {
    /// Called once before the hand is enabled: fails with a clear message when the
    /// camera is missing or not streaming.
    fn start(&mut self) -> Result<(), RuntimeError>;
    /// The newest cloud (any number of points, at least one).
    fn capture(&mut self) -> Result<Vec<[f64; 3]>, RuntimeError>;
    fn describe(&self) -> String;
}

/// The same cloud at every capture.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedCloud {
    pub points: Vec<[f64; 3]>,
    pub name: String,
}

impl CloudSource for FixedCloud {
    fn start(&mut self) -> Result<(), RuntimeError> {
        if self.points.is_empty() {
            return Err(RuntimeError::Config(format!("{}: the cloud has no points", self.name)));
        }
        if let Some(i) = self.points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(RuntimeError::Config(format!("{}: point {i} is not finite", self.name)));
        }
        Ok(())
    }
    fn capture(&mut self) -> Result<Vec<[f64; 3]>, RuntimeError> {
        Ok(self.points.clone())
    }
    fn describe(&self) -> String {
        format!("fixed cloud {} ({} points)", self.name, self.points.len())
    }
}

/// A recorded cloud from a file, served at every capture: JSON (`[[x, y, z], ...]`
/// or `{"points": [[x, y, z], ...]}`) or text (`.xyz`, `.txt`: one point per line,
/// three numbers separated by spaces or commas; `#` starts a comment). Metres,
/// the camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FileCloud {
    pub path: PathBuf,
    cloud: FixedCloud,
}

impl FileCloud {
    pub fn load(path: &Path) -> Result<Self, RuntimeError> {
        let text = std::fs::read_to_string(path).map_err(|e| cfg_err(path, format!("cannot read the point cloud: {e}")))?;
        let json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let points = if json { parse_json_cloud(&text).map_err(|m| cfg_err(path, m))? } else { parse_text_cloud(&text).map_err(|m| cfg_err(path, m))? };
        let mut cloud = FixedCloud { points, name: path.display().to_string() };
        cloud.start()?;
        Ok(Self { path: path.to_path_buf(), cloud })
    }
}

fn parse_json_cloud(text: &str) -> Result<Vec<[f64; 3]>, String> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Cloud {
        Bare(Vec<[f64; 3]>),
        Object { points: Vec<[f64; 3]> },
    }
    match serde_json::from_str::<Cloud>(text) {
        Ok(Cloud::Bare(p)) | Ok(Cloud::Object { points: p }) => Ok(p),
        Err(e) => Err(format!("not a JSON point cloud ([[x, y, z], ...] or {{\"points\": [[x, y, z], ...]}}): {e}")),
    }
}

fn parse_text_cloud(text: &str) -> Result<Vec<[f64; 3]>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let vals: Vec<&str> = line.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty()).collect();
        if vals.len() != 3 {
            return Err(format!("line {}: {} values; expected x y z", n + 1, vals.len()));
        }
        let mut p = [0.0; 3];
        for (k, v) in vals.iter().enumerate() {
            p[k] = v.parse().map_err(|_| format!("line {}: `{v}` is not a number", n + 1))?;
        }
        out.push(p);
    }
    Ok(out)
}

impl CloudSource for FileCloud {
    fn start(&mut self) -> Result<(), RuntimeError> {
        self.cloud.start()
    }
    fn capture(&mut self) -> Result<Vec<[f64; 3]>, RuntimeError> {
        self.cloud.capture()
    }
    fn describe(&self) -> String {
        self.cloud.describe()
    }
}

/// No camera: fails at start. What `kite run --backend wuji` uses without `--cloud`.
#[derive(Debug, Clone, Default)]
pub struct NoCamera;

impl CloudSource for NoCamera {
    fn start(&mut self) -> Result<(), RuntimeError> {
        Err(RuntimeError::Config(
            "no camera: this build has no depth-camera driver. Pass a recorded object-only cloud with --cloud FILE (JSON or .xyz, camera frame), \
             or implement kite_core::runtime::wuji::CloudSource for your camera (docs/wuji-hardware.md)"
                .into(),
        ))
    }
    fn capture(&mut self) -> Result<Vec<[f64; 3]>, RuntimeError> {
        self.start().map(|_| Vec::new())
    }
    fn describe(&self) -> String {
        "no camera".into()
    }
}

/// Settings of [`WujiBackend`].
#[derive(Debug, Clone, PartialEq)]
pub struct WujiConfig {
    /// Decision period (seconds); also the safety layer's nominal rate (1 / period).
    pub control_period_s: f64,
    /// Points per observation.
    pub points: usize,
    /// Per-joint velocity limit of the safety layer (rad/s).
    pub max_velocity_rad_s: f64,
    /// Drive the hand to its home pose (0 rad clamped into the limits: the body's
    /// neutral configuration, the tasks' initial Wuji posture) at every reset.
    pub home_on_reset: bool,
    pub home_timeout_s: f64,
}

impl Default for WujiConfig {
    fn default() -> Self {
        Self {
            control_period_s: DEFAULT_CONTROL_PERIOD_S,
            points: DEFAULT_CLOUD_POINTS,
            max_velocity_rad_s: kite_wuji::backend::DEFAULT_MAX_VELOCITY_RAD_S,
            home_on_reset: true,
            home_timeout_s: DEFAULT_HOME_TIMEOUT_S,
        }
    }
}

impl WujiConfig {
    /// The safety layer's settings for this period and velocity limit.
    pub fn backend_config(&self) -> BackendConfig {
        BackendConfig { rate_hz: 1.0 / self.control_period_s, max_velocity_rad_s: self.max_velocity_rad_s, ..BackendConfig::default() }
    }
    fn check(&self) -> Result<(), RuntimeError> {
        if !(self.control_period_s.is_finite() && self.control_period_s > 0.0) {
            return Err(RuntimeError::Config(format!("control period {} s: expected a positive number of seconds", self.control_period_s)));
        }
        if self.points == 0 {
            return Err(RuntimeError::Config("points per observation: 0; expected a positive number".into()));
        }
        if !(self.home_timeout_s.is_finite() && self.home_timeout_s > 0.0) {
            return Err(RuntimeError::Config(format!("home timeout {} s: expected a positive number of seconds", self.home_timeout_s)));
        }
        Ok(())
    }
}

/// Counters of a [`WujiBackend`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WujiStats {
    pub steps: usize,
    /// Steps that started after their deadline.
    pub missed_deadlines: usize,
    /// Largest lateness of a step start behind its deadline (seconds).
    pub max_late_s: f64,
    /// Commands the safety layer applied (possibly clamped or rate limited) and held.
    pub applied: usize,
    /// The most earlier commands an applied command found unacknowledged by the
    /// device (no feedback frame since they were sent; 0 on a live link).
    pub max_unacknowledged: u32,
    pub held: usize,
    /// Largest distance of a commanded base translation from the mount (metres)
    /// and of a commanded base rotation (radians): the part the arm would have had to do.
    pub max_base_deviation_m: f64,
    pub max_base_deviation_rad: f64,
}

/// `slot_of[i]`: the body layout slot of device joint `i` (flat order, names
/// `device_names`), matched by name. Every device joint must have a slot and
/// every joint slot of the body a device joint.
pub fn joint_map(layout: &ConfigLayout, body_name: &str, device_names: &[String]) -> Result<Vec<usize>, RuntimeError> {
    let off = layout.joint_offset();
    let body_joints: Vec<&str> = layout.slots[off..].iter().map(|s| s.name.as_str()).collect();
    let mut map = Vec::with_capacity(device_names.len());
    for d in device_names {
        let s = layout.slot_index(d).filter(|&s| s >= off).ok_or_else(|| {
            RuntimeError::Config(format!(
                "the hand has joint `{d}`, body `{body_name}` has no joint of that name (its joints: {}); is the hand's side (left/right) the body's?",
                body_joints.join(", ")
            ))
        })?;
        map.push(s);
    }
    if let Some(extra) = body_joints.iter().find(|n| !device_names.iter().any(|d| d == *n)) {
        return Err(RuntimeError::Config(format!(
            "body `{body_name}` has joint `{extra}`, the hand has none of that name (its joints: {})",
            device_names.join(", ")
        )));
    }
    Ok(map)
}

/// The body's joint limits in the form the safety layer intersects with the device's.
pub fn body_limits(body: &Embodiment) -> BodyLimits {
    let l = &body.model.layout;
    BodyLimits::new(l.slots[l.joint_offset()..].iter().map(|s| (s.name.clone(), [s.lower, s.upper])))
}

/// The physical Wuji hand (through its safety layer) as a runtime [`Backend`].
pub struct WujiBackend<T: Transport + 'static> {
    hand: HandBackend<T>,
    layout: ConfigLayout,
    body_name: String,
    mount: MountCalibration,
    base_q: Vec<f64>,
    /// Device joint i -> layout slot.
    slot_of: Vec<usize>,
    cfg: WujiConfig,
    period: Duration,
    cloud: Box<dyn CloudSource>,
    t0: Instant,
    deadline: Instant,
    q: Vec<f64>,
    fault: Option<StopReason>,
    stats: WujiStats,
    warned_base: bool,
}

fn sim_err(m: impl Into<String>) -> SimError {
    SimError::new(m)
}

fn stopped_msg(r: &StopReason) -> String {
    let state = match r {
        StopReason::CriticalError { .. } => "the hand is disabled",
        StopReason::Disconnected { .. } => "a disable was attempted; otherwise the hand keeps its last safe target",
        StopReason::Stopped => "the hand is disabled",
        StopReason::Watchdog { .. } => "the hand is disabled",
    };
    format!("Wuji hand stopped: {r}; {state} and refuses further commands")
}

impl<T: Transport + 'static> WujiBackend<T> {
    /// Starts the cloud source (a missing camera fails here, before the hand is
    /// touched), then the hand's safety layer on `transport` (connect, limits =
    /// factory ∩ `body`'s, hold, enable), and maps the joints by name.
    pub fn start(transport: T, body: &Embodiment, mount: MountCalibration, mut cloud: Box<dyn CloudSource>, cfg: WujiConfig) -> Result<Self, RuntimeError> {
        cfg.check()?;
        cloud.start()?;
        let hand = HandBackend::start(transport, &body_limits(body), cfg.backend_config())
            .map_err(|e| RuntimeError::Config(format!("starting the Wuji hand: {e}")))?;
        Self::with_hand(hand, body, mount, cloud, cfg)
    }

    /// Wraps an already started safety layer (its rate should be 1 / `cfg.control_period_s`).
    pub fn with_hand(
        mut hand: HandBackend<T>,
        body: &Embodiment,
        mount: MountCalibration,
        cloud: Box<dyn CloudSource>,
        cfg: WujiConfig,
    ) -> Result<Self, RuntimeError> {
        cfg.check()?;
        let layout = body.model.layout.clone();
        let slot_of = match joint_map(&layout, &body.model.name, hand.joint_names()) {
            Ok(m) => m,
            Err(e) => {
                let _ = hand.stop();
                return Err(e);
            }
        };
        let base_q = match layout.base {
            BaseKind::Floating => mount.base_q().to_vec(),
            BaseKind::Fixed => Vec::new(),
        };
        let now = Instant::now();
        let period = Duration::from_secs_f64(cfg.control_period_s);
        let mut me = Self {
            hand,
            q: vec![0.0; layout.dim()],
            layout,
            body_name: body.model.name.clone(),
            mount,
            base_q,
            slot_of,
            cfg,
            period,
            cloud,
            t0: now,
            deadline: now + period,
            fault: None,
            stats: WujiStats::default(),
            warned_base: false,
        };
        me.read_q().map_err(|e| RuntimeError::Backend { during: "start".into(), error: e })?;
        Ok(me)
    }

    /// Why the hand stopped, once it has (fault or [`Self::shutdown`]).
    pub fn fault(&self) -> Option<StopReason> {
        self.fault.clone().or_else(|| self.hand.stopped())
    }
    pub fn stats(&self) -> WujiStats {
        self.stats
    }
    pub fn hand(&self) -> &HandBackend<T> {
        &self.hand
    }
    pub fn mount(&self) -> &MountCalibration {
        &self.mount
    }
    pub fn config(&self) -> &WujiConfig {
        &self.cfg
    }

    /// Disables the hand and stops the safety layer (also done on drop).
    pub fn shutdown(&mut self) -> Result<(), RuntimeError> {
        self.hand.stop().map_err(|e| RuntimeError::Backend { during: "shutdown".into(), error: sim_err(format!("stopping the Wuji hand: {e}")) })
    }

    fn stopped(&mut self, r: StopReason) -> SimError {
        let m = stopped_msg(&r);
        self.fault = Some(r);
        sim_err(m)
    }

    /// Reads the measured joints into the cached q (base = mount).
    fn read_q(&mut self) -> Result<(), SimError> {
        let s = match self.hand.read_state() {
            Ok(s) => s,
            Err(kite_wuji::BackendError::Stopped(r)) => return Err(self.stopped(r)),
            Err(e) => return Err(sim_err(format!("reading the Wuji hand's joints: {e}"))),
        };
        if let Some(r) = self.hand.stopped() {
            return Err(self.stopped(r));
        }
        self.q[..self.base_q.len()].copy_from_slice(&self.base_q);
        for (i, &slot) in self.slot_of.iter().enumerate() {
            self.q[slot] = s.positions_rad[i];
        }
        Ok(())
    }

    fn note_base(&mut self, q: &[f64]) {
        if self.layout.base != BaseKind::Floating {
            return;
        }
        let dt = (0..3).map(|k| (q[k] - self.base_q[k]).powi(2)).sum::<f64>().sqrt();
        let r_cmd = rotation_from_6d(&q[3..FLOATING_BASE_DOF]);
        let r_mount = self.mount.hand_base.rotation();
        let dr = Rotation3::from_matrix_unchecked(r_mount.matrix().transpose() * r_cmd).angle();
        let dr = if dr.is_finite() { dr } else { std::f64::consts::PI };
        self.stats.max_base_deviation_m = self.stats.max_base_deviation_m.max(dt);
        self.stats.max_base_deviation_rad = self.stats.max_base_deviation_rad.max(dr);
        if !self.warned_base && (dt > BASE_DEVIATION_WARN_M || dr > BASE_DEVIATION_WARN_RAD) {
            self.warned_base = true;
            tracing::warn!(
                "the decoder commands the Wuji base {dt:.3} m / {dr:.3} rad away from the mount; the base is not driven (the arm is not KITE's), only the joints are"
            );
        }
    }
}

impl<T: Transport + 'static> Backend for WujiBackend<T> {
    fn layout(&self) -> &ConfigLayout {
        &self.layout
    }

    fn control_period_s(&self) -> f64 {
        self.cfg.control_period_s
    }

    /// The seed is not used (the object is placed by hand); with `home_on_reset`
    /// the hand is driven to its home pose at the velocity limit first.
    fn reset(&mut self, _seed: u64) -> crate::sim::Result<()> {
        if let Some(r) = self.fault() {
            return Err(sim_err(stopped_msg(&r)));
        }
        if self.cfg.home_on_reset {
            match self.hand.home(Duration::from_secs_f64(self.cfg.home_timeout_s)) {
                Ok(h) if h.reached => {}
                Ok(h) => {
                    return Err(sim_err(format!(
                        "the Wuji hand did not reach its home pose within {} s (largest joint error {:.3} rad); check for obstructions",
                        self.cfg.home_timeout_s, h.max_error_rad
                    )))
                }
                Err(kite_wuji::BackendError::Stopped(r)) => return Err(self.stopped(r)),
                Err(e) => return Err(sim_err(format!("homing the Wuji hand: {e}"))),
            }
        } else if let SafetyOutcome::Stopped(r) = self.hand.hold() {
            return Err(self.stopped(r));
        }
        self.read_q()?;
        self.t0 = Instant::now();
        self.deadline = self.t0 + self.period;
        Ok(())
    }

    fn q(&self) -> Vec<f64> {
        self.q.clone()
    }

    /// The base part is dropped (see the module docs); the joints go through the
    /// safety layer. A wrong length or a non-finite value is an error and is not
    /// sent (the hand holds its last safe target).
    fn command(&mut self, q_target: &[f64]) -> crate::sim::Result<()> {
        let dim = self.layout.dim();
        let bad = if q_target.len() != dim {
            Some(format!("a configuration has {dim} values, got {}", q_target.len()))
        } else {
            q_target
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| format!("configuration value {i} (`{}`) is {}; expected a finite number", self.layout.slots[i].name, q_target[i]))
        };
        if let Some(m) = bad {
            if let SafetyOutcome::Stopped(r) = self.hand.hold() {
                return Err(self.stopped(r));
            }
            return Err(sim_err(format!("body `{}`: {m}; not sent, the hand holds", self.body_name)));
        }
        self.note_base(q_target);
        let mut joints = [0.0; JOINT_COUNT];
        for (i, &slot) in self.slot_of.iter().enumerate() {
            joints[i] = q_target[slot];
        }
        match self.hand.command(&joints) {
            SafetyOutcome::Applied { unacknowledged, .. } => {
                self.stats.applied += 1;
                self.stats.max_unacknowledged = self.stats.max_unacknowledged.max(unacknowledged);
            }
            SafetyOutcome::Held(reason) => {
                self.stats.held += 1;
                tracing::debug!("Wuji safety layer held: {reason:?}");
            }
            SafetyOutcome::Stopped(r) => return Err(self.stopped(r)),
        }
        Ok(())
    }

    fn step(&mut self) -> crate::sim::Result<()> {
        let now = Instant::now();
        if now > self.deadline {
            self.stats.missed_deadlines += 1;
            self.stats.max_late_s = self.stats.max_late_s.max((now - self.deadline).as_secs_f64());
            self.deadline = now;
        } else {
            wait_until(self.deadline);
        }
        self.deadline += self.period;
        self.stats.steps += 1;
        self.read_q()
    }

    fn observe(&mut self) -> crate::sim::Result<Observation> {
        let raw = self.cloud.capture().map_err(|e| sim_err(format!("{}: {e}", self.cloud.describe())))?;
        if raw.is_empty() {
            return Err(sim_err(format!("{}: no object points (occluded, out of view, or filtered away)", self.cloud.describe())));
        }
        if raw.iter().flatten().any(|v| !v.is_finite()) {
            return Err(sim_err(format!("{}: a point is not finite", self.cloud.describe())));
        }
        let world: Vec<[f64; 3]> = raw.iter().map(|p| self.mount.camera.apply(p)).collect();
        Ok(Observation { time_s: self.t0.elapsed().as_secs_f64(), points: farthest_point_sample(&world, self.cfg.points) })
    }
}
