//! Scripted source demonstrations recorded to MCAP, and the simulation benchmark.
//!
//! MCAP layout (JSON messages with JSON-schema schemas; Foxglove opens them):
//! - `/object/points` (`foxglove.PointCloud`, frame `world`): the object-only point cloud per frame;
//! - `/source/q` (`kite.SourceConfiguration`): the measured source configuration q_t and the
//!   commanded target, with the layout's slot names on the first frame of an episode;
//! - `/object/state` (`kite.ObjectState`): object root pose and key/pump joints;
//! - `/episode` (`kite.Episode`): per episode, its index, seed, randomization and success.
//!
//! Time: episode `e`, step `k` is logged at `(e * (max_steps + 1) + k) * control_period_s`.
//! The file is written atomically (temporary file, then rename; see [`crate::viz::mcap`]).

use std::path::Path;
use std::time::Instant;

use serde_json::json;

use super::backend::Backend;
use super::camera::NoiseSpec;
use super::env::{EpisodeParams, MujocoBackend, ObjectState};
use super::error::{Result, SimError};
use super::kinematic::{rollout_human, ObjectScene};
use super::scripted::{run_script, script_for};
use super::success::SuccessDetector;
use super::task::Task;
use crate::embodiment::{BodyKind, Embodiment};
use crate::viz::mcap::McapWriter;

/// Success counts of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoStats {
    pub episodes: usize,
    pub successes: usize,
    /// Decision steps recorded over all episodes.
    pub frames: usize,
    /// Wall-clock seconds of the whole recording.
    pub wall_s: f64,
}

impl DemoStats {
    pub fn success_rate(&self) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            self.successes as f64 / self.episodes as f64
        }
    }
}

/// Progress of a recording: episodes done, episodes total, successes so far.
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize, usize);

/// Seed of episode `i` of a recording with base seed `seed`.
pub fn episode_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(i as u64)
}

const SOURCE_Q_SCHEMA: &str = r#"{"title":"kite.SourceConfiguration","type":"object","properties":{"episode":{"type":"integer"},"step":{"type":"integer"},"time_s":{"type":"number"},"q":{"type":"array","items":{"type":"number"}},"q_target":{"type":"array","items":{"type":"number"}},"slot_names":{"type":"array","items":{"type":"string"}}},"required":["episode","step","time_s","q"]}"#;
const OBJECT_STATE_SCHEMA: &str = r#"{"title":"kite.ObjectState","type":"object","properties":{"episode":{"type":"integer"},"step":{"type":"integer"},"time_s":{"type":"number"},"pos_m":{"type":"array","items":{"type":"number"}},"quat_wxyz":{"type":"array","items":{"type":"number"}},"joints_m":{"type":"object","additionalProperties":{"type":"number"}}},"required":["episode","step","pos_m","quat_wxyz"]}"#;
const EPISODE_SCHEMA: &str = r#"{"title":"kite.Episode","type":"object","properties":{"task":{"type":"string"},"source":{"type":"string"},"episode":{"type":"integer"},"seed":{"type":"integer"},"success":{"type":"boolean"},"steps":{"type":"integer"},"end":{"type":"string","enum":["script","success"]},"object_pos_m":{"type":"array","items":{"type":"number"}},"cube_side_m":{"type":["number","null"]},"cube_yaw_rad":{"type":["number","null"]}},"required":["task","source","episode","seed","success"]}"#;

fn viz(e: crate::viz::VizError) -> SimError {
    SimError::new(e.to_string())
}

/// One recorded frame.
struct Frame<'a> {
    time_s: f64,
    cloud: &'a [[f64; 3]],
    q: &'a [f64],
    q_target: Option<&'a [f64]>,
    object: &'a ObjectState,
}

/// A scripted source: simulated (MuJoCo) or the kinematic human hand.
enum Runner {
    Physics(Box<MujocoBackend>),
    Human { body: Box<Embodiment>, scene: Box<ObjectScene> },
}

impl Runner {
    fn new(task: &Task, source: &str) -> Result<Self> {
        let body = Embodiment::load(task.body_path(source)?)?;
        if body.model.kind == BodyKind::Mano {
            Ok(Runner::Human { body: Box::new(body), scene: Box::new(ObjectScene::new(task)?) })
        } else {
            Ok(Runner::Physics(Box::new(MujocoBackend::with_body(task, body)?)))
        }
    }

    fn set_noise(&mut self, noise: Option<NoiseSpec>, seed: u64) {
        match self {
            Runner::Physics(env) => env.set_noise(noise, seed),
            Runner::Human { scene, .. } => scene.set_noise(noise, seed),
        }
    }

    fn slot_names(&self) -> Vec<String> {
        let layout = match self {
            Runner::Physics(env) => &env.body.model.layout,
            Runner::Human { body, .. } => &body.model.layout,
        };
        layout.slots.iter().map(|s| s.name.clone()).collect()
    }

    /// Runs episode `seed`; `on_frame(step, frame)` for step 0 and every decision step;
    /// stops early when `on_frame` returns false. Point clouds only with `clouds` (else
    /// empty). Returns (episode parameters, steps).
    fn episode(&mut self, task: &Task, seed: u64, clouds: bool, on_frame: &mut dyn FnMut(usize, &Frame) -> Result<bool>) -> Result<(EpisodeParams, usize)> {
        match self {
            Runner::Physics(env) => {
                env.reset(seed)?;
                let ep = env.episode().clone();
                let q0 = env.q();
                let script = script_for(task, &env.body, &ep, &q0)?;
                let cloud = if clouds { env.point_cloud()?.0 } else { Vec::new() };
                let st = env.object_state();
                if !on_frame(0, &Frame { time_s: env.time_s(), cloud: &cloud, q: &q0, q_target: None, object: &st })? {
                    return Ok((ep, 0));
                }
                let steps = run_script(env, &script, |env, k, qt| {
                    let cloud = if clouds { env.point_cloud()?.0 } else { Vec::new() };
                    let st = env.object_state();
                    let q = env.q();
                    on_frame(k + 1, &Frame { time_s: env.time_s(), cloud: &cloud, q: &q, q_target: Some(qt), object: &st })
                })?;
                Ok((ep, steps))
            }
            Runner::Human { body, scene } => {
                scene.reset(seed)?;
                let ep = scene.episode().clone();
                let dt = task.spec.control_period_s;
                let steps = rollout_human(task, body, scene, clouds, |k, f| {
                    on_frame(k, &Frame { time_s: k as f64 * dt, cloud: &f.cloud, q: &f.q, q_target: None, object: &f.object })
                })?;
                Ok((ep, steps))
            }
        }
    }
}

/// Where a recorded demonstration ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum DemoEnd {
    /// The source's whole scripted program: the cube lifted to the script's lift
    /// height, the pump held down. An episode succeeds when its detector fired
    /// at any frame. Cut at the detector's frame instead, the last intent of a
    /// demonstration sits exactly on the success threshold (the cube 50 mm up),
    /// and a target that follows it a few millimetres short fails.
    #[default]
    Script,
    /// The frame its success detector fires (the source's own task termination).
    Success,
}

impl DemoEnd {
    pub fn name(self) -> &'static str {
        match self {
            DemoEnd::Script => "script",
            DemoEnd::Success => "success",
        }
    }
}

/// The file name of a recording of `episodes` demonstrations of `source` on
/// `task` from base seed `seed`, ended by `end`: `<task>_<source>_seed<seed>_n<episodes>_<end>.mcap`.
pub fn recording_name(task: &str, source: &str, seed: u64, episodes: usize, end: DemoEnd) -> String {
    format!("{task}_{source}_seed{seed}_n{episodes}_{}.mcap", end.name())
}

/// Records `episodes` scripted demonstrations of `source` (a simulated body, or the
/// kinematic `human`) on the task file `task_path` to `out_mcap`, episode `i` with seed
/// [`episode_seed`]`(seed, i)`. `noise`: the appendix C.4 augmentation on the recorded clouds.
/// An episode is recorded until its script ends, or with [`DemoEnd::Success`] until its
/// success detector fires (that frame is the last).
#[allow(clippy::too_many_arguments)]
pub fn record(
    task_path: &Path,
    source: &str,
    episodes: usize,
    seed: u64,
    end: DemoEnd,
    out_mcap: &Path,
    noise: Option<NoiseSpec>,
    progress: Progress<'_>,
) -> Result<DemoStats> {
    let task = Task::load(task_path)?;
    let mut runner = Runner::new(&task, source)?;
    runner.set_noise(noise, seed);
    let mut w = McapWriter::create(out_mcap).map_err(viz)?;
    let start = Instant::now();
    let period = task.spec.control_period_s;
    let stride = task.spec.max_steps + 1;
    let names = runner.slot_names();
    let mut stats = DemoStats { episodes, successes: 0, frames: 0, wall_s: 0.0 };
    for e in 0..episodes {
        let s = episode_seed(seed, e);
        let t_ns = |k: usize| (((e * stride + k) as f64) * period * 1e9).round() as u64;
        let mut det: Option<SuccessDetector> = None;
        let (ep, steps) = runner.episode(&task, s, true, &mut |k, f| {
            let d = det.get_or_insert_with(|| SuccessDetector::new(&task, f.object));
            let done = k > 0 && d.update(f.object);
            let pts: Vec<[f32; 3]> = f.cloud.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect();
            let t = t_ns(k);
            w.point_cloud("/object/points", t, "world", &pts, None).map_err(viz)?;
            let mut msg = json!({"episode": e, "step": k, "time_s": f.time_s, "q": f.q});
            if let Some(qt) = f.q_target {
                msg["q_target"] = json!(qt);
            }
            if k == 0 {
                msg["slot_names"] = json!(names);
            }
            w.json("/source/q", "kite.SourceConfiguration", SOURCE_Q_SCHEMA, t, &msg).map_err(viz)?;
            let joints: serde_json::Map<String, serde_json::Value> = f.object.joints_m.iter().map(|(n, v)| (n.clone(), json!(v))).collect();
            let msg = json!({"episode": e, "step": k, "time_s": f.time_s, "pos_m": f.object.pos_m, "quat_wxyz": f.object.quat_wxyz, "joints_m": joints});
            w.json("/object/state", "kite.ObjectState", OBJECT_STATE_SCHEMA, t, &msg).map_err(viz)?;
            Ok(!(done && end == DemoEnd::Success))
        })?;
        stats.frames += steps + 1;
        let ok = det.map(|d| d.succeeded()).unwrap_or(false);
        if ok {
            stats.successes += 1;
        }
        let msg = json!({
            "task": task.name(), "source": source, "episode": e, "seed": s, "success": ok, "steps": steps, "end": end.name(),
            "object_pos_m": ep.object_pos_m, "cube_side_m": ep.cube_side_m, "cube_yaw_rad": ep.cube_yaw_rad,
        });
        w.json("/episode", "kite.Episode", EPISODE_SCHEMA, t_ns(steps), &msg).map_err(viz)?;
        progress(e + 1, episodes, stats.successes);
    }
    w.finish().map_err(viz)?;
    stats.wall_s = start.elapsed().as_secs_f64();
    Ok(stats)
}

/// Runs the scripted source (simulated or kinematic human) without recording; returns
/// per-episode success. An episode stops when its detector fires.
pub fn evaluate_scripted(task: &Task, source: &str, episodes: usize, seed: u64) -> Result<Vec<bool>> {
    let mut runner = Runner::new(task, source)?;
    let mut out = Vec::with_capacity(episodes);
    for e in 0..episodes {
        let mut det: Option<SuccessDetector> = None;
        runner.episode(task, episode_seed(seed, e), false, &mut |k, f| {
            let d = det.get_or_insert_with(|| SuccessDetector::new(task, f.object));
            Ok(k == 0 || !d.update(f.object))
        })?;
        out.push(det.map(|d| d.succeeded()).unwrap_or(false));
    }
    Ok(out)
}

/// Simulation speed of `body` in `task` holding its initial configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct StepBench {
    pub physics_steps: usize,
    pub wall_s: f64,
    pub steps_per_s: f64,
    /// Simulated seconds per wall-clock second.
    pub realtime_factor: f64,
    /// Point-cloud observations per second (both cameras, FPS to 256).
    pub observations_per_s: f64,
}

/// Benchmarks `physics_steps` MuJoCo steps and `observations` point clouds.
pub fn bench_steps(task: &Task, body: &str, physics_steps: usize, observations: usize) -> Result<StepBench> {
    let mut env = MujocoBackend::new(task, body)?;
    let dt = env.model().opt().timestep;
    let t = Instant::now();
    for _ in 0..physics_steps {
        env.physics_step()?;
    }
    let wall_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for _ in 0..observations {
        env.point_cloud()?;
    }
    let obs_s = t.elapsed().as_secs_f64();
    let sps = physics_steps as f64 / wall_s.max(1e-12);
    Ok(StepBench {
        physics_steps,
        wall_s,
        steps_per_s: sps,
        realtime_factor: sps * dt,
        observations_per_s: if observations > 0 { observations as f64 / obs_s.max(1e-12) } else { 0.0 },
    })
}

/// One frame of a recorded demonstration, as read back from its MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoFrame {
    pub step: usize,
    pub time_s: f64,
    /// The measured source configuration q_t (the body's layout).
    pub q: Vec<f64>,
    /// The configuration the source commanded at this step (physics sources; None
    /// for the first frame and for kinematic sources).
    pub q_target: Option<Vec<f64>>,
    /// The object-only point cloud o_t (world frame, metres).
    pub cloud: Vec<[f64; 3]>,
    /// The object's recorded state (`/object/state`; None in a file without it).
    pub object: Option<ObjectState>,
}

/// One recorded demonstration episode.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoEpisode {
    pub episode: usize,
    pub seed: u64,
    pub success: bool,
    pub frames: Vec<DemoFrame>,
}

/// A demonstration file read back: task and source names, the layout's slot
/// names, and the episodes in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Demos {
    pub task: String,
    pub source: String,
    pub slot_names: Vec<String>,
    pub episodes: Vec<DemoEpisode>,
}

fn demo_err(path: &Path, msg: impl std::fmt::Display) -> SimError {
    SimError::in_file(path, msg.to_string())
}

/// Decodes a `foxglove.PointCloud` JSON message with float32 `x, y, z` fields.
fn decode_point_cloud(path: &Path, v: &serde_json::Value) -> Result<Vec<[f64; 3]>> {
    use base64::Engine;
    let stride = v["point_stride"].as_u64().ok_or_else(|| demo_err(path, "a /object/points message has no `point_stride`"))? as usize;
    let mut offsets = [usize::MAX; 3];
    for f in v["fields"].as_array().ok_or_else(|| demo_err(path, "a /object/points message has no `fields`"))? {
        let name = f["name"].as_str().unwrap_or("");
        if let Some(k) = ["x", "y", "z"].iter().position(|n| *n == name) {
            if f["type"].as_u64() != Some(crate::viz::mcap::numeric_type::FLOAT32 as u64) {
                return Err(demo_err(path, format!("/object/points field `{name}` is not FLOAT32")));
            }
            offsets[k] = f["offset"].as_u64().unwrap_or(u64::MAX) as usize;
        }
    }
    if offsets.iter().any(|&o| o == usize::MAX || o + 4 > stride) {
        return Err(demo_err(path, "a /object/points message lacks float32 x, y, z fields within its stride"));
    }
    let data = base64::engine::general_purpose::STANDARD
        .decode(v["data"].as_str().unwrap_or(""))
        .map_err(|e| demo_err(path, format!("/object/points data is not base64: {e}")))?;
    if stride == 0 || data.len() % stride != 0 {
        return Err(demo_err(path, format!("/object/points holds {} bytes, not a multiple of its stride {stride}", data.len())));
    }
    let f = |b: &[u8], o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]) as f64;
    Ok(data.chunks_exact(stride).map(|b| [f(b, offsets[0]), f(b, offsets[1]), f(b, offsets[2])]).collect())
}

/// Reads a demonstration file written by [`record`]. Errors name the file and
/// what is missing or malformed.
pub fn read_demos(path: &Path) -> Result<Demos> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(path, "the demonstrations", &e))?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| demo_err(path, format!("not a readable MCAP file: {e}")))?;
    let parse = |data: &[u8], topic: &str| -> Result<serde_json::Value> {
        serde_json::from_slice(data).map_err(|e| demo_err(path, format!("a {topic} message is not JSON: {e}")))
    };
    // (episode, step) -> frame under construction; clouds and configurations arrive as separate messages.
    type Partial = (Option<f64>, Option<Vec<f64>>, Option<Vec<f64>>, Option<Vec<[f64; 3]>>);
    let mut frames: std::collections::BTreeMap<(usize, usize), Partial> = Default::default();
    let mut clouds_by_time: std::collections::HashMap<u64, Vec<[f64; 3]>> = Default::default();
    let mut q_time: Vec<((usize, usize), u64)> = Vec::new();
    let mut objects: std::collections::HashMap<(usize, usize), ObjectState> = Default::default();
    let mut episodes_meta: Vec<(usize, u64, bool, String, String)> = Vec::new();
    let mut slot_names = Vec::new();
    for m in stream {
        let m = m.map_err(|e| demo_err(path, format!("corrupt MCAP record: {e}")))?;
        match m.channel.topic.as_str() {
            "/object/points" => {
                let v = parse(&m.data, "/object/points")?;
                clouds_by_time.insert(m.log_time, decode_point_cloud(path, &v)?);
            }
            "/source/q" => {
                let v = parse(&m.data, "/source/q")?;
                let (Some(e), Some(k)) = (v["episode"].as_u64(), v["step"].as_u64()) else {
                    return Err(demo_err(path, "a /source/q message lacks `episode` or `step`"));
                };
                let q: Vec<f64> = serde_json::from_value(v["q"].clone()).map_err(|e| demo_err(path, format!("/source/q `q` is not a list of numbers: {e}")))?;
                if let Some(names) = v.get("slot_names") {
                    slot_names = serde_json::from_value(names.clone()).map_err(|e| demo_err(path, format!("/source/q `slot_names`: {e}")))?;
                }
                let q_target: Option<Vec<f64>> = match v.get("q_target") {
                    Some(t) => {
                        Some(serde_json::from_value(t.clone()).map_err(|e| demo_err(path, format!("/source/q `q_target` is not a list of numbers: {e}")))?)
                    }
                    None => None,
                };
                let key = (e as usize, k as usize);
                let f = frames.entry(key).or_default();
                f.0 = v["time_s"].as_f64();
                f.1 = Some(q);
                f.2 = q_target;
                q_time.push((key, m.log_time));
            }
            "/object/state" => {
                let v = parse(&m.data, "/object/state")?;
                let (Some(e), Some(k)) = (v["episode"].as_u64(), v["step"].as_u64()) else {
                    return Err(demo_err(path, "an /object/state message lacks `episode` or `step`"));
                };
                let bad = |field: &str, e: serde_json::Error| demo_err(path, format!("/object/state `{field}`: {e}"));
                let pos_m: [f64; 3] = serde_json::from_value(v["pos_m"].clone()).map_err(|e| bad("pos_m", e))?;
                let quat_wxyz: [f64; 4] = serde_json::from_value(v["quat_wxyz"].clone()).map_err(|e| bad("quat_wxyz", e))?;
                let joints: std::collections::BTreeMap<String, f64> = match v.get("joints_m") {
                    Some(j) => serde_json::from_value(j.clone()).map_err(|e| bad("joints_m", e))?,
                    None => Default::default(),
                };
                objects.insert((e as usize, k as usize), ObjectState { pos_m, quat_wxyz, joints_m: joints.into_iter().collect() });
            }
            "/episode" => {
                let v = parse(&m.data, "/episode")?;
                let (Some(e), Some(s), Some(ok)) = (v["episode"].as_u64(), v["seed"].as_u64(), v["success"].as_bool()) else {
                    return Err(demo_err(path, "an /episode message lacks `episode`, `seed` or `success`"));
                };
                let task = v["task"].as_str().unwrap_or_default().to_string();
                let source = v["source"].as_str().unwrap_or_default().to_string();
                episodes_meta.push((e as usize, s, ok, task, source));
            }
            _ => {}
        }
    }
    // A frame's cloud is the one logged at the same time as its configuration.
    for (key, t) in q_time {
        if let Some(c) = clouds_by_time.remove(&t) {
            if let Some(f) = frames.get_mut(&key) {
                f.3 = Some(c);
            }
        }
    }
    if episodes_meta.is_empty() {
        return Err(demo_err(path, "no /episode messages: not a KITE demonstration file (record one with `kite demo`)"));
    }
    let (task, source) = (episodes_meta[0].3.clone(), episodes_meta[0].4.clone());
    let mut episodes = Vec::with_capacity(episodes_meta.len());
    for (e, seed, success, _, _) in episodes_meta {
        let mut ep = DemoEpisode { episode: e, seed, success, frames: Vec::new() };
        for (&(fe, k), (t, q, q_target, c)) in frames.range((e, 0)..(e + 1, 0)) {
            debug_assert_eq!(fe, e);
            let q = q.clone().ok_or_else(|| demo_err(path, format!("episode {e} step {k}: no configuration")))?;
            let cloud = c.clone().ok_or_else(|| demo_err(path, format!("episode {e} step {k}: no point cloud logged with the configuration")))?;
            if k != ep.frames.len() {
                return Err(demo_err(path, format!("episode {e}: step {k} follows step {} (frames missing)", ep.frames.len().wrapping_sub(1))));
            }
            let object = objects.remove(&(e, k));
            ep.frames.push(DemoFrame { step: k, time_s: t.unwrap_or(0.0), q, q_target: q_target.clone(), cloud, object });
        }
        if ep.frames.is_empty() {
            return Err(demo_err(path, format!("episode {e} has no frames")));
        }
        episodes.push(ep);
    }
    Ok(Demos { task, source, slot_names, episodes })
}
