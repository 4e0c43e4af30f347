//! The style benchmark (supplementary C's style capture, D.5): does a captured style change the walk toward its
//! clip? For every style clip, the same seeded goal-driven walk is generated with that clip's style mixture; for
//! every ordered pair (A, B) of clips, output A counts when it lies closer to clip A than to clip B on
//! body-proportion-free pose features (trunk lean, head offset, elbow and knee flexion, wrist height and swing,
//! stride in leg lengths, step rate). The unstyled walk (the walking reference) is the baseline.
//! `comet eval --protocol style`.

use glam::{Vec2, Vec3};
use serde::Serialize;

use crate::cadence::{forward_of, pelvis_speed_m_per_s, Cadence, StepCounter};
use crate::engine::Engine;
use crate::features::{PoseState, RGF_DIM};
use crate::feedback::{FeedbackConfig, Reference};
use crate::finishing::{Finisher, FinishingConfig};
use crate::gmm::Gmm;
use crate::intention::{Goal, GoalSet};
use crate::motion::Motion;
use crate::restyle::Restyle;
use crate::rng::Rng;
use crate::skeleton::{CanonicalJoint as J, JOINT_COUNT};
use crate::style::{StyleOptions, StyleReport};

use super::report::{cell, Machine, ModelInfo};

/// The pose features, in the order of [`PoseFeatures::values`].
pub const FEATURE_NAMES: [&str; 8] = [
    "trunk lean (deg)",
    "head offset (deg)",
    "elbow flexion (deg)",
    "knee flexion (deg)",
    "wrist height (arm lengths)",
    "wrist swing (arm lengths)",
    "stride (leg lengths)",
    "step rate (steps/s)",
];
const FEATURES: usize = FEATURE_NAMES.len();

/// Frames whose 1-s pelvis speed is below this are not walking and are left out of the pose features.
pub use crate::cadence::MOVING_M_PER_S;
/// A pelvis goal within this distance is reached and the walk picks the next one.
const ARRIVED_M: f32 = 0.3;

#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Length of one walk, seconds.
    pub walk_secs: f32,
    /// Pelvis goals lie this far away in seeded random directions; a new one when reached or after 8 s.
    pub goal_distance_m: f32,
    /// Seeds per style (the same seeds for every style and for the baseline).
    pub seeds: usize,
    pub seed: u64,
    /// The feedback with a style (the page's: its α, held near goals).
    pub style_feedback: FeedbackConfig,
    /// The feedback of the baseline walk (the page's walking reference at its α, Algorithm 1's d_goal rule).
    pub walk_feedback: FeedbackConfig,
    pub fit: StyleOptions,
    /// The style's offsets on the shown pose ([`Restyle`]) beside the feedback's pull.
    pub restyle: bool,
    /// The clip's cadence ([`Cadence`]): the model's walk played at the clip's steps per second.
    pub cadence: bool,
    /// The walk mixture pulls the legs and the style the rest ([`Reference::Style`]); off, the style pulls all.
    pub walk_legs: bool,
    /// The finishing pass (what the page shows); None measures the model's own motion.
    pub finishing: Option<FinishingConfig>,
}

impl Settings {
    /// The page's defaults.
    pub fn page() -> Settings {
        let walk_feedback = FeedbackConfig { alpha: super::naturalness::PAGE_ALPHA, ..FeedbackConfig::default() };
        Settings {
            walk_secs: 20.0,
            goal_distance_m: 4.0,
            seeds: 2,
            seed: 1,
            style_feedback: FeedbackConfig { hold_near_goals: true, ..walk_feedback },
            walk_feedback,
            fit: StyleOptions::default(),
            restyle: true,
            cadence: true,
            walk_legs: true,
            finishing: Some(FinishingConfig::default()),
        }
    }
}

/// Body-proportion-free pose statistics of one motion (walking frames only); NaN where a motion has none.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseFeatures {
    pub values: [f64; FEATURES],
    /// Frames that counted as walking.
    pub moving_frames: usize,
}

fn angle_deg(a: Vec3, b: Vec3) -> f64 {
    f64::from(a.normalize_or_zero().dot(b.normalize_or_zero()).clamp(-1.0, 1.0).acos().to_degrees())
}

/// Measures [`FEATURE_NAMES`] on world joint positions (Z-up, metres) at `fps`.
pub fn pose_features(frames: &[[Vec3; JOINT_COUNT]], fps: f32) -> PoseFeatures {
    let mut sums = [0.0f64; FEATURES];
    let mut counts = [0usize; FEATURES];
    let mut add = |i: usize, v: f64| {
        if v.is_finite() {
            sums[i] += v;
            counts[i] += 1;
        }
    };
    let n = frames.len();
    let pelvis = J::Pelvis.index();
    let mut swings: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let (mut moving, mut moving_secs, mut distance_m, mut steps, mut leg_m_sum) =
        (0usize, 0.0f64, 0.0f64, 0usize, 0.0f64);
    let mut counter = StepCounter::default();
    for t in 0..n {
        let f = &frames[t];
        if !f.iter().all(|p| p.is_finite()) {
            continue;
        }
        // Counted as the style's cadence is (`cadence.rs`).
        let is_moving = pelvis_speed_m_per_s(frames, t, fps) >= MOVING_M_PER_S;
        if counter.update(f) && is_moving {
            steps += 1;
        }
        let forward = forward_of(f);
        if !is_moving {
            continue;
        }
        moving += 1;
        moving_secs += 1.0 / f64::from(fps);
        if t > 0 {
            distance_m += f64::from((f[pelvis] - frames[t - 1][pelvis]).truncate().length());
        }
        let trunk = f[J::Neck.index()] - f[pelvis];
        add(0, f64::from(trunk.dot(forward).atan2(trunk.z).to_degrees()));
        let head = f[J::Head.index()] - f[J::Neck.index()];
        add(1, f64::from(head.dot(forward).atan2(head.z).to_degrees()));
        for (i, (s, e, w)) in
            [(J::LeftShoulder, J::LeftElbow, J::LeftWrist), (J::RightShoulder, J::RightElbow, J::RightWrist)]
                .into_iter()
                .enumerate()
        {
            let (s, e, w) = (f[s.index()], f[e.index()], f[w.index()]);
            add(2, angle_deg(e - s, w - e));
            let arm_m = (e - s).length() + (w - e).length();
            if arm_m > 1e-3 {
                add(4, f64::from((w - s).z / arm_m));
                swings[i].push(f64::from((w - s).dot(forward) / arm_m));
            }
        }
        for (h, k, a) in [(J::LeftHip, J::LeftKnee, J::LeftAnkle), (J::RightHip, J::RightKnee, J::RightAnkle)] {
            let (h, k, a) = (f[h.index()], f[k.index()], f[a.index()]);
            add(3, angle_deg(k - h, a - k));
            leg_m_sum += f64::from((k - h).length() + (a - k).length());
        }
    }
    let mut values = [f64::NAN; FEATURES];
    for i in 0..FEATURES {
        if counts[i] > 0 {
            values[i] = sums[i] / counts[i] as f64;
        }
    }
    // Swing: the spread of each wrist's forward offset about its own mean, pooled over both sides.
    let (mut sq, mut m) = (0.0, 0usize);
    for s in &swings {
        if s.len() > 1 {
            let mean = s.iter().sum::<f64>() / s.len() as f64;
            sq += s.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
            m += s.len() - 1;
        }
    }
    if m > 0 {
        values[5] = (sq / m as f64).sqrt();
    }
    if steps > 0 && moving > 0 {
        let leg_m = leg_m_sum / (2 * moving) as f64;
        values[6] = distance_m / steps as f64 / leg_m;
    }
    if moving_secs > 1.0 {
        values[7] = steps as f64 / moving_secs;
    }
    PoseFeatures { values, moving_frames: moving }
}

/// World joint positions of a canonical-rig motion on the canonical proportions, re-grounded (as the dataset
/// and the style fit see it).
pub fn clip_positions(motion: &Motion) -> Vec<[Vec3; JOINT_COUNT]> {
    let motion = crate::import::reground(crate::retarget::with_canonical_proportions(motion));
    crate::features::states_from_motion(&motion).iter().map(|s| s.positions_in_world).collect()
}

/// One style clip of the benchmark: its name and its motion (canonical rig, 30 fps).
pub struct StyleClip {
    pub name: String,
    pub motion: Motion,
}

#[derive(Clone, Debug, Serialize)]
pub struct StyleRow {
    pub name: String,
    pub frames: usize,
    pub fit_ms: f64,
    pub fit: StyleReport,
    pub clip: PoseFeatures,
    pub styled: PoseFeatures,
}

#[derive(Clone, Debug, Serialize)]
pub struct PairShare {
    /// Over all features (each scaled by its spread across the clips).
    pub overall: f64,
    pub per_feature: Vec<(String, f64)>,
}

#[derive(Clone, Debug, Serialize)]
pub struct StyleBenchReport {
    pub warning: Option<String>,
    pub model: ModelInfo,
    pub commit: String,
    pub machine: Machine,
    pub fit_method: String,
    pub relevance_factor: f64,
    pub style_alpha: f32,
    pub style_held_near_goals: bool,
    /// The style's offsets on the shown pose ([`Restyle`]).
    pub style_offsets: bool,
    /// The model's walk played at the clip's cadence ([`Cadence`]).
    pub style_cadence: bool,
    /// The walk mixture's pull on the legs ([`Reference::Style`]).
    pub style_walk_legs: bool,
    pub finishing: bool,
    pub walk_secs: f32,
    pub seeds: usize,
    pub pairs: usize,
    /// Styled output: share of ordered pairs (A, B) where output A is closer to clip A than to clip B.
    pub styled: PairShare,
    /// The same with the unstyled walk in place of every output.
    pub unstyled: PairShare,
    /// Per feature, the median over styles of `1 − |styled − clip| / |unstyled − clip|`: the share of the walk's
    /// gap to the clip that the style closes (1 = all of it, 0 = none, negative = moved away).
    pub gap_closed: Vec<(String, f64)>,
    pub unstyled_features: PoseFeatures,
    pub fit_ms_median: f64,
    pub fit_ms_max: f64,
    pub styles: Vec<StyleRow>,
    pub wall_secs: f64,
}

/// Generates the benchmark's walks (seeds × `walk_secs`, one after the other) on `engine` with its current
/// reference and feedback; [`walk_features`] measures each walk on its own.
fn walks(engine: &mut Engine, start: &PoseState, settings: &Settings) -> Vec<[Vec3; JOINT_COUNT]> {
    let fps = engine.model().meta.fps;
    let frames = (settings.walk_secs * fps).round().max(2.0) as usize;
    let renew = (8.0 * fps) as usize;
    let mut out = Vec::with_capacity(frames * settings.seeds);
    let mut finisher = settings.finishing.map(|c| Finisher::new(c, engine.pose()));
    for trial in 0..settings.seeds {
        let seed = settings.seed.wrapping_mul(1_000_003) ^ trial as u64;
        let mut rng = Rng::with_stream(seed, 11);
        engine.reset(start.clone(), seed);
        if let Some(f) = finisher.as_mut() {
            f.reset(engine.pose());
        }
        let mut goals = GoalSet::default();
        let mut goal_xy = Vec2::ZERO;
        let mut age = usize::MAX;
        let mut here = start.positions_in_world[J::Pelvis.index()].truncate();
        // Pelvis goals at the standing pelvis height, as the page's clicks set them.
        let height_m = start.pelvis_in_world().z;
        for _ in 0..frames {
            if age >= renew || here.distance(goal_xy) < ARRIVED_M {
                let angle = rng.uniform_f32() * std::f32::consts::TAU;
                goal_xy = here + Vec2::from_angle(angle) * settings.goal_distance_m;
                goals = GoalSet::default()
                    .with_goal(J::Pelvis, Goal { position_in_world: goal_xy.extend(height_m), deadline_frame: None });
                engine.set_goals(goals);
                age = 0;
            }
            age += 1;
            let raw = engine.step();
            let shown = match finisher.as_mut() {
                Some(f) => f.finish(raw, &goals, 1.0 / fps).positions_in_world,
                None => raw.positions_in_world,
            };
            here = shown[J::Pelvis.index()].truncate();
            out.push(shown);
        }
    }
    out
}

/// Features of `seeds` walks measured one walk at a time, then averaged (weighted by walking frames).
fn walk_features(frames: &[[Vec3; JOINT_COUNT]], seeds: usize, fps: f32) -> PoseFeatures {
    let per = frames.len() / seeds.max(1);
    let parts: Vec<PoseFeatures> = frames.chunks(per.max(1)).map(|c| pose_features(c, fps)).collect();
    let mut values = [f64::NAN; FEATURES];
    for (i, v) in values.iter_mut().enumerate() {
        let (mut s, mut w) = (0.0, 0.0);
        for p in &parts {
            if p.values[i].is_finite() && p.moving_frames > 0 {
                s += p.values[i] * p.moving_frames as f64;
                w += p.moving_frames as f64;
            }
        }
        if w > 0.0 {
            *v = s / w;
        }
    }
    PoseFeatures { values, moving_frames: parts.iter().map(|p| p.moving_frames).sum() }
}

/// The share of ordered pairs (A ≠ B) with `out[A]` closer to `clips[A]` than to `clips[B]`, overall (features
/// scaled by `scale`) and per feature. A NaN feature counts as not closer.
fn pair_share(out: &[[f64; FEATURES]], clips: &[[f64; FEATURES]], scale: &[f64; FEATURES]) -> PairShare {
    let n = clips.len();
    let (mut overall, mut per, mut pairs) = (0usize, [0usize; FEATURES], 0usize);
    let distance = |a: &[f64; FEATURES], b: &[f64; FEATURES]| -> f64 {
        (0..FEATURES)
            .filter(|&i| a[i].is_finite() && b[i].is_finite() && scale[i] > 0.0)
            .map(|i| ((a[i] - b[i]) / scale[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for a in 0..n {
        for b in (0..n).filter(|&b| b != a) {
            pairs += 1;
            if distance(&out[a], &clips[a]) < distance(&out[a], &clips[b]) {
                overall += 1;
            }
            for (i, count) in per.iter_mut().enumerate() {
                if (out[a][i] - clips[a][i]).abs() < (out[a][i] - clips[b][i]).abs() {
                    *count += 1;
                }
            }
        }
    }
    let share = |c: usize| if pairs > 0 { c as f64 / pairs as f64 } else { f64::NAN };
    PairShare {
        overall: share(overall),
        per_feature: FEATURE_NAMES.iter().zip(per).map(|(n, c)| (n.to_string(), share(c))).collect(),
    }
}

/// Labels of the report that the library cannot know.
pub struct Labels {
    pub warning: Option<String>,
    pub model: ModelInfo,
    pub commit: String,
}

/// Runs the benchmark: `walk` is the walking reference (the baseline and the adaptation's prior); `engine`'s
/// reference and feedback are replaced as it goes.
pub fn evaluate(
    engine: &mut Engine,
    walk: &Gmm,
    start: &PoseState,
    clips: &[StyleClip],
    settings: &Settings,
    labels: Labels,
    progress: &mut dyn FnMut(&str),
) -> Result<StyleBenchReport, crate::style::StyleError> {
    let started = std::time::Instant::now();
    let fps = engine.model().meta.fps;
    engine.set_reference(Some(Reference::Mixture(walk.clone())))?;
    engine.set_feedback_config(settings.walk_feedback);
    engine.set_restyle(None);
    engine.set_cadence(None);
    let unstyled = walk_features(&walks(engine, start, settings), settings.seeds, fps);
    let mut rows = Vec::with_capacity(clips.len());
    for clip in clips {
        let features: Vec<f32> = crate::style::clip_features(&clip.motion, 0, clip.motion.frame_count)?;
        let fit_started = std::time::Instant::now();
        let (gmm, mut fit) = crate::style::fit_features(&features, Some(walk), &settings.fit)?;
        let fit_ms = fit_started.elapsed().as_secs_f64() * 1e3;
        let clip_positions = clip_positions(&clip.motion);
        let clip_features = pose_features(&clip_positions, clip.motion.fps());
        engine.set_restyle(if settings.restyle { Some(Restyle::new(&gmm, walk)?) } else { None });
        let clip_steps_per_s = crate::cadence::steps_per_s(&clip_positions, clip.motion.fps());
        fit.steps_per_s = clip_steps_per_s.map(f64::from);
        engine.set_cadence(clip_steps_per_s.filter(|_| settings.cadence).and_then(Cadence::new));
        let reference = Reference::Style { style: gmm, walk: settings.walk_legs.then(|| walk.clone()) };
        engine.set_reference(Some(reference))?;
        engine.set_feedback_config(settings.style_feedback);
        let styled = walk_features(&walks(engine, start, settings), settings.seeds, fps);
        progress(&format!("{}: {} (fit {fit_ms:.1} ms)", clip.name, fit.explainer()));
        rows.push(StyleRow {
            name: clip.name.clone(),
            frames: features.len() / RGF_DIM,
            fit_ms,
            fit,
            clip: clip_features,
            styled,
        });
    }
    engine.set_restyle(None);
    engine.set_cadence(None);
    let clip_values: Vec<[f64; FEATURES]> = rows.iter().map(|r| r.clip.values).collect();
    let styled_values: Vec<[f64; FEATURES]> = rows.iter().map(|r| r.styled.values).collect();
    let unstyled_values = vec![unstyled.values; rows.len()];
    let mut scale = [0.0f64; FEATURES];
    for (i, s) in scale.iter_mut().enumerate() {
        let v: Vec<f64> = clip_values.iter().map(|c| c[i]).filter(|x| x.is_finite()).collect();
        if v.len() > 1 {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            *s = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        }
    }
    let gap_closed = FEATURE_NAMES
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let v: Vec<f64> = rows
                .iter()
                .map(|r| {
                    let gap = (unstyled.values[i] - r.clip.values[i]).abs();
                    1.0 - (r.styled.values[i] - r.clip.values[i]).abs() / gap
                })
                .filter(|x| x.is_finite())
                .collect();
            let mut v = v;
            v.sort_by(f64::total_cmp);
            // The median: a style whose clip the unstyled walk already matches makes the ratio explode.
            (name.to_string(), v.get(v.len() / 2).copied().unwrap_or(f64::NAN))
        })
        .collect();
    let mut fit_ms: Vec<f64> = rows.iter().map(|r| r.fit_ms).collect();
    fit_ms.sort_by(f64::total_cmp);
    let n = rows.len();
    Ok(StyleBenchReport {
        warning: labels.warning,
        model: labels.model,
        commit: labels.commit,
        machine: Machine::this(),
        fit_method: settings.fit.method.name().to_string(),
        relevance_factor: settings.fit.adapt.relevance_factor,
        style_alpha: settings.style_feedback.style_alpha,
        style_held_near_goals: settings.style_feedback.hold_near_goals,
        style_offsets: settings.restyle,
        style_cadence: settings.cadence,
        style_walk_legs: settings.walk_legs,
        finishing: settings.finishing.is_some(),
        walk_secs: settings.walk_secs,
        seeds: settings.seeds,
        pairs: n * n.saturating_sub(1),
        styled: pair_share(&styled_values, &clip_values, &scale),
        unstyled: pair_share(&unstyled_values, &clip_values, &scale),
        gap_closed,
        unstyled_features: unstyled,
        fit_ms_median: fit_ms.get(n / 2).copied().unwrap_or(f64::NAN),
        fit_ms_max: fit_ms.last().copied().unwrap_or(f64::NAN),
        styles: rows,
        wall_secs: started.elapsed().as_secs_f64(),
    })
}

/// The report as Markdown: the pair shares, the gap closed, and per style the features of clip and output.
pub fn markdown(r: &StyleBenchReport) -> String {
    let mut s = String::new();
    if let Some(w) = &r.warning {
        s.push_str(&format!("**{w}**\n\n"));
    }
    s.push_str(&format!(
        "Style benchmark: {} styles, {} ordered pairs; fit `{}` (r = {}), α = {}, style held near goals: {}, \
         style offsets on the shown pose: {}, the clip's cadence: {}, the walk's pull on the legs: {}, finishing: {}; \
         {} seeded walks of {} s per style.\n\n",
        r.styles.len(),
        r.pairs,
        r.fit_method,
        r.relevance_factor,
        r.style_alpha,
        r.style_held_near_goals,
        r.style_offsets,
        r.style_cadence,
        r.style_walk_legs,
        r.finishing,
        r.seeds,
        r.walk_secs
    ));
    s.push_str("| share of ordered pairs (A, B) with output A closer to clip A than to clip B | styled | unstyled walk | gap closed |\n|---|---|---|---|\n");
    s.push_str(&format!(
        "| **all features** (each scaled by its spread over the clips) | **{}** | {} | |\n",
        cell(r.styled.overall * 100.0, 1),
        cell(r.unstyled.overall * 100.0, 1)
    ));
    for (i, (name, share)) in r.styled.per_feature.iter().enumerate() {
        s.push_str(&format!(
            "| {name} | {} | {} | {} |\n",
            cell(share * 100.0, 1),
            cell(r.unstyled.per_feature[i].1 * 100.0, 1),
            cell(r.gap_closed[i].1 * 100.0, 0)
        ));
    }
    s.push_str(&format!(
        "\nShares in %. Gap closed: median over styles of 1 − |styled − clip| / |unstyled − clip|, %. Fit time \
         (native, this machine): median {} ms, max {} ms.\n\n",
        cell(r.fit_ms_median, 1),
        cell(r.fit_ms_max, 1)
    ));
    s.push_str("| style | frames | K kept | effective K | fit ms |");
    for name in FEATURE_NAMES {
        s.push_str(&format!(" {name}: clip / styled |"));
    }
    s.push_str("\n|---|---|---|---|---|");
    for _ in FEATURE_NAMES {
        s.push_str("---|");
    }
    s.push('\n');
    s.push_str("| *unstyled walk* | | | | |");
    for v in r.unstyled_features.values {
        s.push_str(&format!(" {} |", cell(v, 2)));
    }
    s.push('\n');
    for row in &r.styles {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} |",
            row.name,
            row.frames,
            row.fit.components_kept,
            cell(row.fit.effective_components, 1),
            cell(row.fit_ms, 1)
        ));
        for i in 0..FEATURES {
            s.push_str(&format!(" {} / {} |", cell(row.clip.values[i], 2), cell(row.styled.values[i], 2)));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stick walker: pelvis moving at `speed` along +X, legs scissoring at `cadence` steps/s, arms swinging.
    fn walker(frames: usize, speed: f32, steps_per_s: f32, lean_deg: f32) -> Vec<[Vec3; JOINT_COUNT]> {
        let fps = 30.0;
        (0..frames)
            .map(|t| {
                let time = t as f32 / fps;
                let phase = (time * steps_per_s * std::f32::consts::PI).sin();
                let mut f = [Vec3::ZERO; JOINT_COUNT];
                let p = Vec3::new(speed * time, 0.0, 1.0);
                f[J::Pelvis.index()] = p;
                f[J::LeftHip.index()] = p + Vec3::new(0.0, 0.1, 0.0);
                f[J::RightHip.index()] = p + Vec3::new(0.0, -0.1, 0.0);
                for (hip, knee, ankle, sign) in
                    [(J::LeftHip, J::LeftKnee, J::LeftAnkle, 1.0), (J::RightHip, J::RightKnee, J::RightAnkle, -1.0)]
                {
                    let h = f[hip.index()];
                    f[knee.index()] = h + Vec3::new(0.15 * sign * phase, 0.0, -0.45);
                    f[ankle.index()] = h + Vec3::new(0.3 * sign * phase, 0.0, -0.9);
                }
                let lean = lean_deg.to_radians();
                let neck = p + Vec3::new(0.5 * lean.sin(), 0.0, 0.5 * lean.cos());
                f[J::Neck.index()] = neck;
                f[J::Head.index()] = neck + Vec3::new(0.0, 0.0, 0.2);
                for (s, e, w, y, sign) in [
                    (J::LeftShoulder, J::LeftElbow, J::LeftWrist, 0.2, -1.0),
                    (J::RightShoulder, J::RightElbow, J::RightWrist, -0.2, 1.0),
                ] {
                    let shoulder = neck + Vec3::new(0.0, y, -0.05);
                    f[s.index()] = shoulder;
                    f[e.index()] = shoulder + Vec3::new(0.1 * sign * phase, 0.0, -0.3);
                    f[w.index()] = shoulder + Vec3::new(0.25 * sign * phase, 0.0, -0.55);
                }
                f
            })
            .collect()
    }

    #[test]
    fn features_read_lean_and_step_rate_off_a_stick_walker() {
        let f = pose_features(&walker(300, 1.2, 2.0, 10.0), 30.0);
        assert!((f.values[0] - 10.0).abs() < 0.5, "trunk lean {}", f.values[0]);
        assert!((f.values[7] - 2.0).abs() < 0.25, "step rate {}", f.values[7]);
        assert!(f.values[5] > 0.1, "swing {}", f.values[5]);
        // 1.2 m/s at 2 steps/s is 0.6 m a step over a 0.9-m leg.
        assert!((f.values[6] - 0.6 / 0.9).abs() < 0.1, "stride {}", f.values[6]);
        let standing = pose_features(&walker(100, 0.0, 2.0, 10.0), 30.0);
        assert_eq!(standing.moving_frames, 0);
        assert!(standing.values.iter().all(|v| v.is_nan()));
    }

    #[test]
    fn pair_share_counts_outputs_closer_to_their_own_clip() {
        let clips = [[0.0; FEATURES], [1.0; FEATURES], [2.0; FEATURES]];
        let scale = [1.0; FEATURES];
        assert_eq!(pair_share(&clips, &clips, &scale).overall, 1.0);
        // Every output at clip 1: only output 1 is closer to its own clip, in both its pairs.
        let all_one = [[1.0; FEATURES]; 3];
        let share = pair_share(&all_one, &clips, &scale);
        assert!((share.overall - 2.0 / 6.0).abs() < 1e-12, "{}", share.overall);
    }
}
