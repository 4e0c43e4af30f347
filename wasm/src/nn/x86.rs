//! x86_64 kernels (supplementary B.1's decoder step). Dense layers on the packed layout of [`super::Dense`]: SSE
//! (always present on x86_64) and AVX2 + FMA, picked once per process by CPU detection and cached. Attention's
//! dot product and scaled add in SSE.

use core::arch::x86_64::*;
use std::sync::atomic::{AtomicU8, Ordering};

use super::{CHUNK, PANEL_ROWS};

pub use super::scalar::{gelu_in_place, layer_norm, softmax_in_place};

/// [`super::scalar::dot`] in SSE: two vectors hold the scalar version's eight partial sums, summed in its order.
/// A multiply and an add, never fused, so the result is the scalar bits on every CPU.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let n = a.len().min(b.len());
    let full = n - n % 8;
    // SAFETY: SSE is part of x86_64; loads at `i..i + 8` with `i + 8 ≤ full ≤ n` stay inside both slices.
    let mut sum = unsafe {
        let (mut lo, mut hi) = (_mm_setzero_ps(), _mm_setzero_ps());
        for i in (0..full).step_by(8) {
            let (pa, pb) = (a.as_ptr().add(i), b.as_ptr().add(i));
            lo = _mm_add_ps(lo, _mm_mul_ps(_mm_loadu_ps(pa), _mm_loadu_ps(pb)));
            hi = _mm_add_ps(hi, _mm_mul_ps(_mm_loadu_ps(pa.add(4)), _mm_loadu_ps(pb.add(4))));
        }
        let mut s = [0.0f32; 4];
        _mm_storeu_ps(s.as_mut_ptr(), _mm_add_ps(lo, hi));
        (s[0] + s[1]) + (s[2] + s[3])
    };
    for (x, y) in a[full..n].iter().zip(&b[full..n]) {
        sum += x * y;
    }
    sum
}

/// [`super::scalar::add_scaled`] in SSE (a multiply and an add: the scalar bits).
#[inline]
pub fn add_scaled(out: &mut [f32], a: f32, x: &[f32]) {
    debug_assert_eq!(out.len(), x.len());
    let n = out.len().min(x.len());
    let full = n - n % 4;
    // SAFETY: SSE is part of x86_64; accesses at `i..i + 4` with `i + 4 ≤ full ≤ n` stay inside both slices.
    unsafe {
        let av = _mm_set1_ps(a);
        for i in (0..full).step_by(4) {
            let o = out.as_mut_ptr().add(i);
            _mm_storeu_ps(o, _mm_add_ps(_mm_loadu_ps(o), _mm_mul_ps(av, _mm_loadu_ps(x.as_ptr().add(i)))));
        }
    }
    for (o, &v) in out[full..n].iter_mut().zip(&x[full..n]) {
        *o += a * v;
    }
}

const UNKNOWN: u8 = 0;
const SSE: u8 = 1;
const AVX2_FMA: u8 = 2;
static LEVEL: AtomicU8 = AtomicU8::new(UNKNOWN);

pub fn has_avx2_fma() -> bool {
    let mut level = LEVEL.load(Ordering::Relaxed);
    if level == UNKNOWN {
        level = if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") { AVX2_FMA } else { SSE };
        LEVEL.store(level, Ordering::Relaxed);
    }
    level == AVX2_FMA
}

/// `out[o] (+)= b[o] + Σ_i W[o][i] x[i]` with the fastest kernel this CPU runs.
#[inline]
pub fn dense_packed(out: &mut [f32], packed: &[f32], bias: &[f32], x: &[f32], add: bool) {
    if has_avx2_fma() {
        dense_avx2_fma(out, packed, bias, x, add);
    } else {
        dense_sse(out, packed, bias, x, add);
    }
}

/// Checks the layout contract and returns (chunks, panels, full chunks, zero-padded last partial chunk of x).
#[inline(always)]
fn layout(out: &[f32], packed_len: usize, bias: &[f32], x: &[f32]) -> (usize, usize, usize, [f32; CHUNK]) {
    let (m, n) = (out.len(), x.len());
    let chunks = n.div_ceil(CHUNK);
    let panels = m.div_ceil(PANEL_ROWS);
    assert!(packed_len >= panels * chunks * PANEL_ROWS * CHUNK && bias.len() >= panels * PANEL_ROWS);
    let full = n / CHUNK;
    let mut tail = [0.0f32; CHUNK];
    tail[..n - full * CHUNK].copy_from_slice(&x[full * CHUNK..]);
    (chunks, panels, full, tail)
}

/// Writes (or adds) one panel's 8 results, `y` already holding the bias.
#[inline(always)]
fn store_panel(out: &mut [f32], o0: usize, y: &[f32; PANEL_ROWS], add: bool) {
    for (o, &v) in out.iter_mut().skip(o0).take(PANEL_ROWS).zip(y) {
        *o = if add { *o + v } else { v };
    }
}

/// `[Σ a0, Σ a1, Σ a2, Σ a3]`.
#[inline(always)]
unsafe fn reduce4(a0: __m128, a1: __m128, a2: __m128, a3: __m128) -> __m128 {
    let s01 = _mm_add_ps(_mm_unpacklo_ps(a0, a1), _mm_unpackhi_ps(a0, a1));
    let s23 = _mm_add_ps(_mm_unpacklo_ps(a2, a3), _mm_unpackhi_ps(a2, a3));
    _mm_add_ps(_mm_movelh_ps(s01, s23), _mm_movehl_ps(s23, s01))
}

/// Sums panel `p`'s eight row accumulators, adds the bias and writes (or adds) the outputs.
///
/// # Safety
/// `bias` holds at least `8p + 8` values.
#[inline(always)]
unsafe fn finish_sse(out: &mut [f32], p: usize, bias: &[f32], a: &[__m128; PANEL_ROWS], add: bool) {
    // SAFETY: SSE is part of x86_64; the caller keeps `bias[8p..8p + 8]` in bounds.
    unsafe {
        let b = bias.as_ptr().add(p * PANEL_ROWS);
        let mut y = [0.0f32; PANEL_ROWS];
        _mm_storeu_ps(y.as_mut_ptr(), _mm_add_ps(reduce4(a[0], a[1], a[2], a[3]), _mm_loadu_ps(b)));
        _mm_storeu_ps(y.as_mut_ptr().add(4), _mm_add_ps(reduce4(a[4], a[5], a[6], a[7]), _mm_loadu_ps(b.add(4))));
        store_panel(out, p * PANEL_ROWS, &y, add);
    }
}

/// The AVX2 kernels' epilogue: `a` and `b` hold rows (2k, 2k + 1) per register, two chunk streams.
///
/// # Safety
/// The CPU has AVX2; `bias` holds at least `8p + 8` values.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn finish_avx(out: &mut [f32], p: usize, bias: &[f32], a: &[__m256; 4], b: &[__m256; 4], add: bool) {
    // SAFETY: as the caller promises.
    unsafe {
        let s = [
            _mm256_add_ps(a[0], b[0]),
            _mm256_add_ps(a[1], b[1]),
            _mm256_add_ps(a[2], b[2]),
            _mm256_add_ps(a[3], b[3]),
        ];
        // Per 128-bit half: hadd twice gives [r0, r2, r4, r6 | r1, r3, r5, r7]; unpack restores the order.
        let h = _mm256_hadd_ps(_mm256_hadd_ps(s[0], s[1]), _mm256_hadd_ps(s[2], s[3]));
        let (even, odd) = (_mm256_castps256_ps128(h), _mm256_extractf128_ps::<1>(h));
        let bp = bias.as_ptr().add(p * PANEL_ROWS);
        let mut y = [0.0f32; PANEL_ROWS];
        _mm_storeu_ps(y.as_mut_ptr(), _mm_add_ps(_mm_unpacklo_ps(even, odd), _mm_loadu_ps(bp)));
        _mm_storeu_ps(y.as_mut_ptr().add(4), _mm_add_ps(_mm_unpackhi_ps(even, odd), _mm_loadu_ps(bp.add(4))));
        store_panel(out, p * PANEL_ROWS, &y, add);
    }
}

/// The SSE kernel on one weight type: `$pair(ptr)` loads rows 2k and 2k + 1 of a chunk (8 weights at `ptr`) as
/// two `f32` vectors. One body for `f32` and bfloat16 storage.
macro_rules! sse_kernel {
    ($(#[$doc:meta])* $name:ident, $w:ty, $pair:expr) => {
        $(#[$doc])*
        pub fn $name(out: &mut [f32], packed: &[$w], bias: &[f32], x: &[f32], add: bool) {
            let (chunks, panels, full, tail) = layout(out, packed.len(), bias, x);
            let panel_len = chunks * PANEL_ROWS * CHUNK;
            for p in 0..panels {
                // SAFETY: SSE2 is part of x86_64; 8-weight loads at (c·8 + 2k)·4 stay inside `packed` (checked
                // by `layout`), x loads inside `x[..4·full]` or `tail`, bias loads inside `bias[8p..8p + 8]`.
                unsafe {
                    let w = packed.as_ptr().add(p * panel_len);
                    let mut a = [_mm_setzero_ps(); PANEL_ROWS];
                    let mut step = |c: usize, xv: __m128| {
                        for k in 0..PANEL_ROWS / 2 {
                            let (lo, hi): (__m128, __m128) = $pair(w.add((c * PANEL_ROWS + 2 * k) * CHUNK));
                            a[2 * k] = _mm_add_ps(a[2 * k], _mm_mul_ps(lo, xv));
                            a[2 * k + 1] = _mm_add_ps(a[2 * k + 1], _mm_mul_ps(hi, xv));
                        }
                    };
                    for c in 0..full {
                        step(c, _mm_loadu_ps(x.as_ptr().add(c * CHUNK)));
                    }
                    if full < chunks {
                        step(full, _mm_loadu_ps(tail.as_ptr()));
                    }
                    finish_sse(out, p, bias, &a, add);
                }
            }
        }
    };
}

/// The AVX2 + FMA kernel on one weight type: `$ld(ptr)` loads rows 2k and 2k + 1 of a chunk as one 256-bit
/// register. One 256-bit register holds two rows' 4-lane partial sums, so a chunk of a panel is four loads and
/// four FMAs against x's chunk broadcast to both halves; two chunks in flight keep 8 FMAs independent.
macro_rules! avx2_kernel {
    ($name:ident, $w:ty, $ld:expr) => {
        #[target_feature(enable = "avx2,fma")]
        unsafe fn $name(out: &mut [f32], packed: &[$w], bias: &[f32], x: &[f32], add: bool) {
            let (chunks, panels, full, tail) = layout(out, packed.len(), bias, x);
            let panel_len = chunks * PANEL_ROWS * CHUNK;
            for p in 0..panels {
                // SAFETY: as in the SSE kernel; loads at (c·8 + 2k)·4 cover rows 2k and 2k + 1 of chunk c.
                unsafe {
                    let w = packed.as_ptr().add(p * panel_len);
                    let ld = |c: usize, k: usize| -> __m256 { $ld(w.add((c * PANEL_ROWS + 2 * k) * CHUNK)) };
                    let mut a = [_mm256_setzero_ps(); 4];
                    let mut b = [_mm256_setzero_ps(); 4];
                    let mut c = 0;
                    while c + 2 <= full {
                        let x0 = _mm256_broadcast_ps(&*(x.as_ptr().add(c * CHUNK) as *const __m128));
                        let x1 = _mm256_broadcast_ps(&*(x.as_ptr().add((c + 1) * CHUNK) as *const __m128));
                        for k in 0..4 {
                            a[k] = _mm256_fmadd_ps(ld(c, k), x0, a[k]);
                            b[k] = _mm256_fmadd_ps(ld(c + 1, k), x1, b[k]);
                        }
                        c += 2;
                    }
                    while c < chunks {
                        let xs = if c < full { x.as_ptr().add(c * CHUNK) } else { tail.as_ptr() };
                        let xv = _mm256_broadcast_ps(&*(xs as *const __m128));
                        for k in 0..4 {
                            a[k] = _mm256_fmadd_ps(ld(c, k), xv, a[k]);
                        }
                        c += 1;
                    }
                    finish_avx(out, p, bias, &a, &b, add);
                }
            }
        }
    };
}

sse_kernel!(dense_sse, f32, |p: *const f32| (_mm_loadu_ps(p), _mm_loadu_ps(p.add(CHUNK))));

/// AVX2 + FMA; falls back to SSE when the CPU lacks them.
pub fn dense_avx2_fma(out: &mut [f32], packed: &[f32], bias: &[f32], x: &[f32], add: bool) {
    if !has_avx2_fma() {
        return dense_sse(out, packed, bias, x, add);
    }
    // SAFETY: the CPU has AVX2 and FMA (checked just above).
    unsafe { avx2_fma(out, packed, bias, x, add) }
}

avx2_kernel!(avx2_fma, f32, |p: *const f32| _mm256_loadu_ps(p));

/// [`dense_packed`] on bfloat16 weights (the upper 16 bits of each `f32`).
#[inline]
pub fn dense_packed_bf16(out: &mut [f32], packed: &[u16], bias: &[f32], x: &[f32], add: bool) {
    if has_avx2_fma() {
        dense_avx2_fma_bf16(out, packed, bias, x, add);
    } else {
        dense_sse_bf16(out, packed, bias, x, add);
    }
}

sse_kernel!(
    /// [`dense_sse`] on bfloat16 weights: one 128-bit load holds rows 2k and 2k + 1 of a chunk; interleaving
    /// zeros below each 16-bit weight makes it the `f32` it stands for.
    dense_sse_bf16,
    u16,
    |p: *const u16| {
        let v = _mm_loadu_si128(p as *const __m128i);
        let zero = _mm_setzero_si128();
        (_mm_castsi128_ps(_mm_unpacklo_epi16(zero, v)), _mm_castsi128_ps(_mm_unpackhi_epi16(zero, v)))
    }
);

/// AVX2 + FMA on bfloat16 weights; falls back to SSE when the CPU lacks them.
pub fn dense_avx2_fma_bf16(out: &mut [f32], packed: &[u16], bias: &[f32], x: &[f32], add: bool) {
    if !has_avx2_fma() {
        return dense_sse_bf16(out, packed, bias, x, add);
    }
    // SAFETY: the CPU has AVX2 and FMA (checked just above).
    unsafe { avx2_fma_bf16(out, packed, bias, x, add) }
}

// As `avx2_fma`: a 128-bit load of rows 2k, 2k + 1 widened to 32 bits and shifted up is their `f32`s.
avx2_kernel!(avx2_fma_bf16, u16, |p: *const u16| {
    _mm256_castsi256_ps(_mm256_slli_epi32::<16>(_mm256_cvtepu16_epi32(_mm_loadu_si128(p as *const __m128i))))
});
