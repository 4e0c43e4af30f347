//! Reference-Guided Feedback (supplementary C, Algorithm 1 lines 6–13): after each step, pull the RGF features
//! toward the nearest GMM component mean, `f ← f + α(μ_k* − f)`, until the pelvis is within d_goal of the mean
//! goal XY. A style GMM, or a fixed keyframe for in-betweening (α = 0.05, C.2: it pulls to the last frame, goals
//! near or not, "to ensure precise convergence to the final keyframe"), can be swapped in; a style
//! adapted from the walk mixture leaves the legs to the walk's pull ([`Reference::Style`]).
//! [`FeedbackConfig::hold_near_goals`] keeps the pull on within d_goal and while standing, so a captured style
//! holds everywhere; off (the default) is Algorithm 1 as the paper's protocols run it.

use glam::Vec2;

use crate::features::{PoseState, RGF_DIM};
use crate::gmm::{Gmm, GmmError, GmmScratch};
use crate::skeleton::CanonicalJoint;
use crate::style::GAIT_CHANNELS;

/// C.2: α = 0.01 for control, 0.05 for in-betweening toward a fixed keyframe.
pub const DEFAULT_ALPHA: f32 = 0.01;
pub const INBETWEEN_ALPHA: f32 = 0.05;
/// A captured style's pull ([`Reference::Style`]; ours, the paper's in-betweening value): at the control's 0.01 a
/// style moves the walk less (docs/results.md, "Style capture": 86 % of the style pairs at 0.01, 93 % at 0.05).
pub const STYLE_ALPHA: f32 = 0.05;
/// C.3: feedback stops within 1 m of the mean goal.
pub const DEFAULT_STOP_DISTANCE_M: f32 = 1.0;

fn style_alpha_default() -> f32 {
    STYLE_ALPHA
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeedbackConfig {
    pub enabled: bool,
    /// The pull toward a mixture or a keyframe.
    pub alpha: f32,
    /// The pull toward a captured style (its legs toward the walk's) in place of `alpha`.
    #[serde(default = "style_alpha_default")]
    pub style_alpha: f32,
    pub stop_distance_m: f32,
    /// Keep pulling within `stop_distance_m` of the goal and while standing (style everywhere); off is
    /// Algorithm 1's rule.
    #[serde(default)]
    pub hold_near_goals: bool,
    /// Shift the pelvis so the pull leaves the planted foot where the step put it: the pull changes the leg
    /// rotations about a fixed pelvis, which slides a foot on the floor (models/README.md, "Findings"). Off
    /// is Algorithm 1 as published.
    #[serde(default)]
    pub keep_planted_foot: bool,
}

impl Default for FeedbackConfig {
    fn default() -> Self {
        FeedbackConfig {
            enabled: true,
            alpha: DEFAULT_ALPHA,
            style_alpha: STYLE_ALPHA,
            stop_distance_m: DEFAULT_STOP_DISTANCE_M,
            hold_near_goals: false,
            keep_planted_foot: false,
        }
    }
}

/// What the features are pulled toward.
#[derive(Clone, Debug)]
pub enum Reference {
    /// A pose prior: the nearest component (by Mahalanobis distance) each frame.
    Mixture(Gmm),
    /// A captured style, pulled at [`FeedbackConfig::style_alpha`]: the style's nearest component pulls every
    /// channel but the legs' ([`GAIT_CHANNELS`]), which the walk mixture's nearest component pulls (without a
    /// walk mixture, the style pulls them too). A short clip's leg poses, pulled on, damp the model's steps (it
    /// glides: docs/results.md, "Style capture"); the style's legs are shown by its offsets instead
    /// (`restyle.rs`).
    Style { style: Gmm, walk: Option<Gmm> },
    /// A single target pose's features (in-betweening).
    Keyframe(Box<[f32; RGF_DIM]>),
}

/// What happened this frame, for the teaching overlays.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FeedbackReport {
    pub active: bool,
    pub component: Option<usize>,
    /// Mahalanobis distance to the chosen component before the correction (NaN when not computed).
    pub mahalanobis: f32,
}

impl FeedbackReport {
    const OFF: FeedbackReport = FeedbackReport { active: false, component: None, mahalanobis: f32::NAN };
}

pub struct Feedback {
    pub config: FeedbackConfig,
    reference: Option<Reference>,
    scratch: GmmScratch,
    /// The walk mixture's, for [`Reference::Style`].
    walk_scratch: GmmScratch,
    features: [f32; RGF_DIM],
    /// Algorithm 1's `feedback_active`: set on reset (new goals), cleared near the goal.
    active: bool,
    /// Frames on which the mixture refused the features (wrong width, non-finite): counted, not fatal.
    pub rejected_frames: u64,
}

impl Feedback {
    pub fn new(config: FeedbackConfig, reference: Option<Reference>) -> Result<Feedback, GmmError> {
        let check = |gmm: &Gmm| {
            if gmm.dim() == RGF_DIM {
                Ok(gmm.scratch())
            } else {
                Err(GmmError::ShapeMismatch { what: "RGF feature width", expected: RGF_DIM, got: gmm.dim() })
            }
        };
        let (scratch, walk_scratch) = match &reference {
            Some(Reference::Mixture(gmm)) => (check(gmm)?, GmmScratch::default()),
            Some(Reference::Style { style, walk }) => {
                (check(style)?, walk.as_ref().map(check).transpose()?.unwrap_or_default())
            }
            _ => (GmmScratch::default(), GmmScratch::default()),
        };
        Ok(Feedback {
            config,
            reference,
            scratch,
            walk_scratch,
            features: [0.0; RGF_DIM],
            active: true,
            rejected_frames: 0,
        })
    }

    /// Swaps the reference (a style GMM, a keyframe, or none) and re-arms the feedback.
    pub fn set_reference(&mut self, reference: Option<Reference>) -> Result<(), GmmError> {
        *self = Feedback::new(self.config, reference)?;
        Ok(())
    }

    /// Swaps the reference and returns the previous one.
    pub fn replace_reference(&mut self, reference: Option<Reference>) -> Result<Option<Reference>, GmmError> {
        let mut next = Feedback::new(self.config, reference)?;
        std::mem::swap(self, &mut next);
        Ok(next.reference)
    }

    pub fn reference(&self) -> Option<&Reference> {
        self.reference.as_ref()
    }

    /// Re-arms the feedback (Algorithm 1, line 1): call when the goals change.
    pub fn reset(&mut self) {
        self.active = true;
    }

    pub fn is_active(&self) -> bool {
        self.active && self.config.enabled && self.reference.is_some()
    }

    /// Lines 6–13 of Algorithm 1 on the freshly updated `state`. `mean_goal_xy` is G_avg. Without goals a
    /// mixture does not pull (there is no way to a goal to keep natural, and a walking prior only walks the
    /// character off: models/README.md, "Findings"), unless `hold_near_goals` keeps a style on; a keyframe
    /// always pulls. Allocates nothing.
    pub fn apply(&mut self, state: &mut PoseState, mean_goal_xy: Option<Vec2>, fps: f32) -> FeedbackReport {
        if !self.is_active() {
            return FeedbackReport::OFF;
        }
        if mean_goal_xy.is_none()
            && !self.config.hold_near_goals
            && matches!(self.reference, Some(Reference::Mixture(_) | Reference::Style { .. }))
        {
            return FeedbackReport::OFF;
        }
        let alpha = match self.reference {
            Some(Reference::Style { .. }) => self.config.style_alpha,
            _ => self.config.alpha,
        };
        let alpha = if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { 0.0 };
        self.features.copy_from_slice(&state.pose[..RGF_DIM]);
        let (component, mahalanobis) = match &self.reference {
            Some(Reference::Mixture(gmm)) => match gmm.nearest(&self.features, &mut self.scratch) {
                Ok((k, distance)) => {
                    let Some(mean) = gmm.mean(k) else { return FeedbackReport::OFF };
                    for (f, &m) in self.features.iter_mut().zip(mean) {
                        *f += alpha * (m - *f);
                    }
                    (Some(k), distance)
                }
                Err(_) => {
                    self.rejected_frames += 1;
                    return FeedbackReport::OFF;
                }
            },
            Some(Reference::Style { style, walk }) => {
                let Ok((k, distance)) = style.nearest(&self.features, &mut self.scratch) else {
                    self.rejected_frames += 1;
                    return FeedbackReport::OFF;
                };
                let Some(mean) = style.mean(k) else { return FeedbackReport::OFF };
                let walk_mean = match walk {
                    Some(walk) => {
                        let Ok((k_walk, _)) = walk.nearest(&self.features, &mut self.walk_scratch) else {
                            self.rejected_frames += 1;
                            return FeedbackReport::OFF;
                        };
                        let Some(walk_mean) = walk.mean(k_walk) else { return FeedbackReport::OFF };
                        Some(walk_mean)
                    }
                    None => None,
                };
                for (f, &m) in self.features.iter_mut().zip(mean) {
                    *f += alpha * (m - *f);
                }
                if let Some(walk_mean) = walk_mean {
                    for &c in GAIT_CHANNELS.iter() {
                        let own = state.pose[c];
                        self.features[c] = own + alpha * (walk_mean[c] - own);
                    }
                }
                (Some(k), distance)
            }
            Some(Reference::Keyframe(target)) => {
                for (f, &m) in self.features.iter_mut().zip(target.iter()) {
                    *f += alpha * (m - *f);
                }
                (None, f32::NAN)
            }
            None => return FeedbackReport::OFF,
        };
        if self.features.iter().all(|x| x.is_finite()) {
            let planted = if self.config.keep_planted_foot { planted_foot(state) } else { None };
            state.set_rgf_features(&self.features, fps);
            if let Some((joint, xy)) = planted {
                let moved_by = state.positions_in_world[joint.index()].truncate() - xy;
                state.shift_root_xy(-moved_by, fps);
            }
        } else {
            self.rejected_frames += 1;
        }
        // A keyframe is the pose to end in, not a prior on the way there: it pulls to the last frame.
        let keyframe = matches!(self.reference, Some(Reference::Keyframe(_)));
        if let Some(goal) = mean_goal_xy.filter(|_| !self.config.hold_near_goals && !keyframe) {
            if state.root.pelvis_xy_in_world.distance(goal) < self.config.stop_distance_m {
                self.active = false;
            }
        }
        FeedbackReport { active: true, component, mahalanobis }
    }
}

/// A foot joint lower than this counts as planted for [`FeedbackConfig::keep_planted_foot`].
pub const PLANTED_FOOT_M: f32 = 0.05;

/// The lowest of the four foot joints and its floor position, when it is planted.
fn planted_foot(state: &PoseState) -> Option<(CanonicalJoint, Vec2)> {
    let feet =
        [CanonicalJoint::LeftAnkle, CanonicalJoint::RightAnkle, CanonicalJoint::LeftFoot, CanonicalJoint::RightFoot];
    let lowest = feet
        .into_iter()
        .min_by(|a, b| state.positions_in_world[a.index()].z.total_cmp(&state.positions_in_world[b.index()].z))?;
    let p = state.positions_in_world[lowest.index()];
    (p.z < PLANTED_FOOT_M).then(|| (lowest, p.truncate()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gmm::GmmParams;
    use crate::skeleton::JOINT_COUNT;
    use glam::{Quat, Vec3};

    fn state_at(x: f32, height: f32) -> PoseState {
        let local = [Quat::IDENTITY; JOINT_COUNT];
        PoseState::from_local(&local, Vec3::new(x, 0.0, height), None, 30.0)
    }

    fn one_component_prior(mean_height: f32) -> Gmm {
        let rest = state_at(0.0, mean_height);
        let mut covariance = vec![0.0f64; RGF_DIM * RGF_DIM];
        for i in 0..RGF_DIM {
            covariance[i * RGF_DIM + i] = 0.01;
        }
        Gmm::from_params(&GmmParams {
            weights: vec![1.0],
            means: rest.pose[..RGF_DIM].iter().map(|&x| x as f64).collect(),
            covariances: covariance,
            dim: RGF_DIM,
        })
        .expect("valid prior")
    }

    #[test]
    fn feedback_pulls_alpha_of_the_way_toward_the_mean() {
        let mut fb =
            Feedback::new(FeedbackConfig::default(), Some(Reference::Mixture(one_component_prior(1.0)))).unwrap();
        let mut s = state_at(5.0, 0.8);
        let report = fb.apply(&mut s, Some(Vec2::new(10.0, 0.0)), 30.0);
        assert!(report.active && report.component == Some(0));
        assert!((report.mahalanobis - 2.0).abs() < 1e-3, "{}", report.mahalanobis); // 0.2 m over σ = 0.1 m
        assert!((s.pose[0] - (0.8 + 0.01 * 0.2)).abs() < 1e-6);
    }

    #[test]
    fn a_style_pulls_by_its_own_alpha() {
        let config = FeedbackConfig { alpha: 0.01, style_alpha: 0.5, ..FeedbackConfig::default() };
        let style = Reference::Style { style: one_component_prior(1.0), walk: Some(one_component_prior(1.0)) };
        let mut fb = Feedback::new(config, Some(style)).unwrap();
        let mut s = state_at(5.0, 0.8);
        assert!(fb.apply(&mut s, Some(Vec2::new(10.0, 0.0)), 30.0).active);
        assert!((s.pose[0] - (0.8 + 0.5 * 0.2)).abs() < 1e-5, "{}", s.pose[0]);
        let mut fb = Feedback::new(config, Some(Reference::Mixture(one_component_prior(1.0)))).unwrap();
        let mut s = state_at(5.0, 0.8);
        fb.apply(&mut s, Some(Vec2::new(10.0, 0.0)), 30.0);
        assert!((s.pose[0] - (0.8 + 0.01 * 0.2)).abs() < 1e-6, "the mixture keeps alpha: {}", s.pose[0]);
    }

    #[test]
    fn a_mixture_does_not_pull_without_goals_unless_the_style_is_held() {
        let mut fb =
            Feedback::new(FeedbackConfig::default(), Some(Reference::Mixture(one_component_prior(1.0)))).unwrap();
        let mut s = state_at(5.0, 0.8);
        assert!(!fb.apply(&mut s, None, 30.0).active);
        assert_eq!(s.pose[0], 0.8);
        assert!(fb.is_active(), "stays armed for the next goal");
        let held = FeedbackConfig { hold_near_goals: true, ..FeedbackConfig::default() };
        let mut fb = Feedback::new(held, Some(Reference::Mixture(one_component_prior(1.0)))).unwrap();
        assert!(fb.apply(&mut s, None, 30.0).active);
        assert!(s.pose[0] > 0.8);
    }

    #[test]
    fn feedback_switches_off_near_the_goal_and_rearms_on_reset() {
        let mut fb =
            Feedback::new(FeedbackConfig::default(), Some(Reference::Mixture(one_component_prior(1.0)))).unwrap();
        let mut s = state_at(0.0, 0.8);
        assert!(fb.apply(&mut s, Some(Vec2::new(3.0, 0.0)), 30.0).active);
        assert!(fb.is_active());
        assert!(fb.apply(&mut s, Some(Vec2::new(0.5, 0.0)), 30.0).active);
        assert!(!fb.is_active());
        assert!(!fb.apply(&mut s, Some(Vec2::new(0.5, 0.0)), 30.0).active);
        fb.reset();
        assert!(fb.is_active());
    }

    #[test]
    fn holding_near_goals_keeps_the_feedback_on_at_the_goal() {
        let config = FeedbackConfig { hold_near_goals: true, ..FeedbackConfig::default() };
        let mut fb = Feedback::new(config, Some(Reference::Mixture(one_component_prior(1.0)))).unwrap();
        let mut s = state_at(0.0, 0.8);
        for _ in 0..3 {
            assert!(fb.apply(&mut s, Some(Vec2::new(0.1, 0.0)), 30.0).active);
        }
        assert!(fb.is_active());
        assert!(s.pose[0] > 0.8, "the pull went on: {}", s.pose[0]);
    }

    #[test]
    fn keeping_the_planted_foot_moves_the_pelvis_instead_of_the_foot() {
        // Standing with the feet on the floor, pulled toward the same stance with both legs swung forward.
        let standing = |hip: Quat| {
            let mut local = [Quat::IDENTITY; JOINT_COUNT];
            local[CanonicalJoint::LeftHip.index()] = hip;
            local[CanonicalJoint::RightHip.index()] = hip;
            let s = PoseState::from_local(&local, Vec3::new(0.0, 0.0, 1.0), None, 30.0);
            let lowest = s.positions_in_world.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
            PoseState::from_local(&local, Vec3::new(0.0, 0.0, 1.0 - lowest), None, 30.0)
        };
        let target = standing(Quat::from_rotation_y(-0.4));
        let reference = || Some(Reference::Keyframe(Box::new(target.pose[..RGF_DIM].try_into().unwrap())));
        let foot = |s: &PoseState| s.positions_in_world[CanonicalJoint::LeftFoot.index()].truncate();
        let start = standing(Quat::IDENTITY);
        for keep in [false, true] {
            let config = FeedbackConfig { alpha: 0.5, keep_planted_foot: keep, ..FeedbackConfig::default() };
            let mut fb = Feedback::new(config, reference()).unwrap();
            let mut s = start.clone();
            assert!(fb.apply(&mut s, None, 30.0).active);
            let slide = foot(&s).distance(foot(&start));
            let pelvis_moved = s.root.pelvis_xy_in_world.length();
            if keep {
                assert!(slide < 1e-4, "the planted foot slid {slide} m");
                assert!(pelvis_moved > 0.05, "the pelvis moved {pelvis_moved} m");
                // The velocities follow the shifted pelvis (relative to the frame before).
                let previous = s.previous_positions_in_world(30.0);
                assert!(previous[0].distance(start.positions_in_world[0]) < 1e-4);
            } else {
                assert!(slide > 0.05, "the pull should swing the feet: {slide} m");
                assert!(pelvis_moved < 1e-6);
            }
        }
    }

    #[test]
    fn a_keyframe_reference_pulls_toward_that_pose() {
        let target = state_at(0.0, 0.5);
        let mut key = [0.0; RGF_DIM];
        key.copy_from_slice(&target.pose[..RGF_DIM]);
        let config = FeedbackConfig { alpha: INBETWEEN_ALPHA, ..FeedbackConfig::default() };
        let mut fb = Feedback::new(config, Some(Reference::Keyframe(Box::new(key)))).unwrap();
        let mut s = state_at(0.0, 1.0);
        fb.apply(&mut s, None, 30.0);
        assert!((s.pose[0] - (1.0 - 0.05 * 0.5)).abs() < 1e-6);
    }

    #[test]
    fn a_keyframe_keeps_pulling_with_its_goals_near() {
        // In-betweening on the spot: the keyframe's goals lie within d_goal from the first frame, where a mixture
        // stops (Algorithm 1); the keyframe is where the motion has to end, so it pulls on.
        let target = state_at(0.0, 0.5);
        let key = Box::new(target.pose[..RGF_DIM].try_into().unwrap());
        let config = FeedbackConfig { alpha: INBETWEEN_ALPHA, ..FeedbackConfig::default() };
        let mut fb = Feedback::new(config, Some(Reference::Keyframe(key))).unwrap();
        let mut s = state_at(0.0, 1.0);
        for _ in 0..30 {
            assert!(fb.apply(&mut s, Some(Vec2::new(0.1, 0.0)), 30.0).active);
        }
        assert!(fb.is_active());
        let expected = 0.5 + 0.5 * (1.0 - INBETWEEN_ALPHA).powi(30);
        assert!((s.pose[0] - expected).abs() < 1e-4, "{} against {expected}", s.pose[0]);
    }

    /// One component at `state`'s features.
    fn prior_at(state: &PoseState) -> Gmm {
        let mut covariance = vec![0.0f64; RGF_DIM * RGF_DIM];
        for i in 0..RGF_DIM {
            covariance[i * RGF_DIM + i] = 0.01;
        }
        let means = state.pose[..RGF_DIM].iter().map(|&x| f64::from(x)).collect();
        Gmm::from_params(&GmmParams { weights: vec![1.0], means, covariances: covariance, dim: RGF_DIM }).unwrap()
    }

    #[test]
    fn a_style_pulls_all_but_the_legs_which_the_walk_pulls() {
        let with_knee = |height: f32, knee_rad: f32| {
            let mut local = [Quat::IDENTITY; JOINT_COUNT];
            local[CanonicalJoint::LeftKnee.index()] = Quat::from_rotation_x(knee_rad);
            PoseState::from_local(&local, Vec3::new(0.0, 0.0, height), None, 30.0)
        };
        // The style stands 20 cm higher with its knee bent; the walk stands where the pose does, knee straight.
        let (style, walk) = (prior_at(&with_knee(1.0, 0.6)), prior_at(&with_knee(0.8, 0.0)));
        let config = FeedbackConfig { style_alpha: 0.5, ..FeedbackConfig::default() };
        let mut fb = Feedback::new(config, Some(Reference::Style { style, walk: Some(walk.clone()) })).unwrap();
        let before = with_knee(0.8, 0.3);
        let mut s = before.clone();
        assert!(fb.apply(&mut s, Some(Vec2::new(10.0, 0.0)), 30.0).active);
        assert!((s.pose[0] - 0.9).abs() < 1e-5, "pelvis height {}: half way to the style's", s.pose[0]);
        let walk_mean = walk.mean(0).unwrap();
        for &c in GAIT_CHANNELS.iter() {
            let expected = before.pose[c] + 0.5 * (walk_mean[c] - before.pose[c]);
            // Re-orthonormalising the 6D rotation moves a channel a little.
            assert!((s.pose[c] - expected).abs() < 0.05, "channel {c}: {} against {expected}", s.pose[c]);
        }
        // Either mixture of the wrong width is refused.
        let reference = Reference::Style { style: prior_at(&before), walk: Some(two_dimensional()) };
        assert!(Feedback::new(FeedbackConfig::default(), Some(reference)).is_err());
    }

    /// A mixture over two features, not the RGF's.
    fn two_dimensional() -> Gmm {
        Gmm::from_params(&GmmParams {
            weights: vec![1.0],
            means: vec![0.0; 2],
            covariances: vec![1.0, 0.0, 0.0, 1.0],
            dim: 2,
        })
        .unwrap()
    }

    #[test]
    fn a_mixture_of_the_wrong_width_is_refused() {
        assert!(Feedback::new(FeedbackConfig::default(), Some(Reference::Mixture(two_dimensional()))).is_err());
    }
}
