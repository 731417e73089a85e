//! Contact realized with force, from kinematics and the intent alone.
//!
//! A position-controlled body commanded to a configuration whose contacts lie
//! exactly on the object's surface touches it but barely pushes: the servo's
//! force is proportional to the gap between command and measurement, and that
//! gap is zero at the surface. A source demonstration's grip lives in exactly
//! that gap (its command lies past the surface, its measurement on it), and the
//! contacts of a label are taken at the measured configuration. [`ContactPress`]
//! puts the press back, body-neutrally, after the decoder:
//!
//! - a requested contact is **active** when it lies within
//!   [`PressSettings::activity_m`] of the observed object cloud (the runtime's
//!   object-only points; no object model, no source data);
//! - for every active contact, the body point that realizes it (the template
//!   point given with the request, or else the template point at the decoded
//!   configuration that matches the request best in position and normal) is
//!   moved [`PressSettings::depth_m`] further along the requested contact normal
//!   (the body's outward normal at the contact, so into the object) by a few
//!   damped least-squares iterations ([`crate::ik`]) from the decoded command.
//!
//! With [`PressSettings::joints_only`] the press moves the joints alone and holds
//! the floating base where the decoder put it (after any landing, which still
//! moves the base). A grip's squeeze is its fingers closing past the surface;
//! moving the whole hand cannot push opposing contacts at once, and on the
//! bottle a free-base press moved the hand instead of pressing the pump
//! (docs/results/ladder.md).
//!
//! With [`PressSettings::land_m`] set, every request (active or not) within that
//! distance of a body point facing it (position plus a normal-disagreement cost)
//! is first landed on it: the matched points are moved onto the requested
//! positions and turned to the requested normals, active ones also pressed.
//! The matching is the decoder's own pose's; no ground-truth correspondence.
//!
//! With [`PressSettings::stick`] as well, the match is made once: a request
//! keeps the body point it was first landed with for the rest of the episode.
//! Re-matching every step lets an imperfect decoder slide its contacts along
//! the surface, step after step, onto other body parts; a stuck match holds the
//! part it started with. A new request is matched to a body point that faces it
//! (outward normal within [`crate::geometry::FACING_NORMAL_DEG`] of the request's): the nearest
//! one within [`STICK_MEASURED_M`] at the measured configuration (a contact the
//! body already realizes keeps its point), else the nearest within `land_m` at
//! the decoded command (a request no facing point is near stays the decoder's
//! alone, and is tried again next step). From step to step requests are
//! followed by their positions (an optimal one-to-one pairing with the
//! previous step's, within [`STICK_TRACK_M`]), and the stuck points are landed by
//! DLS to convergence ([`STICK_ITERATIONS`]).
//!
//! The anchor in the field is DexGraspNet's grasp validation, which sets joint
//! targets that move each contact point a few millimetres further into the
//! object along its normal, only for points within 1 cm of the object.

use nalgebra::{Point3, Vector3};

use super::CommandFilter;
use crate::embodiment::KinematicModel;
use crate::geometry::Template;
use crate::ik::{dls_ik, IkOptions};
use crate::latent::model::{AnchorMode, ModelConfig};
use crate::sim::Observation;

/// The press depth past the surface ([`PressSettings::default`]), metres:
/// DexGraspNet's upper 5 mm. `kite eval` and `kite run` press by default, through
/// the joints alone ([`PressSettings::joints_only`]): on the default checkpoint that
/// raised or held every cube and keyboard cell; pressing with the base free lowered
/// the cube cells (docs/results/ladder.md).
pub const DEFAULT_PRESS_DEPTH_M: f64 = 0.005;
/// Default activity radius: a requested contact within this distance of an
/// observed object point is pressed (DexGraspNet presses points within 1 cm).
pub const DEFAULT_PRESS_ACTIVITY_M: f64 = 0.01;
/// DLS iterations per press (the move is a few millimetres from a nearby configuration).
pub const DEFAULT_PRESS_ITERATIONS: usize = 10;
/// A request farther than this from every body point at the decoded
/// configuration is not pressed: the body does not realize it (metres).
pub const PRESS_MATCH_RADIUS_M: f64 = 0.02;
/// Matching cost of a fully opposed normal, as a distance (metres), when the
/// request names no body point: cost = |x - p|^2 + (cost (1 - n . n_p) / 2)^2.
pub const PRESS_NORMAL_COST_M: f64 = 0.01;

/// Matching cost of a fully opposed normal when landing (metres, as a distance):
/// a body point turned 90 degrees away from a request costs like 2.1 cm of distance.
pub const LAND_NORMAL_COST_M: f64 = 0.03;
/// Weight of the normal residual when landing, see [`IkOptions::normal_weight_m`].
pub const LAND_NORMAL_WEIGHT_M: f64 = 0.01;

/// A request may be paired with a request of the previous step (the same
/// contact, moved) only when they are this close, metres, once the motion of
/// the whole set is taken out ([`track`]): the contacts of a source move
/// together by up to 3.5 cm per 50 ms control step as its hand approaches (the
/// bottle), but relative to each other by about 1 cm at most.
pub const STICK_TRACK_M: f64 = 0.02;

/// Largest common motion of the requests from one step to the next that
/// [`track`] follows, metres (a source's hand moves up to 3.5 cm per 50 ms
/// step; a request farther than this from every previous one is new).
pub const STICK_MAX_SHIFT_M: f64 = 0.05;

/// A new stuck request is matched on the measured configuration when a body
/// point there is this close to it (metres), before the decoded command is
/// searched: a contact the body already realizes keeps its body point.
pub const STICK_MEASURED_M: f64 = 0.005;

/// DLS iterations of a landing on stuck points (at most; it stops at 0.1 mm).
pub const STICK_ITERATIONS: usize = 100;

/// Settings of [`ContactPress`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PressSettings {
    /// How far past the surface an active contact is pressed, metres (0: off).
    pub depth_m: f64,
    /// A requested contact this close to an observed object point is active, metres.
    pub activity_m: f64,
    /// DLS iterations per pressed command.
    pub iterations: usize,
    /// Land every request within this distance of a facing body point on it first, metres (0: off).
    #[serde(default)]
    pub land_m: f64,
    /// Keep each request's first landed body point for the episode (needs `land_m`).
    #[serde(default)]
    pub stick: bool,
    /// With `stick`: a request is matched and stuck only once it is active (within
    /// `activity_m` of the observed object cloud); until then the decoder alone
    /// places it, so the body parts are chosen where the contact is made, not at
    /// the episode's first step.
    #[serde(default)]
    pub stick_on_contact: bool,
    /// Press through the joints alone, the floating base held where the decoder
    /// put it (default): the squeeze of a grip comes from the fingers closing, as
    /// a source's command closes them past its measurement, not from the hand
    /// moving as a whole (which cannot push opposing contacts at once). Cells
    /// measured before this setting existed pressed with the base free.
    #[serde(default)]
    pub joints_only: bool,
}

impl Default for PressSettings {
    fn default() -> Self {
        PressSettings {
            depth_m: DEFAULT_PRESS_DEPTH_M,
            activity_m: DEFAULT_PRESS_ACTIVITY_M,
            iterations: DEFAULT_PRESS_ITERATIONS,
            land_m: 0.0,
            stick: false,
            stick_on_contact: false,
            joints_only: true,
        }
    }
}

impl PressSettings {
    /// No press.
    pub fn off() -> Self {
        PressSettings { depth_m: 0.0, land_m: 0.0, stick: false, stick_on_contact: false, ..PressSettings::default() }
    }
    pub fn is_on(&self) -> bool {
        self.depth_m > 0.0 || self.land_m > 0.0
    }
    /// Refuses non-finite or negative settings.
    pub fn check(&self) -> Result<(), String> {
        if !(self.depth_m.is_finite() && (0.0..=0.05).contains(&self.depth_m)) {
            return Err(format!("press depth {} m; expected 0 to 0.05 m", self.depth_m));
        }
        if !(self.activity_m.is_finite() && self.activity_m > 0.0 && self.activity_m <= 0.1) {
            return Err(format!("press activity radius {} m; expected more than 0 and at most 0.1 m", self.activity_m));
        }
        if !(self.land_m.is_finite() && (0.0..=0.1).contains(&self.land_m)) {
            return Err(format!("landing radius {} m; expected 0 to 0.1 m", self.land_m));
        }
        if self.stick && self.land_m <= 0.0 {
            return Err("sticking to the first landed body points needs a landing radius (land more than 0 m)".into());
        }
        if self.stick_on_contact && !self.stick {
            return Err("sticking on contact is a way of sticking: it needs stick (and a landing radius)".into());
        }
        if self.iterations == 0 || self.iterations > 1000 {
            return Err(format!("press iterations {}; expected 1 to 1000", self.iterations));
        }
        Ok(())
    }
}

/// One requested contact: world position (metres), the body's outward unit
/// normal there (toward the object), and the template point meant to realize
/// it when that is known (the labels' own point on a self pair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactRequest {
    pub position: Point3<f64>,
    pub normal: Vector3<f64>,
    pub point: Option<usize>,
}

/// The requested contacts of a step, from its intent.
pub type Requests<'a> = Box<dyn Fn(&[f32]) -> Vec<ContactRequest> + 'a>;

/// The press stage (module docs) as a [`CommandFilter`].
pub struct ContactPress<'a> {
    pub model: &'a KinematicModel,
    pub template: &'a Template,
    pub settings: PressSettings,
    pub requests: Requests<'a>,
    /// The previous step's landed requests and their body points ([`PressSettings::stick`]).
    stuck: std::cell::RefCell<Vec<(Point3<f64>, usize)>>,
}

impl<'a> ContactPress<'a> {
    /// The press of `settings` on the body `model` / `template`, reading each step's requests with `requests`.
    pub fn new(model: &'a KinematicModel, template: &'a Template, settings: PressSettings, requests: Requests<'a>) -> Self {
        ContactPress { model, template, settings, requests, stuck: Default::default() }
    }

    /// The press of a decoder whose latent space is `config`, reading the requested
    /// contacts from z's anchors. Refuses bad settings, and a press on a latent
    /// space whose psi blends the contacts into its anchors (`model.anchors: pointer`).
    pub fn from_anchors(model: &'a KinematicModel, template: &'a Template, settings: PressSettings, config: &ModelConfig) -> Result<Self, String> {
        settings.check()?;
        if settings.is_on() && !Self::reads_anchors(config) {
            return Err(
                "the press reads the requested contacts from z's anchors, which this latent space's psi blends (model.anchors: pointer); pass --press-mm 0"
                    .into(),
            );
        }
        let anchors = config.anchor_count();
        Ok(ContactPress::new(model, template, settings, Box::new(move |z: &[f32]| anchor_requests(z, anchors))))
    }

    /// Whether the press can read requested contacts from the z of latent space
    /// `config`: its psi's anchors must be the contacts themselves (sorted
    /// contacts), not learnt pointers that blend them.
    pub fn reads_anchors(config: &ModelConfig) -> bool {
        config.anchors == AnchorMode::SortedContacts
    }

    /// This stage as the runtime loop's filter, or None when the press is off.
    pub fn as_filter(&self) -> Option<&dyn CommandFilter> {
        self.settings.is_on().then_some(self as &dyn CommandFilter)
    }

    /// The pressed command for `requests` given the observed object points (see the module docs).
    pub fn press(&self, requests: &[ContactRequest], object_points: &[[f64; 3]], command: Vec<f64>) -> Vec<f64> {
        self.press_from(requests, object_points, None, command)
    }

    /// [`Self::press`] with the measured configuration, where a new stuck request is matched first ([`PressSettings::stick`]).
    pub fn press_from(&self, requests: &[ContactRequest], object_points: &[[f64; 3]], q_measured: Option<&[f64]>, command: Vec<f64>) -> Vec<f64> {
        if !self.settings.is_on() || requests.is_empty() || command.iter().any(|v| !v.is_finite()) {
            return command;
        }
        if self.settings.land_m > 0.0 {
            return self.land(requests, object_points, q_measured, command);
        }
        if object_points.is_empty() {
            return command;
        }
        let active: Vec<&ContactRequest> = requests.iter().filter(|r| self.is_active(r, object_points)).collect();
        if active.is_empty() {
            if tracing::enabled!(tracing::Level::DEBUG) {
                let nearest =
                    |r: &ContactRequest| object_points.iter().map(|y| (Point3::new(y[0], y[1], y[2]) - r.position).norm()).fold(f64::INFINITY, f64::min);
                let d: Vec<String> = requests.iter().map(|r| format!("{:.3} m at {:?}", nearest(r), r.position.coords.as_slice())).collect();
                tracing::debug!(
                    "press: none of {} requests within {} m of the {} object points (nearest: {})",
                    requests.len(),
                    self.settings.activity_m,
                    object_points.len(),
                    d.join(", ")
                );
            }
            return command;
        }
        let n_active = active.len();
        let poses = self.model.fk_plan::<f64>().poses(&command);
        let (xs, ns) = self.template.world_all(self.model, &command, &poses);
        let (mut indices, mut goals) = (Vec::new(), Vec::new());
        for r in active {
            let index = match r.point {
                Some(i) if i < xs.len() => Some(i),
                Some(_) => None,
                None => best_match(&xs, &ns, r),
            };
            if let Some(i) = index {
                if !indices.contains(&i) {
                    indices.push(i);
                    goals.push(xs[i] + r.normal * self.settings.depth_m);
                }
            }
        }
        tracing::debug!("press: {n_active} of {} requests active, {} body points pressed", requests.len(), indices.len());
        if indices.is_empty() {
            return command;
        }
        let opts = IkOptions { max_iterations: self.settings.iterations, fixed_base: self.settings.joints_only, ..IkOptions::default() };
        dls_ik(self.model, self.template, &command, &indices, &goals, &opts).q
    }
}

impl ContactPress<'_> {
    fn is_active(&self, r: &ContactRequest, object_points: &[[f64; 3]]) -> bool {
        let r2 = self.settings.activity_m * self.settings.activity_m;
        object_points.iter().any(|y| (Point3::new(y[0], y[1], y[2]) - r.position).norm_squared() <= r2)
    }

    /// Landing (module docs): every request within `land_m` of a facing body point.
    fn land(&self, requests: &[ContactRequest], object_points: &[[f64; 3]], q_measured: Option<&[f64]>, command: Vec<f64>) -> Vec<f64> {
        let poses = self.model.fk_plan::<f64>().poses(&command);
        let (xs, ns) = self.template.world_all(self.model, &command, &poses);
        // Where the body is now: a new stuck request that the measured body already
        // realizes keeps that point (computed only when a request is new).
        let measured = std::cell::OnceCell::new();
        let at_measured = |r: &ContactRequest| {
            let (xm, nm) = measured
                .get_or_init(|| {
                    q_measured.filter(|q| q.len() == command.len() && q.iter().all(|v| v.is_finite())).map(|q| {
                        let poses = self.model.fk_plan::<f64>().poses(q);
                        self.template.world_all(self.model, q, &poses)
                    })
                })
                .as_ref()?;
            matching_facing(xm, nm, r, STICK_MEASURED_M)
        };
        let (mut indices, mut goals, mut normals, mut depths) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let previous = if self.settings.stick { std::mem::take(&mut *self.stuck.borrow_mut()) } else { Vec::new() };
        let mut stuck = Vec::new();
        let tracks = track(&previous, requests);
        for (r, tracked) in requests.iter().zip(tracks) {
            let index = match r.point {
                Some(i) if i < xs.len() => Some(i),
                Some(_) => None,
                None => tracked.or_else(|| {
                    if !self.settings.stick {
                        return matching(&xs, &ns, r, self.settings.land_m, LAND_NORMAL_COST_M);
                    }
                    if self.settings.stick_on_contact && !self.is_active(r, object_points) {
                        return None;
                    }
                    let measured_match = at_measured(r);
                    let m = measured_match.or_else(|| matching_facing(&xs, &ns, r, self.settings.land_m));
                    let link = m.map(|i| self.model.links[self.template.points[i].link].name.as_str());
                    tracing::debug!(
                        "stick: a new request at {:?} matched body point {m:?} (link {link:?}, at the measured configuration: {})",
                        r.position.coords.as_slice(),
                        measured_match.is_some()
                    );
                    m
                }),
            };
            let Some(i) = index else { continue };
            if indices.contains(&i) {
                continue;
            }
            if self.settings.stick {
                stuck.push((r.position, i));
            }
            let depth = if self.settings.depth_m > 0.0 && self.is_active(r, object_points) { self.settings.depth_m } else { 0.0 };
            indices.push(i);
            // Through the joints alone the press is a second solve, after the landing.
            goals.push(r.position + r.normal * if self.settings.joints_only { 0.0 } else { depth });
            normals.push(r.normal);
            depths.push(depth);
        }
        if self.settings.stick {
            *self.stuck.borrow_mut() = stuck;
        }
        if indices.is_empty() {
            return command;
        }
        // A stuck point may be centimetres from where the decoder put it: iterate to convergence.
        let iterations = if self.settings.stick { STICK_ITERATIONS.max(self.settings.iterations) } else { self.settings.iterations };
        let opts = IkOptions { max_iterations: iterations, use_normals: true, normal_weight_m: LAND_NORMAL_WEIGHT_M, ..IkOptions::default() };
        let landed = crate::ik::dls_ik_with_normals(self.model, self.template, &command, &indices, &goals, &normals, &opts).q;
        if !self.settings.joints_only || depths.iter().all(|&d| d == 0.0) {
            return landed;
        }
        // The press from the landed configuration, the base held: each active landed
        // point moved its depth along its requested normal; the others held where they are.
        let poses = self.model.fk_plan::<f64>().poses(&landed);
        let (xs, _) = self.template.world_all(self.model, &landed, &poses);
        let pressed: Vec<Point3<f64>> = indices.iter().zip(&normals).zip(&depths).map(|((&i, n), &d)| xs[i] + n * d).collect();
        let opts = IkOptions { max_iterations: self.settings.iterations, fixed_base: true, ..IkOptions::default() };
        dls_ik(self.model, self.template, &landed, &indices, &pressed, &opts).q
    }
}

/// The body point each request inherits from the previous step's stuck requests:
/// the one-to-one pairing of requests with previous requests (each pair within
/// [`STICK_TRACK_M`] once the set's common motion is taken out; without a radius
/// when there are as many requests as stuck ones, since an intent keeps its
/// slots for the whole episode) that pairs the most requests, then has the
/// least sum of squared distances. Every contact of a step moves about alike, and two
/// contacts of one pad can be closer together than that motion, so pairing each
/// request with its nearest alone can give two of them one point. K <= 6.
fn track(previous: &[(Point3<f64>, usize)], requests: &[ContactRequest]) -> Vec<Option<usize>> {
    // The set's common motion: no motion, or the displacement of one previous
    // request onto one request, up to STICK_MAX_SHIFT_M (K <= 6, so at most 36 candidates); the best
    // pairing over all of them wins, so one contact that moves against the others
    // does not drag the rest out of reach, as a centroid shift would.
    let mut shifts = vec![Vector3::zeros()];
    for r in requests {
        for (p, _) in previous {
            let d = r.position - p;
            if d.norm() <= STICK_MAX_SHIFT_M {
                shifts.push(d);
            }
        }
    }
    // As many requests as stuck ones: the same contacts (an intent keeps its slots
    // for the whole episode), so every one inherits a point, by the best pairing.
    let radius = if requests.len() == previous.len() { f64::INFINITY } else { STICK_TRACK_M };
    let mut best: (usize, f64, Vec<Option<usize>>) = (0, f64::INFINITY, vec![None; requests.len()]);
    for shift in shifts {
        let (paired, cost, pairing) = pair_within(previous, requests, shift, radius);
        if paired > best.0 || (paired == best.0 && cost < best.1) {
            best = (paired, cost, pairing);
        }
    }
    best.2.into_iter().map(|p| p.map(|pi| previous[pi].1)).collect()
}

/// The one-to-one pairing of `requests` with `previous` moved by `shift` (each
/// pair within `radius_m`) that pairs the most, then has the least sum of
/// squared distances: (pairs, that sum, the previous index of each request).
fn pair_within(previous: &[(Point3<f64>, usize)], requests: &[ContactRequest], shift: Vector3<f64>, radius_m: f64) -> (usize, f64, Vec<Option<usize>>) {
    let candidates: Vec<Vec<(usize, f64)>> = requests
        .iter()
        .map(|r| {
            previous.iter().enumerate().map(|(pi, (p, _))| (pi, (p + shift - r.position).norm_squared())).filter(|(_, d2)| *d2 <= radius_m * radius_m).collect()
        })
        .collect();
    struct Search<'c> {
        candidates: &'c [Vec<(usize, f64)>],
        used: Vec<bool>,
        current: Vec<Option<usize>>,
        best: (usize, f64, Vec<Option<usize>>),
    }
    fn visit(s: &mut Search<'_>, ri: usize, paired: usize, cost: f64) {
        if ri == s.candidates.len() {
            if paired > s.best.0 || (paired == s.best.0 && cost < s.best.1) {
                s.best = (paired, cost, s.current.clone());
            }
            return;
        }
        for &(pi, d2) in &s.candidates[ri] {
            if !s.used[pi] {
                s.used[pi] = true;
                s.current[ri] = Some(pi);
                visit(s, ri + 1, paired + 1, cost + d2);
                s.used[pi] = false;
                s.current[ri] = None;
            }
        }
        visit(s, ri + 1, paired, cost);
    }
    let mut search =
        Search { candidates: &candidates, used: vec![false; previous.len()], current: vec![None; requests.len()], best: (0, 0.0, vec![None; requests.len()]) };
    visit(&mut search, 0, 0, 0.0);
    search.best
}

/// The body point at the decoded configuration that matches `r` best within
/// `radius_m`: cost |x - p|^2 + (normal_cost_m (1 - n . n_p) / 2)^2.
fn matching(xs: &[Point3<f64>], ns: &[Vector3<f64>], r: &ContactRequest, radius_m: f64, normal_cost_m: f64) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    for (i, (x, n)) in xs.iter().zip(ns).enumerate() {
        let d2 = (x - r.position).norm_squared();
        if d2 > radius_m * radius_m {
            continue;
        }
        let c = d2 + (normal_cost_m * 0.5 * (1.0 - n.dot(&r.normal))).powi(2);
        if best.is_none_or(|(b, _)| c < b) {
            best = Some((c, i));
        }
    }
    best.map(|(_, i)| i)
}

/// The body point nearest to `r` within `radius_m` among those that face the way
/// it does ([`crate::geometry::nearest_facing`]): a stuck point is one that can
/// realize the contact, not only one that is near.
fn matching_facing(xs: &[Point3<f64>], ns: &[Vector3<f64>], r: &ContactRequest, radius_m: f64) -> Option<usize> {
    crate::geometry::nearest_facing(xs, ns, &r.position, &r.normal).filter(|&(_, d)| d <= radius_m).map(|(i, _)| i)
}

/// The template point at the decoded configuration that realizes `r` best, or
/// None when none is within [`PRESS_MATCH_RADIUS_M`].
fn best_match(xs: &[Point3<f64>], ns: &[Vector3<f64>], r: &ContactRequest) -> Option<usize> {
    matching(xs, ns, r, PRESS_MATCH_RADIUS_M, PRESS_NORMAL_COST_M)
}

impl CommandFilter for ContactPress<'_> {
    fn reset(&self) {
        if self.settings.stick {
            tracing::debug!("stick: a new episode");
        }
        self.stuck.borrow_mut().clear();
    }
    fn filter(&self, z: &[f32], obs: &Observation, q_measured: &[f64], command: Vec<f64>) -> Vec<f64> {
        let requests = (self.requests)(z);
        self.press_from(&requests, &obs.points, Some(q_measured), command)
    }
}

/// The requested contacts carried by a latent intent whose first `anchors`
/// anchors are the contacts themselves (recipes with `anchors: sorted_contacts`).
pub fn anchor_requests(z: &[f32], anchors: usize) -> Vec<ContactRequest> {
    crate::latent::refine::anchor_targets(z, anchors).into_iter().map(|(position, normal)| ContactRequest { position, normal, point: None }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embodiment::Embodiment;

    fn wuji() -> (Embodiment, Template) {
        let body = Embodiment::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../embodiments/wuji.yaml")).unwrap();
        let template = Template::build(&body, 512, 0).unwrap();
        (body, template)
    }

    /// The body's neutral configuration, its template points there (positions,
    /// normals) and a point on a finger (not the palm): the one farthest from the base origin.
    /// (q, positions, normals, finger point index).
    type NeutralPoints = (Vec<f64>, Vec<Point3<f64>>, Vec<Vector3<f64>>, usize);

    fn neutral_points(body: &Embodiment, template: &Template) -> NeutralPoints {
        let m = &body.model;
        let q = m.neutral_configuration();
        let poses = m.fk_plan::<f64>().poses(&q);
        let (xs, ns) = template.world_all(m, &q, &poses);
        let i = (0..xs.len()).max_by(|&a, &b| xs[a].coords.norm().total_cmp(&xs[b].coords.norm())).expect("a template has points");
        (q, xs, ns, i)
    }

    #[test]
    fn an_active_contact_is_pressed_along_its_normal_and_an_inactive_one_is_not() {
        let (body, template) = wuji();
        let m = &body.model;
        let (q, xs, ns, i) = neutral_points(&body, &template);
        let request = ContactRequest { position: xs[i], normal: ns[i], point: Some(i) };
        // With the base free (a fingertip's end, this point, faces along its finger: the joints alone cannot push it that way).
        let settings = PressSettings { joints_only: false, ..PressSettings::default() };
        let press = ContactPress::new(m, &template, settings, Box::new(|_| Vec::new()));
        let near = [[xs[i].x + 0.003, xs[i].y, xs[i].z]];
        let pressed = press.press(&[request], &near, q.clone());
        let p2 = m.fk_plan::<f64>().poses(&pressed);
        let moved = template.world_all(m, &pressed, &p2).0[i] - xs[i];
        let along = moved.dot(&ns[i]);
        assert!((along - settings.depth_m).abs() < 0.5e-3, "moved {:.2} mm along the normal, expected {:.1}", 1e3 * along, 1e3 * settings.depth_m);
        assert!((moved - ns[i] * along).norm() < 0.5e-3, "sideways {:.2} mm", 1e3 * (moved - ns[i] * along).norm());
        // No object point within the activity radius: the command is unchanged.
        let far = [[xs[i].x + 0.05, xs[i].y, xs[i].z]];
        assert_eq!(press.press(&[request], &far, q.clone()), q);
        // Without a named point, the best-matching body point is pressed.
        let unnamed = ContactRequest { point: None, ..request };
        let pressed = press.press(&[unnamed], &near, q.clone());
        assert_ne!(pressed, q);
        // Off: unchanged.
        let off = ContactPress::new(m, &template, PressSettings::off(), Box::new(|_| Vec::new()));
        assert_eq!(off.press(&[request], &near, q.clone()), q);
    }

    #[test]
    fn a_press_through_the_joints_holds_the_base_and_still_moves_the_contact() {
        let (body, template) = wuji();
        let m = &body.model;
        let (q, xs, ns, _) = neutral_points(&body, &template);
        let base = m.layout.joint_offset();
        // The point the joints move farthest along its normal per radian (one the
        // fingers can press; a fingertip's end faces along its straight finger).
        let along_joints = |p: usize| {
            let j = crate::ik::point_jacobian(m, &template, &q, &[p], false);
            (6..j.ncols()).map(|c| j.column(c).dot(&ns[p]).abs()).fold(0.0, f64::max)
        };
        let i = (0..xs.len()).max_by(|&a, &b| along_joints(a).total_cmp(&along_joints(b))).unwrap();
        let request = ContactRequest { position: xs[i], normal: ns[i], point: None };
        let near = [[xs[i].x + 0.003, xs[i].y, xs[i].z]];
        let depth_along = |pressed: &[f64]| {
            let poses = m.fk_plan::<f64>().poses(pressed);
            (template.world_all(m, pressed, &poses).0[i] - xs[i]).dot(&ns[i])
        };
        let free = PressSettings { depth_m: 0.003, joints_only: false, ..PressSettings::default() };
        let pressed = ContactPress::new(m, &template, free, Box::new(|_| Vec::new())).press(&[request], &near, q.clone());
        assert_ne!(&pressed[..base], &q[..base], "the free press moves the base too");
        for land_m in [0.0, 0.02] {
            let held = PressSettings { joints_only: true, land_m, ..free };
            held.check().unwrap();
            let pressed = ContactPress::new(m, &template, held, Box::new(|_| Vec::new())).press(&[request], &near, q.clone());
            assert_eq!(&pressed[..base], &q[..base], "land {land_m} m: the base stays where it was");
            let along = depth_along(&pressed);
            assert!(along > 0.5 * held.depth_m, "land {land_m} m: the joints moved the contact {:.2} mm along its normal", 1e3 * along);
        }
        assert!(PressSettings::default().joints_only, "the default press holds the base");
    }

    #[test]
    fn requests_inherit_their_points_one_to_one_even_when_two_are_closer_than_a_step() {
        // Two contacts of one pad 17 mm apart, a third across the grip; every contact moves 9 mm
        // along the pad between steps, so the second's new position is nearer the first's old one.
        let old = [Point3::new(0.0, -0.042, 0.185), Point3::new(0.0, -0.042, 0.168), Point3::new(0.0, 0.042, 0.185)];
        let previous: Vec<(Point3<f64>, usize)> = old.iter().zip([140, 360, 835]).map(|(p, i)| (*p, i)).collect();
        let step = Vector3::new(0.0, 0.0, -0.0093);
        let requests: Vec<ContactRequest> = old.iter().map(|p| ContactRequest { position: p + step, normal: Vector3::y(), point: None }).collect();
        assert_eq!(track(&previous, &requests), vec![Some(140), Some(360), Some(835)]);
        // A request farther than the tracking radius from every previous one is new.
        let far = [ContactRequest { position: Point3::new(0.3, 0.0, 0.0), normal: Vector3::y(), point: None }];
        assert_eq!(track(&previous, &far), vec![None]);
        // More requests than previous ones: the extra one is new, the others keep theirs.
        let mut more = requests.clone();
        more.push(ContactRequest { position: Point3::new(0.0, 0.0, 0.1), normal: Vector3::y(), point: None });
        assert_eq!(track(&previous, &more), vec![Some(140), Some(360), Some(835), None]);
    }

    #[test]
    fn stuck_requests_are_followed_through_a_fast_common_motion() {
        let req = |x: f64, y: f64, z: f64| ContactRequest { position: Point3::new(x, y, z), normal: Vector3::z(), point: None };
        let previous = [(Point3::new(0.0, 0.0, 0.25), 936), (Point3::new(0.0, 0.06, 0.27), 291), (Point3::new(0.02, -0.065, 0.40), 639)];
        // The whole set 3.5 cm lower, each contact a few millimetres off that motion:
        // every request keeps its point, though each moved farther than STICK_TRACK_M.
        let moved = [req(0.003, 0.0, 0.215), req(-0.002, 0.062, 0.236), req(0.02, -0.07, 0.366)];
        assert!(moved.iter().zip(&previous).all(|(r, (p, _))| (r.position - p).norm() > STICK_TRACK_M));
        assert_eq!(track(&previous, &moved), vec![Some(936), Some(291), Some(639)]);
        // In another order, the same pairing.
        let reordered = [moved[2], moved[0], moved[1]];
        assert_eq!(track(&previous, &reordered), vec![Some(639), Some(936), Some(291)]);
        // A contact that moves 5 cm against the others keeps its point while the set
        // keeps its size (an intent's slots are the same contacts all episode) ...
        let jumped = [req(0.0, 0.0, 0.25), req(0.0, 0.06, 0.27), req(0.07, -0.065, 0.40)];
        assert_eq!(track(&previous, &jumped), vec![Some(936), Some(291), Some(639)]);
        // ... but beside a new request it is new as well: only the two near ones are followed.
        let mut grown = jumped.to_vec();
        grown.push(req(0.3, 0.0, 0.0));
        assert_eq!(track(&previous, &grown), vec![Some(936), Some(291), None, None]);
    }

    #[test]
    fn a_stuck_request_keeps_its_first_point_until_the_episode_ends() {
        let (body, template) = wuji();
        let m = &body.model;
        let (q, xs, ns, i) = neutral_points(&body, &template);
        // The body point nearest to i other than i itself: a request moved onto it
        // would be matched to it afresh, but a stuck request follows i.
        let j = (0..xs.len()).filter(|&j| j != i).min_by(|&a, &b| (xs[a] - xs[i]).norm().total_cmp(&(xs[b] - xs[i]).norm())).unwrap();
        assert!((xs[j] - xs[i]).norm() < STICK_TRACK_M);
        let settings = PressSettings { depth_m: 0.0, land_m: 0.02, stick: true, ..PressSettings::default() };
        let press = ContactPress::new(m, &template, settings, Box::new(|_| Vec::new()));
        let at = |k: usize| [ContactRequest { position: xs[k], normal: ns[k], point: None }];
        let landed = |q: &[f64], k: usize| {
            let poses = m.fk_plan::<f64>().poses(q);
            template.world_all(m, q, &poses).0[k]
        };
        // Step 1: the request sits on i; landing changes nothing of note.
        let q1 = press.press_from(&at(i), &[], Some(&q), q.clone());
        assert!((landed(&q1, i) - xs[i]).norm() < 1e-3);
        // Step 2: the request moves onto j's position; the stuck point i is landed there.
        let q2 = press.press_from(&at(j), &[], Some(&q), q.clone());
        assert!((landed(&q2, i) - xs[j]).norm() < 1e-3, "point {i} is {:.2} mm from the request", 1e3 * (landed(&q2, i) - xs[j]).norm());
        // A new episode forgets: the same request is matched afresh, to j (already there).
        CommandFilter::reset(&press);
        let q3 = press.press_from(&at(j), &[], Some(&q), q.clone());
        assert!((landed(&q3, j) - xs[j]).norm() < 1e-3);
        assert!((landed(&q3, i) - xs[i]).norm() < 1e-3, "a fresh match leaves point {i} where it was");
    }

    #[test]
    fn sticking_on_contact_waits_until_the_request_is_near_the_object() {
        let (body, template) = wuji();
        let m = &body.model;
        let (q, xs, ns, i) = neutral_points(&body, &template);
        // A request 8 mm off point i along its normal: landing would move the body.
        let request = [ContactRequest { position: xs[i] + ns[i] * 0.008, normal: ns[i], point: None }];
        let settings = PressSettings { depth_m: 0.0, land_m: 0.02, stick: true, stick_on_contact: true, ..PressSettings::default() };
        assert!(settings.check().is_ok());
        let press = ContactPress::new(m, &template, settings, Box::new(|_| Vec::new()));
        // No object point within the activity radius: the decoder's command passes unchanged.
        let far = [[xs[i].x + 0.1, xs[i].y, xs[i].z]];
        assert_eq!(press.press_from(&request, &far, Some(&q), q.clone()), q);
        // The object is observed at the request: it is matched, stuck and landed.
        let near = [[request[0].position.x, request[0].position.y, request[0].position.z]];
        let landed = press.press_from(&request, &near, Some(&q), q.clone());
        let poses = m.fk_plan::<f64>().poses(&landed);
        let (xl, _) = template.world_all(m, &landed, &poses);
        let best = xl.iter().map(|x| (x - request[0].position).norm()).fold(f64::INFINITY, f64::min);
        assert!(best < 1e-3, "after contact a body point is {:.2} mm from the request", 1e3 * best);
        // Stuck: the object moving away does not release it.
        assert_ne!(press.press_from(&request, &far, Some(&q), q.clone()), q);
        // Without stick it is refused.
        assert!(PressSettings { stick: false, ..settings }.check().is_err());
    }

    #[test]
    fn settings_out_of_range_are_refused() {
        assert!(PressSettings { stick: true, ..PressSettings::off() }.check().is_err(), "sticking needs a landing radius");
        assert!(PressSettings::default().check().is_ok());
        assert!(PressSettings { depth_m: f64::NAN, ..Default::default() }.check().is_err());
        assert!(PressSettings { depth_m: -0.001, ..Default::default() }.check().is_err());
        assert!(PressSettings { activity_m: 0.0, ..Default::default() }.check().is_err());
        assert!(PressSettings { iterations: 0, ..Default::default() }.check().is_err());
    }
}
