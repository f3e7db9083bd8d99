//! Human faces in one eye (seed 2, `facedetect`), matched across the eyes and ranged
//! into the human's head position.
//!
//! The detector is SeetaFace's funnel cascade (`rustface`), with its frontal model
//! compiled in (`assets/models/`): nothing is read from disk or downloaded at run
//! time. It works on grey levels; a frame is converted once per call. It costs tens of
//! milliseconds per frame, so the pipeline runs it off the hot path at its own rate
//! (`pipeline::stages::face`), inside a region of interest once the head is known.

use crate::assignment::{Gate, assign};
use crate::frame::Frame;
use crate::geometry::Rig;
use crate::units::{PixelPoint, TablePoint};
use crate::vision::triangulation::{TriangulationError, triangulate};
use serde::{Deserialize, Serialize};

/// SeetaFace's frontal model, as the `rustface` crate ships it (BSD-2; see
/// `assets/models/SOURCE.md`).
static FRONTAL_MODEL: &[u8] = include_bytes!("../../assets/models/seeta_fd_frontal_v1.0.bin");

/// The smallest face window the cascade accepts, pixels.
pub const MIN_WINDOW_PX: u32 = 20;

/// The most candidates of a coarse whole-frame search checked at full scale (the best
/// scoring first): each check costs a full-scale search of its region.
const MAX_COARSE_CANDIDATES: usize = 4;

/// Why faces cannot be looked for.
#[derive(Debug, thiserror::Error)]
pub enum FaceError {
    /// The compiled-in model does not parse (a damaged build).
    #[error("the face model does not load: {0}")]
    Model(#[from] std::io::Error),
    /// A setting is out of range.
    #[error("face detection setting {key} = {value}: {why}")]
    Config {
        /// The `[faces]` key.
        key: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
}

/// How faces are looked for (`[faces]` in the config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaceConfig {
    /// Run face detection at all.
    pub enabled: bool,
    /// Face detections per second of capture time (each a stereo pair), off the hot path.
    pub rate_hz: f64,
    /// The smallest face looked for, full-frame pixels (≥ 20 × `downscale`). A head at
    /// the far side of the table is 60–80 px wide at 720×480; a larger minimum is cheaper.
    pub min_face_px: u32,
    /// A search of the whole frame (no head known yet) looks at it shrunk this many
    /// times (box average): a quarter of the pixels at 2, for faces of at least 40 px.
    /// The search around a head already found is at full scale, where a face found
    /// near the threshold shrunk scores surely.
    pub downscale: u32,
    /// The cascade's last-stage score a face must exceed (rustface's example uses 2.0).
    pub score_threshold: f64,
    /// The score a candidate of the shrunk whole-frame search must exceed to be checked
    /// at full scale (≤ `score_threshold`; a lenient first pass).
    pub coarse_score_threshold: f64,
    /// The image pyramid's scale step (0 < s < 1; smaller is faster, coarser).
    pub pyramid_scale: f32,
    /// The sliding window's step, pixels.
    pub window_step_px: u32,
    /// Once the head is known, the next search covers the last face's box grown this
    /// many times about its centre; the whole frame only when nothing is found there.
    pub roi_scale: f64,
    /// The two frames of a face pair at most this far apart in capture time, seconds.
    pub max_pair_skew_s: f64,
    /// Faces of one head in the two eyes: rows at most this far apart, pixels.
    pub max_row_difference_px: f64,
    /// Faces of one head in the two eyes: sizes at most this ratio apart (≥ 1).
    pub max_size_ratio: f64,
}

impl Default for FaceConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 2.0,
            min_face_px: 40,
            downscale: 2,
            score_threshold: 2.0,
            coarse_score_threshold: 0.5,
            pyramid_scale: 0.8,
            window_step_px: 4,
            roi_scale: 2.5,
            max_pair_skew_s: 0.04,
            max_row_difference_px: 12.0,
            max_size_ratio: 1.5,
        }
    }
}

impl FaceConfig {
    /// Refuses settings the cascade would panic on or that make no sense.
    pub fn validate(&self) -> Result<(), FaceError> {
        let bad = |key, value: f64, why| Err(FaceError::Config { key, value, why });
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 60.0) {
            return bad("faces.rate_hz", self.rate_hz, "must be in (0, 60]");
        }
        if !(1..=8).contains(&self.downscale) {
            return bad("faces.downscale", self.downscale.into(), "must be 1 to 8");
        }
        if self.min_face_px < MIN_WINDOW_PX * self.downscale {
            return bad(
                "faces.min_face_px",
                self.min_face_px.into(),
                "must be at least 20 × faces.downscale",
            );
        }
        if !(self.score_threshold.is_finite() && self.score_threshold > 0.0) {
            return bad("faces.score_threshold", self.score_threshold, "must be > 0");
        }
        if !(self.coarse_score_threshold.is_finite()
            && self.coarse_score_threshold > 0.0
            && self.coarse_score_threshold <= self.score_threshold)
        {
            return bad(
                "faces.coarse_score_threshold",
                self.coarse_score_threshold,
                "must be > 0 and at most faces.score_threshold",
            );
        }
        if !(self.pyramid_scale > 0.0 && self.pyramid_scale < 1.0) {
            return bad(
                "faces.pyramid_scale",
                self.pyramid_scale.into(),
                "must be in (0, 1)",
            );
        }
        if self.window_step_px == 0 {
            return bad("faces.window_step_px", 0.0, "must be at least 1");
        }
        if !(self.roi_scale.is_finite() && self.roi_scale >= 1.0) {
            return bad("faces.roi_scale", self.roi_scale, "must be ≥ 1");
        }
        if !(self.max_pair_skew_s.is_finite() && self.max_pair_skew_s >= 0.0) {
            return bad("faces.max_pair_skew_s", self.max_pair_skew_s, "must be ≥ 0");
        }
        if !(self.max_row_difference_px.is_finite() && self.max_row_difference_px >= 0.0) {
            return bad(
                "faces.max_row_difference_px",
                self.max_row_difference_px,
                "must be ≥ 0",
            );
        }
        if !(self.max_size_ratio.is_finite() && self.max_size_ratio >= 1.0) {
            return bad("faces.max_size_ratio", self.max_size_ratio, "must be ≥ 1");
        }
        Ok(())
    }

    /// Capture-time seconds between two face detections.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// A face found in one eye: its box in full-frame pixels and the cascade's score.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FaceBox {
    /// Left column, pixels.
    pub x: f64,
    /// Top row, pixels.
    pub y: f64,
    /// Width, pixels.
    pub width: f64,
    /// Height, pixels.
    pub height: f64,
    /// The cascade's score (higher is surer).
    pub score: f64,
}

impl FaceBox {
    /// The box's centre.
    pub fn centre(&self) -> PixelPoint {
        PixelPoint::new(self.x + self.width / 2.0, self.y + self.height / 2.0)
    }

    /// Whether `p` lies inside the box.
    pub fn contains(&self, p: PixelPoint) -> bool {
        p.x >= self.x && p.x <= self.x + self.width && p.y >= self.y && p.y <= self.y + self.height
    }

    /// The box grown `scale` times about its centre, clipped to a `width`×`height`
    /// image: where the next search looks first.
    pub fn grown(&self, scale: f64, width: u32, height: u32) -> PixelRect {
        let c = self.centre();
        let (half_w, half_h) = (self.width * scale / 2.0, self.height * scale / 2.0);
        let x0 = (c.x - half_w).floor().clamp(0.0, f64::from(width)) as u32;
        let y0 = (c.y - half_h).floor().clamp(0.0, f64::from(height)) as u32;
        let x1 = (c.x + half_w).ceil().clamp(0.0, f64::from(width)) as u32;
        let y1 = (c.y + half_h).ceil().clamp(0.0, f64::from(height)) as u32;
        PixelRect {
            x: x0,
            y: y0,
            width: x1.saturating_sub(x0),
            height: y1.saturating_sub(y0),
        }
    }
}

/// A rectangle of whole pixels (a search region).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

/// The face detector of one eye (it keeps its scratch buffers between frames).
///
/// `rustface`'s detector is not `Send`: it lives on the thread that made it.
pub struct FaceDetector {
    detector: Box<dyn rustface::Detector>,
    config: FaceConfig,
    grey: Vec<u8>,
}

impl FaceDetector {
    /// A detector with the compiled-in model; refuses bad settings.
    pub fn new(config: FaceConfig) -> Result<Self, FaceError> {
        config.validate()?;
        let model = rustface::read_model(FRONTAL_MODEL)?;
        let mut detector = rustface::create_detector_with_model(model);
        detector.set_score_thresh(config.score_threshold);
        detector.set_pyramid_scale_factor(config.pyramid_scale);
        detector.set_slide_window_step(config.window_step_px, config.window_step_px);
        Ok(Self {
            detector,
            config,
            grey: Vec::new(),
        })
    }

    /// Its settings.
    pub fn config(&self) -> &FaceConfig {
        &self.config
    }

    /// The faces in the whole frame, best first: a search with no head known yet.
    ///
    /// Coarse to fine: the frame shrunk `faces.downscale` times is searched with the
    /// lenient `faces.coarse_score_threshold`, and each candidate is kept only if the
    /// full-scale search around it (its box grown `faces.roi_scale` times) finds the
    /// face at `faces.score_threshold`. Shrunk, a far-side face of 55 px scores near the
    /// threshold and is missed look after look; unshrunk it scores surely.
    pub fn detect(&mut self, frame: &Frame) -> Vec<FaceBox> {
        let whole = PixelRect {
            x: 0,
            y: 0,
            width: frame.width,
            height: frame.height,
        };
        let k = self.config.downscale;
        if k == 1 {
            return self.search(frame, whole, 1);
        }
        self.detector
            .set_score_thresh(self.config.coarse_score_threshold);
        let candidates = self.search(frame, whole, k);
        self.detector.set_score_thresh(self.config.score_threshold);
        let mut faces: Vec<FaceBox> = Vec::new();
        for candidate in candidates.iter().take(MAX_COARSE_CANDIDATES) {
            for face in self.detect_around(frame, candidate) {
                // Two candidates' regions can overlap and find one face twice.
                if !faces.iter().any(|f| f.contains(face.centre())) {
                    faces.push(face);
                }
            }
        }
        faces.sort_by(|a, b| b.score.total_cmp(&a.score));
        faces
    }

    /// The faces inside `region` of the frame, in full-frame pixels, best first. The
    /// region is searched at full scale: it is small (around a head already found), and
    /// a face found shrunk is kept more surely unshrunk.
    pub fn detect_in(&mut self, frame: &Frame, region: PixelRect) -> Vec<FaceBox> {
        self.search(frame, region, 1)
    }

    /// The faces at full scale in `face`'s box grown `faces.roi_scale` times: where a face
    /// found before (the last look's, or a coarse candidate) is looked for again.
    pub fn detect_around(&mut self, frame: &Frame, face: &FaceBox) -> Vec<FaceBox> {
        let region = face.grown(self.config.roi_scale, frame.width, frame.height);
        self.detect_in(frame, region)
    }

    /// The cascade over `region` shrunk `shrink` times.
    fn search(&mut self, frame: &Frame, region: PixelRect, shrink: u32) -> Vec<FaceBox> {
        let x1 = region.x.saturating_add(region.width).min(frame.width);
        let y1 = region.y.saturating_add(region.height).min(frame.height);
        let (x0, y0) = (region.x.min(x1), region.y.min(y1));
        let (w, h) = ((x1 - x0) / shrink, (y1 - y0) / shrink);
        // Smaller than the smallest face: nothing to find (and the cascade needs a window).
        let min_window = self.config.min_face_px / shrink;
        if w < min_window || h < min_window {
            return Vec::new();
        }
        self.detector.set_min_face_size(min_window);
        self.shrink_to_grey(frame, (x0, y0), (w, h), shrink);
        let image = rustface::ImageData::new(&self.grey, w, h);
        let scale = f64::from(shrink);
        let mut faces: Vec<FaceBox> = self
            .detector
            .detect(&image)
            .iter()
            .map(|f| {
                let b = f.bbox();
                FaceBox {
                    x: f64::from(b.x()) * scale + f64::from(x0),
                    y: f64::from(b.y()) * scale + f64::from(y0),
                    width: f64::from(b.width()) * scale,
                    height: f64::from(b.height()) * scale,
                    score: f.score(),
                }
            })
            .collect();
        faces.sort_by(|a, b| b.score.total_cmp(&a.score));
        faces
    }

    /// The grey levels of the `w`×`h` grid of `shrink`-square cells from `origin`, each
    /// the cells' mean: Rec. 709 luma in integers, as image's `to_luma8` gives it and
    /// rustface's example feeds the model (with BT.601's weights one portrait fewer of
    /// ten is found).
    fn shrink_to_grey(
        &mut self,
        frame: &Frame,
        origin: (u32, u32),
        (w, h): (u32, u32),
        shrink: u32,
    ) {
        let (k, width, rgb) = (shrink as usize, frame.width as usize, frame.pixels());
        let luma = |p: &[u8]| {
            (u32::from(p[0]) * 2126 + u32::from(p[1]) * 7152 + u32::from(p[2]) * 722 + 5000) / 10000
        };
        self.grey.clear();
        self.grey.reserve(w as usize * h as usize);
        let cell = (k * k) as u32;
        for gy in 0..h as usize {
            for gx in 0..w as usize {
                let mut sum = 0;
                for dy in 0..k {
                    let row = origin.1 as usize + gy * k + dy;
                    let start = (row * width + origin.0 as usize + gx * k) * 3;
                    sum += rgb[start..start + 3 * k]
                        .chunks_exact(3)
                        .map(luma)
                        .sum::<u32>();
                }
                self.grey.push(((sum + cell / 2) / cell) as u8);
            }
        }
    }
}

/// Pairs the faces of the left eye with those of the right that can be one head:
/// rows within `max_row_difference_px`, positive disparity, sizes within
/// `max_size_ratio`; the least total row difference wins. `(left, right)` indices.
pub fn pair_faces(left: &[FaceBox], right: &[FaceBox], config: &FaceConfig) -> Vec<(usize, usize)> {
    let cost = |l: usize, r: usize| {
        let (a, b) = (&left[l], &right[r]);
        let (ca, cb) = (a.centre(), b.centre());
        let rows = (ca.y - cb.y).abs();
        let ratio = a.width.max(b.width) / a.width.min(b.width).max(f64::MIN_POSITIVE);
        (ca.x - cb.x > 0.0
            && rows <= config.max_row_difference_px
            && ratio <= config.max_size_ratio)
            .then_some(rows)
    };
    // Leaving a face unpaired costs more than any admissible pair, so every head that
    // can be paired is.
    let unpaired = config.max_row_difference_px + 1.0;
    let gate = Gate {
        max_cost: config.max_row_difference_px,
        unpaired_row: unpaired,
        unpaired_column: unpaired,
    };
    assign(left.len(), right.len(), cost, &gate)
        .pairs
        .into_iter()
        .map(|(l, r, _)| (l, r))
        .collect()
}

/// The table-frame point between the eyes of a face seen at `left` and `right`: the
/// boxes' centres ranged by the rig's triangulation.
pub fn locate_head(
    rig: &Rig,
    left: &FaceBox,
    right: &FaceBox,
) -> Result<TablePoint, TriangulationError> {
    triangulate(rig, left.centre(), right.centre()).map(|p| rig.head_to_table(p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{CameraId, SessionTime};
    use crate::geometry::RigConfig;

    fn square(centre: PixelPoint, size: f64) -> FaceBox {
        FaceBox {
            x: centre.x - size / 2.0,
            y: centre.y - size / 2.0,
            width: size,
            height: size,
            score: 5.0,
        }
    }

    fn grey_frame(width: u32, height: u32, level: u8) -> Frame {
        let pixels = vec![level; (width * height * 3) as usize];
        Frame::new(CameraId::Left, 0, SessionTime(0.0), width, height, pixels).expect("frame")
    }

    #[test]
    fn the_compiled_in_model_loads_and_a_blank_frame_has_no_face() {
        let mut detector = FaceDetector::new(FaceConfig::default()).expect("model");
        assert!(detector.detect(&grey_frame(160, 120, 128)).is_empty());
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let small = FaceConfig {
            min_face_px: 30,
            downscale: 2,
            ..FaceConfig::default()
        };
        let e = FaceDetector::new(small).err().expect("refused");
        assert!(e.to_string().contains("faces.min_face_px"), "{e}");
    }

    #[test]
    fn a_region_smaller_than_the_smallest_face_is_empty_not_a_panic() {
        let mut detector = FaceDetector::new(FaceConfig::default()).expect("model");
        let region = PixelRect {
            x: 50,
            y: 50,
            width: 40,
            height: 40,
        };
        assert!(
            detector
                .detect_in(&grey_frame(64, 64, 200), region)
                .is_empty()
        );
        // A frame smaller shrunk than the smallest face, too.
        assert!(detector.detect(&grey_frame(60, 60, 200)).is_empty());
    }

    #[test]
    fn a_head_seen_by_both_eyes_is_ranged_where_it_is() {
        let rig = Rig::from_config(&RigConfig::default()).expect("rig");
        // A head at the far side of the table, eye height of a seated person.
        let head = TablePoint::new(0.08, 0.55, 0.35);
        let size = 60.0;
        let (l, r) = (
            rig.project(CameraId::Left, head).expect("left sees it"),
            rig.project(CameraId::Right, head).expect("right sees it"),
        );
        // A second face in the right eye only, at another row: it must stay unpaired.
        let left = [square(l, size)];
        let right = [
            square(PixelPoint::new(r.x - 40.0, r.y + 80.0), size),
            square(r, size * 1.1),
        ];
        let pairs = pair_faces(&left, &right, &FaceConfig::default());
        assert_eq!(pairs, vec![(0, 1)]);
        let found = locate_head(&rig, &left[0], &right[1]).expect("ranged");
        assert!(found.distance(head).0 < 1e-3, "{found:?} vs {head:?}");
    }

    #[test]
    fn faces_with_negative_disparity_or_unlike_sizes_do_not_pair() {
        let config = FaceConfig::default();
        let left = [square(PixelPoint::new(300.0, 100.0), 50.0)];
        let behind = [square(PixelPoint::new(320.0, 100.0), 50.0)];
        assert!(pair_faces(&left, &behind, &config).is_empty());
        let twice = [square(PixelPoint::new(280.0, 100.0), 100.0)];
        assert!(pair_faces(&left, &twice, &config).is_empty());
    }
}
