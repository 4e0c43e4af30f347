//! MAP adaptation of the walk mixture to a style clip (supplementary C: "fitted on a style clip, the same
//! mixture restyles the motion"), as speaker recognition adapts a universal background model (Reynolds, Quatieri
//! & Dunn 2000, "Speaker verification using adapted Gaussian mixture models", §3.1, eq. 11–14).
//!
//! One E-step of the clip under the current mixture gives, per component, the soft frame count
//! `n_k = Σ_t γ_tk` and the clip's moments `E_k[x] = Σ_t γ_tk x_t / n_k`, `E_k[xxᵀ]`. Each component then moves
//! toward the clip by the adaptation coefficient `α_k = n_k / (n_k + r)` (`r` the relevance factor):
//! `μ̂_k = α_k E_k[x] + (1 − α_k) μ_k`, `ŵ_k ∝ α_k n_k / n + (1 − α_k) w_k`, and optionally
//! `Σ̂_k = α_k E_k[xxᵀ] + (1 − α_k)(Σ_k + μ_k μ_kᵀ) − μ̂_k μ̂_kᵀ`. Iterating re-runs the E-step under the adapted
//! mixture, the prior staying the walk mixture (MAP-EM).
//!
//! A 10-s clip (300 frames) cannot estimate 50 full 133-d covariances, but it moves every component it visits
//! by as much as it supports, and the walk's covariances (its shape of natural variation) stay. Components the
//! clip never visits are plain walking poses: [`AdaptConfig::min_frames_kept`] drops them, so that the style
//! reference pulls only toward poses the clip shows.
//!
//! The E-step runs on the stored precision factors with the nearest-component search's exact cut
//! (`search.rs`): a component whose log-density is more than [`NEGLIGIBLE_NATS`] below the frame's best so far
//! is abandoned as soon as its partial distance says so; its responsibility (< e⁻³⁰) is left out.
//!
//! With [`AdaptConfig::assign_channels`], the responsibilities come from the mixture's marginal over those
//! channels only (each component's `N(μ_S, Σ_SS)`), while the M-step still moves all channels. A style clip
//! differs from walking most in the upper body, so on all channels a whole gait cycle lands on the few
//! components nearest its posture and their means average the cycle away; on the legs alone each frame goes to
//! the walk components of its gait phase, and each moves to the clip's pose at that phase.

use serde::Serialize;

use super::marginal::project;
use super::{Gmm, GmmError, GmmParams};

/// Reynolds et al.'s relevance factor, r = 16 frames.
pub const DEFAULT_RELEVANCE_FACTOR: f64 = 16.0;
/// With [`AdaptConfig::assign_channels`], the passes on all channels that only report (the clip's distance and
/// log-likelihoods) read at most about this many of the E-step's rows, evenly strided.
pub const REPORT_ROWS: usize = 50;
/// Responsibilities below `e^-NEGLIGIBLE_NATS` of a frame's largest are left out of the statistics.
pub const NEGLIGIBLE_NATS: f64 = 30.0;

#[derive(Clone, Debug, PartialEq)]
pub struct AdaptConfig {
    /// `r` in `α_k = n_k / (n_k + r)`, in frames: how much clip a component needs to move halfway.
    pub relevance_factor: f64,
    pub adapt_weights: bool,
    pub adapt_covariances: bool,
    /// Components with a soft frame count below this are dropped from the result (0 keeps all K).
    pub min_frames_kept: f64,
    /// E-step/M-step rounds (1 is Reynolds' single adaptation step).
    pub iterations: usize,
    /// Added to adapted covariance diagonals.
    pub reg_covar: f64,
    /// Temper the E-step by the clip's distance to the prior (see [`AdaptReport::temperature`]).
    pub temper: bool,
    /// The E-step reads at most about this many rows, evenly strided, each counted for the rows it stands for.
    pub max_rows: usize,
    /// Channels whose marginal decides the responsibilities (None: all channels); see the module docs.
    pub assign_channels: Option<&'static [usize]>,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            relevance_factor: DEFAULT_RELEVANCE_FACTOR,
            adapt_weights: true,
            adapt_covariances: false,
            min_frames_kept: 0.0,
            iterations: 1,
            reg_covar: 1e-6,
            temper: false,
            max_rows: usize::MAX,
            assign_channels: None,
        }
    }
}

/// What an adaptation did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AdaptReport {
    pub rows_used: usize,
    /// Rows skipped because they held NaN or infinity.
    pub rows_skipped: usize,
    /// The E-step read every `row_stride`-th row ([`AdaptConfig::max_rows`]).
    pub row_stride: usize,
    pub components_prior: usize,
    /// Components in the returned mixture.
    pub components_kept: usize,
    /// `exp(−Σ_k p_k ln p_k)` with `p_k = n_k / n`: how many components the clip spreads over (the perplexity of
    /// its soft assignment in the last E-step).
    pub effective_components: f64,
    /// Frame-weighted mean of `α_k`: how far, on average, the components a frame belongs to moved to the clip.
    pub mean_adaptation: f64,
    /// Mean per-frame log-likelihood of the clip under the prior, and under the returned mixture (on all
    /// channels; with an assignment on some, over at most [`REPORT_ROWS`] evenly strided frames, as the next).
    pub prior_log_likelihood: f64,
    pub final_log_likelihood: f64,
    /// Median over frames of the squared Mahalanobis distance to the frame's most responsible prior component,
    /// divided by the dimension (≈ 1 for data like the prior's own): how far from walking the clip is.
    pub median_distance_sq_per_dim: f64,
    pub iterations: usize,
    /// `T`: the E-step's responsibilities are `softmax_k(ln w_k + ln N_k − D²_k / 2T)`, i.e. every prior
    /// covariance is widened by `T = max(1, median_distance_sq_per_dim)`. A clip from another capture sits
    /// tens of standard deviations from every tight walk component, so untempered responsibilities are
    /// winner-take-all and a gait cycle lands on 3–5 components; widened to the clip's own distance, each frame
    /// is shared among the components near it and the cycle spreads over many (the nearest-component rule of
    /// the feedback does not change under a common scale).
    pub temperature: f64,
    /// Per component of the result: its index in the prior, `n_k` and `α_k`.
    pub kept: Vec<KeptComponent>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KeptComponent {
    pub prior_index: usize,
    pub frames: f64,
    pub adaptation: f64,
}

/// Sufficient statistics of one E-step, per component of the mixture that ran it.
struct Statistics {
    counts: Vec<f64>,
    /// `Σ_t γ_tk x_t`, `[K, d]`.
    sums: Vec<f64>,
    /// `Σ_t γ_tk x_t x_tᵀ`, `[K, d, d]`, lower triangle (only with covariance adaptation).
    second: Vec<f64>,
    mean_log_likelihood: f64,
    median_distance_sq: f64,
}

impl Statistics {
    /// The statistics of the components `kept` only, in that order.
    fn select(&self, kept: &[usize], d: usize) -> Statistics {
        let dd = d * d;
        Statistics {
            counts: kept.iter().map(|&c| self.counts[c]).collect(),
            sums: kept.iter().flat_map(|&c| self.sums[c * d..(c + 1) * d].iter().copied()).collect(),
            second: if self.second.is_empty() {
                Vec::new()
            } else {
                kept.iter().flat_map(|&c| self.second[c * dd..(c + 1) * dd].iter().copied()).collect()
            },
            mean_log_likelihood: self.mean_log_likelihood,
            median_distance_sq: self.median_distance_sq,
        }
    }
}

/// One E-step of `rows` (finite, row-major, `dim` wide), each row counted `weight` times: the responsibilities
/// come from `assigner` on `assign_rows` (the same rows, in the assigner's channels: `rows` itself or its
/// projection on a marginal), the moments from `rows`. With `accumulate` off only the log-likelihood is
/// computed.
#[allow(clippy::too_many_arguments)]
fn statistics(
    assigner: &Gmm,
    assign_rows: &[f32],
    rows: &[f32],
    dim: usize,
    weight: f64,
    second_moments: bool,
    accumulate: bool,
    temperature: f64,
) -> Statistics {
    let (k, query_dim, d) = (assigner.components(), assigner.dim, dim);
    let n = rows.len() / d;
    let mut stats = Statistics {
        counts: vec![0.0; k],
        sums: if accumulate { vec![0.0; k * d] } else { Vec::new() },
        second: if accumulate && second_moments { vec![0.0; k * d * d] } else { Vec::new() },
        mean_log_likelihood: 0.0,
        median_distance_sq: f64::NAN,
    };
    let mut scratch = assigner.scratch();
    let mut terms = vec![f64::NEG_INFINITY; k];
    let mut distances = Vec::with_capacity(n);
    let offset = |c: usize| assigner.log_weights[c] + assigner.log_normalisers[c];
    let mut first = 0;
    let mut total = 0.0;
    for (query, x) in assign_rows.chunks_exact(query_dim).zip(rows.chunks_exact(d)) {
        // Rows were checked finite and the width matches, so the query cannot fail.
        let Ok((ordered, centred)) = assigner.check_input(query, &mut scratch) else { continue };
        let first_sq = f64::from(assigner.mahalanobis_sq_unchecked(first, ordered, centred));
        let mut best = (first, offset(first) - 0.5 * first_sq / temperature, first_sq);
        terms.fill(f64::NEG_INFINITY);
        terms[first] = best.1;
        for c in (0..k).filter(|&c| c != first) {
            // Component c is negligible once its squared distance passes this.
            let bound = 2.0 * temperature * (offset(c) - best.1 + NEGLIGIBLE_NATS);
            if bound <= 0.0 {
                continue;
            }
            if let Some(distance_sq) = assigner.mahalanobis_sq_bounded(c, ordered, centred, bound as f32, false) {
                let term = offset(c) - 0.5 * f64::from(distance_sq) / temperature;
                terms[c] = term;
                if term > best.1 {
                    best = (c, term, f64::from(distance_sq));
                }
            }
        }
        first = best.0;
        distances.push(best.2);
        let log_sum = best.1 + terms.iter().map(|&t| (t - best.1).exp()).sum::<f64>().ln();
        total += log_sum;
        if !accumulate {
            continue;
        }
        for (c, &term) in terms.iter().enumerate() {
            if term < best.1 - NEGLIGIBLE_NATS {
                continue;
            }
            let g = weight * (term - log_sum).exp();
            stats.counts[c] += g;
            for (s, &xi) in stats.sums[c * d..(c + 1) * d].iter_mut().zip(x) {
                *s += g * f64::from(xi);
            }
            if second_moments {
                let block = &mut stats.second[c * d * d..(c + 1) * d * d];
                for (a, row) in block.chunks_exact_mut(d).enumerate() {
                    let scale = g * f64::from(x[a]);
                    for (dst, &xb) in row[..=a].iter_mut().zip(&x[..=a]) {
                        *dst += scale * f64::from(xb);
                    }
                }
            }
        }
    }
    stats.mean_log_likelihood = total / n as f64;
    distances.sort_by(f64::total_cmp);
    stats.median_distance_sq = distances.get(n / 2).copied().unwrap_or(f64::NAN);
    stats
}

/// `exp(−Σ p ln p)` of soft counts.
fn perplexity(counts: &[f64]) -> f64 {
    let total: f64 = counts.iter().sum();
    let entropy: f64 = counts
        .iter()
        .filter(|&&c| c > 0.0)
        .map(|&c| {
            let p = c / total;
            -p * p.ln()
        })
        .sum();
    entropy.exp()
}

impl Gmm {
    /// MAP-adapts this mixture (the prior) to row-major `data` `[n, dim]`; see the module docs. Rows with NaN or
    /// infinity are skipped and counted.
    pub fn adapt(&self, data: &[f32], config: &AdaptConfig) -> Result<(Gmm, AdaptReport), GmmError> {
        if !(config.relevance_factor >= 0.0 && config.relevance_factor.is_finite()) {
            return Err(GmmError::InvalidConfig("relevance factor must be finite and non-negative"));
        }
        if config.iterations == 0 {
            return Err(GmmError::InvalidConfig("iterations must be at least 1"));
        }
        if !(config.min_frames_kept >= 0.0 && config.min_frames_kept.is_finite()) {
            return Err(GmmError::InvalidConfig("min_frames_kept must be finite and non-negative"));
        }
        let d = self.dim;
        if data.len() % d != 0 {
            return Err(GmmError::RaggedData { len: data.len(), dim: d });
        }
        let mut rows = Vec::with_capacity(data.len());
        let mut skipped = 0;
        for row in data.chunks_exact(d) {
            if row.iter().all(|v| v.is_finite()) {
                rows.extend_from_slice(row);
            } else {
                skipped += 1;
            }
        }
        if rows.is_empty() {
            return Err(GmmError::NoFiniteRows { skipped });
        }
        let n = rows.len() / d;
        // Frames 33 ms apart are near duplicates: the E-step reads every `stride`-th and counts it `stride` times.
        let stride = n.div_ceil(config.max_rows.max(1)).max(1);
        let used: Vec<f32> = rows.chunks_exact(d).step_by(stride).flatten().copied().collect();
        let weight = n as f64 / (used.len() / d) as f64;
        let all: Vec<usize> = (0..self.components()).collect();
        let channels = config.assign_channels;
        if channels.is_some_and(|c| c.is_empty() || c.iter().any(|&i| i >= d)) {
            return Err(GmmError::InvalidConfig("assignment channels must be non-empty and within the dimension"));
        }
        let assign_rows = channels.map(|c| project(&used, d, c));
        let prior_marginal = channels.map(|c| self.marginal(c)).transpose()?;
        // One E-step of the clip under the prior adapted to `stats` (None: the prior itself), on the marginal
        // over the assignment channels when there are some. With the covariances kept, the marginal of the
        // adapted mixture is the prior's marginal with the adapted weights and means: no factorisation.
        let e_step = |stats: Option<&Statistics>, temperature: f64| -> Result<Statistics, GmmError> {
            let (Some(marginal), Some(c), Some(projected)) = (&prior_marginal, channels, &assign_rows) else {
                let adapted = match stats {
                    Some(stats) => self.map_step(stats, &all, n, config)?,
                    None => self.clone(),
                };
                return Ok(statistics(&adapted, &used, &used, d, weight, config.adapt_covariances, true, temperature));
            };
            let assigner = match stats {
                None => marginal.clone(),
                Some(stats) if !config.adapt_covariances => {
                    let (weights, means) = self.map_weights_and_means(stats, &all, n, config);
                    let means: Vec<f64> = means.chunks_exact(d).flat_map(|m| c.iter().map(move |&i| m[i])).collect();
                    marginal.with_components(&all, &weights, &means)
                }
                Some(stats) => self.map_step(stats, &all, n, config)?.marginal(c)?,
            };
            Ok(statistics(&assigner, projected, &used, d, weight, config.adapt_covariances, true, temperature))
        };
        // The untempered pass on all channels measures the clip's distance (the fall-back's test) and its
        // likelihood; tempering reruns the E-step at the assignment's own scale.
        // With an assignment on some channels the full-channel passes only report: fewer rows do.
        let report_stride = if channels.is_some() { (used.len() / d).div_ceil(REPORT_ROWS).max(1) } else { 1 };
        let report_rows: Vec<f32> = used.chunks_exact(d).step_by(report_stride).flatten().copied().collect();
        let full = if channels.is_some() {
            statistics(self, &report_rows, &report_rows, d, weight, false, false, 1.0)
        } else {
            statistics(self, &used, &used, d, weight, config.adapt_covariances, true, 1.0)
        };
        let prior_log_likelihood = full.mean_log_likelihood;
        let median_distance_sq = full.median_distance_sq;
        let mut stats = if channels.is_some() { e_step(None, 1.0)? } else { full };
        let assign_dim = channels.map_or(d, <[usize]>::len);
        let temperature = if config.temper { (stats.median_distance_sq / assign_dim as f64).max(1.0) } else { 1.0 };
        if temperature > 1.0 {
            stats = e_step(None, temperature)?;
        }
        for _ in 1..config.iterations {
            stats = e_step(Some(&stats), temperature)?;
        }
        let adapted = self.map_step(&stats, &all, n, config)?;
        // Components the clip does not visit are plain walking poses: dropped.
        let mut kept: Vec<usize> = all.iter().copied().filter(|&c| stats.counts[c] >= config.min_frames_kept).collect();
        if kept.is_empty() {
            // Keep at least the component the clip uses most.
            let best = (0..self.components()).max_by(|&a, &b| stats.counts[a].total_cmp(&stats.counts[b]));
            kept.extend(best);
        }
        let stats = stats.select(&kept, d);
        let result = if kept.len() == all.len() { adapted } else { self.map_step(&stats, &kept, n, config)? };
        let effective_components = perplexity(&stats.counts);
        let final_log_likelihood =
            statistics(&result, &report_rows, &report_rows, d, weight, false, false, 1.0).mean_log_likelihood;
        let alpha = |count: f64| count / (count + config.relevance_factor).max(f64::MIN_POSITIVE);
        let total: f64 = stats.counts.iter().sum();
        let report = AdaptReport {
            rows_used: n,
            rows_skipped: skipped,
            row_stride: stride,
            components_prior: self.components(),
            components_kept: result.components(),
            effective_components,
            mean_adaptation: stats.counts.iter().map(|&c| c * alpha(c)).sum::<f64>() / total,
            prior_log_likelihood,
            final_log_likelihood,
            median_distance_sq_per_dim: median_distance_sq / d as f64,
            iterations: config.iterations,
            temperature,
            kept: kept
                .iter()
                .zip(&stats.counts)
                .map(|(&c, &count)| KeptComponent { prior_index: c, frames: count, adaptation: alpha(count) })
                .collect(),
        };
        Ok((result, report))
    }

    /// Eq. 11–12 of the MAP update: the adapted weights and means of the components `kept`.
    fn map_weights_and_means(
        &self,
        stats: &Statistics,
        kept: &[usize],
        n: usize,
        config: &AdaptConfig,
    ) -> (Vec<f64>, Vec<f64>) {
        let d = self.dim;
        let r = config.relevance_factor;
        let mut weights = Vec::with_capacity(kept.len());
        let mut means = Vec::with_capacity(kept.len() * d);
        for (i, &c) in kept.iter().enumerate() {
            let count = stats.counts[i];
            let alpha = if count > 0.0 { count / (count + r) } else { 0.0 };
            let prior_weight = f64::from(self.weights[c]);
            weights.push(if config.adapt_weights {
                alpha * count / n as f64 + (1.0 - alpha) * prior_weight
            } else {
                prior_weight
            });
            for j in 0..d {
                let prior_mean = f64::from(self.means[c * d + j]);
                let clip_mean = if count > 0.0 { stats.sums[i * d + j] / count } else { prior_mean };
                means.push(alpha * clip_mean + (1.0 - alpha) * prior_mean);
            }
        }
        if weights.iter().sum::<f64>() <= 0.0 {
            // Every kept component has zero prior weight and no frames: fall back to equal weights.
            weights.fill(1.0);
        }
        (weights, means)
    }

    /// The MAP update of the components `kept` of this (prior) mixture from `stats` (whose component `i` is
    /// prior component `kept[i]`).
    fn map_step(&self, stats: &Statistics, kept: &[usize], n: usize, config: &AdaptConfig) -> Result<Gmm, GmmError> {
        let d = self.dim;
        let r = config.relevance_factor;
        let (weights, means) = self.map_weights_and_means(stats, kept, n, config);
        if !config.adapt_covariances {
            return Ok(self.with_components(kept, &weights, &means));
        }
        let mut covariances = Vec::with_capacity(kept.len() * d * d);
        for (i, &c) in kept.iter().enumerate() {
            let count = stats.counts[i];
            let alpha = if count > 0.0 { count / (count + r) } else { 0.0 };
            let prior_mean = &self.means[c * d..(c + 1) * d];
            let mean = &means[i * d..(i + 1) * d];
            let prior_covariance = &self.covariances[c * d * d..(c + 1) * d * d];
            for a in 0..d {
                for b in 0..d {
                    let (hi, lo) = if b <= a { (a, b) } else { (b, a) };
                    let clip = if count > 0.0 { stats.second[i * d * d + hi * d + lo] / count } else { 0.0 };
                    let prior =
                        f64::from(prior_covariance[a * d + b]) + f64::from(prior_mean[a]) * f64::from(prior_mean[b]);
                    let mut value = alpha * clip + (1.0 - alpha) * prior - mean[a] * mean[b];
                    if a == b {
                        value += config.reg_covar;
                    }
                    covariances.push(value);
                }
            }
        }
        Gmm::from_params(&GmmParams { dim: d, weights, means, covariances })
    }

    /// The components `kept` with new weights (renormalised) and means, their covariances and cached factors
    /// unchanged: no factorisation.
    fn with_components(&self, kept: &[usize], weights: &[f64], means: &[f64]) -> Gmm {
        let d = self.dim;
        let size = self.precision_factors.len() / self.components();
        let sum: f64 = weights.iter().sum();
        let mut gmm = Gmm {
            dim: d,
            weights: weights.iter().map(|&w| (w / sum) as f32).collect(),
            log_weights: weights.iter().map(|&w| (w / sum).ln()).collect(),
            means: means.iter().map(|&m| m as f32).collect(),
            covariances: Vec::with_capacity(kept.len() * d * d),
            precision_factors: Vec::with_capacity(kept.len() * size),
            order: self.order.clone(),
            ordered_means: vec![0.0; kept.len() * d],
            log_normalisers: kept.iter().map(|&c| self.log_normalisers[c]).collect(),
            selection: None,
        };
        for (i, &c) in kept.iter().enumerate() {
            gmm.covariances.extend_from_slice(&self.covariances[c * d * d..(c + 1) * d * d]);
            gmm.precision_factors.extend_from_slice(&self.precision_factors[c * size..(c + 1) * size]);
            for (a, &j) in gmm.order.iter().enumerate() {
                gmm.ordered_means[i * d + a] = gmm.means[i * d + j];
            }
        }
        gmm
    }
}
