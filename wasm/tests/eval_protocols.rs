//! Small-trial versions of the four evaluation protocols with the untrained model (machinery, not results):
//! report structure, determinism (same seed → same numbers; the union of shards is the whole run, whatever the
//! thread count), dumps, and real held-out poses when COMET_DATA_DIR names a prepared dataset.

use comet::engine::EngineConfig;
use comet::eval::dataset::Dataset;
use comet::eval::protocol::{self, ModelSource, Protocol, Settings, Setup, Shard};
use comet::eval::report::{self, ModelInfo, Report, RgfInfo};
use comet::eval::{evaluate, Request};
use comet::feedback::FeedbackConfig;

/// A protocol shrunk to a few short clips: one initial pose, one trial.
fn small(protocol: Protocol) -> Settings {
    let mut s = Settings::paper(protocol);
    s.trials = 1;
    s.initial_poses = 1;
    s.target_poses = 1;
    s.clip_frames = 20;
    s.joint_counts = vec![1, 6];
    s.intervals_frames = vec![10, 16];
    s.windows_per_interval = 1;
    s
}

fn request<'a>(settings: Settings, model: &'a ModelSource, shard: Shard, threads: usize) -> Request<'a> {
    Request {
        settings,
        model,
        model_info: ModelInfo { untrained: true, path: None, sha256: None, metadata_sha256: None },
        reference: None,
        rgf: RgfInfo { k: 0, source: "off".into() },
        engine: EngineConfig {
            seed: 1,
            feedback: FeedbackConfig { enabled: false, ..FeedbackConfig::default() },
            latent_scale: 1.0,
            guidance: comet::engine::DEFAULT_GUIDANCE,
            onset: comet::engine::DEFAULT_ONSET,
            intention_gain: comet::engine::DEFAULT_INTENTION_GAIN,
        },
        threads,
        shard,
        dump_dir: None,
        finishing: None,
        commit: "test".into(),
    }
}

fn run(settings: &Settings, setup: &Setup, shard: Shard, threads: usize) -> Report {
    let model = ModelSource::Untrained(7);
    evaluate(&request(settings.clone(), &model, shard, threads), setup, &mut |_| {}).expect("evaluation runs")
}

/// Case selection for the sharding checks: a few of the single-joint grid is plenty.
fn shard_union_is_the_whole(settings: &Settings, setup: &Setup) {
    let whole = run(settings, setup, Shard::WHOLE, 2);
    let a = run(settings, setup, Shard { index: 0, count: 2 }, 1);
    let b = run(settings, setup, Shard { index: 1, count: 2 }, 2);
    assert_eq!(a.cases_run + b.cases_run, whole.cases_run);
    let merged = report::merge(&[b, a]).expect("shards of one run");
    assert_eq!(merged.cases, whole.cases, "{:?}: shards differ from the whole run", settings.protocol);
    // NaN cells (no sample) compare unequal to themselves: compare the JSON.
    assert_eq!(serde_json::to_string(&merged.tables).unwrap(), serde_json::to_string(&whole.tables).unwrap());
}

fn check_structure(r: &Report) {
    assert!(r.warning.as_deref().is_some_and(|w| w.contains("UNTRAINED")));
    assert_eq!(r.cases_run, r.cases.len());
    assert!(!r.tables.is_empty() && !r.choices.is_empty());
    for t in &r.tables {
        assert!(!t.rows.is_empty(), "{}: empty table", t.id);
        for row in &t.rows {
            assert_eq!(row.cells.len(), t.columns.len(), "{} / {}", t.id, row.label);
        }
    }
    for c in &r.cases {
        assert!(c.frames >= 2);
        assert!(!c.reaches.is_empty());
        assert!((0.0..=1.0).contains(&c.foot_skate) && (0.0..=1.0).contains(&c.skating_ratio));
        assert!(c.reaches.iter().all(|x| x.min_distance_m.is_finite() && x.min_distance_m >= 0.0));
        assert!(c.reaches.iter().all(|x| x.success == (x.min_distance_m <= 0.10 + 1e-6)));
    }
    // JSON round trip (NaN cells as null) and Markdown rendering.
    let text = serde_json::to_string(r).unwrap();
    let back: Report = serde_json::from_str(&text).unwrap();
    assert_eq!(back.cases.len(), r.cases.len());
    assert_eq!(back.tables.len(), r.tables.len());
    let md = report::markdown(r);
    assert!(md.contains("UNTRAINED") && md.contains('|'));
}

#[test]
fn single_joint_small_run_is_deterministic_and_shards_add_up() {
    let mut settings = small(Protocol::SingleJoint);
    settings.joints = vec!["right_wrist".into(), "head".into()];
    let setup = Setup::synthetic(&settings);
    let cases = protocol::cases(&settings, &setup).unwrap();
    assert_eq!(cases.len(), 2 * 125);
    // Use a 1/25 shard of the grid as the "whole" run: 10 cases, every angle/height/distance kind.
    let one = run(&settings, &setup, Shard { index: 3, count: 25 }, 2);
    let again = run(&settings, &setup, Shard { index: 3, count: 25 }, 1);
    assert_eq!(one.cases, again.cases, "same seed, different thread count: same numbers");
    assert_eq!(one.cases_run, 10);
    check_structure(&one);
    let per_joint = one.table("per-joint").unwrap();
    assert_eq!(per_joint.rows.iter().map(|r| r.label.as_str()).collect::<Vec<_>>(), ["Head", "R. Wrist", "All"]);
    let mut other_seed = settings.clone();
    other_seed.seed = 2;
    let different = run(&other_seed, &setup, Shard { index: 3, count: 25 }, 2);
    assert_ne!(different.cases, one.cases);
    settings.joints = vec!["right_wrist".into()];
    settings.clip_frames = 8;
    // The whole of a tiny grid: 125 clips of 8 frames.
    shard_union_is_the_whole(&settings, &setup);
}

#[test]
fn multi_joint_small_run_reports_every_joint_per_k() {
    let settings = small(Protocol::MultiJoint);
    let setup = Setup::synthetic(&settings);
    let r = run(&settings, &setup, Shard::WHOLE, 2);
    // k = 1: six single-joint subsets; k = 6: one set.
    assert_eq!(r.cases_run, 6 + 1);
    check_structure(&r);
    let sr = r.table("sr").unwrap();
    assert_eq!(sr.columns.len(), 7);
    assert_eq!(sr.rows.iter().map(|x| x.label.as_str()).collect::<Vec<_>>(), ["1", "6"]);
    assert!(sr.rows.iter().all(|row| row.cells.iter().all(|c| c.n >= 1)));
    let six = r.cases.iter().filter(|c| c.reaches.len() == 6).count();
    assert_eq!(six, 1);
    shard_union_is_the_whole(&settings, &setup);
    let md = report::markdown(&r);
    assert!(md.contains("71.62"), "Figure 1's mean SR for one joint is shown beside ours");
}

#[test]
fn sequential_small_run_has_three_segments() {
    let mut settings = small(Protocol::Sequential);
    settings.clip_frames = 6;
    let setup = Setup::synthetic(&settings);
    let cases = protocol::cases(&settings, &setup).unwrap();
    assert_eq!(cases.len(), 125);
    // Goals 5 m apart at 1 m height.
    let goals = &cases[7].segments;
    assert_eq!(goals.len(), 3);
    assert!(goals.iter().all(|g| (g[0].1.z - 1.0).abs() < 1e-6));
    assert!((goals[1][0].1 - goals[0][0].1).length() - 5.0 < 1e-4);
    let r = run(&settings, &setup, Shard { index: 0, count: 25 }, 2);
    check_structure(&r);
    for c in &r.cases {
        assert_eq!(c.reaches.iter().map(|x| x.segment).collect::<Vec<_>>(), [0, 1, 2]);
        // Unreached segments use their whole budget of 5 steps each.
        assert_eq!(c.frames, 1 + 3 * 5);
    }
    assert_eq!(r.table("segments").unwrap().rows.len(), 4);
    shard_union_is_the_whole(&settings, &{
        let mut s = settings.clone();
        s.initial_poses = 1;
        Setup::synthetic(&s)
    });
}

#[test]
fn inbetween_small_run_measures_the_keyframes() {
    let settings = small(Protocol::Inbetween);
    let setup = Setup::synthetic(&settings);
    let r = run(&settings, &setup, Shard::WHOLE, 2);
    assert_eq!(r.cases_run, 2);
    check_structure(&r);
    for c in &r.cases {
        let ib = c.inbetween.as_ref().expect("in-betweening metrics");
        assert!(ib.keyframe_error_m.is_finite() && ib.l2p.is_finite() && ib.l2q.is_finite());
        assert!(ib.npss.weight > 0.0);
        assert_eq!(c.reaches.len(), 6);
    }
    let t = r.table("intervals").unwrap();
    assert_eq!(t.rows.iter().map(|x| x.label.as_str()).collect::<Vec<_>>(), ["0.3 s", "0.5 s", "All"]);
    shard_union_is_the_whole(&settings, &setup);
}

#[test]
fn dumps_hold_the_case_goals_and_positions() {
    let settings = small(Protocol::SingleJoint);
    let setup = Setup::synthetic(&settings);
    let dir = std::env::temp_dir().join(format!("comet-eval-dump-{}", std::process::id()));
    let model = ModelSource::Untrained(7);
    let mut req = request(settings.clone(), &model, Shard { index: 0, count: 60 }, 2);
    req.dump_dir = Some(dir.clone());
    let r = evaluate(&req, &setup, &mut |_| {}).unwrap();
    assert_eq!(r.cases_run, 3);
    let first = dir.join("single-joint-00000.json");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&first).unwrap()).unwrap();
    assert_eq!(json["case"]["kind"], "single-joint");
    assert_eq!(json["goals"][0]["joint"], "right_wrist");
    assert_eq!(json["positions_m"].as_array().unwrap().len(), settings.clip_frames);
    assert_eq!(json["positions_m"][0].as_array().unwrap().len(), 22);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn real_held_out_poses_when_the_dataset_is_present() {
    let Some(dir) = Dataset::dir_from_env() else {
        eprintln!("skipping: COMET_DATA_DIR not set (prepared dataset absent)");
        return;
    };
    let mut data = Dataset::open(&dir).expect("dataset opens");
    let mut settings = small(Protocol::MultiJoint);
    settings.initial_poses = 6;
    settings.target_poses = 6;
    let setup = Setup::from_dataset(&mut data, &settings).expect("poses");
    assert_eq!(setup.initial.len(), 6);
    assert!(!setup.synthetic);
    for (source, state) in setup.initial.iter().chain(&setup.targets) {
        let source = source.as_ref().unwrap();
        assert!(data.clips.iter().any(|c| c.name == source.clip && c.split == "test"), "{} is held out", source.clip);
        // At the origin, facing +X, on the floor.
        assert!(state.root.pelvis_xy_in_world.length() < 1e-4 && state.root.yaw.abs() < 1e-4);
        let lowest = state.positions_in_world.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        assert!(lowest > -0.05 && lowest < 0.3, "{}: lowest joint at {lowest} m", source.clip);
        // The stored positions agree with forward kinematics of the stored rotations.
        let mut local = [glam::Quat::IDENTITY; 22];
        state.local_rotations(&mut local);
        let fk = comet::features::PoseState::from_local(&local, state.pelvis_in_world(), None, 30.0);
        for j in 0..22 {
            assert!(
                (fk.positions_in_world[j] - state.positions_in_world[j]).length() < 2e-3,
                "{} joint {j}",
                source.clip
            );
        }
    }
    let r = run(&settings, &setup, Shard { index: 0, count: 40 }, 2);
    check_structure(&r);
    assert_eq!(r.initial_poses.len(), 6);
    let mut ib = small(Protocol::Inbetween);
    ib.intervals_frames = vec![15, 60];
    let setup = Setup::from_dataset(&mut data, &ib).expect("windows");
    assert_eq!(setup.windows.len(), 2);
    assert!(setup.position_std_m.iter().all(|s| s.is_finite() && *s > 0.0));
    for w in &setup.windows {
        assert_eq!(w.truth_positions.len(), w.interval_frames + 1);
        assert!(w.truth_positions[0][0].truncate().length() < 1e-4);
    }
    let r = run(&ib, &setup, Shard::WHOLE, 2);
    check_structure(&r);
    assert_eq!(r.windows.len(), 2);
}
