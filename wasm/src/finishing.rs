//! The finishing pass, after the model and RGF and before the `Pose` is shown: foot locking (a planted foot
//! stays where it landed, on the floor, through a two-bone leg solve; the pelvis drops when a leg cannot
//! reach, and a body standing at its goal steps such a foot under itself instead) and reach (a wrist or ankle
//! goal within the limb's reach is met exactly by the limb's two-bone solve), each blended in and out over
//! frames so that nothing pops — the kinematic pass games run on a motion model's output (Holden's
//! Motion-Matching foot locking, Unreal's foot placement). It never changes bone lengths and never feeds back
//! into the model: the next step starts from the model's own state (ARCHITECTURE.md).

use glam::{Vec2, Vec3};

use crate::contact::{self, ContactDetector, ContactThresholds};
use crate::engine::Pose;
use crate::ik;
use crate::intention::{Goal, GoalSet};
use crate::skeleton::{CanonicalJoint as J, CONTROLLABLE_JOINTS, JOINT_COUNT, PARENTS};

/// Settings of the pass; [`FinishingConfig::default`] is what the page and the CLI run.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FinishingConfig {
    pub enabled: bool,
    pub foot_locking: bool,
    pub reach: bool,
    /// A locked foot lets go once the model's foot has moved this far from the lock (horizontally). The model's
    /// planted feet slide far: 0.35 m rather than 0.25 took foot skate at walking speed from 6.5 to 4.5 % and
    /// from 7.2 to 6.1 %, and the touches held from 93 to 96 % and 97 to 98 % (two seeds of the naturalness
    /// report on the committed model). The price: the pelvis drops more to keep the longer locks (head 1.28 →
    /// 1.26 m, knees 43 → 45°; the data: 1.32 m, 38°). Releasing a lock that needs more than 2–5 cm of drop
    /// instead gave 23–37 % foot skate.
    pub unlock_radius_m: f32,
    /// Frames over which a lock, a release or a reach blends in or out.
    pub blend_frames: f32,
    /// A goal further than the limb's length plus this from the limb's root gets no reach at all…
    pub reach_start_m: f32,
    /// …and one within the limb's length plus this gets the full reach.
    pub reach_full_m: f32,
}

impl Default for FinishingConfig {
    fn default() -> Self {
        FinishingConfig {
            enabled: true,
            foot_locking: true,
            reach: true,
            unlock_radius_m: 0.35,
            blend_frames: 5.0,
            reach_start_m: 0.35,
            reach_full_m: 0.05,
        }
    }
}

/// What the pass did this frame, for the teaching overlay and the tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FinishingReport {
    /// Contact of each foot (left, right) as detected on the model's output.
    pub planted: [bool; 2],
    /// How much of each foot's lock is applied (0–1).
    pub lock_weight: [f32; 2],
    /// Reach blend per controllable joint, indexed like [`crate::skeleton::CONTROLLABLE_JOINTS`] (0 where there is none).
    pub reach_weight: [f32; 6],
    /// How far the pelvis was lowered so that locked legs reach, metres.
    pub pelvis_drop_m: f32,
    /// How far the body is shifted (horizontally) to stand where it arrived, metres.
    pub pelvis_shift_m: f32,
    /// How far the upper body bends at the waist toward a wrist or head goal, radians (forward positive).
    pub lean_rad: f32,
}

/// Contacts on the model's output: its planted feet slide at up to about 1 m/s (the data's at under 0.1), and a
/// swinging foot moves at 2–4 m/s, so the pass accepts a far faster planted foot than the data's labels do.
/// Entering below 6 cm at up to 1.3 m/s (with the swing clearance and the last planted foot kept down) took
/// foot skate at walking speed on the naturalness report from 11 % (0.7 m/s) to under 5 %.
pub const MODEL_FOOT_THRESHOLDS: ContactThresholds =
    ContactThresholds { enter_height_m: 0.06, exit_height_m: 0.08, enter_speed_m_per_s: 1.3, exit_speed_m_per_s: 1.5 };

/// The chains the pass solves: (root, middle, end) joints.
const LEGS: [[J; 3]; 2] = [[J::LeftHip, J::LeftKnee, J::LeftAnkle], [J::RightHip, J::RightKnee, J::RightAnkle]];
const TOES: [J; 2] = [J::LeftFoot, J::RightFoot];
const ARMS: [[J; 3]; 2] =
    [[J::LeftShoulder, J::LeftElbow, J::LeftWrist], [J::RightShoulder, J::RightElbow, J::RightWrist]];
/// Straight limbs keep this much bend, metres short of the full stretch (a locked knee reads as stiff).
const SLACK_M: f32 = 0.005;
/// A body placement puts a wrist's target at this share of the arm's length from the shoulder, an ankle's at
/// this share of the leg's from the hip: reached without stretching.
const ARM_COMFORT: f32 = 0.8;
const LEG_COMFORT: f32 = 0.75;
/// A head goal is approached to within this lean (metres the head moves forward when the body bends).
const HEAD_LEAN_M: f32 = 0.15;
const HEAD_COMFORT: f32 = 1.0;
/// The stand-off point is at least this far short of the goal (a goal straight above the root).
const MIN_STAND_OFF_M: f32 = 0.1;
/// The upper body bends at the waist toward a wrist or head goal by at most these angles (forward, back), and
/// the body crouches (legs bending, feet planted) by at most this much for what the lean cannot reach.
const MAX_LEAN_FORWARD_RAD: f32 = 1.05;
const MAX_LEAN_BACK_RAD: f32 = 0.25;
const LEAN_SAMPLES: usize = 27;
const MAX_CROUCH_M: f32 = 0.45;
/// …and rises (on straight legs and tiptoe) by at most this much toward a head goal above the head.
const MAX_RISE_M: f32 = 0.1;
/// A released foot catching up with the model's lifts by half its remaining way, at most this much.
const MAX_CATCH_UP_LIFT_M: f32 = 0.06;
/// The last planted foot lets go once the model's foot is this high, even if the other has not landed.
const LAST_FOOT_LIFT_M: f32 = 0.15;
/// Standing at an arrived goal, a planted foot stays planted while the hip is within the leg's length plus this
/// of it (the pelvis drops for the rest).
const STANDING_REACH_M: f32 = 0.1;
/// Standing at an arrived goal, a planted foot that the pelvis would have to drop more than this to keep is
/// stepped under the body instead (the other foot stays planted): a model that takes its last small steps at
/// walking height has them held as planted, and the body settled 10 cm lower, on stretched legs.
const STANDING_STEP_DROP_M: f32 = 0.03;
/// A stepping foot lands (may lock again) once it is this close to the model's foot.
const STEP_LANDED_M: f32 = 0.02;
/// A swinging foot's lowest joint stays this far above the floor while the other foot is planted.
const SWING_CLEARANCE_M: f32 = 0.01;
/// Where the upper body bends: the first spine joint, whose subtree (spine, neck, head, arms) turns rigidly.
const WAIST: J = J::Spine1;

#[derive(Clone, Copy, Debug, Default)]
struct FootLock {
    locked: bool,
    /// Where the ankle and the toes are held while locked (world).
    ankle_in_world: Vec3,
    toe_in_world: Vec3,
    /// Correction applied to the model's ankle; it follows the lock while locked and decays after.
    offset: Vec3,
    weight: f32,
    /// Released to step under a standing body ([`STANDING_STEP_DROP_M`]) and not yet landed.
    stepping: bool,
}

/// The finishing state of one character: locks, blends and the finished pose (no allocation per frame).
#[derive(Clone, Debug)]
pub struct Finisher {
    pub config: FinishingConfig,
    detector: ContactDetector,
    feet: [FootLock; 2],
    reach_weight: [f32; 6],
    pelvis_drop_m: f32,
    /// Where the body is pinned while it stands at an arrived pelvis goal: (the goal, the pinned pelvis XY).
    hold: Option<(Vec2, Vec2)>,
    /// Horizontal shift of the whole body toward the pinned point, blended in and out.
    root_shift: Vec2,
    /// Bend at the waist (radians, blended) and the horizontal axis it turns about.
    lean_rad: f32,
    lean_axis: Vec3,
    /// How far the body crouches for a low wrist or head goal (metres, blended; part of the pelvis drop).
    crouch_m: f32,
    /// Joints that turn with the waist (its subtree).
    upper_body: [bool; JOINT_COUNT],
    report: FinishingReport,
    pose: Pose,
}

/// A pelvis goal counts as arrived at within this distance; from then on the body stands, settling onto the
/// goal at [`SETTLE_M_PER_S`].
pub const ARRIVED_M: f32 = 0.3;
pub const SETTLE_M_PER_S: f32 = 0.3;

fn rate(blend_frames: f32) -> f32 {
    if blend_frames.is_finite() && blend_frames > 1.0 {
        1.0 / blend_frames
    } else {
        1.0
    }
}

/// How far the pelvis must drop for `leg` (hip, knee, ankle) to put its ankle on `target`: 0 when it already
/// reaches, infinite when no drop would (the target is beyond the leg's length horizontally).
fn drop_to_reach(p: &[Vec3; JOINT_COUNT], leg: [J; 3], target: Vec3) -> f32 {
    let [hip, knee, ankle] = leg.map(J::index);
    let leg_m = (p[knee] - p[hip]).length() + (p[ankle] - p[knee]).length() - SLACK_M;
    let d = target - p[hip];
    // The drop h that brings the hip within leg length: |(d.xy, d.z + h)| = leg.
    let horizontal = d.truncate().length();
    if horizontal >= leg_m {
        f32::INFINITY
    } else if d.length() > leg_m {
        let reach_z = (leg_m * leg_m - horizontal * horizontal).sqrt();
        (-d.z - reach_z).max(0.0)
    } else {
        0.0
    }
}

/// Smooth 0 → 1 as `x` goes from `edge0` to `edge1`.
fn smoothstep(edge0: f32, edge1: f32, x: f32) -> f32 {
    let t = ((x - edge0) / (edge1 - edge0)).max(0.0).min(1.0);
    if t.is_finite() {
        t * t * (3.0 - 2.0 * t)
    } else {
        0.0
    }
}

impl Finisher {
    pub fn new(config: FinishingConfig, initial: &Pose) -> Finisher {
        Finisher::with_thresholds(config, MODEL_FOOT_THRESHOLDS, initial)
    }

    pub fn with_thresholds(config: FinishingConfig, thresholds: ContactThresholds, initial: &Pose) -> Finisher {
        Finisher {
            config,
            detector: ContactDetector::new(thresholds),
            feet: [FootLock::default(); 2],
            reach_weight: [0.0; 6],
            pelvis_drop_m: 0.0,
            hold: None,
            root_shift: Vec2::ZERO,
            lean_rad: 0.0,
            lean_axis: Vec3::Y,
            crouch_m: 0.0,
            upper_body: subtree_of(WAIST),
            report: FinishingReport::default(),
            pose: initial.clone(),
        }
    }

    /// Forgets every lock and blend (a restart, a new clip): the next frame starts from the model's pose.
    pub fn reset(&mut self, initial: &Pose) {
        self.detector.reset();
        self.feet = [FootLock::default(); 2];
        self.reach_weight = [0.0; 6];
        self.pelvis_drop_m = 0.0;
        self.hold = None;
        self.root_shift = Vec2::ZERO;
        self.lean_rad = 0.0;
        self.crouch_m = 0.0;
        self.report = FinishingReport::default();
        self.pose.clone_from(initial);
    }

    pub fn report(&self) -> &FinishingReport {
        &self.report
    }

    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Finishes the model's pose `raw` of frame `raw.frame` under `goals`, `dt_secs` after the previous one.
    /// With the pass disabled, or on a non-finite pose, the model's pose is passed through unchanged.
    pub fn finish(&mut self, raw: &Pose, goals: &GoalSet, dt_secs: f32) -> &Pose {
        self.pose.clone_from(raw);
        let contacts = self.detector.update(&raw.positions_in_world, dt_secs);
        self.report = FinishingReport { planted: contacts, ..FinishingReport::default() };
        let finite = raw.positions_in_world.iter().all(|p| p.is_finite());
        if !self.config.enabled || !finite {
            self.feet = [FootLock::default(); 2];
            self.reach_weight = [0.0; 6];
            self.pelvis_drop_m = 0.0;
            self.hold = None;
            self.root_shift = Vec2::ZERO;
            self.lean_rad = 0.0;
            self.crouch_m = 0.0;
            return &self.pose;
        }
        let step = rate(self.config.blend_frames);
        let frame = raw.frame;

        // Reach targets first: a limb that reaches for a goal is not locked to the floor.
        let mut reach_target: [Option<Vec3>; 6] = [None; 6];
        for (token, goal) in goals.active(frame) {
            if self.config.reach && goal.position_in_world.is_finite() {
                reach_target[token] = Some(goal.position_in_world);
            }
        }
        let ankle_token = |foot: usize| if foot == 0 { 1 } else { 2 };

        // Arrival: once the model's pelvis is within reach of its pelvis goal (the user's, or the body placement
        // of a wrist, head or ankle goal), the body is pinned and settles onto the goal (the model keeps stepping
        // on the spot; the feet lock).
        let raw_pelvis = raw.positions_in_world[J::Pelvis.index()].truncate();
        let pelvis_goal = goals.active(frame).find(|(t, _)| *t == 0).map(|(_, g)| g.position_in_world.truncate());
        self.hold = match (pelvis_goal, self.hold) {
            // Held: the pinned point settles onto the goal at walking-in-place pace, so the character ends where
            // it was sent.
            (Some(goal), Some((held, at))) if goal.distance(held) < 0.01 => {
                let settle_m = SETTLE_M_PER_S * if dt_secs.is_finite() { dt_secs.max(0.0) } else { 0.0 };
                Some((held, at + (goal - at).clamp_length_max(settle_m)))
            }
            (Some(goal), _) if raw_pelvis.distance(goal) < ARRIVED_M => Some((goal, raw_pelvis + self.root_shift)),
            _ => None,
        };
        // Held, the shift follows at once (it starts at zero when the hold latches); released, it decays.
        self.root_shift = match self.hold {
            Some((_, at)) => at - raw_pelvis,
            None => self.root_shift * (1.0 - step),
        };
        if !self.root_shift.is_finite() {
            self.root_shift = Vec2::ZERO;
        }
        let shift = self.root_shift.extend(0.0);
        for p in self.pose.positions_in_world.iter_mut() {
            *p += shift;
        }
        self.report.pelvis_shift_m = self.root_shift.length();

        // Foot locks, on the model's feet (as shifted).
        let base = self.pose.positions_in_world;
        let holding = self.hold.is_some();
        for foot in 0..2 {
            let other_planted = self.feet[1 - foot].locked;
            let lock = &mut self.feet[foot];
            let [_, _, ankle] = LEGS[foot].map(J::index);
            let lockable = self.config.foot_locking && reach_target[ankle_token(foot)].is_none();
            let ankle_now = base[ankle];
            if lock.stepping && lock.offset.length() < STEP_LANDED_M {
                lock.stepping = false;
            }
            if lockable && contacts[foot] && !lock.locked && !lock.stepping {
                // Lock where the foot is shown (a foot that let go may still be catching up with the model's),
                // its lowest joint put on the floor.
                let shown = lock.offset.truncate().extend(0.0);
                let lowest_z = contact::lowest_joint_of_foot(&base, foot).1.z;
                lock.locked = true;
                lock.ankle_in_world = ankle_now + shown - Vec3::Z * lowest_z;
                lock.toe_in_world = base[TOES[foot].index()] + shown - Vec3::Z * lowest_z;
            }
            let strayed =
                (ankle_now.truncate() - lock.ankle_in_world.truncate()).length() > self.config.unlock_radius_m;
            // Standing at an arrived goal the body stands still: a planted foot stays planted while the leg
            // reaches it, whatever the model's legs do (it keeps stepping on the spot), unless keeping it would
            // lower the pelvis (`step_under` below).
            let standing_reach = holding && {
                let [hip, knee, _] = LEGS[foot].map(J::index);
                let leg_m = base[knee].distance(base[hip]) + ankle_now.distance(base[knee]);
                base[hip].distance(lock.ankle_in_world) < leg_m + STANDING_REACH_M
            };
            // Walking, the last planted foot stays down until the other one lands (or the model's foot is well
            // up): the model's gait has frames with both feet in the air, people's does not.
            let lifted = contact::lowest_joint_of_foot(&base, foot).1.z > LAST_FOOT_LIFT_M;
            let lifted_off = !contacts[foot] && (other_planted || lifted);
            let step_under = holding
                && lock.locked
                && other_planted
                && drop_to_reach(&base, LEGS[foot], lock.ankle_in_world) > STANDING_STEP_DROP_M;
            let release = if standing_reach { !lockable || step_under } else { !lockable || lifted_off || strayed };
            if lock.locked && release {
                lock.locked = false;
                lock.stepping = step_under;
            }
            let desired = if lock.locked { lock.ankle_in_world - ankle_now } else { Vec3::ZERO };
            lock.weight += ((if lock.locked { 1.0 } else { 0.0 }) - lock.weight) * step;
            // While locked the offset follows the lock at once (the foot must not slide); released, it decays.
            lock.offset = if lock.locked { desired } else { lock.offset * (1.0 - step) };
            self.report.lock_weight[foot] = lock.weight;
        }

        // The pelvis drops when a locked leg cannot reach its ankle target.
        // A foot stepping under a standing body is not held back, so it asks for no drop.
        let mut drop_m: f32 = 0.0;
        for foot in 0..2 {
            let offset = self.feet[foot].offset;
            if offset.length_squared() < 1e-10 || self.feet[foot].stepping {
                continue;
            }
            // A target no drop brings within reach is left to the leg's solve (it stretches toward it).
            let drop = drop_to_reach(&base, LEGS[foot], base[LEGS[foot][2].index()] + offset);
            if drop.is_finite() {
                drop_m = drop_m.max(drop);
            }
        }
        // A crouch lowers the body; a rise (negative) lifts it, the planted legs straightening and the heels
        // coming up with the toes kept on the floor.
        let wanted_drop = if self.crouch_m < 0.0 { self.crouch_m } else { drop_m.min(0.25).max(self.crouch_m) };
        self.pelvis_drop_m += (wanted_drop - self.pelvis_drop_m) * step;
        let drop = self.pelvis_drop_m;
        if drop.abs() > 1e-5 {
            for p in self.pose.positions_in_world.iter_mut() {
                p.z -= drop;
            }
        }
        self.report.pelvis_drop_m = drop;

        // Legs: locks (or an ankle goal's reach).
        for foot in 0..2 {
            let token = ankle_token(foot);
            let offset = self.feet[foot].offset;
            let p = self.pose.positions_in_world;
            let [hip, knee, ankle] = LEGS[foot].map(J::index);
            let limb_m = (p[knee] - p[hip]).length() + (p[ankle] - p[knee]).length();
            let goal_target = reach_target[token].map(|g| (g, self.reach_blend(token, p[hip], g, limb_m, step)));
            // The lock's target is absolute: the drop moved the ankle, the lock did not move. A released foot
            // catching up with the model's steps over the floor rather than sliding along it.
            let lift_m =
                if self.feet[foot].locked { 0.0 } else { (0.5 * offset.truncate().length()).min(MAX_CATCH_UP_LIFT_M) };
            let lock_target = (offset.length_squared() > 1e-10).then(|| base[ankle] + offset + Vec3::Z * lift_m);
            let target = match (goal_target, lock_target) {
                (Some((g, w)), _) if w > 0.0 => Some(p[ankle].lerp(g, w)),
                (_, Some(t)) => Some(t),
                _ => None,
            };
            if goal_target.is_none() {
                self.reach_weight[token] = 0.0;
            }
            self.report.reach_weight[token] = self.reach_weight[token];
            if let Some(t) = target {
                self.solve(LEGS[foot], Some(TOES[foot]), t);
            }
            // A locked foot keeps its toes where they landed too: the ankle turns the toe bone onto them.
            let lock = self.feet[foot];
            if lock.locked && goal_target.is_none() {
                let (a, t) = (LEGS[foot][2].index(), TOES[foot].index());
                let p = &mut self.pose.positions_in_world;
                let bone = p[t] - p[a];
                let toward = lock.toe_in_world - p[a];
                let turn = ik::look_at(glam::Quat::IDENTITY, bone, toward, lock.weight);
                let r = &mut self.pose.rotations_in_world;
                r[a] = (turn * r[a]).normalize();
                p[t] = p[a] + (turn * bone).normalize_or_zero() * bone.length();
            }
        }

        // No foot under the floor: a leg whose lowest joint went below it is lifted by the depth. A foot that
        // swings while the other stands planted clears the floor by a centimetre: it lands when it locks, and
        // does not scrape along the floor before.
        for foot in 0..2 {
            let (_, lowest) = contact::lowest_joint_of_foot(&self.pose.positions_in_world, foot);
            let swinging =
                !self.feet[foot].locked && self.feet[1 - foot].locked && reach_target[ankle_token(foot)].is_none();
            let floor_m = if swinging { SWING_CLEARANCE_M } else { 0.0 };
            if lowest.z < floor_m {
                let ankle = LEGS[foot][2].index();
                let target = self.pose.positions_in_world[ankle] + Vec3::Z * (floor_m - lowest.z);
                self.solve(LEGS[foot], Some(TOES[foot]), target);
            }
        }

        // The upper body bends toward wrist and head goals beside it, and the next frames crouch for what the
        // bend cannot reach.
        self.lean(&reach_target, step);

        // Arms: a wrist goal within reach.
        for (arm, chain) in ARMS.iter().enumerate() {
            let token = 4 + arm;
            let Some(goal) = reach_target[token] else {
                self.reach_weight[token] = 0.0;
                continue;
            };
            let p = self.pose.positions_in_world;
            let [shoulder, elbow, wrist] = chain.map(J::index);
            let limb_m = (p[elbow] - p[shoulder]).length() + (p[wrist] - p[elbow]).length();
            let w = self.reach_blend(token, p[shoulder], goal, limb_m, step);
            self.report.reach_weight[token] = w;
            if w > 0.0 {
                let target = p[wrist].lerp(goal, w);
                self.solve(*chain, None, target);
            }
        }
        &self.pose
    }

    /// Bends the upper body at the waist (and sets the crouch of the following frames) so that the shoulders of
    /// wrist goals come within the arm's reach and the head onto a head goal; blended by how close the body
    /// stands to the goals, so a goal across the room does not bend it.
    fn lean(&mut self, reach_target: &[Option<Vec3>; 6], step: f32) {
        let p = self.pose.positions_in_world;
        let waist = p[WAIST.index()];
        let pelvis = p[J::Pelvis.index()];
        // (effector joint, goal, allowed distance): a shoulder within comfortable arm's reach of a wrist goal, the
        // head on its goal.
        let mut effectors: [Option<(usize, Vec3, f32)>; 3] = [None; 3];
        let mut toward = Vec2::ZERO;
        let mut near: f32 = 0.0;
        for (slot, (token, joint)) in [(3, J::Head), (4, J::LeftWrist), (5, J::RightWrist)].into_iter().enumerate() {
            let Some(goal) = reach_target[token] else { continue };
            let (effector, allowed_m) = match joint {
                J::Head => (J::Head.index(), 0.0),
                _ => {
                    let [s, e, w] = ARMS[usize::from(joint == J::RightWrist)].map(J::index);
                    (s, (p[e].distance(p[s]) + p[w].distance(p[e])) * 0.95)
                }
            };
            let horizontal_m = (goal - pelvis).truncate().length();
            let gate = smoothstep(allowed_m + 0.9, allowed_m + 0.45, horizontal_m);
            if gate <= 0.0 {
                continue;
            }
            effectors[slot] = Some((effector, goal, allowed_m));
            toward += (goal - waist).truncate() * gate;
            near = near.max(gate);
            if joint == J::Head {
                self.report.reach_weight[token] = gate;
            }
        }
        let forward = forward_of(&p);
        let direction = toward.try_normalize().unwrap_or(forward);
        let axis = Vec3::Z.cross(direction.extend(0.0)).normalize_or_zero();
        let cost = |theta: f32| -> (f32, f32) {
            let turn = glam::Quat::from_axis_angle(axis, theta);
            let (mut c, mut need) = (0.02 * theta * theta, f32::NEG_INFINITY);
            for (effector, goal, allowed_m) in effectors.iter().flatten() {
                let at = waist + turn * (p[*effector] - waist);
                let excess = at.distance(*goal) - allowed_m;
                c += 100.0 * excess.max(0.0).powi(2);
                // The crouch that would help: the vertical part of what is out of reach (negative: room to rise,
                // or for the head a goal above it, which the body rises toward on straight legs and tiptoe).
                let below = at.z - goal.z;
                let wanted = if *allowed_m == 0.0 {
                    below
                } else if below > 0.0 {
                    excess.min(below)
                } else {
                    excess.min(0.0)
                };
                need = need.max(wanted);
            }
            (c, need)
        };
        let (mut best, mut best_cost, mut need) = (0.0, f32::INFINITY, 0.0);
        if near > 0.0 && axis.length_squared() > 0.5 {
            for i in 0..LEAN_SAMPLES {
                let theta = -MAX_LEAN_BACK_RAD
                    + (MAX_LEAN_FORWARD_RAD + MAX_LEAN_BACK_RAD) * i as f32 / (LEAN_SAMPLES - 1) as f32;
                let (c, n) = cost(theta);
                if c < best_cost {
                    (best, best_cost, need) = (theta, c, n);
                }
            }
            self.lean_axis = axis;
        }
        let wanted = best * near;
        self.lean_rad += (wanted - self.lean_rad) * step;
        let crouch = if near > 0.0 && need.is_finite() { self.crouch_m + need.clamp(-0.05, 0.1) * near } else { 0.0 };
        // Only a head goal lifts the body; a wrist goal that has room to spare just lets the crouch go.
        let lowest = if effectors[0].is_some() { -MAX_RISE_M } else { 0.0 };
        self.crouch_m += (crouch.clamp(lowest, MAX_CROUCH_M) - self.crouch_m) * step;
        if !self.lean_rad.is_finite() || !self.crouch_m.is_finite() {
            (self.lean_rad, self.crouch_m) = (0.0, 0.0);
        }
        self.report.lean_rad = self.lean_rad;
        if self.lean_rad.abs() < 1e-4 {
            return;
        }
        let turn = glam::Quat::from_axis_angle(self.lean_axis, self.lean_rad);
        let positions = &mut self.pose.positions_in_world;
        let rotations = &mut self.pose.rotations_in_world;
        for j in 0..JOINT_COUNT {
            if self.upper_body[j] {
                positions[j] = waist + turn * (positions[j] - waist);
                rotations[j] = (turn * rotations[j]).normalize();
            }
        }
        // The head's last few centimetres: the neck turns the head toward its goal.
        if let Some((_, goal, _)) = effectors[0] {
            let (neck, head) = (J::Neck.index(), J::Head.index());
            let bone = positions[head] - positions[neck];
            let turned = ik::look_at(glam::Quat::IDENTITY, bone, goal - positions[neck], near * 0.5);
            rotations[neck] = (turned * rotations[neck]).normalize();
            rotations[head] = (turned * rotations[head]).normalize();
            positions[head] = positions[neck] + turned * bone;
        }
    }

    /// Moves token `token`'s reach weight toward what the distance from the limb's root to `goal` allows, and
    /// returns it.
    fn reach_blend(&mut self, token: usize, root: Vec3, goal: Vec3, limb_m: f32, step: f32) -> f32 {
        let d = root.distance(goal);
        let wanted = smoothstep(limb_m + self.config.reach_start_m, limb_m + self.config.reach_full_m, d);
        let w = &mut self.reach_weight[token];
        *w += (wanted - *w) * step;
        if !w.is_finite() {
            *w = 0.0;
        }
        *w
    }

    /// Solves `chain` (root, middle, end) onto `target` in the finished pose; `child` hangs rigidly from the end.
    fn solve(&mut self, chain: [J; 3], child: Option<J>, target: Vec3) {
        let [a, b, c] = chain.map(J::index);
        let p = &mut self.pose.positions_in_world;
        let r = &mut self.pose.rotations_in_world;
        let Some(s) = ik::two_bone(p[a], p[b], p[c], r[a], r[b], target, SLACK_M) else {
            return;
        };
        let moved = s.end_position - p[c];
        r[a] = s.root_rotation;
        r[b] = s.mid_rotation;
        p[b] = s.mid_position;
        p[c] = s.end_position;
        if let Some(child) = child {
            p[child.index()] += moved;
        }
    }
}

/// The goals the model and the pass are given for the user's `user` goals, from the pose `pose` at the moment
/// they are set. With none, a pelvis goal where the character stands, so that it stays (the model alone walks
/// off: it was trained on windows that walk on). A wrist, head or ankle goal without a pelvis goal gets a body
/// placement: a pelvis goal at the stand-off point from which that joint reaches it ([`stand_off_in_world`]),
/// so that the character walks up beside the target instead of under it.
pub fn body_goals(user: &GoalSet, pose: &Pose) -> GoalSet {
    let p = &pose.positions_in_world;
    let pelvis = p[J::Pelvis.index()];
    if user.is_empty() {
        return GoalSet::default().with_goal(J::Pelvis, Goal { position_in_world: pelvis, deadline_frame: None });
    }
    let mut goals = *user;
    if goals.goals[0].is_some() {
        return goals;
    }
    let mut sum = Vec2::ZERO;
    let mut n = 0.0;
    for (token, goal) in user.goals.iter().enumerate() {
        let Some(goal) = goal else { continue };
        if let Some(at) = stand_off_in_world(CONTROLLABLE_JOINTS[token], goal.position_in_world, p) {
            sum += at;
            n += 1.0;
        }
    }
    if n > 0.0 {
        let deadline_frame = user.goals.iter().flatten().filter_map(|g| g.deadline_frame).max();
        goals.goals[0] = Some(Goal { position_in_world: (sum / n).extend(pelvis.z), deadline_frame });
    }
    goals
}

/// Where the pelvis stands (horizontally) so that `joint` reaches `goal_in_world` comfortably, approached
/// from where the body is now (`positions_in_world`): short of the goal along the approach by the horizontal
/// reach the limb has at the goal's height, and beside it by the limb root's sideways offset from the pelvis
/// (a right wrist's target ends up to the right of the body). None for the pelvis, or a non-finite goal.
pub fn stand_off_in_world(joint: J, goal_in_world: Vec3, positions_in_world: &[Vec3; JOINT_COUNT]) -> Option<Vec2> {
    let p = positions_in_world;
    let pelvis = p[J::Pelvis.index()];
    if !goal_in_world.is_finite() || !pelvis.is_finite() {
        return None;
    }
    // The limb that reaches and its root: (root, middle, end).
    let (root, limb_m, fraction) = match joint {
        J::LeftWrist | J::RightWrist => {
            let [s, e, w] = ARMS[usize::from(joint == J::RightWrist)].map(J::index);
            (p[s], p[e].distance(p[s]) + p[w].distance(p[e]), ARM_COMFORT)
        }
        J::LeftAnkle | J::RightAnkle => {
            let [h, k, a] = LEGS[usize::from(joint == J::RightAnkle)].map(J::index);
            (p[h], p[k].distance(p[h]) + p[a].distance(p[k]), LEG_COMFORT)
        }
        J::Head => (p[J::Head.index()], HEAD_LEAN_M / HEAD_COMFORT, HEAD_COMFORT),
        _ => return None,
    };
    let away = goal_in_world.truncate() - pelvis.truncate();
    let forward = forward_of(p);
    let approach = away.try_normalize().unwrap_or(forward);
    let left = Vec2::new(-approach.y, approach.x);
    // The root's offset beside the pelvis, in the body's frame (kept when the body turns to the goal).
    let body_left = Vec2::new(-forward.y, forward.x);
    let side_m = (root.truncate() - pelvis.truncate()).dot(body_left);
    let reach_m = limb_m * fraction;
    let dz = goal_in_world.z - root.z;
    let horizontal_m = (reach_m * reach_m - dz * dz).max(0.0).sqrt().max(MIN_STAND_OFF_M);
    Some(goal_in_world.truncate() - approach * horizontal_m - left * side_m)
}

/// The joints of `root`'s subtree, `root` included.
fn subtree_of(root: J) -> [bool; JOINT_COUNT] {
    let mut inside = [false; JOINT_COUNT];
    // Parents come before their children in the canonical order.
    for j in 0..JOINT_COUNT {
        inside[j] = j == root.index() || PARENTS[j].is_some_and(|p| inside[p]);
    }
    inside
}

/// The body's forward direction (horizontal): left hip minus right hip, crossed with up.
fn forward_of(p: &[Vec3; JOINT_COUNT]) -> Vec2 {
    let across = p[J::LeftHip.index()] - p[J::RightHip.index()];
    across.cross(Vec3::Z).truncate().try_normalize().unwrap_or(Vec2::X)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::PoseState;
    use glam::Quat;

    use crate::skeleton::bone_lengths_m;

    fn standing() -> Pose {
        let s = PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::ZERO, None, 30.0);
        let lowest = s.positions_in_world.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        let mut pose =
            Pose { frame: 0, positions_in_world: s.positions_in_world, rotations_in_world: s.rotations_in_world };
        for p in pose.positions_in_world.iter_mut() {
            p.z -= lowest;
        }
        pose
    }

    /// The standing pose glided along +X by `dx`, its feet sliding with it.
    fn glided(base: &Pose, dx: f32, frame: u64) -> Pose {
        let mut p = base.clone();
        p.frame = frame;
        for x in p.positions_in_world.iter_mut() {
            x.x += dx;
        }
        p
    }

    #[test]
    fn a_sliding_planted_foot_is_held_where_it_landed_with_the_bones_kept() {
        let base = standing();
        let lengths = bone_lengths_m(&base.positions_in_world);
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let goals = GoalSet::default();
        let mut first_toe = None;
        for t in 0..20u64 {
            let raw = glided(&base, t as f32 * 0.004, t); // 12 cm/s: slow enough to count as planted
            let out = f.finish(&raw, &goals, 1.0 / 30.0).clone();
            let toe = out.positions_in_world[J::LeftFoot.index()];
            let lengths_now = bone_lengths_m(&out.positions_in_world);
            for (a, b) in lengths.iter().zip(&lengths_now) {
                assert!((a - b).abs() < 1e-3, "bone lengths kept: {a} vs {b}");
            }
            if t >= 2 {
                let first = *first_toe.get_or_insert(toe);
                assert!((toe - first).truncate().length() < 1e-3, "the toe stays put at frame {t}: {toe} vs {first}");
                assert!(toe.z.abs() < 0.01, "on the floor");
            }
        }
        assert!(f.report().planted[0] && f.report().lock_weight[0] > 0.9);
    }

    #[test]
    fn a_wrist_goal_within_reach_is_met_and_held() {
        let base = standing();
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let shoulder = base.positions_in_world[J::RightShoulder.index()];
        let goal = shoulder + Vec3::new(0.35, -0.1, 0.2);
        let goals = GoalSet::default().with_goal(J::RightWrist, Goal { position_in_world: goal, deadline_frame: None });
        let mut last = f32::INFINITY;
        for t in 0..60u64 {
            let mut raw = base.clone();
            raw.frame = t;
            let out = f.finish(&raw, &goals, 1.0 / 30.0);
            last = out.positions_in_world[J::RightWrist.index()].distance(goal);
        }
        assert!(last < 0.01, "wrist on the goal: {last} m");
        assert!((f.report().reach_weight[5] - 1.0).abs() < 1e-3);
    }

    #[test]
    fn a_goal_far_away_is_left_to_the_model_and_disabled_passes_through() {
        let base = standing();
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let goals = GoalSet::default()
            .with_goal(J::RightWrist, Goal { position_in_world: Vec3::new(5.0, 0.0, 1.0), deadline_frame: None });
        let out = f.finish(&base, &goals, 1.0 / 30.0).clone();
        assert_eq!(f.report().reach_weight[5], 0.0);
        assert!(
            out.positions_in_world[J::RightWrist.index()].distance(base.positions_in_world[J::RightWrist.index()])
                < 1e-5
        );
        let mut off = Finisher::new(FinishingConfig { enabled: false, ..FinishingConfig::default() }, &base);
        assert_eq!(off.finish(&glided(&base, 0.3, 1), &goals, 1.0 / 30.0), &glided(&base, 0.3, 1));
    }

    #[test]
    fn non_finite_poses_pass_through_without_a_panic() {
        let base = standing();
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let mut bad = base.clone();
        bad.positions_in_world[3] = Vec3::splat(f32::NAN);
        let out = f.finish(&bad, &GoalSet::default(), 1.0 / 30.0);
        assert!(out.positions_in_world[3].is_nan());
        assert!(f.finish(&base, &GoalSet::default(), f32::NAN).positions_in_world.iter().all(|p| p.is_finite()));
    }

    #[test]
    fn at_an_arrived_pelvis_goal_the_body_stays_where_it_arrived() {
        let base = standing();
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let goals = body_goals(&GoalSet::default(), &base);
        let start = base.positions_in_world[J::Pelvis.index()].truncate();
        for t in 0..60u64 {
            // The model wanders 0.2 m away and back, stepping on the spot.
            let dx = 0.2 * (t as f32 * 0.1).sin();
            let out = f.finish(&glided(&base, dx, t), &goals, 1.0 / 30.0);
            let pelvis = out.positions_in_world[J::Pelvis.index()].truncate();
            assert!(pelvis.distance(start) < 0.02, "frame {t}: {} m from where it stood", pelvis.distance(start));
        }
        // A new goal elsewhere releases the hold.
        let away = GoalSet::default()
            .with_goal(J::Pelvis, Goal { position_in_world: Vec3::new(4.0, 0.0, 0.0), deadline_frame: None });
        for t in 60..80u64 {
            f.finish(&glided(&base, 0.2, t), &away, 1.0 / 30.0);
        }
        assert!(f.report().pelvis_shift_m < 0.01, "released: {}", f.report().pelvis_shift_m);
    }

    #[test]
    fn an_arrived_body_settles_onto_its_goal() {
        let base = standing();
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let start = base.positions_in_world[J::Pelvis.index()];
        let goal = start + Vec3::new(0.25, 0.0, 0.0);
        let goals = GoalSet::default().with_goal(J::Pelvis, Goal { position_in_world: goal, deadline_frame: None });
        let mut pelvis = start;
        for t in 0..45u64 {
            let mut raw = base.clone();
            raw.frame = t;
            pelvis = f.finish(&raw, &goals, 1.0 / 30.0).positions_in_world[J::Pelvis.index()];
        }
        assert!((pelvis - goal).truncate().length() < 0.01, "settled {} m from the goal", (pelvis - goal).length());
    }

    #[test]
    fn an_arrived_body_steps_its_feet_under_it_instead_of_crouching() {
        // The body settles 0.28 m onto its goal while the model stands: the feet locked where it stood would need
        // the pelvis about 5 cm lower, so each foot in turn steps under the body (one always planted).
        let base = standing();
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let start = base.positions_in_world[J::Pelvis.index()];
        let goal = start + Vec3::new(0.28, 0.0, 0.0);
        let goals = GoalSet::default().with_goal(J::Pelvis, Goal { position_in_world: goal, deadline_frame: None });
        let (mut lowest_pelvis_m, mut least_planted) = (f32::INFINITY, f32::INFINITY);
        for t in 0..90u64 {
            let mut raw = base.clone();
            raw.frame = t;
            let out = f.finish(&raw, &goals, 1.0 / 30.0);
            lowest_pelvis_m = lowest_pelvis_m.min(out.positions_in_world[J::Pelvis.index()].z);
            if t >= 5 {
                let [l, r] = f.report().lock_weight;
                least_planted = least_planted.min(l.max(r));
            }
        }
        let out = f.pose().positions_in_world;
        assert!((out[J::Pelvis.index()] - goal).truncate().length() < 0.01, "stands on its goal");
        let settled_drop_m = start.z - out[J::Pelvis.index()].z;
        assert!(settled_drop_m < 0.01, "stands {settled_drop_m} m lower");
        assert!(start.z - lowest_pelvis_m < 0.06, "dipped {} m while stepping", start.z - lowest_pelvis_m);
        for [hip, _, ankle] in LEGS {
            let under = (out[ankle.index()] - out[hip.index()]).truncate()
                - (base.positions_in_world[ankle.index()] - base.positions_in_world[hip.index()]).truncate();
            assert!(under.length() < 0.03, "{ankle:?} {} m from under its hip", under.length());
        }
        assert!(least_planted > 0.5, "a foot stays planted: {least_planted}");
    }

    #[test]
    fn a_wrist_goal_gets_a_place_to_stand_beside_it_and_a_pelvis_goal_is_kept() {
        let base = standing();
        let pelvis = base.positions_in_world[J::Pelvis.index()];
        let forward = forward_of(&base.positions_in_world).extend(0.0);
        let left = Vec3::Z.cross(forward);
        let target = pelvis.truncate().extend(1.2) + forward * 2.0;
        let user =
            GoalSet::default().with_goal(J::RightWrist, Goal { position_in_world: target, deadline_frame: None });
        let goals = body_goals(&user, &base);
        assert_eq!(goals.goals[5], user.goals[5], "the wrist goal stays");
        let stand = goals.goals[0].expect("a pelvis goal").position_in_world;
        let ahead = (stand - pelvis).dot(forward);
        let beside = (stand - pelvis).dot(left);
        // Short of the target by most of an arm's length, and to its left so that the right hand reaches it.
        assert!((1.4..1.85).contains(&ahead), "{ahead} m ahead");
        assert!(beside > 0.05 && beside < 0.3, "{beside} m to the left");
        assert!((stand.z - pelvis.z).abs() < 1e-5);
        let with_pelvis =
            user.with_goal(J::Pelvis, Goal { position_in_world: Vec3::new(9.0, 9.0, 0.9), deadline_frame: None });
        assert_eq!(body_goals(&with_pelvis, &base), with_pelvis, "the user's pelvis goal is the placement");
        let bad = GoalSet::default()
            .with_goal(J::Head, Goal { position_in_world: Vec3::splat(f32::NAN), deadline_frame: None });
        assert!(body_goals(&bad, &base).goals[0].is_none(), "no placement for a non-finite goal");
    }

    #[test]
    fn a_low_wrist_goal_beside_the_body_is_reached_by_bending_and_crouching() {
        let base = standing();
        let lengths = bone_lengths_m(&base.positions_in_world);
        let pelvis = base.positions_in_world[J::Pelvis.index()];
        let forward = forward_of(&base.positions_in_world).extend(0.0);
        let shoulder = base.positions_in_world[J::RightShoulder.index()];
        // Half a metre in front of the right shoulder, 0.45 m above the floor: out of the arm's reach standing.
        let goal = (shoulder + forward * 0.5).truncate().extend(0.45);
        assert!(shoulder.distance(goal) > 0.8, "out of reach from the standing shoulder");
        let goals = GoalSet::default().with_goal(J::RightWrist, Goal { position_in_world: goal, deadline_frame: None });
        let mut f = Finisher::new(FinishingConfig::default(), &base);
        let mut out = base.clone();
        for t in 0..120u64 {
            let mut raw = base.clone();
            raw.frame = t;
            out = f.finish(&raw, &goals, 1.0 / 30.0).clone();
        }
        let wrist = out.positions_in_world[J::RightWrist.index()];
        assert!(wrist.distance(goal) < 0.02, "wrist {} m from the goal", wrist.distance(goal));
        assert!(f.report().lean_rad > 0.1 && f.report().pelvis_drop_m > 0.0, "{:?}", f.report());
        assert!(out.positions_in_world[J::Pelvis.index()].z < pelvis.z);
        for (a, b) in lengths.iter().zip(&bone_lengths_m(&out.positions_in_world)) {
            assert!((a - b).abs() < 1e-3, "bone lengths kept: {a} vs {b}");
        }
        // The goal gone, the body straightens up again.
        for t in 120..240u64 {
            let mut raw = base.clone();
            raw.frame = t;
            f.finish(&raw, &GoalSet::default(), 1.0 / 30.0);
        }
        assert!(f.report().lean_rad.abs() < 0.01 && f.report().pelvis_drop_m < 0.01, "{:?}", f.report());
    }

    #[test]
    fn the_waist_subtree_is_the_upper_body() {
        let upper = subtree_of(WAIST);
        for j in [J::Spine1, J::Spine3, J::Neck, J::Head, J::LeftShoulder, J::RightWrist] {
            assert!(upper[j.index()], "{j:?}");
        }
        for j in [J::Pelvis, J::LeftHip, J::RightKnee, J::LeftAnkle, J::RightFoot] {
            assert!(!upper[j.index()], "{j:?}");
        }
    }

    #[test]
    fn without_a_goal_the_body_goal_is_the_pelvis_where_it_stands() {
        let base = glided(&standing(), 2.0, 0);
        let goals = body_goals(&GoalSet::default(), &base);
        let (token, goal) = goals.active(0).next().expect("one goal");
        assert_eq!(token, 0);
        assert!((goal.position_in_world.truncate() - Vec2::new(2.0, 0.0)).length() < 1e-5);
        // At the pelvis's height, as a click sets it: a goal on the floor asks the model to crouch.
        let pelvis = base.positions_in_world[J::Pelvis.index()];
        assert!(pelvis.z > 0.5 && (goal.position_in_world.z - pelvis.z).abs() < 1e-5, "{}", goal.position_in_world);
    }
}
