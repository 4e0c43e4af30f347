//! Hostile and extreme input (issue "hardening the core"): each case is built here, and each must end in a typed
//! error that says what is wrong, or in a stated, sane result; never a panic, a hang or an unbounded allocation.
//! Every input is small, so each case's work is bounded by the input budget (`comet::limits`), not by the file.

use comet::asf::{self, AsfError};
use comet::bvh::{self, BvhError, Confidence, ImportOptions, UpAxis, Units};
use comet::import;
use comet::limits::{self, BudgetError};

/// A Mixamo-named humanoid (hips 0.93 m high, 1.7 m tall) in `cm_per_m` file units per metre, Y-up, walking
/// along +Z over `frames` frames at `frame_time` seconds; `offset` may rewrite every joint OFFSET, `extra` is
/// inserted as a last child of the hips (props), `end_site` overrides the head's End Site.
struct Humanoid<'a> {
    units_per_m: f32,
    frames: usize,
    frame_time: &'a str,
    offset: Option<&'a str>,
    extra: &'a str,
    head_end_site: Option<&'a str>,
    height_scale: f32,
}

impl Default for Humanoid<'_> {
    fn default() -> Self {
        Humanoid {
            units_per_m: 100.0,
            frames: 40,
            frame_time: "0.0333333",
            offset: None,
            extra: "",
            head_end_site: None,
            height_scale: 1.0,
        }
    }
}

impl Humanoid<'_> {
    fn text(&self) -> String {
        let k = self.units_per_m * self.height_scale;
        let v = |x: f32, y: f32, z: f32| match self.offset {
            Some(o) => o.to_string(),
            None => format!("{} {} {}", x * k, y * k, z * k),
        };
        let rot = "CHANNELS 3 Zrotation Xrotation Yrotation";
        let mut s = String::from("HIERARCHY\nROOT Hips\n{\n");
        s += &format!("OFFSET {}\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n", v(0.0, 0.0, 0.0));
        let mut joints = 1usize;
        for (side, x) in [("Left", 1.0f32), ("Right", -1.0)] {
            s += &format!("JOINT {side}UpLeg\n{{\nOFFSET {}\n{rot}\n", v(0.09 * x, -0.05, 0.0));
            s += &format!("JOINT {side}Leg\n{{\nOFFSET {}\n{rot}\n", v(0.0, -0.42, 0.0));
            s += &format!("JOINT {side}Foot\n{{\nOFFSET {}\n{rot}\n", v(0.0, -0.40, 0.0));
            s += &format!("JOINT {side}ToeBase\n{{\nOFFSET {}\n{rot}\n", v(0.0, -0.05, 0.12));
            s += &format!("End Site\n{{\nOFFSET {}\n}}\n}}\n}}\n}}\n}}\n", v(0.0, 0.0, 0.05));
            joints += 4;
        }
        s += &format!("JOINT Spine\n{{\nOFFSET {}\n{rot}\n", v(0.0, 0.12, 0.0));
        s += &format!("JOINT Spine1\n{{\nOFFSET {}\n{rot}\n", v(0.0, 0.15, 0.0));
        s += &format!("JOINT Spine2\n{{\nOFFSET {}\n{rot}\n", v(0.0, 0.15, 0.0));
        s += &format!("JOINT Neck\n{{\nOFFSET {}\n{rot}\n", v(0.0, 0.12, 0.0));
        s += &format!("JOINT Head\n{{\nOFFSET {}\n{rot}\n", v(0.0, 0.1, 0.0));
        let head_end = match self.head_end_site {
            Some(o) => o.to_string(),
            None => v(0.0, 0.2, 0.0),
        };
        s += &format!("End Site\n{{\nOFFSET {head_end}\n}}\n}}\n}}\n");
        joints += 5;
        for (side, x) in [("Left", 1.0f32), ("Right", -1.0)] {
            s += &format!("JOINT {side}Shoulder\n{{\nOFFSET {}\n{rot}\n", v(0.05 * x, 0.1, 0.0));
            s += &format!("JOINT {side}Arm\n{{\nOFFSET {}\n{rot}\n", v(0.12 * x, 0.0, 0.0));
            s += &format!("JOINT {side}ForeArm\n{{\nOFFSET {}\n{rot}\n", v(0.0, -0.28, 0.0));
            s += &format!("JOINT {side}Hand\n{{\nOFFSET {}\n{rot}\n", v(0.0, -0.26, 0.0));
            s += &format!("End Site\n{{\nOFFSET {}\n}}\n}}\n}}\n}}\n}}\n", v(0.0, -0.08, 0.0));
            joints += 4;
        }
        s += "}\n}\n}\n";
        s += self.extra;
        s += "}\n";
        let extra_channels = self.extra.matches("CHANNELS 3").count();
        s += &format!("MOTION\nFrames: {}\nFrame Time: {}\n", self.frames, self.frame_time);
        for f in 0..self.frames {
            let root = format!("0 {} {}", 0.93 * k, 0.04 * k * f as f32);
            let swing = 20.0 * (f as f32 * 0.4).sin();
            let mut line = format!("{root} 0 0 0");
            for j in 1..joints + extra_channels {
                let a = if j <= 8 && j % 4 == 1 { swing * if j < 5 { 1.0 } else { -1.0 } } else { 0.0 };
                line += &format!(" 0 {a} 0");
            }
            s += &line;
            s += "\n";
        }
        s
    }
}

fn read(text: &str) -> Result<import::SourceMotion, import::ImportError> {
    import::read_bvh(text.as_bytes(), &ImportOptions::default())
}

/// The whole browser path: parse, retarget, resample to 30 fps.
fn to_canonical_30fps(text: &str) -> Result<comet::motion::Motion, String> {
    let source = read(text).map_err(|e| e.to_string())?;
    let canonical = import::to_canonical(source).map_err(|e| e.to_string())?;
    Ok(canonical.motion.resampled(limits::CANONICAL_FPS))
}

#[test]
fn the_generated_humanoid_imports_upright_in_centimetres() {
    let text = Humanoid::default().text();
    let source = read(&text).unwrap();
    let info = source.bvh_info.as_ref().unwrap();
    assert_eq!((info.units, info.up), (Units::Centimetres, UpAxis::Y));
    assert_eq!((info.units_confidence, info.up_confidence), (Confidence::High, Confidence::High));
    let motion = to_canonical_30fps(&text).unwrap();
    assert_eq!(motion.frame_count, 40);
}

/// Case 1: every OFFSET 9e8 used to panic in the leg solver's clamp (a WASM trap in the browser).
#[test]
fn huge_offsets_end_in_a_result_or_an_error_not_a_panic() {
    let humanoid = Humanoid::default().text();
    // A zero-length shin: the knee solve's reach range [|thigh − shin|, thigh + shin] was empty.
    let zero_shin = humanoid.replacen("OFFSET 0 -40 0", "OFFSET 0 0 0", 1);
    let mut cases: Vec<String> = ["9e8 9e8 9e8", "-9e8 9e8 -9e8", "0 0 0", "1e-30 0 0", "9e8 0 0", "1e-9 1e-9 1e-9"]
        .iter()
        .map(|offset| Humanoid { offset: Some(offset), ..Default::default() }.text())
        .collect();
    cases.push(zero_shin.clone());
    // Standing still, so the feet are planted and the knee solve runs on every contact.
    let standing = |text: &str| {
        let (head, frames) = text.split_once("Frame Time: 0.0333333\n").unwrap();
        let first = frames.lines().next().unwrap();
        let still: String = frames.lines().enumerate().map(|(f, _)| {
            let dip = format!(" {} ", 93.0 - 2.0 * (f as f32 * 0.3).sin());
            format!("{}\n", first.replacen(" 93 ", &dip, 1))
        }).collect();
        format!("{head}Frame Time: 0.0333333\n{still}")
    };
    cases.push(standing(&zero_shin));
    cases.push(standing(&Humanoid { offset: Some("9e8 9e8 9e8"), ..Default::default() }.text()));
    cases.push(humanoid.replace("OFFSET 0 -40 0", "OFFSET 0 0 0").replace("OFFSET 0 -42 0", "OFFSET 0 0 0"));
    for (i, text) in cases.iter().enumerate() {
        let offset = format!("case {i}");
        match to_canonical_30fps(&text) {
            Ok(motion) => {
                let positions = motion.world_positions();
                assert!(positions.iter().all(|p| p.is_finite()), "{offset}: non-finite output");
            }
            Err(message) => assert!(!message.is_empty()),
        }
    }
}


fn budget_error(text: &str) -> BudgetError {
    match bvh::parse(text.as_bytes(), &ImportOptions::default()) {
        Err(BvhError::OverBudget { source, .. }) => source,
        other => panic!("expected an input-budget error, got {:?}", other.map(|i| i.info.frame_count)),
    }
}

/// Case 2: Frame Time extremes used to resample into billions of frames (or collapse 273 frames into one).
#[test]
fn frame_time_extremes_are_refused_before_any_frame_is_stored() {
    for (frame_time, frames) in [("1e5", 3), ("1e9", 3), ("61", 3), ("1e-30", 273), ("0.00001", 273)] {
        let text = Humanoid { frame_time, frames, ..Default::default() }.text();
        let secs: f32 = frame_time.parse().unwrap();
        assert_eq!(budget_error(&text), BudgetError::FrameTime { secs }, "{frame_time}");
        let message = read(&text).unwrap_err().to_string();
        assert!(message.contains("frame time") && message.contains("input budget"), "{message}");
    }
    // In range, but 60 s apart: 3000 frames resample to more than the frame budget at 30 fps.
    let long = Humanoid { frame_time: "60", frames: 3000, ..Default::default() }.text();
    assert!(matches!(budget_error(&long), BudgetError::Duration { .. }));
    // A slow but sane clip resamples to exactly the frames its duration holds.
    let slow = Humanoid { frame_time: "1", frames: 3, ..Default::default() }.text();
    assert_eq!(to_canonical_30fps(&slow).unwrap().frame_count, 61);
    // A declared frame count past the budget is refused at the `Frames:` line, before the frames are read.
    let claimed = Humanoid::default().text().replace("Frames: 40", "Frames: 4000000");
    assert_eq!(budget_error(&claimed), BudgetError::Frames);
}

/// Case 3 (the library half; the CLI's flags are checked in `comet`): resampling itself never exceeds the
/// frame budget, whatever motion it is given.
#[test]
fn resampling_is_bounded_for_any_motion() {
    let mut motion = read(&Humanoid { frames: 3, ..Default::default() }.text()).unwrap().motion;
    motion.frame_time_secs = 1e9;
    assert_eq!(motion.resampled(30.0).frame_count, limits::MAX_FRAMES);
    for fps in [f32::NAN, f32::INFINITY, 0.0, -30.0] {
        assert_eq!(motion.resampled(fps).frame_count, 3, "{fps}");
    }
}
