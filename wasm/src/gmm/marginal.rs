//! A mixture's marginal over some of its channels (supplementary §C's pose prior, read on part of the pose):
//! per component `N(μ_S, Σ_SS)`, itself a [`Gmm`]. The MAP adaptation assigns a style clip's frames to
//! components on the legs alone (`adapt.rs`), and a style mixture picks the component to pull toward the same
//! way ([`Gmm::nearest`] with a selection), so a frame is matched by its gait phase and pulled toward the
//! style's whole pose at that phase.

use super::{Gmm, GmmError, GmmParams};

/// The channels [`Gmm::nearest`] chooses on, and the mixture's marginal over them.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Selection {
    pub(super) channels: Vec<usize>,
    pub(super) marginal: Gmm,
}

impl Gmm {
    /// The marginal mixture over `channels` (in that order): the same weights, `μ_S` and `Σ_SS` per component.
    pub fn marginal(&self, channels: &[usize]) -> Result<Gmm, GmmError> {
        let (k, d, s) = (self.components(), self.dim, channels.len());
        if s == 0 || channels.iter().any(|&c| c >= d) {
            return Err(GmmError::InvalidConfig("marginal channels must be non-empty and within the dimension"));
        }
        let mut params = GmmParams {
            dim: s,
            weights: self.weights.iter().map(|&w| f64::from(w)).collect(),
            means: Vec::with_capacity(k * s),
            covariances: Vec::with_capacity(k * s * s),
        };
        for c in 0..k {
            let covariance = &self.covariances[c * d * d..(c + 1) * d * d];
            params.means.extend(channels.iter().map(|&i| f64::from(self.means[c * d + i])));
            for &i in channels {
                params.covariances.extend(channels.iter().map(|&j| f64::from(covariance[i * d + j])));
            }
        }
        Gmm::from_params(&params)
    }
}

/// `rows` (`dim` wide) cut down to `channels`, row by row.
pub(super) fn project(rows: &[f32], dim: usize, channels: &[usize]) -> Vec<f32> {
    rows.chunks_exact(dim).flat_map(|row| channels.iter().map(move |&c| row[c])).collect()
}
