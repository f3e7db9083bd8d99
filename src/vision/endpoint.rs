//! The hand's endpoint in one eye (seed 4.3, 5.2 approximation 3).
//!
//! The hand region's pixels are projected on the major axis of its ellipse. The arm
//! enters the image across a border, so the axis is directed away from the end nearer
//! the border the region touches, and the pixel of largest projection is the tip. A
//! second point, the middle of the hand a fixed image distance back along the axis,
//! gives the stereo matcher a second depth for the inclination (seed 4.4).
//!
//! When the region touches no border in one eye (the hand passed wholly into that
//! eye's view) its own image cannot tell the tip from the wrist; seed 5.2 takes the
//! direction from the other eye instead. [`hand_ends`] therefore measures both ends
//! of the axis in one go and [`HandEnds::resolve`] picks one, from the border or from
//! the other eye's direction, so the decision can wait for the stereo match.

use crate::units::PixelPoint;
use crate::vision::region::Region;
use crate::vision::segmenter::Segmentation;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Depth of the band at the tip whose pixels set the tip's position across the axis,
/// blocks. The extreme pixels tie along whole block edges and a rounded fingertip's
/// last block row holds one or two blocks; three rows reach the finger's full width,
/// which halves the worst tip error in the stereo tests against one row.
const TIP_BAND_BLOCKS: f64 = 3.0;

/// `[endpoint]` in config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EndpointConfig {
    /// How far back from the tip along the axis the second (axis) point is taken,
    /// pixels. The same image distance in both eyes lands on the same part of the
    /// hand (the eyes see it at one depth); 60 px is about 10 cm at 0.8 m on the
    /// default rig: the palm, behind a pointing finger.
    pub axis_point_back_px: f64,
    /// How far from the tip the pixels reach that the finger's line is fitted through,
    /// pixels. The line through the tip and the axis point runs to the palm's middle,
    /// beside the finger, which lies along one edge of the palm; the front of the
    /// finger alone is on the finger's own line. 24 px is about 4 cm at 0.8 m on the
    /// default rig: well within the index finger, short of the curled ones.
    pub finger_back_px: f64,
}

impl Default for EndpointConfig {
    fn default() -> Self {
        Self {
            axis_point_back_px: 60.0,
            finger_back_px: 24.0,
        }
    }
}

impl EndpointConfig {
    /// Checks the values, naming the key at fault.
    pub fn validate(&self) -> Result<(), EndpointError> {
        for (key, value) in [
            ("endpoint.axis_point_back_px", self.axis_point_back_px),
            ("endpoint.finger_back_px", self.finger_back_px),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EndpointError::BadConfig { key, value });
            }
        }
        Ok(())
    }
}

/// Why a hand's endpoint could not be found.
#[derive(Debug, Error, PartialEq)]
pub enum EndpointError {
    /// A configuration value out of range.
    #[error("{key} must be a positive number of pixels, got {value}")]
    BadConfig {
        /// The config key.
        key: &'static str,
        /// The value found.
        value: f64,
    },
    /// The segmentation's label grid does not match its stated size.
    #[error(
        "segmentation grid of {grid_width}x{grid_height} blocks of {block} px needs {expected} labels, found {found}"
    )]
    InconsistentSegmentation {
        /// Grid width, blocks.
        grid_width: u32,
        /// Grid height, blocks.
        grid_height: u32,
        /// Block edge, pixels.
        block: u32,
        /// Labels the grid needs.
        expected: usize,
        /// Labels present.
        found: usize,
    },
    /// The region's label cannot name a region of a segmentation's grid.
    #[error("region label {label} is not a segmentation region label (1 to {max})")]
    LabelOutOfRange {
        /// The region's label.
        label: u32,
        /// The largest label a grid holds.
        max: u16,
    },
    /// The segmentation holds no pixel of the region.
    #[error("region {label} has no pixels in the segmentation")]
    EmptyRegion {
        /// The region's label.
        label: u32,
    },
    /// The region's ellipse has a non-finite centre or angle.
    #[error("region {label} has a malformed ellipse (centre {centre:?}, angle {angle})")]
    BadEllipse {
        /// The region's label.
        label: u32,
        /// The ellipse centre.
        centre: PixelPoint,
        /// The ellipse angle, radians.
        angle: f64,
    },
    /// The hand touches no border and no direction from the other eye was given.
    #[error(
        "hand region {label} touches no image border: pass the other eye's direction to find its tip"
    )]
    NoEntryBorder {
        /// The region's label.
        label: u32,
    },
}

/// A unit vector in the pixel frame (x right, y down).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PixelDirection {
    /// Column component.
    pub x: f64,
    /// Row component.
    pub y: f64,
}

impl PixelDirection {
    /// The unit vector along `(x, y)`; `None` for a zero or non-finite vector.
    pub fn new(x: f64, y: f64) -> Option<Self> {
        let n = x.hypot(y);
        (n.is_finite() && n > f64::EPSILON).then(|| Self { x: x / n, y: y / n })
    }

    /// The opposite direction.
    pub fn reversed(self) -> Self {
        Self {
            x: -self.x,
            y: -self.y,
        }
    }

    /// Dot product (the cosine of the angle between two unit vectors).
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y
    }
}

/// A side of the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BorderSide {
    /// Column 0.
    Left,
    /// Row 0.
    Top,
    /// The last column.
    Right,
    /// The last row.
    Bottom,
}

impl BorderSide {
    /// All four sides.
    pub const ALL: [BorderSide; 4] = [
        BorderSide::Left,
        BorderSide::Top,
        BorderSide::Right,
        BorderSide::Bottom,
    ];

    /// Pixels from `p` to this side of a `width × height` image (negative outside).
    fn distance(self, p: PixelPoint, width: u32, height: u32) -> f64 {
        match self {
            BorderSide::Left => p.x,
            BorderSide::Top => p.y,
            BorderSide::Right => (width as f64 - 1.0) - p.x,
            BorderSide::Bottom => (height as f64 - 1.0) - p.y,
        }
    }
}

/// One end of a hand's axis taken as its tip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandTip {
    /// The tip: the region's point of largest projection on the directed axis.
    pub tip: PixelPoint,
    /// Wrist → tip, unit, pixel frame.
    pub direction: PixelDirection,
    /// The middle of the hand `axis_point_back_px` back from the tip along the axis;
    /// `None` when the region is shorter than that there.
    pub axis_point: Option<PixelPoint>,
    /// The region's width across the axis at `axis_point`, pixels: the palm's, behind
    /// a pointing finger. `None` with `axis_point`.
    #[serde(default)]
    pub axis_width_px: Option<f64>,
    /// The finger's own line, wrist → tip, unit, pixel frame: the least-squares line
    /// through the region's pixels within `finger_back_px` of the tip. `None` when the
    /// region is shorter than that or those pixels do not span a line.
    #[serde(default)]
    pub finger: Option<PixelDirection>,
}

/// Both ends of a hand region's major axis, and what the region's own image says
/// about which one is the tip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandEnds {
    /// The tip if the axis points along the ellipse's `major_axis()` (index 0) or
    /// against it (index 1).
    pub candidates: [HandTip; 2],
    /// The border the arm enters across and the candidate that is then the tip;
    /// `None` when the region touches no border.
    pub entry: Option<(BorderSide, usize)>,
    /// The candidate whose opposite end is nearer any image border: seed 5.2's
    /// approximation-2 rule, the last resort when neither eye sees a border crossing.
    pub nearest_border_tip: usize,
}

impl HandEnds {
    /// The tip decided by the border the arm enters across.
    pub fn from_border(&self) -> Option<&HandTip> {
        self.entry.and_then(|(_, i)| self.candidates.get(i))
    }

    /// The candidate whose direction agrees with `direction` (seed 5.2: the other
    /// eye's direction, which the parallel eyes see almost unchanged).
    pub fn aligned_with(&self, direction: PixelDirection) -> &HandTip {
        let [forward, backward] = &self.candidates;
        if forward.direction.dot(direction) >= backward.direction.dot(direction) {
            forward
        } else {
            backward
        }
    }

    /// The tip: from the border, else from the other eye's direction if given.
    pub fn resolve(&self, other_eye: Option<PixelDirection>) -> Option<&HandTip> {
        self.from_border()
            .or_else(|| other_eye.map(|d| self.aligned_with(d)))
    }

    /// The tip by the seed's approximation-2 rule (see `nearest_border_tip`).
    pub fn by_nearest_border(&self) -> &HandTip {
        let [forward, backward] = &self.candidates;
        if self.nearest_border_tip == 0 {
            forward
        } else {
            backward
        }
    }
}

/// Sums over the pixels of one band across the axis.
#[derive(Clone, Copy, Default)]
struct Band {
    along: f64,
    across: f64,
    count: u64,
    least_across: f64,
    most_across: f64,
}

impl Band {
    fn add(&mut self, along: f64, across: f64) {
        if self.count == 0 {
            (self.least_across, self.most_across) = (across, across);
        }
        self.along += along;
        self.across += across;
        self.count += 1;
        self.least_across = self.least_across.min(across);
        self.most_across = self.most_across.max(across);
    }

    /// The band's extent across the axis, pixels (a pixel's own width included).
    fn width(&self) -> Option<f64> {
        (self.count > 0).then_some(self.most_across - self.least_across + 1.0)
    }

    fn mean(&self) -> Option<(f64, f64)> {
        (self.count > 0).then(|| {
            let n = self.count as f64;
            (self.along / n, self.across / n)
        })
    }
}

/// Sums for the least-squares line `across = a + b · along` through a set of pixels.
#[derive(Clone, Copy, Default)]
struct LineFit {
    count: u64,
    along: f64,
    across: f64,
    along_sq: f64,
    along_across: f64,
}

impl LineFit {
    /// Fewer pixels than this (two blocks of the seed's 5 px) fit no line.
    const MIN_PIXELS: u64 = 50;

    fn add(&mut self, along: f64, across: f64) {
        self.count += 1;
        self.along += along;
        self.across += across;
        self.along_sq += along * along;
        self.along_across += along * across;
    }

    /// The slope `b` (across per along); `None` for too few pixels or none spread
    /// along the axis.
    fn slope(&self) -> Option<f64> {
        if self.count < Self::MIN_PIXELS {
            return None;
        }
        let n = self.count as f64;
        let spread = self.along_sq - self.along * self.along / n;
        let co = self.along_across - self.along * self.across / n;
        let b = co / spread;
        (spread > f64::EPSILON && b.is_finite()).then_some(b)
    }
}

fn check_segmentation(seg: &Segmentation) -> Result<(), EndpointError> {
    let expected = seg.grid_width as usize * seg.grid_height as usize;
    if seg.block == 0 || seg.labels.len() != expected {
        return Err(EndpointError::InconsistentSegmentation {
            grid_width: seg.grid_width,
            grid_height: seg.grid_height,
            block: seg.block,
            expected,
            found: seg.labels.len(),
        });
    }
    Ok(())
}

/// The sides a region's box reaches. The segmenter's grid may leave a strip narrower
/// than a block uncovered at the right and bottom, so "reaches" means "within a block".
fn touched_sides(region: &Region, block: u32, width: u32, height: u32) -> Vec<BorderSide> {
    let b = region.bbox;
    let right_end = u64::from(b.x) + u64::from(b.width);
    let bottom_end = u64::from(b.y) + u64::from(b.height);
    BorderSide::ALL
        .into_iter()
        .filter(|side| match side {
            BorderSide::Left => b.x < block,
            BorderSide::Top => b.y < block,
            BorderSide::Right => right_end + u64::from(block) > u64::from(width),
            BorderSide::Bottom => bottom_end + u64::from(block) > u64::from(height),
        })
        .collect()
}

/// Of the two candidates, the one whose opposite end (the wrist end) is nearer the
/// given sides.
fn tip_away_from(
    candidates: &[HandTip; 2],
    sides: &[BorderSide],
    width: u32,
    height: u32,
) -> Option<(BorderSide, usize)> {
    let nearest = |p: PixelPoint| {
        sides
            .iter()
            .map(|&s| (s, s.distance(p, width, height)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    // Candidate 1's tip is candidate 0's wrist end and vice versa.
    let (side0, wrist_of_0) = nearest(candidates[1].tip)?;
    let (side1, wrist_of_1) = nearest(candidates[0].tip)?;
    Some(if wrist_of_0 <= wrist_of_1 {
        (side0, 0)
    } else {
        (side1, 1)
    })
}

/// Both axis ends of the hand `region` (whose pixels `seg` labels) in a
/// `width × height` frame, and which one the arm's border crossing makes the tip.
pub fn hand_ends(
    seg: &Segmentation,
    region: &Region,
    width: u32,
    height: u32,
    config: &EndpointConfig,
) -> Result<HandEnds, EndpointError> {
    config.validate()?;
    check_segmentation(seg)?;
    // Label 0 is the background: never a region.
    let label = u16::try_from(region.label).ok().filter(|&l| l != 0).ok_or(
        EndpointError::LabelOutOfRange {
            label: region.label,
            max: u16::MAX,
        },
    )?;
    let e = &region.ellipse;
    let (ux, uy) = e.major_axis();
    let (cx, cy) = (e.centre.x, e.centre.y);
    if ![cx, cy, ux, uy].iter().all(|v| v.is_finite()) {
        return Err(EndpointError::BadEllipse {
            label: region.label,
            centre: e.centre,
            angle: e.angle,
        });
    }
    // Along the axis and across it (v = u turned a quarter towards +y).
    let coords = |x: u32, y: u32| {
        let (dx, dy) = (f64::from(x) - cx, f64::from(y) - cy);
        (dx * ux + dy * uy, -dx * uy + dy * ux)
    };

    let (mut max_along, mut min_along) = (f64::NEG_INFINITY, f64::INFINITY);
    seg.for_each_pixel(label, |x, y| {
        let (along, _) = coords(x, y);
        max_along = max_along.max(along);
        min_along = min_along.min(along);
    });
    if max_along < min_along {
        return Err(EndpointError::EmptyRegion {
            label: region.label,
        });
    }

    // The tip sits on the finger's centre line, not at an arbitrary one of the tied
    // extreme pixels (a few pixels of column error are centimetres of depth).
    let tip_band = f64::from(seg.block) * TIP_BAND_BLOCKS;
    let half_axis_band = f64::from(seg.block) / 2.0;
    let back = config.axis_point_back_px;
    let ends = [max_along, min_along];
    let signs = [1.0, -1.0];
    let mut tips = [Band::default(); 2];
    let mut axes = [Band::default(); 2];
    seg.for_each_pixel(label, |x, y| {
        let (along, across) = coords(x, y);
        for i in 0..2 {
            // Distance back from end i towards the other end.
            let from_end = (ends[i] - along) * signs[i];
            if from_end <= tip_band {
                tips[i].add(along, across);
            }
            if (from_end - back).abs() <= half_axis_band {
                axes[i].add(along, across);
            }
        }
    });

    // The finger's line: the pixels within `finger_back_px` of each tip.
    let tip_across = [0, 1].map(|i| tips[i].mean().map_or(0.0, |(_, across)| across));
    let finger_reach = config.finger_back_px;
    let mut fingers = [LineFit::default(); 2];
    seg.for_each_pixel(label, |x, y| {
        let (along, across) = coords(x, y);
        for i in 0..2 {
            if (along - ends[i]).hypot(across - tip_across[i]) <= finger_reach {
                fingers[i].add(along, across);
            }
        }
    });

    let to_pixel = |along: f64, across: f64| {
        PixelPoint::new(cx + along * ux - across * uy, cy + along * uy + across * ux)
    };
    let candidate = |i: usize| {
        let direction = PixelDirection {
            x: ux * signs[i],
            y: uy * signs[i],
        };
        let axis_band = (ends[0] - ends[1] > back).then_some(axes[i]);
        // Along the axis by `signs[i]`, across it by the slope (v = u turned towards +y).
        let finger = fingers[i]
            .slope()
            .filter(|_| ends[0] - ends[1] > finger_reach)
            .and_then(|b| PixelDirection::new(signs[i] * (ux - b * uy), signs[i] * (uy + b * ux)));
        HandTip {
            tip: to_pixel(ends[i], tip_across[i]),
            direction,
            axis_point: axis_band
                .and_then(|b| b.mean())
                .map(|(a, c)| to_pixel(a, c)),
            axis_width_px: axis_band.and_then(|b| b.width()),
            finger,
        }
    };
    let candidates = [candidate(0), candidate(1)];

    let sides = touched_sides(region, seg.block, width, height);
    let entry = tip_away_from(&candidates, &sides, width, height);
    let nearest_border_tip = tip_away_from(&candidates, &BorderSide::ALL, width, height)
        .map(|(_, i)| i)
        .unwrap_or(0);
    Ok(HandEnds {
        candidates,
        entry,
        nearest_border_tip,
    })
}

/// The hand's tip in one eye: directed by the border the arm crosses, or, when the
/// hand touches no border, by `other_eye` (the other eye's wrist→tip direction).
pub fn find_tip(
    seg: &Segmentation,
    region: &Region,
    width: u32,
    height: u32,
    config: &EndpointConfig,
    other_eye: Option<PixelDirection>,
) -> Result<HandTip, EndpointError> {
    let ends = hand_ends(seg, region, width, height, config)?;
    ends.resolve(other_eye)
        .copied()
        .ok_or(EndpointError::NoEntryBorder {
            label: region.label,
        })
}

/// Hand shapes drawn into a segmentation, shared by the endpoint and stereo tests.
#[cfg(test)]
pub(crate) mod drawing {
    use super::*;
    use crate::units::Rgb8;
    use crate::vision::region::{Ellipse, PixelBox};

    /// Frame size of the default rig.
    pub const WIDTH: u32 = 720;
    /// Frame size of the default rig.
    pub const HEIGHT: u32 = 480;
    /// The seed's block edge.
    pub const BLOCK: u32 = 5;

    /// A hand pointing from its wrist side towards `tip` along `direction` (pixels):
    /// a finger, a palm and a forearm of `arm_length` pixels behind the palm.
    pub struct HandShape {
        pub tip: PixelPoint,
        pub direction: (f64, f64),
        pub arm_length: f64,
    }

    fn distance_to_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
        let (abx, aby) = (b.0 - a.0, b.1 - a.1);
        let t = (((p.0 - a.0) * abx + (p.1 - a.1) * aby) / (abx * abx + aby * aby)).clamp(0.0, 1.0);
        (p.0 - a.0 - t * abx).hypot(p.1 - a.1 - t * aby)
    }

    impl HandShape {
        /// Whether pixel `(x, y)` is on the hand.
        pub fn contains(&self, x: f64, y: f64) -> bool {
            let n = self.direction.0.hypot(self.direction.1);
            let (dx, dy) = (self.direction.0 / n, self.direction.1 / n);
            let back = |k: f64| (self.tip.x - dx * k, self.tip.y - dy * k);
            let finger = distance_to_segment((x, y), back(6.0), back(40.0)) <= 6.0;
            let palm = distance_to_segment((x, y), back(45.0), back(70.0)) <= 20.0;
            let arm = distance_to_segment((x, y), back(70.0), back(70.0 + self.arm_length)) <= 16.0;
            finger || palm || arm
        }
    }

    /// Rasterises shapes into a block segmentation (a block belongs to a shape when
    /// its centre pixel does: the majority for these smooth outlines), label k for
    /// `shapes[k-1]`, with each region's box and ellipse of second moments.
    pub fn segment(shapes: &[&dyn Fn(f64, f64) -> bool]) -> Segmentation {
        let (gw, gh) = (WIDTH / BLOCK, HEIGHT / BLOCK);
        let mut labels = vec![0u16; (gw * gh) as usize];
        for by in 0..gh {
            for bx in 0..gw {
                let (x, y) = (
                    f64::from(bx * BLOCK + BLOCK / 2),
                    f64::from(by * BLOCK + BLOCK / 2),
                );
                if let Some(k) = shapes.iter().position(|s| s(x, y)) {
                    labels[(by * gw + bx) as usize] = k as u16 + 1;
                }
            }
        }
        let mut seg = Segmentation {
            regions: Vec::new(),
            block: BLOCK,
            grid_width: gw,
            grid_height: gh,
            labels,
            fine: Default::default(),
        };
        seg.regions = (1..=shapes.len() as u32)
            .map(|label| region_of(&seg, label))
            .collect();
        seg
    }

    /// The region record of `label`: area, box, and the ellipse of equal second moments.
    pub fn region_of(seg: &Segmentation, label: u32) -> Region {
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        seg.for_each_pixel(label as u16, |x, y| {
            n += 1.0;
            sx += f64::from(x);
            sy += f64::from(y);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        });
        let (mx, my) = (sx / n, sy / n);
        let (mut cxx, mut cyy, mut cxy) = (0.0, 0.0, 0.0);
        seg.for_each_pixel(label as u16, |x, y| {
            let (dx, dy) = (f64::from(x) - mx, f64::from(y) - my);
            cxx += dx * dx / n;
            cyy += dy * dy / n;
            cxy += dx * dy / n;
        });
        let mean = (cxx + cyy) / 2.0;
        let spread = (((cxx - cyy) / 2.0).powi(2) + cxy * cxy).sqrt();
        let mut angle = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
        if angle <= -std::f64::consts::FRAC_PI_2 {
            angle += std::f64::consts::PI;
        }
        Region {
            label,
            area_px: n as u32,
            bbox: PixelBox {
                x: x0,
                y: y0,
                width: x1 - x0 + 1,
                height: y1 - y0 + 1,
            },
            ellipse: Ellipse {
                centre: PixelPoint::new(mx, my),
                major: 4.0 * (mean + spread).sqrt(),
                minor: 4.0 * (mean - spread).max(0.0).sqrt(),
                angle,
            },
            mean_colour: Rgb8::new(200, 150, 120),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::drawing::{BLOCK, HEIGHT, HandShape, WIDTH, segment};
    use super::*;

    const FAR: f64 = 1000.0;

    fn hand_segmentation(shape: &HandShape) -> Segmentation {
        segment(&[&|x, y| shape.contains(x, y)])
    }

    fn unit(d: (f64, f64)) -> PixelDirection {
        PixelDirection::new(d.0, d.1).unwrap()
    }

    /// The tip within a block of the drawn fingertip, the direction within 3°, and the
    /// axis point on the palm, the configured distance back.
    fn assert_tip(found: &HandTip, shape: &HandShape) {
        let d = unit(shape.direction);
        let err = (found.tip.x - shape.tip.x).hypot(found.tip.y - shape.tip.y);
        assert!(
            err <= f64::from(BLOCK),
            "tip {:?}, drawn {:?}",
            found.tip,
            shape.tip
        );
        assert!(
            found.direction.dot(d) > 3f64.to_radians().cos(),
            "direction {:?}",
            found.direction
        );
        let axis = found.axis_point.expect("an axis point on a hand this long");
        let back = EndpointConfig::default().axis_point_back_px;
        let expected = PixelPoint::new(shape.tip.x - d.x * back, shape.tip.y - d.y * back);
        let axis_err = (axis.x - expected.x).hypot(axis.y - expected.y);
        assert!(
            axis_err <= 2.0 * f64::from(BLOCK),
            "axis point {axis:?}, expected {expected:?}"
        );
    }

    #[test]
    fn tip_of_hands_entering_from_each_border_and_diagonally() {
        let cases = [
            (
                "top",
                PixelPoint::new(350.0, 300.0),
                (0.15, 1.0),
                BorderSide::Top,
            ),
            (
                "bottom",
                PixelPoint::new(400.0, 150.0),
                (-0.1, -1.0),
                BorderSide::Bottom,
            ),
            (
                "left",
                PixelPoint::new(420.0, 250.0),
                (1.0, 0.2),
                BorderSide::Left,
            ),
            (
                "right",
                PixelPoint::new(300.0, 220.0),
                (-1.0, -0.1),
                BorderSide::Right,
            ),
            (
                "top-left",
                PixelPoint::new(380.0, 300.0),
                (1.0, 1.0),
                BorderSide::Top,
            ),
            (
                "bottom-right",
                PixelPoint::new(300.0, 200.0),
                (-1.0, -0.8),
                BorderSide::Bottom,
            ),
        ];
        for (name, tip, direction, side) in cases {
            let shape = HandShape {
                tip,
                direction,
                arm_length: FAR,
            };
            let seg = hand_segmentation(&shape);
            let region = &seg.regions[0];
            let ends = hand_ends(&seg, region, WIDTH, HEIGHT, &EndpointConfig::default())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let found = ends
                .from_border()
                .unwrap_or_else(|| panic!("{name}: no border"));
            assert_tip(found, &shape);
            let entry_side = ends.entry.map(|(s, _)| s);
            if name.contains('-') {
                // Diagonal: the arm leaves across one of the corner's two sides.
                assert!(entry_side.is_some(), "{name}");
            } else {
                assert_eq!(entry_side, Some(side), "{name}");
            }
            // The other eye's direction never overrides a border crossing.
            let found_again = find_tip(
                &seg,
                region,
                WIDTH,
                HEIGHT,
                &EndpointConfig::default(),
                Some(unit(direction).reversed()),
            )
            .unwrap();
            assert_eq!(&found_again, found, "{name}");
        }
    }

    /// A hand wholly in view near the right border, pointing at it: the seed's
    /// approximation-2 rule (the end nearer a border is the wrist) picks the wrong end;
    /// the other eye's direction picks the right one, and without it there is no guess.
    #[test]
    fn hand_wholly_in_view_takes_the_other_eyes_direction() {
        let shape = HandShape {
            tip: PixelPoint::new(680.0, 240.0),
            direction: (1.0, 0.05),
            arm_length: 60.0,
        };
        let seg = hand_segmentation(&shape);
        let region = &seg.regions[0];
        let config = EndpointConfig::default();
        let ends = hand_ends(&seg, region, WIDTH, HEIGHT, &config).unwrap();
        assert_eq!(ends.entry, None);
        assert_eq!(
            find_tip(&seg, region, WIDTH, HEIGHT, &config, None),
            Err(EndpointError::NoEntryBorder { label: 1 })
        );
        let wrong = ends.by_nearest_border();
        assert!(wrong.direction.dot(unit(shape.direction)) < 0.0);

        // The other eye sees the arm cross its border, at a slightly different angle.
        let other_eye = unit((1.0, 0.12));
        let found = find_tip(&seg, region, WIDTH, HEIGHT, &config, Some(other_eye)).unwrap();
        assert_tip(&found, &shape);
        assert_eq!(ends.resolve(Some(other_eye)), Some(&found));
    }

    /// A finger along one edge of the palm (as the synthetic hand's index finger lies):
    /// the ellipse's axis, which runs to the palm's middle, is turned off the finger;
    /// the line fitted through the pixels near the tip is the finger's.
    #[test]
    fn the_finger_line_follows_a_finger_beside_the_palm_middle() {
        let (tip, d) = (PixelPoint::new(360.0, 300.0), unit((0.3, 1.0)));
        // The palm's middle 14 px to the finger's side.
        let side = (-d.y, d.x);
        let back = |k: f64, s: f64| (tip.x - d.x * k + side.0 * s, tip.y - d.y * k + side.1 * s);
        let near = |p: (f64, f64), a: (f64, f64), b: (f64, f64), r: f64| {
            let (abx, aby) = (b.0 - a.0, b.1 - a.1);
            let t =
                (((p.0 - a.0) * abx + (p.1 - a.1) * aby) / (abx * abx + aby * aby)).clamp(0.0, 1.0);
            (p.0 - a.0 - t * abx).hypot(p.1 - a.1 - t * aby) <= r
        };
        let hand = |x: f64, y: f64| {
            near((x, y), back(6.0, 0.0), back(50.0, 0.0), 7.0)
                || near((x, y), back(55.0, 14.0), back(90.0, 14.0), 20.0)
                || near((x, y), back(90.0, 14.0), back(FAR, 14.0), 16.0)
        };
        let seg = segment(&[&hand]);
        let found = find_tip(
            &seg,
            &seg.regions[0],
            WIDTH,
            HEIGHT,
            &EndpointConfig::default(),
            None,
        )
        .unwrap();
        let finger = found.finger.expect("a finger line");
        let degrees = |a: PixelDirection| a.dot(d).clamp(-1.0, 1.0).acos().to_degrees();
        assert!(
            degrees(finger) < 3.0,
            "finger line {finger:?}: {:.1}°",
            degrees(finger)
        );
        // The tip → axis point line runs to the palm's middle, off the finger.
        let axis = found.axis_point.unwrap();
        let to_tip = PixelDirection::new(found.tip.x - axis.x, found.tip.y - axis.y).unwrap();
        assert!(
            degrees(to_tip) > 6.0,
            "tip − axis point: {:.1}°",
            degrees(to_tip)
        );
    }

    #[test]
    fn short_region_has_no_axis_point() {
        let shape = HandShape {
            tip: PixelPoint::new(360.0, 40.0),
            direction: (0.0, 1.0),
            arm_length: FAR,
        };
        let seg = hand_segmentation(&shape);
        let config = EndpointConfig {
            axis_point_back_px: 5000.0,
            ..EndpointConfig::default()
        };
        let found = find_tip(&seg, &seg.regions[0], WIDTH, HEIGHT, &config, None).unwrap();
        assert_eq!(found.axis_point, None);
        assert!((found.tip.y - 40.0).abs() <= f64::from(BLOCK));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let shape = HandShape {
            tip: PixelPoint::new(360.0, 300.0),
            direction: (0.0, 1.0),
            arm_length: FAR,
        };
        let seg = hand_segmentation(&shape);
        let config = EndpointConfig::default();
        let mut region = seg.regions[0].clone();
        region.label = 2;
        assert_eq!(
            hand_ends(&seg, &region, WIDTH, HEIGHT, &config),
            Err(EndpointError::EmptyRegion { label: 2 })
        );
        region.label = 70_000;
        assert!(matches!(
            hand_ends(&seg, &region, WIDTH, HEIGHT, &config),
            Err(EndpointError::LabelOutOfRange { label: 70_000, .. })
        ));
        region.label = 1;
        region.ellipse.angle = f64::NAN;
        assert!(matches!(
            hand_ends(&seg, &region, WIDTH, HEIGHT, &config),
            Err(EndpointError::BadEllipse { label: 1, .. })
        ));
        let mut short = seg.clone();
        short.labels.truncate(10);
        let e = hand_ends(&short, &seg.regions[0], WIDTH, HEIGHT, &config).unwrap_err();
        assert_eq!(
            e.to_string(),
            "segmentation grid of 144x96 blocks of 5 px needs 13824 labels, found 10"
        );
        let bad = EndpointConfig {
            axis_point_back_px: -1.0,
            ..EndpointConfig::default()
        };
        assert!(matches!(
            hand_ends(&seg, &seg.regions[0], WIDTH, HEIGHT, &bad),
            Err(EndpointError::BadConfig { .. })
        ));
    }
}
