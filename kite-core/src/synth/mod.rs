//! Stage 3: kinematics-only synthesis of intent/configuration pairs (paper
//! Sec. 3.3, appendix A.1.1), exactly as the appendix states:
//!
//! - q_contact uniform within the joint limits; a floating base's translation
//!   uniform in [-0.40, 0.40]^3 m and its rotation uniform on SO(3);
//! - K_syn uniform in {2, ..., 6}; S = K distinct template points, uniform;
//! - c = the world positions and normals of the points in S at q_contact;
//! - q_init = q_contact + zero-mean Gaussian noise (translation sd 0.005 m,
//!   rotation sd 5 degrees, joints sd 0.05 x the joint's range), clamped to the
//!   limits. The rotation noise is `R_init = R_contact exp([w]x)` with
//!   `w ~ N(0, sigma^2 I_3)`, sigma = 5 degrees, applied in the base frame;
//! - m_s = 1 iff slot s affects a link holding a selected point (the floating
//!   base affects every link, so its slots always have m = 1);
//! - q_goal = m * q_contact + (1 - m) * q_init.
//!
//! Example i is drawn from its own random stream (xoshiro256++ seeded through
//! SplitMix64 from the dataset seed and i), so the data is identical whatever
//! the number of threads, and any example can be regenerated alone. The
//! sampler ([`kernel`]) computes in f32, the storage precision, 64 examples at
//! a time in SIMD lanes; `Sampler::example` runs the same code on one lane and
//! gives the same bits.

pub mod kernel;
pub mod preview;
pub mod store;

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::embodiment::{FkPlan, KinematicModel};
use crate::geometry::Template;

pub use kernel::LANES;
use kernel::{Block, SlotConstants};

/// Half extent of the floating-base translation box, metres (appendix A.1.1).
pub const BASE_HALF_EXTENT_M: f64 = 0.40;
/// K_syn range (appendix A.1.1).
pub const K_MIN: usize = 2;
pub const K_MAX: usize = 6;
/// q_init noise (appendix A.1.1).
pub const SD_TRANSLATION_M: f64 = 0.005;
pub const SD_ROTATION_DEG: f64 = 5.0;
pub const SD_JOINT_FRACTION_OF_RANGE: f64 = 0.05;
/// Values per contact: position (3, metres, world) + outward normal (3).
pub const CONTACT_FEATURES: usize = 6;

/// One synthesized pair (the stored f32 values, widened).
#[derive(Debug, Clone, PartialEq)]
pub struct Example {
    pub k: usize,
    /// Selected template indices, `-1` past `k`.
    pub indices: [i32; K_MAX],
    /// Per selected point: position then normal (world frame); zeros past `k`.
    pub contacts: [[f64; CONTACT_FEATURES]; K_MAX],
    pub q_contact: Vec<f64>,
    pub q_init: Vec<f64>,
    pub q_goal: Vec<f64>,
    pub mask: Vec<bool>,
}

/// Per-thread scratch for [`Sampler::example`].
#[derive(Default)]
pub struct Scratch(Box<Block<1>>);

/// Where examples are written: storage rows (f32 / u8), `n` examples.
pub struct Rows<'a> {
    /// `[n, K_MAX * CONTACT_FEATURES]`
    pub contacts: &'a mut [f32],
    pub k: &'a mut [u8],
    /// `[n, K_MAX]`
    pub indices: &'a mut [i32],
    /// `[n, dof]` each.
    pub q_contact: &'a mut [f32],
    pub q_init: &'a mut [f32],
    pub q_goal: &'a mut [f32],
    pub mask: &'a mut [u8],
}

/// Rows `0..n` of a row-major `[n, dof]` array from a block's slot-major
/// arrays (`src[slot][lane]`, lanes `0..n`); `avx2`: the CPU has AVX2, and
/// `dst` has 8 floats of slack after the `n` rows (see [`transpose8_avx2`]).
#[inline(always)]
fn transpose_into<const L: usize>(src: &[[f32; L]], dst: &mut [f32], n: usize, avx2: bool) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller has checked that the CPU has AVX2.
        return unsafe { transpose8_avx2(src, dst, n) };
    }
    let _ = avx2;
    let dof = src.len();
    for l in 0..n {
        for s in 0..dof {
            dst[l * dof + s] = src[s][l];
        }
    }
}

/// [`transpose_into`] in 8 x 8 tiles with AVX2 shuffles. A last partial tile of
/// slots is written first, as whole 8-float rows whose spill into the next row
/// that row's tiles then overwrite (the last row's lands in the 8 floats of slack
/// `dst` must have); lanes past a multiple of 8 are copied one by one.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn transpose8_avx2<const L: usize>(src: &[[f32; L]], dst: &mut [f32], n: usize) {
    use std::arch::x86_64::*;
    let dof = src.len();
    let (full_s, full_l) = (dof / 8 * 8, n / 8 * 8);
    assert!(dst.len() >= n * dof + 8, "the staging rows need 8 floats of slack");
    for l0 in (0..full_l).step_by(8) {
        for s0 in (full_s < dof).then_some(full_s).into_iter().chain((0..full_s).step_by(8)) {
            // SAFETY: each source slice has at least 8 lanes from l0 (l0 + 8 <= n <= L). Past
            // the last slot the partial tile repeats it; those values are overwritten.
            let v: [__m256; 8] = std::array::from_fn(|k| unsafe { _mm256_loadu_ps(src[(s0 + k).min(dof - 1)][l0..l0 + 8].as_ptr()) });
            // The standard 8 x 8 transpose: interleave pairs, then quads, then 128-bit halves.
            let t: [__m256; 8] = std::array::from_fn(|k| {
                let (a, b) = (v[k & !1], v[k | 1]);
                if k % 2 == 0 {
                    _mm256_unpacklo_ps(a, b)
                } else {
                    _mm256_unpackhi_ps(a, b)
                }
            });
            let u: [__m256; 8] = std::array::from_fn(|k| {
                let (a, b) = (t[k / 4 * 4 + k / 2 % 2], t[k / 4 * 4 + k / 2 % 2 + 2]);
                if k % 2 == 0 {
                    _mm256_shuffle_ps::<0x44>(a, b)
                } else {
                    _mm256_shuffle_ps::<0xEE>(a, b)
                }
            });
            let r: [__m256; 8] = std::array::from_fn(|k| {
                let (a, b) = (u[k % 4], u[k % 4 + 4]);
                if k < 4 {
                    _mm256_permute2f128_ps::<0x20>(a, b)
                } else {
                    _mm256_permute2f128_ps::<0x31>(a, b)
                }
            });
            for (i, r) in r.into_iter().enumerate() {
                let o = &mut dst[(l0 + i) * dof + s0..(l0 + i) * dof + s0 + 8];
                // SAFETY: `o` holds exactly 8 f32.
                unsafe { _mm256_storeu_ps(o.as_mut_ptr(), r) };
            }
        }
    }
    for l in full_l..n {
        for s in 0..dof {
            dst[l * dof + s] = src[s][l];
        }
    }
}

/// `dst = src` (same length): `stream(d, s)` for every `W`-byte piece of `dst` that
/// starts on a `W`-byte boundary, plain copies for the bytes before and after them.
#[inline(always)]
fn copy_aligned<const W: usize>(dst: &mut [u8], src: &[u8], stream: impl Fn(*mut u8, *const u8)) {
    assert_eq!(dst.len(), src.len());
    let head = dst.as_ptr().align_offset(W).min(dst.len());
    let body = (dst.len() - head) / W * W;
    dst[..head].copy_from_slice(&src[..head]);
    for o in (head..head + body).step_by(W) {
        // (o + W <= dst.len() == src.len(), and dst + o is W-byte aligned.)
        stream(dst[o..].as_mut_ptr(), src[o..].as_ptr());
    }
    dst[head + body..].copy_from_slice(&src[head + body..]);
}

/// `dst = src` (same length), non-temporal 32-byte stores where `dst` is aligned.
#[inline(always)]
fn stream_copy(dst: &mut [u8], src: &[u8]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: 32 readable and writable bytes, the destination 32-byte aligned
        // (copy_aligned); only reached from the AVX2 path (AVX implies SSE2's streaming
        // stores on x86_64).
        copy_aligned::<32>(dst, src, |d, s| unsafe { _mm256_stream_si256(d as *mut __m256i, _mm256_loadu_si256(s as *const __m256i)) });
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

/// [`stream_copy`] with whole-line (64-byte) non-temporal stores.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn stream_copy_lines(dst: &mut [u8], src: &[u8]) {
    use std::arch::x86_64::*;
    // SAFETY: 64 readable and writable bytes, the destination 64-byte aligned (copy_aligned).
    copy_aligned::<64>(dst, src, |d, s| unsafe { _mm512_stream_si512(d as *mut __m512i, _mm512_loadu_si512(s as *const __m512i)) });
}

/// The block's mask rows as 0/1 bytes (`m` rows of `dof`) from its bit words, 64
/// slots per instruction. Rows are written in whole 64-byte pieces: a row's spill
/// into the next is overwritten by that row, the last one's lands in the 64 bytes
/// of slack `out` must have.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
fn mask_bytes_avx512<const L: usize>(words: &[[u64; L]], m: usize, dof: usize, out: &mut [u8]) {
    use std::arch::x86_64::*;
    assert!(m <= L && words.len() == dof.div_ceil(64) && out.len() >= m * dof + 64);
    for l in 0..m {
        for (w, word) in words.iter().enumerate() {
            let o = l * dof + 64 * w;
            // SAFETY: 64 w < dof, so o + 64 <= (l + 1) dof + 64 <= m dof + 64 <= out.len().
            unsafe { _mm512_storeu_si512(out.as_mut_ptr().add(o) as *mut __m512i, _mm512_maskz_mov_epi8(word[l], _mm512_set1_epi8(1))) };
        }
    }
}

/// The instruction sets [`Sampler::fill_rows`] picks between (the same bits on each).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simd {
    /// AVX-512 F, VL, DQ and BW, with AVX2 and FMA.
    Avx512,
    /// AVX2 and FMA.
    Avx2,
    /// Whatever the build targets (fused multiply-adds through libm where it lacks FMA).
    Portable,
}

impl Simd {
    /// The best this CPU has.
    pub fn detect() -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("fma") {
                return if has!("avx512f") && has!("avx512vl") && has!("avx512dq") && has!("avx512bw") { Simd::Avx512 } else { Simd::Avx2 };
            }
        }
        Simd::Portable
    }
}

/// Per-thread scratch for [`Sampler::fill_rows`].
#[derive(Default)]
pub struct RowScratch(Box<Block<LANES>>, Vec<f32>, Vec<u8>);

/// Draws examples for one body.
pub struct Sampler<'a> {
    pub model: &'a KinematicModel,
    pub template: &'a Template,
    plan: FkPlan<f64>,
    plan32: FkPlan<f32>,
    /// Whether the f32 lane FK evaluates this body (rigid, no ball joints).
    lanes_fk: bool,
    /// Links that hold a template point or are an ancestor of one.
    needed_links: Vec<bool>,
    /// Each template point: its link, local position and local normal (f32).
    points32: Vec<(usize, [f32; 3], [f32; 3])>,
    /// Slots that move each template point, as bit words (`words` per point).
    point_mask: Vec<u64>,
    words: usize,
    slots: SlotConstants,
}

impl<'a> Sampler<'a> {
    pub fn new(model: &'a KinematicModel, template: &'a Template) -> Self {
        let dof = model.dof();
        let words = dof.div_ceil(64);
        let mut point_mask = vec![0u64; template.len() * words];
        for (p, links) in template.moved_by.iter().enumerate() {
            for s in 0..dof {
                if links.iter().any(|&l| model.slot_affects[s][l]) {
                    point_mask[p * words + s / 64] |= 1 << (s % 64);
                }
            }
        }
        let plan = model.fk_plan::<f64>();
        let plan32 = model.fk_plan::<f32>();
        let lanes_fk = model.skin.is_none() && plan32.supports_lanes();
        // The lane FK's points: a point on a link hanging from a fixed joint (a
        // fingertip, say) is expressed in the frame of the nearest link that moves, so
        // that the fixed link needs no FK of its own.
        let f3 = |v: &nalgebra::Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        let points32: Vec<(usize, [f32; 3], [f32; 3])> = template
            .points
            .iter()
            .map(|p| {
                let (mut link, mut x, mut n) = (p.link, p.local_position, p.local_normal);
                while let Some(j) = model.links[link].parent_joint.map(|j| &model.joints[j]) {
                    if !lanes_fk || !matches!(j.kind, crate::embodiment::model::JointKind::Fixed) {
                        break;
                    }
                    (link, x, n) = (j.parent_link, (j.origin * nalgebra::Point3::from(x)).coords, j.origin.rotation * n);
                }
                (link, f3(&x), f3(&n))
            })
            .collect();
        let parents = plan.parents();
        let mut needed_links = vec![false; plan.n_links()];
        for &(link, ..) in &points32 {
            let mut l = Some(link);
            while let Some(x) = l {
                needed_links[x] = true;
                l = parents[x];
            }
        }
        Sampler { model, template, plan, plan32, lanes_fk, needed_links, points32, point_mask, words, slots: SlotConstants::new(&model.layout.slots) }
    }

    pub fn dof(&self) -> usize {
        self.model.dof()
    }

    /// A random stream for work beside the dataset (xoshiro256++ from the
    /// same per-example starting word as example `index` of `seed`).
    pub fn rng(seed: u64, index: u64) -> Xoshiro256PlusPlus {
        Xoshiro256PlusPlus::seed_from_u64(kernel::stream_word(seed, index))
    }

    /// Example `index` of the dataset with `seed` (the same values the shard
    /// writer stores, widened to f64).
    pub fn example(&self, seed: u64, index: u64, scratch: &mut Scratch) -> Example {
        let b = &mut *scratch.0;
        self.block_of_one(seed, index, b);
        let dof = self.dof();
        let mask: Vec<bool> = (0..dof).map(|s| b.mask[s / 64][0] >> (s % 64) & 1 == 1).collect();
        let q_contact: Vec<f64> = b.q_contact.iter().map(|q| q[0] as f64).collect();
        let q_init: Vec<f64> = b.q_init.iter().map(|q| q[0] as f64).collect();
        let q_goal: Vec<f64> = b.q_goal.iter().map(|q| q[0] as f64).collect();
        let mut contacts = [[0.0; CONTACT_FEATURES]; K_MAX];
        for (j, c) in contacts.iter_mut().enumerate() {
            for (f, v) in c.iter_mut().enumerate() {
                *v = b.contacts[0][j * CONTACT_FEATURES + f] as f64;
            }
        }
        Example { k: b.k[0], indices: b.indices[0], contacts, q_contact, q_init, q_goal, mask }
    }

    /// The joint noise example `index` of `seed` drew before clamping (zero
    /// on base slots), for tests of the sampler's distributions.
    pub fn joint_noise(&self, seed: u64, index: u64, scratch: &mut Scratch) -> Vec<f64> {
        let b = &mut *scratch.0;
        self.block_of_one(seed, index, b);
        b.noise.iter().map(|n| n[0] as f64).collect()
    }

    /// Example `index` alone (FMA instructions where the CPU has them; the
    /// kernel's fused multiply-adds are exact, so the bits are the same either way).
    fn block_of_one(&self, seed: u64, index: u64, b: &mut Block<1>) {
        #[cfg(target_arch = "x86_64")]
        if Simd::detect() != Simd::Portable {
            // SAFETY: both SIMD paths imply FMA (Simd::detect).
            return unsafe { self.block_of_one_fma(seed, index, b) };
        }
        self.block::<1>(seed, index, b, false)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "fma")]
    fn block_of_one_fma(&self, seed: u64, index: u64, b: &mut Block<1>) {
        self.block::<1>(seed, index, b, false)
    }

    /// Examples `first..first + n` written into storage rows, in blocks of
    /// [`LANES`] with the best of [`Simd`] the CPU has (the same bits on each).
    pub fn fill_rows(&self, seed: u64, first: u64, rows: Rows<'_>, scratch: &mut RowScratch) {
        match Simd::detect() {
            // SAFETY: the CPU has the features of each path (detected just above).
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => unsafe { self.fill_rows_avx512(seed, first, rows, scratch) },
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2 => unsafe { self.fill_rows_avx2(seed, first, rows, scratch) },
            Simd::Portable => self.fill_rows_any(seed, first, rows, scratch, false, false),
            #[cfg(not(target_arch = "x86_64"))]
            Simd::Avx2 | Simd::Avx512 => unreachable!("Simd::detect finds x86 features only on x86_64"),
        }
    }

    /// The kernel compiled for AVX-512 (512-bit lanes, 64-bit rotates and
    /// multiplies for the random streams), with what only AVX-512 has: the
    /// uniforms' and normals' draws with eight lanes' streams held in registers,
    /// mask bytes from a bit mask in one instruction, and rows streamed in whole
    /// 64-byte lines. Each of these was 4-9% faster in memory in alternating runs here.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512dq,avx512bw")]
    fn fill_rows_avx512(&self, seed: u64, first: u64, rows: Rows<'_>, scratch: &mut RowScratch) {
        self.fill_rows_any(seed, first, rows, scratch, true, true);
        // Order the non-temporal stores before whatever the thread does next.
        std::arch::x86_64::_mm_sfence();
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn fill_rows_avx2(&self, seed: u64, first: u64, rows: Rows<'_>, scratch: &mut RowScratch) {
        self.fill_rows_any(seed, first, rows, scratch, true, false);
        // Order the non-temporal stores before whatever the thread does next.
        std::arch::x86_64::_mm_sfence();
    }

    #[inline(always)]
    /// `avx2`: the CPU has at least AVX2 and FMA; `lines`: also AVX-512F, so rows are
    /// streamed in whole 64-byte lines (about 7% faster than 32-byte stores here); the
    /// caller checked both.
    fn fill_rows_any(&self, seed: u64, first: u64, rows: Rows<'_>, scratch: &mut RowScratch, avx2: bool, lines: bool) {
        #[cfg(target_arch = "x86_64")]
        let stream_copy = |d: &mut [u8], s: &[u8]| {
            if lines {
                // SAFETY: `lines` is set only by the AVX-512 path.
                unsafe { stream_copy_lines(d, s) }
            } else {
                stream_copy(d, s)
            }
        };
        let b = &mut *scratch.0;
        let dof = self.dof();
        let cf = K_MAX * CONTACT_FEATURES;
        let n = rows.k.len();
        for start in (0..n).step_by(LANES) {
            self.block::<LANES>(seed, first + start as u64, b, lines);
            let m = LANES.min(n - start);
            let (rq, rm) = (start * dof..(start + m) * dof, start..start + m);
            if avx2 {
                // Rows are assembled in cache (the block's staging rows) and streamed to
                // the shard with non-temporal stores.
                let st = &mut scratch.1;
                // (8 floats of slack for the transposition's last tile.)
                st.resize(m * dof + 8, 0.0);
                for (src, dst) in
                    [(&b.q_contact, &mut rows.q_contact[rq.clone()]), (&b.q_init, &mut rows.q_init[rq.clone()]), (&b.q_goal, &mut rows.q_goal[rq.clone()])]
                {
                    transpose_into(src, st, m, true);
                    stream_copy(bytemuck::cast_slice_mut(dst), bytemuck::cast_slice(&st[..m * dof]));
                }
                stream_copy(
                    bytemuck::cast_slice_mut(&mut rows.contacts[rm.start * cf..rm.end * cf]),
                    bytemuck::cast_slice(&b.contacts.as_flattened()[..m * cf]),
                );
                stream_copy(
                    bytemuck::cast_slice_mut(&mut rows.indices[rm.start * K_MAX..rm.end * K_MAX]),
                    bytemuck::cast_slice(&b.indices.as_flattened()[..m * K_MAX]),
                );
            } else {
                transpose_into(&b.q_contact, &mut rows.q_contact[rq.clone()], m, false);
                transpose_into(&b.q_init, &mut rows.q_init[rq.clone()], m, false);
                transpose_into(&b.q_goal, &mut rows.q_goal[rq], m, false);
                rows.contacts[rm.start * cf..rm.end * cf].copy_from_slice(&b.contacts.as_flattened()[..m * cf]);
                rows.indices[rm.start * K_MAX..rm.end * K_MAX].copy_from_slice(&b.indices.as_flattened()[..m * K_MAX]);
            }
            // k and the mask's bits as 0/1 bytes: staged and streamed like the rest on the
            // SIMD paths.
            let (kb, mb) = if avx2 {
                // (64 bytes of slack: the AVX-512 path writes rows in whole 64-byte pieces.)
                scratch.2.resize(m * (dof + 1) + 64, 0);
                let (kb, mb) = scratch.2.split_at_mut(m);
                (kb, mb)
            } else {
                (&mut rows.k[rm.clone()], &mut rows.mask[rm.start * dof..rm.end * dof])
            };
            for l in 0..m {
                kb[l] = b.k[l] as u8;
            }
            if lines {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `lines` is set only by the AVX-512 path (AVX-512F and BW).
                unsafe {
                    mask_bytes_avx512(&b.mask, m, dof, mb)
                };
            } else {
                for l in 0..m {
                    for s in 0..dof {
                        mb[l * dof + s] = (b.mask[s / 64][l] >> (s % 64) & 1) as u8;
                    }
                }
            }
            if avx2 {
                let (kb, mb) = scratch.2.split_at(m);
                stream_copy(&mut rows.k[rm.clone()], kb);
                stream_copy(&mut rows.mask[rm.start * dof..rm.end * dof], &mb[..m * dof]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embodiment::Embodiment;

    /// K and the template indices against a plain one-by-one draw from the example's
    /// stream (Lemire's method, rejection for repeats), on a template of 8 points, where
    /// most lanes repeat a candidate and are drawn again on their own.
    #[test]
    fn k_and_indices_are_the_one_by_one_draws() {
        use rand::RngCore;
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../embodiments/allegro.yaml");
        let body = Embodiment::load(&root).unwrap();
        let template = Template::build(&body, 8, 0).unwrap();
        let s = Sampler::new(&body.model, &template);
        let floating = body.model.layout.base == crate::embodiment::BaseKind::Floating;
        let draws_before = 2 * ((if floating { 6 } else { 0 }) + s.dof() - body.model.layout.joint_offset()).div_ceil(2);
        let below = |r: &mut Xoshiro256PlusPlus, n: u32| loop {
            let m = (r.next_u64() >> 32) * n as u64;
            if (m as u32) >= n.wrapping_neg() % n {
                break (m >> 32) as i32;
            }
        };
        let (n, seed, first) = (700, 11, 5);
        let shard = store::Shard::generate(&s, seed, first, n);
        let mut repeats = 0;
        for i in 0..n {
            let mut r = Sampler::rng(seed, first + i as u64);
            for _ in 0..draws_before {
                r.next_u64();
            }
            let k = K_MIN + below(&mut r, (K_MAX - K_MIN + 1) as u32) as usize;
            let mut ix = [-1; K_MAX];
            for j in 0..k {
                ix[j] = loop {
                    let x = below(&mut r, 8);
                    if ix[..j].contains(&x) {
                        repeats += 1;
                    } else {
                        break x;
                    }
                };
            }
            assert_eq!(shard.k[i] as usize, k, "example {i}");
            assert_eq!(&shard.indices[i * K_MAX..(i + 1) * K_MAX], &ix[..], "example {i}");
        }
        assert!(repeats > n / 2, "the template is small enough that candidates repeat ({repeats})");
    }

    /// Every path of the shard writer this CPU can run (portable: no AVX2 or FMA instructions,
    /// scalar transposition, plain stores, libm's fused multiply-adds; AVX2; AVX-512) gives the
    /// same bytes.
    #[test]
    fn every_simd_path_writes_the_same_bytes() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../embodiments/allegro.yaml");
        let body = Embodiment::load(&root).unwrap();
        let template = Template::build(&body, 256, 0).unwrap();
        let s = Sampler::new(&body.model, &template);
        let (n, dof) = (200, s.dof());
        let fill = |path: Simd| {
            let (mut c, mut k, mut ix) = (vec![0f32; n * K_MAX * CONTACT_FEATURES], vec![0u8; n], vec![0i32; n * K_MAX]);
            let (mut qc, mut qi, mut qg, mut m) = (vec![0f32; n * dof], vec![0f32; n * dof], vec![0f32; n * dof], vec![0u8; n * dof]);
            let rows = Rows { contacts: &mut c, k: &mut k, indices: &mut ix, q_contact: &mut qc, q_init: &mut qi, q_goal: &mut qg, mask: &mut m };
            let mut sc = RowScratch::default();
            match path {
                Simd::Portable => s.fill_rows_any(3, 77, rows, &mut sc, false, false),
                // SAFETY: only paths up to what Simd::detect() found are run.
                #[cfg(target_arch = "x86_64")]
                Simd::Avx2 => unsafe { s.fill_rows_avx2(3, 77, rows, &mut sc) },
                #[cfg(target_arch = "x86_64")]
                Simd::Avx512 => unsafe { s.fill_rows_avx512(3, 77, rows, &mut sc) },
                #[cfg(not(target_arch = "x86_64"))]
                Simd::Avx2 | Simd::Avx512 => unreachable!("not detected off x86_64"),
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            (bits(&c), k, ix, bits(&qc), bits(&qi), bits(&qg), m)
        };
        let best = Simd::detect();
        let paths: Vec<Simd> = [Simd::Portable, Simd::Avx2, Simd::Avx512]
            .into_iter()
            .filter(|&p| p == Simd::Portable || best == Simd::Avx512 || (best == Simd::Avx2 && p == Simd::Avx2))
            .collect();
        println!("paths compared on this CPU: {paths:?}");
        let want = fill(Simd::Portable);
        assert!(want.1.iter().all(|&k| (K_MIN as u8..=K_MAX as u8).contains(&k)));
        for &p in &paths[1..] {
            assert!(fill(p) == want, "the {p:?} rows differ from the portable ones");
        }
    }
}
