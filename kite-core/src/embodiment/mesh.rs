//! Mesh files (STL ascii/binary, Wavefront OBJ, COLLADA DAE) through the
//! mesh-loader crate, scaled, merged into one triangle mesh per file, and cached
//! so a mesh shared by several links is read once.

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
pub const SUPPORTED: [&str; 3] = ["stl", "obj", "dae"];

pub fn load_mesh(path: &Path, scale: [f64; 3]) -> Result<TriMesh, String> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    if !SUPPORTED.contains(&ext.as_str()) {
        return Err(format!("{}: unsupported mesh format `.{ext}`; expected .stl, .obj or .dae", path.display()));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if bytes.is_empty() {
        return Err(format!("{}: the mesh file is empty", path.display()));
    }
    let loader = mesh_loader::Loader::default();
    // mesh-loader can panic on some malformed inputs; a bad file must be an error, not a crash.
    let scene = std::panic::catch_unwind(|| loader.load_from_slice(&bytes, path))
        .map_err(|_| format!("{}: the mesh parser failed on this file (malformed {ext})", path.display()))?
        .map_err(|e| format!("{}: cannot parse mesh: {e}", path.display()))?;
    // A mirroring scale (odd number of negative factors) flips the winding; flip it back.
    let mirrored = scale.iter().filter(|s| **s < 0.0).count() % 2 == 1;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for m in &scene.meshes {
        let base = vertices.len() as u32;
        for v in &m.vertices {
            let p = Point3::new(v[0] as f64 * scale[0], v[1] as f64 * scale[1], v[2] as f64 * scale[2]);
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
