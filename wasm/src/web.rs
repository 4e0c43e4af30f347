//! The browser/Node boundary: the only module that knows wasm-bindgen. Opaque handles, typed arrays for bulk
//! data, JSON strings for small reports; typed errors become `JsError` here and nowhere else.
#![deny(clippy::unwrap_used)]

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
}

/// Names of the canonical joints, in the order of every per-joint array.
#[wasm_bindgen(js_name = jointNames)]
pub fn joint_names() -> Vec<String> {
    JOINT_NAMES.iter().map(|s| s.to_string()).collect()
}

/// Diagnostics layout of [`Studio::diagnostics`] (floats): intention tokens 7×3, mask 7, feedback active (0/1),
/// chosen component (−1 for none), Mahalanobis distance (NaN when not computed), distance of each of the six
/// controllable joints to its goal (NaN without one), current waypoint, recovered steps.
pub const DIAGNOSTICS_LEN: usize = 21 + 7 + 3 + 6 + 2;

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
    if p.is_finite() {
        Ok(p)
    } else {
        Err(JsError::new("the target has a non-finite coordinate"))
    }
}

fn state_from_arrays(pose: &[f32], root: &[f32]) -> Result<crate::features::PoseState, JsError> {
    use crate::features::{PoseState, Root, POSE_DIM};
    let pose: &[f32; POSE_DIM] =
        pose.try_into().map_err(|_| JsError::new(&format!("a pose has {POSE_DIM} floats, got {}", pose.len())))?;
    if root.len() != 3 || !pose.iter().chain(root).all(|v| v.is_finite()) {
        return Err(JsError::new("a keyframe needs a finite pose and root [x, y, yaw]"));
    }
    Ok(PoseState::from_pose_and_root(
        pose,
        Root { pelvis_xy_in_world: glam::Vec2::new(root[0], root[1]), yaw: root[2] },
    ))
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
        seed: u64,
    ) -> Result<Studio, JsError> {
        use crate::engine::{Engine, EngineConfig};
        let model = crate::model::Model::load(onnx, metadata_json).map_err(js)?;
        let default_reference = match gmm_json {
            Some(text) => Some(crate::gmm::Gmm::from_json(&text).map_err(js)?),
            None => None,
        };
        let reference = default_reference.clone().map(crate::feedback::Reference::Mixture);
        let initial = state_from_arrays(pose, root)?;
        let config = EngineConfig { seed, ..EngineConfig::default() };
        let engine = Engine::new(model, initial, config, reference).map_err(js)?;
        let mut studio = Studio {
            engine,
            default_reference,
            goals: crate::intention::GoalSet::default(),
            waypoints: Vec::new(),
            history: crate::engine::History::new(HISTORY_FRAMES),
            positions: vec![0.0; JOINT_NAMES.len() * 3],
            rotations: vec![0.0; JOINT_NAMES.len() * 4],
            diagnostics: vec![f32::NAN; DIAGNOSTICS_LEN],
        };
        studio.history.push(studio.engine.state());
        studio.publish();
        Ok(studio)
    }

    /// Restarts from a keyframe with a seed; goals, reference and settings are kept.
    pub fn restart(&mut self, pose: &[f32], root: &[f32], seed: u64) -> Result<(), JsError> {
        let initial = state_from_arrays(pose, root)?;
        self.engine.reset(initial, seed);
        self.history.clear();
        self.history.push(self.engine.state());
        self.publish();
        Ok(())
    }

    /// Restarts from frame `frame` of a clip (on the canonical proportions, re-grounded).
    #[wasm_bindgen(js_name = restartFromClip)]
    pub fn restart_from_clip(&mut self, clip: &MotionClip, frame: usize, seed: u64) -> Result<(), JsError> {
        let motion = import::reground(crate::retarget::with_canonical_proportions(&clip.motion));
        if motion.frame_count < 2 {
            return Err(JsError::new("the clip needs at least two frames"));
        }
        let states = crate::features::states_from_motion(&motion);
        let i = frame.clamp(1, states.len() - 1);
        self.engine.reset(states[i].clone(), seed);
        self.history.clear();
        self.history.push(self.engine.state());
        self.publish();
        Ok(())
    }

    /// Sets the goal of controllable joint `joint` (0 pelvis, 1 left ankle, 2 right ankle, 3 head, 4 left wrist,
    /// 5 right wrist) at world point (x, y, z), metres, Z-up; `deadline_frames` < 0 means untimed, else the goal
    /// lapses that many frames from now.
    #[wasm_bindgen(js_name = setGoal)]
    pub fn set_goal(&mut self, joint: usize, x: f32, y: f32, z: f32, deadline_frames: i32) -> Result<(), JsError> {
        let slot = joint_slot(joint)?;
        let deadline_frame = (deadline_frames >= 0).then(|| self.engine.frame() + deadline_frames as u64);
        self.goals.goals[slot] =
            Some(crate::intention::Goal { position_in_world: finite_point(x, y, z)?, deadline_frame });
        self.waypoints.clear();
        self.engine.set_goals(self.goals);
        Ok(())
    }

    #[wasm_bindgen(js_name = clearGoal)]
    pub fn clear_goal(&mut self, joint: usize) -> Result<(), JsError> {
        self.goals.goals[joint_slot(joint)?] = None;
        self.engine.set_goals(self.goals);
        Ok(())
    }

    #[wasm_bindgen(js_name = clearGoals)]
    pub fn clear_goals(&mut self) {
        self.goals = crate::intention::GoalSet::default();
        self.waypoints.clear();
        self.engine.set_goals(self.goals);
    }

    /// Keyboard steering: a desired heading in the world XY plane (need not be normalised); (0, 0) clears it.
    #[wasm_bindgen(js_name = setHeading)]
    pub fn set_heading(&mut self, x: f32, y: f32) {
        let d = glam::Vec2::new(x, y);
        self.goals.desired_heading_in_world = d.try_normalize();
        self.engine.set_goals(self.goals);
    }

    /// Appends a waypoint for the pelvis (shift-click); the character walks the queue in order.
    #[wasm_bindgen(js_name = queueWaypoint)]
    pub fn queue_waypoint(&mut self, x: f32, y: f32, radius_m: f32) -> Result<(), JsError> {
        use crate::intention::{Goal, GoalSequence, GoalSet, Waypoint};
        let height = self.engine.state().pelvis_in_world().z;
        let goal = Goal { position_in_world: finite_point(x, y, height)?, deadline_frame: None };
        let mut goals = GoalSet::default();
        goals.goals[0] = Some(goal);
        self.waypoints
            .push(Waypoint { goals, radius_m: if radius_m.is_finite() && radius_m > 0.0 { radius_m } else { 0.2 } });
        self.goals = GoalSet::default();
        self.engine.set_sequence(GoalSequence::new(self.waypoints.clone()));
        Ok(())
    }

    /// In-betweening: reach the keyframe (pose 265 floats, root [x, y, yaw]) in `frames` frames.
    #[wasm_bindgen(js_name = setInbetween)]
    pub fn set_inbetween(&mut self, pose: &[f32], root: &[f32], frames: u32) -> Result<(), JsError> {
        let target = state_from_arrays(pose, root)?;
        let frame = self.engine.frame() + frames.max(1) as u64;
        self.engine.set_inbetween(crate::intention::InbetweenTarget { pose: target, frame });
        Ok(())
    }

    /// Feedback settings: on/off, α, and the stop distance d_goal (metres).
    #[wasm_bindgen(js_name = setFeedback)]
    pub fn set_feedback(&mut self, enabled: bool, alpha: f32, stop_distance_m: f32) {
        let config = crate::feedback::FeedbackConfig {
            enabled,
            alpha: if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { crate::feedback::DEFAULT_ALPHA },
            stop_distance_m: if stop_distance_m.is_finite() { stop_distance_m.max(0.0) } else { 1.0 },
        };
        self.engine.set_feedback_config(config);
    }

    #[wasm_bindgen(js_name = setLatentScale)]
    pub fn set_latent_scale(&mut self, scale: f32) {
        self.engine.set_latent_scale(scale);
    }

    /// Fits a style GMM (K components requested; fewer on short clips, see the report) on frames
    /// `[start, end)` of a clip and uses it as the feedback reference. Returns the fit report as JSON.
    #[wasm_bindgen(js_name = fitStyle)]
    pub fn fit_style(
        &mut self,
        clip: &MotionClip,
        start: usize,
        end: usize,
        k: usize,
        seed: u64,
    ) -> Result<String, JsError> {
        let gmm_and_report = fit_style_gmm(&clip.motion, start, end, k, seed)?;
        let report = serde_json::to_string(&gmm_and_report.1).map_err(js)?;
        self.engine.set_reference(Some(crate::feedback::Reference::Mixture(gmm_and_report.0))).map_err(js)?;
        Ok(report)
    }

    /// Uses the default walking reference again (or none if the app loaded none).
    #[wasm_bindgen(js_name = useDefaultReference)]
    pub fn use_default_reference(&mut self) -> Result<(), JsError> {
        let reference = self.default_reference.clone().map(crate::feedback::Reference::Mixture);
        self.engine.set_reference(reference).map_err(js)
    }

    /// Advances `frames` frames (at least one); returns the frame number.
    pub fn step(&mut self, frames: u32) -> f64 {
        for _ in 0..frames.max(1) {
            self.engine.step();
            self.history.push(self.engine.state());
        }
        self.publish();
        self.engine.frame() as f64
    }

    #[wasm_bindgen(getter)]
    pub fn frame(&self) -> f64 {
        self.engine.frame() as f64
    }

    /// World joint positions, 22 × xyz, metres, Z-up.
    pub fn positions(&self) -> Vec<f32> {
        self.positions.clone()
    }

    /// World joint rotations, 22 × quaternion (x, y, z, w).
    pub fn rotations(&self) -> Vec<f32> {
        self.rotations.clone()
    }

    /// The teaching diagnostics of the last step; layout in `DIAGNOSTICS_LEN`'s doc.
    pub fn diagnostics(&self) -> Vec<f32> {
        self.diagnostics.clone()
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

    fn publish(&mut self) {
        let pose = self.engine.pose();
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
    }
}

/// Fits a style mixture on the RGF features of frames `[start, end)` of a clip (canonical proportions, 30 fps).
pub fn fit_style_gmm(
    motion: &Motion,
    start: usize,
    end: usize,
    k: usize,
    seed: u64,
) -> Result<(crate::gmm::Gmm, crate::gmm::FitReport), JsError> {
    let motion = import::reground(crate::retarget::with_canonical_proportions(motion));
    let end = end.min(motion.frame_count);
    if end <= start + 1 {
        return Err(JsError::new("the style segment is empty: pick at least two frames"));
    }
    let states = crate::features::states_from_motion(&motion.slice(start, end));
    let mut data = Vec::with_capacity(states.len() * crate::features::RGF_DIM);
    for s in &states {
        data.extend_from_slice(&s.pose[..crate::features::RGF_DIM]);
    }
    let config = crate::gmm::FitConfig { components: k.clamp(1, 100), seed, ..crate::gmm::FitConfig::default() };
    crate::gmm::Gmm::fit(&data, crate::features::RGF_DIM, &config).map_err(js)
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
