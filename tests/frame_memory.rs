//! The memory budget's figures for the camera sources (`pipeline::flow::SourceBuffers`)
//! against what the sources really allocate, counted by this test's global allocator:
//! a source's peak may not pass the bytes a pixel the budget counts for it, and the
//! figure may not overstate it by much either (or the budget refuses sizes that fit).

use ripley::camera::CameraSource;
use ripley::camera::record::{RecordOptions, Recorder};
use ripley::camera::replay::{Replay, ReplayOptions, ReplaySpeed};
use ripley::camera::synthetic::scenario::Scenario;
use ripley::camera::synthetic::{SyntheticCamera, SyntheticConfig};
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::geometry::{Rig, RigConfig};
use ripley::pipeline::flow::SourceBuffers;
use ripley::units::Seconds;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// System's allocator, with the bytes held now and the most held since the last reset.
struct Counting;

static HELD: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grow(bytes: usize) {
    let held = HELD.fetch_add(bytes, Ordering::Relaxed) + bytes;
    PEAK.fetch_max(held, Ordering::Relaxed);
}

// SAFETY: every call goes to System unchanged; the counters are only arithmetic.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grow(layout.size());
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        HELD.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from System with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // Counted as the new block before the old one goes: what realloc may hold.
        grow(new_size);
        HELD.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from System with this layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;
const PIXELS: usize = (WIDTH * HEIGHT) as usize;

/// Fixed-size parts of a source (look-up tables, file names, the scene): not per pixel.
const FIXED_SLACK: usize = 256 << 10;

/// The peak bytes a pixel while `run` runs, above what was held before it.
fn peak_bytes_per_pixel(run: impl FnOnce()) -> f64 {
    let before = HELD.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    run();
    let peak = PEAK.load(Ordering::Relaxed) - before;
    peak.saturating_sub(FIXED_SLACK) as f64 / PIXELS as f64
}

fn rig_config() -> RigConfig {
    RigConfig {
        width: WIDTH,
        height: HEIGHT,
        ..RigConfig::default()
    }
}

fn assert_counted(source: SourceBuffers, measured: f64) {
    let counted = source.bytes_per_pixel() as f64;
    eprintln!("{source:?}: {measured:.1} bytes a pixel at peak, the budget counts {counted}");
    assert!(
        measured <= counted,
        "{source:?} holds {measured:.1} bytes a pixel, the budget counts {counted}"
    );
    assert!(
        measured >= 0.6 * counted,
        "{source:?} holds {measured:.1} bytes a pixel, the budget counts {counted}: far too many"
    );
}

/// One test, so no other test's allocations land in the counts.
#[test]
fn camera_sources_hold_no_more_than_the_budget_counts() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = Arc::new(Scenario::load(root.join("config/scenarios/demo.toml")).unwrap());
    let rig = Rig::from_config(&rig_config()).unwrap();
    let synthetic = peak_bytes_per_pixel(|| {
        let mut camera = SyntheticCamera::new(
            Arc::clone(&scenario),
            rig.clone(),
            SyntheticConfig::default(),
            CameraId::Left,
        );
        // One frame handed on at a time, as the camera thread does.
        for _ in 0..3 {
            drop(camera.next_frame().unwrap().unwrap());
        }
    });
    assert_counted(SourceBuffers::Synthetic, synthetic);

    // A recording of noise (PNG cannot shrink it), replayed.
    let dir = tempfile::tempdir().unwrap();
    let mut recorder = Recorder::create(
        dir.path(),
        &rig_config(),
        ["l".into(), "r".into()],
        serde_json::Value::Null,
        RecordOptions::default(),
    )
    .unwrap();
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for seq in 0..3u64 {
        for camera in [CameraId::Left, CameraId::Right] {
            let pixels: Vec<u8> = (0..PIXELS * 3)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    state as u8
                })
                .collect();
            let t = SessionTime(seq as f64 / 15.0);
            let frame = Frame::new(camera, seq, t, WIDTH, HEIGHT, pixels).unwrap();
            recorder.write(&frame).unwrap();
        }
    }
    recorder.finish(0).unwrap();
    let replay = Replay::open(
        dir.path(),
        ReplayOptions {
            speed: ReplaySpeed::Fast,
            pair_tolerance: ripley::pipeline::pairing::PairTolerance::Fixed(Seconds(0.02)),
        },
    )
    .unwrap();
    let (mut left, _right) = replay.sources();
    let replayed = peak_bytes_per_pixel(|| {
        for _ in 0..3 {
            drop(left.next_frame().unwrap().unwrap());
        }
    });
    assert_counted(SourceBuffers::Replay, replayed);
}
