//! Mesh files, scaled, merged into one triangle mesh per file, and cached so a
//! mesh shared by several links is read once: STL (ascii/binary) and COLLADA DAE
//! through the mesh-loader crate, Wavefront OBJ through tobj (every face form,
//! `v`, `v/vt`, `v//vn`, `v/vt/vn`, mixed in one file, which mesh-loader refuses),
//! glTF 2.0 (`.gltf` with external or embedded buffers, binary `.glb`) through
//! the gltf crate, with the node transforms of its default scene applied and its
//! coordinates taken as they are (metres; no Y-up conversion, as URDF tools do).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Point3;

use super::model::TriMesh;

#[derive(Default)]
pub struct MeshCache {
    meshes: HashMap<(PathBuf, [u64; 3]), Arc<TriMesh>>,
}

impl MeshCache {
    /// Loads `path` scaled by `scale`; the error says what is wrong with the file.
    pub fn load(&mut self, path: &Path, scale: [f64; 3]) -> Result<Arc<TriMesh>, String> {
        let key = (path.to_path_buf(), scale.map(f64::to_bits));
        if let Some(m) = self.meshes.get(&key) {
            return Ok(m.clone());
        }
        let mesh = Arc::new(load_mesh(path, scale)?);
        self.meshes.insert(key, mesh.clone());
        Ok(mesh)
    }
}

/// Mesh file extensions the loader reads.
pub const SUPPORTED: [&str; 5] = ["stl", "obj", "dae", "glb", "gltf"];

/// A mesh file's extension, lower case, when the loader reads it; `Err` holds
/// the extension it does not (`""` for none).
pub fn supported_extension(path: &Path) -> Result<String, String> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    if SUPPORTED.contains(&ext.as_str()) {
        Ok(ext)
    } else {
        Err(ext)
    }
}

/// The formats the loader reads, for messages: `.stl, .obj, ...`.
pub fn supported_list() -> String {
    SUPPORTED.map(|e| format!(".{e}")).join(", ")
}

/// One mesh of a file: its vertices (file units, before the URDF scale) and triangles.
struct Part {
    vertices: Vec<[f64; 3]>,
    faces: Vec<[u32; 3]>,
}

pub fn load_mesh(path: &Path, scale: [f64; 3]) -> Result<TriMesh, String> {
    let ext = supported_extension(path).map_err(|ext| format!("{}: unsupported mesh format `.{ext}`; expected {}", path.display(), supported_list()))?;
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if bytes.is_empty() {
        return Err(format!("{}: the mesh file is empty", path.display()));
    }
    let parts = match ext.as_str() {
        "obj" => obj_parts(path, &bytes)?,
        "glb" | "gltf" => gltf_parts(path, &bytes)?,
        _ => {
            let loader = mesh_loader::Loader::default();
            // mesh-loader can panic on some malformed inputs; a bad file must be an error, not a crash.
            let scene = std::panic::catch_unwind(|| loader.load_from_slice(&bytes, path))
                .map_err(|_| format!("{}: the mesh parser failed on this file (malformed {ext})", path.display()))?
                .map_err(|e| format!("{}: cannot parse mesh: {e}", path.display()))?;
            scene.meshes.iter().map(|m| Part { vertices: m.vertices.iter().map(|v| v.map(f64::from)).collect(), faces: m.faces.clone() }).collect()
        }
    };
    // A mirroring scale (odd number of negative factors) flips the winding; flip it back.
    let mirrored = scale.iter().filter(|s| **s < 0.0).count() % 2 == 1;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for m in &parts {
        let base = vertices.len() as u32;
        for v in &m.vertices {
            let p = Point3::new(v[0] * scale[0], v[1] * scale[1], v[2] * scale[2]);
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(format!("{}: the mesh has a non-finite vertex", path.display()));
            }
            vertices.push(p);
        }
        for f in &m.faces {
            if f.iter().any(|&i| i as usize >= m.vertices.len()) {
                return Err(format!("{}: a face refers to a vertex that does not exist", path.display()));
            }
            if mirrored {
                triangles.push([base + f[0], base + f[2], base + f[1]]);
            } else {
                triangles.push([base + f[0], base + f[1], base + f[2]]);
            }
        }
    }
    if triangles.is_empty() {
        return Err(format!("{}: the mesh has no triangles", path.display()));
    }
    Ok(TriMesh { source: path.to_path_buf(), vertices, triangles })
}

/// Wavefront OBJ through tobj: polygons are triangulated, points and lines skipped,
/// materials not read. On a parse error the first offending line is named (tobj
/// itself reports none).
fn obj_parts(path: &Path, bytes: &[u8]) -> Result<Vec<Part>, String> {
    let opts = tobj::LoadOptions { single_index: false, triangulate: true, ignore_points: true, ignore_lines: true };
    let mut reader = std::io::Cursor::new(bytes);
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(|e| {
        let text = String::from_utf8_lossy(bytes);
        match obj_bad_line(&text) {
            Some((line, what)) => format!("{}:{line}: cannot parse OBJ: {what} ({e})", path.display()),
            None => format!("{}: cannot parse OBJ: {e}", path.display()),
        }
    })?;
    Ok(models
        .into_iter()
        .map(|m| Part {
            vertices: m.mesh.positions.chunks_exact(3).map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect(),
            faces: m.mesh.indices.chunks_exact(3).map(|f| [f[0], f[1], f[2]]).collect(),
        })
        .collect())
}

/// The first line (1-based) of an OBJ text that tobj cannot read, with what is
/// wrong: a number that does not parse, or a face index (1-based, or negative
/// from the end) outside the vertices, texture coordinates or normals given so far.
fn obj_bad_line(text: &str) -> Option<(usize, String)> {
    let mut counts = [0usize; 3]; // v, vt, vn
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else { continue };
        let floats = |need: usize, words: std::str::SplitWhitespace| {
            let vals: Vec<_> = words.collect();
            vals.len() >= need && vals.iter().all(|w| w.parse::<f64>().is_ok())
        };
        match key {
            "v" | "vt" | "vn" => {
                let (k, need) = match key {
                    "v" => (0, 3),
                    "vt" => (1, 1),
                    _ => (2, 3),
                };
                if !floats(need, words) {
                    return Some((n + 1, format!("`{key}` expects {need} numbers")));
                }
                counts[k] += 1;
            }
            "f" => {
                let corners: Vec<&str> = words.collect();
                if corners.len() < 3 {
                    return Some((n + 1, "a face needs at least 3 corners".into()));
                }
                for c in corners {
                    for (k, part) in c.split('/').enumerate().take(3) {
                        if part.is_empty() && k > 0 {
                            continue;
                        }
                        let ok = part.parse::<i64>().ok().is_some_and(|i| {
                            let count = counts[k] as i64;
                            (i > 0 && i <= count) || (i < 0 && -i <= count)
                        });
                        if !ok {
                            let kind = ["vertex", "texture coordinate", "normal"][k];
                            return Some((n + 1, format!("face corner `{c}` names {kind} {part:?}, but {} are defined above", counts[k])));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    None
}

/// The deepest node hierarchy a glTF file may have (a guard against cycles in a
/// file the validator let through).
const GLTF_MAX_DEPTH: usize = 64;

/// glTF 2.0 (JSON with external or `data:` buffers) and GLB (binary, buffers in
/// its BIN chunk): every triangle primitive of the default scene's meshes, placed
/// by its node transforms; points and lines are skipped.
fn gltf_parts(path: &Path, bytes: &[u8]) -> Result<Vec<Part>, String> {
    use base64::Engine as _;
    let g = gltf::Gltf::from_slice(bytes).map_err(|e| format!("{}: cannot parse glTF: {e}", path.display()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut buffers = Vec::new();
    for b in g.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => {
                g.blob.clone().ok_or_else(|| format!("{}: buffer {} is the GLB's BIN chunk, which the file lacks", path.display(), b.index()))?
            }
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                let (_, payload) =
                    uri.split_once(";base64,").ok_or_else(|| format!("{}: buffer {}: a data URI without base64 data", path.display(), b.index()))?;
                base64::engine::general_purpose::STANDARD
                    .decode(payload)
                    .map_err(|e| format!("{}: buffer {}: invalid base64 data: {e}", path.display(), b.index()))?
            }
            gltf::buffer::Source::Uri(uri) => {
                let file = dir.join(uri);
                std::fs::read(&file).map_err(|e| format!("{}: buffer {}: cannot read {}: {e}", path.display(), b.index(), file.display()))?
            }
        };
        if data.len() < b.length() {
            return Err(format!("{}: buffer {} holds {} bytes, the file declares {}", path.display(), b.index(), data.len(), b.length()));
        }
        buffers.push(data);
    }
    let mut parts = Vec::new();
    let roots: Vec<gltf::Node> = match g.default_scene().or_else(|| g.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => g.nodes().collect(),
    };
    let mut stack: Vec<(gltf::Node, nalgebra::Matrix4<f64>, usize)> = roots.into_iter().map(|n| (n, nalgebra::Matrix4::identity(), 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > GLTF_MAX_DEPTH {
            return Err(format!("{}: the node hierarchy is deeper than {GLTF_MAX_DEPTH} (a cycle?)", path.display()));
        }
        let m = node.transform().matrix();
        let world = parent * nalgebra::Matrix4::from_fn(|r, c| m[c][r] as f64);
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
                let Some(positions) = reader.read_positions() else {
                    return Err(format!("{}: mesh {} has a primitive without positions", path.display(), mesh.index()));
                };
                let vertices: Vec<[f64; 3]> = positions
                    .map(|p| {
                        let v = world * nalgebra::Vector4::new(p[0] as f64, p[1] as f64, p[2] as f64, 1.0);
                        [v.x, v.y, v.z]
                    })
                    .collect();
                let index: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..vertices.len() as u32).collect(),
                };
                let mut faces: Vec<[u32; 3]> = match prim.mode() {
                    gltf::mesh::Mode::Triangles => index.chunks_exact(3).map(|f| [f[0], f[1], f[2]]).collect(),
                    gltf::mesh::Mode::TriangleStrip => {
                        index.windows(3).enumerate().map(|(i, w)| if i % 2 == 0 { [w[0], w[1], w[2]] } else { [w[1], w[0], w[2]] }).collect()
                    }
                    gltf::mesh::Mode::TriangleFan => index.windows(2).skip(1).map(|w| [index[0], w[0], w[1]]).collect(),
                    _ => Vec::new(),
                };
                // A transform that mirrors (negative determinant) flips the winding.
                if world.fixed_view::<3, 3>(0, 0).determinant() < 0.0 {
                    faces.iter_mut().for_each(|f| f.swap(1, 2));
                }
                parts.push(Part { vertices, faces });
            }
        }
        stack.extend(node.children().map(|c| (c, world, depth + 1)));
    }
    Ok(parts)
}
