//! Task files (`tasks/<name>.yaml`): the MJCF scene, the object and its
//! randomization, the cameras, the initial configuration of every body, the
//! success criteria (paper appendix B.1) and the scripted source's parameters.
//! The schema is documented in `tasks/README.md`. Unknown keys are errors;
//! paths are relative to the task YAML.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::error::{Result, SimError};
use crate::embodiment::Embodiment;

/// Appendix B.1: cube picking succeeds when the cube is lifted at least 5 cm.
pub const CUBE_LIFT_SUCCESS_M: f64 = 0.05;
/// Appendix B.1: keyboard pressing succeeds when every target key is depressed past 50% of its travel.
pub const KEY_PRESS_SUCCESS_FRACTION: f64 = 0.5;
/// Appendix B.1: bottle pumping needs the bottle lifted at least 1 cm ...
pub const BOTTLE_LIFT_SUCCESS_M: f64 = 0.01;
/// ... and the pump button depressed at least 1 cm.
pub const PUMP_PRESS_SUCCESS_M: f64 = 0.01;
/// Appendix B.1: object positions are randomized in a 10 x 10 cm tabletop region.
pub const REGION_SIZE_M: [f64; 2] = [0.10, 0.10];
/// Appendix B.1: cube side lengths 3.5 - 5.0 cm.
pub const CUBE_SIDE_RANGE_M: [f64; 2] = [0.035, 0.050];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// `cube_pick`, `keyboard_press` or `bottle_pump`.
    pub name: String,
    #[serde(default)]
    pub description: Option<String>,
    /// The MJCF scene (table, object, cameras, lights, options), relative to this YAML.
    pub scene: PathBuf,
    /// Directory of the body YAMLs (`<dir>/<body>.yaml`), relative to this YAML.
    #[serde(default = "default_bodies_dir")]
    pub bodies_dir: PathBuf,
    /// Duration of one command (decision) step in seconds; a multiple of the scene's time step.
    pub control_period_s: f64,
    /// Decision steps per episode at most.
    pub max_steps: usize,
    pub object: ObjectSpec,
    pub cameras: CameraSpec,
    /// Initial configuration of every body this task may run (body name -> pose and joints).
    pub bodies: BTreeMap<String, InitialSpec>,
    /// Scripted source policy parameters (read by `sim::scripted`), per source body.
    #[serde(default)]
    pub scripted: BTreeMap<String, serde_yaml::Value>,
}

fn default_bodies_dir() -> PathBuf {
    PathBuf::from("../embodiments")
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// MJCF body name of the object's root body; its geoms and those of its
    /// descendants are the object (point clouds, object state).
    pub body: String,
    /// Centre of the randomization region on the table (world x, y; metres).
    pub region_center_m: [f64; 2],
    /// Side lengths of the region (metres); appendix B.1: 10 x 10 cm.
    #[serde(default = "default_region")]
    pub region_size_m: [f64; 2],
    /// The object kind and its parameters: exactly one of `cube`, `keyboard`, `bottle`.
    #[serde(default)]
    pub cube: Option<CubeSpec>,
    #[serde(default)]
    pub keyboard: Option<KeyboardSpec>,
    #[serde(default)]
    pub bottle: Option<BottleSpec>,
}

/// The object kind of a task, borrowed from its [`ObjectSpec`].
#[derive(Debug, Clone, Copy)]
pub enum ObjectKind<'a> {
    Cube(&'a CubeSpec),
    Keyboard(&'a KeyboardSpec),
    Bottle(&'a BottleSpec),
}

impl ObjectSpec {
    /// The one object kind (validated at load).
    pub fn kind(&self) -> ObjectKind<'_> {
        match (&self.cube, &self.keyboard, &self.bottle) {
            (Some(c), _, _) => ObjectKind::Cube(c),
            (_, Some(k), _) => ObjectKind::Keyboard(k),
            (_, _, Some(b)) => ObjectKind::Bottle(b),
            _ => unreachable!("validated at load: exactly one object kind"),
        }
    }
}

fn default_region() -> [f64; 2] {
    REGION_SIZE_M
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CubeSpec {
    /// The cube's box geom in the scene (its size is set per episode).
    pub geom: String,
    /// Side length range (metres); appendix B.1: [0.035, 0.05].
    #[serde(default = "default_side")]
    pub side_m: [f64; 2],
    /// Yaw range (radians); appendix B.1: the full rotation range.
    #[serde(default = "default_yaw")]
    pub yaw_rad: [f64; 2],
    /// Lift for success (metres); appendix B.1: 0.05.
    #[serde(default = "default_cube_lift")]
    pub success_lift_m: f64,
}

fn default_side() -> [f64; 2] {
    CUBE_SIDE_RANGE_M
}
fn default_yaw() -> [f64; 2] {
    [-std::f64::consts::PI, std::f64::consts::PI]
}
fn default_cube_lift() -> f64 {
    CUBE_LIFT_SUCCESS_M
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyboardSpec {
    /// Slide joints of the keys (each travels down along -z from 0 to -travel).
    pub keys: Vec<String>,
    /// The fixed target sequence (key joint names, in order).
    pub targets: Vec<String>,
    /// Full key travel (metres), as the joints' range in the scene.
    pub travel_m: f64,
    /// Fraction of travel that counts as pressed; appendix B.1: 0.5.
    #[serde(default = "default_key_fraction")]
    pub success_fraction: f64,
}

fn default_key_fraction() -> f64 {
    KEY_PRESS_SUCCESS_FRACTION
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BottleSpec {
    /// Slide joint of the pump button (travels down along -z).
    pub pump_joint: String,
    /// Full pump travel (metres).
    pub travel_m: f64,
    /// Appendix B.1: bottle lifted at least 0.01 m ...
    #[serde(default = "default_bottle_lift")]
    pub success_lift_m: f64,
    /// ... and pump depressed at least 0.01 m.
    #[serde(default = "default_pump")]
    pub success_pump_m: f64,
}

fn default_bottle_lift() -> f64 {
    BOTTLE_LIFT_SUCCESS_M
}
fn default_pump() -> f64 {
    PUMP_PRESS_SUCCESS_M
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// MJCF camera names: two fixed external depth cameras (appendix B.1).
    pub names: Vec<String>,
    /// Depth image width and height in pixels (one ray per pixel).
    pub resolution: [usize; 2],
    /// Farthest-point-sampled points per observation; appendix B.1: 256.
    #[serde(default = "default_points")]
    pub points: usize,
    /// Rays longer than this find nothing (metres).
    #[serde(default = "default_range")]
    pub max_range_m: f64,
}

fn default_points() -> usize {
    256
}
fn default_range() -> f64 {
    3.0
}

/// A body's initial configuration in a task.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Base (root link) position in the world frame (metres).
    pub base_xyz_m: [f64; 3],
    /// Base orientation as roll, pitch, yaw (radians; R = Rz(yaw) Ry(pitch) Rx(roll)).
    pub base_rpy_rad: [f64; 3],
    /// Joint values by joint name (radians or metres); unlisted joints take their neutral value.
    #[serde(default)]
    pub joints: BTreeMap<String, f64>,
}

/// A loaded task: the spec plus resolved paths and the scene text.
#[derive(Debug, Clone)]
pub struct Task {
    pub path: PathBuf,
    pub spec: TaskSpec,
    pub scene_path: PathBuf,
    pub scene_xml: String,
    pub bodies_dir: PathBuf,
}

impl Task {
    /// Loads `tasks/<name>.yaml` and its scene.
    pub fn load(path: impl AsRef<Path>) -> Result<Task> {
        let path = path.as_ref();
        let text = crate::io::read_yaml_input(path).map_err(|e| SimError::io(path, "the task YAML", &e))?;
        let spec: TaskSpec = serde_yaml::from_str(&text).map_err(|e| SimError::in_file(path, format!("not a valid task file: {e}")))?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let scene_path = dir.join(&spec.scene);
        let scene_xml = std::fs::read_to_string(&scene_path)
            .map_err(|e| SimError::in_file(path, format!("field `scene`: cannot read the MJCF scene {}: {e}", scene_path.display())))?;
        let task = Task { path: path.to_path_buf(), bodies_dir: dir.join(&spec.bodies_dir), spec, scene_path, scene_xml };
        task.validate()?;
        Ok(task)
    }

    /// Loads the task named `name` from the directory `tasks_dir`.
    pub fn load_named(tasks_dir: impl AsRef<Path>, name: &str) -> Result<Task> {
        let p = tasks_dir.as_ref().join(format!("{name}.yaml"));
        if !p.exists() {
            return Err(SimError::in_file(&p, format!("no task named `{name}`; expected one of cube_pick, keyboard_press, bottle_pump")));
        }
        Self::load(p)
    }

    pub fn name(&self) -> &str {
        &self.spec.name
    }

    fn err(&self, field: &str, msg: impl std::fmt::Display) -> SimError {
        SimError::in_file(&self.path, format!("field `{field}`: {msg}"))
    }

    fn validate(&self) -> Result<()> {
        let s = &self.spec;
        if !(s.control_period_s.is_finite() && s.control_period_s > 0.0) {
            return Err(self.err("control_period_s", format!("{}; expected a positive number of seconds", s.control_period_s)));
        }
        if s.max_steps == 0 {
            return Err(self.err("max_steps", "0; expected at least one decision step"));
        }
        let o = &s.object;
        if o.region_size_m.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(self.err("object.region_size_m", format!("{:?}; expected two non-negative lengths in metres", o.region_size_m)));
        }
        let n_kinds = [o.cube.is_some(), o.keyboard.is_some(), o.bottle.is_some()].iter().filter(|b| **b).count();
        if n_kinds != 1 {
            return Err(self.err("object", format!("names {n_kinds} object kinds; expected exactly one of `cube`, `keyboard`, `bottle`")));
        }
        match o.kind() {
            ObjectKind::Cube(c) => {
                if !(c.side_m[0] > 0.0 && c.side_m[0] <= c.side_m[1]) {
                    return Err(self.err("object.cube.side_m", format!("{:?}; expected [min, max] with 0 < min <= max (metres)", c.side_m)));
                }
                if c.yaw_rad[0] > c.yaw_rad[1] {
                    return Err(self.err("object.cube.yaw_rad", format!("{:?}; expected [min, max]", c.yaw_rad)));
                }
            }
            ObjectKind::Keyboard(k) => {
                if k.targets.is_empty() {
                    return Err(self.err("object.keyboard.targets", "empty; expected the target key sequence"));
                }
                if let Some(t) = k.targets.iter().find(|t| !k.keys.contains(t)) {
                    return Err(self.err("object.keyboard.targets", format!("`{t}` is not one of `keys` ({})", k.keys.join(", "))));
                }
                if !(k.travel_m > 0.0) {
                    return Err(self.err("object.keyboard.travel_m", format!("{}; expected a positive length (metres)", k.travel_m)));
                }
                if !(k.success_fraction > 0.0 && k.success_fraction <= 1.0) {
                    return Err(self.err("object.keyboard.success_fraction", format!("{}; expected a fraction in (0, 1]", k.success_fraction)));
                }
            }
            ObjectKind::Bottle(b) => {
                if !(b.travel_m > 0.0) {
                    return Err(self.err("object.bottle.travel_m", format!("{}; expected a positive length (metres)", b.travel_m)));
                }
                if b.success_pump_m > b.travel_m {
                    return Err(self.err("object.bottle.success_pump_m", format!("{} exceeds the pump travel {}", b.success_pump_m, b.travel_m)));
                }
            }
        }
        let c = &s.cameras;
        if c.names.is_empty() {
            return Err(self.err("cameras.names", "empty; expected the fixed depth cameras of the scene"));
        }
        if c.resolution[0] == 0 || c.resolution[1] == 0 {
            return Err(self.err("cameras.resolution", format!("{:?}; expected [width, height] in pixels, both positive", c.resolution)));
        }
        if c.points == 0 {
            return Err(self.err("cameras.points", "0; expected a positive number of points (appendix B.1: 256)"));
        }
        for (name, b) in &s.bodies {
            if b.base_xyz_m.iter().chain(b.base_rpy_rad.iter()).chain(b.joints.values()).any(|v| !v.is_finite()) {
                return Err(self.err(&format!("bodies.{name}"), "every value must be a finite number"));
            }
        }
        Ok(())
    }

    /// The YAML path of body `name`: a body file named for this process
    /// ([`register_body_file`], e.g. `kite eval --target path/to/body.yaml`), else
    /// `<bodies_dir>/<name>.yaml`, else the body's entry in the registry of
    /// onboarded bodies ([`crate::registry`]); a clear error when none exists.
    pub fn body_path(&self, name: &str) -> Result<PathBuf> {
        if let Some(p) = registered_body_file(name) {
            return Ok(p);
        }
        let p = self.bodies_dir.join(format!("{name}.yaml"));
        if !p.exists() {
            if let Some(e) = crate::registry::lookup(&crate::registry::default_path(), name).filter(|e| e.yaml.exists()) {
                return Ok(e.yaml);
            }
            let known: Vec<&str> = self.spec.bodies.keys().map(|s| s.as_str()).collect();
            return Err(self.err(
                &format!("bodies.{name}"),
                format!(
                    "no body `{name}`: {} does not exist (this task's bodies: {}); name a body YAML by its path instead, e.g. `--target path/to/{name}.yaml`",
                    p.display(),
                    known.join(", ")
                ),
            ));
        }
        Ok(p)
    }

    /// Body `body`'s initial configuration in this task and the file it comes
    /// from: the task's `bodies.<name>` entry, else the body's own `start:` block,
    /// else one derived from the body ([`derived_start`]).
    pub fn initial_for(&self, body: &Embodiment) -> (InitialSpec, PathBuf) {
        if let Some(init) = self.spec.bodies.get(&body.model.name) {
            return (init.clone(), self.path.clone());
        }
        let start = body.spec.start.clone();
        let rpy = start.as_ref().map(|s| s.base_rpy_rad).unwrap_or_else(crate::embodiment::spec::default_start_rpy);
        let joints = start.as_ref().map(|s| s.joints.clone()).unwrap_or_default();
        let xyz = start.as_ref().and_then(|s| s.base_xyz_m).unwrap_or_else(|| derived_start(body, rpy, &joints));
        (InitialSpec { base_xyz_m: xyz, base_rpy_rad: rpy, joints }, body.path.clone())
    }
}

/// A derived start puts the body's lowest point this far above the table, metres:
/// clear of every task's object (the tallest, the bottle with its pump head, is
/// 0.15 m) by 10 cm. The shipped bodies' own starts put their lowest points at
/// 0.22-0.31 m in `bottle_pump` and 0.12-0.26 m in the lower `cube_pick` and
/// `keyboard_press` scenes (measured with [`derived_start`]).
pub const DERIVED_START_CLEARANCE_M: f64 = 0.25;

/// The base position of a body with no start of its own: above the table's
/// centre, oriented by `rpy`, its lowest point (over every link's geometry, at
/// the start joints `joints`, unknown names ignored here and refused later) at
/// [`DERIVED_START_CLEARANCE_M`] above the table.
pub fn derived_start(body: &Embodiment, rpy: [f64; 3], joints: &BTreeMap<String, f64>) -> [f64; 3] {
    use crate::embodiment::{rotation_to_6d, BaseKind, Shape, FLOATING_BASE_DOF};
    let m = &body.model;
    let mut q = m.neutral_configuration();
    if m.layout.base == BaseKind::Floating {
        q[..3].fill(0.0);
        q[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(&super::env::rotation_rpy(rpy)));
    }
    for (name, v) in joints {
        if let Some(s) = m.layout.slot_index(name) {
            q[s] = *v;
        }
    }
    let poses = m.fk_plan::<f64>().poses(&q);
    let mut lowest = f64::INFINITY;
    for (l, link) in m.links.iter().enumerate() {
        lowest = lowest.min(poses[l].translation.vector.z);
        for g in &link.geometry {
            let world = poses[l] * g.origin;
            lowest = lowest.min(match &g.shape {
                Shape::Mesh(mesh) => mesh.vertices.iter().map(|v| (world * v).z).fold(f64::INFINITY, f64::min),
                shape => world.translation.vector.z - shape.bounding_radius(),
            });
        }
    }
    [0.0, 0.0, DERIVED_START_CLEARANCE_M - if lowest.is_finite() { lowest } else { 0.0 }]
}

static BODY_FILES: std::sync::Mutex<BTreeMap<String, PathBuf>> = std::sync::Mutex::new(BTreeMap::new());

/// Names a body YAML by its path for this process: every task then finds the
/// body by its name (`kite eval --target path/to/body.yaml`). Returns the name;
/// the file must be a valid body (loaded here, so errors come before any work).
pub fn register_body_file(path: &Path) -> std::result::Result<String, crate::embodiment::EmbodimentError> {
    let body = Embodiment::load(path)?;
    let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    BODY_FILES.lock().unwrap_or_else(|p| p.into_inner()).insert(body.model.name.clone(), abs);
    Ok(body.model.name)
}

fn registered_body_file(name: &str) -> Option<PathBuf> {
    BODY_FILES.lock().unwrap_or_else(|p| p.into_inner()).get(name).cloned()
}
