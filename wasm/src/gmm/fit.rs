//! Fitting the pose prior (supplementary §C): EM after k-means++ seeding, the same updates as scikit-learn's
//! `GaussianMixture(covariance_type='full')` (`reg_covar` added to every covariance diagonal, convergence when the
//! mean per-sample log-likelihood changes by less than `tol`), computed in `f64`.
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

use serde::Serialize;

use super::linalg::{cholesky, dot_f64, squared_distance};
use super::{Gmm, GmmError, GmmParams, LN_2PI};
use crate::rng::Rng;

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

/// When to shrink covariances toward their diagonal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shrinkage {
    /// Only when the short-clip cap is active (`n < K · min_frames_per_component`).
    Auto,
    Always,
    /// Diagonal covariances: every off-diagonal term dropped (`λ_k = 1`), so a component needs only a few frames.
    Diagonal,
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

impl Gmm {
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
            Shrinkage::Always | Shrinkage::Diagonal => true,
            Shrinkage::Never => false,
        };
        let mut em = Em::new(&rows, dim, components, config.reg_covar, shrink);
        em.diagonal = config.shrinkage == Shrinkage::Diagonal;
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
        let shrink = matches!(config.shrinkage, Shrinkage::Always | Shrinkage::Diagonal);
        let mut em = Em::new(&rows, dim, components, config.reg_covar, shrink);
        em.diagonal = config.shrinkage == Shrinkage::Diagonal;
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
    /// Off-diagonal covariance terms are dropped altogether ([`Shrinkage::Diagonal`]).
    diagonal: bool,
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
            diagonal: false,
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
            let keep_off_diagonal = if self.diagonal {
                0.0
            } else if self.shrink {
                1.0 - d as f64 / (d as f64 + count)
            } else {
                1.0
            };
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
