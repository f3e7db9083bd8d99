//! Colour segmentation (seed 2.1): per-pixel decision, block majority, connected
//! regions (8-connectivity), a minimum-area filter, and an ellipse per region.
//!
//! Conventions match the OpenCV peer (`shared/tools/peer_opencv_segmenter.py`) so the two
//! can be compared region for region on the same decision table:
//! * a `B×B` block is foreground when at least `⌈B²/2⌉` of its pixels are;
//! * frame edges that do not fill a whole block are cropped (their pixels are background);
//! * components are 8-connected on the block grid; those with fewer than
//!   `min_area_blocks` blocks are dropped, the survivors numbered `1..=K` in raster order
//!   of their first block;
//! * moments are the exact full-resolution moments of the region's pixels (pixel
//!   centres at integer coordinates), computed from block moments:
//!   `c = B·c_b + (B−1)/2`, `var = B²·var_b + (B²−1)/12`, `cov = B²·cov_b`;
//! * the ellipse of equal second moments has full axes `4√λ₁`, `4√λ₂` and angle
//!   `½·atan2(2·cov, var_x − var_y)` in (−π/2, π/2], 0 for a circle.
//!
//! The hot loop (lookup fused with the block vote) lives in [`kernels`]; labelling is
//! a two-pass union-find on the block grid that gathers each region's moments in the
//! same pass. Every buffer lives in the [`Segmenter`] or the caller's [`Segmentation`]
//! and is reused: a steady stream of same-size frames allocates nothing.

mod kernels;
mod refine;

pub use refine::{FinePixels, refine};

use crate::frame::Frame;
use crate::units::{PixelPoint, Rgb8};
use crate::vision::cloth_model::ClothConfig;
use crate::vision::decision_table::DecisionTable;
use crate::vision::region::{Ellipse, PixelBox, Region};
use kernels::{FAST_TABLE_CELLS, FastTable, IndexKernel, RGB_BYTES, VoteFrame};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Smallest block edge, pixels.
pub const MIN_BLOCK: u32 = 1;
/// Largest block edge, pixels: a block's count (≤ 15² = 225) must fit the kernel's u8.
pub const MAX_BLOCK: u32 = 15;
/// Largest frame edge accepted, pixels. It keeps every moment sum exact in u64 (and the
/// byte length of a frame far from overflow); real cameras are well inside it.
pub const MAX_FRAME_EDGE: u32 = 16384;
/// Most regions one frame can label: labels are u16, 0 being background.
pub const MAX_REGIONS: usize = u16::MAX as usize;

/// Bits a channel of the fast path's tables (32 bins).
const FAST_TABLE_BITS: u32 = 5;
/// Below this fraction of `(var_x + var_y) / 2`, a covariance is rounding noise (it
/// would flip the angle between ±π/2) and the ellipse is a circle (angle 0): the peer's
/// rule.
const ELLIPSE_DEGENERACY_TOLERANCE: f64 = 1e-9;
/// Full axis length over the square root of the variance along it.
const AXIS_LENGTH_PER_SQRT_VARIANCE: f64 = 4.0;

/// `[segmenter]` in config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmenterConfig {
    /// Block edge, pixels (seed: 5).
    pub block: u32,
    /// Regions with fewer blocks are spurious and dropped.
    pub min_area_blocks: u32,
    /// The pipeline refines each region to pixel level after the block vote
    /// (`segmenter::refine`): centres and hand tips to a fraction of a pixel instead of half a
    /// block, which stereo turns into centimetres of depth. Off, regions are exactly
    /// the seed's (and the OpenCV peer's) block-level ones.
    pub refine_pixels: bool,
    /// `[segmenter.cloth]`: the table cloth learned online from each eye and made
    /// background in its tables (`vision::cloth_model`).
    pub cloth: ClothConfig,
}

impl Default for SegmenterConfig {
    fn default() -> Self {
        Self {
            block: 5,
            min_area_blocks: 4,
            refine_pixels: true,
            cloth: ClothConfig::default(),
        }
    }
}

/// Why a frame could not be segmented (or a segmenter not built).
#[derive(Debug, Error, PartialEq, Eq)]
pub enum SegmentError {
    /// The configured block edge is outside `MIN_BLOCK..=MAX_BLOCK`.
    #[error("segmenter.block must be between 1 and 15, got {0}")]
    BadBlock(u32),
    /// The pixel buffer's length does not match the frame's size.
    #[error("frame of {width}x{height} RGB8 needs {expected} bytes, found {found}")]
    WrongLength {
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
        /// `width * height * 3`.
        expected: usize,
        /// The buffer's length.
        found: usize,
    },
    /// A frame with no pixels.
    #[error("frame is empty ({width}x{height})")]
    EmptyFrame {
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
    },
    /// A frame edge beyond [`MAX_FRAME_EDGE`].
    #[error("frame of {width}x{height} is too large: at most {max} pixels an edge")]
    FrameTooLarge {
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
        /// [`MAX_FRAME_EDGE`].
        max: u32,
    },
    /// More regions survived the area filter than u16 labels can number. It takes a
    /// speckled frame at block 1 (or 2 with `min_area_blocks` ≤ 1 on very large frames).
    #[error(
        "frame has {found} regions, more than the {max} a u16 label grid can number \
         (raise segmenter.block or segmenter.min_area_blocks)"
    )]
    TooManyRegions {
        /// Regions that survived the area filter.
        found: usize,
        /// [`MAX_REGIONS`].
        max: usize,
    },
}

/// One frame's segmentation: the regions, and the block label grid that says which
/// pixels belong to which region (the seed's second output stream).
#[derive(Clone, Debug, Default)]
pub struct Segmentation {
    /// The regions, `regions[k - 1]` carrying label `k`, in raster order of their first block.
    pub regions: Vec<Region>,
    /// Block edge, pixels.
    pub block: u32,
    /// Grid size in blocks (frame edges that do not fill a block are not covered).
    pub grid_width: u32,
    /// Grid height in blocks.
    pub grid_height: u32,
    /// Row-major block labels: 0 = background, k = `regions[k - 1]`.
    pub labels: Vec<u16>,
    /// Each region's pixels at pixel level, once [`refine`] has run; empty before.
    pub fine: FinePixels,
}

impl Segmentation {
    /// The region label of pixel (x, y), 0 for background (and outside the grid).
    pub fn label_at(&self, x: u32, y: u32) -> u16 {
        if self.block == 0 {
            return 0;
        }
        let (bx, by) = (x / self.block, y / self.block);
        if bx >= self.grid_width || by >= self.grid_height {
            return 0;
        }
        let index = by as usize * self.grid_width as usize + bx as usize;
        self.labels.get(index).copied().unwrap_or(0)
    }

    /// Calls `f(x, y)` for every pixel of region `label`: its refined pixels once
    /// [`refine`] has run, else every pixel of its blocks.
    pub fn for_each_pixel(&self, label: u16, mut f: impl FnMut(u32, u32)) {
        if let Some(points) = self.fine.of(label) {
            for &[x, y] in points {
                f(u32::from(x), u32::from(y));
            }
            return;
        }
        if self.grid_width == 0 {
            return;
        }
        let rows = self.labels.chunks_exact(self.grid_width as usize);
        for (by, row) in (0..self.grid_height).zip(rows) {
            for (bx, &block_label) in (0..self.grid_width).zip(row) {
                if block_label == label {
                    for y in by * self.block..(by + 1) * self.block {
                        for x in bx * self.block..(bx + 1) * self.block {
                            f(x, y);
                        }
                    }
                }
            }
        }
    }

    /// The region with label `label`, if there is one.
    pub fn region(&self, label: u16) -> Option<&Region> {
        usize::from(label)
            .checked_sub(1)
            .and_then(|i| self.regions.get(i))
    }
}

/// Sums over one component's blocks, in block-grid coordinates, exact in integers.
#[derive(Clone, Copy, Debug)]
struct BlockMoments {
    count: u64,
    sum_x: u64,
    sum_y: u64,
    sum_xx: u64,
    sum_yy: u64,
    sum_xy: u64,
    min_x: u32,
    max_x: u32,
    min_y: u32,
    max_y: u32,
}

impl BlockMoments {
    const EMPTY: Self = Self {
        count: 0,
        sum_x: 0,
        sum_y: 0,
        sum_xx: 0,
        sum_yy: 0,
        sum_xy: 0,
        min_x: u32::MAX,
        max_x: 0,
        min_y: u32::MAX,
        max_y: 0,
    };

    #[inline]
    fn add_block(&mut self, x: u32, y: u32) {
        let (x64, y64) = (u64::from(x), u64::from(y));
        self.count += 1;
        self.sum_x += x64;
        self.sum_y += y64;
        self.sum_xx += x64 * x64;
        self.sum_yy += y64 * y64;
        self.sum_xy += x64 * y64;
        self.min_x = self.min_x.min(x);
        self.max_x = self.max_x.max(x);
        self.min_y = self.min_y.min(y);
        self.max_y = self.max_y.max(y);
    }

    fn merge(&mut self, other: &Self) {
        self.count += other.count;
        self.sum_x += other.sum_x;
        self.sum_y += other.sum_y;
        self.sum_xx += other.sum_xx;
        self.sum_yy += other.sum_yy;
        self.sum_xy += other.sum_xy;
        self.min_x = self.min_x.min(other.min_x);
        self.max_x = self.max_x.max(other.max_x);
        self.min_y = self.min_y.min(other.min_y);
        self.max_y = self.max_y.max(other.max_y);
    }

    /// The region at full resolution for block edge `block` (`count` must be > 0).
    fn region(&self, label: u32, block: u32) -> Region {
        let b = f64::from(block);
        let b2 = b * b;
        let n = self.count as f64;
        // Central moments from exact integer numerators (n·Σx² − (Σx)²): one rounding,
        // no cancellation, whatever the region's place in the frame.
        let central = |sum_pp: u64, sum_p: u64, sum_q: u64| {
            let numerator =
                i128::from(self.count) * i128::from(sum_pp) - i128::from(sum_p) * i128::from(sum_q);
            numerator as f64 / (n * n)
        };
        let within_block_variance = (b2 - 1.0) / 12.0;
        let offset = (b - 1.0) / 2.0;
        let centre = PixelPoint::new(
            b * (self.sum_x as f64 / n) + offset,
            b * (self.sum_y as f64 / n) + offset,
        );
        let var_x = b2 * central(self.sum_xx, self.sum_x, self.sum_x) + within_block_variance;
        let var_y = b2 * central(self.sum_yy, self.sum_y, self.sum_y) + within_block_variance;
        let cov_xy = b2 * central(self.sum_xy, self.sum_x, self.sum_y);
        // count ≤ MAX_FRAME_EDGE², block² ≤ 225 and blocks × block² ≤ the frame's pixels:
        // the area fits u32.
        let area_px = (self.count * u64::from(block) * u64::from(block)) as u32;
        Region {
            label,
            area_px,
            bbox: PixelBox {
                x: self.min_x * block,
                y: self.min_y * block,
                width: (self.max_x - self.min_x + 1) * block,
                height: (self.max_y - self.min_y + 1) * block,
            },
            ellipse: ellipse_from_moments(centre, var_x, var_y, cov_xy),
            mean_colour: Rgb8::default(),
        }
    }
}

/// The ellipse with the given second moments (pixel² variances and covariance).
pub fn ellipse_from_moments(centre: PixelPoint, var_x: f64, var_y: f64, cov_xy: f64) -> Ellipse {
    let half_trace = 0.5 * (var_x + var_y);
    let tolerance = ELLIPSE_DEGENERACY_TOLERANCE * half_trace;
    let cov_xy = if cov_xy.abs() <= tolerance {
        0.0
    } else {
        cov_xy
    };
    let root = ((0.5 * (var_x - var_y)).powi(2) + cov_xy * cov_xy).sqrt();
    let angle = if root > tolerance {
        0.5 * (2.0 * cov_xy).atan2(var_x - var_y)
    } else {
        0.0
    };
    let angle = if angle <= -std::f64::consts::FRAC_PI_2 {
        std::f64::consts::FRAC_PI_2
    } else {
        angle
    };
    Ellipse {
        centre,
        major: AXIS_LENGTH_PER_SQRT_VARIANCE * (half_trace + root).sqrt(),
        minor: AXIS_LENGTH_PER_SQRT_VARIANCE * (half_trace - root).max(0.0).sqrt(),
        angle,
    }
}

/// Union-find over provisional labels, where a parent is never larger than its child:
/// the root of a component is then its smallest label, which is the label of its first
/// block in raster order. Every label passed in was handed out by `new_label`, so it
/// indexes `parent`.
#[derive(Debug, Default)]
struct ProvisionalLabels {
    parent: Vec<u32>,
    moments: Vec<BlockMoments>,
}

impl ProvisionalLabels {
    fn reset(&mut self) {
        self.parent.clear();
        self.moments.clear();
        // Label 0 is background.
        self.parent.push(0);
        self.moments.push(BlockMoments::EMPTY);
    }

    fn new_label(&mut self) -> u32 {
        // At most one label per block and blocks ≤ MAX_FRAME_EDGE²: fits u32.
        let label = self.parent.len() as u32;
        self.parent.push(label);
        self.moments.push(BlockMoments::EMPTY);
        label
    }

    fn find(&mut self, mut label: u32) -> u32 {
        while self.parent[label as usize] != label {
            let grandparent = self.parent[self.parent[label as usize] as usize];
            self.parent[label as usize] = grandparent;
            label = grandparent;
        }
        label
    }

    fn union(&mut self, a: u32, b: u32) -> u32 {
        let (root_a, root_b) = (self.find(a), self.find(b));
        let (low, high) = (root_a.min(root_b), root_a.max(root_b));
        self.parent[high as usize] = low;
        low
    }
}

/// The segmenter, owning buffers reused from frame to frame.
pub struct Segmenter {
    config: SegmenterConfig,
    kernel: IndexKernel,
    /// One vote count per block of the block row being voted.
    counts: Vec<u8>,
    /// One pixel row's 15-bit table indices.
    indices: Vec<u16>,
    /// The voted block grid, 0/1.
    foreground: Vec<u8>,
    /// Provisional label of each block (0 = background).
    provisional: Vec<u32>,
    labeller: ProvisionalLabels,
    /// Final label of each provisional label (0 = dropped).
    final_labels: Vec<u16>,
    /// Per region: sums of R, G, B over its pixels.
    colour_sums: Vec<[u64; 3]>,
    /// A table coarser than 32 bins, expanded to 32 bins for the fast path, and the
    /// cells it was expanded from (re-expanded only when the table changes).
    expanded: Box<FastTable>,
    expanded_from: Option<(u32, Vec<u8>)>,
}

impl std::fmt::Debug for Segmenter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Segmenter")
            .field("config", &self.config)
            .field("kernel", &self.kernel)
            .finish_non_exhaustive()
    }
}

impl Segmenter {
    /// A segmenter for `config`; the block edge must be in `MIN_BLOCK..=MAX_BLOCK`.
    pub fn new(config: SegmenterConfig) -> Result<Self, SegmentError> {
        if !(MIN_BLOCK..=MAX_BLOCK).contains(&config.block) {
            return Err(SegmentError::BadBlock(config.block));
        }
        Ok(Self {
            config,
            kernel: IndexKernel::detect(),
            counts: Vec::new(),
            indices: Vec::new(),
            foreground: Vec::new(),
            provisional: Vec::new(),
            labeller: ProvisionalLabels::default(),
            final_labels: Vec::new(),
            colour_sums: Vec::new(),
            expanded: Box::new([0; FAST_TABLE_CELLS]),
            expanded_from: None,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &SegmenterConfig {
        &self.config
    }

    /// Segments a frame into a fresh [`Segmentation`]. Convenient; a steady stream
    /// should call [`Segmenter::segment_into`] with one reused `Segmentation`.
    pub fn segment(
        &mut self,
        table: &DecisionTable,
        frame: &Frame,
    ) -> Result<Segmentation, SegmentError> {
        let mut out = Segmentation::default();
        self.segment_into(table, frame.width, frame.height, frame.pixels(), &mut out)?;
        Ok(out)
    }

    /// Segments one RGB8 frame with `table`. Writes into `out` (its buffers are reused).
    ///
    /// A frame smaller than one block gives an empty grid and no regions.
    pub fn segment_into(
        &mut self,
        table: &DecisionTable,
        width: u32,
        height: u32,
        rgb: &[u8],
        out: &mut Segmentation,
    ) -> Result<(), SegmentError> {
        check_frame(width, height, rgb.len())?;
        let block = self.config.block;
        let (grid_width, grid_height) = (width / block, height / block);
        out.block = block;
        out.grid_width = grid_width;
        out.grid_height = grid_height;
        out.regions.clear();
        out.labels.clear();
        out.fine.clear();
        if grid_width == 0 || grid_height == 0 {
            return Ok(());
        }
        let (gw, gh, b) = (grid_width as usize, grid_height as usize, block as usize);
        let row_stride = width as usize * RGB_BYTES;
        self.vote_blocks(table, rgb, row_stride, gw, gh);
        self.label_blocks(gw);
        self.describe_regions(out)?;
        self.write_labels_and_colours(rgb, row_stride, gw, b, out);
        Ok(())
    }

    /// Steps 1–2: the per-pixel decision and the block majority, into `foreground`.
    fn vote_blocks(
        &mut self,
        table: &DecisionTable,
        rgb: &[u8],
        row_stride: usize,
        gw: usize,
        gh: usize,
    ) {
        let block = self.config.block as usize;
        let threshold = (block * block).div_ceil(2) as u8;
        self.counts.resize(gw, 0);
        self.foreground.resize(gw * gh, 0);
        self.indices.resize(gw * block, 0);
        let frame = VoteFrame {
            rgb,
            row_stride,
            grid_width: gw,
            threshold,
            counts: &mut self.counts,
            foreground: &mut self.foreground,
        };
        let fast_table: Option<&FastTable> = match table.bits() {
            FAST_TABLE_BITS => table.cells().try_into().ok(),
            bits if bits < FAST_TABLE_BITS => {
                refresh_expanded(&mut self.expanded, &mut self.expanded_from, table);
                Some(&*self.expanded)
            }
            _ => None,
        };
        match fast_table {
            Some(fast) => kernels::vote_fast(self.kernel, block, fast, frame, &mut self.indices),
            None => kernels::vote_direct(block, &|r, g, b| table.is_foreground(r, g, b), frame),
        }
    }

    /// Step 3, first pass: provisional labels, unions and per-label moments.
    fn label_blocks(&mut self, gw: usize) {
        self.provisional.resize(self.foreground.len(), 0);
        let labeller = &mut self.labeller;
        labeller.reset();
        let mut previous_row: &[u32] = &[];
        let mut rest: &mut [u32] = &mut self.provisional;
        for (y, foreground_row) in (0u32..).zip(self.foreground.chunks_exact(gw)) {
            let (row, tail) = std::mem::take(&mut rest).split_at_mut(gw);
            rest = tail;
            let mut left = 0u32;
            for (x, (&is_foreground, slot)) in
                (0u32..).zip(foreground_row.iter().zip(row.iter_mut()))
            {
                if is_foreground == 0 {
                    left = 0;
                    *slot = 0;
                    continue;
                }
                let xi = x as usize;
                let up = |dx: isize| {
                    xi.checked_add_signed(dx)
                        .and_then(|i| previous_row.get(i))
                        .copied()
                        .unwrap_or(0)
                };
                let up_centre = up(0);
                // The decision tree of Wu et al.: when the block above is foreground it
                // already joins left, up-left and up-right (all its neighbours, scanned
                // earlier), so no union is needed.
                let label = if up_centre != 0 {
                    up_centre
                } else {
                    let (up_left, up_right) = (up(-1), up(1));
                    if up_right != 0 {
                        if left != 0 {
                            labeller.union(up_right, left)
                        } else if up_left != 0 {
                            labeller.union(up_right, up_left)
                        } else {
                            up_right
                        }
                    } else if left != 0 {
                        left
                    } else if up_left != 0 {
                        up_left
                    } else {
                        labeller.new_label()
                    }
                };
                labeller.moments[label as usize].add_block(x, y);
                *slot = label;
                left = label;
            }
            previous_row = row;
        }
    }

    /// Step 3, second pass over the labels (not the grid): roots get their component's
    /// moments, the area filter runs, survivors are numbered in raster order.
    fn describe_regions(&mut self, out: &mut Segmentation) -> Result<(), SegmentError> {
        let labeller = &mut self.labeller;
        let label_count = labeller.parent.len();
        self.final_labels.clear();
        self.final_labels.resize(label_count, 0);
        let min_area = u64::from(self.config.min_area_blocks);
        let mut survivors = 0usize;
        // Parents are smaller than their children: in increasing order, a label's parent
        // is already resolved to its root when the label is reached.
        for label in 1..label_count {
            let parent = labeller.parent[label] as usize;
            if parent != label {
                let root = labeller.parent[parent] as usize;
                labeller.parent[label] = root as u32;
                let moments = labeller.moments[label];
                labeller.moments[root].merge(&moments);
            }
        }
        for label in 1..label_count {
            let root = labeller.parent[label] as usize;
            if root == label {
                let moments = &labeller.moments[label];
                if moments.count >= min_area {
                    survivors += 1;
                    if survivors <= MAX_REGIONS {
                        // survivors ≤ MAX_REGIONS = u16::MAX here.
                        self.final_labels[label] = survivors as u16;
                        out.regions
                            .push(moments.region(survivors as u32, self.config.block));
                    }
                }
            } else {
                self.final_labels[label] = self.final_labels[root];
            }
        }
        if survivors > MAX_REGIONS {
            out.regions.clear();
            return Err(SegmentError::TooManyRegions {
                found: survivors,
                max: MAX_REGIONS,
            });
        }
        Ok(())
    }

    /// Step 4: the final label grid, and each region's mean colour from the frame's
    /// pixels under its blocks.
    fn write_labels_and_colours(
        &mut self,
        rgb: &[u8],
        row_stride: usize,
        gw: usize,
        block: usize,
        out: &mut Segmentation,
    ) {
        let final_labels = &self.final_labels;
        out.labels.extend(
            self.provisional
                .iter()
                .map(|&p| final_labels.get(p as usize).copied().unwrap_or(0)),
        );
        self.colour_sums.clear();
        self.colour_sums.resize(out.regions.len(), [0; 3]);
        let block_bytes = block * RGB_BYTES;
        for (label_row, block_rows) in out
            .labels
            .chunks_exact(gw)
            .zip(rgb.chunks_exact(row_stride * block))
        {
            if label_row.iter().all(|&l| l == 0) {
                continue;
            }
            for (column, &label) in label_row.iter().enumerate() {
                let Some(sums) = usize::from(label)
                    .checked_sub(1)
                    .and_then(|i| self.colour_sums.get_mut(i))
                else {
                    continue;
                };
                // One block's sums in registers (≤ 225 × 255 fits u32), then one add.
                let mut block_sums = [0u32; 3];
                let columns = column * block_bytes..(column + 1) * block_bytes;
                for pixel_row in block_rows.chunks_exact(row_stride) {
                    for pixel in pixel_row
                        .get(columns.clone())
                        .unwrap_or_default()
                        .chunks_exact(RGB_BYTES)
                    {
                        block_sums[0] += u32::from(pixel[0]);
                        block_sums[1] += u32::from(pixel[1]);
                        block_sums[2] += u32::from(pixel[2]);
                    }
                }
                for (sum, block_sum) in sums.iter_mut().zip(block_sums) {
                    *sum += u64::from(block_sum);
                }
            }
        }
        for (region, sums) in out.regions.iter_mut().zip(&self.colour_sums) {
            let n = u64::from(region.area_px).max(1);
            // Rounded to nearest; a mean of bytes fits a byte.
            let mean = |sum: u64| ((sum + n / 2) / n) as u8;
            region.mean_colour = Rgb8::new(mean(sums[0]), mean(sums[1]), mean(sums[2]));
        }
    }
}

/// Checks a frame's size against its byte length.
fn check_frame(width: u32, height: u32, found: usize) -> Result<(), SegmentError> {
    if width == 0 || height == 0 {
        return Err(SegmentError::EmptyFrame { width, height });
    }
    if width > MAX_FRAME_EDGE || height > MAX_FRAME_EDGE {
        return Err(SegmentError::FrameTooLarge {
            width,
            height,
            max: MAX_FRAME_EDGE,
        });
    }
    // Both edges ≤ 2¹⁴: the product times 3 is far inside usize on 64-bit targets.
    let expected = width as usize * height as usize * RGB_BYTES;
    if found != expected {
        return Err(SegmentError::WrongLength {
            width,
            height,
            expected,
            found,
        });
    }
    Ok(())
}

/// Expands a table coarser than 32 bins to 32 bins (the same decision for every
/// colour), unless `from` says it was already expanded from these very cells.
fn refresh_expanded(
    expanded: &mut FastTable,
    from: &mut Option<(u32, Vec<u8>)>,
    table: &DecisionTable,
) {
    if let Some((bits, cells)) = from
        && *bits == table.bits()
        && cells.as_slice() == table.cells()
    {
        return;
    }
    let shift = 8 - FAST_TABLE_BITS;
    let bins = 1u16 << FAST_TABLE_BITS;
    for (index, cell) in (0u16..).zip(expanded.iter_mut()) {
        let r = (index >> (2 * FAST_TABLE_BITS)) % bins;
        let g = (index >> FAST_TABLE_BITS) % bins;
        let b = index % bins;
        // The lowest colour of each 32-bin cell lies in exactly one coarser cell.
        let channel = |bin: u16| (bin << shift) as u8;
        *cell = u8::from(table.is_foreground(channel(r), channel(g), channel(b)));
    }
    *from = Some((table.bits(), table.cells().to_vec()));
}

#[cfg(test)]
mod tests;
