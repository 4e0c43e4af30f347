//! Rig detection (supplementary A, "a unified representation"): where each canonical joint is on a source
//! skeleton, found by joint names, and the source's canonical target points per frame.
//!
//! Detection normalises names (case, `mixamorig:`/`CC_Base_`/`DEF-` prefixes, separators, side markers such as
//! `Left`, `.L`, `_l`, `L_`, a leading `l`/`r`) and looks each canonical joint up in a synonym list. The pelvis is
//! the lowest common ancestor of both hips and the neck; `spine1..3` are points at the canonical arc-length
//! fractions along the source chain from the pelvis to the neck; a missing toe joint is synthesised as a point
//! fixed in the ankle's frame, ahead of and below the ankle in the rest pose (canonical foot shape, scaled).

use glam::{Quat, Vec3};

use super::RetargetError;
use crate::contact;
use crate::limits;
use crate::motion::{Joint, Motion};
use crate::skeleton::{self, CanonicalJoint as C, JOINT_COUNT};

/// Where a canonical joint is on the source skeleton.
#[derive(Clone, Debug, PartialEq)]
pub enum SourcePoint {
    Joint(usize),
    /// A point on the segment from joint `from` to joint `to`, at fraction `t`.
    Between {
        from: usize,
        to: usize,
        t: f32,
    },
    /// A point fixed in `joint`'s frame (a synthesised joint).
    Fixed {
        joint: usize,
        offset_in_joint_m: Vec3,
    },
}

/// The result of [`detect`]: a rig name and, per canonical joint, where it is on the source.
#[derive(Clone, Debug, PartialEq)]
pub struct RigMapping {
    /// "bandai-namco", "cmu-przestr", "cmu-asf", "cmu-motionbuilder", "cmu-bvh11", "mixamo",
    /// "character-creator", "100style", "rigify", "unreal", "canonical" (our own export) or "generic".
    pub rig: String,
    /// Per canonical joint, in canonical order.
    pub points: Vec<SourcePoint>,
    /// Source joint names, to check that a mapping is used on the skeleton it was made for.
    pub source_joint_names: Vec<String>,
    /// Scale applied to source positions so the source's height matches the canonical one.
    pub scale: f32,
    /// Source joints whose rotations carry the pelvis (the hips' common ancestor) and the upper chest (the
    /// shoulders' common ancestor): the canonical pelvis and `spine3` turn rigidly with them, so the hips,
    /// collars and neck stay where the source has them.
    pub pelvis_frame_joint: usize,
    pub chest_frame_joint: usize,
}

impl RigMapping {
    /// Names of the source joints a canonical joint is taken from.
    pub fn source_joints(&self, joint: C) -> Vec<&str> {
        let name = |i: usize| self.source_joint_names.get(i).map(String::as_str).unwrap_or("?");
        match self.points.get(joint.index()) {
            Some(SourcePoint::Joint(i)) => vec![name(*i)],
            Some(SourcePoint::Between { from, to, .. }) => vec![name(*from), name(*to)],
            Some(SourcePoint::Fixed { joint, .. }) => vec![name(*joint)],
            None => Vec::new(),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Side {
    Left,
    Right,
}

/// Synonyms per sided canonical joint, most specific first.
const HIP: &[&str] = &["thigh", "upleg", "upperleg", "femur", "hip"];
const KNEE: &[&str] = &["knee", "shin", "calf", "tibia", "lowerleg", "leg", "loleg"];
const ANKLE: &[&str] = &["ankle", "foot", "talus"];
const TOE: &[&str] = &["toebase", "toe", "toes", "ball"];
const SHOULDER: &[&str] = &["upperarm", "humerus", "shldr", "arm", "uparm", "shoulder"];
const COLLAR: &[&str] = &["collar", "clavicle", "shoulder"];
const ELBOW: &[&str] = &["forearm", "elbow", "lowerarm", "radius", "loarm"];
const WRIST: &[&str] = &["wrist", "hand"];
const NECK: &[&str] = &["lowerneck", "neck", "neck01", "neck1", "necktwist01"];
const HEAD: &[&str] = &["head"];

fn is_sided_core(core: &str) -> bool {
    [HIP, KNEE, ANKLE, TOE, SHOULDER, COLLAR, ELBOW, WRIST].iter().any(|list| list.contains(&core))
}

/// (side, core) of a joint name: lowercased, prefixes and separators removed, the side marker taken out.
pub(super) fn name_key(name: &str) -> (Option<Side>, String) {
    let mut s = name.to_ascii_lowercase();
    if let Some(i) = s.rfind(':') {
        s = s[i + 1..].to_string();
    }
    for prefix in ["mixamorig", "cc_base_", "def-", "def_", "bip001", "bip01", "valvebiped."] {
        if let Some(rest) = s.strip_prefix(prefix) {
            s = rest.to_string();
        }
    }
    let mut side = None;
    let mut core = String::new();
    for token in s.split(|c: char| !c.is_ascii_alphanumeric()).filter(|t| !t.is_empty()) {
        match token {
            "l" | "left" if side.is_none() => side = Some(Side::Left),
            "r" | "right" if side.is_none() => side = Some(Side::Right),
            t => core.push_str(t),
        }
    }
    if side.is_none() {
        if let Some(rest) = core.strip_prefix("left") {
            return (Some(Side::Left), rest.to_string());
        }
        if let Some(rest) = core.strip_prefix("right") {
            return (Some(Side::Right), rest.to_string());
        }
        for (letter, s) in [("l", Side::Left), ("r", Side::Right)] {
            if let Some(rest) = core.strip_prefix(letter) {
                if is_sided_core(rest) {
                    return (Some(s), rest.to_string());
                }
            }
        }
    }
    (side, core)
}

fn rig_name(names: &[String]) -> &'static str {
    let has = |f: &dyn Fn(&str) -> bool| names.iter().any(|n| f(n));
    if crate::skeleton::JOINT_NAMES.iter().all(|c| names.iter().any(|n| n == c)) {
        // Our own export (`comet retarget`, the app's BVH export).
        "canonical"
    } else if has(&|n| n.to_ascii_lowercase().starts_with("mixamorig")) {
        "mixamo"
    } else if has(&|n| n.starts_with("CC_Base_")) {
        "character-creator"
    } else if has(&|n| n == "joint_Root") && has(&|n| n == "UpperArm_L") {
        "bandai-namco"
    } else if has(&|n| n == "lShldr") {
        "cmu-przestr"
    } else if has(&|n| n == "lfemur") {
        "cmu-asf"
    } else if has(&|n| n == "LeftUpLeg") && has(&|n| n == "LHipJoint" || n == "LowerBack") {
        "cmu-motionbuilder"
    } else if has(&|n| n == "LeftHip") && has(&|n| n == "lowerback") {
        "cmu-bvh11"
    } else if has(&|n| n == "Chest4") && has(&|n| n == "LeftToe") {
        "100style"
    } else if has(&|n| n.to_ascii_lowercase().ends_with(".l")) {
        "rigify"
    } else if has(&|n| n == "upperarm_l" || n == "calf_l") {
        "unreal"
    } else if has(&|n| n == "LeftUpLeg") {
        "mixamo"
    } else {
        "generic"
    }
}

fn is_ancestor(joints: &[Joint], ancestor: usize, mut j: usize) -> bool {
    while let Some(p) = joints.get(j).and_then(|x| x.parent) {
        if p == ancestor {
            return true;
        }
        j = p;
    }
    false
}

/// The deepest joint that is `a` or above it and also `b` or above it.
fn common_ancestor(joints: &[Joint], a: usize, b: usize) -> Option<usize> {
    let mut cur = Some(a);
    while let Some(x) = cur {
        if x == b || is_ancestor(joints, x, b) {
            return Some(x);
        }
        cur = joints.get(x).and_then(|j| j.parent);
    }
    None
}

/// Joint chain from `ancestor` down to `j`, both included; `None` when `ancestor` is not above `j`.
fn chain(joints: &[Joint], ancestor: usize, j: usize) -> Option<Vec<usize>> {
    let mut out = vec![j];
    let mut cur = j;
    while cur != ancestor {
        cur = joints.get(cur)?.parent?;
        out.push(cur);
    }
    out.reverse();
    Some(out)
}

/// Rest-pose world positions (all local rotations identity).
fn rest_positions(joints: &[Joint]) -> Vec<Vec3> {
    let mut p = vec![Vec3::ZERO; joints.len()];
    for (j, joint) in joints.iter().enumerate() {
        p[j] = joint.parent.filter(|&q| q < j).map_or(Vec3::ZERO, |q| p[q]) + joint.offset_in_parent_m;
    }
    p
}

fn chain_length(rest: &[Vec3], chain: &[usize]) -> f32 {
    chain.windows(2).map(|w| (rest[w[1]] - rest[w[0]]).length()).sum()
}

/// Canonical arc-length fractions of spine1, spine2, spine3 between the pelvis and the neck.
fn canonical_spine_fractions() -> [f32; 3] {
    let o = skeleton::rest_offsets_m();
    let lengths = [o[C::Spine1.index()].length(), o[C::Spine2.index()].length(), o[C::Spine3.index()].length()];
    let total = lengths.iter().sum::<f32>() + o[C::Neck.index()].length();
    [lengths[0] / total, (lengths[0] + lengths[1]) / total, (lengths[0] + lengths[1] + lengths[2]) / total]
}

/// Leg (thigh + shin) + torso (pelvis → neck → head) length, the height measure matched by scaling.
fn canonical_height_measure() -> f32 {
    let o = skeleton::rest_offsets_m();
    let l = |j: C| o[j.index()].length();
    l(C::LeftKnee) + l(C::LeftAnkle) + l(C::Spine1) + l(C::Spine2) + l(C::Spine3) + l(C::Neck) + l(C::Head)
}

/// Finds where each canonical joint is on `motion`'s skeleton.
pub fn detect(motion: &Motion) -> Result<RigMapping, RetargetError> {
    let joints = &motion.joints;
    let keys: Vec<(Option<Side>, String)> = joints.iter().map(|j| name_key(&j.name)).collect();
    let mut used = vec![false; joints.len()];
    let mut find = |side: Option<Side>, synonyms: &[&str], below: Option<usize>| -> Option<usize> {
        for syn in synonyms {
            let hit = keys.iter().enumerate().position(|(i, (s, core))| {
                !used[i] && *s == side && core == syn && below.is_none_or(|b| is_ancestor(joints, b, i))
            });
            if let Some(i) = hit {
                used[i] = true;
                return Some(i);
            }
        }
        None
    };
    let mut found: [Option<usize>; JOINT_COUNT] = [None; JOINT_COUNT];
    for (side, hip, knee, ankle, toe, collar, shoulder, elbow, wrist) in [
        (
            Side::Left,
            C::LeftHip,
            C::LeftKnee,
            C::LeftAnkle,
            C::LeftFoot,
            C::LeftCollar,
            C::LeftShoulder,
            C::LeftElbow,
            C::LeftWrist,
        ),
        (
            Side::Right,
            C::RightHip,
            C::RightKnee,
            C::RightAnkle,
            C::RightFoot,
            C::RightCollar,
            C::RightShoulder,
            C::RightElbow,
            C::RightWrist,
        ),
    ] {
        let s = Some(side);
        found[hip.index()] = find(s, HIP, None);
        found[knee.index()] = find(s, KNEE, found[hip.index()]);
        found[ankle.index()] = find(s, ANKLE, found[knee.index()]);
        found[toe.index()] = find(s, TOE, found[ankle.index()]);
        found[shoulder.index()] = find(s, SHOULDER, None);
        found[elbow.index()] = find(s, ELBOW, found[shoulder.index()]);
        found[wrist.index()] = find(s, WRIST, found[elbow.index()]);
        // The collar must sit above the shoulder: `LeftShoulder` is the collar when `LeftArm` exists.
        found[collar.index()] = found[shoulder.index()].and_then(|sh| {
            COLLAR.iter().find_map(|syn| {
                keys.iter()
                    .enumerate()
                    .position(|(i, (ks, core))| *ks == s && core == syn && i != sh && is_ancestor(joints, i, sh))
            })
        });
    }
    found[C::Neck.index()] = find(None, NECK, None);
    found[C::Head.index()] = find(None, HEAD, found[C::Neck.index()]);

    let required = [
        C::LeftHip,
        C::RightHip,
        C::LeftKnee,
        C::RightKnee,
        C::LeftAnkle,
        C::RightAnkle,
        C::Neck,
        C::Head,
        C::LeftShoulder,
        C::RightShoulder,
        C::LeftElbow,
        C::RightElbow,
        C::LeftWrist,
        C::RightWrist,
    ];
    let missing: Vec<String> =
        required.iter().filter(|j| found[j.index()].is_none()).map(|j| j.name().to_string()).collect();
    if !missing.is_empty() {
        return Err(RetargetError::Unmapped(missing));
    }
    let get = |j: C| found[j.index()].unwrap_or(0);
    // Pelvis: the deepest joint above both hips and the neck.
    let (lhip, rhip, neck) = (get(C::LeftHip), get(C::RightHip), get(C::Neck));
    let pelvis = chain(joints, 0, lhip)
        .unwrap_or_default()
        .into_iter()
        .rev()
        .find(|&a| (a == rhip || is_ancestor(joints, a, rhip)) && is_ancestor(joints, a, neck) && a != lhip)
        .ok_or_else(|| RetargetError::Unmapped(vec!["pelvis".into()]))?;
    let rest = rest_positions(joints);
    let spine = chain(joints, pelvis, neck).ok_or_else(|| RetargetError::Unmapped(vec!["spine1".into()]))?;
    let spine_length = chain_length(&rest, &spine);
    // Height measure: thigh + shin (mean of both legs) + pelvis→neck arc + neck→head.
    let leg = |hip: C, knee: C, ankle: C| {
        (rest[get(knee)] - rest[get(hip)]).length() + (rest[get(ankle)] - rest[get(knee)]).length()
    };
    let legs = 0.5 * (leg(C::LeftHip, C::LeftKnee, C::LeftAnkle) + leg(C::RightHip, C::RightKnee, C::RightAnkle));
    let measure = legs + spine_length + (rest[get(C::Head)] - rest[neck]).length();
    if !(measure.is_finite() && measure > 1e-4) {
        return Err(RetargetError::Degenerate(format!("leg + torso length is {measure}")));
    }
    let scale = canonical_height_measure() / measure;
    let pelvis_frame_joint = common_ancestor(joints, lhip, rhip).unwrap_or(pelvis);
    let chest_frame_joint = common_ancestor(joints, get(C::LeftShoulder), get(C::RightShoulder)).unwrap_or(neck);
    let poses = Poses::sample(motion);

    let mut points: Vec<SourcePoint> = (0..JOINT_COUNT).map(|j| SourcePoint::Joint(found[j].unwrap_or(0))).collect();
    points[C::Pelvis.index()] = SourcePoint::Joint(pelvis);
    // The canonical spine1 is rigid with the pelvis (only its rotation is free), so its point must not go past
    // the part of the source spine that moves rigidly with the hips: CMU rigs bend the lower back at the root
    // itself, Character Creator at a waist joint beside the hips' pelvis joint. The bend then goes to spine1.
    let mut rigid_arc = 0.0;
    for w in spine.windows(2) {
        if !poses.is_rigid_in(pelvis_frame_joint, w[1], scale) {
            break;
        }
        rigid_arc += (rest[w[1]] - rest[w[0]]).length();
    }
    for (k, fraction) in canonical_spine_fractions().into_iter().enumerate() {
        let target = if k == 0 { (fraction * spine_length).min(rigid_arc) } else { fraction * spine_length };
        points[[C::Spine1, C::Spine2, C::Spine3][k].index()] = point_at_arc(&spine, &rest, target);
    }

    // Missing toes: a point fixed in the ankle's frame, ahead of and below the ankle with the canonical foot's
    // shape scaled to this leg. Its direction comes from the frames where the ankle stands still low (the foot
    // is flat there): forward is the rest pose's forward as the ankle turns it, levelled. Without such frames,
    // the rest pose is taken to stand with the feet flat and forward.
    let left = (rest[lhip] - rest[rhip]).try_normalize().unwrap_or(Vec3::Y);
    let forward = left.cross(Vec3::Z).try_normalize().unwrap_or(Vec3::X);
    let canonical_toe = skeleton::rest_offsets_m()[C::LeftFoot.index()];
    let toe_in_world = (forward * canonical_toe.x + Vec3::Z * canonical_toe.z) / scale;
    for (toe, ankle) in [(C::LeftFoot, C::LeftAnkle), (C::RightFoot, C::RightAnkle)] {
        if found[toe.index()].is_none() {
            let fitted = poses.flat_foot_offset(get(ankle), forward, canonical_toe, scale);
            points[toe.index()] =
                SourcePoint::Fixed { joint: get(ankle), offset_in_joint_m: fitted.unwrap_or(toe_in_world) };
        }
    }
    // Missing collars: 30% of the way from the neck base to the shoulder.
    for (collar, shoulder) in [(C::LeftCollar, C::LeftShoulder), (C::RightCollar, C::RightShoulder)] {
        if found[collar.index()].is_none() {
            points[collar.index()] = SourcePoint::Between { from: neck, to: get(shoulder), t: 0.3 };
        }
    }
    let source_joint_names: Vec<String> = joints.iter().map(|j| j.name.clone()).collect();
    Ok(RigMapping {
        rig: rig_name(&source_joint_names).to_string(),
        points,
        source_joint_names,
        scale,
        pelvis_frame_joint,
        chest_frame_joint,
    })
}

/// The point at arc length `arc` along `chain` (rest pose), clamped to its ends.
fn point_at_arc(chain: &[usize], rest: &[Vec3], arc: f32) -> SourcePoint {
    let (first, last) = (chain.first().copied().unwrap_or(0), chain.last().copied().unwrap_or(0));
    let mut walked = 0.0;
    for w in chain.windows(2) {
        let len = (rest[w[1]] - rest[w[0]]).length();
        if len > 1e-6 && walked + len >= arc {
            let t = limits::clamp_or_lo((arc - walked) / len, 0.0, 1.0);
            return SourcePoint::Between { from: w[0], to: w[1], t };
        }
        walked += len;
    }
    if arc <= 0.0 {
        SourcePoint::Between { from: first, to: first, t: 0.0 }
    } else {
        SourcePoint::Between { from: last, to: last, t: 0.0 }
    }
}

/// World poses of up to [`Poses::MAX_FRAMES`] frames spread over a clip, for the data-driven parts of
/// [`detect`].
struct Poses {
    joint_count: usize,
    frame_time_secs: f32,
    /// Frame stride between consecutive samples.
    stride: usize,
    positions: Vec<Vec3>,
    rotations: Vec<Quat>,
}

impl Poses {
    const MAX_FRAMES: usize = 600;

    fn sample(motion: &Motion) -> Poses {
        let n = motion.joint_count();
        let usable = motion.local_rotations.len() >= motion.frame_count * n
            && motion.local_translations.len() >= motion.frame_count * n
            && motion.joints.iter().enumerate().all(|(j, joint)| joint.parent.is_none_or(|p| p < j));
        let frames = if usable { motion.frame_count } else { 0 };
        let stride = frames.div_ceil(Self::MAX_FRAMES).max(1);
        let count = frames.div_ceil(stride);
        let mut positions = vec![Vec3::ZERO; count * n];
        let mut rotations = vec![Quat::IDENTITY; count * n];
        for k in 0..count {
            let range = k * n..(k + 1) * n;
            motion.world_pose(k * stride, &mut positions[range.clone()], &mut rotations[range]);
        }
        Poses { joint_count: n, frame_time_secs: motion.frame_time_secs, stride, positions, rotations }
    }

    fn count(&self) -> usize {
        self.positions.len() / self.joint_count.max(1)
    }

    fn at(&self, k: usize, j: usize) -> (Vec3, Quat) {
        let i = k * self.joint_count + j;
        (self.positions.get(i).copied().unwrap_or(Vec3::NAN), self.rotations.get(i).copied().unwrap_or(Quat::NAN))
    }

    /// Whether `joint`'s position stays fixed (within 2 mm after `scale`) in `frame_joint`'s frame; true without
    /// frames (nothing says otherwise).
    fn is_rigid_in(&self, frame_joint: usize, joint: usize, scale: f32) -> bool {
        let local = |k: usize| {
            let (origin, rotation) = self.at(k, frame_joint);
            rotation.conjugate() * (self.at(k, joint).0 - origin) * scale
        };
        let first = local(0);
        (0..self.count()).all(|k| {
            let d = (local(k) - first).length();
            d.is_finite() && d < 2e-3
        })
    }

    /// The toe offset in `ankle`'s frame that puts the canonical foot shape (`canonical_toe`, forward and down,
    /// divided by `scale`) flat on the frames where the ankle stands still near its lowest; `None` without them.
    fn flat_foot_offset(&self, ankle: usize, rest_forward: Vec3, canonical_toe: Vec3, scale: f32) -> Option<Vec3> {
        let count = self.count();
        if count < 2 || !(scale > 0.0) {
            return None;
        }
        let mut heights: Vec<f32> = (0..count).map(|k| self.at(k, ankle).0.z).filter(|z| z.is_finite()).collect();
        heights.sort_by(f32::total_cmp);
        let low = *heights.get(heights.len() / 10)?;
        let dt = self.frame_time_secs * self.stride as f32;
        let mut sum = Vec3::ZERO;
        for k in 1..count {
            let ((p, q), (before, _)) = (self.at(k, ankle), self.at(k - 1, ankle));
            let speed_m_per_s = (p - before).truncate().length() * scale / dt;
            if !contact::is_contact(false, (p.z - low) * scale, speed_m_per_s, contact::FLAT_FOOT_THRESHOLDS) {
                continue;
            }
            let Some(forward) = (q * rest_forward).truncate().try_normalize() else { continue };
            let in_world = (forward.extend(0.0) * canonical_toe.x + Vec3::Z * canonical_toe.z) / scale;
            sum += q.conjugate() * in_world;
        }
        let length = Vec3::new(canonical_toe.x, 0.0, canonical_toe.z).length() / scale;
        sum.try_normalize().map(|d| d * length).filter(|d| d.is_finite())
    }
}

fn point_position(point: &SourcePoint, positions: &[Vec3], rotations: &[Quat]) -> Vec3 {
    let at = |i: usize| positions.get(i).copied().unwrap_or(Vec3::NAN);
    match *point {
        SourcePoint::Joint(i) => at(i),
        SourcePoint::Between { from, to, t } => at(from).lerp(at(to), t),
        SourcePoint::Fixed { joint, offset_in_joint_m } => {
            at(joint) + rotations.get(joint).copied().unwrap_or(Quat::NAN) * offset_in_joint_m
        }
    }
}

/// Canonical joint target positions of every frame (`frame_count * 22`): the mapped source points, scaled by
/// `mapping.scale`, before re-grounding.
pub fn source_targets(motion: &Motion, mapping: &RigMapping) -> Result<Vec<Vec3>, RetargetError> {
    Ok(sample(motion, mapping)?.0)
}

/// Targets (as [`source_targets`]) and the world rotations of the pelvis and chest frame joints per frame.
pub(super) fn sample(motion: &Motion, mapping: &RigMapping) -> Result<(Vec<Vec3>, Vec<[Quat; 2]>), RetargetError> {
    if mapping.points.len() != JOINT_COUNT
        || mapping.source_joint_names.len() != motion.joint_count()
        || motion.joints.iter().zip(&mapping.source_joint_names).any(|(j, n)| &j.name != n)
    {
        return Err(RetargetError::MappingMismatch);
    }
    let n = motion.joint_count();
    if motion.local_rotations.len() < motion.frame_count * n || motion.local_translations.len() < motion.frame_count * n
    {
        return Err(RetargetError::Degenerate("fewer transforms than frames × joints".into()));
    }
    if motion.joints.iter().enumerate().any(|(j, joint)| joint.parent.is_some_and(|p| p >= j)) {
        return Err(RetargetError::Degenerate("joints are not stored parents-first".into()));
    }
    let mut positions = vec![Vec3::ZERO; n];
    let mut rotations = vec![Quat::IDENTITY; n];
    let mut out = Vec::with_capacity(motion.frame_count * JOINT_COUNT);
    let mut frames = Vec::with_capacity(motion.frame_count);
    let rotation = |rotations: &[Quat], j: usize| rotations.get(j).copied().unwrap_or(Quat::NAN);
    for frame in 0..motion.frame_count {
        motion.world_pose(frame, &mut positions, &mut rotations);
        let pair = [rotation(&rotations, mapping.pelvis_frame_joint), rotation(&rotations, mapping.chest_frame_joint)];
        if !pair.iter().all(|q| q.is_finite()) {
            return Err(RetargetError::NonFinite(frame));
        }
        frames.push(pair);
        for point in &mapping.points {
            let p = point_position(point, &positions, &rotations) * mapping.scale;
            if !p.is_finite() {
                return Err(RetargetError::NonFinite(frame));
            }
            out.push(p);
        }
    }
    Ok((out, frames))
}
