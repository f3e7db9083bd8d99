//! An object's silhouette in one eye: a handle on the segmenter's own result (shared,
//! never copied on the hot path), and the bit mask the carving reads, made from it off
//! the hot path.

use crate::units::PixelPoint;
use crate::vision::region::PixelBox;
use crate::vision::segmenter::Segmentation;
use std::sync::Arc;

/// One region of one eye's object segmentation: its pixel-level pixels once the
/// segmenter refined it, else its blocks. Cloning it clones an `Arc`.
#[derive(Clone, Debug)]
pub struct Silhouette {
    segmentation: Arc<Segmentation>,
    label: u16,
}

impl PartialEq for Silhouette {
    /// The same region of the same segmentation.
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.segmentation, &other.segmentation) && self.label == other.label
    }
}

impl Silhouette {
    /// Region `label` of `segmentation`; `None` when the label names no region.
    pub fn new(segmentation: Arc<Segmentation>, label: u32) -> Option<Self> {
        let label = u16::try_from(label).ok()?;
        segmentation.region(label)?;
        Some(Self {
            segmentation,
            label,
        })
    }

    /// The region's bounding box.
    pub fn bbox(&self) -> Option<PixelBox> {
        self.segmentation.region(self.label).map(|r| r.bbox)
    }

    /// The bit mask of its pixels over its bounding box.
    pub fn mask(&self) -> Option<SilhouetteMask> {
        let bbox = self.bbox()?;
        let mut mask = SilhouetteMask {
            bbox,
            bits: vec![false; bbox.width as usize * bbox.height as usize],
        };
        self.segmentation.for_each_pixel(self.label, |x, y| {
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
}
