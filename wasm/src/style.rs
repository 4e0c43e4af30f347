//! Style capture (supplementary C, "fitted on a style clip, the same mixture restyles the motion"; D.5): a
//! Gaussian mixture over the RGF features of a clip segment, to swap in as the feedback reference.

use crate::features::{self, RGF_DIM};
use crate::gmm::{FitConfig, FitReport, Gmm, GmmError};
use crate::motion::Motion;

#[derive(Debug, thiserror::Error)]
pub enum StyleError {
    #[error("the style segment is empty: pick at least two frames")]
    EmptySegment,
    #[error("the clip is not on the canonical rig (retarget it first)")]
    NotCanonical,
    #[error("{0}")]
    Fit(#[from] GmmError),
}

/// Fits a style mixture (K requested; fewer on short clips, see the report) on frames `[start, end)` of a
/// canonical-rig motion at 30 fps, on the canonical proportions, re-grounded, exactly as the dataset is.
pub fn fit(motion: &Motion, start: usize, end: usize, k: usize, seed: u64) -> Result<(Gmm, FitReport), StyleError> {
    if motion.joint_count() != crate::skeleton::JOINT_COUNT {
        return Err(StyleError::NotCanonical);
    }
    let motion = crate::import::reground(crate::retarget::with_canonical_proportions(motion));
    let end = end.min(motion.frame_count);
    if end <= start + 1 {
        return Err(StyleError::EmptySegment);
    }
    let states = features::states_from_motion(&motion.slice(start, end));
    let mut data = Vec::with_capacity(states.len() * RGF_DIM);
    for s in &states {
        data.extend_from_slice(&s.pose[..RGF_DIM]);
    }
    let config = FitConfig { components: k.clamp(1, 100), seed, ..FitConfig::default() };
    Ok(Gmm::fit(&data, RGF_DIM, &config)?)
}
