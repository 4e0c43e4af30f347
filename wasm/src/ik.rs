//! Inverse kinematics on world transforms, outputs first, as Holden's Motion-Matching writes it: a two-bone solve
//! (hip–knee–ankle, shoulder–elbow–wrist) that keeps bone lengths and bends toward the pose's own middle joint,
//! and a look-at that turns a bone toward a point.

use glam::{Quat, Vec3};

/// Bones shorter than this, or a reach this long, are degenerate (zero-length or hostile rigs): the solve then
/// leaves the chain as it is.
const MIN_BONE_M: f32 = 1e-4;
const MAX_REACH_M: f32 = 1e4;

/// Middle joint of a two-bone chain from `start` (bone lengths `l1`, `l2`) reaching for `target`, bending
/// toward `pole`; the reach is clamped to what the chain spans, less `slack_m` of the full stretch so that a
/// straight limb keeps a little bend. Degenerate chains return `pole` unchanged.
pub fn middle_joint(start: Vec3, target: Vec3, pole: Vec3, l1: f32, l2: f32, slack_m: f32) -> Vec3 {
    let Some(u) = (target - start).try_normalize() else {
        return pole;
    };
    let lo = (l1 - l2).abs() + 1e-5;
    let hi = l1 + l2 - slack_m.max(1e-5);
    let sane = l1 > MIN_BONE_M && l2 > MIN_BONE_M && lo < hi && hi < MAX_REACH_M;
    if !(sane && start.is_finite() && target.is_finite() && pole.is_finite()) {
        return pole;
    }
    let d = (target - start).length().max(lo).min(hi);
    let cos_a = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).max(-1.0).min(1.0);
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    let to_pole = pole - start;
    let v = (to_pole - u * u.dot(to_pole)).try_normalize().unwrap_or_else(|| u.any_orthonormal_vector());
    start + l1 * (cos_a * u + sin_a * v)
}

/// A solved two-bone chain: new world rotations of its root and middle joints and new world positions of the
/// middle and end joints. The end joint keeps its world rotation, so whatever hangs from it moves rigidly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBone {
    pub root_rotation: Quat,
    pub mid_rotation: Quat,
    pub mid_position: Vec3,
    pub end_position: Vec3,
}

/// Two-bone IK on world transforms: the chain root → mid → end (positions and world rotations of root and
/// mid, whose rotations carry the two bones) reaches for `target`, bending toward where the middle joint is
/// now. None when the chain is degenerate (the caller keeps the pose).
pub fn two_bone(
    root: Vec3,
    mid: Vec3,
    end: Vec3,
    root_rotation: Quat,
    mid_rotation: Quat,
    target: Vec3,
    slack_m: f32,
) -> Option<TwoBone> {
    let (l1, l2) = ((mid - root).length(), (end - mid).length());
    let new_mid = middle_joint(root, target, mid, l1, l2, slack_m);
    let root_turn = Quat::from_rotation_arc((mid - root).try_normalize()?, (new_mid - root).try_normalize()?);
    let new_root_rotation = (root_turn * root_rotation).normalize();
    // The lower bone as the root's turn carried it, then turned onto the target (clamped to its length).
    let lower = root_turn * (end - mid);
    // Aim at the target moved into reach, so an unreachable one leaves the limb pointing straight at it.
    let reach = (target - root).length().min(l1 + l2 - slack_m.max(1e-5));
    let aim = root + (target - root).try_normalize()? * reach;
    let toward = (aim - new_mid).try_normalize()?;
    let mid_turn = Quat::from_rotation_arc(lower.try_normalize()?, toward);
    let result = TwoBone {
        root_rotation: new_root_rotation,
        mid_rotation: (mid_turn * root_turn * mid_rotation).normalize(),
        mid_position: new_mid,
        end_position: new_mid + toward * l2,
    };
    let finite = result.root_rotation.is_finite() && result.mid_rotation.is_finite() && result.end_position.is_finite();
    finite.then_some(result)
}

/// `rotation` turned by the arc that takes the bone direction `from_dir` onto `to_dir`, by `weight` (0 = as
/// it is, 1 = fully). Degenerate directions leave it unchanged.
pub fn look_at(rotation: Quat, from_dir: Vec3, to_dir: Vec3, weight: f32) -> Quat {
    match (from_dir.try_normalize(), to_dir.try_normalize()) {
        (Some(a), Some(b)) if weight.is_finite() => {
            let turn = Quat::IDENTITY.slerp(Quat::from_rotation_arc(a, b), weight.max(0.0).min(1.0));
            (turn * rotation).normalize()
        }
        _ => rotation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reachable_target_is_reached_with_the_bone_lengths_kept() {
        let (root, mid, end) = (Vec3::ZERO, Vec3::new(0.0, 0.0, -0.4), Vec3::new(0.0, 0.0, -0.8));
        let target = Vec3::new(0.2, 0.0, -0.6);
        let s = two_bone(root, mid, end, Quat::IDENTITY, Quat::IDENTITY, target, 0.0).expect("solves");
        assert!(s.end_position.distance(target) < 1e-4, "{:?}", s.end_position);
        assert!(((s.mid_position - root).length() - 0.4).abs() < 1e-4);
        assert!(((s.end_position - s.mid_position).length() - 0.4).abs() < 1e-4);
        // The rotations carry the bones: the root's rotation turns the rest upper bone onto the solved one.
        let upper = s.root_rotation * (mid - root);
        assert!((root + upper).distance(s.mid_position) < 1e-4);
        let lower = s.mid_rotation * (end - mid);
        assert!((s.mid_position + lower).distance(s.end_position) < 1e-4);
    }

    #[test]
    fn an_unreachable_target_stretches_toward_it_and_keeps_the_slack() {
        let (root, mid, end) = (Vec3::ZERO, Vec3::new(0.3, 0.0, -0.3), Vec3::new(0.0, 0.0, -0.8));
        let target = Vec3::new(0.0, 0.0, -5.0);
        let s = two_bone(root, mid, end, Quat::IDENTITY, Quat::IDENTITY, target, 0.01).expect("solves");
        let reach = s.end_position.length();
        let full = (mid - root).length() + (end - mid).length();
        assert!(reach < full && reach > full - 0.02, "{reach} of {full}");
        assert!(s.end_position.normalize().dot(Vec3::NEG_Z) > 0.999);
    }

    #[test]
    fn degenerate_chains_are_left_alone() {
        let z = Vec3::ZERO;
        assert!(two_bone(z, z, Vec3::X, Quat::IDENTITY, Quat::IDENTITY, Vec3::Y, 0.0).is_none());
        let nan = Vec3::splat(f32::NAN);
        assert!(two_bone(z, Vec3::X, Vec3::X * 2.0, Quat::IDENTITY, Quat::IDENTITY, nan, 0.0).is_none());
        assert_eq!(middle_joint(z, Vec3::X, Vec3::Y, 0.0, 1.0, 0.0), Vec3::Y);
    }

    #[test]
    fn look_at_turns_by_its_weight() {
        let full = look_at(Quat::IDENTITY, Vec3::X, Vec3::Y, 1.0);
        assert!((full * Vec3::X).distance(Vec3::Y) < 1e-5);
        let half = look_at(Quat::IDENTITY, Vec3::X, Vec3::Y, 0.5);
        assert!(((half * Vec3::X).angle_between(Vec3::X) - std::f32::consts::FRAC_PI_4).abs() < 1e-4);
        assert_eq!(look_at(Quat::IDENTITY, Vec3::ZERO, Vec3::Y, 1.0), Quat::IDENTITY);
    }

    #[test]
    fn degenerate_two_bone_chains_keep_the_pole() {
        let (start, end, pole) = (Vec3::ZERO, Vec3::new(0.0, 0.0, -0.5), Vec3::new(0.1, 0.0, -0.4));
        // A zero-length, huge or non-finite bone leaves no reach range to clamp to (a panic natively, a trap in WASM).
        for (l1, l2) in [(0.45, 0.0), (0.0, 0.45), (1e-7, 0.0), (f32::NAN, 0.4), (f32::INFINITY, 0.4), (9e30, 9e30)] {
            assert_eq!(middle_joint(start, end, pole, l1, l2, 0.0), pole, "{l1} {l2}");
        }
        assert_eq!(middle_joint(Vec3::NAN, end, pole, 0.4, 0.4, 0.0), pole);
        let knee = middle_joint(start, end, pole, 0.4, 0.4, 0.0);
        assert!((knee.length() - 0.4).abs() < 1e-4 && (knee - end).length() > 0.39, "{knee}");
    }
}
