//! Stage 2: geometry. Per body: the surface contact template (R_e points with
//! parent link, local position and outward normal), its canonical positions,
//! the surface graph over template points, and the body tokens (paper appendix
//! A.1.1-A.1.2). Deterministic for a seed; cached by the body's content hash.

pub mod graph;
pub mod pictures;
pub mod surface;
pub mod template;
pub mod tokens;

use std::path::PathBuf;

pub use graph::SurfaceGraph;

/// A body point faces a requested contact when its outward normal is within this
/// angle of the request's (degrees): the correspondence rule of the decoder's
/// facing error (`kite eval-decoder`, the eval tables) and of sticky contacts.
pub const FACING_NORMAL_DEG: f64 = 30.0;

/// The nearest of the points `xs` to `c` whose normal `ns` faces `cn` (within
/// [`FACING_NORMAL_DEG`]; `ns` unit, `cn` any length): its index and distance;
/// None when no point faces it.
pub fn nearest_facing(
    xs: &[nalgebra::Point3<f64>],
    ns: &[nalgebra::Vector3<f64>],
    c: &nalgebra::Point3<f64>,
    cn: &nalgebra::Vector3<f64>,
) -> Option<(usize, f64)> {
    let cos = FACING_NORMAL_DEG.to_radians().cos();
    let cn = cn / cn.norm().max(1e-12);
    xs.iter()
        .zip(ns)
        .enumerate()
        .filter(|(_, (_, n))| n.dot(&cn) >= cos)
        .map(|(i, (x, _))| (i, (x - c).norm_squared()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, d2)| (i, d2.sqrt()))
}

/// The distance from `c` to the nearest point facing it ([`nearest_facing`]).
pub fn facing_distance(xs: &[nalgebra::Point3<f64>], ns: &[nalgebra::Vector3<f64>], c: &nalgebra::Point3<f64>, cn: &nalgebra::Vector3<f64>) -> Option<f64> {
    nearest_facing(xs, ns, c, cn).map(|(_, d)| d)
}

pub use template::{default_cache_dir, Template, TemplatePoint, TemplateStats};
pub use tokens::BodyTokens;

#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    #[error("{}: body `{body}` has no contact-capable surface: {detail}", file.display())]
    NoSurface { body: String, file: PathBuf, detail: String },
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    #[error("{0}")]
    Invalid(String),
}

#[cfg(test)]
mod facing_tests {
    use nalgebra::{Point3, Vector3};

    #[test]
    fn only_points_facing_the_contact_count() {
        let xs = [Point3::new(0.0, 0.0, 0.001), Point3::new(0.0, 0.0, 0.01)];
        // The nearer point faces away (90 degrees), the farther one within 30 degrees.
        let ns = [Vector3::x(), Vector3::new(0.0, 0.4, 1.0).normalize()];
        let d = super::facing_distance(&xs, &ns, &Point3::origin(), &Vector3::new(0.0, 0.0, 2.0)).unwrap();
        assert!((d - 0.01).abs() < 1e-12, "{d}");
        assert_eq!(super::facing_distance(&xs, &ns, &Point3::origin(), &-Vector3::z()), None);
    }
}
