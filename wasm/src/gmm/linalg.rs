//! Dense `f64` linear algebra for fitting and packing the mixture (supplementary §C): Cholesky factors, their
//! triangular inverses and the dot products they are built from.

pub(super) fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Dot product with four independent `f64` accumulators, so it vectorises despite floats not being associative.
pub(super) fn dot_f64(a: &[f64], b: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 4];
    let (chunks_a, chunks_b) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = chunks_a.remainder().iter().zip(chunks_b.remainder()).map(|(x, y)| x * y).sum();
    for (xa, xb) in chunks_a.zip(chunks_b) {
        for ((lane, x), y) in lanes.iter_mut().zip(xa).zip(xb) {
            *lane += x * y;
        }
    }
    lanes.iter().sum::<f64>() + tail
}

/// Lower Cholesky factor of the symmetric row-major `a` (`d × d`) into `l`; `false` when not positive definite.
pub(super) fn cholesky(a: &[f64], l: &mut [f64], d: usize) -> bool {
    l.fill(0.0);
    for i in 0..d {
        let (done, current) = l.split_at_mut(i * d);
        let row_i = &mut current[..d];
        for j in 0..=i {
            let row_j: &[f64] = if j < i { &done[j * d..j * d + j] } else { &row_i[..j] };
            let s = a[i * d + j] - dot_f64(&row_i[..j], row_j);
            if j == i {
                if !(s > 0.0 && s.is_finite()) {
                    return false;
                }
                row_i[i] = s.sqrt();
            } else {
                row_i[j] = s / done[j * d + j];
            }
        }
    }
    true
}

/// Inverse of the lower-triangular row-major `l` into `inverse` (also lower triangular).
pub(super) fn invert_lower(l: &[f64], inverse: &mut [f64], d: usize) {
    inverse.fill(0.0);
    for j in 0..d {
        inverse[j * d + j] = 1.0 / l[j * d + j];
        for i in j + 1..d {
            let s: f64 = (j..i).map(|m| l[i * d + m] * inverse[m * d + j]).sum();
            inverse[i * d + j] = -s / l[i * d + i];
        }
    }
}
