//! Hostile and extreme input (issue "hardening the core"): each case is built here, and each must end in a typed
//! error that says what is wrong, or in a stated, sane result; never a panic, a hang or an unbounded allocation.
//! Every input is small, so each case's work is bounded by the input budget (`comet::limits`), not by the file.

use comet::asf::{self, AsfError};
use comet::bvh::{self, BvhError, Confidence, ImportOptions, Units, UpAxis};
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
        s += &format!(
            "OFFSET {}\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n",
            v(0.0, 0.0, 0.0)
        );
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
        let still: String = frames
            .lines()
            .enumerate()
            .map(|(f, _)| {
                let dip = format!(" {} ", 93.0 - 2.0 * (f as f32 * 0.3).sin());
                format!("{}\n", first.replacen(" 93 ", &dip, 1))
            })
            .collect();
        format!("{head}Frame Time: 0.0333333\n{still}")
    };
    cases.push(standing(&zero_shin));
    cases.push(standing(&Humanoid { offset: Some("9e8 9e8 9e8"), ..Default::default() }.text()));
    cases.push(humanoid.replace("OFFSET 0 -40 0", "OFFSET 0 0 0").replace("OFFSET 0 -42 0", "OFFSET 0 0 0"));
    for (i, text) in cases.iter().enumerate() {
        let offset = format!("case {i}");
        match to_canonical_30fps(text) {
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

/// A small Acclaim skeleton: a root with translation and rotation dofs and a three-bone leg.
fn asf_text(bones: usize, dofs_per_bone: &str) -> String {
    let mut s = String::from(":units\n  length 0.45\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n");
    s += "  position 0 0 0\n  orientation 0 0 0\n:bonedata\n";
    for b in 0..bones {
        s += &format!(
            "  begin\n    id {b}\n    name bone{b}\n    direction 0 -1 0\n    length 5\n    axis 0 0 0 XYZ\n    dof {dofs_per_bone}\n  end\n"
        );
    }
    s += ":hierarchy\n  begin\n    root bone0\n";
    for b in 1..bones {
        s += &format!("    bone{} bone{b}\n", b - 1);
    }
    s += "  end\n";
    s
}

fn amc_frame(frame: usize, bones: usize, root: &str) -> String {
    let mut s = format!("{frame}\nroot {root}\n");
    for b in 0..bones {
        s += &format!("bone{b} 10 0 0\n");
    }
    s
}

/// Case 4: ASF/AMC amplification, truncated frames and huge values.
#[test]
fn asf_and_amc_amplification_is_refused() {
    let skeleton = asf::parse_asf(&asf_text(3, "rx ry rz")).unwrap();
    let good: String = (1..=4).map(|f| amc_frame(f, 3, "0 20 0 0 0 0")).collect();
    assert_eq!(asf::parse_amc(&skeleton, &good, 120.0).unwrap().frame_count, 4);

    // A million dofs on one bone, and a thousand bones: refused while the ASF is read.
    let many_dofs = asf_text(1, &vec!["rx"; 1_000_000].join(" "));
    assert!(
        matches!(asf::parse_asf(&many_dofs), Err(AsfError::Asf { line: 16, .. })),
        "{:?}",
        asf::parse_asf(&many_dofs)
    );
    let repeated = asf_text(1, "rx rx");
    assert!(asf::parse_asf(&repeated).unwrap_err().to_string().contains("listed twice"));
    match asf::parse_asf(&asf_text(1000, "rx")) {
        Err(AsfError::OverBudget { source: BudgetError::Joints, .. }) => {}
        other => panic!("expected a joint budget error, got {other:?}"),
    }

    // Bare frame numbers: a frame without its bones is truncated, not a frame of zeros.
    let bare: String = (1..=2_000_000).map(|f| format!("{f}\n")).collect();
    let message = asf::parse_amc(&skeleton, &bare, 120.0).unwrap_err().to_string();
    assert_eq!(message, "AMC line 1: frame lacks the root's values (truncated?)");
    let truncated =
        good.replace("4\nroot 0 20 0 0 0 0\nbone0 10 0 0\nbone1 10 0 0\n", "4\nroot 0 20 0 0 0 0\nbone0 10 0 0\n");
    let message = asf::parse_amc(&skeleton, &truncated, 120.0).unwrap_err().to_string();
    assert!(message.contains("frame lacks bone \"bone1\""), "{message}");
    let message =
        asf::parse_amc(&skeleton, &good.replace("bone2 10 0 0\n2\n", "bone2 10 0 0\nbone2 1 0 0\n2\n"), 120.0)
            .unwrap_err()
            .to_string();
    assert!(message.contains("given twice"), "{message}");
    // Frames past the budget are refused as they are counted, before their rows are stored.
    let long: String = (1..=limits::MAX_FRAMES + 1).map(|f| amc_frame(f, 3, "0 20 0 0 0 0")).collect();
    match asf::parse_amc(&skeleton, &long, 120.0) {
        Err(AsfError::OverBudget { source: BudgetError::Frames, .. }) => {}
        other => panic!("expected a frame budget error, got {:?}", other.map(|m| m.frame_count)),
    }

    // Root translation 3e38 collapsed the body to zeros; magnitudes are bounded like BVH values.
    let huge = good.replacen("root 0 20 0", "root 3e38 20 0", 1);
    let message = asf::parse_amc(&skeleton, &huge, 120.0).unwrap_err().to_string();
    assert!(message.starts_with("AMC line 2: expected a number of magnitude at most"), "{message}");
    assert!(asf::parse_asf(&asf_text(3, "rx").replace("length 5", "length 1e30")).is_err());
    assert!(asf::parse_asf(&asf_text(3, "rx").replace("length 0.45", "length 1e-30")).is_err());
}

/// Case 5: the connectivity check was quadratic (10.7 s on 200k bones) and blamed "line 0".
#[test]
fn a_detached_bone_is_named_with_its_line() {
    let mut text = asf_text(400, "rx");
    // Detach the last bone: its parent line goes.
    text = text.replace("    bone398 bone399\n", "");
    let message = asf::parse_asf(&text).unwrap_err().to_string();
    // The bone's `begin` line, 1-based: two lines above its name (`begin`, `id`, `name`).
    let begin_line = text.lines().position(|l| l.contains("name bone399")).unwrap() - 1;
    assert_eq!(message, format!("ASF line {begin_line}: bone \"bone399\" is not connected to the root"));
    // 200 000 bones are refused by the budget at the 512th bone, long before any check over all of them.
    let many = asf_text(200_000, "rx");
    assert!(matches!(asf::parse_asf(&many), Err(AsfError::OverBudget { .. })));
}

/// Runs the `comet` command line; returns its exit success and stderr.
fn comet(args: &[&str]) -> (bool, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_comet")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).to_string())
}

/// Cases 3 and 8: `generate` checks its numbers before loading anything; each message names the flag.
#[test]
fn generate_refuses_extreme_and_non_finite_flags() {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models");
    for (flag, value) in [
        ("--duration", "1e9"),
        ("--duration", "inf"),
        ("--duration", "NaN"),
        ("--duration", "-1"),
        ("--alpha", "NaN"),
        ("--alpha", "2"),
        ("--d-goal", "inf"),
        ("--guidance", "NaN"),
        ("--pose-guidance", "-inf"),
        ("--random-goals-every", "0"),
    ] {
        let (ok, stderr) = comet(&["generate", "--model", model, &format!("{flag}={value}")]);
        assert!(!ok, "{flag} {value}: succeeded");
        assert!(stderr.starts_with(&format!("error: {flag}:")), "{flag} {value}: {stderr}");
    }
    let (ok, stderr) = comet(&["generate", "--model", model, "--goal", "pelvis=1e30,0,0.9"]);
    assert!(!ok && stderr.contains("magnitude at most"), "{stderr}");
    let (ok, stderr) = comet(&["generate", "--model", model, "--goal", "pelvis=1,0,0.9@NaN"]);
    assert!(!ok && stderr.contains("deadline"), "{stderr}");
}

/// `eval`'s finishing flags are checked before the model or the data load; each message names the flag.
#[test]
fn eval_refuses_out_of_range_finishing_flags() {
    for (flag, value) in [
        ("--unlock-radius", "NaN"),
        ("--unlock-radius", "0"),
        ("--unlock-radius", "-1"),
        ("--blend-frames", "inf"),
        ("--blend-frames", "0.5"),
    ] {
        let (ok, stderr) =
            comet(&["eval", "--protocol", "naturalness", "--data", "/nonexistent", &format!("{flag}={value}")]);
        assert!(!ok, "{flag} {value}: succeeded");
        assert!(stderr.starts_with(&format!("error: {flag}:")), "{flag} {value}: {stderr}");
    }
}

/// Case 7: the up axis and the units come from the body (hips, spine, legs), not from End Sites, and
/// `bvh-info` says how sure it is.
#[test]
fn props_on_end_sites_do_not_flip_the_axis_or_the_units() {
    let info = |text: &str| read(text).unwrap().bvh_info.unwrap();
    // A 3.5 m End Site straight up the file's Z (a pole held in the hand) made the body Z-up.
    let pole = Humanoid { head_end_site: Some("0 0 350"), ..Default::default() }.text();
    let i = info(&pole);
    assert_eq!((i.up, i.units, i.up_confidence), (UpAxis::Y, Units::Centimetres, Confidence::High));
    // The body still stands on the floor and walks along the floor, not up a wall.
    let motion = to_canonical_30fps(&pole).unwrap();
    let positions = motion.world_positions();
    let last = &positions[(motion.frame_count - 1) * 22..];
    assert!(last[0].z > 0.7 && last[0].z < 1.2, "pelvis at {}", last[0]);
    // One 10 m End Site made a centimetre file read as millimetres.
    let i = info(&Humanoid { head_end_site: Some("0 1000 0"), ..Default::default() }.text());
    assert_eq!((i.units, i.units_confidence), (Units::Centimetres, Confidence::High));
    assert!((i.body_height_m - 1.5).abs() < 0.1, "{}", i.body_height_m);
    // A 0.8 m character in centimetres was read as a 2 m one in inches: now centimetres, flagged as unsure.
    let small = info(&Humanoid { height_scale: 0.8 / 1.7, ..Default::default() }.text());
    assert_eq!((small.units, small.units_confidence), (Units::Centimetres, Confidence::Low));
    assert!(small.body_height_m < 0.8, "{}", small.body_height_m);
    // A prop joint beside the body (not a body part by name) does not count either.
    let prop =
        "JOINT Sword\n{\nOFFSET 0 400 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 100 0\n}\n}\n";
    let i = info(&Humanoid { extra: prop, ..Default::default() }.text());
    assert_eq!((i.up, i.units), (UpAxis::Y, Units::Centimetres));
    // `bvh-info` prints the confidences.
    let dir = std::env::temp_dir().join(format!("comet-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("small.bvh");
    std::fs::write(&path, Humanoid { height_scale: 0.8 / 1.7, ..Default::default() }.text()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_comet")).arg("bvh-info").arg(&path).output().unwrap();
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["units_confidence"], "low");
    assert_eq!(report["up_confidence"], "high");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Case 9: control bytes and ANSI escapes from a file are escaped in messages.
#[test]
fn control_bytes_from_files_are_escaped_in_messages() {
    let text = Humanoid::default().text().replacen("OFFSET 0 0 0", "OFFSET 0 \u{1b}[2J\u{1b}[31m 0", 1);
    let message = read(&text).unwrap_err().to_string();
    assert!(!message.chars().any(|c| c.is_control()), "{message:?}");
    assert!(message.contains("\\u{1b}[2J"), "{message}");
    let text =
        Humanoid::default().text().replacen("JOINT Spine\n", "JOINT Sp\u{7}ine\u{1b}]0;owned\u{7}\nJOINT x\n", 1);
    let message = read(&text).unwrap_err().to_string();
    assert!(!message.chars().any(|c| c.is_control()), "{message:?}");
    let skeleton = asf::parse_asf(&asf_text(1, "rx")).unwrap();
    let message = asf::parse_amc(&skeleton, "1\nroot 0 0 0 0 0 0\nbo\u{1b}[0mne0 1\n", 120.0).unwrap_err().to_string();
    assert!(!message.chars().any(|c| c.is_control()), "{message:?}");
}

/// Writes the reduced crash corpus (`tests/corpus/`) from the generators above when `COMET_WRITE_CORPUS` names a
/// folder; `mutate_real` runs it on every `cargo test`.
#[test]
fn write_corpus_when_asked() {
    let Some(dir) = std::env::var_os("COMET_WRITE_CORPUS").map(std::path::PathBuf::from) else { return };
    std::fs::create_dir_all(&dir).unwrap();
    let humanoid = Humanoid { frames: 8, ..Default::default() };
    let files = [
        ("offsets-9e8.bvh", Humanoid { offset: Some("9e8 9e8 9e8"), frames: 8, ..Default::default() }.text()),
        ("zero-shin.bvh", humanoid.text().replacen("OFFSET 0 -40 0", "OFFSET 0 0 0", 1)),
        ("frame-time-1e5.bvh", Humanoid { frame_time: "1e5", frames: 3, ..Default::default() }.text()),
        ("frame-time-1e-30.bvh", Humanoid { frame_time: "1e-30", frames: 8, ..Default::default() }.text()),
        ("pole-end-site.bvh", Humanoid { head_end_site: Some("0 0 350"), frames: 8, ..Default::default() }.text()),
        ("ansi-escape.bvh", humanoid.text().replacen("OFFSET 0 0 0", "OFFSET 0 \u{1b}[2J 0", 1)),
        ("frames-claimed-4e6.bvh", humanoid.text().replace("Frames: 8", "Frames: 4000000")),
    ];
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let skeleton = asf_text(3, "rx ry rz");
    let good: String = (1..=4).map(|f| amc_frame(f, 3, "0 20 0 0 0 0")).collect();
    let amcs = [
        ("bare-frames", (1..=2000).map(|f| format!("{f}\n")).collect::<String>()),
        (
            "truncated-frame",
            good.replace("4\nroot 0 20 0 0 0 0\nbone0 10 0 0\nbone1 10 0 0\n", "4\nroot 0 20 0 0 0 0\n"),
        ),
        ("root-3e38", good.replacen("root 0 20 0", "root 3e38 20 0", 1)),
    ];
    for (name, amc) in amcs {
        std::fs::write(dir.join(format!("{name}.asf")), &skeleton).unwrap();
        std::fs::write(dir.join(format!("{name}.amc")), amc).unwrap();
    }
}
