//! A real camera's lens: pinhole intrinsics with unequal focal lengths and the
//! radial–tangential distortion OpenCV and ROS call `plumb_bob` (k1, k2, p1, p2, k3),
//! forward and inverted. Plain numerics (nalgebra), so the default build ranges through
//! a calibrated lens without OpenCV.
//!
//! Coordinates: a *normalised* point is a direction in the eye's frame divided by its
//! depth, `(x/z, y/z)`; a pixel is OpenCV's (pixel centres at integers).

use crate::units::PixelPoint;
use nalgebra::{Matrix2, Vector2};

/// Newton steps [`PlumbBob::undistort`] takes at most: from the distorted point it
/// converges in 3–6 steps wherever the lens model is invertible.
const MAX_UNDISTORT_STEPS: usize = 30;
/// The change in a normalised coordinate (≈ 1e-12 px at any focal length) below which
/// the inversion has converged.
const UNDISTORT_TOLERANCE: f64 = 1e-14;
/// How far the distorted inverse may miss the point asked for, normalised units
/// (≈ 1e-6 px): beyond it the point lies outside the region the lens model can invert.
const UNDISTORT_RESIDUAL: f64 = 1e-9;

/// Radial–tangential distortion (OpenCV's order: k1, k2, p1, p2, k3).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlumbBob {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl PlumbBob {
    /// From OpenCV's five coefficients.
    pub fn from_coefficients(d: [f64; 5]) -> Self {
        Self {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        }
    }

    pub fn coefficients(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Whether it bends nothing.
    pub fn is_none(&self) -> bool {
        self.coefficients().iter().all(|&c| c == 0.0)
    }

    /// Where the lens puts an ideal normalised point: OpenCV's `projectPoints` model,
    /// `x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)` and likewise y.
    pub fn distort(&self, n: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The Jacobian of [`PlumbBob::distort`] at `n`.
    fn jacobian(&self, n: Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r²)
        let radial_slope = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dr_dx = 2.0 * x * radial_slope;
        let dr_dy = 2.0 * y * radial_slope;
        Matrix2::new(
            radial + x * dr_dx + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            x * dr_dy + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            y * dr_dx + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            radial + y * dr_dy + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }

    /// The ideal normalised point the lens shows at `distorted`: the iterative inverse
    /// of [`PlumbBob::distort`] (Newton's method from the distorted point, which is
    /// what OpenCV's `undistortPoints` converges to). `None` where the model has no
    /// inverse near the point (beyond the radius where a strong barrel distortion
    /// folds back) or the input is not finite.
    pub fn undistort(&self, distorted: Vector2<f64>) -> Option<Vector2<f64>> {
        if !(distorted.x.is_finite() && distorted.y.is_finite()) {
            return None;
        }
        if self.is_none() {
            return Some(distorted);
        }
        let mut n = distorted;
        for _ in 0..MAX_UNDISTORT_STEPS {
            let residual = self.distort(n) - distorted;
            let step = self.jacobian(n).lu().solve(&residual)?;
            n -= step;
            if !(n.x.is_finite() && n.y.is_finite()) {
                return None;
            }
            if step.amax() < UNDISTORT_TOLERANCE {
                break;
            }
        }
        let folded = self.jacobian(n).determinant() <= 0.0;
        let residual = (self.distort(n) - distorted).amax();
        (!folded && residual < UNDISTORT_RESIDUAL).then_some(n)
    }
}

/// One camera's lens: focal lengths and principal point (pixels) and its distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lens {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: PlumbBob,
}

impl Lens {
    /// The pixel where the camera shows an ideal normalised point.
    pub fn to_pixel(&self, n: Vector2<f64>) -> PixelPoint {
        let d = self.distortion.distort(n);
        PixelPoint::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// The ideal normalised point a pixel shows (see [`PlumbBob::undistort`]).
    pub fn to_normalised(&self, px: PixelPoint) -> Option<Vector2<f64>> {
        self.distortion.undistort(self.distorted_normalised(px))
    }

    /// A pixel in normalised units before undistortion (`K⁻¹·px`).
    pub fn distorted_normalised(&self, px: PixelPoint) -> Vector2<f64> {
        Vector2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A lens like the OpenCV sample pair's (k1 ≈ −0.27) with unequal focal lengths.
    fn sample_lens() -> Lens {
        Lens {
            fx: 640.0,
            fy: 652.0,
            cx: 330.5,
            cy: 241.25,
            distortion: PlumbBob::from_coefficients([-0.27, 0.11, 0.0012, -0.0008, -0.02]),
        }
    }

    /// Values from OpenCV 4's `cv2.undistortPoints` on the same lens (criteria: 200
    /// iterations, eps 1e-15), each checked by `cv2.projectPoints` to reproduce its pixel.
    #[test]
    fn undistortion_agrees_with_opencv() {
        let lens = sample_lens();
        let cases = [
            ((10.0, 12.0), (-0.5585512817186207, -0.39308946352737334)),
            ((600.5, 30.25), (0.4590579549298784, -0.35235613962906515)),
            (
                (320.0, 240.0),
                (-0.016406885131386415, -0.0019176050961182852),
            ),
            ((100.0, 400.0), (-0.37920985212532504, 0.25621724315601613)),
            ((700.0, 470.0), (0.6615383474685098, 0.40085240080656076)),
        ];
        for ((px, py), (nx, ny)) in cases {
            let n = lens.to_normalised(PixelPoint::new(px, py)).unwrap();
            assert!(
                (n.x - nx).abs() < 1e-10 && (n.y - ny).abs() < 1e-10,
                "({px}, {py}): {n:?} vs OpenCV ({nx}, {ny})"
            );
        }
    }

    #[test]
    fn no_distortion_is_the_pinhole() {
        let lens = Lens {
            distortion: PlumbBob::default(),
            ..sample_lens()
        };
        let px = lens.to_pixel(Vector2::new(0.2, -0.1));
        assert!((px.x - (330.5 + 128.0)).abs() < 1e-12);
        assert!((px.y - (241.25 - 65.2)).abs() < 1e-12);
        let back = lens.to_normalised(px).unwrap();
        assert!((back - Vector2::new(0.2, -0.1)).amax() < 1e-15);
    }

    #[test]
    fn the_jacobian_is_the_derivative() {
        let d = sample_lens().distortion;
        let n = Vector2::new(0.31, -0.22);
        let h = 1e-7;
        let j = d.jacobian(n);
        for axis in 0..2 {
            let mut step = Vector2::zeros();
            step[axis] = h;
            let numeric = (d.distort(n + step) - d.distort(n - step)) / (2.0 * h);
            for row in 0..2 {
                assert!(
                    (numeric[row] - j[(row, axis)]).abs() < 1e-7,
                    "{numeric} {j}"
                );
            }
        }
    }

    #[test]
    fn beyond_the_fold_there_is_no_inverse() {
        // k1 = −0.27 alone: r_d = r(1 − 0.27 r²) peaks at r = 1.11, r_d = 0.74.
        let d = PlumbBob::from_coefficients([-0.27, 0.0, 0.0, 0.0, 0.0]);
        assert!(d.undistort(Vector2::new(0.73, 0.0)).is_some());
        assert!(d.undistort(Vector2::new(0.80, 0.0)).is_none());
        assert!(d.undistort(Vector2::new(f64::NAN, 0.0)).is_none());
    }

    proptest! {
        /// Points distorted by the forward model come back, across the image of the
        /// sample lens.
        #[test]
        fn undistort_inverts_distort(x in -0.6f64..0.6, y in -0.45f64..0.45) {
            let lens = sample_lens();
            let n = Vector2::new(x, y);
            let back = lens.to_normalised(lens.to_pixel(n)).unwrap();
            prop_assert!((back - n).amax() < 1e-12, "{:?} vs {:?}", back, n);
        }
    }
}
