//! Malformed BVH input: every case returns an error (never a panic, a hang or an unbounded allocation), and a
//! deterministic mutation run over a valid file never panics and only ever yields well-formed motions.

use comet::bvh::{self, BvhError, ImportOptions};

const VALID: &str = "HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 30 0
\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 60 0
\t\t\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 20 0
\t\t\t}
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 10 -5 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -85 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 90 0 0 0 0 1 2 3 0 60 0 4 5 6 7 8 9
1 91 2 1e1 -2.5E+00 0 1 2 3 0 60 0 4 5 6 7 8 9
2 92 4 20 -5 0 1 2 3 0 60 0 4 5 6 7 8 9
";

fn parse(text: &str) -> Result<bvh::BvhImport, BvhError> {
    bvh::parse(text.as_bytes(), &ImportOptions::default())
}

fn assert_error(text: &str, what: &str) {
    match parse(text) {
        Ok(_) => panic!("{what}: parsed, expected an error"),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

#[test]
fn the_valid_file_parses() {
    let import = parse(VALID).expect("valid");
    assert_eq!(import.motion.frame_count, 3);
    assert_eq!(import.motion.joint_count(), 4);
}

#[test]
fn every_truncation_at_a_line_boundary_is_an_error() {
    let lines: Vec<&str> = VALID.lines().collect();
    for keep in 0..lines.len() {
        let truncated = lines[..keep].join("\n");
        assert_error(&truncated, &format!("first {keep} lines"));
        // A cut in the middle of the next line is an error too, except where the cut still leaves a complete
        // frame line (e.g. "0 90 0 ... 8 9" cut to "0 90 0 ... 8"): those are caught by the value count.
        let next = lines[keep];
        for cut in 1..next.len() {
            let partial = format!("{truncated}\n{}", &next[..cut]);
            if keep + 1 < lines.len() || next[..cut].split_whitespace().count() != next.split_whitespace().count() {
                assert_error(&partial, &format!("line {} cut at {cut}", keep + 1));
            }
        }
    }
}

#[test]
fn malformed_headers_and_values_are_errors() {
    let cases: Vec<(String, &str)> = vec![
        (String::new(), "empty file"),
        ("  \n\t\r\n".into(), "whitespace only"),
        (VALID.replace("MOTION", ""), "missing MOTION"),
        (VALID.replace("HIERARCHY", "HEIRARCHY"), "misspelt HIERARCHY"),
        (VALID[..VALID.find("MOTION").unwrap_or(0)].to_string(), "hierarchy only"),
        (VALID.replace("CHANNELS 3 Yrotation", "CHANNELS 7 Yrotation"), "7 channels"),
        (VALID.replace("CHANNELS 3 Yrotation", "CHANNELS -1 Yrotation"), "negative channel count"),
        (VALID.replace("CHANNELS 3 Yrotation", "CHANNELS 99999999999999999999999 Yrotation"), "huge channel count"),
        (VALID.replace("CHANNELS 3 Yrotation Xrotation", "CHANNELS 2 Yrotation Xrotation"), "count below names"),
        (VALID.replace("CHANNELS 3 Yrotation Xrotation Zrotation", "CHANNELS 3 Yrotation Xrotation Yrotation"), "dup"),
        (VALID.replace("CHANNELS 3 Yrotation Xrotation Zrotation", "CHANNELS 3 Yrotation Wrotation Zrotation"), "bad"),
        (VALID.replace("OFFSET 0 30 0", "OFFSET 0 NaN 0"), "NaN offset"),
        (VALID.replace("OFFSET 0 30 0", "OFFSET 0 inf 0"), "inf offset"),
        (VALID.replace("OFFSET 0 30 0", "OFFSET 0 30"), "short offset"),
        (VALID.replace("0 90 0 0 0 0", "0 nan 0 0 0 0"), "NaN value"),
        (VALID.replace("0 90 0 0 0 0", "0 -infinity 0 0 0 0"), "-inf value"),
        (VALID.replace("0 90 0 0 0 0", "0 1e300 0 0 0 0"), "overflowing value"),
        (VALID.replace("0 90 0 0 0 0", "0 3e38 0 0 0 0"), "huge finite value"),
        (VALID.replace("0 90 0 0 0 0", "0 9O 0 0 0 0"), "not a number"),
        (VALID.replace("0 90 0 0 0 0", "0 90 0 0 0 0 0"), "one value too many"),
        (VALID.replace("0 90 0 0 0 0", "0 90 0 0 0"), "one value too few"),
        (VALID.replace("Frames: 3", "Frames: 1000000000"), "claimed 10^9 frames"),
        (VALID.replace("Frames: 3", "Frames: 18446744073709551615"), "claimed u64::MAX frames"),
        (VALID.replace("Frames: 3", "Frames: 99999999999999999999999999"), "frame count overflow"),
        (VALID.replace("Frames: 3", "Frames: -3"), "negative frame count"),
        (VALID.replace("Frames: 3", "Frames: 2"), "more frame lines than declared"),
        (VALID.replace("Frames: 3", "Frames: 4"), "fewer frame lines than declared"),
        (VALID.replace("Frames: 3", "Frames: 3.5"), "fractional frame count"),
        (VALID.replace("Frame Time: 0.0333333", "Frame Time: -0.0333333"), "negative frame time"),
        (VALID.replace("Frame Time: 0.0333333", "Frame Time: 0"), "zero frame time"),
        (VALID.replace("Frame Time: 0.0333333", "Frame Time: nan"), "NaN frame time"),
        (VALID.replace("Frame Time: 0.0333333", "Frame Time:"), "missing frame time"),
        (VALID.replace("\t\t\t\tOFFSET 0 20 0\n", ""), "End Site without OFFSET"),
        (
            VALID.replace("End Site\n\t\t\t{", "End Site\n\t\t\t{\n\t\t\t\tCHANNELS 3 Xrotation Yrotation Zrotation"),
            "End Site channels",
        ),
        (VALID.replace("JOINT Leg", "JOINT"), "joint without a name"),
        (VALID.replace("}\nMOTION", "MOTION"), "unclosed root"),
        (VALID.replace("}\nMOTION", "}\n}\nMOTION"), "extra brace"),
        (VALID.replace("\tJOINT Spine\n\t{\n\t\tOFFSET 0 30 0", "\tJOINT Spine\n\t{\n\t\tJOINT X"), "no OFFSET"),
        (
            VALID
                .replace("Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT", "\n\tJOINT")
                .replace("Xposition Yposition Zposition Zrotation Xrotation Yrotation", ""),
            "channel names stripped",
        ),
        ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1000000000\nFrame Time: 0.1\n".into(), "no channels"),
        ("MOTION\nFrames: 1\nFrame Time: 0.1\n0\n".into(), "no hierarchy"),
        ("\0\0\0\0HIERARCHY".into(), "NUL bytes"),
    ];
    for (text, what) in &cases {
        assert_error(text, what);
    }
}

#[test]
fn deep_nesting_is_refused_without_recursion() {
    let depth = 100_000;
    let mut text = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n");
    for i in 0..depth {
        text.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"));
    }
    text.push_str(&"}\n".repeat(depth + 1));
    text.push_str("MOTION\nFrames: 0\nFrame Time: 0.1\n");
    assert!(matches!(parse(&text), Err(BvhError::TooManyJoints { .. })));
    // Bare braces nested 10^5 deep.
    let braces = format!("HIERARCHY\nROOT r\n{}", "{\n".repeat(depth));
    assert_error(&braces, "nested braces");
}

/// A tiny deterministic generator, so failures reproduce.
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

#[test]
fn binary_garbage_and_invalid_utf8_are_errors() {
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    for len in [1usize, 2, 7, 64, 1000, 100_000] {
        let bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        assert!(bvh::parse(&bytes, &ImportOptions::default()).is_err(), "{len} random bytes");
    }
    let mut bad = VALID.as_bytes().to_vec();
    bad[200] = 0xff;
    let err = bvh::parse(&bad, &ImportOptions::default()).unwrap_err();
    let line = VALID[..200].matches('\n').count() + 1;
    assert_eq!(err, BvhError::NotText { line });
}

#[test]
fn mutated_inputs_never_panic() {
    const TOKENS: [&str; 16] = [
        "{",
        "}",
        "JOINT x",
        "End Site",
        "OFFSET",
        "CHANNELS 6",
        "MOTION",
        "Frames: 99999999",
        "Frame Time: 0.1",
        "1e308",
        "-0",
        "nan",
        "\n",
        "\r\n",
        "\t",
        "Zrotation",
    ];
    let mut rng = XorShift(0x2545_f491_4f6c_dd1d);
    let (mut ok, mut rejected) = (0, 0);
    for _ in 0..4000 {
        let mut bytes = VALID.as_bytes().to_vec();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(bytes.len() + 1);
            match rng.below(5) {
                0 => {
                    if let Some(b) = bytes.get_mut(at) {
                        *b = rng.next() as u8;
                    }
                }
                1 => {
                    let end = (at + rng.below(40)).min(bytes.len());
                    bytes.drain(at..end);
                }
                2 => {
                    let end = (at + rng.below(80)).min(bytes.len());
                    let copy = bytes[at..end].to_vec();
                    let to = rng.below(bytes.len() + 1);
                    bytes.splice(to..to, copy);
                }
                3 => {
                    let token = TOKENS[rng.below(TOKENS.len())];
                    bytes.splice(at..at, format!(" {token} ").into_bytes());
                }
                _ => {
                    if let Some(b) = bytes.get_mut(at) {
                        *b = b"0123456789.-+eE \n"[rng.below(17)];
                    }
                }
            }
        }
        match bvh::parse(&bytes, &ImportOptions::default()) {
            Ok(import) => {
                ok += 1;
                let m = &import.motion;
                assert_eq!(m.local_rotations.len(), m.frame_count * m.joint_count());
                assert_eq!(m.local_translations.len(), m.frame_count * m.joint_count());
                assert!(m.frame_time_secs.is_finite() && m.frame_time_secs > 0.0);
                assert!(m.local_rotations.iter().all(|q| q.is_finite() && (q.length() - 1.0).abs() < 1e-3));
                assert!(m.local_translations.iter().all(|t| t.is_finite()));
                assert!(m.world_positions().iter().all(|p| p.is_finite()));
                assert!(m.joints.iter().enumerate().all(|(j, joint)| joint.parent.is_none_or(|p| p < j)));
            }
            Err(e) => {
                rejected += 1;
                assert!(!e.to_string().is_empty());
            }
        }
    }
    eprintln!("mutations: {ok} parsed, {rejected} rejected");
    // Both outcomes occur, or the mutations are not exercising the parser.
    assert!(ok > 0 && rejected > 0, "{ok} parsed, {rejected} rejected");
}
