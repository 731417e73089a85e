//! URDF loading.
//!
//! Two passes over the file:
//! 1. roxmltree reads it with source positions. Every element is checked where
//!    it stands (attribute counts, finite numbers, limits, geometry), so an error
//!    names the line and column. Elements and namespaced attributes that URDF
//!    does not define (`<gazebo>`, `xacro:`/`drake:` extensions, ...) are skipped
//!    with a warning; undeclared namespace prefixes, which strict XML parsers
//!    reject, are declared on the fly.
//! 2. The remaining, URDF-only document goes through urdf-rs, whose `Robot` is
//!    the structure the model is built from. Meshes are loaded and scaled;
//!    `package://` URIs are resolved here (urdf-rs's own resolver needs ROS).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Rotation3, Translation3, Vector3};

use super::error::{EmbodimentError, Result};
use super::mesh::MeshCache;
use super::model::{Geometry, GeometryRole, JointKind, Pose64, Shape};
use super::tree::{RawJoint, RawLink, RawMimic, RawTree};

/// Options for reading one URDF.
pub struct UrdfOptions<'a> {
    /// `package://NAME` -> directory, already absolute.
    pub packages: &'a BTreeMap<String, PathBuf>,
    /// Per-joint `[lower, upper]` overrides.
    pub joint_limits: &'a BTreeMap<String, [f64; 2]>,
    /// Which of a link's geometries is the body (`urdf.geometry`).
    pub geometry: super::spec::GeometrySource,
}

/// The geometry element (`"collision"` or `"visual"`) that is the body of a link
/// with the given children, under `source`.
fn body_role(source: super::spec::GeometrySource, has_collision: bool, has_visual: bool) -> &'static str {
    use super::spec::GeometrySource::*;
    match source {
        Collision if has_collision || !has_visual => "collision",
        Visual if !has_visual && has_collision => "collision",
        _ => "visual",
    }
}

/// A URDF read into a tree, with the warnings it produced.
pub struct UrdfTree {
    pub tree: RawTree,
    pub warnings: Vec<String>,
    /// Every file read (the URDF and its meshes), for the body's content hash.
    pub files: Vec<PathBuf>,
}

const ROBOT_CHILDREN: &[&str] = &["link", "joint", "material", "transmission"];
const LINK_CHILDREN: &[&str] = &["inertial", "visual", "collision"];
const JOINT_CHILDREN: &[&str] = &["origin", "parent", "child", "axis", "calibration", "dynamics", "limit", "mimic", "safety_controller"];
const SHAPES: &[&str] = &["box", "cylinder", "sphere", "capsule", "mesh"];

/// RPY (URDF convention, fixed axes X then Y then Z) to a rotation.
/// Largest length (link offset, geometry size) a body may have, metres.
pub const MAX_LENGTH_M: f64 = 10.0;
/// Largest angle (an origin's rpy, a joint limit), radians.
pub const MAX_ANGLE_RAD: f64 = 100.0;
/// Largest mesh scale factor and mimic multiplier.
pub const MAX_FACTOR: f64 = 1000.0;

/// The magnitude bound of a URDF number: (largest absolute value, unit), by element and attribute.
fn magnitude_bound(tag: &str, attr: &str) -> Option<(f64, &'static str)> {
    match (tag, attr) {
        ("origin", "xyz") | (_, "size" | "radius" | "length") => Some((MAX_LENGTH_M, "m")),
        ("origin", "rpy") | ("limit", "lower" | "upper") | ("mimic", "offset") => Some((MAX_ANGLE_RAD, "rad (or m)")),
        (_, "scale" | "multiplier") | ("axis", "xyz") => Some((MAX_FACTOR, "")),
        _ => None,
    }
}

pub fn rpy_to_rotation(rpy: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose64 {
    Pose64::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rpy_to_rotation(rpy))
}

struct Checker<'a> {
    file: &'a Path,
    doc: &'a roxmltree::Document<'a>,
    warnings: Vec<String>,
}

impl<'a> Checker<'a> {
    fn pos(&self, node: roxmltree::Node) -> (usize, usize) {
        let p = self.doc.text_pos_at(node.range().start);
        (p.row as usize, p.col as usize)
    }
    fn err(&self, node: roxmltree::Node, msg: impl Into<String>) -> EmbodimentError {
        let (l, c) = self.pos(node);
        EmbodimentError::at(self.file, l, c, msg)
    }
    fn warn(&mut self, node: roxmltree::Node, msg: String) {
        let (l, c) = self.pos(node);
        self.warnings.push(format!("{}:{}:{}: {}", self.file.display(), l, c, msg));
    }

    /// `n` whitespace-separated finite numbers from an attribute.
    fn numbers(&self, node: roxmltree::Node, attr: &str, n: usize) -> Result<Option<Vec<f64>>> {
        let Some(text) = node.attribute(attr) else { return Ok(None) };
        let vals: Vec<&str> = text.split_whitespace().collect();
        let bad =
            || self.err(node, format!("<{}> attribute {attr}=\"{text}\": expected {n} finite number{}", node.tag_name().name(), if n == 1 { "" } else { "s" }));
        if vals.len() != n {
            return Err(bad());
        }
        let mut out = Vec::with_capacity(n);
        let limit = magnitude_bound(node.tag_name().name(), attr);
        for v in vals {
            let x: f64 = v.parse().map_err(|_| bad())?;
            if !x.is_finite() {
                return Err(bad());
            }
            if let Some((max, unit)) = limit {
                if x.abs() > max {
                    return Err(self.err(
                        node,
                        format!(
                            "<{}> attribute {attr}=\"{text}\": {x} is beyond any robot; expected at most {max} {unit} in magnitude",
                            node.tag_name().name()
                        ),
                    ));
                }
            }
            out.push(x);
        }
        Ok(Some(out))
    }
    fn number(&self, node: roxmltree::Node, attr: &str) -> Result<Option<f64>> {
        Ok(self.numbers(node, attr, 1)?.map(|v| v[0]))
    }
    fn positive(&self, node: roxmltree::Node, attr: &str) -> Result<f64> {
        match self.number(node, attr)? {
            Some(v) if v > 0.0 => Ok(v),
            Some(v) => Err(self.err(node, format!("<{}> {attr}=\"{v}\": expected a positive length in metres", node.tag_name().name()))),
            None => Err(self.err(node, format!("<{}> needs the attribute {attr}", node.tag_name().name()))),
        }
    }
    fn required_attr<'n>(&self, node: roxmltree::Node<'n, 'n>, attr: &str) -> Result<&'n str> {
        node.attribute(attr).ok_or_else(|| self.err(node, format!("<{}> needs the attribute `{attr}`", node.tag_name().name())))
    }
    fn origin(&self, parent: roxmltree::Node) -> Result<Pose64> {
        match child(parent, "origin") {
            None => Ok(Pose64::identity()),
            Some(o) => {
                let xyz = self.numbers(o, "xyz", 3)?.unwrap_or(vec![0.0; 3]);
                let rpy = self.numbers(o, "rpy", 3)?.unwrap_or(vec![0.0; 3]);
                Ok(pose_from_xyz_rpy([xyz[0], xyz[1], xyz[2]], [rpy[0], rpy[1], rpy[2]]))
            }
        }
    }
    /// Warns about and skips child elements not in `known`; returns whether the element is namespaced.
    fn check_children(&mut self, node: roxmltree::Node, known: &[&str]) {
        for c in node.children().filter(|c| c.is_element()) {
            let tag = c.tag_name();
            if tag.namespace().is_some() || !known.contains(&tag.name()) {
                let msg = format!("skipped <{}> inside <{}>: not an element URDF defines here", qualified(c), node.tag_name().name());
                self.warn(c, msg);
            }
        }
    }
}

fn qualified(n: roxmltree::Node) -> String {
    let t = n.tag_name();
    match n.lookup_prefix(t.namespace().unwrap_or("")) {
        Some(p) if t.namespace().is_some() => format!("{p}:{}", t.name()),
        _ => t.name().to_string(),
    }
}

fn urdf_elem(n: &roxmltree::Node, name: &str) -> bool {
    n.is_element() && n.tag_name().namespace().is_none() && n.tag_name().name() == name
}

fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children().find(|c| urdf_elem(c, name))
}

/// Declares undeclared namespace prefixes on the root element, keeping line numbers intact.
fn parse_lenient(file: &Path, text: &str) -> Result<(String, Vec<String>)> {
    let mut text = text.to_string();
    let mut declared = Vec::new();
    for _ in 0..64 {
        match roxmltree::Document::parse(&text) {
            Ok(_) => return Ok((text, declared)),
            Err(roxmltree::Error::UnknownNamespace(prefix, _)) if !declared.contains(&prefix.to_string()) => {
                let prefix = prefix.to_string();
                let Some(at) = text.find("<robot").map(|i| i + "<robot".len()) else {
                    break;
                };
                text.insert_str(at, &format!(" xmlns:{prefix}=\"urn:kite:undeclared:{prefix}\""));
                declared.push(prefix);
            }
            Err(e) => {
                let p = e.pos();
                return Err(EmbodimentError::at(file, p.row as usize, p.col as usize, format!("not well-formed XML: {e}")));
            }
        }
    }
    let doc_err = roxmltree::Document::parse(&text).err();
    match doc_err {
        Some(e) => {
            let p = e.pos();
            Err(EmbodimentError::at(file, p.row as usize, p.col as usize, format!("not well-formed XML: {e}")))
        }
        None => Ok((text, declared)),
    }
}

/// Writes `node` back as XML with only URDF elements and un-namespaced attributes.
fn write_clean(node: roxmltree::Node, out: &mut String, known: &dyn Fn(&roxmltree::Node) -> bool) {
    out.push('<');
    out.push_str(node.tag_name().name());
    for a in node.attributes().filter(|a| a.namespace().is_none()) {
        out.push(' ');
        out.push_str(a.name());
        out.push_str("=\"");
        for ch in a.value().chars() {
            match ch {
                '&' => out.push_str("&amp;"),
                '<' => out.push_str("&lt;"),
                '"' => out.push_str("&quot;"),
                c => out.push(c),
            }
        }
        out.push('"');
    }
    // URDF requires effort and velocity on <limit>; many published files omit them
    // (the first pass warned). urdf-rs insists, so they are filled in as 0 (unknown).
    if node.tag_name().name() == "limit" {
        for a in ["effort", "velocity"] {
            if node.attribute(a).is_none() {
                out.push_str(&format!(" {a}=\"0\""));
            }
        }
    }
    out.push('>');
    for c in node.children().filter(|c| c.is_element() && known(c)) {
        write_clean(c, out, known);
    }
    out.push_str("</");
    out.push_str(node.tag_name().name());
    out.push('>');
}

pub fn load_urdf(path: &Path, opts: &UrdfOptions, meshes: &mut MeshCache) -> Result<UrdfTree> {
    let raw = crate::io::read_input_file(path, crate::io::MAX_MODEL_FILE_BYTES).map_err(|e| EmbodimentError::io(path, "the URDF file", &e))?;
    let text = String::from_utf8(raw).map_err(|e| EmbodimentError::new(path, format!("not UTF-8 text: {e}")))?;
    let (text, declared) = parse_lenient(path, &text)?;
    let doc = roxmltree::Document::parse(&text).expect("checked by parse_lenient");
    let mut ck = Checker { file: path, doc: &doc, warnings: Vec::new() };
    for p in &declared {
        ck.warnings.push(format!("{}: namespace prefix `{p}:` is used but never declared; its elements are skipped", path.display()));
    }
    let root = doc.root_element();
    if !urdf_elem(&root, "robot") {
        return Err(ck.err(root, format!("not a URDF: the root element is <{}>, expected <robot>", qualified(root))));
    }
    let robot_name = root.attribute("name").unwrap_or("robot").to_string();

    // Element-level checks with positions.
    let mut positions = std::collections::HashMap::new();
    for c in root.children().filter(|c| c.is_element()) {
        let known = c.tag_name().namespace().is_none() && ROBOT_CHILDREN.contains(&c.tag_name().name());
        if !known {
            let msg = format!("skipped <{}>: not an element URDF defines", qualified(c));
            ck.warn(c, msg);
            continue;
        }
        match c.tag_name().name() {
            "link" => {
                let name = ck.required_attr(c, "name")?;
                positions.insert(format!("link:{name}"), ck.pos(c));
                ck.check_children(c, LINK_CHILDREN);
                let has_collision = c.children().any(|g| urdf_elem(&g, "collision"));
                let has_visual = c.children().any(|g| urdf_elem(&g, "visual"));
                let role = body_role(opts.geometry, has_collision, has_visual);
                for g in c.children().filter(|g| urdf_elem(g, "visual") || urdf_elem(g, "collision")) {
                    ck.origin(g)?;
                    let Some(geom) = child(g, "geometry") else {
                        return Err(ck.err(g, format!("<{}> in link `{name}` has no <geometry>", g.tag_name().name())));
                    };
                    let shapes: Vec<_> = geom.children().filter(|s| s.is_element()).collect();
                    let known_shapes: Vec<_> = shapes.iter().filter(|s| SHAPES.iter().any(|k| urdf_elem(s, k))).collect();
                    if known_shapes.is_empty() {
                        match shapes.first() {
                            Some(s) => {
                                return Err(ck.err(
                                    *s,
                                    format!("unknown geometry <{}> in link `{name}`; expected one of box, cylinder, sphere, capsule, mesh", qualified(*s)),
                                ))
                            }
                            None => {
                                return Err(ck.err(geom, format!("<geometry> in link `{name}` is empty; expected one of box, cylinder, sphere, capsule, mesh")))
                            }
                        }
                    }
                    if known_shapes.len() > 1 {
                        return Err(ck.err(geom, format!("<geometry> in link `{name}` holds {} shapes; expected exactly one", known_shapes.len())));
                    }
                    let s = *known_shapes[0];
                    match s.tag_name().name() {
                        "box" => {
                            let size = ck.numbers(s, "size", 3)?.ok_or_else(|| ck.err(s, "<box> needs the attribute size=\"x y z\""))?;
                            if size.iter().any(|v| *v <= 0.0) {
                                return Err(ck.err(s, format!("<box> size {size:?}: expected positive lengths in metres")));
                            }
                        }
                        "sphere" => {
                            ck.positive(s, "radius")?;
                        }
                        "cylinder" | "capsule" => {
                            ck.positive(s, "radius")?;
                            ck.positive(s, "length")?;
                        }
                        _ => {
                            let f = ck.required_attr(s, "filename")?;
                            if let Err(ext) = super::mesh::supported_extension(Path::new(f)) {
                                if g.tag_name().name() != role {
                                    let msg = format!(
                                        "link `{name}`: <{}> mesh {f:?} left out: unsupported format `.{ext}` (the link's <{role}> geometry is its body)",
                                        g.tag_name().name()
                                    );
                                    ck.warn(s, msg);
                                } else {
                                    return Err(ck.err(
                                        s,
                                        format!("link `{name}`: unsupported mesh format `.{ext}` in {f:?}; expected {}", super::mesh::supported_list()),
                                    ));
                                }
                            }
                            if let Some(sc) = ck.numbers(s, "scale", 3)? {
                                if sc.contains(&0.0) {
                                    return Err(ck.err(s, format!("<mesh> scale {sc:?}: a zero scale flattens the mesh")));
                                }
                            }
                        }
                    }
                }
            }
            "joint" => {
                let name = ck.required_attr(c, "name")?;
                positions.insert(format!("joint:{name}"), ck.pos(c));
                ck.check_children(c, JOINT_CHILDREN);
                let ty = ck.required_attr(c, "type")?;
                match ty {
                    "revolute" | "continuous" | "prismatic" | "fixed" => {}
                    "floating" | "planar" => {
                        return Err(ck.err(c, format!("joint `{name}` has type `{ty}`, which KITE does not support inside a body; expected revolute, continuous, prismatic or fixed (give the body `base: floating` instead)")))
                    }
                    other => {
                        return Err(ck.err(c, format!("joint `{name}` has unknown type `{other}`; expected revolute, continuous, prismatic or fixed")))
                    }
                }
                for tag in ["parent", "child"] {
                    let n = child(c, tag).ok_or_else(|| ck.err(c, format!("joint `{name}` has no <{tag} link=\"...\"/>")))?;
                    ck.required_attr(n, "link")?;
                }
                ck.origin(c)?;
                if let Some(a) = child(c, "axis") {
                    if let Some(v) = ck.numbers(a, "xyz", 3)? {
                        let zero = Vector3::new(v[0], v[1], v[2]).norm() < 1e-12;
                        if zero && ty == "fixed" {
                            // A fixed joint has no axis to speak of; vendors' files carry a zero one.
                            ck.warn(a, format!("joint `{name}`: axis xyz=\"0 0 0\" on a fixed joint, ignored"));
                        } else if zero {
                            return Err(ck.err(a, format!("joint `{name}`: axis xyz=\"0 0 0\" has no direction")));
                        }
                    }
                }
                let limit = child(c, "limit");
                if matches!(ty, "revolute" | "prismatic") && limit.is_none() {
                    return Err(ck.err(c, format!("{ty} joint `{name}` has no <limit lower=\"...\" upper=\"...\"/>; URDF requires one")));
                }
                if let Some(l) = limit {
                    let missing: Vec<&str> = ["effort", "velocity"].into_iter().filter(|a| l.attribute(*a).is_none()).collect();
                    if !missing.is_empty() && ty != "fixed" {
                        let msg = format!("joint `{name}`: <limit> has no {} (URDF requires it); taken as unknown", missing.join(" or "));
                        ck.warn(l, msg);
                    }
                    let lo = ck.number(l, "lower")?.unwrap_or(0.0);
                    let hi = ck.number(l, "upper")?.unwrap_or(0.0);
                    if ty != "continuous" && lo > hi {
                        return Err(ck.err(l, format!("joint `{name}`: lower limit {lo} is above upper limit {hi}")));
                    }
                    for attr in ["effort", "velocity"] {
                        if let Some(v) = ck.number(l, attr)? {
                            if v < 0.0 {
                                return Err(ck.err(l, format!("joint `{name}`: {attr}=\"{v}\" is negative")));
                            }
                        }
                    }
                }
                if let Some(m) = child(c, "mimic") {
                    let leader = ck.required_attr(m, "joint")?;
                    if leader == name {
                        return Err(ck.err(m, format!("joint `{name}` mimics itself")));
                    }
                    ck.number(m, "multiplier")?;
                    ck.number(m, "offset")?;
                }
            }
            _ => {}
        }
    }

    // Second pass: urdf-rs on the URDF-only document.
    let known = |n: &roxmltree::Node| -> bool {
        if n.tag_name().namespace().is_some() {
            return false;
        }
        let parent = n.parent_element().map(|p| p.tag_name().name().to_string()).unwrap_or_default();
        let name = n.tag_name().name();
        match parent.as_str() {
            "robot" => ROBOT_CHILDREN.contains(&name) && name != "transmission",
            "link" => LINK_CHILDREN.contains(&name),
            "joint" => JOINT_CHILDREN.contains(&name),
            _ => true,
        }
    };
    let mut clean = String::with_capacity(text.len());
    write_clean(root, &mut clean, &known);
    let robot = urdf_rs::read_from_string(&clean).map_err(|e| EmbodimentError::new(path, format!("invalid URDF: {e}")))?;

    let base_dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mut files = vec![path.to_path_buf()];
    let mut links = Vec::with_capacity(robot.links.len());
    for l in &robot.links {
        let key = format!("link:{}", l.name);
        let mut convert = |origin: &urdf_rs::Pose, g: &urdf_rs::Geometry, role: GeometryRole| -> Result<Geometry> {
            let shape = match g {
                urdf_rs::Geometry::Box { size } => Shape::Box { size: Vector3::new(size[0], size[1], size[2]) },
                urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder { radius: *radius, length: *length },
                urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule { radius: *radius, length: *length },
                urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let scale = scale.map(|s| [s[0], s[1], s[2]]).unwrap_or([1.0; 3]);
                    let file = resolve_uri(filename, &base_dir, opts.packages).map_err(|m| {
                        let (line, col) = positions.get(&key).copied().unwrap_or((0, 0));
                        EmbodimentError::at(path, line, col, format!("link `{}`: {m}", l.name))
                    })?;
                    let mesh = meshes.load(&file, scale).map_err(|e| {
                        let (line, col) = positions.get(&key).copied().unwrap_or((0, 0));
                        EmbodimentError::at(path, line, col, format!("link `{}`: mesh {filename:?}: {}", l.name, e))
                    })?;
                    files.push(file);
                    Shape::Mesh(mesh)
                }
            };
            Ok(Geometry { origin: pose_from_xyz_rpy(*origin.xyz, *origin.rpy), shape, role })
        };
        let role = body_role(opts.geometry, !l.collision.is_empty(), !l.visual.is_empty());
        // The body's geometry must load; the other role's is read where it can be
        // (visual meshes draw the pictures) and a file that cannot is a warning.
        let mut tolerant =
            |origin: &urdf_rs::Pose, g: &urdf_rs::Geometry, r: GeometryRole, out: &mut Vec<Geometry>, warnings: &mut Vec<String>| -> Result<()> {
                let element = if r == GeometryRole::Collision { "collision" } else { "visual" };
                if element == role {
                    out.push(convert(origin, g, r)?);
                    return Ok(());
                }
                if let urdf_rs::Geometry::Mesh { filename, .. } = g {
                    if super::mesh::supported_extension(Path::new(filename)).is_err() {
                        return Ok(()); // warned by the first pass
                    }
                }
                match convert(origin, g, r) {
                    Ok(geom) => out.push(geom),
                    Err(e) => warnings.push(format!("{e} (left out: the link's <{role}> geometry is its body)")),
                }
                Ok(())
            };
        let mut collision = Vec::new();
        let mut visual = Vec::new();
        let mut link_warnings = Vec::new();
        if role == "collision" {
            for c in &l.collision {
                tolerant(&c.origin, &c.geometry, GeometryRole::Collision, &mut collision, &mut link_warnings)?;
            }
        }
        for v in &l.visual {
            tolerant(&v.origin, &v.geometry, GeometryRole::Visual, &mut visual, &mut link_warnings)?;
        }
        ck.warnings.extend(link_warnings);
        let geometry = if role == "collision" { collision } else { visual.clone() };
        links.push(RawLink { name: l.name.clone(), geometry, visual });
    }

    let mut joints = Vec::with_capacity(robot.joints.len());
    for j in &robot.joints {
        let axis = {
            let a = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]).normalize();
            [a.x, a.y, a.z]
        };
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute => JointKind::Revolute { axis },
            urdf_rs::JointType::Continuous => JointKind::Continuous { axis },
            urdf_rs::JointType::Prismatic => JointKind::Prismatic { axis },
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            _ => unreachable!("rejected by the first pass"),
        };
        let (mut lo, mut hi) = match kind {
            JointKind::Continuous { .. } => (-std::f64::consts::PI, std::f64::consts::PI),
            _ => (j.limit.lower, j.limit.upper),
        };
        if let Some([l, h]) = opts.joint_limits.get(&j.name) {
            lo = *l;
            hi = *h;
        }
        let (lower, upper) = if kind == JointKind::Fixed { (vec![], vec![]) } else { (vec![lo], vec![hi]) };
        let positive = |v: f64| (v > 0.0).then_some(v);
        joints.push(RawJoint {
            name: j.name.clone(),
            kind,
            parent: j.parent.link.clone(),
            child: j.child.link.clone(),
            origin: pose_from_xyz_rpy(*j.origin.xyz, *j.origin.rpy),
            lower,
            upper,
            velocity_limit: positive(j.limit.velocity),
            effort_limit: positive(j.limit.effort),
            mimic: j.mimic.as_ref().map(|m| RawMimic { leader: m.joint.clone(), multiplier: m.multiplier.unwrap_or(1.0), offset: m.offset.unwrap_or(0.0) }),
            locked: None,
        });
    }
    for name in opts.joint_limits.keys() {
        if !joints.iter().any(|j| &j.name == name) {
            return Err(EmbodimentError::new(path, format!("joint_limits names joint `{name}`, which this URDF does not have")));
        }
    }
    let tree = RawTree { name: robot_name, file: path.to_path_buf(), links, joints, positions };
    Ok(UrdfTree { tree, warnings: ck.warnings, files })
}

/// Resolves a URDF mesh filename: `package://NAME/rest`, `file://abs`, or a path relative to the URDF.
pub fn resolve_uri(uri: &str, base_dir: &Path, packages: &BTreeMap<String, PathBuf>) -> std::result::Result<PathBuf, String> {
    if let Some(rest) = uri.strip_prefix("package://") {
        let (pkg, sub) = rest.split_once('/').ok_or_else(|| format!("{uri:?}: expected package://NAME/path"))?;
        let mut tried = Vec::new();
        if let Some(dir) = packages.get(pkg) {
            let p = dir.join(sub);
            if p.exists() {
                return Ok(p);
            }
            tried.push(p);
        } else {
            // A directory named after the package among the URDF's ancestors, then ROS_PACKAGE_PATH.
            let mut candidates: Vec<PathBuf> = base_dir.ancestors().map(|a| a.join(pkg)).collect();
            candidates.extend(base_dir.ancestors().filter(|a| a.file_name().is_some_and(|n| n == pkg)).map(Path::to_path_buf));
            if let Ok(rpp) = std::env::var("ROS_PACKAGE_PATH") {
                candidates.extend(std::env::split_paths(&rpp).map(|d| d.join(pkg)));
            }
            for c in candidates {
                let p = c.join(sub);
                if p.exists() {
                    return Ok(p);
                }
                tried.push(p);
            }
        }
        let hint = if packages.contains_key(pkg) {
            String::new()
        } else {
            format!("; map the package in the body YAML: `urdf: {{ packages: {{ {pkg}: <directory> }} }}`")
        };
        let shown: Vec<String> = tried.iter().take(3).map(|p| p.display().to_string()).collect();
        return Err(format!("mesh {uri:?} not found (tried {}){hint}", shown.join(", ")));
    }
    let p = match uri.strip_prefix("file://") {
        Some(abs) => PathBuf::from(abs),
        None => base_dir.join(uri),
    };
    if p.exists() {
        Ok(p)
    } else {
        Err(format!("mesh file {} not found", p.display()))
    }
}

/// Shared for tools: a shape from the YAML spec.
pub(crate) fn shape_from_spec(spec: &super::spec::ShapeSpec, base_dir: &Path, meshes: &mut MeshCache) -> std::result::Result<(Shape, Option<PathBuf>), String> {
    use super::spec::ShapeSpec as S;
    Ok(match spec {
        S::Box { size } => (Shape::Box { size: Vector3::from(*size) }, None),
        S::Cylinder { radius, length } => (Shape::Cylinder { radius: *radius, length: *length }, None),
        S::Capsule { radius, length } => (Shape::Capsule { radius: *radius, length: *length }, None),
        S::Sphere { radius } => (Shape::Sphere { radius: *radius }, None),
        S::Mesh { path, scale } => {
            let p = base_dir.join(path);
            let m: Arc<_> = meshes.load(&p, *scale).map_err(|e| e.to_string())?;
            (Shape::Mesh(m), Some(p))
        }
    })
}
