//! The per-frame queries of the pose prior (supplementary §C, Algorithm 1, line 8): Mahalanobis distances, the
//! nearest component by exact branch and bound, log-densities; over the packed precision factors, allocating
//! nothing.

use super::{check_len, Gmm, GmmError};

/// Per-call scratch for evaluation, so the per-frame queries allocate nothing. Make one with [`Gmm::scratch`].
#[derive(Clone, Debug, Default)]
pub struct GmmScratch {
    /// The query in the factors' feature order (gathered once per query, not once per component).
    ordered: Vec<f32>,
    centred: Vec<f32>,
    /// The last answer of [`Gmm::nearest`], tried first next time: consecutive frames mostly share a component.
    last_nearest: usize,
    /// The query on the selection channels, and the marginal's scratch (mixtures with a selection).
    selected: Vec<f32>,
    marginal: Option<Box<GmmScratch>>,
}

impl Gmm {
    /// Scratch sized for this model; reuse it for every query.
    pub fn scratch(&self) -> GmmScratch {
        GmmScratch {
            ordered: vec![0.0; self.dim],
            centred: vec![0.0; self.dim],
            last_nearest: 0,
            selected: vec![0.0; self.selection_channels().map_or(0, <[usize]>::len)],
            marginal: self.selection.as_ref().map(|s| Box::new(s.marginal.scratch())),
        }
    }

    /// Checks `features` and returns them in the factors' order, with the buffer the distances centre into.
    pub(super) fn check_input<'s>(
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
    pub(super) fn mahalanobis_sq_unchecked(&self, k: usize, ordered: &[f32], centred: &mut [f32]) -> f32 {
        self.mahalanobis_sq_bounded(k, ordered, centred, f32::INFINITY, false).unwrap_or(f32::INFINITY)
    }

    /// As [`Self::mahalanobis_sq_unchecked`], but `None` as soon as the running sum passes `bound` (or reaches
    /// it, with `stop_at_bound`). The sum of squares only grows row by row (rounding is monotone too), so an
    /// abandoned component's full distance would have passed the bound as well: the cut is exact.
    /// `ordered` is the query in the factors' feature order ([`Self::check_input`]).
    pub(super) fn mahalanobis_sq_bounded(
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
    /// the lower index. Allocates nothing. A mixture with a selection ([`Gmm::with_selection`]) measures the
    /// distance on its marginal over those channels.
    ///
    /// Exact branch and bound: the last answer (kept in `scratch`) is measured first, and every other
    /// component is abandoned as soon as its partial sum of squared rows exceeds the best distance so far.
    /// Rows of the triangular factor grow in length, so a component cut at row `j` costs `j²/2` instead of
    /// `d²/2`; the result is bit-identical to measuring every component in full.
    pub fn nearest(&self, features: &[f32], scratch: &mut GmmScratch) -> Result<(usize, f32), GmmError> {
        if let Some(selection) = &self.selection {
            check_len("features", self.dim, features.len())?;
            if features.iter().any(|v| !v.is_finite()) {
                return Err(GmmError::NonFiniteInput);
            }
            let GmmScratch { selected, marginal, .. } = scratch;
            // No-ops after the first call with a scratch from `scratch()`.
            selected.resize(selection.channels.len(), 0.0);
            let marginal = marginal.get_or_insert_with(|| Box::new(selection.marginal.scratch()));
            for (dst, &c) in selected.iter_mut().zip(&selection.channels) {
                *dst = features[c];
            }
            return selection.marginal.nearest(selected, marginal);
        }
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

    /// The squared Mahalanobis distance to every component, into `out` (one per component): the input is
    /// checked and ordered once for all of them. Allocates nothing.
    pub fn distances_sq(&self, features: &[f32], out: &mut [f32], scratch: &mut GmmScratch) -> Result<(), GmmError> {
        check_len("distances", self.components(), out.len())?;
        let (ordered, centred) = self.check_input(features, scratch)?;
        for (k, d) in out.iter_mut().enumerate() {
            *d = self.mahalanobis_sq_unchecked(k, ordered, centred);
        }
        Ok(())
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
}

/// Rows per panel of the stored precision factors: two 128-bit lanes of `f32`.
pub(super) const PANEL_ROWS: usize = 8;

pub(super) const fn panel_count(d: usize) -> usize {
    d.div_ceil(PANEL_ROWS)
}

/// Columns of panel `b`: the triangle's rows `8b..8b + 8` end at the diagonal.
pub(super) const fn panel_columns(d: usize, b: usize) -> usize {
    if (b + 1) * PANEL_ROWS < d {
        (b + 1) * PANEL_ROWS
    } else {
        d
    }
}

/// Start of panel `b` in one component's packed factor; `panel_offset(d, panel_count(d))` is the size of one
/// component.
pub(super) const fn panel_offset(d: usize, b: usize) -> usize {
    let mut total = 0;
    let mut p = 0;
    while p < b {
        total += panel_columns(d, p) * PANEL_ROWS;
        p += 1;
    }
    total
}
