//! BVH: reading and writing Biovision Hierarchy motion files as [`Motion`]s.
//!
//! The reader accepts what real files contain: any rotation channel order, 0–6 channels on any joint (Bandai
//! puts 6 on every joint), End Sites, tabs / CRLF / scientific notation, dummy static roots, any frame rate.
//! Units (metres, centimetres, millimetres, inches, CMU units) and the up axis (Y or Z) are detected from the
//! body's extent over the frames unless the caller gives them, and everything is converted once, here, to the
//! crate's convention: right-handed, Z-up, metres, radians.
//!
//! Conventions of the format as read here:
//! - Rotation channels listed left to right are multiplied left to right (intrinsic):
//!   `parent_from_joint = R_first * R_second * R_third`, angles in degrees.
//! - Position channels replace the joint's OFFSET for that frame, axis by axis (missing axes keep the OFFSET).
//!   iClone / Character Creator exports instead write the root's position relative to its OFFSET; set
//!   [`ImportOptions::root_offset_added`] for those.
//!
//! The reader never panics and never allocates more than the input justifies: the input size, joint count,
//! channel count, frame count and frame time are checked against the input budget ([`crate::limits`]) before
//! anything is stored, and a claimed frame count is checked against the actual frame lines.
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use crate::limits::{self, BudgetError};
use crate::motion::{zup_from_yup, Joint, Motion};
use glam::{EulerRot, Quat, Vec3};
use serde::Serialize;
use std::fmt::Write as _;

/// Largest accepted input, in bytes (the input budget's).
pub const MAX_INPUT_BYTES: usize = limits::MAX_FILE_BYTES;
/// Largest accepted number of joints (End Sites not counted).
pub const MAX_JOINTS: usize = limits::MAX_JOINTS;
/// Most channels one joint may have (three positions and three rotations).
pub const MAX_CHANNELS_PER_JOINT: usize = 6;
/// Largest accepted magnitude of any number (see [`limits::MAX_ABS_VALUE`]).
pub const MAX_ABS_VALUE: f32 = limits::MAX_ABS_VALUE;
/// Frames sampled (evenly spaced) to detect units and the up axis.
const DETECTION_FRAMES: usize = 64;

/// Length unit of a BVH file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Units {
    Metres,
    Centimetres,
    Millimetres,
    Inches,
    /// The CMU ASF length unit: 1 unit = 0.05644 m (a person is about 30 units tall).
    CmuUnits,
}

impl Units {
    pub fn metres_per_unit(self) -> f32 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
            Units::CmuUnits => 0.05644,
        }
    }

    const ALL: [Units; 5] = [Units::Metres, Units::Centimetres, Units::Millimetres, Units::Inches, Units::CmuUnits];

    /// How rare the unit is in BVH files, as a penalty in log-height: a body that fits centimetres about as
    /// well as inches (a 0.7 m character in cm, a 1.8 m one in inches) is read as centimetres.
    fn rarity(self) -> f32 {
        match self {
            Units::Metres | Units::Centimetres => 0.0,
            Units::Millimetres => 0.1,
            Units::CmuUnits => 0.3,
            Units::Inches => 0.85,
        }
    }

    /// The unit under which a body `extent` file units tall (lowest to highest body joint, the tallest sampled
    /// frame; see [`body_extents`]) is closest, in log scale and after each unit's rarity, to a person's
    /// [`TYPICAL_BODY_EXTENT_M`], and how sure that is: the margin over the runner-up, and whether the
    /// height it implies is a plausible body at all.
    fn from_body_extent(extent: f32) -> Option<(Units, Confidence)> {
        if !(extent.is_finite() && extent > 0.0) {
            return None;
        }
        let score = |u: Units| (extent * u.metres_per_unit() / TYPICAL_BODY_EXTENT_M).ln().abs() + u.rarity();
        let mut ranked = Units::ALL;
        ranked.sort_by(|a, b| score(*a).total_cmp(&score(*b)));
        let (best, second) = (ranked[0], ranked[1]);
        let margin = score(second) - score(best);
        let implied_m = extent * best.metres_per_unit();
        let confidence = if !(0.5..=2.5).contains(&implied_m) || margin < 0.3 {
            Confidence::Low
        } else if margin < 0.7 {
            Confidence::Medium
        } else {
            Confidence::High
        };
        Some((best, confidence))
    }
}

/// A person's body extent as measured for unit detection (toe joints to the head joint, no End Sites), metres.
const TYPICAL_BODY_EXTENT_M: f32 = 1.55;

/// How sure a detection (units, up axis) is; `given` when the caller chose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Confidence {
    Given,
    High,
    Medium,
    /// Two readings fit about equally, or the chosen one implies an implausible body: check the result, or give
    /// the units / up axis explicitly.
    Low,
}

/// Which file axis points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum UpAxis {
    Y,
    Z,
}

/// One BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(token: &str) -> Option<Channel> {
        const ALL: [(&str, Channel); 6] = [
            ("Xposition", Channel::Xposition),
            ("Yposition", Channel::Yposition),
            ("Zposition", Channel::Zposition),
            ("Xrotation", Channel::Xrotation),
            ("Yrotation", Channel::Yrotation),
            ("Zrotation", Channel::Zrotation),
        ];
        ALL.iter().find(|(name, _)| name.eq_ignore_ascii_case(token)).map(|&(_, c)| c)
    }

    fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }
}

/// How to read a BVH file. `None` fields are detected from the data.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportOptions {
    pub units: Option<Units>,
    pub up: Option<UpAxis>,
    /// Add each root's OFFSET to its position channels instead of letting the channels replace it.
    /// iClone / Character Creator exports (e.g. the cmu-iclone CMU conversions) need this, or the hips land at
    /// floor level.
    pub root_offset_added: bool,
}

/// The channel layout of one file joint.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointChannels {
    pub name: String,
    pub channels: Vec<Channel>,
}

/// An End Site: a leaf marker that is not a joint of the motion.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EndSite {
    /// Index of the joint it hangs from, in [`Motion::joints`].
    pub parent: usize,
    /// Offset in the parent joint's frame, metres, Z-up (already converted).
    pub offset_in_parent_m: [f32; 3],
}

/// What the file said and what was detected.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BvhInfo {
    pub units: Units,
    /// False when the caller gave the units.
    pub units_detected: bool,
    /// How sure the unit detection is.
    pub units_confidence: Confidence,
    pub metres_per_unit: f32,
    pub up: UpAxis,
    /// False when the caller gave the up axis.
    pub up_detected: bool,
    /// How sure the up-axis detection is.
    pub up_confidence: Confidence,
    /// Tallest sampled extent of the body joints (hips, spine, neck, head, legs; End Sites, arms and props left
    /// out) along the up axis, metres: about 0.9 of a person's height; 0 when unknown.
    pub body_height_m: f32,
    pub joints: Vec<JointChannels>,
    pub end_sites: Vec<EndSite>,
    pub frame_count: usize,
    pub frame_time_secs: f32,
    pub source_fps: f32,
    pub root_offset_added: bool,
}

/// A parsed file: the motion (Z-up, metres) and what was learnt about the file.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhImport {
    pub motion: Motion,
    pub info: BvhInfo,
}

/// Why a file was rejected. Line numbers are 1-based; frame numbers are 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhError {
    #[error("input is {bytes} bytes, more than the {max}-byte limit")]
    TooLarge { bytes: usize, max: usize },
    #[error("line {line}: input is not UTF-8 text (binary data?)")]
    NotText { line: usize },
    #[error("input is empty")]
    Empty,
    #[error("line {line}: {message}")]
    Syntax { line: usize, message: String },
    #[error("line {line}: non-finite value `{token}`")]
    NonFinite { line: usize, token: String },
    #[error("line {line}: value `{token}` is out of range (magnitude above {max})")]
    OutOfRange { line: usize, token: String, max: f32 },
    #[error("line {line}: more than {max} joints")]
    TooManyJoints { line: usize, max: usize },
    #[error("line {line}: frame {frame} has {found} values, expected {expected}")]
    FrameWidth { line: usize, frame: usize, found: usize, expected: usize },
    #[error("line {line}: file ends after {found} frames, but `Frames: {claimed}` was declared")]
    MissingFrames { line: usize, found: usize, claimed: usize },
    #[error("line {line}: more frame lines than the {claimed} declared by `Frames:`")]
    ExtraFrames { line: usize, claimed: usize },
    #[error("line {line}: {source} (input budget)")]
    OverBudget { line: usize, source: BudgetError },
}

fn over_budget(line: usize) -> impl Fn(BudgetError) -> BvhError {
    move |source| BvhError::OverBudget { line, source }
}

fn syntax(line: usize, message: impl Into<String>) -> BvhError {
    BvhError::Syntax { line, message: message.into() }
}

/// Parses BVH text given as bytes (it must be UTF-8; a leading byte-order mark is skipped).
pub fn parse(bytes: &[u8], options: &ImportOptions) -> Result<BvhImport, BvhError> {
    if limits::check_file_bytes(bytes.len()).is_err() {
        return Err(BvhError::TooLarge { bytes: bytes.len(), max: MAX_INPUT_BYTES });
    }
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
        BvhError::NotText { line }
    })?;
    parse_str(text, options)
}

/// Parses BVH text.
pub fn parse_str(text: &str, options: &ImportOptions) -> Result<BvhImport, BvhError> {
    if limits::check_file_bytes(text.len()).is_err() {
        return Err(BvhError::TooLarge { bytes: text.len(), max: MAX_INPUT_BYTES });
    }
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if text.trim().is_empty() {
        return Err(BvhError::Empty);
    }
    let mut tokens = Tokens::new(text);
    let hierarchy = parse_hierarchy(&mut tokens)?;
    let raw = parse_motion(&mut tokens, &hierarchy, options.root_offset_added)?;
    Ok(finish(hierarchy, raw, options))
}

// ---------------------------------------------------------------------------------------------------------
// Tokens

/// Lines split on `\n` (a trailing `\r` dropped), or on `\r` for files with classic-Mac line ends only.
struct Lines<'a> {
    rest: Option<&'a str>,
    separator: char,
}

impl<'a> Iterator for Lines<'a> {
    type Item = &'a str;
    fn next(&mut self) -> Option<&'a str> {
        let rest = self.rest?;
        let line = match rest.split_once(self.separator) {
            Some((line, after)) => {
                self.rest = Some(after);
                line
            }
            None => {
                self.rest = None;
                rest
            }
        };
        Some(line.strip_suffix('\r').unwrap_or(line))
    }
}

/// Whitespace-separated tokens that know their line, for the HIERARCHY header; the MOTION data is then read
/// line by line from the same cursor.
struct Tokens<'a> {
    lines: Lines<'a>,
    current: std::str::SplitWhitespace<'a>,
    /// 1-based number of the line `current` came from.
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        let separator = if !text.contains('\n') && text.contains('\r') { '\r' } else { '\n' };
        Tokens { lines: Lines { rest: Some(text), separator }, current: "".split_whitespace(), line: 0 }
    }

    /// The next token and its line, or `None` at the end of the input.
    fn next(&mut self) -> Option<(&'a str, usize)> {
        loop {
            if let Some(token) = self.current.next() {
                return Some((token, self.line));
            }
            let line = self.lines.next()?;
            self.line += 1;
            self.current = line.split_whitespace();
        }
    }

    /// The tokens left on the current line.
    fn rest_of_line(&mut self) -> std::str::SplitWhitespace<'a> {
        std::mem::replace(&mut self.current, "".split_whitespace())
    }

    /// The next whole line and its number (for frame data), skipping what is left of the current line.
    fn next_line(&mut self) -> Option<(&'a str, usize)> {
        let line = self.lines.next()?;
        self.line += 1;
        self.current = "".split_whitespace();
        Some((line, self.line))
    }

    /// Line number to blame when the input ended.
    fn end_line(&self) -> usize {
        self.line.max(1)
    }

    fn expect_any(&mut self, what: &str) -> Result<(&'a str, usize), BvhError> {
        self.next().ok_or_else(|| syntax(self.end_line(), format!("expected {what}, found end of file")))
    }

    fn expect(&mut self, keyword: &str) -> Result<usize, BvhError> {
        let (token, line) = self.expect_any(&format!("`{keyword}`"))?;
        if token.eq_ignore_ascii_case(keyword) {
            Ok(line)
        } else {
            Err(syntax(line, format!("expected `{keyword}`, found `{}`", shorten(token))))
        }
    }

    fn float(&mut self, what: &str) -> Result<f32, BvhError> {
        let (token, line) = self.expect_any(what)?;
        parse_float(token, line, what)
    }
}

/// A token cut to a printable length, control characters escaped, for error messages.
fn shorten(token: &str) -> String {
    limits::printable(token, 40)
}

fn parse_float(token: &str, line: usize, what: &str) -> Result<f32, BvhError> {
    let value: f32 = token.parse().map_err(|_| syntax(line, format!("expected {what}, found `{}`", shorten(token))))?;
    if !value.is_finite() {
        Err(BvhError::NonFinite { line, token: shorten(token) })
    } else if value.abs() > MAX_ABS_VALUE {
        Err(BvhError::OutOfRange { line, token: shorten(token), max: MAX_ABS_VALUE })
    } else {
        Ok(value)
    }
}

// ---------------------------------------------------------------------------------------------------------
// HIERARCHY

/// One file joint, in file units and axes.
struct FileJoint {
    name: String,
    parent: Option<usize>,
    offset: Vec3,
    channels: Vec<Channel>,
    /// Index of this joint's first value in a frame line.
    first_value: usize,
}

struct FileEndSite {
    parent: usize,
    offset: Vec3,
}

struct Hierarchy {
    joints: Vec<FileJoint>,
    end_sites: Vec<FileEndSite>,
    values_per_frame: usize,
}

/// What the block being read belongs to.
#[derive(Clone, Copy)]
enum Block {
    Joint { index: usize, has_offset: bool, has_channels: bool, has_children: bool },
    EndSite { parent: usize, has_offset: bool },
}

fn parse_hierarchy(tokens: &mut Tokens) -> Result<Hierarchy, BvhError> {
    tokens.expect("HIERARCHY")?;
    let mut joints: Vec<FileJoint> = Vec::new();
    let mut end_sites = Vec::new();
    // Open blocks, innermost last. Depth is bounded by MAX_JOINTS + 1, so this stack is too.
    let mut stack: Vec<Block> = Vec::new();
    let mut values_per_frame = 0usize;
    loop {
        let Some((token, line)) = tokens.next() else {
            let what = if joints.is_empty() {
                "`ROOT`"
            } else if stack.is_empty() {
                "`MOTION`"
            } else {
                "`}`"
            };
            return Err(syntax(tokens.end_line(), format!("expected {what}, found end of file")));
        };
        let Some(&block) = stack.last() else {
            // Between root blocks.
            if token.eq_ignore_ascii_case("ROOT") {
                let index = open_joint(tokens, &mut joints, None, line)?;
                stack.push(Block::Joint { index, has_offset: false, has_channels: false, has_children: false });
                continue;
            }
            if token.eq_ignore_ascii_case("MOTION") && !joints.is_empty() {
                break;
            }
            let expected = if joints.is_empty() { "`ROOT`" } else { "`ROOT` or `MOTION`" };
            return Err(syntax(line, format!("expected {expected}, found `{}`", shorten(token))));
        };
        match block {
            Block::Joint { index, has_offset, has_channels, has_children } => {
                let set = |stack: &mut Vec<Block>, b: Block| {
                    if let Some(top) = stack.last_mut() {
                        *top = b;
                    }
                };
                let name = || joints.get(index).map(|j| shorten(&j.name)).unwrap_or_default();
                if token.eq_ignore_ascii_case("OFFSET") {
                    if has_offset || has_children {
                        return Err(syntax(line, format!("unexpected OFFSET in joint `{}`", name())));
                    }
                    let offset = read_vec3(tokens)?;
                    if let Some(j) = joints.get_mut(index) {
                        j.offset = offset;
                    }
                    set(&mut stack, Block::Joint { index, has_offset: true, has_channels, has_children });
                } else if token.eq_ignore_ascii_case("CHANNELS") {
                    if has_channels || has_children {
                        return Err(syntax(line, format!("unexpected CHANNELS in joint `{}`", name())));
                    }
                    let channels = read_channels(tokens, line)?;
                    values_per_frame += channels.len();
                    if let Some(j) = joints.get_mut(index) {
                        j.first_value = values_per_frame - channels.len();
                        j.channels = channels;
                    }
                    set(&mut stack, Block::Joint { index, has_offset, has_channels: true, has_children });
                } else if !has_offset {
                    return Err(syntax(
                        line,
                        format!("expected OFFSET in joint `{}`, found `{}`", name(), shorten(token)),
                    ));
                } else if token.eq_ignore_ascii_case("JOINT") {
                    set(&mut stack, Block::Joint { index, has_offset, has_channels, has_children: true });
                    let child = open_joint(tokens, &mut joints, Some(index), line)?;
                    stack.push(Block::Joint {
                        index: child,
                        has_offset: false,
                        has_channels: false,
                        has_children: false,
                    });
                } else if token.eq_ignore_ascii_case("End") {
                    tokens.expect("Site")?;
                    tokens.expect("{")?;
                    set(&mut stack, Block::Joint { index, has_offset, has_channels, has_children: true });
                    stack.push(Block::EndSite { parent: index, has_offset: false });
                } else if token == "}" {
                    stack.pop();
                } else {
                    return Err(syntax(
                        line,
                        format!("expected JOINT, End Site or `}}` in joint `{}`, found `{}`", name(), shorten(token)),
                    ));
                }
            }
            Block::EndSite { parent, has_offset } => {
                if token.eq_ignore_ascii_case("OFFSET") && !has_offset {
                    let offset = read_vec3(tokens)?;
                    end_sites.push(FileEndSite { parent, offset });
                    if let Some(top) = stack.last_mut() {
                        *top = Block::EndSite { parent, has_offset: true };
                    }
                } else if token == "}" && has_offset {
                    stack.pop();
                } else if token.eq_ignore_ascii_case("CHANNELS") {
                    // Some exporters write `CHANNELS 0` in End Sites; anything else has no meaning here.
                    let (count, count_line) = tokens.expect_any("channel count")?;
                    if count != "0" {
                        return Err(syntax(count_line, "an End Site cannot have channels"));
                    }
                } else {
                    let expected = if has_offset { "`}`" } else { "OFFSET" };
                    return Err(syntax(line, format!("expected {expected} in End Site, found `{}`", shorten(token))));
                }
            }
        }
    }
    if values_per_frame == 0 {
        return Err(syntax(tokens.end_line(), "the hierarchy has no channels"));
    }
    limits::check_dofs(values_per_frame).map_err(over_budget(tokens.end_line()))?;
    Ok(Hierarchy { joints, end_sites, values_per_frame })
}

/// Reads `name {` after ROOT / JOINT and appends the joint.
fn open_joint(
    tokens: &mut Tokens,
    joints: &mut Vec<FileJoint>,
    parent: Option<usize>,
    line: usize,
) -> Result<usize, BvhError> {
    if joints.len() >= MAX_JOINTS {
        return Err(BvhError::TooManyJoints { line, max: MAX_JOINTS });
    }
    // The name is the rest of the line (names with spaces exist); a `{` may close that line.
    let mut name = String::new();
    let mut brace = false;
    for part in tokens.rest_of_line() {
        if brace {
            return Err(syntax(line, format!("unexpected `{}` after `{{`", shorten(part))));
        }
        let (part, ends_with_brace) = match part.strip_suffix('{') {
            Some(p) => (p, true),
            None => (part, false),
        };
        if !part.is_empty() {
            if !name.is_empty() {
                name.push(' ');
            }
            name.push_str(part);
        }
        brace = ends_with_brace;
        if name.len() > 256 {
            return Err(syntax(line, "joint name longer than 256 bytes"));
        }
    }
    if name.is_empty() {
        return Err(syntax(line, "missing joint name"));
    }
    if !brace {
        tokens.expect("{")?;
    }
    joints.push(FileJoint { name, parent, offset: Vec3::ZERO, channels: Vec::new(), first_value: 0 });
    Ok(joints.len() - 1)
}

fn read_vec3(tokens: &mut Tokens) -> Result<Vec3, BvhError> {
    let x = tokens.float("an OFFSET value")?;
    let y = tokens.float("an OFFSET value")?;
    let z = tokens.float("an OFFSET value")?;
    Ok(Vec3::new(x, y, z))
}

fn read_channels(tokens: &mut Tokens, line: usize) -> Result<Vec<Channel>, BvhError> {
    let (count_token, count_line) = tokens.expect_any("a channel count")?;
    let count: usize = count_token
        .parse()
        .map_err(|_| syntax(count_line, format!("expected a channel count, found `{}`", shorten(count_token))))?;
    if count > MAX_CHANNELS_PER_JOINT {
        return Err(syntax(line, format!("CHANNELS {count}: at most {MAX_CHANNELS_PER_JOINT} are allowed")));
    }
    let mut channels = Vec::with_capacity(count);
    for _ in 0..count {
        let (token, token_line) = tokens.expect_any("a channel name")?;
        let channel = Channel::parse(token).ok_or_else(|| {
            syntax(token_line, format!("expected a channel name like Xrotation, found `{}`", shorten(token)))
        })?;
        if channels.contains(&channel) {
            return Err(syntax(token_line, format!("channel {} listed twice", channel.name())));
        }
        channels.push(channel);
    }
    Ok(channels)
}

// ---------------------------------------------------------------------------------------------------------
// MOTION

/// Frames in file units and axes.
struct RawMotion {
    frame_count: usize,
    frame_time_secs: f32,
    local_rotations: Vec<Quat>,
    local_translations: Vec<Vec3>,
}

fn parse_motion(tokens: &mut Tokens, h: &Hierarchy, root_offset_added: bool) -> Result<RawMotion, BvhError> {
    let (claimed, claimed_line) = read_frames_header(tokens)?;
    let joint_count = h.joints.len();
    limits::check_frames(claimed, joint_count).map_err(over_budget(claimed_line))?;
    let (frame_time_secs, time_line) = read_frame_time(tokens)?;
    // The clip as a whole, the frame count after resampling included, before a single frame is stored.
    limits::check_clip(claimed, joint_count, frame_time_secs).map_err(over_budget(time_line))?;
    let expected = h.values_per_frame;
    limits::check_dofs(expected).map_err(over_budget(time_line))?;

    // Reserve for what the remaining text can hold at most (each value takes at least two bytes), not for
    // what `Frames:` claims.
    let remaining_bytes = tokens.lines.rest.map_or(0, str::len);
    let frames_possible = remaining_bytes / (2 * expected) + 1;
    let capacity = claimed.min(frames_possible).saturating_mul(joint_count);
    let mut local_rotations = Vec::with_capacity(capacity);
    let mut local_translations = Vec::with_capacity(capacity);

    let mut values = vec![0.0f32; expected];
    let mut frame_count = 0usize;
    while let Some((line_text, line)) = tokens.next_line() {
        let mut found = 0usize;
        for token in line_text.split_whitespace() {
            if found < expected {
                values[found] = parse_float(token, line, "a number")?;
            }
            found += 1;
        }
        if found == 0 {
            continue;
        }
        if frame_count == claimed {
            return Err(BvhError::ExtraFrames { line, claimed });
        }
        if found != expected {
            return Err(BvhError::FrameWidth { line, frame: frame_count + 1, found, expected });
        }
        for joint in &h.joints {
            let (rotation, translation) = joint_transform(joint, &values, root_offset_added);
            local_rotations.push(rotation);
            local_translations.push(translation);
        }
        frame_count += 1;
    }
    if frame_count != claimed {
        return Err(BvhError::MissingFrames { line: tokens.end_line(), found: frame_count, claimed });
    }
    Ok(RawMotion { frame_count, frame_time_secs, local_rotations, local_translations })
}

/// Reads `Frames: N` (the colon may stand apart); returns N and its line.
fn read_frames_header(tokens: &mut Tokens) -> Result<(usize, usize), BvhError> {
    let (token, line) = tokens.expect_any("`Frames:`")?;
    let value_token = if token.eq_ignore_ascii_case("Frames:") {
        tokens.expect_any("a frame count")?
    } else if token.eq_ignore_ascii_case("Frames") {
        tokens.expect(":")?;
        tokens.expect_any("a frame count")?
    } else if let Some(value) = token.get(..7).filter(|p| p.eq_ignore_ascii_case("Frames:")).and(token.get(7..)) {
        (value, line)
    } else {
        return Err(syntax(line, format!("expected `Frames:`, found `{}`", shorten(token))));
    };
    let (value, value_line) = value_token;
    let count = value.parse::<usize>().map_err(|_| {
        syntax(value_line, format!("expected a non-negative whole frame count, found `{}`", shorten(value)))
    })?;
    Ok((count, value_line))
}

/// Reads `Frame Time: T` and checks that T is a positive, finite number of seconds within the budget's range;
/// returns T and its line.
fn read_frame_time(tokens: &mut Tokens) -> Result<(f32, usize), BvhError> {
    tokens.expect("Frame")?;
    let (token, line) = tokens.expect_any("`Time:`")?;
    let value_token = if token.eq_ignore_ascii_case("Time:") {
        tokens.expect_any("a frame time")?
    } else if token.eq_ignore_ascii_case("Time") {
        tokens.expect(":")?;
        tokens.expect_any("a frame time")?
    } else if let Some(value) = token.get(..5).filter(|p| p.eq_ignore_ascii_case("Time:")).and(token.get(5..)) {
        (value, line)
    } else {
        return Err(syntax(line, format!("expected `Time:`, found `{}`", shorten(token))));
    };
    let (value, value_line) = value_token;
    let secs = parse_float(value, value_line, "a frame time in seconds")?;
    if secs <= 0.0 {
        return Err(syntax(value_line, format!("frame time must be positive, found {secs}")));
    }
    if let Some((extra, extra_line)) = tokens.rest_of_line().next().map(|t| (t, value_line)) {
        return Err(syntax(extra_line, format!("unexpected `{}` after the frame time", shorten(extra))));
    }
    limits::check_frame_time(secs).map_err(over_budget(value_line))?;
    Ok((secs, value_line))
}

/// One joint's local rotation and translation for one frame of channel values (file units and axes).
fn joint_transform(joint: &FileJoint, frame_values: &[f32], root_offset_added: bool) -> (Quat, Vec3) {
    let mut rotation = Quat::IDENTITY;
    let add = root_offset_added && joint.parent.is_none();
    let mut translation = joint.offset;
    for (k, &channel) in joint.channels.iter().enumerate() {
        let value = frame_values.get(joint.first_value + k).copied().unwrap_or(0.0);
        let base = |axis: f32| if add { axis + value } else { value };
        match channel {
            Channel::Xposition => translation.x = base(joint.offset.x),
            Channel::Yposition => translation.y = base(joint.offset.y),
            Channel::Zposition => translation.z = base(joint.offset.z),
            Channel::Xrotation => rotation *= Quat::from_rotation_x(value.to_radians()),
            Channel::Yrotation => rotation *= Quat::from_rotation_y(value.to_radians()),
            Channel::Zrotation => rotation *= Quat::from_rotation_z(value.to_radians()),
        }
    }
    (rotation.normalize(), translation)
}

// ---------------------------------------------------------------------------------------------------------
// Units, up axis, conversion

fn finish(h: Hierarchy, raw: RawMotion, options: &ImportOptions) -> BvhImport {
    let mut motion = Motion {
        joints: h
            .joints
            .iter()
            .map(|j| Joint { name: j.name.clone(), parent: j.parent, offset_in_parent_m: j.offset })
            .collect(),
        frame_time_secs: raw.frame_time_secs,
        frame_count: raw.frame_count,
        local_rotations: raw.local_rotations,
        local_translations: raw.local_translations,
    };
    let mut end_sites = h.end_sites;

    // End Sites are left out of the measure: a prop or a stray marker there must not decide the axis or units.
    let extents = body_extents(&motion);
    let (up, up_detected, up_confidence) = match options.up {
        Some(up) => (up, false, Confidence::Given),
        None => {
            let (up, confidence) = detect_up(&extents);
            (up, true, confidence)
        }
    };
    let height_in_file_units = extents.iter().map(|e| if up == UpAxis::Y { e.y } else { e.z }).fold(0.0, f32::max);
    let (units, units_detected, units_confidence) = match options.units {
        Some(units) => (units, false, Confidence::Given),
        // Fall back to centimetres, the most common unit, when nothing can be measured.
        None => match Units::from_body_extent(height_in_file_units) {
            Some((units, confidence)) => (units, true, confidence),
            None => (Units::Centimetres, true, Confidence::Low),
        },
    };
    let scale = units.metres_per_unit();
    let body_height_m = if height_in_file_units.is_finite() { height_in_file_units * scale } else { 0.0 };

    let world_from_file = if up == UpAxis::Y { zup_from_yup() } else { Quat::IDENTITY };
    let file_from_world = world_from_file.conjugate();
    let convert_vector = |v: Vec3| world_from_file * (v * scale);
    for joint in &mut motion.joints {
        joint.offset_in_parent_m = convert_vector(joint.offset_in_parent_m);
    }
    for t in &mut motion.local_translations {
        *t = convert_vector(*t);
    }
    if up == UpAxis::Y {
        for q in &mut motion.local_rotations {
            *q = (world_from_file * *q * file_from_world).normalize();
        }
    }
    for site in &mut end_sites {
        site.offset = convert_vector(site.offset);
    }

    let info = BvhInfo {
        units,
        units_detected,
        units_confidence,
        metres_per_unit: scale,
        up,
        up_detected,
        up_confidence,
        body_height_m,
        joints: h.joints.into_iter().map(|j| JointChannels { name: j.name, channels: j.channels }).collect(),
        end_sites: end_sites
            .iter()
            .map(|s| EndSite { parent: s.parent, offset_in_parent_m: s.offset.to_array() })
            .collect(),
        frame_count: motion.frame_count,
        frame_time_secs: motion.frame_time_secs,
        source_fps: 1.0 / motion.frame_time_secs,
        root_offset_added: options.root_offset_added,
    };
    BvhImport { motion, info }
}

/// Whether a joint name is part of the body that sets the up axis and the units: hips, spine, neck, head, legs
/// (arms reach out and up; props, markers and fingers are no measure of a person).
fn is_body_joint(name: &str) -> bool {
    const PARTS: [&str; 19] = [
        "hip", "pelvis", "spine", "chest", "abdomen", "torso", "waist", "back", "thorax", "neck", "head", "leg",
        "thigh", "femur", "knee", "shin", "tibia", "calf", "ankle",
    ];
    let lower = name.to_ascii_lowercase();
    PARTS.iter().any(|p| lower.contains(p)) || lower.contains("foot") || lower.contains("toe")
}

/// Per-frame extent (max − min along each file axis) of the body joints ([`is_body_joint`]; every non-root
/// joint when fewer than three have body names), for up to [`DETECTION_FRAMES`] evenly spaced frames; the rest
/// pose when there are no frames. End Sites never count.
fn body_extents(motion: &Motion) -> Vec<Vec3> {
    let n = motion.joint_count();
    let mut positions = vec![Vec3::ZERO; n];
    let mut rotations = vec![Quat::IDENTITY; n];
    // Roots with children are left out: a dummy root (Bandai's `joint_Root`) stays at the origin while the
    // body walks away from it, and a real root (the hips) lies inside the body's extent anyway.
    let mut skipped = vec![false; n];
    for joint in &motion.joints {
        if let Some(p) = joint.parent {
            if let (Some(flag), Some(parent)) = (skipped.get_mut(p), motion.joints.get(p)) {
                *flag = parent.parent.is_none();
            }
        }
    }
    let body: Vec<bool> = motion.joints.iter().map(|j| is_body_joint(&j.name)).collect();
    let named = body.iter().zip(&skipped).filter(|(&b, &s)| b && !s).count();
    if named >= 3 {
        for (skip, &is_body) in skipped.iter_mut().zip(&body) {
            *skip |= !is_body;
        }
    }
    let mut extent_of = |rotations_local: &[Quat], translations_local: &[Vec3]| {
        crate::motion::forward_kinematics(
            &motion.joints,
            rotations_local,
            translations_local,
            &mut positions,
            &mut rotations,
        );
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for (&p, &skip) in positions.iter().zip(&skipped) {
            if !skip {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        if lo.x <= hi.x {
            hi - lo
        } else {
            Vec3::ZERO
        }
    };
    if motion.frame_count == 0 {
        let rest_rotations = vec![Quat::IDENTITY; n];
        let rest_translations: Vec<Vec3> = motion.joints.iter().map(|j| j.offset_in_parent_m).collect();
        return vec![extent_of(&rest_rotations, &rest_translations)];
    }
    let samples = motion.frame_count.min(DETECTION_FRAMES);
    (0..samples)
        .map(|i| {
            let frame = if samples == 1 { 0 } else { i * (motion.frame_count - 1) / (samples - 1) };
            let range = frame * n..(frame + 1) * n;
            match (motion.local_rotations.get(range.clone()), motion.local_translations.get(range)) {
                (Some(r), Some(t)) => extent_of(r, t),
                _ => Vec3::ZERO,
            }
        })
        .collect()
}

/// Z-up when the body is clearly taller along Z than along Y in most sampled frames; Y-up (the common case)
/// otherwise. Per-frame extents make this independent of how far the root travels. Sure when nearly every
/// frame agrees and the body is well taller than deep; unsure when the frames split or it is about as deep as
/// tall (lying down, a crouch seen from above).
fn detect_up(extents: &[Vec3]) -> (UpAxis, Confidence) {
    let z_votes = extents.iter().filter(|e| e.z > 1.1 * e.y).count();
    let up = if 2 * z_votes > extents.len() { UpAxis::Z } else { UpAxis::Y };
    let agreeing = if up == UpAxis::Z { z_votes } else { extents.len() - z_votes };
    let share = agreeing as f32 / extents.len().max(1) as f32;
    let mut ratios: Vec<f32> = extents
        .iter()
        .map(|e| {
            let (tall, deep) = if up == UpAxis::Z { (e.z, e.y) } else { (e.y, e.z) };
            if deep > 0.0 {
                tall / deep
            } else if tall > 0.0 {
                f32::INFINITY
            } else {
                1.0
            }
        })
        .collect();
    ratios.sort_by(f32::total_cmp);
    let median_ratio = ratios.get(ratios.len() / 2).copied().unwrap_or(1.0);
    let confidence = if share < 0.7 || median_ratio < 1.1 {
        Confidence::Low
    } else if share < 0.9 || median_ratio < 1.5 {
        Confidence::Medium
    } else {
        Confidence::High
    };
    (up, confidence)
}

// ---------------------------------------------------------------------------------------------------------
// Writer

/// How to write a BVH file.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportOptions {
    /// Digits after the decimal point for every number.
    pub decimals: usize,
    /// End Site offsets to write for leaf joints (e.g. [`BvhInfo::end_sites`] of an import, which must refer to
    /// the same joint indices). Leaves without one get an End Site continuing their bone by
    /// `end_site_length_m`.
    pub end_sites: Vec<EndSite>,
    pub end_site_length_m: f32,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions { decimals: 6, end_sites: Vec::new(), end_site_length_m: 0.05 }
    }
}

const ROTATION_CHANNELS: &str = "Zrotation Xrotation Yrotation";
/// Translations that move less than this (metres) over the clip are written as a plain OFFSET.
const STATIC_TRANSLATION_M: f32 = 1e-6;
const CENTIMETRES_PER_METRE: f32 = 100.0;

/// Writes `motion` as Y-up centimetre BVH. Roots get 6 channels (Xposition Yposition Zposition Zrotation
/// Xrotation Yrotation), other joints 3 rotation channels unless their translation leaves the rest offset
/// (then 6). Joints are written depth-first; whitespace in names becomes `_`.
pub fn write(motion: &Motion, options: &ExportOptions) -> String {
    let n = motion.joint_count();
    let frames = motion.frame_count.min(motion.local_rotations.len().checked_div(n).unwrap_or(0));
    let frames = frames.min(motion.local_translations.len().checked_div(n).unwrap_or(0));
    let yup_from_zup = zup_from_yup().conjugate();
    let to_file = |v: Vec3| yup_from_zup * v * CENTIMETRES_PER_METRE;
    let digits = options.decimals.min(12);

    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut roots = Vec::new();
    for (j, joint) in motion.joints.iter().enumerate() {
        match joint.parent {
            Some(p) if p < j => children[p].push(j),
            _ => roots.push(j),
        }
    }
    let moving: Vec<bool> = (0..n)
        .map(|j| {
            let offset = motion.joints[j].offset_in_parent_m;
            motion.joints[j].parent.is_none()
                || (0..frames).any(|f| motion.local_translations[f * n + j].distance(offset) > STATIC_TRANSLATION_M)
        })
        .collect();

    let mut out = String::new();
    let mut order = Vec::with_capacity(n);
    out.push_str("HIERARCHY\n");
    // Iterative depth-first walk (a deep chain must not overflow the stack): `Open(j)` writes the joint's
    // header and schedules its children, then `Close(j)` writes its End Site (for leaves) and brace.
    enum Step {
        Open(usize, usize),
        Close(usize, usize),
    }
    let mut stack: Vec<Step> = roots.iter().rev().map(|&r| Step::Open(r, 0)).collect();
    while let Some(step) = stack.pop() {
        match step {
            Step::Open(j, depth) => {
                order.push(j);
                let joint = &motion.joints[j];
                let indent = "\t".repeat(depth);
                let keyword = if depth == 0 { "ROOT" } else { "JOINT" };
                let name = bvh_name(&joint.name, j);
                let o = to_file(joint.offset_in_parent_m);
                let _ = writeln!(out, "{indent}{keyword} {name}\n{indent}{{");
                let _ = writeln!(out, "{indent}\tOFFSET {:.digits$} {:.digits$} {:.digits$}", o.x, o.y, o.z);
                if moving[j] {
                    let _ = writeln!(out, "{indent}\tCHANNELS 6 Xposition Yposition Zposition {ROTATION_CHANNELS}");
                } else {
                    let _ = writeln!(out, "{indent}\tCHANNELS 3 {ROTATION_CHANNELS}");
                }
                stack.push(Step::Close(j, depth));
                for &c in children[j].iter().rev() {
                    stack.push(Step::Open(c, depth + 1));
                }
            }
            Step::Close(j, depth) => {
                let indent = "\t".repeat(depth);
                if children[j].is_empty() {
                    let given = options.end_sites.iter().find(|s| s.parent == j);
                    let offset_m = match given {
                        Some(s) => Vec3::from_array(s.offset_in_parent_m),
                        None => motion.joints[j].offset_in_parent_m.normalize_or_zero() * options.end_site_length_m,
                    };
                    let o = to_file(offset_m);
                    let _ = writeln!(out, "{indent}\tEnd Site\n{indent}\t{{");
                    let _ = writeln!(out, "{indent}\t\tOFFSET {:.digits$} {:.digits$} {:.digits$}", o.x, o.y, o.z);
                    let _ = writeln!(out, "{indent}\t}}");
                }
                let _ = writeln!(out, "{indent}}}");
            }
        }
    }
    let _ = writeln!(out, "MOTION\nFrames: {frames}\nFrame Time: {:.9}", motion.frame_time_secs);
    for f in 0..frames {
        let mut first = true;
        for &j in &order {
            let mut value = |out: &mut String, v: f32| {
                let separator = if first { "" } else { " " };
                first = false;
                let _ = write!(out, "{separator}{v:.digits$}");
            };
            if moving[j] {
                let t = to_file(motion.local_translations[f * n + j]);
                value(&mut out, t.x);
                value(&mut out, t.y);
                value(&mut out, t.z);
            }
            let q = yup_from_zup * motion.local_rotations[f * n + j] * zup_from_yup();
            let (z, x, y) = q.normalize().to_euler(EulerRot::ZXY);
            value(&mut out, z.to_degrees());
            value(&mut out, x.to_degrees());
            value(&mut out, y.to_degrees());
        }
        out.push('\n');
    }
    out
}

/// A joint name BVH can hold: one token, never empty.
fn bvh_name(name: &str, index: usize) -> String {
    let cleaned: String =
        name.chars().map(|c| if c.is_whitespace() || c == '{' || c == '}' { '_' } else { c }).collect();
    if cleaned.is_empty() {
        format!("joint{index}")
    } else {
        cleaned
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn explicit(units: Units, up: UpAxis) -> ImportOptions {
        ImportOptions { units: Some(units), up: Some(up), ..ImportOptions::default() }
    }

    fn positions(m: &Motion, frame: usize) -> Vec<Vec3> {
        let mut p = vec![Vec3::ZERO; m.joint_count()];
        let mut r = vec![Quat::IDENTITY; m.joint_count()];
        m.world_pose(frame, &mut p, &mut r);
        p
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-5
    }

    /// A root, a child one unit up (channels in `order`) and a grandchild one unit along Z.
    fn chain(order: &str, angles: &str) -> String {
        format!(
            "HIERARCHY\nROOT r\n{{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
             JOINT a\n {{\n  OFFSET 0 1 0\n  CHANNELS 3 {order}\n  JOINT b\n  {{\n   OFFSET 0 0 1\n\
             CHANNELS 3 Zrotation Xrotation Yrotation\n   End Site\n   {{\n    OFFSET 0 0 1\n   }}\n  }}\n }}\n}}\n\
             MOTION\nFrames: 1\nFrame Time: 0.5\n1 2 3 0 0 0 {angles} 0 0 0\n"
        )
    }

    #[test]
    fn rotation_channels_multiply_left_to_right() {
        let opts = explicit(Units::Metres, UpAxis::Z);
        // Z90 then X90 (intrinsic): Rz * Rx * (0,0,1) = Rz * (0,-1,0) = (1,0,0).
        let zx = parse_str(&chain("Zrotation Xrotation Yrotation", "90 90 0"), &opts).unwrap();
        let p = positions(&zx.motion, 0);
        assert!(close(p[1], Vec3::new(1.0, 3.0, 3.0)), "{p:?}");
        assert!(close(p[2], Vec3::new(2.0, 3.0, 3.0)), "{p:?}");
        // X90 then Z90: Rx * Rz * (0,0,1) = Rx * (0,0,1) = (0,-1,0).
        let xz = parse_str(&chain("Xrotation Zrotation Yrotation", "90 90 0"), &opts).unwrap();
        let p = positions(&xz.motion, 0);
        assert!(close(p[2], Vec3::new(1.0, 2.0, 3.0)), "{p:?}");
        // Y X Z order (100STYLE): Y90 then X90: Ry * Rx * (0,0,1) = Ry * (0,-1,0) = (0,-1,0).
        let yx = parse_str(&chain("Yrotation Xrotation Zrotation", "90 90 0"), &opts).unwrap();
        assert!(close(positions(&yx.motion, 0)[2], Vec3::new(1.0, 2.0, 3.0)));
        // Y90 alone: (0,0,1) -> (1,0,0).
        let y = parse_str(&chain("Yrotation Xrotation Zrotation", "90 0 0"), &opts).unwrap();
        assert!(close(positions(&y.motion, 0)[2], Vec3::new(2.0, 3.0, 3.0)));
        assert_eq!(y.info.joints[1].channels, vec![Channel::Yrotation, Channel::Xrotation, Channel::Zrotation]);
        assert_eq!(y.info.end_sites.len(), 1);
        assert_eq!(y.info.end_sites[0].parent, 2);
    }

    #[test]
    fn position_channels_replace_the_offset_and_three_channel_joints_keep_it() {
        let text = "HIERARCHY\nROOT r\n{\n OFFSET 5 5 5\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
                    JOINT a\n {\n  OFFSET 0 1 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
                    JOINT b\n  {\n   OFFSET 0 0 1\n   CHANNELS 3 Zrotation Xrotation Yrotation\n\
                    End Site\n   {\n    OFFSET 0 0 1\n   }\n  }\n }\n}\n\
                    MOTION\nFrames: 2\nFrame Time: 0.5\n\
                    0 0 0 0 0 0 0 1 0 0 0 0 0 0 0\n\
                    1 0 0 0 0 0 0 2 0 0 0 0 0 0 0\n";
        let m = parse_str(text, &explicit(Units::Metres, UpAxis::Z)).unwrap().motion;
        assert_eq!(m.frame_count, 2);
        assert!(close(m.frame_translations(1)[0], Vec3::new(1.0, 0.0, 0.0)));
        assert!(close(m.frame_translations(1)[1], Vec3::new(0.0, 2.0, 0.0)));
        assert!(close(m.frame_translations(1)[2], Vec3::new(0.0, 0.0, 1.0)));
        assert!(close(positions(&m, 1)[2], Vec3::new(1.0, 2.0, 1.0)));
        // With the iClone convention the root's OFFSET is added to its position channels.
        let opts = ImportOptions { root_offset_added: true, ..explicit(Units::Metres, UpAxis::Z) };
        let m = parse_str(text, &opts).unwrap().motion;
        assert!(close(m.frame_translations(1)[0], Vec3::new(6.0, 5.0, 5.0)));
        // Only the root's: joint `a` still replaces.
        assert!(close(m.frame_translations(1)[1], Vec3::new(0.0, 2.0, 0.0)));
    }

    #[test]
    fn crlf_tabs_scientific_and_extra_whitespace_parse_the_same() {
        let plain = chain("Zrotation Xrotation Yrotation", "30 -45 10");
        let messy = plain
            .replace('\n', " \t\r\n\r\n")
            .replace("OFFSET 0 1 0", "OFFSET\t0.0e0   1E+00\t-0e-3")
            .replace("Frame Time: 0.5", "Frame Time:\t5.0e-1")
            .replace("30 -45 10", "3.0e1\t-4.5E+01   1e1");
        let opts = explicit(Units::Metres, UpAxis::Z);
        let a = parse_str(&plain, &opts).unwrap();
        let b = parse(messy.as_bytes(), &opts).unwrap();
        assert_eq!(b.motion.frame_time_secs, 0.5);
        for (pa, pb) in positions(&a.motion, 0).iter().zip(positions(&b.motion, 0)) {
            assert!(close(*pa, pb));
        }
        // Classic-Mac line ends and a byte-order mark.
        let mac = format!("\u{feff}{}", plain.replace('\n', "\r"));
        assert_eq!(parse_str(&mac, &opts).unwrap().motion, a.motion);
    }

    /// A stick figure 1.7 m tall (feet at 0, head top at 1.7) in `scale` file units per metre, Y-up, over
    /// three frames; when `zup` the same figure is written Z-up.
    fn figure(scale: f32, zup: bool) -> String {
        let v = |x: f32, y: f32, z: f32| {
            let (x, y, z) = (x * scale, y * scale, z * scale);
            if zup {
                format!("{x} {} {y}", -z)
            } else {
                format!("{x} {y} {z}")
            }
        };
        let mut s = String::from("HIERARCHY\nROOT Hips\n{\n");
        s += &format!(
            "OFFSET {}\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n",
            v(0.0, 0.0, 0.0)
        );
        for (side, x) in [("Left", 0.1f32), ("Right", -0.1)] {
            s += &format!(
                "JOINT {side}Leg\n{{\nOFFSET {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n",
                v(x, -0.05, 0.0)
            );
            s += &format!(
                "JOINT {side}Foot\n{{\nOFFSET {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n",
                v(0.0, -0.8, 0.0)
            );
            s += &format!("End Site\n{{\nOFFSET {}\n}}\n}}\n}}\n", v(0.0, -0.05, 0.05));
        }
        s += &format!("JOINT Spine\n{{\nOFFSET {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n", v(0.0, 0.3, 0.0));
        s += &format!("JOINT Head\n{{\nOFFSET {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n", v(0.0, 0.3, 0.0));
        s += &format!("End Site\n{{\nOFFSET {}\n}}\n}}\n}}\n}}\n", v(0.0, 0.2, 0.0));
        s += "MOTION\nFrames: 3\nFrame Time: 0.0333333\n";
        for f in 0..3 {
            // Walk along the facing direction; Z-up files swap the vertical and horizontal columns.
            let root = v(0.0, 0.9, 0.3 * f as f32);
            // A Z-up file rotates about Z where a Y-up file rotates about Y: the heading turns either way.
            let heading = 10.0 * f as f32;
            let turn = if zup { format!("{heading} 0 0") } else { format!("0 0 {heading}") };
            s += &format!("{root} {turn} 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n");
        }
        s
    }

    #[test]
    fn units_are_detected_from_the_body_height() {
        for (units, scale) in [
            (Units::Metres, 1.0),
            (Units::Centimetres, 100.0),
            (Units::Inches, 1.0 / 0.0254),
            (Units::CmuUnits, 1.0 / 0.05644),
            (Units::Millimetres, 1000.0),
        ] {
            let import = parse_str(&figure(scale, false), &ImportOptions::default()).unwrap();
            assert_eq!(import.info.units, units, "scale {scale}");
            assert!(import.info.units_detected);
            assert_eq!(import.info.up, UpAxis::Y);
            // Toe joints to the head joint: the head top (an End Site) does not count.
            assert!((import.info.body_height_m - 1.45).abs() < 1e-3, "{}", import.info.body_height_m);
            assert_eq!(import.info.up_confidence, Confidence::High);
            let expected = if units == Units::Inches { Confidence::Low } else { Confidence::High };
            assert_eq!(import.info.units_confidence, expected, "{units:?}");
            // Converted to Z-up metres: the head is 1.5 m above the floor in frame 0.
            let head = import.motion.joint_index("Head").unwrap();
            assert!((positions(&import.motion, 0)[head].z - 1.5).abs() < 1e-3);
        }
        // Given units win over detection.
        let given =
            parse_str(&figure(100.0, false), &ImportOptions { units: Some(Units::Metres), ..Default::default() });
        let given = given.unwrap();
        assert_eq!(given.info.units, Units::Metres);
        assert!(!given.info.units_detected);
    }

    #[test]
    fn z_up_files_are_detected_and_match_the_y_up_figure() {
        let y = parse_str(&figure(100.0, false), &ImportOptions::default()).unwrap();
        let z = parse_str(&figure(100.0, true), &ImportOptions::default()).unwrap();
        assert_eq!(z.info.up, UpAxis::Z);
        assert_eq!(z.info.units, Units::Centimetres);
        for frame in 0..3 {
            for (a, b) in positions(&y.motion, frame).iter().zip(positions(&z.motion, frame)) {
                assert!((*a - b).length() < 1e-4, "frame {frame}: {a} vs {b}");
            }
        }
        // Y-up walks along its +Z, which becomes −Y in the crate's frame.
        let p = positions(&y.motion, 2);
        assert!(close(p[0], Vec3::new(0.0, -0.6, 0.9)), "{}", p[0]);
    }

    fn test_motion() -> Motion {
        let joints = vec![
            Joint { name: "root".into(), parent: None, offset_in_parent_m: Vec3::new(0.0, 0.0, 0.9) },
            Joint { name: "spine".into(), parent: Some(0), offset_in_parent_m: Vec3::new(0.0, 0.0, 0.3) },
            Joint { name: "head".into(), parent: Some(1), offset_in_parent_m: Vec3::new(0.0, 0.0, 0.4) },
            Joint { name: "leg".into(), parent: Some(0), offset_in_parent_m: Vec3::new(0.0, 0.1, -0.1) },
            Joint { name: "foot".into(), parent: Some(3), offset_in_parent_m: Vec3::new(0.0, 0.0, -0.8) },
        ];
        let frame_count = 40;
        let mut local_rotations = Vec::new();
        let mut local_translations = Vec::new();
        for f in 0..frame_count {
            let t = f as f32 * 0.37;
            for (j, joint) in joints.iter().enumerate() {
                let s = j as f32 + 1.0;
                // Sweep through large angles, gimbal-lock pitch (±90°) included.
                let q = Quat::from_euler(EulerRot::XYZ, (t * s).sin() * 3.0, (t * 0.7 + s).cos() * 1.6, t * s);
                local_rotations.push(q.normalize());
                let mut translation = joint.offset_in_parent_m;
                if j == 0 {
                    translation += Vec3::new(t, -0.5 * t, 0.05 * t.sin());
                }
                if j == 1 {
                    // A stretching spine: written with position channels.
                    translation.z += 0.02 * t.sin();
                }
                local_translations.push(translation);
            }
        }
        Motion { joints, frame_time_secs: 1.0 / 60.0, frame_count, local_rotations, local_translations }
    }

    #[test]
    fn write_then_parse_reproduces_the_motion() {
        let m = test_motion();
        let text = write(&m, &ExportOptions::default());
        let back = parse_str(&text, &explicit(Units::Centimetres, UpAxis::Y)).unwrap();
        assert_eq!(back.info.joints[0].channels.len(), 6);
        assert_eq!(back.info.joints[1].channels.len(), 6);
        assert_eq!(back.info.joints[2].channels.len(), 3);
        assert_eq!(back.info.end_sites.len(), 2);
        let b = &back.motion;
        assert_eq!(b.frame_count, m.frame_count);
        assert!((b.frame_time_secs - m.frame_time_secs).abs() < 1e-7);
        let names: Vec<&str> = b.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["root", "spine", "head", "leg", "foot"]);
        for f in 0..m.frame_count {
            for (a, c) in positions(&m, f).iter().zip(positions(b, f)) {
                assert!((*a - c).length() < 1e-4, "frame {f}: {a} vs {c}");
            }
            for (qa, qb) in m.frame_rotations(f).iter().zip(b.frame_rotations(f)) {
                let qb = if qa.dot(*qb) < 0.0 { -*qb } else { *qb };
                assert!((*qa - qb).length() < 1e-4, "frame {f}: {qa} vs {qb}");
            }
        }
        // Detection agrees with the writer's convention.
        let detected = parse_str(&text, &ImportOptions::default()).unwrap();
        assert_eq!(detected.info.up, UpAxis::Y);
        assert_eq!(detected.info.units, Units::Centimetres);
    }

    #[test]
    fn imported_end_sites_are_written_back() {
        let import = parse_str(&figure(100.0, false), &ImportOptions::default()).unwrap();
        let options = ExportOptions { end_sites: import.info.end_sites.clone(), ..Default::default() };
        let again = parse_str(&write(&import.motion, &options), &ImportOptions::default()).unwrap();
        assert_eq!(again.info.end_sites.len(), 3);
        for (a, b) in import.info.end_sites.iter().zip(&again.info.end_sites) {
            assert_eq!(a.parent, b.parent);
            assert!(close(Vec3::from_array(a.offset_in_parent_m), Vec3::from_array(b.offset_in_parent_m)));
        }
        assert!((again.info.body_height_m - 1.45).abs() < 1e-3);
    }

    #[test]
    fn errors_name_the_line_and_the_problem() {
        let ok = chain("Zrotation Xrotation Yrotation", "1 2 3");
        let err = |text: &str| parse_str(text, &ImportOptions::default()).unwrap_err().to_string();
        assert_eq!(err(&ok.replace("OFFSET 0 1 0", "JOINT x")), "line 8: expected OFFSET in joint `a`, found `JOINT`");
        assert_eq!(
            err(&ok.replace("1 2 3 0 0 0 1 2 3", "1 2 3 0 0 0 1 2")),
            "line 24: frame 1 has 11 values, expected 12"
        );
        assert_eq!(err(&ok.replace("1 2 3 0 0 0 1 2 3", "1 2 NaN 0 0 0 1 2 3")), "line 24: non-finite value `NaN`");
        assert_eq!(err(&ok.replace("0 0 0 1 2 3", "0 0 0 1 2 1e39")), "line 24: non-finite value `1e39`");
        assert_eq!(
            err(&ok.replace("0 0 0 1 2 3", "0 0 0 1 2 -2e9")),
            "line 24: value `-2e9` is out of range (magnitude above 1000000000)"
        );
        assert_eq!(
            err(&ok.replace("Frames: 1", "Frames: 1000")),
            "line 25: file ends after 1 frames, but `Frames: 1000` was declared"
        );
        assert_eq!(
            err(&ok.replace("Frames: 1", "Frames: 1000000000")),
            "line 22: more than 120000 frames (input budget)"
        );
        assert_eq!(
            err(&ok.replace("Frame Time: 0.5", "Frame Time: 1e-30")),
            "line 23: frame time 1e-30 s is outside 0.0001–60 s (input budget)"
        );
        assert_eq!(
            err(&ok.replace("Frames: 1", "Frames: 0")),
            "line 24: more frame lines than the 0 declared by `Frames:`"
        );
        assert_eq!(
            err(&ok.replace("Frame Time: 0.5", "Frame Time: -0.5")),
            "line 23: frame time must be positive, found -0.5"
        );
        assert_eq!(
            err(&ok.replace("CHANNELS 3 Zrotation", "CHANNELS 7 Zrotation")),
            "line 9: CHANNELS 7: at most 6 are allowed"
        );
        assert_eq!(err(&ok.replace("MOTION", "")), "line 22: expected `ROOT` or `MOTION`, found `Frames:`");
        assert_eq!(err(&ok.replace("HIERARCHY", "")), "line 2: expected `HIERARCHY`, found `ROOT`");
        assert_eq!(err(""), "input is empty");
        assert_eq!(
            parse(b"HIERARCHY\n\xff\xfe", &ImportOptions::default()).unwrap_err(),
            BvhError::NotText { line: 2 }
        );
    }
}
