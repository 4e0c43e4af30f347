//! The per-frame loop of Algorithm 1 (supplementary C): intention → decoder (with our intention guidance,
//! [`Model::predict_guided`]) → pose update → Reference-Guided Feedback, seeded so the same seed gives the same
//! motion bit for bit on one build; with a captured style, its offsets on the shown pose (`restyle.rs`) and the
//! model's steps played at its cadence (`cadence.rs`).

use glam::{Quat, Vec3};

use crate::cadence::Cadence;
use crate::features::{PoseState, DELTA_DIM, RGF_DIM};
use crate::feedback::{Feedback, FeedbackConfig, FeedbackReport, Reference, INBETWEEN_ALPHA};
use crate::gmm::GmmError;
use crate::intention::{self, GoalSequence, GoalSet, InbetweenTarget, Intention, JOINT_TOKENS};
use crate::model::{Guidance, Model, LATENT_DIM};
use crate::onset::{Onset, OnsetConfig};
use crate::restyle::Restyle;
use crate::rng::Rng;
use crate::skeleton::{CONTROLLABLE_JOINTS, JOINT_COUNT};

/// What the renderer and the UI read each frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    pub frame: u64,
    pub positions_in_world: [Vec3; JOINT_COUNT],
    pub rotations_in_world: [Quat; JOINT_COUNT],
}

/// Teaching diagnostics of the last step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diagnostics {
    pub intention: Intention,
    pub feedback: FeedbackReport,
    /// Distance of each controllable joint to its goal, metres (NaN without a goal).
    pub goal_distances_m: [f32; JOINT_TOKENS],
    /// Index of the current waypoint of a goal sequence.
    pub waypoint: usize,
    /// The share (0…1) of the onset guidance in the last step ([`Onset::weight`]).
    pub onset_weight: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineConfig {
    pub seed: u64,
    pub feedback: FeedbackConfig,
    /// Scale of the latent sample z ~ N(0, s²I); 1 is the model's prior, 0 its mean motion.
    pub latent_scale: f32,
    /// Intention guidance ([`Model::predict_guided`]); [`Guidance::OFF`] is Algorithm 1's plain decoder step.
    pub guidance: Guidance,
    /// Guidance added for the first moments after new goals ([`Onset`]).
    pub onset: OnsetConfig,
    /// Scale of each joint's offset to its goal in the intention ([`intention::compute`]):
    /// [`intention::PAPER_GAIN`] is the paper's; larger, the decoder closes the last centimetres to a goal.
    pub intention_gain: f32,
}

/// The default guidance: none, Algorithm 1's plain step. The model walks to its goals on its own, and guidance
/// makes the pelvis outrun the legs, so the feet slide (`models/README.md`, "Intention guidance and intention
/// gain").
pub const DEFAULT_GUIDANCE: Guidance = Guidance::OFF;

/// The default onset guidance ([`Onset`]): none.
pub const DEFAULT_ONSET: OnsetConfig = OnsetConfig::OFF;

/// The default intention gain: twice the paper's. Far goals read as before, and the model closes the last
/// centimetres to its goals (`models/README.md`, "Intention guidance and intention gain": the single-joint
/// protocol's right wrist 55 → 75 %, the multi-joint protocol's mean with one joint 87 → 93 %).
pub const DEFAULT_INTENTION_GAIN: f32 = 2.0;

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            seed: 1,
            feedback: FeedbackConfig::default(),
            latent_scale: 1.0,
            guidance: DEFAULT_GUIDANCE,
            onset: DEFAULT_ONSET,
            intention_gain: DEFAULT_INTENTION_GAIN,
        }
    }
}

enum Control {
    Goals(GoalSet),
    Sequence(GoalSequence),
    Inbetween(InbetweenTarget),
}

pub struct Engine {
    model: Model,
    config: EngineConfig,
    state: PoseState,
    previous_state: PoseState,
    control: Control,
    feedback: Feedback,
    rng: Rng,
    frame: u64,
    z: [f32; LATENT_DIM],
    delta: [f32; DELTA_DIM],
    pose: Pose,
    diagnostics: Diagnostics,
    /// The reference and α to restore when in-betweening ends.
    saved_reference: Option<(Option<Reference>, f32)>,
    /// A captured style's offsets on the shown pose, and the pose they are added to (the model keeps `state`).
    restyle: Option<Restyle>,
    shown: PoseState,
    /// A captured style's cadence; with it the shown pose lies `lag_frames` (0…1) of a model frame before the
    /// latest one, between `shown_before` and `shown_latest` (the shown poses of the model's last two frames).
    cadence: Option<Cadence>,
    lag_frames: f32,
    shown_before: Pose,
    shown_latest: Pose,
    onset: Onset,
    /// Steps whose result was non-finite and were replaced by the previous pose (should stay 0).
    pub recovered_steps: u64,
}

impl Engine {
    pub fn new(
        model: Model,
        initial: PoseState,
        config: EngineConfig,
        reference: Option<Reference>,
    ) -> Result<Engine, GmmError> {
        let config = EngineConfig {
            onset: config.onset.sanitised(),
            intention_gain: intention::sanitised_gain(config.intention_gain, DEFAULT_INTENTION_GAIN),
            ..config
        };
        let feedback = Feedback::new(config.feedback, reference)?;
        let pose = Pose {
            frame: 0,
            positions_in_world: initial.positions_in_world,
            rotations_in_world: initial.rotations_in_world,
        };
        Ok(Engine {
            model,
            config,
            shown: initial.clone(),
            restyle: None,
            cadence: None,
            lag_frames: 0.0,
            shown_before: pose.clone(),
            shown_latest: pose.clone(),
            previous_state: initial.clone(),
            state: initial,
            control: Control::Goals(GoalSet::default()),
            feedback,
            rng: Rng::new(config.seed),
            frame: 0,
            z: [0.0; LATENT_DIM],
            delta: [0.0; DELTA_DIM],
            pose,
            diagnostics: Diagnostics {
                intention: Intention::default(),
                feedback: FeedbackReport { active: false, component: None, mahalanobis: f32::NAN },
                goal_distances_m: [f32::NAN; JOINT_TOKENS],
                waypoint: 0,
                onset_weight: 0.0,
            },
            saved_reference: None,
            onset: Onset::default(),
            recovered_steps: 0,
        })
    }

    /// Restarts from `initial` with a new seed; goals and the reference are kept, feedback re-armed.
    pub fn reset(&mut self, initial: PoseState, seed: u64) {
        self.config.seed = seed;
        self.rng = Rng::new(seed);
        self.frame = 0;
        self.previous_state = initial.clone();
        self.state = initial;
        self.feedback.reset();
        self.onset.reset();
        if let Some(cadence) = self.cadence.as_mut() {
            cadence.reset();
        }
        self.publish();
    }

    /// Replaces the current state (the next step starts from it; the frame, the seed's stream and the goals
    /// go on), e.g. to feed a corrected pose back into the model.
    pub fn replace_state(&mut self, state: PoseState) {
        self.previous_state.clone_from(&self.state);
        self.state = state;
        self.publish();
    }

    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    pub fn set_feedback_config(&mut self, config: FeedbackConfig) {
        self.config.feedback = config;
        self.feedback.config = config;
    }

    pub fn set_latent_scale(&mut self, scale: f32) {
        self.config.latent_scale = if scale.is_finite() { scale.clamp(0.0, 4.0) } else { 1.0 };
    }

    /// Intention guidance weights, each clamped to 0…[`Guidance::MAX`] (non-finite counts as 0).
    pub fn set_guidance(&mut self, guidance: Guidance) {
        self.config.guidance = guidance.sanitised();
    }

    /// The guidance added for the first moments after new goals ([`OnsetConfig::OFF`]: none).
    pub fn set_onset(&mut self, onset: OnsetConfig) {
        self.config.onset = onset.sanitised();
    }

    /// The intention gain ([`EngineConfig::intention_gain`]), clamped to the paper's 1…[`intention::MAX_GAIN`]
    /// (non-finite is [`DEFAULT_INTENTION_GAIN`]).
    pub fn set_intention_gain(&mut self, gain: f32) {
        self.config.intention_gain = intention::sanitised_gain(gain, DEFAULT_INTENTION_GAIN);
    }

    /// Swaps the feedback reference (a style GMM, a keyframe or none).
    pub fn set_reference(&mut self, reference: Option<Reference>) -> Result<(), GmmError> {
        self.feedback.set_reference(reference)
    }

    /// A captured style's offsets on the shown pose ([`Restyle`]), or none: the pose is then the model's own.
    /// The model's state ([`Engine::state`]) never carries them.
    pub fn set_restyle(&mut self, restyle: Option<Restyle>) {
        self.restyle = restyle;
        self.publish();
    }

    /// A captured style's cadence ([`Cadence`]), or none. With one, the model steps [`Cadence::rate`] times a
    /// shown frame on average (at most twice) and the pose shown lies between its last two frames; without,
    /// it steps once a frame.
    pub fn set_cadence(&mut self, cadence: Option<Cadence>) {
        self.cadence = cadence;
        self.publish();
    }

    /// The cadence the walk is played at, steps per second (none without one).
    pub fn cadence_target_steps_per_s(&self) -> Option<f32> {
        self.cadence.as_ref().map(Cadence::target_steps_per_s)
    }

    /// Model frames per shown frame (1 without a cadence).
    pub fn playback_rate(&self) -> f32 {
        self.cadence.as_ref().map_or(1.0, Cadence::rate)
    }

    /// New goals for any subset of the controllable joints (Algorithm 1 restarts its feedback).
    pub fn set_goals(&mut self, goals: GoalSet) {
        self.end_inbetween();
        self.control = Control::Goals(goals);
        self.feedback.reset();
    }

    pub fn set_sequence(&mut self, sequence: GoalSequence) {
        self.end_inbetween();
        self.control = Control::Sequence(sequence);
        self.feedback.reset();
    }

    /// In-betweening toward a full target pose at a frame (supplementary C.2): its six controllable joints
    /// become goals with that deadline, and the feedback pulls toward the target's own features with α = 0.05.
    /// The previous reference and α come back with the next `set_goals` / `set_sequence`.
    pub fn set_inbetween(&mut self, target: InbetweenTarget) {
        let mut key = Box::new([0.0f32; RGF_DIM]);
        key.copy_from_slice(&target.pose.pose[..RGF_DIM]);
        let alpha = self.feedback.config.alpha;
        self.feedback.config.alpha = INBETWEEN_ALPHA;
        // A keyframe reference is always valid, so the swap cannot fail.
        if let Ok(previous) = self.feedback.replace_reference(Some(Reference::Keyframe(key))) {
            if self.saved_reference.is_none() {
                self.saved_reference = Some((previous, alpha));
            }
        }
        self.control = Control::Inbetween(target);
        self.feedback.reset();
    }

    fn end_inbetween(&mut self) {
        if let Some((reference, alpha)) = self.saved_reference.take() {
            self.feedback.config.alpha = alpha;
            let _ = self.feedback.replace_reference(reference);
        }
    }

    pub fn frame(&self) -> u64 {
        self.frame
    }

    pub fn state(&self) -> &PoseState {
        &self.state
    }

    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diagnostics
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    fn current_goals(&mut self) -> GoalSet {
        match &mut self.control {
            Control::Goals(g) => *g,
            Control::Sequence(s) => {
                let g = s.update(&self.state, self.frame);
                self.diagnostics.waypoint = s.current_index();
                g
            }
            Control::Inbetween(t) => t.goals(),
        }
    }

    /// Advances one shown frame and returns its pose: one model step (Algorithm 1, lines 3–15), or with a
    /// cadence as many as its rate asks (zero, one or two). Allocates nothing.
    pub fn step(&mut self) -> &Pose {
        let Some(rate) = self.cadence.as_ref().map(Cadence::rate) else {
            self.advance();
            self.publish();
            return &self.pose;
        };
        let fps = self.model.meta.fps;
        self.lag_frames -= rate;
        while self.lag_frames < 0.0 {
            self.shown_before.clone_from(&self.shown_latest);
            self.advance();
            if let Some(cadence) = self.cadence.as_mut() {
                cadence.observe(&self.state.positions_in_world, fps);
            }
            self.show_state();
            self.lag_frames += 1.0;
        }
        let t = 1.0 - self.lag_frames;
        if t >= 1.0 {
            self.pose.clone_from(&self.shown_latest);
            return &self.pose;
        }
        let (before, latest) = (&self.shown_before, &self.shown_latest);
        self.pose.frame = latest.frame;
        for j in 0..JOINT_COUNT {
            self.pose.positions_in_world[j] = before.positions_in_world[j].lerp(latest.positions_in_world[j], t);
            self.pose.rotations_in_world[j] =
                before.rotations_in_world[j].slerp(latest.rotations_in_world[j], t).normalize();
        }
        &self.pose
    }

    /// One model step (Algorithm 1, lines 3–15) on the state.
    fn advance(&mut self) {
        let fps = self.model.meta.fps;
        let goals = self.current_goals();
        intention::compute(
            &mut self.diagnostics.intention,
            &self.state,
            &goals,
            self.frame,
            self.config.intention_gain,
        );
        self.rng.fill_normal(&mut self.z);
        let scale = self.config.latent_scale;
        for v in self.z.iter_mut() {
            *v *= scale;
        }
        self.onset.observe(&goals, self.frame, 1.0 / fps, &self.config.onset);
        self.diagnostics.onset_weight = self.onset.weight();
        let guidance = self.onset.guidance(self.config.guidance, &self.config.onset);
        self.model.predict_guided(&mut self.delta, &self.state.pose, &self.diagnostics.intention, &self.z, guidance);
        self.previous_state.clone_from(&self.state);
        self.state.apply_delta(&self.delta, fps);
        self.diagnostics.feedback = self.feedback.apply(&mut self.state, goals.mean_goal_xy(self.frame), fps);
        if !self.state.pose.iter().all(|x| x.is_finite()) || !self.state.root.pelvis_xy_in_world.is_finite() {
            // A bug or a broken model; hold the last good pose rather than poison every later frame.
            self.state.clone_from(&self.previous_state);
            self.recovered_steps += 1;
        }
        self.frame += 1;
        for (t, j) in CONTROLLABLE_JOINTS.iter().enumerate() {
            self.diagnostics.goal_distances_m[t] = match goals.goals[t] {
                Some(g) => self.state.positions_in_world[j.index()].distance(g.position_in_world),
                None => f32::NAN,
            };
        }
    }

    /// Shows the model's current state: the shown pose snaps to it.
    fn publish(&mut self) {
        self.show_state();
        self.shown_before.clone_from(&self.shown_latest);
        self.lag_frames = 0.0;
        self.pose.clone_from(&self.shown_latest);
    }

    /// The shown pose of the model's current state (the style's offsets added) into `shown_latest`.
    fn show_state(&mut self) {
        self.shown_latest.frame = self.frame;
        let shown = match self.restyle.as_mut() {
            Some(restyle) => {
                self.shown.clone_from(&self.state);
                restyle.apply(&mut self.shown, self.model.meta.fps);
                &self.shown
            }
            None => &self.state,
        };
        self.shown_latest.positions_in_world = shown.positions_in_world;
        self.shown_latest.rotations_in_world = shown.rotations_in_world;
    }
}

/// The recent frames of a run, for scrubbing, export and "record the live motion as a style": local rotations
/// (joint 0 = pelvis in the world) and the pelvis position, in a ring buffer allocated once.
pub struct History {
    capacity: usize,
    len: usize,
    next: usize,
    local_rotations: Vec<[Quat; JOINT_COUNT]>,
    pelvis_in_world: Vec<Vec3>,
    scratch: [Quat; JOINT_COUNT],
}

impl History {
    pub fn new(capacity_frames: usize) -> History {
        let capacity = capacity_frames.max(1);
        History {
            capacity,
            len: 0,
            next: 0,
            local_rotations: vec![[Quat::IDENTITY; JOINT_COUNT]; capacity],
            pelvis_in_world: vec![Vec3::ZERO; capacity],
            scratch: [Quat::IDENTITY; JOINT_COUNT],
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }

    /// Appends a frame, dropping the oldest when full. Allocates nothing.
    pub fn push(&mut self, state: &PoseState) {
        state.local_rotations(&mut self.scratch);
        self.local_rotations[self.next] = self.scratch;
        self.pelvis_in_world[self.next] = state.pelvis_in_world();
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Appends a shown pose (world rotations and positions, e.g. after the finishing pass), dropping the oldest
    /// when full: local rotations from the world ones, parent by parent. Allocates nothing.
    pub fn push_pose(&mut self, pose: &Pose) {
        let world = &pose.rotations_in_world;
        for (j, parent) in crate::skeleton::PARENTS.iter().enumerate() {
            self.scratch[j] = match parent {
                Some(p) => (world[*p].conjugate() * world[j]).normalize(),
                None => world[j],
            };
        }
        self.local_rotations[self.next] = self.scratch;
        self.pelvis_in_world[self.next] = pose.positions_in_world[0];
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Index into the ring of the frame `back` frames before the newest (0 = newest).
    fn slot(&self, back: usize) -> Option<usize> {
        (back < self.len).then(|| (self.next + self.capacity - 1 - back) % self.capacity)
    }

    /// World joint positions of the frame `back` frames before the newest.
    pub fn positions(&self, back: usize, out: &mut [Vec3; JOINT_COUNT]) -> bool {
        let Some(i) = self.slot(back) else { return false };
        let mut rotations = [Quat::IDENTITY; JOINT_COUNT];
        crate::skeleton::forward_kinematics(
            out,
            &mut rotations,
            self.pelvis_in_world[i],
            &self.local_rotations[i],
            &crate::skeleton::rest_offsets_m(),
        );
        true
    }

    /// The last `frames` frames (oldest first) as a canonical-rig motion at `fps`.
    pub fn to_motion(&self, frames: usize, fps: f32) -> crate::motion::Motion {
        let n = frames.min(self.len);
        let mut motion = crate::skeleton::empty_motion(fps);
        let offsets = crate::skeleton::rest_offsets_m();
        for back in (0..n).rev() {
            let Some(i) = self.slot(back) else { continue };
            motion.local_rotations.extend_from_slice(&self.local_rotations[i]);
            motion.local_translations.push(self.pelvis_in_world[i]);
            motion.local_translations.extend_from_slice(&offsets[1..]);
            motion.frame_count += 1;
        }
        motion
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intention::Goal;
    use crate::skeleton::CanonicalJoint;

    fn standing() -> PoseState {
        PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::new(0.0, 0.0, 0.93), None, 30.0)
    }

    fn engine(seed: u64) -> Engine {
        let config = EngineConfig { seed, ..EngineConfig::default() };
        Engine::new(Model::untrained(7), standing(), config, None).unwrap()
    }

    fn rollout(e: &mut Engine, frames: usize) -> Vec<[Vec3; JOINT_COUNT]> {
        (0..frames).map(|_| e.step().positions_in_world).collect()
    }

    #[test]
    fn onset_guidance_steers_the_first_frames_after_new_goals_only() {
        let goals = GoalSet::default().with_goal(
            CanonicalJoint::Pelvis,
            Goal { position_in_world: Vec3::new(3.0, 0.0, 0.9), deadline_frame: None },
        );
        let onset = OnsetConfig { guidance: Guidance { trajectory: 3.0, pose: 0.5 }, ..OnsetConfig::OFF };
        let (mut plain, mut guided) = (engine(5), engine(5));
        guided.set_onset(onset);
        plain.set_goals(goals);
        guided.set_goals(goals);
        let mut weights = Vec::new();
        let mut first_differs = false;
        for frame in 0..40 {
            let a = plain.step().positions_in_world;
            let b = guided.step().positions_in_world;
            weights.push(guided.diagnostics().onset_weight);
            if frame == 0 {
                first_differs = a != b;
            }
            assert_eq!(plain.diagnostics().onset_weight, 0.0);
        }
        assert!(first_differs, "the guided first step is the plain one");
        assert_eq!(weights[0], 1.0);
        assert!(weights[25..].iter().all(|&w| w == 0.0), "{weights:?}");
        // New goals start it again.
        guided.set_goals(GoalSet::default().with_goal(
            CanonicalJoint::Pelvis,
            Goal { position_in_world: Vec3::new(-3.0, 2.0, 0.9), deadline_frame: None },
        ));
        guided.step();
        assert_eq!(guided.diagnostics().onset_weight, 1.0);
    }

    #[test]
    fn the_same_seed_gives_the_same_motion_bit_for_bit() {
        let goals = GoalSet::default().with_goal(
            CanonicalJoint::Pelvis,
            Goal { position_in_world: Vec3::new(3.0, 0.0, 0.9), deadline_frame: None },
        );
        let (mut a, mut b, mut c) = (engine(3), engine(3), engine(4));
        for e in [&mut a, &mut b, &mut c] {
            e.set_goals(goals);
        }
        let (ra, rb, rc) = (rollout(&mut a, 120), rollout(&mut b, 120), rollout(&mut c, 120));
        assert_eq!(ra, rb);
        assert_ne!(ra, rc);
        // Reset replays the same stream.
        a.reset(standing(), 3);
        assert_eq!(rollout(&mut a, 120), ra);
    }

    #[test]
    fn a_cadence_at_rate_one_shows_the_same_motion_and_a_reset_restarts_it() {
        let goals = GoalSet::default().with_goal(
            CanonicalJoint::Pelvis,
            Goal { position_in_world: Vec3::new(3.0, 0.0, 0.9), deadline_frame: None },
        );
        let (mut plain, mut paced) = (engine(3), engine(3));
        // The untrained model does not walk, so the rate stays at 1.
        paced.set_cadence(Cadence::new(1.0));
        for e in [&mut plain, &mut paced] {
            e.set_goals(goals);
        }
        assert_eq!(rollout(&mut plain, 60), rollout(&mut paced, 60));
        assert_eq!((paced.frame(), paced.playback_rate()), (60, 1.0));
        assert_eq!(paced.cadence_target_steps_per_s(), Some(1.0));
        paced.set_cadence(None);
        assert_eq!(paced.playback_rate(), 1.0);
    }

    #[test]
    fn diagnostics_report_the_intention_and_goal_distances() {
        let mut e = engine(1);
        let goal = Vec3::new(0.0, 2.0, 1.2);
        e.set_goals(
            GoalSet::default()
                .with_goal(CanonicalJoint::RightWrist, Goal { position_in_world: goal, deadline_frame: None }),
        );
        e.step();
        let d = e.diagnostics();
        assert_eq!(d.intention.mask, [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]);
        let wrist = e.pose().positions_in_world[CanonicalJoint::RightWrist.index()];
        assert!((d.goal_distances_m[5] - wrist.distance(goal)).abs() < 1e-6);
        assert!(d.goal_distances_m[0].is_nan());
        assert!(e.state().pose.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn history_keeps_the_newest_frames_and_exports_them() {
        let mut e = engine(2);
        let mut h = History::new(50);
        for _ in 0..80 {
            e.step();
            h.push(e.state());
        }
        assert_eq!(h.len(), 50);
        let mut p = [Vec3::ZERO; JOINT_COUNT];
        assert!(h.positions(0, &mut p));
        for (a, b) in p.iter().zip(&e.pose().positions_in_world) {
            assert!(a.distance(*b) < 1e-4);
        }
        assert!(!h.positions(50, &mut p));
        let m = h.to_motion(30, 30.0);
        assert_eq!(m.frame_count, 30);
        let last = m.world_positions()[29 * JOINT_COUNT + 15];
        assert!(last.distance(e.pose().positions_in_world[15]) < 1e-4);
    }

    #[test]
    fn inbetweening_swaps_the_reference_and_restores_it() {
        let mut e = engine(1);
        e.set_inbetween(InbetweenTarget { pose: standing(), frame: 30 });
        assert!(matches!(e.feedback.reference(), Some(Reference::Keyframe(_))));
        assert_eq!(e.feedback.config.alpha, INBETWEEN_ALPHA);
        e.step();
        e.set_goals(GoalSet::default());
        assert!(e.feedback.reference().is_none());
        assert_eq!(e.feedback.config.alpha, crate::feedback::DEFAULT_ALPHA);
    }
}
