//! What the stereo matcher hands to the situation model: items seen by both eyes,
//! ranged in the head frame, and items seen by one eye only.

use crate::frame::{CameraId, SessionTime};
use crate::geometry::Rig;
use crate::head::HeadAt;
use crate::situation::shape::silhouette::SilhouettePair;
use crate::units::{HeadPoint, Meters, PixelPoint, Rgb8};
use crate::vision::region::Ellipse;
use serde::{Deserialize, Serialize};

/// An object matched across the eyes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectPercept {
    /// Track ids of the 2-D regions it was matched from (the objecters' ids), left and right.
    pub left_track: u32,
    pub right_track: u32,
    /// Triangulated position of the region centres, head frame.
    pub position: HeadPoint,
    /// Half its width at that depth (the regions' widths in both eyes), metres.
    pub radius: Meters,
    /// The virtual middle eye's view of the ellipse (seed 2.3), in the rectified view.
    pub middle: Ellipse,
    pub mean_colour: Rgb8,
    /// Region area in the middle eye, pixels (mean of the two).
    pub area_px: f64,
    /// Region area over its bounding-box area (mean of the two eyes): near π/4 for
    /// round outlines, higher for boxes; one cue of the shape guess.
    pub bbox_fill: f64,
    /// Composite matching cost (lower is a surer match).
    pub match_cost: f64,
    /// Capture time of the first frame either eye saw it (the earlier track's).
    #[serde(default)]
    pub first_seen: SessionTime,
    /// Its regions in both eyes, shared with the segmenters' results (never copied):
    /// what the hull stage carves. `None` where no segmentation came with the items.
    #[serde(skip)]
    pub silhouettes: Option<SilhouettePair>,
}

/// A hand matched across the eyes, ranged by its endpoint (seed 5.2, approximation 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandPercept {
    pub left_track: u32,
    pub right_track: u32,
    /// The fingertip, head frame.
    pub tip: HeadPoint,
    /// The tip in each eye, in the rig's rectified view (the image itself on the ideal rig).
    pub tip_left: PixelPoint,
    pub tip_right: PixelPoint,
    /// A second point along the hand's axis (towards the wrist), head frame, when it
    /// could be ranged: with the tip it gives direction and inclination (seed 4.4).
    pub axis_point: Option<HeadPoint>,
    /// Unit vector from the wrist side towards the tip, head frame.
    pub direction: [f64; 3],
    /// Unit vector along the extended finger towards the tip, head frame: `direction`
    /// turned into the plane the finger's image line spans with the middle eye, when
    /// both eyes fitted the finger's line. `direction` runs to the palm's middle,
    /// beside the finger; this is the ray a pointing finger casts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finger_direction: Option<[f64; 3]>,
    /// The hand's pitch in the head frame (seed 4.4): the angle of the axis-point→tip
    /// vector out of the head's x–y plane, radians, positive when the tip is farther
    /// from the eyes. The situation model re-expresses it against the table.
    pub inclination: Option<f64>,
    /// Half the hand's width across its axis at `axis_point` (the palm's, behind a
    /// pointing finger), metres: the regions' widths there in both eyes at its depth.
    #[serde(default)]
    pub palm_half_width: Option<Meters>,
    pub mean_colour: Rgb8,
    pub match_cost: f64,
    /// Capture time of the first frame either eye saw it (the earlier track's).
    #[serde(default)]
    pub first_seen: SessionTime,
}

/// A region that one eye sees and the other does not (seed 4.2 cases 1 and 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MonoSighting {
    pub camera: CameraId,
    pub track: u32,
    pub centre: PixelPoint,
    pub mean_colour: Rgb8,
    pub area_px: u32,
    pub is_hand: bool,
    /// Capture time of the first frame this eye saw the region.
    #[serde(default)]
    pub first_seen: SessionTime,
}

/// The matcher's output for one stereo pair.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StereoPercepts {
    /// Capture time of the pair (the left frame's; the pair is matched within a tolerance).
    pub t: SessionTime,
    pub objects: Vec<ObjectPercept>,
    pub hands: Vec<HandPercept>,
    pub mono: Vec<MonoSighting>,
    /// The head's pose at the pair's capture time (the stereo stage reads it from the
    /// head feed; the default pose of a fixed rig when none is attached).
    #[serde(default)]
    pub head: HeadAt,
    /// The rig at that pose: what the situation model takes the head-frame points
    /// into the table frame with. `None`: the model's own (rest) rig.
    #[serde(skip)]
    pub rig: Option<Rig>,
}
