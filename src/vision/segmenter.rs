//! Colour segmentation (seed 2.1): per-pixel decision, 5×5 block majority, connected
//! regions (8-connectivity), a minimum-area filter, and an ellipse per region.
//!
//! INTERFACE SKELETON — the segmenter helper replaces the bodies; signatures are the
//! contract other modules code against.

use crate::vision::decision_table::DecisionTable;
use crate::vision::region::Region;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// `[segmenter]` in config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmenterConfig {
    /// Block edge, pixels (seed: 5).
    pub block: u32,
    /// Regions with fewer blocks are spurious and dropped.
    pub min_area_blocks: u32,
}

impl Default for SegmenterConfig {
    fn default() -> Self {
        Self {
            block: 5,
            min_area_blocks: 4,
        }
    }
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum SegmentError {
    #[error("segmenter.block must be between 1 and 15, got {0}")]
    BadBlock(u32),
    #[error("frame of {width}x{height} RGB8 needs {expected} bytes, found {found}")]
    WrongLength {
        width: u32,
        height: u32,
        expected: usize,
        found: usize,
    },
}

/// One frame's segmentation: the regions, and the block label grid that says which
/// pixels belong to which region (the seed's second output stream).
#[derive(Clone, Debug, Default)]
pub struct Segmentation {
    pub regions: Vec<Region>,
    /// Block edge, pixels.
    pub block: u32,
    /// Grid size in blocks (frame edges that do not fill a block are not covered).
    pub grid_width: u32,
    pub grid_height: u32,
    /// Row-major block labels: 0 = background, k = `regions[k - 1]`.
    pub labels: Vec<u16>,
}

impl Segmentation {
    /// The region label of pixel (x, y), 0 for background.
    pub fn label_at(&self, x: u32, y: u32) -> u16 {
        let (bx, by) = (x / self.block, y / self.block);
        if bx >= self.grid_width || by >= self.grid_height {
            return 0;
        }
        self.labels[(by * self.grid_width + bx) as usize]
    }

    /// Calls `f(x, y)` for every pixel of region `label`.
    pub fn for_each_pixel(&self, label: u16, mut f: impl FnMut(u32, u32)) {
        for by in 0..self.grid_height {
            for bx in 0..self.grid_width {
                if self.labels[(by * self.grid_width + bx) as usize] == label {
                    for y in by * self.block..(by + 1) * self.block {
                        for x in bx * self.block..(bx + 1) * self.block {
                            f(x, y);
                        }
                    }
                }
            }
        }
    }
}

/// The segmenter, owning buffers reused from frame to frame.
pub struct Segmenter {
    config: SegmenterConfig,
}

impl Segmenter {
    pub fn new(config: SegmenterConfig) -> Result<Self, SegmentError> {
        if !(1..=15).contains(&config.block) {
            return Err(SegmentError::BadBlock(config.block));
        }
        Ok(Self { config })
    }

    pub fn config(&self) -> &SegmenterConfig {
        &self.config
    }

    /// Segments one RGB8 frame with `table`. Writes into `out` (its buffers are reused).
    pub fn segment_into(
        &mut self,
        _table: &DecisionTable,
        _width: u32,
        _height: u32,
        _rgb: &[u8],
        _out: &mut Segmentation,
    ) -> Result<(), SegmentError> {
        todo!("segmenter helper")
    }
}
