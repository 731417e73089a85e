//! Area-uniform sampling of points with outward normals on collision shapes,
//! and point queries against them through parry3d (containment, distance to
//! the surface) in the shape's own frame.
//!
//! Shape frames follow URDF: a box is centred on its origin, cylinders and
//! capsules have their axis along z.

use std::f64::consts::TAU;

use nalgebra::{Point3, Unit, Vector3};
use rand::Rng;

use crate::embodiment::model::{Shape, TriMesh};

/// Surface area in m^2.
pub fn area(shape: &Shape) -> f64 {
    match shape {
        Shape::Box { size } => 2.0 * (size.x * size.y + size.y * size.z + size.x * size.z),
        Shape::Sphere { radius } => 2.0 * TAU * radius * radius,
        Shape::Cylinder { radius, length } => TAU * radius * length + TAU * radius * radius,
        Shape::Capsule { radius, length } => TAU * radius * length + 2.0 * TAU * radius * radius,
        Shape::Mesh(m) => m.area(),
    }
}

/// A point drawn uniformly (by area) on the shape's surface, with the outward
/// unit normal there, both in the shape frame (metres).
pub fn sample<R: Rng + ?Sized>(shape: &Shape, rng: &mut R) -> (Point3<f64>, Unit<Vector3<f64>>) {
    match shape {
        Shape::Box { size } => {
            let h = size / 2.0;
            // Faces come in pairs: +-x (area y*z), +-y (x*z), +-z (x*y).
            let areas = [size.y * size.z, size.x * size.z, size.x * size.y];
            let total: f64 = areas.iter().sum::<f64>() * 2.0;
            let mut u = rng.random::<f64>() * total;
            let mut axis = 2;
            for (i, a) in areas.iter().enumerate() {
                if u < 2.0 * a {
                    axis = i;
                    break;
                }
                u -= 2.0 * a;
            }
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            let mut p = Vector3::new((2.0 * rng.random::<f64>() - 1.0) * h.x, (2.0 * rng.random::<f64>() - 1.0) * h.y, (2.0 * rng.random::<f64>() - 1.0) * h.z);
            p[axis] = sign * h[axis];
            let mut n = Vector3::zeros();
            n[axis] = sign;
            (Point3::from(p), Unit::new_unchecked(n))
        }
        Shape::Sphere { radius } => {
            let n = uniform_direction(rng);
            (Point3::from(n.into_inner() * *radius), n)
        }
        Shape::Cylinder { radius, length } => {
            let side = TAU * radius * length;
            let cap = std::f64::consts::PI * radius * radius;
            let u = rng.random::<f64>() * (side + 2.0 * cap);
            if u < side {
                let t = rng.random::<f64>() * TAU;
                let z = (rng.random::<f64>() - 0.5) * length;
                let n = Vector3::new(t.cos(), t.sin(), 0.0);
                (Point3::new(radius * n.x, radius * n.y, z), Unit::new_unchecked(n))
            } else {
                // Uniform on a disc: r = R sqrt(u).
                let r = radius * rng.random::<f64>().sqrt();
                let t = rng.random::<f64>() * TAU;
                let sign = if u < side + cap { 1.0 } else { -1.0 };
                (Point3::new(r * t.cos(), r * t.sin(), sign * length / 2.0), Unit::new_unchecked(Vector3::new(0.0, 0.0, sign)))
            }
        }
        Shape::Capsule { radius, length } => {
            let side = TAU * radius * length;
            let caps = 2.0 * TAU * radius * radius;
            if rng.random::<f64>() * (side + caps) < side {
                let t = rng.random::<f64>() * TAU;
                let z = (rng.random::<f64>() - 0.5) * length;
                let n = Vector3::new(t.cos(), t.sin(), 0.0);
                (Point3::new(radius * n.x, radius * n.y, z), Unit::new_unchecked(n))
            } else {
                let n = uniform_direction(rng);
                let c = if n.z >= 0.0 { length / 2.0 } else { -length / 2.0 };
                (Point3::from(n.into_inner() * *radius + Vector3::new(0.0, 0.0, c)), n)
            }
        }
        Shape::Mesh(m) => {
            let (t, bary) = sample_triangle(m, rng);
            let [a, b, c] = triangle(m, t);
            let p = a.coords * bary[0] + b.coords * bary[1] + c.coords * bary[2];
            let n = Unit::try_new((b - a).cross(&(c - a)), 1e-30).unwrap_or(Vector3::z_axis());
            (Point3::from(p), n)
        }
    }
}

fn triangle(m: &TriMesh, t: usize) -> [Point3<f64>; 3] {
    m.triangles[t].map(|i| m.vertices[i as usize])
}

/// A triangle chosen with probability proportional to its area and uniform
/// barycentric coordinates in it.
pub fn sample_triangle<R: Rng + ?Sized>(m: &TriMesh, rng: &mut R) -> (usize, [f64; 3]) {
    // Meshes are sampled rarely enough (template building) that a linear scan is fine.
    let areas: Vec<f64> = (0..m.triangles.len())
        .map(|t| {
            let [a, b, c] = triangle(m, t);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .collect();
    let total: f64 = areas.iter().sum();
    let mut u = rng.random::<f64>() * total;
    let mut t = areas.len() - 1;
    for (i, a) in areas.iter().enumerate() {
        if u < *a {
            t = i;
            break;
        }
        u -= a;
    }
    (t, uniform_barycentric(rng))
}

/// Uniform barycentric coordinates on a triangle.
pub fn uniform_barycentric<R: Rng + ?Sized>(rng: &mut R) -> [f64; 3] {
    let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    [1.0 - u - v, u, v]
}

/// A direction uniform on the unit sphere.
pub fn uniform_direction<R: Rng + ?Sized>(rng: &mut R) -> Unit<Vector3<f64>> {
    let z = 2.0 * rng.random::<f64>() - 1.0;
    let t = rng.random::<f64>() * TAU;
    let r = (1.0 - z * z).max(0.0).sqrt();
    Unit::new_unchecked(Vector3::new(r * t.cos(), r * t.sin(), z))
}

/// A shape converted for parry3d point queries (f32, parry's conventions).
#[derive(Clone)]
pub struct QueryShape {
    shape: parry3d::shape::SharedShape,
    /// parry's cylinders and capsules have their axis along y; URDF's along z.
    z_to_y: bool,
}

fn v3(p: &Vector3<f64>) -> parry3d::math::Vector {
    parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

impl QueryShape {
    pub fn new(shape: &Shape) -> Self {
        use parry3d::shape::SharedShape;
        let (shape, z_to_y) = match shape {
            Shape::Box { size } => (SharedShape::cuboid((size.x / 2.0) as f32, (size.y / 2.0) as f32, (size.z / 2.0) as f32), false),
            Shape::Sphere { radius } => (SharedShape::ball(*radius as f32), false),
            Shape::Cylinder { radius, length } => (SharedShape::cylinder((*length / 2.0) as f32, *radius as f32), true),
            Shape::Capsule { radius, length } => (SharedShape::capsule_y((*length / 2.0) as f32, *radius as f32), true),
            Shape::Mesh(m) => {
                let verts = m.vertices.iter().map(|p| v3(&p.coords)).collect();
                let flags = parry3d::shape::TriMeshFlags::ORIENTED | parry3d::shape::TriMeshFlags::MERGE_DUPLICATE_VERTICES;
                let mesh = parry3d::shape::TriMesh::with_flags(verts, m.triangles.clone(), flags)
                    .or_else(|_| parry3d::shape::TriMesh::new(m.vertices.iter().map(|p| v3(&p.coords)).collect(), m.triangles.clone()))
                    .expect("a loaded mesh has triangles");
                (SharedShape::new(mesh), false)
            }
        };
        QueryShape { shape, z_to_y }
    }

    fn local(&self, p: &Point3<f64>) -> parry3d::math::Vector {
        if self.z_to_y {
            // Rotate by -90 degrees about x: (x, y, z) -> (x, z, -y) maps the z axis onto y.
            parry3d::math::Vector::new(p.x as f32, p.z as f32, -p.y as f32)
        } else {
            v3(&p.coords)
        }
    }

    /// Whether `p` (shape frame) lies inside the solid by more than `margin` metres.
    pub fn contains_deeper_than(&self, p: &Point3<f64>, margin: f64) -> bool {
        let q = self.local(p);
        if !self.shape.contains_local_point(q) {
            return false;
        }
        // Depth = distance to the boundary.
        let boundary = self.shape.project_local_point(q, false);
        (boundary.point - q).length() as f64 > margin
    }

    /// The point of the shape's surface nearest to `p` (both in the shape frame,
    /// metres) and whether `p` is inside the solid.
    pub fn nearest_surface_point(&self, p: &Point3<f64>) -> (Point3<f64>, bool) {
        let q = self.local(p);
        let proj = self.shape.project_local_point(q, false);
        let (inside, b) = (proj.is_inside, proj.point);
        let (x, y, z) = (b.x as f64, b.y as f64, b.z as f64);
        // Undo `local`: (x, y, z) -> (x, -z, y).
        let back = if self.z_to_y { Point3::new(x, -z, y) } else { Point3::new(x, y, z) };
        (back, inside)
    }

    /// Whether `p` (shape frame) is inside the solid.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.shape.contains_local_point(self.local(p))
    }

    /// Distance from `p` (shape frame) to the shape's surface (boundary), metres.
    pub fn distance_to_surface(&self, p: &Point3<f64>) -> f64 {
        let q = self.local(p);
        let proj = self.shape.project_local_point(q, false);
        (proj.point - q).length() as f64
    }
}

/// Distance from a world point to a body's contact-capable surface at a
/// configuration: the measure of whether a requested contact is realised by
/// *some* part of the body (paper Sec. 3.2: an intent names a contact, not the
/// link or point that must make it). Rigid links: exact point-to-surface
/// distance to their collision geometry (parry). A skinned body (MANO): the
/// distance to the nearest template point, so it includes the template's
/// spacing.
pub struct SurfaceProbe {
    /// (link, link-to-geometry pose, shape) of every contact-capable geometry.
    shapes: Vec<(usize, crate::embodiment::model::Pose64, QueryShape)>,
    skinned: bool,
}

impl SurfaceProbe {
    pub fn new(body: &crate::embodiment::Embodiment) -> SurfaceProbe {
        let m = &body.model;
        let mut shapes = Vec::new();
        for &l in &body.contact_links {
            for g in &m.links[l].geometry {
                shapes.push((l, g.origin, QueryShape::new(&g.shape)));
            }
        }
        SurfaceProbe { shapes, skinned: m.skin.is_some() }
    }

    /// Distance (m) from world point `p` to the surface, with link poses `poses`
    /// (world frame) and, for a skinned body, the template points in the world frame.
    pub fn distance(&self, p: &Point3<f64>, poses: &[crate::embodiment::model::Pose64], skinned_points: &[Point3<f64>]) -> f64 {
        if self.skinned {
            return skinned_points.iter().map(|x| (x - p).norm()).fold(f64::INFINITY, f64::min);
        }
        self.shapes.iter().map(|(l, origin, q)| q.distance_to_surface(&((poses[*l] * origin).inverse() * p))).fold(f64::INFINITY, f64::min)
    }

    pub fn is_skinned(&self) -> bool {
        self.skinned
    }
}
