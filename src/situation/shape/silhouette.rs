//! An object's silhouette in one eye: a handle on the segmenter's own result (shared,
//! never copied on the hot path), and the bit mask the carving reads, made from it off
//! the hot path. Across the link (eyes and memory in two processes) a silhouette
//! travels as its mask, run-length coded ([`SilhouetteMask::runs`]).

use crate::units::PixelPoint;
use crate::vision::region::PixelBox;
use crate::vision::segmenter::Segmentation;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One region of one eye's object segmentation: its pixel-level pixels once the
/// segmenter refined it, else its blocks; or, on the memory of a split pipeline, the
/// mask the eyes sent of it. Cloning it clones an `Arc`.
#[derive(Clone, Debug)]
pub struct Silhouette {
    source: Source,
}

#[derive(Clone, Debug)]
enum Source {
    /// A region of the segmenter's result, in this process.
    Region {
        segmentation: Arc<Segmentation>,
        label: u16,
    },
    /// A mask made elsewhere (the eyes of a split pipeline).
    Mask(Arc<SilhouetteMask>),
}

impl PartialEq for Silhouette {
    /// The same region of the same segmentation, or equal masks.
    fn eq(&self, other: &Self) -> bool {
        match (&self.source, &other.source) {
            (
                Source::Region {
                    segmentation: a,
                    label: la,
                },
                Source::Region {
                    segmentation: b,
                    label: lb,
                },
            ) => Arc::ptr_eq(a, b) && la == lb,
            (Source::Mask(a), Source::Mask(b)) => a == b,
            _ => false,
        }
    }
}

impl Silhouette {
    /// Region `label` of `segmentation`; `None` when the label names no region.
    pub fn new(segmentation: Arc<Segmentation>, label: u32) -> Option<Self> {
        let label = u16::try_from(label).ok()?;
        segmentation.region(label)?;
        Some(Self {
            source: Source::Region {
                segmentation,
                label,
            },
        })
    }

    /// A silhouette that is `mask` (made by another process).
    pub fn from_mask(mask: SilhouetteMask) -> Self {
        Self {
            source: Source::Mask(Arc::new(mask)),
        }
    }

    /// The region's bounding box.
    pub fn bbox(&self) -> Option<PixelBox> {
        match &self.source {
            Source::Region {
                segmentation,
                label,
            } => segmentation.region(*label).map(|r| r.bbox),
            Source::Mask(mask) => Some(mask.bbox),
        }
    }

    /// The bit mask of its pixels over its bounding box.
    pub fn mask(&self) -> Option<SilhouetteMask> {
        let (segmentation, label) = match &self.source {
            Source::Region {
                segmentation,
                label,
            } => (segmentation, *label),
            Source::Mask(mask) => return Some(SilhouetteMask::clone(mask)),
        };
        let bbox = self.bbox()?;
        let mut mask = SilhouetteMask {
            bbox,
            bits: vec![false; bbox.width as usize * bbox.height as usize],
        };
        segmentation.for_each_pixel(label, |x, y| {
            if bbox.contains(x, y) {
                let index = (y - bbox.y) as usize * bbox.width as usize + (x - bbox.x) as usize;
                mask.bits[index] = true;
            }
        });
        Some(mask)
    }
}

/// The left and right silhouettes of one object percept.
#[derive(Clone, Debug, PartialEq)]
pub struct SilhouettePair {
    pub left: Silhouette,
    pub right: Silhouette,
}

/// A silhouette as bits over its bounding box.
#[derive(Clone, Debug, PartialEq)]
pub struct SilhouetteMask {
    pub bbox: PixelBox,
    /// Row-major over the box.
    bits: Vec<bool>,
}

impl SilhouetteMask {
    /// A mask from a predicate over the pixels of `bbox` (tests, tools).
    pub fn from_fn(bbox: PixelBox, inside: impl Fn(u32, u32) -> bool) -> Self {
        let mut bits = Vec::with_capacity(bbox.width as usize * bbox.height as usize);
        for y in bbox.y..bbox.y + bbox.height {
            for x in bbox.x..bbox.x + bbox.width {
                bits.push(inside(x, y));
            }
        }
        Self { bbox, bits }
    }

    /// Whether pixel (x, y) is in the silhouette.
    pub fn contains_pixel(&self, x: i64, y: i64) -> bool {
        let (bx, by) = (i64::from(self.bbox.x), i64::from(self.bbox.y));
        if x < bx || y < by {
            return false;
        }
        let (dx, dy) = ((x - bx) as usize, (y - by) as usize);
        if dx >= self.bbox.width as usize || dy >= self.bbox.height as usize {
            return false;
        }
        self.bits[dy * self.bbox.width as usize + dx]
    }

    /// Whether the pixel a point projects to (nearest pixel centre) is in the silhouette.
    pub fn contains(&self, p: PixelPoint) -> bool {
        p.x.is_finite()
            && p.y.is_finite()
            && self.contains_pixel(p.x.round() as i64, p.y.round() as i64)
    }

    /// How many pixels it covers.
    pub fn area(&self) -> usize {
        self.bits.iter().filter(|&&b| b).count()
    }

    /// The mask run-length coded, row-major over its box: the lengths of alternate
    /// runs, outside first (so a mask whose first pixel is inside starts with 0).
    pub fn runs(&self) -> MaskRuns {
        let mut runs = Vec::new();
        let (mut inside, mut length) = (false, 0u32);
        for &bit in &self.bits {
            if bit != inside {
                runs.push(length);
                (inside, length) = (bit, 0);
            }
            length += 1;
        }
        runs.push(length);
        MaskRuns {
            bbox: self.bbox,
            runs,
        }
    }

    /// The mask `runs` codes; an error when the runs do not cover its box exactly.
    pub fn from_runs(coded: &MaskRuns) -> Result<Self, MaskRunsError> {
        let b = coded.bbox;
        let area = u64::from(b.width) * u64::from(b.height);
        let total: u64 = coded.runs.iter().map(|&r| u64::from(r)).sum();
        if total != area || area > MAX_MASK_PIXELS {
            return Err(MaskRunsError {
                width: b.width,
                height: b.height,
                covered: total,
            });
        }
        let mut bits = Vec::with_capacity(area as usize);
        for (k, &run) in coded.runs.iter().enumerate() {
            bits.extend(std::iter::repeat_n(k % 2 == 1, run as usize));
        }
        Ok(Self { bbox: b, bits })
    }
}

/// The largest mask read from the wire: a whole 4096 × 4096 image.
const MAX_MASK_PIXELS: u64 = 4096 * 4096;

/// A [`SilhouetteMask`] as it crosses the link: its box and run lengths.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MaskRuns {
    pub bbox: PixelBox,
    /// Alternate runs, outside first, row-major over the box.
    pub runs: Vec<u32>,
}

/// Run lengths that do not make a mask of their box.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "silhouette runs cover {covered} pixels of a {width}x{height} box (they must cover it exactly, at most 4096x4096)"
)]
pub struct MaskRunsError {
    pub width: u32,
    pub height: u32,
    pub covered: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bbox(x: u32, y: u32, width: u32, height: u32) -> PixelBox {
        PixelBox {
            x,
            y,
            width,
            height,
        }
    }

    #[test]
    fn runs_code_a_mask_exactly() {
        // A disc, a mask that starts inside, an empty one and a full one.
        let masks = [
            SilhouetteMask::from_fn(bbox(10, 20, 9, 7), |x, y| {
                (f64::from(x) - 14.0).hypot(f64::from(y) - 23.0) <= 3.0
            }),
            SilhouetteMask::from_fn(bbox(0, 0, 4, 3), |x, _| x < 2),
            SilhouetteMask::from_fn(bbox(5, 5, 3, 3), |_, _| false),
            SilhouetteMask::from_fn(bbox(5, 5, 3, 3), |_, _| true),
        ];
        for mask in masks {
            let coded = mask.runs();
            assert_eq!(coded.bbox, mask.bbox);
            let back = SilhouetteMask::from_runs(&coded).unwrap();
            assert_eq!(back, mask);
            assert_eq!(back.area(), mask.area());
        }
        // A row of 4 that starts inside: no outside pixels first.
        let starts_inside = SilhouetteMask::from_fn(bbox(0, 0, 4, 1), |x, _| x < 3).runs();
        assert_eq!(starts_inside.runs, vec![0, 3, 1]);
        let full = SilhouetteMask::from_fn(bbox(5, 5, 3, 3), |_, _| true);
        let from_mask = Silhouette::from_mask(full.clone());
        assert_eq!(from_mask.bbox(), Some(full.bbox));
        assert_eq!(from_mask.mask(), Some(full));
    }

    #[test]
    fn runs_that_miss_their_box_are_refused() {
        let short = MaskRuns {
            bbox: bbox(0, 0, 4, 4),
            runs: vec![3, 4],
        };
        let error = SilhouetteMask::from_runs(&short).unwrap_err();
        assert_eq!(error.covered, 7);
        assert!(
            error.to_string().contains("cover 7 pixels of a 4x4 box"),
            "{error}"
        );
        let huge = MaskRuns {
            bbox: bbox(0, 0, 100_000, 100_000),
            runs: vec![u32::MAX; 3],
        };
        assert!(SilhouetteMask::from_runs(&huge).is_err());
    }
}
