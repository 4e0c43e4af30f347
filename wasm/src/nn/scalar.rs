//! Scalar reference kernels. Written with independent accumulators so native builds vectorise them without
//! reassociating floating-point sums (which the compiler may not do on its own).

/// `out[o] = b[o] + Σ_i w[o·n + i] x[i]`.
pub fn dense(out: &mut [f32], weight: &[f32], bias: &[f32], x: &[f32]) {
    let n = x.len();
    for ((o, row), b) in out.iter_mut().zip(weight.chunks_exact(n)).zip(bias) {
        *o = b + dot(row, x);
    }
}

/// `out[o] += b[o] + Σ_i w[o·n + i] x[i]`.
pub fn dense_add(out: &mut [f32], weight: &[f32], bias: &[f32], x: &[f32]) {
    let n = x.len();
    for ((o, row), b) in out.iter_mut().zip(weight.chunks_exact(n)).zip(bias) {
        *o += b + dot(row, x);
    }
}

/// `Σ a[i] b[i]` with eight independent partial sums; the vector paths keep this order of operations, so they
/// give the same bits.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks_a = a.chunks_exact(8);
    let chunks_b = b.chunks_exact(8);
    let (tail_a, tail_b) = (chunks_a.remainder(), chunks_b.remainder());
    for (ca, cb) in chunks_a.zip(chunks_b) {
        for k in 0..8 {
            acc[k] += ca[k] * cb[k];
        }
    }
    let mut sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in tail_a.iter().zip(tail_b) {
        sum += x * y;
    }
    sum
}

/// `out[i] += a · x[i]`.
#[inline]
pub fn add_scaled(out: &mut [f32], a: f32, x: &[f32]) {
    for (o, &v) in out.iter_mut().zip(x) {
        *o += a * v;
    }
}

/// `out[o] (+)= b[o] + Σ_i W[o][i] x[i]` on the packed layout of [`super::Dense`]: the portable fallback.
pub fn dense_packed(out: &mut [f32], packed: &[f32], bias: &[f32], x: &[f32], add: bool) {
    dense_packed_with(out, packed, |w| w, bias, x, add);
}

/// [`dense_packed`] on bfloat16 weights (the upper 16 bits of each `f32`).
pub fn dense_packed_bf16(out: &mut [f32], packed: &[u16], bias: &[f32], x: &[f32], add: bool) {
    dense_packed_with(out, packed, |w| f32::from_bits((w as u32) << 16), bias, x, add);
}

#[inline(always)]
fn dense_packed_with<W: Copy>(
    out: &mut [f32],
    packed: &[W],
    widen: impl Fn(W) -> f32,
    bias: &[f32],
    x: &[f32],
    add: bool,
) {
    use super::{CHUNK, PANEL_ROWS};
    let chunks = x.len().div_ceil(CHUNK);
    for (p, (panel, panel_bias)) in
        packed.chunks_exact(chunks * PANEL_ROWS * CHUNK).zip(bias.chunks_exact(PANEL_ROWS)).enumerate()
    {
        let mut acc = [[0.0f32; CHUNK]; PANEL_ROWS];
        for (weights, xs) in panel.chunks_exact(PANEL_ROWS * CHUNK).zip(x.chunks(CHUNK)) {
            for (a, w) in acc.iter_mut().zip(weights.chunks_exact(CHUNK)) {
                for ((lane, &wv), &xv) in a.iter_mut().zip(w).zip(xs) {
                    *lane += widen(wv) * xv;
                }
            }
        }
        for ((o, a), b) in out.iter_mut().skip(p * PANEL_ROWS).take(PANEL_ROWS).zip(&acc).zip(panel_bias) {
            let y = b + ((a[0] + a[2]) + (a[1] + a[3]));
            *o = if add { *o + y } else { y };
        }
    }
}

/// Σ x with eight independent partial sums (vectorisable without reassociation).
#[inline]
fn sum8(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = x.chunks_exact(8);
    let tail: f32 = chunks.remainder().iter().map(|&v| f(v)).sum();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f(v);
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

pub fn layer_norm(out: &mut [f32], x: &[f32], gamma: &[f32], beta: &[f32], eps: f32) {
    let n = x.len() as f32;
    let mean = sum8(x, |v| v) / n;
    let var = sum8(x, |v| (v - mean) * (v - mean)) / n;
    let inv = 1.0 / (var + eps).sqrt();
    for (((o, &v), g), b) in out.iter_mut().zip(x).zip(gamma).zip(beta) {
        *o = (v - mean) * inv * g + b;
    }
}

/// `e^x` for `x ≤ 0` in `f32` (Cephes' expf: round to a power of two, degree-5 polynomial), branch-free so
/// loops over it vectorise; within 2 ulp.
#[inline(always)]
fn exp_nonpositive(x: f32) -> f32 {
    // 1.5 · 2²³: adding it rounds to the nearest integer without a rounding instruction, and leaves that
    // integer in the low mantissa bits (read back without a float-to-int conversion).
    const ROUND: f32 = 12_582_912.0;
    let x = max_f32(x, -87.0);
    let shifted = x * std::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r + 0.166_666_65) * r
        + 0.5;
    let n_int = shifted.to_bits().wrapping_sub(ROUND.to_bits()) as i32;
    let scale = f32::from_bits((n_int.wrapping_add(127) << 23) as u32);
    (p * r * r + r + 1.0) * scale
}

/// `min`/`max` as plain selects: `f32::min` is IEEE minNum, which wasm has no instruction for (it becomes a
/// call per element and stops the loop from vectorising). Inputs here are never NaN where it matters.
#[inline(always)]
fn min_f32(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn max_f32(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// erf in `f32` with |error| < 2e-7: a rational fit of `erf` itself below 0.75 (where `1 − erfc` would
/// cancel) and Numerical Recipes' erfc Chebyshev fit above. Branch-free, so GELU loops vectorise.
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    let z = x.abs();
    // Small |x|: odd/even rational polynomial (the fit Eigen uses), evaluated on min(z, 0.75).
    let s = min_f32(z, 0.75);
    let s2 = s * s;
    let mut p = -2.726_142_3e-10f32;
    for c in [2.770_681_4e-8, -2.101_024e-6, -5.692_506_4e-5, -7.349_906_3e-4, -2.954_600_1e-3, -1.609_603_3e-2] {
        p = p * s2 + c;
    }
    let mut q = -1.456_607_2e-5f32;
    for c in [-2.133_740_6e-4, -1.682_827e-3, -7.373_329e-3, -1.426_474e-2] {
        q = q * s2 + c;
    }
    let small = s * p / q;
    // Large |x|: 1 − erfc, erfc = t · exp(−z² + P(t)), z capped where erf is 1 in f32.
    let zc = min_f32(z, 10.0);
    let t = 1.0 / (1.0 + 0.5 * zc);
    let mut c = 0.170_872_77f32;
    for k in
        [-0.822_152_23, 1.488_515_9, -1.135_204, 0.278_868_07, -0.186_288_06, 0.096_784_18, 0.374_091_96, 1.000_023_7]
    {
        c = c * t + k;
    }
    let large = 1.0 - t * exp_nonpositive(-zc * zc - 1.265_512_2 + t * c);
    (if z < 0.75 { small } else { large }).copysign(x)
}

/// Exact GELU, `x · Φ(x) = x/2 · (1 + erf(x/√2))`, as PyTorch's default and ONNX `Gelu` (approximate = none).
pub fn gelu_in_place(x: &mut [f32]) {
    gelu_scalar_tail(x);
}

/// The scalar GELU loop (also the tail of the vector paths).
#[inline]
pub fn gelu_scalar_tail(x: &mut [f32]) {
    for v in x.iter_mut() {
        *v = 0.5 * *v * (1.0 + erf(*v * std::f32::consts::FRAC_1_SQRT_2));
    }
}

pub fn softmax_in_place(x: &mut [f32]) {
    let max = x.iter().copied().fold(f32::NEG_INFINITY, max_f32);
    let mut sum = 0.0;
    for v in x.iter_mut() {
        // x − max ≤ 0; below −87 (masked keys are −inf) e^x underflows f32: exactly 0, as `exp` gives.
        let d = *v - max;
        *v = if d < -87.0 { 0.0 } else { exp_nonpositive(d) };
        sum += *v;
    }
    let inv = 1.0 / sum;
    for v in x.iter_mut() {
        *v *= inv;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// erf in `f64` to ~1e-14: the Maclaurin series below 3, Numerical Recipes' erfc fit (fractional error
    /// 1.2e-7 of erfc ≤ 2.2e-5) above.
    fn erf_reference(x: f64) -> f64 {
        let z = x.abs();
        let r = if z < 3.0 {
            let (mut term, mut sum, mut n) = (z, z, 0.0);
            while term.abs() > 1e-17 * sum.abs() {
                n += 1.0;
                term *= -z * z / n;
                sum += term / (2.0 * n + 1.0);
            }
            sum * 2.0 / std::f64::consts::PI.sqrt()
        } else {
            let t = 1.0 / (1.0 + 0.5 * z);
            let poly = -z * z - 1.265_512_23
                + t * (1.000_023_68
                    + t * (0.374_091_96
                        + t * (0.096_784_18
                            + t * (-0.186_288_06
                                + t * (0.278_868_07
                                    + t * (-1.135_203_98
                                        + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
            1.0 - t * poly.exp()
        };
        r.copysign(x)
    }

    #[test]
    fn erf_is_within_2e_7_everywhere() {
        let mut worst = (0.0f64, 0.0f32);
        for i in -80_000..=80_000 {
            let x = i as f32 * 1e-4;
            let e = (f64::from(erf(x)) - erf_reference(f64::from(x))).abs();
            if e > worst.0 {
                worst = (e, x);
            }
        }
        assert!(worst.0 < 2e-7, "erf error {} at {}", worst.0, worst.1);
        for (x, e) in
            [(0.5f64, 0.520_499_877_813_046_5), (1.0, 0.842_700_792_949_714_9), (-2.0, -0.995_322_265_018_952_7)]
        {
            assert!((erf_reference(x) - e).abs() < 1e-13);
        }
        assert_eq!(erf(f32::INFINITY), 1.0);
        assert_eq!(erf(f32::NEG_INFINITY), -1.0);
    }

    #[test]
    fn dense_matches_the_definition_for_odd_sizes() {
        let (n, m) = (13, 5);
        let w: Vec<f32> = (0..n * m).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.1).collect();
        let b: Vec<f32> = (0..m).map(|i| i as f32).collect();
        let x: Vec<f32> = (0..n).map(|i| (i as f32).sin()).collect();
        let mut y = vec![0.0; m];
        dense(&mut y, &w, &b, &x);
        for o in 0..m {
            let expected: f32 = b[o] + (0..n).map(|i| w[o * n + i] * x[i]).sum::<f32>();
            assert!((y[o] - expected).abs() < 1e-5);
        }
    }

    #[test]
    fn layer_norm_and_softmax_normalise() {
        let x = [1.0, 2.0, 3.0, 4.0];
        let mut y = [0.0; 4];
        layer_norm(&mut y, &x, &[1.0; 4], &[0.0; 4], 1e-5);
        assert!(y.iter().sum::<f32>().abs() < 1e-6);
        let mut s = [1.0, 2.0, -1e9, 3.0];
        softmax_in_place(&mut s);
        assert!((s.iter().sum::<f32>() - 1.0).abs() < 1e-6 && s[2] == 0.0);
    }
}
