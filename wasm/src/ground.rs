//! Ground: the floor under a canonical motion and the feet on it (supplementary A.3, "re-ground"): the floor
//! height (from the foot contacts of [`crate::contact`], or the lowest joint), re-grounding onto it, planting each
//! contact foot on it with a two-bone leg solve ([`crate::ik`]), and levelling marker toes before the solve.
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use glam::{Quat, Vec3};

use crate::contact::{self, lowest_joint_of_foot, FEET, PLANTING_THRESHOLDS};
use crate::ik;
use crate::limits;
use crate::motion::Motion;
use crate::skeleton::{CanonicalJoint as C, JOINT_COUNT, PARENTS};

/// A foot joint moving horizontally slower than this is planted (a contact when it is also near the floor):
/// the speed of [`PLANTING_THRESHOLDS`].
pub const CONTACT_SPEED_M_PER_S: f32 = PLANTING_THRESHOLDS.enter_speed_m_per_s;
/// Height band above the floor in which a planted foot joint counts as a contact: the height of
/// [`PLANTING_THRESHOLDS`].
pub const CONTACT_BAND_M: f32 = PLANTING_THRESHOLDS.enter_height_m;

/// Which floor a motion is put on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Floor {
    /// The median height of the foot contacts, so the feet stand on z = 0 where they are planted (the importer's
    /// floor): found from the 5th percentile of the lowest foot joint (so a toe dipping through the floor on a few
    /// frames, marker noise, does not set it) and refined twice; a clip without planted feet keeps the 5th
    /// percentile. Canonical topology only.
    FootContacts,
    /// The lowest joint of the whole clip, so nothing goes under z = 0 (the dataset's floor, A.3). Any topology.
    LowestJoint,
}

/// Shifts the pelvis (the root) vertically so `floor` is at z = 0; returns the floor height it removed, `None`
/// when there was none to find (no finite joint, or [`Floor::FootContacts`] on another topology).
pub fn reground(motion: &mut Motion, floor: Floor) -> Option<f32> {
    let n = motion.joint_count();
    let positions = motion.world_positions();
    let floor_z = match floor {
        Floor::FootContacts if n != JOINT_COUNT || motion.frame_count == 0 => return None,
        Floor::FootContacts => contact_floor(&positions, motion.frame_time_secs)?,
        Floor::LowestJoint => {
            let lowest = positions.iter().map(|p| p.z).filter(|z| z.is_finite()).fold(f32::INFINITY, f32::min);
            Some(lowest).filter(|z| z.is_finite())?
        }
    };
    for f in 0..motion.frame_count {
        motion.local_translations[f * n].z -= floor_z;
    }
    Some(floor_z)
}

/// Calls `visit(frame, foot, joint, position)` for every foot contact of canonical-topology positions (frame-major,
/// `frames × JOINT_COUNT`) on a floor at `floor_z`: the lowest joint of each planted foot, by [`contact`] with
/// [`PLANTING_THRESHOLDS`]. The first frame has no speed, so it is never a contact here (planting fades into it).
fn for_each_contact(
    positions: &[Vec3],
    frame_time_secs: f32,
    floor_z: f32,
    mut visit: impl FnMut(usize, usize, usize, Vec3),
) {
    let mut labels = Vec::new();
    contact::label_above_floor(positions, frame_time_secs.max(1e-6), floor_z, PLANTING_THRESHOLDS, &mut labels);
    for (f, (chunk, planted)) in positions.chunks_exact(JOINT_COUNT).zip(&labels).enumerate().skip(1) {
        let Ok(frame) = <&[Vec3; JOINT_COUNT]>::try_from(chunk) else { continue };
        for (foot, _) in planted.iter().enumerate().filter(|(_, &planted)| planted) {
            let (joint, position) = lowest_joint_of_foot(frame, foot);
            visit(f, foot, joint, position);
        }
    }
}

/// Heights of the foot contacts of canonical-topology positions (frame-major) above `floor_z`, frame by frame,
/// left foot first: written to `out` (cleared first).
pub fn contact_heights(positions: &[Vec3], frame_time_secs: f32, floor_z: f32, out: &mut Vec<f32>) {
    out.clear();
    for_each_contact(positions, frame_time_secs, floor_z, |_, _, _, p| out.push(p.z - floor_z));
}

/// The floor height of canonical-topology positions, as [`Floor::FootContacts`] defines it; `None` without
/// finite feet.
pub fn contact_floor(positions: &[Vec3], frame_time_secs: f32) -> Option<f32> {
    let mut lowest: Vec<f32> = positions
        .chunks_exact(JOINT_COUNT)
        .filter_map(|chunk| <&[Vec3; JOINT_COUNT]>::try_from(chunk).ok())
        .map(contact::lowest_foot_height_m)
        .filter(|z| z.is_finite())
        .collect();
    if lowest.is_empty() {
        return None;
    }
    lowest.sort_by(f32::total_cmp);
    let mut floor = lowest[(lowest.len() - 1) * 5 / 100];
    let mut heights = Vec::new();
    for _ in 0..3 {
        contact_heights(positions, frame_time_secs, floor, &mut heights);
        if heights.is_empty() {
            break;
        }
        heights.sort_by(f32::total_cmp);
        floor += heights[heights.len() / 2];
    }
    Some(floor)
}

/// Hip, knee and ankle of each leg, left then right (the feet of [`FEET`]).
const LEGS: [[C; 3]; 2] = [[C::LeftHip, C::LeftKnee, C::LeftAnkle], [C::RightHip, C::RightKnee, C::RightAnkle]];

/// Frames over which a foot's planting correction fades in before a contact and out after it.
const PLANT_BLEND_FRAMES: usize = 4;

/// A contact deeper than this under the floor is a tracking error rather than a sunk foot: planting leaves it, so
/// every correction stays within the contact band.
const MAX_PLANT_DEPTH_M: f32 = CONTACT_BAND_M;

/// What [`plant_feet`] changed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantReport {
    /// Foot-frames whose leg was moved.
    pub corrected: usize,
    /// Largest vertical correction of an ankle, metres.
    pub max_correction_m: f32,
}

/// Puts each planted foot on the floor: marker-based sources (HDM05, CMU) let a standing toe or heel wander a few
/// centimetres up and down, so one floor height cannot hold every contact. Per frame and foot, a contact
/// ([`for_each_contact`], on z = 0, no deeper than [`MAX_PLANT_DEPTH_M`]) gets the vertical offset that brings its
/// lowest joint to z = 0, faded in and out over [`PLANT_BLEND_FRAMES`] around the contact so nothing pops; a
/// two-bone solve of hip and knee ([`ik::two_bone`], the knee bending toward where it was) moves the ankle by it,
/// and the ankle keeps its world orientation so the toe follows. The motion is canonical-topology.
pub fn plant_feet(motion: &mut Motion) -> PlantReport {
    let n = motion.joint_count();
    let frames = motion.frame_count;
    let mut report = PlantReport::default();
    if n != JOINT_COUNT || frames < 2 {
        return report;
    }
    let positions = motion.world_positions();
    // Raw offsets at the contacts, NaN elsewhere.
    let mut offset = vec![[f32::NAN; 2]; frames];
    for_each_contact(&positions, motion.frame_time_secs, 0.0, |f, foot, _, p| {
        if p.z > -MAX_PLANT_DEPTH_M {
            offset[f][foot] = -p.z;
        }
    });
    let mut world_positions = [Vec3::ZERO; JOINT_COUNT];
    let mut world_rotations = [Quat::IDENTITY; JOINT_COUNT];
    let mut blended = vec![0.0f32; frames];
    for (foot, leg) in LEGS.iter().enumerate() {
        let [hip, knee, ankle] = leg.map(C::index);
        // Fade: a frame near contacts takes the nearest contact's offset, scaled down with the distance.
        for f in 0..frames {
            blended[f] = 0.0;
            if offset[f][foot].is_finite() {
                blended[f] = offset[f][foot];
                continue;
            }
            for d in 1..=PLANT_BLEND_FRAMES {
                let near = [f.checked_sub(d), (f + d < frames).then_some(f + d)]
                    .into_iter()
                    .flatten()
                    .map(|g| offset[g][foot])
                    .find(|o| o.is_finite());
                if let Some(o) = near {
                    blended[f] = o * (1.0 - d as f32 / (PLANT_BLEND_FRAMES + 1) as f32);
                    break;
                }
            }
        }
        for (f, &dz) in blended.iter().enumerate() {
            if dz.abs() < 1e-5 {
                continue;
            }
            motion.world_pose(f, &mut world_positions, &mut world_rotations);
            let goal = world_positions[ankle] + Vec3::Z * dz;
            let Some(solved) = ik::two_bone(
                world_positions[hip],
                world_positions[knee],
                world_positions[ankle],
                world_rotations[hip],
                world_rotations[knee],
                goal,
                0.0,
            ) else {
                continue;
            };
            let parent = world_rotations[PARENTS[hip].unwrap_or(0)];
            let rotations = &mut motion.local_rotations[f * n..(f + 1) * n];
            rotations[hip] = (parent.conjugate() * solved.root_rotation).normalize();
            rotations[knee] = (solved.root_rotation.conjugate() * solved.mid_rotation).normalize();
            rotations[ankle] = (solved.mid_rotation.conjugate() * world_rotations[ankle]).normalize();
            report.corrected += 1;
            report.max_correction_m = report.max_correction_m.max(dz.abs());
        }
    }
    report
}

/// Largest toe correction [`level_toes`] makes, metres.
const MAX_TOE_LEVELLING_M: f32 = 0.025;

/// Marker-based skeletons often plant one foot's toe joint a few centimetres lower than the other's (HDM05,
/// CMU): with a single floor one foot then hovers or sinks at every contact. Each toe target (canonical
/// topology, frame-major) is moved, by a vector fixed in its ankle's frame (`world_rotations`, the first-pass
/// solve), so that the median height of its contacts with the toe as the foot's lowest joint
/// ([`for_each_contact`] on [`contact_floor`]) is the floor; at most [`MAX_TOE_LEVELLING_M`].
pub(crate) fn level_toes(targets: &mut [Vec3], world_rotations: &[Quat], frame_time_secs: f32) {
    let frames = targets.len() / JOINT_COUNT;
    let Some(floor) = contact_floor(targets, frame_time_secs) else {
        return;
    };
    let mut heights = [Vec::new(), Vec::new()];
    let mut planted = [Vec::new(), Vec::new()];
    for_each_contact(targets, frame_time_secs, floor, |f, foot, joint, p| {
        if joint == FEET[foot][1].index() {
            heights[foot].push(p.z - floor);
            planted[foot].push(f);
        }
    });
    for (foot, [ankle, toe]) in FEET.iter().enumerate() {
        let (a, t) = (ankle.index(), toe.index());
        let sorted = &mut heights[foot];
        if sorted.is_empty() {
            continue;
        }
        sorted.sort_by(f32::total_cmp);
        let lift = -limits::clamp_or_lo(sorted[sorted.len() / 2], -MAX_TOE_LEVELLING_M, MAX_TOE_LEVELLING_M);
        let in_ankle =
            mean_direction(planted[foot].iter().map(|&f| world_rotations[f * JOINT_COUNT + a].conjugate() * Vec3::Z));
        let Some(in_ankle) = in_ankle else { continue };
        for f in 0..frames {
            targets[f * JOINT_COUNT + t] += world_rotations[f * JOINT_COUNT + a] * (in_ankle * lift);
        }
    }
}

/// Normalised mean of directions; `None` when they cancel out.
fn mean_direction(directions: impl Iterator<Item = Vec3>) -> Option<Vec3> {
    directions.fold(Vec3::ZERO, |sum, d| sum + d).try_normalize()
}

/// Height of the lowest foot joint of every frame of a canonical-topology motion.
pub fn lowest_foot_heights(motion: &Motion) -> Vec<f32> {
    debug_assert_eq!(motion.joint_count(), JOINT_COUNT);
    motion
        .world_positions()
        .chunks_exact(JOINT_COUNT)
        .filter_map(|chunk| <&[Vec3; JOINT_COUNT]>::try_from(chunk).ok())
        .map(contact::lowest_foot_height_m)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{self, CanonicalJoint as C};

    /// A canonical rest pose standing still with its feet 3 cm under the floor: planting lifts every foot onto
    /// it by bending the knees, and the ankles keep their world orientation.
    #[test]
    fn planting_lifts_sunk_feet_onto_the_floor() {
        let frames = 20;
        let joints = skeleton::canonical_joints();
        let mut still = Motion {
            joints,
            frame_time_secs: 1.0 / 30.0,
            frame_count: frames,
            local_rotations: vec![Quat::IDENTITY; frames * JOINT_COUNT],
            local_translations: (0..frames).flat_map(|_| skeleton::rest_offsets_m()).collect(),
        };
        let lowest = |m: &Motion, f: usize| {
            let p = m.world_positions();
            skeleton::FOOT_JOINTS.iter().map(|j| p[f * JOINT_COUNT + j.index()].z).fold(f32::INFINITY, f32::min)
        };
        let sink = lowest(&still, 0) + 0.03;
        for f in 0..frames {
            still.local_translations[f * JOINT_COUNT].z -= sink;
        }
        assert!((lowest(&still, 5) + 0.03).abs() < 1e-5);
        let before = still.clone();
        let report = plant_feet(&mut still);
        assert_eq!(report.corrected, 2 * (frames - 1) + 2, "every frame of both feet but the first, faded in");
        for f in 1..frames {
            assert!(lowest(&still, f).abs() < 2e-3, "frame {f}: lowest foot joint at {} m", lowest(&still, f));
        }
        let (mut p0, mut r0, mut p1, mut r1) = (
            [Vec3::ZERO; JOINT_COUNT],
            [Quat::IDENTITY; JOINT_COUNT],
            [Vec3::ZERO; JOINT_COUNT],
            [Quat::IDENTITY; JOINT_COUNT],
        );
        before.world_pose(10, &mut p0, &mut r0);
        still.world_pose(10, &mut p1, &mut r1);
        for ankle in [C::LeftAnkle, C::RightAnkle] {
            assert!(r0[ankle.index()].angle_between(r1[ankle.index()]) < 1e-3);
            let moved = p1[ankle.index()] - p0[ankle.index()];
            assert!((moved - Vec3::Z * 0.03).length() < 2e-3, "the ankle moved by {moved:?}");
        }
        assert!(p1[C::LeftKnee.index()].distance(p0[C::LeftKnee.index()]) > 0.01, "the knee bends");
    }
}
