//! Gmm: a Gaussian mixture with full covariances, the pose prior of Reference-Guided Feedback
//! (supplementary §C, Algorithm 1: `k* = argmin_k √((f − μ_k)ᵀ Σ_k⁻¹ (f − μ_k))`, then `f ← f + α(μ_k* − f)`).
//!
//! Fitting is EM after k-means++ seeding, the same updates as scikit-learn's
//! `GaussianMixture(covariance_type='full')` (`reg_covar` added to every covariance diagonal, convergence when the
//! mean per-sample log-likelihood changes by less than `tol`), computed in `f64`. The fitted model is stored in
//! `f32` with each covariance's inverse Cholesky factor cached (lower triangle in 8-row panels), so [`Gmm::nearest`]
//! costs at most about `K·d²/2` multiply-adds and allocates nothing; it is exact branch and bound, usually far cheaper (see there).
//!
//! # Short clips
//! A style clip (10 s at 30 fps = 300 frames of ~133 features) has fewer frames than `K × d`, so a full
//! covariance per component cannot be estimated. The rule ([`FitConfig::min_frames_per_component`], default
//! `2·(d + 1)` frames per component) is
//! `K_eff = clamp(n / min_frames_per_component, 1, K)`, and, when the cap is active (`n < K · min_frames`),
//! each covariance is shrunk toward its diagonal: `Σ_k = (1 − λ_k)·S_k + λ_k·diag(S_k) + reg·I` with
//! `λ_k = d / (d + N_k)` (`N_k` = the component's soft frame count). [`FitReport`] says which applied.
//!
//! # Degenerate data
//! Rows holding NaN or infinity are skipped and counted; constant channels and duplicate frames are handled by
//! `reg_covar` (a covariance that still fails Cholesky gets a growing diagonal jitter, counted in the report);
//! a component that loses all its frames keeps its previous mean and covariance and is dropped at the end.
//!
//! # Serialisation
//! JSON: `{"weights": [K], "means": [[d] × K], "covariances": [[[d] × d] × K]}`, i.e. scikit-learn's
//! `weights_`, `means_`, `covariances_` written with numpy's `.tolist()` (the keys `weights_`, `means_`,
//! `covariances_` are accepted too). Binary (little-endian): `b"CGMM"`, `u32` version = 1, `u32` K, `u32` d,
//! then `f32` weights `[K]`, means `[K, d]`, covariances `[K, d, d]`, each row-major (numpy's C order:
//! `np.concatenate([w.ravel(), m.ravel(), c.ravel()]).astype('<f4').tobytes()`).

use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// `ln(2π)`, for the Gaussian normaliser.
const LN_2PI: f64 = 1.837_877_066_409_345_5;
/// Added to each component's soft count, as scikit-learn does, so an emptied component never divides by zero.
const COUNT_EPSILON: f64 = 10.0 * f64::EPSILON;
/// A component whose soft frame count falls below this has no data left: it is frozen and dropped at the end.
const DEAD_COMPONENT_MASS: f64 = 1e-8;
/// Responsibilities below this contribute nothing measurable to the M-step and are skipped (speed at large K).
const RESPONSIBILITY_FLOOR: f64 = 1e-12;
/// Lloyd iterations after k-means++ seeding, before EM takes over.
const KMEANS_ITERATIONS: usize = 20;
/// Diagonal jitter attempts (each ×10) when a covariance is not positive definite.
const CHOLESKY_REPAIR_TRIES: usize = 16;
const BINARY_MAGIC: &[u8; 4] = b"CGMM";
const BINARY_VERSION: u32 = 1;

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

/// When to shrink covariances toward their diagonal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shrinkage {
    /// Only when the short-clip cap is active (`n < K · min_frames_per_component`).
    Auto,
    Always,
    /// Plain EM, identical to scikit-learn.
    Never,
}

#[derive(Clone, Debug, PartialEq)]
pub struct FitConfig {
    /// Requested number of components K (the paper uses 50); the short-clip rule may use fewer.
    pub components: usize,
    pub max_iter: usize,
    /// Convergence threshold on the change of the mean per-sample log-likelihood.
    pub tol: f64,
    /// Added to every covariance diagonal.
    pub reg_covar: f64,
    /// Seeds k-means++.
    pub seed: u64,
    /// Frames each component needs for its covariance; `None` means `2·(d + 1)`.
    pub min_frames_per_component: Option<usize>,
    pub shrinkage: Shrinkage,
}

impl Default for FitConfig {
    /// scikit-learn's defaults with the paper's K = 50.
    fn default() -> Self {
        FitConfig {
            components: 50,
            max_iter: 1000,
            tol: 1e-3,
            reg_covar: 1e-6,
            seed: 0,
            min_frames_per_component: None,
            shrinkage: Shrinkage::Auto,
        }
    }
}

/// What a fit did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitReport {
    pub rows_used: usize,
    /// Rows skipped because they held NaN or infinity.
    pub rows_skipped: usize,
    pub components_requested: usize,
    /// Components in the returned model (after the short-clip cap and dropping emptied components).
    pub components_used: usize,
    pub min_frames_per_component: usize,
    /// The short-clip cap was active: `rows_used < components_requested · min_frames_per_component`.
    pub short_clip: bool,
    pub shrinkage: bool,
    pub iterations: usize,
    pub converged: bool,
    /// Mean per-sample log-likelihood at each E-step (the last is scikit-learn's `lower_bound_`).
    pub log_likelihood_per_iter: Vec<f64>,
    /// Mean per-sample log-likelihood of the data under the returned parameters (scikit-learn's `score`).
    pub final_log_likelihood: f64,
    /// Covariances that needed extra diagonal jitter to be positive definite.
    pub covariance_repairs: usize,
    /// Components dropped because they lost all their frames.
    pub components_dropped: usize,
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

/// Per-call scratch for evaluation, so the per-frame queries allocate nothing. Make one with [`Gmm::scratch`].
#[derive(Clone, Debug, Default)]
pub struct GmmScratch {
    /// The query in the factors' feature order (gathered once per query, not once per component).
    ordered: Vec<f32>,
    centred: Vec<f32>,
    /// The last answer of [`Gmm::nearest`], tried first next time: consecutive frames mostly share a component.
    last_nearest: usize,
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

    /// Scratch sized for this model; reuse it for every query.
    pub fn scratch(&self) -> GmmScratch {
        GmmScratch { ordered: vec![0.0; self.dim], centred: vec![0.0; self.dim], last_nearest: 0 }
    }

    /// Checks `features` and returns them in the factors' order, with the buffer the distances centre into.
    fn check_input<'s>(
        &self,
        features: &[f32],
        scratch: &'s mut GmmScratch,
    ) -> Result<(&'s [f32], &'s mut [f32]), GmmError> {
        check_len("features", self.dim, features.len())?;
        if features.iter().any(|v| !v.is_finite()) {
            return Err(GmmError::NonFiniteInput);
        }
        // No-ops after the first call with a scratch from `scratch()`.
        scratch.ordered.resize(self.dim, 0.0);
        scratch.centred.resize(self.dim, 0.0);
        for (o, &j) in scratch.ordered.iter_mut().zip(&self.order) {
            *o = features[j];
        }
        Ok((&scratch.ordered, &mut scratch.centred))
    }

    /// Squared Mahalanobis distance to component `k`; inputs already checked.
    fn mahalanobis_sq_unchecked(&self, k: usize, ordered: &[f32], centred: &mut [f32]) -> f32 {
        self.mahalanobis_sq_bounded(k, ordered, centred, f32::INFINITY, false).unwrap_or(f32::INFINITY)
    }

    /// As [`Self::mahalanobis_sq_unchecked`], but `None` as soon as the running sum passes `bound` (or reaches
    /// it, with `stop_at_bound`). The sum of squares only grows row by row (rounding is monotone too), so an
    /// abandoned component's full distance would have passed the bound as well: the cut is exact.
    /// `ordered` is the query in the factors' feature order ([`Self::check_input`]).
    fn mahalanobis_sq_bounded(
        &self,
        k: usize,
        ordered: &[f32],
        centred: &mut [f32],
        bound: f32,
        stop_at_bound: bool,
    ) -> Option<f32> {
        let d = self.dim;
        let mean = &self.ordered_means[k * d..(k + 1) * d];
        let size = self.precision_factors.len() / self.components();
        let factor = &self.precision_factors[k * size..(k + 1) * size];
        let mut total = 0.0f32;
        let mut start = 0;
        let mut centred_to = 0;
        for b in 0..panel_count(d) {
            // Centre only the columns this panel adds: a component cut early never centres the rest.
            let columns = panel_columns(d, b);
            for ((c, &x), &m) in
                centred[centred_to..columns].iter_mut().zip(&ordered[centred_to..]).zip(&mean[centred_to..])
            {
                *c = x - m;
            }
            centred_to = columns;
            let len = columns * PANEL_ROWS;
            let panel = &factor[start..start + len];
            start += len;
            let mut rows = [0.0f32; PANEL_ROWS];
            for (column, &c) in panel.chunks_exact(PANEL_ROWS).zip(centred.iter()) {
                for (y, &w) in rows.iter_mut().zip(column) {
                    *y += w * c;
                }
            }
            total += rows.iter().map(|y| y * y).sum::<f32>();
            // Checked per panel: the early panels are the short ones, so a cut there saves most of the work.
            if total > bound || (stop_at_bound && total == bound) {
                return None;
            }
        }
        Some(total)
    }

    /// Mahalanobis distance `√((x − μ_k)ᵀ Σ_k⁻¹ (x − μ_k))` to component `k`.
    pub fn mahalanobis(&self, k: usize, features: &[f32], scratch: &mut GmmScratch) -> Result<f32, GmmError> {
        if k >= self.components() {
            return Err(GmmError::ShapeMismatch { what: "component index", expected: self.components(), got: k });
        }
        let (ordered, centred) = self.check_input(features, scratch)?;
        Ok(self.mahalanobis_sq_unchecked(k, ordered, centred).sqrt())
    }

    /// The component with the smallest Mahalanobis distance and that distance (Algorithm 1, line 8). Ties go to
    /// the lower index. Allocates nothing.
    ///
    /// Exact branch and bound: the last answer (kept in `scratch`) is measured first, and every other
    /// component is abandoned as soon as its partial sum of squared rows exceeds the best distance so far.
    /// Rows of the triangular factor grow in length, so a component cut at row `j` costs `j²/2` instead of
    /// `d²/2`; the result is bit-identical to measuring every component in full.
    pub fn nearest(&self, features: &[f32], scratch: &mut GmmScratch) -> Result<(usize, f32), GmmError> {
        let components = self.components();
        let first = if scratch.last_nearest < components { scratch.last_nearest } else { 0 };
        let (ordered, centred) = self.check_input(features, scratch)?;
        let mut best = (first, self.mahalanobis_sq_unchecked(first, ordered, centred));
        for k in (0..components).filter(|&k| k != first) {
            // A tie with a lower index wins, so a higher index must beat the best strictly.
            if let Some(distance_sq) = self.mahalanobis_sq_bounded(k, ordered, centred, best.1, k > best.0) {
                if distance_sq < best.1 || (distance_sq == best.1 && k < best.0) {
                    best = (k, distance_sq);
                }
            }
        }
        scratch.last_nearest = best.0;
        Ok((best.0, best.1.sqrt()))
    }

    /// `ln N(x | μ_k, Σ_k)` of one component.
    pub fn component_log_density(&self, k: usize, features: &[f32], scratch: &mut GmmScratch) -> Result<f64, GmmError> {
        let distance = self.mahalanobis(k, features, scratch)?;
        Ok(self.log_normalisers[k] - 0.5 * f64::from(distance) * f64::from(distance))
    }

    /// `ln p(x) = ln Σ_k w_k N(x | μ_k, Σ_k)`, by a streaming log-sum-exp (no buffer of K values).
    pub fn log_likelihood(&self, features: &[f32], scratch: &mut GmmScratch) -> Result<f64, GmmError> {
        let (ordered, centred) = self.check_input(features, scratch)?;
        let (mut max, mut sum) = (f64::NEG_INFINITY, 0.0f64);
        for k in 0..self.components() {
            let distance_sq = f64::from(self.mahalanobis_sq_unchecked(k, ordered, centred));
            let log_term = self.log_weights[k] + self.log_normalisers[k] - 0.5 * distance_sq;
            if log_term > max {
                sum = sum * (max - log_term).exp() + 1.0;
                max = log_term;
            } else {
                sum += (log_term - max).exp();
            }
        }
        Ok(max + sum.ln())
    }

    /// Mean per-sample log-likelihood of row-major `data` (scikit-learn's `score`); any non-finite row is an error.
    pub fn mean_log_likelihood(&self, data: &[f32]) -> Result<f64, GmmError> {
        let d = self.dim;
        if data.len() % d != 0 {
            return Err(GmmError::RaggedData { len: data.len(), dim: d });
        }
        if data.is_empty() {
            return Err(GmmError::NoFiniteRows { skipped: 0 });
        }
        let mut scratch = self.scratch();
        let mut total = 0.0;
        for row in data.chunks_exact(d) {
            total += self.log_likelihood(row, &mut scratch)?;
        }
        Ok(total / (data.len() / d) as f64)
    }

    /// Fits a mixture by k-means++ seeding and EM; see the module docs for the short-clip rule.
    /// `data` is row-major `[n, dim]`; rows with NaN or infinity are skipped and counted.
    pub fn fit(data: &[f32], dim: usize, config: &FitConfig) -> Result<(Gmm, FitReport), GmmError> {
        validate_config(config)?;
        let (rows, skipped) = finite_rows(data, dim)?;
        let n = rows.len() / dim;
        let min_frames = config.min_frames_per_component.unwrap_or(2 * (dim + 1)).max(1);
        let short_clip = n < config.components.saturating_mul(min_frames);
        let components = (n / min_frames).clamp(1, config.components).min(n);
        let shrink = match config.shrinkage {
            Shrinkage::Auto => short_clip,
            Shrinkage::Always => true,
            Shrinkage::Never => false,
        };
        let mut em = Em::new(&rows, dim, components, config.reg_covar, shrink);
        em.initialise_kmeans(&mut Rng::new(config.seed));
        let report = FitReport {
            rows_used: n,
            rows_skipped: skipped,
            components_requested: config.components,
            components_used: components,
            min_frames_per_component: min_frames,
            short_clip,
            shrinkage: shrink,
            iterations: 0,
            converged: false,
            log_likelihood_per_iter: Vec::new(),
            final_log_likelihood: f64::NAN,
            covariance_repairs: 0,
            components_dropped: 0,
        };
        em.run(config, report)
    }

    /// Runs EM from explicit initial parameters (as scikit-learn's `weights_init`, `means_init`,
    /// `precisions_init`); `config.components`, `seed` and `min_frames_per_component` are unused, and
    /// [`Shrinkage::Auto`] means none.
    pub fn fit_from_init(data: &[f32], init: &GmmParams, config: &FitConfig) -> Result<(Gmm, FitReport), GmmError> {
        validate_config(config)?;
        init.validate()?;
        let dim = init.dim;
        let (rows, skipped) = finite_rows(data, dim)?;
        let n = rows.len() / dim;
        let components = init.components();
        let shrink = config.shrinkage == Shrinkage::Always;
        let mut em = Em::new(&rows, dim, components, config.reg_covar, shrink);
        let weight_sum: f64 = init.weights.iter().sum();
        for (dst, &w) in em.weights.iter_mut().zip(&init.weights) {
            *dst = w / weight_sum;
        }
        em.means.copy_from_slice(&init.means);
        em.covariances.copy_from_slice(&init.covariances);
        let report = FitReport {
            rows_used: n,
            rows_skipped: skipped,
            components_requested: components,
            components_used: components,
            min_frames_per_component: 0,
            short_clip: false,
            shrinkage: shrink,
            iterations: 0,
            converged: false,
            log_likelihood_per_iter: Vec::new(),
            final_log_likelihood: f64::NAN,
            covariance_repairs: 0,
            components_dropped: 0,
        };
        em.run(config, report)
    }

    /// The JSON layout of the module docs, values written as `f32`.
    pub fn to_json(&self) -> String {
        let (k, d) = (self.components(), self.dim);
        let document = GmmJson::<f32> {
            weights: self.weights.clone(),
            means: self.means.chunks_exact(d).map(<[f32]>::to_vec).collect(),
            covariances: (0..k)
                .map(|c| self.covariances[c * d * d..(c + 1) * d * d].chunks_exact(d).map(<[f32]>::to_vec).collect())
                .collect(),
        };
        // Serialising plain vectors of finite floats cannot fail.
        serde_json::to_string(&document).unwrap_or_default()
    }

    /// Reads the JSON layout of the module docs (scikit-learn's `weights_`, `means_`, `covariances_`).
    pub fn from_json(text: &str) -> Result<Gmm, GmmError> {
        let document: GmmJson<f64> = serde_json::from_str(text).map_err(|e| GmmError::Json(e.to_string()))?;
        let k = document.weights.len();
        let d = document.means.first().map_or(0, Vec::len);
        let mut params = GmmParams {
            dim: d,
            weights: document.weights,
            means: Vec::with_capacity(k * d),
            covariances: Vec::with_capacity(k * d * d),
        };
        check_len("means rows", k, document.means.len())?;
        check_len("covariances", k, document.covariances.len())?;
        for row in &document.means {
            check_len("means row", d, row.len())?;
            params.means.extend_from_slice(row);
        }
        for matrix in &document.covariances {
            check_len("covariance rows", d, matrix.len())?;
            for row in matrix {
                check_len("covariance row", d, row.len())?;
                params.covariances.extend_from_slice(row);
            }
        }
        Gmm::from_params(&params)
    }

    /// The binary layout of the module docs.
    pub fn to_bytes(&self) -> Vec<u8> {
        let (k, d) = (self.components(), self.dim);
        let mut bytes = Vec::with_capacity(16 + 4 * (k + k * d + k * d * d));
        bytes.extend_from_slice(BINARY_MAGIC);
        for header in [BINARY_VERSION, k as u32, d as u32] {
            bytes.extend_from_slice(&header.to_le_bytes());
        }
        for value in self.weights.iter().chain(&self.means).chain(&self.covariances) {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        bytes
    }

    /// Reads the binary layout of the module docs.
    pub fn from_bytes(bytes: &[u8]) -> Result<Gmm, GmmError> {
        let (header, body) = bytes.split_at_checked(16).ok_or(GmmError::Binary("truncated header"))?;
        if &header[..4] != BINARY_MAGIC {
            return Err(GmmError::Binary("bad magic (expected CGMM)"));
        }
        let word = |i: usize| u32::from_le_bytes([header[i], header[i + 1], header[i + 2], header[i + 3]]);
        if word(4) != BINARY_VERSION {
            return Err(GmmError::Binary("unsupported version"));
        }
        let (k, d) = (word(8) as usize, word(12) as usize);
        let count = k
            .checked_mul(d)
            .and_then(|kd| kd.checked_mul(d))
            .and_then(|kdd| kdd.checked_add(k * d + k))
            .ok_or(GmmError::Binary("sizes overflow"))?;
        if body.len() != count.saturating_mul(4) {
            return Err(GmmError::Binary("body length does not match K and d"));
        }
        let values: Vec<f64> =
            body.chunks_exact(4).map(|b| f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))).collect();
        let (weights, rest) = values.split_at(k);
        let (means, covariances) = rest.split_at(k * d);
        Gmm::from_params(&GmmParams {
            dim: d,
            weights: weights.to_vec(),
            means: means.to_vec(),
            covariances: covariances.to_vec(),
        })
    }
}

#[derive(Serialize, Deserialize)]
struct GmmJson<T> {
    #[serde(alias = "weights_")]
    weights: Vec<T>,
    #[serde(alias = "means_")]
    means: Vec<Vec<T>>,
    #[serde(alias = "covariances_")]
    covariances: Vec<Vec<Vec<T>>>,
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

fn validate_config(config: &FitConfig) -> Result<(), GmmError> {
    if config.components == 0 {
        return Err(GmmError::NoComponents);
    }
    if config.max_iter == 0 {
        return Err(GmmError::InvalidConfig("max_iter must be at least 1"));
    }
    if !(config.tol >= 0.0 && config.tol.is_finite()) {
        return Err(GmmError::InvalidConfig("tol must be finite and non-negative"));
    }
    if !(config.reg_covar >= 0.0 && config.reg_covar.is_finite()) {
        return Err(GmmError::InvalidConfig("reg_covar must be finite and non-negative"));
    }
    Ok(())
}

/// The finite rows of `data` in `f64`, and how many rows were skipped.
fn finite_rows(data: &[f32], dim: usize) -> Result<(Vec<f64>, usize), GmmError> {
    if dim == 0 {
        return Err(GmmError::ZeroDimension);
    }
    if data.len() % dim != 0 {
        return Err(GmmError::RaggedData { len: data.len(), dim });
    }
    let mut rows = Vec::with_capacity(data.len());
    let mut skipped = 0;
    for row in data.chunks_exact(dim) {
        if row.iter().all(|v| v.is_finite()) {
            rows.extend(row.iter().map(|&v| f64::from(v)));
        } else {
            skipped += 1;
        }
    }
    if rows.is_empty() {
        return Err(GmmError::NoFiniteRows { skipped });
    }
    Ok((rows, skipped))
}

/// EM state in `f64`. Responsibilities are `[n, K]` row-major.
struct Em<'a> {
    rows: &'a [f64],
    n: usize,
    d: usize,
    k: usize,
    reg_covar: f64,
    shrink: bool,
    weights: Vec<f64>,
    means: Vec<f64>,
    covariances: Vec<f64>,
    factors: Vec<f64>,
    log_normalisers: Vec<f64>,
    responsibilities: Vec<f64>,
    centred: Vec<f64>,
    solved: Vec<f64>,
    counts: Vec<f64>,
    repairs: usize,
}

impl<'a> Em<'a> {
    fn new(rows: &'a [f64], d: usize, k: usize, reg_covar: f64, shrink: bool) -> Self {
        let n = rows.len() / d;
        Em {
            rows,
            n,
            d,
            k,
            reg_covar,
            shrink,
            weights: vec![1.0 / k as f64; k],
            means: vec![0.0; k * d],
            covariances: vec![0.0; k * d * d],
            factors: vec![0.0; k * d * d],
            log_normalisers: vec![0.0; k],
            responsibilities: vec![0.0; n * k],
            centred: vec![0.0; d],
            solved: vec![0.0; d],
            counts: vec![0.0; k],
            repairs: 0,
        }
    }

    /// k-means++ seeding and a few Lloyd iterations, then one M-step from the hard labels (scikit-learn's
    /// `init_params='kmeans'` does the same with a full k-means).
    fn initialise_kmeans(&mut self, rng: &mut Rng) {
        let (n, d, k) = (self.n, self.d, self.k);
        let rows = self.rows;
        let row = |i: usize| &rows[i * d..(i + 1) * d];
        let mut centres = vec![0.0f64; k * d];
        let first = rng.below(n as u32) as usize;
        centres[..d].copy_from_slice(row(first));
        let mut nearest_sq: Vec<f64> = (0..n).map(|i| squared_distance(row(i), &centres[..d])).collect();
        for c in 1..k {
            let total: f64 = nearest_sq.iter().sum();
            // All remaining rows coincide with a centre (duplicate frames): any row will do.
            let pick = if total > 0.0 {
                let target = f64::from(rng.uniform_f32()) * total;
                let mut cumulative = 0.0;
                nearest_sq
                    .iter()
                    .position(|&w| {
                        cumulative += w;
                        cumulative > target
                    })
                    .unwrap_or(n - 1)
            } else {
                rng.below(n as u32) as usize
            };
            centres[c * d..(c + 1) * d].copy_from_slice(row(pick));
            for (i, best) in nearest_sq.iter_mut().enumerate() {
                *best = best.min(squared_distance(row(i), &centres[c * d..(c + 1) * d]));
            }
        }
        let mut labels = vec![usize::MAX; n];
        let mut sums = vec![0.0f64; k * d];
        let mut sizes = vec![0usize; k];
        for _ in 0..KMEANS_ITERATIONS {
            let mut changed = false;
            for (i, label) in labels.iter_mut().enumerate() {
                let mut best = (0, f64::INFINITY);
                for (c, centre) in centres.chunks_exact(d).enumerate() {
                    let distance = squared_distance(row(i), centre);
                    if distance < best.1 {
                        best = (c, distance);
                    }
                }
                changed |= *label != best.0;
                *label = best.0;
            }
            if !changed {
                break;
            }
            sums.fill(0.0);
            sizes.fill(0);
            for (i, &label) in labels.iter().enumerate() {
                sizes[label] += 1;
                for (s, &x) in sums[label * d..(label + 1) * d].iter_mut().zip(row(i)) {
                    *s += x;
                }
            }
            for c in 0..k {
                // An empty cluster keeps its centre.
                if sizes[c] > 0 {
                    let scale = 1.0 / sizes[c] as f64;
                    for (centre, &s) in centres[c * d..(c + 1) * d].iter_mut().zip(&sums[c * d..(c + 1) * d]) {
                        *centre = s * scale;
                    }
                }
            }
        }
        // Fallbacks for a component the hard labels leave empty: its centre and the data's per-channel variance.
        self.means.copy_from_slice(&centres);
        let global_mean: Vec<f64> = (0..d).map(|j| (0..n).map(|i| rows[i * d + j]).sum::<f64>() / n as f64).collect();
        for c in 0..k {
            let covariance = &mut self.covariances[c * d * d..(c + 1) * d * d];
            for j in 0..d {
                let variance = (0..n).map(|i| (rows[i * d + j] - global_mean[j]).powi(2)).sum::<f64>() / n as f64;
                covariance[j * d + j] = variance + self.reg_covar;
            }
        }
        self.responsibilities.fill(0.0);
        for (i, &label) in labels.iter().enumerate() {
            self.responsibilities[i * k + label] = 1.0;
        }
        self.m_step();
    }

    /// Cholesky factors of the current covariances (repairing with diagonal jitter where needed).
    fn factorise(&mut self) {
        let (d, k) = (self.d, self.k);
        for c in 0..k {
            let block = c * d * d..(c + 1) * d * d;
            if !cholesky(&self.covariances[block.clone()], &mut self.factors[block.clone()], d) {
                self.repairs += 1;
                let covariance = &mut self.covariances[block.clone()];
                let mean_diagonal = (0..d).map(|j| covariance[j * d + j].abs()).sum::<f64>() / d as f64;
                let mut jitter = self.reg_covar.max(1e-12 * mean_diagonal).max(f64::MIN_POSITIVE);
                let mut added = 0.0;
                let mut repaired = false;
                for _ in 0..CHOLESKY_REPAIR_TRIES {
                    for j in 0..d {
                        covariance[j * d + j] += jitter - added;
                    }
                    added = jitter;
                    if cholesky(covariance, &mut self.factors[block.clone()], d) {
                        repaired = true;
                        break;
                    }
                    jitter *= 10.0;
                }
                if !repaired {
                    // Only reachable with absurd data scales: fall back to an identity covariance.
                    covariance.fill(0.0);
                    for j in 0..d {
                        covariance[j * d + j] = 1.0;
                    }
                    let factor = &mut self.factors[block.clone()];
                    factor.copy_from_slice(covariance);
                }
            }
            let factor = &self.factors[block];
            let log_det: f64 = (0..d).map(|j| factor[j * d + j].ln()).sum();
            self.log_normalisers[c] = -log_det - 0.5 * d as f64 * LN_2PI;
        }
    }

    /// Fills responsibilities from the current parameters; returns the mean per-sample log-likelihood.
    fn e_step(&mut self) -> f64 {
        self.factorise();
        let (n, d, k) = (self.n, self.d, self.k);
        for c in 0..k {
            let mean = &self.means[c * d..(c + 1) * d];
            let factor = &self.factors[c * d * d..(c + 1) * d * d];
            let offset = self.weights[c].ln() + self.log_normalisers[c];
            for (i, x) in self.rows.chunks_exact(d).enumerate() {
                for ((centred, &xi), &mi) in self.centred.iter_mut().zip(x).zip(mean) {
                    *centred = xi - mi;
                }
                // Forward substitution L y = x − μ; the squared Mahalanobis distance is ‖y‖².
                let mut distance_sq = 0.0;
                for (j, row) in factor.chunks_exact(d).enumerate() {
                    let y = (self.centred[j] - dot_f64(&row[..j], &self.solved[..j])) / row[j];
                    self.solved[j] = y;
                    distance_sq += y * y;
                }
                self.responsibilities[i * k + c] = offset - 0.5 * distance_sq;
            }
        }
        let mut total = 0.0;
        for log_resp in self.responsibilities.chunks_exact_mut(k) {
            let max = log_resp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let log_sum = max + log_resp.iter().map(|&v| (v - max).exp()).sum::<f64>().ln();
            for v in log_resp.iter_mut() {
                *v = (*v - log_sum).exp();
            }
            total += log_sum;
        }
        total / n as f64
    }

    /// Weights, means and covariances from the current responsibilities.
    fn m_step(&mut self) {
        let (d, k) = (self.d, self.k);
        self.counts.fill(0.0);
        for resp in self.responsibilities.chunks_exact(k) {
            for (count, &r) in self.counts.iter_mut().zip(resp) {
                *count += r;
            }
        }
        let count_total: f64 = self.counts.iter().map(|&c| c + COUNT_EPSILON).sum();
        for c in 0..k {
            let count = self.counts[c] + COUNT_EPSILON;
            self.weights[c] = count / count_total;
            if self.counts[c] < DEAD_COMPONENT_MASS {
                // No frames left: keep the previous mean and covariance rather than collapse onto the origin.
                continue;
            }
            let mean = &mut self.means[c * d..(c + 1) * d];
            mean.fill(0.0);
            for (i, x) in self.rows.chunks_exact(d).enumerate() {
                let r = self.responsibilities[i * k + c];
                if r >= RESPONSIBILITY_FLOOR {
                    for (m, &xi) in mean.iter_mut().zip(x) {
                        *m += r * xi;
                    }
                }
            }
            for m in mean.iter_mut() {
                *m /= count;
            }
            let mean = &self.means[c * d..(c + 1) * d];
            let covariance = &mut self.covariances[c * d * d..(c + 1) * d * d];
            covariance.fill(0.0);
            for (i, x) in self.rows.chunks_exact(d).enumerate() {
                let r = self.responsibilities[i * k + c];
                if r < RESPONSIBILITY_FLOOR {
                    continue;
                }
                for ((centred, &xi), &mi) in self.centred.iter_mut().zip(x).zip(mean) {
                    *centred = xi - mi;
                }
                // Lower triangle only, as contiguous row prefixes (a rank-1 update the compiler vectorises).
                for (a, row) in covariance.chunks_exact_mut(d).enumerate() {
                    let scale = r * self.centred[a];
                    for (dst, &cb) in row[..=a].iter_mut().zip(&self.centred[..=a]) {
                        *dst += scale * cb;
                    }
                }
            }
            let keep_off_diagonal = if self.shrink { 1.0 - d as f64 / (d as f64 + count) } else { 1.0 };
            for a in 0..d {
                for b in 0..a {
                    let value = covariance[a * d + b] / count * keep_off_diagonal;
                    covariance[a * d + b] = value;
                    covariance[b * d + a] = value;
                }
                covariance[a * d + a] = covariance[a * d + a] / count + self.reg_covar;
            }
        }
    }

    /// The EM loop (scikit-learn's order: E-step, M-step, stop on a small change of the E-step's likelihood),
    /// then the returned model and the completed report.
    fn run(mut self, config: &FitConfig, mut report: FitReport) -> Result<(Gmm, FitReport), GmmError> {
        let mut previous = f64::NEG_INFINITY;
        for iteration in 1..=config.max_iter {
            let log_likelihood = self.e_step();
            self.m_step();
            report.log_likelihood_per_iter.push(log_likelihood);
            report.iterations = iteration;
            if (log_likelihood - previous).abs() < config.tol {
                report.converged = true;
                break;
            }
            previous = log_likelihood;
        }
        report.final_log_likelihood = self.e_step();
        report.covariance_repairs = self.repairs;
        let (d, k) = (self.d, self.k);
        let mut params = GmmParams {
            dim: d,
            weights: Vec::with_capacity(k),
            means: Vec::with_capacity(k * d),
            covariances: Vec::with_capacity(k * d * d),
        };
        for c in 0..k {
            if self.counts[c] < DEAD_COMPONENT_MASS && k > 1 {
                report.components_dropped += 1;
                continue;
            }
            params.weights.push(self.weights[c]);
            params.means.extend_from_slice(&self.means[c * d..(c + 1) * d]);
            params.covariances.extend_from_slice(&self.covariances[c * d * d..(c + 1) * d * d]);
        }
        if params.weights.is_empty() {
            // Every component emptied (cannot happen with n ≥ 1, but stay total): keep them all.
            params.weights = self.weights.clone();
            params.means = self.means.clone();
            params.covariances = self.covariances.clone();
            report.components_dropped = 0;
        }
        report.components_used = params.components();
        let gmm = Gmm::from_params(&params)?;
        Ok((gmm, report))
    }
}

/// Rows per panel of the stored precision factors: two 128-bit lanes of `f32`.
const PANEL_ROWS: usize = 8;

const fn panel_count(d: usize) -> usize {
    d.div_ceil(PANEL_ROWS)
}

/// Columns of panel `b`: the triangle's rows `8b..8b + 8` end at the diagonal.
const fn panel_columns(d: usize, b: usize) -> usize {
    if (b + 1) * PANEL_ROWS < d {
        (b + 1) * PANEL_ROWS
    } else {
        d
    }
}

/// Start of panel `b` in one component's packed factor; `panel_offset(d, panel_count(d))` is the size of one
/// component.
const fn panel_offset(d: usize, b: usize) -> usize {
    let mut total = 0;
    let mut p = 0;
    while p < b {
        total += panel_columns(d, p) * PANEL_ROWS;
        p += 1;
    }
    total
}

fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Dot product with four independent `f64` accumulators, so it vectorises despite floats not being associative.
fn dot_f64(a: &[f64], b: &[f64]) -> f64 {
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
fn cholesky(a: &[f64], l: &mut [f64], d: usize) -> bool {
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
fn invert_lower(l: &[f64], inverse: &mut [f64], d: usize) {
    inverse.fill(0.0);
    for j in 0..d {
        inverse[j * d + j] = 1.0 / l[j * d + j];
        for i in j + 1..d {
            let s: f64 = (j..i).map(|m| l[i * d + m] * inverse[m * d + j]).sum();
            inverse[i * d + j] = -s / l[i * d + i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_d_params() -> GmmParams {
        GmmParams {
            dim: 2,
            weights: vec![0.25, 0.75],
            means: vec![1.0, -1.0, 10.0, 10.0],
            covariances: vec![4.0, 2.0, 2.0, 3.0, 1.0, 0.0, 0.0, 1.0],
        }
    }

    /// Samples a mixture with the given weights, means and lower Cholesky factors (all row-major).
    fn sample(rng: &mut Rng, n: usize, weights: &[f64], means: &[f64], factors: &[f64]) -> Vec<f32> {
        let d = means.len() / weights.len();
        let mut out = Vec::with_capacity(n * d);
        let mut z = vec![0.0f32; d];
        for _ in 0..n {
            let u = f64::from(rng.uniform_f32());
            let mut c = 0;
            let mut cumulative = weights[0];
            while u >= cumulative && c + 1 < weights.len() {
                c += 1;
                cumulative += weights[c];
            }
            rng.fill_normal(&mut z);
            for a in 0..d {
                let offset: f64 = (0..=a).map(|b| factors[c * d * d + a * d + b] * f64::from(z[b])).sum();
                out.push((means[c * d + a] + offset) as f32);
            }
        }
        out
    }

    #[test]
    fn mahalanobis_matches_a_hand_computed_2d_case() {
        let gmm = Gmm::from_params(&two_d_params()).unwrap();
        let mut scratch = gmm.scratch();
        // Σ⁻¹ = [[3, −2], [−2, 4]] / 8, x − μ = (2, 1): 2·2·3/8 − 2·2·1·2/8 + 1·4/8 = 1.
        let distance = gmm.mahalanobis(0, &[3.0, 0.0], &mut scratch).unwrap();
        assert!((distance - 1.0).abs() < 1e-6, "{distance}");
        let log_density = gmm.component_log_density(0, &[3.0, 0.0], &mut scratch).unwrap();
        let expected = -0.5 * (2.0 * LN_2PI + 8.0f64.ln() + 1.0);
        assert!((log_density - expected).abs() < 1e-6, "{log_density} vs {expected}");
        assert!(gmm.mahalanobis(2, &[0.0, 0.0], &mut scratch).is_err());
    }

    #[test]
    fn log_likelihood_is_the_log_sum_of_weighted_densities() {
        let gmm = Gmm::from_params(&two_d_params()).unwrap();
        let mut scratch = gmm.scratch();
        let x = [5.0, 4.0];
        let a = gmm.component_log_density(0, &x, &mut scratch).unwrap();
        let b = gmm.component_log_density(1, &x, &mut scratch).unwrap();
        let expected = (0.25 * a.exp() + 0.75 * b.exp()).ln();
        let got = gmm.log_likelihood(&x, &mut scratch).unwrap();
        assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
        let mean = gmm.mean_log_likelihood(&[5.0, 4.0, 5.0, 4.0]).unwrap();
        assert!((mean - expected).abs() < 1e-5);
    }

    #[test]
    fn nearest_picks_the_smallest_mahalanobis_distance_not_euclidean() {
        let params = GmmParams {
            dim: 2,
            weights: vec![0.5, 0.5],
            // Component 0 is wide along x, component 1 is tight: at (4, 0) the Euclidean-closer mean is 1's.
            means: vec![0.0, 0.0, 5.0, 0.0],
            covariances: vec![100.0, 0.0, 0.0, 1.0, 0.01, 0.0, 0.0, 0.01],
        };
        let gmm = Gmm::from_params(&params).unwrap();
        let mut scratch = gmm.scratch();
        let (k, distance) = gmm.nearest(&[4.0, 0.0], &mut scratch).unwrap();
        assert_eq!(k, 0);
        assert!((distance - 0.4).abs() < 1e-6, "{distance}");
        let (k, distance) = gmm.nearest(&[5.0, 0.05], &mut scratch).unwrap();
        assert_eq!(k, 1);
        assert!((distance - 0.5).abs() < 1e-5, "{distance}");
        assert_eq!(gmm.nearest(&[f32::NAN, 0.0], &mut scratch), Err(GmmError::NonFiniteInput));
        assert!(matches!(gmm.nearest(&[1.0], &mut scratch), Err(GmmError::ShapeMismatch { .. })));
    }

    #[test]
    fn recovers_a_1d_mixture() {
        let mut rng = Rng::new(5);
        let data = sample(&mut rng, 3000, &[0.3, 0.7], &[-5.0, 3.0], &[1.0, 0.5]);
        let config = FitConfig { components: 2, ..FitConfig::default() };
        let (gmm, report) = Gmm::fit(&data, 1, &config).unwrap();
        assert!(report.converged && !report.short_clip && !report.shrinkage);
        let mut order: Vec<usize> = (0..2).collect();
        order.sort_by(|&a, &b| gmm.means[a].total_cmp(&gmm.means[b]));
        let (low, high) = (order[0], order[1]);
        assert!((gmm.means[low] + 5.0).abs() < 0.1 && (gmm.means[high] - 3.0).abs() < 0.05);
        assert!((gmm.weights[low] - 0.3).abs() < 0.03);
        assert!((gmm.covariances[low] - 1.0).abs() < 0.1 && (gmm.covariances[high] - 0.25).abs() < 0.03);
        // EM never decreases the likelihood.
        for pair in report.log_likelihood_per_iter.windows(2) {
            assert!(pair[1] >= pair[0] - 1e-9, "{pair:?}");
        }
    }

    #[test]
    fn recovers_a_correlated_2d_mixture() {
        let mut rng = Rng::new(9);
        let means = [0.0, 0.0, 6.0, 2.0, -4.0, 5.0];
        let factors = [1.0, 0.0, 0.8, 0.6, 0.5, 0.0, 0.0, 0.5, 1.0, 0.0, -0.9, 0.3];
        let data = sample(&mut rng, 3000, &[0.5, 0.3, 0.2], &means, &factors);
        let config = FitConfig { components: 3, seed: 1, ..FitConfig::default() };
        let (gmm, report) = Gmm::fit(&data, 2, &config).unwrap();
        assert!(report.converged);
        for truth in means.chunks_exact(2) {
            let closest = (0..3)
                .map(|k| {
                    let m = gmm.mean(k).unwrap();
                    (f64::from(m[0]) - truth[0]).hypot(f64::from(m[1]) - truth[1])
                })
                .fold(f64::INFINITY, f64::min);
            assert!(closest < 0.25, "mean {truth:?} missed by {closest}");
        }
        // The first component's covariance is L Lᵀ = [[1, 0.8], [0.8, 1]].
        let k = (0..3).find(|&k| gmm.mean(k).unwrap()[0].abs() < 0.5).unwrap();
        let c = gmm.covariance(k).unwrap();
        assert!((c[1] - 0.8).abs() < 0.08 && (c[0] - 1.0).abs() < 0.1, "{c:?}");
    }

    #[test]
    fn nan_rows_are_skipped_and_counted() {
        let mut rng = Rng::new(2);
        let mut data = sample(&mut rng, 200, &[1.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]);
        data[6] = f32::NAN;
        data[11] = f32::INFINITY;
        let config = FitConfig { components: 2, ..FitConfig::default() };
        let (gmm, report) = Gmm::fit(&data, 2, &config).unwrap();
        assert_eq!((report.rows_used, report.rows_skipped), (198, 2));
        assert!(report.final_log_likelihood.is_finite());
        assert!(gmm.means.iter().chain(&gmm.covariances).all(|v| v.is_finite()));
        let all_nan = [f32::NAN; 4];
        assert_eq!(Gmm::fit(&all_nan, 2, &config).unwrap_err(), GmmError::NoFiniteRows { skipped: 2 });
        assert!(matches!(Gmm::fit(&data[..5], 2, &config), Err(GmmError::RaggedData { .. })));
        assert_eq!(Gmm::fit(&data, 0, &config).unwrap_err(), GmmError::ZeroDimension);
    }

    #[test]
    fn constant_channels_and_duplicate_frames_stay_finite() {
        // Channel 1 is constant and every frame appears ten times: only reg_covar keeps Σ invertible.
        let mut data = Vec::new();
        for i in 0..30 {
            for _ in 0..10 {
                data.extend_from_slice(&[(i % 3) as f32, 0.5, (i % 3) as f32 * 2.0]);
            }
        }
        let config = FitConfig { components: 5, min_frames_per_component: Some(10), ..FitConfig::default() };
        let (gmm, report) = Gmm::fit(&data, 3, &config).unwrap();
        assert!(report.final_log_likelihood.is_finite(), "{report:?}");
        assert!(gmm.means.iter().chain(&gmm.covariances).all(|v| v.is_finite()));
        let mut scratch = gmm.scratch();
        let (k, distance) = gmm.nearest(&[1.0, 0.5, 2.0], &mut scratch).unwrap();
        assert!(k < gmm.components() && distance.is_finite());
        // A single repeated frame: one point, zero variance everywhere.
        let same = [1.0f32, 2.0, 3.0].repeat(40);
        let (gmm, report) = Gmm::fit(&same, 3, &config).unwrap();
        assert!(report.final_log_likelihood.is_finite());
        assert!(gmm.nearest(&[1.0, 2.0, 3.0], &mut gmm.scratch()).unwrap().1 < 1e-2);
    }

    #[test]
    fn short_clip_caps_components_and_shrinks() {
        // 300 frames × 133 channels with low-rank structure, as a 10-s style clip.
        let (n, d, rank) = (300, 133, 8);
        let mut rng = Rng::new(4);
        let mut basis = vec![0.0f32; rank * d];
        rng.fill_normal(&mut basis);
        let mut latent = vec![0.0f32; rank];
        let mut data = Vec::with_capacity(n * d);
        for frame in 0..n {
            rng.fill_normal(&mut latent);
            let phase = frame as f32 * 0.2;
            for j in 0..d {
                let structured: f32 = (0..rank).map(|r| latent[r] * basis[r * d + j]).sum::<f32>() * 0.1;
                data.push(structured + 0.3 * (phase + j as f32).sin() + 0.01 * rng.normal_f32());
            }
        }
        let started = std::time::Instant::now();
        let (gmm, report) = Gmm::fit(&data, d, &FitConfig::default()).unwrap();
        println!(
            "short clip {n}x{d}, K=50 requested: {:?}, {} iterations, {} components",
            started.elapsed(),
            report.iterations,
            report.components_used
        );
        assert!(report.short_clip && report.shrinkage);
        assert_eq!((report.components_used, report.min_frames_per_component), (1, 268));
        assert!(report.final_log_likelihood.is_finite());
        let config = FitConfig { min_frames_per_component: Some(60), ..FitConfig::default() };
        let started = std::time::Instant::now();
        let (gmm5, report) = Gmm::fit(&data, d, &config).unwrap();
        println!(
            "  with min_frames_per_component = 60: {:?}, {} iterations, {} components",
            started.elapsed(),
            report.iterations,
            report.components_used
        );
        assert_eq!(report.components_requested, 50);
        assert!((2..=5).contains(&report.components_used), "{}", report.components_used);
        assert!(report.final_log_likelihood.is_finite());
        let mut scratch = gmm5.scratch();
        let started = std::time::Instant::now();
        let mut checksum = 0usize;
        for frame in data.chunks_exact(d) {
            let (k, distance) = gmm5.nearest(frame, &mut scratch).unwrap();
            assert!(k < gmm5.components() && distance.is_finite());
            checksum += k;
        }
        println!(
            "  nearest over {n} frames at K = {}: {:?} (checksum {checksum})",
            gmm5.components(),
            started.elapsed()
        );
        assert!(gmm.nearest(&data[..d], &mut gmm.scratch()).unwrap().1.is_finite());
    }

    #[test]
    fn json_and_binary_round_trip() {
        let gmm = Gmm::from_params(&two_d_params()).unwrap();
        let from_json = Gmm::from_json(&gmm.to_json()).unwrap();
        assert_eq!(from_json, gmm);
        let from_bytes = Gmm::from_bytes(&gmm.to_bytes()).unwrap();
        assert_eq!(from_bytes, gmm);
        let numpy_style = r#"{"weights_": [1.0], "means_": [[0.5, 1.5]],
            "covariances_": [[[2.0, 0.5], [0.5, 1.0]]]}"#;
        let loaded = Gmm::from_json(numpy_style).unwrap();
        assert_eq!((loaded.components(), loaded.dim()), (1, 2));
        assert_eq!(loaded.covariance(0).unwrap(), &[2.0, 0.5, 0.5, 1.0]);
        assert_eq!(loaded.mean(0).unwrap(), &[0.5, 1.5]);
        assert!(loaded.mean(1).is_none());
    }

    #[test]
    fn invalid_parameters_are_errors() {
        let bad_shape = r#"{"weights": [1.0], "means": [[0.0, 0.0]], "covariances": [[[1.0, 0.0]]]}"#;
        assert!(matches!(Gmm::from_json(bad_shape), Err(GmmError::ShapeMismatch { .. })));
        let not_pd = r#"{"weights": [1.0], "means": [[0.0, 0.0]], "covariances": [[[1.0, 2.0], [2.0, 1.0]]]}"#;
        assert_eq!(Gmm::from_json(not_pd).unwrap_err(), GmmError::NotPositiveDefinite { component: 0 });
        let negative_weight = r#"{"weights": [-1.0], "means": [[0.0]], "covariances": [[[1.0]]]}"#;
        assert_eq!(Gmm::from_json(negative_weight).unwrap_err(), GmmError::InvalidWeights);
        assert!(matches!(Gmm::from_json("{"), Err(GmmError::Json(_))));
        let empty = r#"{"weights": [], "means": [], "covariances": []}"#;
        assert!(Gmm::from_json(empty).is_err());
        let bytes = Gmm::from_params(&two_d_params()).unwrap().to_bytes();
        assert!(Gmm::from_bytes(&bytes[..bytes.len() - 1]).is_err());
        assert!(Gmm::from_bytes(&bytes[..10]).is_err());
        let mut bad_magic = bytes.clone();
        bad_magic[0] = b'X';
        assert!(Gmm::from_bytes(&bad_magic).is_err());
        let zero_config = FitConfig { components: 0, ..FitConfig::default() };
        assert_eq!(Gmm::fit(&[0.0; 4], 2, &zero_config).unwrap_err(), GmmError::NoComponents);
    }
}
