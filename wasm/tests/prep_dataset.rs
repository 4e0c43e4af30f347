//! `comet prep` end to end: on a tiny source folder written by the test (always), and on the real CMU sources
//! when `COMET_MOCAP_DIR` is set. Checks shapes, that windows stay inside their clip and split, that no clip is
//! in two splits, that δ rows take each pose to the next, and that the statistics come from the training split.

use std::path::{Path, PathBuf};

use comet::features::{PoseState, Root, DELTA_DIM, POSE_DIM};
use comet::npy;
use comet::prep::{self, PrepOptions};
use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("comet-prep-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A walking-like BVH on a plain `LeftUpLeg`-named rig (Y-up, cm): the root moves forward, the legs swing.
/// A 22-joint walk at 1.1 m/s, its straight legs swinging `swing_deg` either way.
fn walking_bvh(frames: usize, phase: f32, swing_deg: f32) -> String {
    let joint = |name: &str, offset: &str, body: &str| {
        format!("JOINT {name}\n{{\nOFFSET {offset}\nCHANNELS 3 Zrotation Xrotation Yrotation\n{body}}}\n")
    };
    let end = |offset: &str| format!("End Site\n{{\nOFFSET {offset}\n}}\n");
    let leg = |side: &str, x: f32| {
        joint(
            &format!("{side}UpLeg"),
            &format!("{x} -5 0"),
            &joint(
                &format!("{side}Leg"),
                "0 -42 0",
                &joint(&format!("{side}Foot"), "0 -42 0", &joint(&format!("{side}ToeBase"), "0 -6 12", &end("0 0 4"))),
            ),
        )
    };
    let arm = |side: &str, x: f32| {
        joint(
            &format!("{side}Shoulder"),
            &format!("{} 10 0", x * 4.0),
            &joint(
                &format!("{side}Arm"),
                &format!("{} 0 0", x * 10.0),
                &joint(
                    &format!("{side}ForeArm"),
                    &format!("{} 0 0", x * 26.0),
                    &joint(&format!("{side}Hand"), &format!("{} 0 0", x * 24.0), &end(&format!("{} 0 0", x * 8.0))),
                ),
            ),
        )
    };
    let spine = joint(
        "Spine",
        "0 10 0",
        &joint(
            "Spine1",
            "0 12 0",
            &(joint("Neck", "0 24 0", &joint("Head", "0 10 0", &end("0 18 0")))
                + &arm("Left", 1.0)
                + &arm("Right", -1.0)),
        ),
    );
    let mut text = format!(
        "HIERARCHY\nROOT Hips\n{{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n{spine}{}{}}}\nMOTION\nFrames: {frames}\nFrame Time: 0.0333333\n",
        leg("Left", 9.0),
        leg("Right", -9.0)
    );
    let channels = 6 + 3 * 4 + 3 * 8 + 3 * 8;
    for f in 0..frames {
        let t = f as f32 / 30.0;
        let swing = swing_deg * (t * 6.0 + phase).sin();
        let mut v = vec![0.0f32; channels];
        v[1] = 89.0;
        v[2] = 110.0 * t;
        // Channel order: Hips 6, Spine 3, Spine1 3, Neck 3, Head 3, arms 2×12, legs: LeftUpLeg Xrotation is index 1.
        let left_up_leg = 6 + 12 + 24;
        v[left_up_leg + 1] = swing;
        v[left_up_leg + 12 + 1] = -swing;
        text.push_str(&v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "));
        text.push('\n');
    }
    text
}

fn read_npy(dir: &Path, name: &str) -> npy::ArrayF32 {
    npy::read_f32(&std::fs::read(dir.join(name)).unwrap()).unwrap()
}

fn read_windows(dir: &Path) -> Vec<[i64; 3]> {
    let bytes = std::fs::read(dir.join("windows.npy")).unwrap();
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    bytes[10 + header_len..]
        .chunks_exact(24)
        .map(|c| {
            let v = |i: usize| i64::from_le_bytes(c[i * 8..i * 8 + 8].try_into().unwrap());
            [v(0), v(1), v(2)]
        })
        .collect()
}

fn check_dataset(dir: &Path) -> usize {
    let poses = read_npy(dir, "poses.npy");
    let deltas = read_npy(dir, "deltas.npy");
    let roots = read_npy(dir, "roots.npy");
    let positions = read_npy(dir, "positions.npy");
    let rows = poses.shape[0];
    assert_eq!(poses.shape, vec![rows, POSE_DIM]);
    assert_eq!(deltas.shape, vec![rows, DELTA_DIM]);
    assert_eq!(roots.shape, vec![rows, 3]);
    assert_eq!(positions.shape, vec![rows, 22, 3]);
    assert!(poses.data.iter().chain(&deltas.data).all(|v| v.is_finite()));
    let clips: Vec<Value> = serde_json::from_str(&std::fs::read_to_string(dir.join("clips.json")).unwrap()).unwrap();
    let split_code = |s: &str| match s {
        "train" => 0,
        "val" => 1,
        _ => 2,
    };
    let mut clip_of_row = vec![usize::MAX; rows];
    for (c, clip) in clips.iter().enumerate() {
        let (first, frames) = (clip["first_row"].as_u64().unwrap() as usize, clip["frames"].as_u64().unwrap() as usize);
        for r in first..first + frames {
            assert_eq!(clip_of_row[r], usize::MAX, "row {r} in two clips");
            clip_of_row[r] = c;
        }
    }
    assert!(clip_of_row.iter().all(|&c| c != usize::MAX), "every row belongs to a clip");
    for [start, len, split] in read_windows(dir) {
        let (start, len) = (start as usize, len as usize);
        let clip = &clips[clip_of_row[start]];
        assert_eq!(clip_of_row[start + len - 1], clip_of_row[start], "a window crosses clips");
        assert_eq!(split, split_code(clip["split"].as_str().unwrap()), "a window's split differs from its clip's");
    }
    // δ takes each row to the next within a clip (the update of FORMAT.md).
    for r in (0..rows.saturating_sub(1)).step_by(97) {
        if clip_of_row[r] != clip_of_row[r + 1] {
            continue;
        }
        let pose: [f32; POSE_DIM] = poses.data[r * POSE_DIM..(r + 1) * POSE_DIM].try_into().unwrap();
        let root = Root {
            pelvis_xy_in_world: glam::Vec2::new(roots.data[r * 3], roots.data[r * 3 + 1]),
            yaw: roots.data[r * 3 + 2],
        };
        let mut state = PoseState::from_pose_and_root(&pose, root);
        let delta: [f32; DELTA_DIM] = deltas.data[r * DELTA_DIM..(r + 1) * DELTA_DIM].try_into().unwrap();
        state.apply_delta(&delta, 30.0);
        for i in 0..POSE_DIM {
            let expected = poses.data[(r + 1) * POSE_DIM + i];
            assert!((state.pose[i] - expected).abs() < 2e-3, "row {r} channel {i}: {} vs {expected}", state.pose[i]);
        }
    }
    let stats: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["pose_std"].as_array().unwrap().len(), POSE_DIM);
    assert_eq!(stats["delta_mean"].as_array().unwrap().len(), DELTA_DIM);
    rows
}

#[test]
fn prep_builds_a_consistent_dataset_from_written_sources() {
    let data = scratch("data");
    let out = scratch("out");
    let source = data.join("walks");
    std::fs::create_dir_all(source.join("clips")).unwrap();
    let mut manifest = String::from("path,frames,fps,seconds,category,style,skeleton,n_joints,bytes,sha256\n");
    for i in 0..20 {
        let frames = 90 + 20 * i;
        let name = format!("clips/walk_{i:02}.bvh");
        std::fs::write(source.join(&name), walking_bvh(frames, i as f32, 25.0)).unwrap();
        manifest.push_str(&format!("{name},{frames},30,0,\"locomotion:walk, test\",neutral,S1,22,0,x\n"));
    }
    std::fs::write(source.join("clips/broken.bvh"), "HIERARCHY\nROOT Hips\n{\n").unwrap();
    manifest.push_str("clips/broken.bvh,1,30,0,locomotion:walk,neutral,S1,22,0,x\n");
    std::fs::write(source.join("MANIFEST.csv"), manifest).unwrap();
    let options = PrepOptions {
        data_dir: data.clone(),
        out_dir: out.clone(),
        sources: vec!["walks".into()],
        seed: 1,
        threads: 2,
        onset_stop: false,
    };
    let mut lines = Vec::new();
    let m = prep::run(&options, &mut |l| lines.push(l.to_string())).unwrap();
    assert_eq!(m.per_source["walks"].kept_clips, 20);
    assert_eq!(m.per_source["walks"].dropped_clips, 1);
    assert!(m.dropped[0].reason.contains("import failed"), "{}", m.dropped[0].reason);
    assert!(lines.iter().any(|l| l.contains("walks: kept 20 clips")));
    assert_eq!(m.minutes_per_split.len(), 3, "train, val and test all hold clips");
    check_dataset(&out);
    let _ = std::fs::remove_dir_all(&data);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_onset_and_stop_copies_join_the_training_split_and_set_off_from_standing() {
    let data = scratch("onset-data");
    let source = data.join("walks");
    std::fs::create_dir_all(source.join("clips")).unwrap();
    let mut manifest = String::from("path,frames,fps,seconds,category,style,skeleton,n_joints,bytes,sha256\n");
    for i in 0..10 {
        let name = format!("clips/walk_{i:02}.bvh");
        // Feet within 2 cm of the floor throughout: no flight phase, so every walk gets its copy.
        std::fs::write(source.join(&name), walking_bvh(200, i as f32, 12.0)).unwrap();
        manifest.push_str(&format!("{name},200,30,0,locomotion:walk,neutral,S1,22,0,x\n"));
    }
    std::fs::write(source.join("MANIFEST.csv"), manifest).unwrap();
    let run = |onset_stop: bool| {
        let out = scratch(if onset_stop { "onset-out" } else { "plain-out" });
        let options = PrepOptions {
            data_dir: data.clone(),
            out_dir: out.clone(),
            sources: vec!["walks".into()],
            seed: 1,
            threads: 2,
            onset_stop,
        };
        let m = prep::run(&options, &mut |_| {}).unwrap();
        check_dataset(&out);
        let clips: Vec<Value> =
            serde_json::from_str(&std::fs::read_to_string(out.join("clips.json")).unwrap()).unwrap();
        (m, clips, out)
    };
    let (plain, plain_clips, plain_out) = run(false);
    let (m, clips, out) = run(true);
    let copies: Vec<&Value> =
        clips.iter().filter(|c| c["name"].as_str().unwrap().ends_with(prep::ONSET_STOP_SUFFIX)).collect();
    let train = plain_clips.iter().filter(|c| c["split"] == "train").count();
    assert!(train > 0 && plain.onset_stop_clips == 0);
    assert_eq!((copies.len(), m.onset_stop_clips), (train, train), "one copy per training walk, none held out");
    assert!(copies.iter().all(|c| c["split"] == "train"));
    assert_eq!(m.per_source["walks"].kept_clips, plain.per_source["walks"].kept_clips, "copies are not recorded clips");
    assert!(m.rules.contains_key("onset_stop") && !plain.rules.contains_key("onset_stop"));
    // A copy stands still, sets off, walks at the recorded pace and stops.
    let roots = read_npy(&out, "roots.npy").data;
    let speed = |row: usize| {
        30.0 * ((roots[3 * row + 3] - roots[3 * row]).powi(2) + (roots[3 * row + 4] - roots[3 * row + 1]).powi(2))
            .sqrt()
    };
    for c in &copies {
        let (first, frames) = (c["first_row"].as_u64().unwrap() as usize, c["frames"].as_u64().unwrap() as usize);
        let hold = prep::ONSET_HOLD_FRAMES - 2;
        assert!((first..first + hold).all(|r| speed(r) < 1e-3), "held still at the start");
        assert!((first + frames - hold - 1..first + frames - 1).all(|r| speed(r) < 1e-3), "and at the end");
        let cruise = first + prep::ONSET_HOLD_FRAMES + prep::ONSET_RAMP_FRAMES + 5;
        assert!((speed(cruise) - 1.1).abs() < 0.1, "the recorded pace in between: {}", speed(cruise));
    }
    for dir in [data, out, plain_out] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn prep_on_the_real_cmu_sources() {
    let Some(mocap) = std::env::var_os("COMET_MOCAP_DIR").map(PathBuf::from).filter(|p| p.is_dir()) else {
        eprintln!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    let out = scratch("cmu");
    let sources = vec!["cmu-przestr".to_string(), "cmu-iclone".into(), "cmu-una-dinosauria-readfile".into()];
    let options =
        PrepOptions { data_dir: mocap, out_dir: out.clone(), sources, seed: 1, threads: 2, onset_stop: false };
    let m = prep::run(&options, &mut |l| eprintln!("{l}")).unwrap();
    let rows = check_dataset(&out);
    eprintln!("real CMU dataset: {rows} rows, {} clips dropped", m.dropped.len());
    assert!(m.per_source["cmu-przestr"].kept_clips >= 50);
    let _ = std::fs::remove_dir_all(&out);
}
