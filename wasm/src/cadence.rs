//! Cadence: a walk's steps per second (the ankles' forward gap changing sign while the pelvis moves), counted
//! on a captured clip and online on the model's own walk, and the playback rate that walks the model at the
//! clip's cadence, as game locomotion matches an animation's playback rate to its speed. Beyond the paper:
//! its style capture (supplementary C, D.5) changes the poses the feedback pulls toward, and a pull cannot
//! change how often the model steps (docs/results.md, "Style capture").

use glam::{Vec2, Vec3};

use crate::skeleton::{CanonicalJoint as J, JOINT_COUNT};

/// A step: the ankles' forward gap changes sign beyond this dead band.
pub const STEP_DEAD_BAND_M: f32 = 0.05;
/// Frames whose 1-s pelvis speed is below this are not walking: their steps do not count.
pub const MOVING_M_PER_S: f32 = 0.3;
/// The playback rate stays within these bounds: beyond them the model's gait would read as slow motion or
/// as a film run fast, and the engine steps the model at most twice a frame.
pub const MIN_RATE: f32 = 0.6;
pub const MAX_RATE: f32 = 1.6;
/// The model's cadence counts its steps and its walking time over about this long (exponentially weighted)…
const MEMORY_SECS: f32 = 4.0;
/// …from this much walking time on…
const MIN_WALKING_SECS: f32 = 1.0;
/// …and the rate follows its target with this time constant, so that it never jumps within a step.
const RATE_TIME_CONSTANT_SECS: f32 = 1.0;
/// The online pelvis speed is measured over the past second.
const SPEED_WINDOW: usize = 30;

/// Forward from the hips: left hip minus right hip, crossed with up, horizontal.
pub fn forward_of(positions_in_world: &[Vec3; JOINT_COUNT]) -> Vec3 {
    let across = positions_in_world[J::LeftHip.index()] - positions_in_world[J::RightHip.index()];
    across.cross(Vec3::Z).truncate().normalize_or_zero().extend(0.0)
}

/// The sides of a walk's steps: which ankle is ahead, outside the dead band.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepCounter {
    left_ahead: Option<bool>,
}

impl StepCounter {
    /// Reads one frame; true when the leading ankle changed since the last frame outside the dead band.
    pub fn update(&mut self, positions_in_world: &[Vec3; JOINT_COUNT]) -> bool {
        let gap = (positions_in_world[J::LeftAnkle.index()] - positions_in_world[J::RightAnkle.index()])
            .dot(forward_of(positions_in_world));
        if gap.is_nan() || gap.abs() <= STEP_DEAD_BAND_M {
            return false;
        }
        let left_ahead = gap > 0.0;
        let changed = self.left_ahead.is_some_and(|was| was != left_ahead);
        self.left_ahead = Some(left_ahead);
        changed
    }
}

/// The pelvis's horizontal speed at frame `t` of a recorded motion, over the second centred on it (m/s).
pub fn pelvis_speed_m_per_s(frames: &[[Vec3; JOINT_COUNT]], t: usize, fps: f32) -> f32 {
    let n = frames.len();
    let half = ((fps * 0.5).round() as usize).max(1);
    let (a, b) = (t.saturating_sub(half), (t + half).min(n.saturating_sub(1)));
    if b <= a {
        return f32::NAN;
    }
    let pelvis = J::Pelvis.index();
    (frames[b][pelvis] - frames[a][pelvis]).truncate().length() * fps / (b - a) as f32
}

/// Steps per second of a recorded motion (world positions, Z-up, metres, at `fps`) over its walking frames;
/// None with under a second of walking or no step.
pub fn steps_per_s(frames: &[[Vec3; JOINT_COUNT]], fps: f32) -> Option<f32> {
    let mut counter = StepCounter::default();
    let (mut steps, mut moving_frames) = (0usize, 0usize);
    for (t, f) in frames.iter().enumerate() {
        if !f.iter().all(|p| p.is_finite()) {
            continue;
        }
        let moving = pelvis_speed_m_per_s(frames, t, fps) >= MOVING_M_PER_S;
        if counter.update(f) && moving {
            steps += 1;
        }
        moving_frames += usize::from(moving);
    }
    let moving_secs = moving_frames as f32 / fps;
    (steps > 0 && moving_secs > 1.0).then(|| steps as f32 / moving_secs)
}

/// Online: the model's own cadence, measured on its poses as they come, and the playback rate that gives it
/// the target cadence. Allocates nothing after [`Cadence::new`].
#[derive(Clone, Debug)]
pub struct Cadence {
    target_steps_per_s: f32,
    counter: StepCounter,
    pelvis_xy: [Vec2; SPEED_WINDOW],
    seen: usize,
    /// Steps and walking seconds, each weighted by `exp(−age / MEMORY_SECS)`.
    recent_steps: f32,
    recent_walking_secs: f32,
    rate: f32,
}

impl Cadence {
    /// The rate that walks the model at `target_steps_per_s`; None for a target that is not a positive number.
    pub fn new(target_steps_per_s: f32) -> Option<Cadence> {
        (target_steps_per_s.is_finite() && target_steps_per_s > 0.0).then(|| Cadence {
            target_steps_per_s,
            counter: StepCounter::default(),
            pelvis_xy: [Vec2::ZERO; SPEED_WINDOW],
            seen: 0,
            recent_steps: 0.0,
            recent_walking_secs: 0.0,
            rate: 1.0,
        })
    }

    pub fn target_steps_per_s(&self) -> f32 {
        self.target_steps_per_s
    }

    /// The model's steps per walking second, lately (NaN before a second of walking). Counted like
    /// [`steps_per_s`], so a model that glides without stepping has a low cadence.
    pub fn model_steps_per_s(&self) -> f32 {
        if self.recent_walking_secs >= MIN_WALKING_SECS {
            self.recent_steps / self.recent_walking_secs
        } else {
            f32::NAN
        }
    }

    /// Model frames per shown frame.
    pub fn rate(&self) -> f32 {
        self.rate
    }

    /// Forgets the measured walk (a new run); the rate starts again at 1.
    pub fn reset(&mut self) {
        self.counter = StepCounter::default();
        self.seen = 0;
        self.recent_steps = 0.0;
        self.recent_walking_secs = 0.0;
        self.rate = 1.0;
    }

    /// Reads the model's pose after one of its steps (at `fps`) and moves the rate toward the target's ratio to
    /// the model's cadence. A non-finite pose is skipped.
    pub fn observe(&mut self, positions_in_world: &[Vec3; JOINT_COUNT], fps: f32) {
        let pelvis = positions_in_world[J::Pelvis.index()].truncate();
        if !pelvis.is_finite() || !fps.is_finite() || fps <= 0.0 {
            return;
        }
        let window = self.seen.min(SPEED_WINDOW - 1);
        let oldest = self.pelvis_xy[(self.seen + SPEED_WINDOW - window) % SPEED_WINDOW];
        self.pelvis_xy[self.seen % SPEED_WINDOW] = pelvis;
        self.seen += 1;
        let moving = window > 0 && pelvis.distance(oldest) * fps / window as f32 >= MOVING_M_PER_S;
        let dt_secs = 1.0 / fps;
        let keep = (-dt_secs / MEMORY_SECS).exp();
        let stepped = self.counter.update(positions_in_world) && moving;
        self.recent_steps = self.recent_steps * keep + f32::from(u8::from(stepped));
        self.recent_walking_secs = self.recent_walking_secs * keep + if moving { dt_secs } else { 0.0 };
        let model = self.model_steps_per_s();
        // Standing, the rate holds (the weighted counts decay together): the model stepping on the spot keeps
        // the style's tempo, and the next walk starts at it.
        let wanted = if model.is_finite() && model > 0.0 {
            (self.target_steps_per_s / model).clamp(MIN_RATE, MAX_RATE)
        } else {
            self.rate
        };
        self.rate += (wanted - self.rate) * (1.0 / (RATE_TIME_CONSTANT_SECS * fps)).min(1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A walk along +X at `speed_m_per_s` whose ankles swap the lead `steps_per_s` times a second: the ankles
    /// swing ±0.3 m about the pelvis.
    fn walk(secs: f32, fps: f32, speed_m_per_s: f32, steps_per_s: f32) -> Vec<[Vec3; JOINT_COUNT]> {
        let n = (secs * fps) as usize;
        (0..n)
            .map(|t| {
                let time = t as f32 / fps;
                let x = speed_m_per_s * time;
                let swing = 0.3 * (std::f32::consts::PI * steps_per_s * time).sin();
                let mut p = [Vec3::new(x, 0.0, 0.9); JOINT_COUNT];
                p[J::LeftHip.index()] = Vec3::new(x, 0.1, 0.9);
                p[J::RightHip.index()] = Vec3::new(x, -0.1, 0.9);
                p[J::LeftAnkle.index()] = Vec3::new(x + swing, 0.1, 0.1);
                p[J::RightAnkle.index()] = Vec3::new(x - swing, -0.1, 0.1);
                p
            })
            .collect()
    }

    #[test]
    fn a_recorded_walk_counts_its_steps_and_standing_counts_none() {
        let fps = 30.0;
        let rate = steps_per_s(&walk(10.0, fps, 1.2, 1.8), fps).expect("a walk");
        assert!((rate - 1.8).abs() < 0.1, "{rate}");
        // Swinging the legs on the spot is not walking.
        assert_eq!(steps_per_s(&walk(10.0, fps, 0.0, 1.8), fps), None);
    }

    #[test]
    fn the_rate_brings_the_model_to_the_target_cadence_and_holds_while_standing() {
        let fps = 30.0;
        let mut cadence = Cadence::new(1.2).expect("a target");
        for f in walk(12.0, fps, 1.2, 2.0).iter() {
            cadence.observe(f, fps);
        }
        assert!((cadence.model_steps_per_s() - 2.0).abs() < 0.15, "{}", cadence.model_steps_per_s());
        assert!((cadence.rate() - 0.6).abs() < 0.05, "{}", cadence.rate());
        let mut fast = Cadence::new(2.4).expect("a target");
        for f in walk(12.0, fps, 1.2, 2.0).iter() {
            fast.observe(f, fps);
        }
        assert!((fast.rate() - 1.2).abs() < 0.08, "{}", fast.rate());
        for f in walk(8.0, fps, 0.0, 2.0).iter() {
            cadence.observe(f, fps);
        }
        assert!((cadence.rate() - 0.6).abs() < 0.05, "{}", cadence.rate());
        cadence.reset();
        assert_eq!(cadence.rate(), 1.0);
    }

    #[test]
    fn bad_targets_and_poses_are_refused_or_skipped() {
        assert!(Cadence::new(f32::NAN).is_none());
        assert!(Cadence::new(0.0).is_none());
        let mut cadence = Cadence::new(1.5).expect("a target");
        cadence.observe(&[Vec3::NAN; JOINT_COUNT], 30.0);
        cadence.observe(&[Vec3::ZERO; JOINT_COUNT], f32::NAN);
        assert_eq!(cadence.rate(), 1.0);
    }
}
