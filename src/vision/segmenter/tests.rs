use super::*;
use proptest::prelude::*;
use std::collections::VecDeque;

const FG: [u8; 3] = [220, 40, 30];
const BG: [u8; 3] = [10, 20, 90];

/// Foreground where red is in its upper half and blue in its lower half: the same
/// decision at every bin count. FG is foreground, BG is not.
fn red_table(bins: u32) -> DecisionTable {
    DecisionTable::from_fn(bins, |r, _, b| 2 * r >= bins && 2 * b < bins).unwrap()
}

/// A reproducible byte stream (xorshift64).
fn noise_bytes(seed: u64, len: usize) -> Vec<u8> {
    let mut state = seed | 1;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        })
        .collect()
}

fn frame_from_mask(width: u32, height: u32, is_fg: impl Fn(u32, u32) -> bool) -> Vec<u8> {
    let mut rgb = Vec::with_capacity((width * height * 3) as usize);
    for y in 0..height {
        for x in 0..width {
            rgb.extend_from_slice(if is_fg(x, y) { &FG } else { &BG });
        }
    }
    rgb
}

fn segment(config: SegmenterConfig, w: u32, h: u32, rgb: &[u8]) -> Segmentation {
    let mut seg = Segmenter::new(config).unwrap();
    let mut out = Segmentation::default();
    seg.segment_into(&red_table(32), w, h, rgb, &mut out)
        .unwrap();
    out
}

fn config(block: u32, min_area_blocks: u32) -> SegmenterConfig {
    SegmenterConfig {
        block,
        min_area_blocks,
        refine_pixels: false,
        ..SegmenterConfig::default()
    }
}

/// A slow, obviously-right segmentation: full mask, block counts, BFS labelling in
/// raster order, moments summed over the region's pixels in floating point.
/// area_px, bbox, cx, cy, var_x, var_y, cov_xy, mean colour
type ReferenceRegion = (u32, PixelBox, f64, f64, f64, f64, f64, Rgb8);

struct Reference {
    labels: Vec<u16>,
    regions: Vec<ReferenceRegion>,
}

fn reference(
    table: &DecisionTable,
    w: u32,
    h: u32,
    rgb: &[u8],
    block: u32,
    min_area: u32,
) -> Reference {
    let (gw, gh) = ((w / block) as usize, (h / block) as usize);
    let px = |x: usize, y: usize| {
        let i = (y * w as usize + x) * 3;
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    let b = block as usize;
    let mut fg = vec![false; gw * gh];
    for by in 0..gh {
        for bx in 0..gw {
            let mut count = 0;
            for y in by * b..(by + 1) * b {
                for x in bx * b..(bx + 1) * b {
                    let [r, g, bl] = px(x, y);
                    count += usize::from(table.is_foreground(r, g, bl));
                }
            }
            fg[by * gw + bx] = 2 * count >= b * b;
        }
    }
    let mut comp = vec![0usize; gw * gh];
    let mut members: Vec<Vec<usize>> = Vec::new();
    for start in 0..gw * gh {
        if !fg[start] || comp[start] != 0 {
            continue;
        }
        members.push(Vec::new());
        let id = members.len();
        comp[start] = id;
        let mut queue = VecDeque::from([start]);
        while let Some(i) = queue.pop_front() {
            members[id - 1].push(i);
            let (x, y) = ((i % gw) as i64, (i / gw) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= gw as i64 || ny >= gh as i64 {
                        continue;
                    }
                    let j = ny as usize * gw + nx as usize;
                    if fg[j] && comp[j] == 0 {
                        comp[j] = id;
                        queue.push_back(j);
                    }
                }
            }
        }
    }
    let mut labels = vec![0u16; gw * gh];
    let mut regions = Vec::new();
    for blocks in members.iter().filter(|m| m.len() >= min_area as usize) {
        let label = regions.len() as u16 + 1;
        let mut pixels = Vec::new();
        for &i in blocks {
            labels[i] = label;
            let (bx, by) = (i % gw, i / gw);
            for y in by * b..(by + 1) * b {
                for x in bx * b..(bx + 1) * b {
                    pixels.push((x, y));
                }
            }
        }
        let n = pixels.len() as f64;
        let cx = pixels.iter().map(|p| p.0 as f64).sum::<f64>() / n;
        let cy = pixels.iter().map(|p| p.1 as f64).sum::<f64>() / n;
        let vx = pixels
            .iter()
            .map(|p| (p.0 as f64 - cx).powi(2))
            .sum::<f64>()
            / n;
        let vy = pixels
            .iter()
            .map(|p| (p.1 as f64 - cy).powi(2))
            .sum::<f64>()
            / n;
        let cxy = pixels
            .iter()
            .map(|p| (p.0 as f64 - cx) * (p.1 as f64 - cy))
            .sum::<f64>()
            / n;
        let (x0, x1) = (
            pixels.iter().map(|p| p.0).min().unwrap(),
            pixels.iter().map(|p| p.0).max().unwrap(),
        );
        let (y0, y1) = (
            pixels.iter().map(|p| p.1).min().unwrap(),
            pixels.iter().map(|p| p.1).max().unwrap(),
        );
        let mut sums = [0u64; 3];
        for &(x, y) in &pixels {
            for (s, v) in sums.iter_mut().zip(px(x, y)) {
                *s += u64::from(v);
            }
        }
        let mean = |s: u64| (s as f64 / n).round() as u8;
        regions.push((
            pixels.len() as u32,
            PixelBox {
                x: x0 as u32,
                y: y0 as u32,
                width: (x1 - x0 + 1) as u32,
                height: (y1 - y0 + 1) as u32,
            },
            cx,
            cy,
            vx,
            vy,
            cxy,
            Rgb8::new(mean(sums[0]), mean(sums[1]), mean(sums[2])),
        ));
    }
    Reference { labels, regions }
}

fn assert_matches_reference(
    table: &DecisionTable,
    w: u32,
    h: u32,
    rgb: &[u8],
    cfg: SegmenterConfig,
    out: &Segmentation,
) {
    let want = reference(table, w, h, rgb, cfg.block, cfg.min_area_blocks);
    assert_eq!(out.labels, want.labels, "label grids differ");
    assert_eq!(out.regions.len(), want.regions.len());
    for (got, (area, bbox, cx, cy, vx, vy, cxy, colour)) in out.regions.iter().zip(&want.regions) {
        assert_eq!(got.area_px, *area);
        assert_eq!(got.bbox, *bbox);
        assert_eq!(got.mean_colour, *colour);
        let e = ellipse_from_moments(PixelPoint::new(*cx, *cy), *vx, *vy, *cxy);
        let tol = 1e-6 * (1.0 + e.major);
        assert!((got.ellipse.centre.x - cx).abs() < 1e-9 * (1.0 + cx));
        assert!((got.ellipse.centre.y - cy).abs() < 1e-9 * (1.0 + cy));
        assert!(
            (got.ellipse.major - e.major).abs() < tol,
            "{got:?} vs {e:?}"
        );
        assert!(
            (got.ellipse.minor - e.minor).abs() < tol,
            "{got:?} vs {e:?}"
        );
        if e.major - e.minor > 1e-3 {
            let d = (got.ellipse.angle - e.angle).abs();
            assert!(d.min(std::f64::consts::PI - d) < 1e-6, "{got:?} vs {e:?}");
        }
    }
}

#[test]
fn rejects_bad_block_sizes() {
    assert_eq!(
        Segmenter::new(config(0, 4)).unwrap_err(),
        SegmentError::BadBlock(0)
    );
    assert_eq!(
        Segmenter::new(config(16, 4)).unwrap_err(),
        SegmentError::BadBlock(16)
    );
    assert!(Segmenter::new(config(15, 4)).is_ok());
}

#[test]
fn wrong_length_names_both_sizes() {
    let mut seg = Segmenter::new(SegmenterConfig::default()).unwrap();
    let mut out = Segmentation::default();
    let err = seg
        .segment_into(&red_table(32), 720, 480, &[0; 4096], &mut out)
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        "frame of 720x480 RGB8 needs 1036800 bytes, found 4096"
    );
}

#[test]
fn empty_and_oversized_frames_are_errors() {
    let mut seg = Segmenter::new(SegmenterConfig::default()).unwrap();
    let mut out = Segmentation::default();
    let table = red_table(32);
    assert_eq!(
        seg.segment_into(&table, 0, 10, &[], &mut out),
        Err(SegmentError::EmptyFrame {
            width: 0,
            height: 10
        })
    );
    assert!(matches!(
        seg.segment_into(&table, MAX_FRAME_EDGE + 1, 1, &[], &mut out),
        Err(SegmentError::FrameTooLarge { .. })
    ));
    // u32::MAX² × 3 would overflow a naive length computation.
    assert!(matches!(
        seg.segment_into(&table, u32::MAX, u32::MAX, &[], &mut out),
        Err(SegmentError::FrameTooLarge { .. })
    ));
}

#[test]
fn frame_smaller_than_a_block_has_no_regions() {
    let rgb = frame_from_mask(4, 9, |_, _| true);
    let out = segment(config(5, 1), 4, 9, &rgb);
    assert_eq!((out.grid_width, out.grid_height), (0, 1));
    assert!(out.regions.is_empty() && out.labels.is_empty());
    assert_eq!(out.label_at(0, 0), 0);
    let mut visited = 0;
    out.for_each_pixel(0, |_, _| visited += 1);
    assert_eq!(visited, 0);
}

#[test]
fn square_region_has_exact_moments_bbox_and_colour() {
    // Blocks 2..6 × 1..4 of a 5-pixel grid: pixels x 10..29, y 5..19.
    let rgb = frame_from_mask(40, 30, |x, y| (10..30).contains(&x) && (5..20).contains(&y));
    let out = segment(SegmenterConfig::default(), 40, 30, &rgb);
    assert_eq!(out.regions.len(), 1);
    let r = &out.regions[0];
    assert_eq!(r.label, 1);
    assert_eq!(r.area_px, 300);
    assert_eq!(
        r.bbox,
        PixelBox {
            x: 10,
            y: 5,
            width: 20,
            height: 15
        }
    );
    assert_eq!(r.mean_colour, Rgb8::new(FG[0], FG[1], FG[2]));
    assert!((r.ellipse.centre.x - 19.5).abs() < 1e-12);
    assert!((r.ellipse.centre.y - 12.0).abs() < 1e-12);
    // Uniform 20 × 15 rectangle of pixels: var = (n² − 1)/12.
    assert!((r.ellipse.major - 4.0 * (399.0f64 / 12.0).sqrt()).abs() < 1e-9);
    assert!((r.ellipse.minor - 4.0 * (224.0f64 / 12.0).sqrt()).abs() < 1e-9);
    assert_eq!(r.ellipse.angle, 0.0);
    assert_eq!(out.label_at(10, 5), 1);
    assert_eq!(out.label_at(9, 5), 0);
    assert_eq!(out.label_at(1000, 1000), 0);
    let mut pixels = 0;
    out.for_each_pixel(1, |x, y| {
        assert!((10..30).contains(&x) && (5..20).contains(&y));
        pixels += 1;
    });
    assert_eq!(pixels, 300);
}

#[test]
fn square_is_a_circle_with_angle_zero() {
    let rgb = frame_from_mask(30, 30, |x, y| (5..25).contains(&x) && (5..25).contains(&y));
    let r = segment(SegmenterConfig::default(), 30, 30, &rgb).regions[0].clone();
    assert_eq!(r.ellipse.angle, 0.0);
    assert!((r.ellipse.major - r.ellipse.minor).abs() < 1e-9);
}

#[test]
fn majority_needs_ceil_half_of_the_block() {
    // 13 of 25 pixels in block 0, 12 of 25 in block 1 (pixel rows filled left to right).
    let rgb = frame_from_mask(10, 5, |x, y| {
        let (bx, i) = (x / 5, y * 5 + x % 5);
        if bx == 0 { i < 13 } else { i < 12 }
    });
    let out = segment(config(5, 1), 10, 5, &rgb);
    assert_eq!(out.labels, vec![1, 0]);
    // Block 4: ⌈16/2⌉ = 8 needed.
    let rgb = frame_from_mask(8, 4, |x, y| (y * 4 + x % 4) < if x < 4 { 8 } else { 7 });
    assert_eq!(segment(config(4, 1), 8, 4, &rgb).labels, vec![1, 0]);
}

#[test]
fn cropped_edges_are_background() {
    // 12 × 12 frame, block 5: only pixels 0..10 are covered; the rest is foreground.
    let rgb = frame_from_mask(12, 12, |x, y| x >= 10 || y >= 10);
    let out = segment(config(5, 1), 12, 12, &rgb);
    assert_eq!((out.grid_width, out.grid_height), (2, 2));
    assert_eq!(out.labels, vec![0; 4]);
    assert_eq!(out.label_at(11, 11), 0);
}

#[test]
fn diagonal_blocks_join_and_small_regions_are_dropped() {
    // Grid 6 × 4 (block 1). A: a diagonal staircase of 4 blocks (8-connected).
    // B: a lone block (dropped at min area 2). C: two blocks, first block later.
    let grid = [
        "#...##", //
        ".#....", //
        "..#...", //
        "...#.#",
    ];
    let rgb = frame_from_mask(6, 4, |x, y| grid[y as usize].as_bytes()[x as usize] == b'#');
    let out = segment(config(1, 2), 6, 4, &rgb);
    assert_eq!(out.regions.len(), 2);
    assert_eq!(
        out.labels,
        vec![
            1, 0, 0, 0, 2, 2, //
            0, 1, 0, 0, 0, 0, //
            0, 0, 1, 0, 0, 0, //
            0, 0, 0, 1, 0, 0,
        ]
    );
    assert_eq!(out.regions[0].area_px, 4);
    assert_eq!(out.regions[1].area_px, 2);
    assert!((out.regions[0].ellipse.angle - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
}

#[test]
fn labels_follow_the_first_block_in_raster_order_after_merges() {
    // A "U" whose right arm starts first: its provisional labels merge later; the
    // second region's first block is further down but left of the U's bottom.
    let grid = [
        "...#.#", //
        "...#.#", //
        "#..###", //
        "#.....",
    ];
    let rgb = frame_from_mask(6, 4, |x, y| grid[y as usize].as_bytes()[x as usize] == b'#');
    let out = segment(config(1, 1), 6, 4, &rgb);
    assert_eq!(out.regions.len(), 2);
    assert_eq!(out.label_at(3, 0), 1);
    assert_eq!(out.label_at(5, 0), 1);
    assert_eq!(out.label_at(0, 2), 2);
    assert_eq!(out.regions[0].area_px, 7);
}

#[test]
fn too_many_regions_is_an_error_not_a_wrap() {
    // Isolated single blocks two apart: 256 × 256 = 65 536 regions > 65 535.
    let side = 512;
    let rgb = frame_from_mask(side, side, |x, y| x % 2 == 0 && y % 2 == 0);
    let mut seg = Segmenter::new(config(1, 1)).unwrap();
    let mut out = Segmentation::default();
    assert_eq!(
        seg.segment_into(&red_table(32), side, side, &rgb, &mut out),
        Err(SegmentError::TooManyRegions {
            found: 65_536,
            max: MAX_REGIONS
        })
    );
    // One row fewer of them fits.
    let rgb = frame_from_mask(side, side - 2, |x, y| x % 2 == 0 && y % 2 == 0);
    seg.segment_into(&red_table(32), side, side - 2, &rgb, &mut out)
        .unwrap();
    assert_eq!(out.regions.len(), 65_280);
    assert_eq!(out.regions.last().map(|r| r.label), Some(65_280));
}

#[test]
fn reused_buffers_give_the_same_result_as_fresh_ones() {
    let table = red_table(32);
    let big = frame_from_mask(60, 40, |x, y| (x / 7 + y / 9) % 3 == 0);
    let small = frame_from_mask(33, 21, |x, y| (x * y) % 11 < 5);
    let mut seg = Segmenter::new(config(3, 2)).unwrap();
    let mut reused = Segmentation::default();
    for (w, h, rgb) in [(60, 40, &big), (33, 21, &small), (60, 40, &big)] {
        seg.segment_into(&table, w, h, rgb, &mut reused).unwrap();
        let fresh = segment(config(3, 2), w, h, rgb);
        assert_eq!(reused.labels, fresh.labels);
        assert_eq!(reused.regions, fresh.regions);
        assert_matches_reference(&table, w, h, rgb, config(3, 2), &reused);
    }
}

#[test]
fn coarse_fine_and_32_bin_tables_agree() {
    // The same decision at 8, 16, 32, 64 and 256 bins: red high half, blue low half.
    let w = 47;
    let h = 31;
    let rgb = noise_bytes(7, (w * h * 3) as usize);
    let mut seg = Segmenter::new(config(2, 1)).unwrap();
    let mut want = Segmentation::default();
    seg.segment_into(&red_table(32), w, h, &rgb, &mut want)
        .unwrap();
    assert!(!want.regions.is_empty());
    for bins in [8, 16, 64, 256] {
        let mut got = Segmentation::default();
        seg.segment_into(&red_table(bins), w, h, &rgb, &mut got)
            .unwrap();
        assert_eq!(got.labels, want.labels, "{bins} bins");
        assert_eq!(got.regions, want.regions, "{bins} bins");
    }
    // Switching coarse tables re-expands (a stale expansion would keep 16's answer).
    let never = DecisionTable::from_fn(16, |_, _, _| false).unwrap();
    let mut got = Segmentation::default();
    seg.segment_into(&never, w, h, &rgb, &mut got).unwrap();
    assert!(got.regions.is_empty());
}

#[test]
fn segment_frame_convenience() {
    use crate::frame::{CameraId, SessionTime};
    let rgb = frame_from_mask(20, 20, |x, y| x < 10 && y < 10);
    let frame = Frame::new(CameraId::Left, 0, SessionTime(0.0), 20, 20, rgb).unwrap();
    let mut seg = Segmenter::new(SegmenterConfig::default()).unwrap();
    let out = seg.segment(&red_table(32), &frame).unwrap();
    assert_eq!(out.regions.len(), 1);
    assert_eq!(out.region(1).map(|r| r.area_px), Some(100));
    assert!(out.region(0).is_none() && out.region(2).is_none());
}

/// Pixels of the filled ellipse with centre (cx, cy), semi-axes (a, b), angle θ.
fn rasterise_ellipse(w: u32, h: u32, cx: f64, cy: f64, a: f64, b: f64, theta: f64) -> Vec<u8> {
    let (s, c) = theta.sin_cos();
    frame_from_mask(w, h, |x, y| {
        let (dx, dy) = (x as f64 - cx, y as f64 - cy);
        let (u, v) = (dx * c + dy * s, -dx * s + dy * c);
        (u / a).powi(2) + (v / b).powi(2) <= 1.0
    })
}

fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A rasterised ellipse comes back with its centre, full axes 2a and 2b, angle.
    #[test]
    fn rasterised_ellipse_is_recovered(
        cx in 90.0f64..150.0,
        cy in 70.0f64..110.0,
        a in 25.0f64..60.0,
        aspect in 0.3f64..0.8,
        theta in -1.5f64..1.57,
        block in prop::sample::select(vec![1u32, 3, 5]),
    ) {
        let (w, h) = (240, 180);
        let b = a * aspect;
        let rgb = rasterise_ellipse(w, h, cx, cy, a, b, theta);
        let out = segment(config(block, 4), w, h, &rgb);
        prop_assert_eq!(out.regions.len(), 1);
        let e = out.regions[0].ellipse;
        // Blocks quantise the outline: the tolerance grows with the block.
        let tol = 0.6 + 0.5 * block as f64;
        prop_assert!((e.centre.x - cx).abs() < tol, "centre x {} vs {}", e.centre.x, cx);
        prop_assert!((e.centre.y - cy).abs() < tol, "centre y {} vs {}", e.centre.y, cy);
        prop_assert!((e.major - 2.0 * a).abs() < 2.0 * tol, "major {} vs {}", e.major, 2.0 * a);
        prop_assert!((e.minor - 2.0 * b).abs() < 2.0 * tol, "minor {} vs {}", e.minor, 2.0 * b);
        let angle_tol = 2.0 * tol / (a - b);
        prop_assert!(angle_difference(e.angle, theta) < angle_tol,
            "angle {} vs {}", e.angle, theta);
        prop_assert!(e.angle > -std::f64::consts::FRAC_PI_2);
        prop_assert!(e.angle <= std::f64::consts::FRAC_PI_2);
    }

    /// Random frames, sizes, blocks, areas: identical to the slow reference.
    #[test]
    fn matches_the_slow_reference(
        w in 1u32..70,
        h in 1u32..50,
        block in 1u32..=6,
        min_area in 0u32..6,
        seed in any::<u64>(),
        density in 0.2f64..0.8,
    ) {
        let mut state = seed | 1;
        let mut next = || { state ^= state << 13; state ^= state >> 7; state ^= state << 17; state };
        // Blobs: a coarse random field, so regions are bigger than a pixel.
        let cell = 1 + (seed % 4) as u32;
        let field: Vec<bool> = (0..(w / cell + 1) * (h / cell + 1))
            .map(|_| (next() % 1000) as f64 / 1000.0 < density)
            .collect();
        let fw = w / cell + 1;
        let rgb = frame_from_mask(w, h, |x, y| field[((y / cell) * fw + x / cell) as usize]);
        let table = red_table(32);
        let cfg = config(block, min_area);
        let mut seg = Segmenter::new(cfg.clone()).unwrap();
        let mut out = Segmentation::default();
        seg.segment_into(&table, w, h, &rgb, &mut out).unwrap();
        assert_matches_reference(&table, w, h, &rgb, cfg, &out);
    }

    /// Any byte soup of any declared size is an answer or an error, never a panic.
    #[test]
    fn never_panics_on_arbitrary_input(
        w in 0u32..40,
        h in 0u32..40,
        extra in -3i64..3,
        block in 0u32..17,
    ) {
        let len = ((w * h * 3) as i64 + extra).max(0) as usize;
        let rgb: Vec<u8> = (0..len).map(|i| (i * 37 % 256) as u8).collect();
        if let Ok(mut seg) = Segmenter::new(config(block, 1)) {
            let mut out = Segmentation::default();
            let result = seg.segment_into(&red_table(32), w, h, &rgb, &mut out);
            prop_assert_eq!(result.is_ok(), extra == 0 && w > 0 && h > 0);
        }
    }
}
