//! Scenario files: a scripted table-top scene (objects resting on the table, a hand
//! moving through keyframes, optionally carrying an object) and its authored
//! expectations. The format is the one of DESIGN.md; parsing goes raw TOML (with
//! spans) → validated [`Scenario`], so every error names its key and its line.

use crate::head::HeadPose;
use crate::memory::event::EventKind;
use crate::units::{Meters, Rgb8, Seconds, TablePoint};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::Path;
use std::str::FromStr;
use toml::Spanned;

/// Longest scenario accepted, seconds: longer scripts are almost surely a typo.
pub const MAX_DURATION_S: f64 = 3600.0;
/// Highest frame rate accepted, frames a second.
pub const MAX_FPS: f64 = 240.0;
/// Largest object accepted (diameter or edge), metres: bigger things are not table-top objects.
pub const MAX_OBJECT_SIZE_M: f64 = 0.30;
/// Most objects in one scenario: the class masks give each object one byte value.
pub const MAX_OBJECTS: usize = 64;
/// Shortest fingertip-to-wrist distance, metres: a real hand is longer than this.
pub const MIN_HAND_LENGTH_M: f64 = 0.08;
/// How far from the fingertip a grabbed object's centre may be, metres: a hand
/// cannot hold what it does not reach.
pub const MAX_GRAB_REACH_M: f64 = 0.12;

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Io {
        /// The path that was tried.
        path: String,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The text is not TOML of the scenario's form (also: unknown keys, wrong types).
    #[error("{origin}:{line}: {message}")]
    Syntax {
        /// File name (or another label for the text).
        origin: String,
        /// 1-based line of the problem.
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A value that is well-formed but wrong for a scene.
    #[error("{origin}:{line}: {key}: {problem}")]
    Invalid {
        /// File name (or another label for the text).
        origin: String,
        /// 1-based line of the offending value.
        line: usize,
        /// The key, with its table and index (`hand[2].tip`).
        key: String,
        /// What is wrong and what is expected.
        problem: String,
    },
}

impl ScenarioError {
    /// The 1-based line the error points at, if it has one.
    pub fn line(&self) -> Option<usize> {
        match self {
            ScenarioError::Io { .. } => None,
            ScenarioError::Syntax { line, .. } | ScenarioError::Invalid { line, .. } => Some(*line),
        }
    }
}

/// The solid shapes the synthetic world can draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolidShape {
    /// A sphere of diameter `size_m`.
    Ball,
    /// An axis-aligned cube of edge `size_m`.
    Box,
    /// An upright cylinder, diameter and height both `size_m`.
    Cylinder,
}

impl SolidShape {
    /// The shape's name in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            SolidShape::Ball => "ball",
            SolidShape::Box => "box",
            SolidShape::Cylinder => "cylinder",
        }
    }
}

impl FromStr for SolidShape {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ball" => Ok(SolidShape::Ball),
            "box" => Ok(SolidShape::Box),
            "cylinder" => Ok(SolidShape::Cylinder),
            other => Err(format!(
                "unknown shape '{other}' (expected ball, box or cylinder)"
            )),
        }
    }
}

/// One object of the scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneObject {
    /// Ground-truth label (evaluation only; the pipeline never sees it).
    pub name: String,
    /// What it looks like.
    pub shape: SolidShape,
    /// Its surface colour, sRGB.
    pub color: Rgb8,
    /// Diameter or edge.
    pub size: Meters,
    /// Its centre when it rests where the file puts it.
    pub rest: TablePoint,
}

impl SceneObject {
    /// Radius of the sphere that stands for it (half its size), as the event
    /// definitions use it.
    pub fn radius(&self) -> Meters {
        self.size / 2.0
    }

    /// Height of its centre above the table when it rests on it.
    pub fn rest_height(&self) -> Meters {
        // Every shape is as tall as it is wide, so the centre sits at half the size.
        self.size / 2.0
    }
}

/// One head keyframe (`[[head]]`): the pan and tilt about the neck at a time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HeadKeyframe {
    /// When, since the scenario's start.
    pub t: Seconds,
    pub pose: HeadPose,
}

/// One hand keyframe.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HandKeyframe {
    /// When, since the scenario's start.
    pub t: Seconds,
    /// The index fingertip, table frame.
    pub tip: TablePoint,
    /// The wrist, table frame; the forearm runs from here out of view.
    pub wrist: TablePoint,
    /// `None`: keep holding what was held; `Some(i)`: grab object `i`; `Some` of
    /// nothing is written as [`Grip::Release`].
    pub grip: Grip,
}

/// What a keyframe says about the hand's grip.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Grip {
    /// `holding` absent: the grip stays as it was.
    Unchanged,
    /// `holding = ""`: let go of whatever is held.
    Release,
    /// `holding = "name"`: from here on the object (by index) moves with the hand.
    Hold(usize),
}

/// One authored expectation (`[[expect]]`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Expectation {
    /// When the event's condition first holds.
    pub t: Seconds,
    /// The event kind.
    pub kind: EventKind,
    /// The object it involves, by index into [`Scenario::objects`] (none for hand-only events).
    pub object: Option<usize>,
    /// 1-based line of the entry in its file, so a failing check can point at it.
    pub line: usize,
}

/// The hand's pose at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HandPose {
    /// The index fingertip.
    pub tip: TablePoint,
    /// The wrist.
    pub wrist: TablePoint,
}

impl HandPose {
    /// Unit vector from the wrist towards the fingertip (the pointing direction).
    pub fn direction(&self) -> Vector3<f64> {
        (self.tip.to_na() - self.wrist.to_na()).normalize()
    }
}

/// Where one object is at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ObjectPlacement {
    /// Its centre, table frame.
    pub centre: TablePoint,
    /// The hand that carries it, if one does.
    pub held_by: Option<HandSlot>,
}

/// The whole scene at one instant: the 3-D ground truth of a frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneState {
    /// Scenario time.
    pub t: Seconds,
    /// The hand, when it is in the scene.
    pub hand: Option<HandPose>,
    /// The second hand (`[[second_hand]]`), when it is in the scene.
    pub second_hand: Option<HandPose>,
    /// Every object, in the order of [`Scenario::objects`].
    pub objects: Vec<ObjectPlacement>,
    /// The head's scripted pose (`[[head]]`); `None` when the scenario moves no head
    /// (the rig stays at the config's pose).
    pub head: Option<HeadPose>,
    /// The human's head (`[human]`), while they are at the table.
    pub human: Option<TablePoint>,
    /// The calibration board, while one is held in the scene (`[[board_view]]` with `at_s`).
    pub board: Option<super::lens_rig::BoardView>,
}

impl SceneState {
    /// Every hand in the scene, first hand first.
    pub fn hands(&self) -> impl Iterator<Item = &HandPose> {
        self.hand.iter().chain(self.second_hand.iter())
    }
}

/// Which of the scenario's hands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HandSlot {
    /// `[[hand]]`.
    First,
    /// `[[second_hand]]`.
    Second,
}

/// A span of time over which an object rests, rides with a hand, or slides along the
/// table (pushed).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Resting {
        from: f64,
        centre: TablePoint,
    },
    Held {
        from: f64,
        hand: HandSlot,
        offset: Vector3<f64>,
    },
    Sliding {
        from: f64,
        until: f64,
        start: TablePoint,
        end: TablePoint,
    },
}

impl Phase {
    fn from(&self) -> f64 {
        match *self {
            Phase::Resting { from, .. }
            | Phase::Held { from, .. }
            | Phase::Sliding { from, .. } => from,
        }
    }

    /// Where an object in this phase is at `t`, given the hands' poses; `None` when
    /// it rides with a hand that is not in the scene.
    fn centre_at(
        &self,
        t: f64,
        first: Option<HandPose>,
        second: Option<HandPose>,
    ) -> Option<TablePoint> {
        match *self {
            Phase::Resting { centre, .. } => Some(centre),
            Phase::Held { hand, offset, .. } => {
                let pose = match hand {
                    HandSlot::First => first,
                    HandSlot::Second => second,
                }?;
                Some(TablePoint::from_na(pose.tip.to_na() + offset))
            }
            Phase::Sliding {
                from,
                until,
                start,
                end,
            } => {
                let w = ((t - from) / (until - from)).clamp(0.0, 1.0);
                Some(TablePoint::from_na(
                    start.to_na() + (end.to_na() - start.to_na()) * w,
                ))
            }
        }
    }
}

/// One scripted push (`[[slide]]`): an object slides along the table in a straight
/// line at constant speed, from where it rests at `from` to `to` at `until`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Slide {
    /// The object, by index into [`Scenario::objects`].
    pub object: usize,
    /// When the slide starts.
    pub from: Seconds,
    /// When it ends.
    pub until: Seconds,
    /// Where it ends, on the table (x, y).
    pub to: [f64; 2],
}

/// The table cloths the synthetic world can lay.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cloth {
    /// The default navy cloth (what the shipped colour models were trained on).
    #[default]
    Navy,
    /// A mid-grey cloth.
    Grey,
    /// A dark green cloth.
    DarkGreen,
}

impl Cloth {
    /// Its name in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Cloth::Navy => "navy",
            Cloth::Grey => "grey",
            Cloth::DarkGreen => "dark_green",
        }
    }

    /// Its colour, sRGB.
    pub fn colour(self) -> Rgb8 {
        match self {
            Cloth::Navy => Rgb8::new(0x22, 0x2e, 0x58),
            Cloth::Grey => Rgb8::new(0x6a, 0x6a, 0x6a),
            Cloth::DarkGreen => Rgb8::new(0x1f, 0x45, 0x2a),
        }
    }
}

/// Colour temperature of the default light, kelvin: the lamp every model was trained under.
pub const NEUTRAL_TEMPERATURE_K: f64 = 6500.0;
/// Accepted light levels (1 = the default light).
pub const LIGHT_LEVEL_RANGE: (f64, f64) = (0.2, 3.0);
/// Accepted colour temperatures, kelvin.
pub const TEMPERATURE_RANGE_K: (f64, f64) = (2000.0, 12000.0);
/// Largest drift of the light level over an episode, as a share of the level.
pub const MAX_LIGHT_DRIFT: f64 = 0.8;
/// Longest exposure accepted for motion blur, seconds.
pub const MAX_EXPOSURE_S: f64 = 0.1;

/// `[conditions]`: how the episode is lit and seen. Every default leaves the world as
/// it looks without the table (the conditions the colour models were trained under).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Conditions {
    /// Light level, a multiple of the default light.
    pub light: f64,
    /// Colour temperature of the light, kelvin.
    pub temperature_k: f64,
    /// Change of the light level from the episode's start to its end, a share of the
    /// level (−0.3: 30 % darker at the end), linear in time.
    pub drift: f64,
    /// Per-channel (R, G, B) tinge of the left camera, on top of its configured gains.
    pub left_tinge: [f64; 3],
    /// Per-channel (R, G, B) tinge of the right camera, on top of its configured gains.
    pub right_tinge: [f64; 3],
    /// Sensor noise, 8-bit levels; unset: the configured `noise_sigma`.
    pub noise_sigma: Option<f64>,
    /// Exposure time, seconds: each frame averages the scene over this long before its
    /// capture time (motion blur); 0 = a sharp frame.
    pub exposure_s: f64,
    /// The table cloth.
    pub cloth: Cloth,
}

impl Default for Conditions {
    fn default() -> Self {
        Self {
            light: 1.0,
            temperature_k: NEUTRAL_TEMPERATURE_K,
            drift: 0.0,
            left_tinge: [1.0; 3],
            right_tinge: [1.0; 3],
            noise_sigma: None,
            exposure_s: 0.0,
            cloth: Cloth::Navy,
        }
    }
}

impl Conditions {
    /// What is wrong with these conditions, naming the key, if anything.
    fn problem(&self) -> Option<(&'static str, String)> {
        let within = |v: f64, (lo, hi): (f64, f64)| v.is_finite() && (lo..=hi).contains(&v);
        if !within(self.light, LIGHT_LEVEL_RANGE) {
            return Some((
                "light",
                format!(
                    "{} is not a light level between {} and {}",
                    self.light, LIGHT_LEVEL_RANGE.0, LIGHT_LEVEL_RANGE.1
                ),
            ));
        }
        if !within(self.temperature_k, TEMPERATURE_RANGE_K) {
            return Some((
                "temperature_k",
                format!(
                    "{} K is not between {} and {} K",
                    self.temperature_k, TEMPERATURE_RANGE_K.0, TEMPERATURE_RANGE_K.1
                ),
            ));
        }
        if !within(self.drift, (-MAX_LIGHT_DRIFT, MAX_LIGHT_DRIFT)) {
            return Some((
                "drift",
                format!(
                    "{} is not between −{MAX_LIGHT_DRIFT} and {MAX_LIGHT_DRIFT}",
                    self.drift
                ),
            ));
        }
        for (key, tinge) in [
            ("left_tinge", self.left_tinge),
            ("right_tinge", self.right_tinge),
        ] {
            if !tinge.iter().all(|&g| within(g, (0.0, super::MAX_GAIN))) {
                return Some((
                    key,
                    format!(
                        "{tinge:?}: each channel must be between 0 and {}",
                        super::MAX_GAIN
                    ),
                ));
            }
        }
        if let Some(sigma) = self.noise_sigma
            && !within(sigma, (0.0, super::MAX_NOISE_SIGMA))
        {
            return Some((
                "noise_sigma",
                format!("{sigma} is not between 0 and {}", super::MAX_NOISE_SIGMA),
            ));
        }
        if !within(self.exposure_s, (0.0, MAX_EXPOSURE_S)) {
            return Some((
                "exposure_s",
                format!(
                    "{} s is not between 0 and {MAX_EXPOSURE_S} s",
                    self.exposure_s
                ),
            ));
        }
        None
    }

    /// Per channel, how the light at scenario time `t` (of an episode `duration` long)
    /// compares with the default light: level, drift and colour temperature.
    pub fn illumination(&self, t: Seconds, duration: Seconds) -> [f64; 3] {
        let progress = if duration.0 > 0.0 {
            (t.0 / duration.0).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let level = self.light * (1.0 + self.drift * progress);
        let white = planckian_white(self.temperature_k);
        let neutral = planckian_white(NEUTRAL_TEMPERATURE_K);
        std::array::from_fn(|c| level * white[c] / neutral[c])
    }
}

/// The colour of a black body at `kelvin`, sRGB shares 0..1 (Tanner Helland's fit of
/// the Planckian locus, good to a few per cent between 1000 and 40000 K).
fn planckian_white(kelvin: f64) -> [f64; 3] {
    let t = kelvin / 100.0;
    let red = if t <= 66.0 {
        255.0
    } else {
        329.698_727_446 * (t - 60.0).powf(-0.133_204_759_2)
    };
    let green = if t <= 66.0 {
        99.470_802_586_1 * t.ln() - 161.119_568_166_1
    } else {
        288.122_169_528_3 * (t - 60.0).powf(-0.075_514_849_2)
    };
    let blue = if t >= 66.0 {
        255.0
    } else if t <= 19.0 {
        0.0
    } else {
        138.517_731_223_1 * (t - 10.0).ln() - 305.044_792_730_7
    };
    [red, green, blue].map(|v| (v / 255.0).clamp(0.01, 1.0))
}

/// A validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The scenario's name.
    pub name: String,
    /// Where it came from (file name), for messages.
    pub origin: String,
    /// How long it plays.
    pub duration: Seconds,
    /// Frames a second of the synthetic cameras.
    pub fps: f64,
    /// Seed of every random stream (texture, sensor noise).
    pub seed: u64,
    /// The objects.
    pub objects: Vec<SceneObject>,
    /// Hand keyframes, strictly increasing in time.
    pub hand: Vec<HandKeyframe>,
    /// The second hand's keyframes (`[[second_hand]]`), strictly increasing in time.
    pub second_hand: Vec<HandKeyframe>,
    /// Objects pushed along the table.
    pub slides: Vec<Slide>,
    /// Head keyframes (`[[head]]`), strictly increasing in time.
    pub head: Vec<HeadKeyframe>,
    /// The human across the table (`[human]`), if one is there.
    pub human: Option<ScenarioHuman>,
    /// Light, cameras and cloth.
    pub conditions: Conditions,
    /// Free-form labels (`[labels]`): what the episode shows, for breakdowns.
    pub labels: std::collections::BTreeMap<String, String>,
    /// Authored expectations.
    pub expect: Vec<Expectation>,
    /// The world's real cameras (`[lens]`); `None`: the ideal rig of `[rig]`.
    pub lens: Option<super::lens_rig::LensRig>,
    /// The calibration board (`[board]`) and where it is for each view pair
    /// (`[[board_view]]`), for `ripley calibrate` on rendered views.
    pub board: Option<crate::calibration::Board>,
    pub board_views: Vec<super::lens_rig::BoardView>,
    /// Per object, its phases in time order (the first rests from −∞).
    phases: Vec<Vec<Phase>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Spanned<String>,
    duration_s: Spanned<f64>,
    fps: Spanned<f64>,
    seed: Spanned<u64>,
    #[serde(default)]
    objects: Vec<RawObject>,
    #[serde(default)]
    hand: Vec<RawKeyframe>,
    #[serde(default)]
    second_hand: Vec<RawKeyframe>,
    #[serde(default)]
    slide: Vec<RawSlide>,
    #[serde(default)]
    head: Vec<RawHeadKeyframe>,
    #[serde(default)]
    human: Option<Spanned<RawHuman>>,
    #[serde(default)]
    conditions: Option<Spanned<Conditions>>,
    #[serde(default)]
    labels: std::collections::BTreeMap<String, String>,
    #[serde(default)]
    expect: Vec<RawExpect>,
    #[serde(default)]
    lens: Option<Spanned<super::lens_rig::LensRig>>,
    #[serde(default)]
    board: Option<Spanned<crate::calibration::Board>>,
    #[serde(default)]
    board_view: Vec<super::lens_rig::BoardView>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSlide {
    object: Spanned<String>,
    from_s: Spanned<f64>,
    until_s: Spanned<f64>,
    to: Spanned<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    name: Spanned<String>,
    shape: Spanned<String>,
    color: Spanned<String>,
    size_m: Spanned<f64>,
    at: Spanned<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKeyframe {
    t: Spanned<f64>,
    tip: Spanned<[f64; 3]>,
    wrist: Spanned<[f64; 3]>,
    #[serde(default)]
    holding: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeadKeyframe {
    t: Spanned<f64>,
    #[serde(default)]
    pan_deg: Option<Spanned<f64>>,
    #[serde(default)]
    tilt_deg: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHuman {
    head: [f64; 3],
    #[serde(default)]
    from_s: Option<f64>,
    #[serde(default)]
    until_s: Option<f64>,
}

/// The human across the table (`[human]`): a head at a fixed place, drawn as a flat
/// portrait facing the robot (`assets/portrait/`), from `from_s` until `until_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioHuman {
    /// The point between the eyes, table frame.
    pub head: TablePoint,
    /// When they sit down.
    pub from: Seconds,
    /// When they leave.
    pub until: Seconds,
}

/// How far beyond the table's far edge a human's head may be, metres: a head must be
/// where both eyes can be turned to it.
const HUMAN_REACH_M: f64 = 2.0;

fn parse_human(
    at: &Locator,
    raw: Option<&Spanned<RawHuman>>,
    duration: f64,
) -> Result<Option<ScenarioHuman>, ScenarioError> {
    let Some(raw) = raw else { return Ok(None) };
    let span = raw.span();
    let h = raw.get_ref();
    if !h
        .head
        .iter()
        .all(|v| v.is_finite() && v.abs() <= HUMAN_REACH_M)
        || h.head[2] <= 0.0
    {
        return Err(at.invalid(
            &span,
            "human.head".into(),
            format!("must be a point above the table within {HUMAN_REACH_M} m of its centre"),
        ));
    }
    let from = h.from_s.unwrap_or(0.0);
    let until = h.until_s.unwrap_or(duration);
    if !(from.is_finite() && until.is_finite() && 0.0 <= from && from < until) {
        return Err(at.invalid(
            &span,
            "human.from_s".into(),
            "from_s must be ≥ 0 and before until_s".into(),
        ));
    }
    Ok(Some(ScenarioHuman {
        head: TablePoint::new(h.head[0], h.head[1], h.head[2]),
        from: Seconds(from),
        until: Seconds(until),
    }))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExpect {
    t: Spanned<f64>,
    kind: Spanned<String>,
    #[serde(default)]
    object: Option<Spanned<String>>,
}

/// Turns byte offsets into 1-based lines and builds errors that carry them.
struct Locator<'a> {
    text: &'a str,
    origin: &'a str,
}

impl Locator<'_> {
    fn line(&self, span: &Range<usize>) -> usize {
        let end = span.start.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn invalid(&self, span: &Range<usize>, key: String, problem: String) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.to_string(),
            line: self.line(span),
            key,
            problem,
        }
    }
}

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let origin = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        Scenario::parse(&text, &origin)
    }

    /// Parses and validates scenario text; `origin_name` labels its errors.
    pub fn parse(text: &str, origin_name: &str) -> Result<Scenario, ScenarioError> {
        let at = Locator {
            text,
            origin: origin_name,
        };
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError::Syntax {
            origin: origin_name.to_string(),
            line: e.span().map(|s| at.line(&s)).unwrap_or(1),
            message: e.message().trim().to_string(),
        })?;

        if raw.name.get_ref().trim().is_empty() {
            return Err(at.invalid(&raw.name.span(), "name".into(), "must not be empty".into()));
        }
        let duration = *raw.duration_s.get_ref();
        if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION_S) {
            return Err(at.invalid(
                &raw.duration_s.span(),
                "duration_s".into(),
                format!("{duration} is not between 0 and {MAX_DURATION_S} seconds"),
            ));
        }
        let fps = *raw.fps.get_ref();
        if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
            return Err(at.invalid(
                &raw.fps.span(),
                "fps".into(),
                format!("{fps} is not between 0 and {MAX_FPS} frames a second"),
            ));
        }

        let objects = parse_objects(&at, &raw.objects)?;
        let hand = parse_hand(&at, &raw.hand, "hand", &objects, duration)?;
        let second_hand = parse_hand(&at, &raw.second_hand, "second_hand", &objects, duration)?;
        let slides = parse_slides(&at, &raw.slide, &objects, duration)?;
        let head = parse_head(&at, &raw.head, duration)?;
        let human = parse_human(&at, raw.human.as_ref(), duration)?;
        let conditions = match raw.conditions {
            Some(c) => {
                if let Some((key, problem)) = c.get_ref().problem() {
                    return Err(at.invalid(&c.span(), format!("conditions.{key}"), problem));
                }
                c.into_inner()
            }
            None => Conditions::default(),
        };
        let expect = parse_expect(&at, &raw.expect, &objects, duration)?;
        let lens = match raw.lens {
            Some(l) => {
                if let Some((key, problem)) = l.get_ref().problem() {
                    return Err(at.invalid(&l.span(), key, problem));
                }
                Some(l.into_inner())
            }
            None => None,
        };
        let board = match raw.board {
            Some(b) => {
                if let Err(e) = b.get_ref().validate("board") {
                    return Err(at.invalid(&b.span(), "board".into(), e.to_string()));
                }
                Some(b.into_inner())
            }
            None => None,
        };
        if board.is_none() && !raw.board_view.is_empty() {
            return Err(at.invalid(
                &(0..0),
                "board_view".into(),
                "board views need a [board]".into(),
            ));
        }
        if let Some((key, problem)) = raw.board_view.iter().find_map(|v| v.problem()) {
            return Err(at.invalid(&(0..0), key, problem));
        }

        let mut scenario = Scenario {
            name: raw.name.into_inner(),
            origin: origin_name.to_string(),
            duration: Seconds(duration),
            fps,
            seed: raw.seed.into_inner(),
            objects,
            hand,
            second_hand,
            slides,
            head,
            human,
            conditions,
            labels: raw.labels,
            expect,
            lens,
            board,
            board_views: raw.board_view,
            phases: Vec::new(),
        };
        scenario.phases = build_phases(&scenario, &at, [&raw.hand, &raw.second_hand], &raw.slide)?;
        Ok(scenario)
    }

    /// The rig the world is seen through: `ideal` (`[rig]`'s) with the scenario's
    /// `[lens]`, if it has one.
    pub fn world_rig(&self, ideal: &crate::geometry::Rig) -> crate::geometry::Rig {
        match &self.lens {
            Some(lens) => lens.rig(ideal, &self.name),
            None => ideal.clone(),
        }
    }

    /// How many frames the cameras deliver: one at t = 0 and one every 1/fps up to the end.
    pub fn frame_count(&self) -> u64 {
        // A tiny tolerance so that 12 s at 15 fps gives frame 180 at exactly 12 s.
        const ROUNDING_SLACK: f64 = 1e-9;
        (self.duration.0 * self.fps + ROUNDING_SLACK).floor() as u64 + 1
    }

    /// Scenario time of frame `index`.
    pub fn frame_time(&self, index: u64) -> Seconds {
        Seconds(index as f64 / self.fps)
    }

    /// The hand's pose at `t`: keyframes linearly interpolated, no hand before the
    /// first keyframe or after the last.
    pub fn hand_at(&self, t: Seconds) -> Option<HandPose> {
        pose_at(&self.hand, t)
    }

    /// The second hand's pose at `t`, as [`Scenario::hand_at`].
    pub fn second_hand_at(&self, t: Seconds) -> Option<HandPose> {
        pose_at(&self.second_hand, t)
    }

    /// The head's scripted pose at `t`: keyframes linearly interpolated, the first one
    /// held before it and the last one after it; `None` when there are none.
    pub fn head_at(&self, t: Seconds) -> Option<HeadPose> {
        let first = self.head.first()?;
        let after = self.head.partition_point(|k| k.t.0 <= t.0);
        if after == 0 {
            return Some(first.pose);
        }
        let a = &self.head[after - 1];
        Some(match self.head.get(after) {
            Some(b) => a.pose.lerp(&b.pose, (t.0 - a.t.0) / (b.t.0 - a.t.0)),
            None => a.pose,
        })
    }

    /// The keyframes of one hand.
    pub fn keyframes(&self, hand: HandSlot) -> &[HandKeyframe] {
        match hand {
            HandSlot::First => &self.hand,
            HandSlot::Second => &self.second_hand,
        }
    }

    /// Where object `index` is at `t`, and whether it is held.
    pub fn object_at(&self, index: usize, t: Seconds) -> Option<ObjectPlacement> {
        let object = self.objects.get(index)?;
        let phases = self.phases.get(index)?;
        Some(placement(
            object,
            phases,
            t,
            self.hand_at(t),
            self.second_hand_at(t),
        ))
    }

    /// The scene at `t`: the hand and every object.
    pub fn state_at(&self, t: Seconds) -> SceneState {
        let hand = self.hand_at(t);
        let second_hand = self.second_hand_at(t);
        let objects = self
            .objects
            .iter()
            .zip(&self.phases)
            .map(|(object, phases)| placement(object, phases, t, hand, second_hand))
            .collect();
        SceneState {
            t,
            hand,
            second_hand,
            objects,
            head: self.head_at(t),
            human: self
                .human
                .filter(|h| h.from.0 <= t.0 && t.0 < h.until.0)
                .map(|h| h.head),
            board: self.board_views.iter().find(|v| v.held_at(t.0)).copied(),
        }
    }

    /// The index of the object with this name.
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }
}

/// One hand's pose at `t` from its keyframes, linearly interpolated; none before the
/// first keyframe or after the last.
fn pose_at(keys: &[HandKeyframe], t: Seconds) -> Option<HandPose> {
    let first = keys.first()?;
    let last = keys.last()?;
    if t.0 < first.t.0 || t.0 > last.t.0 {
        return None;
    }
    let next = keys.partition_point(|k| k.t.0 <= t.0);
    let (a, b) = match (
        next.checked_sub(1).and_then(|i| keys.get(i)),
        keys.get(next),
    ) {
        (Some(a), Some(b)) => (a, b),
        (Some(a), None) => (a, a),
        _ => (first, first),
    };
    let span = b.t.0 - a.t.0;
    let w = if span > 0.0 {
        (t.0 - a.t.0) / span
    } else {
        0.0
    };
    let lerp =
        |p: TablePoint, q: TablePoint| TablePoint::from_na(p.to_na() + (q.to_na() - p.to_na()) * w);
    Some(HandPose {
        tip: lerp(a.tip, b.tip),
        wrist: lerp(a.wrist, b.wrist),
    })
}

fn placement(
    object: &SceneObject,
    phases: &[Phase],
    t: Seconds,
    first: Option<HandPose>,
    second: Option<HandPose>,
) -> ObjectPlacement {
    let current = phases.iter().rev().find(|p| p.from() <= t.0);
    match current.and_then(|p| Some((p, p.centre_at(t.0, first, second)?))) {
        Some((phase, centre)) => ObjectPlacement {
            centre,
            held_by: match phase {
                Phase::Held { hand, .. } => Some(*hand),
                _ => None,
            },
        },
        // Before its first phase, or held by a hand that has gone: where it first rested.
        None => ObjectPlacement {
            centre: object.rest,
            held_by: None,
        },
    }
}

fn parse_objects(at: &Locator, raw: &[RawObject]) -> Result<Vec<SceneObject>, ScenarioError> {
    if raw.len() > MAX_OBJECTS {
        let span = raw.get(MAX_OBJECTS).map(|o| o.name.span()).unwrap_or(0..0);
        return Err(at.invalid(
            &span,
            "objects".into(),
            format!("{} objects, at most {MAX_OBJECTS} are supported", raw.len()),
        ));
    }
    let mut objects: Vec<SceneObject> = Vec::with_capacity(raw.len());
    for (i, o) in raw.iter().enumerate() {
        let key = |field: &str| format!("objects[{i}].{field}");
        let name = o.name.get_ref().trim();
        if name.is_empty() {
            return Err(at.invalid(&o.name.span(), key("name"), "must not be empty".into()));
        }
        if objects.iter().any(|p| p.name == name) {
            return Err(at.invalid(
                &o.name.span(),
                key("name"),
                format!("'{name}' names two objects; names must be unique"),
            ));
        }
        let shape = o
            .shape
            .get_ref()
            .parse::<SolidShape>()
            .map_err(|problem| at.invalid(&o.shape.span(), key("shape"), problem))?;
        let color = Rgb8::from_hex(o.color.get_ref()).ok_or_else(|| {
            at.invalid(
                &o.color.span(),
                key("color"),
                format!(
                    "'{}' is not a colour of the form #rrggbb",
                    o.color.get_ref()
                ),
            )
        })?;
        let size = *o.size_m.get_ref();
        if !(size.is_finite() && size > 0.0 && size <= MAX_OBJECT_SIZE_M) {
            return Err(at.invalid(
                &o.size_m.span(),
                key("size_m"),
                format!("{size} is not a size between 0 and {MAX_OBJECT_SIZE_M} metres"),
            ));
        }
        let [x, y] = *o.at.get_ref();
        if !all_finite(&[x, y]) {
            return Err(at.invalid(&o.at.span(), key("at"), "must be finite numbers".into()));
        }
        let object = SceneObject {
            name: name.to_string(),
            shape,
            color,
            size: Meters(size),
            rest: TablePoint::new(x, y, size / 2.0),
        };
        if let Some(other) = objects.iter().find(|p| footprints_overlap(p, &object)) {
            return Err(at.invalid(
                &o.at.span(),
                key("at"),
                format!(
                    "'{}' at ({x}, {y}) overlaps '{}' at ({}, {})",
                    object.name, other.name, other.rest.x, other.rest.y
                ),
            ));
        }
        objects.push(object);
    }
    Ok(objects)
}

/// Whether two objects resting on the table would overlap: boxes are squares, balls
/// and cylinders discs in the table plane.
fn footprints_overlap(a: &SceneObject, b: &SceneObject) -> bool {
    let (ha, hb) = (a.radius().0, b.radius().0);
    let (dx, dy) = ((a.rest.x - b.rest.x).abs(), (a.rest.y - b.rest.y).abs());
    match (a.shape == SolidShape::Box, b.shape == SolidShape::Box) {
        (true, true) => dx < ha + hb && dy < ha + hb,
        (false, false) => dx.hypot(dy) < ha + hb,
        (square_is_a, _) => {
            // Disc against square: distance from the disc's centre to the square.
            let (half, radius) = if square_is_a { (ha, hb) } else { (hb, ha) };
            (dx - half).max(0.0).hypot((dy - half).max(0.0)) < radius
        }
    }
}

/// A keyframe's time: within the scenario and after the keyframe before it.
fn keyframe_time(
    at: &Locator,
    t: &Spanned<f64>,
    key: String,
    previous: Option<f64>,
    duration: f64,
) -> Result<f64, ScenarioError> {
    let value = *t.get_ref();
    if !(value.is_finite() && (0.0..=duration).contains(&value)) {
        return Err(at.invalid(
            &t.span(),
            key,
            format!("{value} is outside the scenario (0 to {duration} s)"),
        ));
    }
    if let Some(prev) = previous
        && value <= prev
    {
        return Err(at.invalid(
            &t.span(),
            key,
            format!("keyframes out of order: {value} s does not come after the previous {prev} s"),
        ));
    }
    Ok(value)
}

fn parse_head(
    at: &Locator,
    raw: &[RawHeadKeyframe],
    duration: f64,
) -> Result<Vec<HeadKeyframe>, ScenarioError> {
    let mut keys: Vec<HeadKeyframe> = Vec::with_capacity(raw.len());
    for (i, k) in raw.iter().enumerate() {
        let key = |field: &str| format!("head[{i}].{field}");
        let t = keyframe_time(at, &k.t, key("t"), keys.last().map(|p| p.t.0), duration)?;
        let angle = |value: &Option<Spanned<f64>>| value.as_ref().map_or(0.0, |v| *v.get_ref());
        let pose = HeadPose::new(angle(&k.pan_deg), angle(&k.tilt_deg)).map_err(|problem| {
            let (field, span) = if problem.starts_with("pan") {
                ("pan_deg", k.pan_deg.as_ref().map(|v| v.span()))
            } else {
                ("tilt_deg", k.tilt_deg.as_ref().map(|v| v.span()))
            };
            at.invalid(&span.unwrap_or_else(|| k.t.span()), key(field), problem)
        })?;
        keys.push(HeadKeyframe {
            t: Seconds(t),
            pose,
        });
    }
    Ok(keys)
}

fn parse_hand(
    at: &Locator,
    raw: &[RawKeyframe],
    table: &str,
    objects: &[SceneObject],
    duration: f64,
) -> Result<Vec<HandKeyframe>, ScenarioError> {
    let mut keys: Vec<HandKeyframe> = Vec::with_capacity(raw.len());
    for (i, k) in raw.iter().enumerate() {
        let key = |field: &str| format!("{table}[{i}].{field}");
        let t = keyframe_time(at, &k.t, key("t"), keys.last().map(|p| p.t.0), duration)?;
        let point = |value: &Spanned<[f64; 3]>, field: &str| {
            let [x, y, z] = *value.get_ref();
            if !all_finite(&[x, y, z]) {
                return Err(at.invalid(&value.span(), key(field), "must be finite numbers".into()));
            }
            if z < 0.0 {
                return Err(at.invalid(
                    &value.span(),
                    key(field),
                    format!("z = {z} is under the table (z must be ≥ 0)"),
                ));
            }
            Ok(TablePoint::new(x, y, z))
        };
        let tip = point(&k.tip, "tip")?;
        let wrist = point(&k.wrist, "wrist")?;
        if tip.distance(wrist).0 < MIN_HAND_LENGTH_M {
            return Err(at.invalid(
                &k.wrist.span(),
                key("wrist"),
                format!(
                    "{:.3} m from the tip; a hand is at least {MIN_HAND_LENGTH_M} m long",
                    tip.distance(wrist).0
                ),
            ));
        }
        let grip = match &k.holding {
            None => Grip::Unchanged,
            Some(h) if h.get_ref().is_empty() => Grip::Release,
            Some(h) => Grip::Hold(object_by_name(at, h, objects, key("holding"))?),
        };
        keys.push(HandKeyframe {
            t: Seconds(t),
            tip,
            wrist,
            grip,
        });
    }
    Ok(keys)
}

fn object_by_name(
    at: &Locator,
    name: &Spanned<String>,
    objects: &[SceneObject],
    key: String,
) -> Result<usize, ScenarioError> {
    objects
        .iter()
        .position(|o| &o.name == name.get_ref())
        .ok_or_else(|| {
            let known: Vec<&str> = objects.iter().map(|o| o.name.as_str()).collect();
            at.invalid(
                &name.span(),
                key,
                format!(
                    "'{}' names no object (objects: {})",
                    name.get_ref(),
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ),
            )
        })
}

fn parse_slides(
    at: &Locator,
    raw: &[RawSlide],
    objects: &[SceneObject],
    duration: f64,
) -> Result<Vec<Slide>, ScenarioError> {
    raw.iter()
        .enumerate()
        .map(|(i, r)| {
            let key = |field: &str| format!("slide[{i}].{field}");
            let object = object_by_name(at, &r.object, objects, key("object"))?;
            let (from, until) = (*r.from_s.get_ref(), *r.until_s.get_ref());
            if !(from.is_finite() && (0.0..=duration).contains(&from)) {
                return Err(at.invalid(
                    &r.from_s.span(),
                    key("from_s"),
                    format!("{from} is outside the scenario (0 to {duration} s)"),
                ));
            }
            if !(until.is_finite() && until > from && until <= duration) {
                return Err(at.invalid(
                    &r.until_s.span(),
                    key("until_s"),
                    format!("{until} must come after from_s = {from} and within {duration} s"),
                ));
            }
            let to = *r.to.get_ref();
            if !all_finite(&to) {
                return Err(at.invalid(&r.to.span(), key("to"), "must be finite numbers".into()));
            }
            Ok(Slide {
                object,
                from: Seconds(from),
                until: Seconds(until),
                to,
            })
        })
        .collect()
}

fn parse_expect(
    at: &Locator,
    raw: &[RawExpect],
    objects: &[SceneObject],
    duration: f64,
) -> Result<Vec<Expectation>, ScenarioError> {
    raw.iter()
        .enumerate()
        .map(|(i, e)| {
            let key = |field: &str| format!("expect[{i}].{field}");
            let t = *e.t.get_ref();
            if !(t.is_finite() && (0.0..=duration).contains(&t)) {
                return Err(at.invalid(
                    &e.t.span(),
                    key("t"),
                    format!("{t} is outside the scenario (0 to {duration} s)"),
                ));
            }
            let kind = e
                .kind
                .get_ref()
                .parse::<EventKind>()
                .map_err(|problem| at.invalid(&e.kind.span(), key("kind"), problem))?;
            let object = match &e.object {
                Some(name) if !name.get_ref().is_empty() => {
                    Some(object_by_name(at, name, objects, key("object"))?)
                }
                _ => None,
            };
            Ok(Expectation {
                t: Seconds(t),
                kind,
                object,
                line: at.line(&e.t.span()),
            })
        })
        .collect()
}

/// One change of what an object does, in the order the phases are built.
enum Change<'a> {
    Grip {
        hand: HandSlot,
        index: usize,
        key: &'a HandKeyframe,
    },
    Slide {
        index: usize,
        slide: &'a Slide,
    },
}

impl Change<'_> {
    fn t(&self) -> f64 {
        match self {
            Change::Grip { key, .. } => key.t.0,
            Change::Slide { slide, .. } => slide.from.0,
        }
    }
}

/// Works out, per object, when it rests where, when it rides with a hand and when it
/// slides along the table.
fn build_phases(
    scenario: &Scenario,
    at: &Locator,
    raw_hands: [&[RawKeyframe]; 2],
    raw_slides: &[RawSlide],
) -> Result<Vec<Vec<Phase>>, ScenarioError> {
    let mut phases: Vec<Vec<Phase>> = scenario
        .objects
        .iter()
        .map(|o| {
            vec![Phase::Resting {
                from: f64::NEG_INFINITY,
                centre: o.rest,
            }]
        })
        .collect();
    let slots = [HandSlot::First, HandSlot::Second];
    let mut changes: Vec<Change> = Vec::new();
    for hand in slots {
        for (index, key) in scenario.keyframes(hand).iter().enumerate() {
            if key.grip != Grip::Unchanged {
                changes.push(Change::Grip { hand, index, key });
            }
        }
    }
    for (index, slide) in scenario.slides.iter().enumerate() {
        changes.push(Change::Slide { index, slide });
    }
    // Stable: at one instant, grips (first hand, then second) come before slides.
    changes.sort_by(|a, b| a.t().total_cmp(&b.t()));

    let mut held: [Option<usize>; 2] = [None, None];
    let slot_index = |hand: HandSlot| match hand {
        HandSlot::First => 0,
        HandSlot::Second => 1,
    };
    let release = |phases: &mut Vec<Vec<Phase>>, index: usize, key: &HandKeyframe| {
        if let (Some(object), Some(list)) = (scenario.objects.get(index), phases.get_mut(index)) {
            let offset = match list.last() {
                Some(Phase::Held { offset, .. }) => *offset,
                _ => Vector3::zeros(),
            };
            let c = key.tip.to_na() + offset;
            list.push(Phase::Resting {
                from: key.t.0,
                centre: TablePoint::new(c.x, c.y, object.rest_height().0),
            });
        }
    };
    for change in &changes {
        match *change {
            Change::Grip {
                hand,
                index: i,
                key,
            } => {
                let slot = slot_index(hand);
                let table = match hand {
                    HandSlot::First => "hand",
                    HandSlot::Second => "second_hand",
                };
                match key.grip {
                    Grip::Unchanged => {}
                    Grip::Release => {
                        if let Some(index) = held.get_mut(slot).and_then(Option::take) {
                            release(&mut phases, index, key);
                        }
                    }
                    Grip::Hold(index) if held.get(slot) == Some(&Some(index)) => {}
                    Grip::Hold(index) => {
                        let span = || {
                            raw_hands
                                .get(slot)
                                .and_then(|raw| raw.get(i))
                                .and_then(|r| r.holding.as_ref())
                                .map(|h| h.span())
                                .unwrap_or(0..0)
                        };
                        if held.contains(&Some(index)) {
                            return Err(at.invalid(
                                &span(),
                                format!("{table}[{i}].holding"),
                                "the other hand holds this object; it must let go first".into(),
                            ));
                        }
                        if let Some(previous) = held.get_mut(slot).and_then(Option::take) {
                            release(&mut phases, previous, key);
                        }
                        let centre = phases
                            .get(index)
                            .and_then(|list| list.last())
                            .and_then(|phase| phase.centre_at(key.t.0, None, None))
                            .map(|c| c.to_na())
                            .unwrap_or_else(|| key.tip.to_na());
                        let offset = centre - key.tip.to_na();
                        if offset.norm() > MAX_GRAB_REACH_M {
                            return Err(at.invalid(
                                &span(),
                                format!("{table}[{i}].holding"),
                                format!(
                                    "the object's centre is {:.3} m from the tip; a hand holds only \
                                     what is within {MAX_GRAB_REACH_M} m",
                                    offset.norm()
                                ),
                            ));
                        }
                        if let Some(list) = phases.get_mut(index) {
                            list.push(Phase::Held {
                                from: key.t.0,
                                hand,
                                offset,
                            });
                        }
                        if let Some(h) = held.get_mut(slot) {
                            *h = Some(index);
                        }
                    }
                }
            }
            Change::Slide { index: i, slide } => {
                let span = raw_slides.get(i).map(|r| r.from_s.span()).unwrap_or(0..0);
                let (Some(object), Some(list)) = (
                    scenario.objects.get(slide.object),
                    phases.get_mut(slide.object),
                ) else {
                    continue;
                };
                let start = match list.last() {
                    Some(Phase::Resting { centre, .. }) => *centre,
                    Some(Phase::Sliding { until, end, .. }) if *until <= slide.from.0 => *end,
                    _ => {
                        return Err(at.invalid(
                            &span,
                            format!("slide[{i}].from_s"),
                            format!(
                                "'{}' is held or already sliding at {} s; only an object resting \
                                 on the table slides",
                                object.name, slide.from.0
                            ),
                        ));
                    }
                };
                let end = TablePoint::new(slide.to[0], slide.to[1], object.rest_height().0);
                list.push(Phase::Sliding {
                    from: slide.from.0,
                    until: slide.until.0,
                    start,
                    end,
                });
            }
        }
    }
    // A hand leaves the scene after its last keyframe: what it still holds stays there.
    for hand in slots {
        if let (Some(index), Some(last)) = (
            held.get(slot_index(hand)).copied().flatten(),
            scenario.keyframes(hand).last(),
        ) {
            release(&mut phases, index, last);
        }
    }
    Ok(phases)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r##"
name = "test"
duration_s = 10.0
fps = 10.0
seed = 7

[[objects]]
name = "green"
shape = "ball"
color = "#2e9e4a"
size_m = 0.06
at = [0.10, 0.05]

[[objects]]
name = "red"
shape = "box"
color = "#c03030"
size_m = 0.05
at = [-0.10, 0.05]

[[hand]]
t = 1.0
tip = [0.10, 0.30, 0.10]
wrist = [0.10, 0.48, 0.15]

[[hand]]
t = 3.0
tip = [0.10, 0.06, 0.07]
wrist = [0.10, 0.24, 0.12]
holding = "green"

[[hand]]
t = 5.0
tip = [0.00, 0.06, 0.17]
wrist = [0.00, 0.24, 0.22]

[[hand]]
t = 7.0
tip = [0.00, 0.06, 0.07]
wrist = [0.00, 0.24, 0.12]
holding = ""

[[hand]]
t = 9.0
tip = [0.00, 0.30, 0.12]
wrist = [0.00, 0.48, 0.17]

[[expect]]
t = 3.0
kind = "pick_up"
object = "green"
"##;

    fn error_of(text: &str) -> ScenarioError {
        match Scenario::parse(text, "bad.toml") {
            Ok(_) => panic!("expected an error for:\n{text}"),
            Err(e) => e,
        }
    }

    fn line_of(text: &str, needle: &str) -> usize {
        let offset = text
            .find(needle)
            .unwrap_or_else(|| panic!("no '{needle}' in text"));
        text[..offset].matches('\n').count() + 1
    }

    /// Replaces the first occurrence of `from` and checks the error's key and line.
    fn assert_rejects(from: &str, to: &str, key: &str, problem_part: &str) {
        let text = GOOD.replacen(from, to, 1);
        assert_ne!(text, GOOD, "'{from}' not in the good scenario");
        let e = error_of(&text);
        let message = e.to_string();
        // The replacement sits where `from` was: the same line as in the good text.
        assert_eq!(e.line(), Some(line_of(GOOD, from)), "{message}");
        assert!(message.contains(key), "'{message}' does not name {key}");
        assert!(
            message.contains(problem_part),
            "'{message}' does not say '{problem_part}'"
        );
        assert!(message.starts_with("bad.toml:"), "{message}");
    }

    #[test]
    fn good_scenario_parses() {
        let s = Scenario::parse(GOOD, "good.toml").unwrap();
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.hand.len(), 5);
        assert_eq!(s.hand[1].grip, Grip::Hold(0));
        assert_eq!(s.hand[2].grip, Grip::Unchanged);
        assert_eq!(s.hand[3].grip, Grip::Release);
        assert_eq!(s.expect[0].kind, EventKind::PickUp);
        assert_eq!(s.expect[0].object, Some(0));
        assert_eq!(s.frame_count(), 101);
    }

    #[test]
    fn each_invalid_value_names_key_and_line() {
        assert_rejects(
            "shape = \"ball\"",
            "shape = \"cube\"",
            "objects[0].shape",
            "unknown shape",
        );
        assert_rejects(
            "holding = \"green\"",
            "holding = \"greem\"",
            "hand[1].holding",
            "names no object",
        );
        assert_rejects("t = 5.0", "t = 2.5", "hand[2].t", "out of order");
        assert_rejects(
            "tip = [0.00, 0.06, 0.17]",
            "tip = [0.00, 0.06, -0.01]",
            "hand[2].tip",
            "under the table",
        );
        assert_rejects(
            "color = \"#c03030\"",
            "color = \"#c0303\"",
            "objects[1].color",
            "#rrggbb",
        );
        assert_rejects(
            "size_m = 0.05",
            "size_m = 0.0",
            "objects[1].size_m",
            "not a size",
        );
        assert_rejects(
            "size_m = 0.05",
            "size_m = -0.02",
            "objects[1].size_m",
            "not a size",
        );
        assert_rejects(
            "at = [-0.10, 0.05]",
            "at = [0.12, 0.06]",
            "objects[1].at",
            "overlaps 'green'",
        );
        assert_rejects(
            "kind = \"pick_up\"",
            "kind = \"picked_up\"",
            "expect[0].kind",
            "unknown event kind",
        );
        assert_rejects(
            "object = \"green\"",
            "object = \"blue\"",
            "expect[0].object",
            "names no object",
        );
    }

    #[test]
    fn unknown_keys_and_syntax_errors_name_the_line() {
        let text = GOOD.replacen("size_m = 0.06", "size_m = 0.06\ncolour = \"red\"", 1);
        let e = error_of(&text);
        assert!(matches!(e, ScenarioError::Syntax { .. }), "{e}");
        assert!(e.to_string().contains("colour"), "{e}");
        assert_eq!(e.line(), Some(line_of(&text, "colour")), "{e}");

        let text = GOOD.replacen("fps = 10.0", "fps = \"fast\"", 1);
        let e = error_of(&text);
        assert_eq!(e.line(), Some(line_of(&text, "\"fast\"")), "{e}");
    }

    #[test]
    fn grabbing_out_of_reach_is_rejected() {
        let text = GOOD.replacen("holding = \"green\"", "holding = \"red\"", 1);
        let e = error_of(&text);
        assert!(e.to_string().contains("hand[1].holding"), "{e}");
        assert!(e.to_string().contains("within"), "{e}");
    }

    #[test]
    fn held_object_rides_with_the_tip_and_rests_where_released() {
        let s = Scenario::parse(GOOD, "good.toml").unwrap();
        let before = s.object_at(0, Seconds(2.0)).unwrap();
        assert!(before.held_by.is_none());
        assert_eq!(before.centre, TablePoint::new(0.10, 0.05, 0.03));
        // Offset at the grab: centre − tip = (0, −0.01, −0.04); at t = 5 the tip is (0, 0.06, 0.17).
        let carried = s.object_at(0, Seconds(5.0)).unwrap();
        assert_eq!(carried.held_by, Some(HandSlot::First));
        assert!(carried.centre.distance(TablePoint::new(0.0, 0.05, 0.13)).0 < 1e-9);
        let after = s.object_at(0, Seconds(8.0)).unwrap();
        assert!(after.held_by.is_none());
        assert!(after.centre.distance(TablePoint::new(0.0, 0.05, 0.03)).0 < 1e-9);
        // The other object never moves.
        assert_eq!(
            s.object_at(1, Seconds(5.0)).unwrap().centre,
            s.objects[1].rest
        );
    }

    #[test]
    fn hand_is_interpolated_and_absent_outside_its_keyframes() {
        let s = Scenario::parse(GOOD, "good.toml").unwrap();
        assert!(s.hand_at(Seconds(0.5)).is_none());
        assert!(s.hand_at(Seconds(9.5)).is_none());
        let mid = s.hand_at(Seconds(2.0)).unwrap();
        assert!(mid.tip.distance(TablePoint::new(0.10, 0.18, 0.085)).0 < 1e-9);
        let end = s.hand_at(Seconds(9.0)).unwrap();
        assert_eq!(end.tip, TablePoint::new(0.0, 0.30, 0.12));
    }

    const TWO_HANDS: &str = r##"
[[second_hand]]
t = 1.0
tip = [-0.25, 0.05, 0.05]
wrist = [-0.40, 0.08, 0.10]

[[second_hand]]
t = 2.0
tip = [-0.135, 0.05, 0.025]
wrist = [-0.285, 0.08, 0.075]
holding = "red"

[[second_hand]]
t = 3.0
tip = [-0.135, 0.05, 0.125]
wrist = [-0.285, 0.08, 0.175]

[[slide]]
object = "green"
from_s = 0.5
until_s = 1.5
to = [0.15, 0.05]
"##;

    #[test]
    fn head_keyframes_interpolate_hold_and_name_their_errors() {
        let head = "\n[[head]]\nt = 1.0\n\n[[head]]\nt = 3.0\npan_deg = 20.0\ntilt_deg = -4.0\n";
        let s = Scenario::parse(&format!("{GOOD}{head}"), "head.toml").unwrap();
        assert_eq!(s.head.len(), 2);
        assert_eq!(s.head_at(Seconds(0.0)), Some(HeadPose::default()));
        let mid = s.head_at(Seconds(2.0)).unwrap();
        assert!((mid.pan_deg - 10.0).abs() < 1e-12 && (mid.tilt_deg + 2.0).abs() < 1e-12);
        assert_eq!(
            s.state_at(Seconds(9.0)).head,
            Some(HeadPose::new(20.0, -4.0).unwrap())
        );
        assert_eq!(
            Scenario::parse(GOOD, "good.toml")
                .unwrap()
                .state_at(Seconds(1.0))
                .head,
            None
        );
        let bad = format!("{GOOD}\n[[head]]\nt = 1.0\npan_deg = 400.0\n");
        let e = error_of(&bad).to_string();
        assert!(e.contains("head[0].pan_deg"), "{e}");
        let bad = format!("{GOOD}\n[[head]]\nt = 2.0\n\n[[head]]\nt = 1.0\n");
        let e = error_of(&bad).to_string();
        assert!(e.contains("head[1].t") && e.contains("out of order"), "{e}");
    }

    #[test]
    fn a_second_hand_carries_and_an_object_slides() {
        // The green ball slides before the first hand grabs it at t = 3.
        let s = Scenario::parse(&format!("{GOOD}{TWO_HANDS}"), "two.toml").unwrap();
        assert_eq!(s.second_hand.len(), 3);
        let mid = s.object_at(0, Seconds(1.0)).unwrap();
        assert!(mid.centre.distance(TablePoint::new(0.125, 0.05, 0.03)).0 < 1e-9);
        assert!(mid.held_by.is_none());
        // Grabbed where the slide left it: the offset is from there.
        let grabbed = s.object_at(0, Seconds(3.0)).unwrap();
        assert!(grabbed.centre.distance(TablePoint::new(0.15, 0.05, 0.03)).0 < 1e-9);
        // The second hand lifts red 10 cm, and lets go at its last keyframe.
        let red = s.object_at(1, Seconds(2.5)).unwrap();
        assert_eq!(red.held_by, Some(HandSlot::Second));
        assert!((red.centre.z - 0.075).abs() < 1e-9, "{red:?}");
        let state = s.state_at(Seconds(2.5));
        assert_eq!(state.hands().count(), 2);
        // After the second hand has gone, red rests on the table below where it was let go.
        let after = s.object_at(1, Seconds(4.0)).unwrap();
        assert!(after.held_by.is_none());
        assert!((after.centre.z - 0.025).abs() < 1e-9);
    }

    #[test]
    fn slides_and_conditions_are_checked() {
        let held_slide = format!(
            "{GOOD}\n[[slide]]\nobject = \"green\"\nfrom_s = 4.0\nuntil_s = 4.5\nto = [0.0, 0.0]\n"
        );
        let e = error_of(&held_slide);
        assert!(e.to_string().contains("slide[0].from_s"), "{e}");
        assert!(e.to_string().contains("held"), "{e}");
        let backwards = format!(
            "{GOOD}\n[[slide]]\nobject = \"red\"\nfrom_s = 4.0\nuntil_s = 3.5\nto = [0.0, 0.0]\n"
        );
        assert!(
            error_of(&backwards)
                .to_string()
                .contains("slide[0].until_s")
        );
        let dark = GOOD.replacen("seed = 7", "seed = 7\n\n[conditions]\nlight = 0.01", 1);
        let e = error_of(&dark);
        assert!(e.to_string().contains("conditions.light"), "{e}");
        assert_eq!(e.line(), Some(line_of(&dark, "[conditions]")), "{e}");
        let cloth = GOOD.replacen(
            "seed = 7",
            "seed = 7\n\n[conditions]\ncloth = \"tartan\"",
            1,
        );
        assert!(matches!(error_of(&cloth), ScenarioError::Syntax { .. }));
        let grey = GOOD.replacen(
            "seed = 7",
            "seed = 7\n\n[conditions]\ncloth = \"grey\"\ndrift = -0.5",
            1,
        );
        let s = Scenario::parse(&grey, "grey.toml").unwrap();
        assert_eq!(s.conditions.cloth, Cloth::Grey);
        // Half as much light at the end; neutral white at 6500 K.
        let end = s.conditions.illumination(s.duration, s.duration);
        assert!(end.iter().all(|c| (c - 0.5).abs() < 1e-9), "{end:?}");
        let warm = Conditions {
            temperature_k: 3000.0,
            ..Conditions::default()
        }
        .illumination(Seconds(0.0), s.duration);
        assert!(warm[0] > warm[1] && warm[1] > warm[2], "{warm:?}");
    }
}
