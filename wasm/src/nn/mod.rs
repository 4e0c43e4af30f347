//! Neural-network kernels for the decoder step (supplementary B.1): dense layers, LayerNorm, exact GELU and
//! softmax on single rows. A scalar reference (`scalar`) and a wasm `simd128` path (`simd128`); the model
//! wiring lives in `model.rs`. Every kernel writes into caller-owned buffers: nothing allocates.

pub mod scalar;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub mod simd128;

/// A dense layer `y = W x + b` with `W` stored row-major as `[out][in]` (PyTorch's `Linear.weight` layout).
#[derive(Clone, Debug, PartialEq)]
pub struct Dense {
    pub inputs: usize,
    pub outputs: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Dense {
    /// `out = W x + b` for one row.
    #[inline]
    pub fn forward(&self, out: &mut [f32], x: &[f32]) {
        debug_assert_eq!(x.len(), self.inputs);
        debug_assert_eq!(out.len(), self.outputs);
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        {
            simd128::dense(out, &self.weight, &self.bias, x);
        }
        #[cfg(not(all(target_arch = "wasm32", target_feature = "simd128")))]
        {
            scalar::dense(out, &self.weight, &self.bias, x);
        }
    }

    /// `out += W x + b` (residual connections without a temporary).
    #[inline]
    pub fn forward_add(&self, out: &mut [f32], x: &[f32]) {
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        {
            simd128::dense_add(out, &self.weight, &self.bias, x);
        }
        #[cfg(not(all(target_arch = "wasm32", target_feature = "simd128")))]
        {
            scalar::dense_add(out, &self.weight, &self.bias, x);
        }
    }
}

/// LayerNorm parameters (PyTorch `LayerNorm`, eps 1e-5).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerNorm {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
    pub eps: f32,
}

impl LayerNorm {
    #[inline]
    pub fn forward(&self, out: &mut [f32], x: &[f32]) {
        scalar::layer_norm(out, x, &self.gamma, &self.beta, self.eps);
    }
}

pub use scalar::{gelu_in_place, softmax_in_place};
