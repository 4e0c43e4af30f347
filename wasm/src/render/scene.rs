//! What the renderer draws each frame: the pose, the camera, goal markers, joint trails and view toggles.
//!
//! The renderer only reads a `Scene`; the engine and the UI fill it.

use glam::{Quat, Vec3};

use crate::engine::Pose;
use crate::render::camera::OrbitCamera;
use crate::skeleton::{self, CanonicalJoint, JOINT_COUNT};

/// Points kept per trail: 4 s at 30 fps.
pub const TRAIL_CAPACITY: usize = 120;

/// Linear RGBA, 0..1.
pub type Rgba = [f32; 4];

/// A goal of a controlled joint, drawn as a sphere over a ring on the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalMarker {
    pub position_in_world: Vec3,
    pub colour: Rgba,
    /// The goal the engine is pursuing now (drawn bright); others are pending waypoints (drawn dim).
    pub active: bool,
}

/// Recent positions of one controlled joint, a fixed ring buffer (nothing allocates per frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Trail {
    pub joint: CanonicalJoint,
    pub colour: Rgba,
    points_in_world: [Vec3; TRAIL_CAPACITY],
    /// Index of the next write.
    head: usize,
    len: usize,
}

impl Trail {
    pub fn new(joint: CanonicalJoint, colour: Rgba) -> Self {
        Self { joint, colour, points_in_world: [Vec3::ZERO; TRAIL_CAPACITY], head: 0, len: 0 }
    }

    /// Appends the joint's position in `pose`.
    pub fn push_from_pose(&mut self, pose: &Pose) {
        self.push(pose.positions_in_world[self.joint.index()]);
    }

    /// Appends a point, dropping the oldest once full. Non-finite points are skipped, not drawn.
    pub fn push(&mut self, point_in_world: Vec3) {
        if !point_in_world.is_finite() {
            return;
        }
        self.points_in_world[self.head] = point_in_world;
        self.head = (self.head + 1) % TRAIL_CAPACITY;
        self.len = (self.len + 1).min(TRAIL_CAPACITY);
    }

    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Points oldest first.
    pub fn iter_oldest_first(&self) -> impl Iterator<Item = Vec3> + '_ {
        let start = (self.head + TRAIL_CAPACITY - self.len) % TRAIL_CAPACITY;
        (0..self.len).map(move |i| self.points_in_world[(start + i) % TRAIL_CAPACITY])
    }
}

/// Everything one frame draws.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub pose: Pose,
    pub camera: OrbitCamera,
    pub goals: Vec<GoalMarker>,
    pub trails: Vec<Trail>,
    pub show_skeleton: bool,
    pub show_character: bool,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            pose: rest_pose(),
            camera: OrbitCamera::default(),
            goals: Vec::new(),
            trails: Vec::new(),
            show_skeleton: false,
            show_character: true,
        }
    }
}

/// The canonical T-pose standing on the floor (soles at z = 0), world rotations identity.
pub fn rest_pose() -> Pose {
    let offsets = skeleton::rest_offsets_m();
    let mut positions_in_world = [Vec3::ZERO; JOINT_COUNT];
    let mut rotations_in_world = [Quat::IDENTITY; JOINT_COUNT];
    let pelvis = Vec3::new(0.0, 0.0, rest_pelvis_height_m());
    skeleton::forward_kinematics(
        &mut positions_in_world,
        &mut rotations_in_world,
        pelvis,
        &[Quat::IDENTITY; JOINT_COUNT],
        &offsets,
    );
    Pose { frame: 0, positions_in_world, rotations_in_world }
}

/// Pelvis height above the soles in the rest pose (the toes joint lies on the sole).
pub fn rest_pelvis_height_m() -> f32 {
    let o = skeleton::rest_offsets_m();
    -(o[1].z + o[4].z + o[7].z + o[10].z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trail_keeps_the_newest_points_in_order() {
        let mut trail = Trail::new(CanonicalJoint::Pelvis, [1.0; 4]);
        assert!(trail.is_empty());
        for i in 0..(TRAIL_CAPACITY + 5) {
            trail.push(Vec3::new(i as f32, 0.0, 0.0));
        }
        trail.push(Vec3::NAN);
        assert_eq!(trail.len(), TRAIL_CAPACITY);
        let xs: Vec<f32> = trail.iter_oldest_first().map(|p| p.x).collect();
        assert_eq!(xs.first().copied(), Some(5.0));
        assert_eq!(xs.last().copied(), Some((TRAIL_CAPACITY + 4) as f32));
        assert!(xs.windows(2).all(|w| w[1] == w[0] + 1.0));
        trail.clear();
        assert_eq!(trail.iter_oldest_first().count(), 0);
    }

    #[test]
    fn rest_pose_stands_on_the_floor() {
        let pose = rest_pose();
        let toes = pose.positions_in_world[CanonicalJoint::LeftFoot.index()];
        assert!(toes.z.abs() < 1e-6, "{toes}");
        let head = pose.positions_in_world[CanonicalJoint::Head.index()];
        assert!((head.z - skeleton::rest_head_height_m()).abs() < 1e-5);
    }
}
