//! Intention I_i: where each controlled joint must go, as the decoder's seven intention tokens (Algorithm 1,
//! line 3; the features are WANDR's, `models/FORMAT.md` "Intention tokens"), plus goal sequences (waypoints
//! with optional deadlines) and in-betweening targets (a full pose at a frame). The intention gain (ours, not
//! the paper's) scales each offset to its goal before the feature.

use glam::{Quat, Vec2, Vec3};

use crate::features::PoseState;
use crate::skeleton::{CanonicalJoint, CONTROLLABLE_JOINTS};

pub const JOINT_TOKENS: usize = CONTROLLABLE_JOINTS.len();
pub const TOKEN_COUNT: usize = JOINT_TOKENS + 1;
pub const TOKEN_DIM: usize = 3;
/// Index of the orientation token.
pub const ORIENTATION_TOKEN: usize = JOINT_TOKENS;

/// A world-space target for one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    pub position_in_world: Vec3,
    /// Frame after which the goal no longer pulls (its token is masked out); `None` = untimed.
    pub deadline_frame: Option<u64>,
}

/// Goals for any subset of the six controllable joints, and optionally an explicit desired heading (keyboard
/// steering) that replaces "face the mean goal".
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GoalSet {
    /// Indexed like [`CONTROLLABLE_JOINTS`].
    pub goals: [Option<Goal>; JOINT_TOKENS],
    /// Unit direction in the world XY plane.
    pub desired_heading_in_world: Option<Vec2>,
}

/// The decoder's intention input: tokens and mask (1 = active).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Intention {
    pub tokens: [[f32; TOKEN_DIM]; TOKEN_COUNT],
    pub mask: [f32; TOKEN_COUNT],
}

impl Intention {
    pub fn tokens_flat(&self) -> [f32; TOKEN_COUNT * TOKEN_DIM] {
        let mut out = [0.0; TOKEN_COUNT * TOKEN_DIM];
        for (t, token) in self.tokens.iter().enumerate() {
            out[t * TOKEN_DIM..(t + 1) * TOKEN_DIM].copy_from_slice(token);
        }
        out
    }
}

/// Token slot of a controllable joint, or `None` for joints an intention cannot control.
pub fn token_of(joint: CanonicalJoint) -> Option<usize> {
    CONTROLLABLE_JOINTS.iter().position(|&j| j == joint)
}

impl GoalSet {
    pub fn with_goal(mut self, joint: CanonicalJoint, goal: Goal) -> Self {
        if let Some(t) = token_of(joint) {
            self.goals[t] = Some(goal);
        }
        self
    }

    /// Goals still pulling at `frame`, as (token, goal).
    pub fn active(&self, frame: u64) -> impl Iterator<Item = (usize, &Goal)> {
        self.goals.iter().enumerate().filter_map(move |(t, g)| {
            g.as_ref().filter(|g| g.deadline_frame.is_none_or(|d| frame <= d)).map(|g| (t, g))
        })
    }

    /// Mean XY of the active goals (G_avg of Algorithm 1, line 11); `None` without goals.
    pub fn mean_goal_xy(&self, frame: u64) -> Option<Vec2> {
        let (sum, n) =
            self.active(frame).fold((Vec2::ZERO, 0u32), |(s, n), (_, g)| (s + g.position_in_world.truncate(), n + 1));
        (n > 0).then(|| sum / n as f32)
    }

    pub fn is_empty(&self) -> bool {
        self.goals.iter().all(Option::is_none) && self.desired_heading_in_world.is_none()
    }
}

/// WANDR's saturating goal feature: direction × (1 − e^(−distance)); zero at the goal. Non-finite input is no goal.
fn goal_feature(v: Vec3) -> Option<[f32; 3]> {
    let d = v.length();
    if !d.is_finite() {
        return None;
    }
    if d < 1e-6 {
        return Some([0.0; 3]);
    }
    Some((v / d * (1.0 - (-d).exp())).to_array())
}

/// The paper's intention gain: each joint's offset to its goal as it is.
pub const PAPER_GAIN: f32 = 1.0;
/// The largest intention gain [`sanitised_gain`] lets through.
pub const MAX_GAIN: f32 = 10.0;

/// An intention gain clamped to [`PAPER_GAIN`]…[`MAX_GAIN`]; non-finite is `fallback` (the caller's default).
pub fn sanitised_gain(gain: f32, fallback: f32) -> f32 {
    if gain.is_finite() {
        gain.clamp(PAPER_GAIN, MAX_GAIN)
    } else {
        fallback.clamp(PAPER_GAIN, MAX_GAIN)
    }
}

/// Computes the intention of `state` toward `goals` at `frame`, into `out` (no allocation).
///
/// `gain` scales each joint's offset to its goal before the saturating feature: at [`PAPER_GAIN`] this is the
/// paper's intention; above it the last centimetres read as `gain` times as far, so that the decoder closes
/// them, while goals a metre or more away read nearly as before (the feature saturates), and so does the walk
/// toward them.
pub fn compute(out: &mut Intention, state: &PoseState, goals: &GoalSet, frame: u64, gain: f32) {
    *out = Intention::default();
    let heading_from_world = Quat::from_rotation_z(-state.root.yaw);
    for (t, goal) in goals.active(frame) {
        let joint = CONTROLLABLE_JOINTS[t].index();
        let v = heading_from_world * (goal.position_in_world - state.positions_in_world[joint]) * gain;
        if let Some(feature) = goal_feature(v) {
            out.tokens[t] = feature;
            out.mask[t] = 1.0;
        }
    }
    let pelvis_xy = state.root.pelvis_xy_in_world;
    let direction_in_world = match goals.desired_heading_in_world {
        Some(h) => Some(h),
        None => goals.mean_goal_xy(frame).map(|g| g - pelvis_xy).filter(|d| d.length() >= 1e-3),
    };
    if let Some(d) = direction_in_world.and_then(|d| d.try_normalize()) {
        let (s, c) = state.root.yaw.sin_cos();
        let u = Vec2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
        out.tokens[ORIENTATION_TOKEN] = [u.x - 1.0, u.y, 0.0];
        out.mask[ORIENTATION_TOKEN] = 1.0;
    }
}

/// One waypoint of a sequence: goals for some joints, reached when each is within `radius_m`, or abandoned at
/// its deadline.
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoint {
    pub goals: GoalSet,
    pub radius_m: f32,
}

/// Waypoints followed in order (supplementary D.3's sequential targets; shift-click queues in the app).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GoalSequence {
    pub waypoints: Vec<Waypoint>,
    current: usize,
}

impl GoalSequence {
    pub fn new(waypoints: Vec<Waypoint>) -> Self {
        GoalSequence { waypoints, current: 0 }
    }

    pub fn current_index(&self) -> usize {
        self.current
    }

    pub fn current(&self) -> Option<&Waypoint> {
        self.waypoints.get(self.current)
    }

    pub fn is_finished(&self) -> bool {
        self.current >= self.waypoints.len()
    }

    /// Advances past waypoints that are reached or whose deadlines have passed; returns the goals to pursue now.
    pub fn update(&mut self, state: &PoseState, frame: u64) -> GoalSet {
        while let Some(w) = self.waypoints.get(self.current) {
            let mut any_active = false;
            let mut all_reached = true;
            for (t, g) in w.goals.active(frame) {
                any_active = true;
                let joint = CONTROLLABLE_JOINTS[t].index();
                all_reached &= state.positions_in_world[joint].distance(g.position_in_world) <= w.radius_m;
            }
            if any_active && !all_reached {
                return w.goals;
            }
            if !any_active && w.goals.desired_heading_in_world.is_some() {
                return w.goals;
            }
            self.current += 1;
        }
        GoalSet::default()
    }
}

/// An in-betweening target (supplementary D.4): a full pose to reach at a frame. Its six controllable joints
/// become goals with that deadline, and its RGF features become the feedback reference (α = 0.05, C.2).
#[derive(Clone, Debug, PartialEq)]
pub struct InbetweenTarget {
    pub pose: PoseState,
    pub frame: u64,
}

impl InbetweenTarget {
    pub fn goals(&self) -> GoalSet {
        let mut goals = GoalSet::default();
        for (t, j) in CONTROLLABLE_JOINTS.iter().enumerate() {
            goals.goals[t] = Some(Goal {
                position_in_world: self.pose.positions_in_world[j.index()],
                deadline_frame: Some(self.frame),
            });
        }
        goals
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::JOINT_COUNT;

    /// A pelvis goal `x` metres along world x, at standing pelvis height.
    fn pelvis_goal(x: f32) -> GoalSet {
        GoalSet::default()
            .with_goal(CanonicalJoint::Pelvis, Goal { position_in_world: Vec3::new(x, 0.0, 0.9), deadline_frame: None })
    }

    fn standing(yaw: f32, at: Vec3) -> PoseState {
        let mut local = [Quat::IDENTITY; JOINT_COUNT];
        local[0] = Quat::from_rotation_z(yaw);
        PoseState::from_local(&local, at, None, 30.0)
    }

    #[test]
    fn a_goal_ahead_points_forward_in_the_heading_frame() {
        // Facing +Y (yaw 90°); the pelvis goal is 3 m further along +Y at pelvis height.
        let state = standing(std::f32::consts::FRAC_PI_2, Vec3::new(1.0, 2.0, 0.9));
        let goals = GoalSet::default().with_goal(
            CanonicalJoint::Pelvis,
            Goal { position_in_world: Vec3::new(1.0, 5.0, 0.9), deadline_frame: None },
        );
        let mut i = Intention::default();
        compute(&mut i, &state, &goals, 0, PAPER_GAIN);
        assert_eq!(i.mask, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let expected = 1.0 - (-3.0f32).exp();
        assert!((i.tokens[0][0] - expected).abs() < 1e-5 && i.tokens[0][1].abs() < 1e-5);
        // Already facing the goal: the orientation token is zero but active.
        assert!(i.tokens[ORIENTATION_TOKEN].iter().all(|x| x.abs() < 1e-5));
    }

    #[test]
    fn a_goal_behind_asks_to_turn_around() {
        let state = standing(0.0, Vec3::new(0.0, 0.0, 0.9));
        let goals = GoalSet::default().with_goal(
            CanonicalJoint::RightWrist,
            Goal { position_in_world: Vec3::new(-4.0, 0.0, 1.0), deadline_frame: None },
        );
        let mut i = Intention::default();
        compute(&mut i, &state, &goals, 0, PAPER_GAIN);
        assert_eq!(i.mask[5], 1.0);
        assert!((i.tokens[ORIENTATION_TOKEN][0] + 2.0).abs() < 1e-5);
    }

    #[test]
    fn a_gain_magnifies_near_goals_and_leaves_far_ones_saturated() {
        let state = standing(0.0, Vec3::new(0.0, 0.0, 0.9));
        let forward = |x: f32, gain: f32| {
            let mut i = Intention::default();
            compute(&mut i, &state, &pelvis_goal(x), 0, gain);
            i.tokens[0][0]
        };
        // 5 cm short reads as 15 cm at gain 3…
        assert!((forward(0.05, 3.0) - (1.0 - (-0.15f32).exp())).abs() < 1e-5);
        assert!(forward(0.05, 3.0) > 2.5 * forward(0.05, PAPER_GAIN));
        // …while 4 m away reads within 2 % of the paper's feature.
        assert!((forward(4.0, 3.0) - forward(4.0, PAPER_GAIN)).abs() < 0.02);
        assert_eq!(sanitised_gain(f32::NAN, 2.0), 2.0);
        assert_eq!(sanitised_gain(f32::INFINITY, PAPER_GAIN), PAPER_GAIN);
        assert_eq!(sanitised_gain(0.2, 2.0), PAPER_GAIN);
        assert_eq!(sanitised_gain(1e9, 2.0), MAX_GAIN);
    }

    #[test]
    fn expired_and_non_finite_goals_are_masked_out() {
        let state = standing(0.0, Vec3::new(0.0, 0.0, 0.9));
        let goals = GoalSet::default()
            .with_goal(
                CanonicalJoint::Head,
                Goal { position_in_world: Vec3::new(1.0, 0.0, 1.5), deadline_frame: Some(10) },
            )
            .with_goal(
                CanonicalJoint::LeftWrist,
                Goal { position_in_world: Vec3::splat(f32::NAN), deadline_frame: None },
            );
        let mut i = Intention::default();
        compute(&mut i, &state, &goals, 11, PAPER_GAIN);
        assert_eq!(i.mask[3], 0.0);
        assert_eq!(i.mask[4], 0.0);
        compute(&mut i, &state, &goals, 10, PAPER_GAIN);
        assert_eq!(i.mask[3], 1.0);
    }

    #[test]
    fn a_sequence_advances_when_a_waypoint_is_reached() {
        let state = standing(0.0, Vec3::new(0.0, 0.0, 0.9));
        let mut seq = GoalSequence::new(vec![
            Waypoint { goals: pelvis_goal(0.05), radius_m: 0.2 },
            Waypoint { goals: pelvis_goal(5.0), radius_m: 0.2 },
        ]);
        let now = seq.update(&state, 0);
        assert_eq!(seq.current_index(), 1);
        assert_eq!(now, pelvis_goal(5.0));
        assert!(!seq.is_finished());
    }
}
