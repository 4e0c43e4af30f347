//! wasm `simd128` kernels: four output rows at a time share each load of x (register tiling), four lanes each.

use core::arch::wasm32::*;

use super::scalar;

#[inline]
fn hsum(v: v128) -> f32 {
    f32x4_extract_lane::<0>(v) + f32x4_extract_lane::<1>(v) + f32x4_extract_lane::<2>(v) + f32x4_extract_lane::<3>(v)
}

/// Loads 4 floats; the caller guarantees `i + 4 <= s.len()`.
#[inline(always)]
unsafe fn load(s: &[f32], i: usize) -> v128 {
    // SAFETY: bounds are the caller's contract (checked by debug_assert); wasm allows unaligned v128 loads.
    debug_assert!(i + 4 <= s.len());
    v128_load(s.as_ptr().add(i) as *const v128)
}

#[inline]
fn rows(out: &mut [f32], weight: &[f32], bias: &[f32], x: &[f32], add: bool) {
    let n = x.len();
    let n4 = n - n % 4;
    let m = out.len();
    let mut o = 0;
    while o + 4 <= m {
        let (w0, w1, w2, w3) = (o * n, (o + 1) * n, (o + 2) * n, (o + 3) * n);
        let (mut a0, mut a1, mut a2, mut a3) = (f32x4_splat(0.0), f32x4_splat(0.0), f32x4_splat(0.0), f32x4_splat(0.0));
        let mut i = 0;
        while i < n4 {
            // SAFETY: i + 4 <= n4 <= n, and every row start w_k + n <= m·n = weight.len().
            unsafe {
                let xv = load(x, i);
                a0 = f32x4_add(a0, f32x4_mul(load(weight, w0 + i), xv));
                a1 = f32x4_add(a1, f32x4_mul(load(weight, w1 + i), xv));
                a2 = f32x4_add(a2, f32x4_mul(load(weight, w2 + i), xv));
                a3 = f32x4_add(a3, f32x4_mul(load(weight, w3 + i), xv));
            }
            i += 4;
        }
        let mut s = [hsum(a0), hsum(a1), hsum(a2), hsum(a3)];
        for k in n4..n {
            s[0] += weight[w0 + k] * x[k];
            s[1] += weight[w1 + k] * x[k];
            s[2] += weight[w2 + k] * x[k];
            s[3] += weight[w3 + k] * x[k];
        }
        for (k, v) in s.iter().enumerate() {
            let y = bias[o + k] + v;
            if add {
                out[o + k] += y;
            } else {
                out[o + k] = y;
            }
        }
        o += 4;
    }
    for r in o..m {
        let y = bias[r] + scalar::dot(&weight[r * n..(r + 1) * n], x);
        if add {
            out[r] += y;
        } else {
            out[r] = y;
        }
    }
}

pub fn dense(out: &mut [f32], weight: &[f32], bias: &[f32], x: &[f32]) {
    assert!(weight.len() >= out.len() * x.len() && bias.len() >= out.len());
    rows(out, weight, bias, x, false);
}

pub fn dense_add(out: &mut [f32], weight: &[f32], bias: &[f32], x: &[f32]) {
    assert!(weight.len() >= out.len() * x.len() && bias.len() >= out.len());
    rows(out, weight, bias, x, true);
}
