//! Batched forward kinematics in f32 or f64 (nalgebra).
//!
//! A [`FkPlan`] is compiled once from a [`KinematicModel`]: the links in
//! topological order with their joint origin, motion and where the motion's
//! value comes from in the configuration vector. Evaluating it is then a single
//! pass of rigid-transform products per configuration, with no allocation.
//! `forward_batch` runs on the calling thread; `forward_batch_par` splits the
//! batch over rayon's thread pool. Results do not depend on the thread count.

use nalgebra::{IsometryMatrix3, Matrix3, RealField, Rotation3, Translation3, Unit, Vector3};
use rayon::prelude::*;

use super::model::{BaseKind, JointDrive, JointKind, KinematicModel, FLOATING_BASE_DOF};

/// Scalar types FK runs in.
pub trait Real: RealField + Copy + Send + Sync + 'static {
    fn of(x: f64) -> Self;
}
impl Real for f32 {
    fn of(x: f64) -> Self {
        x as f32
    }
}
impl Real for f64 {
    fn of(x: f64) -> Self {
        x
    }
}

/// `world_T_link` for one link (metres).
pub type Pose<T> = IsometryMatrix3<T>;

#[derive(Debug, Clone)]
enum Motion<T: Real> {
    Fixed,
    /// `origin.R * Rot(axis, a) = A + sin(a) * B + (1 - cos(a)) * C` with
    /// `A = origin.R`, `B = A K`, `C = A K^2` and `K` the axis' cross-product
    /// matrix (Rodrigues' formula folded into the joint origin, precomputed).
    ///
    /// `aligned`: the axis is `sign * e_axis` (as in most URDFs), which the
    /// lane FK turns into a rotation of two columns of `parent * origin`.
    Revolute {
        b: Matrix3<T>,
        c: Matrix3<T>,
        src: Source<T>,
        aligned: Option<(usize, T)>,
    },
    Prismatic {
        axis: Vector3<T>,
        src: Source<T>,
    },
    Ball {
        offset: usize,
    },
}

#[derive(Debug, Clone, Copy)]
enum Source<T: Real> {
    Config(usize),
    Mimic { slot: usize, multiplier: T, offset: T },
    Const(T),
}

impl<T: Real> Source<T> {
    #[inline(always)]
    fn value(&self, q: &[T]) -> T {
        match *self {
            Source::Config(i) => q[i],
            Source::Mimic { slot, multiplier, offset } => multiplier * q[slot] + offset,
            Source::Const(v) => v,
        }
    }
}

#[derive(Debug, Clone)]
struct Step<T: Real> {
    parent: usize,
    origin: IsometryMatrix3<T>,
    /// The origin's rotation is exactly the identity (the lane FK then skips
    /// the rotation product).
    origin_unrotated: bool,
    motion: Motion<T>,
}

/// Forward kinematics compiled for one model and scalar type.
#[derive(Debug, Clone)]
pub struct FkPlan<T: Real> {
    base: BaseKind,
    dof: usize,
    /// One step per non-root link, in link order (link i+1 is computed by step i).
    steps: Vec<Step<T>>,
}

/// Rotation matrix from the continuous 6D representation `[a1, a2]` (the first
/// two columns, before orthonormalisation) by Gram-Schmidt. The input must not
/// be degenerate (|a1| > 0 and a2 not parallel to a1).
#[inline]
pub fn rotation_from_6d<T: Real>(r: &[T]) -> Matrix3<T> {
    let a1 = Vector3::new(r[0], r[1], r[2]);
    let a2 = Vector3::new(r[3], r[4], r[5]);
    let b1 = a1.normalize();
    let b2 = (a2 - b1 * b1.dot(&a2)).normalize();
    let b3 = b1.cross(&b2);
    Matrix3::from_columns(&[b1, b2, b3])
}

/// The 6D representation of a rotation: its first two columns.
pub fn rotation_to_6d<T: Real>(r: &Matrix3<T>) -> [T; 6] {
    [r[(0, 0)], r[(1, 0)], r[(2, 0)], r[(0, 1)], r[(1, 1)], r[(2, 1)]]
}

/// Rotation by the axis-angle vector `w` (radians), Rodrigues' formula.
#[inline]
pub fn rotation_from_axis_angle<T: Real>(w: Vector3<T>) -> Rotation3<T> {
    Rotation3::new(w)
}

impl KinematicModel {
    /// Compiles this model's forward kinematics for scalar type `T`.
    pub fn fk_plan<T: Real>(&self) -> FkPlan<T> {
        let cast_pose = |p: &super::model::Pose64| -> IsometryMatrix3<T> {
            let m = p.rotation.matrix();
            let r = Matrix3::from_fn(|i, j| T::of(m[(i, j)]));
            IsometryMatrix3::from_parts(
                Translation3::new(T::of(p.translation.x), T::of(p.translation.y), T::of(p.translation.z)),
                Rotation3::from_matrix_unchecked(r),
            )
        };
        let source = |drive: &JointDrive| -> Source<T> {
            match *drive {
                JointDrive::Config { offset } => Source::Config(offset),
                JointDrive::Mimic { leader_offset, multiplier, offset, .. } => {
                    Source::Mimic { slot: leader_offset, multiplier: T::of(multiplier), offset: T::of(offset) }
                }
                JointDrive::Locked { value } => Source::Const(T::of(value)),
                JointDrive::None => Source::Const(T::zero()),
            }
        };
        let vec3 = |a: &[f64; 3]| Vector3::new(T::of(a[0]), T::of(a[1]), T::of(a[2]));
        let steps = self.links[1..]
            .iter()
            .map(|link| {
                let j = &self.joints[link.parent_joint.expect("non-root link has a parent joint")];
                let origin = cast_pose(&j.origin);
                let motion = match &j.kind {
                    JointKind::Fixed => Motion::Fixed,
                    JointKind::Revolute { axis } | JointKind::Continuous { axis } => {
                        let k = Unit::new_normalize(vec3(axis)).cross_matrix();
                        let a = *origin.rotation.matrix();
                        let aligned = (0..3).find(|&i| axis[i].abs() == 1.0 && (0..3).all(|o| o == i || axis[o] == 0.0)).map(|i| (i, T::of(axis[i])));
                        Motion::Revolute { b: a * k, c: a * k * k, src: source(&j.drive), aligned }
                    }
                    JointKind::Prismatic { axis } => Motion::Prismatic { axis: vec3(axis), src: source(&j.drive) },
                    JointKind::Ball => match j.drive {
                        JointDrive::Config { offset } => Motion::Ball { offset },
                        _ => Motion::Fixed,
                    },
                };
                // A locked joint's motion is constant: fold it into the origin.
                let (origin, motion) = match (&motion, &j.drive) {
                    (Motion::Revolute { .. }, JointDrive::Locked { value }) => {
                        let (JointKind::Revolute { axis } | JointKind::Continuous { axis }) = &j.kind else { unreachable!() };
                        let r = Rotation3::from_axis_angle(&Unit::new_normalize(vec3(axis)), T::of(*value));
                        (origin * IsometryMatrix3::from_parts(Translation3::identity(), r), Motion::Fixed)
                    }
                    (Motion::Prismatic { axis, src }, JointDrive::Locked { .. }) => {
                        let t = Translation3::from(*axis * src.value(&[]));
                        (origin * IsometryMatrix3::from_parts(t, Rotation3::identity()), Motion::Fixed)
                    }
                    _ => (origin, motion),
                };
                let origin_unrotated = *origin.rotation.matrix() == Matrix3::identity();
                Step { parent: j.parent_link, origin, origin_unrotated, motion }
            })
            .collect();
        FkPlan { base: self.layout.base, dof: self.dof(), steps }
    }
}

impl<T: Real> FkPlan<T> {
    pub fn dof(&self) -> usize {
        self.dof
    }
    pub fn n_links(&self) -> usize {
        self.steps.len() + 1
    }

    /// World pose of every link for one configuration `q` (length `dof`), written to `out` (length `n_links`).
    #[inline]
    pub fn forward(&self, q: &[T], out: &mut [Pose<T>]) {
        assert_eq!(q.len(), self.dof, "configuration length");
        assert_eq!(out.len(), self.n_links(), "output length");
        out[0] = match self.base {
            BaseKind::Fixed => Pose::identity(),
            BaseKind::Floating => {
                IsometryMatrix3::from_parts(Translation3::new(q[0], q[1], q[2]), Rotation3::from_matrix_unchecked(rotation_from_6d(&q[3..FLOATING_BASE_DOF])))
            }
        };
        for (i, step) in self.steps.iter().enumerate() {
            out[i + 1] = out[step.parent] * self.local(step, q);
        }
    }

    #[inline(always)]
    fn local(&self, step: &Step<T>, q: &[T]) -> IsometryMatrix3<T> {
        match &step.motion {
            Motion::Fixed => step.origin,
            Motion::Revolute { b, c, src, .. } => {
                let (sin, cos) = src.value(q).sin_cos();
                let r = step.origin.rotation.matrix() + b * sin + c * (T::one() - cos);
                IsometryMatrix3::from_parts(step.origin.translation, Rotation3::from_matrix_unchecked(r))
            }
            Motion::Prismatic { axis, src } => {
                let t = step.origin.rotation * (*axis * src.value(q));
                IsometryMatrix3::from_parts(Translation3::from(step.origin.translation.vector + t), step.origin.rotation)
            }
            Motion::Ball { offset } => {
                let w = Vector3::new(q[*offset], q[offset + 1], q[offset + 2]);
                IsometryMatrix3::from_parts(step.origin.translation, step.origin.rotation * rotation_from_axis_angle(w))
            }
        }
    }

    /// Parent link of every link (`None` for the root).
    pub fn parents(&self) -> Vec<Option<usize>> {
        std::iter::once(None).chain(self.steps.iter().map(|s| Some(s.parent))).collect()
    }

    /// FK for `qs.len() / dof` configurations, row-major, on the calling thread.
    pub fn forward_batch(&self, qs: &[T], out: &mut [Pose<T>]) {
        let n = self.check_batch(qs, out);
        let l = self.n_links();
        for i in 0..n {
            self.forward(&qs[i * self.dof..(i + 1) * self.dof], &mut out[i * l..(i + 1) * l]);
        }
    }

    /// FK for a batch, split over rayon's thread pool.
    pub fn forward_batch_par(&self, qs: &[T], out: &mut [Pose<T>]) {
        self.check_batch(qs, out);
        const CHUNK: usize = 256;
        let l = self.n_links();
        if self.dof == 0 {
            out.iter_mut().for_each(|p| *p = Pose::identity());
            return;
        }
        qs.par_chunks(self.dof * CHUNK).zip(out.par_chunks_mut(l * CHUNK)).for_each(|(q, o)| self.forward_batch(q, o));
    }

    fn check_batch(&self, qs: &[T], out: &[Pose<T>]) -> usize {
        let n = qs.len().checked_div(self.dof).unwrap_or_else(|| out.len() / self.n_links());
        assert_eq!(qs.len(), n * self.dof, "batch length is not a multiple of dof");
        assert_eq!(out.len(), n * self.n_links(), "output length");
        n
    }

    /// Convenience: FK of one configuration into a new vector.
    pub fn poses(&self, q: &[T]) -> Vec<Pose<T>> {
        let mut out = vec![Pose::identity(); self.n_links()];
        self.forward(q, &mut out);
        out
    }
}

/// World poses of one link for the `L` configurations of a block (one per
/// lane), f32: `r[3 * i + j][lane]` is R_ij and `t[i][lane]` the translation
/// (metres) of `world_T_link`.
#[derive(Clone, Copy)]
pub struct LanePose<const L: usize> {
    pub r: [[f32; L]; 9],
    pub t: [[f32; L]; 3],
}

impl<const L: usize> LanePose<L> {
    pub const IDENTITY: Self = {
        let mut r = [[0.0; L]; 9];
        r[0] = [1.0; L];
        r[4] = [1.0; L];
        r[8] = [1.0; L];
        LanePose { r, t: [[0.0; L]; 3] }
    };

    /// `out = self * (R, t)` for a transform that is the same in every lane.
    #[inline(always)]
    fn compose_const(&self, r: &Matrix3<f32>, t: &Vector3<f32>, out: &mut Self) {
        // Row by row, so that each row of `self` is loaded once for its four outputs.
        let col = |j: usize| [r[(0, j)], r[(1, j)], r[(2, j)]];
        let (c0, c1, c2, ct) = (col(0), col(1), col(2), [t.x, t.y, t.z]);
        for i in 0..3 {
            let (x, y, z) = (&self.r[3 * i], &self.r[3 * i + 1], &self.r[3 * i + 2]);
            let [o0, o1, o2] = out.r.get_disjoint_mut([3 * i, 3 * i + 1, 3 * i + 2]).expect("three distinct entries");
            let (ot, st) = (&mut out.t[i], &self.t[i]);
            for l in 0..L {
                let (a, b, c) = (x[l], y[l], z[l]);
                o0[l] = dot3(a, b, c, c0);
                o1[l] = dot3(a, b, c, c1);
                o2[l] = dot3(a, b, c, c2);
                ot[l] = c.mul_add(ct[2], b.mul_add(ct[1], a.mul_add(ct[0], st[l])));
            }
        }
    }

    /// `out = self * step.origin`, without the rotation product where the
    /// origin has no rotation.
    #[inline(always)]
    fn compose_origin(&self, step: &Step<f32>, out: &mut Self) {
        let o = &step.origin;
        if step.origin_unrotated {
            out.r = self.r;
            self.translate_const(&o.translation.vector, out);
        } else {
            self.compose_const(o.rotation.matrix(), &o.translation.vector, out);
        }
    }

    /// `out.t = self * t` for a translation that is the same in every lane.
    #[inline(always)]
    fn translate_const(&self, t: &Vector3<f32>, out: &mut Self) {
        for i in 0..3 {
            for l in 0..L {
                out.t[i][l] = self.r[3 * i + 2][l].mul_add(t.z, self.r[3 * i + 1][l].mul_add(t.y, self.r[3 * i][l].mul_add(t.x, self.t[i][l])));
            }
        }
    }

    /// `out = self * (R_lane, t)` for a rotation that varies by lane and a constant translation.
    #[inline(always)]
    fn compose_lanes(&self, r: &[[f32; L]; 9], t: &Vector3<f32>, out: &mut Self) {
        for i in 0..3 {
            for j in 0..3 {
                for l in 0..L {
                    out.r[3 * i + j][l] = self.r[3 * i][l] * r[j][l] + self.r[3 * i + 1][l] * r[3 + j][l] + self.r[3 * i + 2][l] * r[6 + j][l];
                }
            }
            for l in 0..L {
                out.t[i][l] = self.t[i][l] + (self.r[3 * i][l] * t.x + self.r[3 * i + 1][l] * t.y + self.r[3 * i + 2][l] * t.z);
            }
        }
    }
}

/// `a x + b y + c z` for `col = (x, y, z)`, fused multiply-adds (exact on any
/// CPU; one instruction where the caller enables FMA).
#[inline(always)]
fn dot3(a: f32, b: f32, c: f32, col: [f32; 3]) -> f32 {
    c.mul_add(col[2], b.mul_add(col[1], a * col[0]))
}

/// `(sin x, cos x)` in f32 for every lane, branch-free so that it vectorizes:
/// x is reduced by the nearest multiple of pi/2 (Cody-Waite, pi/2 split in
/// three parts), then the minimax polynomials of Cephes' `sinf`/`cosf` on
/// [-pi/4, pi/4]. Absolute error below 1e-6 for |x| < 1e4
/// (`lane_sin_cos_matches_f64` checks it).
#[inline(always)]
pub fn lane_sin_cos<const L: usize>(x: &[f32; L], s: &mut [f32; L], c: &mut [f32; L]) {
    // 1.5 * 2^23: adding and subtracting it rounds an f32 to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    const PIO2_1: f32 = 1.570_312_5;
    const PIO2_2: f32 = 4.837_513e-4;
    const PIO2_3: f32 = 7.549_79e-8;
    for l in 0..L {
        let y = x[l] * std::f32::consts::FRAC_2_PI + ROUND;
        let jf = y - ROUND;
        // y's low mantissa bits are 2^22 + j, so they give j mod 4 without a conversion.
        let j = y.to_bits();
        let r = (-jf).mul_add(PIO2_3, (-jf).mul_add(PIO2_2, (-jf).mul_add(PIO2_1, x[l])));
        let z = r * r;
        let sr = (r * z).mul_add(z.mul_add(z.mul_add(-1.951_529_6e-4, 8.332_161e-3), -1.666_665_5e-1), r);
        let cr = (z * z).mul_add(z.mul_add(z.mul_add(2.443_315_7e-5, -1.388_731_6e-3), 4.166_664_6e-2), (-0.5f32).mul_add(z, 1.0));
        // sin(r + j pi/2), cos(r + j pi/2)
        let odd = j & 1 != 0;
        let (s1, c1) = if odd { (cr, -sr) } else { (sr, cr) };
        let neg = j & 2 != 0;
        s[l] = if neg { -s1 } else { s1 };
        c[l] = if neg { -c1 } else { c1 };
    }
}

impl FkPlan<f32> {
    /// Whether [`FkPlan::forward_lanes`] handles every link (fixed, revolute
    /// and prismatic joints; a ball joint needs the scalar path).
    pub fn supports_lanes(&self) -> bool {
        self.steps.iter().all(|s| !matches!(s.motion, Motion::Ball { .. }))
    }

    /// FK of the `L` configurations of a block: `q[slot][lane]`, the base pose
    /// per lane already in `out[0]` (the caller has its rotation matrix), and
    /// every link whose `needed` entry is set (the set must hold the ancestors
    /// of its links) written to `out`. Requires [`FkPlan::supports_lanes`].
    #[inline(always)]
    pub fn forward_lanes<const L: usize>(&self, q: &[[f32; L]], needed: &[bool], out: &mut [LanePose<L>]) {
        let mut v = [0.0f32; L];
        let (mut s, mut c) = ([0.0f32; L], [0.0f32; L]);
        let mut r = [[0.0f32; L]; 9];
        for (i, step) in self.steps.iter().enumerate() {
            if !needed[i + 1] {
                continue;
            }
            let (done, rest) = out.split_at_mut(i + 1);
            let (parent, dst) = (&done[step.parent], &mut rest[0]);
            let value = |src: &Source<f32>, v: &mut [f32; L]| match *src {
                Source::Config(k) => *v = q[k],
                Source::Mimic { slot, multiplier, offset } => {
                    for l in 0..L {
                        v[l] = multiplier * q[slot][l] + offset;
                    }
                }
                Source::Const(x) => *v = [x; L],
            };
            let o = &step.origin;
            match &step.motion {
                Motion::Fixed | Motion::Ball { .. } => parent.compose_origin(step, dst),
                Motion::Revolute { b, c: cm, src, aligned } => {
                    let angle = match *src {
                        Source::Config(k) => &q[k],
                        _ => {
                            value(src, &mut v);
                            &v
                        }
                    };
                    lane_sin_cos(angle, &mut s, &mut c);
                    let a = o.rotation.matrix();
                    if let Some((axis, sign)) = *aligned {
                        // parent * origin * Rot(sign e_axis, q): columns i, j = the two other
                        // axes (cyclic) turn by the angle.
                        let (ci, cj) = ((axis + 1) % 3, (axis + 2) % 3);
                        parent.compose_origin(step, dst);
                        for row in 0..3 {
                            let [xi, xj] = dst.r.get_disjoint_mut([3 * row + ci, 3 * row + cj]).expect("two distinct columns");
                            for l in 0..L {
                                let (x, y, sl) = (xi[l], xj[l], sign * s[l]);
                                xi[l] = c[l].mul_add(x, sl * y);
                                xj[l] = c[l].mul_add(y, -(sl * x));
                            }
                        }
                    } else {
                        for i in 0..3 {
                            for j in 0..3 {
                                let (a, b, cc) = (a[(i, j)], b[(i, j)], cm[(i, j)]);
                                for l in 0..L {
                                    r[3 * i + j][l] = a + s[l] * b + (1.0 - c[l]) * cc;
                                }
                            }
                        }
                        parent.compose_lanes(&r, &o.translation.vector, dst)
                    }
                }
                Motion::Prismatic { axis, src } => {
                    value(src, &mut v);
                    let d = o.rotation * *axis;
                    parent.compose_origin(step, dst);
                    for i in 0..3 {
                        for l in 0..L {
                            dst.t[i][l] += v[l] * (parent.r[3 * i][l] * d.x + parent.r[3 * i + 1][l] * d.y + parent.r[3 * i + 2][l] * d.z);
                        }
                    }
                }
            };
        }
    }
}
