//! What the dashboard draws over a camera frame: the segmenter's hand and object
//! regions (bounding box, ellipse, label, mean colour and its name) and the hand tips,
//! as JSON for the page's canvas, or burnt into the frame for `?overlay=1`.
//! Plain functions: no HTTP here.

use crate::frame::{CameraId, Frame};
use crate::pipeline::live::CameraView;
use crate::situation::attributes::name_colour;
use crate::units::{PixelPoint, Rgb8};
use crate::vision::region::{Ellipse, PixelBox, Region};
use image::codecs::jpeg::JpegEncoder;
use image::{ExtendedColorType, Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_hollow_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// JPEG quality of the frames the dashboard serves: sharp enough to read region edges,
/// small enough (≈40 KiB at 720×480) to refresh both eyes several times a second.
pub const JPEG_QUALITY: u8 = 85;

/// Straight segments an ellipse outline is drawn with.
const ELLIPSE_SEGMENTS: usize = 48;
/// Radius of the dot marking a hand tip, pixels.
const TIP_RADIUS_PX: i32 = 5;
/// Half length of the cross through a hand tip, pixels.
const TIP_CROSS_PX: f32 = 10.0;
/// Hand regions are outlined in this colour (warm, unlike any table object's outline).
const HAND_OUTLINE: Rgb<u8> = Rgb([255, 140, 0]);
/// Object regions are outlined in this colour.
const OBJECT_OUTLINE: Rgb<u8> = Rgb([0, 220, 255]);
/// The hand tip marker.
const TIP_MARKER: Rgb<u8> = Rgb([255, 32, 64]);

/// Which colour model found a region.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegionClass {
    /// The hand (skin) model.
    Hand,
    /// The objects model.
    Object,
}

/// One region as the page draws it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionOverlay {
    /// Which model found it.
    pub class: RegionClass,
    /// The segmenter's label in this frame (1-based).
    pub label: u32,
    /// Area, pixels.
    pub area_px: u32,
    /// Bounding box, pixels.
    pub bbox: PixelBox,
    /// Ellipse of equal second moments, pixels.
    pub ellipse: Ellipse,
    /// Mean colour under the region, `#rrggbb`.
    pub mean_colour: String,
    /// The basic colour term for the mean colour ("green").
    pub colour_name: String,
}

/// Everything drawn over one camera's latest frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraOverlay {
    /// Which eye.
    pub camera: CameraId,
    /// The frame's per-camera sequence number.
    pub seq: u64,
    /// Capture time, seconds since the session started.
    pub t_s: f64,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// Hand regions, then object regions.
    pub regions: Vec<RegionOverlay>,
    /// Hand tips (region endpoints), pixels.
    pub hand_tips: Vec<PixelPoint>,
}

fn region_overlay(class: RegionClass, region: &Region) -> RegionOverlay {
    RegionOverlay {
        class,
        label: region.label,
        area_px: region.area_px,
        bbox: region.bbox,
        ellipse: region.ellipse,
        mean_colour: region.mean_colour.to_hex(),
        colour_name: name_colour(region.mean_colour).name.as_str().to_owned(),
    }
}

/// The overlay description of a camera view.
pub fn describe(view: &CameraView) -> CameraOverlay {
    let frame = &view.frame;
    let hands = view
        .hand_regions
        .iter()
        .map(|r| region_overlay(RegionClass::Hand, r));
    let objects = view
        .object_regions
        .iter()
        .map(|r| region_overlay(RegionClass::Object, r));
    CameraOverlay {
        camera: frame.camera,
        seq: frame.seq,
        t_s: frame.captured_at.seconds(),
        width: frame.width,
        height: frame.height,
        regions: hands.chain(objects).collect(),
        hand_tips: view.hand_tips.clone(),
    }
}

/// Why a frame could not be turned into a JPEG.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The frame's buffer does not fit its size (cannot happen for a checked [`Frame`]).
    #[error("frame {width}x{height} does not match its pixel buffer of {bytes} bytes")]
    Buffer {
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
        /// Bytes in the buffer.
        bytes: usize,
    },
    /// The JPEG encoder failed.
    #[error("JPEG encoding of a {width}x{height} frame failed: {source}")]
    Jpeg {
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
        /// The encoder's error.
        source: image::ImageError,
    },
}

fn frame_image(frame: &Frame) -> Result<RgbImage, EncodeError> {
    RgbImage::from_raw(frame.width, frame.height, frame.pixels().to_vec()).ok_or(
        EncodeError::Buffer {
            width: frame.width,
            height: frame.height,
            bytes: frame.pixels().len(),
        },
    )
}

fn ellipse_outline(e: &Ellipse) -> Vec<(f32, f32)> {
    let (ux, uy) = e.major_axis();
    let (a, b) = (e.major / 2.0, e.minor / 2.0);
    (0..=ELLIPSE_SEGMENTS)
        .map(|i| {
            let phi = TAU * i as f64 / ELLIPSE_SEGMENTS as f64;
            let (along, across) = (a * phi.cos(), b * phi.sin());
            (
                (e.centre.x + along * ux - across * uy) as f32,
                (e.centre.y + along * uy + across * ux) as f32,
            )
        })
        .collect()
}

fn draw_region(image: &mut RgbImage, region: &Region, outline: Rgb<u8>) {
    if region.bbox.width > 0 && region.bbox.height > 0 {
        let rect = Rect::at(region.bbox.x as i32, region.bbox.y as i32)
            .of_size(region.bbox.width, region.bbox.height);
        draw_hollow_rect_mut(image, rect, outline);
    }
    let points = ellipse_outline(&region.ellipse);
    for pair in points.windows(2) {
        if let [from, to] = pair {
            draw_line_segment_mut(image, *from, *to, outline);
        }
    }
    // The mean colour as a swatch in the box's corner: what the colour name was read from.
    let Rgb8 { r, g, b } = region.mean_colour;
    let swatch = Rect::at(region.bbox.x as i32 + 1, region.bbox.y as i32 + 1).of_size(8, 8);
    imageproc::drawing::draw_filled_rect_mut(image, swatch, Rgb([r, g, b]));
}

/// The frame with its regions and hand tips drawn in (labels are left to the page,
/// which draws text crisply at any zoom).
pub fn draw(view: &CameraView) -> Result<RgbImage, EncodeError> {
    let mut image = frame_image(&view.frame)?;
    for region in &view.object_regions {
        draw_region(&mut image, region, OBJECT_OUTLINE);
    }
    for region in &view.hand_regions {
        draw_region(&mut image, region, HAND_OUTLINE);
    }
    for tip in &view.hand_tips {
        let (x, y) = (tip.x as f32, tip.y as f32);
        draw_line_segment_mut(
            &mut image,
            (x - TIP_CROSS_PX, y),
            (x + TIP_CROSS_PX, y),
            TIP_MARKER,
        );
        draw_line_segment_mut(
            &mut image,
            (x, y - TIP_CROSS_PX),
            (x, y + TIP_CROSS_PX),
            TIP_MARKER,
        );
        draw_filled_circle_mut(
            &mut image,
            (tip.x.round() as i32, tip.y.round() as i32),
            TIP_RADIUS_PX,
            TIP_MARKER,
        );
    }
    Ok(image)
}

/// Encodes an RGB image as JPEG at [`JPEG_QUALITY`].
pub fn encode_jpeg(image: &RgbImage) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY)
        .encode(
            image.as_raw(),
            image.width(),
            image.height(),
            ExtendedColorType::Rgb8,
        )
        .map_err(|source| EncodeError::Jpeg {
            width: image.width(),
            height: image.height(),
            source,
        })?;
    Ok(out)
}

/// The view's frame as JPEG, with the overlay drawn in when `with_overlay`.
pub fn frame_jpeg(view: &CameraView, with_overlay: bool) -> Result<Vec<u8>, EncodeError> {
    let image = if with_overlay {
        draw(view)?
    } else {
        frame_image(&view.frame)?
    };
    encode_jpeg(&image)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::SessionTime;

    const W: u32 = 64;
    const H: u32 = 48;
    const GREY: u8 = 90;

    fn region(label: u32, colour: Rgb8, centre: PixelPoint) -> Region {
        Region {
            label,
            area_px: 100,
            bbox: PixelBox {
                x: centre.x as u32 - 6,
                y: centre.y as u32 - 5,
                width: 12,
                height: 10,
            },
            ellipse: Ellipse {
                centre,
                major: 12.0,
                minor: 8.0,
                angle: 0.3,
            },
            mean_colour: colour,
        }
    }

    fn view() -> CameraView {
        let frame = Frame::new(
            CameraId::Right,
            7,
            SessionTime(1.25),
            W,
            H,
            vec![GREY; (W * H * 3) as usize],
        )
        .unwrap();
        CameraView {
            frame,
            hand_regions: vec![region(
                2,
                Rgb8::new(224, 172, 140),
                PixelPoint::new(40.0, 20.0),
            )],
            object_regions: vec![region(
                1,
                Rgb8::new(0x2e, 0x9e, 0x4a),
                PixelPoint::new(15.0, 30.0),
            )],
            hand_tips: vec![PixelPoint::new(33.0, 26.0)],
        }
    }

    #[test]
    fn describe_names_colours_and_keeps_geometry() {
        let o = describe(&view());
        assert_eq!((o.camera, o.seq, o.t_s), (CameraId::Right, 7, 1.25));
        assert_eq!((o.width, o.height), (W, H));
        assert_eq!(o.regions.len(), 2);
        assert_eq!(o.regions[0].class, RegionClass::Hand);
        assert_eq!(o.regions[1].class, RegionClass::Object);
        assert_eq!(o.regions[1].colour_name, "green");
        assert_eq!(o.regions[1].mean_colour, "#2e9e4a");
        assert_eq!(o.regions[1].ellipse.centre, PixelPoint::new(15.0, 30.0));
        assert_eq!(o.hand_tips, vec![PixelPoint::new(33.0, 26.0)]);
    }

    #[test]
    fn drawing_marks_tip_and_outlines_only() {
        let v = view();
        let plain = frame_image(&v.frame).unwrap();
        let drawn = draw(&v).unwrap();
        assert_eq!(drawn.get_pixel(33, 26), &TIP_MARKER);
        // The ellipse's major-axis end lies on its outline.
        let e = v.object_regions[0].ellipse;
        let (end, _) = e.major_ends();
        let near_end = (end.x.round() as u32, end.y.round() as u32);
        let around = [(0i32, 0i32), (1, 0), (-1, 0), (0, 1), (0, -1)];
        assert!(around.iter().any(|(dx, dy)| {
            let p = drawn.get_pixel(
                (near_end.0 as i32 + dx) as u32,
                (near_end.1 as i32 + dy) as u32,
            );
            *p == OBJECT_OUTLINE
        }));
        // Far from every region the frame is untouched.
        assert_eq!(drawn.get_pixel(62, 2), plain.get_pixel(62, 2));
    }

    #[test]
    fn jpeg_decodes_to_the_frame_size() {
        let bytes = frame_jpeg(&view(), true).unwrap();
        let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
            .unwrap()
            .to_rgb8();
        assert_eq!(decoded.dimensions(), (W, H));
        let far = decoded.get_pixel(62, 2).0;
        assert!(far.iter().all(|c| c.abs_diff(GREY) <= 3), "{far:?}");
    }
}
