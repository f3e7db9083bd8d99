//! Criterion benchmarks of the segmenter on 720×480 table-top frames.
//!
//! The frames are rendered here (a noisy navy cloth with a lighting gradient, coloured
//! discs, a skin-coloured arm and palm), so the bench needs no Python; the side-by-side
//! figures against the OpenCV peer and the C floor come from
//! `scripts/bench-segmenter.sh` (docs/BENCHMARKS.md).
//!
//! * `segment/720x480` — `segment_into`, the whole segmenter, cycling through frames
//!   that together exceed L2 (as new camera frames would).
//! * `segment_and_refine/720x480` — the same plus [`refine`] (pixel-level regions), as
//!   the pipeline's segmenter stage runs it.
//! * `labelling/…` — the block-grid labelling step against imageproc's
//!   `connected_components`, on the 144×96 block grid of the same frames. Ours runs the
//!   segmenter at block 1 on the grid itself, so it includes a lookup per cell and the
//!   moments; imageproc's labels only, and allocates its output image per call.

use criterion::{Criterion, criterion_group, criterion_main};
use image::{GrayImage, Luma};
use imageproc::region_labelling::{Connectivity, connected_components};
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig, refine};
use std::hint::black_box;

const WIDTH: u32 = 720;
const HEIGHT: u32 = 480;
/// 24 frames of 1 MB: well past the 1 MB L2 of a core.
const FRAMES: usize = 24;
const SKIN: [f64; 3] = [214.0, 160.0, 126.0];
const CLOTH: [f64; 3] = [28.0, 36.0, 92.0];
const OBJECTS: [[f64; 3]; 3] = [
    [200.0, 34.0, 30.0],
    [38.0, 150.0, 62.0],
    [232.0, 202.0, 44.0],
];

/// A small deterministic generator (xorshift64).
struct Noise(u64);

impl Noise {
    fn next_unit(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Distance from (x, y) to the segment a–b.
fn segment_distance(x: f64, y: f64, a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let t = (((x - a.0) * dx + (y - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    ((x - a.0 - t * dx).powi(2) + (y - a.1 - t * dy).powi(2)).sqrt()
}

fn render_frame(index: usize) -> Vec<u8> {
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15 ^ (index as u64 + 1));
    let phase = index as f64 / FRAMES as f64 * std::f64::consts::TAU;
    let tip = (360.0 + 120.0 * phase.cos(), 230.0 + 40.0 * phase.sin());
    let wrist = (tip.0 + 60.0, tip.1 + 90.0);
    let elbow = (wrist.0 + 120.0, 480.0 + 40.0);
    let discs = [
        (150.0, 120.0, 34.0),
        (560.0, 110.0, 28.0),
        (170.0, 380.0, 40.0),
    ];
    let mut rgb = Vec::with_capacity((WIDTH * HEIGHT * 3) as usize);
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let (fx, fy) = (f64::from(x), f64::from(y));
            let light = 0.75 + 0.35 * (fx / f64::from(WIDTH)) - 0.1 * (fy / f64::from(HEIGHT));
            let mut colour = CLOTH;
            for (&(cx, cy, r), object) in discs.iter().zip(OBJECTS) {
                if (fx - cx).powi(2) + (fy - cy).powi(2) <= r * r {
                    colour = object;
                }
            }
            let on_arm = segment_distance(fx, fy, wrist, elbow) <= 32.0;
            let on_palm = segment_distance(fx, fy, tip, wrist) <= 26.0;
            if on_arm || on_palm {
                colour = SKIN;
            }
            for channel in colour {
                let value = channel * light + 12.0 * (noise.next_unit() - 0.5);
                rgb.push(value.clamp(0.0, 255.0) as u8);
            }
        }
    }
    rgb
}

/// Skin: red clearly above green above blue, bright enough.
fn skin_table() -> DecisionTable {
    DecisionTable::from_fn(32, |r, g, b| r >= 16 && r > g + 2 && g > b && r < b + 20)
        .expect("32 bins is a valid table size")
}

fn bench_segment(c: &mut Criterion) {
    let table = skin_table();
    let frames: Vec<Vec<u8>> = (0..FRAMES).map(render_frame).collect();
    let mut segmenter = Segmenter::new(SegmenterConfig::default()).expect("default config");
    let mut out = Segmentation::default();
    segmenter
        .segment_into(&table, WIDTH, HEIGHT, &frames[0], &mut out)
        .expect("frame of the right size");
    assert!(
        !out.regions.is_empty(),
        "the bench frames must show the hand"
    );
    let mut next = 0;
    c.bench_function("segment/720x480", |b| {
        b.iter(|| {
            next = (next + 1) % FRAMES;
            segmenter
                .segment_into(&table, WIDTH, HEIGHT, black_box(&frames[next]), &mut out)
                .expect("frame of the right size");
            black_box(out.regions.len())
        })
    });
    // What the pipeline's segmenter stage does per class: the seed's block segmenter,
    // then the regions refined to pixel level (compare with segment/720x480).
    c.bench_function("segment_and_refine/720x480", |b| {
        b.iter(|| {
            next = (next + 1) % FRAMES;
            let rgb = black_box(&frames[next]);
            segmenter
                .segment_into(&table, WIDTH, HEIGHT, rgb, &mut out)
                .expect("frame of the right size");
            refine(&mut out, &table, WIDTH, HEIGHT, rgb);
            black_box(out.regions.len())
        })
    });

    // The block grids of the frames, as images of one pixel a block.
    let grids: Vec<(GrayImage, Vec<u8>)> = frames
        .iter()
        .map(|rgb| {
            segmenter
                .segment_into(&table, WIDTH, HEIGHT, rgb, &mut out)
                .expect("frame of the right size");
            let gray = GrayImage::from_fn(out.grid_width, out.grid_height, |x, y| {
                Luma([u8::from(out.labels[(y * out.grid_width + x) as usize] != 0)])
            });
            let grid_rgb = gray
                .pixels()
                .flat_map(|p| {
                    if p[0] != 0 {
                        [200u8, 30, 30]
                    } else {
                        [0u8, 0, 0]
                    }
                })
                .collect();
            (gray, grid_rgb)
        })
        .collect();
    let (grid_width, grid_height) = (out.grid_width, out.grid_height);
    let red = DecisionTable::from_fn(32, |r, _, _| r >= 16).expect("32 bins");
    let mut on_grid = Segmenter::new(SegmenterConfig {
        block: 1,
        min_area_blocks: 4,
        refine_pixels: false,
        ..SegmenterConfig::default()
    })
    .expect("block 1 is valid");
    let mut group = c.benchmark_group("labelling/144x96");
    group.bench_function("ripley_union_find_with_moments", |b| {
        b.iter(|| {
            next = (next + 1) % FRAMES;
            on_grid
                .segment_into(&red, grid_width, grid_height, &grids[next].1, &mut out)
                .expect("grid of the right size");
            black_box(out.regions.len())
        })
    });
    group.bench_function("imageproc_connected_components", |b| {
        b.iter(|| {
            next = (next + 1) % FRAMES;
            black_box(connected_components(
                black_box(&grids[next].0),
                Connectivity::Eight,
                Luma([0u8]),
            ))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_segment);
criterion_main!(benches);
