//! What learning the table cloth costs the segmenter stage, per frame: the stage's two
//! segmentations (hand and object table) of 720×480 frames, alone and with the cloth
//! learned from every frame and both tables adapted as often as the defaults say.
//!
//! `cargo run --example cloth_cost` prints both times and their ratio.

use ripley::vision::cloth_model::{ClothConfig, ClothModel};
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig};
use std::time::{Duration, Instant};

const WIDTH: u32 = 720;
const HEIGHT: u32 = 480;
const FRAMES: usize = 24;
const ROUNDS: usize = 10;

/// A grey cloth under a lamp's gradient with sensor noise, a red disc and a skin bar.
fn frame(index: usize) -> Vec<u8> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ (index as u64 + 1);
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut rgb = Vec::with_capacity((WIDTH * HEIGHT * 3) as usize);
    let offset = 8.0 * index as f64;
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let (fx, fy) = (f64::from(x), f64::from(y));
            let light = 0.7 + 0.4 * fx / f64::from(WIDTH);
            let colour = if (fx - 200.0).powi(2) + (fy - 150.0).powi(2) < 40.0f64.powi(2) {
                [200.0, 40.0, 30.0]
            } else if (fx - 300.0 - offset).abs() < 30.0 && fy > 200.0 {
                [220.0, 168.0, 138.0]
            } else {
                [106.0, 106.0, 106.0]
            };
            for channel in colour {
                rgb.push((channel * light + 16.0 * noise()).clamp(0.0, 255.0) as u8);
            }
        }
    }
    rgb
}

fn main() {
    let frames: Vec<Vec<u8>> = (0..FRAMES).map(frame).collect();
    let hand = DecisionTable::from_fn(32, |r, g, b| r >= 16 && r > g + 2 && g > b)
        .unwrap_or_else(|e| panic!("{e}"));
    let objects = DecisionTable::from_fn(32, |r, g, b| r.abs_diff(g) + g.abs_diff(b) > 3)
        .unwrap_or_else(|e| panic!("{e}"));
    let config = ClothConfig::default();
    let mut segmenter =
        Segmenter::new(SegmenterConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut out = Segmentation::default();
    let mut segment = |tables: [&DecisionTable; 2], rgb: &[u8]| {
        for table in tables {
            segmenter
                .segment_into(table, WIDTH, HEIGHT, rgb, &mut out)
                .unwrap_or_else(|e| panic!("{e}"));
        }
    };
    let (mut alone, mut adapted) = (Duration::ZERO, Duration::ZERO);
    let mut cloth = ClothModel::new(config.clone(), 5).unwrap_or_else(|e| panic!("{e}"));
    let mut tables = [hand.clone(), objects.clone()];
    let mut generation = u64::MAX;
    // Interleaved rounds, so both see the same machine load.
    for _ in 0..ROUNDS {
        let start = Instant::now();
        for rgb in &frames {
            segment([&hand, &objects], rgb);
        }
        alone += start.elapsed();
        let start = Instant::now();
        for rgb in &frames {
            if cloth.generation() != generation {
                generation = cloth.generation();
                tables =
                    [&hand, &objects].map(|t| cloth.adapt(t).unwrap_or_else(|e| panic!("{e}")));
            }
            segment([&tables[0], &tables[1]], rgb);
            cloth.observe(WIDTH, rgb);
        }
        adapted += start.elapsed();
    }
    let per_frame = |d: Duration| d.as_secs_f64() * 1e3 / (FRAMES * ROUNDS) as f64;
    println!(
        "segmenter stage, two tables, 720x480: {:.3} ms a frame alone, {:.3} ms with the \
         cloth learned and the tables adapted (ratio {:.3}; {} cloth cells)",
        per_frame(alone),
        per_frame(adapted),
        adapted.as_secs_f64() / alone.as_secs_f64(),
        cloth.cloth_cells()
    );
}
