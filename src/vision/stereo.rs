//! Object-level stereo (seed 2.3, 4.2, 5.2): match the regions of the two eyes,
//! range the pairs, and keep what one eye alone sees.
//!
//! * **Rectified view.** Each eye's items are first taken into the rig's rectified
//!   view ([`crate::vision::rectify`]: undistorted and turned parallel through a
//!   calibration; unchanged on the ideal rig). Everything below works there; one-eyed
//!   sightings keep the image's own pixels.
//! * **Cost.** A composite distance of colour (CIELAB ΔE), size (log area ratio) and
//!   position. In the rectified view the eyes sit side by side with parallel axes, so a
//!   true pair lies on one row (the epipolar line: vertical offset weighted heavily),
//!   shifted right-to-left by a disparity near that of the working depth (horizontal
//!   offset weighted lightly), and never left-to-right (negative disparity punished hard).
//! * **Assignment.** Hands with hands, objects with objects, each an optimal
//!   assignment with a cost gate ([`crate::assignment`]) where leaving an item
//!   unmatched costs half the gate, so a pair is only made when it costs less than
//!   leaving both sides alone. Unmatched items become [`MonoSighting`]s.
//! * **Ranging.** Objects by their ellipse centres; hands by their endpoints (seed 5.2,
//!   approximation 3): the tip in each eye, and the axis point behind it for the
//!   inclination. A hand that one eye sees wholly takes its direction from the other.

use crate::assignment::{Assignment, Gate, assign};
use crate::frame::{CameraId, SessionTime};
use crate::geometry::Rig;
use crate::units::{HeadPoint, Meters, PixelPoint, Rgb8};
use crate::vision::endpoint::{HandEnds, HandTip, PixelDirection};
use crate::vision::inclination::head_pitch;
use crate::vision::percept::{HandPercept, MonoSighting, ObjectPercept, StereoPercepts};
use crate::vision::rectify::{Rectifier, normalise_axis_angle};
use crate::vision::region::{Ellipse, Region};
use crate::vision::triangulation::{disparity, middle_eye, triangulate};
use nalgebra::Vector3;
use palette::color_difference::DeltaE;
use palette::{IntoColor, Lab, Srgb};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use thiserror::Error;

/// Hand widths are compared as ratios; a degenerate ellipse counts as this wide.
const MIN_WIDTH_PX: f64 = 1.0;

/// `[stereo]` in config: the weights of the composite distance and the gate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StereoConfig {
    /// Cost per unit of CIELAB ΔE between the regions' mean colours. The seed puts
    /// colour first; the two cameras' tunings differ by a few ΔE.
    pub colour_weight: f64,
    /// Cost per unit of |ln(area_left / area_right)|. Hands entering from the side
    /// show different lengths to the two eyes (seed 5.2), so this stays moderate.
    pub size_weight: f64,
    /// Cost per pixel of vertical offset between the centres: true pairs share a row.
    pub vertical_weight: f64,
    /// Cost per pixel of disparity away from that of `expected_depth_m`.
    pub horizontal_weight: f64,
    /// Extra cost per pixel of negative disparity (the right eye's image left of the
    /// left eye's: impossible for a point in front of the head).
    pub negative_disparity_weight: f64,
    /// The working depth whose disparity costs nothing, metres (the table is
    /// 0.70–0.91 m from the default rig's eyes).
    pub expected_depth_m: f64,
    /// Pairs costing more than this are never made.
    pub max_cost: f64,
}

impl Default for StereoConfig {
    fn default() -> Self {
        Self {
            colour_weight: 1.0,
            size_weight: 10.0,
            vertical_weight: 2.0,
            horizontal_weight: 0.2,
            negative_disparity_weight: 20.0,
            expected_depth_m: 0.8,
            max_cost: 60.0,
        }
    }
}

impl StereoConfig {
    /// Checks every value, naming the key at fault.
    pub fn validate(&self) -> Result<(), StereoError> {
        let weights = [
            ("stereo.colour_weight", self.colour_weight),
            ("stereo.size_weight", self.size_weight),
            ("stereo.vertical_weight", self.vertical_weight),
            ("stereo.horizontal_weight", self.horizontal_weight),
            (
                "stereo.negative_disparity_weight",
                self.negative_disparity_weight,
            ),
        ];
        for (key, value) in weights {
            if !(value.is_finite() && value >= 0.0) {
                return Err(StereoError::BadConfig {
                    key,
                    value,
                    expected: "a finite number ≥ 0",
                });
            }
        }
        let positive = [
            ("stereo.expected_depth_m", self.expected_depth_m),
            ("stereo.max_cost", self.max_cost),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(StereoError::BadConfig {
                    key,
                    value,
                    expected: "a finite number > 0",
                });
            }
        }
        Ok(())
    }
}

/// Why a stereo pair could not be matched.
#[derive(Debug, Error, PartialEq)]
pub enum StereoError {
    /// A configuration value out of range.
    #[error("{key} must be {expected}, got {value}")]
    BadConfig {
        /// The config key.
        key: &'static str,
        /// The value found.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// Two items of one eye carry the same track id.
    #[error("{camera} eye: track {track} appears more than once")]
    DuplicateTrack {
        /// The eye.
        camera: CameraId,
        /// The repeated id.
        track: u32,
    },
    /// An item's ellipse or area is not usable.
    #[error("{camera} eye: track {track} has a malformed region: {problem}")]
    BadRegion {
        /// The eye.
        camera: CameraId,
        /// The item's track id.
        track: u32,
        /// What is wrong.
        problem: String,
    },
}

/// One eye's 2-D item as the objecter tracks it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StereoInput {
    /// The objecter's stable id for this region in this eye.
    pub track: u32,
    /// The region: ellipse, area, box, mean colour.
    pub region: Region,
    /// For a hand, both ends of its axis (`endpoint::hand_ends`); `None` for an object.
    pub hand: Option<HandEnds>,
    /// Capture time of the first frame this eye's track was seen (`Track2D::first_seen`).
    pub first_seen: SessionTime,
}

/// The matcher for one rig and configuration (it holds nothing between pairs).
#[derive(Clone, Debug)]
pub struct StereoMatcher {
    rig: Rig,
    config: StereoConfig,
    /// Disparity of `expected_depth_m` on this rig, pixels.
    expected_disparity_px: f64,
}

/// One eye's item with its colour in CIELAB, computed once per pair of frames.
struct Candidate<'a> {
    /// The item in the rectified view (the item itself for the ideal rig).
    input: Cow<'a, StereoInput>,
    /// The item as the image shows it: what a one-eyed sighting reports.
    image: &'a StereoInput,
    lab: Lab,
}

/// Index pairs `(left, right)` with their cost, and the unmatched indices per eye.
fn to_lab(c: Rgb8) -> Lab {
    Srgb::new(c.r, c.g, c.b).into_format::<f32>().into_color()
}

fn mean_u8(a: u8, b: u8) -> u8 {
    // The mean of two bytes fits a byte.
    ((u16::from(a) + u16::from(b)).div_ceil(2)) as u8
}

fn mean_colour(a: Rgb8, b: Rgb8) -> Rgb8 {
    Rgb8::new(mean_u8(a.r, b.r), mean_u8(a.g, b.g), mean_u8(a.b, b.b))
}

/// The virtual middle eye's view of a pair (seed 2.3): centres, axes and angles
/// averaged. Angles are axes (θ and θ + π are one), so they are averaged as doubled
/// angles on the circle.
pub fn middle_ellipse(left: &Ellipse, right: &Ellipse) -> Ellipse {
    let (s, c) = (
        (2.0 * left.angle).sin() + (2.0 * right.angle).sin(),
        (2.0 * left.angle).cos() + (2.0 * right.angle).cos(),
    );
    Ellipse {
        centre: middle_eye(left.centre, right.centre),
        major: (left.major + right.major) / 2.0,
        minor: (left.minor + right.minor) / 2.0,
        angle: normalise_axis_angle(s.atan2(c) / 2.0),
    }
}

fn bbox_fill(r: &Region) -> f64 {
    let box_area = f64::from(r.bbox.width) * f64::from(r.bbox.height);
    if box_area > 0.0 {
        f64::from(r.area_px) / box_area
    } else {
        0.0
    }
}

fn check_inputs(camera: CameraId, items: &[StereoInput]) -> Result<(), StereoError> {
    let mut tracks: Vec<u32> = items.iter().map(|i| i.track).collect();
    tracks.sort_unstable();
    if let Some(w) = tracks.windows(2).find(|w| w[0] == w[1]) {
        return Err(StereoError::DuplicateTrack {
            camera,
            track: w[0],
        });
    }
    for item in items {
        let e = &item.region.ellipse;
        let bad = |problem: String| StereoError::BadRegion {
            camera,
            track: item.track,
            problem,
        };
        if ![e.centre.x, e.centre.y, e.major, e.minor, e.angle]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(bad(format!("ellipse has a non-finite value: {e:?}")));
        }
        if e.major < 0.0 || e.minor < 0.0 {
            return Err(bad(format!(
                "ellipse axes must not be negative: major {}, minor {}",
                e.major, e.minor
            )));
        }
        if item.region.area_px == 0 {
            return Err(bad("area is 0 pixels".to_string()));
        }
    }
    Ok(())
}

/// An item in the rectified view of its eye; `None` when a point stereo uses cannot be
/// carried there (beyond what the lens model inverts).
fn rectified<'a>(eye: &Rectifier, item: &'a StereoInput) -> Option<Cow<'a, StereoInput>> {
    if eye.is_identity() {
        return Some(Cow::Borrowed(item));
    }
    let hand = match &item.hand {
        Some(h) => Some(eye.hand(h)?),
        None => None,
    };
    Some(Cow::Owned(StereoInput {
        region: eye.region(&item.region)?,
        hand,
        ..item.clone()
    }))
}

/// One eye's items of one kind (hands or objects) in the rectified view, in track
/// order, and those that cannot be rectified (each eye's sighting of its own).
fn candidates<'a>(
    eye: &Rectifier,
    items: &'a [StereoInput],
    hands: bool,
) -> (Vec<Candidate<'a>>, Vec<&'a StereoInput>) {
    let (mut v, mut lost) = (Vec::new(), Vec::new());
    for image in items.iter().filter(|i| i.hand.is_some() == hands) {
        match rectified(eye, image) {
            Some(input) => v.push(Candidate {
                input,
                image,
                lab: to_lab(image.region.mean_colour),
            }),
            None => lost.push(image),
        }
    }
    v.sort_by_key(|c| c.input.track);
    (v, lost)
}

fn mono(camera: CameraId, item: &StereoInput) -> MonoSighting {
    MonoSighting {
        camera,
        track: item.track,
        centre: item.region.ellipse.centre,
        mean_colour: item.region.mean_colour,
        area_px: item.region.area_px,
        is_hand: item.hand.is_some(),
        first_seen: item.first_seen,
    }
}

impl StereoMatcher {
    /// A matcher for `rig` with `config` (validated here).
    pub fn new(rig: Rig, config: StereoConfig) -> Result<Self, StereoError> {
        config.validate()?;
        let expected_disparity_px =
            rig.intrinsics.focal_px * rig.baseline.0 / config.expected_depth_m;
        Ok(Self {
            rig,
            config,
            expected_disparity_px,
        })
    }

    /// The rig it ranges with.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The configuration in force.
    pub fn config(&self) -> &StereoConfig {
        &self.config
    }

    /// The composite distance between a left and a right item (lower is likelier
    /// one thing). Objects compare their areas and ellipse centres. Hands show the two
    /// eyes different lengths of arm (seed 5.2), which moves their centres apart and
    /// changes their areas, so they compare their widths (minor axes) and their tips.
    pub fn pair_cost(&self, left: &StereoInput, right: &StereoInput) -> f64 {
        self.cost_lab(
            left,
            to_lab(left.region.mean_colour),
            right,
            to_lab(right.region.mean_colour),
        )
    }

    fn cost_lab(
        &self,
        left: &StereoInput,
        left_lab: Lab,
        right: &StereoInput,
        right_lab: Lab,
    ) -> f64 {
        let c = &self.config;
        let (lr, rr) = (&left.region, &right.region);
        let (size_ratio, l, r) = match (&left.hand, &right.hand) {
            (Some(lh), Some(rh)) => {
                let (lt, rt) = hand_tips(lh, rh);
                let width = |e: &Ellipse| e.minor.max(MIN_WIDTH_PX);
                (width(&lr.ellipse) / width(&rr.ellipse), lt.tip, rt.tip)
            }
            _ => (
                f64::from(lr.area_px.max(1)) / f64::from(rr.area_px.max(1)),
                lr.ellipse.centre,
                rr.ellipse.centre,
            ),
        };
        let colour = f64::from(left_lab.delta_e(right_lab));
        let size = size_ratio.ln().abs();
        let vertical = (l.y - r.y).abs();
        let d = disparity(l, r);
        let horizontal = (d - self.expected_disparity_px).abs();
        let negative = (-d).max(0.0);
        c.colour_weight * colour
            + c.size_weight * size
            + c.vertical_weight * vertical
            + c.horizontal_weight * horizontal
            + c.negative_disparity_weight * negative
    }

    /// Optimal gated assignment between two lists of one kind. An item left alone
    /// costs half the gate, so a pair is only made when it costs less than leaving
    /// both sides alone.
    fn assign(&self, left: &[Candidate], right: &[Candidate]) -> Assignment {
        let gate = Gate {
            max_cost: self.config.max_cost,
            unpaired_row: self.config.max_cost / 2.0,
            unpaired_column: self.config.max_cost / 2.0,
        };
        assign(
            left.len(),
            right.len(),
            |i, j| {
                let (l, r) = (&left[i], &right[j]);
                Some(self.cost_lab(&l.input, l.lab, &r.input, r.lab))
            },
            &gate,
        )
    }

    /// Matches one stereo pair of frames captured at `t`: the items of the left and
    /// the right eye. The result does not depend on the order of either list (items
    /// are taken in track order, so equal costs fall the same way every time).
    pub fn match_pair(
        &self,
        t: SessionTime,
        left: &[StereoInput],
        right: &[StereoInput],
    ) -> Result<StereoPercepts, StereoError> {
        check_inputs(CameraId::Left, left)?;
        check_inputs(CameraId::Right, right)?;
        let mut out = StereoPercepts {
            t,
            ..StereoPercepts::default()
        };
        let (left_eye, right_eye) = (
            Rectifier::new(&self.rig, CameraId::Left),
            Rectifier::new(&self.rig, CameraId::Right),
        );
        for hands in [false, true] {
            let (l, left_lost) = candidates(&left_eye, left, hands);
            let (r, right_lost) = candidates(&right_eye, right, hands);
            out.mono
                .extend(left_lost.into_iter().map(|i| mono(CameraId::Left, i)));
            out.mono
                .extend(right_lost.into_iter().map(|i| mono(CameraId::Right, i)));
            let assignment = self.assign(&l, &r);
            for (i, j, cost) in assignment.pairs {
                let (li, ri) = (&l[i].input, &r[j].input);
                let ranged = if hands {
                    self.range_hand(li, ri, cost).map(|h| out.hands.push(h))
                } else {
                    self.range_object(li, ri, cost).map(|o| out.objects.push(o))
                };
                // A pair that cannot be ranged (no positive disparity) is no 3-D thing:
                // each eye's region stays a sighting of its own.
                if ranged.is_none() {
                    out.mono.push(mono(CameraId::Left, l[i].image));
                    out.mono.push(mono(CameraId::Right, r[j].image));
                }
            }
            out.mono.extend(
                assignment
                    .unpaired_rows
                    .iter()
                    .map(|&i| mono(CameraId::Left, l[i].image)),
            );
            out.mono.extend(
                assignment
                    .unpaired_columns
                    .iter()
                    .map(|&j| mono(CameraId::Right, r[j].image)),
            );
        }
        out.mono.sort_by_key(|m| (m.camera, m.track));
        Ok(out)
    }

    /// Half an object's width in metres at depth `z`, from the width of its region in
    /// both eyes. Across the image an outline is as wide as the object (a ball's or a
    /// cylinder's diameter, a box's edge); its axes are not: seen from above and in
    /// front, a box shows its top and its front, and a 5 cm box's outline is as large
    /// as a 7 cm ball's.
    fn half_width_at(&self, left: &Region, right: &Region, z: f64) -> Meters {
        let width_px = (f64::from(left.bbox.width) + f64::from(right.bbox.width)) / 2.0;
        self.metres_at(width_px / 2.0, z)
    }

    /// An image length of `px` pixels at depth `z`, metres.
    fn metres_at(&self, px: f64, z: f64) -> Meters {
        Meters(px * z / self.rig.intrinsics.focal_px)
    }

    fn range_object(&self, l: &StereoInput, r: &StereoInput, cost: f64) -> Option<ObjectPercept> {
        let (le, re) = (&l.region.ellipse, &r.region.ellipse);
        let position = triangulate(&self.rig, le.centre, re.centre).ok()?;
        let middle = middle_ellipse(le, re);
        Some(ObjectPercept {
            left_track: l.track,
            right_track: r.track,
            position,
            radius: self.half_width_at(&l.region, &r.region, position.z),
            middle,
            mean_colour: mean_colour(l.region.mean_colour, r.region.mean_colour),
            area_px: (f64::from(l.region.area_px) + f64::from(r.region.area_px)) / 2.0,
            bbox_fill: (bbox_fill(&l.region) + bbox_fill(&r.region)) / 2.0,
            match_cost: cost,
            first_seen: earliest(l.first_seen, r.first_seen),
            silhouettes: None,
        })
    }

    fn range_hand(&self, l: &StereoInput, r: &StereoInput, cost: f64) -> Option<HandPercept> {
        let (lt, rt) = hand_tips(l.hand.as_ref()?, r.hand.as_ref()?);
        let tip = triangulate(&self.rig, lt.tip, rt.tip).ok()?;
        let axis_point = match (lt.axis_point, rt.axis_point) {
            (Some(la), Some(ra)) => triangulate(&self.rig, la, ra).ok(),
            _ => None,
        };
        let inclination = axis_point.and_then(|a| head_pitch(a, tip));
        let palm_half_width = match (axis_point, lt.axis_width_px, rt.axis_width_px) {
            (Some(a), Some(lw), Some(rw)) => Some(self.metres_at((lw + rw) / 4.0, a.z)),
            _ => None,
        };
        let direction = hand_direction(axis_point, tip, lt, rt);
        Some(HandPercept {
            left_track: l.track,
            right_track: r.track,
            tip,
            tip_left: lt.tip,
            tip_right: rt.tip,
            axis_point,
            direction,
            finger_direction: finger_direction(direction, tip, lt, rt),
            inclination,
            palm_half_width,
            mean_colour: mean_colour(l.region.mean_colour, r.region.mean_colour),
            match_cost: cost,
            first_seen: earliest(l.first_seen, r.first_seen),
        })
    }
}

/// The earlier of two eyes' first sightings: the thing was seen from then on.
fn earliest(a: SessionTime, b: SessionTime) -> SessionTime {
    if b.0 < a.0 { b } else { a }
}

/// The tips of a matched hand in both eyes: each eye's own border decides; an eye
/// that sees the hand wholly follows the other (seed 5.2); if neither sees a border
/// crossing, the seed's approximation-2 rule in the left eye, followed by the right.
fn hand_tips<'a>(l: &'a HandEnds, r: &'a HandEnds) -> (&'a HandTip, &'a HandTip) {
    match (l.from_border(), r.from_border()) {
        (Some(lt), Some(rt)) => (lt, rt),
        (Some(lt), None) => (lt, r.aligned_with(lt.direction)),
        (None, Some(rt)) => (l.aligned_with(rt.direction), rt),
        (None, None) => {
            let lt = l.by_nearest_border();
            (lt, r.aligned_with(lt.direction))
        }
    }
}

/// Unit wrist→tip direction in the head frame: from the two ranged points when the
/// pitch is measurable, else the middle eye's image direction (head x and y follow
/// the image's columns and rows), taken as level in depth.
fn hand_direction(
    axis_point: Option<HeadPoint>,
    tip: HeadPoint,
    lt: &HandTip,
    rt: &HandTip,
) -> [f64; 3] {
    let unit = |v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        (n.is_finite() && n > f64::EPSILON).then(|| [v[0] / n, v[1] / n, v[2] / n])
    };
    let ranged = axis_point
        .filter(|a| head_pitch(*a, tip).is_some())
        .and_then(|a| unit([tip.x - a.x, tip.y - a.y, tip.z - a.z]));
    let image = PixelPoint::new(
        lt.direction.x + rt.direction.x,
        lt.direction.y + rt.direction.y,
    );
    ranged.or_else(|| unit([image.x, image.y, 0.0])).unwrap_or([
        lt.direction.x,
        lt.direction.y,
        0.0,
    ])
}

/// The hand's `direction` (head frame, unit) turned along the finger: projected into
/// the plane through the middle eye that holds the finger's image line, the mean of
/// the two eyes' finger lines through the middle eye's image of `tip`. In the head
/// frame (the middle eye's camera frame) that plane holds the eye, the tip and the
/// level vector `(dx, dy, 0)` of the line's image direction. Across the view the
/// finger's line is what the image says; the slope in depth is the ranged
/// direction's, which the image line cannot give. `None` when either eye fitted no
/// finger line, the lines disagree (opposite ways), or the direction is square to the
/// plane.
fn finger_direction(
    direction: [f64; 3],
    tip: HeadPoint,
    lt: &HandTip,
    rt: &HandTip,
) -> Option<[f64; 3]> {
    let (lf, rf) = (lt.finger?, rt.finger?);
    let image = PixelDirection::new(lf.x + rf.x, lf.y + rf.y)?;
    let t = Vector3::new(tip.x, tip.y, tip.z);
    let normal = t
        .cross(&Vector3::new(image.x, image.y, 0.0))
        .try_normalize(1e-12)?;
    let d = Vector3::from(direction);
    let along = (d - normal * normal.dot(&d)).try_normalize(1e-9)?;
    // The ranged direction and the finger's line must agree which way the tip is.
    (along.dot(&Vector3::new(image.x, image.y, 0.0)) > 0.0).then(|| along.into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;
    use crate::units::TablePoint;
    use crate::vision::endpoint::drawing::{HEIGHT, HandShape, WIDTH, region_of, segment};
    use crate::vision::endpoint::{EndpointConfig, hand_ends};
    use crate::vision::region::PixelBox;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    fn rig() -> Rig {
        Rig::from_config(&RigConfig::default()).unwrap()
    }

    fn matcher() -> StereoMatcher {
        StereoMatcher::new(rig(), StereoConfig::default()).unwrap()
    }

    /// A ball of `radius` m at table point `at`, as region records in both eyes.
    fn ball(track: u32, at: TablePoint, radius: f64, colour: Rgb8) -> (StereoInput, StereoInput) {
        ball_on(&rig(), track, at, radius, colour)
    }

    /// [`ball`] in the images of `rig` (through its lenses, if it has them).
    fn ball_on(
        rig: &Rig,
        track: u32,
        at: TablePoint,
        radius: f64,
        colour: Rgb8,
    ) -> (StereoInput, StereoInput) {
        let head = rig.table_to_head(at);
        let eye = |camera| {
            let centre = rig.project_head(camera, head).unwrap();
            let diameter = 2.0 * radius * rig.intrinsics.focal_px / head.z;
            let area = std::f64::consts::PI * diameter * diameter / 4.0;
            StereoInput {
                track,
                region: Region {
                    label: track,
                    area_px: area.round() as u32,
                    bbox: PixelBox {
                        x: (centre.x - diameter / 2.0) as u32,
                        y: (centre.y - diameter / 2.0) as u32,
                        width: diameter.round() as u32,
                        height: diameter.round() as u32,
                    },
                    ellipse: Ellipse {
                        centre,
                        major: diameter,
                        minor: diameter,
                        angle: 0.0,
                    },
                    mean_colour: colour,
                },
                hand: None,
                first_seen: SessionTime(0.0),
            }
        };
        (eye(CameraId::Left), eye(CameraId::Right))
    }

    const GREEN: Rgb8 = Rgb8::new(0x2e, 0x9e, 0x4a);
    const RED: Rgb8 = Rgb8::new(0xc8, 0x20, 0x20);
    const BLUE: Rgb8 = Rgb8::new(0x20, 0x40, 0xc0);

    fn scene() -> (Vec<StereoInput>, Vec<StereoInput>, Vec<TablePoint>) {
        let places = vec![
            TablePoint::new(-0.20, -0.10, 0.03),
            TablePoint::new(-0.05, -0.10, 0.03),
            TablePoint::new(0.10, -0.10, 0.03),
            TablePoint::new(-0.15, 0.15, 0.03),
            TablePoint::new(0.0, 0.15, 0.03),
            TablePoint::new(0.20, 0.20, 0.03),
        ];
        let colours = [GREEN, GREEN, RED, BLUE, GREEN, RED];
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for (k, (&p, &c)) in places.iter().zip(&colours).enumerate() {
            // Left and right ids differ: each eye's objecter numbers its own tracks.
            let (l, mut r) = ball(k as u32 + 1, p, 0.03, c);
            r.track = 100 + k as u32;
            left.push(l);
            right.push(r);
        }
        (left, right, places)
    }

    /// A distorted pair whose eyes are not parallel: its images do not share rows, and
    /// taken for the ideal rig they range centimetres off. Through the calibration the
    /// matcher undistorts and rectifies them, pairs them on the calibrated epipolar
    /// lines and ranges them to the truth.
    #[test]
    fn a_calibrated_rig_ranges_its_distorted_images_to_the_truth() {
        let config = RigConfig::default();
        let calibrated = crate::calibration::tests::distorted()
            .rig(&config, "stereo.toml")
            .unwrap();
        let m = StereoMatcher::new(calibrated.clone(), StereoConfig::default()).unwrap();
        let ideal = matcher();
        let places = [
            TablePoint::new(-0.22, -0.12, 0.03),
            TablePoint::new(0.0, 0.05, 0.03),
            TablePoint::new(0.21, 0.22, 0.03),
            TablePoint::new(0.15, -0.1, 0.2),
        ];
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for (k, &p) in places.iter().enumerate() {
            let (l, mut r) = ball_on(
                &calibrated,
                k as u32 + 1,
                p,
                0.03,
                [GREEN, RED, BLUE, GREEN][k],
            );
            r.track += 10;
            left.push(l);
            right.push(r);
        }
        let rows_apart = left
            .iter()
            .zip(&right)
            .map(|(l, r)| (l.region.ellipse.centre.y - r.region.ellipse.centre.y).abs())
            .fold(0.0, f64::max);
        assert!(rows_apart > 2.0, "the images share rows: {rows_apart}");
        let out = m.match_pair(SessionTime(0.0), &left, &right).unwrap();
        assert_eq!(out.objects.len(), places.len(), "{:?}", out.mono);
        let mut worst_ideal: f64 = 0.0;
        for o in &out.objects {
            assert_eq!(o.right_track, o.left_track + 10);
            let truth = places[o.left_track as usize - 1];
            let sensed = calibrated.head_to_table(o.position);
            assert!(sensed.distance(truth).0 < 1e-6, "{sensed:?} vs {truth:?}");
            assert!((o.radius.0 - 0.03).abs() < 0.002, "radius {}", o.radius.0);
        }
        let uncalibrated = ideal.match_pair(SessionTime(0.0), &left, &right).unwrap();
        for o in &uncalibrated.objects {
            let truth = places[o.left_track as usize - 1];
            worst_ideal = worst_ideal.max(ideal.rig().head_to_table(o.position).distance(truth).0);
        }
        assert!(
            uncalibrated.objects.len() < places.len() || worst_ideal > 0.01,
            "without the calibration the pair ranges within {worst_ideal} m"
        );
    }

    #[test]
    fn objects_are_matched_and_ranged_to_their_centres() {
        let m = matcher();
        let (left, right, places) = scene();
        let out = m.match_pair(SessionTime(1.5), &left, &right).unwrap();
        assert_eq!(out.t, SessionTime(1.5));
        assert_eq!(out.objects.len(), places.len());
        assert!(out.mono.is_empty(), "{:?}", out.mono);
        for o in &out.objects {
            assert_eq!(o.right_track, 100 + o.left_track - 1, "wrong pair {o:?}");
            let truth = m.rig().table_to_head(places[o.left_track as usize - 1]);
            assert!(o.position.distance(truth).0 < 1e-9);
            assert!((o.radius.0 - 0.03).abs() < 0.001, "radius {}", o.radius.0);
            assert!(o.match_cost < m.config().max_cost);
        }
    }

    /// Two identical green balls side by side on one row: their images are each
    /// other's nearest in colour and size; only disparity tells them apart.
    #[test]
    fn twin_objects_on_one_row_pair_by_disparity() {
        let m = matcher();
        let (l1, r1) = ball(1, TablePoint::new(-0.03, 0.0, 0.03), 0.03, GREEN);
        let (l2, r2) = ball(2, TablePoint::new(0.05, 0.0, 0.03), 0.03, GREEN);
        let out = m
            .match_pair(SessionTime(0.0), &[l1, l2], &[r2, r1])
            .unwrap();
        let mut pairs: Vec<_> = out
            .objects
            .iter()
            .map(|o| (o.left_track, o.right_track))
            .collect();
        pairs.sort();
        assert_eq!(pairs, vec![(1, 1), (2, 2)]);
    }

    #[test]
    fn one_eyed_items_stay_unmatched() {
        let m = matcher();
        let (mut left, mut right, _) = scene();
        // Without left object 3 and right object 5, their partners are alone.
        left.remove(2);
        right.remove(4);
        let (only_left, only_right) = (left[3].clone(), right[2].clone());
        let out = m.match_pair(SessionTime(0.0), &left, &right).unwrap();
        assert_eq!(out.objects.len(), 4);
        assert_eq!(out.mono.len(), 2);
        assert_eq!(
            (out.mono[0].camera, out.mono[0].track),
            (CameraId::Left, only_left.track)
        );
        assert_eq!(
            (out.mono[1].camera, out.mono[1].track),
            (CameraId::Right, only_right.track)
        );
        // A lone item never takes a far-off partner of another colour.
        let out = m
            .match_pair(SessionTime(0.0), &[only_left], &[only_right])
            .unwrap();
        assert!(out.objects.is_empty());
        assert_eq!(out.mono.len(), 2);
        // Nothing seen at all is fine too.
        assert_eq!(
            m.match_pair(SessionTime(0.0), &[], &[]).unwrap(),
            StereoPercepts::default()
        );
    }

    #[test]
    fn cost_weights_vertical_over_horizontal_and_punishes_negative_disparity() {
        let m = matcher();
        let (l, r) = ball(1, TablePoint::new(0.0, 0.05, 0.03), 0.03, GREEN);
        let base = m.pair_cost(&l, &r);
        let shifted = |dx: f64, dy: f64| {
            let mut moved = r.clone();
            moved.region.ellipse.centre.x += dx;
            moved.region.ellipse.centre.y += dy;
            m.pair_cost(&l, &moved)
        };
        let vertical = shifted(0.0, 5.0) - base;
        let horizontal = (shifted(5.0, 0.0) - base)
            .abs()
            .max((shifted(-5.0, 0.0) - base).abs());
        assert!(vertical > 5.0 * horizontal, "{vertical} vs {horizontal}");
        // Moving the right image right of the left one (negative disparity) costs far
        // more than the same disparity change within the positive range.
        let disparity = l.region.ellipse.centre.x - r.region.ellipse.centre.x;
        let negative = shifted(disparity + 10.0, 0.0);
        let near_zero = shifted(disparity - 10.0, 0.0);
        assert!(negative > 5.0 * near_zero, "{negative} vs {near_zero}");
        assert!(negative > m.config().max_cost);
    }

    #[test]
    fn bad_config_and_inputs_are_named() {
        let e = StereoMatcher::new(
            rig(),
            StereoConfig {
                vertical_weight: -1.0,
                ..StereoConfig::default()
            },
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "stereo.vertical_weight must be a finite number ≥ 0, got -1"
        );
        let parsed: Result<StereoConfig, _> = toml::from_str("colour_weight = 2.0\nweight = 1.0");
        assert!(parsed.is_err(), "unknown keys are refused");
        let parsed: StereoConfig = toml::from_str("max_cost = 30.0").unwrap();
        assert_eq!(parsed.max_cost, 30.0);
        assert_eq!(
            parsed.vertical_weight,
            StereoConfig::default().vertical_weight
        );

        let m = matcher();
        let (l, r) = ball(7, TablePoint::new(0.0, 0.05, 0.03), 0.03, GREEN);
        assert_eq!(
            m.match_pair(
                SessionTime(0.0),
                &[l.clone(), l.clone()],
                std::slice::from_ref(&r)
            ),
            Err(StereoError::DuplicateTrack {
                camera: CameraId::Left,
                track: 7
            })
        );
        let mut bad = r.clone();
        bad.region.ellipse.centre.x = f64::NAN;
        assert!(matches!(
            m.match_pair(SessionTime(0.0), &[l], &[bad]),
            Err(StereoError::BadRegion {
                camera: CameraId::Right,
                track: 7,
                ..
            })
        ));
    }

    #[test]
    fn middle_ellipse_averages_axes_as_axes() {
        let e = |angle: f64| Ellipse {
            centre: PixelPoint::new(100.0, 50.0),
            major: 40.0,
            minor: 20.0,
            angle,
        };
        let m = middle_ellipse(&e(FRAC_PI_2 - 0.1), &e(-FRAC_PI_2 + 0.1 + 1e-9));
        // Both are near-vertical axes: the mean is vertical, not horizontal.
        assert!((m.angle.abs() - FRAC_PI_2).abs() < 1e-6, "{}", m.angle);
        let mut right = e(0.2);
        right.centre.x = 40.0;
        right.major = 30.0;
        let m = middle_ellipse(&e(0.1), &right);
        assert!((m.angle - 0.15).abs() < 1e-12);
        assert_eq!(m.centre, PixelPoint::new(70.0, 50.0));
        assert_eq!(m.major, 35.0);
    }

    /// A hand seen in both eyes, drawn into each eye's segmentation from its 3-D
    /// fingertip and wrist, and a ball: the hand is ranged by its tip.
    struct HandScene {
        left: Vec<StereoInput>,
        right: Vec<StereoInput>,
        tip: HeadPoint,
        palm: HeadPoint,
    }

    fn hand_scene(tip: TablePoint, wrist: TablePoint) -> HandScene {
        let rig = rig();
        let palm = TablePoint::new(
            tip.x + (wrist.x - tip.x) * 0.4,
            tip.y + (wrist.y - tip.y) * 0.4,
            tip.z + (wrist.z - tip.z) * 0.4,
        );
        let (ball_l, ball_r) = ball(2, TablePoint::new(-0.1, 0.0, 0.03), 0.03, GREEN);
        let eye = |camera: CameraId, ball: StereoInput| {
            let t = rig.project(camera, tip).unwrap();
            let w = rig.project(camera, wrist).unwrap();
            let shape = HandShape {
                tip: t,
                direction: (t.x - w.x, t.y - w.y),
                arm_length: 2000.0,
            };
            let seg = segment(&[&|x, y| shape.contains(x, y)]);
            let region = region_of(&seg, 1);
            let ends = hand_ends(&seg, &region, WIDTH, HEIGHT, &EndpointConfig::default()).unwrap();
            vec![
                StereoInput {
                    track: 1,
                    region,
                    hand: Some(ends),
                    first_seen: SessionTime(0.0),
                },
                ball,
            ]
        };
        HandScene {
            left: eye(CameraId::Left, ball_l),
            right: eye(CameraId::Right, ball_r),
            tip: rig.table_to_head(tip),
            palm: rig.table_to_head(palm),
        }
    }

    #[test]
    fn hand_is_ranged_by_its_tip() {
        let m = matcher();
        let s = hand_scene(
            TablePoint::new(0.05, 0.05, 0.05),
            TablePoint::new(0.07, 0.25, 0.10),
        );
        let out = m.match_pair(SessionTime(2.0), &s.left, &s.right).unwrap();
        assert_eq!(out.objects.len(), 1);
        assert_eq!(out.hands.len(), 1, "{:?}", out.mono);
        let h = &out.hands[0];
        let err = h.tip.distance(s.tip).0;
        println!("hand tip error {:.1} mm", err * 1000.0);
        // The 5-px blocks quantise the tip; the 2 cm end-to-end target holds here.
        assert!(err < 0.02, "tip {:?} vs {:?}", h.tip, s.tip);
        // The ellipse centre lies far back on the forearm: ranging by it would be
        // useless for touching (approximation 1's failure).
        assert!(h.axis_point.is_some());
        let dir = h.direction;
        let truth = [s.tip.x - s.palm.x, s.tip.y - s.palm.y, s.tip.z - s.palm.z];
        let n = (truth[0].powi(2) + truth[1].powi(2) + truth[2].powi(2)).sqrt();
        let cos = (dir[0] * truth[0] + dir[1] * truth[1] + dir[2] * truth[2]) / n;
        assert!(cos > 0.9, "direction {dir:?} vs {truth:?}");
        assert!(h.inclination.is_some());
    }

    /// Hand tips over the working area, pointing in several directions. The 5-px
    /// blocks quantise each eye's tip along the finger by up to half a block, and 1 px
    /// of disparity is about 11 mm at 0.8 m: a finger along the image columns (the
    /// arm coming from the human's side, the usual case) is ranged within the 2 cm
    /// target, as its column comes from the finger's width across three block rows;
    /// a finger pointing sideways has its column from the quantised end itself and
    /// can be off by up to about 5 cm.
    #[test]
    fn hand_tip_depth_error_over_the_working_area() {
        let m = matcher();
        let (mut worst_along_columns, mut worst_sideways): (f64, f64) = (0.0, 0.0);
        println!(
            "{:>6} {:>6} {:>6} {:>6} {:>9}",
            "tip x", "tip y", "dir x", "dir y", "err (mm)"
        );
        for &(x, y) in &[
            (-0.2, -0.1),
            (0.0, 0.0),
            (0.15, 0.1),
            (-0.1, 0.2),
            (0.2, -0.05),
        ] {
            for &(dx, dy) in &[(0.0, 1.0), (0.5, 1.0), (-0.7, 1.0), (1.0, 0.6), (-1.0, 0.3)] {
                let n: f64 = f64::hypot(dx, dy);
                let tip = TablePoint::new(x, y, 0.04);
                let wrist = TablePoint::new(x + 0.2 * dx / n, y + 0.2 * dy / n, 0.09);
                let s = hand_scene(tip, wrist);
                let out = m.match_pair(SessionTime(0.0), &s.left, &s.right).unwrap();
                assert_eq!(
                    out.hands.len(),
                    1,
                    "tip {tip:?} wrist {wrist:?}: {:?}",
                    out.mono
                );
                let err = out.hands[0].tip.distance(s.tip).0;
                println!(
                    "{x:>6.2} {y:>6.2} {dx:>6.2} {dy:>6.2} {:>9.1}",
                    err * 1000.0
                );
                // Table y runs up the image: |dy| ≥ |dx| is a finger along the columns.
                if dy.abs() >= dx.abs() {
                    worst_along_columns = worst_along_columns.max(err);
                } else {
                    worst_sideways = worst_sideways.max(err);
                }
            }
        }
        println!(
            "worst hand tip error: {:.1} mm along the columns, {:.1} mm sideways",
            worst_along_columns * 1000.0,
            worst_sideways * 1000.0
        );
        assert!(worst_along_columns < 0.02);
        assert!(worst_sideways < 0.05);
    }

    /// The ranged direction 5° off within the plane through the middle eye that holds
    /// the finger (its slope in depth, which the image line cannot see) and 8° out of
    /// it (across the view, which the image line does see): projected into the plane
    /// the two eyes' finger lines span, it keeps the 5° alone.
    #[test]
    fn the_finger_direction_takes_the_view_from_the_image_line() {
        let r = rig();
        let tip = r.table_to_head(TablePoint::new(0.05, 0.02, 0.10));
        let truth = Vector3::new(0.3, 0.8, 0.35).normalize();
        let behind = HeadPoint::from_na(tip.to_na() - truth * 0.05);
        let eye_tip = |camera| {
            let (at, back) = (
                r.project_head(camera, tip).unwrap(),
                r.project_head(camera, behind).unwrap(),
            );
            HandTip {
                tip: at,
                direction: PixelDirection::new(at.x - back.x, at.y - back.y).unwrap(),
                axis_point: None,
                axis_width_px: None,
                finger: PixelDirection::new(at.x - back.x, at.y - back.y),
            }
        };
        let (lt, rt) = (eye_tip(CameraId::Left), eye_tip(CameraId::Right));
        // The true plane: through the middle eye (the head frame's origin), the tip and
        // the finger; built from the scene, not from the eyes' lines.
        let normal = tip.to_na().coords.cross(&truth).normalize();
        let in_plane = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(normal),
            5f64.to_radians(),
        ) * truth;
        let (c, s) = (8f64.to_radians().cos(), 8f64.to_radians().sin());
        let ranged = in_plane * c + normal * s;
        let degrees = |v: Vector3<f64>| v.angle(&truth).to_degrees();
        let found = Vector3::from(finger_direction(ranged.into(), tip, &lt, &rt).unwrap());
        assert!(degrees(ranged) > 9.0, "{:.2}°", degrees(ranged));
        // 5° and a little for the two eyes' lines standing in for the middle eye's.
        assert!(degrees(found) < 5.3, "{:.2}°", degrees(found));
        assert!(found.dot(&normal).abs() < 0.01, "off the plane: {found:?}");
        // Without a finger line in either eye there is no finger direction.
        let no_line = HandTip { finger: None, ..rt };
        assert_eq!(finger_direction(ranged.into(), tip, &lt, &no_line), None);
        // A ranged direction against the finger's line is not turned into it.
        assert_eq!(finger_direction((-ranged).into(), tip, &lt, &rt), None);
    }

    /// A hand the right eye sees wholly (near its left border, pointing there, its
    /// sleeve hiding the arm) while the left eye sees the arm cross its bottom border:
    /// the right eye's own image would pick the wrong end (seed approximation 2); it
    /// follows the left eye's direction instead.
    #[test]
    fn hand_wholly_in_one_eye_follows_the_other() {
        let m = matcher();
        let direction = (-1.0, -0.6);
        let eye = |tip: PixelPoint, arm_length: f64| {
            let shape = HandShape {
                tip,
                direction,
                arm_length,
            };
            let seg = segment(&[&|x, y| shape.contains(x, y)]);
            let region = region_of(&seg, 1);
            let ends = hand_ends(&seg, &region, WIDTH, HEIGHT, &EndpointConfig::default()).unwrap();
            StereoInput {
                track: 1,
                region,
                hand: Some(ends),
                first_seen: SessionTime(0.0),
            }
        };
        let right_tip = PixelPoint::new(20.0, 250.0);
        let left_tip = PixelPoint::new(90.0, 250.0);
        let (l, r) = (eye(left_tip, 2000.0), eye(right_tip, 40.0));
        let right_ends = r.hand.as_ref().unwrap();
        assert!(right_ends.entry.is_none());
        assert!(
            right_ends.by_nearest_border().direction.x > 0.0,
            "the seed's rule errs here"
        );
        let h = m.range_hand(&l, &r, 0.0).unwrap();
        let near = |a: PixelPoint, b: PixelPoint| (a.x - b.x).hypot(a.y - b.y) <= 5.0;
        assert!(near(h.tip_right, right_tip), "right tip {:?}", h.tip_right);
        assert!(near(h.tip_left, left_tip), "left tip {:?}", h.tip_left);
        assert!((h.tip.z - m.rig().intrinsics.focal_px * 0.12 / 70.0).abs() < 0.05);
    }

    proptest! {
        /// Shuffling either eye's list changes nothing in the output.
        #[test]
        fn matching_is_invariant_to_input_order(
            seed in any::<u64>(),
            drop_left in proptest::option::of(0usize..6),
            drop_right in proptest::option::of(0usize..6),
        ) {
            use rand::seq::SliceRandom;
            use rand::SeedableRng;
            let m = matcher();
            let (mut left, mut right, _) = scene();
            let s = hand_scene(TablePoint::new(0.0, 0.10, 0.06), TablePoint::new(0.03, 0.3, 0.12));
            left.push(StereoInput { track: 50, ..s.left[0].clone() });
            right.push(StereoInput { track: 150, ..s.right[0].clone() });
            if let Some(i) = drop_left { left.remove(i); }
            if let Some(j) = drop_right { right.remove(j); }
            let expected = m.match_pair(SessionTime(0.0), &left, &right).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            left.shuffle(&mut rng);
            right.shuffle(&mut rng);
            let shuffled = m.match_pair(SessionTime(0.0), &left, &right).unwrap();
            prop_assert_eq!(shuffled, expected);
        }
    }
}
