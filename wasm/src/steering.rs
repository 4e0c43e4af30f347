//! Steering: what a user's click or keys ask of the character, as goals for the intention (supplementary A.1's
//! joint goals): a floor click becomes goals for the chosen joints beside the clicked point, held keys a pelvis
//! goal ahead with a desired heading, and a keyframe is placed ahead of the character for in-betweening.

use glam::{Vec2, Vec3};

use crate::features::PoseState;
use crate::intention::{Goal, GoalSet, JOINT_TOKENS};

/// Sideways offset of each slot's click goal from the clicked point (left of the walking direction positive):
/// wrists and feet keep their side of the body, the pelvis and the head aim at the point itself.
pub const CLICK_LATERAL_OFFSET_M: [f32; JOINT_TOKENS] = [0.0, 0.12, -0.12, 0.0, 0.25, -0.25];
/// A click further than this from the pelvis is brought in to this distance along the same direction (a click
/// near the horizon would otherwise send the character tens of metres away).
pub const MAX_CLICK_DISTANCE_M: f32 = 12.0;
/// Keyboard steering puts its pelvis goal this far ahead, within these bounds.
pub const STEER_LEAD_M: (f32, f32) = (0.2, 5.0);
const DEFAULT_STEER_LEAD_M: f32 = 1.5;
pub const MAX_AHEAD_M: f32 = 10.0;

/// Why a request cannot become goals.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SteeringError {
    #[error("the {what} ({value}) is not finite")]
    NonFinite { what: &'static str, value: f32 },
}

/// A floor click: the target XY brought within [`MAX_CLICK_DISTANCE_M`] of the pelvis, and whether it was.
pub fn clamped_click(state: &PoseState, target_xy: Vec2) -> (Vec2, bool) {
    let pelvis = state.pelvis_in_world().truncate();
    let offset = target_xy - pelvis;
    if offset.length() > MAX_CLICK_DISTANCE_M {
        (pelvis + offset.normalize_or_zero() * MAX_CLICK_DISTANCE_M, true)
    } else {
        (target_xy, false)
    }
}

/// Goals for a floor click at `target_xy` (already clamped): each slot flagged in `joints` gets a goal at
/// its height `heights_m[slot]`, moved sideways by [`CLICK_LATERAL_OFFSET_M`] relative to the direction from
/// the pelvis to the target (or the current heading when the click is on the pelvis).
pub fn click_goals(
    state: &PoseState,
    target_xy: Vec2,
    joints: &[bool; JOINT_TOKENS],
    heights_m: &[f32; JOINT_TOKENS],
) -> Result<GoalSet, SteeringError> {
    let pelvis = state.pelvis_in_world().truncate();
    let forward =
        (target_xy - pelvis).try_normalize().unwrap_or_else(|| Vec2::new(state.root.yaw.cos(), state.root.yaw.sin()));
    let left = Vec2::new(-forward.y, forward.x);
    let mut goals = GoalSet::default();
    for slot in 0..JOINT_TOKENS {
        if !joints[slot] {
            continue;
        }
        let z = heights_m[slot];
        if !z.is_finite() {
            return Err(SteeringError::NonFinite { what: "goal height", value: z });
        }
        let xy = target_xy + left * CLICK_LATERAL_OFFSET_M[slot];
        goals.goals[slot] = Some(Goal { position_in_world: xy.extend(z), deadline_frame: None });
    }
    Ok(goals)
}

/// Keyboard steering toward world direction `direction`: a pelvis goal `lead_m` ahead (clamped to
/// [`STEER_LEAD_M`]) at the pelvis height, and the direction as the desired heading. None for a zero or
/// non-finite direction (steering stops).
pub fn steer_goals(state: &PoseState, direction: Vec2, lead_m: f32) -> Option<GoalSet> {
    let d = direction.try_normalize()?;
    let pelvis = state.pelvis_in_world();
    let lead = if lead_m.is_finite() { lead_m.clamp(STEER_LEAD_M.0, STEER_LEAD_M.1) } else { DEFAULT_STEER_LEAD_M };
    let ahead = pelvis.truncate() + d * lead;
    let mut goals = GoalSet { desired_heading_in_world: Some(d), ..Default::default() };
    goals.goals[0] = Some(Goal { position_in_world: Vec3::new(ahead.x, ahead.y, pelvis.z), deadline_frame: None });
    Some(goals)
}

/// The root `[x, y, yaw]` of a keyframe placed `ahead_m` (clamped to 0–[`MAX_AHEAD_M`]) in front of the
/// character, facing its way.
pub fn root_ahead(state: &PoseState, ahead_m: f32) -> [f32; 3] {
    let yaw = state.root.yaw;
    let ahead = if ahead_m.is_finite() { ahead_m.clamp(0.0, MAX_AHEAD_M) } else { 0.0 };
    let xy = state.root.pelvis_xy_in_world + Vec2::new(yaw.cos(), yaw.sin()) * ahead;
    [xy.x, xy.y, yaw]
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    fn standing_at_origin() -> PoseState {
        PoseState::from_local(&[Quat::IDENTITY; crate::skeleton::JOINT_COUNT], Vec3::new(0.0, 0.0, 0.9), None, 30.0)
    }

    #[test]
    fn a_click_puts_the_wrists_on_their_sides_of_the_walking_direction() {
        let s = standing_at_origin();
        let joints = [true, false, false, false, true, true];
        let heights = [0.9, 0.0, 0.0, 0.0, 1.1, 1.3];
        let g = click_goals(&s, Vec2::new(3.0, 0.0), &joints, &heights).expect("goals");
        let at = |slot: usize| g.goals[slot].expect("goal").position_in_world;
        assert_eq!(at(0), Vec3::new(3.0, 0.0, 0.9));
        assert!(at(4).y > 0.2 && at(5).y < -0.2, "left wrist left (+Y), right wrist right");
        assert_eq!((at(4).z, at(5).z), (1.1, 1.3));
        assert!(g.goals[1].is_none() && g.goals[3].is_none());
        let bad = click_goals(&s, Vec2::new(3.0, 0.0), &joints, &[f32::NAN; 6]);
        assert!(matches!(bad, Err(SteeringError::NonFinite { .. })));
    }

    #[test]
    fn a_click_near_the_horizon_is_brought_within_reach() {
        let s = standing_at_origin();
        let (near, clamped) = clamped_click(&s, Vec2::new(3.0, 4.0));
        assert!(!clamped && near == Vec2::new(3.0, 4.0));
        let (far, clamped) = clamped_click(&s, Vec2::new(87.0, 0.0));
        assert!(clamped && (far.length() - MAX_CLICK_DISTANCE_M).abs() < 1e-4 && far.x > 0.0);
    }

    #[test]
    fn steering_leads_the_pelvis_and_stops_on_a_zero_direction() {
        let s = standing_at_origin();
        let g = steer_goals(&s, Vec2::new(0.0, 2.0), 1.5).expect("goals");
        let p = g.goals[0].expect("pelvis goal").position_in_world;
        assert!((p.truncate() - Vec2::new(0.0, 1.5)).length() < 1e-5 && (p.z - 0.9).abs() < 1e-5);
        assert_eq!(g.desired_heading_in_world, Some(Vec2::Y));
        assert!(steer_goals(&s, Vec2::ZERO, 1.5).is_none());
        assert!(steer_goals(&s, Vec2::new(f32::NAN, 1.0), 1.5).is_none());
        let far = steer_goals(&s, Vec2::X, 100.0).expect("goals").goals[0].expect("goal").position_in_world;
        assert!((far.x - STEER_LEAD_M.1).abs() < 1e-5);
        assert_eq!(root_ahead(&s, f32::INFINITY), [0.0, 0.0, 0.0]);
        assert_eq!(root_ahead(&s, 2.0), [2.0, 0.0, 0.0]);
    }
}
