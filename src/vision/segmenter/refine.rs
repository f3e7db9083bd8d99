//! Pixel-level refinement of a block segmentation.
//!
//! The block vote (seed 2.1) is what makes the segmenter fast and robust to speckle,
//! but it quantises every silhouette to whole blocks: a region's centre and a hand's
//! tip move in steps of up to half a block, independently in each eye. Stereo turns a
//! column error into depth (at 0.8 m on the default rig one pixel of disparity is about
//! a centimetre), so block-level centres cannot keep the promise of 1 cm.
//!
//! The refinement keeps the block grid as the judge of *where* a region is and lets
//! the per-pixel decision say *which pixels* it has: a region's pixels are the
//! foreground pixels of its own blocks and of the background blocks that border it
//! (where its true outline lies when the vote cut it off). Speckle far from any region
//! still cannot create or move one. The region's area, box, ellipse and mean colour are
//! recomputed from those pixels, and the pixels themselves are kept in the
//! [`Segmentation`] for the hand endpoint.

use super::{BlockMoments, Segmentation};
use crate::units::Rgb8;
use crate::vision::decision_table::DecisionTable;
use crate::vision::region::Region;

use super::kernels::RGB_BYTES;

/// Every region's pixels after refinement, region after region.
#[derive(Clone, Debug, Default)]
pub struct FinePixels {
    /// `points[starts[k - 1]..starts[k]]` are region k's pixels (x, y), block by block.
    starts: Vec<usize>,
    points: Vec<[u16; 2]>,
}

impl FinePixels {
    /// True when no refinement ran on the segmentation (or it has no regions).
    pub fn is_empty(&self) -> bool {
        self.starts.is_empty()
    }

    pub(super) fn clear(&mut self) {
        self.starts.clear();
        self.points.clear();
    }

    /// Region `label`'s pixels, if the refinement ran and the label names a region.
    pub fn of(&self, label: u16) -> Option<&[[u16; 2]]> {
        let k = usize::from(label);
        let end = *self.starts.get(k)?;
        let start = *self.starts.get(k.checked_sub(1)?)?;
        self.points.get(start..end)
    }
}

/// Refines `seg`, just made from this `width × height` RGB8 frame with `table`, to
/// pixel level (see the module docs). A frame that does not match the segmentation's
/// grid leaves it as it is: the block-level result is still right, only coarser.
pub fn refine(seg: &mut Segmentation, table: &DecisionTable, width: u32, height: u32, rgb: &[u8]) {
    seg.fine.clear();
    let grid_fits = seg.grid_width * seg.block <= width && seg.grid_height * seg.block <= height;
    let size_fits = rgb.len() == width as usize * height as usize * RGB_BYTES;
    if seg.regions.is_empty() || !grid_fits || !size_fits {
        return;
    }
    let mut fine = std::mem::take(&mut seg.fine);
    fine.starts.push(0);
    let row_stride = width as usize * RGB_BYTES;
    for k in 0..seg.regions.len() {
        // Labels are 1..=regions.len() ≤ u16::MAX (the segmenter's MAX_REGIONS).
        let label = (k + 1) as u16;
        let start = fine.points.len();
        let mut moments = BlockMoments::EMPTY;
        let mut colour = [0u64; 3];
        let cells = table.cells();
        for_each_member_block(seg, label, |bx, by| {
            let (x0, y0) = (bx * seg.block, by * seg.block);
            let columns = x0 as usize * RGB_BYTES..(x0 + seg.block) as usize * RGB_BYTES;
            for y in y0..y0 + seg.block {
                let row_start = y as usize * row_stride;
                let Some(pixels) = rgb.get(row_start + columns.start..row_start + columns.end)
                else {
                    continue;
                };
                // One block row's sums in registers, then one update of the moments.
                let mut row = RowSums::default();
                for (x, pixel) in (x0..).zip(pixels.chunks_exact(RGB_BYTES)) {
                    let (r, g, b) = (pixel[0], pixel[1], pixel[2]);
                    if cells.get(table.index(r, g, b)).is_some_and(|&c| c != 0) {
                        row.add(x, [r, g, b]);
                        // x, y < MAX_FRAME_EDGE = 16384: they fit u16.
                        fine.points.push([x as u16, y as u16]);
                    }
                }
                row.add_to(&mut moments, &mut colour, y);
            }
        });
        if moments.count == 0 {
            // A voted block holds a majority of foreground pixels, so this cannot
            // happen for a region the segmenter made; keep the block-level record.
            fine.starts.push(start);
            continue;
        }
        let region = &mut seg.regions[k];
        let n = moments.count;
        let mean = |sum: u64| ((sum + n / 2) / n) as u8;
        *region = Region {
            mean_colour: Rgb8::new(mean(colour[0]), mean(colour[1]), mean(colour[2])),
            ..moments.region(region.label, 1)
        };
        fine.starts.push(fine.points.len());
    }
    seg.fine = fine;
}

/// One pixel row's foreground sums.
#[derive(Default)]
struct RowSums {
    count: u64,
    sum_x: u64,
    sum_xx: u64,
    min_x: u32,
    max_x: u32,
    colour: [u64; 3],
}

impl RowSums {
    #[inline]
    fn add(&mut self, x: u32, [r, g, b]: [u8; 3]) {
        if self.count == 0 {
            self.min_x = x;
        }
        self.max_x = x;
        self.count += 1;
        self.sum_x += u64::from(x);
        self.sum_xx += u64::from(x) * u64::from(x);
        self.colour[0] += u64::from(r);
        self.colour[1] += u64::from(g);
        self.colour[2] += u64::from(b);
    }

    /// Adds the row (at height `y`) to a region's moments and colour sums.
    fn add_to(&self, moments: &mut BlockMoments, colour: &mut [u64; 3], y: u32) {
        if self.count == 0 {
            return;
        }
        let y64 = u64::from(y);
        moments.merge(&BlockMoments {
            count: self.count,
            sum_x: self.sum_x,
            sum_y: self.count * y64,
            sum_xx: self.sum_xx,
            sum_yy: self.count * y64 * y64,
            sum_xy: self.sum_x * y64,
            min_x: self.min_x,
            max_x: self.max_x,
            min_y: y,
            max_y: y,
        });
        for (sum, row) in colour.iter_mut().zip(self.colour) {
            *sum += row;
        }
    }
}

/// Calls `f(bx, by)` for each block of region `label` and each background block that
/// is an 8-neighbour of one, in raster order.
fn for_each_member_block(seg: &Segmentation, label: u16, mut f: impl FnMut(u32, u32)) {
    let Some(region) = seg.region(label) else {
        return;
    };
    let block = seg.block;
    let (gw, gh) = (seg.grid_width, seg.grid_height);
    let bx0 = (region.bbox.x / block).saturating_sub(1);
    let by0 = (region.bbox.y / block).saturating_sub(1);
    let bx1 = ((region.bbox.x + region.bbox.width) / block + 1).min(gw);
    let by1 = ((region.bbox.y + region.bbox.height) / block + 1).min(gh);
    let at = |bx: u32, by: u32| seg.labels[(by * gw + bx) as usize];
    for by in by0..by1 {
        for bx in bx0..bx1 {
            let own = at(bx, by);
            let member = own == label
                || (own == 0
                    && (by.saturating_sub(1)..(by + 2).min(gh)).any(|ny| {
                        (bx.saturating_sub(1)..(bx + 2).min(gw)).any(|nx| at(nx, ny) == label)
                    }));
            if member {
                f(bx, by);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::segmenter::{Segmenter, SegmenterConfig};

    const W: u32 = 120;
    const H: u32 = 90;

    fn red_table() -> DecisionTable {
        DecisionTable::from_fn(32, |r, _, _| r >= 16).expect("table")
    }

    fn disc(cx: f64, cy: f64, radius: f64) -> Vec<u8> {
        let mut rgb = vec![0u8; (W * H) as usize * 3];
        for y in 0..H {
            for x in 0..W {
                if (f64::from(x) - cx).hypot(f64::from(y) - cy) <= radius {
                    rgb[((y * W + x) * 3) as usize] = 220;
                }
            }
        }
        rgb
    }

    fn segmented(rgb: &[u8]) -> Segmentation {
        let mut segmenter = Segmenter::new(SegmenterConfig::default()).expect("segmenter");
        let mut seg = Segmentation::default();
        segmenter
            .segment_into(&red_table(), W, H, rgb, &mut seg)
            .expect("segment");
        seg
    }

    /// The mean of the frame's foreground pixel positions: what a region's centre is
    /// at pixel level.
    fn pixel_centroid(rgb: &[u8]) -> (f64, f64) {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (i, p) in rgb.chunks_exact(3).enumerate() {
            if p[0] >= 128 {
                sx += (i as u32 % W) as f64;
                sy += (i as u32 / W) as f64;
                n += 1.0;
            }
        }
        (sx / n, sy / n)
    }

    #[test]
    fn refined_centre_is_the_pixel_centroid_wherever_the_disc_falls_in_a_block() {
        let table = red_table();
        let mut worst_block = 0.0f64;
        for step in 0..10 {
            let cx = 50.0 + f64::from(step) * 0.5;
            let rgb = disc(cx, 40.3, 9.0);
            let (tx, ty) = pixel_centroid(&rgb);
            let mut seg = segmented(&rgb);
            assert_eq!(seg.regions.len(), 1);
            let block = seg.regions[0].ellipse.centre;
            worst_block = worst_block
                .max((block.x - tx).abs())
                .max((block.y - ty).abs());
            refine(&mut seg, &table, W, H, &rgb);
            let fine = seg.regions[0].ellipse.centre;
            assert!(
                (fine.x - tx).abs() < 1e-9 && (fine.y - ty).abs() < 1e-9,
                "disc at x = {cx}: refined centre {fine:?}, pixel centroid ({tx}, {ty})"
            );
        }
        // Block quantisation moves the centre by a good part of a pixel (depth error).
        assert!(worst_block > 0.3, "block centres within {worst_block} px");
    }

    #[test]
    fn refined_pixels_are_exactly_the_foreground_pixels_near_the_region() {
        let table = red_table();
        let rgb = disc(60.0, 45.0, 12.0);
        let mut seg = segmented(&rgb);
        refine(&mut seg, &table, W, H, &rgb);
        let region = &seg.regions[0];
        let expected = rgb.chunks_exact(3).filter(|p| p[0] >= 128).count();
        assert_eq!(region.area_px as usize, expected);
        assert_eq!(seg.fine.of(1).map(<[_]>::len), Some(expected));
        assert_eq!(region.mean_colour, Rgb8::new(220, 0, 0));
        assert_eq!(seg.fine.of(2), None);
        let mut visited = 0;
        seg.for_each_pixel(1, |x, y| {
            assert!((f64::from(x) - 60.0).hypot(f64::from(y) - 45.0) <= 12.0);
            visited += 1;
        });
        assert_eq!(visited, expected);
    }

    #[test]
    fn speckle_away_from_regions_is_ignored_and_a_mismatched_frame_changes_nothing() {
        let table = red_table();
        let mut rgb = disc(60.0, 45.0, 12.0);
        // A lone foreground pixel far from the disc: no block votes for it.
        rgb[((5 * W + 5) * 3) as usize] = 220;
        let mut seg = segmented(&rgb);
        let block_level = seg.regions.clone();
        refine(&mut seg, &table, W, H, &rgb[..rgb.len() - 3]);
        assert_eq!(seg.regions, block_level);
        assert!(seg.fine.is_empty());
        refine(&mut seg, &table, W, H, &rgb);
        let mut lone = false;
        seg.for_each_pixel(1, |x, y| lone |= (x, y) == (5, 5));
        assert!(!lone);
    }
}
