//! Damped-least-squares inverse kinematics on template points: the "IK given
//! the true point correspondence" reference of the decoder evaluation. It is
//! told *which* template points must reach the contacts, which KITE's decoder
//! is not at run time, so its accuracy is an upper bound for the decoder.
//!
//! Frames and units: targets and reported errors are world-frame positions in
//! metres; normals are unit vectors in the world frame; joint values are
//! radians or metres as the model's slots; the floating base is the world pose
//! of the root link (`q[0..3]` translation, `q[3..9]` the 6D rotation, see
//! [`crate::embodiment::model::BaseKind::Floating`]).
//!
//! Unknowns (the columns of the Jacobian, see [`ik_unknowns`]): for a floating
//! base, first the translation increment `dt` (3, metres, world frame), then a
//! rotation-vector increment `dw` (3, radians) applied on the right of the
//! current base rotation, `R_new = R exp([dw]x)` (so `dw` is expressed in the
//! base frame), re-encoded into the 6D slots; then every joint slot as itself.
//! A floating body thus has `6 + n_joint_slots` unknowns, a fixed one
//! `n_joint_slots`.
//!
//! Algorithm (Levenberg-Marquardt flavoured damped least squares):
//! 1. residual `e = [target_i - x_i(q)]` (3 per point; with normals, 3 more per
//!    point: `normal_weight_m * (n_target_i - n_i(q))`);
//! 2. Jacobian `J = d x / d(unknowns)` (= `-de/d(unknowns)`): analytic for points on rigid links
//!    (revolute, continuous, prismatic, ball joints, mimics and the floating
//!    base), central differences (step [`NUMERICAL_STEP`]) for points riding on a
//!    MANO skin;
//! 3. step `dx = J^T (J J^T + lambda^2 I)^-1 e` when `J` has fewer rows than
//!    columns, else `(J^T J + lambda^2 I)^-1 J^T e` (the same vector);
//!    joint slots at a limit whose step pushes further out are frozen for the
//!    step (their column is zeroed) and the step solved again;
//! 4. backtracking: try `alpha = 1, 1/2, 1/4, ...` (joint slots clamped to their
//!    limits) and accept the first candidate with a lower squared residual; if
//!    none is lower, lambda is raised tenfold and the iteration retried next
//!    time; after an accepted full step lambda decays tenfold, down to
//!    `IkOptions::damping * DAMPING_FLOOR_FRACTION` (so the solver starts
//!    cautious and ends close to Gauss-Newton, converging fast near a solution).
//!
//! Stops when the largest point position error is below `tolerance_m`, after
//! `max_iterations` Jacobian evaluations, when lambda exceeds [`LAMBDA_MAX`]
//! (no descent direction left: a local minimum, e.g. an unreachable target), or
//! when an accepted step lowers the squared residual by less than a relative
//! `1e-12`. It never panics and never returns a non-finite configuration.

use nalgebra::{DMatrix, DVector, Matrix3, Point3, Rotation3, Vector3};

use crate::embodiment::fk::{rotation_from_6d, rotation_to_6d, FkPlan};
use crate::embodiment::model::{BaseKind, JointDrive, JointKind, KinematicModel, Pose64, FLOATING_BASE_DOF};
use crate::geometry::Template;

/// Central-difference step of the numerical Jacobian (radians, metres).
pub const NUMERICAL_STEP: f64 = 1e-6;
/// Above this damping (in the units of `J`, metres per unknown unit) no step is tried any more.
pub const LAMBDA_MAX: f64 = 1e6;
/// The damping decays to at most this fraction of `IkOptions::damping` while steps succeed.
pub const DAMPING_FLOOR_FRACTION: f64 = 1e-4;
/// Halvings of the step tried before the damping is raised.
const MAX_HALVINGS: usize = 8;
/// Active-set passes (re-solves after freezing joints at their limits) per iteration.
const ACTIVE_SET_PASSES: usize = 4;

/// Options of [`dls_ik`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Jacobian evaluations at most (default 100).
    pub max_iterations: usize,
    /// Initial damping lambda of `J J^T + lambda^2 I` (metres per unknown unit;
    /// default 1e-2). The solver lowers it tenfold after each accepted full step,
    /// down to `damping * DAMPING_FLOOR_FRACTION`, and raises it tenfold when no
    /// step lowers the residual (Levenberg-Marquardt schedule). 0 is taken as
    /// 1e-12; a negative or non-finite value as the default.
    pub damping: f64,
    /// Stop when the largest point position error is below this, metres (default 1e-4).
    pub tolerance_m: f64,
    /// Also match the target normals passed to [`dls_ik_with_normals`] (default
    /// false: positions only). Has no effect in [`dls_ik`], which gets no normals.
    pub use_normals: bool,
    /// Weight of a normal residual, metres per unit of normal difference
    /// (default 0.01: a 10 degree normal error weighs like 1.7 mm of position).
    pub normal_weight_m: f64,
    /// Hold a floating base where `q_init` has it and move the joints alone
    /// (default false). No effect on a fixed-base model.
    pub fixed_base: bool,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions { max_iterations: 100, damping: 1e-2, tolerance_m: 1e-4, use_normals: false, normal_weight_m: 0.01, fixed_base: false }
    }
}

/// Result of [`dls_ik`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkResult {
    /// The configuration found (same layout as `q_init`; always finite, joint
    /// slots within their limits unless the input could not be used at all).
    pub q: Vec<f64>,
    /// Jacobian evaluations done.
    pub iterations: usize,
    /// Largest distance between a used point and its target at `q`, metres
    /// (0 with no usable points; infinite when `q_init` has the wrong length).
    pub max_error_m: f64,
}

/// Number of IK unknowns of `model` (Jacobian columns): `dof - 3` with a
/// floating base (6 base increments instead of 9 slots), else `dof`.
pub fn ik_unknowns(model: &KinematicModel) -> usize {
    match model.layout.base {
        BaseKind::Floating => model.dof().saturating_sub(FLOATING_BASE_DOF) + 6,
        BaseKind::Fixed => model.dof(),
    }
}

/// Moves every configuration slot (floating base included; joint slots clamped
/// to their limits each iteration) from `q_init` so that template points
/// `indices` reach the world positions `targets` (metres).
///
/// Pairs `(indices[i], targets[i])` are zipped (the shorter length wins); a pair
/// whose index is outside the template or whose target is not finite is
/// ignored. With no usable pair the result is `q_init` unchanged, 0 iterations,
/// error 0. A `q_init` of the wrong length is returned unchanged with an
/// infinite error; non-finite or out-of-limit values in `q_init`, and a
/// degenerate 6D rotation, are repaired (0 / clamped / identity) before solving.
pub fn dls_ik(model: &KinematicModel, template: &Template, q_init: &[f64], indices: &[usize], targets: &[Point3<f64>], opts: &IkOptions) -> IkResult {
    dls_ik_with_normals(model, template, q_init, indices, targets, &[], opts)
}

/// [`dls_ik`] that, when `opts.use_normals` is set, also turns each point's
/// outward normal towards `target_normals[i]` (world frame; normalised here;
/// missing, zero or non-finite normals are not matched).
pub fn dls_ik_with_normals(
    model: &KinematicModel,
    template: &Template,
    q_init: &[f64],
    indices: &[usize],
    targets: &[Point3<f64>],
    target_normals: &[Vector3<f64>],
    opts: &IkOptions,
) -> IkResult {
    if q_init.len() != model.dof() {
        return IkResult { q: q_init.to_vec(), iterations: 0, max_error_m: f64::INFINITY };
    }
    let pairs: Vec<Pair> = indices
        .iter()
        .zip(targets)
        .enumerate()
        .filter(|(_, (&p, t))| usable(model, template, p) && t.coords.iter().all(|v| v.is_finite()))
        .map(|(i, (&p, t))| {
            let normal = if opts.use_normals {
                target_normals.get(i).and_then(|n| {
                    let len = n.norm();
                    (len.is_finite() && len > 1e-12).then(|| n / len)
                })
            } else {
                None
            };
            Pair { point: p, target: *t, normal }
        })
        .collect();
    if pairs.is_empty() {
        return IkResult { q: q_init.to_vec(), iterations: 0, max_error_m: 0.0 };
    }
    let solver = Solver::new(model, template, pairs, opts);
    solver.solve(sanitize(model, q_init), opts)
}

/// The position Jacobian `d x_i / d(unknowns)` of template points `indices` at
/// `q`, 3 rows per point (x, y, z of point 0 first), [`ik_unknowns`] columns in
/// the order described in the module documentation. `numerical` forces central
/// differences for every point (for checking the analytic one); otherwise rigid
/// points are analytic and skinned points numerical, as in the solver. Indices
/// outside the template give zero rows; a `q` of the wrong length a 0 x 0 matrix.
pub fn point_jacobian(model: &KinematicModel, template: &Template, q: &[f64], indices: &[usize], numerical: bool) -> DMatrix<f64> {
    if q.len() != model.dof() {
        return DMatrix::zeros(0, 0);
    }
    let pairs: Vec<Pair> =
        indices.iter().map(|&p| Pair { point: if usable(model, template, p) { p } else { usize::MAX }, target: Point3::origin(), normal: None }).collect();
    let solver = Solver::new(model, template, pairs, &IkOptions::default());
    let q = sanitize(model, q);
    let mut ws = solver.workspace();
    solver.evaluate(&q, &mut ws);
    let mut j = DMatrix::zeros(solver.rows(), solver.n);
    solver.jacobian(&q, &ws, numerical, &mut j);
    j
}

/// Template point `p` exists and refers to this model (its link, its skin vertices).
fn usable(model: &KinematicModel, template: &Template, p: usize) -> bool {
    let Some(tp) = template.points.get(p) else { return false };
    let skin_ok = match (&tp.skin, &model.skin) {
        (Some(b), Some(s)) => b.vertices.iter().all(|&v| (v as usize) < s.shaped.len()),
        _ => true,
    };
    tp.link < model.links.len() && skin_ok
}

/// One used (point, target) correspondence; `point` is `usize::MAX` for an
/// unusable one (only in [`point_jacobian`], where it gives zero rows).
struct Pair {
    point: usize,
    target: Point3<f64>,
    normal: Option<Vector3<f64>>,
}

/// Per-evaluation scratch: link poses and the points' world positions and normals.
struct Workspace {
    poses: Vec<Pose64>,
    x: Vec<Point3<f64>>,
    n: Vec<Vector3<f64>>,
}

struct Solver<'a> {
    model: &'a KinematicModel,
    template: &'a Template,
    plan: FkPlan<f64>,
    pairs: Vec<Pair>,
    /// Joints on the path root -> each pair's link (rigid points).
    chains: Vec<Vec<usize>>,
    /// Pair is valid for the template and rides on the skin (numerical rows).
    skinned: Vec<bool>,
    floating: bool,
    /// First joint slot in `q`; first joint unknown.
    j0: usize,
    u0: usize,
    /// Unknowns.
    n: usize,
    normal_rows: bool,
    normal_weight: f64,
    /// The floating base's six unknowns are held ([`IkOptions::fixed_base`]).
    hold_base: bool,
}

impl<'a> Solver<'a> {
    fn new(model: &'a KinematicModel, template: &'a Template, pairs: Vec<Pair>, opts: &IkOptions) -> Self {
        let valid = |p: &Pair| usable(model, template, p.point);
        let chains = pairs.iter().map(|p| if valid(p) { model.path_joints(template.points[p.point].link) } else { Vec::new() }).collect();
        let skinned = pairs.iter().map(|p| valid(p) && model.skin.is_some() && template.points[p.point].skin.is_some()).collect();
        let floating = model.layout.base == BaseKind::Floating;
        let normal_weight = if opts.normal_weight_m.is_finite() && opts.normal_weight_m > 0.0 { opts.normal_weight_m } else { 0.0 };
        let normal_rows = opts.use_normals && normal_weight > 0.0 && pairs.iter().any(|p| p.normal.is_some());
        Solver {
            model,
            template,
            plan: model.fk_plan::<f64>(),
            pairs,
            chains,
            skinned,
            floating,
            j0: model.layout.joint_offset(),
            u0: if floating { 6 } else { 0 },
            n: ik_unknowns(model),
            normal_rows,
            normal_weight,
            hold_base: floating && opts.fixed_base,
        }
    }

    fn rows(&self) -> usize {
        self.pairs.len() * if self.normal_rows { 6 } else { 3 }
    }

    fn workspace(&self) -> Workspace {
        let k = self.pairs.len();
        Workspace { poses: vec![Pose64::identity(); self.plan.n_links()], x: vec![Point3::origin(); k], n: vec![Vector3::zeros(); k] }
    }

    /// FK, skin and the pairs' world points at `q` into `ws`.
    fn evaluate(&self, q: &[f64], ws: &mut Workspace) {
        self.plan.forward(q, &mut ws.poses);
        let skin = if self.skinned.iter().any(|&s| s) { self.template.skin_state(self.model, q, &ws.poses) } else { None };
        for (i, p) in self.pairs.iter().enumerate() {
            if p.point < self.template.len() {
                let (x, n) = self.template.world_point(self.model, &ws.poses, skin.as_ref(), p.point);
                ws.x[i] = x;
                ws.n[i] = n;
            }
        }
    }

    /// Residual of the evaluated points into `e`; returns (squared norm, max position error).
    fn residual(&self, ws: &Workspace, e: &mut DVector<f64>) -> (f64, f64) {
        let k = self.pairs.len();
        let mut max_err: f64 = 0.0;
        for (i, p) in self.pairs.iter().enumerate() {
            let d = p.target - ws.x[i];
            e.fixed_rows_mut::<3>(3 * i).copy_from(&d);
            max_err = max_err.max(d.norm());
            if self.normal_rows {
                let dn = p.normal.map_or(Vector3::zeros(), |n| (n - ws.n[i]) * self.normal_weight);
                e.fixed_rows_mut::<3>(3 * (k + i)).copy_from(&dn);
            }
        }
        (e.norm_squared(), max_err)
    }

    /// `q` moved by the unknown increments `dx` (length `n`); joint slots clamped when `clamp`.
    fn retract(&self, q: &[f64], dx: &DVector<f64>, clamp: bool) -> Vec<f64> {
        let mut out = q.to_vec();
        if self.floating && !self.hold_base {
            for a in 0..3 {
                out[a] += dx[a];
            }
            let w = Vector3::new(dx[3], dx[4], dx[5]);
            let r = rotation_from_6d(&q[3..FLOATING_BASE_DOF]) * Rotation3::new(w).matrix();
            out[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(&r));
        }
        for (u, v) in out[self.j0..].iter_mut().enumerate() {
            *v += dx[self.u0 + u];
        }
        if clamp {
            clamp_joints(self.model, &mut out);
        }
        out
    }

    /// The Jacobian of the residual's negation (`d x / d unknowns`, and for normal
    /// rows `normal_weight * d n / d unknowns`) at `q`, whose evaluation is in `ws`.
    fn jacobian(&self, q: &[f64], ws: &Workspace, all_numerical: bool, jac: &mut DMatrix<f64>) {
        jac.fill(0.0);
        let k = self.pairs.len();
        let numerical: Vec<bool> = (0..k).map(|i| self.pairs[i].point < self.template.len() && (all_numerical || self.skinned[i])).collect();
        for i in 0..k {
            if self.pairs[i].point < self.template.len() && !numerical[i] {
                self.analytic_rows(i, q, ws, jac);
            }
        }
        if numerical.iter().any(|&b| b) {
            let mut wp = self.workspace();
            let mut dx = DVector::zeros(self.n);
            for u in 0..self.n {
                dx[u] = NUMERICAL_STEP;
                let qp = self.retract(q, &dx, false);
                dx[u] = -NUMERICAL_STEP;
                let qm = self.retract(q, &dx, false);
                dx[u] = 0.0;
                self.evaluate(&qp, &mut wp);
                let (xp, np) = (wp.x.clone(), wp.n.clone());
                self.evaluate(&qm, &mut wp);
                for i in (0..k).filter(|&i| numerical[i]) {
                    let dxi = (xp[i] - wp.x[i]) / (2.0 * NUMERICAL_STEP);
                    jac.fixed_view_mut::<3, 1>(3 * i, u).copy_from(&dxi);
                    if self.normal_rows {
                        let dni = (np[i] - wp.n[i]) * (self.normal_weight / (2.0 * NUMERICAL_STEP));
                        jac.fixed_view_mut::<3, 1>(3 * (k + i), u).copy_from(&dni);
                    }
                }
            }
        }
        if self.hold_base {
            jac.columns_mut(0, 6).fill(0.0);
        }
    }

    /// Analytic rows of rigid pair `i` (position rows, and normal rows when used).
    fn analytic_rows(&self, i: usize, q: &[f64], ws: &Workspace, jac: &mut DMatrix<f64>) {
        let k = self.pairs.len();
        let x = ws.x[i];
        let nrm = ws.n[i];
        let wn = self.normal_weight;
        let normal_rows = self.normal_rows;
        // Adds angular velocity `omega` about centre `c` (per unit of unknown `u`).
        let add_rotation = |jac: &mut DMatrix<f64>, u: usize, omega: Vector3<f64>, c: Vector3<f64>| {
            let dx = omega.cross(&(x.coords - c));
            let mut col = jac.fixed_view_mut::<3, 1>(3 * i, u);
            col += dx;
            if normal_rows {
                let mut coln = jac.fixed_view_mut::<3, 1>(3 * (k + i), u);
                coln += omega.cross(&nrm) * wn;
            }
        };
        if self.floating {
            let base = &ws.poses[0];
            for a in 0..3 {
                jac[(3 * i + a, a)] = 1.0;
                let omega = base.rotation.matrix().column(a).into_owned();
                add_rotation(jac, 3 + a, omega, base.translation.vector);
            }
        }
        for &jn in &self.chains[i] {
            let joint = &self.model.joints[jn];
            let (slot, mult) = match joint.drive {
                JointDrive::Config { offset } => (offset, 1.0),
                JointDrive::Mimic { leader_offset, multiplier, .. } => (leader_offset, multiplier),
                JointDrive::None | JointDrive::Locked { .. } => continue,
            };
            if slot < self.j0 || slot >= self.model.dof() {
                continue;
            }
            let u = self.u0 + slot - self.j0;
            let child = &ws.poses[joint.child_link];
            let r = child.rotation.matrix();
            match &joint.kind {
                JointKind::Fixed => {}
                JointKind::Revolute { axis } | JointKind::Continuous { axis } => {
                    let a = Vector3::from(*axis);
                    let len = a.norm();
                    if len > 0.0 && len.is_finite() {
                        add_rotation(jac, u, r * (a / len) * mult, child.translation.vector);
                    }
                }
                JointKind::Prismatic { axis } => {
                    let d = r * Vector3::from(*axis) * mult;
                    let mut col = jac.fixed_view_mut::<3, 1>(3 * i, u);
                    col += d;
                }
                JointKind::Ball => {
                    if !matches!(joint.drive, JointDrive::Config { .. }) || slot + 3 > self.model.dof() {
                        continue;
                    }
                    // The ball joint is `origin * exp([w]x)`; d exp / dw_c = exp [J_r(w) e_c]x,
                    // an angular velocity `R_child J_r(w) e_c` about the child frame's origin.
                    let w = Vector3::new(q[slot], q[slot + 1], q[slot + 2]);
                    let jr = r * right_jacobian(&w);
                    for c in 0..3 {
                        add_rotation(jac, u + c, jr.column(c).into_owned(), child.translation.vector);
                    }
                }
            }
        }
    }
}

impl Solver<'_> {
    /// The damped-least-squares iteration from the sanitized start `q`.
    fn solve(&self, mut q: Vec<f64>, opts: &IkOptions) -> IkResult {
        let lambda0 = if opts.damping.is_finite() && opts.damping > 0.0 {
            opts.damping
        } else if opts.damping == 0.0 {
            1e-12
        } else {
            IkOptions::default().damping
        };
        let tol = if opts.tolerance_m.is_nan() { 0.0 } else { opts.tolerance_m };
        let mut ws = self.workspace();
        let mut wc = self.workspace();
        let m = self.rows();
        let mut e = DVector::zeros(m);
        let mut ec = DVector::zeros(m);
        self.evaluate(&q, &mut ws);
        let (mut cost, mut max_err) = self.residual(&ws, &mut e);
        let mut jac = DMatrix::zeros(m, self.n);
        let mut lambda = lambda0;
        let lambda_min = lambda0 * DAMPING_FLOOR_FRACTION;
        let mut iterations = 0;
        while iterations < opts.max_iterations && !(max_err < tol) {
            iterations += 1;
            self.jacobian(&q, &ws, false, &mut jac);
            let Some(dx) = self.step(&q, &mut jac, &e, lambda) else {
                lambda *= 10.0;
                if lambda > LAMBDA_MAX {
                    break;
                }
                continue;
            };
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..=MAX_HALVINGS {
                let qc = self.retract(&q, &(&dx * alpha), true);
                if qc.iter().all(|v| v.is_finite()) {
                    self.evaluate(&qc, &mut wc);
                    let (cc, mc) = self.residual(&wc, &mut ec);
                    if cc.is_finite() && cc < cost {
                        accepted = Some((qc, cc, mc));
                        break;
                    }
                }
                alpha *= 0.5;
            }
            match accepted {
                Some((qc, cc, mc)) => {
                    let gain = cost - cc;
                    q = qc;
                    std::mem::swap(&mut ws, &mut wc);
                    std::mem::swap(&mut e, &mut ec);
                    let stalled = gain <= 1e-12 * cost;
                    cost = cc;
                    max_err = mc;
                    if alpha == 1.0 {
                        lambda = (lambda * 0.1).max(lambda_min);
                    }
                    if stalled {
                        break;
                    }
                }
                None => {
                    lambda *= 10.0;
                    if lambda > LAMBDA_MAX {
                        break;
                    }
                }
            }
        }
        IkResult { q, iterations, max_error_m: max_err }
    }

    /// The damped least-squares step for residual `e` with Jacobian `jac` (joint
    /// columns of slots blocked at a limit are zeroed in place); None if the
    /// system could not be solved or the step is not finite.
    fn step(&self, q: &[f64], jac: &mut DMatrix<f64>, e: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
        let (m, n) = jac.shape();
        let l2 = lambda * lambda;
        let mut dx = DVector::zeros(n);
        for _ in 0..ACTIVE_SET_PASSES {
            dx = if m < n {
                let a = &*jac * jac.transpose() + DMatrix::identity(m, m) * l2;
                jac.transpose() * a.cholesky()?.solve(e)
            } else {
                let a = jac.transpose() * &*jac + DMatrix::identity(n, n) * l2;
                a.cholesky()?.solve(&(jac.transpose() * e))
            };
            let mut blocked = false;
            for u in self.u0..n {
                let s = &self.model.layout.slots[self.j0 + u - self.u0];
                let v = q[self.j0 + u - self.u0];
                if (v <= s.lower && dx[u] < 0.0 || v >= s.upper && dx[u] > 0.0) && jac.column(u).iter().any(|&x| x != 0.0) {
                    jac.column_mut(u).fill(0.0);
                    blocked = true;
                }
            }
            if !blocked {
                break;
            }
        }
        // A frozen joint may still carry a (tiny) component after the last pass; clamping takes care of it.
        dx.iter().all(|v| v.is_finite()).then_some(dx)
    }
}

/// Right Jacobian of SO(3): `exp([w + d]x) ~ exp([w]x) exp([J_r(w) d]x)`.
fn right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = w.norm_squared();
    let k = w.cross_matrix();
    if t2 < 1e-12 {
        Matrix3::identity() - k * 0.5 + k * k / 6.0
    } else {
        let t = t2.sqrt();
        Matrix3::identity() - k * ((1.0 - t.cos()) / t2) + k * k * ((t - t.sin()) / (t2 * t))
    }
}

/// NaN-safe clamp that tolerates inverted or non-finite bounds (then only the sane side applies).
fn clamp_slot(v: f64, lo: f64, hi: f64) -> f64 {
    let v = if lo <= hi || hi.is_nan() { v.max(lo) } else { v };
    if lo <= hi || lo.is_nan() {
        v.min(hi)
    } else {
        v
    }
}

fn clamp_joints(model: &KinematicModel, q: &mut [f64]) {
    let j0 = model.layout.joint_offset();
    for (v, s) in q.iter_mut().zip(&model.layout.slots).skip(j0) {
        *v = clamp_slot(*v, s.lower, s.upper);
    }
}

/// A usable start: non-finite values replaced (0, then clamped), joints clamped,
/// a degenerate 6D rotation replaced by the identity.
fn sanitize(model: &KinematicModel, q_init: &[f64]) -> Vec<f64> {
    let mut q: Vec<f64> = q_init.iter().map(|&v| if v.is_finite() { v } else { 0.0 }).collect();
    if model.layout.base == BaseKind::Floating && q.len() >= FLOATING_BASE_DOF {
        let r = rotation_from_6d(&q[3..FLOATING_BASE_DOF]);
        let orthonormal = r.iter().all(|v| v.is_finite()) && (r.transpose() * r - Matrix3::identity()).abs().max() < 1e-6 && r.determinant() > 0.0;
        if !orthonormal {
            q[3..FLOATING_BASE_DOF].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        }
    }
    clamp_joints(model, &mut q);
    q
}
