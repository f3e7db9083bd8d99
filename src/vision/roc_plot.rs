//! The ROC sweep as a picture a person can read: TPR against FPR, one curve per
//! smoothing amount (the prior moves along a curve), the chosen operating point
//! circled, axes with numbered ticks, a legend and a title.

use crate::vision::tuning::{Sweep, SweepPoint};
use ab_glyph::{FontRef, PxScale};
use image::{Rgb, RgbImage};
use imageproc::drawing::{
    draw_filled_circle_mut, draw_filled_rect_mut, draw_hollow_circle_mut, draw_line_segment_mut,
    draw_text_mut, text_size,
};
use imageproc::rect::Rect;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// DejaVu Sans Mono (licence in `assets/fonts/DejaVuSans-LICENSE.txt`), embedded so the
/// plot needs no system fonts.
const FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");

/// Plot size, pixels.
const WIDTH: u32 = 960;
const HEIGHT: u32 = 680;
/// Space around the plotting area: ticks and labels on the left and bottom, the
/// legend on the right, the title on top.
const MARGIN_LEFT: f32 = 90.0;
const MARGIN_RIGHT: f32 = 250.0;
const MARGIN_TOP: f32 = 60.0;
const MARGIN_BOTTOM: f32 = 80.0;
/// Text sizes, pixels.
const TITLE_SCALE: f32 = 22.0;
const LABEL_SCALE: f32 = 17.0;
const TICK_SCALE: f32 = 14.0;
/// Tick intervals on each axis.
const TICKS: u32 = 10;
/// The FPR axis is cut to a "nice" bound above the largest FPR at or below this
/// quantile of all points, so the interesting corner is not squeezed into a sliver.
const FPR_AXIS_STEPS: [f64; 9] = [0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0];
/// FPR beyond which points are not worth showing (everything is foreground there).
const FPR_SHOWN_MAX: f64 = 0.5;

const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
const CHOSEN: Rgb<u8> = Rgb([220, 0, 0]);
/// Curve colours (Okabe–Ito, readable by colour-blind people), cycled.
const PALETTE: [Rgb<u8>; 7] = [
    Rgb([0, 114, 178]),
    Rgb([230, 159, 0]),
    Rgb([0, 158, 115]),
    Rgb([204, 121, 167]),
    Rgb([86, 180, 233]),
    Rgb([213, 94, 0]),
    Rgb([120, 120, 120]),
];

/// Errors of drawing or writing the plot.
#[derive(Debug, Error)]
pub enum RocPlotError {
    /// The embedded font failed to parse (a build problem, not an input one).
    #[error("embedded plot font is unreadable: {0}")]
    Font(#[source] ab_glyph::InvalidFont),
    /// Nothing to draw.
    #[error("the sweep has no points to plot")]
    Empty,
    /// Encoding the PNG in memory failed.
    #[error("encoding the ROC plot as PNG: {0}")]
    Encode(image::ImageError),
    /// Writing the PNG failed.
    #[error("writing ROC plot {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: image::ImageError,
    },
}

/// Pixel position of ROC coordinates in the plotting area.
struct Axes {
    fpr_max: f64,
}

impl Axes {
    fn plot_w() -> f32 {
        WIDTH as f32 - MARGIN_LEFT - MARGIN_RIGHT
    }
    fn plot_h() -> f32 {
        HEIGHT as f32 - MARGIN_TOP - MARGIN_BOTTOM
    }
    fn to_px(&self, fpr: f64, tpr: f64) -> (f32, f32) {
        let x = MARGIN_LEFT + (fpr / self.fpr_max).clamp(0.0, 1.0) as f32 * Self::plot_w();
        let y = MARGIN_TOP + (1.0 - tpr.clamp(0.0, 1.0)) as f32 * Self::plot_h();
        (x, y)
    }
}

/// Draws the sweep under `title`.
pub fn render(sweep: &Sweep, title: &str) -> Result<RgbImage, RocPlotError> {
    if sweep.points.is_empty() {
        return Err(RocPlotError::Empty);
    }
    let font = FontRef::try_from_slice(FONT_BYTES).map_err(RocPlotError::Font)?;
    let chosen = *sweep.chosen_point();
    let shown_max = sweep
        .points
        .iter()
        .map(|p| p.confusion.fpr())
        .filter(|&f| f <= FPR_SHOWN_MAX)
        .fold(chosen.confusion.fpr(), f64::max);
    let fpr_max = FPR_AXIS_STEPS
        .iter()
        .copied()
        .find(|&s| s >= shown_max)
        .unwrap_or(1.0);
    let axes = Axes { fpr_max };
    let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, WHITE);

    draw_grid_and_ticks(&mut img, &font, &axes);
    let curves = curves(&sweep.points);
    for (k, (passes, points)) in curves.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let px: Vec<(f32, f32)> = points
            .iter()
            .filter(|p| p.confusion.fpr() <= fpr_max)
            .map(|p| axes.to_px(p.confusion.fpr(), p.confusion.tpr()))
            .collect();
        for w in px.windows(2) {
            thick_line(&mut img, w[0], w[1], colour);
        }
        for &(x, y) in &px {
            draw_filled_circle_mut(&mut img, (x as i32, y as i32), 3, colour);
        }
        legend_entry(
            &mut img,
            &font,
            k,
            &format!("{passes} smoothing passes"),
            colour,
        );
    }

    let (cx, cy) = axes.to_px(chosen.confusion.fpr(), chosen.confusion.tpr());
    for r in 9..=11 {
        draw_hollow_circle_mut(&mut img, (cx as i32, cy as i32), r, CHOSEN);
    }
    let c = chosen.confusion;
    let lines = [
        "chosen operating point".to_owned(),
        format!("passes {}, p(fg) {:.3}", chosen.passes, chosen.prior_fg),
        format!("TPR {:.4}  FPR {:.4}", c.tpr(), c.fpr()),
        format!("F1 {:.4}  IoU {:.4}", c.f1(), c.iou()),
    ];
    let legend_x = (WIDTH as f32 - MARGIN_RIGHT + 20.0) as i32;
    let mut y = (MARGIN_TOP + 30.0 * (curves.len() as f32 + 1.0)) as i32;
    for r in 9..=11 {
        draw_hollow_circle_mut(&mut img, (legend_x + 10, y + 8), r - 4, CHOSEN);
    }
    for line in &lines {
        draw_text_mut(
            &mut img,
            CHOSEN,
            legend_x + 26,
            y,
            PxScale::from(TICK_SCALE),
            &font,
            line,
        );
        y += 20;
    }

    let title_w = text_size(PxScale::from(TITLE_SCALE), &font, title).0 as f32;
    let title_x = ((WIDTH as f32 - title_w) / 2.0).max(0.0) as i32;
    draw_text_mut(
        &mut img,
        BLACK,
        title_x,
        18,
        PxScale::from(TITLE_SCALE),
        &font,
        title,
    );
    let x_label = "false positive rate (FPR)";
    let xw = text_size(PxScale::from(LABEL_SCALE), &font, x_label).0 as f32;
    let x_label_x = (MARGIN_LEFT + (Axes::plot_w() - xw) / 2.0) as i32;
    draw_text_mut(
        &mut img,
        BLACK,
        x_label_x,
        (HEIGHT as f32 - MARGIN_BOTTOM + 40.0) as i32,
        PxScale::from(LABEL_SCALE),
        &font,
        x_label,
    );
    // a vertical label, written letter by letter down the left margin
    let y_label = "TPR (recall)";
    let mut ly = (MARGIN_TOP + Axes::plot_h() / 2.0 - 9.0 * y_label.len() as f32) as i32;
    for ch in y_label.chars() {
        draw_text_mut(
            &mut img,
            BLACK,
            12,
            ly,
            PxScale::from(LABEL_SCALE),
            &font,
            &ch.to_string(),
        );
        ly += 18;
    }
    Ok(img)
}

/// Draws the sweep as PNG bytes (for an HTTP reply).
pub fn png_bytes(sweep: &Sweep, title: &str) -> Result<Vec<u8>, RocPlotError> {
    let mut out = std::io::Cursor::new(Vec::new());
    render(sweep, title)?
        .write_to(&mut out, image::ImageFormat::Png)
        .map_err(RocPlotError::Encode)?;
    Ok(out.into_inner())
}

/// Draws the sweep and writes it as a PNG.
pub fn save_png(sweep: &Sweep, title: &str, path: &Path) -> Result<(), RocPlotError> {
    render(sweep, title)?
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| RocPlotError::Write {
            path: path.to_path_buf(),
            source,
        })
}

/// The sweep's points grouped by smoothing amount, each curve sorted by FPR.
fn curves(points: &[SweepPoint]) -> Vec<(u32, Vec<SweepPoint>)> {
    let mut passes: Vec<u32> = points.iter().map(|p| p.passes).collect();
    passes.sort_unstable();
    passes.dedup();
    passes
        .into_iter()
        .map(|n| {
            let mut curve: Vec<SweepPoint> =
                points.iter().filter(|p| p.passes == n).copied().collect();
            curve.sort_by(|a, b| {
                (a.confusion.fpr(), a.confusion.tpr())
                    .partial_cmp(&(b.confusion.fpr(), b.confusion.tpr()))
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
            (n, curve)
        })
        .collect()
}

fn draw_grid_and_ticks(img: &mut RgbImage, font: &FontRef<'_>, axes: &Axes) {
    let scale = PxScale::from(TICK_SCALE);
    for i in 0..=TICKS {
        let t = f64::from(i) / f64::from(TICKS);
        let fpr = t * axes.fpr_max;
        let (x, y_bottom) = axes.to_px(fpr, 0.0);
        let (_, y_top) = axes.to_px(fpr, 1.0);
        draw_line_segment_mut(img, (x, y_top), (x, y_bottom), GRID);
        draw_line_segment_mut(img, (x, y_bottom), (x, y_bottom + 6.0), BLACK);
        let label = format_tick(fpr, axes.fpr_max);
        let w = text_size(scale, font, &label).0 as f32;
        draw_text_mut(
            img,
            BLACK,
            (x - w / 2.0) as i32,
            (y_bottom + 10.0) as i32,
            scale,
            font,
            &label,
        );

        let (x_left, y) = axes.to_px(0.0, t);
        let (x_right, _) = axes.to_px(axes.fpr_max, t);
        draw_line_segment_mut(img, (x_left, y), (x_right, y), GRID);
        draw_line_segment_mut(img, (x_left - 6.0, y), (x_left, y), BLACK);
        let label = format!("{t:.1}");
        let w = text_size(scale, font, &label).0 as f32;
        draw_text_mut(
            img,
            BLACK,
            (x_left - 10.0 - w) as i32,
            (y - 8.0) as i32,
            scale,
            font,
            &label,
        );
    }
    let (x0, y0) = axes.to_px(0.0, 0.0);
    let (x1, y1) = axes.to_px(axes.fpr_max, 1.0);
    thick_line(img, (x0, y0), (x1, y0), BLACK);
    thick_line(img, (x0, y0), (x0, y1), BLACK);
}

fn format_tick(value: f64, axis_max: f64) -> String {
    if axis_max <= 0.02 {
        format!("{value:.4}")
    } else if axis_max <= 0.2 {
        format!("{value:.3}")
    } else {
        format!("{value:.2}")
    }
}

fn legend_entry(img: &mut RgbImage, font: &FontRef<'_>, k: usize, text: &str, colour: Rgb<u8>) {
    let x = (WIDTH as f32 - MARGIN_RIGHT + 20.0) as i32;
    let y = (MARGIN_TOP + 30.0 * k as f32) as i32;
    draw_filled_rect_mut(img, Rect::at(x, y + 6).of_size(20, 5), colour);
    draw_text_mut(img, BLACK, x + 26, y, PxScale::from(TICK_SCALE), font, text);
}

/// A 3-pixel-wide line (one-pixel Bresenham lines are hard to see on a plot).
fn thick_line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), colour: Rgb<u8>) {
    for d in [-1.0, 0.0, 1.0] {
        draw_line_segment_mut(img, (a.0 + d, a.1), (b.0 + d, b.1), colour);
        draw_line_segment_mut(img, (a.0, a.1 + d), (b.0, b.1 + d), colour);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::tuning::{Confusion, Criterion};

    fn toy_sweep() -> Sweep {
        let mut points = Vec::new();
        for passes in [0u32, 2] {
            for k in 0..5u64 {
                points.push(SweepPoint {
                    passes,
                    prior_fg: 0.1 + 0.2 * k as f64,
                    confusion: Confusion {
                        true_positives: 50 + 10 * k + u64::from(passes) * 5,
                        false_negatives: 50 - 10 * k,
                        false_positives: 2 * k,
                        true_negatives: 100 - 2 * k,
                    },
                });
            }
        }
        Sweep {
            points,
            chosen: 8,
            criterion: Criterion::BestF1,
        }
    }

    #[test]
    fn plot_has_curves_axes_and_the_chosen_mark() {
        let img = render(&toy_sweep(), "toy sweep").unwrap();
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        let count = |c: Rgb<u8>| img.pixels().filter(|&&p| p == c).count();
        assert!(count(PALETTE[0]) > 200, "first curve drawn");
        assert!(count(PALETTE[1]) > 200, "second curve drawn");
        assert!(count(CHOSEN) > 100, "chosen point marked");
        assert!(count(BLACK) > 2000, "axes and text drawn");
        let chosen = toy_sweep().chosen_point().confusion;
        let axes = Axes { fpr_max: 0.1 };
        let (x, y) = axes.to_px(chosen.fpr(), chosen.tpr());
        // the ring sits 10 px from the point's centre
        let ring = (x as i32 + 10, y as i32);
        let near =
            (ring.0 - 1..=ring.0 + 1).any(|xx| *img.get_pixel(xx as u32, ring.1 as u32) == CHOSEN);
        assert!(near, "ring around the chosen point at {x},{y}");
    }

    #[test]
    fn empty_sweep_is_refused_and_png_is_written() {
        let empty = Sweep {
            points: vec![],
            chosen: 0,
            criterion: Criterion::BestF1,
        };
        assert!(matches!(render(&empty, "x"), Err(RocPlotError::Empty)));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("roc.png");
        save_png(&toy_sweep(), "toy", &path).unwrap();
        let back = image::open(&path).unwrap();
        assert_eq!((back.width(), back.height()), (WIDTH, HEIGHT));
    }
}
