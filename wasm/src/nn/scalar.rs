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

pub fn layer_norm(out: &mut [f32], x: &[f32], gamma: &[f32], beta: &[f32], eps: f32) {
    let n = x.len() as f32;
    let mean = x.iter().sum::<f32>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
    let inv = 1.0 / (var + eps).sqrt();
    for (((o, &v), g), b) in out.iter_mut().zip(x).zip(gamma).zip(beta) {
        *o = (v - mean) * inv * g + b;
    }
}

/// erf with |error| < 1.2e-7 (Numerical Recipes' erfc Chebyshev fit), enough for the exact-GELU parity of 1e-4.
#[inline]
pub fn erf(x: f32) -> f32 {
    let z = x.abs() as f64;
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98 + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    let r = (1.0 - erfc) as f32;
    if x >= 0.0 {
        r
    } else {
        -r
    }
}

/// Exact GELU, `x · Φ(x) = x/2 · (1 + erf(x/√2))`, as PyTorch's default and ONNX `Gelu` (approximate = none).
pub fn gelu_in_place(x: &mut [f32]) {
    for v in x.iter_mut() {
        *v = 0.5 * *v * (1.0 + erf(*v * std::f32::consts::FRAC_1_SQRT_2));
    }
}

pub fn softmax_in_place(x: &mut [f32]) {
    let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for v in x.iter_mut() {
        *v = (*v - max).exp();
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

    #[test]
    fn erf_matches_known_values() {
        for (x, e) in
            [(0.0f32, 0.0f32), (0.5, 0.520_499_9), (1.0, 0.842_700_8), (-2.0, -0.995_322_3), (3.5, 0.999_999_26)]
        {
            assert!((erf(x) - e).abs() < 2e-7, "erf({x}) = {} vs {e}", erf(x));
        }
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
