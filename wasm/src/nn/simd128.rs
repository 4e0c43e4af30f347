//! wasm `simd128` dense kernel on the packed layout of [`super::Dense`]: eight output rows per panel, eight
//! independent accumulators (enough to hide the add latency without FMA), contiguous weight loads.

use core::arch::wasm32::*;

use super::{CHUNK, PANEL_ROWS};

/// `[Σ a0, Σ a1, Σ a2, Σ a3]`: a 4 × 4 transpose-and-add.
#[inline(always)]
fn reduce4(a0: v128, a1: v128, a2: v128, a3: v128) -> v128 {
    let s01 = f32x4_add(i32x4_shuffle::<0, 4, 1, 5>(a0, a1), i32x4_shuffle::<2, 6, 3, 7>(a0, a1));
    let s23 = f32x4_add(i32x4_shuffle::<0, 4, 1, 5>(a2, a3), i32x4_shuffle::<2, 6, 3, 7>(a2, a3));
    f32x4_add(i32x4_shuffle::<0, 1, 4, 5>(s01, s23), i32x4_shuffle::<2, 3, 6, 7>(s01, s23))
}

/// `out[o] (+)= b[o] + Σ_i W[o][i] x[i]`; `packed` and `bias` as [`super::Dense`] lays them out.
pub fn dense_packed(out: &mut [f32], packed: &[f32], bias: &[f32], x: &[f32], add: bool) {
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
        // SAFETY: every weight load reads 4 floats at `p·panel_len + c·32 + 4r` with c < chunks, r < 8, which the
        // assert above keeps inside `packed`; x loads read `x[4c..4c + 4]` with c < full = n / 4, or `tail`.
        unsafe {
            let w = packed.as_ptr().add(p * panel_len);
            let ld = |c: usize, r: usize| v128_load(w.add((c * PANEL_ROWS + r) * CHUNK) as *const v128);
            let (mut a0, mut a1, mut a2, mut a3) =
                (f32x4_splat(0.0), f32x4_splat(0.0), f32x4_splat(0.0), f32x4_splat(0.0));
            let (mut a4, mut a5, mut a6, mut a7) = (a0, a0, a0, a0);
            let mut step = |c: usize, xv: v128| {
                a0 = f32x4_add(a0, f32x4_mul(ld(c, 0), xv));
                a1 = f32x4_add(a1, f32x4_mul(ld(c, 1), xv));
                a2 = f32x4_add(a2, f32x4_mul(ld(c, 2), xv));
                a3 = f32x4_add(a3, f32x4_mul(ld(c, 3), xv));
                a4 = f32x4_add(a4, f32x4_mul(ld(c, 4), xv));
                a5 = f32x4_add(a5, f32x4_mul(ld(c, 5), xv));
                a6 = f32x4_add(a6, f32x4_mul(ld(c, 6), xv));
                a7 = f32x4_add(a7, f32x4_mul(ld(c, 7), xv));
            };
            for c in 0..full {
                step(c, v128_load(x.as_ptr().add(c * CHUNK) as *const v128));
            }
            if full < chunks {
                step(full, v128_load(tail.as_ptr() as *const v128));
            }
            let b = bias.as_ptr().add(p * PANEL_ROWS);
            let lo = f32x4_add(reduce4(a0, a1, a2, a3), v128_load(b as *const v128));
            let hi = f32x4_add(reduce4(a4, a5, a6, a7), v128_load(b.add(4) as *const v128));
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
}
