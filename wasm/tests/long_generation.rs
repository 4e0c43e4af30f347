//! Long-run stability of the engine (Algorithm 1 run for minutes): a 10-minute generation with a new pelvis
//! goal every few seconds, with Reference-Guided Feedback on and off, must stay finite, grounded and upright (see
//! [`GROUNDED_FLOOR`] and [`OFF_BODY_MAX`]).
//!
//! Grounded, per frame: the lowest of the four foot joints (ankles, toes) lies between [`SINK_M`] below and
//! [`FLOAT_M`] above the floor; walking always keeps one foot down, so a frame outside that band is a sunk or
//! floating character. Grounded is not enough: one foot can stay down while the other leg is raised above the
//! pelvis, so the run also counts the frames whose body is off (see [`off_body`]). The report line
//! (`long-run: {...}`) carries the numbers for docs/benchmarks.md.
//! `COMET_MODEL_DIR` points at another model folder.

use std::path::PathBuf;

use comet::engine::{Engine, EngineConfig, DEFAULT_GUIDANCE, DEFAULT_ONSET};
use comet::features::{PoseState, Root, POSE_DIM};
use comet::feedback::{FeedbackConfig, Reference, DEFAULT_ALPHA};
use comet::gmm::Gmm;
use comet::intention::{Goal, GoalSet};
use comet::model::{Guidance, Model};
use comet::onset::OnsetConfig;
use comet::rng::Rng;
use comet::skeleton::CanonicalJoint;
use glam::{Vec2, Vec3};
use serde_json::Value;

const FPS: usize = 30;
const MINUTES: usize = 10;
/// A new goal this often…
const GOAL_EVERY_FRAMES: usize = 4 * FPS;
/// …this far from the pelvis, in a random direction.
const GOAL_DISTANCE_M: (f32, f32) = (1.0, 3.0);
const SINK_M: f32 = 0.05;
const FLOAT_M: f32 = 0.15;
const HEAD_MIN_M: f32 = 1.0;
const ANKLE_MAX_M: f32 = 0.7;
/// Share of frames that must be grounded (the target)…
const GROUNDED_SHARE: f64 = 0.95;
/// …which the committed model reaches on every frame with RGF on and off (six seeds, 100.0 % in each run); the
/// test holds each run to 90 % (float paths differ between CPUs, and long rollouts amplify them), so a return to
/// the floating of earlier models (48 % without RGF) still fails.
const GROUNDED_FLOOR: f64 = 0.90;
/// A pull ten times the paper's α (the page's slider goes to 0.2). The committed model stays grounded and upright
/// under it too (six seeds: head 1.31 m median, 0.0 % off-body), but reaches fewer goals (120–134 of 150, against
/// 146–150 at the paper's α): the pull toward the walk mixture's poses slows the walk.
const STRONG_ALPHA: f32 = 0.1;
/// Every run is held to this off-body share (the committed model: 0.0 % in all eighteen runs, head 1.29–1.32 m).
const OFF_BODY_MAX: f64 = 0.10;

/// Guidance weights from `name` as "trajectory,pose".
fn guidance_from_env(name: &str) -> Option<Guidance> {
    let g = std::env::var(name).ok()?;
    let (t, p) = g.split_once(',')?;
    Some(Guidance { trajectory: t.trim().parse().ok()?, pose: p.trim().parse().ok()? })
}

fn model_dir() -> PathBuf {
    std::env::var_os("COMET_MODEL_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"))
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().map(|a| a.iter().filter_map(Value::as_f64).map(|x| x as f32).collect()).unwrap_or_default()
}

/// The goldens' initial state: a held-out dataset frame.
fn initial_state(dir: &std::path::Path) -> Option<PoseState> {
    let golden: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("goldens/decoder.json")).ok()?).ok()?;
    let pose = <[f32; POSE_DIM]>::try_from(floats(&golden["initial"]["pose"]).as_slice()).ok()?;
    let root = floats(&golden["initial"]["root"]);
    (root.len() == 3).then(|| {
        PoseState::from_pose_and_root(&pose, Root { pelvis_xy_in_world: Vec2::new(root[0], root[1]), yaw: root[2] })
    })
}

#[derive(Debug)]
struct Run {
    frames: usize,
    grounded_share: f64,
    floating_share: f64,
    sunk_share: f64,
    lowest_foot_m: (f32, f32),
    pelvis_height_m: (f32, f32),
    goals_reached: usize,
    goals: usize,
    recovered_steps: u64,
    /// Frames whose body leaves the heights a standing or walking person reaches (see [`off_body`]).
    off_body_share: f64,
    /// Grounded share of each minute, so a late collapse shows apart from a run that is off from the start.
    grounded_by_minute: Vec<f64>,
    /// Median head height (the data's median: 1.33 m standing or walking upright; lower is hunched).
    head_median_m: f32,
}

/// A pose no person walks in: the head under [`HEAD_MIN_M`] or an ankle over [`ANKLE_MAX_M`] (the training
/// data's extremes are 1.06 m and 0.64 m, 0.1 % and 100 % quantiles). A frame can be grounded and still off:
/// one foot down, the other leg raised above the pelvis.
fn off_body(p: &[Vec3]) -> bool {
    p[CanonicalJoint::Head.index()].z < HEAD_MIN_M
        || p[CanonicalJoint::LeftAnkle.index()].z > ANKLE_MAX_M
        || p[CanonicalJoint::RightAnkle.index()].z > ANKLE_MAX_M
}

fn run(model: Model, initial: &PoseState, reference: Option<Reference>, alpha: f32, seed: u64) -> Run {
    let rgf = reference.is_some();
    // COMET_LONG_KEEP_FOOT=1 runs the feedback that keeps the planted foot.
    let keep_planted_foot = std::env::var("COMET_LONG_KEEP_FOOT").is_ok_and(|v| v == "1");
    let feedback = FeedbackConfig { enabled: rgf, alpha, keep_planted_foot, ..Default::default() };
    // COMET_LONG_GUIDANCE=trajectory,pose overrides the intention guidance likewise, COMET_LONG_ONSET the onset
    // guidance.
    let guidance = guidance_from_env("COMET_LONG_GUIDANCE").unwrap_or(DEFAULT_GUIDANCE);
    let onset = guidance_from_env("COMET_LONG_ONSET")
        .map(|guidance| OnsetConfig { guidance, ..OnsetConfig::OFF })
        .unwrap_or(DEFAULT_ONSET);
    let config = EngineConfig { seed, feedback, guidance, onset, ..EngineConfig::default() };
    let mut engine = Engine::new(model, initial.clone(), config, reference).expect("engine");
    let mut rng = Rng::new(seed ^ 0x9e37_79b9);
    let height = initial.pose[0];
    let frames = MINUTES * 60 * FPS;
    let feet =
        [CanonicalJoint::LeftAnkle, CanonicalJoint::RightAnkle, CanonicalJoint::LeftFoot, CanonicalJoint::RightFoot];
    let (mut floating, mut sunk, mut off) = (0usize, 0usize, 0usize);
    let mut lowest_range = (f32::INFINITY, f32::NEG_INFINITY);
    let mut height_range = (f32::INFINITY, f32::NEG_INFINITY);
    let mut head_heights = Vec::with_capacity(frames);
    let mut grounded_by_minute = vec![0usize; MINUTES];
    let (mut goals, mut reached, mut goal_xy, mut this_reached) = (0, 0, Vec2::ZERO, false);
    for frame in 0..frames {
        if frame % GOAL_EVERY_FRAMES == 0 {
            let pelvis = engine.pose().positions_in_world[CanonicalJoint::Pelvis.index()].truncate();
            let angle = rng.uniform_f32() * std::f32::consts::TAU;
            let distance = GOAL_DISTANCE_M.0 + rng.uniform_f32() * (GOAL_DISTANCE_M.1 - GOAL_DISTANCE_M.0);
            goal_xy = pelvis + distance * Vec2::from_angle(angle);
            let goal = Goal { position_in_world: goal_xy.extend(height), deadline_frame: None };
            engine.set_goals(GoalSet::default().with_goal(CanonicalJoint::Pelvis, goal));
            goals += 1;
            this_reached = false;
        }
        let pose = engine.step();
        let p = &pose.positions_in_world;
        assert!(p.iter().all(|x| x.is_finite()), "non-finite pose at frame {frame}");
        let lowest = feet.iter().map(|j| p[j.index()].z).fold(f32::INFINITY, f32::min);
        let pelvis: Vec3 = p[CanonicalJoint::Pelvis.index()];
        lowest_range = (lowest_range.0.min(lowest), lowest_range.1.max(lowest));
        height_range = (height_range.0.min(pelvis.z), height_range.1.max(pelvis.z));
        off += usize::from(off_body(p));
        head_heights.push(p[CanonicalJoint::Head.index()].z);
        if lowest < -SINK_M {
            sunk += 1;
        } else if lowest > FLOAT_M {
            floating += 1;
        } else {
            grounded_by_minute[frame / (60 * FPS)] += 1;
        }
        if !this_reached && pelvis.truncate().distance(goal_xy) < 0.2 {
            this_reached = true;
            reached += 1;
        }
    }
    Run {
        frames,
        grounded_share: grounded_by_minute.iter().sum::<usize>() as f64 / frames as f64,
        floating_share: floating as f64 / frames as f64,
        sunk_share: sunk as f64 / frames as f64,
        lowest_foot_m: lowest_range,
        pelvis_height_m: height_range,
        goals_reached: reached,
        goals,
        recovered_steps: engine.recovered_steps,
        off_body_share: off as f64 / frames as f64,
        grounded_by_minute: grounded_by_minute.iter().map(|&g| g as f64 / (60 * FPS) as f64).collect(),
        head_median_m: median(&mut head_heights),
    }
}

fn median(values: &mut [f32]) -> f32 {
    values.sort_by(f32::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f32::NAN)
}

#[test]
fn ten_minutes_with_goals_stay_finite_and_grounded() {
    let dir = model_dir();
    let (Ok(onnx), Ok(meta), Some(initial)) =
        (std::fs::read(dir.join("comet.onnx")), std::fs::read_to_string(dir.join("comet.json")), initial_state(&dir))
    else {
        eprintln!("skipping: no trained model with goldens in {}", dir.display());
        return;
    };
    let gmm = std::fs::read_to_string(dir.join("rgf-walk-gmm.json")).ok().map(|t| Gmm::from_json(&t).expect("gmm"));
    let mut failures = Vec::new();
    // COMET_LONG_ALPHA overrides the paper's α for experiments.
    let alpha = std::env::var("COMET_LONG_ALPHA").ok().and_then(|a| a.parse().ok()).unwrap_or(DEFAULT_ALPHA);
    let mut configs = vec![("off", None, alpha)];
    match gmm {
        Some(g) => {
            configs.push(("on", Some(Reference::Mixture(g.clone())), alpha));
            configs.push(("on, strong alpha", Some(Reference::Mixture(g)), STRONG_ALPHA));
        }
        None => eprintln!("no rgf-walk-gmm.json: RGF-on runs skipped"),
    }
    for (name, reference, alpha) in configs {
        let model = Model::load(&onnx, &meta).expect("model");
        // COMET_LONG_SEED overrides the seed (engine and goals) for experiments.
        let seed = std::env::var("COMET_LONG_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
        let r = run(model, &initial, reference, alpha, seed);
        println!(
            "long-run: {{\"rgf\": \"{name}\", \"alpha\": {alpha}, \"minutes\": {MINUTES}, \"grounded_share\": {:.4}, \"floating_share\": {:.4}, \
             \"sunk_share\": {:.4}, \"lowest_foot_m\": [{:.3}, {:.3}], \"pelvis_height_m\": [{:.3}, {:.3}], \
             \"goals_reached\": {}, \"goals\": {}, \"recovered_steps\": {}, \"off_body_share\": {:.4}, \"head_median_m\": {:.3}, \"grounded_by_minute\": [{}]}}",
            r.grounded_share,
            r.floating_share,
            r.sunk_share,
            r.lowest_foot_m.0,
            r.lowest_foot_m.1,
            r.pelvis_height_m.0,
            r.pelvis_height_m.1,
            r.goals_reached,
            r.goals,
            r.recovered_steps,
            r.off_body_share,
            r.head_median_m,
            r.grounded_by_minute.iter().map(|g| format!("{g:.3}")).collect::<Vec<_>>().join(", ")
        );
        assert_eq!(r.frames, MINUTES * 60 * FPS);
        if r.recovered_steps > 0 {
            failures.push(format!("RGF {name}: {} steps recovered from a non-finite update", r.recovered_steps));
        }
        if r.off_body_share > OFF_BODY_MAX {
            failures.push(format!(
                "RGF {name}: the body is off in {:.1}% of frames (head {:.2} m median)",
                100.0 * r.off_body_share,
                r.head_median_m
            ));
        }
        if r.grounded_share < GROUNDED_SHARE {
            eprintln!(
                "open gap: RGF {name} grounded on {:.1}% of frames, target {:.0}%",
                100.0 * r.grounded_share,
                100.0 * GROUNDED_SHARE
            );
        }
        if r.grounded_share < GROUNDED_FLOOR {
            failures.push(format!(
                "RGF {name}: grounded on {:.1}% of frames (floating {:.1}%, sunk {:.1}%)",
                100.0 * r.grounded_share,
                100.0 * r.floating_share,
                100.0 * r.sunk_share
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
