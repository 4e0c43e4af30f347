//! Gmm: a Gaussian mixture with full covariances, the pose prior of Reference-Guided Feedback
//! (supplementary §C, Algorithm 1: `k* = argmin_k √((f − μ_k)ᵀ Σ_k⁻¹ (f − μ_k))`, then `f ← f + α(μ_k* − f)`).
//!
//! The mixture is stored in `f32` with each covariance's inverse Cholesky factor cached (lower triangle in 8-row
//! panels), so [`Gmm::nearest`] costs at most about `K·d²/2` multiply-adds and allocates nothing; it is exact
//! branch and bound, usually far cheaper (see there). One file per concept: the mixture and its parameters here,
//! the per-frame queries in `search.rs`, the EM fit in `fit.rs`, the MAP adaptation to a
//! style clip in `adapt.rs`, the JSON and binary files in `format.rs`, the
//! `f64` factorisations in `linalg.rs`.

mod adapt;
mod fit;
mod format;
mod linalg;
mod marginal;
mod search;
#[cfg(test)]
mod tests;

pub use adapt::{AdaptConfig, AdaptReport, KeptComponent, DEFAULT_RELEVANCE_FACTOR};
pub use fit::{FitConfig, FitReport, Shrinkage};
pub use search::GmmScratch;

use linalg::{cholesky, invert_lower};
use search::{panel_count, panel_offset, PANEL_ROWS};

/// `ln(2π)`, for the Gaussian normaliser.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GmmError {
    #[error("the feature dimension must be positive")]
    ZeroDimension,
    #[error("data length {len} is not a multiple of the dimension {dim}")]
    RaggedData { len: usize, dim: usize },
    #[error("no finite rows to fit ({skipped} rows with NaN or infinity skipped)")]
    NoFiniteRows { skipped: usize },
    #[error("a mixture needs at least one component")]
    NoComponents,
    #[error("invalid fit configuration: {0}")]
    InvalidConfig(&'static str),
    #[error("{what}: expected {expected} values, got {got}")]
    ShapeMismatch { what: &'static str, expected: usize, got: usize },
    #[error("{0} holds NaN or infinity")]
    NonFiniteParameter(&'static str),
    #[error("the input features hold NaN or infinity")]
    NonFiniteInput,
    #[error("weights must be non-negative with a positive sum")]
    InvalidWeights,
    #[error("covariance of component {component} is not positive definite")]
    NotPositiveDefinite { component: usize },
    #[error("invalid GMM JSON: {0}")]
    Json(String),
    #[error("invalid GMM binary: {0}")]
    Binary(&'static str),
}

/// Plain mixture parameters in `f64`, row-major: `weights[K]`, `means[K·d]`, `covariances[K·d·d]`.
#[derive(Clone, Debug, PartialEq)]
pub struct GmmParams {
    pub dim: usize,
    pub weights: Vec<f64>,
    pub means: Vec<f64>,
    pub covariances: Vec<f64>,
}

impl GmmParams {
    pub fn components(&self) -> usize {
        self.weights.len()
    }

    fn validate(&self) -> Result<(), GmmError> {
        let (k, d) = (self.weights.len(), self.dim);
        if d == 0 {
            return Err(GmmError::ZeroDimension);
        }
        if k == 0 {
            return Err(GmmError::NoComponents);
        }
        check_len("means", k * d, self.means.len())?;
        check_len("covariances", k * d * d, self.covariances.len())?;
        check_finite("weights", &self.weights)?;
        check_finite("means", &self.means)?;
        check_finite("covariances", &self.covariances)?;
        let sum: f64 = self.weights.iter().sum();
        if self.weights.iter().any(|&w| w < 0.0) || sum <= 0.0 {
            return Err(GmmError::InvalidWeights);
        }
        Ok(())
    }
}

/// A fitted mixture ready for per-frame queries.
#[derive(Clone, Debug, PartialEq)]
pub struct Gmm {
    dim: usize,
    weights: Vec<f32>,
    log_weights: Vec<f64>,
    means: Vec<f32>,
    covariances: Vec<f32>,
    /// Per component the lower-triangular `W_k = L_k⁻¹` with `Σ_k = L_k L_kᵀ`, so `Σ_k⁻¹ = W_kᵀ W_k` and the
    /// Mahalanobis distance is `‖W_k (x − μ_k)‖`: a triangular matrix-vector product, no solve per frame.
    /// Stored as panels of [`PANEL_ROWS`] rows (see [`panel_offset`]): panel `b` holds rows `8b..8b + 8` over
    /// the columns `0..min(8b + 8, d)`, column by column, so one load of `x − μ` feeds eight rows and the
    /// distance grows panel by panel for the branch and bound of [`Gmm::nearest`].
    precision_factors: Vec<f32>,
    /// The feature order the factors use: decreasing mean within-component variance. The distance does not
    /// depend on the order, but [`Gmm::nearest`]'s cut does: loose, high-variance features carry most of an
    /// off-manifold pose's distance, so putting them in the first (shortest) rows cuts a losing component
    /// after a fraction of the work (measured on generated motion: 16 % of a full scan instead of 68 %).
    order: Vec<usize>,
    /// `means` in `order`.
    ordered_means: Vec<f32>,
    /// Per component `ln|W_k| − d/2 · ln 2π`.
    log_normalisers: Vec<f64>,
    /// When set, [`Gmm::nearest`] compares components on these channels only (`marginal.rs`).
    selection: Option<Box<marginal::Selection>>,
}

impl Gmm {
    /// Builds a mixture from explicit parameters (e.g. scikit-learn's); weights are renormalised to sum to 1.
    pub fn from_params(params: &GmmParams) -> Result<Gmm, GmmError> {
        params.validate()?;
        let (k, d) = (params.components(), params.dim);
        let weight_sum: f64 = params.weights.iter().sum();
        let mut gmm = Gmm {
            dim: d,
            weights: params.weights.iter().map(|&w| (w / weight_sum) as f32).collect(),
            log_weights: params.weights.iter().map(|&w| (w / weight_sum).ln()).collect(),
            means: params.means.iter().map(|&m| m as f32).collect(),
            covariances: vec![0.0; k * d * d],
            precision_factors: vec![0.0; k * panel_offset(d, panel_count(d))],
            order: (0..d).collect(),
            ordered_means: vec![0.0; k * d],
            log_normalisers: vec![0.0; k],
            selection: None,
        };
        let within: Vec<f64> =
            (0..d).map(|j| (0..k).map(|c| params.covariances[c * d * d + j * d + j]).sum::<f64>() / k as f64).collect();
        // Stable: ties keep their index order.
        gmm.order.sort_by(|&a, &b| within[b].total_cmp(&within[a]));
        for c in 0..k {
            for (a, &j) in gmm.order.iter().enumerate() {
                gmm.ordered_means[c * d + a] = gmm.means[c * d + j];
            }
        }
        let mut covariance = vec![0.0f64; d * d];
        let mut ordered = vec![0.0f64; d * d];
        let mut factor = vec![0.0f64; d * d];
        let mut inverse = vec![0.0f64; d * d];
        for c in 0..k {
            let source = &params.covariances[c * d * d..(c + 1) * d * d];
            // numpy's covariances are symmetric up to rounding; average the halves so both agree exactly.
            for i in 0..d {
                for j in 0..d {
                    covariance[i * d + j] = 0.5 * (source[i * d + j] + source[j * d + i]);
                }
            }
            for a in 0..d {
                for b in 0..d {
                    ordered[a * d + b] = covariance[gmm.order[a] * d + gmm.order[b]];
                }
            }
            if !cholesky(&ordered, &mut factor, d) {
                return Err(GmmError::NotPositiveDefinite { component: c });
            }
            invert_lower(&factor, &mut inverse, d);
            let log_det_inverse: f64 = (0..d).map(|i| inverse[i * d + i].ln()).sum();
            gmm.log_normalisers[c] = log_det_inverse - 0.5 * d as f64 * LN_2PI;
            let block = c * d * d..(c + 1) * d * d;
            for (dst, &src) in gmm.covariances[block].iter_mut().zip(&covariance) {
                *dst = src as f32;
            }
            let size = panel_offset(d, panel_count(d));
            let packed = &mut gmm.precision_factors[c * size..(c + 1) * size];
            for b in 0..panel_count(d) {
                let panel = &mut packed[panel_offset(d, b)..panel_offset(d, b + 1)];
                for (i, column) in panel.chunks_exact_mut(PANEL_ROWS).enumerate() {
                    for (r, dst) in column.iter_mut().enumerate() {
                        let row = b * PANEL_ROWS + r;
                        // Above the diagonal and past the last row stay zero.
                        if row < d && i <= row {
                            *dst = inverse[row * d + i] as f32;
                        }
                    }
                }
            }
        }
        Ok(gmm)
    }

    /// This mixture with [`Gmm::nearest`] choosing on `channels` only (a style mixture adapted by gait phase:
    /// `marginal.rs`); an empty list chooses on every channel again.
    pub fn with_selection(mut self, channels: &[usize]) -> Result<Gmm, GmmError> {
        self.selection = None;
        if !channels.is_empty() {
            let marginal = self.marginal(channels)?;
            self.selection = Some(Box::new(marginal::Selection { channels: channels.to_vec(), marginal }));
        }
        Ok(self)
    }

    /// The channels [`Gmm::nearest`] chooses on, when not all.
    pub fn selection_channels(&self) -> Option<&[usize]> {
        self.selection.as_ref().map(|s| s.channels.as_slice())
    }

    /// The parameters back in `f64` (from the stored `f32`).
    pub fn params(&self) -> GmmParams {
        GmmParams {
            dim: self.dim,
            weights: self.weights.iter().map(|&w| f64::from(w)).collect(),
            means: self.means.iter().map(|&m| f64::from(m)).collect(),
            covariances: self.covariances.iter().map(|&c| f64::from(c)).collect(),
        }
    }

    pub fn components(&self) -> usize {
        self.weights.len()
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Mean of component `k`, or `None` when out of range.
    pub fn mean(&self, k: usize) -> Option<&[f32]> {
        self.means.get(k * self.dim..(k + 1) * self.dim)
    }

    /// Row-major `d × d` covariance of component `k`, or `None` when out of range.
    pub fn covariance(&self, k: usize) -> Option<&[f32]> {
        let dd = self.dim * self.dim;
        self.covariances.get(k * dd..(k + 1) * dd)
    }

    /// The channels whose variance stays at or below `max_variance` in every component (held constant in the
    /// data the mixture was fitted on), each with its mean in the first component.
    pub fn held_channels(&self, max_variance: f32) -> Vec<(usize, f32)> {
        let d = self.dim;
        (0..d)
            .filter(|&j| (0..self.components()).all(|c| self.covariances[c * d * d + j * d + j] <= max_variance))
            .map(|j| (j, self.means[j]))
            .collect()
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), GmmError> {
    if expected == got {
        Ok(())
    } else {
        Err(GmmError::ShapeMismatch { what, expected, got })
    }
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), GmmError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GmmError::NonFiniteParameter(what))
    }
}
