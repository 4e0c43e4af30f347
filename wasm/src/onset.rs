//! Onset guidance: intention guidance ([`Guidance`], our addition to Algorithm 1's decoder step) for the first
//! third of a second after new goals, fading out over the next, so that the plain step walks from there.
//! Always-on guidance makes the root's step outrun the legs (the feet slide). The plain step walks with planted
//! feet, but its first frames choose what the body does: from the start pose of the data's raise-hands clips it
//! raised both hands within ten frames and stood, whatever the goal, and no later guidance brought it out of that
//! (`models/README.md`, "Intention guidance and intention gain").

use glam::Vec3;

use crate::intention::{GoalSet, JOINT_TOKENS};
use crate::model::Guidance;

/// How much guidance new goals get, and for how long.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OnsetConfig {
    /// The guidance in full ([`Guidance::OFF`]: none).
    pub guidance: Guidance,
    /// Seconds of it in full after new goals…
    pub full_secs: f32,
    /// …and the seconds it then takes to fade out.
    pub fade_secs: f32,
}

impl OnsetConfig {
    pub const OFF: OnsetConfig = OnsetConfig { guidance: Guidance::OFF, full_secs: 1.0 / 3.0, fade_secs: 1.0 / 3.0 };

    /// No guidance, or none for any time.
    pub fn is_off(&self) -> bool {
        self.guidance.is_off() || self.full_secs + self.fade_secs <= 0.0
    }

    /// Its report label: "none", or the weights and times.
    pub fn label(&self) -> String {
        if self.is_off() {
            return "none".into();
        }
        format!(
            "{} / {} for {:.2} s, fading over {:.2} s",
            self.guidance.trajectory, self.guidance.pose, self.full_secs, self.fade_secs
        )
    }

    /// Weights clamped as [`Guidance::sanitised`] does; times finite, 0…10 s.
    pub fn sanitised(self) -> OnsetConfig {
        let secs = |s: f32, default: f32| if s.is_finite() { s.clamp(0.0, 10.0) } else { default };
        OnsetConfig {
            guidance: self.guidance.sanitised(),
            full_secs: secs(self.full_secs, OnsetConfig::OFF.full_secs),
            fade_secs: secs(self.fade_secs, OnsetConfig::OFF.fade_secs),
        }
    }
}

impl Default for OnsetConfig {
    fn default() -> Self {
        OnsetConfig::OFF
    }
}

/// A goal that moves farther than this in one frame is a new goal (m): keyboard steering's goal, carried ahead
/// of the walker, moves a few centimetres a frame and never restarts the onset; a click or a new waypoint does.
pub const NEW_GOAL_M: f32 = 0.5;

/// The time since the goals were set.
#[derive(Clone, Debug, Default)]
pub struct Onset {
    /// The active goals last frame (slot by slot).
    goals: [Option<Vec3>; JOINT_TOKENS],
    /// Seconds since the goals were new; `None` before any goal.
    since_secs: Option<f32>,
    weight: f32,
}

impl Onset {
    pub fn reset(&mut self) {
        *self = Onset::default();
    }

    /// The share (0…1) of the onset guidance in force for the next step.
    pub fn weight(&self) -> f32 {
        self.weight
    }

    /// The guidance for the next step: `base` plus the onset guidance at [`Onset::weight`], clamped.
    pub fn guidance(&self, base: Guidance, config: &OnsetConfig) -> Guidance {
        Guidance {
            trajectory: base.trajectory + self.weight * config.guidance.trajectory,
            pose: base.pose + self.weight * config.guidance.pose,
        }
        .sanitised()
    }

    /// Observes the goals active at `frame`, `dt_secs` after the last observation, before the step they steer.
    /// New goals (a slot gained, or a goal moved by [`NEW_GOAL_M`] or more) restart the onset; no goals end it.
    /// Allocates nothing.
    pub fn observe(&mut self, goals: &GoalSet, frame: u64, dt_secs: f32, config: &OnsetConfig) {
        let mut active = [None; JOINT_TOKENS];
        for (t, g) in goals.active(frame) {
            active[t] = Some(g.position_in_world);
        }
        let renewed = active.iter().zip(&self.goals).any(|(now, before)| match (now, before) {
            (Some(now), Some(before)) => {
                let moved_m = now.distance(*before);
                !moved_m.is_finite() || moved_m >= NEW_GOAL_M
            }
            (Some(_), None) => true,
            _ => false,
        });
        self.goals = active;
        let dt_secs = if dt_secs.is_finite() { dt_secs.max(0.0) } else { 0.0 };
        self.since_secs = match (active.iter().any(Option::is_some), renewed, self.since_secs) {
            (false, _, _) => None,
            (true, true, _) | (true, false, None) => Some(0.0),
            (true, false, Some(s)) => Some(s + dt_secs),
        };
        self.weight = match self.since_secs {
            _ if config.is_off() => 0.0,
            Some(s) if s < config.full_secs => 1.0,
            Some(s) if config.fade_secs > 0.0 => (1.0 - (s - config.full_secs) / config.fade_secs).clamp(0.0, 1.0),
            _ => 0.0,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intention::Goal;

    const DT: f32 = 1.0 / 30.0;

    fn pelvis_goal(at: Vec3) -> GoalSet {
        let mut goals = GoalSet::default();
        goals.goals[0] = Some(Goal { position_in_world: at, deadline_frame: None });
        goals
    }

    fn on() -> OnsetConfig {
        OnsetConfig { guidance: Guidance { trajectory: 3.0, pose: 0.0 }, ..OnsetConfig::OFF }
    }

    #[test]
    fn new_goals_get_guidance_that_fades_out() {
        let (config, mut onset, goals) = (on(), Onset::default(), pelvis_goal(Vec3::new(3.0, 0.0, 0.9)));
        let mut weights = Vec::new();
        for frame in 0..30 {
            onset.observe(&goals, frame, DT, &config);
            weights.push(onset.weight());
        }
        assert!(weights[..10].iter().all(|&w| w == 1.0), "{weights:?}");
        assert!(weights[10..20].windows(2).all(|w| w[1] < w[0]), "fades: {weights:?}");
        assert!(weights[21..].iter().all(|&w| w == 0.0), "{weights:?}");
        assert_eq!(onset.guidance(Guidance::OFF, &config), Guidance::OFF);
    }

    #[test]
    fn a_goal_carried_ahead_does_not_restart_it_and_a_click_does() {
        let (config, mut onset) = (on(), Onset::default());
        for frame in 0..40 {
            // Keyboard steering: the goal moves 4 cm a frame.
            onset.observe(&pelvis_goal(Vec3::new(1.5 + 0.04 * frame as f32, 0.0, 0.9)), frame, DT, &config);
        }
        assert_eq!(onset.weight(), 0.0);
        onset.observe(&pelvis_goal(Vec3::new(-2.0, 3.0, 0.9)), 40, DT, &config);
        assert_eq!(onset.weight(), 1.0);
        assert_eq!(onset.guidance(Guidance::OFF, &config), config.guidance);
    }

    #[test]
    fn no_goals_no_guidance_and_off_adds_nothing() {
        let mut onset = Onset::default();
        onset.observe(&GoalSet::default(), 0, DT, &on());
        assert_eq!(onset.weight(), 0.0);
        onset.observe(&pelvis_goal(Vec3::new(3.0, 0.0, 0.9)), 1, DT, &OnsetConfig::OFF);
        let base = Guidance { trajectory: 1.0, pose: 0.5 };
        assert_eq!(onset.guidance(base, &OnsetConfig::OFF), base);
    }

    #[test]
    fn bad_settings_are_sanitised() {
        let bad = OnsetConfig {
            guidance: Guidance { trajectory: f32::NAN, pose: 99.0 },
            full_secs: f32::INFINITY,
            fade_secs: -1.0,
        };
        let clean = bad.sanitised();
        assert_eq!(clean.guidance, Guidance { trajectory: 0.0, pose: Guidance::MAX });
        assert_eq!((clean.full_secs, clean.fade_secs), (OnsetConfig::OFF.full_secs, 0.0));
        let mut onset = Onset::default();
        onset.observe(&pelvis_goal(Vec3::new(f32::NAN, 0.0, 0.9)), 0, f32::NAN, &clean);
        assert!(onset.weight().is_finite());
    }
}
