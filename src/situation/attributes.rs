//! What a dialogue needs to speak of an object: a colour name decided in a perceptual
//! colour space (CIE LCh), a size class from its width in centimetres, a shape guess
//! from the outline, and position words.
//!
//! Colour naming uses hue sectors of CIE LCh(ab) with chroma and lightness rules rather
//! than nearest-RGB prototypes: shading (a darker or lighter variant of one paint)
//! moves a colour mostly along lightness and chroma and keeps its LCh hue within a few
//! degrees, so a red ball in the hand's shadow is still red.

use crate::geometry::Rig;
use crate::situation::moment::{ColourName, ObjectId, ObjectState, Shape, SizeClass};
use crate::units::{Meters, Rgb8, TablePoint};
use crate::vision::region::Ellipse;
use nalgebra::Vector3;
use palette::color_difference::Ciede2000;
use palette::white_point::D65;
use palette::{IntoColor, Lab, Lch, Srgb};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_4;

/// A colour's CIE L*a*b* coordinates (D65), the space distances are measured in.
pub fn to_lab(colour: Rgb8) -> Lab<D65, f64> {
    Srgb::new(colour.r, colour.g, colour.b)
        .into_format::<f64>()
        .into_linear()
        .into_color()
}

/// A colour's CIE LCh(ab) coordinates (D65): lightness, chroma and hue.
pub fn to_lch(colour: Rgb8) -> Lch<D65, f64> {
    to_lab(colour).into_color()
}

/// Perceptual difference of two colours, CIEDE2000 ΔE (about 1 is just noticeable).
pub fn delta_e(a: Rgb8, b: Rgb8) -> f64 {
    to_lab(a).difference(to_lab(b))
}

/// A typical sRGB colour for a colour name: what an imagined object of that colour is
/// drawn with (it names back to the same colour).
pub fn prototype(name: ColourName) -> Rgb8 {
    match name {
        ColourName::Red => Rgb8::new(0xc8, 0x22, 0x1e),
        ColourName::Orange => Rgb8::new(0xff, 0x80, 0x00),
        ColourName::Yellow => Rgb8::new(0xe8, 0xca, 0x2c),
        ColourName::Green => Rgb8::new(0x2e, 0x9e, 0x4a),
        ColourName::Blue => Rgb8::new(0x2e, 0x52, 0xd4),
        ColourName::Purple => Rgb8::new(0x80, 0x28, 0xa0),
        ColourName::Pink => Rgb8::new(0xff, 0x69, 0xb4),
        ColourName::Brown => Rgb8::new(0x8b, 0x45, 0x13),
        ColourName::White => Rgb8::new(0xf4, 0xf4, 0xf0),
        ColourName::Grey => Rgb8::new(0x80, 0x80, 0x80),
        ColourName::Black => Rgb8::new(0x15, 0x15, 0x15),
    }
}

/// Hue sectors of LCh, by the hue (degrees) where each begins; a sector ends where the
/// next begins and the last wraps round to the first. Placed from the LCh hues of
/// typical paints: red ≈ 35°, orange ≈ 60°, yellow ≈ 95°, green ≈ 145°, blue ≈ 295°
/// (pure #0000ff is 306°), purple ≈ 320°, pink ≈ 350°.
const HUE_SECTORS: [(f64, ColourName); 7] = [
    (15.0, ColourName::Red),
    (48.0, ColourName::Orange),
    (78.0, ColourName::Yellow),
    (110.0, ColourName::Green),
    (200.0, ColourName::Blue),
    (310.0, ColourName::Purple),
    (340.0, ColourName::Pink),
];
/// Below this chroma a colour has no usable hue: white, grey or black.
const ACHROMATIC_CHROMA: f64 = 12.0;
/// Achromatic colours at least this light are white.
const WHITE_LIGHTNESS: f64 = 80.0;
/// Achromatic colours darker than this are black.
const BLACK_LIGHTNESS: f64 = 22.0;
/// An orange-hued colour darker than this is brown (brown is dark orange).
const BROWN_LIGHTNESS: f64 = 45.0;
/// A hue this far (degrees) from a sector boundary is named with full confidence.
const HUE_SOFT_DEG: f64 = 10.0;
/// A chroma this far from the achromatic limit is decided with full confidence.
const CHROMA_SOFT: f64 = 8.0;
/// A lightness this far from a lightness rule's limit is decided with full confidence.
const LIGHTNESS_SOFT: f64 = 8.0;

/// A colour name and how sure it is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColourGuess {
    /// The basic colour term.
    pub name: ColourName,
    /// 0.5 on a boundary between two names (a coin toss), 1.0 well inside one.
    pub confidence: f64,
}

/// Names a colour (an object's mean colour): hue sector in LCh, with chroma and
/// lightness rules for white, grey, black and brown. The confidence is set by the
/// decision nearest its limit (hue to a sector boundary, chroma to the achromatic
/// limit, lightness to the brown/white/black limits).
pub fn name_colour(colour: Rgb8) -> ColourGuess {
    let lch = to_lch(colour);
    let (lightness, chroma) = (lch.l, lch.chroma);
    let chroma_margin = (chroma - ACHROMATIC_CHROMA).abs() / CHROMA_SOFT;
    if chroma < ACHROMATIC_CHROMA {
        let (name, lightness_margin) = if lightness >= WHITE_LIGHTNESS {
            (ColourName::White, lightness - WHITE_LIGHTNESS)
        } else if lightness < BLACK_LIGHTNESS {
            (ColourName::Black, BLACK_LIGHTNESS - lightness)
        } else {
            let to_limit = (WHITE_LIGHTNESS - lightness).min(lightness - BLACK_LIGHTNESS);
            (ColourName::Grey, to_limit)
        };
        return ColourGuess {
            name,
            confidence: confidence_from(chroma_margin.min(lightness_margin / LIGHTNESS_SOFT)),
        };
    }
    let hue = lch.hue.into_positive_degrees();
    let (sector, hue_margin) = hue_sector(hue);
    let mut margin = chroma_margin.min(hue_margin / HUE_SOFT_DEG);
    let name = if sector == ColourName::Orange {
        margin = margin.min((lightness - BROWN_LIGHTNESS).abs() / LIGHTNESS_SOFT);
        if lightness < BROWN_LIGHTNESS {
            ColourName::Brown
        } else {
            ColourName::Orange
        }
    } else {
        sector
    };
    ColourGuess {
        name,
        confidence: confidence_from(margin),
    }
}

/// The sector a hue (degrees, 0..360) falls in and its distance to the nearer boundary.
fn hue_sector(hue: f64) -> (ColourName, f64) {
    let count = HUE_SECTORS.len();
    for index in 0..count {
        let (start, name) = HUE_SECTORS[index];
        let (end, _) = HUE_SECTORS[(index + 1) % count];
        let width = (end - start).rem_euclid(360.0);
        let into = (hue - start).rem_euclid(360.0);
        if into < width {
            return (name, into.min(width - into));
        }
    }
    // The sectors cover the circle; a NaN hue lands here.
    (ColourName::Grey, 0.0)
}

/// Maps a margin in "soft widths" (0 on the limit, ≥ 1 well clear) to 0.5..=1.0.
fn confidence_from(margin: f64) -> f64 {
    0.5 + 0.5 * margin.clamp(0.0, 1.0)
}

/// Objects narrower than this (diameter or edge) are small, metres.
pub const SMALL_BELOW_M: f64 = 0.045;
/// Objects wider than this are large; in between they are medium, metres.
pub const LARGE_ABOVE_M: f64 = 0.065;

/// The size class of an object of this radius (half its width as both eyes measure
/// it), by centimetres (docs/EVENTS.md, "Sizes"): one scale for every scene, so a 7 cm
/// ball is large and a 5 cm box medium wherever they stand, and "the small one" means
/// the same thing before and after another object arrives.
pub fn size_class(radius: Meters) -> SizeClass {
    let width = 2.0 * radius.0;
    if !width.is_finite() {
        SizeClass::Medium
    } else if width < SMALL_BELOW_M {
        SizeClass::Small
    } else if width > LARGE_ABOVE_M {
        SizeClass::Large
    } else {
        SizeClass::Medium
    }
}

/// Points sampled round each of a cylinder's two rims for its outline.
const RIM_SAMPLES: usize = 24;

/// How much wider than the object itself its outline is across the middle eye's image,
/// for an object of `shape` and `size` centred at `centre`: the outline's width in
/// pixels over `size` × focal length / depth of the centre. A box's near edge and a
/// cylinder's near rim are nearer the eyes than its centre, and off the image's middle
/// a side face shows too, so their outlines are wider than they are (a 5 cm box looks
/// 5.6 cm wide at the depth of its centre); a ball's outline is its width. Dividing a
/// width measured at the centre's depth by this gives the object's size.
pub fn outline_width_factor(rig: &Rig, centre: TablePoint, size: Meters, shape: Shape) -> f64 {
    let h = size.0 / 2.0;
    let c = centre.to_na();
    let corners: Vec<Vector3<f64>> = match shape {
        Shape::Box => (0..8)
            .map(|i| {
                let sign = |bit: usize| if i & bit == 0 { -h } else { h };
                Vector3::new(sign(1), sign(2), sign(4))
            })
            .collect(),
        Shape::Cylinder => (0..2 * RIM_SAMPLES)
            .map(|i| {
                let angle = std::f64::consts::TAU * (i % RIM_SAMPLES) as f64 / RIM_SAMPLES as f64;
                let z = if i < RIM_SAMPLES { -h } else { h };
                Vector3::new(h * angle.cos(), h * angle.sin(), z)
            })
            .collect(),
        Shape::Ball | Shape::Other | Shape::Unknown => return 1.0,
    };
    let depth = rig.table_to_head(centre).z;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for corner in corners {
        let p = rig.table_to_head(TablePoint::from_na(c + corner));
        if p.z <= f64::EPSILON {
            return 1.0;
        }
        let x = p.x / p.z;
        lo = lo.min(x);
        hi = hi.max(x);
    }
    let factor = (hi - lo) * depth / size.0;
    if factor.is_finite() && factor > 0.0 {
        factor
    } else {
        1.0
    }
}

/// Outlines whose minor/major axis ratio is at least this are round: their ellipse
/// angle says nothing, and a ball looks like this from any side.
const ROUND_AXIS_RATIO: f64 = 0.85;
/// A round outline whose box fill is within this of π/4 (a disc's) is a ball.
const BALL_FILL_TOLERANCE: f64 = 0.06;
/// Where an elongated outline sits between a filled ellipse (0) and a filled rectangle
/// (1) of the same moments: above this it is a box; below, rounded ends make it a
/// cylinder (a standing cylinder seen from above-front is a rectangle with rounded
/// top and bottom, about halfway).
const BOX_RECTANGULARITY: f64 = 0.75;
/// Below this the two outline hypotheses predict nearly the same fill: no guess.
const MIN_HYPOTHESIS_SEPARATION: f64 = 0.04;
/// Guesses less sure than this are reported as `Unknown`.
const MIN_SHAPE_CONFIDENCE: f64 = 0.3;
/// The cues are weak (see [`guess_shape`]): no guess is ever surer than this.
const MAX_SHAPE_CONFIDENCE: f64 = 0.8;
/// A filled rectangle of side `L` has second-moment axis length `4·L/√12`; this undoes it.
const RECTANGLE_SIDE_PER_AXIS: f64 = 0.866_025_403_784_438_6; // √12 / 4

/// A shape and how sure it is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeGuess {
    /// The guessed shape (`Unknown` when the cues do not decide).
    pub shape: Shape,
    /// 0..=`MAX_SHAPE_CONFIDENCE` (0.8): the cues never make a shape certain.
    pub confidence: f64,
}

/// Guesses a shape from the outline cues a percept carries: the ellipse of the
/// region's second moments (`middle`) and the region's area over its axis-aligned
/// bounding box (`bbox_fill`).
///
/// For the ellipse's axes and angle, a filled ellipse and a filled rectangle with the
/// same moments predict different box fills; where the observed fill falls between
/// them says how rectangular the outline is. Round outlines (axis ratio ≥ 0.85) have no
/// usable angle: a fill near π/4 is a ball, one clearly off it a box.
///
/// Reliability: ball against not-ball is fair (a sphere's outline is round from any
/// side); box against cylinder is weak (it rests on the corners of the outline, which
/// 5×5-pixel blocks blur), and a square box turned by about 8° in the image has a
/// disc's box fill, so it can pass for a ball. Confidences are capped at 0.8 and
/// guesses under 0.3 are `Unknown`.
pub fn guess_shape(middle: &Ellipse, bbox_fill: f64) -> ShapeGuess {
    let unknown = ShapeGuess {
        shape: Shape::Unknown,
        confidence: 0.0,
    };
    let valid = middle.major.is_finite()
        && middle.minor.is_finite()
        && middle.angle.is_finite()
        && middle.major > 0.0
        && middle.minor > 0.0
        && bbox_fill.is_finite()
        && bbox_fill > 0.0
        && bbox_fill <= 1.0;
    if !valid {
        return unknown;
    }
    let axis_ratio = (middle.minor / middle.major).min(1.0);
    let (shape, confidence) = if axis_ratio >= ROUND_AXIS_RATIO {
        let off_disc = (bbox_fill - FRAC_PI_4).abs();
        if off_disc <= BALL_FILL_TOLERANCE {
            (Shape::Ball, 1.0 - off_disc / BALL_FILL_TOLERANCE * 0.5)
        } else {
            (
                Shape::Box,
                ((off_disc - BALL_FILL_TOLERANCE) / BALL_FILL_TOLERANCE).min(1.0),
            )
        }
    } else {
        let (ellipse_fill, rectangle_fill) = predicted_fills(middle);
        let separation = rectangle_fill - ellipse_fill;
        if separation.abs() < MIN_HYPOTHESIS_SEPARATION {
            return unknown;
        }
        let rectangularity = (bbox_fill - ellipse_fill) / separation;
        let margin = (rectangularity - BOX_RECTANGULARITY).abs() / (1.0 - BOX_RECTANGULARITY);
        if rectangularity > BOX_RECTANGULARITY {
            (Shape::Box, margin.min(1.0))
        } else {
            (Shape::Cylinder, margin.min(1.0))
        }
    };
    let confidence = confidence.clamp(0.0, 1.0) * MAX_SHAPE_CONFIDENCE;
    if confidence < MIN_SHAPE_CONFIDENCE {
        return ShapeGuess {
            shape: Shape::Unknown,
            confidence,
        };
    }
    ShapeGuess { shape, confidence }
}

/// Box fills predicted for a filled ellipse and for a filled rectangle with the
/// ellipse's second moments, at its angle.
fn predicted_fills(e: &Ellipse) -> (f64, f64) {
    let (cos, sin) = (e.angle.cos().abs(), e.angle.sin().abs());
    let (a, b) = (e.major / 2.0, e.minor / 2.0);
    let ellipse_box = (2.0 * (a * a * cos * cos + b * b * sin * sin).sqrt())
        * (2.0 * (a * a * sin * sin + b * b * cos * cos).sqrt());
    let ellipse_fill = std::f64::consts::PI * a * b / ellipse_box;
    let (long, short) = (
        e.major * RECTANGLE_SIDE_PER_AXIS,
        e.minor * RECTANGLE_SIDE_PER_AXIS,
    );
    let rectangle_box = (long * cos + short * sin) * (long * sin + short * cos);
    (ellipse_fill, long * short / rectangle_box)
}

/// Whose left and right, near and far: the robot's (it sits at −y looking towards +y)
/// or the human's (opposite, facing the robot).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Viewpoint {
    /// The robot's own left and right.
    Robot,
    /// The human's, across the table: the robot's left is the human's right.
    Human,
}

/// Position words a dialogue uses for places on the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionWord {
    /// Towards the speaker's left hand.
    Left,
    /// Towards the speaker's right hand.
    Right,
    /// Close to the speaker of the viewpoint.
    Near,
    /// Away from the speaker of the viewpoint.
    Far,
}

impl PositionWord {
    /// The word as said.
    pub fn as_str(self) -> &'static str {
        match self {
            PositionWord::Left => "left",
            PositionWord::Right => "right",
            PositionWord::Near => "near",
            PositionWord::Far => "far",
        }
    }

    /// The table-frame horizontal direction the word points to, for a viewpoint.
    fn direction(self, viewpoint: Viewpoint) -> (f64, f64) {
        let toward = match self {
            PositionWord::Right => (1.0, 0.0),
            PositionWord::Left => (-1.0, 0.0),
            PositionWord::Far => (0.0, 1.0),
            PositionWord::Near => (0.0, -1.0),
        };
        match viewpoint {
            Viewpoint::Robot => toward,
            Viewpoint::Human => (-toward.0, -toward.1),
        }
    }
}

/// Within this distance of the table centre line (metres) a place is neither left nor
/// right (nor near nor far).
pub const CENTRE_BAND_M: f64 = 0.05;
/// "The left one" picks the leftmost object only when it is at least this much
/// (metres) farther left than the next: otherwise the words do not single one out.
pub const SINGLE_OUT_MARGIN_M: f64 = 0.03;

/// The words that fit a table point from a viewpoint, lateral word first. A point in
/// the centre band of an axis gets no word for that axis.
pub fn position_words(p: TablePoint, viewpoint: Viewpoint) -> Vec<PositionWord> {
    [
        [PositionWord::Left, PositionWord::Right],
        [PositionWord::Near, PositionWord::Far],
    ]
    .into_iter()
    .filter_map(|pair| {
        pair.into_iter()
            .find(|word| extent(p, *word, viewpoint) > CENTRE_BAND_M)
    })
    .collect()
}

/// How far a point lies in a word's direction from the table centre, metres.
fn extent(p: TablePoint, word: PositionWord, viewpoint: Viewpoint) -> f64 {
    let (dx, dy) = word.direction(viewpoint);
    p.x * dx + p.y * dy
}

/// The object a position word singles out among `objects` ("the left one"): the one
/// farthest in the word's direction, if it leads the next by `SINGLE_OUT_MARGIN_M`.
pub fn single_out(
    objects: &[ObjectState],
    word: PositionWord,
    viewpoint: Viewpoint,
) -> Option<ObjectId> {
    let mut ranked: Vec<(f64, ObjectId)> = objects
        .iter()
        .map(|o| (extent(o.position, word, viewpoint), o.id))
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    match ranked.as_slice() {
        [] => None,
        [(_, only)] => Some(*only),
        [(first, id), (second, _), ..] => (first - second >= SINGLE_OUT_MARGIN_M).then_some(*id),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::PixelPoint;

    fn hex(s: &str) -> Rgb8 {
        Rgb8::from_hex(s).unwrap()
    }

    /// A shading factor on every channel (a shadow or a highlight), saturating.
    fn shade(c: Rgb8, k: f64) -> Rgb8 {
        let f = |v: u8| (v as f64 * k).round().clamp(0.0, 255.0) as u8;
        Rgb8::new(f(c.r), f(c.g), f(c.b))
    }

    /// A warm camera tint: more red, less blue.
    fn tint(c: Rgb8) -> Rgb8 {
        let f = |v: u8, k: f64| (v as f64 * k).round().clamp(0.0, 255.0) as u8;
        Rgb8::new(f(c.r, 1.08), c.g, f(c.b, 0.88))
    }

    #[test]
    fn palette_colours_keep_their_names_under_shading_and_tint() {
        let palette = [
            ("#c8221e", ColourName::Red),
            ("#2e9e4a", ColourName::Green),
            ("#2e52d4", ColourName::Blue),
            ("#e8ca2c", ColourName::Yellow),
        ];
        for (code, expected) in palette {
            let base = hex(code);
            for k in [0.45, 0.6, 0.8, 1.0, 1.15, 1.3] {
                for colour in [shade(base, k), tint(shade(base, k))] {
                    let guess = name_colour(colour);
                    assert_eq!(guess.name, expected, "{code} shaded ×{k}: {colour:?}");
                    assert!(guess.confidence > 0.8, "{code} ×{k}: {guess:?}");
                }
            }
        }
    }

    #[test]
    fn other_basic_colours() {
        let cases = [
            ("#ff8000", ColourName::Orange),
            ("#8b4513", ColourName::Brown),
            ("#800080", ColourName::Purple),
            ("#ff69b4", ColourName::Pink),
            ("#f4f4f0", ColourName::White),
            ("#808080", ColourName::Grey),
            ("#151515", ColourName::Black),
        ];
        for (code, expected) in cases {
            assert_eq!(name_colour(hex(code)).name, expected, "{code}");
        }
    }

    #[test]
    fn prototypes_name_back_to_their_colour() {
        for name in ColourName::ALL {
            let guess = name_colour(prototype(name));
            assert_eq!(guess.name, name);
            assert!(guess.confidence > 0.8, "{name:?}: {guess:?}");
        }
    }

    #[test]
    fn borderline_hue_has_low_confidence() {
        // Pure #0000ff sits at LCh hue 306°, 4° from the blue/purple boundary.
        let pure_blue = name_colour(Rgb8::new(0, 0, 255));
        assert_eq!(pure_blue.name, ColourName::Blue);
        assert!(pure_blue.confidence < 0.75, "{pure_blue:?}");
        // A red-orange halfway between the two.
        let between = name_colour(hex("#e0501a"));
        assert!(between.confidence < 0.7, "{between:?}");
        assert!(name_colour(hex("#c8221e")).confidence > 0.9);
    }

    #[test]
    fn delta_e_orders_differences() {
        let red = hex("#c8221e");
        assert!(delta_e(red, red) < 1e-9);
        assert!(delta_e(red, shade(red, 0.8)) < delta_e(red, hex("#2e9e4a")));
        assert!(delta_e(red, hex("#2e52d4")) > 40.0);
    }

    #[test]
    fn outline_width_factor_undoes_a_box_s_near_edge_and_side() {
        use crate::geometry::RigConfig;
        let rig = Rig::from_config(&RigConfig::default()).unwrap();
        let at = TablePoint::new(0.06, 0.03, 0.025);
        let size = Meters(0.05);
        assert_eq!(outline_width_factor(&rig, at, size, Shape::Ball), 1.0);
        let cube = outline_width_factor(&rig, at, size, Shape::Box);
        let cylinder = outline_width_factor(&rig, at, size, Shape::Cylinder);
        // Both outlines are wider than the object, the cube's most (its corners).
        assert!(cube > cylinder && cylinder > 1.0, "{cube} {cylinder}");
        assert!(cube < 1.25, "{cube}");
        // Off to the side a face more shows.
        let aside = outline_width_factor(&rig, TablePoint::new(0.2, 0.03, 0.025), size, Shape::Box);
        assert!(aside > cube, "{aside} {cube}");
    }

    #[test]
    fn size_classes_follow_centimetres() {
        let m = Meters;
        assert_eq!(size_class(m(0.02)), SizeClass::Small);
        assert_eq!(size_class(m(0.0224)), SizeClass::Small);
        assert_eq!(size_class(m(0.025)), SizeClass::Medium);
        assert_eq!(size_class(m(0.03)), SizeClass::Medium);
        assert_eq!(size_class(m(0.0325)), SizeClass::Medium);
        assert_eq!(size_class(m(0.035)), SizeClass::Large);
        assert_eq!(size_class(m(f64::NAN)), SizeClass::Medium);
    }

    /// Region statistics of a rasterised shape, as the segmenter computes them: the
    /// ellipse of the pixels' second moments and the area over the bounding box.
    fn outline_cues(inside: impl Fn(f64, f64) -> bool, extent: i32) -> (Ellipse, f64) {
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        let mut pixels = Vec::new();
        for y in -extent..=extent {
            for x in -extent..=extent {
                if inside(x as f64, y as f64) {
                    pixels.push((x as f64, y as f64));
                    n += 1.0;
                    sx += x as f64;
                    sy += y as f64;
                }
            }
        }
        let (mx, my) = (sx / n, sy / n);
        let (mut cxx, mut cyy, mut cxy) = (0.0, 0.0, 0.0);
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in &pixels {
            cxx += (x - mx).powi(2) / n;
            cyy += (y - my).powi(2) / n;
            cxy += (x - mx) * (y - my) / n;
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let half_trace = (cxx + cyy) / 2.0;
        let root = (((cxx - cyy) / 2.0).powi(2) + cxy * cxy).sqrt();
        let ellipse = Ellipse {
            centre: PixelPoint::new(mx, my),
            major: 4.0 * (half_trace + root).sqrt(),
            minor: 4.0 * (half_trace - root).sqrt(),
            angle: 0.5 * (2.0 * cxy).atan2(cxx - cyy),
        };
        (ellipse, n / ((x1 - x0 + 1.0) * (y1 - y0 + 1.0)))
    }

    #[test]
    fn shape_guesses_from_rasterised_outlines() {
        // A ball: a disc of radius 25 px.
        let (e, fill) = outline_cues(|x, y| x * x + y * y <= 625.0, 30);
        assert_eq!(guess_shape(&e, fill).shape, Shape::Ball, "{e:?} {fill}");
        // A box from above-front: a 50 × 69 px rectangle, upright and turned 20°.
        for turn in [0.0_f64, 20.0] {
            let (c, s) = (turn.to_radians().cos(), turn.to_radians().sin());
            let (e, fill) = outline_cues(
                |x, y| (x * c + y * s).abs() <= 25.0 && (-x * s + y * c).abs() <= 34.5,
                50,
            );
            assert_eq!(
                guess_shape(&e, fill).shape,
                Shape::Box,
                "turn {turn}: {e:?} {fill}"
            );
        }
        // A standing cylinder from above-front: a 50 px wide body with elliptic top and
        // bottom (semi-minor 21 px), 69 px tall in all.
        let (e, fill) = outline_cues(
            |x, y| {
                let body = x.abs() <= 25.0 && y.abs() <= 13.5;
                let cap = |cy: f64| (x / 25.0).powi(2) + ((y - cy) / 21.0).powi(2) <= 1.0;
                body || cap(13.5) || cap(-13.5)
            },
            40,
        );
        assert_eq!(guess_shape(&e, fill).shape, Shape::Cylinder, "{e:?} {fill}");
        // Nonsense cues give no guess.
        assert_eq!(guess_shape(&e, f64::NAN).shape, Shape::Unknown);
        assert_eq!(guess_shape(&e, 1.5).shape, Shape::Unknown);
    }

    #[test]
    fn a_word_singles_out_an_object_only_when_it_stands_out() {
        let object = |id: u32, x: f64, y: f64| ObjectState {
            id: ObjectId(id),
            position: TablePoint::new(x, y, 0.03),
            velocity: [0.0; 3],
            radius: Meters(0.03),
            mean_colour: hex("#c8221e"),
            colour: ColourName::Red,
            colour_confidence: 1.0,
            size: SizeClass::Medium,
            shape: Shape::Ball,
            solid: Default::default(),
            presence: crate::situation::moment::Presence::Seen,
            moving: false,
            first_seen: crate::frame::SessionTime(0.0),
            last_seen: crate::frame::SessionTime(0.0),
        };
        let objects = [
            object(1, -0.15, 0.0),
            object(2, 0.1, 0.0),
            object(3, 0.12, 0.2),
        ];
        let robot = Viewpoint::Robot;
        assert_eq!(
            single_out(&objects, PositionWord::Left, robot),
            Some(ObjectId(1))
        );
        assert_eq!(
            single_out(&objects, PositionWord::Far, robot),
            Some(ObjectId(3))
        );
        // Objects 2 and 3 are 2 cm apart in x: "the right one" does not single one out.
        assert_eq!(single_out(&objects, PositionWord::Right, robot), None);
        // The human's right is the robot's left.
        assert_eq!(
            single_out(&objects, PositionWord::Right, Viewpoint::Human),
            Some(ObjectId(1))
        );
        assert_eq!(single_out(&[], PositionWord::Left, robot), None);
    }

    #[test]
    fn position_words_by_viewpoint() {
        let p = TablePoint::new(0.15, 0.2, 0.0);
        assert_eq!(
            position_words(p, Viewpoint::Robot),
            vec![PositionWord::Right, PositionWord::Far]
        );
        assert_eq!(
            position_words(p, Viewpoint::Human),
            vec![PositionWord::Left, PositionWord::Near]
        );
        assert!(position_words(TablePoint::new(0.01, -0.02, 0.0), Viewpoint::Robot).is_empty());
    }
}
