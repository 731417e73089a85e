//! The appendix's sampler (see the module docs), evaluated for a block of `L`
//! examples at a time. Every per-example quantity is an array over the block's
//! lanes (`[f32; L]`), so the arithmetic compiles to SIMD instructions: the
//! random streams (one xoshiro256++ state per lane), the uniform and Gaussian
//! draws, the base rotations and the forward kinematics of every link. Only
//! the draws with rejection (K and the distinct template points) and the
//! gathering of the selected points run lane by lane.
//!
//! Each lane consumes its own stream in the same order whatever L is, and
//! f32 arithmetic is exact IEEE: no reassociation, and the fused multiply-adds
//! are written out (`mul_add`, correctly rounded on every CPU: one instruction
//! where FMA is enabled, a libm call elsewhere). So an example is the same
//! bits in a block of [`LANES`] (the shard writer, compiled for AVX-512 or
//! AVX2 with FMA when the CPU has them) and in a block of 1
//! (`Sampler::example`); tests check both. 64 lanes measured fastest here
//! (AVX2: 16 lanes 25% slower, 32 4%, 128 5%; AVX-512: 128 lanes 8% slower).
//!
//! Random numbers per example, in order: uniforms for q_contact (two 24-bit
//! uniforms per 64-bit draw), standard normals for the noise (Box-Muller, two
//! per draw; |z| is at most 5.77 as u1 has 24 bits, a tail of probability
//! 8e-9), then K and the template indices (Lemire's unbiased bounded integers,
//! rejection sampling for distinctness). Arithmetic is f32 (the shards store
//! f32): a contact is within a few 1e-7 m of f64 FK of its stored q_contact.

use crate::embodiment::fk::{lane_sin_cos, LanePose};
use crate::embodiment::model::Pose64;
use crate::embodiment::{BaseKind, FLOATING_BASE_DOF};

use super::{Sampler, BASE_HALF_EXTENT_M, CONTACT_FEATURES, K_MAX, K_MIN, SD_JOINT_FRACTION_OF_RANGE, SD_ROTATION_DEG, SD_TRANSLATION_M};

/// Lanes of the block the shard writer uses.
pub const LANES: usize = 64;

/// 2^-24: a 24-bit integer to a uniform in [0, 1).
const INV_2_24: f32 = 1.0 / 16_777_216.0;
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// One block's working arrays (reused between blocks).
pub struct Block<const L: usize> {
    rng: [[u64; L]; 4],
    draws: [u64; L],
    uniforms: Vec<[f32; L]>,
    normals: Vec<[f32; L]>,
    pub(super) q_contact: Vec<[f32; L]>,
    pub(super) q_init: Vec<[f32; L]>,
    pub(super) q_goal: Vec<[f32; L]>,
    /// Joint noise before clamping (zero for base slots).
    pub(super) noise: Vec<[f32; L]>,
    poses: Vec<LanePose<L>>,
    poses64: Vec<Pose64>,
    q64: Vec<f64>,
    pub(super) k: [usize; L],
    pub(super) indices: [[i32; K_MAX]; L],
    pub(super) contacts: [[f32; K_MAX * CONTACT_FEATURES]; L],
    /// Mask bit words: `mask[w][lane]` holds slots `64 w ..`.
    pub(super) mask: Vec<[u64; L]>,
}

impl<const L: usize> Default for Block<L> {
    fn default() -> Self {
        Block {
            rng: [[0; L]; 4],
            draws: [0; L],
            uniforms: Vec::new(),
            normals: Vec::new(),
            q_contact: Vec::new(),
            q_init: Vec::new(),
            q_goal: Vec::new(),
            noise: Vec::new(),
            poses: Vec::new(),
            poses64: Vec::new(),
            q64: Vec::new(),
            k: [0; L],
            indices: [[-1; K_MAX]; L],
            contacts: [[0.0; K_MAX * CONTACT_FEATURES]; L],
            mask: Vec::new(),
        }
    }
}

/// SplitMix64's output for state `z + gamma` (Steele, Lea, Flood 2014).
pub(super) fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(GOLDEN_GAMMA);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The stream's starting word for example `index` of dataset `seed`.
pub(super) fn stream_word(seed: u64, index: u64) -> u64 {
    stream_word_of(splitmix64(seed), index)
}

/// [`stream_word`] from the dataset's word `splitmix64(seed)`.
#[inline(always)]
fn stream_word_of(seed_word: u64, index: u64) -> u64 {
    seed_word ^ splitmix64(index ^ 0xD1B5_4A32_D192_ED03)
}

/// One xoshiro256++ step (Blackman and Vigna 2019) of lane `l`.
#[inline(always)]
fn next_lane<const L: usize>(s: &mut [[u64; L]; 4], l: usize) -> u64 {
    let out = s[0][l].wrapping_add(s[3][l]).rotate_left(23).wrapping_add(s[0][l]);
    let t = s[1][l] << 17;
    s[2][l] ^= s[0][l];
    s[3][l] ^= s[1][l];
    s[1][l] ^= s[2][l];
    s[0][l] ^= s[3][l];
    s[2][l] ^= t;
    s[3][l] = s[3][l].rotate_left(45);
    out
}

#[inline(always)]
fn next_all<const L: usize>(s: &mut [[u64; L]; 4], out: &mut [u64; L]) {
    for l in 0..L {
        out[l] = next_lane(s, l);
    }
}

/// The two 24-bit integers of a draw (bits 40..64 and 16..40).
#[inline(always)]
fn halves(x: u64) -> (f32, f32) {
    ((x >> 40) as i32 as f32, ((x >> 16) & 0xFF_FFFF) as i32 as f32)
}

/// The uniforms (`2 pairs` rows) and then the normals' raw halves (`2 pairs` rows
/// of 24-bit integers as f32) of a block: the same draws as [`next_all`] and
/// [`halves`] `2 pairs` times, with each group of eight lanes' streams held in
/// registers throughout.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq")]
fn draw_halves_avx512<const L: usize>(rng: &mut [[u64; L]; 4], pairs: usize, u: &mut [[f32; L]], raw: &mut [[f32; L]]) {
    use std::arch::x86_64::*;
    assert!(L.is_multiple_of(8) && u.len() >= 2 * pairs && raw.len() >= 2 * pairs);
    let next = |s: &mut [__m512i; 4]| {
        let out = _mm512_add_epi64(_mm512_rol_epi64::<23>(_mm512_add_epi64(s[0], s[3])), s[0]);
        let t = _mm512_slli_epi64::<17>(s[1]);
        s[2] = _mm512_xor_si512(s[2], s[0]);
        s[3] = _mm512_xor_si512(s[3], s[1]);
        s[1] = _mm512_xor_si512(s[1], s[2]);
        s[0] = _mm512_xor_si512(s[0], s[3]);
        s[2] = _mm512_xor_si512(s[2], t);
        s[3] = _mm512_rol_epi64::<45>(s[3]);
        out
    };
    // (bits 40..64, bits 16..40) as f32, like `halves`.
    let halves8 = |x: __m512i| {
        (_mm512_cvtepi64_ps(_mm512_srli_epi64::<40>(x)), _mm512_cvtepi64_ps(_mm512_and_si512(_mm512_srli_epi64::<16>(x), _mm512_set1_epi64(0xFF_FFFF))))
    };
    let scale = _mm256_set1_ps(INV_2_24);
    for g in (0..L).step_by(8) {
        // SAFETY (loads and stores): g + 8 <= L for every row touched.
        let mut s: [__m512i; 4] = std::array::from_fn(|w| unsafe { _mm512_loadu_si512(rng[w][g..g + 8].as_ptr() as *const __m512i) });
        for p in 0..pairs {
            let (x, y) = halves8(next(&mut s));
            unsafe {
                _mm256_storeu_ps(u[2 * p][g..g + 8].as_mut_ptr(), _mm256_mul_ps(x, scale));
                _mm256_storeu_ps(u[2 * p + 1][g..g + 8].as_mut_ptr(), _mm256_mul_ps(y, scale));
            }
        }
        for p in 0..pairs {
            let (x, y) = halves8(next(&mut s));
            unsafe {
                _mm256_storeu_ps(raw[2 * p][g..g + 8].as_mut_ptr(), x);
                _mm256_storeu_ps(raw[2 * p + 1][g..g + 8].as_mut_ptr(), y);
            }
        }
        for (w, v) in s.iter().enumerate() {
            unsafe { _mm512_storeu_si512(rng[w][g..g + 8].as_mut_ptr() as *mut __m512i, *v) };
        }
    }
}

/// Uniform integer in `0..n` from lane `l`'s stream (Lemire 2019, unbiased).
#[inline(always)]
fn below<const L: usize>(s: &mut [[u64; L]; 4], l: usize, n: u32) -> u32 {
    loop {
        let (v, rejected) = bounded(next_lane(s, l), n, n.wrapping_neg() % n);
        if !rejected {
            return v;
        }
    }
}

/// One step of Lemire's method on a draw: the value in `0..n`, and whether the
/// draw must be rejected (and another one taken) to keep the result unbiased;
/// `threshold` is `n.wrapping_neg() % n` (2^32 mod n).
#[inline(always)]
fn bounded(draw: u64, n: u32, threshold: u32) -> (u32, bool) {
    let m = (draw >> 32) * n as u64;
    ((m >> 32) as u32, (m as u32) < threshold)
}

/// Natural logarithm in f32 for x in (0, 1] (Cephes' `logf`: x = m 2^e with m
/// in [sqrt(1/2), sqrt(2)), a degree-9 polynomial in m - 1); branch-free.
#[inline(always)]
fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let e0 = ((bits >> 23) & 0xff) as i32 - 126;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
    let small = m < std::f32::consts::FRAC_1_SQRT_2;
    let e = if small { e0 - 1 } else { e0 } as f32;
    let f = if small { m + m - 1.0 } else { m - 1.0 };
    let z = f * f;
    let mut y: f32 = 7.037_683_6e-2;
    for c in [-1.151_461e-1, 1.167_699_9e-1, -1.242_014_1e-1, 1.424_932_3e-1, -1.666_805_8e-1, 2.000_071_5e-1, -2.499_999_4e-1, 3.333_333e-1] {
        y = y.mul_add(f, c);
    }
    y = (y * f) * z;
    y = e.mul_add(-2.121_944_4e-4, y);
    y = (-0.5f32).mul_add(z, y);
    e.mul_add(0.693_359_4, f + y)
}

/// The largest f32 that is at most `x` / the smallest that is at least `x`
/// (limits rounded inward, so a stored value never leaves the f64 limits).
fn f32_at_most(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) > x {
        y.next_down()
    } else {
        y
    }
}
fn f32_at_least(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) < x {
        y.next_up()
    } else {
        y
    }
}

/// Per-slot constants of the kernel (f32, limits rounded inward).
#[derive(Debug, Clone)]
pub(super) struct SlotConstants {
    lower: Vec<f32>,
    upper: Vec<f32>,
    /// Whether the slot has finite limits (drawn uniformly, clamped after the noise).
    bounded: Vec<bool>,
    sd: Vec<f32>,
}

impl SlotConstants {
    pub(super) fn new(slots: &[crate::embodiment::model::ConfigSlot]) -> Self {
        let bounded: Vec<bool> = slots.iter().map(|s| s.lower.is_finite() && s.upper.is_finite()).collect();
        SlotConstants {
            lower: slots.iter().map(|s| if s.lower.is_finite() { f32_at_least(s.lower) } else { 0.0 }).collect(),
            upper: slots.iter().map(|s| if s.upper.is_finite() { f32_at_most(s.upper) } else { 0.0 }).collect(),
            // Joint noise sd: 0.05 x the range (appendix A.1.1); none without finite limits.
            sd: slots.iter().zip(&bounded).map(|(s, &b)| if b { (SD_JOINT_FRACTION_OF_RANGE * (s.upper - s.lower)) as f32 } else { 0.0 }).collect(),
            bounded,
        }
    }
}

impl Sampler<'_> {
    /// Examples `first..first + L` of dataset `seed` into `b`.
    ///
    /// `avx512`: the caller runs with AVX-512 F and DQ (the random streams then
    /// advance eight lanes at a time in registers).
    #[inline(always)]
    pub(super) fn block<const L: usize>(&self, seed: u64, first: u64, b: &mut Block<L>, avx512: bool) {
        let dof = self.dof();
        let words = self.words;
        let floating = self.model.layout.base == BaseKind::Floating;
        let j0 = self.model.layout.joint_offset();
        let c = &self.slots;
        // Uniforms: base translation (3) and rotation (3), then one per joint slot;
        // as many standard normals.
        let ju = if floating { 6 } else { 0 };
        let pairs = (ju + dof - j0).div_ceil(2);
        b.uniforms.resize(2 * pairs, [0.0; L]);
        b.normals.resize(2 * pairs, [0.0; L]);
        b.q_contact.resize(dof, [0.0; L]);
        b.q_init.resize(dof, [0.0; L]);
        b.q_goal.resize(dof, [0.0; L]);
        b.noise.resize(dof, [0.0; L]);
        b.mask.resize(words, [0; L]);
        b.poses.resize(self.plan32.n_links(), LanePose::IDENTITY);
        let Block { rng, draws, uniforms, normals, q_contact, q_init, q_goal, noise, poses, poses64, q64, k: ks, indices, contacts, mask } = b;
        let (u, nz) = (&mut uniforms[..], &mut normals[..]);
        let (qc, qi, qg, noise, mask) = (&mut q_contact[..], &mut q_init[..], &mut q_goal[..], &mut noise[..], &mut mask[..]);

        let seed_word = splitmix64(seed);
        for l in 0..L {
            let mut st = stream_word_of(seed_word, first + l as u64);
            for w in 0..4 {
                rng[w][l] = splitmix64(st);
                st = st.wrapping_add(GOLDEN_GAMMA);
            }
        }
        // The uniforms' draws, then the normals' (their two 24-bit halves, kept in the
        // normals' rows until Box-Muller turns them into normals).
        #[cfg(target_arch = "x86_64")]
        let in_registers = avx512 && L.is_multiple_of(8);
        #[cfg(not(target_arch = "x86_64"))]
        let in_registers = {
            let _ = avx512;
            false
        };
        if in_registers {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the caller runs with AVX-512 F and DQ.
            unsafe {
                draw_halves_avx512(rng, pairs, u, nz)
            };
        } else {
            for p in 0..pairs {
                next_all(rng, draws);
                let (lo, hi) = u.split_at_mut(2 * p + 1);
                let (ua, ub) = (&mut lo[2 * p], &mut hi[0]);
                for l in 0..L {
                    let (x, y) = halves(draws[l]);
                    ua[l] = x * INV_2_24;
                    ub[l] = y * INV_2_24;
                }
            }
        }
        // Box-Muller.
        let (mut r, mut th, mut sn, mut cs) = ([0.0f32; L], [0.0f32; L], [0.0f32; L], [0.0f32; L]);
        for p in 0..pairs {
            if in_registers {
                (r, th) = (nz[2 * p], nz[2 * p + 1]);
            } else {
                next_all(rng, draws);
                // Two passes, so that the f32 pass runs at full f32 vector width.
                for l in 0..L {
                    (r[l], th[l]) = halves(draws[l]);
                }
            }
            for l in 0..L {
                r[l] = (-2.0 * ln((r[l] + 1.0) * INV_2_24)).sqrt();
                th[l] = std::f32::consts::TAU * (th[l] * INV_2_24);
            }
            lane_sin_cos(&th, &mut sn, &mut cs);
            let (lo, hi) = nz.split_at_mut(2 * p + 1);
            let (na, nb) = (&mut lo[2 * p], &mut hi[0]);
            for l in 0..L {
                na[l] = r[l] * cs[l];
                nb[l] = r[l] * sn[l];
            }
        }
        // K and the distinct template points (the example's last draws): for all lanes
        // at once, K and then K_MAX candidates, each by Lemire's method. A lane where
        // a draw would be rejected or whose first K candidates repeat one is drawn
        // again one by one from its saved stream (0.7% of lanes for 1024 points),
        // which gives exactly the values of drawing every lane one by one.
        let n_points = self.template.len() as u32;
        let k_range = (K_MAX - K_MIN + 1) as u32;
        let (k_threshold, n_threshold) = (k_range.wrapping_neg() % k_range, n_points.wrapping_neg() % n_points);
        let saved = *rng;
        let (mut kd, mut redo) = ([0u32; L], [false; L]);
        next_all(rng, draws);
        for l in 0..L {
            let (v, rejected) = bounded(draws[l], k_range, k_threshold);
            (kd[l], redo[l]) = (v, rejected);
        }
        let mut cand = [[0u32; L]; K_MAX];
        for c in cand.iter_mut() {
            next_all(rng, draws);
            for l in 0..L {
                let (v, rejected) = bounded(draws[l], n_points, n_threshold);
                c[l] = v;
                redo[l] |= rejected;
            }
        }
        for b in 1..K_MAX {
            for a in 0..b {
                for l in 0..L {
                    redo[l] |= (b as u32) < K_MIN as u32 + kd[l] && cand[a][l] == cand[b][l];
                }
            }
        }
        for l in 0..L {
            let ix = &mut indices[l];
            *ix = [-1; K_MAX];
            if !redo[l] {
                let k = K_MIN + kd[l] as usize;
                ks[l] = k;
                for j in 0..k {
                    ix[j] = cand[j][l] as i32;
                }
                continue;
            }
            for w in 0..4 {
                rng[w][l] = saved[w][l];
            }
            let k = K_MIN + below(rng, l, k_range) as usize;
            ks[l] = k;
            for j in 0..k {
                ix[j] = loop {
                    let x = below(rng, l, n_points) as i32;
                    if !ix[..j].contains(&x) {
                        break x;
                    }
                };
            }
        }

        // q_contact's joints, uniform within the limits.
        for s in j0..dof {
            let (lo, hi) = (c.lower[s], c.upper[s]);
            let (q, us) = (&mut qc[s], &u[ju + s - j0]);
            if c.bounded[s] && hi > lo {
                for l in 0..L {
                    let v = lo + us[l] * (hi - lo);
                    q[l] = if v > hi { hi } else { v };
                }
            } else {
                *q = [lo; L];
            }
        }
        let (base, _) = poses.split_first_mut().expect("a model has a root link");
        *base = LanePose::IDENTITY;
        if floating {
            let h = f32_at_most(BASE_HALF_EXTENT_M);
            for a in 0..3 {
                let (q, us) = (&mut qc[a], &u[a]);
                for l in 0..L {
                    let v = -h + us[l] * (2.0 * h);
                    q[l] = if v > h { h } else { v };
                }
                base.t[a] = *q;
            }
            // Rotation uniform on SO(3) (Shoemake 1992): a unit quaternion from three uniforms.
            for l in 0..L {
                th[l] = std::f32::consts::TAU * u[4][l];
                r[l] = std::f32::consts::TAU * u[5][l];
            }
            let (mut s3, mut c3) = ([0.0f32; L], [0.0f32; L]);
            lane_sin_cos(&th, &mut sn, &mut cs);
            lane_sin_cos(&r, &mut s3, &mut c3);
            let rm = &mut base.r;
            let u3 = &u[3];
            for l in 0..L {
                let (a, bb) = ((1.0 - u3[l]).sqrt(), u3[l].sqrt());
                let (w, x, y, z) = (bb * c3[l], a * sn[l], a * cs[l], bb * s3[l]);
                rm[0][l] = 1.0 - 2.0 * (y * y + z * z);
                rm[1][l] = 2.0 * (x * y - w * z);
                rm[2][l] = 2.0 * (x * z + w * y);
                rm[3][l] = 2.0 * (x * y + w * z);
                rm[4][l] = 1.0 - 2.0 * (x * x + z * z);
                rm[5][l] = 2.0 * (y * z - w * x);
                rm[6][l] = 2.0 * (x * z - w * y);
                rm[7][l] = 2.0 * (y * z + w * x);
                rm[8][l] = 1.0 - 2.0 * (x * x + y * y);
            }
            // 6D: the first two columns.
            for (k, e) in [0, 3, 6, 1, 4, 7].into_iter().enumerate() {
                qc[3 + k] = rm[e];
            }
            // q_init's base: translation noise, and R_init = R_contact exp([w]x), w ~ N(0, sigma^2 I).
            for a in 0..3 {
                let (qi, qc, n) = (&mut qi[a], &qc[a], &nz[a]);
                for l in 0..L {
                    qi[l] = qc[l] + SD_TRANSLATION_M as f32 * n[l];
                }
            }
            let sd_r = SD_ROTATION_DEG.to_radians() as f32;
            let (n0, n1, n2) = (&nz[3], &nz[4], &nz[5]);
            for l in 0..L {
                let (wx, wy, wz) = (sd_r * n0[l], sd_r * n1[l], sd_r * n2[l]);
                r[l] = (wx * wx + wy * wy + wz * wz).sqrt();
                th[l] = 0.5 * r[l];
            }
            lane_sin_cos(&th, &mut sn, &mut cs);
            let mut e = [[0.0f32; L]; 9];
            for l in 0..L {
                let w = [sd_r * n0[l], sd_r * n1[l], sd_r * n2[l]];
                // exp([w]x) = I + A [w]x + B [w]x^2 with A = sin(t)/t, B = (1 - cos t)/t^2,
                // from the half angle (no cancellation); their limits as t -> 0.
                let t = r[l];
                let tiny = t < 1e-6;
                let inv = if tiny { 0.0 } else { 1.0 / t };
                let a = if tiny { 1.0 } else { 2.0 * sn[l] * cs[l] * inv };
                let bq = if tiny { 0.5 } else { 2.0 * sn[l] * sn[l] * inv * inv };
                let diag = 1.0 - bq * (t * t);
                e[0][l] = bq * w[0] * w[0] + diag;
                e[1][l] = bq * w[0] * w[1] - a * w[2];
                e[2][l] = bq * w[0] * w[2] + a * w[1];
                e[3][l] = bq * w[1] * w[0] + a * w[2];
                e[4][l] = bq * w[1] * w[1] + diag;
                e[5][l] = bq * w[1] * w[2] - a * w[0];
                e[6][l] = bq * w[2] * w[0] - a * w[1];
                e[7][l] = bq * w[2] * w[1] + a * w[0];
                e[8][l] = bq * w[2] * w[2] + diag;
            }
            // First two columns of R_contact * E.
            for (k, (i, j)) in [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)].into_iter().enumerate() {
                let (r0, r1, r2, e0, e1, e2, q) = (&rm[3 * i], &rm[3 * i + 1], &rm[3 * i + 2], &e[j], &e[3 + j], &e[6 + j], &mut qi[3 + k]);
                for l in 0..L {
                    q[l] = r0[l] * e0[l] + r1[l] * e1[l] + r2[l] * e2[l];
                }
            }
            for n in noise.iter_mut().take(FLOATING_BASE_DOF) {
                *n = [0.0; L];
            }
        }
        // q_init's joints: Gaussian noise of sd 0.05 x range, clamped to the limits.
        for s in j0..dof {
            let (lo, hi, sd, bounded) = (c.lower[s], c.upper[s], c.sd[s], c.bounded[s]);
            let (n, d, qc, qi) = (&nz[ju + s - j0], &mut noise[s], &qc[s], &mut qi[s]);
            for l in 0..L {
                d[l] = sd * n[l];
                let v = qc[l] + d[l];
                qi[l] = if !bounded {
                    v
                } else if v < lo {
                    lo
                } else if v > hi {
                    hi
                } else {
                    v
                };
            }
        }

        // The selected points at q_contact, and the mask.
        for m in mask.iter_mut() {
            *m = [0; L];
        }
        let cfe = CONTACT_FEATURES;
        if self.lanes_fk {
            self.plan32.forward_lanes(qc, &self.needed_links, poses);
            for l in 0..L {
                let out = &mut contacts[l];
                *out = [0.0; K_MAX * CONTACT_FEATURES];
                for j in 0..ks[l] {
                    let p = indices[l][j] as usize;
                    let (link, x, n) = &self.points32[p];
                    let pose = &poses[*link];
                    let o = &mut out[j * cfe..(j + 1) * cfe];
                    for i in 0..3 {
                        let (r0, r1, r2) = (pose.r[3 * i][l], pose.r[3 * i + 1][l], pose.r[3 * i + 2][l]);
                        o[i] = r2.mul_add(x[2], r1.mul_add(x[1], r0.mul_add(x[0], pose.t[i][l])));
                        o[3 + i] = r2.mul_add(n[2], r1.mul_add(n[1], r0 * n[0]));
                    }
                    for (w, m) in mask.iter_mut().zip(&self.point_mask[p * words..(p + 1) * words]) {
                        w[l] |= m;
                    }
                }
            }
        } else {
            // A MANO skin (or a joint the lane FK lacks): f64 FK and skinning per example.
            poses64.resize(self.plan.n_links(), Pose64::identity());
            for l in 0..L {
                q64.clear();
                q64.extend(qc.iter().map(|q| q[l] as f64));
                self.plan.forward(q64, poses64);
                let skin = self.template.skin_state(self.model, q64, poses64);
                let out = &mut contacts[l];
                *out = [0.0; K_MAX * CONTACT_FEATURES];
                for j in 0..ks[l] {
                    let p = indices[l][j] as usize;
                    let (x, n) = self.template.world_point(self.model, poses64, skin.as_ref(), p);
                    for (o, v) in out[j * cfe..(j + 1) * cfe].iter_mut().zip([x.x, x.y, x.z, n.x, n.y, n.z]) {
                        *o = v as f32;
                    }
                    for (w, m) in mask.iter_mut().zip(&self.point_mask[p * words..(p + 1) * words]) {
                        w[l] |= m;
                    }
                }
            }
        }
        // q_goal = m * q_contact + (1 - m) * q_init.
        for s in 0..dof {
            let (m, bit, qc, qi, qg) = (&mask[s / 64], s % 64, &qc[s], &qi[s], &mut qg[s]);
            for l in 0..L {
                // A bitwise blend (a branch or a select here compiles to per-lane loads).
                let on = 0u32.wrapping_sub((m[l] >> bit & 1) as u32);
                qg[l] = f32::from_bits((qc[l].to_bits() & on) | (qi[l].to_bits() & !on));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_sin_cos_matches_f64() {
        let xs: Vec<f32> =
            (0..20_000).map(|i| -40.0 + i as f32 * 0.004_000_1).chain([0.0, 1e-8, -1e-8, std::f32::consts::PI, std::f32::consts::TAU, 1e3, -1e4]).collect();
        let mut worst: f64 = 0.0;
        for chunk in xs.chunks(8) {
            let mut x = [0.0f32; 8];
            x[..chunk.len()].copy_from_slice(chunk);
            let (mut s, mut c) = ([0.0; 8], [0.0; 8]);
            lane_sin_cos(&x, &mut s, &mut c);
            for l in 0..chunk.len() {
                let (ws, wc) = (x[l] as f64).sin_cos();
                worst = worst.max((s[l] as f64 - ws).abs()).max((c[l] as f64 - wc).abs());
            }
        }
        assert!(worst < 1e-6, "sin/cos error {worst}");
    }

    #[test]
    fn ln_matches_f64_on_the_unit_interval() {
        let mut worst: f64 = 0.0;
        for i in 1..=(1u32 << 16) {
            let x = (i << 8) as f32 * INV_2_24;
            let got = ln(x) as f64;
            let want = (x as f64).ln();
            worst = worst.max((got - want).abs() / want.abs().max(1e-3));
        }
        assert!(worst < 2e-6, "ln relative error {worst}");
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn bounded_integers_cover_their_range_evenly() {
        let mut s = [[1u64, 2], [3, 4], [5, 6], [7, 8]];
        let mut count = [0usize; 5];
        for _ in 0..50_000 {
            count[below(&mut s, 1, 5) as usize] += 1;
        }
        // chi-square, 4 degrees of freedom, p = 0.001: 18.47
        let chi2: f64 = count.iter().map(|&c| (c as f64 - 10_000.0).powi(2) / 10_000.0).sum();
        assert!(chi2 < 18.47, "{count:?}");
    }

    #[test]
    fn limits_are_rounded_inward() {
        let x = std::f64::consts::FRAC_PI_2;
        assert!((f32_at_most(x) as f64) <= x && (f32_at_least(-x) as f64) >= -x);
        assert!((f32_at_most(0.4) as f64) <= 0.4 && (f32_at_most(0.4) as f64) > 0.4 - 1e-7);
        assert_eq!(f32_at_most(0.5), 0.5);
    }
}
