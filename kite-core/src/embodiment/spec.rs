//! The embodiment YAML schema (`embodiments/<name>.yaml`). Unknown keys are
//! rejected everywhere. Paths are relative to the YAML file. The schema, with
//! one example per kind, is documented in `embodiments/README.md`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::error::{EmbodimentError, Result};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KindSpec {
    Urdf,
    Mano,
    Composite,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BaseSpec {
    /// 6D pose: translation + continuous 6D rotation.
    #[default]
    Floating,
    Fixed,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbodimentSpec {
    /// Short identifier, `[a-z0-9_]+`; names the body everywhere (plugins, checkpoints).
    pub name: String,
    pub kind: KindSpec,
    #[serde(default)]
    pub description: Option<String>,
    #[serde(default)]
    pub base: BaseSpec,
    /// Required when `kind: urdf`.
    #[serde(default)]
    pub urdf: Option<UrdfSpec>,
    /// Required when `kind: mano`.
    #[serde(default)]
    pub mano: Option<ManoSpec>,
    /// Required when `kind: composite`.
    #[serde(default)]
    pub composite: Option<CompositeSpec>,
    /// Which links may touch objects (the surface template is sampled on them).
    #[serde(default)]
    pub contact: ContactSpec,
    #[serde(default)]
    pub template: TemplateSpec,
    #[serde(default)]
    pub tokens: TokenSpec,
    /// Simulation settings (MuJoCo stage).
    #[serde(default)]
    pub sim: Option<SimSpec>,
    /// Physical-hardware settings (runtime stage).
    #[serde(default)]
    pub hardware: Option<HardwareSpec>,
    /// The body's own task-independent initial pose, used by a task that does not
    /// list the body (a task's `bodies.<name>` entry takes precedence).
    #[serde(default)]
    pub start: Option<StartSpec>,
}

/// `start`: where a body begins a simulated episode when the task does not say.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Base (root link) position in the world frame, metres. Default: above the
    /// table centre, the body's lowest point (at its start joints) at
    /// `sim::task::DERIVED_START_CLEARANCE_M` above the table.
    #[serde(default)]
    pub base_xyz_m: Option<[f64; 3]>,
    /// Base orientation as roll, pitch, yaw, radians. Default `[pi, 0, 0]`: the
    /// base's +z axis pointing down at the table, the shipped hands' palm-down pose.
    #[serde(default = "default_start_rpy")]
    pub base_rpy_rad: [f64; 3],
    /// Joint values by joint name (radians or metres); unlisted joints take their neutral value.
    #[serde(default)]
    pub joints: BTreeMap<String, f64>,
}

pub fn default_start_rpy() -> [f64; 3] {
    [std::f64::consts::PI, 0.0, 0.0]
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UrdfSpec {
    /// The URDF file.
    pub path: PathBuf,
    /// `package://NAME/...` resolution: NAME -> directory (relative to the YAML).
    /// Packages not listed here are looked up as a directory named NAME in the
    /// URDF's ancestors, then in `ROS_PACKAGE_PATH`.
    #[serde(default)]
    pub packages: BTreeMap<String, PathBuf>,
    /// Per-joint limit overrides `[lower, upper]` (radians or metres), e.g. to bound continuous joints.
    #[serde(default)]
    pub joint_limits: BTreeMap<String, [f64; 2]>,
    /// Which of a link's geometries is the body (contact, template, simulation).
    #[serde(default)]
    pub geometry: GeometrySource,
}

/// `urdf.geometry`: which of a link's URDF geometries KITE takes as the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GeometrySource {
    /// `<collision>` where a link has it, else its `<visual>`. Visual meshes of a
    /// link with collision geometry serve pictures only: one that cannot be read
    /// is a warning and is left out.
    #[default]
    Collision,
    /// `<visual>` where a link has it, else its `<collision>` (for URDFs whose
    /// collision meshes are poor); the collision geometry of such a link is not read.
    Visual,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManoSpec {
    /// A MANO-format model as `.npz` (the official pickle's keys, converted once).
    pub model: PathBuf,
    /// Shape coefficients (at most as many as the model's shape blend shapes). Default: zeros.
    #[serde(default)]
    pub betas: Vec<f64>,
    /// Per-DOF pose limits, applied to every axis-angle component of every finger
    /// joint as `hands_mean + [lower, upper]` (radians).
    #[serde(default = "default_mano_limits")]
    pub pose_limits: [f64; 2],
    /// Per-joint overrides: joint name (`index1`, ..., `thumb3`) -> `{lower: [3], upper: [3]}`, absolute radians.
    #[serde(default)]
    pub joint_limits: BTreeMap<String, ManoJointLimits>,
}

fn default_mano_limits() -> [f64; 2] {
    [-0.8, 0.8]
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManoJointLimits {
    pub lower: [f64; 3],
    pub upper: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompositeSpec {
    /// The embodiment YAML the composite is built on (relative to this YAML).
    pub body: PathBuf,
    /// Joints of the base body held at a fixed value (radians or metres); their mimics follow.
    #[serde(default)]
    pub lock: BTreeMap<String, f64>,
    /// Rigid tools fixed to links of the base body.
    #[serde(default)]
    pub tools: Vec<ToolSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolSpec {
    /// Name of the new link that carries the tool.
    pub name: String,
    /// The base body's link the tool is fixed to.
    pub link: String,
    /// `link_T_tool`.
    #[serde(default)]
    pub origin: OriginSpec,
    /// The tool's collision geometry, in the tool frame.
    pub geometry: Vec<GeometrySpec>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct OriginSpec {
    /// Metres.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw in radians (URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)).
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// A geometric shape. In YAML one key names the kind:
/// `{ box: { size: [x, y, z] } }`, `{ cylinder: { radius, length } }`,
/// `{ capsule: { radius, length } }`, `{ sphere: { radius } }`,
/// `{ mesh: { path, scale } }` (metres; cylinder and capsule axes along z).
#[derive(Debug, Clone)]
pub enum ShapeSpec {
    Box { size: [f64; 3] },
    Cylinder { radius: f64, length: f64 },
    Capsule { radius: f64, length: f64 },
    Sphere { radius: f64 },
    Mesh { path: PathBuf, scale: [f64; 3] },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxFields {
    size: [f64; 3],
}
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RadiusLength {
    radius: f64,
    length: f64,
}
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RadiusFields {
    radius: f64,
}
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshFields {
    path: PathBuf,
    #[serde(default = "unit_scale")]
    scale: [f64; 3],
}
#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
struct ShapeFields {
    #[serde(default, rename = "box")]
    box_: Option<BoxFields>,
    #[serde(default)]
    cylinder: Option<RadiusLength>,
    #[serde(default)]
    capsule: Option<RadiusLength>,
    #[serde(default)]
    sphere: Option<RadiusFields>,
    #[serde(default)]
    mesh: Option<MeshFields>,
}

impl<'de> Deserialize<'de> for ShapeSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let f = ShapeFields::deserialize(d)?;
        let mut shapes = Vec::new();
        if let Some(b) = f.box_ {
            shapes.push(ShapeSpec::Box { size: b.size });
        }
        if let Some(c) = f.cylinder {
            shapes.push(ShapeSpec::Cylinder { radius: c.radius, length: c.length });
        }
        if let Some(c) = f.capsule {
            shapes.push(ShapeSpec::Capsule { radius: c.radius, length: c.length });
        }
        if let Some(s) = f.sphere {
            shapes.push(ShapeSpec::Sphere { radius: s.radius });
        }
        if let Some(m) = f.mesh {
            shapes.push(ShapeSpec::Mesh { path: m.path, scale: m.scale });
        }
        match shapes.len() {
            1 => Ok(shapes.pop().unwrap()),
            n => Err(serde::de::Error::custom(format!("a shape names exactly one of box, cylinder, capsule, sphere, mesh; this one names {n}"))),
        }
    }
}

fn unit_scale() -> [f64; 3] {
    [1.0; 3]
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    #[serde(default)]
    pub origin: OriginSpec,
    pub shape: ShapeSpec,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Only these links are contact-capable (default: every link with geometry).
    #[serde(default)]
    pub links: Option<Vec<String>>,
    /// Links never contact-capable (e.g. a wrist mount).
    #[serde(default)]
    pub exclude: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateSpec {
    /// R_e, the number of template points (paper appendix A.1.1: 1024).
    #[serde(default = "default_template_points")]
    pub points: usize,
    #[serde(default)]
    pub seed: u64,
}

impl Default for TemplateSpec {
    fn default() -> Self {
        Self { points: default_template_points(), seed: 0 }
    }
}

fn default_template_points() -> usize {
    1024
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenSpec {
    /// Body tokens for the decoder (paper appendix A.1.2: 32).
    #[serde(default = "default_tokens")]
    pub count: usize,
}

impl Default for TokenSpec {
    fn default() -> Self {
        Self { count: default_tokens() }
    }
}

fn default_tokens() -> usize {
    32
}

/// Simulation settings read by the MuJoCo stage.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// Position-actuator stiffness for the hand joints (N m / rad).
    #[serde(default)]
    pub joint_kp: Option<f64>,
    /// Position-actuator damping (N m s / rad).
    #[serde(default)]
    pub joint_kv: Option<f64>,
    /// MuJoCo geom friction (sliding, torsional, rolling; dimensionless, metres for the last two).
    #[serde(default)]
    pub friction: Option<[f64; 3]>,
    /// Reflected rotor inertia added to every joint (kg m^2).
    #[serde(default)]
    pub joint_armature: Option<f64>,
    /// Density of the links for mass and inertia from the collision geometry (kg / m^3).
    #[serde(default)]
    pub density: Option<f64>,
    /// Time constant of the weld that drives a floating base onto its commanded pose (s;
    /// at least twice the task's time step).
    #[serde(default)]
    pub base_timeconst_s: Option<f64>,
    /// Contact dimensionality of the body's geoms: 1 (frictionless), 3 (sliding friction),
    /// 4 (+ torsional), 6 (+ rolling).
    #[serde(default)]
    pub condim: Option<u32>,
}

/// Physical-hardware settings read by the runtime.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HardwareSpec {
    /// Driver name (`wuji`).
    pub driver: String,
    /// USB serial number to pick one device among several.
    #[serde(default)]
    pub serial: Option<String>,
}

impl EmbodimentSpec {
    /// Parses and validates a spec from YAML text; `file` is used in errors.
    pub fn from_yaml(file: &Path, text: &str) -> Result<Self> {
        let spec: EmbodimentSpec = serde_yaml::from_str(text).map_err(|e| {
            let msg = e.to_string();
            // serde_yaml appends " at line L column C"; keep the message and give the location separately.
            let msg = match msg.find(" at line ") {
                Some(i) => msg[..i].to_string(),
                None => msg,
            };
            match e.location() {
                Some(l) => EmbodimentError::at(file, l.line(), l.column(), msg),
                None => EmbodimentError::new(file, msg),
            }
        })?;
        spec.validate(file)?;
        Ok(spec)
    }

    fn validate(&self, file: &Path) -> Result<()> {
        let err = |field: &str, msg: String| EmbodimentError::new(file, format!("field `{field}`: {msg}"));
        if let Some(st) = &self.start {
            if st.base_xyz_m.iter().flatten().chain(st.base_rpy_rad.iter()).chain(st.joints.values()).any(|v| !v.is_finite()) {
                return Err(err("start", "every value must be a finite number (metres, radians)".to_string()));
            }
        }
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_') {
            return Err(err("name", format!("{:?} is not a valid body name; expected [a-z0-9_]+", self.name)));
        }
        let (need, others): (&str, [(&str, bool); 2]) = match self.kind {
            KindSpec::Urdf => ("urdf", [("mano", self.mano.is_some()), ("composite", self.composite.is_some())]),
            KindSpec::Mano => ("mano", [("urdf", self.urdf.is_some()), ("composite", self.composite.is_some())]),
            KindSpec::Composite => ("composite", [("urdf", self.urdf.is_some()), ("mano", self.mano.is_some())]),
        };
        let has_need = match self.kind {
            KindSpec::Urdf => self.urdf.is_some(),
            KindSpec::Mano => self.mano.is_some(),
            KindSpec::Composite => self.composite.is_some(),
        };
        if !has_need {
            return Err(err(need, format!("`kind: {need}` needs a `{need}:` section")));
        }
        for (other, present) in others {
            if present {
                return Err(err(other, format!("a `{other}:` section does not belong to a `kind: {need}` body")));
            }
        }
        // Synthesis draws up to K_MAX = 6 distinct template points per example (appendix A.1.1).
        let max_points = crate::geometry::template::MAX_TEMPLATE_POINTS;
        if !(crate::synth::K_MAX..=max_points).contains(&self.template.points) {
            return Err(err("template.points", format!("{} template points; expected between {} and {max_points}", self.template.points, crate::synth::K_MAX)));
        }
        if self.tokens.count == 0 || self.tokens.count > self.template.points {
            return Err(err("tokens.count", format!("{} body tokens; expected between 1 and template.points ({})", self.tokens.count, self.template.points)));
        }
        if let Some(u) = &self.urdf {
            for (j, [lo, hi]) in &u.joint_limits {
                check_limits(&format!("urdf.joint_limits.{j}"), *lo, *hi).map_err(|m| err("urdf.joint_limits", m))?;
            }
        }
        if let Some(m) = &self.mano {
            if let Some(b) = m.betas.iter().find(|b| !b.is_finite()) {
                return Err(err("mano.betas", format!("{b} is not a finite number")));
            }
            check_limits("mano.pose_limits", m.pose_limits[0], m.pose_limits[1]).map_err(|m| err("mano.pose_limits", m))?;
            for (j, l) in &m.joint_limits {
                for k in 0..3 {
                    check_limits(&format!("mano.joint_limits.{j}"), l.lower[k], l.upper[k]).map_err(|m| err("mano.joint_limits", m))?;
                }
            }
        }
        if let Some(c) = &self.composite {
            for (j, v) in &c.lock {
                if !v.is_finite() {
                    return Err(err("composite.lock", format!("joint `{j}`: {v} is not a finite number")));
                }
            }
            for t in &c.tools {
                check_origin(&t.origin).map_err(|m| err(&format!("composite.tools.{}.origin", t.name), m))?;
                if t.geometry.is_empty() {
                    return Err(err(&format!("composite.tools.{}.geometry", t.name), "a tool needs at least one geometry".into()));
                }
                for g in &t.geometry {
                    check_origin(&g.origin).map_err(|m| err(&format!("composite.tools.{}.geometry.origin", t.name), m))?;
                    check_shape(&g.shape).map_err(|m| err(&format!("composite.tools.{}.geometry.shape", t.name), m))?;
                }
            }
        }
        if let Some(s) = &self.sim {
            for (f, v) in [("sim.joint_kp", s.joint_kp), ("sim.joint_kv", s.joint_kv), ("sim.joint_armature", s.joint_armature)] {
                if let Some(v) = v {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(err(f, format!("{v}; expected a finite non-negative number")));
                    }
                }
            }
            for (f, v) in [("sim.density", s.density), ("sim.base_timeconst_s", s.base_timeconst_s)] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(err(f, format!("{v}; expected a positive finite number")));
                    }
                }
            }
            if let Some(fr) = s.friction {
                if fr.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                    return Err(err("sim.friction", format!("{fr:?}; expected three finite non-negative numbers [sliding, torsional, rolling]")));
                }
            }
            if let Some(c) = s.condim {
                if ![1, 3, 4, 6].contains(&c) {
                    return Err(err("sim.condim", format!("{c}; expected 1, 3, 4 or 6")));
                }
            }
        }
        Ok(())
    }
}

pub(crate) fn check_limits(what: &str, lo: f64, hi: f64) -> std::result::Result<(), String> {
    if !lo.is_finite() || !hi.is_finite() {
        return Err(format!("{what}: limits [{lo}, {hi}] must be finite numbers"));
    }
    if lo > hi {
        return Err(format!("{what}: lower limit {lo} is above upper limit {hi}"));
    }
    let max = super::urdf::MAX_ANGLE_RAD;
    if lo.abs() > max || hi.abs() > max {
        return Err(format!("{what}: limits [{lo}, {hi}] are beyond any joint; expected at most {max} rad (or m) in magnitude"));
    }
    Ok(())
}

fn check_origin(o: &OriginSpec) -> std::result::Result<(), String> {
    if o.xyz.iter().chain(o.rpy.iter()).any(|v| !v.is_finite()) {
        return Err(format!("xyz {:?} / rpy {:?} must be finite numbers", o.xyz, o.rpy));
    }
    let (max_len, max_ang) = (super::urdf::MAX_LENGTH_M, super::urdf::MAX_ANGLE_RAD);
    if o.xyz.iter().any(|v| v.abs() > max_len) || o.rpy.iter().any(|v| v.abs() > max_ang) {
        return Err(format!("xyz {:?} / rpy {:?} are beyond any robot; expected at most {max_len} m and {max_ang} rad in magnitude", o.xyz, o.rpy));
    }
    Ok(())
}

fn check_shape(s: &ShapeSpec) -> std::result::Result<(), String> {
    let bounded = |name: &str, v: f64, max: f64, unit: &str| {
        if v.is_finite() && v > 0.0 && v <= max {
            Ok(())
        } else {
            Err(format!("{name} = {v}; expected a positive number of at most {max}{unit}"))
        }
    };
    let length = |name: &str, v: f64| bounded(name, v, super::urdf::MAX_LENGTH_M, " m");
    match s {
        ShapeSpec::Box { size } => size.iter().try_for_each(|v| length("box size", *v)),
        ShapeSpec::Cylinder { radius, length: l } | ShapeSpec::Capsule { radius, length: l } => {
            length("radius", *radius)?;
            length("length", *l)
        }
        ShapeSpec::Sphere { radius } => length("radius", *radius),
        ShapeSpec::Mesh { scale, .. } => scale.iter().try_for_each(|v| bounded("mesh scale", *v, super::urdf::MAX_FACTOR, "")),
    }
}
