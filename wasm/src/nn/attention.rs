//! Multi-head self-attention over a handful of token rows (supplementary B.1, Table 1: each Transformer layer's
//! `softmax(q Kᵀ / √d_h) V` over the z, pose and active intention tokens), on the backend's kernels: the four
//! projections are [`Dense`] layers, the scores and the weighted sum of values [`cpu::dot`] and
//! [`cpu::add_scaled`].

use super::{cpu, Dense, WeightError, Weights};

/// The projections `attn.q`, `attn.k`, `attn.v` and `attn.out` (`[width][width]` each) and the head count.
#[derive(Clone, Debug, PartialEq)]
pub struct SelfAttention {
    q: Dense,
    k: Dense,
    v: Dense,
    out: Dense,
    heads: usize,
}

/// Queries, keys, values, attended rows (each `[rows][width]`) and one row of scores: allocated once.
#[derive(Clone, Debug)]
pub struct AttentionScratch {
    q: Vec<f32>,
    k: Vec<f32>,
    v: Vec<f32>,
    attended: Vec<f32>,
    scores: Vec<f32>,
}

impl AttentionScratch {
    /// Scratch for up to `max_rows` token rows of `width` channels.
    pub fn new(width: usize, max_rows: usize) -> AttentionScratch {
        let n = max_rows * width;
        AttentionScratch {
            q: vec![0.0; n],
            k: vec![0.0; n],
            v: vec![0.0; n],
            attended: vec![0.0; n],
            scores: vec![0.0; max_rows],
        }
    }
}

impl SelfAttention {
    /// `q`, `k`, `v` and `out` under `weights`; `heads` must divide `width` (the caller checks the architecture).
    pub fn load(mut weights: Weights<'_>, width: usize, heads: usize) -> Result<SelfAttention, WeightError> {
        debug_assert!(heads > 0 && width % heads == 0);
        Ok(SelfAttention {
            q: Dense::load(weights.pp("q"), width, width)?,
            k: Dense::load(weights.pp("k"), width, width)?,
            v: Dense::load(weights.pp("v"), width, width)?,
            out: Dense::load(weights.pp("out"), width, width)?,
            heads,
        })
    }

    pub fn width(&self) -> usize {
        self.q.outputs()
    }

    /// Keys and values of the `rows` normalised rows in `normed` (`[rows][width]`), and queries of the first
    /// `query_rows` of them: the rows whose output is needed (the last layer reads only the z row).
    pub fn project(&self, scratch: &mut AttentionScratch, normed: &[f32], rows: usize, query_rows: usize) {
        let d = self.width();
        for (r, n) in normed.chunks_exact(d).take(rows).enumerate() {
            self.k.forward(&mut scratch.k[r * d..(r + 1) * d], n);
            self.v.forward(&mut scratch.v[r * d..(r + 1) * d], n);
            if r < query_rows {
                self.q.forward(&mut scratch.q[r * d..(r + 1) * d], n);
            }
        }
    }

    /// `residual += W_out · attention(row r) + b_out`, attending over the `rows` rows of the last
    /// [`SelfAttention::project`]; `r` must be one of its query rows.
    pub fn forward_add(&self, residual: &mut [f32], scratch: &mut AttentionScratch, r: usize, rows: usize) {
        let d = self.width();
        let head_dim = d / self.heads;
        let scale = 1.0 / (head_dim as f32).sqrt();
        let AttentionScratch { q, k, v, attended, scores } = scratch;
        let scores = &mut scores[..rows];
        for h in 0..self.heads {
            let c0 = h * head_dim;
            let query = &q[r * d + c0..r * d + c0 + head_dim];
            for (c, score) in scores.iter_mut().enumerate() {
                *score = cpu::dot(query, &k[c * d + c0..c * d + c0 + head_dim]) * scale;
            }
            cpu::softmax_in_place(scores);
            let out = &mut attended[r * d + c0..r * d + c0 + head_dim];
            out.fill(0.0);
            for (c, &weight) in scores.iter().enumerate() {
                cpu::add_scaled(out, weight, &v[c * d + c0..c * d + c0 + head_dim]);
            }
        }
        self.out.forward_add(residual, &attended[r * d..(r + 1) * d]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::{scalar, SeededWeights};
    use super::*;
    use crate::rng::Rng;

    /// The definition, in `f64`: per head, softmax of the scaled scores, the weighted sum of values, then the
    /// output projection added to the residual.
    fn reference(attention: &SelfAttention, normed: &[f32], rows: usize, r: usize, residual: &mut [f32]) {
        let d = attention.width();
        let head_dim = d / attention.heads;
        let project = |dense: &Dense, row: usize| -> Vec<f32> {
            let mut y = vec![0.0; d];
            dense.forward(&mut y, &normed[row * d..(row + 1) * d]);
            y
        };
        let q = project(&attention.q, r);
        let keys: Vec<Vec<f32>> = (0..rows).map(|c| project(&attention.k, c)).collect();
        let values: Vec<Vec<f32>> = (0..rows).map(|c| project(&attention.v, c)).collect();
        let mut attended = vec![0.0f32; d];
        for h in 0..attention.heads {
            let cols = h * head_dim..(h + 1) * head_dim;
            let scores: Vec<f64> = keys
                .iter()
                .map(|k| {
                    cols.clone().map(|i| f64::from(q[i]) * f64::from(k[i])).sum::<f64>() / (head_dim as f64).sqrt()
                })
                .collect();
            let max = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let sum: f64 = scores.iter().map(|s| (s - max).exp()).sum();
            for i in cols {
                let value: f64 = scores.iter().zip(&values).map(|(s, v)| (s - max).exp() / sum * f64::from(v[i])).sum();
                attended[i] = value as f32;
            }
        }
        attention.out.forward_add(residual, &attended);
    }

    #[test]
    fn attention_matches_its_definition() {
        let (width, heads, rows) = (64, 8, 9);
        let attention = SelfAttention::load(Weights::new(&mut SeededWeights::new(3)), width, heads).unwrap();
        let mut rng = Rng::new(4);
        let mut normed = vec![0.0; rows * width];
        rng.fill_normal(&mut normed);
        let mut scratch = AttentionScratch::new(width, rows);
        for active in [1, 2, 5, rows] {
            attention.project(&mut scratch, &normed, active, active);
            for r in 0..active {
                let mut start = vec![0.0; width];
                rng.fill_normal(&mut start);
                let (mut ours, mut expected) = (start.clone(), start);
                attention.forward_add(&mut ours, &mut scratch, r, active);
                reference(&attention, &normed, active, r, &mut expected);
                for (i, (a, b)) in ours.iter().zip(&expected).enumerate() {
                    assert!((a - b).abs() < 1e-5, "{active} rows, row {r}, channel {i}: {a} vs {b}");
                }
            }
        }
    }

    /// The backend's attention kernels give the scalar reference's bits (the decoder's numbers do not depend on
    /// the build).
    #[test]
    fn backend_dot_and_add_scaled_match_the_scalar_bits() {
        let mut rng = Rng::new(8);
        for n in [0, 1, 3, 4, 7, 8, 9, 15, 16, 17, 64, 67] {
            let (mut a, mut b) = (vec![0.0f32; n], vec![0.0f32; n]);
            rng.fill_normal(&mut a);
            rng.fill_normal(&mut b);
            assert_eq!(cpu::dot(&a, &b).to_bits(), scalar::dot(&a, &b).to_bits(), "dot of {n}");
            let (mut ours, mut expected) = (b.clone(), b.clone());
            cpu::add_scaled(&mut ours, 0.37, &a);
            scalar::add_scaled(&mut expected, 0.37, &a);
            assert_eq!(ours, expected, "add_scaled of {n}");
        }
    }
}
