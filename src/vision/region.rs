//! What the segmenter finds: connected regions with their ellipse of equal second
//! moments, in full-frame pixel coordinates.

use crate::units::{PixelPoint, Rgb8};
use serde::{Deserialize, Serialize};

/// The ellipse with the region's second moments.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ellipse {
    pub centre: PixelPoint,
    /// Full length of the major axis, pixels (4·√λ₁).
    pub major: f64,
    /// Full length of the minor axis, pixels (4·√λ₂).
    pub minor: f64,
    /// Angle of the major axis from +x towards +y (clockwise on screen), radians in (−π/2, π/2].
    pub angle: f64,
}

impl Ellipse {
    /// Unit vector along the major axis (pixel frame).
    pub fn major_axis(&self) -> (f64, f64) {
        (self.angle.cos(), self.angle.sin())
    }

    /// The two ends of the major axis.
    pub fn major_ends(&self) -> (PixelPoint, PixelPoint) {
        let (ux, uy) = self.major_axis();
        let h = self.major / 2.0;
        (
            PixelPoint::new(self.centre.x + ux * h, self.centre.y + uy * h),
            PixelPoint::new(self.centre.x - ux * h, self.centre.y - uy * h),
        )
    }
}

/// An axis-aligned box in pixels: `x, y` of the top-left pixel, `width × height` pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelBox {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl PixelBox {
    /// Whether the box touches the image border.
    pub fn touches_border(&self, image_width: u32, image_height: u32) -> bool {
        self.x == 0
            || self.y == 0
            || self.x + self.width >= image_width
            || self.y + self.height >= image_height
    }

    /// Whether the whole box lies inside an image of `image_width × image_height`
    /// (without overflow for boxes near `u32::MAX`).
    pub fn fits_in(&self, image_width: u32, image_height: u32) -> bool {
        self.x
            .checked_add(self.width)
            .is_some_and(|r| r <= image_width)
            && self
                .y
                .checked_add(self.height)
                .is_some_and(|b| b <= image_height)
    }

    /// Whether pixel (x, y) lies in the box.
    #[inline(always)]
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && x - self.x < self.width && y >= self.y && y - self.y < self.height
    }
}

/// One connected region of foreground blocks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// 1-based label in the frame's label grid, in raster order of the region's first block.
    pub label: u32,
    /// Area in pixels (blocks × block²).
    pub area_px: u32,
    pub bbox: PixelBox,
    pub ellipse: Ellipse,
    /// Mean colour of the frame's pixels under the region.
    pub mean_colour: Rgb8,
}
