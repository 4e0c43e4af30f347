//! The naturalness report on the committed model, small: every scenario runs and summarises to finite numbers,
//! and on real clips (COMET_MOCAP_DIR) the same statistics give what people do: planted feet, a mean elbow
//! flexion of a walking person, a walking cadence, no drift while standing.

use std::path::{Path, PathBuf};

use comet::bvh::ImportOptions;
use comet::engine::{Engine, EngineConfig};
use comet::eval::naturalness::{self, DataClips, Labels, Samples, Settings, Start};
use comet::eval::report::{ModelInfo, RgfInfo};
use comet::feedback::{FeedbackConfig, Reference};
use comet::finishing::FinishingConfig;
use comet::gmm::Gmm;
use comet::import;
use comet::model::Model;
use comet::skeleton::JOINT_COUNT;
use glam::Vec3;

fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models")
}

fn small() -> Settings {
    Settings {
        trials: 2,
        walk_secs: 8.0,
        idle_secs: 3.0,
        arrival_hold_secs: 1.0,
        reach_secs: 2.0,
        ..Settings::standard()
    }
}

fn start() -> Start {
    let text = std::fs::read_to_string(models_dir().join("keyframes.json")).expect("keyframes.json");
    let keyframes = comet::prep::keyframes_from_json(&text).expect("keyframes");
    Start::from_keyframes(&keyframes).expect("standing keyframe")
}

/// The committed model at the page's settings (the paper's α 0.01, the engine's defaults), or None without model files.
fn engine(start: &Start) -> Option<Engine> {
    let dir = models_dir();
    let onnx = std::fs::read(dir.join("comet.onnx")).ok()?;
    let meta = std::fs::read_to_string(dir.join("comet.json")).ok()?;
    let gmm = Gmm::from_json(&std::fs::read_to_string(dir.join("rgf-walk-gmm.json")).ok()?).expect("gmm");
    let config = EngineConfig {
        feedback: FeedbackConfig { alpha: naturalness::PAGE_ALPHA, ..FeedbackConfig::default() },
        ..EngineConfig::default()
    };
    let model = Model::load(&onnx, &meta).expect("model");
    Some(Engine::new(model, start.standing.clone(), config, Some(Reference::Mixture(gmm))).expect("engine"))
}

fn labels() -> Labels {
    Labels {
        warning: None,
        model: ModelInfo {
            untrained: false,
            path: Some("models/comet.onnx".into()),
            sha256: None,
            metadata_sha256: None,
        },
        rgf: RgfInfo { k: 50, source: "models/rgf-walk-gmm.json".into() },
        commit: "test".into(),
    }
}

/// World positions of a real clip on the canonical rig at 30 fps, as `comet prep` makes them.
fn clip_positions(path: &Path) -> Option<Vec<[Vec3; JOINT_COUNT]>> {
    let source = import::read_file(path, &ImportOptions::default()).ok()?;
    let canonical = import::to_canonical(source).ok()?;
    let motion =
        import::reground(comet::retarget::with_canonical_proportions(&canonical.motion).resampled(comet::prep::FPS));
    Some(comet::features::states_from_motion(&motion).iter().map(|s| s.positions_in_world).collect())
}

fn real_clips(pattern: &str, count: usize) -> Option<Vec<Vec<[Vec3; JOINT_COUNT]>>> {
    let dir = PathBuf::from(std::env::var_os("COMET_MOCAP_DIR")?)
        .join("bandai-namco-2/dataset/Bandai-Namco-Research-Motiondataset-2/data");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(pattern) && n.ends_with(".bvh")))
        .collect();
    paths.sort();
    // Evenly over the sorted names, so every style is in (the "active" walk alone bends its elbows to 94°).
    let stride = (paths.len() / count.max(1)).max(1);
    Some(paths.iter().step_by(stride).take(count).filter_map(|p| clip_positions(p)).collect())
}

#[test]
fn every_scenario_runs_on_the_committed_model_and_summarises_to_finite_numbers() {
    let start = start();
    let Some(mut engine) = engine(&start) else {
        eprintln!("skipping: models/comet.onnx absent");
        return;
    };
    assert_eq!(start.keyframes.len(), naturalness::ARM_KEYFRAMES.len(), "all arm keyframes are in keyframes.json");
    let settings = small();
    let report =
        naturalness::evaluate(&mut engine, &start, None, &settings, labels(), Some(FinishingConfig::default()));
    let g = &report.generated;
    assert!(g.frames > 100, "the walk is measured: {} frames", g.frames);
    for v in
        [g.elbow_flexion_deg_mean, g.knee_flexion_deg_mean, g.planted_foot_height_cm_median, g.jerk_m_per_s3_median]
    {
        assert!(v.is_finite(), "{g:?}");
    }
    assert!((0.0..=180.0).contains(&g.elbow_flexion_deg_mean));
    assert_eq!(report.reach.len(), naturalness::REACH_HEIGHTS_M.len());
    assert!(report.reach.iter().all(|r| r.trials == settings.trials && (0.0..=1.0).contains(&r.reached_fraction)));
    assert_eq!(report.idle.trials, settings.trials);
    assert!(report.idle.median_m.is_finite() && report.arrival.median_m.is_finite());
    assert!((0.5..2.5).contains(&report.idle.head_height_m), "standing head height: {:?}", report.idle);
    // A trial that never arrives counts as the goal's whole distance, and the report says how many arrived.
    assert!(report.arrived <= report.arrival.trials);
    if report.arrived == 0 {
        assert_eq!(report.arrival.max_m, settings.arrival_distance_m as f64);
    }
    assert!(report.keyframes.iter().all(|k| k.wrist_error_cm_mean.is_finite()));
    assert_eq!(report.recovered_steps, 0, "no non-finite step");
    // Without a dataset the relative targets are left out, the absolute ones checked.
    assert!(report.data.is_none() && report.distances.is_empty());
    assert!(report.targets.iter().any(|t| t.name.starts_with("foot skate")));
    let md = naturalness::markdown(&report);
    assert!(md.contains("Reach envelope") && md.contains("| target | of |") && md.contains("with finishing"));
    assert!(md.contains(&format!("{} of {} trials arrived", report.arrived, report.arrival.trials)), "{md}");
    // Same seed, same engine build: the same report numbers.
    let again = naturalness::evaluate(&mut engine, &start, None, &settings, labels(), None);
    // (Compared as text: a speed bin without frames holds NaN, which is unequal to itself.)
    assert_eq!(format!("{:?}", again.generated), format!("{:?}", report.generated));
    assert_eq!(again.reach, report.reach);
    assert!(again.finished.is_none());
    // The finishing pass plants the feet and holds a character that has no goal.
    let f = report.finished.as_ref().expect("finished side");
    assert!(f.walk.walking_slide_cm_per_frame_median < g.walking_slide_cm_per_frame_median, "{f:?}");
    assert!(f.idle.max_m < report.idle.max_m, "held: {:?} vs {:?}", f.idle, report.idle);
}

#[test]
fn real_walks_and_stands_measure_as_people_move() {
    let (Some(walks), Some(stands)) = (real_clips("_walk_", 12), real_clips("raise-up-right-hand", 6)) else {
        eprintln!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    assert!(walks.len() >= 10 && stands.len() >= 4, "the clips import");
    let mut walking = Samples::default();
    for clip in &walks {
        walking.add(clip, 30.0);
    }
    let w = walking.summary();
    let bin = &w.foot_skate_by_speed[2];
    assert!(bin.frames > 500, "walking frames at 0.9–1.4 m/s: {}", bin.frames);
    assert!(bin.foot_skate < 0.10, "real feet stay planted: FS {}", bin.foot_skate);
    assert!(
        w.planted_foot_height_cm_median.abs() < 1.0,
        "planted toes on the floor: {}",
        w.planted_foot_height_cm_median
    );
    assert!((20.0..65.0).contains(&w.elbow_flexion_deg_mean), "elbows while walking: {}", w.elbow_flexion_deg_mean);
    assert!((1.3..2.6).contains(&w.cadence_steps_per_s), "walking cadence: {}", w.cadence_steps_per_s);
    assert!(w.arm_swing_arm_lengths > 0.15, "arms swing: {}", w.arm_swing_arm_lengths);
    let data = DataClips { standing: vec![true; stands.len()], clips: stands, fps: 30.0 };
    let (raising, idle) = naturalness::data_side(&data);
    assert!(idle.max_m < 0.3, "people raising a hand stay where they are: {idle:?}");
    assert!((1.0..1.9).contains(&idle.head_height_m), "people stand upright: {idle:?}");
    assert!(raising.summary().wrist_height_m_max > 1.4, "a raised hand goes above the shoulder");
}
