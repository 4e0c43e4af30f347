//! Offline generation (`comet generate`): run the engine (Algorithm 1) from an initial pose under goals for a
//! duration and collect the motion on the canonical rig, with a summary of how grounded and finite it stayed.
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use glam::{Vec2, Vec3};
use serde::Serialize;

use crate::contact;
use crate::engine::{Engine, History};
use crate::intention::{Goal, GoalSequence, GoalSet, Waypoint};
use crate::motion::Motion;
use crate::rng::Rng;
use crate::skeleton::{CanonicalJoint, CONTROLLABLE_JOINTS};

/// What drives the character.
#[derive(Clone, Debug)]
pub enum Plan {
    /// Fixed goals (with optional deadlines, frames from the start).
    Goals(GoalSet),
    /// Pelvis waypoints in order.
    Waypoints(Vec<Vec2>),
    /// A new random pelvis goal every `every_secs`, `min_m`–`max_m` from the pelvis in a random direction (soak
    /// tests: "goals every few seconds").
    RandomPelvisGoals { every_secs: f32, min_m: f32, max_m: f32, seed: u64 },
}

/// Summary of a generated motion.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    pub frames: usize,
    pub seconds: f32,
    pub finite: bool,
    pub recovered_steps: u64,
    pub pelvis_height_min_m: f32,
    pub pelvis_height_max_m: f32,
    pub pelvis_height_mean_m: f32,
    /// Lowest foot joint over the run (negative: under the floor).
    pub lowest_foot_m: f32,
    /// Fraction of frames whose lowest foot joint is more than 2 cm under the floor.
    pub feet_under_floor_fraction: f32,
    /// Fraction of frames whose lowest foot joint is more than 15 cm above the floor (floating).
    pub feet_floating_fraction: f32,
    pub distance_travelled_m: f32,
    pub goals_set: usize,
    /// Goals whose joint came within 20 cm before the next goal was set (random-goal and waypoint plans).
    pub goals_reached: usize,
    pub feedback_active_fraction: f32,
}

/// Runs the plan for `frames` frames. Returns the motion (canonical rig) and its summary.
/// With `finishing`, each frame passes the finishing pass ([`crate::finishing`]) and the motion and summary are
/// of the finished poses, and the model gets the body's goals (`finishing::body_goals`): a plan without goals
/// holds the character where it stands, a wrist, head or ankle goal gets a place to stand.
pub fn run(
    engine: &mut Engine,
    plan: &Plan,
    frames: usize,
    finishing: Option<crate::finishing::FinishingConfig>,
) -> (Motion, Summary) {
    let fps = engine.model().meta.fps;
    let mut history = History::new(frames + 1);
    history.push(engine.state());
    let mut finisher = finishing.map(|c| crate::finishing::Finisher::new(c, engine.pose()));
    // The goals the finishing pass reaches for: the plan's (waypoints only move the pelvis).
    let mut finish_goals = GoalSet::default();
    let mut summary = Summary {
        finite: true,
        pelvis_height_min_m: f32::INFINITY,
        lowest_foot_m: f32::INFINITY,
        ..Summary::default()
    };
    let mut rng = match plan {
        Plan::RandomPelvisGoals { seed, .. } => Rng::new(*seed),
        _ => Rng::new(0),
    };
    let mut current_goal: Option<Vec3> = None;
    let mut reached_current = false;
    match plan {
        Plan::Goals(goals) => {
            finish_goals = match &finisher {
                Some(f) => crate::finishing::body_goals(goals, f.pose()),
                None => *goals,
            };
            engine.set_goals(finish_goals);
            summary.goals_set = goals.goals.iter().flatten().count();
        }
        Plan::Waypoints(points) => {
            let height = engine.state().pelvis_in_world().z;
            let waypoints = points
                .iter()
                .map(|p| Waypoint {
                    goals: GoalSet::default().with_goal(
                        CanonicalJoint::Pelvis,
                        Goal { position_in_world: Vec3::new(p.x, p.y, height), deadline_frame: None },
                    ),
                    radius_m: 0.2,
                })
                .collect();
            engine.set_sequence(GoalSequence::new(waypoints));
            summary.goals_set = points.len();
        }
        Plan::RandomPelvisGoals { .. } => {}
    }
    let mut previous_pelvis = engine.state().pelvis_in_world();
    let (mut height_sum, mut under, mut floating, mut feedback_on) = (0.0f64, 0usize, 0usize, 0usize);
    for frame in 0..frames {
        if let Plan::RandomPelvisGoals { every_secs, min_m, max_m, .. } = plan {
            let every = ((every_secs * fps).round() as usize).max(1);
            if frame % every == 0 {
                let pelvis = engine.state().pelvis_in_world();
                let angle = rng.uniform_f32() * std::f32::consts::TAU;
                let distance = min_m + (max_m - min_m) * rng.uniform_f32();
                let goal = Vec3::new(pelvis.x + distance * angle.cos(), pelvis.y + distance * angle.sin(), pelvis.z);
                finish_goals = GoalSet::default()
                    .with_goal(CanonicalJoint::Pelvis, Goal { position_in_world: goal, deadline_frame: None });
                engine.set_goals(finish_goals);
                current_goal = Some(goal);
                reached_current = false;
                summary.goals_set += 1;
            }
        }
        let raw = engine.step();
        let pose = match finisher.as_mut() {
            Some(f) => f.finish(raw, &finish_goals, 1.0 / fps),
            None => raw,
        };
        let p = pose.positions_in_world;
        if !p.iter().all(|v| v.is_finite()) {
            summary.finite = false;
        }
        let pelvis = p[CanonicalJoint::Pelvis.index()];
        summary.pelvis_height_min_m = summary.pelvis_height_min_m.min(pelvis.z);
        summary.pelvis_height_max_m = summary.pelvis_height_max_m.max(pelvis.z);
        height_sum += pelvis.z as f64;
        let foot = contact::lowest_foot_height_m(&p);
        summary.lowest_foot_m = summary.lowest_foot_m.min(foot);
        under += usize::from(foot < -0.02);
        floating += usize::from(foot > 0.15);
        summary.distance_travelled_m += (pelvis - previous_pelvis).truncate().length();
        previous_pelvis = pelvis;
        if let Some(goal) = current_goal {
            if !reached_current && pelvis.distance(goal) < 0.2 {
                reached_current = true;
                summary.goals_reached += 1;
            }
        }
        feedback_on += usize::from(engine.diagnostics().feedback.active);
        match &finisher {
            Some(f) => history.push_pose(f.pose()),
            None => history.push(engine.state()),
        }
    }
    if let Plan::Waypoints(_) = plan {
        summary.goals_reached = engine.diagnostics().waypoint;
    }
    if let Plan::Goals(goals) = plan {
        let p = engine.pose().positions_in_world;
        summary.goals_reached = CONTROLLABLE_JOINTS
            .iter()
            .zip(&goals.goals)
            .filter(|(j, g)| g.is_some_and(|g| p[j.index()].distance(g.position_in_world) < 0.2))
            .count();
    }
    summary.frames = frames;
    summary.seconds = frames as f32 / fps;
    summary.recovered_steps = engine.recovered_steps;
    let n = frames.max(1) as f32;
    summary.pelvis_height_mean_m = (height_sum / n as f64) as f32;
    summary.feet_under_floor_fraction = under as f32 / n;
    summary.feet_floating_fraction = floating as f32 / n;
    summary.feedback_active_fraction = feedback_on as f32 / n;
    (history.to_motion(frames + 1, fps), summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::EngineConfig;
    use crate::features::PoseState;
    use crate::model::Model;
    use crate::skeleton::JOINT_COUNT;
    use glam::Quat;

    #[test]
    fn a_run_collects_every_frame_and_summarises_it() {
        let start = PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::new(0.0, 0.0, 0.93), None, 30.0);
        let mut engine = Engine::new(Model::untrained(3), start, EngineConfig::default(), None).unwrap();
        let plan = Plan::RandomPelvisGoals { every_secs: 1.0, min_m: 1.0, max_m: 3.0, seed: 9 };
        let (motion, summary) = run(&mut engine, &plan, 90, None);
        assert_eq!(motion.frame_count, 91);
        assert_eq!(summary.frames, 90);
        assert_eq!(summary.goals_set, 3);
        assert!(summary.finite);
        assert!(summary.pelvis_height_min_m <= summary.pelvis_height_mean_m);
        assert!(summary.pelvis_height_mean_m <= summary.pelvis_height_max_m);
    }
}
