//! The rotation solve of retargeting (supplementary A, "a unified representation"): canonical rotations that
//! reproduce the source's target points, then the same rotations on the canonical proportions.
//!
//! The solve is position based, so rest poses (T-pose, A-pose, Bandai's bones along local X) do not matter: the
//! source is scaled so that its leg + torso length matches the canonical rig's, the pelvis and upper-chest
//! frames come from the hips / shoulders and the spine, and every other joint turns by the shortest arc from its
//! parent's frame that points its bone at the target (so twist is inherited from the parent and stays smooth).

use glam::{Mat3, Quat, Vec3};

use super::rig::{sample, RigMapping};
use super::RetargetError;
use crate::ground::{self, plant_feet, Floor};
use crate::ik;
use crate::motion::Motion;
use crate::skeleton::{self, CanonicalJoint as C, JOINT_COUNT, PARENTS};

/// Rotation whose X, Y, Z axes are forward, `left` and up, with up taken from `up_hint` made orthogonal to
/// `left`; `None` when the two are degenerate.
fn frame_from_left_up(left: Vec3, up_hint: Vec3) -> Option<Quat> {
    let y = left.try_normalize()?;
    let z = (up_hint - y * y.dot(up_hint)).try_normalize()?;
    let x = y.cross(z);
    Some(Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize())
}

/// The canonical child whose direction a single-child joint's rotation follows.
fn primary_child(j: usize) -> Option<usize> {
    match j {
        j if j == C::Pelvis.index() || j == C::Spine3.index() => None,
        _ => (0..JOINT_COUNT).find(|&c| PARENTS[c] == Some(j)),
    }
}

/// Solves one frame's world rotations from its targets; `world_rotations` holds the previous frame's and is
/// the fallback for degenerate directions. `branch_frames` (pelvis, spine3), when given, replace the frames
/// built from the hips / shoulders and the spine. Without `offsets` each bone aims from its parent's target;
/// with them it aims from the joint's forward-kinematics position, so an error at a branch point does not carry
/// down the limb (each bone only keeps the error along itself).
fn solve_frame(
    world_rotations: &mut [Quat; JOINT_COUNT],
    targets: &[Vec3],
    rest_directions: &[Vec3; JOINT_COUNT],
    branch_frames: Option<[Quat; 2]>,
    offsets: Option<&[Vec3; JOINT_COUNT]>,
) {
    let t = |j: C| targets[j.index()];
    world_rotations[0] = match branch_frames {
        Some([pelvis, _]) => pelvis,
        None => frame_from_left_up(t(C::LeftHip) - t(C::RightHip), t(C::Spine1) - t(C::Pelvis))
            .unwrap_or(world_rotations[0]),
    };
    let mut positions = [Vec3::ZERO; JOINT_COUNT];
    positions[0] = targets[0];
    for j in 1..JOINT_COUNT {
        let p = PARENTS[j].unwrap_or(0);
        let parent = world_rotations[p];
        positions[j] = match offsets {
            Some(o) => positions[p] + parent * o[j],
            None => targets[j],
        };
        world_rotations[j] = if j == C::Spine3.index() {
            match branch_frames {
                Some([_, chest]) => chest,
                None => frame_from_left_up(t(C::LeftShoulder) - t(C::RightShoulder), t(C::Neck) - t(C::Spine3))
                    .unwrap_or(parent),
            }
        } else if let Some(c) = primary_child(j) {
            let from = parent * rest_directions[c];
            let aim = match offsets {
                // Two-bone solve over spine1 → spine2 → spine3: spine3 lands on its target even when the
                // source bends below spine1 (which the rigid pelvis cannot follow); spine2 bends towards its own
                // target.
                Some(o) if j == C::Spine1.index() => ik::middle_joint(
                    positions[j],
                    t(C::Spine3),
                    t(C::Spine2),
                    o[C::Spine2.index()].length(),
                    o[C::Spine3.index()].length(),
                    0.0,
                ),
                _ => targets[c],
            };
            match (aim - positions[j]).try_normalize() {
                // Shortest arc from the parent's frame: the twist is the parent's.
                Some(to) => (Quat::from_rotation_arc(from, to) * parent).normalize(),
                None => parent,
            }
        } else {
            parent
        };
    }
}

/// Mean of unit quaternions (signs aligned to the first), identity when degenerate.
fn mean_rotation(rotations: impl Iterator<Item = Quat>) -> Quat {
    let mut first: Option<Quat> = None;
    let mut sum = glam::Vec4::ZERO;
    for q in rotations {
        let reference = *first.get_or_insert(q);
        let v = glam::Vec4::from(q);
        sum += if v.dot(glam::Vec4::from(reference)) < 0.0 { -v } else { v };
    }
    match sum.try_normalize() {
        Some(v) => Quat::from_vec4(v),
        None => Quat::IDENTITY,
    }
}

/// Choices of [`retarget_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RetargetOptions {
    /// Run [`plant_feet`] after the solve (the default).
    pub plant_feet: bool,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions { plant_feet: true }
    }
}

/// Retargets `motion` onto the canonical topology with the source's (scaled) bone lengths, re-grounded so the
/// feet stand on z = 0 (see [`ground::reground`]), planted feet on the floor (see [`plant_feet`]).
pub fn retarget(motion: &Motion, mapping: &RigMapping) -> Result<Motion, RetargetError> {
    retarget_with(motion, mapping, RetargetOptions::default())
}

/// [`retarget`] with explicit options.
pub fn retarget_with(motion: &Motion, mapping: &RigMapping, options: RetargetOptions) -> Result<Motion, RetargetError> {
    if motion.frame_count == 0 {
        return Err(RetargetError::NoFrames);
    }
    let (mut targets, source_frames) = sample(motion, mapping)?;
    let frames = motion.frame_count;
    let rest = skeleton::rest_offsets_m();
    let mut rest_directions = [Vec3::ZERO; JOINT_COUNT];
    for j in 0..JOINT_COUNT {
        rest_directions[j] = rest[j].try_normalize().unwrap_or(Vec3::Z);
    }
    // Pass 1: frames from target directions alone. The pelvis and chest frames then become the source's
    // pelvis / chest rotations times a constant calibration (their mean offset from the pass-1 frames), so they
    // turn rigidly with the bones that carry the hips and collars.
    let mut world = vec![Quat::IDENTITY; frames * JOINT_COUNT];
    let mut current = [Quat::IDENTITY; JOINT_COUNT];
    for frame in 0..frames {
        let range = frame * JOINT_COUNT..(frame + 1) * JOINT_COUNT;
        solve_frame(&mut current, &targets[range.clone()], &rest_directions, None, None);
        world[range].copy_from_slice(&current);
    }
    ground::level_toes(&mut targets, &world, motion.frame_time_secs);
    let calibration = |k: usize, j: usize| {
        mean_rotation((0..frames).map(|f| (source_frames[f][k].conjugate() * world[f * JOINT_COUNT + j]).normalize()))
    };
    let (pelvis_calibration, chest_calibration) = (calibration(0, 0), calibration(1, C::Spine3.index()));
    let branch_frames: Vec<[Quat; 2]> = source_frames
        .iter()
        .map(|[p, c]| [(*p * pelvis_calibration).normalize(), (*c * chest_calibration).normalize()])
        .collect();
    for (f, b) in branch_frames.iter().enumerate() {
        world[f * JOINT_COUNT] = b[0];
        world[f * JOINT_COUNT + C::Spine3.index()] = b[1];
    }
    // Offsets: chain bones get their mean length along the canonical rest direction; the branches of the
    // pelvis and the upper chest keep their mean vector in the parent's frame.
    let mut offsets = [Vec3::ZERO; JOINT_COUNT];
    for j in 1..JOINT_COUNT {
        let p = PARENTS[j].unwrap_or(0);
        let mut sum = Vec3::ZERO;
        let mut length = 0.0;
        for frame in 0..frames {
            let d = targets[frame * JOINT_COUNT + j] - targets[frame * JOINT_COUNT + p];
            sum += world[frame * JOINT_COUNT + p].conjugate() * d;
            length += d.length();
        }
        offsets[j] = if primary_child(p) == Some(j) {
            rest_directions[j] * (length / frames as f32)
        } else {
            sum / frames as f32
        };
    }
    // Pass 2: aim every bone from where forward kinematics puts its joint.
    for frame in 0..frames {
        let range = frame * JOINT_COUNT..(frame + 1) * JOINT_COUNT;
        let b = Some(branch_frames[frame]);
        solve_frame(&mut current, &targets[range.clone()], &rest_directions, b, Some(&offsets));
        world[range].copy_from_slice(&current);
    }
    let mut joints = skeleton::canonical_joints();
    for (joint, offset) in joints.iter_mut().zip(offsets) {
        joint.offset_in_parent_m = offset;
    }
    let mut local_rotations = Vec::with_capacity(frames * JOINT_COUNT);
    let mut local_translations = Vec::with_capacity(frames * JOINT_COUNT);
    for frame in 0..frames {
        let w = &world[frame * JOINT_COUNT..(frame + 1) * JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            match PARENTS[j] {
                None => {
                    local_rotations.push(w[j]);
                    local_translations.push(targets[frame * JOINT_COUNT]);
                }
                Some(p) => {
                    local_rotations.push((w[p].conjugate() * w[j]).normalize());
                    local_translations.push(offsets[j]);
                }
            }
        }
    }
    let mut out = Motion {
        joints,
        frame_time_secs: motion.frame_time_secs,
        frame_count: frames,
        local_rotations,
        local_translations,
    };
    ground::reground(&mut out, Floor::FootContacts);
    if options.plant_feet {
        plant_feet(&mut out);
    }
    Ok(out)
}

fn leg_length(offsets: impl Fn(C) -> Vec3) -> f32 {
    0.5 * (offsets(C::LeftKnee).length()
        + offsets(C::LeftAnkle).length()
        + offsets(C::RightKnee).length()
        + offsets(C::RightAnkle).length())
}

/// The same rotations on the canonical rest offsets ([`skeleton::rest_offsets_m`]), the pelvis trajectory scaled
/// by the ratio of leg lengths, re-grounded and the feet planted: what the model trains on. Expects a [`retarget`] output; a
/// motion on another topology is returned unchanged.
pub fn with_canonical_proportions(motion: &Motion) -> Motion {
    let n = motion.joint_count();
    let canonical_topology = n == JOINT_COUNT
        && motion.joints.iter().zip(skeleton::JOINT_NAMES).all(|(j, name)| j.name == name)
        && motion.local_translations.len() >= motion.frame_count * n;
    if !canonical_topology {
        return motion.clone();
    }
    let rest = skeleton::rest_offsets_m();
    let source_leg = leg_length(|j| motion.joints[j.index()].offset_in_parent_m);
    let ratio = if source_leg > 1e-6 { leg_length(|j| rest[j.index()]) / source_leg } else { 1.0 };
    let mut out = motion.clone();
    out.joints = skeleton::canonical_joints();
    for f in 0..motion.frame_count {
        for j in 0..JOINT_COUNT {
            let i = f * n + j;
            out.local_translations[i] = if j == 0 { motion.local_translations[i] * ratio } else { rest[j] };
        }
    }
    ground::reground(&mut out, Floor::FootContacts);
    // New bone lengths move the feet again: plant them on the new floor.
    plant_feet(&mut out);
    out
}
