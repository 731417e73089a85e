//! The surface contact template T^e (paper appendix A.1.1): R_e points on the
//! body's contact-capable surface, each with its parent link, a position and
//! an outward normal in that link's frame.
//!
//! Construction, deterministic for a seed:
//! 1. candidates: `CANDIDATES_PER_POINT * R` points drawn uniformly by area over
//!    the collision geometry of the contact-capable links (for a MANO hand: over
//!    the skin's triangles), with the shape's outward normal;
//! 2. at the canonical configuration (every joint at 0 clamped into its limits,
//!    the base at the origin), candidates buried inside another geometry of the
//!    body by more than `BURIED_MARGIN_M` are dropped: they are not on the
//!    surface an object can touch;
//! 3. farthest-point sampling picks R of them, seeded with one candidate on
//!    every contact-capable link so that every link is covered. The template is
//!    stored in FPS order.
//!
//! A MANO point is bound to a skin triangle by barycentric coordinates and
//! rides with the skinning; its `link` is the joint with the largest skinning
//! weight there and `moved_by` every joint with weight above `SKIN_WEIGHT_EPS`.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

use super::surface::{self, QueryShape};
use super::GeometryError;
use crate::embodiment::mano::{SkinState, MANO_JOINTS};
use crate::embodiment::model::Pose64;
use crate::embodiment::{Embodiment, KinematicModel};
use crate::io::{safetensors_bytes, write_atomic, Tensor, TensorFile};

/// Candidates drawn per template point before farthest-point sampling.
pub const CANDIDATES_PER_POINT: usize = 16;
/// A candidate this far inside another geometry (metres) is not on the outer surface.
pub const BURIED_MARGIN_M: f64 = 1e-4;
/// Skinning weights below this do not count as moving a point (joint mask for MANO).
pub const SKIN_WEIGHT_EPS: f64 = 1e-3;
/// Bumped when the construction changes, so old cache files are not reused.
pub const TEMPLATE_FORMAT: u32 = 1;

/// Where a MANO template point sits on the skin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinBinding {
    pub vertices: [u32; 3],
    pub bary: [f64; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub struct TemplatePoint {
    /// Parent link (index into the model's links).
    pub link: usize,
    /// Position in the parent link's frame, metres (for MANO: at the canonical configuration).
    pub local_position: Vector3<f64>,
    /// Outward unit normal in the parent link's frame.
    pub local_normal: Vector3<f64>,
    pub skin: Option<SkinBinding>,
}

/// Most template points a body may ask for: 64 times the paper's R_e = 1024
/// (appendix A.1.1); refused before anything is allocated.
pub const MAX_TEMPLATE_POINTS: usize = 65_536;

#[derive(Debug, Clone)]
pub struct Template {
    pub body: String,
    pub body_hash: String,
    pub seed: u64,
    /// In farthest-point-sampling order.
    pub points: Vec<TemplatePoint>,
    /// Links whose motion moves each point (the parent link; for MANO every joint skinning it).
    pub moved_by: Vec<Vec<usize>>,
    /// The canonical configuration the template was sampled at.
    pub canonical_q: Vec<f64>,
    /// World positions and normals at the canonical configuration (contact extraction clusters here).
    pub canonical_positions: Vec<Point3<f64>>,
    pub canonical_normals: Vec<Vector3<f64>>,
}

/// Per-template statistics a person checks.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TemplateStats {
    pub points: usize,
    pub points_per_link: Vec<(String, usize)>,
    /// Mean nearest-neighbour distance at the canonical configuration, metres.
    pub nn_mean_m: f64,
    /// Coefficient of variation (sd / mean) of the nearest-neighbour distances.
    pub nn_cv: f64,
    pub nn_min_m: f64,
    pub nn_max_m: f64,
}

struct Candidate {
    link: usize,
    local_position: Vector3<f64>,
    local_normal: Vector3<f64>,
    world: Point3<f64>,
    skin: Option<SkinBinding>,
}

impl Template {
    /// Builds the template of `body` with `n_points` points.
    pub fn build(body: &Embodiment, n_points: usize, seed: u64) -> Result<Template, GeometryError> {
        let model = &body.model;
        // Synthesis draws up to K_MAX = 6 distinct points per example (appendix A.1.1).
        if !(crate::synth::K_MAX..=MAX_TEMPLATE_POINTS).contains(&n_points) {
            return Err(GeometryError::Invalid(format!("{n_points} template points; expected between {} and {MAX_TEMPLATE_POINTS}", crate::synth::K_MAX)));
        }
        let q0 = model.neutral_configuration();
        let poses = model.fk_plan::<f64>().poses(&q0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n_candidates = n_points * CANDIDATES_PER_POINT;
        let candidates = match &model.skin {
            Some(skin) => {
                let st = skin.state(&q0, &poses);
                let verts: Vec<Point3<f64>> = (0..skin.shaped.len()).map(|i| skin.vertex(&st, i)).collect();
                let mesh = crate::embodiment::model::TriMesh { source: PathBuf::new(), vertices: verts, triangles: skin.faces.clone() };
                (0..n_candidates)
                    .map(|_| {
                        let (t, bary) = surface::sample_triangle(&mesh, &mut rng);
                        let vs = skin.faces[t];
                        let binding = SkinBinding { vertices: vs, bary };
                        let (world, normal) = skin_point(&mesh.vertices, &binding);
                        let link = dominant_link(model, &vs);
                        let inv = poses[link].inverse();
                        Candidate { link, local_position: (inv * world).coords, local_normal: inv.rotation * normal, world, skin: Some(binding) }
                    })
                    .collect::<Vec<_>>()
            }
            None => rigid_candidates(body, &poses, n_candidates, &mut rng)?,
        };
        if candidates.len() < n_points {
            return Err(GeometryError::NoSurface {
                body: model.name.clone(),
                file: body.path.clone(),
                detail: format!(
                    "only {} of {} candidate points lie on the outer surface; need at least {n_points} (fewer template points, or more contact-capable geometry)",
                    candidates.len(),
                    n_candidates
                ),
            });
        }
        // Seeds: the first candidate on each contact link, in link order.
        let mut seeds = Vec::new();
        for &l in &body.contact_links {
            if let Some(i) = candidates.iter().position(|c| c.link == l) {
                seeds.push(i);
            }
        }
        seeds.truncate(n_points);
        let positions: Vec<Point3<f64>> = candidates.iter().map(|c| c.world).collect();
        let order = farthest_point_sampling(&positions, n_points, &seeds);
        let points: Vec<TemplatePoint> = order
            .iter()
            .map(|&i| {
                let c = &candidates[i];
                TemplatePoint { link: c.link, local_position: c.local_position, local_normal: c.local_normal, skin: c.skin }
            })
            .collect();
        let t = Self::from_points(body, seed, points);
        t.check_finite().map_err(GeometryError::Invalid)?;
        Ok(t)
    }

    /// Refuses a template with a non-finite position or normal (a degenerate
    /// body's geometry): such a template is never returned, saved or cached.
    pub fn check_finite(&self) -> Result<(), String> {
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        for (i, p) in self.points.iter().enumerate() {
            if !finite(&p.local_position) || !finite(&p.local_normal) || !self.canonical_positions.get(i).is_none_or(|x| x.coords.iter().all(|c| c.is_finite()))
            {
                return Err(format!(
                    "template point {i} of body `{}` (link {}) has a non-finite position or normal: the body's geometry is degenerate",
                    self.body, p.link
                ));
            }
        }
        Ok(())
    }

    /// Completes a template from its points (derived fields are recomputed, never stored).
    fn from_points(body: &Embodiment, seed: u64, points: Vec<TemplatePoint>) -> Template {
        let model = &body.model;
        let moved_by = points
            .iter()
            .map(|p| match (&p.skin, &model.skin) {
                (Some(b), Some(skin)) => {
                    let mut links: Vec<usize> = (0..MANO_JOINTS)
                        .filter(|&k| b.vertices.iter().any(|&v| skin.weight(v as usize, k) > SKIN_WEIGHT_EPS))
                        .map(|k| skin.link_of_joint[k])
                        .collect();
                    links.sort_unstable();
                    links
                }
                _ => vec![p.link],
            })
            .collect();
        let canonical_q = model.neutral_configuration();
        let mut t = Template {
            body: model.name.clone(),
            body_hash: body.content_hash.clone(),
            seed,
            points,
            moved_by,
            canonical_q: canonical_q.clone(),
            canonical_positions: Vec::new(),
            canonical_normals: Vec::new(),
        };
        let poses = model.fk_plan::<f64>().poses(&canonical_q);
        let (p, n) = t.world_all(model, &canonical_q, &poses);
        t.canonical_positions = p;
        t.canonical_normals = n;
        t
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The skinning state for configuration `q`, when the body has a skin.
    pub fn skin_state(&self, model: &KinematicModel, q: &[f64], poses: &[Pose64]) -> Option<SkinState> {
        model.skin.as_ref().map(|s| s.state(q, poses))
    }

    /// World position and outward normal of point `i` at a configuration whose
    /// link poses are `poses` (and skinning state `skin`, for MANO bodies).
    #[inline]
    pub fn world_point(&self, model: &KinematicModel, poses: &[Pose64], skin: Option<&SkinState>, i: usize) -> (Point3<f64>, Vector3<f64>) {
        let p = &self.points[i];
        match (&p.skin, skin, &model.skin) {
            (Some(b), Some(st), Some(s)) => {
                let v = b.vertices.map(|k| s.vertex(st, k as usize));
                skin_point(v.as_ref(), &SkinBinding { vertices: [0, 1, 2], bary: b.bary })
            }
            _ => {
                let pose = &poses[p.link];
                (pose * Point3::from(p.local_position), pose.rotation * p.local_normal)
            }
        }
    }

    /// All points in the world frame at configuration `q`.
    pub fn world_all(&self, model: &KinematicModel, q: &[f64], poses: &[Pose64]) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let st = self.skin_state(model, q, poses);
        (0..self.len()).map(|i| self.world_point(model, poses, st.as_ref(), i)).unzip()
    }

    pub fn stats(&self, model: &KinematicModel) -> TemplateStats {
        let nn = nearest_neighbour_distances(&self.canonical_positions);
        let mean = nn.iter().sum::<f64>() / nn.len() as f64;
        let var = nn.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / nn.len() as f64;
        let mut per_link: Vec<(String, usize)> = Vec::new();
        for (l, link) in model.links.iter().enumerate() {
            let n = self.points.iter().filter(|p| p.link == l).count();
            if n > 0 {
                per_link.push((link.name.clone(), n));
            }
        }
        TemplateStats {
            points: self.len(),
            points_per_link: per_link,
            nn_mean_m: mean,
            nn_cv: var.sqrt() / mean,
            nn_min_m: nn.iter().cloned().fold(f64::INFINITY, f64::min),
            nn_max_m: nn.iter().cloned().fold(0.0, f64::max),
        }
    }

    /// A hash of the template's content (points and bindings), for provenance.
    pub fn content_hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(self.body_hash.as_bytes());
        for p in &self.points {
            h.update((p.link as u64).to_le_bytes());
            for v in p.local_position.iter().chain(p.local_normal.iter()) {
                h.update(v.to_le_bytes());
            }
            if let Some(b) = &p.skin {
                for v in b.vertices {
                    h.update(v.to_le_bytes());
                }
                for v in b.bary {
                    h.update(v.to_le_bytes());
                }
            }
        }
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Writes the template as safetensors (atomically).
    pub fn save(&self, path: &Path) -> Result<(), GeometryError> {
        self.check_finite().map_err(|m| GeometryError::Io { path: path.to_path_buf(), message: format!("not written: {m}") })?;
        let r = self.len();
        let link: Vec<i32> = self.points.iter().map(|p| p.link as i32).collect();
        let pos: Vec<f64> = self.points.iter().flat_map(|p| p.local_position.iter().copied().collect::<Vec<_>>()).collect();
        let nor: Vec<f64> = self.points.iter().flat_map(|p| p.local_normal.iter().copied().collect::<Vec<_>>()).collect();
        let sv: Vec<i32> = self.points.iter().flat_map(|p| p.skin.map_or([-1; 3], |b| b.vertices.map(|v| v as i32))).collect();
        let sb: Vec<f64> = self.points.iter().flat_map(|p| p.skin.map_or([0.0; 3], |b| b.bary)).collect();
        let meta = serde_json::json!({
            "format": TEMPLATE_FORMAT, "body": self.body, "body_hash": self.body_hash, "seed": self.seed,
        })
        .to_string();
        let bytes = safetensors_bytes(
            vec![
                ("link", Tensor::i32(vec![r], &link)),
                ("local_position", Tensor::f64(vec![r, 3], &pos)),
                ("local_normal", Tensor::f64(vec![r, 3], &nor)),
                ("skin_vertices", Tensor::i32(vec![r, 3], &sv)),
                ("skin_bary", Tensor::f64(vec![r, 3], &sb)),
            ],
            &meta,
        )
        .map_err(|e| GeometryError::Io { path: path.to_path_buf(), message: e })?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| GeometryError::Io { path: dir.to_path_buf(), message: e.to_string() })?;
        }
        write_atomic(path, &bytes).map_err(|e| GeometryError::Io { path: path.to_path_buf(), message: e.to_string() })
    }

    /// Reads a template written by [`Template::save`] for `body`; refuses one made for another body.
    pub fn load(path: &Path, body: &Embodiment) -> Result<Template, GeometryError> {
        let io = |m: String| GeometryError::Io { path: path.to_path_buf(), message: m };
        let f = TensorFile::read(path).map_err(io)?;
        let meta: serde_json::Value = serde_json::from_str(&f.meta().unwrap_or_default()).map_err(|e| io(format!("bad metadata: {e}")))?;
        if meta["format"] != TEMPLATE_FORMAT || meta["body_hash"] != body.content_hash.as_str() {
            return Err(io(format!(
                "this template was made for body `{}` (hash {}), format {}; expected `{}` (hash {}), format {TEMPLATE_FORMAT}",
                meta["body"], meta["body_hash"], meta["format"], body.model.name, body.content_hash
            )));
        }
        let (_, link) = f.i32("link").map_err(io)?;
        let (_, pos) = f.f64("local_position").map_err(io)?;
        let (_, nor) = f.f64("local_normal").map_err(io)?;
        let (_, sv) = f.i32("skin_vertices").map_err(io)?;
        let (_, sb) = f.f64("skin_bary").map_err(io)?;
        let r = link.len();
        if pos.len() != 3 * r || nor.len() != 3 * r || sv.len() != 3 * r || sb.len() != 3 * r {
            return Err(io("tensor lengths disagree".into()));
        }
        let n_links = body.model.links.len();
        let points = (0..r)
            .map(|i| {
                if link[i] < 0 || link[i] as usize >= n_links {
                    return Err(io(format!("point {i} names link {}, outside 0..{n_links}", link[i])));
                }
                Ok(TemplatePoint {
                    link: link[i] as usize,
                    local_position: Vector3::new(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]),
                    local_normal: Vector3::new(nor[3 * i], nor[3 * i + 1], nor[3 * i + 2]),
                    skin: (sv[3 * i] >= 0).then(|| SkinBinding {
                        vertices: [sv[3 * i] as u32, sv[3 * i + 1] as u32, sv[3 * i + 2] as u32],
                        bary: [sb[3 * i], sb[3 * i + 1], sb[3 * i + 2]],
                    }),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let seed = meta["seed"].as_u64().unwrap_or(0);
        let t = Self::from_points(body, seed, points);
        t.check_finite().map_err(io)?;
        Ok(t)
    }

    /// The template of `body` with its YAML's `template.points` and `template.seed`,
    /// from the cache when present (keyed by the body's content hash), else built and cached.
    pub fn load_or_build(body: &Embodiment, cache_dir: &Path) -> Result<(Template, bool), GeometryError> {
        let n = body.spec.template.points;
        let seed = body.spec.template.seed;
        let path = cache_dir.join("templates").join(format!("{}-{}-r{n}-s{seed}-v{TEMPLATE_FORMAT}.safetensors", body.model.name, &body.content_hash[..16]));
        if path.exists() {
            if let Ok(t) = Template::load(&path, body) {
                if t.len() == n {
                    return Ok((t, true));
                }
            }
        }
        let t = Template::build(body, n, seed)?;
        t.save(&path)?;
        Ok((t, false))
    }
}

/// The cache directory: `$KITE_CACHE_DIR`, else `$XDG_CACHE_HOME/kite`, else `~/.cache/kite`, else `.kite-cache`.
pub fn default_cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("KITE_CACHE_DIR") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("kite");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".cache/kite");
    }
    PathBuf::from(".kite-cache")
}

fn skin_point(vertices: &[Point3<f64>], b: &SkinBinding) -> (Point3<f64>, Vector3<f64>) {
    let [a, bb, c] = b.vertices.map(|i| vertices[i as usize]);
    let p = a.coords * b.bary[0] + bb.coords * b.bary[1] + c.coords * b.bary[2];
    let n = (bb - a).cross(&(c - a));
    let n = n / n.norm().max(1e-300);
    (Point3::from(p), n)
}

fn dominant_link(model: &KinematicModel, vs: &[u32; 3]) -> usize {
    let skin = model.skin.as_ref().expect("skinned body");
    let k = (0..MANO_JOINTS)
        .max_by(|&a, &b| {
            let wa: f64 = vs.iter().map(|&v| skin.weight(v as usize, a)).sum();
            let wb: f64 = vs.iter().map(|&v| skin.weight(v as usize, b)).sum();
            wa.total_cmp(&wb)
        })
        .unwrap_or(0);
    skin.link_of_joint[k]
}

fn rigid_candidates(body: &Embodiment, poses: &[Pose64], n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<Candidate>, GeometryError> {
    let model = &body.model;
    // Every geometry of the body, for the burial test, with a bounding radius for a quick reject.
    struct Solid {
        link: usize,
        world_to_geom: Pose64,
        query: QueryShape,
        centre: Point3<f64>,
        radius: f64,
    }
    let mut solids = Vec::new();
    let mut sources = Vec::new(); // (solid index, area) of contact-capable geometry
    for (l, link) in model.links.iter().enumerate() {
        for g in &link.geometry {
            let world = poses[l] * g.origin;
            let radius = g.shape.bounding_radius();
            if body.contact_links.contains(&l) {
                sources.push((solids.len(), surface::area(&g.shape), g));
            }
            solids.push(Solid {
                link: l,
                world_to_geom: world.inverse(),
                query: QueryShape::new(&g.shape),
                centre: Point3::from(world.translation.vector),
                radius,
            });
        }
    }
    let total: f64 = sources.iter().map(|s| s.1).sum();
    if sources.is_empty() || total <= 0.0 {
        return Err(GeometryError::NoSurface {
            body: model.name.clone(),
            file: body.path.clone(),
            detail: format!(
                "no contact-capable link has collision or visual geometry (contact links: {}); add geometry or set `contact.links`",
                if body.contact_links.is_empty() {
                    "none".to_string()
                } else {
                    body.contact_links.iter().map(|&l| model.links[l].name.clone()).collect::<Vec<_>>().join(", ")
                }
            ),
        });
    }
    let cdf: Vec<f64> = sources
        .iter()
        .scan(0.0, |acc, s| {
            *acc += s.1;
            Some(*acc)
        })
        .collect();
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let u = rand::Rng::random::<f64>(rng) * total;
        let k = cdf.partition_point(|&c| c <= u).min(sources.len() - 1);
        let (si, _, g) = sources[k];
        let (p, nrm) = surface::sample(&g.shape, rng);
        let link = solids[si].link;
        let local_position = (g.origin * p).coords;
        let local_normal = g.origin.rotation * nrm.into_inner();
        let world = poses[link] * Point3::from(local_position);
        let buried = solids.iter().enumerate().any(|(j, s)| {
            j != si && (world - s.centre).norm() <= s.radius + BURIED_MARGIN_M && s.query.contains_deeper_than(&(s.world_to_geom * world), BURIED_MARGIN_M)
        });
        if !buried {
            out.push(Candidate { link, local_position, local_normal, world, skin: None });
        }
    }
    Ok(out)
}

/// Greedy farthest-point sampling: starts from `seeds` (in order), then adds
/// the point farthest from the chosen set until `k` are chosen (ties: lowest index).
pub fn farthest_point_sampling(points: &[Point3<f64>], k: usize, seeds: &[usize]) -> Vec<usize> {
    let n = points.len();
    let k = k.min(n);
    let mut chosen = Vec::with_capacity(k);
    let mut dist = vec![f64::INFINITY; n];
    let add = |i: usize, chosen: &mut Vec<usize>, dist: &mut Vec<f64>| {
        chosen.push(i);
        let p = points[i];
        for (d, q) in dist.iter_mut().zip(points) {
            let e = (q - p).norm_squared();
            if e < *d {
                *d = e;
            }
        }
    };
    for &s in seeds.iter().take(k) {
        if dist[s] > 0.0 {
            add(s, &mut chosen, &mut dist);
        }
    }
    if chosen.is_empty() && k > 0 {
        add(0, &mut chosen, &mut dist);
    }
    while chosen.len() < k {
        let mut best = 0;
        let mut best_d = -1.0;
        for (i, &d) in dist.iter().enumerate() {
            if d > best_d {
                best_d = d;
                best = i;
            }
        }
        add(best, &mut chosen, &mut dist);
    }
    chosen
}

/// Distance from each point to its nearest other point.
pub fn nearest_neighbour_distances(points: &[Point3<f64>]) -> Vec<f64> {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| points.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, q)| (q - p).norm_squared()).fold(f64::INFINITY, f64::min).sqrt())
        .collect()
}
