//! wasm `simd128` kernels (supplementary B.1's decoder step). Dense layers on the packed layout of
//! [`super::Dense`]: eight output rows per panel, eight independent accumulators (enough to hide the add latency
//! without FMA), contiguous weight loads; `f32` or bfloat16 weights; a fused multiply-add where the build has
//! relaxed SIMD. Attention's dot product and scaled add, and exact GELU, four lanes at a time.

use core::arch::wasm32::*;

use super::{CHUNK, PANEL_ROWS};

pub use super::scalar::{layer_norm, softmax_in_place};

/// [`super::scalar::dot`] four lanes at a time: two vectors hold the scalar version's eight partial sums, summed
/// in its order. A multiply and an add, never fused, so every build gives the scalar bits.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let n = a.len().min(b.len());
    let full = n - n % 8;
    let (mut lo, mut hi) = (f32x4_splat(0.0), f32x4_splat(0.0));
    for i in (0..full).step_by(8) {
        // SAFETY: `i + 8 ≤ full ≤ n`, inside both slices.
        unsafe {
            let (pa, pb) = (a.as_ptr().add(i), b.as_ptr().add(i));
            lo = f32x4_add(lo, f32x4_mul(v128_load(pa as *const v128), v128_load(pb as *const v128)));
            hi = f32x4_add(hi, f32x4_mul(v128_load(pa.add(4) as *const v128), v128_load(pb.add(4) as *const v128)));
        }
    }
    let s = f32x4_add(lo, hi);
    let mut sum = (f32x4_extract_lane::<0>(s) + f32x4_extract_lane::<1>(s))
        + (f32x4_extract_lane::<2>(s) + f32x4_extract_lane::<3>(s));
    for (x, y) in a[full..n].iter().zip(&b[full..n]) {
        sum += x * y;
    }
    sum
}

/// [`super::scalar::add_scaled`] four lanes at a time (a multiply and an add: the scalar bits).
#[inline]
pub fn add_scaled(out: &mut [f32], a: f32, x: &[f32]) {
    debug_assert_eq!(out.len(), x.len());
    let n = out.len().min(x.len());
    let full = n - n % 4;
    let av = f32x4_splat(a);
    for i in (0..full).step_by(4) {
        // SAFETY: `i + 4 ≤ full ≤ n`, inside both slices.
        unsafe {
            let o = out.as_mut_ptr().add(i) as *mut v128;
            v128_store(o, f32x4_add(v128_load(o), f32x4_mul(av, v128_load(x.as_ptr().add(i) as *const v128))));
        }
    }
    for (o, &v) in out[full..n].iter_mut().zip(&x[full..n]) {
        *o += a * v;
    }
}

/// `a·b + c`. The relaxed-SIMD build (`scripts/build-wasm.sh`: the module loaded where the engine validates
/// it) makes it one fused multiply-add, about a tenth off the step; whether it rounds once or twice is the
/// CPU's choice, fixed on one machine, so a seed still replays bit for bit there. Otherwise a multiply and an
/// add.
#[inline(always)]
fn madd(a: v128, b: v128, c: v128) -> v128 {
    #[cfg(target_feature = "relaxed-simd")]
    return f32x4_relaxed_madd(a, b, c);
    #[cfg(not(target_feature = "relaxed-simd"))]
    return f32x4_add(c, f32x4_mul(a, b));
}

/// `[Σ a0, Σ a1, Σ a2, Σ a3]`: a 4 × 4 transpose-and-add.
#[inline(always)]
fn reduce4(a0: v128, a1: v128, a2: v128, a3: v128) -> v128 {
    let s01 = f32x4_add(i32x4_shuffle::<0, 4, 1, 5>(a0, a1), i32x4_shuffle::<2, 6, 3, 7>(a0, a1));
    let s23 = f32x4_add(i32x4_shuffle::<0, 4, 1, 5>(a2, a3), i32x4_shuffle::<2, 6, 3, 7>(a2, a3));
    f32x4_add(i32x4_shuffle::<0, 1, 4, 5>(s01, s23), i32x4_shuffle::<2, 3, 6, 7>(s01, s23))
}

/// Sums panel `p`'s eight row accumulators, adds the bias and writes (or adds) the eight outputs.
///
/// # Safety
/// `bias` holds at least `8p + 8` values (the padded bias of [`super::Dense`]).
#[inline(always)]
unsafe fn finish_panel(out: &mut [f32], p: usize, bias: &[f32], a: [v128; PANEL_ROWS], add: bool) {
    let m = out.len();
    // SAFETY: the caller keeps `bias[8p..8p + 8]` in bounds; `out` stores stay below `m`.
    unsafe {
        let b = bias.as_ptr().add(p * PANEL_ROWS);
        let lo = f32x4_add(reduce4(a[0], a[1], a[2], a[3]), v128_load(b as *const v128));
        let hi = f32x4_add(reduce4(a[4], a[5], a[6], a[7]), v128_load(b.add(4) as *const v128));
        let o0 = p * PANEL_ROWS;
        if o0 + PANEL_ROWS <= m {
            let dst = out.as_mut_ptr().add(o0);
            let (lo, hi) = if add {
                (f32x4_add(lo, v128_load(dst as *const v128)), f32x4_add(hi, v128_load(dst.add(4) as *const v128)))
            } else {
                (lo, hi)
            };
            v128_store(dst as *mut v128, lo);
            v128_store(dst.add(4) as *mut v128, hi);
        } else {
            let mut y = [0.0f32; PANEL_ROWS];
            v128_store(y.as_mut_ptr() as *mut v128, lo);
            v128_store(y.as_mut_ptr().add(4) as *mut v128, hi);
            for (o, &v) in out[o0..].iter_mut().zip(&y) {
                *o = if add { *o + v } else { v };
            }
        }
    }
}

/// `out[o] (+)= b[o] + Σ_i W[o][i] x[i]`; `packed` and `bias` as [`super::Dense`] lays them out.
pub fn dense_packed(out: &mut [f32], packed: &[f32], bias: &[f32], x: &[f32], add: bool) {
    // SAFETY (of the loads): `dense_with` passes pointers to 8 weights inside `packed`.
    dense_with(out, packed, bias, x, add, |p| unsafe {
        (v128_load(p as *const v128), v128_load(p.add(CHUNK) as *const v128))
    });
}

/// [`dense_packed`] on bfloat16 weights: one load holds rows 2k and 2k + 1 of a chunk (8 × 16 bits); interleaving
/// zeros below each weight (a 16-bit unpack) makes the `f32`s they stand for, exactly.
pub fn dense_packed_bf16(out: &mut [f32], packed: &[u16], bias: &[f32], x: &[f32], add: bool) {
    let zero = i16x8_splat(0);
    // SAFETY (of the load): `dense_with` passes pointers to 8 weights inside `packed`.
    dense_with(out, packed, bias, x, add, |p| {
        let v = unsafe { v128_load(p as *const v128) };
        (i16x8_shuffle::<8, 0, 9, 1, 10, 2, 11, 3>(v, zero), i16x8_shuffle::<12, 4, 13, 5, 14, 6, 15, 7>(v, zero))
    });
}

/// The kernel body for one weight type: `pair(ptr)` turns the 8 weights at `ptr` (rows 2k and 2k + 1 of a
/// chunk) into two `f32` vectors.
#[inline(always)]
fn dense_with<W>(
    out: &mut [f32],
    packed: &[W],
    bias: &[f32],
    x: &[f32],
    add: bool,
    pair: impl Fn(*const W) -> (v128, v128),
) {
    let (m, n) = (out.len(), x.len());
    let chunks = n.div_ceil(CHUNK);
    let panels = m.div_ceil(PANEL_ROWS);
    let panel_len = chunks * PANEL_ROWS * CHUNK;
    assert!(packed.len() >= panels * panel_len && bias.len() >= panels * PANEL_ROWS);
    let full = n / CHUNK;
    // The last partial chunk of x, zero-padded (its packed weights are zero-padded too).
    let mut tail = [0.0f32; CHUNK];
    tail[..n - full * CHUNK].copy_from_slice(&x[full * CHUNK..]);
    for p in 0..panels {
        // SAFETY: every weight pair starts at `p·panel_len + c·32 + 8k` with c < chunks, k < 4, and spans 8
        // weights, which the assert above keeps inside `packed`; x loads read `x[4c..4c + 4]` with c < full,
        // or `tail`.
        unsafe {
            let w = packed.as_ptr().add(p * panel_len);
            let ld = |c: usize, k: usize| pair(w.add((c * PANEL_ROWS + 2 * k) * CHUNK));
            let (mut a0, mut a1, mut a2, mut a3) =
                (f32x4_splat(0.0), f32x4_splat(0.0), f32x4_splat(0.0), f32x4_splat(0.0));
            let (mut a4, mut a5, mut a6, mut a7) = (a0, a0, a0, a0);
            let mut step = |c: usize, xv: v128| {
                let (w0, w1) = ld(c, 0);
                let (w2, w3) = ld(c, 1);
                let (w4, w5) = ld(c, 2);
                let (w6, w7) = ld(c, 3);
                a0 = madd(w0, xv, a0);
                a1 = madd(w1, xv, a1);
                a2 = madd(w2, xv, a2);
                a3 = madd(w3, xv, a3);
                a4 = madd(w4, xv, a4);
                a5 = madd(w5, xv, a5);
                a6 = madd(w6, xv, a6);
                a7 = madd(w7, xv, a7);
            };
            for c in 0..full {
                step(c, v128_load(x.as_ptr().add(c * CHUNK) as *const v128));
            }
            if full < chunks {
                step(full, v128_load(tail.as_ptr() as *const v128));
            }
            finish_panel(out, p, bias, [a0, a1, a2, a3, a4, a5, a6, a7], add);
        }
    }
}

/// [`super::scalar::gelu_in_place`] four lanes at a time: the same operations in the same order (wasm has no
/// fused multiply-add to reorder them), so every lane equals the scalar result bit for bit.
pub fn gelu_in_place(x: &mut [f32]) {
    let mut chunks = x.chunks_exact_mut(4);
    for c in &mut chunks {
        // SAFETY: `c` is 4 contiguous f32s.
        unsafe {
            let v = v128_load(c.as_ptr() as *const v128);
            v128_store(c.as_mut_ptr() as *mut v128, gelu4(v));
        }
    }
    super::scalar::gelu_scalar_tail(chunks.into_remainder());
}

#[inline(always)]
fn select_lt(a: v128, b: v128) -> v128 {
    // min by select, as the scalar `min_f32`: a where a < b, else b.
    v128_bitselect(a, b, f32x4_lt(a, b))
}

#[inline(always)]
fn exp_nonpositive4(x: v128) -> v128 {
    let round = f32x4_splat(12_582_912.0);
    let floor = f32x4_splat(-87.0);
    let x = v128_bitselect(x, floor, f32x4_gt(x, floor));
    let shifted = f32x4_add(f32x4_mul(x, f32x4_splat(core::f32::consts::LOG2_E)), round);
    let n = f32x4_sub(shifted, round);
    let r = f32x4_sub(f32x4_sub(x, f32x4_mul(n, f32x4_splat(0.693_359_4))), f32x4_mul(n, f32x4_splat(-2.121_944_4e-4)));
    let mut p = f32x4_add(f32x4_mul(f32x4_splat(1.987_569_1e-4), r), f32x4_splat(1.398_199_9e-3));
    for c in [8.333_452e-3, 4.166_579_6e-2, 0.166_666_65] {
        p = f32x4_add(f32x4_mul(p, r), f32x4_splat(c));
    }
    p = f32x4_add(f32x4_mul(p, r), f32x4_splat(0.5));
    let n_int = i32x4_sub(shifted, i32x4_splat(12_582_912.0f32.to_bits() as i32));
    let scale = i32x4_shl(i32x4_add(n_int, i32x4_splat(127)), 23);
    let one = f32x4_splat(1.0);
    f32x4_mul(f32x4_add(f32x4_add(f32x4_mul(f32x4_mul(p, r), r), r), one), scale)
}

#[inline(always)]
fn gelu4(v: v128) -> v128 {
    let x = f32x4_mul(v, f32x4_splat(core::f32::consts::FRAC_1_SQRT_2));
    let z = f32x4_abs(x);
    let s = select_lt(z, f32x4_splat(0.75));
    let s2 = f32x4_mul(s, s);
    let mut p = f32x4_splat(-2.726_142_3e-10);
    for c in [2.770_681_4e-8, -2.101_024e-6, -5.692_506_4e-5, -7.349_906_3e-4, -2.954_600_1e-3, -1.609_603_3e-2] {
        p = f32x4_add(f32x4_mul(p, s2), f32x4_splat(c));
    }
    let mut q = f32x4_splat(-1.456_607_2e-5);
    for c in [-2.133_740_6e-4, -1.682_827e-3, -7.373_329e-3, -1.426_474e-2] {
        q = f32x4_add(f32x4_mul(q, s2), f32x4_splat(c));
    }
    let small = f32x4_div(f32x4_mul(s, p), q);
    let zc = select_lt(z, f32x4_splat(10.0));
    let one = f32x4_splat(1.0);
    let t = f32x4_div(one, f32x4_add(one, f32x4_mul(f32x4_splat(0.5), zc)));
    let mut c = f32x4_splat(0.170_872_77);
    for k in
        [-0.822_152_23, 1.488_515_9, -1.135_204, 0.278_868_07, -0.186_288_06, 0.096_784_18, 0.374_091_96, 1.000_023_7]
    {
        c = f32x4_add(f32x4_mul(c, t), f32x4_splat(k));
    }
    let arg = f32x4_add(f32x4_sub(f32x4_neg(f32x4_mul(zc, zc)), f32x4_splat(1.265_512_2)), f32x4_mul(t, c));
    let large = f32x4_sub(one, f32x4_mul(t, exp_nonpositive4(arg)));
    let magnitude = v128_bitselect(small, large, f32x4_lt(z, f32x4_splat(0.75)));
    // copysign(magnitude, x)
    let sign = f32x4_splat(-0.0);
    let erf = v128_or(v128_andnot(magnitude, sign), v128_and(x, sign));
    f32x4_mul(f32x4_mul(f32x4_splat(0.5), v), f32x4_add(one, erf))
}
