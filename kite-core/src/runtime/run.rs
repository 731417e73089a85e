//! Runs of the closed loop: episodes over any [`Backend`] with success detection
//! (where the backend knows the object's state) and MCAP recording
//! ([`run_backend`]), and `kite run` as one library call ([`run_command`]).
//!
//! MCAP layout (JSON messages with JSON-schema schemas; Foxglove opens them), in
//! the style of the scripted demonstrations (`sim::demos`):
//! - `/object/points` (`foxglove.PointCloud`, frame `world`): the observation of each step;
//! - `/runtime/step` (`kite.RuntimeStep`): measured q_t, the command sent, z_t, and
//!   why a step held (`held`, null otherwise); the layout's slot names on step 0;
//! - `/object/state` (`kite.ObjectState`): object pose and key/pump joints after each
//!   step, where the backend knows them (simulation);
//! - `/episode` (`kite.RuntimeEpisode`): per episode: seed, steps, why it stopped,
//!   holds, success (null where unknown, e.g. on hardware) and the error that
//!   ended it, if any (the recording is finished and kept when a run fails).
//!
//! Time: episode `e`, step `k` is logged at `(e * (max_steps + 1) + k) * control_period_s`
//! (a deterministic timeline; on hardware the measured time is the message's `time_s`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;

use super::press::PressSettings;
use super::wuji::{CloudSource, FileCloud, MountCalibration, NoCamera, PoseSpec, WujiBackend, WujiConfig, WujiStats};
use super::{Decoder, EpisodeHooks, FixedIntent, IntentSource, RuntimeError, StepRecord, StopCause};
use crate::embodiment::Embodiment;
use crate::plugin::loader::Plugin;
use crate::sim::demos::episode_seed;
use crate::sim::success::SuccessDetector;
use crate::sim::{Backend, MujocoBackend, Observation, Task};
use crate::viz::mcap::McapWriter;

/// Decision steps per episode when neither `--max-steps` nor a task gives them (appendix B.1: 120).
pub const DEFAULT_MAX_STEPS: usize = 120;
/// The Wuji body `kite run --backend wuji` drives by default.
pub const DEFAULT_WUJI_BODY: &str = "embodiments/wuji.yaml";

const STEP_SCHEMA: &str = r#"{"title":"kite.RuntimeStep","type":"object","properties":{"episode":{"type":"integer"},"step":{"type":"integer"},"time_s":{"type":"number"},"q":{"type":"array","items":{"type":"number"}},"q_command":{"type":"array","items":{"type":"number"}},"z":{"type":"array","items":{"type":"number"}},"held":{"type":["string","null"]},"slot_names":{"type":"array","items":{"type":"string"}}},"required":["episode","step","time_s","q","q_command","z"]}"#;
const OBJECT_STATE_SCHEMA: &str = r#"{"title":"kite.ObjectState","type":"object","properties":{"episode":{"type":"integer"},"step":{"type":"integer"},"time_s":{"type":"number"},"pos_m":{"type":"array","items":{"type":"number"}},"quat_wxyz":{"type":"array","items":{"type":"number"}},"joints_m":{"type":"object","additionalProperties":{"type":"number"}}},"required":["episode","step","pos_m","quat_wxyz"]}"#;
const EPISODE_SCHEMA: &str = r#"{"title":"kite.RuntimeEpisode","type":"object","properties":{"backend":{"type":"string"},"task":{"type":["string","null"]},"source":{"type":"string"},"episode":{"type":"integer"},"seed":{"type":"integer"},"steps":{"type":"integer"},"stopped":{"type":["string","null"]},"holds":{"type":"integer"},"success":{"type":["boolean","null"]},"error":{"type":["string","null"]}},"required":["backend","source","episode","seed","steps"]}"#;

fn rec_err(e: crate::viz::VizError) -> RuntimeError {
    RuntimeError::Callback(format!("recording: {e}"))
}

/// Settings of [`run_backend`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    pub episodes: usize,
    /// Episode `i` runs with seed `sim::demos::episode_seed(seed, i)` (as the demonstrations).
    pub seed: u64,
    pub max_steps: usize,
    /// Record every step to this MCAP file.
    pub record: Option<PathBuf>,
    /// Name of the backend in recordings (`mujoco`, `wuji`).
    pub backend_name: String,
}

/// One episode of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    pub episode: usize,
    pub seed: u64,
    pub steps: usize,
    /// Why it stopped (a success detected is `Callback`).
    pub stopped: StopCause,
    pub holds: usize,
    /// `None` where the backend does not know the object's state (hardware) or no task was given.
    pub success: Option<bool>,
}

/// What [`run_backend`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    pub episodes: Vec<EpisodeSummary>,
    pub wall_s: f64,
    /// The Wuji backend's counters (deadlines, safety holds, base deviation), when it ran.
    pub wuji: Option<WujiStats>,
}

impl RunReport {
    /// Episodes with a known outcome, and the successful ones among them.
    pub fn successes(&self) -> (usize, usize) {
        let known: Vec<bool> = self.episodes.iter().filter_map(|e| e.success).collect();
        (known.len(), known.iter().filter(|s| **s).count())
    }
}

/// The per-episode hooks of [`run_backend`]: success detection and recording.
struct Hooks<'a> {
    task: Option<&'a Task>,
    writer: Option<&'a mut McapWriter>,
    detector: Option<SuccessDetector>,
    episode: usize,
    stride: usize,
    period: f64,
    slot_names: Vec<String>,
}

impl Hooks<'_> {
    fn t_ns(&self, k: usize) -> u64 {
        (((self.episode * self.stride + k) as f64) * self.period * 1e9).round() as u64
    }
}

impl EpisodeHooks for Hooks<'_> {
    fn on_reset(&mut self, backend: &mut dyn Backend) -> Result<(), RuntimeError> {
        self.detector = match (self.task, backend.object_state()) {
            (Some(task), Some(state)) => Some(SuccessDetector::new(task, &state)),
            _ => None,
        };
        Ok(())
    }

    fn on_step(&mut self, backend: &mut dyn Backend, obs: &Observation, rec: &StepRecord) -> Result<bool, RuntimeError> {
        let state = if self.detector.is_some() || self.writer.is_some() { backend.object_state() } else { None };
        let done = match (&mut self.detector, &state) {
            (Some(d), Some(s)) => d.update(s),
            _ => false,
        };
        let t = self.t_ns(rec.step);
        let (e, names) = (self.episode, &self.slot_names);
        if let Some(w) = self.writer.as_deref_mut() {
            let pts: Vec<[f32; 3]> = obs.points.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect();
            w.point_cloud("/object/points", t, "world", &pts, None).map_err(rec_err)?;
            let mut msg = json!({
                "episode": e, "step": rec.step, "time_s": rec.time_s, "q": rec.q, "q_command": rec.q_command, "z": rec.z,
                "held": rec.held.as_ref().map(|h| h.to_string()),
            });
            if rec.step == 0 {
                msg["slot_names"] = json!(names);
            }
            w.json("/runtime/step", "kite.RuntimeStep", STEP_SCHEMA, t, &msg).map_err(rec_err)?;
            if let Some(s) = &state {
                let joints: serde_json::Map<String, serde_json::Value> = s.joints_m.iter().map(|(n, v)| (n.clone(), json!(v))).collect();
                let msg = json!({"episode": e, "step": rec.step, "time_s": rec.time_s, "pos_m": s.pos_m, "quat_wxyz": s.quat_wxyz, "joints_m": joints});
                w.json("/object/state", "kite.ObjectState", OBJECT_STATE_SCHEMA, t, &msg).map_err(rec_err)?;
            }
        }
        // Appendix B.1's task termination: an episode ends when its detector fires.
        Ok(!done)
    }
}

/// Runs `opts.episodes` episodes of the closed loop on `backend`. With a `task`
/// and a backend that knows the object's state, each episode has the task's
/// success detector and ends when it fires. `progress` is called after every
/// episode. A failing episode ends the run with its error (the recording, if
/// any, is finished first, its `/episode` message naming the error).
pub fn run_backend(
    backend: &mut dyn Backend,
    source: &mut dyn IntentSource,
    decoder: &dyn Decoder,
    task: Option<&Task>,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&EpisodeSummary),
) -> Result<RunReport, RuntimeError> {
    run_backend_filtered(backend, source, decoder, None, task, opts, progress)
}

/// [`run_backend`] with a [`super::CommandFilter`] (e.g. the press) after the decoder.
pub fn run_backend_filtered(
    backend: &mut dyn Backend,
    source: &mut dyn IntentSource,
    decoder: &dyn Decoder,
    filter: Option<&dyn super::CommandFilter>,
    task: Option<&Task>,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&EpisodeSummary),
) -> Result<RunReport, RuntimeError> {
    super::check_dimensions(backend, source, decoder)?;
    let start = Instant::now();
    let mut writer = match &opts.record {
        Some(p) => Some(McapWriter::create(p).map_err(rec_err)?),
        None => None,
    };
    let slot_names: Vec<String> = backend.layout().slots.iter().map(|s| s.name.clone()).collect();
    let source_name = source.describe();
    let task_name = task.map(|t| t.name().to_string());
    let period = backend.control_period_s();
    let mut episodes = Vec::with_capacity(opts.episodes);
    let mut failure = None;
    for e in 0..opts.episodes {
        let seed = episode_seed(opts.seed, e);
        let mut hooks = Hooks { task, writer: writer.as_mut(), detector: None, episode: e, stride: opts.max_steps + 1, period, slot_names: slot_names.clone() };
        let result = super::run_episode_filtered(backend, source, decoder, filter, seed, opts.max_steps, &mut hooks);
        let success = hooks.detector.as_ref().map(|d| d.succeeded());
        let (summary, error) = match result {
            Ok(out) => (EpisodeSummary { episode: e, seed, steps: out.steps, stopped: out.stopped, holds: out.holds, success }, None),
            Err(err) => (EpisodeSummary { episode: e, seed, steps: 0, stopped: StopCause::Callback, holds: 0, success }, Some(err)),
        };
        if let Some(w) = writer.as_mut() {
            let t = (((e * (opts.max_steps + 1) + summary.steps) as f64) * period * 1e9).round() as u64;
            let msg = json!({
                "backend": opts.backend_name, "task": task_name, "source": source_name, "episode": e, "seed": seed,
                "steps": summary.steps, "stopped": error.is_none().then(|| summary.stopped.name()), "holds": summary.holds,
                "success": summary.success, "error": error.as_ref().map(|x| x.to_string()),
            });
            w.json("/episode", "kite.RuntimeEpisode", EPISODE_SCHEMA, t, &msg).map_err(rec_err)?;
        }
        if let Some(err) = error {
            failure = Some(RuntimeError::Episode { episode: e, seed, source: Box::new(err) });
            break;
        }
        progress(&summary);
        episodes.push(summary);
    }
    if let Some(w) = writer {
        w.finish().map_err(rec_err)?;
    }
    if let Some(err) = failure {
        return Err(err);
    }
    Ok(RunReport { episodes, wall_s: start.elapsed().as_secs_f64(), wuji: None })
}

/// Which backend `kite run` drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendKind {
    Mujoco,
    Wuji,
}

impl BackendKind {
    pub fn name(&self) -> &'static str {
        match self {
            BackendKind::Mujoco => "mujoco",
            BackendKind::Wuji => "wuji",
        }
    }
}

/// Where `kite run`'s intents come from.
#[derive(Debug, Clone, PartialEq)]
pub enum IntentSpec {
    /// A trained policy checkpoint (`--policy`, from `kite retarget-policy`) and the
    /// latent checkpoint (`--latent`) it must belong to.
    Policy { policy: PathBuf, latent: PathBuf },
    /// Recorded oracle intent labels (`--intents`): the paper's Oracle Intent ablation.
    Intents(PathBuf),
    /// Development: the zero intent at every step (`--dev-zero-intent`, hidden):
    /// exercises the loop, the backend and the recording without a policy.
    DevZero,
}

/// The intent source for `spec`, for a decoder with latent dimension `z_dim`
/// and episodes of at most `max_steps`. A labels file (`kite label`) becomes a
/// [`super::LabelIntents`] (episode seeds select the labelled episodes, so run
/// with the demonstrations' `--seed`); a policy implements [`IntentSource`] (its
/// `reset` starts an episode, `next` maps the observation to z_t, and `z_dim`
/// announces its latent dimension so that a mismatch is refused before the first step).
pub fn intent_source_from_args(spec: &IntentSpec, z_dim: usize, max_steps: usize) -> Result<Box<dyn IntentSource>, RuntimeError> {
    match spec {
        IntentSpec::Policy { policy, latent } => {
            let src = super::policy::PolicyIntents::load(policy, latent)?;
            if src.z_dim() != Some(z_dim) {
                return Err(RuntimeError::Dimension(format!(
                    "--policy {}: intents of dim {:?}, the plugin's latent space has {z_dim}",
                    policy.display(),
                    src.z_dim()
                )));
            }
            Ok(Box::new(src))
        }
        IntentSpec::Intents(p) => {
            let labels = crate::contact::labels::Labels::load(p).map_err(|e| RuntimeError::Config(e.to_string()))?;
            if labels.meta.z_dim != z_dim {
                return Err(RuntimeError::Dimension(format!(
                    "--intents {}: intents of dim {}, the plugin's latent space has {z_dim}",
                    p.display(),
                    labels.meta.z_dim
                )));
            }
            Ok(Box::new(super::LabelIntents::new(p.display().to_string(), labels)?))
        }
        IntentSpec::DevZero => Ok(Box::new(FixedIntent { z: vec![0.0; z_dim], steps: max_steps })),
    }
}

/// Everything `kite run` takes.
#[derive(Debug, Clone, PartialEq)]
pub struct RunArgs {
    pub backend: BackendKind,
    /// The decoder plugin (`kite onboard`'s output) of the driven body.
    pub plugin: PathBuf,
    /// The task file: required for MuJoCo (the scene); for Wuji it gives the control
    /// period, the point count and, without a calibration, the mount pose.
    pub task: Option<PathBuf>,
    pub episodes: usize,
    pub seed: u64,
    /// Default: the task's `max_steps`, else [`DEFAULT_MAX_STEPS`].
    pub max_steps: Option<usize>,
    pub record: Option<PathBuf>,
    pub intents: IntentSpec,
    /// Wuji: the simulated device instead of USB.
    pub fake: bool,
    /// Wuji: the USB serial number of the hand.
    pub serial: Option<String>,
    /// Wuji: the body YAML (default [`DEFAULT_WUJI_BODY`]).
    pub body: Option<PathBuf>,
    /// Wuji: the deployment calibration YAML ([`MountCalibration`]).
    pub calibration: Option<PathBuf>,
    /// Wuji: a recorded object-only cloud standing in for the camera ([`FileCloud`]).
    pub cloud: Option<PathBuf>,
    /// Decoder applications per control step ([`super::IteratedDecoder`]; 1 = the paper's).
    pub decoder_iterations: usize,
    /// The press after the decoder ([`super::press`]).
    pub press: PressSettings,
    /// Which plugins may be loaded ([`crate::plugin::trust`]).
    pub trust: crate::plugin::trust::TrustPolicy,
}

/// What the press stage of `kite run` needs: the driven body and its template
/// (loaded only when the press is on) and the plugin's latent-space settings.
struct Press {
    body: Embodiment,
    template: Option<crate::geometry::Template>,
    config: crate::latent::model::ModelConfig,
    settings: PressSettings,
}

impl Press {
    fn new(body: &Embodiment, plugin: &Plugin, settings: PressSettings) -> Result<Press, RuntimeError> {
        settings.check().map_err(|e| RuntimeError::Config(format!("--press-mm / --press-activity-mm / --land-mm: {e}")))?;
        let template = if settings.is_on() {
            Some(
                crate::geometry::Template::load_or_build(body, &crate::geometry::default_cache_dir())
                    .map_err(|e| RuntimeError::Config(format!("the press needs {}'s template: {e}", body.model.name)))?
                    .0,
            )
        } else {
            None
        };
        let press = Press { body: body.clone(), template, config: plugin.meta().model.clone(), settings };
        press.filter()?;
        Ok(press)
    }
    /// The stage (None when the press is off); its settings were checked in [`Press::new`].
    fn filter(&self) -> Result<Option<super::press::ContactPress<'_>>, RuntimeError> {
        let Some(template) = &self.template else { return Ok(None) };
        super::press::ContactPress::from_anchors(&self.body.model, template, self.settings, &self.config)
            .map(Some)
            .map_err(|e| RuntimeError::Config(format!("{}: {e}", self.body.model.name)))
    }
}

/// `kite run`: loads the plugin, builds the backend and the intent source, runs
/// the episodes (see [`run_backend`]).
pub fn run_command(args: &RunArgs, progress: &mut dyn FnMut(&EpisodeSummary)) -> Result<RunReport, RuntimeError> {
    if args.episodes == 0 {
        return Err(RuntimeError::Config("--episodes 0: expected at least one episode".into()));
    }
    let plugin = Plugin::load(&args.plugin, &args.trust)?;
    let task = match &args.task {
        Some(p) => Some(Task::load(p).map_err(|e| RuntimeError::Config(e.to_string()))?),
        None => None,
    };
    let max_steps = args.max_steps.or(task.as_ref().map(|t| t.spec.max_steps)).unwrap_or(DEFAULT_MAX_STEPS);
    let mut source = intent_source_from_args(&args.intents, Decoder::z_dim(&plugin), max_steps)?;
    if args.decoder_iterations == 0 {
        return Err(RuntimeError::Config("--decoder-iterations 0: expected at least 1".into()));
    }
    let decoder = super::IteratedDecoder { inner: &plugin, iterations: args.decoder_iterations };
    let opts = RunOptions { episodes: args.episodes, seed: args.seed, max_steps, record: args.record.clone(), backend_name: args.backend.name().into() };
    match args.backend {
        BackendKind::Mujoco => {
            let task = task.as_ref().ok_or_else(|| RuntimeError::Config("--backend mujoco needs --task (a task file, e.g. tasks/cube_pick.yaml)".into()))?;
            let body = &plugin.meta().body;
            let mut env =
                MujocoBackend::new(task, body).map_err(|e| RuntimeError::Config(format!("the plugin's body `{body}` in task `{}`: {e}", task.name())))?;
            plugin.expect_body(&env.body)?;
            let press = Press::new(&env.body, &plugin, args.press)?;
            let filter = press.filter()?;
            // Bound to a name: the filter borrows `press`, which a tail expression's temporaries would outlive.
            #[allow(clippy::let_and_return)]
            let report = run_backend_filtered(&mut env, source.as_mut(), &decoder, filter.as_ref().and_then(|p| p.as_filter()), Some(task), &opts, progress);
            report
        }
        BackendKind::Wuji => {
            let body_path = args.body.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_WUJI_BODY));
            let body = Embodiment::load(&body_path).map_err(|e| RuntimeError::Config(e.to_string()))?;
            plugin.expect_body(&body)?;
            let press = Press::new(&body, &plugin, args.press)?;
            let mount = wuji_mount(args.calibration.as_deref(), task.as_ref(), &body)?;
            let mut cloud: Box<dyn CloudSource> = match &args.cloud {
                Some(p) => Box::new(FileCloud::load(p)?),
                None => Box::new(NoCamera),
            };
            // A missing camera fails before the USB device is opened.
            cloud.start()?;
            let mut cfg = WujiConfig::default();
            if let Some(t) = &task {
                cfg.control_period_s = t.spec.control_period_s;
                cfg.points = t.spec.cameras.points;
            }
            if args.fake {
                let fake = kite_wuji::FakeHand::new(kite_wuji::FakeConfig::default());
                let mut hand = WujiBackend::start(fake.transport(), &body, mount, cloud, cfg)?;
                run_wuji(&mut hand, source.as_mut(), &decoder, &press, task.as_ref(), &opts, progress)
            } else {
                let t = kite_wuji::usb::UsbTransport::open(&kite_wuji::usb::UsbFilter { serial: args.serial.clone(), ..Default::default() }).map_err(|e| {
                    RuntimeError::Config(format!(
                        "opening the Wuji hand over USB: {e} (udev rule and first run: docs/wuji-hardware.md; --fake for the simulated hand)"
                    ))
                })?;
                let mut hand = WujiBackend::start(t, &body, mount, cloud, cfg)?;
                run_wuji(&mut hand, source.as_mut(), &decoder, &press, task.as_ref(), &opts, progress)
            }
        }
    }
}

/// Runs on the hand, then disables it whatever happened (a fault keeps its error).
#[allow(clippy::too_many_arguments)]
fn run_wuji<T: kite_wuji::Transport>(
    hand: &mut WujiBackend<T>,
    source: &mut dyn IntentSource,
    decoder: &dyn Decoder,
    press: &Press,
    task: Option<&Task>,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&EpisodeSummary),
) -> Result<RunReport, RuntimeError> {
    // Checked in Press::new; should it fail here, the hand is disabled before the error returns.
    let filter = match press.filter() {
        Ok(f) => f,
        Err(e) => {
            let _ = hand.shutdown();
            return Err(e);
        }
    };
    let result = run_backend_filtered(hand, source, decoder, filter.as_ref().and_then(|p| p.as_filter()), task, opts, progress);
    let stats = hand.stats();
    let stop = if hand.fault().is_none() { hand.shutdown() } else { Ok(()) };
    let mut report = result?;
    stop?;
    report.wuji = Some(stats);
    Ok(report)
}

/// The hand's mounting pose: the calibration file, else the task's initial pose of the body.
pub fn wuji_mount(calibration: Option<&Path>, task: Option<&Task>, body: &Embodiment) -> Result<MountCalibration, RuntimeError> {
    if let Some(p) = calibration {
        return MountCalibration::load(p);
    }
    let Some(task) = task else {
        return Err(RuntimeError::Config(
            "--backend wuji needs the hand's mounting pose: --calibration FILE (docs/wuji-hardware.md), or --task T to use the task's initial pose of the body"
                .into(),
        ));
    };
    let init = task.spec.bodies.get(&body.model.name).ok_or_else(|| {
        RuntimeError::Config(format!("{}: field `bodies`: no initial pose for body `{}`; pass --calibration FILE", task.path.display(), body.model.name))
    })?;
    tracing::warn!(
        "no --calibration: the hand base is assumed at task `{}`'s initial pose {:?} m, rpy {:?} rad, and the clouds in the world frame",
        task.name(),
        init.base_xyz_m,
        init.base_rpy_rad
    );
    Ok(MountCalibration::at(PoseSpec { xyz_m: init.base_xyz_m, rpy_rad: init.base_rpy_rad }))
}
