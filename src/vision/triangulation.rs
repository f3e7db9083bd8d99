//! Depth from a left/right pixel pair (seed 2.3, 4.2).
//!
//! Pixels here are in the rig's rectified view (`geometry`; a calibrated rig's image
//! points are taken there first, `vision::rectify`), where the eyes are identical
//! pinholes with parallel optical axes, `B` apart along
//! the head's x axis, so a head point at depth `z` shows the disparity
//! `d = x_left − x_right = f·B / z` and the exact depth is `z = f·B / d`. The virtual
//! middle eye (seed 2.3) sits between the two: its image of the point is the mean of
//! the two eyes' images, which gives the head-frame `x` and `y`.
//!
//! The seed report writes depth as its equation (6),
//! `z = (−d / (2·sin(Θ/2))) · 1 / (x₂′ − x₁′)`, with `d` the inter-eye distance, `2Θ`
//! the field of view and `x′` the image column scaled to [−1, 1]. Since
//! `x′ = (x − c_x) / (W/2)` and `f = (W/2) / tan Θ`, the exact form in those variables
//! is `z = B / (tan Θ · (x₁′ − x₂′))`: (6) replaces `tan Θ` with the chord
//! `2·sin(Θ/2)`, which agree only for small angles. [`equation_6_depth`] implements it
//! as written so that a test can show the drift.

use crate::geometry::Rig;
use crate::units::{HeadPoint, Meters, PixelPoint};
use thiserror::Error;

/// Why a pixel pair cannot be ranged.
#[derive(Debug, Error, PartialEq)]
pub enum TriangulationError {
    /// The point would lie behind the eyes or at infinity: the pair cannot be one point.
    #[error(
        "disparity must be positive, found {disparity:.3} px (left x {left_x:.3}, right x {right_x:.3})"
    )]
    NonPositiveDisparity {
        /// `x_left − x_right`, pixels.
        disparity: f64,
        /// The left eye's column.
        left_x: f64,
        /// The right eye's column.
        right_x: f64,
    },
    /// A coordinate is NaN or infinite.
    #[error("pixel coordinates must be finite, found left {left:?} and right {right:?}")]
    NotFinite {
        /// The left eye's point.
        left: PixelPoint,
        /// The right eye's point.
        right: PixelPoint,
    },
}

/// The horizontal disparity `x_left − x_right`, pixels (positive for points in front).
pub fn disparity(left: PixelPoint, right: PixelPoint) -> f64 {
    left.x - right.x
}

/// The virtual middle eye's image of a point seen at `left` and `right` (seed 2.3).
pub fn middle_eye(left: PixelPoint, right: PixelPoint) -> PixelPoint {
    PixelPoint::new((left.x + right.x) / 2.0, (left.y + right.y) / 2.0)
}

fn checked_disparity(left: PixelPoint, right: PixelPoint) -> Result<f64, TriangulationError> {
    if ![left.x, left.y, right.x, right.y]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(TriangulationError::NotFinite { left, right });
    }
    let d = disparity(left, right);
    if d <= 0.0 {
        return Err(TriangulationError::NonPositiveDisparity {
            disparity: d,
            left_x: left.x,
            right_x: right.x,
        });
    }
    Ok(d)
}

/// Exact pinhole depth `z = f·B / d` of a pixel pair, metres.
pub fn exact_depth(
    rig: &Rig,
    left: PixelPoint,
    right: PixelPoint,
) -> Result<Meters, TriangulationError> {
    let d = checked_disparity(left, right)?;
    Ok(Meters(rig.intrinsics.focal_px * rig.baseline.0 / d))
}

/// The head-frame point seen at `left` and `right`: exact depth, then `x` and `y` by
/// back-projecting the middle eye's pixel at that depth. Rows of the two eyes agree
/// for a true pair; their mean is used so that noise in either counts half.
pub fn triangulate(
    rig: &Rig,
    left: PixelPoint,
    right: PixelPoint,
) -> Result<HeadPoint, TriangulationError> {
    let z = exact_depth(rig, left, right)?.0;
    let k = &rig.intrinsics;
    let m = middle_eye(left, right);
    Ok(HeadPoint::new(
        (m.x - k.cx) * z / k.focal_px,
        (m.y - k.cy) * z / k.focal_px,
        z,
    ))
}

/// A column scaled to [−1, 1] across the image width (the report's `x′`).
pub fn scaled_column(rig: &Rig, x: f64) -> f64 {
    let k = &rig.intrinsics;
    (x - k.cx) / (k.width as f64 / 2.0)
}

/// The report's equation (6) as written, metres: `baseline` is the inter-eye
/// distance `d`, `theta` the report's `Θ` (half the field of view: the report's field
/// of view is `2Θ`), `x1` and `x2` the left and right eye's scaled columns `x₁′`, `x₂′`.
pub fn equation_6(baseline: Meters, theta: f64, x1: f64, x2: f64) -> Meters {
    Meters((-baseline.0 / (2.0 * (theta / 2.0).sin())) * (1.0 / (x2 - x1)))
}

/// Equation (6) for a pixel pair of `rig`, the columns scaled to [−1, 1] as a program
/// reading pixels scales them. Kept for comparison with [`exact_depth`], not for ranging.
pub fn equation_6_depth(
    rig: &Rig,
    left: PixelPoint,
    right: PixelPoint,
) -> Result<Meters, TriangulationError> {
    checked_disparity(left, right)?;
    Ok(equation_6(
        rig.baseline,
        rig.intrinsics.half_hfov(),
        scaled_column(rig, left.x),
        scaled_column(rig, right.x),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CameraId;
    use crate::geometry::RigConfig;
    use proptest::prelude::*;

    fn rig_with_hfov(hfov_deg: f64) -> Rig {
        Rig::from_config(&RigConfig {
            hfov_deg,
            ..RigConfig::default()
        })
        .unwrap()
    }

    fn project_pair(rig: &Rig, p: HeadPoint) -> (PixelPoint, PixelPoint) {
        (
            rig.project_head(CameraId::Left, p).unwrap(),
            rig.project_head(CameraId::Right, p).unwrap(),
        )
    }

    #[test]
    fn known_point_triangulates_exactly() {
        let rig = rig_with_hfov(75.0);
        let f = rig.intrinsics.focal_px;
        // d = f·B/z: at z = 0.8 m the default rig shows about 70 px of disparity.
        assert!((f - 469.1).abs() < 0.1, "focal length {f}");
        let p = HeadPoint::new(-0.11, 0.07, 0.8);
        let (l, r) = project_pair(&rig, p);
        assert!((disparity(l, r) - f * 0.12 / 0.8).abs() < 1e-9);
        let back = triangulate(&rig, l, r).unwrap();
        assert!(back.distance(p).0 < 1e-12, "{back:?}");
    }

    #[test]
    fn impossible_pairs_are_errors_naming_the_disparity() {
        let rig = rig_with_hfov(75.0);
        let e = triangulate(
            &rig,
            PixelPoint::new(100.0, 50.0),
            PixelPoint::new(102.5, 50.0),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "disparity must be positive, found -2.500 px (left x 100.000, right x 102.500)"
        );
        assert!(matches!(
            triangulate(
                &rig,
                PixelPoint::new(100.0, 50.0),
                PixelPoint::new(100.0, 50.0)
            ),
            Err(TriangulationError::NonPositiveDisparity { .. })
        ));
        assert!(matches!(
            exact_depth(
                &rig,
                PixelPoint::new(f64::NAN, 0.0),
                PixelPoint::new(1.0, 0.0)
            ),
            Err(TriangulationError::NotFinite { .. })
        ));
    }

    /// Equation (6) against the exact depth across the field of view.
    ///
    /// With the columns scaled from pixels (what a program has), both formulas depend
    /// on the disparity alone (the columns enter only as `x₁′ − x₂′`), so the drift does
    /// not grow towards the image edges: it is one scale factor, `tan Θ / (2·sin(Θ/2))`,
    /// set by the field of view. For the default rig (75°) that is +19.4 %: at the
    /// table's 0.8 m, 15 cm too far.
    ///
    /// The report's derivation (`x = l·sin α`) reads `x′` as the ray's angle over `Θ`;
    /// with that reading (last column) the drift is smallest at the centre (about +2 %:
    /// the chord for the arc) and grows towards the edges, where the small-angle
    /// `tan α ≈ α` fails.
    #[test]
    fn equation_6_drift_across_the_field_of_view() {
        let rig = rig_with_hfov(75.0);
        let k = rig.intrinsics;
        let theta = k.half_hfov();
        let half_width = k.width as f64 / 2.0;
        let angle_fraction = |x: f64| ((x - k.cx) / k.focal_px).atan() / theta;
        println!("equation (6) vs exact depth, default rig (hfov 75°, B 0.12 m, 720 px)");
        println!(
            "{:>7} {:>6} {:>9} {:>9} {:>8} {:>13}",
            "x′ mid", "z (m)", "exact (m)", "eq.6 (m)", "drift %", "angle-x′ drift %"
        );
        let mut drifts = Vec::new();
        let mut angle_drifts = Vec::new();
        for &z in &[0.5, 0.7, 0.8, 0.91, 1.2] {
            for &frac in &[0.0, 0.25, 0.5, 0.7, 0.85] {
                // A head point whose middle-eye image sits at scaled column `frac`.
                let x = frac * half_width * z / k.focal_px;
                let (l, r) = project_pair(&rig, HeadPoint::new(x, 0.02, z));
                let exact = exact_depth(&rig, l, r).unwrap().0;
                let eq6 = equation_6_depth(&rig, l, r).unwrap().0;
                let by_angle = equation_6(
                    rig.baseline,
                    theta,
                    angle_fraction(l.x),
                    angle_fraction(r.x),
                )
                .0;
                let drift = (eq6 - exact) / exact;
                let angle_drift = (by_angle - exact) / exact;
                println!(
                    "{frac:>7.2} {z:>6.2} {exact:>9.4} {eq6:>9.4} {:>8.2} {:>13.2}",
                    drift * 100.0,
                    angle_drift * 100.0
                );
                assert!((exact - z).abs() < 1e-9);
                drifts.push(drift);
                angle_drifts.push((z, frac, angle_drift));
            }
        }
        // Angle reading: least at the centre, growing towards the edge at every depth.
        for row in angle_drifts.chunks(5) {
            let (_, _, centre) = row[0];
            assert!((centre - (theta / (2.0 * (theta / 2.0).sin()) - 1.0)).abs() < 0.006);
            assert!(row.windows(2).all(|w| w[1].2 > w[0].2), "{row:?}");
            assert!(row[4].2 > 0.15, "edge drift {row:?}");
        }
        let predicted = theta.tan() / (2.0 * (theta / 2.0).sin()) - 1.0;
        for d in &drifts {
            assert!(
                (d - predicted).abs() < 1e-9,
                "drift {d} differs from {predicted}"
            );
        }
        assert!(
            (predicted - 0.194).abs() < 0.001,
            "default-rig drift {predicted}"
        );

        println!("drift against the field of view (independent of the image column)");
        println!("{:>9} {:>9}", "hfov (°)", "drift %");
        let mut last = 0.0;
        for &hfov in &[5.0, 20.0, 40.0, 60.0, 75.0, 90.0, 120.0] {
            let rig = rig_with_hfov(hfov);
            let (l, r) = project_pair(&rig, HeadPoint::new(0.05, 0.0, 0.8));
            let exact = exact_depth(&rig, l, r).unwrap().0;
            let drift = (equation_6_depth(&rig, l, r).unwrap().0 - exact) / exact;
            println!("{hfov:>9.0} {:>9.2}", drift * 100.0);
            // Small-angle form: agrees for narrow lenses, drifts faster and faster.
            assert!(drift > last);
            last = drift;
            if hfov <= 5.0 {
                assert!(drift < 0.001);
            }
        }
    }

    proptest! {
        /// Any point the two eyes see in front of them comes back from its two images.
        #[test]
        fn triangulation_round_trips(
            x in -0.6f64..0.6,
            y in -0.4f64..0.4,
            z in 0.2f64..3.0,
            hfov in 30.0f64..110.0,
        ) {
            let rig = rig_with_hfov(hfov);
            let p = HeadPoint::new(x, y, z);
            let (l, r) = project_pair(&rig, p);
            let back = triangulate(&rig, l, r).unwrap();
            prop_assert!(back.distance(p).0 < 1e-9 * z.max(1.0), "{:?} vs {:?}", back, p);
        }

        /// Swapping the eyes is never a valid pair.
        #[test]
        fn swapped_eyes_are_rejected(x in -0.6f64..0.6, z in 0.2f64..3.0) {
            let rig = rig_with_hfov(75.0);
            let (l, r) = project_pair(&rig, HeadPoint::new(x, 0.0, z));
            let swapped = triangulate(&rig, r, l);
            let is_non_positive = matches!(
                swapped,
                Err(TriangulationError::NonPositiveDisparity { .. })
            );
            prop_assert!(is_non_positive);
        }
    }
}
