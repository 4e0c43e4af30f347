//! Every real clip (BVH and HDM05 AMC) under COMET_MOCAP_DIR retargets onto the canonical rig; on a sample of
//! each rig the canonical joints follow the scaled source within 3 cm and the feet touch the floor at contacts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use comet::motion::Motion;
use comet::skeleton::{self, CanonicalJoint, JOINT_COUNT};
use comet::{asf, bvh, retarget};

fn mocap_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("COMET_MOCAP_DIR")?);
    dir.is_dir().then_some(dir)
}

fn files_with(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            files_with(&path, ext, out);
        } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext)) {
            out.push(path);
        }
    }
}

/// Folder of a clip relative to the mocap root, one or two levels (`styles/100style`).
fn folder_of(root: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path);
    let parts: Vec<_> = rel.iter().map(|p| p.to_string_lossy().to_string()).collect();
    match parts.first().map(String::as_str) {
        Some("styles") => format!("styles/{}", parts.get(1).cloned().unwrap_or_default()),
        Some(first) => first.to_string(),
        None => String::new(),
    }
}

fn import(root: &Path, path: &Path) -> Motion {
    let bytes = std::fs::read(path).unwrap();
    let folder = folder_of(root, path);
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("amc")) {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let actor: Vec<&str> = name.split('_').take(2).collect();
        let asf_path = path.with_file_name(format!("{}.asf", actor.join("_")));
        return asf::import(&std::fs::read(asf_path).unwrap(), &bytes, asf::AMC_DEFAULT_FPS)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    let options = bvh::ImportOptions { root_offset_added: folder == "cmu-iclone", ..Default::default() };
    let motion = bvh::parse(&bytes, &options).unwrap_or_else(|e| panic!("{}: {e}", path.display())).motion;
    // These sources prepend a rest / T-pose frame that is not motion.
    if matches!(folder.as_str(), "cmu-przestr" | "cmu-una-dinosauria-readfile") && motion.frame_count > 1 {
        motion.slice(1, motion.frame_count)
    } else {
        motion
    }
}

/// A foot joint counts as in contact when it moves horizontally slower than this…
const CONTACT_SPEED_M_PER_S: f32 = 0.2;
/// …and is the lower of its foot's two joints, within this of the floor.
const CONTACT_BAND_M: f32 = 0.05;
/// Contact frames must put that joint within this of the floor…
const CONTACT_TOLERANCE_M: f32 = 0.02;
/// …in at least this share of the contact frames of every rig.
const CONTACT_SHARE: f32 = 0.95;
/// Foot planting moves no foot joint further than this from the unplanted solve (the knees bend to do it and
/// move more: reported, not bounded).
const PLANT_LIMIT_M: f32 = 0.06;
/// Mapped joints follow the scaled source within this on every checked frame.
const POSITION_TOLERANCE_M: f32 = 0.03;

#[derive(Default)]
struct RigStats {
    files: usize,
    checked: usize,
    /// Errors of the mapped joints (source joints, or points fixed in a source joint's frame).
    errors_m: Vec<f32>,
    /// Largest error per canonical joint, with the clip it came from.
    worst_per_joint: Vec<(f32, String)>,
    max_spine_error_m: f32,
    /// Largest displacement foot planting made of a foot joint (ankle, toe), and of any other joint (knees).
    max_plant_shift_m: f32,
    max_plant_knee_shift_m: f32,
    /// Heights of the contact joints, on the retarget output and after `with_canonical_proportions`.
    contact_heights_m: Vec<f32>,
    canonical_contact_heights_m: Vec<f32>,
}

/// Foot contacts: per frame and foot, the lower of its ankle and toe joints, when that joint moves horizontally
/// slower than [`CONTACT_SPEED_M_PER_S`] and is below [`CONTACT_BAND_M`]. Returns its heights above z = 0.
fn contact_heights(motion: &Motion) -> Vec<f32> {
    let fk = motion.world_positions();
    let n = JOINT_COUNT;
    let dt = motion.frame_time_secs;
    let mut out = Vec::new();
    for f in 1..motion.frame_count {
        for foot in [
            [CanonicalJoint::LeftAnkle, CanonicalJoint::LeftFoot],
            [CanonicalJoint::RightAnkle, CanonicalJoint::RightFoot],
        ] {
            let z = |j: CanonicalJoint| fk[f * n + j.index()].z;
            let lowest = if z(foot[0]) < z(foot[1]) { foot[0] } else { foot[1] };
            let (now, before) = (fk[f * n + lowest.index()], fk[(f - 1) * n + lowest.index()]);
            let speed = (now - before).truncate().length() / dt;
            if speed < CONTACT_SPEED_M_PER_S && now.z < CONTACT_BAND_M {
                out.push(now.z);
            }
        }
    }
    out
}

/// Position errors against the scaled source, and foot heights at contacts.
fn check(
    name: &str,
    source: &Motion,
    mapping: &retarget::RigMapping,
    out: &Motion,
    canonical: &Motion,
    stats: &mut RigStats,
) {
    let targets = retarget::source_targets(source, mapping).unwrap();
    // Fidelity is the solve's: planting then moves feet toward the floor by a bounded amount, checked apart.
    let unplanted = retarget::retarget_with(source, mapping, retarget::RetargetOptions { plant_feet: false }).unwrap();
    let fk = unplanted.world_positions();
    let planted = out.world_positions();
    for (i, (a, b)) in planted.iter().zip(&fk).enumerate() {
        let shift = a.distance(*b);
        if skeleton::FOOT_JOINTS.iter().any(|j| j.index() == i % JOINT_COUNT) {
            stats.max_plant_shift_m = stats.max_plant_shift_m.max(shift);
        } else {
            stats.max_plant_knee_shift_m = stats.max_plant_knee_shift_m.max(shift);
        }
    }
    // Re-grounding shifts the whole clip vertically; the pelvis follows its target exactly, so frame 0 gives it.
    let shift = fk[0] - targets[0];
    assert!(shift.truncate().length() < 1e-4, "re-grounding moved the clip sideways: {shift:?}");
    stats.worst_per_joint.resize(JOINT_COUNT, (0.0, String::new()));
    for (i, (a, b)) in fk.iter().zip(&targets).enumerate() {
        let e = (*a - (*b + shift)).length();
        let j = i % JOINT_COUNT;
        // spine1..3 are points interpolated along the source spine, not source joints: kept apart.
        if matches!(mapping.points[j], retarget::SourcePoint::Between { .. }) {
            stats.max_spine_error_m = stats.max_spine_error_m.max(e);
            continue;
        }
        stats.errors_m.push(e);
        if e > stats.worst_per_joint[j].0 {
            stats.worst_per_joint[j] = (e, format!("{name} frame {}", i / JOINT_COUNT));
        }
    }
    stats.contact_heights_m.extend(contact_heights(out));
    stats.canonical_contact_heights_m.extend(contact_heights(canonical));
}

/// (share within the tolerance, median, count) of contact heights.
fn contact_summary(heights: &[f32]) -> (f32, f32, usize) {
    let mut sorted = heights.to_vec();
    sorted.sort_by(f32::total_cmp);
    let within = sorted.iter().filter(|z| z.abs() < CONTACT_TOLERANCE_M).count();
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f32::NAN);
    (within as f32 / sorted.len().max(1) as f32, median, sorted.len())
}

#[test]
fn every_real_clip_retargets() {
    let Some(root) = mocap_dir() else {
        println!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    let mut files = Vec::new();
    files_with(&root, "bvh", &mut files);
    files_with(&root.join("hdm05-jointlearning"), "amc", &mut files);
    if files.is_empty() {
        println!("skipping: no BVH/AMC files under {}", root.display());
        return;
    }
    let mut per_folder: BTreeMap<String, usize> = BTreeMap::new();
    let mut per_rig: BTreeMap<String, RigStats> = BTreeMap::new();
    for (i, path) in files.iter().enumerate() {
        let source = import(&root, path);
        let mapping = retarget::detect(&source).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let out = retarget::retarget(&source, &mapping).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(out.frame_count, source.frame_count);
        let canonical = retarget::with_canonical_proportions(&out);
        assert!(canonical.local_translations.iter().all(|t| t.is_finite()), "{}", path.display());
        *per_folder.entry(folder_of(&root, path)).or_default() += 1;
        let stats = per_rig.entry(mapping.rig.clone()).or_default();
        stats.files += 1;
        // Expensive checks on a sample: every file of small sets, one in 25 of the large Bandai set.
        if stats.files <= 40 || i % 25 == 0 {
            stats.checked += 1;
            let name = path.strip_prefix(&root).unwrap_or(path).display().to_string();
            check(&name, &source, &mapping, &out, &canonical, stats);
        }
    }
    for (folder, count) in &per_folder {
        println!("{folder}: {count} clips retargeted");
    }
    let mut failures = Vec::new();
    for (rig, s) in &mut per_rig {
        s.errors_m.sort_by(f32::total_cmp);
        let at = |q: usize| {
            s.errors_m.get((s.errors_m.len() * q / 100).min(s.errors_m.len().saturating_sub(1))).copied().unwrap_or(0.0)
        };
        let max = s.errors_m.last().copied().unwrap_or(0.0);
        let mean = s.errors_m.iter().map(|&e| e as f64).sum::<f64>() / s.errors_m.len().max(1) as f64;
        let (within, median, contacts) = contact_summary(&s.contact_heights_m);
        let (canonical_within, canonical_median, canonical_contacts) = contact_summary(&s.canonical_contact_heights_m);
        println!(
            "{rig}: {} files, {} checked; position error max {:.1} mm, p99 {:.1} mm, p95 {:.1} mm, mean {:.2} mm; \
             spine points max {:.1} mm; foot planting moved feet by at most {:.1} mm, knees by {:.1} mm",
            s.files,
            s.checked,
            1000.0 * max,
            1000.0 * at(99),
            1000.0 * at(95),
            1000.0 * mean,
            1000.0 * s.max_spine_error_m,
            1000.0 * s.max_plant_shift_m,
            1000.0 * s.max_plant_knee_shift_m,
        );
        if s.max_plant_shift_m > PLANT_LIMIT_M {
            failures.push(format!("{rig}: foot planting moved a foot by {:.1} mm", 1000.0 * s.max_plant_shift_m));
        }
        println!(
            "{rig}: contacts {contacts}, {:.1}% within 2 cm (median {:.1} mm); canonical proportions: contacts \
             {canonical_contacts}, {:.1}% within 2 cm (median {:.1} mm)",
            100.0 * within,
            1000.0 * median,
            100.0 * canonical_within,
            1000.0 * canonical_median,
        );
        let mut worst: Vec<(usize, &(f32, String))> = s.worst_per_joint.iter().enumerate().collect();
        worst.sort_by(|a, b| b.1 .0.total_cmp(&a.1 .0));
        for (j, (e, at)) in worst.iter().take(3) {
            println!("{rig}:   worst {} {:.1} mm ({at})", CanonicalJoint::ALL[*j].name(), 1000.0 * e);
        }
        if max >= POSITION_TOLERANCE_M {
            failures.push(format!("{rig}: max position error {:.1} mm", 1000.0 * max));
        }
        if contacts == 0 || within < CONTACT_SHARE {
            failures.push(format!("{rig}: {:.1}% of {contacts} contacts within 2 cm", 100.0 * within));
        }
        if canonical_contacts == 0 || canonical_median.abs() >= CONTACT_TOLERANCE_M {
            failures.push(format!(
                "{rig}: canonical proportions put the median contact at {:.1} mm",
                1000.0 * canonical_median
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(files.len() > 3000, "expected the whole mocap set, found {} clips", files.len());
}
