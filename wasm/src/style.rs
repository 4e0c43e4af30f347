//! Style capture (supplementary C, "fitted on a style clip, the same mixture restyles the motion"; D.5): a
//! Gaussian mixture over the RGF features of a clip segment, to swap in as the feedback reference.
//!
//! The default ([`Method::Adapt`]) MAP-adapts the shipped walk mixture to the clip (`gmm/adapt.rs`, Reynolds et
//! al. 2000), so a 10-s clip moves every walk component it visits and keeps the walk's covariances. A clip far
//! from walking (its frames' median squared distance to the walk mixture above
//! [`StyleOptions::max_distance_sq_per_dim`] per dimension) falls back to a mixture with diagonal covariances
//! fitted from scratch ([`Method::Diagonal`]), which needs only a few frames per component. [`Method::ShortClip`]
//! is the plain full-covariance EM with the short-clip rule of `gmm/fit.rs`, kept for comparison.

use serde::Serialize;

use crate::features::{self, quat_from_rot6d_in_place, POSE_ROT6D, RGF_DIM, ROT6D};
use crate::gmm::{AdaptConfig, AdaptReport, FitConfig, FitReport, Gmm, GmmError, GmmScratch, Shrinkage};
use crate::motion::Motion;
use crate::skeleton::{CanonicalJoint, JOINT_COUNT, JOINT_NAMES};

#[derive(Debug, thiserror::Error)]
pub enum StyleError {
    #[error("the style segment is empty: pick at least two frames")]
    EmptySegment,
    #[error("the clip is not on the canonical rig (retarget it first)")]
    NotCanonical,
    #[error("{0}")]
    Fit(#[from] GmmError),
}

/// How the style mixture is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// MAP adaptation of the walk mixture, with the diagonal fit as the fall-back for clips far from walking.
    Adapt,
    /// EM from scratch with diagonal covariances, K capped at one component per
    /// [`StyleOptions::diagonal_frames_per_component`] frames.
    Diagonal,
    /// EM from scratch with full covariances and the short-clip rule (one component below ~270 frames each).
    ShortClip,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Adapt => "adapt",
            Method::Diagonal => "diagonal",
            Method::ShortClip => "short-clip",
        }
    }
}

/// Frames per component of the diagonal fit: 133 variances and a mean need far fewer than full covariances.
pub const DIAGONAL_FRAMES_PER_COMPONENT: usize = 10;
/// A walk-mixture channel with at most this variance in every component is held constant (`fit_features`): the
/// fit's covariance floor (1e-6) and rounding.
pub const HELD_VARIANCE: f32 = 2e-6;
/// The diagonal fit reads at most about this many of a clip's frames, evenly strided.
pub const DIAGONAL_MAX_FRAMES: usize = 1500;
/// Above this median squared Mahalanobis distance per dimension to the walk mixture, a clip is "far from
/// walking" and the adaptation falls back to the diagonal fit. Measured (`comet generate --style`): the walk
/// mixture is tight, so even walks of other captures lie far from it (Bandai-Namco dataset-1 walks 35–300,
/// 100STYLE 80–150, CMU walks 28–52), and runs no farther (Bandai-Namco runs and dashes 108–250); clips far
/// outside all of these (a CMU 13_10 clip: 1561) fall back.
pub const DEFAULT_MAX_DISTANCE_SQ_PER_DIM: f64 = 500.0;
/// The adaptation the page and the style benchmark use (measured in `docs/results.md`): frames assigned to
/// components by gait phase ([`GAIT_CHANNELS`]), `r` = 1 frame, three MAP-EM rounds, weights and means adapted,
/// covariances kept, components the clip does not visit (under one frame) dropped, the E-step on at most 150
/// evenly strided frames.
pub fn default_adapt_config() -> AdaptConfig {
    AdaptConfig {
        relevance_factor: 1.0,
        min_frames_kept: 1.0,
        iterations: 3,
        max_rows: 150,
        assign_channels: Some(&GAIT_CHANNELS),
        ..AdaptConfig::default()
    }
}

/// The legs whose rotations say where in the gait cycle a frame is (the toes' rotations are constant channels
/// of the model: FORMAT.md).
const GAIT_JOINTS: [CanonicalJoint; 6] = [
    CanonicalJoint::LeftHip,
    CanonicalJoint::RightHip,
    CanonicalJoint::LeftKnee,
    CanonicalJoint::RightKnee,
    CanonicalJoint::LeftAnkle,
    CanonicalJoint::RightAnkle,
];

/// The RGF feature channels of [`GAIT_JOINTS`]' 6D rotations (`f[1 + 6j .. 7 + 6j]`, FORMAT.md): the
/// adaptation assigns a clip's frames to the walk's components on these alone, by gait phase
/// (`gmm/adapt.rs`).
pub static GAIT_CHANNELS: [usize; 6 * GAIT_JOINTS.len()] = gait_channels();

const fn gait_channels() -> [usize; 6 * GAIT_JOINTS.len()] {
    let mut out = [0; 6 * GAIT_JOINTS.len()];
    let mut j = 0;
    while j < GAIT_JOINTS.len() {
        let mut c = 0;
        while c < 6 {
            out[6 * j + c] = 1 + 6 * GAIT_JOINTS[j] as usize + c;
            c += 1;
        }
        j += 1;
    }
    out
}

#[derive(Clone, Debug, PartialEq)]
pub struct StyleOptions {
    pub method: Method,
    /// K of the fits from scratch (the adaptation keeps the prior's K, less the components the clip skips).
    pub components: usize,
    pub seed: u64,
    pub adapt: AdaptConfig,
    pub max_distance_sq_per_dim: f64,
    pub diagonal_frames_per_component: usize,
}

impl Default for StyleOptions {
    fn default() -> Self {
        StyleOptions {
            method: Method::Adapt,
            components: 50,
            seed: 0,
            adapt: default_adapt_config(),
            max_distance_sq_per_dim: DEFAULT_MAX_DISTANCE_SQ_PER_DIM,
            diagonal_frames_per_component: DIAGONAL_FRAMES_PER_COMPONENT,
        }
    }
}

/// A joint whose pulled-toward rotation the fit changed most (the explainer line).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointChange {
    pub joint: &'static str,
    pub degrees: f64,
}

/// What a style fit did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StyleReport {
    pub method_asked: Method,
    pub method_used: Method,
    /// Why the method used differs from the one asked (none when they agree).
    pub fallback: Option<String>,
    pub frames: usize,
    /// Components of the style mixture.
    pub components_kept: usize,
    /// The perplexity of the clip's soft assignment to those components, `exp(−Σ p_k ln p_k)`.
    pub effective_components: f64,
    /// Mean per-frame log-likelihood of the clip under the style mixture.
    pub log_likelihood: f64,
    /// The same under the walk mixture (none without one).
    pub prior_log_likelihood: Option<f64>,
    /// Median squared Mahalanobis distance per dimension of the clip's frames to the walk mixture.
    pub distance_sq_per_dim_to_walk: Option<f64>,
    /// Mean change, over the clip's frames, of the pose the feedback pulls toward (the nearest component's
    /// mean, style mixture against the walk mixture): pelvis height in cm, and the three joints that turn most.
    pub pelvis_height_change_cm: Option<f64>,
    pub largest_joint_changes: Vec<JointChange>,
    /// The clip's cadence while it walks, steps per second (`cadence.rs`; none for a clip that does not walk
    /// or a fit on features alone): the engine plays the model's walk at it.
    pub steps_per_s: Option<f64>,
    pub adapt: Option<AdaptReport>,
    pub em: Option<FitReport>,
}

impl StyleReport {
    /// One line for the page: what the fit changed.
    pub fn explainer(&self) -> String {
        let mut line = match self.method_used {
            Method::Adapt => {
                let moved = self.adapt.as_ref().map_or(0.0, |a| a.mean_adaptation * 100.0);
                format!(
                    "Adapted the walk mixture: {} components kept ({:.1} effective), moved {moved:.0} % of the way to the clip",
                    self.components_kept, self.effective_components
                )
            }
            m => format!("Fitted {} components from scratch ({})", self.components_kept, m.name()),
        };
        if let Some(reason) = &self.fallback {
            line.push_str(&format!(" because {reason}"));
        }
        if let Some(cm) = self.pelvis_height_change_cm {
            line.push_str(&format!("; pelvis {cm:+.1} cm"));
        }
        if !self.largest_joint_changes.is_empty() {
            let joints: Vec<String> =
                self.largest_joint_changes.iter().map(|c| format!("{} {:.0}°", c.joint, c.degrees)).collect();
            line.push_str(&format!("; most changed: {}", joints.join(", ")));
        }
        if let Some(rate) = self.steps_per_s {
            line.push_str(&format!("; walks at the clip's {rate:.1} steps/s"));
        }
        line.push('.');
        line
    }
}

/// The RGF features (row-major `[n, 133]`) of frames `[start, end)` of a canonical-rig motion at 30 fps, on the
/// canonical proportions, re-grounded, exactly as the dataset is.
pub fn clip_features(motion: &Motion, start: usize, end: usize) -> Result<Vec<f32>, StyleError> {
    Ok(rows(&clip_states(motion, start, end)?))
}

fn clip_states(motion: &Motion, start: usize, end: usize) -> Result<Vec<features::PoseState>, StyleError> {
    if motion.joint_count() != JOINT_COUNT {
        return Err(StyleError::NotCanonical);
    }
    let end = end.min(motion.frame_count);
    if end <= start + 1 {
        return Err(StyleError::EmptySegment);
    }
    let motion = crate::import::reground(crate::retarget::with_canonical_proportions(&motion.slice(start, end)));
    Ok(features::states_from_motion(&motion))
}

fn rows(states: &[features::PoseState]) -> Vec<f32> {
    let mut data = Vec::with_capacity(states.len() * RGF_DIM);
    for s in states {
        data.extend_from_slice(&s.pose[..RGF_DIM]);
    }
    data
}

/// Fits a style mixture on frames `[start, end)` of a canonical-rig motion; `walk` is the shipped walk mixture
/// (the prior of the adaptation; without it the adaptation falls back to the diagonal fit).
pub fn fit(
    motion: &Motion,
    start: usize,
    end: usize,
    walk: Option<&Gmm>,
    options: &StyleOptions,
) -> Result<(Gmm, StyleReport), StyleError> {
    let states = clip_states(motion, start, end)?;
    let (gmm, mut report) = fit_features(&rows(&states), walk, options)?;
    let positions: Vec<_> = states.iter().map(|s| s.positions_in_world).collect();
    report.steps_per_s = crate::cadence::steps_per_s(&positions, motion.fps()).map(f64::from);
    Ok((gmm, report))
}

/// [`fit`] on RGF features already extracted (row-major `[n, 133]`).
pub fn fit_features(
    data: &[f32],
    walk: Option<&Gmm>,
    options: &StyleOptions,
) -> Result<(Gmm, StyleReport), StyleError> {
    let walk = walk.filter(|g| g.dim() == RGF_DIM);
    let frames = data.len() / RGF_DIM;
    // Channels the walk mixture holds constant (the model's leaf joints: toes, head, wrists, which it never
    // rotates) carry no style the model can show; a clip's values there (another rig's posed head, the
    // finishing pass's neck turn) would only make it look far from walking. They take the mixture's values.
    let held = walk.map(|w| w.held_channels(HELD_VARIANCE)).unwrap_or_default();
    let owned;
    let data = if held.is_empty() {
        data
    } else {
        let mut rows = data.to_vec();
        for row in rows.chunks_exact_mut(RGF_DIM) {
            for &(j, value) in &held {
                row[j] = value;
            }
        }
        owned = rows;
        &owned[..]
    };
    let mut fallback = None;
    let mut adapted = None;
    if options.method == Method::Adapt {
        match walk {
            Some(prior) => {
                let (gmm, report) = prior.adapt(data, &options.adapt)?;
                if report.median_distance_sq_per_dim > options.max_distance_sq_per_dim {
                    fallback = Some(format!(
                        "the clip is far from walking (median squared distance {:.1} per dimension > {:.0})",
                        report.median_distance_sq_per_dim, options.max_distance_sq_per_dim
                    ));
                } else {
                    adapted = Some((gmm, report));
                }
            }
            None => fallback = Some("no walk mixture is loaded to adapt".to_string()),
        }
    }
    let (gmm, method_used, adapt, em) = match adapted {
        Some((gmm, report)) => {
            // Adapted by gait phase, the mixture is also read by it: the feedback pulls a frame toward the
            // style's pose at the same phase (`gmm/marginal.rs`).
            let gmm = match options.adapt.assign_channels {
                Some(channels) => gmm.with_selection(channels)?,
                None => gmm,
            };
            (gmm, Method::Adapt, Some(report), None)
        }
        None => {
            let method = if options.method == Method::ShortClip { Method::ShortClip } else { Method::Diagonal };
            let config = match method {
                Method::ShortClip => FitConfig {
                    components: options.components.clamp(1, 100),
                    seed: options.seed,
                    ..FitConfig::default()
                },
                _ => FitConfig {
                    components: options.components.clamp(1, 100),
                    seed: options.seed,
                    min_frames_per_component: Some(options.diagonal_frames_per_component.max(1)),
                    shrinkage: Shrinkage::Diagonal,
                    // Diagonal variances of constant channels (a locked joint) need a floor well above 1e-6.
                    reg_covar: 1e-4,
                    ..FitConfig::default()
                },
            };
            // A long clip's frames 33 ms apart are near duplicates: the diagonal EM reads at most
            // DIAGONAL_MAX_FRAMES of them, evenly strided (a 5-min upload fits in seconds, not minutes).
            let (gmm, report) = if method == Method::Diagonal && frames > DIAGONAL_MAX_FRAMES {
                let strided: Vec<f32> = strided_rows(data, DIAGONAL_MAX_FRAMES).flatten().copied().collect();
                Gmm::fit(&strided, RGF_DIM, &config)?
            } else {
                Gmm::fit(data, RGF_DIM, &config)?
            };
            (gmm, method, None, Some(report))
        }
    };
    let (effective_components, log_likelihood) = match (&adapt, &em) {
        (Some(a), _) => (a.effective_components, a.final_log_likelihood),
        (None, Some(e)) => (assignment_perplexity(&gmm, data), e.final_log_likelihood),
        (None, None) => (f64::NAN, f64::NAN),
    };
    let changes = walk.map(|w| pull_change(w, &gmm, data));
    let report = StyleReport {
        method_asked: options.method,
        method_used,
        fallback,
        frames,
        components_kept: gmm.components(),
        effective_components,
        log_likelihood,
        prior_log_likelihood: adapt.as_ref().map(|a| a.prior_log_likelihood),
        distance_sq_per_dim_to_walk: adapt.as_ref().map(|a| a.median_distance_sq_per_dim),
        pelvis_height_change_cm: changes.as_ref().map(|c| c.0),
        largest_joint_changes: changes.map(|c| c.1).unwrap_or_default(),
        steps_per_s: None,
        adapt,
        em,
    };
    Ok((gmm, report))
}

/// The rows of `data` (`RGF_DIM` wide), evenly strided to at most about `max_rows`.
fn strided_rows(data: &[f32], max_rows: usize) -> impl Iterator<Item = &[f32]> {
    let stride = (data.len() / RGF_DIM).div_ceil(max_rows.max(1)).max(1);
    data.chunks_exact(RGF_DIM).step_by(stride)
}

/// `exp` of the entropy of the hard nearest-component assignment of `data` (the diagonal fit's effective K; at
/// most about [`DIAGONAL_MAX_FRAMES`] rows read, evenly strided).
fn assignment_perplexity(gmm: &Gmm, data: &[f32]) -> f64 {
    let mut counts = vec![0usize; gmm.components()];
    let mut scratch = gmm.scratch();
    for row in strided_rows(data, DIAGONAL_MAX_FRAMES) {
        if let Ok((k, _)) = gmm.nearest(row, &mut scratch) {
            counts[k] += 1;
        }
    }
    let total: usize = counts.iter().sum();
    let entropy: f64 = counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / total as f64;
            -p * p.ln()
        })
        .sum();
    entropy.exp()
}

/// [`pull_change`] reads at most about this many of the clip's frames.
const PULL_CHANGE_ROWS: usize = 50;

/// How the feedback target changes over the clip's frames: the mean, over frames, of the nearest component's
/// mean under `style` minus that under `walk`; pelvis height in cm and the three joints whose mean pulled
/// rotation turns most, in degrees.
fn pull_change(walk: &Gmm, style: &Gmm, data: &[f32]) -> (f64, Vec<JointChange>) {
    let mut sums = [vec![0.0f64; RGF_DIM], vec![0.0f64; RGF_DIM]];
    let mut scratches: [GmmScratch; 2] = [walk.scratch(), style.scratch()];
    let mut frames = 0usize;
    // Evenly strided, as the adaptation's E-step reads the clip: a far clip makes every walk query a full scan.
    for row in strided_rows(data, PULL_CHANGE_ROWS) {
        let (Ok((a, _)), Ok((b, _))) = (walk.nearest(row, &mut scratches[0]), style.nearest(row, &mut scratches[1]))
        else {
            continue;
        };
        let (Some(ma), Some(mb)) = (walk.mean(a), style.mean(b)) else { continue };
        for (s, &m) in sums[0].iter_mut().zip(ma) {
            *s += f64::from(m);
        }
        for (s, &m) in sums[1].iter_mut().zip(mb) {
            *s += f64::from(m);
        }
        frames += 1;
    }
    if frames == 0 {
        return (f64::NAN, Vec::new());
    }
    let scale = 1.0 / frames as f64;
    let pelvis_cm = (sums[1][0] - sums[0][0]) * scale * 100.0;
    let mut changes: Vec<JointChange> = (0..JOINT_COUNT)
        .map(|j| {
            let at = POSE_ROT6D + j * ROT6D;
            let mut r6 = [[0.0f32; ROT6D]; 2];
            for (side, out) in r6.iter_mut().enumerate() {
                for (o, &s) in out.iter_mut().zip(&sums[side][at..at + ROT6D]) {
                    *o = (s * scale) as f32;
                }
            }
            let qa = quat_from_rot6d_in_place(&mut r6[0]);
            let qb = quat_from_rot6d_in_place(&mut r6[1]);
            JointChange { joint: JOINT_NAMES[j], degrees: f64::from(qa.angle_between(qb).to_degrees()) }
        })
        .filter(|c| c.degrees.is_finite())
        .collect();
    changes.sort_by(|a, b| b.degrees.total_cmp(&a.degrees));
    changes.truncate(3);
    (pelvis_cm, changes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gmm::GmmParams;
    use crate::rng::Rng;

    /// One component at the origin with variance `variance` in every feature.
    fn prior(variance: f64) -> Gmm {
        let mut covariances = vec![0.0; RGF_DIM * RGF_DIM];
        for i in 0..RGF_DIM {
            covariances[i * RGF_DIM + i] = variance;
        }
        Gmm::from_params(&GmmParams { dim: RGF_DIM, weights: vec![1.0], means: vec![0.0; RGF_DIM], covariances })
            .unwrap()
    }

    fn clip(centre: f32, frames: usize) -> Vec<f32> {
        let mut rng = Rng::new(5);
        let mut data = vec![0.0; frames * RGF_DIM];
        rng.fill_normal(&mut data);
        data.iter_mut().for_each(|x| *x = centre + 0.01 * *x);
        data
    }

    #[test]
    fn a_clip_near_the_walk_is_adapted_and_a_far_one_falls_back() {
        let walk = prior(1e-2);
        let (gmm, report) = fit_features(&clip(0.05, 60), Some(&walk), &StyleOptions::default()).unwrap();
        assert_eq!(report.method_used, Method::Adapt);
        assert!(report.fallback.is_none());
        assert_eq!(gmm.components(), 1);
        // 60 frames, r = 4: the mean moves 60/64 of the way to 0.05 after the first round, all but the rest after three.
        assert!((gmm.mean(0).unwrap()[7] - 0.05).abs() < 0.01, "{}", gmm.mean(0).unwrap()[7]);
        assert!(
            report.explainer().starts_with("Adapted the walk mixture: 1 components kept"),
            "{}",
            report.explainer()
        );
        let (_, far) = fit_features(&clip(3.0, 60), Some(&walk), &StyleOptions::default()).unwrap();
        assert_eq!(far.method_used, Method::Diagonal);
        assert!(far.explainer().contains("far from walking"), "{}", far.explainer());
        let (_, none) = fit_features(&clip(0.05, 60), None, &StyleOptions::default()).unwrap();
        assert_eq!(none.method_used, Method::Diagonal);
        assert!(none.fallback.is_some_and(|f| f.contains("no walk mixture")));
    }

    #[test]
    fn empty_and_foreign_clips_are_errors() {
        let motion = crate::skeleton::empty_motion(30.0);
        assert!(matches!(clip_features(&motion, 0, 10), Err(StyleError::EmptySegment)));
        let mut foreign = motion.clone();
        foreign.joints.truncate(3);
        assert!(matches!(clip_features(&foreign, 0, 10), Err(StyleError::NotCanonical)));
        assert!(fit_features(&[f32::NAN; RGF_DIM], Some(&prior(1.0)), &StyleOptions::default()).is_err());
    }
}
