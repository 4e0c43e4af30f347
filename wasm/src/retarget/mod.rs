//! Retargeting: maps any humanoid rig onto the canonical 22-joint rig (supplementary A, "a unified
//! representation") by joint names, then solves canonical rotations that reproduce the source's joint positions,
//! re-grounds the result and plants its contact feet ([`crate::ground`]).
//!
//! `rig` finds where each canonical joint is on the source ([`detect`]); `solve` turns those points into
//! canonical rotations ([`retarget`]) and puts them on the canonical proportions ([`with_canonical_proportions`]).
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use thiserror::Error;

mod rig;
mod solve;

pub use crate::ground::{contact_heights, plant_feet, PlantReport, CONTACT_BAND_M, CONTACT_SPEED_M_PER_S};
pub use rig::{detect, source_targets, RigMapping, SourcePoint};
pub use solve::{retarget, retarget_with, with_canonical_proportions, RetargetOptions};

#[derive(Debug, Error, PartialEq)]
pub enum RetargetError {
    #[error("unknown rig: could not map canonical joints {}", .0.join(", "))]
    Unmapped(Vec<String>),
    #[error("the mapping was detected on a different skeleton")]
    MappingMismatch,
    #[error("the motion has no frames")]
    NoFrames,
    #[error("frame {0}: a joint position is not finite")]
    NonFinite(usize),
    #[error("degenerate skeleton: {0}")]
    Degenerate(String),
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};

    use super::rig::{name_key, Side};
    use super::*;
    use crate::motion::{Joint, Motion};
    use crate::skeleton::{self, CanonicalJoint as C, JOINT_COUNT};

    /// Role names in storage order: pelvis, spine joints…, neck, head, then per side collar, shoulder, elbow,
    /// wrist, hip, knee, ankle, toe. Positions are an A-pose (arms 45° down), Z-up, metres.
    fn rig(pelvis: &str, spine: &[&str], neck: &str, head: &str, side: impl Fn(&str, bool) -> String) -> Motion {
        let mut joints: Vec<Joint> = Vec::new();
        let mut world: Vec<Vec3> = Vec::new();
        let mut add = |name: String, parent: Option<usize>, at: Vec3| {
            let offset = parent.map_or(at, |p| at - world[p]);
            joints.push(Joint { name, parent, offset_in_parent_m: offset });
            world.push(at);
            joints.len() - 1
        };
        let root = add(pelvis.to_string(), None, Vec3::new(0.0, 0.0, 0.95));
        let mut top = root;
        for (k, s) in spine.iter().enumerate() {
            top = add(s.to_string(), Some(top), Vec3::new(0.0, 0.0, 1.05 + 0.1 * k as f32));
        }
        let neck_j = add(neck.to_string(), Some(top), Vec3::new(0.0, 0.0, 1.45));
        add(head.to_string(), Some(neck_j), Vec3::new(0.0, 0.0, 1.55));
        let a = std::f32::consts::FRAC_1_SQRT_2;
        for left in [true, false] {
            let y = if left { 1.0 } else { -1.0 };
            let collar = add(side("collar", left), Some(top), Vec3::new(0.0, 0.03 * y, 1.42));
            let shoulder = add(side("shoulder", left), Some(collar), Vec3::new(0.0, 0.18 * y, 1.40));
            let elbow =
                add(side("elbow", left), Some(shoulder), Vec3::new(0.0, (0.18 + 0.28 * a) * y, 1.40 - 0.28 * a));
            add(side("wrist", left), Some(elbow), Vec3::new(0.0, (0.18 + 0.53 * a) * y, 1.40 - 0.53 * a));
            let hip = add(side("hip", left), Some(root), Vec3::new(0.0, 0.09 * y, 0.88));
            let knee = add(side("knee", left), Some(hip), Vec3::new(0.01, 0.1 * y, 0.47));
            let ankle = add(side("ankle", left), Some(knee), Vec3::new(0.0, 0.1 * y, 0.08));
            add(side("toe", left), Some(ankle), Vec3::new(0.13, 0.1 * y, 0.02));
        }
        animate(joints)
    }

    /// Two seconds of smooth motion on every joint plus a walking root.
    fn animate(joints: Vec<Joint>) -> Motion {
        let n = joints.len();
        let frames = 60;
        let mut local_rotations = Vec::with_capacity(frames * n);
        let mut local_translations = Vec::with_capacity(frames * n);
        for f in 0..frames {
            let t = f as f32 / 30.0;
            for (j, joint) in joints.iter().enumerate() {
                let phase = t * 3.0 + j as f32;
                let axis = Vec3::new(phase.sin(), (1.3 * phase).cos(), 0.5).normalize();
                // Spine joints bend less each, as in a real back.
                let lower = joint.name.to_ascii_lowercase();
                let spine = ["spine", "chest", "abdomen"].iter().any(|s| lower.contains(s));
                let amplitude = if spine { 0.12 } else { 0.35 };
                local_rotations.push(Quat::from_axis_angle(axis, amplitude * (2.0 * t + j as f32).sin()));
                let moving = if joint.parent.is_none() { Vec3::new(1.2 * t, 0.0, 0.0) } else { Vec3::ZERO };
                local_translations.push(joint.offset_in_parent_m + moving);
            }
        }
        Motion { joints, frame_time_secs: 1.0 / 30.0, frame_count: frames, local_rotations, local_translations }
    }

    /// Max distance between retargeted joints and the scaled source points, after the vertical re-grounding.
    fn max_error(source: &Motion) -> (String, f32) {
        let mapping = detect(source).unwrap();
        let out = retarget(source, &mapping).unwrap();
        let targets = source_targets(source, &mapping).unwrap();
        let fk = out.world_positions();
        let shift = fk[0] - targets[0];
        let error = fk
            .iter()
            .zip(&targets)
            .enumerate()
            .filter(|(i, _)| !matches!(mapping.points[i % JOINT_COUNT], SourcePoint::Between { .. }))
            .map(|(_, (a, b))| (*a - *b - shift).length())
            .fold(0.0, f32::max);
        (mapping.rig, error)
    }

    #[test]
    fn names_normalise_to_side_and_core() {
        assert_eq!(name_key("mixamorig:LeftUpLeg"), (Some(Side::Left), "upleg".into()));
        assert_eq!(name_key("upper_arm.L"), (Some(Side::Left), "upperarm".into()));
        assert_eq!(name_key("CC_Base_R_Forearm"), (Some(Side::Right), "forearm".into()));
        assert_eq!(name_key("clavicle_l"), (Some(Side::Left), "clavicle".into()));
        assert_eq!(name_key("lShldr"), (Some(Side::Left), "shldr".into()));
        assert_eq!(name_key("rtibia"), (Some(Side::Right), "tibia".into()));
        assert_eq!(name_key("lowerback"), (None, "lowerback".into()));
        assert_eq!(name_key("Toes_L"), (Some(Side::Left), "toes".into()));
        assert_eq!(name_key("thigh_twist_01_l"), (Some(Side::Left), "thightwist01".into()));
    }

    #[test]
    fn mixamo_rig_is_followed() {
        let m = rig(
            "mixamorig:Hips",
            &["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"],
            "mixamorig:Neck",
            "mixamorig:Head",
            |role, left| {
                let s = if left { "Left" } else { "Right" };
                let part = match role {
                    "collar" => "Shoulder",
                    "shoulder" => "Arm",
                    "elbow" => "ForeArm",
                    "wrist" => "Hand",
                    "hip" => "UpLeg",
                    "knee" => "Leg",
                    "ankle" => "Foot",
                    _ => "ToeBase",
                };
                format!("mixamorig:{s}{part}")
            },
        );
        let (name, error) = max_error(&m);
        assert_eq!(name, "mixamo");
        assert!(error < 0.03, "max error {error}");
    }

    #[test]
    fn rigify_rig_is_followed() {
        let m = rig("hips", &["spine", "chest"], "neck", "head", |role, left| {
            let part = match role {
                "collar" => "shoulder",
                "shoulder" => "upper_arm",
                "elbow" => "forearm",
                "wrist" => "hand",
                "hip" => "thigh",
                "knee" => "shin",
                "ankle" => "foot",
                _ => "toe",
            };
            format!("{part}.{}", if left { "L" } else { "R" })
        });
        let (name, error) = max_error(&m);
        assert_eq!(name, "rigify");
        assert!(error < 0.03, "max error {error}");
    }

    #[test]
    fn unreal_rig_is_followed() {
        let m = rig(
            "pelvis",
            &["spine_01", "spine_02", "spine_03", "spine_04", "spine_05"],
            "neck_01",
            "head",
            |role, left| {
                let part = match role {
                    "collar" => "clavicle",
                    "shoulder" => "upperarm",
                    "elbow" => "lowerarm",
                    "wrist" => "hand",
                    "hip" => "thigh",
                    "knee" => "calf",
                    "ankle" => "foot",
                    _ => "ball",
                };
                format!("{part}_{}", if left { "l" } else { "r" })
            },
        );
        let mapping = detect(&m).unwrap();
        assert_eq!(mapping.source_joints(C::LeftElbow), ["lowerarm_l"]);
        assert_eq!(mapping.source_joints(C::RightCollar), ["clavicle_r"]);
        let (name, error) = max_error(&m);
        assert_eq!(name, "unreal");
        assert!(error < 0.03, "max error {error}");
        // Scaled to the canonical height, standing on the floor.
        let out = retarget(&m, &mapping).unwrap();
        let canonical = with_canonical_proportions(&out);
        let p = canonical.world_positions();
        assert_eq!(canonical.joints, skeleton::canonical_joints());
        let p = &p;
        let lowest = (0..canonical.frame_count)
            .flat_map(|f| skeleton::FOOT_JOINTS.iter().map(move |j| p[f * JOINT_COUNT + j.index()].z))
            .fold(f32::INFINITY, f32::min);
        assert!(lowest > -0.05 && lowest < 0.01, "lowest foot {lowest}");
    }

    #[test]
    fn missing_toes_are_synthesised() {
        let m = rig("hip", &["abdomen", "chest"], "neck", "head", |role, left| {
            let part = match role {
                "collar" => "Collar",
                "shoulder" => "Shldr",
                "elbow" => "ForeArm",
                "wrist" => "Hand",
                "hip" => "Thigh",
                "knee" => "Shin",
                "ankle" => "Foot",
                _ => "Eye",
            };
            format!("{}{part}", if left { "l" } else { "r" })
        });
        let mapping = detect(&m).unwrap();
        assert!(matches!(mapping.points[C::LeftFoot.index()], SourcePoint::Fixed { .. }));
        let (_, error) = max_error(&m);
        assert!(error < 0.03, "max error {error}");
    }

    #[test]
    fn unknown_rig_lists_missing_joints() {
        let m = rig("a", &["b"], "c", "d", |role, left| format!("{role}{}", if left { "A" } else { "B" }));
        match detect(&m) {
            Err(RetargetError::Unmapped(missing)) => {
                assert!(missing.contains(&"neck".to_string()) && missing.contains(&"left_knee".to_string()));
                assert!(missing.contains(&"right_wrist".to_string()), "{missing:?}");
            }
            other => panic!("expected an unmapped-joints error, got {other:?}"),
        }
    }

    #[test]
    fn bad_input_gives_errors_not_panics() {
        let mut m = rig("pelvis", &["spine_01"], "neck_01", "head", |role, left| {
            let part = match role {
                "collar" => "clavicle",
                "shoulder" => "upperarm",
                "elbow" => "lowerarm",
                "wrist" => "hand",
                "hip" => "thigh",
                "knee" => "calf",
                "ankle" => "foot",
                _ => "ball",
            };
            format!("{part}_{}", if left { "l" } else { "r" })
        });
        let mapping = detect(&m).unwrap();
        // A frame where every joint collapses onto the root: a sane (finite) result.
        let n = m.joint_count();
        for j in 1..n {
            m.local_translations[5 * n + j] = Vec3::ZERO;
        }
        let out = retarget(&m, &mapping).unwrap();
        assert!(out.local_rotations.iter().all(|q| q.is_finite()));
        m.local_rotations[7 * n + 1] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
        assert_eq!(retarget(&m, &mapping), Err(RetargetError::NonFinite(7)));
        let mut other = m.clone();
        other.joints[0].name = "renamed".into();
        assert_eq!(retarget(&other, &mapping), Err(RetargetError::MappingMismatch));
        let mut flat = m.clone();
        for j in &mut flat.joints {
            j.offset_in_parent_m = Vec3::ZERO;
        }
        assert!(matches!(detect(&flat), Err(RetargetError::Degenerate(_))));
        assert_eq!(retarget(&m.slice(0, 0), &mapping), Err(RetargetError::NoFrames));
    }
}
