//! The browser/Node boundary: the only module that knows wasm-bindgen. Opaque handles, typed arrays for bulk
//! data, JSON strings for small reports; typed errors become `JsError` here and nowhere else.
//!
//! Every argument from JavaScript is checked here before it reaches the core: numbers must be finite and inside
//! the input budget ([`crate::limits`]), seeds must be integers in 0..2^64 (a BigInt past that used to wrap),
//! and blocking calls are capped so a stray negative count (which becomes 4 294 967 295) cannot freeze the
//! page; each message names the argument.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use wasm_bindgen::prelude::*;

use crate::bvh::ImportOptions;
use crate::import;
use crate::motion::Motion;
use crate::prep;
use crate::skeleton::JOINT_NAMES;

/// A motion file mapped onto the canonical rig at 30 fps.
#[wasm_bindgen]
pub struct MotionClip {
    motion: Motion,
    report_json: String,
}

#[wasm_bindgen]
impl MotionClip {
    /// Parses a BVH file (any common rig), retargets it onto the canonical rig and resamples it to 30 fps.
    #[wasm_bindgen(js_name = fromBvh)]
    pub fn from_bvh(bytes: &[u8]) -> Result<MotionClip, JsError> {
        // Before anything is parsed: the parser checks the budget too, this names the call.
        crate::limits::check_file_bytes(bytes.len()).map_err(|e| JsError::new(&format!("fromBvh: {e}")))?;
        let source = import::read_bvh(bytes, &ImportOptions::default()).map_err(|e| JsError::new(&e.to_string()))?;
        let report = import::report(&source);
        let report_json = serde_json::to_string(&report).map_err(|e| JsError::new(&e.to_string()))?;
        let canonical = import::to_canonical(source).map_err(|e| JsError::new(&e.to_string()))?;
        Ok(MotionClip { motion: canonical.motion.resampled(prep::FPS), report_json })
    }

    /// What the file held and what was detected (rig, units, up axis, source frames and fps), as JSON.
    pub fn info(&self) -> String {
        self.report_json.clone()
    }

    #[wasm_bindgen(getter, js_name = frameCount)]
    pub fn frame_count(&self) -> usize {
        self.motion.frame_count
    }

    #[wasm_bindgen(getter)]
    pub fn fps(&self) -> f32 {
        self.motion.fps()
    }

    /// Canonical joint positions of every frame, metres, Z-up: `frameCount × 22 × 3` floats.
    pub fn positions(&self) -> Vec<f32> {
        self.motion.world_positions().iter().flat_map(|p| p.to_array()).collect()
    }

    /// The clip as BVH on the canonical rig (Y-up, centimetres, as most tools expect).
    #[wasm_bindgen(js_name = toBvh)]
    pub fn to_bvh(&self) -> String {
        crate::bvh::write(&self.motion, &crate::bvh::ExportOptions::default())
    }

    /// The clip as a binary glTF (GLB): a node per canonical joint and one animation.
    #[wasm_bindgen(js_name = toGlb)]
    pub fn to_glb(&self) -> Vec<u8> {
        crate::gltf_motion::write_glb(&self.motion, "motion")
    }

    /// The clip as a compact binary (`Motion::to_bytes`), to hand it to or from the style-fitting worker.
    #[wasm_bindgen(js_name = toBytes)]
    pub fn to_bytes(&self) -> Vec<u8> {
        self.motion.to_bytes()
    }

    /// Reads [`MotionClip::to_bytes`] (with its file report) without parsing or retargeting again.
    #[wasm_bindgen(js_name = fromBytes)]
    pub fn from_bytes(bytes: &[u8], info_json: String) -> Result<MotionClip, JsError> {
        let motion = Motion::from_bytes(bytes).map_err(|e| JsError::new(&format!("fromBytes: {e}")))?;
        if motion.joint_count() != JOINT_NAMES.len() {
            return Err(JsError::new("fromBytes: the clip is not on the canonical rig"));
        }
        Ok(MotionClip { motion, report_json: info_json })
    }

    /// Frames `[start, end)` as a new clip (trimming); the range is clamped to the clip.
    pub fn slice(&self, start: usize, end: usize) -> Result<MotionClip, JsError> {
        let end = end.min(self.motion.frame_count);
        if end <= start {
            return Err(JsError::new("the segment is empty"));
        }
        Ok(MotionClip { motion: self.motion.slice(start, end), report_json: self.report_json.clone() })
    }
}

/// How far from the pelvis a floor click or a waypoint may put a goal, metres; a point further away is brought in
/// to this distance along the same direction (`steering::MAX_CLICK_DISTANCE_M`).
#[wasm_bindgen(js_name = maxGoalDistanceM)]
pub fn max_goal_distance_m() -> f32 {
    crate::steering::MAX_CLICK_DISTANCE_M
}

/// The style report as JSON, with the explainer line (`explainer`) beside the numbers.
fn style_report_json(report: &crate::style::StyleReport) -> Result<String, JsError> {
    let mut value = serde_json::to_value(report).map_err(js)?;
    if let Some(object) = value.as_object_mut() {
        object.insert("explainer".into(), serde_json::Value::String(report.explainer()));
    }
    Ok(value.to_string())
}

/// Fits frames `[start, end)` of `clip` as a style (K for a fit from scratch) against the walk mixture `walk`;
/// the mixture and its report. `what` names the call in a bad seed's message.
fn fit_style_clip(
    clip: &MotionClip,
    start: usize,
    end: usize,
    k: usize,
    seed: &JsValue,
    walk: Option<&crate::gmm::Gmm>,
    what: &str,
) -> Result<(crate::gmm::Gmm, crate::style::StyleReport), JsError> {
    let seed = seed_from_js(seed, what)?;
    let options = crate::style::StyleOptions { components: k, seed, ..Default::default() };
    crate::style::fit(&clip.motion, start, end, walk, &options).map_err(js)
}

/// Style fitting away from the live character (the page runs it in a Web Worker): the walk mixture to adapt,
/// and a fit that returns the style mixture as its binary file (`Gmm::to_bytes`) for [`Studio::use_style_mixture`].
#[wasm_bindgen]
pub struct StyleFitter {
    walk: Option<crate::gmm::Gmm>,
    last_report: String,
}

#[wasm_bindgen]
impl StyleFitter {
    /// `walk_json`: the walking reference (`rgf-walk-gmm.json`); without it every fit is the diagonal one.
    #[wasm_bindgen(constructor)]
    pub fn new(walk_json: Option<String>) -> Result<StyleFitter, JsError> {
        let walk = match walk_json {
            Some(text) => Some(crate::gmm::Gmm::from_json(&text).map_err(js)?),
            None => None,
        };
        Ok(StyleFitter { walk, last_report: String::new() })
    }

    /// Fits frames `[start, end)` of a clip (K for a fit from scratch); returns the mixture's binary file. The
    /// report (JSON with its explainer line and the clip's cadence, `steps_per_s`, for
    /// [`Studio::use_style_mixture`]) is `lastReport` afterwards.
    pub fn fit(
        &mut self,
        clip: &MotionClip,
        start: usize,
        end: usize,
        k: usize,
        seed: JsValue,
    ) -> Result<Vec<u8>, JsError> {
        let (gmm, report) = fit_style_clip(clip, start, end, k, &seed, self.walk.as_ref(), "StyleFitter.fit")?;
        self.last_report = style_report_json(&report)?;
        Ok(gmm.to_bytes())
    }

    #[wasm_bindgen(getter, js_name = lastReport)]
    pub fn last_report(&self) -> String {
        self.last_report.clone()
    }
}

/// Names of the canonical joints, in the order of every per-joint array.
#[wasm_bindgen(js_name = jointNames)]
pub fn joint_names() -> Vec<String> {
    JOINT_NAMES.iter().map(|s| s.to_string()).collect()
}

/// Diagnostics layout of [`Studio::diagnostics`] (floats): intention tokens 7×3, mask 7, feedback active (0/1),
/// chosen component (−1 for none), Mahalanobis distance (NaN when not computed), distance of each of the six
/// controllable joints to its goal (NaN without one), current waypoint, recovered steps, the share (0–1) of the
/// onset guidance in the step.
pub const DIAGNOSTICS_LEN: usize = 21 + 7 + 3 + 6 + 3;

/// The live character: the engine (model + intention + RGF), its history and the default RGF reference.
#[wasm_bindgen]
pub struct Studio {
    engine: crate::engine::Engine,
    default_reference: Option<crate::gmm::Gmm>,
    goals: crate::intention::GoalSet,
    waypoints: Vec<crate::intention::Waypoint>,
    history: crate::engine::History,
    positions: Vec<f32>,
    rotations: Vec<f32>,
    diagnostics: Vec<f32>,
    /// The mixture the feedback uses now (for the RGF cost readout); `None` for a keyframe or no reference.
    active_mixture: Option<crate::gmm::Gmm>,
    /// True while a style (not the default walking reference) drives the feedback.
    style_active: bool,
    /// Keep a style's feedback on near goals and while standing ([`Studio::set_style_everywhere`]).
    style_everywhere: bool,
    rgf_scratch: crate::gmm::GmmScratch,
    /// Milliseconds of the last `step` call per frame (model + intention + RGF + kinematics + finishing).
    last_step_ms: f64,
    /// The finishing pass (foot locking, reach) between the model and what the page shows.
    finisher: crate::finishing::Finisher,
    /// The goals the finishing pass reaches for (the user's, or an in-betweening keyframe's).
    finish_goals: crate::intention::GoalSet,
}

#[wasm_bindgen]
extern "C" {
    /// `performance.now()`, milliseconds (browser and Node).
    #[wasm_bindgen(js_namespace = performance, js_name = now)]
    fn performance_now() -> f64;
    #[wasm_bindgen(js_namespace = console, js_name = error)]
    fn console_error(message: &str);
}

/// Sends Rust panic messages to `console.error` (a panic is a bug; without this the browser only says
/// "unreachable"). Call once at start-up.
#[wasm_bindgen(js_name = installPanicHook)]
pub fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| console_error(&format!("comet core panic: {info}"))));
}

fn js<E: std::fmt::Display>(e: E) -> JsError {
    JsError::new(&e.to_string())
}

fn joint_slot(joint: usize) -> Result<usize, JsError> {
    if joint < crate::intention::JOINT_TOKENS {
        Ok(joint)
    } else {
        Err(JsError::new(&format!("joint slot {joint} is not one of the six controllable joints (0–5)")))
    }
}

fn finite_point(x: f32, y: f32, z: f32) -> Result<glam::Vec3, JsError> {
    let p = glam::Vec3::new(x, y, z);
    let max = crate::limits::MAX_WORLD_M;
    if p.is_finite() && p.abs().max_element() <= max {
        Ok(p)
    } else {
        Err(JsError::new(&format!("the target ({x}, {y}, {z}) has a non-finite coordinate or one beyond ±{max} m")))
    }
}

/// A seed from JavaScript: a BigInt or a safe integer Number in 0..2^64, else an error naming `what` (wasm-bindgen
/// would wrap -1n or 2n**64n silently).
fn seed_from_js(seed: &JsValue, what: &str) -> Result<u64, JsError> {
    if seed.is_bigint() {
        if let Ok(value) = u64::try_from(seed.clone()) {
            return Ok(value);
        }
    } else if let Some(number) = seed.as_f64() {
        if number.fract() == 0.0 && (0.0..=9_007_199_254_740_991.0).contains(&number) {
            return Ok(number as u64);
        }
    }
    Err(JsError::new(&format!(
        "{what}: the seed must be an integer in 0..2^64 (a BigInt or a safe integer), got {seed:?}"
    )))
}

/// A keyframe (265 pose floats, root [x, y, yaw]) checked value by value; `what` names the call in messages.
fn state_from_arrays(pose: &[f32], root: &[f32], what: &str) -> Result<crate::features::PoseState, JsError> {
    use crate::features::{PoseState, Root, POSE_DIM};
    use crate::limits::{MAX_POSE_VALUE, MAX_WORLD_M};
    let pose: &[f32; POSE_DIM] = pose
        .try_into()
        .map_err(|_| JsError::new(&format!("{what}: a pose has {POSE_DIM} floats, got {}", pose.len())))?;
    let &[x, y, yaw] = root else {
        return Err(JsError::new(&format!("{what}: the root is [x, y, yaw], got {} floats", root.len())));
    };
    if let Some((i, v)) = pose.iter().enumerate().find(|(_, v)| !(v.is_finite() && v.abs() <= MAX_POSE_VALUE)) {
        return Err(JsError::new(&format!("{what}: pose[{i}] = {v} is not finite or beyond ±{MAX_POSE_VALUE}")));
    }
    for (name, v, max) in [("x", x, MAX_WORLD_M), ("y", y, MAX_WORLD_M), ("yaw", yaw, 1e4)] {
        if !(v.is_finite() && v.abs() <= max) {
            return Err(JsError::new(&format!("{what}: root {name} = {v} is not finite or beyond ±{max}")));
        }
    }
    Ok(PoseState::from_pose_and_root(pose, Root { pelvis_xy_in_world: glam::Vec2::new(x, y), yaw }))
}

/// 60 s of history at 30 fps.
const HISTORY_FRAMES: usize = 1800;

#[wasm_bindgen]
impl Studio {
    /// Loads the model (`comet.onnx` bytes + `comet.json` text) and, optionally, the default RGF reference
    /// (`rgf-walk-gmm.json`), and starts from `pose` (265 floats) at `root` ([x, y, yaw]).
    #[wasm_bindgen(constructor)]
    pub fn new(
        onnx: &[u8],
        metadata_json: &str,
        gmm_json: Option<String>,
        pose: &[f32],
        root: &[f32],
        seed: JsValue,
    ) -> Result<Studio, JsError> {
        let seed = seed_from_js(&seed, "new Studio")?;
        use crate::engine::{Engine, EngineConfig};
        let model = crate::model::Model::load(onnx, metadata_json).map_err(js)?;
        let default_reference = match gmm_json {
            Some(text) => Some(crate::gmm::Gmm::from_json(&text).map_err(js)?),
            None => None,
        };
        let reference = default_reference.clone().map(crate::feedback::Reference::Mixture);
        let initial = state_from_arrays(pose, root, "new Studio")?;
        let config = EngineConfig { seed, ..EngineConfig::default() };
        let engine = Engine::new(model, initial, config, reference).map_err(js)?;
        let initial_pose = engine.pose().clone();
        let active_mixture = default_reference.clone();
        let rgf_scratch = active_mixture.as_ref().map(|g| g.scratch()).unwrap_or_default();
        let mut studio = Studio {
            engine,
            default_reference,
            goals: crate::intention::GoalSet::default(),
            waypoints: Vec::new(),
            history: crate::engine::History::new(HISTORY_FRAMES),
            positions: vec![0.0; JOINT_NAMES.len() * 3],
            rotations: vec![0.0; JOINT_NAMES.len() * 4],
            diagnostics: vec![f32::NAN; DIAGNOSTICS_LEN],
            rgf_scratch,
            active_mixture,
            style_active: false,
            style_everywhere: true,
            last_step_ms: 0.0,
            finisher: crate::finishing::Finisher::new(crate::finishing::FinishingConfig::default(), &initial_pose),
            finish_goals: crate::intention::GoalSet::default(),
        };
        studio.apply_goals();
        studio.history.push(studio.engine.state());
        studio.publish();
        Ok(studio)
    }

    /// Restarts from a keyframe with a seed; goals, reference and settings are kept.
    pub fn restart(&mut self, pose: &[f32], root: &[f32], seed: JsValue) -> Result<(), JsError> {
        let seed = seed_from_js(&seed, "restart")?;
        let initial = state_from_arrays(pose, root, "restart")?;
        self.engine.reset(initial, seed);
        self.after_reset();
        Ok(())
    }

    /// Restarts from frame `frame` of a clip (on the canonical proportions, re-grounded).
    #[wasm_bindgen(js_name = restartFromClip)]
    pub fn restart_from_clip(&mut self, clip: &MotionClip, frame: usize, seed: JsValue) -> Result<(), JsError> {
        let seed = seed_from_js(&seed, "restartFromClip")?;
        let motion = import::reground(crate::retarget::with_canonical_proportions(&clip.motion));
        let states = crate::features::states_from_motion(&motion);
        // Frame 0 has no velocity; past the end means the last frame.
        let Some(state) = states.get(frame.min(states.len().saturating_sub(1)).max(1)) else {
            return Err(JsError::new("restartFromClip: the clip needs at least two frames"));
        };
        self.engine.reset(state.clone(), seed);
        self.after_reset();
        Ok(())
    }

    /// Sets the goal of controllable joint `joint` (0 pelvis, 1 left ankle, 2 right ankle, 3 head, 4 left wrist,
    /// 5 right wrist) at world point (x, y, z), metres, Z-up; `deadline_frames` < 0 means untimed, else the goal
    /// lapses that many shown frames from now.
    #[wasm_bindgen(js_name = setGoal)]
    pub fn set_goal(&mut self, joint: usize, x: f32, y: f32, z: f32, deadline_frames: i32) -> Result<(), JsError> {
        let slot = joint_slot(joint)?;
        let deadline_frame =
            (deadline_frames >= 0).then(|| self.engine.frame() + self.model_frames(deadline_frames as u32));
        self.goals.goals[slot] =
            Some(crate::intention::Goal { position_in_world: finite_point(x, y, z)?, deadline_frame });
        self.waypoints.clear();
        self.apply_goals();
        Ok(())
    }

    #[wasm_bindgen(js_name = clearGoal)]
    pub fn clear_goal(&mut self, joint: usize) -> Result<(), JsError> {
        self.goals.goals[joint_slot(joint)?] = None;
        self.apply_goals();
        Ok(())
    }

    #[wasm_bindgen(js_name = clearGoals)]
    pub fn clear_goals(&mut self) {
        self.goals = crate::intention::GoalSet::default();
        self.waypoints.clear();
        self.apply_goals();
    }

    /// Keyboard steering: a desired heading in the world XY plane (need not be normalised); (0, 0) clears it.
    #[wasm_bindgen(js_name = setHeading)]
    pub fn set_heading(&mut self, x: f32, y: f32) {
        let d = glam::Vec2::new(x, y);
        self.goals.desired_heading_in_world = d.try_normalize();
        self.apply_goals();
    }

    /// Appends a waypoint for the pelvis (shift-click); the character walks the queue in order. Like a click, a
    /// point further than [`maxGoalDistanceM`] from the pelvis is brought in to it; returns the world XY used.
    #[wasm_bindgen(js_name = queueWaypoint)]
    pub fn queue_waypoint(&mut self, x: f32, y: f32, radius_m: f32) -> Result<Vec<f32>, JsError> {
        use crate::intention::{Goal, GoalSequence, GoalSet, Waypoint};
        let state = self.engine.state();
        let height = state.pelvis_in_world().z;
        let (target, _) = crate::steering::clamped_click(state, finite_point(x, y, height)?.truncate());
        let goal = Goal { position_in_world: target.extend(height), deadline_frame: None };
        let mut goals = GoalSet::default();
        goals.goals[0] = Some(goal);
        self.waypoints
            .push(Waypoint { goals, radius_m: if radius_m.is_finite() && radius_m > 0.0 { radius_m } else { 0.2 } });
        self.goals = GoalSet::default();
        self.engine.set_sequence(GoalSequence::new(self.waypoints.clone()));
        Ok(vec![target.x, target.y])
    }

    /// In-betweening: reach the keyframe (pose 265 floats, root [x, y, yaw]) in `frames` frames.
    #[wasm_bindgen(js_name = setInbetween)]
    pub fn set_inbetween(&mut self, pose: &[f32], root: &[f32], frames: u32) -> Result<(), JsError> {
        let target = state_from_arrays(pose, root, "setInbetween")?;
        let max = crate::limits::MAX_STEP_FRAMES * 10;
        if frames > max {
            return Err(JsError::new(&format!(
                "setInbetween: frames = {frames} is more than {max} (a negative number?)"
            )));
        }
        let frame = self.engine.frame() + self.model_frames(frames.max(1)).max(1);
        let target = crate::intention::InbetweenTarget { pose: target, frame };
        self.finish_goals = target.goals();
        self.engine.set_inbetween(target);
        Ok(())
    }

    /// Feedback settings: on/off, α, and the stop distance d_goal (metres).
    #[wasm_bindgen(js_name = setFeedback)]
    pub fn set_feedback(&mut self, enabled: bool, alpha: f32, stop_distance_m: f32) {
        let config = crate::feedback::FeedbackConfig {
            enabled,
            alpha: if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { crate::feedback::DEFAULT_ALPHA },
            stop_distance_m: if stop_distance_m.is_finite() { stop_distance_m.max(0.0) } else { 1.0 },
            style_alpha: self.engine.config().feedback.style_alpha,
            hold_near_goals: self.style_everywhere && self.style_active,
            ..crate::feedback::FeedbackConfig::default()
        };
        self.engine.set_feedback_config(config);
    }

    /// The feedback's α toward a captured style (its legs toward the walk's), in place of α while a style is the
    /// reference; non-finite is the default (`feedback::STYLE_ALPHA`).
    #[wasm_bindgen(js_name = setStyleAlpha)]
    pub fn set_style_alpha(&mut self, alpha: f32) {
        let mut config = self.engine.config().feedback;
        config.style_alpha = if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { crate::feedback::STYLE_ALPHA };
        self.engine.set_feedback_config(config);
    }

    #[wasm_bindgen(js_name = styleAlpha)]
    pub fn style_alpha(&self) -> f32 {
        self.engine.config().feedback.style_alpha
    }

    #[wasm_bindgen(js_name = setLatentScale)]
    pub fn set_latent_scale(&mut self, scale: f32) {
        self.engine.set_latent_scale(scale);
    }

    /// Intention guidance weights on the trajectory and on the pose (0, 0 = the paper's plain decoder step).
    #[wasm_bindgen(js_name = setGuidance)]
    pub fn set_guidance(&mut self, trajectory: f32, pose: f32) {
        self.engine.set_guidance(crate::model::Guidance { trajectory, pose });
    }

    /// The guidance weights in use, [trajectory, pose].
    pub fn guidance(&self) -> Vec<f32> {
        let g = self.engine.config().guidance;
        vec![g.trajectory, g.pose]
    }

    /// Onset guidance (`onset.rs`): weights added to the guidance for the first third of a second after new
    /// goals, fading out over the next third (0, 0 = none).
    #[wasm_bindgen(js_name = setOnsetGuidance)]
    pub fn set_onset_guidance(&mut self, trajectory: f32, pose: f32) {
        let onset = self.engine.config().onset;
        self.engine
            .set_onset(crate::onset::OnsetConfig { guidance: crate::model::Guidance { trajectory, pose }, ..onset });
    }

    /// The onset guidance weights in use, [trajectory, pose].
    #[wasm_bindgen(js_name = onsetGuidance)]
    pub fn onset_guidance(&self) -> Vec<f32> {
        let g = self.engine.config().onset.guidance;
        vec![g.trajectory, g.pose]
    }

    /// The intention gain (`intention.rs`): each joint's offset to its goal is scaled by it before the intention's
    /// saturating feature; 1 is the paper's, larger closes the last centimetres to a goal. Clamped to 1…10,
    /// non-finite is the default (`engine::DEFAULT_INTENTION_GAIN`).
    #[wasm_bindgen(js_name = setIntentionGain)]
    pub fn set_intention_gain(&mut self, gain: f32) {
        self.engine.set_intention_gain(gain);
    }

    /// The intention gain in use.
    #[wasm_bindgen(js_name = intentionGain)]
    pub fn intention_gain(&self) -> f32 {
        self.engine.config().intention_gain
    }

    /// Fits a style on frames `[start, end)` of a clip on this thread (the walk mixture MAP-adapted; K is for a
    /// fit from scratch, see `style.rs`) and uses it as the feedback reference. Returns the report as JSON with
    /// its explainer line. The page fits in its worker instead ([`StyleFitter`], [`Studio::use_style_mixture`]).
    #[wasm_bindgen(js_name = fitStyle)]
    pub fn fit_style(
        &mut self,
        clip: &MotionClip,
        start: usize,
        end: usize,
        k: usize,
        seed: JsValue,
    ) -> Result<String, JsError> {
        let (gmm, report) = fit_style_clip(clip, start, end, k, &seed, self.default_reference.as_ref(), "fitStyle")?;
        self.install_style(gmm, report.steps_per_s.map(|r| r as f32))?;
        style_report_json(&report)
    }

    /// Installs a style mixture fitted elsewhere (the page's fitting worker: [`StyleFitter`]) from its binary
    /// file (`Gmm::to_bytes`) as the feedback reference. `steps_per_s`, the clip's cadence from the fit's
    /// report, plays the walk at it; without one (or one that is not a positive number) the model keeps its own.
    #[wasm_bindgen(js_name = useStyleMixture)]
    pub fn use_style_mixture(&mut self, bytes: &[u8], steps_per_s: Option<f32>) -> Result<(), JsError> {
        let gmm = crate::gmm::Gmm::from_bytes(bytes).map_err(js)?;
        self.install_style(gmm, steps_per_s)
    }

    /// Model frames per shown frame: 1, or with a style's cadence the rate that walks at it.
    #[wasm_bindgen(getter, js_name = playbackRate)]
    pub fn playback_rate(&self) -> f32 {
        self.engine.playback_rate()
    }

    /// Style everywhere: while a style is the reference, keep its feedback on near goals and while standing
    /// (off: Algorithm 1 stops it within d_goal, as with the walking reference).
    #[wasm_bindgen(js_name = setStyleEverywhere)]
    pub fn set_style_everywhere(&mut self, on: bool) {
        self.style_everywhere = on;
        self.apply_feedback_rule();
    }

    #[wasm_bindgen(getter, js_name = styleEverywhere)]
    pub fn style_everywhere(&self) -> bool {
        self.style_everywhere
    }

    /// Uses the default walking reference again (or none if the app loaded none).
    #[wasm_bindgen(js_name = useDefaultReference)]
    pub fn use_default_reference(&mut self) -> Result<(), JsError> {
        let reference = self.default_reference.clone().map(crate::feedback::Reference::Mixture);
        self.engine.set_reference(reference).map_err(js)?;
        self.engine.set_restyle(None);
        self.engine.set_cadence(None);
        self.active_mixture = self.default_reference.clone();
        self.rgf_scratch = self.active_mixture.as_ref().map(|g| g.scratch()).unwrap_or_default();
        self.style_active = false;
        self.apply_feedback_rule();
        Ok(())
    }

    /// Installs the default walking reference (`rgf-walk-gmm.json`) after start-up: the app loads this large
    /// file once the first frame is on screen. It becomes the active reference unless a style is in use.
    #[wasm_bindgen(js_name = setDefaultReference)]
    pub fn set_default_reference(&mut self, gmm_json: &str) -> Result<(), JsError> {
        self.default_reference = Some(crate::gmm::Gmm::from_json(gmm_json).map_err(js)?);
        if !self.style_active {
            self.use_default_reference()?;
        } else if let Some(style) = self.active_mixture.clone() {
            let cadence = self.engine.cadence_target_steps_per_s();
            self.install_style(style, cadence)?;
        }
        Ok(())
    }

    /// Whether a default walking reference is loaded.
    #[wasm_bindgen(getter, js_name = hasDefaultReference)]
    pub fn has_default_reference(&self) -> bool {
        self.default_reference.is_some()
    }

    /// Components of the active mixture (0 without one).
    #[wasm_bindgen(getter, js_name = referenceComponents)]
    pub fn reference_components(&self) -> usize {
        self.active_mixture.as_ref().map_or(0, |g| g.components())
    }

    /// A floor click: goals for the joint slots flagged in `joints` (6 bytes, non-zero = controlled) at world
    /// XY (x, y), each at its own height `heights_m[slot]`; wrists and feet keep their side of the body. A point
    /// further than [`maxGoalDistanceM`] from the pelvis is brought in to that distance; returns the world XY used.
    #[wasm_bindgen(js_name = setClickGoals)]
    pub fn set_click_goals(&mut self, x: f32, y: f32, joints: &[u8], heights_m: &[f32]) -> Result<Vec<f32>, JsError> {
        use crate::intention::JOINT_TOKENS;
        let (Ok(joints), Ok(heights)) =
            (<&[u8; JOINT_TOKENS]>::try_from(joints), <&[f32; JOINT_TOKENS]>::try_from(heights_m))
        else {
            return Err(JsError::new("joints and heights need one entry per controllable joint (6)"));
        };
        let target = finite_point(x, y, 0.0)?.truncate();
        for &z in heights {
            finite_point(x, y, z)?;
        }
        let state = self.engine.state();
        let (target, _) = crate::steering::clamped_click(state, target);
        self.goals = crate::steering::click_goals(state, target, &joints.map(|j| j != 0), heights).map_err(js)?;
        self.waypoints.clear();
        self.apply_goals();
        Ok(vec![target.x, target.y])
    }

    /// Keyboard steering: walk toward world direction (x, y) with a pelvis goal `lead_m` ahead, renewed on
    /// every call; (0, 0) stops steering and clears the goals.
    pub fn steer(&mut self, x: f32, y: f32, lead_m: f32) {
        let Some(goals) = crate::steering::steer_goals(self.engine.state(), glam::Vec2::new(x, y), lead_m) else {
            self.clear_goals();
            return;
        };
        self.goals = goals;
        self.waypoints.clear();
        self.apply_goals();
    }

    /// In-betweening toward a keyframe's pose placed `ahead_m` in front of the character, facing its way,
    /// reached in `frames` frames.
    #[wasm_bindgen(js_name = setInbetweenAhead)]
    pub fn set_inbetween_ahead(&mut self, pose: &[f32], ahead_m: f32, frames: u32) -> Result<(), JsError> {
        let root = crate::steering::root_ahead(self.engine.state(), ahead_m);
        self.set_inbetween(pose, &root, frames)
    }

    /// Goal markers to draw: `[slot, x, y, z, active]` per marker (active = 1 for goals pursued now, 0 for
    /// queued waypoints), metres, Z-up.
    #[wasm_bindgen(js_name = goalMarkers)]
    pub fn goal_markers(&self) -> Vec<f32> {
        let mut out = Vec::new();
        let current = self.diagnostics.get(37).copied().unwrap_or(0.0) as usize;
        if self.waypoints.is_empty() {
            for (slot, g) in self.goals.goals.iter().enumerate() {
                if let Some(g) = g {
                    let p = g.position_in_world;
                    out.extend_from_slice(&[slot as f32, p.x, p.y, p.z, 1.0]);
                }
            }
        } else {
            for (i, w) in self.waypoints.iter().enumerate().skip(current) {
                for (slot, g) in w.goals.goals.iter().enumerate() {
                    if let Some(g) = g {
                        let p = g.position_in_world;
                        out.extend_from_slice(&[slot as f32, p.x, p.y, p.z, if i == current { 1.0 } else { 0.0 }]);
                    }
                }
            }
        }
        out
    }

    /// The intention of the last step as world-space arrows, `[token, from xyz, to xyz]` per active token
    /// (tokens 0–5 the controllable joints, 6 the orientation): each joint token's saturating goal feature
    /// drawn from its joint, the orientation token as the desired facing from the pelvis, metres.
    #[wasm_bindgen(js_name = intentionArrows)]
    pub fn intention_arrows(&self) -> Vec<f32> {
        use crate::intention::{ORIENTATION_TOKEN, TOKEN_COUNT};
        let state = self.engine.state();
        let world_from_heading = glam::Quat::from_rotation_z(state.root.yaw);
        let intention = &self.engine.diagnostics().intention;
        // Arrows start at the joints as shown (after finishing); their vectors are the model's input.
        let shown = &self.finisher.pose().positions_in_world;
        let mut out = Vec::with_capacity(TOKEN_COUNT * 7);
        for t in 0..TOKEN_COUNT {
            if intention.mask[t] == 0.0 {
                continue;
            }
            let feature = glam::Vec3::from_array(intention.tokens[t]);
            let (from, v) = if t == ORIENTATION_TOKEN {
                // The token is (u.x − 1, u.y, 0) for the unit facing u.
                (shown[crate::skeleton::CanonicalJoint::Pelvis.index()], feature + glam::Vec3::X)
            } else {
                (shown[crate::skeleton::CONTROLLABLE_JOINTS[t].index()], feature)
            };
            let to = from + world_from_heading * v;
            out.push(t as f32);
            out.extend_from_slice(&from.to_array());
            out.extend_from_slice(&to.to_array());
        }
        out
    }

    /// Milliseconds per frame of the last `step` call (model + intention + RGF + kinematics).
    #[wasm_bindgen(getter, js_name = lastStepMs)]
    pub fn last_step_ms(&self) -> f64 {
        self.last_step_ms
    }

    /// Milliseconds of the RGF component search alone (Mahalanobis distance to every component of the active
    /// mixture on the current features), averaged over `reps`; 0 without a mixture. Changes nothing.
    #[wasm_bindgen(js_name = rgfCostMs)]
    pub fn rgf_cost_ms(&mut self, reps: u32) -> Result<f64, JsError> {
        let max = crate::limits::MAX_TIMING_REPS;
        if reps > max {
            return Err(JsError::new(&format!("rgfCostMs: reps = {reps} is more than {max} (a negative number?)")));
        }
        let Some(gmm) = &self.active_mixture else { return Ok(0.0) };
        let reps = reps.max(1);
        let features = &self.engine.state().pose[..crate::features::RGF_DIM];
        let start = performance_now();
        for _ in 0..reps {
            let _ = gmm.nearest(features, &mut self.rgf_scratch);
        }
        Ok((performance_now() - start) / reps as f64)
    }

    /// Advances `frames` frames (at least one, at most [`crate::limits::MAX_STEP_FRAMES`] per call, so one call
    /// blocks the page for a bounded time); returns the frame number.
    pub fn step(&mut self, frames: u32) -> Result<f64, JsError> {
        let max = crate::limits::MAX_STEP_FRAMES;
        if frames > max {
            return Err(JsError::new(&format!(
                "step: frames = {frames} is more than {max} per call (a negative number?)"
            )));
        }
        let start = performance_now();
        let frames = frames.max(1);
        let dt_secs = 1.0 / self.engine.model().meta.fps;
        for _ in 0..frames {
            let raw = self.engine.step();
            self.history.push_pose(self.finisher.finish(raw, &self.finish_goals, dt_secs));
        }
        self.last_step_ms = (performance_now() - start) / frames as f64;
        self.publish();
        Ok(self.engine.frame() as f64)
    }

    /// Turns the finishing pass (foot locking, reach, holding still without a goal) on or off; off shows the
    /// model's own motion.
    #[wasm_bindgen(js_name = setFinishing)]
    pub fn set_finishing(&mut self, on: bool) {
        self.finisher.config.enabled = on;
        self.finisher.reset(self.engine.pose());
        self.apply_goals();
        self.publish();
    }

    #[wasm_bindgen(getter)]
    pub fn finishing(&self) -> bool {
        self.finisher.config.enabled
    }

    /// What the finishing pass did in the last frame: [left planted, right planted (0/1), left lock weight, right
    /// lock weight, reach weight × 6 (pelvis, left ankle, right ankle, head, left wrist, right wrist), pelvis
    /// drop in metres, the body's shift toward where it stands in metres, the bend at the waist in radians].
    #[wasm_bindgen(js_name = finishingReport)]
    pub fn finishing_report(&self) -> Vec<f32> {
        let r = self.finisher.report();
        let mut out = Vec::with_capacity(13);
        out.extend(r.planted.iter().map(|&p| if p { 1.0 } else { 0.0 }));
        out.extend_from_slice(&r.lock_weight);
        out.extend_from_slice(&r.reach_weight);
        out.push(r.pelvis_drop_m);
        out.push(r.pelvis_shift_m);
        out.push(r.lean_rad);
        out
    }

    /// The model's frame: with a style's cadence it runs at `playbackRate` model frames a shown frame.
    #[wasm_bindgen(getter)]
    pub fn frame(&self) -> f64 {
        self.engine.frame() as f64
    }

    /// World joint positions of the shown pose, 22 × xyz, metres, Z-up: a view into the core's memory, no copy.
    /// It is valid until the next call into the core (a call may grow, and so move, that memory): read it at
    /// once, or `slice()` it to keep it.
    pub fn positions(&self) -> js_sys::Float32Array {
        // SAFETY: the view aliases `self.positions`, which lives as long as the Studio and is only written by
        // `publish`; the contract above (read before the next call) keeps the view from outliving a move.
        unsafe { js_sys::Float32Array::view(&self.positions) }
    }

    /// World joint rotations of the shown pose, 22 × quaternion (x, y, z, w): a view, valid like `positions`'.
    pub fn rotations(&self) -> js_sys::Float32Array {
        // SAFETY: as in `positions`.
        unsafe { js_sys::Float32Array::view(&self.rotations) }
    }

    /// The teaching diagnostics of the last step (layout in `DIAGNOSTICS_LEN`'s doc): a view, valid like
    /// `positions`'.
    pub fn diagnostics(&self) -> js_sys::Float32Array {
        // SAFETY: as in `positions`.
        unsafe { js_sys::Float32Array::view(&self.diagnostics) }
    }

    /// Positions of the frame `back` frames before the newest (scrubbing), or an empty array past the history.
    #[wasm_bindgen(js_name = historyPositions)]
    pub fn history_positions(&self, back: usize) -> Vec<f32> {
        let mut p = [glam::Vec3::ZERO; crate::skeleton::JOINT_COUNT];
        if self.history.positions(back, &mut p) {
            p.iter().flat_map(|v| v.to_array()).collect()
        } else {
            Vec::new()
        }
    }

    #[wasm_bindgen(getter, js_name = historyLength)]
    pub fn history_length(&self) -> usize {
        self.history.len()
    }

    /// The last `frames` frames as a clip (to export, or to fit as a style: "record the live motion").
    #[wasm_bindgen(js_name = recentClip)]
    pub fn recent_clip(&self, frames: usize) -> Result<MotionClip, JsError> {
        if self.history.len() < 2 {
            return Err(JsError::new("nothing recorded yet"));
        }
        let motion = self.history.to_motion(frames, prep::FPS);
        let report_json =
            format!("{{\"format\":\"generated\",\"rig\":\"canonical\",\"frames\":{},\"fps\":30}}", motion.frame_count);
        Ok(MotionClip { motion, report_json })
    }

    /// Makes a captured style's mixture the feedback's reference, with the stop rule its setting asks for.
    /// Model frames in `shown` shown frames at the current playback rate (a style's cadence): deadlines the
    /// user gives in seconds on screen stay seconds on screen.
    fn model_frames(&self, shown: u32) -> u64 {
        (f64::from(shown) * f64::from(self.engine.playback_rate())).round() as u64
    }

    fn install_style(&mut self, gmm: crate::gmm::Gmm, steps_per_s: Option<f32>) -> Result<(), JsError> {
        // The style's offsets and the walk's pull on the legs need the walk mixture; until it has loaded, the
        // style's pull alone carries the style.
        let restyle = match &self.default_reference {
            Some(walk) => Some(crate::restyle::Restyle::new(&gmm, walk).map_err(js)?),
            None => None,
        };
        let reference = crate::feedback::Reference::Style { style: gmm.clone(), walk: self.default_reference.clone() };
        self.engine.set_reference(Some(reference)).map_err(js)?;
        self.engine.set_restyle(restyle);
        self.engine.set_cadence(steps_per_s.and_then(crate::cadence::Cadence::new));
        self.rgf_scratch = gmm.scratch();
        self.active_mixture = Some(gmm);
        self.style_active = true;
        self.apply_feedback_rule();
        Ok(())
    }

    /// The feedback's stop rule: held near goals only while a style is the reference and style everywhere is on.
    fn apply_feedback_rule(&mut self) {
        let mut config = self.engine.config().feedback;
        config.hold_near_goals = self.style_everywhere && self.style_active;
        self.engine.set_feedback_config(config);
    }

    /// Sends the user's goals to the engine. With finishing on, the engine and the pass get the body's goals
    /// (`finishing::body_goals`): without a goal, a pelvis goal where the character stands (the model alone walks
    /// off); with a wrist, head or ankle goal, a pelvis goal where the body can reach it from.
    fn apply_goals(&mut self) {
        let body = self.finisher.config.enabled && self.waypoints.is_empty();
        let goals = if body { crate::finishing::body_goals(&self.goals, self.finisher.pose()) } else { self.goals };
        self.engine.set_goals(goals);
        self.finish_goals = goals;
    }

    fn after_reset(&mut self) {
        self.finisher.reset(self.engine.pose());
        self.apply_goals();
        self.history.clear();
        // The start as shown (a style's offsets on it), as every later frame is: the model's own state would
        // make the recording jump at its first frame.
        self.history.push_pose(self.finisher.pose());
        self.publish();
    }

    fn publish(&mut self) {
        let pose = self.finisher.pose();
        for (j, (p, q)) in pose.positions_in_world.iter().zip(&pose.rotations_in_world).enumerate() {
            self.positions[j * 3..j * 3 + 3].copy_from_slice(&p.to_array());
            self.rotations[j * 4..j * 4 + 4].copy_from_slice(&q.to_array());
        }
        let d = self.engine.diagnostics();
        let out = &mut self.diagnostics;
        out[..21].copy_from_slice(&d.intention.tokens_flat());
        out[21..28].copy_from_slice(&d.intention.mask);
        out[28] = if d.feedback.active { 1.0 } else { 0.0 };
        out[29] = d.feedback.component.map(|k| k as f32).unwrap_or(-1.0);
        out[30] = d.feedback.mahalanobis;
        out[31..37].copy_from_slice(&d.goal_distances_m);
        out[37] = d.waypoint as f32;
        out[38] = self.engine.recovered_steps as f32;
        out[39] = d.onset_weight;
    }
}

/// The bare decoder step on standardised inputs (parity checks against onnxruntime, benchmarks).
#[wasm_bindgen]
pub struct DecoderStep {
    model: crate::model::Model,
    intention: crate::intention::Intention,
    out: Vec<f32>,
}

#[wasm_bindgen]
impl DecoderStep {
    #[wasm_bindgen(constructor)]
    pub fn new(onnx: &[u8], metadata_json: &str) -> Result<DecoderStep, JsError> {
        let model = crate::model::Model::load(onnx, metadata_json).map_err(js)?;
        Ok(DecoderStep {
            model,
            intention: crate::intention::Intention::default(),
            out: vec![0.0; crate::features::DELTA_DIM],
        })
    }

    /// `pose` 265 standardised floats, `intention` 7×3, `mask` 7, `z` 64 → standardised δ (136).
    pub fn run(&mut self, pose: &[f32], intention: &[f32], mask: &[f32], z: &[f32]) -> Result<Vec<f32>, JsError> {
        use crate::intention::{TOKEN_COUNT, TOKEN_DIM};
        if pose.len() != crate::features::POSE_DIM
            || intention.len() != TOKEN_COUNT * TOKEN_DIM
            || mask.len() != TOKEN_COUNT
            || z.len() != crate::model::LATENT_DIM
        {
            return Err(JsError::new("decoder inputs must be pose 265, intention 21, mask 7, z 64 floats"));
        }
        for t in 0..TOKEN_COUNT {
            self.intention.tokens[t].copy_from_slice(&intention[t * TOKEN_DIM..(t + 1) * TOKEN_DIM]);
            self.intention.mask[t] = mask[t];
        }
        self.model.decoder.step(&mut self.out, pose, &self.intention, z);
        Ok(self.out.clone())
    }
}

/// Colours of the six goal slots (linear RGBA), the same hues as the page's legend.
const SLOT_COLOURS: [[f32; 4]; crate::intention::JOINT_TOKENS] = [
    [0.20, 0.05, 0.84, 1.0],
    [0.02, 0.12, 0.83, 1.0],
    [0.72, 0.02, 0.02, 1.0],
    [0.0, 0.40, 0.12, 1.0],
    [0.0, 0.25, 0.42, 1.0],
    [0.82, 0.13, 0.0, 1.0],
];

/// The wgpu view bound to a canvas: WebGPU when the browser has an adapter, WebGL2 otherwise. It draws a
/// [`Studio`]'s pose with its goals and the pelvis trail, a clip's frame (previews) or bare positions
/// (scrubbing, as a skeleton); the orbit camera follows the pelvis.
#[wasm_bindgen]
pub struct View {
    renderer: crate::render::Renderer,
    scene: crate::render::Scene,
    has_character: bool,
    /// The next draw puts the camera target on the pelvis instead of easing toward it.
    snap_next: bool,
    /// The studio frame last pushed onto the trail.
    trail_frame: Option<u64>,
    rotations_scratch: Vec<glam::Quat>,
    positions_scratch: Vec<glam::Vec3>,
}

#[wasm_bindgen]
impl View {
    /// Creates the renderer on `canvas` and loads the character GLB when given (else only the skeleton shows).
    pub async fn create(
        canvas: wgpu::web_sys::HtmlCanvasElement,
        character_glb: Option<Vec<u8>>,
    ) -> Result<View, JsError> {
        let mut renderer = crate::render::Renderer::new(canvas).await.map_err(js)?;
        let has_character = match character_glb {
            Some(bytes) => renderer.load_character_glb(&bytes).is_ok(),
            None => false,
        };
        let mut scene = crate::render::Scene::default();
        scene.trails.push(crate::render::Trail::new(crate::skeleton::CanonicalJoint::Pelvis, [0.35, 0.15, 0.85, 0.7]));
        Ok(View {
            renderer,
            scene,
            has_character,
            snap_next: true,
            trail_frame: None,
            rotations_scratch: Vec::new(),
            positions_scratch: Vec::new(),
        })
    }

    /// "WebGPU" or "WebGL2".
    #[wasm_bindgen(js_name = backendName)]
    pub fn backend_name(&self) -> String {
        self.renderer.backend_name().to_string()
    }

    #[wasm_bindgen(getter, js_name = hasCharacter)]
    pub fn has_character(&self) -> bool {
        self.has_character
    }

    /// Replaces the character with a user's skinned GLB whose joints map onto the canonical rig (canonical or
    /// Mixamo joint names). On any error the current character stays. Returns a one-line summary.
    #[wasm_bindgen(js_name = loadCharacter)]
    pub fn load_character(&mut self, glb: &[u8]) -> Result<String, JsError> {
        let stats = self.renderer.load_character_glb(glb).map_err(js)?;
        self.has_character = true;
        Ok(format!("{} vertices, {} triangles", stats.vertices, stats.triangles))
    }

    pub fn resize(&mut self, width_px: u32, height_px: u32) {
        self.renderer.resize(width_px.max(1), height_px.max(1));
    }

    /// Orbits by a pointer drag (pixels) and zooms by a factor.
    pub fn orbit(&mut self, dx_px: f32, dy_px: f32, zoom: f32) {
        let c = &mut self.scene.camera;
        if dx_px.is_finite() && dy_px.is_finite() {
            c.yaw_rad -= dx_px * 0.008;
            c.pitch_rad = (c.pitch_rad + dy_px * 0.006).clamp(0.05, 1.4);
        }
        if zoom.is_finite() && zoom > 0.0 {
            c.distance_m = (c.distance_m * zoom).clamp(1.5, 30.0);
        }
    }

    /// The camera's viewing direction on the floor (unit XY), for steering relative to the view.
    #[wasm_bindgen(js_name = forwardOnFloor)]
    pub fn forward_on_floor(&self) -> Vec<f32> {
        let c = &self.scene.camera;
        let d = (c.target_in_world - c.eye_in_world()).truncate().try_normalize().unwrap_or(glam::Vec2::X);
        vec![d.x, d.y]
    }

    /// The floor point (world XY, metres) under a canvas pixel, or an empty array above the horizon.
    #[wasm_bindgen(js_name = floorPoint)]
    pub fn floor_point(&self, x_px: f32, y_px: f32) -> Vec<f32> {
        crate::render::floor_point_from_pixel(&self.scene.camera, self.renderer.viewport(), x_px, y_px)
            .map_or_else(Vec::new, |p| vec![p.x, p.y])
    }

    /// World points (xyz triples) to canvas pixels (xy pairs; NaN behind the camera), for 2D overlays.
    pub fn project(&self, points: &[f32]) -> Vec<f32> {
        let viewport = self.renderer.viewport();
        let clip_from_world = self.scene.camera.clip_from_world(viewport);
        points
            .chunks_exact(3)
            .flat_map(|p| {
                let c = clip_from_world * glam::Vec4::new(p[0], p[1], p[2], 1.0);
                if c.w <= 1e-4 {
                    return [f32::NAN, f32::NAN];
                }
                [(c.x / c.w * 0.5 + 0.5) * viewport.width_px, (0.5 - c.y / c.w * 0.5) * viewport.height_px]
            })
            .collect()
    }

    /// Clears the trail and puts the camera back on the pelvis at the next draw (restarts).
    #[wasm_bindgen(js_name = clearTrail)]
    pub fn clear_trail(&mut self) {
        for t in &mut self.scene.trails {
            t.clear();
        }
        self.trail_frame = None;
        self.snap_next = true;
    }

    fn follow(&mut self, snap: bool) {
        let pelvis = self.scene.pose.positions_in_world[0];
        let goal = glam::Vec3::new(pelvis.x, pelvis.y, 0.9);
        if goal.is_finite() {
            let t = &mut self.scene.camera.target_in_world;
            *t += (goal - *t) * if snap || self.snap_next { 1.0 } else { 0.08 };
            self.snap_next = false;
        }
    }

    fn present(&mut self) -> Result<(), JsError> {
        self.renderer.update(&self.scene);
        self.renderer.render().map_err(js)
    }

    /// Draws the studio's live pose, its goal markers and the pelvis trail.
    #[wasm_bindgen(js_name = drawStudio)]
    pub fn draw_studio(&mut self, studio: &Studio, show_skeleton: bool) -> Result<(), JsError> {
        let pose = studio.finisher.pose();
        self.scene.pose.clone_from(pose);
        self.scene.show_character = self.has_character;
        self.scene.show_skeleton = show_skeleton || !self.has_character;
        if self.trail_frame != Some(pose.frame) {
            if self.trail_frame.is_some_and(|f| pose.frame < f) {
                for t in &mut self.scene.trails {
                    t.clear();
                }
            }
            for t in &mut self.scene.trails {
                t.push_from_pose(pose);
            }
            self.trail_frame = Some(pose.frame);
        }
        self.scene.goals.clear();
        for m in studio.goal_markers().chunks_exact(5) {
            let slot = (m[0] as usize).min(SLOT_COLOURS.len() - 1);
            self.scene.goals.push(crate::render::GoalMarker {
                position_in_world: glam::Vec3::new(m[1], m[2], m[3]),
                colour: SLOT_COLOURS[slot],
                active: m[4] > 0.0,
            });
        }
        self.follow(false);
        self.present()
    }

    /// Draws frame `frame` of a clip on the character (style previews), without goals.
    #[wasm_bindgen(js_name = drawClipFrame)]
    pub fn draw_clip_frame(&mut self, clip: &MotionClip, frame: usize, snap: bool) -> Result<(), JsError> {
        let m = &clip.motion;
        if m.frame_count == 0 || m.joint_count() != crate::skeleton::JOINT_COUNT {
            return Err(JsError::new("the clip is not on the canonical rig"));
        }
        let n = m.joint_count();
        self.positions_scratch.resize(n, glam::Vec3::ZERO);
        self.rotations_scratch.resize(n, glam::Quat::IDENTITY);
        m.world_pose(frame.min(m.frame_count - 1), &mut self.positions_scratch, &mut self.rotations_scratch);
        self.scene.pose.positions_in_world.copy_from_slice(&self.positions_scratch);
        self.scene.pose.rotations_in_world.copy_from_slice(&self.rotations_scratch);
        self.scene.goals.clear();
        self.scene.show_character = self.has_character;
        self.scene.show_skeleton = !self.has_character;
        self.follow(snap);
        self.present()
    }

    /// Draws bare joint positions (22 × xyz, e.g. a scrubbed history frame) as a skeleton.
    #[wasm_bindgen(js_name = drawPositions)]
    pub fn draw_positions(&mut self, positions: &[f32]) -> Result<(), JsError> {
        if positions.len() != crate::skeleton::JOINT_COUNT * 3 {
            return Err(JsError::new("positions need 22 × 3 floats"));
        }
        for (p, xyz) in self.scene.pose.positions_in_world.iter_mut().zip(positions.chunks_exact(3)) {
            *p = glam::Vec3::new(xyz[0], xyz[1], xyz[2]);
        }
        self.scene.goals.clear();
        self.scene.show_character = false;
        self.scene.show_skeleton = true;
        self.follow(false);
        self.present()
    }
}
