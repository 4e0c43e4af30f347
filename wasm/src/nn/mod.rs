//! Neural-network kernels and blocks for the decoder step (supplementary B.1, Table 1): dense layers, LayerNorm,
//! exact GELU, softmax and multi-head self-attention ([`attention`]) on single rows, each block loaded by name
//! from a weight source ([`weights`]). A scalar reference (`scalar`), a wasm `simd128` path (`simd128`) and an
//! x86_64 path (`x86`: SSE, or AVX2 + FMA when the CPU has them); [`cpu`] is the one this build runs. The model
//! wiring lives in `model.rs`. Every kernel writes into caller-owned buffers: nothing allocates.

pub mod attention;
pub mod scalar;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub mod simd128;
pub mod weights;
#[cfg(target_arch = "x86_64")]
pub mod x86;

pub use attention::{AttentionScratch, SelfAttention};
pub use weights::{Init, SeededWeights, WeightError, WeightSource, Weights};

// `cpu`: the kernels this build runs, chosen here once (candle's `CurrentCpu`): wasm `simd128` where the module
// is built with it, SSE or AVX2 + FMA on x86_64, the scalar reference elsewhere. Every backend offers the same
// functions (`dense_packed`, `dense_packed_bf16`, `dot`, `add_scaled`, `layer_norm`, `softmax_in_place`,
// `gelu_in_place`), re-exporting the scalar ones it has no faster version of.
#[cfg(not(any(all(target_arch = "wasm32", target_feature = "simd128"), target_arch = "x86_64")))]
pub use scalar as cpu;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub use simd128 as cpu;
#[cfg(target_arch = "x86_64")]
pub use x86 as cpu;

/// PyTorch's `LayerNorm` default.
pub const LAYER_NORM_EPS: f32 = 1e-5;

/// Output rows per weight panel of the packed layout.
pub const PANEL_ROWS: usize = 8;
/// Inputs per chunk of the packed layout (one 128-bit vector).
pub const CHUNK: usize = 4;

/// A dense layer `y = W x + b`, loaded from `W` row-major as `[out][in]` (PyTorch's `Linear.weight` layout)
/// and kept packed for the kernels: panels of 8 output rows, each panel a run of 4-input chunks holding the
/// 8 rows' 4 weights back to back (`[panel][chunk][row][lane]`, zero-padded). One pass over a panel streams
/// contiguous memory and shares every load of `x` across 8 rows.
///
/// A large layer whose weights are all bfloat16 values (the exporter rounds the pose MLP's so, FORMAT.md) is
/// stored as their upper 16 bits: the same numbers, exactly, in half the memory. At batch 1 each weight is read
/// once per frame, so the decoder step is bound by how fast weights stream from cache; halving them is what
/// lets the 16-layer MLP stay in a core's L2.
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    inputs: usize,
    outputs: usize,
    packed: Packed,
    /// Zero-padded to whole panels.
    bias: Vec<f32>,
}

/// The packed weights of a [`Dense`].
#[derive(Clone, Debug, PartialEq)]
enum Packed {
    F32(Vec<f32>),
    /// bfloat16 bit patterns: `f32::from_bits((w as u32) << 16)` is the weight, exactly.
    Bf16(Vec<u16>),
}

/// Layers with fewer weights stay `f32` (they live in L1 anyway).
pub const BF16_MIN_WEIGHTS: usize = 16 * 1024;

/// Index of `W[o][i]` in the packed layout of a layer with `chunks` input chunks.
#[inline]
pub fn packed_index(o: usize, i: usize, chunks: usize) -> usize {
    (((o / PANEL_ROWS) * chunks + i / CHUNK) * PANEL_ROWS + o % PANEL_ROWS) * CHUNK + i % CHUNK
}

/// True when `w` is a bfloat16 value (its low 16 bits are zero).
#[inline]
pub fn is_bf16(w: f32) -> bool {
    w.to_bits() & 0xffff == 0
}

impl Dense {
    /// `prefix.weight` (`[outputs][inputs]`) and `prefix.bias` (`[outputs]`) from `weights`.
    pub fn load(mut weights: Weights<'_>, inputs: usize, outputs: usize) -> Result<Dense, WeightError> {
        let weight = weights.get("weight", &[outputs, inputs], Init::dense_weight(inputs))?;
        let bias = weights.get("bias", &[outputs], Init::SHIFT)?;
        Ok(Dense::new(inputs, outputs, &weight, &bias))
    }

    /// Packs `weight` (`[outputs][inputs]`, row-major) and `bias` (`[outputs]`); missing entries read as zero.
    pub fn new(inputs: usize, outputs: usize, weight: &[f32], bias: &[f32]) -> Dense {
        let chunks = inputs.div_ceil(CHUNK);
        let panels = outputs.div_ceil(PANEL_ROWS);
        let mut packed = vec![0.0; panels * chunks * PANEL_ROWS * CHUNK];
        for o in 0..outputs {
            for i in 0..inputs {
                if let (Some(dst), Some(&w)) = (packed.get_mut(packed_index(o, i, chunks)), weight.get(o * inputs + i))
                {
                    *dst = w;
                }
            }
        }
        let mut padded_bias = vec![0.0; panels * PANEL_ROWS];
        for (dst, &b) in padded_bias.iter_mut().zip(bias) {
            *dst = b;
        }
        let packed = if inputs * outputs >= BF16_MIN_WEIGHTS && packed.iter().all(|&w| is_bf16(w)) {
            Packed::Bf16(packed.iter().map(|w| (w.to_bits() >> 16) as u16).collect())
        } else {
            Packed::F32(packed)
        };
        Dense { inputs, outputs, packed, bias: padded_bias }
    }

    pub fn inputs(&self) -> usize {
        self.inputs
    }

    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// Whether the weights are stored as bfloat16.
    pub fn stores_bf16(&self) -> bool {
        matches!(self.packed, Packed::Bf16(_))
    }

    /// Bytes of weight storage.
    pub fn weight_bytes(&self) -> usize {
        match &self.packed {
            Packed::F32(w) => 4 * w.len(),
            Packed::Bf16(w) => 2 * w.len(),
        }
    }

    /// `W[o][i]` back from the packed layout.
    pub fn weight(&self, o: usize, i: usize) -> f32 {
        if o >= self.outputs || i >= self.inputs {
            return 0.0;
        }
        let at = packed_index(o, i, self.inputs.div_ceil(CHUNK));
        match &self.packed {
            Packed::F32(w) => w.get(at).copied().unwrap_or(0.0),
            Packed::Bf16(w) => w.get(at).map_or(0.0, |&h| f32::from_bits((h as u32) << 16)),
        }
    }

    /// `out = W x + b` for one row.
    #[inline]
    pub fn forward(&self, out: &mut [f32], x: &[f32]) {
        self.run(out, x, false);
    }

    /// `out += W x + b` (residual connections without a temporary).
    #[inline]
    pub fn forward_add(&self, out: &mut [f32], x: &[f32]) {
        self.run(out, x, true);
    }

    #[inline]
    fn run(&self, out: &mut [f32], x: &[f32], add: bool) {
        debug_assert_eq!(x.len(), self.inputs);
        debug_assert_eq!(out.len(), self.outputs);
        let out = &mut out[..self.outputs];
        let x = &x[..self.inputs];
        match &self.packed {
            Packed::F32(w) => cpu::dense_packed(out, w, &self.bias, x, add),
            Packed::Bf16(w) => cpu::dense_packed_bf16(out, w, &self.bias, x, add),
        }
    }

    /// The packed weights (expanded to `f32`) and padded bias, for the kernels' tests.
    #[cfg(test)]
    pub(crate) fn parts(&self) -> (Vec<f32>, &[f32]) {
        let w = match &self.packed {
            Packed::F32(w) => w.clone(),
            Packed::Bf16(w) => w.iter().map(|&h| f32::from_bits((h as u32) << 16)).collect(),
        };
        (w, &self.bias)
    }

    /// The bfloat16 weights, for the kernels' tests.
    #[cfg(test)]
    pub(crate) fn bf16_parts(&self) -> Option<&[u16]> {
        match &self.packed {
            Packed::Bf16(w) => Some(w),
            Packed::F32(_) => None,
        }
    }
}

/// LayerNorm parameters (PyTorch `LayerNorm`, eps [`LAYER_NORM_EPS`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerNorm {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
    pub eps: f32,
}

impl LayerNorm {
    /// `prefix.weight` (the gain γ) and `prefix.bias` (the shift β), both `[width]`, from `weights`.
    pub fn load(mut weights: Weights<'_>, width: usize) -> Result<LayerNorm, WeightError> {
        let gamma = weights.get("weight", &[width], Init::GAIN)?;
        let beta = weights.get("bias", &[width], Init::SHIFT)?;
        Ok(LayerNorm { gamma, beta, eps: LAYER_NORM_EPS })
    }

    #[inline]
    pub fn forward(&self, out: &mut [f32], x: &[f32]) {
        cpu::layer_norm(out, x, &self.gamma, &self.beta, self.eps);
    }
}

/// Exact GELU in place ([`scalar::gelu_in_place`]; four lanes at a time in wasm `simd128`, bit-identical).
pub use cpu::gelu_in_place;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn random(rng: &mut Rng, n: usize, scale: f32) -> Vec<f32> {
        let mut v = vec![0.0; n];
        rng.fill_normal(&mut v);
        v.iter_mut().for_each(|x| *x *= scale);
        v
    }

    /// bfloat16-exact weights are stored as bfloat16 (large layers) and every bf16 path gives the `f32` result.
    #[test]
    fn bf16_weights_are_stored_halved_and_computed_exactly() {
        let mut rng = Rng::new(11);
        for (n, m) in [(256, 256), (265, 256), (131, 129), (64, 64)] {
            let w: Vec<f32> = random(&mut rng, n * m, 1.0 / (n as f32).sqrt())
                .iter()
                .map(|&v| f32::from_bits(v.to_bits() & 0xffff_0000))
                .collect();
            let b = random(&mut rng, m, 0.1);
            let x = random(&mut rng, n, 1.0);
            let dense = Dense::new(n, m, &w, &b);
            assert_eq!(dense.stores_bf16(), n * m >= BF16_MIN_WEIGHTS, "{n}×{m}");
            for o in (0..m).step_by(7) {
                for i in (0..n).step_by(5) {
                    assert_eq!(dense.weight(o, i), w[o * n + i]);
                }
            }
            let mut expected = vec![0.0; m];
            scalar::dense(&mut expected, &w, &b, &x);
            let mut y = vec![0.0; m];
            dense.forward(&mut y, &x);
            let mut paths: Vec<(&str, Vec<f32>)> = vec![("dispatched", y)];
            if let Some(h) = dense.bf16_parts() {
                let mut y = vec![0.0; m];
                scalar::dense_packed_bf16(&mut y, h, &dense.bias, &x, false);
                paths.push(("scalar bf16", y));
                #[cfg(target_arch = "x86_64")]
                {
                    let mut y = vec![0.0; m];
                    x86::dense_sse_bf16(&mut y, h, &dense.bias, &x, false);
                    paths.push(("sse bf16", y));
                    if x86::has_avx2_fma() {
                        let mut y = vec![0.0; m];
                        x86::dense_avx2_fma_bf16(&mut y, h, &dense.bias, &x, false);
                        paths.push(("avx2 bf16", y));
                    }
                }
            }
            for (name, y) in paths {
                for o in 0..m {
                    assert!((y[o] - expected[o]).abs() < 1e-5, "{name} {n}×{m} row {o}: {} vs {}", y[o], expected[o]);
                }
            }
        }
        // One weight off the bfloat16 grid keeps the layer in f32.
        let mut w = vec![0.5f32; 256 * 256];
        w[1000] = 0.1;
        assert!(!Dense::new(256, 256, &w, &[0.0; 256]).stores_bf16());
    }

    /// Every kernel path this build has, on the packed layout, against the scalar `[out][in]` reference.
    #[test]
    fn every_dense_path_matches_the_scalar_reference() {
        let mut rng = Rng::new(7);
        let mut sizes = vec![(1, 1), (3, 5), (13, 5), (4, 8), (9, 17), (64, 64), (265, 256), (256, 64), (64, 263)];
        for _ in 0..20 {
            let n = 1 + (rng.below(70)) as usize;
            let m = 1 + (rng.below(70)) as usize;
            sizes.push((n, m));
        }
        for (n, m) in sizes {
            let w = random(&mut rng, n * m, 1.0 / (n as f32).sqrt());
            let b = random(&mut rng, m, 0.1);
            let x = random(&mut rng, n, 1.0);
            let start = random(&mut rng, m, 1.0);
            let dense = Dense::new(n, m, &w, &b);
            for o in 0..m {
                for i in 0..n {
                    assert_eq!(dense.weight(o, i), w[o * n + i]);
                }
            }
            let mut expected = vec![0.0; m];
            scalar::dense(&mut expected, &w, &b, &x);
            let mut expected_add = start.clone();
            scalar::dense_add(&mut expected_add, &w, &b, &x);

            let (packed, bias) = dense.parts();
            let packed = &packed[..];
            type Kernel = fn(&mut [f32], &[f32], &[f32], &[f32], bool);
            let mut paths: Vec<(&str, Kernel)> =
                vec![("dispatched", |o, _, _, _, _| o.fill(f32::NAN)), ("scalar packed", scalar::dense_packed)];
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            paths.push(("simd128", simd128::dense_packed));
            #[cfg(target_arch = "x86_64")]
            {
                paths.push(("sse", x86::dense_sse));
                if x86::has_avx2_fma() {
                    paths.push(("avx2+fma", x86::dense_avx2_fma));
                }
            }
            for (name, kernel) in paths {
                let mut y = vec![0.0; m];
                let mut y_add = start.clone();
                if name == "dispatched" {
                    dense.forward(&mut y, &x);
                    dense.forward_add(&mut y_add, &x);
                } else {
                    kernel(&mut y, packed, bias, &x, false);
                    kernel(&mut y_add, packed, bias, &x, true);
                }
                for o in 0..m {
                    assert!((y[o] - expected[o]).abs() < 1e-5, "{name} {n}×{m} row {o}: {} vs {}", y[o], expected[o]);
                    assert!((y_add[o] - expected_add[o]).abs() < 1e-5, "{name} add {n}×{m} row {o}");
                }
            }
        }
    }
}
