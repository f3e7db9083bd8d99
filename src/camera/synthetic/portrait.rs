//! The human across the table, as the synthetic eyes see them: a flat portrait (NASA's
//! public-domain photograph of Eileen Collins, `assets/portrait/`) standing upright,
//! facing the robot, its centre at the scripted head. A real face for the face
//! detector to find, at the size a head has at the far side of the table.

use image::RgbImage;
use nalgebra::{Point3, Vector3};
use std::sync::OnceLock;

/// The portrait, PNG, compiled in (120×146, sRGB).
static PORTRAIT_PNG: &[u8] = include_bytes!("../../../assets/portrait/astronaut-head.png");

/// The portrait's width on the table's scale, metres: the face in it is then about
/// 0.17 m wide, a real face's size.
pub const PORTRAIT_WIDTH_M: f64 = 0.22;

/// The decoded portrait (decoded once per process; `None` if the compiled-in file
/// does not decode, which a test rules out).
fn portrait() -> Option<&'static RgbImage> {
    static DECODED: OnceLock<Option<RgbImage>> = OnceLock::new();
    DECODED
        .get_or_init(|| {
            image::load_from_memory(PORTRAIT_PNG)
                .map(|i| i.into_rgb8())
                .map_err(|e| tracing::error!(error = %e, "the portrait does not decode"))
                .ok()
        })
        .as_ref()
}

/// A portrait standing at one head position: a rectangle in the plane y = head.y,
/// facing −y (the robot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Portrait {
    centre: Point3<f64>,
    half_width: f64,
    half_height: f64,
}

impl Portrait {
    /// The portrait of a head at `centre` (table frame); `None` if it cannot be drawn.
    pub fn at(centre: Point3<f64>) -> Option<Self> {
        let image = portrait()?;
        let half_width = PORTRAIT_WIDTH_M / 2.0;
        let half_height = half_width * f64::from(image.height()) / f64::from(image.width());
        Some(Self {
            centre,
            half_width,
            half_height,
        })
    }

    /// The corners of its bounding box (for the screen rectangle it may cover).
    pub fn corners(&self) -> [Point3<f64>; 4] {
        let (c, w, h) = (self.centre, self.half_width, self.half_height);
        [
            Point3::new(c.x - w, c.y, c.z - h),
            Point3::new(c.x + w, c.y, c.z - h),
            Point3::new(c.x - w, c.y, c.z + h),
            Point3::new(c.x + w, c.y, c.z + h),
        ]
    }

    /// Distance along the unit ray from `origin` to the portrait, if the ray meets its
    /// front (a ray from the robot's side).
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        if dir.y <= 1e-9 {
            return None;
        }
        let t = (self.centre.y - origin.y) / dir.y;
        if t <= 0.0 {
            return None;
        }
        let p = origin + dir * t;
        ((p.x - self.centre.x).abs() <= self.half_width
            && (p.z - self.centre.z).abs() <= self.half_height)
            .then_some(t)
    }

    /// The portrait's sRGB colour at a point on it (bilinear between texels).
    pub fn colour_at(&self, p: &Point3<f64>) -> [u8; 3] {
        let Some(image) = portrait() else {
            return [0, 0, 0];
        };
        let (w, h) = (f64::from(image.width()), f64::from(image.height()));
        // Seen from the robot, the portrait's left edge is at −x.
        let u = ((p.x - self.centre.x) / (2.0 * self.half_width) + 0.5) * w - 0.5;
        let v = ((self.centre.z - p.z) / (2.0 * self.half_height) + 0.5) * h - 0.5;
        let (x0, y0) = (u.floor().clamp(0.0, w - 1.0), v.floor().clamp(0.0, h - 1.0));
        let (x1, y1) = ((x0 + 1.0).min(w - 1.0), (y0 + 1.0).min(h - 1.0));
        let (fx, fy) = ((u - x0).clamp(0.0, 1.0), (v - y0).clamp(0.0, 1.0));
        let texel = |x: f64, y: f64| image.get_pixel(x as u32, y as u32).0.map(f64::from);
        let (a, b, c, d) = (texel(x0, y0), texel(x1, y0), texel(x0, y1), texel(x1, y1));
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            (top + (bottom - top) * fy).round().clamp(0.0, 255.0) as u8
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compiled_in_portrait_decodes_and_is_hit_from_the_robot_side_only() {
        let p = Portrait::at(Point3::new(0.0, 0.6, 0.35)).expect("decodes");
        let eye = Point3::new(0.0, -0.35, 0.7);
        let towards = (Point3::new(0.0, 0.6, 0.35) - eye).normalize();
        let t = p.intersect(&eye, &towards).expect("hit");
        assert!((eye + towards * t - Point3::new(0.0, 0.6, 0.35)).norm() < 1e-9);
        assert!(
            p.intersect(&Point3::new(0.0, 1.0, 0.35), &-Vector3::y())
                .is_none()
        );
        let miss = (Point3::new(0.5, 0.6, 0.35) - eye).normalize();
        assert!(p.intersect(&eye, &miss).is_none());
        // Not a flat colour: a face has light and dark.
        let (a, b) = (
            p.colour_at(&Point3::new(0.0, 0.6, 0.35)),
            p.colour_at(&Point3::new(0.0, 0.6, 0.46)),
        );
        assert_ne!(a, b);
    }
}
