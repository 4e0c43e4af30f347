//! Style offsets on the shown pose: a captured style's mean pose minus walking's at the current gait phase,
//! added to what the renderer sees, while the model steps on from its own pose. The feedback's pull
//! (supplementary C, Algorithm 1 line 10) moves posture toward a style but damps the gait it pulls on, so the
//! knees and the arm swing stay the walk's (docs/results.md, "Style capture"); an offset the model never sees
//! cannot pile up or slow the steps.

use crate::features::{PoseState, RGF_DIM};
use crate::gmm::{Gmm, GmmError, GmmScratch};
use crate::style::GAIT_CHANNELS;

/// Per style component, its mean minus the mean of the walk component at the same gait phase, and the
/// style's marginal over the gait channels that weighs the components frame by frame.
#[derive(Clone, Debug)]
pub struct Restyle {
    gait: Gmm,
    offsets: Vec<[f32; RGF_DIM]>,
    scratch: GmmScratch,
    gait_features: [f32; GAIT_CHANNELS.len()],
    /// Per component, its squared gait-channel distance `D²_k`, then its weight `w_k·exp(−(D²_k − D²_min) / 2T)`.
    weights: Vec<f32>,
    features: [f32; RGF_DIM],
}

impl Restyle {
    /// Offsets of `style` against `walk`: each style component is matched to the walk component nearest its
    /// mean on the gait channels (the phase it was adapted from, or the nearest phase for a mixture fitted from
    /// scratch). Both mixtures must be over the RGF features.
    pub fn new(style: &Gmm, walk: &Gmm) -> Result<Restyle, GmmError> {
        for g in [style, walk] {
            if g.dim() != RGF_DIM {
                return Err(GmmError::ShapeMismatch {
                    what: "restyle mixture dimension",
                    expected: RGF_DIM,
                    got: g.dim(),
                });
            }
        }
        let gait = style.marginal(&GAIT_CHANNELS)?;
        let walk_gait = walk.marginal(&GAIT_CHANNELS)?;
        let mut walk_scratch = walk_gait.scratch();
        let mut query = [0.0f32; GAIT_CHANNELS.len()];
        let mut offsets = Vec::with_capacity(style.components());
        for k in 0..style.components() {
            let Some(style_mean) = style.mean(k) else {
                return Err(GmmError::ShapeMismatch { what: "style component", expected: style.components(), got: k });
            };
            gather(style_mean, &mut query);
            let (nearest, _) = walk_gait.nearest(&query, &mut walk_scratch)?;
            let walk_mean = walk.mean(nearest).unwrap_or(style_mean);
            let mut offset = [0.0f32; RGF_DIM];
            for (o, (s, w)) in offset.iter_mut().zip(style_mean.iter().zip(walk_mean)) {
                *o = s - w;
            }
            offsets.push(offset);
        }
        Ok(Restyle {
            scratch: gait.scratch(),
            weights: vec![0.0; style.components()],
            gait,
            offsets,
            gait_features: [0.0; GAIT_CHANNELS.len()],
            features: [0.0; RGF_DIM],
        })
    }

    /// Adds the offset of `state`'s gait phase to its RGF features and re-runs forward kinematics: `state` is
    /// then the pose to show. Each component weighs in by its gait-channel distance, tempered by the nearest
    /// one's (the model's own gait lies far from every captured component, so untempered weights would switch
    /// from one phase's offset to the next in a single frame). Allocates nothing; a non-finite pose is left as
    /// it is.
    pub fn apply(&mut self, state: &mut PoseState, fps: f32) {
        gather(&state.pose[..RGF_DIM], &mut self.gait_features);
        if self.gait.distances_sq(&self.gait_features, &mut self.weights, &mut self.scratch).is_err() {
            return;
        }
        let nearest_sq = f64::from(self.weights.iter().copied().fold(f32::INFINITY, f32::min));
        if !nearest_sq.is_finite() {
            return;
        }
        let temperature = (nearest_sq / GAIT_CHANNELS.len() as f64).max(1.0);
        let mut total = 0.0f64;
        for (w, &prior) in self.weights.iter_mut().zip(self.gait.weights()) {
            // The nearest component's factor is 1, so the total never underflows to zero.
            let weight = f64::from(prior).max(1e-12) * (-(f64::from(*w) - nearest_sq) / (2.0 * temperature)).exp();
            *w = weight as f32;
            total += weight;
        }
        self.features.copy_from_slice(&state.pose[..RGF_DIM]);
        for (&w, offset) in self.weights.iter().zip(&self.offsets) {
            let share = (f64::from(w) / total) as f32;
            for (f, o) in self.features.iter_mut().zip(offset) {
                *f += share * o;
            }
        }
        state.set_rgf_features(&self.features, fps);
    }
}

fn gather(features: &[f32], out: &mut [f32; GAIT_CHANNELS.len()]) {
    for (dst, &c) in out.iter_mut().zip(GAIT_CHANNELS.iter()) {
        *dst = features[c];
    }
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};

    use super::*;
    use crate::gmm::GmmParams;
    use crate::skeleton::JOINT_COUNT;

    fn standing() -> PoseState {
        PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::new(0.0, 0.0, 0.93), None, 30.0)
    }

    /// Two components around `state`'s features, 0.2 apart on the first gait channel (two "phases"), each
    /// shifted by `shift` on every channel.
    fn two_phases(state: &PoseState, shift: &[(usize, f32)]) -> Gmm {
        let d = RGF_DIM;
        let mut means = Vec::with_capacity(2 * d);
        for phase in [-0.1f32, 0.1] {
            let mut m: Vec<f64> = state.pose[..d].iter().map(|&f| f64::from(f)).collect();
            m[GAIT_CHANNELS[0]] += f64::from(phase);
            for &(c, by) in shift {
                m[c] += f64::from(by);
            }
            means.extend(m);
        }
        let mut covariances = vec![0.0f64; 2 * d * d];
        for c in 0..2 {
            for i in 0..d {
                covariances[c * d * d + i * d + i] = 0.01;
            }
        }
        Gmm::from_params(&GmmParams { dim: d, weights: vec![1.0; 2], means, covariances }).expect("mixture")
    }

    /// The standing pose, and a restyle whose style lowers the pelvis by 5 cm at both phases.
    fn lowered_pelvis() -> (PoseState, Restyle) {
        let state = standing();
        let walk = two_phases(&state, &[]);
        let style = two_phases(&state, &[(0, -0.05)]);
        let restyle = Restyle::new(&style, &walk).expect("restyle");
        (state, restyle)
    }

    #[test]
    fn a_style_equal_to_the_walk_shows_the_models_pose() {
        let state = standing();
        let walk = two_phases(&state, &[]);
        let mut restyle = Restyle::new(&walk, &walk).expect("restyle");
        let mut shown = state.clone();
        restyle.apply(&mut shown, 30.0);
        for (a, b) in shown.positions_in_world.iter().zip(&state.positions_in_world) {
            assert!(a.distance(*b) < 1e-5, "{a} against {b}");
        }
    }

    #[test]
    fn the_shown_pose_carries_the_styles_offset_at_its_phase() {
        let (state, mut restyle) = lowered_pelvis();
        let mut shown = state.clone();
        restyle.apply(&mut shown, 30.0);
        assert!((shown.pose[0] - (state.pose[0] - 0.05)).abs() < 1e-4, "pelvis height {}", shown.pose[0]);
        let drop_m = state.positions_in_world[0].z - shown.positions_in_world[0].z;
        assert!((drop_m - 0.05).abs() < 1e-3, "the shown pelvis dropped {drop_m} m");
    }

    #[test]
    fn offsets_follow_the_gait_phase() {
        let state = standing();
        let walk = two_phases(&state, &[]);
        // A style whose knee (first gait channel's joint) differs only at one phase: its component there
        // moves by 0.1 on a second channel, the other phase matches the walk.
        let mut style = two_phases(&state, &[]).params();
        style.means[GAIT_CHANNELS[1]] += 0.1;
        let style = Gmm::from_params(&style).expect("style");
        let mut restyle = Restyle::new(&style, &walk).expect("restyle");
        for (phase, expected) in [(-0.1f32, 0.1f32), (0.1, 0.0)] {
            let mut at = state.clone();
            at.pose[GAIT_CHANNELS[0]] += phase;
            let before = at.pose[GAIT_CHANNELS[1]];
            restyle.apply(&mut at, 30.0);
            let moved = at.pose[GAIT_CHANNELS[1]] - before;
            // Re-orthonormalising the 6D rotation rescales the channel a little.
            assert!((moved - expected).abs() < 0.03, "phase {phase}: moved {moved}, expected {expected}");
        }
    }

    #[test]
    fn a_mixture_over_other_features_is_refused() {
        let params = GmmParams {
            dim: 3,
            weights: vec![1.0],
            means: vec![0.0; 3],
            covariances: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        };
        let small = Gmm::from_params(&params).expect("mixture");
        let walk = two_phases(&standing(), &[]);
        assert!(Restyle::new(&small, &walk).is_err());
        assert!(Restyle::new(&walk, &small).is_err());
    }

    #[test]
    fn a_non_finite_pose_is_left_alone() {
        let (state, mut restyle) = lowered_pelvis();
        let mut shown = state.clone();
        shown.pose[GAIT_CHANNELS[0]] = f32::NAN;
        let before = shown.pose[0];
        restyle.apply(&mut shown, 30.0);
        assert_eq!(shown.pose[0].to_bits(), before.to_bits());
    }
}
