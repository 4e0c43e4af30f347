//! The style benchmark on the committed model, small: two clips the engine itself walks (with and without the
//! walk mixture's feedback, so their poses differ), each adapted and walked in; the report covers both ordered
//! pairs, its shares are fractions, and a clip's own walk features are finite. A style's cadence sets how often
//! the model steps.

use std::path::PathBuf;

use comet::engine::{Engine, EngineConfig, History};
use comet::eval::naturalness::Start;
use comet::eval::report::ModelInfo;
use comet::eval::style::{self, Labels, Settings, StyleClip};
use comet::feedback::{FeedbackConfig, Reference};
use comet::gmm::Gmm;
use comet::intention::{Goal, GoalSet};
use comet::model::Model;
use comet::skeleton::CanonicalJoint;

fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// The committed model, its walk mixture and the standing start; None where models/ lacks them.
fn committed() -> Option<(Model, Gmm, Start)> {
    let dir = models_dir();
    let onnx = std::fs::read(dir.join("comet.onnx")).ok()?;
    let meta = std::fs::read_to_string(dir.join("comet.json")).ok()?;
    let gmm_text = std::fs::read_to_string(dir.join("rgf-walk-gmm.json")).ok()?;
    let walk = Gmm::from_json(&gmm_text).expect("walk mixture");
    let keyframes = comet::prep::keyframes_from_json(&std::fs::read_to_string(dir.join("keyframes.json")).unwrap())
        .expect("keyframes");
    let start = Start::from_keyframes(&keyframes).expect("standing");
    Some((Model::load(&onnx, &meta).expect("model"), walk, start))
}

/// A 6-s walk toward a pelvis goal 5 m ahead, as a canonical clip.
fn walked_clip(engine: &mut Engine, start: &Start, seed: u64) -> comet::motion::Motion {
    engine.reset(start.standing.clone(), seed);
    let goal = Goal { position_in_world: glam::Vec3::new(5.0, 0.0, 0.0), deadline_frame: None };
    engine.set_goals(GoalSet::default().with_goal(CanonicalJoint::Pelvis, goal));
    let mut history = History::new(180);
    for _ in 0..180 {
        engine.step();
        history.push(engine.state());
    }
    history.to_motion(180, 30.0)
}

#[test]
fn the_style_benchmark_reports_every_ordered_pair() {
    let Some((model, walk, start)) = committed() else {
        eprintln!("skipped: no model files in models/");
        return;
    };
    let mut engine =
        Engine::new(model, start.standing.clone(), EngineConfig::default(), Some(Reference::Mixture(walk.clone())))
            .expect("engine");
    let with_feedback = walked_clip(&mut engine, &start, 3);
    engine.set_feedback_config(FeedbackConfig { enabled: false, ..FeedbackConfig::default() });
    let without = walked_clip(&mut engine, &start, 4);
    let clips = vec![
        StyleClip { name: "with RGF".into(), motion: with_feedback },
        StyleClip { name: "without RGF".into(), motion: without },
    ];
    let settings = Settings { walk_secs: 4.0, seeds: 1, ..Settings::page() };
    let labels = Labels {
        warning: None,
        model: ModelInfo { untrained: false, path: None, sha256: None, metadata_sha256: None },
        commit: String::new(),
    };
    let report = style::evaluate(&mut engine, &walk, &start.standing, &clips, &settings, labels, &mut |_| {})
        .expect("benchmark");
    assert_eq!(report.pairs, 2);
    assert_eq!(report.styles.len(), 2);
    for share in [report.styled.overall, report.unstyled.overall] {
        assert!((0.0..=1.0).contains(&share), "{share}");
    }
    assert_eq!(report.styled.per_feature.len(), style::FEATURE_NAMES.len());
    for row in &report.styles {
        assert!(row.fit.components_kept >= 1);
        assert!(row.clip.moving_frames > 30, "{}: {} walking frames", row.name, row.clip.moving_frames);
        assert!(row.clip.values[0].is_finite() && row.clip.values[2].is_finite(), "{:?}", row.clip.values);
    }
    let md = style::markdown(&report);
    assert!(md.contains("with RGF") && md.contains("all features"));
}

#[test]
fn a_clips_cadence_sets_how_often_the_model_steps() {
    let Some((model, walk, start)) = committed() else {
        eprintln!("skipped: no model files in models/");
        return;
    };
    let mut engine =
        Engine::new(model, start.standing.clone(), EngineConfig::default(), Some(Reference::Mixture(walk)))
            .expect("engine");
    // 20 s toward a goal 40 m ahead; the shown poses and the model frames taken.
    let walk_far = |engine: &mut Engine, cadence: Option<comet::cadence::Cadence>| {
        engine.set_cadence(cadence);
        engine.reset(start.standing.clone(), 5);
        let goal = Goal { position_in_world: glam::Vec3::new(40.0, 0.0, 0.0), deadline_frame: None };
        engine.set_goals(GoalSet::default().with_goal(CanonicalJoint::Pelvis, goal));
        let shown: Vec<_> = (0..600).map(|_| engine.step().positions_in_world).collect();
        assert!(shown.iter().flatten().all(|p| p.is_finite()));
        (comet::cadence::steps_per_s(&shown[150..], 30.0).expect("it walks"), engine.frame())
    };
    let (own, frames) = walk_far(&mut engine, None);
    assert_eq!(frames, 600);
    // Played at 0.7 and at 1.3 times its own cadence, the model takes fewer and more steps a shown frame, and
    // the shown walk's cadence lies nearer the one asked than the model's own.
    for (factor, model_frames) in [(0.7, 380..=500), (1.3, 700..=820)] {
        let target = own * factor;
        let (shown, frames) = walk_far(&mut engine, comet::cadence::Cadence::new(target));
        assert!(model_frames.contains(&frames), "{target} steps/s: {frames} model frames in 600");
        assert!((shown - target).abs() < (shown - own).abs(), "{target} asked, {shown} shown, {own} own");
    }
}
