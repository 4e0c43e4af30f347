//! Foot contact: which foot is planted, from the height and horizontal speed of its lowest joint with
//! hysteresis (a contact starts low and still and ends only once the foot is clearly up or moving), as motion
//! pipelines label contacts for foot-contact losses and foot locking (MDM §4, Holden's Motion-Matching).

use glam::Vec3;

use crate::skeleton::{CanonicalJoint, FOOT_JOINTS, JOINT_COUNT};

/// The two joints of each foot (ankle, toes), left then right.
pub const FEET: [[CanonicalJoint; 2]; 2] =
    [[CanonicalJoint::LeftAnkle, CanonicalJoint::LeftFoot], [CanonicalJoint::RightAnkle, CanonicalJoint::RightFoot]];

/// Thresholds of the contact detector. A foot enters contact when its lowest joint is below `enter_height_m`
/// and slower than `enter_speed_m_per_s`, and leaves it when it rises above `exit_height_m` or moves faster
/// than `exit_speed_m_per_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactThresholds {
    pub enter_height_m: f32,
    pub exit_height_m: f32,
    pub enter_speed_m_per_s: f32,
    pub exit_speed_m_per_s: f32,
}

/// Chosen on the held-out split of the default data: real planted toes sit at 0–1 cm and move under 0.1 m/s,
/// a swinging foot passes 5 cm within two frames of lift-off.
pub const DEFAULT_THRESHOLDS: ContactThresholds =
    ContactThresholds { enter_height_m: 0.04, exit_height_m: 0.07, enter_speed_m_per_s: 0.3, exit_speed_m_per_s: 0.6 };

/// The importer's set, for finding the floor and planting feet on it ([`crate::ground`]): one band without
/// hysteresis, under 5 cm and slower than 0.2 m/s. It runs on retargeted data whose floor is not yet known, and
/// the median of its contact heights sets that floor, so a contact counts only while the foot is low and nearly
/// still, with no hysteresis to carry it up a rising foot; the real-data retarget test measures planting with it.
pub const PLANTING_THRESHOLDS: ContactThresholds =
    ContactThresholds { enter_height_m: 0.05, exit_height_m: 0.05, enter_speed_m_per_s: 0.2, exit_speed_m_per_s: 0.2 };

/// A source rig's ankle standing flat, for the shape of a synthesised toe: within 3 cm of its low height and
/// slower than 0.2 m/s (heights here are above the ankle's own low, not the floor).
pub const FLAT_FOOT_THRESHOLDS: ContactThresholds =
    ContactThresholds { enter_height_m: 0.03, exit_height_m: 0.03, enter_speed_m_per_s: 0.2, exit_speed_m_per_s: 0.2 };

/// The contact rule itself: whether a foot point at `height_m` above the floor, moving horizontally at
/// `speed_m_per_s`, is in contact, given whether it was in contact the frame before. Non-finite input is never a
/// contact.
pub fn is_contact(was_in_contact: bool, height_m: f32, speed_m_per_s: f32, thresholds: ContactThresholds) -> bool {
    let t = thresholds;
    if !height_m.is_finite() || !speed_m_per_s.is_finite() {
        false
    } else if was_in_contact {
        height_m <= t.exit_height_m && speed_m_per_s <= t.exit_speed_m_per_s
    } else {
        height_m < t.enter_height_m && speed_m_per_s < t.enter_speed_m_per_s
    }
}

/// The lowest joint of foot `foot` (0 left, 1 right) in `frame`: its index and position.
pub fn lowest_joint_of_foot(frame: &[Vec3; JOINT_COUNT], foot: usize) -> (usize, Vec3) {
    let [a, b] = FEET[foot.min(1)];
    let (pa, pb) = (frame[a.index()], frame[b.index()]);
    if pa.z <= pb.z {
        (a.index(), pa)
    } else {
        (b.index(), pb)
    }
}

/// The lowest of the four foot joints in `frame` (the first in [`FOOT_JOINTS`] order on a tie): its
/// index and position; "the lowest point of the body" of the foot-skate metrics.
pub fn lowest_foot_joint(frame: &[Vec3; JOINT_COUNT]) -> (usize, Vec3) {
    let mut best = FOOT_JOINTS[0].index();
    for j in FOOT_JOINTS {
        if frame[j.index()].z < frame[best].z {
            best = j.index();
        }
    }
    (best, frame[best])
}

/// Height of the lowest foot joint in `frame`; NaN joints are skipped (infinity when all are NaN).
pub fn lowest_foot_height_m(frame: &[Vec3; JOINT_COUNT]) -> f32 {
    FOOT_JOINTS.iter().map(|j| frame[j.index()].z).fold(f32::INFINITY, f32::min)
}

/// Streaming contact detection for both feet, one frame at a time (no allocation).
#[derive(Clone, Copy, Debug)]
pub struct ContactDetector {
    pub thresholds: ContactThresholds,
    in_contact: [bool; 2],
    previous: Option<[Vec3; 2]>,
}

impl ContactDetector {
    pub fn new(thresholds: ContactThresholds) -> ContactDetector {
        ContactDetector { thresholds, in_contact: [false; 2], previous: None }
    }

    pub fn reset(&mut self) {
        self.in_contact = [false; 2];
        self.previous = None;
    }

    pub fn in_contact(&self) -> [bool; 2] {
        self.in_contact
    }

    /// Feeds the next frame (world positions, Z-up, `dt_secs` after the previous one) and returns the contact
    /// state of both feet. The first frame has no speed yet and decides by height alone.
    pub fn update(&mut self, frame: &[Vec3; JOINT_COUNT], dt_secs: f32) -> [bool; 2] {
        self.update_above_floor(frame, dt_secs, 0.0)
    }

    /// [`ContactDetector::update`] on a floor at `floor_z` instead of z = 0.
    pub fn update_above_floor(&mut self, frame: &[Vec3; JOINT_COUNT], dt_secs: f32, floor_z: f32) -> [bool; 2] {
        let lowest = [lowest_joint_of_foot(frame, 0).1, lowest_joint_of_foot(frame, 1).1];
        for foot in 0..2 {
            let height_m = lowest[foot].z - floor_z;
            let speed_m_per_s = match self.previous {
                Some(prev) if dt_secs > 0.0 => (lowest[foot] - prev[foot]).truncate().length() / dt_secs,
                _ => 0.0,
            };
            self.in_contact[foot] = is_contact(self.in_contact[foot], height_m, speed_m_per_s, self.thresholds);
        }
        self.previous = Some(lowest);
        self.in_contact
    }
}

/// Contact labels of both feet for a whole motion at `fps` (offline: datasets, metrics).
pub fn label(frames: &[[Vec3; JOINT_COUNT]], fps: f32, thresholds: ContactThresholds) -> Vec<[bool; 2]> {
    let mut detector = ContactDetector::new(thresholds);
    let dt_secs = 1.0 / fps.max(1e-6);
    frames.iter().map(|f| detector.update(f, dt_secs)).collect()
}

/// Contact labels of both feet of canonical-topology positions stored frame-major (`frames × JOINT_COUNT`),
/// `dt_secs` apart, on a floor at `floor_z`: written to `out` (cleared first), one entry per frame.
pub fn label_above_floor(
    positions: &[Vec3],
    dt_secs: f32,
    floor_z: f32,
    thresholds: ContactThresholds,
    out: &mut Vec<[bool; 2]>,
) {
    out.clear();
    let mut detector = ContactDetector::new(thresholds);
    for chunk in positions.chunks_exact(JOINT_COUNT) {
        if let Ok(frame) = <&[Vec3; JOINT_COUNT]>::try_from(chunk) {
            out.push(detector.update_above_floor(frame, dt_secs, floor_z));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_with_feet(left: Vec3, right: Vec3) -> [Vec3; JOINT_COUNT] {
        let mut f = [Vec3::new(0.0, 0.0, 1.0); JOINT_COUNT];
        f[CanonicalJoint::LeftAnkle.index()] = left + Vec3::new(0.0, 0.0, 0.06);
        f[CanonicalJoint::LeftFoot.index()] = left;
        f[CanonicalJoint::RightAnkle.index()] = right + Vec3::new(0.0, 0.0, 0.06);
        f[CanonicalJoint::RightFoot.index()] = right;
        f
    }

    #[test]
    fn a_still_foot_on_the_floor_is_planted_and_a_swinging_one_is_not() {
        let frames: Vec<_> = (0..30)
            .map(|t| {
                let x = t as f32 * 0.04; // 1.2 m/s at 30 fps
                frame_with_feet(Vec3::new(0.0, 0.1, 0.005), Vec3::new(x, -0.1, 0.02))
            })
            .collect();
        let labels = label(&frames, 30.0, DEFAULT_THRESHOLDS);
        assert!(labels.iter().all(|l| l[0]), "the still left foot is planted throughout");
        assert!(labels[1..].iter().all(|l| !l[1]), "the sliding right foot is never planted after frame 0");
    }

    #[test]
    fn hysteresis_keeps_a_contact_through_a_small_rise() {
        let heights = [0.01, 0.01, 0.05, 0.06, 0.05, 0.09, 0.05];
        let frames: Vec<_> =
            heights.iter().map(|&z| frame_with_feet(Vec3::new(0.0, 0.1, z), Vec3::new(0.0, -0.1, 0.3))).collect();
        let left: Vec<bool> = label(&frames, 30.0, DEFAULT_THRESHOLDS).iter().map(|l| l[0]).collect();
        // Held through 5–6 cm, released above 7 cm, and not re-entered at 5 cm (above the entry height).
        assert_eq!(left, [true, true, true, true, true, false, false]);
    }

    #[test]
    fn non_finite_positions_are_never_contacts() {
        let frames = [frame_with_feet(Vec3::splat(f32::NAN), Vec3::new(0.0, 0.0, 0.0))];
        assert_eq!(label(&frames, 30.0, DEFAULT_THRESHOLDS)[0], [false, true]);
    }
}
