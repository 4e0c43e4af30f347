//! Real HDM05 ASF/AMC clips: every AMC imports with its actor's skeleton, at human size, and the floor
//! put-down clips bring a hand to the floor.

use std::path::{Path, PathBuf};

use comet::asf;

fn mocap_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("COMET_MOCAP_DIR")?);
    dir.is_dir().then_some(dir)
}

fn amc_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            amc_files(&path, out);
        } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("amc")) {
            out.push(path);
        }
    }
}

/// `HDM_bd_kickLFront1Reps_001_120.amc` → `HDM_bd.asf` in the same folder.
fn skeleton_for(amc: &Path) -> Option<PathBuf> {
    let name = amc.file_name()?.to_str()?;
    let mut parts = name.split('_');
    let (hdm, actor) = (parts.next()?, parts.next()?);
    Some(amc.with_file_name(format!("{hdm}_{actor}.asf")))
}

fn motion_rest_positions(motion: &comet::motion::Motion) -> Vec<glam::Vec3> {
    let mut p = vec![glam::Vec3::ZERO; motion.joint_count()];
    for (j, joint) in motion.joints.iter().enumerate() {
        p[j] = joint.parent.map_or(glam::Vec3::ZERO, |q| p[q]) + joint.offset_in_parent_m;
    }
    p
}

#[test]
fn every_hdm05_clip_imports_at_human_scale() {
    let Some(root) = mocap_dir() else {
        println!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    let dir = root.join("hdm05-jointlearning");
    let mut files = Vec::new();
    amc_files(&dir, &mut files);
    if files.is_empty() {
        println!("skipping: no AMC files under {}", dir.display());
        return;
    }
    assert_eq!(files.len(), 287, "README_SOURCE.txt lists 287 AMC files");
    let mut deposits = 0;
    let mut lowest_hands = Vec::new();
    let mut lowest_pelvis = f32::INFINITY;
    let mut heights = Vec::new();
    for amc in &files {
        let asf_path = skeleton_for(amc).expect("HDM05 file names carry the actor");
        let motion =
            asf::import(&std::fs::read(&asf_path).unwrap(), &std::fs::read(amc).unwrap(), asf::AMC_DEFAULT_FPS)
                .unwrap_or_else(|e| panic!("{}: {e}", amc.display()));
        assert!(motion.frame_count > 10, "{}", amc.display());
        let n = motion.joint_count();
        let p = motion.world_positions();
        let idx = |name: &str| motion.joint_index(name).unwrap_or_else(|| panic!("no joint {name}"));
        let (head, root_j) = (idx("head_end"), idx("root"));
        // Ankles and balls of the feet: a few clips curl the toe tips through the floor (marker noise).
        let feet = [idx("lfoot"), idx("rfoot"), idx("ltoes"), idx("rtoes")];
        let hands = [idx("lhand"), idx("rhand"), idx("lfingers_end"), idx("rfingers_end")];
        let floor = (0..motion.frame_count)
            .flat_map(|f| feet.iter().map(move |&j| f * n + j))
            .map(|i| p[i].z)
            .fold(f32::INFINITY, f32::min);
        // The rest pose (all dofs zero) stands upright: head top above the feet at a human height.
        let rest = motion_rest_positions(&motion);
        let rest_floor = feet.iter().map(|&j| rest[j].z).fold(f32::INFINITY, f32::min);
        let standing_head = rest[head].z - rest_floor;
        assert!((1.5..1.95).contains(&standing_head), "{}: rest head {standing_head:.2} m", amc.display());
        let top = (0..motion.frame_count).map(|f| p[f * n + head].z - floor).fold(f32::NEG_INFINITY, f32::max);
        assert!((1.3..2.3).contains(&top), "{}: head at most {top:.2} m above the floor", amc.display());
        heights.push(standing_head);
        let name = amc.file_name().unwrap().to_string_lossy().to_string();
        if name.contains("depositFloor") {
            deposits += 1;
            let lowest_hand = (0..motion.frame_count)
                .flat_map(|f| hands.iter().map(move |&j| f * n + j))
                .map(|i| p[i].z - floor)
                .fold(f32::INFINITY, f32::min);
            let pelvis_start = p[root_j].z - floor;
            let pelvis_low = (0..motion.frame_count).map(|f| p[f * n + root_j].z - floor).fold(f32::INFINITY, f32::min);

            assert!(lowest_hand < 0.2, "{name}: the hand only gets down to {lowest_hand:.2} m");
            assert!((0.8..1.15).contains(&pelvis_start), "{name}: pelvis starts at {pelvis_start:.2} m");
            lowest_hands.push(lowest_hand);
            lowest_pelvis = lowest_pelvis.min(pelvis_low);
        }
    }
    assert!(deposits >= 30, "expected the 32 floor put-down clips, found {deposits}");
    lowest_hands.sort_by(f32::total_cmp);
    let median_hand = lowest_hands[lowest_hands.len() / 2];
    assert!((-0.01..0.06).contains(&median_hand), "median lowest hand {median_hand:.3} m");
    assert!(lowest_pelvis < 0.55, "no put-down brings the pelvis below {lowest_pelvis:.2} m");
    let mean = heights.iter().sum::<f32>() / heights.len() as f32;
    println!("hdm05: {} clips, {deposits} floor put-downs (median lowest hand {median_hand:.3} m, lowest pelvis {lowest_pelvis:.2} m), mean rest head height {mean:.2} m", files.len());
}
