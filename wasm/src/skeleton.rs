//! The canonical 22-joint rig (SMPL-like topology), Z-up, metres, facing +X with its left side on +Y.
//!
//! Every motion the model sees or makes is on this rig (supplementary A: "a unified representation"). The rest
//! pose is a T-pose; bone lengths are the Bandai-Namco rig's OFFSETs (the default training data's skeleton),
//! so they come from our data, not from SMPL.

use glam::{Quat, Vec3};

use crate::motion::{Joint, Motion};

pub const JOINT_COUNT: usize = 22;

/// Canonical joints, in storage order (parents first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CanonicalJoint {
    Pelvis = 0,
    LeftHip,
    RightHip,
    Spine1,
    LeftKnee,
    RightKnee,
    Spine2,
    LeftAnkle,
    RightAnkle,
    Spine3,
    LeftFoot,
    RightFoot,
    Neck,
    LeftCollar,
    RightCollar,
    Head,
    LeftShoulder,
    RightShoulder,
    LeftElbow,
    RightElbow,
    LeftWrist,
    RightWrist,
}

impl CanonicalJoint {
    pub const ALL: [CanonicalJoint; JOINT_COUNT] = [
        Self::Pelvis,
        Self::LeftHip,
        Self::RightHip,
        Self::Spine1,
        Self::LeftKnee,
        Self::RightKnee,
        Self::Spine2,
        Self::LeftAnkle,
        Self::RightAnkle,
        Self::Spine3,
        Self::LeftFoot,
        Self::RightFoot,
        Self::Neck,
        Self::LeftCollar,
        Self::RightCollar,
        Self::Head,
        Self::LeftShoulder,
        Self::RightShoulder,
        Self::LeftElbow,
        Self::RightElbow,
        Self::LeftWrist,
        Self::RightWrist,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        JOINT_NAMES[self.index()]
    }

    pub fn from_name(name: &str) -> Option<Self> {
        JOINT_NAMES.iter().position(|n| *n == name).map(|i| Self::ALL[i])
    }
}

pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
];

/// Parent of each joint; the pelvis has none.
pub const PARENTS: [Option<usize>; JOINT_COUNT] = [
    None,
    Some(0),
    Some(0),
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(9),
    Some(9),
    Some(12),
    Some(13),
    Some(14),
    Some(16),
    Some(17),
    Some(18),
    Some(19),
];

/// The joints an intention can control (supplementary D.2, Figure 1), in the order of the intention tokens.
/// Lengths of the skeleton's bones (each joint to its parent) in `positions_in_world`, metres; 0 for the root.
pub fn bone_lengths_m(positions_in_world: &[glam::Vec3; JOINT_COUNT]) -> [f32; JOINT_COUNT] {
    let mut out = [0.0; JOINT_COUNT];
    for (j, parent) in PARENTS.iter().enumerate() {
        if let Some(p) = parent {
            out[j] = positions_in_world[j].distance(positions_in_world[*p]);
        }
    }
    out
}

pub const CONTROLLABLE_JOINTS: [CanonicalJoint; 6] = [
    CanonicalJoint::Pelvis,
    CanonicalJoint::LeftAnkle,
    CanonicalJoint::RightAnkle,
    CanonicalJoint::Head,
    CanonicalJoint::LeftWrist,
    CanonicalJoint::RightWrist,
];

/// The lowest points of the body, used for grounding and foot-skate metrics.
pub const FOOT_JOINTS: [CanonicalJoint; 4] =
    [CanonicalJoint::LeftAnkle, CanonicalJoint::RightAnkle, CanonicalJoint::LeftFoot, CanonicalJoint::RightFoot];

/// Rest offsets of the canonical T-pose, metres, in the parent's frame (which at rest is the world frame).
///
/// Lengths from the Bandai-Namco rig (cm in the file): hip 2.19 down / 6.47 out, thigh 39.08, shin 40.99,
/// ankle→toes 11.75, hips→spine 15.74, spine→chest 8.98, chest→neck 16.38 (split 40/60 around `spine3`, which
/// Bandai lacks), neck→head 6.46, chest→shoulder 12.99 up / 4.98 out, shoulder→upper arm 5.35, upper arm 24.33,
/// forearm 22.29. The toe bone points forward and down as in a standing foot (ankle ≈ 6 cm above the toes).
pub fn rest_offsets_m() -> [Vec3; JOINT_COUNT] {
    let toes = Vec3::new(0.1010, 0.0, -0.0600);
    [
        Vec3::ZERO,                       // pelvis
        Vec3::new(0.0, 0.0647, -0.0219),  // left_hip
        Vec3::new(0.0, -0.0647, -0.0219), // right_hip
        Vec3::new(0.0, 0.0, 0.1574),      // spine1
        Vec3::new(0.0, 0.0, -0.3908),     // left_knee
        Vec3::new(0.0, 0.0, -0.3908),     // right_knee
        Vec3::new(0.0, 0.0, 0.0898),      // spine2
        Vec3::new(0.0, 0.0, -0.4099),     // left_ankle
        Vec3::new(0.0, 0.0, -0.4099),     // right_ankle
        Vec3::new(0.0, 0.0, 0.0655),      // spine3
        toes,                             // left_foot
        toes,                             // right_foot
        Vec3::new(0.0, 0.0, 0.0983),      // neck
        Vec3::new(0.0, 0.0498, 0.0644),   // left_collar
        Vec3::new(0.0, -0.0498, 0.0644),  // right_collar
        Vec3::new(0.0, 0.0, 0.0646),      // head
        Vec3::new(0.0, 0.0535, 0.0),      // left_shoulder
        Vec3::new(0.0, -0.0535, 0.0),     // right_shoulder
        Vec3::new(0.0, 0.2433, 0.0),      // left_elbow
        Vec3::new(0.0, -0.2433, 0.0),     // right_elbow
        Vec3::new(0.0, 0.2229, 0.0),      // left_wrist
        Vec3::new(0.0, -0.2229, 0.0),     // right_wrist
    ]
}

/// The canonical hierarchy with its rest offsets.
pub fn canonical_joints() -> Vec<Joint> {
    let offsets = rest_offsets_m();
    (0..JOINT_COUNT)
        .map(|j| Joint { name: JOINT_NAMES[j].to_string(), parent: PARENTS[j], offset_in_parent_m: offsets[j] })
        .collect()
}

/// Height of the head joint above the soles when standing in the rest pose, metres: the "canonical height"
/// every source rig is scaled to.
pub fn rest_head_height_m() -> f32 {
    let o = rest_offsets_m();
    let leg = -(o[1].z + o[4].z + o[7].z + o[10].z);
    let torso = o[3].z + o[6].z + o[9].z + o[12].z + o[15].z;
    leg + torso
}

/// An empty canonical motion at `fps`, for builders that push frames.
pub fn empty_motion(fps: f32) -> Motion {
    Motion {
        joints: canonical_joints(),
        frame_time_secs: 1.0 / fps,
        frame_count: 0,
        local_rotations: Vec::new(),
        local_translations: Vec::new(),
    }
}

/// Canonical forward kinematics from local rotations and the pelvis position, with the fixed rest offsets.
/// Outputs first; nothing is allocated.
pub fn forward_kinematics(
    positions_in_world: &mut [Vec3; JOINT_COUNT],
    rotations_in_world: &mut [Quat; JOINT_COUNT],
    pelvis_in_world: Vec3,
    local_rotations: &[Quat; JOINT_COUNT],
    offsets_m: &[Vec3; JOINT_COUNT],
) {
    positions_in_world[0] = pelvis_in_world;
    rotations_in_world[0] = local_rotations[0];
    for j in 1..JOINT_COUNT {
        let p = PARENTS[j].unwrap_or(0);
        positions_in_world[j] = positions_in_world[p] + rotations_in_world[p] * offsets_m[j];
        rotations_in_world[j] = rotations_in_world[p] * local_rotations[j];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_come_first() {
        for (j, p) in PARENTS.iter().enumerate() {
            if let Some(p) = p {
                assert!(*p < j, "joint {j} has parent {p}");
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for j in CanonicalJoint::ALL {
            assert_eq!(CanonicalJoint::from_name(j.name()), Some(j));
        }
    }

    #[test]
    fn rest_pose_is_symmetric_and_human_sized() {
        let o = rest_offsets_m();
        for (l, r) in [(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21)] {
            assert!((o[l] - Vec3::new(o[r].x, -o[r].y, o[r].z)).length() < 1e-6);
        }
        let h = rest_head_height_m();
        assert!((1.2..1.6).contains(&h), "head height {h}");
    }
}
