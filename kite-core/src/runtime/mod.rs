//! Stage: runtime. The closed loop of DESIGN.md ("Runtime") and paper Sec. 4.5:
//!
//! ```text
//! observation --> pi (an IntentSource) --> z_t --> g^e(z_t, q_t) (a Decoder) --> q_{t+1} --> backend
//! ```
//!
//! shared by every [`Backend`]: [`crate::sim::MujocoBackend`] and the physical
//! Wuji hand ([`wuji::WujiBackend`]).
//!
//! - [`run_episode`]: one episode of the loop, with an `on_step` callback (success
//!   detection, recording, early stop);
//! - [`IntentSource`]: where the intents come from (a policy, recorded oracle
//!   labels, or a fixed intent, [`FixedIntent`]);
//! - [`Decoder`]: a body's decoder, implemented for the in-process
//!   [`RuntimeDecoder`] and for a loaded plugin file ([`Plugin`]);
//! - [`run`]: episodes, success and MCAP recording over any backend (`kite run`);
//! - [`wuji`]: the physical Wuji hand as a [`Backend`].
//!
//! Safety in the loop itself (the hardware safety layer guards again): a command
//! with a non-finite value, an intent with a non-finite value, or a decoder
//! error is never sent; the loop re-sends the last command instead ("hold") and
//! counts it. [`MAX_CONSECUTIVE_HOLDS`] holds in a row end the episode with
//! [`RuntimeError::Stalled`]: a decoder that keeps failing is an error, not a
//! quietly frozen body.
//!
//! Units and frames are the backend's ([`Backend`]): configurations in the body's
//! layout (floating base: world translation in metres, 6D rotation; then joints
//! in radians or metres), time in seconds since reset.

pub mod policy;
pub mod press;
pub mod run;
pub mod wuji;

use crate::contact::labels::{LabeledEpisode, Labels};
use crate::plugin::loader::Plugin;
use crate::plugin::runtime::RuntimeDecoder;
use crate::plugin::PluginError;
use crate::sim::{Backend, Observation, SimError};

/// Holds in a row after which [`run_episode`] gives up ([`RuntimeError::Stalled`]).
/// At the tasks' 50 ms control period this is half a second of holding.
pub const MAX_CONSECUTIVE_HOLDS: usize = 10;

/// Decoder applications per control step by default ([`IteratedDecoder`]).
pub use crate::latent::eval::DEFAULT_DECODER_ITERATIONS;

/// Errors of the runtime. Each names the step, the part (source, decoder,
/// backend) and what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The parts do not fit together (decoder vs backend, source vs decoder).
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// Bad configuration (arguments, calibration files, missing devices).
    #[error("{0}")]
    Config(String),
    /// The backend failed (simulation diverged, hand fault, camera error).
    #[error("backend, {during}: {error}")]
    Backend { during: String, error: SimError },
    /// The intent source failed.
    #[error("intent source, step {step}: {message}")]
    Source { step: usize, message: String },
    /// The decoder failed (outside the loop's hold-and-count handling).
    #[error("decoder: {0}")]
    Decoder(String),
    /// [`MAX_CONSECUTIVE_HOLDS`] steps in a row had nothing safe to command.
    #[error("no valid command for {holds} consecutive steps (steps {first}..={last}); last cause: {cause}")]
    Stalled { holds: usize, first: usize, last: usize, cause: HoldCause },
    /// The `on_step` callback or the recorder failed.
    #[error("{0}")]
    Callback(String),
    #[error(transparent)]
    Plugin(#[from] PluginError),
    /// An episode of a run failed (see [`run::run_backend`]).
    #[error("episode {episode} (seed {seed}): {source}")]
    Episode { episode: usize, seed: u64, source: Box<RuntimeError> },
}

impl RuntimeError {
    fn backend(during: impl Into<String>) -> impl FnOnce(SimError) -> RuntimeError {
        let during = during.into();
        move |error| RuntimeError::Backend { during, error }
    }
}

/// Where the intents come from: a policy (pi), or recorded oracle labels.
pub trait IntentSource {
    /// Starts an episode (the same seed the backend was reset with).
    fn reset(&mut self, episode_seed: u64) -> Result<(), RuntimeError>;
    /// z_t for decision step `step` given the current observation; Ok(None) = the
    /// source has no more intents (the episode ends).
    fn next(&mut self, obs: &Observation, step: usize) -> Result<Option<Vec<f32>>, RuntimeError>;
    /// dim(Z) of the intents, when the source knows it (checked against the decoder
    /// before the episode starts; every intent's length is checked anyway).
    fn z_dim(&self) -> Option<usize> {
        None
    }
    /// A short description for logs and recordings (e.g. `policy ckpt/`, `labels file.json`).
    fn describe(&self) -> String {
        "intent source".into()
    }
}

/// The target body's decoder g^e(z, q_t) -> q_{t+1}.
pub trait Decoder {
    /// Length of q (the body's configuration layout).
    fn dof(&self) -> usize;
    /// dim(Z).
    fn z_dim(&self) -> usize;
    /// q_{t+1} = g(z, q_t) in the body's layout. May return non-finite values:
    /// the loop does not command them.
    fn decode(&self, z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError>;
}

impl Decoder for RuntimeDecoder {
    fn dof(&self) -> usize {
        RuntimeDecoder::dof(self)
    }
    fn z_dim(&self) -> usize {
        RuntimeDecoder::z_dim(self)
    }
    fn decode(&self, z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        RuntimeDecoder::decode(self, z, q).map_err(|e| RuntimeError::Decoder(e.to_string()))
    }
}

impl Decoder for Plugin {
    fn dof(&self) -> usize {
        self.info.dof as usize
    }
    fn z_dim(&self) -> usize {
        self.info.z_dim as usize
    }
    fn decode(&self, z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        Plugin::decode(self, z, q).map_err(|e| RuntimeError::Decoder(e.to_string()))
    }
}

/// Why a step held the last command instead of sending a new one.
#[derive(Debug, Clone, PartialEq)]
pub enum HoldCause {
    /// The intent had a non-finite value at this index.
    NonFiniteIntent { index: usize },
    /// The decoded command had a non-finite value in this slot.
    NonFiniteCommand { slot: usize },
    /// The decoder returned an error (message).
    DecoderError(String),
}

impl std::fmt::Display for HoldCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HoldCause::NonFiniteIntent { index } => write!(f, "intent value {index} is not finite"),
            HoldCause::NonFiniteCommand { slot } => write!(f, "decoded command slot {slot} is not finite"),
            HoldCause::DecoderError(m) => write!(f, "decoder error: {m}"),
        }
    }
}

/// One decision step of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    pub step: usize,
    /// Backend time of the observation and of `q` (seconds since reset).
    pub time_s: f64,
    /// Measured configuration q_t (before the command).
    pub q: Vec<f64>,
    /// What was sent to the backend (the decoded q_{t+1}, or the held last command).
    pub q_command: Vec<f64>,
    /// The intent z_t.
    pub z: Vec<f32>,
    /// `Some` when this step held the last command instead of a new one.
    pub held: Option<HoldCause>,
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCause {
    /// The intent source returned `None`.
    SourceExhausted,
    /// `max_steps` decision steps were run.
    MaxSteps,
    /// `on_step` returned false (e.g. success detected).
    Callback,
}

impl StopCause {
    pub fn name(&self) -> &'static str {
        match self {
            StopCause::SourceExhausted => "source_exhausted",
            StopCause::MaxSteps => "max_steps",
            StopCause::Callback => "callback",
        }
    }
}

/// What [`run_episode`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeOutcome {
    /// Decision steps run (commands sent, including holds).
    pub steps: usize,
    pub records: Vec<StepRecord>,
    pub stopped: StopCause,
    /// Steps that held the last command (non-finite intent or command, decoder error).
    pub holds: usize,
}

/// Checks that `decoder` fits `backend` (and `source`, when it knows its dim(Z)).
pub fn check_dimensions(backend: &dyn Backend, source: &dyn IntentSource, decoder: &dyn Decoder) -> Result<(), RuntimeError> {
    let dim = backend.layout().dim();
    if decoder.dof() != dim {
        return Err(RuntimeError::Dimension(format!(
            "the decoder's body has {} configuration slots, the backend's body has {dim}; use the plugin emitted for the driven body",
            decoder.dof()
        )));
    }
    if let Some(z) = source.z_dim() {
        if z != decoder.z_dim() {
            return Err(RuntimeError::Dimension(format!(
                "{} produces intents of dimension {z}, the decoder's latent space has {}; the policy and the plugin must come from the same latent space",
                source.describe(),
                decoder.z_dim()
            )));
        }
    }
    Ok(())
}

/// Hooks of [`run_episode_with`]: called at reset and after every step.
pub trait EpisodeHooks {
    /// After the backend and the source were reset, before the first step.
    fn on_reset(&mut self, _backend: &mut dyn Backend) -> Result<(), RuntimeError> {
        Ok(())
    }
    /// After step `rec.step` (the backend already advanced), with the observation
    /// the step's intent was computed from. Returns false to stop the episode.
    fn on_step(&mut self, backend: &mut dyn Backend, obs: &Observation, rec: &StepRecord) -> Result<bool, RuntimeError>;
}

/// A last stage between the decoder and the backend: it sees the step's intent,
/// observation and measured configuration and may change the decoded command
/// (for example [`press::ContactPress`]). A returned command with a non-finite
/// value is not sent (the loop holds, as for the decoder's own output).
pub trait CommandFilter {
    /// A new episode begins (forget what earlier steps chose).
    fn reset(&self) {}
    fn filter(&self, z: &[f32], obs: &Observation, q_measured: &[f64], command: Vec<f64>) -> Vec<f64>;
}

struct StepFn<'a>(&'a mut dyn FnMut(&mut dyn Backend, &StepRecord) -> Result<bool, RuntimeError>);

impl EpisodeHooks for StepFn<'_> {
    fn on_step(&mut self, backend: &mut dyn Backend, _obs: &Observation, rec: &StepRecord) -> Result<bool, RuntimeError> {
        (self.0)(backend, rec)
    }
}

/// One episode of the closed loop: reset the backend and the source with
/// `episode_seed`, then for each decision step `t < max_steps`:
/// observation -> intent z_t -> decode(z_t, measured q_t) -> command -> step.
///
/// A non-finite intent, a decoded command with a non-finite value or a decoder
/// error is not commanded: the last command is re-sent (a hold; counted, and
/// marked in the step's record). The first last command is the measured
/// configuration after reset. [`MAX_CONSECUTIVE_HOLDS`] holds in a row are an
/// error. An intent of the wrong length or a command of the wrong length is a
/// [`RuntimeError::Dimension`].
///
/// `on_step` is called after each step with the backend (already advanced) and
/// the step's record; it returns false to stop the episode.
pub fn run_episode(
    backend: &mut dyn Backend,
    source: &mut dyn IntentSource,
    decoder: &dyn Decoder,
    episode_seed: u64,
    max_steps: usize,
    on_step: &mut dyn FnMut(&mut dyn Backend, &StepRecord) -> Result<bool, RuntimeError>,
) -> Result<EpisodeOutcome, RuntimeError> {
    run_episode_with(backend, source, decoder, episode_seed, max_steps, &mut StepFn(on_step))
}

/// [`run_episode`] with [`EpisodeHooks`] (a reset hook, and the observation in the step hook).
pub fn run_episode_with(
    backend: &mut dyn Backend,
    source: &mut dyn IntentSource,
    decoder: &dyn Decoder,
    episode_seed: u64,
    max_steps: usize,
    hooks: &mut dyn EpisodeHooks,
) -> Result<EpisodeOutcome, RuntimeError> {
    run_episode_filtered(backend, source, decoder, None, episode_seed, max_steps, hooks)
}

/// [`run_episode_with`] with a [`CommandFilter`] applied to every decoded command before it is checked and sent.
pub fn run_episode_filtered(
    backend: &mut dyn Backend,
    source: &mut dyn IntentSource,
    decoder: &dyn Decoder,
    filter: Option<&dyn CommandFilter>,
    episode_seed: u64,
    max_steps: usize,
    hooks: &mut dyn EpisodeHooks,
) -> Result<EpisodeOutcome, RuntimeError> {
    check_dimensions(backend, source, decoder)?;
    backend.reset(episode_seed).map_err(RuntimeError::backend(format!("reset (episode seed {episode_seed})")))?;
    source.reset(episode_seed)?;
    if let Some(f) = filter {
        f.reset();
    }
    let z_dim = decoder.z_dim();
    let dim = backend.layout().dim();
    let mut last_command = backend.q();
    if last_command.len() != dim || last_command.iter().any(|v| !v.is_finite()) {
        return Err(RuntimeError::Backend {
            during: "reset".into(),
            error: SimError::new(format!("the measured configuration after reset is not {dim} finite values: {last_command:?}")),
        });
    }
    hooks.on_reset(backend)?;
    let mut records = Vec::new();
    let mut holds = 0;
    let mut run_of_holds = 0;
    for step in 0..max_steps {
        let obs = backend.observe().map_err(RuntimeError::backend(format!("step {step}, observe")))?;
        let q = backend.q();
        let Some(z) = source.next(&obs, step)? else {
            return Ok(EpisodeOutcome { steps: step, records, stopped: StopCause::SourceExhausted, holds });
        };
        if z.len() != z_dim {
            return Err(RuntimeError::Dimension(format!(
                "{}, step {step}: an intent of {} values; the decoder's latent space has {z_dim}",
                source.describe(),
                z.len()
            )));
        }
        let held = match z.iter().position(|v| !v.is_finite()) {
            Some(index) => Some(HoldCause::NonFiniteIntent { index }),
            None => match decoder.decode(&z, &q) {
                Ok(cmd) if cmd.len() != dim => {
                    return Err(RuntimeError::Dimension(format!("step {step}: the decoder returned {} values; the backend's body has {dim} slots", cmd.len())));
                }
                Ok(cmd) => match match filter {
                    Some(f) => f.filter(&z, &obs, &q, cmd),
                    None => cmd,
                } {
                    cmd if cmd.len() != dim => {
                        return Err(RuntimeError::Dimension(format!(
                            "step {step}: the command filter returned {} values; the backend's body has {dim} slots",
                            cmd.len()
                        )))
                    }
                    cmd => match cmd.iter().position(|v| !v.is_finite()) {
                        Some(slot) => Some(HoldCause::NonFiniteCommand { slot }),
                        None => {
                            last_command = cmd;
                            None
                        }
                    },
                },
                Err(e) => Some(HoldCause::DecoderError(e.to_string())),
            },
        };
        if let Some(cause) = &held {
            holds += 1;
            run_of_holds += 1;
            tracing::warn!("step {step}: holding the last command ({cause})");
            if run_of_holds >= MAX_CONSECUTIVE_HOLDS {
                return Err(RuntimeError::Stalled { holds: run_of_holds, first: step + 1 - run_of_holds, last: step, cause: cause.clone() });
            }
        } else {
            run_of_holds = 0;
        }
        backend.command(&last_command).map_err(RuntimeError::backend(format!("step {step}, command")))?;
        backend.step().map_err(RuntimeError::backend(format!("step {step}, step")))?;
        let rec = StepRecord { step, time_s: obs.time_s, q, q_command: last_command.clone(), z, held };
        let go_on = hooks.on_step(backend, &obs, &rec)?;
        records.push(rec);
        if !go_on {
            return Ok(EpisodeOutcome { steps: step + 1, records, stopped: StopCause::Callback, holds });
        }
    }
    Ok(EpisodeOutcome { steps: max_steps, records, stopped: StopCause::MaxSteps, holds })
}

/// g applied `iterations` times per control step, q <- g(z, q), before the result
/// is commanded: a fixed-point refinement toward the intent. 1 is the paper's
/// q_{t+1} = g(z_t, q_t); more help a decoder that removes only part of the
/// contact error per application keep up with a moving source (the CPU-trained
/// default decoders remove 45-60% of the hands' held-out contact error per
/// application, and 54-63% with four; see `kite eval-decoder`).
pub struct IteratedDecoder<'a> {
    pub inner: &'a dyn Decoder,
    pub iterations: usize,
}

impl Decoder for IteratedDecoder<'_> {
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    fn z_dim(&self) -> usize {
        self.inner.z_dim()
    }
    fn decode(&self, z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        let mut q = self.inner.decode(z, q)?;
        for _ in 1..self.iterations {
            if q.iter().any(|v| !v.is_finite()) {
                break;
            }
            q = self.inner.decode(z, &q)?;
        }
        Ok(q)
    }
}

/// Recorded oracle intent labels ([`crate::contact::labels`]) as an intent source:
/// the paper's Oracle Intent. An episode reset with seed `s` replays the labelled
/// source episode recorded with that seed (same scene), its step k the intent of
/// the source's frame k + 1 (the source reached frame k + 1 by its command of
/// step k); after the source's last frame its last intent is held, so the target
/// has until the step limit to finish.
pub struct LabelIntents {
    name: String,
    episodes: Vec<LabeledEpisode>,
    current: Option<usize>,
}

impl LabelIntents {
    /// All kept episodes of a labels file (`name` for messages).
    pub fn new(name: impl Into<String>, labels: Labels) -> Result<Self, RuntimeError> {
        let name = name.into();
        if labels.episodes.is_empty() || labels.episodes.iter().any(|e| e.z.is_empty()) {
            return Err(RuntimeError::Config(format!("{name}: no labelled episodes (or an empty one)")));
        }
        Ok(LabelIntents { name, episodes: labels.episodes, current: None })
    }
    /// One labelled episode.
    pub fn one(episode: LabeledEpisode) -> Self {
        LabelIntents { name: format!("source episode {}", episode.meta.episode), episodes: vec![episode], current: None }
    }
}

impl IntentSource for LabelIntents {
    fn reset(&mut self, episode_seed: u64) -> Result<(), RuntimeError> {
        match self.episodes.iter().position(|e| e.meta.seed == episode_seed) {
            Some(i) => {
                self.current = Some(i);
                Ok(())
            }
            None => {
                let seeds: Vec<String> = self.episodes.iter().take(5).map(|e| e.meta.seed.to_string()).collect();
                Err(RuntimeError::Config(format!(
                    "{}: no labelled episode was recorded with episode seed {episode_seed} (they have {}{}); run with the demonstrations' --seed so the scenes match",
                    self.name,
                    seeds.join(", "),
                    if self.episodes.len() > 5 { ", ..." } else { "" }
                )))
            }
        }
    }
    fn next(&mut self, _obs: &Observation, step: usize) -> Result<Option<Vec<f32>>, RuntimeError> {
        let i = self.current.ok_or_else(|| RuntimeError::Config(format!("{}: next() before reset()", self.name)))?;
        let z = &self.episodes[i].z;
        Ok(z.get((step + 1).min(z.len().saturating_sub(1))).cloned())
    }
    fn z_dim(&self) -> Option<usize> {
        self.episodes.first().and_then(|e| e.z.first()).map(Vec::len)
    }
    fn describe(&self) -> String {
        format!("oracle intents {}", self.name)
    }
}

/// The same intent at every step, for `steps` steps (then exhausted): a dev and
/// test source (`kite run --dev-intent`), and the simplest [`IntentSource`].
#[derive(Debug, Clone, PartialEq)]
pub struct FixedIntent {
    pub z: Vec<f32>,
    pub steps: usize,
}

impl IntentSource for FixedIntent {
    fn reset(&mut self, _episode_seed: u64) -> Result<(), RuntimeError> {
        Ok(())
    }
    fn next(&mut self, _obs: &Observation, step: usize) -> Result<Option<Vec<f32>>, RuntimeError> {
        Ok((step < self.steps).then(|| self.z.clone()))
    }
    fn z_dim(&self) -> Option<usize> {
        Some(self.z.len())
    }
    fn describe(&self) -> String {
        format!("fixed intent ({} values, {} steps)", self.z.len(), self.steps)
    }
}
