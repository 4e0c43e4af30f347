//! "Nothing allocates per frame", enforced: a counting global allocator around `Engine::step` with
//! Reference-Guided Feedback on (a style mixture), intention guidance on and goals set, on the seeded untrained
//! model and, where the repository's model folder is present, on the exported model and its walk mixture;
//! toward a goal set, along a goal sequence and while in-betweening, with a style's offsets on the shown pose.
//! After a warm-up, every step must make zero allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

use comet::engine::{Engine, EngineConfig};
use comet::features::{PoseState, RGF_DIM};
use comet::feedback::{FeedbackConfig, Reference};
use comet::finishing::{Finisher, FinishingConfig};
use comet::gmm::{Gmm, GmmParams};
use comet::intention::{Goal, GoalSequence, GoalSet, InbetweenTarget, Waypoint};
use comet::model::Model;
use comet::restyle::Restyle;
use comet::skeleton::{CanonicalJoint, JOINT_COUNT};
use glam::{Quat, Vec3};

/// Counts the allocations (fresh, zeroed and regrown blocks) of the threads that ask for it, so tests running
/// beside each other in this binary do not count each other's.
struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note_allocation() {
    // `try_with`: the allocator also runs while a thread's locals are being torn down.
    let counting = COUNTING.try_with(Cell::get).unwrap_or(false);
    if counting {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: every call forwards to `System` unchanged; the bookkeeping touches only const-initialised
// thread-locals, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations_in(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

const WARM_UP_STEPS: usize = 60;
const COUNTED_STEPS: usize = 300;

fn standing() -> PoseState {
    PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::new(0.0, 0.0, 0.93), None, 30.0)
}

/// A style mixture over the RGF features: components spread around the standing pose's features, so the
/// nearest-component search has real choices to make every frame.
fn mixture_around(state: &PoseState, components: usize) -> Gmm {
    let d = RGF_DIM;
    let mut rng = comet::rng::Rng::new(5);
    let mut noise = vec![0.0f32; d];
    let mut means = Vec::with_capacity(components * d);
    for _ in 0..components {
        rng.fill_normal(&mut noise);
        means.extend(state.pose[..d].iter().zip(&noise).map(|(&f, &n)| f64::from(f + 0.05 * n)));
    }
    let mut covariances = vec![0.0f64; components * d * d];
    for c in 0..components {
        for i in 0..d {
            covariances[c * d * d + i * d + i] = 0.01 * (1.0 + (c + i) as f64 % 3.0);
        }
    }
    let params = GmmParams { dim: d, weights: vec![1.0; components], means, covariances };
    Gmm::from_params(&params).expect("a valid mixture")
}

fn goals() -> GoalSet {
    let far = Goal { position_in_world: Vec3::new(50.0, 10.0, 0.9), deadline_frame: None };
    let wrist = Goal { position_in_world: Vec3::new(0.4, 0.5, 1.3), deadline_frame: None };
    GoalSet::default().with_goal(CanonicalJoint::Pelvis, far).with_goal(CanonicalJoint::RightWrist, wrist)
}

/// Steps an engine with feedback, guidance and onset guidance on, first toward a goal set, then along a goal
/// sequence, and asserts that no counted step allocated.
fn assert_steps_allocate_nothing(what: &str, model: Model, initial: PoseState, reference: Gmm) {
    let config = EngineConfig {
        seed: 9,
        feedback: FeedbackConfig { enabled: true, ..FeedbackConfig::default() },
        latent_scale: 1.0,
        // Guided, so that the guided step's second pass is counted too, whatever the engine's default.
        guidance: comet::model::Guidance { trajectory: 7.0, pose: 0.5 },
        onset: comet::onset::OnsetConfig {
            guidance: comet::model::Guidance { trajectory: 3.0, pose: 0.5 },
            ..comet::onset::OnsetConfig::OFF
        },
        intention_gain: 3.0,
    };
    // A style as the page installs it: its pull beside a second mixture standing in for the walk one (which
    // pulls the legs), its offsets against that mixture, and a cadence.
    let walk = mixture_around(&initial, 7);
    let restyle = Restyle::new(&reference, &walk).expect("restyle");
    let style = Reference::Style { style: reference, walk: Some(walk) };
    let mut engine = Engine::new(model, initial, config, Some(style)).expect("engine");
    engine.set_restyle(Some(restyle));
    engine.set_cadence(comet::cadence::Cadence::new(1.3));
    assert!(!engine.config().guidance.is_off());
    engine.set_goals(goals());
    // The finishing pass runs after every step, as on the page.
    let mut finisher = Finisher::new(FinishingConfig::default(), engine.pose());
    let (goal_set, dt_secs) = (goals(), 1.0 / 30.0);
    for _ in 0..WARM_UP_STEPS {
        finisher.finish(engine.step(), &goal_set, dt_secs);
    }
    let mut active_frames = 0;
    let counted = allocations_in(|| {
        for _ in 0..COUNTED_STEPS {
            finisher.finish(engine.step(), &goal_set, dt_secs);
            active_frames += usize::from(engine.diagnostics().feedback.active);
        }
    });
    assert_eq!(counted, 0, "{what}: {counted} allocations in {COUNTED_STEPS} steps (and finishing) toward a goal set");
    assert!(active_frames > 0, "{what}: the feedback never ran");

    let far = |x: f32| Goal { position_in_world: Vec3::new(x, 0.0, 0.9), deadline_frame: None };
    let waypoints = [40.0, 80.0]
        .map(|x| Waypoint { goals: GoalSet::default().with_goal(CanonicalJoint::Pelvis, far(x)), radius_m: 0.5 });
    engine.set_sequence(GoalSequence::new(waypoints.to_vec()));
    for _ in 0..WARM_UP_STEPS {
        engine.step();
    }
    let counted = allocations_in(|| {
        for _ in 0..COUNTED_STEPS {
            engine.step();
        }
    });
    assert_eq!(counted, 0, "{what}: {counted} allocations in {COUNTED_STEPS} steps along a goal sequence");

    // In-betweening swaps in a keyframe reference (once, outside the counted steps).
    engine.set_inbetween(InbetweenTarget { pose: standing(), frame: engine.frame() + 2 * COUNTED_STEPS as u64 });
    for _ in 0..WARM_UP_STEPS {
        engine.step();
    }
    let counted = allocations_in(|| {
        for _ in 0..COUNTED_STEPS {
            engine.step();
        }
    });
    assert_eq!(counted, 0, "{what}: {counted} allocations in {COUNTED_STEPS} steps of in-betweening");
    assert_eq!(engine.recovered_steps, 0, "{what}: non-finite steps");
}

#[test]
fn the_counting_allocator_sees_allocations() {
    let counted = allocations_in(|| {
        std::hint::black_box(vec![0u8; 64]);
    });
    assert_eq!(counted, 1);
}

#[test]
fn a_step_of_the_untrained_model_allocates_nothing() {
    let initial = standing();
    let reference = mixture_around(&initial, 12);
    assert_steps_allocate_nothing("untrained model", Model::untrained(7), initial, reference);
}

#[test]
fn a_step_of_the_exported_model_allocates_nothing() {
    let dir = std::env::var_os("COMET_MODEL_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"));
    let (Ok(onnx), Ok(meta), Ok(gmm)) = (
        std::fs::read(dir.join("comet.onnx")),
        std::fs::read_to_string(dir.join("comet.json")),
        std::fs::read_to_string(dir.join("rgf-walk-gmm.json")),
    ) else {
        eprintln!("skipping: no exported model with a walk mixture in {}", dir.display());
        return;
    };
    let model = Model::load(&onnx, &meta).expect("the exported model loads");
    let reference = Gmm::from_json(&gmm).expect("the walk mixture loads");
    assert_steps_allocate_nothing("exported model", model, standing(), reference);
}
