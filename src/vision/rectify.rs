//! A region's points as stereo needs them: in the rig's rectified view (undistorted,
//! both eyes turned parallel, one pinhole), where a true pair lies on one row and its
//! disparity gives its depth (`geometry`, "Stereo works in the rectified view").
//!
//! The segmenter measures regions in the image as the camera delivers it. What stereo
//! uses of them — the ellipse centre, a hand's tips and axis points, the outline's
//! extent — is taken here into the rectified view. The ideal rig's images are
//! rectified already: its regions come back unchanged. An extent (axes, box) becomes
//! the distance between the rectified images of its ends, which is exact for a lens's
//! smooth, nearly linear change over an object's few dozen pixels.

use crate::frame::CameraId;
use crate::geometry::Rig;
use crate::units::PixelPoint;
use crate::vision::endpoint::{HandEnds, HandTip, PixelDirection};
use crate::vision::region::{Ellipse, PixelBox, Region};

/// How far back from a tip its direction is followed to carry it into the rectified
/// view, pixels: short enough to be local, long enough to be well above rounding.
const DIRECTION_STEP_PX: f64 = 8.0;

/// One eye's view on the rectified plane.
#[derive(Clone, Copy)]
pub struct Rectifier<'a> {
    rig: &'a Rig,
    camera: CameraId,
}

impl<'a> Rectifier<'a> {
    pub fn new(rig: &'a Rig, camera: CameraId) -> Self {
        Self { rig, camera }
    }

    /// Whether regions come back unchanged (the ideal rig).
    pub fn is_identity(&self) -> bool {
        self.rig.eye_lens(self.camera).is_none()
    }

    /// An image point in the rectified view.
    pub fn point(&self, p: PixelPoint) -> Option<PixelPoint> {
        self.rig.rectify(self.camera, p)
    }

    fn offset(p: PixelPoint, dx: f64, dy: f64) -> PixelPoint {
        PixelPoint::new(p.x + dx, p.y + dy)
    }

    /// The ellipse with its centre and the ends of its axes carried over.
    pub fn ellipse(&self, e: &Ellipse) -> Option<Ellipse> {
        let centre = self.point(e.centre)?;
        let (ux, uy) = e.major_axis();
        let major_end = self.point(Self::offset(
            e.centre,
            ux * e.major / 2.0,
            uy * e.major / 2.0,
        ))?;
        let minor_end = self.point(Self::offset(
            e.centre,
            -uy * e.minor / 2.0,
            ux * e.minor / 2.0,
        ))?;
        let angle = if e.major > 0.0 {
            normalise_axis_angle((major_end.y - centre.y).atan2(major_end.x - centre.x))
        } else {
            e.angle
        };
        Some(Ellipse {
            centre,
            major: 2.0 * major_end.distance(centre),
            minor: 2.0 * minor_end.distance(centre),
            angle,
        })
    }

    /// The region with its ellipse, box and area in the rectified view: the box keeps
    /// its centre's image and the widths of its middle lines; the area scales with the box.
    pub fn region(&self, r: &Region) -> Option<Region> {
        let b = &r.bbox;
        let (w, h) = (f64::from(b.width), f64::from(b.height));
        let centre = PixelPoint::new(f64::from(b.x) + w / 2.0, f64::from(b.y) + h / 2.0);
        let across = |dx: f64, dy: f64| -> Option<f64> {
            Some(
                self.point(Self::offset(centre, dx, dy))?
                    .distance(self.point(Self::offset(centre, -dx, -dy))?),
            )
        };
        let (width, height) = (across(w / 2.0, 0.0)?, across(0.0, h / 2.0)?);
        let c = self.point(centre)?;
        let scale = if w * h > 0.0 {
            width * height / (w * h)
        } else {
            1.0
        };
        Some(Region {
            ellipse: self.ellipse(&r.ellipse)?,
            bbox: PixelBox {
                // Saturating casts: a box carried past the plane's origin starts at 0.
                x: (c.x - width / 2.0).round().max(0.0) as u32,
                y: (c.y - height / 2.0).round().max(0.0) as u32,
                width: width.round() as u32,
                height: height.round() as u32,
            },
            area_px: (f64::from(r.area_px) * scale).round().max(1.0) as u32,
            ..r.clone()
        })
    }

    /// `direction` at the image point `at` (whose rectified point is `rectified_at`),
    /// carried into the rectified view.
    fn direction_at(
        &self,
        at: PixelPoint,
        rectified_at: PixelPoint,
        direction: PixelDirection,
    ) -> Option<PixelDirection> {
        let back = self.point(Self::offset(
            at,
            -direction.x * DIRECTION_STEP_PX,
            -direction.y * DIRECTION_STEP_PX,
        ))?;
        PixelDirection::new(rectified_at.x - back.x, rectified_at.y - back.y)
    }

    fn tip(&self, t: &HandTip) -> Option<HandTip> {
        let tip = self.point(t.tip)?;
        Some(HandTip {
            tip,
            direction: self.direction_at(t.tip, tip, t.direction)?,
            // A finger line that cannot be carried over is one not measured.
            finger: t.finger.and_then(|f| self.direction_at(t.tip, tip, f)),
            axis_point: match t.axis_point {
                Some(a) => Some(self.point(a)?),
                None => None,
            },
            axis_width_px: match (t.axis_point, t.axis_width_px) {
                (Some(a), Some(w)) => Some(self.across_width(a, t.direction, w)?),
                _ => None,
            },
        })
    }

    /// A width `width_px` across `direction` at `at`, measured again between its two
    /// ends in the rectified view.
    fn across_width(
        &self,
        at: PixelPoint,
        direction: PixelDirection,
        width_px: f64,
    ) -> Option<f64> {
        let (dx, dy) = (-direction.y * width_px / 2.0, direction.x * width_px / 2.0);
        let one = self.point(Self::offset(at, dx, dy))?;
        let other = self.point(Self::offset(at, -dx, -dy))?;
        Some(one.distance(other))
    }

    /// Both candidate tips, their directions and axis points carried over; which one
    /// the border decides stays as the image said.
    pub fn hand(&self, h: &HandEnds) -> Option<HandEnds> {
        let [a, b] = &h.candidates;
        Some(HandEnds {
            candidates: [self.tip(a)?, self.tip(b)?],
            ..h.clone()
        })
    }
}

/// The ellipse angle's range is (−π/2, π/2].
pub fn normalise_axis_angle(a: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let mut a = a.rem_euclid(PI);
    if a > FRAC_PI_2 {
        a -= PI;
    }
    a
}
