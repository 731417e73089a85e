//! Stage 1: bodies. An embodiment YAML (`embodiments/<name>.yaml`) becomes a
//! [`KinematicModel`] with a configuration layout, limits, geometry, the joint
//! mask relation and batched forward kinematics (paper Sec. 3.1, appendix A.1).
//!
//! Kinds: `urdf` (any URDF, vendors' files with meshes included), `mano` (the
//! MANO hand model format), `composite` (a body plus rigid tools).

pub mod error;
pub mod fk;
pub mod mano;
pub mod mesh;
pub mod model;
pub mod spec;
pub mod summary;
pub mod tree;
pub mod urdf;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use sha2::{Digest, Sha256};

pub use error::{EmbodimentError, Result};
pub use fk::{rotation_from_6d, rotation_to_6d, FkPlan, Pose, Real};
pub use model::{BaseKind, BodyKind, ConfigLayout, JointDrive, JointKind, KinematicModel, Shape, FLOATING_BASE_DOF};
pub use spec::EmbodimentSpec;

use mano::{ManoModel, ManoSkin, MANO_JOINTS, MANO_JOINT_NAMES};
use mesh::MeshCache;
use model::{Geometry, GeometryRole};
use spec::KindSpec;
use tree::{RawJoint, RawLink, RawTree};

/// A loaded body: its YAML spec, kinematic model, and provenance.
#[derive(Debug, Clone)]
pub struct Embodiment {
    pub path: PathBuf,
    pub spec: EmbodimentSpec,
    pub model: KinematicModel,
    /// Links whose surface may touch objects (indices into `model.links`).
    pub contact_links: Vec<usize>,
    /// Non-fatal findings (skipped URDF extensions, ...).
    pub warnings: Vec<String>,
    /// SHA-256 over the YAML and every file it pulled in (URDF, meshes, MANO model).
    pub content_hash: String,
    pub source_files: Vec<PathBuf>,
}

struct Loaded {
    spec: EmbodimentSpec,
    tree: RawTree,
    skin: Option<ManoSkin>,
    files: Vec<PathBuf>,
    warnings: Vec<String>,
}

impl Embodiment {
    /// Loads `embodiments/<name>.yaml` and everything it names.
    pub fn load(path: impl AsRef<Path>) -> Result<Embodiment> {
        let path = path.as_ref();
        let mut meshes = MeshCache::default();
        let loaded = load_tree(path, &mut meshes, 0)?;
        let base = match loaded.spec.base {
            spec::BaseSpec::Floating => BaseKind::Floating,
            spec::BaseSpec::Fixed => BaseKind::Fixed,
        };
        let kind = match loaded.spec.kind {
            KindSpec::Urdf => BodyKind::Urdf,
            KindSpec::Mano => BodyKind::Mano,
            KindSpec::Composite => BodyKind::Composite,
        };
        let mut model = loaded.tree.build(kind, base, None)?;
        if let Some(mut skin) = loaded.skin {
            for (k, name) in MANO_JOINT_NAMES.iter().enumerate() {
                skin.link_of_joint[k] = model.link_index(name).expect("MANO links are named after joints");
                if k > 0 {
                    let j = model.joint_index(name).expect("MANO joints are named after their child link");
                    let JointDrive::Config { offset } = model.joints[j].drive else { unreachable!("MANO ball joints are independent") };
                    skin.slot_of_joint[k] = offset;
                }
            }
            model.skin = Some(Arc::new(skin));
        }
        model.name = loaded.spec.name.clone();
        let contact_links = contact_links(path, &loaded.spec, &model)?;
        let mut hasher = Sha256::new();
        for f in &loaded.files {
            let bytes = std::fs::read(f).map_err(|e| EmbodimentError::io(f, "a body file", &e))?;
            hasher.update((bytes.len() as u64).to_le_bytes());
            hasher.update(&bytes);
        }
        let content_hash: String = hasher.finalize().iter().map(|b| format!("{b:02x}")).collect();
        warn_once(&content_hash, &loaded.warnings);
        Ok(Embodiment {
            path: path.to_path_buf(),
            spec: loaded.spec,
            model,
            contact_links,
            warnings: loaded.warnings,
            content_hash,
            source_files: loaded.files,
        })
    }
}

/// Logs a body's load warnings the first time that body (by content) is loaded
/// in this process: a command that loads one body several times warns once.
fn warn_once(content_hash: &str, warnings: &[String]) {
    static SEEN: std::sync::OnceLock<std::sync::Mutex<std::collections::HashSet<String>>> = std::sync::OnceLock::new();
    if warnings.is_empty() {
        return;
    }
    let first = SEEN.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner()).insert(content_hash.to_string());
    if first {
        for w in warnings {
            tracing::warn!("{w}");
        }
    }
}

fn read_spec(path: &Path) -> Result<EmbodimentSpec> {
    let text = crate::io::read_yaml_input(path).map_err(|e| EmbodimentError::io(path, "the embodiment YAML", &e))?;
    EmbodimentSpec::from_yaml(path, &text)
}

fn load_tree(path: &Path, meshes: &mut MeshCache, depth: usize) -> Result<Loaded> {
    if depth > 8 {
        return Err(EmbodimentError::new(path, "composite bodies nest more than 8 deep (a composite that includes itself?)"));
    }
    let spec = read_spec(path)?;
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mut files = vec![path.to_path_buf()];
    match spec.kind {
        KindSpec::Urdf => {
            let u = spec.urdf.as_ref().expect("validated");
            let packages: BTreeMap<String, PathBuf> = u.packages.iter().map(|(k, v)| (k.clone(), dir.join(v))).collect();
            let urdf_path = dir.join(&u.path);
            let opts = urdf::UrdfOptions { packages: &packages, joint_limits: &u.joint_limits, geometry: u.geometry };
            let t = urdf::load_urdf(&urdf_path, &opts, meshes).map_err(|e| {
                if e.file == urdf_path && !urdf_path.exists() {
                    EmbodimentError::new(path, format!("field `urdf.path`: {} does not exist", urdf_path.display()))
                } else {
                    e
                }
            })?;
            files.extend(t.files);
            Ok(Loaded { spec, tree: t.tree, skin: None, files, warnings: t.warnings })
        }
        KindSpec::Mano => {
            let m = spec.mano.as_ref().expect("validated");
            let model_path = dir.join(&m.model);
            if !model_path.exists() {
                return Err(EmbodimentError::new(path, format!("field `mano.model`: {} does not exist", model_path.display())));
            }
            let mano = ManoModel::load_npz(&model_path)?;
            if m.betas.len() > mano.n_betas {
                return Err(EmbodimentError::new(
                    path,
                    format!("field `mano.betas`: {} values, but the model has {} shape blend shapes", m.betas.len(), mano.n_betas),
                ));
            }
            let mut lower = [[0.0; 3]; 15];
            let mut upper = [[0.0; 3]; 15];
            for k in 1..MANO_JOINTS {
                for c in 0..3 {
                    lower[k - 1][c] = mano.hands_mean[3 * (k - 1) + c] + m.pose_limits[0];
                    upper[k - 1][c] = mano.hands_mean[3 * (k - 1) + c] + m.pose_limits[1];
                }
            }
            for (name, l) in &m.joint_limits {
                let k = MANO_JOINT_NAMES.iter().position(|n| n == name).filter(|&k| k > 0).ok_or_else(|| {
                    EmbodimentError::new(
                        path,
                        format!("field `mano.joint_limits`: `{name}` is not a MANO finger joint; expected one of {}", MANO_JOINT_NAMES[1..].join(", ")),
                    )
                })?;
                lower[k - 1] = l.lower;
                upper[k - 1] = l.upper;
            }
            let tree = mano.tree(&model_path, &m.betas, &lower, &upper);
            let skin = ManoSkin::new(&mano, &m.betas);
            files.push(model_path);
            Ok(Loaded { spec, tree, skin: Some(skin), files, warnings: Vec::new() })
        }
        KindSpec::Composite => {
            let c = spec.composite.as_ref().expect("validated");
            let base_path = dir.join(&c.body);
            if !base_path.exists() {
                return Err(EmbodimentError::new(path, format!("field `composite.body`: {} does not exist", base_path.display())));
            }
            let inner = load_tree(&base_path, meshes, depth + 1)?;
            if inner.skin.is_some() {
                return Err(EmbodimentError::new(path, "field `composite.body`: a composite must build on a URDF or composite body, not a MANO hand"));
            }
            let mut tree = inner.tree;
            tree.file = path.to_path_buf();
            tree.positions.clear();
            for (name, value) in &c.lock {
                let j = tree
                    .joints
                    .iter_mut()
                    .find(|j| &j.name == name)
                    .ok_or_else(|| EmbodimentError::new(path, format!("field `composite.lock`: joint `{name}` is not in {}", base_path.display())))?;
                if j.kind.dof() != 1 || j.mimic.is_some() {
                    return Err(EmbodimentError::new(
                        path,
                        format!(
                            "field `composite.lock`: joint `{name}` is {}; only independent one-DOF joints can be locked",
                            if j.mimic.is_some() { "a mimic joint" } else { j.kind.name() }
                        ),
                    ));
                }
                if *value < j.lower[0] || *value > j.upper[0] {
                    return Err(EmbodimentError::new(
                        path,
                        format!("field `composite.lock`: {value} for joint `{name}` is outside its limits [{}, {}]", j.lower[0], j.upper[0]),
                    ));
                }
                j.locked = Some(*value);
            }
            for t in &c.tools {
                if tree.links.iter().any(|l| l.name == t.name) {
                    return Err(EmbodimentError::new(path, format!("field `composite.tools`: tool name `{}` is already a link of the body", t.name)));
                }
                if !tree.links.iter().any(|l| l.name == t.link) {
                    return Err(EmbodimentError::new(
                        path,
                        format!("field `composite.tools.{}.link`: `{}` is not a link of {}", t.name, t.link, base_path.display()),
                    ));
                }
                let mut geometry = Vec::new();
                for g in &t.geometry {
                    let (shape, file) = urdf::shape_from_spec(&g.shape, &dir, meshes)
                        .map_err(|m| EmbodimentError::new(path, format!("field `composite.tools.{}.geometry`: {m}", t.name)))?;
                    files.extend(file);
                    geometry.push(Geometry { origin: urdf::pose_from_xyz_rpy(g.origin.xyz, g.origin.rpy), shape, role: GeometryRole::Collision });
                }
                tree.links.push(RawLink { name: t.name.clone(), geometry: geometry.clone(), visual: geometry });
                tree.joints.push(RawJoint {
                    name: format!("{}_mount", t.name),
                    kind: JointKind::Fixed,
                    parent: t.link.clone(),
                    child: t.name.clone(),
                    origin: urdf::pose_from_xyz_rpy(t.origin.xyz, t.origin.rpy),
                    lower: vec![],
                    upper: vec![],
                    velocity_limit: None,
                    effort_limit: None,
                    mimic: None,
                    locked: None,
                });
            }
            files.extend(inner.files);
            Ok(Loaded { spec, tree, skin: None, files, warnings: inner.warnings })
        }
    }
}

fn contact_links(path: &Path, spec: &EmbodimentSpec, model: &KinematicModel) -> Result<Vec<usize>> {
    let find = |name: &str, field: &str| {
        model.link_index(name).ok_or_else(|| EmbodimentError::new(path, format!("field `{field}`: `{name}` is not a link of this body")))
    };
    let mut links: Vec<usize> = match &spec.contact.links {
        Some(names) => names.iter().map(|n| find(n, "contact.links")).collect::<Result<_>>()?,
        None if model.skin.is_some() => (0..model.links.len()).collect(),
        None => (0..model.links.len()).filter(|&l| !model.links[l].geometry.is_empty()).collect(),
    };
    for n in &spec.contact.exclude {
        let l = find(n, "contact.exclude")?;
        links.retain(|&x| x != l);
    }
    links.sort_unstable();
    links.dedup();
    Ok(links)
}
