//! What looking for faces costs beside the segmenter, per frame, in one run:
//! 1. the ten portraits of `../shared/data/egohands-hof-bench30` (21–30, 384×216) as
//!    `ripley faces` looks at them (full size, faces ≥ 20 px), beside the segmenter with
//!    the shipped left-eye hand model on the same images;
//! 2. frames of the synthetic demo at the rig's 720×480, with the pipeline's defaults
//!    (`[faces]`: shrunk 2×, faces ≥ 40 px), beside the segmenter stage's two
//!    segmentations (hand and objects) of the same frames.
//!
//! `cargo run --release --example face_cost` prints ms per frame and the ratios.

use ripley::camera::synthetic::{Scenario, SyntheticWorld};
use ripley::config::Config;
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::geometry::Rig;
use ripley::vision::colour_model::ColourModel;
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::face::{FaceConfig, FaceDetector};
use ripley::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

const ROUNDS: usize = 3;
const DEMO_FRAMES: u64 = 8;

fn table(name: &str) -> DecisionTable {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/models")
        .join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ColourModel::from_bytes(&bytes)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .decision_table()
}

/// Mean ms per image of `work` over `ROUNDS` passes (after one untimed pass); and
/// how many images `work` said yes for in the untimed pass.
fn time(images: &[Frame], mut work: impl FnMut(&Frame) -> bool) -> (f64, usize) {
    let yes = images.iter().filter(|i| work(i)).count();
    let started = Instant::now();
    for _ in 0..ROUNDS {
        for image in images {
            std::hint::black_box(work(image));
        }
    }
    let ms = started.elapsed().as_secs_f64() * 1e3 / (ROUNDS * images.len()) as f64;
    (ms, yes)
}

fn portraits() -> Option<Vec<Frame>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/egohands-hof-bench30/rgb");
    if !dir.exists() {
        return None;
    }
    Some(
        (21..=30)
            .map(|n| {
                let path = dir.join(format!("{n}.jpg"));
                let rgb = image::open(&path)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
                    .into_rgb8();
                let (width, height) = rgb.dimensions();
                Frame::new(
                    CameraId::Left,
                    0,
                    SessionTime(0.0),
                    width,
                    height,
                    rgb.into_raw(),
                )
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            })
            .collect(),
    )
}

fn demo_frames(config: &Config) -> Vec<Frame> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios/demo.toml");
    let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let total = scenario.frame_count();
    let rig = Rig::from_config(&config.rig).unwrap_or_else(|e| panic!("{e}"));
    let mut world = SyntheticWorld::new(Arc::new(scenario), rig, &config.cameras.synthetic);
    (0..DEMO_FRAMES)
        .map(|k| {
            world
                .render(k * total / DEMO_FRAMES)
                .unwrap_or_else(|e| panic!("{e}"))
                .left
                .frame
        })
        .collect()
}

fn main() {
    let hand = table("left-hand.rcm");
    let objects = table("left-objects.rcm");
    let mut segmenter = Segmenter::new(SegmenterConfig::default()).expect("segmenter");
    let mut segmentation = Segmentation::default();
    match portraits() {
        Some(images) => {
            let mut faces = FaceDetector::new(FaceConfig {
                min_face_px: 20,
                downscale: 1,
                ..FaceConfig::default()
            })
            .expect("face detector");
            let (face_ms, with_face) = time(&images, |i| !faces.detect(i).is_empty());
            let (seg_ms, _) = time(&images, |i| {
                segmenter
                    .segment_into(&hand, i.width, i.height, i.pixels(), &mut segmentation)
                    .expect("segment");
                !segmentation.regions.is_empty()
            });
            println!(
                "portraits 384x216: faces found in {with_face} of {}; face detector {face_ms:.2} ms/frame, hand segmenter {seg_ms:.3} ms/frame, ratio {:.0}",
                images.len(),
                face_ms / seg_ms
            );
        }
        None => println!("portraits: ../shared/data/egohands-hof-bench30 not found, skipped"),
    }
    let config = Config::default();
    let frames = demo_frames(&config);
    let mut faces = FaceDetector::new(config.faces.clone()).expect("face detector");
    let (face_ms, _) = time(&frames, |i| !faces.detect(i).is_empty());
    let (seg_ms, _) = time(&frames, |i| {
        for t in [&hand, &objects] {
            segmenter
                .segment_into(t, i.width, i.height, i.pixels(), &mut segmentation)
                .expect("segment");
        }
        true
    });
    println!(
        "demo 720x480 (faces shrunk {}x, >= {} px): face detector {face_ms:.2} ms/frame (whole frame, no face in view), segmenter stage (2 tables) {seg_ms:.3} ms/frame, ratio {:.0}; at {} Hz over 2 eyes that is {:.0} ms of detector a second",
        config.faces.downscale,
        config.faces.min_face_px,
        face_ms / seg_ms,
        config.faces.rate_hz,
        face_ms * config.faces.rate_hz,
    );
}
